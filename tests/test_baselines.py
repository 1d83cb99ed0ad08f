"""Baselines: zig-zag, greedy one-step lookahead and random (paper sec. 4)."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_patrol.baselines import (
    BASELINES,
    GreedyPolicy,
    RandomPolicy,
    ZigZagPolicy,
    make_baseline,
    sweep_camera,
)
from swarm_patrol.config import EnvConfig
from swarm_patrol.core.coverage import footprint_masks
from swarm_patrol.core.kinematics import DroneStates, Lattice
from swarm_patrol.core.maps import random_relevance_map
from swarm_patrol.env import SwarmPatrolEnv
from swarm_patrol.optimal import exact_optimum


def _rollout(env, policy, steps, seed=0, options=None):
    obs, infos = env.reset(seed=seed, options=options)
    if hasattr(policy, "reset"):
        policy.reset(seed)
    history = [infos]
    for _ in range(steps):
        obs, _, _, _, infos = env.step(policy(obs, infos))
        history.append(infos)
        if not env.agents:
            break
    return history


@pytest.mark.parametrize("name", BASELINES)
def test_interface(name: str) -> None:
    env = SwarmPatrolEnv(n_drones=3, mode="dynamic", max_cycles=5)
    policy = make_baseline(name, env, seed=1)
    obs, infos = env.reset(seed=0, options={"map_seed": 1})
    actions = policy(obs, infos)
    assert set(actions) == set(env.agents)
    assert all(isinstance(a, int) and 0 <= a < 12 for a in actions.values())
    env.step(actions)
    with pytest.raises(ValueError, match="unknown baseline"):
        make_baseline("nope", env)


def test_no_baseline_beats_the_exact_optimum() -> None:
    """K = 4 on a square area: every move is along an axis by one lattice step, so every
    state a policy reaches is a lattice state and the optimum bounds its CTOR."""
    options = dict(width=30.0, height=30.0, lattice_size=4, max_cycles=40)
    relevance = random_relevance_map((15, 15), 5)
    optimum = exact_optimum(relevance, 4, width=30.0, height=30.0)
    env = SwarmPatrolEnv(relevance_map=relevance, **options)
    lattice = Lattice.from_config(env.config)
    for name in BASELINES:
        policy = make_baseline(name, env, seed=2)
        for seed in range(4):
            history = _rollout(env, policy, 40, seed=seed)
            states = np.array([h["drone_0"]["state"] for h in history])
            np.testing.assert_allclose(
                np.min(np.abs(states[:, :1] - lattice.x[None]), axis=1), 0, atol=1e-9
            )
            best = max(h["drone_0"]["ctor"] for h in history)
            assert best <= optimum.ctor + 1e-12, name


@pytest.mark.parametrize(
    ("options", "n_drones"),
    [
        (dict(width=40.0, height=40.0, map_shape=(20, 20), lattice_size=16), 1),
        (dict(width=60.0, height=40.0, map_shape=(16, 30), lattice_size=16), 1),
        (dict(width=60.0, height=40.0, map_shape=(16, 30), lattice_size=16), 3),
        (dict(), 1),  # the defaults: 100 x 100 m, K = 32
    ],
)
def test_one_zigzag_sweep_observes_every_cell(options, n_drones) -> None:
    env = SwarmPatrolEnv(n_drones=n_drones, mode="dynamic", max_cycles=2000, **options)
    policy = ZigZagPolicy(env)
    assert policy.camera.k == 1.0
    obs, infos = env.reset(seed=3, options={"map_seed": 0})
    cfg = env.config
    seen = np.zeros(cfg.map_shape, dtype=bool)
    for _ in range(2000):
        obs, _, _, _, infos = env.step(policy(obs, infos))
        for agent in env.possible_agents:
            assert infos[agent]["k"] == 1.0 or agent not in policy.setup_steps
            seen |= footprint_masks(
                infos[agent]["footprint"][None], cfg.width, cfg.height, cfg.map_shape
            )[0]
        if all(policy.sweeps.get(a, 0) >= 1 for a in env.possible_agents):
            break
    else:
        pytest.fail(f"no complete sweep: {policy.sweeps}")
    assert seen.all(), f"{(~seen).sum()} cells never observed"


def test_zigzag_camera_is_inside_the_plateau() -> None:
    config = EnvConfig()
    camera = sweep_camera(config)
    _, a1, a2, _ = config.k_corners
    assert a1 <= camera.area <= a2
    assert camera.phi_index == config.lattice_size - 1  # nadir
    # The widest swath among the (z, f) choices with k = 1.
    for z in range(config.lattice_size):
        for f in range(config.lattice_size):
            other = sweep_camera(config, z_index=z, f_index=f)
            if other.k == 1.0:
                assert other.band[1] - other.band[0] <= camera.band[1] - camera.band[0] + 1e-12


def test_greedy_candidates_are_the_env_rewards() -> None:
    """Greedy's simulated CTOR of each action equals the env's after that action."""
    env = SwarmPatrolEnv(max_cycles=3)
    policy = GreedyPolicy(env, seed=0)
    lattice = Lattice.from_config(env.config)
    rng = np.random.default_rng(4)
    for _ in range(3):
        start = DroneStates.random(1, lattice, rng).as_array(lattice)
        env.reset(seed=0, options={"map_seed": 7, "states": start})
        states = DroneStates.from_array(start, lattice, env.config)
        values = policy.candidate_ctor(states, np.array(env.dynamic_map))[0]
        for action in range(12):
            env.reset(seed=0, options={"map_seed": 7, "states": start})
            _, _, _, _, infos = env.step({"drone_0": action})
            assert infos["drone_0"]["ctor"] == pytest.approx(values[action], abs=1e-12)


def test_greedy_is_seeded() -> None:
    env = SwarmPatrolEnv(max_cycles=30, mode="dynamic")
    runs = []
    for _ in range(2):
        history = _rollout(env, GreedyPolicy(env, seed=9), 30, seed=1, options={"map_seed": 3})
        runs.append(np.array([h["drone_0"]["state"] for h in history]))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_greedy_beats_random_on_average() -> None:
    env = SwarmPatrolEnv(max_cycles=60)
    best = {"greedy": [], "random": []}
    for map_seed in range(4):
        for seed in range(3):
            for name, policy in (
                ("greedy", GreedyPolicy(env, seed)),
                ("random", RandomPolicy(seed)),
            ):
                history = _rollout(env, policy, 60, seed=seed, options={"map_seed": map_seed})
                best[name].append(max(h["drone_0"]["ctor"] for h in history))
    assert np.mean(best["greedy"]) > np.mean(best["random"])


def test_coordinated_greedy_runs() -> None:
    env = SwarmPatrolEnv(n_drones=3, mode="dynamic", max_cycles=10)
    history = _rollout(env, GreedyPolicy(env, 0, coordinate=True), 10, options={"map_seed": 2})
    assert len(history) == 11
