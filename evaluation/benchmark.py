"""Throughput of the environment: ``python -m evaluation.benchmark``.

Every figure is measured for the numba backend and for the numpy reference path in the
same run, in interleaved windows (reference, fast, reference, fast, ...), and the best
window of each counts: on a shared machine the best window is the least disturbed one,
and interleaving exposes both paths to the same load. The ratio is fast / reference.
Random actions, observations included:

- env through the PettingZoo API, N = 1 (env steps/s) and N = 8 (agent-steps/s);
- the batched env (:class:`swarm_patrol.vector.BatchedSwarmPatrol`), E copies of N drones
  (agent-steps/s), on two threads and on one; its reference is E reference
  envs stepped one after the other;
- the batched env with 20 random no-fly zones against none (one thread each; the ratio
  is zones / none, the issue's target at least 0.8x);
- the batched env with batteries and a base against none, and with their two observation
  channels too (one thread each; an endurance long enough that no drone is lost in the
  windows; target at least 0.9x);
- startup: a fresh process importing the package and taking its first steps (with the
  compiled kernels cached; ``--cold-compile`` also times an empty cache);
- the exact optimum at K = 32 on one test map; its reference is the plain evaluation of
  every lattice state by the numpy core (timed on a sample of states, extrapolated to
  all K^6 of them);
- the training loop end to end (CPU network, default options, the env copies stepped in
  their own thread): env steps/s, updates/s and the share of the round each side is
  busy (no reference: the loop has one form);
- the time to render and write a GIF;
- with ``--learning-minutes M``: the time each recipe of ``--learning-recipes`` takes to
  first validate at fixed levels (static 0.85, 0.90 and 0.92 of the K = 8 optimum;
  patrol S = 0.72 and 0.70), each trained from scratch for up to M minutes, one run at a
  time (:mod:`evaluation.time_to_level`), with its env steps/s and updates/s.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import tyro

import swarm_patrol
from evaluation import time_to_level
from swarm_patrol.core.airspace import random_zones
from swarm_patrol.render import write_gif
from swarm_patrol.vector import BatchedSwarmPatrol


@dataclasses.dataclass
class Args:
    """Benchmark options."""

    mode: str = "dynamic"
    """static or dynamic (dynamic includes the temporal-mask update)."""
    seconds: float = 2.0
    """Length of one measuring window."""
    rounds: int = 3
    """Windows per path and figure (interleaved); the best counts."""
    max_rounds: int = 6
    """Rounds a figure may take while its windows look disturbed (spread above 25%)."""
    swarm: int = 8
    """N of the swarm figure through the API."""
    batch_envs: int = 16
    """E of the batched figure."""
    batch_drones: int = 16
    """N of the batched figure."""
    startup: bool = True
    """Time a fresh process's import and first steps."""
    cold_compile: bool = False
    """Also time the first steps with an empty numba cache (compiles every kernel)."""
    gif_frames: int = 1000
    """Frames of the GIF benchmark (0 skips it)."""
    optimum_k: int = 32
    """Lattice size K of the exact-optimum figure (0 skips it)."""
    training_rounds: int = 3
    """Rounds (16 copies x 128 steps each) of each training figure (0 skips them); the
    last round's rates count (the first ones hold the replay warm-up)."""
    learning_minutes: float = 0.0
    """Also train each of learning_recipes from scratch for up to this many minutes and
    report when each first validates at the fixed levels (evaluation.time_to_level;
    0 skips it: it takes the recipes' minutes one after the other)."""
    learning_recipes: list[str] = dataclasses.field(
        default_factory=lambda: list(time_to_level.Args().recipes)
    )
    """Recipes the time-to-level figure trains, in this order."""
    seed: int = 0


#: The issue's targets: (figure, unit, minimum of the fast path).
TARGETS = {"api-1": 20_000, "api-n": 60_000, "batched": 100_000}
#: The exact optimum's target: at most this many seconds at K = 32.
OPTIMUM_SECONDS = 60.0


def api_window(env, actions: list[list[int]], seconds: float) -> float:
    """Env steps per second through ``ParallelEnv.step`` over one window."""
    agents = env.possible_agents
    steps = 0
    start = time.perf_counter()
    while True:
        for _ in range(50):
            if not env.agents:
                env.reset()
            env.step(dict(zip(agents, actions[steps % len(actions)], strict=True)))
            steps += 1
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return steps / elapsed


def batch_window(batch: BatchedSwarmPatrol, actions: np.ndarray, seconds: float) -> float:
    """Batched steps per second over one window (auto-resets included)."""
    steps = 0
    start = time.perf_counter()
    while True:
        for _ in range(4):
            batch.step(actions[steps % len(actions)])
            steps += 1
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return steps / elapsed


