"""N drones on one dynamic map: :func:`run_swarm`.

N = 1, 2, 4, 8 drones; shared and independent weights (checkpoint policies), partitioned
zig-zag, greedy and random; mean S, idleness, reward and CTOR per drone.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from swarm_patrol.config import EnvConfig
from swarm_patrol.eval import by_family, figures, texts
from swarm_patrol.eval.args import (
    SwarmArgs,
    apply_battery,
    apply_quick,
    check_burn_in,
    task_options,
)
from swarm_patrol.eval.mapsets import MapSpec, suite_maps
from swarm_patrol.eval.patrol import (
    DynamicTask,
    battery_blocks,
    dynamic_tasks,
    episode_columns,
    episode_summary,
    family_blocks,
    run_dynamic_tasks,
)
from swarm_patrol.eval.policies import (
    base_config,
    check_policy_spec,
    is_baseline,
    training_families,
)
from swarm_patrol.reporting import markdown_table, prepare_out, write_csv_atomic, write_text_atomic

#: The figures of each episode the suite averages, in the tables' order.
_KEYS = ("mean_S", "idleness_mean", "idleness_worst", "reward_per_drone", "ctor_per_drone")
_HEADERS = ("N", "policy", "mean S", "weighted idleness", "worst idleness",
            "reward per drone", "CTOR per drone")  # fmt: skip


def _entries(args: SwarmArgs) -> dict[str, str]:
    """Report label -> policy spec: the policy ('shared' beside an independent one), the
    independent-weights one, then the baselines."""
    entries: dict[str, str] = {}
    if is_baseline(args.policy):
        entries[args.policy] = args.policy
    else:
        entries["shared" if args.independent else "policy"] = args.policy
    if args.independent:
        entries["independent"] = args.independent
    for spec in args.compare:
        entries.setdefault(spec, spec)
    return entries


def _episode_rows(results: list[dict], entries: dict[str, str], burn_in: int) -> list[dict]:
    """episodes.csv rows: one per swarm size, map and policy (with each map's family)."""
    return [
        {
            "n_drones": res["n_drones"],
            "family": res["family"],
            "map_seed": res["map_seed"],
            "policy": label,
        }
        | episode_summary(ep, burn_in)
        for res in results
        for label, spec in entries.items()
        for ep in res["episodes"][spec]
    ]


def _summary_rows(rows: list[dict], sizes: tuple[int, ...], labels: list[str]) -> list[dict]:
    """summary.csv rows: per swarm size and policy the means over its episodes."""
    summary = []
    for n in sizes:
        for label in labels:
            chosen = [r for r in rows if r["n_drones"] == n and r["policy"] == label]
            means = {k: float(np.mean([r[k] for r in chosen])) for k in _KEYS}
            summary.append({"n_drones": n, "policy": label} | means)
    return summary


def _swarm_tasks(
    args: SwarmArgs, maps: list[MapSpec], specs: tuple[str, ...]
) -> tuple[EnvConfig, list[DynamicTask]]:
    """The suite's task (its drone count aside) and the episodes to fly: every map for
    every swarm size and every policy spec."""
    saved = base_config(args)
    base = saved.replace(
        mode="dynamic",
        max_cycles=args.steps,
        temporal_update=args.temporal_update,
        **task_options(args, saved.width),
    )
    tasks = [
        task
        for n in args.n_drones
        for task in dynamic_tasks(
            maps, args.seed, base.replace(n_drones=n), specs, 1, args.action_mask, args.epsilon
        )
    ]
    return base, tasks


def run_swarm(args: SwarmArgs) -> Path:
    """N = 1, 2, 4, 8 drones: shared vs independent weights against the baselines."""
    args = apply_battery(apply_quick(args))
    entries = _entries(args)
    for spec in entries.values():
        check_policy_spec(spec)
    check_burn_in(args)
    maps = suite_maps(args.split, args.maps, args.families, args.map_dir)
    out = prepare_out(args.out, args.overwrite)
    started = time.perf_counter()
    base, tasks = _swarm_tasks(args, maps, tuple(dict.fromkeys(entries.values())))
    results = run_dynamic_tasks(tasks, args, "swarm tasks")
    seconds = time.perf_counter() - started
    rows = _episode_rows(results, entries, args.burn_in)
    families = by_family.requested(args)
    write_csv_atomic(out / "episodes.csv", rows, episode_columns(rows, families, base))
    summary = _summary_rows(rows, args.n_drones, list(entries))
    write_csv_atomic(out / "summary.csv", summary)
    figure = figures.swarm_figure(
        summary, list(entries), args.n_drones, args.temporal_update, out / "swarm.png"
    )
    t = texts.SWARM
    intro = t["intro"].format(
        sizes=list(args.n_drones), maps=len(maps), steps=args.steps,
        temporal_update=args.temporal_update, first=args.burn_in + 1, reward=base.reward,
        reward_scale=base.reward_scale,
    ) + texts.exploration_line(args.epsilon)  # fmt: skip
    table = [[r["n_drones"], r["policy"], *[r[k] for k in _KEYS]] for r in summary]
    blocks = [t["title"], intro, markdown_table(_HEADERS, table),
              t["figure"].format(figure=figure.name)]  # fmt: skip
    if families:
        main = next(iter(entries))
        trained = training_families(entries[main])
        blocks += family_blocks(rows, list(entries), main, trained, out, ("n_drones",), label=str)
    seeds = sorted({m.seed for m in maps})
    blocks += texts.zones_block(base, rows, str)
    blocks += battery_blocks(base, rows, results, entries, next(iter(entries)), out, label=str)
    blocks += [texts.settings_block(args, base, seeds, seconds), t["files"]]
    write_text_atomic(out / "report.md", texts.join(blocks))
    return out
