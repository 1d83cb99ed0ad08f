"""Plot a run's learning curve (validation score against environment steps).

Usage: ``python -m training.plot runs/A runs/B --labels A B --out docs/images/curve.png``.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import tyro

from swarm_patrol.train import plot_learning_curve


@dataclasses.dataclass
class PlotArgs:
    """Plot the validation curve of a training run."""

    runs: tyro.conf.Positional[tuple[Path, ...]]
    """Run folders (each holding metrics.csv, config.json and validation.json)."""
    out: Path = Path("learning_curve.png")
    """The PNG to write."""
    labels: tuple[str, ...] | None = None
    """A legend label per run; None: the run folders' names."""
    title: str | None = None
    """Figure title; None: the validation set."""


def main(argv: list[str] | None = None) -> int:
    args = tyro.cli(PlotArgs, args=argv, description=__doc__)
    try:
        labels = list(args.labels) if args.labels is not None else None
        path = plot_learning_curve(list(args.runs), args.out, labels, args.title)
    except (FileNotFoundError, KeyError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
