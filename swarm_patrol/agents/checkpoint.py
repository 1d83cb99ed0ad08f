"""The checkpoint file: what it holds, its checksum, and its one atomic writer.

A checkpoint is one ``torch.save`` file holding only tensors and JSON-compatible
values, so :func:`load_checkpoint` can use ``torch.load(weights_only=True)`` and a
crafted file cannot run code:

    {"format": "swarm_patrol.agents.checkpoint", "version": 2,
     "learner": MultiDroneDDQN.state_dict(...),   # weights, optimisers, counters, RNG
     "env_config": {...}, "extra": {...},         # what the caller records
     "sha256": "..."}                             # of the entries above (see _digest)

Version 3 is written only for an ensemble (:func:`swarm_patrol.agents.policy.ensemble_policies`):
its learner entry also holds ``"ensemble"``, the online weights of every member, so that
code which reads only versions 1 and 2 refuses it rather than acting on one member alone.

The checksum covers the content (every key, tensor dtype, shape and bytes, and plain
value), not torch's archive bytes, so it is checked after loading and catches damage
that still unpickles. Version 1 files (no checksum) are still read.

Every checkpoint is written by :func:`write_state`, atomically: it writes a temporary
file in the same folder, flushes and fsyncs it, then ``os.replace``-s it over the
target, so a crash leaves the old checkpoint or the new one, never half of one.
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

from swarm_patrol.agents.q_learner import DroneQLearner, policy_state
from swarm_patrol.atomic import atomic_write

CHECKPOINT_FORMAT = "swarm_patrol.agents.checkpoint"
CHECKPOINT_VERSION = 2
#: The version of an ensemble's file (its learner entry holds ``"ensemble"``).
ENSEMBLE_VERSION = 3
#: Versions :func:`load_checkpoint` reads; version 1 predates the checksum.
READABLE_VERSIONS = (1, 2, 3)
_CHECKED = ("format", "version", "learner", "env_config", "extra")


class CheckpointError(ValueError):
    """A file is not a readable swarm_patrol checkpoint (corrupt, truncated, foreign)."""


def _json_compatible(value: Mapping[str, Any] | None, name: str) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise TypeError(f"{name} must be a dict, got {type(value).__name__}")
    try:
        return json.loads(json.dumps(dict(value)))
    except (TypeError, ValueError) as err:
        raise TypeError(
            f"{name} must be JSON-compatible (plain dicts/lists/str/numbers): {err}"
        ) from err


def _feed(hasher: Any, value: Any) -> None:
    """Hash ``value`` canonically: type tags, sorted dict keys, tensor dtype/shape/bytes."""
    if isinstance(value, torch.Tensor):
        tensor = value.detach().cpu().contiguous()
        hasher.update(f"T{tensor.dtype}{tuple(tensor.shape)}".encode())
        try:
            data = tensor.numpy().tobytes()
        except TypeError:  # bfloat16 and the like: numpy lacks the dtype, hash the bits
            same_size = {1: torch.uint8, 2: torch.int16, 4: torch.int32, 8: torch.int64}
            data = tensor.view(same_size[tensor.element_size()]).numpy().tobytes()
        hasher.update(data)
    elif isinstance(value, Mapping):
        hasher.update(f"D{len(value)}".encode())
        for key in sorted(value, key=repr):
            hasher.update(f"K{key!r}".encode())
            _feed(hasher, value[key])
    elif isinstance(value, (list, tuple)):
        hasher.update(f"L{len(value)}".encode())
        for item in value:
            _feed(hasher, item)
    else:  # str, int, float, bool, None
        hasher.update(f"V{type(value).__name__}:{value!r}".encode())


def _digest(payload: Mapping[str, Any]) -> str:
    """sha256 of a checkpoint's checked entries (everything but the checksum)."""
    hasher = hashlib.sha256()
    _feed(hasher, {k: payload[k] for k in _CHECKED if k in payload})
    return hasher.hexdigest()


def write_state(
    path: str | os.PathLike[str],
    learner: Mapping[str, Any],
    env_config: Mapping[str, Any] | None,
    extra: Mapping[str, Any] | None,
) -> Path:
    """Atomically write a checkpoint of ``learner`` (a learner state) with its checksum:
    version :data:`ENSEMBLE_VERSION` if it holds an ensemble, else
    :data:`CHECKPOINT_VERSION`.

    Raises:
        TypeError: If ``env_config`` or ``extra`` is not JSON-compatible.
    """
    payload = {
        "format": CHECKPOINT_FORMAT,
        "version": ENSEMBLE_VERSION if "ensemble" in learner else CHECKPOINT_VERSION,
        "learner": dict(learner),
        "env_config": _json_compatible(env_config, "env_config"),
        "extra": _json_compatible(extra, "extra"),
    }
    payload["sha256"] = _digest(payload)
    path = Path(path)
    with atomic_write(path) as handle:
        torch.save(payload, handle)
    return path


