"""The prose of the suites' reports: one dict of named paragraphs per suite, each a
``str.format`` template, and the settings block every report ends with.

The suites put the paragraphs in order with their tables and figures, one block per
element, joined by newlines (:func:`join`).
"""

from __future__ import annotations

import dataclasses
import json
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from swarm_patrol.config import EnvConfig
from swarm_patrol.eval import by_family
from swarm_patrol.reporting import markdown_table

STATIC = {
    "title": "# Static maps: best CTOR against the exact optimum (paper Table 1)\n",
    "intro": (
        "Policy: **{policy}**; {maps} maps, {runs} runs per map from uniform random lattice "
        "states (K={lattice}), {steps} actions per run. A run's CTOR is the best CTOR along "
        "its trajectory (including the start). BF = exact optimum over the K^6 lattice "
        "(swarm_patrol.optimal.exact_optimum). Ratios are per-map means of the run's best "
        "CTOR over BF.\n"
    ),
    "table1": "## Table 1\n",
    "policies": "\n## All policies on the same starts\n",
    "k0": (
        "\n'start k=0': fraction of runs starting where k = 0 (CTOR 0); 'best k=0': fraction "
        "that never reached CTOR > 0.\n"
    ),
    "spread": "\n## How the runs spread (best CTOR / BF K={k} of each run)\n",
    "spread_note": (
        "\nA policy that finds the best view from some starts and settles on a lesser local "
        "best from others has a high median and a long lower tail; the fractions say how "
        "often each happens.\n\n![run ratios]({figure})\n"
    ),
    "distance": (
        "\nBy the ground distance from the start's footprint centre to that of the K={k} "
        "optimum (metres): runs, mean ratio, fraction below 0.8.\n"
    ),
    "actions_title": "\n## How the actions ratio is computed\n",
    "actions": (
        "Actions taken = the step at which the run first reached its best CTOR. Minimum = "
        "`swarm_patrol.optimal.min_actions` from the start state to that best state, whose "
        "position is known exactly as the trajectory's net move counts per direction: "
        "|Δz| + |Δφ| + |Δf| lattice steps, plus Σ_j |n_j| moves (for K a power of two the net "
        "count n_j along each direction is the same for every move sequence that reaches "
        "that exact point), plus the fewest yaw steps that pass a heading for every "
        "direction used and end at the target heading. The area's edges are ignored (a lower "
        "bound where they would bind). {exactness} Runs whose best state is the start "
        "(0 actions) have no ratio and are left out.\n"
    ),
    "all_exact": "All minima were exact.",
    "some_bounds": "Some minima are lower bounds (K not a power of two).",
    "off_lattice": (
        "\nThe runs move off the (x, y) lattice (moves along non-axis headings), so a run "
        "can exceed the lattice optimum slightly.\n"
    ),
    "solutions": "\n![solutions]({figure})\n\n",
    "files": (
        "\nFiles: runs.csv (every run), maps.csv (optima with states and times), summary.csv.\n"
    ),
}

PATROL = {
    "title": "# Patrolling: coverage score over time (paper Fig. 7)\n",
    "intro": (
        "Policy: **{policy}** against {others}; {maps} maps × {runs} run(s), {steps} steps, "
        "every policy from the same start states. Temporal update: **{temporal_update}** "
        "(floor {floor}, recovery {recovery}/step). Means over steps {first}..{steps} (the "
        "first {burn_in} steps cover the baselines' setup). S = sum(M_t)/sum(R), lower is "
        "better. Improvement = 1 - mean(S_policy)/mean(S_zigzag). Idleness: steps since a "
        "cell was last observed (by a footprint with k > 0 under the resolution rule), "
        "relevance-weighted mean; worst = the largest idleness of any cell. Reward per "
        "drone = the episode's summed reward, `reward={reward!r}` x {reward_scale:g} (the "
        "policy's training reward; S does not depend on it).\n"
    ),
    "summary": "## Summary\n",
    "per_map": "\n## Per map (mean S)\n",
    "figure": "\n![coverage]({figure})\n\n",
    "files": (
        "\nFiles: episodes.csv (per episode), summary.csv (the summary above), curves.csv "
        "(S_t: mean over all episodes, and the first map's).\n"
    ),
}

