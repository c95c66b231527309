"""Objective helpers and optax loops: one design or many starts at once.

The loops are pure functions of the start point (``lax.scan`` over the steps), so
``multistart`` is just ``vmap`` of ``minimize`` over a batch of starts, and the whole
optimisation jit-compiles once.

Example::

    import optax
    from jaxkin import optimize

    def loss(x):                       # any scalar, differentiable function of a pytree
        return jnp.sum((x - 1.0) ** 2)

    res = optimize.multistart(loss, starts, optax.adam(1e-2), steps=500)
    best = optimize.best_of(res)

References:
    DeepMind optax documentation, https://optax.readthedocs.io (optimizer API).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax

__all__ = [
    "OptResult",
    "minimize",
    "multistart",
    "best_of",
    "soft_min",
    "soft_max",
    "hinge_penalty",
    "box",
    "unbox",
]


class OptResult(NamedTuple):
    """Result of :func:`minimize`: final params, final loss, loss per step, best params/loss."""

    params: object
    loss: jax.Array
    history: jax.Array
    best_params: object
    best_loss: jax.Array


def minimize(
    loss_fn, params0, optimizer: optax.GradientTransformation, steps: int = 200
) -> OptResult:
    """Minimise ``loss_fn(params)`` from ``params0`` with ``steps`` optax updates (lax.scan).

    Non-finite losses or gradients leave the parameters unchanged for that step (the step is
    recorded with its loss), so one bad region does not poison the run.
    """
    if int(steps) < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    value_and_grad = jax.value_and_grad(loss_fn)
    state0 = optimizer.init(params0)
    inf = jnp.asarray(jnp.inf, dtype=jnp.result_type(float))

    def step(carry, _):
        params, state, best_p, best_l = carry
        loss, grads = value_and_grad(params)
        finite = jnp.isfinite(loss) & jnp.all(
            jnp.stack([jnp.all(jnp.isfinite(g)) for g in jax.tree_util.tree_leaves(grads)])
        )
        grads = jax.tree_util.tree_map(lambda g: jnp.where(finite, g, 0.0), grads)
        updates, new_state = optimizer.update(grads, state, params)
        new_params = optax.apply_updates(params, updates)
        better = finite & (loss < best_l)
        best_p = jax.tree_util.tree_map(lambda b, p: jnp.where(better, p, b), best_p, params)
        best_l = jnp.where(better, loss, best_l)
        return (new_params, new_state, best_p, best_l), loss

    (params, _, best_p, best_l), hist = jax.lax.scan(
        step, (params0, state0, params0, inf.astype(hist_dtype(params0))), None, length=int(steps)
    )
    final = loss_fn(params)
    better = jnp.isfinite(final) & (final < best_l)
    best_p = jax.tree_util.tree_map(lambda b, p: jnp.where(better, p, b), best_p, params)
    best_l = jnp.where(better, final, best_l)
    return OptResult(params, final, hist, best_p, best_l)


def hist_dtype(params):
    leaves = jax.tree_util.tree_leaves(params)
    return jnp.result_type(*leaves) if leaves else jnp.result_type(float)


def multistart(
    loss_fn, starts, optimizer: optax.GradientTransformation, steps: int = 200
) -> OptResult:
    """:func:`minimize` from every start of a batch (leading axis of every leaf of ``starts``)."""
    return jax.vmap(lambda p: minimize(loss_fn, p, optimizer, steps))(starts)


def best_of(result: OptResult):
    """(params, loss, index) of the best start of a :func:`multistart` result."""
    losses = jnp.where(jnp.isfinite(result.best_loss), result.best_loss, jnp.inf)
    k = jnp.argmin(losses)
    return jax.tree_util.tree_map(lambda x: x[k], result.best_params), losses[k], k


def soft_min(x, temperature: float = 0.01, axis=None, normalization: str = "mean"):
    """Smooth minimum of ``x`` (log-sum-exp), differentiable; tends to min(x) as t -> 0.

    With t = ``temperature`` (in the units of ``x``: values within about t of the minimum share
    the weight, the gradient is softmax(-x / t)) and n the number of entries reduced:

    - ``"mean"`` (default): -t log mean exp(-x / t), in [min x, min x + t log n]; a constant
      array gives its value back;
    - ``"sum"``: -t log sum exp(-x / t) = the "mean" value - t log n, in [min x - t log n, min x]
      (a lower bound of the minimum).

    Args:
        x: array of values.
        temperature: t > 0, units of ``x``.
        axis: the axis reduced (None: all entries).
        normalization: "mean" or "sum", see above.
    Returns:
        the smooth minimum, the shape of ``x`` without ``axis``.
    """
    if normalization not in ("mean", "sum"):
        raise ValueError(f'normalization must be "mean" or "sum", got {normalization!r}')
    x = jnp.asarray(x)
    lse = jax.nn.logsumexp(-x / temperature, axis=axis)
    if normalization == "sum":
        return -temperature * lse
    n = x.size if axis is None else x.shape[axis]
    return -temperature * (lse - jnp.log(n))


def soft_max(x, temperature: float = 0.01, axis=None, normalization: str = "mean"):
    """Smooth maximum, -soft_min(-x): t log mean exp(x / t) ("mean") or t log sum exp(x / t)
    ("sum", an upper bound of the maximum); arguments as :func:`soft_min`."""
    return -soft_min(-jnp.asarray(x), temperature, axis, normalization)


def hinge_penalty(x, bound, weight: float = 1.0, upper: bool = True):
    """weight * max(0, x - bound)^2 (upper) or weight * max(0, bound - x)^2 (lower)."""
    d = (x - bound) if upper else (bound - x)
    return weight * jnp.sum(jnp.square(jnp.maximum(d, 0.0)))


def box(u, lo, hi):
    """Map an unconstrained u to (lo, hi) by a sigmoid (design variables with bounds)."""
    return lo + (hi - lo) * jax.nn.sigmoid(u)


def unbox(x, lo, hi, eps: float = 1e-9):
    """Inverse of :func:`box`."""
    t = jnp.clip((x - lo) / (hi - lo), eps, 1 - eps)
    return jnp.log(t) - jnp.log1p(-t)
