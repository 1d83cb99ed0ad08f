"""Validation: greedy flights of the learner on held-out maps (docs/design.md section 9).

The greedy policy (argmax of the online Q-values, over the legal actions with
``action_mask``) flies the first ``eval.maps`` maps of
:data:`swarm_patrol.seeds.VALIDATION` (disjoint from the training seeds; asserted), map
i of the training env's ``map_family`` number i modulo their count (so selection sees
the training families only), from ``eval.starts`` fixed lattice starts per map, drawn by
:func:`swarm_patrol.eval.rollout.start_states` with seed 0 (the starts of ``python -m
evaluation.static --split validation --seed 0``), through the evaluation suites' own
rollout. Static: the mean over runs of the best CTOR along the trajectory over the map's
exact optimum at K = 8, higher is better; dynamic: the mean coverage
score after ``eval.burn_in`` steps, lower is better.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from swarm_patrol import seeds
from swarm_patrol.agents import MultiDroneDDQN, Policy
from swarm_patrol.config import EnvConfig
from swarm_patrol.core.maps import random_relevance_map
from swarm_patrol.episodes import map_zones
from swarm_patrol.eval.rollout import Episode, run_episodes, start_states
from swarm_patrol.train.config import TrainConfig

#: Lattice size of the exact optimum that validation divides by (the paper's setting).
OPTIMUM_K = 8


def validation_map_seeds(count: int) -> list[int]:
    """The first ``count`` validation seeds, checked disjoint from the training split."""
    chosen = seeds.map_seeds("validation", count)
    seeds.check_disjoint(
        {"train": seeds.TRAIN, "validation": range(chosen[0], chosen[-1] + 1), "test": seeds.TEST}
    )
    if any(seeds.split_of(s) != "validation" for s in chosen):
        raise AssertionError("validation map seeds must all lie in seeds.VALIDATION")
    return chosen


def validation_families(families: tuple[str, ...], count: int) -> list[str]:
    """The family of each of ``count`` validation maps: the training env's families in
    turn, so that model selection sees every family it trains on and no other."""
    return [families[i % len(families)] for i in range(count)]


class Validator:
    """Greedy runs of a learner on held-out maps from fixed starts.

    Args:
        config: The run's options (``eval`` and the mode).
        env_config: The training environment's config; validation runs the same world
            for :attr:`TrainConfig.validation_steps` steps.
        fixed_map: The training map when ``map_file`` is given (then validation scores
            held-out starts on that map), else None (held-out random maps).
    """

    def __init__(
        self, config: TrainConfig, env_config: EnvConfig, fixed_map: np.ndarray | None
    ) -> None:
        self.mode = config.mode
        self.steps = config.validation_steps
        self.burn_in = config.eval.burn_in
        self.action_mask = config.action_mask
        self.env_config = env_config.replace(
            max_cycles=self.steps, n_drones=config.validation_drones
        )
        self.map_seeds = validation_map_seeds(config.eval.maps)
        self.fixed_map = fixed_map
        self.families = validation_families(env_config.map_families, len(self.map_seeds))
        shape = self.env_config.map_shape
        self.maps = [
            fixed_map if fixed_map is not None else random_relevance_map(shape, s, family=f)
            for s, f in zip(self.map_seeds, self.families, strict=True)
        ]
        self.runs = [(m, r) for m in range(len(self.maps)) for r in range(config.eval.starts)]
        self.starts = [start_states(0, self.map_seeds[m], r, self.env_config) for m, r in self.runs]
        self.zones = [map_zones(self.env_config, self.map_seeds[m]) for m, _ in self.runs]
        self.optima: list[float] | None = None
        if self.mode == "static":
            from swarm_patrol.optimal import exact_optimum

            optimum_config = self.env_config.replace(max_cycles=None)
            self.optima = [
                float(exact_optimum(m, OPTIMUM_K, config=optimum_config, top=1).ctor)
                for m in self.maps
            ]
        self.greedy: dict[str, Any] | None = None

    def _fly(self, policy: Policy | str) -> list[Episode]:
        maps = [self.maps[m] for m, _ in self.runs]
        seeds_ = [r for _, r in self.runs]
        return run_episodes(
            self.env_config, policy, maps, self.starts, seeds_, action_mask=self.action_mask,
            zones=self.zones,
        )  # fmt: skip

    def reference(self) -> dict[str, Any]:
        """The greedy one-step baseline on the same runs (static mode), computed once."""
        if self.greedy is None and self.mode == "static":
            fractions = [
                float(np.mean(episode.ctor.max(axis=0) / self.optima[m]))  # per drone
                for (m, _), episode in zip(self.runs, self._fly("greedy"), strict=True)
            ]
            self.greedy = {"greedy_ctor_frac": float(np.mean(fractions))}
        return self.greedy or {}

    def describe(self) -> dict[str, Any]:
        """What validation runs on (for validation.json)."""
        return {
            "split": "validation",
            "map_seeds": self.map_seeds if self.fixed_map is None else None,
            "map_families": self.families if self.fixed_map is None else None,
            "fixed_map": self.fixed_map is not None,
            "start_seed": 0,
            "starts_per_map": len(self.runs) // len(self.maps),
            "drones": self.env_config.n_drones,
            "steps": self.steps,
            "burn_in": self.burn_in if self.mode == "dynamic" else None,
            "optimum_k": OPTIMUM_K if self.mode == "static" else None,
            "optima": self.optima,
            **(self.greedy or {}),
        }

    def __call__(self, learner: MultiDroneDDQN) -> dict[str, float]:
        """Fly every validation run greedily with ``learner``'s online networks.

        The policy is a snapshot (:meth:`Policy.from_learner`), so validation never
        draws from the learner's exploration generator nor changes its training."""
        episodes = self._fly(Policy.from_learner(learner))
        best = np.stack([episode.ctor.max(axis=0) for episode in episodes])  # (runs, N)
        result = {"val_ctor": float(best.mean())}
        if self.mode == "static":
            optima = np.array([self.optima[m] for m, _ in self.runs])
            result["val_ctor_frac"] = float(np.mean(best / optima[:, None]))
        else:
            scores = np.stack([episode.score for episode in episodes], axis=1)  # (T + 1, runs)
            coverage = np.zeros(len(self.runs))
            for row in scores[self.burn_in + 1 :]:  # summed step by step, as recorded
                coverage += row
            result["val_coverage"] = float(np.mean(coverage / (self.steps - self.burn_in)))
        return result

    def score(self, result: Mapping[str, float]) -> float:
        """The model-selection score, higher is better (-coverage in dynamic mode)."""
        return result["val_ctor_frac"] if self.mode == "static" else -result["val_coverage"]
