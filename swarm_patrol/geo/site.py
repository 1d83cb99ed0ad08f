"""A site: a relevance map with its extent in metres, from geometry or a GeoTIFF (docs/sites.md).

:func:`load_site` reads a GeoJSON FeatureCollection (a mapping or a ``.geojson`` /
``.json`` file) or a georeferenced GeoTIFF (the ``geo`` extra). The area is the
collection's ``bbox`` if it has one, else the boundary's bounds, else the bounds of its
features' areas; for a GeoTIFF,
the raster's own extent. ``relevance_map=`` of the env takes any of them and sets the env's
``width``, ``height`` and ``map_shape`` from the site, and its ``boundary`` and ``no_fly``
where the site has them (features with ``"role": "boundary"`` or ``"no_fly"``).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from swarm_patrol.core.airspace import airspace_of, check_polygon
from swarm_patrol.core.maps import normalise_relevance
from swarm_patrol.geo import geojson
from swarm_patrol.geo.features import rasterise

#: Files :func:`load_site` reads as GeoJSON.
GEOJSON_SUFFIXES = (".geojson", ".json")
GEOTIFF_SUFFIXES = (".tif", ".tiff")

#: Cell side of a GeoJSON site's grid by default, metres: the default env's 100 m on 100 cells.
DEFAULT_CELL_SIZE = 1.0

#: Most cells a site's grid may have; a larger site needs a larger ``cell_size``.
MAX_CELLS = 4_000_000

#: TIFF tags that only a georeferenced TIFF carries (ModelPixelScale, ModelTiepoint,
#: ModelTransformation).
GEOTIFF_TAGS = (33550, 33922, 34264)


@dataclasses.dataclass(frozen=True)
class Site:
    """A relevance map over a rectangle of known size.

    Attributes:
        relevance: The normalised map, (rows, cols), row 0 at the low-y edge.
        width: W, the extent along x, metres.
        height: H, the extent along y, metres.
        origin: The area's (x, y) low corner in the source's metric frame; env
            coordinates are the source's minus it.
        crs: The source's frame (a CRS name or a PROJ string), if known.
        boundary: The operating area's boundary in env coordinates, if the source has one.
        no_fly: The no-fly zones in env coordinates.
    """

    relevance: np.ndarray
    width: float
    height: float
    origin: tuple[float, float] = (0.0, 0.0)
    crs: str | None = None
    boundary: tuple[tuple[float, float], ...] | None = None
    no_fly: tuple[tuple[tuple[float, float], ...], ...] = ()


def is_site_source(source: object) -> bool:
    """Whether ``source`` is a site rather than a plain raster: a :class:`Site`, a GeoJSON
    mapping or file, or a TIFF that carries georeferencing tags."""
    if isinstance(source, Site):
        return True
    if isinstance(source, Mapping):
        return True
    if not isinstance(source, (str, os.PathLike)):
        return False
    suffix = Path(source).suffix.lower()
    if suffix in GEOJSON_SUFFIXES:
        return True
    return suffix in GEOTIFF_SUFFIXES and _georeferenced(Path(source))


def _georeferenced(path: Path) -> bool:
    """Whether the TIFF at ``path`` holds georeferencing tags (read with PIL, no extra)."""
    from PIL import Image

    try:
        with Image.open(path) as image:
            tags = getattr(image, "tag_v2", {})
            return any(tag in tags for tag in GEOTIFF_TAGS)
    except (OSError, ValueError):
        return False  # not readable as a TIFF: the raster loader says why


def load_site(source: Any, cell_size: float | None = None) -> Site:
    """The site of a GeoJSON FeatureCollection or a GeoTIFF (see the module docstring).

    Args:
        source: A :class:`Site` (returned as is), a GeoJSON mapping, or a path.
        cell_size: GeoJSON only: the grid's cell side in metres (default
            :data:`DEFAULT_CELL_SIZE`); each axis gets ``round(extent / cell_size)`` cells, at
            least one, so the cells' sides are the extent over their count.

    Raises:
        ValueError: a malformed source (the message names the problem and the feature).
    """
    if isinstance(source, Site):
        return source
    if not isinstance(source, Mapping):
        suffix = Path(source).suffix.lower()
        if suffix in GEOTIFF_SUFFIXES:
            if cell_size is not None:
                raise ValueError("a GeoTIFF brings its own cells: cell_size applies to GeoJSON")
            from swarm_patrol.geo.geotiff import read_geotiff

            return read_geotiff(Path(source))
        if suffix not in GEOJSON_SUFFIXES:
            raise ValueError(
                f"cannot read site {str(source)!r}: use GeoJSON ({', '.join(GEOJSON_SUFFIXES)}) "
                f"or a GeoTIFF ({', '.join(GEOTIFF_SUFFIXES)})"
            )
    data, name = geojson.read_geojson(source)
    return geojson_site(data, name, DEFAULT_CELL_SIZE if cell_size is None else cell_size)


def geojson_site(data: Any, name: str, cell_size: float) -> Site:
    """The site of a parsed FeatureCollection on cells of ``cell_size`` metres."""
    if not (isinstance(cell_size, (int, float)) and np.isfinite(cell_size) and cell_size > 0):
        raise ValueError(f"cell_size must be a finite number of metres > 0, got {cell_size!r}")
    parsed = geojson.read_collection(data, name)
    if geojson.is_lonlat(parsed.crs, parsed.bbox or geojson.geometry_bounds(parsed.geometries())):
        parsed = geojson.project_lonlat(parsed, name)
    features, crs = parsed.features, parsed.crs
    around = [f.area for f in features] if parsed.boundary is None else [parsed.boundary]
    x0, y0, x1, y1 = parsed.bbox or geojson.geometry_bounds(around)
    width, height = x1 - x0, y1 - y0
    if not (width > 0 and height > 0):
        raise ValueError(f"{name} spans {width:g} x {height:g} m: a site needs an area (a bbox)")
    shape = (max(1, round(height / cell_size)), max(1, round(width / cell_size)))
    if shape[0] * shape[1] > MAX_CELLS:
        raise ValueError(
            f"{name} spans {width:g} x {height:g} m: {shape[0]} x {shape[1]} cells of "
            f"{cell_size:g} m is more than {MAX_CELLS:,}; pass a larger cell_size"
        )
    values = rasterise(features, shape, (x0, y0, x1, y1), combine="sum")
    if not values.any():
        raise ValueError(
            f"no feature of {name} with relevance > 0 covers a cell centre of its "
            f"{shape[0]} x {shape[1]} grid: features outside the bbox, thinner than a "
            f"cell ({cell_size:g} m), or all of relevance 0"
        )
    boundary = None if parsed.boundary is None else _env_ring(parsed.boundary, x0, y0)
    if boundary is not None:  # relevance outside the boundary is 0, as in the env
        inside = airspace_of(width, height, check_polygon(boundary, f"{name}, boundary"), ())
        values = np.where(inside.inside_boundary(width, height, shape), values, 0.0)
        if not values.any():
            raise ValueError(f"the boundary of {name} excludes all of its relevance")
    relevance = normalise_relevance(values, f"relevance of {name}")
    return Site(
        relevance, float(width), float(height), (float(x0), float(y0)), crs,
        boundary=boundary, no_fly=tuple(_env_ring(zone, x0, y0) for zone in parsed.zones),
    )  # fmt: skip


def _env_ring(polygon: Any, x0: float, y0: float) -> tuple[tuple[float, float], ...]:
    """A polygon's exterior in env coordinates (the site's low corner at 0, 0), open."""
    return tuple((float(x - x0), float(y - y0)) for x, y in polygon.exterior.coords[:-1])
