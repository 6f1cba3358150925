"""``AuxiliaryDQN``: Double DQN whose features also learn to predict a label that the simulator
gives at training time (an auxiliary task, after Jaderberg et al. 2017, "Reinforcement
Learning with Unsupervised Auxiliary Tasks", and the privileged labels of driving agents such
as Chen et al. 2019, "Learning by Cheating").

A reward that punishes a crash teaches the CNNs what a crash looks like only through the TD
errors of the few transitions before it. A label that says what the scene holds, e.g. whether
the intersection ahead is contested (:class:`~sb3_cv_rl.envs.driving.labels.IntersectionLabel`),
gives the features a gradient on every transition: a linear head on the features extractor's
output predicts the label, and its cross-entropy is added to the TD loss,

    L = Huber(TD) + aux_weight * CE(head(features(s)), label(s)).

The head is not part of the policy: the policy acts without labels, and the saved model is
SB3's ``DQN`` zip (``DQN.load`` reads it). The head is not saved either: a resumed run starts
a fresh one.

Where the label is an action, the one a teacher would take in the observed state
(:class:`~sb3_cv_rl.envs.driving.labels.TeacherAction`), ``aux_loss="large_margin"`` needs no
head: DQfD's large-margin loss (:func:`~sb3_cv_rl.policies.dqfd.large_margin_loss`) pushes the
teacher's action above every other on the Q-values themselves,

    L = Huber(TD) + aux_weight * J_E(Q(s), label(s)),

on every labelled state the learner's own drives visit (the teacher labels them as the learner
drives, as in DAgger, Ross et al. 2011), where DQfD has it on the teacher's drives alone.

With action labels, ``teacher_drives`` also lets the teacher drive a share of the training
episodes, as DAgger's mixture policy does: each episode is the teacher's with a probability
that starts at ``teacher_drives`` and falls linearly to 0 at half the training steps. In the
teacher's episodes every action is the labelled one (the episode's first, whose label is
unknown, is the learner's), and the replay buffer stores what was done. The TD loss then sees
the returns of the teacher's choices, e.g. braking for a contested intersection and surviving
it, which a learner that seldom makes them rarely sees.

``aux_balance=b`` weighs each labelled row of a batch by its label's count in the batch to the
power ``-b`` (scaled to a mean weight of 1): at 0 every row counts alike and the common labels
(driving on) outweigh the rare ones (braking for a contested intersection) in the loss; at 1
every label present counts alike, as a class-balanced loss does.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.utils import LinearSchedule
from torch import nn
from torch.nn import functional as F

from sb3_cv_rl.policies.double_dqn import DoubleDQN
from sb3_cv_rl.policies.dqfd import large_margin_loss
from sb3_cv_rl.policies.replay_buffer import LeanDictReplayBuffer

AUX_LOSSES = ("cross_entropy", "large_margin")


def balanced_weights(labels: th.Tensor, n_classes: int, balance: float) -> th.Tensor:
    """Each row's weight in a loss over ``labels`` (N,): the count of its label among them to the
    power ``-balance``, scaled to a mean of 1. At 0 every weight is 1; at 1 every label present
    has the same total weight, N over the number of labels present."""
    counts = th.bincount(labels, minlength=n_classes).to(th.float32)
    weights = counts[labels] ** -balance
    return weights * (len(labels) / weights.sum())


class AuxiliaryDQN(DoubleDQN):
    """Double DQN (:class:`DoubleDQN`) with an auxiliary classification loss on its features.

    Its replay buffer must keep labels: ``replay_buffer_class=LeanDictReplayBuffer`` with
    ``replay_buffer_kwargs=dict(label_key=KEY)``, on an env whose ``info[KEY]`` is the label
    of the observation returned with it. Rows of unknown label (-1) add no auxiliary loss.

    :param aux_classes: the number of label classes (labels are 0 .. aux_classes - 1); with
        ``aux_loss="large_margin"``, the number of actions.
    :param aux_weight: the auxiliary loss's weight beside the TD loss (in the learner's reward
        units: with ``reward_scale`` the TD loss is of scaled rewards).
    :param aux_loss: ``"cross_entropy"``: a linear head on the features predicts the label;
        ``"large_margin"``: the labels are a teacher's actions, ranked first on the Q-values.
    :param aux_margin: the large margin ``l``, in the Q-values' units (``"large_margin"`` only).
    :param teacher_drives: the probability, at the start, that a training episode is driven by
        the teacher whose actions the labels are; it falls linearly to 0 at half the steps
        (``"large_margin"`` only; default 0: the learner drives every episode).
    :param aux_balance: in [0, 1], how far the auxiliary loss weighs the labels of a batch
        alike rather than its rows alike (:func:`balanced_weights`; default 0: every row alike).
    Every other argument is :class:`DoubleDQN`'s (SB3 ``DQN``'s, ``huber_delta`` and ``advantage_learning``).
    """

    def __init__(self, *args: Any, aux_classes: int = 3, aux_weight: float = 1.0, aux_loss: str = "cross_entropy",
                 aux_margin: float = 0.8, teacher_drives: float = 0.0, aux_balance: float = 0.0,
                 **kwargs: Any) -> None:
        if isinstance(aux_classes, bool) or not isinstance(aux_classes, int) or aux_classes < 2:
            raise ValueError(f"aux_classes={aux_classes!r}: expected an int >= 2")
        for name, value in (("aux_weight", aux_weight), ("aux_margin", aux_margin)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0:
                raise ValueError(f"{name}={value!r}: expected a number >= 0")
        if aux_loss not in AUX_LOSSES:
            raise ValueError(f"aux_loss={aux_loss!r}: expected one of {', '.join(AUX_LOSSES)}")
        if isinstance(teacher_drives, bool) or not isinstance(teacher_drives, (int, float)) \
                or not 0 <= teacher_drives <= 1:
            raise ValueError(f"teacher_drives={teacher_drives!r}: expected a probability from 0 to 1")
        if isinstance(aux_balance, bool) or not isinstance(aux_balance, (int, float)) or not 0 <= aux_balance <= 1:
            raise ValueError(f"aux_balance={aux_balance!r}: expected a number from 0 to 1")
        if teacher_drives and aux_loss != "large_margin":
            raise ValueError("teacher_drives needs labels that are a teacher's actions (aux_loss='large_margin')")
        self.aux_classes, self.aux_weight, self.aux_loss, self.aux_margin = \
            aux_classes, float(aux_weight), aux_loss, float(aux_margin)
        self.teacher_drives, self.aux_balance = float(teacher_drives), float(aux_balance)
        super().__init__(*args, **kwargs)

    def _setup_model(self) -> None:
        buffer_class = self.replay_buffer_class
        if not (isinstance(buffer_class, type) and issubclass(buffer_class, LeanDictReplayBuffer)) \
                or not (self.replay_buffer_kwargs or {}).get("label_key"):
            name = getattr(buffer_class, "__name__", buffer_class)
            raise ValueError("AuxiliaryDQN learns from labelled transitions: use replay_buffer_class="
                             "LeanDictReplayBuffer with replay_buffer_kwargs={'label_key': KEY}, "
                             f"got {name} with {self.replay_buffer_kwargs}")
        n_actions = int(getattr(self.action_space, "n", 0))
        if self.aux_loss == "large_margin" and self.aux_classes != n_actions:
            raise ValueError(f"aux_loss='large_margin' labels are actions: aux_classes={self.aux_classes} "
                             f"must be the env's {n_actions} actions")
        super()._setup_model()
        self.aux_head: nn.Linear | None = None
        self.aux_optimizer: th.optim.Optimizer | None = None
        if self.aux_loss == "cross_entropy":
            self.aux_head = nn.Linear(self.q_net.features_extractor.features_dim, self.aux_classes).to(self.device)
            # the policy's optimiser class and arguments; train() keeps its rate on the schedule
            self.aux_optimizer = self.policy.optimizer_class(  # type: ignore[call-arg]
                self.aux_head.parameters(), lr=self.lr_schedule(1.0), **self.policy.optimizer_kwargs)
        self._confusion = th.zeros((self.aux_classes, self.aux_classes), dtype=th.int64)
        self._teacher_share = LinearSchedule(self.teacher_drives, 0.0, end_fraction=0.5)
        self._drive_rng = np.random.default_rng(self.seed)
        # per env: whether the teacher drives its episode, and the label of its last observation
        self._teacher_driving = np.zeros(0, dtype=bool)
        self._next_labels = np.full(0, -1)  # sized at the first step
        self._steps_driven = np.zeros(2, dtype=np.int64)  # (by the teacher, in all) since the last report

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "aux_head", "aux_optimizer", "_confusion", "_teacher_share",
                "_drive_rng", "_teacher_driving", "_next_labels", "_steps_driven"]

    def _sample_action(self, learning_starts: int, action_noise: Any = None,
                       n_envs: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """The learner's ε-greedy actions, but the teacher's (the labels of the observations) in
        the episodes it drives."""
        actions, buffer_actions = super()._sample_action(learning_starts, action_noise, n_envs)
        if not self.teacher_drives:
            return actions, buffer_actions
        if len(self._next_labels) != n_envs:  # the first step of learning: one entry per env
            self._teacher_driving = self._drive_rng.random(n_envs) < self.teacher_drives
            self._next_labels = np.full(n_envs, -1)
        driven = self._teacher_driving & (self._next_labels >= 0)
        self._steps_driven += (int(driven.sum()), n_envs)
        if driven.any():
            actions = np.where(driven, self._next_labels, actions)
            buffer_actions = np.where(driven, self._next_labels, buffer_actions)
        return actions, buffer_actions

    def _store_transition(self, replay_buffer: Any, buffer_action: np.ndarray, new_obs: Any, reward: np.ndarray,
                          dones: np.ndarray, infos: list[dict[str, Any]]) -> None:
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)
        if not self.teacher_drives:
            return
        key = self.replay_buffer_kwargs["label_key"]
        # a finished episode's next observation is the reset's, whose label is unknown
        self._next_labels = np.array([-1 if done else int(info.get(key, -1)) for info, done in zip(infos, dones)])
        share = self._teacher_share(self._current_progress_remaining)
        restarted = np.asarray(dones, dtype=bool)
        self._teacher_driving[restarted] = self._drive_rng.random(int(restarted.sum())) < share

    def optimizers(self) -> list[th.optim.Optimizer]:
        return [*super().optimizers(), *([] if self.aux_optimizer is None else [self.aux_optimizer])]

    def batch_loss(self, batch_size: int) -> th.Tensor:
        """Huber's loss on the TD errors of a sampled batch, plus ``aux_weight`` times the
        auxiliary loss on its rows of known label (weighted by ``aux_balance``): the head's
        cross-entropy, or the large margin of the labelled actions on the Q-values."""
        batch = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
        features = self.q_net.extract_features(batch.observations, self.q_net.features_extractor)
        q_values = self.q_net.q_net(features)
        loss = self.td_loss(batch, q_values)
        labels = batch.labels  # type: ignore[union-attr]
        known = labels >= 0
        if not bool(known.any()):
            return loss
        if int(labels.max()) >= self.aux_classes:
            raise ValueError(f"a label {int(labels.max())} is out of range for aux_classes={self.aux_classes}")
        labels = labels[known]
        weights = balanced_weights(labels, self.aux_classes, self.aux_balance) if self.aux_balance else None
        if self.aux_head is None:  # the labels are actions
            predicted = q_values[known]
            aux_loss = large_margin_loss(predicted, labels.unsqueeze(1), self.aux_margin, weights)
        else:
            predicted = self.aux_head(features[known])
            aux_loss = F.cross_entropy(predicted, labels, reduction="none")
            aux_loss = aux_loss.mean() if weights is None else (weights * aux_loss).mean()
        with th.no_grad():  # rows: the label, columns: the prediction (the head's or the greedy action)
            pairs = labels * self.aux_classes + predicted.argmax(dim=1)
            self._confusion += th.bincount(pairs, minlength=self.aux_classes ** 2).view(self.aux_classes, -1).cpu()
        return loss + self.aux_weight * aux_loss

    def progress_figures(self) -> dict[str, float]:
        """How well the head (or, for action labels, the greedy action) has predicted the labels
        of its batches since the last call: the accuracy and each class's recall (the share of
        its rows predicted as it; for action labels only the accuracy, the agreement with the
        teacher, and with ``teacher_drives`` the share of the steps the teacher drove), for the
        training's progress line. Resets the counts."""
        confusion, self._confusion = self._confusion, th.zeros_like(self._confusion)
        (by_teacher, steps), self._steps_driven = self._steps_driven, np.zeros_like(self._steps_driven)
        driven: dict[str, float] = {}
        if self.teacher_drives and steps:
            driven["teacher drives"] = float(by_teacher / steps)
        rows = confusion.sum(dim=1)
        if int(rows.sum()) == 0:
            return driven
        accuracy = float(confusion.diag().sum() / rows.sum())
        if self.aux_head is None:
            return {"teacher agreement": accuracy, **driven}
        figures = {"aux accuracy": accuracy}
        for label in th.nonzero(rows).flatten().tolist():
            figures[f"recall {label}"] = float(confusion[label, label] / rows[label])
        return figures
