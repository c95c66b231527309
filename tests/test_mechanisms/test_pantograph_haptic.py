"""Pantograph haptic device (Yoon and Ryu 2001): the acceptance tests of spec section 12, the
reference values, the rival devices, transforms and input checks."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxkin import spatial
from jaxkin.mechanisms import haptic_rivals as hr
from jaxkin.mechanisms import pantograph_haptic as ph
from tests.helpers import TOL_F32_REL, TraceCounter, check_jit_vmap
from tests.reference import pantograph_numpy as ref

DEG = np.pi / 180.0
# spec 12 reference values are printed to 4 decimals in degrees
TOL_REF_DEG = 6e-5
# W, singular values and sensitivities printed to 5-6 significant digits
TOL_REF_REL = 5e-6
# the independent brentq/circle-intersection oracle: float64 round-off plus brentq xtol 1e-15
TOL_ORACLE = 1e-10
# T1: pose error after an IK -> FK round trip (spec 12)
TOL_ROUND_TRIP = 1e-9
# T3: two evaluations of the same derivative (closed form vs forward-mode AD), relative
TOL_AD = 1e-10
# T4, T6, T12: central differences with step 1e-7 m / rad: O(h^2) truncation + O(eps/h) round-off
TOL_FD = 1e-6
FD_STEP = 1e-7
# T5: reciprocal products of unit screws with O(0.3 m) moments
TOL_RECIPROCITY = 1e-12
# T7, T9, T10: the same closed form evaluated on permuted / mirrored inputs
TOL_SYMMETRY = 1e-12
# T8 "exact": (R0 + D) - (SL1 + D) differs from R0 - SL1 by one rounding of 0.1 m
TOL_RELABEL = 1e-14

PAPER = ph.Design.paper()
GENERAL = ph.Design.from_mm(70, 90, 150, 140, 120, 10)
GEOMETRIES = {
    "paper": PAPER,
    "L1/L2=1.4": ph.Design(L1=0.16 * 1.4 / 2.4, L2=0.16 / 2.4),
    "R0/R1=0.7": ph.Design(R0=0.128 * 0.7),
    "general": GENERAL,
}


def _pose(p_mm, uvg_deg):
    return jnp.asarray(np.asarray(p_mm) * 1e-3), ph.euler_xyz(*(np.asarray(uvg_deg) * DEG))


# jitted drivers taking the design as an argument: one compilation for every geometry
_feas_batch = jax.jit(
    jax.vmap(lambda d, p, R, s_min: ph.feasible(d, p, R, s_min=s_min), in_axes=(None, 0, 0, None))
)
_fk = jax.jit(ph.fk_solve, static_argnames=("mode", "max_iter"))
_ik_full = jax.jit(ph.ik_full, static_argnames=("branch",))
_J_batch = jax.jit(jax.vmap(ph.jacobian, in_axes=(None, 0, 0)))
_Jik_batch = jax.jit(jax.vmap(ph.jacobian_ik, in_axes=(None, 0, 0)))
_euler_batch = jax.jit(jax.vmap(lambda a: ph.euler_xyz(a[0], a[1], a[2])))


def _random_feasible(design, rng, n, box_mm=40.0, ang_deg=15.0, s_min=1e-3):
    """n random feasible poses around the design's reference pose (vectorised rejection)."""
    p_ref, _, _ = ph.reference_pose(design)
    m = 8 * n
    P = np.asarray(p_ref) + rng.uniform(-box_mm, box_mm, (m, 3)) * 1e-3 * np.array([1, 1, 0.75])
    Rs = _euler_batch(jnp.asarray(rng.uniform(-ang_deg, ang_deg, (m, 3)) * DEG))
    ok = np.asarray(_feas_batch(design, jnp.asarray(P), Rs, s_min))
    assert ok.sum() >= n, "too few feasible samples"
    idx = np.nonzero(ok)[0][:n]
    return jnp.asarray(P[idx]), Rs[idx]


# ----------------------------------------------------------------------------- reference values


