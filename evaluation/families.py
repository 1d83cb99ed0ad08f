"""A picture of every map family: one map per family in a grid (docs/maps.md).

Usage: ``python -m evaluation.families --out docs/images/families.png`` (``--seed``,
``--shape`` and ``--dpi`` change what is drawn).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from swarm_patrol.core.families import FAMILIES
from swarm_patrol.core.maps import random_relevance_map
from swarm_patrol.reporting import save_figure_atomic


def families_figure(
    path: Path, seed: int = 0, shape: tuple[int, int] = (100, 100), dpi: int = 60
) -> Path:
    """Draw map ``seed`` of every family, two rows, into ``path`` (PNG)."""
    from matplotlib.figure import Figure

    names = list(FAMILIES)
    cols = math.ceil(len(names) / 2)
    figure = Figure(figsize=(2.2 * cols, 4.6), dpi=dpi)
    for i, name in enumerate(names):
        ax = figure.add_subplot(2, cols, i + 1)
        relevance = random_relevance_map(shape, seed, family=name)
        ax.imshow(relevance, origin="lower", cmap="viridis", interpolation="nearest")
        ax.set_title(name, fontsize=10)
        ax.set_xticks([])
        ax.set_yticks([])
    figure.suptitle(f"Map families, seed {seed}, {shape[0]} x {shape[1]} cells", fontsize=10)
    figure.tight_layout()
    save_figure_atomic(figure, path)
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/images/families.png"))
    parser.add_argument("--seed", type=int, default=0, help="map seed of every panel")
    parser.add_argument("--shape", type=int, nargs=2, default=(100, 100), help="rows cols")
    parser.add_argument("--dpi", type=int, default=60)
    args = parser.parse_args(argv)
    out = families_figure(args.out, args.seed, tuple(args.shape), args.dpi)
    print(f"written {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
