"""Training loop of the Double DQN drones (paper sec. 2.1 and 3.4; DESIGN sections 8 and 9).

``python -m training.train`` parses :class:`TrainConfig` with tyro and calls
:func:`train`; everything else lives here so the script stays a few lines (DESIGN
section 1). One run, read top to bottom:

1. Seeding: one integer ``seed`` drives torch's global generator, the learner (network
   initialisation, exploration, replay sampling) and the run's own numpy generator,
   which draws every training episode's map seed (from :data:`swarm_patrol.seeds.TRAIN`)
   and start-state seed. Nothing else is random, so a run is a function of its config.
2. Rounds: ``num_envs`` copies of the environment (:class:`~swarm_patrol.vector.
   BatchedSwarmPatrol`) are reset together on fresh maps and stepped together for
   ``episode_length`` steps; every step is one batched ``act`` for every drone of every
   copy, one ``observe`` of all transitions (time-limit ends are truncations, not
   terminations: ``dones`` are 0) and ``maybe_update`` (one gradient step per
   ``actions_per_epoch`` environment steps, counted over all copies). A round adds
   ``num_envs x episode_length`` environment steps; the run ends with the first round
   that reaches ``total_steps``, so episodes are never cut and every checkpoint falls
   between rounds, where the environment holds no state worth saving.
3. Validation (DESIGN section 9): the greedy policy (argmax of the online Q-values) on the
   first ``eval_maps`` maps of :data:`swarm_patrol.seeds.VALIDATION` (disjoint from the
   training seeds; asserted), from ``eval_starts`` fixed lattice starts per map drawn by
   :func:`swarm_patrol.experiments.start_states` with seed 0 (the same starts as
   ``python -m evaluation.static --split validation --seed 0``). Static: the mean over
   runs of the best CTOR along the trajectory divided by the map's exact optimum at
   K = 8 (:func:`swarm_patrol.optimal.exact_optimum`), higher is better; dynamic: the
   mean coverage score after ``eval_burn_in`` steps, lower is better.
4. Outputs in ``{out}/{run_name}``: ``config.json``, ``metrics.csv`` (deterministic: same
   seed, byte-identical file), ``speed.csv`` (wall-clock rates), TensorBoard events
   (``charts/``, ``losses/``, ``val/``, ``speed/``), ``validation.json`` (the validation
   maps, their optima and the greedy baseline's scores) and ``checkpoints/latest.pt``
   and ``checkpoints/best.pt`` (atomic, :func:`swarm_patrol.agents.save_checkpoint`).

Resume (``resume=DIR``) reads ``DIR/config.json`` and ``DIR/checkpoints/latest.pt`` and
continues to ``total_steps``; see :func:`train` and ``docs/training.md`` for exactly what
is restored and what is not (the replay, unless ``save_replay``).
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import csv
import dataclasses
import io
import json
import math
import os
import sys
import time
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch

from swarm_patrol import seeds
from swarm_patrol.agents import (
    NETWORKS,
    WEIGHTS,
    CheckpointError,
    DDQNConfig,
    MultiDroneDDQN,
    load_checkpoint,
    masked_q,
    save_checkpoint,
)
from swarm_patrol.config import MODES, EnvConfig
from swarm_patrol.core.maps import load_relevance_map, random_relevance_map
from swarm_patrol.teacher import TEACHERS, GreedyTeacher, OptimumTeacher
from swarm_patrol.vector import BatchedSwarmPatrol

#: ``total_steps`` of a new run when none is given.
DEFAULT_TOTAL_STEPS = 200_000
#: Lattice size of the exact optimum that validation divides by (the paper's setting).
OPTIMUM_K = 8
#: Options that ``--resume`` may change; every other option comes from the saved run.
RESUME_OVERRIDES = ("total_steps", "time_limit", "device", "threads", "progress", "deterministic")

#: Columns of metrics.csv, in order. Every value is a function of the config alone.
METRIC_FIELDS = (
    "env_steps",
    "episodes",
    "updates",
    "epsilon",
    "episode_ctor_best",
    "episode_ctor_final",
    "episode_return",
    "coverage_score",
    "loss",
    "q_mean",
    "grad_norm",
    "val_ctor",
    "val_ctor_frac",
    "val_coverage",
    "val_best",
    "is_best",
)
#: Columns of speed.csv (wall-clock; differs between runs).
SPEED_FIELDS = (
    "env_steps",
    "elapsed_s",
    "env_steps_per_s",
    "updates_per_s",
    "update_ms",
    "update_fraction",
    "env_fraction",
    "wait_fraction",
    "val_s",
)


def _positive_int(name: str, value: Any, low: int = 1) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ValueError(f"TrainConfig.{name} must be an int >= {low}, got {value!r}")


def _choice(name: str, value: Any, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ValueError(f"TrainConfig.{name} must be one of {allowed}, got {value!r}")


SAVED_BEFORE: dict[str, Any] = {"overlap": False, "fold_camera": False}
"""How runs recorded before an option existed ran: the value ``TrainConfig.from_dict``
gives that option when a saved config lacks it (not the option's default, which new
runs get)."""


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Train Double DQN drones on swarm_patrol (paper sec. 3.4; DESIGN section 8).

    Defaults are the quick CPU setup that learned in the project's probe (CPU network,
    Adam 3e-4, Huber, gradient clip 10, tau 0.005, batch 128, one update per 8
    environment steps, 16 copies, 128-step episodes on a new random map each, reward
    100 x delta CTOR, gamma 0.9). The paper's setting: ``--network paper --loss mse
    --batch-size 32 --actions-per-epoch 20 --reward-scale 1``.
    """

    # --- the task ---------------------------------------------------------------------
    n_drones: int = 1
    """Number of drones N sharing one map (1 is the paper)."""
    weights: Literal["shared", "independent"] = "shared"
    """'shared': one network and replay fed by every drone; 'independent': one per drone."""
    mode: Literal["static", "dynamic"] = "static"
    """'static': reach the best view of a fixed map; 'dynamic': patrol a map whose observed
    cells lose relevance (eq. 21)."""
    network: Literal["cpu", "paper"] = "cpu"
    """Q-network: 'paper' (DESIGN section 8, 14.8M parameters) or 'cpu' (607k, ~11x faster
    updates on CPU; see docs/agents.md)."""
    map_file: Path | None = None
    """A relevance map (.npy or image) to train on; None: a new random map per episode, its
    seed drawn from the training split (swarm_patrol.seeds.TRAIN) by the run's generator."""
    total_steps: int | None = None
    """Environment steps (joint steps, summed over copies) to train for; the run stops after
    the first whole round (num_envs x episode_length steps) that reaches it. None: 200,000
    for a new run, the saved run's value with --resume."""
    seed: int = 1
    """Seed of everything random in the run (networks, exploration, replay, maps, starts)."""
    device: str = "auto"
    """Torch device: 'auto' (cuda if available, else cpu), 'cpu', 'cuda' or 'cuda:N'."""
    out: Path = Path("runs")
    """Parent folder of the run folder."""
    run_name: str | None = None
    """Name of the run folder; None: swarm_patrol__{mode}_n{N}_{weights}__{seed}__{unix time}."""
    resume: Path | None = None
    """A run folder to continue from its checkpoints/latest.pt; its config.json supplies
    every option except total_steps, time_limit, device, threads, progress and
    deterministic."""

    init_from: Path | None = None
    """A checkpoint (a policy.pt, or a run's best.pt or latest.pt) whose online weights start
    every network, online and target, instead of a fresh initialisation: one shared network
    starts each drone's network of an independent-weights run. Same network type and
    observation channels; replay, optimiser, exploration and counters start afresh (set
    --eps-start for a warm start). Its own training time is not this run's."""

    # --- environment -------------------------------------------------------------------
    num_envs: int = 16
    """Environment copies stepped together (one batched act per step for all)."""
    episode_length: int = 128
    """Steps per training episode (each episode starts on a new map)."""
    reward_scale: float = 100.0
    """Reward = scale x (CTOR(s') - CTOR(s)) (eq. 20 with a scale; the paper uses 1)."""
    observe_others: bool = False
    """Add the other drones' footprints as a third observation channel."""
    observe_base: bool = False
    """Add the base map R / max(R), what each cell recovers to, as an observation channel
    (EnvConfig.observe_base; a deviation from the paper's observation)."""
    observe_camera: bool = False
    """Add the drone's altitude, tilt and focal length as three constant observation
    channels (EnvConfig.observe_camera; a deviation from the paper's observation)."""
    best_reward: bool = False
    """Static mode: reward the improvement of the drone's best CTOR so far (EnvConfig
    reward='best', whose rewards sum to the static suite's measure) and show that best as
    one more constant observation channel (observe_best); deviations from eq. 20 and the
    paper's observation."""
    action_mask: bool = False
    """Explore and act over the actions the env's infos action_mask allows (those no
    range blocks), bootstrap the target over the legal actions of s' (and advantage
    learning's max over those of s), and validate greedily over the legal actions, as
    the evaluation suite flies a policy; False: every action (the paper)."""
    env_config: Path | None = None
    """JSON file of an EnvConfig for every other environment option (camera, penalty k,
    temporal update, separation, ...); the options above override its fields."""

    # --- Double DQN (swarm_patrol.agents.DDQNConfig) -----------------------------------
    gamma: float = 0.9
    """Discount factor (0.98 inflated the Q-values in the probe)."""
    lr: float = 3e-4
    """Adam learning rate (at step 0 with --lr-end)."""
    lr_end: float | None = None
    """None: a constant rate. Else the rate falls linearly with the environment steps from
    lr to lr_end at total_steps (the planned steps; a --resume with another total_steps
    re-plans the rest of the decay)."""
    batch_size: int = 128
    """Mini-batch per network and gradient step."""
    tau: float = 0.005
    """Soft target update factor (eq. 13)."""
    loss: Literal["huber", "mse"] = "huber"
    """TD loss: 'huber' or 'mse' (eq. 9, the paper's)."""
    huber_delta: float = 1.0
    """Threshold of the Huber loss."""
    grad_clip: float | None = 10.0
    """Max global gradient 2-norm per network; None: no clipping."""
    target: Literal["double", "target", "clipped"] = "double"
    """'double' (eq. 12, Double DQN), 'target' (eq. 11) or 'clipped': the smaller of the
    target and online networks' values of the online network's choice (a deviation from
    the paper, against overestimation at long horizons; docs/agents.md)."""
    advantage_alpha: float = 0.0
    """Advantage learning (Bellemare et al. 2016; a deviation from the paper): the target
    less alpha x (max_b Q_target(s, b) - Q_target(s, a)), which widens the gap between the
    best action and the others and keeps the greedy policy; in [0, 1), 0: off."""
    eps_start: float = 1.0
    """Exploration rate at step 0 (eq. 8)."""
    eps_end: float = 0.05
    """Asymptotic exploration rate."""
    eps_decay: float = 10_000.0
    """e-folding time of epsilon, environment steps."""
    replay_capacity: int = 100_000
    """Transitions per replay memory (100,000 at 2 channels: 1.74 GB)."""
    learning_starts: int = 1_000
    """Environment steps before the first gradient step (and after a resume, see docs)."""
    actions_per_epoch: int = 8
    """Environment steps (over all copies) per epoch; each epoch ends in updates_per_epoch
    gradient steps (paper: 20)."""
    updates_per_epoch: int = 1
    """Gradient steps per network per epoch."""
    n_step: int = 1
    """Steps n of the returns in the Double-DQN target (1: eq. 12 as written; n > 1 sums n
    discounted rewards and bootstraps with gamma^n; docs/agents.md)."""
    fold_camera: bool = True
    """Gradient steps fold the constant camera channels (observe_camera) into the first
    convolution's bias instead of convolving them: the same function, 1.2-1.5x faster
    steps, other float rounding. Runs saved before this option existed read it as False;
    --no-fold-camera replays them byte for byte."""

    # --- teacher (static mode; swarm_patrol.teacher) -----------------------------------
    teacher: Literal["none", "optimum", "greedy"] = "none"
    """Static mode: a teacher that reads the training map labels every stored transition
    (DQfD large-margin loss, weight teacher_weight) and takes the behaviour action with
    probability teacher_prob (roll-in). 'optimum' flies to the map's exact K =
    teacher_lattice optimum and then climbs; 'greedy' is the one-step lookahead.
    Training only: the policy is still the network alone (swarm_patrol.teacher)."""
    teacher_weight: float = 0.0
    """lambda of the teacher's margin loss added to the TD loss; 0: the teacher only leads
    the behaviour (with the CPU network the margin loss held learning back: docs/training.md)."""
    teacher_margin: float = 0.8
    """Margin l(a_T, a) of the teacher loss, in Q units (reward scale x CTOR)."""
    teacher_prob: float = 0.3
    """Probability that a drone's behaviour action is the teacher's instead of the
    epsilon-greedy one (with teacher='optimum'); 0: the teacher only labels."""
    teacher_lattice: int = 8
    """K of the exact optimum the teacher flies to (8: about 6 ms per map)."""
    value_ceiling: float | None = None
    """With best_reward and teacher='optimum': cap every bootstrap value at reward_scale x
    max(0, H c* - B(s')), H this number (>= 1), c* the training map's exact optimum CTOR on
    the teacher's lattice and B(s') the drone's best CTOR so far at s': what its flight
    can still gain. Training only (the network never sees c*); H > 1 leaves room for
    views of the finer flight lattice above c*. None: no cap (the paper)."""

    # --- validation, checkpoints, logging ----------------------------------------------
    eval_every: int = 20_000
    """Validate after the round that crosses each multiple of this many environment steps
    (and at step 0 and at the end)."""
    eval_maps: int = 16
    """Validation maps: the first M seeds of swarm_patrol.seeds.VALIDATION."""
    eval_starts: int = 4
    """Greedy runs per validation map, from fixed lattice starts."""
    eval_drones: int | None = None
    """Drones flown in each validation run; None: n_drones. Another count needs shared
    weights (the one network acts for each drone), e.g. 1 to select a four-drone
    network for one drone's patrol."""
    eval_steps: int | None = None
    """Steps per validation run; None: 200 (static) or 1000 (dynamic), the protocol's."""
    eval_burn_in: int = 100
    """Dynamic mode: steps skipped before averaging the coverage score."""
    eval_greedy: bool = True
    """Static mode: also score the greedy one-step baseline once on the validation runs
    (validation.json, TensorBoard val/greedy_ctor_frac) as a reference."""
    checkpoint_every: int = 20_000
    """Write checkpoints/latest.pt after the round that crosses each multiple of this many
    environment steps (and at the end)."""
    keep_top: int = 0
    """Also keep the K best validated networks as checkpoints/top/step_{env_steps}.pt
    (policy-only, 2.4 MB each for the CPU network), for a second selection on more
    validation maps (python -m training.select); 0: best.pt alone."""
    save_replay: bool = False
    """Store the replay contents in latest.pt too, for a bit-exact resume (large files)."""
    time_limit: float | None = None
    """Wall-clock budget in minutes: stop (validate and checkpoint) after the first round
    that ends past it, before total_steps; --resume continues. Where it stops depends on
    the machine's speed, so metrics.csv is then a prefix of the deterministic file."""
    threads: int | None = None
    """Torch CPU threads; None: every core this process may use (on a busy shared machine
    one thread is often faster: see docs/training.md)."""
    deterministic: bool = True
    """torch.use_deterministic_algorithms(True) on CPU (same seed, same metrics.csv)."""
    progress: bool = True
    """Show a tqdm progress bar with live metrics on stderr."""
    overlap: bool = True
    """Step the environment copies in a second thread while the learner runs the gradient
    steps of the step before, so neither waits for the other; the actions of a step then
    come from the weights before the latest epoch's update (a one-epoch lag). False: the
    strictly sequential act, step, observe, update loop."""

    def __post_init__(self) -> None:
        _positive_int("n_drones", self.n_drones)
        _choice("weights", self.weights, WEIGHTS)
        _choice("mode", self.mode, MODES)
        _choice("network", self.network, tuple(sorted(NETWORKS)))
        if self.total_steps is not None:
            _positive_int("total_steps", self.total_steps)
        _positive_int("seed", self.seed, 0)
        if not isinstance(self.device, str) or not (
            self.device in ("auto", "cpu", "cuda")
            or (self.device.startswith("cuda:") and self.device[5:].isdigit())
        ):
            raise ValueError(
                f"TrainConfig.device must be 'auto', 'cpu', 'cuda' or 'cuda:N', got {self.device!r}"
            )
        if self.run_name is not None and (
            not self.run_name or "/" in self.run_name or self.run_name in (".", "..")
        ):
            raise ValueError(
                f"TrainConfig.run_name must be a plain folder name, got {self.run_name!r}"
            )
        _positive_int("num_envs", self.num_envs)
        _positive_int("episode_length", self.episode_length)
        for name in ("eval_every", "eval_maps", "eval_starts", "checkpoint_every"):
            _positive_int(name, getattr(self, name))
        _positive_int("keep_top", self.keep_top, 0)
        if self.eval_maps > len(seeds.VALIDATION):
            raise ValueError(
                f"TrainConfig.eval_maps must be <= {len(seeds.VALIDATION)} (the validation "
                f"split), got {self.eval_maps}"
            )
        if self.eval_steps is not None:
            _positive_int("eval_steps", self.eval_steps)
        if self.eval_drones is not None:
            _positive_int("eval_drones", self.eval_drones)
            if self.eval_drones != self.n_drones and self.weights != "shared":
                raise ValueError(
                    f"TrainConfig.eval_drones={self.eval_drones} differs from n_drones="
                    f"{self.n_drones}: only shared weights can fly another number of drones "
                    "(independent weights have one network per drone)"
                )
        _positive_int("eval_burn_in", self.eval_burn_in, 0)
        if self.best_reward is True and self.mode != "static":
            raise ValueError(
                "TrainConfig.best_reward needs mode='static' (the best CTOR so far is of a "
                f"fixed map), got mode={self.mode!r}"
            )
        _choice("teacher", self.teacher, TEACHERS)
        if self.teacher != "none" and self.mode != "static":
            raise ValueError(
                f"TrainConfig.teacher={self.teacher!r} needs mode='static' (a dynamic map "
                "has no fixed map to label with)"
            )
        if not (
            isinstance(self.teacher_prob, (int, float))
            and not isinstance(self.teacher_prob, bool)
            and 0.0 <= self.teacher_prob <= 1.0
        ):
            raise ValueError(
                f"TrainConfig.teacher_prob must be a number in [0, 1], got {self.teacher_prob!r}"
            )
        _positive_int("teacher_lattice", self.teacher_lattice, 2)
        if self.value_ceiling is not None:
            if (
                isinstance(self.value_ceiling, bool)
                or not isinstance(self.value_ceiling, (int, float))
                or not self.value_ceiling >= 1.0
                or not math.isfinite(self.value_ceiling)
            ):
                raise ValueError(
                    "TrainConfig.value_ceiling must be None or a finite number >= 1 (the "
                    f"headroom over the map's optimum), got {self.value_ceiling!r}"
                )
            if not (self.best_reward is True and self.teacher == "optimum"):
                raise ValueError(
                    "TrainConfig.value_ceiling needs best_reward=True (the value it bounds "
                    "is the best view still to gain) and teacher='optimum' (which computes "
                    f"the map's optimum), got best_reward={self.best_reward!r}, "
                    f"teacher={self.teacher!r}"
                )
        if self.mode == "dynamic" and self.eval_burn_in >= self.validation_steps:
            raise ValueError(
                f"TrainConfig.eval_burn_in ({self.eval_burn_in}) must be < the validation "
                f"steps ({self.validation_steps})"
            )
        if self.threads is not None:
            _positive_int("threads", self.threads)
        if self.time_limit is not None and not (
            isinstance(self.time_limit, (int, float)) and self.time_limit > 0
        ):
            raise ValueError(
                f"TrainConfig.time_limit must be a number of minutes > 0, got {self.time_limit!r}"
            )
        for name in (
            "observe_others",
            "observe_base",
            "observe_camera",
            "best_reward",
            "action_mask",
            "fold_camera",
            "eval_greedy",
            "save_replay",
            "deterministic",
            "progress",
            "overlap",
        ):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"TrainConfig.{name} must be a bool, got {getattr(self, name)!r}")
        # Validate the DDQN and environment fields here, so a bad option fails before any work.
        self.ddqn_config()
        if self.env_config is None:
            self.make_env_config()

    # ----------------------------------------------------------------- derived configs

    @property
    def planned_steps(self) -> int:
        """``total_steps`` with the new-run default filled in."""
        return DEFAULT_TOTAL_STEPS if self.total_steps is None else self.total_steps

    @property
    def round_steps(self) -> int:
        """Environment steps per round: every copy runs one whole episode."""
        return self.num_envs * self.episode_length

    @property
    def validation_drones(self) -> int:
        """Drones flown in each validation run (eval_drones, else n_drones)."""
        return self.n_drones if self.eval_drones is None else self.eval_drones

    @property
    def validation_steps(self) -> int:
        """Steps per validation run."""
        if self.eval_steps is not None:
            return self.eval_steps
        return 200 if self.mode == "static" else 1000

    def ddqn_config(self) -> DDQNConfig:
        """The learner's hyper-parameters."""
        channels = EnvConfig(
            observe_others=self.observe_others,
            observe_base=self.observe_base,
            observe_camera=self.observe_camera,
            observe_best=self.best_reward,
        )
        return DDQNConfig(
            network=self.network,
            gamma=self.gamma,
            lr=self.lr,
            lr_end=self.lr_end,
            lr_decay_steps=self.planned_steps,
            batch_size=self.batch_size,
            tau=self.tau,
            loss=self.loss,
            huber_delta=self.huber_delta,
            grad_clip=self.grad_clip,
            target=self.target,
            eps_start=self.eps_start,
            eps_end=self.eps_end,
            eps_decay=self.eps_decay,
            replay_capacity=self.replay_capacity,
            learning_starts=self.learning_starts,
            actions_per_epoch=self.actions_per_epoch,
            updates_per_epoch=self.updates_per_epoch,
            n_step=self.n_step,
            teacher_weight=self.teacher_weight if self.teacher != "none" else 0.0,
            teacher_margin=self.teacher_margin,
            advantage_alpha=self.advantage_alpha,
            # The camera and best-so-far channels are constant planes: one value each.
            replay_constant_channels=channels.constant_channels,
            # The footprints are bit-packed; the base map, like channel 0, is dense.
            replay_binary_channels=channels.binary_channels,
            fold_constant_channels=self.fold_camera,
        )

    def make_env_config(self, map_shape: tuple[int, int] | None = None) -> EnvConfig:
        """The training environment's config: ``env_config``'s file (or the defaults)
        with this config's task fields; ``map_shape`` that of ``map_file`` if given."""
        base = EnvConfig()
        if self.env_config is not None:
            base = EnvConfig.from_json(Path(self.env_config).read_text())
        changes: dict[str, Any] = {
            "n_drones": self.n_drones,
            "mode": self.mode,
            "max_cycles": self.episode_length,
            "reward_scale": self.reward_scale,
            "observe_others": self.observe_others,
            "observe_base": self.observe_base,
            "observe_camera": self.observe_camera,
            "observe_best": self.best_reward,
        }
        if self.best_reward:
            changes["reward"] = "best"
        if map_shape is not None:
            changes["map_shape"] = tuple(map_shape)
        return base.replace(**changes)

    # ------------------------------------------------------------------ serialisation

    def to_dict(self) -> dict[str, Any]:
        """JSON-compatible dict of every field (paths as strings)."""
        out = dataclasses.asdict(self)
        for key, value in out.items():
            if isinstance(value, Path):
                out[key] = str(value)
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> TrainConfig:
        """Inverse of :meth:`to_dict`. A field missing from ``data`` takes its default,
        except those of :data:`SAVED_BEFORE`: a run recorded before such an option
        existed ran the old way, so it resumes and exports as it ran.

        Raises:
            ValueError: On unknown fields or invalid values.
        """
        fields = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - set(fields))
        if unknown:
            raise ValueError(f"TrainConfig has no fields {unknown}")
        kwargs = {**SAVED_BEFORE, **data}
        for key in ("map_file", "out", "resume", "env_config", "init_from"):
            if kwargs.get(key) is not None:
                kwargs[key] = Path(kwargs[key])
        return cls(**kwargs)