def test_reference_values_baseline():
    th, ok = ph.ik(PAPER, jnp.array([0.0, 0.0, 0.27]), jnp.eye(3))
    assert bool(ok)
    np.testing.assert_allclose(np.degrees(th), [43.4325, 136.5675] * 3, atol=TOL_REF_DEG)
    np.testing.assert_allclose(
        ph.ik_full(PAPER, jnp.array([0.0, 0.0, 0.27]), jnp.eye(3)).alpha, 0.0, atol=1e-14
    )
    r = _fk(PAPER, ph.reference_theta())
    p, R, conv = r.p, r.R, r.converged
    assert bool(conv)
    np.testing.assert_allclose(p, [0.0, 0.0, 0.273137], atol=6e-7)
    np.testing.assert_allclose(R, np.eye(3), atol=1e-12)


def test_reference_values_general_pose():
    p, R = _pose([20, -10, 260], [10, -5, 15])
    sol = ph.ik_full(PAPER, p, R)
    assert bool(sol.valid)
    np.testing.assert_allclose(
        np.degrees(sol.alpha), [10.8062, -2.3080, -14.4078], atol=TOL_REF_DEG
    )
    np.testing.assert_allclose(
        np.degrees(sol.theta),
        [32.4722, 109.5408, 46.1264, 137.7045, -1.4361, 102.5221],
        atol=TOL_REF_DEG,
    )
    _, W, _ = ph.reciprocal_screws(PAPER, p, R)
    np.testing.assert_allclose(
        W.reshape(6), [0.077102, -0.076413, 0.079288, -0.077280, 0.077636, -0.075287], atol=6e-7
    )
    J = ph.jacobian(PAPER, p, R)
    sv = np.linalg.svd(np.asarray(J), compute_uv=False)
    np.testing.assert_allclose(
        sv, [22.5614, 16.4868, 15.5111, 2.98708, 2.23152, 1.75494], rtol=TOL_REF_REL * 10
    )
    np.testing.assert_allclose(
        np.linalg.svd(np.asarray(J[:, :3]), compute_uv=False),
        [22.5498, 16.2308, 15.3750],
        rtol=TOL_REF_REL * 10,
    )
    np.testing.assert_allclose(
        np.linalg.svd(np.asarray(J[:, 3:]), compute_uv=False),
        [3.52383, 3.18028, 2.74821],
        rtol=TOL_REF_REL * 10,
    )
    S = np.abs(np.linalg.inv(np.asarray(J))).sum(axis=1)
    np.testing.assert_allclose(
        S, [0.254819, 0.180334, 0.098985, 0.908281, 1.166791, 0.772718], rtol=TOL_REF_REL * 10
    )


def test_reference_values_general_geometry():
    p, R = _pose([10, 20, 250], [-8, 12, 20])
    sol = ph.ik_full(GENERAL, p, R)
    assert bool(sol.valid)
    np.testing.assert_allclose(
        np.degrees(sol.alpha), [-16.6809, -2.5696, -3.3389], atol=TOL_REF_DEG
    )
    np.testing.assert_allclose(
        np.degrees(sol.theta),
        [-13.9937, 122.7573, 19.8433, 105.2104, 37.3218, 120.0901],
        atol=TOL_REF_DEG,
    )


def test_reference_values_rivals():
    p, R = _pose([20, -10, 260], [10, -5, 15])
    s = hr.ik_full(hr.Design.paper("uci"), p, R)
    assert bool(s.valid)
    np.testing.assert_allclose(
        np.degrees(s.theta),
        [42.6329, 128.7905, 40.8588, 130.4182, 26.5744, 127.4597],
        atol=TOL_REF_DEG,
    )
    np.testing.assert_allclose(np.degrees(s.beta), [3.1415, -4.9482, -1.9016], atol=TOL_REF_DEG)
    np.testing.assert_allclose(np.degrees(s.ball_angle), [16.434, 5.108, 17.885], atol=6e-4)
    th, ok = hr.ik(hr.Design.paper("kaist"), p, R)
    assert bool(ok)
    np.testing.assert_allclose(
        np.degrees(th), [48.6972, 121.8336, 47.1093, 123.2970, 32.6998, 119.0836], atol=TOL_REF_DEG
    )


