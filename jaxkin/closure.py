"""Closed kinematic chains: a spanning tree plus a loop-closure residual.

A closed chain is described by its spanning-tree coordinates phi (n,), split into independent
coordinates q (the chart, n_q of them) and dependent coordinates x (n_x), and by a closure
residual ``residual(q, x, params) -> (n_x,)`` that vanishes on the mechanism (one equation per
dependent coordinate: cut-joint position, angle or length constraints). The dependent
coordinates come from a closed form when one is given, else from a FIXED number of Newton steps
(damped least squares, so a singular constraint Jacobian gives a finite step). :func:`newton` is
the library's one Newton solver over any residual (step cap, backtracking, a retraction for
unknowns on a manifold such as SO(3), a convergence flag); the mechanisms use it too. Derivatives
of the solution never go through the iterations: :func:`newton` is a ``jax.custom_jvp`` whose
tangent is the implicit-function relation

    Phi_x dx = -(Phi_q dq + Phi_p dp),

so ``jax.jacfwd``, ``jax.jacrev``, ``jax.hessian`` and ``jax.grad`` with respect to q and to the
parameters all work, to any order (the tangent rule is itself differentiable).

Value problems are returned, not raised: the solution carries ``converged`` and the residual
norm. Shape problems raise ``ValueError`` naming the argument at trace time.

References:
    R. A. Freeman, D. Tesar, Dynamic modeling of serial and parallel mechanisms/robotic systems,
    Part I (1988) (dependent joints of closed loops and their influence coefficients).
    H. J. Kang, B.-J. Yi, W. Cho, R. A. Freeman, Constraint-embedding approaches for general
    closed-chain system dynamics in terms of a minimum coordinate set (1990).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.numerics import det_small, real_array, solve_small

__all__ = ["ClosedChain", "ClosureSolution", "solve", "newton", "newton_solve", "tree_coordinates"]


@dataclasses.dataclass(frozen=True)
class ClosedChain:
    """A closed chain: closure residual and the split of the tree coordinates.

    Static (hashable) description; numbers that should be differentiable or batched go into the
    ``params`` pytree passed to :func:`solve`.

    Args:
        residual: ``residual(q, x, params) -> (n_x,)``, the loop-closure equations Phi(q, x) = 0.
        n_q: number of independent coordinates (the chart).
        n_x: number of dependent coordinates (= number of closure equations).
        independent: indices of q inside the tree vector phi (length n_q); the remaining indices,
            in increasing order, hold x. Default: q first, then x.
        closed_form: optional ``closed_form(q, params) -> x`` (a branch of the closed-form
            solution); when given it replaces the Newton iterations and is differentiated
            directly.
        n_steps: number of Newton steps (fixed; no data-dependent loop).
        damping: relative Levenberg-Marquardt damping of the Newton steps (dimensionless).
        tol: residual 2-norm below which ``converged`` is True (units of the residual); None =
            1e4 machine epsilons of the dtype.
    """

    residual: Callable
    n_q: int
    n_x: int
    independent: tuple | None = None
    closed_form: Callable | None = None
    n_steps: int = 12
    damping: float = 1e-12
    tol: float | None = None

    def __post_init__(self):
        if not callable(self.residual):
            raise ValueError("residual must be callable residual(q, x, params) -> (n_x,)")
        if int(self.n_q) < 1 or int(self.n_x) < 1:
            raise ValueError(f"n_q and n_x must be >= 1, got n_q={self.n_q}, n_x={self.n_x}")
        if int(self.n_steps) < 0:
            raise ValueError(f"n_steps must be >= 0, got {self.n_steps}")
        if self.independent is not None:
            ind = tuple(int(i) for i in self.independent)
            n = self.n_q + self.n_x
            if (
                len(ind) != self.n_q
                or len(set(ind)) != self.n_q
                or not all(0 <= i < n for i in ind)
            ):
                raise ValueError(
                    f"independent must be {self.n_q} distinct indices in [0, {n}), got {self.independent}"
                )
            object.__setattr__(self, "independent", ind)

    @property
    def n(self) -> int:
        """Number of tree coordinates."""
        return self.n_q + self.n_x

    @property
    def dependent(self) -> tuple:
        ind = self.independent if self.independent is not None else tuple(range(self.n_q))
        return tuple(i for i in range(self.n) if i not in ind)


class ClosureSolution(NamedTuple):
    """Result of :func:`solve` and :func:`newton`.

    Attributes:
        x: (n_x,) dependent coordinates (for :func:`newton` with a ``retract``: a pytree shaped
            like the start point, e.g. a (3, 3) rotation).
        converged: bool scalar, residual norm <= tol and x finite.
        residual: scalar, norm of Phi(q, x) at the returned x (the 2-norm, or the max-norm where
            :func:`newton` was called with ``ord=inf``; units of the residual).
        steps: int scalar, number of Newton steps that changed x (0 for a closed form).
    """

    x: jax.Array
    converged: jax.Array
    residual: jax.Array
    steps: jax.Array


def _check_vec(name, v, n):
    v = real_array(v, name)
    if v.shape != (n,):
        raise ValueError(
            f"{name} must have shape ({n},) (no batch axis: use jax.vmap), got {v.shape}"
        )
    if not jnp.issubdtype(v.dtype, jnp.floating):
        v = v.astype(jnp.zeros(()).dtype)
    return v


def _check_params(params, name="params"):
    """``params`` is None or a pytree whose leaves are real numeric arrays, else ValueError naming
    ``name`` (the solvers differentiate through params: a string or complex leaf has no real
    tangent). Only dtypes are checked (tracers pass); the leaves are returned unchanged."""
    for leaf in jax.tree_util.tree_leaves(params):
        try:
            real_array(leaf, name)
        except ValueError as e:
            raise ValueError(
                f"{name} must be None or a pytree of real numeric arrays, got a leaf "
                f"{type(leaf).__name__} ({e})"
            ) from None
    return params


def _shapes(tree):
    """The leaf shapes of a pytree, for messages: one leaf's shape, else a list (not rebuilt
    with tree_map: a pytree class may validate its fields on construction)."""
    leaves = jax.tree_util.tree_leaves(tree)
    shapes = [tuple(jnp.shape(v)) for v in leaves]
    return shapes[0] if len(shapes) == 1 and leaves[0] is tree else shapes


def _residual_shape(residual, q, x, params, n, x_name="x", what="one equation per unknown"):
    """The shape of ``residual(q, x, params)`` at trace time (no evaluation), which must be
    ``(n,)`` (``n=None``: any 1-D shape). A call that fails (an index or shape error inside the
    residual: a q, x or params it was not written for) or returns another shape raises ValueError
    naming the call's arguments and their shapes."""
    args = f"q {_shapes(q)}, {x_name} {_shapes(x)}, params {_shapes(params)}"
    try:
        r = jax.eval_shape(residual, q, x, params)
    except (TypeError, IndexError, ValueError) as e:
        raise ValueError(
            f"residual(q, {x_name}, params) fails for {args} (check the shapes of q, {x_name} and "
            f"params): {type(e).__name__}: {str(e)[:300]}"
        ) from e
    shape = getattr(r, "shape", None)
    if shape is None or len(shape) != 1 or (n is not None and shape[0] != n):
        want = "(m,)" if n is None else f"({n},)"
        raise ValueError(
            f"residual must return shape {want} ({what}), got {_shapes(r)} from "
            f"residual(q, {x_name}, params) with {args}"
        )
    return shape


