"""gait_chain: the 15-joint lower-limb chain (spec gait_chain.md, acceptance tests of section 13)."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxkin as jk
from jaxkin.mechanisms import gait_chain as gc
from tests.helpers import TOL_F32_REL, TOL_PEER, TraceCounter, check_jit_vmap, off_axis_gait_design
from tests.reference.gait_numpy import chain_fk, craig_rnea, rot

# float64 round-off of the chain (15 bodies, forces ~1e3 N): same bound as the peers
TOL_TAU = 1e-9
# rotation matrices and angles through atan2 / SVD re-orthonormalisation: a few ulps times 10
TOL_ANGLE = 1e-10
# the spec quotes segment masses / inertias to 3-4 significant digits
TOL_TABLE_REL = 5e-4
# central finite differences of tau w.r.t. a design length, h = 1e-6
TOL_FD_REL = 1e-6

N_STATES = 1000  # spec 13.1: >= 1000 random states


def _random_states(rng, n, nq=15):
    q = rng.uniform(-1, 1, (n, nq))
    qd = rng.uniform(-2, 2, (n, nq))
    qdd = rng.uniform(-5, 5, (n, nq))
    grf = np.column_stack([rng.uniform(-150, 150, (n, 2)), rng.uniform(50, 900, n)])
    cop = np.column_stack([rng.uniform(-0.5, 0.5, (n, 2)), np.zeros(n)])
    tz = rng.uniform(-5, 5, n)
    return q, qd, qdd, grf, cop, tz


def _spec_chain(design, side, length_joints=False):
    """kinds, axes, offsets of spec section 2 (table), written out independently of build()."""
    s = gc.SIDES.index(side)
    ex, ey, ez = np.eye(3)
    lam = float(design.length_scale)
    pH, pK, pA = (np.asarray(x[s]) for x in (design.p_hip, design.p_knee, design.p_ankle))
    kinds = ["P", "P", "P", "R", "R", "R"]
    axes = [ey, ex, ez, ey, ex, ez]
    offs = [np.zeros(3)] * 6
    for k, off in enumerate((pH, lam * pK, lam * pA)):
        if length_joints and k > 0:
            kinds.append("P")
            axes.append(off / np.linalg.norm(off))
            offs.append(off)
            off = np.zeros(3)
        kinds += ["R", "R", "R"]
        axes += [ey, ex, ez]
        offs += [off, np.zeros(3), np.zeros(3)]
    return kinds, np.array(axes), np.array(offs)


def _spec_inertials(design, side, length_joints=False):
    m, c, I = (np.asarray(x) for x in gc.segment_parameters(design, side))
    n = 17 if length_joints else 15
    massive = [5, 8, 12, 16] if length_joints else [5, 8, 11, 14]
    M, C, II = np.zeros(n), np.zeros((n, 3)), np.zeros((n, 3, 3))
    for k, b in enumerate(massive):
        M[b], C[b], II[b] = m[k], c[k], I[k]
    return M, C, II


def _f_ext(nb, foot, grf, cop, tz):
    f = np.zeros((nb, 6))
    f[foot, :3] = np.cross(cop, grf) + tz * np.array([0, 0, 1.0])
    f[foot, 3:] = grf
    return f


# One jitted function per API and static arguments, shared by every test of this module: the
# chain is small, its compilation is what costs. The fast tests batch N_FAST states so that
# _id_batch compiles once per side.
N_FAST = 200
_id_batch = jax.jit(
    jax.vmap(gc.inverse_dynamics_sample, in_axes=(None, 0, 0, 0, 0, 0, 0, None, None, None)),
    static_argnums=(7, 9),
)
_id_sample = jax.jit(gc.inverse_dynamics_sample, static_argnames=("side", "length_joints"))
_id_series = jax.jit(gc.inverse_dynamics, static_argnames=("side", "design_axis", "length_joints"))
_tree_batch = jax.jit(jax.vmap(gc.inverse_dynamics_tree_sample, in_axes=(None, 0, 0, 0, 0, 0, 0)))


# ----------------------------------------------------------------------------- segment parameters


def test_winter_parameters_match_spec_tables():
    # spec 5.4: masses and transverse inertias with the fallback lengths
    m, c, I = (np.asarray(x) for x in gc.segment_parameters(gc.Design.paper()))
    np.testing.assert_allclose(m, [34.375, 5.070, 2.358, 0.735], rtol=TOL_TABLE_REL)
    np.testing.assert_allclose(
        [I[1, 0, 0], I[2, 0, 0], I[0, 0, 0]], [0.0696, 0.0285, 1.536], rtol=2e-3
    )
    np.testing.assert_allclose(I[1, 0, 0], I[1, 1, 1], rtol=1e-14)  # one transverse radius
    # spec 5.3 table of COM positions
    np.testing.assert_allclose(c[1], [0, 0, -0.433 * 0.245 * 1.48], atol=1e-12)
    np.testing.assert_allclose(c[0], [0, 0, 0.626 * 0.288 * 1.48], atol=1e-12)
    np.testing.assert_allclose(c[3], [0.5 * gc.FOOT_LENGTH_DEFAULT, 0, 0], atol=1e-12)
    assert abs(sum(gc.WINTER["mass_frac"][1:]) * 2 + gc.WINTER["mass_frac"][0] - 1.0) < 1e-12


def test_added_mass_merge_parallel_axis():
    d = gc.Design.paper("asymmetric")
    m0, c0, I0 = (np.asarray(x) for x in gc.segment_parameters(gc.Design.paper()))
    m, c, I = (np.asarray(x) for x in gc.segment_parameters(d))
    np.testing.assert_allclose(m[2], m0[2] + 4.0, rtol=1e-14)
    # default f_a = 0.433: the point mass sits at the shank COM, so c and I_C are unchanged
    np.testing.assert_allclose(c[2], c0[2], atol=1e-14)
    np.testing.assert_allclose(I[2], I0[2], atol=1e-14)
    # off the COM: the inertia about the distal joint is the sum of both about that joint
    d2 = d.replace(added_mass_frac=0.8)
    m2, c2, I2 = (np.asarray(x) for x in gc.segment_parameters(d2))
    pA = np.asarray(d.p_ankle[0])
    ra = 0.8 * pA

    def about(point, mass, com, Ic):
        r = com - point
        return Ic + mass * (r @ r * np.eye(3) - np.outer(r, r))

    np.testing.assert_allclose(
        about(pA, m2[2], c2[2], I2[2]),
        about(pA, m0[2], c0[2], I0[2]) + about(pA, 4.0, ra, 0),
        atol=1e-12,
    )
    # the right leg never carries the load; the distributed variant scales every segment
    np.testing.assert_allclose(gc.segment_parameters(d, "right")[0], m0, rtol=1e-14)
    dd = dataclasses.replace(d, added_mass_variant="distributed")
    np.testing.assert_allclose(gc.segment_parameters(dd)[0], m0 * 54.7 / 50.7, rtol=1e-14)


def test_de_leva_table_option():
    d = gc.design_from_geometry(table="de_leva_female")
    # de Leva (1996) female thigh: 14.78 % mass, COM 36.12 %, radii 36.9 / 36.4 / 16.2 %
    np.testing.assert_allclose(d.mass_frac[1], 0.1478, rtol=1e-12)
    np.testing.assert_allclose(d.com_frac[1], 0.3612, rtol=1e-12)
    np.testing.assert_allclose(np.sum(d.mass_frac[1:]) * 2 + d.mass_frac[0], 1.0, rtol=1e-12)
    m, c, I = (np.asarray(x) for x in gc.segment_parameters(d))
    L = 0.245 * 1.48
    np.testing.assert_allclose(I[1, 1, 1], m[1] * (0.364 * L) ** 2, rtol=1e-12)  # trans: about y
    np.testing.assert_allclose(I[1, 0, 0], m[1] * (0.369 * L) ** 2, rtol=1e-12)  # sag: about x
    np.testing.assert_allclose(I[1, 2, 2], m[1] * (0.162 * L) ** 2, rtol=1e-12)
    dm = gc.design_from_geometry(table="de_leva_male")
    np.testing.assert_allclose(dm.mass_frac[2], 0.0433, rtol=1e-12)


# ----------------------------------------------------------------------------- 13.1 reference agreement


@pytest.mark.slow
@pytest.mark.parametrize("side", ["left", "right"])
@pytest.mark.parametrize("added", [0.0, 4.0])
def test_reference_agreement_pinocchio(side, added, rng):
    from experiments.peers import pinocchio_rnea, to_pinocchio

    d = off_axis_gait_design(added_mass=added, added_mass_frac=0.7, added_mass_side=side)
    q, qd, qdd, grf, cop, tz = _random_states(rng, N_STATES)
    tau = np.asarray(_id_batch(d, q, qd, qdd, grf, cop, tz, side, None, False))
    pm = to_pinocchio(gc.build(d, side))
    err = 0.0
    for k in range(N_STATES):
        ref = pinocchio_rnea(pm, q[k], qd[k], qdd[k], _f_ext(15, gc.BODY_FT, grf[k], cop[k], tz[k]))
        err = max(err, np.abs(ref - tau[k]).max())
    assert err < TOL_PEER, err
    # the added mass is on the side it names (the shank carries it only there)
    assert abs(float(gc.build(d, side).mass[gc.BODY_SH]) - (2.358 + added)) < 1e-3


@pytest.mark.slow
@pytest.mark.parametrize("side", ["left", "right"])
def test_reference_agreement_craig_numpy(side, rng):
    """Spec 6 (Craig's form) written independently in NumPy, base chain and spec 11.4b2 chain."""
    d = off_axis_gait_design(added_mass=4.0, added_mass_frac=0.6)
    # the 17-joint chain of spec 11.4b2 on the left only (one more compilation, not two)
    for lj in (False, True) if side == "left" else (False,):
        nq = 17 if lj else 15
        kinds, axes, offs = _spec_chain(d, side, lj)
        M, C, II = _spec_inertials(d, side, lj)
        q, qd, qdd, grf, cop, tz = _random_states(rng, 100, nq)
        tau = np.asarray(_id_batch(d, q, qd, qdd, grf, cop, tz, side, None, lj))
        for k in range(100):
            Rs, os_ = chain_fk(kinds, axes, offs, q[k])
            Rf, of = Rs[-1], os_[-1]
            F_ext = Rf.T @ grf[k]  # spec 7.2
            N_ext = Rf.T @ (np.cross(cop[k] - of, grf[k]) + tz[k] * np.array([0, 0, 1.0]))
            ref = craig_rnea(kinds, axes, offs, M, C, II, q[k], qd[k], qdd[k], 9.81, F_ext, N_ext)
            np.testing.assert_allclose(tau[k], ref, atol=TOL_TAU)
        if lj:  # spec 13.1 repeated on the prismatic-after-revolute chain against Pinocchio
            from experiments.peers import pinocchio_rnea, to_pinocchio

            pm = to_pinocchio(gc.build(d, side, length_joints=True))
            for k in range(100):
                fe = _f_ext(17, 16, grf[k], cop[k], tz[k])
                np.testing.assert_allclose(
                    pinocchio_rnea(pm, q[k], qd[k], qdd[k], fe), tau[k], atol=TOL_PEER
                )


def _mujoco_inverse_with_wrench(model, states, foot):
    """mj_inverse with the ground wrench applied on the foot body, for each (q, qd, qdd, w) state.

    MuJoCo's qfrc_inverse is the total generalised force M qacc + bias; an external wrench enters
    as J^T xfrc_applied (computed here by mj_applyFT), so jaxkin's tau = qfrc_inverse - J^T w.
    xfrc_applied is [force; torque] at the body COM (xipos): torque_C = n_O - xipos x F.
    """
    import mujoco

    from experiments.peers import mjcf_dof_index

    mm = mujoco.MjModel.from_xml_string(jk.export.to_mjcf(model))
    md = mujoco.MjData(mm)
    dof = mjcf_dof_index(mm, model.nb)
    bid = mm.body(f"b{foot}").id
    out = []
    for q, qd, qdd, f_world in states:
        md.qpos[dof] = q
        md.qvel[dof] = qd
        md.qacc[dof] = qdd
        mujoco.mj_inverse(mm, md)
        xipos = md.xipos[bid].copy()
        F = f_world[3:]
        torque_c = f_world[:3] - np.cross(xipos, F)
        qfrc = np.zeros(mm.nv)
        mujoco.mj_applyFT(mm, md, F, torque_c, xipos, bid, qfrc)
        out.append((md.qfrc_inverse - qfrc)[dof])
    return np.array(out)


@pytest.mark.slow
@pytest.mark.parametrize("side", ["left", "right"])
def test_reference_agreement_mujoco(side, rng):
    d = off_axis_gait_design(added_mass=4.0 if side == "left" else 0.0, added_mass_frac=0.3)
    model = gc.build(d, side)
    n = N_STATES
    q, qd, qdd, grf, cop, tz = _random_states(rng, n)
    tau = np.asarray(_id_batch(d, q, qd, qdd, grf, cop, tz, side, None, False))
    states = [
        (q[k], qd[k], qdd[k], _f_ext(15, gc.BODY_FT, grf[k], cop[k], tz[k])[gc.BODY_FT])
        for k in range(n)
    ]
    ref = _mujoco_inverse_with_wrench(model, states, gc.BODY_FT)
    np.testing.assert_allclose(tau, ref, atol=TOL_PEER)


# ----------------------------------------------------------------------------- 13.2 kinematics


def test_eq2_equals_product_of_elementary_rotations(rng):
    for _ in range(20):
        t1, t2, t3 = rng.uniform(-np.pi, np.pi, 3)
        c1, s1, c2, s2, c3, s3 = (
            np.cos(t1),
            np.sin(t1),
            np.cos(t2),
            np.sin(t2),
            np.cos(t3),
            np.sin(t3),
        )
        eq2 = np.array(
            [
                [c1 * c3 + s1 * s2 * s3, -c1 * s3 + s1 * s2 * c3, s1 * c2],
                [c2 * s3, c2 * c3, -s2],
                [-s1 * c3 + c1 * s2 * s3, s1 * s3 + c1 * s2 * c3, c1 * c2],
            ]
        )
        prod = rot([0, 1, 0], t1) @ rot([1, 0, 0], t2) @ rot([0, 0, 1], t3)
        np.testing.assert_allclose(eq2, prod, atol=1e-14)
        np.testing.assert_allclose(
            np.asarray(jk.spatial.euler_to_matrix(jnp.array([t1, t2, t3]), "YXZ")), prod, atol=1e-14
        )


def _segments_from_q(d, q, side="left"):
    """Segment poses of the chain's FK (spec 2), the synthetic 'capture' of a state series."""
    model = gc.build(d, side)
    # eager on purpose: the tests call it with many frame counts, and a jitted FK would compile
    # once per count (seconds each); eager dispatch reuses its per-op kernels
    R, p = jax.vmap(jk.forward_kinematics, in_axes=(None, 0))(model, jnp.asarray(q))
    return {
        "R_UB": R[:, gc.BODY_UB],
        "R_TH": R[:, gc.BODY_TH],
        "R_SH": R[:, gc.BODY_SH],
        "R_FT": R[:, gc.BODY_FT],
        "O_UB": p[:, gc.BODY_UB],
        "HJC": p[:, gc.BODY_TH],
        "KJC": p[:, gc.BODY_SH],
        "AJC": p[:, gc.BODY_FT],
        "TOE": p[:, gc.BODY_FT]
        + jnp.einsum("tij,j->ti", R[:, gc.BODY_FT], d.p_toe[gc.SIDES.index(side)]),
    }


def test_extraction_round_trip_and_fk(rng):
    d = off_axis_gait_design()
    T = 200
    # a smooth random trajectory with |theta2| < 89 deg and theta1, theta3 crossing +-pi
    t = np.linspace(0, 1, T)
    q = np.zeros((T, 15))
    for j in range(15):
        amp = 1.55 if j in (4, 7, 10, 13) else 4.0
        q[:, j] = amp * np.sin(2 * np.pi * (t * rng.uniform(0.3, 1.0) + rng.uniform()))
    q[:, :3] = rng.uniform(-1, 1, 3) + np.outer(t, rng.uniform(-1, 1, 3))
    seg = _segments_from_q(d, q)
    q_back, info = gc.joint_angles(seg, return_info=True)
    assert not np.any(info["singular"])
    # theta1/theta3 are recovered up to a common multiple of 2 pi per channel (unwrapping)
    diff = np.asarray(q_back) - q
    offset = 2 * np.pi * np.round(diff[0] / (2 * np.pi))
    np.testing.assert_allclose(diff - offset, 0.0, atol=TOL_ANGLE)
    # FK from the extracted q reproduces every segment orientation and the root position
    seg2 = _segments_from_q(d, q_back)
    for k in ("R_UB", "R_TH", "R_SH", "R_FT", "O_UB"):
        np.testing.assert_allclose(seg2[k], seg[k], atol=TOL_ANGLE)


def test_singular_branch_holds_theta3_and_reproduces_R():
    d = off_axis_gait_design()
    T = 5
    q = np.zeros((T, 15))
    q[:, 7] = [0.3, 0.3, np.pi / 2, -np.pi / 2, 0.2]  # hip adduction at +-90 deg in frames 2, 3
    q[:, 6] = [0.1, 0.2, 0.3, 0.4, 0.5]
    q[:, 8] = [0.05, 0.4, 0.7, 0.9, 0.6]
    seg = _segments_from_q(d, q)
    with pytest.warns(RuntimeWarning, match="5 deg"):
        q_back, info = gc.joint_angles(seg, return_info=True)
    sing = np.asarray(info["singular"])[:, 1]
    np.testing.assert_array_equal(sing, [False, False, True, True, False])
    qb = np.asarray(q_back)
    # spec 3 rule: theta3 kept from the previous regular frame, theta1 solved
    np.testing.assert_allclose(qb[2:4, 8], 0.4, atol=1e-12)
    np.testing.assert_allclose(qb[[0, 1, 4]], q[[0, 1, 4]], atol=TOL_ANGLE)
    seg2 = _segments_from_q(d, qb)
    np.testing.assert_allclose(seg2["R_TH"], seg["R_TH"], atol=1e-9)


def test_frames_from_landmarks_and_static_geometry(rng):
    d = off_axis_gait_design()
    q = rng.uniform(-0.4, 0.4, (6, 15))
    seg = _segments_from_q(d, q)
    R_TH = np.asarray(seg["R_TH"])
    lat = R_TH[:, :, 1] + 0.3 * R_TH[:, :, 2]  # any left-pointing direction off the long axis
    # the thigh frame from HJC, KJC and a lateral direction: z along KJC -> HJC
    Rf = np.asarray(gc.segment_frame(seg["HJC"], seg["KJC"], lat))
    z = (np.asarray(seg["HJC"]) - np.asarray(seg["KJC"])) / np.linalg.norm(
        np.asarray(seg["HJC"]) - np.asarray(seg["KJC"]), axis=1
    )[:, None]
    np.testing.assert_allclose(Rf[:, :, 2], z, atol=1e-12)
    np.testing.assert_allclose(
        np.einsum("tji,tjk->tik", Rf, Rf), np.broadcast_to(np.eye(3), Rf.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(Rf), 1.0, atol=1e-12)
    Rft = np.asarray(gc.foot_frame(seg["AJC"], seg["TOE"], lat))
    xt = np.asarray(seg["TOE"]) - np.asarray(seg["AJC"])
    np.testing.assert_allclose(Rft[:, :, 0], xt / np.linalg.norm(xt, axis=1)[:, None], atol=1e-12)
    # static geometry recovers the design's placements from the FK poses (spec 3)
    g = gc.static_geometry(seg)
    for k in ("p_hip", "p_knee", "p_ankle", "p_toe"):
        np.testing.assert_allclose(g[k][0], getattr(d, k)[0], atol=1e-12)
        np.testing.assert_allclose(g[k][1], getattr(d, k)[1], atol=1e-12)
    d2 = gc.design_from_static(seg, body_mass=50.7, height=1.48)
    np.testing.assert_allclose(d2.p_knee, d.p_knee, atol=1e-12)
    # pelvis frame from ASIS and sacrum: y to the left, z up for a level pelvis
    Rp = np.asarray(
        gc.pelvis_frame(
            jnp.array([0.1, 0.12, 1.0]), jnp.array([0.1, -0.12, 1.0]), jnp.array([-0.05, 0.0, 1.0])
        )
    )
    np.testing.assert_allclose(Rp, np.eye(3), atol=1e-12)
    # re-orthonormalisation: a perturbed rotation maps to the nearest rotation
    Rn = np.asarray(gc.orthonormalize(jnp.asarray(R_TH[0] + 1e-3 * rng.normal(size=(3, 3)))))
    np.testing.assert_allclose(Rn.T @ Rn, np.eye(3), atol=1e-12)
    assert np.abs(Rn - R_TH[0]).max() < 5e-3


# ----------------------------------------------------------------------------- 13.3 / 13.4 statics


def test_static_equilibrium_root_residual_zero(rng):
    d = off_axis_gait_design(added_mass=4.0, added_mass_frac=0.6)
    model = gc.build(d)
    z = np.zeros(15)
    center_of_mass = jax.jit(jk.center_of_mass)
    for _ in range(10):
        q = rng.uniform(-1, 1, 15)
        mt, com = center_of_mass(model, jnp.asarray(q))
        grf = np.array([0.0, 0.0, float(mt) * 9.81])
        cop = np.array([com[0], com[1], 0.0])
        tau = np.asarray(_id_sample(d, q, z, z, grf, cop, 0.0))
        np.testing.assert_allclose(tau[:6], 0.0, atol=TOL_TAU)


def test_quiet_standing_ankle_plantarflexor():
    d = gc.Design.paper()
    q = np.zeros(15)
    q[2] = 0.9  # root height; foot frame level (foot flat)
    model = gc.build(d)
    R, p = jk.forward_kinematics(model, jnp.asarray(q))
    ajc = np.asarray(p[gc.BODY_FT])
    Fz = 400.0
    cop = np.array([ajc[0] + 0.05, ajc[1], 0.0])
    tau = np.asarray(_id_sample(d, q, np.zeros(15), np.zeros(15), [0, 0, Fz], cop, 0.0))
    m_foot = float(gc.segment_parameters(d)[0][3])
    c_foot_x = float(gc.segment_parameters(d)[1][3][0])
    assert tau[12] > 0
    np.testing.assert_allclose(tau[12], 0.05 * Fz - m_foot * 9.81 * c_foot_x, atol=TOL_TAU)


# ----------------------------------------------------------------------------- 13.5 mirror


def test_mirror_property(rng):
    d = off_axis_gait_design()
    q, qd, qdd, grf, cop, tz = _random_states(rng, N_FAST)
    tauL = np.asarray(_id_batch(d, q, qd, qdd, grf, cop, tz, "left", None, False))
    S = gc.MIRROR_SIGN
    qm, gm, cm, tm = gc.mirror_state(q, grf, cop, tz)
    tauR = np.asarray(_id_batch(d, qm, qd * S, qdd * S, gm, cm, tm, "right", None, False))
    np.testing.assert_allclose(tauR, S * tauL, atol=TOL_TAU)
    # the mirrored posture is the mirror image: right FK = reflected left FK
    RL, pL = jk.forward_kinematics(gc.build(d, "left"), jnp.asarray(q[0]))
    RR, pR = jk.forward_kinematics(gc.build(d, "right"), jnp.asarray(qm[0]))
    D = np.diag([1.0, -1.0, 1.0])
    np.testing.assert_allclose(np.asarray(pR), np.asarray(pL) @ D, atol=1e-12)
    np.testing.assert_allclose(np.asarray(RR), D @ np.asarray(RL) @ D, atol=1e-12)
    # anatomical signs: the mirrored motion has the same anatomical angles on both sides
    np.testing.assert_allclose(
        np.asarray(gc.anatomical(qm, "right"))[:, 6:],
        np.asarray(gc.anatomical(q, "left"))[:, 6:],
        atol=1e-14,
    )


# ----------------------------------------------------------------------------- 13.6 joint axes


def test_joint_axis_identities(rng):
    d = off_axis_gait_design(added_mass=4.0)
    model = gc.build(d)
    # jitted: eager op-by-op dispatch of the 15-body chain dominated this test
    wrenches = jax.jit(jk.joint_wrenches)
    inv_dyn = _id_sample
    fk = jax.jit(jk.forward_kinematics)
    vel = jax.jit(jk.body_velocities)
    loads_fn = jax.jit(gc.joint_loads_sample)
    for _ in range(8):
        q, qd, qdd, grf, cop, tz = (x[0] for x in _random_states(rng, 1))
        f_ext = _f_ext(15, gc.BODY_FT, grf, cop, tz)
        W = np.asarray(wrenches(model, q, qd, qdd, f_ext))
        tau = np.asarray(inv_dyn(d, q, qd, qdd, grf, cop, tz))
        R, _ = fk(model, jnp.asarray(q))
        R = np.asarray(R)
        V = np.asarray(vel(model, q, qd))
        loads = loads_fn(d, q, qd, qdd, grf, cop, tz)
        for j, (prox, dist) in zip(("hip", "knee", "ankle"), ((5, 8), (8, 11), (11, 14))):
            # n_7 = n_8 = n_9 (and f) as physical vectors, world coordinates
            np.testing.assert_allclose(W[dist - 2], W[dist], atol=TOL_TAU)
            np.testing.assert_allclose(W[dist - 1], W[dist], atol=TOL_TAU)
            n = W[dist, :3]
            e1 = R[prox][:, 1]
            e3 = R[dist][:, 2]
            e2 = np.cross(e1, e3) / np.linalg.norm(np.cross(e1, e3))
            np.testing.assert_allclose(
                tau[dist - 2 : dist + 1], [n @ e1, n @ e2, n @ e3], atol=TOL_TAU
            )
            # power: sum tau_k theta_dot_k = n . omega_rel
            w_rel = V[dist, :3] - V[prox, :3]
            np.testing.assert_allclose(
                tau[dist - 2 : dist + 1] @ qd[dist - 2 : dist + 1], n @ w_rel, atol=1e-8
            )
            np.testing.assert_allclose(loads[f"{j}_moment_world"], n, atol=TOL_TAU)
            np.testing.assert_allclose(loads[f"{j}_moment_distal"], R[dist].T @ n, atol=TOL_TAU)
            np.testing.assert_allclose(loads[f"{j}_moment_proximal"], R[prox].T @ n, atol=TOL_TAU)
            np.testing.assert_allclose(loads[f"{j}_force_world"], W[dist, 3:], atol=TOL_TAU)


# ----------------------------------------------------------------------------- 13.7 linearity


def test_linearity_in_mass(rng):
    d = off_axis_gait_design()
    q, qd, qdd, grf, cop, tz = _random_states(rng, N_FAST)
    taus = [
        np.asarray(
            _id_batch(d.replace(mass_scale=k), q, qd, qdd, grf, cop, tz, "left", None, False)
        )
        for k in (0.0, 1.0, 2.0)
    ]
    np.testing.assert_allclose(taus[2] - taus[1], taus[1] - taus[0], atol=TOL_TAU)
    assert np.abs(taus[1] - taus[0]).max() > 1.0  # the inertial part is not trivially zero
    # kappa = 0 and no contact: tau_7..15 = 0
    nocontact = np.zeros_like(grf)
    t0 = np.asarray(
        _id_batch(d.replace(mass_scale=0.0), q, qd, qdd, nocontact, cop, tz, "left", None, False)
    )
    np.testing.assert_allclose(t0[:, 6:], 0.0, atol=1e-12)


def test_inertia_off_and_length_scale(rng):
    d = off_axis_gait_design()
    q, qd, qdd, grf, cop, tz = _random_states(rng, 20)
    d0 = d.replace(inertia_scale=0.0)
    assert np.abs(np.asarray(gc.segment_parameters(d0)[2])).max() == 0.0
    # lambda scales the joint placements and the COMs, not the hip or the masses
    dl = d.replace(length_scale=1.05)
    ml = gc.build(dl)
    np.testing.assert_allclose(ml.origin[9], 1.05 * np.asarray(d.p_knee[0]), atol=1e-14)
    np.testing.assert_allclose(ml.origin[6], np.asarray(d.p_hip[0]), atol=1e-14)
    np.testing.assert_allclose(ml.mass, gc.build(d).mass, atol=1e-14)
    np.testing.assert_allclose(
        ml.inertia[8], 1.05**2 * np.asarray(gc.build(d).inertia[8]), rtol=1e-12
    )


# ----------------------------------------------------------------------------- 13.9 force plate


def test_force_plate_round_trip(rng):
    for _ in range(10):
        R_p = np.asarray(jk.spatial.rotz(rng.uniform(-np.pi, np.pi))) @ np.diag(
            [1.0, -1.0, -1.0]
        )  # z_p down
        O = rng.uniform(-1, 1, 3)
        s = -0.02  # surface 2 cm above O_p (z_p points down)
        r_true = np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.3, 0.3), s])
        cop = O + R_p @ r_true
        grf = np.array([rng.uniform(-100, 100), rng.uniform(-50, 50), rng.uniform(100, 800)])
        tz = rng.uniform(-3, 3)
        F_p, M_p = gc.ground_to_plate(grf, cop, tz, O, R_p, s)
        # spec 13.9: M_p = r x F_p + T z_p, then convert back
        g2, c2, t2, contact = gc.plate_to_ground(F_p, M_p, O, R_p, s)
        assert bool(contact)
        np.testing.assert_allclose(g2, grf, atol=1e-10)
        np.testing.assert_allclose(c2, cop, atol=1e-12)
        np.testing.assert_allclose(t2, tz, atol=1e-10)
    g0, c0, t0, contact = gc.plate_to_ground(np.array([1.0, 2.0, 3.0]), np.array([5.0, 5.0, 5.0]))
    assert not bool(contact) and np.all(np.asarray(c0) == 0) and float(t0) == 0.0


