"""Callbacks: what the training loop tells the outside world, and how users add to it.

The loop (:func:`swarm_patrol.train.train`) calls every callback's hooks at fixed
points of a run. Logging is built from them (:class:`MetricsLog`, :class:`TensorBoardLog`,
:class:`ProgressBar`); a user adds behaviour — another logger, early stopping, an extra
evaluation — by passing more callbacks to ``train(config, callbacks=[...])``, without
editing the loop. A hook may call ``run.request_stop()``: the run then writes
``latest.pt`` and ends after the round in progress.

A hook sees the :class:`~swarm_patrol.train.loop.Run`: its ``config``, ``env_config``,
``learner``, ``state`` (:class:`~swarm_patrol.train.checkpoints.RunState`), ``run_dir``
and ``resuming``. Hooks must not change the learner or draw from the run's generators,
or the run stops being a function of its config.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from swarm_patrol.train.config import flat_fields
from swarm_patrol.train.logs import METRIC_FIELDS, SPEED_FIELDS, CsvLog

if TYPE_CHECKING:
    from swarm_patrol.train.loop import Run


class Callback:
    """Hooks of the training loop; each does nothing unless overridden."""

    def on_run_start(self, run: Run) -> None:
        """The run folder, learner and validator are ready; nothing has been trained."""

    def on_validation(self, run: Run, result: Mapping[str, float], is_best: bool) -> None:
        """A validation ended; ``result`` holds its ``val_*`` metrics."""

    def on_checkpoint(self, run: Run, path: Path) -> None:
        """``path`` was written (``latest.pt``, ``best.pt`` or a kept network in ``top/``)."""

    def on_round_end(self, run: Run, row: Mapping[str, Any], timing: Mapping[str, Any]) -> None:
        """A round ended (or, at step 0, the first validation): ``row`` is its metrics.csv
        row (:data:`~swarm_patrol.train.logs.METRIC_FIELDS`), ``timing`` its wall-clock
        rates (speed.csv)."""

    def on_run_end(self, run: Run) -> None:
        """The run ends (normally or on an error); release what the callback holds."""


class CallbackList(Callback):
    """Several callbacks called in order."""

    def __init__(self, callbacks: list[Callback]) -> None:
        self.callbacks = list(callbacks)

    def on_run_start(self, run: Run) -> None:
        for callback in self.callbacks:
            callback.on_run_start(run)

    def on_validation(self, run: Run, result: Mapping[str, float], is_best: bool) -> None:
        for callback in self.callbacks:
            callback.on_validation(run, result, is_best)

    def on_checkpoint(self, run: Run, path: Path) -> None:
        for callback in self.callbacks:
            callback.on_checkpoint(run, path)

    def on_round_end(self, run: Run, row: Mapping[str, Any], timing: Mapping[str, Any]) -> None:
        for callback in self.callbacks:
            callback.on_round_end(run, row, timing)

    def on_run_end(self, run: Run) -> None:
        errors = []
        for callback in self.callbacks:  # every callback gets to close
            try:
                callback.on_run_end(run)
            except Exception as err:
                errors.append(err)
        if errors:
            raise errors[0]


class MetricsLog(Callback):
    """``metrics.csv`` (deterministic) and ``speed.csv`` (wall-clock), a row per round;
    a resumed run first drops the rows written after its checkpoint."""

    def on_run_start(self, run: Run) -> None:
        keep = run.start_steps if run.resuming else None
        self.metrics = CsvLog(run.run_dir / "metrics.csv", METRIC_FIELDS, keep)
        self.speed = CsvLog(run.run_dir / "speed.csv", SPEED_FIELDS, keep)

    def on_round_end(self, run: Run, row: Mapping[str, Any], timing: Mapping[str, Any]) -> None:
        self.metrics.write(row)
        self.speed.write(
            {"env_steps": row["env_steps"], "elapsed_s": run.state.elapsed_s, **timing}
        )

    def on_run_end(self, run: Run) -> None:
        for log in ("metrics", "speed"):
            if hasattr(self, log):
                getattr(self, log).close()


class TensorBoardLog(Callback):
    """TensorBoard events in the run folder: ``charts/``, ``losses/``, ``val/``, ``speed/``."""

    def on_run_start(self, run: Run) -> None:
        from torch.utils.tensorboard import SummaryWriter

        purge = run.start_steps + 1 if run.resuming else None
        self.writer = SummaryWriter(str(run.run_dir), purge_step=purge)
        if not run.resuming:
            rows = "\n".join(f"|{k}|{v}|" for k, v in flat_fields(run.config).items())
            self.writer.add_text("hyperparameters", "|param|value|\n|-|-|\n" + rows)
            for key, value in (run.validator.greedy or {}).items():
                self.writer.add_scalar(f"val/{key}", value, 0)

    def on_validation(self, run: Run, result: Mapping[str, float], is_best: bool) -> None:
        step = run.learner.env_steps
        for key, value in result.items():
            self.writer.add_scalar(f"val/{key[4:]}", value, step)
        best = run.state.best_score if run.config.mode == "static" else -run.state.best_score
        self.writer.add_scalar("val/best", best, step)

    def on_round_end(self, run: Run, row: Mapping[str, Any], timing: Mapping[str, Any]) -> None:
        if row.get("episode_return") is None:  # the first validation: no round yet
            return
        step = row["env_steps"]
        for key in ("episode_ctor_best", "episode_ctor_final", "episode_return"):
            self.writer.add_scalar(f"charts/{key}", row[key], step)
        self.writer.add_scalar("charts/coverage_score", row["coverage_score"], step)
        self.writer.add_scalar("charts/epsilon", row["epsilon"], step)
        self.writer.add_scalar("charts/episodes", row["episodes"], step)
        for key, name in (("loss", "td_loss"), ("q_mean", "q_mean"), ("grad_norm", "grad_norm")):
            if row[key] is not None:
                self.writer.add_scalar(f"losses/{name}", row[key], step)
        for key, value in timing.items():
            if value is not None:
                self.writer.add_scalar(f"speed/{key}", value, step)

    def on_run_end(self, run: Run) -> None:
        if hasattr(self, "writer"):
            self.writer.close()


class ProgressBar(Callback):
    """A tqdm bar on stderr with the latest rates, epsilon, CTOR, loss and validation."""

    def on_run_start(self, run: Run) -> None:
        from tqdm.auto import tqdm

        total = run.config.planned_steps
        self.bar = tqdm(
            total=total,
            initial=min(run.start_steps, total),
            unit="step",
            unit_scale=True,
            dynamic_ncols=True,
            file=sys.stderr,
        )
        self.postfix: dict[str, str] = {}
        self.shown = run.start_steps

    def on_validation(self, run: Run, result: Mapping[str, float], is_best: bool) -> None:
        self.postfix["val"] = f"{result.get('val_ctor_frac', result.get('val_coverage')):.3f}"

    def on_round_end(self, run: Run, row: Mapping[str, Any], timing: Mapping[str, Any]) -> None:
        self.bar.update(row["env_steps"] - self.shown)
        self.shown = row["env_steps"]
        if row.get("episode_return") is None:
            return
        self.postfix.update(
            sps=f"{timing['env_steps_per_s']:.0f}",
            ups=f"{timing['updates_per_s']:.1f}",
            eps=f"{row['epsilon']:.3f}",
            ctor=f"{row['episode_ctor_best']:.4f}",
        )
        if row["loss"] is not None:
            self.postfix["loss"] = f"{row['loss']:.4f}"
        self.bar.set_postfix(self.postfix, refresh=False)

    def on_run_end(self, run: Run) -> None:
        if hasattr(self, "bar"):
            self.bar.close()


def default_callbacks(progress: bool) -> list[Callback]:
    """The built-in logs of every run (the progress bar with ``run.progress``)."""
    callbacks: list[Callback] = [MetricsLog(), TensorBoardLog()]
    return [*callbacks, ProgressBar()] if progress else callbacks
