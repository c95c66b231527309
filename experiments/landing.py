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
    notes += [
        "",
        "The joint condition changes the impulse by two orders of magnitude: with free joints "
        "only the light foot (and what the free joints couple to it) is stopped; with locked "
        "joints the whole 55 kg body is one rigid body pivoting on the toe. The source's "
        "published bar values are not quoted in the spec, so no side-by-side table is given; "
        "the source's reduced effective-mass expression (see `impact.contact_impulse`, "
        "variant='source_reduced') is a documented [correction]. With free joints and a "
        "frictionless toe the toe slides forward after the impact (`toe_slip_after_mps` in the "
        "CSV); sticking contact needs more than mu = 0.8 with free joints "
        "(`*.sticking.in_friction_cone`).",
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
    notes += [
        "",
        "Where Phi_x < 0 the prescribed motion would tip the body (the ZMP leaves the foot); it "
        "is reported, never clipped in the data (the plot clips for readability). The phase-3 "
        "task (a quintic that absorbs the post-heel-strike velocity over 2 d3 / |v0z|) is "
        "violent for the free-joint landings (the top point still moves at ~4 m/s at heel "
        "strike), which pushes the ZMP far off the foot early in phase 3, as the spec "
        "anticipates; the COM servo brings it back during phase 4. Phase 2's support is the "
        "small toe region growing as the foot rolls (floor 1 cm), so Phi_x there is very "
        "negative. The source's figures are not quoted numerically in the spec.",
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


@study("landing_optimization", OptimizationConfig)
def run_optimization(cfg: OptimizationConfig, out: Path) -> dict:
    _setup()
    import jax
    import jax.numpy as jnp
    import matplotlib.pyplot as plt
    import optax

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
    opts = dict(steps=tuple(cfg.steps))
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

    vg = jax.jit(jax.vmap(jax.value_and_grad(obj, has_aux=True), in_axes=(0, None)))
    opt = optax.adam(cfg.learning_rate)
    rng = np.random.default_rng(cfg.seed)
    A0 = jnp.asarray(lo + (hi - lo) * rng.uniform(size=(cfg.n_starts, 4)))
    named = jnp.stack([lb.posture_angles(n) for n in POSTURE_NAMES])
    summary, fronts = {}, {}
    for cond, lk in (("free", jnp.zeros(3, bool)), ("locked", jnp.ones(3, bool))):
        A = A0
        state = opt.init(A)
        for _ in progress(range(cfg.iterations), desc=f"optimise ({cond})"):
            (J, _), g = vg(A, lk)
            g = jnp.where(jnp.isfinite(g), g, 0.0)
            upd, state = opt.update(g, state, A)
            A = jnp.clip(optax.apply_updates(A, upd), lo, hi)  # projected Adam: joint ranges
        (J, m), _ = vg(A, lk)
        (Jn, mn), _ = vg(named, lk)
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
        f"{cfg.n_starts} random starts at once (`jax.vmap` of `jax.value_and_grad` through the "
        f"whole landing, steps per phase {tuple(cfg.steps)}), for free and locked joints.",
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
        "relu(0.2 - Phi_x)^2 dt + w_tau int sum relu(|tau|/tau_max - 1)^2 dt (weights "
        f"{tuple(cfg.weights)}). Starts whose landing diverges (non-finite objective) are "
        "given the objective 1e6 and a zero gradient. The answer "
        "depends on the joint condition: with free joints the impulses are a few N s and the "
        "penalties dominate; with locked joints the impulses are two orders of magnitude larger.",
    ]
    (out / "notes.md").write_text("\n".join(notes) + "\n")
    return summary


# ----------------------------------------------------------------------------- 4. MuJoCo


@dataclasses.dataclass(frozen=True)
class MujocoConfig:
    drop_height: float = 1.0
    posture: str = "bent"
    servo_kp: tuple[float, ...] = (0.0, 10.0, 100.0, 1000.0, 1e4, 1e5, 1e6)
    timestep: float = 1e-5
    contact_timeconst: float = 5e-4
    window: float = 0.003
    gap: float = 1e-4

    def validate(self):
        from jaxkin.mechanisms.landing_body import POSTURES

        if self.posture not in POSTURES:
            raise ValueError(f"posture must be one of {sorted(POSTURES)}, got {self.posture!r}")
        if self.contact_timeconst < 2 * self.timestep:
            raise ValueError("contact_timeconst must be >= 2 timestep (MuJoCo's stability rule)")
        if any(k < 0 for k in self.servo_kp):
            raise ValueError("servo_kp must be >= 0")
        if not (self.window > 0 and self.timestep > 0 and self.drop_height > 0):
            raise ValueError("window, timestep and drop_height must be > 0")


def _mjcf_with_contact(model, q0, kp, cfg):
    """The exported MJCF plus a floor, toe/heel contact spheres and position servos."""
    import jaxkin as jk

    xml = jk.export.to_mjcf(model, name="landing", timestep=cfg.timestep)
    tc = cfg.contact_timeconst
    xml = xml.replace('    <flag contact="disable"/>\n', "")
    xml = xml.replace('integrator="RK4"', 'integrator="implicitfast"')
    floor = (
        f'    <geom name="floor" type="plane" size="5 5 0.1" solref="{tc} 1" '
        'friction="0.8 0.005 0.0001"/>\n'
    )
    xml = xml.replace("  <worldbody>\n", "  <worldbody>\n" + floor)
    L_ft = float(model.origin[5][0]) * 0 + float(np.asarray(model.com[5])[0]) * 2  # c = 0.5
    spheres = (
        f'      <geom name="toe" type="sphere" size="0.002" pos="{L_ft} 0 0" mass="0" '
        f'solref="{tc} 1"/>\n'
        f'      <geom name="heel" type="sphere" size="0.002" pos="0 0 0" mass="0" solref="{tc} 1"/>\n'
    )
    key = '<body name="b5"'
    i = xml.index(key)
    j = xml.index("\n", i) + 1
    xml = xml[:j] + spheres + xml[j:]
    act = "".join(
        f'    <position joint="j{k}" kp="{kp:.17g}" ctrlrange="-10 10" ctrllimited="false"/>\n'
        for k in (3, 4, 5)
    )
    xml = xml.replace("</worldbody>\n", "</worldbody>\n  <actuator>\n" + act + "  </actuator>\n")
    return xml


@study("landing_mujoco", MujocoConfig)
def run_mujoco(cfg: MujocoConfig, out: Path) -> dict:
    _setup()
    import matplotlib.pyplot as plt
    import mujoco

    from jaxkin.mechanisms import landing_body as lb

    d = lb.Design.paper()
    model = lb.build(d)
    q_touch = np.asarray(lb.posture(d, cfg.posture))
    kpost = POSTURE_NAMES.index(cfg.posture) if cfg.posture in POSTURE_NAMES else 1
    reps, _ = _toe_impacts(d, "frictionless", cfg.drop_height, 0.0, 0.8)
    P_free = float(reps.normal_impulse[kpost])
    P_lock = float(reps.normal_impulse[2 + kpost])
    reps_s, _ = _toe_impacts(d, "sticking", cfg.drop_height, 0.0, 0.8)
    P_free_s = float(reps_s.normal_impulse[kpost])
    P_lock_s = float(reps_s.normal_impulse[2 + kpost])
    g = float(d.gravity)
    r_sph = 0.002
    summary = {
        "closed_form.free_impulse_Ns": P_free,
        "closed_form.locked_impulse_Ns": P_lock,
        "closed_form.sticking.free_normal_impulse_Ns": P_free_s,
        "closed_form.sticking.locked_normal_impulse_Ns": P_lock_s,
    }
    rows = []
    for kp in progress(cfg.servo_kp, desc="servo stiffness"):
        xml = _mjcf_with_contact(model, q_touch, kp, cfg)
        mm = mujoco.MjModel.from_xml_string(xml)
        md = mujoco.MjData(mm)
        # start just above the ground with the free-fall touchdown velocity (flight is exact)
        q0 = q_touch.copy()
        q0[1] += r_sph + cfg.gap
        v = np.sqrt(2 * g * cfg.drop_height)
        v_gap = np.sqrt(max(v * v - 2 * g * cfg.gap, 0.0))
        md.qpos[:] = q0
        md.qvel[:] = [0.0, -v_gap, 0, 0, 0, 0]
        md.ctrl[:] = q_touch[3:]
        toe_id = mujoco.mj_name2id(mm, mujoco.mjtObj.mjOBJ_GEOM, "toe")
        f6 = np.zeros(6)
        impulse, t_first, heel_touch = 0.0, None, None
        n_max = int(round((0.05 + cfg.window) / cfg.timestep))
        for _ in range(n_max):
            mujoco.mj_step(mm, md)
            Fn_toe = 0.0
            for c in range(md.ncon):
                con = md.contact[c]
                mujoco.mj_contactForce(mm, md, c, f6)
                if toe_id in (con.geom1, con.geom2):
                    Fn_toe += f6[0]
                elif heel_touch is None:
                    heel_touch = md.time
            if Fn_toe > 0 and t_first is None:
                t_first = md.time
            if t_first is not None:
                if md.time - t_first > cfg.window:
                    break
                impulse += Fn_toe * cfg.timestep
        rows.append((kp, impulse, np.nan if heel_touch is None else heel_touch - (t_first or 0)))
        summary[f"kp_{kp:g}.toe_impulse_Ns"] = impulse
    kps = np.array([r[0] for r in rows])
    imps = np.array([r[1] for r in rows])
    write_csv(
        out / "mujoco_impulse.csv",
        {
            "servo_kp_Nm_per_rad": kps,
            "toe_impulse_Ns": imps,
            "heel_touch_after_s": [r[2] for r in rows],
        },
    )
    grav_window = float(np.sum(d.mass)) * g * cfg.window
    summary["gravity_impulse_over_window_Ns"] = grav_window
    summary["weakest.toe_impulse_Ns"] = float(imps[np.argmin(kps)])
    summary["stiffest.toe_impulse_Ns"] = float(imps[np.argmax(kps)])
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.semilogx(np.maximum(kps, 1e-1), imps, "o-", label="MuJoCo, toe impulse over the window")
    ax.axhline(P_free, color="g", ls="--", label="closed form, free")
    ax.axhline(P_lock, color="r", ls="--", label="closed form, locked")
    ax.set_xlabel("servo stiffness kp (N m/rad; 0 plotted at 0.1)")
    ax.set_ylabel("toe normal impulse (N s)")
    ax.legend()
    figure(out / "mujoco_impulse.png", fig)
    notes = [
        f"The body exported with `jk.export.to_mjcf`, a floor and two small contact spheres (toe, "
        f"heel), stiff contact (solref time constant {cfg.contact_timeconst:g} s), position "
        f"servos on hip, knee and ankle holding the {cfg.posture} posture, dropped from "
        f"{cfg.drop_height:g} m (started {cfg.gap:g} m above the floor at the free-fall speed). "
        f"The toe's normal contact force is integrated over {cfg.window * 1e3:g} ms from first "
        "contact.",
        "",
        "| servo kp (N m/rad) | MuJoCo toe impulse (N s) |",
        "|---|---|",
    ]
    notes += [f"| {k:g} | {i:.3g} |" for k, i in zip(kps, imps)]
    notes += [
        "",
        f"Closed form (frictionless): free {P_free:.3g} N s, locked {P_lock:.3g} N s; sticking "
        f"(normal component; MuJoCo's contact has friction 0.8): free {P_free_s:.3g}, locked "
        f"{P_lock_s:.3g} N s. Over the window, gravity "
        f"alone contributes up to m g T = {grav_window:.3g} N s once the body rests on the toe, "
        "so the weak-servo value cannot reach the free limit exactly: in a compliant contact the "
        "free-joint impact is not instantaneous compared with the time the body takes to load "
        "the toe. Stiff servos approach the locked (rigid-body) limit as long as the servo is "
        "much stiffer than the contact over the window. Where the stiffest servo exceeds the "
        "locked value, the likely cause is the compliant (soft-constraint) contact and the "
        "finite servo: the toe penetrates, the body does not stop as one rigid body within the "
        "window, and part of the later loading (heel side rotation, servo-driven joint rebound) "
        "is integrated too; this was not investigated further.",
    ]
    (out / "notes.md").write_text("\n".join(notes) + "\n")
    return summary
