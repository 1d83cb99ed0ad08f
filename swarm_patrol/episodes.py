"""How an episode starts: its relevance map, the drones' initial states and batteries.

One rule for :class:`swarm_patrol.SwarmPatrolEnv` and every copy of
:class:`swarm_patrol.vector.BatchedSwarmPatrol`: ``reset`` options first, then the env's
fixed map, then draws from the episode's generator. An episode's no-fly zones come first
(:func:`episode_config`), since the start states avoid them.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from swarm_patrol.config import EnvConfig
from swarm_patrol.core.airspace import Polygon, bound_relevance, check_polygon, random_zones
from swarm_patrol.core.battery import check_levels
from swarm_patrol.core.families import check_family
from swarm_patrol.core.kinematics import DroneStates, Lattice, positions
from swarm_patrol.core.maps import load_relevance_map, random_relevance_map
from swarm_patrol.geo.site import Site, is_site_source, load_site

#: What a relevance map may be given as: an array, a ``.npy`` or image path, or a site
#: (:mod:`swarm_patrol.geo`: a GeoJSON mapping or file, a GeoTIFF, a ``Site``).
MapLike = np.ndarray | str | os.PathLike | Mapping | Site


def fixed_map(config: EnvConfig, source: MapLike) -> tuple[np.ndarray, EnvConfig]:
    """An env's fixed map from ``source`` and the config it implies: the map's shape as
    ``map_shape`` and, for a site, the site's extent as ``width`` and ``height`` and its
    boundary and no-fly zones, where it has them, in place of the config's. Relevance
    outside the boundary is 0."""
    if is_site_source(source):
        site = load_site(source)
        shape = site.relevance.shape
        config = config.replace(width=site.width, height=site.height, map_shape=shape)
        if site.boundary is not None:
            config = config.replace(boundary=site.boundary)
        if site.no_fly:
            config = config.replace(no_fly=site.no_fly)
        return bound_relevance(config, site.relevance, "site"), config
    relevance = load_relevance_map(source)
    config = config.replace(map_shape=relevance.shape)
    return bound_relevance(config, relevance, "relevance map"), config


def _episode_source(config: EnvConfig, source: MapLike) -> np.ndarray:
    """``options["relevance_map"]`` as a map: a site must have the env's extent."""
    if not is_site_source(source):
        return load_relevance_map(source)
    site = load_site(source)
    if (site.width, site.height) != (config.width, config.height):
        raise ValueError(
            f"options['relevance_map'] is a site of {site.width:g} x {site.height:g} m, and "
            f"this env's area is {config.width:g} x {config.height:g} m (its lattice depends "
            "on it): make a new env with relevance_map= the site"
        )
    return site.relevance


#: Attempts at drawing ``random_no_fly`` zones that leave a start before giving up.
ZONE_ATTEMPTS = 100

#: The stream of a map seed's generator that draws its zones (:func:`map_zones`); the
#: maps themselves draw from the seed alone.
ZONE_STREAM = 29


def draw_zones(config: EnvConfig, rng: np.random.Generator) -> tuple[Polygon, ...]:
    """``config.random_no_fly`` no-fly zones (:func:`~swarm_patrol.core.airspace.random_zones`),
    redrawn until the lattice keeps a start outside them and ``config.no_fly``.

    Raises:
        ValueError: no draw in :data:`ZONE_ATTEMPTS` left a start.
    """
    count = config.random_no_fly
    for _ in range(ZONE_ATTEMPTS):
        zones = random_zones(config.width, config.height, count, rng)
        try:
            with_zones(config, zones)
        except ValueError:
            continue
        return zones
    raise ValueError(
        f"random_no_fly={count} zones left no start in {ZONE_ATTEMPTS} draws: use fewer zones "
        "or a larger area"
    )


def map_zones(config: EnvConfig, map_seed: int) -> tuple[Polygon, ...]:
    """The random no-fly zones that go with test or validation map ``map_seed`` (none
    without ``random_no_fly``): every policy meets the same zones on the same map."""
    if not config.random_no_fly:
        return ()
    return draw_zones(config, np.random.default_rng([int(map_seed), ZONE_STREAM]))


def episode_config(
    config: EnvConfig, rng: np.random.Generator, options: Mapping[str, Any]
) -> EnvConfig:
    """The config a new episode runs under: ``config`` with the episode's no-fly zones
    added to its own, ``options["no_fly"]`` (a list of polygons) if given, else
    ``random_no_fly`` zones drawn from ``rng`` (the only case that draws).

    Raises:
        ValueError: a given zone is not a simple polygon, or the zones leave no start.
    """
    given = options.get("no_fly")
    if given is None and not config.random_no_fly:
        return config
    if given is None:
        zones = draw_zones(config, rng)
    elif isinstance(given, (str, bytes)) or not isinstance(given, Sequence | np.ndarray):
        raise TypeError(f"options['no_fly'] must be a list of polygons, got {given!r}")
    else:
        zones = tuple(check_polygon(z, f"options['no_fly'][{i}]") for i, z in enumerate(given))
    return with_zones(config, zones)


