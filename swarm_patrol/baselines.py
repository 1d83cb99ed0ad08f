"""Non-learned baselines with the learned policy's interface (docs/design.md section 9).

Every baseline is a callable ``policy(observations, infos) -> actions``, each a dict keyed
by the live agents, like the policies of :func:`swarm_patrol.agents.load_policy`, with a
``reset(seed=None)`` to call at the start of each episode. They read the drones' states
from ``infos[agent]["state"]``.

* :class:`ZigZagPolicy` (the paper's "naive zig-zag patrolling pattern", Fig. 7): a
  lawnmower sweep at a fixed altitude, tilt and zoom whose footprint lies inside k's
  plateau (k = 1). With N drones the area is cut into N strips along y, one per drone.
  Setup: each drone first turns to heading 0 (shortest way), then steps its altitude,
  tilt and zoom to the sweep's values, then flies to the nearest end of its strip's first
  or last lane; only then does it sweep. Setup takes up to about K/2 + 3 (K - 1) steps
  plus the flight (about 60 steps on average at the defaults). With a boundary or no-fly
  zones it flies the shortest route around them between waypoints and skips the
  waypoints it cannot reach. Lanes run along x and are
  chosen so that one sweep observes the centre of every cell of the strip (if the
  footprint can reach it); after a sweep the drone sweeps back the other way.
* :class:`GreedyPolicy`: one-step lookahead on the current map ``M_t``: each drone takes
  the action whose resulting state has the largest CTOR on ``M_t`` (the largest
  immediate reward, eq. 20), ties broken by a seeded generator. Drones decide
  independently (``coordinate=True``: in agent order, each ignores the cells the drones
  before it will observe). It needs the environment, whose ``dynamic_map`` it reads.
* :class:`RandomPolicy`: uniform random actions from a seeded generator.
"""

from __future__ import annotations

import collections
import dataclasses
from collections.abc import Mapping
from typing import Any, Protocol

import numpy as np

from swarm_patrol.config import EnvConfig
from swarm_patrol.core.camera import footprint, polygon_area
from swarm_patrol.core.coverage import cell_centres, footprint_masks, penalty
from swarm_patrol.core.kinematics import (
    N_ACTIONS,
    Action,
    DroneStates,
    Lattice,
    neighbours,
    propose,
)
from swarm_patrol.optimal import polygon_sums

BASELINES = ("zigzag", "greedy", "random")

#: Metres by which a planned footprint must contain a cell centre (far above the tie
#: tolerance, far below a cell), so that a sweep's coverage does not rest on ties.
COVER_MARGIN = 1e-6
#: CTOR values closer than this are ties for the greedy policy.
TIE_EPS = 1e-12


class Policy(Protocol):
    """The interface shared by the learned policy and the baselines."""

    def __call__(
        self, observations: Mapping[str, Any], infos: Mapping[str, Mapping[str, Any]]
    ) -> dict[str, int]: ...


def _drone_states(infos: Mapping[str, Mapping[str, Any]], agents: list[str], env: Any):
    states = np.array([infos[a]["state"] for a in agents], dtype=np.float64)
    return DroneStates.from_array(states, env.lattice, env.episode_config)


class RandomPolicy:
    """Uniformly random actions.

    Args:
        seed: seed of its own generator (or a ``numpy.random.Generator``).
    """

    def __init__(self, seed: int | np.random.Generator | None = None) -> None:
        self.rng = np.random.default_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def __call__(
        self, observations: Mapping[str, Any], infos: Mapping[str, Mapping[str, Any]]
    ) -> dict[str, int]:
        return {a: int(self.rng.integers(N_ACTIONS)) for a in observations}


