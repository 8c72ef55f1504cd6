//! The shared network pieces against direct computations.

use burn::module::Module;
use burn::optim::GradientsParams;
use burn::tensor::{Tensor, TensorData};
use pbrl_nn::{Activation, MlpConfig, clip_grad_norm, init, select_device};
use rand::SeedableRng;
use rand::rngs::StdRng;

fn vec2(t: Tensor<2>) -> Vec<f32> {
    pbrl_nn::floats(t)
}

/// Every gradient of an MLP, concatenated in layer order (weight, then bias).
fn all_grads(mlp: &pbrl_nn::Mlp, grads: &GradientsParams) -> Vec<f32> {
    let mut all = Vec::new();
    for l in &mlp.layers {
        all.extend(pbrl_nn::floats(grads.get::<2>(l.weight.id).unwrap()));
        all.extend(pbrl_nn::floats(
            grads.get::<1>(l.bias.as_ref().unwrap().id).unwrap(),
        ));
    }
    all
}

#[test]
fn orthogonal_init_has_orthonormal_rows_or_columns_scaled_by_the_gain() {
    let mut rng = StdRng::seed_from_u64(0);
    for &(rows, cols, gain) in &[
        (64usize, 17usize, 2f64.sqrt()),
        (6, 64, 0.01),
        (128, 128, 1.0),
    ] {
        let w = init::orthogonal(rows, cols, gain, &mut rng);
        let at = |r: usize, c: usize| f64::from(w[r * cols + c]);
        // Gram matrix of the shorter side.
        let (n, dot): (usize, Box<dyn Fn(usize, usize) -> f64>) = if rows <= cols {
            (
                rows,
                Box::new(|i, j| (0..cols).map(|c| at(i, c) * at(j, c)).sum()),
            )
        } else {
            (
                cols,
                Box::new(|i, j| (0..rows).map(|r| at(r, i) * at(r, j)).sum()),
            )
        };
        for i in 0..n {
            for j in 0..n {
                let want = if i == j { gain * gain } else { 0.0 };
                assert!(
                    (dot(i, j) - want).abs() < 1e-5 * gain * gain.max(1.0),
                    "{rows}x{cols} ({i},{j}) {}",
                    dot(i, j)
                );
            }
        }
    }
    // Seeded: same seed, same matrix.
    let a = init::orthogonal(8, 4, 1.0, &mut StdRng::seed_from_u64(3));
    let b = init::orthogonal(8, 4, 1.0, &mut StdRng::seed_from_u64(3));
    assert_eq!(a, b);
}

#[test]
fn mlp_layers_get_the_configured_gains_and_zero_biases() {
    let (device, _) = select_device(None).unwrap();
    let cfg = MlpConfig::new(vec![5, 16, 3]).with_output_gain(0.01);
    let mlp = cfg.init(&device, &mut StdRng::seed_from_u64(1));
    // Row layout: weight [in, out]; orthonormal columns (out ≤ in? no: 16 > 5) — check norms.
    let w0 = vec2(mlp.layers[0].weight.val()); // [5, 16]: torch [16, 5] with orthonormal columns
    let col_norm: f64 = (0..16).map(|o| f64::from(w0[o]).powi(2)).sum();
    assert!((col_norm - 2.0).abs() < 1e-4, "{col_norm}");
    let w1 = vec2(mlp.layers[1].weight.val()); // [16, 3]: torch [3, 16], orthonormal rows × 0.01
    let row_norm: f64 = (0..16).map(|i| f64::from(w1[i * 3]).powi(2)).sum();
    assert!((row_norm - 1e-4).abs() < 1e-8, "{row_norm}");
    for l in &mlp.layers {
        let b = l
            .bias
            .as_ref()
            .unwrap()
            .val()
            .into_data()
            .convert::<f32>()
            .try_into_vec::<f32>()
            .unwrap();
        assert!(b.iter().all(|&x| x == 0.0));
    }
    assert_eq!(mlp.activation, Activation::Tanh);
}

