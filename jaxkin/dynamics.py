"""Inverse dynamics (recursive Newton-Euler), joint reaction wrenches, mass matrix (CRBA).

The recursion runs in world coordinates with spatial vectors at the world origin, so no
coordinate transform is needed between bodies: velocities and accelerations propagate by
addition, forces accumulate by addition. Gravity enters as a fictitious base acceleration
a_0 = [0; -g]. Each body's inertia acts through its momentum h = [H_O; L],
L = m (v_O + omega x c), H_O = I_c omega + c x L, and f = I a + v x* h.

Force/wrench convention: [moment; force]; moments about the world origin unless stated.

Ball and free joints: a body's joint has a motion subspace S_i (6, nv_i) (see
:func:`jaxkin.kinematics.multi_joint_frame`); its torques are S_i^T f_i and the mass-matrix
block between bodies i and j (j an ancestor of i) is S_j^T I^c_i S_i, the same recursion.
Velocities, accelerations and torques are (nv,) vectors in MuJoCo's qvel layout; a free joint's
first three torques are the world-frame force on the body, the last three the body-frame
moment about its origin (MuJoCo's ``qfrc_inverse``). A model's ``armature`` (nv,) adds
armature * qdd to the torques and armature to M's diagonal, as MuJoCo's ``dof_armature``.

References:
    R. Featherstone, Rigid Body Dynamics Algorithms (2008), ch. 5-6 (RNEA, CRBA).
    J. J. Craig, Introduction to Robotics (2005), sec. 6.5 (iterative Newton-Euler).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
import numpy as np

from jaxkin import batched
from jaxkin.kinematics import (
    body_frames,
    body_motion,
    joint_frame,
    joint_frames,
    motion_axis,
    motion_step,
    motion_subspace,
    multi_joint_frame,
)
from jaxkin.model import Model, check_model, check_q, check_v
from jaxkin.numerics import real_array, sincos
from jaxkin.spatial import skew

__all__ = [
    "rnea",
    "joint_wrenches",
    "mass_matrix",
    "gravity_torques",
    "bias_torques",
    "forward_dynamics",
    "spatial_inertias",
    "kinetic_energy",
    "potential_energy",
    "center_of_mass",
    "world_inertia",
    "body_force",
]


def _check_fext(model: Model, f_ext, dtype):
    if f_ext is None:
        return None
    f_ext = real_array(f_ext, "f_ext").astype(dtype)
    if f_ext.shape != (model.nb, 6):
        raise ValueError(
            f"f_ext must have shape ({model.nb}, 6) [moment about the world origin; force], "
            f"world frame, got {f_ext.shape}"
        )
    return f_ext


def world_inertia(mass, com, inertia, R, p):
    """One body's inertia in the world: (m, c, I_c) from its body-frame parameters and pose.

    Args:
        mass: scalar (kg); com: (3,) centre of mass, body frame (m); inertia: (3, 3) about the
            COM, body frame (kg m^2).
        R, p: (3, 3), (3,) the body's world orientation and origin (m).
    Returns:
        (m, c (3,), I_c (3, 3)): mass, world COM c = p + R com, world inertia about the COM
        I_c = R inertia R^T.
    """
    mass, com = real_array(mass, "mass", ()), real_array(com, "com", (3,))
    inertia = real_array(inertia, "inertia", (3, 3))
    R, p = real_array(R, "R", (3, 3)), real_array(p, "p", (3,))
    return mass, p + R @ com, R @ inertia @ R.T


def _body_inertia_world(model: Model, R, p, i):
    """:func:`world_inertia` of body i of a tree posed at (R, p)."""
    return world_inertia(model.mass[i], model.com[i], model.inertia[i], R[i], p[i])


def body_force(m, c, Ic, V, A):
    """One body-force step: f = I a + v x* (I v), the net spatial force on a body (eq. 5.9).

    Written through the momentum h = [H_O; L], L = m (v_O + omega x c), H_O = I_c omega + c x L,
    about the world origin, world frame.

    Args:
        m, c, Ic: the body's mass, world COM (3,) and world inertia about the COM (3, 3)
            (:func:`world_inertia`).
        V, A: (6,) its spatial velocity and acceleration at the world origin.
    Returns:
        (6,) [moment about the world origin; force] (N m, N).
    """
    m, c, Ic = real_array(m, "m", ()), real_array(c, "c", (3,)), real_array(Ic, "Ic", (3, 3))
    V, A = real_array(V, "V", (6,)), real_array(A, "A", (6,))
    w, v0 = V[:3], V[3:]
    al, a0 = A[:3], A[3:]
    L = m * (v0 + jnp.cross(w, c))
    H = Ic @ w + jnp.cross(c, L)
    F_lin = m * (a0 + jnp.cross(al, c))
    F_ang = Ic @ al + jnp.cross(c, F_lin)
    n = F_ang + jnp.cross(w, H) + jnp.cross(v0, L)
    F = F_lin + jnp.cross(w, L)
    return jnp.concatenate([n, F])


def _inward_step(f_parent, f_child):
    """One inward step: the parent transmits its own net force plus its child's, f_k += f_i."""
    return f_parent + f_child


