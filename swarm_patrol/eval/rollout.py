"""Episodes of a policy: one in a :class:`~swarm_patrol.env.SwarmPatrolEnv`
(:func:`run_episode`, the reference) or E stepped together in one
:class:`~swarm_patrol.vector.BatchedSwarmPatrol` (:func:`run_episodes`, what the suites,
training's validation and ``training.values`` fly).

A policy is a spec (:mod:`swarm_patrol.eval.policies`) or a built
:class:`swarm_patrol.agents.Policy`; every run starts from :func:`start_states`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from swarm_patrol.checks import check_number
from swarm_patrol.config import EnvConfig
from swarm_patrol.core.airspace import Polygon
from swarm_patrol.core.kinematics import DroneStates, Lattice
from swarm_patrol.episodes import map_zones, with_zones
from swarm_patrol.eval.policies import is_baseline, make_policy, observed_as
from swarm_patrol.metrics import IdlenessTracker, observed_cells

if TYPE_CHECKING:
    from swarm_patrol.agents import Policy

#: ``on_step(t, observations, infos, actions)`` of :func:`run_episodes`: step ``t``'s
#: batched observations ``(E, N, C, H, W)`` and infos (as the batched env gave them,
#: ``action_mask`` included) and the actions ``(E, N)`` chosen from them.
StepHook = Callable[[int, np.ndarray, Mapping[str, Any], np.ndarray], None]


@dataclasses.dataclass
class Episode:
    """What one episode recorded: ``T`` steps, ``N`` drones (index 0 is the reset)."""

    states: np.ndarray  # (T + 1, N, 6)
    ctor: np.ndarray  # (T + 1, N): CTOR of each state on the map in force (info["ctor"])
    score: np.ndarray  # (T + 1,): coverage score S (1 at reset)
    actions: np.ndarray  # (T, N)
    blocked: np.ndarray  # (T, N)
    rewards: np.ndarray  # (T, N)
    idleness_mean: np.ndarray | None = None  # (T + 1,) relevance-weighted mean idleness
    idleness_worst: np.ndarray | None = None  # (T + 1,)
    battery: np.ndarray | None = None  # (T + 1, N) levels, with a battery
    charging: np.ndarray | None = None  # (T + 1, N) bool
    lost: np.ndarray | None = None  # (T + 1, N) bool

    @property
    def on_station(self) -> np.ndarray | None:
        """``(T + 1, N)`` bool: flying (neither charging nor lost); None without a battery."""
        return None if self.charging is None else ~(self.charging | self.lost)


def start_states(seed: int, map_seed: int, run: int, config: EnvConfig) -> np.ndarray:
    """``(N, 6)`` uniform lattice start states, the same for every policy (drawn from the
    positions the airspace allows, where the config has one, with map ``map_seed``'s
    random zones, :func:`~swarm_patrol.episodes.map_zones`)."""
    if config.random_no_fly:
        config = with_zones(config, map_zones(config, map_seed))
    lattice = Lattice.from_config(config)
    rng = np.random.default_rng([seed, map_seed, run])
    space = config.airspace
    starts = None if space is None else space.start_cells(config.width, config.height, lattice.size)
    return DroneStates.random(config.n_drones, lattice, rng, starts).as_array(lattice)


def _check_epsilon(epsilon: float, config: EnvConfig) -> None:
    """Refuse an epsilon outside [0, 1], and any with a battery: the return rule has the
    last word on a drone's action, and a random one could strand it."""
    check_number("epsilon", epsilon, 0.0, 1.0)
    if epsilon > 0 and config.battery is not None:
        raise ValueError("epsilon > 0 is not available with a battery; fly it with epsilon 0")


def _reset_policy(policy: Any, seed: int) -> None:
    reset = getattr(policy, "reset", None)
    if callable(reset):
        try:
            reset(seed=seed)
        except TypeError:
            reset()


def _unmasked(infos: Mapping[str, Mapping[str, Any]]) -> dict[str, dict]:
    """Per-agent infos without their ``action_mask``."""
    return {a: {k: v for k, v in info.items() if k != "action_mask"} for a, info in infos.items()}


