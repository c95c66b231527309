"""optax loops: convergence on a known problem, multistart, non-finite robustness, helpers."""

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from jaxkin import optimize
from tests.helpers import TraceCounter

# Adam at lr 0.05 for 400 steps on a quadratic bowl: converges to ~1e-6
TOL_OPT = 1e-3


def test_minimize_and_multistart_find_minimum():
    target = jnp.array([1.0, -2.0])

    def loss(x):
        return jnp.sum((x - target) ** 2) + 0.1 * jnp.sum((x - target) ** 4)

    r = optimize.minimize(loss, jnp.zeros(2), optax.adam(0.05), steps=400)
    np.testing.assert_allclose(r.best_params, target, atol=TOL_OPT)
    assert r.history.shape == (400,) and float(r.history[-1]) < float(r.history[0])

    # multistart of a double well: the best start finds the deeper well at x = -1
    def well(x):
        return (x[0] ** 2 - 1.0) ** 2 + 0.3 * x[0]

    counter = TraceCounter(well)
    starts = jnp.linspace(-2.0, 2.0, 9)[:, None]
    res = jax.jit(lambda s: optimize.multistart(counter, s, optax.adam(0.05), steps=300))(starts)
    p, lval, k = optimize.best_of(res)
    assert abs(float(p[0]) + 1.04) < 0.02
    assert float(lval) <= float(jnp.min(res.best_loss)) + 1e-12
    assert counter.count <= 3  # traced for value_and_grad and the final loss, not per start


def test_nonfinite_steps_are_skipped():
    def loss(x):
        return jnp.where(x[0] > 0.5, jnp.nan, jnp.sum((x - 1.0) ** 2))

    r = optimize.minimize(loss, jnp.zeros(1), optax.sgd(0.3), steps=20)
    assert np.isfinite(float(r.best_loss))
    assert float(r.best_params[0]) <= 0.5


def test_soft_min_max_box():
    x = jnp.array([3.0, 1.0, 2.0])
    assert abs(float(optimize.soft_min(x, 1e-3)) - 1.0) < 2e-3
    assert abs(float(optimize.soft_max(x, 1e-3)) - 3.0) < 2e-3
    assert float(optimize.soft_min(x, 1.0)) < 1.0 + 1e-9 + np.log(3)
    u = jnp.array([-3.0, 0.0, 4.0])
    b = optimize.box(u, 1.0, 2.0)
    assert jnp.all((b > 1.0) & (b < 2.0))
    np.testing.assert_allclose(optimize.unbox(b, 1.0, 2.0), u, atol=1e-9)
    assert float(optimize.hinge_penalty(jnp.array(3.0), 2.0, 10.0)) == 10.0
    assert float(optimize.hinge_penalty(jnp.array(1.0), 2.0)) == 0.0


def test_history_progress_and_nonfinite_modes(capsys):
    # history[k] is the loss at the k-th iterate, before its update: plain gradient descent on
    # (x - 1)^2 with rate 0.25 halves the error every step (x_k = 1 - 2^-k from x_0 = 0)
    def loss(x):
        return jnp.sum((x - 1.0) ** 2)

    run = jax.jit(lambda x0: optimize.minimize(loss, x0, optax.sgd(0.25), steps=6))
    r = run(jnp.zeros(1))
    np.testing.assert_allclose(r.history, 0.25 ** np.arange(6), rtol=1e-12)
    np.testing.assert_allclose(r.loss, 0.25**6, rtol=1e-12)
    # the progress bar ticks on stderr and changes nothing
    rp = optimize.minimize(loss, jnp.zeros(1), optax.sgd(0.25), steps=6, progress="fit")
    jax.effects_barrier()
    assert "fit" in capsys.readouterr().err
    np.testing.assert_array_equal(rp.history, r.history)
    np.testing.assert_array_equal(rp.params, r.params)
    res = optimize.multistart(loss, jnp.zeros((3, 1)), optax.sgd(0.25), 6, progress=True)
    jax.effects_barrier()
    assert res.history.shape == (3, 6) and "0/6" in capsys.readouterr().err  # one bar, 6 steps

    # a NaN in one gradient entry: "step" drops the whole step, "entry" only that entry
    def half_bad(x):
        return (x[0] - 1.0) ** 2 + 0.0 * jnp.sqrt(x[1])

    x0 = jnp.array([0.0, -1.0])
    step = optimize.minimize(half_bad, x0, optax.sgd(0.25), steps=6)
    entry = optimize.minimize(half_bad, x0, optax.sgd(0.25), steps=6, nonfinite="entry")
    np.testing.assert_array_equal(step.params, x0)
    np.testing.assert_allclose(entry.params, [1.0 - 0.5**6, -1.0], rtol=1e-12)
    assert not np.isfinite(float(step.best_loss))  # no iterate had a finite loss
    with pytest.raises(ValueError, match="nonfinite"):
        optimize.minimize(loss, x0, optax.sgd(0.1), steps=2, nonfinite="skip")
    with pytest.raises(ValueError, match="steps"):
        optimize.minimize(loss, x0, optax.sgd(0.1), steps=0)
