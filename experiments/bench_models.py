"""Benchmark on a standard model read from a file: the dm-control humanoid (free base, 27 dofs).

Batched inverse dynamics (RNEA) and mass matrix (CRBA) of ``jaxkin/data/mjcf/humanoid.xml``:

- jaxkin: ``jaxkin.batched.rnea`` (the batch-last column kernel, both devices when the entry
  point makes two; the headline ``states_per_s_jaxkin``), ``jax.jit(jax.vmap(jk.rnea))``
  (``states_per_s_jaxkin_vmap``), ``jaxkin.batched.mass_matrix`` (the CRBA column kernel,
  ``mass_matrix_states_per_s_jaxkin``) and ``jax.jit(jax.vmap(jk.mass_matrix))``
  (``mass_matrix_states_per_s_jaxkin_vmap``) on the Model of
  ``jk.Model.from_mjcf`` (MuJoCo's qpos/qvel layout); the states are split over the local
  devices beforehand (``inputs_sharded``), so every jitted path (MJX's too) uses them all;
- Pinocchio: the model of ``pin.buildModelFromMJCF`` from the same file, ``pin.rnea`` /
  ``pin.crba`` in a Python loop and ``pin.rneaInParallel`` (C++ threads); its free-flyer state
  is converted once, outside the timing (quaternion order, body-frame linear velocity);
- MuJoCo: ``mj_inverse`` in a Python loop (constraints, contacts, springs, dampers and sensors
  disabled, so that it computes the same rigid-body dynamics and nothing else) and ``mj_crb`` + ``mj_fullM`` for the mass matrix;
- MJX: ``jit(vmap(mjx.inverse))`` when ``mujoco.mjx`` is installed.

Every peer's torques are compared with jaxkin's on the same states (``max_abs_diff_*``). The
function returns a flat dict of ``rnea_humanoid.*`` keys (rates in states per second, wall time;
``ratio_vs_<peer>`` = the batched kernel's rate / the peer's, ``ratio_vmap_vs_<peer>`` = the
vmapped core's; ``mass_matrix_ratio_vs_<peer>`` / ``mass_matrix_ratio_vmap_vs_<peer>`` the same
for the mass matrix).
"""

from __future__ import annotations

import math
import time

import numpy as np

__all__ = ["humanoid_benchmark", "HUMANOID_FILE"]

HUMANOID_FILE = ("mjcf", "humanoid.xml")


def _best(f, repeats):
    """Best wall time of f() over ``repeats`` calls after one warm-up call."""
    import jax

    jax.block_until_ready(f())
    best = math.inf
    for _ in range(max(1, repeats)):
        t = time.perf_counter()
        jax.block_until_ready(f())
        best = min(best, time.perf_counter() - t)
    return best


def _installed(name):
    import importlib.util

    try:
        return importlib.util.find_spec(name) is not None
    except ModuleNotFoundError:
        return False


def _states(model, n, seed):
    import jax

    import jaxkin as jk

    keys = jax.random.split(jax.random.PRNGKey(seed), n)
    Q = np.asarray(jax.vmap(lambda k: jk.random_configuration(model, k, angle=1.0))(keys))
    rng = np.random.default_rng(seed)
    return Q, rng.normal(size=(n, model.nv)), rng.normal(size=(n, model.nv))


def _to_pinocchio_state(Q, V, A):
    """MuJoCo free-flyer state -> Pinocchio's: quaternion (w,x,y,z) -> (x,y,z,w); linear velocity
    world -> body frame; a_pin = R^T a - omega_b x v_pin. Returns (Qp, Vp, Ap, R per state)."""
    from scipy.spatial.transform import Rotation

    quat = Q[:, 3:7] / np.linalg.norm(Q[:, 3:7], axis=1, keepdims=True)
    R = Rotation.from_quat(np.c_[quat[:, 1:], quat[:, :1]]).as_matrix()
    vl = np.einsum("nji,nj->ni", R, V[:, :3])
    al = np.einsum("nji,nj->ni", R, A[:, :3]) - np.cross(V[:, 3:6], vl)
    Qp = np.c_[Q[:, :3], quat[:, 1:], quat[:, :1], Q[:, 7:]]
    return Qp, np.c_[vl, V[:, 3:]], np.c_[al, A[:, 3:]], R


