"""The gradient-free baseline of ``landing_optimization``: differential evolution on the same
objective, in the same joint-range box, with the gradient run's wall time.

The population is evaluated with the study's own compiled batch (``evaluate``: the objective and
the landing measures of n_starts + 3 postures at once), so the baseline compiles nothing new: a
generation of ``popsize * 4`` postures is padded to that batch size.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["landing_de"]


def landing_de(evaluate, lock, lo, hi, batch_rows: int, budget_s: float, seed: int, feasible):
    """Differential evolution on the landing objective within ``budget_s`` seconds.

    Args:
        evaluate: jitted ``(A (batch_rows, 4), lock) -> (J (batch_rows,), measures dict)``.
        lock: the joint condition passed to ``evaluate``.
        lo, hi: (4,) the posture box, rad.
        batch_rows: the batch size ``evaluate`` was compiled for (>= 4).
        budget_s: wall-time budget, s.
        seed: DE seed.
        feasible: ``(measures, J) -> (n,) bool``, the study's exact feasibility test.

    Returns:
        dict of ``baseline.*`` keys: method, objective_best, the best posture (deg), its
        feasibility, wall time, budget, evaluations, generations, stopped_by, and the feasible
        fraction of the final population's best (the DE optimum re-evaluated).
    """
    import jax.numpy as jnp

    from experiments.baselines import budgeted_de

    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    popsize = max(2, math.floor(batch_rows / 4))  # scipy needs at least 5 members

    def batch(X):
        # rows in calls of the compiled batch size, the last one padded with its first row
        X = np.asarray(X, float)
        out = []
        for i in range(0, len(X), batch_rows):
            part = X[i : i + batch_rows]
            pad = batch_rows - len(part)
            Xp = np.concatenate([part, np.repeat(part[:1], pad, 0)]) if pad else part
            J, _ = evaluate(jnp.asarray(Xp), lock)
            out.append(np.asarray(J)[: len(part)])
        return np.concatenate(out)

    r = budgeted_de(
        batch,
        list(zip(lo, hi)),
        budget_s,
        popsize=popsize,
        maxiter=100000,
        seed=seed,
        reject_nonfinite=True,
    )
    x = np.asarray(r.x, float)
    Xb = np.repeat(x[None], batch_rows, 0)
    J, m = evaluate(jnp.asarray(Xb), lock)
    m1 = {k: np.asarray(v)[:1] for k, v in m.items()}
    ok = bool(np.asarray(feasible(m1, np.asarray(J)[:1]))[0])
    out = {
        "baseline.method": "scipy.optimize.differential_evolution",
        "baseline.objective_best": float(r.fun),
        "baseline.feasible": ok,
        "baseline.wall_s": r.wall_s,
        "baseline.budget_s": r.budget_s,
        "baseline.evaluations": r.evaluations,
        "baseline.generations": r.generations,
        "baseline.popsize_rows": popsize * 4,
        "baseline.stopped_by": r.stopped_by,
        "baseline.min_stability_index_phase34": float(np.asarray(m["min_phi_34"])[0]),
    }
    for i, nm in enumerate(("lean", "hip", "knee", "foot")):
        out[f"baseline.{nm}_deg"] = float(np.rad2deg(x[i]))
    return out
