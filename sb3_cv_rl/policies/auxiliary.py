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
"""

from __future__ import annotations

from typing import Any

import torch as th
from torch import nn
from torch.nn import functional as F

from sb3_cv_rl.policies.double_dqn import DoubleDQN
from sb3_cv_rl.policies.replay_buffer import LeanDictReplayBuffer


class AuxiliaryDQN(DoubleDQN):
    """Double DQN (:class:`DoubleDQN`) with an auxiliary classification loss on its features.

    Its replay buffer must keep labels: ``replay_buffer_class=LeanDictReplayBuffer`` with
    ``replay_buffer_kwargs=dict(label_key=KEY)``, on an env whose ``info[KEY]`` is the label
    of the observation returned with it. Rows of unknown label (-1) add no auxiliary loss.

    :param aux_classes: the number of label classes (labels are 0 .. aux_classes - 1).
    :param aux_weight: the cross-entropy's weight beside the TD loss (in the learner's reward
        units: with ``reward_scale`` the TD loss is of scaled rewards).
    Every other argument is SB3 ``DQN``'s.
    """

    def __init__(self, *args: Any, aux_classes: int = 3, aux_weight: float = 1.0, **kwargs: Any) -> None:
        if isinstance(aux_classes, bool) or not isinstance(aux_classes, int) or aux_classes < 2:
            raise ValueError(f"aux_classes={aux_classes!r}: expected an int >= 2")
        if isinstance(aux_weight, bool) or not isinstance(aux_weight, (int, float)) or not aux_weight >= 0:
            raise ValueError(f"aux_weight={aux_weight!r}: expected a number >= 0")
        self.aux_classes, self.aux_weight = aux_classes, float(aux_weight)
        super().__init__(*args, **kwargs)

    def _setup_model(self) -> None:
        buffer_class = self.replay_buffer_class
        if not (isinstance(buffer_class, type) and issubclass(buffer_class, LeanDictReplayBuffer)) \
                or not (self.replay_buffer_kwargs or {}).get("label_key"):
            name = getattr(buffer_class, "__name__", buffer_class)
            raise ValueError("AuxiliaryDQN learns from labelled transitions: use replay_buffer_class="
                             "LeanDictReplayBuffer with replay_buffer_kwargs={'label_key': KEY}, "
                             f"got {name} with {self.replay_buffer_kwargs}")
        super()._setup_model()
        self.aux_head = nn.Linear(self.q_net.features_extractor.features_dim, self.aux_classes).to(self.device)
        # the policy's optimiser class and arguments; train() keeps its rate on the schedule
        self.aux_optimizer = self.policy.optimizer_class(  # type: ignore[call-arg]
            self.aux_head.parameters(), lr=self.lr_schedule(1.0), **self.policy.optimizer_kwargs)
        self._confusion = th.zeros((self.aux_classes, self.aux_classes), dtype=th.int64)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "aux_head", "aux_optimizer", "_confusion"]

    def optimizers(self) -> list[th.optim.Optimizer]:
        return [*super().optimizers(), self.aux_optimizer]

    def batch_loss(self, batch_size: int) -> th.Tensor:
        """Huber's loss on the TD errors of a sampled batch, plus ``aux_weight`` times the
        head's cross-entropy on its rows of known label."""
        batch = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
        features = self.q_net.extract_features(batch.observations, self.q_net.features_extractor)
        loss = self.td_loss(batch, self.q_net.q_net(features))
        labels = batch.labels  # type: ignore[union-attr]
        known = labels >= 0
        if not bool(known.any()):
            return loss
        if int(labels.max()) >= self.aux_classes:
            raise ValueError(f"a label {int(labels.max())} is out of range for aux_classes={self.aux_classes}")
        logits, labels = self.aux_head(features[known]), labels[known]
        aux_loss = F.cross_entropy(logits, labels)
        with th.no_grad():  # rows: the label, columns: the head's prediction
            pairs = labels * self.aux_classes + logits.argmax(dim=1)
            self._confusion += th.bincount(pairs, minlength=self.aux_classes ** 2).view(self.aux_classes, -1).cpu()
        return loss + self.aux_weight * aux_loss

    def progress_figures(self) -> dict[str, float]:
        """How well the head has predicted the labels of its batches since the last call: the
        accuracy and each class's recall (the share of its rows predicted as it), for the
        training's progress line. Resets the counts."""
        confusion, self._confusion = self._confusion, th.zeros_like(self._confusion)
        rows = confusion.sum(dim=1)
        if int(rows.sum()) == 0:
            return {}
        figures = {"aux accuracy": float(confusion.diag().sum() / rows.sum())}
        for label in th.nonzero(rows).flatten().tolist():
            figures[f"recall {label}"] = float(confusion[label, label] / rows[label])
        return figures