class GreedyPolicy:
    """One-step lookahead on the current map: the action with the largest immediate reward.

    Args:
        env: the :class:`swarm_patrol.SwarmPatrolEnv` the policy acts in.
        seed: seed of the tie-breaking generator.
        coordinate: drones in agent order ignore the cells that earlier drones' chosen
            footprints observe (off by default: independent greedy drones).
    """

    def __init__(
        self, env: Any, seed: int | np.random.Generator | None = None, *, coordinate: bool = False
    ) -> None:
        self.env = env
        self.rng = np.random.default_rng(seed)
        self.coordinate = coordinate

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def candidate_ctor(self, states: DroneStates, relevance: np.ndarray) -> np.ndarray:
        """``(N, 12)`` CTOR on ``relevance`` of the state each action leads to.

        A blocked action leaves the state unchanged (its reward is 0).
        """
        cfg: EnvConfig = self.env.episode_config
        n = len(states.xy)
        new, _ = neighbours(states, self.env.lattice, cfg)
        corners = footprint(new.as_array(self.env.lattice), cfg.sensor_width, cfg.sensor_height)
        k = penalty(polygon_area(corners), cfg.k_corners)
        rho = polygon_sums(corners, relevance, cfg.width, cfg.height)
        return (k * rho).reshape(n, N_ACTIONS)

    def _pick(self, values: np.ndarray) -> int:
        best = np.flatnonzero(values >= values.max() - TIE_EPS)
        return int(best[self.rng.integers(len(best))]) if len(best) > 1 else int(best[0])

    def __call__(
        self, observations: Mapping[str, Any], infos: Mapping[str, Mapping[str, Any]]
    ) -> dict[str, int]:
        agents = list(observations)
        if not agents:
            return {}
        states = _drone_states(infos, agents, self.env)
        relevance = np.array(self.env.dynamic_map, dtype=np.float64)
        if not self.coordinate or len(agents) == 1:
            values = self.candidate_ctor(states, relevance)
            return {a: self._pick(values[i]) for i, a in enumerate(agents)}
        cfg: EnvConfig = self.env.episode_config
        chosen: dict[str, int] = {}
        for i, agent in enumerate(agents):
            one = DroneStates(states.xy[i : i + 1], states.index[i : i + 1])
            action = self._pick(self.candidate_ctor(one, relevance)[0])
            chosen[agent] = action
            new, _ = propose(one, np.array([action]), self.env.lattice, cfg)
            corners = footprint(new.as_array(self.env.lattice), cfg.sensor_width, cfg.sensor_height)
            seen = footprint_masks(corners, cfg.width, cfg.height, relevance.shape)[0]
            relevance = np.where(seen, 0.0, relevance)
        return chosen


@dataclasses.dataclass(frozen=True)
class SweepCamera:
    """The zig-zag's fixed camera: lattice indices and the footprint it gives.

    ``band`` is the y-range (relative to the drone, at heading 0) that the footprint covers
    at every x of ``reach``, the x-range (relative) it covers at every y of the band.
    """

    z_index: int
    phi_index: int
    f_index: int
    k: float
    area: float
    band: tuple[float, float]
    reach: tuple[float, float]


def sweep_camera(
    config: EnvConfig,
    *,
    z_index: int | None = None,
    phi_index: int | None = None,
    f_index: int | None = None,
) -> SweepCamera:
    """The zig-zag's camera: nadir by default, altitude and zoom chosen in k's plateau.

    Among the lattice (z, f) at the given tilt (default nadir), the pair with k = 1 and the
    widest swath across the heading (then the largest area); if no pair has k = 1, the
    largest k. Fixed indices are kept as given.
    """
    lattice = Lattice.from_config(config)
    size = lattice.size
    phi_i = size - 1 if phi_index is None else phi_index
    zs = range(size) if z_index is None else [z_index]
    fs = range(size) if f_index is None else [f_index]
    best: tuple[tuple[float, float, float], SweepCamera] | None = None
    for zi in zs:
        for fi in fs:
            state = np.array([0.0, 0.0, lattice.z[zi], 0.0, lattice.phi[phi_i], lattice.f[fi]])
            corners = footprint(state, config.sensor_width, config.sensor_height)
            area = float(polygon_area(corners))
            k = float(penalty(area, config.k_corners))
            x, y = corners[:, 0], corners[:, 1]
            # Corners: near-right, far-right, far-left, near-left (at heading 0, right = -y).
            band = (max(y[0], y[1]), min(y[2], y[3]))
            reach = (max(x[0], x[3]), min(x[1], x[2]))
            camera = SweepCamera(zi, phi_i, fi, k, area, band, reach)
            key = (min(k, 1.0), band[1] - band[0], area)
            if best is None or key > best[0]:
                best = (key, camera)
    assert best is not None
    return best[1]