def humanoid_benchmark(
    batch: int = 4096,
    repeats: int = 3,
    loop_n: int = 1000,
    threads: int = 2,
    mjx: bool = True,
    seed: int = 0,
) -> dict:
    """Time batched RNEA and CRBA on the dm-control humanoid against Pinocchio, MuJoCo and MJX.

    Args:
        batch: states per batched call (jaxkin, rneaInParallel, MJX).
        repeats: timed repeats (best of) after one warm-up call.
        loop_n: states in each Python-loop measurement (Pinocchio, MuJoCo).
        threads: rneaInParallel's threads.
        mjx: include MJX (when installed).
        seed: the random states' seed.
    Returns:
        dict of ``rnea_humanoid.*`` keys: ``states_per_s_<engine>`` (``jaxkin``: the batched
        kernel, also ``jaxkin_batched``; ``jaxkin_vmap``: ``jit(vmap(jk.rnea))``),
        ``mass_matrix_states_per_s_<engine>`` (``jaxkin``: ``batched.mass_matrix``,
        ``jaxkin_vmap``: ``jit(vmap(jk.mass_matrix))``), ``ratio_vs_<engine>`` (batched kernel
        rate / peer rate; ``ratio_vmap_vs_<engine>`` the vmapped core's; ``mass_matrix_ratio_*``
        the same for the mass matrix),
        ``max_abs_diff_vs_<engine>`` (N m), ``compile_s_jaxkin_*``, the model's sizes, and
        ``skipped.<engine>`` reasons.
    """
    import jax
    import jax.numpy as jnp
    import mujoco

    import jaxkin as jk
    from jaxkin import batched
    from jaxkin.data_paths import external_dir
    from jaxkin.io.mjcf import rigid_body_only

    for name, v in (
        ("batch", batch),
        ("repeats", repeats),
        ("loop_n", loop_n),
        ("threads", threads),
    ):
        if not isinstance(v, int) or v < 1:
            raise ValueError(f"{name} must be a positive integer, got {v!r}")
    path = str(external_dir(*HUMANOID_FILE))
    model = jk.Model.from_mjcf(path)
    P = "rnea_humanoid."
    s = {P + "nq": model.nq, P + "nv": model.nv, P + "nb": model.nb, P + "batch": batch}
    s[P + "dtype"] = str(model.origin.dtype)
    Q, V, A = _states(model, batch, seed)
    nl = min(loop_n, batch)

    # jaxkin: the batched kernel (the model closed over, its numbers folded) and the vmapped core
    f_fast = jax.jit(lambda Q, V, A: batched.rnea(model, Q, V, A))
    f_rnea = jax.jit(jax.vmap(lambda q, v, a: jk.rnea(model, q, v, a)))
    f_M = jax.jit(jax.vmap(lambda q: jk.mass_matrix(model, q)))
    f_M_fast = jax.jit(lambda Q: batched.mass_matrix(model, Q))
    Qj, Vj, Aj = (jnp.asarray(x, model.origin.dtype) for x in (Q, V, A))
    # the states split over the local devices beforehand (as rneaInParallel's input is laid out
    # beforehand): jit(vmap(...)) of the core, of the mass matrix and of MJX then runs on every
    # device, like the batched kernel (its shard_map); without it they run on one
    nd = len(jax.local_devices())
    if batch % nd == 0:
        Qj, Vj, Aj = (batched.shard_batch(x) for x in (Qj, Vj, Aj))
    s[P + "inputs_sharded"] = batch % nd == 0
    t = time.perf_counter()
    tau = np.asarray(jax.block_until_ready(f_rnea(Qj, Vj, Aj)))
    s[P + "compile_s_jaxkin_rnea"] = time.perf_counter() - t
    t = time.perf_counter()
    M = np.asarray(jax.block_until_ready(f_M(Qj)))
    s[P + "compile_s_jaxkin_mass_matrix"] = time.perf_counter() - t
    t = time.perf_counter()
    M_fast = np.asarray(jax.block_until_ready(f_M_fast(Qj)))
    s[P + "compile_s_jaxkin_mass_matrix_batched"] = time.perf_counter() - t
    s[P + "mass_matrix_max_abs_diff_batched_vs_vmap"] = float(np.abs(M_fast - M).max())
    s[P + "max_abs_mass_matrix"] = float(np.abs(M).max())
    t = time.perf_counter()
    tau_fast = np.asarray(jax.block_until_ready(f_fast(Qj, Vj, Aj)))
    s[P + "compile_s_jaxkin_batched"] = time.perf_counter() - t
    s[P + "max_abs_diff_batched_vs_vmap"] = float(np.abs(tau_fast - tau).max())
    s[P + "max_abs_tau"] = float(np.abs(tau).max())  # the scale of the differences (N m)
    rate_vmap = batch / _best(lambda: f_rnea(Qj, Vj, Aj), repeats)
    rate = batch / _best(lambda: f_fast(Qj, Vj, Aj), repeats)
    rate_M_vmap = batch / _best(lambda: f_M(Qj), repeats)
    rate_M = batch / _best(lambda: f_M_fast(Qj), repeats)
    s[P + "states_per_s_jaxkin"] = rate
    s[P + "states_per_s_jaxkin_batched"] = rate
    s[P + "states_per_s_jaxkin_vmap"] = rate_vmap
    s[P + "ratio_batched_vs_vmap"] = rate / rate_vmap
    s[P + "jaxkin_devices"] = len(jax.local_devices())
    s[P + "mass_matrix_states_per_s_jaxkin"] = rate_M
    s[P + "mass_matrix_states_per_s_jaxkin_batched"] = rate_M
    s[P + "mass_matrix_states_per_s_jaxkin_vmap"] = rate_M_vmap
    s[P + "mass_matrix_ratio_batched_vs_vmap"] = rate_M / rate_M_vmap

    # MuJoCo loop. Contacts and sensors off too: neither enters qfrc_inverse once constraints are
    # disabled, and MJX (3.17) fails on them: its acceleration-stage sensors (the humanoid's
    # touch sensors) gather contact forces from efc_force, which is empty without constraints
    # ("Slice size at index 0 in gather op is out of range" in mjx.inverse)
    mm = rigid_body_only(mujoco.MjModel.from_xml_path(path))
    D = mujoco.mjtDisableBit
    mm.opt.disableflags |= int(D.mjDSBL_CONTACT | D.mjDSBL_SENSOR)
    d = mujoco.MjData(mm)
    tau_mj = np.empty((nl, model.nv))
    best = math.inf
    for _ in range(repeats):
        t = time.perf_counter()
        for i in range(nl):
            d.qpos[:], d.qvel[:], d.qacc[:] = Q[i], V[i], A[i]
            mujoco.mj_inverse(mm, d)
            tau_mj[i] = d.qfrc_inverse
        best = min(best, time.perf_counter() - t)
    s[P + "states_per_s_mujoco_loop"] = nl / best
    s[P + "max_abs_diff_vs_mujoco"] = float(np.abs(tau_mj - tau[:nl]).max())
    s[P + "max_abs_diff_batched_vs_mujoco"] = float(np.abs(tau_mj - tau_fast[:nl]).max())
    Mm = np.zeros((model.nv, model.nv))
    best = math.inf
    err = err_fast = 0.0
    for _ in range(repeats):
        t = time.perf_counter()
        for i in range(nl):
            d.qpos[:] = Q[i]
            mujoco.mj_kinematics(mm, d)
            mujoco.mj_comPos(mm, d)
            mujoco.mj_crb(mm, d)
            mujoco.mj_fullM(mm, d, Mm)
        best = min(best, time.perf_counter() - t)
        err = max(err, float(np.abs(Mm - M[nl - 1]).max()))
        err_fast = max(err_fast, float(np.abs(Mm - M_fast[nl - 1]).max()))
    s[P + "mass_matrix_states_per_s_mujoco_loop"] = nl / best
    s[P + "mass_matrix_max_abs_diff_vs_mujoco"] = err
    s[P + "mass_matrix_max_abs_diff_batched_vs_mujoco"] = err_fast

    # Pinocchio, built by its own MJCF parser from the same file
    if _installed("pinocchio"):
        import pinocchio as pin

        pm = pin.buildModelFromMJCF(path)
        if model.armature is not None:
            pm.armature[:] = np.asarray(model.armature)
        data = pm.createData()
        Qp, Vp, Ap, R = _to_pinocchio_state(Q, V, A)
        tau_p = np.empty((nl, model.nv))
        best = math.inf
        for _ in range(repeats):
            t = time.perf_counter()
            for i in range(nl):
                tau_p[i] = pin.rnea(pm, data, Qp[i], Vp[i], Ap[i])
            best = min(best, time.perf_counter() - t)
        s[P + "states_per_s_pinocchio_loop"] = nl / best
        # torques: the free joint's force in the body frame (tau_pin = T^T tau)
        tau_back = tau_p.copy()
        tau_back[:, :3] = np.einsum("nij,nj->ni", R[:nl], tau_p[:, :3])
        s[P + "max_abs_diff_vs_pinocchio"] = float(np.abs(tau_back - tau[:nl]).max())
        best = math.inf
        for _ in range(repeats):
            t = time.perf_counter()
            for i in range(nl):
                pin.crba(pm, data, Qp[i])
            best = min(best, time.perf_counter() - t)
        s[P + "mass_matrix_states_per_s_pinocchio_loop"] = nl / best
        pool = pin.ModelPool(pm, threads)
        qT, vT, aT = (np.asfortranarray(x.T) for x in (Qp, Vp, Ap))
        tauT = np.asfortranarray(np.zeros((model.nv, batch)))
        t = _best(lambda: pin.rneaInParallel(threads, pool, qT, vT, aT, tauT), repeats)
        s[P + "states_per_s_pinocchio_parallel"] = batch / t
        s[P + "pinocchio_threads"] = threads
        s[P + "max_abs_diff_parallel_vs_loop"] = float(np.abs(tauT.T[:nl] - tau_p).max())
    else:
        s[P + "skipped.pinocchio"] = "the pinocchio package is not installed"

    # MJX
    if not mjx:
        s[P + "skipped.mjx"] = "mjx = False"
    elif not _installed("mujoco.mjx"):
        s[P + "skipped.mjx"] = "the mujoco-mjx package is not installed"
    else:
        try:
            from mujoco import mjx as _mjx

            mx = _mjx.put_model(mm)
            d0 = _mjx.make_data(mx)

            def inv(q, v, a):
                return _mjx.inverse(mx, d0.replace(qpos=q, qvel=v, qacc=a)).qfrc_inverse

            f_mjx = jax.jit(jax.vmap(inv))
            t = time.perf_counter()
            tau_x = np.asarray(jax.block_until_ready(f_mjx(Qj, Vj, Aj)))
            s[P + "compile_s_mjx"] = time.perf_counter() - t
            s[P + "states_per_s_mjx"] = batch / _best(lambda: f_mjx(Qj, Vj, Aj), repeats)
            s[P + "max_abs_diff_vs_mjx"] = float(np.abs(tau_x - tau).max())
        except Exception as e:  # report, do not hide: the reason goes in the summary
            s[P + "skipped.mjx"] = f"{type(e).__name__}: {e}"[:300]

    for peer in ("pinocchio_loop", "pinocchio_parallel", "mujoco_loop", "mjx"):
        if P + f"states_per_s_{peer}" in s:
            s[P + f"ratio_vs_{peer}"] = rate / s[P + f"states_per_s_{peer}"]
            s[P + f"ratio_vmap_vs_{peer}"] = rate_vmap / s[P + f"states_per_s_{peer}"]
    for peer in ("pinocchio_loop", "mujoco_loop"):
        if P + f"mass_matrix_states_per_s_{peer}" in s:
            peer_rate = s[P + f"mass_matrix_states_per_s_{peer}"]
            s[P + f"mass_matrix_ratio_vs_{peer}"] = rate_M / peer_rate
            s[P + f"mass_matrix_ratio_vmap_vs_{peer}"] = rate_M_vmap / peer_rate
    return s


if __name__ == "__main__":  # pragma: no cover - manual run
    import json
    import sys

    import jax

    jax.config.update("jax_enable_x64", True)
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 4096
    print(json.dumps(humanoid_benchmark(batch=n), indent=1, default=str))
