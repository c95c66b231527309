"""Where the external reference data lives (never copied into the repo).

``$JAXKIN_EXTERNAL_DATA`` if set, else ``../shared/data/external`` beside the repository (the layout
of a checkout and of CI's clone).
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["external_dir"]


def external_dir(*parts: str, must_exist: bool = True) -> Path:
    """Path of the external data folder (or of ``parts`` below it).

    Raises:
        FileNotFoundError: ``must_exist`` and the path is missing (the message says where it looked).
    """
    env = os.environ.get("JAXKIN_EXTERNAL_DATA")
    candidates = [Path(env)] if env else []
    here = Path(__file__).resolve().parent.parent
    candidates += [
        here.parent / "shared" / "data" / "external",
        here / "shared" / "data" / "external",
    ]
    for c in candidates:
        if c.is_dir():
            p = c.joinpath(*parts)
            if must_exist and not p.exists():
                raise FileNotFoundError(f"external data {p} not found")
            return p
    if must_exist:
        raise FileNotFoundError(
            "external data folder not found; looked in "
            + ", ".join(str(c) for c in candidates)
            + " (set JAXKIN_EXTERNAL_DATA)"
        )
    return candidates[-1].joinpath(*parts)
