"""Two DQN agents on highway-env's highway-fast-v0, the same training steps and evaluation seeds:

  recipe   highway-env's documented SB3 recipe (scripts/sb3_highway_dqn.py): MlpPolicy
           [256, 256] on its Kinematics observation, lr 5e-4, buffer 15,000, learning from step
           200, batch 32, gamma 0.8, train every step, target network every 50 steps
  multi    train.py's preset for sb3_cv_rl/Highway-v0: the same learning settings, with
           MultiInputPolicy + MultiSensorExtractor on the adapter's Dict (camera and LIDAR images,
           state vector)

Both train through ``train()`` (run folders under --output, one torch thread) and are then played
for --episodes deterministic episodes seeded 10,000 + i: mean return, crash rate (episodes
that end in a crash), mean speed [m/s] and training wall time. Each agent's figures are saved as
``<output>/results/<agent>-<steps>-s<seed>.json``, and the table covers every result saved
there for the same steps, so the two agents can run in separate processes (one per core).

The speed rows (--speed) time random-action steps of raw highway-env beside the adapter, in the
same process, alternating, medians of --repeats.

    python benchmarks/highway_agent.py                        # both agents, 20,000 steps, seed 0
    python benchmarks/highway_agent.py --agents multi --seeds 0 1 2
    python benchmarks/highway_agent.py --agents --speed       # the saved table and the speed rows
    python benchmarks/highway_agent.py --agents --panel docs/highway_panel.png  # the docs picture
    python benchmarks/highway_agent.py --agents --train-speed 3000 --cpu 0   # training steps/s, paired

--train-speed N trains each agent for N steps (seed 0, no evaluation) in alternation, --repeats
rounds, and prints the median training steps/s of each and their ratio: the wall-clock pairing
for a machine shared with other work, where the full runs' wall times compare only roughly.
"""

from __future__ import annotations

import json
import statistics
from pathlib import Path
from typing import Any

import gymnasium as gym
import highway_env
import numpy as np
from timing import Parser, core, pin_to, positive_int, time_random_steps

import sb3_cv_rl
from sb3_cv_rl.cli import _timesteps
from sb3_cv_rl.envs.highway import offscreen_pygame_without_display
from sb3_cv_rl.training.trainer import EVAL_SEED_OFFSET, TrainSettings, train

gym.register_envs(highway_env)
offscreen_pygame_without_display()  # raw highway-env too (made before any adapter)
SCENARIO = "highway-fast-v0"
RECIPE = {
    "policy": "MlpPolicy",
    "policy_kwargs": {"net_arch": [256, 256]},
    "learning_rate": 5e-4,
    "buffer_size": 15000,
    "learning_starts": 200,
    "batch_size": 32,
    "gamma": 0.8,
    "train_freq": 1,
    "gradient_steps": 1,
    "target_update_interval": 50,
    "exploration_fraction": 0.1,  # SB3's defaults, which the recipe keeps
    "exploration_final_eps": 0.05,
}
#: agent -> (env id, env kwargs, --hyperparams over train.py's preset)
AGENTS: dict[str, tuple[str, dict[str, Any], dict[str, Any]]] = {
    "recipe": (SCENARIO, {}, RECIPE),
    "multi": ("sb3_cv_rl/Highway-v0", {"scenario": SCENARIO}, {}),
}


def play(run_dir: str, env_id: str, env_kwargs: dict[str, Any], episodes: int) -> dict[str, float]:
    """Mean return, crash rate and mean speed of a run's model over seeded deterministic episodes."""
    model = sb3_cv_rl.load_model(run_dir)
    env = gym.make(env_id, **env_kwargs)
    returns, crashes, speeds = [], [], []
    for episode in range(episodes):
        obs, _ = env.reset(seed=EVAL_SEED_OFFSET + episode)
        total, crashed, done = 0.0, False, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, info = env.step(action)
            total += float(reward)
            crashed = crashed or bool(info["crashed"])
            speeds.append(float(info["speed"]))
            done = terminated or truncated
        returns.append(total)
        crashes.append(crashed)
    env.close()
    return {"mean_return": float(np.mean(returns)), "std_return": float(np.std(returns)),
            "crash_rate": float(np.mean(crashes)), "mean_speed": float(np.mean(speeds))}


