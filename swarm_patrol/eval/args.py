"""The suites' settings, one dataclass per entry point (parsed with tyro), and --quick."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Literal


@dataclasses.dataclass
class CommonArgs:
    """Options shared by the three evaluation entry points."""

    policy: str = "greedy"
    """Checkpoint path (loaded with swarm_patrol.agents.load_policy), an RLlib checkpoint
    folder (training/train_rllib.py), or a baseline name: zigzag, greedy, random."""
    maps: int = 100
    """Number of held-out maps: the first M seeds of --split."""
    split: Literal["test", "validation"] = "test"
    """Seed split the maps come from (swarm_patrol.seeds)."""
    seed: int = 0
    """Seed of the start states and of the baselines' generators."""
    quick: bool = False
    """A small, fast run (smoke test); sets the sizes listed in docs/evaluation.md."""
    workers: int = 1
    """Processes in the pool (1: run in this process)."""
    out: Path = Path("runs/evaluation")
    """Output folder for report.md, CSV and PNG files."""
    overwrite: bool = False
    """Allow writing into a non-empty --out."""
    env_config: Path | None = None
    """JSON file of an EnvConfig to start from (default: docs/design.md section 10's
    defaults)."""
    executor: Literal["process", "ray"] = "process"
    """Where tasks run: local processes (--workers) or a Ray cluster (needs ray)."""
    address: str | None = None
    """With --executor ray: the cluster address (None starts or joins a local Ray)."""
    action_mask: bool = True
    """A checkpoint policy chooses among the actions its drone's infos action_mask allows
    (those no range blocks); --no-action-mask takes the argmax over all 12."""
    families: tuple[str, ...] = ()
    """Map families (docs/maps.md) to fly, each on the same --maps seeds of --split, and
    report by family (families.csv); none: blob maps, as before."""
    map_dir: tuple[Path, ...] = ()
    """Folders of your own maps (.npy, .png, .jpg, .jpeg, .tif, .tiff; sorted), each flown
    as one more family named after its folder (resampled to the config's map_shape)."""
    epsilon: float = 0.0
    """Flight-time exploration of the learned policies (not the baselines): each step a
    drone takes a uniform action among those its mask allows with this probability
    (docs/agents.md); 0 flies them greedily."""


@dataclasses.dataclass
class StaticArgs(CommonArgs):
    """Static maps, paper Table 1."""

    out: Path = Path("runs/evaluation/static")
    runs: int = 50
    """Runs per map, each from a random lattice state."""
    steps: int = 200
    """Actions per run."""
    optimum_k: tuple[int, ...] = (8, 32)
    """Lattice sizes K of the exact optimum (8 is the paper's comparable setting)."""
    compare: tuple[str, ...] = ("greedy", "random")
    """Baselines run on the same starts for comparison."""
    optima_from: Path | None = None
    """maps.csv of an earlier static report on the same maps: reuse its exact optima
    (each state's CTOR is recomputed on the map and must match) instead of searching."""


@dataclasses.dataclass
class PatrolArgs(CommonArgs):
    """Dynamic maps, paper Fig. 7."""

    out: Path = Path("runs/evaluation/patrol")
    runs: int = 1
    """Episodes per map (each from its own random start)."""
    steps: int = 1000
    """Steps per episode."""
    burn_in: int = 100
    """Steps skipped before averaging S and idleness (the baselines' setup)."""
    temporal_update: Literal["resolution", "paper"] = "resolution"
    """Temporal mask rule: 'resolution' (default, docs/design.md section 6) or 'paper'
    (eq. 21)."""
    compare: tuple[str, ...] = ("zigzag", "greedy")
    """Baselines on the same maps and starts."""
    no_fly: int | None = None
    """Random no-fly zones on each map, drawn from its seed (the same for every policy);
    None: as many as the policy's own config draws (random_no_fly; 0 for a baseline)."""
    battery: bool = False
    """Give every drone a battery and the area one charging base at the middle of its
    low-y edge (docs/batteries.md's defaults), and fly 5,000 steps unless --steps is
    given; a policy trained with a battery brings its own without this flag."""


@dataclasses.dataclass
class SwarmArgs(CommonArgs):
    """N drones on one dynamic map."""

    out: Path = Path("runs/evaluation/swarm")
    maps: int = 20
    n_drones: tuple[int, ...] = (1, 2, 4, 8)
    """Swarm sizes N."""
    independent: str | None = None
    """Checkpoint of the independent-weights policy ('{n}' is replaced by N); --policy is
    then the shared-weights one (also with '{n}')."""
    steps: int = 1000
    burn_in: int = 100
    temporal_update: Literal["resolution", "paper"] = "resolution"
    compare: tuple[str, ...] = ("zigzag", "greedy", "random")
    """Baselines (zig-zag is partitioned into one strip per drone)."""
    no_fly: int | None = None
    """Random no-fly zones on each map, drawn from its seed (the same for every policy);
    None: as many as the policy's own config draws (random_no_fly; 0 for a baseline)."""
    battery: bool = False
    """Give every drone a battery and the area one charging base at the middle of its
    low-y edge (docs/batteries.md's defaults), and fly 5,000 steps unless --steps is
    given; a policy trained with a battery brings its own without this flag."""


#: Steps per episode that --battery sets when --steps is left at its default: several
#: battery cycles (docs/batteries.md).
BATTERY_STEPS = 5000

#: The sizes --quick sets, per suite, for the options left at their defaults.
QUICK = {
    StaticArgs: {"maps": 2, "runs": 4, "steps": 60, "optimum_k": (8, 16)},
    PatrolArgs: {"maps": 2, "runs": 1, "steps": 150, "burn_in": 30},
    SwarmArgs: {"maps": 1, "n_drones": (1, 2), "steps": 100, "burn_in": 20},
}


def apply_quick(args: CommonArgs) -> CommonArgs:
    """The args with --quick's sizes for the options left at their defaults."""
    if not args.quick:
        return args
    defaults = type(args)()
    changes = {
        name: value
        for name, value in QUICK[type(args)].items()
        if getattr(args, name) == getattr(defaults, name)
    }
    return dataclasses.replace(args, **changes)


def task_options(args: PatrolArgs | SwarmArgs, width: float) -> dict[str, object]:
    """The EnvConfig changes that --no-fly and --battery ask for (none without them):
    random zones, and one base at ``(width / 2, 0)``."""
    options: dict[str, object] = {}
    if args.no_fly is not None:
        options["random_no_fly"] = args.no_fly
    if args.battery:
        options["battery"] = {"bases": [(width / 2.0, 0.0)]}
    return options


def apply_battery(args: PatrolArgs | SwarmArgs) -> PatrolArgs | SwarmArgs:
    """With --battery and --steps at its default, :data:`BATTERY_STEPS` steps."""
    if args.battery and args.steps == type(args)().steps:
        return dataclasses.replace(args, steps=BATTERY_STEPS)
    return args


def check_burn_in(args: PatrolArgs | SwarmArgs) -> None:
    """Refuse a burn-in that leaves no step to average.

    Raises:
        ValueError: If ``--burn-in`` is not below ``--steps``.
    """
    if args.burn_in >= args.steps:
        raise ValueError(f"--burn-in ({args.burn_in}) must be < --steps ({args.steps})")
