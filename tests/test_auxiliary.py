"""AuxiliaryDQN and its labels: the lean buffer keeps each observation's label, the loss adds
the head's cross-entropy (or, for a teacher's actions, the large margin on the Q-values), the
driving world's intersection and teacher-action labels, and the preset's ``auxiliary`` through
train.py."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.vec_env import DummyVecEnv
from test_replay_buffer import SPACE, Counting, fill

import sb3_cv_rl  # noqa: F401
from sb3_cv_rl.policies import LeanDictReplayBuffer


class LabelledCounting(Counting):
    """Counting, with ``info["step_class"]``: the step count of the observation returned, mod 4."""

    def reset(self, *, seed=None, options=None):
        obs, info = super().reset(seed=seed, options=options)
        return obs, {**info, "step_class": self.t % 4}

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        return obs, reward, terminated, truncated, {**info, "step_class": self.t % 4}


def fill_labelled(buffer: LeanDictReplayBuffer, n_envs: int, steps: int) -> None:
    fill([buffer], n_envs, steps, env_class=LabelledCounting)


@pytest.mark.parametrize("n_envs", [1, 4])
@pytest.mark.parametrize("steps", [30, 100])  # before and after the buffer wraps
def test_every_sampled_observation_carries_its_own_label(n_envs, steps):
    buffer = LeanDictReplayBuffer(40 * n_envs, SPACE, gym.spaces.Discrete(3), device="cpu", n_envs=n_envs,
                                  label_key="step_class")
    fill_labelled(buffer, n_envs, steps)
    samples = buffer.sample(500)
    t = np.rint(samples.observations["vector"][:, 1].numpy() * 10).astype(int)
    labels = samples.labels.numpy()
    assert ((t == 0) == (labels == -1)).all()  # an episode's first observation: unknown
    assert (labels[t > 0] == t[t > 0] % 4).all()
    assert (t > 0).sum() > 300 and (t == 0).any()


def test_a_buffer_without_label_key_samples_sb3s_tuple_and_bad_or_missing_labels_are_refused():
    from stable_baselines3.common.type_aliases import DictReplayBufferSamples

    buffer = LeanDictReplayBuffer(50, SPACE, gym.spaces.Discrete(3), device="cpu")
    fill_labelled(buffer, 1, 20)
    assert type(buffer.sample(4)) is DictReplayBufferSamples
    labelled = LeanDictReplayBuffer(50, SPACE, gym.spaces.Discrete(3), device="cpu", label_key="step_class")
    obs = {key: np.zeros((1, *space.shape), space.dtype) for key, space in SPACE.spaces.items()}
    for infos, message in (([{"step_class": 0.5}], "must be an int"), ([{}], "has no 'step_class'")):
        with pytest.raises(ValueError, match=message):
            labelled.add(obs, obs, np.zeros((1, 1)), np.zeros(1), np.zeros(1), infos)
        assert labelled.pos == 0  # nothing was stored


class SideLabel(gym.Wrapper):
    """SmallDictEnv with ``info["side"]``: the bright half of the image returned (0 left, 1 right)."""

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return obs, {**info, "side": self.env.unwrapped._side}

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, {**info, "side": self.env.unwrapped._side}


class WrongSideTeacher(gym.Wrapper):
    """SmallDictEnv with ``info["teacher"]``: the action a teacher takes, the dark side of the
    image returned (the reward is for the bright side)."""

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return obs, {**info, "teacher": 1 - self.env.unwrapped._side}

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, {**info, "teacher": 1 - self.env.unwrapped._side}


def aux_model(weight: float = 1.0, teacher: bool = False, **kwargs):
    """AuxiliaryDQN on SmallDictEnv: the bright side as a class label, or (``teacher``) the dark
    side as a teacher's action."""
    from dict_env import SmallDictEnv

    from sb3_cv_rl.policies import AuxiliaryDQN

    wrapper, key = (WrongSideTeacher, "teacher") if teacher else (SideLabel, "side")
    vec_env = DummyVecEnv([lambda: wrapper(SmallDictEnv(length=10))])
    if teacher:
        kwargs = {"aux_loss": "large_margin", "aux_margin": 0.5, **kwargs}
    kwargs = {"aux_classes": 2, "learning_starts": 64, **kwargs}
    return AuxiliaryDQN("MultiInputPolicy", vec_env, aux_weight=weight, learning_rate=1e-3,
                        buffer_size=500, batch_size=32, seed=0,
                        replay_buffer_class=LeanDictReplayBuffer, replay_buffer_kwargs={"label_key": key},
                        policy_kwargs=dict(net_arch=[16]), **kwargs)


