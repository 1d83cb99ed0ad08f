"""Round forty-seven's pilot: the static policy on another area with its pixels scaled.

Flies ``models/static_n1`` on 20 validation maps of each training family x 5 starts of
``evaluation/configs/area_AREA.json`` with its view's pixels SCALE times as wide (the
same 64 pixels, so a crop SCALE times as wide), at flight-time epsilon EPS, against
greedy, and writes the static suite's report into ``runs/r47/scaled_AREA_SCALE_EPS``:

    python docs/research/round47_scaled_view.py 200x150 1.5 0.3

The scale is applied by wrapping ``observed_as`` (the suite's rule that a policy sees
with its own saved view), so the pool must stay in this process (one worker).
"""

from __future__ import annotations

import sys
from pathlib import Path

from swarm_patrol.eval import rollout
from swarm_patrol.eval import static as suite
from swarm_patrol.eval.args import StaticArgs
from swarm_patrol.eval.policies import observed_as


def main(area: str, scale: float, epsilon: float) -> None:
    def scaled(config, policy_config):
        seen = observed_as(config, policy_config)
        return seen.replace(obs_pixel=seen.pixel_size * scale) if policy_config else seen

    rollout.observed_as = scaled
    args = StaticArgs(
        policy="models/static_n1/policy.pt", compare=("greedy",), split="validation", maps=20,
        runs=5, optimum_k=(8,), families=("blobs", "roads", "parcels", "points"), workers=1,
        env_config=Path(f"evaluation/configs/area_{area}.json"), epsilon=epsilon,
        out=Path(f"runs/r47/scaled_{area}_{scale}_{epsilon}"), overwrite=True,
    )  # fmt: skip
    suite.run_static(args)


if __name__ == "__main__":
    main(sys.argv[1], float(sys.argv[2]), float(sys.argv[3]))
