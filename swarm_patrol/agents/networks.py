"""Q-networks (paper sec. 3.4, Fig. 4) and a stack of G copies evaluated in one call.

Every network maps a float32 observation batch ``(B, C, 64, 64)`` with values in
``[0, 1]`` to Q-values ``(B, n_actions)``, one per action of docs/design.md section 3.

- :class:`PaperQNetwork` is the paper's topology (docs/design.md section 8): one 8x8 stride-2
  convolution with 16 filters, two fully connected layers of 1024 and a linear output.
  For C = 2 it has 14,843,932 parameters, 93% of them in the first fully connected
  layer.
- :class:`CpuQNetwork` is our documented deviation for CPU training: two strided
  convolutions shrink the feature map to 32 x 6 x 6 before a 512-unit layer, about
  607k parameters and several times faster per Double-DQN update.
- :class:`QNetworkStack` holds G independent copies of one architecture with their
  parameters stacked along a leading axis, so that all drones' networks (independent
  weights) run as a single ``torch.func.vmap`` call; with G = 1 it is a plain network.
- :class:`QEnsemble` holds K such stacks and answers with the mean of their Q-values
  (an ensemble of Q-functions, written by :func:`swarm_patrol.agents.ensemble_policies`).
- :func:`q_forward` is the forward pass used by training updates: observation channels
  known to be constant planes (the camera channels of ``observe_camera``) are folded
  into the first convolution's bias instead of being convolved. Same function, same
  parameters and gradients (up to float rounding), fewer operations.
"""

from __future__ import annotations

import copy
from collections.abc import Callable

import torch
import torch.nn.functional as F
from torch import nn
from torch.func import functional_call, vmap

from swarm_patrol.checks import check_choice, check_int

OBS_SIZE = 64
"""Height and width of an observation (paper sec. 3.4: 64 x 64 crops)."""

N_ACTIONS = 12
"""Number of discrete actions (docs/design.md section 3)."""


class PaperQNetwork(nn.Module):
    """The paper's Q-network (sec. 3.4, Fig. 4).

    Conv2d(C, 16, 8, stride 2) - ReLU - Flatten - Linear(16*29*29, 1024) - ReLU -
    Linear(1024, 1024) - ReLU - Linear(1024, n_actions).

    Args:
        in_channels: Observation channels C (2 in the paper).
        n_actions: Number of Q-values produced.
    """

    def __init__(self, in_channels: int = 2, n_actions: int = N_ACTIONS) -> None:
        super().__init__()
        _check_sizes(in_channels, n_actions)
        side = (OBS_SIZE - 8) // 2 + 1  # 29
        self.layers = nn.Sequential(
            nn.Conv2d(in_channels, 16, kernel_size=8, stride=2),
            nn.ReLU(),
            nn.Flatten(),
            nn.Linear(16 * side * side, 1024),
            nn.ReLU(),
            nn.Linear(1024, 1024),
            nn.ReLU(),
            nn.Linear(1024, n_actions),
        )

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Q-values ``(B, n_actions)`` of observations ``(B, C, 64, 64)``."""
        return self.layers(obs)


class CpuQNetwork(nn.Module):
    """A smaller Q-network for CPU training (a documented deviation from the paper).

    Conv2d(C, 16, 8, stride 4) - ReLU - Conv2d(16, 32, 4, stride 2) - ReLU - Flatten -
    Linear(32*6*6, 512) - ReLU - Linear(512, n_actions): 606,780 parameters for C = 2.
    The paper's first fully connected layer (13456 x 1024) dominates its update time on
    CPU; here the feature map is 1,152 values before the first dense layer.

    Args:
        in_channels: Observation channels C.
        n_actions: Number of Q-values produced.
    """

    def __init__(self, in_channels: int = 2, n_actions: int = N_ACTIONS) -> None:
        super().__init__()
        _check_sizes(in_channels, n_actions)
        side1 = (OBS_SIZE - 8) // 4 + 1  # 15
        side2 = (side1 - 4) // 2 + 1  # 6
        self.layers = nn.Sequential(
            nn.Conv2d(in_channels, 16, kernel_size=8, stride=4),
            nn.ReLU(),
            nn.Conv2d(16, 32, kernel_size=4, stride=2),
            nn.ReLU(),
            nn.Flatten(),
            nn.Linear(32 * side2 * side2, 512),
            nn.ReLU(),
            nn.Linear(512, n_actions),
        )

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Q-values ``(B, n_actions)`` of observations ``(B, C, 64, 64)``."""
        return self.layers(obs)


