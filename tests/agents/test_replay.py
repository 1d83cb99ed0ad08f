"""Uniform replay memory (paper sec. 2.1) with compact storage."""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch

from swarm_patrol.agents.replay import (
    ALL_ACTIONS,
    ReplayMemory,
    ReplaySample,
    allowed_actions,
    mask_bits,
)


def _obs(m: int, rng: np.random.Generator, channels: int = 2) -> np.ndarray:
    obs = rng.random((m, channels, 64, 64), dtype=np.float32)
    obs[:, 1:] = obs[:, 1:] > 0.5
    return obs


def test_100k_transitions_fit_in_2_gb() -> None:
    memory = ReplayMemory(100_000, (2, 64, 64))
    assert memory.nbytes <= 2_000_000_000
    # Every allocated array is counted: the dense/bit stores dominate.
    per_obs = 64 * 64 * 2 + 64 * 64 // 8
    assert memory.nbytes >= 2 * 100_000 * per_obs


def test_float16_precision_and_exact_masks() -> None:
    rng = np.random.default_rng(0)
    obs = _obs(64, rng)
    obs[:, 0, 0, :8] = [0.0, 1.0, 1e-7, 3e-5, 1e-3, 0.3337, 0.999, 0.5]
    memory = ReplayMemory(64, (2, 64, 64), seed=0)
    memory.add(obs, np.zeros(64, dtype=np.int64), np.zeros(64), obs, np.zeros(64))
    back = memory.get(np.arange(64)).obs.numpy()
    err = np.abs(back[:, 0] - obs[:, 0])
    big = obs[:, 0] >= 2.0**-14
    assert np.all(err[big] <= obs[:, 0][big] * 2.0**-11)
    assert np.all(err[~big] <= 2.0**-25)
    assert np.array_equal(back[:, 1], obs[:, 1])
    assert back[0, 0, 0, 0] == 0.0 and back[0, 0, 0, 1] == 1.0


def test_rejects_non_binary_mask_values_unless_told() -> None:
    obs = np.full((1, 2, 64, 64), 0.5, dtype=np.float32)
    args = (np.zeros(1, dtype=np.int64), np.zeros(1), obs, np.zeros(1))
    with pytest.raises(ValueError, match="only 0 and 1"):
        ReplayMemory(4).add(obs, *args)
    memory = ReplayMemory(4, binary_channels=())
    memory.add(obs, *args)
    assert memory.get(np.array([0])).obs[0, 1, 3, 3].item() == 0.5


def test_shape_errors_are_clear() -> None:
    memory = ReplayMemory(4)
    obs = np.zeros((2, 2, 64, 64), dtype=np.float32)
    with pytest.raises(ValueError, match="actions must have shape"):
        memory.add(obs, np.zeros(3, dtype=np.int64), np.zeros(2), obs, np.zeros(2))
    with pytest.raises(ValueError, match="empty"):
        memory.sample(2)


def test_sample_types_and_seeded_reproducibility() -> None:
    rng = np.random.default_rng(1)
    memories = [ReplayMemory(100, seed=7), ReplayMemory(100, seed=7)]
    obs, next_obs = _obs(30, rng), _obs(30, rng)
    actions, rewards, dones = rng.integers(0, 12, 30), rng.random(30), rng.random(30) < 0.5
    for memory in memories:
        memory.add(obs, actions, rewards, next_obs, dones)
    a, b = memories[0].sample(16), memories[1].sample(16)
    assert isinstance(a, ReplaySample)
    assert a.obs.dtype == torch.float32 and a.obs.shape == (16, 2, 64, 64)
    assert a.actions.dtype == torch.int64 and a.dones.dtype == torch.float32
    for x, y in zip(a, b, strict=True):
        assert torch.equal(x, y)


