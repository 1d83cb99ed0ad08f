"""Train Double DQN drones on swarm_patrol (paper sec. 3.4; DESIGN section 8).

Usage: ``python -m training.train --n-drones 1 --mode static --total-steps 200000``
(``--help`` lists every option; ``--resume runs/NAME`` continues a run). Writes
config.json, metrics.csv, speed.csv, TensorBoard events and checkpoints/{latest,best}.pt
into ``{--out}/{--run-name}``; see docs/training.md.
"""

from __future__ import annotations

import os
import sys

# Sleeping, not spinning, OpenMP workers: on a busy shared machine torch's spinning
# threads otherwise slow every update down by up to 30x. Must precede importing torch.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import tyro

from swarm_patrol.training import TrainConfig, train


def main(argv: list[str] | None = None) -> int:
    try:
        config = tyro.cli(TrainConfig, args=argv, description=__doc__)
        run_dir = train(config)
    except (FileExistsError, FileNotFoundError, ValueError, RuntimeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"run written to {run_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
