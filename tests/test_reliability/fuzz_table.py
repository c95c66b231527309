"""The fuzz table: an entry for every public function (see :mod:`inventory`), and the fuzzer.

An entry is one of

- :class:`Fuzz`: a valid example call; the fuzzer replaces one argument at a time by a bad value
  (None, a string, complex, int dtype, NaN, inf, an empty array, an extra batch axis, one element
  short, a negative length/mass, an unknown name) and classifies the outcome;
- :class:`Covered`: checked elsewhere under the same rules (file readers, sweeps, ...);
- :class:`Pending`: listed, not fuzzed yet (the reason says what an example needs).

Outcome classes: ``finite`` (returned finite values), ``ValueError naming the argument`` (or
another documented class of the entry's ``raises``, e.g. ``FileNotFoundError``),
``non-finite in, non-finite out`` (NaN/inf given, NaN/inf returned: allowed, counted), and
failures: any other exception (TypeError/IndexError from inside JAX...), a ValueError that does
not name the argument, NaN/inf returned for finite input, a timeout. ``KNOWN_FAILURES`` lists the
failures in files this branch may not edit (the fix is described in the report); a new failure,
or a known one that no longer fails, fails the test.

To add a function: an entry in ``TABLE`` (a ``Fuzz`` with an example, or ``Covered``/``Pending``
with a reason), keyed by ``module.qualname`` of its defining module.
"""

from __future__ import annotations

import collections
import signal
import warnings

import jax
import numpy as np

TIME_LIMIT_S = 60.0
NEGATIVE_NAMES = ("length", "mass", "inertia", "radius", "height", "dt", "fc_hz", "fs_hz", "T")


from .fuzz_base import (  # noqa: E402  (the entry types and shared examples)
    _Q4,
    _QFB,
    _R,
    _V3,
    _V6,
    _VFB,
    Covered,
    Fuzz,
    Pending,
    _ex,
    _free_ball,
    _model_ex,
)