def _residual_checked(chain, q, x, params):
    _residual_shape(
        chain.residual, q, x, params, chain.n_x, what="one equation per dependent coordinate"
    )
    return jnp.asarray(chain.residual(q, x, params))


@dataclasses.dataclass(frozen=True)
class _Newton:
    """Static settings of :func:`newton` (hashable: the non-differentiable part of the solve)."""

    residual: Callable
    retract: Callable | None
    jacobian: Callable | None
    n_steps: int
    damping: float
    max_step: float | None
    line_search: int
    stop_at_tol: bool
    tol: float | None
    ord: float

    def move(self, x, dx):
        return x + dx if self.retract is None else self.retract(x, dx)

    def chart_jacobian(self, q, x, params, m, dtype):
        """A = d Phi(q, retract(x, d)) / d d at d = 0, (m, m) (= Phi_x without a retract)."""
        if self.jacobian is not None:
            return jnp.asarray(self.jacobian(q, x, params))
        if self.retract is None:
            return jax.jacfwd(self.residual, argnums=1)(q, x, params)
        d0 = jnp.zeros(m, dtype)
        return jax.jacfwd(lambda d: self.residual(q, self.retract(x, d), params))(d0)

    def norm(self, r):
        r = jax.lax.stop_gradient(r)
        if self.ord == 2:
            return jnp.sqrt(jnp.sum(r * r))
        return jnp.max(jnp.abs(r))

    def tol_for(self, dtype):
        return self.tol if self.tol is not None else 1e4 * jnp.finfo(dtype).eps


def _dtype_of(x):
    return jnp.result_type(*jax.tree_util.tree_leaves(x))


