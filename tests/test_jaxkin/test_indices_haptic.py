"""GPI (force / torque split), GCI (position / orientation split) and sensitivity of
jaxkin.indices, against NumPy on random matrices and the spec's reference values."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxkin import indices
from jaxkin.mechanisms import pantograph_haptic as ph
from tests.helpers import TOL_F32_REL, check_jit_vmap

# LAPACK SVD / inverse against NumPy's on well-conditioned 6x6 matrices: round-off only
TOL_NUMPY = 1e-11
# spec 12 sensitivities are printed to 6 significant digits
TOL_REF_REL = 5e-6


def _rand(seed, n=6):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, n)) + 3 * np.eye(n)


@pytest.mark.parametrize("seed", range(4))
def test_payload_and_isotropy_split_match_numpy(seed):
    J = _rand(seed)
    sv = np.linalg.svd(J, compute_uv=False)
    svv = np.linalg.svd(J[:, :3], compute_uv=False)
    svw = np.linalg.svd(J[:, 3:], compute_uv=False)
    pay = indices.payload_split(jnp.asarray(J))
    np.testing.assert_allclose(
        [pay[k] for k in ("max", "min", "force_max", "force_min", "torque_max", "torque_min")],
        [sv[0], sv[-1], svv[0], svv[-1], svw[0], svw[-1]],
        rtol=TOL_NUMPY,
    )
    iso = indices.isotropy_split(jnp.asarray(J))
    np.testing.assert_allclose(
        [iso["full"], iso["pos"], iso["ori"]],
        [sv[-1] / sv[0], svv[-1] / svv[0], svw[-1] / svw[0]],
        rtol=TOL_NUMPY,
    )


def test_gpi_gci_are_masked_workspace_means():
    Js = np.stack([_rand(s) for s in range(5)])
    mask = np.array([True, False, True, True, False])
    g = indices.gpi(jnp.asarray(Js), mask=jnp.asarray(mask))
    c = indices.gci(jnp.asarray(Js), mask=jnp.asarray(mask))
    svv = np.array([np.linalg.svd(J[:, :3], compute_uv=False) for J in Js])
    svw = np.array([np.linalg.svd(J[:, 3:], compute_uv=False) for J in Js])
    np.testing.assert_allclose(g["force_max"], svv[mask, 0].mean(), rtol=TOL_NUMPY)
    np.testing.assert_allclose(g["torque_min"], svw[mask, -1].mean(), rtol=TOL_NUMPY)
    np.testing.assert_allclose(c["pos"], (svv[mask, -1] / svv[mask, 0]).mean(), rtol=TOL_NUMPY)
    np.testing.assert_allclose(c["ori"], (svw[mask, -1] / svw[mask, 0]).mean(), rtol=TOL_NUMPY)
    # weights: a volume-weighted mean
    w = np.array([1.0, 5.0, 2.0, 1.0, 3.0])
    gw = indices.gpi(jnp.asarray(Js), weights=jnp.asarray(w))
    sv = np.array([np.linalg.svd(J, compute_uv=False) for J in Js])
    np.testing.assert_allclose(gw["max"], (w * sv[:, 0]).sum() / w.sum(), rtol=TOL_NUMPY)
    # empty workspace: NaN, not zero
    assert np.isnan(float(indices.gci(jnp.asarray(Js), mask=jnp.zeros(5, bool))["full"]))


def test_sensitivity_matches_numpy_and_spec_reference():
    J = _rand(7)
    S = indices.sensitivity(jnp.asarray(J))
    np.testing.assert_allclose(S, np.abs(np.linalg.inv(J)).sum(axis=1), rtol=TOL_NUMPY)
    # spec 12: baseline at p = (20, -10, 260) mm, (u, v, gamma) = (10, -5, 15) deg
    deg = np.pi / 180
    d = ph.Design.paper()
    p, R = jnp.array([0.02, -0.01, 0.26]), ph.euler_xyz(10 * deg, -5 * deg, 15 * deg)
    Sp = indices.sensitivity(ph.jacobian(d, p, R))
    np.testing.assert_allclose(
        Sp, [0.254819, 0.180334, 0.098985, 0.908281, 1.166791, 0.772718], rtol=TOL_REF_REL * 10
    )
    # Euler-angle sensitivities: K_e = blockdiag(I, E^-1) K; E = I at zero angles
    E = ph.euler_rates_matrix(10 * deg, -5 * deg)
    Se = indices.sensitivity(ph.jacobian(d, p, R), E=E)
    K = np.linalg.inv(np.asarray(ph.jacobian(d, p, R)))
    Ke = np.vstack([K[:3], np.linalg.solve(np.asarray(E), K[3:])])
    np.testing.assert_allclose(Se, np.abs(Ke).sum(axis=1), rtol=TOL_NUMPY)
    np.testing.assert_allclose(indices.sensitivity(jnp.asarray(J), E=jnp.eye(3)), S, rtol=0)


def test_singular_jacobian_gives_inf_not_nan():
    J = _rand(3)
    J[:, 2] = J[:, 1]
    S = indices.sensitivity(jnp.asarray(J))
    assert np.all(np.isinf(S))
    iso = indices.isotropy_split(jnp.zeros((6, 6)))
    assert all(float(v) == 0.0 for v in iso.values())
    g = jax.grad(lambda J: indices.isotropy_split(J)["pos"])(jnp.asarray(_rand(4)))
    assert np.all(np.isfinite(g))


def test_transforms_and_float32():
    Js = jnp.asarray(np.stack([_rand(s) for s in range(3)]))
    check_jit_vmap(lambda J: indices.payload_split(J), (Js,), (0,))
    check_jit_vmap(lambda J: indices.sensitivity(J), (Js,), (0,))
    S32 = jax.jit(indices.sensitivity)(Js[0].astype(jnp.float32))
    assert S32.dtype == jnp.float32
    np.testing.assert_allclose(S32, indices.sensitivity(Js[0]), rtol=TOL_F32_REL)


def test_bad_shapes_raise():
    with pytest.raises(ValueError, match="J must be square"):
        indices.sensitivity(jnp.zeros((6, 5)))
    with pytest.raises(ValueError, match="n_lin"):
        indices.payload_split(jnp.zeros((6, 6)), n_lin=6)
    with pytest.raises(ValueError, match="Js"):
        indices.gpi(jnp.zeros((6, 6)))
    with pytest.raises(ValueError, match="E must"):
        indices.sensitivity(jnp.eye(6), E=jnp.eye(2))
