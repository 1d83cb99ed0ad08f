"""Fly a policy over a site and write its GIF: ``python -m evaluation.site``.

Usage: ``python -m evaluation.site --site examples/site.geojson --out runs/site``
(``--help`` lists every option). The site is a GeoJSON FeatureCollection or a GeoTIFF
(docs/sites.md): its relevance, extent, boundary and no-fly zones make the env. The policy
(a checkpoint, shared weights; by default the shipped four-drone one) flies one dynamic
episode from seeded starts, then greedy and zig-zag fly it from the same starts. Writes
``site.gif`` (the policy's first ``--gif-steps`` steps), ``site.png`` (its last frame),
``summary.csv`` and ``report.md`` (each one's mean S over the steps after the burn-in).
"""

from __future__ import annotations

import dataclasses
import os
import sys
from pathlib import Path

# Sleeping, not spinning, OpenMP workers (see training/train.py); before torch loads.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numpy as np
import tyro

from swarm_patrol.config import EnvConfig
from swarm_patrol.env import SwarmPatrolEnv
from swarm_patrol.eval.policies import make_policy, observed_as, saved_policy_config
from swarm_patrol.eval.rollout import run_episode, start_states
from swarm_patrol.geo import load_site
from swarm_patrol.render import record_episode
from swarm_patrol.reporting import (
    markdown_table,
    prepare_out,
    write_bytes_atomic,
    write_csv_atomic,
    write_text_atomic,
)

#: Steps of each episode not scored: the drones' way to their patrol (the suites' burn-in).
BURN_IN = 100


@dataclasses.dataclass
class Args:
    """Fly a policy over a site."""

    site: Path = Path("examples/site.geojson")
    """GeoJSON FeatureCollection or GeoTIFF (docs/sites.md)."""
    policy: str = "models/dynamic_n4_shared/policy.pt"
    """A checkpoint with shared weights (any number of drones flies it)."""
    drones: int = 4
    """Drones over the site."""
    cell_size: float | None = None
    """GeoJSON only: cell side in metres (default 1)."""
    steps: int = 1000
    """Steps of each episode."""
    gif_steps: int = 300
    """Steps of the policy's episode in the GIF (0: no GIF)."""
    compare: tuple[str, ...] = ("greedy", "zigzag")
    """Baselines flown from the same starts."""
    seed: int = 0
    """Seed of the start states and of the baselines."""
    out: Path = Path("runs/site")
    """Output folder."""
    overwrite: bool = False
    """Allow writing into a non-empty --out."""


def site_env(args: Args, spec: str, render: bool = False) -> SwarmPatrolEnv:
    """The env of the site as ``spec`` observes it (a checkpoint's own view)."""
    task = EnvConfig(mode="dynamic", n_drones=args.drones, max_cycles=args.steps)
    config = observed_as(task, saved_policy_config(spec))
    site = load_site(args.site, cell_size=args.cell_size)
    return SwarmPatrolEnv(site, render_mode="rgb_array" if render else None, config=config)


def fly(args: Args, spec: str) -> tuple[float, int]:
    """Mean S after the burn-in of ``spec``'s episode, and how many of its actions were
    blocked (by a range, the airspace or another drone)."""
    env = site_env(args, spec)
    env.reset(seed=args.seed)
    start = start_states(args.seed, 0, 0, env.config)
    policy = make_policy(spec, env, args.seed, args.drones)
    episode = run_episode(env, policy, np.asarray(env.relevance_map), start, seed=args.seed)
    return float(episode.score[BURN_IN + 1 :].mean()), int(episode.blocked.sum())


def record(args: Args, folder: Path) -> None:
    """The policy's GIF and its last frame."""
    import io

    from PIL import Image

    env = site_env(args, args.policy, render=True)
    env.reset(seed=args.seed)
    start = start_states(args.seed, 0, 0, env.config)
    policy = make_policy(args.policy, env, args.seed, args.drones)
    record_episode(
        env, policy, folder / "site.gif", seed=args.seed, steps=args.gif_steps,
        options={"states": start}, fps=20,
    )  # fmt: skip
    buffer = io.BytesIO()
    Image.fromarray(env.render()).save(buffer, format="PNG")
    write_bytes_atomic(folder / "site.png", buffer.getvalue())


def report(args: Args, rows: list[dict]) -> str:
    """report.md: the table, and how far the policy is below the best baseline."""
    lines = [
        f"# {args.drones} drones over {args.site}\n",
        f"One dynamic episode of {args.steps} steps from the same seeded starts (seed "
        f"{args.seed}); mean coverage score S over steps {BURN_IN + 1}-{args.steps}, lower "
        "is better (`python -m evaluation.site`).\n",
        markdown_table(
            ["policy", "mean S", "blocked actions"],
            [(r["policy"], r["mean_S"], r["blocked_actions"]) for r in rows],
        ),
    ]
    if len(rows) > 1:
        best = min(rows[1:], key=lambda r: r["mean_S"])
        gap = 1 - rows[0]["mean_S"] / best["mean_S"]
        lines.append(f"The policy is {gap:.1%} below the best baseline ({best['policy']}).\n")
    if args.gif_steps:
        lines.append(f"![the policy's first {args.gif_steps} steps](site.gif)\n")
    return "\n".join(lines)


def main(args: Args) -> Path:
    folder = prepare_out(args.out, args.overwrite)
    rows = []
    for spec in (args.policy, *args.compare):
        score, blocked = fly(args, spec)
        rows.append({"policy": spec, "mean_S": score, "blocked_actions": blocked})
        print(f"{spec:<40} mean S {score:.4f}  blocked actions {blocked}")
    write_csv_atomic(folder / "summary.csv", rows)
    if args.gif_steps:
        record(args, folder)
    write_text_atomic(folder / "report.md", report(args, rows))  # last: the run is complete
    return folder


if __name__ == "__main__":
    print(main(tyro.cli(Args, description=__doc__)))
    sys.exit(0)
