"""E copies of the patrol world in flat arrays, stepped by the compiled kernels.

:class:`FastWorld` turns an :class:`~swarm_patrol.config.EnvConfig` into the constants the
kernels of :mod:`swarm_patrol.fast.kernels` take, holds every copy's map, temporal mask,
drone states and footprint spans, and steps all drones of all copies in one call. It
knows nothing of agents, seeding or episodes: :class:`swarm_patrol.SwarmPatrolEnv`
(``E = 1``) and :class:`swarm_patrol.vector.BatchedSwarmPatrol` drive it.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from swarm_patrol.config import EnvConfig
from swarm_patrol.core.airspace import Airspace, edge_tolerance
from swarm_patrol.core.battery import home_distances
from swarm_patrol.core.camera import CORNER_SIGNS
from swarm_patrol.core.coverage import TIE_TOLERANCE, cell_centres
from swarm_patrol.core.kinematics import EDGE_TOLERANCE, INDEX_STEPS, DroneStates, Lattice
from swarm_patrol.core.observation import (
    BORDER_NUDGE,
    camera_values,
    crop_offsets,
    observation_peak,
)
from swarm_patrol.fast import kernels as kn
from swarm_patrol.fast.airspace import packed
from swarm_patrol.fast.rewards import coverage_rewards

#: The columns of :attr:`FastWorld.values`.
VALUE_NAMES = ("footprint_area", "k", "observed_relevance", "ctor", "reward")


def _parameters(config: EnvConfig, lattice: Lattice) -> tuple[np.ndarray, np.ndarray]:
    """The kernels' float parameters and flags, each computed as the reference computes it."""
    rows, cols = config.map_shape
    par = np.zeros(kn.N_PAR)
    par[kn.WIDTH], par[kn.HEIGHT] = config.width, config.height
    par[kn.CELL_W], par[kn.CELL_H] = config.width / cols, config.height / rows
    par[kn.TOL] = TIE_TOLERANCE * max(config.width, config.height)
    par[kn.DELTA] = lattice.delta
    par[kn.EDGE_X], par[kn.EDGE_Y] = EDGE_TOLERANCE * np.array([config.width, config.height])
    par[kn.A0 : kn.A3 + 1] = [float(a) for a in config.k_corners]
    par[kn.FLOOR], par[kn.RECOVERY] = config.mask_floor, config.mask_recovery
    par[kn.SEPARATION] = config.min_separation
    par[kn.SCALE_C], par[kn.SCALE_R] = cols / config.width, rows / config.height
    par[kn.NUDGE] = BORDER_NUDGE
    par[kn.REWARD_SCALE] = config.reward_scale
    par[kn.AIR_TOL] = edge_tolerance(config.width, config.height)
    battery = config.battery
    if battery is not None:  # each as the reference computes it
        radius = battery.radius(lattice.delta)
        par[kn.BASE_R2] = radius * radius
        par[kn.HOVER], par[kn.CHARGE] = 1.0 / battery.endurance_steps, 1.0 / battery.charge_steps
    flags = np.zeros(kn.N_FLAGS, dtype=np.int64)
    flags[kn.DYNAMIC] = config.mode == "dynamic"
    flags[kn.PAPER_RULE] = config.temporal_update == "paper"
    flags[kn.DIFFERENCE] = config.reward == "difference"
    flags[kn.OTHERS] = config.observe_others
    flags[kn.BASE] = config.observe_base
    flags[kn.ZONES] = config.observe_zones
    flags[kn.BATTERY] = battery is not None
    flags[kn.BATTERY_OBS] = config.battery_channel or 0
    flags[kn.WINDOW_R], flags[kn.WINDOW_C] = config.obs_window
    return par, flags


