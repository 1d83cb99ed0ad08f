"""The numba backend against the numpy reference core: masks, footprints, CTOR, temporal
masks, observations and whole episodes (docs/design.md sections 2-7).

Masks, corners, states, temporal masks and observations must be equal bit for bit; sums
(observed relevance, CTOR, rewards, coverage score) to 1e-12.
"""

from __future__ import annotations

import math
import subprocess
import sys
import warnings

import numpy as np
import pytest

import swarm_patrol
import swarm_patrol.fast
from swarm_patrol.config import EnvConfig
from swarm_patrol.core.camera import footprint, polygon_area
from swarm_patrol.core.coverage import footprint_masks, observed_relevance, penalty
from swarm_patrol.core.kinematics import Lattice
from swarm_patrol.core.maps import random_relevance_map
from swarm_patrol.core.observation import crop_indices, crop_offsets, gather
from swarm_patrol.core.temporal import temporal_update
from swarm_patrol.fast.world import FastWorld

SUM_TOL = 1e-12

#: Geometry variants: square and non-square areas and maps, other K, finer and coarser
#: observation pixels, zero-width penalty ramps.
GEOMETRIES = {
    "default": dict(),
    "nonsquare": dict(width=120.0, height=80.0, map_shape=(40, 60)),
    "nonsquare-cells": dict(width=100.0, height=70.0, map_shape=(35, 50), lattice_size=16),
    "k8-fine-pixels": dict(lattice_size=8, obs_pixel=0.5, obs_size=32),
    "step-penalty": dict(k_corners=(64.0, 64.0, 512.0, 512.0), map_shape=(50, 50)),
    "coarse-pixels": dict(width=90.0, height=60.0, map_shape=(30, 45), obs_pixel=2.5),
}
GEOMETRY = pytest.mark.parametrize("geometry", list(GEOMETRIES.values()), ids=list(GEOMETRIES))