def _base_acceleration(model: Model):
    """[0; -g]: gravity as a fictitious acceleration of the world (Featherstone sec. 5.3)."""
    g = model.gravity
    return jnp.concatenate([jnp.zeros(3, g.dtype), -g])


# Trees with more bodies than this run the recursion as a lax.scan over the bodies (one compiled
# step, see _transmitted_scan) instead of unrolled straight-line code: XLA:CPU fuses the unrolled
# recursion by duplicating shared work into every output (~4x the flops, and compile times of
# tens of seconds for 15 bodies); the scan carry is a real materialisation point. Small trees
# stay unrolled, with the structure folded at trace time. Both forms run the same per-body steps
# (kinematics.joint_frame, motion_axis, motion_step; world_inertia, body_force, _inward_step).
# Use jaxkin.batched.rnea for the fastest large batches.
UNROLL_MAX_BODIES = 6


def _transmitted(model: Model, q, qd, qdd, f_ext):
    """Inward pass: the wrench each joint transmits (about the world origin) and S, p."""
    check_model(model)
    check_q(model, q)
    check_v(model, qd, "qd")
    check_v(model, qdd, "qdd")
    if model.nb > UNROLL_MAX_BODIES:
        if model.simple:
            return _transmitted_scan(model, q, qd, qdd, f_ext)
        return _transmitted_mixed(model, q, qd, qdd, f_ext)
    R, p, _, S, V, A = body_motion(model, q, qd, qdd, _base_acceleration(model))
    f_ext = _check_fext(model, f_ext, R.dtype)
    f = []
    for i in range(model.nb):
        if model.massless[i]:
            fi = jnp.zeros(6, R.dtype)
        else:
            fi = body_force(*_body_inertia_world(model, R, p, i), V[i], A[i])
        if f_ext is not None:
            fi = fi - f_ext[i]
        f.append(fi)
    for i in reversed(range(model.nb)):
        k = model.parents[i]
        if k >= 0:
            f[k] = _inward_step(f[k], f[i])
    return jnp.stack(f), S, p


def _planar_transmitted(model: Model, q, qd, qdd):
    """The inward pass of a planar model (``Model.planar``): per body the y-moment about its
    joint's origin and the (x, z) force its joint transmits, from scalar recursions.

    Body i turns about +y by theta_i = theta_parent + sign_i q_i (the elementary rotation of the
    generic path: a body-frame point (x, z) is at (c x + s z, -s x + c z) in the world); its
    joint origin's acceleration is a_k + alpha_k x r + omega_k x (omega_k x r) with gravity as the
    world's acceleration -g, as in the 3-D recursion, each cross product reduced to its x-z part.
    One (sin, cos) per body (:func:`jaxkin.numerics.sincos`), shared with its children.

    Returns:
        (n (nb,), fx (nb,), fz (nb,)), N m and N, world frame.
    """
    q = check_q(model, q)  # the model was checked by _use_planar
    qd = check_v(model, qd, "qd")
    qdd = check_v(model, qdd, "qdd")
    dt = jnp.result_type(q.dtype, model.origin.dtype)
    q, qd, qdd = q.astype(dt), qd.astype(dt), qdd.astype(dt)
    O, C = model.origin.astype(dt), model.com.astype(dt)
    mass, Iyy = model.mass.astype(dt), model.inertia[:, 1, 1].astype(dt)
    g = model.gravity.astype(dt)
    nb = model.nb
    th, cs, w, al, px, pz, ax, az = ([None] * nb for _ in range(8))
    fx, fz, n = [None] * nb, [None] * nb, [None] * nb
    zero = jnp.zeros((), dt)
    for i in range(nb):
        k = model.parents[i]
        ox, oz = O[i, 0], O[i, 2]
        sg = model.axis_sign[i]
        if k < 0:
            rx, rz = ox, oz
            ax[i], az[i] = -g[0], -g[2]  # the world does not turn
            px[i], pz[i] = rx, rz
            th[i], w[i], al[i] = sg * q[i], sg * qd[i], sg * qdd[i]
        else:
            sk, ck = cs[k]
            wk, alk = w[k], al[k]
            rx, rz = ck * ox + sk * oz, ck * oz - sk * ox
            ax[i] = ax[k] + alk * rz - wk * wk * rx
            az[i] = az[k] - alk * rx - wk * wk * rz
            px[i], pz[i] = px[k] + rx, pz[k] + rz
            th[i], w[i], al[i] = th[k] + sg * q[i], wk + sg * qd[i], alk + sg * qdd[i]
        cs[i] = sincos(th[i])
        if model.massless[i]:
            fx[i], fz[i], n[i] = zero, zero, zero
            continue
        s, c = cs[i]
        dx = c * C[i, 0] + s * C[i, 2]  # COM from the joint origin, world
        dz = c * C[i, 2] - s * C[i, 0]
        Fx = mass[i] * (ax[i] + al[i] * dz - w[i] * w[i] * dx)
        Fz = mass[i] * (az[i] - al[i] * dx - w[i] * w[i] * dz)
        fx[i], fz[i] = Fx, Fz
        n[i] = Iyy[i] * al[i] + dz * Fx - dx * Fz  # about the joint origin: N_c + d x F
    for i in reversed(range(nb)):
        k = model.parents[i]
        if k >= 0:
            rx, rz = px[i] - px[k], pz[i] - pz[k]
            n[k] = n[k] + n[i] + rz * fx[i] - rx * fz[i]
            fx[k] = fx[k] + fx[i]
            fz[k] = fz[k] + fz[i]
    return jnp.stack(n), jnp.stack(fx), jnp.stack(fz)


