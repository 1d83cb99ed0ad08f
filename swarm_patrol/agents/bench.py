"""Throughput of the Double-DQN update (eq. 12-13) and of batched action selection.

``python -m swarm_patrol.agents.bench`` prints both for the paper and CPU networks, the
gain of folding the constant camera channels into the first convolution's bias
(:func:`~swarm_patrol.agents.networks.q_forward`) against convolving them, and the
replay's mini-batch decode against the same decode in numpy.
Set the thread count first (``torch.set_num_threads``) to match the machine you
compare against; the CLI uses 2.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from swarm_patrol.agents.ddqn import DDQNConfig, gradient_step
from swarm_patrol.agents.learner import MultiDroneDDQN
from swarm_patrol.agents.networks import OBS_SIZE
from swarm_patrol.agents.replay import ReplayMemory


def _random_obs(
    rng: np.random.Generator, shape: tuple[int, ...], binary: range, constant: range
) -> np.ndarray:
    """Random ``shape = (M, C, H, W)`` observations: the ``binary`` channels 0 or 1, the
    ``constant`` ones one value per plane (as ``observe_camera`` makes them), the rest
    dense in [0, 1)."""
    obs = rng.random(shape, dtype=np.float32)
    obs[:, binary] = obs[:, binary] > 0.5
    obs[:, constant] = rng.random((shape[0], len(constant), 1, 1), dtype=np.float32)
    return obs


def _random_learner(
    network: str,
    n_drones: int,
    weights: str,
    batch_size: int,
    in_channels: int,
    seed: int,
    constant_channels: int = 0,
) -> MultiDroneDDQN:
    """A learner whose replay holds random transitions: channel 0 dense, the last
    ``constant_channels`` constant planes (as ``observe_camera`` makes them), the others
    binary."""
    binary_end = in_channels - constant_channels
    config = DDQNConfig(
        network=network,
        batch_size=batch_size,
        replay_capacity=max(1024, 2 * batch_size),
        learning_starts=0,
    )
    constant = tuple(range(binary_end, in_channels))
    learner = MultiDroneDDQN(
        n_drones, in_channels, config, weights=weights, seed=seed, constant_channels=constant
    )
    rng = np.random.default_rng(seed)
    shape = (n_drones, in_channels, OBS_SIZE, OBS_SIZE)
    for _ in range(max(1, 2 * batch_size // n_drones)):
        binary, constant = range(1, binary_end), range(binary_end, in_channels)
        obs, next_obs = (_random_obs(rng, shape, binary, constant) for _ in range(2))
        learner.observe(
            obs,
            rng.integers(0, learner.n_actions, n_drones),
            rng.random(n_drones, dtype=np.float32),
            next_obs,
            rng.random(n_drones) < 0.05,
            np.zeros(n_drones, dtype=bool),
        )
    return learner


def _rate(fn: object, seconds: float, warmup: int) -> float:
    for _ in range(warmup):
        fn()  # type: ignore[operator]
    count, start = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - start) < seconds or count == 0:
        fn()  # type: ignore[operator]
        count += 1
    return count / elapsed


def benchmark_updates(
    network: str,
    batch_size: int = 32,
    seconds: float = 5.0,
    in_channels: int = 2,
    warmup: int = 3,
    seed: int = 0,
) -> float:
    """Double-DQN updates per second of one network (sample, step, soft update).

    Args:
        network: ``"paper"`` or ``"cpu"``.
        batch_size: Mini-batch size.
        seconds: Timed duration (after ``warmup`` untimed updates).
        in_channels: Observation channels.
        warmup: Untimed updates first (allocator and kernel warm-up).
        seed: Seed of the synthetic data and the network.

    Returns:
        Updates per second on the current torch thread setting.
    """
    learner = _random_learner(network, 1, "shared", batch_size, in_channels, seed)
    return _rate(learner.update, seconds, warmup)


def benchmark_constant_fold(
    network: str,
    batch_size: int = 128,
    seconds: float = 5.0,
    map_channels: int = 2,
    seed: int = 0,
) -> tuple[float, float]:
    """Gradient steps per second on observations with three constant camera channels.

    One mini-batch of ``map_channels`` + 3 channels (the last three constant planes, as
    ``observe_camera`` makes them) is drawn once; the same network then takes gradient
    steps on it, first convolving every channel, then with the camera channels folded
    into the first convolution's bias (what training does). Sampling is left out so the
    ratio is the network's alone.

    Returns:
        ``(steps/s convolving the planes, steps/s folded)``.
    """
    learner = _random_learner(network, 1, "shared", batch_size, map_channels + 3, seed, 3)
    config = learner.config
    batch = learner.replays[0].sample(batch_size)
    online, target = learner.online.networks[0], learner.target.networks[0]
    optimizer = learner.optimizers[0]

    def step(constant: tuple[int, ...]) -> None:
        gradient_step(online, target, optimizer, batch, config, constant)

    planes = _rate(lambda: step(()), seconds, 3)
    return planes, _rate(lambda: step(learner.constant_channels), seconds, 3)


def _numpy_decode(memory: ReplayMemory, indices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The replay's observations at ``indices`` decoded with numpy casts alone: the
    reference :func:`benchmark_replay_sample` compares ``ReplayMemory.get`` against."""
    arrays = memory._arrays()
    out = []
    for prefix in ("obs", "next"):
        dense = arrays[f"{prefix}_dense"][indices]
        bits = arrays[f"{prefix}_bits"][indices]
        constant = arrays[f"{prefix}_const"][indices]
        obs = np.empty((len(indices), *memory.obs_shape), dtype=np.float32)
        obs[:, memory.dense_channels] = dense
        obs[:, memory.constant_channels] = constant[:, :, None, None]
        unpacked = np.unpackbits(bits, axis=-1, count=obs[0, 0].size)
        obs[:, memory.binary_channels] = unpacked.reshape(*bits.shape[:2], *obs.shape[2:])
        out.append(obs)
    return out[0], out[1]