def test_ring_buffer_keeps_the_newest() -> None:
    memory = ReplayMemory(10, seed=0)
    for t in range(25):
        obs = np.zeros((1, 2, 64, 64), dtype=np.float32)
        obs[0, 0] = t / 1024
        memory.add(obs, np.array([t % 12]), np.array([t]), obs, np.array([0]))
    assert len(memory) == 10
    rewards = sorted(memory.get(np.arange(10)).rewards.tolist())
    assert rewards == list(range(15, 25))


def test_state_dict_round_trip_via_weights_only() -> None:
    rng = np.random.default_rng(2)
    memory = ReplayMemory(50, seed=3)
    obs = _obs(20, rng)
    memory.add(obs, rng.integers(0, 12, 20), rng.random(20), obs, rng.random(20) < 0.5)
    buf = io.BytesIO()
    torch.save(memory.state_dict(), buf)
    buf.seek(0)
    clone = ReplayMemory(50, seed=99)
    clone.load_state_dict(torch.load(buf, weights_only=True))
    for x, y in zip(memory.sample(8), clone.sample(8), strict=True):
        assert torch.equal(x, y)
    with pytest.raises(ValueError, match="layout"):
        ReplayMemory(51).load_state_dict(memory.state_dict())


def test_constant_channels_store_one_exact_value_per_plane() -> None:
    rng = np.random.default_rng(5)
    obs = _obs(6, rng, channels=5)  # 0 dense, 1 binary, 2-4 constant planes
    values = rng.random((6, 3), dtype=np.float32)
    obs[:, 2:] = values[:, :, None, None]
    memory = ReplayMemory(10, (5, 64, 64), constant_channels=(2, 3, 4), seed=0)
    assert memory.binary_channels == (1,) and memory.dense_channels == (0,)
    # Three float32 per observation instead of three 64 x 64 float16 planes.
    plain = ReplayMemory(10, (5, 64, 64), binary_channels=(1,), seed=0)
    assert plain.nbytes - memory.nbytes == 10 * 2 * 3 * (64 * 64 * 2 - 4)
    memory.add(obs, np.arange(6), np.zeros(6), obs[::-1].copy(), np.zeros(6))
    batch = memory.get(np.arange(6))
    assert torch.equal(batch.obs[:, 2:], torch.from_numpy(obs[:, 2:]))  # bit for bit
    assert torch.equal(batch.next_obs[:, 2:], torch.from_numpy(obs[::-1, 2:].copy()))
    assert torch.equal(batch.obs[:, 1], torch.from_numpy(obs[:, 1]))
    # A plane that varies is refused, not averaged.
    bad = obs.copy()
    bad[0, 3, 5, 5] += 0.5
    with pytest.raises(ValueError, match=r"channels \[2, 3, 4\] .* constant"):
        memory.add(bad, np.arange(6), np.zeros(6), obs, np.zeros(6))
    with pytest.raises(ValueError, match="both binary and constant"):
        ReplayMemory(10, (5, 64, 64), binary_channels=(1, 2), constant_channels=(2,))
    # The layout is part of the saved state.
    clone = ReplayMemory(10, (5, 64, 64), constant_channels=(2, 3, 4), seed=1)
    clone.load_state_dict(memory.state_dict())
    assert torch.equal(clone.get(np.arange(6)).obs, batch.obs)
    with pytest.raises(ValueError, match="layout"):
        plain.load_state_dict(memory.state_dict())


