"""MarkerData: named marker trajectories (m) on a common time base, with gap reporting."""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["MarkerData", "MissingChannelError", "gaps"]


class MissingChannelError(KeyError, ValueError):
    """A marker or channel name that the data does not have (both a KeyError and a ValueError)."""

    def __str__(self):
        return str(self.args[0]) if self.args else ""


def gaps(mask) -> list[tuple[int, int]]:
    """Runs of True in a 1-D boolean mask as (first, last) 0-based inclusive index pairs."""
    if mask is None or isinstance(mask, str | bytes):
        raise ValueError(f"mask must be a 1-D boolean array, got {mask!r}")
    try:
        mask = np.asarray(mask)
    except (TypeError, ValueError) as e:
        raise ValueError(f"mask must be a 1-D boolean array ({e})") from None
    if mask.ndim != 1 or mask.dtype.kind not in "biuf":
        raise ValueError(f"mask must be a 1-D boolean array, got shape {mask.shape} {mask.dtype}")
    mask = mask != 0
    if not mask.any():
        return []
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1) - 1
    return list(zip(starts.tolist(), ends.tolist()))


@dataclasses.dataclass(frozen=True)
class MarkerData:
    """Marker trajectories.

    Attributes:
        time_s: (T,) sample times (s).
        markers: name -> (T, D) positions (m), D = 2 (planar) or 3; NaN where the marker was not
            seen.
        rate_hz: sample rate (Hz).
        axes: names of the D coordinate axes in the file's lab frame, e.g. ("x", "y") with y up.
        source: the file read.
    """

    time_s: np.ndarray
    markers: dict
    rate_hz: float
    axes: tuple = ("x", "y")
    source: str = ""

    @property
    def names(self) -> list[str]:
        return list(self.markers)

    @property
    def n_frames(self) -> int:
        return int(self.time_s.shape[0])

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.markers[name]
        except KeyError:
            raise MissingChannelError(
                f"marker {name!r} not in {self.source or 'the data'}; available: {', '.join(self.markers)}"
            ) from None

    def missing(self) -> dict[str, list[tuple[int, int]]]:
        """Marker name -> list of gaps (first, last frame index, 0-based inclusive); only markers with gaps."""
        out = {}
        for name, xy in self.markers.items():
            g = gaps(~np.all(np.isfinite(xy), axis=1))
            if g:
                out[name] = g
        return out

    def require_complete(self, names=None, frames=None) -> None:
        """Raise ValueError if any of ``names`` (default all) has a NaN sample in ``frames``.

        Args:
            names: marker names to check (default all); unknown names raise ValueError.
            frames: optional slice or index array restricting the check.
        """
        names = self.names if names is None else list(names)
        unknown = [n for n in names if n not in self.markers]
        if unknown:
            raise ValueError(
                f"markers {unknown} not in {self.source or 'the data'}; available: {', '.join(self.markers)}"
            )
        idx = np.arange(self.n_frames) if frames is None else np.arange(self.n_frames)[frames]
        bad = []
        for n in names:
            ok = np.all(np.isfinite(self.markers[n][idx]), axis=1)
            g = gaps(~ok)
            if g:
                desc = ", ".join(f"{idx[a]}-{idx[b]}" if b > a else f"{idx[a]}" for a, b in g)
                bad.append(f"{n!r} (frames {desc}; {int((~ok).sum())} missing)")
        if bad:
            raise ValueError(
                "missing marker samples (NaN) in "
                + (self.source or "the data")
                + ": "
                + "; ".join(bad)
                + ". Choose frames without gaps, or smooth with zero weight on the gaps "
                "(jaxkin.smoothing.smooth(..., w=...)) to bridge them explicitly."
            )

    def weights(self, names) -> np.ndarray:
        """(T,) weights 1 where every listed marker is present, 0 on any gap (for smooth(w=...))."""
        ok = np.ones(self.n_frames, bool)
        for n in names:
            ok &= np.all(np.isfinite(self[n]), axis=1)
        return ok.astype(float)
