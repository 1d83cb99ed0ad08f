"""Swarms of N = 1, 2, 4, 8 drones: shared vs independent weights against baselines.

Usage: ``python -m evaluation.swarm --policy greedy --maps 20 --out runs/eval/swarm``
(``--help`` lists every option). Writes report.md, CSV and PNG files into ``--out``.
"""

from __future__ import annotations

import sys

import tyro

from swarm_patrol.experiments import SwarmArgs, run_swarm


def main(argv: list[str] | None = None) -> int:
    args = tyro.cli(SwarmArgs, args=argv, description=__doc__)
    try:
        out = run_swarm(args)
    except (FileExistsError, NotADirectoryError, ValueError, RuntimeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"report written to {out / 'report.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
