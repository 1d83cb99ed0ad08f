"""Patrolling coverage score over time against zig-zag and greedy (paper Fig. 7).

Usage: ``python -m evaluation.patrol --policy greedy --maps 20 --out runs/eval/patrol``
(``--help`` lists every option). Writes report.md, CSV and PNG files into ``--out``.
"""

from __future__ import annotations

import os
import sys

# Sleeping, not spinning, OpenMP workers (see training/train.py); before torch loads.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from swarm_patrol.eval.args import PatrolArgs
from swarm_patrol.eval.patrol import run_patrol
from swarm_patrol.eval.runner import cli_main


def main(argv: list[str] | None = None) -> int:
    return cli_main(PatrolArgs, run_patrol, __doc__, argv)


if __name__ == "__main__":
    sys.exit(main())
