"""The optimum teacher (swarm_patrol.teacher): goals, the approach rule, the climb at the
goal, and what it reaches, checked against hand-worked cases and the exact optimum."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm_patrol.baselines import GreedyPolicy
from swarm_patrol.config import EnvConfig
from swarm_patrol.core.kinematics import Action, DroneStates, Lattice, propose
from swarm_patrol.core.maps import random_relevance_map
from swarm_patrol.optimal import ctor_of_states, exact_optimum
from swarm_patrol.teacher import OptimumTeacher

CFG = EnvConfig()
LAT = Lattice.from_config(CFG)


def lattice_state(x: float, y: float, iz: int, ipsi: int, iphi: int, i_f: int) -> np.ndarray:
    return np.array([x, y, LAT.z[iz], LAT.psi[ipsi], LAT.phi[iphi], LAT.f[i_f]])


def teacher_with_goal(goal: np.ndarray, relevance: np.ndarray | None = None) -> OptimumTeacher:
    """A teacher on one map whose goal is set by hand to ``goal`` (a K=32 lattice state)."""
    relevance = random_relevance_map((100, 100), 3) if relevance is None else relevance
    teacher = OptimumTeacher(CFG)
    teacher.set_maps(relevance[None])
    xy, index = teacher.goal_of(goal)
    teacher._goal_xy, teacher._goal_index = xy[None], index[None]
    return teacher


def test_goal_of_a_k8_state_is_its_nearest_k32_lattice_values() -> None:
    teacher = OptimumTeacher(CFG)
    # K=8 lattice: z = 2 + 4 i (6 m is i = 1), psi = pi/4 steps, phi and f at their ends.
    xy, index = teacher.goal_of(np.array([100 / 7, 0.0, 6.0, math.pi / 4, math.pi / 2, 12.0]))
    assert xy.tolist() == [100 / 7, 0.0]
    # z: (6 - 2) / (28 / 31) = 4.43 -> index 4; psi: (pi / 4) / (2 pi / 32) = 4; phi, f: last.
    assert index.tolist() == [4, 4, 31, 31]


@pytest.mark.parametrize(
    ("start", "expected"),
    [
        # Heading 0 (+x): the goal one move step ahead is reached by MoveForward.
        (lattice_state(50 - 100 / 31, 50, 10, 0, 20, 5), Action.MOVE_FORWARD),
        # Heading pi/2 (+y, index 8): +x is to the right of the drone.
        (lattice_state(50 - 100 / 31, 50, 10, 8, 20, 5), Action.MOVE_RIGHT),
        # Everything right but the altitude, one step low.
        (lattice_state(50, 50, 9, 0, 20, 5), Action.MOVE_UP),
        # Heading one index short of 0 on the circle: turn left (counter-clockwise).
        (lattice_state(50, 50, 10, 31, 20, 5), Action.ROTATE_LEFT),
        # Tilt one step above the goal's (phi smaller): TiltDown goes toward nadir.
        (lattice_state(50, 50, 10, 0, 19, 5), Action.TILT_DOWN),
        # Focal two steps long: ZoomOut.
        (lattice_state(50, 50, 10, 0, 20, 7), Action.ZOOM_OUT),
    ],
)
def test_one_parameter_off_the_goal_gives_the_action_that_fixes_it(
    start: np.ndarray, expected: Action
) -> None:
    teacher = teacher_with_goal(lattice_state(50, 50, 10, 0, 20, 5))
    assert teacher.actions(start[None, None])[0, 0] == expected


def test_far_from_the_goal_the_action_is_the_one_that_brings_it_closest() -> None:
    teacher = teacher_with_goal(lattice_state(80, 20, 25, 5, 3, 30))
    rng = np.random.default_rng(0)
    for _ in range(20):
        start = DroneStates.random(1, LAT, rng)
        chosen = teacher.actions(start.as_array(LAT)[None])[0, 0]
        moved = [propose(start, np.array([a]), LAT, CFG)[0] for a in range(12)]
        xy, index = teacher.goals
        dist = [teacher.distance(m, xy, index)[0] for m in moved]
        if min(dist) <= teacher.distance(start, xy, index)[0] - teacher.min_progress:
            assert dist[chosen] == min(dist)
            assert chosen == int(np.argmin(dist))


def test_at_the_goal_it_takes_the_largest_next_ctor_like_greedy() -> None:
    relevance = random_relevance_map((100, 100), 11)
    goal = lattice_state(40, 60, 12, 3, 25, 10)
    teacher = teacher_with_goal(goal, relevance)
    env_like = type("E", (), {"config": CFG, "episode_config": CFG, "lattice": LAT})()
    values = GreedyPolicy(env_like).candidate_ctor(
        DroneStates.from_array(goal[None], LAT, CFG), relevance / relevance.sum()
    )[0]
    assert teacher.actions(goal[None, None])[0, 0] == int(np.argmax(values))


def test_from_random_starts_it_reaches_the_k8_optimum() -> None:
    maps = np.stack([random_relevance_map((100, 100), s) for s in (1_000_000, 1_000_001)])
    teacher = OptimumTeacher(CFG)
    teacher.set_maps(maps)
    optima = [exact_optimum(m, 8).ctor for m in maps]
    rng = np.random.default_rng(1)
    states = np.stack([DroneStates.random(1, LAT, rng).as_array(LAT) for _ in maps])
    best = np.zeros(len(maps))
    for _ in range(200):
        actions = teacher.actions(states)
        for e in range(len(maps)):
            now = DroneStates.from_array(states[e], LAT, CFG)
            states[e] = propose(now, actions[e], LAT, CFG)[0].as_array(LAT)
            best[e] = max(best[e], ctor_of_states(states[e], maps[e], CFG)[0])
    # The goal is the K=8 optimum moved to the nearest K=32 values, then a greedy climb.
    assert (best / np.array(optima) > 0.97).all()
    # The goal comes from the exact optimum of the K = 8 lattice.
    np.testing.assert_allclose(teacher.optimum_ctor, optima, rtol=1e-12)
    assert OptimumTeacher(CFG).optimum_ctor.shape == (0,)


def test_bad_use_is_refused_with_the_reason() -> None:
    with pytest.raises(ValueError, match="mode='static'"):
        OptimumTeacher(CFG.replace(mode="dynamic"))
    with pytest.raises(ValueError, match="goal_lattice"):
        OptimumTeacher(CFG, goal_lattice=1)
    for bad in (0, -0.5, float("nan"), "1"):
        with pytest.raises(ValueError, match=r"min_progress must be a number in \(0, "):
            OptimumTeacher(CFG, min_progress=bad)
    teacher = OptimumTeacher(CFG)
    with pytest.raises(RuntimeError, match=r"set_maps\(\)"):
        teacher.actions(np.zeros((1, 1, 6)))
    teacher.set_maps(random_relevance_map((100, 100), 2)[None])
    with pytest.raises(ValueError, match=r"shape \(1, N, 6\)"):
        teacher.actions(np.zeros((2, 1, 6)))
    with pytest.raises(ValueError, match=r"\(E, m, n\)"):
        teacher.set_maps(np.ones((4, 4)))


def test_the_return_teacher_advises_only_low_charging_and_never_lost_drones() -> None:
    """Low battery far out: the homeward move; charging below full: MoveDown (stay);
    enough battery, or lost: -1. With prob 0.5 it turns back twice as far out."""
    from swarm_patrol.recharge import way_home
    from swarm_patrol.teacher import ReturnTeacher

    config = EnvConfig(mode="dynamic", n_drones=4, battery={"bases": [(50.0, 0.0)]})
    lattice = Lattice.from_config(config)
    far = [50.0, 80.0, float(lattice.z[10]), 0.0, float(lattice.phi[-1]), float(lattice.f[0])]
    home = [50.0, 1.0, float(lattice.z[0]), 0.0, float(lattice.phi[-1]), float(lattice.f[0])]
    states = np.array([[far, far, home, far]])
    way = float(way_home(states[0, :1], config, lattice)[0])
    infos = {
        "state": states,
        "battery": np.array([[way, way + 0.5, 0.6, way]]),
        "charging": np.array([[False, False, True, False]]),
        "lost": np.array([[False, False, False, True]]),
    }
    taught = ReturnTeacher(config).teach(infos)
    # At heading 0 the base (50, 0) is straight to the right (-y): MoveRight.
    assert taught.tolist() == [[3, -1, 5, -1]]
    infos["battery"] = np.array([[1.5 * way, 1.5 * way, 1.0, way]])
    assert ReturnTeacher(config).teach(infos).tolist() == [[-1, -1, -1, -1]]
    assert ReturnTeacher(config, prob=0.5).teach(infos).tolist() == [[3, 3, -1, -1]]
    with pytest.raises(ValueError, match="needs a battery"):
        ReturnTeacher(EnvConfig(mode="dynamic"))
