"""The evaluation protocol of DESIGN section 9 (paper sec. 4) as library code.

Three experiments, each a function of a settings dataclass that the thin
``evaluation/`` entry points parse with tyro:

* :func:`run_static` — paper Table 1: per held-out map the exact optimum (eq. 19 over
  the K^6 lattice) at K = 8 (the paper's comparable setting) and K = 32, and runs from
  random lattice starts; a run's CTOR is the best CTOR along its trajectory; CTOR over
  optimum per map and on average; the actions ratio (steps taken to first reach the best
  state over :func:`swarm_patrol.optimal.min_actions` from the start to it); a figure of
  solutions on the map like the paper's Fig. 6.
* :func:`run_patrol` — paper Fig. 7: the coverage score ``S_t`` over time (dynamic maps,
  eq. 21 or the resolution-aware update) for the policy, zig-zag and greedy on the same
  maps and starts; improvement ``1 - mean(S_policy) / mean(S_zigzag)``.
* :func:`run_swarm` — N = 1, 2, 4, 8 drones; shared and independent weights (checkpoint
  policies), partitioned zig-zag, greedy and random; mean S, idleness, per-drone reward.

Maps are ``random_relevance_map(map_shape, seed)`` for the first M seeds of the test (or
validation) split of :mod:`swarm_patrol.seeds`. Start states are drawn from
``default_rng([seed, map_seed, run])``, so every policy starts from the same states.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import math
import multiprocessing
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any, Literal

import numpy as np

from swarm_patrol.baselines import BASELINES, make_baseline
from swarm_patrol.config import EnvConfig
from swarm_patrol.core.kinematics import DroneStates, Lattice
from swarm_patrol.core.maps import random_relevance_map
from swarm_patrol.metrics import IdlenessTracker, observed_cells
from swarm_patrol.optimal import exact_optimum, min_actions, net_moves
from swarm_patrol.reporting import (
    markdown_table,
    prepare_out,
    save_figure_atomic,
    write_csv_atomic,
    write_text_atomic,
)
from swarm_patrol.seeds import map_seeds

# Settings ---------------------------------------------------------------------------------


@dataclasses.dataclass
class CommonArgs:
    """Options shared by the three evaluation entry points."""

    policy: str = "greedy"
    """Checkpoint path (loaded with swarm_patrol.agents.load_policy), an RLlib checkpoint
    folder (training/train_rllib.py), or a baseline name: zigzag, greedy, random."""
    maps: int = 100
    """Number of held-out maps: the first M seeds of --split."""
    split: Literal["test", "validation"] = "test"
    """Seed split the maps come from (swarm_patrol.seeds)."""
    seed: int = 0
    """Seed of the start states and of the baselines' generators."""
    quick: bool = False
    """A small, fast run (smoke test); sets the sizes listed in docs/evaluation.md."""
    workers: int = 1
    """Processes in the pool (1: run in this process)."""
    out: Path = Path("runs/evaluation")
    """Output folder for report.md, CSV and PNG files."""
    overwrite: bool = False
    """Allow writing into a non-empty --out."""
    env_config: Path | None = None
    """JSON file of an EnvConfig to start from (default: DESIGN section 10's defaults)."""
    executor: Literal["process", "ray"] = "process"
    """Where tasks run: local processes (--workers) or a Ray cluster (needs ray)."""
    address: str | None = None
    """With --executor ray: the cluster address (None starts or joins a local Ray)."""
    action_mask: bool = True
    """A checkpoint policy chooses among the actions its drone's infos action_mask allows
    (those no range blocks); --no-action-mask takes the argmax over all 12."""


@dataclasses.dataclass
class StaticArgs(CommonArgs):
    """Static maps, paper Table 1."""

    out: Path = Path("runs/evaluation/static")
    runs: int = 50
    """Runs per map, each from a random lattice state."""
    steps: int = 200
    """Actions per run."""
    optimum_k: tuple[int, ...] = (8, 32)
    """Lattice sizes K of the exact optimum (8 is the paper's comparable setting)."""
    compare: tuple[str, ...] = ("greedy", "random")
    """Baselines run on the same starts for comparison."""
    optima_from: Path | None = None
    """maps.csv of an earlier static report on the same maps: reuse its exact optima
    (each state's CTOR is recomputed on the map and must match) instead of searching."""


@dataclasses.dataclass
class PatrolArgs(CommonArgs):
    """Dynamic maps, paper Fig. 7."""

    out: Path = Path("runs/evaluation/patrol")
    runs: int = 1
    """Episodes per map (each from its own random start)."""
    steps: int = 1000
    """Steps per episode."""
    burn_in: int = 100
    """Steps skipped before averaging S and idleness (the baselines' setup)."""
    temporal_update: Literal["resolution", "paper"] = "resolution"
    """Temporal mask rule: 'resolution' (default, DESIGN section 6) or 'paper' (eq. 21)."""
    compare: tuple[str, ...] = ("zigzag", "greedy")
    """Baselines on the same maps and starts."""


@dataclasses.dataclass
class SwarmArgs(CommonArgs):
    """N drones on one dynamic map."""

    out: Path = Path("runs/evaluation/swarm")
    maps: int = 20
    n_drones: tuple[int, ...] = (1, 2, 4, 8)
    """Swarm sizes N."""
    independent: str | None = None
    """Checkpoint of the independent-weights policy ('{n}' is replaced by N); --policy is
    then the shared-weights one (also with '{n}')."""
    steps: int = 1000
    burn_in: int = 100
    temporal_update: Literal["resolution", "paper"] = "resolution"
    compare: tuple[str, ...] = ("zigzag", "greedy", "random")
    """Baselines (zig-zag is partitioned into one strip per drone)."""


QUICK = {
    StaticArgs: {"maps": 2, "runs": 4, "steps": 60, "optimum_k": (8, 16)},
    PatrolArgs: {"maps": 2, "runs": 1, "steps": 150, "burn_in": 30},
    SwarmArgs: {"maps": 1, "n_drones": (1, 2), "steps": 100, "burn_in": 20},
}


def apply_quick(args: CommonArgs) -> CommonArgs:
    """The args with --quick's sizes for the options left at their defaults."""
    if not args.quick:
        return args
    defaults = type(args)()
    changes = {
        name: value
        for name, value in QUICK[type(args)].items()
        if getattr(args, name) == getattr(defaults, name)
    }
    return dataclasses.replace(args, **changes)


def base_config(args: CommonArgs) -> EnvConfig:
    """The EnvConfig to evaluate in: --env-config's, else a checkpoint policy's own (the
    one saved with its weights), else the defaults. Each experiment then sets its mode,
    number of drones and episode length."""
    if args.env_config is not None:
        return EnvConfig.from_json(Path(args.env_config).read_text())
    if not is_baseline(args.policy):
        paths = [args.policy.replace("{n}", str(n)) for n in (1, 2, 4, 8)]
        path = next((p for p in paths if Path(p).is_file()), None)  # RLlib ones are folders
        saved = getattr(load_checkpoint_policy(path), "env_config", None) if path else None
        if saved:
            return saved_env_config(saved)
    return EnvConfig()