# ----------------------------------------------------------------------------- trials: -X, no contact, NaN


def test_walking_in_minus_x(rng):
    d = off_axis_gait_design()
    T = 30
    t = np.linspace(0, 0.5, T)
    q = 0.3 * np.sin(2 * np.pi * np.outer(t, rng.uniform(0.5, 2, 15)) + rng.uniform(0, 6, 15))
    q[:, 1] = 1.2 * t  # walking along +X
    q[:, 2] = 0.8
    seg = _segments_from_q(d, q)
    grf = np.column_stack([20 * np.sin(6 * t), 5 * np.cos(3 * t), 500 + 100 * t])
    cop = np.column_stack([0.6 * t, 0.1 + 0.0 * t, 0.0 * t])
    tz = 0.5 * np.sin(4 * t)
    seg_m, grf_m, cop_m, tz_m = gc.rotate_about_z(np.pi, seg, grf, cop, tz)
    assert gc.walking_direction(seg_m["O_UB"]) == -1.0
    # the leg moments do not depend on the heading: the raw -X trial already gives them
    qm = np.asarray(gc.joint_angles(seg_m))
    np.testing.assert_allclose(qm[:, 6:], q[:, 6:], atol=TOL_ANGLE)
    np.testing.assert_allclose(np.abs(qm[:, 5] - q[:, 5]), np.pi, atol=TOL_ANGLE)  # turned by pi
    z = np.zeros_like(q)
    tau = np.asarray(_id_series(d, q, z, z, grf, cop, tz))
    taum = np.asarray(_id_series(d, qm, z, z, grf_m, cop_m, tz_m))
    np.testing.assert_allclose(taum[:, 6:], tau[:, 6:], atol=TOL_TAU)
    # aligning (spec 1.1) restores the +X trial exactly
    seg_a, grf_a, cop_a, tz_a, direction = gc.align_walking_direction(seg_m, grf_m, cop_m, tz_m)
    assert direction == -1.0
    np.testing.assert_allclose(np.asarray(gc.joint_angles(seg_a)), q, atol=TOL_ANGLE)
    np.testing.assert_allclose(grf_a, grf, atol=1e-12)
    np.testing.assert_allclose(cop_a, cop, atol=1e-12)


