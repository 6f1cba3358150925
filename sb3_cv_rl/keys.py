"""The one check of keyword names that every configurable part of the package shares."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any


def reject_unknown_keys(given: Iterable[str], valid: Iterable[str], what: str, context: str = "",
                        error: type[Exception] = ValueError, also_accepted: Iterable[str] = ()) -> None:
    """Raise ``error`` naming the keys of ``given`` that are not ``valid``, and listing the valid ones.

    :param what: what the keys are, for the message: ``"driving setting"``, ``"--env-kwargs key"``.
    :param context: appended after the unknown keys, e.g. ``" for CartPole-v1"``.
    :param also_accepted: keys that are not valid but not unknown either (handled elsewhere).
    """
    valid = list(valid)
    accepted = set(valid) | set(also_accepted)
    unknown = sorted(key for key in given if key not in accepted)
    if unknown:
        raise error(f"unknown {what}(s) {', '.join(unknown)}{context}; valid keys: {', '.join(valid)}")


def preset_mapping(value: Any, name: str, fields: Iterable[str], error: type[Exception] = ValueError
                   ) -> dict[str, Any] | None:
    """A preset key whose value is None (off) or a mapping of ``fields``: the mapping, checked.

    :raises error: ``value`` is neither, or names a key not among ``fields``.
    """
    if value is None:
        return None
    fields = list(fields)
    if not isinstance(value, dict):
        raise error(f"{name} must be a mapping ({', '.join(fields)}) or null, got {value!r}")
    reject_unknown_keys(value, fields, f"{name} key", "", error=error)
    return value
