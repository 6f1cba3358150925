"""Steps per second of the driving world beside highway-env, random actions, same process.

Measures ``sb3_cv_rl/Driving-v0`` (default observations: camera + lidar + state, 64 px, 10 cars),
each sensor on its own, the 256-pixel book preset ``sb3_cv_rl/DrivingBook-v0``, and highway-env's
``highway-fast-v0`` with ``LidarObservation`` and with ``GrayscaleObservation`` (128 x 64, 4
frames). Every env is made with ``gymnasium.make`` (so with its usual wrappers), stepped with
random actions from a fixed seed, and reset when an episode ends (resets are part of the time).
Each figure is the median over ``--repeats`` runs (seeds 0, 1, 2, ...), taken round-robin: the
first run of every case, then the second of every case, and so on.

    python benchmarks/driving_speed.py            # about 70 s on the 2-core VM
    python benchmarks/driving_speed.py --quick    # a rough look in under a minute
    python benchmarks/driving_speed.py --profile  # cProfile of the default config instead
    python benchmarks/driving_speed.py --panel docs/driving_panel.png  # the README picture
"""

from __future__ import annotations

import statistics
import warnings

import cv2
import gymnasium as gym
import numpy as np
from timing import Parser, core, pin_to, positive_int, time_random_steps

import sb3_cv_rl  # noqa: F401  (registers the envs)

parser = Parser(description=__doc__.split("\n\n")[0])
parser.add_argument("--steps", type=positive_int, default=3000, help="steps per run of our envs")
parser.add_argument("--highway-steps", type=positive_int, default=150, help="steps per run of highway-env")
parser.add_argument("--repeats", type=positive_int, default=3, help="runs per env; the median is reported")
parser.add_argument("--quick", action="store_true", help="fewer steps and repeats")
parser.add_argument("--cpu", type=core, default=0, help="pin the process to this CPU core (-1: no pinning)")
parser.add_argument("--profile", action="store_true", help="profile Driving-v0 (default) and print where the time goes")
parser.add_argument("--panel", metavar="PNG", help="write the rgb_array panel of a short drive to this file instead")
args = parser.parse_args()
if args.quick:
    args.steps, args.highway_steps, args.repeats = 1000, 60, 1
cv2.setNumThreads(1)  # one core: OpenCV worker threads only cost time on 64-pixel images
pin_to(args.cpu)


def steps_per_second(make, steps: int, seed: int = 0) -> float:
    """Random-action steps per second of the env ``make()`` builds (resets included)."""
    env = make()
    elapsed = time_random_steps(env, steps, seed)
    env.close()
    return steps / elapsed


def ours(env_id: str = "sb3_cv_rl/Driving-v0", **kwargs):
    return lambda: gym.make(env_id, **kwargs)


def highway(observation: dict):
    def make():
        import highway_env

        gym.register_envs(highway_env)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return gym.make("highway-fast-v0", config={"observation": observation})
    return make


CASES = [
    ("Driving-v0 default (camera+lidar+state, 64 px)", ours(), "ours"),
    ("Driving-v0 camera only", ours(observations=("camera",)), "ours"),
    ("Driving-v0 lidar only", ours(observations=("lidar",)), "ours"),
    ("Driving-v0 lidar only, lidar_backend=pymunk", ours(observations=("lidar",), lidar_backend="pymunk"), "ours"),
    ("Driving-v0 birdeye only", ours(observations=("birdeye",)), "ours"),
    ("Driving-v0 lidar_scan only (240 beams)", ours(observations=("lidar_scan",)), "ours"),
    ("Driving-v0 state only", ours(observations=("state",)), "ours"),
    ("DrivingBook-v0 (book params, 256 px)", ours("sb3_cv_rl/DrivingBook-v0"), "ours"),
    ("highway-fast-v0 LidarObservation", highway({"type": "LidarObservation"}), "highway"),
    ("highway-fast-v0 GrayscaleObservation 128x64", highway({
        "type": "GrayscaleObservation", "observation_shape": (128, 64), "stack_size": 4,
        "weights": [0.2989, 0.5870, 0.1140], "scaling": 1.75}), "highway"),
]


def profile() -> None:
    import cProfile
    import pstats

    env = gym.make("sb3_cv_rl/Driving-v0")
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(args.steps)]

    def run() -> None:
        for action in actions:
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()

    profiler = cProfile.Profile()
    profiler.runcall(run)
    pstats.Stats(profiler).sort_stats("cumulative").print_stats(40)


def panel(path: str, seed: int = 9, steps: int = 70) -> None:
    """The render panel of DrivingBook-v0 (25 cars, 8 walkers) after a short lane-keeping drive."""
    env = gym.make("sb3_cv_rl/DrivingBook-v0", render_mode="rgb_array", discrete=False,
                   number_of_vehicles=25, number_of_walkers=8)
    obs, _ = env.reset(seed=seed)
    for _ in range(steps):
        lateral, minus_delta_yaw, speed, vehicle_front = obs["state"]
        steer = np.clip(-0.3 * lateral + 1.0 * minus_delta_yaw, -0.3, 0.3) / 0.3  # right is +
        accel = 0.3 if speed < 7 and not vehicle_front else -0.6
        obs, _, terminated, truncated, _ = env.step(np.array([accel, steer], np.float32))
        if terminated or truncated:
            break
    cv2.imwrite(path, cv2.cvtColor(env.render(), cv2.COLOR_RGB2BGR))
    print(f"wrote {path}")


def main() -> None:
    if args.profile:
        profile()
        return
    if args.panel:
        panel(args.panel)
        return
    for _, make, _ in CASES:
        make()  # build once outside the timing (imports, map rasters)
    # round-robin: run r of every case, then run r + 1, so that the runs of one case are spread
    # over the whole benchmark and a few busy seconds on a shared machine hit one run, not all
    runs: dict[str, list[float]] = {name: [] for name, _, _ in CASES}
    for r in range(args.repeats):
        for name, make, kind in CASES:
            steps = args.steps if kind == "ours" else args.highway_steps
            runs[name].append(steps_per_second(make, steps, seed=r))
        print(f"  round {r + 1} of {args.repeats} done", flush=True)
    results = []
    for name, _, kind in CASES:
        results.append((name, statistics.median(runs[name]), kind))
        print(f"  measured {name}: {', '.join(f'{v:,.0f}' for v in runs[name])} steps/s")
    anchor = next(v for n, v, k in results if n.startswith("highway-fast-v0 Lidar"))
    print()
    print(f"| env (random actions, {'pinned to CPU ' + str(args.cpu) if args.cpu >= 0 else 'unpinned'}) "
          "| steps/s (median) | x highway-fast-v0 Lidar |")
    print("| --- | ---: | ---: |")
    for name, value, _ in results:
        print(f"| {name} | {value:,.0f} | {value / anchor:,.1f} |")
    print(f"\nnumpy {np.__version__}, gymnasium {gym.__version__}; "
          f"{args.steps} steps x {args.repeats} runs (highway-env: {args.highway_steps})")


if __name__ == "__main__":
    main()
