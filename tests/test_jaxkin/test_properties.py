"""Property tests of the core (hypothesis): rotations round-trip, RNEA and CRBA structure.

Examples are derandomized (the same every run, CI reproducible), few, and without deadline; the
dynamics functions are jitted once per topology outside the properties (every random design of a
topology shares its pytree structure, so no property recompiles).
"""

import math

import jax
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import jaxkin as jk
from jaxkin import spatial as sp
from jaxkin.testing import random_tree
from tests.helpers import TOL_F64, assert_close

# closed-form trigonometry in float64 (as in test_spatial.py)
TOL = 1e-12
# log(exp(w)) divides by sin(|w|) (>= sin(1e-3) here): round-off amplified ~1e3 (test_spatial.py)
TOL_LOG = 1e-10
# exp(log(R)) on random rotations, including angles near pi (test_spatial.py)
TOL_EXP_LOG = 1e-9
# margin from gimbal lock (rad) of the middle Euler angle, as in test_spatial.py
LOCK_MARGIN = 0.1
# angle (rad) kept below pi for the log: the generic branch holds up to pi - 1e-4
PI_MARGIN = 1e-3

PROPS = settings(
    max_examples=25,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
PROPS_DYN = settings(PROPS, max_examples=12)

angle = st.floats(-math.pi, math.pi, allow_nan=False)
unit = st.floats(-1.0, 1.0, allow_nan=False)
seed = st.integers(0, 2**31 - 1)


def _wrap(a):
    """Angles modulo 2 pi, in (-pi, pi]."""
    return np.angle(np.exp(1j * np.asarray(a)))


# ----------------------------------------------------------------------------- rotations


@PROPS
@given(order=st.sampled_from(sp.EULER_ORDERS), a0=angle, a2=angle, t=unit)
def test_euler_round_trip_every_order(order, a0, a2, t):
    # eager on purpose: one jit per order would compile 24 times for a few examples each
    proper = order[0].lower() == order[2].lower()
    if proper:  # middle angle in [margin, pi - margin]
        mid = 0.5 * math.pi + t * (0.5 * math.pi - LOCK_MARGIN)
    else:  # middle angle in [-pi/2 + margin, pi/2 - margin]
        mid = t * (0.5 * math.pi - LOCK_MARGIN)
    a = np.array([a0, mid, a2])
    R = np.asarray(sp.euler_to_matrix(a, order))
    assert_close(R.T @ R, np.eye(3), TOL)
    assert abs(np.linalg.det(R) - 1.0) < TOL
    b, singular = sp.matrix_to_euler(R, order)
    assert not bool(singular)
    assert_close(_wrap(np.asarray(b) - a), np.zeros(3), TOL)


_exp = jax.jit(sp.exp_so3)
_log = jax.jit(sp.log_so3)
_q2m = jax.jit(sp.quat_to_matrix)
_m2q = jax.jit(sp.matrix_to_quat)


@PROPS
@given(x=unit, y=unit, z=unit, t=st.floats(0.0, 1.0))
def test_so3_log_of_exp_round_trip(x, y, z, t):
    axis = np.array([x, y, z])
    n = np.linalg.norm(axis)
    if n < 1e-3:
        axis, n = np.array([0.0, 0.0, 1.0]), 1.0
    w = axis / n * t * (math.pi - PI_MARGIN)
    R = np.asarray(_exp(w))
    assert_close(R.T @ R, np.eye(3), TOL)
    assert_close(_log(R), w, TOL_LOG)


@PROPS
@given(w=unit, x=unit, y=unit, z=unit)
def test_quaternion_rotation_round_trip_and_exp_of_log(w, x, y, z):
    q = np.array([w, x, y, z])
    n = np.linalg.norm(q)
    if n < 1e-2 or abs(w) < 1e-3 * n:  # w = 0: q and -q are both canonical
        q, n = np.array([1.0, 0.2, -0.3, 0.4]), np.linalg.norm([1.0, 0.2, -0.3, 0.4])
    qn = q / n * np.sign(q[0])  # the canonical sign, w > 0
    R = np.asarray(_q2m(q))
    assert_close(R.T @ R, np.eye(3), TOL)
    assert_close(_m2q(R), qn, TOL)
    assert_close(_q2m(_m2q(R)), R, TOL)
    # exp(log(R)) = R on the same rotations (angles up to pi)
    assert_close(_exp(_log(R)), R, TOL_EXP_LOG)


# ----------------------------------------------------------------------------- dynamics

# fixed topologies (random numbering, not depth-first); every design drawn on one of them
# shares its pytree structure, so the jitted functions below compile once per topology
_PROTOS = (random_tree(1, 3, chain=True), random_tree(2, 6, depth_first=False))
_rnea = jax.jit(jk.rnea)
_crba = jax.jit(jk.mass_matrix)


def _design(topology: int, s: int):
    proto = _PROTOS[topology]
    return random_tree(
        s,
        proto.nb,
        parents=proto.parents,
        kinds=proto.kinds,
        p_coordinate_axis=0.0,
        exploit_structure=False,
    )


@PROPS_DYN
@given(topology=st.sampled_from((0, 1)), s=seed, alpha=st.floats(-2.0, 2.0))
def test_rnea_affine_in_qdd_and_equal_to_crba(topology, s, alpha):
    model = _design(topology, s)
    rng = np.random.default_rng(s)
    q, qd, x, y = (rng.normal(size=model.nb) for _ in range(4))
    tx, ty = np.asarray(_rnea(model, q, qd, x)), np.asarray(_rnea(model, q, qd, y))
    t_mix = np.asarray(_rnea(model, q, qd, alpha * x + (1.0 - alpha) * y))
    h = np.asarray(_rnea(model, q, qd, np.zeros(model.nb)))
    # float64 round-off relative to the torques' size (TOL_F64 is for O(100) N m)
    scale = max(1.0, np.abs([tx, ty, t_mix]).max() / 100.0)
    # tau(alpha x + (1 - alpha) y) = alpha tau(x) + (1 - alpha) tau(y): affine in qdd
    assert_close(t_mix, alpha * tx + (1.0 - alpha) * ty, TOL_F64 * scale * (1 + abs(alpha)))
    # tau(qdd) = M(q) qdd + tau(qdd = 0): CRBA's M is RNEA's linear part
    M = np.asarray(_crba(model, q))
    assert_close(M @ x + h, tx, TOL_F64 * scale)


@PROPS_DYN
@given(topology=st.sampled_from((0, 1)), s=seed)
def test_mass_matrix_symmetric_positive_definite(topology, s):
    model = _design(topology, s)
    q = np.random.default_rng(s).normal(size=model.nb) * 2.0
    M = np.asarray(_crba(model, q))
    assert_close(M, M.T, TOL)
    lam = np.linalg.eigvalsh(0.5 * (M + M.T))
    # every joint moves a body of mass >= 0.5 kg and inertia >= O(1e-3) kg m^2: well conditioned
    assert lam.min() > 1e-9 * lam.max() > 0, lam
    np.linalg.cholesky(M)  # raises if M is not positive definite
