"""The suites' figures, each saved atomically as a PNG; matplotlib is imported only here,
inside the functions that draw."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from swarm_patrol.config import EnvConfig
from swarm_patrol.eval.policies import policy_label
from swarm_patrol.reporting import save_figure_atomic


def _map_axes(ax: Any, relevance: np.ndarray, config: EnvConfig, title: str) -> None:
    """The relevance map on ``ax`` in ground coordinates, without ticks."""
    ax.imshow(
        relevance,
        origin="lower",
        extent=(0, config.width, 0, config.height),
        cmap="viridis",
        interpolation="nearest",
    )
    ax.set_xlim(0, config.width)
    ax.set_ylim(0, config.height)
    ax.set_title(title, fontsize=9)
    ax.set_xticks([])
    ax.set_yticks([])


def _draw_drone(ax: Any, state: np.ndarray, config: EnvConfig, colour: str) -> None:
    """A drone's footprint outline, its position and heading."""
    from matplotlib.patches import Polygon

    from swarm_patrol.core.camera import footprint

    corners = footprint(state, config.sensor_width, config.sensor_height)
    ax.add_patch(Polygon(corners, closed=True, fill=False, edgecolor=colour, linewidth=1.5))
    x, y, psi = state[0], state[1], state[3]
    ax.plot([x], [y], marker="o", color=colour, markersize=4)
    ax.arrow(x, y, 4 * math.cos(psi), 4 * math.sin(psi), color=colour, width=0.4)


def solutions_figure(
    result: Mapping[str, Any], main: str, ks: tuple[int, ...], cfg: EnvConfig, path: Path
) -> Path:
    """Static suite: the exact optima and three of ``main``'s best states on one map (cf.
    paper Fig. 6)."""
    from matplotlib.figure import Figure

    mine = [r for r in result["runs"] if r["policy"] == main][:3]
    panels = [
        (f"BF K={k}: CTOR {result['optima'][k]['ctor']:.4f}", result["optima"][k]["state"])
        for k in ks
    ]
    panels += [
        (f"{policy_label(main)} run {r['run']}: {r['best_ctor']:.4f}", r["best_state"])
        for r in mine
    ]
    figure = Figure(figsize=(3 * len(panels), 3.2), dpi=100)
    for i, (title, state) in enumerate(panels):
        ax = figure.add_subplot(1, len(panels), i + 1)
        _map_axes(ax, result["relevance"], cfg, title)
        _draw_drone(ax, state, cfg, "red" if i < len(ks) else "white")
    figure.suptitle(f"Solutions on map {result['map_seed']} (cf. paper Fig. 6)", fontsize=10)
    figure.tight_layout()
    save_figure_atomic(figure, path)
    return path


def spread_figure(spread: Mapping[str, Mapping[str, Any]], k: int, path: Path) -> Path:
    """Static suite: histogram of each policy's run ratios (best CTOR / BF K=k), one
    outline per policy."""
    from matplotlib.figure import Figure

    figure = Figure(figsize=(6.4, 3.6), dpi=100)
    ax = figure.add_subplot(1, 1, 1)
    top = max([1.05, *[float(s["ratios"].max()) for s in spread.values() if s["ratios"].size]])
    bins = np.linspace(0.0, top, 43)
    for spec, s in spread.items():
        if s["ratios"].size:
            weights = np.full(s["ratios"].size, 1.0 / s["ratios"].size)
            ax.hist(
                s["ratios"],
                bins=bins,
                weights=weights,
                histtype="step",
                linewidth=1.5,
                label=f"{policy_label(spec)} (median {s['median']:.3f})",
            )
    ax.set_xlabel(f"run's best CTOR / exact optimum K={k}")
    ax.set_ylabel("fraction of runs")
    ax.legend(fontsize=8, loc="upper left")
    figure.tight_layout()
    save_figure_atomic(figure, path)
    return path


def coverage_figure(
    curves: Mapping[str, np.ndarray],
    policies: Sequence[str],
    map_seed: int,
    burn_in: int,
    temporal_update: str,
    path: Path,
) -> Path:
    """Patrol suite: S_t of every policy on the first map and averaged over episodes."""
    from matplotlib.figure import Figure

    figure = Figure(figsize=(10, 3.6), dpi=100)
    panels = (
        (f"map {map_seed}", lambda c: c[0]),
        (f"mean of {len(next(iter(curves.values())))} episodes", lambda c: c.mean(axis=0)),
    )
    for i, (title, pick) in enumerate(panels):
        ax = figure.add_subplot(1, 2, i + 1)
        for spec in policies:
            ax.plot(pick(curves[spec]), label=policy_label(spec), linewidth=1)
        ax.axvline(burn_in, color="grey", linestyle=":", linewidth=1)
        ax.set_xlabel("step t")
        ax.set_ylabel("coverage score S_t (lower is better)")
        ax.set_title(title, fontsize=10)
        ax.legend(fontsize=8)
    figure.suptitle(f"Coverage score ({temporal_update} temporal update)", fontsize=10)
    figure.tight_layout()
    save_figure_atomic(figure, path)
    return path


