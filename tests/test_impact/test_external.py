"""impact.contact_impulse: restitution law, momentum balance, friction, locked joints, variants."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import impact
import jaxkin as jk
from jaxkin.mechanisms import landing_body as lb
from tests.helpers import TOL_F32_REL, TOL_F64, assert_close, check_jit_vmap

# N s impulses on O(100) kg m/s momenta: float64 round-off with margin
TOL_IMPULSE = 1e-9
V_DROP = float(np.sqrt(2 * 9.81 * 1.0))  # touchdown speed after a 1 m drop


def _setup(name="bent"):
    d = lb.Design.paper()
    q = lb.posture(d, name)
    M = lb.mass_matrix(d, q)
    J = lb.toe_jacobian(d, q)
    qd = jnp.array([0.0, -V_DROP, 0.0, 0.0, 0.0, 0.0])
    return d, q, M, J, qd


def _momentum(d, q, qd):
    """Linear momentum (x, z) of the whole body from jk's body velocities."""
    model = lb.build(d)
    R, p = jk.forward_kinematics(model, q)
    V = jk.body_velocities(model, q, qd)
    P = jnp.zeros(3)
    for i in range(2, 6):
        c = p[i] + R[i] @ model.com[i]
        P = P + model.mass[i] * (V[i][3:] + jnp.cross(V[i][:3], c))
    return P[jnp.array([0, 2])]


@pytest.mark.parametrize(
    "e, locked, contact",
    [
        (0.0, None, "frictionless"),
        (0.7, None, "frictionless"),
        (1.0, lb.ACTUATED, "frictionless"),
        (0.3, (False, False, False, True, False, True), "frictionless"),
        (0.0, None, "sticking"),
        (0.5, lb.ACTUATED, "sticking"),
    ],
)
def test_restitution_law_and_momentum_balance(e, locked, contact):
    d, q, M, J, qd = _setup()
    r = impact.contact_impulse(M, J, qd, restitution=e, contact=contact, locked=locked, mu=10.0)
    vn_minus, vn_plus = (J @ qd)[1], (J @ r.qd_plus)[1]
    assert_close(vn_plus, -e * vn_minus, atol=TOL_IMPULSE)
    if contact == "sticking":
        assert bool(r.in_cone)
        assert_close((J @ r.qd_plus)[0], 0.0, atol=TOL_IMPULSE)
    else:
        assert_close(r.impulse[0], 0.0)
    # the body's momentum changes by exactly the contact impulse
    dP = _momentum(d, q, r.qd_plus) - _momentum(d, q, qd)
    assert_close(dP, r.impulse, atol=TOL_IMPULSE)
    # locked coordinates do not move; free actuated ones carry no impulsive torque
    lk = np.zeros(6, bool) if locked is None else np.asarray(locked)
    assert_close(np.asarray(r.dqd)[lk], 0.0)
    gen = M @ r.dqd - J.T @ r.impulse
    assert_close(np.asarray(gen)[~lk], 0.0, atol=TOL_IMPULSE)
    assert_close(r.locked_impulse, gen, atol=TOL_IMPULSE)


def test_effective_mass_limits():
    """Free joints: the light foot pivots (effective mass well below a kg); locked: the body is
    one rigid body, so 1 / m_eff = 1/m + (r x n)^2 / I_toe about the COM."""
    d, q, M, J, qd = _setup()
    r_free = impact.contact_impulse(M, J, qd)
    r_lock = impact.contact_impulse(M, J, qd, locked=lb.ACTUATED)
    m_tot = float(jnp.sum(d.mass))
    assert float(r_free.effective_mass) < 2.0
    # rigid body: inertia about the COM from the parallel-axis theorem
    model = lb.build(d)
    R, p = jk.forward_kinematics(model, q)
    coms = np.stack([np.asarray(p[i] + R[i] @ model.com[i])[[0, 2]] for i in range(2, 6)])
    m = np.asarray(d.mass)
    c = (m[:, None] * coms).sum(0) / m.sum()
    I_c = np.sum(np.asarray(d.inertia)) + np.sum(m * np.sum((coms - c) ** 2, axis=1))
    r_vec = np.asarray(lb.toe_position(d, q)) - c
    inv = 1 / m_tot + r_vec[0] ** 2 / I_c  # (r x n)^2 with n = (0, 1): r_x^2
    assert_close(r_lock.effective_mass, 1 / inv, atol=1e-9)
    assert_close(impact.effective_mass(M, J, locked=lb.ACTUATED), 1 / inv, atol=1e-9)


def test_frictionless_matches_the_closed_form_eq_17():
    d, q, M, J, qd = _setup("straight")
    W = np.asarray(J @ jnp.linalg.solve(M, J.T))
    P_ref = -(1 + 0.5) * float((J @ qd)[1]) / W[1, 1]  # eq. (17) with e = 0.5
    r = impact.contact_impulse(M, J, qd, restitution=0.5)
    assert_close(r.impulse, [0.0, P_ref], atol=TOL_IMPULSE)
    assert_close(r.effective_mass, 1 / W[1, 1])


