"""Train one peer on one task until its last mark: ``python -m evaluation.peer_train``.

``python -m evaluation.peers`` runs this in the peer's own venv (BenchMARL's needs a TorchRL,
RLlib's a gymnasium, that cannot share the main venv); run it by hand to train one peer
alone. The run folder (``swarm_patrol.eval.peers``) gets ``versions.json``,
``settings.json`` (seed, threads, marks, frames per batch), a snapshot per mark and
``progress.csv``. An unfinished run is not resumed: its minutes would not be comparable.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import tyro

from swarm_patrol.eval.peers import (
    PEER_TASKS,
    SETTINGS_FILE,
    check_marks,
    check_peers,
    library_versions,
    run_folder,
    train_ours,
)
from swarm_patrol.reporting import write_text_atomic


@dataclasses.dataclass
class Args:
    """Train one peer (swarm_patrol.eval.peers.PEERS) on one task for its marks."""

    peer: str
    """The peer's name (ours_pqn_shared, benchmarl_iql, ...)."""
    task: str = "n4"
    """The task: n4 (four drones) or n1 (one drone)."""
    marks: tuple[float, ...] = (15.0, 30.0, 60.0)
    """Minutes at which to keep a snapshot; the run stops after the last."""
    out: Path = Path("results/peers")
    """The comparison's folder; the run goes to runs/<task>/<peer> in it (replaced)."""
    seed: int = 0
    """The run's seed."""
    threads: int = 2
    """Torch threads (the machine's cores: one run at a time)."""
    frames_per_batch: int | None = None
    """BenchMARL and RLlib: frames collected per iteration (None: the library's default)."""


def main(args: Args) -> Path:
    peer = check_peers([args.peer], args.task)[0]
    marks = check_marks(args.marks)
    run = run_folder(args.out, args.task, peer.name)
    if run.exists():
        shutil.rmtree(run)
    run.mkdir(parents=True)
    write_text_atomic(run / "versions.json", json.dumps(library_versions(), indent=2) + "\n")
    settings = {"seed": args.seed, "threads": args.threads, "marks": marks,
                "frames_per_batch": args.frames_per_batch}  # fmt: skip
    write_text_atomic(run / SETTINGS_FILE, json.dumps(settings, indent=2) + "\n")
    if peer.library == "ours":
        train_ours(peer, args.task, run, marks, args.seed, args.threads)
    elif peer.library == "benchmarl":
        import torch

        from swarm_patrol.integrations.benchmarl_peer import train_for_minutes

        torch.set_num_threads(args.threads)
        task = PEER_TASKS[args.task]
        train_for_minutes(task, peer.algorithm, marks, run, args.seed, args.frames_per_batch)
    else:
        from swarm_patrol.integrations.rllib_peer import train_for_minutes

        task = PEER_TASKS[args.task]
        train_for_minutes(task, peer.algorithm, marks, run, args.seed, args.frames_per_batch)
    return run


if __name__ == "__main__":
    main(tyro.cli(Args))
