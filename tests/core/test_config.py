"""EnvConfig: defaults, validation messages, JSON round trip, immutability.

The defaults are those of docs/design.md sections 3-7 and 10.
"""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any

import pytest

from swarm_patrol.config import EnvConfig


def test_defaults_are_the_reference_preset() -> None:
    """docs/design.md section 10, value by value."""
    c = EnvConfig()
    assert (c.width, c.height, c.map_shape) == (100.0, 100.0, (100, 100))
    assert (c.z_min, c.z_max) == (2.0, 30.0)
    assert (c.phi_min_deg, c.f_min, c.f_max) == (35.0, 4.0, 12.0)
    assert (c.sensor_width, c.sensor_height) == (6.4, 4.8)
    assert c.lattice_size == 32
    assert c.k_corners == (16.0, 64.0, 256.0, 1024.0)
    assert (c.mask_floor, c.mask_recovery) == (0.1, 0.02)
    assert (c.obs_size, c.n_channels) == (64, 2)
    assert c.pixel_size == 1.0
    assert c.n_drones == 1 and c.mode == "static" and c.temporal_update == "resolution"
    assert c.episode_length == 200
    assert EnvConfig(mode="dynamic").episode_length == 1000
    assert EnvConfig(mode="dynamic", max_cycles=7).episode_length == 7
    assert c.phi_min == pytest.approx(math.radians(35.0))


def test_half_vertical_fov() -> None:
    """tan(half fov) = (s_h / 2) / f_min: 30.96 deg for the reference camera."""
    assert EnvConfig().half_vertical_fov_deg == pytest.approx(30.9638, abs=1e-4)
    assert EnvConfig(f_min=8.0, phi_min_deg=20.0).half_vertical_fov_deg == pytest.approx(
        math.degrees(math.atan(0.3))
    )


def test_pixel_size_is_the_smaller_cell_side() -> None:
    """obs_pixel None: one map cell, the smaller side of a non-square cell."""
    assert EnvConfig(width=100.0, height=60.0, map_shape=(20, 50)).pixel_size == 2.0
    assert EnvConfig(obs_pixel=0.5).pixel_size == 0.5


@pytest.mark.parametrize(
    ("kwargs", "window"),
    [
        (dict(), (1, 1)),  # nearest: one cell
        (dict(obs_sampling="mean", obs_pixel=0.5), (1, 1)),  # h = floor(0.5 + 0.354)
        (dict(obs_sampling="mean"), (3, 3)),  # 1 m pixels: h = floor(0.5 + 0.707) = 1
        (dict(obs_sampling="mean", obs_pixel=2.0), (3, 3)),  # floor(0.5 + 1.414) = 1
        (dict(obs_sampling="mean", obs_pixel=3.125), (5, 5)),  # floor(0.5 + 2.210) = 2
        (dict(obs_sampling="mean", obs_pixel=5.0), (9, 9)),  # floor(0.5 + 3.536) = 4
        (dict(obs_sampling="nearest", obs_pixel=5.0), (1, 1)),
        # 3 m rows and 2 m columns, 6 m pixels: rows floor(0.5 + 1.414), columns 2.121
        (
            dict(obs_sampling="mean", width=100.0, height=60.0, map_shape=(20, 50), obs_pixel=6.0),
            (3, 5),
        ),
        # 9 m pixels: rows floor(0.5 + 2.121) = 2, columns floor(0.5 + 3.182) = 3
        (
            dict(obs_sampling="mean", width=100.0, height=60.0, map_shape=(20, 50), obs_pixel=9.0),
            (5, 7),
        ),
    ],
)
def test_obs_window_reaches_a_pixel_diagonal_from_each_cell(
    kwargs: dict, window: tuple[int, int]
) -> None:
    assert EnvConfig(**kwargs).obs_window == window
    assert EnvConfig(observe_others=True).n_channels == 3
    assert EnvConfig(observe_camera=True).n_channels == 5
    assert EnvConfig(observe_others=True, observe_camera=True).camera_channel == 3
    both = EnvConfig(observe_others=True, observe_base=True, observe_camera=True)
    assert (both.n_channels, both.base_channel, both.camera_channel) == (7, 3, 4)
    assert both.binary_channels == (1, 2)
    assert EnvConfig(observe_base=True).base_channel == 2
    assert EnvConfig().base_channel is None and EnvConfig().binary_channels == (1,)


