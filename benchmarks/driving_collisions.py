"""Where and why a driver hits cars on sb3_cv_rl/Driving-v0: every collision with a vehicle in
the evaluation episodes, with the ego's speed, whether it was inside the intersection, and how
long before the hit the intersection had been held by a traffic car, and whether braking then
(1 m/s², the book's hardest) could have stopped the ego before the intersection. Then, over
every step within 40 m of an intersection that a car holds, whether the cars that hold it show
in the LIDAR image and in the dashcam image, and in how many dashcam pixels: each image is
rendered again with those cars taken out, so buildings and the sensors' reach hide them as they
do in the observation. And the same for the crossing cars that hold nothing yet but will ask
before the ego could be on its connector, the other cars the rules driver slows for.

The driver is a run folder written by train.py (its best model, on the env its config.yaml
names), or ``rules`` / ``cruise`` (``sb3_cv_rl.envs.driving.rules_driver.RulesDriver``, with and without
its intersection rules). The episodes
are those of driving_agent.py's evaluation: 20 seeded 10,000 + seed.

    python benchmarks/driving_collisions.py trained/sb3_cv_rl-Driving-v0
    python benchmarks/driving_collisions.py cruise
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from driving_agent import ENV_ID, EVAL_EPISODES
from timing import Parser, positive_int

from sb3_cv_rl.envs.driving.rules_driver import RulesDriver, contesting_cars, next_intersection
from sb3_cv_rl.envs.driving.visibility import Seen, SensorView
from sb3_cv_rl.errors import UsageError
from sb3_cv_rl.training.env_factory import make_env
from sb3_cv_rl.training.evaluation import evaluate
from sb3_cv_rl.training.loading import load_model, read_run_config
from sb3_cv_rl.training.trainer import EVAL_SEED_OFFSET

BRAKING = 1.0  # [m/s^2] the book's action -1
VIEW_BINS = ((0.0, 8.0), (8.0, 16.0), (16.0, 25.0), (25.0, 40.0))  # [m] the ego's distance to the intersection


class Step(NamedTuple):
    speed: float  # [m/s] the ego's
    distance: float | None  # [m] to the route's next intersection, <= 0 inside it, None: none near
    held: Seen | None  # the traffic cars that hold or drive a conflicting lane of it; None: none
    coming: Seen | None  # the crossing cars that will ask for one before the ego could be on its
    # connector (the rules driver slows for them), none holding one yet; None: none


class IntersectionLog(gym.Wrapper):
    """Records a :class:`Step` every step; one list per episode."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.episodes: list[list[Step]] = []
        self.sensors = SensorView(env.unwrapped)

    def reset(self, **kwargs: Any):
        self.episodes.append([])
        return self.env.reset(**kwargs)

    def step(self, action: Any):
        result = self.env.step(action)
        world = self.env.unwrapped
        ahead, speed = next_intersection(world), float(world._simulation.ego.speed)
        if ahead is None:
            self.episodes[-1].append(Step(speed, None, None, None))
            return result
        coming = contesting_cars(world, ahead, speed, world.config.discrete_acc[-1])[len(ahead.holders):]
        groups = [cars for cars in (ahead.holders, coming) if cars]
        seen = iter(self.sensors.seen_each(groups))  # one rendering of the scene as it is for both
        self.episodes[-1].append(Step(speed, ahead.distance, next(seen) if ahead.holders else None,
                                      next(seen) if coming else None))
        return result


def view_rows(traces: list[list[Step]], field: str) -> list[dict[str, Any]]:
    """Per bin of the ego's distance to the intersection, over the steps where it has cars of
    ``field`` (``held`` or ``coming``): the steps, the share of them where those cars show in
    the LIDAR image and in the dashcam image, and the median of the dashcam pixels they change
    where they show."""
    rows = []
    for low, high in VIEW_BINS:
        steps = [seen for trace in traces for step in trace if (seen := getattr(step, field)) is not None
                 and step.distance is not None and low < step.distance <= high]
        pixels = [seen.camera_px for seen in steps if seen.camera_px > 0]
        rows.append({"bin": (low, high), "steps": len(steps),
                     "lidar": float(np.mean([seen.lidar_px > 0 for seen in steps])) if steps else float("nan"),
                     "camera": len(pixels) / len(steps) if steps else float("nan"),
                     "camera_px": float(np.median(pixels)) if pixels else float("nan")})
    return rows


def collision_row(trace: list[Step], dt: float) -> dict[str, Any]:
    """What the last steps (``dt`` seconds each) of an episode that ended hitting a car say about the hit."""
    speed, distance = trace[-1].speed, trace[-1].distance
    held = 0  # steps the intersection had been held, counted back from the hit
    while held < len(trace) and trace[-1 - held].held is not None:
        held += 1
    row: dict[str, Any] = {"speed": speed, "inside": distance is not None and distance <= 0,
                           "held_s": held * dt}
    if held:
        speed_then, distance_then = trace[-held].speed, trace[-held].distance
        row.update(distance_then=distance_then, speed_then=speed_then, stop_m=speed_then ** 2 / (2 * BRAKING))
    return row


def approach_speed(traces: list[list[Step]]) -> float:
    """Mean speed over the steps within 10 m before an intersection."""
    speeds = [step.speed for trace in traces for step in trace if step.distance is not None and 0 < step.distance < 10]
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

    config = env.unwrapped.config
    sensors = (f"what they change of the LIDAR image ({config.obs_range:g} m square, "
               f"{config.obs_range - config.d_behind:g} m of it ahead) and of the dashcam's ({config.camera_fov:g}°, "
               f"{config.obs_size} x {config.obs_size} px)")
    for field, cars in (("held", "The cars holding the intersection ahead"),
                        ("coming", "The crossing cars that will ask for it before the ego could be on it, none "
                                   "holding one yet (the rules driver slows for them)")):
        print(f"\n{cars}: {sensors}\n")
        print("| distance to the intersection (m) | steps | they show in the LIDAR image | in the dashcam image "
              "| dashcam pixels they change (median, where they show) |")
        print("| --- | ---: | ---: | ---: | ---: |")
        for row in view_rows(env.episodes, field):
            low, high = row["bin"]
            print(f"| {low:g}–{high:g} | {row['steps']} | {row['lidar']:.2f} | {row['camera']:.2f} "
                  f"| {row['camera_px']:.1f} |")


if __name__ == "__main__":
    main()