# Output files ---------------------------------------------------------------------------


def _fmt(value: Any) -> str:
    """A CSV cell: empty for None/NaN, ints as ints, floats with 10 significant digits."""
    if value is None:
        return ""
    if isinstance(value, (bool, np.bool_)):
        return str(int(value))
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    value = float(value)
    if math.isnan(value):
        return ""
    return f"{value:.10g}"


class CsvLog:
    """An append-only CSV file with fixed columns, flushed after every row.

    Args:
        path: The file; created with a header if missing.
        fields: Column names.
        keep_until: If given (resume), rows whose ``env_steps`` exceed it are dropped
            first, so that rows written after the checkpoint and before a crash do not
            appear twice.
    """

    def __init__(self, path: Path, fields: tuple[str, ...], keep_until: int | None = None):
        self.path = path
        self.fields = fields
        if keep_until is not None and path.exists():
            self._truncate(keep_until)
        new = not path.exists()
        self._file = open(path, "a", newline="", encoding="utf-8")
        self._writer = csv.writer(self._file, lineterminator="\n")
        if new:
            self._writer.writerow(fields)
            self._file.flush()

    def _truncate(self, keep_until: int) -> None:
        with open(self.path, newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
        if not rows or tuple(rows[0]) != self.fields:
            raise ValueError(
                f"{str(self.path)!r} does not have the columns this code writes {self.fields}"
            )
        column = rows[0].index("env_steps")
        kept = [rows[0]] + [r for r in rows[1:] if r and int(r[column]) <= keep_until]
        buffer = io.StringIO()
        csv.writer(buffer, lineterminator="\n").writerows(kept)
        tmp = self.path.with_name(f".{self.path.name}.tmp")
        tmp.write_text(buffer.getvalue(), encoding="utf-8")
        os.replace(tmp, self.path)

    def write(self, row: Mapping[str, Any]) -> None:
        """Append one row (missing columns are empty) and flush it."""
        self._writer.writerow([_fmt(row.get(name)) for name in self.fields])
        self._file.flush()

    def close(self) -> None:
        self._file.close()


def _write_json_atomic(path: Path, data: Mapping[str, Any]) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=False) + "\n", encoding="utf-8")
    os.replace(tmp, path)


