"""BenchMARL peers on a wall-clock budget: train for so many minutes, keep snapshots, fly them.

:func:`train_for_minutes` runs one BenchMARL experiment (IQL, VDN, QMIX, MAPPO or IPPO with
BenchMARL's default CNN and default hyperparameters) on a swarm_patrol task and, each time
the clock passes one of the given minute marks, saves a snapshot folder::

    out/snapshots/m10/policy.pt        # the state dict of the experiment's acting policy
    out/snapshots/m10/benchmarl.json   # algorithm, task config, seed, frames, minutes, configs,
                                       # versions of benchmarl, torchrl, tensordict and torch
    out/progress.csv                   # one row per snapshot: minutes_mark, minutes, frames

After the last mark the experiment stops. :class:`BenchMARLPolicy` rebuilds a snapshot's
policy and acts with it through the repository's policy interface, so that
``swarm_patrol.eval.policies.make_policy`` flies a snapshot folder like a checkpoint.

Needs BenchMARL and the TorchRL release it accepts (docs/ecosystem/benchmarl.md).
"""

from __future__ import annotations

import copy
import dataclasses
import importlib
import io
import json
import os
import random
import tempfile
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

try:
    import torch
    from benchmarl.algorithms import IppoConfig, IqlConfig, MappoConfig, QmixConfig, VdnConfig
    from benchmarl.algorithms.common import AlgorithmConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.experiment.callback import Callback
    from benchmarl.models import CnnConfig
    from tensordict import TensorDict
    from torchrl.envs.utils import ExplorationType, set_exploration_type
except ImportError as err:  # pragma: no cover - exercised only without BenchMARL
    raise ImportError(
        "swarm_patrol.integrations.benchmarl_peer needs BenchMARL and TorchRL: "
        "pip install torch==2.13.0 && "
        "pip install benchmarl==1.5.2 torchrl==0.11.1 torch==2.13.0 "
        f"(docs/ecosystem/benchmarl.md); import failed with: {err}"
    ) from err

from swarm_patrol.checks import check_choice
from swarm_patrol.config import EnvConfig
from swarm_patrol.eval.peers import (
    check_marks,
    library_versions,
    record_snapshot,
    replay_frames,
    snapshot_folder,
)
from swarm_patrol.integrations.benchmarl import (
    EXTRA_KEYS,
    GROUP,
    SwarmPatrolClass,
    SwarmPatrolTask,
    check_task_config,
)
from swarm_patrol.reporting import write_bytes_atomic, write_text_atomic

#: The algorithms a peer may run, each with BenchMARL's default hyperparameters.
ALGORITHMS: dict[str, type[AlgorithmConfig]] = {
    "iql": IqlConfig,
    "vdn": VdnConfig,
    "qmix": QmixConfig,
    "mappo": MappoConfig,
    "ippo": IppoConfig,
}

#: The file that marks a snapshot folder (written last, after ``policy.pt``).
SNAPSHOT_FILE = "benchmarl.json"
#: The acting policy's state dict in a snapshot folder.
POLICY_FILE = "policy.pt"
#: ``format`` of a snapshot's ``benchmarl.json``.
SNAPSHOT_FORMAT = "swarm_patrol.benchmarl_snapshot/1"
#: The drones' actions (the env's ``Discrete(12)``): an all-allowed mask where none is given.
N_ACTIONS = 12

#: ``max_n_frames`` of a peer: never reached (at 10,000 frames a second, three years).
NEVER_FRAMES = 10**12
#: Where the clock of a peer starts, as a snapshot records it.
CLOCK = "from experiment.run() (the first collection); setup and snapshot writing not counted"


class _BudgetSpent(KeyboardInterrupt):
    """Raised by the clock after the last snapshot to end the run.

    A ``KeyboardInterrupt``, because ``Experiment.run`` answers one by closing the
    collector, envs and logger and re-raising it (as "closed gracefully"), where any other
    exception would be reported as a failed experiment.
    """


