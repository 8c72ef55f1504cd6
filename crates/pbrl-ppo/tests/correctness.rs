//! PPO's pieces against closed forms, hand computations and finite differences.

use burn::module::Param;
use burn::tensor::{Device, Int, Tensor, TensorData};
use pbrl_envs::wrappers::RecordEpisodeStatistics;
use pbrl_envs::{Env, make};
use pbrl_nn::host_adam::{HostAdam, Optimizer};
use pbrl_ppo::agent::{ActionBatch, ActionSpec, Agent, HostAgent, LN_SQRT_2PI};
use pbrl_ppo::gae::gae;
use pbrl_ppo::host_step::HostNets;
use pbrl_ppo::loss::{Targets, normalize_advantages, ppo_loss};
use pbrl_ppo::ppo::{gradient_step, loss_gradients};
use pbrl_ppo::{Ppo, PpoConfig, RewardSource};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

fn device() -> Device {
    pbrl_nn::select_device(None).unwrap().0
}

use pbrl_nn::floats;

fn random_obs(rng: &mut StdRng, b: usize, d: usize) -> Vec<f32> {
    (0..b * d).map(|_| rng.random_range(-2.0..2.0)).collect()
}

fn agent(spec: ActionSpec, obs_dim: usize, log_std: f64, device: &Device) -> Agent {
    // Large output gains so that the policy is far from uniform and the test is sharp.
    Agent::new(
        obs_dim,
        spec,
        &[16, 16],
        1.0,
        1.0,
        log_std,
        device,
        &mut StdRng::seed_from_u64(9),
    )
}

#[test]
fn categorical_log_prob_and_entropy_match_closed_forms() {
    let d = device();
    let a = agent(ActionSpec::Discrete { n: 3 }, 4, 0.0, &d);
    let mut rng = StdRng::seed_from_u64(1);
    let obs = random_obs(&mut rng, 8, 4);
    let actions: Vec<i64> = (0..8).map(|i| i % 3).collect();
    let t = Tensor::<2>::from_data(TensorData::new(obs.clone(), [8, 4]), &d);
    let logits = floats(a.actor.forward(t.clone()));
    let ev = a.evaluate(
        t,
        &ActionBatch::Discrete(Tensor::<1, Int>::from_data(
            TensorData::new(actions.clone(), [8]),
            &d,
        )),
    );
    let (lp, ent) = (floats(ev.logprob), floats(ev.entropy));
    for i in 0..8 {
        let l: Vec<f64> = logits[i * 3..i * 3 + 3].iter().map(|&x| x as f64).collect();
        let lse = l.iter().map(|x| x.exp()).sum::<f64>().ln();
        let want_lp = l[actions[i] as usize] - lse;
        let want_ent: f64 = -l.iter().map(|x| (x - lse).exp() * (x - lse)).sum::<f64>();
        assert!(
            (lp[i] as f64 - want_lp).abs() < 1e-5,
            "{} vs {want_lp}",
            lp[i]
        );
        assert!(
            (ent[i] as f64 - want_ent).abs() < 1e-5,
            "{} vs {want_ent}",
            ent[i]
        );
    }
}

#[test]
fn gaussian_log_prob_and_entropy_match_closed_forms() {
    let d = device();
    let a = agent(ActionSpec::Continuous { dim: 2 }, 3, -0.7, &d);
    let mut rng = StdRng::seed_from_u64(2);
    let obs = random_obs(&mut rng, 5, 3);
    let acts: Vec<f32> = (0..10).map(|_| rng.random_range(-1.5..1.5)).collect();
    let t = Tensor::<2>::from_data(TensorData::new(obs, [5, 3]), &d);
    let means = floats(a.actor.forward(t.clone()));
    let ev = a.evaluate(
        t,
        &ActionBatch::Continuous(Tensor::<2>::from_data(
            TensorData::new(acts.clone(), [5, 2]),
            &d,
        )),
    );
    let (lp, ent) = (floats(ev.logprob), floats(ev.entropy));
    let sigma = (-0.7f64).exp();
    for i in 0..5 {
        let mut want = 0.0;
        for j in 0..2 {
            let z = (acts[i * 2 + j] as f64 - means[i * 2 + j] as f64) / sigma;
            want += -0.5 * z * z - sigma.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln();
        }
        assert!((lp[i] as f64 - want).abs() < 1e-5, "{} vs {want}", lp[i]);
        let want_ent = 2.0 * (0.5 + 0.5 * (2.0 * std::f64::consts::PI).ln() + sigma.ln());
        assert!((ent[i] as f64 - want_ent).abs() < 1e-5);
    }
    assert!((LN_SQRT_2PI - (2.0 * std::f64::consts::PI).sqrt().ln()).abs() < 1e-15);
}

