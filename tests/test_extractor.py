"""MultiSensorExtractor: shapes and features_dim, branch choices, errors, and learning with
several SB3 algorithms on a small Dict env and on the driving world."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from stable_baselines3 import DQN, PPO, SAC
from stable_baselines3.common.preprocessing import preprocess_obs
from torch import nn

import sb3_cv_rl  # noqa: F401
from sb3_cv_rl.policies import ImageExtractor, MultiSensorExtractor
from sb3_cv_rl.training import algorithms
from tests.conftest import REPO_ROOT
from tests.dict_env import SmallDictEnv

MIXED = spaces.Dict({
    "last": spaces.Box(0, 255, (48, 48, 3), np.uint8),  # channel-last
    "first": spaces.Box(0, 255, (3, 40, 40), np.uint8),  # channel-first
    "stacked": spaces.Box(0, 255, (4, 84, 84), np.uint8),  # four stacked grey frames
    "vector": spaces.Box(-1.0, 1.0, (5,), np.float32),
    "mode": spaces.Discrete(6),
    "flags": spaces.MultiBinary(3),
})


def features(extractor: MultiSensorExtractor, space: spaces.Dict, batch: int = 2) -> torch.Tensor:
    samples = [space.sample() for _ in range(batch)]
    obs = {key: torch.as_tensor(np.stack([np.asarray(s[key]) for s in samples])) for key in space.spaces}
    return extractor(preprocess_obs(obs, space, normalize_images=True))


def test_concat_has_one_branch_per_key_and_the_sum_of_their_widths():
    extractor = MultiSensorExtractor(MIXED)
    assert set(extractor.branches) == set(MIXED.spaces)
    # NatureCNN's 256 for each of three images, 64 for each of three vector keys
    assert extractor.features_dim == 3 * 256 + 3 * 64
    assert features(extractor, MIXED).shape == (2, extractor.features_dim)
    # vector branches see the flattened (one-hot for Discrete) width
    assert extractor.branches["mode"][1].in_features == 6
    assert extractor.branches["flags"][1].in_features == 3


def test_sum_fusion_adds_branches_of_one_width():
    extractor = MultiSensorExtractor(MIXED, fusion="sum", fusion_dim=96, cnn="book")
    assert extractor.features_dim == 96
    assert set(extractor.branch_dims.values()) == {96}
    out = features(extractor, MIXED)
    assert out.shape == (2, 96)
    obs = {key: torch.as_tensor(np.stack([np.asarray(MIXED[key].sample())])) for key in MIXED.spaces}
    pre = preprocess_obs(obs, MIXED, normalize_images=True)
    expected = sum(branch(pre[key]) for key, branch in extractor.branches.items())
    torch.testing.assert_close(extractor(pre), expected)


def test_channel_last_and_channel_first_images_give_the_same_features():
    last = spaces.Dict({"image": spaces.Box(0, 255, (40, 40, 3), np.uint8)})
    first = spaces.Dict({"image": spaces.Box(0, 255, (3, 40, 40), np.uint8)})
    torch.manual_seed(0)
    a = MultiSensorExtractor(last, cnn="small")
    torch.manual_seed(0)
    b = MultiSensorExtractor(first, cnn="small")
    image = torch.rand(2, 40, 40, 3)
    torch.testing.assert_close(a({"image": image}), b({"image": image.permute(0, 3, 1, 2)}))


def test_per_key_cnns_widths_and_keys():
    extractor = MultiSensorExtractor(MIXED, cnn={"last": "small", "first": "book"},
                                     keys=["last", "first", "stacked", "mode"],
                                     cnn_output_dim={"stacked": 32}, mlp_output_dim=8)
    assert set(extractor.branches) == {"last", "first", "stacked", "mode"}
    assert extractor.branch_dims == {"last": 128, "first": 512, "stacked": 32, "mode": 8}
    assert features(extractor, MIXED).shape == (2, 128 + 512 + 32 + 8)
    assert isinstance(extractor.branches["first"].body[-2], nn.AdaptiveAvgPool2d)


def test_pooling_passes_an_input_of_its_size_through_and_pools_a_larger_one():
    from sb3_cv_rl.policies.cnn import PoolTo

    pool = PoolTo(6)
    small = torch.rand(2, 32, 6, 6)
    assert pool(small) is small  # no kernel runs for it
    large = torch.rand(2, 32, 14, 14)
    torch.testing.assert_close(pool(large), nn.AdaptiveAvgPool2d(6)(large))
    assert pool(large).shape == (2, 32, 6, 6)


class TinyCNN(nn.Module):
    def __init__(self, n_input_channels: int) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.Conv2d(n_input_channels, 4, 3, stride=3), nn.ReLU())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


def test_a_users_module_class_is_a_branch():
    extractor = MultiSensorExtractor(MIXED, cnn={"last": TinyCNN}, cnn_output_dim=20, keys=["last", "vector"])
    assert isinstance(extractor.branches["last"].body, TinyCNN)
    assert features(extractor, MIXED).shape == (2, 20 + 64)


@pytest.mark.parametrize(("cnn", "size"), [("nature", 36), ("book", 36), ("small", 20)])
def test_the_smallest_image_works(cnn, size):
    space = spaces.Dict({"image": spaces.Box(0, 255, (size, size, 3), np.uint8)})
    assert features(MultiSensorExtractor(space, cnn=cnn), space).shape[0] == 2


def test_errors_say_what_was_given_and_what_to_do():
    with pytest.raises(ValueError, match="needs a spaces.Dict.*CnnPolicy"):
        MultiSensorExtractor(spaces.Box(0, 255, (64, 64, 3), np.uint8))
    weird = spaces.Dict({"image": MIXED["last"], "depth": spaces.Box(0.0, 1.0, (8, 8, 8), np.float32)})
    expected = r"key 'depth'.*neither an image nor a vector.*keys=\['image'\].*normalized_image"
    with pytest.raises(ValueError, match=expected):
        MultiSensorExtractor(weird)
    assert MultiSensorExtractor(weird, keys=["image"]).features_dim == 256
    tiny = spaces.Dict({"camera": spaces.Box(0, 255, (24, 24, 3), np.uint8)})
    too_small = r"'camera' of 24x24 pixels is too small for cnn='nature'.*'small' takes 20x20"
    with pytest.raises(ValueError, match=too_small):
        MultiSensorExtractor(tiny)
    assert MultiSensorExtractor(tiny, cnn="small").features_dim == 128
    with pytest.raises(ValueError, match=r"16x16 pixels is too small for cnn='small'"):
        MultiSensorExtractor(spaces.Dict({"camera": spaces.Box(0, 255, (16, 16, 3), np.uint8)}), cnn="small")
    with pytest.raises(ValueError, match=r"keys=\['radar'\]"):
        MultiSensorExtractor(MIXED, keys=["radar"])
    with pytest.raises(ValueError, match="fusion='mean'"):
        MultiSensorExtractor(MIXED, fusion="mean")
    with pytest.raises(ValueError, match="cnn='resnet'"):
        MultiSensorExtractor(MIXED, cnn="resnet")
    with pytest.raises(ValueError, match=r"cnn names key\(s\) \['radar'\]"):
        MultiSensorExtractor(MIXED, cnn={"radar": "small"})


SMALL = dict(features_extractor_class=MultiSensorExtractor,
             features_extractor_kwargs=dict(cnn="small", cnn_output_dim=16, mlp_output_dim=8, mlp_hidden=[]),
             net_arch=[16])


def test_the_image_extractor_is_one_image_branch_of_the_dict_extractor():
    stacked = spaces.Box(0, 255, (4, 80, 80), np.uint8)
    torch.manual_seed(0)
    single = ImageExtractor(stacked, cnn="small", features_dim=96)
    torch.manual_seed(0)
    multi = MultiSensorExtractor(spaces.Dict({"frames": stacked}), cnn="small", cnn_output_dim=96)
    assert single.features_dim == 96
    assert ImageExtractor(stacked).features_dim == 128  # the small CNN's default width
    frames = torch.rand(3, 4, 80, 80)
    torch.testing.assert_close(single(frames), multi({"frames": frames}))
    torch.manual_seed(0)
    last = ImageExtractor(spaces.Box(0, 255, (40, 40, 3), np.uint8), cnn="nature")
    torch.manual_seed(0)
    first = ImageExtractor(spaces.Box(0, 255, (3, 40, 40), np.uint8), cnn="nature")
    image = torch.rand(2, 40, 40, 3)
    assert last(image).shape == (2, 256)
    torch.testing.assert_close(last(image), first(image.permute(0, 3, 1, 2)))
    floats = spaces.Box(0.0, 1.0, (4, 40, 40), np.float32)
    assert ImageExtractor(floats, normalized_image=True).features_dim == 128
    assert algorithms.named_classes()["ImageExtractor"] is ImageExtractor  # presets name it


def test_the_image_extractor_refuses_what_is_not_one_image():
    with pytest.raises(ValueError, match="ImageExtractor takes an image Box.*MultiSensorExtractor"):
        ImageExtractor(MIXED)
    with pytest.raises(ValueError, match="ImageExtractor takes an image Box"):
        ImageExtractor(spaces.Box(-1.0, 1.0, (5,), np.float32))
    with pytest.raises(ValueError, match="too small for cnn='nature'"):
        ImageExtractor(spaces.Box(0, 255, (4, 24, 24), np.uint8), cnn="nature")
    with pytest.raises(ValueError, match="ImageExtractor takes an image Box.*normalized_image=True"):
        ImageExtractor(spaces.Box(0.0, 1.0, (4, 40, 40), np.float32))


def test_dqn_with_the_image_extractor_trains_on_pong_and_reloads(tmp_path):
    env = gym.make("sb3_cv_rl/Pong-v0")
    model = DQN("CnnPolicy", env, learning_starts=50, buffer_size=300, batch_size=8, seed=0, device="cpu",
                policy_kwargs=dict(features_extractor_class=ImageExtractor, net_arch=[]))
    before = [p.detach().clone() for p in model.q_net.parameters()]
    model.learn(150)
    assert any(not torch.equal(a, b) for a, b in zip(before, model.q_net.parameters()))
    model.save(tmp_path / "model.zip")
    loaded = DQN.load(tmp_path / "model.zip", device="cpu")
    assert isinstance(loaded.q_net.features_extractor, ImageExtractor)
    obs, _ = env.reset(seed=3)
    frames = model.policy.obs_to_tensor(obs)[0]
    with torch.no_grad():
        torch.testing.assert_close(loaded.q_net(frames), model.q_net(frames))


@pytest.mark.parametrize("channels_first", [False, True])
def test_dqn_learns_the_small_dict_env(channels_first):
    env = SmallDictEnv(channels_first=channels_first)
    model = DQN("MultiInputPolicy", env, learning_starts=100, buffer_size=1000, learning_rate=3e-3,
                exploration_fraction=0.3, train_freq=1, target_update_interval=100, seed=0, policy_kwargs=SMALL)
    model.learn(1500)
    env.reset(seed=123)
    obs, _ = env.reset(seed=123)
    correct = 0
    for _ in range(40):
        action, _ = model.predict(obs, deterministic=True)
        obs, reward, *_ = env.step(action)
        correct += int(reward)
    assert correct >= 36  # chance is 20


def test_ppo_and_sac_train_with_it():
    ppo = PPO("MultiInputPolicy", SmallDictEnv(), n_steps=64, batch_size=32, n_epochs=1, seed=0,
              policy_kwargs={**SMALL, "net_arch": [16]}).learn(256)
    sac = SAC("MultiInputPolicy", SmallDictEnv(continuous=True), learning_starts=32, buffer_size=500, batch_size=16,
              seed=0, policy_kwargs={**SMALL, "net_arch": [16]}).learn(300)
    assert ppo.num_timesteps == 256 and sac.num_timesteps == 300


def test_a2c_td3_and_qrdqn_train_with_it():
    from sb3_contrib import QRDQN
    from stable_baselines3 import A2C, TD3

    A2C("MultiInputPolicy", SmallDictEnv(), n_steps=16, seed=0, policy_kwargs={**SMALL, "net_arch": [16]}).learn(64)
    TD3("MultiInputPolicy", SmallDictEnv(continuous=True), learning_starts=32, buffer_size=500, batch_size=16,
        seed=0, policy_kwargs={**SMALL, "net_arch": [16]}).learn(64)
    model = QRDQN("MultiInputPolicy", SmallDictEnv(), learning_starts=32, buffer_size=500, batch_size=16, seed=0,
                  policy_kwargs={**SMALL, "n_quantiles": 5})
    model.learn(64)
    assert isinstance(model.policy.quantile_net.features_extractor, MultiSensorExtractor)


def test_dqn_ppo_sac_on_the_driving_world():
    kwargs = dict(features_extractor_class=MultiSensorExtractor,
                  features_extractor_kwargs=dict(cnn="small", fusion="sum", fusion_dim=32), net_arch=[32])
    env = gym.make("sb3_cv_rl/Driving-v0")
    DQN("MultiInputPolicy", env, learning_starts=100, buffer_size=500, batch_size=16, seed=0,
        policy_kwargs=kwargs).learn(300)
    PPO("MultiInputPolicy", env, n_steps=128, batch_size=64, n_epochs=1, seed=0, policy_kwargs=kwargs).learn(256)
    continuous = gym.make("sb3_cv_rl/Driving-v0", discrete=False)
    SAC("MultiInputPolicy", continuous, learning_starts=50, buffer_size=500, batch_size=16, seed=0,
        policy_kwargs=kwargs).learn(300)


LOAD_AND_PREDICT = """
import sys, numpy as np, gymnasium as gym, sb3_cv_rl
from stable_baselines3 import DQN
model = DQN.load(sys.argv[1], device="cpu")
env = gym.make("sb3_cv_rl/Driving-v0")
obs, _ = env.reset(seed=5)
actions = []
for _ in range(30):
    action, _ = model.predict(obs, deterministic=True)
    actions.append(int(action))
    obs, *_ = env.step(action)
print(" ".join(map(str, actions)))
"""


def test_a_saved_model_loads_in_a_fresh_process_with_the_same_actions(tmp_path):
    env = gym.make("sb3_cv_rl/Driving-v0")
    model = DQN("MultiInputPolicy", env, learning_starts=50, buffer_size=300, batch_size=16, seed=0, device="cpu",
                policy_kwargs=dict(features_extractor_class=MultiSensorExtractor,
                                   features_extractor_kwargs=dict(cnn={"camera": "small", "lidar": "book"},
                                                              image_shift=4)))  # the shift is saved with the kwargs
    model.learn(100)
    model.save(tmp_path / "model.zip")
    obs, _ = env.reset(seed=5)
    expected = []
    for _ in range(30):
        action, _ = model.predict(obs, deterministic=True)
        expected.append(int(action))
        obs, *_ = env.step(action)
    result = subprocess.run([sys.executable, "-c", LOAD_AND_PREDICT, str(tmp_path / "model.zip")],
                            capture_output=True, text=True, cwd=REPO_ROOT, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == [str(a) for a in expected]