def saved_env_config(saved: Mapping[str, Any]) -> EnvConfig:
    """The EnvConfig a checkpoint saved, its fields unknown to this version left out."""
    known = set(EnvConfig.field_names())
    return EnvConfig.from_dict({k: v for k, v in dict(saved).items() if k in known})


# Policies and episodes --------------------------------------------------------------------


def is_baseline(spec: str) -> bool:
    return spec in BASELINES


def load_checkpoint_policy(path: str | os.PathLike[str]) -> Any:
    """``swarm_patrol.agents.load_policy(path)``, imported only when needed."""
    errors = []
    for module in ("swarm_patrol.agents", "swarm_patrol.agents.policy"):
        try:
            loader = importlib.import_module(module).load_policy
        except (ImportError, AttributeError) as exc:
            errors.append(f"{module}: {exc}")
            continue
        return loader(path)
    raise RuntimeError(
        "checkpoint policies need swarm_patrol.agents.load_policy, which is not available ("
        + "; ".join(errors)
        + f"); use a baseline instead: {', '.join(BASELINES)}"
    )


def make_policy(spec: str, env: Any, seed: int, n_drones: int = 1) -> Any:
    """A baseline by name, or a checkpoint policy by path ('{n}' replaced by N)."""
    if is_baseline(spec):
        return make_baseline(spec, env, seed)
    path = spec.replace("{n}", str(n_drones))
    if not Path(path).exists():
        raise ValueError(
            f"policy {spec!r} is neither a baseline ({', '.join(BASELINES)}) nor an existing "
            f"checkpoint path ({path!r})"
        )
    if (Path(path) / "learner_group").is_dir():  # an RLlib algorithm checkpoint
        from swarm_patrol.integrations.rllib import RLlibPolicy, module_path

        if module_path(path, "shared").is_dir():
            return RLlibPolicy(path)
        return RLlibPolicy(path, {f"drone_{i}": f"drone_{i}" for i in range(n_drones)})
    return load_checkpoint_policy(path)


def check_policy_spec(spec: str) -> None:
    """Fail early, in the parent process, on a policy that cannot be made."""
    if is_baseline(spec):
        return
    paths = [spec.replace("{n}", str(n)) for n in (1, 2, 4, 8)] if "{n}" in spec else [spec]
    if not any(Path(p).exists() for p in paths):
        raise ValueError(
            f"--policy {spec!r} is neither a baseline ({', '.join(BASELINES)}) nor an "
            "existing checkpoint path"
        )


def _reset_policy(policy: Any, seed: int) -> None:
    reset = getattr(policy, "reset", None)
    if callable(reset):
        try:
            reset(seed=seed)
        except TypeError:
            reset()


def start_states(seed: int, map_seed: int, run: int, config: EnvConfig) -> np.ndarray:
    """``(N, 6)`` uniform lattice start states, the same for every policy."""
    lattice = Lattice.from_config(config)
    rng = np.random.default_rng([seed, map_seed, run])
    return DroneStates.random(config.n_drones, lattice, rng).as_array(lattice)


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


def run_episode(
    env: Any,
    policy: Any,
    relevance: np.ndarray,
    start: np.ndarray,
    *,
    seed: int = 0,
    idleness: bool = False,
    action_mask: bool = True,
) -> Episode:
    """One episode of ``env.config.episode_length`` steps from ``start`` on ``relevance``.

    ``policy(obs, infos)`` chooses the actions; with ``action_mask=False`` its infos lack
    ``action_mask``, so a checkpoint policy takes the argmax over every action."""
    cfg: EnvConfig = env.config
    obs, infos = env.reset(seed=seed, options={"relevance_map": relevance, "states": start})
    _reset_policy(policy, seed)
    agents = list(env.possible_agents)
    n, steps = len(agents), cfg.episode_length
    states = np.zeros((steps + 1, n, 6))
    ctor = np.zeros((steps + 1, n))
    score = np.ones(steps + 1)
    actions = np.zeros((steps, n), dtype=np.int64)
    blocked = np.zeros((steps, n), dtype=bool)
    rewards = np.zeros((steps, n))
    tracker = IdlenessTracker(env.relevance_map) if idleness else None
    min_k = 0.0 if cfg.temporal_update == "resolution" else None
    idle_mean = np.zeros(steps + 1) if idleness else None
    idle_worst = np.zeros(steps + 1) if idleness else None

    def record(t: int) -> None:
        for i, a in enumerate(agents):
            states[t, i] = infos[a]["state"]
            ctor[t, i] = infos[a]["ctor"]
        score[t] = infos[agents[0]]["coverage_score"]

    record(0)
    done = 0
    for t in range(steps):
        chosen = policy(obs, infos if action_mask else _unmasked(infos))
        obs, reward, _, _, infos = env.step(chosen)
        record(t + 1)
        for i, a in enumerate(agents):
            actions[t, i] = int(chosen[a])
            blocked[t, i] = infos[a]["blocked"]
            rewards[t, i] = reward.get(a, 0.0)
        if tracker is not None:
            corners = np.array([infos[a]["footprint"] for a in agents])
            tracker.update(observed_cells(corners, cfg, cfg.map_shape, min_k=min_k))
            idle_mean[t + 1] = tracker.weighted_mean()
            idle_worst[t + 1] = tracker.worst()
        done = t + 1
        if not env.agents:
            break
    cut = slice(0, done + 1)
    return Episode(
        states[cut],
        ctor[cut],
        score[cut],
        actions[:done],
        blocked[:done],
        rewards[:done],
        None if idle_mean is None else idle_mean[cut],
        None if idle_worst is None else idle_worst[cut],
    )


class _CopyView:
    """What a baseline reads from its environment, for copy ``e`` of a batch."""

    def __init__(self, batch: Any, e: int) -> None:
        self._batch, self._e = batch, e
        self.config = batch.config
        self.lattice = batch.lattice
        self.possible_agents = list(batch.possible_agents)
        self.agents = list(batch.possible_agents)

    @property
    def relevance_map(self) -> np.ndarray:
        return self._batch.relevance_maps[self._e]

    @property
    def dynamic_map(self) -> np.ndarray:  # M_t = R * S, as SwarmPatrolEnv.dynamic_map
        return self._batch.relevance_maps[self._e] * self._batch.temporal_masks[self._e]


def _unmasked(infos: Mapping[str, Mapping[str, Any]]) -> dict[str, dict]:
    """Per-agent infos without their ``action_mask``."""
    return {a: {k: v for k, v in info.items() if k != "action_mask"} for a, info in infos.items()}


def _copy_infos(
    infos: Mapping[str, Any], e: int, agents: list[str], action_mask: bool = True
) -> dict[str, dict]:
    """Copy ``e``'s per-agent infos, as ``SwarmPatrolEnv`` gives them, from batched ones
    (without ``action_mask`` if ``action_mask`` is False)."""
    from swarm_patrol.vector import INFO_KEYS

    shared = {"coverage_score": float(infos["coverage_score"][e])}
    skip = {*shared, *(() if action_mask else ("action_mask",))}
    per_drone = [key for key in INFO_KEYS if key not in skip]
    return {a: {key: infos[key][e, i] for key in per_drone} | shared for i, a in enumerate(agents)}


