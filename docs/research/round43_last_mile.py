"""Round forty-three: how far the static policy stops from the top of its hill.

For each run of a static families report (``runs.csv`` with the greedy baseline in it),
greedy flies on from the policy's best state; a run's "finished" ratio is the best CTOR
greedy reaches from there over the K = 8 optimum. Prints per family the policy's, greedy's
and the finished means and the shares of runs below greedy's run from the same start.

    python docs/research/round43_last_mile.py results/static_families/runs.csv --maps 10
"""

from __future__ import annotations

import argparse
import csv
import json

import numpy as np

from swarm_patrol.eval.args import StaticArgs
from swarm_patrol.eval.mapsets import suite_maps
from swarm_patrol.eval.policies import base_config
from swarm_patrol.eval.rollout import run_episodes
from swarm_patrol.eval.static import best_along


def _optimum(*rows: dict) -> float | None:
    """The K = 8 optimum's CTOR, read from a row whose ratio is not 0."""
    for row in rows:
        if float(row["ratio_k8"]) > 0:
            return float(row["best_ctor"]) / float(row["ratio_k8"])
    return None


def _finished(rows: list[dict], family: str, policy: str, count: int) -> list[tuple]:
    """(policy, greedy, finished) ratios of every run on the family's first maps."""
    greedy = {(r["map_seed"], r["run"]): r for r in rows
              if r["family"] == family and r["policy"] == "greedy"}  # fmt: skip
    suite = StaticArgs(policy=policy, families=(family,))
    cfg = base_config(suite).replace(mode="static", n_drones=1, max_cycles=suite.steps)
    maps = {str(m.seed): m for m in suite_maps("test", count, (family,))}
    out = []
    for seed, spec in maps.items():
        runs = [
            r for r in rows if (r["family"], r["map_seed"], r["policy"]) == (family, seed, policy)
        ]
        starts = [np.array([json.loads(r["best_state"])]) for r in runs]
        relevance = spec.load(cfg.map_shape)
        flights = run_episodes(cfg, "greedy", [relevance] * len(runs), starts,
                               list(range(len(runs))))  # fmt: skip
        for run, flight in zip(runs, flights, strict=True):
            base = greedy[(seed, run["run"])]
            optimum = _optimum(run, base)
            if optimum is not None:
                finished = best_along(flight, cfg)["best_ctor"] / optimum
                out.append((float(run["ratio_k8"]), float(base["ratio_k8"]), finished))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs_csv")
    parser.add_argument("--maps", type=int, default=10, help="test maps per family")
    parser.add_argument("--policy", default="models/static_n1/policy.pt")
    args = parser.parse_args()
    rows = list(csv.DictReader(open(args.runs_csv)))
    print("family,runs,policy,greedy,finished,policy_below_greedy,finished_below_greedy")
    for family in dict.fromkeys(r["family"] for r in rows):
        v = np.array(_finished(rows, family, args.policy, args.maps))
        below = [np.mean(v[:, col] < v[:, 1] - 1e-12) for col in (0, 2)]
        means = ",".join(f"{m:.4f}" for m in v.mean(axis=0))
        print(f"{family},{len(v)},{means},{below[0]:.3f},{below[1]:.3f}")


if __name__ == "__main__":
    main()
