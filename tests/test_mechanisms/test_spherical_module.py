"""Spherical 3-DOF module: spec section 13 checklist, singular poses, errors, transforms."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxkin import spatial
from jaxkin.mechanisms import spherical_module as sm
from tests.helpers import TOL_F32_REL, check_jit_vmap
from tests.reference import spherical_numpy as ref

# closed forms on O(1) numbers (a few dozen flops): float64 round-off with margin
TOL_CLOSURE = 1e-12
# Newton-polished FK roots: the residual target of spec 4.4 (b)
TOL_FK_RESIDUAL = 1e-9
# FK solution sets from two methods (Brent to 1e-15 on the scan; Newton polish): pose agreement
TOL_FK_SET = 1e-8
# central differences, h = 1e-6 on O(1) functions: O(h^2) truncation + O(eps/h) round-off
TOL_FD = 1e-7
FD_H = 1e-6
# second-order central differences (h = 1e-4): O(h^2) truncation + O(eps/h^2) round-off
TOL_FD2 = 1e-6
# identities between two closed forms of our own (power, branch independence): round-off
TOL_ID = 1e-11

PAPER = sm.Design.paper()
SUBJECT = sm.Subject.paper()
# a general architecture (no symmetry of alpha1 = alpha2 = pi/2) with infeasible inputs
GENERAL = sm.Design(alpha0=0.9, alpha1=1.0, alpha2=1.1, alpha3=0.7)


# jitted entry points (the library never jits; eager op-by-op dispatch is slow in tests)
_ik = jax.jit(sm.ik, static_argnums=2)
_jac = jax.jit(sm.jacobian, static_argnums=2)
_jinv = jax.jit(sm.jacobian_inverse, static_argnums=2)
_factors = jax.jit(sm.jacobian_factors, static_argnums=2)
_axes = jax.jit(sm.joint_axes, static_argnums=2)
_half = jax.jit(sm.ik_half_angle, static_argnums=2)
_track = jax.jit(sm.fk_track, static_argnums=3)
_fk = jax.jit(sm.fk)
_fk_sub = jax.jit(sm.fk_substituted)
_select = jax.jit(sm.select_by_theta13, static_argnums=4)
_accel = jax.jit(sm.joint_accel, static_argnums=4)
_hess = jax.jit(sm.hessians, static_argnums=2)
_torques = jax.jit(sm.input_torques, static_argnums=(7, 8))
_parts = jax.jit(sm.input_torque_parts, static_argnums=5)
_wrenches = jax.jit(sm.plate_wrenches, static_argnums=4)
_rates = jax.jit(sm.dyad_joint_rates, static_argnums=3)
_fric = jax.jit(sm.friction_plate_torque, static_argnums=3)
_meas = jax.jit(sm.singularity_measures, static_argnums=2)


def _theta1_left(design, R, w, b):
    """theta1 after the left increment R <- Exp(hat(w)) R."""
    return sm.ik(design, spatial.exp_so3(w) @ R, b)[0][:, 0]


def _theta1_path(t, design, R, w, wd, b):
    """theta1 along R(t) = Exp(hat(w t + wd t^2 / 2)) R (angular velocity w, acceleration wd)."""
    return _theta1_left(design, R, w * t + 0.5 * wd * t * t, b)


_t1 = jax.jit(_theta1_left, static_argnums=3)
_t1_jac = jax.jit(jax.jacfwd(_theta1_left, argnums=2), static_argnums=3)
_path = jax.jit(_theta1_path, static_argnums=5)
_path_acc = jax.jit(jax.jacfwd(jax.jacfwd(_theta1_path)), static_argnums=5)


def _alphas(d):
    return (d.alpha0, d.alpha1, d.alpha2, d.alpha3)


def _random_R(rng, max_deg=35.0):
    w = rng.normal(size=3)
    w *= math.radians(max_deg) * rng.uniform() / np.linalg.norm(w)
    return np.asarray(spatial.exp_so3(jnp.asarray(w)))


def _rng(k):
    return np.random.default_rng(20261214 + k)


# ----------------------------------------------------------------------------- inverse position


def test_home_configuration_paper():
    # spec 2.4: (-90, 90, -90) deg for sigma = +1, (90, -90, 90) for sigma = -1
    for b in range(8):
        th, ok = sm.ik(PAPER, jnp.eye(3), b)
        sig = sm.branch_sigma(b)
        want = np.array([[-90.0 * s, 90.0 * s, -90.0 * s] for s in sig])
        np.testing.assert_allclose(np.degrees(np.asarray(th)), want, atol=1e-10)
        assert bool(ok)
    S1, S2, S3 = sm.joint_axes(PAPER, jnp.eye(3), 0)
    np.testing.assert_allclose(np.sum(np.asarray(S1) * np.asarray(S3), 1), 0.0, atol=1e-15)
    for m, g in enumerate(ref.GAMMA):
        np.testing.assert_allclose(S2[m], ref.rz(g)[:, 0], atol=1e-15)


@pytest.mark.parametrize("design", [PAPER, GENERAL], ids=["paper", "general"])
def test_ik_closure_all_branches(design):
    # spec 13.1: the DH chain (independent numpy product) reproduces R for every dyad/branch
    rng = _rng(1)
    n_ok = 0
    for _ in range(12):
        R = _random_R(rng, 35.0 if design is PAPER else 20.0)
        for b in range(8):
            th, ok = _ik(design, jnp.asarray(R), b)
            if not bool(ok):
                continue
            n_ok += 1
            for m in range(3):
                Rm = ref.chain(_alphas(design), m, np.asarray(th[m]))
                np.testing.assert_allclose(Rm, R, atol=TOL_CLOSURE)
    assert n_ok >= 12 * 8 * (1.0 if design is PAPER else 0.5)


def test_ik_branch_labels_and_half_angle_oracle():
    # spec 13.2: the +arccos root has D_m > 0; the half-angle form (paper eq. 8) agrees
    rng = _rng(2)
    for _ in range(10):
        R = _random_R(rng)
        for b in range(8):
            sig = sm.branch_sigma(b)
            th, _ = _ik(GENERAL, jnp.asarray(R), b)
            _, D = _factors(GENERAL, jnp.asarray(R), b)
            np.testing.assert_array_equal(np.sign(np.asarray(D)), sig)
            ha = _half(GENERAL, jnp.asarray(R), b)
            for m in range(3):
                t_ref = ref.theta1_half_angle(_alphas(GENERAL), R, m, sig[m])
                d1 = (float(th[m, 0]) - t_ref + math.pi) % (2 * math.pi) - math.pi
                d2 = (float(ha[m]) - t_ref + math.pi) % (2 * math.pi) - math.pi
                assert abs(d1) < TOL_CLOSURE and abs(d2) < 1e-9


def test_middle_axis_from_vectors_matches_ik_angles():
    # the trig-free s2 of joint_axes equals s2 built from the IK theta1 (spec 2.3)
    rng = _rng(3)
    for _ in range(10):
        R = jnp.asarray(_random_R(rng))
        for b in (0, 3, 6):
            th, _ = _ik(GENERAL, R, b)
            _, S2, _ = _axes(GENERAL, R, b)
            for m in range(3):
                np.testing.assert_allclose(
                    S2[m], ref.s2_axis(_alphas(GENERAL), m, float(th[m, 0])), atol=TOL_CLOSURE
                )


def test_ik_unreachable_is_invalid_and_finite():
    # alpha1 = alpha2 = pi/3: dyad 1 reaches only s1.s3 >= cos(120 deg); Rx(q) gives s1.s3 = sin q
    d = sm.Design(alpha0=math.pi / 4, alpha1=math.pi / 3, alpha2=math.pi / 3, alpha3=math.pi / 4)
    R = spatial.rotx(math.radians(-40.0))
    th, ok = sm.ik(d, R, 0)
    assert not bool(ok)
    assert np.all(np.isfinite(np.asarray(th)))
    assert bool(sm.ik(d, spatial.rotx(math.radians(5.0)), 0)[1])
    meas = sm.singularity_measures(d, R, 0)
    assert float(jnp.min(meas["reach"])) < 0


# ----------------------------------------------------------------------------- forward position


def test_fk_substituted_contains_pose_and_plate_formulas_agree():
    # spec 13.3
    rng = _rng(4)
    for _ in range(10):
        R = jnp.asarray(_random_R(rng))
        for b in (0, 5):
            th, _ = _ik(GENERAL, R, b)
            Rc, valid = _fk_sub(GENERAL, th[0, 0], th[1, 0], th[1, 1])
            assert bool(jnp.all(valid))
            err = [float(jnp.max(jnp.abs(Rc[i] - R))) for i in range(2)]
            assert min(err) < TOL_CLOSURE
            Rs, ok = _select(GENERAL, Rc, valid, th[2, 0], b)
            assert bool(ok)
            np.testing.assert_allclose(Rs, R, atol=TOL_CLOSURE)
        S3 = sm.plate_axes(GENERAL, R)
        np.testing.assert_allclose(sm.plate_from_axes(GENERAL, S3), R, atol=TOL_CLOSURE)
        np.testing.assert_allclose(
            sm.plate_from_two_axes(GENERAL, S3[0], S3[1]), R, atol=TOL_CLOSURE
        )


def test_fk_track_converges_from_nearby_start():
    rng = _rng(5)
    for _ in range(8):
        R = jnp.asarray(_random_R(rng))
        th, _ = _ik(PAPER, R, 0)
        R0 = spatial.exp_so3(jnp.asarray(rng.normal(size=3) * 0.1)) @ R
        Rt, conv = _track(PAPER, th[:, 0], R0, 30)
        assert bool(conv)
        np.testing.assert_allclose(Rt, R, atol=TOL_CLOSURE)


def test_fk_track_jvp_is_implicit_function_rule():
    # R_dot = hat(G^{-1} theta_dot) R; and against finite differences (theta and design)
    R = jnp.asarray(_random_R(_rng(6)))
    th, _ = _ik(GENERAL, R, 0)
    th1 = th[:, 0]
    track = jax.jit(lambda d, t: sm.fk_track(d, t, R)[0])
    J = jax.jit(jax.jacfwd(track, argnums=1))(GENERAL, th1)  # (3, 3, 3)
    Ginv = _jinv(GENERAL, R, 0)
    for i in range(3):
        np.testing.assert_allclose(J[..., i], spatial.skew(Ginv[:, i]) @ R, atol=TOL_ID)
        e = jnp.zeros(3).at[i].set(FD_H)
        fd = (track(GENERAL, th1 + e) - track(GENERAL, th1 - e)) / (2 * FD_H)
        np.testing.assert_allclose(J[..., i], fd, atol=TOL_FD)

    # design tangent (alpha1) by the same rule
    @jax.jit
    def f(a1):
        d = sm.Design(GENERAL.alpha0, a1, GENERAL.alpha2, GENERAL.alpha3)
        return track(d, th1)

    jd = jax.jit(jax.jacfwd(f))(GENERAL.alpha1)
    fd = (f(GENERAL.alpha1 + FD_H) - f(GENERAL.alpha1 - FD_H)) / (2 * FD_H)
    np.testing.assert_allclose(jd, fd, atol=TOL_FD)


_fk_batch = jax.jit(jax.vmap(sm.fk_details, in_axes=(None, 0)))


def _fk_sets(design, th1s):
    det = _fk_batch(design, jnp.asarray(np.asarray(th1s, float)))
    det = {k: np.asarray(v) for k, v in det.items()}
    return [
        ({k: v[i] for k, v in det.items()}, det["R"][i][det["valid"][i]]) for i in range(len(th1s))
    ]


def test_fk_all_contains_pose_even_count_residuals():
    # spec 13.4 (b)
    rng = _rng(10)
    Rs = [_random_R(rng) for _ in range(4)]
    th1s = [np.asarray(_ik(PAPER, jnp.asarray(R), k)[0][:, 0]) for k, R in enumerate(Rs)]
    for R, (det, sols) in zip(Rs, _fk_sets(PAPER, th1s)):
        n = len(sols)
        assert n % 2 == 0 and 2 <= n <= 8
        assert not bool(det["degenerate"])
        assert np.min([np.linalg.norm(S - R) for S in sols]) < TOL_FK_SET
        assert np.all(det["residual"][det["valid"]] < TOL_FK_RESIDUAL)
        np.testing.assert_allclose(np.linalg.det(sols), 1.0, atol=1e-12)
    Rf, vf = _fk(PAPER, jnp.asarray(th1s[0]))
    assert Rf.shape == (8, 3, 3) and vf.shape == (8,)
    np.testing.assert_array_equal(vf, _fk_sets(PAPER, th1s[:1])[0][0]["valid"])


# inputs of GENERAL with 0, 2, 8 real solutions (found by sampling) plus random ones
FK_INPUTS = [
    (-0.9547694726668379, 2.968425978692169, -0.44321662718660715),
    (2.7838036127885077, 0.07117311340949772, 2.9923274543394056),
    (1.8150377040280832, -1.7514585473332709, 3.071363642573507),
]


def test_fk_all_agrees_with_loop_scan():
    # spec 13.4: (b) and (c) return the same set, including an infeasible input (0 solutions)
    th1s = FK_INPUTS + [tuple(_rng(20).uniform(-math.pi, math.pi, 3))]
    counts = []
    for th1, (_det, sols) in zip(th1s, _fk_sets(GENERAL, th1s)):
        scan = ref.loop_scan_fk(_alphas(GENERAL), np.asarray(th1), n=720)
        assert len(sols) == len(scan)
        counts.append(len(scan))
        for S in scan:
            assert np.min([np.linalg.norm(S - X) for X in sols]) < TOL_FK_SET
    assert counts[:3] == [0, 2, 8]


# ----------------------------------------------------------------------------- velocity, accel


@pytest.mark.parametrize("design", [PAPER, GENERAL], ids=["paper", "general"])
def test_jacobian_vs_finite_differences_and_jacfwd(design):
    # spec 13.5: G = d theta1 / d delta for the left increment R <- Exp(delta) R
    rng = _rng(30)
    z = jnp.zeros(3)
    for _ in range(5):
        R = jnp.asarray(_random_R(rng))
        for b in (6,):  # a mixed working mode (one compile per branch: keep the test cheap)
            G = _jac(design, R, b)
            np.testing.assert_allclose(G, _t1_jac(design, R, z, b), atol=TOL_ID)
            fd = np.stack(
                [
                    (_t1(design, R, z.at[i].set(FD_H), b) - _t1(design, R, z.at[i].set(-FD_H), b))
                    / (2 * FD_H)
                    for i in range(3)
                ],
                axis=1,
            )
            np.testing.assert_allclose(G, fd, atol=TOL_FD)
            # G^{-1} closed form
            np.testing.assert_allclose(_jinv(design, R, b) @ G, np.eye(3), atol=TOL_ID)


def test_jacobian_branch_independent_for_paper_architecture():
    # spec 13.6 (and the same check fails for a general architecture: the test can fail)
    rng = _rng(31)
    for _ in range(6):
        R = jnp.asarray(_random_R(rng))
        Gs = np.stack([np.asarray(_jac(PAPER, R, b)) for b in range(8)])
        np.testing.assert_allclose(Gs, np.broadcast_to(Gs[0], Gs.shape), atol=TOL_ID)
        # closed form of spec 5.1: g = (s1 - (s1.s3) s3) / (1 - (s1.s3)^2)
        S1, _, S3 = _axes(PAPER, R, 0)
        k = np.sum(np.asarray(S1) * np.asarray(S3), 1)[:, None]
        np.testing.assert_allclose(Gs[0], (S1 - k * S3) / (1 - k**2), atol=TOL_ID)
        Gg = np.stack([np.asarray(_jac(GENERAL, R, b)) for b in (0, 7)])
        assert np.max(np.abs(Gg[0] - Gg[1])) > 1e-2


def test_hessian_second_derivative_of_ik():
    # spec 13.7: G wd + h(w) = d^2/dt^2 theta1(Exp(hat(w t + wd t^2 / 2)) R) at t = 0
    rng = _rng(32)
    for design in (PAPER, GENERAL):
        for _ in range(4):
            R = jnp.asarray(_random_R(rng))
            w, wd = jnp.asarray(rng.normal(size=3)), jnp.asarray(rng.normal(size=3))
            for b in (5,):  # a mixed working mode
                acc_ad = _path_acc(0.0, design, R, w, wd, b)
                acc = _accel(design, R, w, wd, b)
                np.testing.assert_allclose(acc, acc_ad, atol=1e-10)
                h = 1e-4
                f = lambda t, b=b, R=R, w=w, wd=wd, design=design: _path(t, design, R, w, wd, b)
                acc_fd = (f(h) - 2 * f(0.0) + f(-h)) / h**2
                np.testing.assert_allclose(acc, acc_fd, atol=TOL_FD2 * 10)
                # symmetric H
                H = _hess(design, R, b)
                np.testing.assert_allclose(H, jnp.swapaxes(H, 1, 2), atol=1e-14)


def test_dyad_joint_rates_first_component_and_closure():
    R = jnp.asarray(_random_R(_rng(33)))
    w = jnp.array([0.3, -0.2, 0.5])
    rates = _rates(GENERAL, R, w, 2)
    np.testing.assert_allclose(rates[:, 0], _jac(GENERAL, R, 2) @ w, atol=TOL_ID)
    S1, S2, S3 = _axes(GENERAL, R, 2)
    for m in range(3):  # serial chain: omega = th1d s1 + th2d s2 + th3d s3
        np.testing.assert_allclose(
            rates[m, 0] * S1[m] + rates[m, 1] * S2[m] + rates[m, 2] * S3[m], w, atol=TOL_ID
        )
    # friction hook: power of T_f equals the joint friction power
    tau_f = jnp.asarray(_rng(34).normal(size=(3, 3)))
    Tf = _fric(GENERAL, R, tau_f, 2)
    assert abs(float(Tf @ w - jnp.sum(tau_f * rates))) < TOL_ID


# ----------------------------------------------------------------------------- dynamics


def test_power_identity_and_torque_balance():
    # spec 13.8: sum T_theta theta1_dot = (G^T T_theta) . omega; G^T T_theta = T_in - ... - T_grav
    rng = _rng(40)
    for _ in range(6):
        R = jnp.asarray(_random_R(rng))
        w, wd = jnp.asarray(rng.normal(size=3)), jnp.asarray(rng.normal(size=3))
        t_ext, t_f = jnp.asarray(rng.normal(size=3)), jnp.asarray(rng.normal(size=3))
        for b in (0, 3):
            tau = _torques(GENERAL, R, w, wd, SUBJECT, t_ext, t_f, b, False)
            G = _jac(GENERAL, R, b)
            assert abs(float(tau @ (G @ w) - (G.T @ tau) @ w)) < TOL_ID * 100
            T_in, T_g = _wrenches(R, w, wd, SUBJECT, False)
            np.testing.assert_allclose(G.T @ tau, T_in - t_ext - t_f - T_g, atol=1e-10)
            inert, grav = _parts(GENERAL, R, w, wd, SUBJECT, b)
            tau0 = _torques(GENERAL, R, w, wd, SUBJECT, 0.0, 0.0, b, False)
            np.testing.assert_allclose(inert + grav, tau0, atol=1e-10)


def test_plate_wrenches_closed_forms_and_options():
    # rotation about X: T_in = Ixx qdd e_X; T_grav = m g (h + d) sin q e_X
    q, qd, qdd = 0.3, 0.7, -1.1
    R = spatial.rotx(q)
    w, wd = jnp.array([qd, 0.0, 0.0]), jnp.array([qdd, 0.0, 0.0])
    for pa in (False, True):
        for d in (0.0, 0.1):
            T_in, T_g = sm.plate_wrenches(
                R, w, wd, SUBJECT, parallel_axis=pa, plate_offset=d, g=9.8
            )
            lever = SUBJECT.com_height + d
            Ixx = SUBJECT.Ixx + (SUBJECT.mass * lever**2 if pa else 0.0)
            np.testing.assert_allclose(T_in, [Ixx * qdd, 0, 0], atol=1e-12)
            np.testing.assert_allclose(
                T_g, [SUBJECT.mass * 9.8 * lever * math.sin(q), 0, 0], atol=1e-12
            )
    # gyroscopic term against the full tensor formula
    rng = _rng(41)
    R = jnp.asarray(_random_R(rng))
    w, wd = jnp.asarray(rng.normal(size=3)), jnp.asarray(rng.normal(size=3))
    I_G = R @ jnp.diag(jnp.array([SUBJECT.Ixx, SUBJECT.Iyy, SUBJECT.Izz])) @ R.T
    T_in, _ = sm.plate_wrenches(R, w, wd, SUBJECT)
    np.testing.assert_allclose(T_in, I_G @ wd + jnp.cross(w, I_G @ w), atol=1e-12)


def test_damper_subject_torque_signs():
    R = jnp.asarray(_random_R(_rng(42)))
    w = jnp.array([0.2, -0.4, 0.1])
    Tp = sm.damper_subject_torque(PAPER, R, w, 100.0)
    assert float(Tp @ w) > 0
    G = sm.jacobian(PAPER, R)
    np.testing.assert_allclose(Tp @ w, 100.0 * jnp.sum((G @ w) ** 2), rtol=1e-12)
    np.testing.assert_allclose(sm.damper_subject_torque(PAPER, R, w, 100.0, sign="paper"), -Tp)


def test_published_values_of_spec_14():
    # pitch balance start: plate torque T_in - T_grav about n is +217.2 N m (printed digit)
    q0 = -math.radians(20.0)
    qdd0 = 6 * math.radians(40.0) / 2.0**2
    R = spatial.rotx(q0)
    T_in, T_g = sm.plate_wrenches(R, jnp.zeros(3), jnp.array([qdd0, 0.0, 0.0]), SUBJECT)
    assert round(float((R.T @ (T_in - T_g))[0]), 1) == 217.2
    # pitch load bang-bang at t = 1 s: q = 0, qd = 4 D / T^2 * 1; T_paper about n = -52.4 N m
    qd = 4 * math.radians(40.0) / 2.0**2
    Tpaper = sm.damper_subject_torque(
        PAPER, jnp.eye(3), jnp.array([qd, 0.0, 0.0]), 100.0, sign="paper"
    )
    assert round(float(Tpaper[0]), 1) == -52.4


# ----------------------------------------------------------------------------- singular poses


def _singular_pose():
    """A pose with s3^(1) = s1^(1) (type-I, D_1 = 0 for the paper architecture)."""
    v1 = np.asarray(sm.plate_axes_local(PAPER))[0]
    s1 = np.asarray(sm.base_axes(PAPER))[0]
    ax = np.cross(v1, s1)
    ang = math.atan2(np.linalg.norm(ax), v1 @ s1)
    return np.asarray(spatial.rot_axis(jnp.asarray(ax / np.linalg.norm(ax)), ang))


def _outs(rv, a1, R):
    """A sum of every closed-form output at Exp(rv) R (design alpha1 = a1)."""
    design = sm.Design(PAPER.alpha0, a1, PAPER.alpha2, PAPER.alpha3)
    w, wd = jnp.array([0.1, 0.2, 0.3]), jnp.array([0.0, 0.1, 0.0])
    Rp = spatial.exp_so3(rv) @ R
    th, _ = sm.ik(design, Rp, 0)
    G = sm.jacobian(design, Rp, 0)
    tau = sm.input_torques(design, Rp, w, wd, SUBJECT)
    meas = sm.singularity_measures(design, Rp, 0)
    return jnp.sum(th) + jnp.sum(G) * 1e-8 + jnp.sum(tau) * 1e-8 + meas["inv_cond"]


_outs_jit = jax.jit(_outs)
_outs_grad = jax.jit(jax.grad(_outs, argnums=(0, 1)))


@pytest.mark.parametrize("offset", [0.0, 1e-9, 1e-6])
def test_no_nan_at_or_near_singular_pose(offset):
    R = jnp.asarray(spatial.rotx(offset) @ _singular_pose())
    S1, _, S3 = _axes(PAPER, R, 0)
    if offset == 0.0:
        assert abs(float(S1[0] @ S3[0]) - 1.0) < 1e-12
    val = _outs_jit(jnp.zeros(3), PAPER.alpha1, R)
    grad, gd = _outs_grad(jnp.zeros(3), PAPER.alpha1, R)
    assert np.isfinite(float(val)) and np.all(np.isfinite(np.asarray(grad)))
    assert np.isfinite(float(gd))
    assert np.all(np.isfinite(np.asarray(_hess(PAPER, R, 0))))
    assert np.all(np.isfinite(np.asarray(_fk(PAPER, _ik(PAPER, R, 0)[0][:, 0])[0])))
    if offset == 0.0:
        assert not bool(_ik(PAPER, R, 0)[1])  # rho = 0 on the leg boundary
        assert float(_meas(PAPER, R, 0)["cond"]) > 1e3


# ----------------------------------------------------------------------------- errors


def test_bad_inputs_raise_value_error_naming_the_parameter():
    R = jnp.eye(3)
    for bad in (8, -1, "a", True, (1, 0, 1), (1, 1), 2.0):
        with pytest.raises(ValueError, match="branch"):
            sm.ik(PAPER, R, bad)
    with pytest.raises(ValueError, match="R must have shape"):
        sm.ik(PAPER, jnp.eye(4))
    with pytest.raises(ValueError, match="R must have shape"):
        sm.jacobian(PAPER, jnp.zeros(3))
    with pytest.raises(ValueError, match="alpha1"):
        sm.ik(sm.Design(alpha1=0.0), R)
    with pytest.raises(ValueError, match="alpha2"):
        sm.jacobian(sm.Design(alpha2=math.pi), R)
    with pytest.raises(ValueError, match="alpha3"):
        sm.ik(sm.Design(alpha3=math.pi / 2), R)
    with pytest.raises(ValueError, match="omega"):
        sm.input_torques(PAPER, R, jnp.zeros(2), jnp.zeros(3), SUBJECT)
    with pytest.raises(ValueError, match="t_ext"):
        sm.input_torques(PAPER, R, jnp.zeros(3), jnp.zeros(3), SUBJECT, t_ext=jnp.zeros(2))
    with pytest.raises(ValueError, match="subject"):
        sm.input_torques(PAPER, R, jnp.zeros(3), jnp.zeros(3), None)
    with pytest.raises(ValueError, match="theta_in"):
        sm.fk(PAPER, jnp.zeros(2))
    with pytest.raises(ValueError, match="sign"):
        sm.damper_subject_torque(PAPER, R, jnp.zeros(3), 1.0, sign="up")
    assert sm.branch_sigma((1, -1, 1)) == (1, -1, 1)
    assert sm.branch_sigma(0) == (1, 1, 1) and sm.branch_sigma(7) == (-1, -1, -1)


# ----------------------------------------------------------------------------- transforms


def _poses(n, seed):
    rng = _rng(seed)
    return jnp.asarray(np.stack([_random_R(rng) for _ in range(n)]))


def test_jit_vmap_one_trace_ik_jacobian_torques():
    Rs = _poses(6, 50)
    W = jnp.asarray(_rng(51).normal(size=(6, 3)))
    check_jit_vmap(lambda d, R: sm.ik(d, R, 3), (PAPER, Rs), (None, 0))
    check_jit_vmap(lambda d, R: sm.jacobian(d, R, 0), (GENERAL, Rs), (None, 0))
    check_jit_vmap(
        lambda d, R, w: sm.input_torques(d, R, w, -w, SUBJECT, branch=5),
        (GENERAL, Rs, W),
        (None, 0, 0),
    )
    # vmap over designs (jax.vmap(f, in_axes=(0, None))) equals the loop over designs
    designs = jax.tree_util.tree_map(lambda x: jnp.asarray(x) + jnp.linspace(0, 0.1, 6), GENERAL)
    Gb = jax.jit(jax.vmap(lambda d: sm.jacobian(d, Rs[0], 0)))(designs)
    for i in range(6):
        di = jax.tree_util.tree_map(lambda x, i=i: x[i], designs)
        np.testing.assert_allclose(Gb[i], _jac(di, Rs[0], 0), atol=TOL_ID)


def test_fk_under_vmap_matches_loop():
    th = np.asarray(_rng(52).uniform(-math.pi, math.pi, (2, 3)))
    batch = _fk_sets(PAPER, th)
    for i in range(2):
        Ri, vi = _fk(PAPER, jnp.asarray(th[i]))
        np.testing.assert_array_equal(batch[i][0]["valid"], vi)
        loop = np.asarray(Ri)[np.asarray(vi)]
        assert len(loop) == len(batch[i][1])
        for S in loop:  # same set (the eigen-solver's order may differ)
            assert np.min([np.linalg.norm(S - X) for X in batch[i][1]]) < 1e-10


def test_float32_matches_float64():
    Rs = _poses(5, 53)
    w = jnp.array([0.3, -0.2, 0.4])
    f = jax.jit(
        lambda R, w: (
            sm.ik(PAPER, R, 0)[0],
            sm.jacobian(PAPER, R),
            sm.input_torques(PAPER, R, w, 0.5 * w, SUBJECT),
        )
    )
    for R in Rs:
        o32 = f(R.astype(jnp.float32), w.astype(jnp.float32))
        o64 = f(R, w)
        for a, b in zip(o32, o64):
            assert a.dtype == jnp.float32
            scale = float(jnp.max(jnp.abs(b)))
            np.testing.assert_allclose(a, b, atol=TOL_F32_REL * 10 * scale)
    th, _ = sm.ik(PAPER, Rs[0], 0)
    R32, conv = jax.jit(lambda t: sm.fk_track(PAPER, t))(th[:, 0].astype(jnp.float32))
    assert bool(conv) and R32.dtype == jnp.float32


def test_grad_wrt_design_matches_finite_differences():
    R = _poses(1, 54)[0]
    w, wd = jnp.array([0.3, -0.2, 0.4]), jnp.array([0.1, 0.0, -0.3])

    def f(x):
        d = sm.Design(x[0], x[1], x[2], x[3])
        return (
            jnp.sum(sm.input_torques(d, R, w, wd, SUBJECT) ** 2) * 1e-4
            + sm.singularity_measures(d, R)["inv_cond"]
        )

    x0 = jnp.array(_alphas(GENERAL))
    f = jax.jit(f)
    g = jax.jit(jax.grad(f))(x0)
    for i in range(4):
        e = jnp.zeros(4).at[i].set(FD_H)
        fd = (f(x0 + e) - f(x0 - e)) / (2 * FD_H)
        np.testing.assert_allclose(g[i], fd, rtol=1e-6, atol=1e-7)


def test_ik_three_fold_symmetry_of_the_paper_design():
    # the dyads sit at gamma = 0, 120, 240 deg and the plate axes at the same angles, so
    # conjugating the pose by Q = Rz(120 deg) carries dyad m onto dyad m + 1: in the symmetric
    # working mode 0, ik(Q R Q^T)[m] = ik(R)[m - 1] (joint angles are relative to the dyad frames)
    Q = spatial.rotz(2 * math.pi / 3)
    Rs = _poses(8, 60)
    ik = jax.jit(jax.vmap(lambda R: sm.ik(PAPER, R, 0)))
    th, ok = ik(Rs)
    th_q, ok_q = ik(jnp.einsum("ij,njk,lk->nil", Q, Rs, Q))
    assert np.all(np.asarray(ok)) and np.all(np.asarray(ok_q))
    d = np.asarray(th_q) - np.roll(np.asarray(th), 1, axis=1)
    d = (d + np.pi) % (2 * np.pi) - np.pi  # angles in (-pi, pi]: compare modulo 2 pi
    assert np.max(np.abs(d)) < TOL_CLOSURE