#: EnvConfig fields that shape the observation and nothing else.
OBSERVATION_FIELDS = (
    "obs_size",
    "obs_pixel",
    "observe_others",
    "observe_base",
    "observe_camera",
    "observe_best",
)


def observed_as(config: EnvConfig, policy_config: Mapping[str, Any] | None) -> EnvConfig:
    """``config`` with the observation options of a policy's saved env config: the task
    (map, camera, dynamics, scoring) stays ``config``'s, the view becomes the policy's."""
    # A field missing from an older saved config had its default then.
    saved = {k: getattr(EnvConfig(), k) for k in OBSERVATION_FIELDS} | dict(policy_config or {})
    return config.replace(**{k: saved[k] for k in OBSERVATION_FIELDS})


def run_episodes(
    config: EnvConfig,
    spec: str,
    relevance_maps: Sequence[np.ndarray],
    starts: Sequence[np.ndarray],
    seeds: Sequence[int],
    *,
    idleness: bool = False,
    action_mask: bool = True,
) -> list[Episode]:
    """E episodes of ``config.episode_length`` steps stepped together, one per map/start.

    Episode ``e`` is what :func:`run_episode` records for policy ``spec`` with
    ``relevance_maps[e]``, ``starts[e]`` and ``seed=seeds[e]`` (tested equal), but the
    copies step in one :class:`~swarm_patrol.vector.BatchedSwarmPatrol` and a checkpoint
    policy chooses every drone's action of every copy in one forward pass; a greedy
    baseline on one shared static map evaluates all its lookahead states in one call.
    Other policies act copy by copy, each instance seeded as :func:`run_episode` seeds it.
    Policies see the infos' ``action_mask`` unless ``action_mask`` is False (then a
    checkpoint policy takes the argmax over every action).
    """
    from swarm_patrol.agents.policy import Policy
    from swarm_patrol.baselines import GreedyPolicy
    from swarm_patrol.vector import BatchedSwarmPatrol

    e_count = len(relevance_maps)
    if not (len(starts) == len(seeds) == e_count) or e_count == 0:
        raise ValueError("run_episodes needs one start and one seed per map, and a map")
    n = config.n_drones
    shared = None if is_baseline(spec) else make_policy(spec, None, int(seeds[0]), n)
    if isinstance(shared, Policy):
        # A checkpoint policy sees what it was trained to see; the task is the suite's.
        config = observed_as(config, shared.env_config)
    batch = BatchedSwarmPatrol(e_count, config=config, threads=1)
    obs, infos = batch.reset(
        seed=[int(s) for s in seeds],
        options={"relevance_map": list(relevance_maps), "states": list(starts)},
    )
    agents = list(batch.possible_agents)
    steps = config.episode_length
    views = [_CopyView(batch, e) for e in range(e_count)]
    if isinstance(shared, Policy):
        policies: list[Any] = []
    else:
        shared = None
        policies = [make_policy(spec, views[e], int(seeds[e]), n) for e in range(e_count)]
        for policy, seed in zip(policies, seeds, strict=True):
            _reset_policy(policy, int(seed))
    one_map = (
        config.mode == "static"
        and all(type(p) is GreedyPolicy and not p.coordinate for p in policies)
        and all(np.array_equal(m, relevance_maps[0]) for m in relevance_maps[1:])
    )
    states = np.zeros((steps + 1, e_count, n, 6))
    ctor = np.zeros((steps + 1, e_count, n))
    score = np.ones((steps + 1, e_count))
    actions = np.zeros((steps, e_count, n), dtype=np.int64)
    blocked = np.zeros((steps, e_count, n), dtype=bool)
    rewards = np.zeros((steps, e_count, n))
    trackers = [IdlenessTracker(m.copy()) for m in batch.relevance_maps] if idleness else []
    min_k = 0.0 if config.temporal_update == "resolution" else None
    idle = np.zeros((2, steps + 1, e_count))

    def record(t: int, now: Mapping[str, Any]) -> None:
        states[t], ctor[t], score[t] = now["state"], now["ctor"], now["coverage_score"]

    record(0, infos)
    for t in range(steps):
        if shared is not None:
            chosen = shared.act_batch(obs, infos["action_mask"] if action_mask else None)
        elif one_map:
            flat = DroneStates.from_array(infos["state"].reshape(-1, 6), batch.lattice, config)
            values = policies[0].candidate_ctor(flat, views[0].dynamic_map).reshape(e_count, n, -1)
            chosen = np.array(
                [[p._pick(values[e, i]) for i in range(n)] for e, p in enumerate(policies)]
            )
        else:
            chosen = np.zeros((e_count, n), dtype=np.int64)
            for e, policy in enumerate(policies):
                picked = policy({a: obs[e, i] for i, a in enumerate(agents)},
                                _copy_infos(infos, e, agents, action_mask))  # fmt: skip
                chosen[e] = [int(picked[a]) for a in agents]
        obs, reward, _, _, infos = batch.step(chosen)
        now = infos["final_info"] if t == steps - 1 else infos
        record(t + 1, now)
        actions[t], blocked[t], rewards[t] = chosen, now["blocked"], reward
        for e, tracker in enumerate(trackers):
            tracker.update(
                observed_cells(now["footprint"][e], config, config.map_shape, min_k=min_k)
            )
            idle[0, t + 1, e], idle[1, t + 1, e] = tracker.weighted_mean(), tracker.worst()
    batch.close()
    return [
        Episode(
            states[:, e],
            ctor[:, e],
            score[:, e],
            actions[:, e],
            blocked[:, e],
            rewards[:, e],
            idle[0, :, e].copy() if idleness else None,
            idle[1, :, e].copy() if idleness else None,
        )
        for e in range(e_count)
    ]


def best_along(episode: Episode, config: EnvConfig) -> dict[str, Any]:
    """Drone 0's best CTOR along a static episode and the actions ratio to reach it."""
    ctor = episode.ctor[:, 0]
    t_best = int(np.argmax(ctor))  # the first time the best value is reached
    lattice = Lattice.from_config(config)
    k = lattice.size
    ends = DroneStates.from_array(episode.states[[0, t_best], 0], lattice, config)
    headings = np.rint(np.mod(episode.states[:t_best, 0, 3], 2 * math.pi) / (2 * math.pi / k))
    moves = net_moves(
        episode.actions[:t_best, 0], headings.astype(np.int64) % k, episode.blocked[:t_best, 0], k
    )
    needed = min_actions(ends.index[0], ends.index[1], moves, k)
    return {
        "start_ctor": float(ctor[0]),
        "best_ctor": float(ctor[t_best]),
        "best_step": t_best,
        "best_state": episode.states[t_best, 0].copy(),
        "min_actions": needed.total,
        "min_actions_exact": needed.exact,
        "actions_ratio": t_best / needed.total if needed.total > 0 else math.nan,
    }