#[test]
fn fast_tanh_gradient_matches_one_minus_tanh_squared() {
    let (device, _) = select_device(None).unwrap();
    let ad = device.autodiff();
    let xs: Vec<f32> = (-40..40).map(|i| i as f32 * 0.13).collect();
    let x = Tensor::<2>::from_data(TensorData::new(xs.clone(), [8, 10]), &ad).require_grad();
    let y = pbrl_nn::tanh::tanh(x.clone());
    let ys = vec2(y.clone());
    let grads = (y * Tensor::<2>::ones([8, 10], &ad)).sum().backward();
    let g = vec2(x.grad(&grads).unwrap());
    for ((&x, &y), &g) in xs.iter().zip(&ys).zip(&g) {
        let t = f64::from(x).tanh();
        assert!((f64::from(y) - t).abs() < 1e-6, "tanh({x}) = {y}");
        assert!(
            (f64::from(g) - (1.0 - t * t)).abs() < 2e-6,
            "tanh'({x}) = {g}"
        );
    }
    // Against Burn's own tanh through autodiff.
    let x2 = Tensor::<2>::from_data(TensorData::new(xs, [8, 10]), &ad).require_grad();
    let grads2 = x2.clone().tanh().sum().backward();
    let g2 = vec2(x2.grad(&grads2).unwrap());
    for (a, b) in g.iter().zip(&g2) {
        assert!((a - b).abs() < 2e-6);
    }
}