def spread(rates: list[float]) -> float:
    """(best - worst) / best of a path's windows: above :data:`DISTURBED`, load interfered."""
    return (max(rates) - min(rates)) / max(rates)


#: Window spread above which a figure counts as disturbed and gets more rounds.
DISTURBED = 0.25


def interleaved(
    windows: dict[str, Callable[[], float]], rounds: int, max_rounds: int
) -> dict[str, list[float]]:
    """Every window once per round, in turn, for ``rounds`` rounds, and more (up to
    ``max_rounds``) while some path's windows look disturbed; all rates of each."""
    rates: dict[str, list[float]] = {name: [] for name in windows}
    done = 0
    while done < rounds or (
        done < max_rounds and any(spread(r) > DISTURBED for r in rates.values())
    ):
        for name, window in windows.items():
            rates[name].append(window())
        done += 1
    return rates


def api_figure(n: int, args: Args) -> dict[str, list[float]]:
    actions = np.random.default_rng(args.seed).integers(0, 12, (1000, n)).tolist()
    envs = {}
    for backend in ("numpy", "numba"):
        env = swarm_patrol.parallel_env(n_drones=n, mode=args.mode, backend=backend)
        env.reset(seed=args.seed)
        api_window(env, actions, 0.2)  # warm up (and load the compiled kernels)
        envs[backend] = env
    return interleaved(
        {b: (lambda env=env: api_window(env, actions, args.seconds)) for b, env in envs.items()},
        args.rounds,
        args.max_rounds,
    )


def batched_rates(batches: dict[str, BatchedSwarmPatrol], args: Args) -> dict[str, list[float]]:
    """Agent-steps/s of each batched env, in interleaved windows of the same random actions."""
    e, n = args.batch_envs, args.batch_drones
    actions = np.random.default_rng(args.seed).integers(0, 12, (64, e, n))
    for batch in batches.values():
        batch.reset(seed=args.seed)
        batch_window(batch, actions, 0.1)
    rates = interleaved(
        {k: (lambda b=b: batch_window(b, actions, args.seconds)) for k, b in batches.items()},
        args.rounds,
        args.max_rounds,
    )
    return {k: [r * e * n for r in v] for k, v in rates.items()}


def batched_figure(args: Args) -> dict[str, list[float]]:
    e, n = args.batch_envs, args.batch_drones
    batches = {
        "numpy": BatchedSwarmPatrol(e, n_drones=n, mode=args.mode, backend="numpy"),
        "threads": BatchedSwarmPatrol(e, n_drones=n, mode=args.mode, threads=2),
        "serial": BatchedSwarmPatrol(e, n_drones=n, mode=args.mode, threads=1),
    }
    return batched_rates(batches, args)


def zones_figure(args: Args, count: int = 20) -> dict[str, list[float]]:
    """The batched env (one thread) without and with ``count`` random no-fly zones."""
    e, n = args.batch_envs, args.batch_drones
    zones = random_zones(100.0, 100.0, count, np.random.default_rng(args.seed), size=0.05)
    batches = {
        "none": BatchedSwarmPatrol(e, n_drones=n, mode=args.mode, threads=1),
        "zones": BatchedSwarmPatrol(e, n_drones=n, mode=args.mode, threads=1, no_fly=zones),
    }
    return batched_rates(batches, args)


def battery_figure(args: Args) -> dict[str, list[float]]:
    """The batched env (one thread) without batteries, with them, and with them and their
    two observation channels (an endurance at which no drone runs out)."""
    e, n = args.batch_envs, args.batch_drones
    battery = {"bases": [(50.0, 50.0)], "endurance_steps": 10**6}
    batches = {
        "none": BatchedSwarmPatrol(e, n_drones=n, mode=args.mode, threads=1),
        "battery": BatchedSwarmPatrol(e, n_drones=n, mode=args.mode, threads=1, battery=battery),
        "observed": BatchedSwarmPatrol(
            e, n_drones=n, mode=args.mode, threads=1, battery=battery, observe_battery=True
        ),
    }
    return batched_rates(batches, args)


def pixels_figure(args: Args) -> dict[str, list[float]]:
    """The batched env (one thread) with the whole-map view's 3.125 m pixels, nearest
    samples and window means (``obs_sampling="mean"``, 5 x 5 cells)."""
    e, n = args.batch_envs, args.batch_drones
    view = {"mode": args.mode, "threads": 1, "obs_pixel": 3.125}
    batches = {
        "none": BatchedSwarmPatrol(e, n_drones=n, **view),
        "mean": BatchedSwarmPatrol(e, n_drones=n, **view, obs_sampling="mean"),
    }
    return batched_rates(batches, args)


