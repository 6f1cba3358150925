"""sb3_cv_rl/Highway-v0: highway-env behind the driving world's observation Dict."""

from __future__ import annotations

import json
import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
import yaml
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3 import DQN
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import sb3_cv_rl  # noqa: F401  (registers the envs)
from sb3_cv_rl.envs.highway import SENSOR_NAMES
from sb3_cv_rl.policies import MultiSensorExtractor

ALL_KEYS = tuple(SENSOR_NAMES)
LANE_RIGHT = 2  # highway-env's DiscreteMetaAction: LANE_LEFT, IDLE, LANE_RIGHT, FASTER, SLOWER


def make(**kwargs):
    return gym.make("sb3_cv_rl/Highway-v0", **kwargs).unwrapped


@pytest.mark.parametrize("scenario", ["highway-fast-v0", "merge-v0"])
def test_both_checkers_pass_without_warnings(scenario):
    env = make(scenario=scenario, observations=ALL_KEYS)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(env, skip_render_check=True)
        sb3_check_env(env, warn=True)
    assert [str(w.message) for w in caught if not issubclass(w.category, DeprecationWarning)] == []
    env.close()


def test_spaces_match_the_driving_world():
    highway = make(observations=ALL_KEYS, lidar_scan_beams=240)
    driving = gym.make("sb3_cv_rl/Driving-v0", observations=ALL_KEYS).unwrapped
    for key in ALL_KEYS:
        ours, theirs = highway.observation_space[key], driving.observation_space[key]
        assert (ours.shape, ours.dtype) == (theirs.shape, theirs.dtype), key
        np.testing.assert_array_equal(ours.low, theirs.low)
        np.testing.assert_array_equal(ours.high, theirs.high)
    highway.close()


@pytest.mark.parametrize("scenario", ["highway-fast-v0", "roundabout-v0", "intersection-v0"])
def test_observations_stay_in_their_spaces_over_random_steps(scenario):
    env = make(scenario=scenario, observations=ALL_KEYS)
    env.action_space.seed(0)
    obs, info = env.reset(seed=0)
    states = []
    for _ in range(150 if scenario == "highway-fast-v0" else 60):
        for key, space in env.observation_space.spaces.items():
            assert space.contains(obs[key]), (key, obs[key].min(), obs[key].max())
        states.append(obs["state"])
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert {"crashed", "collision", "speed"} <= set(info)
        assert info["collision"] == info["crashed"]
        if terminated or truncated:
            obs, info = env.reset()
    assert np.ptp(np.array(states), axis=0)[2] > 1.0  # the speed changes
    if scenario == "intersection-v0":
        assert isinstance(info["is_success"], bool)
    env.close()


def test_same_seed_same_observations():
    def episode():
        env = make(observations=ALL_KEYS)
        env.action_space.seed(3)
        observations = [env.reset(seed=7)[0]]
        for _ in range(10):
            observations.append(env.step(env.action_space.sample())[0])
        env.close()
        return observations

    for first, second in zip(episode(), episode(), strict=True):
        for key in ALL_KEYS:
            np.testing.assert_array_equal(first[key], second[key])


# ---------------------------------------------------------------------- placing cars by hand
def placed(env, lateral=0.0, heading_offset=0.0):
    """The env's observation after the ego is moved ``lateral`` metres off its lane's centre
    (highway-env's lateral coordinate) and turned ``heading_offset`` radians from the lane."""
    vehicle = env._inner.vehicle
    lane = env._inner.road.network.get_lane(vehicle.lane_index)
    s = lane.local_coordinates(vehicle.position)[0]
    vehicle.position = lane.position(s, lateral)
    vehicle.heading = lane.heading_at(s) + heading_offset
    return env._observe()


def clear_road_but(env, cars):
    """Only the ego and ``cars`` (lane offset [lanes], metres ahead) on the road."""
    road, ego = env._inner.road, env._inner.vehicle
    network = road.network
    lane_index = ego.lane_index
    lane = network.get_lane(lane_index)
    s = lane.local_coordinates(ego.position)[0]
    others = [v for v in road.vehicles if v is not ego]
    road.vehicles = [ego]
    for (lane_offset, ahead), car in zip(cars, others, strict=False):
        target = (lane_index[0], lane_index[1], lane_index[2] + lane_offset)
        other_lane = network.get_lane(target)
        car.position = other_lane.position(s + ahead, 0.0)
        car.heading = other_lane.heading_at(s + ahead)
        car.lane_index, car.lane = target, other_lane
        road.vehicles.append(car)


