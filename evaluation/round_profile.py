"""Where a training round's time goes: ``python -m evaluation.round_profile --recipe static``.

Two measurements of a recipe's own learner (network, batch, replay ratio, observation):

1. **The round.** A short run of the recipe (``--rounds`` timed rounds after
   ``--warmup`` rounds, no validation in between) with a timer around each phase of the
   learner's thread: choosing the actions (the batched forward pass of ``act``), the
   teacher, storing the transitions (``observe``), and in the gradient steps, sampling
   the replay, the loss's forward passes (online on s, target and online on s', the
   target on s for advantage learning), backward, gradient clipping, the Adam step and
   the soft target update. The environment copies step in their own thread (the loop
   overlaps them with the updates); their busy time is reported beside the round, and
   the learner's wait for them is what is left of the round.
2. **The network's operators.** torch's profiler over gradient steps on one sampled
   mini-batch of the same learner: each operator's share of the step (forward and
   backward of each convolution and dense layer appear under their input shapes).

Wall-clock figures vary between machines and minutes; the shares are what to compare.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # as training/train.py, before torch

import contextlib
import dataclasses
import sys
import tempfile
import threading
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import torch
import tyro

import swarm_patrol.agents.ddqn as ddqn_module
import swarm_patrol.agents.learner as learner_module
from swarm_patrol.agents.learner import MultiDroneDDQN
from swarm_patrol.agents.replay import ReplayMemory
from swarm_patrol.reporting import markdown_table, write_text_atomic
from swarm_patrol.train import Callback, TrainConfig, read_recipe, train
from swarm_patrol.vector import BatchedSwarmPatrol


@dataclasses.dataclass
class Args:
    """Options of the profile."""

    recipe: str = "static"
    """The recipe to profile (a name of training/recipes or a JSON file)."""
    rounds: int = 4
    """Rounds timed, after the warm-up."""
    warmup: int = 2
    """Rounds run first and not timed (the replay fills, the kernels compile)."""
    threads: int = 1
    """Torch threads (the shipped recipes train with one)."""
    steps: int = 30
    """Gradient steps under torch's profiler for the operator table."""
    out: Path | None = None
    """Write the two tables as Markdown to this file too."""


#: The phases of the learner's thread, in the order of the table.
PHASES = (
    "act: forward for the actions",
    "teacher: its actions",
    "observe: store the transitions",
    "sample the replay",
    "loss: forward passes",
    "backward",
    "clip the gradients",
    "Adam step",
    "soft target update",
    "reset the copies on new maps",
    "wait for the env thread",
)


class PhaseClock:
    """Seconds spent in each phase, summed; thread-safe, reset after the warm-up."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)
        self.lock = threading.Lock()
        self.started = time.perf_counter()

    def reset(self) -> None:
        with self.lock:
            self.seconds.clear()
            self.started = time.perf_counter()

    def add(self, phase: str, seconds: float) -> None:
        with self.lock:
            self.seconds[phase] += seconds

    def wrap(self, phase: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        """``fn`` with its time added to ``phase``."""

        def timed(*args: Any, **kwargs: Any) -> Any:
            tick = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.add(phase, time.perf_counter() - tick)

        return timed


@contextlib.contextmanager
def timed_phases(clock: PhaseClock) -> Iterator[None]:
    """Wrap the learner's, replay's, optimiser's and env's functions with ``clock``."""
    targets: list[tuple[Any, str, str]] = [
        (MultiDroneDDQN, "act", PHASES[0]),
        (MultiDroneDDQN, "observe", PHASES[2]),
        (ReplayMemory, "sample", PHASES[3]),
        (ddqn_module, "ddqn_loss", PHASES[4]),
        (torch.nn.utils, "clip_grad_norm_", PHASES[6]),
        (torch.optim.Adam, "step", PHASES[7]),
        (learner_module, "soft_update_", PHASES[8]),
        (learner_module, "gradient_step", "gradient steps"),
        (BatchedSwarmPatrol, "step", "env step (its own thread)"),
        (BatchedSwarmPatrol, "reset", PHASES[9]),
    ]
    from swarm_patrol import teacher

    for kind in (teacher.OptimumTeacher, teacher.GreedyTeacher):
        targets += [(kind, "actions", PHASES[1]), (kind, "set_maps", PHASES[1])]
    saved = [(owner, name, getattr(owner, name)) for owner, name, _ in targets]
    try:
        for owner, name, phase in targets:
            setattr(owner, name, clock.wrap(phase, getattr(owner, name)))
        yield
    finally:
        for owner, name, original in saved:
            setattr(owner, name, original)


class _AfterWarmup(Callback):
    """Resets the clock when the warm-up rounds are over; keeps the timed rounds' length."""

    def __init__(self, clock: PhaseClock, warmup_steps: int) -> None:
        self.clock, self.warmup_steps = clock, warmup_steps
        self.round_s = self.validation_s = 0.0

    def on_round_end(self, run: Any, row: Any, timing: Any) -> None:
        if row["env_steps"] == self.warmup_steps:
            self.clock.reset()
        elif row["env_steps"] > self.warmup_steps:
            self.validation_s += timing.get("val_s") or 0.0  # the last round validates
            self.round_s = time.perf_counter() - self.clock.started - self.validation_s
            # The loop measures its own wait for the env thread (speed.csv's shares).
            seconds = run.config.round_steps / timing["env_steps_per_s"]
            self.clock.add(PHASES[10], timing["wait_fraction"] * seconds)