# planar models up to this size run the scalar recursion unrolled (its straight-line code stays
# small); larger ones, and any call with external forces, take the 3-D path
PLANAR_MAX_BODIES = 32


def _use_planar(model: Model, f_ext) -> bool:
    check_model(model)  # a ValueError naming ``model`` before its attributes are read
    return model.planar and f_ext is None and model.nb <= PLANAR_MAX_BODIES


def _transmitted_scan(model: Model, q, qd, qdd, f_ext):
    """_transmitted as two lax.scan passes over the bodies (the same steps, generic axes).

    The carry holds every body's pose, velocity and acceleration in slots (nb + 1 rows; the last
    one is the world), so a body reads its parent's row by index: the topology enters as a
    constant index array, the kinds as traced booleans.
    """
    q = check_q(model, q)
    qd = check_q(model, qd, "qd")
    qdd = check_q(model, qdd, "qdd")
    nb = model.nb
    dt = jnp.result_type(q.dtype, model.origin.dtype)
    f_ext = _check_fext(model, f_ext, dt)
    parent = np.array([nb if k < 0 else k for k in model.parents], dtype=np.int32)
    rev = np.array([k == "revolute" for k in model.kinds], dtype=bool)
    carry0 = (
        jnp.broadcast_to(jnp.eye(3, dtype=dt), (nb + 1, 3, 3)),
        jnp.zeros((nb + 1, 3), dt),
        jnp.zeros((nb + 1, 6), dt),
        jnp.broadcast_to(_base_acceleration(model).astype(dt), (nb + 1, 6)),
    )
    xs = (
        jnp.arange(nb),
        jnp.asarray(parent),
        jnp.asarray(rev),
        model.axis.astype(dt),
        model.origin.astype(dt),
        model.rotation.astype(dt),
        model.mass.astype(dt),
        model.com.astype(dt),
        model.inertia.astype(dt),
        q.astype(dt),
        qd.astype(dt),
        qdd.astype(dt),
        jnp.zeros((nb, 6), dt) if f_ext is None else f_ext,
    )

    _, (S, p, f) = jax.lax.scan(_scan_outward, carry0, xs)
    F0 = jnp.concatenate([f, jnp.zeros((1, 6), dt)])
    F, _ = jax.lax.scan(_scan_inward, F0, (jnp.arange(nb), jnp.asarray(parent)), reverse=True)
    return F[:nb], S, p


def _scan_outward(carry, x):
    """One scan step of the outward pass for a one-coordinate body (kind traced)."""
    Rs, ps, Vs, As = carry
    i, k, is_rev, axis, origin, rotation, m, com, inertia, qi, qdi, qddi, fx = x
    R, p, s = joint_frame(Rs[k], ps[k], rotation, origin, axis, qi, is_rev)
    S = motion_axis(p, s, is_rev)
    V, A = motion_step(S, qdi, qddi, Vs[k], As[k])
    f = body_force(*world_inertia(m, com, inertia, R, p), V, A) - fx
    carry = (Rs.at[i].set(R), ps.at[i].set(p), Vs.at[i].set(V), As.at[i].set(A))
    return carry, (S, p, f)


def _scan_inward(F, x):
    """One scan step of the inward pass: f_k += f_i (slot k = nb is the world)."""
    i, k = x
    return F.at[k].set(_inward_step(F[k], F[i])), None


