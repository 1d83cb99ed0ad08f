"""The baselines' return rule for drones with batteries (docs/batteries.md).

:class:`ReturnToBase` wraps a baseline (greedy or zig-zag; :func:`swarm_patrol.baselines.
make_baseline` wraps them whenever the env has a battery). Each drone flies its
baseline's actions until its battery holds no more than the way home costs plus a
margin; it then flies to the nearest base by the move that brings it closest, descends to
the lowest altitude, charges until full, and hands back to its baseline.

The way home is estimated from above: ``ceil((d - radius) / (delta / sqrt 2))`` moves
(the worst progress of the best of the four moves at any heading is ``delta / sqrt 2``)
at ``move_cost`` each, plus one hover's cost per step down. The rule flies straight: it
does not plan around no-fly zones.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from swarm_patrol.core.kinematics import Action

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

    def _geometry(self, state: np.ndarray) -> tuple[np.ndarray, float, float]:
        """The nearest base, its distance and the charging radius."""
        cfg = self.env.episode_config
        bases = np.array(cfg.battery.bases)
        distance = np.hypot(*(bases - state[:2]).T)
        nearest = int(np.argmin(distance))
        return bases[nearest], float(distance[nearest]), cfg.battery.radius(self.env.lattice.delta)

    def way_home(self, info: Mapping[str, Any]) -> float:
        """Upper estimate of the battery share the way home and down costs."""
        battery, lattice = self.env.episode_config.battery, self.env.lattice
        state = np.asarray(info["state"], dtype=float)
        _, distance, radius = self._geometry(state)
        moves = math.ceil(max(0.0, distance - radius) / (lattice.delta / math.sqrt(2.0)))
        down = int(np.abs(lattice.z - state[2]).argmin())
        return (moves * battery.move_cost + down) / battery.endurance_steps

    def homeward(self, info: Mapping[str, Any]) -> int:
        """The next action home: the allowed move closest to the base, then down (which,
        at the lowest altitude, is blocked: the drone stays and charges)."""
        lattice = self.env.lattice
        state = np.asarray(info["state"], dtype=float)
        base, distance, radius = self._geometry(state)
        if distance <= radius:
            return int(Action.MOVE_DOWN)
        heading = int(np.abs(np.angle(np.exp(1j * (lattice.psi - state[3])))).argmin())
        targets = state[:2] + lattice.delta * lattice.directions[heading]
        left = np.hypot(*(targets - base).T)
        mask = info.get("action_mask")
        if mask is not None:
            left = np.where(np.asarray(mask[:4]) > 0, left, np.inf)
        return int(np.argmin(left))
