"""Static maps, paper Table 1: :func:`run_static`.

Per held-out map the exact optimum (eq. 19 over the K^6 lattice) at K = 8 (the paper's
comparable setting) and K = 32, and runs from random lattice starts; a run's CTOR is the
best CTOR along its trajectory; CTOR over optimum per map and on average; the actions
ratio (steps taken to first reach the best state over
:func:`swarm_patrol.optimal.min_actions` from the start to it); how the runs spread, by
the distance from the start's view to the optimum's; a figure of solutions on the map
like the paper's Fig. 6.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from swarm_patrol.config import EnvConfig
from swarm_patrol.core.kinematics import DroneStates, Lattice
from swarm_patrol.eval import by_family, figures, texts
from swarm_patrol.eval.args import StaticArgs, apply_quick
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
from swarm_patrol.optimal import exact_optimum, min_actions, net_moves
from swarm_patrol.reporting import markdown_table, prepare_out, write_csv_atomic, write_text_atomic

#: Ground distances (m) from the start's view to the optimum's that the report bins.
DISTANCE_BINS = ((0.0, 20.0), (20.0, 40.0), (40.0, 60.0), (60.0, 80.0), (80.0, math.inf))

#: Columns of the report's spread table: key in :func:`ratio_spread` -> header.
SPREAD_COLUMNS = {
    "at_least_0.95": ">= 0.95",
    "at_least_0.9": ">= 0.9",
    "below_0.8": "< 0.8",
    "p10": "10th pct",
    "p25": "25th pct",
    "median": "median",
}

#: Columns of runs.csv before and after the ratios to each optimum.
_RUN_FIELDS = ("map_seed", "policy", "run", "start_ctor", "best_ctor", "best_step",
               "min_actions", "min_actions_exact", "actions_ratio")  # fmt: skip
_RUN_TAIL = ("optimum_distance", "start_state", "best_state")


@dataclasses.dataclass(frozen=True)
class _StaticTask:
    map: MapSpec
    seed: int
    config: EnvConfig
    policies: tuple[str, ...]
    runs: int
    optimum_k: tuple[int, ...]
    optimum_threads: int | None
    action_mask: bool = True
    known_optima: dict[int, dict[str, Any]] | None = None  # K -> {"ctor", "state"} to reuse
    epsilon: float = 0.0  # the learned policies' (run_episodes); baselines fly as they are


def best_along(episode: Episode, config: EnvConfig) -> dict[str, Any]:
    """Drone 0's best CTOR along a static episode and the actions ratio to reach it."""
    ctor = episode.ctor[:, 0]
    t_best = int(np.argmax(ctor))  # the first time the best value is reached
    lattice = Lattice.from_config(config)
    k = lattice.size
    ends = DroneStates.from_array(episode.states[[0, t_best], 0], lattice, config)
    headings = np.rint(np.mod(episode.states[:t_best, 0, 3], 2 * math.pi) / (2 * math.pi / k))
    moves = net_moves(
        episode.actions[:t_best, 0], headings.astype(np.int64) % k, episode.blocked[:t_best, 0], k
    )
    needed = min_actions(ends.index[0], ends.index[1], moves, k)
    return {
        "start_ctor": float(ctor[0]),
        "best_ctor": float(ctor[t_best]),
        "best_step": t_best,
        "best_state": episode.states[t_best, 0].copy(),
        "min_actions": needed.total,
        "min_actions_exact": needed.exact,
        "actions_ratio": t_best / needed.total if needed.total > 0 else math.nan,
    }


