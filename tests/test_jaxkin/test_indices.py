"""Basic indices against numpy and their degenerate limits."""

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin import indices
from tests.helpers import assert_close

TOL = 1e-12


def test_indices_against_numpy(rng):
    J = rng.normal(size=(6, 6))
    s = np.linalg.svd(J, compute_uv=False)
    assert_close(indices.singular_values(J), s, TOL)
    assert_close(indices.condition_number(J), np.linalg.cond(J), 1e-9)
    assert_close(indices.inverse_condition_number(J), 1 / np.linalg.cond(J), TOL)
    assert_close(indices.manipulability(J), abs(np.linalg.det(J)), 1e-10)
    J2 = rng.normal(size=(2, 3))
    assert_close(indices.manipulability(J2), np.sqrt(np.linalg.det(J2 @ J2.T)), 1e-12)


def test_singular_and_averages():
    J = jnp.array([[1.0, 0.0], [0.0, 0.0]])
    assert float(indices.inverse_condition_number(J)) == 0.0
    assert np.isfinite(float(indices.condition_number(J)))
    g = jax.grad(lambda a: indices.inverse_condition_number(jnp.diag(jnp.array([a, 1.0]))))(2.0)
    assert np.isfinite(float(g))
    v = jnp.array([1.0, 2.0, 3.0, 100.0])
    m = jnp.array([True, True, True, False])
    assert float(indices.global_average(v, mask=m)) == 2.0
    assert float(indices.global_average(v, weights=jnp.array([1.0, 0, 0, 1]))) == 50.5
    lo, hi = indices.global_min_max(v, mask=m)
    assert (float(lo), float(hi)) == (1.0, 3.0)
    assert np.isnan(float(indices.global_average(v, mask=jnp.zeros(4, bool))))