def _run_joints(model, ix, parent, rev, dt):
    """Per-body scan inputs of a run of one-coordinate bodies ix: (index, parent, revolute, axis,
    origin, rotation)."""
    return (
        jnp.asarray(ix),
        jnp.asarray(parent[ix]),
        jnp.asarray(rev[ix]),
        model.axis[ix].astype(dt),
        model.origin[ix].astype(dt),
        model.rotation[ix].astype(dt),
    )


def _segments(model: Model):
    """Body order cut into runs of one-coordinate bodies and single ball/free bodies."""
    segs = []
    for i, kind in enumerate(model.kinds):
        one = kind in ("revolute", "prismatic")
        if one and segs and segs[-1][0] == "run":
            segs[-1][1].append(i)
        else:
            segs.append(("run" if one else kind, [i]))
    return segs


def _transmitted_mixed(model: Model, q, qd, qdd, f_ext):
    """_transmitted for a large model with ball/free joints: each run of one-coordinate bodies
    is a lax.scan (the steps of :func:`_transmitted_scan`), each ball/free body one unrolled
    step between them (:func:`jaxkin.kinematics.multi_joint_frame`, the free joint's S-dot term
    of :func:`jaxkin.kinematics.body_motion`), all on one slot carry; then one inward scan.

    Returns:
        (f (nb, 6), S list of (6, nv_i), p (nb, 3)), as :func:`_transmitted`.
    """
    q = check_q(model, q)
    qd = check_v(model, qd, "qd")
    qdd = check_v(model, qdd, "qdd")
    nb = model.nb
    dt = jnp.result_type(q.dtype, model.origin.dtype)
    f_ext = _check_fext(model, f_ext, dt)
    q, qd, qdd = q.astype(dt), qd.astype(dt), qdd.astype(dt)
    parent = np.array([nb if k < 0 else k for k in model.parents], dtype=np.int32)
    rev = np.array([k == "revolute" for k in model.kinds], dtype=bool)
    fx_all = jnp.zeros((nb, 6), dt) if f_ext is None else f_ext
    carry = (
        jnp.broadcast_to(jnp.eye(3, dtype=dt), (nb + 1, 3, 3)),
        jnp.zeros((nb + 1, 3), dt),
        jnp.zeros((nb + 1, 6), dt),
        jnp.broadcast_to(_base_acceleration(model).astype(dt), (nb + 1, 6)),
    )
    F0 = jnp.zeros((nb + 1, 6), dt)
    S_all = [None] * nb
    for kind, idx in _segments(model):
        ix = np.asarray(idx)
        if kind == "run":
            qi = np.array([model.q_slice[i][0] for i in idx])
            vi = np.array([model.v_slice[i][0] for i in idx])
            xs = (
                *_run_joints(model, ix, parent, rev, dt),
                model.mass[ix].astype(dt),
                model.com[ix].astype(dt),
                model.inertia[ix].astype(dt),
                q[qi],
                qd[vi],
                qdd[vi],
                fx_all[ix],
            )
            carry, (S, _, f) = jax.lax.scan(_scan_outward, carry, xs)
            F0 = F0.at[ix].set(f)
            for j, i in enumerate(idx):
                S_all[i] = S[j][:, None]
            continue
        i = idx[0]
        k = int(parent[i])
        Rs, ps, Vs, As = carry
        a, b = model.q_slice[i]
        va, vb = model.v_slice[i]
        R, p, S = multi_joint_frame(
            kind, Rs[k], ps[k], model.rotation[i].astype(dt), model.origin[i].astype(dt), q[a:b]
        )
        vJ = S @ qd[va:vb]
        V = Vs[k] + vJ
        if kind == "free":
            vlin = S[:, :3] @ qd[va : va + 3]
            c = _crm(V, vJ - vlin) + _crm(Vs[k], vlin)
        else:
            c = _crm(V, vJ)
        A = As[k] + S @ qdd[va:vb] + c
        f = -fx_all[i]
        if not model.massless[i]:
            mi = model.mass[i].astype(dt)
            f = f + body_force(
                *world_inertia(mi, model.com[i].astype(dt), model.inertia[i].astype(dt), R, p),
                V,
                A,
            )
        F0 = F0.at[i].set(f)
        S_all[i] = S
        carry = (Rs.at[i].set(R), ps.at[i].set(p), Vs.at[i].set(V), As.at[i].set(A))
    F, _ = jax.lax.scan(_scan_inward, F0, (jnp.arange(nb), jnp.asarray(parent)), reverse=True)
    return F[:nb], S_all, carry[1][:nb]


