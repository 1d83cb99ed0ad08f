"""Sites from GeoJSON (swarm_patrol.geo): the grid against hand-counted cells, the env's
extent from the site, lon/lat input, and a clear error for every malformed input."""

from __future__ import annotations

import json
import math
import sys

import numpy as np
import pytest

from swarm_patrol import SwarmPatrolEnv
from swarm_patrol.geo import load_site
from swarm_patrol.vector import BatchedSwarmPatrol


def _feature(geometry: dict, **properties) -> dict:
    return {"type": "Feature", "geometry": geometry, "properties": properties}


def _square(x0: float, y0: float, x1: float, y1: float) -> dict:
    ring = [[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]]
    return {"type": "Polygon", "coordinates": [ring]}


def _collection(*features: dict, **members) -> dict:
    return {"type": "FeatureCollection", "features": list(features), **members}


# A 40 x 20 m site in a UTM-like frame, 2 m cells: 10 rows, 20 columns.
X0, Y0 = 500_000.0, 4_100_000.0
SITE = _collection(
    _feature(_square(X0 + 4.5, Y0 + 2.5, X0 + 11.5, Y0 + 9.5), relevance=3.0),  # cols 2-5, rows 1-4
    _feature(
        {"type": "LineString", "coordinates": [[X0, Y0 + 15], [X0 + 40, Y0 + 15]]},
        relevance=1.0,
        width=2.5,  # y 13.75-16.25: row 7 (centre 15)
    ),
    bbox=[X0, Y0, X0 + 40, Y0 + 20],
    crs={"type": "name", "properties": {"name": "EPSG:32633"}},
)


def test_a_site_on_its_grid_by_hand() -> None:
    site = load_site(SITE, cell_size=2.0)
    assert (site.width, site.height, site.origin) == (40.0, 20.0, (X0, Y0))
    expected = np.zeros((10, 20))
    expected[1:5, 2:6] = 3.0
    expected[7, :] = 1.0
    np.testing.assert_allclose(site.relevance, expected / expected.sum())
    assert site.crs == "EPSG:32633"


def test_overlapping_features_add_up() -> None:
    overlap = _collection(
        _feature(_square(0, 0, 10, 10), relevance=1.0),
        _feature(_square(5, 0, 10, 10), relevance=2.0),
    )
    site = load_site(overlap)
    assert site.relevance.shape == (10, 10)
    assert site.relevance[0, 7] == pytest.approx(3 * site.relevance[0, 2])


def test_without_a_bbox_the_area_is_the_features_areas() -> None:
    point = _feature({"type": "Point", "coordinates": [50.0, 60.0]}, relevance=1.0, radius=5.0)
    outline = _feature(_square(0, 0, 30, 20), relevance=0.5, fill=False, width=2.0)
    site = load_site(_collection(point, outline))
    assert site.origin == pytest.approx((-1.0, -1.0), abs=0.01)
    assert (site.width, site.height) == pytest.approx((56.0, 66.0), abs=0.01)
    inside_outline = site.relevance[10, 15]  # the yard inside the fence: nothing
    assert inside_outline == 0.0 and site.relevance[0, 15] > 0


def test_the_env_takes_the_sites_extent(tmp_path) -> None:
    path = tmp_path / "site.geojson"
    path.write_text(json.dumps(SITE))
    env = SwarmPatrolEnv(relevance_map=path, lattice_size=8)
    env.reset(seed=0)
    assert (env.config.width, env.config.height) == (40.0, 20.0)
    assert env.config.map_shape == (20, 40)
    np.testing.assert_array_equal(env.relevance_map, load_site(SITE).relevance)
    assert env.drone_states[:, 0].max() <= 40.0 and env.drone_states[:, 1].max() <= 20.0
    batched = BatchedSwarmPatrol(2, relevance_map=SITE, lattice_size=8)
    assert (batched.config.width, batched.config.height) == (40.0, 20.0)


def test_a_site_of_another_extent_in_reset_options_is_refused() -> None:
    env = SwarmPatrolEnv(lattice_size=8)
    with pytest.raises(ValueError, match=r"site of 40 x 20 m.*100 x 100 m"):
        env.reset(seed=0, options={"relevance_map": SITE})


def test_lon_lat_is_projected_to_metres() -> None:
    pytest.importorskip("pyproj")
    lat, lon = 45.0, 7.0
    square = _square(lon, lat, lon + 0.001, lat + 0.001)
    site = load_site(_collection(_feature(square, relevance=1.0)))
    metres_per_degree = math.pi * 6_371_000.0 / 180.0
    across = 0.001 * metres_per_degree * math.cos(math.radians(lat))
    assert site.width == pytest.approx(across, rel=0.01)
    assert site.height == pytest.approx(0.001 * metres_per_degree, rel=0.01)
    assert "+proj=aeqd" in site.crs


