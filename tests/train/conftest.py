"""Runs that several training tests read: made once per module, copied before a change."""

from __future__ import annotations

from pathlib import Path

import pytest
from tiny_runs import TINY_ARGS, run_cli, tiny

from swarm_patrol.train import train


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One CLI run of 200 steps (two rounds)."""
    out = tmp_path_factory.mktemp("cli")
    result = run_cli("--total-steps", "200", "--out", str(out), "--run-name", "cli", *TINY_ARGS)
    assert result.returncode == 0, result.stderr
    return out / "cli"


@pytest.fixture(scope="module")
def small_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One in-process run of 100 steps."""
    return train(tiny(tmp_path_factory.mktemp("small"), "small", total_steps=100))