TABLE: dict = {
    # jaxkin.spatial
    "jaxkin.spatial.rotx": Fuzz(_ex(a=0.3)),
    "jaxkin.spatial.roty": Fuzz(_ex(a=0.3)),
    "jaxkin.spatial.rotz": Fuzz(_ex(a=0.3)),
    "jaxkin.spatial.rot_axis": Fuzz(_ex(axis=np.array([0.0, 0.6, 0.8]), angle=0.3)),
    "jaxkin.spatial.skew": Fuzz(_ex(w=_V3)),
    "jaxkin.spatial.unskew": Fuzz(_ex(S=np.array([[0, -3.0, 2], [3, 0, -1], [-2, 1, 0]]))),
    "jaxkin.spatial.exp_so3": Fuzz(_ex(w=_V3)),
    "jaxkin.spatial.log_so3": Fuzz(_ex(R=_R)),
    "jaxkin.spatial.euler_to_matrix": Fuzz(_ex(angles=_V3, order="ZYX")),
    "jaxkin.spatial.matrix_to_euler": Fuzz(_ex(R=_R, order="ZYX")),
    "jaxkin.spatial.safe_norm": Fuzz(_ex(x=_V3)),
    "jaxkin.spatial.safe_div": Fuzz(_ex(a=_V3, b=2.0)),
    "jaxkin.spatial.crm": Fuzz(_ex(v=_V6)),
    "jaxkin.spatial.crf": Fuzz(_ex(v=_V6)),
    "jaxkin.spatial.xlt": Fuzz(_ex(r=_V3)),
    "jaxkin.spatial.rot": Fuzz(_ex(E=_R)),
    "jaxkin.spatial.plux": Fuzz(_ex(E=_R, r=_V3)),
    "jaxkin.spatial.inv_plux": Fuzz(_ex(X=np.eye(6))),
    "jaxkin.spatial.transform_motion": Fuzz(_ex(E=_R, r=_V3, v=_V6)),
    "jaxkin.spatial.transform_force": Fuzz(_ex(E=_R, r=_V3, f=_V6)),
    "jaxkin.spatial.shift_wrench": Fuzz(_ex(f=_V6, r=_V3)),
    "jaxkin.spatial.planar_rot": Fuzz(_ex(theta=0.4)),
    "jaxkin.spatial.planar_xlt": Fuzz(_ex(r=np.array([0.2, -0.1]))),
    "jaxkin.spatial.planar_plux": Fuzz(_ex(theta=0.4, r=np.array([0.2, -0.1]))),
    "jaxkin.spatial.planar_crm": Fuzz(_ex(v=_V3)),
    "jaxkin.spatial.planar_crf": Fuzz(_ex(v=_V3)),
    "jaxkin.spatial.quat_to_matrix": Fuzz(_ex(q=np.array([0.9, 0.1, -0.3, 0.2]))),
    "jaxkin.spatial.matrix_to_quat": Fuzz(_ex(R=_R)),
    # jaxkin.numerics
    "jaxkin.numerics.concrete": Fuzz(_ex(x=_V3)),
    "jaxkin.numerics.safe_sqrt": Fuzz(_ex(x=_V3 + 1.0)),
    "jaxkin.numerics.safe_norm": Fuzz(_ex(x=_V3)),
    "jaxkin.numerics.guard": Fuzz(_ex(d=_V3, tiny=1e-12)),
    "jaxkin.numerics.real_array": Fuzz(_ex(x=_V3, name="x"), only=("x",)),
    "jaxkin.numerics.solve_small": Fuzz(
        _ex(A=np.array([[2.0, 0.1, 0.0], [0.1, 1.0, 0.3], [0.0, 0.3, 1.5]]), B=_V3)
    ),
    "jaxkin.numerics.inv_small": Fuzz(
        _ex(A=np.array([[2.0, 0.1, 0.0], [0.1, 1.0, 0.3], [0.0, 0.3, 1.5]]))
    ),
    "jaxkin.numerics.det_small": Fuzz(_ex(A=np.eye(4) * 2.0 + 0.1)),
    "jaxkin.numerics.sym3_eigvals": Fuzz(
        _ex(A=np.array([[2.0, 0.1, 0.0], [0.1, 1.0, 0.3], [0.0, 0.3, 1.5]]))
    ),
    "jaxkin.numerics.svdvals": Fuzz(_ex(A=np.array([[2.0, 0.1, 0.0], [0.1, 1.0, 0.3]]))),
    "jaxkin.numerics.sincos": Fuzz(_ex(x=_V3)),
    # jaxkin.trajectory
    "jaxkin.trajectory.cubic": Fuzz(_ex(t=np.linspace(0, 1, 5), q0=0.0, q1=1.0, T=1.0)),
    "jaxkin.trajectory.quintic": Fuzz(_ex(t=np.linspace(0, 1, 5), q0=0.0, q1=1.0, T=1.0)),
    "jaxkin.trajectory.bang_bang": Fuzz(_ex(t=np.linspace(0, 1, 5), q0=0.0, q1=1.0, T=1.0)),
    "jaxkin.trajectory.trapezoid": Fuzz(
        _ex(t=np.linspace(0, 1, 5), q0=0.0, q1=1.0, T=1.0, t_a=0.2)
    ),
    "jaxkin.trajectory.cone": Fuzz(_ex(t=np.linspace(0, 1, 5), tilt=0.3, rate=1.0)),
    # jaxkin.smoothing
    "jaxkin.smoothing.butterworth_coefficients": Fuzz(_ex(fc_hz=6.0, fs_hz=100.0)),
    "jaxkin.smoothing.butterworth_filtfilt": Fuzz(
        _ex(y=np.sin(np.linspace(0, 3, 60)), fc_hz=6.0, fs_hz=100.0)
    ),
    "jaxkin.smoothing.transfer_function": Fuzz(_ex(f_hz=np.array([1.0, 5.0]), fc_hz=6.0)),
    "jaxkin.smoothing.smoothing_parameter": Fuzz(_ex(fc_hz=6.0, dt=0.01)),
    "jaxkin.smoothing.cutoff_frequency": Fuzz(_ex(p=1e-6, dt=0.01)),
    # zmp
    "zmp.zmp.zmp_from_wrench": Fuzz(
        _ex(force=np.array([1.0, 2.0, 700.0]), moment=np.array([3.0, -4.0, 0.5]))
    ),
    "zmp.zmp.zmp_from_planar_wrench": Fuzz(_ex(force=np.array([1.0, 700.0]), moment=3.0)),
    "zmp.zmp.stability_index": Fuzz(_ex(x_zmp=0.05, x_msp=0.0, x_bsr=0.1)),
    "zmp.nullspace.small_solve": Fuzz(
        _ex(G=np.array([[2.0, 0.1], [0.1, 1.0]]), B=np.array([[1.0], [2.0]]))
    ),
    "zmp.nullspace.damped_pinv": Fuzz(_ex(A=np.array([[1.0, 2.0, 0.5]]), damping=1e-3)),
    "zmp.nullspace.nullspace_projector": Fuzz(_ex(J=np.array([[1.0, 2.0, 0.5]]))),
    "zmp.landing.locked_mask": Fuzz(_ex(locked=np.array([True, False, True]))),
    # impact
    "impact.external.effective_mass": Fuzz(
        _ex(M=np.array([[2.0, 0.1], [0.1, 1.0]]), J=np.array([[1.0, 0.2], [0.0, 1.0]]))
    ),
    "impact.external.contact_impulse": Fuzz(
        _ex(
            M=np.array([[2.0, 0.1], [0.1, 1.0]]),
            J=np.array([[1.0, 0.2], [0.0, 1.0]]),
            qd_minus=np.array([0.0, -1.0]),
        )
    ),
    # jaxkin.configuration (ball/free joints)
    "jaxkin.configuration.quat_mul": Fuzz(_ex(a=_Q4, b=_Q4[[0, 2, 1, 3]])),
    "jaxkin.configuration.quat_conj": Fuzz(_ex(a=_Q4)),
    "jaxkin.configuration.quat_exp": Fuzz(_ex(w=_V3)),
    "jaxkin.configuration.quat_log": Fuzz(_ex(q=_Q4)),
    "jaxkin.configuration.normalize": Fuzz(_model_ex(q=_QFB)),
    "jaxkin.configuration.integrate": Fuzz(_model_ex(q=_QFB, v=_VFB, dt=0.01)),
    "jaxkin.configuration.difference": Fuzz(_model_ex(q0=_QFB, q1=_QFB[::-1].copy())),
    "jaxkin.configuration.neutral": Fuzz(_model_ex()),
    "jaxkin.configuration.random_configuration": Fuzz(
        lambda: {
            "model": _free_ball(),
            "key": jax.random.PRNGKey(0),
            "angle": 1.0,
            "distance": 0.5,
        }
    ),
    "jaxkin.kinematics.body_frames": Fuzz(_model_ex(q=_QFB)),
    "jaxkin.kinematics.multi_joint_frame": Fuzz(
        _ex(kind="free", R_parent=_R, p_parent=_V3, rotation=_R.T, origin=-_V3, q=_QFB[:7])
    ),
    # jaxkin.io.mjcf: sources are files or XML strings, checked by the MJCF tests
    "jaxkin.testing.concurrent_lapack_calls": Covered(
        "tests/test_reliability/test_lapack_concurrency.py (compiles the given function with "
        "its arguments: errors are jax.jit's own)"
    ),
    "jaxkin.io.mjcf.load": Covered(
        "tests/test_jaxkin/test_mjcf.py::test_malformed_and_bad_sources (bad, missing, "
        "non-XML, jointless sources), ::test_unsupported_elements_warn_or_raise"
    ),
    "jaxkin.io.mjcf.from_mjcf": Covered("test_mjcf.py::test_malformed_and_bad_sources (via load)"),
    "jaxkin.io.mjcf.from_urdf": Covered("test_mjcf.py::test_urdf_matches_mujoco (via load)"),
    "jaxkin.io.mjcf.from_mjmodel": Covered(
        "test_fuzz_table.py::test_mjcf_readers_name_bad_arguments (a non-MjModel)"
    ),
    "jaxkin.io.mjcf.rigid_body_only": Covered(
        "test_fuzz_table.py::test_mjcf_readers_name_bad_arguments (a non-MjModel)"
    ),
    # covered by other fuzzers of this folder
    "jaxkin.io.c3d.read_c3d": Covered("reader_fuzz.py (damaged C3D files)"),
    "jaxkin.io.c3d.force_plates": Covered("reader_fuzz.py via read_c3d's outputs; test_io.py"),
    "jaxkin.io.isb.read_isb_benchmark": Covered("reader_fuzz.py (damaged ISB files)"),
    "jaxkin.io.winter.read_winter_table_a1": Covered("reader_fuzz.py (damaged Winter files)"),
    "jaxkin.io.winter.read_winter_filtered": Covered("reader_fuzz.py (damaged Winter files)"),
    "jaxkin.sweep.run": Covered("test_sweep_faults.py (kills, damage, disk full, lock)"),
    "jaxkin.sweep.load_outputs": Covered("test_sweep_faults.py (damaged chunks)"),
}