def test_lateral_distance_is_negative_left_of_the_lane_centre():
    env = make(observations=("state",), config={"lanes_count": 3})
    env.reset(seed=0)
    vehicle = env._inner.vehicle
    # highway-env's LANE_RIGHT targets the lane on the car's right: moving towards it is positive
    right_lane = env._inner.action_type.actions[LANE_RIGHT]
    assert right_lane == "LANE_RIGHT"
    network = env._inner.road.network
    lane_index = vehicle.lane_index
    here = network.get_lane(lane_index)
    if lane_index[2] + 1 < len(network.graph[lane_index[0]][lane_index[1]]):
        there = network.get_lane((lane_index[0], lane_index[1], lane_index[2] + 1))
        s = here.local_coordinates(vehicle.position)[0]
        assert here.local_coordinates(there.position(s, 0.0))[1] > 0  # the right lane has a larger lateral
    assert placed(env, lateral=-1.0)["state"][0] == pytest.approx(-1.0, abs=1e-4)
    assert placed(env, lateral=1.2)["state"][0] == pytest.approx(1.2, abs=1e-4)
    assert placed(env, lateral=-3.5)["state"][0] == pytest.approx(-2.0)  # clipped to out_lane_thres
    # pointing right of the lane (highway-env's heading grows to the right): -delta_yaw < 0
    assert placed(env, heading_offset=0.2)["state"][1] == pytest.approx(-0.2, abs=1e-4)
    assert placed(env, heading_offset=-0.3)["state"][1] == pytest.approx(0.3, abs=1e-4)
    env.close()


@pytest.mark.parametrize(("cars", "expected"), [([(0, 8.0)], 1.0), ([(0, 20.0)], 0.0), ([(1, 8.0)], 0.0),
                                                ([(0, -8.0)], 0.0), ([], 0.0)])
def test_vehicle_front_is_one_for_a_car_just_ahead_in_the_lane(cars, expected):
    env = make(observations=("state",), config={"lanes_count": 3, "initial_lane_id": 0})
    env.reset(seed=0)
    clear_road_but(env, cars)
    assert env._observe()["state"][3] == expected
    env.close()


