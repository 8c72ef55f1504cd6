#!/usr/bin/env python3
"""The engines side by side (issue 37, item 2): the authors' stack (Gymnasium 0.28.1, MuJoCo
2.3.3, NumPy 1.24.4: their requirements/requirements-mujoco.txt) against pbrl's (Gymnasium
1.4.0 and MuJoCo 3.17.0, to which pbrl's environments are bit-identical: the parity tests), on
the paper's four tasks: CartPole-v1 and Acrobot-v1 (pure Python in both Gymnasiums) and
InvertedPendulum-v4 and HalfCheetah-v4 (MuJoCo).

    engines.py replay OUT.json   # run in the authors' stack: replays the committed fixtures'
                                 # time-limited episodes of the four tasks (recorded
                                 # in pbrl's stack) from their recorded start states with their
                                 # recorded actions, and records where the two first differ
    engines.py policy OUT.json   # run in either stack: full episodes of a fixed closed-loop
                                 # policy (the fixtures' heuristics, no noise) from reset seeds
    engines.py table REPLAY.json POLICY_OLD.json POLICY_NEW.json   # the Markdown tables

Run by hand, each mode in its virtual environment: `replay` and `policy` once in one made from
assets/fidelity/requirements-authors.txt, `policy` once in the fixtures' (cargo xtask fixtures
makes it: target/fixtures-venv).
"""

import json
import sys
from pathlib import Path

import numpy as np

FIXTURES = Path(__file__).resolve().parent.parent / "gymnasium" / "fixtures"
TASKS = {"CartPole-v1": "cartpole.json", "Acrobot-v1": "acrobot.json",
         "InvertedPendulum-v4": "inverted_pendulum.json", "HalfCheetah-v4": "half_cheetah.json"}
SEEDS = {"CartPole-v1": list(range(20)), "Acrobot-v1": list(range(20)),
         "InvertedPendulum-v4": list(range(20)), "HalfCheetah-v4": list(range(10))}


def versions():
    import gymnasium
    import mujoco

    return {"gymnasium": gymnasium.__version__, "mujoco": mujoco.__version__,
            "numpy": np.__version__}


def pendulum_policy(obs):
    # The fixtures' PD balance controller (generate_fixtures.py's pendulum_heuristic).
    return np.array([np.clip(20 * obs[1] + 3 * obs[3] + 0.5 * obs[0] + 1.0 * obs[2], -3, 3)],
                    dtype=np.float32)


def cheetah_policy(obs):
    # The fixtures' open gait (generate_fixtures.py's cheetah_heuristic).
    return np.clip(np.sin(np.arange(6) + 10 * obs[0]), -1, 1).astype(np.float32)


def cartpole_policy(obs):
    # The fixtures' balance rule (generate_fixtures.py's cartpole_heuristic).
    return int(obs[2] + 0.5 * obs[3] > 0)


def acrobot_policy(obs):
    # The fixtures' energy pump (generate_fixtures.py's acrobot_heuristic).
    return 2 if obs[5] > 0 else 0


POLICIES = {"CartPole-v1": cartpole_policy, "Acrobot-v1": acrobot_policy,
            "InvertedPendulum-v4": pendulum_policy, "HalfCheetah-v4": cheetah_policy}


def action(env_id, a):
    """A recorded action as the environment takes it: an int for the discrete tasks."""
    if env_id in ("CartPole-v1", "Acrobot-v1"):
        return int(a)
    return np.array(a, dtype=np.float32)


def set_start(env, state):
    """Puts the environment in a recorded start state: the classic-control tasks keep theirs
    in `state` (CartPole's x, ẋ, θ, θ̇; Acrobot's θ1, θ2, θ̇1, θ̇2), MuJoCo's in qpos ⊕ qvel."""
    u = env.unwrapped
    state = np.array(state, dtype=np.float64)
    if hasattr(u, "model"):
        u.set_state(state[:u.model.nq], state[u.model.nq:])
    else:
        u.state = state


def first_difference(got, want):
    """The first index where two float sequences differ in any bit, and the largest difference."""
    got, want = np.asarray(got, dtype=np.float64), np.asarray(want, dtype=np.float64)
    diff = np.abs(got - want)
    return (bool((got != want).any()), float(diff.max()) if diff.size else 0.0)


