"""Batteries, charging bases and lost drones (docs/batteries.md).

A drone's battery holds a level in [0, 1], the share of a full charge left. Each step
costs the action's energy: hovering costs ``1 / endurance_steps`` (a full battery hovers
for ``endurance_steps`` steps), a horizontal move ``move_cost`` times that, a climb
``climb_cost`` times that; turning, tilting, zooming, descending and a blocked action
cost what hovering does. A drone that ends a step within ``base_radius`` of a base at the
lowest altitude charges instead: the step costs nothing, the level rises by
``1 / charge_steps`` (at most to 1), and its camera observes no cell. A drone whose level
reaches 0 anywhere else is lost: terminated with a penalty; it never moves or observes
again.

This module is the reference both backends share: :func:`at_base` (the kernels of
:mod:`swarm_patrol.fast.kernels` run the same test in the same order of operations),
:func:`drain` (the level after a step) and :func:`home_distances` (the observation's
home plane).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from swarm_patrol.config import _finite, _integer, _positive, _python_number

#: Actions 0-3 move horizontally; 4 climbs (swarm_patrol.core.kinematics.Action).
_MOVES, _CLIMB = range(4), 4


def _positive_number(name: str, value: Any) -> float:
    """A finite number > 0 (numpy numbers too), as a float."""
    value = _python_number(value)
    _positive(name, value)
    return float(value)


def _count(name: str, value: Any) -> int:
    """An int >= 1 (numpy integers too)."""
    value = _python_number(value)
    _integer(name, value, 1)
    return value


def _bases(value: Any) -> tuple[tuple[float, float], ...]:
    name = "battery.bases"
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence | np.ndarray):
        raise TypeError(f"{name} must be a list of (x, y) positions, got {value!r}")
    if len(value) == 0:
        raise ValueError(f"{name} must hold at least one (x, y) position, got none")
    out = []
    for i, point in enumerate(value):
        if isinstance(point, (str, bytes)) or not isinstance(point, Sequence | np.ndarray):
            raise TypeError(f"{name}[{i}] must be an (x, y) pair, got {point!r}")
        if len(point) != 2:
            raise ValueError(f"{name}[{i}] must be an (x, y) pair, got {point!r}")
        x, y = float(point[0]), float(point[1])
        for v in (x, y):
            _finite(f"{name}[{i}]", v)
        out.append((x, y))
    return tuple(out)


@dataclasses.dataclass(frozen=True)
class Battery:
    """The battery model of :attr:`swarm_patrol.EnvConfig.battery` (docs/batteries.md for
    where the defaults come from: a small quadrotor's 20 minutes of hover at 2 s a step)."""

    bases: tuple[tuple[float, float], ...]
    """Charging bases, (x, y) in metres, each inside the airspace a drone may fly in."""
    endurance_steps: int = 600
    """Steps a full battery hovers for."""
    charge_steps: int = 900
    """Steps at a base that charge an empty battery full."""
    move_cost: float = 1.2
    """Energy of a horizontal move, in steps of hovering."""
    climb_cost: float = 1.5
    """Energy of a climb (MoveUp), in steps of hovering."""
    base_radius: float | None = None
    """Horizontal distance from a base within which a drone at the lowest altitude
    charges, metres; None: sqrt(2) step lengths (the lattice's delta), within which a
    drone flying at a heading that is a multiple of 90 degrees always gets, from any
    start, even to a base in a corner of the area."""
    lost_penalty: float = 1.0
    """Subtracted from a drone's reward, times ``reward_scale``, on the step it is lost."""
    start_charge: tuple[float, float] = (1.0, 1.0)
    """(low, high): each episode's levels are drawn uniformly from it (no draw when equal)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "bases", _bases(self.bases))
        for name in ("endurance_steps", "charge_steps"):
            object.__setattr__(self, name, _count(f"battery.{name}", getattr(self, name)))
        for name in ("move_cost", "climb_cost"):
            value = _positive_number(f"battery.{name}", getattr(self, name))
            object.__setattr__(self, name, value)
        if self.base_radius is not None:
            value = _positive_number("battery.base_radius", self.base_radius)
            object.__setattr__(self, "base_radius", value)
        penalty = _python_number(self.lost_penalty)
        _finite("battery.lost_penalty", penalty)
        if penalty < 0:
            raise ValueError(f"battery.lost_penalty must be a finite number >= 0, got {penalty!r}")
        object.__setattr__(self, "lost_penalty", float(penalty))
        self._check_start_charge()

    def _check_start_charge(self) -> None:
        value = self.start_charge
        if isinstance(value, (str, bytes)) or not isinstance(value, Sequence | np.ndarray):
            raise TypeError(f"battery.start_charge must be (low, high), got {value!r}")
        if len(value) != 2:
            raise ValueError(f"battery.start_charge must be (low, high), got {value!r}")
        low, high = (_positive_number("battery.start_charge", v) for v in value)
        if not low <= high <= 1.0:
            raise ValueError(
                f"battery.start_charge must satisfy 0 < low <= high <= 1, got {value!r}"
            )
        object.__setattr__(self, "start_charge", (low, high))

    @classmethod
    def from_value(cls, value: Any) -> Battery | None:
        """None, a :class:`Battery`, or a mapping of its fields (JSON), validated."""
        if value is None or isinstance(value, Battery):
            return value
        if not isinstance(value, Mapping):
            raise TypeError(f"battery must be None or a mapping of its settings, got {value!r}")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(value) - known)
        if unknown:
            raise TypeError(f"unknown battery setting(s) {unknown}; known: {', '.join(known)}")
        if "bases" not in value:
            raise ValueError("battery.bases is required: at least one (x, y) charging base")
        return cls(**value)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-compatible dict (tuples become lists)."""
        out = dataclasses.asdict(self)
        out["bases"] = [list(b) for b in self.bases]
        out["start_charge"] = list(self.start_charge)
        return out

    def action_costs(self) -> np.ndarray:
        """``(12,)``: each action's share of a full battery, per step."""
        costs = np.ones(12)
        costs[list(_MOVES)] = self.move_cost
        costs[_CLIMB] = self.climb_cost
        return costs / self.endurance_steps

    def radius(self, delta: float) -> float:
        """``base_radius``, or sqrt(2) times the lattice's step length ``delta`` when it
        is None."""
        return math.sqrt(2.0) * delta if self.base_radius is None else self.base_radius

    def start_levels(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``(n,)`` levels of a new episode (drawn from ``rng`` only when low < high)."""
        low, high = self.start_charge
        if low == high:
            return np.full(n, low)
        return rng.uniform(low, high, n)


def check_levels(value: Any, n: int) -> np.ndarray:
    """``options["battery"]``: ``(n,)`` starting levels in (0, 1]."""
    levels = np.asarray(value, dtype=float)
    if levels.shape != (n,):
        raise ValueError(f"options['battery'] must hold {n} levels, got shape {levels.shape}")
    if not (np.isfinite(levels).all() and (levels > 0).all() and (levels <= 1).all()):
        raise ValueError(f"options['battery'] levels must be in (0, 1], got {levels.tolist()}")
    return levels


def at_base(xy: np.ndarray, z_index: np.ndarray, bases: np.ndarray, radius: float) -> np.ndarray:
    """``(...)`` bool: at the lowest altitude and within ``radius`` of a base."""
    dx = xy[..., None, 0] - bases[:, 0]
    dy = xy[..., None, 1] - bases[:, 1]
    near = (dx * dx + dy * dy <= radius * radius).any(axis=-1)
    return near & (z_index == 0)


def drain(
    level: np.ndarray,
    lost: np.ndarray,
    charging: np.ndarray,
    actions: np.ndarray,
    blocked: np.ndarray,
    battery: Battery,
) -> tuple[np.ndarray, np.ndarray]:
    """The levels after a step, and which drones it lost.

    Args:
        level: the levels before the step.
        lost: the drones lost before the step (their level stays 0).
        charging: the drones that end the step charging (at a base, not lost).
        actions: the actions taken; a blocked one costs what hovering does.
        blocked: which actions were blocked.
        battery: the settings.

    Returns:
        ``(level, newly_lost)``, same shapes as ``level``.
    """
    hover = 1.0 / battery.endurance_steps
    cost = np.where(blocked, hover, battery.action_costs()[actions])
    charged = np.minimum(level + 1.0 / battery.charge_steps, 1.0)
    after = np.where(lost, level, np.where(charging, charged, level - cost))
    newly_lost = ~lost & ~charging & (after <= 0.0)
    return np.maximum(after, 0.0), newly_lost


def home_distances(width: float, height: float, shape: tuple[int, int], bases: Any) -> np.ndarray:
    """``(m, n)`` float32, the home plane: each cell centre's distance to the nearest base
    over the area's diagonal, so that a crop of it shows the way home as its downhill
    direction."""
    from swarm_patrol.core.coverage import cell_centres

    xs, ys = cell_centres(width, height, shape)
    bases = np.asarray(bases, dtype=float)
    dx = xs[None, :, None] - bases[:, 0]
    dy = ys[:, None, None] - bases[:, 1]
    nearest = np.sqrt(dx * dx + dy * dy).min(axis=-1)
    return (nearest / math.hypot(width, height)).astype(np.float32)
