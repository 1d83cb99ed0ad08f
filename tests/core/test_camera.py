"""Camera footprint (eq. 15-17, docs/design.md section 4) against hand geometry and shapely."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm_patrol.config import EnvConfig
from swarm_patrol.core.camera import footprint, polygon_area

SW, SH = 6.4, 4.8  # the reference sensor, mm
CONFIG = EnvConfig()


def random_states(rng: np.random.Generator, n: int, config: EnvConfig = CONFIG) -> np.ndarray:
    """Uniform in-range states (x, y, z, psi, phi, f), not on the lattice."""
    return np.column_stack(
        [
            rng.uniform(0, config.width, n),
            rng.uniform(0, config.height, n),
            rng.uniform(config.z_min, config.z_max, n),
            rng.uniform(0, 2 * math.pi, n),
            rng.uniform(config.phi_min, math.pi / 2, n),
            rng.uniform(config.f_min, config.f_max, n),
        ]
    )


def to_heading_frame(corners: np.ndarray, x: float, y: float, psi: float) -> np.ndarray:
    """Corners as (ahead, left) coordinates relative to the drone."""
    d = corners - [x, y]
    h = np.array([math.cos(psi), math.sin(psi)])
    left = np.array([-math.sin(psi), math.cos(psi)])
    return np.column_stack([d @ h, d @ left])


def same_point_set(a: np.ndarray, b: np.ndarray, atol: float = 1e-9) -> bool:
    a = a[np.lexsort(np.round(a, 6).T[::-1])]
    b = b[np.lexsort(np.round(b, 6).T[::-1])]
    return np.allclose(a, b, atol=atol)


@pytest.mark.parametrize("psi", [0.0, math.pi / 2, math.pi, 3 * math.pi / 2, 0.3, 2.0, 5.5])
def test_nadir_footprint_is_centred_rectangle(psi: float) -> None:
    """At nadir T is the s_w z/f (across) by s_h z/f (along heading) rectangle under the drone."""
    x, y, z, f = 37.0, 61.0, 12.0, 6.0
    corners = footprint(np.array([x, y, z, psi, math.pi / 2, f]), SW, SH)
    along, across = SH * z / f, SW * z / f  # 9.6 m along the heading, 12.8 m across
    local = to_heading_frame(corners, x, y, psi)
    expected = np.array([[s * along / 2, t * across / 2] for s in (-1, 1) for t in (-1, 1)])
    assert same_point_set(local, expected)
    assert np.allclose(corners.mean(axis=0), [x, y])
    assert polygon_area(corners) == pytest.approx(along * across)


def test_nadir_footprint_at_psi_zero_has_sensor_height_along_x() -> None:
    """psi = 0: the s_h side lies along x, the s_w side along y (literal corner values)."""
    corners = footprint(np.array([50.0, 40.0, 10.0, 0.0, math.pi / 2, 8.0]), SW, SH)
    # s_h z/f = 6 m along x, s_w z/f = 8 m along y.
    expected = np.array([[47.0, 36.0], [53.0, 36.0], [53.0, 44.0], [47.0, 44.0]])
    assert same_point_set(corners, expected)


def test_tilted_footprint_looks_forward_at_psi_zero() -> None:
    """psi = 0, phi < pi/2: the footprint centroid lies at larger x than the drone."""
    for phi in np.linspace(CONFIG.phi_min, math.pi / 2 - 0.01, 7):
        corners = footprint(np.array([50.0, 50.0, 10.0, 0.0, phi, 6.0]), SW, SH)
        centroid = shapely.Polygon(corners).centroid
        assert centroid.x > 50.0
        assert centroid.y == pytest.approx(50.0)


def test_tilted_footprint_by_hand() -> None:
    """z=10, f=4, phi=45 deg, psi=0: near edge 2.5 m ahead, 10 sqrt(2) wide; far edge 40 m
    ahead, 40 sqrt(2) wide.

    Half vertical fov a = atan(2.4/4), tan a = 0.6. The far edge ray is phi - a below the
    horizon, tan(45 deg - a) = (1 - 0.6)/(1 + 0.6) = 1/4, so it lands z / (1/4) = 40 m
    ahead; the near ray, tan(45 deg + a) = 4, lands 2.5 m ahead. The camera's x axis stays
    horizontal, so a corner ray has the edge's ground scale: half width = slant distance x
    (s_w/2) / sqrt(f^2 + (s_h/2)^2) = sqrt(40^2 + 10^2) x 3.2 / sqrt(21.76) = 20 sqrt(2) at
    the far edge and sqrt(2.5^2 + 10^2) x 3.2 / sqrt(21.76) = 5 sqrt(2) at the near edge.
    """
    x, y = 20.0, 30.0
    corners = footprint(np.array([x, y, 10.0, 0.0, math.pi / 4, 4.0]), SW, SH)
    r2 = math.sqrt(2.0)
    expected = np.array(
        [
            [x + 2.5, y - 5 * r2],
            [x + 40.0, y - 20 * r2],
            [x + 40.0, y + 20 * r2],
            [x + 2.5, y + 5 * r2],
        ]
    )
    assert same_point_set(corners, expected, atol=1e-9)
    assert shapely.is_ccw(shapely.LinearRing(corners))
    # Trapezoid area: (near + far width) / 2 x depth.
    assert polygon_area(corners) == pytest.approx((10 * r2 + 40 * r2) / 2 * 37.5)


@pytest.mark.parametrize("psi", [0.0, 0.7, math.pi / 2, 2.5, math.pi, 4.0, 5.9])
@pytest.mark.parametrize("phi_deg", [36.0, 50.0, 70.0, 89.0])
def test_tilted_footprint_is_isosceles_trapezoid_ahead(psi: float, phi_deg: float) -> None:
    """Tilted T: near and far edges perpendicular to the heading, symmetric about it, the
    far edge ahead and wider than the near one; a rotation of the psi = 0 footprint."""
    x, y, z, f = 40.0, 55.0, 15.0, 7.0
    phi = math.radians(phi_deg)
    corners = footprint(np.array([x, y, z, psi, phi, f]), SW, SH)
    local = to_heading_frame(corners, x, y, psi)
    ahead = np.sort(np.unique(np.round(local[:, 0], 9)))
    assert len(ahead) == 2, local
    near_u, far_u = ahead
    near = local[np.isclose(local[:, 0], near_u)]
    far = local[np.isclose(local[:, 0], far_u)]
    assert len(near) == len(far) == 2
    assert near[:, 1].sum() == pytest.approx(0.0, abs=1e-9)  # symmetric about the heading
    assert far[:, 1].sum() == pytest.approx(0.0, abs=1e-9)
    assert np.ptp(far[:, 1]) > np.ptp(near[:, 1])
    assert far_u > 0
    centroid = np.array(shapely.Polygon(corners).centroid.coords)
    assert to_heading_frame(centroid, x, y, psi)[0, 0] > 0
    # Far and near distances from the ray angles phi -/+ half vertical fov.
    half = math.atan(SH / 2 / f)
    assert far_u == pytest.approx(z / math.tan(phi - half))
    assert near_u == pytest.approx(z / math.tan(phi + half))
    # The same shape as the psi = 0 footprint, rotated about the drone.
    base = to_heading_frame(footprint(np.array([x, y, z, 0.0, phi, f]), SW, SH), x, y, 0.0)
    assert same_point_set(local, base, atol=1e-8)


def test_corners_are_counter_clockwise_and_simple_on_random_states() -> None:
    """Every in-range state gives a valid, counter-clockwise quadrilateral."""
    rng = np.random.default_rng(1)
    corners = footprint(random_states(rng, 3000), SW, SH)
    assert np.isfinite(corners).all()
    rings = shapely.linearrings(corners)
    assert shapely.is_ccw(rings).all()
    assert shapely.is_valid(shapely.polygons(rings)).all()


def test_area_agrees_with_shapely_on_random_states() -> None:
    """polygon_area equals shapely's area on thousands of random in-range states."""
    rng = np.random.default_rng(2)
    corners = footprint(random_states(rng, 5000), SW, SH)
    expected = shapely.area(shapely.polygons(corners))
    np.testing.assert_allclose(polygon_area(corners), expected, rtol=1e-10)


