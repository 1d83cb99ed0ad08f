"""A run folder's checkpoints: ``latest.pt``, ``best.pt`` and the kept best networks.

Every file goes through :func:`swarm_patrol.agents.save_checkpoint` (atomic, with a
checksum). Besides the learner, a checkpoint records the run's own state in
``extra``: its counters (:class:`RunState`), the run's and the teacher's generators,
the config and the run's name, so that a resumed run continues as if it never stopped.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

from swarm_patrol.agents import CheckpointError, DDQNConfig, MultiDroneDDQN, save_checkpoint
from swarm_patrol.config import EnvConfig


@dataclasses.dataclass
class RunState:
    """The run's own counters, saved in every checkpoint (``extra["run"]``)."""

    episodes: int = 0
    rounds: int = 0
    best_score: float = -math.inf
    best_step: int = -1
    last_eval_step: int = -1
    elapsed_s: float = 0.0
    resumes: int = 0
    top: list[list[float]] = dataclasses.field(default_factory=list)
    """[score, env_steps] of the networks kept in checkpoints/top (keep_top), best first."""

    def to_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["best_score"] = None if math.isinf(self.best_score) else self.best_score
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RunState:
        data = dict(data)
        if data.get("best_score") is None:
            data["best_score"] = -math.inf
        return cls(**data)


def remove_stale_temporaries(folder: Path) -> list[Path]:
    """Delete the temporary files an atomic write killed mid-way left in ``folder``
    (``.NAME.*.tmp``, see :mod:`swarm_patrol.atomic`); returns what it removed."""
    stale = [p for p in folder.glob(".*.tmp") if p.is_file()] if folder.is_dir() else []
    for path in stale:
        path.unlink(missing_ok=True)
    return stale


def check_recorded(
    checkpoint: Mapping[str, Any], path: Path, env_config: EnvConfig, ddqn: DDQNConfig
) -> None:
    """Refuse a checkpoint whose recorded environment or network differs from the run's."""
    recorded_env = checkpoint.get("env_config") or {}
    if recorded_env:
        # Fields the record predates had their defaults then.
        recorded_env = EnvConfig().to_dict() | dict(recorded_env)
    mine = env_config.to_dict()
    differ = sorted(k for k in set(mine) | set(recorded_env) if recorded_env.get(k) != mine.get(k))
    if differ:
        detail = ", ".join(f"{k}: {recorded_env.get(k)!r} vs {mine.get(k)!r}" for k in differ[:5])
        raise CheckpointError(
            f"{str(path)!r} was made with another environment config than this run's ({detail})"
        )
    recorded_network = (checkpoint["learner"].get("config") or {}).get("network")
    if recorded_network != ddqn.network:
        raise CheckpointError(
            f"{str(path)!r} holds network {recorded_network!r}, this run uses {ddqn.network!r}"
        )


@contextlib.contextmanager
def learner_config(learner: MultiDroneDDQN, config: DDQNConfig) -> Iterator[None]:
    """Temporarily give ``learner`` another config (the refill gate of a resumed run)."""
    saved = learner.config
    learner.config = config
    try:
        yield
    finally:
        learner.config = saved


class RunCheckpoints:
    """Writes one run's checkpoints into ``run_dir/checkpoints``.

    Args:
        run_dir: The run folder.
        learner: The learner whose state each file holds.
        ddqn: The run's own learner config (recorded even while a resumed run's refill
            gate lends the learner another one).
        env_config: The training environment's config, recorded with the weights.
        extra: Called at each write for the run's state to record (``extra``).
        keep_top: How many of the best validated networks to keep in ``top/``.
    """

    def __init__(
        self,
        run_dir: Path,
        learner: MultiDroneDDQN,
        ddqn: DDQNConfig,
        env_config: EnvConfig,
        extra: Callable[[], dict[str, Any]],
        keep_top: int = 0,
    ) -> None:
        self.folder = run_dir / "checkpoints"
        self.top_dir = self.folder / "top"
        self.learner, self.ddqn, self.env_config = learner, ddqn, env_config
        self.extra, self.keep_top = extra, keep_top

    def save(self, name: str, include_replay: bool = False, resumable: bool = True) -> Path:
        """Write ``checkpoints/name`` atomically; returns its path."""
        with learner_config(self.learner, self.ddqn):
            return save_checkpoint(
                self.folder / name,
                self.learner,
                env_config=self.env_config.to_dict(),
                extra=self.extra(),
                include_replay=include_replay,
                resumable=resumable,
            )

    def top_file(self, step: float) -> Path:
        return self.top_dir / f"step_{int(step):09d}.pt"

    def keep_if_top(self, state: RunState, score: float) -> Path | None:
        """Keep the learner's network among the ``keep_top`` best (ties: the earlier one
        stays); returns the file written, if any."""
        entry = [score, self.learner.env_steps]
        ranked = sorted([*state.top, entry], key=lambda e: (-e[0], e[1]))
        kept, dropped = ranked[: self.keep_top], ranked[self.keep_top :]
        written = None
        if entry in kept:
            name = str(self.top_file(entry[1]).relative_to(self.folder))
            written = self.save(name, resumable=False)
        for _, step in dropped:
            self.top_file(step).unlink(missing_ok=True)
        state.top = kept
        return written

    def clean_after_resume(self, state: RunState) -> None:
        """Remove what was written after the checkpoint a run resumes from: kept networks
        whose steps run again, and temporary files of writes a crash cut short."""
        remove_stale_temporaries(self.folder)
        if self.top_dir.is_dir():
            remove_stale_temporaries(self.top_dir)
            kept = {self.top_file(step) for _, step in state.top}
            for path in self.top_dir.glob("step_*.pt"):
                if path not in kept:
                    path.unlink()