# every other public function: listed, with what an example needs (a Model, a design/params
# object of the mechanism, data). Extend by moving a name into TABLE with a Fuzz example.
_PENDING_MODEL = "needs a jaxkin.Model example (the model-building helper's fixtures)"
_PENDING_MECH = "needs the mechanism's design/params object"
_PENDING_NAMES = {
    "jaxkin.": _PENDING_MODEL,
    "jaxkin.mechanisms.": _PENDING_MECH,
    "zmp.": _PENDING_MECH,
    "impact.": _PENDING_MODEL,
}


# what the remaining examples need, where the generic reason above does not say it (a name
# listed in pending_names.PENDING with a reason of its own: none at present)
_PENDING_REASONS: dict = {}


def pending(names) -> dict:
    """``Pending`` entries for ``names`` (explicit: new functions must be added to PENDING)."""
    out = {}
    for n in names:
        special = [r for p, r in _PENDING_REASONS.items() if n.startswith(p)]
        if special:
            out[n] = Pending(special[0])
            continue
        reason = next(
            r
            for p, r in sorted(_PENDING_NAMES.items(), key=lambda x: -len(x[0]))
            if n.startswith(p)
        )
        out[n] = Pending(reason)
    return out


from .fuzz_examples import EXAMPLES, TODO_FAILURES  # noqa: E402  (core, impact, zmp, mechanisms...)
from .pending_names import PENDING  # noqa: E402  (the explicit list, generated once)

