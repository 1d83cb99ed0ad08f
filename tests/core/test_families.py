"""Map families (swarm_patrol.core.families): validity, determinism, each family's
structure against an independent computation, and the K = 8 optimum's documented range."""

from __future__ import annotations

import sys

import numpy as np
import pytest
import shapely

from swarm_patrol.config import EnvConfig
from swarm_patrol.core import families
from swarm_patrol.core.families import FAMILIES, OPTIMUM_K8, family_rng
from swarm_patrol.core.maps import load_relevance_map, random_relevance_map
from swarm_patrol.optimal import exact_optimum

SHAPES = [(100, 100), (60, 140), (37, 23), (1, 9)]


def _centres(shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Cell-centre x (column) and y (row) coordinates, in cell units, of every cell."""
    rows, cols = shape
    y, x = np.mgrid[0:rows, 0:cols] + 0.5
    return x, y


@pytest.mark.parametrize("family", list(FAMILIES))
@pytest.mark.parametrize("shape", SHAPES)
def test_every_family_gives_valid_maps(family: str, shape: tuple[int, int]) -> None:
    for seed in range(3):
        relevance = random_relevance_map(shape, seed, family=family)
        assert relevance.shape == shape
        assert np.isfinite(relevance).all() and (relevance >= 0).all()
        assert relevance.sum() == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("family", list(FAMILIES))
def test_same_seed_same_map_other_seed_other_map(family: str) -> None:
    first = random_relevance_map((50, 70), 11, family=family)
    np.testing.assert_array_equal(first, random_relevance_map((50, 70), 11, family=family))
    assert not np.array_equal(first, random_relevance_map((50, 70), 12, family=family))
    a = random_relevance_map((50, 70), np.random.default_rng(4), family=family)
    b = random_relevance_map((50, 70), np.random.default_rng(4), family=family)
    np.testing.assert_array_equal(a, b)


def test_a_seed_mixes_the_family_name_except_for_blobs() -> None:
    plain = np.random.default_rng(7).uniform(size=4)
    np.testing.assert_array_equal(family_rng("blobs", 7).uniform(size=4), plain)
    draws = {name: tuple(family_rng(name, 7).uniform(size=4)) for name in FAMILIES}
    assert len(set(draws.values())) == len(FAMILIES)
    # Two families never share a seed's map, even where their generators overlap (mixture
    # draws blob maps from seeds of its own).
    maps = [random_relevance_map((40, 40), 7, family=name) for name in FAMILIES]
    assert all(not np.array_equal(a, b) for i, a in enumerate(maps) for b in maps[i + 1 :])


def test_roads_lie_within_their_buffers() -> None:
    """A cell has relevance exactly when its centre is within half a width of a polyline
    (shapely distances, up to the buffer's polygon approximation), and then the largest
    weight of those lines."""
    shape = (60, 140)
    for seed in range(3):
        relevance = random_relevance_map(shape, seed, family="roads")
        features = families.road_features(shape, family_rng("roads", seed))
        x, y = _centres(shape)
        distance = np.stack([shapely.distance(f.geometry, shapely.points(x, y)) for f in features])
        half = np.array([f.width / 2 for f in features])[:, None, None]
        weights = np.array([f.weight for f in features])[:, None, None]
        assert (distance[:, relevance > 0].min(axis=0) <= half.max() + 1e-9).all()
        within = distance < 0.99 * half
        clear = ~(np.abs(distance - half) < 0.02 * half).any(axis=0)  # far from every edge
        expected = np.where(within, weights, 0.0).max(axis=0)
        ours = relevance / relevance.max()  # weights are relative: the map sums to 1
        np.testing.assert_allclose(ours[clear], (expected / expected.max())[clear], rtol=1e-9)
        assert 0 < (relevance > 0).mean() < 0.6


def test_outlines_are_rings_not_filled_polygons() -> None:
    """Relevance lies within half a width of a polygon's boundary; deep inside a polygon,
    away from every boundary, there is none."""
    shape = (100, 100)
    x, y = _centres(shape)
    for seed in range(4):
        relevance = random_relevance_map(shape, seed, family="outlines")
        features = families.outline_features(shape, family_rng("outlines", seed))
        points = shapely.points(x, y)
        ring = np.stack([shapely.distance(f.geometry, points) for f in features])
        half = np.array([f.width / 2 for f in features])[:, None, None]
        assert (ring - half).min(axis=0)[relevance > 0].max() <= 1e-9
        deep = ((ring - half) > 1.0).all(axis=0)
        assert (relevance[deep] == 0).all()


def test_parcels_tile_the_map_and_are_piecewise_constant() -> None:
    shape = (60, 140)
    for seed in range(4):
        relevance = random_relevance_map(shape, seed, family="parcels")
        features = families.parcel_features(shape, family_rng("parcels", seed))
        areas = [f.geometry.area for f in features]
        assert sum(areas) == pytest.approx(shape[0] * shape[1])  # a partition of the map
        assert shapely.union_all([f.geometry for f in features]).area == pytest.approx(sum(areas))
        values = np.unique(relevance)
        assert len(values) <= len(features) + 1
        # Neighbours differ only across a parcel's edge: few cell pairs, for <= 20 parcels.
        assert np.mean(relevance[:, 1:] != relevance[:, :-1]) < 0.15
        for feature in features:  # one value per parcel, from its own weight
            inside = shapely.contains_xy(feature.geometry, *_centres(shape))
            if inside.any():
                assert len(np.unique(relevance[inside])) == 1
                assert ((relevance[inside] > 0) == (feature.weight > 0)).all()


def test_points_are_sparse_discs() -> None:
    shape = (100, 100)
    x, y = _centres(shape)
    for seed in range(5):
        relevance = random_relevance_map(shape, seed, family="points")
        features = families.point_features(shape, family_rng("points", seed))
        assert 3 <= len(features) <= 12
        assert 0 < (relevance > 0).mean() < 0.05
        near = np.zeros(shape, dtype=bool)
        for f in features:
            near |= np.hypot(x - f.geometry.x, y - f.geometry.y) <= f.width / 2 + 1e-9
        assert (relevance[~near] == 0).all()


def test_terrain_is_dense_and_smooth_at_the_cell_scale() -> None:
    shape = (100, 100)
    for seed in range(4):
        relevance = random_relevance_map(shape, seed, family="terrain")
        assert (relevance > 0).mean() > 0.99
        span = relevance.max() - relevance.min()
        assert np.abs(np.diff(relevance, axis=1)).mean() < 0.05 * span
        assert np.abs(np.diff(relevance, axis=0)).mean() < 0.05 * span
        # Multi-scale: coarse structure (the halves' means differ) and fine detail.
        coarse = relevance.reshape(10, 10, 10, 10).mean(axis=(1, 3))
        assert coarse.std() > 0.2 * relevance.std()


def test_a_mixture_is_the_weighted_sum_of_its_components() -> None:
    shape = (40, 60)
    for seed in range(4):
        parts = families.mixture_components(family_rng("mixture", seed))
        assert 2 <= len(parts) <= 3 and len({name for name, _, _ in parts}) == len(parts)
        assert sum(w for _, _, w in parts) == pytest.approx(1.0)
        total = sum(w * random_relevance_map(shape, s, family=name) for name, s, w in parts)
        np.testing.assert_allclose(
            random_relevance_map(shape, seed, family="mixture"), total / total.sum(), rtol=1e-12
        )


def test_rasters_come_from_the_sample_files_through_the_loader() -> None:
    from matplotlib import cbook

    photo = families.sample_raster("grace_hopper.jpg")
    path = cbook.get_sample_data("grace_hopper.jpg", asfileobj=False)
    np.testing.assert_array_equal(photo, load_relevance_map(path))
    assert photo.shape == (600, 512)
    assert families.sample_raster("s1045.ima.gz").shape == (256, 256)
    dem = families.sample_raster("jacksboro_fault_dem.npz")
    assert dem.shape == (344, 403) and dem.min() == 0.0  # shifted to >= 0
    chosen = {
        families.RASTERS[int(family_rng("rasters", s).integers(len(families.RASTERS)))]
        for s in range(20)
    }
    assert chosen == set(families.RASTERS)  # the seeds reach every raster


def test_rasters_without_matplotlib_name_it(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    families.sample_raster.cache_clear()
    try:
        with pytest.raises(RuntimeError, match="matplotlib"):
            random_relevance_map((20, 20), 0, family="rasters")
    finally:
        families.sample_raster.cache_clear()


@pytest.mark.parametrize("family", list(FAMILIES))
def test_the_k8_optimum_lies_in_the_documented_range(family: str) -> None:
    low, high = OPTIMUM_K8[family]
    config = EnvConfig()
    for seed in range(4):
        relevance = random_relevance_map(config.map_shape, seed, family=family)
        ctor = exact_optimum(relevance, 8, config=config, top=1).ctor
        assert low <= ctor <= high, (family, seed, ctor)


def test_a_bad_family_is_refused_by_name() -> None:
    with pytest.raises(ValueError, match=r"family must be one of \('blobs', 'roads'.*got 'lines'"):
        random_relevance_map((10, 10), 0, family="lines")
    with pytest.raises(ValueError, match="blobs"):
        random_relevance_map((10, 10), 0, family="roads", n_blobs=(1, 2))
    with pytest.raises(ValueError, match="family must be one of"):
        families.check_family(3)


def test_the_protocol_holds_out_rasters_a_geometric_family_and_every_mixture_of_them() -> None:
    """Every family is on one side; the held-out side has at least three, the real rasters
    and a shapely-built family among them; no training family draws a held-out one."""
    trained, held = set(families.TRAINING_FAMILIES), set(families.HELD_OUT_FAMILIES)
    assert trained | held == set(FAMILIES) and not trained & held
    assert len(held) >= 3 and "rasters" in held
    geometric = {"roads", "outlines", "parcels", "points"}
    assert held & geometric and trained & geometric
    if held & set(families.MIXABLE):
        assert "mixture" in held
