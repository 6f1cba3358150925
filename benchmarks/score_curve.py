"""The score curve of a run folder's ``progress.csv``, as a table, and when it first reached
given scores.

Training episodes are binned by env steps; each row gives the bin's mean return and the wall
time at its end. A score counts as reached at the first episode where the mean of the last
``--window`` training episodes (epsilon-greedy, so below a deterministic evaluation) gets there.

    python benchmarks/score_curve.py runs/sb3_cv_rl-Pong-v0/dqn-s0-...   # Pong: 0, +10, +18
    python benchmarks/score_curve.py RUN --bin 50000 --scores 100 200
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

from timing import Parser, positive_int

parser = Parser(description=__doc__.split("\n\n")[0])
parser.add_argument("run", type=Path, help="a run folder written by train.py (or its .partial folder)")
parser.add_argument("--bin", type=positive_int, default=25_000, help="env steps per row")
parser.add_argument("--window", type=positive_int, default=10, help="episodes in the running mean")
parser.add_argument("--scores", type=float, nargs="+", default=[0.0, 10.0, 18.0], help="scores to find")
args = parser.parse_args()
progress = args.run / "progress.csv"
if not progress.is_file():
    sys.exit(f"error: {progress} does not exist; pass a run folder written by train.py")
with progress.open() as file:
    rows = [{key: float(value) for key, value in row.items() if value != ""} for row in csv.DictReader(file)]
if not rows:
    sys.exit(f"error: {progress} has no finished episode yet")

print(f"{args.run}: {len(rows)} training episodes, {int(rows[-1]['timesteps']):,} steps, "
      f"{rows[-1]['wall_time_s'] / 60:.1f} min")
print(f"\n{'steps up to':>12}  {'episodes':>8}  {'mean return':>11}  {'wall min':>8}")
bins: dict[int, list[dict[str, float]]] = {}
for row in rows:  # an episode belongs to the bin in which it ended
    bins.setdefault(-(-int(row["timesteps"]) // args.bin), []).append(row)
for index, members in bins.items():
    mean = sum(row["return"] for row in members) / len(members)
    edge = min(index * args.bin, int(rows[-1]["timesteps"]))  # the last row ends where the run is
    print(f"{edge:>12,}  {len(members):>8}  {mean:>11.2f}  {members[-1]['wall_time_s'] / 60:>8.1f}")

print(f"\n{'score':>6}  {'reached at step':>15}  {'wall min':>8}   (mean of {args.window} training episodes)")
for score in args.scores:
    reached = None
    for index in range(args.window - 1, len(rows)):
        window = rows[index - args.window + 1:index + 1]
        if sum(r["return"] for r in window) / args.window >= score:
            reached = rows[index]
            break
    if reached is None:
        print(f"{score:>+6.0f}  {'not reached':>15}")
    else:
        print(f"{score:>+6.0f}  {int(reached['timesteps']):>15,}  {reached['wall_time_s'] / 60:>8.1f}")

summary = args.run / "summary.json"
if summary.is_file():
    data = json.loads(summary.read_text())
    history = data.get("best_model_history") or []
    if history:
        print("\nperiodic evaluations (deterministic): " + ", ".join(
            f"{int(entry['timesteps']):,}: {entry['mean_return']:+.1f}" for entry in history))
    if data.get("mean_return") is not None:
        print(f"final evaluation of {data.get('evaluated_model')}: {data['mean_return']:+.2f} ± "
              f"{data['std_return']:.2f} over {data['eval_episodes']} episodes")