def test_interleaved_layout_decodes_every_channel_in_place() -> None:
    """observe_base's layout: dense channels 0 and 2 around a binary 1, constants 3-5.
    Each plane comes back where it went in: dense ones as their float16 rounding, the
    others bit for bit."""
    rng = np.random.default_rng(8)
    obs = rng.random((7, 6, 64, 64), dtype=np.float32)
    obs[:, 1] = obs[:, 1] > 0.6
    obs[:, 3:] = rng.random((7, 3, 1, 1), dtype=np.float32)
    memory = ReplayMemory(16, (6, 64, 64), binary_channels=(1,), constant_channels=(3, 4, 5))
    assert memory.dense_channels == (0, 2)
    nxt = obs[::-1].copy()
    memory.add(obs, np.arange(7), np.zeros(7), nxt, np.zeros(7))
    order = np.array([6, 0, 3, 3])
    batch = memory.get(order)
    for got, want in ((batch.obs, obs[order]), (batch.next_obs, nxt[order])):
        assert got.dtype == torch.float32 and got.shape == (4, 6, 64, 64)
        rounded = want.copy()
        rounded[:, (0, 2)] = want[:, (0, 2)].astype(np.float16).astype(np.float32)
        np.testing.assert_array_equal(got.numpy(), rounded)
        assert not np.array_equal(rounded[:, 0], rounded[:, 2])  # the planes differ


def test_action_masks_are_stored_default_to_every_action_and_survive_a_round_trip() -> None:
    rng = np.random.default_rng(6)
    memory = ReplayMemory(4, seed=0)
    obs = _obs(3, rng)
    legal = np.array([[1, 0, 1], [0, 1, 1], [1, 1, 1]])
    memory.add(obs, np.array([0, 1, 2]), np.zeros(3), obs, np.zeros(3),
               masks=mask_bits(legal), next_masks=mask_bits(legal[::-1]))  # fmt: skip
    memory.add(obs[:1], np.array([0]), np.zeros(1), obs[:1], np.zeros(1))
    got = memory.get(np.arange(4))
    assert got.masks.tolist() == [0b101, 0b110, 0b111, ALL_ACTIONS]
    assert got.next_masks.tolist() == [0b111, 0b110, 0b101, ALL_ACTIONS]
    assert allowed_actions(got.masks, 3).tolist() == [*legal.astype(bool).tolist(), [True] * 3]
    state = memory.state_dict()
    clone = ReplayMemory(4, seed=0)
    clone.load_state_dict(state)
    assert clone.get(np.arange(4)).next_masks.tolist() == got.next_masks.tolist()
    # A memory saved before the columns existed loads with every action legal.
    del state["arrays"]["masks"], state["arrays"]["next_masks"]
    old = ReplayMemory(4, seed=0)
    old.load_state_dict(state)
    assert old.get(np.arange(4)).masks.tolist() == [ALL_ACTIONS] * 4
    with pytest.raises(ValueError, match="at least one legal action"):
        memory.add(obs[:1], np.array([0]), np.zeros(1), obs[:1], np.zeros(1), masks=np.array([0]))
    with pytest.raises(ValueError, match="at most 16 actions"):
        mask_bits(np.ones((1, 17)))


def test_layout_and_action_count_errors_name_the_argument() -> None:
    for kwargs, match in (
        ({"constant_channels": (2,)}, r"constant_channels must be ints in \[0, 2\), got \(2,\)"),
        ({"constant_channels": "1"}, r"constant_channels must be ints in \[0, 2\)"),
        ({"binary_channels": (1.0,)}, r"binary_channels must be ints in \[0, 2\)"),
        ({"binary_channels": (True,)}, r"binary_channels must be ints"),
        ({"n_actions": 17}, r"n_actions must be an int in \[1, 16\], got 17"),
        ({"n_actions": 0}, r"n_actions must be an int in \[1, 16\], got 0"),
    ):
        with pytest.raises(ValueError, match=match):
            ReplayMemory(4, **kwargs)
    # Actions are checked against the memory's own action count.
    memory = ReplayMemory(4, n_actions=3)
    obs = np.zeros((2, 2, 64, 64), dtype=np.float32)
    memory.add(obs, np.array([0, 2]), np.zeros(2), obs, np.zeros(2))
    with pytest.raises(ValueError, match=r"actions must be integers in \[0, 3\), got values"):
        memory.add(obs, np.array([0, 3]), np.zeros(2), obs, np.zeros(2))
    assert len(memory) == 2
