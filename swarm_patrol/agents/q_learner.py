"""What every Q-learner of the drones shares: the networks, acting, checking transitions.

A learner holds one Q-network per parameter group (``weights="shared"``: one for every
drone; ``"independent"``: one per drone, stacked so that all of them run in one
``torch.func.vmap`` call, :class:`~swarm_patrol.agents.networks.QNetworkStack`), one Adam
optimiser per network, the exploration generator and the counters. Two learners build on
it: :class:`~swarm_patrol.agents.learner.MultiDroneDDQN` (the paper's Double DQN, a
replay memory and a target network) and :class:`~swarm_patrol.agents.pqn.MultiDronePQN`
(Q(lambda) over short rollouts of many env copies, no replay or target network).

Counting. ``env_steps`` counts joint environment steps (every drone acts once); with E
environment copies stepped together each ``observe`` adds E. Epsilon (eq. 8) decays with
``env_steps``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import torch
from torch import nn

from swarm_patrol.agents.ddqn import DDQNConfig, make_adam
from swarm_patrol.agents.exploration import allowed_mask, epsilon_greedy, epsilon_ladder
from swarm_patrol.agents.networks import OBS_SIZE, QNetworkStack
from swarm_patrol.agents.replay import Transitions, check_transitions, mask_bits
from swarm_patrol.checks import check_choice, check_int, check_number

WEIGHTS = ("shared", "independent")

#: Keys of a policy-only learner state (``state_dict(resumable=False)``).
POLICY_KEYS = (
    "version", "algo", "n_drones", "in_channels", "n_actions", "weights", "seed", "config",
    "pqn", "constant_channels", "binary_channels", "online", "counters",
)  # fmt: skip


def policy_state(state: Mapping[str, Any]) -> dict[str, Any]:
    """The policy-only part of a learner's state dict (``resumable=False``): what its
    ``describe`` records, the online weights and the counters."""
    return {key: state[key] for key in POLICY_KEYS if key in state} | {"resumable": False}


def seed_int(seq: np.random.SeedSequence) -> int:
    """One 64-bit integer seed drawn from ``seq``."""
    return int(seq.generate_state(1, dtype=np.uint64)[0])


def masked_q(q: np.ndarray, action_mask: np.ndarray) -> np.ndarray:
    """``q (..., A)`` with the actions ``action_mask (..., A)`` forbids set to -inf.

    Raises:
        ValueError: If the shapes differ or a mask forbids every action.
    """
    return np.where(allowed_mask(action_mask, q.shape), q, -np.inf)


class DroneQLearner:
    """The networks, optimisers, acting and counters of N drones' Q-learners.

    Args:
        n_drones: Number of drones N, >= 1.
        in_channels: Observation channels C.
        config: Hyper-parameters (the network, learning rate, exploration schedule...).
        weights: ``"shared"`` or ``"independent"``.
        device: Torch device of networks and batches.
        seed: Seeds network initialisation, exploration and :attr:`streams`, one more
            seed sequence per network for what the subclass draws (replay sampling,
            shuffling). None draws fresh entropy (recorded in :attr:`seed`).
        n_actions: Number of discrete actions (12, docs/design.md section 3).
    """

    def __init__(
        self,
        n_drones: int,
        in_channels: int,
        config: DDQNConfig | None,
        weights: str,
        device: torch.device | str,
        seed: int | None,
        n_actions: int,
    ) -> None:
        check_int("n_drones", n_drones)
        check_choice("weights", weights, WEIGHTS)
        self.config = config if config is not None else DDQNConfig()
        self.n_drones = n_drones
        self.in_channels = in_channels
        self.n_actions = n_actions
        self.weights = weights
        self.device = torch.device(device)
        self.n_networks = 1 if weights == "shared" else n_drones
        seq = np.random.SeedSequence(seed)
        self.seed: int = int(seq.entropy)  # type: ignore[arg-type]
        init_seq, act_seq, *self.streams = seq.spawn(2 + self.n_networks)
        cfg = self.config
        # Initialise from a private seed without disturbing torch's global generator.
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed_int(init_seq))
            self.online = QNetworkStack(
                cfg.network, in_channels, n_actions, self.n_networks, self.device
            )
        self.optimizers = [
            make_adam(net.parameters(), cfg.lr, cfg.fused_adam) for net in self.online.networks
        ]
        self.rng = np.random.default_rng(act_seq)
        self.env_steps = 0
        self.n_updates = 0

    # ----------------------------------------------------------------- structure

    def network_index(self, drone: int) -> int:
        """Index of the network that drone ``drone`` uses."""
        if not 0 <= drone < self.n_drones:
            raise IndexError(f"drone {drone} out of range [0, {self.n_drones})")
        return 0 if self.weights == "shared" else drone

    def network(self, drone: int) -> nn.Module:
        """The live online Q-network of drone ``drone`` (the same object for all if shared)."""
        return self.online.networks[self.network_index(drone)]

    def schedule_learning_rate(self) -> None:
        """Set every optimiser's rate to the schedule's at the current ``env_steps``
        (:meth:`DDQNConfig.learning_rate`); the learners call it before their updates, so
        that a resumed run recomputes it from its counters."""
        rate = self.config.learning_rate(self.env_steps)
        for optimizer in self.optimizers:
            for group in optimizer.param_groups:
                group["lr"] = rate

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
                the schedule (:attr:`epsilon`), spread over the env copies by
                ``eps_ladder``. 0 is greedy (ties go to the lowest id).
            action_mask: ``(N, A)`` or ``(E, N, A)`` 0/1, the actions each drone may
                take (the env's ``infos["action_mask"]``): the random action is uniform
                over them and the greedy one the best of them. None: every action.

        Returns:
            int64 actions of shape ``(N,)`` or ``(E, N)``.
        """
        eps = self.epsilon if epsilon is None else float(epsilon)
        check_number("epsilon", eps, 0.0, 1.0)
        lead = np.asarray(obs).shape[:-3]
        rates = eps
        if epsilon is None and self.config.eps_ladder > 0 and len(lead) == 2:
            rates = epsilon_ladder(eps, lead[0], self.config.eps_ladder)
        allowed = None
        if action_mask is not None:
            allowed = allowed_mask(action_mask, (*lead, self.n_actions))
        if eps >= 1.0:
            self._obs_batch(obs)  # validate only
            greedy = np.zeros(lead, dtype=np.int64)
        else:
            q = self.q_values(obs)
            greedy = (q if allowed is None else masked_q(q, allowed)).argmax(axis=-1)
        # The same random numbers whatever epsilon is, so runs stay comparable.
        return epsilon_greedy(greedy, rates, self.rng, self.n_actions, allowed)

    # ------------------------------------------------------------ transitions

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

    @torch.no_grad()
    def init_weights(self, state: Mapping[str, Any]) -> None:
        """Start from another learner's online weights (a warm start; nothing else is
        taken: replay, optimisers, counters and generators stay this learner's).

        The online networks get the weights (and the target networks, where the learner
        has them). A state with one network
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
                "takes one network (write one of its members with `python -m training.ensemble "
                "FILE --member K --out ONE.pt`)"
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
        self._after_init_weights()

    def _after_init_weights(self) -> None:
        """What a subclass must update once the online weights were replaced."""

    def _check_structure(self, state: Mapping[str, Any], version: int) -> None:
        """Raise ValueError unless ``state`` has the state layout ``version`` and was made
        by a learner of this structure (drones, channels, actions, weights, network)."""
        if state.get("version") != version:
            raise ValueError(
                f"state has learner version {state.get('version')!r}; this code reads "
                f"version {version}"
            )
        mine = (self.n_drones, self.in_channels, self.n_actions, self.weights, self.config.network)
        theirs = tuple(state[k] for k in ("n_drones", "in_channels", "n_actions", "weights"))
        theirs += (state["config"]["network"],)
        if mine != theirs:
            raise ValueError(
                "state is for (n_drones, in_channels, n_actions, weights, network) = "
                f"{theirs}, this learner is {mine}"
            )