# Running tasks ----------------------------------------------------------------------------


def _worker_init() -> None:
    import numba

    numba.set_num_threads(1)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


def run_tasks(
    function: Callable[[Any], Any],
    tasks: Sequence[Any],
    workers: int,
    desc: str,
    executor: str = "process",
    address: str | None = None,
) -> list[Any]:
    """``[function(t) for t in tasks]``: in a spawn process pool when ``workers > 1``, or
    as Ray tasks with ``executor="ray"`` (:mod:`swarm_patrol.integrations.ray_executor`)."""
    if executor == "ray":
        from swarm_patrol.integrations.ray_executor import run_tasks_ray

        return run_tasks_ray(function, tasks, desc, address)
    if executor != "process":
        raise ValueError(f"executor must be 'process' or 'ray', got {executor!r}")
    from tqdm import tqdm

    results: list[Any] = [None] * len(tasks)
    with tqdm(total=len(tasks), desc=desc, unit="task", file=sys.stderr) as bar:
        if workers <= 1:
            for i, task in enumerate(tasks):
                results[i] = function(task)
                bar.update()
            return results
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(workers, mp_context=context, initializer=_worker_init) as pool:
            futures = {pool.submit(function, task): i for i, task in enumerate(tasks)}
            for future in as_completed(futures):
                results[futures[future]] = future.result()
                bar.update()
    return results


def _settings_block(args: CommonArgs, config: EnvConfig, seeds: list[int], seconds: float) -> str:
    shown = {k: (str(v) if isinstance(v, Path) else v) for k, v in dataclasses.asdict(args).items()}
    return (
        "## Settings\n\n"
        f"- command: `{' '.join([Path(sys.argv[0]).name, *sys.argv[1:]])}`\n"
        f"- options: `{json.dumps(shown, default=str)}`\n"
        f"- maps: {len(seeds)} seeds of the {args.split} split, {seeds[0]} .. {seeds[-1]}\n"
        f"- environment: `{config.to_json()}`\n"
        f"- wall time: {seconds:.1f} s with {args.workers} worker(s)\n"
    )


def _policy_list(main: str, compare: Sequence[str]) -> list[str]:
    out: list[str] = []
    for spec in (main, *compare):
        if spec not in out:
            out.append(spec)
    return out


def _label(spec: str) -> str:
    return spec if is_baseline(spec) else f"policy ({Path(spec).name})"


def _map_axes(ax: Any, relevance: np.ndarray, config: EnvConfig, title: str) -> None:
    ax.imshow(
        relevance,
        origin="lower",
        extent=(0, config.width, 0, config.height),
        cmap="viridis",
        interpolation="nearest",
    )
    ax.set_xlim(0, config.width)
    ax.set_ylim(0, config.height)
    ax.set_title(title, fontsize=9)
    ax.set_xticks([])
    ax.set_yticks([])


def _draw_drone(ax: Any, state: np.ndarray, config: EnvConfig, colour: str) -> None:
    from matplotlib.patches import Polygon

    from swarm_patrol.core.camera import footprint

    corners = footprint(state, config.sensor_width, config.sensor_height)
    ax.add_patch(Polygon(corners, closed=True, fill=False, edgecolor=colour, linewidth=1.5))
    x, y, psi = state[0], state[1], state[3]
    ax.plot([x], [y], marker="o", color=colour, markersize=4)
    ax.arrow(x, y, 4 * math.cos(psi), 4 * math.sin(psi), color=colour, width=0.4)


# Static (Table 1) -------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class _StaticTask:
    map_seed: int
    seed: int
    config: EnvConfig
    policies: tuple[str, ...]
    runs: int
    optimum_k: tuple[int, ...]
    optimum_threads: int | None
    action_mask: bool = True
    known_optima: dict[int, dict[str, Any]] | None = None  # K -> {"ctor", "state"} to reuse


def read_optima(
    path: str | os.PathLike[str], seeds: Sequence[int], ks: Sequence[int]
) -> dict[int, dict[int, dict[str, Any]]]:
    """The exact optima of ``seeds`` recorded in a static report's ``maps.csv``.

    Returns ``{map_seed: {K: {"ctor", "state", "seconds"}}}`` for the K of ``ks`` the file
    has (the others are searched again).

    Raises:
        FileNotFoundError: If ``path`` does not exist.
        ValueError: If the file is malformed or lacks a map seed of ``seeds``.
    """
    import csv

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"--optima-from: {str(path)!r} does not exist")
    with path.open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    if not rows or "map_seed" not in rows[0]:
        raise ValueError(f"--optima-from: {str(path)!r} is not a static report's maps.csv")
    present = [k for k in ks if f"optimum_k{k}" in rows[0] and f"optimum_k{k}_state" in rows[0]]
    out: dict[int, dict[int, dict[str, Any]]] = {}
    try:
        for row in rows:
            seed = int(row["map_seed"])
            out[seed] = {
                k: {
                    "ctor": float(row[f"optimum_k{k}"]),
                    "state": np.asarray(json.loads(row[f"optimum_k{k}_state"]), dtype=float),
                    "seconds": float(row.get(f"optimum_k{k}_seconds") or 0.0),
                }
                for k in present
            }
    except (TypeError, ValueError, KeyError) as err:
        raise ValueError(f"--optima-from: {str(path)!r} has a malformed row: {err}") from err
    missing = [s for s in seeds if s not in out]
    if missing:
        raise ValueError(
            f"--optima-from: {str(path)!r} lacks map seeds {missing[:5]}"
            f"{' ...' if len(missing) > 5 else ''}; it must come from a report on the same "
            "--split with at least as many --maps"
        )
    return {s: out[s] for s in seeds}


def _checked_optimum(
    relevance: np.ndarray, k: int, known: dict[str, Any], config: EnvConfig, map_seed: int
) -> dict[str, Any]:
    """A recorded optimum, once its state's CTOR on this map is recomputed and matches."""
    from swarm_patrol.optimal import ctor_of_states

    state = np.asarray(known["state"], dtype=float)
    if state.shape != (6,):
        raise ValueError(f"--optima-from: map {map_seed}, K={k}: the state must have 6 values")
    value = float(ctor_of_states(state[None], relevance, config)[0])
    if not math.isclose(value, known["ctor"], rel_tol=1e-9, abs_tol=1e-12):
        raise ValueError(
            f"--optima-from: map {map_seed}, K={k}: the recorded optimum {known['ctor']!r} "
            f"is not its state's CTOR on this map ({value!r}); the file comes from other "
            "maps or another environment config"
        )
    return {"ctor": float(known["ctor"]), "state": state, "seconds": float(known["seconds"])}


