"""Ship a trained policy: ``python -m training.export RUN --out models/NAME``.

Copies ``RUN/checkpoints/best.pt`` (or ``--checkpoint``) as a policy-only checkpoint
``policy.pt`` (online weights and the environment config, loadable by
``swarm_patrol.agents.load_policy`` on CPU), with the run's ``config.json``,
``metrics.csv`` and ``validation.json`` and a ``README.md`` giving the command that
trained it, into ``--out``. Every file is written atomically.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import tyro

from swarm_patrol.train import export_run


@dataclasses.dataclass
class Args:
    """Options of the export."""

    run: tyro.conf.Positional[Path]
    """The training run folder (holds config.json and checkpoints/)."""
    out: Path = Path("models/policy")
    """Folder to write policy.pt and the run's records into."""
    checkpoint: str = "best.pt"
    """File in RUN/checkpoints/ to export."""
    command: str | None = None
    """The command that trained the run (recorded in README.md); None: rebuilt from
    config.json."""


def main(argv: list[str] | None = None) -> int:
    args = tyro.cli(Args, args=argv, description=__doc__)
    try:
        out = export_run(args.run, args.out, args.checkpoint, args.command)
    except (FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"policy written to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
