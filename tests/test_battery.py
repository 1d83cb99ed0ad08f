"""Batteries, charging bases and lost drones (swarm_patrol.core.battery, docs/batteries.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pettingzoo.test import parallel_api_test

from swarm_patrol import Battery, EnvConfig, SwarmPatrolEnv
from swarm_patrol.core.kinematics import Action
from swarm_patrol.vector import BatchedSwarmPatrol

BACKENDS = ["numpy", "numba"]
ROTATE, MOVE = Action.ROTATE_LEFT, Action.MOVE_FORWARD
CLIMB, DOWN = Action.MOVE_UP, Action.MOVE_DOWN


def _env(backend: str, n: int = 1, **battery) -> SwarmPatrolEnv:
    settings_ = {"bases": [(50.0, 50.0)], **battery}
    return SwarmPatrolEnv(mode="dynamic", n_drones=n, backend=backend, battery=settings_)


def _state(env: SwarmPatrolEnv, x: float, y: float, z_index: int = 5) -> list[float]:
    lat = env.lattice
    return [x, y, float(lat.z[z_index]), 0.0, float(lat.phi[-1]), float(lat.f[0])]


@pytest.mark.parametrize("backend", BACKENDS)
def test_each_action_costs_its_share_and_a_blocked_one_costs_a_hover(backend) -> None:
    """endurance 8: hovering costs 1/8, a move 1.2/8, a climb 1.5/8 (exact binary fractions
    where hand-checked); MoveDown at the lowest altitude away from a base is blocked."""
    env = _env(backend, endurance_steps=8)
    env.reset(seed=0, options={"states": [_state(env, 10.0, 10.0)]})
    expected = 1.0
    for action, cost in [(ROTATE, 1.0), (MOVE, 1.2), (CLIMB, 1.5), (DOWN, 1.0), (ROTATE, 1.0)]:
        _, _, _, _, infos = env.step({"drone_0": int(action)})
        expected -= cost / 8
        assert infos["drone_0"]["battery"] == pytest.approx(expected, abs=1e-15)
    low = _env(backend, endurance_steps=8)
    low.reset(seed=0, options={"states": [_state(low, 10.0, 10.0, z_index=0)]})
    _, _, _, _, infos = low.step({"drone_0": int(DOWN)})
    assert infos["drone_0"]["blocked"] and infos["drone_0"]["battery"] == 1.0 - 1.0 / 8


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_drone_that_runs_out_away_from_a_base_is_lost_for_good(backend) -> None:
    """endurance 4, hovering: lost on the fourth step, with the penalty; then out of the
    episode (PettingZoo), and the episode ends with its last drone."""
    env = _env(backend, n=2, endurance_steps=4, lost_penalty=3.0)
    plain = SwarmPatrolEnv(mode="dynamic", n_drones=2, backend=backend)
    states = [_state(env, 10.0, 10.0), _state(env, 90.0, 90.0)]
    env.reset(seed=1, options={"states": states, "battery": [1.0, 0.5]})
    plain.reset(seed=1, options={"states": states})
    for t in range(4):
        actions = {a: int(ROTATE) for a in env.agents}
        _, reward, term, trunc, infos = env.step(actions)
        _, reward_plain, *_ = plain.step({a: int(ROTATE) for a in plain.agents})
        if t == 1:  # drone_1 started at half charge: 0.5 - 2/4 = 0
            assert term == {"drone_0": False, "drone_1": True}
            assert infos["drone_1"]["lost"] and infos["drone_1"]["battery"] == 0.0
            assert reward["drone_1"] == pytest.approx(reward_plain["drone_1"] - 3.0)
            assert reward["drone_0"] == pytest.approx(reward_plain["drone_0"])
            assert env.agents == ["drone_0"]
        if t == 3:
            assert term == {"drone_0": True} and env.agents == []
            assert not any(trunc.values())


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_drone_at_a_base_at_the_lowest_altitude_charges_and_observes_nothing(backend) -> None:
    """charge_steps 4: +1/4 a step, capped at 1; no cell observed, the map untouched."""
    env = _env(backend, charge_steps=4, endurance_steps=10)
    obs, infos = env.reset(
        seed=2, options={"states": [_state(env, 52.0, 51.0, z_index=1)], "battery": [0.4]}
    )
    assert not infos["drone_0"]["charging"] and infos["drone_0"]["ctor"] > 0
    obs, _, _, _, infos = env.step({"drone_0": int(DOWN)})  # lands: 2.24 m from the base
    levels = [infos["drone_0"]["battery"]]
    for _ in range(3):
        obs, reward, _, _, infos = env.step({"drone_0": int(ROTATE)})
        levels.append(infos["drone_0"]["battery"])
        assert infos["drone_0"]["charging"] and infos["drone_0"]["observed_relevance"] == 0.0
        assert not obs["drone_0"][1].any()  # its own footprint channel is empty
        assert reward["drone_0"] == 0.0
    assert levels == pytest.approx([0.65, 0.9, 1.0, 1.0])
    assert (env.temporal_mask == 1.0).all()  # nothing observed since the landing step
    obs, _, _, _, infos = env.step({"drone_0": int(CLIMB)})  # takes off: costs 1.5 / 10
    assert not infos["drone_0"]["charging"] and infos["drone_0"]["battery"] == pytest.approx(0.85)
    assert infos["drone_0"]["observed_relevance"] > 0


def test_a_base_radius_sets_where_a_drone_charges() -> None:
    """Within base_radius of a base (default: sqrt(2) step lengths, 4.562 m) at z_min."""
    for radius, x, charging in [(None, 54.56, True), (None, 54.57, False), (5.0, 54.9, True)]:
        env = _env("numpy", base_radius=radius)
        _, infos = env.reset(seed=0, options={"states": [_state(env, x, 50.0, z_index=0)]})
        assert infos["drone_0"]["charging"] is charging, (radius, x)


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_battery_channels_show_the_level_and_the_way_home(backend) -> None:
    """The level, constant; the home plane: the distance from the centre of the cell each
    pixel samples to the nearest base over the diagonal, 1 beyond the area's edge (pixel
    (i, j) samples p + u h + r q, with u = (31.5 - i) m and r = (j - 31.5) m at heading 0:
    h = +x, q = -y; from p = (20, 20) every sample is a cell centre)."""
    env = SwarmPatrolEnv(
        mode="dynamic", backend=backend, observe_camera=True, observe_battery=True,
        battery={"bases": [(80.0, 20.0), (20.0, 60.0)]},
    )  # fmt: skip
    c = env.config.battery_channel
    assert (c, env.config.n_channels) == (5, 7) and c in env.config.constant_channels
    assert c + 1 not in env.config.constant_channels
    obs, _ = env.reset(seed=0, options={"states": [_state(env, 20.0, 20.0)], "battery": [0.75]})
    level, home = obs["drone_0"][c], obs["drone_0"][c + 1]
    assert (level == np.float32(0.75)).all()
    diagonal = math.hypot(100, 100)
    for i, j in [(0, 0), (31, 32), (45, 45), (10, 50), (50, 5)]:
        x, y = 20.0 + (31.5 - i), 20.0 - (j - 31.5)
        nearest = min(math.hypot(x - 80, y - 20), math.hypot(x - 20, y - 60))
        assert home[i, j] == pytest.approx(nearest / diagonal, rel=1e-6), (i, j)
    assert home[63, 0] == 1.0  # samples (-11.5, 51.5): beyond the area's edge
    plain = SwarmPatrolEnv(mode="dynamic", battery={"bases": [(50.0, 50.0)]})
    assert plain.config.n_channels == 2  # the channels come with observe_battery only


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_batched_env_terminates_lost_drones_and_runs_a_copy_on_when_all_are(backend) -> None:
    batch = BatchedSwarmPatrol(
        2, mode="dynamic", n_drones=2, backend=backend,
        battery={"bases": [(50.0, 50.0)], "endurance_steps": 4},
    )  # fmt: skip
    env = _env("numpy", n=2)
    states = np.array([_state(env, 10.0, 10.0), _state(env, 90.0, 90.0)])  # for every copy
    batch.reset(seed=0, options={"states": states, "battery": [[1.0, 0.75], [0.25, 0.25]]})
    rotate = np.full((2, 2), int(ROTATE))
    _, _, term, trunc, infos = batch.step(rotate)
    assert term.tolist() == [[False, False], [True, True]] and not trunc.any()
    assert "_final_obs" not in infos  # copy 1 lost both drones: it runs on, dark
    mask = batch.temporal_masks[1].copy()
    _, reward, term, _, _ = batch.step(rotate)
    assert term[1].all() and (reward[1] == 0).all()
    assert (batch.temporal_masks[1] >= mask).all()  # no drone observes: the map recovers
    obs, reward, term, _, infos = batch.step(np.full((2, 2), int(MOVE)))
    assert term[0].tolist() == [False, True] and reward[0, 1] == pytest.approx(-1.0, abs=0.1)
    assert infos["battery"][0] == pytest.approx([1.0 - 0.25 * 2 - 0.3, 0.0])  # 0.25 < 0.3
    before = batch.drone_states[0, 1].copy()
    obs, reward, term, _, _ = batch.step(np.full((2, 2), int(MOVE)))
    assert (batch.drone_states[0, 1] == before).all()  # a lost drone never moves again
    assert not obs[0, 1].any() and reward[0, 1] == 0.0 and term[0, 1]


def test_a_battery_env_passes_the_pettingzoo_api_test_while_drones_are_lost() -> None:
    env = _env("numba", n=3, endurance_steps=30, start_charge=(0.2, 1.0))
    parallel_api_test(env, num_cycles=200)


@settings(max_examples=12, deadline=None)
@given(
    seed=st.integers(0, 2**16),
    base=st.tuples(st.floats(0, 100), st.floats(0, 100)),
    charge=st.integers(1, 30),
)
def test_battery_invariants_on_both_backends(seed, base, charge) -> None:
    """Random flights that often land: the level stays in [0, 1], a lost drone stays lost
    and where it was, a charging drone observes nothing, and the backends agree exactly."""
    kw = {
        "mode": "dynamic", "n_drones": 3, "max_cycles": 80, "observe_camera": True,
        "observe_battery": True, "observe_zones": True, "random_no_fly": 1,
        "battery": {"bases": [base], "endurance_steps": 25, "charge_steps": charge,
                    "base_radius": 30.0, "start_charge": (0.1, 1.0)},
    }  # fmt: skip
    fast = BatchedSwarmPatrol(2, backend="numba", threads=1, **kw)
    ref = BatchedSwarmPatrol(2, backend="numpy", **kw)
    rng = np.random.default_rng(seed)
    obs, info = fast.reset(seed=seed)
    assert np.array_equal(obs, ref.reset(seed=seed)[0])
    for _ in range(120):
        actions = np.where(rng.random((2, 3)) < 0.4, int(DOWN), rng.integers(12, size=(2, 3)))
        lost_before, states_before = info["lost"], fast.drone_states
        out, out_ref = fast.step(actions), ref.step(actions)
        obs, reward, term, _, info = out
        assert np.array_equal(obs, out_ref[0]) and np.array_equal(term, out_ref[2])
        assert np.allclose(reward, out_ref[1], atol=1e-12)
        for key in ("battery", "charging", "lost", "state"):
            assert np.array_equal(info[key], out_ref[4][key]), key
        kept = ~info.get("_final_obs", np.zeros(2, bool))
        assert ((info["battery"] >= 0) & (info["battery"] <= 1)).all()
        assert (info["lost"][kept] >= lost_before[kept]).all()
        stuck = lost_before & kept[:, None]
        assert (fast.drone_states[stuck] == states_before[stuck]).all()
        assert (info["observed_relevance"][info["charging"]] == 0).all()
        assert not obs[:, :, 1][info["charging"]].any()


def test_bad_battery_settings_are_refused_with_the_setting_named() -> None:
    cases = [
        ({}, "battery.bases is required"),
        ({"bases": []}, "at least one"),
        ({"bases": [(50, 150)]}, r"battery.bases\[0\] .* outside the 100.0 x 100.0 m area"),
        ({"bases": [(50, 50)], "endurance_steps": 0}, "battery.endurance_steps must be >= 1"),
        ({"bases": [(50, 50)], "move_cost": float("nan")}, "battery.move_cost must be a finite"),
        ({"bases": [(50, 50)], "start_charge": (0.8, 0.5)}, "0 < low <= high <= 1"),
        ({"bases": [(50, 50)], "capacity": 3}, "unknown battery setting"),
        ({"bases": [(50, 50, 1)]}, r"battery.bases\[0\] must be an \(x, y\) pair"),
    ]
    for settings_, message in cases:
        with pytest.raises((TypeError, ValueError), match=message):
            EnvConfig(battery=settings_)
    with pytest.raises(ValueError, match="inside a no-fly zone"):
        EnvConfig(battery={"bases": [(50, 50)]}, no_fly=[[(40, 40), (60, 40), (60, 60), (40, 60)]])
    env = _env("numpy", n=2)
    with pytest.raises(ValueError, match=r"options\['battery'\] levels must be in \(0, 1\]"):
        env.reset(options={"battery": [1.0, 0.0]})
    with pytest.raises(ValueError, match=r"options\['battery'\] must hold 2 levels"):
        env.reset(options={"battery": [1.0]})


def test_random_zones_never_cover_a_base() -> None:
    config = EnvConfig(mode="dynamic", random_no_fly=6, battery={"bases": [(50, 50), (10, 10)]})
    env = SwarmPatrolEnv(config=config)
    for seed in range(20):
        env.reset(seed=seed)
        space = env.episode_config.airspace
        assert space.allowed(np.array(config.battery.bases)).all()


def test_without_a_battery_the_env_draws_and_reports_exactly_as_before() -> None:
    """Off by default: no battery keys, no extra draw (the golden tests hold the figures)."""
    env = SwarmPatrolEnv(mode="dynamic")
    _, infos = env.reset(seed=0)
    assert "battery" not in infos["drone_0"] and EnvConfig().battery is None
    assert Battery(bases=[(1, 2)]).to_dict()["bases"] == [[1.0, 2.0]]


def test_the_gymnasium_vector_env_resets_a_copy_whose_drone_is_lost() -> None:
    from swarm_patrol.vector import SwarmPatrolVectorEnv

    env = SwarmPatrolVectorEnv(
        2, mode="dynamic", battery={"bases": [(50.0, 50.0)], "endurance_steps": 4}
    )
    env.reset(seed=0, options={"battery": [[1.0], [0.25]]})
    _, _, term, trunc, infos = env.step(np.full(2, int(ROTATE)))
    assert term.tolist() == [False, True] and not trunc.any()
    assert infos["_final_obs"].tolist() == [False, True]


def test_observe_battery_needs_a_battery() -> None:
    with pytest.raises(ValueError, match="observe_battery needs a battery"):
        EnvConfig(observe_battery=True)