def random_states(config: EnvConfig, rng: np.random.Generator, n: int) -> np.ndarray:
    """``(n, 6)`` states: anywhere in the area (edges included), lattice z, psi, phi, f."""
    lattice = Lattice.from_config(config)
    k = config.lattice_size
    xy = rng.uniform(0, 1, (n, 2)) * [config.width, config.height]
    xy[: n // 10, 0] = rng.choice([0.0, config.width], n // 10)
    index = rng.integers(0, k, (n, 4))
    return np.column_stack(
        [xy, lattice.z[index[:, 0]], lattice.psi[index[:, 1]], lattice.phi[index[:, 2]],
         lattice.f[index[:, 3]]]
    )  # fmt: skip


def lattice_tie_states(config: EnvConfig, rng: np.random.Generator, n: int) -> np.ndarray:
    """Lattice states at nadir with psi a multiple of pi/4: edges often on cell centres."""
    lattice = Lattice.from_config(config)
    k = config.lattice_size
    cells = rng.integers(0, k, (n, 4))
    psi_steps = np.arange(0, k, max(k // 8, 1))
    return np.column_stack(
        [
            lattice.x[cells[:, 0]],
            lattice.y[cells[:, 1]],
            lattice.z[cells[:, 2]],
            lattice.psi[rng.choice(psi_steps, n)],
            np.full(n, math.pi / 2),
            lattice.f[cells[:, 3]],
        ]
    )


def loaded_world(config: EnvConfig, states: np.ndarray, relevance: np.ndarray):
    """One copy holding every state as a drone, loaded as at reset."""
    config = config.replace(n_drones=len(states), backend="numba")
    lattice = Lattice.from_config(config)
    world = FastWorld(config, lattice, 1)
    drones = swarm_patrol.core.DroneStates.from_array(states, lattice, config)
    obs = world.new_observations()
    world.load([0], [relevance], [drones.xy], [drones.index], obs)
    return world, obs[0]


@GEOMETRY
def test_footprints_masks_and_ctor_equal_the_reference(geometry: dict) -> None:
    config = EnvConfig(**geometry)
    rng = np.random.default_rng(0)
    states = np.concatenate(
        [random_states(config, rng, 1500), lattice_tie_states(config, rng, 500)]
    )
    relevance = random_relevance_map(config.map_shape, 1)
    world, _ = loaded_world(config, states, relevance)
    corners = footprint(states, config.sensor_width, config.sensor_height)
    np.testing.assert_array_equal(world.corners[0], corners)
    np.testing.assert_array_equal(world.states[0], states)
    area = polygon_area(corners)
    np.testing.assert_array_equal(world.values[0, :, 0], area)
    k = penalty(area, config.k_corners)
    np.testing.assert_array_equal(world.values[0, :, 1], k)
    masks = footprint_masks(corners, config.width, config.height, config.map_shape)
    fast = world.masks(0)
    bad = np.flatnonzero((fast != masks).any(axis=(1, 2)))
    assert bad.size == 0, f"{bad.size} masks differ, first state {states[bad[0]].tolist()}"
    assert masks.any(axis=(1, 2)).mean() > 0.5, "most footprints observe something"
    rho = observed_relevance(masks, relevance)
    np.testing.assert_allclose(world.values[0, :, 2], rho, rtol=0, atol=SUM_TOL)
    np.testing.assert_allclose(world.values[0, :, 3], k * rho, rtol=0, atol=SUM_TOL)


def test_masks_of_edges_exactly_on_cell_centres() -> None:
    """Nadir rectangles whose sides pass through cell centres keep those cells (tie rule)."""
    config = EnvConfig()
    lattice = Lattice.from_config(config)
    states = np.array(
        [[lattice.x[i], lattice.y[j], lattice.z[iz], lattice.psi[ip], math.pi / 2, lattice.f[jf]]
         for i in (0, 5, 16, 31) for j in (0, 9, 31) for iz in (0, 12, 31)
         for ip in range(0, 32, 4) for jf in (0, 15, 31)]
    )  # fmt: skip
    world, _ = loaded_world(config, states, random_relevance_map(config.map_shape, 0))
    corners = footprint(states, config.sensor_width, config.sensor_height)
    reference = footprint_masks(corners, config.width, config.height, config.map_shape)
    np.testing.assert_array_equal(world.masks(0), reference)


#: A lattice that puts footprint edges on cell centres (as in tests/core/test_coverage.py):
#: x, y, z and f on whole metres, 1 m cells, so half sides j + 1/2 occur at nadir.
TIE_PRONE = dict(
    width=31.0, height=62.0, map_shape=(62, 31), z_min=2.0, z_max=33.0, f_min=4.0, f_max=35.0
)


def tie_prone_states(rng: np.random.Generator, n: int) -> np.ndarray:
    """Nadir lattice states of :data:`TIE_PRONE`, psi a multiple of pi/4, half of them with
    (z, f) pairs whose half sides are j + 1/2 cells."""
    lattice = Lattice.from_config(EnvConfig(**TIE_PRONE))
    pairs = np.array([[5, 8], [10, 16], [15, 24], [25, 32], [20, 32], [5, 24], [15, 32]])
    zf = np.where(
        (rng.random(n) < 0.5)[:, None],
        pairs[rng.integers(0, len(pairs), n)],
        np.column_stack([lattice.z[rng.integers(0, 32, n)], lattice.f[rng.integers(0, 32, n)]]),
    )
    return np.column_stack(
        [
            lattice.x[rng.integers(0, 32, n)],
            lattice.y[rng.integers(0, 32, n)],
            zf[:, 0],
            lattice.psi[4 * rng.integers(0, 8, n)],
            np.full(n, math.pi / 2),
            zf[:, 1],
        ]
    )


def test_masks_where_the_tie_rule_decides(monkeypatch) -> None:
    """On a lattice whose edges run through cell centres the masks are still the
    reference's, and those ties matter: without the tolerance the reference would differ."""
    config = EnvConfig(**TIE_PRONE)
    states = tie_prone_states(np.random.default_rng(7), 600)
    world, _ = loaded_world(config, states, random_relevance_map(config.map_shape, 0))
    corners = footprint(states, config.sensor_width, config.sensor_height)
    reference = footprint_masks(corners, config.width, config.height, config.map_shape)
    np.testing.assert_array_equal(world.masks(0), reference)
    monkeypatch.setattr(swarm_patrol.core.coverage, "TIE_TOLERANCE", 0.0)
    untolerant = footprint_masks(corners, config.width, config.height, config.map_shape)
    assert (untolerant != reference).sum() > 50


@GEOMETRY
@pytest.mark.parametrize("others", [False, True])
@pytest.mark.parametrize("base", [False, True])
def test_observations_equal_the_reference(geometry: dict, others: bool, base: bool) -> None:
    config = EnvConfig(**geometry, observe_others=others, observe_base=base)
    rng = np.random.default_rng(1)
    states = np.concatenate([random_states(config, rng, 40), lattice_tie_states(config, rng, 24)])
    relevance = random_relevance_map(config.map_shape, 2)
    _, obs = loaded_world(config, states, relevance)
    corners = footprint(states, config.sensor_width, config.sensor_height)
    masks = footprint_masks(corners, config.width, config.height, config.map_shape)
    offsets = crop_offsets(config.obs_size, config.pixel_size)
    index, inside = crop_indices(
        states[:, :2], states[:, 3], offsets, config.width, config.height, config.map_shape
    )
    size = config.obs_size
    np.testing.assert_array_equal(
        obs[:, 0].reshape(len(states), -1),
        gather(relevance / relevance.max(), index, inside).astype(np.float32),
    )
    np.testing.assert_array_equal(
        obs[:, 1].reshape(len(states), -1), gather(masks, index, inside).astype(np.float32)
    )
    if others:
        union = (masks.sum(axis=0)[None] - masks) > 0
        np.testing.assert_array_equal(
            obs[:, 2].reshape(len(states), -1), gather(union, index, inside).astype(np.float32)
        )
    if base:
        np.testing.assert_array_equal(
            obs[:, config.base_channel].reshape(len(states), -1),
            gather(relevance / relevance.max(), index, inside).astype(np.float32),
        )
    assert obs.shape == (len(states), config.n_channels, size, size)


@pytest.mark.parametrize("rule", ["resolution", "paper"])
@pytest.mark.parametrize("geometry", [dict(), GEOMETRIES["nonsquare"]], ids=["square", "ns"])
def test_temporal_update_equals_the_reference(rule: str, geometry: dict) -> None:
    """From random masks S: the update of the kernel is the reference's, bit for bit."""
    config = EnvConfig(
        **geometry, mode="dynamic", temporal_update=rule, mask_floor=0.15, mask_recovery=0.03
    )
    rng = np.random.default_rng(3)
    states = np.concatenate([random_states(config, rng, 6), lattice_tie_states(config, rng, 6)])
    relevance = random_relevance_map(config.map_shape, 4)
    world, _ = loaded_world(config, states, relevance)
    obs = world.new_observations()
    for step in range(5):
        before = rng.uniform(config.mask_floor, 1.0, config.map_shape)
        before[rng.uniform(size=before.shape) < 0.2] = 1.0
        world.mask[0] = before
        world.step(rng.integers(0, 12, (1, len(states))), obs)
        masks, k = world.masks(0), world.values[0, :, 1]
        expected = temporal_update(
            before, masks, k, floor=config.mask_floor, recovery=config.mask_recovery, rule=rule
        )
        np.testing.assert_array_equal(world.mask[0], expected, err_msg=f"step {step}")
        np.testing.assert_array_equal(obs[0, :, 0].max() <= 1.0, True)
        score = float(np.sum(relevance * expected) / np.sum(relevance))
        assert world.score[0] == pytest.approx(score, abs=SUM_TOL)


#: Episode configurations: the API table of tests/test_env_api.py and the options that
#: change the step (separation, difference reward, paper rule, reward scale).
EPISODES = {
    "n1-static": dict(n_drones=1),
    "n2-dynamic-map-families": dict(
        n_drones=2, mode="dynamic", map_shape=(40, 60), width=120.0, height=80.0,
        map_family=("roads", "points", "terrain"),
    ),
    "n1-dynamic-nonsquare": dict(
        n_drones=1, mode="dynamic", width=120.0, height=80.0, map_shape=(40, 60)
    ),
    "n3-static-others-nonsquare": dict(
        n_drones=3, width=90.0, height=60.0, map_shape=(30, 45), observe_others=True
    ),
    "n3-dynamic-paper": dict(n_drones=3, mode="dynamic", temporal_update="paper"),
    "n8-dynamic-others": dict(
        n_drones=8, mode="dynamic", width=100.0, height=70.0, map_shape=(35, 50),
        observe_others=True, reward_scale=100.0,
    ),
    "n8-difference-separation": dict(
        n_drones=8, map_shape=(50, 50), reward="difference", min_separation=3.0
    ),
    "n5-dynamic-difference-separation": dict(
        n_drones=5, mode="dynamic", reward="difference", min_separation=12.0, lattice_size=16
    ),
    "n4-fine-pixels": dict(n_drones=4, mode="dynamic", obs_pixel=0.5, obs_size=48),
    "n3-dynamic-base-others-camera": dict(
        n_drones=3, mode="dynamic", width=90.0, height=60.0, map_shape=(30, 45),
        observe_others=True, observe_base=True, observe_camera=True,
    ),
    "n1-dynamic-base": dict(n_drones=1, mode="dynamic", observe_base=True),
    "n2-dynamic-mean-pixels-base": dict(
        n_drones=2, mode="dynamic", obs_sampling="mean", obs_pixel=3.125, observe_base=True,
        map_family="points",
    ),
    "n1-mean-pixels-nonsquare-cells": dict(
        width=90.0, height=60.0, map_shape=(40, 30), obs_sampling="mean", obs_pixel=5.0,
        map_family="roads",
    ),
    "n3-best-reward-camera": dict(
        n_drones=3, reward="best", observe_best=True, observe_camera=True, reward_scale=100.0
    ),
    "n4-coverage-reward": dict(
        n_drones=4, mode="dynamic", reward="coverage", observe_base=True, reward_scale=100.0
    ),
    "n2-coverage-reward-paper": dict(
        n_drones=2, mode="dynamic", reward="coverage", temporal_update="paper"
    ),
}  # fmt: skip


def assert_same_step(a: tuple, b: tuple, where: str) -> None:
    """Two envs' step (or reset) outputs: exact where discrete, to SUM_TOL for sums."""
    obs_a, obs_b = a[0], b[0]
    infos_a, infos_b = a[-1], b[-1]
    assert obs_a.keys() == obs_b.keys()
    for agent in obs_a:
        np.testing.assert_array_equal(obs_a[agent], obs_b[agent], err_msg=where)
    for agent, info in infos_a.items():
        other = infos_b[agent]
        assert info.keys() == other.keys()
        np.testing.assert_array_equal(info["state"], other["state"], err_msg=where)
        np.testing.assert_array_equal(info["footprint"], other["footprint"], err_msg=where)
        assert info["blocked"] is other["blocked"], where
        assert info["action_mask"].dtype == other["action_mask"].dtype == np.int8
        np.testing.assert_array_equal(info["action_mask"], other["action_mask"], err_msg=where)
        for key in ("footprint_area", "k", "observed_relevance", "ctor", "coverage_score"):
            assert type(other[key]) is float
            assert info[key] == pytest.approx(other[key], rel=0, abs=SUM_TOL), (where, key)
    if len(a) == 5:
        assert a[1].keys() == b[1].keys()
        for agent, reward in a[1].items():
            assert type(b[1][agent]) is float
            assert reward == pytest.approx(b[1][agent], rel=0, abs=SUM_TOL), where
        assert a[2] == b[2] and a[3] == b[3], where


@pytest.mark.parametrize("kwargs", list(EPISODES.values()), ids=list(EPISODES))
def test_episodes_equal_the_reference(kwargs: dict) -> None:
    """Same seeds and actions: the two backends agree at every step of two episodes."""
    envs = [
        swarm_patrol.parallel_env(max_cycles=60, backend=backend, **kwargs)
        for backend in ("numpy", "numba")
    ]
    rng = np.random.default_rng(7)
    for episode in range(2):
        first = [env.reset(seed=11 if episode == 0 else None) for env in envs]
        assert_same_step(*first, f"reset {episode}")
        step = 0
        while envs[0].agents:
            actions = {a: int(rng.integers(12)) for a in envs[0].agents}
            results = [env.step(actions) for env in envs]
            where = f"episode {episode} step {step}"
            assert_same_step(*results, where)
            np.testing.assert_array_equal(
                envs[0].temporal_mask, envs[1].temporal_mask, err_msg=where
            )
            np.testing.assert_array_equal(envs[0].state(), envs[1].state(), err_msg=where)
            step += 1
        assert not envs[1].agents


@pytest.mark.parametrize("geometry", [dict(), TIE_PRONE], ids=["default", "tie-prone"])
def test_episodes_from_lattice_tie_states(geometry: dict) -> None:
    """Starts with edges on cell centres, moving along the axes and diagonals."""
    states = tie_prone_states(np.random.default_rng(5), 6)
    if not geometry:
        states = lattice_tie_states(EnvConfig(), np.random.default_rng(5), 6)
    envs = [
        swarm_patrol.parallel_env(n_drones=6, mode="dynamic", max_cycles=40, backend=b, **geometry)
        for b in ("numpy", "numba")
    ]
    results = [env.reset(seed=0, options={"states": states}) for env in envs]
    assert_same_step(*results, "reset")
    rng = np.random.default_rng(0)
    for step in range(40):
        # Moves and zooms only: psi stays a multiple of pi/4, phi stays at nadir.
        actions = {a: int(rng.choice([0, 1, 2, 3, 4, 5, 10, 11])) for a in envs[0].agents}
        results = [env.step(actions) for env in envs]
        assert_same_step(*results, f"step {step}")


def test_views_of_past_masks_stay_as_they_were() -> None:
    """As with the reference, a temporal_mask view does not change under later steps."""
    env = swarm_patrol.parallel_env(mode="dynamic", backend="numba")
    env.reset(seed=0)
    env.step({"drone_0": 0})
    view = env.temporal_mask
    kept = view.copy()
    for _ in range(3):
        env.step({"drone_0": 0})
    np.testing.assert_array_equal(view, kept)
    env.reset(seed=1)
    np.testing.assert_array_equal(view, kept)


def test_backend_option_is_validated_and_recorded() -> None:
    with pytest.raises(ValueError, match="backend"):
        EnvConfig(backend="jax")
    config = EnvConfig(backend="numpy")
    assert EnvConfig.from_json(config.to_json()) == config
    assert swarm_patrol.parallel_env(backend="numpy").backend == "numpy"
    assert swarm_patrol.parallel_env().backend == "numba"


def test_missing_numba_falls_back_to_numpy_with_one_warning(monkeypatch) -> None:
    monkeypatch.setattr(swarm_patrol.fast, "numba_available", lambda: False)
    swarm_patrol.fast._warn_fallback.cache_clear()
    with pytest.warns(RuntimeWarning, match="numba is not installed"):
        env = swarm_patrol.parallel_env()
    assert env.backend == "numpy" and env.config.backend == "numba"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        swarm_patrol.parallel_env()  # warned once already
    env.reset(seed=0)
    env.step({"drone_0": 3})


def test_import_does_not_load_numba() -> None:
    """numba (and its compile cache) load only when a numba env is built."""
    code = (
        "import sys, swarm_patrol; assert 'numba' not in sys.modules; "
        "swarm_patrol.parallel_env(backend='numpy').reset(seed=0); "
        "assert 'numba' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_batched_copies_draw_the_maps_of_single_envs(backend: str) -> None:
    """BatchedSwarmPatrol draws each copy's map of its families as SwarmPatrolEnv does."""
    from swarm_patrol.vector import BatchedSwarmPatrol

    kwargs = dict(map_shape=(30, 40), map_family=("parcels", "rasters", "mixture"))
    config = EnvConfig(backend=backend, **kwargs)
    batch = BatchedSwarmPatrol(3, config=config, threads=1)
    batch.reset(seed=20)
    for e in range(3):
        env = swarm_patrol.parallel_env(backend=backend, **kwargs)
        env.reset(seed=20 + e)
        np.testing.assert_array_equal(batch.relevance_maps[e], env.relevance_map)
    batch.close()
