"""Closed kinematic chains: a spanning tree plus a loop-closure residual.

A closed chain is described by its spanning-tree coordinates phi (n,), split into independent
coordinates q (the chart, n_q of them) and dependent coordinates x (n_x), and by a closure
residual ``residual(q, x, params) -> (n_x,)`` that vanishes on the mechanism (one equation per
dependent coordinate: cut-joint position, angle or length constraints). The dependent
coordinates come from a closed form when one is given, else from a FIXED number of Newton steps
(damped least squares, so a singular constraint Jacobian gives a finite step). Derivatives of the
solution never go through the iterations: :func:`solve` is a ``jax.custom_jvp`` whose tangent is
the implicit-function relation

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

__all__ = ["ClosedChain", "ClosureSolution", "solve", "tree_coordinates", "newton_solve"]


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
    """Result of :func:`solve`.

    Attributes:
        x: (n_x,) dependent coordinates.
        converged: bool scalar, residual norm <= tol and finite.
        residual: scalar, 2-norm of Phi(q, x) at the returned x.
    """

    x: jax.Array
    converged: jax.Array
    residual: jax.Array


def _check_vec(name, v, n):
    v = jnp.asarray(v)
    if v.shape != (n,):
        raise ValueError(
            f"{name} must have shape ({n},) (no batch axis: use jax.vmap), got {v.shape}"
        )
    if not jnp.issubdtype(v.dtype, jnp.floating):
        v = v.astype(jnp.zeros(()).dtype)
    return v


def _residual_checked(chain, q, x, params):
    r = jnp.asarray(chain.residual(q, x, params))
    if r.shape != (chain.n_x,):
        raise ValueError(
            f"residual must return shape ({chain.n_x},) (one equation per dependent coordinate), "
            f"got {r.shape}"
        )
    return r


def newton_solve(residual, q, x0, params, n_steps: int, damping: float = 1e-12):
    """A fixed number of damped Newton steps on ``residual(q, x, params) = 0`` for x.

    Each step solves (A^T A + mu I) dx = -A^T r with A = dPhi/dx and mu = damping * trace(A^T A)
    (+ a tiny absolute floor), so a singular A gives a finite (least-squares) step; a non-finite
    step is rejected. A ``lax.fori_loop`` of static length (never differentiated: see :func:`solve`).

    Returns:
        x (n_x,) after the steps (no derivative rule of its own: use :func:`solve`).
    """
    eye = jnp.eye(x0.shape[0], dtype=x0.dtype)
    tiny = jnp.finfo(x0.dtype).tiny ** 0.5

    def step(_, x):
        r = residual(q, x, params)
        A = jax.jacfwd(residual, argnums=1)(q, x, params)
        AtA = A.T @ A
        mu = damping * jnp.trace(AtA) + tiny
        dx = jnp.linalg.solve(AtA + mu * eye, -(A.T @ r))
        ok = jnp.all(jnp.isfinite(dx))
        return jnp.where(ok, x + jnp.where(ok, dx, 0.0), x)

    return jax.lax.fori_loop(0, int(n_steps), step, x0)


@partial(jax.custom_jvp, nondiff_argnums=(0,))
def _solve_newton(chain, q, params, x0):
    return newton_solve(
        chain.residual, q, jax.lax.stop_gradient(x0), params, chain.n_steps, chain.damping
    )


@_solve_newton.defjvp
def _solve_newton_jvp(chain, primals, tangents):
    # implicit-function theorem: Phi_x dx = -(Phi_q dq + Phi_p dp); the guess has no influence
    q, params, x0 = primals
    dq, dparams, _ = tangents
    x = _solve_newton(chain, q, params, x0)
    _, rhs = jax.jvp(lambda qq, pp: chain.residual(qq, x, pp), (q, params), (dq, dparams))
    Phi_x = jax.jacfwd(chain.residual, argnums=1)(q, x, params)
    dx = -jnp.linalg.solve(Phi_x, rhs)
    return x, dx


def solve(chain: ClosedChain, q, params=None, guess=None) -> ClosureSolution:
    """Dependent coordinates of a closed chain at the independent coordinates q.

    Args:
        chain: the :class:`ClosedChain`.
        q: (n_q,) independent coordinates.
        params: pytree of numeric parameters passed to the residual (differentiable), or None.
        guess: (n_x,) starting point of the Newton steps (selects the assembly branch); zeros if
            None. Ignored when the chain has a closed form. No derivative flows into it.
    Returns:
        :class:`ClosureSolution` (x, converged, residual). Derivatives of x with respect to q and
        params follow the implicit-function relation (or the closed form), never the iterations.
    Raises:
        ValueError: q or guess of the wrong shape, or a residual of the wrong shape.
    """
    if not isinstance(chain, ClosedChain):
        raise ValueError(f"chain must be a jaxkin.closure.ClosedChain, got {type(chain).__name__}")
    q = _check_vec("q", q, chain.n_q)
    if guess is None:
        guess = jnp.zeros(chain.n_x, q.dtype)
    guess = _check_vec("guess", guess, chain.n_x).astype(q.dtype)
    if chain.closed_form is not None:
        x = _check_vec("closed_form(q, params)", chain.closed_form(q, params), chain.n_x)
    else:
        _residual_checked(chain, q, guess, params)  # trace-time shape check
        x = _solve_newton(chain, q, params, guess)
    r = _residual_checked(chain, q, x, params)
    rn = jnp.sqrt(jnp.sum(jax.lax.stop_gradient(r) ** 2))
    tol = chain.tol if chain.tol is not None else 1e4 * jnp.finfo(q.dtype).eps
    converged = jnp.isfinite(rn) & (rn <= tol) & jnp.all(jnp.isfinite(x))
    return ClosureSolution(x=x, converged=converged, residual=rn)


def tree_coordinates(chain: ClosedChain, q, x):
    """Assemble the spanning-tree coordinate vector phi (n,) from q (n_q,) and x (n_x,)."""
    q = _check_vec("q", q, chain.n_q)
    x = _check_vec("x", x, chain.n_x)
    ind = chain.independent if chain.independent is not None else tuple(range(chain.n_q))
    phi = jnp.zeros(chain.n, jnp.result_type(q, x))
    phi = phi.at[jnp.asarray(ind)].set(q)
    return phi.at[jnp.asarray(chain.dependent)].set(x)
