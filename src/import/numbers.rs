//! Reading the numbers of a mocap file's lines: one pass over each line's bytes, the plain
//! decimals nearly every value is read exactly on a fast path, anything else by `str::parse`.

use crate::error::{short, MotionError, Result};

/// A finite number from a token of a mocap file, or the error `err` builds for its line.
pub(crate) fn finite_number(
    tok: &str,
    line: usize,
    what: &str,
    err: impl Fn(usize, String) -> MotionError,
) -> Result<f64> {
    match plain_decimal(tok.as_bytes()) {
        Some(v) => Ok(v),
        None => general_number(tok, line, what, err),
    }
}

/// A token the fast path did not read, by `str::parse`: its value if finite, else the error.
fn general_number(
    tok: &str,
    line: usize,
    what: &str,
    err: impl Fn(usize, String) -> MotionError,
) -> Result<f64> {
    let v: f64 = tok
        .parse()
        .map_err(|_| err(line, format!("{what} \"{}\" is not a number", short(tok))))?;
    if !v.is_finite() {
        return Err(err(
            line,
            format!("{what} is {}: values must be finite", short(tok)),
        ));
    }
    Ok(v)
}

/// The whitespace-separated numbers of one line of values, in one pass over its bytes: the first
/// `out.len()` go into `out`, and the count of every token on the line is returned (so that a
/// line with too many or too few values can be named). A token that is not a finite number is
/// the error `err` builds, worded as [`finite_number`] words it.
pub(crate) fn line_values(
    text: &str,
    out: &mut [f64],
    line: usize,
    what: &str,
    err: impl Fn(usize, String) -> MotionError,
) -> Result<usize> {
    let bytes = text.as_bytes();
    let (mut at, mut count) = (0usize, 0usize);
    loop {
        while at < bytes.len() && bytes[at].is_ascii_whitespace() {
            at += 1;
        }
        if at == bytes.len() {
            return Ok(count);
        }
        let start = at;
        let fast = scan_decimal(bytes, &mut at);
        while at < bytes.len() && !bytes[at].is_ascii_whitespace() {
            at += 1;
        }
        if let Some(slot) = out.get_mut(count) {
            *slot = match fast {
                Some(v) => v,
                // `start` and `at` sit next to ASCII whitespace or the ends: char boundaries.
                None => general_number(&text[start..at], line, what, &err)?,
            };
        }
        count += 1;
    }
}

/// The value of a plain decimal `[+-]digits[.digits]`, the form nearly every value of a mocap
/// file takes, or `None` for anything else (which `str::parse` then reads).
#[inline]
fn plain_decimal(tok: &[u8]) -> Option<f64> {
    let mut at = 0;
    scan_decimal(tok, &mut at).filter(|_| at == tok.len())
}

/// Reads a decimal `[+-]digits[.digits][(e|E)[+-]digits]` starting at `bytes[*at]` and ending at
/// ASCII whitespace or the end, moving `*at` past what it read. `None` when the token is anything
/// else or its value could not be given exactly this way. When the digits (at most 2^53) and the
/// power of ten (at most 10^22) are both exact doubles, one correctly rounded multiplication or
/// division gives exactly what `str::parse` gives (Clinger's fast path). Reading each line once
/// this way, without branches on signs, instead of splitting it and then parsing each token,
/// made a BVH import 1.4 times as fast (`bench/import.rs`, bench/results/ingest_before_after.md).
#[inline(always)]
fn scan_decimal(bytes: &[u8], at: &mut usize) -> Option<f64> {
    const POW10: [f64; 23] = [
        1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
        1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
    ];
    // Signs without branches: a mocap file's signs alternate unpredictably.
    let first = bytes.get(*at).copied().unwrap_or(0);
    let negative = first == b'-';
    let mut i = *at + (negative | (first == b'+')) as usize;
    let mut mantissa = 0u64;
    let whole_from = i;
    digits_into(bytes, &mut i, &mut mantissa);
    let mut digits = i - whole_from;
    let mut fraction = 0;
    if bytes.get(i) == Some(&b'.') {
        i += 1;
        let fraction_from = i;
        digits_into(bytes, &mut i, &mut mantissa);
        fraction = i - fraction_from;
        digits += fraction;
    }
    *at = i;
    // 19 digits cannot overflow the mantissa; exactness needs it at most 2^53.
    if digits == 0 || digits > 19 || mantissa > 1 << 53 {
        return None;
    }
    let mut scale = -(fraction as i64);
    if matches!(bytes.get(i), Some(b'e' | b'E')) {
        // HDM05 writes near-zero angles as 3.97569e-015.
        scale += exponent(bytes, at)?;
    }
    if !bytes.get(*at).is_none_or(|b| b.is_ascii_whitespace()) {
        return None;
    }
    let v = if scale < 0 {
        mantissa as f64 / *POW10.get(scale.unsigned_abs() as usize)?
    } else {
        mantissa as f64 * *POW10.get(scale as usize)?
    };
    Some(f64::from_bits(v.to_bits() | (negative as u64) << 63))
}

