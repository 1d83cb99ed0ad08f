"""Shared test settings: a headless plotting backend for render tests, and a fixture
that runs a test under each env backend."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(params=["numba", "numpy"])
def backend(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    """Run a test under each backend: every SwarmPatrolEnv built during it uses this one.

    Covers ``parallel_env``, ``env`` and ``gymnasium.make("SwarmPatrol-v0")`` alike; an
    explicit ``backend=`` argument still wins.
    """
    from swarm_patrol.env import SwarmPatrolEnv

    init = SwarmPatrolEnv.__init__

    def patched(self, relevance_map=None, render_mode=None, config=None, **options):
        if config is None:
            options.setdefault("backend", request.param)
        elif "backend" not in options:
            config = config.replace(backend=request.param)
        init(self, relevance_map, render_mode, config, **options)

    monkeypatch.setattr(SwarmPatrolEnv, "__init__", patched)
    return request.param
