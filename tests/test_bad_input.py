"""Every mistake a user can make: one line on stderr, exit status 2, nothing written."""

from __future__ import annotations

import pytest

from sb3_cv_rl.cli import main, train_main
from sb3_cv_rl.training.demonstrations import TEACHERS


def check_usage_error(capsys, tmp_path, argv, *fragments, entry=main):
    code = entry(argv)
    captured = capsys.readouterr()
    assert code == 2
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("error: ")
    for fragment in fragments:
        assert fragment in lines[0]
    assert "Traceback" not in captured.err
    out = tmp_path / "out"
    assert not out.exists() or not any(p for p in out.rglob("*") if p.is_file()), "half-written run left behind"
    return lines[0]


TRAIN = ["train", "--no-progress", "--timesteps", "50"]


def test_unknown_env_id_suggests_close_ids(capsys, tmp_path):
    line = check_usage_error(capsys, tmp_path, TRAIN + ["--env", "FrozenLake-v9", "--output", str(tmp_path / "out")],
                             "unknown env id 'FrozenLake-v9'", "did you mean", "FrozenLake-v1")
    assert "sb3_cv_rl/FrozenLake-v0" in line or "FrozenLake8x8-v1" in line


def test_unknown_env_id_without_namespace(capsys, tmp_path):
    check_usage_error(capsys, tmp_path, TRAIN + ["--env", "gridworld", "--output", str(tmp_path / "out")],
                      "sb3_cv_rl/GridWorld-v0")


def test_qlearning_on_continuous_observations_says_why(capsys, tmp_path):
    check_usage_error(capsys, tmp_path,
                      TRAIN + ["--env", "CartPole-v1", "--algo", "qlearning", "--output", str(tmp_path / "out")],
                      "--algo qlearning needs Discrete observation and action spaces", "Box", "use --algo dqn")


@pytest.mark.parametrize("value", ["abc", "0", "-5", "1.5"])
def test_bad_timesteps(capsys, tmp_path, value):
    check_usage_error(capsys, tmp_path, ["--env", "sb3_cv_rl/GridWorld-v0", "--timesteps", value,
                                         "--output", str(tmp_path / "out")], "--timesteps", entry=train_main)


def test_unknown_hyperparams_key_lists_valid_ones(capsys, tmp_path):
    check_usage_error(capsys, tmp_path, TRAIN + ["--env", "sb3_cv_rl/FrozenLake-v0", "--output", str(tmp_path / "out"),
                                                 "--hyperparams", "learning_rat=0.5"],
                      "unknown --hyperparams key(s) learning_rat", "valid keys:", "learning_rate", "gamma")


def test_hyperparams_value_rejected_by_learner(capsys, tmp_path):
    check_usage_error(capsys, tmp_path, TRAIN + ["--env", "sb3_cv_rl/FrozenLake-v0", "--output", str(tmp_path / "out"),
                                                 "--hyperparams", "gamma=7"], "gamma must be in [0, 1]")


def test_hyperparams_without_equals(capsys, tmp_path):
    check_usage_error(capsys, tmp_path, TRAIN + ["--env", "CartPole-v1", "--output", str(tmp_path / "out"),
                                                 "--hyperparams", "gamma"], "--hyperparams expects key=value")


def test_unknown_env_kwargs_key_of_a_gymnasium_env(capsys, tmp_path):
    check_usage_error(capsys, tmp_path, TRAIN + ["--env", "FrozenLake-v1", "--output", str(tmp_path / "out"),
                                                 "--env-kwargs", "slippery=false"],
                      "unknown --env-kwargs key(s) slippery", "is_slippery", "map_name")


def test_unknown_env_kwargs_key_of_a_package_env(capsys, tmp_path):
    check_usage_error(capsys, tmp_path, TRAIN + ["--env", "sb3_cv_rl/GridWorld-v0", "--output", str(tmp_path / "out"),
                                                 "--env-kwargs", "slip=0.1"], "slip", "valid keys", "slip_probability")


def test_unknown_flag_is_one_line(capsys, tmp_path):
    check_usage_error(capsys, tmp_path, TRAIN + ["--env", "CartPole-v1", "--lr", "3"], "unrecognized arguments: --lr")


def test_evaluate_missing_file(capsys, tmp_path):
    check_usage_error(capsys, tmp_path, ["evaluate", str(tmp_path / "nope" / "model.zip")], "does not exist")


