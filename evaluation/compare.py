"""Our figures beside the paper's: ``python -m evaluation.compare --results results``.

Reads the summaries that the evaluation suites wrote under ``--results`` (``static/``,
``patrol/``, ``patrol_paper/``, ``swarm/``, ``swarm_n4/``, ``zones_n1/`` and more, made
by the commands in :data:`COMMANDS`) and writes ``--results/README.md``: one table per
claim with the paper's figure, the target, our policy's figure, the baselines' and
whether the target holds, each number as the suite measured it, and the commands that
regenerate each.
"""

from __future__ import annotations

import csv
import dataclasses
import itertools
import sys
from pathlib import Path
from typing import Any

import tyro

from swarm_patrol.reporting import markdown_table, write_text_atomic

#: The flight-time exploration of the static suite's second flight of every area (the
#: ``*_epsilon`` folders of :data:`COMMANDS`).
STATIC_EPSILON = 0.3

#: The static suite's by-family flights of the shipped policy, one per area, flown greedily.
_STATIC_AREA_COMMANDS = {
    "static_families": "python -m evaluation.static --policy models/static_n1/policy.pt "
    "--maps 50 --runs 10 --optimum-k 8 --compare greedy --families blobs roads parcels points "
    "outlines terrain mixture rasters --workers 2 --out results/static_families",
    "static_area_60x60": "python -m evaluation.static --policy models/static_n1/policy.pt "
    "--env-config evaluation/configs/area_60x60.json --maps 50 --runs 10 --optimum-k 8 "
    "--compare greedy --families blobs roads parcels points outlines terrain mixture rasters "
    "--workers 2 --out results/static_area_60x60",
    "static_area_200x150": "python -m evaluation.static --policy models/static_n1/policy.pt "
    "--env-config evaluation/configs/area_200x150.json --maps 50 --runs 10 --optimum-k 8 "
    "--compare greedy --families blobs roads parcels points outlines terrain mixture rasters "
    "--workers 2 --out results/static_area_200x150",
}


def _exploring(folder: str, command: str) -> str:
    """``command`` (writing ``results/folder``) flown at :data:`STATIC_EPSILON` into
    ``results/folder_epsilon``: the same maps and starts."""
    return command.replace(
        f"--out results/{folder}", f"--epsilon {STATIC_EPSILON:g} --out results/{folder}_epsilon"
    )


#: The commands that make every report the page reads (run from the repository root).
COMMANDS = {
    "static": "python -m evaluation.static --policy models/static_n1/policy.pt --maps 100 "
    "--workers 2 --out results/static",
    **_STATIC_AREA_COMMANDS,
    **{f"{k}_epsilon": _exploring(k, v) for k, v in _STATIC_AREA_COMMANDS.items()},
    "patrol": "python -m evaluation.patrol --policy models/dynamic_n1/policy.pt --maps 100 "
    "--workers 2 --out results/patrol",
    "patrol_paper": "python -m evaluation.patrol --policy models/dynamic_n1/policy.pt "
    "--maps 100 --temporal-update paper --workers 2 --out results/patrol_paper",
    "patrol_families": "python -m evaluation.patrol --policy models/dynamic_n1/policy.pt "
    "--maps 50 --families blobs roads parcels points outlines terrain mixture rasters "
    "--workers 2 --out results/patrol_families",
    "patrol_families_epsilon": "python -m evaluation.patrol --policy "
    "models/dynamic_n1/policy.pt --maps 50 --families blobs roads parcels points outlines "
    "terrain mixture rasters --workers 2 --epsilon 0.05 --out results/patrol_families_epsilon",
    "swarm": "python -m evaluation.swarm --policy models/dynamic_n4_shared/policy.pt "
    "--maps 20 --n-drones 1 2 4 8 --workers 2 --out results/swarm",
    "swarm_n4": "python -m evaluation.swarm --policy models/dynamic_n4_shared/policy.pt "
    "--independent models/dynamic_n4_independent/policy.pt --maps 100 --n-drones 4 "
    "--compare zigzag greedy --workers 2 --out results/swarm_n4",
    "swarm_families": "python -m evaluation.swarm --policy models/dynamic_n4_shared/policy.pt "
    "--independent models/dynamic_n4_independent/policy.pt --maps 50 --n-drones 4 "
    "--compare zigzag greedy --families blobs roads parcels points outlines terrain mixture "
    "rasters --workers 2 --out results/swarm_families",
    "zones_n1": "python -m evaluation.patrol --policy models/zones_n1/policy.pt --maps 50 "
    "--no-fly 3 --families blobs roads parcels points outlines terrain mixture rasters "
    "--workers 2 --out results/zones_n1",
    "zones_n4": "python -m evaluation.swarm --policy models/zones_n4/policy.pt --maps 50 "
    "--n-drones 4 --no-fly 3 --compare zigzag greedy --families blobs roads parcels points "
    "outlines terrain mixture rasters --workers 2 --out results/zones_n4",
    "battery_n4": "python -m evaluation.swarm --policy models/dynamic_n4_shared/policy.pt "
    "--maps 50 --n-drones 4 --battery --compare zigzag greedy --workers 2 --out results/battery_n4",
    "gzip": "gzip -9 -kf results/static/runs.csv  # the per-run table, kept as runs.csv.gz",
    "gif": "python -m evaluation.compare --results results --gif  # a four-drone patrol",
    "page": "python -m evaluation.compare --results results",
}


