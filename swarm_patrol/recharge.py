"""The baselines' return rule for drones with batteries (docs/batteries.md).

:class:`ReturnToBase` wraps a baseline (greedy or zig-zag; :func:`swarm_patrol.baselines.
make_baseline` wraps them whenever the env has a battery). Each drone flies its
baseline's actions until its battery holds no more than the way home costs plus a
margin; it then turns to the nearest heading that is a multiple of 90 degrees, flies to
the nearest base by the move that brings it closest, descends to the lowest altitude,
charges until full, and hands back to its baseline. At such a heading the moves run along
the axes, and a drone gets within the default charging radius (sqrt(2) steps) of any
base, even one on the area's edge or in a corner, where moves beyond the edge are blocked.

The way home is estimated from above: the turns, ``ceil(|dx| / delta) + ceil(|dy| /
delta)`` moves at ``move_cost`` each, and one hover's cost per step down. The rule flies
straight: it does not plan around no-fly zones.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from swarm_patrol.config import EnvConfig
from swarm_patrol.core.kinematics import Action, DroneStates, Lattice

#: Battery left, beyond the estimated way home, at which a drone turns back (a share of
#: a full charge: 18 steps of hovering at the default endurance of 600).
RETURN_MARGIN = 0.03


class ReturnToBase:
    """A baseline whose drones come home to charge.

    Args:
        policy: the baseline (``policy(observations, infos)``, ``reset(seed)``).
        env: the environment (its ``episode_config`` has the battery, and its lattice).
        margin: battery share kept beyond the estimated way home.
    """

    def __init__(self, policy: Any, env: Any, margin: float = RETURN_MARGIN) -> None:
        if env.config.battery is None:
            raise ValueError("ReturnToBase needs an env with a battery (EnvConfig.battery)")
        self.policy, self.env, self.margin = policy, env, margin
        self._homing: set[str] = set()

    def __getattr__(self, name: str) -> Any:  # the baseline's own attributes (sweeps, ...)
        policy = self.__dict__.get("policy")
        if policy is None:
            raise AttributeError(name)
        return getattr(policy, name)

    def reset(self, seed: int | None = None) -> None:
        self.policy.reset(seed)
        self._homing = set()

    def __call__(
        self, observations: Mapping[str, Any], infos: Mapping[str, Mapping[str, Any]]
    ) -> dict[str, int]:
        for agent in observations:
            info = infos[agent]
            if agent in self._homing and info["charging"] and info["battery"] >= 1.0:
                self._homing.discard(agent)
            elif not info["lost"] and info["battery"] <= self.way_home(info) + self.margin:
                self._homing.add(agent)
        out = {a: o for a, o in observations.items() if a not in self._homing}
        chosen = dict(self.policy(out, infos)) if out else {}
        for agent in observations:
            if agent in self._homing:
                chosen[agent] = self.homeward(infos[agent])
        return chosen

    def way_home(self, info: Mapping[str, Any]) -> float:
        """Upper estimate of the battery share the way home and down costs."""
        state = np.asarray(info["state"], dtype=float)[None]
        return float(way_home(state, self.env.episode_config, self.env.lattice)[0])

    def homeward(self, info: Mapping[str, Any]) -> int:
        """The next action home (:func:`homeward`)."""
        state = np.asarray(info["state"], dtype=float)[None]
        mask = info.get("action_mask")
        mask = None if mask is None else np.asarray(mask)[None]
        return int(homeward(state, self.env.episode_config, self.env.lattice, mask)[0])


def _nearest_base(states: np.ndarray, config: EnvConfig) -> tuple[np.ndarray, np.ndarray]:
    """``(bases (..., 2), distances (...))``: each state's nearest base and how far it is."""
    bases = np.array(config.battery.bases)
    offsets = bases - states[..., None, :2]
    distances = np.hypot(offsets[..., 0], offsets[..., 1])
    nearest = np.argmin(distances, axis=-1)
    return bases[nearest], np.take_along_axis(distances, nearest[..., None], -1)[..., 0]


def _indices(states: np.ndarray, config: EnvConfig, lattice: Lattice) -> np.ndarray:
    """``(..., 4)``: the lattice indices (z, psi, phi, f) of float states ``(..., 6)``."""
    flat = DroneStates.from_array(states.reshape(-1, 6), lattice, config).index
    return flat.reshape(*states.shape[:-1], 4)


def _turns(heading: np.ndarray, lattice: Lattice) -> np.ndarray:
    """``(...)`` int: the lattice steps from each heading index to the nearest one that is
    a multiple of 90 degrees (positive: RotateLeft, which raises the heading)."""
    k = lattice.size
    aligned = np.array([i for i in range(k) if (4 * i) % k == 0])
    gaps = (aligned - heading[..., None] + k // 2) % k - k // 2
    return np.take_along_axis(gaps, np.abs(gaps).argmin(-1)[..., None], -1)[..., 0]


def way_home(states: np.ndarray, config: EnvConfig, lattice: Lattice) -> np.ndarray:
    """``(...)``: upper estimates of the battery share that the way home and down costs
    from float states ``(..., 6)`` (the turns, the moves along the axes, the descent)."""
    battery = config.battery
    base, _ = _nearest_base(states, config)
    gap = np.abs(base - states[..., :2])
    moves = np.ceil(gap / lattice.delta).sum(axis=-1)
    index = _indices(states, config, lattice)
    hover = np.abs(_turns(index[..., 1], lattice)) + index[..., 0]  # the turns, the descent
    return (moves * battery.move_cost + hover) / battery.endurance_steps


def homeward(
    states: np.ndarray, config: EnvConfig, lattice: Lattice, action_mask: np.ndarray | None
) -> np.ndarray:
    """``(...)`` int: the next action home from float states ``(..., 6)``: a turn towards
    the nearest heading that is a multiple of 90 degrees, then the allowed move that ends
    closest to the nearest base, and within the charging radius MoveDown (which at the
    lowest altitude is blocked: the drone stays and charges)."""
    base, distance = _nearest_base(states, config)
    heading = _indices(states, config, lattice)[..., 1]
    targets = states[..., None, :2] + lattice.delta * lattice.directions[heading]
    left = np.hypot(*np.moveaxis(targets - base[..., None, :], -1, 0))
    if action_mask is not None:
        left = np.where(np.asarray(action_mask)[..., :4] > 0, left, np.inf)
    action = np.argmin(left, axis=-1)
    turns = _turns(heading, lattice)
    action = np.where(turns > 0, int(Action.ROTATE_LEFT), action)
    action = np.where(turns < 0, int(Action.ROTATE_RIGHT), action)
    near = distance <= config.battery.radius(lattice.delta)
    return np.where(near, int(Action.MOVE_DOWN), action).astype(np.int64)