class _Recorder:
    """The arrays of E episodes of ``steps`` steps of N drones, filled step by step."""

    def __init__(self, config: EnvConfig, copies: int, steps: int, idleness: bool) -> None:
        n = config.n_drones
        self.config, self.idleness = config, idleness
        self.states = np.zeros((steps + 1, copies, n, 6))
        self.ctor = np.zeros((steps + 1, copies, n))
        self.score = np.ones((steps + 1, copies))
        self.actions = np.zeros((steps, copies, n), dtype=np.int64)
        self.blocked = np.zeros((steps, copies, n), dtype=bool)
        self.rewards = np.zeros((steps, copies, n))
        self.idle = np.zeros((2, steps + 1, copies))  # relevance-weighted mean, worst
        self.trackers: list[IdlenessTracker] = []
        self.min_k = 0.0 if config.temporal_update == "resolution" else None
        self.battery = None
        if config.battery is not None:  # level, charging, lost
            self.battery = np.zeros((3, steps + 1, copies, n))

    def start(self, infos: Mapping[str, Any], relevance_maps: Sequence[np.ndarray]) -> None:
        """Record the reset (batched infos) and start the idleness trackers."""
        if self.idleness:
            self.trackers = [IdlenessTracker(np.array(m, copy=True)) for m in relevance_maps]
        self._state(0, infos)

    def _state(self, t: int, infos: Mapping[str, Any]) -> None:
        self.states[t], self.ctor[t] = infos["state"], infos["ctor"]
        self.score[t] = infos["coverage_score"]
        if self.battery is not None:
            self.battery[:, t] = infos["battery"], infos["charging"], infos["lost"]

    def step(self, t: int, actions: np.ndarray, reward: Any, infos: Mapping[str, Any]) -> None:
        """Record step ``t``'s actions and rewards and the state they led to."""
        self._state(t + 1, infos)
        self.actions[t], self.blocked[t], self.rewards[t] = actions, infos["blocked"], reward
        for e, tracker in enumerate(self.trackers):
            corners = infos["footprint"][e]
            if self.battery is not None:  # a charging or lost drone observes nothing
                corners = corners[~(infos["charging"][e] | infos["lost"][e])]
            tracker.update(
                observed_cells(corners, self.config, self.config.map_shape, min_k=self.min_k)
            )
            self.idle[:, t + 1, e] = tracker.weighted_mean(), tracker.worst()

    @staticmethod
    def _battery_of(battery: np.ndarray | None, e: int) -> tuple[np.ndarray, ...]:
        """Copy ``e``'s (level, charging, lost), or nothing without a battery."""
        if battery is None:
            return ()
        return battery[0, :, e].copy(), battery[1, :, e] > 0, battery[2, :, e] > 0

    def episodes(self, done: int | None = None) -> list[Episode]:
        """One :class:`Episode` per copy, cut after ``done`` steps (None: all of them)."""
        cut = slice(0, None if done is None else done + 1)
        acted = slice(0, done)
        idle = self.idle[:, cut]
        battery = None if self.battery is None else self.battery[:, cut]
        return [
            Episode(
                self.states[cut, e],
                self.ctor[cut, e],
                self.score[cut, e],
                self.actions[acted, e],
                self.blocked[acted, e],
                self.rewards[acted, e],
                idle[0, :, e].copy() if self.idleness else None,
                idle[1, :, e].copy() if self.idleness else None,
                *self._battery_of(battery, e),
            )
            for e in range(self.states.shape[1])
        ]


