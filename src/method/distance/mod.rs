//! How alike two values are: the per-joint distance `d_j` and its lower bound (`joint`), the
//! re-ranking DTW over trajectories and its bound for a box of them (`trajectory`), the banded DTW
//! both run on (`dtw`), and walking the tree for a pair: the score `<~>` gives (`cascade`).

pub mod cascade;
pub mod dtw;
pub mod joint;
pub mod trajectory;
