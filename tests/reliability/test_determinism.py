"""Determinism: one seed, one trajectory, bit for bit.

Across repeated ``reset(seed=...)`` on one env, across fresh envs, and across processes
(both backends); and a training run repeated in another process writes the same
metrics.csv byte for byte on CPU.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from swarm_patrol.env import SwarmPatrolEnv
from swarm_patrol.train import from_flags, train

ROOT = Path(__file__).resolve().parents[2]
OPTIONS = {"n_drones": 3, "mode": "dynamic", "map_shape": (30, 40), "min_separation": 2.0}


def trajectory_digest(env: SwarmPatrolEnv, seed: int, steps: int = 60) -> str:
    """sha256 of every observation, reward, state, mask and info of one seeded episode."""
    hasher = hashlib.sha256()
    obs, _ = env.reset(seed=seed)
    actions = np.random.default_rng(seed)
    for _ in range(steps):
        for name in env.possible_agents:
            hasher.update(np.ascontiguousarray(obs[name]).tobytes())
        hasher.update(env.drone_states.tobytes())
        hasher.update(env.temporal_mask.tobytes())
        act = {a: int(actions.integers(12)) for a in env.agents}
        obs, rewards, _, _, infos = env.step(act)
        hasher.update(np.array([rewards[a] for a in env.possible_agents]).tobytes())
        hasher.update(np.array([infos[a]["ctor"] for a in env.possible_agents]).tobytes())
    return hasher.hexdigest()


CHILD = """
import sys
sys.path.insert(0, {here!r})
from test_determinism import OPTIONS, trajectory_digest
from swarm_patrol.env import SwarmPatrolEnv
print(trajectory_digest(SwarmPatrolEnv(backend={backend!r}, **OPTIONS), 5))
"""


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_same_seed_same_trajectory_across_resets_envs_and_processes(backend: str) -> None:
    env = SwarmPatrolEnv(backend=backend, **OPTIONS)
    first = trajectory_digest(env, 5)
    trajectory_digest(env, 6)  # another episode in between changes nothing
    assert trajectory_digest(env, 5) == first
    assert trajectory_digest(SwarmPatrolEnv(backend=backend, **OPTIONS), 5) == first
    assert trajectory_digest(env, 6) != first
    code = CHILD.format(here=str(Path(__file__).parent), backend=backend)
    child = subprocess.run(
        [sys.executable, "-c", code],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT), "PYTHONHASHSEED": "123"},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert child.returncode == 0, child.stderr
    assert child.stdout.strip() == first


def test_a_training_run_repeated_in_another_process_gives_identical_metrics(tmp_path) -> None:
    tiny = {
        "num_envs": 4, "episode_length": 25, "batch_size": 16, "learning_starts": 50,
        "replay_capacity": 1000, "eval_maps": 1, "eval_starts": 2, "eval_steps": 20,
        "eval_every": 100, "checkpoint_every": 100, "threads": 1, "seed": 9,
        "total_steps": 300,
    }  # fmt: skip
    here = train(from_flags(**tiny, out=tmp_path, run_name="here", eval_greedy=False,
                             progress=False))  # fmt: skip
    args = [f"--{k.replace('_', '-')}={v}" for k, v in tiny.items()]
    child = subprocess.run(
        [sys.executable, "-m", "training.train", *args, "--no-eval-greedy", "--no-progress",
         "--out", str(tmp_path), "--run-name", "there"],
        cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, capture_output=True, text=True,
        timeout=120,
    )  # fmt: skip
    assert child.returncode == 0, child.stderr
    assert (tmp_path / "there" / "metrics.csv").read_bytes() == (here / "metrics.csv").read_bytes()