def swarm_figure(
    rows: Sequence[Mapping[str, Any]],
    labels: Sequence[str],
    sizes: Sequence[int],
    temporal_update: str,
    path: Path,
) -> Path:
    """Swarm suite: mean S and weighted idleness of every policy against the swarm size."""
    from matplotlib.figure import Figure

    figure = Figure(figsize=(10, 3.6), dpi=100)
    for i, (key, name) in enumerate(
        (("mean_S", "mean coverage score S"), ("idleness_mean", "weighted idleness (steps)"))
    ):
        ax = figure.add_subplot(1, 2, i + 1)
        for label in labels:
            points = [(r["n_drones"], r[key]) for r in rows if r["policy"] == label]
            ax.plot(*zip(*points, strict=True), marker="o", label=label)
        ax.set_xscale("log", base=2)
        ax.set_xticks(list(sizes), [str(n) for n in sizes])
        ax.set_xlabel("drones N")
        ax.set_ylabel(name)
        ax.legend(fontsize=8)
    figure.suptitle(f"Swarm size ({temporal_update} temporal update; lower is better)", fontsize=10)
    figure.tight_layout()
    save_figure_atomic(figure, path)
    return path


def family_figure(table: Sequence[Mapping[str, Any]], column: str, label: str, path: Path) -> Path:
    """Suites by family: one bar per policy and family of ``column`` (families.csv's
    rows), the families a policy trained on first and the held-out ones shaded."""
    from matplotlib.figure import Figure

    families = list(dict.fromkeys(r["family"] for r in table))
    held = [f for f in families if any(r.get("protocol") == "held-out" for r in table
                                       if r["family"] == f)]  # fmt: skip
    families = [f for f in families if f not in held] + held
    policies = list(dict.fromkeys(r["policy"] for r in table))
    value = {(r["family"], r["policy"]): r[column] for r in table}
    figure = Figure(figsize=(max(4.8, 0.9 * len(families) + 1.6), 3.8), dpi=100)
    ax = figure.add_subplot(1, 1, 1)
    width = 0.8 / len(policies)
    for i, policy in enumerate(policies):
        heights = [value.get((f, policy), math.nan) for f in families]
        offsets = np.arange(len(families)) - 0.4 + width * (i + 0.5)
        ax.bar(offsets, heights, width, label=policy)
    if held and len(held) < len(families):
        ax.axvspan(len(families) - len(held) - 0.5, len(families) - 0.5, color="0.92", zorder=0)
        ax.text(len(families) - len(held) / 2 - 0.5, ax.get_ylim()[1], "held out",
                ha="center", va="bottom", fontsize=8)  # fmt: skip
    ax.set_xticks(np.arange(len(families)), families, fontsize=8)
    ax.set_ylabel(label)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=len(policies))
    figure.tight_layout()
    save_figure_atomic(figure, path)
    return path


def battery_figure(
    scores: Mapping[str, np.ndarray], levels: np.ndarray, label: str, map_seed: int, path: Path
) -> Path:
    """Batteries: S_t of every policy on one map, and beneath it the battery level of each
    of ``label``'s drones (``levels (T + 1, N)``), so that the relay shows."""
    from matplotlib.figure import Figure

    figure = Figure(figsize=(10, 5.4), dpi=100)
    top, bottom = figure.subplots(2, 1, sharex=True, height_ratios=(3, 2))
    # Block means keep the curves readable (and the file small) over thousands of steps.
    block = max(1, len(next(iter(scores.values()))) // 250)
    for name, score in scores.items():
        score = np.asarray(score)
        cut = len(score) // block * block
        means = score[:cut].reshape(-1, block).mean(axis=1)
        top.plot(np.arange(len(means)) * block + (block - 1) / 2, means, label=name, linewidth=1)
    top.set_ylabel(
        "coverage score S_t (lower is better)" if block == 1 else f"S_t, mean of {block} steps"
    )
    top.set_title(f"map {map_seed}: coverage, and {label}'s batteries", fontsize=10)
    top.legend(fontsize=8)
    for i in range(levels.shape[1]):
        bottom.plot(levels[:, i], label=f"drone {i}", linewidth=1)
    bottom.set_ylim(0.0, 1.02)
    bottom.set_xlabel("step t")
    bottom.set_ylabel("battery level")
    bottom.legend(fontsize=8, ncol=min(levels.shape[1], 8))
    figure.tight_layout()
    save_figure_atomic(figure, path)
    return path