def read_optima(
    path: str | os.PathLike[str], seeds: Sequence[int], ks: Sequence[int]
) -> dict[int, dict[int, dict[str, Any]]]:
    """The exact optima of ``seeds`` recorded in a static report's ``maps.csv``.

    Returns ``{map_seed: {K: {"ctor", "state", "seconds"}}}`` for the K of ``ks`` the file
    has (the others are searched again).

    Raises:
        FileNotFoundError: If ``path`` does not exist.
        ValueError: If the file is malformed or lacks a map seed of ``seeds``.
    """
    import csv

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"--optima-from: {str(path)!r} does not exist")
    with path.open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    if not rows or "map_seed" not in rows[0]:
        raise ValueError(f"--optima-from: {str(path)!r} is not a static report's maps.csv")
    present = [k for k in ks if f"optimum_k{k}" in rows[0] and f"optimum_k{k}_state" in rows[0]]
    out: dict[int, dict[int, dict[str, Any]]] = {}
    try:
        for row in rows:
            out[int(row["map_seed"])] = {
                k: {
                    "ctor": float(row[f"optimum_k{k}"]),
                    "state": np.asarray(json.loads(row[f"optimum_k{k}_state"]), dtype=float),
                    "seconds": float(row.get(f"optimum_k{k}_seconds") or 0.0),
                }
                for k in present
            }
    except (TypeError, ValueError, KeyError) as err:
        raise ValueError(f"--optima-from: {str(path)!r} has a malformed row: {err}") from err
    missing = [s for s in seeds if s not in out]
    if missing:
        raise ValueError(
            f"--optima-from: {str(path)!r} lacks map seeds {missing[:5]}"
            f"{' ...' if len(missing) > 5 else ''}; it must come from a report on the same "
            "--split with at least as many --maps"
        )
    return {s: out[s] for s in seeds}


def _checked_optimum(
    relevance: np.ndarray, k: int, known: dict[str, Any], config: EnvConfig, map_seed: int
) -> dict[str, Any]:
    """A recorded optimum, once its state's CTOR on this map is recomputed and matches."""
    from swarm_patrol.optimal import ctor_of_states

    state = np.asarray(known["state"], dtype=float)
    if state.shape != (6,):
        raise ValueError(f"--optima-from: map {map_seed}, K={k}: the state must have 6 values")
    value = float(ctor_of_states(state[None], relevance, config)[0])
    if not math.isclose(value, known["ctor"], rel_tol=1e-9, abs_tol=1e-12):
        raise ValueError(
            f"--optima-from: map {map_seed}, K={k}: the recorded optimum {known['ctor']!r} "
            f"is not its state's CTOR on this map ({value!r}); the file comes from other "
            "maps or another environment config"
        )
    return {"ctor": float(known["ctor"]), "state": state, "seconds": float(known["seconds"])}


def _optima(task: _StaticTask, relevance: np.ndarray) -> dict[int, dict[str, Any]]:
    """K -> the exact optimum of the task's map: recorded (and checked) or searched."""
    optima = {}
    for k in task.optimum_k:
        if task.known_optima and k in task.known_optima:
            optima[k] = _checked_optimum(
                relevance, k, task.known_optima[k], task.config, task.map.seed
            )
            continue
        result = exact_optimum(
            relevance, k, config=task.config, top=1, threads=task.optimum_threads
        )
        optima[k] = {"ctor": result.ctor, "state": result.state, "seconds": result.seconds}
    return optima


def static_map_task(task: _StaticTask) -> dict[str, Any]:
    """One map's optima and every policy's runs (each policy's runs stepped together)."""
    cfg, map_seed = task.config, task.map.seed
    relevance = task.map.load(cfg.map_shape)
    optima = _optima(task, relevance)
    starts = [start_states(task.seed, map_seed, run, cfg) for run in range(task.runs)]
    run_seeds = [task.seed + run for run in range(task.runs)]
    runs = []
    for spec in task.policies:
        episodes = run_episodes(
            cfg, spec, [relevance] * task.runs, starts, run_seeds, action_mask=task.action_mask,
            epsilon=0.0 if is_baseline(spec) else task.epsilon,
        )  # fmt: skip
        for run, (start, episode) in enumerate(zip(starts, episodes, strict=True)):
            row = best_along(episode, cfg)
            row.update(policy=spec, run=run, map_seed=map_seed, start_state=start[0])
            row["family"] = task.map.family
            runs.append(row)
    family = task.map.family
    return {
        "map_seed": map_seed, "family": family, "path": task.map.path, "relevance": relevance,
        "optima": optima, "runs": runs,
    }  # fmt: skip


