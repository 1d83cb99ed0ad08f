"""The greedy policy that evaluation loads from a checkpoint, and policies made of several.

:func:`load_policy` returns a :class:`Policy`, the greedy policy a ~ argmax_a Q(s, a)
(eq. 8 with epsilon = 0) over PettingZoo-style dicts keyed ``drone_0 ... drone_{N-1}``,
taken over the actions of ``infos[agent]["action_mask"]`` when the caller passes infos.
It needs only this package (numpy and torch), not the training code or the environment.
:func:`average_policies` merges networks of one run into one (a mean of weights);
:func:`ensemble_policies` keeps networks of several runs side by side (a mean of
Q-values). The file format is :mod:`swarm_patrol.agents.checkpoint`'s.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from swarm_patrol.agents.checkpoint import CheckpointError, load_checkpoint, write_state
from swarm_patrol.agents.ddqn import DDQNConfig
from swarm_patrol.agents.networks import OBS_SIZE, QEnsemble, QNetworkStack
from swarm_patrol.agents.q_learner import WEIGHTS, DroneQLearner, masked_q, policy_state
from swarm_patrol.checks import check_choice

_AGENT_NAME = re.compile(r"drone_(\d+)")


_STRUCTURE = ("n_drones", "in_channels", "n_actions", "weights")


def _load_compatible(sources: list[str | os.PathLike[str]], verb: str) -> list[tuple[Path, dict]]:
    """Load ``sources`` and check that they share one structure (drones, channels,
    actions, weights mode, network, parameter names and shapes) and environment config;
    ``verb`` names the operation in the errors. An ensemble source is checked by its
    first member (its others were checked when it was made)."""
    if not sources:
        raise ValueError(f"{verb} needs at least one source checkpoint")
    loaded = [(Path(s), load_checkpoint(s)) for s in sources]
    first_path, first = loaded[0]

    def structure(data: dict) -> tuple:
        state = data["learner"]
        network = DDQNConfig.from_dict(state["config"]).network
        return (*(state[k] for k in _STRUCTURE), network)

    names = (*_STRUCTURE, "network")
    online = first["learner"]["online"]
    for path, data in loaded[1:]:
        for name, mine, theirs in zip(names, structure(first), structure(data), strict=True):
            if mine != theirs:
                raise ValueError(
                    f"cannot {verb} {str(path)!r} with {str(first_path)!r}: {name} "
                    f"{theirs!r} vs {mine!r}"
                )
        if data["env_config"] != first["env_config"]:
            differ = sorted(
                k
                for k in set(data["env_config"]) | set(first["env_config"])
                if data["env_config"].get(k) != first["env_config"].get(k)
            )
            raise ValueError(
                f"cannot {verb} {str(path)!r} with {str(first_path)!r}: their environment "
                f"configs differ in {differ}"
            )
        theirs = data["learner"]["online"]
        if set(theirs) != set(online) or any(theirs[k].shape != online[k].shape for k in online):
            raise ValueError(
                f"cannot {verb} {str(path)!r} with {str(first_path)!r}: their networks' "
                "parameter names or shapes differ"
            )
    return loaded


def _env_steps(data: dict) -> int:
    return int(data["learner"].get("counters", {}).get("env_steps", 0))


def average_policies(
    sources: list[str | os.PathLike[str]],
    destination: str | os.PathLike[str],
    extra: Mapping[str, Any] | None = None,
) -> Path:
    """Write the policy-only checkpoint whose online weights are the mean of ``sources``'.

    Averaging the weights of networks from one run (stochastic weight averaging,
    Izmailov et al. 2018) gives one network, not an ensemble: :func:`load_policy` reads
    it like any other. Every source must come from the same structure (drones,
    channels, actions, weights mode, network) and the same environment config. The
    result keeps the newest source's counters and metadata and records the sources
    (name and environment steps) in ``extra["averaged_from"]``; ``extra`` is merged in
    last. Tensors are summed in float64 and cast back to their own dtype.

    Raises:
        ValueError: If ``sources`` is empty, a source is an ensemble, or the sources
            differ in structure, parameter names or shapes, or environment config.
        FileNotFoundError, CheckpointError: If a source is missing or unreadable.
    """
    loaded = _load_compatible(sources, "average")
    for path, data in loaded:
        if "ensemble" in data["learner"]:
            raise ValueError(
                f"cannot average {str(path)!r}: it is already an ensemble; name its members"
            )
    first = loaded[0][1]
    online = first["learner"]["online"]
    mean = {
        k: (sum(d["learner"]["online"][k].double() for _, d in loaded) / len(loaded)).to(
            online[k].dtype
        )
        for k in online
    }
    newest = max(loaded, key=lambda item: _env_steps(item[1]))[1]
    learner = policy_state(newest["learner"]) | {"online": mean}
    record = [{"file": str(path), "env_steps": _env_steps(data)} for path, data in loaded]
    own = {**newest["extra"], "averaged_from": record, **(extra or {})}
    return write_state(destination, learner, first["env_config"], own)


def _members(path: Path, data: dict) -> tuple[list[dict], list[dict]]:
    """The networks a source brings to an ensemble and their records: an ensemble's
    members with the records it keeps, a member written out of one with its record, or
    the one network of a run's checkpoint."""
    if "ensemble" in data["learner"]:
        weights = data["learner"]["ensemble"]
        records = data["extra"].get("ensemble_of") or []
        if len(records) != len(weights):
            raise ValueError(
                f"cannot ensemble {str(path)!r}: it holds {len(weights)} networks but records "
                f"of {len(records)} (extra['ensemble_of'])"
            )
        return list(weights), [dict(r) for r in records]
    if "member_of" in data["extra"]:
        return [data["learner"]["online"]], [dict(data["extra"]["member_of"])]
    trained = data["extra"].get("train_config") or {}
    member = {
        "file": str(path),
        "env_steps": _env_steps(data),
        "seed": trained.get("seed", data["learner"].get("seed")),
        "run_name": data["extra"].get("run_name"),
    }
    if "averaged_from" in data["extra"]:
        member["averaged_from"] = data["extra"]["averaged_from"]
    return [data["learner"]["online"]], [member]