def run_episode(
    env: Any,
    policy: Any,
    relevance: np.ndarray,
    start: np.ndarray,
    *,
    seed: int = 0,
    idleness: bool = False,
    action_mask: bool = True,
    epsilon: float = 0.0,
) -> Episode:
    """One episode of ``env.config.episode_length`` steps from ``start`` on ``relevance``.

    ``policy(obs, infos)`` chooses the actions; with ``action_mask=False`` its infos lack
    ``action_mask``, so a checkpoint policy takes the argmax over every action. With
    ``epsilon`` > 0 it flies as :class:`~swarm_patrol.agents.exploration.EpsilonGreedy`
    (a uniform action among those the mask allows with that probability)."""
    cfg: EnvConfig = env.config
    _check_epsilon(epsilon, cfg)
    if epsilon > 0:
        from swarm_patrol.agents.exploration import EpsilonGreedy

        policy = EpsilonGreedy(policy, epsilon, env.action_space(env.possible_agents[0]).n)
    obs, infos = env.reset(seed=seed, options={"relevance_map": relevance, "states": start})
    _reset_policy(policy, seed)
    agents = list(env.possible_agents)
    record = _Recorder(cfg, 1, cfg.episode_length, idleness)
    record.start(_stacked(infos, agents), [env.relevance_map])
    done = 0
    for t in range(cfg.episode_length):
        chosen = policy(obs, infos if action_mask else _unmasked(infos))
        obs, reward, _, _, infos = env.step(chosen)
        actions = np.array([[int(chosen.get(a, 0)) for a in agents]])
        rewards = [[reward.get(a, 0.0) for a in agents]]
        record.step(t, actions, rewards, _stacked(env.all_infos, agents))
        done = t + 1
        if not env.agents:
            break
    return record.episodes(done)[0]


def _stacked(infos: Mapping[str, Mapping[str, Any]], agents: list[str]) -> dict[str, Any]:
    """One env's per-agent infos as the batched env gives them, for a batch of one copy."""
    first = infos[agents[0]]
    out: dict[str, Any] = {"coverage_score": first["coverage_score"]}
    for key in ("state", "ctor", "blocked", "footprint", "battery", "charging", "lost"):
        if key in first:
            out[key] = np.array([[infos[a][key] for a in agents]])
    return out


class _CopyView:
    """What a baseline reads from its environment, for copy ``e`` of a batch."""

    def __init__(self, batch: Any, e: int) -> None:
        self._batch, self._e = batch, e
        self.config = batch.config
        self.episode_config = batch.episode_configs[e]
        self.lattice = batch.lattice
        self.possible_agents = list(batch.possible_agents)
        self.agents = list(batch.possible_agents)

    @property
    def relevance_map(self) -> np.ndarray:
        return self._batch.relevance_maps[self._e]

    @property
    def dynamic_map(self) -> np.ndarray:  # M_t = R * S, as SwarmPatrolEnv.dynamic_map
        return self._batch.relevance_maps[self._e] * self._batch.temporal_masks[self._e]


def _copy_infos(
    infos: Mapping[str, Any], e: int, agents: list[str], action_mask: bool = True
) -> dict[str, dict]:
    """Copy ``e``'s per-agent infos, as ``SwarmPatrolEnv`` gives them, from batched ones
    (without ``action_mask`` if ``action_mask`` is False)."""
    from swarm_patrol.vector import BATTERY_KEYS, INFO_KEYS

    shared = {"coverage_score": float(infos["coverage_score"][e])}
    skip = {*shared, *(() if action_mask else ("action_mask",))}
    keys = INFO_KEYS + (BATTERY_KEYS if "battery" in infos else ())
    per_drone = [key for key in keys if key not in skip]
    return {a: {key: infos[key][e, i] for key in per_drone} | shared for i, a in enumerate(agents)}


#: ``choose(observations, infos) -> actions (E, N)`` for one batch.
_Chooser = Callable[[np.ndarray, Mapping[str, Any]], np.ndarray]


def _network_policy(policy: Any, seed: int, n_drones: int) -> Any:
    """The network policy that acts for every copy at once: ``policy`` itself, or the one
    its spec loads where that has ``act_batch`` and ``env_config`` (a
    :class:`~swarm_patrol.agents.Policy`, a BenchMARL snapshot's); None for a policy that
    acts copy by copy."""
    from swarm_patrol.agents.policy import Policy

    if isinstance(policy, Policy):
        return policy
    if not isinstance(policy, str):
        raise TypeError(
            f"policy must be a spec string or a swarm_patrol.agents.Policy, got "
            f"{type(policy).__name__}"
        )
    if is_baseline(policy):
        return None
    made = make_policy(policy, None, seed, n_drones)
    return made if hasattr(made, "act_batch") and hasattr(made, "env_config") else None


def _network_chooser(network: Any, action_mask: bool) -> _Chooser:
    """Every drone of every copy in one forward pass."""

    def choose(obs: np.ndarray, infos: Mapping[str, Any]) -> np.ndarray:
        return network.act_batch(obs, infos["action_mask"] if action_mask else None)

    return choose


