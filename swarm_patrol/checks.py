"""Validators of option values, each raising a ValueError that names the option, what it
must be and what it got: the learners', the training run's, the tools' options, and the
env's choices. The env's numeric options (``swarm_patrol.config``) keep Python's convention
of a TypeError for a value of the wrong type.

Only the standard library is imported, so that ``swarm_patrol.agents`` can use it.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable
from typing import Any


def check_int(name: str, value: Any, low: int = 1, high: int | None = None) -> None:
    """Refuse anything but an integer (numpy's too; not a bool) in [low, high]."""
    ok = isinstance(value, numbers.Integral) and not isinstance(value, bool)
    if ok and value >= low and (high is None or value <= high):
        return
    if high is None:
        raise ValueError(f"{name} must be an int >= {low}, got {value!r}")
    raise ValueError(f"{name} must be an int in [{low}, {high}], got {value!r}")


def check_number(
    name: str, value: Any, low: float, high: float = math.inf, low_open: bool = False
) -> None:
    """Refuse anything but a finite number in [low, high] (in (low, high] if low_open)."""
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
    ok = ok and math.isfinite(value) and (value > low if low_open else value >= low)
    if ok and value <= high:
        return
    bracket = "(" if low_open else "["
    raise ValueError(f"{name} must be a number in {bracket}{low}, {high}], got {value!r}")


def check_choice(name: str, value: Any, allowed: Iterable[Any]) -> None:
    """Refuse a value outside ``allowed`` (shown as given: a tuple, a sorted list)."""
    if value not in allowed:
        raise ValueError(f"{name} must be one of {allowed}, got {value!r}")


def check_bools(owner: Any, names: Iterable[str]) -> None:
    """Refuse a non-bool in any of the fields ``names`` of the dataclass ``owner``."""
    for name in names:
        value = getattr(owner, name)
        if not isinstance(value, bool):
            raise ValueError(f"{type(owner).__name__}.{name} must be a bool, got {value!r}")
