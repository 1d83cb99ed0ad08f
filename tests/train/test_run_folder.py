"""A run folder killed before its first checkpoint, and stale temporary files."""

from __future__ import annotations

from pathlib import Path

from swarm_patrol.train import from_flags, train
from swarm_patrol.train.checkpoints import remove_stale_temporaries

TINY = {
    "num_envs": 4, "episode_length": 25, "batch_size": 16, "learning_starts": 50,
    "replay_capacity": 1_000, "eval_maps": 1, "eval_starts": 2, "eval_steps": 20,
    "eval_every": 100, "checkpoint_every": 100, "eval_greedy": False, "progress": False,
    "threads": 1, "total_steps": 200,
}  # fmt: skip


def test_a_folder_killed_before_its_first_checkpoint_restarts_from_step_zero(
    tmp_path: Path,
) -> None:
    whole = train(from_flags(**TINY, out=tmp_path, run_name="whole"))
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
    run = train(from_flags(**{**TINY, "total_steps": 100}, out=tmp_path, run_name="r"))
    stale = [run / "checkpoints" / ".latest.pt.x1.tmp", run / "checkpoints" / ".best.pt.x2.tmp"]
    for path in stale:
        path.write_bytes(b"cut short")
    keep = run / "checkpoints" / "notes.tmp"  # not an atomic write's temporary: kept
    keep.write_text("mine")
    train(from_flags(resume=run, total_steps=200, progress=False))
    assert not any(p.exists() for p in stale) and keep.exists()
    assert remove_stale_temporaries(tmp_path / "missing") == []
