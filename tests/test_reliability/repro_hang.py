"""Reproducer attempt for the hang of ``python -m experiments run pantograph_optimize`` under
JAX's default XLA flags (every thread in a futex wait, 0 % CPU).

``python tests/test_reliability/repro_hang.py KERNEL [STEPS] [BATCH]`` runs an optimiser-like
loop: ``STEPS`` times the value and gradient of a mean over a vmapped batch of ``BATCH`` random
6x6 Jacobian-like matrices of a LAPACK kernel (``svd``: singular values, ``eigh``,
``eigvalsh``, ``det``; ``closed``: a closed form without LAPACK), each step a separate jitted
dispatch, as in the study's differential-evolution / Adam loops. A watchdog (faulthandler) dumps
every thread's stack and exits with 3 when a step takes longer than ``WATCHDOG_S`` (60 s); a
normal run prints ``finished`` and the time.

``--matrix`` runs it in child processes for each kernel under four flag settings (no XLA_FLAGS;
two host devices; the old loop emitters; both) with a time limit, and prints the table.
"""

from __future__ import annotations

import faulthandler
import os
import subprocess
import sys
import time

WATCHDOG_S = 60.0
FLAGS = {
    "default": None,
    "devices=2": "--xla_force_host_platform_device_count=2",
    "no_fusion_emitters": "--xla_cpu_use_fusion_emitters=false",
    "both (Makefile)": "--xla_force_host_platform_device_count=2 "
    "--xla_cpu_use_fusion_emitters=false",
}
KERNELS = ("svd", "eigh", "eigvalsh", "det", "closed")


def child(kernel: str, steps: int, batch: int) -> int:
    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)

    def value(theta, A):
        J = A * theta[0] + jnp.eye(6) * theta[1]
        if kernel == "svd":
            s = jnp.linalg.svd(J, compute_uv=False)
            return s[-1] / s[0]
        if kernel == "eigh":
            return jnp.linalg.eigh(J @ J.T)[0][0]
        if kernel == "eigvalsh":
            return jnp.linalg.eigvalsh(J @ J.T)[0]
        if kernel == "det":
            return jnp.linalg.det(J)
        return jnp.sum(J * J)

    def loss(theta, As):
        return jnp.mean(jax.vmap(value, in_axes=(None, 0))(theta, As))

    step = jax.jit(jax.value_and_grad(loss))
    As = jax.random.normal(jax.random.PRNGKey(0), (batch, 6, 6))
    theta = jnp.array([1.0, 0.5])
    t0 = time.perf_counter()
    for _ in range(steps):
        faulthandler.dump_traceback_later(WATCHDOG_S, exit=True)
        v, g = step(theta, As)
        theta = theta - 1e-3 * g
        v.block_until_ready()
        faulthandler.cancel_dump_traceback_later()
    print(f"finished {kernel} {steps} steps in {time.perf_counter() - t0:.1f} s", flush=True)
    return 0


def matrix(steps: int, batch: int, limit_s: float) -> int:
    print(f"{'kernel':10s} " + " ".join(f"{k:>20s}" for k in FLAGS))
    for kernel in KERNELS:
        row = []
        for flags in FLAGS.values():
            env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
            if flags:
                env["XLA_FLAGS"] = flags
            t0 = time.perf_counter()
            try:
                p = subprocess.run(
                    [sys.executable, __file__, kernel, str(steps), str(batch)],
                    env=env,
                    capture_output=True,
                    text=True,
                    timeout=limit_s,
                )
                res = "ok" if p.returncode == 0 else f"rc={p.returncode}"
            except subprocess.TimeoutExpired:
                res = "HANG"
            row.append(f"{res} {time.perf_counter() - t0:5.1f}s")
        print(f"{kernel:10s} " + " ".join(f"{r:>20s}" for r in row), flush=True)
    return 0


if __name__ == "__main__":
    a = sys.argv[1:]
    if a and a[0] == "--matrix":
        sys.exit(matrix(int(a[1]) if len(a) > 1 else 300, int(a[2]) if len(a) > 2 else 4096, 120))
    sys.exit(child(a[0], int(a[1]) if len(a) > 1 else 300, int(a[2]) if len(a) > 2 else 4096))
