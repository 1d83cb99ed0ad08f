"""Metrics (coverage score, CTOR, idleness) and the seed splits."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_patrol import seeds
from swarm_patrol.config import EnvConfig
from swarm_patrol.core.kinematics import DroneStates, Lattice
from swarm_patrol.env import SwarmPatrolEnv
from swarm_patrol.metrics import (
    IdlenessTracker,
    coverage_score,
    ctor,
    observed_cells,
    weighted_idleness,
    window_mean,
)


def test_coverage_score() -> None:
    relevance = np.array([[1.0, 3.0]])
    assert coverage_score(relevance, relevance) == 1.0
    assert coverage_score(relevance * [[0.1, 1.0]], relevance) == pytest.approx(3.1 / 4)


def test_ctor_matches_the_env() -> None:
    env = SwarmPatrolEnv(width=60.0, height=40.0, map_shape=(20, 30))
    lattice = Lattice.from_config(env.config)
    states = DroneStates.random(5, lattice, np.random.default_rng(0)).as_array(lattice)
    for state in states:
        _, infos = env.reset(seed=0, options={"map_seed": 3, "states": state[None]})
        value = ctor(state, env.relevance_map, env.config)[0]
        assert value == pytest.approx(infos["drone_0"]["ctor"], abs=1e-15)


def test_idleness_by_hand() -> None:
    relevance = np.array([[1.0, 0.0, 3.0]])
    tracker = IdlenessTracker(relevance)
    assert tracker.weighted_mean() == 0.0 and tracker.worst() == 0
    tracker.update(np.array([[True, False, False]]))
    tracker.update(np.array([[False, False, False]]))
    # Cell 0 seen at step 1 (idle 1), cell 2 never (idle 2); cell 1 has no relevance.
    np.testing.assert_array_equal(tracker.idleness, [[1, 2, 2]])
    assert tracker.weighted_mean() == pytest.approx((1 * 1 + 3 * 2) / 4)
    assert tracker.worst() == 2
    tracker.update(np.array([[False, False, True]]))
    assert tracker.worst() == 2  # cell 0, idle since step 1
    assert weighted_idleness(tracker.idleness, relevance) == pytest.approx((2 + 0) / 4)
    with pytest.raises(ValueError):
        IdlenessTracker(relevance, min_relevance=1.5)


def test_worst_ignores_irrelevant_cells() -> None:
    tracker = IdlenessTracker(np.array([[1.0, 0.001]]), min_relevance=0.01)
    tracker.update(np.array([[True, False]]))
    assert tracker.worst() == 0


def test_observed_cells_respects_k() -> None:
    config = EnvConfig(width=20.0, height=20.0, map_shape=(20, 20))
    small = np.array([[[5.0, 5.0], [6.0, 5.0], [6.0, 6.0], [5.0, 6.0]]])  # 1 m^2: k = 0
    big = np.array([[[2.0, 2.0], [12.0, 2.0], [12.0, 12.0], [2.0, 12.0]]])  # 100 m^2: k = 1
    assert not observed_cells(small, config, config.map_shape).any()
    assert observed_cells(small, config, config.map_shape, min_k=None).sum() == 1
    both = observed_cells(np.concatenate([small, big]), config, config.map_shape)
    assert both.sum() == 100


def test_window_mean() -> None:
    assert window_mean(np.arange(10.0), 5) == 7.0
    with pytest.raises(ValueError):
        window_mean(np.arange(3.0), 3)


def test_seed_splits_are_disjoint_and_fixed() -> None:
    seeds.check_disjoint()
    assert seeds.split_of(0) == "train"
    assert seeds.split_of(1_000_000) == "validation"
    assert seeds.split_of(2_000_999) == "test"
    with pytest.raises(ValueError):
        seeds.split_of(5_000_000)
    assert seeds.map_seeds("test", 3) == [2_000_000, 2_000_001, 2_000_002]
    with pytest.raises(ValueError):
        seeds.map_seeds("test", 0)
    with pytest.raises(ValueError, match="overlap"):
        seeds.check_disjoint({"a": range(0, 10), "b": range(5, 20)})
    drawn = seeds.training_map_seeds(np.random.default_rng(0), 100)
    assert all(seeds.split_of(int(s)) == "train" for s in drawn)