@pytest.mark.parametrize("name", ["model.zip", "qtable.npz"])
def test_evaluate_corrupt_model(capsys, tmp_path, name):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "config.yaml").write_text("env_id: sb3_cv_rl/GridWorld-v0\nenv_kwargs: {}\nseed: 0\n")
    (run_dir / name).write_bytes(b"\x00garbage" * 10)
    check_usage_error(capsys, tmp_path, ["evaluate", str(run_dir)], "cannot load", name)


def test_evaluate_folder_without_model(capsys, tmp_path):
    check_usage_error(capsys, tmp_path, ["evaluate", str(tmp_path)], "holds no model.zip or qtable.npz")


def test_evaluate_record_needs_gif_name(capsys, tmp_path):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "config.yaml").write_text("env_id: sb3_cv_rl/GridWorld-v0\n")
    (run_dir / "qtable.npz").write_bytes(b"")
    check_usage_error(capsys, tmp_path, ["evaluate", str(run_dir), "--record", "x.mp4"], "ending in .gif")


@pytest.mark.parametrize("value", ["1.5", "-0.1", "often"])
def test_evaluate_epsilon_outside_zero_and_one(capsys, tmp_path, value):
    check_usage_error(capsys, tmp_path, ["evaluate", str(tmp_path), "--epsilon", value], "between 0 and 1", value)


def test_subprocess_error_has_no_traceback(run_cli):
    result = run_cli("--env", "NoSuchEnv-v0", script="train.py")
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0 and "Traceback" not in result.stderr


def test_a_replay_buffer_larger_than_the_free_memory_is_refused(capsys, tmp_path):
    check_usage_error(capsys, tmp_path, TRAIN + ["--env", "sb3_cv_rl/Driving-v0", "--output", str(tmp_path / "out"),
                                                 "--hyperparams", "buffer_size=1000000000"],
                      "the replay buffer needs 24", "GB (1,000,000,000 transitions)", "buffer_size=N")


@pytest.mark.parametrize("override, fragment", [
    ("buffer_size=0", "buffer_size must be a whole number >= 1, got 0"),
    ("learning_rate=-0.001", "learning_rate must be > 0, got -0.001"),
    ("batch_size=512 buffer_size=100", "batch_size=512 is larger than buffer_size=100"),
    ("gamma=1.5", "gamma must be in [0, 1], got 1.5"),
    ("gamma=-0.1", "gamma must be in [0, 1], got -0.1"),
    ("exploration_final_eps=2", "exploration_final_eps must be in [0, 1]"),
    ("target_update_interval=0", "target_update_interval must be > 0"),
    ("learning_rate=fast", "learning_rate 'fast' is not a number"),
])
def test_dqn_values_sb3_would_reject_mid_run_are_refused_at_start(capsys, tmp_path, override, fragment):
    check_usage_error(capsys, tmp_path, [*TRAIN, "--env", "CartPole-v1", "--output", str(tmp_path / "out"),
                                         "--hyperparams", *override.split()], fragment)


def test_an_output_folder_that_cannot_be_made_is_one_line(capsys, tmp_path):
    # /sys refuses new folders even to root (a read-only place for any user)
    line = check_usage_error(capsys, tmp_path, [*TRAIN, "--env", "sb3_cv_rl/FrozenLake-v0", "--output",
                                                "/sys/sb3-cv-rl-test"], "cannot create a run folder under /sys")
    assert "--output" in line


def test_a_full_disk_mid_run_is_one_line_and_leaves_no_half_written_folder(capsys, tmp_path, monkeypatch):
    import errno

    from sb3_cv_rl.training import plots

    def disk_full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(plots, "learning_curve", disk_full)  # the first write after learning
    check_usage_error(capsys, tmp_path, [*TRAIN, "--env", "sb3_cv_rl/FrozenLake-v0", "--output",
                                         str(tmp_path / "out")], "No space left on device", "nothing was kept")
    assert not any((tmp_path / "out").rglob("*.partial"))


@pytest.mark.parametrize("teacher", list(TEACHERS))
def test_demonstrations_by_a_teacher_that_cannot_drive_the_env_are_refused(capsys, tmp_path, teacher):
    check_usage_error(capsys, tmp_path, TRAIN + ["--env", "CartPole-v1", "--output", str(tmp_path / "out"),
                                                 "--hyperparams", f"demonstrations={{teacher: {teacher}, steps: 100}}"],
                      f"demonstrations.teacher='{teacher}'", "RulesDriver drives sb3_cv_rl/Driving-v0")


