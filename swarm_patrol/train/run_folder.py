"""A run's folder: a new one, or the one ``--resume`` continues.

A new run refuses a folder that exists and is not empty. ``--resume DIR`` reads
``DIR/config.json`` (only :data:`RESUME_OVERRIDES` may change) and continues from
``DIR/checkpoints/latest.pt``; a folder killed after its config.json but before its first
``latest.pt`` has nothing to continue, so the run starts again there from step 0, its
partial logs removed.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from swarm_patrol import atomic
from swarm_patrol.agents import CheckpointError, MultiDroneDDQN, load_checkpoint
from swarm_patrol.config import EnvConfig
from swarm_patrol.core.maps import load_relevance_map
from swarm_patrol.teacher import GreedyTeacher, OptimumTeacher, ReturnTeacher
from swarm_patrol.train.checkpoints import RunState, check_recorded, remove_stale_temporaries
from swarm_patrol.train.config import TrainConfig, flag_of, flat_fields, nested_fields
from swarm_patrol.train.logs import CONFIG_FILE, read_run_record

#: Options that ``--resume`` may change (dotted paths into TrainConfig); every other option
#: comes from the saved run.
RESUME_OVERRIDES = (
    "total_steps",
    "run.time_limit",
    "run.device",
    "run.threads",
    "run.progress",
    "run.deterministic",
)
#: What a run writes besides its checkpoints: removed when a run starts again from step 0.
_LOGS = ("metrics.csv", "speed.csv", "validation.json")


def default_run_name(config: TrainConfig) -> str:
    """``swarm_patrol__{mode}_n{N}_{weights}__{seed}__{unix time}`` (CleanRL's pattern)."""
    return (
        f"swarm_patrol__{config.mode}_n{config.n_drones}_{config.weights}__{config.seed}__"
        f"{int(time.time())}"
    )


@dataclasses.dataclass
class RunFolder:
    """The run's folder, its config, and the checkpoint it continues (if any)."""

    config: TrainConfig
    run_dir: Path
    resuming: bool
    checkpoint: dict[str, Any] | None = None
    checkpoint_path: Path | None = None
    fixed_map: np.ndarray | None = None

    def restore(
        self, learner: MultiDroneDDQN, rng: np.random.Generator, env: EnvConfig
    ) -> RunState:
        """The run's counters: the checkpoint's, with the checkpoint loaded into ``learner``
        and ``rng`` (resume), or fresh ones, with the starting weights of ``init_from``
        loaded into ``learner`` (a new run)."""
        if self.checkpoint is not None:
            path = self.checkpoint_path
            check_recorded(self.checkpoint, path, env, self.config.ddqn)
            try:
                learner.load_state_dict(self.checkpoint["learner"])
                extra = self.checkpoint["extra"]
                restored = RunState.from_dict(extra["run"])
                rng.bit_generator.state = extra["run_rng"]
            except (KeyError, TypeError, ValueError, RuntimeError) as err:
                raise CheckpointError(
                    f"{str(path)!r} does not fit the run in {str(self.run_dir)!r}: {err}"
                ) from err
            restored.resumes += 1
            return restored
        if self.config.init_from is not None:
            source = load_checkpoint(self.config.init_from)
            try:
                learner.init_weights(source["learner"])
            except (KeyError, TypeError, ValueError, RuntimeError) as err:
                raise CheckpointError(
                    f"--init-from {str(self.config.init_from)!r} cannot start this run: {err}"
                ) from err
        return RunState()

    def make_teacher(self, env: EnvConfig) -> tuple[Any, np.random.Generator | None]:
        """The run's teacher and its own generator (restored on resume)."""
        kind = self.config.teacher.kind
        if kind == "none":
            return None, None
        if kind == "optimum":
            teacher = OptimumTeacher(env, self.config.teacher.lattice)
        else:
            prob = self.config.teacher.prob
            teacher = GreedyTeacher(env) if kind == "greedy" else ReturnTeacher(env, prob)
        # Its own generator, so that a run without a teacher draws as it always did.
        rng = np.random.default_rng([self.config.seed, 0x7EAC])
        if self.checkpoint is not None and "teacher_rng" in self.checkpoint["extra"]:
            rng.bit_generator.state = self.checkpoint["extra"]["teacher_rng"]
        return teacher, rng


def open_run_folder(config: TrainConfig) -> RunFolder:
    """The folder ``config`` trains in, with the checkpoint it resumes from."""
    if config.run.resume is None:
        folder = RunFolder(config, _new_run_dir(config), resuming=False)
    else:
        folder = _resumed(config)
    if folder.config.map_file is not None:
        folder.fixed_map = load_relevance_map(folder.config.map_file)
    return folder


def _new_run_dir(config: TrainConfig) -> Path:
    run_dir = Path(config.run.out) / (config.run.run_name or default_run_name(config))
    if run_dir.exists() and (not run_dir.is_dir() or any(run_dir.iterdir())):
        raise FileExistsError(
            f"run folder {str(run_dir)!r} exists and is not empty: choose another --run-name "
            f"or continue it with --resume {run_dir}"
        )
    return run_dir


def _resumed(cli: TrainConfig) -> RunFolder:
    run_dir = Path(cli.run.resume)
    config = _resumed_config(cli, run_dir)
    path = run_dir / "checkpoints" / "latest.pt"
    if path.is_file():
        return RunFolder(config, run_dir, True, load_checkpoint(path), path)
    if _trained_rows(run_dir / "metrics.csv"):
        raise FileNotFoundError(
            f"--resume {str(run_dir)!r}: no checkpoints/latest.pt to continue from, although "
            "metrics.csv records training rounds (was the file removed?)"
        )
    # Killed before its first checkpoint: nothing to continue, so start again from step 0.
    for name in _LOGS:
        (run_dir / name).unlink(missing_ok=True)
    for events in run_dir.glob("events.out.tfevents.*"):
        events.unlink()
    remove_stale_temporaries(run_dir / "checkpoints")
    return RunFolder(config, run_dir, resuming=False)


def _trained_rows(metrics: Path) -> bool:
    """Whether ``metrics`` records a round after step 0 (its first column is env_steps)."""
    if not metrics.is_file():
        return False
    lines = metrics.read_text(encoding="utf-8").splitlines()[1:]
    return any(line.split(",", 1)[0] not in ("", "0") for line in lines)


def _resumed_config(cli: TrainConfig, run_dir: Path) -> TrainConfig:
    """The saved run's config with the options ``--resume`` may change applied.

    Options given with ``--resume`` that differ from their defaults must either be in
    :data:`RESUME_OVERRIDES` or equal the saved value.
    """
    saved = read_run_record(run_dir).config
    given, defaults, recorded = flat_fields(cli), flat_fields(TrainConfig()), flat_fields(saved)
    changes: dict[str, Any] = {}
    for name, value in given.items():
        if name == "run.resume" or value == defaults[name]:
            continue
        if name in RESUME_OVERRIDES:
            changes[name] = value
        elif value != recorded[name]:
            allowed = ", ".join(flag_of(n) for n in RESUME_OVERRIDES)
            raise ValueError(
                f"{flag_of(name)} {value} differs from the saved run's {recorded[name]!r}; "
                f"with --resume only {allowed} may change"
            )
    changes.setdefault("total_steps", saved.planned_steps)
    return TrainConfig.merged(saved, nested_fields(changes))


def run_files(run: Any, device: str) -> None:
    """config.json (a new run's, once every option has proved usable) and validation.json."""
    if not run.resuming:
        (run.run_dir / "checkpoints").mkdir(parents=True, exist_ok=True)
        record = {
            "train": run.config.to_dict(),
            "env": run.env_config.to_dict(),
            "run_name": run.run_dir.name,
            "device": device,
            "torch": torch.__version__,
            "round_steps": run.config.round_steps,
        }
        atomic.write_text(run.run_dir / CONFIG_FILE, json.dumps(record, indent=2) + "\n")
    text = json.dumps(run.validator.describe(), indent=2) + "\n"
    atomic.write_text(run.run_dir / "validation.json", text)