TABLE.update({k: e for k, e in EXAMPLES.items() if k not in PENDING})
for _k, _n in TODO_FAILURES.items():
    TABLE[_k] = Pending(
        f"example ready (fuzz_examples.EXAMPLES); {_n} fuzz inputs still fail: the library's "
        "entry checks are to be added"
    )
TABLE.update({k: v for k, v in pending(PENDING).items() if k not in TABLE})

# failures in files this branch may not edit (core files); see the report for the fixes
from .known_failures import KNOWN_FAILURES  # noqa: E402, F401

# ----------------------------------------------------------------------------- mutations


def _is_arraylike(v) -> bool:
    if isinstance(v, list | tuple):  # a tuple of names (e.g. field names) is not an array
        try:
            np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            return False
    return isinstance(v, int | float | np.ndarray | list | tuple) and not isinstance(v, bool)


def mutations(name: str, v):
    """(label, bad value, finite_input) for one argument value."""
    if isinstance(v, str):
        yield "unknown name", "no_such_option", True
        yield "None", None, True
        yield "int for a name", 3, True
        return
    if isinstance(v, bool) or not _is_arraylike(v):
        yield "None", None, True
        return
    a = np.asarray(v, dtype=float) if not isinstance(v, np.ndarray) else v
    yield "None", None, True
    yield "string", "abc", True
    yield "complex", a.astype(complex) + 1j, True
    yield "int dtype", np.round(a).astype(np.int32), True
    yield "NaN", np.full_like(a, np.nan, dtype=float), False
    yield "inf", np.full_like(a, np.inf, dtype=float), False
    yield "empty", np.zeros((0,)), True
    yield "extra batch axis", np.stack([a, a]), True
    if a.ndim >= 1 and a.shape[-1] > 1:
        yield "one element short", a[..., :-1], True
    if any(k == name or k in name for k in NEGATIVE_NAMES):
        yield "negative", -np.abs(a) - 1.0, True


class _Timeout(BaseException):
    pass


def _alarm(signum, frame):
    raise _Timeout


def _flagged_ok(out, flagged):
    """(fields checked here, None or a failure) for ``Fuzz.flagged``: each field's non-finite
    entries must be +-inf where its flag is False."""
    fields = set()
    for field, flag in flagged:
        v, f = getattr(out, field, None), getattr(out, flag, None)
        if v is None or f is None:
            return fields, f"FAIL output has no field {field!r} or flag {flag!r}"
        v, f = np.asarray(v), np.broadcast_to(np.asarray(f, bool), np.shape(v))
        fields.add(field)
        bad = ~np.isfinite(v) & ~(np.isinf(v) & ~f)
        if np.any(bad):
            return fields, f"FAIL non-finite {field} not flagged by {flag} for finite input"
    return fields, None