def _crm(V, M):
    """V x M for spatial motion vectors [angular; linear]."""
    w, v = V[:3], V[3:]
    return jnp.concatenate([jnp.cross(w, M[:3]), jnp.cross(w, M[3:]) + jnp.cross(v, M[:3])])


# ----------------------------------------------------------------------------- vmap routing
# jax.vmap batches the one-state recursions above op by op: every 3-vector and 3x3 product
# becomes a small batched op, which XLA:CPU runs at ~1/20 of the rate of the column kernels of
# jaxkin.batched (gait chain, float64: 7.5e4 vs 1.5e6 states/s per core). rnea, joint_wrenches
# and mass_matrix therefore carry a batching rule (jax.custom_batching.custom_vmap) that hands a
# vmapped call to the batched kernel, and a JVP (jax.custom_jvp) that differentiates the
# one-state recursion, so jvp, grad and their vmaps take the reference path (custom_vmap has no
# reverse mode).
# Routing needs a concrete model (its numbers fold into the kernel); a traced model (a design
# being optimised, a model passed into jit) takes the generic batching, as before.

ROUTE_VMAP = True
"""Route ``jax.vmap`` of :func:`rnea`, :func:`joint_wrenches` and :func:`mass_matrix` (concrete
model, a batch of at least :data:`ROUTE_MIN_BATCH`) to :mod:`jaxkin.batched`. Read at trace time;
False restores the generic batching (tests and benchmarks compare the two)."""

ROUTE_MIN_BATCH = 16384
"""The smallest vmapped batch that is routed. The column kernel takes seconds to compile (gait
chain rnea ~5 s, the dm-control humanoid's mass matrix ~13-30 s, against 1-4 s for the generic
batching) and saves ~13 us per gait state, so a smaller batch evaluated once is faster the
generic way; a jitted function called many times gains at any size (lower this)."""


def _kernel_devices():
    """All local devices at the top level; one inside shard_map (its mesh is already in use)."""
    devs = jax.local_devices()
    if len(devs) > 1 and not jax.sharding.get_abstract_mesh().empty:
        devs = devs[:1]
    return devs


def _routable(model, *args) -> bool:
    """A concrete model, and arguments JAX can trace (anything else goes to the one-state
    function, whose entry checks name it)."""
    check_model(model)
    if not ROUTE_VMAP:
        return False
    if any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(model)):
        return False
    return all(_jax_value(x) for x in jax.tree_util.tree_leaves(args))


def _jax_value(x) -> bool:
    if isinstance(x, jax.Array):
        return True
    if isinstance(x, np.ndarray | np.generic):
        return x.dtype.kind in "biufc"
    return isinstance(x, bool | int | float | complex)


def _vmap_routed(plain, fast, model):
    """``plain(model, *args)`` (one state) whose vmap is ``fast(model, *batched)`` (batch first).

    Unbatched arguments are broadcast, every array is cast to ``plain``'s output dtype (what the
    one-state recursion computes in) and the kernel's output to it.
    """

    def one(*args):
        return plain(model, *args)

    routed = jax.custom_batching.custom_vmap(one)

    @routed.def_vmap
    def _rule(axis_size, in_batched, *args):
        if axis_size < ROUTE_MIN_BATCH:
            return jax.vmap(one, in_axes=_axes(in_batched))(*args), True
        per_state = [
            jax.tree_util.tree_map(
                lambda x, b: jax.ShapeDtypeStruct(
                    jnp.shape(x)[1:] if b else jnp.shape(x), jnp.result_type(x)
                ),
                a,
                ab,
            )
            for a, ab in zip(args, in_batched)
        ]
        dt = jax.eval_shape(one, *per_state).dtype

        def full(x, b):
            x = jnp.asarray(x, dt)
            return x if b else jnp.broadcast_to(x, (axis_size,) + x.shape)

        batched_args = [jax.tree_util.tree_map(full, a, ab) for a, ab in zip(args, in_batched)]
        out = fast(model, *batched_args)
        return out.astype(dt), True

    wrapped = jax.custom_jvp(routed)

    @wrapped.defjvp
    def _jvp(primals, tangents):
        return jax.jvp(one, primals, tangents)

    return wrapped


def _axes(in_batched):
    """vmap in_axes from custom_vmap's batched flags (batched arguments arrive batch first)."""
    return tuple(jax.tree_util.tree_map(lambda b: 0 if b else None, ab) for ab in in_batched)


def _rnea_batched(model, Q, QD, QDD, F=None):
    return batched.rnea(model, Q, QD, QDD, F, devices=_kernel_devices())


def _joint_wrenches_batched(model, Q, QD, QDD, F=None):
    return batched.joint_wrenches(model, Q, QD, QDD, F, devices=_kernel_devices())


