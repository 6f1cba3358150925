"""Run folders: ``runs/<env-slug>/<algo>-s<seed>-<YYYYmmdd-HHMMSS>/``.

A run is written into a hidden ``.<name>.partial`` folder and renamed when complete, so a
crash or a bad setting never leaves a half-written run folder behind.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import time
from pathlib import Path
from typing import Any

import yaml

from sb3_cv_rl.atomic_write import write_text_atomic

CONFIG_FILE = "config.yaml"
SUMMARY_FILE = "summary.json"
PROGRESS_FILE = "progress.csv"
CURVE_FILE = "learning_curve.png"
VALUE_MAP_FILE = "value_policy.png"


def env_slug(env_id: str) -> str:
    """A folder name for an env id: ``sb3_cv_rl/FrozenLake-v0`` -> ``sb3_cv_rl-FrozenLake-v0``."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", env_id).strip("-")


class RunFolder:
    """The folder one training run writes.

    :param output: the root (``runs`` by default).
    :param env_id: the env trained on.
    :param algo: the learner's name.
    :param seed: the run's seed.
    """

    def __init__(self, output: str | Path, env_id: str, algo: str, seed: int) -> None:
        parent = Path(output) / env_slug(env_id)
        name = f"{algo}-s{seed}-{time.strftime('%Y%m%d-%H%M%S')}"
        final, suffix = parent / name, 1
        while final.exists() or (parent / f".{final.name}.partial").exists():
            final, suffix = parent / f"{name}-{suffix}", suffix + 1
        self.final_path = final
        self.path = parent / f".{final.name}.partial"
        self.path.mkdir(parents=True)

    @classmethod
    def reopen(cls, run_dir: str | Path) -> RunFolder:
        """An existing run folder to continue (``train.py --resume``): a completed folder goes
        back under its hidden ``.partial`` name until it completes again."""
        folder = cls.__new__(cls)
        run_dir = Path(run_dir)
        match = re.fullmatch(r"\.(.+)\.partial", run_dir.name)
        if match:
            folder.final_path, folder.path = run_dir.parent / match.group(1), run_dir
        else:
            folder.final_path, folder.path = run_dir, run_dir.parent / f".{run_dir.name}.partial"
            os.replace(run_dir, folder.path)
        return folder

    def file(self, name: str) -> Path:
        return self.path / name

    def write_yaml(self, name: str, data: dict[str, Any]) -> Path:
        return write_text_atomic(self.file(name), yaml.safe_dump(data, sort_keys=False))

    def write_json(self, name: str, data: dict[str, Any]) -> Path:
        return write_text_atomic(self.file(name), json.dumps(data, indent=2) + "\n")

    def finish(self) -> Path:
        """Move the complete run to its final name and return it."""
        os.replace(self.path, self.final_path)
        self.path = self.final_path
        return self.final_path

    def discard(self) -> None:
        shutil.rmtree(self.path, ignore_errors=True)


def read_config(run_dir: Path) -> dict[str, Any]:
    with open(run_dir / CONFIG_FILE) as handle:
        return yaml.safe_load(handle)
