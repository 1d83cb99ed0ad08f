"""What one training run is made of: :class:`TrainConfig` and its sub-configs.

A run's options nest by what they configure: the task (drones, mode, map, observation)
at the top, the learner's hyper-parameters in ``ddqn`` (a
:class:`~swarm_patrol.agents.DDQNConfig`, with the CPU defaults of :data:`CPU_DDQN`; the
Q-learning settings both learners share) and ``pqn`` (a
:class:`~swarm_patrol.agents.PQNConfig`, read with ``algo="pqn"`` only), the static task's
teacher in ``teacher``, validation in ``eval`` and where and how the
run is written in ``run``. Each dataclass validates its own fields; :class:`TrainConfig`
checks the rules that join them. The command line keeps flat flags (``--gamma``,
``--teacher optimum``, ``--eval-every``): each flag names one field of one sub-config.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal

import tyro

from swarm_patrol import seeds
from swarm_patrol.agents import WEIGHTS, DDQNConfig, PQNConfig
from swarm_patrol.checks import check_bools, check_choice, check_int, check_number
from swarm_patrol.config import MODES, EnvConfig
from swarm_patrol.teacher import TEACHERS

#: ``total_steps`` of a new run when none is given.
DEFAULT_TOTAL_STEPS = 200_000
#: The learner's defaults for the CPU network (docs/training.md, "What matters");
#: ``DDQNConfig()`` itself holds the paper's settings.
CPU_DDQN = DDQNConfig(network="cpu", batch_size=128, loss="huber", actions_per_epoch=8)


def _flag(name: str) -> Any:
    """The command-line flag of a sub-config field whose name is shorter in the code."""
    return tyro.conf.arg(name=name)


@dataclasses.dataclass(frozen=True)
class TeacherConfig:
    """A teacher that leads the behaviour in training (swarm_patrol.teacher)."""

    kind: Annotated[Literal["none", "optimum", "greedy", "return"], _flag("teacher")] = "none"
    """A teacher whose action a drone takes instead of its epsilon-greedy one with
    probability teacher_prob (a roll-in, training only). Static mode: 'optimum' flies to
    the map's exact K = teacher_lattice optimum and then climbs; 'greedy' is the one-step
    lookahead. With a battery: 'return' takes a drone home when its battery holds no more
    than the way home over teacher_prob plus a margin and keeps it charging until full
    (the baselines' return rule, swarm_patrol.teacher.ReturnTeacher). The policy is still
    the network alone."""
    prob: Annotated[float, _flag("teacher-prob")] = 0.3
    """Probability that a drone follows the teacher at a step."""
    lattice: Annotated[int, _flag("teacher-lattice")] = 8
    """K of the exact optimum the teacher flies to (8: about 6 ms per map)."""

    def __post_init__(self) -> None:
        check_choice("TeacherConfig.kind", self.kind, TEACHERS)
        check_number("TeacherConfig.prob", self.prob, 0.0, 1.0)
        check_int("TeacherConfig.lattice", self.lattice, 2)


@dataclasses.dataclass(frozen=True)
class EvalConfig:
    """Validation of the greedy policy on held-out maps (docs/design.md section 9)."""

    every: Annotated[int, _flag("eval-every")] = 20_000
    """Validate after the round that crosses each multiple of this many environment steps
    (and at step 0 and at the end)."""
    maps: Annotated[int, _flag("eval-maps")] = 16
    """Validation maps: the first M seeds of swarm_patrol.seeds.VALIDATION."""
    starts: Annotated[int, _flag("eval-starts")] = 4
    """Greedy runs per validation map, from fixed lattice starts."""
    drones: Annotated[int | None, _flag("eval-drones")] = None
    """Drones flown in each validation run; None: n_drones. Another count needs shared
    weights (the one network acts for each drone), e.g. 1 to select a four-drone
    network for one drone's patrol."""
    steps: Annotated[int | None, _flag("eval-steps")] = None
    """Steps per validation run; None: 200 (static) or 1000 (dynamic), the protocol's."""
    burn_in: Annotated[int, _flag("eval-burn-in")] = 100
    """Dynamic mode: steps skipped before averaging the coverage score."""
    greedy: Annotated[bool, _flag("eval-greedy")] = True
    """Static mode: also score the greedy one-step baseline once on the validation runs
    (validation.json, TensorBoard val/greedy_ctor_frac) as a reference."""

    def __post_init__(self) -> None:
        for name in ("every", "maps", "starts"):
            check_int(f"EvalConfig.{name}", getattr(self, name))
        if self.maps > len(seeds.VALIDATION):
            raise ValueError(
                f"EvalConfig.maps must be <= {len(seeds.VALIDATION)} (the validation split), "
                f"got {self.maps}"
            )
        for name in ("drones", "steps"):
            if getattr(self, name) is not None:
                check_int(f"EvalConfig.{name}", getattr(self, name))
        check_int("EvalConfig.burn_in", self.burn_in, 0)
        check_bools(self, ("greedy",))


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """Where the run is written, how it is checkpointed, and the machine it uses."""

    out: Path = Path("runs")
    """Parent folder of the run folder."""
    run_name: str | None = None
    """Name of the run folder; None: swarm_patrol__{mode}_n{N}_{weights}__{seed}__{unix time}."""
    resume: Path | None = None
    """A run folder to continue from its checkpoints/latest.pt; its config.json supplies
    every option except total_steps, time_limit, device, threads, progress and
    deterministic."""
    recipe: str | None = None
    """A recipe of training/recipes (a name such as 'static', or a JSON file) whose options
    replace the defaults; the other flags override it."""
    checkpoint_every: int = 20_000
    """Write checkpoints/latest.pt after the round that crosses each multiple of this many
    environment steps (and at the end)."""
    keep_top: int = 0
    """Also keep the K best validated networks as checkpoints/top/step_{env_steps}.pt
    (policy-only), for a second selection on more validation maps (python -m
    training.select_top); 0: best.pt alone."""
    save_replay: bool = False
    """Store the replay contents in latest.pt too, for a bit-exact resume (large files)."""
    time_limit: float | None = None
    """Wall-clock budget in minutes: stop (validate and checkpoint) after the first round
    that ends past it, before total_steps; --resume continues. Where it stops depends on
    the machine's speed, so metrics.csv is then a prefix of the deterministic file."""
    device: str = "auto"
    """Torch device: 'auto' (cuda if available, else cpu), 'cpu', 'cuda' or 'cuda:N'."""
    threads: int | None = None
    """Torch CPU threads; None: every core this process may use (on a busy shared machine
    one thread is often faster: docs/training.md)."""
    deterministic: bool = True
    """torch.use_deterministic_algorithms(True) on CPU (same seed, same metrics.csv)."""
    progress: bool = True
    """Show a tqdm progress bar with live metrics on stderr."""

    def __post_init__(self) -> None:
        name = self.run_name
        if name is not None and (not name or "/" in name or name in (".", "..")):
            raise ValueError(f"RunConfig.run_name must be a plain folder name, got {name!r}")
        device = self.device
        if not isinstance(device, str) or not (
            device in ("auto", "cpu", "cuda")
            or (device.startswith("cuda:") and device[5:].isdigit())
        ):
            raise ValueError(
                f"RunConfig.device must be 'auto', 'cpu', 'cuda' or 'cuda:N', got {device!r}"
            )
        check_int("RunConfig.checkpoint_every", self.checkpoint_every)
        check_int("RunConfig.keep_top", self.keep_top, 0)
        if self.threads is not None:
            check_int("RunConfig.threads", self.threads)
        if self.time_limit is not None:  # minutes
            check_number("RunConfig.time_limit", self.time_limit, 0, low_open=True)
        check_bools(self, ("save_replay", "deterministic", "progress"))


#: The sub-configs of :class:`TrainConfig`, by field name.
SECTIONS: dict[str, type] = {
    "ddqn": DDQNConfig,
    "pqn": PQNConfig,
    "teacher": TeacherConfig,
    "eval": EvalConfig,
    "run": RunConfig,
}
_PATHS = ("map_file", "env_config", "init_from", "out", "resume")


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Train Double DQN drones on swarm_patrol (paper sec. 3.4; docs/design.md section 8).

    Defaults are the quick CPU setup (:data:`CPU_DDQN`; 16 copies, 128-step episodes on
    a new random map each, reward 100 x delta CTOR, gamma 0.9). Named recipes
    (training/recipes/*.json, ``--recipe``) hold the shipped policies' settings and the
    paper's own.
    """

    algo: Literal["ddqn", "pqn"] = "ddqn"
    """The learner: 'ddqn', Double DQN with a replay memory and a target network (the
    paper); 'pqn', Q(lambda) from short rollouts of every env copy, no replay or target
    network (swarm_patrol.agents.pqn; its own options are q_lambda, rollout_steps and
    epochs)."""
    n_drones: int = 1
    """Number of drones N sharing one map (1 is the paper)."""
    weights: Literal["shared", "independent"] = "shared"
    """'shared': one network and replay fed by every drone; 'independent': one per drone."""
    mode: Literal["static", "dynamic"] = "static"
    """'static': reach the best view of a fixed map; 'dynamic': patrol a map whose observed
    cells lose relevance (eq. 21)."""
    map_file: Path | None = None
    """A relevance map (.npy or image) to train on; None: a new random map per episode, its
    seed drawn from the training split (swarm_patrol.seeds.TRAIN) by the run's generator."""
    env_config: Path | None = None
    """JSON file of an EnvConfig for every other environment option (camera, penalty k,
    temporal update, reward, ...); the options of this config override its fields."""
    total_steps: int | None = None
    """Environment steps (joint steps, summed over copies) to train for; the run stops after
    the first whole round (num_envs x episode_length steps) that reaches it. None: 200,000
    for a new run, the saved run's value with --resume."""
    seed: int = 1
    """Seed of everything random in the run (networks, exploration, replay, maps, starts)."""
    init_from: Path | None = None
    """A checkpoint whose online weights start every network, online and target, instead of
    a fresh initialisation (one shared network starts each drone's network of an
    independent-weights run). Same network type and observation channels; replay,
    optimiser, exploration and counters start afresh (set --eps-start for a warm start)."""
    num_envs: int = 16
    """Environment copies stepped together (one batched act per step for all)."""
    episode_length: int = 128
    """Steps per training episode (each episode starts on a new map)."""
    reward_scale: float = 100.0
    """Reward = scale x (CTOR(s') - CTOR(s)) (eq. 20 with a scale; the paper uses 1)."""
    observe_others: bool = False
    """Add the other drones' footprints as a third observation channel."""
    observe_base: bool = False
    """Add the base map R / max(R), what each cell recovers to, as an observation channel."""
    observe_camera: bool = False
    """Add the drone's altitude, tilt and focal length as three constant observation
    channels."""
    best_reward: bool = False
    """Static mode: reward the improvement of the drone's best CTOR so far (EnvConfig
    reward='best', whose rewards sum to the static suite's measure) and show that best as
    one more constant observation channel (observe_best)."""
    action_mask: bool = False
    """Explore, bootstrap and validate over the actions the env's infos action_mask allows
    (those no range blocks), as the evaluation suites fly a policy; False: every action
    (the paper)."""
    ddqn: DDQNConfig = dataclasses.field(default_factory=lambda: CPU_DDQN)
    pqn: PQNConfig = dataclasses.field(default_factory=PQNConfig)
    teacher: TeacherConfig = dataclasses.field(default_factory=TeacherConfig)
    eval: EvalConfig = dataclasses.field(default_factory=EvalConfig)
    run: RunConfig = dataclasses.field(default_factory=RunConfig)

    def __post_init__(self) -> None:
        self._check_types()
        if self.validation_drones != self.n_drones and self.weights != "shared":
            raise ValueError(
                f"EvalConfig.drones={self.eval.drones} differs from n_drones={self.n_drones}: "
                "only shared weights can fly another number of drones (independent weights "
                "have one network per drone)"
            )
        if self.best_reward and self.mode != "static":
            raise ValueError(
                "TrainConfig.best_reward needs mode='static' (the best CTOR so far is of a "
                f"fixed map), got mode={self.mode!r}"
            )
        if self.teacher.kind in ("optimum", "greedy") and self.mode != "static":
            raise ValueError(
                f"TeacherConfig.kind={self.teacher.kind!r} needs mode='static' (a dynamic map "
                "has no fixed optimum to fly to)"
            )
        if self.mode == "dynamic" and self.eval.burn_in >= self.validation_steps:
            raise ValueError(
                f"EvalConfig.burn_in ({self.eval.burn_in}) must be < the validation steps "
                f"({self.validation_steps})"
            )
        decay = self.ddqn.lr_decay_steps
        if decay is not None and decay < self.planned_steps:
            raise ValueError(
                f"DDQNConfig.lr_decay_steps ({decay:,}) is below the run's total_steps "
                f"({self.planned_steps:,}): the learning rate would be 0, and the weights "
                "frozen, for the rest of the run; give --lr-decay-steps the new total too"
            )
        if self.algo == "pqn":
            self._check_pqn()
        if self.env_config is None:  # a bad environment option fails before any work
            self.make_env_config()

    def _check_pqn(self) -> None:
        """The rules that join PQN's options to the others."""
        if self.episode_length % self.pqn.rollout_steps:
            raise ValueError(
                f"PQNConfig.rollout_steps ({self.pqn.rollout_steps}) must divide "
                f"episode_length ({self.episode_length}): checkpoints fall between rounds, "
                "and a rollout must not be cut by one"
            )

    def _check_types(self) -> None:
        check_choice("TrainConfig.algo", self.algo, ("ddqn", "pqn"))
        check_int("TrainConfig.n_drones", self.n_drones)
        check_choice("TrainConfig.weights", self.weights, WEIGHTS)
        check_choice("TrainConfig.mode", self.mode, MODES)
        if self.total_steps is not None:
            check_int("TrainConfig.total_steps", self.total_steps)
        check_int("TrainConfig.seed", self.seed, 0)
        check_int("TrainConfig.num_envs", self.num_envs)
        check_int("TrainConfig.episode_length", self.episode_length)
        check_number("TrainConfig.reward_scale", self.reward_scale, -math.inf)
        flags = ("observe_others", "observe_base", "observe_camera", "best_reward", "action_mask")
        check_bools(self, flags)
        for name, kind in SECTIONS.items():
            if not isinstance(getattr(self, name), kind):
                raise ValueError(f"TrainConfig.{name} must be a {kind.__name__}")

    # ----------------------------------------------------------------- derived values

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
        """Drones flown in each validation run (eval.drones, else n_drones)."""
        return self.n_drones if self.eval.drones is None else self.eval.drones

    @property
    def validation_steps(self) -> int:
        """Steps per validation run."""
        if self.eval.steps is not None:
            return self.eval.steps
        return 200 if self.mode == "static" else 1000

    def make_env_config(self, map_shape: tuple[int, int] | None = None) -> EnvConfig:
        """The training environment's config: ``env_config``'s file (or the defaults)
        with this config's task fields; ``map_shape`` that of ``map_file`` if given."""
        base = EnvConfig()
        if self.env_config is not None:
            path = Path(self.env_config)
            if not path.is_file():
                raise FileNotFoundError(
                    f"TrainConfig.env_config {str(path)!r} does not exist (a relative path is "
                    "read from the current folder: run from the repository root)"
                )
            base = EnvConfig.from_json(path.read_text())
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
        """JSON-compatible nested dict of every field (paths as strings)."""
        out: dict[str, Any] = {}
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if field.name in ("ddqn", "pqn"):
                value = value.to_dict()
            elif field.name in SECTIONS:
                value = {f.name: getattr(value, f.name) for f in dataclasses.fields(value)}
                value = {k: str(v) if isinstance(v, Path) else v for k, v in value.items()}
            elif isinstance(value, Path):
                value = str(value)
            out[field.name] = value
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> TrainConfig:
        """Inverse of :meth:`to_dict`; missing fields take their defaults.

        Raises:
            ValueError: On unknown fields (the field is named) or invalid values.
        """
        return cls.merged(cls(), data)

    @classmethod
    def merged(cls, base: TrainConfig, data: Mapping[str, Any]) -> TrainConfig:
        """``base`` with the fields of the nested dict ``data`` replaced (a recipe)."""
        if not isinstance(data, Mapping):
            raise ValueError(f"a training config must be a JSON object, got {type(data).__name__}")
        _refuse_unknown("TrainConfig", data, cls)
        changes: dict[str, Any] = {}
        for key, value in data.items():
            if key in SECTIONS:
                changes[key] = _merged_section(key, getattr(base, key), value)
            else:
                changes[key] = Path(value) if key in _PATHS and value is not None else value
        return dataclasses.replace(base, **changes)


def _refuse_unknown(owner: str, data: Mapping[str, Any], kind: type) -> None:
    known = {f.name for f in dataclasses.fields(kind)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(f"{owner} has no fields {unknown}; known: {sorted(known)}")


def _merged_section(name: str, base: Any, data: Any) -> Any:
    """Sub-config ``base`` with the fields of ``data`` replaced."""
    kind = SECTIONS[name]
    if not isinstance(data, Mapping):
        raise ValueError(f"TrainConfig.{name} must be a JSON object of {kind.__name__} fields")
    if kind is DDQNConfig:
        return DDQNConfig.from_dict({**base.to_dict(), **data})
    _refuse_unknown(kind.__name__, data, kind)
    fixed = {k: Path(v) if k in _PATHS and v is not None else v for k, v in data.items()}
    return dataclasses.replace(base, **fixed)


def flag_of(path: str) -> str:
    """The command-line flag of a dotted TrainConfig field (``eval.every`` -> ``--eval-every``)."""
    section, _, name = path.rpartition(".")
    if section:
        hint = typing.get_type_hints(SECTIONS[section], include_extras=True)[name]
        for meta in getattr(hint, "__metadata__", ()):
            if getattr(meta, "name", None):
                return "--" + meta.name
    return "--" + name.replace("_", "-")


def flat_fields(config: TrainConfig) -> dict[str, Any]:
    """Every field of ``config`` by dotted path (``ddqn.gamma``, ``eval.every``, ``seed``)."""
    out: dict[str, Any] = {}
    for field in dataclasses.fields(config):
        value = getattr(config, field.name)
        if field.name in SECTIONS:
            for sub in dataclasses.fields(value):
                out[f"{field.name}.{sub.name}"] = getattr(value, sub.name)
        else:
            out[field.name] = value
    return out


def from_flags(**options: Any) -> TrainConfig:
    """A TrainConfig from options named as the command line names them, without the
    dashes (``from_flags(gamma=0.98, teacher="optimum", eval_every=1024)``): the Python
    twin of ``python -m training.train --gamma 0.98 --teacher optimum --eval-every 1024``.

    Raises:
        ValueError: On an unknown option (named) or an invalid value.
    """
    paths = {flag_of(path)[2:].replace("-", "_"): path for path in flat_fields(TrainConfig())}
    unknown = sorted(set(options) - set(paths))
    if unknown:
        raise ValueError(f"TrainConfig has no options {unknown}")
    return TrainConfig.from_dict(nested_fields({paths[k]: v for k, v in options.items()}))


def nested_fields(flat: Mapping[str, Any]) -> dict[str, Any]:
    """The inverse of :func:`flat_fields`: ``{"eval.every": 7}`` -> ``{"eval": {"every": 7}}``."""
    out: dict[str, Any] = {}
    for path, value in flat.items():
        section, _, field = path.rpartition(".")
        (out.setdefault(section, {}) if section else out)[field] = value
    return out
