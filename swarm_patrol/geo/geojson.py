"""Relevance features from a GeoJSON FeatureCollection (docs/sites.md).

Coordinates are metres in a projected frame. Every feature carries a ``relevance``
property (a weight >= 0) and its size: ``radius`` (metres) for points, ``width`` for
lines, and for polygons either nothing (filled) or ``"fill": false`` with a ``width``
(the outline). Lon/lat input, named by the legacy ``crs`` member or recognised as
RFC 7946's default (no ``crs``, every coordinate within lon/lat bounds and the whole
collection less than one unit across), is projected onto a local metric frame with pyproj
(the ``geo`` extra) or refused with a message that says how to project it.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry import shape as geometry_from_json
from shapely.geometry.base import BaseGeometry

from swarm_patrol.geo.features import Bounds, Feature

#: Names of lon/lat frames recognised without pyproj.
LONLAT_NAMES = ("CRS84", "EPSG:4326", "EPSG::4326", "EPSG:4258", "EPSG:4269")

POINTS = ("Point", "MultiPoint")
LINES = ("LineString", "MultiLineString")
POLYGONS = ("Polygon", "MultiPolygon")


def read_geojson(source: Mapping[str, Any] | str | os.PathLike[str]) -> tuple[Any, str]:
    """The parsed collection and a name for messages, from a mapping or a file."""
    if isinstance(source, Mapping):
        return source, "GeoJSON FeatureCollection"
    path = Path(source)
    name = f"GeoJSON {str(path)!r}"
    if not path.is_file():
        raise FileNotFoundError(f"{name} not found")
    try:
        return json.loads(path.read_text(encoding="utf-8")), name
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"cannot read {name} as JSON: {exc}") from exc


#: The ``role`` of a feature: weighted relevance (the default), the operating area's
#: boundary (one polygon), or a no-fly zone (a polygon, or each part of a multipolygon).
ROLES = ("relevance", "boundary", "no_fly")


@dataclasses.dataclass
class Collection:
    """What a FeatureCollection holds, in its own coordinates."""

    features: list[Feature]
    boundary: BaseGeometry | None
    zones: list[BaseGeometry]
    bbox: Bounds | None
    crs: str | None

    def geometries(self) -> list[BaseGeometry]:
        """Every geometry: the features', the boundary and the zones."""
        extra = [] if self.boundary is None else [self.boundary]
        return [f.geometry for f in self.features] + extra + self.zones


def read_collection(data: Any, name: str) -> Collection:
    """The features, boundary, zones, ``bbox`` (if given) and CRS name of a FeatureCollection.

    Raises:
        ValueError: not a FeatureCollection, no relevance feature, or a feature that is
            invalid (the message names it): no geometry, an unknown geometry type or role,
            an invalid or self-intersecting polygon, a missing or bad ``relevance``,
            ``radius`` or ``width``, a second boundary, a zone with holes.
    """
    if not isinstance(data, Mapping) or data.get("type") != "FeatureCollection":
        kind = data.get("type") if isinstance(data, Mapping) else type(data).__name__
        raise ValueError(f"{name} must be a GeoJSON FeatureCollection, got {kind!r}")
    items = data.get("features")
    if not isinstance(items, list) or not items:
        raise ValueError(f"{name} has no features: a site needs at least one weighted feature")
    out = Collection([], None, [], _bbox(data, name), _crs_name(data, name))
    for i, item in enumerate(items):
        label = f"{name}, {_label(item, i)}"
        role = _role(item, label)
        if role == "relevance":
            out.features.append(_feature(item, label))
            continue
        for polygon in _area_polygons(item, label, role):
            if role == "no_fly":
                out.zones.append(polygon)
            elif out.boundary is not None:
                raise ValueError(f"{label}: a second boundary (a site has one)")
            else:
                out.boundary = polygon
    if not out.features:
        raise ValueError(f"{name} has no relevance feature: a site needs at least one")
    return out


def _role(item: Any, label: str) -> str:
    """The feature's ``role`` property (default "relevance")."""
    props = item.get("properties") if isinstance(item, Mapping) else None
    role = props.get("role", "relevance") if isinstance(props, Mapping) else "relevance"
    if role not in ROLES:
        raise ValueError(f"{label}: role must be one of {ROLES}, got {role!r}")
    return role


