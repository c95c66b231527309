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

Constrained problems (min f(x) s.t. c(x) <= 0) go through :func:`augmented_lagrangian`, an outer
loop of multiplier updates around :func:`minimize`; it is a pure function of the start as well,
so ``vmap`` of it runs thousands of constrained starts at once.

References:
    DeepMind optax documentation, https://optax.readthedocs.io (optimizer API).
    J. Nocedal, S. J. Wright, Numerical Optimization, 2nd ed., Springer (2006), section 17.4
    (augmented Lagrangian, inequality constraints, eqs. 17.65 and 17.67).
"""

from __future__ import annotations

import sys
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jaxkin.numerics import concrete, real_array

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
    "ALResult",
    "augmented_lagrangian",
    "al_penalty",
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
    if isinstance(steps, bool) or not isinstance(steps, int | np.integer) or steps < 1:
        raise ValueError(f"steps must be an int >= 1, got {steps!r}")
    if nonfinite not in NONFINITE:
        raise ValueError(f"nonfinite must be one of {NONFINITE}, got {nonfinite!r}")
    if not callable(loss_fn):
        raise ValueError(f"loss_fn must be a callable, got {type(loss_fn).__name__}")
    if params0 is None or not jax.tree_util.tree_leaves(params0):
        raise ValueError(f"params0 must be a pytree of real arrays, got {params0!r}")
    params0 = jax.tree_util.tree_map(lambda x: real_array(x, "params0"), params0)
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

    Raises:
        ValueError: naming ``starts``: None, a leaf that is not a real array, or leaves without
        a common leading start axis of size >= 1; as :func:`minimize` for the others.
    """
    leaves = jax.tree_util.tree_leaves(starts)
    if starts is None or not leaves:
        raise ValueError(
            f"starts must be a pytree of real arrays with a start axis, got {starts!r}"
        )
    starts = jax.tree_util.tree_map(lambda x: real_array(x, "starts"), starts)
    n = {jnp.shape(x)[0] if jnp.ndim(x) else None for x in jax.tree_util.tree_leaves(starts)}
    if len(n) != 1 or None in n or 0 in n:
        raise ValueError(
            "starts must have one leading start axis of size >= 1 on every leaf, got leading "
            f"sizes {sorted(n, key=str)}"
        )
    return jax.vmap(
        lambda p: minimize(loss_fn, p, optimizer, steps, progress=progress, nonfinite=nonfinite)
    )(starts)


def best_of(result: OptResult):
    """(params, loss, index) of the best start of a :func:`multistart` result."""
    if not isinstance(result, OptResult) or jnp.ndim(result.best_loss) != 1:
        raise ValueError(
            f"result must be a multistart OptResult (best_loss of shape (n_starts,)), got "
            f"{type(result).__name__}"
        )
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
    x = real_array(x, "x")
    if x.size == 0:
        raise ValueError(f"x must have at least one entry, got shape {x.shape}")
    temperature = _positive("temperature", temperature)
    lse = jax.nn.logsumexp(-x / temperature, axis=axis)
    if normalization == "sum":
        return -temperature * lse
    n = x.size if axis is None else x.shape[axis]
    return -temperature * (lse - jnp.log(n))


def soft_max(x, temperature: float = 0.01, axis=None, normalization: str = "mean"):
    """Smooth maximum, -soft_min(-x): t log mean exp(x / t) ("mean") or t log sum exp(x / t)
    ("sum", an upper bound of the maximum); arguments as :func:`soft_min`."""
    return -soft_min(-real_array(x, "x"), temperature, axis, normalization)


