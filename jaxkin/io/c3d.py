"""C3D reader (via the PyPI ``c3d`` package): markers in metres with gaps as NaN, analog channels.

A point whose residual is negative in the file (not seen by the cameras) is NaN. Point
coordinates are converted from POINT:UNITS (mm, cm or m) to m. Analog channels are returned as
scaled by the file (ANALOG:SCALE, GEN_SCALE, OFFSET), at the analog rate, with their units from
ANALOG:UNITS when present. A point label that repeats gets "#2", "#3", ... appended. Force-plate parameters (FORCE_PLATFORM group) are returned raw.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxkin.io._text import check_file
from jaxkin.io.markers import MarkerData

__all__ = ["C3DData", "read_c3d"]

_LENGTH = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}


@dataclasses.dataclass(frozen=True)
class C3DData:
    """Contents of a C3D file.

    Attributes:
        points: MarkerData (m, lab axes "x", "y", "z" of the file; NaN = not seen).
        residual: (T, n_points) camera residuals (file units; -1 where invalid).
        analog: (T_a, n_analog) analog samples (file units after scaling), T_a = T * per-frame.
        analog_labels: names of the analog channels.
        analog_units: units of the analog channels ("" if not given).
        analog_rate_hz: analog sample rate (Hz).
        force_platform: dict of FORCE_PLATFORM parameters (numpy arrays / strings), may be empty.
        point_units: POINT:UNITS as in the file.
    """

    points: MarkerData
    residual: np.ndarray
    analog: np.ndarray
    analog_labels: list
    analog_units: list
    analog_rate_hz: float
    force_platform: dict
    point_units: str

    def analog_channel(self, label: str) -> np.ndarray:
        """(T_a,) samples of one analog channel; ValueError naming the label when absent."""
        if label not in self.analog_labels:
            raise ValueError(
                f"analog channel {label!r} not in the file; available: {', '.join(self.analog_labels)}"
            )
        return self.analog[:, self.analog_labels.index(label)]


def _param(reader, group: str, name: str):
    g = reader.get(group)
    if g is None:
        return None
    return g.get(name)


def read_c3d(path, length_points: bool = True) -> C3DData:
    """Read a C3D file.

    Args:
        path: the .c3d file.
        length_points: convert point coordinates from POINT:UNITS to m (default). Files that store
            model outputs as points (Plug-in Gait angles in deg, moments in N mm) need
            ``length_points=False`` to read those in file units.

    Returns:
        C3DData.

    Raises:
        FileNotFoundError: no such file.
        ValueError: not a readable C3D file, or unknown POINT:UNITS.
    """
    import c3d

    path = check_file(path)
    try:
        with open(path, "rb") as handle:
            reader = c3d.Reader(handle)
            labels = [s.strip(" \x00") for s in reader.point_labels]
            alabels = [s.strip(" \x00") for s in reader.analog_labels]
            frames = [(pts.copy(), an.copy()) for _, pts, an in reader.read_frames()]
            units = _param(reader, "POINT", "UNITS")
            units = units.string_value.strip(" \x00") if units is not None else "mm"
            aunits_p = _param(reader, "ANALOG", "UNITS")
            aunits = (
                [s.strip(" \x00") for s in np.atleast_1d(aunits_p.string_array)]
                if aunits_p is not None
                else []
            )
            fp = {}
            g = reader.get("FORCE_PLATFORM")
            if g is not None:
                for pname, par in g.param_items():
                    try:
                        if not par.dimensions:  # a scalar
                            fp[pname] = (
                                par.int16_value if par.bytes_per_element == 2 else par.float_value
                            )
                        elif par.bytes_per_element == -1:
                            fp[pname] = [s.strip() for s in np.atleast_1d(par.string_array)]
                        elif par.bytes_per_element == 2:
                            fp[pname] = np.array(par.int16_array)
                        else:
                            fp[pname] = np.array(par.float_array)
                    except (ValueError, TypeError, AttributeError, AssertionError):
                        fp[pname] = par.bytes_value  # unusual shape: keep the raw bytes
            point_rate = float(reader.point_rate)
            analog_rate = float(reader.analog_rate)
            first = int(reader.first_frame)
    except (ValueError, AssertionError, EOFError, OSError, KeyError) as e:
        if isinstance(e, FileNotFoundError):
            raise
        raise ValueError(f"{path.name}: not a readable C3D file ({e})") from e
    if units not in _LENGTH:
        raise ValueError(f"{path.name}: POINT:UNITS {units!r} not one of {list(_LENGTH)}")
    # repeated labels (some files store model points under a marker's name): the k-th repeat
    # of NAME becomes "NAME#k" (k = 2, 3, ...), so no column is silently dropped
    seen: dict[str, int] = {}
    unique = []
    for n in labels:
        seen[n] = seen.get(n, 0) + 1
        unique.append(n if seen[n] == 1 else f"{n}#{seen[n]}")
    labels = unique
    if not frames:
        raise ValueError(f"{path.name}: no frames")
    P = np.stack([f[0] for f in frames])  # (T, n, 5): x y z residual cameras
    xyz = P[:, :, :3] * (_LENGTH[units] if length_points else 1.0)
    resid = P[:, :, 3]
    xyz[resid < 0] = np.nan
    T = len(frames)
    markers = {name: xyz[:, i, :] for i, name in enumerate(labels)}
    pts = MarkerData(
        time_s=(np.arange(T) + first - 1) / point_rate,
        markers=markers,
        rate_hz=point_rate,
        axes=("x", "y", "z"),
        source=str(path),
    )
    if frames[0][1].size:
        analog = np.concatenate([f[1].T for f in frames], axis=0)  # (T * per_frame, n_analog)
    else:
        analog = np.zeros((0, len(alabels)))
    aunits = (aunits + [""] * len(alabels))[: len(alabels)]
    return C3DData(
        points=pts,
        residual=resid,
        analog=analog,
        analog_labels=alabels,
        analog_units=aunits,
        analog_rate_hz=analog_rate,
        force_platform=fp,
        point_units=units,
    )
