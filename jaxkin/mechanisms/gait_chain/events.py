"""Trial-level utilities of the gait chain: walking direction (spec 1.1), gait events and the
normalised gait cycle (spec 8.4).

:func:`gait_events` finds foot strikes and toe-offs by threshold crossings of a plate's vertical
force (concrete data only); :func:`normalize_cycle` resamples a signal over one cycle to
0..100 %; :func:`align_walking_direction` turns a trial walked along -X by 180 deg about Z.
"""

from __future__ import annotations

from collections.abc import Mapping

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.numerics import concrete, real_array

__all__ = [
    "walking_direction",
    "rotate_about_z",
    "align_walking_direction",
    "gait_events",
    "normalize_cycle",
    "zeni_events",
]


def walking_direction(O_UB) -> float:
    """+1 if the root point moves along +X over the trial, -1 along -X (concrete input only)."""
    O = np.asarray(O_UB)
    if O.ndim != 2 or O.shape[1] != 3:
        raise ValueError(f"O_UB must have shape (T, 3), got {O.shape}")
    dx = float(O[-1, 0] - O[0, 0])
    return 1.0 if dx >= 0 else -1.0


def rotate_about_z(angle, segments: Mapping | None = None, grf=None, cop=None, free_moment=None):
    """Rotate every global quantity of a trial about Z (spec 1.1; angle pi for walking in -X).

    Args:
        angle: rad; segments: dict of (T, 3, 3) rotations ("R_*") and (T, 3) points; grf, cop:
            (T, 3); free_moment: (T,) (a vertical vector: unchanged).
    Returns:
        (segments, grf, cop, free_moment) rotated (None stays None).
    Raises:
        ValueError: naming the argument: an angle that is not a real scalar, segments that is
        not a mapping of (..., 3, 3) rotations / (..., 3) points, a grf or cop not (..., 3).
    """
    angle = real_array(angle, "angle", ())
    c, s = jnp.cos(angle), jnp.sin(angle)
    z, o = jnp.zeros_like(c), jnp.ones_like(c)
    Rz = jnp.stack([jnp.stack([c, -s, z]), jnp.stack([s, c, z]), jnp.stack([z, z, o])])

    def vec3(x, name):
        x = real_array(x, name)
        if x.ndim < 1 or x.shape[-1] != 3:
            raise ValueError(f"{name} must have shape (..., 3), got {x.shape}")
        return x

    seg = None
    if segments is not None:
        if not isinstance(segments, Mapping):
            raise ValueError(f"segments must be a mapping or None, got {type(segments).__name__}")
        seg = {}
        for k, v in segments.items():
            v = vec3(v, f"segments[{k!r}]")
            if k.startswith("R_"):
                if v.ndim < 2 or v.shape[-2] != 3:
                    raise ValueError(f"segments[{k!r}] must have shape (..., 3, 3), got {v.shape}")
                seg[k] = jnp.einsum("ij,...jk->...ik", Rz, v)
            else:
                seg[k] = v @ Rz.T
    grf = None if grf is None else vec3(grf, "grf") @ Rz.T
    cop = None if cop is None else vec3(cop, "cop") @ Rz.T
    return seg, grf, cop, free_moment


def align_walking_direction(segments: Mapping, grf=None, cop=None, free_moment=None):
    """Rotate a trial walked in -X by 180 deg about Z so that it walks along +X (spec 1.1).

    Returns:
        (segments, grf, cop, free_moment, direction) with direction the detected +1 / -1.
    """
    if not isinstance(segments, Mapping) or "O_UB" not in segments:
        raise ValueError(
            f"segments must be a segment mapping with key 'O_UB', got {type(segments).__name__}"
        )
    d = walking_direction(segments["O_UB"])
    if d > 0:
        return dict(segments), grf, cop, free_moment, d
    return (*rotate_about_z(np.pi, segments, grf, cop, free_moment), d)


# ----------------------------------------------------------------------------- gait cycle