def _positive(name, x):
    """``x`` a real scalar, > 0 where concrete (a traced value passes); else ValueError."""
    x = real_array(x, name, ())
    v = concrete(x, float)
    if v is not None and not (np.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be a positive finite number, got {float(v)!r}")
    return x


def _bounds(x, xname, **bounds):
    """The ``bounds`` (name=value) as real arrays that broadcast to ``x``'s shape, else ValueError
    naming the bound."""
    out = []
    for name, b in bounds.items():
        b = real_array(b, name)
        try:
            ok = jnp.broadcast_shapes(x.shape, b.shape) == x.shape
        except ValueError:
            ok = False
        if not ok:
            raise ValueError(f"{name} must broadcast to {xname}'s shape {x.shape}, got {b.shape}")
        out.append(b)
    return out


def hinge_penalty(x, bound, weight: float = 1.0, upper: bool = True):
    """weight * max(0, x - bound)^2 (upper) or weight * max(0, bound - x)^2 (lower)."""
    x = real_array(x, "x")
    (bound,) = _bounds(x, "x", bound=bound)
    weight = real_array(weight, "weight", ())
    d = (x - bound) if upper else (bound - x)
    return weight * jnp.sum(jnp.square(jnp.maximum(d, 0.0)))


def box(u, lo, hi):
    """Map an unconstrained u to (lo, hi) by a sigmoid (design variables with bounds)."""
    u = real_array(u, "u")
    lo, hi = _bounds(u, "u", lo=lo, hi=hi)
    return lo + (hi - lo) * jax.nn.sigmoid(u)


def unbox(x, lo, hi, eps: float = 1e-9):
    """Inverse of :func:`box`."""
    x = real_array(x, "x")
    lo, hi = _bounds(x, "x", lo=lo, hi=hi)
    t = jnp.clip((x - lo) / (hi - lo), eps, 1 - eps)
    return jnp.log(t) - jnp.log1p(-t)


class ALResult(NamedTuple):
    """Result of :func:`augmented_lagrangian` (a leading start axis on every field under vmap).

    Attributes:
        params: the final iterate.
        objective: f(params).
        constraints: (m,) c(params); feasible where every entry is <= 0.
        multipliers: (m,) the final multiplier estimates lambda >= 0.
        mu: () the final penalty parameter.
        max_violation: () max(0, max_i c_i(params)).
        stationarity: () |grad_x (f + lambda . c)| at params and the final multipliers (2-norm
            over every leaf; the projected-gradient residual with ``project``).
        history: (outer, 3) per outer iteration: f, max violation, stationarity (after the inner
            minimisation of that iteration, at its updated multipliers).
        converged: () bool: max_violation <= tol, stationarity <= gtol, the complementarity
            |lambda_i c_i| <= tol for every i and |f_k - f_(k-1)| <= tol max(1, |f_k|) over the
            last outer iteration.
    """

    params: object
    objective: jax.Array
    constraints: jax.Array
    multipliers: jax.Array
    mu: jax.Array
    max_violation: jax.Array
    stationarity: jax.Array
    history: jax.Array
    converged: jax.Array


def al_penalty(c, lam, mu):
    """Augmented-Lagrangian term of inequality constraints c <= 0 (Nocedal-Wright 17.65, PHR).

    psi = sum_i (max(0, lam_i + mu c_i)^2 - lam_i^2) / (2 mu): smooth (C^1) in c, equal to
    lam . c + mu/2 |c|^2 where every lam_i + mu c_i > 0 and to -lam_i^2 / (2 mu) where a
    constraint is inactive.

    Args:
        c: (m,) constraint values (feasible where <= 0).
        lam: (m,) multipliers >= 0.
        mu: () penalty parameter > 0.
    """
    c = real_array(c, "c")
    if c.ndim != 1:
        raise ValueError(f"c must be a (m,) vector of constraint values, got shape {c.shape}")
    lam = real_array(lam, "lam")
    if lam.shape != c.shape:
        raise ValueError(f"lam must have the shape of c {c.shape}, got {lam.shape}")
    mu = _positive("mu", mu)
    return jnp.sum(jnp.square(jnp.maximum(lam + mu * c, 0.0)) - jnp.square(lam)) / (2.0 * mu)


def _tree_norm(tree):
    return jnp.sqrt(sum(jnp.sum(jnp.square(g)) for g in jax.tree_util.tree_leaves(tree)))


def _residual(x, g, project):
    """g, or the projected-gradient step x - project(x - g) (zero at a KKT point on the set)."""
    if project is None:
        return g
    sub = lambda a, b: a - b  # noqa: E731
    return jax.tree_util.tree_map(sub, x, project(jax.tree_util.tree_map(sub, x, g)))


def augmented_lagrangian(
    fun,
    params0,
    optimizer: optax.GradientTransformation,
    *,
    outer: int = 8,
    inner: int = 50,
    mu0: float = 10.0,
    mu_growth: float = 4.0,
    mu_max: float = 1e6,
    lam0=None,
    tol: float = 1e-3,
    gtol: float = 1e-2,
    nonfinite: str = "entry",
    project=None,
    warm_start: bool = False,
) -> ALResult:
    """Minimise f(x) subject to c(x) <= 0 by the augmented Lagrangian, ``fun(x) = (f, c)``.

    Outer iteration k (lax.scan, ``outer`` times) minimises L_A(x) = f(x) + psi(c(x), lam_k, mu_k)
    (:func:`al_penalty`) with ``inner`` steps of ``optimizer`` from the last iterate (a fresh
    optimizer state each time, so a learning-rate schedule restarts; with ``warm_start`` the state
    carries over and one schedule spans all outer x inner steps), then updates the
    multipliers lam_(k+1) = max(0, lam_k + mu_k c(x_k)) (Nocedal-Wright 17.67 for inequalities)
    and multiplies mu by ``mu_growth`` (up to ``mu_max``) when the largest violation is above
    ``tol`` and did not fall below a quarter of the previous one. Each outer iteration costs inner + 1 evaluations of
    ``fun`` with its VJP (one lax.scan; ``fun`` is traced once). The whole loop is a pure function of ``params0``: ``jax.vmap`` of
    it runs many starts at once.

    Args:
        fun: differentiable ``fun(params) -> (f (), c (m,))``: the objective (minimised) and the
            constraints, feasible where every entry of c is <= 0; scale c to order 1 (``tol``
            applies to it directly).
        params0: the start (pytree of arrays).
        optimizer: optax gradient transformation of the inner loops.
        outer: number of multiplier updates, >= 1.
        inner: optimizer steps per outer iteration, >= 1.
        mu0, mu_growth, mu_max: the penalty parameter, its growth factor (>= 1) and cap.
        lam0: (m,) initial multipliers (default 0).
        tol: feasibility, complementarity and objective-change tolerance of ``converged``.
        gtol: stationarity tolerance of ``converged`` (units of grad f).
        nonfinite: as in :func:`minimize` (default "entry").
        project: optional projection onto a closed convex set X (e.g. a box,
            ``lambda x: jnp.clip(x, lo, hi)``), applied after every optimizer update (projected
            steps: the problem becomes min f s.t. c <= 0, x in X). The stationarity is then the
            projected-gradient residual |x - project(x - grad_x(f + lambda . c))|, zero exactly at
            a KKT point of the problem with X (Nocedal-Wright section 16.7 for a box); without
            ``project`` it is |grad_x(f + lambda . c)|.
        warm_start: keep the optimizer state (moments, step count of a schedule) across the
            multiplier updates instead of restarting it (default False).

    Returns:
        :class:`ALResult`.

    Raises:
        ValueError: naming the argument: outer or inner not an int >= 1, mu0 or mu_max not a
        positive scalar, mu_growth not a scalar >= 1, tol or gtol not a scalar >= 0 (the values
        are checked where concrete), params0 None or not a pytree of real arrays, a fun that
        fails on params0 or does not return (f (), c (m,)), lam0 not (m,).

    References:
        Nocedal and Wright (2006), section 17.4 and framework 17.3.
    """
    for name, n in (("outer", outer), ("inner", inner)):
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise ValueError(f"{name} must be an int >= 1, got {n!r}")
    mu0, mu_max = _positive("mu0", mu0), _positive("mu_max", mu_max)
    mu_growth, tol, gtol = (
        real_array(v, k, ()) for k, v in (("mu_growth", mu_growth), ("tol", tol), ("gtol", gtol))
    )
    for name, v, lo in (("mu_growth", mu_growth, 1.0), ("tol", tol, 0.0), ("gtol", gtol, 0.0)):
        vc = concrete(v, float)
        if vc is not None and not vc >= lo:  # NaN fails too
            raise ValueError(f"{name} must be >= {lo:g}, got {float(vc)!r}")
    if params0 is None or not jax.tree_util.tree_leaves(params0):
        raise ValueError(f"params0 must be a pytree of real arrays, got {params0!r}")
    params0 = jax.tree_util.tree_map(lambda x: real_array(x, "params0"), params0)
    shape_of = jax.tree_util.tree_map(lambda x: tuple(x.shape), params0)
    try:
        shapes = jax.eval_shape(fun, params0)  # trace time, no evaluation
    except (TypeError, IndexError, ValueError) as e:
        raise ValueError(
            f"fun(params0) fails for params0 of shape {shape_of} (check params0): "
            f"{type(e).__name__}: {str(e)[:300]}"
        ) from e
    if (
        not isinstance(shapes, tuple | list)
        or len(shapes) != 2
        or len(getattr(shapes[1], "shape", ())) != 1
    ):
        raise ValueError(
            "fun must return (f (), c (m,)) with a 1-D constraint array c, got "
            f"{jax.tree_util.tree_map(lambda x: x.shape, shapes)} for params0 of shape {shape_of}"
        )
    dt = hist_dtype(params0)
    m = shapes[1].shape[0]
    if lam0 is None:
        lam = jnp.zeros((m,), dt)
    else:
        lam = real_array(lam0, "lam0").astype(dt)
        if lam.shape != (m,):
            raise ValueError(f"lam0 must have shape ({m},) (one per constraint), got {lam.shape}")
    mu = mu0.astype(dt)
    mu_growth, mu_max, tol, gtol = (v.astype(dt) for v in (mu_growth, mu_max, tol, gtol))

    if nonfinite not in NONFINITE:
        raise ValueError(f"nonfinite must be one of {NONFINITE}, got {nonfinite!r}")
    state0 = optimizer.init(params0)
    period = int(inner) + 1

    # One flat scan of outer x (inner + 1) steps and one VJP of fun per step (fun is traced
    # once): the gradient of L_A is the VJP with cotangent (1, w), w = max(0, lam + mu c)
    # (d psi / d c = w); steps 0..inner-1 of a period apply the optimizer, step ``inner`` only
    # updates the multipliers to lam <- w, where the same VJP is the gradient of the Lagrangian
    # f + lam . c at the new multipliers (the stationarity measure).
    def step(carry, k):
        x, state, lam_, mu_, v_prev = carry
        (f, c), vjp = jax.vjp(fun, x)
        w = jnp.maximum(lam_ + mu_ * c, 0.0)
        (g,) = vjp((jnp.ones_like(f), w.astype(c.dtype)))
        is_update = (k % period) == inner
        g_opt, _ = _finite_grads(f + al_penalty(c, lam_, mu_), g, nonfinite)
        upd, new_state = optimizer.update(g_opt, state, x)
        moved = optax.apply_updates(x, upd)
        if project is not None:
            moved = project(moved)
        x_new = jax.tree_util.tree_map(lambda a, b: jnp.where(is_update, a, b), x, moved)
        new_state = jax.tree_util.tree_map(
            lambda a, b: jnp.where(is_update, a, b), state if warm_start else state0, new_state
        )
        v = jnp.maximum(jnp.max(c), 0.0)
        grow = jnp.minimum(mu_ * mu_growth, mu_max)
        mu_new = jnp.where(is_update & (v > tol) & (v > 0.25 * v_prev), grow, mu_)
        lam_new = jnp.where(is_update & jnp.isfinite(w), w, lam_)
        v_new = jnp.where(is_update, v, v_prev)
        row = jnp.stack([f, v, _tree_norm(_residual(x, g, project))])
        return (x_new, new_state, lam_new, mu_new, v_new), (row, c)

    inf = jnp.asarray(jnp.inf, dt)
    (x, _, lam, mu, v), (rows, cs) = jax.lax.scan(
        step, (params0, state0, lam, mu, inf), jnp.arange(int(outer) * period)
    )
    hist = rows[inner::period]  # (outer, 3) at the multiplier updates
    c = cs[-1]  # the last step is an update step: x did not move after it
    f, stat = hist[-1, 0], hist[-1, 2]
    df = jnp.abs(f - hist[-2, 0]) if int(outer) > 1 else jnp.asarray(jnp.inf, dt)
    converged = (
        (v <= tol)
        & (stat <= gtol)
        & jnp.all(jnp.abs(lam * c) <= tol)
        & (df <= tol * jnp.maximum(1.0, jnp.abs(f)))
    )
    return ALResult(x, f, c, lam, mu, v, stat, hist, converged)