def _static_task(task: _StaticTask) -> dict[str, Any]:
    cfg = task.config
    relevance = random_relevance_map(cfg.map_shape, task.map_seed)
    optima = {}
    for k in task.optimum_k:
        if task.known_optima and k in task.known_optima:
            optima[k] = _checked_optimum(relevance, k, task.known_optima[k], cfg, task.map_seed)
            continue
        result = exact_optimum(relevance, k, config=cfg, top=1, threads=task.optimum_threads)
        optima[k] = {"ctor": result.ctor, "state": result.state, "seconds": result.seconds}
    starts = [start_states(task.seed, task.map_seed, run, cfg) for run in range(task.runs)]
    run_seeds = [task.seed + run for run in range(task.runs)]
    runs = []
    for spec in task.policies:  # every run of a policy on this map stepped together
        episodes = run_episodes(
            cfg, spec, [relevance] * task.runs, starts, run_seeds, action_mask=task.action_mask
        )
        for run, (start, episode) in enumerate(zip(starts, episodes, strict=True)):
            row = best_along(episode, cfg)
            row.update(policy=spec, run=run, map_seed=task.map_seed, start_state=start[0])
            runs.append(row)
    return {"map_seed": task.map_seed, "relevance": relevance, "optima": optima, "runs": runs}


def run_static(args: StaticArgs) -> Path:
    """Paper Table 1 on held-out maps; writes report.md, CSVs and figures into ``args.out``."""
    args = apply_quick(args)
    for spec in _policy_list(args.policy, args.compare):
        check_policy_spec(spec)
    out = prepare_out(args.out, args.overwrite)
    started = time.perf_counter()
    cfg = base_config(args).replace(mode="static", n_drones=1, max_cycles=args.steps)
    seeds = map_seeds(args.split, args.maps)
    policies = tuple(_policy_list(args.policy, args.compare))
    threads = 1 if args.workers > 1 else None
    known = read_optima(args.optima_from, seeds, args.optimum_k) if args.optima_from else {}
    ks = tuple(args.optimum_k)
    mask = args.action_mask
    tasks = [
        _StaticTask(s, args.seed, cfg, policies, args.runs, ks, threads, mask, known.get(s))
        for s in seeds
    ]
    results = run_tasks(
        _static_task, tasks, args.workers, "static maps", args.executor, args.address
    )
    seconds = time.perf_counter() - started

    run_rows, map_rows = [], []
    for res in results:
        opt = res["optima"]
        goal = _view_centre(opt[ks[0]]["state"], cfg)  # once per map, for every run
        map_rows.append(
            {"map_seed": res["map_seed"]}
            | {f"optimum_k{k}": opt[k]["ctor"] for k in ks}
            | {f"optimum_k{k}_state": json.dumps(opt[k]["state"].tolist()) for k in ks}
            | {f"optimum_k{k}_seconds": opt[k]["seconds"] for k in ks}
        )
        for row in res["runs"]:
            flat = {
                key: (json.dumps(value.tolist()) if isinstance(value, np.ndarray) else value)
                for key, value in row.items()
            }
            for k in ks:
                flat[f"ratio_k{k}"] = (
                    row["best_ctor"] / opt[k]["ctor"] if opt[k]["ctor"] else math.nan
                )
            flat["optimum_distance"] = float(
                np.hypot(*(goal - _view_centre(row["start_state"], cfg)))
            )
            run_rows.append(flat)
    run_fields = [
        "map_seed",
        "policy",
        "run",
        "start_ctor",
        "best_ctor",
        "best_step",
        "min_actions",
        "min_actions_exact",
        "actions_ratio",
        *[f"ratio_k{k}" for k in ks],
        "optimum_distance",
        "start_state",
        "best_state",
    ]
    write_csv_atomic(out / "runs.csv", run_rows, run_fields)
    write_csv_atomic(out / "maps.csv", map_rows)

    def mean(values: list[float]) -> float:
        values = [v for v in values if not math.isnan(v)]
        return float(np.mean(values)) if values else math.nan

    main = args.policy
    headers = ["map", *[f"BF K={k} (×100)" for k in ks], f"{_label(main)} CTOR (×100)"]
    headers += [f"/ BF K={k}" for k in ks] + ["actions ratio"]
    table = []
    for res in results:
        mine = [r for r in res["runs"] if r["policy"] == main]
        best = mean([r["best_ctor"] for r in mine])
        row = [res["map_seed"], *[100 * res["optima"][k]["ctor"] for k in ks], 100 * best]
        row += [best / res["optima"][k]["ctor"] for k in ks]
        row += [mean([r["actions_ratio"] for r in mine])]
        table.append(row)
    average = ["mean", *[mean([r[i] for r in table]) for i in range(1, len(headers))]]
    summary_rows = []
    for spec in policies:
        rows = [r for r in run_rows if r["policy"] == spec]
        summary_rows.append(
            [_label(spec), len(rows), mean([r["best_ctor"] for r in rows])]
            + [mean([r[f"ratio_k{k}"] for r in rows]) for k in ks]
            + [
                mean([r["actions_ratio"] for r in rows]),
                float(np.mean([r["start_ctor"] == 0.0 for r in rows])),
                float(np.mean([r["best_ctor"] == 0.0 for r in rows])),
            ]
        )
    summary_fields = ["policy", "runs", "best_ctor", *[f"ratio_k{k}" for k in ks]]
    summary_fields += ["actions_ratio", "start_k0", "best_k0"]
    write_csv_atomic(
        out / "summary.csv", [dict(zip(summary_fields, r, strict=True)) for r in summary_rows]
    )
    figure = _static_figure(results[0], main, ks, cfg, out / "solutions.png")
    column = f"ratio_k{ks[0]}"
    spread = {
        spec: _ratio_spread([r[column] for r in run_rows if r["policy"] == spec])
        for spec in policies
    }
    spread_figure = _spread_figure(spread, ks[0], out / "run_ratios.png")
    exact_flags = {bool(r["min_actions_exact"]) for r in run_rows}
    text = [
        "# Static maps: best CTOR against the exact optimum (paper Table 1)\n",
        f"Policy: **{_label(main)}**; {len(seeds)} maps, {args.runs} runs per map from uniform "
        f"random lattice states (K={cfg.lattice_size}), {args.steps} actions per run. A run's "
        "CTOR is the best CTOR along its trajectory (including the start). BF = exact optimum "
        "over the K^6 lattice (swarm_patrol.optimal.exact_optimum). Ratios are per-map means "
        "of the run's best CTOR over BF.\n",
        "## Table 1\n",
        markdown_table(headers, [*table, average]),
        "\n## All policies on the same starts\n",
        markdown_table(
            [
                "policy",
                "runs",
                "best CTOR",
                *[f"/ BF K={k}" for k in ks],
                "actions ratio",
                "start k=0",
                "best k=0",
            ],
            summary_rows,
        ),
        "\n'start k=0': fraction of runs starting where k = 0 (CTOR 0); 'best k=0': fraction "
        "that never reached CTOR > 0.\n",
        f"\n## How the runs spread (best CTOR / BF K={ks[0]} of each run)\n",
        markdown_table(
            ["policy", "runs", *SPREAD_COLUMNS.values()],
            [
                [_label(spec), len(spread[spec]["ratios"])]
                + [spread[spec][key] for key in SPREAD_COLUMNS]
                for spec in policies
            ],
        ),
        "\nA policy that finds the best view from some starts and settles on a lesser local "
        "best from others has a high median and a long lower tail; the fractions say how "
        f"often each happens.\n\n![run ratios]({spread_figure.name})\n",
        f"\nBy the ground distance from the start's footprint centre to that of the K={ks[0]} "
        "optimum (metres): runs, mean ratio, fraction below 0.8.\n",
        markdown_table(
            [
                "policy",
                *[
                    f"{lo:g}-{hi:g} m" if hi < math.inf else f">= {lo:g} m"
                    for lo, hi in DISTANCE_BINS
                ],
            ],
            [
                [_label(spec), *_by_distance([r for r in run_rows if r["policy"] == spec], column)]
                for spec in policies
            ],
        ),
        "\n## How the actions ratio is computed\n",
        "Actions taken = the step at which the run first reached its best CTOR. Minimum = "
        "`swarm_patrol.optimal.min_actions` from the start state to that best state, whose "
        "position is known exactly as the trajectory's net move counts per direction: "
        "|Δz| + |Δφ| + |Δf| lattice steps, plus Σ_j |n_j| moves (for K a power of two the net "
        "count n_j along each direction is the same for every move sequence that reaches "
        "that exact point), plus the fewest yaw steps that pass a heading for every "
        "direction used and end at the target heading. The area's edges are ignored (a lower "
        "bound where they would bind). "
        + (
            "All minima were exact."
            if exact_flags == {True}
            else "Some minima are lower bounds (K not a power of two)."
        )
        + " Runs whose best state is the start (0 actions) have no ratio and are left out.\n",
        "\nThe runs move off the (x, y) lattice (moves along non-axis headings), so a run "
        "can exceed the lattice optimum slightly.\n",
        f"\n![solutions]({figure.name})\n\n",
        _settings_block(args, cfg, seeds, seconds),
        "\nFiles: runs.csv (every run), maps.csv (optima with states and times), summary.csv.\n",
    ]
    write_text_atomic(out / "report.md", "\n".join(text))
    return out


