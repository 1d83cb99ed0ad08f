"""Behaviour of the environment against values computed independently of its step code."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

import swarm_patrol
from swarm_patrol.core import Action, random_relevance_map

#: Every test here runs under both backends (tests/conftest.py).
pytestmark = pytest.mark.usefixtures("backend")

K = 32
NADIR = math.pi / 2


def shapely_footprint(env, state: np.ndarray) -> shapely.Polygon:
    return shapely.Polygon(
        swarm_patrol.core.footprint(state, env.config.sensor_width, env.config.sensor_height)
    )


def shapely_cells(env, state: np.ndarray) -> np.ndarray:
    """``(m, n)`` bool: the cells whose centres a state's footprint polygon covers (shapely)."""
    rows, cols = env.config.map_shape
    xs = (np.arange(cols) + 0.5) * env.config.width / cols
    ys = (np.arange(rows) + 0.5) * env.config.height / rows
    gx, gy = np.meshgrid(xs, ys)
    return shapely.covers(shapely_footprint(env, state).buffer(1e-7), shapely.points(gx, gy))


def shapely_ctor(env, state: np.ndarray, relevance: np.ndarray) -> float:
    """CTOR of a state by shapely: footprint polygon, cell centres inside it, k of its area."""
    a0, a1, a2, a3 = env.config.k_corners
    area = shapely_footprint(env, state).area
    k = float(np.interp(area, [a0, a1, a2, a3], [0, 1, 1, 0], left=0, right=0))
    return k * float(relevance[shapely_cells(env, state)].sum())


@pytest.mark.parametrize("mode", ["static", "dynamic"])
def test_reward_is_ctor_difference_on_the_map_before_the_update(mode: str) -> None:
    env = swarm_patrol.parallel_env(n_drones=3, mode=mode, reward_scale=100.0, max_cycles=40)
    env.reset(seed=5)
    rng = np.random.default_rng(0)
    while env.agents:
        before_map = np.array(env.dynamic_map)
        before = env.drone_states
        actions = {a: int(rng.integers(12)) for a in env.agents}
        _, rewards, _, _, infos = env.step(actions)
        after = env.drone_states
        for i, agent in enumerate(env.possible_agents):
            expected = shapely_ctor(env, after[i], before_map) - shapely_ctor(
                env, before[i], before_map
            )
            assert rewards[agent] == pytest.approx(100.0 * expected, abs=1e-9)
            assert infos[agent]["ctor"] == pytest.approx(
                shapely_ctor(env, after[i], before_map), abs=1e-12
            )


def test_static_reward_is_change_of_info_ctor() -> None:
    env = swarm_patrol.parallel_env(n_drones=2, max_cycles=50, reward_scale=3.0)
    _, infos = env.reset(seed=2)
    while env.agents:
        previous = {a: infos[a]["ctor"] for a in infos}
        _, rewards, _, _, infos = env.step({a: env.action_space(a).sample() for a in env.agents})
        for agent, reward in rewards.items():
            assert reward == pytest.approx(3.0 * (infos[agent]["ctor"] - previous[agent]))


def nadir_state(x: float, y: float, iz: int, ipsi: int = 0, i_f: int = 0) -> list[float]:
    z = np.linspace(2, 30, K)[iz]
    f = np.linspace(4, 12, K)[i_f]
    return [x, y, z, ipsi * 2 * math.pi / K, NADIR, f]