# Validation -----------------------------------------------------------------------------


def validation_map_seeds(count: int) -> list[int]:
    """The first ``count`` validation seeds, checked disjoint from the training split."""
    chosen = seeds.map_seeds("validation", count)
    seeds.check_disjoint(
        {"train": seeds.TRAIN, "validation": range(chosen[0], chosen[-1] + 1), "test": seeds.TEST}
    )
    if any(seeds.split_of(s) != "validation" for s in chosen):
        raise AssertionError("validation map seeds must all lie in seeds.VALIDATION")
    return chosen


class Validator:
    """Greedy runs of the learner on held-out maps from fixed starts (DESIGN section 9).

    Args:
        config: The run's options (``eval_*`` fields, mode).
        env_config: The training environment's config; validation runs the same world
            for :attr:`TrainConfig.validation_steps` steps.
        fixed_map: The training map when ``map_file`` is given (then validation scores
            held-out starts on that map), else None (held-out random maps).
    """

    def __init__(
        self, config: TrainConfig, env_config: EnvConfig, fixed_map: np.ndarray | None
    ) -> None:
        from swarm_patrol.experiments import start_states

        self.mode = config.mode
        self.steps = config.validation_steps
        self.burn_in = config.eval_burn_in
        self.env_config = env_config.replace(
            max_cycles=self.steps, n_drones=config.validation_drones
        )
        self.map_seeds = validation_map_seeds(config.eval_maps)
        self.fixed_map = fixed_map
        shape = self.env_config.map_shape
        self.maps = [
            fixed_map if fixed_map is not None else random_relevance_map(shape, s)
            for s in self.map_seeds
        ]
        self.runs = [(m, r) for m in range(len(self.maps)) for r in range(config.eval_starts)]
        self.starts = [start_states(0, self.map_seeds[m], r, self.env_config) for m, r in self.runs]
        self.env = BatchedSwarmPatrol(
            len(self.runs), relevance_map=fixed_map, config=self.env_config, threads=1
        )
        self.optima: list[float] | None = None
        if self.mode == "static":
            from swarm_patrol.optimal import exact_optimum

            optimum_config = self.env_config.replace(max_cycles=None)
            self.optima = [
                float(exact_optimum(m, OPTIMUM_K, config=optimum_config, top=1).ctor)
                for m in self.maps
            ]
        self.greedy: dict[str, Any] | None = None
        self.action_mask = config.action_mask

    def reference(self) -> dict[str, Any]:
        """The greedy one-step baseline on the same runs (static mode), computed once."""
        if self.greedy is None and self.mode == "static":
            from swarm_patrol.experiments import run_episodes

            maps = [self.maps[m] for m, _ in self.runs]
            episodes = run_episodes(
                self.env_config, "greedy", maps, self.starts, [r for _, r in self.runs]
            )
            fractions = [
                float(np.mean(episode.ctor.max(axis=0) / self.optima[m]))  # per drone
                for (m, _), episode in zip(self.runs, episodes, strict=True)
            ]
            self.greedy = {"greedy_ctor_frac": float(np.mean(fractions))}
        return self.greedy or {}

    def describe(self) -> dict[str, Any]:
        """What validation runs on (for validation.json)."""
        return {
            "split": "validation",
            "map_seeds": self.map_seeds if self.fixed_map is None else None,
            "fixed_map": self.fixed_map is not None,
            "start_seed": 0,
            "starts_per_map": len(self.runs) // len(self.maps),
            "drones": self.env_config.n_drones,
            "steps": self.steps,
            "burn_in": self.burn_in if self.mode == "dynamic" else None,
            "optimum_k": OPTIMUM_K if self.mode == "static" else None,
            "optima": self.optima,
            **(self.greedy or {}),
        }

    def __call__(self, learner: MultiDroneDDQN) -> dict[str, float]:
        """Run every validation episode greedily; returns the metrics.

        Actions are the argmax of the online Q-values (ties to the lowest id; over the
        legal actions with ``TrainConfig.action_mask``) — the same as
        ``learner.act(obs, epsilon=0)`` without drawing from the learner's exploration
        generator, so validation never changes the training trajectory.
        """
        options: dict[str, Any] = {"states": self.starts}
        if self.fixed_map is None:
            options["map_seed"] = [self.map_seeds[m] for m, _ in self.runs]
        obs, infos = self.env.reset(seed=[r for _, r in self.runs], options=options)
        best = infos["ctor"].copy()
        coverage = np.zeros(len(self.runs))
        for t in range(self.steps):
            q = learner.q_values(obs)
            if self.action_mask:
                q = masked_q(q, infos["action_mask"])
            actions = q.argmax(axis=-1)
            obs, _, _, truncations, infos = self.env.step(actions)
            now = infos["final_info"] if truncations.any() else infos
            best = np.maximum(best, now["ctor"])
            if t + 1 > self.burn_in:
                coverage += now["coverage_score"]
        result = {"val_ctor": float(best.mean())}
        if self.mode == "static":
            optima = np.array([self.optima[m] for m, _ in self.runs])
            result["val_ctor_frac"] = float(np.mean(best / optima[:, None]))
        else:
            result["val_coverage"] = float(np.mean(coverage / (self.steps - self.burn_in)))
        return result

    def score(self, result: Mapping[str, float]) -> float:
        """The model-selection score, higher is better (-coverage in dynamic mode)."""
        return result["val_ctor_frac"] if self.mode == "static" else -result["val_coverage"]

    def close(self) -> None:
        self.env.close()


