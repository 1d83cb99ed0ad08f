"""Do a network's values match its returns? ``python -m training.values CHECKPOINT...``

Flies each checkpoint greedily, from the same starts on the first ``--maps`` validation
maps, in the environment it was trained in (its saved env config: task, reward, reward
scale and episode length), and sets the Q-value of each state it visits, max_a Q(s_t, a),
beside the discounted return that followed, G_t = r_t + gamma r_{t+1} + ... up to the
episode's end (gamma: the run's). A network that learned its own returns has values near
them; values well above them are overestimation, which a max over noisy estimates feeds
back through gamma (docs/training.md). The tail past the episode's end is not
bootstrapped, so G_t falls short of the infinite-horizon value near the end; the table
compares the start states and the first half of each episode. It also gives the action
gap over that first half, the best action's value less the second best's: where it is a
small fraction of the values (a near-tie), the greedy choice turns on the network's
errors (docs/training.md). The flights are the evaluation suites' rollout
(:func:`swarm_patrol.eval.rollout.run_episodes`): like the suites they choose among the
actions the drone's action mask allows, and the values and gaps are over those actions
(``--no-action-mask``: over all 12).
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch
import tyro

from swarm_patrol.agents import load_policy, masked_q
from swarm_patrol.core.maps import random_relevance_map
from swarm_patrol.eval.policies import saved_env_config
from swarm_patrol.eval.rollout import run_episodes, start_states
from swarm_patrol.train import validation_map_seeds


@dataclasses.dataclass
class Args:
    """Options of the check."""

    checkpoints: tyro.conf.Positional[tuple[Path, ...]]
    """Checkpoints (a run's top/step_*.pt, best.pt, latest.pt, or an exported policy.pt)."""
    maps: int = 16
    """Validation maps: the first M seeds of swarm_patrol.seeds.VALIDATION, one start each."""
    gamma: float | None = None
    """Discount of the returns; None: the training run's (saved with the checkpoint)."""
    seed: int = 0
    """Seed of the start states."""
    action_mask: bool = True
    """Fly and read values over the actions the env's action mask allows, as the suites
    do; --no-action-mask: over every action."""


@dataclasses.dataclass(frozen=True)
class Values:
    """What one checkpoint's flights recorded: ``(T, E, N)`` arrays, T steps of E copies
    of N drones."""

    q: np.ndarray  # max_a Q(s_t, a) of each drone's observation
    returns: np.ndarray  # G_t = sum_k gamma^k r_{t+k}, truncated at the episode's end
    rewards: np.ndarray
    gamma: float  # the discount of ``returns``
    gap: np.ndarray  # max_a Q(s_t, a) less the second-best action's value


#: A state is a near-tie when its action gap is below this fraction of |max_a Q|.
NEAR_TIE = 0.01


def discounted_returns(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """``G_t = r_t + gamma G_{t+1}`` along axis 0, with G_T = 0."""
    out = np.zeros_like(rewards, dtype=np.float64)
    running = np.zeros(rewards.shape[1:], dtype=np.float64)
    for t in range(len(rewards) - 1, -1, -1):
        running = rewards[t] + gamma * running
        out[t] = running
    return out


def fly(
    path: Path,
    map_seeds: list[int],
    gamma: float | None = None,
    seed: int = 0,
    action_mask: bool = True,
) -> Values:
    """Greedy flights of the checkpoint at ``path``, one per map, in its training env;
    ``gamma`` None: the discount the network was trained with (its saved DDQN config).
    With ``action_mask`` the flights, values and gaps keep to the legal actions."""
    policy = load_policy(path)
    if gamma is None:
        if policy.config is None:
            raise ValueError(f"{path} does not record its run's gamma; pass --gamma")
        gamma = float(policy.config.gamma)
    config = saved_env_config(policy.env_config or {})
    maps = [random_relevance_map(config.map_shape, m) for m in map_seeds]
    starts = [start_states(seed, m, 0, config) for m in map_seeds]
    best, gaps = [], []

    def record(t: int, obs: np.ndarray, infos: Mapping[str, Any], actions: np.ndarray) -> None:
        """The best and second-best values of the observations the policy acted on."""
        with torch.no_grad():
            q = policy.network.forward_drones(torch.as_tensor(np.asarray(obs, np.float32)))
        q = q.cpu().numpy().astype(np.float64)
        if action_mask:  # rotations are always legal: at least two finite values
            q = masked_q(q, infos["action_mask"])
        top2 = -np.sort(-q, axis=-1)[..., :2]
        best.append(top2[..., 0])
        gaps.append(top2[..., 0] - top2[..., 1])

    episodes = run_episodes(
        config, policy, maps, starts, list(range(len(maps))), action_mask=action_mask,
        on_step=record,
    )  # fmt: skip
    r = np.stack([episode.rewards for episode in episodes], axis=1)  # (T, E, N)
    return Values(np.stack(best), discounted_returns(r, gamma), r, gamma, np.stack(gaps))


def summary(values: Values) -> dict[str, float]:
    """Mean value and return at the start states and over each episode's first half; the
    median action gap over that half, absolute and as a fraction of |max_a Q|, and the
    share of its states that are near-ties (gap below ``NEAR_TIE`` of |max_a Q|)."""
    half = max(1, len(values.q) // 2)
    gap, q = values.gap[:half], values.q[:half]
    ratio = gap / np.maximum(np.abs(q), 1e-12)
    return {
        "q_start": float(values.q[0].mean()),
        "return_start": float(values.returns[0].mean()),
        "q_first_half": float(q.mean()),
        "return_first_half": float(values.returns[:half].mean()),
        "gap_median": float(np.median(gap)),
        "gap_ratio_median": float(np.median(ratio)),
        "near_ties": float(np.mean(ratio < NEAR_TIE)),
    }


def main(argv: list[str] | None = None) -> int:
    args = tyro.cli(Args, args=argv, description=__doc__)
    try:
        if args.maps < 1:
            raise ValueError(f"--maps must be >= 1, got {args.maps}")
        map_seeds = validation_map_seeds(args.maps)
        print(
            "| checkpoint | gamma | Q(s_0) | G_0 | mean Q, first half | mean G, first half "
            f"| median gap | median gap / Q | near-ties (< {NEAR_TIE:.0%}) |"
        )
        print("|---|---|---|---|---|---|---|---|---|")
        for path in args.checkpoints:
            values = fly(path, map_seeds, args.gamma, args.seed, args.action_mask)
            s = summary(values)
            print(
                f"| {path} | {values.gamma:g} | {s['q_start']:.3f} | {s['return_start']:.3f} | "
                f"{s['q_first_half']:.3f} | {s['return_first_half']:.3f} | "
                f"{s['gap_median']:.4f} | {s['gap_ratio_median']:.2%} | {s['near_ties']:.0%} |"
            )
    except (FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