def _iterate(cfg: _Newton, q, x0, params):
    """The fixed-length Newton loop of :func:`newton`: (x, number of accepted steps)."""
    dtype = _dtype_of(x0)
    m = jax.eval_shape(cfg.residual, q, x0, params).shape[0]
    eye = jnp.eye(m, dtype=dtype)
    tiny = jnp.finfo(dtype).tiny ** 0.5
    tol = cfg.tol_for(dtype)
    if cfg.line_search:
        lams = jnp.asarray(0.5 ** np.arange(cfg.line_search), dtype)  # 1, 1/2, 1/4, ...

    def step(_, carry):
        x, k = carry
        r = cfg.residual(q, x, params)
        rn = cfg.norm(r)
        # damped least squares: (A^T A + mu I) dx = -A^T r, mu = damping trace(A^T A) + floor
        A = cfg.chart_jacobian(q, x, params, m, dtype)
        AtA = A.T @ A
        mu = cfg.damping * jnp.trace(AtA) + tiny
        dx = solve_small(AtA + mu * eye, -(A.T @ r))
        ok = jnp.all(jnp.isfinite(dx))
        dx = jnp.where(ok, dx, 0.0)
        if cfg.max_step is not None:
            # step-size cap: |dx|_2 <= max_step
            nd = jnp.sqrt(jnp.sum(dx * dx))
            dx = dx * jnp.minimum(1.0, cfg.max_step / jnp.maximum(nd, jnp.finfo(dtype).eps))
        if cfg.line_search:
            # backtracking: the longest of 1, 1/2, ... that lowers the residual norm
            cands = jax.vmap(lambda lam: cfg.move(x, lam * dx))(lams)
            norms = jax.vmap(lambda c: cfg.norm(cfg.residual(q, c, params)))(cands)
            better = norms < rn
            ok = ok & jnp.any(better)
            x_new = jax.tree_util.tree_map(lambda c: c[jnp.argmax(better)], cands)
        else:
            x_new = cfg.move(x, dx)
        if cfg.stop_at_tol:
            ok = ok & ~(rn <= tol)
        x = jax.tree_util.tree_map(lambda a, b: jnp.where(ok, a, b), x_new, x)
        return x, k + ok.astype(k.dtype)

    return jax.lax.fori_loop(0, int(cfg.n_steps), step, (x0, jnp.asarray(0)))


def newton_solve(residual, q, x0, params, n_steps: int, damping: float = 1e-12):
    """A fixed number of damped Newton steps on ``residual(q, x, params) = 0`` for x.

    The iterations of :func:`newton` without its derivative rule (see there).

    Returns:
        x (n_x,) after the steps (no derivative rule of its own: use :func:`newton`).
    """
    if not callable(residual):
        raise ValueError("residual must be callable residual(q, x, params) -> (m,)")
    if isinstance(n_steps, bool) or not isinstance(n_steps, int | np.integer) or n_steps < 0:
        raise ValueError(f"n_steps must be an int >= 0, got {n_steps!r}")
    q, x0 = real_array(q, "q"), real_array(x0, "x0")
    if x0.ndim != 1 or x0.shape[0] == 0:
        raise ValueError(f"x0 must have shape (n_x,), got {x0.shape}")
    _check_params(params)
    _residual_shape(residual, q, x0, params, x0.shape[0], "x0")  # trace time, no evaluation
    cfg = _Newton(residual, None, None, int(n_steps), float(damping), None, 0, False, None, 2)
    return _iterate(cfg, q, x0, params)[0]


@partial(jax.custom_jvp, nondiff_argnums=(0,))
def _newton_x(cfg, q, params, x0):
    return _iterate(cfg, q, jax.lax.stop_gradient(x0), params)


@_newton_x.defjvp
def _newton_x_jvp(cfg, primals, tangents):
    # implicit-function theorem in the chart of the retraction: A delta = -(Phi_q dq + Phi_p dp),
    # dx = d retract(x, delta); the start point has no influence
    q, params, x0 = primals
    dq, dparams, _ = tangents
    x, k = _newton_x(cfg, q, params, x0)
    _, rhs = jax.jvp(lambda qq, pp: cfg.residual(qq, x, pp), (q, params), (dq, dparams))
    dtype = _dtype_of(x)
    m = rhs.shape[0]
    A = cfg.chart_jacobian(q, x, params, m, dtype)
    # an exactly singular or non-finite A gives a zero tangent (finite in both modes)
    As = jax.lax.stop_gradient(A)
    ok = jnp.all(jnp.isfinite(As)) & (jnp.abs(det_small(As)) > jnp.finfo(dtype).tiny ** 0.5)
    delta = -solve_small(jnp.where(ok, A, jnp.eye(m, dtype=dtype)), rhs)
    delta = jnp.where(ok, delta, 0.0)
    if cfg.retract is None:
        dx = delta
    else:
        _, dx = jax.jvp(lambda d: cfg.retract(x, d), (jnp.zeros(m, dtype),), (delta,))
    return (x, k), (dx, np.zeros((), jax.dtypes.float0))


