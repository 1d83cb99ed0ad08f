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
from swarm_patrol.core.airspace import NO_FLY, Airspace
from swarm_patrol.episodes import map_zones, with_zones
from swarm_patrol.eval import by_family, figures, texts
from swarm_patrol.eval.args import (
    PatrolArgs,
    apply_battery,
    apply_quick,
    check_burn_in,
    task_options,
)
from swarm_patrol.eval.mapsets import MapSpec, suite_maps
from swarm_patrol.eval.policies import (
    base_config,
    check_policy_spec,
    is_baseline,
    policy_label,
    policy_list,
    training_families,
)
from swarm_patrol.eval.rollout import Episode, run_episodes, start_states
from swarm_patrol.eval.runner import run_tasks
from swarm_patrol.reporting import markdown_table, prepare_out, write_csv_atomic, write_text_atomic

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

    maps: tuple[MapSpec, ...]
    seed: int
    config: EnvConfig
    policies: tuple[str, ...]
    runs: int
    action_mask: bool = True
    epsilon: float = 0.0  # the learned policies' (run_episodes); baselines fly as they are


def dynamic_tasks(
    maps: Sequence[MapSpec],
    seed: int,
    config: EnvConfig,
    policies: tuple[str, ...],
    runs: int,
    action_mask: bool = True,
    epsilon: float = 0.0,
) -> list[DynamicTask]:
    """The ``maps`` in tasks of :data:`MAPS_PER_TASK` maps."""
    chunks = [tuple(maps[i : i + MAPS_PER_TASK]) for i in range(0, len(maps), MAPS_PER_TASK)]
    return [
        DynamicTask(chunk, seed, config, policies, runs, action_mask, epsilon) for chunk in chunks
    ]


def dynamic_task(task: DynamicTask) -> list[dict[str, Any]]:
    """Every map's episodes (``runs`` each) of every policy; per policy one batch."""
    cfg = task.config
    keys = [(i, run) for i in range(len(task.maps)) for run in range(task.runs)]
    maps = [m.load(cfg.map_shape) for m in task.maps]
    starts = [start_states(task.seed, task.maps[i].seed, run, cfg) for i, run in keys]
    run_seeds = [task.seed + run for _, run in keys]
    out = [
        {"map_seed": m.seed, "family": m.family, "n_drones": cfg.n_drones,
         "episodes": {spec: [] for spec in task.policies}}
        for m in task.maps
    ]  # fmt: skip
    # Each map's zones and airspace once, for all its runs and policies.
    per_map = [map_zones(cfg, m.seed) for m in task.maps]
    spaces = [with_zones(cfg, z).airspace for z in per_map]
    zones = [per_map[i] for i, _ in keys]
    for spec in task.policies:
        episodes = run_episodes(
            cfg, spec, [maps[i] for i, _ in keys], starts, run_seeds, idleness=True,
            action_mask=task.action_mask, zones=zones,
            epsilon=0.0 if is_baseline(spec) else task.epsilon,
        )  # fmt: skip
        for (i, run), ep in zip(keys, episodes, strict=True):
            out[i]["episodes"][spec].append(
                {
                    "score": ep.score,
                    "idleness_mean": ep.idleness_mean,
                    "idleness_worst": ep.idleness_worst,
                    "reward_per_drone": float(ep.rewards.sum(axis=0).mean()),
                    "ctor_per_drone": float(ep.ctor[1:].mean()),
                    "in_no_fly": _in_no_fly(spaces[i], ep.states),
                    **_battery_record(ep, keep_levels=i == 0 and run == 0),
                }
            )
    return out


def _battery_record(ep: Episode, keep_levels: bool) -> dict[str, Any]:
    """With a battery: the drones lost by the end, each step's share of the drones on
    station, and (``keep_levels``: the task's first episode, for the report's figure) every
    drone's level over time."""
    if ep.battery is None:
        return {}
    levels = ep.battery.astype(np.float32) if keep_levels else None
    return {"lost": int(ep.lost[-1].sum()), "on_station": ep.on_station.mean(axis=1),
            "levels": levels}  # fmt: skip


