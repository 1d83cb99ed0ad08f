"""Validated, frozen configuration of the patrol world (docs/design.md sections 2-7 and 10).

One flat dataclass, :class:`EnvConfig`, holds every option of the environment: the
world and map, the drone's ranges and lattice, the camera, the penalty function k, the
temporal mask and the swarm options. Every field is checked in ``__post_init__`` with a
message that names the field, its value and what is allowed, and the whole config
round-trips through JSON so that every run records exactly what produced it.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from swarm_patrol.checks import check_choice

#: Margin, in degrees, by which ``phi_min_deg`` must exceed the half vertical field of view
#: at ``f_min``. Without it the far footprint corners run off towards the horizon.
TILT_MARGIN_DEG = 1.0

MODES = ("static", "dynamic")
REWARDS = ("individual", "difference", "best", "coverage")
TEMPORAL_UPDATES = ("resolution", "paper")
BACKENDS = ("numba", "numpy")
OBS_SAMPLINGS = ("nearest", "mean")
#: Observation channels a battery adds: the level and the home plane.
BATTERY_CHANNELS = 2


def _python_number(value: Any) -> Any:
    """numpy integers and floats as Python ``int`` and ``float``; anything else unchanged."""
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    return value


def _positive(name: str, value: float) -> None:
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        raise TypeError(f"{name} must be a number, got {type(value).__name__} {value!r}")
    if not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


def _finite(name: str, value: float) -> None:
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        raise TypeError(f"{name} must be a number, got {type(value).__name__} {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")


def _integer(name: str, value: int, minimum: int) -> None:
    if not isinstance(value, int) or isinstance(value, bool):
        raise TypeError(f"{name} must be an int, got {type(value).__name__} {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value!r}")


def _range(lo_name: str, lo: float, hi_name: str, hi: float) -> None:
    if not lo < hi:
        raise ValueError(
            f"{lo_name} must be < {hi_name} (a non-empty range), got {lo_name}={lo!r}, "
            f"{hi_name}={hi!r}"
        )


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """Every option of the swarm patrol environment, with the defaults of docs/design.md section 10.

    Lengths are in metres, the focal length and sensor size in millimetres (only their
    ratio matters), angles in degrees. Tuples are given as tuples or lists.
    """

    n_drones: int = 1
    """Number of drones N sharing one map (1 reproduces the paper)."""
    mode: str = "static"
    """"static": the map never changes; "dynamic": observed cells lose relevance (eq. 21)."""
    max_cycles: int | None = None
    """Steps per episode; None means 200 in static mode and 1000 in dynamic mode."""

    width: float = 100.0
    """W: extent of the area along x, metres."""
    height: float = 100.0
    """H: extent of the area along y, metres."""
    map_shape: tuple[int, int] = (100, 100)
    """(m, n): rows and columns of random relevance maps (a given map brings its own)."""
    map_family: str | tuple[str, ...] = "blobs"
    """The family of the random maps a reset draws (:data:`swarm_patrol.core.families.FAMILIES`,
    docs/maps.md), or a tuple of names of which each reset draws one, uniformly, from the
    episode's generator. A fixed or given map ignores it."""

    boundary: tuple[tuple[float, float], ...] | None = None
    """The operating area's boundary, a simple polygon of (x, y) vertices in metres
    (docs/sites.md): drones stay inside or on it, and every map's relevance outside it is
    0. None: the whole W x H rectangle."""
    no_fly: tuple[tuple[tuple[float, float], ...], ...] = ()
    """No-fly zones, each a simple polygon of (x, y) vertices in metres: a move whose new
    position is strictly inside one is blocked, as a move out of the area is, and no start
    lies inside one. Cameras still see into them."""
    random_no_fly: int = 0
    """How many more no-fly zones each episode draws from its generator, beside ``no_fly``:
    rotated rectangles with sides of 10-20% of the area's smaller side
    (:func:`swarm_patrol.episodes.draw_zones`), redrawn until a start remains. 0: none."""

    z_min: float = 2.0
    """Lowest altitude, metres (> 0)."""
    z_max: float = 30.0
    """Highest altitude, metres."""
    phi_min_deg: float = 35.0
    """Smallest camera tilt, degrees from the horizontal (90 is nadir)."""
    f_min: float = 4.0
    """Shortest focal length, mm."""
    f_max: float = 12.0
    """Longest focal length, mm."""
    sensor_width: float = 6.4
    """s_w, mm (the image's horizontal side, across the heading)."""
    sensor_height: float = 4.8
    """s_h, mm (the image's vertical side, along the heading)."""
    lattice_size: int = 32
    """K: values per state parameter; sets every action's step size and the initial states."""

    k_corners: tuple[float, float, float, float] = (16.0, 64.0, 256.0, 1024.0)
    """a0 <= a1 <= a2 <= a3 (m^2): the corners of the double-ramp penalty k (paper Fig. 3)."""
    reward_scale: float = 1.0
    """Reward = scale x (CTOR(s') - CTOR(s)); 1 is the paper's eq. 20."""
    reward: str = "individual"
    """"individual" (eq. 20), "difference" (credit only for cells no other drone sees) or,
    static mode only, "best": ``reward_scale x max(0, CTOR(s') - B)``, the improvement of
    the drone's best CTOR so far B (the start's at reset), so that an episode's rewards sum
    to ``reward_scale x (best CTOR along the run - CTOR at the start)``, the static
    suite's measure (a documented deviation from eq. 20; pair it with ``observe_best``,
    without which the reward depends on what the observation does not show), or, dynamic
    mode only, "coverage": ``reward_scale x`` each drone's share of the step's drop of the
    coverage score, ``S_t - S_{t+1}``: the drop of every observed cell split equally among
    the drones that observe it, the rest (the recovery of the unobserved cells) equally
    among all drones, so that the drones' rewards sum to ``reward_scale x (S_t - S_{t+1})``
    and a discounted return from S_0 is ``S_0 - (1 - gamma) / gamma x sum_{t>=1} gamma^t
    S_t``: a discounted form of the mean S the patrol suite measures (a documented
    deviation from eq. 20)."""

    temporal_update: str = "resolution"
    """"resolution" (default, weighted by k) or "paper" (eq. 21 as written)."""
    mask_floor: float = 0.1
    """Value an observed cell's temporal mask drops to (eq. 21's 0.1)."""
    mask_recovery: float = 0.02
    """delta: per-step recovery of unobserved cells towards 1."""

    obs_size: int = 64
    """Side of the square observation crop, pixels."""
    obs_pixel: float | None = None
    """Metres per observation pixel; None means one map cell (the smaller cell side)."""
    obs_sampling: str = "nearest"
    """How a pixel reads the maps of channel 0 and of ``observe_base``: "nearest" (the
    paper's: the value of the cell under its sample point) or "mean" (the mean over the
    window of :attr:`obs_window` cells centred there, cells beyond the edge reading 0,
    over the peak of that mean of R), so that a line or a point narrower than a pixel
    never falls between the samples."""
    observe_others: bool = False
    """Add a third observation channel with the other drones' footprints."""
    observe_base: bool = False
    """Add an observation channel after the others' footprints with the base map
    R / max(R): the relevance each cell recovers to (a documented deviation from the paper,
    whose network sees only M_t; in dynamic mode it shows how much relevance a depleted cell
    will regain, so that the deficit R - M_t is linear in the input)."""
    observe_camera: bool = False
    """Add three constant observation channels after the others: the drone's altitude,
    tilt and focal length as lattice fractions index / (K - 1) in [0, 1] (a documented
    deviation from the paper, whose network infers them from the footprint)."""
    observe_zones: bool = False
    """Add an observation channel after the base map with the airspace a drone may not
    enter: 1 at the cells whose centres lie outside the boundary or strictly inside a
    no-fly zone, else 0 (and 1 beyond the area's edge, where no drone flies either)."""
    observe_battery: bool = False
    """With ``battery``: add two observation channels after the camera's: the battery level
    (one value over the plane) and the home plane, each cell's distance to the nearest
    base over the area's diagonal (1 beyond the area's edge), whose downhill direction in
    the crop is the way home."""
    observe_best: bool = False
    """Static mode only: add one constant observation channel after the others with the
    drone's best CTOR so far this episode (start included) over ``max(R) x best_scale``
    (the most a footprint could score), clipped to [0, 1]: what ``reward="best"`` pays
    against (a documented deviation from the paper)."""
    min_separation: float = 0.0
    """Minimum 3-D distance between drones, metres; moves that would break it are blocked.
    0 disables the check."""
    battery: Battery | None = None  # noqa: F821 - imported in __post_init__
    """Batteries and charging bases (:class:`~swarm_patrol.core.battery.Battery`, or a
    mapping of its settings; docs/batteries.md): each step drains a drone's battery, a
    drone at a base at the lowest altitude charges and observes nothing, one whose battery
    runs out elsewhere is lost (see ``observe_battery``). None: drones fly forever."""
    backend: str = "numba"
    """"numba" (compiled kernels, :mod:`swarm_patrol.fast`) or "numpy" (the reference
    core). Both give the same masks, states and observations bit for bit and the same
    rewards to rounding; "numba" falls back to "numpy", with a warning, if numba is
    missing."""

    def __post_init__(self) -> None:
        # Normalise list-valued fields (JSON gives lists) so equality and hashing work, and
        # numpy scalars (parameter sweeps) to Python numbers so the JSON round trip holds.
        for name in ("map_shape", "k_corners"):
            value = getattr(self, name)
            if isinstance(value, (str, bytes)) or not isinstance(value, Sequence | np.ndarray):
                raise TypeError(
                    f"{name} must be a tuple or list, got {type(value).__name__} {value!r}"
                )
            object.__setattr__(self, name, tuple(_python_number(v) for v in value))
        self._normalise_airspace()
        from swarm_patrol.core.battery import Battery

        object.__setattr__(self, "battery", Battery.from_value(self.battery))
        if isinstance(self.map_family, Sequence | np.ndarray) and not isinstance(
            self.map_family, (str, bytes)
        ):
            object.__setattr__(self, "map_family", tuple(self.map_family))
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, (np.integer, np.floating)):
                object.__setattr__(self, field.name, _python_number(value))
        self._validate()

    def _normalise_airspace(self) -> None:
        """``boundary`` and ``no_fly`` as tuples of (x, y) floats, each a simple polygon."""
        from swarm_patrol.core.airspace import check_polygon

        if self.boundary is not None:
            object.__setattr__(self, "boundary", check_polygon(self.boundary, "boundary"))
        zones = self.no_fly
        if isinstance(zones, (str, bytes)) or not isinstance(zones, Sequence | np.ndarray):
            raise TypeError(f"no_fly must be a list of polygons, got {type(zones).__name__}")
        polygons = tuple(check_polygon(z, f"no_fly[{i}]") for i, z in enumerate(zones))
        object.__setattr__(self, "no_fly", polygons)

    def _validate_airspace(self) -> None:
        """At least one lattice position where a drone may start."""
        space = self.airspace
        if space is None:
            return
        k = self.lattice_size
        if len(space.start_cells(self.width, self.height, k)) == 0:
            raise ValueError(
                f"boundary and no_fly leave no start: none of the {k} x {k} lattice positions "
                "lies inside the boundary and outside every no-fly zone"
            )

    def _validate(self) -> None:
        _integer("n_drones", self.n_drones, 1)
        check_choice("mode", self.mode, MODES)
        if self.max_cycles is not None:
            _integer("max_cycles", self.max_cycles, 1)
        self._validate_area()
        self._validate_camera()
        self._validate_reward()
        self._validate_observation()
        _finite("min_separation", self.min_separation)
        if self.min_separation < 0:
            raise ValueError(f"min_separation must be >= 0 (0 = off), got {self.min_separation!r}")
        check_choice("backend", self.backend, BACKENDS)
        _integer("random_no_fly", self.random_no_fly, 0)
        self._validate_airspace()
        self._validate_bases()

    def _validate_area(self) -> None:
        """The area's sides, the map's grid and its family."""
        _positive("width", self.width)
        _positive("height", self.height)
        if len(self.map_shape) != 2:
            raise ValueError(f"map_shape must be (rows, cols), got {self.map_shape!r}")
        for i, side in enumerate(self.map_shape):
            _integer(f"map_shape[{i}]", side, 1)
        self._validate_map_family()

    def _validate_camera(self) -> None:
        """The altitude, focal and tilt ranges, the sensor, the lattice and K's corners."""
        for name in ("z_min", "z_max", "f_min", "f_max", "sensor_width", "sensor_height"):
            _positive(name, getattr(self, name))
        _range("z_min", self.z_min, "z_max", self.z_max)
        _range("f_min", self.f_min, "f_max", self.f_max)
        _finite("phi_min_deg", self.phi_min_deg)
        if not self.phi_min_deg < 90.0:
            raise ValueError(
                f"phi_min_deg must be < 90 (the tilt range is [phi_min, 90] degrees), "
                f"got {self.phi_min_deg!r}"
            )
        limit = self.half_vertical_fov_deg + TILT_MARGIN_DEG
        if not self.phi_min_deg > limit:
            raise ValueError(
                f"phi_min_deg={self.phi_min_deg!r} lets the image's far corners reach the "
                f"horizon: it must exceed the half vertical field of view at f_min "
                f"({self.half_vertical_fov_deg:.3f} deg for sensor_height="
                f"{self.sensor_height!r} mm, f_min={self.f_min!r} mm) by "
                f"{TILT_MARGIN_DEG} deg, i.e. be > {limit:.3f}"
            )
        _integer("lattice_size", self.lattice_size, 2)
        if len(self.k_corners) != 4:
            raise ValueError(f"k_corners must be 4 areas (a0, a1, a2, a3), got {self.k_corners!r}")
        for i, a in enumerate(self.k_corners):
            _finite(f"k_corners[{i}]", a)
            if a < 0:
                raise ValueError(f"k_corners[{i}] must be >= 0, got {a!r}")
        a0, a1, a2, a3 = self.k_corners
        if not (a0 <= a1 <= a2 <= a3) or not a0 < a3:
            raise ValueError(
                f"k_corners must satisfy a0 <= a1 <= a2 <= a3 with a0 < a3, got {self.k_corners!r}"
            )

    def _validate_reward(self) -> None:
        """The reward and the dynamic map's update (temporal mask)."""
        _positive("reward_scale", self.reward_scale)
        check_choice("reward", self.reward, REWARDS)
        check_choice("temporal_update", self.temporal_update, TEMPORAL_UPDATES)
        _finite("mask_floor", self.mask_floor)
        if not 0.0 <= self.mask_floor < 1.0:
            raise ValueError(f"mask_floor must be in [0, 1), got {self.mask_floor!r}")
        _finite("mask_recovery", self.mask_recovery)
        if not 0.0 <= self.mask_recovery <= 1.0:
            raise ValueError(f"mask_recovery must be in [0, 1], got {self.mask_recovery!r}")

    def _validate_bases(self) -> None:
        """Every charging base inside the area, where a drone may fly."""
        if self.battery is None:
            return
        bases = np.array(self.battery.bases)
        space = self.airspace
        for i, (x, y) in enumerate(self.battery.bases):
            if not (0.0 <= x <= self.width and 0.0 <= y <= self.height):
                raise ValueError(
                    f"battery.bases[{i}] = ({x!r}, {y!r}) lies outside the "
                    f"{self.width!r} x {self.height!r} m area"
                )
        allowed = np.ones(len(bases), bool) if space is None else space.allowed(bases)
        if not allowed.all():
            i = int(np.flatnonzero(~allowed)[0])
            raise ValueError(
                f"battery.bases[{i}] = {self.battery.bases[i]} lies outside the boundary or "
                "inside a no-fly zone, where no drone may fly"
            )

    def _validate_map_family(self) -> None:
        """``map_family``: a family name or a non-empty tuple of them."""
        if self.map_family == "blobs":
            return
        from swarm_patrol.core.families import FAMILIES

        names = (self.map_family,) if isinstance(self.map_family, str) else self.map_family
        if not isinstance(names, tuple) or not names:
            raise ValueError(
                f"map_family must be a family name or a non-empty list of them "
                f"({', '.join(FAMILIES)}), got {self.map_family!r}"
            )
        for name in names:
            if name not in FAMILIES:
                raise ValueError(
                    f"map_family: unknown family {name!r}; known families: {', '.join(FAMILIES)}"
                )

    def _validate_observation(self) -> None:
        """The observation options, and the reward options that need static or dynamic."""
        _integer("obs_size", self.obs_size, 8)
        if self.obs_pixel is not None:
            _positive("obs_pixel", self.obs_pixel)
        check_choice("obs_sampling", self.obs_sampling, OBS_SAMPLINGS)
        for name in (
            "observe_others",
            "observe_camera",
            "observe_base",
            "observe_zones",
            "observe_battery",
            "observe_best",
        ):
            if not isinstance(getattr(self, name), bool):
                raise TypeError(f"{name} must be a bool, got {getattr(self, name)!r}")
        for name, on in (
            ("reward='best'", self.reward == "best"),
            ("observe_best", self.observe_best),
        ):
            if on and self.mode != "static":
                raise ValueError(
                    f"{name} needs mode='static' (the best CTOR so far is of a fixed map), "
                    f"got mode={self.mode!r}"
                )
        if self.observe_battery and self.battery is None:
            raise ValueError("observe_battery needs a battery (EnvConfig.battery), got None")
        if self.reward == "coverage" and self.mode != "dynamic":
            raise ValueError(
                "reward='coverage' needs mode='dynamic' (it shares out the drop of the "
                f"coverage score, which only a dynamic map has), got mode={self.mode!r}"
            )

    # Derived quantities ----------------------------------------------------------------

    @property
    def airspace(self) -> Any:
        """The :class:`~swarm_patrol.core.airspace.Airspace` of ``boundary`` and ``no_fly``, or
        None without either (built once per distinct area and polygons)."""
        from swarm_patrol.core.airspace import airspace_of

        return airspace_of(self.width, self.height, self.boundary, self.no_fly)

    @property
    def half_vertical_fov_deg(self) -> float:
        """Half the vertical field of view at ``f_min``, degrees."""
        return math.degrees(math.atan(self.sensor_height / (2.0 * self.f_min)))

    @property
    def phi_min(self) -> float:
        """Smallest tilt, radians."""
        return math.radians(self.phi_min_deg)

    @property
    def episode_length(self) -> int:
        """``max_cycles`` with the mode's default filled in."""
        if self.max_cycles is not None:
            return self.max_cycles
        return 200 if self.mode == "static" else 1000

    @property
    def n_channels(self) -> int:
        """Observation channels: map, own footprint, optionally the others' footprints, the
        base map, the camera's altitude, tilt and focal length, and the best CTOR so far."""
        extra = int(self.observe_base) + int(self.observe_zones) + 3 * int(self.observe_camera)
        battery = BATTERY_CHANNELS if self.observe_battery else 0
        return 2 + int(self.observe_others) + extra + battery + int(self.observe_best)

    @property
    def base_channel(self) -> int | None:
        """Index of the base-map channel (``observe_base``), else None."""
        return 2 + int(self.observe_others) if self.observe_base else None

    @property
    def zones_channel(self) -> int | None:
        """Index of the forbidden-airspace channel (``observe_zones``), else None."""
        return 2 + int(self.observe_others) + int(self.observe_base) if self.observe_zones else None

    @property
    def camera_channel(self) -> int | None:
        """Index of the first camera channel (``observe_camera``), else None."""
        if not self.observe_camera:
            return None
        return 2 + int(self.observe_others) + int(self.observe_base) + int(self.observe_zones)

    @property
    def battery_channel(self) -> int | None:
        """Index of the battery-level channel (``observe_battery``; the home plane follows
        it), else None."""
        if not self.observe_battery:
            return None
        camera = 3 * int(self.observe_camera)
        return (
            2 + int(self.observe_others) + int(self.observe_base) + int(self.observe_zones) + camera
        )

    @property
    def best_channel(self) -> int | None:
        """Index of the best-CTOR-so-far channel (``observe_best``, the last), else None."""
        return self.n_channels - 1 if self.observe_best else None

    @property
    def best_scale(self) -> float:
        """max over footprint areas A of k(A) x A, in map cells: ``observe_best`` divides the
        best CTOR by ``max(R)`` times this, the most a footprint could score if every cell
        it sees had the map's largest relevance (up to the cells its edges cut)."""
        _, _, a2, a3 = self.k_corners
        # k(A) A is A up to a2 and (a3 - A) A / (a3 - a2) after, largest at A = a3 / 2.
        peak = a3 / 2.0
        best = a2 if not a2 < peak < a3 else (a3 - peak) * peak / (a3 - a2)
        rows, cols = self.map_shape
        return best / (self.width * self.height / (rows * cols))

    @property
    def constant_channels(self) -> tuple[int, ...]:
        """The channels that are one value over the plane: camera, battery and best-so-far."""
        camera = self.camera_channel
        out = () if camera is None else (camera, camera + 1, camera + 2)
        if self.battery_channel is not None:
            out += (self.battery_channel,)
        return out + (() if self.best_channel is None else (self.best_channel,))

    @property
    def binary_channels(self) -> tuple[int, ...]:
        """The footprint channels (own, others'): every value 0 or 1."""
        return (1, 2) if self.observe_others else (1,)

    @property
    def map_families(self) -> tuple[str, ...]:
        """``map_family`` as a tuple of names."""
        return (self.map_family,) if isinstance(self.map_family, str) else self.map_family

    @property
    def pixel_size(self) -> float:
        """Metres per observation pixel."""
        if self.obs_pixel is not None:
            return self.obs_pixel
        rows, cols = self.map_shape
        return min(self.width / cols, self.height / rows)

    @property
    def obs_window(self) -> tuple[int, int]:
        """Rows and columns of cells a pixel averages with ``obs_sampling="mean"``, (1, 1)
        with "nearest": ``2 h + 1`` with ``h = floor(1/2 + p / (sqrt(2) c))`` for pixels of
        ``p`` metres and cells of ``c`` along the axis. Every point lies within
        ``p / sqrt(2)`` of a pixel's sample along each axis, at any heading, so each cell is
        in some pixel's window: no cell, however small, falls between pixels."""
        if self.obs_sampling == "nearest":
            return 1, 1
        rows, cols = self.map_shape
        reach = self.pixel_size / math.sqrt(2.0)
        return tuple(  # type: ignore[return-value]
            2 * math.floor(0.5 + reach / cell) + 1
            for cell in (self.height / rows, self.width / cols)
        )

    # Construction and serialisation ------------------------------------------------------

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> EnvConfig:
        """Build from a mapping, rejecting unknown keys with the list of known ones."""
        unknown = sorted(set(data) - set(cls.field_names()))
        if unknown:
            raise TypeError(
                f"unknown option(s) {unknown} for EnvConfig; known options: "
                f"{', '.join(cls.field_names())}"
            )
        return cls(**data)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-compatible dict (tuples become lists)."""
        out = dataclasses.asdict(self)
        out["map_shape"] = list(self.map_shape)
        out["k_corners"] = list(self.k_corners)
        if isinstance(self.map_family, tuple):
            out["map_family"] = list(self.map_family)
        if self.boundary is not None:
            out["boundary"] = [list(v) for v in self.boundary]
        out["no_fly"] = [[list(v) for v in zone] for zone in self.no_fly]
        out["battery"] = None if self.battery is None else self.battery.to_dict()
        return out

    def to_json(self, **kwargs: Any) -> str:
        return json.dumps(self.to_dict(), **kwargs)

    @classmethod
    def from_json(cls, text: str) -> EnvConfig:
        return cls.from_dict(json.loads(text))

    def replace(self, **changes: Any) -> EnvConfig:
        """A validated copy with some fields changed."""
        unknown = sorted(set(changes) - set(self.field_names()))
        if unknown:
            raise TypeError(f"unknown option(s) {unknown} for EnvConfig")
        return dataclasses.replace(self, **changes)