#: Ground distances (m) from the start's view to the optimum's that the static report bins.
DISTANCE_BINS = ((0.0, 20.0), (20.0, 40.0), (40.0, 60.0), (60.0, 80.0), (80.0, math.inf))


def _view_centre(state: np.ndarray, cfg: EnvConfig) -> np.ndarray:
    """Ground point (x, y) at the centre (corner mean) of a state's footprint."""
    from swarm_patrol.core.camera import footprint

    return footprint(state[None], cfg.sensor_width, cfg.sensor_height)[0].mean(axis=0)


def _by_distance(rows: Sequence[Mapping[str, Any]], column: str) -> list[str]:
    """Per distance bin: 'runs: mean ratio, fraction < 0.8' ('-' for an empty bin)."""
    cells = []
    for lo, hi in DISTANCE_BINS:
        ratios = [r[column] for r in rows if lo <= r["optimum_distance"] < hi]
        ratios = [v for v in ratios if not math.isnan(v)]
        if ratios:
            low = float(np.mean(np.array(ratios) < 0.8))
            cells.append(f"{len(ratios)}: {np.mean(ratios):.4f}, {low:.3f}")
        else:
            cells.append("-")
    return cells


#: Columns of the static report's spread table: key in `_ratio_spread` -> header.
SPREAD_COLUMNS = {
    "at_least_0.95": ">= 0.95",
    "at_least_0.9": ">= 0.9",
    "below_0.8": "< 0.8",
    "p10": "10th pct",
    "p25": "25th pct",
    "median": "median",
}


def _ratio_spread(ratios: Sequence[float]) -> dict[str, Any]:
    """Fractions of runs at or above 0.95 and 0.9 of the optimum, below 0.8, and quantiles.

    Runs on maps whose optimum is 0 (ratio NaN) are left out, as in the means.
    """
    values = np.array([r for r in ratios if not math.isnan(r)], dtype=np.float64)
    if values.size == 0:
        return {"ratios": values} | {key: math.nan for key in SPREAD_COLUMNS}
    return {
        "ratios": values,
        "at_least_0.95": float(np.mean(values >= 0.95)),
        "at_least_0.9": float(np.mean(values >= 0.9)),
        "below_0.8": float(np.mean(values < 0.8)),
        "p10": float(np.quantile(values, 0.1)),
        "p25": float(np.quantile(values, 0.25)),
        "median": float(np.median(values)),
    }


def _spread_figure(spread: Mapping[str, dict[str, Any]], k: int, path: Path) -> Path:
    """Histogram of each policy's run ratios (best CTOR / BF K=k), one outline per policy."""
    from matplotlib.figure import Figure

    figure = Figure(figsize=(6.4, 3.6), dpi=100)
    ax = figure.add_subplot(1, 1, 1)
    top = max([1.05, *[float(s["ratios"].max()) for s in spread.values() if s["ratios"].size]])
    bins = np.linspace(0.0, top, 43)
    for spec, s in spread.items():
        if s["ratios"].size:
            weights = np.full(s["ratios"].size, 1.0 / s["ratios"].size)
            ax.hist(
                s["ratios"],
                bins=bins,
                weights=weights,
                histtype="step",
                linewidth=1.5,
                label=f"{_label(spec)} (median {s['median']:.3f})",
            )
    ax.set_xlabel(f"run's best CTOR / exact optimum K={k}")
    ax.set_ylabel("fraction of runs")
    ax.legend(fontsize=8, loc="upper left")
    figure.tight_layout()
    save_figure_atomic(figure, path)
    return path


def _static_figure(
    result: dict[str, Any], main: str, ks: tuple[int, ...], cfg: EnvConfig, path: Path
) -> Path:
    from matplotlib.figure import Figure

    mine = [r for r in result["runs"] if r["policy"] == main][:3]
    panels = [
        (f"BF K={k}: CTOR {result['optima'][k]['ctor']:.4f}", result["optima"][k]["state"])
        for k in ks
    ]
    panels += [
        (f"{_label(main)} run {r['run']}: {r['best_ctor']:.4f}", r["best_state"]) for r in mine
    ]
    figure = Figure(figsize=(3 * len(panels), 3.2), dpi=100)
    for i, (title, state) in enumerate(panels):
        ax = figure.add_subplot(1, len(panels), i + 1)
        _map_axes(ax, result["relevance"], cfg, title)
        _draw_drone(ax, state, cfg, "red" if i < len(ks) else "white")
    figure.suptitle(f"Solutions on map {result['map_seed']} (cf. paper Fig. 6)", fontsize=10)
    figure.tight_layout()
    save_figure_atomic(figure, path)
    return path


# Patrol (Fig. 7) ------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class _DynamicTask:
    map_seeds: tuple[int, ...]
    seed: int
    config: EnvConfig
    policies: tuple[str, ...]
    runs: int
    action_mask: bool = True