def _mass_matrix_batched(model, Q):
    return batched.mass_matrix(model, Q, devices=_kernel_devices())


def rnea(model: Model, q, qd, qdd, f_ext=None):
    """Inverse dynamics by recursive Newton-Euler: tau = M(q) qdd + C(q, qd) qd + g(q) - J^T f_ext.

    Under ``jax.vmap``, with a model whose numbers are concrete (closed over, not a traced
    argument), the batch runs as :func:`jaxkin.batched.rnea` (see :data:`ROUTE_VMAP`): the same
    torques to round-off, ~20x the rate of the generic batching of this recursion.

    Args:
        model: the tree.
        q: (nq,) joint positions (rad, m; quaternions (w, x, y, z) for ball/free joints).
        qd, qdd: (nv,) joint velocities and accelerations (per s, per s^2; see
            :class:`jaxkin.Joint` for the ball/free conventions).
        f_ext: optional (nb, 6) external spatial forces on each body, [moment; force], world
            coordinates, moment about the world origin (N m, N).
    Returns:
        tau (nv,): joint torques (N m) / forces (N) (+ armature * qdd when the model has one).
    """
    if _routable(model, q, qd, qdd, f_ext):
        return _vmap_routed(_rnea, _rnea_batched, model)(q, qd, qdd, f_ext)
    return _rnea(model, q, qd, qdd, f_ext)


def _rnea(model: Model, q, qd, qdd, f_ext=None):
    """:func:`rnea` for one state (the reference recursion)."""
    if _use_planar(model, f_ext):
        n, _, _ = _planar_transmitted(model, q, qd, qdd)
        tau = n * jnp.asarray(model.axis_sign, n.dtype)  # the axis (0, +-1, 0) . moment
    else:
        f, S, _ = _transmitted(model, q, qd, qdd, f_ext)
        if model.simple:
            tau = jnp.sum(S * f, axis=1)
        else:
            tau = jnp.concatenate([S[i].T @ f[i] for i in range(model.nb)])
    if model.armature is not None:
        tau = tau + model.armature.astype(tau.dtype) * jnp.asarray(qdd, tau.dtype)
    return tau


def joint_wrenches(model: Model, q, qd, qdd, f_ext=None):
    """The full reaction wrench each joint transmits from its parent to its body.

    Args: as :func:`rnea`.
    Returns:
        (nb, 6) [moment; force], world coordinates, moment about each joint's origin (N m, N).
        Its projection on the joint's motion axis is the joint torque of :func:`rnea`.

    Under ``jax.vmap`` with a concrete model the batch runs as
    :func:`jaxkin.batched.joint_wrenches` (as :func:`rnea`, see :data:`ROUTE_VMAP`).
    """
    if _routable(model, q, qd, qdd, f_ext):
        return _vmap_routed(_joint_wrenches, _joint_wrenches_batched, model)(q, qd, qdd, f_ext)
    return _joint_wrenches(model, q, qd, qdd, f_ext)


def _joint_wrenches(model: Model, q, qd, qdd, f_ext=None):
    """:func:`joint_wrenches` for one state (the reference recursion)."""
    if _use_planar(model, f_ext):
        n, fx, fz = _planar_transmitted(model, q, qd, qdd)
        z = jnp.zeros_like(n)
        return jnp.stack([z, n, z, fx, z, fz], axis=1)
    f, _, p = _transmitted(model, q, qd, qdd, f_ext)
    n = f[:, :3] - jnp.cross(p, f[:, 3:])
    return jnp.concatenate([n, f[:, 3:]], axis=1)


def spatial_inertias(model: Model, q):
    """World-frame 6x6 spatial inertia of every body about the world origin, (nb, 6, 6)."""
    R, p = joint_frames(model, q)[:2]
    return jnp.stack(
        [_spatial_inertia(*_body_inertia_world(model, R, p, i)) for i in range(model.nb)]
    )


def mass_matrix(model: Model, q):
    """Joint-space inertia matrix by the composite-rigid-body algorithm.

    Args:
        model: the tree.
        q: (nb,) joint coordinates.
    Returns:
        M (nv, nv), symmetric positive definite when every joint moves mass (+ the armature
        on the diagonal when the model has one).

    Under ``jax.vmap`` with a concrete model the batch runs as :func:`jaxkin.batched.mass_matrix`
    (as :func:`rnea`, see :data:`ROUTE_VMAP`).
    """
    if _routable(model, q):
        return _vmap_routed(_mass_matrix, _mass_matrix_batched, model)(q)
    return _mass_matrix(model, q)


