"""Landing studies (landing_body spec section 7): impulses, full landings, posture optimisation,
and a MuJoCo drop test.

Studies: ``landing_impulses``, ``landing_simulation``, ``landing_optimization``,
``landing_mujoco``.
"""

from __future__ import annotations

import dataclasses
import time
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
    """The full landings (spec section 7.2).

    Attributes:
        drop_height, depth, rise_time, omega, zmp_mode, stand_fraction, steps: as
            ``zmp.landing.simulate`` (rise_time 1.2 s and stand_fraction 0.95 are the landing's
            [choice] defaults; the spec's 0.8 s and "rise by d3" are variants of the sensitivity).
        n_frames: stick figures per panel.
        sensitivity: run the one-at-a-time variations of the resolution's parameters (one
            compiled call, both postures, free joints).
        refine_factor: rerun phases 2-3 with this many times the steps (0: skip) to show which
            reported values depend on the step size.
    """

    drop_height: float = 1.0
    depth: float = 0.35
    rise_time: float = 1.2
    omega: float = 4.0
    zmp_mode: str = "com_servo"
    stand_fraction: float = 0.95
    steps: tuple[int, int, int, int] = (450, 50, 200, 800)
    n_frames: int = 12
    sensitivity: bool = True
    refine_factor: int = 4

    def validate(self):
        from zmp.landing import ZMP_MODES

        if self.zmp_mode not in ZMP_MODES:
            raise ValueError(f"zmp_mode must be one of {ZMP_MODES}, got {self.zmp_mode!r}")
        if len(self.steps) != 4 or any(s < 1 for s in self.steps):
            raise ValueError(f"steps must be 4 positive integers, got {self.steps}")
        for k in ("drop_height", "depth", "rise_time", "omega"):
            if not getattr(self, k) > 0:
                raise ValueError(f"{k} must be > 0, got {getattr(self, k)}")
        if not 0 < self.stand_fraction <= 1:
            raise ValueError(f"stand_fraction must be in (0, 1], got {self.stand_fraction}")
        if self.refine_factor < 0:
            raise ValueError(f"refine_factor must be >= 0, got {self.refine_factor}")


# the resolution's traced parameters and the one-at-a-time variations of the sensitivity table
_RES_KEYS = (
    "omega",
    "damping",
    "task_damping",
    "task_kp",
    "task_kd",
    "depth",
    "rise_time",
    "stand_fraction",
)
_VARIANTS = (
    ("default", {}),
    ("omega 2 rad/s", {"omega": 2.0}),
    ("omega 8 rad/s", {"omega": 8.0}),
    ("damping 0.03", {"damping": 0.03}),
    ("damping 0.3", {"damping": 0.3}),
    ("task_damping 0.02", {"task_damping": 0.02}),
    ("task_damping 0.2", {"task_damping": 0.2}),
    ("no task feedback", {"task_kp": 0.0, "task_kd": 0.0}),
    ("task feedback x4", {"task_kp": 400.0, "task_kd": 40.0}),
    ("depth 0.25 m", {"depth": 0.25}),
    ("depth 0.5 m", {"depth": 0.5}),
    ("rise 0.8 s (spec)", {"rise_time": 0.8}),
    ("rise 1.6 s", {"rise_time": 1.6}),
    ("no standing cap (spec)", {"stand_fraction": 1.0}),
    ("spec phase 4 (0.8 s, no cap)", {"rise_time": 0.8, "stand_fraction": 1.0}),
)


def _res_params(cfg):
    """The traced resolution parameters: the study's config, else ``zmp.landing``'s defaults."""
    return dict(
        omega=cfg.omega,
        damping=1e-3,
        task_damping=0.05,
        task_kp=100.0,
        task_kd=20.0,
        depth=cfg.depth,
        rise_time=cfg.rise_time,
        stand_fraction=cfg.stand_fraction,
    )


