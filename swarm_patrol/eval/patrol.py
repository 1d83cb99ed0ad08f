"""Dynamic maps, paper Fig. 7: :func:`run_patrol`, and the dynamic-map tasks the swarm
suite flies too.

The coverage score ``S_t`` over time (dynamic maps, eq. 21 or the resolution-aware
update) for the policy, zig-zag and greedy on the same maps and starts; improvement
``1 - mean(S_policy) / mean(S_zigzag)``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from swarm_patrol.config import EnvConfig
from swarm_patrol.core.maps import random_relevance_map
from swarm_patrol.eval import figures, texts
from swarm_patrol.eval.args import PatrolArgs, apply_quick, check_burn_in
from swarm_patrol.eval.policies import base_config, check_policy_spec, policy_label, policy_list
from swarm_patrol.eval.rollout import run_episodes, start_states
from swarm_patrol.eval.runner import run_tasks
from swarm_patrol.reporting import markdown_table, prepare_out, write_csv_atomic, write_text_atomic
from swarm_patrol.seeds import map_seeds

#: Maps whose episodes one dynamic task steps together (one batch per policy).
MAPS_PER_TASK = 10

#: Columns of the patrol report's summary.csv.
_SUMMARY_FIELDS = ("policy", "mean_S", "improvement_vs_zigzag", "idleness_mean",
                   "idleness_worst", "reward_per_drone")  # fmt: skip
_SUMMARY_HEADERS = ("policy", "mean S", "improvement vs zig-zag", "weighted idleness",
                    "worst idleness", "reward per drone")  # fmt: skip


@dataclasses.dataclass(frozen=True)
class DynamicTask:
    """Episodes of every policy on some maps: ``runs`` per map, each from its own start."""

    map_seeds: tuple[int, ...]
    seed: int
    config: EnvConfig
    policies: tuple[str, ...]
    runs: int
    action_mask: bool = True


def dynamic_tasks(
    seeds: Sequence[int],
    seed: int,
    config: EnvConfig,
    policies: tuple[str, ...],
    runs: int,
    action_mask: bool = True,
) -> list[DynamicTask]:
    """The maps ``seeds`` in tasks of :data:`MAPS_PER_TASK` maps."""
    chunks = [tuple(seeds[i : i + MAPS_PER_TASK]) for i in range(0, len(seeds), MAPS_PER_TASK)]
    return [DynamicTask(chunk, seed, config, policies, runs, action_mask) for chunk in chunks]


def dynamic_task(task: DynamicTask) -> list[dict[str, Any]]:
    """Every map's episodes (``runs`` each) of every policy; per policy one batch."""
    cfg = task.config
    keys = [(m, run) for m in task.map_seeds for run in range(task.runs)]
    maps = {m: random_relevance_map(cfg.map_shape, m) for m in task.map_seeds}
    starts = [start_states(task.seed, m, run, cfg) for m, run in keys]
    run_seeds = [task.seed + run for _, run in keys]
    out = [
        {"map_seed": m, "n_drones": cfg.n_drones, "episodes": {spec: [] for spec in task.policies}}
        for m in task.map_seeds
    ]
    for spec in task.policies:
        episodes = run_episodes(
            cfg, spec, [maps[m] for m, _ in keys], starts, run_seeds, idleness=True,
            action_mask=task.action_mask,
        )  # fmt: skip
        for (m, _), ep in zip(keys, episodes, strict=True):
            out[task.map_seeds.index(m)]["episodes"][spec].append(
                {
                    "score": ep.score,
                    "idleness_mean": ep.idleness_mean,
                    "idleness_worst": ep.idleness_worst,
                    "reward_per_drone": float(ep.rewards.sum(axis=0).mean()),
                    "ctor_per_drone": float(ep.ctor[1:].mean()),
                }
            )
    return out


def run_dynamic_tasks(tasks: list[DynamicTask], args: Any, desc: str) -> list[dict[str, Any]]:
    """Every task's per-map results, in map order."""
    chunks = run_tasks(dynamic_task, tasks, args.workers, desc, args.executor, args.address)
    return [res for chunk in chunks for res in chunk]


def episode_summary(ep: Mapping[str, Any], burn_in: int) -> dict[str, float]:
    """An episode's means over the steps after ``burn_in`` (worst idleness: the max)."""
    window = slice(burn_in + 1, None)  # index 0 is the reset
    return {
        "mean_S": float(ep["score"][window].mean()),
        "idleness_mean": float(ep["idleness_mean"][window].mean()),
        "idleness_worst": float(ep["idleness_worst"][window].max()),
        "reward_per_drone": ep["reward_per_drone"],
        "ctor_per_drone": ep["ctor_per_drone"],
    }


def _episode_rows(results: list[dict], policies: Sequence[str], burn_in: int) -> list[dict]:
    """episodes.csv rows: one per map, policy and run."""
    return [
        {"map_seed": res["map_seed"], "policy": spec, "run": run} | episode_summary(ep, burn_in)
        for res in results
        for spec in policies
        for run, ep in enumerate(res["episodes"][spec])
    ]