@dataclasses.dataclass
class Args:
    """Options of the comparison page."""

    results: Path = Path("results")
    """Folder holding the suites' output folders; README.md is written there."""
    gif: bool = False
    """Only record the GIF of the shared-weights policy's four drones patrolling the first
    test map (150 steps) into swarm_n4/, and stop."""
    models: Path = Path("models")
    """Folder of the shipped policies (for --gif)."""


def record_gif(results: Path, models: Path) -> Path:
    """The four-drone patrol GIF of the shipped shared-weights policy."""
    from swarm_patrol.render import record_policy_gif
    from swarm_patrol.seeds import map_seeds

    return record_policy_gif(
        models / "dynamic_n4_shared" / "policy.pt", results / "swarm_n4" / GIF_NAME,
        map_seed=map_seeds("test", 1)[0], max_cycles=150,
    )  # fmt: skip


def _rows(path: Path) -> list[dict[str, str]]:
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing: run the command that makes it first")
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def _pick(rows: list[dict[str, str]], policy: str, **where: str) -> dict[str, str]:
    for row in rows:
        if row["policy"] == policy and all(row[k] == v for k, v in where.items()):
            return row
    raise ValueError(f"no row for policy {policy!r} {where} in the summary")


def _verdict(value: float, target: float, higher_is_better: bool) -> str:
    met = value >= target if higher_is_better else value <= target
    if met:
        return "met"
    return f"missed by {abs(value - target):.3f}"


def _static(results: Path) -> list[str]:
    rows = _rows(results / "static" / "summary.csv")
    policy, greedy, random = rows[0], _pick(rows, "greedy"), _pick(rows, "random")
    k8, k32, actions = (float(policy[k]) for k in ("ratio_k8", "ratio_k32", "actions_ratio"))
    table = [
        ["CTOR / optimum K=8", "92.27%", ">= 0.95", k8, float(greedy["ratio_k8"]),
         float(random["ratio_k8"]), _verdict(k8, 0.95, True)],
        ["CTOR / optimum K=32", "-", "(reported)", k32, float(greedy["ratio_k32"]),
         float(random["ratio_k32"]), "-"],
        ["actions ratio", "1.71", "<= 1.5", actions, float(greedy["actions_ratio"]),
         float(random["actions_ratio"]), _verdict(actions, 1.5, False)],
    ]  # fmt: skip
    return [
        "## Static maps, one drone (paper Table 1)\n",
        f"{policy['runs']} runs: 100 test maps x 50 random lattice starts, 200 actions each; "
        "a run's CTOR is the best along its trajectory. The paper's figures are on its own "
        "maps, against its exact optimum on 8 values per parameter (its 32-value lattice "
        "with the steps doubled twice), as our K = 8.\n",
        markdown_table(
            ["figure", "paper", "target", "policy", "greedy", "random", "target holds"], table
        ),
        f"\n[static/report.md](static/report.md) · `{COMMANDS['static']}`\n",
    ]