#: Maps whose episodes one dynamic task steps together (one batch per policy).
MAPS_PER_TASK = 10


def _dynamic_tasks(
    seeds: Sequence[int],
    seed: int,
    config: EnvConfig,
    policies: tuple[str, ...],
    runs: int,
    action_mask: bool = True,
) -> list[_DynamicTask]:
    chunks = [tuple(seeds[i : i + MAPS_PER_TASK]) for i in range(0, len(seeds), MAPS_PER_TASK)]
    return [_DynamicTask(chunk, seed, config, policies, runs, action_mask) for chunk in chunks]


def _dynamic_task(task: _DynamicTask) -> list[dict[str, Any]]:
    """Every map's episodes (``runs`` each) of every policy; per policy one batch."""
    cfg = task.config
    keys = [(m, run) for m in task.map_seeds for run in range(task.runs)]
    maps = {m: random_relevance_map(cfg.map_shape, m) for m in task.map_seeds}
    starts = [start_states(task.seed, m, run, cfg) for m, run in keys]
    run_seeds = [task.seed + run for _, run in keys]
    out = [
        {"map_seed": m, "n_drones": cfg.n_drones, "episodes": {spec: [] for spec in task.policies}}
        for m in task.map_seeds
    ]
    for spec in task.policies:
        episodes = run_episodes(
            cfg, spec, [maps[m] for m, _ in keys], starts, run_seeds, idleness=True,
            action_mask=task.action_mask,
        )  # fmt: skip
        for (m, _), ep in zip(keys, episodes, strict=True):
            out[task.map_seeds.index(m)]["episodes"][spec].append(
                {
                    "score": ep.score,
                    "idleness_mean": ep.idleness_mean,
                    "idleness_worst": ep.idleness_worst,
                    "reward_per_drone": float(ep.rewards.sum(axis=0).mean()),
                    "ctor_per_drone": float(ep.ctor[1:].mean()),
                }
            )
    return out


def _flatten(results: list[list[dict[str, Any]]]) -> list[dict[str, Any]]:
    return [res for chunk in results for res in chunk]


def _episode_summary(ep: dict[str, Any], burn_in: int) -> dict[str, float]:
    window = slice(burn_in + 1, None)  # index 0 is the reset
    return {
        "mean_S": float(ep["score"][window].mean()),
        "idleness_mean": float(ep["idleness_mean"][window].mean()),
        "idleness_worst": float(ep["idleness_worst"][window].max()),
        "reward_per_drone": ep["reward_per_drone"],
        "ctor_per_drone": ep["ctor_per_drone"],
    }


def run_patrol(args: PatrolArgs) -> Path:
    """Paper Fig. 7: coverage score over time against zig-zag and greedy."""
    args = apply_quick(args)
    policies = tuple(_policy_list(args.policy, args.compare))
    for spec in policies:
        check_policy_spec(spec)
    if args.burn_in >= args.steps:
        raise ValueError(f"--burn-in ({args.burn_in}) must be < --steps ({args.steps})")
    out = prepare_out(args.out, args.overwrite)
    started = time.perf_counter()
    # One drone (Fig. 7), whatever swarm size a checkpoint policy was trained with; N
    # drones are the swarm suite's.
    cfg = base_config(args).replace(
        mode="dynamic", n_drones=1, max_cycles=args.steps, temporal_update=args.temporal_update
    )
    seeds = map_seeds(args.split, args.maps)
    tasks = _dynamic_tasks(seeds, args.seed, cfg, policies, args.runs, args.action_mask)
    results = _flatten(
        run_tasks(_dynamic_task, tasks, args.workers, "patrol maps", args.executor, args.address)
    )
    seconds = time.perf_counter() - started

    rows = []
    for res in results:
        for spec in policies:
            for run, ep in enumerate(res["episodes"][spec]):
                rows.append(
                    {"map_seed": res["map_seed"], "policy": spec, "run": run}
                    | _episode_summary(ep, args.burn_in)
                )
    write_csv_atomic(out / "episodes.csv", rows)
    curves = {
        spec: np.array([ep["score"] for res in results for ep in res["episodes"][spec]])
        for spec in policies
    }
    curve_rows = [
        {"t": t}
        | {f"mean_S_{spec}": float(curves[spec][:, t].mean()) for spec in policies}
        | {f"map0_S_{spec}": float(curves[spec][0, t]) for spec in policies}
        for t in range(curves[policies[0]].shape[1])
    ]
    write_csv_atomic(out / "curves.csv", curve_rows)

    def pooled(spec: str, key: str) -> float:
        return float(np.mean([r[key] for r in rows if r["policy"] == spec]))

    reference = "zigzag" if "zigzag" in policies else None
    summary = []
    for spec in policies:
        s = pooled(spec, "mean_S")
        improvement = 1 - s / pooled(reference, "mean_S") if reference else math.nan
        summary.append(
            [
                _label(spec),
                s,
                improvement,
                pooled(spec, "idleness_mean"),
                pooled(spec, "idleness_worst"),
                pooled(spec, "reward_per_drone"),
            ]
        )
    summary_fields = ["policy", "mean_S", "improvement_vs_zigzag", "idleness_mean",
                      "idleness_worst", "reward_per_drone"]  # fmt: skip
    write_csv_atomic(
        out / "summary.csv",
        [dict(zip(summary_fields, row, strict=True)) for row in summary],
    )  # fmt: skip
    per_map = []
    for res in results:
        row: list[Any] = [res["map_seed"]]
        means = {
            spec: float(
                np.mean(
                    [_episode_summary(e, args.burn_in)["mean_S"] for e in res["episodes"][spec]]
                )
            )
            for spec in policies
        }
        row += [means[spec] for spec in policies]
        row += [1 - means[args.policy] / means[reference] if reference else math.nan]
        per_map.append(row)
    figure = _patrol_figure(curves, policies, results[0]["map_seed"], args, out / "coverage.png")
    text = [
        "# Patrolling: coverage score over time (paper Fig. 7)\n",
        f"Policy: **{_label(args.policy)}** against {', '.join(_label(p) for p in policies[1:])}; "
        f"{len(seeds)} maps × {args.runs} run(s), {args.steps} steps, every policy from the "
        f"same start states. Temporal update: **{args.temporal_update}** "
        f"(floor {cfg.mask_floor}, recovery {cfg.mask_recovery}/step). Means over steps "
        f"{args.burn_in + 1}..{args.steps} (the first {args.burn_in} steps cover the "
        "baselines' setup). S = sum(M_t)/sum(R), lower is better. Improvement = "
        "1 - mean(S_policy)/mean(S_zigzag). Idleness: steps since a cell was last observed "
        "(by a footprint with k > 0 under the resolution rule), relevance-weighted mean; "
        "worst = the largest idleness of any cell. Reward per drone = the episode's summed "
        f"reward, `reward={cfg.reward!r}` x {cfg.reward_scale:g} (the policy's training "
        "reward; S does not depend on it).\n",
        "## Summary\n",
        markdown_table(
            [
                "policy",
                "mean S",
                "improvement vs zig-zag",
                "weighted idleness",
                "worst idleness",
                "reward per drone",
            ],
            summary,
        ),
        "\n## Per map (mean S)\n",
        markdown_table(
            ["map", *[_label(p) for p in policies], f"improvement of {_label(args.policy)}"],
            per_map,
        ),
        f"\n![coverage]({figure.name})\n\n",
        _settings_block(args, cfg, seeds, seconds),
        "\nFiles: episodes.csv (per episode), summary.csv (the summary above), curves.csv "
        "(S_t: mean over all episodes, and the first map's).\n",
    ]
    write_text_atomic(out / "report.md", "\n".join(text))
    return out


