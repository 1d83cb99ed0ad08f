"""Per-family figures of a suite flown with ``--families`` or ``--map-dir``: the rows of
``families.csv``, the spread across families and the worst family (docs/evaluation.md).

Rows are a suite's per-run rows with ``family``, ``policy``, ``map_seed`` and (where a
map has several runs) ``run``; two runs of different policies with the same of these
(and of ``groups``, as the swarm size) started from the same states.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from swarm_patrol.reporting import markdown_table

#: Difference below which two runs' figures count as a tie, not as one worse.
TIE = 1e-12


def requested(args: Any) -> bool:
    """Whether a suite's args ask for maps by family (``--families`` or ``--map-dir``);
    without either it writes the files it always wrote."""
    return bool(args.families) or bool(args.map_dir)


def _start(row: Mapping[str, Any], groups: Sequence[str]) -> tuple:
    """What identifies a run's map and start states."""
    return (row["family"], row["map_seed"], row.get("run", 0), *(row[g] for g in groups))


def _mean(values: Sequence[float]) -> float:
    values = [v for v in values if not math.isnan(v)]
    return float(np.mean(values)) if values else math.nan


def family_rows(
    rows: Sequence[Mapping[str, Any]],
    policies: Sequence[str],
    means: Sequence[str],
    compare: tuple[str, str, bool] | None,
    groups: Sequence[str] = (),
    label: Callable[[str], str] = str,
) -> list[dict[str, Any]]:
    """One row per group, family and policy: ``runs``, the mean of each of ``means``, and
    ``worse_than_<reference>``, the share of its runs that ended worse than the reference
    policy's run from the same start (NaN for the reference itself or without it).

    Args:
        rows: The suite's per-run rows.
        policies: The ``policy`` values of ``rows``, in report order.
        means: The columns to average.
        compare: ``(reference, column, higher_is_better)``: the policy to compare with and
            the column that decides; None for no comparison column.
        groups: Columns that split the rows further (before the family), as ``n_drones``.
        label: How ``families.csv`` names a policy.
    """
    reference, column, higher = compare if compare else (None, "", True)
    present = reference is not None and reference in policies
    base = {_start(r, groups): r[column] for r in rows if present and r["policy"] == reference}
    out = []
    keys = dict.fromkeys((*(r[g] for g in groups), r["family"]) for r in rows)
    for key in keys:
        *group, family = key
        for spec in policies:
            chosen = [
                r for r in rows
                if r["family"] == family and r["policy"] == spec
                and all(r[g] == v for g, v in zip(groups, group, strict=True))
            ]  # fmt: skip
            row = dict(zip(groups, group, strict=True))
            row |= {"family": family, "policy": label(spec), "runs": len(chosen)}
            row |= {m: _mean([r[m] for r in chosen]) for m in means}
            if compare is not None:
                worse = math.nan
                if present and spec != reference and chosen:
                    gaps = [r[column] - base[_start(r, groups)] for r in chosen]
                    worse = float(np.mean([(-g if higher else g) > TIE for g in gaps]))
                row[f"worse_than_{reference}"] = worse
            out.append(row)
    return out


def spread(
    table: Sequence[Mapping[str, Any]], policy: str, column: str, higher_is_better: bool
) -> dict[str, Any] | None:
    """A policy's ``column`` across families: the best and worst family and the spread
    (best minus worst, in the column's units); None with fewer than one family."""
    values = {r["family"]: r[column] for r in table if r["policy"] == policy}
    values = {f: v for f, v in values.items() if not math.isnan(v)}
    if not values:
        return None
    order = sorted(values, key=values.get, reverse=higher_is_better)
    best, worst = order[0], order[-1]
    return {
        "best": best,
        "best_value": values[best],
        "worst": worst,
        "worst_value": values[worst],
        "spread": abs(values[best] - values[worst]),
    }


def mark_protocol(table: Sequence[dict[str, Any]], trained: Sequence[str]) -> None:
    """Adds ``protocol`` to each row: ``training`` where its family is one the reported
    policy trained on (``trained``, from its checkpoint), else ``held-out``; nothing when
    ``trained`` is empty (a baseline records no families)."""
    if not trained:
        return
    for row in table:
        row["protocol"] = "training" if row["family"] in trained else "held-out"


def protocol_rows(
    table: Sequence[Mapping[str, Any]],
    column: str,
    higher_is_better: bool,
    groups: Sequence[str] = (),
) -> list[dict[str, Any]]:
    """Per group, policy and side of the protocol (rows marked by :func:`mark_protocol`):
    the families, the mean of ``column`` over them (each family weighted equally) and the
    worst family with its value."""
    out = []
    order = {p: i for i, p in enumerate(dict.fromkeys(r["policy"] for r in table))}
    keys = dict.fromkeys((*(r[g] for g in groups), r["policy"], r["protocol"]) for r in table)
    for *group, policy, side in sorted(
        keys, key=lambda k: (k[:-2], order[k[-2]], k[-1] != "training")
    ):
        chosen = [
            r for r in table
            if (*(r[g] for g in groups), r["policy"], r["protocol"]) == (*group, policy, side)
            and not math.isnan(r[column])
        ]  # fmt: skip
        if not chosen:
            continue
        worst = (min if higher_is_better else max)(chosen, key=lambda r: r[column])
        row = dict(zip(groups, group, strict=True))
        row |= {"policy": policy, "families": side, "count": len(chosen)}
        row |= {column: _mean([r[column] for r in chosen]), "worst": worst["family"]}
        out.append(row | {f"worst_{column}": worst[column]})
    return out


def table_block(table: Sequence[Mapping[str, Any]]) -> str:
    """``families.csv``'s rows as a markdown table."""
    headers = list(table[0])
    return markdown_table(headers, [[row[h] for h in headers] for row in table])