def run_agent(name: str, seed: int, steps: int, episodes: int, output: Path) -> dict[str, Any]:
    env_id, env_kwargs, hyperparams = AGENTS[name]
    summary = train(TrainSettings(env_id=env_id, seed=seed, timesteps=steps, eval_episodes=episodes,
                                  output=str(output / name), env_kwargs=env_kwargs, hyperparams=hyperparams,
                                  device="cpu", progress=False, threads=1))
    played = play(summary["run_dir"], env_id, env_kwargs, episodes)
    return {**played, "seed": seed, "wall_time_s": summary["wall_time_s"], "run_dir": summary["run_dir"]}


def speed_rows(steps: int, repeats: int) -> list[tuple[str, float]]:
    """(label, median steps/s) of raw highway-env and of the adapter, timed in alternation."""
    lidar = {"type": "LidarObservation", "cells": 64, "maximum_range": 50}
    grey = {"type": "GrayscaleObservation", "observation_shape": (64, 64), "stack_size": 1,
            "weights": [0.2989, 0.5870, 0.1140]}
    makers = {
        f"raw {SCENARIO}, Kinematics (its default)": lambda: gym.make(SCENARIO),
        f"raw {SCENARIO}, LidarObservation 64 cells": lambda: gym.make(SCENARIO, config={"observation": lidar}),
        f"raw {SCENARIO}, GrayscaleObservation 64x64": lambda: gym.make(SCENARIO, config={"observation": grey}),
        "adapter, state": lambda: gym.make("sb3_cv_rl/Highway-v0", observations=("state",)),
        "adapter, lidar_scan + state": lambda: gym.make("sb3_cv_rl/Highway-v0", observations=("lidar_scan", "state")),
        "adapter, lidar + state": lambda: gym.make("sb3_cv_rl/Highway-v0", observations=("lidar", "state")),
        "adapter, camera + lidar + state (default)": lambda: gym.make("sb3_cv_rl/Highway-v0"),
    }
    envs = {label: make() for label, make in makers.items()}
    times: dict[str, list[float]] = {label: [] for label in envs}
    for repeat in range(repeats):
        for label, env in envs.items():
            times[label].append(steps / time_random_steps(env, steps, seed=repeat))
    return [(label, statistics.median(values)) for label, values in times.items()]


def draw_panel(path: Path, size: int = 160) -> None:
    """The adapter's camera above its LIDAR image, after 5 IDLE steps of four scenarios."""
    import cv2

    columns = []
    for scenario in ("highway-fast-v0", "merge-v0", "roundabout-v0", "intersection-v0"):
        env = gym.make("sb3_cv_rl/Highway-v0", scenario=scenario)
        obs, _ = env.reset(seed=0)
        for _ in range(5):
            obs, *_ = env.step(1)  # IDLE (intersection-v0: its middle speed)
        views = [cv2.resize(obs[key], (size, size), interpolation=cv2.INTER_NEAREST) for key in ("camera", "lidar")]
        columns.append(np.concatenate(views, axis=0))
        env.close()
    gap = np.full((2 * size, 4, 3), 255, np.uint8)
    picture = np.concatenate([piece for column in columns for piece in (column, gap)][:-1], axis=1)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), cv2.cvtColor(picture, cv2.COLOR_RGB2BGR))


