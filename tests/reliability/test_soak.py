"""Soak test (slow): 10^6 agent-steps, N = 8 drones, dynamic mode, random actions.

Every step: observations, rewards and infos finite; observations in [0, 1]; CTOR and k in
[0, 1]; coverage score in (0, 1]; states inside their ranges; the temporal mask in
[floor, 1]; drones at least ``min_separation`` apart. Resident memory may grow by less
than 50 MB after the first episode. About a minute on one core.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from swarm_patrol.env import SwarmPatrolEnv

N_DRONES = 8
AGENT_STEPS = 1_000_000
MAX_GROWTH_MB = 50.0


def resident_mb() -> float:
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    pytest.skip("no /proc/self/status on this platform")


@pytest.mark.slow
def test_one_million_agent_steps_hold_every_invariant() -> None:
    env = SwarmPatrolEnv(n_drones=N_DRONES, mode="dynamic", min_separation=1.0, observe_others=True)
    c = env.config
    low = np.array([0.0, 0.0, c.z_min, 0.0, c.phi_min, c.f_min]) - 1e-9
    high = np.array([c.width, c.height, c.z_max, 2 * math.pi, math.pi / 2, c.f_max]) + 1e-9
    rng = np.random.default_rng(0)
    episode, steps, baseline = 0, 0, None
    started = time.perf_counter()
    obs, _ = env.reset(seed=episode)
    while steps < AGENT_STEPS:
        actions = dict(zip(env.agents, rng.integers(0, 12, N_DRONES).tolist(), strict=True))
        obs, rewards, _, truncations, infos = env.step(actions)
        steps += N_DRONES
        stacked = np.stack(list(obs.values()))
        assert np.isfinite(stacked).all() and stacked.min() >= 0.0 and stacked.max() <= 1.0
        assert all(math.isfinite(r) for r in rewards.values())
        for info in infos.values():
            assert 0.0 <= info["ctor"] <= 1.0 and 0.0 <= info["k"] <= 1.0
            assert 0.0 < info["coverage_score"] <= 1.0 + 1e-12
            assert np.isfinite(info["footprint"]).all()
        states = env.drone_states
        assert ((states >= low) & (states <= high)).all(), states
        mask = env.temporal_mask
        assert mask.min() >= c.mask_floor - 1e-12 and mask.max() <= 1.0
        xyz = states[:, :3]
        gaps = np.linalg.norm(xyz[:, None] - xyz[None], axis=-1) + np.eye(N_DRONES) * 1e9
        assert gaps.min() >= c.min_separation - 1e-9
        if all(truncations.values()):
            if baseline is None:
                baseline = resident_mb()  # after the first episode: caches are warm
            episode += 1
            obs, _ = env.reset(seed=episode)
    growth = resident_mb() - baseline
    elapsed = time.perf_counter() - started
    print(f"soak: {steps} agent-steps, {episode} episodes, {elapsed:.0f} s, RSS +{growth:.1f} MB")
    assert growth < MAX_GROWTH_MB, f"resident memory grew by {growth:.1f} MB"