# The run --------------------------------------------------------------------------------


@dataclasses.dataclass
class RunState:
    """The run's own counters, saved in every checkpoint (``extra["run"]``)."""

    episodes: int = 0
    rounds: int = 0
    best_score: float = -math.inf
    best_step: int = -1
    last_eval_step: int = -1
    elapsed_s: float = 0.0
    resumes: int = 0
    top: list[list[float]] = dataclasses.field(default_factory=list)
    """[score, env_steps] of the networks kept in checkpoints/top (keep_top), best first."""

    def to_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["best_score"] = None if math.isinf(self.best_score) else self.best_score
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RunState:
        data = dict(data)
        if data.get("best_score") is None:
            data["best_score"] = -math.inf
        return cls(**data)


def resolve_device(device: str) -> torch.device:
    """``auto`` as cuda when available, else cpu; a clear error for missing CUDA."""
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError(f"--device {device} asked for CUDA, but torch sees no CUDA device")
    return torch.device(device)


def _cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def default_run_name(config: TrainConfig) -> str:
    """``swarm_patrol__{mode}_n{N}_{weights}__{seed}__{unix time}`` (CleanRL's pattern)."""
    return (
        f"swarm_patrol__{config.mode}_n{config.n_drones}_{config.weights}__{config.seed}__"
        f"{int(time.time())}"
    )