def check_algorithm(algorithm: str) -> type[AlgorithmConfig]:
    """BenchMARL's config class of ``algorithm``; ValueError naming the choices otherwise."""
    check_choice("algorithm", algorithm, sorted(ALGORITHMS))
    return ALGORITHMS[algorithm]


def task_for(task_config: Mapping[str, Any]) -> SwarmPatrolClass:
    """The task with the full ``task_config``: PATROL_N1 for one drone, else PATROL_N4."""
    config = check_task_config(task_config)
    name = "PATROL_N1" if config.get("n_drones", 1) == 1 else "PATROL_N4"
    return SwarmPatrolTask[name].get_task(config=config)


def peer_config(
    algorithm: str,
    task_config: Mapping[str, Any],
    out: str | os.PathLike[str],
    frames_per_batch: int | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> ExperimentConfig:
    """BenchMARL's default experiment with only the changes a wall-clock peer needs, then
    ``overrides`` (ExperimentConfig fields, for tests and studies; TypeError on others)."""
    defaults = ExperimentConfig.get_from_yaml()
    on_policy = check_algorithm(algorithm).on_policy()
    changes: dict[str, Any] = {
        "loggers": ["csv"],  # the defaults also name wandb (an account and the network)
        "save_folder": str(out),  # BenchMARL's own files (config.pkl, CSV logs) go under out
        # CPU (also the defaults), stated: the peers are timed on the same CPUs.
        "sampling_device": "cpu",
        "train_device": "cpu",
        "buffer_device": "cpu",
        # Off: evaluation episodes would spend the budget; the suites evaluate snapshots.
        "evaluation": False,
        "checkpoint_interval": 0,  # the snapshots are the checkpoints
        "max_n_iters": None,
        "max_n_frames": NEVER_FRAMES,  # the clock stops the run, never the frame count
        # max_n_frames // 3 is BenchMARL's ε-annealing length: keep the default schedule's.
        "exploration_anneal_frames": defaults.get_exploration_anneal_frames(on_policy),
        # A buffer that fits in memory (TorchRL allocates all of it at the first write).
        "off_policy_memory_size": min(
            defaults.off_policy_memory_size,
            replay_frames({k: v for k, v in task_config.items() if k not in EXTRA_KEYS}),
        ),
    }
    if frames_per_batch is not None:  # a short budget may need smaller batches
        if frames_per_batch < 1:
            raise ValueError(f"frames_per_batch must be positive, got {frames_per_batch}")
        changes["on_policy_collected_frames_per_batch"] = frames_per_batch
        changes["off_policy_collected_frames_per_batch"] = frames_per_batch
    overrides = dict(overrides or {})
    unknown = sorted(set(overrides) - {f.name for f in dataclasses.fields(ExperimentConfig)})
    if unknown:
        raise TypeError(f"not ExperimentConfig fields: {unknown}")
    return dataclasses.replace(defaults, **{**changes, **overrides})


def _jsonable(value: Any) -> Any:
    """``value`` in JSON terms: a class as ``{"class": "module.Name"}``, arrays as lists."""
    if isinstance(value, type):
        return {"class": f"{value.__module__}.{value.__qualname__}"}
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (np.ndarray, np.generic)):
        return value.tolist()
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return repr(value)


