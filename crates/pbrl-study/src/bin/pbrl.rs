//! The `pbrl` command: parses arguments, calls the library, reports errors on one line.

use anyhow::Result;
use clap::{Args, Parser, Subcommand};
use pbrl_study::env_cmd::{self, Start};
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(
    name = "pbrl",
    version,
    about = "Preference-based RL under corrupted preferences"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Inspect and run the registered environments.
    #[command(subcommand)]
    Env(EnvCommand),
}

#[derive(Subcommand, Debug)]
enum EnvCommand {
    /// List the registered Gymnasium ids with their spaces and time limits.
    List,
    /// Replay an action file and print one JSON object per line.
    Rollout(RolloutArgs),
}

#[derive(Args, Debug)]
struct RolloutArgs {
    /// Gymnasium id, e.g. CartPole-v1.
    #[arg(long)]
    env: String,
    /// Start from `reset(seed)`.
    #[arg(long, conflicts_with = "state", required_unless_present = "state")]
    seed: Option<u64>,
    /// Start from this full internal state (comma-separated; `pbrl env list` shows the layout).
    #[arg(long, allow_hyphen_values = true)]
    state: Option<String>,
    /// One action per line: an integer (discrete) or comma-separated floats (continuous).
    #[arg(long)]
    actions: PathBuf,
    /// Do not apply the registered time limit.
    #[arg(long)]
    no_time_limit: bool,
}

fn run(cli: Cli) -> Result<()> {
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    match cli.command {
        Command::Env(EnvCommand::List) => env_cmd::list(&mut out)?,
        Command::Env(EnvCommand::Rollout(a)) => {
            let start = match (a.seed, a.state) {
                (Some(seed), _) => Start::Seed(seed),
                (None, Some(s)) => Start::State(env_cmd::parse_state(&s)?),
                (None, None) => unreachable!("clap requires --seed or --state"),
            };
            env_cmd::rollout(&a.env, &start, &a.actions, !a.no_time_limit, &mut out)?;
        }
    }
    out.flush()?;
    Ok(())
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("pbrl: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
