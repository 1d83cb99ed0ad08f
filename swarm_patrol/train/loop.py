"""The training loop of the Double DQN drones (paper sec. 2.1 and 3.4).

One run, read top to bottom (:func:`train`):

1. Seeding: one integer ``seed`` drives torch's global generator, the learner (network
   initialisation, exploration, replay sampling) and the run's own numpy generator,
   which draws every training episode's map seed (from :data:`swarm_patrol.seeds.TRAIN`)
   and start-state seed. Nothing else is random, so a run is a function of its config.
2. Rounds: ``num_envs`` copies of the environment are reset together on fresh maps and
   stepped together for ``episode_length`` steps. Each step is one batched ``act`` for
   every drone of every copy, one ``observe`` of all transitions (time-limit ends are
   truncations, not terminations) and the gradient steps due (one per
   ``actions_per_epoch`` environment steps, counted over all copies). The copies step in
   a second thread while this one runs the gradient steps due after the step before
   (numba's kernels and torch release the GIL, so both cores work); the actions of a
   step therefore come from the weights before the latest epoch's update. A run ends
   with the first round that reaches ``total_steps``, so checkpoints fall between rounds.
3. Validation (:mod:`swarm_patrol.train.validation`) at step 0, after the round that
   crosses each multiple of ``eval.every`` and at the end; ``best.pt`` is the best
   validated network.
4. Outputs in ``{out}/{run_name}``: ``config.json``, ``validation.json``, the
   callbacks' logs (``metrics.csv``, ``speed.csv``, TensorBoard events) and
   ``checkpoints/latest.pt`` and ``best.pt`` (:mod:`swarm_patrol.train.checkpoints`).
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from swarm_patrol import seeds
from swarm_patrol.agents import DDQNConfig, DroneQLearner, MultiDroneDDQN, MultiDronePQN
from swarm_patrol.config import EnvConfig
from swarm_patrol.train.callbacks import Callback, CallbackList, default_callbacks
from swarm_patrol.train.checkpoints import RunCheckpoints, RunState, learner_config
from swarm_patrol.train.config import TrainConfig
from swarm_patrol.train.run_folder import RunFolder, open_run_folder, run_files
from swarm_patrol.train.validation import Validator
from swarm_patrol.vector import BatchedSwarmPatrol


@dataclasses.dataclass
class Run:
    """Everything one training run holds; callbacks read it (see :mod:`.callbacks`)."""

    config: TrainConfig
    run_dir: Path
    resuming: bool
    env_config: EnvConfig
    learner: DroneQLearner
    state: RunState
    rng: np.random.Generator
    threads: int
    envs: BatchedSwarmPatrol
    validator: Validator
    callbacks: Callback
    fixed_map: np.ndarray | None = None
    teacher: Any = None
    teacher_rng: np.random.Generator | None = None
    start_steps: int = 0
    refill: bool = False
    gate: DDQNConfig | None = None
    clock: float = 0.0
    session_start: float = 0.0
    stop_requested: bool = False
    checkpoints: RunCheckpoints = dataclasses.field(init=False)

    def __post_init__(self) -> None:
        self.checkpoints = RunCheckpoints(
            self.run_dir, self.learner, self.config.ddqn, self.env_config,
            self.checkpoint_extra, self.config.run.keep_top,
        )  # fmt: skip

    def request_stop(self) -> None:
        """End the run after the round in progress (``latest.pt`` is written first)."""
        self.stop_requested = True

    def checkpoint_extra(self) -> dict[str, Any]:
        """The run's own state that every checkpoint records beside the learner."""
        extra = {
            "run": self.state.to_dict(),
            "run_rng": self.rng.bit_generator.state,
            "train_config": self.config.to_dict(),
            "run_name": self.run_dir.name,
        }
        if self.teacher_rng is not None:
            extra["teacher_rng"] = self.teacher_rng.bit_generator.state
        return extra

    def save(self, name: str, include_replay: bool = False, resumable: bool = True) -> Path:
        """Write checkpoint ``name`` and tell the callbacks."""
        path = self.checkpoints.save(name, include_replay, resumable)
        self.callbacks.on_checkpoint(self, path)
        return path