def _patrol_figure(
    curves: dict[str, np.ndarray],
    policies: Sequence[str],
    map_seed: int,
    args: PatrolArgs,
    path: Path,
) -> Path:
    from matplotlib.figure import Figure

    figure = Figure(figsize=(10, 3.6), dpi=100)
    for i, (title, pick) in enumerate(
        (
            (f"map {map_seed}", lambda c: c[0]),
            (f"mean of {len(next(iter(curves.values())))} episodes", lambda c: c.mean(axis=0)),
        )
    ):
        ax = figure.add_subplot(1, 2, i + 1)
        for spec in policies:
            ax.plot(pick(curves[spec]), label=_label(spec), linewidth=1)
        ax.axvline(args.burn_in, color="grey", linestyle=":", linewidth=1)
        ax.set_xlabel("step t")
        ax.set_ylabel("coverage score S_t (lower is better)")
        ax.set_title(title, fontsize=10)
        ax.legend(fontsize=8)
    figure.suptitle(f"Coverage score ({args.temporal_update} temporal update)", fontsize=10)
    figure.tight_layout()
    save_figure_atomic(figure, path)
    return path


# Swarm --------------------------------------------------------------------------------------


def run_swarm(args: SwarmArgs) -> Path:
    """N = 1, 2, 4, 8 drones: shared vs independent weights against the baselines."""
    args = apply_quick(args)
    entries: dict[str, str] = {}
    if is_baseline(args.policy):
        entries[args.policy] = args.policy
    else:
        entries["shared" if args.independent else "policy"] = args.policy
    if args.independent:
        entries["independent"] = args.independent
    for spec in args.compare:
        entries.setdefault(spec, spec)
    for spec in entries.values():
        check_policy_spec(spec)
    if args.burn_in >= args.steps:
        raise ValueError(f"--burn-in ({args.burn_in}) must be < --steps ({args.steps})")
    out = prepare_out(args.out, args.overwrite)
    started = time.perf_counter()
    base = base_config(args).replace(
        mode="dynamic", max_cycles=args.steps, temporal_update=args.temporal_update
    )
    seeds = map_seeds(args.split, args.maps)
    specs = tuple(dict.fromkeys(entries.values()))
    tasks = [
        task
        for n in args.n_drones
        for task in _dynamic_tasks(
            seeds, args.seed, base.replace(n_drones=n), specs, 1, args.action_mask
        )
    ]
    results = _flatten(
        run_tasks(_dynamic_task, tasks, args.workers, "swarm tasks", args.executor, args.address)
    )
    seconds = time.perf_counter() - started

    rows = []
    for res in results:
        for label, spec in entries.items():
            for ep in res["episodes"][spec]:
                rows.append(
                    {"n_drones": res["n_drones"], "map_seed": res["map_seed"], "policy": label}
                    | _episode_summary(ep, args.burn_in)
                )
    write_csv_atomic(out / "episodes.csv", rows)
    keys = ("mean_S", "idleness_mean", "idleness_worst", "reward_per_drone", "ctor_per_drone")
    summary, summary_rows = [], []
    for n in args.n_drones:
        for label in entries:
            chosen = [r for r in rows if r["n_drones"] == n and r["policy"] == label]
            means = {k: float(np.mean([r[k] for r in chosen])) for k in keys}
            summary.append([n, label, *[means[k] for k in keys]])
            summary_rows.append({"n_drones": n, "policy": label} | means)
    write_csv_atomic(out / "summary.csv", summary_rows)
    figure = _swarm_figure(summary_rows, list(entries), args, out / "swarm.png")
    text = [
        "# Swarms: N drones on one dynamic map\n",
        f"N in {list(args.n_drones)}; {len(seeds)} maps, one episode each of {args.steps} steps "
        f"from the same start states for every policy; temporal update "
        f"**{args.temporal_update}**. Means over steps {args.burn_in + 1}..{args.steps}. "
        "zigzag = one strip per drone; greedy = independent one-step lookahead; 'shared' / "
        "'independent' = checkpoint policies with shared or per-drone weights. "
        f"Reward per drone = the episode's summed reward (`reward={base.reward!r}` x "
        f"{base.reward_scale:g}, the policy's training reward), averaged over drones; CTOR per "
        "drone = mean CTOR of a drone's state on the current map.\n",
        markdown_table(
            [
                "N",
                "policy",
                "mean S",
                "weighted idleness",
                "worst idleness",
                "reward per drone",
                "CTOR per drone",
            ],
            summary,
        ),
        f"\n![swarm]({figure.name})\n\n",
        _settings_block(args, base, seeds, seconds),
        "\nFiles: episodes.csv (per episode), summary.csv.\n",
    ]
    write_text_atomic(out / "report.md", "\n".join(text))
    return out


def _swarm_figure(
    rows: list[dict[str, Any]], labels: list[str], args: SwarmArgs, path: Path
) -> Path:
    from matplotlib.figure import Figure

    figure = Figure(figsize=(10, 3.6), dpi=100)
    for i, (key, name) in enumerate(
        (("mean_S", "mean coverage score S"), ("idleness_mean", "weighted idleness (steps)"))
    ):
        ax = figure.add_subplot(1, 2, i + 1)
        for label in labels:
            points = [(r["n_drones"], r[key]) for r in rows if r["policy"] == label]
            ax.plot(*zip(*points, strict=True), marker="o", label=label)
        ax.set_xscale("log", base=2)
        ax.set_xticks(list(args.n_drones), [str(n) for n in args.n_drones])
        ax.set_xlabel("drones N")
        ax.set_ylabel(name)
        ax.legend(fontsize=8)
    figure.suptitle(
        f"Swarm size ({args.temporal_update} temporal update; lower is better)", fontsize=10
    )
    figure.tight_layout()
    save_figure_atomic(figure, path)
    return path


# Command line -----------------------------------------------------------------------------


def cli_main(
    args_type: type[CommonArgs],
    runner: Callable[[Any], Path],
    description: str | None,
    argv: list[str] | None = None,
) -> int:
    """Parse ``args_type`` with tyro, run, and turn expected failures into exit code 2."""
    import tyro

    args = tyro.cli(args_type, args=argv, description=description)
    expected = (FileExistsError, FileNotFoundError, NotADirectoryError, ValueError, RuntimeError)
    try:
        out = runner(args)
    except expected as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"report written to {out / 'report.md'}")
    return 0
