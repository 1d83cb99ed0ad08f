"""Bad environment configs: every one gets an error that names the field and the value.

Cases (34: the 29 rows of ``CASES``, each through the constructor, ``from_dict``,
``replace`` and the env; 4 unknown-name entry points; too many drones for the
separation): inverted and empty ranges, zero and negative sizes, NaN, tilt at or past
the horizon, K < 2, n_drones 0, too many drones for the map with min_separation, unknown
option names, wrong types.
"""

from __future__ import annotations

import pytest

from swarm_patrol.config import EnvConfig
from swarm_patrol.env import SwarmPatrolEnv

CASES = [
    # (changes, error, words the message must hold)
    ({"z_min": 30.0, "z_max": 2.0}, ValueError, ("z_min", "z_max")),
    ({"z_min": 5.0, "z_max": 5.0}, ValueError, ("z_min", "z_max")),
    ({"f_min": 12.0, "f_max": 4.0}, ValueError, ("f_min", "f_max")),
    ({"k_corners": (64.0, 16.0, 256.0, 1024.0)}, ValueError, ("k_corners", "a0 <= a1")),
    ({"k_corners": (1.0, 2.0, 3.0)}, ValueError, ("k_corners", "4 areas")),
    ({"width": 0.0}, ValueError, ("width", "> 0")),
    ({"height": -5.0}, ValueError, ("height", "> 0")),
    ({"width": float("nan")}, ValueError, ("width", "nan")),
    ({"map_shape": (0, 10)}, ValueError, ("map_shape[0]", ">= 1")),
    ({"map_shape": (10, 10, 3)}, ValueError, ("map_shape", "rows, cols")),
    ({"sensor_width": -1.0}, ValueError, ("sensor_width",)),
    ({"obs_size": 4}, ValueError, ("obs_size", ">= 8")),
    ({"phi_min_deg": 10.0}, ValueError, ("phi_min_deg", "horizon")),
    ({"phi_min_deg": 90.0}, ValueError, ("phi_min_deg", "< 90")),
    ({"lattice_size": 1}, ValueError, ("lattice_size", ">= 2")),
    ({"n_drones": 0}, ValueError, ("n_drones", ">= 1")),
    ({"n_drones": -3}, ValueError, ("n_drones", ">= 1")),
    ({"mask_floor": 1.0}, ValueError, ("mask_floor", "[0, 1)")),
    ({"mask_recovery": -0.1}, ValueError, ("mask_recovery", "[0, 1]")),
    ({"min_separation": -1.0}, ValueError, ("min_separation", ">= 0")),
    ({"max_cycles": 0}, ValueError, ("max_cycles", ">= 1")),
    ({"mode": "chaotic"}, ValueError, ("mode", "chaotic")),
    ({"n_drones": 2.5}, TypeError, ("n_drones", "int")),
    ({"n_drones": True}, TypeError, ("n_drones", "int")),
    ({"width": "100"}, TypeError, ("width", "number")),
    ({"map_shape": "100x100"}, TypeError, ("map_shape", "tuple")),
    ({"lattice_size": 8.0}, TypeError, ("lattice_size", "int")),
    ({"observe_others": 1}, TypeError, ("observe_others", "bool")),
    ({"reward_scale": None}, TypeError, ("reward_scale", "number")),
]


@pytest.mark.parametrize(("changes", "error", "words"), CASES, ids=lambda c: str(c)[:40])
def test_bad_fields(changes: dict, error: type, words: tuple[str, ...], assert_clear) -> None:
    for build in (lambda: EnvConfig(**changes), lambda: EnvConfig.from_dict(changes)):
        with pytest.raises(error) as excinfo:
            build()
        assert_clear(excinfo, *words)
    with pytest.raises(error):
        EnvConfig().replace(**changes)
    with pytest.raises(error):
        SwarmPatrolEnv(backend="numpy", **changes)


def test_unknown_option_names(assert_clear) -> None:
    for build in (
        lambda: EnvConfig.from_dict({"n_drone": 2}),
        lambda: EnvConfig().replace(n_drone=2),
        lambda: SwarmPatrolEnv(n_drone=2),
        lambda: EnvConfig.from_json('{"lattice": 8}'),
    ):
        with pytest.raises(TypeError) as excinfo:
            build()
        assert "unknown option" in str(excinfo.value)
    with pytest.raises(TypeError) as excinfo:
        EnvConfig.from_dict({"n_drone": 2})
    assert_clear(excinfo, "n_drone", "known options", "n_drones")


def test_too_many_drones_for_the_separation(assert_clear) -> None:
    # A 10 m x 10 m area at most 3 m high cannot hold 40 drones 20 m apart.
    env = SwarmPatrolEnv(
        backend="numpy", n_drones=40, width=10.0, height=10.0, map_shape=(10, 10),
        z_min=2.0, z_max=3.0, min_separation=20.0,
    )  # fmt: skip
    with pytest.raises(ValueError) as excinfo:
        env.reset(seed=0)
    assert_clear(excinfo, "n_drones=40", "min_separation=20.0", "fewer drones")