def save_checkpoint(
    path: str | os.PathLike[str],
    learner: DroneQLearner,
    env_config: Mapping[str, Any] | None = None,
    extra: Mapping[str, Any] | None = None,
    include_replay: bool = False,
    resumable: bool = True,
) -> Path:
    """Atomically write a checkpoint of ``learner``.

    Args:
        path: Destination file; its folder is created if missing.
        learner: The learner to save (:meth:`MultiDroneDDQN.state_dict`).
        env_config: The environment's configuration as a JSON-compatible dict.
        extra: Anything else JSON-compatible (run name, step, metrics, ...).
        include_replay: Also save replay contents, for a bit-exact resume.
        resumable: False saves only what :func:`load_policy` needs (online weights
            and metadata): a quarter of the size, but training cannot resume from it.

    Returns:
        The path written.

    Raises:
        TypeError: If ``env_config`` or ``extra`` is not JSON-compatible.
    """
    state = learner.state_dict(include_replay=include_replay, resumable=resumable)
    return write_state(path, state, env_config, extra)


def load_checkpoint(path: str | os.PathLike[str], device: torch.device | str = "cpu") -> dict:
    """Read and check a checkpoint written by :func:`save_checkpoint`.

    Raises:
        FileNotFoundError: If ``path`` does not exist.
        CheckpointError: If the file is corrupt, truncated, fails its sha256 checksum
            or is not such a checkpoint.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {str(path)!r} does not exist")
    try:
        data = torch.load(path, map_location=device, weights_only=True)
    except Exception as err:  # torch raises many types for damaged files
        detail = (str(err).splitlines() or [""])[0][:200]
        if isinstance(err, pickle.UnpicklingError):  # torch's text suggests weights_only=False
            detail = "not a torch archive of tensors and plain values"
        raise CheckpointError(
            f"cannot read checkpoint {str(path)!r}: the file is corrupt, truncated or not "
            f"a swarm_patrol checkpoint ({type(err).__name__}: {detail})"
        ) from err
    _check_version_and_checksum(data, path)
    _check_entries(data, path)
    return data


def _check_version_and_checksum(data: Any, path: Path) -> None:
    """CheckpointError unless ``data`` is a checkpoint of a readable version whose
    checksum (from version 2 on) is its content's."""
    if not isinstance(data, dict) or data.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{str(path)!r} is not a {CHECKPOINT_FORMAT} file")
    if data.get("version") not in READABLE_VERSIONS:
        raise CheckpointError(
            f"{str(path)!r} has checkpoint version {data.get('version')!r}; "
            f"this code reads versions {READABLE_VERSIONS}"
        )
    if data["version"] < 2:
        return
    recorded = data.get("sha256")
    if not isinstance(recorded, str):
        raise CheckpointError(f"{str(path)!r} lacks its sha256 checksum")
    actual = _digest(data)
    if actual != recorded:
        raise CheckpointError(
            f"checkpoint {str(path)!r} fails its checksum (recorded sha256 "
            f"{recorded[:12]}..., content {actual[:12]}...): the file is corrupt or "
            f"was altered"
        )


def _check_entries(data: dict, path: Path) -> None:
    """CheckpointError unless the checkpoint has every entry a policy needs and, if it
    is an ensemble, a well-formed list of members."""
    missing = [k for k in ("learner", "env_config", "extra") if k not in data]
    learner_keys = ("n_drones", "in_channels", "n_actions", "weights", "config", "online")
    if not missing and isinstance(data["learner"], dict):
        missing = [f"learner.{k}" for k in learner_keys if k not in data["learner"]]
    if missing:
        raise CheckpointError(f"{str(path)!r} lacks {missing}")
    members = data["learner"].get("ensemble")
    if members is not None and (
        data["version"] < ENSEMBLE_VERSION
        or not isinstance(members, list)
        or len(members) < 2
        or not all(isinstance(m, dict) for m in members)
    ):
        raise CheckpointError(
            f"{str(path)!r} has a malformed ensemble: expected a version-{ENSEMBLE_VERSION} "
            "file whose learner.ensemble lists the weights of two or more networks"
        )


def export_policy(
    source: str | os.PathLike[str],
    destination: str | os.PathLike[str],
    extra: Mapping[str, Any] | None = None,
) -> Path:
    """Write the policy-only checkpoint of ``source`` to ``destination`` (atomically).

    The result holds the online weights, the environment config and ``source``'s extra
    metadata updated with ``extra``: what :func:`load_policy` needs, about a quarter of
    a resumable checkpoint (no target network, optimiser state, RNG states or replay).
    It cannot resume training.

    Raises:
        FileNotFoundError: If ``source`` does not exist.
        CheckpointError: If ``source`` is not a readable checkpoint.
    """
    data = load_checkpoint(source)
    learner = policy_state(data["learner"])
    if "ensemble" in data["learner"]:
        learner["ensemble"] = data["learner"]["ensemble"]
    return write_state(destination, learner, data["env_config"], {**data["extra"], **(extra or {})})
