"""Flight-time exploration: epsilon-greedy draws (eq. 8) shared by training and flights."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm_patrol.agents.exploration import EpsilonGreedy, epsilon_greedy, explore_rng


def test_epsilon_zero_is_greedy_and_the_draws_do_not_depend_on_epsilon() -> None:
    greedy = np.arange(24).reshape(4, 6) % 12
    rng_a, rng_b = explore_rng(5), explore_rng(5)
    assert np.array_equal(epsilon_greedy(greedy, 0.0, rng_a, 12), greedy)
    epsilon_greedy(greedy, 0.7, rng_b, 12)
    assert rng_a.random() == rng_b.random()


def test_random_actions_are_uniform_over_the_allowed_ones() -> None:
    n = 60_000
    allowed = np.zeros((n, 12), dtype=bool)
    allowed[:, [1, 4, 5, 11]] = True
    allowed[::2, 0] = True  # every other drone may also take action 0
    actions = epsilon_greedy(np.full(n, 7), 1.0, explore_rng(0), 12, allowed)
    assert allowed[np.arange(n), actions].all()
    counts = np.bincount(actions, minlength=12)
    # Half the drones choose among 5 actions, half among 4.
    expected = {0: n / 2 / 5, 1: n / 2 / 5 + n / 2 / 4}
    for action, want in ((0, expected[0]), *((a, expected[1]) for a in (1, 4, 5, 11))):
        assert abs(counts[action] - want) < 5 * math.sqrt(want), (action, counts[action], want)


def test_about_epsilon_of_the_actions_are_replaced() -> None:
    n, epsilon = 50_000, 0.2
    actions = epsilon_greedy(np.full(n, 3), epsilon, explore_rng(1), 12)
    # A replaced action is 3 again with probability 1/12.
    changed = np.mean(actions != 3)
    want = epsilon * 11 / 12
    assert abs(changed - want) < 5 * math.sqrt(want * (1 - want) / n)


class _Always:
    """A policy that always asks for ``action``."""

    def __init__(self, action: int) -> None:
        self.action, self.resets = action, []

    def __call__(self, observations, infos=None):
        return {a: self.action for a in observations}

    def reset(self, seed=None):
        self.resets.append(seed)


def test_a_flight_is_seeded_stays_in_its_mask_and_resets_its_policy() -> None:
    agents = ["drone_0", "drone_1"]
    mask = np.zeros(12, dtype=np.int8)
    mask[[2, 9]] = 1
    infos = {a: {"action_mask": mask} for a in agents}
    obs = {a: np.zeros(1) for a in agents}
    inner = _Always(2)
    policy = EpsilonGreedy(inner, 0.5)

    def flight(seed: int) -> list[dict]:
        policy.reset(seed=seed)
        return [policy(obs, infos) for _ in range(200)]

    first, again, other = flight(4), flight(4), flight(5)
    assert first == again != other
    taken = np.array([[step[a] for a in agents] for step in first])
    assert set(np.unique(taken)) == {2, 9}
    assert abs(np.mean(taken == 9) - 0.25) < 0.08  # half explore, half of those pick 9
    assert inner.resets == [4, 4, 5]
    # Without a mask, any of the twelve actions.
    policy.reset(seed=0)
    free = {policy(obs)["drone_0"] for _ in range(400)}
    assert free == set(range(12))


@pytest.mark.parametrize("epsilon", [-0.1, 1.01, float("nan")])
def test_an_epsilon_outside_zero_one_is_refused(epsilon: float) -> None:
    with pytest.raises(ValueError, match="epsilon must be a number in"):
        EpsilonGreedy(_Always(0), epsilon)


def test_a_mask_that_forbids_every_action_is_refused() -> None:
    infos = {"drone_0": {"action_mask": np.zeros(12, dtype=np.int8)}}
    with pytest.raises(ValueError, match="forbids every action"):
        EpsilonGreedy(_Always(0), 0.5)({"drone_0": np.zeros(1)}, infos)
