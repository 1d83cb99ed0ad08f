"""Shared helpers of the reliability tests (tests/reliability, issue #7)."""

from __future__ import annotations

from collections.abc import Callable

import pytest


def _assert_clear(excinfo: pytest.ExceptionInfo[BaseException], *words: str) -> None:
    """The error names the problem (every word, case-insensitive) and was raised by our
    code, not deep inside numpy, torch or PIL."""
    message = str(excinfo.value).lower()
    for word in words:
        assert word.lower() in message, f"{word!r} not in {excinfo.value!s}"
    raised_in = str(excinfo.traceback[-1].path)
    assert "swarm_patrol" in raised_in, f"raised in {raised_in}, not by swarm_patrol"


@pytest.fixture
def assert_clear() -> Callable[..., None]:
    return _assert_clear