def ensemble_policies(
    sources: list[str | os.PathLike[str]],
    destination: str | os.PathLike[str],
    extra: Mapping[str, Any] | None = None,
) -> Path:
    """Write the policy-only checkpoint of an ensemble of ``sources``: one policy whose
    Q-values are the mean of theirs (:class:`~swarm_patrol.agents.networks.QEnsemble`).

    Unlike :func:`average_policies`, which merges the weights of networks from one run
    into one network, this keeps every network: it suits networks from separate runs
    (other seeds), whose weights do not average. The file holds each member's online
    weights (version :data:`~swarm_patrol.agents.checkpoint.ENSEMBLE_VERSION`,
    ``learner["ensemble"]``; ``"online"`` is the first member's), the first source's
    counters and metadata, and the sources (file, environment steps, training seed, run
    name and, for a mean of weights, what it was averaged from) in ``extra["ensemble_of"]``;
    ``extra`` is merged in last. A source that is itself an ensemble brings all its
    members with their records, so a shipped ensemble grows by naming it beside new
    networks. :func:`load_policy` reads the file like any other policy; it costs one
    forward pass per member.

    Raises:
        ValueError: If there are fewer than two sources, the sources differ in structure,
            parameter names or shapes, or environment config, or an ensemble among them
            lacks the records of its members.
        FileNotFoundError, CheckpointError: If a source is missing or unreadable.
    """
    if len(sources) < 2:
        raise ValueError(f"an ensemble needs at least two source checkpoints, got {len(sources)}")
    loaded = _load_compatible(sources, "ensemble")
    first = loaded[0][1]
    members, record = [], []
    for path, data in loaded:
        weights, records = _members(path, data)
        members += weights
        record += records
    learner = policy_state(first["learner"]) | {"online": members[0], "ensemble": members}
    own = {k: v for k, v in first["extra"].items() if k not in ("averaged_from", "ensemble_of")}
    return write_state(
        destination, learner, first["env_config"], {**own, "ensemble_of": record, **(extra or {})}
    )


def ensemble_member(
    source: str | os.PathLike[str], index: int, destination: str | os.PathLike[str]
) -> Path:
    """Write the policy-only checkpoint of member ``index`` (1 for the first) of the
    ensemble ``source``: one network, flown alone or warm-starting a run (``--init-from``
    takes one network). Its counters' environment steps are the member's record's, and
    its ``extra`` holds only ``member_of``: the ensemble's file, ``index`` and the member's
    own record (its file, seed, steps), which an ensemble made of it records again; the
    ensemble's other extras describe its first member's run, not this one's.

    Raises:
        ValueError: If ``source`` is one network, not an ensemble, lacks its members'
            records, or has no member ``index``.
        FileNotFoundError, CheckpointError: If ``source`` is missing or unreadable.
    """
    path = Path(source)
    data = load_checkpoint(path)
    if "ensemble" not in data["learner"]:
        raise ValueError(f"{str(path)!r} is one network, not an ensemble: use it as it is")
    weights, records = _members(path, data)
    if not 1 <= index <= len(weights):
        raise ValueError(
            f"{str(path)!r} is an ensemble of {len(weights)} networks: member {index} "
            f"is not one of 1 to {len(weights)}"
        )
    record = records[index - 1]
    counters = dict(data["learner"].get("counters", {})) | {"env_steps": record["env_steps"]}
    learner = policy_state(data["learner"]) | {"online": weights[index - 1], "counters": counters}
    member_of = {"ensemble": str(path), "index": index, **record}
    return write_state(destination, learner, data["env_config"], {"member_of": member_of})