SWARM = {
    "title": "# Swarms: N drones on one dynamic map\n",
    "intro": (
        "N in {sizes}; {maps} maps, one episode each of {steps} steps from the same start "
        "states for every policy; temporal update **{temporal_update}**. Means over steps "
        "{first}..{steps}. zigzag = one strip per drone; greedy = independent one-step "
        "lookahead; 'shared' / 'independent' = checkpoint policies with shared or per-drone "
        "weights. Reward per drone = the episode's summed reward (`reward={reward!r}` x "
        "{reward_scale:g}, the policy's training reward), averaged over drones; CTOR per "
        "drone = mean CTOR of a drone's state on the current map.\n"
    ),
    "figure": "\n![swarm]({figure})\n\n",
    "files": "\nFiles: episodes.csv (per episode), summary.csv.\n",
}


#: The section by family of a static report (``--families``, ``--map-dir``).
STATIC_FAMILIES = {
    "title": "\n## By map family\n",
    "intro": (
        "Every policy on each family's maps (families.csv): runs, mean best CTOR and mean "
        "ratios to the exact optima. worse_than_greedy = the share of a policy's runs whose "
        "best CTOR ended below greedy's run from the same start (blank when greedy is not "
        "compared).\n"
    ),
    "measure": "mean best CTOR / BF K={k}",
    "reference": "greedy",
}

#: The section by family of a patrol or swarm report.
PATROL_FAMILIES = {
    "title": "\n## By map family\n",
    "intro": (
        "Every policy on each family's maps (families.csv): episodes, mean S (lower is "
        "better) and, per family, the improvement over zig-zag. worse_than_zigzag = the "
        "share of a policy's episodes whose mean S ended above zig-zag's episode from the "
        "same start (blank when zig-zag is not compared).\n"
    ),
    "measure": "improvement over zig-zag",
    "reference": "zig-zag",
    "axis": "mean S (lower is better)",
}

#: The line that shows the figure by family.
FAMILY_FIGURE = "\n![each policy by map family, held-out families shaded]({figure})\n"

#: The section that sets the families a reported policy trained on against the others.
PROTOCOL = (
    "\n### Training families and held-out families\n\n"
    "{policy} was trained (and selected) on {trained}, as its checkpoint records; every "
    "other family here it meets for the first time. Means over each side's families, each "
    "family weighted equally; worst = the family where a policy does worst.\n"
)

#: The sentences after the table by family.
FAMILY_SPREAD = (
    "\n{policy}: {measure} from {worst_value:.4f} on **{worst}** (the worst family) to "
    "{best_value:.4f} on {best}: a spread of {spread:.4f} across families.\n"
)
FAMILY_WORSE = (
    "\nRuns of {policy} worse than {reference}'s from the same start: {low:.1%} to "
    "{high:.1%} per family.\n"
)


def family_sentences(
    t: dict[str, str], found: dict[str, Any] | None, policy: str, measure: str, worse: list[float]
) -> list[str]:
    """What follows the table by family: the policy's ``measure`` across families (its
    worst family and the spread, from :func:`swarm_patrol.eval.by_family.spread`) and the
    range of its per-family shares of runs worse than the reference's (NaN: not compared)."""
    blocks = []
    if found is not None:
        blocks.append(FAMILY_SPREAD.format(policy=policy, measure=measure, **found))
    shares = [w for w in worse if w == w]
    if shares:
        blocks.append(
            FAMILY_WORSE.format(
                policy=policy, reference=t["reference"], low=min(shares), high=max(shares)
            )
        )
    return blocks


def protocol_block(
    table: Sequence[Mapping[str, Any]],
    policy: str,
    trained: Sequence[str],
    column: str,
    higher_is_better: bool,
    groups: Sequence[str] = (),
) -> list[str]:
    """The training-against-held-out section (none for a policy that records no
    families): :data:`PROTOCOL` and the table of
    :func:`swarm_patrol.eval.by_family.protocol_rows`."""
    if not trained:
        return []
    rows = by_family.protocol_rows(table, column, higher_is_better, groups)
    text = PROTOCOL.format(policy=policy, trained=", ".join(trained))
    return [text, by_family.table_block(rows)]


