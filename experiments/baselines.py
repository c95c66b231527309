"""The gradient-free baseline of the design optimisations: differential evolution on a budget.

``scipy.optimize.differential_evolution`` (vectorised, deferred updating) on a batched objective
that is evaluated in one jit-compiled call per generation, stopped when its wall time reaches a
budget (the gradient method's wall time in the studies that use it: ``pantograph_optimize``,
``spherical_optimize``, the redundant arm's E6).

References:
    R. Storn, K. Price, "Differential evolution - a simple and efficient heuristic for global
    optimization over continuous spaces", J. Global Optimization 11, 1997.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

__all__ = ["BudgetedDE", "budgeted_de"]


class BudgetedDE(NamedTuple):
    """Result of :func:`budgeted_de`.

    Attributes:
        x: (d,) the best design found. fun: its objective (as minimised).
        wall_s: wall time, s. budget_s: the budget, s.
        evaluations: designs evaluated (the padding of a short batch not counted).
        batches: batched calls made. generations: DE generations. nfev: scipy's count.
        stopped_by: "budget" (the wall-time budget stopped it) or "converged".
        trace: [(t_s, best objective)] after each generation.
    """

    x: np.ndarray
    fun: float
    wall_s: float
    budget_s: float
    evaluations: int
    batches: int
    generations: int
    nfev: int
    stopped_by: str
    trace: list


def budgeted_de(
    batch: Callable,
    bounds,
    budget_s: float,
    *,
    popsize: int,
    maxiter: int,
    seed,
    n_constraints: int = 0,
    reject_nonfinite: bool = False,
) -> BudgetedDE:
    """Minimise ``batch`` by differential evolution within ``budget_s`` seconds of wall time.

    Args:
        batch: (S, d) designs -> (S,) objectives, or with ``n_constraints`` > 0 the pair
            ((S,) objectives, (S, n_constraints) constraints, feasible where <= 0). Called with
            S = ``popsize * d`` rows always (short batches are padded with their first row), so a
            jit-compiled batch compiles once.
        bounds: d pairs (low, high).
        budget_s: wall-time budget, s (checked after each generation).
        popsize, maxiter, seed: as ``differential_evolution`` (``rng=seed``).
        n_constraints: number of inequality constraints ``batch`` returns (0: none).
        reject_nonfinite: give a non-finite objective the value +inf (the design is rejected).
    Returns:
        :class:`BudgetedDE`.
    """
    from scipy.optimize import NonlinearConstraint, differential_evolution

    bounds = [tuple(b) for b in bounds]
    npop = popsize * len(bounds)
    counts = {"batches": 0, "designs": 0}
    cache: dict = {}  # row bytes -> (f, c) of the last batch evaluated

    def evaluate(X):  # X (d, S) or (d,) -> (f (S,), c (n_constraints, S)) or f alone
        X = np.asarray(X, float)
        if X.ndim == 1:
            out = evaluate(X[:, None])
            return (out[0][0], out[1][:, 0]) if n_constraints else out[0]
        S = X.shape[1]
        if S == 0:  # scipy asks for the objective of the feasible members, possibly none
            f = np.zeros(0)
            return (f, np.zeros((n_constraints, 0))) if n_constraints else f
        keys = [x.tobytes() for x in X.T]
        if not all(k in cache for k in keys):
            # the objective and the constraints of one generation share a call: scipy asks for
            # the constraints of every trial, then the objective of the feasible ones (a subset)
            Xp = np.concatenate([X.T, np.repeat(X.T[:1], max(npop - S, 0), 0)])
            res = batch(Xp)
            counts["batches"] += 1
            counts["designs"] += S
            f, c = res if n_constraints else (res, None)
            f = np.asarray(f, float)[:S]
            if reject_nonfinite:
                f = np.where(np.isfinite(f), f, np.inf)
            c = None if c is None else np.asarray(c, float)[:S]
            cache.clear()
            cache.update({k: (f[i], None if c is None else c[i]) for i, k in enumerate(keys)})
        f = np.array([cache[k][0] for k in keys])
        if not n_constraints:
            return f
        return f, np.stack([cache[k][1] for k in keys], axis=1)

    t0 = time.perf_counter()
    trace = []

    def stop(intermediate_result):
        trace.append((time.perf_counter() - t0, float(intermediate_result.fun)))
        if time.perf_counter() - t0 >= budget_s:
            raise StopIteration

    constraints = ()
    if n_constraints:
        objective = lambda X: evaluate(X)[0]
        constraints = [NonlinearConstraint(lambda X: evaluate(X)[1], -np.inf, 0.0)]
    else:
        objective = evaluate
    r = differential_evolution(
        objective,
        bounds,
        constraints=constraints,
        popsize=popsize,
        maxiter=maxiter,
        tol=0.0,
        atol=0.0,
        polish=False,
        vectorized=True,
        updating="deferred",
        rng=seed,
        callback=stop,
    )
    wall = time.perf_counter() - t0
    return BudgetedDE(
        x=np.asarray(r.x),
        fun=float(r.fun),
        wall_s=wall,
        budget_s=float(budget_s),
        evaluations=int(counts["designs"]),
        batches=int(counts["batches"]),
        generations=int(r.nit),
        nfev=int(r.nfev),
        stopped_by="budget" if wall >= budget_s else "converged",
        trace=trace,
    )