def view_centre(state: np.ndarray, cfg: EnvConfig) -> np.ndarray:
    """Ground point (x, y) at the centre (corner mean) of a state's footprint."""
    from swarm_patrol.core.camera import footprint

    return footprint(state[None], cfg.sensor_width, cfg.sensor_height)[0].mean(axis=0)


def by_distance(rows: Sequence[Mapping[str, Any]], column: str) -> list[str]:
    """Per distance bin: 'runs: mean ratio, fraction < 0.8' ('-' for an empty bin)."""
    cells = []
    for lo, hi in DISTANCE_BINS:
        ratios = [r[column] for r in rows if lo <= r["optimum_distance"] < hi]
        ratios = [v for v in ratios if not math.isnan(v)]
        if ratios:
            low = float(np.mean(np.array(ratios) < 0.8))
            cells.append(f"{len(ratios)}: {np.mean(ratios):.4f}, {low:.3f}")
        else:
            cells.append("-")
    return cells


def ratio_spread(ratios: Sequence[float]) -> dict[str, Any]:
    """Fractions of runs at or above 0.95 and 0.9 of the optimum, below 0.8, and quantiles.

    Runs on maps whose optimum is 0 (ratio NaN) are left out, as in the means.
    """
    values = np.array([r for r in ratios if not math.isnan(r)], dtype=np.float64)
    if values.size == 0:
        return {"ratios": values} | {key: math.nan for key in SPREAD_COLUMNS}
    return {
        "ratios": values,
        "at_least_0.95": float(np.mean(values >= 0.95)),
        "at_least_0.9": float(np.mean(values >= 0.9)),
        "below_0.8": float(np.mean(values < 0.8)),
        "p10": float(np.quantile(values, 0.1)),
        "p25": float(np.quantile(values, 0.25)),
        "median": float(np.median(values)),
    }


def _mean(values: list[float]) -> float:
    """The mean of the values that are not NaN (NaN if none)."""
    values = [v for v in values if not math.isnan(v)]
    return float(np.mean(values)) if values else math.nan


def _tasks(args: StaticArgs, cfg: EnvConfig, maps: list[MapSpec]) -> list[_StaticTask]:
    """One task per map (one thread for the optimum's search when tasks run in a pool).

    Raises:
        ValueError: ``--optima-from`` with ``--families`` or ``--map-dir``.
    """
    policies = tuple(policy_list(args.policy, args.compare))
    threads = 1 if args.workers > 1 else None
    if args.optima_from and by_family.requested(args):
        raise ValueError("--optima-from reuses blob maps' optima: not with --families/--map-dir")
    seeds = [m.seed for m in maps]
    known = read_optima(args.optima_from, seeds, args.optimum_k) if args.optima_from else {}
    ks = tuple(args.optimum_k)
    return [
        _StaticTask(m, args.seed, cfg, policies, args.runs, ks, threads, args.action_mask,
                    known.get(m.seed), args.epsilon)
        for m in maps
    ]  # fmt: skip


def _map_row(res: Mapping[str, Any], ks: Sequence[int], families: bool) -> dict[str, Any]:
    """A maps.csv row: the optima's CTOR, state and search time per K (with ``families``,
    first the map's family and file)."""
    opt = res["optima"]
    head = {"family": res["family"], "map_file": res["path"] or ""} if families else {}
    return (
        head
        | {"map_seed": res["map_seed"]}
        | {f"optimum_k{k}": opt[k]["ctor"] for k in ks}
        | {f"optimum_k{k}_state": json.dumps(opt[k]["state"].tolist()) for k in ks}
        | {f"optimum_k{k}_seconds": opt[k]["seconds"] for k in ks}
    )


def _run_rows(results: list[dict[str, Any]], ks: Sequence[int], cfg: EnvConfig) -> list[dict]:
    """runs.csv rows: each run's figures, its ratio to each optimum and its start's
    ground distance to the first optimum's view (states as JSON lists)."""
    rows = []
    for res in results:
        opt = res["optima"]
        goal = view_centre(opt[ks[0]]["state"], cfg)  # once per map, for every run
        for row in res["runs"]:
            flat = {
                key: (json.dumps(value.tolist()) if isinstance(value, np.ndarray) else value)
                for key, value in row.items()
            }
            for k in ks:
                flat[f"ratio_k{k}"] = (
                    row["best_ctor"] / opt[k]["ctor"] if opt[k]["ctor"] else math.nan
                )
            flat["optimum_distance"] = float(
                np.hypot(*(goal - view_centre(row["start_state"], cfg)))
            )
            rows.append(flat)
    return rows


