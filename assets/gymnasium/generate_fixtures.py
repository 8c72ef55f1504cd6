#!/usr/bin/env python3
"""Writes the Gymnasium parity fixtures that the Rust tests replay (assets/gymnasium/fixtures/).

Run through `cargo xtask fixtures`, which installs the pinned packages of requirements.txt into a
virtual environment first. Every float is written with Python's repr, which round-trips exactly;
float32 observations are written as the float64 value of the float32.

Each fixture file holds *runs*: one environment instance, made with `gym.make`, stepped through
one or more episodes. An episode starts from `reset(seed=...)` (seed null: `reset()` continuing
the generator) or from an explicit internal state; its actions come from a seeded policy that
mixes random actions with a task heuristic, so that the episodes hit both terminations and the
time limit.
"""

import json
import os
import sys
from pathlib import Path

import numpy as np

EXPECTED = {"gymnasium": "1.4.0", "numpy": "2.4.6"}
OUT = Path(__file__).resolve().parent / "fixtures"


def check_versions():
    import gymnasium

    found = {"gymnasium": gymnasium.__version__, "numpy": np.__version__}
    if found != EXPECTED:
        sys.exit(f"generate_fixtures.py: expected {EXPECTED}, found {found}; install requirements.txt")
    # NumPy computes float64 sin/cos with SVML on AVX-512 machines, which differs from the C
    # library in the last bit; the fixtures are made with the C library's functions, as Rust uses.
    from numpy._core._multiarray_umath import __cpu_features__ as feats

    if feats.get("AVX512_SKX"):
        sys.exit("AVX-512 is enabled: rerun with NPY_DISABLE_CPU_FEATURES='AVX512_SKX AVX512F ...'")
    return found


def floats(a):
    return [float(x) for x in np.asarray(a).ravel()]


def np_random_fixture():
    cases = []
    for seed in [0, 1, 42, 12345, 65534, 2**32 + 5, 2**63 + 11]:
        rng = np.random.default_rng(seed)
        u64 = [int(x) for x in np.random.SeedSequence(seed).generate_state(4, np.uint64)]
        raw = [int(x) for x in np.random.PCG64(np.random.SeedSequence(seed)).random_raw(8)]
        doubles = floats(rng.random(8))
        uniform = floats(rng.uniform(-0.05, 0.05, size=(4,)))
        cases.append(
            {"seed": str(seed), "seed_sequence": [str(x) for x in u64], "raw": [str(x) for x in raw],
             "doubles": doubles, "uniform_after_doubles": uniform}
        )
    return {"cases": cases}


def cartpole_heuristic(obs):
    return int(obs[2] + 0.5 * obs[3] > 0)


def acrobot_heuristic(obs):
    # Pump energy: torque along the second link's angular velocity.
    return 2 if obs[5] > 0 else 0


def record_episode(env, start, policy, rng, noise, max_steps, continue_after_end=0):
    """Runs one episode; `start` is {"seed": s}, {"seed": None} or {"state": [...]}."""
    import gymnasium as gym

    if "state" in start:
        env.reset(seed=0)  # resets the TimeLimit's counter; the state is then overwritten
        env.unwrapped.state = np.array(start["state"], dtype=np.float64)
        obs = env.unwrapped._get_ob() if hasattr(env.unwrapped, "_get_ob") else np.array(
            env.unwrapped.state, dtype=np.float32)
    else:
        obs, _ = env.reset(seed=start["seed"])
    ep = {"start": start, "reset_obs": floats(obs), "reset_state": floats(env.unwrapped.state),
          "actions": [], "obs": [], "rewards": [], "terminated": [], "truncated": []}
    extra = None
    for _ in range(max_steps):
        a = int(rng.integers(env.action_space.n)) if rng.random() < noise else policy(obs)
        obs, r, term, trunc, _ = env.step(a)
        ep["actions"].append(a)
        ep["obs"].append(floats(obs))
        ep["rewards"].append(float(r))
        ep["terminated"].append(bool(term))
        ep["truncated"].append(bool(trunc))
        if term or trunc:
            if extra is None:
                extra = continue_after_end
            if extra == 0:
                break
            extra -= 1
    return ep


