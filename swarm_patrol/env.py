"""The swarm patrol environment: a PettingZoo ``ParallelEnv`` over the numpy core.

See :class:`SwarmPatrolEnv` for the environment card (observation, actions, reward,
episode end, arguments).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec

from swarm_patrol.config import EnvConfig
from swarm_patrol.core.airspace import forbidden_cells
from swarm_patrol.core.battery import at_base, drain, home_distances
from swarm_patrol.core.camera import footprint, polygon_area
from swarm_patrol.core.coverage import (
    exclusive_ctor,
    footprint_masks,
    observed_relevance,
    penalty,
)
from swarm_patrol.core.kinematics import (
    N_ACTIONS,
    DroneStates,
    Lattice,
    action_masks,
    blocked_by,
    enforce_separation,
    parse_actions,
    propose,
)
from swarm_patrol.core.observation import (
    camera_values,
    crop_indices,
    crop_offsets,
    gather,
    observation_peak,
    observed_map,
)
from swarm_patrol.core.temporal import coverage_score, coverage_shares, temporal_update
from swarm_patrol.episodes import (
    MapLike,
    episode_config,
    episode_levels,
    episode_map,
    episode_states,
    fixed_map,
    read_only,
)
from swarm_patrol.fast import resolve_backend


class SwarmPatrolEnv(ParallelEnv):
    """N camera drones patrol one relevance map (Piciarelli & Foresti 2019, for N drones).

    ## Description
    Each drone flies over a W x H area and carries a camera it can tilt and zoom. Its
    footprint (the ground the camera sees) collects the relevance of the cells whose
    centres it covers; the constrained total observed relevance (CTOR) weights that sum
    by a penalty k of the footprint's area, so that neither a tiny nor a huge footprint
    pays. In ``"static"`` mode the map is fixed and the task is to reach the best view;
    in ``"dynamic"`` mode observed cells lose relevance and recover slowly (eq. 21), so the
    drones must keep patrolling. All drones act at once and see one shared map.

    ## Observation Space
    Per drone, ``Box(0, 1, (C, 64, 64), float32)``, a crop centred on the drone and rotated
    so that its heading points to row 0: channel 0 the current map ``M_t / max(R)``,
    channel 1 the drone's footprint mask, channel 2 (``observe_others=True``) the union of
    the other drones' footprints; ``observe_base=True`` adds the base map ``R / max(R)``
    (what each cell recovers to) after them; with ``observe_camera=True`` three more
    channels, each constant, hold the altitude, tilt and focal length as lattice fractions
    in [0, 1]; ``observe_battery=True`` (with a battery) the level, constant, and the home
    plane (each cell's distance to the nearest base over the diagonal; 1 beyond the edge);
    ``observe_best=True`` (static mode) a last constant channel with the drone's
    best CTOR so far this episode over ``max(R) x best_scale`` (at most 1).
    Outside the map is 0. The raw state and the scores are in ``infos``.

    ## Action Space
    ``Discrete(12)``: 0 MoveForward, 1 MoveBackward, 2 MoveLeft, 3 MoveRight, 4 MoveUp,
    5 MoveDown, 6 RotateLeft, 7 RotateRight, 8 TiltDown (towards nadir), 9 TiltUp,
    10 ZoomIn, 11 ZoomOut. Steps come from a lattice of K values per parameter. An action
    that would leave a range or enter forbidden airspace (outside ``boundary``, inside a
    ``no_fly`` zone) does nothing (``infos[agent]["blocked"]``);
    ``infos[agent]["action_mask"]`` says beforehand which actions no range blocks.

    ## Rewards
    ``reward_scale x (CTOR(s'; M_t) - CTOR(s; M_t))`` (eq. 20), both on the map in force
    before this step's update. With ``reward="difference"``, only cells no other drone
    observes count; with ``reward="best"`` (static mode), ``reward_scale x max(0, CTOR(s')
    - B)``, the improvement of the drone's best CTOR so far B.

    With ``reward="coverage"`` (dynamic mode), each drone's share of the coverage score's
    drop ``S_t - S_{t+1}`` (:func:`coverage_shares`), times ``reward_scale``.

    ## Starting State
    Uniform random lattice states (or ``options["states"]``); the temporal mask is all 1.

    ## Episode End
    Every drone is truncated after ``max_cycles`` steps (200 static, 1000 dynamic by
    default). With a ``battery`` (docs/batteries.md), a drone whose battery runs out away
    from a base is lost: terminated (``battery.lost_penalty`` off its reward) and out of
    :attr:`agents`; it never moves or observes again. Without one, no drone terminates.

    ## Arguments
    ``relevance_map`` (array, ``.npy`` or image path; None draws a new seeded random map
    at each reset), ``render_mode`` (None, "rgb_array", "human") and every field of
    :class:`swarm_patrol.EnvConfig` as a keyword (or ``config=EnvConfig(...)``).
    ``backend="numba"`` (the default) steps every drone in compiled kernels
    (:mod:`swarm_patrol.fast`); ``backend="numpy"`` runs the numpy reference core. Both
    give the same observations, states, masks and flags, and rewards and scores equal to
    rounding; :attr:`backend` says which one runs (numpy if numba is missing).

    ``reset(seed, options)`` accepts ``options={"relevance_map": ..., "map_seed": int,
    "map_family": str, "states": (N, 6) array, "no_fly": [polygon, ...], "battery": (N,)
    levels}``, each for that episode only; ``no_fly`` zones join ``config.no_fly`` in place of the
    ``random_no_fly`` draw, and :attr:`episode_config` is the config with them.

    ``infos[agent]``: ``state`` (x, y, z, psi, phi, f), ``footprint`` ((4, 2) ground
    corners, m), ``footprint_area`` (m^2), ``k``, ``observed_relevance`` and ``ctor`` of
    the new state on ``M_t``, ``blocked``, ``action_mask`` ((12,) int8, 1 for each action
    that no range blocks from the new state, PettingZoo's convention), ``coverage_score``
    (``sum(M_{t+1}) / sum(R)``); with a battery ``battery`` (the level), ``charging`` and
    ``lost``. :attr:`all_infos` holds every drone's, lost ones too.

    ## Version History
    * v0: first release.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "name": "swarm_patrol_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 10,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        relevance_map: MapLike | None = None,
        render_mode: str | None = None,
        config: EnvConfig | None = None,
        **options: Any,
    ) -> None:
        if config is None:
            config = EnvConfig.from_dict(options)
        elif options:
            config = config.replace(**options)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, "
                f"got {render_mode!r}"
            )
        self._fixed_map: np.ndarray | None = None
        if relevance_map is not None:
            self._fixed_map, config = fixed_map(config, relevance_map)
        self.config = config
        #: The config of the episode under way: ``config`` with the episode's no-fly zones
        #: (``random_no_fly`` or ``options["no_fly"]``) added to its own.
        self.episode_config = config
        #: The last reset's or step's infos of every drone, lost ones included (a step's
        #: ``infos`` hold only the drones that were still flying).
        self.all_infos: dict[str, dict[str, Any]] = {}
        self.render_mode = render_mode
        self.lattice = Lattice.from_config(config)
        self.possible_agents = [f"drone_{i}" for i in range(config.n_drones)]
        self.agents: list[str] = []
        self._agent_index = {a: i for i, a in enumerate(self.possible_agents)}
        size = config.obs_size
        self._observation_space = gymnasium.spaces.Box(
            0.0, 1.0, (config.n_channels, size, size), np.float32
        )
        self._action_space = gymnasium.spaces.Discrete(N_ACTIONS)
        self.state_space = gymnasium.spaces.Box(
            0.0, 1.0, (1 + config.n_drones, *config.map_shape), np.float32
        )
        self._offsets = crop_offsets(size, config.pixel_size)
        self.np_random, self._np_random_seed = seeding.np_random(None)
        self._renderer = None
        self._relevance: np.ndarray | None = None
        self._mask: np.ndarray | None = None
        self._start_backend(config)

    def _start_backend(self, config: EnvConfig) -> None:
        """The backend in use (:attr:`backend`) and what it keeps between steps."""
        #: The backend in use: config.backend, or "numpy" where numba is missing.
        self.backend = resolve_backend(config.backend)
        if config.battery is not None and self.backend == "numpy":  # FastWorld has its own
            self._base_radius = config.battery.radius(self.lattice.delta)
            shape, bases = config.map_shape, config.battery.bases
            self._home = home_distances(config.width, config.height, shape, bases)
        self._world = None
        if self.backend == "numba":
            from swarm_patrol.fast.world import FastWorld

            self._world = FastWorld(config, self.lattice, 1)
            self._actions = np.zeros((1, config.n_drones), dtype=np.int64)

    # Spaces -----------------------------------------------------------------------------

    @functools.cache  # noqa: B019 - one env holds few agents
    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        return self._observation_space

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> gymnasium.spaces.Discrete:
        return self._action_space

    # Read-only views --------------------------------------------------------------------

    @property
    def relevance_map(self) -> np.ndarray:
        """The normalised static map R, shape (m, n), read-only (after ``reset``)."""
        self._require_reset()
        return read_only(self._relevance)

    @property
    def temporal_mask(self) -> np.ndarray:
        """The temporal mask S, shape (m, n), read-only (all 1 in static mode)."""
        self._require_reset()
        return read_only(self._mask)

    @property
    def dynamic_map(self) -> np.ndarray:
        """The current map M_t = R * S, shape (m, n)."""
        self._require_reset()
        return read_only(self._relevance * self._mask)

    @property
    def drone_states(self) -> np.ndarray:
        """(N, 6) float states (x, y, z, psi, phi, f), a copy."""
        self._require_reset()
        return self._state_array.copy()

    def _require_reset(self) -> None:
        if self._relevance is None:
            raise RuntimeError("call reset() before using the environment")

    # Core loop --------------------------------------------------------------------------

    def reset(
        self, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        if seed is not None:
            self.np_random, self._np_random_seed = seeding.np_random(seed)
        # Keys other than relevance_map, map_seed, map_family, states and no_fly are ignored,
        # as Gymnasium and PettingZoo expect of env-specific options.
        options = dict(options or {})
        cfg = self.episode_config = episode_config(self.config, self.np_random, options)
        self._relevance = episode_map(cfg, self._fixed_map, self.np_random, options)
        self._max_relevance = float(self._relevance.max())
        self._obs_peak = observation_peak(self._relevance, cfg.obs_window)
        self._observed_base = None  # the base channel's map: R is constant, so sampled once
        if cfg.base_channel is not None:
            self._observed_base = observed_map(self._relevance, cfg.obs_window, self._obs_peak)
        states = episode_states(cfg, self.lattice, self.np_random, options.get("states"))
        levels = episode_levels(cfg, self.np_random, options.get("battery"))
        self.agents = list(self.possible_agents)
        self.num_steps = 0
        if self._renderer is not None:
            self._renderer.reset(cfg)  # a new episode's trails, S curve and zones
        if self._world is not None:
            observations, infos = self._reset_fast(states, levels)
        else:
            self._mask = np.ones_like(self._relevance)
            self._states = states
            self._level, self._lost = levels, np.zeros(cfg.n_drones, bool)
            self._compute_views()
            rho = observed_relevance(self._masks, self._relevance)
            self._best = self._k * rho  # reward="best", observe_best: the start counts
            blocked = np.zeros(self.episode_config.n_drones, bool)
            observations = self._observations()
            infos = self._infos(rho, self._k * rho, blocked, 1.0)
        self.all_infos = infos
        if self.render_mode == "human":
            self.render()
        return observations, infos

    def step(
        self, actions: Mapping[str, Any]
    ) -> tuple[
        dict[str, np.ndarray],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        if not self.agents:
            raise RuntimeError("the episode is over: call reset() before step()")
        return self._advance(parse_actions(actions, self.possible_agents, self.agents))

    def _advance(self, chosen: np.ndarray) -> tuple[dict, dict, dict, dict, dict]:
        """:meth:`step` with validated actions, one per drone. With every drone lost before
        the time limit, BatchedSwarmPatrol calls it (empty dicts back) to run the map on."""
        before = self._states if self._world is None else self._world.drone_states(0)
        if self._world is not None:
            observations, rewards, infos = self._step_fast(chosen)
        else:
            observations, rewards, infos = self._step_numpy(chosen)
        self._explain_blocked(before, chosen, infos)
        self.num_steps += 1
        truncated = self.num_steps >= self.episode_config.episode_length
        agents = self.agents
        lost = self._battery_state()[2] if self.config.battery is not None else None
        terminations = {a: lost is not None and bool(lost[self._agent_index[a]]) for a in agents}
        truncations = dict.fromkeys(agents, truncated)
        self.all_infos = infos
        infos = {a: infos[a] for a in agents}
        self.agents = [] if truncated else [a for a in agents if not terminations[a]]
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def _step_numpy(
        self, chosen: np.ndarray
    ) -> tuple[dict[str, np.ndarray], dict[str, float], dict[str, dict[str, Any]]]:
        """The reference step on the numpy core."""
        cfg = self.episode_config
        current_map = self._relevance * self._mask  # M_t
        old_mask = self._mask
        old_masks, old_k = self._masks, self._k
        blocked = self._move(chosen)
        self._compute_views()
        rho = observed_relevance(self._masks, current_map)
        ctor = self._k * rho
        gain = self._gain(ctor, current_map, old_masks, old_k)
        self._best = np.maximum(self._best, ctor)
        rewards = cfg.reward_scale * gain
        score = 1.0
        if cfg.mode == "dynamic":
            self._mask = temporal_update(
                self._mask,
                self._masks,
                self._k,
                floor=cfg.mask_floor,
                recovery=cfg.mask_recovery,
                rule=cfg.temporal_update,
            )
            score = coverage_score(self._relevance * self._mask, self._relevance)
            if cfg.reward == "coverage":
                rewards = cfg.reward_scale * coverage_shares(
                    self._relevance, old_mask, self._mask, self._masks
                )
        if cfg.battery is not None:
            self._level, newly_lost = drain(
                self._level, self._lost, self._charging, chosen, blocked, cfg.battery
            )
            rewards = rewards - cfg.reward_scale * cfg.battery.lost_penalty * newly_lost
            self._lost = self._lost | newly_lost
        observations = self._observations()
        infos = self._infos(rho, ctor, blocked, score)
        reward_dict = {a: float(rewards[self._agent_index[a]]) for a in self.agents}
        return observations, reward_dict, infos

    def _move(self, chosen: np.ndarray) -> np.ndarray:
        """Move every drone by its action on the numpy core (a lost drone stays where it
        is; moves that would break the separation are blocked); whether each was blocked."""
        cfg = self.episode_config
        new_states, blocked = propose(self._states, chosen, self.lattice, cfg)
        if cfg.battery is not None and self._lost.any():  # a lost drone never moves again
            lost = self._lost
            new_states.xy[lost], new_states.index[lost] = (
                self._states.xy[lost],
                self._states.index[lost],
            )
            blocked = blocked & ~lost
        self._states, blocked = enforce_separation(
            self._states, new_states, blocked, self.lattice, cfg.min_separation
        )
        return blocked

    def _gain(
        self, ctor: np.ndarray, current_map: np.ndarray, old_masks: np.ndarray, old_k: np.ndarray
    ) -> np.ndarray:
        """Each drone's unscaled static reward for the step: its CTOR's change on M_t (its
        exclusive CTOR's with ``reward="difference"``, its gain over its best with "best")."""
        cfg = self.episode_config
        if cfg.reward == "difference" and cfg.n_drones > 1:
            now = exclusive_ctor(self._masks, self._k, current_map)
            return now - exclusive_ctor(old_masks, old_k, current_map)
        if cfg.reward == "best":
            return np.maximum(ctor - self._best, 0.0)
        return ctor - old_k * observed_relevance(old_masks, current_map)

    # The numba backend --------------------------------------------------------------------

    def _reset_fast(
        self, states: DroneStates, levels: np.ndarray | None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        world = self._world
        world.mask = np.ones_like(world.mask)  # views of the old episode's mask stay as they were
        world.set_airspaces([0], [self.episode_config.airspace])
        obs = world.new_observations()
        levels = None if levels is None else [levels]
        world.load([0], [self._relevance], [states.xy], [states.index], obs, levels)
        self._mask = world.mask[0]
        return self._fast_outputs(obs, world.values[0].tolist())

    def _step_fast(
        self, chosen: np.ndarray
    ) -> tuple[dict[str, np.ndarray], dict[str, float], dict[str, dict[str, Any]]]:
        world = self._world
        self._actions[0] = chosen
        obs = world.new_observations()
        world.step(self._actions, obs, new_mask=True)
        self._mask = world.mask[0]
        values = world.values[0].tolist()
        observations, infos = self._fast_outputs(obs, values)
        rewards = {a: values[self._agent_index[a]][4] for a in self.agents}
        return observations, rewards, infos

    def _fast_outputs(
        self, obs: np.ndarray, values: list[list[float]]
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Observation and info dicts from the world's buffers (fresh arrays every call)."""
        world = self._world
        states = world.states[0].copy()
        corners = world.corners[0].copy()
        self._state_array, self._footprints = states, corners
        scalars = [v[:4] for v in values]
        masks = world.action_mask[0].copy()
        blocked = world.blocked[0].tolist()
        score = float(world.score[0])
        infos = self._agent_infos(states, corners, scalars, blocked, masks, score)
        obs = obs[0]
        return {agent: obs[self._agent_index[agent]] for agent in self.agents}, infos

    # Helpers ----------------------------------------------------------------------------

    def _explain_blocked(
        self, before: DroneStates, chosen: np.ndarray, infos: dict[str, dict[str, Any]]
    ) -> None:
        """``infos[agent]["blocked_by"]`` of the drones whose action was blocked (an index
        into ``swarm_patrol.core.kinematics.BLOCKED_BY``)."""
        blocked = np.array([infos[a]["blocked"] for a in self.possible_agents])
        if blocked.any():
            cfg = self.episode_config
            reasons = blocked_by(before, chosen, blocked, self.lattice, cfg)
            for agent, reason in zip(self.possible_agents, reasons, strict=True):
                infos[agent]["blocked_by"] = reason

    def _compute_views(self) -> None:
        """Footprints, areas, k and cell masks of the current states (numpy backend)."""
        cfg = self.episode_config
        self._state_array = self._states.as_array(self.lattice)
        self._footprints = footprint(self._state_array, cfg.sensor_width, cfg.sensor_height)
        self._areas = polygon_area(self._footprints)
        self._k = penalty(self._areas, cfg.k_corners)
        self._masks = footprint_masks(self._footprints, cfg.width, cfg.height, cfg.map_shape)
        if cfg.battery is not None:  # charging and lost drones observe no cell
            bases = np.array(cfg.battery.bases)
            near = at_base(self._states.xy, self._states.index[:, 0], bases, self._base_radius)
            self._charging = near & ~self._lost
            self._masks[near | self._lost] = False

    def _battery_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(level, charging, lost)``, each ``(N,)``, of either backend (with a battery)."""
        if self._world is None:
            return self._level, self._charging, self._lost
        world = self._world
        return world.level[0], world.charging[0], world.lost[0]

    def _observed_masks(self) -> np.ndarray:
        """``(N, m, n)`` bool: the cells each drone observes now."""
        return self._masks if self._world is None else self._world.masks(0)

    def _observations(self) -> dict[str, np.ndarray]:
        cfg = self.episode_config
        index, inside = crop_indices(
            self._states.xy,
            self._state_array[:, 3],
            self._offsets,
            cfg.width,
            cfg.height,
            cfg.map_shape,
        )
        size = cfg.obs_size
        n = cfg.n_drones
        obs = np.empty((n, cfg.n_channels, size * size), dtype=np.float32)
        window, peak = cfg.obs_window, self._obs_peak
        obs[:, 0] = gather(observed_map(self._relevance * self._mask, window, peak), index, inside)
        obs[:, 1] = gather(self._masks, index, inside)
        if cfg.observe_others:
            others = (self._masks.sum(axis=0)[None] - self._masks) > 0
            obs[:, 2] = gather(others, index, inside)
        if cfg.base_channel is not None:
            obs[:, cfg.base_channel] = gather(self._observed_base, index, inside)
        if cfg.zones_channel is not None:  # 1 beyond the area's edge, where no drone flies
            allowed = 1.0 - forbidden_cells(cfg)
            obs[:, cfg.zones_channel] = 1.0 - gather(allowed, index, inside)
        if cfg.camera_channel is not None:
            c = cfg.camera_channel
            obs[:, c : c + 3] = camera_values(self._states.index, self.lattice.size)[..., None]
        if cfg.best_channel is not None:
            scale = self._max_relevance * cfg.best_scale
            obs[:, cfg.best_channel] = np.minimum(self._best / scale, 1.0)[:, None]
        if cfg.battery_channel is not None:  # the home plane is 1 beyond the area's edge
            obs[:, cfg.battery_channel] = self._level[:, None]
            obs[:, cfg.battery_channel + 1] = np.where(inside, self._home.ravel()[index], 1.0)
        if cfg.battery is not None:
            obs[self._lost] = 0.0  # a lost drone observes nothing
        obs = obs.reshape(n, cfg.n_channels, size, size)
        return {a: obs[self._agent_index[a]] for a in self.agents}

    def _infos(
        self, rho: np.ndarray, ctor: np.ndarray, blocked: np.ndarray, score: float
    ) -> dict[str, dict[str, Any]]:
        """The numpy backend's infos of the current states."""
        masks = action_masks(self._states.xy, self._states.index, self.lattice, self.episode_config)
        scalars = np.stack([self._areas, self._k, rho, ctor], axis=1).tolist()
        return self._agent_infos(
            self._state_array.copy(), self._footprints.copy(), scalars,
            np.asarray(blocked, dtype=bool).tolist(), masks, float(score),
        )  # fmt: skip

    def _agent_infos(
        self,
        states: np.ndarray,
        corners: np.ndarray,
        scalars: list[list[float]],
        blocked: list[bool],
        masks: np.ndarray,
        score: float,
    ) -> dict[str, dict[str, Any]]:
        """``infos[agent]`` of every drone (both backends): row i of ``states``, ``corners``
        and ``masks``, ``scalars[i]`` = (footprint area, k, observed relevance, CTOR)."""
        names = ("footprint_area", "k", "observed_relevance", "ctor")
        self._heads_up = (score, tuple(row[3] for row in scalars))  # what render() shows
        infos = {
            agent: {
                "state": states[i],
                "footprint": corners[i],
                **dict(zip(names, scalars[i], strict=True)),
                "blocked": blocked[i],
                "blocked_by": 0,
                "action_mask": masks[i],
                "coverage_score": score,
            }
            for i, agent in enumerate(self.possible_agents)
        }
        if self.config.battery is not None:
            level, charging, lost = (a.tolist() for a in self._battery_state())
            for i, agent in enumerate(self.possible_agents):
                infos[agent].update(battery=level[i], charging=charging[i], lost=lost[i])
        return infos

    def state(self) -> np.ndarray:
        """Global view for centralised critics: ``(1 + N, m, n)`` float32.

        Channel 0 is ``M_t / max(R)``; channel 1 + i is drone i's footprint mask.
        """
        self._require_reset()
        out = np.empty(self.state_space.shape, dtype=np.float32)
        out[0] = self._relevance * self._mask / self._max_relevance
        out[1:] = self._observed_masks()
        return out

    # Rendering --------------------------------------------------------------------------

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; nothing to draw")
            return None
        self._require_reset()
        from swarm_patrol.render import HeadsUp, Renderer

        if self._renderer is None:
            self._renderer = Renderer(self.episode_config, fps=self.metadata["render_fps"])
        score = self._heads_up[0] if self.episode_config.mode == "dynamic" else None
        frame = self._renderer.frame(
            self._relevance * self._mask / self._max_relevance,
            self._footprints,
            self._state_array,
            HeadsUp(self.num_steps, score, self._heads_up[1]),
        )
        if self.render_mode == "rgb_array":
            return frame
        self._renderer.show(frame)
        return None

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def parallel_env(**kwargs: Any) -> SwarmPatrolEnv:
    """The parallel PettingZoo environment; keywords as :class:`SwarmPatrolEnv`."""
    return SwarmPatrolEnv(**kwargs)


def env(**kwargs: Any):
    """The AEC form of :func:`parallel_env`, through PettingZoo's converter."""
    return parallel_to_aec(parallel_env(**kwargs))