#: The static targets by family, of the K = 8 optimum: on the 100 m area per side of the
#: protocol, on the other areas for every family; and the share of runs allowed to end below
#: greedy's run from the same start.
STATIC_FAMILY_TARGETS = {"training": 0.95, "held-out": 0.90}
STATIC_AREA_TARGET = 0.90
STATIC_BELOW_GREEDY = 0.05
#: The static suite's by-family folders, each with its area and its target for every family
#: (None: the target of the family's side): the 100 x 100 m area, then the two others.
STATIC_AREAS = {
    "static_families": ("100 x 100 m (100 x 100 cells)", None),
    "static_area_60x60": ("60 x 60 m (60 x 60 cells)", STATIC_AREA_TARGET),
    "static_area_200x150": ("200 x 150 m (150 x 200 cells)", STATIC_AREA_TARGET),
}


def _static_family_row(
    table: list[dict[str, str]], family: str, target: float | None
) -> list[object]:
    """One family's line: its side, the policy's and greedy's CTOR over the K = 8 optimum,
    the share of the policy's runs below greedy's, and the verdicts (``target`` None: the
    target of the family's side)."""
    policy = next(r for r in table if r["family"] == family)
    greedy = _pick(table, "greedy", family=family)
    side, k8 = policy["protocol"], float(policy["ratio_k8"])
    below = float(policy["worse_than_greedy"])
    target = STATIC_FAMILY_TARGETS[side] if target is None else target
    verdict = f"{_verdict(k8, target, True)} / {_verdict(below, STATIC_BELOW_GREEDY, False)}"
    return [family, side, k8, float(greedy["ratio_k8"]), f"{below:.1%}", target, verdict]


def _static_area_table(results: Path, folder: str, target: float | None) -> list[str]:
    """One area's table by family from ``folder``'s families.csv, its means per side and
    the command that makes it."""
    headers = ["family", "side", "policy / K=8", "greedy / K=8", "runs below greedy's",
               "target", "targets hold (CTOR / below greedy)"]  # fmt: skip
    table = _rows(results / folder / "families.csv")
    rows, means = _family_table(
        table, lambda t, f, target=target: _static_family_row(t, f, target), (2,)
    )
    return [
        markdown_table(headers, rows),
        "\nMeans over the families: "
        + "; ".join(f"{side} {m:.4f}" for side, (m,) in means.items())
        + ".\n",
        f"[{folder}/report.md]({folder}/report.md) · `{COMMANDS[folder]}`\n",
    ]


def _static_families(results: Path) -> list[str]:
    text = [
        "## Static maps by map family and area\n",
        "The static policy file on 50 test maps per family x 10 random lattice starts, 200 "
        "actions each, on three areas. It was trained on the four training families of the "
        "100 m area (docs/maps.md), so the other four are held out for it, and it has never "
        "flown the other areas. Targets: 0.95 of the K = 8 optimum on a "
        "training family and 0.90 on a held-out one (their mean 0.92) on the 100 m area, 0.90 "
        "on every family of the other areas, and under 5% of runs ending below greedy's run "
        "from the same start. Each area is flown twice from the same starts: greedily, and "
        f"with flight-time exploration at epsilon {STATIC_EPSILON:g} (chosen on the "
        "validation maps of the training families, 100 m area; docs/evaluation.md).\n",
    ]
    for folder, (area, target) in STATIC_AREAS.items():
        text += [f"### {area}\n", "Flown greedily:\n"]
        text += _static_area_table(results, folder, target)
        text += [f"Flown with epsilon {STATIC_EPSILON:g}:\n"]
        text += _static_area_table(results, f"{folder}_epsilon", target)
    return text


def _patrol(results: Path, name: str, title: str) -> list[str]:
    rows = _rows(results / name / "summary.csv")
    policy, zigzag, greedy = rows[0], _pick(rows, "zigzag"), _pick(rows, "greedy")
    s_p, s_z, s_g = (float(r["mean_S"]) for r in (policy, zigzag, greedy))
    vs_z, vs_g = 1 - s_p / s_z, 1 - s_p / s_g
    default = name == "patrol"
    table = [
        ["mean S (lower is better)", "-", "-", s_p, s_z, s_g, "-"],
        ["improvement vs zig-zag", "~20%", ">= 25%" if default else "(reported)", vs_z,
         1 - s_g / s_z, "-", _verdict(vs_z, 0.25, True) if default else "-"],
        ["improvement vs greedy", "-", ">= 10%" if default else "(reported)", vs_g, "-", "-",
         _verdict(vs_g, 0.10, True) if default else "-"],
    ]  # fmt: skip
    return [
        f"## {title}\n",
        "100 test maps, one 1,000-step episode each from the same start for every policy; "
        "mean S over steps 101-1000.\n",
        markdown_table(
            ["figure", "paper", "target", "policy", "zig-zag", "greedy", "target holds"], table
        ),
        f"\n[{name}/report.md]({name}/report.md) · `{COMMANDS[name]}`\n",
    ]


