"""A run's records: ``config.json`` (read here, written by :mod:`swarm_patrol.train.
run_folder`) and its CSV logs, ``metrics.csv`` (a function of the config alone) and
``speed.csv``."""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from swarm_patrol import atomic
from swarm_patrol.train.config import TrainConfig

#: A run's record of its configs (train, env), name, device and torch version.
CONFIG_FILE = "config.json"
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


def csv_cell(value: Any) -> str:
    """A CSV cell: empty for None/NaN, ints as ints, floats with 10 significant digits."""
    if value is None:
        return ""
    if isinstance(value, (bool, np.bool_, int, np.integer)):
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
        atomic.write_text(self.path, buffer.getvalue())

    def write(self, row: Mapping[str, Any]) -> None:
        """Append one row (missing columns are empty) and flush it."""
        self._writer.writerow([csv_cell(row.get(name)) for name in self.fields])
        self._file.flush()

    def close(self) -> None:
        self._file.close()


def read_metrics(path: str | os.PathLike[str]) -> list[dict[str, float | None]]:
    """Rows of a run's ``metrics.csv`` (or ``speed.csv``) as floats (None where empty)."""
    with open(path, newline="", encoding="utf-8") as f:
        return [
            {k: float(v) if v != "" else None for k, v in row.items()} for row in csv.DictReader(f)
        ]


def validation_column(mode: str) -> str:
    """The metrics.csv column a run of ``mode`` is validated by: ``val_ctor_frac``
    (static, the fraction of the K = 8 optimum, higher is better) or ``val_coverage``
    (dynamic, mean coverage score S, lower is better)."""
    return "val_ctor_frac" if mode == "static" else "val_coverage"


class RunRecord(NamedTuple):
    """A training run's ``config.json``, read by :func:`read_run_record`."""

    config: TrainConfig
    """Its training config, parsed."""
    saved: dict[str, Any]
    """The file as saved: ``train`` and ``env`` (``EnvConfig.from_dict``) among its keys."""


def read_run_record(run_dir: str | os.PathLike[str]) -> RunRecord:
    """A training run's ``config.json``, checked: its TrainConfig and the saved dict.

    Raises:
        FileNotFoundError: The folder holds no config.json: it is not a training run.
        ValueError: The file is not JSON, not a run's record, or its training config is
            not valid (naming the file).
    """
    path = Path(run_dir) / CONFIG_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{str(run_dir)!r} is not a training run: no {CONFIG_FILE}")
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ValueError(f"{str(path)!r} cannot be read as JSON: {err}") from err
    found = record if isinstance(record, dict) else {}
    missing = [key for key in ("train", "env") if not isinstance(found.get(key), dict)]
    if missing:
        raise ValueError(
            f"{str(path)!r} is not a swarm_patrol run's record: no {' or '.join(missing)} config"
        )
    try:
        config = TrainConfig.from_dict(record["train"])
    except (TypeError, ValueError) as err:
        raise ValueError(f"{str(path)!r} holds no valid training config: {err}") from err
    return RunRecord(config, record)