def loss_on_a_fixed_batch(model):
    """After 200 steps, one batch of 32 (4 rows of unknown label) that every sample returns:
    the batch, ``model.batch_loss`` on it and Double DQN's TD loss alone."""
    from sb3_cv_rl.policies import DoubleDQN

    model.learn(200)
    batch = model.replay_buffer.sample(32)
    batch = batch._replace(labels=th.where(th.arange(32) < 4, -1, batch.labels))
    model.replay_buffer.sample = lambda n, env=None: batch
    with th.no_grad():
        return batch, model.batch_loss(32), DoubleDQN.batch_loss(model, 32)


def row_weights(labels: th.Tensor, balance: float) -> th.Tensor:
    """Each row's weight, counted by hand: 1 / (its label's rows) ** balance, with a mean of 1."""
    counts = [int((labels == label).sum()) for label in labels]
    weights = th.tensor([count ** -balance for count in counts])
    return weights / weights.mean()


def test_balanced_weights_by_hand():
    from sb3_cv_rl.policies.auxiliary import balanced_weights

    labels = th.tensor([0, 0, 0, 2])
    th.testing.assert_close(balanced_weights(labels, 3, 0.0), th.ones(4))
    th.testing.assert_close(balanced_weights(labels, 3, 1.0), th.tensor([2 / 3, 2 / 3, 2 / 3, 2.0]))  # 2 each
    half = balanced_weights(labels, 3, 0.5)
    assert float(half.mean()) == pytest.approx(1.0) and float(half[3] / half[0]) == pytest.approx(3 ** 0.5)


@pytest.mark.parametrize("balance", [0.0, 1.0])
def test_the_loss_is_td_plus_the_weighted_cross_entropy_of_the_known_labels(balance):
    model = aux_model(weight=0.5, aux_balance=balance)
    batch, got, td = loss_on_a_fixed_batch(model)
    with th.no_grad():
        features = model.q_net.extract_features(batch.observations, model.q_net.features_extractor)
        known = batch.labels >= 0
        rows = th.nn.functional.cross_entropy(model.aux_head(features[known]), batch.labels[known], reduction="none")
        cross_entropy = (row_weights(batch.labels[known], balance) * rows).mean()
    assert len(set(batch.labels[known].tolist())) == 2  # both labels: the balance changes the loss
    th.testing.assert_close(got, td + 0.5 * cross_entropy)


def test_the_cross_entropy_reaches_the_features_extractor():
    model = aux_model()
    model.learn(100)
    batch = model.replay_buffer.sample(32)
    model.replay_buffer.sample = lambda n, env=None: batch
    parameters = list(model.q_net.features_extractor.parameters())
    gradients = {}
    for weight in (0.0, 1.0):
        model.aux_weight = weight
        gradients[weight] = th.autograd.grad(model.batch_loss(32), parameters)
    assert any(not th.allclose(a, b) for a, b in zip(gradients[0.0], gradients[1.0], strict=True))


@pytest.mark.parametrize("weight", [1.0, 0.0])
def test_the_head_learns_the_label_the_image_shows_only_through_its_loss(weight):
    model = aux_model(weight=weight, train_freq=1, gradient_steps=1)
    with th.no_grad():  # a head that always says "left" to start with
        model.aux_head.weight.zero_()
        model.aux_head.bias.copy_(th.tensor([1.0, 0.0]))
    model.learn(300)
    model.progress_figures()  # the counts so far, while the head learnt
    model.train(20, batch_size=64)
    figures = model.progress_figures()
    assert set(figures) == {"aux accuracy", "recall 0", "recall 1"}
    if weight > 0:
        assert figures["aux accuracy"] >= 0.95
    else:  # no gradient reaches the head: it still says "left"
        assert figures["recall 0"] == 1.0 and figures["recall 1"] == 0.0
    assert model.progress_figures() == {}  # read once


@pytest.mark.parametrize("balance", [0.0, 0.5])
def test_with_action_labels_the_loss_is_td_plus_the_weighted_large_margin_and_there_is_no_head(balance):
    from sb3_cv_rl.policies.dqfd import large_margin_loss

    model = aux_model(weight=0.5, teacher=True, aux_balance=balance)
    assert model.aux_head is None and model.optimizers() == [model.policy.optimizer]
    batch, got, td = loss_on_a_fixed_batch(model)
    with th.no_grad():
        known = batch.labels >= 0
        q_values, labels = model.q_net(batch.observations)[known], batch.labels[known]
        margin = large_margin_loss(q_values, labels.unsqueeze(1), 0.5, row_weights(labels, balance))
        unweighted = large_margin_loss(q_values, labels.unsqueeze(1), 0.5)
    assert float(margin) > 0 and (balance == 0) == bool(th.isclose(margin, unweighted))
    th.testing.assert_close(got, td + 0.5 * margin)