#: Issue 27's patrol targets per side of the protocol: (vs greedy, vs zig-zag), each family.
FAMILY_TARGETS = {"training": (0.20, 0.30), "held-out": (0.15, 0.25)}


def _family_row(table: list[dict[str, str]], family: str) -> list[object]:
    """One family's line: its side, the three mean S, the improvements and verdicts."""
    s = {r["policy"]: float(r["mean_S"]) for r in table if r["family"] == family}
    policy = next(r for r in table if r["family"] == family)
    side, (low_g, low_z) = policy["protocol"], FAMILY_TARGETS[policy["protocol"]]
    vs_g, vs_z = 1 - s[policy["policy"]] / s["greedy"], 1 - s[policy["policy"]] / s["zigzag"]
    verdict = f"{_verdict(vs_g, low_g, True)} / {_verdict(vs_z, low_z, True)}"
    return [family, side, s[policy["policy"]], s["greedy"], s["zigzag"], vs_g, vs_z, verdict]


def _family_table(
    table: list[dict[str, str]], make_row: Any, columns: tuple[int, int]
) -> tuple[list[list[Any]], dict[str, list[float]]]:
    """Each family's row (``make_row(table, family)``; training families first) and, per
    side of the protocol that has families, the mean of the ``columns`` over them."""
    rows = [make_row(table, f) for f in dict.fromkeys(r["family"] for r in table)]
    rows.sort(key=lambda r: r[1] != "training")
    means = {}
    for side in ("training", "held-out"):
        mine = [r for r in rows if r[1] == side]
        if mine:
            means[side] = [sum(r[i] for r in mine) / len(mine) for i in columns]
    return rows, means


def _side_means(by_side: dict[str, list[float]]) -> str:
    """Each side's mean improvements against greedy and zig-zag, as a clause."""
    return "; ".join(f"{side}: {g:.1%} below greedy and {z:.1%} below zig-zag"
                     for side, (g, z) in by_side.items())  # fmt: skip


def _families(results: Path) -> list[str]:
    table = _rows(results / "patrol_families" / "families.csv")
    rows, by_side = _family_table(table, _family_row, (5, 6))
    headers = ["family", "side", "policy S", "greedy S", "zig-zag S", "vs greedy",
               "vs zig-zag", "targets (greedy / zig-zag)"]  # fmt: skip
    return [
        "## One drone's patrol by map family\n",
        "50 test maps per family, one 1,000-step episode each. The policy was trained and "
        "chosen on the training families only; it meets the held-out ones here for the "
        "first time (docs/maps.md). Targets per family: 20% below greedy and 30% below "
        "zig-zag on a training family, 15% and 25% on a held-out one.\n",
        markdown_table(headers, rows),
        f"\nMeans over the families, {_side_means(by_side)}.\n",
        "![the policy and the baselines by family](patrol_families/families.png)\n",
        "One map of each family:\n\n![one map of each family](../docs/images/families.png)\n",
        f"[patrol_families/report.md](patrol_families/report.md) · "
        f"`{COMMANDS['patrol_families']}`\n",
    ]


def _worse_than_zigzag(table: list[dict[str, str]]) -> tuple[int, int]:
    """The main policy's episodes worse than zig-zag's from the same start, and all of its
    episodes, over every family."""
    mine = [r for r in table if r["policy"] not in ("greedy", "zigzag")]
    worse = round(sum(float(r["worse_than_zigzag"]) * int(r["runs"]) for r in mine))
    return worse, sum(int(r["runs"]) for r in mine)