@pytest.mark.parametrize("variant,z_mm", [("uci", 268.7006), ("kaist", 229.6864)])
def test_rival_reference_heights(variant, z_mm):
    d = hr.Design.paper(variant)
    p, R = hr.reference_pose(d)
    np.testing.assert_allclose(p[2] * 1e3, z_mm, atol=1e-3)
    th, ok = hr.ik(d, p, R)
    assert bool(ok)
    np.testing.assert_allclose(th, np.tile([np.pi / 4, 3 * np.pi / 4], 3), atol=1e-12)


def test_reference_height_proposed():
    p, R, _ = ph.reference_pose(PAPER)
    np.testing.assert_allclose(p[2], 2 * 0.08 * np.cos(np.pi / 4) + 0.16, atol=1e-15)
    th, ok = ph.ik(PAPER, p, R)
    assert bool(ok)
    np.testing.assert_allclose(th, ph.reference_theta(), atol=1e-12)


@pytest.mark.parametrize("name", list(GEOMETRIES))
def test_ik_matches_numpy_oracle(name):
    d = GEOMETRIES[name]
    rng = np.random.default_rng(1)
    P, Rs = _random_feasible(d, rng, 4)
    for p, R in zip(P, Rs):
        th, al = ref.ik(d.L1, d.L2, d.L3, d.R0, d.R1, d.SL1, np.asarray(p), np.asarray(R))
        sol = ph.ik_full(d, p, R)
        np.testing.assert_allclose(sol.alpha, al, atol=TOL_ORACLE)
        np.testing.assert_allclose(sol.theta, th, atol=TOL_ORACLE)


def test_other_branch_root():
    # at R_Q = R1 on the axis with R = I the other root is alpha = pi (bar pointing up)
    sol = ph.ik_full(PAPER, jnp.array([0.0, 0.0, 0.27]), jnp.eye(3), branch=1)
    np.testing.assert_allclose(np.abs(sol.alpha), np.pi, atol=1e-12)
    # both roots satisfy the plane condition (P2) at a general pose
    p, R = _pose([10, 20, 250], [-8, 12, 20])
    for b in (0, 1):
        s = ph.ik_full(GENERAL, p, R, branch=b)
        np.testing.assert_allclose(
            s.Q @ np.zeros(3) + np.sum(s.Q * s.n, axis=1), GENERAL.RQ, atol=1e-14
        )
    s0, s1 = ph.ik_full(GENERAL, p, R, 0), ph.ik_full(GENERAL, p, R, 1)
    assert np.all(np.abs(np.asarray(s0.alpha - s1.alpha)) > 0.1)
    # intrinsic test of spec 3.2: the working root has n.(h x d) = -s < 0
    np.testing.assert_allclose(np.sum(s0.n * np.cross(s0.h, s0.d), axis=1), -s0.s, atol=1e-14)


# ----------------------------------------------------------------------------- FK


@jax.jit
def _trip(d, P, Rs):
    def one(p, R):
        sol = ph.ik_full(d, p, R)
        r = ph.fk_solve(d, sol.theta, sol.alpha + 0.05)
        return r.p, r.R, r.converged

    return jax.vmap(one)(P, Rs)


@jax.jit
def _cold(d, P, Rs):
    return jax.vmap(lambda p, R: ph.fk_solve(d, ph.ik(d, p, R)[0]))(P, Rs)


@pytest.mark.parametrize("name", list(GEOMETRIES))
def test_T1_round_trip_tracking(name):
    d = GEOMETRIES[name]
    P, Rs = _random_feasible(d, np.random.default_rng(2), 16)

    p2, R2, conv = _trip(d, P, Rs)
    assert np.all(conv)
    assert np.max(np.abs(p2 - P)) < TOL_ROUND_TRIP
    assert np.max(np.abs(R2 - Rs)) < TOL_ROUND_TRIP


@pytest.mark.parametrize("name", list(GEOMETRIES))
def test_T2_cold_start(name):
    d = GEOMETRIES[name]
    P, Rs = _random_feasible(d, np.random.default_rng(3), 24, s_min=0.05)

    r = _cold(d, P, Rs)
    assert np.all(r.converged)
    assert np.max(r.iterations) <= 6
    assert np.max(np.abs(r.p - P)) < TOL_ROUND_TRIP
    assert np.max(np.abs(r.R - Rs)) < TOL_ROUND_TRIP


