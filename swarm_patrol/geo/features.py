"""Weighted shapes and their rasterisation onto the map grid (docs/sites.md).

A :class:`Feature` is a point, line, ring or polygon with a width and a relevance weight.
Its area is the geometry buffered by half its width (a point of radius r has width 2 r),
or the polygon itself when the width is 0. A feature covers a cell when its area contains
the cell's centre (``shapely.contains_xy``), the project's one cell rule, which the
footprint truth in the tests uses too.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from swarm_patrol.checks import check_choice
from swarm_patrol.core.coverage import cell_centres

#: How :func:`rasterise` combines the weights of the features that cover one cell.
COMBINE = ("sum", "max")

Bounds = tuple[float, float, float, float]


@dataclasses.dataclass(frozen=True)
class Feature:
    """One weighted shape.

    Attributes:
        geometry: A point, polyline, ring or polygon (or a multi-part one).
        width: Full width of the buffer around ``geometry`` (0: the polygon itself).
        weight: Relevance of the cells it covers.
    """

    geometry: BaseGeometry
    width: float
    weight: float

    @property
    def area(self) -> BaseGeometry:
        """The region the feature covers."""
        if self.width > 0:
            return self.geometry.buffer(self.width / 2.0)
        return self.geometry


def rasterise(
    features: list[Feature],
    shape: tuple[int, int],
    bounds: Bounds | None = None,
    combine: str = "sum",
) -> np.ndarray:
    """Per cell of a ``shape`` grid over ``bounds``, the weights of the features that cover it.

    Args:
        features: The shapes, in the coordinates of ``bounds``.
        shape: ``(rows, cols)``; row 0 is the low-y edge.
        bounds: ``(x_min, y_min, x_max, y_max)`` of the grid; None is ``(0, 0, cols, rows)``
            (cell units).
        combine: ``"sum"``: overlapping features add up; ``"max"``: a cell takes the largest
            weight of those that cover it.
    """
    check_choice("combine", combine, COMBINE)
    rows, cols = shape
    x0, y0, x1, y1 = bounds if bounds is not None else (0.0, 0.0, float(cols), float(rows))
    xs, ys = cell_centres(x1 - x0, y1 - y0, shape)
    xs, ys = xs + x0, ys + y0
    values = np.zeros(shape)
    for feature in features:
        area = feature.area
        window = _window(area.bounds, (x0, y0, x1, y1), shape)
        if window is None:
            continue
        r0, r1, c0, c1 = window
        shapely.prepare(area)
        x, y = np.meshgrid(xs[c0:c1], ys[r0:r1])
        inside = shapely.contains_xy(area, x, y)
        block = values[r0:r1, c0:c1]
        if combine == "sum":
            block += np.where(inside, feature.weight, 0.0)
        else:
            np.maximum(block, np.where(inside, feature.weight, 0.0), out=block)
    return values


def _window(
    box: tuple[float, float, float, float], bounds: Bounds, shape: tuple[int, int]
) -> tuple[int, int, int, int] | None:
    """Rows ``r0:r1`` and columns ``c0:c1`` whose centres may lie in ``box``, or None.

    One cell of margin on each side keeps every centre on the box's edge inside the window.
    """
    rows, cols = shape
    if not all(math.isfinite(v) for v in box):  # an empty geometry
        return None
    x0, y0, x1, y1 = bounds
    cw, ch = (x1 - x0) / cols, (y1 - y0) / rows
    c0 = max(0, math.floor((box[0] - x0) / cw) - 1)
    c1 = min(cols, math.ceil((box[2] - x0) / cw) + 1)
    r0 = max(0, math.floor((box[1] - y0) / ch) - 1)
    r1 = min(rows, math.ceil((box[3] - y0) / ch) + 1)
    if c0 >= c1 or r0 >= r1:
        return None
    return r0, r1, c0, c1
