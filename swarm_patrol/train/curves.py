"""Learning curves: the validation score of one or more runs against environment steps."""

from __future__ import annotations

import json
import os
from pathlib import Path

from swarm_patrol.train.config import TrainConfig
from swarm_patrol.train.logs import read_metrics, read_run_record, validation_column
from swarm_patrol.train.validation import OPTIMUM_K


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
    from matplotlib.figure import Figure

    from swarm_patrol.reporting import save_figure_atomic

    dirs, configs = _plotted_runs(run_dirs, labels)
    static = configs[0].mode == "static"
    key = validation_column(configs[0].mode)
    fig = Figure(figsize=(6.4, 4.0), dpi=120)
    ax = fig.subplots()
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
    maps = configs[0].eval.maps
    ax.set_title(title or f"validation: {maps} held-out maps, {runs} runs", fontsize=10)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_figure_atomic(fig, out)
    return out


def _plotted_runs(
    run_dirs: str | os.PathLike[str] | list[str | os.PathLike[str]], labels: list[str] | None
) -> tuple[list[Path], list[TrainConfig]]:
    """The run folders to plot on one axis and their training configs, checked."""
    dirs = (
        [Path(run_dirs)] if isinstance(run_dirs, (str, os.PathLike)) else list(map(Path, run_dirs))
    )
    if not dirs:
        raise ValueError("give at least one run folder to plot")
    if labels is not None and len(labels) != len(dirs):
        raise ValueError(f"got {len(labels)} labels for {len(dirs)} runs")
    configs = [read_run_record(d).config for d in dirs]
    static = configs[0].mode == "static"
    if any((c.mode == "static") != static for c in configs):
        raise ValueError("cannot plot static and dynamic runs on one axis")
    return dirs, configs


def reached(value: float, level: float, mode: str) -> bool:
    """Whether a validation score is at ``level`` or better: a static run's best CTOR
    over the optimum rises to it, a dynamic run's coverage score falls to it."""
    return value >= level if mode == "static" else value <= level


def time_to_levels(
    run_dir: str | os.PathLike[str], levels: list[float]
) -> dict[float, tuple[float, int] | None]:
    """When a run's validation first reached each of ``levels``: (minutes of the run's
    own clock, validations included; environment steps), or None if it never did.

    The minutes are ``speed.csv``'s ``elapsed_s`` at the validated round: wall-clock time,
    so they depend on the machine and on what else ran beside the run.
    """
    run_dir = Path(run_dir)
    mode = read_run_record(run_dir).config.mode
    key = validation_column(mode)
    elapsed = {r["env_steps"]: r["elapsed_s"] for r in read_metrics(run_dir / "speed.csv")}
    rows = [r for r in read_metrics(run_dir / "metrics.csv") if r[key] is not None]
    out: dict[float, tuple[float, int] | None] = {}
    for level in levels:
        hit = next((r for r in rows if reached(r[key], level, mode)), None)
        out[level] = (
            None if hit is None else (elapsed[hit["env_steps"]] / 60.0, int(hit["env_steps"]))
        )
    return out