def newton(
    residual,
    q,
    x0,
    params=None,
    *,
    n_steps: int = 12,
    damping: float = 1e-12,
    max_step: float | None = None,
    line_search: int = 0,
    stop_at_tol: bool = False,
    retract: Callable | None = None,
    jacobian: Callable | None = None,
    tol: float | None = None,
    ord: float = 2,
) -> ClosureSolution:
    """Solve ``residual(q, x, params) = 0`` for x by a fixed number of Newton steps.

    Each step linearises the residual in the chart of ``retract`` (A = d Phi(q, retract(x, d)) /
    d d at d = 0; A = Phi_x without a retract) and solves the damped least-squares system

        (A^T A + mu I) d = -A^T r,    mu = damping * trace(A^T A) + sqrt(tiny),

    so a singular A gives a finite step (a non-finite step is rejected); the step is then capped to
    |d|_2 <= max_step, shortened by backtracking (the first of 1, 1/2, ..., 2^(1 - line_search)
    that lowers the residual norm; none: x stays) and applied, x <- retract(x, d). The loop has a
    static length (``lax.fori_loop``); with ``stop_at_tol`` the steps after convergence leave x
    unchanged, so it returns what an early-exit loop would.

    Derivatives never go through the iterations: the result is a ``jax.custom_jvp`` whose tangent
    is the implicit-function relation A delta = -(Phi_q dq + Phi_p dp), dx = d retract(x, delta)
    (zero where A is exactly singular or not finite), itself differentiable, so ``jax.jacfwd``,
    ``jax.jacrev``, ``jax.hessian`` and ``jax.grad`` with respect to q and params work to any
    order. No derivative flows into x0.

    Args:
        residual: ``residual(q, x, params) -> (m,)``, m equations (one per unknown, in the chart).
            A module-level function or other hashable callable that closes over no traced value:
            everything differentiable goes through q and params.
        q: pytree of independent inputs (differentiable), e.g. (n_q,) coordinates.
        x0: start point (selects the branch): (m,) without a retract, else any pytree retract
            accepts.
        params: pytree of numeric parameters (differentiable), or None.
        n_steps: number of Newton steps (static, >= 0).
        damping: relative Levenberg-Marquardt damping (dimensionless, >= 0).
        max_step: cap on the 2-norm of a step (units of the chart), or None.
        line_search: number of backtracking step lengths tried (0: full steps).
        stop_at_tol: freeze x once the residual norm is <= tol.
        retract: ``retract(x, d) -> x`` applying a step d (m,) on a manifold (e.g. x = R in SO(3),
            ``Exp(d) R``); None: x + d.
        jacobian: optional ``jacobian(q, x, params) -> (m, m)``, the closed form of A (same
            argument rules as ``residual``; differentiable, since the tangent rule uses it);
            None: A by ``jax.jacfwd``.
        tol: residual norm below which the solution counts as converged (units of the residual);
            None = 1e4 machine epsilons of the dtype.
        ord: norm of the residual, 2 or ``inf`` (max |r_i|), for ``residual``, ``tol`` and the
            line search.

    Returns:
        :class:`ClosureSolution` (x, converged, residual, steps).

    Raises:
        ValueError: bad settings, or a residual that is not one equation per chart coordinate.

    References:
        J. Nocedal, S. J. Wright, Numerical Optimization, 2nd ed. (2006), ch. 3 (backtracking) and
        10.3 (Levenberg-Marquardt); P.-A. Absil, R. Mahony, R. Sepulchre, Optimization Algorithms
        on Matrix Manifolds (2008), ch. 4 and 6 (retractions, Newton on manifolds).
    """
    if not callable(residual):
        raise ValueError("residual must be callable residual(q, x, params) -> (m,)")
    if retract is not None and not callable(retract):
        raise ValueError("retract must be callable retract(x, d) -> x, or None")
    if jacobian is not None and not callable(jacobian):
        raise ValueError("jacobian must be callable jacobian(q, x, params) -> (m, m), or None")
    if not isinstance(n_steps, int | np.integer) or int(n_steps) < 0:
        raise ValueError(f"n_steps must be an int >= 0, got {n_steps!r}")
    if not float(damping) >= 0.0:
        raise ValueError(f"damping must be >= 0, got {damping!r}")
    if max_step is not None and not float(max_step) > 0.0:
        raise ValueError(f"max_step must be > 0 or None, got {max_step!r}")
    if not isinstance(line_search, int | np.integer) or int(line_search) < 0:
        raise ValueError(f"line_search must be an int >= 0, got {line_search!r}")
    if ord not in (2, jnp.inf):
        raise ValueError(f"ord must be 2 or inf, got {ord!r}")
    q = real_array(q, "q")
    if retract is None:
        x0 = real_array(x0, "x0")
        if x0.ndim != 1 or x0.shape[0] == 0:
            raise ValueError(f"x0 must have shape (n_x,) without a retract, got {x0.shape}")
        if not jnp.issubdtype(x0.dtype, jnp.floating):
            x0 = x0.astype(jnp.zeros(()).dtype)
    _check_params(params)
    # trace-time shape check, no evaluation: (n_x,) without a retract, any (m,) with one
    _residual_shape(residual, q, x0, params, x0.shape[0] if retract is None else None, "x0")
    cfg = _Newton(
        residual,
        retract,
        jacobian,
        int(n_steps),
        float(damping),
        None if max_step is None else float(max_step),
        int(line_search),
        bool(stop_at_tol),
        None if tol is None else float(tol),
        2 if ord == 2 else jnp.inf,
    )
    x, k = _newton_x(cfg, q, params, x0)
    rn = cfg.norm(residual(q, x, params))
    tol = cfg.tol_for(_dtype_of(x))
    finite = jnp.all(jnp.stack([jnp.all(jnp.isfinite(v)) for v in jax.tree_util.tree_leaves(x)]))
    converged = jnp.isfinite(rn) & (rn <= tol) & finite
    return ClosureSolution(x=x, converged=converged, residual=rn, steps=k)


