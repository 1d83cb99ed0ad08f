"""Round forty-eight's pilot: a large-margin loss on greedy's next step at the run's best view.

Runs ``training.train`` with the arguments given after ``--``, but the PQN loss adds
``WEIGHT`` x the mean over the labelled samples of a mini-batch of
max_a [Q(s, a) + MARGIN 1(a != a_G)] - Q(s, a_G) (DQfD's large-margin loss, Hester et
al. 2018), where a sample is labelled when its state is the best view of its episode so
far, at least ``TOP`` times the K = 8 optimum CTOR the optimum teacher found for the
copy's map, and some action reaches a larger CTOR on that map: a_G is the action that
reaches the largest (ties to the lowest id), greedy's one-step lookahead; ``--top 0``
labels every best view so far, and ``--dense-below X`` (round forty-nine) labels only
the copies whose map's K = 8 optimum CTOR is below X, maps whose relevance is spread. The
recipe needs the optimum teacher (the static recipes have it). Behaviour, returns,
validation and checkpoints are the recipe's.

    python docs/research/round48_top_margin.py --weight 1 --margin 0.1 --top 0.9 -- \
        --recipe static_quick --seed 1 --threads 1 --out runs/r48 --run-name top0.9_s1
"""

from __future__ import annotations

import argparse
import os
import sys

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numpy as np
import torch

from swarm_patrol.agents.ddqn import descend, td_loss
from swarm_patrol.agents.networks import q_forward
from swarm_patrol.agents.pqn import MultiDronePQN
from swarm_patrol.core.kinematics import N_ACTIONS, DroneStates, Lattice, neighbours
from swarm_patrol.optimal import ctor_of_states
from swarm_patrol.train import loop
from training import train


def greedy_labels(
    states: np.ndarray,
    ctor: np.ndarray,
    maps: np.ndarray,
    best: np.ndarray,
    floor: np.ndarray,
    config,
) -> np.ndarray:
    """``(E, N)`` greedy's action where the state's CTOR (``ctor``, the env's) is its
    episode's best so far (``best``, updated in place), at least its copy's ``floor`` and
    below what an action reaches, else -1."""
    lattice = Lattice.from_config(config)
    e, n = states.shape[:2]
    np.maximum(best, ctor, out=best)
    rows = np.flatnonzero(((ctor >= best) & (ctor >= floor[:, None])).ravel())
    labels = np.full(e * n, -1, dtype=np.int64)
    if len(rows) == 0:
        return labels.reshape(e, n)
    flat = DroneStates.from_array(states.reshape(e * n, 6)[rows], lattice, config)
    moved, _ = neighbours(flat, lattice, config)
    for j, i in enumerate(rows):
        block = slice(j * N_ACTIONS, (j + 1) * N_ACTIONS)
        after = DroneStates(moved.xy[block], moved.index[block]).as_array(lattice)
        values = ctor_of_states(after, maps[i // n], config)
        if values.max() > ctor.flat[i] + 1e-12:
            labels[i] = int(values.argmax())
    return labels.reshape(e, n)


def patch(weight: float, margin: float, top: float, dense_below: float = np.inf) -> None:
    reset_round, behaviour = loop._reset_round, loop._behaviour
    maybe_update, labelled = MultiDronePQN.maybe_update, []

    def resetting(run):
        obs, infos = reset_round(run)
        run.top_best = np.full(infos["state"].shape[:2], -np.inf)
        if getattr(run.learner, "_labels", None):
            raise RuntimeError("labels left over from the previous round")
        run.learner._labels = []
        return obs, infos

    def labelling(run, obs, infos):
        optimum = run.teacher.optimum_ctor
        floor = np.where(optimum < dense_below, top * optimum, np.inf)
        maps = run.envs.relevance_maps
        labels = greedy_labels(
            infos["state"], infos["ctor"], maps, run.top_best, floor, run.env_config
        )
        run.learner._labels.append(torch.as_tensor(labels))
        labelled.append(float((labels >= 0).mean()))
        return behaviour(run, obs, infos)

    def updating(self):
        if len(self._rollout) >= self.pqn.rollout_steps:
            # The loop labels step t + 1 before it learns from the rollout ending at t.
            steps = len(self._rollout)
            self._label_flat = torch.stack(self._labels[:steps]).flatten(0, 2)
            self._labels = self._labels[steps:]
        out = maybe_update(self)
        if out is not None and len(labelled) >= 1024:
            print(f"labelled share {np.mean(labelled):.3f}", file=sys.stderr, flush=True)
            labelled.clear()
        return out

    def fitting(self, g, obs, actions, returns):
        net, optimizer, cfg = self.online.networks[g], self.optimizers[g], self.config
        size, infos = actions.shape[0], []
        for _ in range(self.pqn.epochs):
            order = torch.as_tensor(self.shufflers[g].permutation(size))
            for start in range(0, size, cfg.batch_size):
                take = order[start : start + cfg.batch_size]
                q_all = q_forward(net, obs[take], self.constant_channels)
                q_taken = q_all.gather(1, actions[take].unsqueeze(1)).squeeze(1)
                loss = td_loss(q_taken, returns[take], cfg.loss, cfg.huber_delta)
                label = self._label_flat[take]
                has = label >= 0
                if has.any():
                    q, a = q_all[has], label[has]
                    bonus = torch.full_like(q, margin).scatter(1, a[:, None], 0.0)
                    q_label = q.gather(1, a[:, None]).squeeze(1)
                    loss = loss + weight * ((q + bonus).max(dim=1).values - q_label).mean()
                infos.append(descend(loss, q_taken, net, optimizer, cfg.grad_clip))
        return infos

    loop._reset_round, loop._behaviour = resetting, labelling
    MultiDronePQN.maybe_update, MultiDronePQN._fit = updating, fitting


def main(argv: list[str]) -> int:
    split = argv.index("--")
    parser = argparse.ArgumentParser()
    parser.add_argument("--weight", type=float, required=True)
    parser.add_argument("--margin", type=float, required=True)
    parser.add_argument("--top", type=float, default=0.0)
    parser.add_argument("--dense-below", type=float, default=np.inf)
    args = parser.parse_args(argv[:split])
    patch(args.weight, args.margin, args.top, args.dense_below)
    return train.main(argv[split + 1 :])


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