BAD_VALUES: list[tuple[dict[str, Any], type[Exception], list[str]]] = [
    # altitude and focal ranges: inverted, empty, non-positive
    ({"z_min": 30.0, "z_max": 2.0}, ValueError, ["z_min", "z_max"]),
    ({"z_min": 10.0, "z_max": 10.0}, ValueError, ["z_min", "z_max"]),
    ({"z_min": 0.0}, ValueError, ["z_min"]),
    ({"z_min": -1.0}, ValueError, ["z_min"]),
    ({"f_min": 12.0, "f_max": 4.0, "phi_min_deg": 40.0}, ValueError, ["f_min", "f_max"]),
    ({"f_min": 6.0, "f_max": 6.0}, ValueError, ["f_min", "f_max"]),
    ({"f_min": 0.0}, ValueError, ["f_min"]),
    ({"f_max": -3.0}, ValueError, ["f_max"]),
    # tilt: at or below the half vertical fov (30.96 deg), or >= 90
    ({"phi_min_deg": 30.0}, ValueError, ["phi_min_deg"]),
    ({"phi_min_deg": math.degrees(math.atan(0.6))}, ValueError, ["phi_min_deg"]),
    ({"phi_min_deg": 31.0}, ValueError, ["phi_min_deg"]),
    ({"phi_min_deg": 0.0}, ValueError, ["phi_min_deg"]),
    ({"phi_min_deg": -10.0}, ValueError, ["phi_min_deg"]),
    ({"phi_min_deg": 90.0}, ValueError, ["phi_min_deg"]),
    ({"phi_min_deg": 120.0}, ValueError, ["phi_min_deg"]),
    ({"phi_min_deg": math.nan}, ValueError, ["phi_min_deg"]),
    ({"f_min": 2.0, "f_max": 12.0}, ValueError, ["phi_min_deg"]),  # fov 50.2 deg > 35
    ({"sensor_height": 9.0}, ValueError, ["phi_min_deg"]),  # fov 48.4 deg > 35
    # sizes
    ({"width": 0.0}, ValueError, ["width"]),
    ({"width": -5.0}, ValueError, ["width"]),
    ({"width": math.inf}, ValueError, ["width"]),
    ({"width": math.nan}, ValueError, ["width"]),
    ({"height": 0.0}, ValueError, ["height"]),
    ({"sensor_width": 0.0}, ValueError, ["sensor_width"]),
    ({"sensor_height": -4.8}, ValueError, ["sensor_height"]),
    ({"map_shape": (0, 10)}, ValueError, ["map_shape"]),
    ({"map_shape": (10, -1)}, ValueError, ["map_shape"]),
    ({"map_shape": (10,)}, ValueError, ["map_shape"]),
    ({"map_shape": (10, 10, 10)}, ValueError, ["map_shape"]),
    ({"map_shape": (10.0, 10)}, TypeError, ["map_shape"]),
    ({"obs_size": 4}, ValueError, ["obs_size"]),
    ({"obs_pixel": 0.0}, ValueError, ["obs_pixel"]),
    ({"obs_sampling": "max"}, ValueError, ["obs_sampling", "nearest", "mean"]),
    # counts
    ({"n_drones": 0}, ValueError, ["n_drones"]),
    ({"n_drones": -2}, ValueError, ["n_drones"]),
    ({"n_drones": 1.5}, TypeError, ["n_drones"]),
    ({"n_drones": "3"}, TypeError, ["n_drones"]),
    ({"n_drones": True}, TypeError, ["n_drones"]),
    ({"n_drones": 2.0}, TypeError, ["n_drones"]),
    ({"lattice_size": 1}, ValueError, ["lattice_size"]),
    ({"lattice_size": 0}, ValueError, ["lattice_size"]),
    ({"lattice_size": 32.0}, TypeError, ["lattice_size"]),
    ({"max_cycles": 0}, ValueError, ["max_cycles"]),
    ({"max_cycles": 10.5}, TypeError, ["max_cycles"]),
    # penalty corners
    ({"k_corners": (64.0, 16.0, 256.0, 1024.0)}, ValueError, ["k_corners"]),
    ({"k_corners": (16.0, 64.0, 1024.0, 256.0)}, ValueError, ["k_corners"]),
    ({"k_corners": (16.0, 64.0, 256.0)}, ValueError, ["k_corners"]),
    ({"k_corners": (16.0, 64.0, 256.0, 1024.0, 2000.0)}, ValueError, ["k_corners"]),
    ({"k_corners": (-1.0, 64.0, 256.0, 1024.0)}, ValueError, ["k_corners"]),
    ({"k_corners": (16.0, 64.0, 256.0, math.nan)}, ValueError, ["k_corners"]),
    ({"k_corners": (50.0, 50.0, 50.0, 50.0)}, ValueError, ["k_corners"]),
    ({"k_corners": ("a", 64.0, 256.0, 1024.0)}, TypeError, ["k_corners"]),
    # choices
    ({"mode": "Static"}, ValueError, ["mode", "static", "dynamic"]),
    ({"reward": "team"}, ValueError, ["reward", "individual", "difference"]),
    ({"temporal_update": "eq21"}, ValueError, ["temporal_update", "paper", "resolution"]),
    # reward, mask and swarm options
    ({"reward_scale": 0.0}, ValueError, ["reward_scale"]),
    ({"reward_scale": "1"}, TypeError, ["reward_scale"]),
    ({"mask_floor": 1.0}, ValueError, ["mask_floor"]),
    ({"mask_floor": -0.1}, ValueError, ["mask_floor"]),
    ({"mask_recovery": 1.5}, ValueError, ["mask_recovery"]),
    ({"mask_recovery": -0.01}, ValueError, ["mask_recovery"]),
    ({"observe_others": "yes"}, TypeError, ["observe_others"]),
    ({"observe_others": 1}, TypeError, ["observe_others"]),
    ({"observe_camera": "no"}, TypeError, ["observe_camera"]),
    ({"observe_base": 1}, TypeError, ["observe_base"]),
    ({"min_separation": -1.0}, ValueError, ["min_separation"]),
    ({"min_separation": math.inf}, ValueError, ["min_separation"]),
    ({"width": "100"}, TypeError, ["width"]),
    ({"z_max": None}, TypeError, ["z_max"]),
]