def _mass_matrix(model: Model, q):
    """:func:`mass_matrix` for one state (the reference CRBA)."""
    check_model(model)
    if not model.simple and model.nb > UNROLL_MAX_BODIES:
        M = _mass_matrix_scan(model, q)
    elif not model.simple:
        M = _mass_matrix_general(model, q)
    else:
        M = _mass_matrix_simple(model, q)
    if model.armature is not None:
        M = M + jnp.diag(model.armature.astype(M.dtype))
    return M


def _mass_matrix_general(model: Model, q):
    """CRBA with block columns: M[v_j, v_i] = S_j^T I^c_i S_i for j an ancestor of i."""
    Rs, ps, _, S = body_frames(model, q)
    R, p = jnp.stack(Rs), jnp.stack(ps)
    I = [_spatial_inertia(*_body_inertia_world(model, R, p, i)) for i in range(model.nb)]
    nb = model.nb
    for i in reversed(range(nb)):
        k = model.parents[i]
        if k >= 0:
            I[k] = I[k] + I[i]
    nvs = [S[i].shape[1] for i in range(nb)]
    blocks = [[jnp.zeros((nvs[i], nvs[j]), R.dtype) for j in range(nb)] for i in range(nb)]
    for i in range(nb):
        F = I[i] @ S[i]
        for j in model.ancestors(i):
            Bji = S[j].T @ F
            blocks[j][i] = Bji
            if j != i:
                blocks[i][j] = Bji.T
    return jnp.block(blocks)


def _scan_pose(carry, x):
    """One scan step of the pose pass for a one-coordinate body (kind traced): R, p, S."""
    Rs, ps = carry
    i, k, is_rev, axis, origin, rotation, qi = x
    R, p, s = joint_frame(Rs[k], ps[k], rotation, origin, axis, qi, is_rev)
    return (Rs.at[i].set(R), ps.at[i].set(p)), motion_axis(p, s, is_rev)


def _scan_composite(I, x):
    """One reverse scan step of the composite inertias: I_k += I_i (slot k = nb is the world)."""
    i, k = x
    return I.at[k].set(I[k] + I[i]), None


def _mass_matrix_scan(model: Model, q):
    """CRBA for a large model with ball/free joints, with no per-body unrolling beyond the
    ball/free bodies: the pose pass as lax.scans over the runs of one-coordinate bodies (the
    steps of :func:`_transmitted_mixed`), each ball/free body one
    :func:`jaxkin.kinematics.multi_joint_frame` between them; the composite inertias I^c_i
    (world origin, 6x6) by one reverse scan; then every entry at once,
    M[a, b] = S_a^T I^c_{body(b)} S_b for dof a on an ancestor of (or on) dof b's body, the
    transpose above, zero elsewhere (S_a: (nv, 6) world-frame motion subspaces per dof).

    Returns:
        M (nv, nv) without the armature (:func:`mass_matrix` adds it).
    """
    q = check_q(model, q)
    nb, nv = model.nb, model.nv
    dt = jnp.result_type(q.dtype, model.origin.dtype)
    q = q.astype(dt)
    parent = np.array([nb if k < 0 else k for k in model.parents], dtype=np.int32)
    rev = np.array([k == "revolute" for k in model.kinds], dtype=bool)
    carry = (
        jnp.broadcast_to(jnp.eye(3, dtype=dt), (nb + 1, 3, 3)),
        jnp.zeros((nb + 1, 3), dt),
    )
    S_parts = []
    for kind, idx in _segments(model):
        ix = np.asarray(idx)
        if kind == "run":
            qi = np.array([model.q_slice[i][0] for i in idx])
            xs = (*_run_joints(model, ix, parent, rev, dt), q[qi])
            carry, S = jax.lax.scan(_scan_pose, carry, xs)
            S_parts.append(S)
            continue
        i = idx[0]
        k = int(parent[i])
        Rs, ps = carry
        a, b = model.q_slice[i]
        R, p, S = multi_joint_frame(
            kind, Rs[k], ps[k], model.rotation[i].astype(dt), model.origin[i].astype(dt), q[a:b]
        )
        S_parts.append(S.T)
        carry = (Rs.at[i].set(R), ps.at[i].set(p))
    S = jnp.concatenate(S_parts)  # (nv, 6), dofs in body order = qvel order
    R, p = carry[0][:nb], carry[1][:nb]
    I = jax.vmap(lambda m, c, Ic, Ri, pi: _spatial_inertia(*world_inertia(m, c, Ic, Ri, pi)))(
        model.mass.astype(dt), model.com.astype(dt), model.inertia.astype(dt), R, p
    )
    I = jnp.concatenate([I, jnp.zeros((1, 6, 6), dt)])
    I, _ = jax.lax.scan(_scan_composite, I, (jnp.arange(nb), jnp.asarray(parent)), reverse=True)
    body = np.concatenate([np.full(b - a, i) for i, (a, b) in enumerate(model.v_slice)])
    anc = np.zeros((nb, nb), dtype=bool)  # anc[j, i]: body j is body i or one of its ancestors
    for i in range(nb):
        anc[list(model.ancestors(i)), i] = True
    # upper[a, b]: dof a's body is on the path from dof b's body to the root, a <= b (parents
    # precede their children, so that is the upper triangle); the rest mirrors it exactly
    upper = anc[body][:, body] & np.triu(np.ones((nv, nv), dtype=bool))
    F = jnp.einsum("bij,bj->bi", I[body], S)  # (nv, 6): I^c_{body(b)} S_b
    X = S @ F.T  # X[a, b] = S_a^T I^c_{body(b)} S_b
    return jnp.where(upper, X, jnp.where(upper.T, X.T, jnp.zeros((), dt)))


