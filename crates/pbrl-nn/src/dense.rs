//! `y = b + x·W` for a few rows on plain host slices: the layers of the agents' host copies
//! (acting one observation at a time, evaluation's lockstep batch).
//!
//! Written by hand because at these sizes (1 to 20 rows, 128-wide layers) a framework call
//! costs more than the arithmetic, and a general matrix kernel packs its operands first. The
//! kernel keeps a block of outputs in registers across the whole inner dimension (where the
//! plain loop loads and stores every output once per input) and shares each weight load
//! between up to four rows. Every output is still `b[o]`, then `+ x[i]·W[i][o]` for `i` in
//! order, each a separate multiply and add (Rust never fuses them on its own), so the result
//! is bit-for-bit that of [`dense_reference`], the plain loop, which the tests hold it to.

/// Outputs per register block.
const BLOCK: usize = 16;
/// Rows sharing each weight load.
const ROWS: usize = 4;

/// `y[r] = b + x[r]·W` for the `x.len() / d_in` rows of `x`; `w` is `[d_in, d_out]` row-major,
/// `y` is overwritten (`rows · d_out` values).
pub fn dense(w: &[f32], b: &[f32], d_in: usize, x: &[f32], y: &mut [f32]) {
    let d_out = b.len();
    check(w, d_in, d_out, x, y);
    // Compiled for AVX2 where the CPU has it: the same operations in wider registers.
    pulp::Arch::new().dispatch(|| {
        let mut xs = x.chunks_exact(d_in);
        let mut ys = y.chunks_exact_mut(d_out);
        loop {
            match (
                xs.next(),
                xs.next(),
                xs.next(),
                xs.next(),
                ys.next(),
                ys.next(),
                ys.next(),
                ys.next(),
            ) {
                (
                    Some(x0),
                    Some(x1),
                    Some(x2),
                    Some(x3),
                    Some(y0),
                    Some(y1),
                    Some(y2),
                    Some(y3),
                ) => {
                    rows4(w, b, d_in, [x0, x1, x2, x3], [y0, y1, y2, y3]);
                }
                (x0, x1, x2, _, y0, y1, y2, _) => {
                    for (x, y) in [x0, x1, x2].into_iter().zip([y0, y1, y2]) {
                        if let (Some(x), Some(y)) = (x, y) {
                            row1(w, b, d_in, x, y);
                        }
                    }
                    break;
                }
            }
        }
    })
}

fn check(w: &[f32], d_in: usize, d_out: usize, x: &[f32], y: &[f32]) {
    assert_eq!(w.len(), d_in * d_out, "weights are [d_in, d_out]");
    assert!(
        d_in > 0 && x.len().is_multiple_of(d_in),
        "x holds whole rows"
    );
    assert_eq!(
        y.len(),
        x.len() / d_in * d_out,
        "y holds one row per row of x"
    );
}

/// One row: blocks of [`BLOCK`] outputs accumulated in registers, the tail as the plain loop.
#[inline(always)]
fn row1(w: &[f32], b: &[f32], d_in: usize, x: &[f32], y: &mut [f32]) {
    let d_out = b.len();
    let full = d_out / BLOCK * BLOCK;
    for o in (0..full).step_by(BLOCK) {
        let mut acc: [f32; BLOCK] = b[o..o + BLOCK].try_into().expect("a block");
        for (i, &xi) in x.iter().enumerate().take(d_in) {
            let wi = &w[i * d_out + o..i * d_out + o + BLOCK];
            for k in 0..BLOCK {
                acc[k] += xi * wi[k];
            }
        }
        y[o..o + BLOCK].copy_from_slice(&acc);
    }
    tail(w, b, x, y, full);
}