def test_bad_demonstrations_are_refused_before_anything_is_written(capsys, tmp_path):
    check_usage_error(capsys, tmp_path, TRAIN + ["--env", "sb3_cv_rl/Driving-v0", "--output", str(tmp_path / "out"),
                                                 "--hyperparams", "demonstrations={teacher: rules, steps: -3}"],
                      "demonstrations.steps must be a whole number >= 1")


@pytest.mark.parametrize(("value", "fragment"), [
    ("{label: lane}", "auxiliary.label='lane' is not a label; valid: intersection, rules-action"),
    ("{label: intersection, weight: -1}", "auxiliary.weight must be a number >= 0"),
    ("{label: intersection, weight: null}", "auxiliary.weight must be a number >= 0, got None"),
    ("{label: rules-action, margin: -1}", "auxiliary.margin must be a number >= 0"),
    ("{label: intersection, margin: 0.5}", "auxiliary.margin is for action labels (rules-action, "),
    ("{label: rules-action, teacher_drives: 2}", "auxiliary.teacher_drives is a probability from 0 to 1, got 2"),
    ("{label: intersection, teacher_drives: 0.5}", "auxiliary.teacher_drives is for action labels (rules-action, "),
    ("{label: intersection, balance: 1.5}", "auxiliary.balance is a number from 0 to 1, got 1.5"),
    ("{label: intersection, balance: yes}", "auxiliary.balance must be a number >= 0, got True"),
    ("{label: intersection, size: 3}", "auxiliary key"),
    ("intersection", "auxiliary must be a mapping"),
])
def test_bad_auxiliary_settings_are_refused_before_anything_is_written(capsys, tmp_path, value, fragment):
    check_usage_error(capsys, tmp_path, TRAIN + ["--env", "sb3_cv_rl/Driving-v0", "--output", str(tmp_path / "out"),
                                                 "--hyperparams", f"auxiliary={value}"], fragment)


def test_an_auxiliary_label_the_env_cannot_give_or_beside_demonstrations_is_refused(capsys, tmp_path):
    check_usage_error(capsys, tmp_path, TRAIN + ["--env", "CartPole-v1", "--output", str(tmp_path / "out"),
                                                 "--hyperparams", "auxiliary={label: intersection}"],
                      "auxiliary.label='intersection'", "labels sb3_cv_rl/Driving-v0 envs")
    check_usage_error(capsys, tmp_path, TRAIN + ["--env", "sb3_cv_rl/Driving-v0", "--output", str(tmp_path / "out"),
                                                 "--env-kwargs", "observations=[camera, lidar]",
                                                 "--hyperparams", "auxiliary={label: rules-visible-action}"],
                      "auxiliary.label='rules-visible-action'", "'state' key")
    check_usage_error(capsys, tmp_path, TRAIN + ["--env", "sb3_cv_rl/Driving-v0", "--output", str(tmp_path / "out"),
                                                 "--hyperparams", "auxiliary={label: intersection}",
                                                 "demonstrations={teacher: rules, steps: 100}"],
                      "auxiliary and demonstrations cannot be combined")


@pytest.mark.parametrize("value, fragments", [
    ("[20]", ("train_env_kwargs must be a mapping", "number_of_vehicles")),
    ("{vehicles: 20}", ("train_env_kwargs {'vehicles': 20}", "unknown driving setting(s) vehicles",
                        "number_of_vehicles")),
    ("{number_of_vehicles: -1}", ("train_env_kwargs", "number_of_vehicles")),
    ("{slippery: 1}", ("unknown train_env_kwargs key(s) slippery", "sutton_barto_reward")),
    ("{observations: [camera, state]}", ("change sb3_cv_rl/Driving-v0's observation or action space", "--env-kwargs")),
])
def test_bad_train_env_kwargs(capsys, tmp_path, value, fragments):
    env_id = "CartPole-v1" if "slippery" in value else "sb3_cv_rl/Driving-v0"
    check_usage_error(capsys, tmp_path, TRAIN + ["--env", env_id, "--output", str(tmp_path / "out"),
                                                 "--hyperparams", f"train_env_kwargs={value}"], *fragments)