def train(config: TrainConfig, callbacks: Sequence[Callback] = ()) -> Path:
    """Train, validate and checkpoint one run; returns its folder.

    With ``config.run.resume``: the options come from ``resume/config.json`` (only
    total_steps, time_limit, device, threads, progress and deterministic may change)
    and the run continues from ``checkpoints/latest.pt``, which restores the networks,
    target networks and Adam states, the learner's counters, its generators, torch's
    CPU generator, the run's own generator and counters. Log rows after the checkpoint
    are dropped. The replay is empty unless the run was made with ``save_replay``: it
    then refills, and gradient steps wait until ``learning_starts`` new environment
    steps are stored (the epochs in between are skipped, not made up). With
    ``save_replay`` a resumed run is bit-identical to one that never stopped. A run
    folder killed before its first checkpoint starts again from step 0.

    Args:
        config: The run's options.
        callbacks: More hooks, called after the built-in logs (:mod:`.callbacks`).

    Raises:
        ValueError: Bad options, or a checkpoint that does not fit the run.
        FileNotFoundError: ``resume`` lacks config.json.
        FileExistsError: A new run's folder exists and is not empty.
        CheckpointError: ``latest.pt`` is corrupt, truncated or fails its checksum, or
            records another environment config or network than the run's.
    """
    previous = torch.are_deterministic_algorithms_enabled(), torch.get_num_threads()
    try:
        folder = open_run_folder(config)
        run = _start(folder, [*default_callbacks(folder.config.run.progress), *callbacks])
        try:
            _train(run)
        finally:
            run.envs.close()
            run.callbacks.on_run_end(run)
        return run.run_dir
    finally:  # leave the caller's torch settings as they were
        torch.use_deterministic_algorithms(previous[0])
        torch.set_num_threads(previous[1])


def resolve_device(device: str) -> torch.device:
    """``auto`` as cuda when available, else cpu; a clear error for missing CUDA."""
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError(f"--device {device} asked for CUDA, but torch sees no CUDA device")
    return torch.device(device)


def make_learner(
    config: TrainConfig,
    env_config: EnvConfig,
    device: torch.device,
    seq: np.random.SeedSequence,
) -> DroneQLearner:
    """The learner of ``config.algo`` for the env's channels, seeded from ``seq``."""
    seed = int(seq.generate_state(1, dtype=np.uint64)[0])
    shape = (config.n_drones, env_config.n_channels)
    if config.algo == "pqn":
        return MultiDronePQN(
            *shape, config.ddqn, config.pqn, weights=config.weights, device=device, seed=seed,
            constant_channels=env_config.constant_channels,
        )  # fmt: skip
    return MultiDroneDDQN(
        *shape, config.ddqn, weights=config.weights, device=device, seed=seed,
        constant_channels=env_config.constant_channels,
        binary_channels=env_config.binary_channels,
    )  # fmt: skip


def _cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def _start(folder: RunFolder, callbacks: list[Callback]) -> Run:
    """Seed, build the learner, environments, teacher and validator; write the run files."""
    config = folder.config
    device = resolve_device(config.run.device)
    threads = config.run.threads or _cores()
    torch.set_num_threads(threads)
    if config.run.deterministic and device.type == "cpu":
        torch.use_deterministic_algorithms(True)
    torch.manual_seed(config.seed)
    learner_seq, run_seq = np.random.SeedSequence(config.seed).spawn(2)
    env_config = config.make_env_config(
        None if folder.fixed_map is None else folder.fixed_map.shape
    )
    learner = make_learner(config, env_config, device, learner_seq)
    rng = np.random.default_rng(run_seq)
    state = folder.restore(learner, rng, env_config)
    envs = BatchedSwarmPatrol(
        config.num_envs, relevance_map=folder.fixed_map, config=env_config, threads=1
    )
    validator = Validator(config, env_config, folder.fixed_map)
    if config.eval.greedy:
        validator.reference()
    # numba's parallel kernels (the exact optimum, the greedy baseline) share libgomp with
    # torch and reset its thread count: set it again now that they have run.
    torch.set_num_threads(threads)
    run = Run(
        config, folder.run_dir, folder.resuming, env_config, learner, state, rng, threads,
        envs, validator, CallbackList(callbacks), folder.fixed_map,
    )  # fmt: skip
    run.teacher, run.teacher_rng = folder.make_teacher(env_config)
    run.start_steps = learner.env_steps
    # A Double DQN run resumed without its replay refills it before learning again.
    run.refill = config.algo == "ddqn" and len(learner.replays[0]) == 0 and run.start_steps > 0
    run.gate = dataclasses.replace(
        config.ddqn, learning_starts=run.start_steps + config.ddqn.learning_starts
    )
    run_files(run, str(device))
    if run.resuming:
        run.checkpoints.clean_after_resume(state)
    run.callbacks.on_run_start(run)
    return run