def _families_epsilon(results: Path) -> list[str]:
    table = _rows(results / "patrol_families_epsilon" / "families.csv")
    _, by_side = _family_table(table, _family_row, (5, 6))
    worse, episodes = _worse_than_zigzag(table)
    greedily, _ = _worse_than_zigzag(_rows(results / "patrol_families" / "families.csv"))
    return [
        "The same flights with flight-time exploration, epsilon 0.05 (chosen on the "
        "validation maps for an earlier patrol policy; docs/agents.md), which frees "
        "a drone caught in a loop of turns. "
        f"Means over the families, {_side_means(by_side)}. Episodes worse than zig-zag: "
        f"{worse} of {episodes}, against {greedily} flown greedily (round thirty-three in "
        "docs/research/training_rounds.md). The pages above fly greedily.\n",
        f"[patrol_families_epsilon/report.md](patrol_families_epsilon/report.md) · "
        f"`{COMMANDS['patrol_families_epsilon']}`\n",
    ]


#: Issue 27's four-drone target per side of the protocol: shared weights vs greedy drones.
SWARM_FAMILY_TARGETS = {"training": 0.15, "held-out": 0.12}


def _swarm_family_row(table: list[dict[str, str]], family: str) -> list[object]:
    """One family's line of the four-drone table: S of each, both learned vs greedy."""
    s = {r["policy"]: float(r["mean_S"]) for r in table if r["family"] == family}
    side = next(r["protocol"] for r in table if r["family"] == family)
    shared, independent = 1 - s["shared"] / s["greedy"], 1 - s["independent"] / s["greedy"]
    verdict = _verdict(shared, SWARM_FAMILY_TARGETS[side], True)
    return [family, side, s["shared"], s["independent"], s["greedy"], s["zigzag"], shared,
            independent, verdict]  # fmt: skip


def _swarm_families(results: Path) -> list[str]:
    table = _rows(results / "swarm_families" / "families.csv")
    rows, by_side = _family_table(table, _swarm_family_row, (6, 7))
    means = [f"{side}: shared {shared:.1%} and independent {independent:.1%} below greedy"
             for side, (shared, independent) in by_side.items()]  # fmt: skip
    headers = ["family", "side", "shared S", "independent S", "greedy S", "zig-zag S",
               "shared vs greedy", "independent vs greedy", "target (shared)"]  # fmt: skip
    return [
        "## Four drones by map family\n",
        "50 test maps per family, four drones, one 1,000-step episode each; independent "
        "greedy drones and the zig-zag split into one strip per drone as baselines. Both "
        "policies were trained and chosen on the training families only. Target per "
        "family: shared weights 15% below greedy on a training family, 12% on a held-out "
        "one.\n",
        markdown_table(headers, rows),
        f"\nMeans over the families, {'; '.join(means)}.\n",
        "![four drones by family](swarm_families/families.png)\n",
        f"[swarm_families/report.md](swarm_families/report.md) · `{COMMANDS['swarm_families']}`\n",
    ]


def _swarm(results: Path) -> list[str]:
    four = _rows(results / "swarm_n4" / "summary.csv")
    s = {p: float(_pick(four, p, n_drones="4")["mean_S"]) for p in
         ("shared", "independent", "zigzag", "greedy")}  # fmt: skip
    table = [
        [label, s[label], 1 - s[label] / s["greedy"], 1 - s[label] / s["zigzag"],
         _verdict(1 - s[label] / s["greedy"], 0.10, True)]
        for label in ("shared", "independent")
    ]  # fmt: skip
    better = min(("shared", "independent"), key=lambda p: s[p])
    other = "independent" if better == "shared" else "shared"
    lines = [
        "## Four drones on one dynamic map\n",
        "100 test maps, one 1,000-step episode each; independent greedy drones and the "
        "zig-zag partitioned into one strip per drone as baselines.\n",
        markdown_table(
            ["weights", "mean S", "vs greedy (target >= 10%)", "vs zig-zag", "target holds"],
            table,
        ),
        f"\nGreedy {s['greedy']:.4f}, zig-zag {s['zigzag']:.4f}. {better.capitalize()} weights "
        f"win: mean S {s[better]:.4f} against {s[other]:.4f} "
        f"({1 - s[better] / s[other]:.1%} lower).\n",
        f"[swarm_n4/report.md](swarm_n4/report.md) · `{COMMANDS['swarm_n4']}`\n",
        f"![four drones, shared weights, first test map](swarm_n4/{GIF_NAME})\n",
    ]
    sizes = _rows(results / "swarm" / "summary.csv")
    ns = sorted({int(r["n_drones"]) for r in sizes})
    labels = list(dict.fromkeys(r["policy"] for r in sizes))
    grid = [[n, *[float(_pick(sizes, p, n_drones=str(n))["mean_S"]) for p in labels]] for n in ns]
    shared = [row[1 + labels.index(labels[0])] for row in grid]
    falls = all(b < a for a, b in itertools.pairwise(shared))
    lines += [
        "### Mean S as the swarm grows\n",
        f"The N = 4 shared-weights policy flown by N drones ({len(ns)} sizes, the maps of "
        "the swarm report).\n",
        markdown_table(["N", *labels], grid),
        f"\nS {'falls' if falls else 'does not fall'} at every step from N = {ns[0]} to "
        f"N = {ns[-1]} for the learned policy. "
        f"[swarm/report.md](swarm/report.md) · `{COMMANDS['swarm']}`\n",
    ]
    return lines