def _resumed_config(cli: TrainConfig) -> tuple[TrainConfig, Path]:
    """The saved run's config with the options ``--resume`` may change applied.

    Options given with ``--resume`` that differ from their defaults must either be in
    :data:`RESUME_OVERRIDES` or equal the saved value.
    """
    run_dir = Path(cli.resume)
    path = run_dir / "config.json"
    if not path.is_file():
        raise FileNotFoundError(f"--resume {str(run_dir)!r}: no config.json in that folder")
    try:
        saved = TrainConfig.from_dict(json.loads(path.read_text())["train"])
    except (KeyError, TypeError, json.JSONDecodeError) as err:
        raise ValueError(f"{str(path)!r} is not a swarm_patrol training config ({err})") from err
    defaults = TrainConfig()
    changes: dict[str, Any] = {"resume": None}
    for field in dataclasses.fields(TrainConfig):
        name = field.name
        given, default = getattr(cli, name), getattr(defaults, name)
        if name == "resume" or given == default:
            continue
        if name in RESUME_OVERRIDES:
            changes[name] = given
        elif given != getattr(saved, name):
            raise ValueError(
                f"--{name.replace('_', '-')} {given} differs from the saved run's "
                f"{getattr(saved, name)!r}; with --resume only "
                f"{', '.join('--' + n.replace('_', '-') for n in RESUME_OVERRIDES)} may change"
            )
    if changes.get("total_steps") is None:
        changes["total_steps"] = saved.planned_steps
    return dataclasses.replace(saved, **changes), run_dir


def _new_run_dir(config: TrainConfig) -> Path:
    run_dir = Path(config.out) / (config.run_name or default_run_name(config))
    if run_dir.exists() and (not run_dir.is_dir() or any(run_dir.iterdir())):
        raise FileExistsError(
            f"run folder {str(run_dir)!r} exists and is not empty: choose another --run-name "
            f"or continue it with --resume {run_dir}"
        )
    return run_dir


def _check_recorded(
    checkpoint: Mapping[str, Any], path: Path, env_config: EnvConfig, ddqn: DDQNConfig
) -> None:
    """Refuse a checkpoint whose recorded environment or network differs from the run's."""
    recorded_env = checkpoint.get("env_config") or {}
    if recorded_env:
        # Fields the record predates (observe_base) had their defaults then.
        recorded_env = EnvConfig().to_dict() | dict(recorded_env)
    mine = env_config.to_dict()
    differ = sorted(k for k in set(mine) | set(recorded_env) if recorded_env.get(k) != mine.get(k))
    if differ:
        detail = ", ".join(f"{k}: {recorded_env.get(k)!r} vs {mine.get(k)!r}" for k in differ[:5])
        raise CheckpointError(
            f"{str(path)!r} was made with another environment config than this run's ({detail})"
        )
    recorded_network = (checkpoint["learner"].get("config") or {}).get("network")
    if recorded_network != ddqn.to_dict().get("network"):
        raise CheckpointError(
            f"{str(path)!r} holds network {recorded_network!r}, this run uses "
            f"{ddqn.to_dict().get('network')!r}"
        )


@contextlib.contextmanager
def _learner_config(learner: MultiDroneDDQN, config: DDQNConfig) -> Iterator[None]:
    """Temporarily give ``learner`` another config (the refill gate, see :func:`train`)."""
    saved = learner.config
    learner.config = config
    try:
        yield
    finally:
        learner.config = saved


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def train(config: TrainConfig) -> Path:
    """Train, validate and checkpoint one run; returns its folder.

    With ``config.resume``: the options come from ``resume/config.json`` (see
    :data:`RESUME_OVERRIDES`) and the run continues from ``checkpoints/latest.pt``,
    which restores the networks, target networks and Adam states, the learner's counters
    (environment steps, updates, epochs: so epsilon and the epoch schedule continue), the
    exploration and replay-sampling generators, torch's CPU generator, the run's own
    generator (the next rounds draw the same maps and starts as an uninterrupted run),
    the run counters (episodes, best validation score and step, elapsed time). Rows of
    ``metrics.csv`` and ``speed.csv`` and TensorBoard events after the checkpoint are
    dropped. The replay memory is empty unless the run was made with ``save_replay``:
    it then refills, and gradient steps wait until ``learning_starts`` new environment
    steps have been stored (the epochs in between are skipped, not made up), as at the
    start of a run. With ``save_replay`` the resumed run is bit-identical to one that
    never stopped.

    Raises:
        ValueError: Bad options, or a checkpoint that does not fit the run.
        FileNotFoundError: ``resume`` lacks config.json or checkpoints/latest.pt.
        FileExistsError: A new run's folder exists and is not empty.
        CheckpointError: ``latest.pt`` is corrupt, truncated or fails its checksum, or
            records another environment config or network than the run's.
    """
    previous = torch.are_deterministic_algorithms_enabled(), torch.get_num_threads()
    try:
        return _train(config)
    finally:  # leave the caller's torch settings as they were
        torch.use_deterministic_algorithms(previous[0])
        torch.set_num_threads(previous[1])