def test_polygon_area_by_hand() -> None:
    """Shoelace on literal polygons, in either orientation, is the positive area."""
    square = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 3.0], [0.0, 3.0]])
    assert polygon_area(square) == pytest.approx(6.0)
    assert polygon_area(square[::-1]) == pytest.approx(6.0)
    triangle = np.array([[1.0, 1.0], [5.0, 1.0], [1.0, 4.0]])
    assert polygon_area(triangle) == pytest.approx(6.0)


def test_vectorised_over_leading_axes_equals_loop() -> None:
    """footprint and polygon_area on a (3, 5, 6) array equal the per-state results."""
    rng = np.random.default_rng(3)
    states = random_states(rng, 15).reshape(3, 5, 6)
    corners = footprint(states, SW, SH)
    areas = polygon_area(corners)
    assert corners.shape == (3, 5, 4, 2)
    assert areas.shape == (3, 5)
    for i in range(3):
        for j in range(5):
            single = footprint(states[i, j], SW, SH)
            assert single.shape == (4, 2)
            np.testing.assert_allclose(corners[i, j], single, rtol=0, atol=1e-12)
            assert areas[i, j] == pytest.approx(float(polygon_area(single)), rel=1e-12)


@settings(max_examples=60, deadline=None)
@given(
    x=st.floats(0, 100),
    y=st.floats(0, 100),
    z=st.floats(2, 30),
    psi=st.floats(0, 2 * math.pi, exclude_max=True),
    phi=st.floats(CONFIG.phi_min, math.pi / 2),
    f=st.floats(4, 12),
    dx=st.floats(-50, 50),
    dy=st.floats(-50, 50),
)
def test_footprint_translates_with_drone_and_scales_with_altitude(
    x: float, y: float, z: float, psi: float, phi: float, f: float, dx: float, dy: float
) -> None:
    """Moving the drone moves T by the same vector; doubling z doubles T about the drone."""
    base = footprint(np.array([x, y, z, psi, phi, f]), SW, SH)
    moved = footprint(np.array([x + dx, y + dy, z, psi, phi, f]), SW, SH)
    np.testing.assert_allclose(moved, base + np.array([dx, dy]), atol=1e-9)
    doubled = footprint(np.array([x, y, 2 * z, psi, phi, f]), SW, SH)
    np.testing.assert_allclose(doubled - [x, y], 2 * (base - [x, y]), atol=1e-8)


