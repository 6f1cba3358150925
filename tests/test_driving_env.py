"""The driving world as a Gymnasium env: checkers, spaces, determinism, config, rendering."""

from __future__ import annotations

import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from gymnasium.utils.passive_env_checker import env_render_passive_checker
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import sb3_cv_rl  # noqa: F401  (registers the envs)
from sb3_cv_rl.envs.driving import BOOK_PARAMS, CARLA_ONLY_KEYS, INFO_KEYS, DrivingConfig, DrivingEnv
from sb3_cv_rl.envs.driving.config import REWARD_WEIGHTS, SENSOR_NAMES


def checked(env: gym.Env, render: bool = False) -> list[str]:
    """Warnings (other than deprecations) raised by both checkers.

    Gymnasium's render check would also make a ``render_mode="human"`` env, which needs a
    display; the rgb_array mode is checked with its passive render checker instead.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(env, skip_render_check=True)
        sb3_check_env(env, warn=True)
        if render:
            env.reset(seed=0)
            env_render_passive_checker(env)
    return [str(w.message) for w in caught if not issubclass(w.category, DeprecationWarning)]


@pytest.mark.parametrize("env_id", ["sb3_cv_rl/Driving-v0", "sb3_cv_rl/DrivingBook-v0"])
def test_check_env_both_ids(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    assert checked(env.unwrapped, render=True) == []
    env.close()


@pytest.mark.parametrize("key", SENSOR_NAMES)
def test_check_env_each_observation_alone(key):
    env = DrivingEnv(observations=(key,), number_of_walkers=2)
    assert list(env.observation_space.spaces) == [key]
    assert checked(env) == []


def test_continuous_actions_pass_the_checkers():
    env = DrivingEnv(discrete=False, observations=("state", "lidar_scan"))
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    assert checked(env) == []


def test_spaces_of_the_default_and_the_book():
    env = gym.make("sb3_cv_rl/Driving-v0")
    space = env.observation_space
    assert list(space.spaces) == ["camera", "lidar", "state"]
    assert space["camera"].shape == space["lidar"].shape == (64, 64, 3)
    assert space["camera"].dtype == np.uint8
    np.testing.assert_array_equal(space["state"].low, [-2, -1, -5, 0])
    np.testing.assert_array_equal(space["state"].high, [2, 1, 30, 1])
    assert env.action_space == gym.spaces.Discrete(9)
    assert env.spec.max_episode_steps == 1000
    book = gym.make("sb3_cv_rl/DrivingBook-v0")
    assert book.observation_space["camera"].shape == (256, 256, 3)
    assert book.unwrapped.config.discrete_steer == (-0.3, 0.0, 0.3)


def test_action_decoding_follows_gym_carla():
    env = DrivingEnv(discrete_acc=[-2, 0, 2], discrete_steer=[-0.3, -0.1, 0.1, 0.3])
    assert env.action_space.n == 12
    assert env._decode(0) == (-2.0, -0.3)
    assert env._decode(7) == (0.0, 0.3)
    assert env._decode(9) == (2.0, -0.1)
    continuous = DrivingEnv(discrete=False, continuous_accel_range=[-3, 3], continuous_steer_range=[-0.3, 0.3])
    assert continuous._decode(np.array([1.0, -1.0])) == pytest.approx((3.0, -0.3))
    assert continuous._decode(np.array([0.0, 0.5])) == pytest.approx((0.0, 0.15))


@pytest.mark.parametrize("action", [9, -1, 2.5, np.nan, np.array([1, 2])])
def test_an_action_outside_the_discrete_space_is_a_value_error_naming_it(action):
    env = gym.make("sb3_cv_rl/Driving-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action .* is not one of the 9 discrete actions 0\.\.8"):
        env.step(action)
    assert np.isfinite(env.step(np.int64(8))[1])  # the env still works


@pytest.mark.parametrize("action", [[np.nan, 0.0], [0.0, np.inf], [-np.inf, 1.0], [0.5]])
def test_a_non_finite_continuous_action_is_a_value_error_naming_it(action):
    env = gym.make("sb3_cv_rl/Driving-v0", discrete=False)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"must be two finite numbers") as error:
        env.step(np.array(action, dtype=np.float32))
    assert repr(np.array(action, dtype=np.float32)) in str(error.value)
    observation, reward, *_ = env.step(np.array([5.0, -7.0], dtype=np.float32))  # out of range: clipped
    assert np.isfinite(reward) and all(np.isfinite(value).all() for value in observation.values())


@pytest.mark.parametrize("town", ["grid", "random"])
def test_seeded_runs_repeat_exactly(town):
    def run() -> tuple[list[dict], list[float]]:
        env = DrivingEnv(town=town, observations=SENSOR_NAMES, number_of_walkers=3, obs_size=36)
        obs, _ = env.reset(seed=123)
        env.action_space.seed(7)
        observations, rewards = [obs], []
        for _ in range(200):
            obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
            observations.append(obs)
            rewards.append(reward)
            if terminated or truncated:
                obs, _ = env.reset()
                observations.append(obs)
        return observations, rewards

    (obs_a, rew_a), (obs_b, rew_b) = run(), run()
    assert rew_a == rew_b
    assert len(obs_a) == len(obs_b)
    for a, b in zip(obs_a, obs_b):
        for key in a:
            np.testing.assert_array_equal(a[key], b[key])


def test_different_seeds_give_different_episodes():
    env = DrivingEnv(observations=("state", "lidar_scan"))
    a, _ = env.reset(seed=1)
    b, _ = env.reset(seed=2)
    assert not np.array_equal(a["lidar_scan"], b["lidar_scan"])


def test_documented_info_keys_are_the_returned_ones():
    doc = DrivingEnv.__doc__
    section = doc.split("## Information")[1].split("## Arguments")[0]
    documented = set(re.findall(r"``(\w+)`` \(", section))
    env = DrivingEnv(observations=("state",))
    _, reset_info = env.reset(seed=0)
    _, _, _, _, info = env.step(4)
    assert documented == set(info) == set(INFO_KEYS)
    assert set(reset_info) == set(INFO_KEYS) - {"rewards"}
    assert set(info["rewards"]) == {"r_collision", "lspeed_lon", "r_fast", "r_out", "r_steer", "r_lat"}
    assert info["collision"] is False
    # the share of the route driven (info clamps it to [0, 1], so check the value itself)
    assert info["route_completion"] == pytest.approx(info["distance"] / env.config.route_length)
    for _ in range(20):
        *_, info = env.step(7)  # accelerate straight on
    assert info["distance"] > 1.0
    assert info["route_completion"] == pytest.approx(info["distance"] / env.config.route_length)


def test_reward_is_gym_carlas_sum_of_its_terms():
    env = DrivingEnv(observations=("state",), number_of_vehicles=0)
    env.reset(seed=0)
    for action in [8, 8, 8, 6, 6, 7, 7, 2]:
        _, reward, terminated, _, info = env.step(action)
        r = info["rewards"]
        expected = (200 * r["r_collision"] + r["lspeed_lon"] + 10 * r["r_fast"] + r["r_out"]
                    + 5 * r["r_steer"] + 0.2 * r["r_lat"] - 0.1)
        assert reward == pytest.approx(expected)
        steer = env._decode(action)[1]
        assert r["r_steer"] == pytest.approx(-steer**2)
        assert r["r_lat"] == pytest.approx(-abs(steer) * r["lspeed_lon"] ** 2)
        if terminated:
            break


def test_reward_weights_change_the_named_terms_only():
    weights = {"r_collision": 1000, "lspeed_lon": 2.0, "constant": 0.5}
    default = DrivingEnv(observations=("state",), number_of_vehicles=0)
    weighted = DrivingEnv(observations=("state",), number_of_vehicles=0, reward_weights=weights)
    assert weighted.config.reward_weights == {**REWARD_WEIGHTS, **weights}
    default.reset(seed=0)
    weighted.reset(seed=0)
    for action in [8, 8, 6, 7, 2]:
        _, reward, _, _, info = default.step(action)
        _, weighted_reward, _, _, weighted_info = weighted.step(action)
        assert weighted_info["rewards"] == info["rewards"]  # the weights change the reward, not the drive
        r = info["rewards"]
        assert weighted_reward == pytest.approx(reward + 800 * r["r_collision"] + r["lspeed_lon"] + 0.6)
    assert r["lspeed_lon"] > 0.1  # the lspeed_lon weight was tested on a moving car


@pytest.mark.parametrize("weights, expected", [
    ({"r_crash": 1.0}, r"unknown reward_weights term\(s\) r_crash; valid keys: r_collision"),
    ({"r_out": float("nan")}, r"reward_weights\['r_out'\]=nan: expected a finite number"),
    ([200.0], r"reward_weights=\[200.0\]: expected a dict"),
])
def test_bad_reward_weights_are_rejected(weights, expected):
    with pytest.raises(ValueError, match=expected):
        DrivingEnv(observations=("state",), reward_weights=weights)


def test_truncated_at_max_time_episode_not_terminated():
    env = DrivingEnv(observations=("state",), number_of_vehicles=0, max_time_episode=5)
    env.reset(seed=0)
    flags = [env.step(1)[2:4] for _ in range(5)]  # brake: stand still in the lane
    assert flags[:4] == [(False, False)] * 4
    assert flags[4] == (False, True)


def test_action_repeat_holds_the_action_and_sums_the_rewards():
    """One step at action_repeat=3 drives as three steps of the same action, with traffic: the
    same observation after them, their rewards and reward terms summed."""
    held = DrivingEnv(action_repeat=3)
    single = DrivingEnv()
    held_obs, _ = held.reset(seed=4)
    single.reset(seed=4)
    for action in [7, 7, 8, 4, 6]:
        held_obs, reward, terminated, truncated, info = held.step(action)
        steps = [single.step(action) for _ in range(3)]
        obs = steps[-1][0]
        for key in obs:
            np.testing.assert_array_equal(held_obs[key], obs[key])
        assert reward == pytest.approx(sum(step[1] for step in steps))
        for term, value in info["rewards"].items():
            assert value == pytest.approx(sum(step[4]["rewards"][term] for step in steps))
        assert info["distance"] == steps[-1][4]["distance"] and not (terminated or truncated)
    assert info["speed"] > 1.0  # the car moved: the steps were tested on a drive
    assert held.metadata["render_fps"] == 3  # one frame a step: 0.3 s


def test_action_repeat_stops_at_the_episode_end_and_keeps_the_time_limit_in_dt():
    env = DrivingEnv(observations=("state",), number_of_vehicles=0, max_time_episode=5, action_repeat=2)
    env.reset(seed=0)
    flags = [env.step(1)[2:4] for _ in range(3)]  # 2 + 2 + 1 steps of dt
    assert flags == [(False, False), (False, False), (False, True)]
    assert env._steps == 5
    # the route's end ends the repeat at the step of dt that reaches it, as single steps end there
    single, held = (DrivingEnv(observations=("state",), number_of_vehicles=0, task_mode="fixed", route_length=12.0,
                               action_repeat=k) for k in (1, 20))
    single.reset(seed=0)
    held.reset(seed=0)
    steps = 0
    while not single.step(7)[2]:
        steps += 1
    held_steps, terminated = 0, False
    while not terminated and held_steps < 10:
        _, _, terminated, _, info = held.step(7)
        held_steps += 1
    assert info["is_success"] and (steps + 1) % 20 and held_steps == (steps + 1) // 20 + 1
    assert held._steps == single._steps == steps + 1
    assert info["distance"] == single._info()["distance"]


def test_route_end_terminates_with_success():
    env = DrivingEnv(observations=("state",), number_of_vehicles=0, task_mode="fixed", route_length=12.0)
    env.reset(seed=0)
    for _ in range(100):
        _, _, terminated, truncated, info = env.step(7)  # accelerate straight
        if terminated or truncated:
            break
    assert terminated and not truncated
    assert info["is_success"] is True and info["collision"] is False
    assert info["route_completion"] == 1.0 and info["distance"] >= 12.0


# ---------------------------------------------------------------------- configuration
def test_keyword_arguments_and_book_params_are_accepted():
    env = gym.make("sb3_cv_rl/Driving-v0", number_of_vehicles=20)
    assert env.unwrapped.config.number_of_vehicles == 20
    with pytest.warns(UserWarning) as records:
        book = gym.make("sb3_cv_rl/Driving-v0", params=BOOK_PARAMS)
    carla = [str(r.message) for r in records if "CARLA-only" in str(r.message)]
    assert len(carla) == 1
    for key in CARLA_ONLY_KEYS:
        assert key in carla[0]
    config = book.unwrapped.config
    assert config.obs_size == 256 and config.lidar_bin == 0.125 and config.display_size == 256
    assert config.town == "grid"  # Town03
    assert config.discrete_acc == (-1.0, 0.0, 1.0) and config.discrete_steer == (-0.3, 0.0, 0.3)
    assert (config.number_of_vehicles, config.max_waypt, config.d_behind) == (10, 12, 12)
    obs, _ = book.reset(seed=0)
    assert obs["camera"].shape == (256, 256, 3)


def test_a_keyword_obs_size_replaces_the_params_lidar_bin():
    with pytest.warns(UserWarning, match="CARLA-only"):
        config = DrivingConfig.from_params(BOOK_PARAMS, obs_size=64)
    assert (config.obs_size, config.lidar_bin) == (64, 0.5)
    book = gym.make("sb3_cv_rl/DrivingBook-v0", obs_size=96)
    assert book.observation_space["lidar"].shape == (96, 96, 3)


def test_book_env_makes_no_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym.make("sb3_cv_rl/DrivingBook-v0").reset(seed=0)


def test_unknown_key_is_rejected_with_the_valid_ones():
    expected = r"unknown driving setting\(s\) number_of_cars; valid keys: .*number_of_vehicles"
    with pytest.raises(ValueError, match=expected):
        DrivingEnv(number_of_cars=3)
    with pytest.raises(ValueError, match="number_of_cars"):
        DrivingEnv(params={**BOOK_PARAMS, "number_of_cars": 3})


@pytest.mark.parametrize("key, value", [
    ("number_of_vehicles", -1), ("obs_size", 10), ("town", "Town99"), ("observations", ("sonar",)),
    ("discrete_steer", [2.0]), ("continuous_accel_range", [3, -3]), ("dt", 0.0),
    ("task_mode", "roundabout"), ("lidar_backend", "gpu"), ("desired_speed", "fast"),
])
def test_bad_value_is_rejected_naming_the_key(key, value):
    with pytest.raises(ValueError, match=rf"bad driving setting {key}="):
        DrivingConfig.from_params(**{key: value})


def test_obs_size_and_lidar_bin_must_agree():
    assert DrivingConfig(obs_range=32, lidar_bin=0.25).obs_size == 128
    assert DrivingConfig(obs_size=128).lidar_bin == 0.25
    with pytest.raises(ValueError, match="obs_size \\* lidar_bin == obs_range"):
        DrivingConfig(obs_size=64, lidar_bin=0.125)


# ---------------------------------------------------------------------- rendering
def test_rgb_array_panel_is_lazy_and_side_by_side():
    env = DrivingEnv(render_mode="rgb_array", observations=("state",), display_size=100)
    assert env._render_sensors is None
    env.reset(seed=0)
    assert env._render_sensors is None  # nothing drawn before the first render()
    frame = env.render()
    assert frame.shape == (100, 300, 3) and frame.dtype == np.uint8
    assert frame[:, 100:200, 1].max() == 255  # the LIDAR tile shows drivable ground
    assert frame[:10, 200:].mean() > frame[-10:, 200:].mean()  # dashcam: sky above the road


def test_human_mode_without_display_is_a_clear_error(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    env = DrivingEnv(render_mode="human", observations=("state",))
    with pytest.raises(RuntimeError, match="needs a display"):
        env.reset(seed=0)


def test_bad_render_mode_is_rejected():
    with pytest.raises(ValueError, match="render_mode"):
        DrivingEnv(render_mode="ansi")


def test_the_route_key_gives_the_distance_turn_and_crossing_of_the_next_connector():
    """Driven by the rules driver over one route, ``route`` agrees at every step with the
    simulator's own next connector (``next_intersection``, found another way): distance / 50 m,
    0 on it, 1 past 50 m; its turn / pi; 1 where other connectors conflict with it."""
    from sb3_cv_rl.envs.driving.rules_driver import RulesDriver, next_intersection

    env = gym.make("sb3_cv_rl/Driving-v0", observations=("state", "route"))
    world, driver = env.unwrapped, RulesDriver(env)
    obs, _ = env.reset(seed=3)
    kinds = set()
    for _ in range(600):
        action, _ = driver.predict(obs)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
        distance, turn, crossing = obs["route"].tolist()
        ahead = next_intersection(world)
        if ahead is None:  # no connector within 3 lanes, where next_intersection looks
            continue
        if ahead.distance >= 50.0:
            assert (distance, turn, crossing) == (1.0, 0.0, 0.0)
            continue
        lane = world._simulation.network.lanes[ahead.lane]
        assert distance == pytest.approx(max(ahead.distance, 0.0) / 50.0, abs=1e-5)
        assert turn == pytest.approx(lane.turn / np.pi, abs=1e-6)
        assert crossing == float(bool(world._simulation.network.conflicts[ahead.lane]))
        kinds.add((distance == 0.0, round(turn, 1), crossing))
    # the route ran onto connectors and up to them, turning both ways, intersections and not
    assert {on for on, _, _ in kinds} == {True, False}
    assert {t for _, t, _ in kinds} >= {0.5, -0.5} and {c for _, _, c in kinds} == {0.0, 1.0}
