"""Benchmarks (issue #8): batched kernels against the peers, in one run.

Measures states (configurations, postures) per second of

- the gait chain's inverse dynamics (15 joints; ``gait_chain.build(Design.paper())``, or a
  15-body random chain with coordinate axes when that module is missing): ``jaxkin.batched.rnea``
  in float64 and float32, the textbook ``jit(vmap(jk.rnea))``, Pinocchio's ``rnea`` in a Python
  loop, Pinocchio's ``rneaInParallel`` (C++, OpenMP, ``ModelPool``), MJX ``jit(vmap(inverse))``;
- the spherical module's IK + Jacobian + input torques, the pantograph's IK + 6x6 Jacobian +
  singular values, the landing simulation and the gradient of its objective (each when its
  module imports);

with each kernel's flops per state from ``jax.jit(f).lower(...).compile().cost_analysis()``
beside the arithmetic the code emits (a count of the jaxpr's elementwise operations and
products, and for the RNEA the trace-time count of :func:`jaxkin.batched.rnea_flop_count`).

XLA flags must be set before JAX starts: ``make bench`` sets
``--xla_force_host_platform_device_count=2 --xla_cpu_use_fusion_emitters=false``; the summary
records the flags in effect. Times are best of ``repeats`` runs after a warm-up call.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from pathlib import Path

import numpy as np

from experiments.runner import figure, study, write_csv

PEAK = {"arith_limit_states_per_s": 3e7}  # PERFORMANCE.md: ~850 flops + 12 sin/cos per state
TARGETS = {
    "rnea_gait.states_per_s_f64": 4e6,
    "rnea_gait.ratio_vs_pinocchio_loop": 20.0,
    "rnea_gait.ratio_vs_pinocchio_parallel": 6.0,
    "rnea_gait.ratio_vs_mjx": 40.0,
    "spherical.configs_per_s_f64": 3e6,
    "pantograph.configs_per_s_f64": 5e5,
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

    def validate(self):
        for k in ("batch", "repeats", "chunk", "pinocchio_loop_n", "pinocchio_threads"):
            if getattr(self, k) < 1:
                raise ValueError(f"config key {k!r} must be >= 1, got {getattr(self, k)}")
        for k in ("mjx_batch", "mechanism_batch", "landing_postures"):
            if getattr(self, k) < 1:
                raise ValueError(f"config key {k!r} must be >= 1, got {getattr(self, k)}")
        if not self.batch_sizes or min(self.batch_sizes) < 1:
            raise ValueError("config key 'batch_sizes' must be a non-empty list of sizes >= 1")
        if min(self.landing_steps) < 1:
            raise ValueError("config key 'landing_steps' must be four positive step counts")


# ----------------------------------------------------------------------------- helpers


def _best_time(f, repeats):
    """Best wall time of ``f()`` over ``repeats`` calls after one warm-up call."""
    import jax

    jax.block_until_ready(f())
    best = math.inf
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(f())
        best = min(best, time.perf_counter() - t)
    return best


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
    """(model, name): the real gait chain if its module imports, else a random 15-body chain."""
    try:
        from jaxkin.mechanisms import gait_chain

        return gait_chain.build(gait_chain.Design.paper()), "gait_chain.build(Design.paper())"
    except ImportError:
        from jaxkin.testing import random_tree

        model = random_tree(8, 15, chain=True, p_coordinate_axis=1.0)
        return model, "random_tree(8, 15, chain=True, coordinate axes) [gait_chain missing]"


def _pinocchio_aligned(model):
    """A Pinocchio model of ``model`` with aligned joints where possible (see peers.to_pinocchio)."""
    from experiments.peers import to_pinocchio

    return to_pinocchio(model, aligned=True)


# ----------------------------------------------------------------------------- the study


@study("benchmarks", Config)
def run(cfg: Config, out: Path) -> dict:
    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    import jaxkin as jk
    from jaxkin import batched

    rng = np.random.default_rng(cfg.seed)
    summary: dict = {
        "devices": jax.local_device_count(),
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "batch": cfg.batch,
        "load_avg_1min_start": os.getloadavg()[0],
        "cpu_count": os.cpu_count(),
    }
    notes: list[str] = []
    rows: list[tuple[str, int, float]] = []  # (method, batch, states/s) for the curve

    model, model_name = _gait_model()
    nb = model.nb
    summary["rnea_gait.model"] = model_name
    nmax = max(cfg.batch, max(cfg.batch_sizes))
    Q = rng.uniform(-1.0, 1.0, (nmax, nb))
    QD = rng.normal(size=(nmax, nb))
    QDD = rng.normal(size=(nmax, nb))

    # --- jaxkin.batched.rnea, float64 and float32, over the batch sizes
    def fast(dtype, n):
        m = model.astype(dtype)
        f = jax.jit(lambda a, b, c: batched.rnea(m, a, b, c, chunk=cfg.chunk))
        args = [batched.shard_batch(jnp.asarray(x[:n], dtype)) for x in (Q, QD, QDD)]
        return f, args

    sizes = sorted(set(cfg.batch_sizes) | {cfg.batch})
    tau_fast = None
    n_sub = 2  # batched.rnea's default stage loop trips
    for dtype, tag in ((jnp.float64, "f64"), (jnp.float32, "f32")):
        for n in sizes:
            f, args = fast(dtype, n)
            c = f.lower(*args).compile()
            t = _best_time(lambda c=c, args=args: c(*args), cfg.repeats)
            rows.append((f"jaxkin.batched {tag}", n, n / t))
            if n == cfg.batch:
                summary[f"rnea_gait.states_per_s_{tag}"] = n / t
                if tag == "f64":
                    tau_fast = np.asarray(c(*args))
                    # XLA counts a while body once: the chunk loop's body is one chunk, whose
                    # stage loops each cover chunk / n_sub states
                    eff_chunk = min(cfg.chunk, math.ceil(n / jax.local_device_count()))
                    summary["rnea_gait.flops_per_state_xla"] = _cost_flops(c, eff_chunk, n_sub)
    # correctness beside the speed: the fast path against jk.rnea on a few states
    k = min(256, cfg.batch)
    ref = np.asarray(jax.vmap(lambda a, b, c: jk.rnea(model, a, b, c))(Q[:k], QD[:k], QDD[:k]))
    summary["rnea_gait.max_abs_diff_vs_jk_rnea"] = float(np.abs(tau_fast[:k] - ref).max())

    # --- flops per state: XLA's count of the compiled kernel vs the emitted arithmetic
    cnt = batched.rnea_flop_count(model)
    summary["rnea_gait.flops_per_state_hand"] = cnt["flops"]
    summary["rnea_gait.sincos_per_state_hand"] = cnt["sincos"]
    C = cfg.chunk
    summary["rnea_gait.flops_per_state_xla_unmaterialised"] = None
    if cfg.flops_unmaterialised:
        zc = jnp.zeros((nb, C))
        unstaged = jax.jit(
            lambda q, qd, qdd: jnp.stack(batched.rnea_columns(model, list(q), list(qd), list(qdd)))
        )
        summary["rnea_gait.flops_per_state_xla_unmaterialised"] = _cost_flops(
            unstaged.lower(zc, zc, zc).compile(), C
        )
    z1 = jnp.zeros(nb)
    summary["rnea_gait.flops_per_state_hand_textbook"] = jaxpr_flops(
        lambda a, b, c: jk.rnea(model, a, b, c), z1, z1, z1
    )["flops"]

    # --- textbook JAX
    if cfg.textbook:
        n = cfg.batch
        args = [jnp.asarray(x[:n]) for x in (Q, QD, QDD)]
        tb = jax.jit(jax.vmap(lambda a, b, c: jk.rnea(model, a, b, c))).lower(*args).compile()
        summary["rnea_gait.flops_per_state_xla_textbook"] = _cost_flops(tb, n)
        t = _best_time(lambda: tb(*args), cfg.repeats)
        summary["rnea_gait.states_per_s_textbook_jax"] = n / t
        rows.append(("jit(vmap(jk.rnea))", n, n / t))
    else:
        summary["rnea_gait.states_per_s_textbook_jax"] = None

    # --- Pinocchio: loop and rneaInParallel
    try:
        import pinocchio as pin

        pm = _pinocchio_aligned(model)
        data = pm.createData()
        nl = min(cfg.pinocchio_loop_n, nmax)
        qs, vs, as_ = (np.ascontiguousarray(x[:nl]) for x in (Q, QD, QDD))
        tau_pin = np.empty((nl, nb))
        best = math.inf
        for _ in range(max(1, cfg.repeats)):
            t0 = time.perf_counter()
            for i in range(nl):
                tau_pin[i] = pin.rnea(pm, data, qs[i], vs[i], as_[i])
            best = min(best, time.perf_counter() - t0)
        loop_rate = nl / best
        summary["rnea_gait.states_per_s_pinocchio_loop"] = loop_rate
        summary["rnea_gait.max_abs_diff_vs_pinocchio"] = float(
            np.abs(tau_pin[: min(k, nl)] - tau_fast[: min(k, nl)]).max()
        )
        for n in sizes:
            rows.append(("pinocchio loop", n, loop_rate))
        threads = cfg.pinocchio_threads
        pool = pin.ModelPool(pm, threads)
        par = {}
        for n in sizes:
            qT, vT, aT = (np.asfortranarray(x[:n].T) for x in (Q, QD, QDD))
            tauT = np.asfortranarray(np.zeros((nb, n)))
            t = _best_time(lambda: pin.rneaInParallel(threads, pool, qT, vT, aT, tauT), cfg.repeats)
            par[n] = n / t
            rows.append((f"pinocchio rneaInParallel ({threads} threads)", n, n / t))
            if n == cfg.batch:
                summary["rnea_gait.max_abs_diff_parallel_vs_loop"] = float(
                    np.abs(tauT.T[:nl] - tau_pin[: min(nl, n)]).max()
                )
        summary["rnea_gait.states_per_s_pinocchio_parallel"] = par[cfg.batch]
    except ImportError as e:
        notes.append(f"- Pinocchio not importable ({e}); its rows are skipped.")
        summary["rnea_gait.states_per_s_pinocchio_loop"] = None
        summary["rnea_gait.states_per_s_pinocchio_parallel"] = None

    # --- MJX
    summary["rnea_gait.states_per_s_mjx"] = None
    if cfg.mjx:
        try:
            import mujoco
            from mujoco import mjx

            from experiments.peers import mjcf_dof_index
            from jaxkin.export import to_mjcf

            mm = mujoco.MjModel.from_xml_string(to_mjcf(model))
            dof = mjcf_dof_index(mm, nb)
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
            n = min(cfg.mjx_batch, nmax)
            args = [jnp.asarray(x[:n]) for x in (Q, QD, QDD)]
            t = _best_time(lambda: fm(*args), cfg.repeats)
            summary["rnea_gait.states_per_s_mjx"] = n / t
            summary["rnea_gait.mjx_batch"] = n
            rows.append(("MJX jit(vmap(inverse))", n, n / t))
            tau_mjx = np.asarray(fm(*args))[:k]
            summary["rnea_gait.max_abs_diff_vs_mjx"] = float(np.abs(tau_mjx - tau_fast[:k]).max())
            if "xla_cpu_use_fusion_emitters=false" not in summary["xla_flags"]:
                notes.append(
                    "- MJX ran without `--xla_cpu_use_fusion_emitters=false` (slow on CPU)."
                )
        except Exception as e:  # MJX is optional for the study
            notes.append(f"- MJX skipped: {type(e).__name__}: {e}")

    f64 = summary["rnea_gait.states_per_s_f64"]

    def ratio(key):
        v = summary.get(key)
        return None if not v else f64 / v

    summary["rnea_gait.ratio_vs_pinocchio_loop"] = ratio("rnea_gait.states_per_s_pinocchio_loop")
    summary["rnea_gait.ratio_vs_pinocchio_parallel"] = ratio(
        "rnea_gait.states_per_s_pinocchio_parallel"
    )
    summary["rnea_gait.ratio_vs_mjx"] = ratio("rnea_gait.states_per_s_mjx")
    summary["rnea_gait.ratio_vs_textbook_jax"] = ratio("rnea_gait.states_per_s_textbook_jax")
    summary["rnea_gait.fraction_of_arith_limit"] = f64 / PEAK["arith_limit_states_per_s"]

    # --- the sweep machinery around the fast kernel: chunks on disk, streamed reductions
    summary["sweep.states_per_s"] = None
    if cfg.sweep_n > 0:
        import tempfile

        from jaxkin import sweep

        def draw(r, n):
            return {
                "q": r.uniform(-1.0, 1.0, (n, nb)),
                "qd": r.normal(size=(n, nb)),
                "qdd": r.normal(size=(n, nb)),
            }

        def tau_batch(p):
            return batched.rnea(model, p["q"], p["qd"], p["qdd"], chunk=cfg.chunk)

        space = sweep.Sample(cfg.sweep_n, draw, seed=cfg.seed, block=min(65536, cfg.sweep_chunk))
        with tempfile.TemporaryDirectory(dir=out) as d:
            # warm-up: one chunk compiles the evaluator (cached per function), not timed
            t0 = time.perf_counter()
            sweep.run(
                tau_batch,
                sweep.Sample(cfg.sweep_chunk, draw, seed=cfg.seed + 7),
                chunk=cfg.sweep_chunk,
                out_dir=Path(d) / "warmup",
                keep=False,
                batched=True,
                percentiles=(),
                progress=False,
            )
            summary["sweep.compile_and_first_chunk_s"] = time.perf_counter() - t0
            t0 = time.perf_counter()
            res = sweep.run(
                tau_batch,
                space,
                chunk=cfg.sweep_chunk,
                out_dir=Path(d) / "sweep",
                keep=False,
                batched=True,
                percentiles=(),
                progress=False,
            )
            t = time.perf_counter() - t0
        summary["sweep.states_per_s"] = cfg.sweep_n / t
        summary["sweep.n"] = cfg.sweep_n
        summary["sweep.chunks"] = res.n_chunks
        summary["sweep.seconds"] = t
        summary["sweep.max_abs_tau"] = float(
            max(
                np.abs(res.reductions["out"]["min"]).max(),
                np.abs(res.reductions["out"]["max"]).max(),
            )
        )

    # --- mechanism pipelines
    summary["spherical.configs_per_s_f64"] = None
    summary["pantograph.configs_per_s_f64"] = None
    nm = cfg.mechanism_batch
    if cfg.mechanisms:
        rot_rng = np.random.default_rng(cfg.seed + 1)
        try:
            from jaxkin.mechanisms import spherical_module as sm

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
            fs = jax.jit(jax.vmap(sph)).lower(*args).compile()
            t = _best_time(lambda: fs(*args), cfg.repeats)
            summary["spherical.configs_per_s_f64"] = nm / t
            summary["spherical.valid_fraction"] = float(np.mean(np.asarray(fs(*args)[1]).all(-1)))
            rows.append(("spherical ik+jacobian+torques", nm, nm / t))
            summary["spherical.flops_per_config_xla"] = _cost_flops(fs, nm)
            summary["spherical.flops_per_config_hand"] = jaxpr_flops(
                sph, args[0][0], args[1][0], args[2][0]
            )["flops"]
        except ImportError as e:
            notes.append(f"- spherical pipeline skipped: {e}")
        try:
            from jaxkin.indices import singular_values
            from jaxkin.mechanisms import pantograph_haptic as ph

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
            fp = jax.jit(jax.vmap(pan)).lower(*args).compile()
            t = _best_time(lambda: fp(*args), cfg.repeats)
            summary["pantograph.configs_per_s_f64"] = nm / t
            summary["pantograph.valid_fraction"] = float(np.mean(np.asarray(fp(*args)[1])))
            rows.append(("pantograph ik+jacobian+svd", nm, nm / t))
            summary["pantograph.flops_per_config_xla"] = _cost_flops(fp, nm)
            summary["pantograph.flops_per_config_hand"] = jaxpr_flops(pan, args[0][0], args[1][0])[
                "flops"
            ]
        except ImportError as e:
            notes.append(f"- pantograph pipeline skipped: {e}")

    # --- landing
    summary["landing.postures_per_s"] = None
    summary["landing.grad_postures_per_s"] = None
    if cfg.landing:
        try:
            from jaxkin.mechanisms import landing_body
            from zmp import landing

            ld = landing_body.Design.paper()
            npost = cfg.landing_postures
            base = np.deg2rad(np.asarray(landing_body.POSTURES["bent"], float))
            post = base + np.deg2rad(rng.uniform(-5.0, 5.0, (npost, 4)))
            steps = tuple(cfg.landing_steps)

            def obj(a):
                return landing.objective(ld, a, steps=steps)

            def sim(a):
                r = landing.simulate(ld, a, steps=steps)
                return jax.tree_util.tree_map(lambda x: x[-1] if jnp.ndim(x) else x, r)

            P = jnp.asarray(post)
            fsim = jax.jit(jax.vmap(sim))
            t0 = time.perf_counter()
            jax.block_until_ready(fsim(P))
            summary["landing.compile_and_first_s"] = time.perf_counter() - t0
            t = _best_time(lambda: fsim(P), max(1, min(cfg.repeats, 2)))
            summary["landing.postures_per_s"] = npost / t
            summary["landing.seconds_per_batch"] = t
            fgrad = jax.jit(jax.vmap(jax.grad(obj)))
            t0 = time.perf_counter()
            jax.block_until_ready(fgrad(P))
            summary["landing.grad_compile_and_first_s"] = time.perf_counter() - t0
            t = _best_time(lambda: fgrad(P), max(1, min(cfg.repeats, 2)))
            summary["landing.grad_postures_per_s"] = npost / t
            summary["landing.grad_seconds_per_batch"] = t
            summary["landing.postures"] = npost
            summary["landing.steps_total"] = int(sum(steps))
            rows.append(("landing simulate", npost, npost / summary["landing.seconds_per_batch"]))
        except ImportError as e:
            notes.append(f"- landing pipeline skipped: {e}")

    summary["load_avg_1min_end"] = os.getloadavg()[0]
    # --- outputs
    write_csv(
        out / "throughput.csv",
        {
            "method": [i for i, _ in enumerate(rows)],
            "batch": [r[1] for r in rows],
            "states_per_s": [r[2] for r in rows],
        },
    )
    (out / "methods.txt").write_text("\n".join(f"{i},{r[0]}" for i, r in enumerate(rows)) + "\n")
    _plot(out, rows)
    _notes(out, summary, notes, cfg)
    return summary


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
    if v is None:
        return "skipped"
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


def _notes(out: Path, s: dict, notes: list[str], cfg: Config):
    lines = [
        "Throughput on this machine, all local devices, best of "
        f"{cfg.repeats} after a warm-up; batch {cfg.batch}; model: {s.get('rnea_gait.model')}; "
        f"devices: {s['devices']}; XLA_FLAGS: `{s['xla_flags'] or '(none)'}`.",
        "",
        "| quantity | measured | PERFORMANCE.md target / reference |",
        "|---|---|---|",
    ]
    ref = {
        "rnea_gait.states_per_s_f64": ">= 4e6 (measured there: 3.85e6)",
        "rnea_gait.states_per_s_f32": "7.4e6 (measured there)",
        "rnea_gait.states_per_s_textbook_jax": "3e5 - 6e5",
        "rnea_gait.states_per_s_pinocchio_loop": "2.0e5",
        "rnea_gait.states_per_s_pinocchio_parallel": "5.9e5",
        "rnea_gait.states_per_s_mjx": "8.6e4 (with the flag)",
        "rnea_gait.ratio_vs_pinocchio_loop": ">= 20",
        "rnea_gait.ratio_vs_pinocchio_parallel": ">= 6",
        "rnea_gait.ratio_vs_mjx": ">= 40",
        "rnea_gait.flops_per_state_hand": "~850",
        "rnea_gait.flops_per_state_xla": "near the hand count",
        "rnea_gait.flops_per_state_xla_unmaterialised": "~9500 (the duplication)",
        "spherical.configs_per_s_f64": ">= 3e6",
        "pantograph.configs_per_s_f64": ">= 5e5",
        "sweep.states_per_s": "(sweep machinery: inputs drawn, kernel, reductions, files)",
        "landing.seconds_per_batch": "< 10 s for 1000 postures",
        "landing.grad_seconds_per_batch": "< 30 s for 1000 postures",
    }
    for k, r in ref.items():
        lines.append(f"| `{k}` | {_fmt(s.get(k))} | {r} |")
    lines += [""]
    load = max(s.get("load_avg_1min_start", 0.0), s.get("load_avg_1min_end", 0.0))
    if load > 1.5 * (s.get("cpu_count") or 1):
        lines += [
            f"**Warning:** the 1-minute load average reached {load:.1f} on {s.get('cpu_count')} "
            "cores during this run: other jobs shared the CPUs, so every throughput here is low "
            "by an unknown factor (ratios between methods are less affected). Rerun on an idle "
            "machine (`make bench`).",
            "",
        ]
    hand, xla = s.get("rnea_gait.flops_per_state_hand"), s.get("rnea_gait.flops_per_state_xla")
    if hand and xla:
        lines += [
            f"XLA's flops per state of the fast RNEA: {xla:.0f} against {hand} emitted "
            f"({xla / hand:.2f}x; without the materialised stages: "
            f"{_fmt(s.get('rnea_gait.flops_per_state_xla_unmaterialised'))}).",
            "",
        ]
    pl, pp = (
        s.get("rnea_gait.states_per_s_pinocchio_loop"),
        s.get("rnea_gait.states_per_s_pinocchio_parallel"),
    )
    if pl and pp and pp < pl:
        lines += [
            "Pinocchio's `rneaInParallel` ran slower than its own Python loop here: its OpenMP "
            "threads wait on each other when the cores are oversubscribed, so the "
            "`ratio_vs_pinocchio_parallel` of this run flatters jaxkin.",
            "",
        ]
    missed = [k for k, v in TARGETS.items() if s.get(k) is not None and s.get(k) < v]
    if missed:
        lines += [
            "Targets not met in this run: " + ", ".join(f"`{k}`" for k in missed) + ".",
            "",
        ]
    lines += [
        "How the fast RNEA works (`jaxkin.batched`): body-frame (Craig) recursion on per-component "
        "columns with the model's numbers folded at trace time (coordinate axes, zero offsets, "
        "massless bodies cost nothing), batch-last chunks of `chunk` states (`lax.map`), split "
        "over the local devices with `shard_map`, and every body's outputs materialised by "
        "running each stage inside a `lax.map` over two sub-blocks: without that XLA:CPU fuses "
        "each of the 15 outputs with its whole producer graph "
        "(`flops_per_state_xla_unmaterialised`, 15 copies of every sin/cos). The XLA count of "
        "the materialised kernel multiplies the stage-loop body by its trip count (XLA's cost "
        "analysis counts a while body once).",
        "",
        "Gaps and their causes, as measured while this study was written (2026-12-14, load "
        "average 13-16 on the 2 cores from other jobs, so only CPU-time rates are usable): the "
        "fast float64 RNEA of the gait chain ran at about 7e5 states per CPU-second per core "
        "with `--xla_cpu_use_fusion_emitters=false` (4.5e5 without the flag; float32 1.2e6), "
        "i.e. roughly 1.4e6-2e6 states/s on two idle cores, short of the 4e6 target. Causes, "
        "in the order we believe they matter: (1) the materialisation costs loop overhead: "
        "35 stage loops (sin/cos, 15 outward, 4 body-force, 15 inward) of 2 trips per chunk, "
        "each trip a handful of XLA:CPU thunks of ~0.5-1 us, i.e. ~0.2-0.3 us per state, "
        "comparable to the arithmetic; fewer, larger stages (``group`` > 1) duplicate more "
        "work inside a stage and measured slower; (2) the residual duplication inside a stage "
        "(XLA flops / emitted flops above, ~1.2x), e.g. the parent's acceleration rotated once "
        "per output component; (3) 12 sin/cos pairs per state, ~30 ns each in float64 "
        "(PERFORMANCE.md item 6). Chunk sizes 512-4096 and 2-4 sub-blocks measured within the "
        "noise of the default (1024, 2).",
        "",
        "`sweep.states_per_s` (jaxkin.sweep around the same kernel, random states drawn per "
        "chunk, reductions and chunk files, compile excluded) is below the bare kernel's rate: "
        "the host-side numpy work per chunk (drawing 45 random numbers per state, the partial "
        "reductions, the .npz) runs between the kernel calls and is not hidden by the one-chunk "
        "look-ahead when it is slower than the kernel.",
    ]
    lines += notes
    (out / "notes.md").write_text("\n".join(lines) + "\n")