def _table1(results: list[dict[str, Any]], main: str, ks: Sequence[int], families: bool) -> str:
    """Table 1: per map the optima, the main policy's mean best CTOR, their ratios and the
    actions ratio, and the means over maps."""
    headers = ["map", *[f"BF K={k} (×100)" for k in ks], f"{policy_label(main)} CTOR (×100)"]
    headers += [f"/ BF K={k}" for k in ks] + ["actions ratio"]
    table = []
    for res in results:
        mine = [r for r in res["runs"] if r["policy"] == main]
        best = _mean([r["best_ctor"] for r in mine])
        name = f"{res['family']} {res['map_seed']}" if families else res["map_seed"]
        row = [name, *[100 * res["optima"][k]["ctor"] for k in ks], 100 * best]
        row += [best / res["optima"][k]["ctor"] for k in ks]
        row += [_mean([r["actions_ratio"] for r in mine])]
        table.append(row)
    average = ["mean", *[_mean([r[i] for r in table]) for i in range(1, len(headers))]]
    return markdown_table(headers, [*table, average])


def _summary(run_rows: list[dict], policies: Sequence[str], ks: Sequence[int]) -> list[list]:
    """Per policy: runs, mean best CTOR, ratios, actions ratio and the k = 0 fractions."""
    summary = []
    for spec in policies:
        rows = [r for r in run_rows if r["policy"] == spec]
        summary.append(
            [policy_label(spec), len(rows), _mean([r["best_ctor"] for r in rows])]
            + [_mean([r[f"ratio_k{k}"] for r in rows]) for k in ks]
            + [
                _mean([r["actions_ratio"] for r in rows]),
                float(np.mean([r["start_ctor"] == 0.0 for r in rows])),
                float(np.mean([r["best_ctor"] == 0.0 for r in rows])),
            ]
        )
    return summary


def _spread_tables(
    spread: Mapping[str, dict[str, Any]], run_rows: list[dict], column: str
) -> list[str]:
    """The spread table (of :func:`ratio_spread` per policy) and the by-distance table of
    ``column`` (the first ratio)."""
    policies = list(spread)
    fractions = markdown_table(
        ["policy", "runs", *SPREAD_COLUMNS.values()],
        [
            [policy_label(s), len(spread[s]["ratios"])] + [spread[s][key] for key in SPREAD_COLUMNS]
            for s in policies
        ],
    )
    bins = [f"{lo:g}-{hi:g} m" if hi < math.inf else f">= {lo:g} m" for lo, hi in DISTANCE_BINS]
    distances = markdown_table(
        ["policy", *bins],
        [
            [policy_label(s), *by_distance([r for r in run_rows if r["policy"] == s], column)]
            for s in policies
        ],
    )
    return [fractions, distances]