def test_no_contact_means_no_external_load(rng):
    d = off_axis_gait_design()
    q, qd, qdd, grf, cop, tz = _random_states(rng, 30)
    swing = np.arange(30) % 2 == 0
    grf[swing, 2] = rng.uniform(-5, 19.9, swing.sum())  # plate noise below the 20 N threshold
    cop[swing] = np.nan  # plates report no COP out of contact
    tau = np.asarray(gc.inverse_dynamics(d, q, qd, qdd, grf, cop, tz))
    assert np.all(np.isfinite(tau))
    model = gc.build(d)
    free = np.asarray(jax.jit(jax.vmap(jk.rnea, in_axes=(None, 0, 0, 0)))(model, q, qd, qdd))
    np.testing.assert_allclose(tau[swing], free[swing], atol=TOL_TAU)
    assert np.abs(tau[~swing] - free[~swing]).max() > 10.0
    # in contact the COP must be known
    cop[1] = np.nan
    with pytest.raises(ValueError, match="cop"):
        gc.inverse_dynamics(d, q, qd, qdd, grf, cop, tz)
    grf[3, 0] = np.nan
    with pytest.raises(ValueError, match="grf"):
        gc.inverse_dynamics(d, q, qd, qdd, grf, np.zeros_like(cop), tz)


