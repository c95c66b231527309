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

import sys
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
    """Result of :func:`minimize` (a leading start axis on every field after :func:`multistart`).

    Attributes:
        params: the parameters after the last update.
        loss: the loss at ``params``.
        history: (steps,) the loss at the parameters *before* each update (step k records
            ``loss_fn`` at the k-th iterate; the loss after the last update is ``loss``).
        best_params: the finite iterate with the smallest loss (``params0`` if none is finite).
        best_loss: its loss (inf if no iterate had a finite loss).
    """

    params: object
    loss: jax.Array
    history: jax.Array
    best_params: object
    best_loss: jax.Array


NONFINITE = ("step", "entry")


class _Ticks:
    """A tqdm bar of ``total`` steps on stderr, opened at the first tick, closed at the last.

    Ticked from inside the compiled loop (``jax.debug.callback``); it reopens on the next run, so
    one jit-compiled optimisation shows a fresh bar every time it is called.
    """

    def __init__(self, total: int, desc: str):
        self.total, self.desc, self.bar = total, desc, None

    def __call__(self, _step):
        if self.bar is None:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=self.total, desc=self.desc, file=sys.stderr, leave=False)
        self.bar.update(1)
        if self.bar.n >= self.total:
            self.bar.close()
            self.bar = None


def _finite_grads(loss, grads, nonfinite):
    """(gradient with its non-finite part zeroed, whether loss and gradient are all finite).

    "step" zeroes the whole gradient when anything is non-finite, "entry" only the non-finite
    entries.
    """
    leaves = jax.tree_util.tree_leaves(grads)
    finite = jnp.isfinite(loss) & jnp.all(jnp.stack([jnp.all(jnp.isfinite(g)) for g in leaves]))
    if nonfinite == "entry":
        keep = lambda g: jnp.where(jnp.isfinite(g), g, 0.0)  # noqa: E731
    else:
        keep = lambda g: jnp.where(finite, g, 0.0)  # noqa: E731
    return jax.tree_util.tree_map(keep, grads), finite


def minimize(
    loss_fn,
    params0,
    optimizer: optax.GradientTransformation,
    steps: int = 200,
    *,
    progress: bool | str = False,
    nonfinite: str = "step",
) -> OptResult:
    """Minimise ``loss_fn(params)`` from ``params0`` with ``steps`` optax updates (lax.scan).

    Each step evaluates the loss and its gradient at the current iterate, records the loss in
    ``history`` and applies ``optimizer``'s update. Non-finite values are kept out of the update:
    with ``nonfinite="step"`` (default) a step whose loss or gradient has a non-finite entry gets a
    zero gradient (plain gradient descent then stays put; a stateful optimizer such as Adam still
    moves by its momentum); with ``nonfinite="entry"`` only the non-finite gradient entries are
    zeroed and the loss is not checked. An iterate with a non-finite loss or gradient never becomes
    ``best``.

    Args:
        loss_fn: scalar, differentiable function of a pytree of parameters.
        params0: the start (pytree of arrays).
        optimizer: an optax gradient transformation (e.g. ``optax.adam(1e-2)``).
        steps: number of updates, >= 1.
        progress: True or a label: a tqdm bar on stderr ticks once per step (from inside the
            compiled loop; under :func:`multistart` once per step for all starts). Off by default.
        nonfinite: "step" or "entry", see above.

    Returns:
        :class:`OptResult`.

    Raises:
        ValueError: ``steps`` < 1 or ``nonfinite`` unknown.
    """
    if int(steps) < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    if nonfinite not in NONFINITE:
        raise ValueError(f"nonfinite must be one of {NONFINITE}, got {nonfinite!r}")
    value_and_grad = jax.value_and_grad(loss_fn)
    state0 = optimizer.init(params0)
    inf = jnp.asarray(jnp.inf, dtype=jnp.result_type(float))
    ticks = None
    if progress:
        ticks = _Ticks(int(steps), progress if isinstance(progress, str) else "optimize")

    def step(carry, k):
        params, state, best_p, best_l = carry
        loss, grads = value_and_grad(params)
        grads, finite = _finite_grads(loss, grads, nonfinite)
        updates, new_state = optimizer.update(grads, state, params)
        new_params = optax.apply_updates(params, updates)
        better = finite & (loss < best_l)
        best_p = jax.tree_util.tree_map(lambda b, p: jnp.where(better, p, b), best_p, params)
        best_l = jnp.where(better, loss, best_l)
        if ticks is not None:
            jax.debug.callback(ticks, k)
        return (new_params, new_state, best_p, best_l), loss

    (params, _, best_p, best_l), hist = jax.lax.scan(
        step,
        (params0, state0, params0, inf.astype(hist_dtype(params0))),
        jnp.arange(int(steps)),
    )
    final = loss_fn(params)
    better = jnp.isfinite(final) & (final < best_l)
    best_p = jax.tree_util.tree_map(lambda b, p: jnp.where(better, p, b), best_p, params)
    best_l = jnp.where(better, final, best_l)
    return OptResult(params, final, hist, best_p, best_l)


def hist_dtype(params):
    """The floating dtype of a parameter pytree (the dtype of the loss history)."""
    leaves = jax.tree_util.tree_leaves(params)
    return jnp.result_type(*leaves) if leaves else jnp.result_type(float)


def multistart(
    loss_fn,
    starts,
    optimizer: optax.GradientTransformation,
    steps: int = 200,
    *,
    progress: bool | str = False,
    nonfinite: str = "step",
) -> OptResult:
    """:func:`minimize` from every start of a batch (leading axis of every leaf of ``starts``).

    ``vmap`` of :func:`minimize`: one compiled loop updates every start at once, so the
    ``history`` field is (n_starts, steps). ``progress`` and ``nonfinite`` as in :func:`minimize`.
    """
    return jax.vmap(
        lambda p: minimize(loss_fn, p, optimizer, steps, progress=progress, nonfinite=nonfinite)
    )(starts)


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