#[test]
fn global_norm_clipping_matches_a_direct_computation() {
    let (device, _) = select_device(None).unwrap();
    let ad = device.autodiff();
    let mlp = MlpConfig::new(vec![4, 8, 2]).init(&ad, &mut StdRng::seed_from_u64(2));
    let x = Tensor::<2>::from_data(
        TensorData::new(
            (0..12).map(|i| i as f32 * 0.3 - 1.0).collect::<Vec<_>>(),
            [3, 4],
        ),
        &ad,
    );
    let loss = (mlp.forward(x) * 10.0).powi_scalar(2).sum();
    let mut grads = GradientsParams::from_grads(loss.backward(), &mlp);
    // Direct: every gradient, concatenated.
    let all = all_grads(&mlp, &grads);
    let direct: f64 = all
        .iter()
        .map(|&g| f64::from(g).powi(2))
        .sum::<f64>()
        .sqrt();
    let max_norm = 0.5;
    assert!(
        direct > 1.0,
        "the test needs a norm above the limit: {direct}"
    );
    let norm = clip_grad_norm(&mlp, &mut grads, max_norm);
    assert!((norm - direct).abs() < 1e-6 * direct);
    let clipped = all_grads(&mlp, &grads);
    let coef = max_norm / (direct + 1e-6);
    for (c, g) in clipped.iter().zip(&all) {
        assert!((f64::from(*c) - coef * f64::from(*g)).abs() < 1e-6 * f64::from(g.abs()).max(1e-3));
    }
    let after: f64 = clipped
        .iter()
        .map(|&g| f64::from(g).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!((after - max_norm).abs() < 1e-5, "{after}");
    // Below the limit nothing changes.
    let before = clipped.clone();
    clip_grad_norm(&mlp, &mut grads, 10.0);
    let again = all_grads(&mlp, &grads);
    assert_eq!(again, before);
    let _ = mlp.num_params();
}

/// Every parameter of an MLP, concatenated in layer order (weight, then bias).
fn all_params(mlp: &pbrl_nn::Mlp) -> Vec<f32> {
    let mut all = Vec::new();
    for l in &mlp.layers {
        all.extend(pbrl_nn::floats(l.weight.val()));
        all.extend(pbrl_nn::floats(l.bias.as_ref().unwrap().val()));
    }
    all
}

#[test]
fn host_adam_follows_burns_adam_after_global_norm_clipping() {
    let (device, _) = select_device(None).unwrap();
    let ad = device.autodiff();
    let mut rng = StdRng::seed_from_u64(4);
    let mlp = MlpConfig::new(vec![6, 32, 32, 3]).init(&ad, &mut rng);
    let x = Tensor::<2>::from_data(
        TensorData::new(
            (0..48).map(|i| (i as f32 * 0.37).sin() * 3.0).collect(),
            [8, 6],
        ),
        &ad,
    );
    let loss = |m: &pbrl_nn::Mlp| m.forward(x.clone()).powi_scalar(2).sum();
    // Three settings: clipping active (a small max norm), clipping inactive, no clipping.
    for max_norm in [Some(0.05), Some(1e6), None] {
        let (mut a, mut b) = (mlp.clone(), mlp.clone());
        let mut burn_adam = pbrl_nn::optim::adam(1e-5).init();
        let mut host = pbrl_nn::host_adam::HostAdam::new(1e-5);
        for step in 0..5 {
            let lr = 1e-2 / (step + 1) as f64;
            let mut ga = GradientsParams::from_grads(loss(&a).backward(), &a);
            let norm_a = match max_norm {
                Some(m) => clip_grad_norm(&a, &mut ga, m),
                None => f64::NAN,
            };
            a = burn_adam.step(lr, a, ga);
            let gb = GradientsParams::from_grads(loss(&b).backward(), &b);
            let (nb, norm_b) = host.step(lr, b, gb, max_norm);
            b = nb;
            if max_norm.is_some() {
                assert!(
                    (norm_a - norm_b).abs() <= 1e-6 * norm_a,
                    "norms {norm_a} {norm_b}"
                );
            }
            let (pa, pb) = (all_params(&a), all_params(&b));
            let worst = pa
                .iter()
                .zip(&pb)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0f32, f32::max);
            assert!(
                worst < 2e-6,
                "max_norm {max_norm:?} step {step}: |Δθ| {worst}"
            );
        }
        // The steps moved the parameters (the comparison is not of two idle optimisers).
        let moved = all_params(&mlp)
            .iter()
            .zip(&all_params(&b))
            .map(|(x, y)| (x - y).abs())
            .fold(0.0f32, f32::max);
        assert!(moved > 1e-3, "max_norm {max_norm:?}: moved {moved}");
        // Still trainable: the updated parameters require gradients.
        assert!(b.layers[0].weight.val().is_require_grad());
    }
}

#[test]
fn host_tanh_leaves_a_shared_input_untouched() {
    // The custom tanh computes in its input's buffer when nothing else holds it; here the
    // input is also used afterwards, so it must be copied, and both uses must see their values.
    let (device, _) = select_device(None).unwrap();
    let ad = device.clone().autodiff();
    let xs: Vec<f32> = (0..12).map(|i| i as f32 * 0.4 - 2.0).collect();
    let x = Tensor::<2>::from_data(TensorData::new(xs.clone(), [3, 4]), &ad).require_grad();
    let y = pbrl_nn::tanh::tanh(x.clone());
    let z = y.clone() * 3.0 + x.clone();
    assert_eq!(vec2(x.clone()), xs, "the input changed under the tanh");
    let zs = vec2(z.clone());
    let grads = z.sum().backward();
    let g = vec2(x.grad(&grads).unwrap());
    for (((&x, &y), &z), &g) in xs.iter().zip(&vec2(y)).zip(&zs).zip(&g) {
        let t = f64::from(x).tanh();
        assert!((f64::from(y) - t).abs() < 1e-6, "tanh({x}) = {y}");
        assert!((f64::from(z) - (3.0 * t + f64::from(x))).abs() < 1e-5);
        assert!(
            (f64::from(g) - (3.0 * (1.0 - t * t) + 1.0)).abs() < 1e-5,
            "d/dx at {x}: {g}"
        );
    }
    // Untracked (inference) on the plain device: the same values.
    let plain = Tensor::<2>::from_data(TensorData::new(xs.clone(), [3, 4]), &device);
    let kept = plain.clone();
    let yp = vec2(pbrl_nn::tanh::tanh(plain));
    assert_eq!(vec2(kept), xs);
    for (&x, &y) in xs.iter().zip(&yp) {
        assert!((f64::from(y) - f64::from(x).tanh()).abs() < 1e-6);
    }
}