def _from_json(value: Any) -> Any:
    """The inverse of :func:`_jsonable` for classes (imported by name)."""
    if isinstance(value, dict) and set(value) == {"class"}:
        module, _, name = value["class"].rpartition(".")
        return getattr(importlib.import_module(module), name)
    if isinstance(value, dict):
        return {k: _from_json(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_from_json(v) for v in value]
    return value


def _fields(config: Any) -> dict[str, Any]:
    """A config dataclass's init fields as a JSON-compatible dict."""
    return {f.name: _jsonable(getattr(config, f.name)) for f in dataclasses.fields(config)}


class _Clock(Callback):
    """Wall-clock minutes of training; saves a snapshot at each mark, stops after the last.

    The clock starts at :meth:`start` (called just before ``experiment.run()``, so at the
    start of the first collection: building the experiment is not counted) and pauses while
    a snapshot is written. It is read after every collected batch and after every
    optimizer step; a snapshot is taken at the first of these checks after its mark (with
    BenchMARL's defaults a batch trains for hundreds of optimizer steps, so checking only at
    batch boundaries could overrun a mark by minutes). Marks passed by one check all get
    that check's state.
    """

    def __init__(self, marks: Sequence[float], out: Path) -> None:
        super().__init__()
        self.pending = sorted(set(marks))
        self.out = out
        self.saved: list[Path] = []
        self.optimizer_steps = 0
        self._start = 0.0
        self._paused = 0.0

    def start(self) -> None:
        """Start the clock."""
        self._start, self._paused = time.perf_counter(), 0.0

    def minutes(self) -> float:
        """Minutes of training so far."""
        return (time.perf_counter() - self._start - self._paused) / 60.0

    def _check(self) -> None:
        now = self.minutes()
        while self.pending and now >= self.pending[0]:
            began = time.perf_counter()
            self.saved.append(_save_snapshot(self, self.pending.pop(0), now))
            self._paused += time.perf_counter() - began
        if not self.pending:
            raise _BudgetSpent

    def on_batch_collected(self, batch: Any) -> None:
        self._check()

    def on_train_step(self, batch: Any, group: str) -> None:
        self.optimizer_steps += 1
        self._check()


def _snapshot_record(clock: _Clock, mark: float, now: float) -> dict[str, Any]:
    """What ``benchmarl.json`` says of the snapshot taken at ``now`` minutes for ``mark``;
    ``frames`` counts every frame collected so far (the batch in training included)."""
    experiment: Experiment = clock.experiment
    algorithm = next(k for k, v in ALGORITHMS.items() if isinstance(experiment.algorithm_config, v))
    return {
        "format": SNAPSHOT_FORMAT,
        "algorithm": algorithm,
        "task": experiment.task.name,
        "task_config": _jsonable(experiment.task.config),
        "seed": experiment.seed,
        "minutes_mark": mark,
        "minutes": now,
        "frames": int(experiment.total_frames),
        "iterations_done": int(experiment.n_iters_performed),
        "optimizer_steps": clock.optimizer_steps,
        "clock": CLOCK,
        "algorithm_config": _fields(experiment.algorithm_config),
        "model_config": _fields(experiment.model_config),
        "critic_model_config": _fields(experiment.critic_model_config),
        "experiment_config": _fields(experiment.config),
        "versions": library_versions(),
    }


def _save_snapshot(clock: _Clock, mark: float, now: float) -> Path:
    """Save the snapshot for ``mark``: ``policy.pt``, then ``benchmarl.json`` (the file that
    makes the folder a snapshot), then a row of ``progress.csv``; its folder."""
    folder = snapshot_folder(clock.out, mark)
    folder.mkdir(parents=True, exist_ok=True)
    weights = io.BytesIO()
    torch.save(clock.experiment.policy.state_dict(), weights)
    write_bytes_atomic(folder / POLICY_FILE, weights.getvalue())
    record = _snapshot_record(clock, mark, now)
    write_text_atomic(folder / SNAPSHOT_FILE, json.dumps(record, indent=2))
    record_snapshot(clock.out, mark, now, record["frames"])
    return folder


def _run(experiment: Experiment, clock: _Clock) -> None:
    """Run ``experiment`` from the start of ``clock`` until it has saved its last snapshot."""
    clock.start()
    try:
        experiment.run()
    except _BudgetSpent:
        pass  # run() has closed the collector, the envs and the logger
    if clock.pending:
        raise RuntimeError(
            f"the run ended after {experiment.total_frames} frames, before the marks "
            f"{clock.pending} (max_n_frames {experiment.config.max_n_frames})"
        )


def train_for_minutes(
    task_config: Mapping[str, Any],
    algorithm: str,
    minutes: Sequence[float],
    out: str | os.PathLike[str],
    seed: int = 0,
    frames_per_batch: int | None = None,
    *,
    model_config: CnnConfig | None = None,
    experiment_overrides: Mapping[str, Any] | None = None,
) -> list[Path]:
    """Train ``algorithm`` on the task until the clock passes the last of ``minutes``.

    The run is BenchMARL's default experiment with :func:`peer_config`'s changes and
    ``CnnConfig.get_from_yaml()`` as the model (and, for MAPPO and IPPO, the critic); its
    clock and snapshots are :class:`_Clock`'s. BenchMARL's own files (``config.pkl``, the
    CSV logs) go to a folder under ``out``. ``model_config`` and ``experiment_overrides``
    replace the model and change experiment fields (for quick tests; both are recorded).

    Returns:
        The snapshot folders ``out/snapshots/m<mark>``, one per mark, in order.

    Raises:
        ValueError: For an unknown algorithm or a mark that is not a positive number.
    """
    algorithm_class = check_algorithm(algorithm)
    marks = check_marks(minutes)
    task = task_for(task_config)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    model = model_config if model_config is not None else CnnConfig.get_from_yaml()
    config = peer_config(algorithm, task.config, out, frames_per_batch, experiment_overrides)
    clock = _Clock(marks, out)  # the Experiment sets clock.experiment
    experiment = Experiment(
        task=task,
        algorithm_config=algorithm_class.get_from_yaml(),
        model_config=copy.deepcopy(model),
        critic_model_config=copy.deepcopy(model),  # Experiment marks its copy as the critic
        seed=seed,
        config=config,
        callbacks=[clock],
    )
    _run(experiment, clock)
    return clock.saved


# Snapshots as policies.


def read_snapshot(path: str | os.PathLike[str]) -> dict[str, Any]:
    """A snapshot folder's ``benchmarl.json``, checked.

    Raises:
        ValueError: If the folder has no readable snapshot record or ``policy.pt``.
    """
    folder = Path(path)
    try:
        record = json.loads((folder / SNAPSHOT_FILE).read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(
            f"{folder}: no readable BenchMARL snapshot ({SNAPSHOT_FILE}): {exc}"
        ) from exc
    missing = [k for k in ("format", "algorithm", "task_config", "seed") if k not in record]
    if missing or record["format"] != SNAPSHOT_FORMAT:
        raise ValueError(
            f"{folder / SNAPSHOT_FILE}: not a {SNAPSHOT_FORMAT} record "
            f"(format {record.get('format')!r}, missing {missing})"
        )
    check_algorithm(record["algorithm"])
    if not (folder / POLICY_FILE).is_file():
        raise ValueError(f"{folder}: the snapshot has no {POLICY_FILE}")
    return record


def _task_config(record: Mapping[str, Any]) -> dict[str, Any]:
    """The snapshot's task config, a JSON list for ``relevance_map`` back as an array."""
    config = dict(record["task_config"])
    if isinstance(config.get("relevance_map"), list):
        config["relevance_map"] = np.asarray(config["relevance_map"], dtype=np.float64)
    return config


@contextmanager
def _global_rng_kept() -> Iterator[None]:
    """Restore Python's, numpy's and torch's global RNG states afterwards (an Experiment
    seeds them all when it is built)."""
    states = random.getstate(), np.random.get_state(), torch.get_rng_state()  # noqa: NPY002
    try:
        yield
    finally:
        random.setstate(states[0])
        np.random.set_state(states[1])  # noqa: NPY002 (the state seed_everything sets)
        torch.set_rng_state(states[2])


def _rebuild_config(record: Mapping[str, Any], folder: str) -> ExperimentConfig:
    """The snapshot's experiment config, cut to one env copy and no files worth keeping:
    what shapes the policy (``share_policy_params``) stays as it was."""
    saved = record.get("experiment_config", {})
    config = ExperimentConfig.get_from_yaml()
    known = {f.name for f in dataclasses.fields(config)}
    config = dataclasses.replace(
        config, **{k: _from_json(v) for k, v in saved.items() if k in known}
    )
    return dataclasses.replace(
        config,
        on_policy_n_envs_per_worker=1,
        off_policy_n_envs_per_worker=1,
        on_policy_collected_frames_per_batch=1,
        off_policy_collected_frames_per_batch=1,
        off_policy_memory_size=1,
        max_n_frames=1,
        max_n_iters=None,
        loggers=[],
        create_json=False,
        evaluation=False,
        save_folder=folder,
        restore_file=None,
        checkpoint_interval=0,
        parallel_collection=False,
    )


def _model(record: Mapping[str, Any], key: str) -> CnnConfig:
    """The snapshot's model config (BenchMARL's defaults if it records none)."""
    if key not in record:
        return CnnConfig.get_from_yaml()
    return CnnConfig(**_from_json(record[key]))


def _rebuilt_experiment(record: Mapping[str, Any]) -> Experiment:
    """The snapshot's experiment built again (closed: only its policy is used)."""
    algorithm = ALGORITHMS[record["algorithm"]]
    saved = record.get("algorithm_config")
    algorithm_config = algorithm(**saved) if saved else algorithm.get_from_yaml()
    with tempfile.TemporaryDirectory(prefix="benchmarl_policy_") as folder, _global_rng_kept():
        experiment = Experiment(
            task=task_for(_task_config(record)),
            algorithm_config=algorithm_config,
            model_config=_model(record, "model_config"),
            critic_model_config=_model(record, "critic_model_config"),
            seed=int(record["seed"]),
            config=_rebuild_config(record, folder),
        )
        experiment.close()
    return experiment


def _load_weights(module: torch.nn.Module, path: Path) -> None:
    """Load ``policy.pt`` into ``module``; ValueError saying what is wrong otherwise."""
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for a damaged file
        raise ValueError(
            f"{path}: cannot read the policy weights ({type(exc).__name__}: "
            f"{exc}); the snapshot is damaged or incomplete"
        ) from exc
    try:
        module.load_state_dict(state)
    except (RuntimeError, KeyError, TypeError, AttributeError) as exc:
        raise ValueError(
            f"{path}: the weights do not fit the snapshot's policy ({type(exc).__name__}: {exc})"
        ) from exc


#: Rebuilt policies by (folder, policy.pt's mtime and size): the suites make one policy per
#: episode copy, and building an Experiment takes seconds.
_LOADED: dict[tuple[str, int, int], tuple[torch.nn.Module, list[str]]] = {}


def _acting_policy(folder: Path, record: Mapping[str, Any]) -> tuple[torch.nn.Module, list[str]]:
    """The snapshot's acting policy module and its drones, rebuilt once per process."""
    stat = (folder / POLICY_FILE).stat()
    key = (str(folder.resolve()), stat.st_mtime_ns, stat.st_size)
    if key not in _LOADED:
        experiment = _rebuilt_experiment(record)
        _load_weights(experiment.policy, folder / POLICY_FILE)
        experiment.policy.eval()
        _LOADED[key] = experiment.policy, list(experiment.group_map[GROUP])
    return _LOADED[key]


class BenchMARLPolicy:
    """A BenchMARL snapshot's policy, acting deterministically for every drone at once.

    ``BenchMARLPolicy(folder)`` rebuilds the snapshot's experiment (same task config,
    algorithm, model configs and seed) and loads ``policy.pt``. Called with the env's
    per-drone ``(C, H, W)`` observations and infos, it returns each drone's action: the
    greedy one (IQL, VDN, QMIX) or the mode (MAPPO, IPPO), among the actions that
    ``infos[agent]["action_mask"]`` allows (all of them where the infos carry no mask).
    :meth:`act_batch` acts for every drone of many env copies in one forward pass, as the
    suites fly it.

    Attributes:
        env_config: The task config it was trained on (its view of the task).
        observation_shape: Each drone's ``(C, H, W)`` observation in that view.
        algorithm: The BenchMARL algorithm's name.
        record: The snapshot's ``benchmarl.json``.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.record = read_snapshot(self.path)
        self.algorithm: str = self.record["algorithm"]
        self.env_config: dict[str, Any] = dict(self.record["task_config"])
        self._module, self.agents = _acting_policy(self.path, self.record)
        view = EnvConfig.from_dict(
            {k: v for k, v in self.env_config.items() if k not in EXTRA_KEYS}
        )
        self.observation_shape = (view.n_channels, view.obs_size, view.obs_size)

    def reset(self, seed: int | None = None) -> None:
        """Nothing to reset: the policy keeps no state between steps."""

    def _check_agents(self, agents: Sequence[str]) -> None:
        if set(agents) != set(self.agents):
            raise ValueError(
                f"{self.path}: trained for the drones {self.agents}, got observations of "
                f"{sorted(agents)}"
            )

    def _check_shape(self, shape: tuple[int, ...]) -> None:
        if tuple(shape) != self.observation_shape:
            raise ValueError(
                f"{self.path}: trained on observations of shape {self.observation_shape}, got "
                f"{tuple(shape)}: fly it in its own view of the task "
                "(swarm_patrol.eval.policies.observed_as(config, policy.env_config))"
            )

    def _act(self, observations: np.ndarray, action_mask: np.ndarray | None) -> np.ndarray:
        """The actions ``(..., N)`` of ``(..., N, C, H, W)`` observations, each drone among
        those its ``(..., N, n_actions)`` mask allows (every action without a mask)."""
        images = torch.from_numpy(np.asarray(observations, dtype=np.float32))
        images = images.movedim(-3, -1).contiguous()  # BenchMARL's CNN takes (..., H, W, C)
        batch = list(images.shape[:-3])
        if action_mask is None:
            mask = torch.ones((*batch, N_ACTIONS), dtype=torch.bool)
        else:
            mask = torch.from_numpy(np.array(action_mask, dtype=bool))
        group = TensorDict({"observation": images, "action_mask": mask}, batch_size=batch)
        inputs = TensorDict({GROUP: group}, batch_size=batch[:-1])
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            actions = self._module(inputs)[GROUP, "action"]
        return actions.numpy().astype(np.int64)

    def act_batch(
        self, observations: np.ndarray, action_mask: np.ndarray | None = None
    ) -> np.ndarray:
        """The actions ``(E, N)`` of E copies' ``(E, N, C, H, W)`` observations (as
        :class:`swarm_patrol.vector.BatchedSwarmPatrol` returns them, drones in the order
        of :attr:`agents`), in one forward pass; with ``action_mask (E, N, n_actions)``,
        each among the actions its mask allows."""
        observations = np.asarray(observations)
        if observations.ndim != 5:
            raise ValueError(
                f"observations must have shape (E, N, C, H, W), got {observations.shape}"
            )
        agents = [f"drone_{i}" for i in range(observations.shape[1])]
        self._check_agents(agents)
        if agents != self.agents:  # BenchMARL's group keeps the env's order: drone_0 first
            raise ValueError(f"{self.path}: its drones are in the order {self.agents}")
        self._check_shape(observations.shape[2:])
        return self._act(observations, action_mask)

    def __call__(
        self, observations: Mapping[str, np.ndarray], infos: Mapping[str, Mapping]
    ) -> dict[str, int]:
        """Each drone's action, as a Python int."""
        self._check_agents(list(observations))
        stacked = np.stack([np.asarray(observations[a], dtype=np.float32) for a in self.agents])
        self._check_shape(stacked.shape[1:])
        masks = [(infos.get(a) or {}).get("action_mask") for a in self.agents]
        n_actions = N_ACTIONS if masks[0] is None else len(masks[0])
        mask = np.stack(
            [np.ones(n_actions, bool) if m is None else np.asarray(m, bool) for m in masks]
        )
        actions = self._act(stacked, mask)
        return {a: int(x) for a, x in zip(self.agents, actions.tolist(), strict=True)}

    def __repr__(self) -> str:
        return f"BenchMARLPolicy({str(self.path)!r}, algorithm={self.algorithm!r})"