def test_T6_fk_derivative_is_inverse_jacobian():
    p, R = _pose([10, 20, 250], [-8, 12, 20])
    sol = ph.ik_full(GENERAL, p, R)
    K = np.linalg.inv(np.asarray(ph.jacobian(GENERAL, p, R)))
    # central differences of the warm-started FK
    cols = []
    for k in range(6):
        dth = np.zeros(6)
        dth[k] = FD_STEP
        rp = _fk(GENERAL, sol.theta + dth, sol.alpha)
        rm = _fk(GENERAL, sol.theta - dth, sol.alpha)
        assert bool(rp.converged) and bool(rm.converged)
        v = (rp.p - rm.p) / (2 * FD_STEP)
        w = spatial.unskew((rp.R - rm.R) @ np.asarray(R).T) / (2 * FD_STEP)
        cols.append(np.concatenate([v, w]))
    K_fd = np.stack(cols, axis=1)
    assert np.max(np.abs(K_fd - K)) < TOL_FD * np.max(np.abs(K)) * 10
    # the implicit (autodiff) derivative of fk equals J^-1 to round-off
    Jp, JR = jax.jit(jax.jacfwd(lambda th: ph.fk(GENERAL, th, sol.alpha)[:2]))(sol.theta)
    Kw = np.stack([np.asarray(spatial.unskew(JR[:, :, k] @ np.asarray(R).T)) for k in range(6)], 1)
    np.testing.assert_allclose(np.vstack([Jp, Kw]), K, atol=TOL_AD * np.max(np.abs(K)))


@pytest.mark.slow
def test_fk_design_gradient_matches_finite_differences():
    p, R = _pose([10, 20, 250], [-8, 12, 20])
    sol = ph.ik_full(GENERAL, p, R)

    def z_of(L3):
        return ph.fk(GENERAL.replace(L3=L3), sol.theta, sol.alpha)[0][2]

    vg = jax.jit(jax.value_and_grad(z_of))  # one compilation for the gradient and the values
    _, g = vg(GENERAL.L3)
    fd = (vg(GENERAL.L3 + FD_STEP)[0] - vg(GENERAL.L3 - FD_STEP)[0]) / (2 * FD_STEP)
    np.testing.assert_allclose(g, fd, rtol=TOL_FD, atol=TOL_FD)


def test_fk_reports_non_convergence_instead_of_a_wrong_pose():
    # a joint vector no pose reaches: kite needs L2 >= L1 |sin theta_p| for L1 > L2
    d = GEOMETRIES["L1/L2=1.4"]
    th = jnp.tile(jnp.array([-0.2, np.pi + 0.2]), 3)
    r = _fk(d, th)
    assert not bool(r.converged) and not bool(r.validated)
    assert all(np.all(np.isfinite(np.asarray(x, float))) for x in r)
    # inconsistent legs: two legs fully stretched upwards, one folded
    th = jnp.array([1.5, 1.6, 1.5, 1.6, -1.0, 2.9])
    r = _fk(PAPER, th)
    assert not bool(r.converged)
    assert np.all(np.isfinite(np.asarray(r.p))) and np.all(np.isfinite(np.asarray(r.R)))
    # a seed that falls into the root with every bar above the handle (alpha ~ pi): it solves
    # the distance equations, but the IK (working branch) does not reproduce theta
    r = _fk(PAPER, ph.reference_theta(), jnp.full(3, np.pi - 0.05))
    assert bool(r.solved) and not bool(r.validated) and not bool(r.converged)
    assert r.theta_error > 0.1


def test_fk_assembly_mode_gate():
    th = ph.reference_theta()
    r = _fk(PAPER, th)  # default mode="reference" (same compilation as the baseline test)
    assert bool(r.converged) and bool(r.same_mode)
    assert int(r.mode) == int(ph.reference_mode(PAPER))
    # asking for the other assembly-mode label rejects this (validated) solution
    other = -int(r.mode)
    r2 = _fk(PAPER, th, mode=other)
    assert bool(r2.validated) and not bool(r2.converged)


