"""Double DQN with soft target updates (paper sec. 2.1 and 3.4, eq. 8-13).

- Loss (eq. 9): mean over the mini-batch of (Y - Q(s, a; theta))^2; Huber is an option.
- Target (eq. 12, Double DQN): Y = r + gamma (1 - done) Q(s', argmax_a Q(s', a; theta);
  theta-): the online network picks the next action, the target network values it;
  ``done`` masks the bootstrap at terminal states.
- Soft target update (eq. 13): theta- <- (1 - alpha) theta- + alpha theta, with
  alpha = ``tau``, after every gradient step.
- Exploration (eq. 8): epsilon-greedy, epsilon decaying exponentially with the number t
  of environment steps: epsilon(t) = eps_end + (eps_start - eps_end) exp(-t / eps_decay).
- Schedule (sec. 3.4): one "epoch" is ``actions_per_epoch`` (20) environment steps;
  each epoch ends with ``updates_per_epoch`` (1) gradient steps.

The paper gives no values for gamma, the learning rate, tau, the batch or memory size
or the epsilon schedule; the defaults of :class:`DDQNConfig` are ours (see
``docs/agents.md``). Gradient-norm clipping is also ours; ``grad_clip=None`` turns it off.
The loss folds the observation's constant channels (given by the caller, the learner's
``constant_channels``) into the first convolution's bias
(:func:`~swarm_patrol.agents.networks.q_forward`): the same function, computed faster.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any, Literal

import torch
import torch.nn.functional as F
from torch import nn

from swarm_patrol.agents.networks import NETWORKS, q_forward
from swarm_patrol.agents.replay import ReplaySample, allowed_actions
from swarm_patrol.checks import check_bools, check_choice, check_int, check_number

LOSSES = ("mse", "huber")


@dataclass(frozen=True)
class DDQNConfig:
    """Hyper-parameters of the Double DQN learner; validated, JSON round-trip.

    Attributes:
        network: Q-network architecture, ``"paper"``, ``"cpu"`` or ``"cpu_ln"`` (networks.py).
        gamma: Discount factor in [0, 1].
        lr: Adam learning rate, > 0.
        lr_decay_steps: None (the default, the paper): the rate stays ``lr``. Else it falls
            linearly from ``lr`` to 0 over this many environment steps, >= 1
            (:meth:`learning_rate`), as Gallici et al. 2024 anneal PQN's; a run plans it
            to its ``total_steps``, so that its last networks settle.
        batch_size: Mini-batch size per network and gradient step, >= 1.
        tau: Soft-update factor alpha of eq. 13, in (0, 1] (1 = hard copy).
        loss: ``"mse"`` (eq. 9, the paper) or ``"huber"``.
        huber_delta: Threshold of the Huber loss, > 0 (unused for MSE).
        grad_clip: Max global gradient 2-norm per network, > 0, or None for no clipping.
        eps_start: Epsilon at t = 0, in [0, 1].
        eps_end: Asymptotic epsilon, in [0, eps_start].
        eps_decay: e-folding time of epsilon in environment steps, > 0.
        eps_ladder: Spread of exploration over the env copies, >= 0 (Horgan et al. 2018,
            "Distributed Prioritized Experience Replay"): copy i of E acts with
            epsilon(t) ** (1 + eps_ladder i / (E - 1)) (``exploration.epsilon_ladder``),
            so that the last copies fly nearly greedily, as a policy is judged, and meet
            the loops a greedy flight can fall into; 0 (the default): every copy
            epsilon(t).
        replay_capacity: Transitions per replay memory, >= 1.
        learning_starts: Environment steps before the first gradient step, >= 0.
        actions_per_epoch: Environment steps per epoch (paper: 20), >= 1.
        updates_per_epoch: Gradient steps per network at the end of an epoch, >= 1.
        fused_adam: Use ``Adam(fused=True)`` where the device supports it.
        advantage_alpha: alpha of advantage learning (Bellemare et al. 2016, "Increasing
            the action gap"), in [0, 1): the target becomes Y - alpha (max_b Q_target(s, b)
            - Q_target(s, a)) (:func:`advantage_correction`); 0 (the default, the paper)
            leaves eq. 12 as it is.
    """

    network: Literal["paper", "cpu", "cpu_ln"] = "paper"
    gamma: float = 0.9
    lr: float = 3e-4
    lr_decay_steps: int | None = None
    batch_size: int = 32
    tau: float = 0.005
    loss: Literal["mse", "huber"] = "mse"
    huber_delta: float = 1.0
    grad_clip: float | None = 10.0
    eps_start: float = 1.0
    eps_end: float = 0.05
    eps_decay: float = 10_000.0
    eps_ladder: float = 0.0
    replay_capacity: int = 100_000
    learning_starts: int = 1_000
    actions_per_epoch: int = 20
    updates_per_epoch: int = 1
    fused_adam: bool = True
    advantage_alpha: float = 0.0

    def __post_init__(self) -> None:
        check_choice("DDQNConfig.network", self.network, tuple(sorted(NETWORKS)))
        check_number("DDQNConfig.gamma", self.gamma, 0.0, 1.0)
        check_number("DDQNConfig.lr", self.lr, 0.0, 1.0, low_open=True)
        if self.lr_decay_steps is not None:
            check_int("DDQNConfig.lr_decay_steps", self.lr_decay_steps, 1)
        check_int("DDQNConfig.batch_size", self.batch_size, 1)
        check_number("DDQNConfig.tau", self.tau, 0.0, 1.0, low_open=True)
        check_choice("DDQNConfig.loss", self.loss, LOSSES)
        check_number("DDQNConfig.huber_delta", self.huber_delta, 0.0, low_open=True)
        if self.grad_clip is not None:
            check_number("DDQNConfig.grad_clip", self.grad_clip, 0.0, low_open=True)
        check_number("DDQNConfig.eps_start", self.eps_start, 0.0, 1.0)
        check_number("DDQNConfig.eps_end", self.eps_end, 0.0, self.eps_start)
        check_number("DDQNConfig.eps_decay", self.eps_decay, 0.0, low_open=True)
        check_number("DDQNConfig.eps_ladder", self.eps_ladder, 0.0)
        check_int("DDQNConfig.replay_capacity", self.replay_capacity, 1)
        check_int("DDQNConfig.learning_starts", self.learning_starts, 0)
        check_int("DDQNConfig.actions_per_epoch", self.actions_per_epoch, 1)
        check_int("DDQNConfig.updates_per_epoch", self.updates_per_epoch, 1)
        check_number("DDQNConfig.advantage_alpha", self.advantage_alpha, 0.0, 1.0)
        if self.advantage_alpha == 1.0:
            raise ValueError("DDQNConfig.advantage_alpha must be < 1 (in [0, 1)), got 1.0")
        check_bools(self, ("fused_adam",))

    def epsilon(self, step: int) -> float:
        """Exploration rate after ``step`` environment steps (see :func:`epsilon_at`)."""
        return epsilon_at(step, self.eps_start, self.eps_end, self.eps_decay)

    def learning_rate(self, step: int) -> float:
        """Adam's rate after ``step`` environment steps: ``lr``, or with ``lr_decay_steps``
        ``lr (1 - step / lr_decay_steps)``, 0 from then on."""
        if self.lr_decay_steps is None:
            return self.lr
        return self.lr * max(0.0, 1.0 - step / self.lr_decay_steps)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-compatible dict of every field."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> DDQNConfig:
        """Inverse of :meth:`to_dict`; missing fields take their defaults.

        Raises:
            ValueError: On unknown fields or invalid values.
        """
        return strict_config(cls, data)


def strict_config(kind: type, data: Mapping[str, Any]) -> Any:
    """The dataclass ``kind`` built from ``data``, refusing unknown fields by name (the
    dataclass validates the values); missing fields take their defaults."""
    known = {f.name for f in dataclasses.fields(kind)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(f"{kind.__name__} has no fields {unknown}; known: {sorted(known)}")
    return kind(**data)


def epsilon_at(step: int, eps_start: float, eps_end: float, eps_decay: float) -> float:
    """Exponentially decaying exploration rate (paper eq. 8, sec. 3.4).

    epsilon(t) = eps_end + (eps_start - eps_end) exp(-t / eps_decay); after
    ``eps_decay`` steps the excess over ``eps_end`` has shrunk by a factor e.
    """
    if step < 0:
        raise ValueError(f"step must be >= 0, got {step}")
    return eps_end + (eps_start - eps_end) * math.exp(-step / eps_decay)


def double_dqn_target(
    q_online_next: torch.Tensor,
    q_target_next: torch.Tensor,
    rewards: torch.Tensor,
    dones: torch.Tensor,
    gamma: float,
) -> torch.Tensor:
    """Eq. 12: r + gamma (1 - done) Q_target(s', argmax_a Q_online(s', a)).

    Args:
        q_online_next: ``(B, A)`` online-network Q-values of s'.
        q_target_next: ``(B, A)`` target-network Q-values of s'.
        rewards: ``(B,)``.
        dones: ``(B,)``, 1 where s' is terminal.
        gamma: Discount factor.

    Returns:
        ``(B,)`` targets Y.
    """
    best = q_online_next.argmax(dim=1, keepdim=True)
    next_value = q_target_next.gather(1, best).squeeze(1)
    return rewards + gamma * (1.0 - dones) * next_value


def advantage_correction(
    q_target: torch.Tensor,
    actions: torch.Tensor,
    alpha: float,
    allowed: torch.Tensor | None = None,
) -> torch.Tensor:
    """alpha (max_b Q_target(s, b) - Q_target(s, a)): what advantage learning takes off
    the target of a transition (s, a) (Bellemare et al. 2016, eq. of the operator T_AL).

    The greedy action's target is unchanged and every other action's falls by alpha times
    its gap, so the fixed point keeps the optimal values and greedy policy while the
    gaps between actions grow by 1 / (1 - alpha) (eq. 12's gaps shrink with 1 - gamma,
    below the network's errors at long horizons).

    Args:
        q_target: ``(B, A)`` target-network Q-values of s.
        actions: ``(B,)`` the actions taken.
        alpha: in [0, 1).
        allowed: ``(B, A)`` bool, the actions legal in s (the max runs over them), or
            None for all.
    """
    taken = q_target.gather(1, actions.unsqueeze(1)).squeeze(1)
    best = q_target if allowed is None else q_target.masked_fill(~allowed, -math.inf)
    return alpha * (best.max(dim=1).values - taken)


def td_loss(
    q_taken: torch.Tensor, targets: torch.Tensor, loss: str = "mse", huber_delta: float = 1.0
) -> torch.Tensor:
    """Mean TD loss over the batch: squared error (eq. 9) or Huber."""
    if loss == "mse":
        return F.mse_loss(q_taken, targets)
    if loss == "huber":
        return F.huber_loss(q_taken, targets, delta=huber_delta)
    raise ValueError(f"loss must be one of {LOSSES}, got {loss!r}")


@torch.no_grad()
def soft_update_(
    target: Iterable[torch.Tensor], online: Iterable[torch.Tensor], tau: float
) -> None:
    """Eq. 13 in place: theta- <- (1 - tau) theta- + tau theta, tensor by tensor."""
    for t, o in zip(target, online, strict=True):
        t.mul_(1.0 - tau).add_(o, alpha=tau)


def make_adam(params: Iterable[nn.Parameter], lr: float, fused: bool = True) -> torch.optim.Adam:
    """Adam, fused where the device supports it, else torch's default implementation."""
    params = list(params)
    if fused:
        try:
            return torch.optim.Adam(params, lr=lr, fused=True)
        except (RuntimeError, TypeError, ValueError):
            pass  # fused Adam unsupported for this device/dtype or torch version
    return torch.optim.Adam(params, lr=lr)


def ddqn_loss(
    online: nn.Module,
    target: nn.Module,
    batch: ReplaySample,
    config: DDQNConfig,
    constant_channels: tuple[int, ...] = (),
) -> tuple[torch.Tensor, torch.Tensor]:
    """TD loss of one network on one mini-batch: eq. 9 with the target of eq. 12, less
    the advantage-learning correction with ``advantage_alpha`` > 0.

    Where the batch carries action masks, the target's argmax over s' and the
    correction's max over s run over the actions legal there; a mask that allows every
    action changes nothing. ``constant_channels`` (constant planes of the observations)
    are folded into the first convolution's bias (:func:`~swarm_patrol.agents.networks.
    q_forward`).

    Returns:
        The scalar loss (differentiable in ``online``'s parameters) and the ``(B,)``
        Q(s, a) values it compared against the targets.
    """
    q_all = q_forward(online, batch.obs, constant_channels)
    q_taken = q_all.gather(1, batch.actions.unsqueeze(1)).squeeze(1)
    n_actions = q_all.shape[1]
    with torch.no_grad():
        q_target_next = q_forward(target, batch.next_obs, constant_channels)
        q_online_next = q_forward(online, batch.next_obs, constant_channels)
        if batch.next_masks is not None:
            illegal_next = ~allowed_actions(batch.next_masks, n_actions)
            q_target_next = q_target_next.masked_fill(illegal_next, -math.inf)
            q_online_next = q_online_next.masked_fill(illegal_next, -math.inf)
        y = double_dqn_target(
            q_online_next, q_target_next, batch.rewards, batch.dones, config.gamma
        )
        if config.advantage_alpha > 0:
            q_target_now = q_forward(target, batch.obs, constant_channels)
            allowed = None if batch.masks is None else allowed_actions(batch.masks, n_actions)
            y = y - advantage_correction(
                q_target_now, batch.actions, config.advantage_alpha, allowed
            )
    return td_loss(q_taken, y, config.loss, config.huber_delta), q_taken


def gradient_step(
    online: nn.Module,
    target: nn.Module,
    optimizer: torch.optim.Optimizer,
    batch: ReplaySample,
    config: DDQNConfig,
    constant_channels: tuple[int, ...] = (),
) -> dict[str, float]:
    """One optimiser step of ``online`` on ``batch`` (no target update); the loss folds
    ``constant_channels`` (:func:`ddqn_loss`).

    Returns:
        ``loss``, ``q_mean`` (mean Q(s, a) of the batch) and ``grad_norm`` (global
        gradient 2-norm before clipping).
    """
    loss, q_taken = ddqn_loss(online, target, batch, config, constant_channels)
    return descend(loss, q_taken, online, optimizer, config.grad_clip)


def descend(
    loss: torch.Tensor,
    q_taken: torch.Tensor,
    net: nn.Module,
    optimizer: torch.optim.Optimizer,
    grad_clip: float | None,
) -> dict[str, float]:
    """Backpropagate ``loss``, clip the gradients' global norm to ``grad_clip`` (None: no
    clipping) and step ``optimizer``: the end of every learner's gradient step.

    Returns:
        ``loss``, ``q_mean`` (the mean of ``q_taken``, the Q(s, a) the loss compared)
        and ``grad_norm`` (global gradient 2-norm before clipping).
    """
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    params = [p for p in net.parameters() if p.grad is not None]
    if grad_clip is not None:
        grad_norm = torch.nn.utils.clip_grad_norm_(params, grad_clip)
    else:
        grad_norm = torch.linalg.vector_norm(
            torch.stack([torch.linalg.vector_norm(p.grad) for p in params])
        )
    optimizer.step()
    return {
        "loss": float(loss.detach()),
        "q_mean": float(q_taken.detach().mean()),
        "grad_norm": float(grad_norm),
    }
