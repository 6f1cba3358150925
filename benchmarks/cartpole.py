"""train.py's CartPole-v1 DQN preset beside rl-zoo3's DQN preset: same seeds and evaluation.

Each preset trains SB3 DQN for its own number of steps (ours 100,000 with the best of periodic
evaluations kept, as `python train.py --env CartPole-v1` does; rl-zoo3's 50,000), then plays 10
deterministic evaluation episodes (seeded 10,000 + seed, as train.py does). Prints per-seed mean
returns, the median, the number of seeds that reach 475, and the median wall time of training,
one torch thread each.

    python benchmarks/cartpole.py              # seeds 0 1 2
    python benchmarks/cartpole.py --seeds 5
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time

import gymnasium as gym
import torch

from sb3_cv_rl.training.evaluation import evaluate
from sb3_cv_rl.training.trainer import EVAL_SEED_OFFSET, TrainSettings, train

ZOO_TIMESTEPS = 50_000  # rl-zoo3's n_timesteps for CartPole-v1
EVAL_EPISODES = 10
SOLVED = 475

# rl-baselines3-zoo's hyperparams/dqn.yml entry for CartPole-v1 (the anchor).
RL_ZOO_PRESET = dict(
    learning_rate=2.3e-3, batch_size=64, buffer_size=100_000, learning_starts=1000, gamma=0.99,
    target_update_interval=10, train_freq=256, gradient_steps=128, exploration_fraction=0.16,
    exploration_final_eps=0.04, policy_kwargs=dict(net_arch=[256, 256]),
)


def run_rl_zoo(seed: int) -> tuple[float, float]:
    from stable_baselines3 import DQN

    model = DQN("MlpPolicy", "CartPole-v1", seed=seed, device="cpu", verbose=0, **RL_ZOO_PRESET)
    start = time.perf_counter()
    model.learn(ZOO_TIMESTEPS)
    seconds = time.perf_counter() - start
    result = evaluate(model, gym.make("CartPole-v1"), EVAL_EPISODES, seed=seed + EVAL_SEED_OFFSET)
    return result.summary()["mean_return"], seconds


def run_ours(seed: int) -> tuple[float, float]:
    with tempfile.TemporaryDirectory() as output:  # the preset's steps, as train.py runs it
        summary = train(TrainSettings(env_id="CartPole-v1", seed=seed, output=output, device="cpu",
                                      eval_episodes=EVAL_EPISODES, progress=False))
    return summary["mean_return"], summary["wall_time_s"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3, help="seeds 0..N-1 (default 3)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    seeds = list(range(args.seeds))
    rows = {"train.py preset": run_ours, "rl-zoo3 preset": run_rl_zoo}
    results = {name: [runner(seed) for seed in seeds] for name, runner in rows.items()}
    print(f"CartPole-v1, SB3 DQN, each preset's steps (ours 100,000, rl-zoo3's {ZOO_TIMESTEPS:,}), "
          f"{EVAL_EPISODES} deterministic evaluation episodes, seeds {seeds}, 1 torch thread\n")
    print("| preset | mean return per seed | median | seeds >= 475 | median train time (s) |")
    print("| --- | --- | ---: | ---: | ---: |")
    for name, pairs in results.items():
        returns = [r for r, _ in pairs]
        print(f"| {name} | {', '.join(f'{r:.1f}' for r in returns)} | {statistics.median(returns):.1f} | "
              f"{sum(r >= SOLVED for r in returns)}/{len(returns)} | {statistics.median(s for _, s in pairs):.1f} |")


if __name__ == "__main__":
    main()