class FastWorld:
    """Buffers and constants of ``num_envs`` copies of one configuration.

    After :meth:`load` or :meth:`step`, the per-drone arrays ``states (E, N, 6)``,
    ``corners (E, N, 4, 2)``, ``values (E, N, 5)`` (columns :data:`VALUE_NAMES`: footprint
    area, k, observed relevance and CTOR of the new state on M_t, and the step's reward),
    ``blocked (E, N)``, ``action_mask (E, N, 12)`` and ``score (E,)`` describe the new
    states; the next call overwrites them. With a battery, ``level``, ``charging`` and
    ``lost`` ``(E, N)`` hold each drone's battery (:mod:`swarm_patrol.core.battery`), and
    a lost drone's observation is 0. ``relevance``, ``mask`` and the spans ``lo``, ``hi``
    are the world itself.

    Args:
        config: the configuration every copy shares.
        lattice: its lattice.
        num_envs: E, the number of copies.
        threads: how many threads step the copies (each a contiguous share of them; at
            most E). The kernels release the GIL; waiting threads sleep rather than spin,
            so a busy machine slows a step down but does not stall it.
    """

    def __init__(
        self, config: EnvConfig, lattice: Lattice, num_envs: int, *, threads: int = 1
    ) -> None:
        self.config = config
        self.num_envs = num_envs
        self.par, self.flags = _parameters(config, lattice)
        self._set_constants(config, lattice)
        size = config.obs_size
        self.obs_shape = (num_envs, config.n_drones, config.n_channels, size, size)
        self.camera_channel = config.camera_channel
        self.best_channel = config.best_channel
        self.best_reward = config.reward == "best"
        self.coverage_reward = config.reward == "coverage"
        self.lattice_size = lattice.size
        self._allocate(config, num_envs)
        self._spaces = [config.airspace] * num_envs
        self.set_airspaces(range(num_envs), self._spaces)
        self.threads = max(1, min(int(threads), num_envs))
        bounds = np.linspace(0, num_envs, self.threads + 1).round().astype(int).tolist()
        self._shares = list(itertools.pairwise(bounds))
        self._pool = None
        if self.threads > 1:
            self._pool = ThreadPoolExecutor(self.threads - 1, thread_name_prefix="swarm_patrol")

    def _set_constants(self, config: EnvConfig, lattice: Lattice) -> None:
        """The lattice, camera and crop tables the kernels read, the same for every copy."""
        psi, phi = lattice.psi, lattice.phi
        trig = [np.cos(psi), np.sin(psi), np.cos(phi), np.sin(phi)]
        self.lat = np.ascontiguousarray(np.stack([lattice.z, psi, phi, lattice.f, *trig]))
        self.directions = np.ascontiguousarray(lattice.directions)
        self.steps = np.ascontiguousarray(INDEX_STEPS)
        half = np.array([config.sensor_width, config.sensor_height])[:, None] / 2.0
        self.corner = np.ascontiguousarray(CORNER_SIGNS.T * half)
        self.xs, self.ys = cell_centres(config.width, config.height, config.map_shape)
        size = config.obs_size
        forward, right = crop_offsets(size, config.pixel_size)
        self.fwd = forward.reshape(size, size)[:, 0].copy()
        self.right = right.reshape(size, size)[0, :].copy()

    def _allocate(self, config: EnvConfig, e: int) -> None:
        """Every copy's world and per-drone buffers."""
        rows, cols = config.map_shape
        n = config.n_drones
        #: ``(E, N)``: each drone's best CTOR so far (reward="best", observe_best).
        self.best = np.zeros((e, n))
        self.relevance = np.zeros((e, rows, cols))
        self.mask = np.ones((e, rows, cols))
        self._spare_mask = np.ones((e, rows, cols))  # the temporal update writes here, then swaps
        # Per copy: the flat map of channel 0 (M / max(R) or its window mean), a footprint
        # scratch grid, (with observe_base) the flat R / max(R) (or its window mean), (with
        # observe_battery) the home plane and (with observe_zones, last) the forbidden
        # cells, each with one more cell that the samples outside the map read: 0, or 1 for
        # the home plane and the forbidden cells, since no drone flies beyond the area either.
        home = int(config.observe_battery)
        planes = 2 + int(config.observe_base) + home + int(config.observe_zones)
        self.grids = np.zeros((e, planes, rows * cols + 1), dtype=np.float32)
        if home:
            plane = 2 + int(config.observe_base)
            cells = home_distances(config.width, config.height, (rows, cols), config.battery.bases)
            self.grids[:, plane, :-1] = cells.ravel()
            self.grids[:, plane, -1] = 1.0
        self.max_rel = np.ones(e)
        #: ``(E,)``: what channel 0 divides by (max(R), or the peak of its window mean).
        self.obs_peak = np.ones(e)
        self.sum_rel = np.ones(e)
        self.xy = np.zeros((e, n, 2))
        self.idx = np.zeros((e, n, 4), dtype=np.int64)
        self.lo = np.zeros((e, n, rows), dtype=np.int64)
        self.hi = np.zeros((e, n, rows), dtype=np.int64)
        self.corners = np.zeros((e, n, 4, 2))
        self.states = np.zeros((e, n, 6))
        self.values = np.zeros((e, n, kn.N_VALUES))
        self.blocked = np.zeros((e, n), dtype=bool)
        #: ``(E, N, 12)`` int8: the actions no range blocks from each drone's state.
        self.action_mask = np.ones((e, n, len(INDEX_STEPS)), dtype=np.int8)
        self.score = np.ones(e)
        battery = config.battery
        bases = np.zeros((0, 2)) if battery is None else np.array(battery.bases, dtype=float)
        self.bases = np.ascontiguousarray(bases)
        self.costs = np.ones(12) if battery is None else battery.action_costs()
        #: ``(E, N)``: each drone's battery level in [0, 1] (1 without a battery).
        self.level = np.ones((e, n))
        #: ``(E, N)``: which drones ended the last step charging at a base.
        self.charging = np.zeros((e, n), dtype=bool)
        #: ``(E, N)``: which drones ran out of battery away from a base this episode.
        self.lost = np.zeros((e, n), dtype=bool)

    def set_airspaces(self, copies: Sequence[int], spaces: Sequence[Airspace | None]) -> None:
        """Give ``copies`` these airspaces (their episodes' no-fly zones): the moves and
        masks respect them from the next :meth:`load` or :meth:`step` on, and with
        ``observe_zones`` so does the zones plane."""
        cfg = self.config
        for e, space in zip(copies, spaces, strict=True):
            self._spaces[e] = space
            if cfg.observe_zones:
                cells = (
                    0.0
                    if space is None
                    else space.forbidden_cells(cfg.width, cfg.height, cfg.map_shape)
                )
                self.grids[e, -1, :-1] = np.ravel(cells)
                self.grids[e, -1, -1] = 1.0  # beyond the area's edge: no drone flies there
        self.air = packed(self._spaces)

    def new_observations(self) -> np.ndarray:
        """An uninitialised ``(E, N, C, S, S)`` float32 observation array."""
        return np.empty(self.obs_shape, dtype=np.float32)

    def load(
        self,
        copies: Sequence[int],
        relevance: Sequence[np.ndarray],
        xy: Sequence[np.ndarray],
        index: Sequence[np.ndarray],
        obs: np.ndarray,
        levels: Sequence[np.ndarray] | None = None,
    ) -> None:
        """Start new episodes in ``copies``: their maps, drone positions and lattice indices
        (and, with a battery, their drones' levels; None: full).

        Writes those copies' observations into ``obs`` and their views into the buffers.
        """
        for j, e in enumerate(copies):
            self.lost[e] = False
            self.level[e] = 1.0 if levels is None else levels[j]
        for e, r, p, i in zip(copies, relevance, xy, index, strict=True):
            self.relevance[e] = r
            self.max_rel[e] = float(r.max())
            self.obs_peak[e] = observation_peak(r, self.config.obs_window)
            self.sum_rel[e] = np.sum(r)
            self.xy[e] = p
            self.idx[e] = i
            self.blocked[e] = False
            self.score[e] = 1.0
        kn.load_copies(
            np.asarray(copies, dtype=np.int64), self.par, self.flags, self.lat, self.corner,
            self.xs, self.ys, self.fwd, self.right, self.relevance, self.mask, self.grids,
            self.obs_peak, self.xy, self.idx, self.lo, self.hi, self.corners, self.values,
            self.states, obs, self.bases, self.lost, self.charging, self.level,
        )  # fmt: skip
        copies = np.asarray(copies, dtype=np.int64)
        self.best[copies] = self.values[copies, :, 3]  # the start counts
        kn.action_masks(
            self.par, self.directions, self.steps, self.air, self.xy, self.idx, self.action_mask
        )
        self._camera(obs, copies)
        self._best_plane(obs, copies)

    def _camera(self, obs: np.ndarray, copies: np.ndarray | None = None) -> None:
        """The constant camera channels (``observe_camera``) of ``copies`` (None: all)."""
        if self.camera_channel is None:
            return
        c = self.camera_channel
        index = self.idx if copies is None else self.idx[copies]
        values = camera_values(index, self.lattice_size)[..., None, None]
        if copies is None:
            obs[:, :, c : c + 3] = values
        else:
            obs[copies, :, c : c + 3] = values

    def _best_plane(self, obs: np.ndarray, copies: np.ndarray | None = None) -> None:
        """The constant best-CTOR-so-far channel (``observe_best``) of ``copies`` (None: all)."""
        if self.best_channel is None:
            return
        rows = slice(None) if copies is None else copies
        scale = self.max_rel[rows, None] * self.config.best_scale
        values = np.minimum(self.best[rows] / scale, 1.0)
        obs[rows, :, self.best_channel] = values[..., None, None]

    def step(self, actions: np.ndarray, obs: np.ndarray, *, new_mask: bool = False) -> None:
        """Step every copy with ``actions (E, N)``; the observations go into ``obs``.

        Args:
            actions: valid action ids, int64.
            obs: the ``(E, N, C, S, S)`` float32 output.
            new_mask: write the updated temporal mask into a new array rather than into
                the spare buffer (the one before the last), so that views of earlier
                masks stay as they were.
        """
        lost_before = None if self.config.battery is None else self.lost.copy()
        mask_in = mask_out = self.mask
        if self.flags[kn.DYNAMIC]:
            # Never in place: the update loop vectorises only on distinct arrays, so the
            # mask alternates between two buffers.
            mask_out = np.empty_like(mask_in) if new_mask else self._spare_mask
        args = (
            actions, self.par, self.flags, self.lat, self.directions, self.steps, self.air,
            self.corner,
            self.xs, self.ys, self.fwd, self.right, self.relevance, self.obs_peak,
            self.sum_rel, mask_in, mask_out, self.grids, self.xy, self.idx, self.lo,
            self.hi, self.corners, self.values, self.states, self.blocked, self.score, obs,
            self.action_mask, self.bases, self.lost, self.charging, self.level, self.costs,
        )  # fmt: skip
        if self._pool is None:
            kn.step_copies(0, self.num_envs, *args)
        else:
            others = [self._pool.submit(kn.step_copies, a, b, *args) for a, b in self._shares[1:]]
            kn.step_copies(*self._shares[0], *args)
            for future in others:
                future.result()
        ctor = self.values[..., 3]
        if self.best_reward:
            self.values[..., 4] = self.config.reward_scale * np.maximum(ctor - self.best, 0.0)
        np.maximum(self.best, ctor, out=self.best)
        if self.coverage_reward:
            coverage_rewards(
                self.lo, self.hi, self.relevance, self.sum_rel, mask_in, mask_out,
                self.config.reward_scale, self.values,
            )  # fmt: skip
        self._penalise(lost_before)
        self._camera(obs)
        self._best_plane(obs)
        if self.config.battery is not None and self.lost.any():
            obs[self.lost] = 0.0  # a lost drone observes nothing
        if mask_out is not mask_in:
            self.mask = mask_out
            if not new_mask:
                self._spare_mask = mask_in

    def _penalise(self, lost_before: np.ndarray | None) -> None:
        """Each newly lost drone's penalty; no reward for a drone lost before the step
        (``lost_before`` None: no battery, nothing to do)."""
        if lost_before is None:
            return
        penalty = self.config.reward_scale * self.config.battery.lost_penalty
        reward = self.values[..., 4]
        reward[lost_before] = 0.0  # out of the episode, as SwarmPatrolEnv gives it no reward
        reward -= penalty * (self.lost & ~lost_before)

    def close(self) -> None:
        """Stop the worker threads (if any)."""
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def drone_states(self, copy: int) -> DroneStates:
        """Copy ``copy``'s drone states now (a copy)."""
        return DroneStates(self.xy[copy].copy(), self.idx[copy].copy())

    def masks(self, copy: int) -> np.ndarray:
        """Dense ``(N, m, n)`` observed-cell masks of one copy."""
        return kn.spans_to_masks(self.lo[copy], self.hi[copy], self.relevance.shape[2])
