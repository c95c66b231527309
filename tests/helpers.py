"""Named tolerances and transform-check helpers shared by the tests.

Each tolerance says why it is what it is. Test modules may define their own, next to the check.
"""

from __future__ import annotations

import jax
import numpy as np

# float64 round-off of an O(100)-flop recursion on O(1) numbers, with margin
TOL_F64 = 1e-9
# comparisons against an independent engine (Pinocchio, MuJoCo): different operation order
TOL_PEER = 1e-9
# float32 against float64 of the same function: ~1e-7 relative round-off times recursion depth
TOL_F32_REL = 2e-4
# central finite differences with h ~ 1e-6: truncation O(h^2) + round-off O(eps/h)
TOL_FD = 1e-6


def assert_close(a, b, atol=TOL_F64, rtol=0.0, what=""):
    a, b = np.asarray(a), np.asarray(b)
    np.testing.assert_allclose(a, b, atol=atol, rtol=rtol, err_msg=what)


class TraceCounter:
    """Wrap a function so that each trace (compilation) is counted."""

    def __init__(self, fn):
        self.fn = fn
        self.count = 0

    def __call__(self, *args, **kw):
        self.count += 1
        return self.fn(*args, **kw)


def check_jit_vmap(fn, batched_args, in_axes, atol=TOL_F64):
    """jit == eager (first sample), vmap == loop, one trace for the batch. Returns the batched result."""
    counter = TraceCounter(fn)
    jf = jax.jit(jax.vmap(counter, in_axes=in_axes))
    out1 = jf(*batched_args)
    out2 = jf(*batched_args)
    assert counter.count == 1, f"traced {counter.count} times for one batch shape"
    n = next(np.shape(a)[0] for a, ax in zip(batched_args, in_axes) if ax is not None)
    # the loop's reference: eager for the first sample (jit == eager), then one jitted
    # single-sample function (vmap == loop) instead of n eager calls, which dominate the cost
    single = jax.jit(fn)
    for k in range(n):
        args_k = [
            a if ax is None else jax.tree_util.tree_map(lambda x: x[k], a)
            for a, ax in zip(batched_args, in_axes)
        ]
        ref = fn(*args_k) if k == 0 else single(*args_k)
        jax.tree_util.tree_map(
            lambda x, y: np.testing.assert_allclose(np.asarray(x)[k], np.asarray(y), atol=atol),
            out1,
            ref,
        )
    jax.tree_util.tree_map(lambda x, y: np.testing.assert_array_equal(x, y), out1, out2)
    return out1


def off_axis_gait_design(**kw):
    """A gait-chain design with non-trivial (off-axis) geometry, so that no identity holds by
    symmetry (keywords passed to ``gait_chain.design_from_geometry``)."""
    from jaxkin.mechanisms import gait_chain as gc

    return gc.design_from_geometry(
        body_mass=50.7,
        height=1.48,
        p_hip=(0.012, 0.071, -0.018),
        p_knee=(0.008, 0.006, -0.36),
        p_ankle=(-0.004, -0.005, -0.365),
        p_toe=(0.118, 0.01, -0.002),
        s_ub=(0.01, 0.0, 0.42),
        **kw,
    )