@pytest.mark.parametrize("rule", ["resolution", "paper"])
def test_temporal_mask_with_overlapping_drones(rule: str) -> None:
    """Three drones at nadir, two overlapping; TiltDown is blocked at nadir, so nobody moves.

    The expected mask is built from shapely footprints: observed cells take the rule's
    value with the best k among the drones that see them, the others recover.
    """
    x = np.linspace(0, 100, K)
    states = np.array(
        [nadir_state(x[10], x[10], 6), nadir_state(x[12], x[11], 9), nadir_state(x[25], x[25], 30)]
    )
    env = swarm_patrol.parallel_env(
        n_drones=3, mode="dynamic", temporal_update=rule, mask_floor=0.2, mask_recovery=0.05
    )
    env.reset(seed=0, options={"states": states})
    tilt_down = {a: int(Action.TILT_DOWN) for a in env.agents}
    rows = cols = 100
    gx, gy = np.meshgrid(np.arange(cols) + 0.5, np.arange(rows) + 0.5)
    points = shapely.points(gx, gy)
    expected = np.ones((rows, cols))
    for step in range(3):
        _, _, _, _, infos = env.step(tilt_down)
        assert all(info["blocked"] for info in infos.values())
        best_k = np.zeros((rows, cols))
        seen = np.zeros((rows, cols), bool)
        for info in infos.values():
            polygon = shapely.Polygon(info["footprint"]).buffer(1e-7)
            inside = shapely.covers(polygon, points)
            seen |= inside
            best_k = np.where(inside, np.maximum(best_k, info["k"]), best_k)
        recovered = np.minimum(1.0, expected + 0.05)
        if rule == "paper":
            expected = np.where(seen, 0.2, recovered)
        else:
            expected = np.where(best_k > 0, expected - best_k * (expected - 0.2), recovered)
        np.testing.assert_allclose(env.temporal_mask, expected, atol=1e-12, err_msg=f"step {step}")
    # The drones overlap and have different k: the test exercises the max.
    ks = [info["k"] for info in infos.values()]
    assert len(set(np.round(ks, 6))) >= 2
    # The high drone's footprint is far above a3: k = 0.
    assert ks[2] == 0.0
    score = infos["drone_0"]["coverage_score"]
    assert score == pytest.approx(float((env.relevance_map * expected).sum()))


def test_static_mode_never_changes_the_map() -> None:
    env = swarm_patrol.parallel_env(n_drones=2, max_cycles=30)
    env.reset(seed=1)
    while env.agents:
        _, _, _, _, infos = env.step({a: env.action_space(a).sample() for a in env.agents})
        assert np.all(env.temporal_mask == 1.0)
        assert infos["drone_0"]["coverage_score"] == 1.0


def test_same_seed_same_trajectory_and_new_map_each_reset() -> None:
    def run(seed: int) -> list:
        env = swarm_patrol.parallel_env(n_drones=3, mode="dynamic", max_cycles=30)
        obs, infos = env.reset(seed=seed)
        out = [np.array(env.relevance_map)]
        rng = np.random.default_rng(seed)
        while env.agents:
            obs, rewards, _, _, infos = env.step({a: int(rng.integers(12)) for a in env.agents})
            out.append((obs["drone_2"].copy(), rewards, infos["drone_1"]["state"]))
        return out

    first, second, other = run(4), run(4), run(5)
    np.testing.assert_array_equal(first[0], second[0])
    for a, b in zip(first[1:], second[1:], strict=True):
        np.testing.assert_array_equal(a[0], b[0])
        assert a[1] == b[1]
        np.testing.assert_array_equal(a[2], b[2])
    assert not np.array_equal(first[0], other[0])

    env = swarm_patrol.parallel_env()
    env.reset(seed=0)
    map_a = np.array(env.relevance_map)
    env.reset()
    assert not np.array_equal(map_a, env.relevance_map), "a new random map at each reset"


def test_reset_options_map_seed_and_relevance_map(tmp_path) -> None:
    env = swarm_patrol.parallel_env(map_shape=(40, 60), width=90.0, height=60.0)
    env.reset(seed=0, options={"map_seed": 17})
    np.testing.assert_array_equal(env.relevance_map, random_relevance_map((40, 60), 17))
    custom = np.zeros((40, 60))
    custom[3, 4] = 2.0
    env.reset(options={"relevance_map": custom})
    assert env.relevance_map[3, 4] == 1.0
    with pytest.raises(ValueError, match="shape"):
        env.reset(options={"relevance_map": np.ones((10, 10))})
    path = tmp_path / "map.npy"
    np.save(path, custom)
    fixed = swarm_patrol.parallel_env(relevance_map=path)
    fixed.reset(seed=1)
    assert fixed.config.map_shape == (40, 60)
    assert fixed.relevance_map[3, 4] == 1.0


def test_map_family_draws_maps_of_that_family() -> None:
    """One family: the reset draws its map from the episode's generator as the blobs did,
    with no extra draw; several: one draw picks the family, then the map."""
    from gymnasium.utils import seeding

    shape = (30, 45)
    env = swarm_patrol.parallel_env(map_shape=shape, map_family="outlines")
    env.reset(seed=4)
    rng = seeding.np_random(4)[0]
    np.testing.assert_array_equal(
        env.relevance_map, random_relevance_map(shape, rng, family="outlines")
    )
    families = ("roads", "parcels", "points")
    env = swarm_patrol.parallel_env(map_shape=shape, map_family=list(families))
    assert env.config.map_family == families
    seen = set()
    for seed in range(8):
        env.reset(seed=seed)
        rng = seeding.np_random(seed)[0]
        family = families[int(rng.integers(3))]
        seen.add(family)
        np.testing.assert_array_equal(
            env.relevance_map, random_relevance_map(shape, rng, family=family)
        )
    assert len(seen) > 1
    env.reset(seed=0, options={"map_seed": 5, "map_family": "terrain"})
    np.testing.assert_array_equal(
        env.relevance_map, random_relevance_map(shape, 5, family="terrain")
    )
    with pytest.raises(ValueError, match=r"options\['map_family'\].*'lakes'"):
        env.reset(options={"map_seed": 5, "map_family": "lakes"})


