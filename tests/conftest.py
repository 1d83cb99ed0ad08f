"""Shared test settings: a headless plotting backend for render tests."""

from __future__ import annotations

import os

os.environ.setdefault("MPLBACKEND", "Agg")
