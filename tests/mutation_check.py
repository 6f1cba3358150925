"""A mutation check of the driving world's tests: each hand-made mutation of the traffic, the
LIDAR, the dashcam or the reward must make some test fail. A mutation that passes every test
shows a part of the world that the suite does not guard.

    python tests/mutation_check.py            # every mutation (a few minutes)
    python tests/mutation_check.py --list     # the mutations, without running them

Each mutation is applied to a copy of the repository in a temporary folder (the working tree
is never touched), and the driving tests run there. Exit status 1 if any mutation survives.
(Not collected by pytest: the file name does not start with ``test_``.)
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DRIVING_TESTS = ["tests/test_driving_world.py", "tests/test_driving_env.py"]

# (name, file, text, mutated text)
MUTATIONS = [
    ("IDM acceleration +0.3 m/s²", "sb3_cv_rl/envs/driving/vehicles.py",
     "accelerations.append(min(max(acceleration, -IDM_MAX_BRAKING), IDM_ACCELERATION))",
     "accelerations.append(min(max(acceleration + 0.3, -IDM_MAX_BRAKING), IDM_ACCELERATION))"),
    ("traffic ignores stop lines (enters intersections without a reservation)", "sb3_cv_rl/envs/driving/vehicles.py",
     "if on_road[lanes[i]] and reserved[i] < 0 and to_stop_line < ahead.gap[i]:",
     "if False and on_road[lanes[i]] and reserved[i] < 0 and to_stop_line < ahead.gap[i]:"),
    ("traffic blind to cars beyond its next connector", "sb3_cv_rl/envs/driving/vehicles.py",
     "            if after not in following:", "            if False:"),
    ("IDM minimum gap 2 m -> 3 m", "sb3_cv_rl/envs/driving/vehicles.py",
     "IDM_MIN_GAP = 2.0", "IDM_MIN_GAP = 3.0"),
    ("LIDAR distances 10 % short", "sb3_cv_rl/envs/driving/world.py",
     "return cast_rays(origin, first_angle, n_rays, max_range, segments)",
     "return 0.9 * cast_rays(origin, first_angle, n_rays, max_range, segments)"),
    ("LIDAR image without its rays' hits", "sb3_cv_rl/envs/driving/sensors.py",
     "flat_ends = distance.repeat(2)", "flat_ends = (0 * distance + self.max_range).repeat(2)"),
    ("dashcam focal length 20 % longer", "sb3_cv_rl/envs/driving/rendering.py",
     "self.focal = (width / 2) / math.tan(math.radians(fov) / 2)",
     "self.focal = 1.2 * (width / 2) / math.tan(math.radians(fov) / 2)"),
    ("reward's constant term -0.1 -> -0.2", "sb3_cv_rl/envs/driving/env.py",
     "+ rewards[\"r_out\"] + 5 * rewards[\"r_steer\"] + 0.2 * rewards[\"r_lat\"] - 0.1)",
     "+ rewards[\"r_out\"] + 5 * rewards[\"r_steer\"] + 0.2 * rewards[\"r_lat\"] - 0.2)"),
]


def copy_repo(target: Path) -> None:
    ignore = shutil.ignore_patterns(".git", ".venv", "runs", "trained", ".pytest_cache", ".ruff_cache",
                                    ".mypy_cache", "__pycache__", "*.egg-info")
    shutil.copytree(REPO, target, ignore=ignore, dirs_exist_ok=True)
    (target / "trained").symlink_to(REPO / "trained")


def survives(name: str, relative: str, text: str, mutated: str, workdir: Path) -> bool:
    path = workdir / relative
    source = (REPO / relative).read_text()
    if source.count(text) != 1:
        raise SystemExit(f"error: mutation {name!r}: the text to mutate occurs {source.count(text)} times "
                         f"in {relative}; update tests/mutation_check.py")
    path.write_text(source.replace(text, mutated))
    try:
        env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(workdir)}
        check = subprocess.run([sys.executable, "-c", "import sb3_cv_rl; print(sb3_cv_rl.__file__)"],
                               cwd=workdir, env=env, capture_output=True, text=True)
        assert check.stdout.strip().startswith(str(workdir)), f"the copy is not the one imported: {check.stdout}"
        result = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:warnings", "-p",
                                 "no:cacheprovider", *DRIVING_TESTS], cwd=workdir, env=env,
                                capture_output=True, text=True)
        return result.returncode == 0
    finally:
        path.write_text(source)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--list", action="store_true", help="print the mutations and stop")
    args = parser.parse_args()
    if args.list:
        for name, relative, *_ in MUTATIONS:
            print(f"{relative}: {name}")
        return 0
    survivors = []
    with tempfile.TemporaryDirectory(prefix="sb3-cv-rl-mutants-") as folder:
        workdir = Path(folder) / "repo"
        copy_repo(workdir)
        for name, relative, text, mutated in MUTATIONS:
            alive = survives(name, relative, text, mutated, workdir)
            print(f"{'SURVIVED' if alive else 'killed  '}  {name}", flush=True)
            if alive:
                survivors.append(name)
    print(f"\n{len(MUTATIONS) - len(survivors)} of {len(MUTATIONS)} mutations make a test fail")
    return 1 if survivors else 0


if __name__ == "__main__":
    sys.exit(main())
