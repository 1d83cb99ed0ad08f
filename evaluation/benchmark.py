"""Throughput of the environment: ``python -m evaluation.benchmark``.

Prints env steps/s and agent-steps/s through the PettingZoo API (random actions,
observations included) for each swarm size, and the time to render and write a GIF.
"""

from __future__ import annotations

import dataclasses
import tempfile
import time
from pathlib import Path

import numpy as np
import tyro

import swarm_patrol
from swarm_patrol.render import write_gif


@dataclasses.dataclass
class Args:
    """Benchmark options."""

    drones: tuple[int, ...] = (1, 8)
    """Swarm sizes to measure."""
    mode: str = "dynamic"
    """static or dynamic (dynamic includes the temporal-mask update)."""
    seconds: float = 3.0
    """Minimum measuring time per figure."""
    gif_frames: int = 1000
    """Frames of the GIF benchmark (0 skips it)."""
    seed: int = 0


def env_throughput(n_drones: int, mode: str, seconds: float, seed: int = 0) -> float:
    """Env steps per second through ``ParallelEnv.step`` with random actions."""
    env = swarm_patrol.parallel_env(n_drones=n_drones, mode=mode)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    steps = 0
    start = time.perf_counter()
    while True:
        for _ in range(100):
            if not env.agents:
                env.reset()
            env.step({a: int(rng.integers(12)) for a in env.agents})
        steps += 100
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return steps / elapsed


def gif_time(frames: int, n_drones: int = 4, seed: int = 0) -> tuple[float, float]:
    """Seconds to render ``frames`` frames, and to write them as a GIF."""
    env = swarm_patrol.parallel_env(n_drones=n_drones, mode="dynamic", render_mode="rgb_array")
    env.reset(seed=seed)
    start = time.perf_counter()
    images = [env.render()]
    while len(images) < frames:
        if not env.agents:
            env.reset()
        env.step({a: env.action_space(a).sample() for a in env.agents})
        images.append(env.render())
    rendered = time.perf_counter() - start
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        write_gif(images, Path(tmp) / "bench.gif")
        written = time.perf_counter() - start
    return rendered, written


def main(args: Args) -> None:
    print(
        f"swarm_patrol {swarm_patrol.__version__} benchmark, mode={args.mode}, numpy reference path"
    )
    print(f"{'N':>3} {'env steps/s':>12} {'agent-steps/s':>14}")
    for n in args.drones:
        rate = env_throughput(n, args.mode, args.seconds, args.seed)
        print(f"{n:>3} {rate:>12,.0f} {rate * n:>14,.0f}")
    if args.gif_frames:
        rendered, written = gif_time(args.gif_frames)
        print(
            f"GIF of {args.gif_frames} frames (N=4, with env steps): render {rendered:.1f} s, "
            f"write {written:.1f} s, total {rendered + written:.1f} s"
        )


if __name__ == "__main__":
    main(tyro.cli(Args))