def _frozen_stack(
    network: str,
    in_channels: int,
    n_actions: int,
    n_copies: int,
    weights: Mapping[str, torch.Tensor],
    device: torch.device | str,
) -> QNetworkStack:
    """A gradient-free stack holding a copy of stacked ``weights``; its initialisation
    does not draw from the caller's torch generator."""
    with torch.random.fork_rng(devices=[]):
        stack = QNetworkStack(network, in_channels, n_actions, n_copies, device)
    stack.load_stacked_state(dict(weights))
    stack.requires_grad_(False)
    return stack


class Policy:
    """Greedy multi-drone policy: ``policy(observations, infos) -> actions``.

    Observations and actions are dicts keyed by agent name ``drone_i`` as a PettingZoo
    ``ParallelEnv`` gives and takes them. With shared weights any set of drones works;
    with independent weights the agents must be exactly ``drone_0 ...
    drone_{N-1}`` of the checkpoint (drone i uses network i).

    Args:
        network: The Q-networks (G = 1 for shared weights, G = N for independent), or a
            :class:`~swarm_patrol.agents.networks.QEnsemble` of such stacks.
        weights: ``"shared"`` or ``"independent"``.
        n_drones: Drones the networks were trained with.
        config: The training hyper-parameters (for the record).
        env_config: The environment configuration saved with the weights.
        extra: Other saved metadata.
    """

    def __init__(
        self,
        network: QNetworkStack | QEnsemble,
        weights: str,
        n_drones: int,
        config: DDQNConfig | None = None,
        env_config: Mapping[str, Any] | None = None,
        extra: Mapping[str, Any] | None = None,
    ) -> None:
        check_choice("weights", weights, WEIGHTS)
        expected = 1 if weights == "shared" else n_drones
        if network.n_copies != expected:
            raise ValueError(
                f"{weights} weights for {n_drones} drones need {expected} networks, "
                f"got {network.n_copies}"
            )
        self.network = network.eval()
        self.weights = weights
        self.n_drones = n_drones
        self.config = config
        self.env_config = dict(env_config or {})
        self.extra = dict(extra or {})

    @classmethod
    def from_state(
        cls,
        learner_state: Mapping[str, Any],
        env_config: Mapping[str, Any] | None = None,
        extra: Mapping[str, Any] | None = None,
        device: torch.device | str = "cpu",
    ) -> Policy:
        """Build from the ``learner`` entry of a checkpoint (a learner's state dict)."""
        config = DDQNConfig.from_dict(learner_state["config"])
        weights = str(learner_state["weights"])
        n_drones = int(learner_state["n_drones"])
        shape = (
            config.network,
            int(learner_state["in_channels"]),
            int(learner_state["n_actions"]),
            1 if weights == "shared" else n_drones,
        )
        members = learner_state.get("ensemble") or [learner_state["online"]]
        stacks = [_frozen_stack(*shape, member, device) for member in members]
        network = stacks[0] if len(stacks) == 1 else QEnsemble(stacks)
        return cls(network, weights, n_drones, config, env_config, extra)

    @classmethod
    def from_learner(
        cls, learner: DroneQLearner, device: torch.device | str | None = None
    ) -> Policy:
        """A greedy snapshot of ``learner``'s current online networks (their weights
        alone: no optimiser, generator or replay state is read or copied); its Q-values
        are those of :meth:`DroneQLearner.q_values`, bit for bit, on the same device.

        Args:
            learner: The learner.
            device: Where the snapshot lives; None: the learner's device.
        """
        network = _frozen_stack(
            learner.config.network,
            learner.in_channels,
            learner.n_actions,
            learner.n_networks,
            learner.online.stacked,
            learner.device if device is None else device,
        )
        return cls(network, learner.weights, learner.n_drones, learner.config)

    @property
    def members(self) -> int:
        """How many Q-functions the policy averages (1 unless it is an ensemble)."""
        return len(self.network.members) if isinstance(self.network, QEnsemble) else 1

    @property
    def in_channels(self) -> int:
        """Observation channels C the networks expect."""
        return self.network.in_channels

    def _indices(self, names: list[str]) -> list[int]:
        indices = []
        for name in names:
            match = _AGENT_NAME.fullmatch(name)
            if match is None:
                raise ValueError(f"agent names must be 'drone_<i>', got {name!r}")
            indices.append(int(match.group(1)))
        if self.weights == "independent":
            expected = [f"drone_{i}" for i in range(self.n_drones)]
            if sorted(indices) != list(range(self.n_drones)):
                raise ValueError(
                    f"this checkpoint has independent weights for {self.n_drones} drones "
                    f"({expected[0]} .. {expected[-1]}); got {len(names)} agents "
                    f"{sorted(names)}"
                )
        return indices

    @torch.no_grad()
    def q_values(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Q-values ``(n_actions,)`` of every agent, in one batched forward pass."""
        names = list(observations)
        if not names:
            return {}
        indices = self._indices(names)
        shape = (self.in_channels, OBS_SIZE, OBS_SIZE)
        for name in names:
            if np.shape(observations[name]) != shape:
                raise ValueError(
                    f"observation of {name} has shape {np.shape(observations[name])}, "
                    f"expected {shape}"
                )
        x = torch.as_tensor(
            np.stack([np.asarray(observations[n], dtype=np.float32) for n in names]),
            device=self.network.device,
        )
        if self.weights == "shared":
            q = self.network.forward_drones(x[None])[0]
        else:
            order = torch.as_tensor(np.argsort(indices))  # network g sees drone g
            q = torch.empty(len(names), self.network.n_actions, device=x.device)
            q[order] = self.network.forward_drones(x[order][None])[0]
        q_np = q.cpu().numpy()
        return {name: q_np[i] for i, name in enumerate(names)}

    @torch.no_grad()
    def act_batch(
        self, observations: np.ndarray, action_mask: np.ndarray | None = None
    ) -> np.ndarray:
        """Greedy actions ``(E, N)`` of ``(E, N, C, 64, 64)`` observations (E copies of the
        N drones ``drone_0 .. drone_{N-1}``, as :class:`swarm_patrol.vector.
        BatchedSwarmPatrol` returns them), in one forward pass; ties go to the lowest id.

        With ``action_mask (E, N, n_actions)`` (the batched env's ``infos["action_mask"]``)
        each drone chooses among the actions its mask allows."""
        x_np = np.asarray(observations, dtype=np.float32)
        shape = (self.in_channels, OBS_SIZE, OBS_SIZE)
        if x_np.ndim != 5 or x_np.shape[2:] != shape:
            raise ValueError(f"observations must have shape (E, N, *{shape}), got {x_np.shape}")
        n = x_np.shape[1]
        if self.weights == "independent" and n != self.n_drones:
            raise ValueError(
                f"this checkpoint has independent weights for {self.n_drones} drones, got {n}"
            )
        x = torch.as_tensor(x_np, device=self.network.device)
        q = self.network.forward_drones(x).cpu().numpy()
        if action_mask is not None:
            q = masked_q(q, action_mask)
        return q.argmax(axis=-1).astype(np.int64)

    def __call__(
        self, observations: Mapping[str, np.ndarray], infos: Mapping[str, Any] | None = None
    ) -> dict[str, int]:
        """Greedy actions ``{agent: argmax_a Q(obs, a)}`` (ties go to the lowest id).

        Where ``infos[agent]`` holds an ``action_mask`` (as :class:`swarm_patrol.
        SwarmPatrolEnv` gives it), the argmax runs over the actions it allows; the mask
        comes from the drone's own state, never from the map. Pass no ``infos`` for the
        argmax over every action."""
        actions = {}
        for name, q in self.q_values(observations).items():
            mask = (infos or {}).get(name, {}).get("action_mask")
            actions[name] = int(np.argmax(q if mask is None else masked_q(q, mask)))
        return actions


def load_policy(path: str | os.PathLike[str], device: torch.device | str = "cpu") -> Policy:
    """Load the greedy :class:`Policy` of a checkpoint.

    Raises:
        FileNotFoundError: If ``path`` does not exist.
        CheckpointError: If the file is not a readable checkpoint.
    """
    data = load_checkpoint(path, device)
    try:
        return Policy.from_state(data["learner"], data["env_config"], data["extra"], device)
    except (KeyError, TypeError, ValueError) as err:
        raise CheckpointError(f"{str(Path(path))!r} holds an unusable policy: {err}") from err