#[test]
fn host_agent_matches_the_burn_forward_pass_and_its_log_probs() {
    let d = device();
    for spec in [
        ActionSpec::Discrete { n: 3 },
        ActionSpec::Continuous { dim: 2 },
    ] {
        let a = agent(spec, 5, -0.3, &d);
        let host = HostAgent::from_agent(&a, spec);
        let mut rng = StdRng::seed_from_u64(3);
        let obs = random_obs(&mut rng, 6, 5);
        let t = Tensor::<2>::from_data(TensorData::new(obs.clone(), [6, 5]), &d);
        let out = floats(a.actor.forward(t.clone()));
        let val = floats(a.value(t.clone()));
        let k = spec.actor_outputs();
        let mut acted = Vec::new();
        for i in 0..6 {
            let o = &obs[i * 5..i * 5 + 5];
            for (x, y) in host.actor_out(o).iter().zip(&out[i * k..(i + 1) * k]) {
                assert!((x - y).abs() < 1e-5, "{x} vs {y}");
            }
            assert!((host.value(o) - val[i]).abs() < 1e-5);
            acted.push(host.act(o, false, &mut rng));
        }
        let batch = match spec {
            ActionSpec::Discrete { .. } => ActionBatch::Discrete(Tensor::<1, Int>::from_data(
                TensorData::new(
                    acted
                        .iter()
                        .map(|a| match a.action {
                            pbrl_envs::Action::Discrete(i) => i,
                            _ => unreachable!(),
                        })
                        .collect::<Vec<i64>>(),
                    [6],
                ),
                &d,
            )),
            ActionSpec::Continuous { dim } => ActionBatch::Continuous(Tensor::<2>::from_data(
                TensorData::new(
                    acted
                        .iter()
                        .flat_map(|a| match &a.action {
                            pbrl_envs::Action::Continuous(v) => {
                                v.iter().map(|&x| x as f32).collect::<Vec<_>>()
                            }
                            _ => unreachable!(),
                        })
                        .collect::<Vec<f32>>(),
                    [6, dim],
                ),
                &d,
            )),
        };
        let lp = floats(a.evaluate(t, &batch).logprob);
        for (x, y) in acted.iter().zip(&lp) {
            assert!(
                (x.logprob - y).abs() < 2e-5,
                "{spec:?}: host {} vs burn {y}",
                x.logprob
            );
        }
    }
}