#: Issue 29's target for the policies trained with random zones: below greedy by this much.
ZONES_TARGET = 0.15


def _zones_rows(results: Path, name: str, drones: int) -> list[list[object]]:
    """Per side of the protocol: the mean S over its families, the mean and the worst
    family's margin below greedy, the policy's states inside a zone and the verdict (on
    the worst family)."""
    table = _rows(results / name / "families.csv")
    policy = table[0]["policy"]
    episodes = _rows(results / name / "episodes.csv")
    inside = sum(int(r["in_no_fly"]) for r in episodes if r["policy"] == policy)
    out = []
    for side in ("training", "held-out"):
        s = {(r["family"], r["policy"]): float(r["mean_S"]) for r in table
             if r["protocol"] == side}  # fmt: skip
        families = list(dict.fromkeys(f for f, _ in s))
        margins = {f: 1 - s[f, policy] / s[f, "greedy"] for f in families}
        worst = min(margins, key=margins.get)
        verdict = _verdict(margins[worst], ZONES_TARGET, True)
        if inside:  # the other half of the target, whatever the margin
            verdict = f"missed: {inside} states inside a zone"
        mean = {p: sum(s[f, p] for f in families) / len(families)
                for p in (policy, "greedy", "zigzag")}  # fmt: skip
        out.append([drones, side, mean[policy], mean["greedy"], mean["zigzag"],
                    sum(margins.values()) / len(margins), f"{worst} {margins[worst]:.1%}",
                    inside, verdict])  # fmt: skip
    return out


def _zones(results: Path) -> list[str]:
    table = [*_zones_rows(results, "zones_n1", 1), *_zones_rows(results, "zones_n4", 4)]
    headers = ["drones", "families", "policy S", "greedy S", "zig-zag S", "vs greedy",
               "worst family", "states inside a zone", "target holds"]  # fmt: skip
    return [
        "## Around no-fly zones drawn anew on every map\n",
        "50 test maps per family, each map with three random no-fly zones drawn from its "
        "seed (rotated rectangles, sides 10-20% of the area's smaller side; docs/sites.md), "
        "the same for every policy; one 1,000-step episode each. The policies trained with "
        "three zones per episode on the four training map families, seeing the zones in an "
        "observation channel. The means are over each side's families. Target: 15% below "
        "greedy on every family, and no drone ever inside a zone.\n",
        markdown_table(headers, table),
        "\n![one drone around the zones, by family](zones_n1/families.png)\n",
        f"[zones_n1/report.md](zones_n1/report.md) · `{COMMANDS['zones_n1']}`\n",
        f"[zones_n4/report.md](zones_n4/report.md) · `{COMMANDS['zones_n4']}`\n",
    ]


#: Issue 30's target for the battery policy: below greedy (which comes home to charge) by
#: this much, with no drone lost in any episode.
BATTERY_TARGET = 0.10