@pytest.mark.slow
def test_fk_continuation_and_multistart():
    p, R = _pose([30, -25, 240], [12, -10, 8])
    th, ok = ph.ik(GENERAL, p, R)
    assert bool(ok)
    rc = jax.jit(lambda t: ph.fk_continuation(GENERAL, t, n_steps=6))(th)
    assert bool(rc.converged)
    np.testing.assert_allclose(rc.p, p, atol=TOL_ROUND_TRIP)
    rm = jax.jit(lambda t: ph.fk_multistart(GENERAL, t, n_grid=3, span=0.4))(th)
    assert bool(rm.converged)
    np.testing.assert_allclose(rm.R, R, atol=TOL_ROUND_TRIP)


# ----------------------------------------------------------------------------- Jacobians


def _poses_general(n=6):
    return _random_feasible(GENERAL, np.random.default_rng(4), n)


def test_T3_screw_jacobian_equals_ik_derivative():
    P, Rs = _poses_general()
    for d in (GENERAL, GEOMETRIES["L1/L2=1.4"]):
        J1 = _J_batch(d, P, Rs)
        J2 = _Jik_batch(d, P, Rs)
        scale = np.max(np.abs(J1), axis=(1, 2), keepdims=True)
        assert np.max(np.abs(J1 - J2) / scale) < TOL_AD


def test_T4_screw_jacobian_equals_central_differences():
    P, Rs = _poses_general(3)
    for p, R in zip(P, Rs):
        J = np.asarray(ph.jacobian(GENERAL, p, R))
        cols = []
        for k in range(6):
            xi = np.zeros(6)
            xi[k] = FD_STEP
            plus = ph.ik(GENERAL, p + xi[:3], spatial.exp_so3(xi[3:]) @ R)[0]
            minus = ph.ik(GENERAL, p - xi[:3], spatial.exp_so3(-xi[3:]) @ R)[0]
            cols.append((plus - minus) / (2 * FD_STEP))
        J_fd = np.stack(cols, axis=1)
        assert np.max(np.abs(J - J_fd)) < TOL_FD * np.max(np.abs(J))


def test_T5_reciprocity():
    P, Rs = _poses_general(4)
    Delta = np.block([[np.zeros((3, 3)), np.eye(3)], [np.eye(3), np.zeros((3, 3))]])
    for p, R in zip(P, Rs):
        t, W, s = ph.reciprocal_screws(GENERAL, p, R)
        t, Q, E = np.asarray(t), np.asarray(s.Q), np.asarray(s.E)
        for i in range(3):
            n, h = np.asarray(s.n[i]), np.asarray(s.h[i])
            for j, elbow in enumerate((s.A[i], s.B[i])):
                rec = np.concatenate([t[i, j], np.cross(Q[i], t[i, j])])
                passive = [(n, np.asarray(elbow)), (h, E[i])]
                passive += [(e, Q[i]) for e in np.eye(3)]  # three spherical axes through Q
                for axis, point in passive:
                    scr = np.concatenate([axis, np.cross(point, axis)])
                    assert abs(rec @ Delta @ scr) < TOL_RECIPROCITY
                # W = reciprocal product with the motor screw (axis n through M')
                Mp = GENERAL.RQ * n
                mot = np.concatenate([n, np.cross(Mp, n)])
                np.testing.assert_allclose(rec @ Delta @ mot, W[i, j], atol=TOL_RECIPROCITY)


def test_T7_three_fold_symmetry():
    P, Rs = _poses_general(4)
    Rz = np.asarray(spatial.rotz(2 * np.pi / 3))
    for p, R in zip(P, Rs):
        th = np.asarray(ph.ik(GENERAL, p, R)[0]).reshape(3, 2)
        th_rot = np.asarray(ph.ik(GENERAL, Rz @ p, Rz @ R @ Rz.T)[0]).reshape(3, 2)
        # rotating the pose by +120 deg moves leg i's configuration to leg i+1
        np.testing.assert_allclose(th_rot, np.roll(th, 1, axis=0), atol=TOL_SYMMETRY)


def test_T8_offset_relabelling():
    P, Rs = _poses_general(3)
    D = 0.03
    d2 = GENERAL.replace(R0=GENERAL.R0 + D, SL1=GENERAL.SL1 + D)
    for p, R in zip(P, Rs):
        np.testing.assert_allclose(ph.ik(d2, p, R)[0], ph.ik(GENERAL, p, R)[0], atol=TOL_RELABEL)
        np.testing.assert_allclose(
            ph.jacobian(d2, p, R), ph.jacobian(GENERAL, p, R), atol=TOL_RELABEL * 1e3, rtol=1e-12
        )


