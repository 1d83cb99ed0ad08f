"""Random no-fly zones per episode (``random_no_fly``, ``options["no_fly"]``): drawn from
the episode's generator, every copy of a batch its own, both backends alike, no drone
ever inside one, and the suites' zones a function of each map's seed."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import Point, Polygon

from swarm_patrol import EnvConfig, SwarmPatrolEnv, episodes
from swarm_patrol.baselines import make_baseline
from swarm_patrol.core.kinematics import BLOCKED_BY
from swarm_patrol.episodes import draw_zones, map_zones
from swarm_patrol.eval.rollout import run_episodes, start_states
from swarm_patrol.vector import BatchedSwarmPatrol

FIXED = ((40.0, 40.0), (60.0, 40.0), (60.0, 60.0), (40.0, 60.0))
SMALL = {"lattice_size": 12, "obs_size": 16, "mode": "dynamic"}


def _strictly_inside(zone: tuple, xy: np.ndarray) -> bool:
    """Inside and clear of the edge (where the tie rule decides), by shapely."""
    shape, point = Polygon(zone), Point(xy)
    return shape.contains(point) and shape.exterior.distance(point) > 1e-6


def test_draws_are_seeded_rectangles_of_the_documented_size() -> None:
    config = EnvConfig(width=120.0, height=80.0, random_no_fly=4)
    first = draw_zones(config, np.random.default_rng(7))
    assert first == draw_zones(config, np.random.default_rng(7))
    assert first != draw_zones(config, np.random.default_rng(8))
    assert len(first) == 4
    for zone in first:
        shape = Polygon(zone)
        sides = [Point(zone[i]).distance(Point(zone[i - 1])) for i in range(4)]
        assert shape.is_valid and len(zone) == 4
        assert shape.area == pytest.approx(sides[0] * sides[1])  # a rectangle
        for side in sides:  # 10% to 20% of the smaller side, 80 m
            assert 8.0 - 1e-9 <= side <= 16.0 + 1e-9


def test_map_zones_depend_on_the_map_seed_alone() -> None:
    config = EnvConfig(random_no_fly=2)
    assert map_zones(config, 5) == map_zones(config.replace(n_drones=3), 5)
    assert map_zones(config, 5) != map_zones(config, 6)
    assert map_zones(EnvConfig(), 5) == ()


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_each_reset_draws_new_zones_beside_the_fixed_ones(backend) -> None:
    env = SwarmPatrolEnv(no_fly=[FIXED], random_no_fly=3, backend=backend, **SMALL)
    assert env.episode_config == env.config  # before any reset
    env.reset(seed=3)
    first = env.episode_config
    assert first.no_fly[0] == FIXED and len(first.no_fly) == 4
    assert first.random_no_fly == 0 and env.config.random_no_fly == 3
    assert env.config.no_fly == (FIXED,)
    env.reset()
    assert env.episode_config.no_fly[1:] != first.no_fly[1:]
    env.reset(seed=3)
    assert env.episode_config == first  # the same seed, the same zones


def test_given_zones_replace_the_draw_and_bad_ones_are_named() -> None:
    env = SwarmPatrolEnv(random_no_fly=3, **SMALL)
    zone = ((10.0, 10.0), (20.0, 10.0), (20.0, 20.0))
    env.reset(seed=0, options={"no_fly": [zone]})
    assert env.episode_config.no_fly == (zone,)
    env.reset(seed=0, options={"no_fly": []})
    assert env.episode_config.no_fly == () and env.episode_config.airspace is None
    bow_tie = ((0.0, 0.0), (10.0, 10.0), (10.0, 0.0), (0.0, 10.0))
    with pytest.raises(ValueError, match=r"options\['no_fly'\]\[1\] is not a simple polygon"):
        env.reset(options={"no_fly": [zone, bow_tie]})
    everything = ((-1.0, -1.0), (101.0, -1.0), (101.0, 101.0), (-1.0, 101.0))
    with pytest.raises(ValueError, match="leave no start"):
        env.reset(options={"no_fly": [everything]})
    with pytest.raises(ValueError, match="random_no_fly must be >= 0"):
        EnvConfig(random_no_fly=-1)


def test_zones_that_always_leave_no_start_are_refused_with_advice(monkeypatch) -> None:
    everything = ((-1.0, -1.0), (101.0, -1.0), (101.0, 101.0), (-1.0, 101.0))
    draws = []
    monkeypatch.setattr(episodes, "random_zones", lambda *args: draws.append(args) or (everything,))
    with pytest.raises(ValueError, match="random_no_fly=1 zones left no start in 100 draws"):
        SwarmPatrolEnv(random_no_fly=1, **SMALL).reset(seed=0)
    assert len(draws) == episodes.ZONE_ATTEMPTS


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 10_000), backend=st.sampled_from(["numpy", "numba"]))
def test_no_drone_ever_enters_its_episode_zones(seed, backend) -> None:
    env = SwarmPatrolEnv(n_drones=3, random_no_fly=6, max_cycles=40, backend=backend, **SMALL)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    for _ in range(120):  # three episodes, each with its own zones
        zones = env.episode_config.no_fly
        _, _, _, trunc, _ = env.step({a: int(rng.integers(4)) for a in env.agents})
        for xy in env.drone_states[:, :2]:
            assert not any(_strictly_inside(z, xy) for z in zones), xy
        if all(trunc.values()):
            env.reset()


def test_the_zones_channel_shows_the_episode_zones() -> None:
    drawn = SwarmPatrolEnv(random_no_fly=4, observe_zones=True, backend="numpy", **SMALL)
    obs, infos = drawn.reset(seed=11)
    zones = drawn.episode_config.no_fly
    start = np.stack([infos[a]["state"] for a in drawn.possible_agents])
    fixed = SwarmPatrolEnv(no_fly=zones, observe_zones=True, backend="numpy", **SMALL)
    same = {"states": start, "relevance_map": drawn.relevance_map}
    expected, _ = fixed.reset(seed=0, options=same)
    channel = drawn.config.zones_channel
    np.testing.assert_array_equal(obs["drone_0"][channel], expected["drone_0"][channel])


def test_every_copy_draws_its_own_zones_and_both_backends_agree() -> None:
    options = {"n_drones": 2, "random_no_fly": 3, "observe_zones": True, "max_cycles": 15}
    fast = BatchedSwarmPatrol(3, **SMALL, **options)
    slow = BatchedSwarmPatrol(3, backend="numpy", **SMALL, **options)
    obs_fast, _ = fast.reset(seed=4)
    obs_slow, _ = slow.reset(seed=4)
    zones = [c.no_fly for c in fast.episode_configs]
    assert len(set(zones)) == 3 and zones == [c.no_fly for c in slow.episode_configs]
    np.testing.assert_array_equal(obs_fast, obs_slow)
    rng = np.random.default_rng(0)
    for _ in range(40):  # two auto-resets: new zones, drawn alike
        actions = rng.integers(0, 12, (3, 2))
        obs_fast, _, _, _, info_fast = fast.step(actions)
        obs_slow, _, _, _, info_slow = slow.step(actions)
        np.testing.assert_array_equal(obs_fast, obs_slow)
        np.testing.assert_array_equal(info_fast["action_mask"], info_slow["action_mask"])
        np.testing.assert_array_equal(info_fast["state"], info_slow["state"])
    assert [c.no_fly for c in fast.episode_configs] == [c.no_fly for c in slow.episode_configs]
    assert [c.no_fly for c in fast.episode_configs] != zones


def test_a_batch_takes_one_list_of_zones_per_copy() -> None:
    batch = BatchedSwarmPatrol(2, **SMALL)
    batch.reset(seed=0, options={"no_fly": [[FIXED], []]})
    assert [c.no_fly for c in batch.episode_configs] == [(FIXED,), ()]
    with pytest.raises(ValueError, match=r"one list of polygons per env copy \(2\)"):
        batch.reset(options={"no_fly": [[FIXED]]})


def test_rollouts_need_the_zones_and_start_outside_them() -> None:
    config = EnvConfig(random_no_fly=8, max_cycles=30, **SMALL)
    seeds = [2_000_000, 2_000_001]
    maps = [np.full(config.map_shape, 1.0 / np.prod(config.map_shape))] * 2
    starts = [start_states(0, s, 0, config) for s in seeds]
    for seed, start in zip(seeds, starts, strict=True):
        assert not any(_strictly_inside(z, start[0, :2]) for z in map_zones(config, seed))
    with pytest.raises(ValueError, match="needs each episode's zones"):
        run_episodes(config, "greedy", maps, starts, [0, 1])
    zones = [map_zones(config, s) for s in seeds]
    episodes = run_episodes(config, "zigzag", maps, starts, [0, 1], zones=zones)
    for episode, own in zip(episodes, zones, strict=True):
        for xy in episode.states[:, 0, :2]:
            assert not any(_strictly_inside(z, xy) for z in own)


@pytest.mark.parametrize("name", ["zigzag", "greedy"])
def test_the_baselines_plan_around_each_episode_zones(name) -> None:
    """Neither baseline enters the episode's zones; zig-zag's route is never blocked."""
    env = SwarmPatrolEnv(n_drones=2, random_no_fly=4, max_cycles=150, **SMALL)
    policy = make_baseline(name, env, seed=0)
    no_fly = BLOCKED_BY.index("no_fly")
    for seed in (1, 2):
        obs, infos = env.reset(seed=seed)
        policy.reset(seed=seed)
        zones = env.episode_config.no_fly
        for _ in range(150):
            obs, _, _, _, infos = env.step(policy(obs, infos))
            for xy in env.drone_states[:, :2]:
                assert not any(_strictly_inside(z, xy) for z in zones), (name, xy)
            if name == "zigzag":
                assert all(info.get("blocked_by", 0) != no_fly for info in infos.values())
