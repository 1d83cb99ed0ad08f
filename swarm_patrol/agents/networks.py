"""Q-networks (paper sec. 3.4, Fig. 4) and a stack of G copies evaluated in one call.

Every network maps a float32 observation batch ``(B, C, 64, 64)`` with values in
``[0, 1]`` to Q-values ``(B, n_actions)``, one per action of DESIGN section 3.

- :class:`PaperQNetwork` is the paper's topology (DESIGN section 8): one 8x8 stride-2
  convolution with 16 filters, two fully connected layers of 1024 and a linear output.
  For C = 2 it has 14,843,932 parameters, 93% of them in the first fully connected
  layer.
- :class:`CpuQNetwork` is our documented deviation for CPU training: two strided
  convolutions shrink the feature map to 32 x 6 x 6 before a 512-unit layer, about
  607k parameters and several times faster per Double-DQN update.
- :class:`QNetworkStack` holds G independent copies of one architecture with their
  parameters stacked along a leading axis, so that all drones' networks (independent
  weights) run as a single ``torch.func.vmap`` call; with G = 1 it is a plain network.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Iterator

import torch
from torch import nn
from torch.func import functional_call, stack_module_state, vmap

OBS_SIZE = 64
"""Height and width of an observation (paper sec. 3.4: 64 x 64 crops)."""

N_ACTIONS = 12
"""Number of discrete actions (DESIGN section 3)."""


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


NETWORKS: dict[str, Callable[[int, int], nn.Module]] = {
    "paper": PaperQNetwork,
    "cpu": CpuQNetwork,
}
"""Registry of Q-network architectures by name (``DDQNConfig.network``)."""


def _check_sizes(in_channels: int, n_actions: int) -> None:
    if not isinstance(in_channels, int) or in_channels < 1:
        raise ValueError(f"in_channels must be an int >= 1, got {in_channels!r}")
    if not isinstance(n_actions, int) or n_actions < 1:
        raise ValueError(f"n_actions must be an int >= 1, got {n_actions!r}")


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
    if name not in NETWORKS:
        raise ValueError(f"network must be one of {sorted(NETWORKS)}, got {name!r}")
    return NETWORKS[name](in_channels, n_actions)


def count_parameters(module: nn.Module) -> int:
    """Number of scalar parameters of ``module``."""
    return sum(p.numel() for p in module.parameters())


class QNetworkStack(nn.Module):
    """G copies of one Q-network architecture, evaluated together.

    The parameters of copy g are slice ``g`` of each stacked tensor in
    :attr:`params`. :meth:`forward` takes ``(G, B, C, 64, 64)`` and returns
    ``(G, B, n_actions)``: copy g sees only batch g. With G > 1 this is one
    ``torch.func.vmap`` over ``functional_call``, so gradients of copy g come only from
    its own batch, and an elementwise optimiser (Adam) on the stacked tensors is
    exactly G independent optimisers.

    Args:
        name: Architecture name in :data:`NETWORKS`.
        in_channels: Observation channels C.
        n_actions: Number of Q-values per copy.
        n_copies: G, the number of independent parameter sets.
    """

    def __init__(self, name: str, in_channels: int, n_actions: int, n_copies: int) -> None:
        super().__init__()
        if not isinstance(n_copies, int) or n_copies < 1:
            raise ValueError(f"n_copies must be an int >= 1, got {n_copies!r}")
        self.name = name
        self.in_channels = in_channels
        self.n_actions = n_actions
        self.n_copies = n_copies
        copies = [make_q_network(name, in_channels, n_actions) for _ in range(n_copies)]
        stacked, _ = stack_module_state(copies)
        self.param_names: list[str] = list(stacked)
        self.params = nn.ParameterList(
            nn.Parameter(stacked[k].detach().clone()) for k in self.param_names
        )
        # A structure-only copy (no storage) that functional_call fills with slices.
        self._skeleton = [copy.deepcopy(copies[0]).to("meta")]

    def named_stacked(self) -> Iterator[tuple[str, nn.Parameter]]:
        """Yield ``(name, stacked tensor)`` in the architecture's parameter order."""
        yield from zip(self.param_names, self.params, strict=True)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Q-values ``(G, B, n_actions)`` of observations ``(G, B, C, 64, 64)``."""
        if obs.dim() != 5 or obs.shape[0] != self.n_copies:
            raise ValueError(
                f"expected observations of shape (G={self.n_copies}, B, C, H, W), "
                f"got {tuple(obs.shape)}"
            )
        skeleton = self._skeleton[0]
        if self.n_copies == 1:
            params = {k: p[0] for k, p in self.named_stacked()}
            return functional_call(skeleton, params, (obs[0],)).unsqueeze(0)
        params = dict(self.named_stacked())
        return vmap(lambda p, x: functional_call(skeleton, p, (x,)))(params, obs)

    def copy_network(self, index: int) -> nn.Module:
        """A standalone ``nn.Module`` holding a copy of network ``index``'s parameters."""
        if not 0 <= index < self.n_copies:
            raise IndexError(f"network index {index} out of range [0, {self.n_copies})")
        net = make_q_network(self.name, self.in_channels, self.n_actions)
        with torch.no_grad():
            state = {k: p[index].detach().clone() for k, p in self.named_stacked()}
        net.load_state_dict(state)
        return net.to(self.params[0].device)