def test_nan_markers_raise(rng):
    d = off_axis_gait_design()
    seg = dict(_segments_from_q(d, rng.uniform(-0.5, 0.5, (10, 15))))
    seg["R_SH"] = np.asarray(seg["R_SH"]).copy()
    seg["R_SH"][4, 0, 0] = np.nan
    with pytest.raises(ValueError, match=r"R_SH.*frames \[4\]"):
        gc.joint_angles(seg)
    seg2 = dict(_segments_from_q(d, rng.uniform(-0.5, 0.5, (10, 15))))
    seg2["AJC"] = np.asarray(seg2["AJC"]).copy()
    seg2["AJC"][2] = np.nan
    with pytest.raises(ValueError, match="AJC"):
        gc.static_geometry(seg2)


# ----------------------------------------------------------------------------- two-leg tree


def test_two_leg_tree_matches_chains(rng):
    d = off_axis_gait_design(added_mass=4.0, added_mass_frac=0.6)
    hat_only = d.replace(mass_frac=np.array([d.mass_frac[0], 0, 0, 0]), added_mass=0.0)
    # N_FAST pairs of states, batched: the left leg and the root from one, the right leg from the other
    qL, qd, qdd, grfL, copL, tzL = _random_states(rng, N_FAST)
    qR, qdR, qddR, grfR, copR, tzR = _random_states(rng, N_FAST)
    root = slice(0, 6)
    qR[:, root], qdR[:, root], qddR[:, root] = qL[:, root], qd[:, root], qdd[:, root]
    cat = lambda a, b: np.concatenate([a[:, :6], a[:, 6:], b[:, 6:]], axis=1)
    tau_t = np.asarray(
        _tree_batch(
            d,
            cat(qL, qR),
            cat(qd, qdR),
            cat(qdd, qddR),
            np.stack([grfL, grfR], axis=1),
            np.stack([copL, copR], axis=1),
            np.stack([tzL, tzR], axis=1),
        )
    )
    tL = np.asarray(_id_batch(d, qL, qd, qdd, grfL, copL, tzL, "left", None, False))
    tR = np.asarray(_id_batch(d, qR, qdR, qddR, grfR, copR, tzR, "right", None, False))
    np.testing.assert_allclose(tau_t[:, 6:15], tL[:, 6:], atol=TOL_TAU)
    np.testing.assert_allclose(tau_t[:, 15:], tR[:, 6:], atol=TOL_TAU)
    z = np.zeros_like(grfL)
    tU = np.asarray(_id_batch(hat_only, qL, qd, qdd, z, z, z[:, 0], "left", None, False))
    np.testing.assert_allclose(tau_t[:, :6], tL[:, :6] + tR[:, :6] - tU[:, :6], atol=TOL_TAU)