def test_T9_mirror():
    dplus = ph.Design(R0=0.140, R1=0.128)
    dminus = ph.Design(R0=0.116, R1=0.128)
    rng = np.random.default_rng(5)
    for _ in range(4):
        p = np.array([*rng.uniform(-0.03, 0.03, 2), 0.27])
        pm = p * np.array([-1, -1, 1])
        th = np.asarray(ph.ik(dplus, jnp.asarray(p), jnp.eye(3))[0]).reshape(3, 2)
        thm = np.asarray(ph.ik(dminus, jnp.asarray(pm), jnp.eye(3))[0]).reshape(3, 2)
        np.testing.assert_allclose(thm[:, 0], np.pi - th[:, 1], atol=TOL_SYMMETRY)
        np.testing.assert_allclose(thm[:, 1], np.pi - th[:, 0], atol=TOL_SYMMETRY)
        sv = np.linalg.svd(
            np.asarray(ph.jacobian(dplus, jnp.asarray(p), jnp.eye(3))[:, :3]), compute_uv=False
        )
        svm = np.linalg.svd(
            np.asarray(ph.jacobian(dminus, jnp.asarray(pm), jnp.eye(3))[:, :3]), compute_uv=False
        )
        np.testing.assert_allclose(svm, sv, rtol=TOL_SYMMETRY, atol=TOL_SYMMETRY)


def test_T10_lines_along_distal_links_collins_long():
    for z in (0.24, 0.27, 0.30):
        t, _, s = ph.reciprocal_screws(PAPER, jnp.array([0.0, 0.0, z]), jnp.eye(3))
        for i in range(3):
            for j, elbow in enumerate((s.A[i], s.B[i])):
                link = np.array(s.Q[i] - elbow)
                link /= np.linalg.norm(link)
                assert np.linalg.norm(np.cross(np.asarray(t[i, j]), link)) < TOL_SYMMETRY


def test_T11_singular_limits():
    # (a) W -> 0 as the pantograph stretches: L_m -> L1 + L2 (handle up the axis)
    zs = 0.16 + np.array([0.12, 0.14, 0.15, 0.159, 0.15999])
    W = [
        float(ph.singularity_measures(PAPER, jnp.array([0, 0, z]), jnp.eye(3))["min_abs_W"])
        for z in zs
    ]
    assert np.all(np.diff(W) < 0) and W[-1] < 0.05 * W[0]
    # (c) s -> 0: move the handle out along n_1 until leg 1's bar is normal to its plane
    xs = PAPER.L3 - np.array([0.02, 0.01, 3e-3, 1e-3, 1e-4])
    dots, Ws = [], []
    for x in xs:
        t, Wv, s = ph.reciprocal_screws(PAPER, jnp.array([x, 0.0, 0.13]), jnp.eye(3))
        dots.append(abs(float(jnp.dot(t[0, 0], t[0, 1]))))
        Ws.append(float(jnp.max(jnp.abs(Wv[0]))))
    assert np.all(np.diff(dots) > 0) and dots[-1] > 0.99
    assert np.all(np.diff(Ws) < 0) and Ws[-1] < 0.1 * Ws[0]
    # (d) L1 > L2: det J -> 0 as L_m^2 -> L1^2 - L2^2 (kite distal links collinear)
    d = ph.Design(L1=0.10, L2=0.06)
    Lm_crit = np.sqrt(0.10**2 - 0.06**2)
    c0 = np.sqrt(1.0 - 0.0)  # R_Q = R1: alpha = 0 on the axis
    dets = []
    for eps in (0.02, 0.01, 5e-3, 2e-3, 5e-4):
        z = Lm_crit + eps + d.L3 * c0
        dets.append(abs(float(jnp.linalg.det(ph.jacobian(d, jnp.array([0, 0, z]), jnp.eye(3))))))
    dets = np.asarray(dets)
    assert np.all(np.diff(dets) < 0) and dets[-1] < 0.05 * dets[0]


