"""Bad actions passed to ``step``: wrong type, out of range, missing or extra agents.

Cases (13): not a dict (list, int, None), a float, a string, None, a 2-element array as
one action, -1, 12 (= N_ACTIONS), a huge int, a missing agent, an extra unknown agent,
an empty dict; and step before reset.
"""

from __future__ import annotations

import numpy as np
import pytest

from swarm_patrol.env import SwarmPatrolEnv


@pytest.fixture(params=["numpy", "numba"])
def env(request: pytest.FixtureRequest) -> SwarmPatrolEnv:
    env = SwarmPatrolEnv(backend=request.param, n_drones=2, map_shape=(12, 10))
    env.reset(seed=0)
    return env


@pytest.mark.parametrize(
    ("actions", "error", "words"),
    [
        ([0, 1], TypeError, ("dict", "list")),
        (3, TypeError, ("dict", "int")),
        (None, TypeError, ("dict",)),
        ({"drone_0": 1.5, "drone_1": 0}, TypeError, ("drone_0", "int")),
        ({"drone_0": "up", "drone_1": 0}, TypeError, ("drone_0", "int")),
        ({"drone_0": None, "drone_1": 0}, TypeError, ("drone_0",)),
        ({"drone_0": np.array([1, 2]), "drone_1": 0}, TypeError, ("drone_0",)),
        ({"drone_0": -1, "drone_1": 0}, ValueError, ("drone_0", "[0, 12)")),
        ({"drone_0": 0, "drone_1": 12}, ValueError, ("drone_1", "[0, 12)")),
        ({"drone_0": 0, "drone_1": 2**40}, ValueError, ("drone_1",)),
        ({"drone_0": 0}, ValueError, ("drone_1", "one entry per live agent")),
        ({"drone_0": 0, "drone_1": 0, "drone_7": 0}, ValueError, ("drone_7",)),
        ({}, ValueError, ("one entry per live agent",)),
    ],
    ids=lambda v: str(v)[:30],
)
def test_bad_actions(env, actions, error, words, assert_clear) -> None:
    before = env.drone_states.copy()
    with pytest.raises(error) as excinfo:
        env.step(actions)
    assert_clear(excinfo, *words)
    # A refused step changes nothing: the next good step still works.
    np.testing.assert_array_equal(env.drone_states, before)
    env.step({"drone_0": 0, "drone_1": np.int64(1)})


def test_step_before_reset(assert_clear) -> None:
    env = SwarmPatrolEnv(backend="numpy")
    with pytest.raises(RuntimeError) as excinfo:
        env.step({"drone_0": 0})
    assert_clear(excinfo, "reset")
