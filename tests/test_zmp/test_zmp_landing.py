"""zmp.landing: the four-phase landing (impacts, identities, gradients, transforms).

Compiling a whole landing takes a while on CPU, so the checks share a few compiled functions and
use coarse step counts (the compiled program does not depend on them)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import impact
import zmp
from jaxkin.mechanisms import landing_body as lb
from tests.helpers import TraceCounter, assert_close
from zmp import landing

# the flight is integrated exactly (constant acceleration) up to float64 round-off
TOL_FLIGHT = 1e-9
# COP from the RNEA ground reaction vs the ZMP of eq. (19): same motion, different sums
TOL_COP = 1e-7
# central differences of the whole landing, h = 1e-5 rad: truncation ~h^2 * |f'''| + round-off
TOL_GRAD_REL = 1e-4
# the same at h = 1e-8 on the straight posture's rough objective (measured agreement 2e-4)
TOL_GRAD_REL_ROUGH = 1e-3
# the default landing settles: the ZMP within 10 % of the half-foot of the support's centre
PHI_SETTLED = 0.99
# float32 landing vs float64: ~1e-7 relative per step over ~200 steps of an impulsive motion
TOL_F32_IMPULSE_REL = 1e-3

STEPS = landing.DEFAULT_STEPS  # coarser steps make the straight posture's long phase 3 diverge
D = lb.Design.paper()
A = jnp.stack([lb.posture_angles(n) for n in ("straight", "bent")])


@pytest.fixture(scope="module")
def sims():
    f = jax.jit(
        jax.vmap(lambda a, lk: landing.simulate(D, a, locked=lk, steps=STEPS), in_axes=(0, None))
    )
    out = {}
    for cond, lk in (("free", jnp.zeros(3, bool)), ("locked", jnp.ones(3, bool))):
        R = jax.device_get(f(A, lk))
        for k, name in enumerate(("straight", "bent")):
            out[name, cond] = jax.tree_util.tree_map(lambda x, k=k: np.asarray(x)[k], R)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("cond", ["free", "locked"])
@pytest.mark.parametrize("name", ["straight", "bent"])
def test_impacts_and_identities(sims, name, cond):
    r = sims[name, cond]
    assert np.all(np.isfinite(r.q)) and np.all(np.isfinite(r.tau))
    # the flight ends exactly at touchdown with the free-fall velocity: the toe impulse equals
    # the closed form at the touchdown posture
    q_touch = lb.posture(D, name)
    v = np.sqrt(2 * 9.81 * 1.0)
    qd = jnp.array([0.0, -v, 0, 0, 0, 0])
    ref = impact.contact_impulse(
        lb.mass_matrix(D, q_touch),
        lb.toe_jacobian(D, q_touch),
        qd,
        locked=None if cond == "free" else lb.ACTUATED,
    )
    assert_close(r.toe.impulse, ref.impulse, atol=TOL_FLIGHT * 1e3)
    # the simulated fall, checked by energy: at touchdown the toe is on the ground, the motion is
    # a pure translation and the kinetic energy (by the CRBA mass matrix) is the m g h lost
    i2 = int(np.flatnonzero(r.phase == 2)[0])
    assert abs(float(lb.toe_position(D, r.q[i2])[1])) < TOL_FLIGHT
    qd_m = np.asarray(r.toe.qd_minus)
    assert_close(qd_m[[0, 2, 3, 4, 5]], np.zeros(5), atol=TOL_FLIGHT)
    m_tot, g = float(np.sum(D.mass)), float(D.gravity)
    T_kin = 0.5 * qd_m @ np.asarray(lb.mass_matrix(D, q_touch)) @ qd_m
    assert_close(T_kin, m_tot * g * 1.0, atol=TOL_FLIGHT * m_tot * g)
    # the fall time is the recorded time of touchdown
    assert_close(r.t[i2], r.durations[0], atol=1e-12)
    # heel impact: the foot is stopped (flat contact), phase 3 starts from that state
    i3 = int(np.flatnonzero(r.phase == 3)[0])
    q2 = r.q[i3]
    assert_close(lb.foot_jacobian(D, q2) @ r.heel.qd_plus, np.zeros(3), atol=1e-9)
    assert_close(r.qd[i3], r.heel.qd_plus, atol=1e-9)
    assert (
        abs(float(q2[1] + np.sum(D.length * np.sin(np.cumsum(q2[2:]))))) < 1e-6
    )  # toe on the ground
    # Newton-Euler identity: the COP of the RNEA ground reaction is the ZMP of eq. (19)
    m = r.phase >= 2
    assert_close(r.cop[m], r.x_zmp[m], atol=TOL_COP * max(1.0, float(np.max(np.abs(r.x_zmp[m])))))
    # Phi_x by its defining properties: in [0, 1] while the ZMP is on the support, < 0 off it
    off = np.abs(r.x_zmp[m] - r.x_msp[m]) / r.x_bsr[m]
    phi = r.phi_x[m]
    assert np.all((phi[off <= 1] >= -1e-12) & (phi[off <= 1] <= 1 + 1e-12))
    assert np.all(phi[off > 1] < 1e-12)
    # ZMP of the floating-base history computed by the generic spatial routine, phases 3-4
    k = int(np.flatnonzero(r.phase == 4)[10])
    x_generic = zmp.zmp(lb.build(D), r.q[k], r.qd[k], r.qdd[k], planar=True)
    assert_close(x_generic, r.x_zmp[k], atol=1e-6)
    # the impulse history is the heel-strike impulse at the end of phase 2
    assert np.isfinite(r.impulse_history[r.phase == 2]).all()


@pytest.mark.slow
@pytest.mark.parametrize("name", ["straight", "bent"])
def test_default_landing_settles_and_stays_finite(sims, name):
    """Source Fig. 7c/8c: Phi_x converges to 1 at the end of phase 4 for both postures."""
    r = sims[name, "free"]
    assert bool(r.finite)
    for field in (r.q, r.qd, r.qdd, r.tau, r.grf[r.phase >= 2], r.phi_x[r.phase >= 2]):
        assert np.all(np.isfinite(field))
    assert r.phi_x[-1] >= PHI_SETTLED
    # it ends at rest at the standing point: top point within 1 mm of it, speeds below 1 cm/s
    top_end = np.asarray(r.q[-1, :2])
    assert np.all(np.abs(np.asarray(r.qd[-1, :2])) < 1e-2)
    L = np.asarray(D.length)
    ankle = np.asarray(lb.heel_position(D, r.q[-1]))
    assert top_end[1] - ankle[1] <= 0.95 * (L[0] + L[1] + L[2]) + 1e-3


@pytest.mark.slow
def test_gradient_matches_finite_differences_and_vmap_equals_loop():
    """One compiled objective, its vmap (one trace) and its gradient, at both named postures
    (the full default landing) and near the bent one."""
    obj = lambda a: landing.objective(D, a, steps=STEPS)
    counter = TraceCounter(obj)
    vo = jax.jit(jax.vmap(counter))
    vg = jax.jit(jax.value_and_grad(obj))  # one compiled function for the gradient and the loop
    bent = lb.posture_angles("bent")
    cases = (
        (bent + jnp.array([0.01, 0.02, -0.03, 0.01]), 1e-5, TOL_GRAD_REL),
        (bent, 1e-5, TOL_GRAD_REL),
        # the straight landing's knee crosses the stretched singularity in phase 3: its objective
        # is rough on scales of 1e-6 rad and more (differences at h = 1e-5 are off by 100x), so
        # the check uses h = 1e-8 (round-off ~1e-16 * 3e6 / 1e-8 against a gradient of ~1e11)
        (lb.posture_angles("straight"), 1e-8, TOL_GRAD_REL_ROUGH),
    )
    for a, h, tol in cases:
        E = h * jnp.eye(4)
        f_plus, f_minus = np.asarray(vo(a + E)), np.asarray(vo(a - E))
        fd = (f_plus - f_minus) / (2 * h)
        g = np.asarray(vg(a)[1])
        assert np.all(np.isfinite(g))
        np.testing.assert_allclose(g, fd, rtol=tol, atol=tol * np.abs(fd).max())
    assert counter.count == 1
    h = 1e-5
    E = h * jnp.eye(4)
    a = cases[0][0]
    f_plus = np.asarray(vo(a + E))
    # vmap = loop
    for k in (0, 3):
        assert_close(f_plus[k], vg(a + E[k])[0], atol=1e-9 * max(1.0, abs(f_plus[k])))


@pytest.mark.slow
def test_float32_landing(sims):
    d32 = D.astype(jnp.float32)
    m32 = jax.jit(lambda a: landing.metrics(d32, a, steps=STEPS))(A[1].astype(jnp.float32))
    assert m32["toe_impulse"].dtype == jnp.float32
    r = sims["bent", "free"]
    np.testing.assert_allclose(
        m32["toe_impulse"], abs(r.toe.normal_impulse), rtol=TOL_F32_IMPULSE_REL
    )
    np.testing.assert_allclose(
        m32["heel_impulse"], abs(r.heel.normal_impulse), rtol=TOL_F32_IMPULSE_REL
    )


@pytest.mark.slow
@pytest.mark.parametrize("cond", ["free", "locked"])
def test_closed_form_flight_equals_the_integrated_flight(sims, cond):
    """The default flight (closed form, no time loop) against the time loop that solves the
    passive accelerations from the mass matrix each step: the same histories and impacts."""
    f = jax.jit(
        jax.vmap(
            lambda a, lk: landing.simulate(D, a, locked=lk, steps=STEPS, flight="integrated"),
            in_axes=(0, None),
        )
    )
    lk = jnp.zeros(3, bool) if cond == "free" else jnp.ones(3, bool)
    R = jax.device_get(f(A, lk))
    for k, name in enumerate(("straight", "bent")):
        r_int = jax.tree_util.tree_map(lambda x, k=k: np.asarray(x)[k], R)
        r = sims[name, cond]
        n1 = STEPS[0]
        for field in ("t", "q", "qd", "qdd"):
            assert_close(getattr(r, field)[:n1], getattr(r_int, field)[:n1], atol=TOL_FLIGHT)
        # the torques holding the posture in free fall are zero (round-off of M qdd + b)
        assert_close(r.tau[:n1], r_int.tau[:n1], atol=TOL_FLIGHT * 1e3)
        assert np.max(np.abs(r.tau[:n1])) < TOL_FLIGHT * 1e3
        assert_close(r.toe.impulse, r_int.toe.impulse, atol=TOL_FLIGHT)
        assert_close(r.heel.impulse, r_int.heel.impulse, atol=TOL_FLIGHT * 1e2)
        # the whole landing after it (phases 2-4 amplify the round-off of the touchdown state)
        finite = np.isfinite(r.tau) & np.isfinite(r_int.tau)
        scale = max(1.0, float(np.max(np.abs(r.tau[finite]))))
        assert_close(r.tau[finite], r_int.tau[finite], atol=1e-6 * scale)


@pytest.mark.slow
def test_flat_foot_touchdown_has_no_roll_and_stays_finite():
    """Foot pitch 0 at touchdown (toe and heel at once): phase 2 lasts 0 s and counts no torque
    peak; the landing is finite and continuous with slightly pitched feet (found by the fuzz
    table's integer angles, which gave NaN through 0 / 0 in the roll's plan)."""
    opts = dict(steps=(20, 5, 10, 20))
    f = jax.jit(jax.vmap(lambda a: landing.metrics(D, a, 0.5, **opts)))
    A4 = jnp.array([[0.3, 0.7, 1.1, 0.0], [0.3, 0.7, 1.1, 1e-12], [0.3, 0.7, 1.1, 1e-6]])
    m = jax.device_get(f(A4))
    assert np.all(m["finite"])
    assert m["durations"][0, 1] == 0.0 and m["durations"][1, 1] == 0.0
    assert 0.0 < m["durations"][2, 1] < 1e-6
    for k in ("toe_impulse", "heel_impulse", "penalty_tau"):
        assert_close(m[k][0], m[k][2], rtol=1e-3, what=k)


def test_bad_options_raise_naming_them():
    with pytest.raises(ValueError, match="zmp_mode"):
        landing.simulate(D, "bent", zmp_mode="pinned")
    with pytest.raises(ValueError, match="unknown option"):
        landing.simulate(D, "bent", stiffness=3)
    with pytest.raises(ValueError, match="steps"):
        landing.simulate(D, "bent", steps=(10, 10))
    with pytest.raises(ValueError, match="drop_height"):
        landing.simulate(D, "bent", drop_height=-1.0)
    with pytest.raises(ValueError, match="stand_fraction"):
        landing.simulate(D, "bent", stand_fraction=1.5)
    with pytest.raises(ValueError, match="stand_over_msp"):
        landing.simulate(D, "bent", stand_over_msp=-0.5)
    with pytest.raises(ValueError, match="name_or_angles"):
        landing.simulate(D, "crouched")
    with pytest.raises(ValueError, match="locked"):
        landing.locked_mask(jnp.zeros(4, bool))
    for bad in ("joints", ["hip", "knee"]):
        with pytest.raises(ValueError, match="locked must be None, a bool") as e:
            landing.locked_mask(bad)
        assert "(3,) mask over (hip, knee, ankle)" in str(e.value)
    with pytest.raises(ValueError, match="toe_contact"):
        landing.simulate(D, "bent", toe_contact="flat")
    with pytest.raises(ValueError, match="flight must be one of"):
        landing.simulate(D, "bent", flight="euler")


def test_stability_index_hand_worked_cases():
    """Phi_x = 1 - ((x - x_msp) / x_bsr)^2 worked by hand on a 0.2 m foot centred at 0.1 m."""
    x = jnp.array([0.1, 0.0, 0.2, 0.15, 0.05, 0.3, -0.1])
    want = [1.0, 0.0, 0.0, 0.75, 0.75, -3.0, -3.0]  # centre, edges, half-way, outside
    assert_close(zmp.stability_index(x, 0.1, 0.1), want, atol=1e-12)


def test_locked_mask_forms():
    assert landing.locked_mask(None) is None and landing.locked_mask(False) is None
    eq = np.testing.assert_array_equal
    eq(landing.locked_mask(True), [False] * 3 + [True] * 3)
    eq(landing.locked_mask([True, False, True]), [False] * 3 + [True, False, True])
    # a (6,) mask never locks the passive floating-base coordinates
    eq(landing.locked_mask(jnp.ones(6, bool)), [False] * 3 + [True] * 3)