#[test]
fn mlp_forward_and_gradients_match_burns_linear_layers() {
    // `Mlp::forward` routes each layer through one `linear` operation on a CPU backend; the
    // outputs and every gradient must be those of Burn's own `Linear::forward`.
    let (device, _) = select_device(None).unwrap();
    let ad = device.autodiff();
    // torch-default init: non-zero biases.
    let mlp =
        MlpConfig::new(vec![5, 16, 16, 3]).init_torch_default(&ad, &mut StdRng::seed_from_u64(4));
    let xs: Vec<f32> = (0..35).map(|i| (i as f32 * 0.37).sin()).collect();
    let x = || Tensor::<2>::from_data(TensorData::new(xs.clone(), [7, 5]), &ad).require_grad();
    let weights: Vec<f32> = (0..21).map(|i| (i as f32 * 0.61).cos()).collect();
    let w = Tensor::<2>::from_data(TensorData::new(weights, [7, 3]), &ad);

    let x1 = x();
    let out1 = mlp.forward(x1.clone());
    let g1 = (out1.clone() * w.clone()).sum().backward();

    let x2 = x();
    let mut h = x2.clone();
    for (i, layer) in mlp.layers.iter().enumerate() {
        h = layer.forward(h);
        if i + 1 < mlp.layers.len() {
            h = pbrl_nn::tanh::tanh(h);
        }
    }
    let g2 = (h.clone() * w).sum().backward();

    let close = |a: &[f32], b: &[f32], what: &str| {
        assert_eq!(a.len(), b.len());
        for (i, (x, y)) in a.iter().zip(b).enumerate() {
            assert!(
                (x - y).abs() <= 1e-6 * (1.0 + y.abs()),
                "{what}[{i}]: {x} vs {y}"
            );
        }
    };
    close(&vec2(out1), &vec2(h), "output");
    close(
        &vec2(x1.grad(&g1).unwrap()),
        &vec2(x2.grad(&g2).unwrap()),
        "input gradient",
    );
    close(
        &all_grads(&mlp, &GradientsParams::from_grads(g1, &mlp)),
        &all_grads(&mlp, &GradientsParams::from_grads(g2, &mlp)),
        "parameter gradient",
    );
}

#[test]
fn dot_constant_hands_back_its_constant_as_the_gradient() {
    let (device, _) = select_device(None).unwrap();
    let ad = device.autodiff();
    let xs: Vec<f32> = (0..6).map(|i| i as f32 - 2.5).collect();
    let d: Vec<f32> = (0..6).map(|i| (i as f32 * 0.7).sin()).collect();
    let x = Tensor::<2>::from_data(TensorData::new(xs.clone(), [2, 3]), &ad).require_grad();
    let y = pbrl_nn::surrogate::dot_constant(x.clone(), d.clone());
    let want: f64 = xs.iter().zip(&d).map(|(&x, &d)| f64::from(x * d)).sum();
    let got = f64::from(pbrl_nn::floats(y.clone())[0]);
    assert!((got - want).abs() < 1e-6, "{got} vs {want}");
    // Scaled downstream (the seed reaching it is not 1) and used twice.
    let grads = (y * 3.0 + pbrl_nn::surrogate::dot_constant(x.clone(), d.clone())).backward();
    let g = vec2(x.grad(&grads).unwrap());
    for (g, d) in g.iter().zip(&d) {
        assert!((g - 4.0 * d).abs() < 1e-6, "{g} vs 4·{d}");
    }
}
