"""A teacher for the static task: fly to the map's exact optimum, then climb greedily.

Training only. The teacher reads the whole map and its exact optimum
(:func:`swarm_patrol.optimal.exact_optimum` on a coarse lattice, K = 8 by default:
about 6 ms per map), so it is a planner, never a policy to report in place of the
learned one. With ``--teacher optimum`` the training loop (:mod:`swarm_patrol.train`)
takes its action, with a probability, as the behaviour action (a DAgger-style roll-in,
so the replay holds states near good views).

The rule, per drone, on the environment's own lattice:

1. The goal is the optimum state's nearest reachable lattice values (altitude, heading,
   tilt, focal) and its exact ground position. The distance of a state to the goal is
   the ground distance in move steps plus the lattice steps of the other four
   parameters (heading on the circle).
2. If some action brings the drone at least ``min_progress`` steps closer, take the
   one that brings it closest (ties to the lowest action id).
3. Otherwise (at the goal, up to half a step) take the action whose next state has the
   largest CTOR on the map; a blocked action keeps the state, so at a local maximum the
   teacher "stays" when it can.

On 16 validation maps x 4 starts (200 steps) this reaches 0.997 of the K = 8 optimum
(the greedy one-step lookahead: 0.65); ``tests/test_teacher.py`` checks the rule by hand.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from swarm_patrol.checks import check_int, check_number
from swarm_patrol.config import EnvConfig
from swarm_patrol.core.kinematics import N_ACTIONS, DroneStates, Lattice, neighbours
from swarm_patrol.optimal import ctor_of_states, exact_optimum

TEACHERS = ("none", "optimum", "greedy", "return")


def _check_static(config: EnvConfig, name: str) -> None:
    if config.mode != "static":
        raise ValueError(
            f"the {name} teacher needs mode='static' (it labels with the CTOR of a fixed "
            f"map), got mode={config.mode!r}"
        )


def _climb(
    moved: DroneStates,
    rows: np.ndarray,
    maps: np.ndarray,
    copy_of: np.ndarray,
    lattice: Lattice,
    config: EnvConfig,
) -> np.ndarray:
    """For drones ``rows``: the action whose next state (in ``moved``, from
    :func:`~swarm_patrol.core.kinematics.neighbours`) has the largest CTOR on its copy's
    map (ties to the lowest id)."""
    out = np.zeros(len(rows), dtype=np.int64)
    for j, i in enumerate(rows):
        block = slice(i * N_ACTIONS, (i + 1) * N_ACTIONS)
        after = DroneStates(moved.xy[block], moved.index[block]).as_array(lattice)
        out[j] = int(ctor_of_states(after, maps[copy_of[i]], config).argmax())
    return out


class GreedyTeacher:
    """The greedy one-step lookahead as a teacher: the action with the largest next CTOR
    on each copy's map (ties to the lowest id; :class:`swarm_patrol.baselines.GreedyPolicy`
    breaks them at random). What it needs is in the drone's view (the map around it and
    its footprint).

    Args:
        config: the training environment's config.
    """

    def __init__(self, config: EnvConfig) -> None:
        _check_static(config, "greedy")
        self.config = config
        self.lattice = Lattice.from_config(config)
        self._maps: np.ndarray | None = None

    def set_maps(self, relevance_maps: np.ndarray) -> None:
        """Take the copies' maps ``(E, m, n)``."""
        maps = np.asarray(relevance_maps, dtype=np.float64)
        if maps.ndim != 3:
            raise ValueError(f"relevance_maps must have shape (E, m, n), got {maps.shape}")
        self._maps = maps.copy()

    def teach(self, infos: Mapping[str, np.ndarray]) -> np.ndarray:
        """:meth:`actions` of the batched env's infos."""
        return self.actions(infos["state"])

    def actions(self, states: np.ndarray) -> np.ndarray:
        """Teacher actions ``(E, N)`` for float states ``(E, N, 6)`` on the set maps."""
        now, copy_of = _flatten_states(states, self._maps, self.lattice, self.config)
        moved, _ = neighbours(now, self.lattice, self.config)
        rows = np.arange(len(copy_of))
        out = _climb(moved, rows, self._maps, copy_of, self.lattice, self.config)
        return out.reshape(np.shape(states)[:2])


def _flatten_states(
    states: np.ndarray, maps: np.ndarray | None, lattice: Lattice, config: EnvConfig
) -> tuple[DroneStates, np.ndarray]:
    """``(E, N, 6)`` states as E N drones, and the copy of each."""
    if maps is None:
        raise RuntimeError("set_maps() must be called before actions()")
    states = np.asarray(states, dtype=np.float64)
    e = len(maps)
    if states.ndim != 3 or states.shape[0] != e or states.shape[2] != 6:
        raise ValueError(f"states must have shape ({e}, N, 6), got {states.shape}")
    n = states.shape[1]
    return DroneStates.from_array(states.reshape(e * n, 6), lattice, config), np.repeat(
        np.arange(e), n
    )


