"""20,000 random steps of the driving world over many seeds, towns and settings: every
observation stays inside its space and holds no NaN."""

from __future__ import annotations

import numpy as np

from sb3_cv_rl.envs.driving import DrivingEnv

TOTAL_STEPS = 20_000
STEPS_PER_ENV = 800

# every sensor appears in some setting; each setting draws only a few, to keep the test fast
SETTINGS = [
    dict(town="grid", observations=("camera", "lidar", "state")),
    dict(town="loop", discrete=False, observations=("birdeye", "lidar_scan", "state")),
    dict(town="grid", number_of_vehicles=25, number_of_walkers=6, observations=("camera", "lidar_scan")),
    dict(town="random", number_of_walkers=4, observations=("lidar", "birdeye", "state", "route")),
    dict(town="grid", task_mode="fixed", discrete=False, observations=("lidar", "state")),
]


def test_random_steps_stay_inside_the_observation_space():
    steps, episodes, seed = 0, 0, 0
    ends = {"collision": 0, "out_of_lane": 0}
    keys_seen: set[str] = set()
    while steps < TOTAL_STEPS:
        setting = SETTINGS[seed % len(SETTINGS)]
        env = DrivingEnv(obs_size=36, lidar_rays=120, **setting)
        env.action_space.seed(seed)
        obs, info = env.reset(seed=seed)
        assert env.observation_space.contains(obs), f"seed {seed}: reset observation out of space"
        for _ in range(STEPS_PER_ENV):
            obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
            steps += 1
            assert np.isfinite(reward)
            for key, value in obs.items():
                assert np.all(np.isfinite(value)), f"seed {seed}: NaN in {key}"
            assert env.observation_space.contains(obs), f"seed {seed}: observation out of space"
            keys_seen.update(obs)
            if terminated or truncated:
                episodes += 1
                if info["collision"]:
                    ends["collision"] += 1
                elif abs(info["lateral_distance"]) > env.config.out_lane_thres:
                    ends["out_of_lane"] += 1
                obs, info = env.reset()
                assert env.observation_space.contains(obs)
        seed += 1
    assert keys_seen == {"camera", "lidar", "birdeye", "lidar_scan", "state", "route"}
    assert episodes > 20 and ends["collision"] > 0 and ends["out_of_lane"] > 0
