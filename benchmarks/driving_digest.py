"""Digests of what the driving world returns (every observation, reward and collision over a few
thousand seeded random steps, in six configurations), for checking that a speed-up changed
nothing: run it against the commit before the change and compare.

    python benchmarks/driving_digest.py               # this working tree (about 10 s)
    python benchmarks/driving_digest.py --ref e08c964 # and that commit, side by side
"""

from __future__ import annotations

import argparse
import hashlib
from pathlib import Path

from timing import Parser
from versions import ROOT, checked_out, run_against

#: name -> (env id, keyword arguments, steps)
CONFIGS = {
    "default": ("sb3_cv_rl/Driving-v0", {}, 1500),
    "all keys, 6 walkers, 25 cars": ("sb3_cv_rl/Driving-v0", {
        "observations": ("camera", "lidar", "birdeye", "lidar_scan", "state"),
        "number_of_walkers": 6, "number_of_vehicles": 25}, 1500),
    "40 cars": ("sb3_cv_rl/Driving-v0", {"number_of_vehicles": 40}, 1500),
    "DrivingBook-v0 (256 px)": ("sb3_cv_rl/DrivingBook-v0", {}, 400),
    "continuous, loop town": ("sb3_cv_rl/Driving-v0", {"discrete": False, "town": "loop"}, 1500),
    "random town, 3 walkers": ("sb3_cv_rl/Driving-v0", {"town": "random", "number_of_walkers": 3}, 1500),
}


def child() -> None:
    """Print one digest per configuration (what the parent compares)."""
    import cv2
    import gymnasium as gym
    import numpy as np

    import sb3_cv_rl  # noqa: F401  (registers the envs; PYTHONPATH picks the tree)

    cv2.setNumThreads(1)
    for name, (env_id, kwargs, steps) in CONFIGS.items():
        env = gym.make(env_id, **kwargs)
        digest = hashlib.sha256()

        def add(observation: dict, digest=digest) -> None:
            for key in sorted(observation):
                digest.update(observation[key].tobytes())

        for seed in range(3):
            observation, _ = env.reset(seed=seed)
            env.action_space.seed(seed)
            add(observation)
            for _ in range(steps // 3):
                observation, reward, terminated, truncated, info = env.step(env.action_space.sample())
                add(observation)
                digest.update(np.float64(reward).tobytes())
                digest.update(str(info["collision"]).encode())
                if terminated or truncated:
                    observation, _ = env.reset()
                    add(observation)
        print(f"{name}\t{digest.hexdigest()[:16]}", flush=True)


def digests(tree: Path) -> dict[str, str]:
    result = run_against(tree, __file__, ["--child"])
    return dict(line.split("\t") for line in result.stdout.strip().splitlines())


def main() -> None:
    parser = Parser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ref", help="a git commit (or branch) to compare the working tree with")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child()
        return
    ours = digests(ROOT)
    if not args.ref:
        print("| configuration | digest |\n| --- | --- |")
        for name, value in ours.items():
            print(f"| {name} | `{value}` |")
        return
    with checked_out(args.ref) as tree:
        theirs = digests(tree)
    print(f"| configuration | `{args.ref}` | working tree | same |\n| --- | --- | --- | --- |")
    for name, value in ours.items():
        print(f"| {name} | `{theirs[name]}` | `{value}` | {'yes' if theirs[name] == value else 'NO'} |")
    if theirs != ours:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
