"""Shipping a training run: ``policy.pt``, the run's records, a learning curve, a README."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from swarm_patrol.agents import export_policy, load_checkpoint
from swarm_patrol.reporting import write_text_atomic
from swarm_patrol.train.config import TrainConfig, flag_of, flat_fields
from swarm_patrol.train.curves import plot_learning_curve
from swarm_patrol.train.logs import read_metrics, read_run_record, validation_column
from swarm_patrol.train.recipes import read_recipe

#: Fields that say where a run is written or how it is shown, not what it learns.
_COMMAND_SKIP = ("run.out", "run.run_name", "run.resume", "run.progress", "run.recipe")
_RECORDS = ("config.json", "metrics.csv", "speed.csv", "validation.json")

#: How an exported README names each learner (``TrainConfig.algo``).
LEARNER_NAMES = {"ddqn": "Double DQN", "pqn": "PQN (Q(lambda), no replay or target network)"}


def train_command(config: TrainConfig) -> str:
    """The ``python -m training.train`` command line of ``config``: its recipe (if it
    came from one) and the options that differ from it, in field order; where and how
    the run is written is left out."""
    base = TrainConfig() if config.run.recipe is None else read_recipe(config.run.recipe)
    parts = ["python -m training.train"]
    if config.run.recipe is not None:
        parts.append(f"--recipe {config.run.recipe}")
    reference = flat_fields(base)
    for name, value in flat_fields(config).items():
        if name in _COMMAND_SKIP or value == reference[name]:
            continue
        flag = flag_of(name)
        if isinstance(value, bool):
            parts.append(flag if value else "--no-" + flag[2:])
        else:
            parts.append(f"{flag} {value}")
    return " ".join(parts)


def export_run(
    run: str | os.PathLike[str],
    out: str | os.PathLike[str],
    checkpoint: str = "best.pt",
    command: str | None = None,
) -> Path:
    """Ship a training run's policy: ``out/policy.pt`` (policy-only, see
    :func:`swarm_patrol.agents.export_policy`) with the run's config.json, metrics.csv,
    speed.csv and validation.json, its learning curve and a README.md that gives the
    training command and where the exported checkpoint stands. Returns ``out``.

    Raises:
        FileNotFoundError: ``run`` lacks config.json or the checkpoint.
        ValueError: Its config.json cannot be read (:func:`~swarm_patrol.train.logs.
            read_run_record`), or ``out`` exists and is not a folder.
    """
    run, out = Path(run), Path(out)
    source = run / "checkpoints" / checkpoint
    config, saved = read_run_record(run)
    if not source.is_file():
        raise FileNotFoundError(f"{str(run)!r} is not a finished training run: no {source}")
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {str(out)!r} exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    command = command or train_command(config)
    data = load_checkpoint(source)
    # The run's config.json, not the checkpoint's copy of it, so that both shipped
    # files say the same (a run moved before export has its config.json's out changed).
    extra = {"train_command": command, "checkpoint": checkpoint, "train_config": saved["train"]}
    policy = export_policy(source, out / "policy.pt", extra)
    for name in _RECORDS:
        if (run / name).is_file():
            write_text_atomic(out / name, (run / name).read_text())
    plot_learning_curve(run, out / "learning_curve.png", labels=[out.name])
    text = _readme(out.name, run, config, saved, command, checkpoint, data, policy)
    write_text_atomic(out / "README.md", text)
    return out


def _which(
    checkpoint: str, config: TrainConfig, data: Mapping[str, Any], step: int, score: str
) -> str:
    """What the exported file holds (the network of ``step``, validated at ``score``, a
    mean of weights, or an ensemble)."""
    drones = config.validation_drones
    flown = "" if drones == config.n_drones else f", {drones} drone(s) flown"
    validated = f"{config.eval.maps} validation maps x {config.eval.starts} starts{flown}"
    what = "best CTOR / K=8 optimum" if config.mode == "static" else "mean coverage score S"
    which = f"`{checkpoint}` at step {step:,}, validation {what} {score} ({validated})"
    averaged = data["extra"].get("averaged_from")
    if averaged:  # average_policies: one network, the mean of several networks' weights
        steps = ", ".join(f"{int(r['env_steps']):,}" for r in averaged)
        which = (
            f"`{checkpoint}`, the mean of the weights of the networks of steps {steps} "
            f"(validated on {validated})"
        )
    ensemble = data["extra"].get("ensemble_of")
    if ensemble:  # ensemble_policies: several networks, the mean of their Q-values
        parts = "; ".join(_member(r) for r in ensemble)
        which = (
            f"`{checkpoint}`, an ensemble of {len(ensemble)} networks acting on the mean of "
            f"their Q-values: {parts}; the command above is that of the run it was exported "
            "from"
        )
    return which


def _member(record: Mapping[str, Any]) -> str:
    averaged = record.get("averaged_from")
    mean = f", the mean of {len(averaged)} networks" if averaged else ""
    steps = int(record["env_steps"])
    return f"`{record['file']}` (seed {record['seed']}, {steps:,} steps{mean})"


def _readme(
    name: str,
    run: Path,
    config: TrainConfig,
    recorded: Mapping[str, Any],
    command: str,
    checkpoint: str,
    data: Mapping[str, Any],
    policy: Path,
) -> str:
    metrics = read_metrics(run / "metrics.csv")
    key = validation_column(config.mode)
    speed = read_metrics(run / "speed.csv") if (run / "speed.csv").is_file() else []
    minutes = (speed[-1]["elapsed_s"] or 0.0) / 60.0 if speed else float("nan")
    # The exported network's own step and validation (best.pt: the run's best; a top/ or
    # latest.pt file: whatever its step scored).
    step = int(data["learner"]["counters"]["env_steps"])
    scored = [r[key] for r in metrics if r["env_steps"] == step and r[key] is not None]
    score = f"{scored[-1]:.4f}" if scored else "(not validated at that step)"
    reached = int(metrics[-1]["env_steps"] or 0)
    stopped = config.run.time_limit is not None and reached < config.planned_steps
    lines = [
        f"# {name}\n",
        f"{LEARNER_NAMES[config.algo]}, {config.n_drones} drone(s), {config.mode} maps, "
        f"{config.weights} weights, "
        f"`{config.ddqn.network}` network; trained on random maps from the training seed split.\n",
        "Trained with:\n",
        f"```\n{command}\n```\n",
        *(
            [
                f"It stopped at its `--time-limit`, after {reached:,} environment steps; "
                f"`--total-steps {reached}` in place of `--time-limit` replays it exactly (same "
                "seed, same `metrics.csv` on CPU).\n"
            ]
            if stopped
            else []
        ),
        f"- run: `{recorded.get('run_name', run.name)}`, {reached:,} "
        f"environment steps, {int(metrics[-1]['updates'] or 0):,} updates, {minutes:.1f} "
        "minutes of training (validation included)",
        f"- `policy.pt`: {_which(checkpoint, config, data, step, score)}; "
        f"{policy.stat().st_size / 1e6:.1f} MB, `swarm_patrol.agents.load_policy` on CPU",
        f"- validation curve: `{key}` in metrics.csv, plotted in learning_curve.png",
        "",
        "![learning curve](learning_curve.png)\n",
    ]
    return "\n".join(lines)