def zones_block(config: EnvConfig, rows: list[dict], label: Any) -> list[str]:
    """With random no-fly zones, a paragraph on them and on the drone states found inside
    one (per policy, from the episode rows' ``in_no_fly``); nothing without."""
    if not config.random_no_fly:
        return []
    counts = {}
    for row in rows:
        counts[row["policy"]] = counts.get(row["policy"], 0) + int(row["in_no_fly"])
    found = ", ".join(f"{label(spec)} {count}" for spec, count in counts.items())
    return [
        "## No-fly zones\n\n"
        f"Each map has {config.random_no_fly} random no-fly zones beside the config's own, "
        "drawn from its seed (`swarm_patrol.episodes.map_zones`), the same for every policy; "
        "the starts avoid them. Drone states inside a zone over all episodes (the env blocks "
        f"every move into one): {found}.\n"
    ]


def settings_block(args: Any, config: EnvConfig, seeds: list[int], seconds: float) -> str:
    """The report's last section: the command, its options, the maps, the environment and
    the wall time."""
    shown = {k: (str(v) if isinstance(v, Path) else v) for k, v in dataclasses.asdict(args).items()}
    return (
        "## Settings\n\n"
        f"- command: `{' '.join([Path(sys.argv[0]).name, *sys.argv[1:]])}`\n"
        f"- options: `{json.dumps(shown, default=str)}`\n"
        f"- maps: {len(seeds)} seeds of the {args.split} split, {seeds[0]} .. {seeds[-1]}\n"
        f"- environment: `{config.to_json()}`\n"
        f"- wall time: {seconds:.1f} s with {args.workers} worker(s)\n"
    )


def exploration_line(epsilon: float) -> str:
    """What a report says of ``--epsilon``: nothing at 0."""
    if epsilon <= 0:
        return ""
    return (
        f"The learned policies fly with exploration epsilon = {epsilon:g}: at each step a "
        "drone takes a uniform action among those its mask allows with that probability "
        "(seeded per episode; the baselines fly as they are).\n"
    )


def join(blocks: list[str]) -> str:
    """A report's text from its blocks (paragraphs, tables, figure links) in order."""
    return "\n".join(blocks)


def battery_block(config: EnvConfig, rows: list[dict], label: Any, figure: str) -> list[str]:
    """With a battery, a section on it: per policy the drones lost (and in how many
    episodes), the mean share of drones on station and of steps with none, from the
    episode rows, and the ``figure``; nothing without."""
    battery = config.battery
    if battery is None:
        return []
    table = []
    for spec in dict.fromkeys(row["policy"] for row in rows):
        mine = [row for row in rows if row["policy"] == spec]
        lost = sum(int(row["lost"]) for row in mine)
        episodes = sum(1 for row in mine if row["lost"])
        on_station = sum(row["on_station"] for row in mine) / len(mine)
        none = sum(row["none_on_station"] for row in mine) / len(mine)
        table.append([label(spec), lost, f"{episodes} of {len(mine)}", on_station, none])
    text = (
        "## Batteries\n\n"
        f"Every drone has a battery (docs/batteries.md): {battery.endurance_steps} steps of "
        f"hover on a full charge, {battery.charge_steps} steps to charge an empty one, bases at "
        f"{[list(b) for b in battery.bases]}. Every policy but random comes home to charge by "
        "the same return rule, with the relay that staggers the first flights "
        "(`swarm_patrol.recharge.ReturnToBase`). A drone on station is flying: neither "
        "charging nor lost; its share, and the share of steps with no drone on station (0 for "
        "a relay that always hands over), are over the steps after the burn-in.\n\n"
    )
    headers = ("policy", "drones lost", "episodes with a loss", "share on station",
               "steps with none on station")  # fmt: skip
    return [text + markdown_table(headers, table), f"![coverage and batteries]({figure})\n"]
