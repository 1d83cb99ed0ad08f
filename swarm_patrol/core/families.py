"""Map families: seeded generators of relevance maps of different kinds (docs/maps.md).

Every family is a function ``(shape, rng) -> map`` in :data:`FAMILIES`, reached through
:func:`swarm_patrol.core.maps.random_relevance_map` ``(shape, seed, family=name)``. Each map
is finite, >= 0, not all zero and normalised to sum 1, for any shape (rows, cols).

Geometry is laid out in cell units: x runs along the columns in [0, cols], y along the
rows in [0, rows], and cell (r, c) has its centre at (c + 0.5, r + 0.5)
(:func:`swarm_patrol.core.coverage.cell_centres`). A shape covers a cell when it contains
the cell's centre, the project's one cell rule (``shapely.contains_xy``). Lines, rings and
points are buffered to their width; a cell takes the largest weight of the shapes that
cover it. Widths and radii are at least 1.5 cells, so that every shape that reaches into
the map covers a cell centre.

An int seed is mixed with the family's name (:func:`family_rng`), so that the same seed
gives unrelated maps in two families and a seed split stays disjoint per family; blobs
keep the plain seed, so that ``random_relevance_map(shape, seed)`` is the map it always was.
"""

from __future__ import annotations

import functools
import math
import zlib
from collections.abc import Callable

import numpy as np
import shapely
from shapely.geometry import LineString, MultiPoint, Point, Polygon, box

from swarm_patrol.core.maps import load_relevance_map, normalise_relevance
from swarm_patrol.geo.features import Feature, rasterise

#: Narrowest line or ring and smallest point diameter, in cells (see the module docstring).
MIN_WIDTH = 1.5

#: The families a mixture draws its components from.
MIXABLE = ("blobs", "roads", "outlines", "parcels", "points", "terrain")

#: The real rasters of the ``rasters`` family: files of matplotlib's ``sample_data``.
RASTERS = ("grace_hopper.jpg", "jacksboro_fault_dem.npz", "topobathy.npz", "s1045.ima.gz")

#: The leave-family-out protocol (docs/maps.md): the shipped policies train and are
#: selected on TRAINING_FAMILIES only and meet HELD_OUT_FAMILIES first in the test suites.
#: The held-out ones hold the real rasters, a geometric family (outlines), the noise
#: family and the mixture (whose components include outlines and terrain, so that no
#: training map ever holds a held-out family's structure).
TRAINING_FAMILIES = ("blobs", "roads", "parcels", "points")
HELD_OUT_FAMILIES = ("outlines", "terrain", "mixture", "rasters")

#: Exact K = 8 optimum CTOR (``swarm_patrol.optimal.exact_optimum`` at the default
#: EnvConfig, 100 x 100 maps) per family: the lowest and highest over seeds 0-19.
OPTIMUM_K8 = {
    "blobs": (0.065, 0.152),
    "roads": (0.133, 0.526),
    "outlines": (0.142, 0.664),
    "parcels": (0.040, 0.120),
    "points": (0.222, 0.821),
    "terrain": (0.057, 0.168),
    "mixture": (0.060, 0.281),
    "rasters": (0.050, 0.122),
}

Shape = tuple[int, int]
Generator = Callable[[Shape, np.random.Generator], np.ndarray]


def family_rng(family: str, seed: int | np.random.Generator | None) -> np.random.Generator:
    """The generator a family draws from: a given ``Generator`` as is (consumed), else
    one seeded by ``seed`` mixed with the family's name (blobs: ``seed`` alone)."""
    if isinstance(seed, np.random.Generator):
        return seed
    if family == "blobs" or seed is None:
        return np.random.default_rng(seed)
    return np.random.default_rng([int(seed), zlib.crc32(family.encode())])


def check_family(family: object, name: str = "family") -> str:
    """``family`` if it names a family of :data:`FAMILIES`.

    Raises:
        ValueError: An unknown name (the message lists the known ones).
    """
    if not isinstance(family, str) or family not in FAMILIES:
        raise ValueError(f"{name} must be one of {tuple(FAMILIES)}, got {family!r}")
    return family


def family_map(
    shape: Shape, seed: int | np.random.Generator | None, family: str = "blobs"
) -> np.ndarray:
    """A normalised map of ``family`` for ``seed`` (see :func:`family_rng`)."""
    check_family(family)
    rows, cols = shape
    if rows < 1 or cols < 1:
        raise ValueError(f"map shape must have rows, cols >= 1, got {shape!r}")
    values = FAMILIES[family]((int(rows), int(cols)), family_rng(family, seed))
    return normalise_relevance(values, f"{family} relevance map")