/// One environment, five steps; the episode ends (terminated) after step 1 and (truncated)
/// after step 4, the last. CleanRL does not bootstrap the truncation; the switch does.
#[test]
fn gae_matches_a_hand_computation_with_terminations_and_truncations() {
    let (g, l) = (0.9f64, 0.8f64);
    let r = [1.0f32, 2.0, 0.5, -1.0, 3.0];
    let v = [0.4f32, 0.3, 0.2, 0.1, 0.6];
    // dones[t]: episode ended before step t. Step 1 terminated → dones[2] = 1.
    let dones = [0.0f32, 0.0, 1.0, 0.0, 0.0];
    let next_done = [1.0f32]; // step 4 ended an episode (by truncation)
    let next_value = [5.0f32]; // value of the next episode's first obs: must not leak in
    let none = [None; 5];
    let (adv, ret) = gae(&r, &v, &dones, &none, &next_value, &next_done, 1, g, l);
    // By hand, backwards. t = 4: nonterminal 0.
    let d4 = 3.0 - 0.6;
    let a4 = d4;
    let d3 = -1.0 + g * 0.6 - 0.1;
    let a3 = d3 + g * l * a4;
    let d2 = 0.5 + g * 0.1 - 0.2;
    let a2 = d2 + g * l * a3;
    // t = 1: the next obs starts a new episode (dones[2] = 1).
    let d1 = 2.0 - 0.3;
    let a1 = d1;
    let d0 = 1.0 + g * 0.3 - 0.4;
    let a0 = d0 + g * l * a1;
    let want = [a0, a1, a2, a3, a4];
    for i in 0..5 {
        assert!(
            (adv[i] as f64 - want[i]).abs() < 1e-6,
            "adv[{i}] {} vs {}",
            adv[i],
            want[i]
        );
        assert!((ret[i] as f64 - (want[i] + v[i] as f64)).abs() < 1e-6);
    }
    // Bootstrapping the truncation with V(final obs) = 2.0 changes only the last episode.
    let mut tv = [None; 5];
    tv[4] = Some(2.0f32);
    let (adv2, _) = gae(&r, &v, &dones, &tv, &next_value, &next_done, 1, g, l);
    let a4b = 3.0 + g * 2.0 - 0.6;
    let a3b = d3 + g * l * a4b;
    let a2b = d2 + g * l * a3b;
    let want2 = [a0, a1, a2b, a3b, a4b];
    for i in 0..5 {
        assert!(
            (adv2[i] as f64 - want2[i]).abs() < 1e-6,
            "bootstrapped adv[{i}]"
        );
    }
    // Two environments interleaved (index t·N + e) give each its own chain.
    let r2: Vec<f32> = r.iter().flat_map(|&x| [x, 0.0]).collect();
    let v2: Vec<f32> = v.iter().flat_map(|&x| [x, 0.0]).collect();
    let d2_: Vec<f32> = dones.iter().flat_map(|&x| [x, 0.0]).collect();
    let (adv3, _) = gae(
        &r2,
        &v2,
        &d2_,
        &[None; 10],
        &[5.0, 0.0],
        &[1.0, 0.0],
        2,
        g,
        l,
    );
    for i in 0..5 {
        assert!((adv3[2 * i] - adv[i]).abs() < 1e-6);
        assert_eq!(adv3[2 * i + 1], 0.0);
    }
}

