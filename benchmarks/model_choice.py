"""Does choosing between a run's best model and its last model on fresh episodes (the
``choice_episodes`` preset key) keep the better driver? For each run folder written by train.py
with periodic evaluations: the choice as train.py makes it (both models on ``--choice``
episodes seeded ``seed + 40,000``), then both models on the evaluation episodes (20 seeded
``seed + 10,000``, as the final evaluation and driving_agent.py play them), so the kept model's
figures stand beside the ones of the model the choice passed over.

Each run is judged on its own env (its config.yaml's env and env_kwargs) with the run's own
seed. A run whose best model is its last one has nothing to choose and is left out.

    python benchmarks/model_choice.py trained/sb3_cv_rl-Driving-v0 runs/driving_agent2/*/*/dqn-s*
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from timing import Parser, positive_int

from sb3_cv_rl.errors import UsageError
from sb3_cv_rl.training import algorithms
from sb3_cv_rl.training.env_factory import make_env
from sb3_cv_rl.training.evaluation import evaluate
from sb3_cv_rl.training.loading import load_model, read_run_config
from sb3_cv_rl.training.trainer import CHOICE_SEED_OFFSET, EVAL_SEED_OFFSET, pick_model

EVAL_EPISODES = 20


def judge(run: Path, choice_episodes: int, eval_episodes: int) -> dict[str, Any] | None:
    """The choice between ``run``'s best and last model, and both models' evaluation figures;
    None where the run kept no best model apart from its last one."""
    config = read_run_config(run)
    if not (run / algorithms.BEST_MODEL_FILE).is_file():
        raise UsageError(f"{run} has no {algorithms.BEST_MODEL_FILE}: it was trained without eval_every")
    env = make_env(config["env_id"], config.get("env_kwargs"))
    seed = int(config.get("seed", 0))
    try:
        best, last = (load_model(run / name, env=env, device="cpu") for name in (algorithms.BEST_MODEL_FILE,
                                                                                 algorithms.MODEL_FILES["dqn"]))
        if best.num_timesteps == last.num_timesteps:
            return None
        choice = pick_model(best, last, env, choice_episodes, seed + CHOICE_SEED_OFFSET,
                            config.get("select_by") or "mean_return")
        tested = {name: evaluate(model, env, eval_episodes, seed=seed + EVAL_SEED_OFFSET).summary()
                  for name, model in (("best model", best), ("last model", last))}
    finally:
        env.close()
    return {"run": run, "best_step": best.num_timesteps, "last_step": last.num_timesteps, "choice": choice,
            "tested": tested}


def figures(summary: dict[str, Any]) -> str:
    """Route completion / collisions where the env has them, else the mean return."""
    if summary.get("route_completion") is not None:
        return f"{summary['route_completion']:.3f} / {summary['collision_rate']:.2f}"
    return f"{summary['mean_return']:.2f}"


def main() -> None:
    parser = Parser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path, help="run folders written by train.py with eval_every")
    parser.add_argument("--choice", type=positive_int, default=20, help="episodes of the choice (default 20)")
    parser.add_argument("--episodes", type=positive_int, default=EVAL_EPISODES,
                        help="evaluation episodes (default 20)")
    args = parser.parse_args()
    for run in args.runs:
        if not run.is_dir():
            parser.error(f"{run}: no such run folder")

    print(f"Choice on {args.choice} episodes seeded seed + {CHOICE_SEED_OFFSET:,}, then both models on the "
          f"{args.episodes} evaluation episodes seeded seed + {EVAL_SEED_OFFSET:,} "
          "(route completion / collisions, or mean return)\n")
    print("| run | best model at | last model at | choice: best / last | kept | evaluation: best model "
          "| last model | kept model |")
    print("| --- | ---: | ---: | --- | --- | --- | --- | --- |")
    for run in args.runs:
        try:
            row = judge(run, args.choice, args.episodes)
        except UsageError as error:
            parser.error(str(error))
        if row is None:
            print(f"| {run} | – | – | best model is the last one | – | – | – | – |", flush=True)
            continue
        choice, tested = row["choice"], row["tested"]
        print(f"| {run} | {row['best_step']:,} | {row['last_step']:,} | {figures(choice['best_model'])}, "
              f"{figures(choice['last_model'])} | {choice['kept']} | {figures(tested['best model'])} "
              f"| {figures(tested['last model'])} | {figures(tested[choice['kept']])} |", flush=True)


if __name__ == "__main__":
    main()
