"""Swarms of N = 1, 2, 4, 8 drones: shared vs independent weights against baselines.

Usage: ``python -m evaluation.swarm --policy greedy --maps 20 --out runs/eval/swarm``
(``--help`` lists every option). Writes report.md, CSV and PNG files into ``--out``.
"""

from __future__ import annotations

import os
import sys

# Sleeping, not spinning, OpenMP workers (see training/train.py); before torch loads.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from swarm_patrol.eval.args import SwarmArgs
from swarm_patrol.eval.runner import cli_main
from swarm_patrol.eval.swarm import run_swarm


def main(argv: list[str] | None = None) -> int:
    return cli_main(SwarmArgs, run_swarm, __doc__, argv)


if __name__ == "__main__":
    sys.exit(main())
