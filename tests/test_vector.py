"""BatchedSwarmPatrol and SwarmPatrolVectorEnv: E copies equal E independent envs."""

from __future__ import annotations

import numpy as np
import pytest

import swarm_patrol
from swarm_patrol.gym_env import SwarmPatrolGymEnv
from swarm_patrol.vector import INFO_KEYS, BatchedSwarmPatrol, SwarmPatrolVectorEnv

TOL = 1e-12

CASES = {
    "n1-static": dict(n_drones=1),
    "n3-dynamic-others-nonsquare": dict(
        n_drones=3, mode="dynamic", width=90.0, height=60.0, map_shape=(30, 45),
        observe_others=True,
    ),
    "n4-dynamic-paper-difference-separation": dict(
        n_drones=4, mode="dynamic", temporal_update="paper", reward="difference",
        min_separation=8.0,
    ),
}  # fmt: skip
CASE = pytest.mark.parametrize("kwargs", list(CASES.values()), ids=list(CASES))


def stack(per_agent: dict, agents: list[str]) -> np.ndarray:
    return np.stack([per_agent[a] for a in agents])


def assert_infos_match(batch: dict, infos: list[dict], agents: list[str], where: str) -> None:
    for e, info in enumerate(infos):
        for key in INFO_KEYS:
            if key == "coverage_score":
                assert batch[key][e] == pytest.approx(info[agents[0]][key], abs=TOL), where
                continue
            expected = np.array([info[a][key] for a in agents])
            if key in ("state", "footprint", "blocked", "action_mask"):
                np.testing.assert_array_equal(batch[key][e], expected, err_msg=where)
            else:
                np.testing.assert_allclose(batch[key][e], expected, rtol=0, atol=TOL, err_msg=where)


@CASE
@pytest.mark.parametrize(
    ("backend", "threads"),
    [("numba", 1), ("numba", 2), ("numpy", 1)],
    ids=["numba-1-thread", "numba-2-threads", "numpy"],
)
def test_copies_equal_independent_envs(kwargs: dict, backend: str, threads: int) -> None:
    """Copy e is SwarmPatrolEnv reset with seed + e, over auto-resets (new maps each); with
    2 threads the 3 copies split unevenly."""
    e, cycles = 3, 25
    batch = BatchedSwarmPatrol(e, max_cycles=cycles, backend=backend, threads=threads, **kwargs)
    singles = [
        swarm_patrol.parallel_env(max_cycles=cycles, backend="numpy", **kwargs) for _ in range(e)
    ]
    agents = batch.possible_agents
    obs, infos = batch.reset(seed=40)
    results = [env.reset(seed=40 + i) for i, env in enumerate(singles)]
    assert obs.shape == batch.observation_space.shape and obs.dtype == np.float32
    for i, (o, _) in enumerate(results):
        np.testing.assert_array_equal(obs[i], stack(o, agents))
    assert_infos_match(infos, [r[1] for r in results], agents, "reset")
    rng = np.random.default_rng(0)
    for step in range(2 * cycles + 5):
        actions = rng.integers(0, 12, (e, len(agents)))
        obs, rewards, terms, truncs, infos = batch.step(actions)
        where = f"step {step}"
        assert rewards.shape == terms.shape == truncs.shape == (e, len(agents))
        assert not terms.any()
        singles_infos, ended = [], np.zeros(e, dtype=bool)
        for i, env in enumerate(singles):
            o, r, _, t, info = env.step(dict(zip(agents, actions[i].tolist(), strict=True)))
            np.testing.assert_allclose(rewards[i], stack(r, agents), rtol=0, atol=TOL)
            assert list(truncs[i]) == [t[a] for a in agents], where
            if t[agents[0]]:
                ended[i] = True
                np.testing.assert_array_equal(infos["final_obs"][i], stack(o, agents))
                assert_infos_match(
                    {key: v[i : i + 1] for key, v in infos["final_info"].items()},
                    [info], agents, where,
                )  # fmt: skip
                o, info = env.reset()
            np.testing.assert_array_equal(obs[i], stack(o, agents), err_msg=where)
            singles_infos.append(info)
        assert_infos_match(infos, singles_infos, agents, where)
        assert ("final_obs" in infos) == ended.any(), where
        if ended.any():
            np.testing.assert_array_equal(infos["_final_obs"], ended)
        np.testing.assert_array_equal(
            batch.temporal_masks, np.stack([env.temporal_mask for env in singles])
        )
        np.testing.assert_array_equal(
            batch.relevance_maps, np.stack([env.relevance_map for env in singles])
        )


