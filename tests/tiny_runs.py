"""The tiny Double DQN run that the training tests share, and helpers to read its files.

4 copies x 25 steps = 100 environment steps a round, a handful of validation runs: a run
of a few hundred steps takes seconds on two cores. tests/conftest.py puts this folder on
``sys.path``, so any test module imports it as ``tiny_runs``.
"""

from __future__ import annotations

import csv
import os
import shutil
import subprocess
import sys
from pathlib import Path

from swarm_patrol.train import TrainConfig, from_flags

ROOT = Path(__file__).resolve().parents[1]

TINY = {
    "num_envs": 4,
    "episode_length": 25,
    "batch_size": 16,
    "learning_starts": 50,
    "replay_capacity": 1_000,
    "eps_decay": 200.0,
    "eval_maps": 1,
    "eval_starts": 2,
    "eval_steps": 20,
    "eval_every": 100,
    "checkpoint_every": 100,
    "eval_greedy": False,
    "progress": False,
    # One torch thread: on a shared 2-core machine two threads can be 30x slower.
    "threads": 1,
}


def cli_flags(options: dict[str, object]) -> list[str]:
    """``options`` as ``python -m training.train`` flags (booleans as --x / --no-x)."""
    flags = []
    for key, value in options.items():
        name = key.replace("_", "-")
        if isinstance(value, bool):
            flags.append(f"--{name}" if value else f"--no-{name}")
        else:
            flags.append(f"--{name}={value}")
    return flags


TINY_ARGS = cli_flags(TINY)


def tiny(tmp_path: Path, name: str, **changes: object) -> TrainConfig:
    """The tiny run's config, written to ``tmp_path/name``, with ``changes``."""
    return from_flags(**{**TINY, "out": tmp_path, "run_name": name, **changes})


def resumed(run: Path, **changes: object) -> TrainConfig:
    return from_flags(resume=run, progress=False, **changes)


def rows(path: Path) -> list[dict[str, str]]:
    """The rows of a CSV file the run wrote (metrics.csv, speed.csv, selection.csv...)."""
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def copy_run(run: Path, tmp_path: Path) -> Path:
    """A copy of a run folder that a test may change."""
    return Path(shutil.copytree(run, tmp_path / run.name))


def run_cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    """``python -m training.train ARGS`` in a subprocess, as a user runs it."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [sys.executable, "-m", "training.train", *args],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