def _simulate_both(cfg, d, steps=None):
    """Both postures x both joint conditions in one compiled call (vmap over postures)."""
    import jax
    import jax.numpy as jnp

    from jaxkin.mechanisms import landing_body as lb
    from zmp import landing

    steps = tuple(cfg.steps) if steps is None else tuple(steps)
    A = jnp.stack([lb.posture_angles(n) for n in POSTURE_NAMES])
    p = _res_params(cfg)
    f = jax.jit(
        jax.vmap(
            lambda a, lk: landing.simulate(
                d, a, cfg.drop_height, locked=lk, zmp_mode=cfg.zmp_mode, steps=steps, **p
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


def _landing_stats(r):
    """Scalar measures of one landing (numpy :class:`zmp.landing.LandingResult`)."""
    phi, ph, tau = r.phi_x, r.phase, np.abs(r.tau)
    m3, m4 = ph == 3, ph == 4

    def mn(m):
        v = phi[m]
        return float(np.min(v)) if np.all(np.isfinite(v)) else float("nan")

    return dict(
        finite=bool(r.finite),
        final=float(phi[-1]),
        min3=mn(m3),
        min4=mn(m4),
        range3=float(np.max(phi[m3]) - np.min(phi[m3]))
        if np.all(np.isfinite(phi[m3]))
        else float("nan"),
        tau3=np.max(tau[m3], axis=0),
        tau4=np.max(tau[m4], axis=0),
        tau=np.max(tau[ph >= 2], axis=0),
        T3=float(r.durations[2]),
    )


def _sensitivity(cfg, d):
    """One-at-a-time variations (``_VARIANTS``) of both postures with free joints, one call.

    Returns:
        list of (label, {posture: stats}).
    """
    import jax
    import jax.numpy as jnp

    from jaxkin.mechanisms import landing_body as lb
    from zmp import landing

    base = _res_params(cfg)
    rows = [dict(base, **v) for _, v in _VARIANTS]
    P = {k: jnp.asarray([r[k] for r in rows]) for k in _RES_KEYS}
    A = jnp.stack([lb.posture_angles(n) for n in POSTURE_NAMES])

    def one(a, p):
        return landing.simulate(
            d, a, cfg.drop_height, zmp_mode=cfg.zmp_mode, steps=tuple(cfg.steps), **p
        )

    f = jax.jit(jax.vmap(jax.vmap(one, in_axes=(0, None)), in_axes=(None, 0)))
    R = jax.device_get(f(A, P))
    out = []
    for i, (label, _) in enumerate(_VARIANTS):
        st = {}
        for k, name in enumerate(POSTURE_NAMES):
            st[name] = _landing_stats(jax.tree_util.tree_map(lambda x: np.asarray(x)[i, k], R))
        out.append((label, st))
    return out


def _landing_figure(path, r, d, name, cond, n_frames, limits):
    """Source Fig. 7-8 style: stick figures (phases 2-3, phase 4), Phi_x over the landing, the
    impulse history of phases 2-3, the joint torques beside the strength reference, the GRF."""
    import jax
    import matplotlib.pyplot as plt

    from jaxkin.mechanisms import landing_body as lb

    points = jax.vmap(lambda q: lb.joint_points(d, q))
    fig, axes = plt.subplots(2, 3, figsize=(16, 8.5))
    cmap = plt.get_cmap("viridis")
    for ax, phases, title in (
        (axes[0, 0], (2, 3), "phases 2-3 (toe contact, cushioning)"),
        (axes[0, 1], (4,), "phase 4 (recovery)"),
    ):
        idx = np.flatnonzero(np.isin(r.phase, phases))
        sel = idx[np.linspace(0, len(idx) - 1, n_frames).astype(int)]
        pts = np.asarray(points(r.q[sel]))
        for k, P in enumerate(pts):
            ax.plot(P[:, 0], P[:, 1], "-o", ms=2, color=cmap(k / max(1, len(pts) - 1)))
        ax.axhline(0, color="k", lw=0.8)
        ax.set_aspect("equal")
        ax.set_title(f"{name}, {cond} joints: {title}")
    ok = r.phase >= 2
    ax = axes[0, 2]
    ax.plot(r.t[ok], r.phi_x[ok], lw=1)
    ax.set_yscale("symlog", linthresh=1.0)
    ax.axhline(1, color="g", lw=0.6)
    ax.axhline(0, color="r", lw=0.8)
    for p in (3, 4):
        ax.axvline(r.t[np.flatnonzero(r.phase == p)[0]], color="0.6", lw=0.6, ls=":")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("Phi_x (symlog; 1 most stable, < 0 off the foot)")
    ax = axes[1, 0]
    ih = (r.phase == 2) | (r.phase == 3)
    ax.plot(r.t[ih], r.impulse_history[ih])
    ax.set_xlabel("t (s)")
    ax.set_ylabel("impulse history (N s), phases 2-3")
    ax = axes[1, 1]
    for j, jn in enumerate(JOINTS):
        (line,) = ax.plot(r.t[ok], r.tau[ok, j], lw=1, label=jn)
        for sgn in (1, -1):
            ax.axhline(sgn * limits[j], color=line.get_color(), lw=0.6, ls="--")
    ax.set_yscale("symlog", linthresh=100.0)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("joint torque (N m; dashed: strength reference)")
    ax.legend()
    ax = axes[1, 2]
    bw = float(np.sum(d.mass)) * float(d.gravity)
    ax.plot(r.t[ok], r.grf[ok, 1] / bw, lw=1)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("vertical ground reaction (body weights)")
    figure(path, fig)


@study("landing_simulation", SimulationConfig)
def run_simulation(cfg: SimulationConfig, out: Path) -> dict:
    _setup()
    from jaxkin.mechanisms import landing_body as lb
    from zmp import landing

    d = lb.Design.paper()
    limits = np.asarray(landing.DEFAULT_TORQUE_LIMITS)
    res = _simulate_both(cfg, d)
    summary = {f"torque_limit_Nm.{jn}": float(limits[j]) for j, jn in enumerate(JOINTS)}
    stats = {}
    for (name, cond), r in res.items():
        pre = f"{name}." if cond == "free" else f"{name}.locked."
        st = stats[name, cond] = _landing_stats(r)
        m34 = r.phase >= 3
        phi = r.phi_x
        summary[pre + "finite"] = st["finite"]
        summary[pre + "min_stability_index_phase34"] = float(np.nanmin(phi[m34]))
        summary[pre + "min_stability_index_phase3"] = st["min3"]
        summary[pre + "min_stability_index_phase4"] = st["min4"]
        summary[pre + "stability_index_range_phase3"] = st["range3"]
        summary[pre + "final_stability_index"] = st["final"]
        summary[pre + "fraction_phase34_tipping"] = float(np.mean(phi[m34] < 0))
        summary[pre + "toe_impulse_Ns"] = float(np.linalg.norm(r.toe.impulse))
        summary[pre + "heel_impulse_Ns"] = float(np.linalg.norm(r.heel.impulse[:2]))
        summary[pre + "heel_impulse_moment_Nms"] = float(r.heel.impulse[2])
        for j, jn in enumerate(JOINTS):
            summary[pre + f"peak_torque_Nm.{jn}"] = float(st["tau"][j])
            summary[pre + f"peak_torque_Nm_phase4.{jn}"] = float(st["tau4"][j])
            summary[pre + f"peak_torque_to_limit.{jn}"] = float(st["tau"][j] / limits[j])
            summary[pre + f"heel_{jn}_impulse_Ns"] = float(r.heel.joint_magnitude[j])
            summary[pre + f"heel_{jn}_rate_jump_radps"] = float(
                r.heel.qd_plus[3 + j] - r.heel.qd_minus[3 + j]
            )
        summary[pre + "toe_phase_duration_s"] = float(r.durations[1])
        summary[pre + "cushion_duration_s"] = float(r.durations[2])
        summary[pre + "recovery_duration_s"] = float(r.durations[3])
        summary[pre + "task_error_m"] = float(r.task_error)
        summary[pre + "toe_slip_speed_mps"] = float(r.toe_slip_speed)
        i2, i3 = (int(np.flatnonzero(r.phase == p)[0]) for p in (2, 3))
        summary[pre + "top_speed_after_heel_mps"] = float(np.linalg.norm(r.qd[i3, :2]))
        summary[pre + "max_joint_rate_phase2_radps"] = float(np.max(np.abs(r.qd[r.phase == 2, 3:])))
        summary[pre + "max_joint_rate_after_heel_radps"] = float(np.max(np.abs(r.heel.qd_plus[3:])))
        m3 = r.phase == 3
        summary[pre + "x_zmp_offset_start_phase3_m"] = float(r.x_zmp[i3] - r.x_msp[i3])
        summary[pre + "min_vertical_grf_bw_phase3"] = float(
            np.min(r.grf[m3, 1]) / (float(np.sum(d.mass)) * float(d.gravity))
        )
        summary[pre + "knee_max_extension_deg"] = float(np.rad2deg(np.max(r.q[r.phase >= 2, 4])))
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
        _landing_figure(out / f"landing_{tag}.png", r, d, name, cond, cfg.n_frames, limits)
    s_rng, b_rng = (summary[f"{n}.stability_index_range_phase3"] for n in POSTURE_NAMES)
    summary["straight_varies_more_early"] = bool(s_rng > b_rng)

    refined = None
    if cfg.refine_factor:
        f = cfg.refine_factor
        st = cfg.steps
        refined = _simulate_both(cfg, d, (st[0], f * st[1], f * st[2], st[3]))
        for name in POSTURE_NAMES:
            rs = _landing_stats(refined[name, "free"])
            pre = f"{name}.refined."
            summary[pre + "min_stability_index_phase3"] = rs["min3"]
            summary[pre + "final_stability_index"] = rs["final"]
            for j, jn in enumerate(JOINTS):
                summary[pre + f"peak_torque_Nm.{jn}"] = float(rs["tau"][j])
            stats[name, "refined"] = rs

    sens = _sensitivity(cfg, d) if cfg.sensitivity else []
    for label, st in sens:
        key = label.split(" (")[0].replace(" ", "_")
        for name in POSTURE_NAMES:
            summary[f"sensitivity.{key}.{name}.final_stability_index"] = st[name]["final"]
            summary[f"sensitivity.{key}.{name}.min_stability_index_phase3"] = st[name]["min3"]
            summary[f"sensitivity.{key}.{name}.max_peak_torque_Nm"] = float(np.max(st[name]["tau"]))
    if sens:
        write_csv(
            out / "sensitivity.csv",
            {
                "variant": [lab for lab, _ in sens for _ in POSTURE_NAMES],
                "posture": [n for _ in sens for n in POSTURE_NAMES],
                "finite": [st[n]["finite"] for _, st in sens for n in POSTURE_NAMES],
                "cushion_s": [st[n]["T3"] for _, st in sens for n in POSTURE_NAMES],
                "min_phi_phase3": [st[n]["min3"] for _, st in sens for n in POSTURE_NAMES],
                "min_phi_phase4": [st[n]["min4"] for _, st in sens for n in POSTURE_NAMES],
                "final_phi": [st[n]["final"] for _, st in sens for n in POSTURE_NAMES],
                **{
                    f"peak_{jn}_Nm": [st[n]["tau"][j] for _, st in sens for n in POSTURE_NAMES]
                    for j, jn in enumerate(JOINTS)
                },
            },
        )
    (out / "notes.md").write_text(
        "\n".join(_simulation_notes(cfg, d, res, summary, stats, sens, limits)) + "\n"
    )
    return summary


def _fmt_tau(t):
    return " / ".join(f"{v:.0f}" for v in t)


def _simulation_notes(cfg, d, res, summary, stats, sens, limits):
    """The study's notes: the table, the findings (with this run's numbers), the locked case."""
    S = summary
    notes = [
        f"Full landings (phases 1-4) from {cfg.drop_height:g} m, zmp_mode={cfg.zmp_mode}, "
        f"omega={cfg.omega:g} rad/s, phase-3 depth {cfg.depth:g} m, rise {cfg.rise_time:g} s to "
        f"at most {cfg.stand_fraction:g} of the reach, steps per phase {tuple(cfg.steps)} "
        "(`zmp.landing.simulate`, both postures vmapped, both joint conditions). Strength "
        "reference: `zmp.landing.DEFAULT_TORQUE_LIMITS` = " + _fmt_tau(limits) + " N m (hip / knee "
        "/ ankle, both legs lumped; a [choice] of about twice one leg's maximum voluntary "
        "torque, the limits of the posture optimisation).",
        "",
        "| posture | joints | min Phi_x phase 3 | min Phi_x phase 4 | final Phi_x | heel impulse (N s) "
        "| peak hip / knee / ankle torque (N m) | phase 4 only (N m) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name in POSTURE_NAMES:
        for cond in ("free", "locked"):
            st = stats[name, cond]
            pre = f"{name}." if cond == "free" else f"{name}.locked."
            notes.append(
                f"| {name} | {cond} | {st['min3']:.3g} | {st['min4']:.3g} | {st['final']:.4f} | "
                f"{S[pre + 'heel_impulse_Ns']:.3g} | {_fmt_tau(st['tau'])} | {_fmt_tau(st['tau4'])} |"
            )
    s_, b_ = (stats[n, "free"] for n in POSTURE_NAMES)
    notes += [
        "",
        "## Findings (free joints)",
        "",
        f"- **Both postures settle**: final Phi_x {s_['final']:.4f} (straight) and "
        f"{b_['final']:.4f} (bent). Two phase-4 choices of the spec were the cause of the earlier "
        "failure (the issue's run: straight 0.418, bent 0.972"
        + (
            "; the spec's phase 4 in this run's sensitivity table: "
            + " and ".join(f"{sens[-1][1][n]['final']:.4f} ({n})" for n in POSTURE_NAMES)
            if sens
            else ""
        )
        + "):",
        "  - *the standing height*: phase 4 rose by d3 back to the heel-strike height. For the "
        "straight posture that height is at 99.9 % of the reach (l_ub + l_th + l_ca above the "
        "ankle), and the trunk ends phase 3 folded forward, so the rise drives the chain through "
        "the stretched-knee singularity (Phi_x fell to about -1e3, the torques spiked). [choice] "
        f"The rise now ends at most at {cfg.stand_fraction:g} of the reach (`stand_fraction`).",
        "  - *the phase-4 length*: the critically damped COM servo (omega = 4 rad/s) keeps "
        "(1 + omega T) exp(-omega T) of its error after T: 17 % after the spec's 0.8 s, 5 % "
        "after 1.2 s. The bent posture ends phase 3 with the COM far behind the foot "
        "(the top point's path carries it back), so 0.8 s left Phi_x at 0.97. [choice] "
        "`rise_time` = 1.2 s.",
        f"- **The straight posture varies more early (the source's ordering)**: the range of "
        f"Phi_x over phase 3 is {s_['range3']:.3g} (straight) against {b_['range3']:.3g} (bent) "
        f"(`straight_varies_more_early` = {S['straight_varies_more_early']}).",
        f"- **Phase 3 tips both postures, and the torques exceed a body's strength there**: "
        f"min Phi_x {s_['min3']:.3g} (straight) and {b_['min3']:.3g} (bent), peak torques "
        f"{_fmt_tau(s_['tau3'])} and {_fmt_tau(b_['tau3'])} N m against the reference "
        f"{_fmt_tau(limits)} (phase 4 stays within it: {_fmt_tau(s_['tau4'])} and "
        f"{_fmt_tau(b_['tau4'])}). The cause is the state handed from phase 2 to phase 3: the "
        "free-joint heel impact stops the foot and leaves the joints spinning (rate jumps "
        + "; ".join(
            f"{n}: " + " / ".join(f"{S[f'{n}.heel_{jn}_rate_jump_radps']:+.3g}" for jn in JOINTS)
            for n in POSTURE_NAMES
        )
        + " rad/s at hip / knee / ankle), which is what a chain of free hinges does when its "
        "end is stopped. The top point then moves at "
        + " and ".join(f"{S[f'{n}.top_speed_after_heel_mps']:.2g} m/s ({n})" for n in POSTURE_NAMES)
        + f", so T3 = 2 d3 / |v0z| is {s_['T3']:.3g} s (straight) and {b_['T3']:.3g} s (bent, "
        f"a peak deceleration of 1.5 |v0| / T3 = "
        f"{1.5 * S['bent.top_speed_after_heel_mps'] / b_['T3']:.3g} m/s^2). The centripetal "
        "and Coriolis terms of those joint rates, not the planned deceleration, put the ZMP "
        "off the foot: at the first instant of phase 3 the planned task acceleration is zero "
        "(the quintic starts at rest in acceleration), yet the ZMP is "
        + " and ".join(
            f"{S[f'{n}.x_zmp_offset_start_phase3_m']:+.3g} m ({n})" for n in POSTURE_NAMES
        )
        + " from the foot's centre (the foot is "
        f"{float(d.length[3]):g} m long). The smallest vertical ground reaction of phase 3 is "
        + " and ".join(
            f"{S[f'{n}.min_vertical_grf_bw_phase3']:.3g} body weights ({n})" for n in POSTURE_NAMES
        )
        + (
            "; where it is negative the plan would need the foot held down, and the ZMP's "
            "denominator passes through zero (Phi_x of -1e3 and below)"
            if min(S[f"{n}.min_vertical_grf_bw_phase3"] for n in POSTURE_NAMES) < 0
            else ""
        )
        + ". No [choice] parameter of the "
        "resolution removes it (table below): it is the free-joint impact model's answer for "
        "these postures, and the posture optimisation is where it is penalised.",
        f"- **The straight knee hyperextends**: the straight posture starts phase 3 with the knee "
        f"{-np.rad2deg(res['straight', 'free'].q[np.flatnonzero(res['straight', 'free'].phase == 3)[0], 4]):.3g} "
        "deg from straight, and the null-space motion carries it through the stretched "
        f"singularity to {S['straight.knee_max_extension_deg']:.3g} deg of hyperextension (the "
        "planar model has no joint range). The torque and ZMP spikes sit at those crossings.",
    ]
    if cfg.refine_factor:
        f = cfg.refine_factor
        rs, rb = stats["straight", "refined"], stats["bent", "refined"]
        notes.append(
            f"- **Step size**: with {f}x the steps in phases 2-3, bent gives min Phi_x "
            f"{rb['min3']:.3g} (from {b_['min3']:.3g}) and peak torques {_fmt_tau(rb['tau'])} "
            f"(from {_fmt_tau(b_['tau'])}): converged. The straight posture's phase-3 spikes are "
            f"not: {rs['min3']:.3g} and {_fmt_tau(rs['tau'])} N m (from {s_['min3']:.3g} and "
            f"{_fmt_tau(s_['tau'])}), since each singularity crossing is shorter than a step; "
            "read its phase-3 extremes as lower bounds. The final Phi_x is the same "
            f"({rs['final']:.4f}, {rb['final']:.4f})."
        )
    if sens:
        notes += [
            "",
            "## Sensitivity (free joints, one parameter at a time, this run)",
            "",
            "| variant | straight: T3 (s), min Phi_x 3, min Phi_x 4, final, peak torques (N m) "
            "| bent: T3, min 3, min 4, final, peak torques |",
            "|---|---|---|",
        ]
        for label, st in sens:
            cells = []
            for n in POSTURE_NAMES:
                x = st[n]
                if not x["finite"]:
                    cells.append("diverged (non-finite histories)")
                else:
                    cells.append(
                        f"{x['T3']:.3g}, {x['min3']:.3g}, {x['min4']:.3g}, {x['final']:.4f}, "
                        f"{_fmt_tau(x['tau'])}"
                    )
            notes.append(f"| {label} | " + " | ".join(cells) + " |")
        notes += [
            "",
            "The straight posture's phase 2 starts at the stretched singularity, so the state "
            "it hands to the heel impact (and with it T3) moves with every parameter of the "
            "resolution, and some variants diverge: `LandingResult.finite` flags them.",
        ]
    # the locked condition, with this run's numbers
    lk = {n: res[n, "locked"] for n in POSTURE_NAMES}
    rigid = {n: float(lk[n].toe.qd_plus[2]) for n in POSTURE_NAMES}
    notes += [
        "",
        "## Locked joints: why the planned continuation cannot be followed",
        "",
        "`locked` is an impact model: the joints are rigid for the instant of each impact, so "
        "the toe impact stops the whole body's normal velocity at once and leaves it one rigid "
        "body turning about the toe at "
        + " and ".join(f"{rigid[n]:+.3g} rad/s ({n})" for n in POSTURE_NAMES)
        + " with zero joint rates. Phases 2-4 are a plan made for the collapsing free-joint "
        "body (the top point keeps its post-impact velocity while the foot rolls). Applied to "
        "the rigid body, that plan demands joint rates of "
        + " and ".join(
            f"{S[f'{n}.locked.max_joint_rate_phase2_radps']:.3g} rad/s ({n})" for n in POSTURE_NAMES
        )
        + " within phase 2 and torques up to "
        + " and ".join(f"{np.max(stats[n, 'locked']['tau']):.3g} N m ({n})" for n in POSTURE_NAMES)
        + " (final Phi_x "
        + " and ".join(f"{stats[n, 'locked']['final']:.3g}" for n in POSTURE_NAMES)
        + "), tens to hundreds of times a body's strength: no body follows it. A body that "
        "stays rigid (the physical reading of `locked` beyond the impact) turns about the toe "
        "until the heel strikes; the locked flat-foot impact then stops it completely, the "
        "landing ends at heel strike and there is no cushioning to resolve. The locked histories "
        "are kept in the CSVs and figures for inspection only; the locked condition's results "
        "are its impulses (study `landing_impulses`, and the toe/heel impulses above).",
    ]
    return notes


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
    # differential evolution on the same objective and box, with this x the gradient run's wall
    # time (compilation included) per joint condition; 0: no baseline
    de_time_factor: float = 1.0
    de_seed: int = 0

    def validate(self):
        if not self.de_time_factor >= 0:
            raise ValueError(f"config key 'de_time_factor' must be >= 0, got {self.de_time_factor}")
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


def forward_mode_gradient(f):
    """``f`` (a scalar of a few parameters) whose gradient comes from forward mode.

    ``jax.grad`` of the wrapped function runs one forward pass with one tangent per parameter
    (4 posture angles) instead of the reverse pass through the landing's 1500-step scans: the
    same gradient to round-off, about half the compile time (measured: 147 s against 284 s for
    the vmapped value and gradient, 200 postures, load 3.5-4.4), the same run time, and no
    residuals stored per step.
    """
    import jax
    import jax.numpy as jnp

    @jax.custom_vjp
    def g(a):
        return f(a)

    def fwd(a):
        E = jnp.eye(a.shape[0], dtype=a.dtype)
        v, t = jax.vmap(lambda e: jax.jvp(f, (a,), (e,)), out_axes=(None, 0))(E)
        return v, t

    def bwd(t, ct):
        return (ct * t,)

    g.defvjp(fwd, bwd)
    return g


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
        lambda A, lk: (
            optimize.multistart(
                forward_mode_gradient(lambda a: obj(a, lk)[0]), A, opt, cfg.iterations
            ).params
        )
    )
    evaluate = jax.jit(jax.vmap(obj, in_axes=(0, None)))
    rng = np.random.default_rng(cfg.seed)
    A0 = jnp.asarray(lo + (hi - lo) * rng.uniform(size=(cfg.n_starts, 4)))
    named = jnp.stack([lb.posture_angles(n) for n in POSTURE_NAMES])
    summary, fronts, split = {}, {}, {}
    for cond, lk in progress(
        (("free", jnp.zeros(3, bool)), ("locked", jnp.ones(3, bool))), desc="optimise"
    ):
        t_grad = time.perf_counter()
        A = descend(A0, lk) if cfg.iterations > 0 else A0
        A = jax.block_until_ready(A)
        wall_grad = time.perf_counter() - t_grad
        # the final starts and the named postures in one evaluation
        J_all, m_all = evaluate(jnp.concatenate([A, named]), lk)
        n = cfg.n_starts
        J, Jn = J_all[:n], J_all[n:]
        m = {k: v[:n] for k, v in m_all.items()}
        mn = {k: v[n:] for k, v in m_all.items()}
        J, Jn = np.asarray(J), np.asarray(Jn)
        k = int(np.nanargmin(J))
        pre = "" if cond == "free" else "locked."
        # feasible landings: finite, Phi_x >= phi_threshold through phases 3-4, every peak
        # torque within the limits
        limits = np.asarray(landing.DEFAULT_TORQUE_LIMITS)

        def feasible(mm, JJ):
            return (
                np.isfinite(JJ)
                & np.asarray(mm["finite"])
                & (np.asarray(mm["min_phi_34"]) >= cfg.phi_threshold)
                & np.all(np.asarray(mm["peak_tau"]) <= limits, axis=1)
            )

        feas = feasible(m, J)
        summary[pre + "wall_s"] = wall_grad
        summary[pre + "evaluations"] = int(cfg.n_starts * (cfg.iterations + 1))
        if cfg.de_time_factor > 0:
            from experiments.landing_baseline import landing_de

            de = landing_de(
                evaluate,
                lk,
                np.asarray(lo),
                np.asarray(hi),
                cfg.n_starts + len(POSTURE_NAMES),
                cfg.de_time_factor * wall_grad,
                cfg.de_seed,
                feasible,
            )
            summary.update({pre + k: v for k, v in de.items()})
        J0, m0 = evaluate(A0, lk)
        summary[pre + "feasible_fraction"] = float(np.mean(feas))
        summary[pre + "n_feasible"] = int(np.sum(feas))
        summary[pre + "start_feasible_fraction"] = float(np.mean(feasible(m0, np.asarray(J0))))
        for i, nm in enumerate(POSTURE_NAMES):
            summary[pre + f"{nm}.feasible"] = bool(feasible(mn, Jn)[i])
        # how far from feasible: the largest torque-to-limit ratio and the smallest Phi_x
        ratio = np.max(np.asarray(m["peak_tau"]) / limits, axis=1)
        summary[pre + "min_peak_torque_to_limit"] = float(np.nanmin(ratio))
        summary[pre + "max_min_stability_index_phase34"] = float(np.nanmax(m["min_phi_34"]))
        if feas.any():
            kf = int(np.flatnonzero(feas)[np.argmin(J[feas])])
            summary[pre + "best_feasible.objective"] = float(J[kf])
            for i, nm in enumerate(("lean", "hip", "knee", "foot")):
                summary[pre + f"best_feasible.{nm}_deg"] = float(np.rad2deg(A[kf, i]))
            summary[pre + "best_feasible.min_stability_index_phase34"] = float(m["min_phi_34"][kf])
            for j, jn in enumerate(JOINTS):
                summary[pre + f"best_feasible.peak_torque_Nm.{jn}"] = float(m["peak_tau"][kf, j])
        else:
            summary[pre + "best_feasible.objective"] = None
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
                **{f"peak_{jn}_Nm": np.asarray(m["peak_tau"][:, j]) for j, jn in enumerate(JOINTS)},
                "feasible": feas.astype(int),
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
    lim = " / ".join(f"{v:.0f}" for v in landing.DEFAULT_TORQUE_LIMITS)
    notes += [
        "",
        f"Feasible landings (finite, Phi_x >= {cfg.phi_threshold:g} through phases 3-4, every "
        f"peak torque of phases 2-4 within {lim} N m):",
        "",
        "| joints | starts feasible before / after | best feasible objective | straight feasible "
        "| bent feasible | closest: smallest peak torque / limit, largest min Phi_x |",
        "|---|---|---|---|---|---|",
    ]
    for cond in ("free", "locked"):
        pre = "" if cond == "free" else "locked."
        bf = summary[pre + "best_feasible.objective"]
        notes.append(
            f"| {cond} | {summary[pre + 'start_feasible_fraction']:.1%} / "
            f"{summary[pre + 'feasible_fraction']:.1%} | "
            + ("none feasible" if bf is None else f"{bf:.4g}")
            + f" | {summary[pre + 'straight.feasible']} | {summary[pre + 'bent.feasible']} | "
            f"{summary[pre + 'min_peak_torque_to_limit']:.3g}, "
            f"{summary[pre + 'max_min_stability_index_phase34']:.3g} |"
        )
    if cfg.de_time_factor > 0:
        notes += [
            "",
            "Gradient-free baseline: scipy.optimize.differential_evolution on the same objective "
            "in the same joint-range box, its population evaluated in the study's compiled batch, "
            f"with {cfg.de_time_factor:g} x the gradient run's wall time (compilation included) "
            "per joint condition:",
            "",
            "| joints | gradient: best objective, wall (s), evaluations | DE: best objective, "
            "wall (s), evaluations, generations, stopped by | DE optimum feasible |",
            "|---|---|---|---|",
        ]
        for cond in ("free", "locked"):
            pre = "" if cond == "free" else "locked."
            notes.append(
                f"| {cond} | {summary[pre + 'best.objective']:.4g}, {summary[pre + 'wall_s']:.0f}, "
                f"{summary[pre + 'evaluations']} | {summary[pre + 'baseline.objective_best']:.4g}, "
                f"{summary[pre + 'baseline.wall_s']:.0f}, {summary[pre + 'baseline.evaluations']}, "
                f"{summary[pre + 'baseline.generations']}, {summary[pre + 'baseline.stopped_by']} | "
                f"{summary[pre + 'baseline.feasible']} |"
            )
    if summary["best_feasible.objective"] is None:
        notes += [
            "",
            "No start ends at a feasible landing with free joints: the free-joint heel impact "
            "leaves the joints spinning and the first milliseconds of phase 3 put the ZMP off "
            "the foot (see `landing_simulation`'s notes); the penalties steer the search but the "
            "constraint cannot be met inside these joint ranges with this landing plan. This is "
            "reported, not tuned away.",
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
