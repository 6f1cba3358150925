"""Checkpoints and ``train.py --resume``: after a SIGKILL, a Ctrl-C or a crash, a run continues
from its last checkpoint to its total steps, and ends as a normal run folder."""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import REPO_ROOT, sigint_as_usual

ENV = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONWARNINGS": "ignore::DeprecationWarning"}


def start_run(tmp_path: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(REPO_ROOT / "train.py"), "--output", "out", "--no-progress", *args],
                            cwd=tmp_path, env=ENV, stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                            preexec_fn=sigint_as_usual)


def stop_after_checkpoints(process: subprocess.Popen, checkpoints: int, sig: int) -> list[str]:
    """Send ``sig`` once the run has printed ``checkpoints`` checkpoint lines; its stderr lines."""
    lines = []
    assert process.stderr is not None
    for line in process.stderr:
        lines.append(line)
        if sum(text.startswith("checkpoint at") for text in lines) == checkpoints:
            process.send_signal(sig)
            break
    remaining = process.communicate(timeout=120)[1]
    return lines + remaining.splitlines(keepends=True)


def resume(tmp_path: Path, run_dir: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(REPO_ROOT / "train.py"), "--resume", str(run_dir), "--no-progress"],
                          cwd=tmp_path, env=ENV, capture_output=True, text=True, timeout=300)


def only_folder(root: Path) -> Path:
    folders = [p for p in root.glob("*/*") if p.is_dir()]  # pathlib's glob includes hidden (.partial) names
    assert len(folders) == 1, folders
    return folders[0]


