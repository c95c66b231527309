"""Where the reference data lives: inside the package (``jaxkin/data``), so a clone or a wheel has it.

``$JAXKIN_EXTERNAL_DATA``, if set, points to another folder of the same layout (for example a lab's
own copy); otherwise the files are read from ``jaxkin/data`` beside this module. Nothing is read
from outside the package. Each data folder has a PROVENANCE.md (source, licence, what it validates).
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["external_dir", "PACKAGE_DATA"]

# the package's own copy of the reference data
PACKAGE_DATA = Path(__file__).resolve().parent / "data"


def external_dir(*parts: str, must_exist: bool = True) -> Path:
    """Path of the reference-data folder (or of ``parts`` below it).

    Args:
        parts: path components below the data folder, e.g. ``("winter_appendix_a", "WinterTableA1.txt")``.
        must_exist: raise if the path is missing.

    Returns:
        ``$JAXKIN_EXTERNAL_DATA/parts`` when that variable is set, else ``jaxkin/data/parts``.

    Raises:
        FileNotFoundError: ``must_exist`` and the path is missing (the message names the path and
            where the root came from).
        ValueError: a part that is not a str or path-like.
    """
    for i, part in enumerate(parts):
        if not isinstance(part, str | os.PathLike):
            raise ValueError(f"parts[{i}] must be a str or path-like, got {part!r}")
    env = os.environ.get("JAXKIN_EXTERNAL_DATA")
    root = Path(env) if env else PACKAGE_DATA
    p = root.joinpath(*parts)
    if must_exist and not p.exists():
        where = "$JAXKIN_EXTERNAL_DATA" if env else "the package data folder"
        raise FileNotFoundError(f"reference data {p} not found (root {root}, from {where})")
    return p