def feature_row(
    name: str, figures: dict[str, list[float]], feature: str, target: float | None
) -> None:
    """One table line of a feature's cost: without and with it, and their ratio (None: a
    feature without a target)."""
    ratio = max(figures[feature]) / max(figures["none"])
    verdict = "(reported)"
    if target is not None:
        verdict = f">= {target}x of none {'ok' if ratio >= target else 'MISSED'}"
    print(
        f"{name:<30} {'agent-steps/s':<14} {max(figures['none']):>10,.0f} "
        f"{max(figures[feature]):>10,.0f} {ratio:>6.2f}x  {verdict}  "
        "(numba both; the first column without)"
    )


STARTUP = """
import json, time
t0 = time.perf_counter()
import swarm_patrol
from swarm_patrol.vector import BatchedSwarmPatrol
t1 = time.perf_counter()
env = swarm_patrol.parallel_env(n_drones=2, mode="dynamic")
env.reset(seed=0)
env.step({"drone_0": 0, "drone_1": 1})
t2 = time.perf_counter()
batch = BatchedSwarmPatrol(2, n_drones=2, mode="dynamic")
batch.reset(seed=0)
batch.step([[0, 1], [2, 3]])
t3 = time.perf_counter()
print(json.dumps([t1 - t0, t2 - t1, t3 - t2]))
"""


def startup_times(cold: bool) -> list[float]:
    """(import, first env reset + step, first batched reset + step) in a fresh process."""
    env = dict(os.environ)
    with tempfile.TemporaryDirectory() as cache:
        if cold:
            env["NUMBA_CACHE_DIR"] = cache
        out = subprocess.run(
            [sys.executable, "-c", STARTUP], env=env, capture_output=True, text=True, check=True
        )
    return json.loads(out.stdout.strip().splitlines()[-1])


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