def _train(config: TrainConfig) -> Path:
    from torch.utils.tensorboard import SummaryWriter
    from tqdm.auto import tqdm

    resuming = config.resume is not None
    if resuming:
        config, run_dir = _resumed_config(config)
        checkpoint_path = run_dir / "checkpoints" / "latest.pt"
        if not checkpoint_path.is_file():
            raise FileNotFoundError(
                f"--resume {str(run_dir)!r}: no checkpoints/latest.pt to continue from"
            )
        checkpoint = load_checkpoint(checkpoint_path)
    else:
        run_dir = _new_run_dir(config)
        checkpoint = None

    # Seeding and threads (CleanRL: seed everything; here nothing draws from a global RNG).
    device = resolve_device(config.device)
    threads = config.threads or _cores()
    torch.set_num_threads(threads)
    if config.deterministic and device.type == "cpu":
        torch.use_deterministic_algorithms(True)
    torch.manual_seed(config.seed)
    learner_seq, run_seq = np.random.SeedSequence(config.seed).spawn(2)
    rng = np.random.default_rng(run_seq)

    fixed_map = load_relevance_map(config.map_file) if config.map_file is not None else None
    env_config = config.make_env_config(None if fixed_map is None else fixed_map.shape)
    ddqn = config.ddqn_config()
    learner = MultiDroneDDQN(
        config.n_drones,
        env_config.n_channels,
        ddqn,
        weights=config.weights,
        device=device,
        seed=int(learner_seq.generate_state(1, dtype=np.uint64)[0]),
    )
    state = RunState()
    if checkpoint is not None:
        _check_recorded(checkpoint, checkpoint_path, env_config, ddqn)
        try:
            learner.load_state_dict(checkpoint["learner"])
            extra = checkpoint["extra"]
            state = RunState.from_dict(extra["run"])
            rng.bit_generator.state = extra["run_rng"]
        except (KeyError, TypeError, ValueError, RuntimeError) as err:
            raise CheckpointError(
                f"{str(checkpoint_path)!r} does not fit the run in {str(run_dir)!r}: {err}"
            ) from err
        state.resumes += 1
    elif config.init_from is not None:
        source = load_checkpoint(config.init_from)
        try:
            learner.init_weights(source["learner"])
        except (KeyError, TypeError, ValueError, RuntimeError) as err:
            raise CheckpointError(
                f"--init-from {str(config.init_from)!r} cannot start this run: {err}"
            ) from err
    start_steps = learner.env_steps
    refill = len(learner.replays[0]) == 0 and start_steps > 0
    gate = dataclasses.replace(ddqn, learning_starts=start_steps + ddqn.learning_starts)

    envs = BatchedSwarmPatrol(
        config.num_envs, relevance_map=fixed_map, config=env_config, threads=1
    )
    teacher: OptimumTeacher | GreedyTeacher | None = None
    teacher_rng = None
    if config.teacher != "none":
        teacher = (
            OptimumTeacher(env_config, config.teacher_lattice)
            if config.teacher == "optimum"
            else GreedyTeacher(env_config)
        )
        # Its own generator, so that the default run's draws stay as they were.
        teacher_rng = np.random.default_rng([config.seed, 0x7EAC])
        if checkpoint is not None and "teacher_rng" in checkpoint["extra"]:
            teacher_rng.bit_generator.state = checkpoint["extra"]["teacher_rng"]
    validator = Validator(config, env_config, fixed_map)
    if config.eval_greedy:
        validator.reference()
    # numba's parallel kernels (the exact optimum, the greedy baseline) share libgomp with
    # torch and reset its thread count: set it again now that they have run.
    torch.set_num_threads(threads)
    if not resuming:  # the folder is made only once every option has proved usable
        (run_dir / "checkpoints").mkdir(parents=True, exist_ok=True)
        _write_json_atomic(
            run_dir / "config.json",
            {
                "train": config.to_dict(),
                "env": env_config.to_dict(),
                "ddqn": ddqn.to_dict(),
                "run_name": run_dir.name,
                "device": str(device),
                "torch": torch.__version__,
                "round_steps": config.round_steps,
            },
        )
    _write_json_atomic(run_dir / "validation.json", validator.describe())

    metrics = CsvLog(run_dir / "metrics.csv", METRIC_FIELDS, start_steps if resuming else None)
    speed = CsvLog(run_dir / "speed.csv", SPEED_FIELDS, start_steps if resuming else None)
    writer = SummaryWriter(str(run_dir), purge_step=start_steps + 1 if resuming else None)
    if not resuming:
        hparams = "\n".join(f"|{k}|{v}|" for k, v in config.to_dict().items())
        writer.add_text("hyperparameters", "|param|value|\n|-|-|\n" + hparams)
        for key, value in (validator.greedy or {}).items():
            writer.add_scalar(f"val/{key}", value, 0)

    def checkpoint_extra() -> dict[str, Any]:
        extra = {
            "run": state.to_dict(),
            "run_rng": rng.bit_generator.state,
            "train_config": config.to_dict(),
            "run_name": run_dir.name,
        }
        if teacher_rng is not None:
            extra["teacher_rng"] = teacher_rng.bit_generator.state
        return extra

    def save(name: str, include_replay: bool = False, resumable: bool = True) -> None:
        with _learner_config(learner, ddqn):  # the file records the run's real config
            save_checkpoint(
                run_dir / "checkpoints" / name,
                learner,
                env_config=env_config.to_dict(),
                extra=checkpoint_extra(),
                include_replay=include_replay,
                resumable=resumable,
            )

    top_dir = run_dir / "checkpoints" / "top"

    def top_file(step: float) -> Path:
        return top_dir / f"step_{int(step):09d}.pt"

    def keep_if_top(score: float) -> None:
        """Keep this network among the keep_top best (ties: the earlier one stays)."""
        entry = [score, learner.env_steps]
        ranked = sorted([*state.top, entry], key=lambda e: (-e[0], e[1]))
        kept, dropped = ranked[: config.keep_top], ranked[config.keep_top :]
        if entry in kept:
            save(str(top_file(entry[1]).relative_to(run_dir / "checkpoints")), resumable=False)
        for _, step in dropped:
            top_file(step).unlink(missing_ok=True)
        state.top = kept

    if config.keep_top and top_dir.is_dir():
        # Files written after the checkpoint this run resumes from: their steps run again.
        kept = {top_file(step) for _, step in state.top}
        for path in top_dir.glob("step_*.pt"):
            if path not in kept:
                path.unlink()

    def validate(row: dict[str, Any]) -> dict[str, Any]:
        started = time.perf_counter()
        result = validator(learner)
        score = validator.score(result)
        is_best = score > state.best_score
        if is_best:
            state.best_score, state.best_step = score, learner.env_steps
        state.last_eval_step = learner.env_steps
        best_value = state.best_score if config.mode == "static" else -state.best_score
        row.update(result, val_best=best_value, is_best=is_best)
        for key, value in result.items():
            writer.add_scalar(f"val/{key[4:]}", value, learner.env_steps)
        writer.add_scalar("val/best", best_value, learner.env_steps)
        if is_best:
            save("best.pt")
        if config.keep_top:
            keep_if_top(score)
        return {"val_s": time.perf_counter() - started}

    total = config.planned_steps
    bar = tqdm(
        total=total,
        initial=min(start_steps, total),
        unit="step",
        unit_scale=True,
        dynamic_ncols=True,
        disable=not config.progress,
        file=sys.stderr,
    )
    postfix: dict[str, str] = {}

    def timed_step(actions: np.ndarray) -> tuple[tuple[Any, ...], float]:
        tick = time.perf_counter()
        result = envs.step(actions)
        return result, time.perf_counter() - tick

    def run_updates(losses: list[float], q_means: list[float], grad_norms: list[float]) -> float:
        """The gradient steps due now (the epoch schedule); returns the seconds spent."""
        nonlocal refill
        tick = time.perf_counter()
        if refill and learner.env_steps < gate.learning_starts:
            with _learner_config(learner, gate):
                info = learner.maybe_update()
        else:
            refill = False
            info = learner.maybe_update()
        if info is not None:
            losses.append(info["loss"])
            q_means.append(info["q_mean"])
            grad_norms.append(info["grad_norm"])
        return time.perf_counter() - tick

    stepper = (
        concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="swarm-patrol-env")
        if config.overlap
        else None
    )
    clock = session_start = time.perf_counter()
    try:
        if not resuming:
            row = {"env_steps": 0, "episodes": 0, "updates": 0, "epsilon": learner.epsilon}
            timing = validate(row)
            metrics.write(row)
            speed.write({"env_steps": 0, "elapsed_s": 0.0, **timing})
            save("latest.pt", config.save_replay)

        while learner.env_steps < total:
            round_start = time.perf_counter()
            round_steps, round_updates, update_s = learner.env_steps, learner.n_updates, 0.0
            # Every copy starts a new episode: its map seed from the training split and
            # the seed of its start states, both from the run's generator.
            options = {}
            if fixed_map is None:
                options["map_seed"] = seeds.training_map_seeds(rng, config.num_envs).tolist()
            reset_seeds = rng.integers(0, 2**31 - 1, size=config.num_envs).tolist()
            obs, infos = envs.reset(seed=reset_seeds, options=options)
            optimum_ctor = None
            if teacher is not None:
                teacher.set_maps(envs.relevance_maps)
                torch.set_num_threads(threads)  # numba's kernel reset libgomp's count
                if config.value_ceiling is not None:
                    optimum_ctor = teacher.optimum_ctor
            ctor_best = infos["ctor"].copy()
            returns = np.zeros((config.num_envs, config.n_drones))
            coverage = np.zeros(config.num_envs)
            losses, q_means, grad_norms = [], [], []
            env_s = wait_s = 0.0
            pending = False  # the updates due after the previous observe have not run
            for t in range(config.episode_length):
                legal = infos["action_mask"] if config.action_mask else None
                actions = learner.act(obs, action_mask=legal)
                taught = None
                if teacher is not None:
                    taught = teacher.actions(infos["state"])
                    follow = teacher_rng.random(taught.shape) < config.teacher_prob
                    actions = np.where(follow, taught, actions)
                if stepper is not None:
                    # The copies step in the other thread while this one runs the updates
                    # due after the previous step; numba's kernels and torch's ops release
                    # the GIL, so both cores work.
                    future = stepper.submit(timed_step, actions)
                    if pending:
                        update_s += run_updates(losses, q_means, grad_norms)
                        pending = False
                    tick = time.perf_counter()
                    (next_obs, rewards, terminations, truncations, infos), spent = future.result()
                    wait_s += time.perf_counter() - tick
                else:
                    (next_obs, rewards, terminations, truncations, infos), spent = timed_step(
                        actions
                    )
                env_s += spent
                last = t == config.episode_length - 1
                if truncations.any() != last:
                    raise RuntimeError("training episodes must all end after episode_length")
                # At the time limit the env has already reset: store the real last
                # observation, not terminal (truncation), as the learner expects.
                final_obs = infos["final_obs"] if last else next_obs
                now = infos["final_info"] if last else infos
                ctor_best = np.maximum(ctor_best, now["ctor"])
                ceilings = None
                if optimum_ctor is not None:  # value_ceiling: what a flight can still gain
                    room = config.value_ceiling * optimum_ctor[:, None] - ctor_best
                    ceilings = env_config.reward_scale * np.maximum(room, 0.0)
                learner.observe(
                    obs, actions, rewards, final_obs, terminations, truncations, taught, ceilings,
                    legal, now["action_mask"] if config.action_mask else None,
                )  # fmt: skip
                returns += rewards
                coverage += now["coverage_score"]
                if stepper is None or last:  # a round ends with no update left pending
                    update_s += run_updates(losses, q_means, grad_norms)
                else:
                    pending = True
                obs = next_obs
                bar.update(config.num_envs)
            state.episodes += config.num_envs
            state.rounds += 1

            row = {
                "env_steps": learner.env_steps,
                "episodes": state.episodes,
                "updates": learner.n_updates,
                "epsilon": learner.epsilon,
                "episode_ctor_best": float(ctor_best.mean()),
                "episode_ctor_final": float(now["ctor"].mean()),
                "episode_return": float(returns.mean()),
                "coverage_score": float(coverage.mean() / config.episode_length),
                "loss": _mean(losses),
                "q_mean": _mean(q_means),
                "grad_norm": _mean(grad_norms),
            }
            round_s = time.perf_counter() - round_start
            n_steps = learner.env_steps - round_steps
            n_updates = learner.n_updates - round_updates
            timing = {
                "env_steps_per_s": n_steps / round_s,
                "updates_per_s": n_updates / round_s,
                "update_ms": 1e3 * update_s / n_updates if n_updates else None,
                "update_fraction": update_s / round_s,
                "env_fraction": env_s / round_s,
                "wait_fraction": wait_s / round_s,
            }
            step = learner.env_steps
            out_of_time = (
                config.time_limit is not None
                and time.perf_counter() - session_start > 60.0 * config.time_limit
            )
            done = step >= total or out_of_time
            if done or step // config.eval_every > state.last_eval_step // config.eval_every:
                timing.update(validate(row))
                postfix["val"] = f"{row.get('val_ctor_frac', row.get('val_coverage')):.3f}"
            state.elapsed_s += time.perf_counter() - clock
            clock = time.perf_counter()
            metrics.write(row)
            speed.write({"env_steps": step, "elapsed_s": state.elapsed_s, **timing})
            for key in ("episode_ctor_best", "episode_ctor_final", "episode_return"):
                writer.add_scalar(f"charts/{key}", row[key], step)
            writer.add_scalar("charts/coverage_score", row["coverage_score"], step)
            writer.add_scalar("charts/epsilon", row["epsilon"], step)
            writer.add_scalar("charts/episodes", state.episodes, step)
            for key, name in (
                ("loss", "td_loss"),
                ("q_mean", "q_mean"),
                ("grad_norm", "grad_norm"),
            ):
                if row[key] is not None:
                    writer.add_scalar(f"losses/{name}", row[key], step)
            for key, value in timing.items():
                if value is not None:
                    writer.add_scalar(f"speed/{key}", value, step)
            crossed = step // config.checkpoint_every > (step - n_steps) // config.checkpoint_every
            if done or crossed:
                save("latest.pt", config.save_replay)
            postfix.update(
                sps=f"{timing['env_steps_per_s']:.0f}",
                ups=f"{timing['updates_per_s']:.1f}",
                eps=f"{row['epsilon']:.3f}",
                ctor=f"{row['episode_ctor_best']:.4f}",
            )
            if row["loss"] is not None:
                postfix["loss"] = f"{row['loss']:.4f}"
            bar.set_postfix(postfix, refresh=False)
            if out_of_time:
                break
    finally:
        if stepper is not None:
            stepper.shutdown(wait=True)
        bar.close()
        writer.close()
        metrics.close()
        speed.close()
        envs.close()
        validator.close()
    return run_dir