/// The gradient of the full PPO loss (clipped surrogate with some ratios outside the clip
/// range, clipped value loss, entropy) against central finite differences, both ways it is
/// computed: Burn's autodiff through [`ppo_loss`] (what a GPU backend runs), and the host loss
/// head back-propagated through the networks ([`loss_gradients`] on a CPU backend). The two
/// must also agree with each other on every parameter, and on the loss's scalars.
#[test]
fn ppo_loss_gradients_match_finite_differences() {
    let d = device();
    let ad = d.clone().autodiff();
    for (spec, clip_vloss) in [
        (ActionSpec::Discrete { n: 3 }, true),
        (ActionSpec::Continuous { dim: 2 }, true),
        (ActionSpec::Continuous { dim: 2 }, false),
    ] {
        let a = agent(spec, 4, -0.2, &ad);
        let mut rng = StdRng::seed_from_u64(5);
        let b = 16;
        let obs = Tensor::<2>::from_data(TensorData::new(random_obs(&mut rng, b, 4), [b, 4]), &ad);
        let action_floats: Vec<f32> = match spec {
            ActionSpec::Discrete { n } => (0..b).map(|i| (i % n) as f32).collect(),
            ActionSpec::Continuous { dim } => (0..b * dim)
                .map(|_| rng.random_range(-1.0f32..1.0))
                .collect(),
        };
        let actions = ActionBatch::from_floats(spec, &action_floats, &ad);
        let ev = a.evaluate(obs.clone(), &actions);
        let lp0 = floats(ev.logprob.clone());
        let v0 = floats(ev.value.clone());
        let targets = Targets {
            // Offsets of ±0.5 put some ratios beyond 1 ± 0.2, and some values beyond the
            // value clip.
            old_logprob: lp0
                .iter()
                .map(|&x| x + rng.random_range(-0.5f32..0.5))
                .collect(),
            advantages: normalize_advantages(
                &(0..b)
                    .map(|_| rng.random_range(-1.0f32..1.0))
                    .collect::<Vec<_>>(),
            ),
            returns: (0..b).map(|_| rng.random_range(-1.0f32..1.0)).collect(),
            old_values: v0
                .iter()
                .map(|&x| x + rng.random_range(-0.5f32..0.5))
                .collect(),
        };
        let cfg = PpoConfig {
            ent_coef: 0.05,
            clip_vloss,
            ..PpoConfig::cleanrl_discrete()
        };
        let loss_of = |agent: &Agent| -> f64 {
            floats(ppo_loss(agent.evaluate(obs.clone(), &actions), &targets, &cfg).loss)[0] as f64
        };
        let parts = ppo_loss(ev, &targets, &cfg);
        let grads = parts.loss.clone().backward();
        let (host_stats, host_grads) =
            loss_gradients(&a, obs.clone(), &action_floats, &targets, &cfg);
        // The host head's scalars are the tensor loss's.
        let close = |x: f64, y: f64| (x - y).abs() <= 1e-5 * (1.0 + y.abs());
        for (what, host, burn) in [
            ("loss", host_stats.loss, floats(parts.loss)[0]),
            ("pg_loss", host_stats.policy_loss, floats(parts.pg_loss)[0]),
            ("v_loss", host_stats.value_loss, floats(parts.v_loss)[0]),
            ("entropy", host_stats.entropy, floats(parts.entropy)[0]),
        ] {
            assert!(
                close(host, burn as f64),
                "{spec:?} {what}: host {host} vs tensors {burn}"
            );
        }
        for (h, t) in host_stats.logratio.iter().zip(floats(parts.logratio)) {
            assert!(close(*h as f64, t as f64), "log-ratio {h} vs {t}");
        }
        // Every parameter's gradient, host head against tensor loss.
        let compare = |name: &str, burn: Vec<f32>, host: Vec<f32>| {
            assert_eq!(burn.len(), host.len(), "{name}");
            let scale = burn.iter().fold(0f32, |m, g| m.max(g.abs())) as f64;
            for (i, (b, h)) in burn.iter().zip(&host).enumerate() {
                assert!(
                    (*b as f64 - *h as f64).abs() <= 1e-5 * (1.0 + scale),
                    "{spec:?} {name}[{i}]: tensor loss {b} vs host head {h}"
                );
            }
        };
        for (i, l) in a.actor.layers.iter().chain(&a.critic.layers).enumerate() {
            let w = l.weight.val();
            compare(
                &format!("layer {i} weight"),
                floats(w.grad(&grads).expect("gradient")),
                floats(host_grads.get::<2>(l.weight.id).expect("gradient")),
            );
            let bias = l.bias.as_ref().expect("bias");
            compare(
                &format!("layer {i} bias"),
                floats(bias.val().grad(&grads).expect("gradient")),
                floats(host_grads.get::<1>(bias.id).expect("gradient")),
            );
        }
        if let Some(ls) = &a.log_std {
            compare(
                "log_std",
                floats(ls.val().grad(&grads).expect("gradient")),
                floats(host_grads.get::<1>(ls.id).expect("gradient")),
            );
        }
        // Entries of the actor's first and last weights and the critic's first weight against
        // finite differences.
        let layers: [(&str, WeightOf); 3] = [
            ("actor.0", |a| &mut a.actor.layers[0].weight),
            ("actor.2", |a| &mut a.actor.layers[2].weight),
            ("critic.0", |a| &mut a.critic.layers[0].weight),
        ];
        let mut checked = 0;
        for (name, get) in layers {
            let mut probe = a.clone();
            let p = get(&mut probe).val();
            let g = floats(p.grad(&grads).expect("gradient"));
            let g_host = floats(host_grads.get::<2>(get(&mut probe).id).expect("gradient"));
            let base = floats(p.clone().inner());
            let shape = p.dims();
            for idx in [0usize, 5, 11] {
                let h = 1e-2f32;
                let at = |delta: f32| {
                    let mut w = base.clone();
                    w[idx] += delta;
                    let mut q = a.clone();
                    *get(&mut q) =
                        Param::from_tensor(Tensor::<2>::from_data(TensorData::new(w, shape), &ad));
                    loss_of(&q)
                };
                let fd = (at(h) - at(-h)) / (2.0 * h as f64);
                let tol = 2e-3 + 2e-2 * fd.abs();
                for (how, g) in [("autodiff", g[idx]), ("host head", g_host[idx])] {
                    assert!(
                        (g as f64 - fd).abs() < tol,
                        "{spec:?} {name}[{idx}]: {how} {g} vs fd {fd}"
                    );
                }
                checked += usize::from(fd.abs() > 1e-4);
            }
        }
        assert!(
            checked >= 5,
            "{spec:?}: too few non-zero gradients checked ({checked})"
        );
    }
}

