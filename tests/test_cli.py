"""The command line, in subprocesses like a user runs it, with tiny budgets."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import yaml

from tests.conftest import REPO_ROOT, sigint_as_usual

RUN_FILES_TABULAR = {"qtable.npz", "config.yaml", "progress.csv", "learning_curve.png", "summary.json",
                     "value_policy.png"}
SUMMARY_KEYS = {"env_id", "algo", "seed", "total_timesteps", "wall_time_s", "eval_episodes", "mean_return",
                "std_return"}


def only_run_dir(root: Path) -> Path:
    runs = [p for p in root.glob("*/*") if p.is_dir()]
    assert len(runs) == 1, runs
    return runs[0]


def test_train_tabular_then_evaluate_and_record(run_cli, tmp_path):
    result = run_cli("--env", "sb3_cv_rl/FrozenLake-v0", "--seed", "1", "--output", "out", script="train.py")
    assert result.returncode == 0, result.stderr
    run_dir = only_run_dir(tmp_path / "out")
    assert run_dir.parent.name == "sb3_cv_rl-FrozenLake-v0"
    assert run_dir.name.startswith("qlearning-s1-")
    assert {p.name for p in run_dir.iterdir()} == RUN_FILES_TABULAR
    summary = json.loads((run_dir / "summary.json").read_text())
    assert SUMMARY_KEYS <= set(summary)
    assert summary["success_rate"] == 1.0 and summary["interrupted"] is False
    last_line = result.stdout.strip().splitlines()[-1]
    assert last_line.startswith("sb3_cv_rl/FrozenLake-v0 qlearning seed 1: mean return 1.000")
    assert last_line.endswith(str(run_dir.relative_to(tmp_path)))
    config = yaml.safe_load((run_dir / "config.yaml").read_text())
    assert config["hyperparams"]["gamma"] == 0.9 and config["total_timesteps"] == 20000
    progress = (run_dir / "progress.csv").read_text().splitlines()
    assert progress[0] == "episode,timesteps,return,length,wall_time_s" and len(progress) > 100

    gif = tmp_path / "episode.gif"
    result = run_cli("evaluate", str(run_dir), "--episodes", "5", "--record", str(gif))
    assert result.returncode == 0, result.stderr
    assert "success 1.000 over 5 episodes" in result.stdout.strip().splitlines()[-1]
    from PIL import Image

    with Image.open(gif) as image:
        assert image.n_frames == 7  # reset frame + 6 moves of the shortest path

    result = run_cli("evaluate", str(run_dir), "--episodes", "20", "--epsilon", "1", "--no-progress")
    assert result.returncode == 0, result.stderr
    lines = result.stdout.strip().splitlines()
    assert lines[-1].endswith("over 20 episodes, random actions with probability 1.0")
    figures = json.loads("\n".join(lines[:-1]))
    assert figures["epsilon"] == 1.0 and figures["success_rate"] < 1.0  # random walks rarely reach the goal


def test_train_dqn_on_vectors_and_plain_sb3_load(run_cli, tmp_path):
    result = run_cli("train", "--env", "CartPole-v1", "--timesteps", "600", "--output", "out", "--no-progress",
                     "--eval-episodes", "2", "--n-envs", "2",
                     "--hyperparams", "learning_starts=100", "policy_kwargs={net_arch: [16]}")
    assert result.returncode == 0, result.stderr
    run_dir = only_run_dir(tmp_path / "out")
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["algo"] == "dqn" and summary["eval_episodes"] == 2 and summary["total_timesteps"] >= 600
    assert "success_rate" not in summary
    # an MLP on a vector: one torch thread, chosen and recorded by train.py
    assert yaml.safe_load((run_dir / "config.yaml").read_text())["torch_threads"] == 1
    code = (
        "import sys, gymnasium as gym\n"
        "from stable_baselines3 import DQN\n"
        f"model = DQN.load({str(run_dir / 'model.zip')!r})\n"
        "obs, _ = gym.make('CartPole-v1').reset(seed=0)\n"
        "print(model.predict(obs, deterministic=True)[0], model.policy.q_net.q_net[0].out_features)\n"
    )
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert loaded.returncode == 0, loaded.stderr
    assert loaded.stdout.split()[-1] == "16"


def test_dqn_on_discrete_observations(run_cli, tmp_path):
    result = run_cli("train", "--env", "sb3_cv_rl/GridWorld-v0", "--algo", "dqn", "--timesteps", "300",
                     "--output", "out", "--no-progress", "--eval-episodes", "1",
                     "--hyperparams", "learning_starts=50")
    assert result.returncode == 0, result.stderr
    run_dir = only_run_dir(tmp_path / "out")
    assert (run_dir / "model.zip").is_file() and run_dir.name.startswith("dqn-s0-")
    result = run_cli("evaluate", str(run_dir / "model.zip"), "--episodes", "1")
    assert result.returncode == 0, result.stderr


def test_list_envs_prints_every_id_with_spaces(run_cli):
    from sb3_cv_rl.registration import registered_ids

    result = run_cli("list-envs")
    assert result.returncode == 0, result.stderr
    for env_id in registered_ids():
        assert env_id in result.stdout
    assert "sb3_cv_rl/GridWorld-v0" in result.stdout and "Discrete(6) | Discrete(4)" in result.stdout


def test_ctrl_c_leaves_a_usable_interrupted_run(tmp_path):
    command = [sys.executable, str(REPO_ROOT / "train.py"), "--env", "CartPole-v1", "--timesteps", "1000000",
               "--output", "out", "--no-progress", "--hyperparams", "learning_starts=100"]
    process = subprocess.Popen(command, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               preexec_fn=sigint_as_usual)
    deadline = time.time() + 120
    while not list((tmp_path / "out").glob("*/.*.partial/config.yaml")) and time.time() < deadline:
        time.sleep(0.2)
    time.sleep(3.0)  # inside learn()
    process.send_signal(signal.SIGINT)
    stdout, stderr = process.communicate(timeout=120)
    assert process.returncode == 0, stderr
    run_dir = only_run_dir(tmp_path / "out")
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["interrupted"] is True
    assert 0 < summary["total_timesteps"] < 1_000_000
    assert (run_dir / "model.zip").is_file() and (run_dir / "learning_curve.png").is_file()
    assert "INTERRUPTED" in stdout.strip().splitlines()[-1]


def test_record_random_episode_gif(run_cli, tmp_path):
    result = run_cli("record", "--env", "sb3_cv_rl/GridWorld-v0", "--out", "grid.gif", "--max-steps", "5",
                     "--env-kwargs", "layout=[SFFFF, FFFFG]")
    assert result.returncode == 0, result.stderr
    from PIL import Image

    with Image.open(tmp_path / "grid.gif") as image:
        assert image.n_frames >= 2 and image.size == (5 * 64, 2 * 64)
    assert "grid.gif" in result.stdout.strip().splitlines()[-1]


def test_record_keeps_every_n_th_frame_with_frame_step(run_cli, tmp_path):
    counts = {}
    for step in (1, 2):
        result = run_cli("record", "--env", "sb3_cv_rl/GridWorld-v0", "--out", f"grid{step}.gif", "--max-steps", "5",
                         "--frame-step", str(step))
        assert result.returncode == 0, result.stderr
        counts[step] = int(result.stdout.split(" frames")[0].rsplit(" ", 1)[-1])
    assert counts[1] >= 3 and counts[2] == (counts[1] + 1) // 2


def test_train_dqn_on_the_driving_dict_observation_then_record(run_cli, tmp_path):
    result = run_cli("train", "--env", "sb3_cv_rl/Driving-v0", "--timesteps", "300", "--output", "out",
                     "--no-progress", "--eval-episodes", "2", "--env-kwargs", "max_time_episode=40",
                     "--hyperparams", "learning_starts=100", "buffer_size=500")
    assert result.returncode == 0, result.stderr
    run_dir = only_run_dir(tmp_path / "out")
    summary = json.loads((run_dir / "summary.json").read_text())
    config = yaml.safe_load((run_dir / "config.yaml").read_text())
    assert config["policy"] == "MultiInputPolicy" and config["hyperparams"]["buffer_size"] == 500
    assert {"route_completion", "collision_rate", "success_rate"} <= set(summary)
    # 40 steps of 0.1 s at no more than 30 m/s cover at most 120 m of the 600 m route
    assert 0.0 <= summary["route_completion"] <= 40 * 0.1 * 30.0 / 600.0
    result = run_cli("evaluate", str(run_dir), "--episodes", "1", "--record", "drive.gif")
    assert result.returncode == 0, result.stderr
    from PIL import Image

    figures = json.loads("\n".join(result.stdout.strip().splitlines()[:-1]))
    with Image.open(tmp_path / "drive.gif") as image:
        assert image.size == (3 * 256, 256)  # bird-eye | LIDAR | dashcam
        # PIL merges identical frames (a car standing still), so count time, not frames
        duration = 0
        for index in range(image.n_frames):
            image.seek(index)
            duration += image.info["duration"]
    assert duration == (figures["mean_length"] + 1) * 100  # the reset frame and one per step, at 10 fps


def test_train_dqn_on_the_driving_world_logs_route_and_collisions(run_cli, tmp_path):
    result = run_cli("--env", "sb3_cv_rl/Driving-v0", "--timesteps", "400", "--output", "out", "--no-progress",
                     "--eval-episodes", "1", "--hyperparams", "learning_starts=100", "buffer_size=1000",
                     script="train.py")
    assert result.returncode == 0, result.stderr
    assert "replay buffer: LeanDictReplayBuffer, 1,000 transitions, 0.02 GB" in result.stderr
    run_dir = only_run_dir(tmp_path / "out")
    config = yaml.safe_load((run_dir / "config.yaml").read_text())
    assert config["hyperparams"]["policy_kwargs"]["features_extractor_class"] == "MultiSensorExtractor"
    assert config["reward_scale"] == 0.01
    rows = (run_dir / "progress.csv").read_text().splitlines()
    assert rows[0] == "episode,timesteps,return,length,wall_time_s,route_completion,collision,is_success"
    assert len(rows) > 1
    summary = json.loads((run_dir / "summary.json").read_text())
    assert {"route_completion", "collision_rate", "success_rate"} <= set(summary)
    from stable_baselines3 import DQN

    from sb3_cv_rl.policies import LeanDictReplayBuffer, MultiSensorExtractor

    model = DQN.load(run_dir / "model.zip", device="cpu")
    assert isinstance(model.policy.q_net.features_extractor, MultiSensorExtractor)
    # the run learnt with LeanDictReplayBuffer (its start line, above); the zip leaves the buffer's
    # class out, so that plain SB3 loads it with its own default for a Dict
    assert model.replay_buffer_class is not LeanDictReplayBuffer


def evaluate_shipped(run_cli, name: str, *args: str) -> tuple[dict, str]:
    """``sb3-cv-rl evaluate trained/NAME --episodes 1 ARGS``: its JSON figures and its last line."""
    result = run_cli("evaluate", str(REPO_ROOT / "trained" / name), "--episodes", "1", "--no-progress", *args)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.strip().splitlines()
    figures = json.loads("\n".join(lines[:-1]))
    assert figures["model"].endswith("best_model.zip")
    return figures, lines[-1]


def test_the_shipped_driving_agent_loads_and_drives(run_cli):
    figures, last_line = evaluate_shipped(run_cli, "sb3_cv_rl-Driving-v0", "--seed", "2")
    # the first episode seeded 2 (the README's GIF): the whole route (a random agent drives about 3 %)
    assert figures["route_completion"] > 0.5
    assert "route" in last_line


def test_python_dash_m_runs_the_command_line(tmp_path):
    result = subprocess.run([sys.executable, "-m", "sb3_cv_rl", "list-envs"], capture_output=True, text=True,
                            cwd=tmp_path, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "sb3_cv_rl/Driving-v0" in result.stdout


def test_train_pong_then_evaluate_and_record(run_cli, tmp_path):
    result = run_cli("--env", "sb3_cv_rl/Pong-v0", "--timesteps", "300", "--output", "out", "--no-progress",
                     "--eval-episodes", "1", "--hyperparams", "learning_starts=100", "buffer_size=1000",
                     "eval_every=0", script="train.py")
    assert result.returncode == 0, result.stderr
    # the preset's 3-step returns in the lean buffer: each uint8 frame stack once, 1,000 x 4 x 80 x 80 bytes
    assert "replay buffer: LeanReplayBuffer with 3-step returns, 1,000 transitions, 0.03 GB" in result.stderr
    run_dir = only_run_dir(tmp_path / "out")
    config = yaml.safe_load((run_dir / "config.yaml").read_text())
    assert config["policy"] == "CnnPolicy" and config["hyperparams"]["target_update_interval"] == 1000
    assert config["n_envs"] == 4 and not config["double_q"]  # the preset's 4 envs in one batch, plain DQN
    assert config["torch_threads"] == 1  # a CNN: every core, but at most OMP_NUM_THREADS (1 in run_cli)
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["total_timesteps"] == 300 and -21 <= summary["mean_return"] <= 21
    assert (run_dir / "learning_curve.png").is_file()
    result = run_cli("evaluate", str(run_dir), "--episodes", "1", "--record", "pong.gif", "--no-progress")
    assert result.returncode == 0, result.stderr
    from PIL import Image

    with Image.open(tmp_path / "pong.gif") as image:
        assert image.size == (160, 210)  # ALE's full frame
        assert image.n_frames > 100


def test_train_pong_on_the_native_vector_env(run_cli, tmp_path):
    result = run_cli("--env", "sb3_cv_rl/Pong-v0", "--env-kwargs", "preprocessing=nature", "--n-envs", "2",
                     "--timesteps", "2000", "--output", "out", "--no-progress", "--eval-episodes", "0",
                     "--hyperparams", "learning_starts=500", "buffer_size=1000", "eval_every=0",
                     "train_freq=2", script="train.py")  # a gradient step every 4 env steps, as the preset's
    assert result.returncode == 0, result.stderr
    run_dir = only_run_dir(tmp_path / "out")
    rows = (run_dir / "progress.csv").read_text().splitlines()[1:]
    # two envs of random-ish play: each loses a game in about 800 steps
    assert len(rows) >= 2 and all(-21 <= float(row.split(",")[2]) <= -15 for row in rows)
    assert json.loads((run_dir / "summary.json").read_text())["total_timesteps"] == 2000


def test_the_shipped_pong_agent_wins_a_game(run_cli):
    figures, _ = evaluate_shipped(run_cli, "sb3_cv_rl-Pong-v0")
    # the run's first evaluation game: won 21-3 (random play loses 0-21 or 1-21)
    assert figures["mean_return"] > 0
    for name in ("best_model.zip", "model.zip"):
        assert (REPO_ROOT / "trained" / "sb3_cv_rl-Pong-v0" / name).stat().st_size < 20e6
