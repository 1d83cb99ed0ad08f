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
from torch import nn

from swarm_patrol.agents.ddqn import DDQNConfig, gradient_step, make_adam, soft_update_
from swarm_patrol.agents.networks import N_ACTIONS, OBS_SIZE, QNetworkStack
from swarm_patrol.agents.replay import ReplayMemory, Transitions, check_transitions, mask_bits

WEIGHTS = ("shared", "independent")
#: Version of :meth:`MultiDroneDDQN.state_dict`'s layout; 2 records the replay's channels.
STATE_VERSION = 2


#: Keys of a policy-only learner state (``state_dict(resumable=False)``).
POLICY_KEYS = ("version", "n_drones", "in_channels", "n_actions", "weights", "seed", "config",
               "constant_channels", "binary_channels", "online", "counters")  # fmt: skip


def _seed_int(seq: np.random.SeedSequence) -> int:
    return int(seq.generate_state(1, dtype=np.uint64)[0])


def allowed_mask(action_mask: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """``action_mask`` (0/1, ``shape`` = ``(..., A)``) as bool, checked.

    Raises:
        ValueError: If the shape differs or a mask forbids every action.
    """
    mask = np.asarray(action_mask)
    if mask.shape != tuple(shape):
        raise ValueError(f"action_mask has shape {mask.shape}, expected {tuple(shape)}")
    allowed = mask.astype(bool)
    if not allowed.any(axis=-1).all():
        raise ValueError("action_mask forbids every action of some drone")
    return allowed


def masked_q(q: np.ndarray, action_mask: np.ndarray) -> np.ndarray:
    """``q (..., A)`` with the actions ``action_mask (..., A)`` forbids set to -inf.

    Raises:
        ValueError: If the shapes differ or a mask forbids every action.
    """
    return np.where(allowed_mask(action_mask, q.shape), q, -np.inf)


class MultiDroneDDQN:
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
        if isinstance(n_drones, bool) or not isinstance(n_drones, int) or n_drones < 1:
            raise ValueError(f"n_drones must be an int >= 1, got {n_drones!r}")
        if weights not in WEIGHTS:
            raise ValueError(f"weights must be one of {WEIGHTS}, got {weights!r}")
        self.config = config if config is not None else DDQNConfig()
        self.n_drones = n_drones
        self.in_channels = in_channels
        self.n_actions = n_actions
        self.weights = weights
        self.device = torch.device(device)
        self.n_networks = 1 if weights == "shared" else n_drones
        seq = np.random.SeedSequence(seed)
        self.seed: int = int(seq.entropy)  # type: ignore[arg-type]
        init_seq, act_seq, *replay_seqs = seq.spawn(2 + self.n_networks)

        cfg = self.config
        # Initialise from a private seed without disturbing torch's global generator.
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(_seed_int(init_seq))
            self.online = QNetworkStack(
                cfg.network, in_channels, n_actions, self.n_networks, self.device
            )
            self.target = QNetworkStack(
                cfg.network, in_channels, n_actions, self.n_networks, self.device
            )
        self.target.copy_from(self.online)
        self.target.requires_grad_(False)
        self.optimizers = [
            make_adam(net.parameters(), cfg.lr, cfg.fused_adam) for net in self.online.networks
        ]
        self.replays = [
            ReplayMemory(
                cfg.replay_capacity,
                (in_channels, OBS_SIZE, OBS_SIZE),
                binary_channels=binary_channels,
                seed=_seed_int(s),
                constant_channels=constant_channels,
                n_actions=n_actions,
            )
            for s in replay_seqs
        ]
        #: The replay's layout (sorted, defaults resolved), recorded in the state.
        self.constant_channels: tuple[int, ...] = self.replays[0].constant_channels
        self.binary_channels: tuple[int, ...] = self.replays[0].binary_channels
        self.rng = np.random.default_rng(act_seq)
        self.env_steps = 0
        self.n_updates = 0
        self._epochs_seen = 0

    # ----------------------------------------------------------------- structure

    def network_index(self, drone: int) -> int:
        """Index of the network that drone ``drone`` uses."""
        if not 0 <= drone < self.n_drones:
            raise IndexError(f"drone {drone} out of range [0, {self.n_drones})")
        return 0 if self.weights == "shared" else drone

    def network(self, drone: int) -> nn.Module:
        """The live online Q-network of drone ``drone`` (the same object for all if shared)."""
        return self.online.networks[self.network_index(drone)]

    def replay(self, drone: int) -> ReplayMemory:
        """The replay memory that drone ``drone``'s transitions go into."""
        return self.replays[self.network_index(drone)]

    @property
    def epsilon(self) -> float:
        """Scheduled exploration rate at the current ``env_steps`` (eq. 8)."""
        return self.config.epsilon(self.env_steps)

    # ------------------------------------------------------------------- acting

    def _as_env_drone(self, arr: np.ndarray, name: str, tail: tuple[int, ...]) -> np.ndarray:
        """View ``arr`` as (E, N, *tail), accepting (N, *tail) or (E, N, *tail)."""
        arr = np.asarray(arr)
        if arr.shape == (self.n_drones, *tail):
            return arr[None]
        if arr.ndim == len(tail) + 2 and arr.shape[1:] == (self.n_drones, *tail):
            return arr
        raise ValueError(
            f"{name} must have shape (N, ...) or (E, N, ...) with N={self.n_drones}, "
            f"... = {tail}; got {arr.shape}"
        )

    def _obs_tail(self) -> tuple[int, int, int]:
        return (self.in_channels, OBS_SIZE, OBS_SIZE)

    def _obs_batch(self, obs: np.ndarray) -> np.ndarray:
        """Observations to act on as (E, N, C, S, S); any N with shared weights."""
        tail = self._obs_tail()
        arr = np.asarray(obs)
        if self.weights == "shared" and arr.ndim in (4, 5) and arr.shape[-3:] == tail:
            return arr if arr.ndim == 5 else arr[None]
        return self._as_env_drone(arr, "obs", tail)

    @torch.no_grad()
    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """Online Q-values of every drone in one batched forward pass.

        Args:
            obs: ``(N, C, 64, 64)`` or ``(E, N, C, 64, 64)`` observations; with shared
                weights N may be any number of drones (the one network acts for each).

        Returns:
            float32 array of the same leading shape plus ``(n_actions,)``.
        """
        x_np = self._obs_batch(obs)
        x = torch.as_tensor(x_np, dtype=torch.float32, device=self.device)
        out = self.online.forward_drones(x).cpu().numpy()
        return out[0] if np.asarray(obs).ndim == 4 else out

    def act(
        self,
        obs: np.ndarray,
        epsilon: float | None = None,
        action_mask: np.ndarray | None = None,
    ) -> np.ndarray:
        """Epsilon-greedy actions of all drones (eq. 8), one forward pass for all.

        Args:
            obs: ``(N, C, 64, 64)`` or ``(E, N, C, 64, 64)`` observations.
            epsilon: Probability of a uniformly random action, per drone; None uses
                the schedule (:attr:`epsilon`). 0 is greedy (ties go to the lowest id).
            action_mask: ``(N, A)`` or ``(E, N, A)`` 0/1, the actions each drone may
                take (the env's ``infos["action_mask"]``): the random action is uniform
                over them and the greedy one the best of them. None: every action.

        Returns:
            int64 actions of shape ``(N,)`` or ``(E, N)``.
        """
        eps = self.epsilon if epsilon is None else float(epsilon)
        if not 0.0 <= eps <= 1.0:
            raise ValueError(f"epsilon must be in [0, 1], got {epsilon!r}")
        lead = np.asarray(obs).shape[:-3]
        # Draw the same random numbers whatever epsilon is, so runs stay comparable.
        explore = self.rng.random(lead) < eps
        allowed = None
        if action_mask is None:
            random_actions = self.rng.integers(0, self.n_actions, size=lead)
        else:
            allowed = allowed_mask(action_mask, (*lead, self.n_actions))
            # The k-th allowed action, k uniform in [0, count): one draw per drone.
            k = (self.rng.random(lead) * allowed.sum(axis=-1)).astype(np.int64)
            random_actions = (np.cumsum(allowed, axis=-1) > k[..., None]).argmax(axis=-1)
        if eps >= 1.0:
            self._obs_batch(obs)  # validate only
            return random_actions.astype(np.int64)
        q = self.q_values(obs)
        if allowed is not None:
            q = masked_q(q, allowed)
        return np.where(explore, random_actions, q.argmax(axis=-1)).astype(np.int64)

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

    def _transitions(
        self,
        obs: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        next_obs: np.ndarray,
        terminations: np.ndarray,
        truncations: np.ndarray,
        action_mask: np.ndarray | None,
        next_action_mask: np.ndarray | None,
    ) -> Transitions:
        """:meth:`observe`'s arguments as ``(E, N, ...)`` transitions, checked."""
        tail = self._obs_tail()
        limits = self._as_env_drone(truncations, "truncations", ())
        bits = [
            None if mask is None else mask_bits(self._as_env_drone(mask, name, (self.n_actions,)))
            for name, mask in (("action_mask", action_mask), ("next_action_mask", next_action_mask))
        ]
        batch = check_transitions(
            self._as_env_drone(obs, "obs", tail),
            self._as_env_drone(actions, "actions", ()),
            self._as_env_drone(rewards, "rewards", ()),
            self._as_env_drone(next_obs, "next_obs", tail),
            self._as_env_drone(terminations, "terminations", ()),
            *bits,
            obs_shape=tail,
            n_actions=self.n_actions,
        )
        if limits.shape != batch.actions.shape:
            raise ValueError(
                f"truncations must have shape {batch.actions.shape} like actions, got "
                f"{limits.shape}"
            )
        return batch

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
        infos = [self.update() for _ in range(due * cfg.updates_per_epoch)]
        out = {k: float(np.mean([i[k] for i in infos])) for k in infos[0]}
        out["updates"] = float(len(infos))
        return out

    # -------------------------------------------------------------- persistence

    def describe(self) -> dict[str, Any]:
        """What builds an identical learner: JSON-compatible."""
        return {
            "n_drones": self.n_drones,
            "in_channels": self.in_channels,
            "n_actions": self.n_actions,
            "weights": self.weights,
            "seed": self.seed,
            "config": self.config.to_dict(),
            "constant_channels": list(self.constant_channels),
            "binary_channels": list(self.binary_channels),
        }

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
            return self.policy_state(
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

    @staticmethod
    def policy_state(state: Mapping[str, Any]) -> dict[str, Any]:
        """The policy-only part of a :meth:`state_dict` (``resumable=False``): what
        :meth:`describe` records, the online weights and the counters."""
        return {key: state[key] for key in POLICY_KEYS if key in state} | {"resumable": False}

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
        if state.get("version") != STATE_VERSION:
            raise ValueError(
                f"state has learner version {state.get('version')!r}; this code reads "
                f"version {STATE_VERSION}"
            )
        mine = (self.n_drones, self.in_channels, self.n_actions, self.weights, self.config.network)
        theirs = (
            state["n_drones"],
            state["in_channels"],
            state["n_actions"],
            state["weights"],
            state["config"]["network"],
        )
        if mine != theirs:
            raise ValueError(
                "state is for (n_drones, in_channels, n_actions, weights, network) = "
                f"{theirs}, this learner is {mine}"
            )
        layout = (tuple(state["constant_channels"]), tuple(state["binary_channels"]))
        if layout != (self.constant_channels, self.binary_channels):
            raise ValueError(
                f"state's replay channels (constant, binary) = {layout}, this learner's are "
                f"{(self.constant_channels, self.binary_channels)}"
            )

    @torch.no_grad()
    def init_weights(self, state: Mapping[str, Any]) -> None:
        """Start from another learner's online weights (a warm start; nothing else is
        taken: replay, optimisers, counters and generators stay this learner's).

        Both the online and the target networks get the weights. A state with one network
        (shared weights) starts every network of this learner; otherwise the network
        counts must match (network g from network g).

        Args:
            state: A :meth:`state_dict` (policy-only ones too).

        Raises:
            ValueError: If the network type, observation channels or action count differ,
                the network counts cannot be matched, or ``state`` is an ensemble.
        """
        if "ensemble" in state:
            raise ValueError(
                f"weights are an ensemble of {len(state['ensemble'])} networks; a warm start "
                "takes one network (start from one of its members)"
            )
        mine = (self.in_channels, self.n_actions, self.config.network)
        theirs = (
            int(state["in_channels"]),
            int(state["n_actions"]),
            str(state["config"]["network"]),
        )
        if mine != theirs:
            raise ValueError(
                "weights are for (in_channels, n_actions, network) = "
                f"{theirs}, this learner is {mine}"
            )
        source = state["online"]
        count = int(next(iter(source.values())).shape[0])
        if count not in (1, self.n_networks):
            raise ValueError(
                f"weights hold {count} networks; this learner has {self.n_networks} "
                "(a warm start takes one network for all, or one per network)"
            )
        if count != self.n_networks:
            source = {k: v.expand(self.n_networks, *v.shape[1:]) for k, v in source.items()}
        self.online.load_stacked_state(source)
        self.target.copy_from(self.online)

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