def test_reset_options_per_copy_and_shared() -> None:
    maps = [np.eye(20) + 0.01, np.ones((20, 20))]
    batch = BatchedSwarmPatrol(2, n_drones=2, map_shape=(20, 20), max_cycles=5)
    batch.reset(seed=0, options={"relevance_map": maps})
    np.testing.assert_allclose(batch.relevance_maps[1], 1 / 400)
    assert batch.relevance_maps[0, 0, 0] > batch.relevance_maps[0, 0, 1]
    batch.reset(seed=0, options={"map_seed": 3})
    np.testing.assert_array_equal(batch.relevance_maps[0], batch.relevance_maps[1])
    batch.reset(seed=0, options={"map_seed": [3, 4]})
    assert not np.array_equal(batch.relevance_maps[0], batch.relevance_maps[1])
    states = batch.drone_states
    batch.reset(seed=9, options={"states": states[::-1]})
    np.testing.assert_array_equal(batch.drone_states, states[::-1])
    with pytest.raises(ValueError, match="one value per env copy"):
        batch.reset(options={"map_seed": [1, 2, 3]})
    # A map family per copy (or one for all): each copy's map is that family's map of
    # its seed, as a single env draws it.
    from swarm_patrol.core.maps import random_relevance_map

    batch.reset(seed=0, options={"map_seed": [3, 3], "map_family": ["roads", "points"]})
    for e, family in enumerate(["roads", "points"]):
        want = random_relevance_map((20, 20), 3, family=family)
        np.testing.assert_array_equal(batch.relevance_maps[e], want)
    batch.reset(seed=0, options={"map_seed": 5, "map_family": "parcels"})
    want = random_relevance_map((20, 20), 5, family="parcels")
    np.testing.assert_array_equal(batch.relevance_maps, np.stack([want, want]))
    # A fixed map serves every copy and every episode.
    fixed = BatchedSwarmPatrol(3, relevance_map=maps[0], max_cycles=2)
    fixed.reset(seed=1)
    for _ in range(3):
        fixed.step(np.zeros((3, 1), dtype=np.int64))
    np.testing.assert_allclose(fixed.relevance_maps, np.stack([maps[0] / maps[0].sum()] * 3))


def test_seeds_and_copy_option() -> None:
    a = BatchedSwarmPatrol(2, max_cycles=10)
    b = BatchedSwarmPatrol(2, max_cycles=10, copy=False)
    obs_a, _ = a.reset(seed=[5, 6])
    obs_b, _ = b.reset(seed=5)
    np.testing.assert_array_equal(obs_a, obs_b)
    actions = np.array([[3], [7]])
    first_a = a.step(actions)[0]
    first_b = b.step(actions)[0]
    np.testing.assert_array_equal(first_a, first_b)
    second_b = b.step(actions)[0]
    assert second_b is first_b, "copy=False reuses one buffer"
    assert a.step(actions)[0] is not first_a
    c = BatchedSwarmPatrol(2, max_cycles=10)
    c.reset(seed=5)
    assert not np.array_equal(c.relevance_maps[0], c.relevance_maps[1])


@pytest.mark.parametrize(
    ("actions", "error", "match"),
    [
        (np.zeros((2, 3), dtype=np.int64), ValueError, "shape"),
        (np.full((2, 2), 12), ValueError, r"\[0, 12\)"),
        (np.full((2, 2), -1), ValueError, r"\[0, 12\)"),
        (np.zeros((2, 2)), TypeError, "integers"),
        (np.zeros((2, 2), dtype=bool), TypeError, "integers"),
    ],
)
def test_bad_actions(actions, error, match) -> None:
    batch = BatchedSwarmPatrol(2, n_drones=2)
    batch.reset(seed=0)
    with pytest.raises(error, match=match):
        batch.step(actions)


def test_errors_before_reset_and_bad_arguments() -> None:
    batch = BatchedSwarmPatrol(2)
    with pytest.raises(RuntimeError, match="reset"):
        batch.step(np.zeros((2, 1), dtype=np.int64))
    with pytest.raises(ValueError, match="num_envs"):
        BatchedSwarmPatrol(0)
    with pytest.raises(TypeError, match="n_dorns"):
        BatchedSwarmPatrol(2, n_dorns=3)


def test_gymnasium_vector_env_equals_single_drone_envs() -> None:
    e = 3
    vec = SwarmPatrolVectorEnv(e, mode="dynamic", max_cycles=6)
    singles = [SwarmPatrolGymEnv(mode="dynamic", max_cycles=6) for _ in range(e)]
    obs, infos = vec.reset(seed=2)
    assert obs.shape == (e, 2, 64, 64) and vec.observation_space.contains(obs)
    assert infos["state"].shape == (e, 6) and infos["_state"].all()
    for i, env in enumerate(singles):
        o, _ = env.reset(seed=2 + i)
        np.testing.assert_array_equal(obs[i], o)
    rng = np.random.default_rng(1)
    for step in range(8):
        actions = rng.integers(0, 12, e)
        obs, rewards, terms, truncs, infos = vec.step(actions)
        assert rewards.shape == terms.shape == truncs.shape == (e,)
        for i, env in enumerate(singles):
            o, r, _, t, info = env.step(int(actions[i]))
            assert rewards[i] == pytest.approx(r, abs=TOL) and truncs[i] == t
            if t:
                assert infos["_final_obs"][i]
                np.testing.assert_array_equal(infos["final_obs"][i], o)
                assert infos["final_info"]["ctor"][i] == pytest.approx(info["ctor"], abs=TOL)
                o, info = env.reset()
            np.testing.assert_array_equal(obs[i], o, err_msg=f"step {step}")
            assert infos["ctor"][i] == pytest.approx(info["ctor"], abs=TOL)
    with pytest.raises(ValueError, match="n_drones"):
        SwarmPatrolVectorEnv(2, n_drones=2)
    vec.close()