_rival_J = jax.jit(hr.jacobian)
_rival_Jik = jax.jit(hr.jacobian_ik)
_rival_Jfd = jax.jit(
    jax.vmap(
        lambda d, p, R, xi: (
            (
                hr.ik(d, p + xi[:3], spatial.exp_so3(xi[3:]) @ R)[0]
                - hr.ik(d, p - xi[:3], spatial.exp_so3(-xi[3:]) @ R)[0]
            )
            / (2 * FD_STEP)
        ),
        in_axes=(None, None, None, 0),
        out_axes=1,
    )
)


def test_T12_rival_jacobians():
    rng = np.random.default_rng(6)
    for variant in hr.VARIANTS:
        d = hr.Design.paper(variant)
        p0, _ = hr.reference_pose(d)
        for _ in range(3):
            p = p0 + jnp.asarray(rng.uniform(-0.03, 0.03, 3))
            R = ph.euler_xyz(*(rng.uniform(-15, 15, 3) * DEG))
            J = np.asarray(_rival_J(d, p, R))
            J_ik, ok = _rival_Jik(d, p, R)
            assert bool(ok)
            np.testing.assert_allclose(J_ik, J, atol=TOL_AD * np.abs(J).max())
            J_fd = _rival_Jfd(d, p, R, jnp.eye(6) * FD_STEP)
            assert np.max(np.abs(J_fd - J)) < TOL_FD * np.abs(J).max()


def test_T13_rrr_limit():
    np.testing.assert_allclose(np.degrees(ph.rrr_limit_angle(0.010, 0.005, 0.005)), 90.0, atol=1e-3)
    np.testing.assert_allclose(
        np.degrees(ph.rrr_limit_angle(0.010, 0.005, 0.0284)), 19.970, atol=1e-3
    )
    L = ph.rrr_offset_for_limit(20 * DEG, 0.010, 0.005)
    np.testing.assert_allclose(ph.rrr_limit_angle(0.010, 0.005, L), 20 * DEG, atol=1e-12)
    assert 0.0283 < float(L) < 0.0284  # 28.4 mm gives 19.970 deg < 20 deg


def test_feasibility_rrr_limit_nested_and_reference_feasible():
    p_ref, R_ref, _ = ph.reference_pose(PAPER)
    assert bool(ph.feasible(PAPER, p_ref, R_ref, theta_lim=20 * DEG))
    P, Rs = _random_feasible(PAPER, np.random.default_rng(7), 1)
    rng = np.random.default_rng(8)
    pts = jnp.asarray(np.c_[rng.uniform(-0.15, 0.15, (400, 2)), rng.uniform(0.1, 0.3, 400)])
    f = jax.jit(
        jax.vmap(lambda p, lim: ph.feasible(PAPER, p, jnp.eye(3), theta_lim=lim), in_axes=(0, None))
    )
    masks = [np.asarray(f(pts, lim)) for lim in (10 * DEG, 20 * DEG, 30 * DEG)]
    free = np.asarray(jax.jit(jax.vmap(lambda p: ph.feasible(PAPER, p, jnp.eye(3))))(pts))
    assert (
        np.all(masks[0] <= free) and np.all(masks[1] <= masks[0]) and np.all(masks[2] <= masks[1])
    )
    assert free.sum() > masks[2].sum() > 0


# ----------------------------------------------------------------------------- transforms


def test_transforms_jit_vmap_one_trace():
    P, Rs = _poses_general(3)
    check_jit_vmap(lambda p, R: ph.ik(GENERAL, p, R), (P, Rs), (0, 0))
    check_jit_vmap(lambda p, R: ph.jacobian(GENERAL, p, R), (P, Rs), (0, 0))
    check_jit_vmap(
        lambda p, R: hr.jacobian(hr.Design.paper("kaist"), p, R), (P[:2], Rs[:2]), (0, 0)
    )


@pytest.mark.slow
def test_fk_transforms_jit_vmap_one_trace():
    P, Rs = _poses_general(2)
    th = jax.vmap(lambda p, R: ph.ik(GENERAL, p, R)[0])(P, Rs)
    check_jit_vmap(lambda t: ph.fk(GENERAL, t), (th,), (0,))


