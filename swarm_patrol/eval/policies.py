"""Policy specs and the environment a policy is flown in.

A spec is a baseline name (:data:`swarm_patrol.baselines.BASELINES`), a checkpoint path
(loaded with :func:`swarm_patrol.agents.load_policy`) or an RLlib algorithm checkpoint
folder; ``{n}`` in a path is replaced by the number of drones. torch (and ray) are
imported only when a checkpoint is loaded.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from swarm_patrol.baselines import BASELINES, make_baseline
from swarm_patrol.config import EnvConfig

if TYPE_CHECKING:
    from swarm_patrol.eval.args import CommonArgs

#: EnvConfig fields that shape the observation and nothing else.
OBSERVATION_FIELDS = (
    "obs_size",
    "obs_pixel",
    "obs_sampling",
    "observe_others",
    "observe_base",
    "observe_camera",
    "observe_best",
)

#: Swarm sizes tried for a ``{n}`` path when looking for a checkpoint's saved config.
_SIZES = (1, 2, 4, 8)


def is_baseline(spec: str) -> bool:
    """Whether ``spec`` names a baseline rather than a checkpoint."""
    return spec in BASELINES


def policy_label(spec: str) -> str:
    """How the reports name a policy: a baseline by name, a checkpoint by its file name."""
    return spec if is_baseline(spec) else f"policy ({Path(spec).name})"


def policy_list(main: str, compare: Sequence[str]) -> list[str]:
    """``main`` and then the ``compare`` specs, each once, in order.

    Raises:
        ValueError: If two of them would be reported under one name (two checkpoints of
            the same file name, as two runs' ``best.pt``), whose rows would merge.
    """
    specs = list(dict.fromkeys((main, *compare)))
    named: dict[str, str] = {}
    for spec in specs:
        label = policy_label(spec)
        if label in named:
            raise ValueError(
                f"--policy/--compare: {named[label]!r} and {spec!r} would both be reported as "
                f"{label!r}; give one of them another file name"
            )
        named[label] = spec
    return specs


def load_checkpoint_policy(path: str | os.PathLike[str]) -> Any:
    """``swarm_patrol.agents.load_policy(path)``, imported only when needed.

    Raises:
        RuntimeError: If the agents package (torch) cannot be imported.
    """
    errors = []
    for module in ("swarm_patrol.agents", "swarm_patrol.agents.policy"):
        try:
            loader = importlib.import_module(module).load_policy
        except (ImportError, AttributeError) as exc:
            errors.append(f"{module}: {exc}")
            continue
        return loader(path)
    raise RuntimeError(
        "checkpoint policies need swarm_patrol.agents.load_policy, which is not available ("
        + "; ".join(errors)
        + f"); use a baseline instead: {', '.join(BASELINES)}"
    )


def make_policy(spec: str, env: Any, seed: int, n_drones: int = 1) -> Any:
    """A baseline by name, or a checkpoint policy by path ('{n}' replaced by N); with a
    battery in ``env``, either comes home to charge (:class:`swarm_patrol.recharge.
    ReturnToBase`).

    Raises:
        ValueError: If ``spec`` is neither a baseline nor an existing path.
    """
    if is_baseline(spec):
        return make_baseline(spec, env, seed)
    path = spec.replace("{n}", str(n_drones))
    if not Path(path).exists():
        raise ValueError(
            f"policy {spec!r} is neither a baseline ({', '.join(BASELINES)}) nor an existing "
            f"checkpoint path ({path!r})"
        )
    if (Path(path) / "benchmarl.json").is_file():  # a BenchMARL snapshot folder
        from swarm_patrol.integrations.benchmarl_peer import BenchMARLPolicy

        return _coming_home(BenchMARLPolicy(path), env)
    if (Path(path) / "learner_group").is_dir():  # an RLlib algorithm checkpoint
        from swarm_patrol.integrations.rllib import RLlibPolicy, module_path

        if module_path(path, "shared").is_dir():
            policy = RLlibPolicy(path)
        else:
            policy = RLlibPolicy(path, {f"drone_{i}": f"drone_{i}" for i in range(n_drones)})
    else:
        policy = load_checkpoint_policy(path)
    return _coming_home(policy, env)


def _coming_home(policy: Any, env: Any) -> Any:
    """``policy`` with the return rule where ``env`` has a battery (as the baselines fly)."""
    if env is None or env.config.battery is None:
        return policy
    from swarm_patrol.recharge import ReturnToBase

    return ReturnToBase(policy, env)


def check_policy_spec(spec: str) -> None:
    """Fail early, in the parent process, on a policy that cannot be made.

    Raises:
        ValueError: If ``spec`` is neither a baseline nor an existing path (for any N).
    """
    if is_baseline(spec):
        return
    paths = [spec.replace("{n}", str(n)) for n in _SIZES] if "{n}" in spec else [spec]
    if not any(Path(p).exists() for p in paths):
        raise ValueError(
            f"--policy {spec!r} is neither a baseline ({', '.join(BASELINES)}) nor an "
            "existing checkpoint path"
        )


def saved_env_config(saved: Mapping[str, Any]) -> EnvConfig:
    """The EnvConfig a checkpoint saved, its fields unknown to this version left out."""
    known = set(EnvConfig.field_names())
    return EnvConfig.from_dict({k: v for k, v in dict(saved).items() if k in known})


def base_config(args: CommonArgs) -> EnvConfig:
    """The EnvConfig to evaluate in: --env-config's, else a checkpoint policy's own (the
    one saved with its weights), else the defaults. Each suite then sets its mode,
    number of drones and episode length."""
    if args.env_config is not None:
        return EnvConfig.from_json(Path(args.env_config).read_text())
    saved = saved_policy_config(args.policy)
    return saved_env_config(saved) if saved else EnvConfig()


def saved_policy_config(spec: str) -> Mapping[str, Any] | None:
    """The env config saved with a checkpoint policy (for a ``{n}`` path, the first of
    its swarm sizes found); None for a baseline, an RLlib folder or a file without one."""
    if is_baseline(spec):
        return None
    paths = [spec.replace("{n}", str(n)) for n in _SIZES]
    path = next((p for p in paths if Path(p).is_file()), None)  # RLlib ones are folders
    return getattr(load_checkpoint_policy(path), "env_config", None) if path else None


def training_families(spec: str) -> tuple[str, ...]:
    """The map families a checkpoint policy was trained on: its saved env config's
    ``map_family`` (blobs for a policy saved before there were families); () where
    nothing is saved (a baseline, an RLlib folder)."""
    saved = saved_policy_config(spec)
    return saved_env_config(saved).map_families if saved else ()


def observed_as(config: EnvConfig, policy_config: Mapping[str, Any] | None) -> EnvConfig:
    """``config`` with the observation options of a policy's saved env config: the task
    (map, camera, dynamics, scoring) stays ``config``'s, the view becomes the policy's.

    A policy that records no env config (``policy_config`` None or empty, as one built
    from a learner) sees the task as ``config`` shows it."""
    if not policy_config:
        return config
    # A field missing from an older saved config had its default then.
    saved = {k: getattr(EnvConfig(), k) for k in OBSERVATION_FIELDS} | dict(policy_config)
    return config.replace(**{k: saved[k] for k in OBSERVATION_FIELDS})
