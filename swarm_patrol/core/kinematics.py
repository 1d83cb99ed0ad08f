"""Drone state, the action lattice and the 12 actions (eq. 14; docs/design.md section 3).

A state is ``s = (x, y, z, psi, phi, f)``. Altitude, yaw, tilt and focal length only ever
take lattice values, so they are kept as integer indices (``z``, ``psi``, ``phi``, ``f``
columns of :attr:`DroneStates.index`); ``(x, y)`` is continuous, since moves along a
heading leave the lattice (docs/design.md section 3). Ranges are enforced exactly at their edges:
an action that would push any parameter out of its range does nothing and reports it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from enum import IntEnum
from typing import Any

import numpy as np

from swarm_patrol.config import EnvConfig


class Action(IntEnum):
    """The 12 actions, in the fixed order of docs/design.md section 3."""

    MOVE_FORWARD = 0
    MOVE_BACKWARD = 1
    MOVE_LEFT = 2
    MOVE_RIGHT = 3
    MOVE_UP = 4
    MOVE_DOWN = 5
    ROTATE_LEFT = 6
    ROTATE_RIGHT = 7
    TILT_DOWN = 8
    TILT_UP = 9
    ZOOM_IN = 10
    ZOOM_OUT = 11


N_ACTIONS = len(Action)
ACTION_NAMES = tuple(a.name for a in Action)

#: Heading offsets of the four moves (eq. 14): forward, backward, left (CCW), right.
MOVE_OFFSETS = (0.0, math.pi, math.pi / 2, -math.pi / 2)

#: Change of the lattice indices (z, psi, phi, f) of each action; moves change none.
INDEX_STEPS = np.zeros((12, 4), dtype=np.int64)
INDEX_STEPS[Action.MOVE_UP, 0], INDEX_STEPS[Action.MOVE_DOWN, 0] = 1, -1
INDEX_STEPS[Action.ROTATE_LEFT, 1], INDEX_STEPS[Action.ROTATE_RIGHT, 1] = 1, -1
INDEX_STEPS[Action.TILT_DOWN, 2], INDEX_STEPS[Action.TILT_UP, 2] = 1, -1  # pi/2 is last
INDEX_STEPS[Action.ZOOM_IN, 3], INDEX_STEPS[Action.ZOOM_OUT, 3] = 1, -1

#: Relative tolerance for (x, y) at the area's edges (a lattice move that lands on the
#: edge up to rounding is allowed and snapped onto it).
EDGE_TOLERANCE = 1e-9


@dataclasses.dataclass(frozen=True)
class Lattice:
    """The K values per parameter that set the step sizes (docs/design.md section 3).

    ``x, y`` in linspace(0, W, K) and linspace(0, H, K); ``z, phi, f`` in linspace over
    their ranges (``phi`` ends at nadir, pi/2); ``psi`` takes ``k 2 pi / K``. The move step
    is ``delta = min(W, H) / (K - 1)``.
    """

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    psi: np.ndarray
    phi: np.ndarray
    f: np.ndarray
    delta: float
    directions: np.ndarray  # (K, 4, 2): unit vectors of the four moves per heading index

    @classmethod
    def from_config(cls, config: EnvConfig) -> Lattice:
        k = config.lattice_size
        psi = np.arange(k) * (2 * math.pi / k)
        angles = psi[:, None] + np.asarray(MOVE_OFFSETS)[None, :]
        directions = np.stack([np.cos(angles), np.sin(angles)], axis=-1)
        # Snap the cardinal directions to exact 0 and +/-1 so that moves along an axis
        # stay exactly on that axis.
        directions[np.abs(directions) < 1e-12] = 0.0
        directions[np.abs(np.abs(directions) - 1.0) < 1e-12] = np.sign(
            directions[np.abs(np.abs(directions) - 1.0) < 1e-12]
        )
        return cls(
            x=np.linspace(0.0, config.width, k),
            y=np.linspace(0.0, config.height, k),
            z=np.linspace(config.z_min, config.z_max, k),
            psi=psi,
            phi=np.linspace(config.phi_min, math.pi / 2, k),
            f=np.linspace(config.f_min, config.f_max, k),
            delta=min(config.width, config.height) / (k - 1),
            directions=directions,
        )

    @property
    def size(self) -> int:
        return len(self.z)


@dataclasses.dataclass
class DroneStates:
    """States of N drones: continuous ``xy (N, 2)`` and lattice ``index (N, 4)``.

    ``index`` columns are the lattice indices of z, psi, phi and f.
    """

    xy: np.ndarray
    index: np.ndarray

    def copy(self) -> DroneStates:
        return DroneStates(self.xy.copy(), self.index.copy())

    def as_array(self, lattice: Lattice) -> np.ndarray:
        """``(N, 6)`` float states ``(x, y, z, psi, phi, f)``."""
        i = self.index
        return np.column_stack(
            [
                self.xy,
                lattice.z[i[:, 0]],
                lattice.psi[i[:, 1]],
                lattice.phi[i[:, 2]],
                lattice.f[i[:, 3]],
            ]
        )

    @classmethod
    def random(
        cls, n: int, lattice: Lattice, rng: np.random.Generator, starts: np.ndarray | None = None
    ) -> DroneStates:
        """Uniform lattice states (docs/design.md section 3); with ``starts`` ``(P, 2)``, the
        (x, y) lattice index pairs allowed (the airspace's), positions drawn from those."""
        k = lattice.size
        cells = rng.integers(0, k, size=(n, 6))
        if starts is not None:
            cells[:, :2] = starts[rng.integers(0, len(starts), size=n)]
        xy = np.column_stack([lattice.x[cells[:, 0]], lattice.y[cells[:, 1]]])
        return cls(xy, cells[:, 2:].astype(np.int64))

    @classmethod
    def from_array(cls, states: np.ndarray, lattice: Lattice, config: EnvConfig) -> DroneStates:
        """Validate float states ``(N, 6)``: (x, y) in the area, the rest on the lattice."""
        states = np.asarray(states, dtype=np.float64)
        if states.ndim != 2 or states.shape[1] != 6:
            raise ValueError(f"states must have shape (n_drones, 6), got {states.shape}")
        if not np.isfinite(states).all():
            raise ValueError("states must be finite")
        x, y = states[:, 0], states[:, 1]
        for name, v, hi in (("x", x, config.width), ("y", y, config.height)):
            if (v < 0).any() or (v > hi).any():
                raise ValueError(f"states: {name} must be in [0, {hi}], got {v.tolist()}")
        if config.airspace is not None:
            refused = config.airspace.refusal(states[:, :2])
            if refused.any():
                i = int(np.flatnonzero(refused)[0])
                where = "outside the boundary" if refused[i] == 1 else "inside a no-fly zone"
                raise ValueError(f"states: drone {i} at {states[i, :2].tolist()} is {where}")
        index = np.empty((len(states), 4), dtype=np.int64)
        psi = np.mod(states[:, 3], 2 * math.pi)
        columns = (
            ("z", states[:, 2], lattice.z),
            ("psi", psi, lattice.psi),
            ("phi", states[:, 4], lattice.phi),
            ("f", states[:, 5], lattice.f),
        )
        for j, (name, values, grid) in enumerate(columns):
            distance = values[:, None] - grid[None, :]
            if name == "psi":  # angular distance, so that 2 pi - 1e-8 is near 0
                distance = np.angle(np.exp(1j * distance))
            distance = np.abs(distance)
            nearest = distance.argmin(axis=1)
            err = distance[np.arange(len(values)), nearest]
            scale = max(1.0, float(np.abs(grid).max()))
            if (err > 1e-6 * scale).any():
                raise ValueError(
                    f"states: {name} must take lattice values {np.round(grid, 6).tolist()}, "
                    f"got {values.tolist()}"
                )
            index[:, j] = nearest
        return cls(states[:, :2].copy(), index)


def propose(
    states: DroneStates, actions: np.ndarray, lattice: Lattice, config: EnvConfig
) -> tuple[DroneStates, np.ndarray]:
    """Apply one action per drone, ignoring other drones.

    Returns:
        The new states and ``blocked (N,)``: True where the action would have left a range
        or the allowed airspace (:mod:`swarm_patrol.core.airspace`); that drone's state is
        unchanged.
    """
    actions = np.asarray(actions, dtype=np.int64)
    new = states.copy()
    blocked = np.zeros(len(actions), dtype=bool)
    k = lattice.size
    move = actions < 4
    if move.any():
        heading = states.index[move, 1]
        step = lattice.delta * lattice.directions[heading, actions[move]]
        xy = states.xy[move] + step
        limits = np.array([config.width, config.height])
        tol = EDGE_TOLERANCE * limits
        outside = ((xy < -tol) | (xy > limits + tol)).any(axis=1)
        xy = np.clip(xy, 0.0, limits)
        if config.airspace is not None:
            outside |= ~config.airspace.allowed(xy)
        rows = np.flatnonzero(move)
        new.xy[rows[~outside]] = xy[~outside]
        blocked[rows[outside]] = True
    index = states.index + INDEX_STEPS[actions]
    index[:, 1] %= k  # yaw wraps modulo 2 pi
    outside = ((index < 0) | (index >= k)).any(axis=1)
    new.index[~outside] = index[~outside]
    blocked |= outside
    return new, blocked


def action_masks(
    xy: np.ndarray, index: np.ndarray, lattice: Lattice, config: EnvConfig
) -> np.ndarray:
    """``(..., 12)`` int8 masks, 1 where an action moves the drone: what :func:`propose`
    does not block, ``xy (..., 2)`` and ``index (..., 4)`` being the drones' states.

    The mask reads the drone's own state only (its position and its altitude, tilt and
    focal-length indices) and the airspace, never the map or the other drones, so
    separation can still block a legal action. Yaw wraps, so rotations are always legal.
    """
    xy = np.asarray(xy, dtype=np.float64)
    index = np.asarray(index, dtype=np.int64)
    k = lattice.size
    out = np.empty((*index.shape[:-1], N_ACTIONS), dtype=np.int8)
    target = xy[..., None, :] + lattice.delta * lattice.directions[index[..., 1]]
    limits = np.array([config.width, config.height])
    tol = EDGE_TOLERANCE * limits
    out[..., :4] = ((target >= -tol) & (target <= limits + tol)).all(axis=-1)
    if config.airspace is not None:
        out[..., :4] &= config.airspace.allowed(np.clip(target, 0.0, limits))
    moved = index[..., None, :] + INDEX_STEPS[4:]
    moved[..., 1] %= k
    out[..., 4:] = ((moved >= 0) & (moved < k)).all(axis=-1)
    return out


#: ``infos["blocked_by"]`` is an index into this: why an action was blocked ("" where it
#: was not). A number, so that libraries that turn infos into tensors (TorchRL) take it.
BLOCKED_BY = ("", "range", "boundary", "no_fly", "separation")


def blocked_by(
    states: DroneStates, actions: np.ndarray, blocked: np.ndarray, lattice: Lattice,
    config: EnvConfig,
) -> list[int]:  # fmt: skip
    """Why each drone's action from ``states`` was blocked, as an index into
    :data:`BLOCKED_BY` (0 where it was not)."""
    reasons = [0] * len(blocked)
    rows = np.flatnonzero(blocked)
    if len(rows) == 0:
        return reasons
    alone = DroneStates(states.xy[rows], states.index[rows])
    moved, out_of_range = propose(alone, np.asarray(actions)[rows], lattice, config.replace(
        boundary=None, no_fly=()
    ))  # fmt: skip
    space = config.airspace
    for j, i in enumerate(rows):
        # Airspace.refusal: 1 outside the boundary, 2 inside a no-fly zone, 0 allowed.
        code = 0 if space is None or out_of_range[j] else int(space.refusal(moved.xy[j]))
        name = "range" if out_of_range[j] else ("separation", "boundary", "no_fly")[code]
        reasons[i] = BLOCKED_BY.index(name)
    return reasons


def neighbours(
    states: DroneStates, lattice: Lattice, config: EnvConfig
) -> tuple[DroneStates, np.ndarray]:
    """Every drone's 12 next states, one per action (drone-major: row ``12 i + a``), and
    their blocked flags, each drone alone (:func:`propose`)."""
    n = len(states.xy)
    candidates = DroneStates(
        np.repeat(states.xy, N_ACTIONS, 0), np.repeat(states.index, N_ACTIONS, 0)
    )
    return propose(candidates, np.tile(np.arange(N_ACTIONS), n), lattice, config)


def positions(states: DroneStates, lattice: Lattice) -> np.ndarray:
    """``(N, 3)`` positions (x, y, z)."""
    return np.column_stack([states.xy, lattice.z[states.index[:, 0]]])


def enforce_separation(
    old: DroneStates, new: DroneStates, blocked: np.ndarray, lattice: Lattice, separation: float
) -> tuple[DroneStates, np.ndarray]:
    """Block the moves that would bring a drone closer than ``separation`` to another.

    Drones are resolved in agent order: drone i's new position is checked against the
    final positions of drones ``< i`` and the current positions of drones ``> i``. If all
    pairs were at least ``separation`` apart before the step, they still are after it.
    """
    if separation <= 0 or len(blocked) < 2:
        return new, blocked
    result = new.copy()
    blocked = blocked.copy()
    current = positions(old, lattice)
    proposed = positions(new, lattice)
    final = current.copy()
    for i in range(len(blocked)):
        if np.array_equal(proposed[i], current[i]):
            continue
        others = np.delete(final, i, axis=0)
        if (np.linalg.norm(others - proposed[i], axis=1) < separation).any():
            result.xy[i] = old.xy[i]
            result.index[i] = old.index[i]
            blocked[i] = True
        else:
            final[i] = proposed[i]
    return result, blocked


def parse_actions(actions: Mapping[str, Any], agents: list[str], live: list[str]) -> np.ndarray:
    """``(len(agents),)`` int64: a PettingZoo actions dict validated, one action for each
    live agent; an agent out of the episode (a lost drone) gets 0, which nothing reads."""
    if not isinstance(actions, Mapping):
        raise TypeError(f"actions must be a dict {{agent: action}}, got {type(actions).__name__}")
    if len(actions) != len(live) or any(a not in actions for a in live):
        missing = [a for a in live if a not in actions]
        extra = [a for a in actions if a not in live]
        raise ValueError(
            f"actions must have one entry per live agent {live}: "
            f"missing {missing}, unexpected {extra}"
        )
    chosen = np.zeros(len(agents), dtype=np.int64)
    for i, agent in enumerate(agents):
        if agent in actions:
            value = actions[agent]
            if type(value) is not int or not 0 <= value < N_ACTIONS:  # else the common case
                value = _check_action(agent, value)
            chosen[i] = value
    return chosen


def _check_action(agent: str, value: Any) -> int:
    if isinstance(value, np.ndarray) and value.shape in ((), (1,)):
        value = value.reshape(())[()]  # a one-element array counts as its element
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise TypeError(
            f"action of {agent} must be an int in [0, {N_ACTIONS}), got "
            f"{type(value).__name__} {value!r}"
        )
    if not 0 <= value < N_ACTIONS:
        raise ValueError(
            f"action of {agent} must be in [0, {N_ACTIONS}) (Discrete({N_ACTIONS})), got {value!r}"
        )
    return int(value)