class CpuLayerNormQNetwork(CpuQNetwork):
    """:class:`CpuQNetwork` with a LayerNorm after its 512-unit layer (before the ReLU).

    For learners without a target network (PQN, :mod:`swarm_patrol.agents.pqn`):
    normalising the last hidden layer bounds how far one update can move the
    bootstrapped values the next targets are made of. 1,024 more parameters.
    """

    def __init__(self, in_channels: int = 2, n_actions: int = N_ACTIONS) -> None:
        super().__init__(in_channels, n_actions)
        layers = list(self.layers)
        self.layers = nn.Sequential(*layers[:6], nn.LayerNorm(512), *layers[6:])


NETWORKS: dict[str, Callable[[int, int], nn.Module]] = {
    "paper": PaperQNetwork,
    "cpu": CpuQNetwork,
    "cpu_ln": CpuLayerNormQNetwork,
}
"""Registry of Q-network architectures by name (``DDQNConfig.network``)."""


def _check_sizes(in_channels: int, n_actions: int) -> None:
    check_int("in_channels", in_channels)
    check_int("n_actions", n_actions)


def make_q_network(name: str, in_channels: int, n_actions: int = N_ACTIONS) -> nn.Module:
    """Build a freshly initialised Q-network from the registry.

    Args:
        name: ``"paper"`` (:class:`PaperQNetwork`) or ``"cpu"`` (:class:`CpuQNetwork`).
        in_channels: Observation channels C.
        n_actions: Number of Q-values produced.

    Returns:
        The network, initialised from torch's global random generator.

    Raises:
        ValueError: If ``name`` is not registered.
    """
    check_choice("network", name, sorted(NETWORKS))
    return NETWORKS[name](in_channels, n_actions)


def q_forward(
    net: nn.Module, obs: torch.Tensor, constant_channels: tuple[int, ...] = ()
) -> torch.Tensor:
    """``net(obs)``, computed with the ``constant_channels`` of ``obs`` folded into a bias.

    A channel that holds one value v over the whole plane contributes, at every output
    position of an unpadded convolution, v times the sum of that channel's kernel: a
    per-filter shift, the same everywhere. So the first convolution runs on the other
    channels only and adds ``v @ W_c.sum((2, 3)).T``; gradients reach the same
    parameters with the same values (the kernel of a constant channel gets the same
    gradient at every tap in both forms). The value is read at pixel (0, 0): the caller
    guarantees the planes are constant (the replay memory stores them as one value and
    rejects any other, :class:`~swarm_patrol.agents.replay.ReplayMemory`).

    With no constant channels, or a module that is not a registry network (its first
    layer an unpadded ``nn.Conv2d`` in ``net.layers``), this is exactly ``net(obs)``.

    Args:
        net: A network of :data:`NETWORKS` (or any module, called as is).
        obs: ``(B, C, 64, 64)`` observations.
        constant_channels: Channels of ``obs`` that are constant planes.

    Returns:
        Q-values ``(B, n_actions)``.
    """
    layers = getattr(net, "layers", None)
    first = layers[0] if isinstance(layers, nn.Sequential) and len(layers) > 1 else None
    if (
        not constant_channels
        or not isinstance(first, nn.Conv2d)
        or tuple(first.padding) != (0, 0)
        or first.groups != 1
    ):
        return net(obs)
    n_channels = obs.shape[1]
    constant = sorted(set(constant_channels))
    if any(not 0 <= c < n_channels for c in constant):
        raise ValueError(
            f"constant_channels {list(constant_channels)} out of range [0, {n_channels})"
        )
    spatial = [c for c in range(n_channels) if c not in constant]
    if not spatial:  # nothing left to convolve: no saving to make
        return net(obs)
    weight = first.weight
    if spatial == list(range(len(spatial))):  # the usual layout: constant channels last
        k = len(spatial)
        x, w_spatial = obs[:, :k], weight[:, :k].contiguous()
        values, w_constant = obs[:, k:, 0, 0], weight[:, k:]
    else:
        x, w_spatial = obs[:, spatial], weight[:, spatial]
        values, w_constant = obs[:, constant, 0, 0], weight[:, constant]
    out = F.conv2d(x, w_spatial, first.bias, stride=first.stride, dilation=first.dilation)
    shift = values @ w_constant.sum(dim=(2, 3)).T
    return layers[1:](out + shift[:, :, None, None])


