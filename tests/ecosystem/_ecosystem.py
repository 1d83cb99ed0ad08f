"""Ecosystem examples: skipped where their library is missing, unless REQUIRE_ECOSYSTEM=1
(set by ``.ci/ecosystem.sh``), where a missing library is a failure instead of a skip."""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path
from types import ModuleType

import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def require(module: str) -> ModuleType:
    """``pytest.importorskip(module)``, or an ImportError under REQUIRE_ECOSYSTEM=1."""
    if os.environ.get("REQUIRE_ECOSYSTEM") == "1":
        return importlib.import_module(module)
    return pytest.importorskip(module)


def load_example(name: str) -> ModuleType:
    """Import ``examples/<name>.py`` as a module (examples/ is not a package)."""
    spec = importlib.util.spec_from_file_location(f"examples_{name}", EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module