def run_static(args: StaticArgs) -> Path:
    """Paper Table 1 on held-out maps; writes report.md, CSVs and figures into ``args.out``."""
    args = apply_quick(args)
    policies = tuple(policy_list(args.policy, args.compare))
    for spec in policies:
        check_policy_spec(spec)
    maps = suite_maps(args.split, args.maps, args.families, args.map_dir)
    out = prepare_out(args.out, args.overwrite)
    started = time.perf_counter()
    cfg = base_config(args).replace(mode="static", n_drones=1, max_cycles=args.steps)
    tasks = _tasks(args, cfg, maps)
    results = run_tasks(
        static_map_task, tasks, args.workers, "static maps", args.executor, args.address
    )
    seconds = time.perf_counter() - started
    ks, families = tuple(args.optimum_k), by_family.requested(args)
    run_rows = _run_rows(results, ks, cfg)
    ratios = [f"ratio_k{k}" for k in ks]
    head = ("family",) if families else ()
    write_csv_atomic(out / "runs.csv", run_rows, [*head, *_RUN_FIELDS, *ratios, *_RUN_TAIL])
    write_csv_atomic(out / "maps.csv", [_map_row(res, ks, families) for res in results])
    summary = _summary(run_rows, policies, ks)
    fields = ["policy", "runs", "best_ctor", *ratios, "actions_ratio", "start_k0", "best_k0"]
    write_csv_atomic(out / "summary.csv", [dict(zip(fields, r, strict=True)) for r in summary])
    blocks = _report(args, cfg, len(maps), results, run_rows, summary, out)
    if families:
        blocks += _family_blocks(args, run_rows, policies, ks, out)
    seeds = sorted({m.seed for m in maps})
    blocks += [texts.settings_block(args, cfg, seeds, seconds), texts.STATIC["files"]]
    write_text_atomic(out / "report.md", texts.join(blocks))
    return out


def _family_blocks(
    args: StaticArgs, run_rows: list[dict], policies: Sequence[str], ks: Sequence[int], out: Path
) -> list[str]:
    """Writes families.csv; the report's section by family: the table, the main policy's
    spread across families and its share of runs below greedy's from the same start."""
    column = f"ratio_k{ks[0]}"
    means = ["best_ctor", *[f"ratio_k{k}" for k in ks]]
    table = by_family.family_rows(
        run_rows, policies, means, ("greedy", "best_ctor", True), label=policy_label
    )
    trained = training_families(args.policy)
    by_family.mark_protocol(table, trained)
    write_csv_atomic(out / "families.csv", table)
    main = policy_label(args.policy)
    found = by_family.spread(table, main, column, higher_is_better=True)
    worse = [r["worse_than_greedy"] for r in table if r["policy"] == main]
    t = texts.STATIC_FAMILIES
    measure = t["measure"].format(k=ks[0])
    picture = figures.family_figure(table, column, measure, out / "families.png")
    blocks = [t["title"], t["intro"], by_family.table_block(table)]
    blocks += [texts.FAMILY_FIGURE.format(figure=picture.name)]
    blocks += texts.family_sentences(t, found, main, measure, worse)
    return blocks + texts.protocol_block(table, main, trained, column, True)


def _report(
    args: StaticArgs,
    cfg: EnvConfig,
    n_maps: int,
    results: list[dict[str, Any]],
    run_rows: list[dict],
    summary: list[list],
    out: Path,
) -> list[str]:
    """The report's blocks up to its settings; draws the two figures they link."""
    t, main, ks = texts.STATIC, args.policy, tuple(args.optimum_k)
    policies = policy_list(args.policy, args.compare)
    column = f"ratio_k{ks[0]}"
    spread = {s: ratio_spread([r[column] for r in run_rows if r["policy"] == s]) for s in policies}
    solutions = figures.solutions_figure(results[0], main, ks, cfg, out / "solutions.png")
    spread_png = figures.spread_figure(spread, ks[0], out / "run_ratios.png")
    fractions, distances = _spread_tables(spread, run_rows, column)
    exact = {bool(r["min_actions_exact"]) for r in run_rows} == {True}
    headers = ["policy", "runs", "best CTOR", *[f"/ BF K={k}" for k in ks], "actions ratio"]
    return [
        t["title"],
        t["intro"].format(policy=policy_label(main), maps=n_maps, runs=args.runs,
                          lattice=cfg.lattice_size, steps=args.steps)
        + texts.exploration_line(args.epsilon),
        t["table1"],
        _table1(results, main, ks, by_family.requested(args)),
        t["policies"],
        markdown_table([*headers, "start k=0", "best k=0"], summary),
        t["k0"],
        t["spread"].format(k=ks[0]),
        fractions,
        t["spread_note"].format(figure=spread_png.name),
        t["distance"].format(k=ks[0]),
        distances,
        t["actions_title"],
        t["actions"].format(exactness=t["all_exact"] if exact else t["some_bounds"]),
        t["off_lattice"],
        t["solutions"].format(figure=solutions.name),
    ]  # fmt: skip
