"""Sites from GeoTIFFs (swarm_patrol.geo.geotiff, the geo extra): extent, orientation and
nodata from a raster written here, and a clear error for every raster it cannot use."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from swarm_patrol import SwarmPatrolEnv
from swarm_patrol.geo import is_site_source, load_site

rasterio = pytest.importorskip("rasterio")
from rasterio.transform import Affine  # noqa: E402

X0, Y_TOP = 500_000.0, 4_100_030.0


def from_origin(west: float, north: float, xsize: float, ysize: float) -> Affine:
    """A north-up transform (rasterio's own helper warns on this rasterio version)."""
    return Affine(xsize, 0.0, west, 0.0, -ysize, north)


def _write(path, values, transform=None, crs="EPSG:32633", nodata=None) -> None:
    bands = values if values.ndim == 3 else values[None]
    profile = {
        "driver": "GTiff",
        "height": bands.shape[1],
        "width": bands.shape[2],
        "count": bands.shape[0],
        "dtype": "float32",
        "nodata": nodata,
    }
    if transform is not None:
        profile |= {"transform": transform, "crs": crs}
    with rasterio.open(path, "w", **profile) as out:
        out.write(bands.astype(np.float32))


def test_extent_orientation_and_nodata(tmp_path) -> None:
    values = np.arange(1, 16, dtype=float).reshape(3, 5)  # 3 rows, 5 columns, top row first
    values[0, 0] = -9999.0
    path = tmp_path / "heat.tif"
    _write(path, values, from_origin(X0, Y_TOP, 2.0, 10.0), nodata=-9999.0)
    assert is_site_source(path)
    site = load_site(path)
    assert (site.width, site.height) == (10.0, 30.0)
    assert site.origin == (X0, Y_TOP - 30.0)
    assert site.crs == "EPSG:32633"
    expected = values[::-1].copy()  # the raster's top (north) row is the map's last row
    expected[-1, 0] = 0.0
    np.testing.assert_allclose(site.relevance, expected / expected.sum())
    env = SwarmPatrolEnv(relevance_map=str(path), lattice_size=8)
    assert (env.config.width, env.config.height, env.config.map_shape) == (10.0, 30.0, (3, 5))


def test_an_orthophoto_becomes_luminance(tmp_path) -> None:
    rgb = np.zeros((3, 2, 2))
    rgb[0, 0, 0], rgb[1, 0, 1], rgb[2, 1, 0], rgb[:, 1, 1] = 1.0, 1.0, 1.0, 1.0
    path = tmp_path / "photo.tif"
    _write(path, rgb, from_origin(X0, Y_TOP, 1.0, 1.0))
    luminance = np.array([[0.114, 1.0], [0.299, 0.587]])  # flipped: bottom row first
    np.testing.assert_allclose(load_site(path).relevance, luminance / luminance.sum())


@pytest.mark.filterwarnings("ignore::rasterio.errors.NotGeoreferencedWarning")
def test_a_plain_tiff_stays_a_picture(tmp_path) -> None:
    path = tmp_path / "plain.tif"
    _write(path, np.ones((4, 6)))
    assert not is_site_source(path)
    env = SwarmPatrolEnv(relevance_map=path, lattice_size=8)
    assert (env.config.width, env.config.height, env.config.map_shape) == (100.0, 100.0, (4, 6))
    with pytest.raises(ValueError, match="has no georeferencing transform"):
        load_site(path)


@pytest.mark.parametrize(
    ("transform", "crs", "message"),
    [
        (from_origin(7.0, 45.0, 0.001, 0.001), "EPSG:4326", "lon/lat degrees.*gdalwarp"),
        (Affine(2.0, 0.5, X0, 0.5, -2.0, Y_TOP), "EPSG:32633", "is rotated.*gdalwarp"),
    ],
)
def test_rasters_it_cannot_use(tmp_path, transform, crs, message) -> None:
    path = tmp_path / "bad.tif"
    _write(path, np.ones((4, 4)), transform, crs)
    with pytest.raises(ValueError, match=message):
        load_site(path)


def test_bad_band_counts_values_and_options(tmp_path) -> None:
    two = tmp_path / "two.tif"
    _write(two, np.ones((2, 3, 3)), from_origin(X0, Y_TOP, 1.0, 1.0))
    with pytest.raises(ValueError, match="has 2 bands"):
        load_site(two)
    negative = tmp_path / "depth.tif"
    _write(negative, -np.ones((3, 3)), from_origin(X0, Y_TOP, 1.0, 1.0))
    with pytest.raises(ValueError, match="must be >= 0: 9 negative"):
        load_site(negative)
    with pytest.raises(ValueError, match="brings its own cells"):
        load_site(negative, cell_size=2.0)
    text = tmp_path / "text.tif"
    text.write_text("not a raster")
    with pytest.raises(ValueError, match="cannot read GeoTIFF"):
        load_site(text)


def test_without_rasterio_the_message_says_how(tmp_path, monkeypatch) -> None:
    path = tmp_path / "heat.tif"
    _write(path, np.ones((3, 3)), from_origin(X0, Y_TOP, 1.0, 1.0))
    monkeypatch.setitem(sys.modules, "rasterio", None)
    with pytest.raises(ImportError, match=r"needs rasterio: pip install 'swarm_patrol\[geo\]'"):
        load_site(path)