def _in_no_fly(space: Airspace | None, states: np.ndarray) -> int:
    """How many of the episode's drone states ``(T + 1, N, 6)`` lie inside a no-fly zone
    of ``space`` (none may: the env blocks such moves; the suites count them as a check)."""
    if space is None:
        return 0
    return int(np.sum(space.refusal(states[..., :2]) == 1 + NO_FLY))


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
        "in_no_fly": ep["in_no_fly"],
        **(_battery_summary(ep, window) if "lost" in ep else {}),
    }


def _battery_summary(ep: Mapping[str, Any], window: slice) -> dict[str, float]:
    """The drones lost, the mean share of drones on station and the share of steps with
    none on station (a relay that hands over keeps it at 0), over ``window``."""
    on_station = ep["on_station"][window]
    return {"lost": ep["lost"], "on_station": float(on_station.mean()),
            "none_on_station": float(np.mean(on_station == 0))}  # fmt: skip


def _episode_rows(results: list[dict], policies: Sequence[str], burn_in: int) -> list[dict]:
    """episodes.csv rows: one per map, policy and run (with each map's family)."""
    return [
        {"family": res["family"], "map_seed": res["map_seed"], "policy": spec, "run": run}
        | episode_summary(ep, burn_in)
        for res in results
        for spec in policies
        for run, ep in enumerate(res["episodes"][spec])
    ]


def episode_columns(rows: list[dict], families: bool, config: EnvConfig) -> list[str]:
    """episodes.csv's columns: ``family`` only by family, ``in_no_fly`` only with zones
    (``lost``, ``on_station`` and ``none_on_station`` come with a battery only)."""
    zones = bool(config.no_fly or config.random_no_fly)
    return [k for k in rows[0] if (families or k != "family") and (zones or k != "in_no_fly")]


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
        name = (
            f"{res['family']} {res['map_seed']}" if by_family.requested(args) else res["map_seed"]
        )
        table.append([name, *[means[spec] for spec in policies], improvement])
    return table


def run_patrol(args: PatrolArgs) -> Path:
    """Paper Fig. 7: coverage score over time against zig-zag and greedy."""
    args = apply_battery(apply_quick(args))
    policies = tuple(policy_list(args.policy, args.compare))
    for spec in policies:
        check_policy_spec(spec)
    check_burn_in(args)
    maps = suite_maps(args.split, args.maps, args.families, args.map_dir)
    out = prepare_out(args.out, args.overwrite)
    started = time.perf_counter()
    # One drone (Fig. 7), whatever swarm size a checkpoint policy was trained with; N
    # drones are the swarm suite's.
    base = base_config(args)
    cfg = base.replace(
        mode="dynamic",
        n_drones=1,
        max_cycles=args.steps,
        temporal_update=args.temporal_update,
        **task_options(args, base.width),
    )
    tasks = dynamic_tasks(maps, args.seed, cfg, policies, args.runs, args.action_mask, args.epsilon)
    results = run_dynamic_tasks(tasks, args, "patrol maps")
    seconds = time.perf_counter() - started
    rows = _episode_rows(results, policies, args.burn_in)
    families = by_family.requested(args)
    write_csv_atomic(out / "episodes.csv", rows, episode_columns(rows, families, cfg))
    curves = {
        spec: np.array([ep["score"] for res in results for ep in res["episodes"][spec]])
        for spec in policies
    }
    write_csv_atomic(out / "curves.csv", _curve_rows(curves, policies))
    summary = _summary(rows, policies)
    write_csv_atomic(
        out / "summary.csv", [dict(zip(_SUMMARY_FIELDS, row, strict=True)) for row in summary]
    )
    blocks = _report(args, cfg, len(maps), results, summary, curves, out)
    if families:
        trained = training_families(args.policy)
        blocks += family_blocks(rows, policies, policy_label(args.policy), trained, out)
    seeds = sorted({m.seed for m in maps})
    blocks += texts.zones_block(cfg, rows, policy_label)
    entries = {policy_label(spec): spec for spec in policies}
    blocks += battery_blocks(cfg, rows, results, entries, policy_label(args.policy), out)
    blocks += [texts.settings_block(args, cfg, seeds, seconds), texts.PATROL["files"]]
    write_text_atomic(out / "report.md", texts.join(blocks))
    return out


