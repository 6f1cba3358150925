"""20,000 random steps of the driving world over many seeds, towns and settings: every
observation stays inside its space and holds no NaN."""

from __future__ import annotations

import numpy as np

from sb3_cv_rl.envs.driving import DrivingEnv
from sb3_cv_rl.envs.driving.config import SENSOR_NAMES

TOTAL_STEPS = 20_000


def test_random_steps_stay_inside_the_observation_space():
    settings = [
        dict(town="grid"),
        dict(town="loop", discrete=False),
        dict(town="random", number_of_walkers=4),
        dict(town="grid", number_of_vehicles=25, number_of_walkers=6, task_mode="fixed"),
    ]
    steps, episodes, seed = 0, 0, 0
    ends = {"collision": 0, "out_of_lane": 0, "other": 0}
    while steps < TOTAL_STEPS:
        setting = settings[seed % len(settings)]
        env = DrivingEnv(observations=SENSOR_NAMES, obs_size=36, lidar_rays=120, **setting)
        env.action_space.seed(seed)
        obs, info = env.reset(seed=seed)
        for _ in range(5):  # a few episodes per env
            assert env.observation_space.contains(obs), f"seed {seed}: reset observation out of space"
            while True:
                obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
                steps += 1
                assert np.isfinite(reward)
                for key, value in obs.items():
                    assert np.all(np.isfinite(value)), f"seed {seed}: NaN in {key}"
                assert env.observation_space.contains(obs), f"seed {seed}: observation out of space"
                if terminated or truncated:
                    break
            episodes += 1
            if info["collision"]:
                ends["collision"] += 1
            elif abs(info["lateral_distance"]) > env.config.out_lane_thres:
                ends["out_of_lane"] += 1
            else:
                ends["other"] += 1
            obs, info = env.reset()
        seed += 1
    assert episodes > 20 and ends["collision"] > 0 and ends["out_of_lane"] > 0
