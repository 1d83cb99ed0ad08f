"""How long training takes to reach fixed validation levels: ``python -m evaluation.time_to_level``.

Trains each named recipe from scratch (``--parallel`` runs at a time, each in its own
process, the next starting when one ends) until its own validation (the training's
validation maps, docs/design.md section 9) has reached every level of its task or its
minutes have passed, and prints for each: environment steps/s,
updates/s, and the minutes (validations included) and environment steps at which each
level was first reached. Static recipes are measured at ``--static-levels`` of the K = 8
optimum, patrol recipes validated on one drone at ``--patrol-levels`` of the coverage score S
(lower is better), and swarm recipes validated on several drones at ``--swarm-levels`` of
the same S.

Minutes are wall-clock: they differ between machines and with what else runs, so the
recipes to compare are trained in the same invocation, under the same load. The table is
also written as ``time_to_level.csv`` in ``--out``. ``NAME:MINUTES`` gives one recipe its
own budget.

    python -m evaluation.time_to_level --recipes static static_pqn --minutes 12
    python -m evaluation.time_to_level --parallel 2 --threads 1 --recipes static static_pqn paper:8
    python -m evaluation.time_to_level --recipes swarm_pqn:14 --weights independent
"""

from __future__ import annotations

import csv
import dataclasses
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

import numpy as np
import tyro

from swarm_patrol.atomic import atomic_write
from swarm_patrol.train import Callback, TrainConfig, read_metrics, read_recipe, train
from swarm_patrol.train.curves import reached, time_to_levels
from swarm_patrol.train.logs import validation_column

#: The paper's learner, then each task's Double DQN recipe beside its PQN ones.
RECIPES = (
    "paper", "static", "static_pqn", "static_quick", "patrol", "patrol_pqn", "swarm", "swarm_pqn",
)  # fmt: skip


@dataclasses.dataclass
class Args:
    """Options of the time-to-level benchmark."""

    recipes: list[str] = dataclasses.field(default_factory=lambda: list(RECIPES))
    """Recipes of training/recipes (or JSON files) to train, in this order; NAME:MINUTES
    gives one its own budget."""
    minutes: float = 12.0
    """Wall-clock budget of each run; a run also stops once it has reached every level."""
    parallel: int = 1
    """Runs at a time, each in its own process (the 2-core machine's shipped runs were
    trained two at a time, one torch thread each)."""
    static_levels: list[float] = dataclasses.field(default_factory=lambda: [0.85, 0.90, 0.92])
    """Levels of a static run's best CTOR over the K = 8 optimum (higher is better)."""
    patrol_levels: list[float] = dataclasses.field(default_factory=lambda: [0.72, 0.70])
    """Levels of a patrol run's mean coverage score S, one drone validated (lower is better)."""
    swarm_levels: list[float] = dataclasses.field(default_factory=lambda: [0.3622, 0.3543])
    """Levels of S for a run validated on several drones: by default the best validations of the
    first four-drone policies, trained by the swarm recipe with independent and shared weights
    (docs/performance.md)."""
    threads: int = 2
    """Torch threads of each run (the env copies step in one more thread); 1 with --parallel 2."""
    weights: Literal["shared", "independent"] | None = None
    """Weights of every run's drones; None: each recipe's own."""
    seed: int = 1
    out: Path | None = None
    """Folder for the runs and time_to_level.csv; None: a temporary folder, deleted."""


class StopAtLevels(Callback):
    """Ends a run once its validation has reached every level."""

    def __init__(self, levels: list[float]) -> None:
        self.levels = list(levels)

    def on_validation(self, run: Any, result: Mapping[str, float], is_best: bool) -> None:
        key = validation_column(run.config.mode)
        value = result.get(key)
        if value is None:
            return
        self.levels = [lv for lv in self.levels if not reached(value, lv, run.config.mode)]
        if not self.levels:
            run.request_stop()


def levels_of(config: TrainConfig, args: Args) -> list[float]:
    """The levels a recipe's task is measured at."""
    if config.mode == "static":
        return args.static_levels
    return args.patrol_levels if config.validation_drones == 1 else args.swarm_levels


def split_budget(spec: str, minutes: float) -> tuple[str, float]:
    """``NAME:MINUTES`` as (NAME, MINUTES); a plain NAME gets ``minutes``."""
    name, sep, own = spec.rpartition(":")
    if not sep:
        return spec, minutes
    try:
        value = float(own)
    except ValueError:
        raise ValueError(f"{spec!r}: the budget after ':' must be minutes, got {own!r}") from None
    if not value > 0:
        raise ValueError(f"{spec!r}: the budget must be > 0 minutes")
    return name, value