# ----------------------------------------------------------------------------- gait cycle


def test_gait_events_and_cycle_normalisation():
    t = np.linspace(0, 2, 2001)
    fz = np.where((t % 1.0) < 0.6, 600 * np.sin(np.pi * (t % 1.0) / 0.6), 0.0)
    strikes, offs = gc.gait_events(t, fz, 20.0)
    # crossings of 20 N: sin(pi x / 0.6) = 1/30 -> x = 0.6 asin(1/30) / pi
    x0 = 0.6 * np.arcsin(20 / 600) / np.pi
    np.testing.assert_allclose(strikes, [x0, 1 + x0], atol=1e-5)
    np.testing.assert_allclose(offs, [0.6 - x0, 1.6 - x0], atol=1e-5)
    pct, y = gc.normalize_cycle(t, np.column_stack([t, 2 * t]), strikes[0], strikes[1])
    assert pct.shape == (101,) and y.shape == (101, 2)
    np.testing.assert_allclose(
        y[:, 0], strikes[0] + (strikes[1] - strikes[0]) * np.linspace(0, 1, 101), atol=1e-12
    )
    with pytest.raises(ValueError, match="t_end"):
        gc.normalize_cycle(t, t, 1.0, 0.5)


# ----------------------------------------------------------------------------- transforms