def gait_events(t, fz, threshold=20.0):
    """Foot strikes and toe-offs from the vertical ground force (spec 8.4), by threshold crossing.

    Args:
        t: (T,) s; fz: (T,) N, F_G . Z of one plate; threshold: N.
    Returns:
        (strikes, toe_offs): numpy arrays of crossing times (linear interpolation), s.
        Edge utility on concrete data (not for jit).
    Raises:
        ValueError: naming the argument: t, fz not real 1-D arrays of equal length, a threshold
        that is not a real scalar.
    """
    t = np.asarray(real_array(t, "t"), float)
    fz = np.asarray(real_array(fz, "fz"), float)
    if t.shape != fz.shape or t.ndim != 1:
        raise ValueError(f"t and fz must be 1-D of equal length, got {t.shape} and {fz.shape}")
    threshold = float(real_array(threshold, "threshold", ()))
    on = np.nan_to_num(fz, nan=0.0) > threshold
    strikes, offs = [], []
    for k in np.flatnonzero(on[1:] != on[:-1]):
        f0, f1 = np.nan_to_num(fz[k]), np.nan_to_num(fz[k + 1])
        a = (threshold - f0) / (f1 - f0) if f1 != f0 else 0.0
        tc = t[k] + a * (t[k + 1] - t[k])
        (strikes if on[k + 1] else offs).append(tc)
    return np.array(strikes), np.array(offs)


def normalize_cycle(t, y, t_start, t_end, n: int = 101):
    """Resample y(t) over one gait cycle [t_start, t_end] to 0..100 % (n points), linear interp.

    Args:
        t: (T,) s, increasing; y: (T,) or (T, k); t_start, t_end: s.
    Returns:
        (percent (n,), y (n,) or (n, k)).
    Raises:
        ValueError: naming the argument: t not a real 1-D array, y without t's length on its
        first axis, t_start / t_end not real scalars (or t_end <= t_start where concrete), n not
        an int >= 2.
    """
    t = real_array(t, "t")
    if t.ndim != 1:
        raise ValueError(f"t must be a 1-D array of sample times (s), got shape {t.shape}")
    y = real_array(y, "y")
    if y.ndim < 1 or y.shape[0] != t.shape[0]:
        raise ValueError(
            f"y must have the length of t ({t.shape}) on its first axis, got {y.shape}"
        )
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 2:
        raise ValueError(f"n must be an int >= 2 (points of the cycle), got {n!r}")
    t_start = real_array(t_start, "t_start", ())
    t_end = real_array(t_end, "t_end", ())
    tc = concrete(t_start), concrete(t_end)
    if tc[0] is not None and tc[1] is not None and not float(tc[1]) > float(tc[0]):
        raise ValueError(f"t_end must be > t_start, got {float(tc[0])} .. {float(tc[1])}")
    pct = jnp.linspace(0.0, 100.0, n)
    tq = t_start + (t_end - t_start) * pct / 100.0
    if y.ndim == 1:
        return pct, jnp.interp(tq, t, y)
    return pct, jax.vmap(lambda col: jnp.interp(tq, t, col), in_axes=1, out_axes=1)(
        y.reshape(y.shape[0], -1)
    ).reshape((n,) + y.shape[1:])


def zeni_events(t, heel_x, toe_x, sacrum_x):
    """Foot strikes and foot offs from markers (Zeni et al. 2008, the coordinate-based method).

    Along the walking direction (+X), a foot strike is a local maximum of the heel's position
    relative to the sacrum, a foot off a local minimum of the toe's position relative to it.
    Extrema at the first or last valid sample are not events (the motion may continue beyond).

    Args:
        t: (T,) s; heel_x, toe_x, sacrum_x: (T,) m, X coordinates (NaN where a marker is missing;
            such samples break the search into separate runs).
    Returns:
        (strikes, offs): numpy arrays of times (s), at the extremal samples refined by a
        parabola through the three samples around each. Edge utility on concrete data.

    References:
        J.A. Zeni, J.G. Richards, J.S. Higginson, "Two simple methods for determining gait
        events during treadmill and overground walking using kinematic data", Gait Posture 27
        (2008) 710-714.
    """
    t = np.asarray(real_array(t, "t"), float)
    arrs = [
        np.asarray(real_array(a, n), float)
        for a, n in ((heel_x, "heel_x"), (toe_x, "toe_x"), (sacrum_x, "sacrum_x"))
    ]
    if t.ndim != 1 or any(a.shape != t.shape for a in arrs):
        raise ValueError("t, heel_x, toe_x and sacrum_x must be 1-D of equal length")
    heel, toe, sac = arrs

    def extrema(y, sign):
        out = []
        for k in range(1, len(y) - 1):
            a, b, c = y[k - 1], y[k], y[k + 1]
            if not (np.isfinite(a) and np.isfinite(b) and np.isfinite(c)):
                continue
            if sign * b > sign * a and sign * b >= sign * c:
                den = a - 2 * b + c
                off = 0.5 * (a - c) / den if den != 0 else 0.0
                off = float(np.clip(off, -0.5, 0.5))
                out.append(t[k] + off * (t[k + 1] - t[k]))
        return np.array(out)

    return extrema(heel - sac, 1.0), extrema(toe - sac, -1.0)
