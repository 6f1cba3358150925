"""Where and why a driver hits cars on sb3_cv_rl/Driving-v0: every collision with a vehicle in
the evaluation episodes, with the ego's speed, whether it was inside the intersection, and how
long before the hit the intersection had been held by a traffic car, and whether braking then
(1 m/s², the book's hardest) could have stopped the ego before the intersection.

The driver is a run folder written by train.py (its best model, on the env its config.yaml
names), or ``rules`` / ``cruise`` (``sb3_cv_rl.envs.driving.rules_driver.RulesDriver``, with and without
its intersection rules). The episodes
are those of driving_agent.py's evaluation: 20 seeded 10,000 + seed.

    python benchmarks/driving_collisions.py trained/sb3_cv_rl-Driving-v0
    python benchmarks/driving_collisions.py cruise
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from driving_agent import ENV_ID, EVAL_EPISODES
from timing import Parser, positive_int

from sb3_cv_rl.envs.driving.rules_driver import RulesDriver, next_intersection
from sb3_cv_rl.errors import UsageError
from sb3_cv_rl.training.env_factory import make_env
from sb3_cv_rl.training.evaluation import evaluate
from sb3_cv_rl.training.loading import load_model, read_run_config
from sb3_cv_rl.training.trainer import EVAL_SEED_OFFSET

BRAKING = 1.0  # [m/s^2] the book's action -1


class IntersectionLog(gym.Wrapper):
    """Records, every step, the ego's speed and the route's next intersection (its distance,
    <= 0 inside it, and whether a traffic car holds a conflicting lane); one list per episode."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.episodes: list[list[tuple[float, float | None, bool]]] = []

    def reset(self, **kwargs: Any):
        self.episodes.append([])
        return self.env.reset(**kwargs)

    def step(self, action: Any):
        result = self.env.step(action)
        world = self.env.unwrapped
        self.episodes[-1].append((float(world._simulation.ego.speed), *next_intersection(world)))
        return result


def collision_row(trace: list[tuple[float, float | None, bool]], dt: float) -> dict[str, Any]:
    """What the last steps (``dt`` seconds each) of an episode that ended hitting a car say about the hit."""
    speed, distance, _ = trace[-1]
    held = 0  # steps the intersection had been held, counted back from the hit
    while held < len(trace) and trace[-1 - held][2]:
        held += 1
    row: dict[str, Any] = {"speed": speed, "inside": distance is not None and distance <= 0,
                           "held_s": held * dt}
    if held:
        speed_then, distance_then, _ = trace[-held]
        row.update(distance_then=distance_then, speed_then=speed_then, stop_m=speed_then ** 2 / (2 * BRAKING))
    return row


def approach_speed(traces: list[list[tuple[float, float | None, bool]]]) -> float:
    """Mean speed over the steps within 10 m before an intersection."""
    speeds = [speed for trace in traces for speed, distance, _ in trace if distance is not None and 0 < distance < 10]
    return float(np.mean(speeds)) if speeds else float("nan")


def main() -> None:
    parser = Parser(description=__doc__.splitlines()[0])
    parser.add_argument("driver", help="a run folder, or rules / cruise")
    parser.add_argument("--seed", type=int, default=0, help="episodes seeded 10,000 + seed (default 0)")
    parser.add_argument("--episodes", type=positive_int, default=EVAL_EPISODES, help="episodes (default 20)")
    args = parser.parse_args()

    if args.driver in ("rules", "cruise"):
        env = IntersectionLog(gym.make(ENV_ID))
        agent: Any = RulesDriver(env, intersections=args.driver == "rules")
    else:
        path = Path(args.driver)
        if not path.exists():
            parser.error(f"{path}: no such run folder (or give rules / cruise)")
        try:
            env = IntersectionLog(make_env(ENV_ID, read_run_config(path).get("env_kwargs")))
            agent = load_model(path, env=env, device="cpu")
        except UsageError as error:
            parser.error(str(error))
    result = evaluate(agent, env, args.episodes, seed=args.seed + EVAL_SEED_OFFSET)
    dt = env.unwrapped.config.dt
    hits = [(episode, collision_row(trace, dt)) for episode, (trace, end) in enumerate(zip(env.episodes, result.ends))
            if end == "collision: vehicle"]

    print(f"{args.driver} on {ENV_ID}, {args.episodes} episodes seeded {args.seed + EVAL_SEED_OFFSET:,}: "
          f"{len(hits)} hit a car; mean speed within 10 m before an intersection "
          f"{approach_speed(env.episodes):.1f} m/s\n")
    print("| episode | speed at the hit (m/s) | inside the intersection | held by a car for (s) "
          "| when it was taken: distance to it (m) | speed (m/s) | stopping distance (m) |")
    print("| ---: | ---: | --- | ---: | ---: | ---: | ---: |")
    for episode, row in hits:
        then = (f"{row['distance_then']:.1f} | {row['speed_then']:.1f} | {row['stop_m']:.1f}"
                if "distance_then" in row else "– | – | –")
        print(f"| {episode} | {row['speed']:.1f} | {'yes' if row['inside'] else 'no'} | {row['held_s']:.1f} | {then} |")
    stoppable = sum(1 for _, row in hits if "distance_then" in row and row["distance_then"] >= row["stop_m"])
    print(f"\n{stoppable} of {len(hits)} hits: the ego was at least its stopping distance from the intersection when "
          "a car took it")


if __name__ == "__main__":
    main()
