"""Benchmarks (issue #8): batched kernels against the peers, in one run.

Measures states (configurations, postures) per second of

- the gait chain's inverse dynamics (``gait_chain.build(Design.paper())``):
  ``jaxkin.batched.rnea`` in float64 and float32, the textbook ``jit(vmap(jk.rnea))``,
  Pinocchio's ``rnea`` in a Python loop, Pinocchio's ``rneaInParallel`` (C++, OpenMP,
  ``ModelPool``), OpenSim's ``InverseDynamicsSolver`` in a Python loop (the model exported by
  ``jk.export.to_osim``), MJX ``jit(vmap(inverse))``;
- the spherical module's IK + Jacobian + input torques, the pantograph's IK + 6x6 Jacobian +
  singular values, the landing simulation and the gradient of its objective;

with each kernel's flops per state from ``jax.jit(f).lower(...).compile().cost_analysis()``
beside the arithmetic the code emits (a count of the jaxpr's elementwise operations and
products, and for the RNEA the trace-time count of :func:`jaxkin.batched.rnea_flop_count`).

XLA flags must be set before JAX starts: ``make bench`` sets
``--xla_force_host_platform_device_count=2 --xla_cpu_use_fusion_emitters=false``; the summary
records the flags in effect. Times are best of ``repeats`` runs after a warm-up call.

The project's own modules are imported directly: a broken module fails the benchmark. Only the
peers from the extras may be missing: Pinocchio and OpenSim (``test``) and MJX (``mujoco.mjx``) are skipped
when their package is not installed (``importlib.util.find_spec``), and so is every section
that the config turns off; a skipped section writes no number keys, but a
``<section>.skipped_reason`` string and a line in ``notes.md``.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import inspect
import math
import os
import resource
import statistics
import time
from pathlib import Path

import numpy as np

from experiments.runner import figure, study, write_csv

PEAK = {"arith_limit_states_per_s": 3e7}  # PERFORMANCE.md: ~850 flops + 12 sin/cos per state
TARGETS = {
    "rnea_gait.states_per_s_f64": 4e6,
    "rnea_gait.states_per_s_vmap_jk_rnea": 2e6,
    "rnea_gait.ratio_vs_pinocchio_loop": 20.0,
    "rnea_gait.ratio_vs_pinocchio_parallel": 6.0,
    "rnea_gait.ratio_vs_mjx": 40.0,
    "spherical.configs_per_s_f64": 3e6,
    "pantograph.configs_per_s_f64": 5e5,
    "landing.postures_per_s": 100.0,  # 1000 postures in < 10 s
    "landing.grad_postures_per_s": 1000.0 / 30.0,  # gradients of 1000 postures in < 30 s
    "landing.fwd_grad_postures_per_s": 1000.0 / 30.0,  # the same by forward mode
}
# upper bounds (PERFORMANCE.md / issue 16): per-call time, compile times (s), memory (GB)
MAX_TARGETS = {
    "rnea_gait.single_call_us": 30.0,
    "rnea_gait.single_call_us_batched": 30.0,
    "rnea_gait.compile_s": 2.0,
    "gait_pipeline.compile_s": 2.0,
    "spherical.compile_s": 5.0,
    "pantograph.compile_s": 5.0,
    "landing.compile_s": 10.0,
    "landing.grad_compile_s": 30.0,
    "memory.peak_rss_gb": 4.0,
}


@dataclasses.dataclass(frozen=True)
class Config:
    batch: int = 131072  # main batch (>= 1e5), for the summary numbers
    batch_sizes: tuple[int, ...] = (1024, 8192, 65536, 131072)  # throughput-vs-batch curve
    repeats: int = 3
    chunk: int = 1024  # batched.rnea chunk
    seed: int = 0
    pinocchio_loop_n: int = 20000  # the Python loop is timed on this many states
    pinocchio_threads: int = 2
    opensim_loop_n: int = 2000  # OpenSim's InverseDynamicsSolver, a Python loop over states
    textbook: bool = True  # time jit(vmap(jk.rnea))
    flops_unmaterialised: bool = True  # XLA's count without the stage materialisation
    mjx: bool = True
    mjx_batch: int = 131072
    mechanisms: bool = True  # spherical and pantograph pipelines
    mechanism_batch: int = 131072
    sweep_n: int = 4_000_000  # jaxkin.sweep of the fast RNEA over a random sample (0: skip)
    sweep_chunk: int = 262144
    landing: bool = True
    landing_postures: int = 1000
    landing_steps: tuple[int, int, int, int] = (450, 50, 200, 800)
    humanoid: bool = True  # dm-control humanoid (free base, 27 dofs): experiments.bench_models
    humanoid_batch: int = 1024
    humanoid_loop_n: int = 1000
    # throughput against model size: random chains of these many bodies (empty: skip)
    bodies_sizes: tuple[int, ...] = (5, 10, 20, 40, 60)
    bodies_batch: int = 32768
    bodies_loop_n: int = 2000  # Pinocchio's Python loop on this many states

    def validate(self):
        for k in (
            "batch",
            "repeats",
            "chunk",
            "pinocchio_loop_n",
            "pinocchio_threads",
            "opensim_loop_n",
        ):
            if getattr(self, k) < 1:
                raise ValueError(f"config key {k!r} must be >= 1, got {getattr(self, k)}")
        for k in (
            "mjx_batch",
            "mechanism_batch",
            "landing_postures",
            "humanoid_batch",
            "humanoid_loop_n",
            "bodies_batch",
            "bodies_loop_n",
        ):
            if getattr(self, k) < 1:
                raise ValueError(f"config key {k!r} must be >= 1, got {getattr(self, k)}")
        if not self.batch_sizes or min(self.batch_sizes) < 1:
            raise ValueError("config key 'batch_sizes' must be a non-empty list of sizes >= 1")
        if self.sweep_n < 0 or self.sweep_chunk < 1:
            raise ValueError(
                "config keys: 'sweep_n' >= 0 (0: no sweep) and 'sweep_chunk' >= 1 required, got "
                f"{self.sweep_n} and {self.sweep_chunk}"
            )
        if self.bodies_sizes and min(self.bodies_sizes) < 1:
            raise ValueError("config key 'bodies_sizes' must be body counts >= 1 (empty: skip)")
        if min(self.landing_steps) < 1:
            raise ValueError("config key 'landing_steps' must be four positive step counts")


# ----------------------------------------------------------------------------- helpers


def _best_time(f, repeats):
    """Best wall time of ``f()`` over ``repeats`` calls after one warm-up call."""
    return _best_times(f, repeats)[0]


def _best_times(f, repeats):
    """(wall, process CPU time) of the fastest of ``repeats`` calls after one warm-up call."""
    return _timed(f, repeats)[:2]


def _timed(f, repeats):
    """(best wall, its process CPU time, every wall) of ``repeats`` calls after a warm-up."""
    import jax

    jax.block_until_ready(f())
    best, walls = (math.inf, math.inf), []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        jax.block_until_ready(f())
        wall = time.perf_counter() - t
        walls.append(wall)
        best = min(best, (wall, time.process_time() - c))
    return best[0], best[1], walls


def _spread(s: dict, key: str, n: int, walls):
    """``key.min`` / ``.median`` / ``.max``: the throughput n / wall over the repeats."""
    rates = [n / w for w in walls]
    s[key + ".min"] = min(rates)
    s[key + ".median"] = statistics.median(rates)
    s[key + ".max"] = max(rates)
    s[key + ".repeats"] = len(rates)


def _first_minus_second(f, *args):
    """Compile time as a user meets it: the first call of jitted ``f`` minus a second call."""
    import jax

    t0 = time.perf_counter()
    jax.block_until_ready(f(*args))
    t1 = time.perf_counter()
    jax.block_until_ready(f(*args))
    return (t1 - t0) - (time.perf_counter() - t1)


def _installed(module: str) -> bool:
    """Whether ``module`` (e.g. ``mujoco.mjx``) is installed, without importing it (its parent
    package is imported for a submodule)."""
    parent = module.partition(".")[0]
    if importlib.util.find_spec(parent) is None:
        return False
    return module == parent or importlib.util.find_spec(module) is not None


def _cost_flops(compiled, n_states, loop_trips=1):
    """flops per state from XLA's cost analysis (a while body counts once: times loop_trips)."""
    ca = compiled.cost_analysis()
    if isinstance(ca, list | tuple):
        ca = ca[0] if ca else {}
    if not ca or "flops" not in ca:
        return math.nan
    return float(ca["flops"]) * loop_trips / n_states


