"""A preset's ``auxiliary``: the training env labels every observation with what its simulator
knows, and DQN's features also learn to predict the label (:class:`~sb3_cv_rl.policies.AuxiliaryDQN`).

The preset entry is a mapping::

    auxiliary:
      label: intersection   # a name of LABELS
      weight: 1.0           # the cross-entropy's weight beside the TD loss

Only the training envs carry the label; evaluations and the saved policy do without it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import gymnasium as gym

from sb3_cv_rl.errors import UsageError
from sb3_cv_rl.keys import preset_mapping

Wrapper = Callable[[gym.Env], gym.Env]


class Label(NamedTuple):
    """A label a training env can give in ``info[key]``: ``load()`` gives the wrapper that adds
    it and the names of its classes (imported when a run asks for them)."""

    key: str
    load: Callable[[], tuple[Wrapper, tuple[str, ...]]]


def _intersection_label() -> tuple[Wrapper, tuple[str, ...]]:
    from sb3_cv_rl.envs.driving.labels import INTERSECTION_CLASSES, IntersectionLabel

    return IntersectionLabel, INTERSECTION_CLASSES


#: The labels a preset may name. ``intersection``: the driving world's next intersection within
#: 40 m, none / free / contested (:mod:`sb3_cv_rl.envs.driving.labels`).
LABELS: dict[str, Label] = {"intersection": Label("intersection", _intersection_label)}


@dataclass(frozen=True)
class Auxiliary:
    """A preset's ``auxiliary`` entry, checked."""

    label: str
    weight: float = 1.0

    def learner_kwargs(self) -> dict[str, Any]:
        """The :class:`~sb3_cv_rl.policies.AuxiliaryDQN` arguments these settings give."""
        return {"aux_classes": len(LABELS[self.label].load()[1]), "aux_weight": self.weight}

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

    :raises UsageError: not a mapping, an unknown key or label, or a weight out of range.
    """
    value = preset_mapping(value, "auxiliary", ("label", "weight"), error=UsageError)
    if value is None:
        return None
    label = value.get("label")
    if label not in LABELS:
        raise UsageError(f"auxiliary.label={label!r} is not a label; valid: {', '.join(LABELS)}")
    weight = value.get("weight", Auxiliary.weight)
    if isinstance(weight, bool) or not isinstance(weight, (int, float)) or not weight >= 0:
        raise UsageError(f"auxiliary.weight must be a number >= 0, got {weight!r}")
    return Auxiliary(label, float(weight))
