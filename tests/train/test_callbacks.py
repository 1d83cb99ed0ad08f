"""Callbacks of the training loop (swarm_patrol.train.callbacks)."""

from __future__ import annotations

import csv
from pathlib import Path

from tiny_runs import TINY

from swarm_patrol.train import Callback, from_flags, train

#: No checkpoint is due at step 100, so a run stopped there shows the one a stop writes.
RUN = {**TINY, "checkpoint_every": 200}


class Recorder(Callback):
    """Writes down every hook call, with the step the learner had."""

    def __init__(self, stop_at: int | None = None) -> None:
        self.calls: list[tuple[str, int]] = []
        self.stop_at = stop_at

    def on_run_start(self, run):
        self.calls.append(("start", run.learner.env_steps))

    def on_validation(self, run, result, is_best):
        assert set(result) == {"val_ctor", "val_ctor_frac"}
        self.calls.append(("validation", run.learner.env_steps))

    def on_checkpoint(self, run, path):
        assert path.is_file()
        self.calls.append((path.name, run.learner.env_steps))

    def on_round_end(self, run, row, timing):
        self.calls.append(("round", row["env_steps"]))
        if self.stop_at is not None and row["env_steps"] >= self.stop_at:
            run.request_stop()

    def on_run_end(self, run):
        self.calls.append(("end", run.learner.env_steps))


def _steps(run: Path) -> list[int]:
    with open(run / "metrics.csv", newline="") as f:
        return [int(r["env_steps"]) for r in csv.DictReader(f)]


def test_hooks_come_in_order_and_a_user_callback_changes_nothing(tmp_path: Path) -> None:
    recorder = Recorder()
    run = train(from_flags(**RUN, total_steps=200, out=tmp_path, run_name="a"), [recorder])
    plain = train(from_flags(**RUN, total_steps=200, out=tmp_path, run_name="b"))
    assert (run / "metrics.csv").read_bytes() == (plain / "metrics.csv").read_bytes()
    calls = recorder.calls
    assert calls[0] == ("start", 0) and calls[-1] == ("end", 200)
    # Step 0: validation (the first is the best so far), its row, the first latest.pt.
    assert calls[1:5] == [("validation", 0), ("best.pt", 0), ("round", 0), ("latest.pt", 0)]
    assert [c for c in calls if c[0] == "round"] == [("round", 0), ("round", 100), ("round", 200)]
    assert [c for c in calls if c[0] == "validation"] == [("validation", s) for s in (0, 100, 200)]
    assert calls[-2] == ("latest.pt", 200)  # the end's checkpoint comes after its row


def test_a_callback_can_stop_the_run_and_it_resumes(tmp_path: Path) -> None:
    recorder = Recorder(stop_at=100)
    config = from_flags(**RUN, total_steps=400, out=tmp_path, run_name="stop")
    run = train(config, [recorder])
    assert _steps(run) == [0, 100]
    assert ("latest.pt", 100) in recorder.calls  # written although no checkpoint was due
    train(from_flags(resume=run, progress=False))
    assert _steps(run) == [0, 100, 200, 300, 400]