_ELEMENTWISE = {
    "add", "sub", "mul", "div", "neg", "max", "min", "abs", "sign", "rem", "pow", "integer_pow",
    "sqrt", "rsqrt", "select_n", "square", "add_any",
}  # fmt: skip
_TRANSC = {"sin", "cos", "tan", "atan2", "acos", "asin", "atan", "exp", "log", "log1p", "tanh"}


def jaxpr_flops(fn, *args) -> dict:
    """Arithmetic the code emits, counted on its jaxpr (no XLA duplication or fusion).

    Elementwise ops count their output size, ``dot_general`` 2 M N K, transcendental calls
    separately; loops (scan/while) count their body times the trip count when known.
    """
    import jax

    counts = {"flops": 0.0, "transcendentals": 0.0}

    def walk(jaxpr, mult):
        for e in jaxpr.eqns:
            name = e.primitive.name
            size = sum(int(np.prod(v.aval.shape)) for v in e.outvars if hasattr(v.aval, "shape"))
            if name in _ELEMENTWISE:
                counts["flops"] += mult * size
            elif name in _TRANSC:
                counts["transcendentals"] += mult * size
            elif name == "dot_general":
                (lc, _), _ = e.params["dimension_numbers"]
                k = int(np.prod([e.invars[0].aval.shape[d] for d in lc]))
                counts["flops"] += mult * 2 * size * k
            sub_mult = mult
            if name == "scan":
                sub_mult = mult * e.params["length"]
            for p in e.params.values():
                for j in p if isinstance(p, list | tuple) else [p]:
                    if hasattr(j, "jaxpr") and hasattr(j.jaxpr, "eqns"):
                        walk(j.jaxpr, sub_mult)
                    elif hasattr(j, "eqns"):
                        walk(j, sub_mult)

    walk(jax.make_jaxpr(fn)(*args).jaxpr, 1)
    return counts


def _gait_model():
    """(model, name): the gait chain of the paper's design (its module must import)."""
    from jaxkin.mechanisms import gait_chain

    return gait_chain.build(gait_chain.Design.paper()), "gait_chain.build(Design.paper())"


def _pinocchio_aligned(model):
    """A Pinocchio model of ``model`` with aligned joints where possible (see peers.to_pinocchio)."""
    from experiments.peers import to_pinocchio

    return to_pinocchio(model, aligned=True)


# ----------------------------------------------------------------------------- the steps


@dataclasses.dataclass
class _Bench:
    """What the steps share: the config, the gait model and its states, the outputs so far.

    Attributes:
        cfg, out: the study's config and output folder.
        model, model_name: the gait chain and how it was built.
        rng: the generator of the gait states and, later, of the landing postures.
        Q, QD, QDD: (nmax, nb) gait states (rad, rad/s, rad/s^2).
        sizes: the batch sizes of the throughput curve (with ``cfg.batch``).
        k: states checked against ``jk.rnea`` and the peers.
        summary: the summary being filled; notes: extra lines for ``notes.md``;
        rows: (method, batch, states/s) for the curve.
        tau_fast: (cfg.batch, nb) torques of the fast float64 kernel (set by its step).
    """

    cfg: Config
    out: Path
    model: object
    model_name: str
    rng: np.random.Generator
    Q: np.ndarray
    QD: np.ndarray
    QDD: np.ndarray
    sizes: list
    k: int
    summary: dict
    notes: list = dataclasses.field(default_factory=list)
    rows: list = dataclasses.field(default_factory=list)
    tau_fast: np.ndarray | None = None

    @property
    def nb(self) -> int:
        return self.model.nb

    @property
    def nmax(self) -> int:
        return self.Q.shape[0]

    def skip(self, key: str, reason: str):
        """Record a skipped section: ``<key>_skipped_reason`` and a line in the notes."""
        self.summary[f"{key}_skipped_reason"] = reason
        self.notes.append(f"- `{key}` skipped: {reason}.")


def _setup(cfg: Config, out: Path) -> _Bench:
    import jax

    rng = np.random.default_rng(cfg.seed)
    summary: dict = {
        "devices": jax.local_device_count(),
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "batch": cfg.batch,
        "load_avg_1min_start": os.getloadavg()[0],
        "cpu_count": os.cpu_count(),
    }
    model, model_name = _gait_model()
    summary["rnea_gait.model"] = model_name
    nmax = max(cfg.batch, max(cfg.batch_sizes))
    Q = rng.uniform(-1.0, 1.0, (nmax, model.nb))
    QD = rng.normal(size=(nmax, model.nb))
    QDD = rng.normal(size=(nmax, model.nb))
    return _Bench(
        cfg=cfg,
        out=out,
        model=model,
        model_name=model_name,
        rng=rng,
        Q=Q,
        QD=QD,
        QDD=QDD,
        sizes=sorted(set(cfg.batch_sizes) | {cfg.batch}),
        k=min(256, cfg.batch),
        summary=summary,
    )


def _n_sub() -> int:
    """The stage-loop trips of ``batched.rnea`` (its ``n_sub`` default)."""
    from jaxkin import batched

    return int(inspect.signature(batched.rnea).parameters["n_sub"].default)


