"""Readers for the external motion-capture and benchmark data (numpy arrays, SI units).

Each reader returns a small frozen dataclass whose array fields carry their unit in the field
name or in its ``units`` dict (metres, seconds, newtons, newton-metres; the file's own unit is
converted on reading). Missing marker samples (a gap in the capture) are NaN and are reported by
:meth:`MarkerData.missing` / :meth:`MarkerData.require_complete`; nothing is interpolated unless a
caller asks for it (e.g. ``jaxkin.smoothing.smooth(..., w=weights)`` with weight 0 on the gaps).
Malformed files raise ``ValueError`` naming the file and what is wrong; a missing file raises
``FileNotFoundError``.
"""

from jaxkin.io.c3d import PLATE_TYPES, C3DData, PlateSignal, force_plates, read_c3d
from jaxkin.io.isb import ISB_SEGMENTS, ISBBenchmark, read_isb_benchmark
from jaxkin.io.markers import MarkerData, MissingChannelError
from jaxkin.io.winter import WINTER_MARKERS, read_winter_filtered, read_winter_table_a1

__all__ = [
    "C3DData",
    "PLATE_TYPES",
    "PlateSignal",
    "force_plates",
    "ISBBenchmark",
    "ISB_SEGMENTS",
    "MarkerData",
    "MissingChannelError",
    "WINTER_MARKERS",
    "read_c3d",
    "read_isb_benchmark",
    "read_winter_filtered",
    "read_winter_table_a1",
]
