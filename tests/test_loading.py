"""Safe model loading: nothing in a zip is unpickled unless the user says they trust it."""

from __future__ import annotations

import base64
import json
import pickle
import zipfile
from pathlib import Path

import pytest

from sb3_cv_rl.errors import UsageError
from tests.conftest import REPO_ROOT


class CreateFile:
    """A harmless payload: unpickling it creates (opens for writing) a file."""

    def __init__(self, path: Path) -> None:
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, "w"))


def save_cartpole_model(path: Path) -> Path:
    from stable_baselines3 import DQN

    model = DQN("MlpPolicy", "CartPole-v1", learning_starts=10, seed=0)
    model.learn(50)
    model.save(path)
    return path


def craft(source: Path, target: Path, marker: Path) -> Path:
    """``source`` with its exploration schedule replaced by a pickle that creates ``marker``
    (DQN rebuilds that schedule after loading, so a trusted load still works)."""
    with zipfile.ZipFile(source) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    data = json.loads(members["data"])
    data["exploration_schedule"][":serialized:"] = base64.b64encode(pickle.dumps(CreateFile(marker))).decode()
    members["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(target, "w") as archive:
        for name, content in members.items():
            archive.writestr(name, content)
    return target


def last_json(stdout: str) -> dict:
    return json.loads("\n".join(stdout.strip().splitlines()[:-1]))


def test_a_crafted_zip_is_refused_without_running_its_payload(run_cli, tmp_path):
    marker = tmp_path / "payload-ran"
    zip_path = craft(save_cartpole_model(tmp_path / "clean.zip"), tmp_path / "crafted.zip", marker)
    result = run_cli("evaluate", str(zip_path), "--env", "CartPole-v1", "--episodes", "1")
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "--trust-pickle" in lines[0] and "unpickling" in lines[0]
    assert not marker.exists()

    # the same zip with --trust-pickle goes through SB3's load, which runs the payload
    result = run_cli("evaluate", str(zip_path), "--env", "CartPole-v1", "--episodes", "1", "--trust-pickle")
    assert result.returncode == 0, result.stderr
    assert marker.exists()


def test_a_crafted_zip_in_a_run_folder_loads_from_its_config_and_never_runs_the_payload(run_cli, tmp_path):
    result = run_cli("--env", "CartPole-v1", "--timesteps", "300", "--output", "out", "--no-progress",
                     "--eval-episodes", "1", "--hyperparams", "learning_starts=100", script="train.py")
    assert result.returncode == 0, result.stderr
    run_dir = next((tmp_path / "out").glob("*/*"))
    marker = tmp_path / "payload-ran"
    craft(run_dir / "model.zip", run_dir / "crafted.zip", marker)
    (run_dir / "crafted.zip").replace(run_dir / "model.zip")
    result = run_cli("evaluate", str(run_dir), "--episodes", "2")
    assert result.returncode == 0, result.stderr
    assert not marker.exists()


def test_a_clean_run_evaluates_identically_both_ways(run_cli, tmp_path):
    result = run_cli("--env", "CartPole-v1", "--timesteps", "2000", "--output", "out", "--no-progress",
                     "--eval-episodes", "1", "--hyperparams", "learning_starts=500", script="train.py")
    assert result.returncode == 0, result.stderr
    run_dir = next((tmp_path / "out").glob("*/*"))
    safe = run_cli("evaluate", str(run_dir), "--episodes", "3")
    trusted = run_cli("evaluate", str(run_dir), "--episodes", "3", "--trust-pickle")
    assert safe.returncode == 0 and trusted.returncode == 0, safe.stderr + trusted.stderr
    assert last_json(safe.stdout) == last_json(trusted.stdout)


def test_load_model_gives_the_same_actions_as_sb3_load(tmp_path):
    import numpy as np
    from stable_baselines3 import DQN

    import sb3_cv_rl
    from sb3_cv_rl.training.trainer import TrainSettings, train

    summary = train(TrainSettings(env_id="CartPole-v1", timesteps=1500, eval_episodes=0, output=str(tmp_path),
                                  hyperparams={"learning_starts": 200}, progress=False))
    run_dir = Path(summary["run_dir"])
    safe = sb3_cv_rl.load_model(run_dir)
    plain = DQN.load(run_dir / "model.zip")
    observations = np.random.default_rng(0).uniform(-1, 1, size=(64, 4)).astype(np.float32)
    assert np.array_equal(safe.predict(observations, deterministic=True)[0],
                          plain.predict(observations, deterministic=True)[0])
    assert safe.num_timesteps == plain.num_timesteps >= 1500


@pytest.mark.parametrize("trust_pickle", [False, True])
def test_spaces_that_differ_are_one_line_naming_both(tmp_path, trust_pickle):
    from sb3_cv_rl.training.env_factory import make_env
    from sb3_cv_rl.training.loading import load_model
    from sb3_cv_rl.training.trainer import TrainSettings, train

    summary = train(TrainSettings(env_id="CartPole-v1", timesteps=300, eval_episodes=0, output=str(tmp_path),
                                  hyperparams={"learning_starts": 100}, progress=False))
    with pytest.raises(UsageError) as error:
        load_model(summary["run_dir"], env=make_env("Acrobot-v1"), trust_pickle=trust_pickle)
    message = str(error.value)
    assert "\n" not in message
    assert "Box(shape (4,), float32)" in message and "(6,)" in message


def test_the_cli_names_both_spaces_and_exits_2(run_cli, tmp_path):
    result = run_cli("--env", "CartPole-v1", "--timesteps", "300", "--output", "out", "--no-progress",
                     "--eval-episodes", "0", "--hyperparams", "learning_starts=100", script="train.py")
    run_dir = next((tmp_path / "out").glob("*/*"))
    result = run_cli("evaluate", str(run_dir), "--env", "MountainCar-v0", "--episodes", "1")
    assert result.returncode == 2
    assert "observation space" in result.stderr and "MountainCar-v0 has Box" in result.stderr


@pytest.mark.parametrize("name", ["sb3_cv_rl-Driving-v0", "sb3_cv_rl-Pong-v0"])
def test_shipped_agents_load_without_any_unpickling(monkeypatch, name):
    import cloudpickle

    def refuse(*args, **kwargs):
        raise AssertionError("unpickled")

    monkeypatch.setattr(cloudpickle, "loads", refuse)
    monkeypatch.setattr(pickle, "loads", refuse)
    import sb3_cv_rl

    model = sb3_cv_rl.load_model(REPO_ROOT / "trained" / name, device="cpu")
    assert model.num_timesteps > 0


def test_q_tables_load_through_load_model(tmp_path):
    import sb3_cv_rl
    from sb3_cv_rl.tabular import QLearner
    from sb3_cv_rl.training.trainer import TrainSettings, train

    summary = train(TrainSettings(env_id="sb3_cv_rl/FrozenLake-v0", timesteps=500, eval_episodes=0,
                                  output=str(tmp_path), progress=False))
    learner = sb3_cv_rl.load_model(summary["run_dir"])
    assert isinstance(learner, QLearner) and learner.q_table.shape == (16, 4)


PLAIN_SB3_PREDICT = """
import sys, numpy as np
from stable_baselines3 import DQN
model = DQN.load(sys.argv[1], device="cpu")
assert not any(name.startswith("sb3_cv_rl") for name in sys.modules), "sb3_cv_rl was imported"
frames = np.random.default_rng(0).integers(0, 256, (8, 4, 80, 80), dtype=np.uint8)
print(" ".join(str(int(model.predict(frame, deterministic=True)[0])) for frame in frames))
"""


def test_the_shipped_pong_agent_loads_with_plain_sb3():
    """The issue asks for a Pong zip that ``stable_baselines3.DQN.load`` reads without our package:
    a fresh process that imports only SB3 predicts what ``load_model`` predicts."""
    import subprocess
    import sys

    import numpy as np

    import sb3_cv_rl

    path = REPO_ROOT / "trained" / "sb3_cv_rl-Pong-v0" / "best_model.zip"
    result = subprocess.run([sys.executable, "-c", PLAIN_SB3_PREDICT, str(path)], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr
    model = sb3_cv_rl.load_model(REPO_ROOT / "trained" / "sb3_cv_rl-Pong-v0", device="cpu")
    frames = np.random.default_rng(0).integers(0, 256, (8, 4, 80, 80), dtype=np.uint8)
    assert result.stdout.split() == [str(int(model.predict(frame, deterministic=True)[0])) for frame in frames]