def profile_config(args: Args, out: Path) -> TrainConfig:
    """The recipe, shortened to the profiled rounds, validating only at its start."""
    recipe = read_recipe(args.recipe)
    steps = (args.warmup + args.rounds) * recipe.round_steps
    never = 10 * steps
    changes = {
        "total_steps": steps,
        "eval": {"every": never, "maps": 1, "starts": 1, "greedy": False},
        "run": {
            "out": str(out), "run_name": "profile", "checkpoint_every": never, "keep_top": 0,
            "time_limit": None, "threads": args.threads, "progress": False,
        },
        "ddqn": {"learning_starts": min(recipe.ddqn.learning_starts, recipe.round_steps)},
    }  # fmt: skip
    return TrainConfig.merged(recipe, changes)


def round_table(clock: PhaseClock, round_s: float) -> tuple[list[list[Any]], float]:
    """Rows (phase, seconds, share of the rounds) and the rounds' total seconds."""
    s = dict(clock.seconds)
    # The replay is sampled before gradient_step is entered; the rest of the step that
    # is not the loss's forward passes, clipping or Adam is backward (and zero_grad).
    inner = sum(s.get(p, 0.0) for p in (PHASES[4], PHASES[6], PHASES[7]))
    s[PHASES[5]] = max(0.0, s.get("gradient steps", 0.0) - inner)
    rows = [[phase, s.get(phase, 0.0), s.get(phase, 0.0) / round_s] for phase in PHASES]
    learner = sum(row[1] for row in rows)
    rows.append(["the loop's own work, logs", round_s - learner, 1 - learner / round_s])
    env = s.get("env step (its own thread)", 0.0)
    rows.append(["(env copies stepping, in their own thread)", env, env / round_s])
    return rows, round_s


def operator_table(config: TrainConfig, steps: int) -> list[list[Any]]:
    """torch profiler's share of each operator in ``steps`` gradient steps of the recipe's
    learner on a mini-batch of random observations in its layout."""
    from swarm_patrol.agents.bench import _random_learner

    env = config.make_env_config()
    learner = _random_learner(
        config.ddqn.network, 1, "shared", config.ddqn.batch_size, env.n_channels, 0,
        constant_channels=len(env.constant_channels),
    )  # fmt: skip
    learner.config = dataclasses.replace(config.ddqn, learning_starts=0)
    for _ in range(3):
        learner.update()
    activities = [torch.profiler.ProfilerActivity.CPU]
    with torch.profiler.profile(activities=activities, record_shapes=True) as prof:
        for _ in range(steps):
            learner.update()
    events = [e for e in prof.key_averages(group_by_input_shape=True) if e.self_cpu_time_total]
    total = sum(e.self_cpu_time_total for e in events)
    events.sort(key=lambda e: -e.self_cpu_time_total)
    rows = []
    for event in events[:14]:
        shapes = ", ".join(str(list(s)) for s in (event.input_shapes or []) if s)[:60]
        ms = event.self_cpu_time_total / 1e3 / steps
        rows.append([event.key, shapes, ms, event.self_cpu_time_total / total])
    rows.append(["(all operators)", "", total / 1e3 / steps, 1.0])
    return rows


def main(argv: list[str] | None = None) -> int:
    args = tyro.cli(Args, args=argv, description=__doc__)
    torch.set_num_threads(args.threads)
    clock = PhaseClock()
    with tempfile.TemporaryDirectory() as tmp:
        config = profile_config(args, Path(tmp))
        marker = _AfterWarmup(clock, args.warmup * config.round_steps)
        with timed_phases(clock):
            train(config, [marker])
    rows, round_s = round_table(clock, marker.round_s)
    steps = args.rounds * config.round_steps
    lines = [
        f"## Recipe `{args.recipe}`: {args.rounds} rounds of {config.round_steps} environment "
        f"steps, {args.threads} torch thread(s)\n",
        f"{steps / round_s:,.0f} environment steps/s; the rounds took {round_s:.1f} s.\n",
        markdown_table(["phase of the learner's thread", "seconds", "share"], rows, digits=3),
        f"\n### The network's operators in a gradient step (batch {config.ddqn.batch_size})\n",
        markdown_table(
            ["operator", "input shapes", "ms per step", "share"],
            operator_table(config, args.steps),
            digits=3,
        ),
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out is not None:
        write_text_atomic(args.out, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