def test_default_map_family_leaves_episodes_as_they_were() -> None:
    """map_family='blobs' (the default) draws exactly what an env without it drew."""
    from gymnasium.utils import seeding

    env = swarm_patrol.parallel_env(map_shape=(20, 30))
    _, infos = env.reset(seed=9)
    rng = seeding.np_random(9)[0]
    np.testing.assert_array_equal(env.relevance_map, random_relevance_map((20, 30), rng))
    # The states come next from the same generator: nothing was drawn in between.
    lattice = swarm_patrol.core.Lattice.from_config(env.config)
    states = swarm_patrol.core.DroneStates.random(1, lattice, rng).as_array(lattice)
    np.testing.assert_array_equal(infos["drone_0"]["state"], states[0])


def test_options_states_and_their_errors() -> None:
    env = swarm_patrol.parallel_env(n_drones=2)
    states = np.array([nadir_state(0.0, 100.0, 3), nadir_state(50.0, 50.0, 31, ipsi=31)])
    _, infos = env.reset(seed=0, options={"states": states})
    np.testing.assert_allclose(infos["drone_1"]["state"], states[1])
    with pytest.raises(ValueError, match=r"hold 2"):
        env.reset(options={"states": states[:1]})
    bad = states.copy()
    bad[0, 2] = 2.5  # not a lattice altitude
    with pytest.raises(ValueError, match="z must take lattice values"):
        env.reset(options={"states": bad})
    bad = states.copy()
    bad[1, 0] = 101.0
    with pytest.raises(ValueError, match="x must be in"):
        env.reset(options={"states": bad})


def test_observation_of_a_nadir_footprint() -> None:
    """At nadir and psi = 0 the own-footprint channel is the footprint rectangle, centred.

    z = 2 + 28 * 12/31, f = 4: the rectangle is s_h z/f along the heading (rows) by
    s_w z/f across it (columns), one pixel per 1 m cell.
    """
    x = np.linspace(0, 100, K)
    env = swarm_patrol.parallel_env()
    state = nadir_state(x[15], x[16], 12)
    obs, _ = env.reset(seed=0, options={"states": np.array([state])})
    channel = obs["drone_0"][1]
    rows = np.flatnonzero(channel.any(axis=1))
    cols = np.flatnonzero(channel.any(axis=0))
    z = state[2]
    along, across = 4.8 * z / 4.0, 6.4 * z / 4.0
    assert abs(len(rows) - along) <= 1 and abs(len(cols) - across) <= 1
    assert abs((rows.min() + rows.max()) / 2 - 31.5) <= 1
    assert abs((cols.min() + cols.max()) / 2 - 31.5) <= 1
    # Channel 0 is the map scaled by its maximum: the brightest cell in view is <= 1.
    assert 0.0 <= obs["drone_0"][0].min() and obs["drone_0"][0].max() <= 1.0


def test_observation_is_heading_aligned() -> None:
    """A single bright cell ahead of the drone shows in the rows above the centre."""
    relevance = np.full((100, 100), 1e-3)
    relevance[50, 70] = 1.0  # the cell around (x, y) = (70.5, 50.5)
    for ipsi, (dx, dy) in {0: (0, 0), 8: (20, -20), 16: (40, 0), 24: (20, 20)}.items():
        # Place the drone 20 m behind the cell along heading ipsi * 2pi/32.
        x, y = 50.5 + dx, 50.5 + dy
        state = [x, y, 10.0, ipsi * 2 * math.pi / K, NADIR, 4.0]
        env = swarm_patrol.parallel_env(relevance_map=relevance, z_min=10.0, z_max=40.0)
        obs, _ = env.reset(options={"states": np.array([state])})
        bright = np.argwhere(obs["drone_0"][0] == 1.0)
        assert len(bright) == 1, ipsi
        row, col = bright[0]
        assert 31.5 - row == pytest.approx(20.0, abs=0.5), ipsi
        assert col - 31.5 == pytest.approx(0.0, abs=0.5), ipsi


