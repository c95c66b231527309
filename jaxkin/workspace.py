"""Workspaces by batched sampling: constant-orientation volume and tilt-and-torsion orientation
workspace of any mechanism that has a pose-feasibility test.

A feasibility test is a pure function ``fn(p, R, *args) -> () bool`` (p (3,) m, R (3, 3)), for
example :func:`jaxkin.mechanisms.pantograph_haptic.feasible` wrapped to take the design as a
trailing argument. The samplers evaluate it with ``jit(vmap(...))`` in fixed-size chunks (one
compilation per function and chunk size; the extra ``args``, e.g. a design pytree, are traced, so
sweeping designs does not recompile) and return NumPy arrays.

This module is a driver at the edge (it calls ``jax.jit``), unlike the pure kernels of the
library; the kernels it calls stay jit-free.

References:
    I. A. Bonev, J. Ryu, A new approach to orientation workspace analysis of 6-DOF parallel
    manipulators, Mechanism and Machine Theory 36 (2001): tilt-and-torsion angles.
    Spec pantograph_haptic.md sections 9.2 (COW) and 9.3 (orientation workspace).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin import spatial
from jaxkin.numerics import concrete, real_array

__all__ = [
    "grid_axes",
    "evaluate",
    "COWResult",
    "constant_orientation_workspace",
    "projection_measures",
    "tilt_torsion_matrix",
    "matrix_to_tilt_torsion",
    "OWResult",
    "orientation_workspace",
    "tilt_reach",
]

_JIT_CACHE: dict = {}


def grid_axes(lo, hi, h):
    """Grid nodes lo, lo + h, ..., <= hi (inclusive within h/1000) as a float64 NumPy array.

    When lo is a multiple of h the nodes are exactly k h, so 0 is a node.
    """
    lo, hi, h = (_finite_number(x, n) for x, n in ((lo, "lo"), (hi, "hi"), (h, "h")))
    if not h > 0:
        raise ValueError(f"h (grid spacing, m) must be positive, got {h!r}")
    if hi < lo:
        raise ValueError(f"hi must be >= lo, got lo={lo!r}, hi={hi!r}")
    n = int(np.floor((hi - lo) / h + 1e-3)) + 1
    k0 = lo / h
    if abs(k0 - round(k0)) < 1e-9:  # lo on the lattice h Z: nodes exactly k h (0 included)
        return h * (round(k0) + np.arange(n))
    return lo + h * np.arange(n)


def _compiled(fn, batch_R: bool, n_args: int):
    key = (fn, batch_R, n_args)
    if key not in _JIT_CACHE:
        in_axes = (0, 0 if batch_R else None) + (None,) * n_args
        _JIT_CACHE[key] = jax.jit(jax.vmap(fn, in_axes=in_axes))
    return _JIT_CACHE[key]


def evaluate(fn, P, R, *args, chunk: int = 8192):
    """Evaluate ``fn(p, R, *args)`` at many poses in chunks; returns a NumPy array (N, ...).

    Args:
        fn: pure function of one pose (no batch axis).
        P: (N, 3) positions, m.
        R: (3, 3) one orientation for all, or (N, 3, 3).
        *args: extra arguments passed unbatched (e.g. the design pytree); traced, not static.
        chunk: samples per compiled call; the chunk is cut to the power of two >= N for small
            N (but not below 1024) and the last chunk is padded, so a sweep compiles once per
            power of two.
    """
    if not callable(fn):
        raise ValueError(f"fn must be a callable of one pose, got {type(fn).__name__}")
    P = np.asarray(real_array(P, "P"))
    if P.ndim != 2 or P.shape[1] != 3:
        raise ValueError(f"P must have shape (N, 3), got {P.shape}")
    R = np.asarray(real_array(R, "R"))
    batch_R = R.ndim == 3
    if R.shape[-2:] != (3, 3) or (batch_R and R.shape[0] != P.shape[0]):
        raise ValueError(f"R must have shape (3, 3) or ({P.shape[0]}, 3, 3), got {R.shape}")
    if not isinstance(chunk, int) or chunk < 1:
        raise ValueError(f"chunk must be a positive int, got {chunk!r}")
    f = _compiled(fn, batch_R, len(args))
    N = P.shape[0]
    # a power of two >= min(N, 1024): few distinct sizes, so few compilations
    chunk = min(chunk, max(1024, 1 << max(N - 1, 0).bit_length()))
    outs = []
    for s in range(0, N, chunk):
        Pc = P[s : s + chunk]
        Rc = R[s : s + chunk] if batch_R else R
        k = Pc.shape[0]
        if k < chunk:  # pad to keep one trace
            Pc = np.concatenate([Pc, np.repeat(Pc[-1:], chunk - k, axis=0)])
            if batch_R:
                Rc = np.concatenate([Rc, np.repeat(Rc[-1:], chunk - k, axis=0)])
        out = f(jnp.asarray(Pc), jnp.asarray(Rc), *args)
        outs.append(jax.tree_util.tree_map(lambda x, k=k: np.asarray(x)[:k], out))
    if not outs:
        raise ValueError("P is empty")
    return jax.tree_util.tree_map(lambda *xs: np.concatenate(xs), *outs)


@dataclasses.dataclass(frozen=True)
class COWResult:
    """A sampled constant-orientation workspace."""

    mask: np.ndarray  # (nx, ny, nz) bool feasibility at the grid nodes
    xs: np.ndarray
    ys: np.ndarray
    zs: np.ndarray
    h: float
    R: np.ndarray

    @property
    def volume(self) -> float:
        """N_feasible h^3, m^3."""
        return float(self.mask.sum()) * self.h**3

    @property
    def points(self) -> np.ndarray:
        """(N_feasible, 3) feasible nodes, m."""
        X, Y, Z = np.meshgrid(self.xs, self.ys, self.zs, indexing="ij")
        return np.stack([X[self.mask], Y[self.mask], Z[self.mask]], axis=-1)

    @property
    def touches_box(self) -> bool:
        m = self.mask
        return bool(
            m[0].any()
            or m[-1].any()
            or m[:, 0].any()
            or m[:, -1].any()
            or m[:, :, 0].any()
            or m[:, :, -1].any()
        )

    def slice_at(self, z: float) -> np.ndarray:
        """(nx, ny) horizontal section at the grid height nearest to z."""
        return self.mask[:, :, int(np.argmin(np.abs(self.zs - z)))]


def constant_orientation_workspace(
    fn,
    *args,
    R=None,
    h: float = 0.005,
    box=((-0.3, 0.3), (-0.3, 0.3), (0.0, 0.5)),
    enlarge: int = 2,
    chunk: int = 8192,
) -> COWResult:
    """Constant-orientation workspace on a uniform grid (spec 9.2).

    Args:
        fn: ``fn(p, R, *args) -> () bool`` feasibility test.
        *args: passed to fn (e.g. the design).
        R: (3, 3) the fixed orientation (default I).
        h: grid spacing, m.
        box: ((x_lo, x_hi), (y_lo, y_hi), (z_lo, z_hi)) m, the sampled box.
        enlarge: how many times to grow the box by 50 % on each side that a feasible sample
            touches (0: never).

    Returns:
        COWResult (volume = N_feasible h^3).
    Raises:
        ValueError: naming the argument: fn not callable, R not a real (3, 3) array, h not a
        finite number > 0, box not a finite (3, 2) array with lo <= hi, enlarge not an int >= 0,
        chunk not an int >= 1.
    """
    if not callable(fn):
        raise ValueError(f"fn must be a callable fn(p, R, *args) -> bool, got {type(fn).__name__}")
    R = np.eye(3) if R is None else np.asarray(real_array(R, "R", (3, 3)), float)
    h = _finite_number(h, "h")
    if not h > 0:
        raise ValueError(f"h (grid spacing, m) must be positive, got {h!r}")
    box = np.asarray(real_array(box, "box"), float)
    if box.shape != (3, 2) or not np.all(np.isfinite(box)) or np.any(box[:, 1] < box[:, 0]):
        raise ValueError(
            "box must be finite ((x_lo, x_hi), (y_lo, y_hi), (z_lo, z_hi)) with lo <= hi, got "
            f"{box.tolist() if box.size < 16 else box.shape}"
        )
    if isinstance(enlarge, bool) or not isinstance(enlarge, int | np.integer) or enlarge < 0:
        raise ValueError(f"enlarge must be an int >= 0, got {enlarge!r}")
    if isinstance(chunk, bool) or not isinstance(chunk, int | np.integer) or chunk < 1:
        raise ValueError(f"chunk must be a positive int, got {chunk!r}")
    chunk = int(chunk)
    for _ in range(enlarge + 1):
        xs, ys, zs = (grid_axes(lo, hi, h) for lo, hi in box)
        X, Y, Z = np.meshgrid(xs, ys, zs, indexing="ij")
        P = np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=-1)
        mask = np.asarray(evaluate(fn, P, R, *args, chunk=chunk), bool).reshape(X.shape)
        res = COWResult(mask, xs, ys, zs, float(h), R)
        if not res.touches_box:
            break
        grow = 0.5 * (box[:, 1] - box[:, 0])
        m = mask
        lo_hit = [m[0].any(), m[:, 0].any(), m[:, :, 0].any()]
        hi_hit = [m[-1].any(), m[:, -1].any(), m[:, :, -1].any()]
        box = box + np.stack([-grow * np.array(lo_hit), grow * np.array(hi_hit)], axis=1)
    return res


def projection_measures(cow: COWResult) -> dict:
    """Size of the x-y projection (union over z) of a COW (spec 9.2).

    Returns:
        dict ``area_m2``, ``x_extent_m``, ``y_extent_m`` (node span + h), ``disc_diameter_m``
        (largest disc centred on the base axis inside the projection, to grid resolution).
    Raises:
        ValueError: ``cow`` is not a :class:`COWResult`.
    """
    if not isinstance(cow, COWResult):
        raise ValueError(
            f"cow must be a COWResult of constant_orientation_workspace, got {type(cow).__name__}"
        )
    proj = cow.mask.any(axis=2)
    h = cow.h
    if not proj.any():
        return {"area_m2": 0.0, "x_extent_m": 0.0, "y_extent_m": 0.0, "disc_diameter_m": 0.0}
    ix = np.nonzero(proj.any(axis=1))[0]
    iy = np.nonzero(proj.any(axis=0))[0]
    X, Y = np.meshgrid(cow.xs, cow.ys, indexing="ij")
    r = np.hypot(X, Y)
    r_out = r[~proj]
    r_box = min(-cow.xs[0], cow.xs[-1], -cow.ys[0], cow.ys[-1])
    radius = min(r_out.min() if r_out.size else np.inf, r_box)
    return {
        "area_m2": float(proj.sum()) * h * h,
        "x_extent_m": float(cow.xs[ix[-1]] - cow.xs[ix[0]] + h),
        "y_extent_m": float(cow.ys[iy[-1]] - cow.ys[iy[0]] + h),
        "disc_diameter_m": float(2.0 * radius)
        if proj[np.unravel_index(np.argmin(r), r.shape)]
        else 0.0,
    }


def _finite_number(x, name):
    """``x`` as a finite Python float (a concrete real scalar), else ValueError naming ``name``."""
    v = concrete(real_array(x, name, ()), float)
    if v is None or not np.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {x!r}")
    return float(v)


def tilt_torsion_matrix(phi, theta, sigma):
    """Bonev-Ryu modified Euler angles: R = Rz(phi) Ry(theta) Rz(sigma - phi) (rad, scalars)."""
    phi, theta = real_array(phi, "phi", ()), real_array(theta, "theta", ())
    sigma = real_array(sigma, "sigma", ())
    return spatial.rotz(phi) @ spatial.roty(theta) @ spatial.rotz(sigma - phi)


def matrix_to_tilt_torsion(R, eps: float = 1e-9):
    """Inverse of :func:`tilt_torsion_matrix`: (phi, theta, sigma), theta in [0, pi].

    At theta ~ 0 the azimuth is undefined: phi = 0 and sigma = atan2(R21, R11).
    """
    R = real_array(R, "R", (3, 3))
    theta = jnp.arctan2(jnp.hypot(R[0, 2], R[1, 2]), R[2, 2])
    small = jnp.hypot(R[0, 2], R[1, 2]) < eps
    phi = jnp.where(small, 0.0, jnp.arctan2(R[1, 2], R[0, 2]))
    s_m_phi = jnp.arctan2(R[2, 1], -R[2, 0])
    sigma = jnp.where(
        small,
        jnp.arctan2(R[1, 0], R[0, 0]),
        jnp.arctan2(jnp.sin(s_m_phi + phi), jnp.cos(s_m_phi + phi)),
    )
    return phi, theta, sigma


def _tt_batch(phi, theta, sigma):
    return jax.vmap(tilt_torsion_matrix)(phi, theta, sigma)


@dataclasses.dataclass(frozen=True)
class OWResult:
    """A sampled tilt-and-torsion orientation workspace at one position."""

    mask: np.ndarray  # (n_phi, n_theta, n_sigma) bool
    phis: np.ndarray
    thetas: np.ndarray
    sigmas: np.ndarray
    p: np.ndarray

    @property
    def projected(self) -> np.ndarray:
        """(n_phi, n_theta): reachable approach vectors, exists sigma feasible."""
        return self.mask.any(axis=2)

    @property
    def sigma0(self) -> np.ndarray:
        """(n_phi, n_theta): feasibility at zero torsion (nearest sampled sigma to 0)."""
        return self.mask[:, :, int(np.argmin(np.abs(self.sigmas)))]

    def reach(self, projected=None) -> np.ndarray:
        """Tilt reach per azimuth (rad), see :func:`tilt_reach`."""
        return tilt_reach(self.projected if projected is None else projected, self.thetas)

    def capability(self, sigma_zero: bool = False) -> tuple[float, float]:
        """(min over phi, max over phi) of the tilt reach, rad (NaN if theta = 0 is infeasible)."""
        r = self.reach(self.sigma0 if sigma_zero else None)
        return float(np.min(r)), float(np.max(r))


def tilt_reach(projected, thetas) -> np.ndarray:
    """theta_reach(phi): the largest sampled theta with every theta' <= theta reachable.

    Args:
        projected: (n_phi, n_theta) bool. thetas: (n_theta,) ascending, starting at 0.

    Returns:
        (n_phi,) rad; NaN where theta = 0 itself is not reachable.
    """
    projected = concrete(real_array(projected, "projected"))
    if projected is None or projected.ndim != 2 or projected.shape[1] == 0:
        raise ValueError(
            f"projected must be a concrete (n_phi, n_theta) bool array, got "
            f"{np.shape(projected) if projected is not None else 'a traced value'}"
        )
    projected = projected != 0
    thetas = concrete(real_array(thetas, "thetas"), float)
    if thetas is None or thetas.shape != (projected.shape[1],):
        raise ValueError(
            f"thetas must be a concrete ({projected.shape[1]},) array to match projected, got "
            f"{np.shape(thetas) if thetas is not None else 'a traced value'}"
        )
    blocked = ~projected
    first = np.where(blocked.any(axis=1), blocked.argmax(axis=1), projected.shape[1])
    out = np.where(first > 0, np.asarray(thetas)[np.maximum(first - 1, 0)], np.nan)
    return out.astype(float)


def orientation_workspace(
    fn,
    p,
    *args,
    phi_step: float = np.deg2rad(10.0),
    theta_step: float = np.deg2rad(1.0),
    sigma_step: float = np.deg2rad(4.0),
    theta_max: float = np.pi / 2,
    chunk: int = 8192,
) -> OWResult:
    """Tilt-and-torsion orientation workspace at a fixed position (spec 9.3).

    Samples phi in [-pi, pi) by phi_step, theta in [0, theta_max] by theta_step and sigma in
    [-pi, pi) by sigma_step (rad), and evaluates ``fn(p, R, *args)``.

    Raises:
        ValueError: naming the argument: fn not callable, p not a real (3,) array, a step not a
        finite number > 0, theta_max not a finite number >= 0, chunk not an int >= 1.
    """
    if not callable(fn):
        raise ValueError(f"fn must be a callable fn(p, R, *args) -> bool, got {type(fn).__name__}")
    steps = {}
    for name, v in (("phi_step", phi_step), ("theta_step", theta_step), ("sigma_step", sigma_step)):
        steps[name] = _finite_number(v, name)
        if not steps[name] > 0:
            raise ValueError(f"{name} must be positive (rad), got {v!r}")
    phi_step, theta_step, sigma_step = steps.values()
    theta_max = _finite_number(theta_max, "theta_max")
    if not theta_max >= 0:
        raise ValueError(f"theta_max must be >= 0 (rad), got {theta_max!r}")
    p = np.asarray(real_array(p, "p"), float)
    if p.shape != (3,):
        raise ValueError(f"p must have shape (3,), got {p.shape}")
    if isinstance(chunk, bool) or not isinstance(chunk, int | np.integer) or chunk < 1:
        raise ValueError(f"chunk must be a positive int, got {chunk!r}")
    chunk = int(chunk)
    phis = -np.pi + phi_step * np.arange(int(np.ceil(2 * np.pi / phi_step - 1e-9)))
    thetas = grid_axes(0.0, theta_max, theta_step)
    sigmas = -np.pi + sigma_step * np.arange(int(np.ceil(2 * np.pi / sigma_step - 1e-9)))
    Ph, Th, Si = np.meshgrid(phis, thetas, sigmas, indexing="ij")
    Rs = np.asarray(
        jax.jit(_tt_batch)(
            jnp.asarray(Ph.ravel()), jnp.asarray(Th.ravel()), jnp.asarray(Si.ravel())
        )
    )
    P = np.broadcast_to(p, (Rs.shape[0], 3))
    mask = np.asarray(evaluate(fn, P, Rs, *args, chunk=chunk), bool).reshape(Ph.shape)
    return OWResult(mask, phis, thetas, sigmas, p)
