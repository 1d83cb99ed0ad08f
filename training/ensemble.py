"""Make one policy of several trained networks: ``python -m training.ensemble A.pt B.pt
--out E.pt``.

The ensemble's Q-values are the mean of its members' (``swarm_patrol.agents.
ensemble_policies``), and it acts greedily on them like any policy: the suites,
``training.values`` and ``training.export`` take the file as they take one network.
It suits networks of separate runs (other seeds, the same recipe), whose weights cannot
be averaged into one network as ``training.select_top --average`` does for networks of one
run. A source that is itself an ensemble (a shipped ``policy.pt``, say) brings all its
members. Every member must have the same structure and environment config. Each costs one
forward pass, so an ensemble of K networks acts K times slower. ``--member K`` does the
reverse: it writes the K-th network of one ensemble (1 for the first), to fly it alone or
to warm-start a run (``training.train --init-from`` takes one network).

Example (two seeds trained side by side, one core each, then each run's selection):

    python -m training.ensemble runs/A/checkpoints/avg_best5.pt \\
        runs/B/checkpoints/avg_best5.pt --out runs/A/checkpoints/ensemble.pt
    python -m training.ensemble models/static_n1/policy.pt --member 2 --out member2.pt
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import tyro

from swarm_patrol.agents import CheckpointError, ensemble_member, ensemble_policies, load_policy


@dataclasses.dataclass
class Args:
    """Options of the ensemble."""

    sources: tyro.conf.Positional[tuple[Path, ...]]
    """Two or more checkpoints (policy-only or full) of one structure; an ensemble among
    them brings all its members. With ``--member``, one ensemble."""
    out: Path
    """The policy-only checkpoint to write (atomically): the ensemble, or the member."""
    member: int | None = None
    """Write this member of the one source (1 for the first) instead of an ensemble."""
    overwrite: bool = False
    """Replace ``out`` if it exists."""


def main(argv: list[str] | None = None) -> int:
    args = tyro.cli(Args, args=argv, description=__doc__)
    if args.out.exists() and not args.overwrite:
        print(f"error: {str(args.out)!r} exists (pass --overwrite to replace it)", file=sys.stderr)
        return 2
    if args.out.resolve() in {s.resolve() for s in args.sources}:
        print(f"error: --out {str(args.out)!r} is one of the sources", file=sys.stderr)
        return 2
    if args.member is not None:
        return _write_member(args)
    try:
        out = ensemble_policies(list(args.sources), args.out)
    except (FileNotFoundError, CheckpointError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    policy = load_policy(out)
    print(f"ensemble of {policy.members} networks written to {out}")
    for record in policy.extra["ensemble_of"]:
        print(f"  {record['file']}: seed {record['seed']}, {record['env_steps']:,} env steps")
    return 0


def _write_member(args: Args) -> int:
    if len(args.sources) != 1:
        print(
            f"error: --member takes one ensemble, got {len(args.sources)} sources", file=sys.stderr
        )
        return 2
    try:
        out = ensemble_member(args.sources[0], args.member, args.out)
    except (FileNotFoundError, CheckpointError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    record = load_policy(out).extra["member_of"]
    print(f"member {args.member} of {str(args.sources[0])!r} written to {out}")
    print(f"  {record['file']}: seed {record['seed']}, {record['env_steps']:,} env steps")
    return 0


if __name__ == "__main__":
    sys.exit(main())