def _batteries(results: Path) -> list[str]:
    """Four drones with batteries: the shipped four-drone policy and the baselines, each
    with the return rule."""
    episodes = _rows(results / "battery_n4" / "episodes.csv")
    policies = list(dict.fromkeys(r["policy"] for r in episodes))
    table = []
    for policy in policies:
        mine = [r for r in episodes if r["policy"] == policy]
        s = sum(float(r["mean_S"]) for r in mine) / len(mine)
        lost = sum(int(r["lost"]) for r in mine)
        with_loss = sum(1 for r in mine if int(r["lost"]))
        on_station = sum(float(r["on_station"]) for r in mine) / len(mine)
        none = sum(float(r["none_on_station"]) for r in mine) / len(mine)
        table.append([policy, s, lost, f"{with_loss} of {len(mine)}", on_station, none])
    s = {row[0]: row[1] for row in table}
    margin = 1 - s[policies[0]] / s["greedy"]
    verdict = _verdict(margin, BATTERY_TARGET, True)
    if table[0][2]:
        verdict = f"missed: {table[0][2]} drones lost"
    headers = ["policy", "mean S", "drones lost", "episodes with a loss", "share on station",
               "steps with none on station"]  # fmt: skip
    return [
        "## Four drones with batteries and one charging base\n",
        "50 test maps (drawn from the policy's four training families, as its saved "
        "config draws them), four drones, one 5,000-step episode each (three battery cycles), "
        "every drone starting full; one base at the middle of the low-y edge; "
        "docs/batteries.md's defaults (20 minutes of hover at 2 s a step, 30 minutes to "
        "charge). Every policy flies with the same return rule: a drone comes home when "
        "its battery holds the way home plus a margin, or, in its first flight, when its "
        "turn in the relay comes, and charges full. The policy is `models/dynamic_n4_shared`"
        " on station. Target: mean S 10% below greedy's, no drone ever lost. "
        f"The policy is {margin:.1%} below greedy: {verdict}.\n",
        markdown_table(headers, table),
        "\n![coverage and the batteries on the first map](battery_n4/batteries.png)\n",
        f"[battery_n4/report.md](battery_n4/report.md) · `{COMMANDS['battery_n4']}`\n",
    ]


PATROL_TITLE = "Patrolling, one drone (paper Fig. 7), resolution-aware update (default)"
GIF_NAME = "patrol_4_drones_shared.gif"


#: The recipes behind the targets, and where the record of how they were reached is.
HOW = """## How the targets were reached

The static policy is two seeds of the `static_families` recipe (PQN on the optimum
teacher's roll-in, a 200 m view, the best-so-far reward, advantage learning, action masks,
on the four training map families with 256 env copies, pixels that show the mean of the
cells under them and a ladder of exploration rates over the copies), trained side by
side on one core each, acting as one ensemble. The patrol
policy is two seeds of the `patrol_families` recipe (PQN, one drone in each of 256 env
copies on the coverage-score reward, four map families, a 200 m view that shows the whole
area, a ladder of exploration rates over the copies) acting as one ensemble, over the
actions its mask allows. The four-drone
policies are the `swarm_families` recipe: the same learner with four drones in each copy,
each seeing the others' footprints, with shared or independent weights. The zone policies
are the `patrol_zones` and `swarm_zones` recipes: `patrol_families` (with a 128 m view)
and `swarm_families` with three random no-fly zones per episode and the zones channel
(`patrol_zones` two seeds as one ensemble, like `patrol_families`). What was tried on the way is in
[docs/research/history.md](../docs/research/history.md); the runs and their figures are
in [docs/research/training_rounds.md](../docs/research/training_rounds.md).
"""


def main(args: Args) -> Path:
    results = args.results
    if args.gif:
        return record_gif(results, args.models)
    text = [
        "# Results: the shipped policies against the paper and the baselines\n",
        "Every figure is read from the suites' summary.csv files as measured, on held-out "
        "test maps (seeds 2,000,000 on) never used in training or tuning; policies act "
        "greedily on their own observations (unless a table says it explores), over the "
        "actions their drone's action mask allows (those no range blocks). The policies are "
        "in `models/` (each with its training command); the exact optimum and the greedy "
        "baseline read the whole map and are references, not policies. The static suite's "
        "per-run table is kept gzipped (`static/runs.csv.gz`).\n",
        *_static(results),
        *_static_families(results),
        *_patrol(results, "patrol", PATROL_TITLE),
        *_patrol(results, "patrol_paper", "Patrolling, one drone, the paper's eq. 21 update"),
        *_families(results),
        *_families_epsilon(results),
        *_swarm(results),
        *_swarm_families(results),
        *_zones(results),
        *_batteries(results),
        HOW,
        "## Regenerate\n",
        "```bash\n" + "\n".join(COMMANDS.values()) + "\n```\n",
    ]
    out = results / "README.md"
    write_text_atomic(out, "\n".join(text))
    return out


if __name__ == "__main__":
    try:
        path = main(tyro.cli(Args, description=__doc__))
    except (FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
    print(f"written: {path}")
