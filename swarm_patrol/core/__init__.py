"""The numpy-only simulation core: camera and footprint, maps, coverage, temporal mask,
kinematics and observation crops. Nothing here imports PettingZoo, torch or plotting."""

from swarm_patrol.core.camera import footprint, polygon_area
from swarm_patrol.core.coverage import (
    TIE_TOLERANCE,
    cell_centres,
    footprint_masks,
    observed_relevance,
    penalty,
)
from swarm_patrol.core.kinematics import (
    ACTION_NAMES,
    N_ACTIONS,
    Action,
    DroneStates,
    Lattice,
    action_masks,
    enforce_separation,
    propose,
)
from swarm_patrol.core.maps import load_relevance_map, normalise_relevance, random_relevance_map
from swarm_patrol.core.temporal import coverage_score, temporal_update

__all__ = [
    "ACTION_NAMES",
    "N_ACTIONS",
    "TIE_TOLERANCE",
    "Action",
    "DroneStates",
    "Lattice",
    "action_masks",
    "cell_centres",
    "coverage_score",
    "enforce_separation",
    "footprint",
    "footprint_masks",
    "load_relevance_map",
    "normalise_relevance",
    "observed_relevance",
    "penalty",
    "polygon_area",
    "propose",
    "random_relevance_map",
    "temporal_update",
]