def test_camera_channels_show_altitude_tilt_and_focal_length() -> None:
    """observe_camera: three constant channels after the others, each the parameter's
    place in its range, (v - min) / (max - min), computed here from the info state."""
    env = swarm_patrol.parallel_env(n_drones=2, observe_others=True, observe_camera=True)
    cfg = env.config
    ranges = [(cfg.z_min, cfg.z_max), (cfg.phi_min, NADIR), (cfg.f_min, cfg.f_max)]
    obs, infos = env.reset(seed=3)
    for action in [None, Action.MOVE_UP, Action.TILT_UP, Action.ZOOM_IN, Action.MOVE_DOWN]:
        if action is not None:
            obs, _, _, _, infos = env.step({a: int(action) for a in env.agents})
        for agent in env.agents:
            o, state = obs[agent], infos[agent]["state"]
            assert o.shape == (6, 64, 64)
            for channel, value, (lo, hi) in zip(o[3:], state[[2, 4, 5]], ranges, strict=True):
                assert np.all(channel == channel[0, 0])
                assert channel[0, 0] == pytest.approx((value - lo) / (hi - lo), abs=1e-6)
    plain = swarm_patrol.parallel_env(n_drones=2, observe_others=True)
    assert plain.observation_space("drone_0").shape == (3, 64, 64)
    assert env.observation_space("drone_0").shape == (6, 64, 64)


def test_base_channel_is_the_map_a_depleted_cell_recovers_to() -> None:
    """observe_base: the crop of R / max(R) after the others' footprints. At reset (S = 1)
    it equals channel 0; after the drones deplete cells it is still the crop of R (read
    here as channel 0 of a static env on the same map and states), channel 0 lies below
    it and falls short by more than 0.02 on depleted pixels."""
    env = swarm_patrol.parallel_env(
        n_drones=2,
        mode="dynamic",
        observe_others=True,
        observe_base=True,
        observe_camera=True,
        obs_pixel=2.0,  # a crop of 128 m: from near the middle, the whole 100 m map
    )
    assert env.config.base_channel == 3 and env.config.camera_channel == 4
    obs, _ = env.reset(seed=5)
    for agent in env.agents:
        np.testing.assert_array_equal(obs[agent][3], obs[agent][0])
        assert obs[agent][3].max() > 0.0
    for _ in range(6):
        obs, _, _, _, _ = env.step({a: int(Action.MOVE_FORWARD) for a in env.agents})
    assert env.temporal_mask.min() < 0.6  # the drones have depleted cells
    static = swarm_patrol.parallel_env(
        n_drones=2, observe_others=True, observe_camera=True, obs_pixel=2.0
    )
    still, _ = static.reset(
        seed=5, options={"relevance_map": env.relevance_map, "states": env.drone_states}
    )
    depleted = 0
    for agent in env.agents:
        o = obs[agent]
        np.testing.assert_array_equal(o[3], still[agent][0])
        assert np.all(o[0] <= o[3] + 1e-6)
        depleted += int((o[3] - o[0] > 0.02).sum())
        np.testing.assert_array_equal(np.delete(o, 3, axis=0)[3:], still[agent][3:])
    assert depleted > 20


def test_difference_reward() -> None:
    """Two drones on the same state: neither gets credit for cells both see."""
    x = np.linspace(0, 100, K)
    same = np.array([nadir_state(x[15], x[15], 10), nadir_state(x[15], x[15], 10)])
    env = swarm_patrol.parallel_env(n_drones=2, reward="difference")
    env.reset(seed=0, options={"states": same})
    # drone_0 moves away (gains the whole footprint), drone_1 stays (blocked tilt).
    _, rewards, _, _, infos = env.step({"drone_0": 0, "drone_1": int(Action.TILT_DOWN)})
    assert infos["drone_1"]["blocked"]
    individual = swarm_patrol.parallel_env(n_drones=2)
    individual.reset(seed=0, options={"states": same})
    _, base, _, _, _ = individual.step({"drone_0": 0, "drone_1": int(Action.TILT_DOWN)})
    assert base["drone_1"] == 0.0
    assert rewards["drone_1"] > 0.0  # its cells are no longer shared
    assert rewards["drone_0"] > 0.0
    # Far apart, the difference reward equals the individual one.
    apart = np.array([nadir_state(x[5], x[5], 10), nadir_state(x[25], x[25], 10)])
    for e in (env, individual):
        e.reset(seed=0, options={"states": apart})
    acts = {"drone_0": 2, "drone_1": 3}
    r_diff = env.step(acts)[1]
    r_ind = individual.step(acts)[1]
    assert r_diff == pytest.approx(r_ind)


