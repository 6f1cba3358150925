"""How a trained driving agent's actions agree with a teacher's on the agent's own drives of
sb3_cv_rl/Driving-v0: at every step of the evaluation episodes, the action the agent takes
beside the one the teacher (rules, or rules-visible: the rules driver reacting only to the
cars the images show) would take in that state, by the simulator's label of the intersection
ahead (none within 40 m, free, contested). Per label: the steps, the share where the two
accelerate alike (brake, hold, accelerate) and steer alike, and, of the steps where the
teacher brakes, the share where the agent brakes too.

The driver is a run folder written by train.py (its best model, on the env its config.yaml
names); the episodes are those of driving_agent.py's evaluation, 20 seeded 10,000 + seed.

    python benchmarks/teacher_agreement.py trained/sb3_cv_rl-Driving-v0
    python benchmarks/teacher_agreement.py RUN --teacher rules --episodes 5
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from driving_agent import ENV_ID, EVAL_EPISODES
from timing import Parser, positive_int

from sb3_cv_rl.envs.driving.labels import INTERSECTION_CLASSES, IntersectionLabel, TeacherAction
from sb3_cv_rl.errors import UsageError
from sb3_cv_rl.training.demonstrations import TEACHERS
from sb3_cv_rl.training.env_factory import make_env
from sb3_cv_rl.training.evaluation import evaluate
from sb3_cv_rl.training.loading import load_model, read_run_config
from sb3_cv_rl.training.trainer import EVAL_SEED_OFFSET

N_STEER = 3  # the driving world's discrete actions: acceleration * 3 + steering
BRAKE = 0


class AgreementLog(gym.Wrapper):
    """Records, for every action taken, the intersection label and the teacher's action of the
    observation it was taken on: rows of (label, teacher's action, action taken)."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.rows: list[tuple[int, int, int]] = []
        self._labels: tuple[int, int] = (0, 0)

    def _keep(self, info: dict[str, Any]) -> None:
        self._labels = (int(info["intersection"]), int(info["teacher_action"]))

    def reset(self, **kwargs: Any):
        observation, info = self.env.reset(**kwargs)
        self._keep(info)
        return observation, info

    def step(self, action: Any):
        self.rows.append((*self._labels, int(np.asarray(action).reshape(-1)[0])))
        result = self.env.step(action)
        self._keep(result[4])
        return result


def agreement_rows(rows: list[tuple[int, int, int]]) -> list[dict[str, Any]]:
    """Per intersection label: steps, acceleration and steering agreement, and of the steps
    where the teacher brakes, the share where the agent brakes too (NaN where none)."""
    table = np.asarray(rows, dtype=np.int64).reshape(-1, 3)
    out = []
    for label, name in enumerate(INTERSECTION_CLASSES):
        label_rows = table[table[:, 0] == label]
        teacher, agent = label_rows[:, 1], label_rows[:, 2]
        brakes = teacher // N_STEER == BRAKE

        def share(alike: np.ndarray) -> float:
            return float(np.mean(alike)) if len(alike) else np.nan

        out.append({"label": name, "steps": len(label_rows),
                    "acceleration": share(teacher // N_STEER == agent // N_STEER),
                    "steering": share(teacher % N_STEER == agent % N_STEER),
                    "teacher_brakes": int(brakes.sum()), "agent_brakes_too": share(agent[brakes] // N_STEER == BRAKE)})
    return out


def main() -> None:
    parser = Parser(description=__doc__.splitlines()[0])
    parser.add_argument("run", help="a run folder of sb3_cv_rl/Driving-v0")
    parser.add_argument("--teacher", choices=sorted(TEACHERS), default="rules-visible",
                        help="the teacher to compare with (default rules-visible)")
    parser.add_argument("--seed", type=int, default=0, help="episodes seeded 10,000 + seed (default 0)")
    parser.add_argument("--episodes", type=positive_int, default=EVAL_EPISODES, help="episodes (default 20)")
    args = parser.parse_args()

    path = Path(args.run)
    if not path.exists():
        parser.error(f"{path}: no such run folder")
    try:
        env = make_env(ENV_ID, read_run_config(path).get("env_kwargs"))
        env = AgreementLog(IntersectionLabel(TeacherAction(env, TEACHERS[args.teacher]())))
        agent = load_model(path, env=env, device="cpu")
    except (UsageError, ValueError) as error:
        parser.error(str(error))
    result = evaluate(agent, env, args.episodes, seed=args.seed + EVAL_SEED_OFFSET)
    print(f"{args.run} beside {args.teacher} on its own drives, {args.episodes} episodes seeded "
          f"{args.seed + EVAL_SEED_OFFSET:,}: route completion {np.mean(result.route_completions):.3f}\n")
    print("| intersection ahead | steps | acceleration alike | steering alike | teacher brakes (steps) "
          "| the agent brakes too |")
    print("| --- | ---: | ---: | ---: | ---: | ---: |")
    for row in agreement_rows(env.rows):
        print(f"| {row['label']} | {row['steps']} | {row['acceleration']:.2f} | {row['steering']:.2f} "
              f"| {row['teacher_brakes']} | {row['agent_brakes_too']:.2f} |")


if __name__ == "__main__":
    main()
