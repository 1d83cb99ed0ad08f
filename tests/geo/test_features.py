"""Rasterisation of weighted shapes (swarm_patrol.geo.features) against hand-counted cells
and against shapely's point-in-area test run cell by cell."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point, Polygon, box

from swarm_patrol.geo import Feature, rasterise


def _cell_by_cell(features: list[Feature], shape, bounds, combine: str) -> np.ndarray:
    """The truth: every cell centre tested against every feature's area, one Point at a time."""
    rows, cols = shape
    x0, y0, x1, y1 = bounds
    out = np.zeros(shape)
    for r in range(rows):
        for c in range(cols):
            centre = Point(x0 + (c + 0.5) * (x1 - x0) / cols, y0 + (r + 0.5) * (y1 - y0) / rows)
            weights = [f.weight for f in features if f.area.contains(centre)]
            if weights:
                out[r, c] = sum(weights) if combine == "sum" else max(weights)
    return out


def test_hand_counted_cells_of_a_polygon_a_line_and_a_point() -> None:
    # 1 m cells over 20 x 10 m: centres at x = c + 0.5, y = r + 0.5.
    square = Feature(box(2.2, 3.2, 5.8, 6.8), 0.0, 1.0)  # centres x 2.5-5.5, y 3.5-6.5
    road = Feature(LineString([(0, 5), (20, 5)]), 2.0, 0.5)  # y in [4, 6]: rows 4 and 5
    post = Feature(Point(10.5, 2.5), 3.2, 2.0)  # radius 1.6: the centre and its 8 neighbours
    layers = np.zeros((3, 10, 20))
    layers[0, 3:7, 2:6] = 1.0
    layers[1, 4:6, :] = 0.5
    layers[2, 1:4, 9:12] = 2.0
    bounds = (0.0, 0.0, 20.0, 10.0)
    values = rasterise([square, road, post], (10, 20), bounds)
    np.testing.assert_array_equal(values, layers.sum(axis=0))
    peak = rasterise([square, road, post], (10, 20), bounds, combine="max")
    np.testing.assert_array_equal(peak, layers.max(axis=0))


def test_bounds_offset_and_rectangular_cells() -> None:
    # 3 m x 2 m cells over x 100-130, y 200-210: centres x = 101.5 + 3c, y = 201 + 2r.
    square = Feature(box(103.5, 202.5, 110.0, 207.5), 0.0, 1.0)  # columns 1, 2; rows 1, 2, 3
    values = rasterise([square], (5, 10), (100.0, 200.0, 130.0, 210.0))
    expected = np.zeros((5, 10))
    expected[1:4, 1:3] = 1.0
    np.testing.assert_array_equal(values, expected)


def test_an_outline_covers_its_ring_and_not_its_inside() -> None:
    ring = box(2.0, 2.0, 18.0, 18.0).exterior
    values = rasterise([Feature(ring, 2.0, 1.0)], (20, 20))
    assert values[10, 10] == 0.0 and values[2, 10] == 1.0 and values[10, 17] == 1.0
    assert values[0, 10] == 0.0 and values[4, 10] == 0.0


def test_features_outside_the_grid_and_empty_ones_add_nothing() -> None:
    far = Feature(Point(500.0, 500.0), 4.0, 1.0)
    empty = Feature(Polygon(), 0.0, 1.0)
    assert not rasterise([far, empty], (8, 8)).any()


def test_unknown_combine_is_refused() -> None:
    with pytest.raises(ValueError, match="combine must be one of"):
        rasterise([], (2, 2), combine="mean")


def _shapes(draw) -> Feature:
    kind = draw(st.sampled_from(["point", "line", "polygon", "ring"]))
    coord = st.floats(-5.0, 45.0, allow_nan=False)
    points = draw(st.lists(st.tuples(coord, coord), min_size=3, max_size=6))
    weight = draw(st.floats(0.0, 2.0))
    width = draw(st.floats(0.5, 8.0))
    if kind == "point":
        return Feature(Point(points[0]), width, weight)
    if kind == "line":
        return Feature(LineString(points), width, weight)
    polygon = shapely.convex_hull(shapely.MultiPoint(points))
    if kind == "ring" and polygon.geom_type == "Polygon":
        return Feature(polygon.exterior, width, weight)
    return Feature(polygon, 0.0, weight)


@settings(max_examples=60, deadline=None)
@given(
    features=st.lists(st.composite(_shapes)(), min_size=1, max_size=4),
    rows=st.integers(1, 17),
    cols=st.integers(1, 23),
    combine=st.sampled_from(["sum", "max"]),
)
def test_every_cell_equals_shapelys_centre_test(features, rows, cols, combine) -> None:
    bounds = (-2.0, 1.0, 41.0, 33.0)
    values = rasterise(features, (rows, cols), bounds, combine)
    np.testing.assert_allclose(values, _cell_by_cell(features, (rows, cols), bounds, combine))