@pytest.mark.parametrize("rule", ["resolution", "paper"])
def test_coverage_reward_shares_out_the_drop_of_the_coverage_score(rule: str) -> None:
    """reward="coverage": an observed cell's drop R (S_t - S_{t+1}) / sum(R) goes in equal
    parts to the drones that see it, the unobserved cells' (their recovery) in equal parts
    to all; the rewards sum to scale x (S_t - S_{t+1}). Cells by shapely, maps before and
    after from the env's public arrays."""
    env = swarm_patrol.parallel_env(
        n_drones=3, mode="dynamic", reward="coverage", reward_scale=100.0, max_cycles=60,
        temporal_update=rule,
    )  # fmt: skip
    _, infos = env.reset(seed=5)
    relevance = env.relevance_map
    score = infos["drone_0"]["coverage_score"]
    assert score == 1.0
    rng = np.random.default_rng(3)
    shared = 0
    while env.agents:
        before = np.array(env.dynamic_map)
        actions = {a: int(rng.integers(12)) for a in env.agents}
        _, rewards, _, _, infos = env.step(actions)
        drop = (before - env.dynamic_map) / relevance.sum()
        cells = np.array([shapely_cells(env, s) for s in env.drone_states])
        count = cells.sum(axis=0)
        shared += int((count > 1).sum())
        rest = drop[count == 0].sum() / 3
        for i, agent in enumerate(env.possible_agents):
            own = (drop[cells[i]] / count[cells[i]]).sum()
            assert rewards[agent] == pytest.approx(100.0 * (own + rest), abs=1e-9)
        new_score = infos["drone_0"]["coverage_score"]
        assert sum(rewards.values()) == pytest.approx(100.0 * (score - new_score), abs=1e-9)
        score = new_score
    assert shared > 0  # some steps had cells seen by two drones


def test_coverage_reward_of_one_drone_is_the_drop_of_the_score() -> None:
    env = swarm_patrol.parallel_env(mode="dynamic", reward="coverage", max_cycles=100)
    _, infos = env.reset(seed=1)
    score, rewards_seen = 1.0, []
    rng = np.random.default_rng(0)
    while env.agents:
        _, rewards, _, _, infos = env.step({"drone_0": int(rng.integers(12))})
        new_score = infos["drone_0"]["coverage_score"]
        assert rewards["drone_0"] == pytest.approx(score - new_score, abs=1e-12)
        rewards_seen.append(rewards["drone_0"])
        score = new_score
    assert min(rewards_seen) < 0.0 < max(rewards_seen)  # recovery can outweigh what is seen


def test_coverage_reward_is_dynamic_only() -> None:
    with pytest.raises(ValueError, match="reward='coverage' needs mode='dynamic'"):
        swarm_patrol.parallel_env(reward="coverage")


def test_min_separation_holds_over_an_episode() -> None:
    env = swarm_patrol.parallel_env(n_drones=8, min_separation=12.0, max_cycles=200)
    env.reset(seed=3)
    rng = np.random.default_rng(1)
    while env.agents:
        pos = env.drone_states[:, :3]
        dist = np.linalg.norm(pos[:, None] - pos[None], axis=-1) + np.eye(8) * 1e9
        assert dist.min() >= 12.0 - 1e-9
        env.step({a: int(rng.integers(6)) for a in env.agents})
    with pytest.raises(ValueError, match="min_separation"):
        swarm_patrol.parallel_env(n_drones=50, min_separation=60.0).reset(seed=0)


@pytest.mark.parametrize(
    ("action", "error", "match"),
    [
        (12, ValueError, r"\[0, 12\)"),
        (-1, ValueError, r"\[0, 12\)"),
        (2.0, TypeError, "int"),
        ("3", TypeError, "int"),
        (True, TypeError, "int"),
        (None, TypeError, "int"),
        (np.array([1, 2]), TypeError, "int"),
    ],
)
def test_bad_actions(action, error, match) -> None:
    env = swarm_patrol.parallel_env(n_drones=2)
    env.reset(seed=0)
    with pytest.raises(error, match=match):
        env.step({"drone_0": 0, "drone_1": action})


