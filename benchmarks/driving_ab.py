"""Wall-clock steps per second of ``sb3_cv_rl/Driving-v0`` (default configuration), this working
tree against a git commit, in alternating runs: on a shared machine whose load moves a figure by
20-30 % within a minute, two versions can only be compared side by side in time.

Each round runs the commit, then the working tree, each in a fresh process pinned to one core:
per seed (0, 1, 2), the best of ``--tries`` runs of ``--steps`` random steps from the same reset
(the run least slowed by other machines), then the median over seeds. The table gives every
round and the medians over rounds.

    python benchmarks/driving_ab.py --ref e08c964              # 6 rounds, about 2 min
    python benchmarks/driving_ab.py --ref e08c964 --rounds 10
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from timing import Parser, core, pin_to, positive_int, time_random_steps
from versions import ROOT, checked_out, run_against

SEEDS = (0, 1, 2)


def child(steps: int, tries: int, cpu: int) -> None:
    """Print this tree's steps per second (median over seeds of the best of ``tries``)."""
    pin_to(cpu)
    import cv2
    import gymnasium as gym

    import sb3_cv_rl  # noqa: F401  (registers the envs; PYTHONPATH picks the tree)

    cv2.setNumThreads(1)
    env = gym.make("sb3_cv_rl/Driving-v0")
    best = []
    for seed in SEEDS:
        fastest = min(time_random_steps(env, steps, seed) for _ in range(tries))
        best.append(steps / fastest)
    print(statistics.median(best))


def run(tree: Path, args: argparse.Namespace) -> float:
    result = run_against(tree, __file__, ["--child", str(args.steps), str(args.tries), str(args.cpu)])
    return float(result.stdout.split()[-1])


def main() -> None:
    parser = Parser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ref", help="the git commit (or branch) to compare with (required)")
    parser.add_argument("--rounds", type=positive_int, default=6, help="alternating rounds (default 6)")
    parser.add_argument("--steps", type=positive_int, default=1000, help="steps per run (default 1000)")
    parser.add_argument("--tries", type=positive_int, default=3, help="runs per seed, the best counts (default 3)")
    parser.add_argument("--cpu", type=core, default=0, help="pin the runs to this core (-1: no pinning)")
    parser.add_argument("--child", nargs=3, type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child is not None:
        child(*args.child)
        return
    if not args.ref:
        parser.error("--ref is required: the git commit to compare the working tree with")
    old, new = [], []
    with checked_out(args.ref) as tree:
        for r in range(args.rounds):
            old.append(run(tree, args))
            new.append(run(ROOT, args))
            print(f"  round {r + 1}: {args.ref} {old[-1]:,.0f}, working tree {new[-1]:,.0f} steps/s", flush=True)
    print(f"\n| round | `{args.ref}` | working tree | ratio |")
    print("| --- | ---: | ---: | ---: |")
    for r, (a, b) in enumerate(zip(old, new)):
        print(f"| {r + 1} | {a:,.0f} | {b:,.0f} | {b / a:.2f} |")
    a, b = statistics.median(old), statistics.median(new)
    wins = sum(y > x for x, y in zip(old, new))
    print(f"| median | {a:,.0f} | {b:,.0f} | {b / a:.2f} |")
    print(f"\nDriving-v0 default configuration, steps/s: per seed {SEEDS} the best of {args.tries} runs of "
          f"{args.steps} steps, median over seeds; the working tree faster in {wins} of {args.rounds} rounds")


if __name__ == "__main__":
    main()
