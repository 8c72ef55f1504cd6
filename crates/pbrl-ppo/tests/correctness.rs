//! PPO's pieces against closed forms, hand computations and finite differences.

use burn::module::Param;
use burn::optim::GradientsParams;
use burn::tensor::{Device, Int, Tensor, TensorData};
use pbrl_envs::wrappers::RecordEpisodeStatistics;
use pbrl_envs::{Env, make};
use pbrl_nn::surrogate::dot_constant;
use pbrl_ppo::agent::{ActionBatch, ActionSpec, Agent, Evaluated, HostAgent, LN_SQRT_2PI};
use pbrl_ppo::config::PpoConfig;
use pbrl_ppo::gae::gae;
use pbrl_ppo::loss::{Targets, host_loss_head, normalize_advantages};
use pbrl_ppo::ppo::StepStats;
use pbrl_ppo::{Ppo, RewardSource};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

/// The reference: CleanRL's loss term by term in Burn tensor operations, differentiated by
/// Burn's autodiff. The learner computes it once, on the host ([`host_loss_head`]).
/// The loss and its parts (each a one-element tensor), and the ratios for the statistics.
#[derive(Debug, Clone)]
struct LossParts {
    loss: Tensor<1>,
    pg_loss: Tensor<1>,
    v_loss: Tensor<1>,
    entropy: Tensor<1>,
    logratio: Tensor<1>,
}

/// `loss = pg_loss − ent_coef · entropy + vf_coef · v_loss` with
/// - the clipped surrogate `pg_loss = mean(max(−A·r, −A·clip(r, 1 − ε, 1 + ε)))`,
/// - the value loss `0.5 · mean(max((V − R)², (V_old + clip(V − V_old, −ε, ε) − R)²))` when
///   `clip_vloss`, else `0.5 · mean((V − R)²)`,
/// - the mean entropy of the policy.
fn ppo_loss(ev: Evaluated, t: &Targets, cfg: &PpoConfig) -> LossParts {
    let c = cfg.clip_coef;
    let device = ev.logprob.device();
    let vec1 = |v: &[f32]| Tensor::<1>::from_data(TensorData::new(v.to_vec(), [v.len()]), &device);
    let (old_logprob, advantages) = (vec1(&t.old_logprob), vec1(&t.advantages));
    let (returns, old_values) = (vec1(&t.returns), vec1(&t.old_values));
    let logratio = ev.logprob - old_logprob;
    let ratio = logratio.clone().exp();
    let pg1 = advantages.clone().neg() * ratio.clone();
    let pg2 = advantages.neg() * ratio.clamp(1.0 - c, 1.0 + c);
    let pg_loss = pg1.max_pair(pg2).mean();

    let v = ev.value;
    let unclipped = (v.clone() - returns.clone()).powi_scalar(2);
    let v_loss = if cfg.clip_vloss {
        let clipped = old_values.clone() + (v - old_values).clamp(-c, c);
        let clipped = (clipped - returns).powi_scalar(2);
        unclipped.max_pair(clipped).mean().mul_scalar(0.5)
    } else {
        unclipped.mean().mul_scalar(0.5)
    };
    let entropy = ev.entropy.mean();
    let loss = pg_loss.clone() - entropy.clone().mul_scalar(cfg.ent_coef)
        + v_loss.clone().mul_scalar(cfg.vf_coef);
    LossParts {
        loss,
        pg_loss,
        v_loss,
        entropy,
        logratio,
    }
}

/// The learner's loss scalars and parameter gradients: the host head on the networks'
/// outputs, its gradient back-propagated through Burn's graph as `Σ outputs · ∂L/∂outputs`
/// (what `pbrl_nn::nets` does on a backend without the host pass).
fn loss_gradients(
    agent: &Agent,
    obs: Tensor<2>,
    actions: &[f32],
    targets: &Targets,
    cfg: &PpoConfig,
) -> (StepStats, GradientsParams) {
    let out = agent.actor.forward(obs.clone());
    let value = agent.critic.forward(obs);
    let log_std = agent.log_std.as_ref().map(|p| floats(p.val()));
    let head = host_loss_head(
        agent.spec(),
        &floats(out.clone()),
        &floats(value.clone()),
        log_std.as_deref(),
        actions,
        targets,
        cfg,
    );
    let mut surrogate = dot_constant(out, head.d_out) + dot_constant(value, head.d_value);
    if let Some(p) = &agent.log_std {
        surrogate = surrogate + dot_constant(p.val(), head.d_log_std);
    }
    let stats = StepStats {
        loss: head.loss,
        policy_loss: head.pg_loss,
        value_loss: head.v_loss,
        entropy: head.entropy,
        logratio: head.logratio,
    };
    (
        stats,
        GradientsParams::from_grads(surrogate.backward(), agent),
    )
}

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

/// An update through `pbrl_nn::nets` moves the agent as CleanRL's step would: after one
/// gradient step at a small learning rate the loss (recomputed by the tensor reference) falls.
#[test]
fn a_gradient_step_through_the_seam_lowers_the_loss() {
    let ad = device().autodiff();
    for spec in [
        ActionSpec::Discrete { n: 3 },
        ActionSpec::Continuous { dim: 2 },
    ] {
        let start = agent(spec, 5, -0.3, &ad);
        let mut nets = start.clone().nets(1e-5, &device());
        let mut rng = StdRng::seed_from_u64(11);
        let b = 24;
        let obs = random_obs(&mut rng, b, 5);
        let actions: Vec<f32> = match spec {
            ActionSpec::Discrete { n } => (0..b).map(|i| (i % n) as f32).collect(),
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
        let cfg = PpoConfig::cleanrl_discrete();
        let obs_t = Tensor::<2>::from_data(TensorData::new(obs.clone(), [b, 5]), &ad);
        let batch = ActionBatch::from_floats(spec, &actions, &ad);
        let loss =
            |a: &Agent| floats(ppo_loss(a.evaluate(obs_t.clone(), &batch), &targets, &cfg).loss)[0];
        let before = loss(&start);
        let step =
            pbrl_ppo::ppo::gradient_step(&mut nets, spec, &obs, &actions, &targets, &cfg, 1e-3);
        assert!(
            (step.loss - before as f64).abs() < 1e-5,
            "{spec:?}: step loss {} vs {before}",
            step.loss
        );
        let after = loss(&Agent::from_nets(&nets));
        assert!(after < before, "{spec:?}: loss {before} → {after}");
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