def _train(run: Run) -> None:
    config = run.config
    stepper = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="swarm-patrol-env")
    run.clock = run.session_start = time.perf_counter()
    try:
        if not run.resuming:
            row = {"env_steps": 0, "episodes": 0, "updates": 0, "epsilon": run.learner.epsilon}
            timing = _validate(run, row)
            run.callbacks.on_round_end(run, row, timing)
            run.save("latest.pt", config.run.save_replay)
        while run.learner.env_steps < config.planned_steps:
            steps_before = run.learner.env_steps
            row, timing = _play_round(run, stepper)
            if _end_round(run, row, timing, steps_before):
                break
    finally:
        stepper.shutdown(wait=True)


def _end_round(run: Run, row: dict[str, Any], timing: dict[str, Any], steps_before: int) -> bool:
    """Validate and checkpoint as scheduled after a round; True when the run must stop."""
    config, state = run.config, run.state
    step = run.learner.env_steps
    limit = config.run.time_limit
    out_of_time = limit is not None and time.perf_counter() - run.session_start > 60.0 * limit
    done = step >= config.planned_steps or out_of_time
    every = config.eval.every
    if done or step // every > state.last_eval_step // every:
        timing.update(_validate(run, row))
    state.elapsed_s += time.perf_counter() - run.clock
    run.clock = time.perf_counter()
    run.callbacks.on_round_end(run, row, timing)
    every = config.run.checkpoint_every
    if done or step // every > steps_before // every or run.stop_requested:
        run.save("latest.pt", config.run.save_replay)
    return out_of_time or run.stop_requested


def _validate(run: Run, row: dict[str, Any]) -> dict[str, float]:
    """Validate the learner, record the result in ``row``, write best.pt and the kept
    networks; returns the seconds it took (``val_s``)."""
    started = time.perf_counter()
    state, step = run.state, run.learner.env_steps
    result = run.validator(run.learner)
    score = run.validator.score(result)
    is_best = score > state.best_score
    if is_best:
        state.best_score, state.best_step = score, step
    state.last_eval_step = step
    best_value = state.best_score if run.config.mode == "static" else -state.best_score
    row.update(result, val_best=best_value, is_best=is_best)
    run.callbacks.on_validation(run, result, is_best)
    if is_best:
        run.save("best.pt")
    if run.config.run.keep_top:
        kept = run.checkpoints.keep_if_top(state, score)
        if kept is not None:
            run.callbacks.on_checkpoint(run, kept)
    return {"val_s": time.perf_counter() - started}


def _reset_round(run: Run) -> tuple[np.ndarray, dict[str, Any]]:
    """Every copy starts a new episode: its map seed from the training split and the seed
    of its start states, both from the run's generator."""
    options = {}
    if run.fixed_map is None:
        options["map_seed"] = seeds.training_map_seeds(run.rng, run.config.num_envs).tolist()
    reset_seeds = run.rng.integers(0, 2**31 - 1, size=run.config.num_envs).tolist()
    obs, infos = run.envs.reset(seed=reset_seeds, options=options)
    if run.teacher is not None:
        run.teacher.set_maps(run.envs.relevance_maps)
        torch.set_num_threads(run.threads)  # numba's kernel reset libgomp's count
    return obs, infos


def _behaviour(run: Run, obs: np.ndarray, infos: dict[str, Any]) -> np.ndarray:
    """The actions the drones take: epsilon-greedy, and the teacher's with its probability."""
    mask = infos["action_mask"] if run.config.action_mask else None
    actions = run.learner.act(obs, action_mask=mask)
    if run.teacher is not None:
        taught = run.teacher.teach(infos)  # -1: no advice for that drone
        follow = (run.teacher_rng.random(taught.shape) < run.config.teacher.prob) & (taught >= 0)
        actions = np.where(follow, taught, actions)
    return actions


