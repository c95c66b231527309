"""experiments.baselines.budgeted_de: the constrained path, the batch shape, the counts."""

from __future__ import annotations

import numpy as np

from experiments.baselines import budgeted_de

# x0 >= 1.9 in the box [-1, 2]^2: the minimum of |x|^2 on it is (1.9, 0) with f = 3.61; DE with
# a population of 10 gets within this of it in a few hundred generations
TOL_DE_F = 0.05
# the unconstrained minimum (0.5, 0.5, 0.5) after 200 generations of 12
TOL_DE_X = 1e-3


def test_budgeted_de_with_constraints_none_feasible_at_first():
    # the feasible set is 3 % of the box, so the first generations usually hold no feasible
    # member and scipy asks for the objective of zero designs: no batch call for those; every
    # call has popsize * d rows; a design is evaluated once (the objective of the feasible trials
    # comes from the call that gave their constraints)
    seen, repeats, last = [], [], set()

    def batch(X):
        rows = {x.tobytes() for x in X}
        repeats.append(rows <= last)  # every row already in the previous call: a double count
        last.clear()
        last.update(rows)
        seen.append(X.shape)
        return np.sum(X**2, axis=1), (1.9 - X[:, :1])

    r = budgeted_de(
        batch,
        [(-1.0, 2.0)] * 2,
        30.0,
        popsize=5,
        maxiter=300,
        seed=0,
        n_constraints=1,
        reject_nonfinite=True,
    )
    assert all(s == (10, 2) for s in seen)
    assert r.batches == len(seen)
    assert not any(repeats)
    # the initial population + one per generation, + the single designs scipy checks alone
    assert 10 * (r.generations + 1) <= r.evaluations <= 10 * r.batches
    assert r.x[0] >= 1.9
    assert abs(r.fun - 3.61) <= TOL_DE_F
    assert r.stopped_by == "converged"


def test_budgeted_de_unconstrained_counts_every_design_once():
    # without constraints scipy asks for the objective of the whole population once per
    # generation (plus the initial one): at most one batch call each, popsize * d designs each
    def batch(X):
        return np.sum((X - 0.5) ** 2, axis=1)

    r = budgeted_de(batch, [(-1.0, 2.0)] * 3, 30.0, popsize=4, maxiter=200, seed=1)
    # (fewer when a generation's trials all repeat designs of the previous call: a converged
    # population is not evaluated again)
    assert 1 <= r.batches <= r.generations + 1
    assert r.evaluations == 12 * r.batches
    np.testing.assert_allclose(r.x, 0.5, atol=TOL_DE_X)
