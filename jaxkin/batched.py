"""Structure-exploiting batched kernels: many states at once, as fast as XLA:CPU allows.

``jaxkin.rnea`` is the readable reference (world coordinates, spatial vectors at the world
origin, one state, ``jax.vmap`` at the edge). This module evaluates the same inverse dynamics on
a batch with the optimisations measured in PERFORMANCE.md:

1. **Scalar columns, folded at trace time.** Every quantity is a Python tuple of per-component
   columns (arrays over the batch). A model number that is concrete at trace time (a Model
   closed over, not passed as a traced argument) becomes a Python float, and products with an
   exact 0 or +-1 are folded away, so coordinate axes, identity placements, zero offsets and
   massless bodies cost nothing. Traced model numbers take the same code without folding.
2. **Body-frame recursion** (Craig's outward/inward iteration): a child's angular velocity and
   accelerations come from its parent's by one relative rotation, which is an elementary
   rotation for a coordinate axis (4 products), instead of world-frame 6-vectors at the origin.
3. **Batch-last chunks**: the batch-first input is cut into chunks of ``chunk`` states
   (``lax.map``), transposed in cache, and each chunk runs as straight-line column code.
4. **Both cores**: with several local devices (``XLA_FLAGS=--xla_force_host_platform_device_count=2``
   set by the entry point before JAX starts; the library never sets flags), the chunks are split
   over the devices with ``jax.shard_map``; with one device it runs there.
5. **Materialisation** between stages (see :func:`_stage_loop`): XLA:CPU otherwise duplicates
   shared producers into each of the outputs of a straight-line kernel.

The results equal ``jaxkin.rnea`` to round-off (tests: 1e-12 relative in float64).
:func:`mass_matrix` is the composite-rigid-body algorithm in the same style (columns, body
frames, chunks, devices; :func:`mass_matrix_columns`) and equals ``jaxkin.mass_matrix`` likewise.

Deviation from ARCHITECTURE.md ("no batch axis inside algorithms"): the functions here take a
leading batch axis by design; they are the fast path for sweeps and benchmarks. They do not call
``jax.jit``: wrap them (``jax.jit(lambda Q, QD, QDD: batched.rnea(model, Q, QD, QDD))``) and close
over the model so that its numbers fold.

References:
    J. J. Craig, Introduction to Robotics (2005), sec. 6.5 (iterative Newton-Euler).
    R. Featherstone, Rigid Body Dynamics Algorithms (2008), ch. 5.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from jaxkin.model import Model, check_model
from jaxkin.numerics import concrete as _concrete
from jaxkin.numerics import real_array, sincos

__all__ = [
    "rnea",
    "rnea_columns",
    "rnea_flop_count",
    "joint_wrenches",
    "mass_matrix",
    "mass_matrix_columns",
    "mass_matrix_flop_count",
    "local_mesh",
    "shard_batch",
]


# ----------------------------------------------------------------------------- folded scalars
# A "scalar" is a Python float (a constant known at trace time) or an array (a column over the
# batch, or a traced model number). The helpers fold exact zeros and ones and count the array
# operations they emit (the hand count of the algorithm as written, see rnea_flop_count).


class _Counter:
    def __init__(self):
        self.flops = 0
        self.sincos = 0


_COUNT: list[_Counter] = []


def _tick(n=1):
    if _COUNT:
        _COUNT[-1].flops += n


def _const(x):
    return isinstance(x, float)


def _add(a, b):
    if _const(a) and _const(b):
        return a + b
    if _const(a) and a == 0.0:
        return b
    if _const(b) and b == 0.0:
        return a
    _tick()
    return a + b


def _neg(a):
    if _const(a):
        return -a
    _tick()
    return -a


def _sub(a, b):
    if _const(a) and _const(b):
        return a - b
    if _const(b) and b == 0.0:
        return a
    if _const(a) and a == 0.0:
        return _neg(b)
    _tick()
    return a - b


def _mul(a, b):
    if _const(a) and _const(b):
        return a * b
    if (_const(a) and a == 0.0) or (_const(b) and b == 0.0):
        return 0.0
    if _const(a) and a == 1.0:
        return b
    if _const(b) and b == 1.0:
        return a
    if _const(a) and a == -1.0:
        return _neg(b)
    if _const(b) and b == -1.0:
        return _neg(a)
    _tick()
    return a * b


def _sum(terms):
    out = 0.0
    for t in terms:
        out = _add(out, t)
    return out


def _dot(a, b):
    return _sum(_mul(x, y) for x, y in zip(a, b))


def _vadd(a, b):
    return tuple(_add(x, y) for x, y in zip(a, b))


def _vsub(a, b):
    return tuple(_sub(x, y) for x, y in zip(a, b))


def _vscale(s, a):
    return tuple(_mul(s, x) for x in a)


def _cross(a, b):
    return (
        _sub(_mul(a[1], b[2]), _mul(a[2], b[1])),
        _sub(_mul(a[2], b[0]), _mul(a[0], b[2])),
        _sub(_mul(a[0], b[1]), _mul(a[1], b[0])),
    )


def _matvec(M, v):
    """M v, M a tuple of rows."""
    return tuple(_dot(row, v) for row in M)


def _matTvec(M, v):
    """M^T v."""
    return tuple(_dot((M[0][j], M[1][j], M[2][j]), v) for j in range(3))


def _matmul(A, B):
    return tuple(tuple(_dot(A[i], (B[0][j], B[1][j], B[2][j])) for j in range(3)) for i in range(3))


_ZERO3 = (0.0, 0.0, 0.0)
_EYE3 = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


def _leaf(x):
    """A model leaf as nested tuples of Python floats (concrete) or of 0-d arrays (traced)."""
    c = _concrete(x)
    if c is not None:
        return np.asarray(c, dtype=float).tolist()
    if x.ndim == 0:
        return x
    return [_leaf(x[i]) for i in range(x.shape[0])]


def _tuplify(x):
    if isinstance(x, list):
        return tuple(_tuplify(e) for e in x)
    return x


# ----------------------------------------------------------------------------- the kernel


def _elementary(code: int, sign: int, c, s):
    """Rot(sign * e_code, angle) from c = cos(angle), s = sin(angle)."""
    if sign < 0:
        s = _neg(s)
    ms = _neg(s)
    if code == 0:
        return ((1.0, 0.0, 0.0), (0.0, c, ms), (0.0, s, c))
    if code == 1:
        return ((c, 0.0, s), (0.0, 1.0, 0.0), (ms, 0.0, c))
    return ((c, ms, 0.0), (s, c, 0.0), (0.0, 0.0, 1.0))


def _rodrigues(a, c, s):
    """Rot(a, angle) = c I + s [a]x + (1 - c) a a^T, a a unit 3-vector of scalars."""
    omc = _sub(1.0, c)
    K = ((0.0, _neg(a[2]), a[1]), (a[2], 0.0, _neg(a[0])), (_neg(a[1]), a[0], 0.0))
    rows = []
    for i in range(3):
        row = []
        for j in range(3):
            e = _add(_mul(s, K[i][j]), _mul(omc, _mul(a[i], a[j])))
            if i == j:
                e = _add(e, c)
            row.append(e)
        rows.append(tuple(row))
    return tuple(rows)


# (cos, sin) of a joint angle: XLA's own jnp.cos / jnp.sin (False) or numerics.sincos (True: one
# range reduction and two polynomials). Measured on the gait chain (65536 states, 2 host devices,
# load 3.2, both settings interleaved twice): float64 8.4-8.7e5 -> 1.1-1.2e6 states/s, float32
# 1.2-1.5e6 -> 2.0-2.2e6; the torques are unchanged to 6e-13 N m against jk.rnea.
FAST_SINCOS = True


def _sincos(x):
    if _COUNT:
        _COUNT[-1].sincos += 1
    if FAST_SINCOS and not isinstance(x, float | int):
        s, c = sincos(x)
        return c, s
    return jnp.cos(x), jnp.sin(x)


def _direct(fn, inputs):
    return fn(inputs)


def _body_constants(model: Model):
    """Per-body constants as folded scalars: axis (body frame), origin, rotation, m, c, I_c."""
    leaves = {
        k: _tuplify(_leaf(getattr(model, k)))
        for k in ("axis", "origin", "rotation", "mass", "com", "inertia", "gravity")
    }
    leaves["armature"] = None if model.armature is None else _tuplify(_leaf(model.armature))
    axes = []
    for i in range(model.nb):
        code, sign = model.axis_code[i], model.axis_sign[i]
        if code >= 0:  # folded coordinate axis
            axes.append(tuple(float(sign) if j == code else 0.0 for j in range(3)))
        else:
            axes.append(leaves["axis"][i])
    leaves["axis"] = tuple(axes)
    return leaves


def _quat_matrix(quat):
    """Rq of a (w, x, y, z) quaternion of columns, normalised (as MuJoCo and
    :func:`jaxkin.spatial.quat_to_matrix`): rows of 2/|q|^2-scaled products, no square root."""
    w, x, y, z = quat
    n2 = _sum(_mul(e, e) for e in quat)
    if not _const(n2):
        _tick()
    s = 2.0 / n2
    xs, ys, zs = _mul(s, x), _mul(s, y), _mul(s, z)
    wx, wy, wz = _mul(w, xs), _mul(w, ys), _mul(w, zs)
    xx, xy, xz = _mul(x, xs), _mul(x, ys), _mul(x, zs)
    yy, yz, zz = _mul(y, ys), _mul(y, zs), _mul(z, zs)
    return (
        (_sub(1.0, _add(yy, zz)), _sub(xy, wz), _add(xz, wy)),
        (_add(xy, wz), _sub(1.0, _add(xx, zz)), _sub(yz, wx)),
        (_sub(xz, wy), _add(yz, wx), _sub(1.0, _add(xx, yy))),
    )


def _joint_transform(model: Model, K: dict, i: int, cs, qi, rq=None):
    """(E, P): body i's axes in its parent's frame (columns) and its origin there.

    ``cs``: (cos, sin) of a revolute joint; ``qi``: a prismatic joint's displacement or a free
    joint's translation (3 columns); ``rq``: a ball/free joint's quaternion rotation (rows).
    """
    ax = K["axis"][i]
    code, sign = model.axis_code[i], model.axis_sign[i]
    Rot = _EYE3 if model.rot_identity[i] else K["rotation"][i]
    kind = model.kinds[i]
    if kind == "revolute":
        c, s = cs
        Rj = _elementary(code, sign, c, s) if code >= 0 else _rodrigues(ax, c, s)
        E = Rj if model.rot_identity[i] else _matmul(Rot, Rj)
        P = K["origin"][i]
    elif kind == "prismatic":
        E = Rot
        P = _vadd(K["origin"][i], _vscale(qi, _matvec(Rot, ax)))
    else:  # ball / free: E = R_0 Rq; a free joint translates along the joint frame's axes
        E = rq if model.rot_identity[i] else _matmul(Rot, rq)
        P = K["origin"][i]
        if kind == "free":
            P = _vadd(P, qi if model.rot_identity[i] else _matvec(Rot, qi))
    return E, P


def _ranges(nb: int, group: int):
    return [tuple(range(i, min(nb, i + group))) for i in range(0, nb, group)]


# ----------------------------------------------------------------------------- entry checks
# shapes, dtypes and concrete Python values only: they run at trace time, so jit and vmap keep
# working and nothing extra compiles


def _length(x):
    """len(x) of a sequence or of an array's leading axis; None for anything else (no
    conversion: a list of tracers stays one)."""
    if x is None or isinstance(x, str | bytes):
        return None
    if hasattr(x, "ndim") and hasattr(x, "shape"):
        return None if x.ndim == 0 else x.shape[0]
    return len(x) if isinstance(x, list | tuple) else None


def _columns(x, name: str, n: int, shape=None, what: str = "nq"):
    """``x`` (a sequence of ``n`` columns: arrays of one common shape, or Python floats) as a
    list; int/bool columns become floats. ValueError naming ``name`` otherwise.

    ``shape``: the shape the columns must have (those of an argument checked before), or None.
    Returns (the list, the columns' common shape or None when all are Python floats)."""
    if _length(x) is None:
        raise ValueError(
            f"{name} must be a sequence of {what} = {n} arrays of one common shape, "
            f"got {type(x).__name__}"
        )
    if _length(x) != n:
        raise ValueError(
            f"{name} must be a sequence of {what} = {n} arrays of one common shape, got {len(x)}"
        )
    out = []
    for j, e in enumerate(x):
        if not isinstance(e, float):  # a Python float is a folded constant
            e = real_array(e, f"{name}[{j}]")
            if shape is None:
                shape = e.shape
            elif e.shape != shape:
                raise ValueError(
                    f"{name} must hold arrays of one common shape {shape} (that of q's columns), "
                    f"got {name}[{j}] of shape {e.shape}"
                )
        out.append(e)
    return out, shape


def _wrench_columns(f_ext, nb: int, shape):
    """f_ext as [nb][6] columns of ``shape``; ValueError naming f_ext otherwise."""
    want = f"a nested sequence [nb][6] = [{nb}][6] of arrays of the shape of q's columns"
    if _length(f_ext) is None:
        raise ValueError(f"f_ext must be None or {want}, got {type(f_ext).__name__}")
    if _length(f_ext) != nb:
        raise ValueError(f"f_ext must be None or {want}, got {_length(f_ext)} bodies")
    out = []
    for i, fi in enumerate(f_ext):
        if _length(fi) != 6:
            raise ValueError(f"f_ext must be None or {want}; f_ext[{i}] has no 6 entries")
        out.append(_columns(fi, f"f_ext[{i}]", 6, shape, "6")[0])
    return out


def _check_stage_group(stage, group):
    if stage is not None and not callable(stage):
        raise ValueError(f"stage must be None or a callable stage(fn, inputs), got {stage!r}")
    if group is not None:
        _check_positive(group=group)


def _check_dtype(dtype):
    """``dtype`` as a floating numpy dtype; ValueError naming ``dtype`` otherwise."""
    try:
        dt = np.dtype(dtype)
    except TypeError:
        dt = None
    if dt is None or not np.issubdtype(dt, np.floating):
        raise ValueError(f"dtype must be a floating dtype (e.g. jnp.float64), got {dtype!r}")
    return dt


def _devices(devices):
    """``devices`` as a list of JAX devices (default: all local ones); ValueError otherwise."""
    if devices is None:
        return list(jax.local_devices())
    if isinstance(devices, jax.Device):
        devices = [devices]
    if isinstance(devices, str | bytes) or not hasattr(devices, "__iter__"):
        raise ValueError(
            f"devices must be None or a non-empty sequence of jax devices, got {devices!r}"
        )
    devs = list(devices)
    if not devs or not all(isinstance(d, jax.Device) for d in devs):
        raise ValueError(
            f"devices must be None or a non-empty sequence of jax devices, got {devices!r}"
        )
    if len(set(devs)) != len(devs):
        raise ValueError(f"devices must be distinct, got {devs}")
    return devs


def _batch_array(model: Model, x, name: str, width: int, what: str, one: bool = False):
    """``x`` as a real (N, width) batch, or with ``one`` a (width,) state (integer input in the
    model's float dtype); ValueError naming ``name`` otherwise."""
    X = real_array(x, name)
    if one and (X.ndim != 1 or X.shape[0] != width):
        raise ValueError(
            f"{name} must have shape ({what},) = ({width},) as Q (one state), got {X.shape}"
        )
    if not one and (X.ndim != 2 or X.shape[1] != width):
        raise ValueError(
            f"{name} must have shape (N, {what}) = (N, {width}) (batch first) or ({what},) "
            f"(one state), got {X.shape}"
        )
    dt = jnp.asarray(x).dtype if isinstance(x, list | tuple) else jnp.result_type(x)
    if not jnp.issubdtype(dt, jnp.floating):
        X = X.astype(model.origin.dtype)
    return X


def _column_setup(model: Model, stage, group):
    """What both column kernels start from: (run, body constants, stage ranges, kinds, q and v
    slices, revolute bodies, ball/free bodies)."""
    nb, kinds = model.nb, model.kinds
    return (
        stage or _direct,
        _body_constants(model),
        _ranges(nb, group or nb),
        kinds,
        model.q_slice,
        model.v_slice,
        [i for i in range(nb) if kinds[i] == "revolute"],
        [i for i in range(nb) if kinds[i] in ("ball", "free")],
    )


def rnea_columns(
    model: Model,
    q,
    qd,
    qdd,
    f_ext=None,
    stage=None,
    group: int | None = None,
    wrenches: bool = False,
):
    """Inverse dynamics on columns: the same torques as :func:`jaxkin.rnea`, structure folded.

    Craig's iteration in body frames. Outward, for body i with parent k, relative rotation
    E_i (columns: body i's axes in k's frame) and origin P_i (in k's frame):
    w_i = E^T w_k (+ qd a), wd_i = E^T wd_k (+ E^T w_k x qd a + qdd a),
    a_i = E^T (wd_k x P + w_k x (w_k x P) + a_k) (+ 2 w_i x qd a + qdd a, prismatic),
    with a_root = -g. Body force, moments about the body origin: F = m (wd x c + w x (w x c) + a),
    N = I_c wd + w x I_c w + c x F. Inward: f_i = F + sum_j E_j f_j - f_ext,
    n_i = N + sum_j (E_j n_j + P_j x E_j f_j) - n_ext, tau_i = a . n_i (revolute) or
    a . f_i (prismatic).

    Ball and free joints (MuJoCo's qpos/qvel layout, see :class:`jaxkin.Joint`): E = R_0 Rq with
    Rq the rotation of the normalised quaternion; the joint's angular velocity u (body frame)
    takes the place of qd a: w_i = E^T w_k + u, wd_i = E^T wd_k + E^T w_k x u + du, and
    tau = n_i (3 moments about the body origin, body frame). A free joint first translates by
    t along the joint frame's axes (P = o + R_0 t, velocity R_0 dt in k's frame), so
    a_i = E^T (wd_k x P + w_k x (w_k x P) + a_k + 2 w_k x R_0 dt + R_0 ddt), and its first three
    torques are the force in the joint frame, Rq f_i. A model's armature adds armature * qdd.

    Args:
        model: the tree (concrete leaves fold at trace time; traced leaves work unfolded).
        q: a sequence of nq arrays of one common shape (e.g. (chunk,)), MuJoCo's qpos layout
            (nq = nb for a model of revolute and prismatic joints).
        qd, qdd: sequences of nv arrays of that shape (qvel layout).
        f_ext: None or a nested sequence [nb][6] of arrays, [moment about the world origin;
            force], world coordinates.
        stage: ``stage(fn, inputs) -> fn(inputs)``, called once per group of bodies in each
            pass; :func:`rnea` passes one that materialises the outputs (see
            :func:`_stage_loop`). Default: call ``fn`` directly.
        group: bodies per stage (default: all in one).
        wrenches: return each joint's full reaction wrench instead of the torques (see Returns).
    Returns:
        list of nv arrays (or Python floats where a torque folds to a constant): tau per
        velocity coordinate. With ``wrenches``: 6 nb columns, per body [n; f] of
        :func:`jaxkin.joint_wrenches` (world frame, moment about the joint's origin, which is
        the body origin: R_i N_i, R_i f_i, no armature).
    References:
        J. J. Craig, Introduction to Robotics (2005), eqs. (6.45)-(6.55).
    """
    check_model(model)
    nb = model.nb
    q, shape = _columns(q, "q", model.nq)
    qd, shape = _columns(qd, "qd", model.nv, shape, "nv")
    qdd, shape = _columns(qdd, "qdd", model.nv, shape, "nv")
    if f_ext is not None:
        f_ext = _wrench_columns(f_ext, nb, shape)
    _check_stage_group(stage, group)
    run, K, ranges, kinds, qs, vs, revolute, multi = _column_setup(model, stage, group)
    with_f = f_ext is not None
    pose = with_f or wrenches  # the bodies' world rotations and origins ride along

    def q_of(i):  # the coordinates one body's joint transform needs besides cos/sin and Rq
        a, b = qs[i]
        if kinds[i] == "prismatic":
            return q[a]
        if kinds[i] == "free":
            return tuple(q[a : a + 3])
        return None

    def v_of(x, i):  # a body's velocity columns: one array, or a tuple of 3 / 6
        a, b = vs[i]
        return x[a] if b == a + 1 else tuple(x[a:b])

    def quat(i):
        a, b = qs[i]
        return tuple(q[b - 4 : b])

    cs_list = run(lambda qs_: [_sincos(x) for x in qs_], [q[qs[i][0]] for i in revolute])
    CS = dict(zip(revolute, cs_list))
    RQ = {}
    if multi:
        rq_list = run(lambda qq: [_quat_matrix(x) for x in qq], [quat(i) for i in multi])
        RQ = dict(zip(multi, rq_list))
    translated = [i for i in range(nb) if kinds[i] in ("prismatic", "free")]

    a_root = tuple(_neg(g) for g in K["gravity"])
    # state[i] = (w, wd, a[, Rw, pw]) in body i's frame; force[i] = (F, N) about body i's origin
    state, force = {}, {}
    for rng_ in ranges:
        needed = sorted({model.parents[i] for i in rng_ if model.parents[i] >= 0} - set(rng_))
        inputs = {
            "parent": {k: state[k] for k in needed},
            "cs": {i: CS[i] for i in rng_ if i in CS},
            "rq": {i: RQ[i] for i in rng_ if i in RQ},
            "q": {i: q_of(i) for i in rng_ if i in translated},
            "qd": {i: v_of(qd, i) for i in rng_},
            "qdd": {i: v_of(qdd, i) for i in rng_},
            "fext": {i: tuple(f_ext[i]) for i in rng_} if with_f else {},
        }

        def outward(inp, rng_=rng_):
            st = dict(inp["parent"])
            out_state = {}
            for i in rng_:
                k = model.parents[i]
                if k < 0:
                    w_k, wd_k, a_k = _ZERO3, _ZERO3, a_root
                    R_k, p_k = _EYE3, _ZERO3
                else:
                    w_k, wd_k, a_k = st[k][:3]
                    R_k, p_k = st[k][3:] if pose else (None, None)
                ax = K["axis"][i]
                E, P = _joint_transform(
                    model, K, i, inp["cs"].get(i), inp["q"].get(i), inp["rq"].get(i)
                )
                # outward: eqs. (6.45)-(6.47) revolute, (6.49)-(6.51) prismatic
                w_in = _matTvec(E, w_k)
                wd_in = _matTvec(E, wd_k)
                lin = _vadd(_vadd(_cross(wd_k, P), _cross(w_k, _cross(w_k, P))), a_k)
                qd_i, qdd_i = inp["qd"][i], inp["qdd"][i]
                kind = kinds[i]
                if kind == "free":
                    # the translation rates, in k's frame: Coriolis 2 w_k x v and the rate R_0 ddt
                    Rot = _EYE3 if model.rot_identity[i] else K["rotation"][i]
                    v_t, a_t = _matvec(Rot, qd_i[:3]), _matvec(Rot, qdd_i[:3])
                    lin = _vadd(lin, _vadd(_vscale(2.0, _cross(w_k, v_t)), a_t))
                    qd_i, qdd_i = qd_i[3:], qdd_i[3:]
                a_i = _matTvec(E, lin)
                if kind == "revolute":
                    wJ = _vscale(qd_i, ax)
                    w_i = _vadd(w_in, wJ)
                    wd_i = _vadd(_vadd(wd_in, _cross(w_in, wJ)), _vscale(qdd_i, ax))
                elif kind == "prismatic":
                    w_i, wd_i = w_in, wd_in
                    dJ = _vscale(qd_i, ax)
                    a_i = _vadd(a_i, _vadd(_vscale(2.0, _cross(w_i, dJ)), _vscale(qdd_i, ax)))
                else:  # ball / free rotation: the body-frame angular velocity qd_i
                    w_i = _vadd(w_in, qd_i)
                    wd_i = _vadd(_vadd(wd_in, _cross(w_in, qd_i)), qdd_i)
                s_i = (w_i, wd_i, a_i)
                if pose:
                    R_i = E if k < 0 else _matmul(R_k, E)
                    p_i = P if k < 0 else _vadd(p_k, _matvec(R_k, P))
                    s_i = s_i + (R_i, p_i)
                st[i] = out_state[i] = s_i
            return out_state

        def body_forces(inp, rng_=rng_):
            out_force = {}
            for i in rng_:
                s_i = inp["state"][i]
                w_i, wd_i, a_i = s_i[:3]
                if model.massless[i]:
                    F_i, N_i = _ZERO3, _ZERO3
                else:
                    # eqs. (6.48)/(6.52)-(6.53), moment about the body origin
                    c_i, I_c = K["com"][i], K["inertia"][i]
                    a_c = _vadd(_vadd(_cross(wd_i, c_i), _cross(w_i, _cross(w_i, c_i))), a_i)
                    F_i = _vscale(K["mass"][i], a_c)
                    N_i = _vadd(_matvec(I_c, wd_i), _cross(w_i, _matvec(I_c, w_i)))
                    N_i = _vadd(N_i, _cross(c_i, F_i))
                if with_f:
                    # world wrench about the world origin -> body frame, about the body origin
                    fe = inp["fext"][i]
                    n_O, F_w = fe[:3], fe[3:]
                    R_i, p_i = s_i[3], s_i[4]
                    F_i = _vsub(F_i, _matTvec(R_i, F_w))
                    N_i = _vsub(N_i, _matTvec(R_i, _vsub(n_O, _cross(p_i, F_w))))
                out_force[i] = (F_i, N_i)
            return out_force

        o_state = run(outward, inputs)
        state.update(o_state)
        # a separate stage: the body forces read the materialised kinematics
        if with_f or not all(model.massless[i] for i in rng_):
            f_in = {"state": {i: o_state[i] for i in rng_}, "fext": inputs["fext"]}
            force.update(run(body_forces, f_in))
        else:
            force.update({i: (_ZERO3, _ZERO3) for i in rng_})

    # inward: eqs. (6.54)-(6.55); pend[k] = sum over processed children of (E f, E n + P x E f)
    tau, pend = {}, {}
    for rng_ in reversed(ranges):
        outside = sorted({model.parents[i] for i in rng_ if model.parents[i] >= 0} - set(rng_))
        inputs = {
            "force": {i: force[i] for i in rng_},
            "pend": {k: pend[k] for k in list(rng_) + outside if k in pend},
            "cs": {i: CS[i] for i in rng_ if i in CS},
            "rq": {i: RQ[i] for i in rng_ if i in RQ},
            "q": {i: q_of(i) for i in rng_ if i in translated},
            "R": {i: state[i][3] for i in rng_} if wrenches else {},
        }

        def inward(inp, rng_=rng_, outside=outside):
            acc = {i: inp["force"][i] for i in rng_}
            for k, v in inp["pend"].items():
                if k in acc:
                    acc[k] = (_vadd(acc[k][0], v[0]), _vadd(acc[k][1], v[1]))
            up = {k: inp["pend"][k] for k in outside if k in inp["pend"]}
            t_out = {}
            for i in reversed(rng_):
                F_i, N_i = acc[i]
                ax = K["axis"][i]
                kind = kinds[i]
                if wrenches:
                    R_i = inp["R"][i]
                    t_out[i] = _matvec(R_i, N_i) + _matvec(R_i, F_i)
                elif kind == "revolute":
                    t_out[i] = (_dot(ax, N_i),)
                elif kind == "prismatic":
                    t_out[i] = (_dot(ax, F_i),)
                elif kind == "ball":
                    t_out[i] = N_i
                else:  # free: the force in the joint frame, then the body-frame moment
                    t_out[i] = _matvec(inp["rq"][i], F_i) + N_i
                k = model.parents[i]
                if k < 0:
                    continue
                E, P = _joint_transform(
                    model, K, i, inp["cs"].get(i), inp["q"].get(i), inp["rq"].get(i)
                )
                fk = _matvec(E, F_i)
                nk = _vadd(_matvec(E, N_i), _cross(P, fk))
                tgt = acc if k in acc else up
                if k in tgt:
                    tgt[k] = (_vadd(tgt[k][0], fk), _vadd(tgt[k][1], nk))
                else:
                    tgt[k] = (fk, nk)
            return t_out, up

        t_out, up = run(inward, inputs)
        tau.update(t_out)
        pend.update(up)
    out = [t for i in range(nb) for t in tau[i]]
    if wrenches:
        return out
    arm = K["armature"]
    if arm is not None:  # rotor inertia: + armature * qdd (MuJoCo's dof_armature)
        out = [_add(t, _mul(arm[j], qdd[j])) for j, t in enumerate(out)]
    return out


def rnea_flop_count(model: Model, dtype=jnp.float64) -> dict:
    """The arithmetic :func:`rnea_columns` emits per state for ``model`` (trace-time count).

    Returns:
        {"flops": adds + subtracts + negations + products on columns, "sincos": sin/cos pairs}.
    """
    check_model(model)
    dtype = _check_dtype(dtype)
    counter = _Counter()
    _COUNT.append(counter)
    try:

        def f(q, qd, qdd):
            tau = rnea_columns(model, list(q), list(qd), list(qdd))
            return jnp.stack([jnp.broadcast_to(jnp.asarray(t, dtype), (1,)) for t in tau])

        zq = jax.ShapeDtypeStruct((model.nq, 1), dtype)
        zv = jax.ShapeDtypeStruct((model.nv, 1), dtype)
        jax.eval_shape(f, zq, zv, zv)
    finally:
        _COUNT.pop()
    return {"flops": counter.flops, "sincos": counter.sincos}


# ----------------------------------------------------------------------------- mass matrix


def _sym(xx, xy, xz, yy, yz, zz):
    """A symmetric 3x3 matrix as rows that share their mirrored entries."""
    return ((xx, xy, xz), (xy, yy, yz), (xz, yz, zz))


def _sym_add(A, B):
    return _sym(*(_add(A[i][j], B[i][j]) for i, j in _UPPER))


_UPPER = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def _sym_rotate(E, I):
    """E I E^T for a symmetric I: the upper triangle only (the lower one is the same entries)."""
    A = _matmul(E, I)
    return _sym(*(_dot(A[i], E[j]) for i, j in _UPPER))


def _own_inertia(K, model: Model, i: int):
    """Body i's (m, h = m c, I_o): mass, first moment and rotational inertia about the body
    origin, body frame (I_o = I_c + m (|c|^2 1 - c c^T))."""
    if model.massless[i]:
        return 0.0, _ZERO3, _sym(*(0.0,) * 6)
    m, c, Ic = K["mass"][i], K["com"][i], K["inertia"][i]
    h = _vscale(m, c)
    cc = _dot(c, c)
    I_o = []
    for a, b in _UPPER:
        e = _sub(_mul(cc, m) if a == b else 0.0, _mul(h[a], c[b]))
        I_o.append(_add(Ic[a][b], e))
    return m, h, _sym(*I_o)


def _composite_to_parent(E, P, m, h, I):
    """A composite inertia (m, h, I about the body origin, body frame) in its parent's frame,
    about the parent's origin: h' = E h + m P, I' = E I E^T + 2 (P . g) 1 - (g P^T + P g^T)
    with g = E h + m P / 2 (the parallel-axis terms of the moved first moment)."""
    h_r = _matvec(E, h)
    mP = _vscale(m, P)
    g = _vadd(h_r, _vscale(0.5, mP))
    h_p = _vadd(h_r, mP)
    pg2 = _mul(2.0, _dot(P, g))
    rot = _sym_rotate(E, I)
    out = []
    for a, b in _UPPER:
        e = _add(_mul(g[a], P[b]), _mul(P[a], g[b]))
        if a == b:
            e = _sub(pg2, e)
        else:
            e = _neg(e)
        out.append(_add(rot[a][b], e))
    return h_p, _sym(*out)


def _motion_columns(model: Model, K: dict, i: int, rq):
    """Body i's motion subspace in its own frame: a list of (angular, linear) per velocity
    coordinate (MuJoCo's qvel order; a free joint's linear velocity in the joint frame: the
    body-frame linear axes are the rows of Rq, i.e. Rq^T e_a)."""
    kind = model.kinds[i]
    ax = K["axis"][i]
    if kind == "revolute":
        return [(ax, _ZERO3)]
    if kind == "prismatic":
        return [(_ZERO3, ax)]
    unit = [tuple(1.0 if j == a else 0.0 for j in range(3)) for a in range(3)]
    ang = [(u, _ZERO3) for u in unit]
    if kind == "ball":
        return ang
    return [(_ZERO3, rq[a]) for a in range(3)] + ang


def _momentum(m, h, I, w, v):
    """The spatial force (f, n about the origin) of inertia (m, h, I) moving with (w, v):
    f = m v + w x h, n = I w + h x v."""
    f = _vadd(_vscale(m, v), _cross(w, h))
    n = _vadd(_matvec(I, w), _cross(h, v))
    return f, n


def _project(model: Model, K: dict, i: int, rq, f, n, r: int):
    """Row r of S_i^T (f, n): the generalised force of body i's coordinate r (as rnea_columns'
    tau: a . n revolute, a . f prismatic, n ball, (Rq f, n) free)."""
    kind = model.kinds[i]
    if kind == "revolute":
        return _dot(K["axis"][i], n)
    if kind == "prismatic":
        return _dot(K["axis"][i], f)
    if kind == "ball":
        return n[r]
    return _dot(rq[r], f) if r < 3 else n[r - 3]


def mass_matrix_columns(model: Model, q, stage=None, group: int | None = None):
    """The joint-space inertia matrix on columns: :func:`jaxkin.mass_matrix`, structure folded.

    The composite-rigid-body algorithm in body frames, one inward pass (leaf to root). Body i's
    composite inertia, about its origin in its frame, is (m, h, I) = its own (m, m c,
    I_c + m (|c|^2 1 - c c^T)) plus its children's moved into its frame
    (h' = E h + m P, I' = E I E^T + 2 (P . g) 1 - g P^T - P g^T, g = E h + m P / 2). Each of its
    velocity coordinates b (motion axis (w_b, v_b) in body i's frame) starts the force column
    F_b = (m v_b + w_b x h, I w_b + h x v_b); every column present at body j (its own and those
    passed up from its subtree) gives M[a, b] = S_a^T F_b for j's coordinates a, then moves to
    the parent as RNEA's inward forces do (f_k = E f, n_k = E n + P x f_k). The entries with
    a <= b are computed, the others mirrored (M is exactly symmetric); a model's armature adds to
    the diagonal.

    Args:
        model: the tree (concrete leaves fold; traced leaves work unfolded).
        q: a sequence of nq arrays of one common shape (qpos layout).
        stage, group: as :func:`rnea_columns`.
    Returns:
        nv lists of nv entries (arrays, or Python floats where an entry folds to a constant).
    References:
        R. Featherstone, Rigid Body Dynamics Algorithms (2008), sec. 6.2 (CRBA).
    """
    check_model(model)
    nb, nv = model.nb, model.nv
    q, _ = _columns(q, "q", model.nq)
    _check_stage_group(stage, group)
    run, K, ranges, kinds, qs, vs, revolute, multi = _column_setup(model, stage, group)
    translated = [i for i in range(nb) if kinds[i] in ("prismatic", "free")]

    def q_of(i):
        a, _ = qs[i]
        return q[a] if kinds[i] == "prismatic" else tuple(q[a : a + 3])

    cs_list = run(lambda x: [_sincos(e) for e in x], [q[qs[i][0]] for i in revolute])
    CS = dict(zip(revolute, cs_list))
    RQ = {}
    if multi:
        quats = [tuple(q[qs[i][1] - 4 : qs[i][1]]) for i in multi]
        RQ = dict(zip(multi, run(lambda x: [_quat_matrix(e) for e in x], quats)))
    # the composite masses do not depend on q: trace-time sums (Python floats when concrete)
    m_c = [_own_inertia(K, model, i)[0] for i in range(nb)]
    for i in reversed(range(nb)):
        if model.parents[i] >= 0:
            m_c[model.parents[i]] = _add(m_c[model.parents[i]], m_c[i])

    # pend[k]: the (h, I) and force columns {b: (f, n)} that body k's children moved into k's frame
    pend: dict = {}
    M: dict = {}
    for rng_ in reversed(ranges):
        inputs = {
            "pend": {k: pend[k] for k in list(rng_) if k in pend},
            "cs": {i: CS[i] for i in rng_ if i in CS},
            "rq": {i: RQ[i] for i in rng_ if i in RQ},
            "q": {i: q_of(i) for i in rng_ if i in translated},
        }

        def inward(inp, rng_=rng_):
            acc = {k: list(v) for k, v in inp["pend"].items()}
            entries, up = {}, {}
            for i in reversed(rng_):
                _, h, I = _own_inertia(K, model, i)
                cols = {}
                for h_j, I_j, cols_j in acc.get(i, ()):
                    h, I = _vadd(h, h_j), _sym_add(I, I_j)
                    cols.update(cols_j)
                m = m_c[i]
                rq = inp["rq"].get(i)
                a0, _ = vs[i]
                own = {}
                for r, (w, v) in enumerate(_motion_columns(model, K, i, rq)):
                    own[a0 + r] = _momentum(m, h, I, w, v)
                nvi = vs[i][1] - a0
                for b, (f, n) in own.items():  # the diagonal block: rows a <= b
                    for r in range(b - a0 + 1):
                        entries[(a0 + r, b)] = _project(model, K, i, rq, f, n, r)
                for b, (f, n) in cols.items():  # the columns of i's descendants: a < b
                    for r in range(nvi):
                        entries[(a0 + r, b)] = _project(model, K, i, rq, f, n, r)
                cols.update(own)
                k = model.parents[i]
                if k < 0:
                    continue
                E, P = _joint_transform(
                    model, K, i, inp["cs"].get(i), inp["q"].get(i), inp["rq"].get(i)
                )
                moved = {}
                for b, (f, n) in cols.items():
                    fk = _matvec(E, f)
                    moved[b] = (fk, _vadd(_matvec(E, n), _cross(P, fk)))
                h_k, I_k = _composite_to_parent(E, P, m, h, I)
                tgt = acc if k in rng_ else up
                tgt.setdefault(k, []).append((h_k, I_k, moved))
            return entries, up

        entries, up = run(inward, inputs)
        M.update(entries)
        for k, v in up.items():
            pend.setdefault(k, []).extend(v)
    arm = K["armature"]
    out = [[0.0] * nv for _ in range(nv)]
    for (a, b), t in M.items():
        if a == b and arm is not None:
            t = _add(t, arm[a])
        out[a][b] = out[b][a] = t
    return out


def mass_matrix_flop_count(model: Model, dtype=jnp.float64) -> dict:
    """The arithmetic :func:`mass_matrix_columns` emits per state (as :func:`rnea_flop_count`)."""
    check_model(model)
    dtype = _check_dtype(dtype)
    counter = _Counter()
    _COUNT.append(counter)
    try:

        def f(q):
            M = mass_matrix_columns(model, list(q))
            return jnp.stack([jnp.broadcast_to(jnp.asarray(t, dtype), (1,)) for r in M for t in r])

        jax.eval_shape(f, jax.ShapeDtypeStruct((model.nq, 1), dtype))
    finally:
        _COUNT.pop()
    return {"flops": counter.flops, "sincos": counter.sincos}


# ----------------------------------------------------------------------------- batching


def _stage_loop(n_sub: int):
    """A ``stage(fn, inputs)`` that materialises ``fn``'s outputs: XLA:CPU cannot fuse through it.

    XLA:CPU fuses every output of a straight-line kernel with its whole producer graph, so a
    15-output RNEA ran ~10x its arithmetic (PERFORMANCE.md, item 1); ``optimization_barrier`` is
    removed on CPU and JAX forwards an identity scan. Here each stage does its real work inside a
    ``lax.map`` over ``n_sub`` sub-blocks of the columns: the loop's outputs are buffers, so the
    next stage reads them instead of recomputing them. Python-float outputs (folded constants)
    stay constants; 0-d inputs (traced model numbers) are closed over.
    """

    def stage(fn, inputs):
        leaves, treedef = jax.tree_util.tree_flatten(inputs)
        cols = [j for j, x in enumerate(leaves) if not _const(x) and jnp.ndim(x) >= 1]
        if not cols:
            return fn(inputs)
        n = leaves[cols[0]].shape[0]
        if n % n_sub:
            return fn(inputs)
        X = jnp.stack([leaves[j] for j in cols])  # (K, n)
        X = X.reshape(len(cols), n_sub, n // n_sub).transpose(1, 0, 2)
        meta = {}

        def body(blk):
            lv = list(leaves)
            for r, j in enumerate(cols):
                lv[j] = blk[r]
            out = fn(jax.tree_util.tree_unflatten(treedef, lv))
            ol, otd = jax.tree_util.tree_flatten(out)
            meta["treedef"], meta["leaves"] = otd, ol
            arr = [x for x in ol if not _const(x)]
            if not arr:
                return jnp.zeros((0, blk.shape[1]), blk.dtype)
            return jnp.stack([jnp.broadcast_to(x, blk.shape[1:]).astype(blk.dtype) for x in arr])

        Y = lax.map(body, X)  # (n_sub, K_out, n / n_sub)
        Y = Y.transpose(1, 0, 2).reshape(Y.shape[1], n)
        ol, r = list(meta["leaves"]), 0
        for j, x in enumerate(ol):
            if not _const(x):
                ol[j] = Y[r]
                r += 1
        return jax.tree_util.tree_unflatten(meta["treedef"], ol)

    return stage


def _chunk_kernel(model: Model, with_fext: bool, group: int, n_sub: int, wrenches=False):
    nb = model.nb
    stage = _stage_loop(n_sub) if n_sub > 1 else None

    def kernel(Qc, QDc, QDDc, Fc):
        # (chunk, nq / nv) -> (nq / nv, chunk): transpose in cache
        q, qd, qdd = (list(jnp.transpose(X)) for X in (Qc, QDc, QDDc))
        fe = None
        if with_fext:
            Ft = jnp.transpose(Fc, (1, 2, 0))  # (nb, 6, chunk)
            fe = [[Ft[i, j] for j in range(6)] for i in range(nb)]
        tau = rnea_columns(model, q, qd, qdd, fe, stage=stage, group=group, wrenches=wrenches)
        tau = [jnp.broadcast_to(jnp.asarray(t, Qc.dtype), Qc.shape[:1]) for t in tau]
        out = jnp.stack(tau, axis=1)  # (chunk, nv), or (chunk, 6 nb) wrenches
        return out.reshape(Qc.shape[0], nb, 6) if wrenches else out

    return kernel


def local_mesh(devices=None):
    """A 1-D mesh ``("batch",)`` over ``devices`` (default: all local devices)."""
    devs = _devices(devices)
    return jax.sharding.Mesh(np.array(devs), ("batch",))


def shard_batch(x, devices=None):
    """Place ``x`` with its leading (batch) axis split over ``devices`` (what :func:`rnea` uses).

    Raises:
        ValueError: ``x`` not a numeric array with a leading axis whose length the number of
            devices divides; ``devices`` not None or a non-empty sequence of jax devices.
    """
    devs = _devices(devices)
    try:
        if x is None or isinstance(x, str | bytes):
            dt = None
        else:
            dt = jnp.asarray(x).dtype if isinstance(x, list | tuple) else jnp.result_type(x)
    except (TypeError, ValueError):
        dt = None
    if dt is None or not (jnp.issubdtype(dt, jnp.number) or jnp.issubdtype(dt, jnp.bool_)):
        raise ValueError(f"x must be a numeric array (batch first), got {type(x).__name__}")
    if np.ndim(x) < 1 or np.shape(x)[0] % len(devs):
        raise ValueError(
            f"x must have a leading batch axis whose length the {len(devs)} device(s) divide, "
            f"got shape {np.shape(x)}"
        )
    mesh = local_mesh(devs)
    spec = jax.sharding.PartitionSpec("batch")
    return jax.device_put(x, jax.sharding.NamedSharding(mesh, spec))


def rnea(
    model: Model,
    Q,
    QD,
    QDD,
    f_ext=None,
    chunk: int = 1024,
    devices=None,
    group: int = 1,
    n_sub: int = 2,
):
    """Batched inverse dynamics: ``jax.vmap(jaxkin.rnea)`` to round-off, several times faster.

    Args:
        model: the tree; close over it (do not pass it traced) so that its numbers fold.
        Q: (N, nq) joint positions (batch first; MuJoCo's qpos layout, quaternions (w, x, y, z)
            for ball/free joints, nq = nb for revolute/prismatic models), or (nq,): one state,
            for a controller or an interactive tool calling a jitted function once per step
            (the recursion on scalars, no chunks or stages: gait chain 32-38 us per awaited
            call, 9-13 us queued, against 106-146 us for ``jax.jit(jaxkin.rnea)``, at ~2 s of
            compile against ~0.5 s).
        QD, QDD: (N, nv) joint velocities and accelerations (qvel layout, see
            :class:`jaxkin.Joint`); (nv,) with a one-state Q.
        f_ext: None or (N, nb, 6) external spatial forces [moment about the world origin; force],
            world coordinates; (nb, 6) with a one-state Q.
        chunk: states per chunk (the batch is processed ``chunk`` states at a time, batch-last
            inside; ~1000 keeps temporaries in cache).
        devices: the local devices to split the batch over (default: all; one works too).
        group: bodies per materialised stage (1: every body's outputs are buffers; larger
            groups fuse more and duplicate more, see :func:`_stage_loop`).
        n_sub: sub-blocks per stage loop (>= 2 keeps the loop; 1 disables materialisation).
    Returns:
        tau (N, nv) (+ armature * qdd when the model has one, as :func:`jaxkin.rnea`); (nv,)
        for one state.
    Raises:
        ValueError: a model that is not a :class:`jaxkin.Model`; Q, QD, QDD or f_ext not real
            arrays of the shapes above (integer input runs in the model's float dtype); a
            chunk, group or n_sub that is not a positive integer; devices not None or a
            non-empty sequence of jax devices.
    """
    return _inverse(model, Q, QD, QDD, f_ext, chunk, devices, group, n_sub, False)


def joint_wrenches(
    model: Model,
    Q,
    QD,
    QDD,
    f_ext=None,
    chunk: int = 1024,
    devices=None,
    group: int = 1,
    n_sub: int = 2,
):
    """Batched joint reaction wrenches: ``jax.vmap(jaxkin.joint_wrenches)`` to round-off.

    The inward pass of :func:`rnea` keeps each joint's whole wrench instead of its projection.

    Args: as :func:`rnea`.
    Returns:
        (N, nb, 6) [moment about each joint's origin; force], world coordinates (N m, N);
        (nb, 6) for one state.
    Raises:
        ValueError: as :func:`rnea`.
    """
    return _inverse(model, Q, QD, QDD, f_ext, chunk, devices, group, n_sub, True)


def _inverse(model, Q, QD, QDD, f_ext, chunk, devices, group, n_sub, wrenches):
    check_model(model)
    nb, nq, nv = model.nb, model.nq, model.nv
    if np.ndim(Q) == 1:
        return _one_state(model, Q, QD, QDD, f_ext, chunk, devices, group, n_sub, wrenches)
    Q = _batch_array(model, Q, "Q", nq, "nq")
    QD = _batch_array(model, QD, "QD", nv, "nv")
    QDD = _batch_array(model, QDD, "QDD", nv, "nv")
    dtype = jnp.result_type(Q, QD, QDD)
    n = Q.shape[0]
    if QD.shape[0] != n or QDD.shape[0] != n:
        raise ValueError(
            f"Q, QD, QDD must share the batch size, got {Q.shape, QD.shape, QDD.shape}"
        )
    if f_ext is not None:
        f_ext = real_array(f_ext, "f_ext").astype(dtype)
        if f_ext.shape != (n, nb, 6):
            raise ValueError(
                f"f_ext must have shape ({n}, {nb}, 6) [moment about the world origin; force], "
                f"got {f_ext.shape}"
            )
    _check_positive(chunk=chunk, group=group, n_sub=n_sub)
    devices = _devices(devices)
    kernel = _chunk_kernel(model, f_ext is not None, group, n_sub, wrenches)
    args = [Q, QD, QDD] + ([f_ext] if f_ext is not None else [])

    def body(c):
        return kernel(c[0], c[1], c[2], c[3] if len(c) > 3 else None)

    return _map_batch(model, body, [X.astype(dtype) for X in args], devices, chunk, n_sub)


def _one_state(model, q, qd, qdd, f_ext, chunk, devices, group, n_sub, wrenches):
    """One state: the column recursion on scalars, without chunks, devices or stages (XLA
    fuses it into 27 kernels for the gait chain: see :func:`rnea`'s ``Q``)."""
    nb, nq, nv = model.nb, model.nq, model.nv
    q = _batch_array(model, q, "Q", nq, "nq", one=True)
    qd = _batch_array(model, qd, "QD", nv, "nv", one=True)
    qdd = _batch_array(model, qdd, "QDD", nv, "nv", one=True)
    dtype = jnp.result_type(q, qd, qdd)
    fe = None
    if f_ext is not None:
        f_ext = real_array(f_ext, "f_ext").astype(dtype)
        if f_ext.shape != (nb, 6):
            raise ValueError(
                f"f_ext must have shape ({nb}, 6) [moment about the world origin; force] for "
                f"one state, got {f_ext.shape}"
            )
        fe = [[f_ext[i, j] for j in range(6)] for i in range(nb)]
    _check_positive(chunk=chunk, group=group, n_sub=n_sub)
    _devices(devices)
    q, qd, qdd = (x.astype(dtype) for x in (q, qd, qdd))
    cols = rnea_columns(model, list(q), list(qd), list(qdd), fe, wrenches=wrenches)
    out = jnp.stack([jnp.broadcast_to(jnp.asarray(t, dtype), ()) for t in cols])
    return out.reshape(nb, 6) if wrenches else out


def _check_positive(**kw):
    for name, v in kw.items():
        if not isinstance(v, int) or isinstance(v, bool) or v < 1:
            raise ValueError(f"{name} must be a positive integer, got {v!r}")


def _map_batch(model: Model, body, args, devices, chunk: int, n_sub: int):
    """``body`` (a tuple of (chunk, ...) blocks -> (chunk, ...)) over the batch of ``args``
    (a list of (N, ...) arrays): padded to whole chunks on every device, ``lax.map`` over each
    device's chunks, the devices by ``jax.shard_map``. Returns (N, ...)."""
    n, dtype = args[0].shape[0], args[0].dtype
    devs = _devices(devices)
    nd = len(devs)
    chunk = min(chunk, max(n_sub, math.ceil(n / nd)))
    chunk = math.ceil(chunk / n_sub) * n_sub  # whole sub-blocks
    per = nd * chunk
    n_pad = math.ceil(n / per) * per
    if n_pad != n:
        # padding states: ones for a model with quaternions (a zero quaternion has no rotation)
        fill = jnp.zeros if model.simple else jnp.ones
        args = [jnp.concatenate([X, fill((n_pad - n,) + X.shape[1:], dtype)]) for X in args]
    m = n_pad // per  # chunks per device
    args = [X.reshape((nd, m, chunk) + X.shape[1:]) for X in args]

    def per_device(*xs):
        xs = [x[0] for x in xs]  # this device's (m, chunk, ...) block
        return lax.map(body, tuple(xs))[None]

    if nd == 1:
        out = per_device(*args)
    else:
        mesh = jax.sharding.Mesh(np.array(devs), ("batch",))
        spec = jax.sharding.PartitionSpec("batch")
        out = jax.shard_map(
            per_device, mesh=mesh, in_specs=(spec,) * len(args), out_specs=spec, check_vma=False
        )(*args)
    return out.reshape((n_pad,) + out.shape[3:])[:n]


def _mass_kernel(model: Model, group: int, n_sub: int):
    stage = _stage_loop(n_sub) if n_sub > 1 else None
    nv = model.nv

    def kernel(Qc):
        q = list(jnp.transpose(Qc))  # (nq, chunk): transpose in cache
        M = mass_matrix_columns(model, q, stage=stage, group=group)
        # the distinct entries (the upper triangle's arrays, each constant once) side by side,
        # then one gather into (chunk, nv * nv): faster than stacking all nv^2 columns
        cols, where, index = [], {}, []
        for a in range(nv):
            for b in range(nv):
                t = M[a][b]
                key = ("const", t) if _const(t) else (min(a, b), max(a, b))
                if key not in where:
                    where[key] = len(cols)
                    cols.append(jnp.broadcast_to(jnp.asarray(t, Qc.dtype), Qc.shape[:1]))
                index.append(where[key])
        X = jnp.stack(cols, axis=1)
        return jnp.take(X, np.asarray(index, np.int32), axis=1).reshape(Qc.shape[0], nv, nv)

    return kernel


def mass_matrix(model: Model, Q, chunk: int = 1024, devices=None, group: int = 3, n_sub: int = 2):
    """Batched joint-space inertia matrix: ``jax.vmap(jaxkin.mass_matrix)`` to round-off, faster.

    The composite-rigid-body algorithm of :func:`mass_matrix_columns` on batch-last chunks,
    split over the local devices, as :func:`rnea`.

    Args:
        model: the tree; close over it (do not pass it traced) so that its numbers fold.
        Q: (N, nq) joint positions (batch first; MuJoCo's qpos layout, quaternions (w, x, y, z)).
        chunk, devices, n_sub: as :func:`rnea`.
        group: bodies per materialised stage, as :func:`rnea`. Default 3: each stage passes on
            every force column of its subtree, so one-body stages spend more on copies than they
            save (dm-control humanoid, float64, 2 devices: ~1.3x the rate of group 1 and ~2/3
            of its compile time).
    Returns:
        M (N, nv, nv), symmetric (+ the armature on the diagonal when the model has one).
    Raises:
        ValueError: a model that is not a :class:`jaxkin.Model`; Q not a real array of shape
            (N, nq); a chunk, group or n_sub that is not a positive integer; devices not None or
            a non-empty sequence of jax devices.
    """
    check_model(model)
    Q = _batch_array(model, Q, "Q", model.nq, "nq")
    _check_positive(chunk=chunk, group=group, n_sub=n_sub)
    devices = _devices(devices)
    kernel = _mass_kernel(model, group, n_sub)
    return _map_batch(model, lambda c: kernel(c[0]), [Q], devices, chunk, n_sub)
