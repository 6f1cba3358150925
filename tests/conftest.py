"""Shared fixtures: a fresh run root per test, and one torch thread (tests run in parallel)."""

from __future__ import annotations

import os
import signal
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]


def sigint_as_usual() -> None:
    """``preexec_fn`` for a run that a test stops with SIGINT: a suite started in the background
    (``nohup``, ``&``) hands its children SIGINT ignored, and Python then never raises
    KeyboardInterrupt."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.fixture(autouse=True, scope="session")
def _one_torch_thread():
    import torch

    torch.set_num_threads(1)


@pytest.fixture
def run_cli(tmp_path):
    """Run ``sb3-cv-rl`` (or ``train.py``) in a subprocess; returns the CompletedProcess."""
    import subprocess

    def run(*args: str, script: str | None = None, timeout: float = 300):
        command = [sys.executable, str(REPO_ROOT / script)] if script else [sys.executable, "-m", "sb3_cv_rl.cli"]
        env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONWARNINGS": "ignore::DeprecationWarning"}
        return subprocess.run(command + list(args), capture_output=True, text=True, cwd=tmp_path,
                              timeout=timeout, env=env)

    return run
