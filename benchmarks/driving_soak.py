"""A long run of random steps through the driving world's heaviest configuration: does it hold up?

All five sensors (camera, lidar, birdeye, lidar_scan, state), 40 cars and 10 walkers crossing
at the crossings, random actions from a fixed seed, resets included. Every ``--window`` steps it
prints the steps/s and the process's resident memory (RSS); at the end, the memory growth after
the first window (the warm-up: rasters and caches built once), every non-finite number or
observation outside its space (there must be none), and how often each collision kind and each
episode end occurred. The exit status is 1 when the run breaks one of those two rules.

    python benchmarks/driving_soak.py                     # 1,000,000 steps (about 30 minutes)
    python benchmarks/driving_soak.py --steps 20000 --window 5000   # a quick look
"""

from __future__ import annotations

import collections
import os
import sys
import time

import cv2
import gymnasium as gym
import numpy as np
from timing import Parser, core, pin_to, positive_int

import sb3_cv_rl  # noqa: F401  (registers the envs)

parser = Parser(description=__doc__.split("\n\n")[0])
parser.add_argument("--steps", type=positive_int, default=1_000_000, help="random steps in all")
parser.add_argument("--window", type=positive_int, default=50_000, help="steps per printed row")
parser.add_argument("--seed", type=int, default=0, help="seed of the first episode and of the actions")
parser.add_argument("--cpu", type=core, default=0, help="pin the process to this CPU core (-1: no pinning)")
parser.add_argument("--rss-limit-mb", type=float, default=50.0, help="allowed RSS growth after the first window")
args = parser.parse_args()
cv2.setNumThreads(1)
pin_to(args.cpu)

HEAVIEST = dict(observations=("camera", "lidar", "birdeye", "lidar_scan", "state"), number_of_vehicles=40,
                number_of_walkers=10)


def rss_mb() -> float:
    """Resident memory of this process, MB (Linux /proc)."""
    with open("/proc/self/statm") as statm:
        return int(statm.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


def problems_of(observation: dict, reward: float, space: gym.spaces.Dict) -> list[str]:
    found = [] if np.isfinite(reward) else [f"reward {reward}"]
    for key, value in observation.items():
        if not space[key].contains(value):
            found.append(f"{key} outside {space[key]}")
        elif value.dtype.kind == "f" and not np.isfinite(value).all():
            found.append(f"{key} has a non-finite value")
    return found


env = gym.make("sb3_cv_rl/Driving-v0", **HEAVIEST)
space = env.observation_space
env.action_space.seed(args.seed)
observation, _ = env.reset(seed=args.seed)
problems: list[str] = problems_of(observation, 0.0, space)
ends: collections.Counter[str] = collections.Counter()
collisions: collections.Counter[str] = collections.Counter()
windows: list[tuple[int, float, float]] = []
episodes = 0
print(f"sb3_cv_rl/Driving-v0 with {HEAVIEST}: {args.steps:,} random steps, seed {args.seed}\n")
print(f"{'steps':>10}  {'steps/s':>8}  {'RSS MB':>7}  {'episodes':>8}")
start = time.perf_counter()
for step in range(1, args.steps + 1):
    observation, reward, terminated, truncated, info = env.step(env.action_space.sample())
    found = problems_of(observation, float(reward), space)
    if found and len(problems) < 20:
        problems.extend(f"step {step}: {text}" for text in found)
    if terminated or truncated:
        episodes += 1
        if info["collision"]:
            collisions[str(info["collision"])] += 1
            ends["collision"] += 1
        elif info["is_success"]:
            ends["route end (success)"] += 1
        elif terminated:
            ends["out of lane"] += 1
        else:
            ends["time limit (truncated)"] += 1
        observation, _ = env.reset()
        found = problems_of(observation, 0.0, space)
        if found and len(problems) < 20:
            problems.extend(f"reset after step {step}: {text}" for text in found)
    if step % args.window == 0 or step == args.steps:
        now = time.perf_counter()
        rate = (step - (windows[-1][0] if windows else 0)) / (now - start)
        windows.append((step, rate, rss_mb()))
        print(f"{step:>10,}  {rate:>8,.0f}  {windows[-1][2]:>7.1f}  {episodes:>8,}", flush=True)
        start = now
env.close()

growth = windows[-1][2] - windows[0][2]
rates = [rate for _, rate, _ in windows]
print(f"\nsteps/s: median {np.median(rates):,.0f}, min {min(rates):,.0f}, max {max(rates):,.0f}")
print(f"RSS: {windows[0][2]:.1f} MB after the first window, {windows[-1][2]:.1f} MB at the end: "
      f"growth {growth:+.1f} MB (limit {args.rss_limit_mb:.0f} MB)")
print(f"non-finite values or observations outside their space: {len(problems)}")
for text in problems:
    print(f"  {text}")
print(f"\nepisode ends over {episodes:,} episodes:")
for kind, count in ends.most_common():
    print(f"  {kind:<24} {count:>7,}  {count / max(episodes, 1):6.1%}")
print("collisions by kind:")
for kind, count in collisions.most_common():
    print(f"  {kind:<24} {count:>7,}  {count / max(sum(collisions.values()), 1):6.1%}")
sys.exit(1 if problems or growth > args.rss_limit_mb else 0)