def count_parameters(module: nn.Module) -> int:
    """Number of scalar parameters of ``module``."""
    return sum(p.numel() for p in module.parameters())


class QNetworkStack(nn.Module):
    """G networks of one architecture whose parameters live in stacked tensors.

    Network g is the ordinary module ``networks[g]``; its parameters are views of slice
    ``g`` of the stacked tensors in :attr:`stacked` (``(G, ...)`` per parameter name),
    so an optimiser stepping ``networks[g]`` updates the stack in place. Training runs
    each network as a plain module (faster on CPU than differentiating through
    ``vmap``: grouped-convolution backward is slow there), while :meth:`forward_all`
    evaluates all G networks on their own batches in one ``torch.func.vmap`` call,
    which is how all drones with independent weights act in one forward pass.

    Build the stack on its final device (``device=``): moving it with ``.to()`` would
    copy the parameters and break the sharing between modules and stack.

    Args:
        name: Architecture name in :data:`NETWORKS`.
        in_channels: Observation channels C.
        n_actions: Number of Q-values per network.
        n_copies: G, the number of parameter sets.
        device: Where the parameters live.
    """

    def __init__(
        self,
        name: str,
        in_channels: int,
        n_actions: int,
        n_copies: int,
        device: torch.device | str = "cpu",
    ) -> None:
        super().__init__()
        check_int("n_copies", n_copies)
        self.name = name
        self.in_channels = in_channels
        self.n_actions = n_actions
        self.n_copies = n_copies
        nets = [make_q_network(name, in_channels, n_actions) for _ in range(n_copies)]
        # A structure-only copy (no storage) that functional_call fills with slices.
        self._skeleton = [copy.deepcopy(nets[0]).to("meta")]
        self.param_names: list[str] = [k for k, _ in nets[0].named_parameters()]
        self.stacked: dict[str, torch.Tensor] = {}
        for k in self.param_names:
            stack = torch.stack([dict(n.named_parameters())[k].detach() for n in nets])
            self.stacked[k] = stack.to(device).contiguous()
        for g, net in enumerate(nets):
            for k in self.param_names:
                owner_name, _, leaf = k.rpartition(".")
                owner = net.get_submodule(owner_name)
                setattr(owner, leaf, nn.Parameter(self.stacked[k][g]))
        self.networks = nn.ModuleList(nets)

    def _apply(self, fn: Callable, recurse: bool = True) -> QNetworkStack:
        # .to(), .cuda(), .half() ... would re-allocate the modules' parameters apart
        # from the stacked tensors; refuse rather than silently desynchronise them.
        raise RuntimeError("QNetworkStack cannot be moved or cast; build it with device=...")

    @property
    def device(self) -> torch.device:
        """The device of the parameters."""
        return self.stacked[self.param_names[0]].device

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Alias of :meth:`forward_all`."""
        return self.forward_all(obs)

    def forward_all(self, obs: torch.Tensor) -> torch.Tensor:
        """Q-values ``(G, B, n_actions)`` of observations ``(G, B, C, 64, 64)``.

        Network g sees only ``obs[g]``. Meant for inference (``torch.no_grad``): with
        G > 1 gradients do not reach the networks' parameters.
        """
        if obs.dim() != 5 or obs.shape[0] != self.n_copies:
            raise ValueError(
                f"expected observations of shape (G={self.n_copies}, B, C, H, W), "
                f"got {tuple(obs.shape)}"
            )
        if self.n_copies == 1:
            return self.networks[0](obs[0]).unsqueeze(0)
        skeleton = self._skeleton[0]
        return vmap(lambda p, x: functional_call(skeleton, p, (x,)))(self.stacked, obs)

    def forward_drones(self, obs: torch.Tensor) -> torch.Tensor:
        """Q-values ``(E, N, n_actions)`` of ``(E, N, C, 64, 64)`` observations of drones.

        With one network (shared weights) it acts for every drone of every copy, in one
        batch of E x N, whatever N is; with G networks (independent weights) N must be
        G and network g sees drone g of every copy. Meant for inference, like
        :meth:`forward_all`.
        """
        if obs.dim() != 5:
            raise ValueError(
                f"expected observations of shape (E, N, C, H, W), got {tuple(obs.shape)}"
            )
        e, n = obs.shape[:2]
        if self.n_copies == 1:
            return self.forward_all(obs.reshape(1, e * n, *obs.shape[2:])).reshape(e, n, -1)
        if n != self.n_copies:
            raise ValueError(
                f"{self.n_copies} networks (independent weights) cannot act for {n} drones"
            )
        return self.forward_all(obs.transpose(0, 1)).transpose(0, 1)

    @torch.no_grad()
    def copy_from(self, other: QNetworkStack) -> None:
        """Set every parameter to ``other``'s (same architecture and G)."""
        self._check_compatible(other)
        for k in self.param_names:
            self.stacked[k].copy_(other.stacked[k])

    def _check_compatible(self, other: QNetworkStack) -> None:
        if (other.name, other.n_copies, other.param_names) != (
            self.name,
            self.n_copies,
            self.param_names,
        ):
            raise ValueError(
                f"incompatible stacks: {other.name!r} x {other.n_copies} "
                f"vs {self.name!r} x {self.n_copies}"
            )

    def stacked_state(self) -> dict[str, torch.Tensor]:
        """Detached clones of the stacked tensors, keyed by parameter name."""
        return {k: v.detach().clone() for k, v in self.stacked.items()}

    @torch.no_grad()
    def load_stacked_state(self, state: dict[str, torch.Tensor]) -> None:
        """Copy stacked tensors (as from :meth:`stacked_state`) into the stack in place.

        Raises:
            ValueError: If names or shapes do not match this stack.
        """
        if set(state) != set(self.param_names):
            raise ValueError(f"stacked parameters {sorted(state)} do not match {self.param_names}")
        for k in self.param_names:
            if tuple(state[k].shape) != tuple(self.stacked[k].shape):
                raise ValueError(
                    f"parameter {k!r} has shape {tuple(state[k].shape)}, "
                    f"expected {tuple(self.stacked[k].shape)}"
                )
            self.stacked[k].copy_(state[k])

    def copy_network(self, index: int) -> nn.Module:
        """A standalone ``nn.Module`` holding a copy of network ``index``'s parameters."""
        if not 0 <= index < self.n_copies:
            raise IndexError(f"network index {index} out of range [0, {self.n_copies})")
        net = make_q_network(self.name, self.in_channels, self.n_actions)
        net.load_state_dict({k: v[index].detach().clone() for k, v in self.stacked.items()})
        return net.to(self.device)