def _area_polygons(item: Any, label: str, role: str) -> list[BaseGeometry]:
    """A boundary's or zone's polygons, each without holes."""
    geometry = _geometry(item.get("geometry"), label)
    allowed = ("Polygon",) if role == "boundary" else POLYGONS
    if geometry.geom_type not in allowed:
        raise ValueError(f"{label}: a {role} must be a {' or '.join(allowed)}")
    parts = list(getattr(geometry, "geoms", [geometry]))
    if any(len(p.interiors) for p in parts):
        raise ValueError(f"{label}: a {role} with holes; give its parts as separate polygons")
    return parts


def _label(item: Any, index: int) -> str:
    """``feature i`` with its ``id`` or ``name`` property, to say which feature is bad."""
    label = f"feature {index}"
    if isinstance(item, Mapping):
        props = item.get("properties") if isinstance(item.get("properties"), Mapping) else {}
        tag = item.get("id", props.get("name"))
        if tag is not None:
            label += f" ({tag!r})"
    return label


def _feature(item: Any, label: str) -> Feature:
    """One GeoJSON Feature as a weighted shape (see the module docstring)."""
    if not isinstance(item, Mapping) or item.get("type") != "Feature":
        raise ValueError(f"{label} must be a GeoJSON Feature object")
    props = item.get("properties") or {}
    if not isinstance(props, Mapping):
        raise ValueError(f"{label}: properties must be an object")
    geometry = _geometry(item.get("geometry"), label)
    weight = _number(props, "relevance", label, allow_zero=True)
    kind = geometry.geom_type
    if kind in POINTS:
        _refuse(props, ("width", "fill"), label, "a point takes a radius")
        return Feature(geometry, 2.0 * _number(props, "radius", label), weight)
    if kind in LINES:
        _refuse(props, ("radius", "fill"), label, "a line takes a width")
        return Feature(geometry, _number(props, "width", label), weight)
    _refuse(props, ("radius",), label, "a polygon is filled or, with fill false, an outline")
    fill = props.get("fill", True)
    if not isinstance(fill, bool):
        raise ValueError(f"{label}: fill must be true or false, got {fill!r}")
    if fill:
        _refuse(props, ("width",), label, "a filled polygon has no width (set fill false)")
        return Feature(geometry, 0.0, weight)
    return Feature(geometry.boundary, _number(props, "width", label), weight)


def _geometry(data: Any, label: str) -> BaseGeometry:
    """The feature's shapely geometry: a non-empty point, line or valid polygon."""
    if not isinstance(data, Mapping):
        raise ValueError(f"{label} has no geometry")
    kind = data.get("type")
    if kind not in POINTS + LINES + POLYGONS:
        known = ", ".join(POINTS + LINES + POLYGONS)
        raise ValueError(f"{label}: geometry type must be one of {known}, got {kind!r}")
    try:
        geometry = geometry_from_json(data)
    except Exception as exc:  # shapely raises several types for malformed coordinates
        raise ValueError(f"{label}: malformed {kind} coordinates: {exc}") from exc
    if geometry.is_empty:
        raise ValueError(f"{label}: the {kind} is empty")
    coords = shapely.get_coordinates(geometry)
    if not all(math.isfinite(v) for v in coords.ravel()):
        raise ValueError(f"{label}: the {kind} has NaN or infinite coordinates")
    if kind in POLYGONS and not geometry.is_valid:
        why = shapely.is_valid_reason(geometry)
        raise ValueError(f"{label}: invalid {kind} ({why}); self-intersecting rings are refused")
    return geometry


