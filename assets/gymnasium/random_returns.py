"""The uniform random policy's mean return per task, in Gymnasium itself: the lower end of the
return range from which `pbrl_report::stats::equivalence_margin` fixes a task's equivalence
margin (5 % of the range, its upper end the task's PPO benchmark threshold), for the tasks
that have no published random score (the action-type study's; HalfCheetah's is D4RL's).

100 episodes per task, episode k from `reset(seed=k)` with actions from
`action_space.sample()` after `action_space.seed(k)`, each to its registered time limit.

    target/fixtures-venv/bin/python assets/gymnasium/random_returns.py

(`target/fixtures-venv`: assets/gymnasium/requirements.txt, the parity fixtures' packages.)
"""

import gymnasium as gym
import numpy as np

TASKS = [
    "LunarLander-v3",
    "LunarLanderContinuous-v3",
    "Pendulum-v1",
    "Swimmer-v4",
    "Reacher-v4",
]
EPISODES = 100


def returns(env_id):
    env = gym.make(env_id)
    out = []
    for k in range(EPISODES):
        env.reset(seed=k)
        env.action_space.seed(k)
        total, done = 0.0, False
        while not done:
            _, r, term, trunc, _ = env.step(env.action_space.sample())
            total += float(r)
            done = term or trunc
        out.append(total)
    env.close()
    return np.array(out)


def main():
    print(f"gymnasium {gym.__version__}, {EPISODES} episodes per task")
    print("| task | random policy's mean return | SD | standard error |")
    print("|---|---|---|---|")
    for env_id in TASKS:
        r = returns(env_id)
        sd = r.std(ddof=1)
        print(f"| {env_id} | {r.mean():.1f} | {sd:.1f} | {sd / np.sqrt(len(r)):.1f} |")


if __name__ == "__main__":
    main()