def _cover(centres: np.ndarray, positions: np.ndarray, span: tuple[float, float]) -> list[float]:
    """Few ``positions`` whose spans ``[p + lo, p + hi]`` cover every centre (greedy)."""
    lo, hi = span[0] + COVER_MARGIN, span[1] - COVER_MARGIN
    chosen: list[float] = []
    i = 0
    while i < len(centres):
        u = centres[i]
        fits = positions[(positions + lo <= u) & (positions + hi >= u)]
        if len(fits):
            p = float(fits.max())
        else:  # the footprint cannot reach u: take the nearest position
            p = float(positions[np.argmin(np.abs(positions + (lo + hi) / 2 - u))])
        chosen.append(p)
        j = i + 1
        while j < len(centres) and p + lo <= centres[j] <= p + hi:
            j += 1
        i = j
    return chosen


def _reachable(start: float, step: float, limit: float) -> np.ndarray:
    """Positions start + n step inside [0, limit] (a little tolerance at the edges)."""
    tol = 1e-9 * limit
    low = -int(np.floor((start + tol) / step))
    high = int(np.floor((limit - start + tol) / step))
    return np.clip(start + step * np.arange(low, high + 1), 0.0, limit)


#: The four moves at heading 0 and their steps on the grid of :class:`_Routes`.
_GRID_MOVES = (
    (Action.MOVE_FORWARD, 1, 0),
    (Action.MOVE_BACKWARD, -1, 0),
    (Action.MOVE_LEFT, 0, 1),
    (Action.MOVE_RIGHT, 0, -1),
)


class _Routes:
    """Shortest heading-0 routes around the airspace's refused positions, on the grid of
    positions ``xs x ys`` that a drone reaches from its start (breadth first, one distance
    field per goal)."""

    def __init__(self, xs: np.ndarray, ys: np.ndarray, allowed: np.ndarray) -> None:
        self.xs, self.ys, self.allowed = xs, ys, allowed
        self._fields: dict[tuple[int, int], np.ndarray] = {}

    def _node(self, x: float, y: float) -> tuple[int, int]:
        return int(np.abs(self.xs - x).argmin()), int(np.abs(self.ys - y).argmin())

    def _field(self, goal: tuple[int, int]) -> np.ndarray:
        """Moves from every grid node to ``goal`` (-1: no route)."""
        if goal not in self._fields:
            field = np.full(self.allowed.shape, -1, dtype=np.int64)
            if self.allowed[goal]:
                field[goal] = 0
                queue = collections.deque([goal])
                while queue:
                    i, j = queue.popleft()
                    for _, di, dj in _GRID_MOVES:
                        a, b = i + di, j + dj
                        inside = 0 <= a < field.shape[0] and 0 <= b < field.shape[1]
                        if inside and self.allowed[a, b] and field[a, b] < 0:
                            field[a, b] = field[i, j] + 1
                            queue.append((a, b))
            self._fields[goal] = field
        return self._fields[goal]

    def snap(self, point: tuple[float, float]) -> tuple[float, float] | None:
        """The allowed node nearest ``point`` on its row (its lane), None if the row has none."""
        i, j = self._node(*point)
        free = np.flatnonzero(self.allowed[:, j])
        if not len(free):
            return None
        nearest = int(free[np.abs(free - i).argmin()])
        return float(self.xs[nearest]), float(self.ys[j])

    def step(self, xy: np.ndarray, goal: tuple[float, float]) -> int | None:
        """The move that starts a shortest route from ``xy`` to ``goal``; None at the goal
        or where no route reaches it (the caller moves on to its next waypoint)."""
        here, target = self._node(*xy), self._node(*goal)
        field = self._field(target)
        if here == target or field[here] < 0:
            return None
        for action, di, dj in _GRID_MOVES:
            a, b = here[0] + di, here[1] + dj
            if (
                0 <= a < field.shape[0]
                and 0 <= b < field.shape[1]
                and field[a, b] == field[here] - 1
            ):
                return int(action)
        return None