def with_zones(config: EnvConfig, zones: Sequence[Polygon]) -> EnvConfig:
    """``config`` with ``zones`` added to its ``no_fly`` and nothing more to draw.

    Raises:
        ValueError: the zones leave no start.
    """
    return config.replace(no_fly=config.no_fly + tuple(zones), random_no_fly=0)


def read_only(array: np.ndarray) -> np.ndarray:
    """A view of ``array`` that cannot be written (what the envs hand out of their state)."""
    view = array.view()
    view.flags.writeable = False
    return view


#: Attempts at drawing initial states that respect ``min_separation`` before giving up.
SEPARATION_ATTEMPTS = 1000


def episode_map(
    config: EnvConfig,
    fixed_map: np.ndarray | None,
    rng: np.random.Generator,
    options: Mapping[str, Any],
) -> np.ndarray:
    """The relevance map of a new episode: from ``options``, the fixed map, or drawn.

    ``options["relevance_map"]`` wins over ``options["map_seed"]``, which wins over the
    env's fixed map; without any of them a random map is drawn from ``rng``. A seeded or
    drawn map is of ``options["map_family"]`` if given, else of ``config.map_family``
    (:func:`episode_family`).
    """
    shape = config.map_shape
    if options.get("relevance_map") is not None:
        relevance = _episode_source(config, options["relevance_map"])
    elif options.get("map_seed") is not None:
        seed = options["map_seed"]
        if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool):
            raise TypeError(f"options['map_seed'] must be an int, got {seed!r}")
        family = episode_family(config, rng, options)
        relevance = random_relevance_map(shape, int(seed), family=family)
    elif fixed_map is not None:
        relevance = fixed_map
    else:
        relevance = random_relevance_map(shape, rng, family=episode_family(config, rng, options))
    if relevance.shape != shape:
        raise ValueError(
            f"relevance map shape {relevance.shape} differs from this env's map_shape "
            f"{shape} (the observation and state spaces depend on it)"
        )
    if relevance is fixed_map:  # bounded once, when the env was made
        return relevance
    return bound_relevance(config, relevance, "episode's map")


def episode_family(config: EnvConfig, rng: np.random.Generator, options: Mapping[str, Any]) -> str:
    """The family of a new episode's random map: ``options["map_family"]``, else the
    config's one family, else one of its families drawn uniformly from ``rng`` (the only
    case that draws).

    Raises:
        ValueError: ``options["map_family"]`` names no family.
    """
    given = options.get("map_family")
    if given is not None:
        return check_family(given, "options['map_family']")
    names = config.map_families
    return names[0] if len(names) == 1 else names[int(rng.integers(len(names)))]


def episode_states(
    config: EnvConfig, lattice: Lattice, rng: np.random.Generator, states: Any = None
) -> DroneStates:
    """Initial drone states: ``states`` (validated ``(N, 6)``) or uniform lattice states
    that respect ``min_separation``, drawn from ``rng``."""
    if states is not None:
        result = DroneStates.from_array(states, lattice, config)
        if len(result.xy) != config.n_drones:
            raise ValueError(
                f"options['states'] must hold {config.n_drones} states, got {len(result.xy)}"
            )
        return result
    n, separation = config.n_drones, config.min_separation
    space = config.airspace
    starts = None if space is None else space.start_cells(config.width, config.height, lattice.size)
    result = DroneStates.random(n, lattice, rng, starts)
    if separation <= 0:
        return result
    for _ in range(SEPARATION_ATTEMPTS):
        pos = positions(result, lattice)
        dist = np.linalg.norm(pos[:, None] - pos[None, :], axis=-1)
        np.fill_diagonal(dist, np.inf)
        close = (dist < separation).any(axis=1)
        if not close.any():
            return result
        # Redraw the later drone of every close pair.
        redraw = np.flatnonzero(np.triu(dist < separation).any(axis=0))
        fresh = DroneStates.random(len(redraw), lattice, rng, starts)
        result.xy[redraw], result.index[redraw] = fresh.xy, fresh.index
    raise ValueError(
        f"could not place n_drones={n} at least min_separation={separation} m apart in "
        f"{SEPARATION_ATTEMPTS} attempts: use fewer drones or a smaller separation"
    )


def episode_levels(
    config: EnvConfig, rng: np.random.Generator, levels: Any = None
) -> np.ndarray | None:
    """The drones' starting battery levels: ``levels`` (``options["battery"]``, validated)
    or drawn from ``rng`` by ``config.battery.start_charge``; None without a battery. Drawn
    after the states, so that the maps and states stay those of a run without batteries."""
    battery = config.battery
    if battery is None:
        return None
    if levels is not None:
        return check_levels(levels, config.n_drones)
    return battery.start_levels(config.n_drones, rng)
