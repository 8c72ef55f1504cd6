"""The authors' own PbRL code run here, for issue 37 (docs/fidelity.md, "The authors' code, run here").

rl-project-f24/cmput655proj at 5db4862 is never committed: `prepare` exports it from a clone
(`git clone https://github.com/rl-project-f24/cmput655proj`) into a scratch folder and makes the
two edits the issue allows a local copy, each checked to apply exactly once:

- the corruption list `[0, 5, 20, 50]` of `run_subprocess` becomes `[0]` (the ε = 0 pass, which
  also trains the task-reward baseline, "Actual cp=0%");
- `seeds = list(range(num_seeds))` becomes the one seed in `AUTHORS_SEED`, so that each seed is a
  process of its own whose final returns and CPU time are its own (the script otherwise prints
  only the mean over its seeds).

`run` starts one such process at the README's settings of the reported runs
(`--batch-size 32 --total-timesteps_per_iteration 100000 --D 4`), on the CPU (`--no-cuda`),
with torch on one thread (`OMP_NUM_THREADS=1`, `MKL_NUM_THREADS=1`: a pbrl cell runs on one),
and appends a JSON line to OUT: the task, the seed, the two final returns the script writes to
its `summary_data/*.txt` (the mean over 20 evaluation episodes after the last PPO iteration),
and the process's wall seconds and CPU seconds (user + system, from `getrusage`).

    target/authors-venv/bin/python assets/fidelity/authors.py prepare REPO target/authors-code
    target/authors-venv/bin/python assets/fidelity/authors.py run target/authors-code \
        --env CartPole-v1 --seed 0 --out docs/fidelity/authors-runs.jsonl

(`target/authors-venv`: Python 3.10 with `assets/fidelity/requirements-authors-code.txt`.)
"""

import argparse
import glob
import json
import os
import resource
import shutil
import subprocess
import sys
import time

COMMIT = "5db4862"

# (file, text, replacement): the local copy's edits.
EDITS = [
    (
        script,
        "    corruption_percentages = [0, 5, 20, 50]\n",
        "    corruption_percentages = [0]  # pbrl issue 37: the eps = 0 pass only\n",
    )
    for script in ("project/PPO_discrete.py", "project/PPO_mujoco.py")
] + [
    (
        script,
        "    seeds = list(range(num_seeds))\n",
        '    seeds = [int(os.environ["AUTHORS_SEED"])]  # pbrl issue 37: one seed a process\n',
    )
    for script in ("project/PPO_discrete.py", "project/PPO_mujoco.py")
]

SCRIPTS = {
    "CartPole-v1": "project/PPO_discrete.py",
    "Acrobot-v1": "project/PPO_discrete.py",
    "InvertedPendulum-v4": "project/PPO_mujoco.py",
    "HalfCheetah-v4": "project/PPO_mujoco.py",
}


def prepare(repo, dest):
    head = subprocess.run(
        ["git", "-C", repo, "rev-parse", "--short=7", COMMIT],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    if head != COMMIT:
        sys.exit(f"{repo}: {COMMIT} resolves to {head}")
    if os.path.exists(dest):
        shutil.rmtree(dest)
    os.makedirs(dest)
    archive = subprocess.run(
        ["git", "-C", repo, "archive", COMMIT], check=True, capture_output=True
    ).stdout
    subprocess.run(["tar", "-x", "-C", dest], input=archive, check=True)
    for path, old, new in EDITS:
        full = os.path.join(dest, path)
        text = open(full).read()
        n = text.count(old)
        if n != 1:
            sys.exit(f"{full}: {old.strip()!r} occurs {n} times, not once")
        open(full, "w").write(text.replace(old, new))
    print(f"authors.py: {COMMIT} exported to {dest} with {len(EDITS)} edits")


def final_returns(summary):
    """The `Actual cp=0%` and `Predicted cp=0%` rows' means of a summary_data file."""
    out = {}
    for line in open(summary):
        parts = line.rstrip("\n").split("\t")
        if len(parts) == 3 and parts[0] in ("Actual cp=0%", "Predicted cp=0%"):
            out[parts[0]] = float(parts[1])
    if len(out) != 2:
        sys.exit(f"{summary}: no final returns of both agents in {out}")
    return out


def done(out, env, seed, steps, d):
    """Whether OUT already holds this run (so that a driver re-run resumes, not repeats)."""
    if not os.path.exists(out):
        return False
    for line in open(out):
        r = json.loads(line)
        if (r["env_id"], r["seed"], r["steps_per_outer"], r["outer_iterations"]) == (env, seed, steps, d):
            return True
    return False


def run(code, env, seed, out, steps, d, skip_done=False):
    if skip_done and done(out, env, seed, steps, d):
        print(f"{out}: {env} seed {seed} already there")
        return
    script = SCRIPTS[env]
    summaries = os.path.join(code, "summary_data")
    before = set(glob.glob(os.path.join(summaries, "*.txt")))
    environ = dict(os.environ, AUTHORS_SEED=str(seed), OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    environ["PYTHONPATH"] = os.path.abspath(code)
    cmd = [
        sys.executable,
        script,
        "--env-id",
        env,
        "--batch-size",
        "32",
        "--total-timesteps_per_iteration",
        str(steps),
        "--D",
        str(d),
        "--num_seeds",
        "1",
        "--no-cuda",
    ]
    t = time.time()
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run(cmd, cwd=code, env=environ, check=True, stdout=subprocess.DEVNULL)
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    wall = time.time() - t
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    new = sorted(set(glob.glob(os.path.join(summaries, "*.txt"))) - before)
    if len(new) != 1:
        sys.exit(f"{summaries}: {len(new)} new summary files")
    got = final_returns(new[0])
    rec = {
        "env_id": env,
        "seed": seed,
        "steps_per_outer": steps,
        "outer_iterations": d,
        "baseline": got["Actual cp=0%"],
        "eps0": got["Predicted cp=0%"],
        "wall_secs": round(wall, 1),
        "cpu_secs": round(cpu, 1),
        "commit": COMMIT,
        "torch": subprocess.run(
            [sys.executable, "-c", "import torch; print(torch.__version__)"],
            capture_output=True,
            text=True,
        ).stdout.strip(),
    }
    with open(out, "a") as f:
        f.write(json.dumps(rec) + "\n")
    print(json.dumps(rec))


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    a = sub.add_parser("prepare")
    a.add_argument("repo")
    a.add_argument("dest")
    b = sub.add_parser("run")
    b.add_argument("code")
    b.add_argument("--env", required=True, choices=sorted(SCRIPTS))
    b.add_argument("--seed", type=int, required=True)
    b.add_argument("--out", required=True)
    b.add_argument("--steps", type=int, default=100000, help="per outer iteration (README: 100000)")
    b.add_argument("--outer", type=int, default=4, help="outer iterations D (README: 4)")
    b.add_argument("--skip-done", action="store_true", help="do nothing where OUT has this run")
    args = p.parse_args()
    if args.cmd == "prepare":
        prepare(args.repo, args.dest)
    else:
        run(args.code, args.env, args.seed, args.out, args.steps, args.outer, args.skip_done)


if __name__ == "__main__":
    main()
