"""Patrolling coverage score over time against zig-zag and greedy (paper Fig. 7).

Usage: ``python -m evaluation.patrol --policy greedy --maps 20 --out runs/eval/patrol``
(``--help`` lists every option). Writes report.md, CSV and PNG files into ``--out``.
"""

from __future__ import annotations

import sys

import tyro

from swarm_patrol.experiments import PatrolArgs, run_patrol


def main(argv: list[str] | None = None) -> int:
    args = tyro.cli(PatrolArgs, args=argv, description=__doc__)
    try:
        out = run_patrol(args)
    except (FileExistsError, NotADirectoryError, ValueError, RuntimeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"report written to {out / 'report.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