def _coming_home(choose: _Chooser, batch: Any, action_mask: bool) -> _Chooser:
    """``choose`` with the return rule of :class:`swarm_patrol.recharge.ReturnToBase`, for
    every copy at once (run_episode's policy is wrapped in it, so the two agree)."""
    from swarm_patrol.recharge import ReturnRule

    rule = ReturnRule(batch.config, batch.lattice)

    def choose_home(obs: np.ndarray, infos: Mapping[str, Any]) -> np.ndarray:
        seen = infos if action_mask else {k: v for k, v in infos.items() if k != "action_mask"}
        return rule.choose(choose(obs, infos), seen)

    return choose_home


def _exploring(
    choose: _Chooser, epsilon: float, seeds: Sequence[int], batch: Any, action_mask: bool
) -> _Chooser:
    """``choose`` flown as :class:`~swarm_patrol.agents.exploration.EpsilonGreedy` in
    every copy, each with its own generator (so copy ``e`` draws what its run_episode
    draws)."""
    from swarm_patrol.agents.exploration import allowed_mask, epsilon_greedy, explore_rng

    rngs = [explore_rng(int(seed)) for seed in seeds]
    n_actions = batch.single_action_space.n

    def choose_exploring(obs: np.ndarray, infos: Mapping[str, Any]) -> np.ndarray:
        greedy = choose(obs, infos)
        allowed = [None] * len(rngs)
        if action_mask:
            allowed = allowed_mask(infos["action_mask"], (*greedy.shape, n_actions))
        return np.stack(
            [epsilon_greedy(greedy[e], epsilon, rng, n_actions, allowed[e])
             for e, rng in enumerate(rngs)]
        )  # fmt: skip

    return choose_exploring


def _copy_chooser(
    spec: str, batch: Any, relevance_maps: Sequence[np.ndarray], seeds: Sequence[int],
    action_mask: bool,
) -> _Chooser:  # fmt: skip
    """One policy instance per copy, seeded as :func:`run_episode` seeds it; greedy on one
    shared static map evaluates all its lookahead states in one call."""
    from swarm_patrol.baselines import GreedyPolicy

    config, count, n = batch.config, len(seeds), batch.config.n_drones
    agents = list(batch.possible_agents)
    views = [_CopyView(batch, e) for e in range(count)]
    policies = [make_policy(spec, views[e], int(seeds[e]), n) for e in range(count)]
    for policy, seed in zip(policies, seeds, strict=True):
        _reset_policy(policy, int(seed))
    one_map = (
        config.mode == "static"
        and all(type(p) is GreedyPolicy and not p.coordinate for p in policies)
        and all(np.array_equal(m, relevance_maps[0]) for m in relevance_maps[1:])
    )

    def choose_one_map(obs: np.ndarray, infos: Mapping[str, Any]) -> np.ndarray:
        flat = DroneStates.from_array(infos["state"].reshape(-1, 6), batch.lattice, config)
        values = policies[0].candidate_ctor(flat, views[0].dynamic_map).reshape(count, n, -1)
        return np.array([[p._pick(values[e, i]) for i in range(n)] for e, p in enumerate(policies)])

    def choose_each(obs: np.ndarray, infos: Mapping[str, Any]) -> np.ndarray:
        chosen = np.zeros((count, n), dtype=np.int64)
        for e, policy in enumerate(policies):
            picked = policy({a: obs[e, i] for i, a in enumerate(agents)},
                            _copy_infos(infos, e, agents, action_mask))  # fmt: skip
            chosen[e] = [int(picked[a]) for a in agents]
        return chosen

    return choose_one_map if one_map else choose_each


