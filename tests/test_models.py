"""The shipped policies in models/: small, loadable on CPU, and driving their own env."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from swarm_patrol.agents import load_policy
from swarm_patrol.config import EnvConfig
from swarm_patrol.core.maps import random_relevance_map
from swarm_patrol.episodes import map_zones
from swarm_patrol.eval.rollout import run_episodes, start_states
from swarm_patrol.seeds import map_seeds

ROOT = Path(__file__).resolve().parents[1]
#: Setting -> (drones it flies, mode, weights) of each shipped policy. A shared-weights
#: network serves any number of drones; dynamic_n1 is an ensemble of two such networks.
SHIPPED = {
    "static_n1": (1, "static", "shared"),
    "dynamic_n1": (1, "dynamic", "shared"),
    "dynamic_n4_shared": (4, "dynamic", "shared"),
    "dynamic_n4_independent": (4, "dynamic", "independent"),
    "zones_n1": (1, "dynamic", "shared"),
    "zones_n4": (4, "dynamic", "shared"),
}
MAX_BYTES = 20 * 1024 * 1024


@pytest.mark.parametrize("name", list(SHIPPED))
def test_shipped_policy_loads_and_acts(name: str) -> None:
    folder = ROOT / "models" / name
    path = folder / "policy.pt"
    assert path.is_file(), f"{path} is missing"
    assert path.stat().st_size <= MAX_BYTES
    policy = load_policy(path, device="cpu")
    n, mode, weights = SHIPPED[name]
    assert policy.weights == weights
    config = EnvConfig.from_dict(policy.env_config)
    assert config.mode == mode and config.n_drones == policy.n_drones
    if weights == "independent":
        assert policy.n_drones == n
    assert policy.in_channels == config.n_channels
    # The records travel with it, and the README gives the command that trained it.
    recorded = json.loads((folder / "config.json").read_text())
    assert recorded["env"] == policy.env_config
    command = policy.extra["train_command"]
    assert (
        command.startswith("python -m training.train")
        and command in (folder / "README.md").read_text()
    )
    # A few greedy steps on a test map: valid actions, the drones move.
    config = config.replace(n_drones=n, max_cycles=20)
    seed = map_seeds("test", 1)[0]
    relevance = random_relevance_map(config.map_shape, seed)
    starts = [start_states(0, seed, run, config) for run in range(2)]
    zones = [map_zones(config, seed)] * 2  # none but for the zone policies
    episodes = run_episodes(config, str(path), [relevance] * 2, starts, [0, 1], zones=zones)
    for episode in episodes:
        assert episode.actions.min() >= 0 and episode.actions.max() < 12
        assert not np.array_equal(episode.states[0], episode.states[-1])


@pytest.mark.parametrize("name", ["static_n1", "dynamic_n4_shared", "zones_n4"])
def test_masked_policy_never_repeats_a_blocked_action(name: str) -> None:
    """With the infos' action_mask (the default) a shipped policy never takes an action a
    range or (zones_n4, with its random zones) a no-fly zone blocks (no separation here,
    so nothing else blocks one); the plain argmax does on these starts (static_n1 runs
    into a tilt or zoom limit), so the mask is what removes them."""
    policy = load_policy(ROOT / "models" / name / "policy.pt")
    n = SHIPPED[name][0]
    config = EnvConfig.from_dict(policy.env_config).replace(n_drones=n, max_cycles=100)
    seeds = map_seeds("validation", 4)
    maps = [random_relevance_map(config.map_shape, s) for s in seeds for _ in range(4)]
    starts = [start_states(0, s, run, config) for s in seeds for run in range(4)]
    path = str(ROOT / "models" / name / "policy.pt")
    zones = [map_zones(config, s) for s in seeds for _ in range(4)]
    ids = list(range(len(maps)))
    masked = run_episodes(config, path, maps, starts, ids, zones=zones)
    assert not any(episode.blocked.any() for episode in masked)
    if name == "static_n1":
        plain = run_episodes(config, path, maps, starts, ids, action_mask=False)
        assert any(episode.blocked.any() for episode in plain)