@pytest.mark.parametrize(
    ("changes", "error", "words"),
    BAD_VALUES,
    ids=[", ".join(f"{k}={v!r}" for k, v in c.items()) for c, _, _ in BAD_VALUES],
)
def test_bad_values_name_the_field(
    changes: dict[str, Any], error: type[Exception], words: list[str]
) -> None:
    """Each bad value raises ValueError or TypeError whose message names the field."""
    with pytest.raises(error) as info:
        EnvConfig(**changes)
    for word in words:
        assert word in str(info.value)


@pytest.mark.parametrize(
    "changes",
    [{"map_shape": 5}, {"map_shape": None}, {"k_corners": None}, {"k_corners": 3.0}],
    ids=["map_shape=5", "map_shape=None", "k_corners=None", "k_corners=3.0"],
)
def test_non_sequence_tuple_fields_name_the_field(changes: dict[str, Any]) -> None:
    """A tuple field given a non-sequence is rejected with a message naming the field."""
    with pytest.raises((TypeError, ValueError), match=next(iter(changes))):
        EnvConfig(**changes)


def test_phi_message_states_the_limit() -> None:
    """The tilt error gives the half fov it was compared with."""
    with pytest.raises(ValueError, match=r"30\.96"):
        EnvConfig(phi_min_deg=30.0)


