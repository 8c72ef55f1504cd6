"""What a Reacher-v4 label says in the learning protocol's first round (docs/results.md, "The
paper's question"): pairs of two 50-step episodes from one `reset(seed)` (one goal, one start
state; the round's pairs, docs/protocol.md §8), each acted with uniform random actions as the
first round acts. The true return is reward_dist + reward_ctrl summed; the script prints the
spread of each part's difference within a pair and how often the label (the sign of the return
difference) agrees with the sign of each part's difference alone.

300 pairs, pair k from `reset(seed=k)`, actions from `numpy.random.default_rng(0)`.

    target/fixtures-venv/bin/python assets/gymnasium/reacher_pair_labels.py
"""

import gymnasium as gym
import numpy as np

PAIRS = 300


def main():
    env = gym.make("Reacher-v4")
    rng = np.random.default_rng(0)
    diffs = []
    for k in range(PAIRS):
        parts = []
        for _ in range(2):
            env.reset(seed=k)
            dist = ctrl = 0.0
            for _ in range(50):
                a = rng.uniform(-1.0, 1.0, 2).astype(np.float32)
                _, _, _, _, info = env.step(a)
                dist += float(info["reward_dist"])
                ctrl += float(info["reward_ctrl"])
            parts.append((dist + ctrl, dist, ctrl))
        diffs.append([x - y for x, y in zip(parts[0], parts[1])])
    d = np.array(diffs)
    ret, dist, ctrl = d[:, 0], d[:, 1], d[:, 2]
    print(f"pairs: {PAIRS}")
    print(f"sd of the return difference: {ret.std():.2f}")
    print(f"sd of its distance part: {dist.std():.2f}; of its control part: {ctrl.std():.2f}")
    print(f"labels the control part alone decides the same way: {np.mean(np.sign(ret) == np.sign(ctrl)):.3f}")
    print(f"labels the distance part alone decides the same way: {np.mean(np.sign(ret) == np.sign(dist)):.3f}")


if __name__ == "__main__":
    main()
