"""The benchmark runs as a user runs it and prints every figure, with its ratio to the
reference where it has one."""

from __future__ import annotations

import re
import subprocess
import sys


def test_benchmark_prints_every_figure() -> None:
    args = ["--seconds", "0.05", "--rounds", "1", "--max-rounds", "1", "--gif-frames", "0"]
    args += ["--swarm", "2", "--batch-envs", "2", "--batch-drones", "2"]
    args += ["--optimum-k", "8", "--training-rounds", "1"]
    out = subprocess.run(
        [sys.executable, "-m", "evaluation.benchmark", *args],
        capture_output=True,
        text=True,
        check=True,
        timeout=300,
    ).stdout
    figures = ("env API, N=1", "env API, N=2", "batched E=2 x N=2, 2 threads", "startup")
    figures += ("exact optimum, K=8", "training, CPU network", "learner waiting for the env")
    figures += ("batched, 20 no-fly zones", "batched, batteries", "batched, mean pixels")
    for figure in figures:
        assert figure in out, out
    ratios = re.findall(r"\d[\d,]*(?:\.\d+)?x(?=\s|$)", out, re.MULTILINE)
    # Env API N=1 and N=2, batched with 2 threads and 1, the exact optimum.
    assert len(ratios) >= 5, "every figure with a reference has its ratio"
    # The training loop has one form: no reference column, a rate in the other.
    for unit in ("env steps/s", "updates/s"):
        line = next(
            x for x in out.splitlines() if x.startswith("training, CPU network") and unit in x
        )
        assert re.fullmatch(rf"training, CPU network\s+{unit}\s+-\s+[\d,]+\.\d", line.strip()), line
