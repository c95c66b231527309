"""C3D reader (via the PyPI ``c3d`` package): markers in metres with gaps as NaN, analog channels.

A point whose residual is negative in the file (not seen by the cameras) is NaN. Point
coordinates are converted from POINT:UNITS (mm, cm or m) to m. Analog channels are returned as
scaled by the file (ANALOG:SCALE, GEN_SCALE, OFFSET), at the analog rate, with their units from
ANALOG:UNITS when present. A point label that repeats gets "#2", "#3", ... appended. Force-plate parameters (FORCE_PLATFORM group) are returned raw. Every other parameter group is in
``C3DData.parameters`` (group -> name -> value); :meth:`C3DData.events` reads the EVENT group,
:meth:`C3DData.marker_diameter` the marker diameter where the file stores one.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxkin.io._text import check_file
from jaxkin.io.markers import MarkerData

__all__ = ["C3DData", "PLATE_TYPES", "PlateSignal", "force_plates", "read_c3d"]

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
    parameters: dict = dataclasses.field(default_factory=dict)
    first_frame: int = 1

    def events(self) -> list[tuple[str, str, float]]:
        """The file's EVENT group as (context, label, time_s) tuples sorted by time ([] if none).

        EVENT:TIMES holds (minutes, seconds) pairs; time_s = 60 minutes + seconds, on the file's
        own clock (Vicon: frame f at (f - 1) / rate).
        """
        g = self.parameters.get("EVENT", {})
        times = g.get("TIMES")
        if times is None or not isinstance(times, np.ndarray):
            return []
        t = np.asarray(times, float).reshape(-1, 2)
        t = 60.0 * t[:, 0] + t[:, 1]
        ctx = list(g.get("CONTEXTS", [""] * len(t)))
        lab = list(g.get("LABELS", [""] * len(t)))
        n = min(len(t), len(ctx), len(lab))
        return sorted(((ctx[i], lab[i], float(t[i])) for i in range(n)), key=lambda e: e[2])

    def marker_diameter(self) -> float | None:
        """The marker diameter (m) stored by the file (PROCESSING:MarkerDiameter, in mm), or None."""
        for grp in ("PROCESSING", "SUBJECTS"):
            v = self.parameters.get(grp, {}).get("MARKERDIAMETER")
            if v is not None:
                try:
                    v = float(np.asarray(v, float).ravel()[0])
                except (TypeError, ValueError, IndexError):
                    continue
                if v > 0:
                    return v * 1e-3
        return None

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


def _param_value(par):
    """A parameter as a Python / numpy value: scalar, string list, or array (raw bytes if odd)."""
    try:
        if par.bytes_per_element == -1:
            return [s.strip() for s in np.atleast_1d(par.string_array)]
        if not par.dimensions:  # a scalar
            if par.bytes_per_element == 1:
                return par.int8_value
            return par.int16_value if par.bytes_per_element == 2 else par.float_value
        if par.bytes_per_element == 2:
            return np.array(par.int16_array)
        if par.bytes_per_element == 1:
            return np.array(par.int8_array)
        return np.array(par.float_array)
    except (ValueError, TypeError, AttributeError, AssertionError):
        return par.bytes_value  # unusual shape: keep the raw bytes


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
    size = path.stat().st_size
    if size < 512:
        raise ValueError(
            f"{path.name}: not a readable C3D file ({size} bytes; a C3D header alone is 512)"
        )
    stop = [None]
    try:
        with open(path, "rb") as handle:
            try:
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
                                    par.int16_value
                                    if par.bytes_per_element == 2
                                    else par.float_value
                                )
                            elif par.bytes_per_element == -1:
                                fp[pname] = [s.strip() for s in np.atleast_1d(par.string_array)]
                            elif par.bytes_per_element == 2:
                                fp[pname] = np.array(par.int16_array)
                            else:
                                fp[pname] = np.array(par.float_array)
                        except (ValueError, TypeError, AttributeError, AssertionError):
                            fp[pname] = par.bytes_value  # unusual shape: keep the raw bytes
                params = {}
                for gname in ("EVENT", "PROCESSING", "SUBJECTS", "TRIAL", "POINT"):
                    grp = reader.get(gname)
                    if grp is None:
                        continue
                    params[gname] = {
                        pn.upper(): _param_value(par)
                        for pn, par in grp.param_items()
                        if pn not in ("LABELS", "DESCRIPTIONS") or gname == "EVENT"
                    }
                point_rate = float(reader.point_rate)
                analog_rate = float(reader.analog_rate)
                first = int(reader.first_frame)
            except Exception:
                stop[0] = handle.tell()  # where reading stopped, for the message
                raise
    except FileNotFoundError:
        raise
    except Exception as e:  # noqa: BLE001 - a damaged file can fail anywhere in the c3d package
        # (struct.error on a short read, IndexError on a bad parameter block, ...): one error
        # class naming the file and the byte where reading stopped
        where = f" at byte {stop[0]} of {size}" if stop[0] is not None else ""
        raise ValueError(
            f"{path.name}: not a readable C3D file{where} ({type(e).__name__}: {e})"
        ) from e
    if not (np.isfinite(point_rate) and point_rate > 0):
        raise ValueError(f"{path.name}: POINT:RATE {point_rate} is not a positive number")
    if not (np.isfinite(analog_rate) and analog_rate >= 0):
        raise ValueError(f"{path.name}: ANALOG:RATE {analog_rate} is not a number >= 0")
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
        parameters=params,
        first_frame=first,
    )


# ----------------------------------------------------------------------------- force plates

_MOMENT_UNIT = {"nmm": 1e-3, "n.mm": 1e-3, "n mm": 1e-3, "nm": 1.0, "n.m": 1.0, "n m": 1.0}
PLATE_TYPES = (2, 4)


@dataclasses.dataclass(frozen=True)
class PlateSignal:
    """One force plate of a C3D file, in SI units, at the analog rate.

    Attributes:
        index: 0-based plate number in FORCE_PLATFORM.
        plate_type: FORCE_PLATFORM:TYPE (2: six channels Fx Fy Fz Mx My Mz; 4: the same after
            the 6x6 calibration matrix).
        force: (T_a, 3) N, the force the subject exerts on the plate, plate axes.
        moment: (T_a, 3) N m, its moment about the plate's reference origin, plate axes.
        R: (3, 3) plate axes in the lab frame (columns), from CORNERS.
        origin: (3,) m, the plate's reference origin in the lab frame.
        surface: m, the top surface's coordinate along the plate's z axis from the origin.
        corners: (4, 3) m, lab frame.
        notes: what was decided while reading (units, sign of ORIGIN, zeroing).
    """

    index: int
    plate_type: int
    force: np.ndarray
    moment: np.ndarray
    R: np.ndarray
    origin: np.ndarray
    surface: float
    corners: np.ndarray
    notes: tuple = ()

    def contains(self, p_xy, margin: float = 0.0) -> np.ndarray:
        """(N,) bool: lab points (N, >=2) whose x, y lie inside the plate outline grown by margin."""
        p = np.atleast_2d(np.asarray(p_xy, float))[:, :2]
        c = self.corners[:, :2]
        ctr = c.mean(axis=0)
        ax = self.R[:2, :2]  # plate x, y axes projected on the floor
        loc = (p - ctr) @ ax
        half = np.abs((c - ctr) @ ax).max(axis=0)
        return np.all(np.abs(loc) <= half + margin, axis=1)


def force_plates(data: C3DData, moment_unit: str | None = None) -> list[PlateSignal]:
    """The force plates of a C3D file as :class:`PlateSignal` (TYPE 2 and TYPE 4).

    Plate axes from CORNERS (C3D: corner 1 in the plate's +x +y quadrant, 2 in -x +y, 3 in -x -y,
    4 in +x -y): x = (c1 - c2 + c4 - c3)/2, y = (c1 - c4 + c2 - c3)/2, z = x x y (normalised,
    then orthonormalised). The plate's reference origin is the centre of the working surface
    displaced by ORIGIN (plate axes); manufacturers store ORIGIN with either sign, so the sign
    that puts the origin *below* the working surface (the physical case) is taken and recorded
    in ``notes``. TYPE 4: [F; M] = C^T v with C the CAL_MATRIX as read (6 channel rows x 6
    outputs). Baseline: when ZERO = (first, last) with first >= 1, the mean of the analog
    samples of those frames is subtracted.

    Args:
        data: from :func:`read_c3d`.
        moment_unit: override for the moment channels' unit ("Nm" or "Nmm"); default from
            ANALOG:UNITS (a file whose labels are wrong needs the override; see the study notes).
    Returns:
        list of PlateSignal (possibly empty only if USED = 0, which raises instead).
    Raises:
        ValueError: no plates in the file, a TYPE other than 2 or 4, a channel out of range, an
            unknown moment unit.
    """
    fp = data.force_platform
    used = int(np.asarray(fp.get("USED", 0)).ravel()[0]) if fp else 0
    if used < 1:
        raise ValueError(
            f"{data.points.source}: the file has no force plates (FORCE_PLATFORM:USED = 0)"
        )
    types = np.asarray(fp["TYPE"]).ravel()
    chans = np.asarray(fp["CHANNEL"]).reshape(used, -1)
    corners = np.asarray(fp["CORNERS"], float).reshape(used, 4, 3) * _LENGTH[data.point_units]
    origins = np.asarray(fp["ORIGIN"], float).reshape(used, 3) * _LENGTH[data.point_units]
    cal = fp.get("CAL_MATRIX")
    zero = np.asarray(fp.get("ZERO", [0, 0])).ravel()
    per_frame = max(1, int(round(data.analog_rate_hz / data.points.rate_hz)))
    out = []
    for k in range(used):
        notes = []
        ty = int(types[k])
        if ty not in PLATE_TYPES:
            raise ValueError(
                f"force plate {k + 1}: TYPE {ty} not supported (supported: {PLATE_TYPES})"
            )
        ch = chans[k, :6].astype(int) - 1
        if np.any(ch < 0) or np.any(ch >= data.analog.shape[1]):
            raise ValueError(f"force plate {k + 1}: CHANNEL {chans[k, :6].tolist()} out of range")
        v = data.analog[:, ch].astype(float)
        if zero.size >= 2 and zero[0] >= 1 and zero[1] >= zero[0]:
            a, b = (int(zero[0]) - 1) * per_frame, int(zero[1]) * per_frame
            v = v - v[a:b].mean(axis=0)
            notes.append(f"baseline: mean of frames {int(zero[0])}-{int(zero[1])} subtracted")
        if ty == 4:
            C = np.asarray(cal, float).reshape(-1, 6, 6)[k]
            v = v @ C  # [F; M]_i = sum_j C[j, i] v_j
        mu = moment_unit
        if mu is None:
            u = data.analog_units[ch[3]] if ch[3] < len(data.analog_units) else ""
            mu = u or "Nmm"
        key = mu.strip().lower()
        if key not in _MOMENT_UNIT:
            raise ValueError(f"moment_unit must be 'Nm' or 'Nmm', got {mu!r}")
        notes.append(f"moment unit {mu}")
        F = v[:, :3]
        M = v[:, 3:6] * _MOMENT_UNIT[key]
        c = corners[k]
        x = 0.5 * (c[0] - c[1] + c[3] - c[2])
        y = 0.5 * (c[0] - c[3] + c[1] - c[2])
        x = x / np.linalg.norm(x)
        y = y - (y @ x) * x
        y = y / np.linalg.norm(y)
        R = np.stack([x, y, np.cross(x, y)], axis=1)
        o = origins[k]
        # the origin lies below the surface: its lab z must be negative, i.e. (R o)_z < 0
        if (R @ o)[2] > 0:
            o = -o
            notes.append("ORIGIN taken with reversed sign (origin below the surface)")
        # the ground force on the subject points up: if the loaded samples say otherwise the
        # channels carry the reaction (force on the subject) and F, M are negated together
        up = -(F @ R.T)[:, 2]
        loaded = np.abs(F[:, 2]) > 0.25 * np.abs(F[:, 2]).max() if F.size else np.zeros(0, bool)
        if loaded.any() and np.median(up[loaded]) < 0:
            F, M = -F, -M
            notes.append("channels negated (they carry the force on the subject)")
        O_lab = c.mean(axis=0) + R @ o
        surface = float(-o[2])  # the surface's coordinate along z_p from the origin
        out.append(PlateSignal(k, ty, F, M, R, O_lab, surface, c, tuple(notes)))
    return out