def classic_fixture(env_id, policy, state_low, state_high):
    import gymnasium as gym

    rng = np.random.default_rng(20261213)
    runs = []
    # Seeded resets across policies: pure random (early terminations), heuristic with a little
    # noise (long episodes, time limit), and resets that continue the generator.
    for noise in [1.0, 0.3, 0.05]:
        for _ in range(4):
            env = gym.make(env_id)
            seed = int(rng.integers(0, 65535))
            episodes = [record_episode(env, {"seed": seed}, policy, rng, noise, 10_000)]
            for _ in range(2):
                episodes.append(record_episode(env, {"seed": None}, policy, rng, noise, 10_000))
            runs.append({"time_limit": True, "episodes": episodes})
    # Explicit start states.
    for noise in [1.0, 0.2]:
        for _ in range(6):
            env = gym.make(env_id)
            state = [float(x) for x in rng.uniform(state_low, state_high)]
            runs.append({"time_limit": True,
                         "episodes": [record_episode(env, {"state": state}, policy, rng, noise, 10_000)]})
    # No time limit, and stepping on after termination (the unwrapped env's behaviour).
    for _ in range(3):
        env = gym.make(env_id, max_episode_steps=None).unwrapped
        seed = int(rng.integers(0, 65535))
        runs.append({"time_limit": False,
                     "episodes": [record_episode(env, {"seed": seed}, policy, rng, 0.5, 700,
                                                 continue_after_end=15)]})
    return {"env_id": env_id, "runs": runs}


def vector_fixture(env_id, num_envs, steps, seed):
    import gymnasium as gym
    from gymnasium.vector import AutoresetMode

    envs = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="sync",
                        vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP})
    rng = np.random.default_rng(seed)
    obs, _ = envs.reset(seed=seed)
    out = {"env_id": env_id, "num_envs": num_envs, "seed": seed, "reset_obs": [floats(o) for o in obs],
           "actions": [], "obs": [], "rewards": [], "terminated": [], "truncated": [], "final_obs": []}
    n = envs.single_action_space.n
    for _ in range(steps):
        actions = rng.integers(n, size=num_envs)
        obs, r, term, trunc, info = envs.step(actions)
        out["actions"].append([int(a) for a in actions])
        out["obs"].append([floats(o) for o in obs])
        out["rewards"].append(floats(r))
        out["terminated"].append([bool(t) for t in term])
        out["truncated"].append([bool(t) for t in trunc])
        fin = [None] * num_envs
        if "final_obs" in info:
            for i in range(num_envs):
                if info["_final_obs"][i]:
                    fin[i] = floats(info["final_obs"][i])
        out["final_obs"].append(fin)
    return out


def write(name, data, versions):
    data = {"generated_by": "assets/gymnasium/generate_fixtures.py", "versions": versions, **data}
    path = OUT / name
    path.write_text(json.dumps(data, separators=(",", ":")) + "\n")
    print(f"wrote {path.relative_to(Path.cwd()) if path.is_relative_to(Path.cwd()) else path} "
          f"({path.stat().st_size // 1024} KiB)")


def main():
    versions = check_versions()
    OUT.mkdir(parents=True, exist_ok=True)
    write("np_random.json", np_random_fixture(), versions)
    x = [2.0, 1.5, 0.18, 1.5]
    write("cartpole.json", classic_fixture("CartPole-v1", cartpole_heuristic,
                                           [-v for v in x], x), versions)
    a = [np.pi, np.pi, 4.0, 8.0]
    write("acrobot.json", classic_fixture("Acrobot-v1", acrobot_heuristic,
                                          [-v for v in a], a), versions)
    write("vector_cartpole.json", vector_fixture("CartPole-v1", 3, 400, 7), versions)
    write("vector_acrobot.json", vector_fixture("Acrobot-v1", 2, 1100, 11), versions)


if __name__ == "__main__":
    main()
