"""Double DQN with soft target updates (paper sec. 2.1 and 3.4, eq. 8-13).

- Loss (eq. 9): mean over the mini-batch of (Y - Q(s, a; theta))^2; Huber is an option.
- Target (eq. 12, Double DQN): Y = r + gamma (1 - done) Q(s', argmax_a Q(s', a; theta);
  theta-): the online network picks the next action, the target network values it.
  ``target="target"`` gives eq. 11 instead (the target network's own max) for
  comparison, and ``target="clipped"`` the smaller of the target and online networks'
  values of that action (clipped Double Q-learning, Fujimoto et al. 2018, with the one
  online/target pair DQN has; against overestimation at long horizons);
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
With ``fold_constant_channels`` (the default) the loss folds ``replay_constant_channels``
into the first convolution's bias (:func:`~swarm_patrol.agents.networks.q_forward`): the
same function, computed faster.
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

LOSSES = ("mse", "huber")
TARGETS = ("double", "target", "clipped")


def _check_int(name: str, value: Any, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ValueError(f"DDQNConfig.{name} must be an int >= {low}, got {value!r}")


def _check_float(name: str, value: Any, low: float, high: float, low_open: bool = False) -> None:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    ok = ok and math.isfinite(value) and (value > low if low_open else value >= low)
    ok = ok and value <= high
    if not ok:
        bracket = "(" if low_open else "["
        raise ValueError(
            f"DDQNConfig.{name} must be a number in {bracket}{low}, {high}], got {value!r}"
        )


def _check_choice(name: str, value: Any, choices: Iterable[str]) -> None:
    choices = tuple(choices)
    if value not in choices:
        raise ValueError(f"DDQNConfig.{name} must be one of {choices}, got {value!r}")


@dataclass(frozen=True)
class DDQNConfig:
    """Hyper-parameters of the Double DQN learner; validated, JSON round-trip.

    Attributes:
        network: Q-network architecture, ``"paper"`` or ``"cpu"`` (see networks.py).
        gamma: Discount factor in [0, 1].
        lr: Adam learning rate, > 0 (the rate at step 0 when ``lr_end`` is set).
        lr_end: None (the default, the paper): the rate stays ``lr``. Else the rate
            falls linearly with the environment steps from ``lr`` to ``lr_end`` (> 0) over
            ``lr_decay_steps`` and stays there (:meth:`learning_rate`).
        lr_decay_steps: Environment steps of that decay, >= 1 (unused without lr_end).
        batch_size: Mini-batch size per network and gradient step, >= 1.
        tau: Soft-update factor alpha of eq. 13, in (0, 1] (1 = hard copy).
        loss: ``"mse"`` (eq. 9, the paper) or ``"huber"``.
        huber_delta: Threshold of the Huber loss, > 0 (unused for MSE).
        grad_clip: Max global gradient 2-norm per network, > 0, or None for no clipping.
        target: ``"double"`` (eq. 12, the paper), ``"target"`` (eq. 11) or ``"clipped"``
            (:func:`clipped_double_target`; a deviation from the paper).
        eps_start: Epsilon at t = 0, in [0, 1].
        eps_end: Asymptotic epsilon, in [0, eps_start].
        eps_decay: e-folding time of epsilon in environment steps, > 0.
        replay_capacity: Transitions per replay memory, >= 1.
        replay_binary_channels: Observation channels stored as bits in the replay;
            None = every channel but 0 (DESIGN section 7: channel 0 is the map) and the
            constant ones.
        replay_constant_channels: Observation channels that are one value over the
            plane (``observe_camera``), stored in the replay as that value.
        fold_constant_channels: The loss folds the constant channels into the first
            convolution's bias (:func:`~swarm_patrol.agents.networks.q_forward`)
            instead of convolving their planes: the same function, faster, different
            float rounding. ``from_dict`` reads a dict without this key (configs saved
            before it existed) as False, so older runs resume with their arithmetic.
        n_step: Steps n of the return in the target, >= 1: a transition stores
            r_t + gamma r_{t+1} + ... + gamma^(n-1) r_{t+n-1} and s_{t+n}, and the target
            bootstraps with gamma^n (1 is eq. 12 as written).
        learning_starts: Environment steps before the first gradient step, >= 0.
        actions_per_epoch: Environment steps per epoch (paper: 20), >= 1.
        updates_per_epoch: Gradient steps per network at the end of an epoch, >= 1.
        fused_adam: Use ``Adam(fused=True)`` where the device supports it.
        teacher_weight: lambda of the large-margin teacher loss (DQfD, Hester et al.
            2018) added to the TD loss, >= 0; 0 (the default, the paper) turns it off.
            The loss is the mean over the mini-batch transitions that carry a teacher
            action a_T of max_a [Q(s, a) + l(a_T, a)] - Q(s, a_T).
        teacher_margin: l(a_T, a) for a != a_T (0 for a = a_T), > 0.
        advantage_alpha: alpha of advantage learning (Bellemare et al. 2016, "Increasing
            the action gap"), in [0, 1): the target becomes Y - alpha (max_b Q_target(s, b)
            - Q_target(s, a)) (:func:`advantage_correction`); 0 (the default, the paper)
            leaves eq. 12 as it is.
    """

    network: Literal["paper", "cpu"] = "paper"
    gamma: float = 0.9
    lr: float = 3e-4
    lr_end: float | None = None
    lr_decay_steps: int = 1
    batch_size: int = 32
    tau: float = 0.005
    loss: Literal["mse", "huber"] = "mse"
    huber_delta: float = 1.0
    grad_clip: float | None = 10.0
    target: Literal["double", "target", "clipped"] = "double"
    eps_start: float = 1.0
    eps_end: float = 0.05
    eps_decay: float = 10_000.0
    replay_capacity: int = 100_000
    replay_binary_channels: tuple[int, ...] | None = None
    replay_constant_channels: tuple[int, ...] = ()
    fold_constant_channels: bool = True
    n_step: int = 1
    learning_starts: int = 1_000
    actions_per_epoch: int = 20
    updates_per_epoch: int = 1
    fused_adam: bool = True
    teacher_weight: float = 0.0
    teacher_margin: float = 0.8
    advantage_alpha: float = 0.0

    def __post_init__(self) -> None:
        _check_choice("network", self.network, sorted(NETWORKS))
        _check_float("gamma", self.gamma, 0.0, 1.0)
        _check_float("lr", self.lr, 0.0, 1.0, low_open=True)
        if self.lr_end is not None:
            _check_float("lr_end", self.lr_end, 0.0, 1.0, low_open=True)
        _check_int("lr_decay_steps", self.lr_decay_steps, 1)
        _check_int("batch_size", self.batch_size, 1)
        _check_float("tau", self.tau, 0.0, 1.0, low_open=True)
        _check_choice("loss", self.loss, LOSSES)
        _check_float("huber_delta", self.huber_delta, 0.0, math.inf, low_open=True)
        if self.grad_clip is not None:
            _check_float("grad_clip", self.grad_clip, 0.0, math.inf, low_open=True)
        _check_choice("target", self.target, TARGETS)
        _check_float("eps_start", self.eps_start, 0.0, 1.0)
        _check_float("eps_end", self.eps_end, 0.0, self.eps_start)
        _check_float("eps_decay", self.eps_decay, 0.0, math.inf, low_open=True)
        _check_int("replay_capacity", self.replay_capacity, 1)
        if self.replay_binary_channels is not None:
            channels = self.replay_binary_channels
            if not isinstance(channels, tuple) or not all(
                isinstance(c, int) and not isinstance(c, bool) and c >= 0 for c in channels
            ):
                raise ValueError(
                    "DDQNConfig.replay_binary_channels must be None or a tuple of ints "
                    f">= 0, got {channels!r}"
                )
        channels = self.replay_constant_channels
        if not isinstance(channels, tuple) or not all(
            isinstance(c, int) and not isinstance(c, bool) and c >= 0 for c in channels
        ):
            raise ValueError(
                "DDQNConfig.replay_constant_channels must be a tuple of ints >= 0, got "
                f"{channels!r}"
            )
        _check_int("n_step", self.n_step, 1)
        _check_int("learning_starts", self.learning_starts, 0)
        _check_int("actions_per_epoch", self.actions_per_epoch, 1)
        _check_int("updates_per_epoch", self.updates_per_epoch, 1)
        _check_float("teacher_weight", self.teacher_weight, 0.0, math.inf)
        _check_float("teacher_margin", self.teacher_margin, 0.0, math.inf, low_open=True)
        _check_float("advantage_alpha", self.advantage_alpha, 0.0, 1.0)
        if self.advantage_alpha == 1.0:
            raise ValueError("DDQNConfig.advantage_alpha must be < 1 (in [0, 1)), got 1.0")
        if not isinstance(self.fused_adam, bool):
            raise ValueError(f"DDQNConfig.fused_adam must be a bool, got {self.fused_adam!r}")
        if not isinstance(self.fold_constant_channels, bool):
            raise ValueError(
                "DDQNConfig.fold_constant_channels must be a bool, got "
                f"{self.fold_constant_channels!r}"
            )

    def learning_rate(self, step: int) -> float:
        """Adam's rate after ``step`` environment steps: ``lr``, or with ``lr_end`` the
        linear decay lr + (lr_end - lr) min(1, step / lr_decay_steps)."""
        if self.lr_end is None:
            return self.lr
        return self.lr + (self.lr_end - self.lr) * min(1.0, step / self.lr_decay_steps)

    def epsilon(self, step: int) -> float:
        """Exploration rate after ``step`` environment steps (see :func:`epsilon_at`)."""
        return epsilon_at(step, self.eps_start, self.eps_end, self.eps_decay)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-compatible dict of every field."""
        out = dataclasses.asdict(self)
        if self.replay_binary_channels is not None:
            out["replay_binary_channels"] = list(self.replay_binary_channels)
        out["replay_constant_channels"] = list(self.replay_constant_channels)
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> DDQNConfig:
        """Inverse of :meth:`to_dict`; missing fields take their defaults, except
        ``fold_constant_channels``, False when missing (saved before it existed).

        Raises:
            ValueError: On unknown fields or invalid values.
        """
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"DDQNConfig has no fields {unknown}; known: {sorted(known)}")
        kwargs = dict(data)
        kwargs.setdefault("fold_constant_channels", False)
        if kwargs.get("replay_binary_channels") is not None:
            kwargs["replay_binary_channels"] = tuple(kwargs["replay_binary_channels"])
        if "replay_constant_channels" in kwargs:
            kwargs["replay_constant_channels"] = tuple(kwargs["replay_constant_channels"])
        return cls(**kwargs)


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
    ceilings: torch.Tensor | None = None,
) -> torch.Tensor:
    """Eq. 12: r + gamma (1 - done) Q_target(s', argmax_a Q_online(s', a)).

    Args:
        q_online_next: ``(B, A)`` online-network Q-values of s'.
        q_target_next: ``(B, A)`` target-network Q-values of s'.
        rewards: ``(B,)``.
        dones: ``(B,)``, 1 where s' is terminal.
        gamma: Discount factor.
        ceilings: ``(B,)`` upper bounds on the value of s' (``inf``: none), or None:
            the bootstrap is min(Q_target(s', a*), ceiling) (a deviation from the paper,
            :func:`cap_values`).

    Returns:
        ``(B,)`` targets Y.
    """
    best = q_online_next.argmax(dim=1, keepdim=True)
    next_value = cap_values(q_target_next.gather(1, best).squeeze(1), ceilings)
    return rewards + gamma * (1.0 - dones) * next_value


