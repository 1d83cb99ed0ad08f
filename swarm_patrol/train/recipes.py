"""Recipes: named training configs in ``training/recipes/*.json``.

A recipe file is ``{"summary": "...", "config": {...}}``, its config a nested
:class:`~swarm_patrol.train.config.TrainConfig` dict of the fields that differ from the
defaults. ``python -m training.train --recipe NAME [flags]`` starts from it; each flag
overrides one field. The run records the recipe's name (``run.recipe``), so an
exported model's README gives the short command.
"""

from __future__ import annotations

import json
from pathlib import Path

from swarm_patrol.train.config import TrainConfig

#: The folder of the named recipes (in the repository, beside the training scripts).
RECIPE_DIR = Path(__file__).resolve().parents[2] / "training" / "recipes"


def recipe_names() -> list[str]:
    """The names of the recipes in :data:`RECIPE_DIR`."""
    return sorted(p.stem for p in RECIPE_DIR.glob("*.json"))


def recipe_path(recipe: str) -> Path:
    """The file of a recipe given by name (``static``) or as a path to a JSON file."""
    if recipe.endswith(".json") or "/" in recipe:
        path = Path(recipe)
    else:
        path = RECIPE_DIR / f"{recipe}.json"
    if not path.is_file():
        raise ValueError(
            f"--recipe {recipe!r}: no such recipe (named ones: {', '.join(recipe_names())}; "
            "or give a JSON file)"
        )
    return path


def read_recipe(recipe: str) -> TrainConfig:
    """The TrainConfig of a recipe, with ``run.recipe`` set to ``recipe``.

    Raises:
        ValueError: No such recipe, or a file that is not a valid recipe (named).
    """
    path = recipe_path(recipe)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as err:
        raise ValueError(f"recipe {str(path)!r} is not readable JSON ({err})") from err
    if not isinstance(data, dict) or not isinstance(data.get("config"), dict):
        raise ValueError(f"recipe {str(path)!r} must be a JSON object with a 'config' object")
    extra = sorted(set(data) - {"summary", "config"})
    if extra:
        raise ValueError(f"recipe {str(path)!r} has unknown keys {extra} (summary, config)")
    try:
        config = TrainConfig.merged(TrainConfig(), data["config"])
    except (TypeError, ValueError) as err:
        raise ValueError(f"recipe {str(path)!r}: {err}") from err
    return TrainConfig.merged(config, {"run": {"recipe": recipe}})