def test_lon_lat_without_pyproj_is_refused_with_how(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "pyproj", None)
    named = _collection(
        _feature(_square(0, 0, 10, 10), relevance=1.0),
        crs={"type": "name", "properties": {"name": "urn:ogc:def:crs:OGC:1.3:CRS84"}},
    )
    for data in (_collection(_feature(_square(7.0, 45.0, 7.001, 45.001), relevance=1.0)), named):
        with pytest.raises(ValueError, match=r"lon/lat degrees.*swarm_patrol\[geo\].*UTM"):
            load_site(data)


BOWTIE = {"type": "Polygon", "coordinates": [[[0, 0], [10, 10], [10, 0], [0, 10], [0, 0]]]}
POINT = {"type": "Point", "coordinates": [5.0, 5.0]}
LINE = {"type": "LineString", "coordinates": [[0, 0], [10, 10]]}


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"type": "Feature"}, "must be a GeoJSON FeatureCollection, got 'Feature'"),
        (_collection(), "has no features"),
        (_collection(_feature(_square(0, 0, 5, 5))), r"feature 0 has no 'relevance' property"),
        (
            _collection(
                {
                    "type": "Feature",
                    "id": "yard",
                    "geometry": BOWTIE,
                    "properties": {"relevance": 1},
                }
            ),
            r"feature 0 \('yard'\): invalid Polygon \(Self-intersection",
        ),
        (_collection(_feature(POINT, relevance=1.0)), "feature 0 has no 'radius'"),
        (_collection(_feature(LINE, relevance=1.0)), "feature 0 has no 'width'"),
        (_collection(_feature(POINT, relevance=math.nan, radius=1)), "relevance must be finite"),
        (_collection(_feature(POINT, relevance=-1, radius=1)), "relevance must be finite and >= 0"),
        (_collection(_feature(POINT, relevance=1, radius=0)), "radius must be finite and > 0"),
        (_collection(_feature(POINT, relevance=True, radius=1)), "relevance must be a number"),
        (_collection(_feature(_square(0, 0, 5, 5), relevance=1, width=2)), "'width' does not"),
        (_collection(_feature(LINE, relevance=1, radius=2)), "'radius' does not apply"),
        (_collection(_feature(_square(0, 0, 5, 5), relevance=1, fill="no")), "fill must be true"),
        (
            _collection(_feature({"type": "GeometryCollection", "geometries": []}, relevance=1)),
            "geometry type must be one of",
        ),
        (_collection(_feature(None, relevance=1)), "feature 0 has no geometry"),
        (
            _collection(
                {"type": "Feature", "geometry": POINT, "properties": {"name": "mast", "radius": 1}}
            ),
            r"feature 0 \('mast'\) has no 'relevance'",
        ),
        (
            _collection(_feature({"type": "Polygon", "coordinates": []}, relevance=1)),
            "the Polygon is empty",
        ),
        (_collection(_feature(POINT, relevance=1, radius=1), bbox=[0, 0, 0, 5]), "bbox must be"),
        (
            _collection(
                _feature(POINT, relevance=1, radius=2),
                _feature(_square(20, 20, 40, 40), role="boundary"),
                bbox=[0, 0, 50, 50],
            ),
            "boundary of .* excludes all of its relevance",
        ),
        (_collection(_feature(POINT, role="zone")), "role must be one of"),
        (
            _collection(_feature(POINT, relevance=1, radius=2), _feature(POINT, role="no_fly")),
            "a no_fly must be a Polygon or MultiPolygon",
        ),
        (
            _collection(
                _feature(POINT, relevance=1, radius=2),
                _feature(_square(0, 0, 9, 9), role="boundary"),
                _feature(_square(0, 0, 8, 8), role="boundary"),
            ),
            "a second boundary",
        ),
        (_collection(_feature(_square(0, 0, 9, 9), role="no_fly")), "no relevance feature"),
        (_collection(_feature(POINT, relevance=0, radius=2)), "no feature .* covers a cell centre"),
        (
            _collection(_feature(POINT, relevance=1, radius=1), bbox=[20, 20, 30, 30]),
            "no feature .* covers a cell centre",
        ),
    ],
)
def test_malformed_geojson_is_named(data, message) -> None:
    with pytest.raises(ValueError, match=message):
        load_site(data)


def test_bad_files_and_options(tmp_path) -> None:
    broken = tmp_path / "broken.geojson"
    broken.write_text("{not json")
    with pytest.raises(ValueError, match=r"cannot read GeoJSON .* as JSON"):
        load_site(broken)
    with pytest.raises(FileNotFoundError, match="not found"):
        load_site(tmp_path / "missing.geojson")
    with pytest.raises(ValueError, match=r"cannot read site .*use GeoJSON"):
        load_site(tmp_path / "site.shp")
    with pytest.raises(ValueError, match="cell_size must be"):
        load_site(SITE, cell_size=0)
    with pytest.raises(ValueError, match=r"more than 4,000,000.*larger cell_size"):
        load_site(SITE, cell_size=0.01)