@settings(max_examples=60, deadline=None)
@given(
    f_min=st.floats(2.0, 20.0),
    sensor_height=st.floats(2.0, 10.0),
    sensor_width=st.floats(2.0, 10.0),
    extra_deg=st.floats(1.01, 20.0),
)
def test_every_valid_config_has_finite_footprints_at_its_extremes(
    f_min: float, sensor_height: float, sensor_width: float, extra_deg: float
) -> None:
    """A config accepted with phi_min just above half fov + margin gives a finite,
    counter-clockwise footprint with its far edge ahead at the most grazing state."""
    half = math.degrees(math.atan(sensor_height / (2 * f_min)))
    phi_min_deg = half + extra_deg
    if phi_min_deg >= 90.0:
        return
    config = EnvConfig(
        f_min=f_min, f_max=f_min + 5.0, sensor_height=sensor_height,
        sensor_width=sensor_width, phi_min_deg=phi_min_deg,
    )  # fmt: skip
    state = np.array([10.0, 20.0, config.z_max, 0.0, config.phi_min, config.f_min])
    corners = footprint(state, sensor_width, sensor_height)
    assert np.isfinite(corners).all()
    assert shapely.is_ccw(shapely.LinearRing(corners))
    assert corners[:, 0].max() > 10.0
    assert polygon_area(corners) > 0
