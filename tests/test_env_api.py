"""PettingZoo and Gymnasium conformance over one table of configurations."""

from __future__ import annotations

import functools
import types
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
)

import swarm_patrol

#: Every test here runs under both backends (tests/conftest.py).
pytestmark = pytest.mark.usefixtures("backend")

#: One row per configuration: N = 1, 3, 8; static and dynamic; square and non-square
#: maps (non-square areas and maps catch axis mix-ups); observe_others and observe_camera
#: on and off.
CONFIGS = {
    "n1-static-square": dict(n_drones=1, mode="static"),
    "n1-dynamic-nonsquare": dict(
        n_drones=1, mode="dynamic", width=120.0, height=80.0, map_shape=(40, 60)
    ),
    "n3-static-nonsquare-others": dict(
        n_drones=3, mode="static", width=90.0, height=60.0, map_shape=(30, 45), observe_others=True
    ),
    "n3-dynamic-square-paper-rule-camera": dict(
        n_drones=3, mode="dynamic", temporal_update="paper", observe_camera=True
    ),
    "n8-dynamic-nonsquare-others": dict(
        n_drones=8,
        mode="dynamic",
        width=100.0,
        height=70.0,
        map_shape=(35, 50),
        observe_others=True,
        observe_base=True,
        observe_camera=True,
    ),
    "n8-static-square-difference": dict(
        n_drones=8, mode="static", map_shape=(50, 50), reward="difference", min_separation=3.0
    ),
}

ROWS = pytest.mark.parametrize("kwargs", list(CONFIGS.values()), ids=list(CONFIGS))


def short(kwargs: dict, **more) -> functools.partial:
    """An env constructor with short episodes, so the checkers finish quickly."""
    return functools.partial(swarm_patrol.parallel_env, **{"max_cycles": 60, **kwargs, **more})


@ROWS
def test_parallel_api(kwargs: dict) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # PettingZoo reports API problems as warnings
        parallel_api_test(short(kwargs)(), num_cycles=100)


@ROWS
def test_parallel_seed(kwargs: dict) -> None:
    parallel_seed_test(short(kwargs), num_cycles=50)


@ROWS
def test_aec_api(kwargs: dict) -> None:
    aec = functools.partial(swarm_patrol.env, **{"max_cycles": 40, **kwargs})
    api_test(aec(), num_cycles=40)


@ROWS
def test_max_cycles(kwargs: dict) -> None:
    module = types.SimpleNamespace(
        parallel_env=functools.partial(swarm_patrol.parallel_env, **kwargs),
        env=functools.partial(swarm_patrol.env, **kwargs),
    )
    max_cycles_test(module)


@ROWS
def test_render(kwargs: dict) -> None:
    render_test(functools.partial(swarm_patrol.env, **{"max_cycles": 60, **kwargs}))


@pytest.mark.parametrize(
    "kwargs",
    [dict(), dict(mode="dynamic", max_cycles=50), dict(width=80.0, map_shape=(50, 40))],
    ids=["static", "dynamic", "nonsquare"],
)
def test_gymnasium_check_env(kwargs: dict) -> None:
    env = gymnasium.make("SwarmPatrol-v0", **kwargs).unwrapped
    check_env(env, skip_render_check=False)


def test_gymnasium_single_drone_only() -> None:
    with pytest.raises(ValueError, match="n_drones"):
        gymnasium.make("SwarmPatrol-v0", n_drones=2)


def test_gymnasium_episode_is_truncated() -> None:
    env = gymnasium.make("SwarmPatrol-v0", max_cycles=7)
    env.reset(seed=1)
    for step in range(7):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        assert not terminated
        assert truncated == (step == 6)


@ROWS
def test_spaces_contain_observations_and_state(kwargs: dict) -> None:
    env = short(kwargs)()
    obs, infos = env.reset(seed=3)
    for _ in range(5):
        for agent, o in obs.items():
            assert env.observation_space(agent).contains(o)
        assert env.state_space.contains(env.state())
        assert set(infos) == set(env.possible_agents)
        obs, *_, infos = env.step({a: env.action_space(a).sample() for a in env.agents})
    assert env.state().shape == (1 + kwargs["n_drones"], *env.config.map_shape)


def test_info_keys() -> None:
    env = swarm_patrol.parallel_env(n_drones=2)
    _, infos = env.reset(seed=0)
    for info in infos.values():
        assert info["state"].shape == (6,)
        assert info["footprint"].shape == (4, 2)
        for key in ("footprint_area", "k", "observed_relevance", "ctor", "coverage_score"):
            assert isinstance(info[key], float)
        assert info["blocked"] is False
        assert info["action_mask"].shape == (12,) and info["action_mask"].dtype == np.int8


def test_read_only_views() -> None:
    env = swarm_patrol.parallel_env(mode="dynamic")
    with pytest.raises(RuntimeError, match="reset"):
        _ = env.relevance_map
    env.reset(seed=0)
    assert env.relevance_map.shape == (100, 100)
    assert np.isclose(env.relevance_map.sum(), 1.0)
    for view in (env.relevance_map, env.temporal_mask):
        with pytest.raises(ValueError, match="read-only"):
            view[0, 0] = 5.0