def test_numpy_integer_actions_are_accepted() -> None:
    env = swarm_patrol.parallel_env(n_drones=2)
    env.reset(seed=0)
    env.step({"drone_0": np.int64(3), "drone_1": np.array(4)})


def test_missing_extra_agents_and_step_after_end() -> None:
    env = swarm_patrol.parallel_env(n_drones=2, max_cycles=1)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="missing \\['drone_1'\\]"):
        env.step({"drone_0": 0})
    with pytest.raises(ValueError, match="unexpected \\['drone_7'\\]"):
        env.step({"drone_0": 0, "drone_1": 0, "drone_7": 0})
    with pytest.raises(TypeError, match="dict"):
        env.step([0, 0])
    env.step({"drone_0": 0, "drone_1": 0})
    assert env.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        (dict(n_drones=0), ValueError, "n_drones"),
        (dict(z_min=30.0, z_max=2.0), ValueError, "z_min"),
        (dict(phi_min_deg=30.0), ValueError, "phi_min_deg"),
        (dict(width=-1.0), ValueError, "width"),
        (dict(mode="patrol"), ValueError, "mode"),
        (dict(n_dorns=2), TypeError, "n_dorns"),
        (dict(render_mode="ansi"), ValueError, "render_mode"),
        (dict(relevance_map=np.full((5, 5), np.nan)), ValueError, "finite"),
        (dict(relevance_map=np.zeros((5, 5))), ValueError, "all zero"),
        (dict(relevance_map=np.ones(5)), ValueError, "2-D"),
        (dict(relevance_map="no/such/map.npy"), FileNotFoundError, "no/such/map.npy"),
    ],
)
def test_bad_construction(kwargs, error, match) -> None:
    with pytest.raises(error, match=match):
        swarm_patrol.parallel_env(**kwargs)


def test_rgb_array_frame_and_gif(tmp_path) -> None:
    from PIL import Image

    from swarm_patrol.render import record_episode

    env = swarm_patrol.parallel_env(n_drones=3, mode="dynamic", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    path = record_episode(env, None, tmp_path / "episode.gif", seed=0, steps=20)
    with Image.open(path) as gif:
        assert gif.n_frames == 21
        assert gif.size == (frame.shape[1], frame.shape[0])
    assert not list(tmp_path.glob(".*tmp")), "no temporary file left behind"


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_best_reward_pays_the_improvement_of_the_best_ctor_so_far(backend: str) -> None:
    """reward="best": each step pays scale x max(0, CTOR(s') - B), B the drone's best CTOR
    so far (the start's at reset), so an episode's rewards sum to scale x (best CTOR along
    the run - start CTOR), the static suite's measure; observe_best shows B over max(R) x
    best_scale in the last channel, constant over the plane. All computed here from the
    infos' CTOR."""
    env = swarm_patrol.parallel_env(
        n_drones=2, reward="best", observe_best=True, observe_camera=True,
        reward_scale=100.0, max_cycles=80, backend=backend,
    )  # fmt: skip
    cfg = env.config
    assert env.observation_space("drone_0").shape == (6, 64, 64)
    assert cfg.best_channel == 5 and cfg.constant_channels == (2, 3, 4, 5)
    obs, infos = env.reset(seed=4)
    scale = env.relevance_map.max() * cfg.best_scale
    best = {a: infos[a]["ctor"] for a in env.agents}
    start = dict(best)
    total = dict.fromkeys(env.agents, 0.0)
    rng = np.random.default_rng(2)
    improved = 0
    while env.agents:
        for a in env.agents:
            plane = obs[a][5]
            assert np.all(plane == plane[0, 0])
            assert plane[0, 0] == pytest.approx(min(best[a] / scale, 1.0), rel=1e-6)
        obs, rewards, _, _, infos = env.step({a: int(rng.integers(12)) for a in env.agents})
        for a, r in rewards.items():
            ctor = infos[a]["ctor"]
            assert r == pytest.approx(100.0 * max(ctor - best[a], 0.0), abs=1e-9)
            improved += ctor > best[a]
            best[a] = max(best[a], ctor)
            total[a] += r
    assert improved > 2  # the random flights did find better views
    for a in total:
        assert total[a] == pytest.approx(100.0 * (best[a] - start[a]), abs=1e-9)


def test_best_reward_and_channel_are_static_only() -> None:
    for option in (dict(reward="best"), dict(observe_best=True)):
        with pytest.raises(ValueError, match="needs mode='static'"):
            swarm_patrol.parallel_env(mode="dynamic", **option)