def test_lidar_scan_beam_zero_points_ahead_and_the_beams_turn_left():
    beams = 64
    env = make(observations=("lidar_scan",), lidar_scan_beams=beams, config={"lanes_count": 3, "initial_lane_id": 1})
    env.reset(seed=0)
    clear_road_but(env, [(0, 10.0), (-1, 0.0)])  # a car 10 m ahead, one beside on the left lane
    scan = env._observe()["lidar_scan"] * 50.0
    assert scan[0] == pytest.approx(10.0 - 2.5, abs=0.6)  # to the rear of the car ahead (5 m long)
    assert scan[beams // 4] == pytest.approx(4.0 - 1.0, abs=0.6)  # 90 degrees left: the car beside
    assert scan[3 * beams // 4] == pytest.approx(50.0)  # 90 degrees right: nothing
    assert scan[beams // 2] == pytest.approx(50.0)  # behind: nothing
    env.close()


def test_lidar_image_shows_forward_up_and_left_left():
    env = make(observations=("lidar",), config={"lanes_count": 3, "initial_lane_id": 1})
    env.reset(seed=0)
    clear_road_but(env, [(0, 10.0), (-1, 0.0)])
    image = env._observe()["lidar"]
    size, mpp = 64, 1.0  # 64 m in 64 pixels
    ego_row, ego_col = (64.0 - 16.0) / mpp - 0.5, 32.0 / mpp - 0.5
    hits = np.argwhere(image[:, :, 0] > 0)  # (row, col): car hits and solid edge lines
    ahead = hits[(abs(hits[:, 1] - ego_col) < 2) & (hits[:, 0] < ego_row)]
    assert ahead.size and abs(ahead[:, 0].max() - (ego_row - 7.5 / mpp)) <= 1.5  # the car's rear, 7.5 m up
    beside = hits[(abs(hits[:, 0] - ego_row) < 2) & (hits[:, 1] < ego_col)]
    assert beside.size and abs(beside[:, 1].max() - (ego_col - 3.0 / mpp)) <= 1.5  # 3 m to the left
    assert not hits[(abs(hits[:, 0] - ego_row) < 2) & (hits[:, 1] > ego_col) & (hits[:, 1] < ego_col + 4)].size
    # the lane centre ahead (channel 2) runs straight up from the ego
    route = np.argwhere(image[:, :, 2] > 0)
    assert route.size and route[:, 0].min() == 0 and abs(route[:, 1].mean() - ego_col) < 1.0
    # the lanes the rays reach (channel 1): the ego's lane, not the far off-road side
    assert image[int(ego_row) + 3, int(ego_col), 1] == 255
    assert image[int(ego_row), size - 1, 1] == 0
    env.close()


def test_camera_is_highway_envs_view():
    env = make(observations=("camera",))
    obs, _ = env.reset(seed=0)
    camera = obs["camera"]
    assert camera.shape == (64, 64, 3) and camera.std() > 10  # road, lines and cars, not a flat colour
    grey = make(observations=("camera",), grayscale=True).reset(seed=0)[0]["camera"]
    assert grey.shape == (64, 64, 1)
    expected = (camera.astype(np.float64) @ [0.299, 0.587, 0.114])[:, :, None]
    assert np.abs(grey - expected).max() <= 1.0
    env.close()


def test_render_gives_highway_envs_view_beside_the_lidar_image():
    env = make(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[1] > frame.shape[0]
    env.close()


def test_continuous_actions():
    env = make(action="continuous", observations=("state",))
    assert isinstance(env.action_space, gym.spaces.Box)
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.array([1.0, 0.0], np.float32))
    env.close()


@pytest.mark.parametrize(("kwargs", "message"), [
    (dict(config={"lanes_count": "three"}), r"config\['lanes_count'\]='three'"),
    (dict(config={"vehicles_type": "no.such.Vehicle"}), r"unknown highway-env config key\(s\) vehicles_type"),
    (dict(config={"other_vehicles_type": "no.such.Vehicle"}), r"config\['other_vehicles_type'\]"),
    (dict(config={"observation": {"type": "Kinematics"}}), r"config\['observation'\] is chosen by the adapter"),
    (dict(scenario="highway-v99"), r"scenario='highway-v99' is not a highway-env id"),
    (dict(observations=("camera", "radar")), r"unknown highway observation\(s\) radar"),
    (dict(action="steer"), r"action='steer'"),
    (dict(action="continuous", config={"action": {"type": "DiscreteMetaAction"}}), r"does not match"),
    (dict(speed=3), r"unknown highway setting\(s\) speed"),
    (dict(config={"controlled_vehicles": 2}), r"several controlled vehicles is not supported"),
    (dict(scenario="intersection-multi-agent-v0"), r"several controlled vehicles is not supported"),
    (dict(scenario="racetrack-v0"), r"racetrack-v0 has continuous actions only: use action='continuous'"),
])
def test_bad_settings_are_value_errors_naming_the_key(kwargs, message):
    with pytest.raises(ValueError, match=message):
        env = make(**kwargs)
        env.reset(seed=0)


def test_a_few_hundred_dqn_steps_with_multi_sensor_extractor():
    env = make(observations=ALL_KEYS)
    model = DQN("MultiInputPolicy", env, learning_starts=50, buffer_size=500, batch_size=16, train_freq=4,
                policy_kwargs=dict(features_extractor_class=MultiSensorExtractor,
                                   features_extractor_kwargs=dict(cnn="small"), net_arch=[32]),
                seed=0, device="cpu")
    model.learn(300)
    obs, _ = env.reset(seed=1)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(int(action))
    assert math.isfinite(float(model.logger.name_to_value.get("train/loss", 0.0)))
    env.close()


def test_train_py_trains_the_preset_then_evaluates_and_records(run_cli, tmp_path):
    result = run_cli("--env", "sb3_cv_rl/Highway-v0", "--timesteps", "250", "--output", "out", "--no-progress",
                     "--eval-episodes", "2", "--env-kwargs", "observations=[lidar, state]",
                     "--hyperparams", "learning_starts=100", "buffer_size=300", script="train.py")
    assert result.returncode == 0, result.stderr
    run_dir = next((tmp_path / "out").glob("*/*"))
    config = yaml.safe_load((run_dir / "config.yaml").read_text())
    assert config["hyperparams"]["policy_kwargs"]["features_extractor_class"] == "MultiSensorExtractor"
    assert config["hyperparams"]["gamma"] == 0.8 and config["hyperparams"]["target_update_interval"] == 50
    summary = json.loads((run_dir / "summary.json").read_text())
    assert 0.0 <= summary["collision_rate"] <= 1.0 and summary["eval_episodes"] == 2
    result = run_cli("evaluate", str(run_dir), "--episodes", "1", "--record", "highway.gif")
    assert result.returncode == 0, result.stderr
    from PIL import Image

    with Image.open(tmp_path / "highway.gif") as image:
        assert image.n_frames >= 2 and image.size[0] > image.size[1]


def test_train_py_names_a_bad_highway_env_setting(run_cli, tmp_path):
    result = run_cli("--env", "sb3_cv_rl/Highway-v0", "--timesteps", "100", "--output", "out", "--no-progress",
                     "--env-kwargs", "config={lanes_count: three}", script="train.py")
    assert result.returncode == 2
    assert "config['lanes_count']='three'" in result.stderr and "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").rglob("*.zip"))


@pytest.mark.parametrize(("ahead", "expected"), [(8.0, 1.0), (20.0, 0.0)])
def test_vehicle_front_sees_a_car_on_the_next_lane_segment(ahead, expected):
    """merge-v0's road is made of segments: a car just past the end of the ego's segment, in the
    lane that follows, is ahead in the lane."""
    env = make(scenario="merge-v0", observations=("state",))
    env.reset(seed=0)
    road, ego = env._inner.road, env._inner.vehicle
    network = road.network
    lane = network.get_lane(ego.lane_index)
    ego.position = lane.position(lane.length - 4.0, 0.0)  # 4 m before the segment's end
    following = network.next_lane(ego.lane_index, position=ego.position)
    assert following[:2] != ego.lane_index[:2]
    car = next(v for v in road.vehicles if v is not ego)
    road.vehicles = [ego, car]
    next_lane = network.get_lane(following)
    car.position, car.heading = next_lane.position(ahead - 4.0, 0.0), next_lane.heading_at(ahead - 4.0)
    car.lane_index, car.lane = following, next_lane
    assert env._observe()["state"][3] == expected
    env.close()
