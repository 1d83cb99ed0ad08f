"""A site from a georeferenced GeoTIFF, read with rasterio (the ``geo`` extra; docs/sites.md).

The raster must be north-up (no rotation) in a projected CRS in metres; its transform
sets W, H and the cell size. One band is the relevance itself; three or four bands (an
orthophoto) become luminance as a PNG would. Nodata cells have relevance 0. The raster's
top row is its north edge, so it becomes the map's last row (row 0 is the low-y edge).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from swarm_patrol.core.maps import normalise_relevance
from swarm_patrol.geo.site import Site

#: ITU-R 601 luminance weights of R, G, B, as PIL's "L" mode converts a colour image.
LUMINANCE = (0.299, 0.587, 0.114)

HOW_TO_WARP = "gdalwarp -t_srs EPSG:<its UTM zone> in.tif out.tif"


def read_geotiff(path: Path) -> Site:
    """The site of the GeoTIFF at ``path`` (see the module docstring).

    Raises:
        ImportError: rasterio is missing (the message says how to install the extra).
        FileNotFoundError: no such file.
        ValueError: not readable, no georeferencing transform, rotated, in degrees, a
            band count other than 1, 3 or 4, or values that are not a relevance map.
    """
    try:
        import rasterio
    except ImportError:
        raise ImportError(
            f"reading the GeoTIFF {str(path)!r} needs rasterio: pip install 'swarm_patrol[geo]'"
        ) from None
    if not path.is_file():
        raise FileNotFoundError(f"GeoTIFF not found: {str(path)!r}")
    name = f"GeoTIFF {str(path)!r}"
    try:
        with warnings.catch_warnings():  # a raster without a transform gets the error below
            warnings.simplefilter("ignore", rasterio.errors.NotGeoreferencedWarning)
            raster = rasterio.open(path)
        with raster:
            transform, crs = raster.transform, raster.crs
            _check_frame(transform, crs, name)
            bands = raster.read(masked=True).astype(np.float64)
    except rasterio.errors.RasterioError as exc:
        raise ValueError(f"cannot read {name}: {exc}") from exc
    values = _relevance(bands, name)
    rows, cols = values.shape
    width, height = cols * abs(transform.a), rows * abs(transform.e)
    x0 = min(transform.c, transform.c + width * np.sign(transform.a))
    y0 = min(transform.f, transform.f + transform.e * rows)
    if transform.e < 0:  # north-up: the first row is the high-y edge
        values = values[::-1]
    if transform.a < 0:
        values = values[:, ::-1]
    relevance = normalise_relevance(np.ascontiguousarray(values), f"relevance of {name}")
    return Site(relevance, float(width), float(height), (float(x0), float(y0)), crs.to_string())


def _check_frame(transform: object, crs: object, name: str) -> None:
    """Refuse a raster without a transform, a rotated one, or one in degrees."""
    if crs is None or transform.is_identity:  # type: ignore[attr-defined]
        raise ValueError(
            f"{name} has no georeferencing transform and CRS: read it as a picture "
            "(pass its pixels as an array) or georeference it first"
        )
    if transform.b != 0 or transform.d != 0:  # type: ignore[attr-defined]
        raise ValueError(f"{name} is rotated: warp it north-up first ({HOW_TO_WARP})")
    if crs.is_geographic:  # type: ignore[attr-defined]
        raise ValueError(
            f"{name} is in lon/lat degrees ({crs}), and cells need metres: reproject it "
            f"to a projected CRS first ({HOW_TO_WARP})"
        )


def _relevance(bands: np.ma.MaskedArray, name: str) -> np.ndarray:
    """One band as is, or the luminance of the first three; nodata cells 0."""
    count = bands.shape[0]
    if count == 1:
        values = bands[0]
    elif count in (3, 4):
        values = sum(w * bands[i] for i, w in enumerate(LUMINANCE))
    else:
        raise ValueError(f"{name} has {count} bands: use one band or an RGB(A) image")
    return np.ma.filled(values, 0.0)