def test_jit_vmap_one_trace_and_float32(rng):
    d = off_axis_gait_design(added_mass=4.0)
    q, qd, qdd, grf, cop, tz = _random_states(rng, 8)
    # vmap = loop against the jitted per-sample function (compiled once for the module) ...
    fn = lambda d_, a, b, c, g, p, t: _id_sample(d_, a, b, c, g, p, t)
    out64 = check_jit_vmap(fn, (d, q, qd, qdd, grf, cop, tz), (None, 0, 0, 0, 0, 0, 0))
    # ... and jit = eager for it on one sample (eager dispatch of the chain costs seconds a call)
    np.testing.assert_allclose(
        gc.inverse_dynamics_sample(d, q[0], qd[0], qdd[0], grf[0], cop[0], tz[0]),
        out64[0],
        atol=TOL_TAU,
    )
    # batched API: jit = eager
    eager = gc.inverse_dynamics(d, q, qd, qdd, grf, cop, tz)
    jitted = _id_series(d, q, qd, qdd, grf, cop, tz)
    np.testing.assert_allclose(jitted, eager, atol=TOL_TAU)
    np.testing.assert_allclose(eager, out64, atol=TOL_TAU)
    # float32 end to end
    f32 = lambda x: jnp.asarray(x, jnp.float32)
    out32 = _id_series(
        d.astype(jnp.float32), f32(q), f32(qd), f32(qdd), f32(grf), f32(cop), f32(tz)
    )
    assert out32.dtype == jnp.float32
    scale = np.abs(np.asarray(out64)).max()
    np.testing.assert_allclose(np.asarray(out32), np.asarray(out64), atol=TOL_F32_REL * scale)
    # joint angles: jit = eager, float32
    seg = _segments_from_q(d, q)
    counter = TraceCounter(gc.joint_angles)
    ja = jax.jit(counter)
    q_eager = np.asarray(gc.joint_angles(seg))
    np.testing.assert_allclose(ja(seg), q_eager, atol=TOL_ANGLE)
    ja(seg)
    assert counter.count == 1
    q32 = jax.jit(gc.joint_angles)(jax.tree_util.tree_map(f32, seg))
    assert q32.dtype == jnp.float32
    np.testing.assert_allclose(np.asarray(q32), q_eager, atol=1e-4)
    keys = gc.SEGMENT_KEYS
    check_jit_vmap(
        lambda *a: gc.joint_angles_sample(dict(zip(keys, a)))[0],
        tuple(seg[k] for k in keys),
        (0,) * len(keys),
        atol=TOL_ANGLE,
    )


