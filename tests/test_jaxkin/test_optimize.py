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


# augmented Lagrangian: min (x - 2)^2 + (y - 1)^2 s.t. x + y <= 2 has the KKT point
# (1.5, 0.5) with lambda = 1 (grad f = -lambda grad c: 2 (x - 2) = -lambda, 2 (y - 1) = -lambda)
TOL_AL_X = 2e-3  # adam + cosine decay, 10 x 150 steps
TOL_AL_LAM = 0.1  # lambda moves by mu c per update: mu0 = 10 times the inner residual (~5e-3)


def _al_problem(x):
    f = (x[0] - 2.0) ** 2 + (x[1] - 1.0) ** 2
    return f, jnp.stack([x[0] + x[1] - 2.0, x[0] - 5.0])  # the second is inactive


def _al_run(x0, outer=10, inner=150):
    opt = optax.adam(optax.cosine_decay_schedule(0.05, inner, alpha=0.01))
    return optimize.augmented_lagrangian(
        _al_problem, x0, opt, outer=outer, inner=inner, tol=1e-3, gtol=1e-2
    )


def test_augmented_lagrangian_converges_to_the_kkt_point():
    starts = jnp.array([[0.0, 0.0], [3.0, 3.0], [-2.0, 4.0], [4.0, -1.0]])
    res = jax.jit(jax.vmap(_al_run))(starts)
    np.testing.assert_allclose(res.params, np.tile([1.5, 0.5], (4, 1)), atol=TOL_AL_X)
    np.testing.assert_allclose(res.multipliers[:, 0], 1.0, atol=TOL_AL_LAM)
    np.testing.assert_allclose(res.multipliers[:, 1], 0.0, atol=1e-12)
    np.testing.assert_allclose(res.objective, 0.5, atol=2 * TOL_AL_X)
    assert res.history.shape == (4, 10, 3)
    assert bool(jnp.all(res.converged))
    assert float(jnp.max(res.max_violation)) <= 1e-3
    # an inactive constraint only: the unconstrained minimum, zero multipliers, from a feasible
    # start the iterates stay feasible
    r = optimize.augmented_lagrangian(
        lambda x: (jnp.sum((x - 0.5) ** 2), jnp.stack([x[0] + x[1] - 2.0])),
        jnp.zeros(2),
        optax.adam(0.05),
        outer=3,
        inner=100,
    )
    np.testing.assert_allclose(r.params, [0.5, 0.5], atol=TOL_AL_X)
    assert float(r.multipliers[0]) == 0.0 and float(jnp.max(r.history[:, 1])) == 0.0


def test_augmented_lagrangian_with_a_box_projection_and_warm_start():
    # the problem above with x <= 1.2 by projection: the KKT point is (1.2, 0.8) with lambda =
    # 0.4 (2 (y - 1) = -lambda; in x the gradient -1.2 + 0.4 < 0 pushes against the bound, so the
    # projected-gradient residual is 0 there while the plain gradient is not)
    def run(x0):
        opt = optax.adam(optax.exponential_decay(0.05, 10 * 150, 0.01))
        return optimize.augmented_lagrangian(
            _al_problem,
            x0,
            opt,
            outer=10,
            inner=150,
            tol=1e-3,
            gtol=1e-2,
            project=lambda x: jnp.clip(x, -10.0, jnp.array([1.2, 10.0])),
            warm_start=True,
        )

    starts = jnp.array([[0.0, 0.0], [1.2, 3.0], [-2.0, 4.0], [1.0, -1.0]])
    res = jax.jit(jax.vmap(run))(starts)
    np.testing.assert_allclose(res.params, np.tile([1.2, 0.8], (4, 1)), atol=TOL_AL_X)
    np.testing.assert_allclose(res.multipliers[:, 0], 0.4, atol=TOL_AL_LAM)
    assert bool(jnp.all(res.params[:, 0] <= 1.2))  # every iterate projected
    assert bool(jnp.all(res.converged))
    assert float(jnp.max(res.stationarity)) <= 1e-2


def test_al_penalty_matches_its_closed_form_and_gradient():
    c = jnp.array([0.3, -0.2, -2.0])
    lam = jnp.array([1.0, 0.5, 0.1])
    mu = 4.0
    # active where lam + mu c > 0: lam c + mu c^2 / 2; inactive: -lam^2 / (2 mu)
    want = (1.0 * 0.3 + 2.0 * 0.09) - 0.5**2 / 8.0 - 0.1**2 / 8.0  # only c_0 active
    assert float(optimize.al_penalty(c, lam, mu)) == pytest.approx(want, rel=1e-12)
    g = jax.grad(optimize.al_penalty)(c, lam, mu)
    np.testing.assert_allclose(g, jnp.maximum(lam + mu * c, 0.0), rtol=1e-12)


def test_augmented_lagrangian_rejects_bad_arguments():
    with pytest.raises(ValueError, match="outer"):
        optimize.augmented_lagrangian(_al_problem, jnp.zeros(2), optax.adam(0.1), outer=0)
    with pytest.raises(ValueError, match="mu0"):
        optimize.augmented_lagrangian(_al_problem, jnp.zeros(2), optax.adam(0.1), mu0=0.0)
    with pytest.raises(ValueError, match="1-D"):
        optimize.augmented_lagrangian(
            lambda x: (jnp.sum(x), jnp.sum(x)), jnp.zeros(2), optax.adam(0.1)
        )
    with pytest.raises(ValueError, match="nonfinite"):
        optimize.augmented_lagrangian(_al_problem, jnp.zeros(2), optax.adam(0.1), nonfinite="bad")
