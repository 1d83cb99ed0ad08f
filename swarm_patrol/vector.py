"""E copies of the patrol env stepping together, for training (docs/design.md section 8).

:class:`BatchedSwarmPatrol` is the PettingZoo-style vector form: arrays with a leading
env axis ``E`` and a drone axis ``N`` instead of dicts keyed by agent. With the
``"numba"`` backend every drone of every copy is stepped in one kernel call (the copies
shared out between threads); with ``"numpy"`` it loops over E reference
:class:`~swarm_patrol.SwarmPatrolEnv` copies, which is what the tests and the benchmark
compare it with. :class:`SwarmPatrolVectorEnv` is the Gymnasium ``VectorEnv`` view of
the single-drone case.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv

from swarm_patrol.checks import check_int
from swarm_patrol.config import EnvConfig
from swarm_patrol.core.kinematics import N_ACTIONS, Lattice
from swarm_patrol.env import SwarmPatrolEnv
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

#: Keys of the batched infos, each an array with leading axes (E, N) (``coverage_score``:
#: (E,)); the same quantities as :class:`SwarmPatrolEnv`'s per-agent infos.
INFO_KEYS = (
    "state",
    "footprint",
    "footprint_area",
    "k",
    "observed_relevance",
    "ctor",
    "blocked",
    "action_mask",
    "coverage_score",
)
#: More keys with a battery, each ``(E, N)``.
BATTERY_KEYS = ("battery", "charging", "lost")


def _per_copy(value: Any, num_envs: int, name: str, per_copy_ndim: int) -> list[Any]:
    """``value`` for every copy: a sequence of E values, or one value shared by all."""
    if value is None:
        return [None] * num_envs
    if isinstance(value, np.ndarray) and value.ndim == per_copy_ndim:
        return [value] * num_envs
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
        return [value] * num_envs
    if len(value) != num_envs:
        raise ValueError(f"{name} must give one value per env copy ({num_envs}), got {len(value)}")
    return list(value)


def _zones_per_copy(value: Any, num_envs: int) -> list[Any]:
    """``options["no_fly"]`` for every copy: None, or E lists of polygons."""
    if value is None:
        return [None] * num_envs
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or len(value) != num_envs:
        raise ValueError(
            f"options['no_fly'] must give one list of polygons per env copy ({num_envs})"
        )
    return list(value)


class BatchedSwarmPatrol:
    """``num_envs`` copies of :class:`~swarm_patrol.SwarmPatrolEnv`, stepped as one.

    ## Arrays
    ``reset`` and ``step`` return observations ``(E, N, C, S, S)`` float32; ``step``
    takes actions ``(E, N)`` (ints in [0, 12)) and returns rewards ``(E, N)`` float64 and
    terminations and truncations ``(E, N)`` bool. Copy ``e`` behaves exactly like a
    ``SwarmPatrolEnv`` of the same options reset with ``seed + e``.

    ## Infos
    A dict of arrays, the per-agent infos of ``SwarmPatrolEnv`` stacked: ``state (E, N, 6)``,
    ``footprint (E, N, 4, 2)``, ``footprint_area``, ``k``, ``observed_relevance``, ``ctor``,
    ``blocked`` ``(E, N)``, ``action_mask (E, N, 12)`` int8 and ``coverage_score (E,)``.

    ## Auto-reset
    A copy whose episode ends (truncation after ``max_cycles`` steps) starts a new one in
    the same ``step`` call, as Gymnasium's ``AutoresetMode.SAME_STEP``: its rewards,
    terminations and truncations are those of the last step, while its observations and
    infos are the new episode's first ones. That step's infos then also hold
    ``final_obs`` (the ``(E, N, C, S, S)`` observations before any reset), ``final_info``
    (the infos before any reset) and ``_final_obs`` (``(E,)`` bool: which copies reset).
    The new episode draws its map and states from the copy's generator, as
    ``SwarmPatrolEnv.reset()`` without a seed does.

    ## Batteries
    With ``battery``, infos also hold ``battery``, ``charging`` and ``lost`` ``(E, N)``.
    A lost drone's row stays terminated until its copy resets, with observation 0 and
    reward 0 after the step that lost it, and it never moves. A copy whose drones are all
    lost runs on (no drone observes; the map recovers) until the time limit, so that every
    episode lasts ``max_cycles`` steps; ``reset_all_lost=True`` resets it instead, as
    :class:`SwarmPatrolVectorEnv` does.

    ## Arguments
    ``num_envs`` (E), ``relevance_map`` and every :class:`~swarm_patrol.EnvConfig` field
    as for ``SwarmPatrolEnv`` (or ``config=``); ``threads`` (``"numba"`` backend) steps the
    copies on that many threads, each a contiguous share (None: one per CPU, at most E;
    the kernels release the GIL, waiting threads sleep; extra threads pay only while the
    cores are free); ``copy=False`` returns one observation buffer that every step
    overwrites (saves an allocation per step).

    ``reset(seed, options)``: ``seed`` an int (copy ``e`` gets ``seed + e``) or a sequence
    of E ints; ``options`` as for ``SwarmPatrolEnv`` (``relevance_map``, ``map_seed``,
    ``map_family``, ``states``), each one value for every copy or a sequence of E values,
    and ``no_fly``, a sequence of E lists of polygons.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "name": "swarm_patrol_batched_v0",
        "autoreset_mode": AutoresetMode.SAME_STEP,
    }

    def __init__(
        self,
        num_envs: int,
        relevance_map: MapLike | None = None,
        config: EnvConfig | None = None,
        *,
        threads: int | None = None,
        copy: bool = True,
        reset_all_lost: bool = False,
        **options: Any,
    ) -> None:
        check_int("num_envs", num_envs)
        if config is None:
            config = EnvConfig.from_dict(options)
        elif options:
            config = config.replace(**options)
        self._fixed_map = None
        if relevance_map is not None:
            self._fixed_map, config = fixed_map(config, relevance_map)
        self.config = config
        self.num_envs = num_envs
        self.n_drones = config.n_drones
        self.possible_agents = [f"drone_{i}" for i in range(config.n_drones)]
        self.lattice = Lattice.from_config(config)
        self._make_spaces()
        self.backend = resolve_backend(config.backend)
        self._copy = copy
        self._reset_all_lost = reset_all_lost
        self._steps = np.zeros(num_envs, dtype=np.int64)
        self._started = False
        if self.backend == "numba":
            self._start_world(threads)
        else:
            self._world = None
            self._envs = [
                SwarmPatrolEnv(self._fixed_map, config=config.replace(backend="numpy"))
                for _ in range(num_envs)
            ]

    def _make_spaces(self) -> None:
        """One drone's observation and action spaces, and those of every copy's drones."""
        config, size = self.config, self.config.obs_size
        self.single_observation_space = gymnasium.spaces.Box(
            0.0, 1.0, (config.n_channels, size, size), np.float32
        )
        self.single_action_space = gymnasium.spaces.Discrete(N_ACTIONS)
        self.observation_space = gymnasium.spaces.Box(
            0.0, 1.0, (self.num_envs, config.n_drones, config.n_channels, size, size), np.float32
        )
        self.action_space = gymnasium.spaces.MultiDiscrete(
            np.full((self.num_envs, config.n_drones), N_ACTIONS)
        )

    def _start_world(self, threads: int | None) -> None:
        """The numba backend: every copy in one world, stepped by ``threads`` threads
        (None: the CPUs this process may run on)."""
        from swarm_patrol.fast.world import FastWorld

        if threads is None:
            if hasattr(os, "sched_getaffinity"):
                threads = len(os.sched_getaffinity(0))
            else:
                threads = os.cpu_count() or 1
        check_int("threads", threads)
        self._world = FastWorld(self.config, self.lattice, self.num_envs, threads=threads)
        self._rngs = [seeding.np_random(None)[0] for _ in range(self.num_envs)]
        self._episode_configs = [self.config] * self.num_envs
        self._obs = self._world.new_observations()

    # Views ------------------------------------------------------------------------------

    @property
    def relevance_maps(self) -> np.ndarray:
        """``(E, m, n)`` the copies' normalised maps R, read-only (auto-resets change it)."""
        self._require_reset()
        if self._world is not None:
            return read_only(self._world.relevance)
        return read_only(np.stack([env.relevance_map for env in self._envs]))

    @property
    def temporal_masks(self) -> np.ndarray:
        """``(E, m, n)`` the copies' temporal masks S, read-only, valid until the next step."""
        self._require_reset()
        if self._world is not None:
            return read_only(self._world.mask)
        return read_only(np.stack([env.temporal_mask for env in self._envs]))

    @property
    def episode_configs(self) -> list[EnvConfig]:
        """Each copy's :attr:`SwarmPatrolEnv.episode_config`: ``config`` with the zones of
        the episode under way (auto-resets change it)."""
        self._require_reset()
        if self._world is not None:
            return list(self._episode_configs)
        return [env.episode_config for env in self._envs]

    @property
    def drone_states(self) -> np.ndarray:
        """``(E, N, 6)`` states (x, y, z, psi, phi, f), a copy."""
        self._require_reset()
        if self._world is not None:
            return self._world.states.copy()
        return np.stack([env.drone_states for env in self._envs])

    def _require_reset(self) -> None:
        if not self._started:
            raise RuntimeError("call reset() before using the environment")

    # Core loop --------------------------------------------------------------------------

    def reset(
        self, seed: int | Sequence[int] | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Start a new episode in every copy; returns ``(observations, infos)``."""
        e = self.num_envs
        if seed is None:
            seeds = [None] * e
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(e)]
        else:
            seeds = _per_copy(seed, e, "seed", -1)
        options = dict(options or {})
        per_copy = [
            {
                "relevance_map": m,
                "map_seed": s,
                "map_family": f,
                "states": st,
                "no_fly": z,
                "battery": b,
            }
            for m, s, f, st, z, b in zip(
                _per_copy(options.get("relevance_map"), e, "options['relevance_map']", 2),
                _per_copy(options.get("map_seed"), e, "options['map_seed']", -1),
                _per_copy(options.get("map_family"), e, "options['map_family']", -1),
                _per_copy(options.get("states"), e, "options['states']", 2),
                _zones_per_copy(options.get("no_fly"), e),
                _per_copy(options.get("battery"), e, "options['battery']", 1),
                strict=True,
            )
        ]
        self._steps[:] = 0
        self._started = True
        if self._world is None:
            results = [
                env.reset(seed=s, options=o)
                for env, s, o in zip(self._envs, seeds, per_copy, strict=True)
            ]
            return self._stack_obs([r[0] for r in results]), self._stack_infos(
                [r[1] for r in results]
            )
        for i, s in enumerate(seeds):
            if s is not None:
                self._rngs[i] = seeding.np_random(s)[0]
        obs = self._world.new_observations() if self._copy else self._obs
        self._load(list(range(e)), per_copy, obs)
        return obs, self._infos()

    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One step of every copy; ``actions (E, N)`` ints in [0, 12).

        Returns ``(observations, rewards, terminations, truncations, infos)``, with the
        auto-reset described in the class docstring.
        """
        self._require_reset()
        actions = self._check_actions(actions)
        if self._world is None:
            return self._step_reference(actions)
        world = self._world
        obs = world.new_observations() if self._copy else self._obs
        world.step(actions, obs)
        rewards = world.values[..., 4].copy()
        self._steps += 1
        timed_out = self._steps >= self.config.episode_length
        truncations = np.repeat(timed_out[:, None], self.n_drones, axis=1)
        terminations = world.lost.copy()
        ended = timed_out | (self._reset_all_lost & terminations.all(axis=1))
        infos = self._infos()
        if ended.any():
            copies = np.flatnonzero(ended).tolist()
            final = {"final_obs": obs.copy(), "final_info": infos, "_final_obs": ended}
            self._load(copies, [{}] * len(copies), obs)
            self._steps[ended] = 0
            infos = {**self._infos(), **final}
        return obs, rewards, terminations, truncations, infos

    def close(self) -> None:
        """Release the copies and the worker threads."""
        if self._world is None:
            for env in self._envs:
                env.close()
        else:
            self._world.close()

    # Helpers ----------------------------------------------------------------------------

    def _check_actions(self, actions: Any) -> np.ndarray:
        array = np.asarray(actions)
        shape = (self.num_envs, self.n_drones)
        if array.shape != shape:
            if self.n_drones == 1 and array.shape == (self.num_envs,):
                array = array[:, None]
            else:
                raise ValueError(f"actions must have shape {shape} (E, N), got {array.shape}")
        if array.dtype == bool or not np.issubdtype(array.dtype, np.integer):
            raise TypeError(f"actions must be integers in [0, {N_ACTIONS}), got {array.dtype}")
        if array.size and (array.min() < 0 or array.max() >= N_ACTIONS):
            raise ValueError(
                f"actions must be in [0, {N_ACTIONS}) (Discrete({N_ACTIONS})), got values in "
                f"[{array.min()}, {array.max()}]"
            )
        return np.ascontiguousarray(array, dtype=np.int64)

    def _load(self, copies: list[int], options: list[Mapping[str, Any]], obs: np.ndarray) -> None:
        """New episodes in ``copies`` from their generators (or ``options``), into ``obs``."""
        maps, xy, index, levels = [], [], [], []
        for c, o in zip(copies, options, strict=True):
            cfg = self._episode_configs[c] = episode_config(self.config, self._rngs[c], o)
            relevance = episode_map(cfg, self._fixed_map, self._rngs[c], o)
            states = episode_states(cfg, self.lattice, self._rngs[c], o.get("states"))
            maps.append(relevance)
            xy.append(states.xy)
            index.append(states.index)
            levels.append(episode_levels(cfg, self._rngs[c], o.get("battery")))
        self._world.set_airspaces(copies, [self._episode_configs[c].airspace for c in copies])
        self._world.load(
            copies, maps, xy, index, obs, None if self.config.battery is None else levels
        )

    def _infos(self) -> dict[str, np.ndarray]:
        world = self._world
        values = world.values
        return {
            "state": world.states.copy(),
            "footprint": world.corners.copy(),
            "footprint_area": values[..., 0].copy(),
            "k": values[..., 1].copy(),
            "observed_relevance": values[..., 2].copy(),
            "ctor": values[..., 3].copy(),
            "blocked": world.blocked.copy(),
            "action_mask": world.action_mask.copy(),
            "coverage_score": world.score.copy(),
            **self._battery_infos(),
        }

    def _battery_infos(self) -> dict[str, np.ndarray]:
        if self.config.battery is None:
            return {}
        world = self._world
        return {"battery": world.level.copy(), "charging": world.charging.copy(),
                "lost": world.lost.copy()}  # fmt: skip

    def _step_reference(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """The same step over E reference envs, one after the other."""
        agents = self.possible_agents
        obs, infos, finals = [], [], {}
        rewards = np.zeros((self.num_envs, self.n_drones))
        ended = np.zeros(self.num_envs, dtype=bool)
        lost = np.zeros((self.num_envs, self.n_drones), dtype=bool)
        timed_out = np.zeros(self.num_envs, dtype=bool)
        for c, env in enumerate(self._envs):
            chosen = dict(zip(agents, actions[c].tolist(), strict=True))
            if env.agents:
                o, r, _, _, _ = env.step({a: chosen[a] for a in env.agents})
            else:  # every drone lost: the map goes on until the time limit
                o, r, _, _, _ = env._advance(actions[c])
            info = env.all_infos
            rewards[c] = [r.get(a, 0.0) for a in agents]
            lost[c] = [info[a].get("lost", False) for a in agents]
            timed_out[c] = env.num_steps >= self.config.episode_length
            if timed_out[c] or (self._reset_all_lost and lost[c].all()):
                ended[c] = True
                finals[c] = (o, info)
                o, info = env.reset()
            obs.append(o)
            infos.append(info)
        truncations = np.repeat(timed_out[:, None], self.n_drones, axis=1)
        batch_obs, batch_infos = self._stack_obs(obs), self._stack_infos(infos)
        if ended.any():
            final_obs = [finals[c][0] if c in finals else o for c, o in enumerate(obs)]
            final_info = [finals[c][1] if c in finals else i for c, i in enumerate(infos)]
            batch_infos["final_obs"] = self._stack_obs(final_obs)
            batch_infos["final_info"] = self._stack_infos(final_info)
            batch_infos["_final_obs"] = ended
        return batch_obs, rewards, lost, truncations, batch_infos

    def _stack_obs(self, obs: list[dict[str, np.ndarray]]) -> np.ndarray:
        """Every drone's observation, 0 for a drone lost before the step."""
        space = self.single_observation_space
        zero = np.zeros(space.shape, space.dtype)
        return np.stack([np.stack([o.get(a, zero) for a in self.possible_agents]) for o in obs])

    def _stack_infos(self, infos: list[dict[str, dict[str, Any]]]) -> dict[str, np.ndarray]:
        agents = self.possible_agents
        out = {
            key: np.array([[info[a][key] for a in agents] for info in infos])
            for key in INFO_KEYS[:-1] + (BATTERY_KEYS if self.config.battery is not None else ())
        }
        out["coverage_score"] = np.array([info[agents[0]]["coverage_score"] for info in infos])
        return out


class SwarmPatrolVectorEnv(VectorEnv):
    """The single-drone env (``SwarmPatrol-v0``) as a Gymnasium ``VectorEnv`` of E copies.

    Observations ``(E, C, S, S)``, actions ``(E,)``, rewards, terminations and
    truncations ``(E,)``. Auto-reset is ``AutoresetMode.SAME_STEP`` in Gymnasium's format:
    on a step where copy ``e`` ends, ``infos["final_obs"][e]`` and
    ``infos["final_info"]`` hold its last observation and info, masked by
    ``infos["_final_obs"]``. Infos are :class:`BatchedSwarmPatrol`'s without the drone axis,
    each with its ``_key`` mask. Keywords as :class:`BatchedSwarmPatrol`.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "autoreset_mode": AutoresetMode.SAME_STEP,
        "render_modes": [],
    }

    def __init__(self, num_envs: int, relevance_map: MapLike | None = None, **options: Any):
        if options.get("n_drones", 1) != 1:
            raise ValueError(
                f"SwarmPatrolVectorEnv is single-drone: n_drones must be 1, got "
                f"{options['n_drones']!r} (use BatchedSwarmPatrol for swarms)"
            )
        options.pop("n_drones", None)
        # A lost drone ends its copy's episode, as Gymnasium expects of a termination.
        self.batch = BatchedSwarmPatrol(num_envs, relevance_map, reset_all_lost=True, **options)
        self.num_envs = num_envs
        self.single_observation_space = self.batch.single_observation_space
        self.single_action_space = self.batch.single_action_space
        self.observation_space = gymnasium.vector.utils.batch_space(
            self.single_observation_space, num_envs
        )
        self.action_space = gymnasium.vector.utils.batch_space(self.single_action_space, num_envs)
        self.config = self.batch.config

    def reset(
        self, *, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is not None:
            self._np_random, self._np_random_seed = seeding.np_random(
                seed if isinstance(seed, int) else None
            )
        obs, infos = self.batch.reset(seed=seed, options=options)
        return obs[:, 0], self._squeeze(infos)

    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        obs, rewards, terminations, truncations, infos = self.batch.step(
            np.asarray(actions).reshape(self.num_envs, 1)
        )
        out = self._squeeze(infos)
        if "final_obs" in infos:
            ended = infos["_final_obs"]
            final_obs = np.full(self.num_envs, None, dtype=object)
            for e in np.flatnonzero(ended):
                final_obs[e] = infos["final_obs"][e, 0]
            out["final_obs"], out["_final_obs"] = final_obs, ended
            out["final_info"], out["_final_info"] = self._squeeze(infos["final_info"]), ended
        return obs[:, 0], rewards[:, 0], terminations[:, 0], truncations[:, 0], out

    def _squeeze(self, infos: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        out: dict[str, np.ndarray] = {}
        mask = np.ones(self.num_envs, dtype=bool)
        for key in INFO_KEYS:
            value = infos[key]
            out[key] = value if key == "coverage_score" else value[:, 0]
            out[f"_{key}"] = mask
        return out

    def close_extras(self, **kwargs: Any) -> None:
        self.batch.close()