def optimum_figure(k: int, seed: int, sample: int = 2_000) -> tuple[float, float, float]:
    """(seconds of :func:`exact_optimum` at K, seconds per state of the plain numpy
    evaluation, its extrapolation to all K^6 states) on the first test map."""
    from swarm_patrol.config import EnvConfig
    from swarm_patrol.core.camera import footprint, polygon_area
    from swarm_patrol.core.coverage import footprint_masks, observed_relevance, penalty
    from swarm_patrol.core.kinematics import DroneStates, Lattice
    from swarm_patrol.core.maps import random_relevance_map
    from swarm_patrol.optimal import exact_optimum
    from swarm_patrol.seeds import map_seeds

    config = EnvConfig(lattice_size=k)
    relevance = random_relevance_map(config.map_shape, map_seeds("test", 1)[0])
    relevance = relevance / relevance.sum()
    fast = exact_optimum(relevance, k, top=1).seconds
    lattice = Lattice.from_config(config)
    states = DroneStates.random(sample, lattice, np.random.default_rng(seed)).as_array(lattice)
    start = time.perf_counter()
    for chunk in np.array_split(states, max(1, sample // 100)):  # the core's batch size
        corners = footprint(chunk, config.sensor_width, config.sensor_height)
        masks = footprint_masks(corners, config.width, config.height, relevance.shape)
        _ = penalty(polygon_area(corners), config.k_corners) * observed_relevance(masks, relevance)
    per_state = (time.perf_counter() - start) / sample
    return fast, per_state, per_state * float(k) ** 6


def training_figure(rounds: int, seed: int) -> dict[str, float]:
    """The last round's speed.csv row of a short default training run."""
    import csv

    from swarm_patrol.train import from_flags, train

    with tempfile.TemporaryDirectory() as tmp:
        config = from_flags(
            total_steps=rounds * 16 * 128,
            seed=seed + 1,
            out=Path(tmp),
            run_name="bench",
            eval_maps=1,
            eval_starts=1,
            eval_steps=10,
            eval_every=10**9,
            checkpoint_every=10**9,
            eval_greedy=False,
            progress=False,
            replay_capacity=rounds * 16 * 128,
        )
        run = train(config)
        with (run / "speed.csv").open(newline="") as handle:
            last = list(csv.DictReader(handle))[-1]
    return {key: float(value) for key, value in last.items() if value not in ("", None)}


def row(
    figure: str, unit: str, reference: list[float], fast: list[float], target: int | None
) -> None:
    """One table line: best of each path, their ratio, the target, and a noise flag."""
    best_ref, best_fast = max(reference), max(fast)
    verdict = ""
    if target is not None:
        verdict = f">= {target:,} {'ok' if best_fast >= target else 'MISSED'}"
    note = ""
    if spread(fast) > DISTURBED:
        note = f"  ({len(fast)} windows {min(fast):,.0f}-{best_fast:,.0f}: disturbed)"
    print(
        f"{figure:<30} {unit:<14} {best_ref:>10,.0f} {best_fast:>10,.0f} "
        f"{best_fast / best_ref:>6.1f}x  {verdict}{note}"
    )


def print_throughput(args: Args) -> None:
    """The env's speed figures: numba against the numpy reference, and the features' cost."""
    load = os.getloadavg()[0]
    print(
        f"swarm_patrol {swarm_patrol.__version__} benchmark: mode={args.mode}, random actions, "
        f"observations included; best of {args.rounds}-{args.max_rounds} interleaved windows of "
        f"{args.seconds} s per path; {os.cpu_count()} CPUs, load average {load:.1f} at start"
    )
    print(f"{'figure':<30} {'unit':<14} {'numpy ref':>10} {'numba':>10} {'ratio':>7}  target")
    one = api_figure(1, args)
    row("env API, N=1", "env steps/s", one["numpy"], one["numba"], TARGETS["api-1"])
    n = args.swarm
    swarm = {k: [r * n for r in v] for k, v in api_figure(n, args).items()}
    row(f"env API, N={n}", "agent-steps/s", swarm["numpy"], swarm["numba"], TARGETS["api-n"])
    batched = batched_figure(args)
    shape = f"E={args.batch_envs} x N={args.batch_drones}"
    row(f"batched {shape}, 2 threads", "agent-steps/s", batched["numpy"], batched["threads"],
        TARGETS["batched"])  # fmt: skip
    row(f"batched {shape}, 1 thread", "agent-steps/s", batched["numpy"], batched["serial"], None)
    feature_row("batched, 20 no-fly zones", zones_figure(args), "zones", 0.8)
    batteries = battery_figure(args)
    feature_row("batched, batteries", batteries, "battery", 0.9)
    feature_row("  and observe_battery", batteries, "observed", 0.9)
    feature_row("batched, mean pixels", pixels_figure(args), "mean", None)
    print(f"load average {os.getloadavg()[0]:.1f} at the end of the throughput figures")


def print_optimum(k: int, seed: int) -> None:
    """The exact optimum's time per map against every lattice state by the numpy core."""
    fast, per_state, plain = optimum_figure(k, seed)
    verdict = ""
    if k == 32:
        verdict = f"<= {OPTIMUM_SECONDS:.0f} s {'ok' if fast <= OPTIMUM_SECONDS else 'MISSED'}"
    reference = f"{plain / 3600:,.1f} h" if plain >= 3600 else f"{plain:,.1f} s"
    print(
        f"{f'exact optimum, K={k}':<30} {'time per map':<14} {reference:>10} "
        f"{f'{fast:.1f} s':>10} {plain / fast:>6,.0f}x  {verdict}  (reference: every "
        f"lattice state by the numpy core, {1e6 * per_state:.0f} us each, extrapolated; "
        "the paper estimated ~180 h)"
    )


def print_training(rounds: int, seed: int) -> None:
    """The training loop's env steps/s and updates/s, and how the round's time is shared."""
    rates = training_figure(rounds, seed)
    for unit, key in (("env steps/s", "env_steps_per_s"), ("updates/s", "updates_per_s")):
        print(f"{'training, CPU network':<30} {unit:<14} {'-':>10} {rates[key]:>10,.1f}")
    print(
        f"  training: learner busy {rates['update_fraction']:.0%}, env busy "
        f"{rates['env_fraction']:.0%}, learner waiting for the env "
        f"{rates['wait_fraction']:.0%} of the round"
    )


def print_startup(cold: bool) -> None:
    """A fresh process's import and first steps, with numba's cache kept or emptied."""
    imp, first_env, first_batch = startup_times(cold=cold)
    if cold:
        label, digits = "empty numba cache (first run on a machine)", 1
    else:
        label, digits = "fresh process, kernels cached", 2
    print(
        f"startup, {label}: import {imp:.2f} s, first env reset + step {first_env:.{digits}f} s, "
        f"first batched reset + step {first_batch:.{digits}f} s"
    )


def main(args: Args) -> None:
    print_throughput(args)
    if args.optimum_k:
        print_optimum(args.optimum_k, args.seed)
    if args.training_rounds:
        print_training(args.training_rounds, args.seed)
    if args.startup:
        print_startup(cold=False)
    if args.cold_compile:
        print_startup(cold=True)
    if args.gif_frames:
        rendered, written = gif_time(args.gif_frames)
        print(
            f"GIF of {args.gif_frames} frames (N=4, with env steps): render {rendered:.1f} s, "
            f"write {written:.1f} s, total {rendered + written:.1f} s"
        )
    if args.learning_minutes:
        learning = time_to_level.Args(
            recipes=args.learning_recipes, minutes=args.learning_minutes, seed=args.seed + 1
        )
        time_to_level.main(learning)


if __name__ == "__main__":
    main(tyro.cli(Args))
