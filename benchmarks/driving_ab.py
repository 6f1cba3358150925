"""Wall-clock steps per second of ``sb3_cv_rl/Driving-v0`` (default configuration), this working
tree against a git commit, in alternating runs: on a shared machine whose load moves a figure by
20-30 % within a minute, two versions can only be compared side by side in time. With
``--learn``, gradient steps per second of train.py's DQN preset for the env instead (a batch of
64 sampled from the replay buffer, Double-DQN targets, loss, backward, Adam), each tree with its
own preset and policy code; the TD loss alone, without the preset's teacher labels (``auxiliary``),
which older trees lack.

Each round runs the commit, then the working tree, each in a fresh process pinned to one core:
per seed (0, 1, 2), the best of ``--tries`` runs of ``--steps`` random steps from the same reset
(the run least slowed by other machines), then the median over seeds. The table gives every
round and the medians over rounds.

    python benchmarks/driving_ab.py --ref e08c964              # 6 rounds, about 2 min
    python benchmarks/driving_ab.py --ref e08c964 --rounds 10
    python benchmarks/driving_ab.py --ref e08c964 --learn      # 6 rounds, about 3 min
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from timing import Parser, core, pin_to, positive_int, time_random_steps
from versions import ROOT, checked_out, run_against

SEEDS = (0, 1, 2)
ENV_ID = "sb3_cv_rl/Driving-v0"


def learn_steps(steps: int) -> int:
    """Gradient steps per ``--learn`` run for ``--steps`` env steps: one in 20."""
    return max(steps // 20, 1)


def child(steps: int, tries: int, cpu: int) -> None:
    """Print this tree's steps per second (median over seeds of the best of ``tries``)."""
    pin_to(cpu)
    import cv2
    import gymnasium as gym

    import sb3_cv_rl  # noqa: F401  (registers the envs; PYTHONPATH picks the tree)

    cv2.setNumThreads(1)
    env = gym.make(ENV_ID)
    best = []
    for seed in SEEDS:
        fastest = min(time_random_steps(env, steps, seed) for _ in range(tries))
        best.append(steps / fastest)
    print(statistics.median(best))


def learn_child(steps: int, tries: int, cpu: int) -> None:
    """Print this tree's gradient steps per second of the Driving-v0 preset (the best of ``tries``
    runs of ``steps`` steps, on a buffer of 1,000 random-action transitions)."""
    pin_to(cpu)
    import time

    import cv2
    import torch

    from sb3_cv_rl.training import algorithms
    from sb3_cv_rl.training.env_factory import make_vec_env
    from sb3_cv_rl.training.episode_log import EpisodeLog
    from sb3_cv_rl.training.trainer import TrainSettings, plan_run

    cv2.setNumThreads(1)
    torch.set_num_threads(1)
    plan = plan_run(TrainSettings(env_id=ENV_ID, hyperparams={"buffer_size": 2000, "learning_starts": 1000}))
    env = make_vec_env(ENV_ID, plan.settings.env_kwargs, 1, 0, EpisodeLog(), reward_scale=plan.preset.reward_scale)
    model = algorithms.build_learner("dqn", env, plan.preset.learner_kwargs, 0, "cpu", plan.policy,
                                     double_q=plan.preset.double_q)
    model.learn(1000 + model.train_freq.frequency)  # fills the buffer; the optimiser has taken a step
    fastest = float("inf")
    for _ in range(tries):
        start = time.perf_counter()
        model.train(gradient_steps=steps, batch_size=model.batch_size)
        fastest = min(fastest, time.perf_counter() - start)
    print(steps / fastest)


def run(tree: Path, args: argparse.Namespace) -> float:
    flag, steps = ("--learn-child", learn_steps(args.steps)) if args.learn else ("--child", args.steps)
    result = run_against(tree, __file__, [flag, str(steps), str(args.tries), str(args.cpu)])
    return float(result.stdout.split()[-1])


def main() -> None:
    parser = Parser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ref", help="the git commit (or branch) to compare with (required)")
    parser.add_argument("--rounds", type=positive_int, default=6, help="alternating rounds (default 6)")
    parser.add_argument("--steps", type=positive_int, default=1000, help="steps per run (default 1000)")
    parser.add_argument("--tries", type=positive_int, default=3, help="runs per seed, the best counts (default 3)")
    parser.add_argument("--cpu", type=core, default=0, help="pin the runs to this core (-1: no pinning)")
    parser.add_argument("--learn", action="store_true",
                        help="gradient steps/s of the DQN preset instead (--steps / 20 gradient steps per run)")
    parser.add_argument("--child", nargs=3, type=int, help=argparse.SUPPRESS)
    parser.add_argument("--learn-child", nargs=3, type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child is not None:
        child(*args.child)
        return
    if args.learn_child is not None:
        learn_child(*args.learn_child)
        return
    if not args.ref:
        parser.error("--ref is required: the git commit to compare the working tree with")
    unit = "gradient steps/s" if args.learn else "steps/s"
    old, new = [], []
    with checked_out(args.ref) as tree:
        for r in range(args.rounds):
            old.append(run(tree, args))
            new.append(run(ROOT, args))
            print(f"  round {r + 1}: {args.ref} {old[-1]:,.1f}, working tree {new[-1]:,.1f} {unit}", flush=True)
    print(f"\n| round | `{args.ref}` | working tree | ratio |")
    print("| --- | ---: | ---: | ---: |")
    for r, (a, b) in enumerate(zip(old, new)):
        print(f"| {r + 1} | {a:,.1f} | {b:,.1f} | {b / a:.2f} |")
    a, b = statistics.median(old), statistics.median(new)
    wins = sum(y > x for x, y in zip(old, new))
    print(f"| median | {a:,.1f} | {b:,.1f} | {b / a:.2f} |")
    if args.learn:
        what = (f"gradient steps/s of the DQN preset: the best of {args.tries} runs of {learn_steps(args.steps)} "
                "gradient steps")
    else:
        what = f"steps/s: per seed {SEEDS} the best of {args.tries} runs of {args.steps} steps, median over seeds"
    print(f"\nDriving-v0 default configuration, {what}; the working tree faster in {wins} of {args.rounds} rounds")


if __name__ == "__main__":
    main()