@dataclasses.dataclass
class _Plan:
    waypoints: list[tuple[float, float]]
    index: int = 0
    sweeps: int = 0
    started: bool = False
    routes: _Routes | None = None  # with an airspace: how to fly around it


class ZigZagPolicy:
    """Lawnmower sweep at a fixed altitude, tilt and zoom; one strip per drone for N > 1.

    Args:
        env: the environment (its episode_config and lattice set the pattern).
        partition: give each drone its own strip (default); False: every drone sweeps
            the whole area.
        z_index, phi_index, f_index: fixed camera lattice indices (default: see
            :func:`sweep_camera`).

    Attributes:
        sweeps: per agent, completed sweeps of its strip.
        setup_steps: per agent, steps taken before the first sweep began.
    """

    def __init__(
        self,
        env: Any,
        *,
        partition: bool = True,
        z_index: int | None = None,
        phi_index: int | None = None,
        f_index: int | None = None,
    ) -> None:
        self.env = env
        self.partition = partition
        self.camera = sweep_camera(
            env.config, z_index=z_index, phi_index=phi_index, f_index=f_index
        )
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self._plans: dict[str, _Plan] = {}
        self._steps: dict[str, int] = {}
        self.setup_steps: dict[str, int] = {}

    @property
    def sweeps(self) -> dict[str, int]:
        return {a: p.sweeps for a, p in self._plans.items()}

    def _plan(self, agent: str, xy: np.ndarray) -> _Plan:
        cfg: EnvConfig = self.env.episode_config
        delta = self.env.lattice.delta
        agents = list(self.env.possible_agents)
        n = len(agents) if self.partition else 1
        strip = agents.index(agent) if self.partition else 0
        xs, ys = cell_centres(cfg.width, cfg.height, cfg.map_shape)
        y0, y1 = strip * cfg.height / n, (strip + 1) * cfg.height / n
        last = strip == n - 1
        rows = ys[(ys >= y0) & ((ys < y1) | last)]
        lanes = _cover(rows, _reachable(float(xy[1]), delta, cfg.height), self.camera.band)
        along = _cover(xs, _reachable(float(xy[0]), delta, cfg.width), self.camera.reach)
        x_lo, x_hi = min(along), max(along)
        options = []
        for order in (lanes, lanes[::-1]):
            for ends in ((x_lo, x_hi), (x_hi, x_lo)):
                points: list[tuple[float, float]] = []
                for i, y in enumerate(order):
                    a, b = ends if i % 2 == 0 else ends[::-1]
                    points += [(a, y), (b, y)]
                options.append(points)
        first = min(options, key=lambda p: abs(p[0][0] - xy[0]) + abs(p[0][1] - xy[1]))
        routes = None
        if cfg.airspace is not None:
            gx = _reachable(float(xy[0]), delta, cfg.width)
            gy = _reachable(float(xy[1]), delta, cfg.height)
            grid = np.stack(np.meshgrid(gx, gy, indexing="ij"), axis=-1)
            routes = _Routes(gx, gy, cfg.airspace.allowed(grid))
            # Each lane's ends move in to its first and last allowed positions.
            snapped = [routes.snap(p) for p in first]
            first = [p for p in snapped if p is not None] or [(float(xy[0]), float(xy[1]))]
        return _Plan(first, routes=routes)

    @staticmethod
    def _towards(plan: _Plan, xy: np.ndarray, goal: tuple[float, float], half: float) -> int | None:
        """The move towards ``goal`` at heading 0, None once there (or, around an
        airspace, where no route reaches it)."""
        if plan.routes is not None:
            return plan.routes.step(xy, goal)
        ex, ey = goal[0] - xy[0], goal[1] - xy[1]
        if abs(ex) > half:  # at heading 0, forward is +x and left is +y
            return int(Action.MOVE_FORWARD if ex > 0 else Action.MOVE_BACKWARD)
        if abs(ey) > half:
            return int(Action.MOVE_LEFT if ey > 0 else Action.MOVE_RIGHT)
        return None

    def _action(self, agent: str, xy: np.ndarray, index: np.ndarray) -> int:
        cam, size = self.camera, self.env.lattice.size
        heading = int(index[1])
        if heading != 0:
            left = (-heading) % size
            return int(Action.ROTATE_LEFT if left <= size - left else Action.ROTATE_RIGHT)
        for axis, target, up, down in (
            (0, cam.z_index, Action.MOVE_UP, Action.MOVE_DOWN),
            (2, cam.phi_index, Action.TILT_DOWN, Action.TILT_UP),
            (3, cam.f_index, Action.ZOOM_IN, Action.ZOOM_OUT),
        ):
            if index[axis] != target:
                return int(up if index[axis] < target else down)
        plan = self._plans[agent]
        half = self.env.lattice.delta / 2
        for _ in range(len(plan.waypoints) + 2):
            move = self._towards(plan, xy, plan.waypoints[plan.index], half)
            if move is not None:
                return move
            if not plan.started:
                plan.started = True
                self.setup_steps[agent] = self._steps[agent]
            plan.index += 1
            if plan.index == len(plan.waypoints):
                plan.sweeps += 1
                plan.waypoints = plan.waypoints[::-1]
                plan.index = 1 if len(plan.waypoints) > 1 else 0
        if plan.routes is not None:  # nothing reachable: hover (turn, then back to heading 0)
            return int(Action.ROTATE_LEFT)
        return int(Action.MOVE_FORWARD)  # a one-point plan: shuttle around it

    def __call__(
        self, observations: Mapping[str, Any], infos: Mapping[str, Mapping[str, Any]]
    ) -> dict[str, int]:
        agents = list(observations)
        if not agents:
            return {}
        states = _drone_states(infos, agents, self.env)
        actions = {}
        for i, agent in enumerate(agents):
            if agent not in self._plans:
                self._plans[agent] = self._plan(agent, states.xy[i])
                self._steps[agent] = 0
            actions[agent] = self._action(agent, states.xy[i], states.index[i])
            self._steps[agent] += 1
        return actions


def make_baseline(name: str, env: Any, seed: int | None = None, **kwargs: Any) -> Any:
    """A baseline by name: ``"zigzag"``, ``"greedy"`` or ``"random"``. With a battery,
    zig-zag and greedy come home to charge (:class:`swarm_patrol.recharge.ReturnToBase`).

    Raises:
        ValueError: unknown name.
    """
    if name in ("zigzag", "greedy"):
        policy = (
            ZigZagPolicy(env, **kwargs) if name == "zigzag" else GreedyPolicy(env, seed, **kwargs)
        )
        if env.config.battery is None:
            return policy
        from swarm_patrol.recharge import ReturnToBase

        return ReturnToBase(policy, env)
    if name == "random":
        return RandomPolicy(seed, **kwargs)
    raise ValueError(f"unknown baseline {name!r}; known: {', '.join(BASELINES)}")