def _gait_rnea_kernels(b: _Bench):
    """``jaxkin.batched.rnea`` in float64 and float32 over the batch sizes, checked against
    ``jk.rnea`` on the first ``b.k`` states."""
    import jax
    import jax.numpy as jnp

    import jaxkin as jk
    from jaxkin import batched

    cfg, s = b.cfg, b.summary

    def fast(dtype, n):
        m = b.model.astype(dtype)
        f = jax.jit(lambda x, y, z: batched.rnea(m, x, y, z, chunk=cfg.chunk))
        args = [batched.shard_batch(jnp.asarray(x[:n], dtype)) for x in (b.Q, b.QD, b.QDD)]
        return f, args

    n_sub = _n_sub()
    for dtype, tag in ((jnp.float64, "f64"), (jnp.float32, "f32")):
        for n in b.sizes:
            f, args = fast(dtype, n)
            c = f.lower(*args).compile()
            t, cpu, walls = _timed(lambda c=c, args=args: c(*args), cfg.repeats)
            b.rows.append((f"jaxkin.batched {tag}", n, n / t))
            if n == cfg.batch:
                s[f"rnea_gait.states_per_s_{tag}"] = n / t
                _spread(s, f"rnea_gait.states_per_s_{tag}", n, walls)
                s[f"rnea_gait.states_per_cpu_s_{tag}"] = n / cpu if cpu > 0 else math.nan
                if tag == "f64":
                    b.tau_fast = np.asarray(c(*args))
                    # XLA counts a while body once: the chunk loop's body is one chunk, whose
                    # stage loops each cover chunk / n_sub states
                    eff_chunk = min(cfg.chunk, math.ceil(n / jax.local_device_count()))
                    s["rnea_gait.flops_per_state_xla"] = _cost_flops(c, eff_chunk, n_sub)
    # correctness beside the speed: the fast path against jk.rnea on a few states
    k = b.k
    ref = np.asarray(
        jax.vmap(lambda x, y, z: jk.rnea(b.model, x, y, z))(b.Q[:k], b.QD[:k], b.QDD[:k])
    )
    s["rnea_gait.max_abs_diff_vs_jk_rnea"] = float(np.abs(b.tau_fast[:k] - ref).max())


def _per_call_us(f, args, rounds: int = 5, calls: int = 200) -> list[float]:
    """Microseconds per call of ``f(*args)`` with each result awaited, one figure per round."""
    out = []
    for _ in range(rounds):
        t = time.perf_counter()
        for _ in range(calls):
            f(*args).block_until_ready()
        out.append((time.perf_counter() - t) / calls * 1e6)
    return out


def _gait_single_and_pipeline(b: _Bench):
    """``jax.jit(jk.rnea)`` on one state (compile, one call with dispatch) beside Pinocchio's
    single call, and the compile of the gait pipeline (``gait_chain.inverse_dynamics``)."""
    import jax
    import jax.numpy as jnp

    import jaxkin as jk
    from jaxkin import batched
    from jaxkin.mechanisms import gait_chain

    s = b.summary
    f = jax.jit(lambda x, y, z: jk.rnea(b.model, x, y, z))
    one = [jnp.asarray(x[0]) for x in (b.Q, b.QD, b.QDD)]
    s["rnea_gait.compile_s"] = _first_minus_second(f, *one)
    calls = _per_call_us(f, one)
    s["rnea_gait.single_call_us"] = min(calls)
    s["rnea_gait.single_call_us.median"] = statistics.median(calls)
    if "rnea_gait.states_per_s_pinocchio_loop" in s:
        s["rnea_gait.pinocchio_single_call_us"] = 1e6 / s["rnea_gait.states_per_s_pinocchio_loop"]
    # the one-state column kernel (jaxkin.batched.rnea with (nq,) inputs): per-call speed for a
    # controller, at a longer compile
    fb = jax.jit(lambda x, y, z: batched.rnea(b.model, x, y, z))
    s["rnea_gait.single_compile_s_batched"] = _first_minus_second(fb, *one)
    calls = _per_call_us(fb, one)
    s["rnea_gait.single_call_us_batched"] = min(calls)
    s["rnea_gait.single_call_us_batched.median"] = statistics.median(calls)
    s["rnea_gait.single_max_abs_diff_batched"] = float(np.abs(fb(*one) - f(*one)).max())
    # the pipeline over a trial of 1000 frames (constant ground reaction under the ankle)
    design = gait_chain.Design.paper()
    T = min(1000, b.Q.shape[0])
    grf = jnp.tile(jnp.array([0.0, 0.0, 700.0]), (T, 1))
    cop = jnp.zeros((T, 3))
    fp = jax.jit(lambda q, qd, qdd: gait_chain.inverse_dynamics(design, q, qd, qdd, grf, cop))
    trial = [jnp.asarray(x[:T]) for x in (b.Q, b.QD, b.QDD)]
    s["gait_pipeline.compile_s"] = _first_minus_second(fp, *trial)
    t, _, walls = _timed(lambda: fp(*trial), b.cfg.repeats)
    s["gait_pipeline.frames_per_s"] = T / t
    _spread(s, "gait_pipeline.frames_per_s", T, walls)


def _gait_flops(b: _Bench):
    """Flops per state: XLA's count of the compiled kernels against the emitted arithmetic."""
    import jax
    import jax.numpy as jnp

    import jaxkin as jk
    from jaxkin import batched

    s, model, nb = b.summary, b.model, b.nb
    cnt = batched.rnea_flop_count(model)
    s["rnea_gait.flops_per_state_hand"] = cnt["flops"]
    s["rnea_gait.sincos_per_state_hand"] = cnt["sincos"]
    # the hand count leaves sin/cos out; with batched.FAST_SINCOS they are arithmetic that XLA
    # counts: XLA's own count of one numerics.sincos, per element
    if batched.FAST_SINCOS:
        from jaxkin.numerics import sincos

        n_el = 1024
        c = jax.jit(sincos).lower(jnp.zeros(n_el)).compile()
        s["rnea_gait.flops_per_sincos_xla"] = _cost_flops(c, n_el)
    else:
        s["rnea_gait.flops_per_sincos_xla"] = 0.0
    if b.cfg.flops_unmaterialised:
        C = b.cfg.chunk
        zc = jnp.zeros((nb, C))
        unstaged = jax.jit(
            lambda q, qd, qdd: jnp.stack(batched.rnea_columns(model, list(q), list(qd), list(qdd)))
        )
        s["rnea_gait.flops_per_state_xla_unmaterialised"] = _cost_flops(
            unstaged.lower(zc, zc, zc).compile(), C
        )
    else:
        b.skip(
            "rnea_gait.flops_per_state_xla_unmaterialised", "config flops_unmaterialised = false"
        )
    z1 = jnp.zeros(nb)
    s["rnea_gait.flops_per_state_hand_textbook"] = jaxpr_flops(
        lambda x, y, z: jk.rnea(model, x, y, z), z1, z1, z1
    )["flops"]


def _gait_textbook(b: _Bench):
    """``jit(vmap(jk.rnea))`` on the main batch: as a user gets it (the batching rule routes it
    to the batched kernel) and the textbook generic batching of the one-state recursion
    (``jaxkin.dynamics.ROUTE_VMAP = False``)."""
    import jax
    import jax.numpy as jnp

    import jaxkin as jk
    from jaxkin import dynamics

    if not b.cfg.textbook:
        b.skip("rnea_gait.states_per_s_textbook_jax", "config textbook = false")
        return
    n = b.cfg.batch
    args = [jnp.asarray(x[:n]) for x in (b.Q, b.QD, b.QDD)]
    s = b.summary
    old = dynamics.ROUTE_VMAP
    try:
        dynamics.ROUTE_VMAP = False
        tb = jax.jit(jax.vmap(lambda x, y, z: jk.rnea(b.model, x, y, z))).lower(*args).compile()
    finally:
        dynamics.ROUTE_VMAP = old
    s["rnea_gait.flops_per_state_xla_textbook"] = _cost_flops(tb, n)
    t = _best_time(lambda: tb(*args), b.cfg.repeats)
    s["rnea_gait.states_per_s_textbook_jax"] = n / t
    b.rows.append(("jit(vmap(jk.rnea)) generic", n, n / t))
    f = jax.jit(jax.vmap(lambda x, y, z: jk.rnea(b.model, x, y, z)))
    s["rnea_gait.vmap_compile_s"] = _first_minus_second(f, *args)
    t, _, walls = _timed(lambda: f(*args), b.cfg.repeats)
    s["rnea_gait.states_per_s_vmap_jk_rnea"] = n / t
    _spread(s, "rnea_gait.states_per_s_vmap_jk_rnea", n, walls)
    s["rnea_gait.vmap_routed"] = bool(n >= dynamics.ROUTE_MIN_BATCH and dynamics.ROUTE_VMAP)
    s["rnea_gait.max_abs_diff_vmap_vs_generic"] = float(
        np.abs(np.asarray(f(*args))[: b.k] - np.asarray(tb(*args))[: b.k]).max()
    )
    b.rows.append(("jit(vmap(jk.rnea))", n, n / t))