def _width(rng: np.random.Generator, shape: Shape, low: float, high: float) -> float:
    """A width drawn as a fraction of the smaller side, at least :data:`MIN_WIDTH` cells."""
    return max(MIN_WIDTH, float(rng.uniform(low, high)) * min(shape))


# Blobs -------------------------------------------------------------------------------------


def blob_map(
    shape: Shape,
    rng: np.random.Generator,
    n_blobs: tuple[int, int] = (3, 8),
    spread: tuple[float, float] = (0.08, 0.25),
) -> np.ndarray:
    """Gaussian blobs (the default family): 3-8 blobs with uniform random centres,
    axis-aligned spreads of 0.08-0.25 of the smaller side per axis and weights in [0.2, 1].

    K = 8 optimum CTOR 0.065-0.152 (:data:`OPTIMUM_K8`; mean about 0.09), like the paper's
    0.063-0.10 (its Table 1).
    """
    rows, cols = shape
    count = int(rng.integers(n_blobs[0], n_blobs[1] + 1))
    centre_r = rng.uniform(0, rows, count)
    centre_c = rng.uniform(0, cols, count)
    sigma = rng.uniform(spread[0], spread[1], (count, 2)) * min(rows, cols)
    weight = rng.uniform(0.2, 1.0, count)
    r = np.arange(rows)[:, None] + 0.5
    c = np.arange(cols)[None, :] + 0.5
    values = np.zeros(shape)
    for i in range(count):
        values += weight[i] * np.exp(
            -0.5 * (((r - centre_r[i]) / sigma[i, 0]) ** 2 + ((c - centre_c[i]) / sigma[i, 1]) ** 2)
        )
    return values


# Geometric families ----------------------------------------------------------------------


def road_features(shape: Shape, rng: np.random.Generator) -> list[Feature]:
    """2-6 polylines (roads, rivers, pipelines), each starting at a uniform point of the
    map with a uniform heading and 4-10 segments of 0.1-0.3 of the larger side that turn
    by N(0, 0.5) rad; widths 0.01-0.06 of the smaller side, weights in [0.2, 1]. K = 8
    optimum CTOR 0.133-0.526."""
    rows, cols = shape
    features = []
    for _ in range(int(rng.integers(2, 7))):
        point = np.array([rng.uniform(0, cols), rng.uniform(0, rows)])
        heading = rng.uniform(0, 2 * math.pi)
        vertices = [point.copy()]
        for _ in range(int(rng.integers(4, 11))):
            heading += rng.normal(0.0, 0.5)
            length = rng.uniform(0.1, 0.3) * max(shape)
            point = point + length * np.array([math.cos(heading), math.sin(heading)])
            vertices.append(point.copy())
        width = _width(rng, shape, 0.01, 0.06)
        features.append(Feature(LineString(vertices), width, float(rng.uniform(0.2, 1.0))))
    return features


def _polygon(rng: np.random.Generator, shape: Shape) -> Polygon:
    """A rotated rectangle (a building) or a star-shaped polygon of 5-12 vertices (a
    perimeter), of radius 0.1-0.35 of the smaller side, lying inside the map."""
    rows, cols = shape
    radius = rng.uniform(0.1, 0.35) * min(shape)
    centre = np.array([rng.uniform(radius, cols - radius), rng.uniform(radius, rows - radius)])
    if rng.uniform() < 0.5:
        angle = rng.uniform(0, math.pi)
        half = np.array([1.0, rng.uniform(0.3, 1.0)]) * radius / math.sqrt(2)
        corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * half
    else:
        angle = 0.0
        count = int(rng.integers(5, 13))
        theta = np.sort(rng.uniform(0, 2 * math.pi, count))
        reach = rng.uniform(0.6, 1.0, count) * radius
        corners = np.stack([reach * np.cos(theta), reach * np.sin(theta)], axis=1)
    turn = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    return Polygon(centre + corners @ turn.T)


def outline_features(shape: Shape, rng: np.random.Generator) -> list[Feature]:
    """1-6 polygon boundaries (fences, perimeters, building outlines: :func:`_polygon`)
    with widths 0.01-0.03 of the smaller side and weights in [0.3, 1]. K = 8 optimum CTOR
    0.142-0.664."""
    features = []
    for _ in range(int(rng.integers(1, 7))):
        ring = _polygon(rng, shape).exterior
        width = _width(rng, shape, 0.01, 0.03)
        features.append(Feature(ring, width, float(rng.uniform(0.3, 1.0))))
    return features


