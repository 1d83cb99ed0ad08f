"""Independent Double-DQN learners for N drones (paper sec. 2.1 and 3.4, docs/design.md section 8).

Each drone is an independent learner on its own reward (docs/design.md section 6). Two ways of
sharing parameters:

- ``weights="shared"``: one Q-network, one target network, one optimiser and one replay
  memory that every drone's transitions go into. Works for any number of drones.
- ``weights="independent"``: one network, target, optimiser and replay per drone.

Action selection for all drones is one batched forward pass: with shared weights a
single batch of N observations; with independent weights one ``torch.func.vmap`` call
over the drones' stacked parameters (:class:`~swarm_patrol.agents.networks.QNetworkStack`).

Counting. ``env_steps`` counts joint environment steps (every drone acts once); with E
environment copies stepped together each call to :meth:`MultiDroneDDQN.observe` adds E.
Epsilon (eq. 8) decays with ``env_steps``, and every ``actions_per_epoch`` of them is an
epoch ending in ``updates_per_epoch`` gradient steps of every network
(:meth:`MultiDroneDDQN.maybe_update`). With shared weights, N drones fill the one
memory N times as fast; raise ``updates_per_epoch`` to keep the paper's ratio of
transitions to updates.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch

from swarm_patrol.agents.ddqn import DDQNConfig, gradient_step, soft_update_
from swarm_patrol.agents.networks import N_ACTIONS, OBS_SIZE, QNetworkStack
from swarm_patrol.agents.q_learner import DroneQLearner, policy_state, seed_int
from swarm_patrol.agents.replay import ReplayMemory

#: Version of :meth:`MultiDroneDDQN.state_dict`'s layout; 2 records the replay's channels.
STATE_VERSION = 2


class MultiDroneDDQN(DroneQLearner):
    """Double DQN for N drones with shared or independent weights.

    Args:
        n_drones: Number of drones N, >= 1.
        in_channels: Observation channels C (2, or 3 with the others' footprints).
        config: Hyper-parameters.
        weights: ``"shared"`` or ``"independent"``.
        device: Torch device of networks and mini-batches.
        seed: Seeds network initialisation, exploration and replay sampling. None draws
            fresh entropy (recorded in :attr:`seed`).
        n_actions: Number of discrete actions (12, docs/design.md section 3).
        constant_channels: Observation channels that are one value over the plane (the
            camera and best-so-far channels, ``EnvConfig.constant_channels``): the replay
            stores each as that value and the loss folds them into the first
            convolution's bias (:func:`~swarm_patrol.agents.networks.q_forward`).
        binary_channels: Observation channels stored as bits in the replay; None: every
            channel but 0 (the map) and the constant ones.
    """

    def __init__(
        self,
        n_drones: int,
        in_channels: int,
        config: DDQNConfig | None = None,
        weights: str = "shared",
        device: torch.device | str = "cpu",
        seed: int | None = None,
        n_actions: int = N_ACTIONS,
        constant_channels: Sequence[int] = (),
        binary_channels: Sequence[int] | None = None,
    ) -> None:
        super().__init__(n_drones, in_channels, config, weights, device, seed, n_actions)
        cfg = self.config
        with torch.random.fork_rng(devices=[]):  # the global generator stays untouched
            self.target = QNetworkStack(
                cfg.network, in_channels, n_actions, self.n_networks, self.device
            )
        self.target.copy_from(self.online)
        self.target.requires_grad_(False)
        self.replays = [
            ReplayMemory(
                cfg.replay_capacity,
                (in_channels, OBS_SIZE, OBS_SIZE),
                binary_channels=binary_channels,
                seed=seed_int(s),
                constant_channels=constant_channels,
                n_actions=n_actions,
            )
            for s in self.streams
        ]
        #: The replay's layout (sorted, defaults resolved), recorded in the state.
        self.constant_channels: tuple[int, ...] = self.replays[0].constant_channels
        self.binary_channels: tuple[int, ...] = self.replays[0].binary_channels
        self._epochs_seen = 0

    def replay(self, drone: int) -> ReplayMemory:
        """The replay memory that drone ``drone``'s transitions go into."""
        return self.replays[self.network_index(drone)]

    def _after_init_weights(self) -> None:
        self.target.copy_from(self.online)

    # ----------------------------------------------------------------- learning

    def observe(
        self,
        obs: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        next_obs: np.ndarray,
        terminations: np.ndarray,
        truncations: np.ndarray,
        action_mask: np.ndarray | None = None,
        next_action_mask: np.ndarray | None = None,
    ) -> None:
        """Store one joint step of every drone (and of every environment copy).

        Arrays are over drones, ``(N, ...)``, or over copies and drones, ``(E, N, ...)``.
        ``terminations`` stop the bootstrap; ``truncations`` (time limits) do not: a
        truncated transition still bootstraps from ``next_obs``, so they are checked
        for shape and not stored. At a final step pass the real last observation as
        ``next_obs``. Adds E to :attr:`env_steps`.

        ``action_mask`` and ``next_action_mask`` (shape of ``actions`` plus ``(A,)``,
        0/1; the env's ``infos["action_mask"]`` before and after the step) are the
        actions legal in ``obs`` and ``next_obs``; the target then bootstraps over the
        legal actions of s' only. None: every action.

        Raises:
            ValueError: Naming the array whose shape, type or values are wrong.
        """
        batch = self._transitions(
            obs, actions, rewards, next_obs, terminations, truncations, action_mask,
            next_action_mask,
        )  # fmt: skip
        self.env_steps += batch.actions.shape[0]
        if self.weights == "shared":
            self.replays[0].add_checked(batch.map(lambda a: a.reshape(-1, *a.shape[2:])))
        else:
            for g, memory in enumerate(self.replays):
                memory.add_checked(batch.map(lambda a, g=g: a[:, g]))

    def update(self) -> dict[str, float]:
        """One Double-DQN gradient step of every network, then the soft update (eq. 13).

        Each network draws its own mini-batch from its own replay memory.

        Returns:
            ``loss``, ``q_mean`` and ``grad_norm`` averaged over the networks.

        Raises:
            RuntimeError: If a replay memory is empty.
        """
        cfg = self.config
        for g, memory in enumerate(self.replays):
            if len(memory) == 0:
                raise RuntimeError(f"replay memory of network {g} is empty; observe() first")
        infos = [
            gradient_step(
                self.online.networks[g],
                self.target.networks[g],
                self.optimizers[g],
                self.replays[g].sample(cfg.batch_size, self.device),
                cfg,
                self.constant_channels,
            )
            for g in range(self.n_networks)
        ]
        soft_update_(self.target.stacked.values(), self.online.stacked.values(), cfg.tau)
        self.n_updates += 1
        return {k: float(np.mean([i[k] for i in infos])) for k in infos[0]}

    def maybe_update(self) -> dict[str, float] | None:
        """Run the gradient steps that the epoch schedule says are due now.

        An epoch ends every ``actions_per_epoch`` environment steps; each ended epoch
        gives ``updates_per_epoch`` calls of :meth:`update`, once ``env_steps`` >=
        ``learning_starts`` and every replay holds at least one batch. Epochs that end
        before that are skipped, not made up later.

        Returns:
            The mean of the updates' metrics plus ``updates`` (how many), or None.
        """
        cfg = self.config
        completed = self.env_steps // cfg.actions_per_epoch
        due = completed - self._epochs_seen
        self._epochs_seen = completed
        ready = self.env_steps >= cfg.learning_starts and all(
            len(m) >= cfg.batch_size for m in self.replays
        )
        if due <= 0 or not ready:
            return None
        self.schedule_learning_rate()
        infos = [self.update() for _ in range(due * cfg.updates_per_epoch)]
        out = {k: float(np.mean([i[k] for i in infos])) for k in infos[0]}
        out["updates"] = float(len(infos))
        return out

    # -------------------------------------------------------------- persistence

    def state_dict(self, include_replay: bool = False, resumable: bool = True) -> dict[str, Any]:
        """Everything needed to resume; loadable with ``torch.load(weights_only=True)``.

        Args:
            include_replay: Also store the replay contents (up to 1.7 GB per memory of
                100,000 transitions). Without them a resumed run is not bit-identical.
            resumable: False keeps only :meth:`describe`, the counters and the online
                weights: enough for a policy, a quarter of the size, not resumable.

        Returns:
            Weights (online and target), optimiser states, counters, the numpy states
            of the exploration and replay generators, torch's global CPU generator
            state, and :meth:`describe`.
        """
        counters = {
            "env_steps": self.env_steps,
            "n_updates": self.n_updates,
            "epochs_seen": self._epochs_seen,
        }
        if not resumable:
            return policy_state(
                {
                    "version": STATE_VERSION,
                    **self.describe(),
                    "online": self.online.stacked_state(),
                    "counters": counters,
                }
            )
        return {
            "version": STATE_VERSION,
            **self.describe(),
            "resumable": True,
            "online": self.online.stacked_state(),
            "target": self.target.stacked_state(),
            "optimizers": [copy.deepcopy(o.state_dict()) for o in self.optimizers],
            "counters": counters,
            "rng": {
                "numpy": self.rng.bit_generator.state,
                "replays": [m.rng.bit_generator.state for m in self.replays],
                "torch": torch.get_rng_state(),
            },
            "replays": [m.state_dict() for m in self.replays] if include_replay else None,
        }

    def load_state_dict(self, state: Mapping[str, Any], restore_torch_rng: bool = True) -> None:
        """Restore :meth:`state_dict` output into this learner.

        Args:
            state: As returned by :meth:`state_dict` (possibly via a checkpoint).
            restore_torch_rng: Also reset torch's global CPU generator to the saved
                state (needed for an exact resume if anything else draws from it).

        Raises:
            ValueError: If the state was made by a learner of another structure
                (drones, channels, actions, weights mode, network or replay channels)
                or state version, or holds only policy weights (``resumable=False``).
        """
        if not state.get("resumable", True):
            raise ValueError("state holds only policy weights (saved with resumable=False)")
        self._check_fits(state)
        self.online.load_stacked_state(state["online"])
        self.target.load_stacked_state(state["target"])
        for opt, opt_state in zip(self.optimizers, state["optimizers"], strict=True):
            opt.load_state_dict(opt_state)
        counters = state["counters"]
        self.env_steps = int(counters["env_steps"])
        self.n_updates = int(counters["n_updates"])
        self._epochs_seen = int(counters["epochs_seen"])
        self.rng.bit_generator.state = state["rng"]["numpy"]
        if state.get("replays") is not None:
            for memory, mem_state in zip(self.replays, state["replays"], strict=True):
                memory.load_state_dict(mem_state)
        for memory, rng_state in zip(self.replays, state["rng"]["replays"], strict=True):
            memory.rng.bit_generator.state = rng_state
        if restore_torch_rng:
            torch.set_rng_state(state["rng"]["torch"])

    def _check_fits(self, state: Mapping[str, Any]) -> None:
        """Raise ValueError unless ``state`` has this code's version and was made by a
        learner of this structure and replay layout."""
        self._check_structure(state, STATE_VERSION)
        layout = (tuple(state["constant_channels"]), tuple(state["binary_channels"]))
        if layout != (self.constant_channels, self.binary_channels):
            raise ValueError(
                f"state's replay channels (constant, binary) = {layout}, this learner's are "
                f"{(self.constant_channels, self.binary_channels)}"
            )

    @classmethod
    def from_state_dict(
        cls, state: Mapping[str, Any], device: torch.device | str = "cpu"
    ) -> MultiDroneDDQN:
        """Build a learner from :meth:`state_dict` output and load it."""
        learner = cls(
            n_drones=int(state["n_drones"]),
            in_channels=int(state["in_channels"]),
            config=DDQNConfig.from_dict(state["config"]),
            weights=str(state["weights"]),
            device=device,
            seed=int(state["seed"]),
            n_actions=int(state["n_actions"]),
            constant_channels=state["constant_channels"],
            binary_channels=state["binary_channels"],
        )
        learner.load_state_dict(state)
        return learner