/// Four rows sharing each weight load.
#[inline(always)]
fn rows4(w: &[f32], b: &[f32], d_in: usize, x: [&[f32]; ROWS], y: [&mut [f32]; ROWS]) {
    let d_out = b.len();
    let full = d_out / BLOCK * BLOCK;
    let [y0, y1, y2, y3] = y;
    for o in (0..full).step_by(BLOCK) {
        let init: [f32; BLOCK] = b[o..o + BLOCK].try_into().expect("a block");
        let mut acc = [init; ROWS];
        for i in 0..d_in {
            let wi = &w[i * d_out + o..i * d_out + o + BLOCK];
            for (r, a) in acc.iter_mut().enumerate() {
                let xi = x[r][i];
                for k in 0..BLOCK {
                    a[k] += xi * wi[k];
                }
            }
        }
        for (yr, a) in [&mut *y0, &mut *y1, &mut *y2, &mut *y3]
            .into_iter()
            .zip(&acc)
        {
            yr[o..o + BLOCK].copy_from_slice(a);
        }
    }
    for (xr, yr) in x.into_iter().zip([y0, y1, y2, y3]) {
        tail(w, b, xr, yr, full);
    }
}

/// Outputs `from..` of one row by the plain loop (fewer than [`BLOCK`] of them).
#[inline(always)]
fn tail(w: &[f32], b: &[f32], x: &[f32], y: &mut [f32], from: usize) {
    let d_out = b.len();
    if from == d_out {
        return;
    }
    y[from..].copy_from_slice(&b[from..]);
    for (i, &xi) in x.iter().enumerate() {
        for (yo, wo) in y[from..]
            .iter_mut()
            .zip(&w[i * d_out + from..(i + 1) * d_out])
        {
            *yo += xi * wo;
        }
    }
}

/// The plain loop [`dense`] must equal bit for bit: `y = b`, then `y[o] += x[i]·W[i][o]` for
/// every `i` in order.
pub fn dense_reference(w: &[f32], b: &[f32], d_in: usize, x: &[f32], y: &mut [f32]) {
    let d_out = b.len();
    check(w, d_in, d_out, x, y);
    for (xr, yr) in x.chunks_exact(d_in).zip(y.chunks_exact_mut(d_out)) {
        yr.copy_from_slice(b);
        for (xi, wrow) in xr.iter().zip(w.chunks_exact(d_out)) {
            for (yo, wo) in yr.iter_mut().zip(wrow) {
                *yo += xi * wo;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::{RngExt, SeedableRng};

    #[test]
    fn the_blocked_kernel_equals_the_plain_loop_bit_for_bit() {
        let mut rng = StdRng::seed_from_u64(7);
        // Rows below, at and past a block of four; outputs below, at and past a block of 16,
        // with tails; the shapes of the paper's agents among them.
        for (d_in, d_out) in [
            (4, 128),
            (6, 256),
            (9, 100),
            (23, 80),
            (17, 128),
            (128, 128),
            (128, 6),
            (3, 1),
            (5, 37),
            (128, 2),
        ] {
            for rows in [1, 2, 3, 4, 5, 7, 8, 20] {
                let mut v = |n: usize| -> Vec<f32> {
                    (0..n).map(|_| rng.random_range(-2.0f32..2.0)).collect()
                };
                let (w, b, x) = (v(d_in * d_out), v(d_out), v(rows * d_in));
                let (mut fast, mut plain) = (vec![0.0; rows * d_out], vec![0.0; rows * d_out]);
                dense(&w, &b, d_in, &x, &mut fast);
                dense_reference(&w, &b, d_in, &x, &mut plain);
                let bits = |v: &[f32]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&fast), bits(&plain), "{rows}×{d_in} · {d_in}×{d_out}");
            }
        }
    }

    #[test]
    fn mismatched_shapes_are_refused() {
        let r = std::panic::catch_unwind(|| {
            let mut y = vec![0.0; 3];
            dense(&[0.0; 6], &[0.0; 3], 2, &[0.0; 3], &mut y);
        });
        assert!(r.is_err());
    }
}