def battery_blocks(
    config: EnvConfig,
    rows: list[dict],
    results: list[dict],
    entries: Mapping[str, str],
    main: str,
    out: Path,
    label: Any = policy_label,
) -> list[str]:
    """With a battery, the report's section on it and its figure (batteries.png: the first
    map's S_t of every policy, ``main``'s battery levels beneath); nothing without."""
    if config.battery is None:
        return []
    first = results[0]
    scores = {name: first["episodes"][spec][0]["score"] for name, spec in entries.items()}
    levels = first["episodes"][entries[main]][0]["levels"]
    path = figures.battery_figure(scores, levels, main, first["map_seed"], out / "batteries.png")
    return texts.battery_block(config, rows, label, path.name)


def family_blocks(
    rows: list[dict],
    policies: Sequence[str],
    main: str,
    trained: Sequence[str],
    out: Path,
    groups: Sequence[str] = (),
    label: Any = policy_label,
) -> list[str]:
    """Writes families.csv (per group, family and policy: episodes, means, improvement
    over zig-zag, share of episodes worse than zig-zag's from the same start, the side of
    the protocol) and returns the report's section by family; ``main`` is the reported
    policy's label, ``trained`` the families it trained on."""
    keys = ["mean_S", "idleness_mean", "idleness_worst"]
    table = by_family.family_rows(
        rows, policies, keys, ("zigzag", "mean_S", False), groups, label=label
    )
    reference = {tuple(r[g] for g in (*groups, "family")): r["mean_S"] for r in table
                 if r["policy"] == "zigzag"}  # fmt: skip
    for r in table:
        zigzag = reference.get(tuple(r[g] for g in (*groups, "family")))
        r["improvement_vs_zigzag"] = 1 - r["mean_S"] / zigzag if zigzag else math.nan
    by_family.mark_protocol(table, trained)
    write_csv_atomic(out / "families.csv", table)
    t = texts.PATROL_FAMILIES
    largest = max(tuple(r[g] for g in groups) for r in table)  # the swarm suite's largest N
    shown = [r for r in table if tuple(r[g] for g in groups) == largest]
    picture = figures.family_figure(shown, "mean_S", t["axis"], out / "families.png")
    blocks = [t["title"], t["intro"], by_family.table_block(table)]
    blocks += [texts.FAMILY_FIGURE.format(figure=picture.name)]
    column, higher, measure = "improvement_vs_zigzag", True, t["measure"]
    if not reference:
        column, higher, measure = "mean_S", False, "mean S"
    for group in dict.fromkeys(tuple(r[g] for g in groups) for r in table):
        chosen = [r for r in table if tuple(r[g] for g in groups) == group]
        named = main + "".join(f", {g}={v}" for g, v in zip(groups, group, strict=True))
        found = by_family.spread(chosen, main, column, higher)
        worse = [r["worse_than_zigzag"] for r in chosen if r["policy"] == main]
        blocks += texts.family_sentences(t, found, named, measure, worse)
    return blocks + texts.protocol_block(table, main, trained, column, higher, groups)


def _report(
    args: PatrolArgs,
    cfg: EnvConfig,
    n_maps: int,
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
            maps=n_maps, runs=args.runs, steps=args.steps, first=args.burn_in + 1,
            burn_in=args.burn_in, temporal_update=args.temporal_update, floor=cfg.mask_floor,
            recovery=cfg.mask_recovery, reward=cfg.reward, reward_scale=cfg.reward_scale,
        ) + texts.exploration_line(args.epsilon),
        t["summary"],
        markdown_table(_SUMMARY_HEADERS, summary),
        t["per_map"],
        markdown_table(
            ["map", *map(policy_label, policies), f"improvement of {policy_label(args.policy)}"],
            _per_map(results, args, policies),
        ),
        t["figure"].format(figure=figure.name),
    ]  # fmt: skip
