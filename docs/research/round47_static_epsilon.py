"""Round forty-seven: the static policy's validation flights at each flight-time epsilon.

Reads the runs.csv of the static suite's folders ``DIR_eE`` (one per epsilon E, each
flown with ``--compare greedy``) and prints, per epsilon and family, the policy's mean
CTOR over the K = 8 optimum, its shares of runs below greedy's run from the same start
(at all, and by more than 1%), and its actions ratio:

    python docs/research/round47_static_epsilon.py 'runs/r47/val_e*' > round47_static_epsilon.csv
"""

from __future__ import annotations

import csv
import glob
import math
import sys
from collections import defaultdict


def family_rows(folder: str) -> list[dict[str, object]]:
    epsilon = folder.rsplit("_e", 1)[1]
    with open(f"{folder}/runs.csv", newline="") as handle:
        runs = list(csv.DictReader(handle))
    greedy = {(r["family"], r["map_seed"], r["run"]): float(r["best_ctor"])
              for r in runs if r["policy"] == "greedy"}  # fmt: skip
    by_family = defaultdict(list)
    for run in runs:
        if run["policy"] != "greedy":
            by_family[run["family"]].append(run)
    out = []
    for family, mine in by_family.items():
        pairs = [
            (float(r["best_ctor"]), greedy[r["family"], r["map_seed"], r["run"]]) for r in mine
        ]
        ratios = [float(r["ratio_k8"]) for r in mine if not math.isnan(float(r["ratio_k8"]))]
        actions = [float(r["actions_ratio"]) for r in mine]
        actions = [a for a in actions if not math.isnan(a)]
        out.append({
            "epsilon": epsilon, "family": family, "runs": len(mine),
            "ctor_over_k8": round(sum(ratios) / len(ratios), 4),
            "below_greedy": round(sum(p < g - 1e-12 for p, g in pairs) / len(pairs), 4),
            "below_greedy_by_1pct": round(
                sum(p < 0.99 * g - 1e-12 for p, g in pairs) / len(pairs), 4),
            "actions_ratio": round(sum(actions) / len(actions), 3),
        })  # fmt: skip
    return out


def main(pattern: str) -> None:
    rows = [row for folder in sorted(glob.glob(pattern)) for row in family_rows(folder)]
    writer = csv.DictWriter(sys.stdout, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)


if __name__ == "__main__":
    main(sys.argv[1])
