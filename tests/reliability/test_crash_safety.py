"""Crash safety: SIGKILL a training subprocess at random points, then ``--resume``.

Kill points: the default run has 3 (inside the second write of latest.pt, with the temp
file written but not renamed; inside a gradient step; at a random moment of a resumed
process); the slow run has 6 (those plus a random moment, the first write of a resumed
process, and another random moment). After every kill the
latest checkpoint loads (checksum included) and never goes backwards; the last
``--resume`` reaches the planned step count, and with ``--save-replay`` its metrics are
byte-identical to a run that was never interrupted.
"""

from __future__ import annotations

import csv
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from tiny_runs import TINY, cli_flags

from swarm_patrol.agents import load_checkpoint
from swarm_patrol.train import from_flags, train

ROOT = Path(__file__).resolve().parents[2]
CHILD = Path(__file__).with_name("_crash_child.py")
RUN = {**TINY, "seed": 11, "save_replay": True}
ARGS = cli_flags(RUN)
SHORT = [("save", 2), ("update", 30), ("random", 0)]
LONG = [("save", 2), ("random", 0), ("update", 30), ("random", 0), ("save", 1), ("random", 0)]


def _launch(run: Path, crash_at: str | None, marker: Path, total: int) -> subprocess.Popen[bytes]:
    if (run / "checkpoints" / "latest.pt").exists():
        args = ["--resume", str(run), "--total-steps", str(total)]
    else:
        args = ["--out", str(run.parent), "--run-name", run.name, f"--total-steps={total}", *ARGS]
    env = {**os.environ, "PYTHONPATH": str(ROOT), "CRASH_MARKER": str(marker)}
    env.pop("CRASH_AT", None)
    if crash_at:
        env["CRASH_AT"] = crash_at
    return subprocess.Popen(
        [sys.executable, str(CHILD), *args], cwd=ROOT, env=env, stderr=subprocess.PIPE
    )


def _wait(condition, process: subprocess.Popen[bytes], timeout: float = 60.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        if process.poll() is not None:
            return False
        time.sleep(0.02)
    raise TimeoutError("the training child neither reached the kill point nor ended")


def _steps(path: Path) -> list[int]:
    with open(path, newline="") as f:
        return [int(row["env_steps"]) for row in csv.DictReader(f)]


@pytest.mark.parametrize(
    ("plan", "total"),
    [
        pytest.param(SHORT, 1000, id="3-kills"),
        pytest.param(LONG, 2000, id="6-kills", marks=pytest.mark.slow),
    ],
)
def test_sigkill_at_random_points_then_resume_reaches_the_plan(
    tmp_path: Path, plan: list[tuple[str, int]], total: int
) -> None:
    rng = random.Random(7)
    run = tmp_path / "runs" / "crash"
    latest = run / "checkpoints" / "latest.pt"
    killed, last_step = [], -1
    for i, (kind, n) in enumerate(plan):
        marker = tmp_path / f"marker{i}"
        child = _launch(run, None if kind == "random" else f"{kind}:{n}", marker, total)
        try:
            if kind == "random":
                before = latest.stat().st_mtime_ns if latest.exists() else None
                # Wait until this process has saved once (it is in the loop), then kill
                # at a random moment of the following rounds.
                hit = _wait(
                    lambda b=before: latest.exists() and latest.stat().st_mtime_ns != b, child
                )
                time.sleep(rng.uniform(0.0, 0.5))
            else:
                hit = _wait(marker.exists, child)
            assert hit and child.poll() is None, (i, kind, child.stderr.read().decode()[-2000:])
            child.send_signal(signal.SIGKILL)
        finally:
            child.kill()
            child.wait()
            child.stderr.close()
        killed.append(f"{kind}:{n}")
        data = load_checkpoint(latest)  # loads, checksum verified
        step = int(data["learner"]["counters"]["env_steps"])
        assert step >= last_step, "the latest checkpoint went backwards"
        assert step < total, "the run finished before it was killed: raise total"
        last_step = step
    assert len(killed) == len(plan)

    final = _launch(run, None, tmp_path / "unused", total)
    _, err = final.communicate(timeout=120)
    assert final.returncode == 0, err.decode()[-2000:]
    assert int(load_checkpoint(latest)["learner"]["counters"]["env_steps"]) == total
    steps = _steps(run / "metrics.csv")
    assert steps == list(range(0, total + 1, 100)), steps

    # save_replay makes every resume bit-exact: the same metrics as one unbroken run.
    whole = train(from_flags(**RUN, total_steps=total, out=tmp_path / "runs", run_name="whole"))
    assert (run / "metrics.csv").read_bytes() == (whole / "metrics.csv").read_bytes()
