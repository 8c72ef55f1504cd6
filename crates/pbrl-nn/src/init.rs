//! Orthogonal initialisation with a gain, as `torch.nn.init.orthogonal_` (the CleanRL
//! `layer_init` every network of the paper uses), and zero biases.

use burn::module::Param;
use burn::nn::Linear;
use burn::tensor::{Device, Tensor, TensorData};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

/// A `rows × cols` matrix (row-major) whose rows (if rows ≤ cols) or columns (otherwise) are
/// orthonormal, times `gain`: QR of a standard normal matrix with the signs of R's diagonal
/// made positive, which is torch's construction. Computed by modified Gram–Schmidt in f64
/// (which yields R with a positive diagonal directly).
pub fn orthogonal<R: Rng + ?Sized>(rows: usize, cols: usize, gain: f64, rng: &mut R) -> Vec<f32> {
    // Work on the tall orientation: m × n with m ≥ n, orthonormalising its n columns.
    let (m, n) = if rows >= cols {
        (rows, cols)
    } else {
        (cols, rows)
    };
    let mut a: Vec<Vec<f64>> = (0..n)
        .map(|_| (0..m).map(|_| StandardNormal.sample(rng)).collect())
        .collect();
    for j in 0..n {
        for k in 0..j {
            let (done, rest) = a.split_at_mut(j);
            let d: f64 = done[k].iter().zip(&rest[0]).map(|(x, y)| x * y).sum();
            for (x, q) in rest[0].iter_mut().zip(&done[k]) {
                *x -= d * q;
            }
        }
        let norm = a[j].iter().map(|x| x * x).sum::<f64>().sqrt();
        a[j].iter_mut().for_each(|x| *x /= norm);
    }
    // a[j][i] is element (i, j) of the tall matrix Q.
    let mut out = vec![0f32; rows * cols];
    for r in 0..rows {
        for c in 0..cols {
            let v = if rows >= cols { a[c][r] } else { a[r][c] };
            out[r * cols + c] = (gain * v) as f32;
        }
    }
    out
}

/// A `Linear` layer `d_in → d_out` with an orthogonal weight of gain `gain` (torch layout
/// `[d_out, d_in]`, stored transposed as Burn's `[d_in, d_out]`) and a zero bias.
pub fn linear<R: Rng + ?Sized>(
    d_in: usize,
    d_out: usize,
    gain: f64,
    device: &Device,
    rng: &mut R,
) -> Linear {
    let w = orthogonal(d_out, d_in, gain, rng);
    let mut wt = vec![0f32; d_in * d_out];
    for o in 0..d_out {
        for i in 0..d_in {
            wt[i * d_out + o] = w[o * d_in + i];
        }
    }
    let weight = Tensor::<2>::from_data(TensorData::new(wt, [d_in, d_out]), device);
    let bias = Tensor::<1>::zeros([d_out], device);
    Linear {
        weight: Param::from_tensor(weight),
        bias: Some(Param::from_tensor(bias)),
    }
}

/// torch's default `nn.Linear` initialisation (`kaiming_uniform_(a=√5)` for the weight, the same
/// bound for the bias): both uniform in ±1/√d_in. CleanRL's SAC networks keep it.
pub fn torch_default_linear<R: Rng + ?Sized>(
    d_in: usize,
    d_out: usize,
    device: &Device,
    rng: &mut R,
) -> Linear {
    use rand::RngExt;
    let bound = 1.0 / (d_in as f64).sqrt();
    let mut draw = |n: usize| -> Vec<f32> {
        (0..n)
            .map(|_| rng.random_range(-bound..bound) as f32)
            .collect()
    };
    // Burn's layout [d_in, d_out]; the draws are i.i.d., so the order does not matter.
    let weight = Tensor::<2>::from_data(TensorData::new(draw(d_in * d_out), [d_in, d_out]), device);
    let bias = Tensor::<1>::from_data(TensorData::new(draw(d_out), [d_out]), device);
    Linear {
        weight: Param::from_tensor(weight),
        bias: Some(Param::from_tensor(bias)),
    }
}
