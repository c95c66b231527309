"""Reproducer of the XLA:CPU deadlock in batched LAPACK kernels (issue 17; jaxlib 0.10.2).

    python tests/test_reliability/lapack_deadlock.py MODE [CHUNK] [CALLS]

runs the augmented-Lagrangian loop of ``pantograph_optimize`` (full config, CALLS calls of CHUNK
starts, default 2 x 256) under whatever XLA_FLAGS the environment has (none: JAX's defaults),
with the eigenvalues of the two Gram matrices J_v^T J_v, J_w^T J_w of each pose computed by

- ``closed``  the study's closed-form 3 x 3 eigenvalues (no LAPACK call; what the study uses);
- ``lapack``  two ``jnp.linalg.eigvalsh`` calls (two independent ``lapack_dsyevd_ffi`` custom
  calls in the loop body, forward and VJP): the form that hung;
- ``stacked`` one ``eigvalsh`` of the two matrices stacked (one custom call);
- ``chained`` two calls, the second made to wait for the first (``lax.optimization_barrier``).

Prints ``DONE`` and exits 0 when the loop finishes; a hang shows as no output and 0 % CPU (run it
under a time limit, e.g. ``timeout 600``). See the README's Reliability section for the mechanism
and the measured outcomes.
"""

import sys
import time

import jax
import jax.numpy as jnp

from experiments import pantograph as pg
from experiments import runner
from jaxkin.mechanisms import pantograph_haptic as ph


def _lapack(Gv, Gw):
    return jnp.linalg.eigvalsh(Gv), jnp.linalg.eigvalsh(Gw)


def _stacked(Gv, Gw):
    e = jnp.linalg.eigvalsh(jnp.stack([Gv, Gw]))
    return e[0], e[1]


def _chained(Gv, Gw):
    ev = jnp.linalg.eigvalsh(Gv)
    Gw, ev = jax.lax.optimization_barrier((Gw, ev))
    return ev, jnp.linalg.eigvalsh(Gw)


MODES = {"closed": pg._gram_eigvals, "lapack": _lapack, "stacked": _stacked, "chained": _chained}


def main(mode: str, chunk: int = 256, calls: int = 2) -> float:
    if mode not in MODES:
        raise ValueError(f"mode must be one of {sorted(MODES)}, got {mode!r}")
    jax.config.update("jax_enable_x64", True)
    pg._gram_eigvals = MODES[mode]
    overrides = {"chunk": chunk, "n_starts": chunk * calls - 1}
    cfg = runner.load("pantograph_optimize", overrides=overrides)[1]
    L_paper = jnp.asarray(pg._lengths_of(ph.Design.paper()))
    prob = pg._Problem(cfg, 60.0 * pg.DEG)  # a tilt bound near the source's capability
    t0 = time.perf_counter()
    res, _ = pg._al_starts(cfg, prob, L_paper)
    jax.block_until_ready(res.params)
    wall = time.perf_counter() - t0
    print(f"DONE mode={mode} chunk={chunk} calls={calls} in {wall:.1f} s", flush=True)
    return wall


if __name__ == "__main__":
    main(sys.argv[1], *(int(a) for a in sys.argv[2:]))
