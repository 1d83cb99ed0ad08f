"""Training Double DQN drones: configs, recipes, the loop, validation, logs, checkpoints.

``train(config, callbacks=())`` runs one training run (:mod:`.loop`); ``TrainConfig``
and its sub-configs say what it is (:mod:`.config`); ``read_recipe`` loads a named
recipe (:mod:`.recipes`); ``Callback`` is the base of what a user adds to a run
(:mod:`.callbacks`); ``export_run`` ships a run's policy (:mod:`.export`).
"""

from __future__ import annotations

from swarm_patrol.train.callbacks import Callback
from swarm_patrol.train.config import (
    CPU_DDQN,
    EvalConfig,
    RunConfig,
    TeacherConfig,
    TrainConfig,
    from_flags,
)
from swarm_patrol.train.curves import plot_learning_curve
from swarm_patrol.train.export import export_run, train_command
from swarm_patrol.train.logs import METRIC_FIELDS, read_metrics, read_run_record, validation_column
from swarm_patrol.train.loop import Run, train
from swarm_patrol.train.recipes import read_recipe, recipe_names
from swarm_patrol.train.validation import Validator, validation_map_seeds

__all__ = [
    "CPU_DDQN",
    "METRIC_FIELDS",
    "Callback",
    "EvalConfig",
    "Run",
    "RunConfig",
    "TeacherConfig",
    "TrainConfig",
    "Validator",
    "export_run",
    "from_flags",
    "plot_learning_curve",
    "read_metrics",
    "read_recipe",
    "read_run_record",
    "recipe_names",
    "train",
    "train_command",
    "validation_column",
    "validation_map_seeds",
]
