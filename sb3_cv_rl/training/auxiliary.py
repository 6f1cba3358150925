"""A preset's ``auxiliary``: the training env labels every observation with what its simulator
knows, and DQN's features also learn to predict the label (:class:`~sb3_cv_rl.policies.AuxiliaryDQN`).

The preset entry is a mapping::

    auxiliary:
      label: intersection   # a name of LABELS
      weight: 1.0           # the auxiliary loss's weight beside the TD loss
      margin: 0.8           # action labels only: the large margin, in the learner's reward units
      teacher_drives: 0.5   # action labels only: the share of the episodes the teacher drives at
                            # the start, falling linearly to 0 at half the steps (default 0)
      balance: 0.5          # 0 to 1: how far each batch's labels weigh alike in the loss rather
                            # than its rows (default 0; 1: class-balanced)

A class label (``intersection``) is predicted by a head on the features (its cross-entropy);
an action label (``rules-action``, ``rules-visible-action``: what that teacher would do in the
observed state) is ranked first on the Q-values by DQfD's large-margin loss. Only the training
envs carry the label; evaluations and the saved policy do without it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any, NamedTuple

import gymnasium as gym

from sb3_cv_rl.errors import UsageError
from sb3_cv_rl.keys import preset_mapping
from sb3_cv_rl.training.demonstrations import TEACHERS, Demonstrations

Wrapper = Callable[[gym.Env], gym.Env]
#: The large margin of an action label where the preset gives none: ``demonstrations``' default.
DEFAULT_MARGIN = Demonstrations.margin


class Label(NamedTuple):
    """A label a training env can give in ``info[key]``: ``load()`` gives the wrapper that adds
    it and the names of its classes (imported when a run asks for them); ``loss`` is the
    :class:`~sb3_cv_rl.policies.AuxiliaryDQN` loss it takes (``"large_margin"``: an action)."""

    key: str
    load: Callable[[], tuple[Wrapper, tuple[str, ...]]]
    loss: str = "cross_entropy"


def _intersection_label() -> tuple[Wrapper, tuple[str, ...]]:
    from sb3_cv_rl.envs.driving.labels import INTERSECTION_CLASSES, IntersectionLabel

    return IntersectionLabel, INTERSECTION_CLASSES


def _teacher_label(teacher: str) -> Callable[[], tuple[Wrapper, tuple[str, ...]]]:
    def load() -> tuple[Wrapper, tuple[str, ...]]:
        from sb3_cv_rl.envs.driving.labels import ACTION_CLASSES, TeacherAction

        def wrap(env: gym.Env) -> gym.Env:
            return TeacherAction(env, TEACHERS[teacher]())

        return wrap, ACTION_CLASSES

    return load


#: The labels a preset may name. ``intersection``: the driving world's next intersection within
#: 40 m, none / free / contested (:mod:`sb3_cv_rl.envs.driving.labels`); ``TEACHER-action`` for
#: each teacher of ``demonstrations`` (``rules``, ``rules-visible``): the action it would take.
LABELS: dict[str, Label] = {
    "intersection": Label("intersection", _intersection_label),
    **{f"{teacher}-action": Label("teacher_action", _teacher_label(teacher), "large_margin")
       for teacher in TEACHERS},
}


@dataclass(frozen=True)
class Auxiliary:
    """A preset's ``auxiliary`` entry, checked."""

    label: str
    weight: float = 1.0
    margin: float | None = None  # action labels only; None: DEFAULT_MARGIN there
    teacher_drives: float | None = None  # action labels only; None: 0, the learner drives every episode
    balance: float | None = None  # None: 0, every row of a batch alike

    def learner_kwargs(self) -> dict[str, Any]:
        """The :class:`~sb3_cv_rl.policies.AuxiliaryDQN` arguments these settings give."""
        label = LABELS[self.label]
        kwargs = {"aux_classes": len(label.load()[1]), "aux_weight": self.weight, "aux_loss": label.loss,
                  "aux_balance": self.balance or 0.0}
        if label.loss == "cross_entropy":
            return kwargs
        return {**kwargs, "aux_margin": DEFAULT_MARGIN if self.margin is None else self.margin,
                "teacher_drives": self.teacher_drives or 0.0}

    def recorded(self) -> dict[str, Any]:
        """The settings as a run's ``config.yaml`` keeps them (a margin, teacher_drives and
        balance only where given)."""
        return {key: value for key, value in asdict(self).items() if value is not None}

    @property
    def info_key(self) -> str:
        return LABELS[self.label].key

    def wrap(self, env: gym.Env) -> gym.Env:
        """``env`` with the label in its ``info``.

        :raises UsageError: the label's wrapper cannot label this env.
        """
        try:
            return LABELS[self.label].load()[0](env)
        except ValueError as error:
            raise UsageError(f"auxiliary.label={self.label!r}: {error}") from None


def parse_auxiliary(value: Any) -> Auxiliary | None:
    """A preset's ``auxiliary`` value: None (or absent) for none, else a mapping.

    :raises UsageError: not a mapping, an unknown key or label, a weight, margin or balance out of
        range, or a margin for a label that is not an action.
    """
    value = preset_mapping(value, "auxiliary", ("label", "weight", "margin", "teacher_drives", "balance"),
                           error=UsageError)
    if value is None:
        return None
    label = value.get("label")
    if label not in LABELS:
        raise UsageError(f"auxiliary.label={label!r} is not a label; valid: {', '.join(LABELS)}")
    weight, margin, drives = value.get("weight", Auxiliary.weight), value.get("margin"), value.get("teacher_drives")
    balance = value.get("balance")
    numbers = {"weight": weight, **{key: number for key, number in
                                    (("margin", margin), ("teacher_drives", drives), ("balance", balance))
                                    if number is not None}}  # absent: the default
    for key, number in numbers.items():
        if isinstance(number, bool) or not isinstance(number, (int, float)) or not number >= 0:
            raise UsageError(f"auxiliary.{key} must be a number >= 0, got {number!r}")
    if drives is not None and drives > 1:
        raise UsageError(f"auxiliary.teacher_drives is a probability from 0 to 1, got {drives!r}")
    if balance is not None and balance > 1:
        raise UsageError(f"auxiliary.balance is a number from 0 to 1, got {balance!r}")
    for key in ("margin", "teacher_drives"):
        if key in numbers and LABELS[label].loss != "large_margin":
            actions = ", ".join(name for name, known in LABELS.items() if known.loss == "large_margin")
            raise UsageError(f"auxiliary.{key} is for action labels ({actions}), not {label!r}")
    return Auxiliary(label, float(weight), None if margin is None else float(margin),
                     None if drives is None else float(drives), None if balance is None else float(balance))
