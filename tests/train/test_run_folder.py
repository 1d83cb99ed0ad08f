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


def test_a_missing_or_damaged_config_json_is_named_by_every_reader(tmp_path: Path) -> None:
    """resume, export, select_top and the curves read config.json through one reader, which
    names the file and what is wrong with it."""
    import json

    import pytest

    from swarm_patrol.train import export_run, plot_learning_curve, read_run_record
    from training.select_top import main as select_main

    run = train(tiny(tmp_path, "r", total_steps=100))
    config, record = read_run_record(run)
    assert config.total_steps == 100 and record["env"]["n_drones"] == 1
    path = run / "config.json"
    good = path.read_text()
    damaged = {
        "{not json": "cannot be read as JSON",
        "[1, 2]": "no train or env config",
        json.dumps({"train": record["train"]}): "no env config",
        json.dumps({**record, "train": {**record["train"], "total_steps": -5}}): "total_steps",
        json.dumps({**record, "train": {**record["train"], "warp": 9}}): "warp",
    }
    readers = [
        lambda: read_run_record(run),
        lambda: train(from_flags(resume=run, progress=False)),
        lambda: export_run(run, tmp_path / "shipped"),
        lambda: plot_learning_curve(run, tmp_path / "curve.png"),
    ]
    for text, why in damaged.items():
        path.write_text(text)
        for read in readers:
            with pytest.raises(ValueError, match=why) as caught:
                read()
            assert str(path) in str(caught.value)
        assert select_main([str(run)]) == 2
    path.write_text(good)
    path.unlink()
    for read in readers:
        with pytest.raises(FileNotFoundError, match=r"is not a training run: no config\.json"):
            read()
    assert select_main([str(run)]) == 2