@pytest.mark.parametrize("weight", [2.0, 0.0])
def test_action_labels_make_the_teachers_action_the_greedy_one_only_through_their_loss(weight):
    # the teacher picks the dark side, the reward is for the bright one: the margin must win
    model = aux_model(weight=weight, teacher=True, train_freq=1, gradient_steps=1)
    model.learn(400)
    model.progress_figures()
    model.train(20, batch_size=64)
    figures = model.progress_figures()
    assert set(figures) == {"teacher agreement"}
    obs = model.get_env().reset()
    dark_side = 1 - model.get_env().envs[0].unwrapped._side
    if weight > 0:
        assert figures["teacher agreement"] >= 0.95
        assert model.predict(obs, deterministic=True)[0][0] == dark_side
    else:
        assert figures["teacher agreement"] < 0.8


def test_action_labels_need_one_class_per_action_and_the_loss_must_be_known():
    for kwargs, message in (({"aux_classes": 3}, "must be the env's 2 actions"), ({"aux_loss": "hinge"}, "aux_loss"),
                            ({"aux_margin": -1.0}, "aux_margin"), ({"teacher_drives": 1.5}, "teacher_drives=1.5"),
                            ({"aux_balance": 2}, "aux_balance=2: expected a number from 0 to 1")):
        with pytest.raises(ValueError, match=message):
            aux_model(teacher=True, **kwargs)
    with pytest.raises(ValueError, match="teacher_drives needs labels that are a teacher's actions"):
        aux_model(teacher_drives=0.5)  # class labels: there is no teacher to drive


def test_the_teacher_drives_its_share_of_the_episodes_and_the_buffer_keeps_what_was_done():
    # 40 episodes of 10 steps; the learner acts at random (learning starts after the run); the
    # teacher's share of the episodes falls from 1 at the first step to 0 at step 200
    model = aux_model(weight=0.0, teacher=True, teacher_drives=1.0, learning_starts=1000)
    model.learn(400)
    buffer = model.replay_buffer
    labels, actions = buffer.labels[:400, 0], buffer.actions[:400, 0, 0]
    known = labels >= 0
    assert known.sum() == 360  # every episode's first observation (from reset) is unlabelled
    assert (actions[:10][known[:10]] == labels[:10][known[:10]]).all()  # the first episode is the teacher's
    followed = [(actions[s:s + 10] == labels[s:s + 10])[known[s:s + 10]].all() for s in range(0, 400, 10)]
    assert 5 <= sum(followed[:20]) <= 17  # about half of the episodes before step 200 (10.5 expected)
    assert sum(followed[20:]) == 0  # after it, none: the learner's random actions
    assert 0.1 < model.progress_figures()["teacher drives"] < 0.4  # of the 400 steps (0.24 expected)


def test_saves_load_with_plain_dqn_and_hold_no_head(tmp_path):
    import zipfile

    from stable_baselines3 import DQN

    model = aux_model()
    model.learn(150)
    model.save(tmp_path / "model.zip")
    with zipfile.ZipFile(tmp_path / "model.zip") as archive:
        assert "aux_head" not in archive.read("data").decode()
    loaded = DQN.load(tmp_path / "model.zip")
    obs = model.get_env().reset()
    assert loaded.predict(obs, deterministic=True)[0] == model.predict(obs, deterministic=True)[0]


def test_a_buffer_without_labels_is_refused():
    from dict_env import SmallDictEnv

    from sb3_cv_rl.policies import AuxiliaryDQN

    vec_env = DummyVecEnv([lambda: SmallDictEnv(length=10)])
    with pytest.raises(ValueError, match="label_key"):
        AuxiliaryDQN("MultiInputPolicy", vec_env, buffer_size=100)
    with pytest.raises(ValueError, match="aux_classes"):
        AuxiliaryDQN("MultiInputPolicy", vec_env, aux_classes=1, buffer_size=100)


def test_the_intersection_label_is_what_the_rules_driver_slows_for():
    from sb3_cv_rl.envs.driving.labels import IntersectionLabel
    from sb3_cv_rl.envs.driving.rules_driver import CRUISE_SPEED, LOOK_AHEAD, RulesDriver, next_intersection

    env = IntersectionLabel(gym.make("sb3_cv_rl/Driving-v0"))
    driver = RulesDriver(env)
    obs, info = env.reset(seed=3)
    seen = []
    for _ in range(1200):
        speed = float(env.unwrapped._simulation.ego.speed)
        reacts = driver.target_speed(speed) != (CRUISE_SPEED, False)
        ahead = next_intersection(env.unwrapped)
        assert (info["intersection"] == 2) == reacts
        assert (info["intersection"] == 0) == (ahead is None or not 0 < ahead.distance < LOOK_AHEAD)
        seen.append(info["intersection"])
        obs, _, terminated, truncated, info = env.step(driver.predict(obs)[0])
        if terminated or truncated:
            obs, info = env.reset()
    assert set(seen) == {0, 1, 2}
    with pytest.raises(ValueError, match="Driving-v0"):
        IntersectionLabel(gym.make("CartPole-v1"))