def _pinocchio_loop(pm, Q, QD, QDD, n: int, repeats: int):
    """Pinocchio's ``rnea`` in a Python loop over the first ``n`` states: (best states/s, tau)."""
    import pinocchio as pin

    data = pm.createData()
    qs, vs, as_ = (np.ascontiguousarray(x[:n]) for x in (Q, QD, QDD))
    tau = np.empty((n, pm.nv))
    best = math.inf
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        for i in range(n):
            tau[i] = pin.rnea(pm, data, qs[i], vs[i], as_[i])
        best = min(best, time.perf_counter() - t0)
    return n / best, tau


def _peer_pinocchio(b: _Bench):
    """Pinocchio's ``rnea`` in a Python loop and ``rneaInParallel`` over the batch sizes."""
    if not _installed("pinocchio"):
        b.skip("rnea_gait.pinocchio", "the pinocchio package is not installed (extra `test`)")
        return
    import pinocchio as pin

    cfg, s, nb, k = b.cfg, b.summary, b.nb, b.k
    pm = _pinocchio_aligned(b.model)
    nl = min(cfg.pinocchio_loop_n, b.nmax)
    loop_rate, tau_pin = _pinocchio_loop(pm, b.Q, b.QD, b.QDD, nl, cfg.repeats)
    s["rnea_gait.states_per_s_pinocchio_loop"] = loop_rate
    s["rnea_gait.pinocchio_loop_n"] = nl
    s["rnea_gait.max_abs_diff_vs_pinocchio"] = float(
        np.abs(tau_pin[: min(k, nl)] - b.tau_fast[: min(k, nl)]).max()
    )
    for n in b.sizes:
        b.rows.append(("pinocchio loop", n, loop_rate))
    threads = cfg.pinocchio_threads
    pool = pin.ModelPool(pm, threads)
    par = {}
    for n in b.sizes:
        qT, vT, aT = (np.asfortranarray(x[:n].T) for x in (b.Q, b.QD, b.QDD))
        tauT = np.asfortranarray(np.zeros((nb, n)))
        t = _best_time(lambda: pin.rneaInParallel(threads, pool, qT, vT, aT, tauT), cfg.repeats)
        par[n] = n / t
        b.rows.append((f"pinocchio rneaInParallel ({threads} threads)", n, n / t))
        if n == cfg.batch:
            s["rnea_gait.max_abs_diff_parallel_vs_loop"] = float(
                np.abs(tauT.T[:nl] - tau_pin[: min(nl, n)]).max()
            )
    s["rnea_gait.states_per_s_pinocchio_parallel"] = par[cfg.batch]


def _peer_opensim(b: _Bench):
    """OpenSim's ``InverseDynamicsSolver`` on the exported model (``jk.export.to_osim``), one
    state at a time from Python (OpenSim has no batched inverse dynamics)."""
    if not _installed("opensim"):
        b.skip("rnea_gait.opensim", "the opensim package is not installed (extra `test`)")
        return
    from experiments.peers import OpenSimPeer

    cfg, s, nb, k = b.cfg, b.summary, b.nb, b.k
    peer = OpenSimPeer(b.model)
    nl = min(cfg.opensim_loop_n, b.nmax)
    tau = np.empty((nl, nb))
    best = math.inf
    for _ in range(max(1, cfg.repeats)):
        t0 = time.perf_counter()
        for i in range(nl):
            tau[i] = peer.inverse(b.Q[i], b.QD[i], b.QDD[i])
        best = min(best, time.perf_counter() - t0)
    s["rnea_gait.states_per_s_opensim_loop"] = nl / best
    s["rnea_gait.opensim_loop_n"] = nl
    s["rnea_gait.max_abs_diff_vs_opensim"] = float(
        np.abs(tau[: min(k, nl)] - b.tau_fast[: min(k, nl)]).max()
    )
    for n in b.sizes:
        b.rows.append(("OpenSim InverseDynamicsSolver loop", n, nl / best))


def _peer_mjx(b: _Bench):
    """MJX ``jit(vmap(inverse))`` on the exported MJCF."""
    if not b.cfg.mjx:
        b.skip("rnea_gait.mjx", "config mjx = false")
        return
    if not _installed("mujoco.mjx"):
        b.skip("rnea_gait.mjx", "the mujoco-mjx package is not installed")
        return
    import jax
    import jax.numpy as jnp
    import mujoco
    from mujoco import mjx

    from experiments.peers import mjcf_dof_index
    from jaxkin.export import to_mjcf

    cfg, s, k = b.cfg, b.summary, b.k
    mm = mujoco.MjModel.from_xml_string(to_mjcf(b.model))
    dof = mjcf_dof_index(mm, b.nb)
    mx = mjx.put_model(mm)
    d0 = mjx.make_data(mx)

    def inv(q, qd, qdd):
        d = d0.replace(
            qpos=jnp.zeros(mm.nq).at[dof].set(q),
            qvel=jnp.zeros(mm.nv).at[dof].set(qd),
            qacc=jnp.zeros(mm.nv).at[dof].set(qdd),
        )
        return mjx.inverse(mx, d).qfrc_inverse[dof]

    fm = jax.jit(jax.vmap(inv))
    n = min(cfg.mjx_batch, b.nmax)
    args = [jnp.asarray(x[:n]) for x in (b.Q, b.QD, b.QDD)]
    t = _best_time(lambda: fm(*args), cfg.repeats)
    s["rnea_gait.states_per_s_mjx"] = n / t
    s["rnea_gait.mjx_batch"] = n
    b.rows.append(("MJX jit(vmap(inverse))", n, n / t))
    tau_mjx = np.asarray(fm(*args))[:k]
    s["rnea_gait.max_abs_diff_vs_mjx"] = float(np.abs(tau_mjx - b.tau_fast[:k]).max())
    if "xla_cpu_use_fusion_emitters=false" not in s["xla_flags"]:
        b.notes.append("- MJX ran without `--xla_cpu_use_fusion_emitters=false` (slow on CPU).")