def classify(
    fn,
    kwargs,
    arg,
    finite_input,
    limit_s=TIME_LIMIT_S,
    positional=(),
    alias=(),
    nan_ok=(),
    flagged=(),
    raises=(),
) -> str:
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, limit_s)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            args = [kwargs[p] for p in positional]
            out = fn(*args, **{k: v for k, v in kwargs.items() if k not in positional})
            flag_fields, flag_fail = _flagged_ok(out, flagged)
            leaves = [
                np.asarray(x)
                for path, x in jax.tree_util.tree_leaves_with_path(out)
                if not any(f".{f}" in jax.tree_util.keystr(path) for f in (*nan_ok, *flag_fields))
            ]
    except _Timeout:
        return f"FAIL timeout (> {limit_s} s)"
    except (ValueError, *raises) as e:
        msg, cls = str(e), type(e).__name__
        if arg in msg or any(a == arg and nm in msg for a, nm in alias):
            return f"{'ValueError' if isinstance(e, ValueError) else cls} naming the argument"
        return f"FAIL {cls} not naming {arg!r}: {msg[:200]}"
    except Exception as e:  # noqa: BLE001 - every other class is a failure
        return f"FAIL {type(e).__name__}: {str(e)[:200]}"
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    finite = all(np.all(np.isfinite(x)) for x in leaves if x.dtype.kind in "fc")
    if flag_fail is not None and finite_input:
        return flag_fail
    finite = finite and flag_fail is None
    if finite:
        return "finite"
    if not finite_input:
        return "non-finite in, non-finite out"
    return "FAIL non-finite output for finite input"


def entry_mutations(entry: Fuzz) -> list:
    """[(argument, label, bad value, finite input)] of one entry."""
    base = entry.example()
    return [
        (arg, label, bad, fin)
        for arg, v in base.items()
        if not entry.only or arg in entry.only
        for label, bad, fin in mutations(arg, v)
    ]


def failure_key(key: str, arg: str, label: str) -> str:
    return f"{key}({arg}={label})"


def fuzz_function(key: str, fn, entry: Fuzz, max_mutations: int | None = None):
    """[(argument, mutation label, outcome)] for one table entry (the example first)."""
    base = entry.example()
    opts = {
        "positional": entry.positional,
        "alias": entry.alias,
        "nan_ok": entry.nan_ok,
        "flagged": entry.flagged,
        "raises": entry.raises,
    }
    results = [("-", "valid example", classify(fn, base, "-", True, **opts))]
    todo = []
    for arg, v in base.items():
        if entry.only and arg not in entry.only:
            continue
        for label, bad, fin in mutations(arg, v):
            todo.append((arg, label, bad, fin))
    if max_mutations is not None and len(todo) > max_mutations:
        idx = np.random.default_rng(abs(hash(key)) % 2**32).choice(
            len(todo), max_mutations, replace=False
        )
        todo = [todo[i] for i in sorted(idx)]
    for arg, label, bad, fin in todo:
        kw = {**base, arg: bad}
        results.append((arg, label, classify(fn, kw, arg, fin, **opts)))
    return results


def campaign(max_mutations: int | None = None, seed: int = 0, keys=None) -> dict:
    """Fuzz every ``Fuzz`` entry; the figures (functions, inputs, outcomes by class, failures)."""
    from .inventory import public_functions

    funcs = public_functions()
    counts = collections.Counter()
    failures = []
    kinds = collections.Counter(type(e).__name__ for k, e in TABLE.items() if k in funcs)
    n_inputs = 0
    for key, entry in sorted(TABLE.items()):
        if not isinstance(entry, Fuzz) or key not in funcs or (keys and key not in keys):
            continue
        for arg, label, out in fuzz_function(key, funcs[key], entry, max_mutations):
            n_inputs += 1
            counts["FAIL" if out.startswith("FAIL") else out] += 1
            if out.startswith("FAIL"):
                failures.append(f"{failure_key(key, arg, label)}: {out}")
    return {
        "public_functions": len(funcs),
        "entries": dict(kinds),
        "inputs_tried": n_inputs,
        "outcomes": dict(counts),
        "failures": failures,
        "seed": seed,
    }
