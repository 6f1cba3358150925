#!/usr/bin/env bash
# Train the Pong-v0 preset for a fixed budget of env steps and print its score curve.
#
#   benchmarks/pong_learn.sh                    # 1,000,000 steps (the preset) on the CPU
#   benchmarks/pong_learn.sh 200000 cuda        # a GPU run: steps, then --device
#
# The run folder goes under runs/pong_learn/; the curve is benchmarks/score_curve.py's table.
set -euo pipefail
cd "$(dirname "$0")/.."
steps="${1:-1000000}"
device="${2:-auto}"
python=".venv/bin/python"
[ -x "$python" ] || python="python3"
output="runs/pong_learn"
"$python" train.py --env sb3_cv_rl/Pong-v0 --timesteps "$steps" --device "$device" --output "$output" --no-progress
run_dir="$(ls -td "$output"/sb3_cv_rl-Pong-v0/dqn-* | head -1)"
"$python" benchmarks/score_curve.py "$run_dir" --bin $(( steps / 20 > 0 ? steps / 20 : 1 ))
