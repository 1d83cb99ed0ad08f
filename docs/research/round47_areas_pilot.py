"""Round forty-seven's pilot: a static run whose rounds take turns over areas of several sizes.

Runs ``training.train`` with the arguments given after ``--areas WxH ...``, but each
round of episodes (every copy flies one) is flown on the next area of the list in turn:
the run's own 100 m area first, then one copy set per extra area, each with its own
optimum teacher. Validation, checkpoints and the rest of the run are the recipe's (on the
run's own area). With ``--reward-by-area`` (round forty-eight) each extra area's reward
scale is the run's times its area over the run's, so that a view of the same landscape
pays the same on every area:

    python docs/research/round47_areas_pilot.py --areas 160x120 75x75 -- \
        --recipe static_quick --seed 1 --threads 1 --out runs/r47 --run-name areas_s1
"""

from __future__ import annotations

import os
import sys

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from swarm_patrol.train import loop
from swarm_patrol.vector import BatchedSwarmPatrol
from training import train


def _area(text: str, config, reward_by_area: bool):
    width, height = (float(v) for v in text.split("x"))
    area = config.replace(width=width, height=height, map_shape=(int(height), int(width)))
    if not reward_by_area:
        return area
    # CTOR is a share of all the map's relevance: the same view of the same landscape
    # scores in inverse proportion to the area.
    ratio = width * height / (config.width * config.height)
    return area.replace(reward_scale=config.reward_scale * ratio)


def main(areas: list[str], argv: list[str], reward_by_area: bool = False) -> int:
    reset_round = loop._reset_round

    def taking_turns(run):
        if not hasattr(run, "areas"):
            teacher_type = type(run.teacher)
            run.areas = [(run.envs, run.teacher)]
            for text in areas:
                config = _area(text, run.env_config, reward_by_area)
                envs = BatchedSwarmPatrol(run.config.num_envs, config=config, threads=1)
                run.areas.append((envs, teacher_type(config, run.config.teacher.lattice)))
        run.envs, run.teacher = run.areas[run.state.rounds % len(run.areas)]
        return reset_round(run)

    loop._reset_round = taking_turns
    return train.main(argv)


if __name__ == "__main__":
    split = sys.argv.index("--")
    options = sys.argv[1:split]
    areas = [a for a in options if a not in ("--areas", "--reward-by-area")]
    sys.exit(main(areas, sys.argv[split + 1 :], "--reward-by-area" in options))
