"""The benchmark runs as a user runs it and prints every figure with its ratio."""

from __future__ import annotations

import subprocess
import sys


def test_benchmark_prints_every_figure() -> None:
    args = ["--seconds", "0.05", "--rounds", "1", "--max-rounds", "1", "--gif-frames", "0"]
    args += ["--swarm", "2", "--batch-envs", "2", "--batch-drones", "2"]
    out = subprocess.run(
        [sys.executable, "-m", "evaluation.benchmark", *args],
        capture_output=True,
        text=True,
        check=True,
        timeout=300,
    ).stdout
    for figure in ("env API, N=1", "env API, N=2", "batched E=2 x N=2, 2 threads", "startup"):
        assert figure in out, out
    assert out.count("x  ") >= 4, "every throughput figure has its ratio"