def cap_values(values: torch.Tensor, ceilings: torch.Tensor | None) -> torch.Tensor:
    """The bootstrap values capped at what s' can still earn: min(values, ceilings)
    element-wise (``inf`` leaves a value unchanged, exactly), or ``values`` for None.

    Where the true value of s' is known to lie below a ceiling (the static task's
    best-so-far reward: what a flight can still gain is at most the map's optimum less
    the best view so far, ``TrainConfig.value_ceiling``), a target above it is an
    overestimate that eq. 12 would otherwise feed back through gamma."""
    return values if ceilings is None else torch.minimum(values, ceilings)


def clipped_double_target(
    q_online_next: torch.Tensor,
    q_target_next: torch.Tensor,
    rewards: torch.Tensor,
    dones: torch.Tensor,
    gamma: float,
    ceilings: torch.Tensor | None = None,
) -> torch.Tensor:
    """r + gamma (1 - done) min(Q_target(s', a*), Q_online(s', a*)), a* = argmax_a
    Q_online(s', a): eq. 12 where the target network values a* below the online one, the
    online network's own maximum where it does not. Shapes and ``ceilings`` as in eq. 12.

    The bootstrap is never above either network's estimate, which damps the
    overestimation that a max over noisy values feeds back through gamma (Fujimoto et al.
    2018 take the minimum over two online critics; DQN has one online/target pair)."""
    # The online network still picks a*; the element-wise minimum is what values it.
    lower = torch.minimum(q_target_next, q_online_next)
    return double_dqn_target(q_online_next, lower, rewards, dones, gamma, ceilings)


