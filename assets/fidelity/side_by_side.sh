#!/usr/bin/env bash
# Issue 37, items 1 and 4 (docs/fidelity.md, "The authors' code, run here"): the authors' own
# PPO code and pbrl on the same cells, on this machine, each on one core: CartPole-v1 and
# InvertedPendulum-v4 seeds 0-4, the task-reward baseline and ε = 0.
#   - the authors' runs (assets/fidelity/authors.py, one process per seed) append to
#     docs/fidelity/authors-runs.jsonl; a seed already there is skipped;
#   - pbrl's cells (configs/studies/fidelity-pbrl.toml) go to results/fidelity-pbrl, one job,
#     beside them; a re-run resumes.
# Both record CPU seconds (getrusage of the authors' process; meta.json's cpu_secs), so the
# CPU ratio holds whatever else shares the machine. Needs target/authors-venv and
# target/authors-code (docs/fidelity.md) and a release build of pbrl.
set -euo pipefail
cd "$(dirname "$0")/../.."
py=target/authors-venv/bin/python
out=docs/fidelity/authors-runs.jsonl
target/release/pbrl sweep configs/studies/fidelity-pbrl.toml --out results/fidelity-pbrl --jobs 1 &
pbrl=$!
for s in 0 1 2 3 4; do
    "$py" assets/fidelity/authors.py run target/authors-code --env CartPole-v1 --seed "$s" --out "$out" --skip-done
done
for s in 0 1 2 3 4; do
    "$py" assets/fidelity/authors.py run target/authors-code --env InvertedPendulum-v4 --seed "$s" --out "$out" --skip-done
done
wait "$pbrl"
