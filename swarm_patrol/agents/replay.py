"""Uniform replay memory with compact observation storage (paper sec. 2.1).

The paper samples DQN mini-batches "from the replay memory with a uniform
distribution"; so does :meth:`ReplayMemory.sample` (with replacement, from its own
seeded ``numpy.random.Generator``).

Storage. An observation is ``(C, 64, 64)`` float32 (docs/design.md section 7): channel 0 the
relevance map scaled into ``[0, 1]``, the other channels binary footprint masks. Stored
as float32, 100,000 transitions with both observations would take 6.6 GB. Here:

- *dense* channels (by default channel 0) are stored as float16. On ``[0, 1]`` the
  rounding error is at most 2**-12 (about 2.4e-4) absolute and 2**-11 relative for
  values >= 2**-14, and at most 2**-25 absolute below: far under any difference
  that matters to a Q-network (the map itself is a normalised density).
- *binary* channels (by default every channel but 0 and the constant ones) are
  bit-packed, 512 bytes for 64 x 64; :meth:`ReplayMemory.add` rejects values other than
  0 and 1 in them so nothing is silently thresholded.
- *constant* channels (none by default; the camera channels of ``observe_camera``) hold
  one value over the whole plane and are stored as that one float32;
  :meth:`ReplayMemory.add` rejects a plane that is not constant.

Both ``obs`` and ``next_obs`` are stored (no cross-references between transitions),
so any order of adds from any number of drones and environment copies is correct:
about 8.7 kB per observation, 1.74 GB for 100,000 transitions at C = 2.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np
import torch

from swarm_patrol.checks import check_int


class ReplaySample(NamedTuple):
    """A mini-batch of transitions (s, a, r, s', done) as torch tensors.

    Attributes:
        obs: float32 ``(B, C, H, W)``.
        actions: int64 ``(B,)``.
        rewards: float32 ``(B,)``.
        next_obs: float32 ``(B, C, H, W)``.
        dones: float32 ``(B,)``, 1.0 where s' is terminal (no bootstrap).
        masks, next_masks: int64 ``(B,)`` bit fields of the actions legal in s and in s'
            (bit a set: action a is allowed; :data:`ALL_ACTIONS` where none was given);
            None for batches built by hand.
    """

    obs: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor
    next_obs: torch.Tensor
    dones: torch.Tensor
    masks: torch.Tensor | None = None
    next_masks: torch.Tensor | None = None


#: The most actions a bit field describes.
MAX_ACTIONS = 16
#: The bit field of a state where every action is legal (up to 16 actions).
ALL_ACTIONS = 0xFFFF


def mask_bits(masks: np.ndarray) -> np.ndarray:
    """``(..., A)`` 0/1 action masks (A <= 16) as uint16 bit fields ``(...)``, bit a for
    action a."""
    masks = np.asarray(masks)
    if masks.shape[-1] > MAX_ACTIONS:
        raise ValueError(f"action masks hold at most {MAX_ACTIONS} actions, got {masks.shape[-1]}")
    weights = (1 << np.arange(masks.shape[-1])).astype(np.uint16)
    return (masks.astype(bool).astype(np.uint16) * weights).sum(axis=-1).astype(np.uint16)


def allowed_actions(bits: torch.Tensor, n_actions: int) -> torch.Tensor:
    """``(B, n_actions)`` bool: which actions bit fields ``bits (B,)`` allow."""
    shifts = torch.arange(n_actions, device=bits.device)
    return ((bits.unsqueeze(1) >> shifts) & 1).bool()


class Transitions(NamedTuple):
    """Checked transitions as numpy arrays over leading axes L (what
    :func:`check_transitions` returns and :meth:`ReplayMemory.add_checked` stores).

    Attributes:
        obs, next_obs: ``(*L, C, H, W)`` observations s and s'.
        actions: ``(*L,)`` integer actions a.
        rewards: float32 ``(*L,)`` finite rewards r.
        dones: ``(*L,)`` true where s' is terminal.
        masks, next_masks: ``(*L,)`` bit fields of the actions legal in s and s'.
    """

    obs: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    next_obs: np.ndarray
    dones: np.ndarray
    masks: np.ndarray
    next_masks: np.ndarray

    def map(self, fn: Callable[[np.ndarray], np.ndarray]) -> Transitions:
        """``fn`` applied to every array (to index or reshape the leading axes)."""
        return Transitions(*(fn(arr) for arr in self))


def check_transitions(
    obs: np.ndarray,
    actions: np.ndarray,
    rewards: np.ndarray,
    next_obs: np.ndarray,
    dones: np.ndarray,
    masks: np.ndarray | None,
    next_masks: np.ndarray | None,
    obs_shape: tuple[int, int, int],
    n_actions: int = MAX_ACTIONS,
) -> Transitions:
    """Check transitions whose leading axes L are those of ``obs (*L, *obs_shape)``.

    Args:
        obs, next_obs: ``(*L, C, H, W)``.
        actions: ``(*L,)`` integers in ``[0, n_actions)``.
        rewards: ``(*L,)`` finite as float32.
        dones: ``(*L,)``.
        masks, next_masks: ``(*L,)`` bit fields (:func:`mask_bits`), each allowing at
            least one action; None: every action.
        obs_shape: ``(C, H, W)`` of one observation.
        n_actions: Number of actions.

    Raises:
        ValueError: Naming the array whose shape, type or values are wrong.
    """
    obs = np.asarray(obs)
    if obs.ndim < 4 or obs.shape[-3:] != tuple(obs_shape):
        raise ValueError(f"obs must have shape (M, *{tuple(obs_shape)}), got {obs.shape}")
    lead = obs.shape[:-3]
    bits = [
        np.full(lead, ALL_ACTIONS, dtype=np.uint16) if given is None else np.asarray(given)
        for given in (masks, next_masks)
    ]
    out = Transitions(
        obs=obs,
        actions=np.asarray(actions),
        rewards=np.asarray(rewards, dtype=np.float32),
        next_obs=np.asarray(next_obs),
        dones=np.asarray(dones),
        masks=bits[0],
        next_masks=bits[1],
    )
    for name, arr in zip(Transitions._fields[1:], out[1:], strict=True):
        shape = (*lead, *obs_shape) if name == "next_obs" else lead
        if arr.shape != shape:
            raise ValueError(
                f"{name} must have shape {shape} (the leading axes of obs {obs.shape}), "
                f"got {arr.shape}"
            )
    _check_values(out, n_actions)
    return out


def _check_values(batch: Transitions, n_actions: int) -> None:
    """The value checks of :func:`check_transitions` (shapes already checked)."""
    actions = batch.actions
    if not np.issubdtype(actions.dtype, np.integer):
        raise ValueError(f"actions must be integers in [0, {n_actions}), got {actions.dtype}")
    if actions.size and (actions.min() < 0 or actions.max() >= n_actions):
        raise ValueError(
            f"actions must be integers in [0, {n_actions}), got values in "
            f"[{actions.min()}, {actions.max()}]"
        )
    if not np.isfinite(batch.rewards).all():
        raise ValueError("rewards must be finite (as float32)")
    for name, state, field in (("masks", "s", batch.masks), ("next_masks", "s'", batch.next_masks)):
        if field.size and (
            not np.issubdtype(field.dtype, np.integer)
            or field.min() < 1
            or field.max() > ALL_ACTIONS
        ):
            raise ValueError(
                f"{name} (the actions legal in {state}) must be bit fields in "
                f"[1, {ALL_ACTIONS}]: at least one legal action each"
            )


def check_channels(name: str, channels: Sequence[int], n_channels: int) -> list[int]:
    """``channels`` sorted without repeats, checked to be ints in ``[0, n_channels)``."""
    values = list(channels) if isinstance(channels, (Sequence, np.ndarray)) else None
    if (
        values is None
        or isinstance(channels, str)
        or not all(isinstance(c, (int, np.integer)) and not isinstance(c, bool) for c in values)
        or any(not 0 <= c < n_channels for c in values)
    ):
        raise ValueError(f"{name} must be ints in [0, {n_channels}), got {channels!r}")
    return sorted({int(c) for c in values})


class ReplayMemory:
    """A fixed-capacity ring buffer of transitions, sampled uniformly.

    Args:
        capacity: Maximum number of transitions; the oldest are overwritten.
        obs_shape: ``(C, H, W)`` of one observation.
        binary_channels: Channels stored as packed bits (values must be exactly 0 or
            1). ``None`` means every channel except channel 0 and the constant ones.
        seed: Seed of the sampling generator.
        constant_channels: Channels whose plane is one value, stored as that value.
        n_actions: Number of actions, at most :data:`MAX_ACTIONS`; :meth:`add` refuses
            actions outside ``[0, n_actions)``.
    """

    def __init__(
        self,
        capacity: int,
        obs_shape: Sequence[int] = (2, 64, 64),
        binary_channels: Sequence[int] | None = None,
        seed: int | None = None,
        constant_channels: Sequence[int] = (),
        n_actions: int = MAX_ACTIONS,
    ) -> None:
        check_int("capacity", capacity)
        obs_shape = tuple(int(v) for v in obs_shape)
        if len(obs_shape) != 3 or min(obs_shape) < 1:
            raise ValueError(f"obs_shape must be (C, H, W) with sizes >= 1, got {obs_shape}")
        n_channels, height, width = obs_shape
        check_int("n_actions", n_actions, 1, MAX_ACTIONS)
        constant = check_channels("constant_channels", constant_channels, n_channels)
        if binary_channels is None:
            binary_channels = [c for c in range(1, n_channels) if c not in constant]
        binary = check_channels("binary_channels", binary_channels, n_channels)
        if set(binary) & set(constant):
            raise ValueError(
                f"channels {sorted(set(binary) & set(constant))} cannot be both binary and constant"
            )
        self.capacity = int(capacity)
        self.n_actions = n_actions
        self.obs_shape: tuple[int, int, int] = obs_shape
        self.binary_channels: tuple[int, ...] = tuple(binary)
        self.constant_channels: tuple[int, ...] = tuple(constant)
        self.dense_channels: tuple[int, ...] = tuple(
            c for c in range(n_channels) if c not in binary and c not in constant
        )
        self._n_pixels = height * width
        self._n_bytes = (self._n_pixels + 7) // 8
        cap, nd, nb = self.capacity, len(self.dense_channels), len(self.binary_channels)
        self._obs_dense = np.zeros((cap, nd, height, width), dtype=np.float16)
        self._next_dense = np.zeros((cap, nd, height, width), dtype=np.float16)
        self._obs_bits = np.zeros((cap, nb, self._n_bytes), dtype=np.uint8)
        self._next_bits = np.zeros((cap, nb, self._n_bytes), dtype=np.uint8)
        self._obs_const = np.zeros((cap, len(constant)), dtype=np.float32)
        self._next_const = np.zeros((cap, len(constant)), dtype=np.float32)
        self._actions = np.zeros(cap, dtype=np.int64)
        self._rewards = np.zeros(cap, dtype=np.float32)
        self._dones = np.zeros(cap, dtype=np.uint8)
        self._masks = np.full(cap, ALL_ACTIONS, dtype=np.uint16)
        self._next_masks = np.full(cap, ALL_ACTIONS, dtype=np.uint16)
        self._pos = 0
        self._size = 0
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return self._size

    @property
    def nbytes(self) -> int:
        """Bytes of all arrays the memory allocated (its whole capacity)."""
        return sum(a.nbytes for a in self._arrays().values())

    def _arrays(self) -> dict[str, np.ndarray]:
        return {
            "obs_dense": self._obs_dense,
            "next_dense": self._next_dense,
            "obs_bits": self._obs_bits,
            "next_bits": self._next_bits,
            "obs_const": self._obs_const,
            "next_const": self._next_const,
            "actions": self._actions,
            "rewards": self._rewards,
            "dones": self._dones,
            "masks": self._masks,
            "next_masks": self._next_masks,
        }

    def _encode(self, obs: np.ndarray, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        planes = obs[:, self.constant_channels].reshape(obs.shape[0], -1, self._n_pixels)
        constant = planes[..., 0].astype(np.float32)
        if planes.size and np.any(planes != planes[..., :1]):
            raise ValueError(
                f"{name}: channels {list(self.constant_channels)} are stored as one value "
                "each and must be constant over the plane"
            )
        dense = obs[:, self.dense_channels].astype(np.float16)
        if not np.isfinite(dense).all():
            raise ValueError(f"{name}: dense channels must be finite and within float16 range")
        binary = obs[:, self.binary_channels]
        if binary.size and np.any((binary != 0) & (binary != 1)):
            raise ValueError(
                f"{name}: channels {list(self.binary_channels)} are stored as bits and "
                "must hold only 0 and 1; pass binary_channels=() (or the right list) to "
                "store other channels as float16"
            )
        flat = binary.reshape(binary.shape[0], binary.shape[1], self._n_pixels)
        bits = np.packbits(flat.astype(np.uint8), axis=-1)
        return dense, bits, constant

    def add(
        self,
        obs: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        next_obs: np.ndarray,
        dones: np.ndarray,
        masks: np.ndarray | None = None,
        next_masks: np.ndarray | None = None,
    ) -> None:
        """Store M transitions given as arrays with leading axis M.

        Args:
            obs: ``(M, C, H, W)`` observations s.
            actions: ``(M,)`` integer actions a in ``[0, n_actions)``.
            rewards: ``(M,)`` rewards r.
            next_obs: ``(M, C, H, W)`` next observations s' (for a final step, the
                real last observation, not the reset one).
            dones: ``(M,)`` true where s' is terminal. Pass terminations, not time-limit
                truncations: a truncated episode still bootstraps from s'.
            masks, next_masks: ``(M,)`` bit fields (:func:`mask_bits`) of the actions
                legal in s and in s', each allowing at least one; None: every action.

        Raises:
            ValueError: Naming the array that is wrong (:func:`check_transitions`).
        """
        shape, n_actions = self.obs_shape, self.n_actions
        checked = check_transitions(
            obs, actions, rewards, next_obs, dones, masks, next_masks, shape, n_actions
        )
        self.add_checked(checked)

    def add_checked(self, transitions: Transitions) -> None:
        """Store what :func:`check_transitions` returned for this memory's observation
        shape, with one leading axis M.

        Raises:
            ValueError: If there is not exactly one leading axis, or an observation's
                binary, constant or dense channels hold values they cannot be stored as.
        """
        if transitions.actions.ndim != 1:
            raise ValueError(
                f"transitions must have one leading axis (M, ...), got {transitions.actions.shape}"
            )
        m = transitions.actions.shape[0]
        if m == 0:
            return
        if m > self.capacity:  # only the newest `capacity` survive anyway
            transitions = transitions.map(lambda arr: arr[-self.capacity :])
            m = self.capacity
        obs_dense, obs_bits, obs_const = self._encode(transitions.obs, "obs")
        next_dense, next_bits, next_const = self._encode(transitions.next_obs, "next_obs")
        idx = (self._pos + np.arange(m)) % self.capacity
        self._obs_dense[idx] = obs_dense
        self._next_dense[idx] = next_dense
        self._obs_bits[idx] = obs_bits
        self._next_bits[idx] = next_bits
        self._obs_const[idx] = obs_const
        self._next_const[idx] = next_const
        self._actions[idx] = transitions.actions
        self._rewards[idx] = transitions.rewards
        self._dones[idx] = transitions.dones.astype(bool)
        self._masks[idx] = transitions.masks
        self._next_masks[idx] = transitions.next_masks
        self._pos = int((self._pos + m) % self.capacity)
        self._size = min(self._size + m, self.capacity)

    def _decode(self, dense: np.ndarray, bits: np.ndarray, constant: np.ndarray) -> torch.Tensor:
        # torch's half-to-float and uint8-to-float copies are vectorised (F16C, AVX2);
        # numpy's float16 casts are about 3x slower here. Both are exact.
        n = dense.shape[0]
        out = torch.empty((n, *self.obs_shape), dtype=torch.float32)
        dense_t = torch.from_numpy(dense)
        for j, c in enumerate(self.dense_channels):
            out[:, c].copy_(dense_t[:, j])
        if self.constant_channels:
            constant_t = torch.from_numpy(constant)
            for j, c in enumerate(self.constant_channels):
                out[:, c].copy_(constant_t[:, j, None, None].expand(n, *self.obs_shape[1:]))
        if self.binary_channels:
            unpacked = np.unpackbits(bits, axis=-1, count=self._n_pixels)
            planes = torch.from_numpy(unpacked).view(n, len(self.binary_channels), -1)
            for j, c in enumerate(self.binary_channels):
                out[:, c].view(n, -1).copy_(planes[:, j])
        return out

    def get(self, indices: np.ndarray, device: torch.device | str = "cpu") -> ReplaySample:
        """The transitions at ring-buffer ``indices`` (each < ``len(self)``)."""
        idx = np.asarray(indices, dtype=np.int64)
        if idx.size and (idx.min() < 0 or idx.max() >= self._size):
            raise IndexError(f"indices must lie in [0, {self._size})")
        obs = self._decode(self._obs_dense[idx], self._obs_bits[idx], self._obs_const[idx])
        next_obs = self._decode(self._next_dense[idx], self._next_bits[idx], self._next_const[idx])
        return ReplaySample(
            obs=obs.to(device),
            actions=torch.from_numpy(self._actions[idx]).to(device),
            rewards=torch.from_numpy(self._rewards[idx]).to(device),
            next_obs=next_obs.to(device),
            dones=torch.from_numpy(self._dones[idx].astype(np.float32)).to(device),
            masks=torch.from_numpy(self._masks[idx].astype(np.int64)).to(device),
            next_masks=torch.from_numpy(self._next_masks[idx].astype(np.int64)).to(device),
        )

    def sample(self, batch_size: int, device: torch.device | str = "cpu") -> ReplaySample:
        """Draw ``batch_size`` transitions uniformly, with replacement.

        Raises:
            ValueError: If the memory is empty or ``batch_size`` < 1.
        """
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        if self._size == 0:
            raise ValueError("cannot sample from an empty replay memory")
        return self.get(self.rng.integers(0, self._size, size=batch_size), device)

    def state_dict(self) -> dict[str, Any]:
        """Contents, position and generator state; torch-serialisable (weights_only)."""
        n = self._size
        return {
            "capacity": self.capacity,
            "obs_shape": list(self.obs_shape),
            "binary_channels": list(self.binary_channels),
            "constant_channels": list(self.constant_channels),
            "pos": self._pos,
            "size": n,
            "rng": self.rng.bit_generator.state,
            "arrays": {k: torch.from_numpy(a[:n].copy()) for k, a in self._arrays().items()},
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` returned (same capacity and layout).

        Raises:
            ValueError: If capacity, observation shape or binary channels differ.
        """
        layout = (
            state["capacity"],
            tuple(state["obs_shape"]),
            tuple(state["binary_channels"]),
            tuple(state.get("constant_channels", ())),
        )
        mine = (self.capacity, self.obs_shape, self.binary_channels, self.constant_channels)
        if layout != mine:
            raise ValueError(
                "replay layout (capacity, obs_shape, binary_channels, constant_channels) = "
                f"{layout} does not match {mine}"
            )
        n = int(state["size"])
        for k, a in self._arrays().items():
            if k in state["arrays"]:
                a[:n] = state["arrays"][k].numpy()
            elif k in ("masks", "next_masks"):  # saved before the masks were stored
                a[:n] = ALL_ACTIONS
        self._size = n
        self._pos = int(state["pos"])
        self.rng.bit_generator.state = state["rng"]