def max_target(
    q_target_next: torch.Tensor,
    rewards: torch.Tensor,
    dones: torch.Tensor,
    gamma: float,
    ceilings: torch.Tensor | None = None,
) -> torch.Tensor:
    """Eq. 11: r + gamma (1 - done) max_a Q_target(s', a); shapes and ``ceilings`` as in
    eq. 12."""
    next_value = cap_values(q_target_next.max(dim=1).values, ceilings)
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


def margin_loss(q: torch.Tensor, teacher_actions: torch.Tensor, margin: float) -> torch.Tensor:
    """DQfD's large-margin loss: mean of max_a [Q(s, a) + l(a_T, a)] - Q(s, a_T).

    Args:
        q: ``(B, A)`` online Q-values of s.
        teacher_actions: ``(B,)`` the teacher's actions, -1 where there is none (those
            rows are left out of the mean; all -1 gives 0).
        margin: l(a_T, a) for a != a_T.
    """
    given = teacher_actions >= 0
    labels = teacher_actions.clamp(min=0)
    penalties = torch.full_like(q, margin).scatter_(1, labels.unsqueeze(1), 0.0)
    gap = (q + penalties).max(dim=1).values - q.gather(1, labels.unsqueeze(1)).squeeze(1)
    return (gap * given).sum() / given.sum().clamp(min=1)