def _curve_rows(curves: Mapping[str, np.ndarray], policies: Sequence[str]) -> list[dict]:
    """curves.csv rows: per step the mean S_t of each policy and its first episode's."""
    return [
        {"t": t}
        | {f"mean_S_{spec}": float(curves[spec][:, t].mean()) for spec in policies}
        | {f"map0_S_{spec}": float(curves[spec][0, t]) for spec in policies}
        for t in range(curves[policies[0]].shape[1])
    ]


def _summary(rows: list[dict], policies: Sequence[str]) -> list[list]:
    """Per policy the pooled means and the improvement over zig-zag (NaN without it)."""

    def pooled(spec: str, key: str) -> float:
        return float(np.mean([r[key] for r in rows if r["policy"] == spec]))

    reference = "zigzag" if "zigzag" in policies else None
    summary = []
    for spec in policies:
        s = pooled(spec, "mean_S")
        improvement = 1 - s / pooled(reference, "mean_S") if reference else math.nan
        keys = ("idleness_mean", "idleness_worst", "reward_per_drone")
        summary.append([policy_label(spec), s, improvement, *[pooled(spec, k) for k in keys]])
    return summary


def _per_map(results: list[dict], args: PatrolArgs, policies: Sequence[str]) -> list[list]:
    """Per map each policy's mean S and the main policy's improvement over zig-zag."""
    reference = "zigzag" if "zigzag" in policies else None
    table = []
    for res in results:
        means = {
            spec: float(
                np.mean([episode_summary(e, args.burn_in)["mean_S"] for e in res["episodes"][spec]])
            )
            for spec in policies
        }
        improvement = 1 - means[args.policy] / means[reference] if reference else math.nan
        table.append([res["map_seed"], *[means[spec] for spec in policies], improvement])
    return table


def run_patrol(args: PatrolArgs) -> Path:
    """Paper Fig. 7: coverage score over time against zig-zag and greedy."""
    args = apply_quick(args)
    policies = tuple(policy_list(args.policy, args.compare))
    for spec in policies:
        check_policy_spec(spec)
    check_burn_in(args)
    out = prepare_out(args.out, args.overwrite)
    started = time.perf_counter()
    # One drone (Fig. 7), whatever swarm size a checkpoint policy was trained with; N
    # drones are the swarm suite's.
    cfg = base_config(args).replace(
        mode="dynamic", n_drones=1, max_cycles=args.steps, temporal_update=args.temporal_update
    )
    seeds = map_seeds(args.split, args.maps)
    tasks = dynamic_tasks(seeds, args.seed, cfg, policies, args.runs, args.action_mask)
    results = run_dynamic_tasks(tasks, args, "patrol maps")
    seconds = time.perf_counter() - started
    rows = _episode_rows(results, policies, args.burn_in)
    write_csv_atomic(out / "episodes.csv", rows)
    curves = {
        spec: np.array([ep["score"] for res in results for ep in res["episodes"][spec]])
        for spec in policies
    }
    write_csv_atomic(out / "curves.csv", _curve_rows(curves, policies))
    summary = _summary(rows, policies)
    write_csv_atomic(
        out / "summary.csv", [dict(zip(_SUMMARY_FIELDS, row, strict=True)) for row in summary]
    )
    blocks = _report(args, cfg, seeds, results, summary, curves, out)
    blocks += [texts.settings_block(args, cfg, seeds, seconds), texts.PATROL["files"]]
    write_text_atomic(out / "report.md", texts.join(blocks))
    return out


def _report(
    args: PatrolArgs,
    cfg: EnvConfig,
    seeds: list[int],
    results: list[dict],
    summary: list[list],
    curves: Mapping[str, np.ndarray],
    out: Path,
) -> list[str]:
    """The report's blocks up to its settings; draws the figure they link."""
    policies = policy_list(args.policy, args.compare)
    figure = figures.coverage_figure(
        curves, policies, results[0]["map_seed"], args.burn_in, args.temporal_update,
        out / "coverage.png",
    )  # fmt: skip
    t = texts.PATROL
    return [
        t["title"],
        t["intro"].format(
            policy=policy_label(args.policy), others=", ".join(map(policy_label, policies[1:])),
            maps=len(seeds), runs=args.runs, steps=args.steps, first=args.burn_in + 1,
            burn_in=args.burn_in, temporal_update=args.temporal_update, floor=cfg.mask_floor,
            recovery=cfg.mask_recovery, reward=cfg.reward, reward_scale=cfg.reward_scale,
        ),
        t["summary"],
        markdown_table(_SUMMARY_HEADERS, summary),
        t["per_map"],
        markdown_table(
            ["map", *map(policy_label, policies), f"improvement of {policy_label(args.policy)}"],
            _per_map(results, args, policies),
        ),
        t["figure"].format(figure=figure.name),
    ]  # fmt: skip
