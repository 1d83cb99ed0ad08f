"""A run folder killed before its first checkpoint, and stale temporary files."""

from __future__ import annotations

from pathlib import Path

from tiny_runs import tiny

from swarm_patrol.train import from_flags, train
from swarm_patrol.train.checkpoints import remove_stale_temporaries


def test_a_folder_killed_before_its_first_checkpoint_restarts_from_step_zero(
    tmp_path: Path,
) -> None:
    whole = train(tiny(tmp_path, "whole", total_steps=200))
    # What a kill after config.json and the step-0 row, before latest.pt, leaves behind.
    killed = tmp_path / "killed"
    (killed / "checkpoints").mkdir(parents=True)
    (killed / "config.json").write_bytes((whole / "config.json").read_bytes())
    lines = (whole / "metrics.csv").read_text().splitlines()
    (killed / "metrics.csv").write_text("\n".join(lines[:2]) + "\n")
    (killed / "events.out.tfevents.1.host").write_bytes(b"partial")
    stale = killed / "checkpoints" / ".latest.pt.abc123.tmp"
    stale.write_bytes(b"half a checkpoint")
    train(from_flags(resume=killed, progress=False))
    assert (killed / "metrics.csv").read_bytes() == (whole / "metrics.csv").read_bytes()
    assert not stale.exists() and not (killed / "events.out.tfevents.1.host").exists()
    assert (killed / "checkpoints" / "latest.pt").is_file()


def test_stale_temporary_files_are_removed_on_resume(tmp_path: Path) -> None:
    run = train(tiny(tmp_path, "r", total_steps=100))
    stale = [run / "checkpoints" / ".latest.pt.x1.tmp", run / "checkpoints" / ".best.pt.x2.tmp"]
    for path in stale:
        path.write_bytes(b"cut short")
    keep = run / "checkpoints" / "notes.tmp"  # not an atomic write's temporary: kept
    keep.write_text("mine")
    train(from_flags(resume=run, total_steps=200, progress=False))
    assert not any(p.exists() for p in stale) and keep.exists()
    assert remove_stale_temporaries(tmp_path / "missing") == []
