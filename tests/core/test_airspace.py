"""The airspace (swarm_patrol.core.airspace): the inside test against shapely, polygons
refused with a reason, and the cells a boundary keeps."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import Point, Polygon

from swarm_patrol import EnvConfig
from swarm_patrol.core.airspace import airspace_of, check_polygon, random_zones

SQUARE = ((20.0, 20.0), (40.0, 20.0), (40.0, 40.0), (20.0, 40.0))
TRIANGLE = ((0.0, 0.0), (100.0, 0.0), (50.0, 100.0))


def test_a_zones_inside_is_refused_and_its_edge_allowed() -> None:
    space = airspace_of(100.0, 100.0, None, (SQUARE,))
    points = np.array([[30, 30], [20, 30], [40, 40], [19.9, 30], [30, 40.0 + 1e-12]])
    np.testing.assert_array_equal(space.allowed(points), [False, True, True, True, True])
    np.testing.assert_array_equal(space.refusal(points), [2, 0, 0, 0, 0])


def test_a_boundarys_outside_is_refused_and_its_edge_allowed() -> None:
    space = airspace_of(100.0, 100.0, TRIANGLE, (SQUARE,))
    points = np.array([[50, 50], [5, 90], [50, 0], [25, 50], [30, 30]])
    np.testing.assert_array_equal(space.refusal(points), [0, 1, 0, 0, 2])


def _polygons(draw) -> Polygon:
    coords = st.floats(0.0, 100.0, allow_nan=False)
    points = draw(st.lists(st.tuples(coords, coords), min_size=3, max_size=7, unique=True))
    hull = shapely.convex_hull(shapely.MultiPoint(points))
    if hull.geom_type != "Polygon" or hull.area < 1.0:
        return shapely.box(10, 10, 30, 30)
    star = draw(st.booleans())
    if star:  # a non-convex polygon: the hull's vertices pulled towards the centre in turn
        c = np.array(hull.centroid.coords[0])
        ring = np.array(hull.exterior.coords[:-1])
        ring[::2] = c + 0.4 * (ring[::2] - c)
        candidate = Polygon(ring)
        if candidate.is_valid and candidate.area > 1.0:
            return candidate
    return hull


@settings(max_examples=80, deadline=None)
@given(
    boundary=st.one_of(st.none(), st.composite(_polygons)()),
    zones=st.lists(st.composite(_polygons)(), max_size=3),
    seed=st.integers(0, 2**31),
)
def test_allowed_equals_shapelys_covers_and_contains(boundary, zones, seed) -> None:
    ring = None if boundary is None else check_polygon(boundary.exterior.coords, "boundary")
    space = airspace_of(
        100.0, 100.0, ring, tuple(check_polygon(z.exterior.coords, "z") for z in zones)
    )
    if space is None:
        return
    xy = np.random.default_rng(seed).uniform(-5, 105, (400, 2))
    edges = [p.exterior for p in ([boundary] if boundary is not None else []) + zones]
    clear = np.array([min(e.distance(Point(p)) for e in edges) > 1e-6 for p in xy])
    truth = np.array(
        [
            (boundary is None or boundary.covers(Point(p)))
            and not any(z.contains(Point(p)) for z in zones)
            for p in xy
        ]
    )
    np.testing.assert_array_equal(space.allowed(xy)[clear], truth[clear])


@pytest.mark.parametrize(
    ("vertices", "message"),
    [
        ([(0, 0), (1, 1)], "needs at least 3 vertices"),
        ([(0, 0), (10, 10), (10, 0), (0, 10)], "not a simple polygon.*Self-intersection"),
        ([(0, 0), (np.nan, 1), (2, 0)], "NaN or infinite"),
        ([(0, 0), (5, 5), (10, 10)], "not a simple polygon|zero area"),
        ("abc", "list of \\(x, y\\) vertices"),
    ],
)
def test_bad_polygons_are_refused_with_a_reason(vertices, message) -> None:
    with pytest.raises(ValueError, match=message):
        check_polygon(vertices, "no_fly[0]")


def test_a_closing_vertex_is_dropped_and_the_config_round_trips() -> None:
    assert check_polygon([*SQUARE, SQUARE[0]], "z") == SQUARE
    repeated = [SQUARE[0], SQUARE[0], SQUARE[1], SQUARE[2], SQUARE[2], SQUARE[3]]
    assert check_polygon(repeated, "z") == SQUARE  # no zero-length edge left
    config = EnvConfig(boundary=TRIANGLE, no_fly=[list(SQUARE)])
    assert config.no_fly == (SQUARE,) and config.boundary == TRIANGLE
    assert EnvConfig.from_json(config.to_json()) == config


def test_zones_that_leave_no_start_are_refused() -> None:
    everything = ((-1.0, -1.0), (101.0, -1.0), (101.0, 101.0), (-1.0, 101.0))
    with pytest.raises(ValueError, match="leave no start"):
        EnvConfig(no_fly=[everything])
    with pytest.raises(ValueError, match=r"no_fly\[1\] is not a simple polygon"):
        EnvConfig(no_fly=[SQUARE, [(0, 0), (10, 10), (10, 0), (0, 10)]])


def test_start_cells_are_the_allowed_lattice_positions() -> None:
    space = airspace_of(100.0, 100.0, None, (SQUARE,))
    cells = space.start_cells(100.0, 100.0, 11)  # positions every 10 m
    assert len(cells) == 121 - 1  # (30, 30) is the only lattice point strictly inside
    assert [3, 3] not in cells.tolist()


def test_the_boundary_keeps_the_cells_whose_centres_it_covers() -> None:
    space = airspace_of(100.0, 100.0, TRIANGLE, ())
    inside = space.inside_boundary(100.0, 100.0, (10, 10))
    triangle = Polygon(TRIANGLE)
    truth = [[triangle.covers(Point(10 * c + 5, 10 * r + 5)) for c in range(10)] for r in range(10)]
    np.testing.assert_array_equal(inside, truth)


def test_random_zones_are_valid_and_seeded() -> None:
    first = random_zones(100.0, 60.0, 5, np.random.default_rng(3))
    assert first == random_zones(100.0, 60.0, 5, np.random.default_rng(3))
    for zone in first:
        assert check_polygon(zone, "zone") == zone
        assert 6.0**2 - 1e-9 < Polygon(zone).area < 12.0**2 + 1e-9
