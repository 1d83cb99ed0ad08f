"""Report writing for the evaluation entry points: output folders, atomic files, tables.

Every file is written to a temporary file in the same folder and moved into place with
``os.replace``, so a report is either complete or absent, never half written.
"""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from swarm_patrol import atomic


def prepare_out(out: str | os.PathLike[str], overwrite: bool = False) -> Path:
    """Create the output folder; refuse a non-empty one unless ``overwrite``.

    Raises:
        FileExistsError: ``out`` exists, is not empty, and ``overwrite`` is False.
        NotADirectoryError: ``out`` is a file.
    """
    path = Path(out)
    if path.exists() and not path.is_dir():
        raise NotADirectoryError(f"--out {str(path)!r} is a file, not a folder")
    if path.is_dir() and any(path.iterdir()) and not overwrite:
        # Every suite writes report.md last, so a folder without it holds an interrupted run.
        if not (path / "report.md").exists():
            found = sorted(p.name for p in path.iterdir())
            raise FileExistsError(
                f"--out {str(path)!r} is not empty and holds an interrupted run: report.md "
                f"is missing (found: {', '.join(found)}); pass --overwrite to run it again, "
                "or choose another folder"
            )
        raise FileExistsError(
            f"--out {str(path)!r} is not empty: pass --overwrite to replace its reports, or "
            "choose another folder"
        )
    path.mkdir(parents=True, exist_ok=True)
    return path


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (see :mod:`swarm_patrol.atomic`)."""
    atomic.write_bytes(path, data)


def write_text_atomic(path: str | os.PathLike[str], text: str) -> None:
    atomic.write_text(path, text)


def write_csv_atomic(
    path: str | os.PathLike[str],
    rows: Sequence[Mapping[str, Any]],
    fields: Sequence[str] | None = None,
) -> None:
    """Rows of dicts as CSV (columns: ``fields``, default the first row's keys)."""
    if fields is None:
        fields = list(rows[0]) if rows else []
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(fields), extrasaction="ignore")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: _csv_value(row.get(k)) for k in fields})
    write_text_atomic(path, buffer.getvalue())


def _csv_value(value: Any) -> Any:
    if isinstance(value, float):
        return repr(value)
    return value


def save_figure_atomic(figure: Any, path: str | os.PathLike[str], **kwargs: Any) -> None:
    """Save a matplotlib figure atomically (format from the suffix)."""
    path = Path(path)
    buffer = io.BytesIO()
    figure.savefig(buffer, format=path.suffix.lstrip(".") or "png", **kwargs)
    write_bytes_atomic(path, buffer.getvalue())


def fmt(value: Any, digits: int = 4) -> str:
    """A table cell: floats with ``digits`` significant decimals, NaN as an em dash."""
    if isinstance(value, float):
        if math.isnan(value):
            return "—"
        return f"{value:.{digits}f}"
    return str(value)


def markdown_table(headers: Sequence[str], rows: Iterable[Sequence[Any]], digits: int = 4) -> str:
    """A GitHub-flavoured markdown table."""
    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    for row in rows:
        lines.append("| " + " | ".join(fmt(v, digits) for v in row) + " |")
    return "\n".join(lines) + "\n"