def parcel_features(shape: Shape, rng: np.random.Generator) -> list[Feature]:
    """A Voronoi partition of the map into 4-20 parcels around uniform sites, each of
    weight 0 (probability 0.3) or uniform in [0.1, 1]; at least one parcel that holds a
    cell centre has a weight > 0. K = 8 optimum CTOR 0.040-0.120."""
    rows, cols = shape
    count = int(rng.integers(4, 21))
    sites = np.stack([rng.uniform(0, cols, count), rng.uniform(0, rows, count)], axis=1)
    weights = np.where(rng.uniform(size=count) < 0.3, 0.0, rng.uniform(0.1, 1.0, count))
    frame = box(0.0, 0.0, float(cols), float(rows))
    cells = shapely.voronoi_polygons(MultiPoint(sites), extend_to=frame).geoms
    # voronoi_polygons does not keep the sites' order: match each region to its site.
    regions = [next(c for c in cells if c.contains(Point(s))).intersection(frame) for s in sites]
    features = [Feature(r, 0.0, float(w)) for r, w in zip(regions, weights, strict=True)]
    if not rasterise(features, shape, combine="max").any():
        sizes = [shapely.area(r) for r in regions]
        best = int(np.argmax(sizes))
        features[best] = Feature(regions[best], 0.0, float(rng.uniform(0.1, 1.0)))
    return features


def point_features(shape: Shape, rng: np.random.Generator) -> list[Feature]:
    """3-12 points of interest at uniform positions, radii 0.01-0.03 of the smaller side
    (diameter at least :data:`MIN_WIDTH` cells), weights in [0.3, 1]. K = 8 optimum CTOR
    0.222-0.821."""
    rows, cols = shape
    count = int(rng.integers(3, 13))
    xy = np.stack([rng.uniform(0, cols, count), rng.uniform(0, rows, count)], axis=1)
    return [
        Feature(Point(x, y), _width(rng, shape, 0.02, 0.06), float(rng.uniform(0.3, 1.0)))
        for x, y in xy
    ]


def _geometric(features: Callable[[Shape, np.random.Generator], list[Feature]]) -> Generator:
    """The family that rasterises ``features``."""

    def generate(shape: Shape, rng: np.random.Generator) -> np.ndarray:
        return rasterise(features(shape, rng), shape, combine="max")

    generate.__doc__ = features.__doc__
    return generate


# Noise, mixtures, rasters ----------------------------------------------------------------


def _resample_linear(grid: np.ndarray, shape: Shape) -> np.ndarray:
    """``grid`` stretched over the map by linear interpolation along each axis, its nodes
    spanning the cell centres from the first to the last."""
    out = grid
    for axis, size in enumerate(shape):
        nodes = np.linspace(0.0, 1.0, out.shape[axis])
        points = (np.arange(size) + 0.5) / size
        out = np.apply_along_axis(lambda v, p=points, n=nodes: np.interp(p, n, v), axis, out)
    return out


def terrain_map(shape: Shape, rng: np.random.Generator) -> np.ndarray:
    """Multi-scale value noise (an elevation or heat map): octaves of 3, 5, 9, ... random
    nodes along the smaller side (at most one per cell), amplitudes falling by a factor of
    0.45-0.65 per octave, scaled to [0, 1] and raised to a power in [1, 3] that sharpens
    the highs. K = 8 optimum CTOR 0.057-0.168."""
    persistence = rng.uniform(0.45, 0.65)
    power = rng.uniform(1.0, 3.0)
    values = np.zeros(shape)
    nodes, amplitude = 3, 1.0
    while nodes <= max(3, min(shape)):
        grid_shape = tuple(max(2, round(nodes * side / min(shape))) for side in shape)
        values += amplitude * _resample_linear(rng.uniform(-1.0, 1.0, grid_shape), shape)
        nodes, amplitude = 2 * nodes - 1, amplitude * persistence
    span = values.max() - values.min()
    scaled = (values - values.min()) / span if span > 0 else np.ones(shape)
    return scaled**power