def run_episodes(
    config: EnvConfig,
    policy: str | Policy,
    relevance_maps: Sequence[np.ndarray],
    starts: Sequence[np.ndarray],
    seeds: Sequence[int],
    *,
    idleness: bool = False,
    action_mask: bool = True,
    on_step: StepHook | None = None,
    zones: Sequence[Sequence[Polygon]] | None = None,
    epsilon: float = 0.0,
) -> list[Episode]:
    """E episodes of ``config.episode_length`` steps stepped together, one per map/start.

    Episode ``e`` is what :func:`run_episode` records for ``policy`` with
    ``relevance_maps[e]``, ``starts[e]`` and ``seed=seeds[e]`` (tested equal). A checkpoint
    policy (a path, or a ``Policy`` given as is; also a BenchMARL snapshot's folder) sees
    its own view of the task
    (:func:`~swarm_patrol.eval.policies.observed_as`) and acts for every drone of every
    copy in one forward pass; greedy on one shared static map scores all its lookahead
    states in one call; other policies act copy by copy.

    Args:
        config: The task; its ``n_drones`` drones fly ``episode_length`` steps.
        policy: A spec (baseline name or checkpoint path) or a built ``Policy``.
        relevance_maps: One map per copy.
        starts: One ``(N, 6)`` start per copy (:func:`start_states`).
        seeds: One reset seed per copy (also the seed of a baseline's instance).
        idleness: Also record the relevance-weighted mean and worst idleness.
        action_mask: Policies see the infos' ``action_mask``; False: a checkpoint policy
            takes the argmax over every action.
        on_step: Called at every step with what the policy saw and chose
            (:data:`StepHook`), before the environment steps.
        zones: One list of no-fly zones per copy, beside ``config.no_fly``
            (:func:`~swarm_patrol.episodes.map_zones`); needed with ``random_no_fly``.
        epsilon: Probability that a drone takes a uniform action among those the mask
            allows instead of the policy's, per step; each copy draws from
            :func:`~swarm_patrol.agents.exploration.explore_rng` of its seed, as
            :func:`run_episode` does.

    Raises:
        ValueError: If the maps, starts and seeds differ in number or are empty.
        TypeError: If ``policy`` is neither a string nor a ``Policy``.
    """
    count = len(relevance_maps)
    if not (len(starts) == len(seeds) == count) or count == 0:
        raise ValueError("run_episodes needs one start and one seed per map, and a map")
    if config.random_no_fly and zones is None:
        raise ValueError(
            "config.random_no_fly needs each episode's zones: zones=[map_zones(config, seed) "
            "for each map seed] (swarm_patrol.episodes.map_zones)"
        )
    _check_epsilon(epsilon, config)
    episodes = {"relevance_map": list(relevance_maps), "states": list(starts), "no_fly": zones}
    batch, obs, infos, choose = _start(config, policy, episodes, seeds, action_mask)
    if epsilon > 0:
        choose = _exploring(choose, epsilon, seeds, batch, action_mask)
    steps = batch.config.episode_length
    record = _Recorder(batch.config, count, steps, idleness)
    record.start(infos, batch.relevance_maps)
    for t in range(steps):
        chosen = choose(obs, infos)
        if on_step is not None:
            on_step(t, obs, infos, chosen)
        obs, reward, _, _, infos = batch.step(chosen)
        record.step(t, chosen, reward, infos["final_info"] if t == steps - 1 else infos)
    batch.close()
    return record.episodes()


def _start(
    config: EnvConfig,
    policy: str | Policy,
    episodes: Mapping[str, Any],
    seeds: Sequence[int],
    action_mask: bool,
) -> tuple[Any, np.ndarray, dict[str, Any], _Chooser]:
    """The batch reset with the ``episodes`` options (in the policy's view of ``config``),
    its first observations and infos, and how the policy chooses the actions of every
    copy."""
    from swarm_patrol.vector import BatchedSwarmPatrol

    network = _network_policy(policy, int(seeds[0]), config.n_drones)
    if network is not None:  # it sees what it was trained to see; the task is the suite's
        config = observed_as(config, network.env_config)
    batch = BatchedSwarmPatrol(len(seeds), config=config, threads=1)
    obs, infos = batch.reset(seed=[int(s) for s in seeds], options=episodes)
    if network is not None:
        choose = _network_chooser(network, action_mask)
        if config.battery is not None:
            choose = _coming_home(choose, batch, action_mask)
        return batch, obs, infos, choose
    maps = episodes["relevance_map"]
    return batch, obs, infos, _copy_chooser(policy, batch, maps, seeds, action_mask)