def ddqn_loss(
    online: nn.Module, target: nn.Module, batch: ReplaySample, config: DDQNConfig
) -> tuple[torch.Tensor, torch.Tensor]:
    """TD loss of one network on one mini-batch (eq. 9 with the target of eq. 12 or 11,
    its bootstrap capped at the batch's ``ceilings`` where it carries them, less the
    advantage-learning correction with ``advantage_alpha`` > 0), plus
    ``teacher_weight`` x :func:`margin_loss` where the batch carries teacher actions.
    Where the batch carries action masks, the target's argmax (or max) over s' and the
    correction's max over s run over the actions legal there; a mask that allows every
    action changes nothing.

    Returns:
        The scalar loss (differentiable in ``online``'s parameters) and the ``(B,)``
        Q(s, a) values it compared against the targets.
    """
    constant = config.replay_constant_channels if config.fold_constant_channels else ()
    q_all = q_forward(online, batch.obs, constant)
    q_taken = q_all.gather(1, batch.actions.unsqueeze(1)).squeeze(1)
    discount = config.gamma**config.n_step  # the transitions hold n-step returns
    n_actions = q_all.shape[1]
    with torch.no_grad():
        q_target_next = q_forward(target, batch.next_obs, constant)
        if batch.next_masks is not None:
            illegal_next = ~allowed_actions(batch.next_masks, n_actions)
            q_target_next = q_target_next.masked_fill(illegal_next, -math.inf)
        if config.target in ("double", "clipped"):
            q_online_next = q_forward(online, batch.next_obs, constant)
            if batch.next_masks is not None:
                q_online_next = q_online_next.masked_fill(illegal_next, -math.inf)
            rule = double_dqn_target if config.target == "double" else clipped_double_target
            y = rule(
                q_online_next, q_target_next, batch.rewards, batch.dones, discount, batch.ceilings
            )
        else:
            y = max_target(q_target_next, batch.rewards, batch.dones, discount, batch.ceilings)
        if config.advantage_alpha > 0:
            q_target_now = q_forward(target, batch.obs, constant)
            allowed = None if batch.masks is None else allowed_actions(batch.masks, n_actions)
            y = y - advantage_correction(
                q_target_now, batch.actions, config.advantage_alpha, allowed
            )
    loss = td_loss(q_taken, y, config.loss, config.huber_delta)
    if config.teacher_weight > 0 and batch.teacher_actions is not None:
        teacher = margin_loss(q_all, batch.teacher_actions, config.teacher_margin)
        loss = loss + config.teacher_weight * teacher
    return loss, q_taken


def gradient_step(
    online: nn.Module,
    target: nn.Module,
    optimizer: torch.optim.Optimizer,
    batch: ReplaySample,
    config: DDQNConfig,
) -> dict[str, float]:
    """One optimiser step of ``online`` on ``batch`` (no target update).

    Returns:
        ``loss``, ``q_mean`` (mean Q(s, a) of the batch) and ``grad_norm`` (global
        gradient 2-norm before clipping).
    """
    loss, q_taken = ddqn_loss(online, target, batch, config)
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    params = [p for p in online.parameters() if p.grad is not None]
    if config.grad_clip is not None:
        grad_norm = torch.nn.utils.clip_grad_norm_(params, config.grad_clip)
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