class QEnsemble(nn.Module):
    """K stacks of one structure acting as one: their Q-values are averaged.

    Each member is a :class:`QNetworkStack` of the same architecture, channels, actions
    and G (one network per drone for independent weights, one for shared ones);
    :meth:`forward_drones` and :meth:`forward_all` return the mean of the members'
    Q-values, so a greedy policy on them takes the argmax of the mean (an ensemble of
    Q-functions; the networks are not changed). Meant for inference.

    Raises:
        ValueError: If ``members`` is empty or its stacks differ in structure.
    """

    def __init__(self, members: list[QNetworkStack]) -> None:
        super().__init__()
        if not members:
            raise ValueError("an ensemble needs at least one member")
        first = members[0]
        for g, member in enumerate(members[1:], start=1):
            mine = (first.name, first.in_channels, first.n_actions, first.n_copies)
            theirs = (member.name, member.in_channels, member.n_actions, member.n_copies)
            if theirs != mine:
                raise ValueError(
                    f"ensemble member {g} is (network, channels, actions, copies) {theirs}, "
                    f"member 0 {mine}"
                )
        self.members = nn.ModuleList(members)
        self.name = first.name
        self.in_channels = first.in_channels
        self.n_actions = first.n_actions
        self.n_copies = first.n_copies

    def _apply(self, fn: Callable, recurse: bool = True) -> QEnsemble:
        raise RuntimeError("QEnsemble cannot be moved or cast; build its members with device=...")

    @property
    def device(self) -> torch.device:
        """The device of the parameters."""
        return self.members[0].device

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Alias of :meth:`forward_all`."""
        return self.forward_all(obs)

    def forward_all(self, obs: torch.Tensor) -> torch.Tensor:
        """The members' mean of :meth:`QNetworkStack.forward_all`."""
        return torch.stack([m.forward_all(obs) for m in self.members]).mean(dim=0)

    def forward_drones(self, obs: torch.Tensor) -> torch.Tensor:
        """The members' mean of :meth:`QNetworkStack.forward_drones`."""
        return torch.stack([m.forward_drones(obs) for m in self.members]).mean(dim=0)