@pytest.mark.parametrize(
    "changes",
    [
        {"phi_min_deg": 33.0},  # above the half fov at f_min = 4 with a margin
        {"phi_min_deg": 89.9},
        {"f_min": 8.0, "phi_min_deg": 20.0},  # the fov that matters is at f_min
        {"k_corners": (0.0, 0.0, 256.0, 1024.0)},
        {"k_corners": (16.0, 64.0, 64.0, 1024.0)},
        {"k_corners": [16, 64, 256, 256]},
        {"map_shape": [40, 70], "width": 70.0, "height": 40.0},
        {"lattice_size": 2, "n_drones": 8, "max_cycles": 1, "obs_size": 8},
        {"mask_floor": 0.0, "mask_recovery": 0.0},
        {"mask_recovery": 1.0, "min_separation": 0.0},
        {"z_min": 0.5, "z_max": 0.6},
    ],
)
def test_good_values_are_accepted(changes: dict[str, Any]) -> None:
    """Values at the edge of the allowed ranges are accepted; lists become tuples."""
    config = EnvConfig(**changes)
    assert isinstance(config.map_shape, tuple)
    assert isinstance(config.k_corners, tuple)


def test_from_dict_rejects_unknown_options_listing_known_ones() -> None:
    """An unknown key is TypeError naming it and listing the known options."""
    with pytest.raises(TypeError) as info:
        EnvConfig.from_dict({"n_drones": 2, "num_drones": 3})
    message = str(info.value)
    assert "num_drones" in message
    for name in ("n_drones", "width", "k_corners", "temporal_update", "min_separation"):
        assert name in message


def test_from_dict_validates() -> None:
    """Known keys with bad values still fail validation."""
    with pytest.raises(ValueError, match="n_drones"):
        EnvConfig.from_dict({"n_drones": 0})
    assert EnvConfig.from_dict({}) == EnvConfig()


@pytest.mark.parametrize(
    "config",
    [
        EnvConfig(),
        EnvConfig(
            n_drones=4, mode="dynamic", max_cycles=321, width=120.0, height=80.0,
            map_shape=(40, 60), z_min=3.0, z_max=40.0, phi_min_deg=45.5, f_min=5.0,
            f_max=15.0, sensor_width=7.0, sensor_height=5.0, lattice_size=16,
            k_corners=(10.0, 20.0, 300.0, 900.0), reward_scale=2.5, reward="difference",
            temporal_update="paper", mask_floor=0.2, mask_recovery=0.05, obs_size=32,
            obs_pixel=1.5, obs_sampling="mean", observe_others=True, observe_base=True,
            observe_camera=True, min_separation=3.0, map_family=("roads", "rasters"),
            observe_zones=True, boundary=((0, 0), (120, 0), (60, 80)),
            no_fly=[[(50, 10), (70, 10), (60, 30)]], random_no_fly=2,
            battery={"bases": [(60, 50)], "endurance_steps": 300, "start_charge": (0.5, 1.0)},
            observe_battery=True,
        ),
        EnvConfig(reward="best", observe_best=True),
    ],
    ids=["defaults", "every-field-changed", "best-so-far"],
)  # fmt: skip
def test_json_round_trip(config: EnvConfig) -> None:
    """to_json -> from_json gives an equal config with tuples back as tuples."""
    text = config.to_json()
    data = json.loads(text)
    assert set(data) == {f.name for f in dataclasses.fields(EnvConfig)}
    assert isinstance(data["map_shape"], list)
    back = EnvConfig.from_json(text)
    assert back == config
    assert hash(back) == hash(config)
    assert isinstance(back.map_shape, tuple) and isinstance(back.k_corners, tuple)
    assert back.to_dict() == config.to_dict()
    assert EnvConfig.from_dict(config.to_dict()) == config