def check_completed(run_dir: Path, total: int, resumed_from: int, episodes_before: int) -> list[dict[str, str]]:
    assert not run_dir.name.startswith(".") and run_dir.is_dir()
    assert not (run_dir / "checkpoint").exists()
    assert not list(run_dir.parent.glob(".*.partial"))
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["total_timesteps"] == total
    assert summary["resumed_from_step"] == resumed_from > 0
    assert summary["interrupted"] is False and summary["eval_episodes"] > 0
    with (run_dir / "progress.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    episodes = [int(row["episode"]) for row in rows]
    steps = [int(row["timesteps"]) for row in rows]
    assert episodes == list(range(1, len(rows) + 1))  # no duplicate or missing row
    assert steps == sorted(steps) and steps[-1] <= total
    assert [float(row["wall_time_s"]) for row in rows] == sorted(float(row["wall_time_s"]) for row in rows)
    assert sum(step <= resumed_from for step in steps) == episodes_before  # the checkpoint's episodes, kept
    assert any(step > resumed_from for step in steps)  # the resumed part added episodes
    return rows


# train every 4 steps: SB3 then stops at the requested steps exactly (the CartPole preset's
# rollouts of 256 steps would overshoot them, resumed or not)
DQN_RUN = ("--env", "CartPole-v1", "--timesteps", "6000", "--checkpoint-every", "1500", "--eval-episodes", "2",
           "--hyperparams", "learning_starts=500", "train_freq=4", "gradient_steps=1")


def test_a_killed_dqn_run_resumes_to_its_total_steps(tmp_path):
    lines = stop_after_checkpoints(start_run(tmp_path, *DQN_RUN), 2, signal.SIGKILL)
    partial = only_folder(tmp_path / "out")
    assert partial.name.endswith(".partial")
    state = json.loads((partial / "checkpoint" / "checkpoint.json").read_text())
    assert state["step"] == 3000, lines
    assert (partial / "checkpoint" / "replay_buffer.npz").is_file()
    result = resume(tmp_path, partial)
    assert result.returncode == 0, result.stderr
    assert f"resuming {partial} from step {state['step']:,}" in result.stderr
    run_dir = only_folder(tmp_path / "out")
    check_completed(run_dir, 6000, state["step"], state["episodes"])


def test_a_ctrl_c_run_resumes_to_its_total_steps(tmp_path):
    lines = stop_after_checkpoints(start_run(tmp_path, *DQN_RUN), 2, signal.SIGINT)
    assert any("interrupted" in line for line in lines), lines
    run_dir = only_folder(tmp_path / "out")
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["interrupted"] is True and not run_dir.name.startswith(".")
    state = json.loads((run_dir / "checkpoint" / "checkpoint.json").read_text())
    assert state["step"] == summary["total_timesteps"]  # Ctrl-C writes a checkpoint where it stopped
    result = resume(tmp_path, run_dir)
    assert result.returncode == 0, result.stderr
    check_completed(only_folder(tmp_path / "out"), 6000, state["step"], state["episodes"])


def test_a_killed_q_learner_resumes_to_its_total_steps(tmp_path):
    process = start_run(tmp_path, "--env", "FrozenLake-v1", "--timesteps", "600000", "--checkpoint-every", "100000",
                        "--eval-episodes", "10")
    stop_after_checkpoints(process, 2, signal.SIGKILL)
    partial = only_folder(tmp_path / "out")
    state = json.loads((partial / "checkpoint" / "checkpoint.json").read_text())
    assert 200_000 <= state["step"] < 300_000 and (partial / "checkpoint" / "qtable.npz").is_file()
    twin = partial.parent / partial.name.replace(".partial", "-twin.partial")
    shutil.copytree(partial, twin)
    result = resume(tmp_path, partial)
    assert result.returncode == 0, result.stderr
    run_dir = partial.parent / partial.name[1:-len(".partial")]
    # the same checkpoint resumed again gives the same run: the resumed env and learner are seeded
    assert resume(tmp_path, twin).returncode == 0
    check_completed(run_dir, 600_000, state["step"], state["episodes"])
    twin_dir = twin.parent / twin.name[1:-len(".partial")]
    with np.load(run_dir / "qtable.npz") as first, np.load(twin_dir / "qtable.npz") as second:
        assert np.array_equal(first["q_table"], second["q_table"])


def test_without_the_replay_buffer_a_checkpoint_has_none(tmp_path):
    lines = stop_after_checkpoints(start_run(tmp_path, *DQN_RUN, "--no-replay-checkpoint"), 1, signal.SIGKILL)
    partial = only_folder(tmp_path / "out")
    assert (partial / "checkpoint" / "model.zip").is_file(), lines
    assert not (partial / "checkpoint" / "replay_buffer.npz").exists()


@pytest.mark.parametrize("case", ["completed", "no checkpoint", "missing"])
def test_resume_refuses_what_it_cannot_continue(tmp_path, case):
    if case == "completed":
        finished = subprocess.run([sys.executable, str(REPO_ROOT / "train.py"), "--env", "sb3_cv_rl/FrozenLake-v0",
                                   "--output", "out", "--no-progress"], cwd=tmp_path, env=ENV, capture_output=True)
        assert finished.returncode == 0
        target, expected = only_folder(tmp_path / "out"), "that run completed"
    elif case == "no checkpoint":
        target = tmp_path / "out" / "x" / ".qlearning-s0-20260101-000000.partial"
        target.mkdir(parents=True)
        expected = "no checkpoint"
    else:
        target, expected = tmp_path / "nowhere", "no such folder"
    result = resume(tmp_path, target)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and expected in lines[0]


@pytest.mark.parametrize("kind", ["box", "box-lean", "box-lean-n-step", "dict", "lean-dict"])
def test_replay_buffers_round_trip_through_a_checkpoint(tmp_path, kind):
    from gymnasium import spaces
    from stable_baselines3.common.buffers import DictReplayBuffer, ReplayBuffer

    from sb3_cv_rl.policies import LeanDictReplayBuffer, LeanReplayBuffer
    from sb3_cv_rl.training.checkpoints import load_replay_buffer, save_replay_buffer

    image = spaces.Box(0, 255, (3, 8, 8), np.uint8)
    dict_space = spaces.Dict({"image": image, "state": spaces.Box(-1, 1, (2,), np.float32)})
    space = image if kind.startswith("box") else dict_space
    make = {
        "box": lambda: ReplayBuffer(50, image, spaces.Discrete(3), n_envs=2),
        "box-lean": lambda: ReplayBuffer(50, image, spaces.Discrete(3), n_envs=2, optimize_memory_usage=True,
                                         handle_timeout_termination=False),
        "box-lean-n-step": lambda: LeanReplayBuffer(50, image, spaces.Discrete(3), n_envs=2, n_steps=3),
        "dict": lambda: DictReplayBuffer(50, dict_space, spaces.Discrete(3), n_envs=2),
        "lean-dict": lambda: LeanDictReplayBuffer(50, dict_space, spaces.Discrete(3), n_envs=2),
    }[kind]
    buffer = make()
    rng = np.random.default_rng(0)

    def observation():
        if isinstance(space, spaces.Dict):
            return {key: rng.integers(0, 100, (2, *part.shape)).astype(part.dtype) for key, part in space.items()}
        return rng.integers(0, 100, (2, *space.shape)).astype(space.dtype)

    for step in range(37):  # beyond the 25 slots per env, so it wraps; episodes end, one by a time limit
        done = np.array([step % 7 == 6, step % 11 == 10])
        infos = [{"TimeLimit.truncated": bool(step % 22 == 21)}, {}]
        buffer.add(observation(), observation(), rng.integers(0, 3, (2, 1)), rng.random(2), done, infos)
    save_replay_buffer(buffer, tmp_path / "buffer.npz")
    restored = make()
    load_replay_buffer(restored, tmp_path / "buffer.npz")
    assert restored.pos == buffer.pos and restored.full is buffer.full is True
    if buffer.optimize_memory_usage:
        # the last transition's next observation is the slot a resumed run overwrites first:
        # the restored buffer ends that transition instead of bootstrapping from it
        last = buffer.pos - 1
        assert restored.dones[last].all() and not restored.timeouts[last].any()
        buffer.dones[last], buffer.timeouts[last] = 1.0, 0.0
    np.random.seed(3)
    first = buffer.sample(16)
    np.random.seed(3)
    second = restored.sample(16)
    for a, b in zip(first, second):
        if a is None:  # fields SB3 leaves empty (n-step discounts)
            assert b is None
        elif isinstance(a, dict):
            assert all(np.array_equal(a[key].numpy(), b[key].numpy()) for key in a)
        else:
            assert np.array_equal(a.numpy(), b.numpy())


def test_a_run_writes_no_checkpoint_at_its_last_step(tmp_path):
    process = start_run(tmp_path, "--env", "CartPole-v1", "--timesteps", "3000", "--checkpoint-every", "1500",
                        "--eval-episodes", "1", "--hyperparams", "learning_starts=500", "train_freq=4",
                        "gradient_steps=1")
    _, stderr = process.communicate(timeout=300)
    assert process.returncode == 0, stderr
    written = [line for line in stderr.splitlines() if line.startswith("checkpoint at")]
    assert written == ["checkpoint at 1500 steps"]  # not at 3000, where the run completes
    assert not (only_folder(tmp_path / "out") / "checkpoint").exists()


def test_resume_refuses_flags_that_would_change_the_run(tmp_path):
    result = subprocess.run([sys.executable, str(REPO_ROOT / "train.py"), "--resume", str(tmp_path), "--timesteps",
                             "5000"], cwd=tmp_path, env=ENV, capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    assert "give it without --timesteps (only --device, --threads and --no-progress apply)" in result.stderr