_RATIOS = {
    "rnea_gait.ratio_vs_pinocchio_loop": "rnea_gait.states_per_s_pinocchio_loop",
    "rnea_gait.ratio_vs_pinocchio_parallel": "rnea_gait.states_per_s_pinocchio_parallel",
    "rnea_gait.ratio_vs_mjx": "rnea_gait.states_per_s_mjx",
    "rnea_gait.ratio_vs_opensim_loop": "rnea_gait.states_per_s_opensim_loop",
    "rnea_gait.ratio_vs_textbook_jax": "rnea_gait.states_per_s_textbook_jax",
}


def _gait_ratios(b: _Bench):
    """The fast float64 rate over each peer's that was measured (absent for a skipped peer)."""
    s = b.summary
    f64 = s["rnea_gait.states_per_s_f64"]
    for key, peer in _RATIOS.items():
        if peer in s:
            s[key] = f64 / s[peer]
    s["rnea_gait.fraction_of_arith_limit"] = f64 / PEAK["arith_limit_states_per_s"]


def _sweep(b: _Bench):
    """``jaxkin.sweep`` of the fast RNEA over a random sample: chunks on disk, reductions."""
    import tempfile

    from jaxkin import batched, sweep

    cfg, s, nb, model = b.cfg, b.summary, b.nb, b.model
    if cfg.sweep_n <= 0:
        b.skip("sweep", "config sweep_n = 0")
        return

    def draw(r, n):
        return {
            "q": r.uniform(-1.0, 1.0, (n, nb)),
            "qd": r.normal(size=(n, nb)),
            "qdd": r.normal(size=(n, nb)),
        }

    def tau_batch(p):
        return batched.rnea(model, p["q"], p["qd"], p["qdd"], chunk=cfg.chunk)

    opts = dict(chunk=cfg.sweep_chunk, keep=False, batched=True, percentiles=(), progress=False)
    space = sweep.Sample(cfg.sweep_n, draw, seed=cfg.seed, block=min(65536, cfg.sweep_chunk))
    with tempfile.TemporaryDirectory(dir=b.out) as d:
        # warm-up: one chunk compiles the evaluator (cached per function), not timed
        t0 = time.perf_counter()
        warm = sweep.Sample(cfg.sweep_chunk, draw, seed=cfg.seed + 7)
        sweep.run(tau_batch, warm, out_dir=Path(d) / "warmup", **opts)
        s["sweep.compile_and_first_chunk_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        res = sweep.run(tau_batch, space, out_dir=Path(d) / "sweep", **opts)
        t = time.perf_counter() - t0
    s["sweep.states_per_s"] = cfg.sweep_n / t
    s["sweep.n"] = cfg.sweep_n
    s["sweep.chunks"] = res.n_chunks
    s["sweep.seconds"] = t
    s["sweep.max_abs_tau"] = float(
        max(
            np.abs(res.reductions["out"]["min"]).max(),
            np.abs(res.reductions["out"]["max"]).max(),
        )
    )


def _spherical(b: _Bench, rot_rng):
    """The spherical module's IK + Jacobian + input torques near its home pose."""
    import jax
    import jax.numpy as jnp

    import jaxkin as jk
    from jaxkin.mechanisms import spherical_module as sm

    s, nm = b.summary, b.cfg.mechanism_batch
    design, subject = sm.Design.paper(), sm.Subject.paper()

    def sph(R, w, wd):
        theta, ok = sm.ik(design, R)
        G = sm.jacobian(design, R)
        tau = sm.input_torques(design, R, w, wd, subject)
        return theta, ok, G, tau

    # orientations within ~30 deg of the home pose (the module's workspace)
    aa = rot_rng.normal(size=(nm, 3)) * 0.3
    R = np.asarray(jax.vmap(jk.spatial.exp_so3)(jnp.asarray(aa)))
    w, wd = rot_rng.normal(size=(nm, 3)), rot_rng.normal(size=(nm, 3))
    args = [jnp.asarray(x) for x in (R, w, wd)]
    s["spherical.compile_s"] = _first_minus_second(jax.jit(jax.vmap(sph)), *args)
    fs = jax.jit(jax.vmap(sph)).lower(*args).compile()
    t, _, walls = _timed(lambda: fs(*args), b.cfg.repeats)
    s["spherical.configs_per_s_f64"] = nm / t
    _spread(s, "spherical.configs_per_s_f64", nm, walls)
    s["spherical.valid_fraction"] = float(np.mean(np.asarray(fs(*args)[1]).all(-1)))
    b.rows.append(("spherical ik+jacobian+torques", nm, nm / t))
    s["spherical.flops_per_config_xla"] = _cost_flops(fs, nm)
    s["spherical.flops_per_config_hand"] = jaxpr_flops(sph, args[0][0], args[1][0], args[2][0])[
        "flops"
    ]


def _pantograph(b: _Bench, rot_rng):
    """The pantograph's IK + 6x6 Jacobian + singular values near the handle's home pose."""
    import jax
    import jax.numpy as jnp

    import jaxkin as jk
    from jaxkin.indices import singular_values
    from jaxkin.mechanisms import pantograph_haptic as ph

    s, nm = b.summary, b.cfg.mechanism_batch
    pdesign = ph.Design.paper()

    def pan(p, R):
        theta, ok = ph.ik(pdesign, p, R)
        J = ph.jacobian(pdesign, p, R)
        return theta, ok, singular_values(J)

    home = np.array([0.0, 0.0, 0.27])  # the handle's home pose (spec / module tests)
    p = home + rot_rng.uniform(-0.02, 0.02, (nm, 3))
    aa = rot_rng.normal(size=(nm, 3)) * 0.2
    R = np.asarray(jax.vmap(jk.spatial.exp_so3)(jnp.asarray(aa)))
    args = [jnp.asarray(x) for x in (p, R)]
    s["pantograph.compile_s"] = _first_minus_second(jax.jit(jax.vmap(pan)), *args)
    fp = jax.jit(jax.vmap(pan)).lower(*args).compile()
    t, _, walls = _timed(lambda: fp(*args), b.cfg.repeats)
    s["pantograph.configs_per_s_f64"] = nm / t
    _spread(s, "pantograph.configs_per_s_f64", nm, walls)
    s["pantograph.valid_fraction"] = float(np.mean(np.asarray(fp(*args)[1])))
    b.rows.append(("pantograph ik+jacobian+svd", nm, nm / t))
    s["pantograph.flops_per_config_xla"] = _cost_flops(fp, nm)
    s["pantograph.flops_per_config_hand"] = jaxpr_flops(pan, args[0][0], args[1][0])["flops"]


def _mechanisms(b: _Bench):
    """The spherical and pantograph pipelines (one generator of poses for both, in turn)."""
    if not b.cfg.mechanisms:
        b.skip("spherical", "config mechanisms = false")
        b.skip("pantograph", "config mechanisms = false")
        return
    rot_rng = np.random.default_rng(b.cfg.seed + 1)
    _spherical(b, rot_rng)
    _pantograph(b, rot_rng)


def _landing(b: _Bench):
    """The landing simulation and the gradient of its objective over random postures."""
    if not b.cfg.landing:
        b.skip("landing", "config landing = false")
        return
    import jax
    import jax.numpy as jnp

    from jaxkin.mechanisms import landing_body
    from zmp import landing

    cfg, s = b.cfg, b.summary
    ld = landing_body.Design.paper()
    npost = cfg.landing_postures
    base = np.deg2rad(np.asarray(landing_body.POSTURES["bent"], float))
    post = base + np.deg2rad(b.rng.uniform(-5.0, 5.0, (npost, 4)))
    steps = tuple(cfg.landing_steps)

    def obj(a):
        return landing.objective(ld, a, steps=steps)

    def sim(a):
        r = landing.simulate(ld, a, steps=steps)
        return jax.tree_util.tree_map(lambda x: x[-1] if jnp.ndim(x) else x, r)

    P = jnp.asarray(post)
    reps = max(1, min(cfg.repeats, 2))
    fsim = jax.jit(jax.vmap(sim))
    t0 = time.perf_counter()
    jax.block_until_ready(fsim(P))
    s["landing.compile_and_first_s"] = time.perf_counter() - t0
    t, _, walls = _timed(lambda: fsim(P), reps)
    # first call minus a second call (the vmapped batch: no extra compile)
    s["landing.compile_s"] = s["landing.compile_and_first_s"] - walls[0]
    s["landing.postures_per_s"] = npost / t
    _spread(s, "landing.postures_per_s", npost, walls)
    s["landing.seconds_per_batch"] = t
    fgrad = jax.jit(jax.vmap(jax.grad(obj)))
    t0 = time.perf_counter()
    jax.block_until_ready(fgrad(P))
    s["landing.grad_compile_and_first_s"] = time.perf_counter() - t0
    t, _, walls = _timed(lambda: fgrad(P), reps)
    s["landing.grad_compile_s"] = s["landing.grad_compile_and_first_s"] - walls[0]
    s["landing.grad_postures_per_s"] = npost / t
    _spread(s, "landing.grad_postures_per_s", npost, walls)
    s["landing.grad_seconds_per_batch"] = t
    g_rev = np.asarray(fgrad(P))
    # the same gradient by forward mode (4 posture angles: one tangent each, no residuals stored
    # per step), what landing_optimization uses and the README recommends for few parameters
    ffwd = jax.jit(jax.vmap(jax.jacfwd(obj)))
    t0 = time.perf_counter()
    g_fwd = np.asarray(jax.block_until_ready(ffwd(P)))
    s["landing.fwd_grad_compile_and_first_s"] = time.perf_counter() - t0
    t, _, walls = _timed(lambda: ffwd(P), reps)
    s["landing.fwd_grad_compile_s"] = s["landing.fwd_grad_compile_and_first_s"] - walls[0]
    s["landing.fwd_grad_postures_per_s"] = npost / t
    _spread(s, "landing.fwd_grad_postures_per_s", npost, walls)
    ok = np.isfinite(g_rev).all(axis=1) & np.isfinite(g_fwd).all(axis=1)
    scale = np.maximum(np.abs(g_rev[ok]).max(axis=1, keepdims=True), 1e-300)
    s["landing.fwd_grad_max_rel_diff_vs_grad"] = float(
        np.max(np.abs(g_fwd[ok] - g_rev[ok]) / scale)
    )
    s["landing.postures"] = npost
    s["landing.steps_total"] = int(sum(steps))
    b.rows.append(("landing simulate", npost, npost / s["landing.seconds_per_batch"]))


def _report(b: _Bench):
    """throughput.csv, methods.txt, the throughput figure and notes.md."""
    b.summary["load_avg_1min_end"] = os.getloadavg()[0]
    b.summary["memory.peak_rss_gb"] = _peak_rss_gb()
    rows = b.rows
    write_csv(
        b.out / "throughput.csv",
        {
            "method": [i for i, _ in enumerate(rows)],
            "batch": [r[1] for r in rows],
            "states_per_s": [r[2] for r in rows],
        },
    )
    (b.out / "methods.txt").write_text("\n".join(f"{i},{r[0]}" for i, r in enumerate(rows)) + "\n")
    _plot(b.out, rows)
    _notes(b.out, b.summary, b.notes, b.cfg, b.nb)


# ----------------------------------------------------------------------------- the study


@study("benchmarks", Config)
def run(cfg: Config, out: Path) -> dict:
    import jax

    jax.config.update("jax_enable_x64", True)
    b = _setup(cfg, out)
    sections = (
        _gait_rnea_kernels,
        _gait_flops,
        _gait_textbook,
        _peer_pinocchio,
        _peer_opensim,
        _peer_mjx,
        _gait_ratios,
        _gait_single_and_pipeline,
        _sweep,
        _mechanisms,
        _landing,
        _humanoid,
        _bodies_scaling,
    )
    for section in sections:
        section(b)
        # the process's peak resident memory so far, after each section (which one sets it)
        b.summary[f"memory.peak_rss_gb_after.{section.__name__.lstrip('_')}"] = _peak_rss_gb()
    _report(b)
    return b.summary


def _bodies_scaling(b: _Bench):
    """``jaxkin.batched.rnea`` against Pinocchio's loop and ``rneaInParallel`` on random chains
    of 5 to 60 bodies (``jaxkin.testing.random_tree``, a quarter of the joints prismatic):
    how the cost grows with the model (``scaling_bodies.*`` keys, ``bodies_scaling.csv``,
    ``throughput_vs_bodies.png``)."""
    cfg, s = b.cfg, b.summary
    if not cfg.bodies_sizes:
        b.skip("scaling_bodies", "config bodies_sizes = []")
        return
    import jax
    import jax.numpy as jnp

    from jaxkin import batched
    from jaxkin.testing import random_tree

    pin = None
    if _installed("pinocchio"):
        import pinocchio as pin
    n, rng = cfg.bodies_batch, np.random.default_rng(cfg.seed + 11)
    table = {k: [] for k in ("bodies", "jaxkin", "compile_s", "pinocchio_loop", "pinocchio_par")}
    for nb in cfg.bodies_sizes:
        model = random_tree(1000 + nb, nb, chain=True)
        Q = rng.uniform(-np.pi, np.pi, (n, nb))
        QD, QDD = rng.normal(size=(n, nb)), rng.normal(size=(n, nb))
        args = [jnp.asarray(x) for x in (Q, QD, QDD)]
        f = jax.jit(lambda x, y, z, m=model: batched.rnea(m, x, y, z, chunk=cfg.chunk))
        P = f"scaling_bodies.nb{nb}."
        s[P + "compile_s"] = _first_minus_second(f, *args)
        rate = n / _best_time(lambda: f(*args), cfg.repeats)
        s[P + "states_per_s_jaxkin"] = rate
        loop = par = float("nan")
        if pin is not None:
            pm = _pinocchio_aligned(model)
            nl = min(cfg.bodies_loop_n, n)
            loop, tau_pin = _pinocchio_loop(pm, Q, QD, QDD, nl, cfg.repeats)
            threads = cfg.pinocchio_threads
            pool = pin.ModelPool(pm, threads)
            qT, vT, aT = (np.asfortranarray(x.T) for x in (Q, QD, QDD))
            tauT = np.asfortranarray(np.zeros((nb, n)))
            par = n / _best_time(
                lambda: pin.rneaInParallel(threads, pool, qT, vT, aT, tauT), cfg.repeats
            )
            tau = np.asarray(f(*args))[:nl]
            s[P + "max_abs_diff_vs_pinocchio"] = float(np.abs(tau - tau_pin).max())
            s[P + "states_per_s_pinocchio_loop"] = loop
            s[P + "states_per_s_pinocchio_parallel"] = par
            s[P + "ratio_vs_pinocchio_loop"] = rate / loop
            s[P + "ratio_vs_pinocchio_parallel"] = rate / par
        for k, v in zip(table, (nb, rate, s[P + "compile_s"], loop, par)):
            table[k].append(v)
    write_csv(b.out / "bodies_scaling.csv", table)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.loglog(table["bodies"], table["jaxkin"], "o-", label="jaxkin.batched.rnea (f64)")
    if pin is not None:
        ax.loglog(table["bodies"], table["pinocchio_loop"], "s-", label="Pinocchio loop")
        ax.loglog(
            table["bodies"],
            table["pinocchio_par"],
            "^-",
            label=f"Pinocchio rneaInParallel ({cfg.pinocchio_threads} threads)",
        )
    ax.set_xlabel("bodies in the chain")
    ax.set_ylabel("states / s")
    ax.set_title(f"RNEA throughput against model size ({n} states)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    figure(b.out / "throughput_vs_bodies.png", fig)
    lines = [
        f"nb {nb}: {r:.3g} states/s (compile {c:.1f} s)"
        + (f", {r / lo:.1f}x the loop, {r / pa:.1f}x rneaInParallel" if lo == lo else "")
        for nb, r, c, lo, pa in zip(*table.values())
    ]
    b.notes.append(
        "- Random chains (`throughput_vs_bodies.png`, `bodies_scaling.csv`): " + "; ".join(lines)
    )


def _peak_rss_gb():
    """Peak resident memory of this process so far, GB (Linux: ru_maxrss in KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20


def _humanoid(b: _Bench):
    """The dm-control humanoid from its MJCF file: batched RNEA and mass matrix against
    Pinocchio (loop, rneaInParallel; the model built from the same file), MuJoCo's loop and MJX
    (``rnea_humanoid.*`` keys, experiments.bench_models)."""
    cfg = b.cfg
    if not cfg.humanoid:
        b.skip("rnea_humanoid", "humanoid = false")
        return
    from experiments.bench_models import humanoid_benchmark

    s = humanoid_benchmark(
        batch=cfg.humanoid_batch,
        repeats=cfg.repeats,
        loop_n=cfg.humanoid_loop_n,
        threads=cfg.pinocchio_threads,
        mjx=cfg.mjx,
        seed=cfg.seed,
    )
    b.summary.update(s)
    P = "rnea_humanoid."
    rate = s.get(P + "states_per_s_jaxkin")
    peers = ", ".join(
        f"{k.split('ratio_vs_')[1]} {v:.3g}x" for k, v in s.items() if k.startswith(P + "ratio_vs_")
    )
    m_peers = ", ".join(
        f"{k.split('mass_matrix_ratio_vs_')[1]} {v:.3g}x"
        for k, v in s.items()
        if k.startswith(P + "mass_matrix_ratio_vs_")
    )
    nan = float("nan")
    b.notes.append(
        f"- Humanoid (dm-control MJCF, free base, {s.get(P + 'nv', '?')} dofs, batch "
        f"{cfg.humanoid_batch}): `jaxkin.batched.rnea` {rate:.3g} states/s "
        f"(`jit(vmap(jk.rnea))` {s.get(P + 'states_per_s_jaxkin_vmap', nan):.3g}); "
        f"ratios (batched / peer): {peers or 'no peer measured'}. Mass matrix "
        f"`jaxkin.batched.mass_matrix` {s.get(P + 'mass_matrix_states_per_s_jaxkin', nan):.3g}"
        f" states/s (`jit(vmap(jk.mass_matrix))` "
        f"{s.get(P + 'mass_matrix_states_per_s_jaxkin_vmap', nan):.3g}); ratios (batched / "
        f"peer): {m_peers or 'no peer measured'}."
    )
    # a peer that did not run (not installed, or its failure): rnea_humanoid.<peer>_skipped_reason
    for k, v in s.items():
        if k.startswith(P + "skipped."):
            b.skip(P + k[len(P + "skipped.") :], v)


def _plot(out: Path, rows):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    methods = []
    for m, _, _ in rows:
        if m not in methods:
            methods.append(m)
    for m in methods:
        pts = sorted((b, r) for mm, b, r in rows if mm == m)
        b, r = zip(*pts)
        ax.plot(b, r, "o-" if len(b) > 1 else "s", label=m)
    ax.axhline(TARGETS["rnea_gait.states_per_s_f64"], ls="--", c="gray", lw=0.8)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("batch size (states)")
    ax.set_ylabel("states / s (all cores)")
    ax.set_title("throughput against batch size")
    ax.legend(fontsize=7)
    figure(out / "throughput_vs_batch.png", fig)


def _fmt(v):
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


# (summary key, the key whose *_skipped_reason explains its absence) of the notes' table
_TABLE = (
    ("rnea_gait.states_per_s_f64", None),
    ("rnea_gait.states_per_s_f32", None),
    ("rnea_gait.states_per_cpu_s_f64", None),
    ("rnea_gait.states_per_s_textbook_jax", "rnea_gait.states_per_s_textbook_jax"),
    ("rnea_gait.states_per_s_vmap_jk_rnea", "rnea_gait.states_per_s_textbook_jax"),
    ("rnea_gait.vmap_compile_s", "rnea_gait.states_per_s_textbook_jax"),
    ("rnea_gait.states_per_s_pinocchio_loop", "rnea_gait.pinocchio"),
    ("rnea_gait.states_per_s_pinocchio_parallel", "rnea_gait.pinocchio"),
    ("rnea_gait.states_per_s_mjx", "rnea_gait.mjx"),
    ("rnea_gait.states_per_s_opensim_loop", "rnea_gait.opensim"),
    ("rnea_gait.ratio_vs_opensim_loop", "rnea_gait.opensim"),
    ("rnea_gait.ratio_vs_pinocchio_loop", "rnea_gait.pinocchio"),
    ("rnea_gait.ratio_vs_pinocchio_parallel", "rnea_gait.pinocchio"),
    ("rnea_gait.ratio_vs_mjx", "rnea_gait.mjx"),
    ("rnea_gait.single_call_us", None),
    ("rnea_gait.single_call_us_batched", None),
    ("rnea_gait.pinocchio_single_call_us", "rnea_gait.pinocchio"),
    ("rnea_gait.compile_s", None),
    ("rnea_gait.single_compile_s_batched", None),
    ("gait_pipeline.frames_per_s", None),
    ("gait_pipeline.compile_s", None),
    ("rnea_gait.flops_per_state_hand", None),
    ("rnea_gait.flops_per_state_xla", None),
    (
        "rnea_gait.flops_per_state_xla_unmaterialised",
        "rnea_gait.flops_per_state_xla_unmaterialised",
    ),
    ("spherical.configs_per_s_f64", "spherical"),
    ("spherical.compile_s", "spherical"),
    ("pantograph.configs_per_s_f64", "pantograph"),
    ("pantograph.compile_s", "pantograph"),
    ("sweep.states_per_s", "sweep"),
    ("landing.postures_per_s", "landing"),
    ("landing.grad_postures_per_s", "landing"),
    ("landing.fwd_grad_postures_per_s", "landing"),
    ("landing.compile_s", "landing"),
    ("landing.grad_compile_s", "landing"),
    ("landing.fwd_grad_compile_s", "landing"),
    ("memory.peak_rss_gb", None),
    ("rnea_humanoid.states_per_s_jaxkin", "rnea_humanoid"),
    ("rnea_humanoid.ratio_vs_pinocchio_loop", "rnea_humanoid.pinocchio"),
    ("rnea_humanoid.ratio_vs_pinocchio_parallel", "rnea_humanoid.pinocchio"),
    ("rnea_humanoid.ratio_vs_mujoco_loop", "rnea_humanoid"),
    ("rnea_humanoid.ratio_vs_mjx", "rnea_humanoid.mjx"),
    ("rnea_humanoid.mass_matrix_states_per_s_jaxkin", "rnea_humanoid"),
    ("rnea_humanoid.mass_matrix_states_per_s_jaxkin_vmap", "rnea_humanoid"),
    ("rnea_humanoid.mass_matrix_ratio_vs_pinocchio_loop", "rnea_humanoid.pinocchio"),
    ("rnea_humanoid.mass_matrix_ratio_vs_mujoco_loop", "rnea_humanoid"),
)


def _cell(s: dict, key: str, why: str | None) -> str:
    if key in s:
        return _fmt(s[key])
    section = why.split(".")[0] if why else None  # a whole section off explains its peers too
    reason = s.get(f"{why}_skipped_reason") or s.get(f"{section}_skipped_reason", "not measured")
    return f"skipped ({reason})"


def _notes(out: Path, s: dict, notes: list[str], cfg: Config, nb: int):
    lines = [
        "Throughput on this machine, all local devices, best of "
        f"{cfg.repeats} after a warm-up; batch {cfg.batch}; model: {s.get('rnea_gait.model')} "
        f"({nb} joints); devices: {s['devices']}; XLA_FLAGS: `{s['xla_flags'] or '(none)'}`.",
        "",
        "| quantity | measured | target |",
        "|---|---|---|",
    ]
    for k, why in _TABLE:
        target = f">= {TARGETS[k]:.3g}" if k in TARGETS else ""
        target = f"<= {MAX_TARGETS[k]:.3g}" if k in MAX_TARGETS else target
        lines.append(f"| `{k}` | {_cell(s, k, why)} | {target} |")
    lines += [""]
    load = max(s.get("load_avg_1min_start", 0.0), s.get("load_avg_1min_end", 0.0))
    if load > 1.5 * (s.get("cpu_count") or 1):
        lines += [
            f"**Warning:** the 1-minute load average reached {load:.1f} on {s.get('cpu_count')} "
            "cores during this run: other jobs shared the CPUs, so every throughput here is low "
            "by an unknown factor (ratios between methods and the rate per CPU-second "
            "`states_per_cpu_s_f64` are less affected). Rerun on an idle machine (`make bench`).",
            "",
        ]
    f64, f32 = s["rnea_gait.states_per_s_f64"], s["rnea_gait.states_per_s_f32"]
    target = TARGETS["rnea_gait.states_per_s_f64"]
    lines += [
        f"The fast float64 RNEA ran at {f64:.3g} states/s ({f64 / target:.2f} of the "
        f"{target:.3g} target, {s['rnea_gait.fraction_of_arith_limit']:.2f} of the arithmetic "
        f"limit of {PEAK['arith_limit_states_per_s']:.3g} states/s that PERFORMANCE.md "
        f"estimates), {s['rnea_gait.states_per_cpu_s_f64']:.3g} states per CPU-second of this "
        f"process; float32 ran {f32 / f64:.2f}x as fast. The fast path agrees with `jk.rnea` "
        f"to {s['rnea_gait.max_abs_diff_vs_jk_rnea']:.2g} N m on the first "
        f"{min(256, cfg.batch)} states.",
        "",
    ]
    hand, xla = s.get("rnea_gait.flops_per_state_hand"), s.get("rnea_gait.flops_per_state_xla")
    if hand and xla:
        unmat = s.get("rnea_gait.flops_per_state_xla_unmaterialised")
        unmat = "not measured in this run" if unmat is None else f"{unmat:.0f}"
        n_sc = s.get("rnea_gait.sincos_per_state_hand", 0)
        per_sc = s.get("rnea_gait.flops_per_sincos_xla", 0.0) or 0.0
        emitted = hand + n_sc * per_sc
        lines += [
            f"XLA's flops per state of the fast RNEA: {xla:.0f} against {emitted:.0f} emitted "
            f"({hand} by the hand count, plus {n_sc} sin/cos pairs of {per_sc:.0f} flops each; "
            f"{xla / emitted:.2f}x; without the materialised stages: {unmat}; the textbook "
            f"`jk.rnea` emits {s['rnea_gait.flops_per_state_hand_textbook']:.0f}).",
            "",
        ]
    pl = s.get("rnea_gait.states_per_s_pinocchio_loop")
    pp = s.get("rnea_gait.states_per_s_pinocchio_parallel")
    if pl and pp and pp < pl:
        lines += [
            "Pinocchio's `rneaInParallel` ran slower than its own Python loop here: its OpenMP "
            "threads wait on each other when the cores are oversubscribed, so the "
            "`ratio_vs_pinocchio_parallel` of this run flatters jaxkin.",
            "",
        ]
    missed = [k for k, v in TARGETS.items() if k in s and s[k] < v]
    missed += [k for k, v in MAX_TARGETS.items() if k in s and s[k] > v]
    if missed:
        lines += [
            "Targets not met in this run: " + ", ".join(f"`{k}`" for k in missed) + ".",
            "",
        ]
    n_sub = _n_sub()
    lines += [
        "How the fast RNEA works (`jaxkin.batched`): body-frame (Craig) recursion on per-component "
        "columns with the model's numbers folded at trace time (coordinate axes, zero offsets, "
        f"massless bodies cost nothing), batch-last chunks of {cfg.chunk} states (`lax.map`), "
        "split over the local devices with `shard_map`, and every body's outputs materialised "
        f"by running each stage inside a `lax.map` over {n_sub} sub-blocks: without that "
        f"XLA:CPU fuses each of the {nb} outputs with its whole producer graph "
        "(`flops_per_state_xla_unmaterialised`, a copy of every sin/cos per output). The XLA "
        "count of the materialised kernel multiplies the stage-loop body by its trip count "
        "(XLA's cost analysis counts a while body once). PERFORMANCE.md discusses where the "
        "remaining time goes.",
        "",
    ]
    if "sweep.states_per_s" in s:
        sw = s["sweep.states_per_s"]
        lines.append(
            f"`sweep.states_per_s` ({sw:.3g}: jaxkin.sweep around the same kernel over "
            f"{s['sweep.n']} random states in {s['sweep.chunks']} chunks, compile excluded) is "
            f"{sw / f64:.2f}x the bare kernel's rate."
        )
        if sw < f64:
            lines[-1] += (
                " The host-side numpy work per chunk (drawing "
                f"{3 * nb} random numbers per state, the partial reductions, the .npz) runs "
                "between the kernel calls and is not hidden by the one-chunk look-ahead when it "
                "is slower than the kernel."
            )
        lines.append("")
    lines += notes
    (out / "notes.md").write_text("\n".join(lines) + "\n")
