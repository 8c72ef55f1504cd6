//! Minimal JSON-lines output whose floats round-trip exactly.
//!
//! Rust's `{:?}` for `f64` prints the shortest decimal that parses back to the same bits, which is
//! what Python's `repr` (and so `json.dumps`) does; non-finite values are written as Python's
//! `json` writes them (`NaN`, `Infinity`, `-Infinity`), so a diverging simulation stays readable.

use std::fmt::Write as _;

pub fn float(out: &mut String, x: f64) {
    if x.is_nan() {
        out.push_str("NaN");
    } else if x.is_infinite() {
        out.push_str(if x > 0.0 { "Infinity" } else { "-Infinity" });
    } else {
        let _ = write!(out, "{x:?}");
    }
}

pub fn floats(out: &mut String, xs: &[f64]) {
    out.push('[');
    for (i, &x) in xs.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        float(out, x);
    }
    out.push(']');
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floats_round_trip_and_non_finite_are_named() {
        let xs = [
            0.1,
            1.0 / 3.0,
            1e-300,
            -0.0,
            0.03647036850452423,
            f32::MAX as f64,
        ];
        let mut s = String::new();
        floats(&mut s, &xs);
        let back: Vec<f64> = s[1..s.len() - 1]
            .split(',')
            .map(|v| v.parse().unwrap())
            .collect();
        for (a, b) in xs.iter().zip(&back) {
            assert_eq!(a.to_bits(), b.to_bits(), "{s}");
        }
        let mut s = String::new();
        floats(&mut s, &[f64::NAN, f64::INFINITY, f64::NEG_INFINITY]);
        assert_eq!(s, "[NaN,Infinity,-Infinity]");
    }
}