def test_every_field_changed_case_covers_every_field() -> None:
    """The round-trip cases above differ from the defaults in every field (observe_best,
    static mode only, in the best-so-far case)."""
    other = EnvConfig.from_json(
        json.dumps(
            {
                "n_drones": 4, "mode": "dynamic", "max_cycles": 321, "width": 120.0,
                "height": 80.0, "map_shape": [40, 60], "z_min": 3.0, "z_max": 40.0,
                "phi_min_deg": 45.5, "f_min": 5.0, "f_max": 15.0, "sensor_width": 7.0,
                "sensor_height": 5.0, "lattice_size": 16, "k_corners": [10, 20, 300, 900],
                "reward_scale": 2.5, "reward": "difference", "temporal_update": "paper",
                "mask_floor": 0.2, "mask_recovery": 0.05, "obs_size": 32, "obs_pixel": 1.5,
                "obs_sampling": "mean", "observe_others": True, "observe_base": True,
                "observe_camera": True, "min_separation": 3.0, "map_family": ["terrain"],
                "backend": "numpy", "observe_zones": True,
                "boundary": [[0, 0], [120, 0], [60, 80]],
                "no_fly": [[[50, 10], [70, 10], [60, 30]]], "random_no_fly": 2,
                "battery": {"bases": [[60, 50]]}, "observe_battery": True,
            }
        )
    )  # fmt: skip
    default = EnvConfig()
    best = EnvConfig(reward="best", observe_best=True)
    for field in dataclasses.fields(EnvConfig):
        changed = getattr(other, field.name) != getattr(default, field.name)
        if field.name == "observe_best":
            changed = best.observe_best != default.observe_best
        assert changed, field.name


def test_map_family_takes_a_name_or_a_list_of_names() -> None:
    assert EnvConfig().map_family == "blobs" and EnvConfig().map_families == ("blobs",)
    assert EnvConfig(map_family=["roads", "points"]).map_family == ("roads", "points")
    assert EnvConfig(map_family="terrain").map_families == ("terrain",)
    assert EnvConfig().to_dict()["map_family"] == "blobs"
    assert EnvConfig(map_family=("roads",)).to_dict()["map_family"] == ["roads"]
    with pytest.raises(ValueError, match=r"map_family: unknown family 'lines'.*roads"):
        EnvConfig(map_family="lines")
    with pytest.raises(ValueError, match=r"map_family: unknown family 'x'"):
        EnvConfig(map_family=("roads", "x"))
    with pytest.raises(ValueError, match="map_family must be a family name or a non-empty"):
        EnvConfig(map_family=())
    with pytest.raises(ValueError, match="map_family must be"):
        EnvConfig(map_family=3)


def test_config_is_frozen() -> None:
    """Assignment to a field raises FrozenInstanceError."""
    config = EnvConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.n_drones = 3  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.k_corners = (1.0, 2.0, 3.0, 4.0)  # type: ignore[misc]
    assert config.n_drones == 1


def test_replace_validates_and_rejects_unknown_names() -> None:
    """replace returns a validated copy; bad values and unknown names raise."""
    config = EnvConfig()
    assert config.replace(n_drones=3).n_drones == 3
    assert config.n_drones == 1
    with pytest.raises(ValueError, match="n_drones"):
        config.replace(n_drones=0)
    with pytest.raises(TypeError, match="drones"):
        config.replace(drones=3)


def test_best_channel_index_and_scale_by_hand() -> None:
    config = EnvConfig(observe_others=True, observe_camera=True, observe_best=True)
    assert config.n_channels == 7 and config.best_channel == 6
    assert config.constant_channels == (3, 4, 5, 6)
    assert EnvConfig().constant_channels == () and EnvConfig().best_channel is None
    # Defaults: k(A) A = A to a2 = 256 m^2, then (1024 - A) A / 768, largest at A = 512:
    # 512 x 512 / 768 = 341.33 m^2, on 1 m^2 cells.
    assert EnvConfig().best_scale == pytest.approx(512 * 512 / 768)
    # On 2 m x 2 m cells the same area is a quarter of the cells.
    assert EnvConfig(map_shape=(50, 50)).best_scale == pytest.approx(512 * 512 / 768 / 4)
    # a3 / 2 = 500 below a2 = 600: k(A) A is largest at a2 itself.
    assert EnvConfig(k_corners=(16.0, 64.0, 600.0, 1000.0)).best_scale == pytest.approx(600.0)