def train_speed(steps: int, repeats: int, output: Path) -> dict[str, float]:
    """Median training steps/s of each agent over ``repeats`` alternating runs of ``steps`` steps."""
    rates: dict[str, list[float]] = {name: [] for name in AGENTS}
    for _ in range(repeats):
        for name, (env_id, env_kwargs, hyperparams) in AGENTS.items():
            summary = train(TrainSettings(env_id=env_id, seed=0, timesteps=steps, eval_episodes=0,
                                          output=str(output / "speed" / name), env_kwargs=env_kwargs,
                                          hyperparams=hyperparams, device="cpu", progress=False, threads=1))
            rates[name].append(summary["total_timesteps"] / summary["wall_time_s"])
    return {name: statistics.median(values) for name, values in rates.items()}


def main() -> None:
    parser = Parser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=_timesteps, default=20_000, help="training steps per agent (default 20k)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0], help="training seeds (default 0)")
    parser.add_argument("--agents", nargs="*", choices=list(AGENTS), default=list(AGENTS),
                        help="agents to train (default both; none: only print the saved results)")
    parser.add_argument("--episodes", type=positive_int, default=50, help="evaluation episodes (default 50)")
    parser.add_argument("--output", type=Path, default=Path("runs/highway_agent"), help="root of the run folders")
    parser.add_argument("--speed", action="store_true", help="also time raw highway-env beside the adapter")
    parser.add_argument("--speed-steps", type=positive_int, default=150, help="random steps per timing (default 150)")
    parser.add_argument("--repeats", type=positive_int, default=5, help="timings per row (default 5)")
    parser.add_argument("--train-speed", type=positive_int, metavar="N",
                        help="time N training steps of each agent in alternation (--repeats rounds)")
    parser.add_argument("--panel", type=Path, help="draw the camera and LIDAR of four scenarios to this PNG")
    parser.add_argument("--cpu", type=core, default=-1, help="pin to this core (default -1: no pinning)")
    args = parser.parse_args()
    pin_to(args.cpu)
    if args.panel:
        draw_panel(args.panel)

    saved = args.output / "results"
    saved.mkdir(parents=True, exist_ok=True)
    for seed in args.seeds:
        for name in args.agents:
            result = run_agent(name, seed, args.steps, args.episodes, args.output)
            (saved / f"{name}-{args.steps}-s{seed}.json").write_text(json.dumps(result))
    results = {name: [json.loads(p.read_text()) for p in sorted(saved.glob(f"{name}-{args.steps}-s*.json"))]
               for name in AGENTS}
    if any(results.values()):
        print(f"{SCENARIO}, {args.steps:,} training steps, {args.episodes} deterministic episodes seeded "
              f"10,000 + i; medians over training seeds\n")
        print("| agent | seeds | mean return | crash rate | mean speed (m/s) | train wall time (s) |")
        print("| --- | --- | ---: | ---: | ---: | ---: |")
        for name, runs in results.items():
            if not runs:
                continue
            median = {key: statistics.median(r[key] for r in runs)
                      for key in ("mean_return", "crash_rate", "mean_speed", "wall_time_s")}
            print(f"| {name} | {', '.join(str(r['seed']) for r in runs)} | {median['mean_return']:.1f} | "
                  f"{median['crash_rate']:.2f} | {median['mean_speed']:.1f} | {median['wall_time_s']:.0f} |")
    if args.train_speed:
        rates = train_speed(args.train_speed, args.repeats, args.output)
        print(f"\ntraining steps/s, {args.train_speed:,} steps per run, median of {args.repeats} alternating runs\n")
        print("| agent | train steps/s | time x recipe |")
        print("| --- | ---: | ---: |")
        for name, rate in rates.items():
            print(f"| {name} | {rate:.1f} | {rates['recipe'] / rate:.2f} |")
    if args.speed:
        rows = speed_rows(args.speed_steps, args.repeats)
        print(f"\nrandom-action steps/s, {args.speed_steps} steps per timing, median of {args.repeats}\n")
        print("| env | steps/s |")
        print("| --- | ---: |")
        for label, value in rows:
            print(f"| {label} | {value:.1f} |")


if __name__ == "__main__":
    main()
