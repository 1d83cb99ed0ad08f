"""Epsilon-greedy choice (eq. 8): the one draw, and the one reading of an action mask,
that training's acting and a policy flown with a little exploration
(:class:`EpsilonGreedy`) share.

A greedy policy is deterministic, so where its observation comes back after a few steps
(a drone that sees nothing worth a move turns left, then right, then left ...) it repeats
those steps to the end of the flight. A small epsilon at flight time breaks such loops;
docs/agents.md gives the measured effect.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from swarm_patrol.checks import check_number

#: Second word of the seed of a flight's exploration generator, ``[seed, EXPLORE_STREAM]``,
#: so that its draws are not those of the env or a baseline seeded with ``seed``.
EXPLORE_STREAM = 0x5EED


def allowed_mask(action_mask: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """``action_mask`` (0/1, ``shape`` = ``(..., A)``) as bool, checked.

    Raises:
        ValueError: If the shape differs or a mask forbids every action.
    """
    mask = np.asarray(action_mask)
    if mask.shape != tuple(shape):
        raise ValueError(f"action_mask has shape {mask.shape}, expected {tuple(shape)}")
    allowed = mask.astype(bool)
    if not allowed.any(axis=-1).all():
        raise ValueError("action_mask forbids every action of some drone")
    return allowed


def explore_rng(seed: int) -> np.random.Generator:
    """The generator of a flight's exploration for reset seed ``seed``."""
    return np.random.default_rng([int(seed), EXPLORE_STREAM])


def random_actions(
    rng: np.random.Generator, lead: tuple[int, ...], n_actions: int, allowed: np.ndarray | None
) -> np.ndarray:
    """Uniform actions of shape ``lead``: over all ``n_actions``, or over those ``allowed``
    (bool ``(*lead, n_actions)``, each row with one True at least) permits."""
    if allowed is None:
        return rng.integers(0, n_actions, size=lead)
    # The k-th allowed action, k uniform in [0, count): one draw per drone.
    k = (rng.random(lead) * allowed.sum(axis=-1)).astype(np.int64)
    return (np.cumsum(allowed, axis=-1) > k[..., None]).argmax(axis=-1)


def epsilon_ladder(epsilon: float, n_copies: int, spread: float) -> np.ndarray:
    """Each of ``n_copies`` env copies' exploration rate, shape ``(n_copies, 1)``:
    ``epsilon ** (1 + spread i / (n_copies - 1))`` for copy i, so copy 0 explores at
    ``epsilon`` and, with ``spread`` 7 and ``epsilon`` 0.05, the last at 0.05^8 (greedy)."""
    position = np.arange(n_copies, dtype=np.float64) / max(n_copies - 1, 1)
    return (epsilon ** (1.0 + spread * position))[:, None]


def epsilon_greedy(
    greedy: np.ndarray,
    epsilon: float | np.ndarray,
    rng: np.random.Generator,
    n_actions: int,
    allowed: np.ndarray | None = None,
) -> np.ndarray:
    """``greedy`` actions with each replaced, with probability ``epsilon``, by a uniform one
    (:func:`random_actions`); ``epsilon`` may be an array that broadcasts to
    ``greedy``'s shape (a rate per env copy). The draws are the same whatever it is."""
    lead = np.shape(greedy)
    explore = rng.random(lead) < epsilon
    return np.where(explore, random_actions(rng, lead, n_actions, allowed), greedy).astype(np.int64)


class EpsilonGreedy:
    """A policy ``policy(observations, infos) -> actions`` that takes, per drone and
    step, a uniform action among those its ``action_mask`` allows with probability
    ``epsilon`` and ``policy``'s otherwise.

    ``reset(seed=s)`` restarts the draws at :func:`explore_rng` ``(s)`` (and resets
    ``policy`` where it has a ``reset``), so a seeded flight is reproducible.

    Args:
        policy: The policy to fly, e.g. :func:`swarm_patrol.agents.load_policy`'s.
        epsilon: In [0, 1].
        n_actions: Size of the action space (twelve).
        seed: Seed of the draws until the first ``reset``.
    """

    def __init__(self, policy: Any, epsilon: float, n_actions: int = 12, seed: int = 0) -> None:
        check_number("epsilon", epsilon, 0.0, 1.0)
        self.policy, self.epsilon, self.n_actions = policy, float(epsilon), int(n_actions)
        self.rng = explore_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        self.rng = explore_rng(0 if seed is None else seed)
        inner = getattr(self.policy, "reset", None)
        if callable(inner):
            inner(seed=seed)

    def __call__(
        self, observations: Mapping[str, Any], infos: Mapping[str, Any] | None = None
    ) -> dict[str, int]:
        chosen = self.policy(observations, infos)
        agents = list(observations)
        greedy = np.array([int(chosen[a]) for a in agents], dtype=np.int64)
        masks = [(infos or {}).get(a, {}).get("action_mask") for a in agents]
        allowed = None
        if all(m is not None for m in masks):
            allowed = allowed_mask(np.asarray(masks), (len(agents), self.n_actions))
        actions = epsilon_greedy(greedy, self.epsilon, self.rng, self.n_actions, allowed)
        return {a: int(actions[i]) for i, a in enumerate(agents)}