def test_gradients_wrt_design_match_finite_differences(rng):
    d = off_axis_gait_design(added_mass=4.0, added_mass_frac=0.6)
    q, qd, qdd, grf, cop, tz = (x[0] for x in _random_states(rng, 1))

    def hip_knee(dd):
        tau = gc.inverse_dynamics_sample(dd, q, qd, qdd, grf, cop, tz)
        return tau[6] + 0.5 * tau[9] - 0.3 * tau[12]

    hk = jax.jit(hip_knee)

    g = jax.jit(jax.grad(hip_knee))(d)
    leaves = jax.tree_util.tree_leaves(g)
    assert all(np.all(np.isfinite(np.asarray(x))) for x in leaves)
    h = 1e-6
    for field, idx in (
        ("p_knee", (0, 2)),
        ("com_frac", (2,)),
        ("added_mass_frac", ()),
        ("length_scale", ()),
    ):
        base = np.asarray(getattr(d, field), float)
        e = np.zeros_like(base)
        e[idx] = h
        fd = (hk(d.replace(**{field: base + e})) - hk(d.replace(**{field: base - e}))) / (2 * h)
        ad = np.asarray(getattr(g, field))[idx]
        np.testing.assert_allclose(ad, fd, rtol=TOL_FD_REL, atol=1e-6, err_msg=field)


