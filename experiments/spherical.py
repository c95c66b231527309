"""Spherical 3-DOF rehabilitation module (Kim 2009): balance, load and cone protocols (spec
section 10), a workspace study and a twist-angle optimisation (beyond the source).

Studies:
    spherical_balance    balance tests, pitch and roll (paper Figs. 3-8)
    spherical_load       damper load tests, pitch/roll x three profiles (paper Figs. 9-12)
    spherical_cone       circular tilt ("cone") load test, variants V1/V2/V3 (paper Figs. 13-15)
    spherical_workspace  conditioning / distance to singularity over tilt x torsion grids
    spherical_optimize   optax optimisation of alpha0..alpha3 (worst-case conditioning with a
                         peak-torque penalty)

Summary keys of the protocol studies: ``<test>.<series>.<stat>`` with stat in t0, tend, min,
max; derived quantities under ``derived.<test>.<name>``. The time and angle of every extreme
(actual angle q(t) and the "linear angle" q0 + D t / T) are in ``extremes.csv``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import sys
from pathlib import Path
from typing import NamedTuple

import numpy as np

from experiments.runner import figure, progress, study, write_csv

PROFILES = ("bangbang", "cubic", "constvel")
AXES = ("pitch", "roll")
CONE_VARIANTS = ("v1", "v2", "v3")
DEG20 = math.radians(20.0)
SOURCE_VALUES = {
    # spec section 14 (the source's printed figures)
    "balance_pitch.plate_torque_n.t0": 217.2,
    "balance_pitch.plate_torque_n.tend": -217.2,
    "load_pitch_bangbang.subject_torque_n.min": -52.4,
}
SOURCE_PEAK_TIME_S = 1.0  # spec 14: time of that peak in the source's figure


def _jax():
    import jax

    jax.config.update("jax_enable_x64", True)
    return jax


def _mods():
    from jaxkin import spatial, trajectory
    from jaxkin.mechanisms import spherical_module as sm

    return sm, spatial, trajectory


def _time(T, dt):
    n = int(math.ceil(T / dt - 1e-9)) + 1  # dt <= requested, both end points
    return np.linspace(0.0, T, n)


def _stats(t, series: dict, test: str) -> dict:
    out = {}
    for name, y in series.items():
        y = np.asarray(y)
        out[f"{test}.{name}.t0"] = float(y[0])
        out[f"{test}.{name}.tend"] = float(y[-1])
        out[f"{test}.{name}.min"] = float(np.min(y))
        out[f"{test}.{name}.max"] = float(np.max(y))
    return out


def _extremes(test, t, q, q_lin, series: dict) -> list[dict]:
    rows = []
    for name, y in series.items():
        y = np.asarray(y)
        for stat, i in (("min", int(np.argmin(y))), ("max", int(np.argmax(y)))):
            rows.append(
                {
                    "test": test,
                    "series": name,
                    "stat": stat,
                    "value": float(y[i]),
                    "t_s": float(t[i]),
                    "angle_deg": float(np.degrees(q[i])),
                    "linear_angle_deg": float(np.degrees(q_lin[i])),
                }
            )
    return rows


def _write_extremes(out: Path, rows: list[dict]):
    import csv

    with open(out / "extremes.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def _axis_rot(spatial, axis):
    if axis not in AXES:
        raise ValueError(f"axis must be one of {AXES}, got {axis!r}")
    return (spatial.rotx, 0) if axis == "pitch" else (spatial.roty, 1)


def _profile(trajectory, name, t_a):
    if name == "cubic":
        return trajectory.cubic
    if name == "bangbang":
        return trajectory.bang_bang
    if name == "constvel":
        return lambda t, q0, q1, T: trajectory.trapezoid(t, q0, q1, T, t_a)
    raise ValueError(f"profile must be one of {PROFILES}, got {name!r}")


def _warn_cond(test, cond):
    cmax = float(np.max(cond))
    if cmax > 1e3:
        print(
            f"warning: {test}: cond(G) reaches {cmax:.3g} (> 1e3, near a singularity)",
            file=sys.stderr,
        )


# ----------------------------------------------------------------------------- protocols


@functools.lru_cache(maxsize=1)
def _kernels():
    """jit(vmap) kernels over time samples, compiled once per static option."""
    jax = _jax()
    sm, _, _ = _mods()

    def balance_one(design, subject, R, w, wd, parallel_axis, plate_offset, g, branch):
        T_in, T_g = sm.plate_wrenches(R, w, wd, subject, parallel_axis, plate_offset, g)
        inert, grav = sm.input_torque_parts(
            design,
            R,
            w,
            wd,
            subject,
            branch,
            parallel_axis=parallel_axis,
            plate_offset=plate_offset,
            g=g,
        )
        rate = sm.jacobian(design, R, branch) @ w
        cond = sm.singularity_measures(design, R, branch)["cond"]
        return R.T @ (T_in - T_g), inert, grav, rate, cond

    def damper_one(design, R, w, damping, branch):
        T = sm.damper_subject_torque(design, R, w, damping, branch, sign="paper")
        Tp, wp = R.T @ T, R.T @ w
        cond = sm.singularity_measures(design, R, branch)["cond"]
        return Tp, Tp * wp, T @ w, cond

    balance = jax.jit(
        jax.vmap(balance_one, in_axes=(None, None, 0, 0, 0, None, None, None, None)),
        static_argnums=(5, 8),
    )
    damper = jax.jit(jax.vmap(damper_one, in_axes=(None, 0, 0, None, None)), static_argnums=4)
    return balance, damper


def _rot_batch(spatial, axis, q):
    import jax.numpy as jnp

    rot, k = _axis_rot(spatial, axis)
    return jnp.moveaxis(rot(q), -1, 0), k


def balance_test(
    design,
    subject,
    axis="pitch",
    T=2.0,
    q0=-DEG20,
    q1=DEG20,
    dt=1e-3,
    parallel_axis=False,
    plate_offset=0.0,
    g=9.80665,
    branch=0,
):
    """Balance test of spec 10.1/10.2: cubic rotation about n (pitch) or o (roll).

    Returns a dict of numpy arrays: t, q, q_linear, plate_torque_{n,o,a} (T_in - T_grav in plate
    coordinates), input_torque_{inertia,gravity}_d{1,2,3}, input_torque_d{1,2,3},
    input_rate_d{1,2,3}, input_power_d{1,2,3}, input_power_total, cond_G.
    """
    _jax()
    import jax.numpy as jnp

    _, spatial, trajectory = _mods()
    t = _time(T, dt)
    q, qd, qdd = trajectory.cubic(jnp.asarray(t), q0, q1, T)
    R, k = _rot_batch(spatial, axis, q)
    w = jnp.zeros((t.size, 3)).at[:, k].set(qd)
    wd = jnp.zeros((t.size, 3)).at[:, k].set(qdd)
    plate, inert, grav, rate, cond = _kernels()[0](
        design, subject, R, w, wd, bool(parallel_axis), plate_offset, g, branch
    )
    tau = inert + grav
    out = {"t": t, "q": np.asarray(q), "q_linear": q0 + (q1 - q0) * t / T}
    for i, c in enumerate("noa"):
        out[f"plate_torque_{c}"] = np.asarray(plate[:, i])
    for m in range(3):
        out[f"input_torque_inertia_d{m + 1}"] = np.asarray(inert[:, m])
        out[f"input_torque_gravity_d{m + 1}"] = np.asarray(grav[:, m])
        out[f"input_torque_d{m + 1}"] = np.asarray(tau[:, m])
        out[f"input_rate_d{m + 1}"] = np.asarray(rate[:, m])
        out[f"input_power_d{m + 1}"] = np.asarray(tau[:, m] * rate[:, m])
    out["input_power_total"] = sum(out[f"input_power_d{m}"] for m in (1, 2, 3))
    out["cond_G"] = np.asarray(cond)
    return out


def _damper_series(design, R, w, damping, branch=0):
    """Paper-sign subject torque in plate coordinates, component powers, total power, cond(G)."""
    Tp, Pk, P, cond = _kernels()[1](design, R, w, float(damping), branch)
    out = {}
    for i, c in enumerate("noa"):
        out[f"subject_torque_{c}"] = np.asarray(Tp[:, i])
    for i, c in enumerate("noa"):
        out[f"power_{c}"] = np.asarray(Pk[:, i])
    out["power_total"] = np.asarray(P)
    out["cond_G"] = np.asarray(cond)
    return out


def load_test(
    design,
    axis="pitch",
    profile="bangbang",
    T=2.0,
    q0=-DEG20,
    q1=DEG20,
    dt=1e-3,
    damping=100.0,
    t_a=0.1,
    branch=0,
):
    """Damper load test of spec 10.3 (T_in = T_grav = 0), the paper's sign convention.

    Returns t, q, q_linear, subject_torque_{n,o,a} = T_paper = -c G^T G omega in plate
    coordinates, power_{n,o,a} = T_p,k omega_p,k, power_total = T . omega, cond_G.
    """
    _jax()
    import jax.numpy as jnp

    _, spatial, trajectory = _mods()
    prof = _profile(trajectory, profile, t_a)
    t = _time(T, dt)
    q, qd, _ = prof(jnp.asarray(t), q0, q1, T)
    R, k = _rot_batch(spatial, axis, q)
    w = jnp.zeros((t.size, 3)).at[:, k].set(qd)
    out = {"t": t, "q": np.asarray(q), "q_linear": q0 + (q1 - q0) * t / T}
    out.update(_damper_series(design, R, w, damping, branch))
    return out


def cone_test(
    design,
    variant="v3",
    rate=2 * math.pi / 10,
    tilt=DEG20,
    dt=1e-3,
    damping=100.0,
    branch=0,
):
    """Cone (circular tilt) load test of spec 10.4, one full turn psi = rate t.

    v1: R = Rz(psi) Rx(-tilt), omega = rate e_Z; v2: R = Rz(psi) Rx(-tilt) Rz(-psi),
    omega = rate (e_Z - a); v3: R of v2 with omega = rate e_Z (paper-faithful evaluation).
    Returns t, q (= psi), q_linear, the series of ``load_test`` and cond_G.
    """
    _jax()
    import jax.numpy as jnp

    _, _, trajectory = _mods()
    if variant not in CONE_VARIANTS:
        raise ValueError(f"variant must be one of {CONE_VARIANTS}, got {variant!r}")
    T = 2 * math.pi / rate
    t = _time(T, dt)
    mode = "rigid" if variant == "v1" else "precession"
    R, w, _ = trajectory.cone(jnp.asarray(t), tilt, rate, mode)
    if variant == "v3":
        w = jnp.zeros_like(w).at[:, 2].set(rate)
    psi = rate * t
    out = {"t": t, "q": psi, "q_linear": psi}
    out.update(_damper_series(design, R, w, damping, branch))
    return out


# ----------------------------------------------------------------------------- plotting


def _plot(out: Path, name: str, t, panels: list[tuple[str, dict, str]]):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(len(panels), 1, figsize=(7, 2.6 * len(panels)), sharex=True)
    axs = np.atleast_1d(axs)
    for ax, (title, series, unit) in zip(axs, panels):
        for label, y in series.items():
            ax.plot(t, y, label=label)
        ax.set_title(title)
        ax.set_ylabel(unit)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    axs[-1].set_xlabel("t (s)")
    figure(out / f"{name}.png", fig)


def _save(out, test, res, series_names, rows, summary):
    cols = {k: v for k, v in res.items()}
    write_csv(out / f"{test}.csv", cols)
    summary.update(_stats(res["t"], {s: res[s] for s in series_names}, test))
    rows += _extremes(test, res["t"], res["q"], res["q_linear"], {s: res[s] for s in series_names})


def _source_table(summary: dict) -> list[str]:
    lines = ["| quantity | source (spec 14) | ours |", "|---|---|---|"]
    for k, v in SOURCE_VALUES.items():
        if k in summary:
            lines.append(f"| `{k}` | {v:+.1f} N m | {summary[k]:+.1f} N m |")
    return lines


# ----------------------------------------------------------------------------- studies


@dataclasses.dataclass(frozen=True)
class BalanceConfig:
    q0_deg: float = -20.0
    q1_deg: float = 20.0
    T: float = 2.0  # s, traverse time of the pitch and roll tests
    T_short: float = 1.0  # s, the extra roll run (balance_roll_1s)
    dt: float = 1e-3  # s, sampling step (<= 1 ms, both end points)
    parallel_axis: bool = False  # spec 8 item 3: False reproduces the paper
    plate_offset: float = 0.0  # m, O to plate surface (paper: 0)
    g: float = 9.80665  # m/s^2
    branch: int = 0

    def validate(self):
        if self.T <= 0 or self.T_short <= 0:
            raise ValueError("config keys 'T' and 'T_short' must be > 0 (s)")
        if not 0 < self.dt <= 1e-3:
            raise ValueError(f"config key 'dt' must be in (0, 1e-3] s, got {self.dt}")
        if not 0 <= self.branch <= 7:
            raise ValueError(f"config key 'branch' must be 0..7, got {self.branch}")
        if self.g <= 0:
            raise ValueError(f"config key 'g' must be > 0, got {self.g}")


BALANCE_SERIES = (
    ["plate_torque_n", "plate_torque_o", "plate_torque_a"]
    + [f"input_torque_{p}_d{m}" for p in ("inertia", "gravity") for m in (1, 2, 3)]
    + [f"input_torque_d{m}" for m in (1, 2, 3)]
    + [f"input_power_d{m}" for m in (1, 2, 3)]
)


@study("spherical_balance", BalanceConfig)
def run_balance(cfg: BalanceConfig, out: Path) -> dict:
    sm, _, _ = _mods()
    design, subject = sm.Design.paper(), sm.Subject.paper()
    q0, q1 = math.radians(cfg.q0_deg), math.radians(cfg.q1_deg)
    runs = [
        ("balance_pitch", "pitch", cfg.T),
        ("balance_roll", "roll", cfg.T),
        ("balance_roll_1s", "roll", cfg.T_short),
    ]
    summary, rows = {}, []
    for test, axis, T in progress(runs, desc="balance"):
        res = balance_test(
            design,
            subject,
            axis,
            T,
            q0,
            q1,
            cfg.dt,
            cfg.parallel_axis,
            cfg.plate_offset,
            cfg.g,
            cfg.branch,
        )
        _warn_cond(test, res["cond_G"])
        _save(out, test, res, BALANCE_SERIES, rows, summary)
        d = f"derived.{test}"
        summary[f"{d}.max_abs_input_torque_Nm"] = float(
            max(np.max(np.abs(res[f"input_torque_d{m}"])) for m in (1, 2, 3))
        )
        summary[f"{d}.max_abs_input_power_W"] = float(
            max(np.max(np.abs(res[f"input_power_d{m}"])) for m in (1, 2, 3))
        )
        summary[f"{d}.power_total.max"] = float(np.max(res["input_power_total"]))
        summary[f"{d}.cond_G.max"] = float(np.max(res["cond_G"]))
        t = res["t"]
        k = "n" if axis == "pitch" else "o"
        _plot(
            out,
            test,
            t,
            [
                (
                    f"{test}: plate load torque T_in - T_grav (plate frame)",
                    {c: res[f"plate_torque_{c}"] for c in "noa"},
                    "N m",
                ),
                (
                    "input torque, inertial part G^-T T_in",
                    {f"dyad {m}": res[f"input_torque_inertia_d{m}"] for m in (1, 2, 3)},
                    "N m",
                ),
                (
                    "input torque, gravity part -G^-T T_grav",
                    {f"dyad {m}": res[f"input_torque_gravity_d{m}"] for m in (1, 2, 3)},
                    "N m",
                ),
                (
                    "input torque (total)",
                    {f"dyad {m}": res[f"input_torque_d{m}"] for m in (1, 2, 3)},
                    "N m",
                ),
                ("input power", {f"dyad {m}": res[f"input_power_d{m}"] for m in (1, 2, 3)}, "W"),
            ],
        )
        del k
    # the physically consistent option (parallel-axis term), pitch only, for the notes
    res_pa = balance_test(
        design, subject, "pitch", cfg.T, q0, q1, cfg.dt, True, cfg.plate_offset, cfg.g
    )
    summary["derived.balance_pitch.plate_torque_n.t0_parallel_axis"] = float(
        res_pa["plate_torque_n"][0]
    )
    _write_extremes(out, rows)
    notes = [
        "Balance tests of spec 10.1-10.2 (paper Figs. 3-8): cubic rotation "
        f"{cfg.q0_deg:g} -> {cfg.q1_deg:+g} deg about n (pitch) / o (roll), T = {cfg.T} s "
        f"(and roll with T = {cfg.T_short} s), dt = {cfg.dt} s; "
        "subject of paper Table 2, COM inertia used about O (no parallel-axis term, as the paper), "
        f"g = {cfg.g} m/s^2, working mode {cfg.branch}. Plate torque = T_in - T_grav in plate "
        "coordinates; input torques split into inertial G^-T T_in and gravity -G^-T T_grav parts.",
        "",
        *_source_table(summary),
        "",
        "With the parallel-axis term (I_O = I_c + m h^2 diag(1,1,0)) the pitch start torque would be "
        f"{summary['derived.balance_pitch.plate_torque_n.t0_parallel_axis']:+.1f} N m: the paper's "
        "value is reproduced only without it (spec 12).",
        "Extremes with their times, actual angles and 'linear angles' are in extremes.csv.",
    ]
    (out / "notes.md").write_text("\n".join(notes) + "\n")
    return summary


@dataclasses.dataclass(frozen=True)
class LoadConfig:
    q0_deg: float = -20.0
    q1_deg: float = 20.0
    T: float = 2.0
    dt: float = 1e-3
    damping: float = 100.0  # N m / (rad/s), each input joint
    t_a: float = 0.1  # s, ramps of the constant-velocity profile
    profiles: tuple[str, ...] = PROFILES
    axes: tuple[str, ...] = AXES
    branch: int = 0

    def validate(self):
        for p in self.profiles:
            if p not in PROFILES:
                raise ValueError(f"config key 'profiles': {p!r} not in {PROFILES}")
        for a in self.axes:
            if a not in AXES:
                raise ValueError(f"config key 'axes': {a!r} not in {AXES}")
        if not 0 < self.dt <= 1e-3:
            raise ValueError(f"config key 'dt' must be in (0, 1e-3] s, got {self.dt}")
        if not 0 < self.t_a <= self.T / 2:
            raise ValueError(f"config key 't_a' must be in (0, T/2], got {self.t_a}")
        if self.damping <= 0:
            raise ValueError(f"config key 'damping' must be > 0, got {self.damping}")


LOAD_SERIES = [
    "subject_torque_n",
    "subject_torque_o",
    "subject_torque_a",
    "power_n",
    "power_o",
    "power_a",
    "power_total",
]


def _load_plots(out, test, res):
    _plot(
        out,
        test,
        res["t"],
        [
            (
                f"{test}: subject torque T_paper = -c G^T G omega (plate frame)",
                {c: res[f"subject_torque_{c}"] for c in "noa"},
                "N m",
            ),
            (
                "power (paper sign)",
                {**{c: res[f"power_{c}"] for c in "noa"}, "total": res["power_total"]},
                "W",
            ),
        ],
    )


@study("spherical_load", LoadConfig)
def run_load(cfg: LoadConfig, out: Path) -> dict:
    sm, _, _ = _mods()
    design = sm.Design.paper()
    q0, q1 = math.radians(cfg.q0_deg), math.radians(cfg.q1_deg)
    summary, rows, results = {}, [], {}
    runs = [(a, p) for a in cfg.axes for p in cfg.profiles]
    for axis, prof in progress(runs, desc="load"):
        test = f"load_{axis}_{prof}"
        res = load_test(design, axis, prof, cfg.T, q0, q1, cfg.dt, cfg.damping, cfg.t_a, cfg.branch)
        results[test] = res
        _warn_cond(test, res["cond_G"])
        _save(out, test, res, LOAD_SERIES, rows, summary)
        _load_plots(out, test, res)
        k = "n" if axis == "pitch" else "o"
        y = res[f"subject_torque_{k}"]
        i = int(np.argmax(np.abs(y)))
        d = f"derived.{test}"
        summary[f"{d}.peak_torque_motion_axis_Nm"] = float(y[i])
        summary[f"{d}.peak_torque_t_s"] = float(res["t"][i])
        summary[f"{d}.peak_torque_angle_deg"] = float(np.degrees(res["q"][i]))
        j = int(np.argmax(np.abs(res["power_total"])))
        summary[f"{d}.peak_power_W"] = float(res["power_total"][j])
        summary[f"{d}.peak_power_t_s"] = float(res["t"][j])
        if prof == "constvel":
            cruise = (res["t"] >= cfg.t_a) & (res["t"] <= cfg.T - cfg.t_a)
            for s in LOAD_SERIES:
                summary[f"{d}.cruise.{s}.min"] = float(np.min(res[s][cruise]))
                summary[f"{d}.cruise.{s}.max"] = float(np.max(res[s][cruise]))
        if axis == "roll":
            amp = {c: float(np.max(np.abs(res[f"subject_torque_{c}"]))) for c in "noa"}
            summary[f"{d}.ratio_n_to_o"] = amp["n"] / amp["o"]
            summary[f"{d}.ratio_a_to_o"] = amp["a"] / amp["o"]
    for axis in cfg.axes:
        a, b = f"load_{axis}_bangbang", f"load_{axis}_constvel"
        if a in results and b in results:
            summary[f"derived.load_{axis}.peak_ratio_bangbang_to_constvel"] = (
                summary[f"derived.{a}.peak_torque_motion_axis_Nm"]
                / summary[f"derived.{b}.peak_torque_motion_axis_Nm"]
            )
    _write_extremes(out, rows)
    notes = [
        "Load tests of spec 10.3 (paper Figs. 9-12): torsional dampers c = "
        f"{cfg.damping} N m s/rad on the inputs, T_in = T_grav = 0, q: {cfg.q0_deg} -> {cfg.q1_deg} "
        f"deg in T = {cfg.T} s; profiles constant accel/decel (bangbang), cubic and constant "
        f"velocity with {cfg.t_a} s ramps (constvel).",
        "**Sign convention:** the subject torque reported is the paper's plotted sign, "
        "T_paper = -c G^T G omega (it opposes omega, so all powers are <= 0); the physical torque "
        "the subject applies is -T_paper (spec 10.3). Components in plate coordinates (n, o, a).",
        "",
        *_source_table(summary),
        "",
    ]
    if "derived.load_pitch_bangbang.peak_torque_t_s" in summary:
        notes += [
            "The source's peak subject torque about n in the pitch bang-bang run is at "
            f"t = {SOURCE_PEAK_TIME_S:g} s; "
            f"ours is at t = {summary['derived.load_pitch_bangbang.peak_torque_t_s']:.3f} s "
            f"(q = {summary['derived.load_pitch_bangbang.peak_torque_angle_deg']:.2f} deg).",
            "",
        ]
    if "derived.load_pitch.peak_ratio_bangbang_to_constvel" in summary:
        notes.append(
            "Peak-torque ratio bangbang / constvel: pitch "
            f"{summary['derived.load_pitch.peak_ratio_bangbang_to_constvel']:.3f}"
            + (
                f", roll {summary['derived.load_roll.peak_ratio_bangbang_to_constvel']:.3f}."
                if "derived.load_roll.peak_ratio_bangbang_to_constvel" in summary
                else "."
            )
        )
    (out / "notes.md").write_text("\n".join(notes) + "\n")
    return summary


@dataclasses.dataclass(frozen=True)
class ConeConfig:
    tilt_deg: float = 20.0
    period_nominal: float = 10.0  # s, one turn at the nominal rate 2 pi / 10 rad/s
    period_paper: float = 9.8  # s, the rate (2 pi / 9.8) that matches the paper (spec 10.4)
    dt: float = 1e-3
    damping: float = 100.0
    branch: int = 0

    def validate(self):
        if self.period_nominal <= 0 or self.period_paper <= 0:
            raise ValueError("config keys 'period_nominal' and 'period_paper' must be > 0 (s)")
        if not 0 < self.dt <= 1e-3:
            raise ValueError(f"config key 'dt' must be in (0, 1e-3] s, got {self.dt}")
        if not 0 < self.tilt_deg < 90:
            raise ValueError(f"config key 'tilt_deg' must be in (0, 90), got {self.tilt_deg}")


CONE_SERIES = LOAD_SERIES + ["cond_G"]


@study("spherical_cone", ConeConfig)
def run_cone(cfg: ConeConfig, out: Path) -> dict:
    sm, _, _ = _mods()
    design = sm.Design.paper()
    tilt = math.radians(cfg.tilt_deg)
    runs = [("cone_nominal", "v3", cfg.period_nominal), ("cone_paper", "v3", cfg.period_paper)]
    for v in ("v1", "v2"):
        runs += [
            (f"cone_{v}_nominal", v, cfg.period_nominal),
            (f"cone_{v}_paper", v, cfg.period_paper),
        ]
    summary, rows = {}, []
    for test, variant, period in progress(runs, desc="cone"):
        res = cone_test(
            design, variant, 2 * math.pi / period, tilt, cfg.dt, cfg.damping, cfg.branch
        )
        _warn_cond(test, res["cond_G"])
        _save(out, test, res, CONE_SERIES, rows, summary)
        _load_plots(out, test, res)
        d = f"derived.{test}"
        amp_no = max(np.ptp(res["subject_torque_n"]), np.ptp(res["subject_torque_o"])) / 2
        mean_a = float(np.mean(res["subject_torque_a"]))
        summary[f"{d}.amplitude_no_Nm"] = float(amp_no)
        summary[f"{d}.mean_a_Nm"] = mean_a
        summary[f"{d}.ratio_no_amplitude_to_mean_a"] = (
            float(amp_no / abs(mean_a)) if mean_a else None
        )
    _write_extremes(out, rows)
    notes = [
        f"Cone load test of spec 10.4 (paper Figs. 13-15): start tilted Rx(-{cfg.tilt_deg:g} deg), "
        "one turn about Z. "
        "V1 rigid rotation about Z; V2 precession without spin; V3 (the tests `cone_nominal` and "
        "`cone_paper`) the poses of V2 evaluated with omega = rate e_Z, the paper-faithful evaluation. "
        f"Rates 2 pi / {cfg.period_nominal} (nominal) and 2 pi / {cfg.period_paper} rad/s (paper). "
        "Torques with the paper's sign T_paper = -c G^T G omega, plate coordinates.",
        "",
        "| test | cond(G) max | amplitude n/o (N m) | mean a (N m) |",
        "|---|---|---|---|",
    ]
    for test, _, _ in runs:
        notes.append(
            f"| {test} | {summary[f'{test}.cond_G.max']:.3g} | "
            f"{summary[f'derived.{test}.amplitude_no_Nm']:.2f} | {summary[f'derived.{test}.mean_a_Nm']:.2f} |"
        )
    v1 = summary.get("cone_v1_nominal.cond_G.max")
    if v1 is not None:
        notes += [
            "",
            f"V1 (rigid rotation about Z, the plate yaws a full turn) drives cond(G) up to {v1:.3g} "
            "as s3 approaches -s1 near half a turn, and the torques grow accordingly: physically "
            "consistent but outside the usable workspace (spec 10.4). V2 is kinematically consistent "
            "but its angular speed is only 2 sin(beta/2) x rate. V3 is the paper-faithful evaluation; "
            f"the paper's values correspond to the rate 2 pi / {cfg.period_paper:g} rad/s "
            "(`cone_paper`).",
        ]
    (out / "notes.md").write_text("\n".join(notes) + "\n")
    return summary


# ----------------------------------------------------------------------------- beyond the source


def tilt_torsion(phi, theta, tau):
    """R = Rz(phi) Ry(theta) Rz(-phi) Rz(tau): tilt direction phi, tilt theta, torsion tau."""
    _, spatial, _ = _mods()
    return spatial.rotz(phi) @ spatial.roty(theta) @ spatial.rotz(tau - phi)


def _grid(n_dir, n_tilt, n_tor, tilt_max, torsion_max):
    phi = np.linspace(0, 2 * np.pi, n_dir, endpoint=False)
    theta = np.linspace(0, tilt_max, n_tilt)
    tau = np.linspace(-torsion_max, torsion_max, n_tor) if n_tor > 1 else np.zeros(1)
    P, Th, Ta = np.meshgrid(phi, theta, tau, indexing="ij")
    return P.ravel(), Th.ravel(), Ta.ravel()


def pose_measures(design, R, branch=0):
    """Workspace measures at one pose (all differentiable): dict of scalars."""
    import jax.numpy as jnp

    sm, _, _ = _mods()
    meas = sm.singularity_measures(design, R, branch)
    G = sm.jacobian(design, R, branch)
    Ginv = sm.jacobian_inverse(design, R, branch)
    inv_cond_F = 3.0 / (jnp.sqrt(jnp.sum(G * G)) * jnp.sqrt(jnp.sum(Ginv * Ginv)))
    _, ok = sm.ik(design, R, branch)
    return {
        "cond": meas["cond"],
        "inv_cond": meas["inv_cond"],
        "inv_cond_frobenius": inv_cond_F,
        "sigma_min": meas["sigma"][-1],
        "sigma_max": meas["sigma"][0],
        "torque_gain_max": 1.0 / jnp.maximum(meas["sigma"][-1], 1e-300),
        "min_abs_D": jnp.min(jnp.abs(meas["D"])),
        "abs_detA": jnp.abs(meas["detA"]),
        "reachable": ok.astype(meas["cond"].dtype),
    }


@dataclasses.dataclass(frozen=True)
class WorkspaceConfig:
    tilt_ranges_deg: tuple[float, ...] = (20.0, 35.0)
    torsion_deg: float = 20.0
    n_dir: int = 36
    n_tilt: int = 15
    n_torsion: int = 9
    branch: int = 0

    def validate(self):
        if min(self.n_dir, self.n_tilt, self.n_torsion) < 1:
            raise ValueError("config keys 'n_dir', 'n_tilt', 'n_torsion' must be >= 1")
        if any(not 0 < r < 90 for r in self.tilt_ranges_deg):
            raise ValueError("config key 'tilt_ranges_deg': each range must be in (0, 90)")


def _workspace_eval(design, cfg_grid, branch):
    jax = _jax()
    import jax.numpy as jnp

    phi, th, ta = cfg_grid

    def one(p, t, u):
        return pose_measures(design, tilt_torsion(p, t, u), branch)

    return {
        k: np.asarray(v)
        for k, v in jax.jit(jax.vmap(one))(
            jnp.asarray(phi), jnp.asarray(th), jnp.asarray(ta)
        ).items()
    }


@study("spherical_workspace", WorkspaceConfig)
def run_workspace(cfg: WorkspaceConfig, out: Path) -> dict:
    sm, _, _ = _mods()
    design = sm.Design.paper()
    summary = {}
    notes = [
        "Workspace study (beyond the source): paper architecture, working mode "
        f"{cfg.branch}; orientations R = Rz(phi) Ry(theta) Rz(tau - phi) on a grid of {cfg.n_dir} tilt "
        f"directions x {cfg.n_tilt} tilt angles x {cfg.n_torsion} torsions (|tau| <= {cfg.torsion_deg} deg). "
        "cond = sigma_max/sigma_min of G (theta1_dot = G omega); sigma_min/max of G are the velocity "
        "transmission bounds |theta1_dot| / |omega|; torque_gain_max = 1/sigma_min = the largest input "
        "torque per unit plate torque; min |D_m| (leg, type I) and |det A| (parallel, type II) are "
        "distances to singularity.",
        "",
        "| tilt range | reachable | cond max | cond mean | inv cond min | sigma_min min | "
        "torque gain max | min abs D | min abs detA |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for rng_deg in cfg.tilt_ranges_deg:
        grid = _grid(
            cfg.n_dir,
            cfg.n_tilt,
            cfg.n_torsion,
            math.radians(rng_deg),
            math.radians(cfg.torsion_deg),
        )
        m = _workspace_eval(design, grid, cfg.branch)
        key = f"workspace_{int(round(rng_deg))}"
        for q, v in m.items():
            summary[f"{key}.{q}.min"] = float(np.min(v))
            summary[f"{key}.{q}.max"] = float(np.max(v))
            summary[f"{key}.{q}.mean"] = float(np.mean(v))
        write_csv(
            out / f"{key}.csv",
            {
                "phi_deg": np.degrees(grid[0]),
                "tilt_deg": np.degrees(grid[1]),
                "torsion_deg": np.degrees(grid[2]),
                **m,
            },
        )
        notes.append(
            f"| +-{rng_deg:g} deg | {summary[f'{key}.reachable.min'] == 1.0} | {summary[f'{key}.cond.max']:.3g} | "
            f"{summary[f'{key}.cond.mean']:.3g} | {summary[f'{key}.inv_cond.min']:.3f} | "
            f"{summary[f'{key}.sigma_min.min']:.3f} | {summary[f'{key}.torque_gain_max.max']:.3g} | "
            f"{summary[f'{key}.min_abs_D.min']:.3f} | {summary[f'{key}.abs_detA.min']:.3f} |"
        )
        # figure: worst cond over torsion, per (direction, tilt)
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        C = m["cond"].reshape(cfg.n_dir, cfg.n_tilt, cfg.n_torsion).max(axis=2)
        fig, ax = plt.subplots(1, 2, figsize=(11, 4))
        im = ax[0].pcolormesh(
            np.degrees(np.unique(grid[1])), np.degrees(np.unique(grid[0])), C, shading="auto"
        )
        fig.colorbar(im, ax=ax[0], label="max over torsion of cond(G)")
        ax[0].set_xlabel("tilt (deg)")
        ax[0].set_ylabel("tilt direction (deg)")
        tilts = np.degrees(np.unique(grid[1]))
        Cf = m["cond"].reshape(cfg.n_dir, cfg.n_tilt, cfg.n_torsion)
        ax[1].plot(tilts, Cf.max(axis=(0, 2)), label="max cond(G)")
        ax[1].plot(tilts, Cf.mean(axis=(0, 2)), label="mean cond(G)")
        ax[1].set_xlabel("tilt (deg)")
        ax[1].legend()
        ax[1].grid(True, alpha=0.3)
        ax[0].set_title(f"workspace +-{rng_deg:g} deg, torsion +-{cfg.torsion_deg:g} deg")
        figure(out / f"{key}.png", fig)
    (out / "notes.md").write_text("\n".join(notes) + "\n")
    return summary


@dataclasses.dataclass(frozen=True)
class OptimizeConfig:
    tilt_deg: float = 20.0  # rehabilitation workspace: tilt <= 20 deg
    torsion_deg: float = 20.0
    n_dir: int = 12
    n_tilt: int = 5
    n_torsion: int = 5
    n_balance: int = 41  # samples per balance test in the torque penalty
    balance_q_deg: tuple[float, float] = (-20.0, 20.0)  # the balance tests (cubic, pitch/roll)
    balance_T: float = 2.0  # s
    softmin_temperature: float = 0.02  # of the inverse condition number
    peak_temperature: float = 0.01  # smooth max of the torque ratios |tau| / bound
    torque_bound_factor: float = 1.0  # peak input torque <= factor x the paper design's peak
    torque_penalty: float = 10.0
    reach_margin: float = 0.05  # D_m^2 margin from the leg boundaries
    reach_penalty: float = 10.0
    steps: int = 300
    learning_rate: float = 0.02
    # "constant" or "cosine" (cosine decay from learning_rate to lr_final_factor x it over steps)
    lr_schedule: str = "constant"
    lr_final_factor: float = 0.01
    n_starts: int = 1024  # the paper design (start 0) plus random starts
    seed: int = 0
    alpha_bounds_deg: tuple[float, ...] = (15.0, 75.0, 45.0, 135.0, 45.0, 135.0, 15.0, 75.0)
    chunk: int = 256  # starts per compiled call (every chunk runs the same vmapped program)
    conv_window: int = 30  # converged: objective change over the last conv_window steps ...
    conv_tol: float = 1e-5  # ... <= conv_tol x max(1, |objective|)
    feas_tol: float = (
        1e-3  # exact check: peak torque <= (1 + feas_tol) bound, D^2 >= (1 - feas_tol) margin
    )
    distinct_deg: float = 0.5  # two optima are distinct when some alpha differs by more
    de_time_factor: float = 1.0  # differential_evolution wall-time budget / the gradient run's
    de_popsize: int = 15  # differential_evolution population (per variable)
    de_maxiter: int = 100000  # generations cap (the wall-time budget stops it first)

    def validate(self):
        if len(self.alpha_bounds_deg) != 8:
            raise ValueError(
                "config key 'alpha_bounds_deg' needs 8 numbers (lo, hi for alpha0..alpha3)"
            )
        if self.steps < 1 or self.n_starts < 1:
            raise ValueError("config keys 'steps' and 'n_starts' must be >= 1")
        for k in ("softmin_temperature", "peak_temperature", "balance_T"):
            if not getattr(self, k) > 0:
                raise ValueError(f"config key {k!r} must be > 0")
        if self.n_balance < 2:
            raise ValueError("config key 'n_balance' must be >= 2")
        if self.chunk < 1 or not 1 <= self.conv_window <= self.steps:
            raise ValueError("config keys: 'chunk' >= 1 and 1 <= 'conv_window' <= 'steps' required")
        for k in ("conv_tol", "feas_tol", "de_time_factor", "distinct_deg"):
            if not getattr(self, k) >= 0:
                raise ValueError(f"config key {k!r} must be >= 0")
        if self.de_popsize < 1 or self.de_maxiter < 1:
            raise ValueError("config keys 'de_popsize' and 'de_maxiter' must be >= 1")
        if self.lr_schedule not in ("constant", "cosine"):
            raise ValueError(
                f"config key 'lr_schedule' must be 'constant' or 'cosine', got {self.lr_schedule!r}"
            )
        if not (self.learning_rate > 0 and 0 < self.lr_final_factor <= 1):
            raise ValueError(
                "config keys: 'learning_rate' > 0 and 0 < 'lr_final_factor' <= 1 required"
            )


def _balance_samples(n, q_deg=(-20.0, 20.0), T=2.0):
    """Poses, omega, omega_dot of the pitch and roll balance tests (cubic q_deg[0] -> q_deg[1]
    in T s, n samples each), stacked pitch first: (2n, 3, 3), (2n, 3), (2n, 3)."""
    import jax
    import jax.numpy as jnp

    _, spatial, trajectory = _mods()
    t = jnp.linspace(0.0, T, n)
    q, qd, qdd = trajectory.cubic(t, math.radians(q_deg[0]), math.radians(q_deg[1]), T)
    Rs, ws, wds = [], [], []
    for rot, k in ((spatial.rotx, 0), (spatial.roty, 1)):
        Rs.append(jax.vmap(rot)(q))
        ws.append(jnp.zeros((n, 3)).at[:, k].set(qd))
        wds.append(jnp.zeros((n, 3)).at[:, k].set(qdd))
    return jnp.concatenate(Rs), jnp.concatenate(ws), jnp.concatenate(wds)


class _AlphaProblem(NamedTuple):
    """The twist-angle optimisation (see :func:`_alpha_problem`)."""

    design_of: object
    objective: object
    objective_alpha: object
    exact: object
    evaluate: object
    x_paper: np.ndarray
    lo: np.ndarray
    hi: np.ndarray


def _alpha_problem(cfg):
    """The twist-angle optimisation of ``cfg``.

    Fields: design_of(x): the design of the unconstrained x (4,) (alpha boxed to
    alpha_bounds_deg); objective(x, bound): -smooth worst inverse condition (Frobenius) over the
    workspace grid + torque and reach penalties; objective_alpha(a, bound): the same of the
    twist angles a (4,) rad; exact(x, bound): the same terms with the exact (non-smooth) min and
    max on the same grid and samples (closed forms only, for vmap over thousands of optima);
    evaluate(x, bound): jitted dict of the reported measures (SVD: one design at a time);
    x_paper: the source's design in x; lo, hi: the alpha bounds (rad).
    """
    jax = _jax()
    import jax.numpy as jnp

    from jaxkin import optimize
    from jaxkin.numerics import safe_sqrt

    sm, _, _ = _mods()
    subject = sm.Subject.paper()
    lo = np.radians(cfg.alpha_bounds_deg[0::2])
    hi = np.radians(cfg.alpha_bounds_deg[1::2])
    phi, th, ta = _grid(
        cfg.n_dir,
        cfg.n_tilt,
        cfg.n_torsion,
        math.radians(cfg.tilt_deg),
        math.radians(cfg.torsion_deg),
    )
    Rw = jax.vmap(tilt_torsion)(jnp.asarray(phi), jnp.asarray(th), jnp.asarray(ta))
    Rb, wb, wdb = _balance_samples(cfg.n_balance, cfg.balance_q_deg, cfg.balance_T)
    Rall = jnp.concatenate([Rw, Rb])

    def design_a(a):
        return sm.Design(a[0], a[1], a[2], a[3])

    def design_of(x):
        return design_a(optimize.box(x, lo, hi))

    def inv_cond_F(d, R):
        # 0 (the worst value) where the pose is out of reach or the Jacobian degenerates: there
        # the guarded G is 0 and 3 / (|G| |G^-1|) would read +inf, i.e. "best" (a design that
        # reaches no pose scored -inf); the safe denominator keeps the gradient NaN-free
        G = sm.jacobian(d, R)
        Ginv = sm.jacobian_inverse(d, R)
        den = safe_sqrt(jnp.sum(G * G)) * safe_sqrt(jnp.sum(Ginv * Ginv))
        good = sm.ik(d, R)[1] & jnp.isfinite(den) & (den > 1e-12)
        return jnp.where(good, 3.0 / jnp.where(good, den, 1.0), 0.0)

    def parts(d):
        # one vmapped body per pose set, so the closed-form kinematics of a pose is computed
        # once for all the terms that use it (XLA merges the identical subexpressions)
        def at_w(R):
            return inv_cond_F(d, R), sm.jacobian_factors(d, R)[1] ** 2

        def at_b(R, w, wd):
            return sm.jacobian_factors(d, R)[1] ** 2, sm.input_torques(d, R, w, wd, subject)

        inv, reach_w = jax.vmap(at_w)(Rw)
        reach_b, tau = jax.vmap(at_b)(Rb, wb, wdb)
        return inv, jnp.concatenate([reach_w, reach_b]), tau

    def objective_d(d, bound):
        inv, reach, tau = parts(d)
        soft_worst = optimize.soft_min(inv, cfg.softmin_temperature, normalization="sum")
        peak = optimize.soft_max(jnp.abs(tau) / bound, cfg.peak_temperature, normalization="sum")
        pen_tau = cfg.torque_penalty * jax.nn.relu(peak - 1.0) ** 2
        pen_reach = cfg.reach_penalty * jnp.sum(jax.nn.relu(cfg.reach_margin - reach) ** 2)
        return -soft_worst + pen_tau + pen_reach

    def objective(x, bound):
        return objective_d(design_of(x), bound)

    def objective_alpha(a, bound):
        return objective_d(design_a(a), bound)

    def exact(x, bound):
        # the smooth terms and their exact (non-smooth) counterparts on the same poses
        d = design_of(x)
        inv, reach, tau = parts(d)
        oks = jax.vmap(lambda R: sm.ik(d, R)[1])(Rall)
        return {
            "objective": objective_d(d, bound),
            "softmin_inv_cond_frobenius": optimize.soft_min(
                inv, cfg.softmin_temperature, normalization="sum"
            ),
            "worst_inv_cond_frobenius": jnp.min(inv),
            "softmax_torque_ratio": optimize.soft_max(
                jnp.abs(tau) / bound, cfg.peak_temperature, normalization="sum"
            ),
            "peak_input_torque_Nm": jnp.max(jnp.abs(tau)),
            "min_D2": jnp.min(reach),
            "reachable": jnp.all(oks),
            "alpha_deg": jnp.degrees(optimize.box(x, lo, hi)),
        }

    @jax.jit
    def evaluate(x, bound):
        d = design_of(x)
        meas = jax.vmap(lambda R: pose_measures(d, R))(Rw)
        ex = exact(x, bound)
        return {
            **ex,
            "mean_inv_cond_frobenius": jnp.mean(parts(d)[0]),
            "worst_inv_cond": jnp.min(meas["inv_cond"]),
            "worst_cond": jnp.max(meas["cond"]),
            "reachable": ex["reachable"] & jnp.all(meas["reachable"] > 0),
        }

    p = sm.Design.paper()
    a_paper = np.array([p.alpha0, p.alpha1, p.alpha2, p.alpha3], float)
    x_paper = np.asarray(optimize.unbox(a_paper, lo, hi))
    return _AlphaProblem(design_of, objective, objective_alpha, exact, evaluate, x_paper, lo, hi)


def _exact_feasible(cfg, ex, bound):
    """The exact constraints of the twist-angle study: peak input torque <= bound and
    min D_m^2 >= reach_margin (relative tolerance feas_tol), every pose reachable."""
    return (
        (np.asarray(ex["peak_input_torque_Nm"]) <= (1.0 + cfg.feas_tol) * bound)
        & (np.asarray(ex["min_D2"]) >= (1.0 - cfg.feas_tol) * cfg.reach_margin)
        & np.asarray(ex["reachable"], bool)
    )


def _chunked(fn, X, chunk, desc):
    """fn (jitted, vmapped) over the rows of X in chunks of ``chunk`` (the last one padded with
    row 0, so every call has the same shape: one compilation); the outputs concatenated.

    With several local devices (``--xla_force_host_platform_device_count``, as ``make demo``
    sets) and a chunk they divide, each chunk's rows are split over the devices (a sharded
    input: XLA partitions the vmapped program, one part per core); the results are the same."""
    jax = _jax()

    n, ch = len(X), min(chunk, len(X))
    pad = (-n) % ch
    Xp = np.concatenate([X, np.repeat(X[:1], pad, 0)])
    devs = jax.local_devices()
    if len(devs) > 1 and ch % len(devs) == 0:
        mesh = jax.sharding.Mesh(np.array(devs), ("starts",))
        sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("starts"))
    else:
        sharding = devs[0]
    parts = [
        jax.tree_util.tree_map(np.asarray, fn(jax.device_put(Xp[i : i + ch], sharding)))
        for i in progress(range(0, n + pad, ch), desc=desc)
    ]
    return jax.tree_util.tree_map(lambda *xs: np.concatenate(xs)[:n], *parts)


def _distinct_alpha(A_deg, order, tol_deg):
    """Indices of ``order`` whose alphas differ from every earlier pick by > tol_deg somewhere."""
    picked = []
    for k in order:
        if all(np.max(np.abs(A_deg[k] - A_deg[j])) > tol_deg for j in picked):
            picked.append(int(k))
    return picked


def _flat(prefix, ev):
    out = {}
    for k, v in ev.items():
        if k == "alpha_deg":
            for i in range(4):
                out[f"{prefix}.alpha{i}_deg"] = float(np.asarray(v)[i])
        elif k == "reachable":
            out[f"{prefix}.{k}"] = bool(v)
        else:
            out[f"{prefix}.{k}"] = float(v)
    return out


@study("spherical_optimize", OptimizeConfig)
def run_optimize(cfg: OptimizeConfig, out: Path) -> dict:
    import time

    jax = _jax()
    import jax.numpy as jnp
    import optax

    from jaxkin import optimize

    prob = _alpha_problem(cfg)
    x_paper = prob.x_paper
    paper0 = prob.evaluate(jnp.asarray(x_paper), 1.0)
    bound = cfg.torque_bound_factor * float(paper0["peak_input_torque_Nm"])
    rng = np.random.default_rng(cfg.seed)
    # start 0: the paper design; the random starts are drawn in the order of the 4-start
    # study that preceded this one (its starts are this study's first 4)
    x0 = np.vstack([x_paper[None], rng.normal(size=(cfg.n_starts - 1, 4))])

    t0 = time.perf_counter()
    lr = cfg.learning_rate
    if cfg.lr_schedule == "cosine":
        lr = optax.cosine_decay_schedule(lr, cfg.steps, cfg.lr_final_factor)
    run = jax.jit(
        lambda xs: optimize.multistart(
            lambda x: prob.objective(x, bound), xs, optax.adam(lr), cfg.steps
        )
    )
    res = _chunked(run, x0, cfg.chunk, "optimize chunks")
    wall_grad = time.perf_counter() - t0
    x, hist = res.params, np.asarray(res.history)  # (n, 4), (n, steps)
    f_hist = np.concatenate([hist, np.asarray(res.loss)[:, None]], axis=1)
    ex = _chunked(jax.jit(jax.vmap(lambda z: prob.exact(z, bound))), x, cfg.chunk, "exact check")
    f_all = np.asarray(ex["objective"])
    feas = _exact_feasible(cfg, ex, bound)
    w = cfg.conv_window
    conv = np.isfinite(f_all) & (
        np.abs(f_hist[:, -1] - f_hist[:, -1 - w]) <= cfg.conv_tol * np.maximum(1.0, np.abs(f_all))
    )
    ok = feas & np.isfinite(f_all)
    pool = np.nonzero(ok)[0] if ok.any() else np.nonzero(np.isfinite(f_all))[0]
    best = int(pool[np.argmin(f_all[pool])])
    A = np.asarray(ex["alpha_deg"])
    order = [int(k) for k in np.argsort(f_all) if ok[k]]
    fo = f_all[ok]

    summary = {}
    paper = prob.evaluate(jnp.asarray(x_paper), bound)
    summary.update(_flat("paper", paper))
    summary.update(_flat("optimum", prob.evaluate(jnp.asarray(x[best]), bound)))
    summary["paper.exact_feasible"] = bool(_exact_feasible(cfg, paper, bound))
    summary["optimum.exact_feasible"] = bool(feas[best])
    summary["optimum.start_index"] = best
    summary["torque_bound_Nm"] = bound
    summary.update(
        {
            "n_starts": int(cfg.n_starts),
            "finite_fraction": float(np.mean(np.isfinite(f_all))),
            "objective_paper": float(paper["objective"]),
            "objective_best": float(f_all[best]),
            "wall_s": wall_grad,
            "evaluations": int(cfg.n_starts * (cfg.steps + 1)),
            "converged_fraction": float(np.mean(conv)),
            "feasible_fraction": float(np.mean(feas)),
            "converged_feasible_fraction": float(np.mean(conv & feas)),
            "optima_objective_min": float(fo.min()) if fo.size else math.nan,
            "optima_objective_median": float(np.median(fo)) if fo.size else math.nan,
            "optima_objective_max": float(fo.max()) if fo.size else math.nan,
            "optima_within_1pct_of_best": int(np.sum(fo <= f_all[best] + 0.01 * abs(f_all[best])))
            if fo.size
            else 0,
            "n_distinct_optima": len(_distinct_alpha(A, order, cfg.distinct_deg)),
            # the earlier 4-start study's result (its starts are this study's first 4; it took
            # the best final objective without an exact check)
            "objective_best_first4_starts": float(np.nanmin(f_all[:4])),
            "optimum_first4_start_index": int(np.nanargmin(f_all[:4])),
            "optimum_first4_alpha_diff_deg": float(
                np.max(np.abs(A[best] - A[int(np.nanargmin(f_all[:4]))]))
            ),
        }
    )
    summary.update(_de_alpha_baseline(cfg, prob, bound, wall_grad * cfg.de_time_factor))
    write_csv(
        out / "optima.csv",
        {
            "start": np.arange(len(f_all)),
            "objective": f_all,
            "converged": conv.astype(float),
            "exact_feasible": feas.astype(float),
            **{f"alpha{i}_deg": A[:, i] for i in range(4)},
            **{
                k: np.asarray(ex[k], float)
                for k in (
                    "softmin_inv_cond_frobenius",
                    "worst_inv_cond_frobenius",
                    "softmax_torque_ratio",
                    "peak_input_torque_Nm",
                    "min_D2",
                )
            },
        },
    )
    # a start whose objective went non-finite (near-singular designs) drops out of the quantiles
    q = np.nanpercentile(np.where(np.isfinite(f_hist), f_hist, np.nan), [10, 50, 90], axis=0)
    write_csv(
        out / "history.csv",
        {
            "step": np.arange(f_hist.shape[1]),
            "paper_start": f_hist[0],
            "best_start": f_hist[best],
            "p10": q[0],
            "median": q[1],
            "p90": q[2],
        },
    )
    _plot_history(out, f_hist, best, q, summary)
    _optimize_notes(out, cfg, summary)
    return summary


def _de_alpha_baseline(cfg, prob, bound, budget_s):
    """scipy.optimize.differential_evolution on the same (penalised) objective, over the twist
    angles in the same bounds, the population evaluated in one jit-compiled batch and stopped
    when its wall time reaches ``budget_s``; its optimum re-checked exactly."""
    jax = _jax()
    import jax.numpy as jnp

    from experiments.baselines import budgeted_de
    from jaxkin import optimize

    batch = jax.jit(jax.vmap(lambda a: prob.objective_alpha(a, bound)))
    # a non-finite objective (the Frobenius measure breaks down where a leg is singular,
    # D_m = 0) is rejected, as the gradient run drops non-finite starts
    r = budgeted_de(
        lambda Xp: np.asarray(batch(jnp.asarray(Xp))),
        list(zip(prob.lo, prob.hi)),
        budget_s,
        popsize=cfg.de_popsize,
        maxiter=cfg.de_maxiter,
        seed=cfg.seed,
        reject_nonfinite=True,
    )
    wall = r.wall_s
    xb = np.asarray(optimize.unbox(np.asarray(r.x), prob.lo, prob.hi))
    ev = prob.evaluate(jnp.asarray(xb), bound)
    out = {
        "baseline.method": "scipy.optimize.differential_evolution",
        "baseline.objective_best": r.fun,
        "baseline.wall_s": wall,
        "baseline.budget_s": budget_s,
        "baseline.evaluations": r.evaluations,
        "baseline.nfev_scipy": r.nfev,
        # "budget" (stopped at the wall-time budget) or "converged" (equal energies)
        "baseline.stopped_by": r.stopped_by,
        "baseline.generations": r.generations,
        "baseline.exact_feasible": bool(_exact_feasible(cfg, ev, bound)),
    }
    out.update(_flat("baseline", {k: v for k, v in ev.items() if k != "objective"}))
    return out


def _plot_history(out, f_hist, best, q, summary):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    k = np.arange(f_hist.shape[1])
    ax.fill_between(k, q[0], q[2], alpha=0.3, label="10-90 % of starts")
    ax.plot(k, q[1], "k-", label="median")
    ax.plot(k, f_hist[0], "g--", label="start 0 (paper)")
    ax.plot(k, f_hist[best], "b-", label=f"best (start {best})")
    ax.axhline(summary["baseline.objective_best"], color="r", ls=":", label="DE baseline")
    ax.set_xlabel("Adam step")
    ax.set_ylabel("objective (lower is better)")
    lo = min(np.nanmin(q[0]), summary["baseline.objective_best"])
    hi = np.nanmax(q[2][k >= k[-1] // 10])
    if np.isfinite(lo) and np.isfinite(hi) and hi > lo:
        ax.set_ylim(lo - 0.05 * abs(lo), hi + 0.05 * abs(lo))
    ax.legend(fontsize=7)
    ax.grid(True, alpha=0.3)
    figure(out / "history.png", fig)


def _optimize_notes(out, cfg, summary):
    s = summary
    q0, q1 = cfg.balance_q_deg

    def g(k, fmt=".5f"):
        v = s.get(k)
        return "n/a" if v is None else (str(v) if isinstance(v, bool) else format(v, fmt))

    notes = [
        "Twist-angle optimisation (beyond the source; the paper names it as future work). Variables "
        "alpha0..alpha3 (bounded by a sigmoid map to alpha_bounds_deg); objective (minimised) = "
        f"-softmin (temperature {cfg.softmin_temperature}) of the Frobenius inverse condition number "
        f"3/(|G|_F |G^-1|_F) over the rehabilitation workspace (tilt <= {cfg.tilt_deg} deg in "
        f"{cfg.n_dir} directions x {cfg.n_tilt} tilts x {cfg.n_torsion} torsions, torsion "
        f"+-{cfg.torsion_deg} deg) + a quadratic penalty (weight {cfg.torque_penalty:g}) when the "
        f"smooth peak (temperature {cfg.peak_temperature:g}) input torque of the pitch/roll "
        f"balance tests (cubic {q0:g} -> {q1:g} deg in {cfg.balance_T:g} s, {cfg.n_balance} "
        f"samples each) exceeds {cfg.torque_bound_factor} x the paper design's peak "
        f"({s['torque_bound_Nm']:.1f} N m) + a penalty (weight {cfg.reach_penalty:g}) "
        f"keeping D_m^2 >= {cfg.reach_margin}. The Frobenius form is used "
        "because it is smooth where singular values coincide (the 2-norm inverse condition is "
        "reported too). The soft min and soft max use the 'sum' normalisation, so they bound the "
        "exact min from below and the exact max from above (the surrogate is conservative).",
        "",
        f"Method: Adam (learning rate {cfg.learning_rate:g}"
        + (f", cosine decay to {cfg.lr_final_factor:g} x it" if cfg.lr_schedule == "cosine" else "")
        + f"), {cfg.steps} steps, from {cfg.n_starts} "
        f"starts at once (jaxkin.optimize.multistart under vmap, {cfg.chunk} starts per compiled "
        "call; start 0 = the paper design, the others N(0, 1) in the unbounded variables, seed "
        f"{cfg.seed}; the first 4 are the starts of the earlier 4-start study). Every final iterate "
        "is re-checked exactly on the same grid and samples: the exact min of the inverse "
        "condition, the exact peak |input torque| <= bound and min D_m^2 >= margin (relative "
        f"tolerance {cfg.feas_tol:g}) and closed-form IK reachability of every pose; "
        f"converged = objective change over the last {cfg.conv_window} steps <= {cfg.conv_tol:g} x "
        "max(1, |objective|). The reported optimum is the best exactly-feasible start.",
        "",
        f"Gradient run: {g('wall_s', '.1f')} s wall (compilation included), "
        f"{s['evaluations']} objective+gradient evaluations; converged fraction "
        f"{g('converged_fraction', '.3f')}, exactly-feasible fraction {g('feasible_fraction', '.3f')} "
        f"(both: {g('converged_feasible_fraction', '.3f')}); feasible optima: objective min "
        f"{g('optima_objective_min')}, median {g('optima_objective_median')}, max "
        f"{g('optima_objective_max')}, {s['optima_within_1pct_of_best']} within 1 % of the best, "
        f"{s['n_distinct_optima']} distinct (alphas {cfg.distinct_deg:g} deg apart).",
        "",
        "The first 4 starts (those of the earlier 4-start study, here with this run's steps and "
        "learning rate) give "
        f"{g('objective_best_first4_starts')} (start {s['optimum_first4_start_index']}); the "
        f"best of the {cfg.n_starts} starts, exactly feasible, is {g('objective_best')} (start "
        f"{s['optimum.start_index']}): "
        + (
            "the same optimum."
            if s["optimum.start_index"] == s["optimum_first4_start_index"]
            else f"the best moves by {s['objective_best'] - s['objective_best_first4_starts']:.3g} "
            f"(alphas {s['optimum_first4_alpha_diff_deg']:.3g} deg apart at most): "
            + (
                f"the same basin, a start that converged further in the {cfg.steps} steps."
                if s["optimum_first4_alpha_diff_deg"] < 5.0
                else "more starts found another basin."
            )
        ),
        "",
        "Gradient-free baseline: scipy.optimize.differential_evolution on the same objective (the "
        f"twist angles in the same bounds, population {cfg.de_popsize} x 4, no polish, evaluated "
        f"in one jit-compiled batch per generation) with the gradient run's wall time x "
        f"{cfg.de_time_factor:g} as its budget: {g('baseline.wall_s', '.1f')} s (stopped by: "
        f"{s['baseline.stopped_by']}), "
        f"{s['baseline.evaluations']} objective evaluations, {s['baseline.generations']} "
        f"generations, best objective {g('baseline.objective_best')} (gradient: "
        f"{g('objective_best')}; paper design {g('objective_paper')}); exactly feasible: "
        f"{s['baseline.exact_feasible']}. "
        + (
            f"The baseline stopped on its own after {s['baseline.wall_s'] / s['wall_s']:.2g} of the "
            "gradient run's wall time with an objective "
            + (
                "as good as"
                if s["baseline.objective_best"] <= s["objective_best"] + 1e-6
                else "worse than"
            )
            + " the gradient run's best: with four variables and a smooth objective, "
            "differential evolution is the cheaper method here; the multistart's value is the "
            "map of the basins (optima.csv), not the speed."
            if s["baseline.stopped_by"] == "converged"
            and s["baseline.objective_best"] is not None
            and s["objective_best"] is not None
            else ""
        ),
        "",
        "| | alpha0 | alpha1 | alpha2 | alpha3 | objective | softmin inv cond (F) | worst inv cond (F), exact "
        "| worst inv cond (2) | softmax torque ratio | peak torque (N m), exact | min D^2, exact | exact feasible |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name in ("paper", "optimum", "baseline"):
        obj = s["baseline.objective_best"] if name == "baseline" else s[f"{name}.objective"]
        notes.append(
            f"| {name} | "
            + " | ".join(f"{s[f'{name}.alpha{i}_deg']:.2f}" for i in range(4))
            + f" | {obj:.5f} | {s[f'{name}.softmin_inv_cond_frobenius']:.4f}"
            f" | {s[f'{name}.worst_inv_cond_frobenius']:.4f} | {s[f'{name}.worst_inv_cond']:.4f}"
            f" | {s[f'{name}.softmax_torque_ratio']:.4f} | {s[f'{name}.peak_input_torque_Nm']:.1f}"
            f" | {s[f'{name}.min_D2']:.4f} | {s[f'{name}.exact_feasible']} |"
        )
    notes += [
        "",
        f"Worst-case 2-norm cond(G) over the workspace: paper {s['paper.worst_cond']:.3f}, "
        f"optimum {s['optimum.worst_cond']:.3f} (start {s['optimum.start_index']}). Per-start "
        "optima, exact checks and flags: optima.csv; objective history quantiles: history.csv.",
    ]
    (out / "notes.md").write_text("\n".join(notes) + "\n")
