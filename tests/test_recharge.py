"""The baselines' return rule (swarm_patrol.recharge) and batteries in the suites."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_patrol import EnvConfig, SwarmPatrolEnv
from swarm_patrol.agents import DDQNConfig, MultiDroneDDQN, save_checkpoint
from swarm_patrol.baselines import GreedyPolicy, make_baseline
from swarm_patrol.eval.args import SwarmArgs
from swarm_patrol.eval.policies import make_policy
from swarm_patrol.eval.rollout import run_episode, run_episodes, start_states
from swarm_patrol.eval.swarm import run_swarm
from swarm_patrol.recharge import ReturnRule, ReturnToBase

BATTERY = {"bases": [(50.0, 0.0)]}


def _states(env: SwarmPatrolEnv, rng: np.random.Generator) -> list[list[float]]:
    lat = env.lattice
    return [
        [float(rng.uniform(0, 100)), float(rng.uniform(0, 100)), float(lat.z[rng.integers(32)]),
         float(lat.psi[rng.integers(32)]), float(lat.phi[rng.integers(32)]), float(lat.f[0])]
        for _ in range(env.config.n_drones)
    ]  # fmt: skip


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("base", [(50.0, 0.0), (0.0, 0.0), (100.0, 100.0), (37.0, 61.0)])
def test_the_way_home_costs_no_more_than_its_estimate(seed, base) -> None:
    """From random states, flying homeward lands at the base, charging, having spent at
    most way_home's estimate (the truth: the levels the env reports), also to a base on
    the edge or in a corner, where the moves beyond it are blocked."""
    env = SwarmPatrolEnv(mode="dynamic", n_drones=3, battery={"bases": [base]})
    rule = ReturnToBase(GreedyPolicy(env), env)
    start = _states(env, np.random.default_rng(seed))
    _, infos = env.reset(seed=seed, options={"states": start})
    estimates = {a: rule.way_home(infos[a]) for a in env.agents}
    for _ in range(200):
        actions = {a: rule.homeward(infos[a]) for a in env.agents}
        _, _, _, _, infos = env.step(actions)
        if all(infos[a]["charging"] for a in env.agents):
            break
    for agent in env.agents:
        assert infos[agent]["charging"], agent
        spent = 1.0 - infos[agent]["battery"] + 1.0 / 900  # the landing step charged
        assert spent <= estimates[agent] + 1e-12, (agent, spent, estimates[agent])


@pytest.mark.parametrize("name", ["greedy", "zigzag"])
def test_baselines_with_a_battery_come_home_and_lose_no_drone(name) -> None:
    """Three battery cycles of four drones: every drone charges, none is lost."""
    config = EnvConfig(mode="dynamic", n_drones=4, max_cycles=3200, battery=BATTERY)
    maps = [np.random.default_rng(0).random((100, 100))]
    episode = run_episodes(config, name, maps, [start_states(0, 0, 0, config)], [0])[0]
    assert not episode.lost.any()
    charged = episode.charging.any(axis=0)
    assert charged.all(), charged
    assert episode.battery.min() > 0.0
    assert 0.3 < episode.on_station[100:].mean() < 0.5  # about 600 of every 1,500 steps
    # The relay: drones 1, 2 and 3 end their first flights after a quarter, a half and
    # three quarters of a charge, drone 0 when its way home calls it back.
    first_charge = episode.charging.argmax(axis=0)
    assert list(np.argsort(first_charge)) == [1, 2, 3, 0], first_charge


LATTICE = SwarmPatrolEnv(mode="dynamic").lattice
#: A drone at (50, 60), 20 lattice steps up, at heading 0.
STATE = [50.0, 60.0, LATTICE.z[20], LATTICE.psi[0], LATTICE.phi[0], LATTICE.f[0]]


def _infos(level, charging=(False,) * 4, lost=(False,) * 4) -> dict[str, np.ndarray]:
    """Batched infos of four drones at STATE."""
    return {
        "state": np.tile(STATE, (1, 4, 1)),
        "battery": np.array([level], float),
        "charging": np.array([charging]),
        "lost": np.array([lost]),
    }


def test_the_return_rule_by_hand() -> None:
    """Four drones 60 m from the base (50, 0): the way home is ceil(60 / delta) moves at
    1.2 and 20 steps down at 1, over 600 (0.072 + 0.033 at the defaults)."""
    env = SwarmPatrolEnv(mode="dynamic", n_drones=4, battery=BATTERY)
    rule = ReturnRule(env.config, env.lattice)
    way = (np.ceil(60.0 / env.lattice.delta) * 1.2 + 20) / 600  # the moves, 20 steps down
    assert rule.update(_infos([1.0, 1.0, 1.0, 1.0])).tolist() == [[False] * 4]
    # The relay's levels: 1 - i / 4 for drone i > 0 (the start was full).
    assert rule.update(_infos([0.9, 0.75, 0.51, 0.26])).tolist() == [[False, True, False, False]]
    assert rule.update(_infos([0.9, 0.7, 0.5, 0.26])).tolist() == [[False, True, True, False]]
    # Drone 1 charges full and flies again; its first flight is over, so 0.7 is no call.
    rule.update(_infos([0.9, 1.0, 0.5, 0.26], charging=(False, True, True, False)))
    low = way + 0.03
    got = rule.update(_infos([low + 1e-3, 0.7, 0.5, 0.26], charging=(False,) * 4))
    assert got.tolist() == [[False, False, True, False]]
    # The way home plus the margin calls every drone back, a lost one never.
    got = rule.update(_infos([low, 0.7, 0.5, 0.26], lost=(False, False, False, True)))
    assert got.tolist() == [[True, False, True, False]]
    rule.reset()
    assert rule.update(_infos([0.5, 0.5, 0.5, 0.5])).tolist() == [[False] * 4]
    assert rule.update(_infos([0.5, 0.25, 0.0, 0.0])).tolist() == [[False, True, True, True]]


def test_a_checkpoint_policy_comes_home_like_the_baselines(tmp_path) -> None:
    """With a battery, the suites fly a checkpoint policy with the return rule, in one env
    (make_policy wraps it) and in the batched env (for every copy at once) alike."""
    config = EnvConfig(
        mode="dynamic", n_drones=2, max_cycles=400,
        battery={"bases": [(50.0, 0.0)], "start_charge": (0.4, 0.4)},
    )  # fmt: skip
    learner = MultiDroneDDQN(2, 2, DDQNConfig(), seed=3)
    spec = str(save_checkpoint(tmp_path / "p.pt", learner, env_config=config.to_dict()))
    maps = [np.random.default_rng(s).random((100, 100)) for s in (1, 2)]
    starts = [start_states(0, s, 0, config) for s in (1, 2)]
    batched = run_episodes(config, spec, maps, starts, [0, 1])
    env = SwarmPatrolEnv(config=config)
    policy = make_policy(spec, env, 0, 2)
    assert isinstance(policy, ReturnToBase)
    for e, got in enumerate(batched):
        want = run_episode(env, policy, maps[e], starts[e], seed=e)
        for field in ("states", "actions", "battery", "charging"):
            assert np.array_equal(getattr(got, field), getattr(want, field)), (e, field)
        assert not got.lost.any() and got.charging.any(axis=0).all()


def test_make_baseline_adds_the_return_rule_only_with_a_battery() -> None:
    plain = SwarmPatrolEnv(mode="dynamic")
    powered = SwarmPatrolEnv(mode="dynamic", battery=BATTERY)
    assert isinstance(make_baseline("greedy", plain), GreedyPolicy)
    zigzag = make_baseline("zigzag", powered)
    assert isinstance(zigzag, ReturnToBase) and zigzag.sweeps == {}
    assert not isinstance(make_baseline("random", powered), ReturnToBase)
    with pytest.raises(ValueError, match="needs an env with a battery"):
        ReturnToBase(GreedyPolicy(plain), plain)


def test_one_env_and_the_batched_env_record_the_same_battery_episode() -> None:
    config = EnvConfig(mode="dynamic", n_drones=2, max_cycles=700, battery=BATTERY)
    relevance = np.random.default_rng(1).random((100, 100))
    start = start_states(0, 3, 0, config)
    env = SwarmPatrolEnv(config=config.replace(backend="numpy"))
    one = run_episode(env, make_baseline("greedy", env, seed=0), relevance, start, seed=0)
    batch = run_episodes(config, "greedy", [relevance], [start], [0])[0]
    assert np.array_equal(one.battery, batch.battery)
    assert np.array_equal(one.charging, batch.charging) and np.array_equal(one.states, batch.states)


def test_the_swarm_suite_reports_the_batteries(tmp_path) -> None:
    out = tmp_path / "swarm"
    args = SwarmArgs(
        policy="greedy", quick=True, battery=True, steps=700, n_drones=(2,),
        compare=("zigzag",), out=out,
    )  # fmt: skip
    run_swarm(args)
    report = (out / "report.md").read_text()
    assert "## Batteries" in report and "batteries.png" in report
    assert (out / "batteries.png").stat().st_size > 0
    header = (out / "episodes.csv").read_text().splitlines()[0].split(",")
    assert {"lost", "on_station", "none_on_station"} <= set(header)
    assert "battery" in (out / "report.md").read_text()
    plain = SwarmArgs(policy="greedy", quick=True, n_drones=(1,), compare=(), out=tmp_path / "p")
    run_swarm(plain)
    assert "## Batteries" not in (tmp_path / "p" / "report.md").read_text()
    assert "lost" not in (tmp_path / "p" / "episodes.csv").read_text().splitlines()[0]
