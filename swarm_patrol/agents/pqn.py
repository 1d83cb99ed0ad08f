"""PQN: Q(lambda) learning from short rollouts of many env copies (docs/design.md section 8).

Gallici et al. 2024, "Simplifying Deep Temporal Difference Learning": instead of a
replay memory and a target network, the learner collects a rollout of ``rollout_steps``
steps of every drone of every environment copy with its epsilon-greedy policy, computes
Peng's Q(lambda) returns of the rollout with its own network (:func:`q_lambda_returns`)
and fits Q(s, a) to them for ``epochs`` passes over the rollout in shuffled mini-batches
of ``batch_size``. The rollout is then dropped. A normalised network (``network="cpu_ln"``,
LayerNorm before the last layer) keeps these bootstrapped targets stable.

Why it is cheaper on a CPU: every transition is learned from with one forward and one
backward pass per epoch, where a Double-DQN update with advantage learning runs four
forward passes of each sampled transition and decodes it from the replay first; and the
lambda-returns carry a reward back over many steps in one update, where one-step targets
move it one step per round of updates.

The hyper-parameters it shares with Double DQN (network, gamma, learning rate, batch size,
loss, gradient clipping, the epsilon schedule of eq. 8) are read from a
:class:`~swarm_patrol.agents.ddqn.DDQNConfig`; its own are a :class:`PQNConfig`.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from swarm_patrol.agents.ddqn import DDQNConfig, descend, strict_config, td_loss
from swarm_patrol.agents.networks import N_ACTIONS, q_forward
from swarm_patrol.agents.q_learner import DroneQLearner, policy_state
from swarm_patrol.agents.replay import Transitions, allowed_actions, check_channels
from swarm_patrol.checks import check_int, check_number

#: Version of :meth:`MultiDronePQN.state_dict`'s layout.
PQN_STATE_VERSION = 1


@dataclass(frozen=True)
class PQNConfig:
    """The hyper-parameters of PQN that Double DQN has not; validated, JSON round-trip.

    Attributes:
        q_lambda: lambda of Peng's Q(lambda) returns, in [0, 1]: 0 is the one-step target
            r + gamma max_a Q(s', a), 1 the rollout's discounted return bootstrapped at
            its end.
        rollout_steps: Steps of every env copy in a rollout, >= 1; each rollout ends with
            its updates. A training run needs it to divide ``episode_length``, so that
            checkpoints (between rounds) never fall inside a rollout.
        epochs: Passes over each rollout, >= 1.
    """

    q_lambda: float = 0.65
    rollout_steps: int = 16
    epochs: int = 2

    def __post_init__(self) -> None:
        check_number("PQNConfig.q_lambda", self.q_lambda, 0.0, 1.0)
        for name in ("rollout_steps", "epochs"):
            check_int(f"PQNConfig.{name}", getattr(self, name))

    def to_dict(self) -> dict[str, Any]:
        """A JSON-compatible dict of every field."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> PQNConfig:
        """Inverse of :meth:`to_dict`; missing fields take their defaults.

        Raises:
            ValueError: On unknown fields or invalid values.
        """
        return strict_config(cls, data)


def q_lambda_returns(
    rewards: torch.Tensor,
    next_values: torch.Tensor,
    terminations: torch.Tensor,
    ends: torch.Tensor,
    gamma: float,
    q_lambda: float,
) -> torch.Tensor:
    """Peng's Q(lambda) returns of a rollout, computed backwards from its last step.

    G_t = r_t + gamma (1 - term_t) [lambda G_{t+1} + (1 - lambda) V(s_{t+1})], with
    V(s') = max_a Q(s', a); at the rollout's last step and wherever an episode ends
    (``ends``: terminated or truncated) the bracket is V(s_{t+1}) alone, so a return
    never runs into the next episode.

    Args:
        rewards: ``(T, M)`` rewards of T steps of M agents.
        next_values: ``(T, M)`` V(s_{t+1}) (for a truncated step, of its real last
            observation).
        terminations: ``(T, M)`` 1 where s_{t+1} is terminal (no bootstrap).
        ends: ``(T, M)`` 1 where the episode ended at step t (terminated or truncated).
        gamma: Discount factor.
        q_lambda: lambda in [0, 1].

    Returns:
        ``(T, M)`` float32 returns.
    """
    returns = torch.empty_like(rewards)
    follow = next_values[-1]
    for t in range(rewards.shape[0] - 1, -1, -1):
        if t < rewards.shape[0] - 1:
            mixed = q_lambda * returns[t + 1] + (1.0 - q_lambda) * next_values[t]
            follow = torch.where(ends[t].bool(), next_values[t], mixed)
        returns[t] = rewards[t] + gamma * (1.0 - terminations[t]) * follow
    return returns


class _Rollout:
    """The transitions of the rollout in progress, as lists of ``(E, N, ...)`` tensors."""

    def __init__(self) -> None:
        self.obs: list[torch.Tensor] = []
        self.actions: list[torch.Tensor] = []
        self.rewards: list[torch.Tensor] = []
        self.next_values: list[torch.Tensor] = []
        self.gaps: list[torch.Tensor] = []
        self.terminations: list[torch.Tensor] = []
        self.ends: list[torch.Tensor] = []

    def __len__(self) -> int:
        return len(self.actions)

    def stacked(self, name: str) -> torch.Tensor:
        """``(T, E, N, ...)`` of one field."""
        return torch.stack(getattr(self, name))


class MultiDronePQN(DroneQLearner):
    """PQN for N drones with shared or independent weights.

    The interface of :class:`~swarm_patrol.agents.learner.MultiDroneDDQN`: ``act``,
    ``observe``, ``maybe_update``, ``state_dict`` / ``load_state_dict``, ``init_weights``;
    checkpoints load as the same :class:`~swarm_patrol.agents.Policy`.

    Args:
        n_drones, in_channels, weights, device, seed, n_actions: As for
            :class:`~swarm_patrol.agents.q_learner.DroneQLearner` (the seed also drives
            the shuffling of each network's rollout).
        config: The shared hyper-parameters (network, gamma, lr, batch_size, loss,
            huber_delta, grad_clip, fused_adam, the epsilon schedule, advantage_alpha);
            its replay, target and epoch fields are unused. Advantage learning takes
            alpha (max_b Q(s, b) - Q(s, a)) off each return, with the Q-values of the
            network that flew the rollout in place of a target network's.
        pqn: PQN's own hyper-parameters.
        constant_channels: Observation channels that are one value over the plane: the
            updates fold them into the first convolution's bias.
    """

    def __init__(
        self,
        n_drones: int,
        in_channels: int,
        config: DDQNConfig | None = None,
        pqn: PQNConfig | None = None,
        weights: str = "shared",
        device: torch.device | str = "cpu",
        seed: int | None = None,
        n_actions: int = N_ACTIONS,
        constant_channels: Sequence[int] = (),
    ) -> None:
        super().__init__(n_drones, in_channels, config, weights, device, seed, n_actions)
        self.pqn = pqn if pqn is not None else PQNConfig()
        constant = check_channels("constant_channels", constant_channels, in_channels)
        if 0 in constant:  # channel 0 is the map
            raise ValueError(f"constant_channels {constant} out of range (0, {in_channels})")
        self.constant_channels: tuple[int, ...] = tuple(constant)
        self.binary_channels: tuple[int, ...] = ()
        self.shufflers = [np.random.default_rng(s) for s in self.streams]
        self._rollout = _Rollout()

    # ----------------------------------------------------------------- learning

    def observe(
        self,
        obs: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        next_obs: np.ndarray,
        terminations: np.ndarray,
        truncations: np.ndarray,
        action_mask: np.ndarray | None = None,
        next_action_mask: np.ndarray | None = None,
    ) -> None:
        """Add one joint step of every drone (and of every env copy) to the rollout.

        The arguments are those of :meth:`MultiDroneDDQN.observe`; every call must have
        the same copies and drones until the rollout ends. V(s') = max over the actions
        legal in s' of the network's Q(s', .) is computed now, with the weights that
        chose the rollout's actions. Adds E to :attr:`env_steps`.

        Raises:
            ValueError: Naming the array whose shape, type or values are wrong.
        """
        batch = self._transitions(
            obs, actions, rewards, next_obs, terminations, truncations, action_mask,
            next_action_mask,
        )  # fmt: skip
        ends = np.asarray(terminations, bool) | np.asarray(truncations, bool)
        rollout = self._rollout
        if len(rollout) and rollout.actions[0].shape != batch.actions.shape:
            raise ValueError(
                f"observe() got {batch.actions.shape} (copies, drones) inside a rollout of "
                f"{tuple(rollout.actions[0].shape)}"
            )
        # Copies (torch.tensor), not views: the env may reuse its arrays at the next step.
        rollout.obs.append(torch.tensor(batch.obs, dtype=torch.float32))
        rollout.actions.append(torch.tensor(batch.actions, dtype=torch.int64))
        rollout.rewards.append(torch.tensor(batch.rewards, dtype=torch.float32))
        values, gaps = self._values(batch, self.config.advantage_alpha > 0)
        rollout.next_values.append(values)
        rollout.gaps.append(gaps)
        rollout.terminations.append(torch.tensor(batch.dones, dtype=torch.float32))
        rollout.ends.append(torch.tensor(ends.reshape(batch.actions.shape), dtype=torch.float32))
        self.env_steps += batch.actions.shape[0]

    @torch.no_grad()
    def _values(self, batch: Transitions, gaps: bool) -> tuple[torch.Tensor, torch.Tensor]:
        """``(E, N)`` V(s') = max over the legal actions of Q(s', .) and, with ``gaps``,
        the action gaps max_b Q(s, b) - Q(s, a) over the legal actions of s (else 0)."""
        obs = [batch.next_obs, batch.obs] if gaps else [batch.next_obs]
        x = torch.as_tensor(np.concatenate(obs), dtype=torch.float32, device=self.device)
        q = self._q_folded(x)
        bits = np.concatenate([batch.next_masks, batch.masks] if gaps else [batch.next_masks])
        allowed = allowed_actions(
            torch.as_tensor(bits.astype(np.int64), device=self.device).reshape(-1),
            self.n_actions,
        ).reshape(q.shape)
        best = q.masked_fill(~allowed, -math.inf).max(dim=-1).values.cpu()
        e = batch.actions.shape[0]
        if not gaps:
            return best, torch.zeros_like(best)
        taken = q[e:].gather(-1, torch.as_tensor(batch.actions, device=self.device)[..., None])
        return best[:e], best[e:] - taken[..., 0].cpu()

    def _q_folded(self, x: torch.Tensor) -> torch.Tensor:
        """:meth:`QNetworkStack.forward_drones` with the constant channels folded into the
        first convolution's bias (the updates' form; fewer operations)."""
        if self.n_networks > 1:
            return self.online.forward_drones(x)
        net = self.online.networks[0]
        return q_forward(net, x.flatten(0, 1), self.constant_channels).reshape(*x.shape[:2], -1)

    def maybe_update(self) -> dict[str, float] | None:
        """Learn from the rollout once it holds ``rollout_steps`` steps, then drop it.

        Returns:
            The mean of the gradient steps' metrics plus ``updates`` (how many), or
            None while the rollout is shorter.
        """
        if len(self._rollout) < self.pqn.rollout_steps:
            return None
        rollout, self._rollout = self._rollout, _Rollout()
        self.schedule_learning_rate()
        returns = q_lambda_returns(
            rollout.stacked("rewards"),
            rollout.stacked("next_values"),
            rollout.stacked("terminations"),
            rollout.stacked("ends"),
            self.config.gamma,
            self.pqn.q_lambda,
        )
        returns -= self.config.advantage_alpha * rollout.stacked("gaps")
        obs, actions = rollout.stacked("obs"), rollout.stacked("actions")
        infos = []
        for g in range(self.n_networks):
            pick = (
                (lambda a: a.flatten(0, 2))
                if self.weights == "shared"
                else (lambda a, g=g: a[:, :, g].flatten(0, 1))
            )
            infos += self._fit(g, pick(obs), pick(actions), pick(returns))
        self.n_updates += len(infos) // self.n_networks
        out = {k: float(np.mean([i[k] for i in infos])) for k in infos[0]}
        out["updates"] = float(len(infos) // self.n_networks)
        return out

    def _fit(
        self, g: int, obs: torch.Tensor, actions: torch.Tensor, returns: torch.Tensor
    ) -> list[dict[str, float]]:
        """``epochs`` shuffled passes of network g over its samples, in mini-batches."""
        net, optimizer, cfg = self.online.networks[g], self.optimizers[g], self.config
        size, infos = actions.shape[0], []
        for _ in range(self.pqn.epochs):
            order = torch.as_tensor(self.shufflers[g].permutation(size))
            for start in range(0, size, cfg.batch_size):
                take = order[start : start + cfg.batch_size]
                x = obs[take].to(self.device)
                q_all = q_forward(net, x, self.constant_channels)
                q_taken = q_all.gather(1, actions[take].to(self.device).unsqueeze(1)).squeeze(1)
                target = returns[take].to(self.device)
                loss = td_loss(q_taken, target, cfg.loss, cfg.huber_delta)
                infos.append(descend(loss, q_taken, net, optimizer, cfg.grad_clip))
        return infos

    # -------------------------------------------------------------- persistence

    def describe(self) -> dict[str, Any]:
        """What builds an identical learner: JSON-compatible."""
        return {"algo": "pqn", **super().describe(), "pqn": self.pqn.to_dict()}

    def state_dict(self, include_replay: bool = False, resumable: bool = True) -> dict[str, Any]:
        """Everything needed to resume (there is no replay: ``include_replay`` changes
        nothing); loadable with ``torch.load(weights_only=True)``.

        Raises:
            RuntimeError: If a rollout is in progress (its transitions are not saved).
        """
        if resumable and len(self._rollout):
            raise RuntimeError(
                f"a rollout of {len(self._rollout)} steps is in progress: save after "
                "maybe_update() has learned from it"
            )
        counters = {"env_steps": self.env_steps, "n_updates": self.n_updates}
        state = {
            "version": PQN_STATE_VERSION,
            **self.describe(),
            "online": self.online.stacked_state(),
            "counters": counters,
        }
        if not resumable:
            return policy_state(state)
        return state | {
            "resumable": True,
            "optimizers": [copy.deepcopy(o.state_dict()) for o in self.optimizers],
            "rng": {
                "numpy": self.rng.bit_generator.state,
                "shufflers": [r.bit_generator.state for r in self.shufflers],
                "torch": torch.get_rng_state(),
            },
        }

    def load_state_dict(self, state: Mapping[str, Any], restore_torch_rng: bool = True) -> None:
        """Restore :meth:`state_dict` output into this learner.

        Raises:
            ValueError: If the state is another learner's (Double DQN's), of another
                structure or version, or holds only policy weights.
        """
        if state.get("algo", "ddqn") != "pqn":
            raise ValueError(
                f"state is of a {state.get('algo', 'ddqn')!r} learner, this learner is 'pqn'"
            )
        if not state.get("resumable", True):
            raise ValueError("state holds only policy weights (saved with resumable=False)")
        self._check_structure(state, PQN_STATE_VERSION)
        self.online.load_stacked_state(state["online"])
        for opt, opt_state in zip(self.optimizers, state["optimizers"], strict=True):
            opt.load_state_dict(opt_state)
        self.env_steps = int(state["counters"]["env_steps"])
        self.n_updates = int(state["counters"]["n_updates"])
        self.rng.bit_generator.state = state["rng"]["numpy"]
        for rng, rng_state in zip(self.shufflers, state["rng"]["shufflers"], strict=True):
            rng.bit_generator.state = rng_state
        self._rollout = _Rollout()
        if restore_torch_rng:
            torch.set_rng_state(state["rng"]["torch"])