# Learning curve -------------------------------------------------------------------------


def validation_column(mode: str) -> str:
    """The metrics.csv column a run of ``mode`` is validated by: ``val_ctor_frac``
    (static, the fraction of the K = 8 optimum, higher is better) or ``val_coverage``
    (dynamic, mean coverage score S, lower is better)."""
    return "val_ctor_frac" if mode == "static" else "val_coverage"


def read_metrics(path: str | os.PathLike[str]) -> list[dict[str, float | None]]:
    """Rows of a run's ``metrics.csv`` as floats (None where a cell is empty)."""
    with open(path, newline="", encoding="utf-8") as f:
        return [
            {k: float(v) if v != "" else None for k, v in row.items()} for row in csv.DictReader(f)
        ]


def plot_learning_curve(
    run_dirs: str | os.PathLike[str] | list[str | os.PathLike[str]],
    out: str | os.PathLike[str],
    labels: list[str] | None = None,
    title: str | None = None,
) -> Path:
    """A PNG of the validation score against environment steps for one or more runs.

    Static runs plot the greedy policy's best CTOR over the K = 8 optimum, with the
    greedy one-step baseline of the first run's ``validation.json`` as a reference line;
    dynamic runs the mean coverage score. Returns the path written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from swarm_patrol.reporting import save_figure_atomic

    dirs = (
        [Path(run_dirs)] if isinstance(run_dirs, (str, os.PathLike)) else list(map(Path, run_dirs))
    )
    if not dirs:
        raise ValueError("give at least one run folder to plot")
    if labels is not None and len(labels) != len(dirs):
        raise ValueError(f"got {len(labels)} labels for {len(dirs)} runs")
    configs = [json.loads((d / "config.json").read_text())["train"] for d in dirs]
    static = configs[0]["mode"] == "static"
    if any((c["mode"] == "static") != static for c in configs):
        raise ValueError("cannot plot static and dynamic runs on one axis")
    key = validation_column(configs[0]["mode"])
    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
    for i, run_dir in enumerate(dirs):
        rows = [r for r in read_metrics(run_dir / "metrics.csv") if r[key] is not None]
        label = labels[i] if labels else run_dir.name
        ax.plot(
            [r["env_steps"] for r in rows], [r[key] for r in rows], marker="o", ms=3, label=label
        )
    reference = json.loads((dirs[0] / "validation.json").read_text())
    if static and reference.get("greedy_ctor_frac") is not None:
        greedy = reference["greedy_ctor_frac"]
        ax.axhline(greedy, color="grey", ls="--", label=f"greedy one-step ({greedy:.3f})")
    ax.set_xlabel("environment steps")
    ax.set_ylabel(
        f"best CTOR / K={OPTIMUM_K} optimum" if static else "coverage score (lower is better)"
    )
    if static:
        ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right" if static else "upper right", fontsize=8)
    runs = reference.get("starts_per_map", 0) * len(reference.get("optima") or [1])
    ax.set_title(
        title or f"validation: {configs[0]['eval_maps']} held-out maps, {runs} runs", fontsize=10
    )
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_figure_atomic(fig, out)
    plt.close(fig)
    return out


# Shipping a run ---------------------------------------------------------------------------

#: Fields that say where a run is written or how it is shown, not what it learns.
_COMMAND_SKIP = ("out", "run_name", "resume", "progress")


def train_command(config: TrainConfig) -> str:
    """The ``python -m training.train`` command line of ``config`` (options that differ
    from the defaults, in field order; where and how it is written is left out)."""
    default = TrainConfig()
    parts = ["python -m training.train"]
    for field in dataclasses.fields(TrainConfig):
        value = getattr(config, field.name)
        if field.name in _COMMAND_SKIP or value == getattr(default, field.name):
            continue
        flag = "--" + field.name.replace("_", "-")
        if isinstance(value, bool):
            parts.append(flag if value else "--no-" + field.name.replace("_", "-"))
        else:
            parts.append(f"{flag} {value}")
    return " ".join(parts)


def export_run(
    run: str | os.PathLike[str],
    out: str | os.PathLike[str],
    checkpoint: str = "best.pt",
    command: str | None = None,
) -> Path:
    """Ship a training run's policy: ``out/policy.pt`` (policy-only, see
    :func:`swarm_patrol.agents.export_policy`) with the run's config.json, metrics.csv,
    speed.csv and validation.json, its learning curve and a README.md that gives the
    training command and where the exported checkpoint stands. Returns ``out``.

    Raises:
        FileNotFoundError: ``run`` lacks config.json or the checkpoint.
        ValueError: ``out`` exists and is not a folder.
    """
    from swarm_patrol.agents import export_policy
    from swarm_patrol.reporting import write_text_atomic

    run, out = Path(run), Path(out)
    source = run / "checkpoints" / checkpoint
    for path in (run / "config.json", source):
        if not path.is_file():
            raise FileNotFoundError(f"{str(run)!r} is not a finished training run: no {path}")
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {str(out)!r} exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    recorded = json.loads((run / "config.json").read_text())
    config = TrainConfig.from_dict(recorded["train"])
    command = command or train_command(config)
    data = load_checkpoint(source)
    policy = export_policy(
        source, out / "policy.pt", {"train_command": command, "checkpoint": checkpoint}
    )
    for name in ("config.json", "metrics.csv", "speed.csv", "validation.json"):
        if (run / name).is_file():
            write_text_atomic(out / name, (run / name).read_text())
    plot_learning_curve(run, out / "learning_curve.png", labels=[out.name])
    metrics = read_metrics(run / "metrics.csv")
    key = validation_column(config.mode)
    what = "best CTOR / K=8 optimum" if config.mode == "static" else "mean coverage score S"
    speed = read_metrics(run / "speed.csv") if (run / "speed.csv").is_file() else []
    minutes = (speed[-1]["elapsed_s"] or 0.0) / 60.0 if speed else float("nan")
    # The exported network's own step and validation (best.pt: the run's best; a top/ or
    # latest.pt file: whatever its step scored).
    step = int(data["learner"]["counters"]["env_steps"])
    scored = [r[key] for r in metrics if r["env_steps"] == step and r[key] is not None]
    score = f"{scored[-1]:.4f}" if scored else "(not validated at that step)"
    reached = int(metrics[-1]["env_steps"] or 0)
    drones = config.validation_drones
    flown = "" if drones == config.n_drones else f", {drones} drone(s) flown"
    validated = f"{config.eval_maps} validation maps x {config.eval_starts} starts{flown}"
    which = f"`{checkpoint}` at step {step:,}, validation {what} {score} ({validated})"
    averaged = data["extra"].get("averaged_from")
    if averaged:  # average_policies: one network, the mean of several networks' weights
        steps = ", ".join(f"{int(r['env_steps']):,}" for r in averaged)
        which = (
            f"`{checkpoint}`, the mean of the weights of the networks of steps {steps} "
            f"(validated on {validated})"
        )
    ensemble = data["extra"].get("ensemble_of")
    if ensemble:  # ensemble_policies: several networks, the mean of their Q-values

        def member(r: dict) -> str:
            mean = (
                f", the mean of {len(r['averaged_from'])} networks"
                if r.get("averaged_from")
                else ""
            )
            return f"`{r['file']}` (seed {r['seed']}, {int(r['env_steps']):,} steps{mean})"

        parts = "; ".join(member(r) for r in ensemble)
        which = (
            f"`{checkpoint}`, an ensemble of {len(ensemble)} networks acting on the mean of "
            f"their Q-values: {parts}; the command above is that of the run it was exported "
            "from"
        )
    lines = [
        f"# {out.name}\n",
        f"Double DQN, {config.n_drones} drone(s), {config.mode} maps, {config.weights} weights, "
        f"`{config.network}` network; trained on random maps from the training seed split.\n",
        "Trained with:\n",
        f"```\n{command}\n```\n",
        *(
            [
                f"It stopped at its `--time-limit`, after {reached:,} environment steps; "
                f"`--total-steps {reached}` in place of `--time-limit` replays it exactly (same "
                "seed, same `metrics.csv` on CPU).\n"
            ]
            if config.time_limit is not None and reached < config.planned_steps
            else []
        ),
        f"- run: `{recorded.get('run_name', run.name)}`, {reached:,} "
        f"environment steps, {int(metrics[-1]['updates'] or 0):,} updates, {minutes:.1f} "
        "minutes of training (validation included)",
        f"- `policy.pt`: {which}; "
        f"{policy.stat().st_size / 1e6:.1f} MB, `swarm_patrol.agents.load_policy` on CPU",
        f"- validation curve: `{key}` in metrics.csv, plotted in learning_curve.png",
        "",
        "![learning curve](learning_curve.png)\n",
    ]
    write_text_atomic(out / "README.md", "\n".join(lines))
    return out