#[test]
fn host_gradient_steps_are_the_burn_paths_bit_for_bit() {
    let ad = device().autodiff();
    for spec in [
        ActionSpec::Discrete { n: 3 },
        ActionSpec::Continuous { dim: 2 },
    ] {
        let start = agent(spec, 5, -0.3, &ad);
        let mut burn_agent = start.clone();
        let mut host = HostNets::from_agent(&start).expect("tanh networks with biases");
        let mut burn_optim = Optimizer::adam(1e-5, &ad);
        let mut host_adam = HostAdam::new(1e-5);
        // A small max_grad_norm, so that the clipping is active.
        let cfg = PpoConfig {
            max_grad_norm: 0.05,
            ..PpoConfig::cleanrl_discrete()
        };
        let mut rng = StdRng::seed_from_u64(11);
        for step in 0..5 {
            let b = 24;
            let obs = random_obs(&mut rng, b, 5);
            let actions: Vec<f32> = match spec {
                ActionSpec::Discrete { n } => (0..b).map(|i| ((i + step) % n) as f32).collect(),
                ActionSpec::Continuous { dim } => (0..b * dim)
                    .map(|_| rng.random_range(-1.0f32..1.0))
                    .collect(),
            };
            let targets = Targets {
                old_logprob: (0..b).map(|_| rng.random_range(-2.0f32..0.0)).collect(),
                advantages: normalize_advantages(
                    &(0..b)
                        .map(|_| rng.random_range(-1.0f32..1.0))
                        .collect::<Vec<_>>(),
                ),
                returns: (0..b).map(|_| rng.random_range(-1.0f32..1.0)).collect(),
                old_values: (0..b).map(|_| rng.random_range(-1.0f32..1.0)).collect(),
            };
            let lr = 3e-3;
            let obs_t = Tensor::<2>::from_data(TensorData::new(obs.clone(), [b, 5]), &ad);
            let (next, burn_stats) = gradient_step(
                burn_agent,
                &mut burn_optim,
                obs_t,
                &actions,
                &targets,
                &cfg,
                lr,
            );
            burn_agent = next;
            let host_stats = host.gradient_step(&mut host_adam, &obs, &actions, &targets, &cfg, lr);
            assert_eq!(
                host_stats.loss, burn_stats.loss,
                "{spec:?} step {step} loss"
            );
            assert_eq!(
                host_stats.logratio, burn_stats.logratio,
                "{spec:?} step {step}"
            );
            let written = host.write_into(start.clone());
            for (i, (h, b)) in written
                .actor
                .layers
                .iter()
                .chain(&written.critic.layers)
                .zip(
                    burn_agent
                        .actor
                        .layers
                        .iter()
                        .chain(&burn_agent.critic.layers),
                )
                .enumerate()
            {
                assert_eq!(
                    floats(h.weight.val()),
                    floats(b.weight.val()),
                    "{spec:?} step {step}: layer {i} weight"
                );
                assert_eq!(
                    floats(h.bias.as_ref().expect("bias").val()),
                    floats(b.bias.as_ref().expect("bias").val()),
                    "{spec:?} step {step}: layer {i} bias"
                );
            }
            if let (Some(h), Some(b)) = (&written.log_std, &burn_agent.log_std) {
                assert_eq!(floats(h.val()), floats(b.val()), "{spec:?} log_std");
            }
        }
        // The steps moved the parameters (the comparison is not of two untouched copies).
        assert_ne!(
            floats(burn_agent.actor.layers[0].weight.val()),
            floats(start.actor.layers[0].weight.val())
        );
    }
}

/// Picks one weight matrix of an agent.
type WeightOf = fn(&mut Agent) -> &mut Param<Tensor<2>>;

fn cartpole_envs(n: usize) -> Vec<Box<dyn Env>> {
    (0..n)
        .map(|_| {
            Box::new(RecordEpisodeStatistics::new(make("CartPole-v1").unwrap())) as Box<dyn Env>
        })
        .collect()
}

