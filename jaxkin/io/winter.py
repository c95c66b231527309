"""Readers of Winter's (2009) Appendix A walking trial: Table A.1 raw markers and a filtered set.

Table A.1 (``WinterTableA1.txt``): 2 header lines (names, then N S X Y ... units row), then per
frame: FRAME, TIME (s), and X, Y (cm; X forward, Y up) of 8 markers. One right-side stride,
69.9 Hz, 106 frames. The filtered file (``wn35b_filtered_markers_unverified.txt``, 3 header
lines) has the same markers in metres (its units row says cm; PROVENANCE: the values are m).

References:
    D. A. Winter, Biomechanics and Motor Control of Human Movement, 4th ed., Wiley, 2009,
        Appendix A, Table A.1.
"""

from __future__ import annotations

import numpy as np

from jaxkin.io._text import check_file, load_numeric
from jaxkin.io.markers import MarkerData

__all__ = [
    "WINTER_MARKERS",
    "WINTER_RATE_HZ",
    "WINTER_BODY_MASS_KG",
    "read_winter_table_a1",
    "read_winter_filtered",
]

# short names, in file column order, with the landmark of Table A.1
WINTER_MARKERS = {
    "rib": "rib cage",
    "hip": "right hip (greater trochanter)",
    "knee": "right knee (femoral lateral epicondyle)",
    "fibula": "right fibula (head of fibula)",
    "ankle": "right ankle (lateral malleolus)",
    "heel": "right heel",
    "mt5": "right fifth metatarsal",
    "toe": "right toe",
}
WINTER_RATE_HZ = 69.9
WINTER_BODY_MASS_KG = 56.7
_A1_HEADER = (
    "FRAME",
    "TIME",
    "RIB CAGE",
    "RIGHT HIP",
    "RIGHT KNEE",
    "RIGHT FIBULA",
    "RIGHT ANKLE",
    "RIGHT HEEL",
    "RIGHT MT5",
    "RIGHT TOE",
)


def _default(name):
    from jaxkin.data_paths import external_dir

    return external_dir("winter_appendix_a", name)


def read_winter_table_a1(path=None) -> MarkerData:
    """Table A.1 raw marker coordinates, converted to metres.

    Args:
        path: the file (default: ``winter_appendix_a/WinterTableA1.txt`` in the external data).

    Returns:
        MarkerData with markers rib, hip, knee, fibula, ankle, heel, mt5, toe (each (106, 2), m,
        axes ("x", "y") = forward, up), time_s from the file's TIME column and rate_hz = 69.9.
        Frame k (1-based in the book) is row k - 1.

    Raises:
        ValueError: the header is not Table A.1's, a row is malformed, frames are not 1..T.
    """
    path = check_file(path or _default("WinterTableA1.txt"))
    with open(path, encoding="latin-1") as f:
        first = f.readline()
    names = [s.strip("'\" \n") for s in first.split("'") if s.strip("'\" \n")]
    if tuple(n.upper() for n in names) != _A1_HEADER:
        raise ValueError(
            f"{path.name}: header {names} is not Winter's Table A.1 ({list(_A1_HEADER)})"
        )
    data = load_numeric(path, skip=2, ncols=18)
    frames = data[:, 0]
    if not np.array_equal(frames, np.arange(1, len(frames) + 1)):
        raise ValueError(f"{path.name}: FRAME column is not 1..{len(frames)}")
    xy = data[:, 2:] / 100.0  # cm -> m
    markers = {name: xy[:, 2 * i : 2 * i + 2] for i, name in enumerate(WINTER_MARKERS)}
    return MarkerData(
        time_s=data[:, 1],
        markers=markers,
        rate_hz=WINTER_RATE_HZ,
        axes=("x", "y"),
        source=str(path),
    )


def read_winter_filtered(path=None) -> MarkerData:
    """The filtered version of the same trial (``wn35b``; values in m despite its 'cm' row).

    Not Winter's Table A.2 (see the data's PROVENANCE); use it only as "a filtered version".
    """
    path = check_file(path or _default("wn35b_filtered_markers_unverified.txt"))
    data = load_numeric(path, skip=3, ncols=17)
    if np.nanmax(np.abs(data[:, 1:])) > 10.0:
        raise ValueError(f"{path.name}: coordinates above 10 m; expected metres")
    markers = {name: data[:, 1 + 2 * i : 3 + 2 * i] for i, name in enumerate(WINTER_MARKERS)}
    return MarkerData(
        time_s=data[:, 0],
        markers=markers,
        rate_hz=WINTER_RATE_HZ,
        axes=("x", "y"),
        source=str(path),
    )