# ----------------------------------------------------------------------------- bad inputs


def test_bad_inputs_raise_naming_the_parameter(rng):
    d = gc.Design.paper()
    q, qd, qdd, grf, cop, tz = _random_states(rng, 3)
    with pytest.raises(ValueError, match="side"):
        gc.build(d, "middle")
    with pytest.raises(ValueError, match="side"):
        gc.inverse_dynamics(d, q, qd, qdd, grf, cop, tz, side="both")
    with pytest.raises(ValueError, match="q must"):
        gc.inverse_dynamics(d, q[:, :14], qd, qdd, grf, cop, tz)
    with pytest.raises(ValueError, match="qd must"):
        gc.inverse_dynamics(d, q, qd[:2], qdd, grf, cop, tz)
    with pytest.raises(ValueError, match="grf must"):
        gc.inverse_dynamics(d, q, qd, qdd, grf[:, :2], cop, tz)
    with pytest.raises(ValueError, match="free_moment"):
        gc.inverse_dynamics(d, q, qd, qdd, grf, cop, np.zeros(5))
    with pytest.raises(ValueError, match="design_axis"):
        gc.inverse_dynamics(d, q, qd, qdd, grf, cop, tz, design_axis=1)
    with pytest.raises(ValueError, match="table"):
        gc.design_from_geometry(table="dempster")
    with pytest.raises(ValueError, match="body_mass"):
        gc.design_from_geometry(body_mass=-1.0)
    with pytest.raises(ValueError, match="p_knee"):
        gc.design_from_geometry(p_knee=(0.0, -0.3))
    with pytest.raises(ValueError, match="added_mass_variant"):
        dataclasses.replace(d, added_mass_variant="spread")
    with pytest.raises(ValueError, match="cop_reference"):
        dataclasses.replace(d, cop_reference="plate")
    with pytest.raises(ValueError, match="config"):
        gc.Design.paper("heavy")
    with pytest.raises(ValueError, match="unknown Design field"):
        gc.design_from_geometry(masss_scale=2.0)
    with pytest.raises(ValueError, match="missing keys"):
        gc.joint_angles({"R_UB": np.zeros((3, 3, 3))})
    with pytest.raises(ValueError, match="R_TH"):
        seg = _segments_from_q(d, q)
        gc.joint_angles({**seg, "R_TH": seg["R_TH"][:, :2]})
    with pytest.raises(ValueError, match="cop_local"):
        gc.inverse_dynamics(
            dataclasses.replace(d, cop_reference="foot_fixed"), q, qd, qdd, grf, cop, tz
        )


def test_cop_reference_foot_fixed(rng):
    d = off_axis_gait_design()
    T = 30
    q = rng.uniform(-0.5, 0.5, (T, 15))
    qd, qdd = rng.uniform(-1, 1, (2, T, 15))
    seg = _segments_from_q(d, q)
    grf = np.column_stack([rng.uniform(-50, 50, (T, 2)), rng.uniform(200, 700, T)])
    cop = np.asarray(seg["AJC"]) + rng.uniform(-0.05, 0.1, (T, 3))
    r = gc.cop_in_foot(seg, cop)
    dff = dataclasses.replace(d, cop_reference="foot_fixed")
    # the chain places the ankle where it was measured: both references agree
    tw = _id_series(d, q, qd, qdd, grf, cop, 0.0)
    tf = _id_series(dff, q, qd, qdd, grf, cop, 0.0, cop_local=r)
    np.testing.assert_allclose(tf, tw, atol=TOL_TAU)
    # with longer segments the foot-fixed COP moves with the foot, the world COP does not
    tw2 = _id_series(d.replace(length_scale=1.05), q, qd, qdd, grf, cop, 0.0)
    tf2 = _id_series(dff.replace(length_scale=1.05), q, qd, qdd, grf, cop, 0.0, cop_local=r)
    assert np.abs(np.asarray(tf2) - np.asarray(tw2))[:, 6:].max() > 1.0