def mixture_components(rng: np.random.Generator) -> list[tuple[str, int, float]]:
    """A mixture's ``(family, seed, weight)`` parts: 2 or 3 distinct families of
    :data:`MIXABLE`, each with its own seed, weights from a flat Dirichlet."""
    count = int(rng.integers(2, 4))
    names = rng.choice(len(MIXABLE), size=count, replace=False)
    seeds = rng.integers(0, 2**32, size=count)
    weights = rng.dirichlet(np.ones(count))
    return [
        (MIXABLE[int(i)], int(s), float(w)) for i, s, w in zip(names, seeds, weights, strict=True)
    ]


def mixture_map(shape: Shape, rng: np.random.Generator) -> np.ndarray:
    """The weighted sum of the normalised maps of :func:`mixture_components`. K = 8
    optimum CTOR 0.060-0.281."""
    values = np.zeros(shape)
    for family, seed, weight in mixture_components(rng):
        values += weight * family_map(shape, seed, family)
    return values


@functools.lru_cache(maxsize=len(RASTERS))
def sample_raster(name: str) -> np.ndarray:
    """One of :data:`RASTERS` as a normalised map (read-only; elevations shifted to >= 0).

    The photograph goes through :func:`~swarm_patrol.core.maps.load_relevance_map` as a
    user's image file does; the elevation and MRI arrays are decoded from their sample
    formats and go through the same loader as arrays.

    Raises:
        RuntimeError: matplotlib, which ships the files, is not installed.
    """
    try:
        from matplotlib import cbook
    except ImportError as exc:
        raise RuntimeError(
            "map family 'rasters' needs matplotlib (its mpl-data/sample_data files): "
            "pip install matplotlib"
        ) from exc
    path = cbook.get_sample_data(name, asfileobj=False)
    if name.endswith(".jpg"):
        relevance = load_relevance_map(path)
    else:
        if name.endswith(".ima.gz"):
            import gzip

            with gzip.open(path) as handle:
                array = np.frombuffer(handle.read(), ">u2").reshape(256, 256)[::-1]
        else:
            with np.load(path) as data:
                array = data["elevation" if "elevation" in data.files else "topo"]
        array = np.asarray(array, dtype=np.float64)
        relevance = load_relevance_map(array - array.min())
    relevance.flags.writeable = False
    return relevance


def resample(values: np.ndarray, shape: Shape) -> np.ndarray:
    """``values`` resampled to ``shape`` (Pillow's bilinear filter, antialiased)."""
    from PIL import Image

    image = Image.fromarray(np.ascontiguousarray(values, dtype=np.float32), mode="F")
    resized = image.resize((shape[1], shape[0]), Image.Resampling.BILINEAR)
    return np.clip(np.asarray(resized, dtype=np.float64), 0.0, None)


def raster_map(shape: Shape, rng: np.random.Generator) -> np.ndarray:
    """A real raster of :data:`RASTERS`, rotated by a multiple of 90 degrees, perhaps
    mirrored, cropped to the map's aspect ratio (0.4-1 of the largest such crop, at a
    uniform offset), scaled to [0, 1], raised to a contrast power in [0.5, 2] and
    resampled to the map shape. K = 8 optimum CTOR 0.050-0.122."""
    raster = sample_raster(RASTERS[int(rng.integers(len(RASTERS)))])
    array = np.rot90(raster, int(rng.integers(4)))
    if rng.uniform() < 0.5:
        array = array[:, ::-1]
    rows, cols = array.shape
    aspect = shape[1] / shape[0]
    tall = min(rows, cols / aspect) * rng.uniform(0.4, 1.0)
    h, w = max(1, min(rows, round(tall))), max(1, min(cols, round(tall * aspect)))
    r0, c0 = int(rng.integers(rows - h + 1)), int(rng.integers(cols - w + 1))
    crop = array[r0 : r0 + h, c0 : c0 + w]
    span = crop.max() - crop.min()
    scaled = (crop - crop.min()) / span if span > 0 else np.ones_like(crop)
    contrasted = scaled ** math.exp(rng.uniform(math.log(0.5), math.log(2.0)))
    resized = resample(contrasted, shape)
    return resized if resized.any() else np.ones(shape)


#: Every family by name, in the order the docs and reports list them.
FAMILIES: dict[str, Generator] = {
    "blobs": blob_map,
    "roads": _geometric(road_features),
    "outlines": _geometric(outline_features),
    "parcels": _geometric(parcel_features),
    "points": _geometric(point_features),
    "terrain": terrain_map,
    "mixture": mixture_map,
    "rasters": raster_map,
}