def measure(spec: str, args: Args, out: Path) -> dict[str, Any]:
    """Train one recipe under its budget in this process; its row of the table."""
    recipe, minutes = split_budget(spec, args.minutes)
    config = read_recipe(recipe)
    run = {"out": str(out), "run_name": Path(recipe).stem, "time_limit": minutes,
           "threads": args.threads, "progress": False}  # fmt: skip
    overrides = {"seed": args.seed, "run": run}
    if args.weights is not None:
        overrides["weights"] = args.weights
    config = TrainConfig.merged(config, overrides)
    levels = levels_of(config, args)
    run_dir = train(config, callbacks=[StopAtLevels(levels)])
    speed = [r for r in read_metrics(run_dir / "speed.csv") if r["env_steps_per_s"] is not None]
    row: dict[str, Any] = {
        "recipe": Path(recipe).stem,
        "algo": config.algo,
        "task": config.mode,
        "weights": config.weights,
        "budget_min": minutes,
        "env_steps_per_s": float(np.mean([r["env_steps_per_s"] for r in speed])),
        "updates_per_s": float(np.mean([r["updates_per_s"] for r in speed])),
        "minutes": speed[-1]["elapsed_s"] / 60.0 if speed else 0.0,
    }
    for level, hit in time_to_levels(run_dir, levels).items():
        row[f"min_to_{level:g}"] = None if hit is None else hit[0]
        row[f"steps_to_{level:g}"] = None if hit is None else hit[1]
    return row


def measure_in_processes(args: Args, out: Path) -> list[dict[str, Any]]:
    """Every recipe in its own ``python -m evaluation.time_to_level`` process,
    ``args.parallel`` at a time; the rows in the order of ``args.recipes``."""
    pending = list(enumerate(args.recipes))
    running: list[tuple[int, subprocess.Popen]] = []
    while pending or running:
        while pending and len(running) < args.parallel:
            index, spec = pending.pop(0)
            print(f"training {spec} ...", file=sys.stderr)
            command = [sys.executable, "-m", "evaluation.time_to_level", "--recipes", spec,
                       "--minutes", str(args.minutes), "--threads", str(args.threads),
                       "--seed", str(args.seed), "--out", str(out / f"run{index}"),
                       *_forwarded_flags(args)]  # fmt: skip
            running.append((index, subprocess.Popen(command, cwd=_ROOT)))
        time.sleep(1.0)
        for item in [r for r in running if r[1].poll() is not None]:
            running.remove(item)
            if item[1].returncode != 0:
                raise RuntimeError(
                    f"training {args.recipes[item[0]]!r} failed (exit {item[1].returncode})"
                )
    return [_read_row(out / f"run{i}" / "time_to_level.csv") for i in range(len(args.recipes))]


_ROOT = Path(__file__).resolve().parents[1]


def _forwarded_flags(args: Args) -> list[str]:
    """The options a run's own process needs beside its recipe, budget, threads, seed and out."""
    flags = ["--static-levels", *map(str, args.static_levels),
             "--patrol-levels", *map(str, args.patrol_levels),
             "--swarm-levels", *map(str, args.swarm_levels)]  # fmt: skip
    return flags if args.weights is None else [*flags, "--weights", args.weights]


_TEXT_FIELDS = ("recipe", "algo", "task", "weights")


def _read_row(path: Path) -> dict[str, Any]:
    with path.open(newline="") as handle:
        (row,) = csv.DictReader(handle)
    return {k: v if k in _TEXT_FIELDS else (float(v) if v else None)
            for k, v in row.items()}  # fmt: skip


def table(rows: list[dict[str, Any]]) -> str:
    """The rows as a Markdown table; a level not reached reads '> {the run's budget}'."""
    # Levels in the order the rows list them: static ones rising, patrol ones falling.
    columns = list(dict.fromkeys(k for r in rows for k in r if k.startswith("min_to_")))
    head = ["recipe", "algo", "env steps/s", "updates/s", *(c[7:] for c in columns)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        recipe = r["recipe"] + (", independent" if r.get("weights") == "independent" else "")
        cells = [recipe, r["algo"], f"{r['env_steps_per_s']:.0f}", f"{r['updates_per_s']:.1f}"]
        for c in columns:
            if c not in r:
                cells.append("")
            elif r[c] is None:
                cells.append(f"> {r['budget_min']:g}")
            else:
                cells.append(f"{r[c]:.1f}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_csv(rows: list[dict[str, Any]], path: Path) -> None:
    """All rows' fields, one line per recipe, atomically."""
    fields = list(dict.fromkeys(k for r in rows for k in r))
    with atomic_write(path, mode="w") as handle:
        writer = csv.DictWriter(handle, fields)
        writer.writeheader()
        writer.writerows(rows)


def main(args: Args) -> list[dict[str, Any]]:
    """Train every recipe, print and return the table's rows."""
    for spec in args.recipes:  # a bad name fails before the first hour of training
        read_recipe(split_budget(spec, args.minutes)[0])
    with tempfile.TemporaryDirectory(prefix="time_to_level_") as scratch:
        out = args.out or Path(scratch)
        if args.parallel > 1:
            rows = measure_in_processes(args, out)
        else:
            rows = []
            for spec in args.recipes:
                print(f"training {spec} ...", file=sys.stderr)
                rows.append(measure(spec, args, out))
        if args.out is not None:
            write_csv(rows, out / "time_to_level.csv")
    print(f"Minutes (validations included) to first validate at each level; {args.threads} "
          f"torch thread(s) per run, {args.parallel} run(s) at a time:")  # fmt: skip
    print(table(rows))
    return rows


if __name__ == "__main__":
    main(tyro.cli(Args))
