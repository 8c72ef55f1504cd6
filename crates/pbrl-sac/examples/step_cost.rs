//! Prints the mean cost of a SAC training step over consecutive windows (a growing cost means
//! state accumulates across steps).
use pbrl_envs::make;
use pbrl_learner::RewardSource;
use pbrl_sac::{Sac, SacConfig};
use std::time::Instant;

fn main() {
    let (device, _) = pbrl_nn::select_device(None).unwrap();
    let cfg = SacConfig {
        learning_starts: 200,
        ..SacConfig::paper()
    };
    let mut sac = Sac::new(
        cfg,
        make("InvertedPendulum-v4").unwrap(),
        0,
        <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(0),
        &device,
    )
    .unwrap();
    for _ in 0..201 {
        sac.step(&mut RewardSource::Env);
    }
    for w in 0..6 {
        let t = Instant::now();
        for _ in 0..200 {
            sac.step(&mut RewardSource::Env);
        }
        if std::env::args().any(|a| a == "--eval") {
            let envs = (0..5)
                .map(|_| make("InvertedPendulum-v4").unwrap())
                .collect();
            let seeds: Vec<Option<u64>> = (0..5).map(Some).collect();
            let s = sac.evaluate(envs, &seeds, false);
            println!("  eval {:?}", s.lengths);
        }
        println!(
            "window {w}: {:.2} ms per training step",
            t.elapsed().as_secs_f64() * 1e3 / 200.0
        );
    }
}