def replay(out):
    import gymnasium as gym

    result = {"versions": versions(), "tasks": {}}
    for env_id, name in TASKS.items():
        fx = json.loads((FIXTURES / name).read_text())
        episodes = []
        for run in fx["runs"]:
            if not run["time_limit"]:
                continue
            for ep in run["episodes"]:
                env = gym.make(env_id)
                env.reset(seed=0)
                set_start(env, ep["reset_state"])
                first, first_big, first_rel, max_obs, max_rew = None, None, 0.0, 0.0, 0.0
                ret_old, ret_new, steps = 0.0, 0.0, 0
                end_old, end_new = None, None
                for t, a in enumerate(ep["actions"]):
                    obs, r, term, trunc, _ = env.step(action(env_id, a))
                    steps += 1
                    differs, d_obs = first_difference(obs, ep["obs"][t])
                    d_rew = abs(float(r) - ep["rewards"][t])
                    if (differs or d_rew > 0) and first is None:
                        first = t
                        scale = np.maximum(np.abs(np.asarray(ep["obs"][t])), 1e-300)
                        first_rel = float((np.abs(obs - np.asarray(ep["obs"][t])) / scale).max())
                    if d_obs > 1e-6 and first_big is None:
                        first_big = t
                    max_obs, max_rew = max(max_obs, d_obs), max(max_rew, d_rew)
                    ret_old += float(r)
                    ret_new += ep["rewards"][t]
                    if term and end_old is None:
                        end_old = t
                    if ep["terminated"][t] and end_new is None:
                        end_new = t
                    if term or ep["terminated"][t] or trunc or ep["truncated"][t]:
                        break
                episodes.append({"steps": steps, "first_difference": first,
                                 "first_relative_difference": first_rel,
                                 "first_difference_above_1e-6": first_big,
                                 "max_obs_difference": max_obs, "max_reward_difference": max_rew,
                                 "return_authors": ret_old, "return_pbrl": ret_new,
                                 "termination_authors": end_old, "termination_pbrl": end_new})
        result["tasks"][env_id] = episodes
    Path(out).write_text(json.dumps(result, indent=1) + "\n")


def policy(out):
    import gymnasium as gym

    result = {"versions": versions(), "tasks": {}}
    for env_id, seeds in SEEDS.items():
        rows = []
        for seed in seeds:
            env = gym.make(env_id)
            obs, _ = env.reset(seed=seed)
            total, n = 0.0, 0
            while True:
                obs, r, term, trunc, _ = env.step(POLICIES[env_id](obs))
                total += float(r)
                n += 1
                if term or trunc:
                    break
            rows.append({"seed": seed, "return": total, "length": n})
        result["tasks"][env_id] = rows
    Path(out).write_text(json.dumps(result, indent=1) + "\n")


def table(replay_file, old_file, new_file):
    rep = json.loads(Path(replay_file).read_text())
    old = json.loads(Path(old_file).read_text())
    new = json.loads(Path(new_file).read_text())
    print(f"Authors' stack: {old['versions']}; pbrl's stack: {new['versions']}.\n")
    print("Same start states, same actions (the committed fixtures' episodes):\n")
    print("| task | episodes | steps | episodes differing | first differing step (median, min) "
          "| relative size there (largest) | first step off by > 1e-6 (median) "
          "| largest obs difference | largest reward difference | terminations at another step |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for env_id, eps in rep["tasks"].items():
        firsts = [e["first_difference"] for e in eps if e["first_difference"] is not None]
        big = [e["first_difference_above_1e-6"] for e in eps
               if e["first_difference_above_1e-6"] is not None]
        moved = sum(e["termination_authors"] != e["termination_pbrl"] for e in eps)
        med = f"{int(np.median(firsts))}, {min(firsts)}" if firsts else "none"
        big_med = f"{int(np.median(big))} ({len(big)} episodes)" if big else "never"
        print(f"| {env_id} | {len(eps)} | {sum(e['steps'] for e in eps)} | {len(firsts)} | {med} "
              f"| {max(e['first_relative_difference'] for e in eps):.2g} | {big_med} "
              f"| {max(e['max_obs_difference'] for e in eps):.3g} "
              f"| {max(e['max_reward_difference'] for e in eps):.3g} | {moved} |")
    print("\nFull episodes of a fixed closed-loop policy from the same reset seeds:\n")
    print("| task | seeds | authors' stack: mean return | pbrl's stack: mean return "
          "| mean difference | largest absolute difference | episodes of another length |")
    print("|---|---|---|---|---|---|---|")
    for env_id in old["tasks"]:
        a, b = old["tasks"][env_id], new["tasks"][env_id]
        d = [x["return"] - y["return"] for x, y in zip(a, b)]
        other = sum(x["length"] != y["length"] for x, y in zip(a, b))
        print(f"| {env_id} | {len(a)} | {np.mean([x['return'] for x in a]):.2f} "
              f"| {np.mean([y['return'] for y in b]):.2f} | {np.mean(d):.4g} "
              f"| {max(abs(x) for x in d):.4g} | {other} |")


if __name__ == "__main__":
    mode = sys.argv[1] if len(sys.argv) > 1 else ""
    if mode == "replay" and len(sys.argv) == 3:
        replay(sys.argv[2])
    elif mode == "policy" and len(sys.argv) == 3:
        policy(sys.argv[2])
    elif mode == "table" and len(sys.argv) == 5:
        table(*sys.argv[2:])
    else:
        sys.exit(__doc__)