def benchmark_replay_sample(
    batch_size: int = 128, seconds: float = 2.0, base_map: bool = False, seed: int = 0
) -> tuple[float, float]:
    """Mini-batches per second drawn from a replay of the training layout (map, own
    footprint, with ``base_map`` the base map, three camera channels): decoded with numpy
    casts (the reference) and by ``ReplayMemory.get`` (torch's vectorised casts), on the
    same indices. Both give the same arrays (checked here).

    Returns:
        ``(numpy batches/s, ReplayMemory.get batches/s)``.
    """
    dense = (0, 2) if base_map else (0,)
    n_channels = len(dense) + 4
    constant = range(n_channels - 3, n_channels)
    memory = ReplayMemory(
        4096,
        (n_channels, OBS_SIZE, OBS_SIZE),
        binary_channels=(1,),
        constant_channels=tuple(constant),
    )
    rng = np.random.default_rng(seed)
    shape = (256, n_channels, OBS_SIZE, OBS_SIZE)
    for _ in range(memory.capacity // shape[0]):
        obs = _random_obs(rng, shape, range(1, 2), constant)
        zeros = np.zeros(shape[0])
        memory.add(obs, zeros.astype(np.int64), zeros, obs, zeros)
    indices = rng.integers(0, len(memory), batch_size)
    reference = _numpy_decode(memory, indices)
    sample = memory.get(indices)
    for mine, theirs in zip((sample.obs, sample.next_obs), reference, strict=True):
        if not np.array_equal(mine.numpy(), theirs):
            raise AssertionError("ReplayMemory.get differs from the numpy decode")
    return (
        _rate(lambda: _numpy_decode(memory, indices), seconds, 3),
        _rate(lambda: memory.get(indices), seconds, 3),
    )


def benchmark_act(
    network: str,
    n_drones: int,
    weights: str = "independent",
    seconds: float = 2.0,
    in_channels: int = 2,
    seed: int = 0,
) -> float:
    """Greedy ``act`` calls per second for ``n_drones`` drones (one forward pass each)."""
    learner = _random_learner(network, n_drones, weights, 1, in_channels, seed)
    obs = np.random.default_rng(seed).random(
        (n_drones, in_channels, OBS_SIZE, OBS_SIZE), dtype=np.float32
    )
    return _rate(lambda: learner.act(obs, 0.0), seconds, 3)


def benchmark_act_loop(
    network: str, n_drones: int, seconds: float = 2.0, in_channels: int = 2, seed: int = 0
) -> float:
    """Like :func:`benchmark_act` with independent weights, one forward per drone."""
    learner = _random_learner(network, n_drones, "independent", 1, in_channels, seed)
    obs = torch.rand(n_drones, in_channels, OBS_SIZE, OBS_SIZE)

    @torch.no_grad()
    def loop() -> None:
        for i in range(n_drones):
            learner.network(i)(obs[i : i + 1]).argmax(dim=1)

    return _rate(loop, seconds, 3)


def main() -> None:
    """Print update and action-selection throughput of both networks."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--batch-size", type=int, default=32)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    for network in ("paper", "cpu"):
        rate = benchmark_updates(network, args.batch_size, args.seconds)
        print(f"{network:5s} updates/s at batch {args.batch_size}: {rate:8.1f}")
    for map_channels in (2, 3):
        planes, folded = benchmark_constant_fold("cpu", 128, args.seconds, map_channels)
        print(
            f"cpu   gradient steps/s at batch 128, {map_channels} map + 3 camera channels: "
            f"convolved {planes:6.1f}, folded {folded:6.1f} ({folded / planes:.2f}x)"
        )
    for base_map in (False, True):
        reference, rate = benchmark_replay_sample(128, args.seconds / 2, base_map)
        layout = "map, own, base map, 3 camera" if base_map else "map, own, 3 camera"
        print(
            f"replay batches/s at batch 128 ({layout}): numpy casts {reference:6.1f}, "
            f"ReplayMemory.get {rate:6.1f} ({rate / reference:.2f}x)"
        )
    for network in ("paper", "cpu"):
        for n in (1, 4, 8):
            shared = benchmark_act(network, n, "shared", args.seconds / 2)
            batched = benchmark_act(network, n, "independent", args.seconds / 2)
            loop = benchmark_act_loop(network, n, args.seconds / 2)
            print(
                f"{network:5s} N={n}: act calls/s shared {shared:7.1f}, independent "
                f"batched (vmap) {batched:7.1f}, independent per-drone loop {loop:7.1f}"
            )


if __name__ == "__main__":
    main()
