"""Static maps against the exact optimum (paper Table 1).

Usage: ``python -m evaluation.static --policy greedy --maps 20 --out runs/eval/static``
(``--help`` lists every option). Writes report.md, CSV and PNG files into ``--out``.
"""

from __future__ import annotations

import os
import sys

# Sleeping, not spinning, OpenMP workers (see training/train.py); before torch loads.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from swarm_patrol.eval.args import StaticArgs
from swarm_patrol.eval.runner import cli_main
from swarm_patrol.eval.static import run_static


def main(argv: list[str] | None = None) -> int:
    return cli_main(StaticArgs, run_static, __doc__, argv)


if __name__ == "__main__":
    sys.exit(main())
