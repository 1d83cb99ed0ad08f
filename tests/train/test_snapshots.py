"""MinuteSnapshots: the run's best.pt kept at wall-clock marks (swarm_patrol.train.snapshots)."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
from tiny_runs import TINY

from swarm_patrol.train import from_flags, train
from swarm_patrol.train import snapshots as module
from swarm_patrol.train.snapshots import MinuteSnapshots


class _Clock:
    """A clock that moves one minute at each reading."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        value, self.now = self.now, self.now + 60.0
        return value


def test_snapshots_copy_best_pt_at_each_mark_and_stop_the_run(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(module, "_clock", _Clock())
    seen = []

    def record(mark: float, minutes: float, steps: int) -> None:
        snapshot = tmp_path / f"m{mark:g}.pt"
        best = tmp_path / "stop" / "checkpoints" / "best.pt"
        assert snapshot.read_bytes() == best.read_bytes()
        seen.append((mark, minutes, steps))

    # The clock moves a minute a reading: the run starts at minute 1 (the constructor read
    # minute 0), so the round ends at steps 0, 100, 200 come at 1, 2, 3 minutes of training.
    snapshots = MinuteSnapshots([1.0, 2.5], lambda mark: tmp_path / f"m{mark:g}.pt", record)
    run = train(from_flags(**TINY, total_steps=1000, out=tmp_path, run_name="stop"), [snapshots])
    assert seen == [(1.0, 1.0, 0), (2.5, 3.0, 200)]
    with open(run / "metrics.csv", newline="") as f:
        assert [int(r["env_steps"]) for r in csv.DictReader(f)] == [0, 100, 200]  # stopped
    assert not list(tmp_path.glob("*.partial"))


@pytest.mark.parametrize("marks", [[], [2.0, 1.0]])
def test_marks_must_be_increasing(marks) -> None:
    with pytest.raises(ValueError, match="increasing"):
        MinuteSnapshots(marks, lambda m: Path(f"{m}"))
