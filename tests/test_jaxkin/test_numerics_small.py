"""jaxkin.numerics' small dense linear algebra (no LAPACK custom call) against NumPy/LAPACK."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxkin import numerics as nu

# backward stability as LAPACK's getrf/getrs: error relative to the solution, per unit of the
# condition number, and the residual relative to LAPACK's own
REL_PER_COND = 1e-14
EIG_RTOL = 1e-12


@pytest.mark.parametrize("n", [1, 2, 3, 4, 6, 8, 12])
def test_solve_inv_det_match_lapack(n):
    rng = np.random.default_rng(n)
    A = rng.normal(size=(40, n, n))
    B = rng.normal(size=(40, n, 3))
    b = rng.normal(size=(40, n))
    cond = np.linalg.cond(A)
    X_ref = np.linalg.solve(A, B)
    X = np.asarray(nu.solve_small(A, B))
    err = np.abs(X - X_ref).max(axis=(1, 2)) / np.abs(X_ref).max(axis=(1, 2))
    assert np.all(err <= REL_PER_COND * cond)
    x = np.asarray(nu.solve_small(A, b))
    x_ref = np.linalg.solve(A, b[..., None])[..., 0]
    assert np.all(np.abs(x - x_ref).max(axis=1) / np.abs(x_ref).max(axis=1) <= REL_PER_COND * cond)
    Ai = np.asarray(nu.inv_small(A))
    Ai_ref = np.linalg.inv(A)
    err = np.abs(Ai - Ai_ref).max(axis=(1, 2)) / np.abs(Ai_ref).max(axis=(1, 2))
    assert np.all(err <= REL_PER_COND * cond)
    d = np.asarray(nu.det_small(A))
    assert np.all(np.abs(d / np.linalg.det(A) - 1.0) <= REL_PER_COND * cond)


def test_pivoting_handles_a_zero_leading_entry():
    A = np.array([[0.0, 1.0, 2.0], [1.0, 0.0, 3.0], [4.0, -3.0, 8.0]])
    b = np.array([1.0, 2.0, 3.0])
    np.testing.assert_allclose(nu.solve_small(A, b), np.linalg.solve(A, b), rtol=1e-13)
    P = np.eye(5)[[1, 0, 3, 4, 2]]  # a permutation: every leading entry of LU without pivoting 0
    np.testing.assert_allclose(nu.det_small(P), np.linalg.det(P), atol=1e-15)
    np.testing.assert_allclose(nu.inv_small(P), P.T, atol=1e-15)


def test_singular_and_empty_matrices():
    S = np.array([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.5, 0.1, 0.2]])  # rank 2
    S4 = np.zeros((4, 4))
    S4[:3, :3] = S
    assert float(nu.det_small(S4)) == 0.0  # zero pivot: det 0 (as getrf), not NaN
    assert float(nu.det_small(np.zeros((5, 5)))) == 0.0
    assert nu.solve_small(np.zeros((0, 0)), np.zeros((0, 2))).shape == (0, 2)
    assert float(nu.det_small(np.zeros((0, 0)))) == 1.0


def test_gradients_match_closed_forms():
    rng = np.random.default_rng(5)
    A = jnp.asarray(rng.normal(size=(6, 6)) + 3 * np.eye(6))
    b = jnp.asarray(rng.normal(size=6))
    g = jax.grad(lambda A: nu.det_small(A))(A)
    np.testing.assert_allclose(g, np.linalg.det(A) * np.linalg.inv(A).T, rtol=1e-10)
    # d(A^-1 b)/dA = -x^T (x) A^-T: the gradient of sum(A^-1 b) is -(A^-T 1) x^T
    x = np.linalg.solve(A, b)
    g = jax.grad(lambda A: jnp.sum(nu.solve_small(A, b)))(A)
    np.testing.assert_allclose(g, -np.outer(np.linalg.solve(A.T, np.ones(6)), x), rtol=1e-10)


def test_jit_vmap_float32_and_one_trace():
    rng = np.random.default_rng(6)
    A = rng.normal(size=(32, 5, 5)) + 4 * np.eye(5)
    b = rng.normal(size=(32, 5))
    traces = []

    def f(A, b):
        traces.append(1)
        return nu.solve_small(A, b)

    fj = jax.jit(jax.vmap(f))
    out = fj(A, b)
    fj(A + 0.1, b)
    assert len(traces) == 1
    loop = np.stack([np.asarray(nu.solve_small(A[i], b[i])) for i in range(32)])
    np.testing.assert_allclose(out, loop, rtol=1e-13, atol=1e-14)
    out32 = jax.vmap(nu.solve_small)(A.astype(np.float32), b.astype(np.float32))
    assert out32.dtype == jnp.float32
    np.testing.assert_allclose(out32, out, rtol=2e-4, atol=2e-5)


def test_no_lapack_custom_call_up_to_small_n():
    A = jnp.broadcast_to(jnp.eye(nu.SMALL_N) * 2.0, (4, nu.SMALL_N, nu.SMALL_N))
    b = jnp.ones((4, nu.SMALL_N))
    text = jax.jit(jax.vmap(nu.solve_small)).lower(A, b).compile().as_text()
    call = 'custom_call_target="lapack'
    assert call not in text
    A1 = jnp.eye(nu.SMALL_N + 1)  # above SMALL_N: LAPACK
    assert call in jax.jit(nu.inv_small).lower(A1).compile().as_text()


def test_sym3_eigvals():
    rng = np.random.default_rng(7)
    S = rng.normal(size=(200, 3, 3))
    S = S + S.transpose(0, 2, 1)
    e = np.asarray(nu.sym3_eigvals(S))
    np.testing.assert_allclose(e, np.linalg.eigvalsh(S), rtol=EIG_RTOL, atol=EIG_RTOL)
    # repeated eigenvalues: finite values and gradient
    D = jnp.diag(jnp.array([2.0, 2.0, 5.0]))
    np.testing.assert_allclose(nu.sym3_eigvals(D), [2.0, 2.0, 5.0], rtol=1e-6)
    g = jax.grad(lambda A: nu.sym3_eigvals(A)[0])(D)
    assert np.all(np.isfinite(g))


def test_batched_matrix_with_one_right_hand_side():
    rng = np.random.default_rng(8)
    A = rng.normal(size=(2, 3, 3)) + 3 * np.eye(3)
    b = rng.normal(size=3)
    np.testing.assert_allclose(nu.solve_small(A, b), np.linalg.solve(A, b), rtol=1e-13)


def test_bad_shapes_name_the_argument():
    with pytest.raises(ValueError, match="A must be a square"):
        nu.solve_small(np.ones((2, 3)), np.ones(2))
    with pytest.raises(ValueError, match="B must have shape"):
        nu.solve_small(np.eye(3), np.ones(4))
    with pytest.raises(ValueError, match="A must be"):
        nu.sym3_eigvals(np.eye(2))
    with pytest.raises(ValueError, match="A must be a square"):
        nu.det_small(np.ones(3))


# ---- numerics.sincos (one range reduction, two polynomials) ---------------------------------

SINCOS_ULP_F64 = 2.0  # ulp of the value, where |value| > 0.1 (|x| <= 2 pi)
SINCOS_ULP_F64_FAR = 3.0  # the same for |x| <= 1e5
SINCOS_ABS_EPS = 1.0  # absolute error in units of the dtype's eps, everywhere tested
SINCOS_ULP_F32 = 2.0  # float32 (numpy's own float32 sin reaches 1.4-1.5 ulp here)


def _ulp_err(got, ref, dtype):
    big = np.abs(ref) > 0.1
    sp = np.spacing(np.abs(ref).astype(dtype)).astype(np.float64)
    return (np.abs(got - ref) / sp)[big].max(), np.abs(got - ref).max() / np.finfo(dtype).eps


@pytest.mark.parametrize(
    "dtype, lim, ulp",
    [
        (np.float64, 2 * np.pi, SINCOS_ULP_F64),
        (np.float64, 1e5, SINCOS_ULP_F64_FAR),
        (np.float32, 2 * np.pi, SINCOS_ULP_F32),
        (np.float32, 1e3, SINCOS_ULP_F32),
    ],
)
def test_sincos_matches_numpy_to_ulps(dtype, lim, ulp):
    from jaxkin.numerics import sincos

    x = np.random.default_rng(3).uniform(-lim, lim, 100_000).astype(dtype)
    x = np.concatenate([x, (np.arange(-16, 17) * np.pi / 4).astype(dtype)])  # quadrant edges
    s, c = (np.asarray(a, np.float64) for a in jax.jit(sincos)(x))
    xs = x.astype(np.float64)  # reference: numpy in float64 at the same (rounded) arguments
    for got, ref in ((s, np.sin(xs)), (c, np.cos(xs))):
        u, a = _ulp_err(got, ref, dtype)
        assert u <= ulp, u
        assert a <= SINCOS_ABS_EPS, a
    assert jax.jit(sincos)(x)[0].dtype == dtype


def test_sincos_gradient_vmap_and_special_values():
    from jaxkin.numerics import sincos

    x = jnp.linspace(-7.0, 7.0, 29)
    g = jax.vmap(jax.grad(lambda t: 2.0 * sincos(t)[0] + sincos(t)[1]))(x)
    np.testing.assert_allclose(g, 2.0 * np.cos(x) - np.sin(x), rtol=0, atol=1e-15)
    loop = np.array([np.asarray(sincos(t)) for t in x])
    np.testing.assert_array_equal(np.stack(jax.vmap(sincos)(x), axis=1), loop)
    s, c = sincos(jnp.array([np.nan, np.inf, -np.inf, 0.0]))
    assert np.isnan(s[:3]).all() and np.isnan(c[:3]).all()
    assert float(s[3]) == 0.0 and float(c[3]) == 1.0
    s, c = sincos(jnp.array([1, 2]))  # integers become floats
    np.testing.assert_allclose(s, np.sin([1.0, 2.0]), rtol=1e-15)


@pytest.mark.parametrize("bad", [None, "1.0", [1.0, [2.0]], np.array([1 + 2j])])
def test_sincos_names_bad_input(bad):
    from jaxkin.numerics import sincos

    with pytest.raises(ValueError, match="x must be a real array"):
        sincos(bad)


SVD_RTOL = 1e-12  # singular values against numpy.linalg.svd (relative to the largest)


def test_svdvals_matches_numpy_and_guards_non_finite(capfd):
    """svdvals equals numpy's singular values; a matrix with inf/NaN gives NaN without LAPACK's
    DLASCL message on stdout (the other matrices of the batch unchanged), and the gradient of
    the finite matrices is NumPy's u_i v_i^T."""
    rng = np.random.default_rng(3)
    A = rng.normal(size=(5, 6, 6))
    s = np.asarray(jax.jit(nu.svdvals)(A))
    ref = np.linalg.svd(A, compute_uv=False)
    assert np.max(np.abs(s - ref) / ref[:, :1]) <= SVD_RTOL
    assert nu.svdvals(A[0, :2]).shape == (2,)
    bad = A.copy()
    bad[1] = np.inf  # an all-inf matrix makes LAPACK print (one inf entry does not)
    bad[3, 0, 0] = np.nan
    capfd.readouterr()
    sb = np.asarray(jax.jit(nu.svdvals)(bad))
    cap = capfd.readouterr()  # LAPACK's xerbla prints to stdout
    assert "illegal value" not in cap.out + cap.err
    assert np.all(np.isnan(sb[[1, 3]]))
    np.testing.assert_array_equal(sb[[0, 2, 4]], s[[0, 2, 4]])
    g = np.asarray(jax.grad(lambda a: jnp.sum(nu.svdvals(a)[:, 0]))(A))
    u, _, vt = np.linalg.svd(A)
    g_ref = np.einsum("bi,bj->bij", u[:, :, 0], vt[:, 0, :])
    assert np.max(np.abs(g - g_ref)) <= 1e-10
    with pytest.raises(ValueError, match="A must be"):
        nu.svdvals(np.ones(3))