class OptimumTeacher:
    """Goal-seeking teacher actions for E copies of N drones, each copy on its own map.

    Args:
        config: the training environment's config (its lattice sets the steps).
        goal_lattice: K of the exact optimum the teacher flies to (>= 2).
        min_progress: least distance gain, in steps, that counts as approaching.
    """

    def __init__(self, config: EnvConfig, goal_lattice: int = 8, min_progress: float = 0.25):
        _check_static(config, "optimum")
        check_int("goal_lattice", goal_lattice, 2)
        check_number("min_progress", min_progress, 0, low_open=True)
        self.config = config
        self.lattice = Lattice.from_config(config)
        self.goal_lattice = goal_lattice
        self.min_progress = float(min_progress)
        self._maps: np.ndarray | None = None
        self._goal_xy = np.zeros((0, 2))
        self._goal_index = np.zeros((0, 4), dtype=np.int64)
        self._goal_ctor = np.zeros(0)

    # ------------------------------------------------------------------ goals

    def goal_of(self, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The goal of an optimum ``state`` (x, y, z, psi, phi, f): its ground position
        and the nearest lattice indices of z, psi, phi and f on this lattice."""
        lat, k = self.lattice, self.lattice.size
        x, y, z, psi, phi, f = (float(v) for v in state)
        index = np.array(
            [
                int(np.abs(lat.z - z).argmin()),
                round(psi / (2 * math.pi / k)) % k,
                int(np.abs(lat.phi - phi).argmin()),
                int(np.abs(lat.f - f).argmin()),
            ],
            dtype=np.int64,
        )
        return np.array([x, y]), index

    def set_maps(self, relevance_maps: np.ndarray) -> None:
        """Take the copies' maps ``(E, m, n)`` (normalised) and find each one's goal."""
        maps = np.asarray(relevance_maps, dtype=np.float64)
        if maps.ndim != 3:
            raise ValueError(f"relevance_maps must have shape (E, m, n), got {maps.shape}")
        optima = [
            exact_optimum(m, self.goal_lattice, config=self.config, top=1, threads=1) for m in maps
        ]
        goals = [self.goal_of(o.state) for o in optima]
        self._maps = maps.copy()
        self._goal_xy = np.stack([g[0] for g in goals])
        self._goal_index = np.stack([g[1] for g in goals])
        self._goal_ctor = np.array([float(o.ctor) for o in optima])

    @property
    def goals(self) -> tuple[np.ndarray, np.ndarray]:
        """``(E, 2)`` goal positions and ``(E, 4)`` goal lattice indices."""
        return self._goal_xy.copy(), self._goal_index.copy()

    @property
    def optimum_ctor(self) -> np.ndarray:
        """``(E,)`` each copy's exact optimum CTOR on the K = ``goal_lattice`` lattice (the
        CTOR of the state its goal was rounded from)."""
        return self._goal_ctor.copy()

    # ---------------------------------------------------------------- actions

    def distance(self, states: DroneStates, goal_xy: np.ndarray, goal_index: np.ndarray):
        """Steps from each state to its goal (rows of ``goal_xy`` / ``goal_index``)."""
        k = self.lattice.size
        ground = np.linalg.norm(states.xy - goal_xy, axis=1) / self.lattice.delta
        diff = np.abs(states.index - goal_index)
        diff[:, 1] = np.minimum(diff[:, 1], k - diff[:, 1])
        return ground + diff.sum(axis=1)

    def teach(self, infos: Mapping[str, np.ndarray]) -> np.ndarray:
        """:meth:`actions` of the batched env's infos."""
        return self.actions(infos["state"])

    def actions(self, states: np.ndarray) -> np.ndarray:
        """Teacher actions ``(E, N)`` for float states ``(E, N, 6)`` on the set maps."""
        now, copy_of = _flatten_states(states, self._maps, self.lattice, self.config)
        goal_xy, goal_index = self._goal_xy[copy_of], self._goal_index[copy_of]
        here = self.distance(now, goal_xy, goal_index)
        moved, _ = neighbours(now, self.lattice, self.config)
        after = self.distance(
            moved, np.repeat(goal_xy, N_ACTIONS, 0), np.repeat(goal_index, N_ACTIONS, 0)
        ).reshape(len(copy_of), N_ACTIONS)
        out = after.argmin(axis=1)
        arrived = np.flatnonzero(after.min(axis=1) > here - self.min_progress)
        out[arrived] = _climb(moved, arrived, self._maps, copy_of, self.lattice, self.config)
        return out.reshape(np.shape(states)[:2]).astype(np.int64)


class ReturnTeacher:
    """The baselines' return rule as a teacher for drones with batteries (dynamic mode):
    a drone whose battery holds no more than the way home over ``prob`` plus the margin
    flies home (:func:`swarm_patrol.recharge.homeward`), and one charging stays until
    full; every other drone gets -1, no advice. A drone follows the teacher at a step with
    probability ``prob`` only, so it turns back ``1 / prob`` times as far out. It shows
    the network what charging is, which random actions almost never find (a base is a
    few metres wide, at the lowest altitude).

    Args:
        config: the training environment's config (with a battery).
        prob: the probability that a drone follows the teacher at a step.
    """

    def __init__(self, config: EnvConfig, prob: float = 1.0) -> None:
        if config.battery is None:
            raise ValueError("the return teacher needs a battery (EnvConfig.battery)")
        if not 0.0 < prob <= 1.0:
            raise ValueError(f"the return teacher needs a probability in (0, 1], got {prob!r}")
        self.config, self.prob = config, prob
        self.lattice = Lattice.from_config(config)

    def set_maps(self, relevance_maps: np.ndarray) -> None:
        """Nothing: the rule needs no map."""

    def teach(self, infos: Mapping[str, np.ndarray]) -> np.ndarray:
        """Teacher actions ``(E, N)`` from the batched env's infos, -1 where it has none."""
        from swarm_patrol.recharge import RETURN_MARGIN, homeward, way_home

        states = np.asarray(infos["state"], dtype=float)
        level, charging = infos["battery"], infos["charging"]
        home = homeward(states, self.config, self.lattice, infos.get("action_mask"))
        way = way_home(states, self.config, self.lattice)
        low = level <= way / self.prob + RETURN_MARGIN
        advise = (low | (charging & (level < 1.0))) & ~infos["lost"]
        return np.where(advise, home, -1)
