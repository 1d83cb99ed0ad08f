"""Round forty-five: training-family maps made flatter, blurred, speckled or mixed.

Writes, for the first 40 validation seeds, one folder of ``.npy`` maps per perturbation
of the training families (blobs, roads, parcels, points) into ``OUT``; each folder is
then flown as a family of its own:

    python docs/research/round45_perturbed_maps.py runs/r45/maps
    python -m evaluation.patrol --policy models/zones_n1/policy.pt --compare greedy \
        --split validation --maps 40 --no-fly 3 --map-dir runs/r45/maps/trainmix \
        --workers 2 --out runs/r45/ev_trainmix

No map of a held-out family takes part: the perturbations ask whether the zones patrol's
margin over greedy shrinks on dense, rough or flat fields made from training maps.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from swarm_patrol.core.families import TRAINING_FAMILIES
from swarm_patrol.core.maps import random_relevance_map
from swarm_patrol.seeds import map_seeds

SHAPE = (100, 100)


def box_blur(values: np.ndarray, radius: int, passes: int = 3) -> np.ndarray:
    """``passes`` moving means of width 2 radius + 1 along each axis (edges repeated)."""
    kernel = np.ones(2 * radius + 1) / (2 * radius + 1)

    def along(v: np.ndarray) -> np.ndarray:
        return np.convolve(np.pad(v, radius, mode="edge"), kernel, "valid")

    for _ in range(passes):
        values = np.apply_along_axis(along, 0, values)
        values = np.apply_along_axis(along, 1, values)
    return values


def training_mixture(seed: int) -> np.ndarray:
    """2 or 3 distinct training families with flat Dirichlet weights (the ``mixture``
    family's rule, restricted to the training families)."""
    rng = np.random.default_rng([seed, 7])
    count = int(rng.integers(2, 4))
    names = rng.choice(len(TRAINING_FAMILIES), size=count, replace=False)
    weights = rng.dirichlet(np.ones(count))
    parts = [
        w * random_relevance_map(SHAPE, seed + 1000 * j, family=TRAINING_FAMILIES[n])
        for j, (n, w) in enumerate(zip(names, weights, strict=True))
    ]
    return sum(parts)


def perturbed(seed: int) -> dict[str, np.ndarray]:
    """Every perturbation of the maps of ``seed``, by folder name (not yet normalised)."""
    blobs = random_relevance_map(SHAPE, seed, family="blobs")
    parcels = random_relevance_map(SHAPE, seed, family="parcels")
    speckle = np.random.default_rng([seed, 9])
    return {
        "trainmix": training_mixture(seed),
        "blobs_flat": blobs**0.4,
        "blobs_pow3": blobs**3,
        "fineblobs": random_relevance_map(SHAPE, seed, n_blobs=(20, 40), spread=(0.03, 0.08)),
        "parcels_blur": box_blur(parcels, 3),
        "parcels_x_blobs": parcels * (0.3 + blobs / blobs.max()),
        "blobs_speckle": blobs * speckle.uniform(0.2, 1.8, SHAPE),
        "parcels_speckle": parcels * speckle.uniform(0.2, 1.8, SHAPE),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--maps", type=int, default=40)
    args = parser.parse_args()
    for seed in map_seeds("validation", args.maps):
        for name, values in perturbed(seed).items():
            folder = args.out / name
            folder.mkdir(parents=True, exist_ok=True)
            np.save(folder / f"{seed}.npy", values / values.sum())
    print(f"wrote {args.maps} maps into each folder of {args.out}")


if __name__ == "__main__":
    main()