/// The exponent `(e|E)[+-]digits` at `bytes[*at]` (at most four digits), moving `*at` past it.
#[cold]
fn exponent(bytes: &[u8], at: &mut usize) -> Option<i64> {
    let sign = bytes.get(*at + 1).copied();
    let from = *at + 1 + matches!(sign, Some(b'-' | b'+')) as usize;
    let (mut value, mut end) = (0u64, from);
    digits_into(bytes, &mut end, &mut value);
    *at = end;
    (end > from && end - from <= 4).then_some(if sign == Some(b'-') {
        -(value as i64)
    } else {
        value as i64
    })
}

/// Appends the run of decimal digits at `bytes[*at]` to `mantissa` (wrapping: callers reject
/// more than 19 digits) and moves `*at` past it. Eight bytes at a time where eight remain: one
/// load finds how many of them are digits and three multiplications give their value, instead
/// of a multiply-add per digit.
#[inline(always)]
fn digits_into(bytes: &[u8], at: &mut usize, mantissa: &mut u64) {
    const POW10: [u64; 9] = [
        1,
        10,
        100,
        1_000,
        10_000,
        100_000,
        1_000_000,
        10_000_000,
        100_000_000,
    ];
    while let Some(chunk) = bytes.get(*at..*at + 8) {
        let word = u64::from_le_bytes(chunk.try_into().expect("eight bytes"));
        // Each byte minus '0': a digit is below 10. A byte that borrows or is 10 or more gets its
        // high bit set here; borrows and carries run only towards later bytes, so the first set
        // high bit is the first byte that is not a digit.
        let values = word.wrapping_sub(0x3030_3030_3030_3030);
        let not_digit =
            (values.wrapping_add(0x7676_7676_7676_7676) | values) & 0x8080_8080_8080_8080;
        let run = (not_digit.trailing_zeros() / 8) as usize;
        if run > 0 {
            // The run's digits moved to the top bytes (the first digit in byte 8 - run), zeros
            // before them: then the value of eight digits, first digit first, is the run's.
            let mut v = values << (8 * (8 - run));
            // Neighbouring digits to pairs (0..99) in the even bytes, pairs to the whole.
            v = v.wrapping_mul(10).wrapping_add(v >> 8);
            let (even, odd) = (v & 0x0000_00FF_0000_00FF, (v >> 16) & 0x0000_00FF_0000_00FF);
            let value = (even
                .wrapping_mul(100 + (1_000_000 << 32))
                .wrapping_add(odd.wrapping_mul(1 + (10_000 << 32))))
                >> 32;
            *mantissa = mantissa.wrapping_mul(POW10[run]).wrapping_add(value);
            *at += run;
        }
        if run < 8 {
            return;
        }
    }
    while let Some(d) = bytes
        .get(*at)
        .map(|b| b.wrapping_sub(b'0'))
        .filter(|&d| d < 10)
    {
        *mantissa = mantissa.wrapping_mul(10).wrapping_add(d as u64);
        *at += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::{line_values, plain_decimal};
    use crate::error::MotionError;

    #[test]
    fn the_fast_path_reads_exactly_what_the_general_parser_reads() {
        let mut state = 0x9e3779b97f4a7c15u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let mut taken = 0;
        for _ in 0..200_000 {
            let r = next();
            let int = r % 10u64.pow((r >> 40) as u32 % 13);
            let frac_digits = (r >> 48) as usize % 15;
            let frac = next() % 10u64.pow(frac_digits as u32);
            let sign = ["", "-", "+"][(r >> 60) as usize % 3];
            let exponent =
                ["", "e-015", "E+3", "e0", "e-22", "e21", "e-300", "e5"][(r >> 36) as usize % 8];
            let text = match (r >> 56) % 4 {
                0 => format!("{sign}{int}{exponent}"),
                1 => format!("{sign}{int}.{frac:0frac_digits$}{exponent}"),
                2 => format!("{sign}.{frac:0frac_digits$}"),
                _ => format!("{sign}{int}.{exponent}"),
            };
            let general: Result<f64, _> = text.parse();
            match plain_decimal(text.as_bytes()) {
                Some(v) => {
                    taken += 1;
                    assert_eq!(v.to_bits(), general.unwrap().to_bits(), "{text}");
                }
                None => {
                    // Only what the fast path cannot give exactly: too many digits, or a power
                    // of ten past 10^22.
                    let (number, exponent) = text.split_once(['e', 'E']).unwrap_or((&text, "0"));
                    let digits = number.bytes().filter(u8::is_ascii_digit).count();
                    let fraction = number.split_once('.').map_or(0, |(_, f)| f.len() as i64);
                    let scale = exponent.parse::<i64>().unwrap_or(0) - fraction;
                    assert!(
                        general.is_err() || digits > 15 || scale.abs() > 22,
                        "{text}"
                    )
                }
            }
        }
        assert!(taken > 120_000, "{taken}");
        for odd in [
            "", "-", ".", "+.", "1.2.3", "--1", "0x10", "inf", "NaN", "1 ", "١", "1e", "1e+", "e5",
            ".e1", "1e5x", "1e99999",
        ] {
            assert_eq!(plain_decimal(odd.as_bytes()), None, "{odd}");
        }
        assert_eq!(
            plain_decimal(b"-0").map(f64::to_bits),
            Some((-0.0f64).to_bits())
        );
        assert_eq!(plain_decimal(b"0.1"), Some(0.1));
        assert_eq!(plain_decimal(b"1234567890.12345"), Some(1234567890.12345));
        assert_eq!(plain_decimal(b"9007199254740992"), Some(9007199254740992.0));
        assert_eq!(plain_decimal(b"12345678901234567"), None);
        assert_eq!(plain_decimal(b"0.0000000000000000000001"), None);
        assert_eq!(plain_decimal(b"3.97569e-015"), Some(3.97569e-15));
        assert_eq!(plain_decimal(b"-25E2"), Some(-2500.0));
    }

    #[test]
    fn short_lines_are_the_lines_str_lines_gives() {
        for text in [
            "",
            "a",
            "a\n",
            "a\n\n",
            "\n",
            "\r\n",
            "a\r\nb\r\n",
            "a\rb\n",
            "a\r",
            "x\n\ny\r\n\r\nz",
            "1\nroot 1 2 3\r\nlfemur 4 5 6",
        ] {
            let expected: Vec<&str> = text.lines().collect();
            assert_eq!(
                crate::import::short_lines(text).collect::<Vec<_>>(),
                expected,
                "{text:?}"
            );
        }
    }

    fn line_err(line: usize, why: String) -> MotionError {
        MotionError::text(format!("line {line}: {why}"))
    }

    #[test]
    fn a_line_of_values_reads_as_splitting_and_parsing_each_token_would() {
        let line = " 0.000000\t-0.000000  87.963100 1e3 -4.1533100000000000001 +.5 7.\r";
        let mut out = [f64::NAN; 7];
        assert_eq!(
            line_values(line, &mut out, 1, "value", line_err).unwrap(),
            7
        );
        let expected: Vec<f64> = line
            .split_ascii_whitespace()
            .map(|t| t.parse().unwrap())
            .collect();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&out), bits(&expected));
        // Tokens past the room are counted, not read.
        let mut two = [0.0; 2];
        assert_eq!(
            line_values(line, &mut two, 1, "value", line_err).unwrap(),
            7
        );
        assert_eq!(two, [0.0, -0.0]);
        assert_eq!(
            line_values("   ", &mut two, 1, "value", line_err).unwrap(),
            0
        );
        for (bad, why) in [
            ("1 2x 3", "value \"2x\" is not a number"),
            ("1 inf", "value is inf: values must be finite"),
            ("1 1e999", "value is 1e999: values must be finite"),
            ("1 ١٢", "value \"١٢\" is not a number"),
        ] {
            let e = line_values(bad, &mut out, 9, "value", line_err).unwrap_err();
            assert_eq!(e.to_string(), format!("line 9: {why}"), "{bad}");
        }
    }
}
