"""Instructions per step of ``sb3_cv_rl/Driving-v0`` (default configuration, or ``--vehicles N``
traffic cars), counted by
valgrind's cachegrind: a figure that does not move with the machine's load, for comparing two
versions of the code on a shared, noisy machine where wall-clock runs differ by 20-30 %.

Each count is the difference between two runs that differ only in the number of steps (3 seeds,
random actions, resets included), so imports and building the town cancel out. Fewer
instructions is not the same as less time (cache misses and OpenCV's SIMD loops weigh
differently), but at this size a step is mostly the fixed cost of small numpy, OpenCV and
Python calls, which instructions track well. Needs ``valgrind`` on the PATH.

    python benchmarks/driving_instructions.py                # this working tree (about 1 min)
    python benchmarks/driving_instructions.py --ref e08c964  # and that commit, side by side
    python benchmarks/driving_instructions.py --ref e08c964 --vehicles 40   # heavy traffic
"""

from __future__ import annotations

import argparse
import re
import shutil
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from timing import Parser, positive_int
from versions import ROOT, checked_out, run_against

SEEDS = (0, 1, 2)


def child(steps: int, vehicles: int | None) -> None:
    """Run ``steps`` random steps per seed (what valgrind counts)."""
    import cv2
    import gymnasium as gym

    import sb3_cv_rl  # noqa: F401  (registers the envs; PYTHONPATH picks the tree)

    cv2.setNumThreads(1)
    env = gym.make("sb3_cv_rl/Driving-v0", **({} if vehicles is None else {"number_of_vehicles": vehicles}))
    for seed in SEEDS:
        env.reset(seed=seed)
        env.action_space.seed(seed)
        for _ in range(steps):
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            if terminated or truncated:
                env.reset()


def instructions(tree: Path, steps: int, vehicles: int | None) -> int:
    """cachegrind's instruction count of a run of ``steps`` steps per seed against ``tree``."""
    extra = [] if vehicles is None else ["--vehicles", str(vehicles)]
    result = run_against(tree, __file__, ["--child", str(steps), *extra],
                         prefix=["valgrind", "--tool=cachegrind", "--cache-sim=no",
                                 "--cachegrind-out-file=/dev/null"],
                         env={"PYTHONHASHSEED": "0", "OPENBLAS_NUM_THREADS": "1"})
    match = re.search(r"I\s+refs:\s+([\d,]+)", result.stderr)
    if match is None:
        raise SystemExit(f"error: no instruction count in valgrind's output for {tree}")
    return int(match.group(1).replace(",", ""))


def per_step(tree: Path, steps: int, vehicles: int | None, warmup: int = 10) -> float:
    """Instructions per step: (run of warmup + steps) - (run of warmup), over all seeds' steps."""
    with ThreadPoolExecutor(2) as pool:  # the two runs at once, one per core
        short, long = pool.map(lambda n: instructions(tree, n, vehicles), (warmup, warmup + steps))
    return (long - short) / (steps * len(SEEDS))


def main() -> None:
    parser = Parser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=positive_int, default=300, help="counted steps per seed (default 300)")
    parser.add_argument("--ref", help="a git commit (or branch) to count beside the working tree")
    parser.add_argument("--vehicles", type=positive_int, help="traffic cars (default: the configuration's 10)")
    parser.add_argument("--child", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child is not None:
        child(args.child, args.vehicles)
        return
    if shutil.which("valgrind") is None:
        print("error: valgrind is not on the PATH (Debian/Ubuntu: apt install valgrind)", file=sys.stderr)
        raise SystemExit(2)
    rows = [("working tree", per_step(ROOT, args.steps, args.vehicles))]
    if args.ref:
        with checked_out(args.ref) as tree:
            rows.insert(0, (f"`{args.ref}`", per_step(tree, args.steps, args.vehicles)))
    first = rows[0][1]
    print(f"\n| code | instructions per step | x {rows[0][0]} |")
    print("| --- | ---: | ---: |")
    for name, value in rows:
        print(f"| {name} | {value:,.0f} | {value / first:.3f} |")
    cars = "default configuration" if args.vehicles is None else f"{args.vehicles} traffic cars"
    print(f"\nDriving-v0 {cars}, random actions, seeds {SEEDS}, {args.steps} steps each "
          "(valgrind cachegrind, one OpenBLAS thread, PYTHONHASHSEED=0)")


if __name__ == "__main__":
    main()
