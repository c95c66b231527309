"""Landing studies (landing_body spec section 7): impulses, full landings, posture optimisation,
and a MuJoCo drop test.

Studies: ``landing_impulses``, ``landing_simulation``, ``landing_optimization``,
``landing_mujoco``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from experiments.runner import figure, progress, study, write_csv

POSTURE_NAMES = ("straight", "bent")
JOINTS = ("hip", "knee", "ankle")


def _setup():
    import jax

    jax.config.update("jax_enable_x64", True)
    import matplotlib

    matplotlib.use("Agg")


# ----------------------------------------------------------------------------- 1. impulses


def _toe_impacts(d, contact, drop_height, restitution, mu):
    """Toe impacts of (straight, bent) x (free, locked), one compiled call: index k = 2 cond + p."""
    import jax
    import jax.numpy as jnp

    from jaxkin.mechanisms import landing_body as lb
    from zmp import landing

    A = jnp.stack([lb.posture_angles(n) for n in POSTURE_NAMES] * 2)
    LK = jnp.asarray([[False] * 3] * 2 + [[True] * 3] * 2)
    f = jax.jit(
        jax.vmap(lambda a, lk: landing.toe_impact(d, a, drop_height, lk, contact, restitution, mu))
    )
    return jax.device_get(f(A, LK))


@dataclasses.dataclass(frozen=True)
class ImpulsesConfig:
    drop_height: float = 1.0
    restitution: float = 0.0
    mu: float = 0.8

    def validate(self):
        if not self.drop_height > 0:
            raise ValueError(f"drop_height must be > 0, got {self.drop_height}")
        if not 0 <= self.restitution <= 1:
            raise ValueError(f"restitution must be in [0, 1], got {self.restitution}")
        if self.mu < 0:
            raise ValueError(f"mu must be >= 0, got {self.mu}")


@study("landing_impulses", ImpulsesConfig)
def run_impulses(cfg: ImpulsesConfig, out: Path) -> dict:
    _setup()
    import jax
    import matplotlib.pyplot as plt

    from jaxkin.mechanisms import landing_body as lb

    d = lb.Design.paper()
    summary, rows = {}, []
    for contact in ("frictionless", "sticking"):
        reps, ress = _toe_impacts(d, contact, cfg.drop_height, cfg.restitution, cfg.mu)
        for k in range(4):
            name, cond = POSTURE_NAMES[k % 2], ("free", "locked")[k // 2]
            rep = jax.tree_util.tree_map(lambda x, k=k: np.asarray(x)[k], reps)
            res = jax.tree_util.tree_map(lambda x, k=k: np.asarray(x)[k], ress)
            pre = f"{name}.{cond}." + ("" if contact == "frictionless" else "sticking.")
            P = float(np.linalg.norm(np.asarray(rep.impulse)))
            summary[pre + "external_impulse_Ns"] = P
            summary[pre + "normal_impulse_Ns"] = float(rep.normal_impulse)
            summary[pre + "effective_mass_kg"] = float(rep.effective_mass)
            for j, jn in enumerate(JOINTS):
                summary[pre + f"{jn}_impulse_Ns"] = float(rep.joint_magnitude[j])
            if contact == "sticking":
                summary[pre + "in_friction_cone"] = bool(res.in_cone)
            rows.append(
                [name, cond, contact, P, float(rep.effective_mass)]
                + [float(x) for x in rep.joint_magnitude]
                + [float(res.v_plus[0])]
            )
    cols = list(zip(*rows))
    write_csv(
        out / "impulses.csv",
        {
            "posture_bent": [c == "bent" for c in cols[0]],
            "locked": [c == "locked" for c in cols[1]],
            "sticking": [c == "sticking" for c in cols[2]],
            "external_Ns": cols[3],
            "effective_mass_kg": cols[4],
            "hip_Ns": cols[5],
            "knee_Ns": cols[6],
            "ankle_Ns": cols[7],
            "toe_slip_after_mps": cols[8],
        },
    )
    # bar charts (source Fig. 5-6): external and internal impulses per posture and condition
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, cond in zip(axes, ("free", "locked")):
        labels = ["external"] + list(JOINTS)
        x = np.arange(4)
        for k, name in enumerate(POSTURE_NAMES):
            vals = [summary[f"{name}.{cond}.external_impulse_Ns"]] + [
                summary[f"{name}.{cond}.{j}_impulse_Ns"] for j in JOINTS
            ]
            ax.bar(x + 0.38 * k - 0.19, vals, width=0.36, label=name)
        ax.set_xticks(x, labels)
        ax.set_ylabel("impulse (N s)")
        ax.set_title(f"toe impact, {cond} joints, frictionless")
        ax.legend()
    figure(out / "impulses_bar.png", fig)

    s, b = "straight", "bent"
    notes = [
        "Toe impact at the end of a free fall from "
        f"{cfg.drop_height:g} m (closed form, `zmp.landing.toe_impact`), frictionless and sticking "
        "contact, free and locked joints. Joint impulses by the impulsive Newton-Euler pass "
        "(`impact.joint_impulses`), magnitudes of the planar impulse vector.",
        "",
        "| posture | joints | external (N s) | hip | knee | ankle | m_eff (kg) |",
        "|---|---|---|---|---|---|---|",
    ]
    for name in (s, b):
        for cond in ("free", "locked"):
            p = f"{name}.{cond}."
            notes.append(
                f"| {name} | {cond} | {summary[p + 'external_impulse_Ns']:.3g} | "
                f"{summary[p + 'hip_impulse_Ns']:.3g} | {summary[p + 'knee_impulse_Ns']:.3g} | "
                f"{summary[p + 'ankle_impulse_Ns']:.3g} | {summary[p + 'effective_mass_kg']:.3g} |"
            )
    ratio = [
        summary[f"{n}.locked.external_impulse_Ns"] / summary[f"{n}.free.external_impulse_Ns"]
        for n in (s, b)
    ]
    in_cone = {
        (n, c): summary[f"{n}.{c}.sticking.in_friction_cone"]
        for n in (s, b)
        for c in ("free", "locked")
    }
    slides = [f"{n} / {c}" for (n, c), ok in in_cone.items() if not ok]
    slip = [(r[0], r[8]) for r in rows if r[1] == "free" and r[2] == "frictionless"]
    notes += [
        "",
        f"Locking the joints multiplies the external impulse by {min(ratio):.3g} to "
        f"{max(ratio):.3g} ({np.log10(min(ratio)):.3g} to {np.log10(max(ratio)):.3g} orders of "
        "magnitude): with free joints only the light foot (and what the free joints couple to "
        f"it) is stopped; with locked joints the whole {float(np.sum(d.mass)):.3g} kg body is one "
        "rigid body pivoting on the toe. The source's "
        "published bar values are not quoted in the spec, so no side-by-side table is given; "
        "the source's reduced effective-mass expression (see `impact.contact_impulse`, "
        "variant='source_reduced') is a documented [correction]. With free joints and a "
        "frictionless toe the toe moves along the ground after the impact at "
        + " and ".join(f"{v:+.3g} m/s ({n})" for n, v in slip)
        + f" (`toe_slip_after_mps` in the CSV). Sticking contact with mu = {cfg.mu:g} "
        + (
            "holds in every case (`*.sticking.in_friction_cone`)."
            if not slides
            else "fails (the impulse needs more friction; the closed form falls back to the "
            "Coulomb sliding impulse) for "
            + ", ".join(slides)
            + " (posture / joints; `*.sticking.in_friction_cone`)."
        ),
    ]
    (out / "notes.md").write_text("\n".join(notes) + "\n")
    return summary


# ----------------------------------------------------------------------------- 2. simulation


@dataclasses.dataclass(frozen=True)
class SimulationConfig:
    drop_height: float = 1.0
    depth: float = 0.35
    rise_time: float = 0.8
    omega: float = 4.0
    zmp_mode: str = "com_servo"
    steps: tuple[int, int, int, int] = (450, 50, 200, 800)
    n_frames: int = 12

    def validate(self):
        from zmp.landing import ZMP_MODES

        if self.zmp_mode not in ZMP_MODES:
            raise ValueError(f"zmp_mode must be one of {ZMP_MODES}, got {self.zmp_mode!r}")
        if any(s < 1 for s in self.steps):
            raise ValueError(f"steps must be positive, got {self.steps}")
        for k in ("drop_height", "depth", "rise_time", "omega"):
            if not getattr(self, k) > 0:
                raise ValueError(f"{k} must be > 0, got {getattr(self, k)}")


def _simulate_both(cfg, d):
    """Both postures x both joint conditions in one compiled call (vmap over postures)."""
    import jax
    import jax.numpy as jnp

    from jaxkin.mechanisms import landing_body as lb
    from zmp import landing

    A = jnp.stack([lb.posture_angles(n) for n in POSTURE_NAMES])
    f = jax.jit(
        jax.vmap(
            lambda a, lk: landing.simulate(
                d,
                a,
                cfg.drop_height,
                locked=lk,
                depth=cfg.depth,
                rise_time=cfg.rise_time,
                omega=cfg.omega,
                zmp_mode=cfg.zmp_mode,
                steps=tuple(cfg.steps),
            ),
            in_axes=(0, None),
        )
    )
    out = {}
    for cond, lk in (("free", jnp.zeros(3, bool)), ("locked", jnp.ones(3, bool))):
        R = jax.device_get(f(A, lk))
        for k, name in enumerate(POSTURE_NAMES):
            out[(name, cond)] = jax.tree_util.tree_map(lambda x: np.asarray(x)[k], R)
    return out


@study("landing_simulation", SimulationConfig)
def run_simulation(cfg: SimulationConfig, out: Path) -> dict:
    _setup()
    import jax
    import matplotlib.pyplot as plt

    from jaxkin.mechanisms import landing_body as lb

    d = lb.Design.paper()
    res = _simulate_both(cfg, d)
    points = jax.jit(jax.vmap(lambda q: lb.joint_points(d, q)))
    summary = {}
    for (name, cond), r in res.items():
        pre = f"{name}." if cond == "free" else f"{name}.locked."
        m34 = r.phase >= 3
        phi = r.phi_x
        summary[pre + "min_stability_index_phase34"] = float(np.nanmin(phi[m34]))
        summary[pre + "final_stability_index"] = float(phi[-1])
        summary[pre + "fraction_phase34_tipping"] = float(np.mean(phi[m34] < 0))
        summary[pre + "toe_impulse_Ns"] = float(np.linalg.norm(r.toe.impulse))
        summary[pre + "heel_impulse_Ns"] = float(np.linalg.norm(r.heel.impulse[:2]))
        summary[pre + "heel_impulse_moment_Nms"] = float(r.heel.impulse[2])
        for j, jn in enumerate(JOINTS):
            summary[pre + f"peak_{jn}_torque_Nm"] = float(np.max(np.abs(r.tau[r.phase >= 2, j])))
            summary[pre + f"heel_{jn}_impulse_Ns"] = float(r.heel.joint_magnitude[j])
        summary[pre + "toe_phase_duration_s"] = float(r.durations[1])
        summary[pre + "cushion_duration_s"] = float(r.durations[2])
        summary[pre + "task_error_m"] = float(r.task_error)
        summary[pre + "toe_slip_speed_mps"] = float(r.toe_slip_speed)
        tag = f"{name}_{cond}"
        write_csv(
            out / f"history_{tag}.csv",
            {
                "t_s": r.t,
                "phase": r.phase,
                **{f"q{i}": r.q[:, i] for i in range(6)},
                **{f"tau_{jn}_Nm": r.tau[:, j] for j, jn in enumerate(JOINTS)},
                "grf_x_N": r.grf[:, 0],
                "grf_z_N": r.grf[:, 1],
                "cop_m": r.cop,
                "x_zmp_m": r.x_zmp,
                "phi_x": r.phi_x,
                "impulse_history_Ns": r.impulse_history,
            },
        )
        # stick figures (source Fig. 7-8 a)
        idx = np.flatnonzero(r.phase >= 2)
        sel = idx[np.linspace(0, len(idx) - 1, cfg.n_frames).astype(int)]
        pts = np.asarray(points(r.q[sel]))
        fig, axes = plt.subplots(1, 3, figsize=(15, 4))
        cmap = plt.get_cmap("viridis")
        for k, P in enumerate(pts):
            axes[0].plot(P[:, 0], P[:, 1], "-o", ms=2, color=cmap(k / max(1, len(pts) - 1)))
        axes[0].axhline(0, color="k", lw=0.8)
        axes[0].set_aspect("equal")
        axes[0].set_title(f"{name}, {cond} joints: phases 2-4")
        ok = r.phase >= 2
        axes[1].plot(r.t[ok], np.clip(r.phi_x[ok], -2, 1.05))
        axes[1].axhline(0, color="r", lw=0.8)
        axes[1].set_xlabel("t (s)")
        axes[1].set_ylabel("Phi_x (clipped to [-2, 1.05])")
        ih = (r.phase == 2) | (r.phase == 3)
        axes[2].plot(r.t[ih], r.impulse_history[ih])
        axes[2].set_xlabel("t (s)")
        axes[2].set_ylabel("impulse history (N s)")
        figure(out / f"landing_{tag}.png", fig)

    notes = [
        f"Full landings (phases 1-4) from {cfg.drop_height:g} m, zmp_mode={cfg.zmp_mode}, "
        f"omega={cfg.omega:g} rad/s, phase-3 depth {cfg.depth:g} m, rise {cfg.rise_time:g} s "
        "(`zmp.landing.simulate`, both postures vmapped, both joint conditions).",
        "",
        "| posture | joints | min Phi_x (3-4) | final Phi_x | heel impulse (N s) | peak hip / knee / ankle torque (N m) |",
        "|---|---|---|---|---|---|",
    ]
    for name in POSTURE_NAMES:
        for cond in ("free", "locked"):
            pre = f"{name}." if cond == "free" else f"{name}.locked."
            notes.append(
                f"| {name} | {cond} | {summary[pre + 'min_stability_index_phase34']:.3g} | "
                f"{summary[pre + 'final_stability_index']:.3g} | {summary[pre + 'heel_impulse_Ns']:.3g} | "
                + " / ".join(f"{summary[pre + f'peak_{j}_torque_Nm']:.0f}" for j in JOINTS)
                + " |"
            )
    # numbers of the discussion, from the run: top-point speed after heel strike, the ZMP's
    # excursion early in phase 3, the phase-2 support length and stability index
    v_heel, min3, sup2, min2 = {}, {}, [], []
    for (name, cond), r in res.items():
        i3 = int(np.flatnonzero(r.phase == 3)[0])
        v_heel[name, cond] = float(np.linalg.norm(r.qd[i3, :2]))
        min3[name, cond] = float(np.nanmin(r.phi_x[r.phase == 3]))
        sup2.append(float(np.min(2 * r.x_bsr[r.phase == 2])))
        min2.append(float(np.nanmin(r.phi_x[r.phase == 2])))
    free = [(n, "free") for n in POSTURE_NAMES]
    tipping3 = [n for n, c in free if min3[n, c] < 0]
    notes += [
        "",
        "Where Phi_x < 0 the prescribed motion would tip the body (the ZMP leaves the foot); it "
        "is reported, never clipped in the data (the plot clips for readability). The phase-3 "
        "task (a quintic that absorbs the post-heel-strike velocity over 2 d3 / |v0z|) is "
        "violent for the free-joint landings: the top point still moves at "
        + " and ".join(f"{v_heel[k]:.2g} m/s ({k[0]})" for k in free)
        + " after heel strike (locked: "
        + " and ".join(f"{v_heel[n, 'locked']:.2g} m/s ({n})" for n in POSTURE_NAMES)
        + "); the smallest Phi_x in phase 3 is "
        + " and ".join(f"{min3[k]:.3g} ({k[0]})" for k in free)
        + (
            f" with free joints, so the ZMP leaves the foot early in phase 3 ({', '.join(tipping3)})"
            if tipping3
            else " with free joints (the ZMP stays on the foot)"
        )
        + ", as the spec anticipates. Phase 2's support is the small toe region growing as the "
        f"foot rolls (at least {100 * min(sup2):.2g} cm long), so Phi_x there falls to "
        f"{min(min2):.3g}. The source's figures are not quoted numerically in the spec.",
    ]
    (out / "notes.md").write_text("\n".join(notes) + "\n")
    return summary


# ----------------------------------------------------------------------------- 3. optimisation


@dataclasses.dataclass(frozen=True)
class OptimizationConfig:
    n_starts: int = 1000
    iterations: int = 15
    learning_rate: float = 0.02
    seed: int = 0
    drop_height: float = 1.0
    steps: tuple[int, int, int, int] = (450, 50, 200, 800)
    weights: tuple[float, float, float, float, float] = (1.0, 1.0, 1.0, 100.0, 100.0)
    phi_threshold: float = 0.2
    lean_range_deg: tuple[float, float] = (0.0, 40.0)
    hip_range_deg: tuple[float, float] = (0.0, 90.0)
    knee_range_deg: tuple[float, float] = (0.0, 110.0)
    foot_range_deg: tuple[float, float] = (10.0, 50.0)

    def validate(self):
        if self.n_starts < 1 or self.iterations < 0:
            raise ValueError("n_starts must be >= 1 and iterations >= 0")
        for k in ("lean_range_deg", "hip_range_deg", "knee_range_deg", "foot_range_deg"):
            lo, hi = getattr(self, k)
            if not lo < hi:
                raise ValueError(f"{k} must be (low, high) with low < high, got {(lo, hi)}")
        if self.foot_range_deg[0] <= 0:
            raise ValueError("foot_range_deg must be > 0 (the toe lands first)")


def _box_projection(lo, hi):
    """An optax transformation that clips the updated parameters into the box [lo, hi].

    Chained after an optimiser it turns it into its projected form: the update becomes
    ``clip(params + u, lo, hi) - params``.
    """
    import jax.numpy as jnp
    import optax

    def init(params):
        return optax.EmptyState()

    def update(updates, state, params):
        return jnp.clip(params + updates, lo, hi) - params, state

    return optax.GradientTransformation(init, update)


@study("landing_optimization", OptimizationConfig)
def run_optimization(cfg: OptimizationConfig, out: Path) -> dict:
    _setup()
    import jax
    import jax.numpy as jnp
    import matplotlib.pyplot as plt
    import optax

    from jaxkin import optimize
    from jaxkin.mechanisms import landing_body as lb
    from zmp import landing

    d = lb.Design.paper()
    lo = jnp.deg2rad(
        jnp.array(
            [
                cfg.lean_range_deg[0],
                cfg.hip_range_deg[0],
                cfg.knee_range_deg[0],
                cfg.foot_range_deg[0],
            ]
        )
    )
    hi = jnp.deg2rad(
        jnp.array(
            [
                cfg.lean_range_deg[1],
                cfg.hip_range_deg[1],
                cfg.knee_range_deg[1],
                cfg.foot_range_deg[1],
            ]
        )
    )
    opts = dict(steps=tuple(cfg.steps), phi_threshold=cfg.phi_threshold)
    w = jnp.asarray(cfg.weights)

    def obj(a, lk):
        m = landing.metrics(d, a, cfg.drop_height, locked=lk, **opts)
        J = (
            w[0] * m["toe_impulse"]
            + w[1] * m["heel_impulse"]
            + w[2] * m["max_joint_impulse"]
            + w[3] * m["penalty_phi"]
            + w[4] * m["penalty_tau"]
        )
        J = jnp.where(jnp.isfinite(J), J, 1e6)
        return J, m

    # projected Adam (the joint ranges as a box): optax.adam, then the step clipped into [lo, hi]
    opt = optax.chain(optax.adam(cfg.learning_rate), _box_projection(lo, hi))
    descend = jax.jit(
        lambda A, lk: optimize.multistart(lambda a: obj(a, lk)[0], A, opt, cfg.iterations).params
    )
    evaluate = jax.jit(jax.vmap(obj, in_axes=(0, None)))
    rng = np.random.default_rng(cfg.seed)
    A0 = jnp.asarray(lo + (hi - lo) * rng.uniform(size=(cfg.n_starts, 4)))
    named = jnp.stack([lb.posture_angles(n) for n in POSTURE_NAMES])
    summary, fronts, split = {}, {}, {}
    for cond, lk in progress(
        (("free", jnp.zeros(3, bool)), ("locked", jnp.ones(3, bool))), desc="optimise"
    ):
        A = descend(A0, lk) if cfg.iterations > 0 else A0
        # the final starts and the named postures in one evaluation
        J_all, m_all = evaluate(jnp.concatenate([A, named]), lk)
        n = cfg.n_starts
        J, Jn = J_all[:n], J_all[n:]
        m = {k: v[:n] for k, v in m_all.items()}
        mn = {k: v[n:] for k, v in m_all.items()}
        J, Jn = np.asarray(J), np.asarray(Jn)
        k = int(np.nanargmin(J))
        pre = "" if cond == "free" else "locked."
        summary[pre + "best.objective"] = float(J[k])
        for i, nm in enumerate(("lean", "hip", "knee", "foot")):
            summary[pre + f"best.{nm}_deg"] = float(np.rad2deg(A[k, i]))
        summary[pre + "best.toe_impulse_Ns"] = float(m["toe_impulse"][k])
        summary[pre + "best.heel_impulse_Ns"] = float(m["heel_impulse"][k])
        summary[pre + "best.min_stability_index_phase34"] = float(m["min_phi_34"][k])
        for i, nm in enumerate(POSTURE_NAMES):
            summary[pre + f"{nm}.objective"] = float(Jn[i])
            summary[pre + f"{nm}.min_stability_index_phase34"] = float(mn["min_phi_34"][i])
        imp = np.asarray(m["toe_impulse"] + m["heel_impulse"] + m["max_joint_impulse"])
        stab = np.asarray(m["min_phi_34"])
        fronts[cond] = (imp, stab)
        pen = cfg.weights[3] * float(m["penalty_phi"][k]) + cfg.weights[4] * float(
            m["penalty_tau"][k]
        )
        split[cond] = (float(imp[k]), pen, float(J[k]))
        write_csv(
            out / f"starts_{cond}.csv",
            {
                "objective": J,
                **{
                    f"{nm}_deg": np.rad2deg(np.asarray(A[:, i]))
                    for i, nm in enumerate(("lean", "hip", "knee", "foot"))
                },
                "impulse_sum_Ns": imp,
                "min_phi_34": stab,
            },
        )
    summary["n_starts"] = cfg.n_starts
    # Pareto plot: impulse against stability, both joint conditions
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, cond in zip(axes, ("free", "locked")):
        imp, stab = fronts[cond]
        ok = np.isfinite(imp) & np.isfinite(stab)
        ax.scatter(imp[ok], np.clip(stab[ok], -50, 1), s=6, alpha=0.5)
        # non-dominated set: lower impulse, higher stability
        order = np.argsort(imp[ok])
        best, front = -np.inf, []
        for i in order:
            if stab[ok][i] > best:
                best = stab[ok][i]
                front.append(i)
        ax.plot(imp[ok][front], np.clip(stab[ok][front], -50, 1), "r.-", label="Pareto front")
        ax.set_xlabel("toe + heel + max joint impulse (N s)")
        ax.set_ylabel("min Phi_x in phases 3-4 (clipped at -50)")
        ax.set_title(f"{cond} joints")
        ax.legend()
    figure(out / "pareto.png", fig)
    notes = [
        f"Projected Adam (optax, lr {cfg.learning_rate:g}, {cfg.iterations} iterations) from "
        f"{cfg.n_starts} random starts at once (`jaxkin.optimize.multistart`: `jax.vmap` of "
        "`jax.value_and_grad` through the whole landing, steps per phase "
        f"{tuple(cfg.steps)}), for free and locked joints.",
        "",
        "| joints | best objective | lean / hip / knee / foot (deg) | straight | bent |",
        "|---|---|---|---|---|",
    ]
    for cond in ("free", "locked"):
        pre = "" if cond == "free" else "locked."
        notes.append(
            f"| {cond} | {summary[pre + 'best.objective']:.4g} | "
            + " / ".join(
                f"{summary[pre + f'best.{n}_deg']:.1f}" for n in ("lean", "hip", "knee", "foot")
            )
            + f" | {summary[pre + 'straight.objective']:.4g} | {summary[pre + 'bent.objective']:.4g} |"
        )
    notes += [
        "",
        "The objective is w_toe |P_toe| + w_heel |P_heel| + w_int max |P_joint| + w_phi int "
        f"relu({cfg.phi_threshold:g} - Phi_x)^2 dt + w_tau int sum relu(|tau|/tau_max - 1)^2 dt "
        f"(weights {tuple(cfg.weights)}). Starts whose landing diverges (non-finite objective) "
        "are given the objective 1e6 (and a zero gradient for that step). The answer depends on the "
        "joint condition: at the best start the impulses (toe + heel + largest joint) are "
        + "; ".join(
            f"{cond} {split[cond][0]:.3g} N s against a penalty term of {split[cond][1]:.3g} "
            f"(objective {split[cond][2]:.4g})"
            for cond in ("free", "locked")
        )
        + f", a ratio of {split['locked'][0] / split['free'][0]:.3g} in the impulses.",
    ]
    (out / "notes.md").write_text("\n".join(notes) + "\n")
    return summary


# ----------------------------------------------------------------------------- 4. MuJoCo

JOINT_CONDITIONS = ("free", "locked")
TOE_CONTACTS = ("frictionless", "sticking")


@dataclasses.dataclass(frozen=True)
class MujocoConfig:
    """The MuJoCo drop of the body (spec section 7.4).

    Attributes:
        drop_height: toe height at release, m (the flight is exact: the drop starts ``gap`` above
            the floor at the free-fall speed).
        posture: touchdown posture name (``landing_body.POSTURES``).
        mu: Coulomb friction of every contact geom (floor, toe, heel) and of the closed form.
        timestep: MuJoCo step, s.
        contact_timeconst: solref time constant of the (critically damped) soft contact, s.
        sphere_radius: radius of the toe and heel contact spheres, m. The friction force acts at
            the sphere's bottom, a lever arm of about this radius below the toe point: keep it
            small against the foot (a 2 mm sphere moves the free sticking impulse by ~2 %).
        gap: start height of the sphere above the floor, m.
        servo_kp: position-servo stiffnesses of the compliant-joint illustration, N m/rad.
        window: fixed integration window of the illustration (and of the rigid-limit drops, for
            comparison), s.
    """

    drop_height: float = 1.0
    posture: str = "bent"
    mu: float = 0.8
    timestep: float = 1e-5
    contact_timeconst: float = 5e-4
    sphere_radius: float = 2e-4
    gap: float = 1e-4
    servo_kp: tuple[float, ...] = (0.0, 10.0, 100.0, 1000.0, 1e4, 1e5, 1e6)
    window: float = 0.003

    def validate(self):
        from jaxkin.mechanisms.landing_body import POSTURES

        if self.posture not in POSTURES:
            raise ValueError(f"posture must be one of {sorted(POSTURES)}, got {self.posture!r}")
        if self.contact_timeconst < 2 * self.timestep:
            raise ValueError("contact_timeconst must be >= 2 timestep (MuJoCo's stability rule)")
        if any(k < 0 for k in self.servo_kp):
            raise ValueError("servo_kp must be >= 0")
        for k in ("window", "timestep", "drop_height", "sphere_radius", "gap"):
            if not getattr(self, k) > 0:
                raise ValueError(f"{k} must be > 0, got {getattr(self, k)}")
        if self.mu < 0:
            raise ValueError(f"mu must be >= 0, got {self.mu}")


def _mjcf_drop(d, q_touch, cfg, joints, contact, kp=None):
    """The exported MJCF with a floor, toe and heel contact spheres and the joint condition.

    Args:
        d: the landing_body Design; q_touch: (6,) the touchdown configuration.
        joints: "free" (hip, knee, ankle passive, no actuator), "locked" (the three joints
            removed: one rigid body in the touchdown posture) or "servo" (position servos of
            stiffness ``kp`` holding the posture).
        contact: "frictionless" (condim 1) or "sticking" (condim 3, elliptic cone, mu).
    """
    import xml.etree.ElementTree as ET

    import jaxkin as jk
    from jaxkin.mechanisms import landing_body as lb

    root = ET.fromstring(jk.export.to_mjcf(lb.build(d), name="landing", timestep=cfg.timestep))
    opt = root.find("option")
    for flag in opt.findall("flag"):
        opt.remove(flag)  # contacts on
    opt.set("integrator", "implicitfast")
    if contact == "sticking":
        opt.set("cone", "elliptic")
    geom = dict(
        condim="1" if contact == "frictionless" else "3",
        friction=f"{cfg.mu:.17g} 0.005 0.0001",
        solref=f"{cfg.contact_timeconst:.17g} 1",
    )
    world = root.find("worldbody")
    world.insert(0, ET.Element("geom", name="floor", type="plane", size="5 5 0.1", **geom))
    bodies = {j.get("name"): b for b in root.iter("body") for j in b.findall("joint")}
    foot = bodies["j5"]
    r = f"{cfg.sphere_radius:.17g}"
    toe = f"{float(d.length[3]):.17g} 0 0"  # the toe at (l_ft, 0, 0) of the foot body
    for i, (name, pos) in enumerate((("toe", toe), ("heel", "0 0 0"))):
        foot.insert(
            i, ET.Element("geom", name=name, type="sphere", size=r, pos=pos, mass="0", **geom)
        )
    if joints == "locked":
        for k in (3, 4, 5):  # weld each link at its touchdown angle about -y
            body = bodies[f"j{k}"]
            body.remove(body.find("joint"))
            th = float(q_touch[k])
            body.set("quat", f"{np.cos(th / 2):.17g} 0 {-np.sin(th / 2):.17g} 0")
    elif joints == "servo":
        act = ET.SubElement(root, "actuator")
        for k in (3, 4, 5):
            ET.SubElement(act, "position", joint=f"j{k}", kp=f"{kp:.17g}", ctrllimited="false")
    return ET.tostring(root, encoding="unicode")


def _mujoco_drop(d, q_touch, cfg, joints, contact, kp=None):
    """Drop the body onto the floor; the toe's normal impulse to the end of compression.

    The impulse is summed from first contact until the toe's normal velocity is back to zero (the
    end of compression: the rigid impact's instant), so that the soft contact's rebound is not
    counted. The contact continues to the end of the restitution phase (toe force back to zero,
    at most 10 contact time constants) and to the fixed window.

    Returns:
        dict: toe_normal_impulse_Ns (to the end of compression), compression_time_s,
        impact_speed_mps, rebound_speed_mps (largest upward toe speed after compression, in
        contact), restitution (their ratio), window_impulse_Ns (over ``cfg.window`` from first
        contact), contact_impulse_z_Ns (every contact's vertical force over the compression),
        momentum_change_Ns (m dv_com,z + m g t over the compression) and momentum_residual_Ns.
    """
    import mujoco

    mm = mujoco.MjModel.from_xml_string(_mjcf_drop(d, q_touch, cfg, joints, contact, kp))
    md = mujoco.MjData(mm)
    dt, g = cfg.timestep, float(d.gravity)
    m_tot = float(np.sum(d.mass))
    q0 = np.asarray(q_touch, float)[: mm.nq].copy()
    q0[1] += cfg.sphere_radius + cfg.gap
    v = np.sqrt(2 * g * cfg.drop_height)
    md.qpos[:] = q0
    md.qvel[:] = 0.0
    md.qvel[1] = -np.sqrt(max(v * v - 2 * g * cfg.gap, 0.0))  # the free-fall speed at the gap
    if joints == "servo":
        md.ctrl[:] = np.asarray(q_touch)[3:]
    toe_id = mujoco.mj_name2id(mm, mujoco.mjtObj.mjOBJ_GEOM, "toe")
    f6, vel, jac = np.zeros(6), np.zeros(6), np.zeros((3, mm.nv))

    def vz_com(qvel):  # the COM's vertical velocity at the state mj_step just evaluated
        mujoco.mj_jacSubtreeCom(mm, md, jac, 1)
        return float((jac @ qvel)[2])

    k0 = k_end = None
    P = P_win = Pz = 0.0
    rebound, vz0, vcom0, vcom1 = 0.0, None, None, None
    n_rest = int(round(10 * cfg.contact_timeconst / dt))
    n_max = int(round((0.05 + cfg.window) / dt))
    for k in range(n_max):
        qvel = md.qvel.copy()  # state k (mj_step evaluates forces and velocities at state k)
        mujoco.mj_step(mm, md)
        Fn = Fz = 0.0
        for c in range(md.ncon):
            con = md.contact[c]
            mujoco.mj_contactForce(mm, md, c, f6)
            Fz += float((con.frame.reshape(3, 3).T @ f6[:3])[2])  # contact frame -> world
            if toe_id in (con.geom1, con.geom2):
                Fn += f6[0]
        mujoco.mj_objectVelocity(mm, md, mujoco.mjtObj.mjOBJ_GEOM, toe_id, vel, 0)
        vz = float(vel[5])  # the toe's normal (world z) velocity at state k
        if k0 is None:
            if Fn <= 0:
                continue
            k0, vz0, vcom0 = k, vz, vz_com(qvel)
        if k_end is None and vz >= 0:
            k_end, vcom1 = k, vz_com(qvel)
        if k_end is None:
            P += Fn * dt
            Pz += Fz * dt
        elif k - k_end <= n_rest and Fn > 0:
            rebound = max(rebound, vz)
        if (k - k0) * dt < cfg.window:
            P_win += Fn * dt
        elif k_end is not None and (Fn <= 0 or k - k_end > n_rest):
            break
    if k0 is None or k_end is None:
        raise RuntimeError(
            f"MuJoCo drop ({joints}, {contact}): no complete toe compression in {n_max * dt:g} s"
        )
    t_c = (k_end - k0) * dt
    dp = m_tot * (vcom1 - vcom0) + m_tot * g * t_c
    return dict(
        toe_normal_impulse_Ns=P,
        compression_time_s=t_c,
        impact_speed_mps=-vz0,
        rebound_speed_mps=rebound,
        restitution=rebound / -vz0,
        window_impulse_Ns=P_win,
        contact_impulse_z_Ns=Pz,
        momentum_change_Ns=dp,
        momentum_residual_Ns=abs(dp - Pz),
    )


@study("landing_mujoco", MujocoConfig)
def run_mujoco(cfg: MujocoConfig, out: Path) -> dict:
    _setup()
    import matplotlib.pyplot as plt

    from jaxkin.mechanisms import landing_body as lb
    from zmp import landing

    d = lb.Design.paper()
    q_touch = np.asarray(lb.posture(d, cfg.posture))  # raises naming an unknown posture
    summary, cases = {}, []
    for joints in JOINT_CONDITIONS:
        for contact in TOE_CONTACTS:
            rep, res = landing.toe_impact(
                d, cfg.posture, cfg.drop_height, joints == "locked", contact, 0.0, cfg.mu
            )
            cf = float(rep.normal_impulse)
            mj = _mujoco_drop(d, q_touch, cfg, joints, contact)
            pre = f"{joints}.{contact}."
            summary[f"closed_form.{pre}toe_normal_impulse_Ns"] = cf
            if contact == "sticking":
                summary[f"closed_form.{pre}in_friction_cone"] = bool(res.in_cone)
            for k, val in mj.items():
                summary[f"mujoco.{pre}{k}"] = float(val)
            err = mj["toe_normal_impulse_Ns"] / cf - 1.0
            summary[f"mujoco.{pre}relative_error"] = err
            cases.append((joints, contact, cf, mj, err, bool(res.in_cone)))
    summary["mujoco.max_abs_relative_error"] = max(abs(c[4]) for c in cases)

    # compliant joints (illustration): position servos of growing stiffness, frictionless toe
    rows = []
    for kp in progress(cfg.servo_kp, desc="servo stiffness"):
        mj = _mujoco_drop(d, q_touch, cfg, "servo", "frictionless", kp)
        rows.append((kp, mj["toe_normal_impulse_Ns"], mj["window_impulse_Ns"]))
        summary[f"servo.kp_{kp:g}.toe_impulse_compression_Ns"] = mj["toe_normal_impulse_Ns"]
        summary[f"servo.kp_{kp:g}.toe_impulse_window_Ns"] = mj["window_impulse_Ns"]
    kps = np.array([r[0] for r in rows])
    write_csv(
        out / "mujoco_impulse.csv",
        {
            "servo_kp_Nm_per_rad": kps,
            "toe_impulse_compression_Ns": [r[1] for r in rows],
            "toe_impulse_window_Ns": [r[2] for r in rows],
        },
    )
    P_free = summary["closed_form.free.frictionless.toe_normal_impulse_Ns"]
    P_lock = summary["closed_form.locked.frictionless.toe_normal_impulse_Ns"]
    fig, ax = plt.subplots(figsize=(6, 4))
    x = np.maximum(kps, 1e-1)
    ax.semilogx(x, [r[1] for r in rows], "o-", label="servos: to the end of compression")
    ax.semilogx(x, [r[2] for r in rows], "s--", label=f"servos: {cfg.window * 1e3:g} ms window")
    ax.axhline(P_free, color="g", ls="--", label="closed form, free")
    ax.axhline(P_lock, color="r", ls="--", label="closed form, locked")
    for joints, color in (("free", "g"), ("locked", "r")):
        v = summary[f"mujoco.{joints}.frictionless.toe_normal_impulse_Ns"]
        ax.axhline(v, color=color, ls=":", label=f"MuJoCo rigid limit, {joints}")
    ax.set_xlabel("servo stiffness kp (N m/rad; 0 plotted at 0.1)")
    ax.set_ylabel("toe normal impulse (N s)")
    ax.legend(fontsize=7)
    figure(out / "mujoco_impulse.png", fig)
    (out / "notes.md").write_text(_mujoco_notes(cfg, d, cases, rows, summary) + "\n")
    return summary


def _mujoco_notes(cfg, d, cases, rows, summary):
    """notes.md of landing_mujoco: every number from the run."""
    worst = summary["mujoco.max_abs_relative_error"]
    lines = [
        f"The body exported with `jk.export.to_mjcf`, a floor and two contact spheres of radius "
        f"{cfg.sphere_radius * 1e3:g} mm (toe, heel), mu = {cfg.mu:g} on every geom, soft contact "
        f"(solref time constant {cfg.contact_timeconst:g} s, damping ratio 1), time step "
        f"{cfg.timestep:g} s, dropped in the {cfg.posture} posture from {cfg.drop_height:g} m "
        f"(started {cfg.gap:g} m above the floor at the free-fall speed). Rigid limits: `locked` "
        "removes hip, knee and ankle (one rigid body), `free` leaves them passive with no "
        "actuator; `frictionless` is condim 1, `sticking` condim 3 with the elliptic cone. The "
        "toe's normal force is summed from first contact to the end of compression (the toe's "
        "normal velocity back to zero), the rigid impact's instant.",
        "",
        "| joints | contact | closed form (N s) | MuJoCo (N s) | error | compression (ms) | "
        "rebound / impact speed | fixed-window impulse (N s) | momentum residual (N s) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for joints, contact, cf, mj, err, _ in cases:
        lines.append(
            f"| {joints} | {contact} | {cf:.4g} | {mj['toe_normal_impulse_Ns']:.4g} | "
            f"{100 * err:+.2f} % | {mj['compression_time_s'] * 1e3:.3g} | "
            f"{mj['rebound_speed_mps']:.3g} / {mj['impact_speed_mps']:.3g} m/s "
            f"(e = {mj['restitution']:.3g}) | {mj['window_impulse_Ns']:.4g} | "
            f"{mj['momentum_residual_Ns']:.2g} |"
        )
    slides = [f"{j}" for j, c, _, _, _, ok in cases if c == "sticking" and not ok]
    k_hi, a_hi, b_hi = max(rows, key=lambda r: r[0])
    P_free = summary["closed_form.free.frictionless.toe_normal_impulse_Ns"]
    P_lock = summary["closed_form.locked.frictionless.toe_normal_impulse_Ns"]
    lines += [
        "",
        f"The rigid-limit MuJoCo impulses agree with the closed forms to {100 * worst:.2g} % "
        "at most. The momentum check compares m dv_com,z + m g t over the compression with the "
        "summed vertical force of every contact (residual in the table). The soft contact "
        "rebounds (restitution e above, while the closed form uses e = 0), so a fixed window "
        f"of {cfg.window * 1e3:g} ms counts up to (1 + e) times the impulse plus the later "
        "loading (last columns)."
        + (
            f" With mu = {cfg.mu:g} the sticking impulse of the "
            + " and ".join(slides)
            + " joints leaves the friction cone: the closed form is the Coulomb sliding "
            "impulse there (and MuJoCo's elliptic cone slides too)."
            if slides
            else f" With mu = {cfg.mu:g} every sticking impulse lies inside the friction cone."
        ),
        "",
        "Compliant joints (illustration only, frictionless toe): position servos of stiffness "
        "kp holding the posture. A servo stores part of the impact energy and returns it later, "
        "so the toe's compression ends (the foot stops) before the body is stopped, and a fixed "
        f"window counts the returned energy: the stiffest servo (kp = {k_hi:g} N m/rad) gives "
        f"{a_hi:.4g} N s to the end of compression and {b_hi:.4g} N s over the window, against "
        f"the rigid limits {P_free:.4g} (free) and {P_lock:.4g} N s (locked) of the closed form.",
        "",
        "| servo kp (N m/rad) | to the end of compression (N s) | over the window (N s) |",
        "|---|---|---|",
    ]
    lines += [f"| {k:g} | {a:.4g} | {b:.4g} |" for k, a, b in rows]
    return "\n".join(lines)