def solve(chain: ClosedChain, q, params=None, guess=None) -> ClosureSolution:
    """Dependent coordinates of a closed chain at the independent coordinates q.

    Args:
        chain: the :class:`ClosedChain`.
        q: (n_q,) independent coordinates.
        params: pytree of numeric parameters passed to the residual (differentiable), or None.
        guess: (n_x,) starting point of the Newton steps (selects the assembly branch); zeros if
            None. Ignored when the chain has a closed form. No derivative flows into it.
    Returns:
        :class:`ClosureSolution` (x, converged, residual, steps). Derivatives of x with respect to
        q and params follow the implicit-function relation (:func:`newton`) or the closed form,
        never the iterations.
    Raises:
        ValueError: q or guess of the wrong shape, or a residual of the wrong shape.
    """
    if not isinstance(chain, ClosedChain):
        raise ValueError(f"chain must be a jaxkin.closure.ClosedChain, got {type(chain).__name__}")
    q = _check_vec("q", q, chain.n_q)
    _check_params(params)
    if guess is None:
        guess = jnp.zeros(chain.n_x, q.dtype)
    guess = _check_vec("guess", guess, chain.n_x).astype(q.dtype)
    if chain.closed_form is None:
        _residual_shape(  # trace-time shape check, no evaluation
            chain.residual,
            q,
            guess,
            params,
            chain.n_x,
            "guess",
            "one equation per dependent coordinate",
        )
        return newton(
            chain.residual,
            q,
            guess,
            params,
            n_steps=chain.n_steps,
            damping=chain.damping,
            tol=chain.tol,
        )
    x = _check_vec("closed_form(q, params)", chain.closed_form(q, params), chain.n_x)
    r = _residual_checked(chain, q, x, params)
    rn = jnp.sqrt(jnp.sum(jax.lax.stop_gradient(r) ** 2))
    tol = chain.tol if chain.tol is not None else 1e4 * jnp.finfo(q.dtype).eps
    converged = jnp.isfinite(rn) & (rn <= tol) & jnp.all(jnp.isfinite(x))
    return ClosureSolution(x=x, converged=converged, residual=rn, steps=jnp.asarray(0))


def tree_coordinates(chain: ClosedChain, q, x):
    """Assemble the spanning-tree coordinate vector phi (n,) from q (n_q,) and x (n_x,)."""
    if not isinstance(chain, ClosedChain):
        raise ValueError(f"chain must be a jaxkin.closure.ClosedChain, got {type(chain).__name__}")
    q = _check_vec("q", q, chain.n_q)
    x = _check_vec("x", x, chain.n_x)
    ind = chain.independent if chain.independent is not None else tuple(range(chain.n_q))
    phi = jnp.zeros(chain.n, jnp.result_type(q, x))
    phi = phi.at[jnp.asarray(ind)].set(q)
    return phi.at[jnp.asarray(chain.dependent)].set(x)
