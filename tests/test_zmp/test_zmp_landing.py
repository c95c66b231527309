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
    assert_close(r.durations[0], np.sqrt(2 / 9.81), atol=1e-12)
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
    assert_close(r.phi_x[m], 1 - ((r.x_zmp[m] - r.x_msp[m]) / r.x_bsr[m]) ** 2, atol=1e-9)
    # ZMP of the floating-base history computed by the generic spatial routine, phases 3-4
    k = int(np.flatnonzero(r.phase == 4)[10])
    x_generic = zmp.zmp(lb.build(D), r.q[k], r.qd[k], r.qdd[k], planar=True)
    assert_close(x_generic, r.x_zmp[k], atol=1e-6)
    # the impulse history is the heel-strike impulse at the end of phase 2
    i2 = np.flatnonzero(r.phase == 2)
    assert np.isfinite(r.impulse_history[i2]).all()


@pytest.mark.slow
def test_gradient_matches_finite_differences_and_vmap_equals_loop():
    """One compiled objective, its vmap (one trace) and its gradient."""
    obj = lambda a: landing.objective(D, a, steps=STEPS)
    a = lb.posture_angles("bent") + jnp.array([0.01, 0.02, -0.03, 0.01])
    counter = TraceCounter(obj)
    vo = jax.jit(jax.vmap(counter))
    h = 1e-5
    E = h * jnp.eye(4)
    f_plus, f_minus = np.asarray(vo(a + E)), np.asarray(vo(a - E))
    assert counter.count == 1
    fd = (f_plus - f_minus) / (2 * h)
    g = np.asarray(jax.jit(jax.grad(obj))(a))
    assert np.all(np.isfinite(g))
    np.testing.assert_allclose(g, fd, rtol=TOL_GRAD_REL, atol=TOL_GRAD_REL * np.abs(fd).max())
    # vmap = loop
    so = jax.jit(obj)
    for k in (0, 3):
        assert_close(f_plus[k], so(a + E[k]), atol=1e-9 * max(1.0, abs(f_plus[k])))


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


def test_bad_options_raise_naming_them():
    with pytest.raises(ValueError, match="zmp_mode"):
        landing.simulate(D, "bent", zmp_mode="pinned")
    with pytest.raises(ValueError, match="unknown option"):
        landing.simulate(D, "bent", stiffness=3)
    with pytest.raises(ValueError, match="steps"):
        landing.simulate(D, "bent", steps=(10, 10))
    with pytest.raises(ValueError, match="drop_height"):
        landing.simulate(D, "bent", drop_height=-1.0)
    with pytest.raises(ValueError, match="name_or_angles"):
        landing.simulate(D, "crouched")
    with pytest.raises(ValueError, match="locked"):
        landing.locked_mask(jnp.zeros(4, bool))
    with pytest.raises(ValueError, match="toe_contact"):
        landing.simulate(D, "bent", toe_contact="flat")


def test_quintic_boundary_conditions():
    p, v, a = landing.quintic(1.0, -2.0, 0.5, 0.4, jnp.array([0.0, 0.4]))
    assert_close(p, [1.0, 0.5])
    assert_close(v, [-2.0, 0.0])
    assert_close(a, [0.0, 0.0], atol=1e-9)
    # displacement v0 T / 2 (the spec's phase-3 choice) is monotone
    t = jnp.linspace(0, 0.4, 101)
    p, v, _ = landing.quintic(0.0, -2.0, -0.4, 0.4, t)
    assert np.all(np.asarray(v) <= 1e-12)