def _spatial_inertia(m, c, Ic):
    """6x6 spatial inertia about the world origin of a body (m, world COM c, I_c)."""
    cx = skew(c)
    top = jnp.concatenate([Ic + m * cx @ cx.T, m * cx], axis=1)
    bot = jnp.concatenate([m * cx.T, m * jnp.eye(3, dtype=c.dtype)], axis=1)
    return jnp.concatenate([top, bot], axis=0)


def _mass_matrix_simple(model: Model, q):
    q = check_q(model, q)
    R, p, s = joint_frames(model, q)
    S = motion_subspace(model, p, s)
    I = list(spatial_inertias(model, q))
    nb = model.nb
    for i in reversed(range(nb)):
        k = model.parents[i]
        if k >= 0:
            I[k] = I[k] + I[i]
    M = [[None] * nb for _ in range(nb)]
    zero = jnp.zeros((), R.dtype)
    for i in range(nb):
        F = I[i] @ S[i]
        for j in model.ancestors(i):
            M[i][j] = M[j][i] = jnp.dot(S[j], F)
    rows = [jnp.stack([zero if x is None else x for x in row]) for row in M]
    return jnp.stack(rows)


def gravity_torques(model: Model, q):
    """g(q) = rnea(q, 0, 0): the torques that hold the tree still against gravity."""
    q = check_q(model, q)
    if model.simple:
        z = jnp.zeros_like(q)
    else:
        z = jnp.zeros(model.nv, jnp.result_type(q.dtype, model.origin.dtype))
    return rnea(model, q, z, z)


def bias_torques(model: Model, q, qd):
    """C(q, qd) qd + g(q) = rnea(q, qd, 0)."""
    return rnea(model, q, qd, jnp.zeros_like(check_v(model, qd, "qd")))


def forward_dynamics(model: Model, q, qd, tau, f_ext=None):
    """qdd = M^{-1} (tau - C qd - g + J^T f_ext), by a Cholesky solve of the CRBA mass matrix."""
    check_model(model)
    check_q(model, q)
    qd, tau = check_v(model, qd, "qd"), check_v(model, tau, "tau")
    M = mass_matrix(model, q)
    b = rnea(model, q, qd, jnp.zeros_like(jnp.asarray(qd)), f_ext)
    L = jnp.linalg.cholesky(M)
    return jsl.cho_solve((L, True), jnp.asarray(tau) - b)


def kinetic_energy(model: Model, q, qd):
    """Kinetic energy (J) summed over bodies, from the body velocities (qd: (nv,)). The
    armature's rotor energy 0.5 sum(armature qd^2) is not included."""
    R, p, _, _, V, _ = body_motion(model, q, qd)
    T = jnp.zeros((), R.dtype)
    for i in range(model.nb):
        m, c, Ic = _body_inertia_world(model, R, p, i)
        w = V[i][:3]
        vc = V[i][3:] + jnp.cross(w, c)
        T = T + 0.5 * m * jnp.dot(vc, vc) + 0.5 * jnp.dot(w, Ic @ w)
    return T


def potential_energy(model: Model, q):
    """Gravitational potential energy (J), zero at the world origin: -sum m g . c."""
    R, p = joint_frames(model, q)[:2]
    U = jnp.zeros((), R.dtype)
    for i in range(model.nb):
        m, c, _ = _body_inertia_world(model, R, p, i)
        U = U - m * jnp.dot(model.gravity.astype(R.dtype), c)
    return U


def center_of_mass(model: Model, q):
    """(total mass, world COM (3,))."""
    R, p = joint_frames(model, q)[:2]
    mt = jnp.sum(model.mass)
    mc = sum(model.mass[i] * (p[i] + R[i] @ model.com[i]) for i in range(model.nb))
    return mt, mc / mt
