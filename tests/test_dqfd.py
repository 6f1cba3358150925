"""DQfD: the large-margin loss, mixed batches, pretraining that imitates a teacher, the
teacher's transitions stored as SB3 stores its own, and the preset's ``demonstrations``."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from dict_env import SmallDictEnv
from stable_baselines3 import DQN
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_cv_rl.errors import UsageError
from sb3_cv_rl.policies import DQfD, LeanDictReplayBuffer
from sb3_cv_rl.policies.dqfd import add_transitions, concat_batches, large_margin_loss
from sb3_cv_rl.training.demonstrations import Demonstrations, parse_demonstrations


def test_the_large_margin_loss_by_hand():
    q_values = torch.tensor([[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]])
    # teacher's action 0: max(1, 2.8, 3.8) - 1 = 2.8; action 2: max(1.8, 2.8, 3) - 3 = 0
    loss = large_margin_loss(q_values, torch.tensor([[0], [2]]), margin=0.8)
    assert loss.item() == pytest.approx((2.8 + 0.0) / 2)
    # a margin the teacher's action does not clear yet: action 2 at 3 beside 2.5 + 0.8
    assert large_margin_loss(torch.tensor([[0.0, 2.5, 3.0]]), torch.tensor([[2]]), 0.8).item() == pytest.approx(0.3)


def teacher_side(obs: dict[str, np.ndarray]) -> np.ndarray:
    """The small env's right answer: the bright half of the image (channel first, as the
    learner sees it)."""
    image = obs["image"]
    return (image[..., 18:].mean(axis=(1, 2, 3)) > image[..., :18].mean(axis=(1, 2, 3))).astype(np.int64)


def teacher_transitions(model: DQfD, steps: int, wrong: bool = False) -> None:
    """Fill ``model.demo_buffer`` with the (right, or always wrong) teacher's ``steps`` steps
    in the model's own (image-transposing) env."""
    vec_env = model.get_env()
    buffer = LeanDictReplayBuffer(steps + 1, model.observation_space, model.action_space, n_envs=vec_env.num_envs)
    obs = vec_env.reset()
    for _ in range(steps // vec_env.num_envs):
        actions = teacher_side(obs)
        actions = 1 - actions if wrong else actions
        new_obs, rewards, dones, infos = vec_env.step(actions)
        add_transitions(buffer, obs, new_obs, actions, rewards, dones, infos)
        obs = new_obs
    model.demo_buffer = buffer


def small_model(vec_env: DummyVecEnv, **kwargs) -> DQfD:
    return DQfD("MultiInputPolicy", vec_env, learning_rate=1e-3, buffer_size=500, learning_starts=64, batch_size=32,
                target_update_interval=100, seed=0, policy_kwargs=dict(net_arch=[16]), **kwargs)


@pytest.mark.parametrize(("n_envs", "gradient_steps"), [(1, 1), (2, 1), (2, -1)])
def test_pretraining_copies_the_target_network_as_often_in_gradient_steps_as_learning_does(monkeypatch, n_envs,
                                                                                           gradient_steps):
    import stable_baselines3.dqn.dqn as sb3_dqn

    copied_at = set()  # VecEnv steps at which learn() copied the target network
    copy = sb3_dqn.polyak_update
    monkeypatch.setattr(sb3_dqn, "polyak_update", lambda *args: (copied_at.add(model._n_calls), copy(*args)))
    model = DQfD("MultiInputPolicy", DummyVecEnv([lambda: SmallDictEnv(length=10)] * n_envs), buffer_size=500,
                 learning_starts=0, batch_size=4, train_freq=4, gradient_steps=gradient_steps,
                 target_update_interval=40, seed=0, policy_kwargs=dict(net_arch=[8]))
    model.learn(400)
    assert len(copied_at) == 10  # every 40 // n_envs of 400 // n_envs VecEnv steps
    assert model._n_updates / len(copied_at) == model.target_copy_every()


@pytest.mark.parametrize("margin_weight", [1.0, 0.0])
def test_pretraining_on_a_teacher_that_picks_the_worse_action_makes_the_greedy_policy_imitate_it(margin_weight):
    # TD learning alone values the teacher's action (reward 0) below the other (never seen):
    # the large margin is what makes the greedy policy follow the teacher
    vec_env = DummyVecEnv([lambda: SmallDictEnv(length=10)])
    model = small_model(vec_env, margin_weight=margin_weight, margin=0.8)
    teacher_transitions(model, 400, wrong=True)
    model.pretrain(300)
    vec_env = model.get_env()
    obs = vec_env.reset()
    agreements = []
    for _ in range(40):
        action, _ = model.predict(obs, deterministic=True)
        agreements.append(int(action[0] == 1 - teacher_side(obs)[0]))
        obs, *_ = vec_env.step(action)
    if margin_weight > 0:
        assert np.mean(agreements) >= 0.95
    else:
        assert np.mean(agreements) <= 0.8


def test_batches_mix_the_learners_and_the_teachers_transitions_and_saves_load_with_dqn(tmp_path):
    vec_env = DummyVecEnv([lambda: SmallDictEnv(length=10)])
    model = small_model(vec_env, demo_fraction=0.25)
    teacher_transitions(model, 200)
    model.learn(200)
    sampled: list[int] = []
    model.demo_buffer.sample = (lambda sample: lambda n, env=None: sampled.append(n) or sample(n, env))(
        model.demo_buffer.sample)
    loss = model.batch_loss(32)
    assert sampled == [8] and loss.requires_grad
    model.save(tmp_path / "model.zip")
    loaded = DQN.load(tmp_path / "model.zip")  # the demonstrations are not saved
    assert not hasattr(loaded, "demo_buffer") or loaded.demo_buffer is None
    obs = model.get_env().reset()
    assert loaded.predict(obs, deterministic=True)[0] == model.predict(obs, deterministic=True)[0]


def test_the_loss_is_td_on_the_whole_batch_plus_the_margin_on_the_teachers_rows():
    vec_env = DummyVecEnv([lambda: SmallDictEnv(length=10)])
    model = small_model(vec_env, demo_fraction=0.25, margin=0.5, margin_weight=2.0)
    teacher_transitions(model, 200, wrong=True)
    model.learn(200)
    own, demo = model.replay_buffer.sample(24), model.demo_buffer.sample(8)
    model.replay_buffer.sample = lambda n, env=None: own
    model.demo_buffer.sample = lambda n, env=None: demo
    with torch.no_grad():
        got = model.batch_loss(32)
        both = concat_batches(own, demo)
        values = torch.gather(model.q_net(both.observations), 1, both.actions.long())
        expected = torch.nn.functional.smooth_l1_loss(values, model.td_targets(both)) + 2.0 * large_margin_loss(
            model.q_net(demo.observations), demo.actions.long(), 0.5)
    torch.testing.assert_close(got, expected)


def test_concat_batches_keeps_rows_in_order():
    vec_env = DummyVecEnv([lambda: SmallDictEnv(length=10)])
    model = small_model(vec_env)
    teacher_transitions(model, 50)
    first, second = model.demo_buffer.sample(3), model.demo_buffer.sample(2)
    joined = concat_batches(first, second)
    assert joined.actions.shape == (5, 1)
    torch.testing.assert_close(joined.observations["image"][3:], second.observations["image"])
    torch.testing.assert_close(joined.rewards[:3], first.rewards)


def test_an_episodes_final_observation_is_stored_as_its_next_observation():
    vec_env = DummyVecEnv([lambda: SmallDictEnv(length=3, channels_first=True)])
    buffer = LeanDictReplayBuffer(10, vec_env.observation_space, vec_env.action_space)
    obs = vec_env.reset()
    for _ in range(3):
        actions = teacher_side(obs)
        new_obs, rewards, dones, infos = vec_env.step(actions)
        add_transitions(buffer, obs, new_obs, actions, rewards, dones, infos)
        obs = new_obs
    assert dones[0]
    final = infos[0]["terminal_observation"]
    stored = buffer._get_samples(np.array([2]))
    np.testing.assert_array_equal(stored.next_observations["image"][0].numpy(), final["image"])
    assert not np.array_equal(final["vector"], obs["vector"][0])  # the next episode's first is another


@pytest.mark.parametrize("value, message", [
    ("rules", "must be a mapping"),
    ({"teacher": "nobody", "steps": 10}, "is not a teacher; valid: rules"),
    ({"teacher": "rules", "steps": 0}, "steps must be a whole number >= 1"),
    ({"teacher": "rules", "steps": 10, "fraction": 1.0}, "fraction must be a number in [0, 1)"),
    ({"teacher": "rules", "steps": 10, "margin": -1}, "margin must be a number >= 0"),
    ({"teacher": "rules", "steps": 10, "pretrain_steps": 2.5}, "pretrain_steps must be a whole number >= 0"),
    ({"teacher": "rules", "steps": 10, "speed": 3}, "unknown demonstrations key(s) speed"),
])
def test_bad_demonstrations_are_one_line_errors(value, message):
    with pytest.raises(UsageError, match=message.replace("[", r"\[").replace("(", r"\(").replace(")", r"\)")):
        parse_demonstrations(value)


def test_demonstrations_parse_with_defaults():
    assert parse_demonstrations(None) is None
    parsed = parse_demonstrations({"teacher": "rules", "steps": 100})
    assert parsed == Demonstrations("rules", 100)
    assert parsed.learner_kwargs() == {"demo_fraction": 0.25, "margin": 0.8, "margin_weight": 1.0}
