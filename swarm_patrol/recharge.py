"""The return rule for drones with batteries (docs/batteries.md).

:class:`ReturnRule` decides which drones fly home; :class:`ReturnToBase` wraps a policy
with it (:func:`swarm_patrol.baselines.make_baseline` wraps greedy and zig-zag, and the
suites every checkpoint policy, whenever the env has a battery). Each drone flies its
policy's actions until its battery holds no more than the way home costs plus a margin,
or, in its first flight, until its turn in the relay comes. It then turns to the nearest
heading that is a multiple of 90 degrees, flies to the nearest base by the move that
brings it closest, descends to the lowest altitude, charges until full, and hands back to
its policy. At such a heading the moves run along the axes, and a drone gets within the
default charging radius (sqrt(2) steps) of any base, even one on the area's edge or in a
corner, where moves beyond the edge are blocked.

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


class ReturnRule:
    """Which drones fly home, step by step, for E copies of N drones (arrays).

    A drone flies home when its battery holds no more than :func:`way_home` plus
    ``margin``, and stays until it has charged full. The relay staggers the cycles: drone
    ``i > 0`` of ``N`` also ends its first flight (the one before it first charges) once it
    has spent ``i / N`` of a full charge, so that drones that start together come back in
    turns, a ``1 / N`` of a battery apart, and afterwards each flies until its way home
    calls it back. Flight and charge take about the same time for every drone, so the
    turns last.

    Args:
        config: the environment's config (with a battery).
        lattice: its lattice.
        margin: battery share kept beyond the estimated way home.
    """

    def __init__(self, config: EnvConfig, lattice: Lattice, margin: float = RETURN_MARGIN) -> None:
        if config.battery is None:
            raise ValueError("the return rule needs an env with a battery (EnvConfig.battery)")
        self.config, self.lattice, self.margin = config, lattice, margin
        self.homing: np.ndarray | None = None  # (E, N) bool
        self._first_flight: np.ndarray | None = None  # (E, N) bool: not charged yet
        self._relay_level: np.ndarray | None = None  # (E, N): where the first flight ends

    def reset(self) -> None:
        """Forget the drones: the next :meth:`update` starts new episodes."""
        self.homing = self._first_flight = self._relay_level = None

    def update(self, infos: Mapping[str, Any]) -> np.ndarray:
        """``(E, N)`` bool, the drones flying home now, from batched infos (``state``,
        ``battery``, ``charging``, ``lost``) of the step the actions are chosen at."""
        level = np.asarray(infos["battery"], dtype=float)
        charging, lost = np.asarray(infos["charging"], bool), np.asarray(infos["lost"], bool)
        if self.homing is None:
            n = level.shape[-1]
            spend = np.arange(n) / n
            self.homing = np.zeros(level.shape, bool)
            self._first_flight = np.ones(level.shape, bool)
            self._relay_level = np.where(spend > 0, level - spend, -np.inf)
        self.homing &= ~(charging & (level >= 1.0))
        self._first_flight &= ~charging
        states = np.asarray(infos["state"], dtype=float)
        low = level <= way_home(states, self.config, self.lattice) + self.margin
        relay = self._first_flight & (level <= self._relay_level)
        self.homing |= ~lost & (low | relay)
        return self.homing

    def choose(self, proposed: np.ndarray, infos: Mapping[str, Any]) -> np.ndarray:
        """``proposed`` actions ``(E, N)`` with each homing drone's replaced by
        :func:`homeward` (within the infos' ``action_mask``, where they hold one)."""
        homing = self.update(infos)
        if not homing.any():
            return proposed
        states = np.asarray(infos["state"], dtype=float)
        home = homeward(states, self.config, self.lattice, infos.get("action_mask"))
        return np.where(homing, home, proposed)


class ReturnToBase:
    """A policy whose drones come home to charge (:class:`ReturnRule`).

    Args:
        policy: the policy flown on station (``policy(observations, infos)``; its
            ``reset(seed)``, where it has one): a baseline or a checkpoint policy.
        env: the environment (its ``config`` has the battery; its ``lattice``).
        margin: battery share kept beyond the estimated way home.
    """

    def __init__(self, policy: Any, env: Any, margin: float = RETURN_MARGIN) -> None:
        if env.config.battery is None:
            raise ValueError("ReturnToBase needs an env with a battery (EnvConfig.battery)")
        self.policy, self.env = policy, env
        self.rule = ReturnRule(env.config, env.lattice, margin)

    def __getattr__(self, name: str) -> Any:  # the baseline's own attributes (sweeps, ...)
        policy = self.__dict__.get("policy")
        if policy is None:
            raise AttributeError(name)
        return getattr(policy, name)

    def reset(self, seed: int | None = None) -> None:
        reset = getattr(self.policy, "reset", None)
        if callable(reset):
            reset(seed)
        self.rule.reset()

    def __call__(
        self, observations: Mapping[str, Any], infos: Mapping[str, Mapping[str, Any]]
    ) -> dict[str, int]:
        agents = list(self.env.possible_agents)
        batch = _batched_infos(infos, agents)
        homing = self.rule.update(batch)[0]
        out = {a: o for a, o in observations.items() if not homing[agents.index(a)]}
        chosen = dict(self.policy(out, infos)) if out else {}
        if homing.any():
            mask = batch.get("action_mask")
            home = homeward(batch["state"], self.rule.config, self.rule.lattice, mask)
            for i, agent in enumerate(agents):
                if agent in observations and homing[i]:
                    chosen[agent] = int(home[0, i])
        return chosen

    def way_home(self, info: Mapping[str, Any]) -> float:
        """Upper estimate of the battery share the way home and down costs."""
        state = np.asarray(info["state"], dtype=float)[None]
        return float(way_home(state, self.env.config, self.env.lattice)[0])

    def homeward(self, info: Mapping[str, Any]) -> int:
        """The next action home (:func:`homeward`)."""
        state = np.asarray(info["state"], dtype=float)[None]
        mask = info.get("action_mask")
        mask = None if mask is None else np.asarray(mask)[None]
        return int(homeward(state, self.env.config, self.env.lattice, mask)[0])


def _batched_infos(infos: Mapping[str, Mapping[str, Any]], agents: list[str]) -> dict[str, Any]:
    """One env's per-agent infos as a batch of one copy ``(1, N, ...)``, for
    :class:`ReturnRule`; a drone without infos (lost, out of the env) counts as lost."""
    present = [infos.get(a) for a in agents]
    out = {
        "state": np.array([[np.zeros(6) if i is None else i["state"] for i in present]], float),
        "battery": np.array([[0.0 if i is None else i["battery"] for i in present]]),
        "charging": np.array([[i is not None and bool(i["charging"]) for i in present]]),
        "lost": np.array([[i is None or bool(i["lost"]) for i in present]]),
    }
    masks = [None if i is None else i.get("action_mask") for i in present]
    if all(m is not None for m in masks):
        out["action_mask"] = np.array([masks])
    return out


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
