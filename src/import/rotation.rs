//! 3x3 rotations and rigid transforms for forward kinematics.

pub type Mat3 = [[f64; 3]; 3];
pub type Vec3 = [f64; 3];

pub const IDENTITY: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Axis {
    X,
    Y,
    Z,
}

/// Rotation by `degrees` about one axis (right-handed).
pub fn about(axis: Axis, degrees: f64) -> Mat3 {
    let (s, c) = degrees.to_radians().sin_cos();
    match axis {
        Axis::X => [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]],
        Axis::Y => [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]],
        Axis::Z => [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]],
    }
}

pub fn mul(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut out = [[0.0; 3]; 3];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, cell) in row.iter_mut().enumerate() {
            *cell = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
    out
}

pub fn apply(m: &Mat3, v: Vec3) -> Vec3 {
    [
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    ]
}

pub fn transpose(m: &Mat3) -> Mat3 {
    let mut out = [[0.0; 3]; 3];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, cell) in row.iter_mut().enumerate() {
            *cell = m[j][i];
        }
    }
    out
}

pub fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// Rotations applied to the vector in the order given, about fixed axes (Acclaim's convention):
/// for `[(X, a), (Y, b), (Z, c)]` the matrix is `Rz(c) Ry(b) Rx(a)`.
pub fn fixed_axes(rotations: &[(Axis, f64)]) -> Mat3 {
    rotations
        .iter()
        .fold(IDENTITY, |m, &(axis, deg)| mul(&about(axis, deg), &m))
}

/// `m` turned by `degrees` about its own (moving) `axis`: `m * about(axis, degrees)`, computed
/// on the two columns the turn changes. BVH's channels `Zrotation Xrotation Yrotation` are
/// `Rz Rx Ry`: three such turns in the order listed.
pub fn turn_moving(m: &Mat3, axis: Axis, degrees: f64) -> Mat3 {
    let (s, c) = degrees.to_radians().sin_cos();
    // The columns (a, b) that turn into each other, b following a right-handedly.
    let (a, b) = match axis {
        Axis::X => (1, 2),
        Axis::Y => (2, 0),
        Axis::Z => (0, 1),
    };
    let mut out = *m;
    for row in out.iter_mut() {
        let (ra, rb) = (row[a], row[b]);
        row[a] = ra * c + rb * s;
        row[b] = rb * c - ra * s;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_quarter_turn_about_y_takes_x_to_minus_z() {
        let v = apply(&about(Axis::Y, 90.0), [1.0, 0.0, 0.0]);
        assert!((v[0]).abs() < 1e-12 && (v[2] + 1.0).abs() < 1e-12);
    }

    #[test]
    fn a_turn_about_a_moving_axis_multiplies_on_the_right() {
        let m = fixed_axes(&[(Axis::X, 10.0), (Axis::Y, -35.0), (Axis::Z, 120.0)]);
        for axis in [Axis::X, Axis::Y, Axis::Z] {
            let (a, b) = (turn_moving(&m, axis, 27.0), mul(&m, &about(axis, 27.0)));
            for i in 0..3 {
                for j in 0..3 {
                    assert!((a[i][j] - b[i][j]).abs() < 1e-15, "{axis:?}");
                }
            }
        }
    }

    #[test]
    fn fixed_and_moving_axes_are_reverse_orders_of_each_other() {
        let r = [(Axis::Z, 30.0), (Axis::X, -20.0), (Axis::Y, 75.0)];
        let mut reversed = r;
        reversed.reverse();
        let a = r
            .iter()
            .fold(IDENTITY, |m, &(axis, deg)| turn_moving(&m, axis, deg));
        let b = fixed_axes(&reversed);
        for i in 0..3 {
            for j in 0..3 {
                assert!((a[i][j] - b[i][j]).abs() < 1e-12);
            }
        }
    }
}
