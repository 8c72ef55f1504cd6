//! `cargo xtask bench cell [--task ID] [--epsilon E] [--no-baseline] [--backend NAME]`: the wall time of one full
//! paper cell (Algorithm 1 with the paper's numbers, seed 0), to project the study's cost. An
//! ε > 0 cell runs as the first of its seed group (fresh training environment): the cost is
//! the same, the numbers are not those of a study's cell.

use pbrl_study::cell::run_cell;
use pbrl_study::config::{CellSpec, Protocol};
use pbrl_study::task::TaskConfig;
use std::time::Instant;

/// mimalloc, as `pbrl` itself uses (see the workspace's Cargo.toml).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() {
    if !pbrl_nn::bench_args::measuring() {
        return;
    }
    let args = pbrl_nn::bench_args::BenchArgs::from_env();
    let id = args.value("--task").unwrap_or_else(|| "CartPole-v1".into());
    let epsilon: f64 = args.parse_or("--epsilon", 0.0);
    let baseline = !args.flag("--no-baseline");
    let task =
        TaskConfig::paper(&id).unwrap_or_else(|| panic!("--task {id}: not a task of the paper"));
    let (device, info) = args.device();
    let start = Instant::now();
    let mut last = String::new();
    let spec = CellSpec {
        baseline,
        ..CellSpec::new(task, 0, epsilon, Protocol::Paper)
    };
    let result = run_cell(&spec, None, &device, &mut |p: &str| {
        if p.split(':').next() != last.split(':').next() {
            eprintln!("[{:>6.0} s] {p}", start.elapsed().as_secs_f64());
        }
        last = p.to_string();
    })
    .unwrap();
    let secs = start.elapsed().as_secs_f64();
    let final_eval = |agent: &str| result.evals_of(agent).last().map(|r| r.eval.mean);
    println!(
        "{id} paper cell (ε = {epsilon}, seed 0, backend {}{}): {secs:.0} s; final evaluation PbRL {:?}, baseline {:?}; \
         last reward-model accuracy {:.3}",
        info.backend,
        if baseline {
            ", with the task-reward baseline"
        } else {
            ""
        },
        final_eval("pbrl"),
        final_eval("baseline"),
        result
            .outer
            .last()
            .map_or(f64::NAN, |o| o.report.best_val_accuracy)
    );
}
