"""zmp.nullspace: pseudo-inverses, projectors, resolution; the squat in the three ZMP modes."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import zmp
from jaxkin.mechanisms import landing_body as lb
from tests.helpers import TOL_F64, assert_close
from zmp import landing


def test_damped_pinv_and_projector(rng):
    J = jnp.asarray(rng.normal(size=(2, 4)))
    assert_close(zmp.damped_pinv(J), np.linalg.pinv(np.asarray(J)), atol=TOL_F64)
    N = zmp.nullspace_projector(J)
    assert_close(J @ N, np.zeros((2, 4)), atol=TOL_F64)
    assert_close(N @ N, N, atol=TOL_F64)
    with pytest.raises(ValueError, match="A must"):
        zmp.damped_pinv(jnp.zeros(3))
    for n in (1, 2, 3, 4):  # closed-form adjugates and the LU fallback
        G, B = rng.normal(size=(n, n)), rng.normal(size=(n, 2))
        assert_close(
            zmp.nullspace.small_solve(jnp.asarray(G), jnp.asarray(B)),
            np.linalg.solve(G, B),
            atol=1e-9,
        )


def test_resolve_meets_task_and_secondary_condition(rng):
    J = jnp.asarray(rng.normal(size=(2, 4)))
    h, udd = jnp.asarray(rng.normal(size=2)), jnp.asarray(rng.normal(size=2))
    A, y = jnp.asarray(rng.normal(size=(1, 4))), jnp.asarray(rng.normal(size=1))
    qdd, eps, N = zmp.resolve(J, h, udd, A, y, damping=0.0)
    assert_close(J @ qdd + h, udd, atol=1e-9)
    assert_close(A @ qdd, y, atol=1e-9)
    # damped: the task is still met exactly (the correction lies in the null space)
    qdd_d, _, _ = zmp.resolve(J, h, udd, A, y, damping=1.0)
    assert_close(J @ qdd_d + h, udd, atol=1e-9)
    assert float(jnp.abs(A @ qdd_d - y)[0]) > 0


def _squat_start(d, offset=-0.04):
    """A standing pose at rest with the COM `offset` from the foot's midpoint (the MSP)."""
    # knee 20 deg, hip 25 deg flexion; the ankle angle solved so that x_com - x_msp = offset
    m = jnp.concatenate([d.mass[jnp.array(lb.CHAIN_LINKS["ankle"])], d.mass[3:]])

    def com_err(a):
        phi = jnp.array([a, jnp.deg2rad(20.0), -jnp.deg2rad(45.0)])
        pos = lb.chain_points(d, "ankle", phi)
        xs = jnp.concatenate([pos[2:5], jnp.array([d.com_fraction[3] * d.length[3]])])
        return jnp.sum(m * xs) / jnp.sum(m) - (0.5 * d.length[3] + offset)

    a = jnp.pi / 2
    for _ in range(30):  # Newton on one angle
        a = a - com_err(a) / jax.grad(com_err)(a)
    return jnp.array([a, jnp.deg2rad(20.0), -jnp.deg2rad(45.0)])


@pytest.mark.slow
def test_exact_zmp_mode_pins_the_zmp_then_drifts_and_com_servo_settles():
    """Spec section 6: exact mode keeps Phi_x = 1 while its self-motion grows; the COM servo
    keeps the ZMP on the foot and ends at the MSP."""
    d = lb.Design.paper()
    phi0 = _squat_start(d)
    run = jax.jit(
        lambda mode_w: (
            landing.squat(d, phi0, zmp_mode="exact"),
            landing.squat(d, phi0, zmp_mode="com_servo"),
        )
    )
    ex, cs = run(0.0)
    n_down = 500
    # exact: the ZMP stays at the MSP where the damped solution allows it (first 200 ms)
    early = np.asarray(ex.phi_x[:200])
    assert np.all(early > 1 - 1e-3)
    # ... while the self-motion grows: joint rates far beyond those of the servo solution
    rate_ex = np.nanmax(np.abs(np.asarray(ex.phid)), axis=1)
    rate_cs = np.abs(np.asarray(cs.phid)).max()
    assert (not np.all(np.isfinite(rate_ex))) or rate_ex[np.isfinite(rate_ex)].max() > 10 * rate_cs
    # COM servo: Phi_x on the foot during the squat, near 1 in the rise, 1 at the end
    phi_cs = np.asarray(cs.phi_x)
    assert phi_cs[:n_down].min() > 0.2
    assert phi_cs[n_down + 400 :].min() > 0.95
    assert abs(phi_cs[-1] - 1.0) < 1e-2
    # the top point went down by the squat depth and came back
    top = np.asarray(cs.top)
    assert_close(top[n_down, 1] - top[0, 1], -0.2, atol=2e-3)
