"""Where and why a driver hits cars on sb3_cv_rl/Driving-v0: every collision with a vehicle in
the evaluation episodes, with the ego's speed, whether it was inside the intersection, and how
long before the hit the intersection had been held by a traffic car, and whether braking then
(1 m/s², the book's hardest) could have stopped the ego before the intersection. Then, over
every step within 25 m of an intersection that a car holds, whether one of the cars that hold
it is inside the LIDAR image's square and inside the dashcam's view, and how many dashcam
pixels wide: what the sensors could show of a held intersection (buildings that may hide a car
are not taken into account).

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

from sb3_cv_rl.envs.driving.env import DrivingEnv
from sb3_cv_rl.envs.driving.geometry import box_corners
from sb3_cv_rl.envs.driving.rendering import Dashcam, EgoWindow
from sb3_cv_rl.envs.driving.rules_driver import RulesDriver, next_intersection
from sb3_cv_rl.envs.driving.vehicles import CAR_LENGTH, CAR_WIDTH
from sb3_cv_rl.errors import UsageError
from sb3_cv_rl.training.env_factory import make_env
from sb3_cv_rl.training.evaluation import evaluate
from sb3_cv_rl.training.loading import load_model, read_run_config
from sb3_cv_rl.training.trainer import EVAL_SEED_OFFSET

BRAKING = 1.0  # [m/s^2] the book's action -1
VIEW_BINS = ((0.0, 8.0), (8.0, 16.0), (16.0, 25.0))  # [m] the ego's distance to the held intersection


class Step(NamedTuple):
    speed: float  # [m/s] the ego's
    distance: float | None  # [m] to the route's next intersection, <= 0 inside it, None: none near
    held: bool  # a traffic car holds or drives a conflicting lane of it
    in_lidar: bool  # one of those cars has a corner inside the LIDAR image's square
    camera_px: float  # the widest of them in the dashcam image [px]; 0: none in its view


def holders_seen(world: DrivingEnv, holders: list[int], dashcam: Dashcam) -> tuple[bool, float]:
    """Whether any of the traffic cars ``holders`` has a corner inside the LIDAR image's square,
    and the width in dashcam pixels of the widest one in the dashcam's view (0: none), by the
    dashcam's own pinhole geometry; buildings that may hide a car are not taken into account."""
    config, ego = world.config, world._simulation.ego
    poses = world._simulation.traffic.poses[holders]
    corners = box_corners(poses[:, 0], poses[:, 1], poses[:, 2], CAR_LENGTH, CAR_WIDTH)  # (N, 4, 2)
    window = EgoWindow(ego.x, ego.y, ego.heading, config.obs_range, config.d_behind, config.obs_size)
    offsets = corners - (ego.x, ego.y)
    ahead, right = offsets @ window.forward, offsets @ window.right  # [m] in the LIDAR image's frame
    in_lidar = bool(np.any((ahead >= -config.d_behind) & (ahead <= window.ahead) & (np.abs(right) <= window.half)))
    camera_x, camera_y, fx, fy, rx, ry = dashcam.pose(ego.x, ego.y, ego.heading)
    relative = corners - (camera_x, camera_y)
    depth, right = relative @ (fx, fy), relative @ (rx, ry)
    in_front = depth > dashcam.near
    u = np.clip(dashcam.cx + dashcam.focal * right / np.where(in_front, depth, 1.0), 0.0, dashcam.width)
    widths = np.where(in_front.any(axis=1), np.where(in_front, u, -np.inf).max(axis=1)
                      - np.where(in_front, u, np.inf).min(axis=1), 0.0)
    return in_lidar, float(widths.max())


class IntersectionLog(gym.Wrapper):
    """Records a :class:`Step` every step; one list per episode."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.episodes: list[list[Step]] = []
        config = env.unwrapped.config
        self.dashcam = Dashcam(config.obs_size, config.obs_size, config.camera_fov)

    def reset(self, **kwargs: Any):
        self.episodes.append([])
        return self.env.reset(**kwargs)

    def step(self, action: Any):
        result = self.env.step(action)
        world = self.env.unwrapped
        distance, holders = next_intersection(world)
        in_lidar, camera_px = holders_seen(world, holders, self.dashcam) if holders else (False, 0.0)
        self.episodes[-1].append(Step(float(world._simulation.ego.speed), distance, bool(holders), in_lidar,
                                      camera_px))
        return result


def view_rows(traces: list[list[Step]]) -> list[dict[str, Any]]:
    """Per bin of the ego's distance to a held intersection: the steps, the share of them where
    the LIDAR square and the dashcam's view hold one of the cars that hold it, and the median
    width in dashcam pixels of the widest one in view."""
    rows = []
    for low, high in VIEW_BINS:
        steps = [step for trace in traces for step in trace
                 if step.held and step.distance is not None and low < step.distance <= high]
        widths = [step.camera_px for step in steps if step.camera_px > 0]
        rows.append({"bin": (low, high), "steps": len(steps),
                     "lidar": float(np.mean([step.in_lidar for step in steps])) if steps else float("nan"),
                     "camera": len(widths) / len(steps) if steps else float("nan"),
                     "camera_px": float(np.median(widths)) if widths else float("nan")})
    return rows


def collision_row(trace: list[Step], dt: float) -> dict[str, Any]:
    """What the last steps (``dt`` seconds each) of an episode that ended hitting a car say about the hit."""
    speed, distance = trace[-1].speed, trace[-1].distance
    held = 0  # steps the intersection had been held, counted back from the hit
    while held < len(trace) and trace[-1 - held].held:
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
    print(f"\nThe cars holding the intersection ahead: in the LIDAR image ({config.obs_range:g} m square, "
          f"{config.obs_range - config.d_behind:g} m of it ahead) and in the dashcam's {config.camera_fov:g}° view "
          f"({config.obs_size} px wide)\n")
    print("| distance to the intersection (m) | steps | inside the LIDAR square | inside the dashcam's view "
          "| the widest one's width in the dashcam (px, median) |")
    print("| --- | ---: | ---: | ---: | ---: |")
    for row in view_rows(env.episodes):
        low, high = row["bin"]
        print(f"| {low:g}–{high:g} | {row['steps']} | {row['lidar']:.2f} | {row['camera']:.2f} "
              f"| {row['camera_px']:.1f} |")


if __name__ == "__main__":
    main()
