"""jaxkin.batched: the structure-exploiting batched RNEA equals jk.rnea, in every path."""

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxkin as jk
from jaxkin import batched
from jaxkin.testing import random_tree

# the bar: the fast path equals jk.rnea to 1e-12 (relative to the torque scale; both are
# float64 recursions of O(1e3) flops on O(1) numbers, different operation order)
TOL_SAME_REL = 1e-12
# float32 against float64 of the same states: ~1e-7 per op, recursion depth 15
TOL_F32_REL = 2e-4


def _gait_model():
    from jaxkin.mechanisms import gait_chain

    return gait_chain.build(gait_chain.Design.paper())


def _states(rng, n, nb, scale=1.0):
    return tuple(scale * rng.normal(size=(n, nb)) for _ in range(3))


def _reference(model, Q, QD, QDD, F=None):
    # eager vmap of jk.rnea: op by op, no compilation of the whole recursion (keeps tests fast)
    if F is None:
        return np.asarray(jax.vmap(lambda a, b, c: jk.rnea(model, a, b, c))(Q, QD, QDD))
    return np.asarray(jax.vmap(lambda a, b, c, f: jk.rnea(model, a, b, c, f))(Q, QD, QDD, F))


def _assert_same(got, ref, rel=TOL_SAME_REL):
    scale = max(1.0, float(np.abs(ref).max()))
    np.testing.assert_allclose(np.asarray(got), ref, rtol=0, atol=rel * scale)


def test_gait_chain_equals_rnea_and_folds(rng):
    model = _gait_model()
    Q, QD, QDD = _states(rng, 700, model.nb)  # not a multiple of chunk * devices: padding
    f = jax.jit(lambda a, b, c: batched.rnea(model, a, b, c, chunk=128))
    _assert_same(f(Q, QD, QDD), _reference(model, Q, QD, QDD))
    # the materialised stages keep one cos per revolute joint (XLA:CPU recomputed them per output)
    txt = f.lower(Q, QD, QDD).compile().as_text()
    n_rev = sum(k == "revolute" for k in model.kinds)
    assert len(re.findall(r" cosine\(", txt)) == n_rev
    # structure folding: the gait chain's hand count is far below a generic 15-body chain's
    cnt = batched.rnea_flop_count(model)
    generic = batched.rnea_flop_count(random_tree(1, 15, chain=True, p_coordinate_axis=0.0))
    assert cnt["sincos"] == n_rev
    assert cnt["flops"] < 0.4 * generic["flops"]


def test_external_forces_and_random_trees(rng):
    for seed in (0,):
        model = random_tree(seed, 6)  # generic axes, prismatic joints, rotated placements
        Q, QD, QDD = _states(rng, 300, model.nb)
        F = rng.normal(size=(300, model.nb, 6))
        got = jax.jit(lambda a, b, c, f, m=model: batched.rnea(m, a, b, c, f, chunk=64))(
            Q, QD, QDD, F
        )
        _assert_same(got, _reference(model, Q, QD, QDD, F))


def test_traced_model_takes_the_unfolded_path(rng):
    model = random_tree(4, 3, chain=True)
    Q, QD, QDD = _states(rng, 64, model.nb)
    # the model as a jit argument: its numbers are tracers, nothing folds, same torques
    got = jax.jit(lambda m, a, b, c: batched.rnea(m, a, b, c, chunk=32))(model, Q, QD, QDD)
    _assert_same(got, _reference(model, Q, QD, QDD))


def test_float32_and_one_device(rng):
    model = _gait_model()
    Q, QD, QDD = _states(rng, 256, model.nb, scale=0.5)
    ref = _reference(model, Q, QD, QDD)
    m32 = model.astype(jnp.float32)
    args32 = [jnp.asarray(x, jnp.float32) for x in (Q, QD, QDD)]
    dev = jax.local_devices()[:1]
    got = jax.jit(lambda a, b, c: batched.rnea(m32, a, b, c, chunk=128, devices=dev))(*args32)
    assert got.dtype == jnp.float32
    _assert_same(got, ref, rel=TOL_F32_REL)


def test_shape_errors():
    model = random_tree(0, 3)
    z = np.zeros((4, 3))
    with pytest.raises(ValueError, match="QD must have shape"):
        batched.rnea(model, z, np.zeros((4, 2)), z)
    with pytest.raises(ValueError, match="f_ext must have shape"):
        batched.rnea(model, z, z, z, f_ext=np.zeros((4, 3)))
    with pytest.raises(ValueError, match="chunk must be a positive integer"):
        batched.rnea(model, z, z, z, chunk=0)
