"""Point-to-point motion profiles and a cone (precession) path, vectorised over time.

Every profile moves a scalar ``q`` from ``q0`` to ``q1`` in time ``T`` and returns
``(q, qd, qdd)`` with the shape of ``t`` (broadcast with ``q0``, ``q1``); outside ``[0, T]``
it holds the end value with zero rate and acceleration. Implemented with ``jnp.where`` so that
values and gradients are finite everywhere (also at the switching times).

References:
    J. J. Craig, Introduction to Robotics, 3rd ed., ch. 7 (cubic and quintic polynomials,
    linear segments with parabolic blends).
    S.-P. Kim, Kinematic and dynamic analysis of a spherical three degree of freedom joint
    rehabilitation exercise equipment (2009) (the profiles of its simulations; spec section 9).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxkin import spatial
from jaxkin.numerics import real_array

__all__ = ["cubic", "quintic", "bang_bang", "trapezoid", "cone"]


def _hold(t, T, q0, q1, q, qd, qdd):
    """Hold q0 before 0 and q1 after T, with zero rate and acceleration."""
    before, after = t < 0, t > T
    q = jnp.where(before, q0, jnp.where(after, q1, q))
    z = jnp.zeros_like(qd)
    return q, jnp.where(before | after, z, qd), jnp.where(before | after, z, qdd)


_TRACED = (TypeError, jax.errors.ConcretizationTypeError, jax.errors.TracerArrayConversionError)


def _profile_inputs(t, q0, q1, **params):
    """(t, q0, q1, *params) as real arrays: q0, q1 broadcast with t, and each parameter (T, v0,
    t_a: usually scalars, or one per coordinate of q0) broadcasts with them."""
    t = real_array(t, "t")
    q0, q1 = real_array(q0, "q0"), real_array(q1, "q1")
    out = [real_array(v, nm) for nm, v in params.items()]
    shape = t.shape
    for nm, q in (("q0", q0), ("q1", q1), *zip(params, out)):
        try:
            shape = jnp.broadcast_shapes(shape, q.shape)
        except ValueError:
            raise ValueError(
                f"{nm} must broadcast with t, q0 and q1 (shape {shape}), got shape {q.shape}"
            ) from None
    return (t, q0, q1, *out)


def _check_T(T):
    try:
        bad = float(T) <= 0
    except _TRACED:
        return  # a tracer: cannot check at trace time
    if bad:
        raise ValueError(f"T must be > 0 (duration in s), got {T!r}")


def cubic(t, q0, q1, T):
    """Cubic polynomial with zero end rates.

    Args:
        t: time samples, any shape (s).
        q0, q1: start and end values.
        T: duration (s), > 0.

    Returns:
        (q, qd, qdd): ``q = q0 + D (3 tau^2 - 2 tau^3)``, tau = t / T, D = q1 - q0.
    """
    t, q0, q1, T = _profile_inputs(t, q0, q1, T=T)
    _check_T(T)
    D = q1 - q0
    tau = jnp.clip(t / T, 0.0, 1.0)
    q = q0 + D * (3 * tau**2 - 2 * tau**3)
    qd = (6 * D / T) * (tau - tau**2)
    qdd = (6 * D / T**2) * (1 - 2 * tau)
    return _hold(t, T, q0, q1, q, qd, qdd)


def quintic(t, q0, q1, T, v0=0.0):
    """Quintic polynomial from (q0, v0, zero acceleration) to (q1, rest, zero acceleration).

    With the displacement ``D = q1 - q0 - v0 T`` left after the start rate and ``V = -v0 T``,
    ``q = q0 + v0 T tau + c3 tau^3 + c4 tau^4 + c5 tau^5`` with ``c3 = 10 D - 4 V``,
    ``c4 = -15 D + 7 V``, ``c5 = 6 D - 3 V`` (the six boundary conditions solved); with
    ``v0 = 0`` it is the rest-to-rest minimum-jerk shape ``q0 + D (10 tau^3 - 15 tau^4 +
    6 tau^5)``. Like every profile here it holds q0 (with zero rate) before 0 and q1 after T.

    Args:
        t: time samples, any shape (s).
        q0, q1: start and end values (broadcast with t).
        T: duration (s), > 0.
        v0: start rate (units of q per s; 0: start at rest).

    Returns:
        (q, qd, qdd).
    """
    t, q0, q1, T, v0 = _profile_inputs(t, q0, q1, T=T, v0=v0)
    _check_T(T)
    tau = jnp.clip(t / T, 0.0, 1.0)
    D = q1 - q0 - v0 * T
    V = -v0 * T
    c3, c4, c5 = 10 * D - 4 * V, -15 * D + 7 * V, 6 * D - 3 * V
    q = q0 + v0 * T * tau + c3 * tau**3 + c4 * tau**4 + c5 * tau**5
    qd = v0 + (3 * c3 * tau**2 + 4 * c4 * tau**3 + 5 * c5 * tau**4) / T
    qdd = (6 * c3 * tau + 12 * c4 * tau**2 + 20 * c5 * tau**3) / T**2
    return _hold(t, T, q0, q1, q, qd, qdd)


def bang_bang(t, q0, q1, T):
    """Constant acceleration then constant deceleration (triangular rate), a = 4 D / T^2.

    Returns:
        (q, qd, qdd): first half ``q0 + a t^2 / 2``, second half ``q1 - a (T - t)^2 / 2``.
    """
    t, q0, q1, T = _profile_inputs(t, q0, q1, T=T)
    _check_T(T)
    D = q1 - q0
    a = 4 * D / T**2
    tc = jnp.clip(t, 0.0, T)
    first = tc <= T / 2
    r = T - tc
    q = jnp.where(first, q0 + 0.5 * a * tc**2, q1 - 0.5 * a * r**2)
    qd = jnp.where(first, a * tc, a * r)
    qdd = jnp.where(first, a * jnp.ones_like(tc), -a * jnp.ones_like(tc))
    return _hold(t, T, q0, q1, q, qd, qdd)


def trapezoid(t, q0, q1, T, t_a=0.1):
    """Constant velocity with constant-acceleration ramps of length ``t_a`` at both ends.

    The cruise rate ``v = D / (T - t_a)`` makes the total displacement exactly D; the ramp
    acceleration is ``a = v / t_a``; the cruise section is ``t_a <= t <= T - t_a``.

    Args:
        t: time samples (s).
        q0, q1: start and end values.
        T: duration (s).
        t_a: ramp duration (s), 0 < t_a <= T / 2.

    Returns:
        (q, qd, qdd).
    """
    t, q0, q1, T, t_a = _profile_inputs(t, q0, q1, T=T, t_a=t_a)
    _check_T(T)
    try:
        bad = not 0 < float(t_a) <= float(T) / 2
    except _TRACED:
        bad = False
    if bad:
        raise ValueError(f"t_a must be in (0, T/2] (ramp time in s), got {t_a!r} with T={T!r}")
    D = q1 - q0
    v = D / (T - t_a)
    a = v / t_a
    tc = jnp.clip(t, 0.0, T)
    r = T - tc
    ramp_up = tc <= t_a
    ramp_dn = tc > T - t_a
    one = jnp.ones_like(tc)
    q = jnp.where(
        ramp_up,
        q0 + 0.5 * a * tc**2,
        jnp.where(ramp_dn, q1 - 0.5 * a * r**2, q0 + 0.5 * a * t_a**2 + v * (tc - t_a)),
    )
    qd = jnp.where(ramp_up, a * tc, jnp.where(ramp_dn, a * r, v * one))
    qdd = jnp.where(ramp_up, a * one, jnp.where(ramp_dn, -a * one, 0.0 * one))
    return _hold(t, T, q0, q1, q, qd, qdd)


CONE_MODES = ("precession", "rigid")


def cone(t, tilt, rate, mode="precession"):
    """A plate normal sweeping a cone of half-angle ``tilt`` about the world Z axis.

    The turning angle is ``psi = rate * t`` (no clamping). The start orientation is
    ``Rx(-tilt)``.

    * ``"precession"`` (wobble without spin): ``R = Rz(psi) Rx(-tilt) Rz(-psi)``,
      ``omega = rate (e_Z - a)``, ``omega_dot = -rate^2 (e_Z x a)`` with ``a = R e_z``.
    * ``"rigid"`` (rotation about Z): ``R = Rz(psi) Rx(-tilt)``, ``omega = rate e_Z``,
      ``omega_dot = 0``.

    Args:
        t: time samples (s), any shape S.
        tilt: cone half-angle (rad).
        rate: turning rate about Z (rad/s).
        mode: "precession" or "rigid" (static).

    Returns:
        (R (S, 3, 3), omega (S, 3), omega_dot (S, 3)), world frame.
    """
    if mode not in CONE_MODES:
        raise ValueError(f"mode must be one of {CONE_MODES}, got {mode!r}")
    t = real_array(t, "t")
    tilt, rate = real_array(tilt, "tilt", ()), real_array(rate, "rate", ())
    psi = rate * t
    Cb = spatial.rotx(-tilt)
    flat = psi.reshape(-1)

    def one(p):
        Rz = spatial.rotz(p)
        if mode == "rigid":
            R = Rz @ Cb
            w = rate * jnp.array([0.0, 0.0, 1.0], dtype=R.dtype)
            return R, w, jnp.zeros_like(w)
        R = Rz @ Cb @ spatial.rotz(-p)
        a = R[:, 2]
        ez = jnp.zeros_like(a).at[2].set(1.0)
        w = rate * (ez - a)
        wd = -(rate**2) * jnp.cross(ez, a)
        return R, w, wd

    R, w, wd = jax.vmap(one)(flat)
    S = psi.shape
    return R.reshape(S + (3, 3)), w.reshape(S + (3,)), wd.reshape(S + (3,))
