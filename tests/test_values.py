"""training.values: a network's Q-values beside the discounted returns of its flights."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from tiny_runs import tiny

from swarm_patrol.agents import load_policy
from swarm_patrol.config import EnvConfig
from swarm_patrol.core.maps import random_relevance_map
from swarm_patrol.eval.policies import saved_env_config
from swarm_patrol.eval.rollout import run_episodes, start_states
from swarm_patrol.train import train, validation_map_seeds
from training.values import NEAR_TIE, Values, discounted_returns, fly, main, summary


def test_discounted_returns_by_hand() -> None:
    rewards = np.array([[1.0], [2.0], [3.0]])
    # G_2 = 3, G_1 = 2 + 0.5 * 3 = 3.5, G_0 = 1 + 0.5 * 3.5 = 2.75.
    assert discounted_returns(rewards, 0.5)[:, 0].tolist() == [2.75, 3.5, 3.0]
    assert discounted_returns(rewards, 0.0)[:, 0].tolist() == [1.0, 2.0, 3.0]


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return train(tiny(tmp_path_factory.mktemp("values"), "v", total_steps=200, gamma=0.8))


def test_flights_match_the_suite_and_the_networks_own_values(run: Path) -> None:
    """The rewards are those of the evaluation suite's greedy episodes of the same network
    from the same starts (both over the actions the mask allows), the returns their
    discounted sums, the values and gaps the policy's own Q-values of the start
    observations over the legal actions (over all 12 with action_mask=False)."""
    path = run / "checkpoints" / "latest.pt"
    seeds = validation_map_seeds(2)
    values = fly(path, seeds)
    assert values.gamma == 0.8  # the run's, from the checkpoint
    policy = load_policy(path)
    config = saved_env_config(policy.env_config)
    steps = config.episode_length
    assert values.q.shape == values.returns.shape == (steps, 2, 1)
    maps = [random_relevance_map(config.map_shape, m) for m in seeds]
    starts = [start_states(0, m, 0, config) for m in seeds]
    episodes = run_episodes(config, str(path), maps, starts, [0, 1])
    for e, episode in enumerate(episodes):
        np.testing.assert_allclose(values.rewards[:, e], episode.rewards, rtol=1e-12)
        direct = sum(0.8**t * episode.rewards[t, 0] for t in range(steps))
        assert values.returns[0, e, 0] == pytest.approx(direct, rel=1e-12)
    plain = fly(path, seeds, action_mask=False)
    unmasked = run_episodes(config, str(path), maps, starts, [0, 1], action_mask=False)
    for e, episode in enumerate(unmasked):
        np.testing.assert_allclose(plain.rewards[:, e], episode.rewards, rtol=1e-12)
    for e, (obs, mask) in enumerate(_reset_observations(config, maps, starts)):
        q = np.asarray(policy.q_values({"drone_0": obs})["drone_0"], dtype=np.float64)
        for got, allowed in ((values, q[mask == 1]), (plain, q)):
            best, second = np.sort(allowed)[::-1][:2]
            assert got.q[0, e, 0] == pytest.approx(best, rel=1e-6)
            assert got.gap[0, e, 0] == pytest.approx(best - second, rel=1e-5, abs=1e-7)
    assert values.gap.shape == values.q.shape and (values.gap >= 0).all()
    s = summary(values)
    assert s["q_start"] == pytest.approx(values.q[0].mean())
    assert s["return_first_half"] == pytest.approx(values.returns[: steps // 2].mean())


def test_summary_gaps_by_hand() -> None:
    """Four steps of one drone: the first half is steps 0 and 1."""
    q = np.array([[[2.0]], [[-4.0]], [[1.0]], [[1.0]]])
    gap = np.array([[[0.01]], [[1.0]], [[5.0]], [[5.0]]])
    zeros = np.zeros_like(q)
    s = summary(Values(q=q, returns=zeros, rewards=zeros, gamma=0.9, gap=gap))
    assert s["gap_median"] == pytest.approx((0.01 + 1.0) / 2)
    # gap / |Q|: 0.005 (a near-tie) and 0.25.
    assert s["gap_ratio_median"] == pytest.approx((0.005 + 0.25) / 2)
    assert NEAR_TIE == 0.01 and s["near_ties"] == 0.5
    assert s["q_first_half"] == pytest.approx(-1.0)


def _reset_observations(
    config: EnvConfig, maps: list, starts: list
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Each start's observation and action mask, from a fresh env."""
    from swarm_patrol.env import parallel_env

    out = []
    for relevance, start in zip(maps, starts, strict=True):
        env = parallel_env(config=config)
        obs, infos = env.reset(seed=0, options={"relevance_map": relevance, "states": start})
        out.append((obs["drone_0"], infos["drone_0"]["action_mask"]))
        env.close()
    return out


def test_cli_prints_a_row_per_checkpoint_and_refuses_bad_input(
    run: Path, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    latest = run / "checkpoints" / "latest.pt"
    assert main([str(latest), "--maps", "1", "--gamma", "0.5"]) == 0
    out = capsys.readouterr().out
    assert f"| {latest} | 0.5 |" in out
    assert "near-ties" in out and out.splitlines()[-1].count("|") == 10
    assert main([str(latest), "--maps", "0"]) == 2
    assert "--maps" in capsys.readouterr().err
    assert main([str(tmp_path / "missing.pt"), "--maps", "1"]) == 2
    broken = tmp_path / "broken.pt"
    broken.write_bytes(b"not a checkpoint")
    assert main([str(broken), "--maps", "1"]) == 2
    assert "broken.pt" in capsys.readouterr().err
