"""Plain-text table parsing shared by the readers."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def check_file(path) -> Path:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"data file {path} not found")
    return path


def load_numeric(path, skip: int = 0, ncols: int | None = None, delimiter=None) -> np.ndarray:
    """Whitespace (or ``delimiter``) separated numbers after ``skip`` header lines, as (rows, cols).

    Raises ValueError naming the file and line when a row is ragged, non-numeric or of the wrong width.
    """
    path = check_file(path)
    rows = []
    with open(path, encoding="latin-1") as f:
        for lineno, line in enumerate(f, start=1):
            if lineno <= skip or not line.strip():
                continue
            parts = line.split(delimiter) if delimiter else line.split()
            try:
                vals = [float(p) for p in parts]
            except ValueError:
                raise ValueError(
                    f"{path.name}, line {lineno}: non-numeric entry in {line.strip()[:80]!r}"
                ) from None
            if ncols is not None and len(vals) != ncols:
                raise ValueError(
                    f"{path.name}, line {lineno}: expected {ncols} columns, got {len(vals)}"
                )
            if rows and len(vals) != len(rows[0]):
                raise ValueError(
                    f"{path.name}, line {lineno}: ragged table ({len(vals)} columns, first row had {len(rows[0])})"
                )
            rows.append(vals)
    if not rows:
        raise ValueError(f"{path.name}: no numeric rows")
    return np.asarray(rows, dtype=float)