#[test]
fn same_seed_gives_identical_training_metrics() {
    let d = device();
    let cfg = PpoConfig {
        num_steps: 64,
        ..PpoConfig::cleanrl_discrete()
    };
    let run = |seed| {
        let mut ppo = Ppo::new(
            cfg.clone(),
            cartpole_envs(cfg.num_envs),
            seed,
            StdRng::seed_from_u64(seed),
            &d,
        )
        .unwrap();
        (0..3)
            .map(|_| {
                let l = ppo.iteration(&mut RewardSource::Env, cfg.learning_rate);
                (
                    l.stats.policy_loss,
                    l.stats.value_loss,
                    l.stats.entropy,
                    l.stats.approx_kl,
                    l.stats.clip_fraction,
                    l.stats.explained_variance,
                    l.episodes,
                )
            })
            .collect::<Vec<_>>()
    };
    let a = run(3);
    assert_eq!(format!("{a:?}"), format!("{:?}", run(3)));
    assert_ne!(format!("{a:?}"), format!("{:?}", run(4)));
}

#[test]
fn a_learned_reward_is_what_ppo_trains_on_and_true_returns_are_still_recorded() {
    let d = device();
    let cfg = PpoConfig {
        num_steps: 64,
        ..PpoConfig::cleanrl_discrete()
    };
    let mut calls = 0;
    let mut seen_rows = 0;
    let mut zero = |obs: &[f32], actions: &[pbrl_envs::Action]| {
        calls += 1;
        seen_rows += actions.len();
        assert_eq!(obs.len(), actions.len() * 4);
        vec![0.0; actions.len()]
    };
    let mut ppo = Ppo::new(
        cfg.clone(),
        cartpole_envs(cfg.num_envs),
        0,
        StdRng::seed_from_u64(0),
        &d,
    )
    .unwrap();
    let log = ppo.iteration(&mut RewardSource::Learned(&mut zero), cfg.learning_rate);
    assert_eq!((calls, seen_rows), (1, 256));
    // CartPole pays +1 per step: the recorded returns are the env's, not the zero reward's.
    assert!(
        !log.episodes.is_empty() && log.episodes.iter().all(|&(r, l)| r == l as f64 && r > 0.0)
    );
}

#[test]
fn bad_configuration_names_the_field() {
    let bad = PpoConfig {
        num_minibatches: 3,
        ..PpoConfig::cleanrl_discrete()
    };
    let e = bad.validate().unwrap_err().to_string();
    assert!(
        e.contains("ppo.num_minibatches") && e.contains("512"),
        "{e}"
    );
    let bad = PpoConfig {
        gamma: 1.5,
        ..PpoConfig::paper(false)
    };
    assert!(
        bad.validate()
            .unwrap_err()
            .to_string()
            .contains("ppo.gamma")
    );
    let paper = PpoConfig::paper(true);
    assert_eq!(
        (
            paper.learning_rate,
            paper.critic_output_gain,
            paper.minibatch_size()
        ),
        (1e-5, 0.1, 64)
    );
}

#[test]
fn save_and_load_restore_the_agent() {
    let d = device();
    let cfg = PpoConfig {
        num_steps: 32,
        ..PpoConfig::cleanrl_discrete()
    };
    let mut a = Ppo::new(
        cfg.clone(),
        cartpole_envs(4),
        0,
        StdRng::seed_from_u64(0),
        &d,
    )
    .unwrap();
    a.iteration(&mut RewardSource::Env, 1e-3);
    let path = std::env::temp_dir().join(format!("pbrl-agent-{}.bpk", std::process::id()));
    a.save(&path).unwrap();
    let mut b = Ppo::new(cfg, cartpole_envs(4), 99, StdRng::seed_from_u64(99), &d).unwrap();
    let obs = [0.01f32, -0.02, 0.03, 0.04];
    assert_ne!(
        a.host_agent().actor_out(&obs),
        b.host_agent().actor_out(&obs)
    );
    b.load(&path).unwrap();
    assert_eq!(
        a.host_agent().actor_out(&obs),
        b.host_agent().actor_out(&obs)
    );
    assert_eq!(a.host_agent().value(&obs), b.host_agent().value(&obs));
}
