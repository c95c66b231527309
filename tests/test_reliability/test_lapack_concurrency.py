"""No two batched LAPACK calls that XLA:CPU may run at once, in the library's batched hot paths.

jaxlib 0.10's LAPACK kernels block an intra-op worker per call while their batch runs on the same
pool; two such calls run concurrently can deadlock the process under JAX's default flags (issue
17; reproducer: ``lapack_deadlock.py`` beside this file). ``jaxkin.testing.concurrent_lapack_pairs``
finds the pairs in the compiled HLO; each case below is a batched call users and studies make.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxkin.testing import concurrent_lapack_calls, concurrent_lapack_pairs

B = 16  # batch: enough for the batched kernels, small to compile


def test_detector_finds_and_clears_pairs():
    a = jnp.broadcast_to(jnp.eye(3) * 2.0, (B, 3, 3))

    def two(a, b):  # two independent calls: a pair
        return jnp.linalg.eigvalsh(a), jnp.linalg.cholesky(b)

    def stacked(a, b):  # one call
        return jnp.linalg.eigvalsh(jnp.stack([a, b]))

    def ordered(a, b):  # the second needs the first's result
        return jnp.linalg.cholesky(b + jnp.linalg.eigvalsh(a).sum())

    def loop_beside(a, b):  # a loop holding a call, beside a call
        body = lambda i, x: x + jnp.linalg.eigvalsh(a + x[..., None]).sum()  # noqa: E731
        return jax.lax.fori_loop(0, 3, body, jnp.zeros((B, 3))), jnp.linalg.solve(b, a)

    assert len(concurrent_lapack_calls(two, a, a)) == 1
    assert concurrent_lapack_calls(stacked, a, a) == []
    assert concurrent_lapack_calls(ordered, a, a) == []
    pairs = concurrent_lapack_calls(loop_beside, a, a)
    assert pairs and any(p[1].startswith("while") or p[2].startswith("while") for p in pairs)
    assert concurrent_lapack_pairs("HloModule m\n") == []


def _panto():
    from jaxkin.mechanisms import pantograph_haptic as ph

    d = ph.Design.paper()
    p0, R0, _ = ph.reference_pose(d)
    rng = np.random.default_rng(0)
    P = jnp.asarray(np.asarray(p0) + rng.uniform(-0.01, 0.01, (B, 3)))
    Rs = jnp.broadcast_to(jnp.asarray(R0), (B, 3, 3))
    return ph, d, P, Rs


def _spherical():
    from jaxkin import spatial
    from jaxkin.mechanisms import spherical_module as sm

    d = sm.Design.paper()
    rng = np.random.default_rng(1)
    Rs = jnp.stack([spatial.exp_so3(jnp.asarray(w)) for w in rng.uniform(-0.2, 0.2, (B, 3))])
    return sm, d, Rs


def _case_pantograph_singularity():
    ph, d, P, Rs = _panto()
    return jax.vmap(lambda p, R: ph.singularity_measures(d, p, R)), (P, Rs)


def _case_pantograph_feasibility():
    ph, d, P, Rs = _panto()
    return jax.vmap(lambda p, R: ph.feasibility(d, p, R)), (P, Rs)


def _case_pantograph_margins():
    ph, d, P, Rs = _panto()
    return jax.vmap(lambda p, R: ph.feasibility_margins(d, p, R)), (P, Rs)


def _case_spherical_singularity():
    sm, d, Rs = _spherical()
    return jax.vmap(lambda R: sm.singularity_measures(d, R)), (Rs,)


def _case_contact_impulse():
    from impact import external

    rng = np.random.default_rng(2)
    A = rng.normal(size=(B, 4, 4))
    M = jnp.asarray(A @ A.transpose(0, 2, 1) + 4 * np.eye(4))
    J = jnp.asarray(rng.normal(size=(B, 2, 4)))
    qd = jnp.asarray(rng.normal(size=(B, 4)))
    fns = {
        c: jax.vmap(lambda M, J, qd, c=c: external.contact_impulse(M, J, qd, contact=c))
        for c in ("frictionless", "sticking")
    }
    return (lambda M, J, qd: {c: f(M, J, qd) for c, f in fns.items()}), (M, J, qd)


def _case_capacity():
    from jaxkin import capacity

    rng = np.random.default_rng(3)
    G = jnp.asarray(rng.normal(size=(B, 2, 4)))  # G_Au (2, N_A)
    tau = jnp.asarray(rng.normal(size=(B, 4)))
    W = jnp.asarray([[2.0, 0.3], [0.3, 1.0]])  # task weighting (2, 2)
    return (
        jax.vmap(
            lambda G, t: (
                capacity.size_load(G, t, 10.0, W),
                capacity.zonogon_load_capacity(G.T, -jnp.ones(4), jnp.ones(4), W),
            )
        ),
        (G, tau),
    )


def _case_redundant_arm():
    from jaxkin.mechanisms import redundant_arm as ra

    d = ra.Design.paper() if hasattr(ra.Design, "paper") else ra.Design()
    q = jnp.asarray(np.random.default_rng(4).uniform(0.3, 1.2, (B, 2)))
    return jax.vmap(lambda q: ra.capacities(d, q)), (q,)


def _case_gait_joint_angles():
    from jaxkin import spatial
    from jaxkin.mechanisms.gait_chain import frames

    rng = np.random.default_rng(5)
    keys = ("R_UB", "R_TH", "R_SH", "R_FT")
    seg = {
        k: jnp.stack([spatial.exp_so3(jnp.asarray(w)) for w in rng.uniform(-0.3, 0.3, (B, 3))])
        for k in keys
    }
    seg["O_UB"] = jnp.asarray(rng.normal(size=(B, 3)))
    return (lambda seg: frames.joint_angles(seg, warn=False)), (seg,)


CASES = {
    name[len("_case_") :]: fn for name, fn in dict(globals()).items() if name.startswith("_case_")
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_no_concurrent_lapack_calls(name):
    fn, args = CASES[name]()
    assert concurrent_lapack_calls(fn, *args) == []