@dataclasses.dataclass
class _Round:
    """What one round adds up, for its metrics.csv and speed.csv rows."""

    ctor_best: np.ndarray
    returns: np.ndarray
    coverage: np.ndarray
    losses: list[float] = dataclasses.field(default_factory=list)
    q_means: list[float] = dataclasses.field(default_factory=list)
    grad_norms: list[float] = dataclasses.field(default_factory=list)
    env_s: float = 0.0
    wait_s: float = 0.0
    update_s: float = 0.0

    def updates(self, run: Run) -> None:
        """The gradient steps due now (the epoch schedule; a resumed run's refill gate)."""
        tick = time.perf_counter()
        learner = run.learner
        if run.refill and learner.env_steps < run.gate.learning_starts:
            with learner_config(learner, run.gate):
                info = learner.maybe_update()
        else:
            run.refill = False
            info = learner.maybe_update()
        if info is not None:
            self.losses.append(info["loss"])
            self.q_means.append(info["q_mean"])
            self.grad_norms.append(info["grad_norm"])
        self.update_s += time.perf_counter() - tick


def _timed_step(envs: BatchedSwarmPatrol, actions: np.ndarray) -> tuple[tuple[Any, ...], float]:
    tick = time.perf_counter()
    result = envs.step(actions)
    return result, time.perf_counter() - tick


def _play_round(
    run: Run, stepper: concurrent.futures.Executor
) -> tuple[dict[str, Any], dict[str, Any]]:
    """One round: every copy flies one training episode; returns its two log rows."""
    config, learner = run.config, run.learner
    started, steps_before, updates_before = (
        time.perf_counter(),
        learner.env_steps,
        learner.n_updates,
    )
    obs, infos = _reset_round(run)
    shape = (config.num_envs, config.n_drones)
    tally = _Round(infos["ctor"].copy(), np.zeros(shape), np.zeros(config.num_envs))
    for t in range(config.episode_length):
        mask = infos["action_mask"] if config.action_mask else None
        actions = _behaviour(run, obs, infos)
        future = stepper.submit(_timed_step, run.envs, actions)
        if t > 0:  # the updates due after the previous step run while the copies step
            tally.updates(run)
        tick = time.perf_counter()
        (next_obs, rewards, terminations, truncations, infos), spent = future.result()
        tally.wait_s += time.perf_counter() - tick
        tally.env_s += spent
        last = t == config.episode_length - 1
        if truncations.any() != last:
            raise RuntimeError("training episodes must all end after episode_length")
        # At the time limit the env has already reset: store the real last observation,
        # not terminal (truncation), as the learner expects.
        final_obs = infos["final_obs"] if last else next_obs
        now = infos["final_info"] if last else infos
        tally.ctor_best = np.maximum(tally.ctor_best, now["ctor"])
        next_mask = now["action_mask"] if config.action_mask else None
        learner.observe(
            obs, actions, rewards, final_obs, terminations, truncations, mask, next_mask
        )
        tally.returns += rewards
        tally.coverage += now["coverage_score"]
        if last:  # a round ends with no update left pending
            tally.updates(run)
        obs = next_obs
    run.state.episodes += config.num_envs
    run.state.rounds += 1
    return _round_rows(run, tally, now, time.perf_counter() - started, steps_before, updates_before)


def _round_rows(
    run: Run, tally: _Round, now: dict[str, Any], round_s: float, steps: int, updates: int
) -> tuple[dict[str, Any], dict[str, Any]]:
    learner = run.learner
    row = {
        "env_steps": learner.env_steps,
        "episodes": run.state.episodes,
        "updates": learner.n_updates,
        "epsilon": learner.epsilon,
        "episode_ctor_best": float(tally.ctor_best.mean()),
        "episode_ctor_final": float(now["ctor"].mean()),
        "episode_return": float(tally.returns.mean()),
        "coverage_score": float(tally.coverage.mean() / run.config.episode_length),
        "loss": _mean(tally.losses),
        "q_mean": _mean(tally.q_means),
        "grad_norm": _mean(tally.grad_norms),
    }
    n_steps, n_updates = learner.env_steps - steps, learner.n_updates - updates
    timing = {
        "env_steps_per_s": n_steps / round_s,
        "updates_per_s": n_updates / round_s,
        "update_ms": 1e3 * tally.update_s / n_updates if n_updates else None,
        "update_fraction": tally.update_s / round_s,
        "env_fraction": tally.env_s / round_s,
        "wait_fraction": tally.wait_s / round_s,
    }
    return row, timing


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None