def _number(props: Mapping[str, Any], key: str, label: str, allow_zero: bool = False) -> float:
    """``props[key]`` as a finite float > 0 (>= 0 with ``allow_zero``)."""
    if key not in props:
        raise ValueError(f"{label} has no {key!r} property")
    value = props[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{label}: {key} must be a number, got {value!r}")
    low_ok = value >= 0 if allow_zero else value > 0
    if not math.isfinite(value) or not low_ok:
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{label}: {key} must be finite and {bound}, got {value!r}")
    return float(value)


def _refuse(props: Mapping[str, Any], keys: tuple[str, ...], label: str, why: str) -> None:
    """Raise if ``props`` sets a key that does not apply to the geometry."""
    for key in keys:
        if key in props:
            raise ValueError(f"{label}: {key!r} does not apply here ({why})")


def _bbox(data: Mapping[str, Any], name: str) -> Bounds | None:
    """The collection's ``bbox`` member as (x_min, y_min, x_max, y_max), if present."""
    box = data.get("bbox")
    if box is None:
        return None
    ok = isinstance(box, list) and len(box) == 4
    ok = ok and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in box)
    if not ok or not all(math.isfinite(v) for v in box) or box[0] >= box[2] or box[1] >= box[3]:
        raise ValueError(
            f"{name}: bbox must be [x_min, y_min, x_max, y_max] with min < max, got {box!r}"
        )
    return tuple(float(v) for v in box)  # type: ignore[return-value]


def _crs_name(data: Mapping[str, Any], name: str) -> str | None:
    """The name in the legacy ``crs`` member (``{"type": "name", "properties": {"name"}}``)."""
    crs = data.get("crs")
    if crs is None:
        return None
    crs_name = crs.get("properties", {}).get("name") if isinstance(crs, Mapping) else None
    if not isinstance(crs_name, str):
        raise ValueError(f"{name}: crs must be {{'type': 'name', 'properties': {{'name': ...}}}}")
    return crs_name


def is_lonlat(crs_name: str | None, bounds: Bounds) -> bool:
    """Whether the coordinates are lon/lat degrees (see the module docstring)."""
    if crs_name is not None:
        try:
            import pyproj
        except ImportError:
            return any(crs_name.upper().endswith(known) for known in LONLAT_NAMES)
        try:
            return bool(pyproj.CRS.from_user_input(crs_name).is_geographic)
        except pyproj.exceptions.CRSError as exc:
            raise ValueError(f"unknown crs {crs_name!r}: {exc}") from exc
    x0, y0, x1, y1 = bounds
    inside = -180 <= x0 and x1 <= 180 and -90 <= y0 and y1 <= 90
    return inside and max(x1 - x0, y1 - y0) < 1.0


def project_lonlat(collection: Collection, name: str) -> Collection:
    """A collection in lon/lat moved onto a local azimuthal equidistant frame in metres
    centred on it (its ``crs`` that frame's PROJ string).

    Raises:
        ValueError: pyproj is missing (the message says how to install it or reproject).
    """
    try:
        import pyproj
    except ImportError:
        raise ValueError(
            f"{name} is in lon/lat degrees, and cells need metres: install the geo extra "
            "(pip install 'swarm_patrol[geo]') to project it onto a local metric frame, or "
            "reproject it to a projected CRS in metres (its UTM zone, say) first"
        ) from None
    bbox, crs_name = collection.bbox, collection.crs
    x0, y0, x1, y1 = bbox or geometry_bounds(collection.geometries())
    local = f"+proj=aeqd +lat_0={(y0 + y1) / 2} +lon_0={(x0 + x1) / 2} +datum=WGS84 +units=m"
    source = pyproj.CRS.from_user_input(crs_name or "OGC:CRS84")
    move = pyproj.Transformer.from_crs(source, local, always_xy=True)

    def metres(geometry: BaseGeometry) -> BaseGeometry:
        return shapely.transform(geometry, lambda xy: np.column_stack(move.transform(*xy.T)))

    return Collection(
        [Feature(metres(f.geometry), f.width, f.weight) for f in collection.features],
        None if collection.boundary is None else metres(collection.boundary),
        [metres(z) for z in collection.zones],
        None if bbox is None else geometry_bounds([metres(shapely.box(*bbox))]),
        local,
    )


def geometry_bounds(geometries: list[BaseGeometry]) -> Bounds:
    """The bounds of all ``geometries`` together."""
    return tuple(float(v) for v in shapely.total_bounds(geometries))  # type: ignore[return-value]
