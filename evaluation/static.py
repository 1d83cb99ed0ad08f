"""Static maps against the exact optimum (paper Table 1).

Usage: ``python -m evaluation.static --policy greedy --maps 20 --out runs/eval/static``
(``--help`` lists every option). Writes report.md, CSV and PNG files into ``--out``.
"""

from __future__ import annotations

import sys

import tyro

from swarm_patrol.experiments import StaticArgs, run_static


def main(argv: list[str] | None = None) -> int:
    args = tyro.cli(StaticArgs, args=argv, description=__doc__)
    try:
        out = run_static(args)
    except (FileExistsError, NotADirectoryError, ValueError, RuntimeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"report written to {out / 'report.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
