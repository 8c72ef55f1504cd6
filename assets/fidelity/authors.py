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

`table` prints the comparison (any Python 3): per seed the authors' runs, pbrl's cells run
beside them (`assets/fidelity/side_by_side.sh`) and the published paper study's cells, then per
task the means and the CPU seconds of both programs, then per series whether the authors' code
run here gives their published mean or pbrl's (its runs' 95 % t-interval, and the exact
rank-sum test against the published paper study's seeds):

    python3 assets/fidelity/authors.py table docs/fidelity/authors-runs.jsonl \
        results/fidelity-pbrl docs/results/paper --code target/authors-code

`published` prints the 20 series (4 tasks × ε = 0, 0.05, 0.2, 0.5 and the task-reward
baseline) of the authors' means beside pbrl's paper study. The paper prints no table of final
returns; the only numbers the authors published are the ones typed into their
`project/aggregate_plot.py` (5db4862, the `data` array: a "relative performance" bar chart the
paper does not include), each a ratio of two means in the format their scripts write to
`summary_data/` (three decimals: the mean over seeds of each agent's last evaluation). Per row
one term is the same in every column, the baseline: the numerator on the tasks whose returns
are negative (baseline / PbRL, Acrobot and HalfCheetah, the magnitudes of negative returns),
the denominator on the others (PbRL / baseline). The series "agrees" when the authors' mean lies
inside pbrl's 95 % t-interval of its 10 seeds' mean (pbrl's seed noise only: the authors'
standard deviations are not published):

    python3 assets/fidelity/authors.py published target/authors-code docs/results/paper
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
    # The script names its summary file after the environment: runs of two environments may
    # share the directory at once (side_by_side.sh runs CartPole and InvertedPendulum seeds on
    # one core each); two runs of one environment may not.
    pattern = os.path.join(summaries, f"{env}__*.txt")
    before = set(glob.glob(pattern))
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
    new = sorted(set(glob.glob(pattern)) - before)
    if len(new) != 1:
        sys.exit(f"{summaries}: {len(new)} new {env} summary files (one run of {env} at a time)")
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


def pbrl_finals(cell):
    """A pbrl cell's final evaluation returns per agent (the last row of each in ppo.csv[.gz])."""
    import csv
    import gzip

    path = os.path.join(cell, "ppo.csv")
    f = open(path) if os.path.exists(path) else gzip.open(path + ".gz", "rt")
    last = {}
    for row in csv.DictReader(f):
        last[row["agent"]] = float(row["eval_mean"])
    return last


def table(runs, fresh, published, code=None):
    """Markdown: per task and seed, the authors' code run here, pbrl's cell run beside it
    (FRESH, with its CPU seconds) and the published study's cell of the same seed (PUBLISHED),
    then per task the means, the authors' published means (CODE's aggregate_plot.py, where
    given) and the CPU ratio, then per task and series the authors' runs' 95 % t-interval and
    whether the authors' published mean and pbrl's published study's mean lie inside it, with
    the exact rank-sum test of the runs against pbrl's study, raw and after Holm–Bonferroni
    over the table's tests."""
    theirs = authors_means(code) if code else {}
    rows = [json.loads(line) for line in open(runs)]
    print("| task | seed | authors' code: baseline | ε = 0 | CPU s | pbrl here: baseline | ε = 0 | CPU s | pbrl published: baseline | ε = 0 |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    per_task = {}
    for r in sorted(rows, key=lambda r: (r["env_id"], r["seed"])):
        rel = os.path.join("cells", r["env_id"], "eps-0", f"seed-{r['seed']}")
        here, pub = os.path.join(fresh, rel), os.path.join(published, rel)
        if not os.path.exists(os.path.join(here, "DONE")):
            sys.exit(f"{here}: not complete")
        f, p = pbrl_finals(here), pbrl_finals(pub)
        cpu = json.load(open(os.path.join(here, "meta.json"))).get("cpu_secs")
        if cpu is None:
            sys.exit(f"{here}/meta.json: no cpu_secs")
        # A run whose CPU seconds were not recorded (cpu_secs null, said in its "note") is in
        # the returns and out of the CPU ratio.
        timed = r.get("cpu_secs") is not None
        theirs_cpu = f"{r['cpu_secs']:.0f}" if timed else "—"
        print(
            f"| {r['env_id']} | {r['seed']} | {r['baseline']:.1f} | {r['eps0']:.1f} | {theirs_cpu} "
            f"| {f['baseline']:.1f} | {f['pbrl']:.1f} | {cpu:.0f} | {p['baseline']:.1f} | {p['pbrl']:.1f} |"
        )
        t = per_task.setdefault(r["env_id"], {"a": [], "b": [], "ca": 0.0, "cb": 0.0})
        t["a"].append((r["baseline"], r["eps0"]))
        t["b"].append((f["baseline"], f["pbrl"]))
        if timed:
            t["ca"] += r["cpu_secs"]
            t["cb"] += cpu
    print()
    print("| task | seeds | authors' code: baseline mean | ε = 0 mean | pbrl: baseline mean | ε = 0 mean | authors' published (10 seeds): baseline | ε = 0 | CPU s, authors' / pbrl | ratio |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for env, t in sorted(per_task.items()):
        n = len(t["a"])
        mean = lambda xs, i: sum(x[i] for x in xs) / len(xs)
        pub = theirs.get(env)
        pb, p0 = (f"{pub['baseline']:.1f}", f"{pub['0']:.1f}") if pub else ("—", "—")
        cost = f"{t['ca']:.0f} / {t['cb']:.0f} | {t['ca'] / t['cb']:.1f}" if t["cb"] else "— | —"
        print(
            f"| {env} | {n} | {mean(t['a'], 0):.1f} | {mean(t['a'], 1):.1f} | {mean(t['b'], 0):.1f} "
            f"| {mean(t['b'], 1):.1f} | {pb} | {p0} | {cost} |"
        )
    # Does the authors' code, run here, give their published means or pbrl's? Per series its
    # seeds' 95 % t-interval, and whether each 10-seed mean lies inside it (the authors'
    # published one; pbrl's published study's over all its seeds). Like `published`, this
    # allows for the noise of the runs here only, not for that of the 10-seed means; against
    # pbrl's study, whose seeds are known, the exact rank-sum test allows for both.
    import statistics

    print()
    print("| task | series | authors' code here: mean ± SD | n | 95 % t-interval | authors' published mean | inside | pbrl paper study: mean (n) | inside | rank-sum p, here vs pbrl's study | Holm |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    lines = []
    for env, t in sorted(per_task.items()):
        n = len(t["a"])
        # The published study's complete ε = 0 cells, read once for both series.
        cells = sorted(glob.glob(os.path.join(published, "cells", env, "eps-0", "seed-*")))
        finals = [pbrl_finals(c) for c in cells if os.path.exists(os.path.join(c, "DONE"))]
        for i, (series, key, agent) in enumerate(
            [("task-reward baseline", "baseline", "baseline"), ("ε = 0", "0", "pbrl")]
        ):
            xs = [x[i] for x in t["a"]]
            ours = [f[agent] for f in finals]
            om = statistics.mean(ours)
            pub = theirs.get(env, {}).get(key)
            p = rank_sum_p(xs, ours)
            if n < 2:
                lines.append((f"| {env} | {series} | {xs[0]:.1f} | 1 | — | "
                              f"{'—' if pub is None else f'{pub:.1f}'} | — | {om:.1f} ({len(ours)}) | — "
                              f"| {p:.3f} |", p))
                continue
            m, sd = statistics.mean(xs), statistics.stdev(xs)
            half = t_quantile(0.975, n - 1) * sd / n ** 0.5
            lo, hi = m - half, m + half
            yes = lambda v: "yes" if lo <= v <= hi else "**no**"
            pub_cells = "— | —" if pub is None else f"{pub:.1f} | {yes(pub)}"
            lines.append((f"| {env} | {series} | {m:.1f} ± {sd:.1f} | {n} | [{lo:.1f}, {hi:.1f}] "
                          f"| {pub_cells} | {om:.1f} ({len(ours)}) | {yes(om)} | {p:.3f} |", p))
    # The rank-sum p-values after Holm–Bonferroni over this table's tests (docs/results.md's
    # convention: a verdict is given raw and adjusted over its family).
    for (line, _), adj in zip(lines, holm([p for _, p in lines])):
        print(f"{line} {adj:.3f} |")


def holm(ps):
    """Holm–Bonferroni adjusted p-values, in the order given: the k-th smallest of m times
    (m − k + 1), made non-decreasing in that order and capped at 1."""
    order = sorted(range(len(ps)), key=lambda i: ps[i])
    out, running = [0.0] * len(ps), 0.0
    for k, i in enumerate(order):
        running = max(running, min(1.0, (len(ps) - k) * ps[i]))
        out[i] = running
    return out


def rank_sum_p(xs, ys):
    """The exact two-sided Wilcoxon–Mann–Whitney p-value of samples xs and ys (mid-ranks for
    ties): the share of the C(n + m, n) ways of drawing xs's ranks from the pooled ones whose
    rank sum lies at least as far from its mean as xs's does. Both programs' seeds are taken
    as independent sets (they are other programs, so a seed of one is no pair of the other's)."""
    import itertools

    pooled = sorted(xs + ys)
    rank = {}
    i = 0
    while i < len(pooled):
        j = i
        while j < len(pooled) and pooled[j] == pooled[i]:
            j += 1
        rank[pooled[i]] = (i + j + 1) / 2  # mid-rank of positions i..j-1, counted from 1
        i = j
    ranks = [rank[v] for v in pooled]
    n = len(xs)
    mean = n * (len(pooled) + 1) / 2
    w = abs(sum(rank[v] for v in xs) - mean)
    hits = total = 0
    for c in itertools.combinations(ranks, n):
        total += 1
        hits += abs(sum(c) - mean) >= w - 1e-9
    return hits / total


# aggregate_plot.py's environment names, in its order.
AGGREGATE_ENVS = {
    "Cart Pole": "CartPole-v1",
    "Acrobot": "Acrobot-v1",
    "Inverted Pendulum": "InvertedPendulum-v4",
    "Half Cheetah": "HalfCheetah-v4",
}
AGGREGATE_EPS = ["0", "0.05", "0.2", "0.5"]


def authors_means(code):
    """{task: {"baseline": x, "0": x, "0.05": x, ...}} read from CODE/project/aggregate_plot.py."""
    import re

    path = os.path.join(code, "project", "aggregate_plot.py")
    text = open(path).read()
    envs = re.search(r"^environments = \[(.*?)\]", text, re.M)
    block = re.search(r"^data = np\.array\(\[\n(.*?)\n\]\)", text, re.M | re.S)
    if not envs or not block:
        sys.exit(f"{path}: no `environments` list or `data` array")
    names = re.findall(r"'([^']*)'", envs.group(1))
    rows = [r for r in block.group(1).split("\n") if r.strip()]
    if len(names) != len(rows):
        sys.exit(f"{path}: {len(names)} environments, {len(rows)} rows of data")
    out = {}
    for name, row in zip(names, rows):
        terms = [tuple(map(float, t)) for t in re.findall(r"([0-9.]+)/([0-9.]+)", row)]
        if len(terms) != len(AGGREGATE_EPS):
            sys.exit(f"{path}: {name}: {len(terms)} ratios, not {len(AGGREGATE_EPS)}")
        nums, dens = {t[0] for t in terms}, {t[1] for t in terms}
        if len(dens) == 1:  # PbRL / baseline: positive returns
            means = {"baseline": dens.pop(), **{e: t[0] for e, t in zip(AGGREGATE_EPS, terms)}}
        elif len(nums) == 1:  # baseline / PbRL: magnitudes of negative returns
            means = {"baseline": -nums.pop(), **{e: -t[1] for e, t in zip(AGGREGATE_EPS, terms)}}
        else:
            sys.exit(f"{path}: {name}: no term common to the row: {row.strip()}")
        out[AGGREGATE_ENVS[name]] = means
    return out


def t_quantile(p, df):
    """Student's t quantile (p > 0.5) by bisection on its CDF, the density integrated by
    Simpson's rule: the standard library has no t distribution."""
    import math

    c = math.exp(math.lgamma((df + 1) / 2) - math.lgamma(df / 2)) / math.sqrt(df * math.pi)
    pdf = lambda x: c * (1 + x * x / df) ** (-(df + 1) / 2)

    def cdf(x, n=2000):
        h = x / n
        s = pdf(0) + pdf(x) + sum((4 if i % 2 else 2) * pdf(i * h) for i in range(1, n))
        return 0.5 + s * h / 3

    lo, hi = 0.0, 100.0
    for _ in range(60):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if cdf(mid) < p else (lo, mid)
    return (lo + hi) / 2


def published(code, paper):
    """Markdown: per task and series the authors' mean, pbrl's mean ± sample SD, its 95 %
    t-interval, and whether the authors' mean lies inside it; then the count."""
    import statistics

    theirs = authors_means(code)
    print("| task | series | authors' mean | pbrl paper study: mean ± SD | n | 95 % t-interval | authors' mean inside |")
    print("|---|---|---|---|---|---|---|")
    agree = total = 0
    differ = []
    for env, means in theirs.items():
        for series in AGGREGATE_EPS + ["baseline"]:
            eps = "0" if series == "baseline" else series
            agent = "baseline" if series == "baseline" else "pbrl"
            cells = sorted(glob.glob(os.path.join(paper, "cells", env, f"eps-{eps}", "seed-*")))
            xs = [pbrl_finals(c)[agent] for c in cells if os.path.exists(os.path.join(c, "DONE"))]
            if len(xs) < 2:
                sys.exit(f"{paper}/cells/{env}/eps-{eps}: {len(xs)} complete cells")
            m, sd = statistics.mean(xs), statistics.stdev(xs)
            half = t_quantile(0.975, len(xs) - 1) * sd / len(xs) ** 0.5
            inside = m - half <= means[series] <= m + half
            label = "task-reward baseline" if series == "baseline" else f"ε = {series}"
            agree += inside
            total += 1
            if not inside:
                differ.append(f"{env} {label}")
            print(
                f"| {env} | {label} | {means[series]:.1f} | {m:.1f} ± {sd:.1f} | {len(xs)} "
                f"| [{m - half:.1f}, {m + half:.1f}] | {'yes' if inside else '**no**'} |"
            )
    print()
    print(f"{agree} of {total} series agree; the others: {', '.join(differ)}.")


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
    c = sub.add_parser("table")
    c.add_argument("runs", help="the authors' runs (docs/fidelity/authors-runs.jsonl)")
    c.add_argument("fresh", help="pbrl's cells run beside them (results/fidelity-pbrl)")
    c.add_argument("published", help="the published study (docs/results/paper)")
    c.add_argument("--code", help="the authors' code (target/authors-code): their published means beside")
    d = sub.add_parser("published")
    d.add_argument("code", help="the exported authors' code (target/authors-code) or a clone")
    d.add_argument("paper", help="the published paper study (docs/results/paper)")
    args = p.parse_args()
    if args.cmd == "published":
        published(args.code, args.paper)
    elif args.cmd == "prepare":
        prepare(args.repo, args.dest)
    elif args.cmd == "table":
        table(args.runs, args.fresh, args.published, args.code)
    else:
        run(args.code, args.env, args.seed, args.out, args.steps, args.outer, args.skip_done)


if __name__ == "__main__":
    main()