def test_sticking_outside_the_cone_slides_on_its_edge():
    d, q, M, J, qd = _setup()
    r = impact.contact_impulse(M, J, qd, contact="sticking", mu=0.2)
    assert not bool(r.in_cone)
    assert_close(abs(float(r.impulse[0])), 0.2 * float(r.impulse[1]), atol=TOL_IMPULSE)
    assert_close((J @ r.qd_plus)[1], 0.0, atol=TOL_IMPULSE)


def test_flat_contact_stops_the_foot():
    d, q, _, _, qd = _setup()
    q = q.at[5].set(-jnp.sum(q[2:5]))  # foot flat
    M = lb.mass_matrix(d, q)
    Jf = lb.foot_jacobian(d, q)
    for locked in (None, lb.ACTUATED):
        r = impact.contact_impulse(M, Jf, qd, contact="flat", locked=locked)
        assert_close(Jf @ r.qd_plus, jnp.zeros(3), atol=TOL_IMPULSE)
        assert_close(
            _momentum(d, q, r.qd_plus) - _momentum(d, q, qd), r.impulse[:2], atol=TOL_IMPULSE
        )


def test_source_reduced_variant_violates_the_restitution_law():
    """[correction] W_src = G_a I*_aa^-1 G_a^T drops J_v M_vv^-1 J_v^T: its impulse leaves the
    toe moving after a plastic impact; the block identity J M^-1 J^T = J_v M_vv^-1 J_v^T + W_src
    holds."""
    d, q, M, J, qd = _setup()
    r_src = impact.contact_impulse(M, J, qd, variant="source_reduced", passive=lb.PASSIVE)
    r_full = impact.contact_impulse(M, J, qd)
    dq_src = jnp.linalg.solve(M, J.T @ r_src.impulse)
    vn_after = (J @ (qd + dq_src))[1]
    assert abs(float(vn_after)) > 1e-2  # the toe still moves: the law fails
    assert abs(float(r_src.impulse[1] - r_full.impulse[1])) > 1e-3
    iv = np.flatnonzero(lb.PASSIVE)
    Jv, Mvv = J[:, iv], M[np.ix_(iv, iv)]
    W_full = J @ jnp.linalg.solve(M, J.T)
    assert_close(W_full, Jv @ jnp.linalg.solve(Mvv, Jv.T) + r_src.W, atol=TOL_F64)
    # a single rigid body (all coordinates passive): W_src is empty -> no finite impulse
    r_rigid = impact.contact_impulse(
        M[:3, :3], J[:, :3], qd[:3], variant="source_reduced", passive=(True, True, True)
    )
    assert not np.isfinite(float(r_rigid.impulse[1]))


def test_bad_inputs_raise_naming_the_parameter():
    d, q, M, J, qd = _setup()
    with pytest.raises(ValueError, match="contact"):
        impact.contact_impulse(M, J, qd, contact="glued")
    with pytest.raises(ValueError, match="restitution"):
        impact.contact_impulse(M, J, qd, restitution=1.5)
    with pytest.raises(ValueError, match="locked"):
        impact.contact_impulse(M, J, qd, locked=(True, False))
    with pytest.raises(ValueError, match="qd_minus"):
        impact.contact_impulse(M, J, qd[:5])
    with pytest.raises(ValueError, match="J must"):
        impact.contact_impulse(M, J[:, :5], qd)
    with pytest.raises(ValueError, match="normal"):
        impact.contact_impulse(M, J, qd, normal=(0.0, 2.0))
    with pytest.raises(ValueError, match="passive"):
        impact.contact_impulse(M, J, qd, variant="source_reduced")
    with pytest.raises(ValueError, match="variant"):
        impact.contact_impulse(M, J, qd, variant="walker")


def test_transforms_jit_vmap_one_trace_float32(rng):
    d, q, M, J, qd = _setup()
    scales = jnp.asarray(rng.uniform(0.5, 2.0, size=3))
    locks = jnp.asarray([[False] * 6, list(lb.ACTUATED), [False] * 5 + [True]])

    def fn(s, lk):
        return impact.contact_impulse(M, J, qd * s, restitution=0.2, contact="sticking", locked=lk)

    check_jit_vmap(fn, (scales, locks), (0, 0), atol=TOL_F64)
    r32 = jax.jit(
        lambda: impact.contact_impulse(
            M.astype(jnp.float32), J.astype(jnp.float32), qd.astype(jnp.float32)
        )
    )()
    r64 = impact.contact_impulse(M, J, qd)
    assert r32.impulse.dtype == jnp.float32
    np.testing.assert_allclose(r32.impulse, r64.impulse, rtol=TOL_F32_REL, atol=1e-5)


def test_gradient_of_the_impulse_matches_finite_differences():
    d = lb.Design.paper()

    def P(a):
        q = lb.posture(d, a)
        qd = jnp.array([0.0, -V_DROP, 0.0, 0.0, 0.0, 0.0])
        return impact.contact_impulse(lb.mass_matrix(d, q), lb.toe_jacobian(d, q), qd).impulse[1]

    a = lb.posture_angles("bent")
    g = jax.jit(jax.grad(P))(a)
    h = 1e-6
    Pj = jax.jit(jax.vmap(P))
    E = h * jnp.eye(4)
    fd = np.asarray(Pj(a + E) - Pj(a - E)) / (2 * h)
    assert_close(g, fd, atol=1e-6)