def test_vmap_over_designs_one_trace():
    designs = [GENERAL, PAPER, GEOMETRIES["R0/R1=0.7"]]
    stacked = jax.tree_util.tree_map(lambda *x: jnp.stack([jnp.asarray(v) for v in x]), *designs)
    p, R = _pose([5, -5, 265], [3, 2, -4])
    counter = TraceCounter(lambda d: ph.jacobian(d, p, R))
    out = jax.jit(jax.vmap(counter))(stacked)
    assert counter.count == 1
    for k, d in enumerate(designs):
        np.testing.assert_allclose(out[k], ph.jacobian(d, p, R), atol=1e-12)


def test_float32():
    p, R = _pose([20, -10, 260], [10, -5, 15])
    p32, R32 = p.astype(jnp.float32), R.astype(jnp.float32)
    th32, ok = jax.jit(lambda p, R: ph.ik(PAPER, p, R))(p32, R32)
    assert th32.dtype == jnp.float32 and bool(ok)
    np.testing.assert_allclose(th32, ph.ik(PAPER, p, R)[0], rtol=TOL_F32_REL, atol=TOL_F32_REL)
    J32 = jax.jit(lambda p, R: ph.jacobian(PAPER, p, R))(p32, R32)
    assert J32.dtype == jnp.float32
    J = ph.jacobian(PAPER, p, R)
    np.testing.assert_allclose(J32, J, atol=TOL_F32_REL * np.abs(J).max())
    p2, R2, conv = jax.jit(lambda t: ph.fk(PAPER, t))(th32)
    assert p2.dtype == jnp.float32 and bool(conv)
    np.testing.assert_allclose(p2, p, atol=1e-5)


@jax.jit
def _everything(d, p, R):
    th, ok = ph.ik(d, p, R)
    J = ph.jacobian(d, p, R)
    g = jax.grad(lambda p: jnp.sum(ph.ik(d, p, R)[0]) + jnp.sum(ph.jacobian(d, p, R)))(p)
    sm = ph.singularity_measures(d, p, R)
    Jr = hr.jacobian(hr.Design.paper("kaist"), p, R)
    return th, J, g, sm, Jr, ph.feasible(d, p, R)


def test_no_nan_at_singular_or_unreachable_poses():
    bad = [
        (jnp.array([0.0, 0.0, 0.9]), jnp.eye(3)),  # out of reach
        (jnp.array([0.16, 0.0, 0.12]), jnp.eye(3)),  # s_1 = 0 exactly: bar normal to plane 1
        (jnp.array([0.0, 0.0, 0.32]), jnp.eye(3)),  # L_m = L1 + L2: fully stretched
        (jnp.array([0.0, 0.0, 0.27]), spatial.rotx(np.pi / 2)),  # handle on its side
        (jnp.zeros(3), jnp.eye(3)),
    ]
    for p, R in bad:
        outs = _everything(PAPER, p, R)
        for x in jax.tree_util.tree_leaves(outs[:-1]):
            assert np.all(np.isfinite(np.asarray(x))), (p, R)
        assert not bool(outs[-1])
    assert not bool(ph.ik(PAPER, jnp.array([0.0, 0.0, 0.9]), jnp.eye(3))[1])


def test_bad_inputs_raise_value_error_naming_the_parameter():
    with pytest.raises(ValueError, match="L1"):
        ph.Design(L1=-0.08)
    with pytest.raises(ValueError, match="SL1"):
        ph.Design(SL1=-0.01)
    with pytest.raises(ValueError, match="delta"):
        ph.Design(delta=(0.0, 1.0))
    with pytest.raises(ValueError, match="p must"):
        ph.ik(PAPER, jnp.zeros(2), jnp.eye(3))
    with pytest.raises(ValueError, match="R must"):
        ph.jacobian(PAPER, jnp.zeros(3), jnp.eye(4))
    with pytest.raises(ValueError, match="branch"):
        ph.ik(PAPER, jnp.zeros(3), jnp.eye(3), branch=2)
    with pytest.raises(ValueError, match="theta"):
        ph.fk(PAPER, jnp.zeros(5))
    with pytest.raises(ValueError, match="mode"):
        ph.fk(PAPER, jnp.zeros(6), mode="nearest")
    with pytest.raises(ValueError, match="guess"):
        ph.fk(PAPER, jnp.zeros(6), guess=jnp.zeros(4))
    with pytest.raises(ValueError, match="variant"):
        hr.Design.paper("delta")
    with pytest.raises(ValueError, match="B"):
        hr.Design(B=-0.01)