def test_the_teacher_action_label_is_the_teachers_action_on_the_observation_returned():
    from sb3_cv_rl.envs.driving.labels import ACTION_CLASSES, TeacherAction
    from sb3_cv_rl.envs.driving.rules_driver import RulesDriver

    env = TeacherAction(gym.make("sb3_cv_rl/Driving-v0"))
    driver = RulesDriver(env)
    obs, info = env.reset(seed=3)
    rng = np.random.default_rng(0)
    seen = []
    for _ in range(600):
        assert info["teacher_action"] == driver.predict(obs)[0]
        seen.append(info["teacher_action"])
        action = int(rng.integers(9)) if rng.random() < 0.3 else info["teacher_action"]  # not only its own drive
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            obs, info = env.reset()
    assert len(set(seen)) >= 4 and all(0 <= action < len(ACTION_CLASSES) for action in seen)
    with pytest.raises(ValueError, match="'state' key"):
        TeacherAction(gym.make("sb3_cv_rl/Driving-v0", observations=("camera", "lidar")))
    with pytest.raises(ValueError, match="Driving-v0"):
        TeacherAction(gym.make("CartPole-v1"))


@pytest.mark.parametrize("auxiliary", [{"label": "intersection", "weight": 0.5},
                                       {"label": "rules-visible-action", "weight": 0.5, "margin": 0.3,
                                        "teacher_drives": 0.5, "balance": 0.5}])
def test_a_run_with_an_auxiliary_label_records_it_and_loads_with_dqn(tmp_path, auxiliary):
    import yaml
    from stable_baselines3 import DQN

    from sb3_cv_rl.training.trainer import TrainSettings, plan_run, recorded_preset, train

    settings = TrainSettings(env_id="sb3_cv_rl/Driving-v0", timesteps=600, eval_episodes=1, output=str(tmp_path),
                             progress=False, threads=1, checkpoint_every=300,
                             hyperparams={"auxiliary": auxiliary, "learning_starts": 100, "eval_every": 0,
                                          "choice_episodes": 0, "buffer_size": 1000})
    summary = train(settings)
    run_dir = Path(summary["run_dir"])
    config = yaml.safe_load((run_dir / "config.yaml").read_text())
    assert config["auxiliary"] == auxiliary
    assert recorded_preset(config).auxiliary == plan_run(settings).preset.auxiliary  # what --resume reads
    if "margin" in auxiliary:
        learner_kwargs = plan_run(settings).preset.auxiliary.learner_kwargs()
        assert (learner_kwargs["aux_margin"], learner_kwargs["teacher_drives"], learner_kwargs["aux_balance"]) \
            == (0.3, 0.5, 0.5)
    model = DQN.load(run_dir / "model.zip")
    assert model.num_timesteps == 600


@pytest.mark.parametrize("steps", [30, 100])  # before and after the buffer wraps
def test_a_checkpoint_keeps_the_buffers_labels(tmp_path, steps):
    from sb3_cv_rl.training.checkpoints import load_replay_buffer, save_replay_buffer

    buffer = LeanDictReplayBuffer(40, SPACE, gym.spaces.Discrete(3), device="cpu", label_key="step_class")
    fill_labelled(buffer, 1, steps)
    save_replay_buffer(buffer, tmp_path / "buffer.npz")
    restored = LeanDictReplayBuffer(40, SPACE, gym.spaces.Discrete(3), device="cpu", label_key="step_class")
    load_replay_buffer(restored, tmp_path / "buffer.npz")
    filled = min(steps, 40)
    np.testing.assert_array_equal(restored.labels[:filled], buffer.labels[:filled])
    assert (buffer.labels[:filled] >= 0).any()
    # a resumed run's first observation comes from reset: its label is unknown
    fill_labelled(restored, 1, 1)
    assert restored.labels[steps % 40, 0] == -1


def test_the_progress_line_gives_the_learners_own_figures(tmp_path):
    from types import SimpleNamespace

    from sb3_cv_rl.training.callbacks import SaveProgress
    from sb3_cv_rl.training.episode_log import EpisodeLog

    progress = SaveProgress(EpisodeLog(), tmp_path / "progress.csv")
    progress.model = SimpleNamespace(progress_figures=lambda: {"aux accuracy": 0.912, "recall 2": 0.5},
                                     num_timesteps=0)
    assert progress.status_line().endswith("| aux accuracy 0.91, recall 2 0.50")
