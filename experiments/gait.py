"""Gait studies (spec gait_chain.md): external-data validation and the source's parameter studies.

Studies in this module:
- ``gait_isb``: the ISB inverse-dynamics benchmark (van den Bogert & de Koning 1996) through the
  pipeline of the spec (joint angles -> quintic smoothing spline -> RNEA of the 15-joint chain
  with the ground wrench), RMS moment errors by the metric of spec 16.
- ``gait_isb_sweep``: the same, decimated and with marker noise, over a range of cut-offs, with
  and without matched filtering of the ground wrench.
- ``gait_winter``: Winter's Table A.1 raw markers -> smoothed sagittal hip, knee, ankle angles.
- (the parameter studies of spec 11 follow in their own section.)
- ``gait_c3d`` (a standard C3D file with Plug-in Gait markers and force plates, both legs) is in
  :mod:`experiments.gait_c3d`.

The ISB benchmark is planar (x forward, y up). It is run as the sagittal special case of the
15-joint chain (spec 16): benchmark (x, y) -> world (X, Z), Y lateral; the upper body is a
massless frame at the hip (p_H = 0), the thigh and shank frames are built from the joint centres,
the foot frame from ankle and toe, the foot COM at the ankle. The benchmark's moments are CCW
positive in its x-y plane, i.e. about -Y, so the benchmark moment is -tau about the chain's y
axes: hip = -tau7, knee = -tau10, ankle = -tau13.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from experiments.runner import figure, progress, study, write_csv

# ============================================================================ ISB benchmark

ISB_JOINTS = ("hip", "knee", "ankle")
ISB_METRIC_SKIP_S = 0.05  # spec 16: leave out 50 ms after heel strike and 50 ms at each end
ISB_STANCE_N = 20.0  # spec 16: stance = vertical force > 20 N


@dataclasses.dataclass(frozen=True)
class IsbConfig:
    """Config of ``gait_isb``.

    rate_hz: sample rate after decimation (Hz); must divide the benchmark's 10000 Hz.
    noise_mm: standard deviation of Gaussian noise added to every marker coordinate (mm).
    seed: seed of the noise.
    fc_hz: cut-off of the quintic smoothing spline (Hz, half-amplitude, spec 4.2).
    order: spline degree (5 = quintic, 3 = cubic).
    filter_force: smooth the ground wrench (Fx, Fy and the moment about the origin) with the same
        spline and cut-off (matched filtering, spec 4.6).
    sweep_fc_hz: optional cut-offs (Hz) at which the errors are also tabulated (sweep.csv).
    """

    rate_hz: float = 10000.0
    noise_mm: float = 0.0
    seed: int = 0
    fc_hz: float = 100.0
    order: int = 5
    filter_force: bool = False
    sweep_fc_hz: tuple[float, ...] = ()

    def validate(self):
        _isb_validate(self)


def _isb_validate(cfg):
    from jaxkin.io.isb import ISB_RATE_HZ

    if not cfg.rate_hz > 0:
        raise ValueError(f"config key 'rate_hz' must be positive, got {cfg.rate_hz}")
    step = ISB_RATE_HZ / cfg.rate_hz
    if abs(step - round(step)) > 1e-9:
        raise ValueError(
            f"config key 'rate_hz' must divide the benchmark's {ISB_RATE_HZ:g} Hz "
            f"(e.g. 10000, 1000, 500, 200, 100), got {cfg.rate_hz}"
        )
    if cfg.noise_mm < 0:
        raise ValueError(f"config key 'noise_mm' must be >= 0, got {cfg.noise_mm}")
    fcs = [cfg.fc_hz] if hasattr(cfg, "fc_hz") else []
    fcs += list(getattr(cfg, "sweep_fc_hz", ()))
    for fc in fcs:
        if not 0 < fc < cfg.rate_hz / 2:
            raise ValueError(
                f"config key 'fc_hz'/'sweep_fc_hz': cut-off {fc} Hz must be in (0, rate_hz/2 = {cfg.rate_hz / 2})"
            )
    if cfg.order not in (3, 5):
        raise ValueError(f"config key 'order' must be 3 or 5, got {cfg.order}")


def _isb_to_world(a):
    """Benchmark (x, y) -> chain world (X, Y = 0, Z)."""
    return np.stack([a[:, 0], np.zeros(len(a)), a[:, 1]], axis=1)


def isb_trial(rate_hz: float = 10000.0, noise_mm: float = 0.0, seed: int = 0, bench=None) -> dict:
    """The benchmark decimated to ``rate_hz`` with marker noise, as chain inputs (world 3-D).

    Returns:
        dict with t (T,) s, markers hip/knee/ankle/toe (T, 3) m, grf (T, 3) N, cop (T, 3) m,
        truth (T, 3) N m (hip, knee, ankle, benchmark signs), index (T,) into the 10 kHz record,
        heel_strike_s.
    """
    from jaxkin.io import read_isb_benchmark

    b = read_isb_benchmark() if bench is None else bench
    step = int(round(b.rate_hz / rate_hz))
    idx = np.arange(0, b.n_samples, step)
    rng = np.random.default_rng(seed)
    out = {"t": b.time_s[idx], "index": idx, "heel_strike_s": b.time_s[b.heel_strike]}
    for name in ("hip", "knee", "ankle", "toe"):
        xy = getattr(b, f"{name}_m")[idx]
        if noise_mm > 0:
            xy = xy + rng.normal(0.0, noise_mm * 1e-3, xy.shape)
        out[name] = _isb_to_world(xy)
    out["grf"] = _isb_to_world(b.grf_N[idx])
    out["cop"] = _isb_to_world(b.cop_m[idx])
    out["truth"] = b.moment_Nm[idx]
    out["segments"] = b.segments
    return out


def isb_design(trial: dict):
    """gait_chain Design of the benchmark model: ISB masses, inertias, COM fractions; mean lengths."""
    from jaxkin.mechanisms import gait_chain as gc

    S = trial["segments"]
    L_th = float(np.mean(np.linalg.norm(trial["hip"] - trial["knee"], axis=1)))
    L_sh = float(np.mean(np.linalg.norm(trial["knee"] - trial["ankle"], axis=1)))
    L_ft = float(np.mean(np.linalg.norm(trial["toe"] - trial["ankle"], axis=1)))
    keys = ("thigh", "shank", "foot")
    return gc.design_from_segment_params(
        [S[k]["mass_kg"] for k in keys],
        [S[k]["com_fraction"] for k in keys],
        [S[k]["inertia_kgm2"] for k in keys],
        p_knee=(0.0, 0.0, -L_th),
        p_ankle=(0.0, 0.0, -L_sh),
        p_toe=(L_ft, 0.0, 0.0),
    )


def isb_joint_angles(trial: dict):
    """q (T, 15) of the chain from the benchmark's joint centres (upper body = identity at the hip)."""
    from jaxkin.mechanisms import gait_chain as gc

    T = trial["t"].shape[0]
    lateral = np.tile([0.0, 1.0, 0.0], (T, 1))
    seg = gc.segments_from_landmarks(
        trial["hip"],
        np.tile(np.eye(3), (T, 1, 1)),
        trial["hip"],
        trial["knee"],
        trial["ankle"],
        trial["toe"],
        lateral,
    )
    return np.asarray(gc.joint_angles(seg))


def _isb_smooth_wrench(t, grf, cop, fc_hz, order, threshold):
    """Matched filtering of the ground wrench: smooth Fx, Fz and My = -x_cop Fz, then COP = -My/Fz."""
    My = -cop[:, 0] * grf[:, 2]
    ch = np.stack([grf[:, 0], grf[:, 2], My], axis=1)
    ys = np.asarray(_jitted("smooth")(t, ch, fc_hz, order=order)[0])
    g = np.stack([ys[:, 0], np.zeros(len(t)), ys[:, 1]], axis=1)
    contact = ys[:, 1] > threshold
    x = np.where(contact, -ys[:, 2] / np.where(contact, ys[:, 1], 1.0), 0.0)
    c = np.stack([x, np.zeros(len(t)), np.zeros(len(t))], axis=1)
    return g, c


_JIT_CACHE: dict = {}


def _jitted(name: str):
    """One jitted smoother / inverse dynamics per process (compiled once per shape)."""
    if name not in _JIT_CACHE:
        import jax

        import jaxkin as jk
        from jaxkin.mechanisms import gait_chain as gc
        from jaxkin.smoothing import smooth

        fns = {
            "smooth": jax.jit(smooth, static_argnames=("order",)),
            "inverse_dynamics": jax.jit(gc.inverse_dynamics),
            "inverse_dynamics_kw": jax.jit(
                gc.inverse_dynamics, static_argnames=("side", "design_axis", "length_joints")
            ),
            "forward_kinematics": jax.jit(jax.vmap(jk.forward_kinematics, in_axes=(None, 0))),
        }
        _JIT_CACHE[name] = fns[name]
    return _JIT_CACHE[name]


def isb_moments(
    trial: dict, q, fc_hz: float, order: int = 5, filter_force: bool = False, design=None
):
    """Benchmark-signed hip, knee, ankle moments (T, 3) N m from smoothed q and the ground wrench."""
    design = isb_design(trial) if design is None else design
    t = trial["t"]
    qs, qd, qdd = _jitted("smooth")(t, q, fc_hz, order=order)
    grf, cop = trial["grf"], trial["cop"]
    if filter_force:
        grf, cop = _isb_smooth_wrench(t, grf, cop, fc_hz, order, float(design.contact_threshold))
    tau = _jitted("inverse_dynamics")(design, qs, qd, qdd, grf, cop)
    return -np.asarray(tau)[:, [6, 9, 12]]


def isb_metric_mask(trial: dict) -> np.ndarray:
    """Spec 16: stance (Fy > 20 N), without 50 ms after heel strike and 50 ms at each record end."""
    t = trial["t"]
    hs = trial["heel_strike_s"]
    eps = 1e-9
    return (
        (trial["grf"][:, 2] > ISB_STANCE_N)
        & ~((t >= hs - eps) & (t < hs + ISB_METRIC_SKIP_S - eps))
        & (t >= t[0] + ISB_METRIC_SKIP_S - eps)
        & (t <= t[-1] - ISB_METRIC_SKIP_S + eps)
    )


def isb_rms(trial: dict, M) -> np.ndarray:
    """(3,) RMS error (N m) of hip, knee, ankle over the metric mask."""
    m = isb_metric_mask(trial)
    return np.sqrt(np.mean((np.asarray(M)[m] - trial["truth"][m]) ** 2, axis=0))


def _isb_plot(out: Path, trial, M, title):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = trial["t"]
    mask = isb_metric_mask(trial)
    fig, axes = plt.subplots(3, 1, figsize=(7, 7.5), sharex=True)
    for k, (ax, name) in enumerate(zip(axes, ISB_JOINTS)):
        ax.plot(t, trial["truth"][:, k], "k-", lw=2.2, label="truth (all.mom)")
        ax.plot(t, M[:, k], "C1-", lw=1.0, label="ours")
        ax.fill_between(
            t,
            0,
            1,
            where=mask,
            color="C2",
            alpha=0.08,
            transform=ax.get_xaxis_transform(),
            label="metric window",
        )
        ax.set_ylabel(f"{name} moment (N m)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="best")
    axes[0].set_title(title, fontsize=9)
    axes[-1].set_xlabel("time (s)")
    figure(out / "moments.png", fig)


def _isb_sweep_rows(trial, q, fcs, order, filter_force_options, design):
    rows = []
    for fc in progress(fcs, desc="cut-offs"):
        for ff in filter_force_options:
            M = isb_moments(trial, q, fc, order, ff, design)
            rows.append((fc, ff, *isb_rms(trial, M)))
    return rows


@study("gait_isb", IsbConfig)
def run_isb(cfg: IsbConfig, out: Path) -> dict:
    """ISB benchmark through the pipeline; RMS errors of hip, knee, ankle moments (spec 16)."""
    import jax

    jax.config.update("jax_enable_x64", True)
    trial = isb_trial(cfg.rate_hz, cfg.noise_mm, cfg.seed)
    design = isb_design(trial)
    q = isb_joint_angles(trial)
    M = isb_moments(trial, q, cfg.fc_hz, cfg.order, cfg.filter_force, design)
    rms = isb_rms(trial, M)
    write_csv(
        out / "moments.csv",
        {
            "t_s": trial["t"],
            "hip_Nm": M[:, 0],
            "knee_Nm": M[:, 1],
            "ankle_Nm": M[:, 2],
            "hip_true_Nm": trial["truth"][:, 0],
            "knee_true_Nm": trial["truth"][:, 1],
            "ankle_true_Nm": trial["truth"][:, 2],
            "in_metric": isb_metric_mask(trial).astype(float),
        },
    )
    title = (
        f"ISB benchmark, {cfg.rate_hz:g} Hz, noise {cfg.noise_mm:g} mm, quintic spline fc = {cfg.fc_hz:g} Hz"
        + (", force filtered" if cfg.filter_force else "")
    )
    _isb_plot(out, trial, M, title)
    summary = {f"rms_error_{j}_Nm": float(r) for j, r in zip(ISB_JOINTS, rms)}
    summary.update(
        {
            "n_samples": int(trial["t"].shape[0]),
            "n_metric_samples": int(isb_metric_mask(trial).sum()),
            "rate_hz": cfg.rate_hz,
            "fc_hz": cfg.fc_hz,
            "noise_mm": cfg.noise_mm,
            "peak_true_moment_Nm": float(np.abs(trial["truth"][isb_metric_mask(trial)]).max()),
        }
    )
    lines = [
        "ISB 2-D inverse-dynamics benchmark (van den Bogert & de Koning 1996; simulated running, "
        "10 kHz, exact moments) run as the sagittal case of the 15-joint chain: joint angles from "
        "the joint centres, quintic natural smoothing spline (spec 4) for q, qd, qdd, RNEA with the "
        "measured ground wrench. Metric (spec 16): RMS over stance (Fy > 20 N) without the first "
        "50 ms after heel strike and 50 ms at each end.",
        "",
        f"Run: {cfg.rate_hz:g} Hz, marker noise {cfg.noise_mm:g} mm (seed {cfg.seed}), "
        f"fc = {cfg.fc_hz:g} Hz, order {cfg.order}, force {'filtered' if cfg.filter_force else 'unfiltered'}.",
        "",
        "| joint | RMS error (N m) | peak true moment in window (N m) |",
        "|---|---|---|",
    ]
    m = isb_metric_mask(trial)
    for k, j in enumerate(ISB_JOINTS):
        lines.append(f"| {j} | {rms[k]:.4f} | {np.abs(trial['truth'][m, k]).max():.1f} |")
    if cfg.sweep_fc_hz:
        rows = _isb_sweep_rows(trial, q, cfg.sweep_fc_hz, cfg.order, (False, True), design)
        _isb_write_sweep(out, rows, lines, f"{cfg.rate_hz:g} Hz, noise {cfg.noise_mm:g} mm")
    lines += [
        "",
        "The source publishes no numbers to compare; the benchmark's own statement is that a "
        "pipeline with accurate derivatives recovers the clean 10 kHz moments to a small fraction "
        "of a newton-metre. On clean data the remaining error is the spline's attenuation of the "
        "simulation's high-frequency content (it falls as fc rises).",
    ]
    (out / "notes.md").write_text("\n".join(lines) + "\n")
    return summary


def _isb_write_sweep(out, rows, lines, what, n_rep=1):
    arr = np.asarray(rows, float)
    write_csv(
        out / "sweep.csv",
        {
            "fc_hz": arr[:, 0],
            "filter_force": arr[:, 1],
            "rms_hip_Nm": arr[:, 2],
            "rms_knee_Nm": arr[:, 3],
            "rms_ankle_Nm": arr[:, 4],
        },
    )
    lines += [
        "",
        f"Cut-off sweep ({what}{f', mean of {n_rep} noise draws' if n_rep > 1 else ''}); RMS error (N m):",
        "",
        "| fc (Hz) | force | hip | knee | ankle |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r[0]:g} | {'filtered' if r[1] else 'raw'} | {r[2]:.3f} | {r[3]:.3f} | {r[4]:.3f} |"
        )
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(11, 3.4), sharey=True)
    for k, (ax, j) in enumerate(zip(axes, ISB_JOINTS)):
        for ff, style in ((0.0, "o-"), (1.0, "s--")):
            sel = arr[:, 1] == ff
            if sel.any():
                ax.plot(
                    arr[sel, 0],
                    arr[sel, 2 + k],
                    style,
                    label="force filtered" if ff else "force raw",
                )
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("cut-off fc (Hz)")
        ax.set_title(j)
        ax.grid(alpha=0.3, which="both")
    axes[0].set_ylabel("RMS moment error (N m)")
    axes[0].legend(fontsize=8)
    fig.suptitle(f"ISB benchmark: error vs cut-off ({what})", fontsize=9)
    figure(out / "sweep.png", fig)


@dataclasses.dataclass(frozen=True)
class IsbSweepConfig:
    """Config of ``gait_isb_sweep``: decimated, noisy benchmark over a range of cut-offs.

    rate_hz, noise_mm, order: as in gait_isb. seed: first noise seed; n_repeats: noise draws
    (seed, seed + 1, ...) averaged (RMS errors averaged). fc_hz: the cut-offs (Hz).
    """

    rate_hz: float = 200.0
    noise_mm: float = 1.0
    seed: int = 0
    n_repeats: int = 3
    order: int = 5
    sweep_fc_hz: tuple[float, ...] = (3.0, 4.0, 6.0, 8.0, 10.0, 12.0, 15.0, 20.0, 25.0, 30.0, 40.0)

    def validate(self):
        _isb_validate(self)
        if self.n_repeats < 1:
            raise ValueError(f"config key 'n_repeats' must be >= 1, got {self.n_repeats}")
        if not self.sweep_fc_hz:
            raise ValueError("config key 'sweep_fc_hz' must list at least one cut-off")


@study("gait_isb_sweep", IsbSweepConfig)
def run_isb_sweep(cfg: IsbSweepConfig, out: Path) -> dict:
    """Moment errors vs cut-off for the decimated, noisy benchmark, force raw or matched-filtered."""
    import jax

    jax.config.update("jax_enable_x64", True)
    from jaxkin.io import read_isb_benchmark

    bench = read_isb_benchmark()
    acc = None
    for r in range(cfg.n_repeats):
        trial = isb_trial(cfg.rate_hz, cfg.noise_mm, cfg.seed + r, bench)
        design = isb_design(trial)
        q = isb_joint_angles(trial)
        rows = np.asarray(
            _isb_sweep_rows(trial, q, cfg.sweep_fc_hz, cfg.order, (False, True), design), float
        )
        acc = rows if acc is None else acc + rows
    rows = acc / cfg.n_repeats
    lines = [
        f"ISB benchmark decimated to {cfg.rate_hz:g} Hz (every {int(round(10000 / cfg.rate_hz))}th sample, "
        f"no anti-aliasing) with Gaussian marker noise of {cfg.noise_mm:g} mm on every coordinate "
        f"({cfg.n_repeats} draws, seeds {cfg.seed}..{cfg.seed + cfg.n_repeats - 1}); quintic spline "
        "at each cut-off for q; ground wrench raw or smoothed with the same spline (matched "
        "filtering, Kristianslund et al. 2012). Metric of spec 16."
    ]
    _isb_write_sweep(
        out,
        [tuple(r) for r in rows],
        lines,
        f"{cfg.rate_hz:g} Hz, noise {cfg.noise_mm:g} mm",
        cfg.n_repeats,
    )
    summary = {}
    for ff, tag in ((0.0, "raw"), (1.0, "filtered")):
        sel = rows[rows[:, 1] == ff]
        for k, j in enumerate(ISB_JOINTS):
            best = int(np.argmin(sel[:, 2 + k]))
            summary[f"best_fc_{j}_{tag}_hz"] = float(sel[best, 0])
            summary[f"best_rms_error_{j}_{tag}_Nm"] = float(sel[best, 2 + k])
    # the spec's default cut-off, if swept
    for ff, tag in ((0.0, "raw"), (1.0, "filtered")):
        sel = rows[(rows[:, 1] == ff) & np.isclose(rows[:, 0], 6.0)]
        if len(sel):
            for k, j in enumerate(ISB_JOINTS):
                summary[f"rms_error_{j}_6hz_{tag}_Nm"] = float(sel[0, 2 + k])
    lines += [
        "",
        "No published numbers are reproduced here (the benchmark ships none); the table shows the "
        "usual trade-off: low cut-offs bias the impact-phase moments, high ones pass the noise "
        "amplified by double differentiation.",
    ]
    (out / "notes.md").write_text("\n".join(lines) + "\n")
    summary["rate_hz"] = cfg.rate_hz
    summary["noise_mm"] = cfg.noise_mm
    return summary


# ============================================================================ Winter Appendix A

WINTER_EVENTS = {"TOR": (1, 70), "HCR": (28, 97)}  # 1-based frames (PROVENANCE)
WINTER_SMOOTH_TARGETS = ("markers", "angles")


@dataclasses.dataclass(frozen=True)
class WinterConfig:
    """Config of ``gait_winter``.

    fc_hz: cut-off (Hz, half-amplitude) of the smoothing spline (Winter: 6 Hz).
    order: spline degree (5 quintic, 3 cubic).
    smooth: "markers" (smooth the raw coordinates, then angles; Winter's order of operations) or
        "angles" (angles from raw markers, then smooth them).
    """

    fc_hz: float = 6.0
    order: int = 5
    smooth: str = "markers"

    def validate(self):
        if not 0 < self.fc_hz < 69.9 / 2:
            raise ValueError(f"config key 'fc_hz' must be in (0, 34.95) Hz, got {self.fc_hz}")
        if self.order not in (3, 5):
            raise ValueError(f"config key 'order' must be 3 or 5, got {self.order}")
        if self.smooth not in WINTER_SMOOTH_TARGETS:
            raise ValueError(
                f"config key 'smooth' must be one of {WINTER_SMOOTH_TARGETS}, got {self.smooth!r}"
            )


def winter_segment_angles(mk: dict) -> dict:
    """Segment angles (rad, CCW from +X, unwrapped) of Winter's segment lines, pointing proximally.

    HAT: greater trochanter -> rib cage; thigh: femoral epicondyle -> greater trochanter; leg:
    lateral malleolus -> fibula head; foot: heel -> MT5. Args: mk marker -> (T, 2) (x fwd, y up).
    """

    def ang(a, b):
        d = np.asarray(mk[b]) - np.asarray(mk[a])
        return np.unwrap(np.arctan2(d[:, 1], d[:, 0]))

    return {
        "hat": ang("hip", "rib"),
        "thigh": ang("knee", "hip"),
        "leg": ang("ankle", "fibula"),
        "foot": ang("heel", "mt5"),
    }


def winter_joint_angles(mk: dict) -> np.ndarray:
    """(T, 3) hip, knee, ankle angles (deg) with Winter's signs (PROVENANCE of the data).

    hip = thigh - HAT (+ flexion); knee = thigh - leg (+ flexion); ankle = foot - leg + 90 deg
    (+ dorsiflexion).
    """
    s = winter_segment_angles(mk)
    hip = s["thigh"] - s["hat"]
    knee = s["thigh"] - s["leg"]
    ankle = s["foot"] - s["leg"] + np.pi / 2
    return np.degrees(np.stack([hip, knee, ankle], axis=1))


def _winter_load():
    """Step 1: Winter's raw and filtered marker files and the uniform sample times (s)."""
    from jaxkin.io import read_winter_filtered, read_winter_table_a1

    raw = read_winter_table_a1()
    raw.require_complete()
    # the file's TIME column is rounded to 1 ms; the trial is uniformly sampled at 69.9 Hz
    t = np.arange(raw.n_frames) / raw.rate_hz
    return raw, read_winter_filtered(), t


def _winter_angles(cfg: WinterConfig, raw, filt, t):
    """Step 2: smoothed angles (ours), raw angles and the filtered file's angles, (T, 3) deg each."""
    import jax

    from jaxkin.smoothing import smooth

    sm = jax.jit(smooth, static_argnames=("order",))
    if cfg.smooth == "markers":
        names = raw.names
        Y = np.concatenate([raw[n] for n in names], axis=1)
        Ys = np.asarray(sm(t, Y, cfg.fc_hz, order=cfg.order)[0])
        mk = {n: Ys[:, 2 * i : 2 * i + 2] for i, n in enumerate(names)}
        ang = winter_joint_angles(mk)
    else:
        ang = np.asarray(sm(t, winter_joint_angles(raw.markers), cfg.fc_hz, order=cfg.order)[0])
    return ang, winter_joint_angles(raw.markers), winter_joint_angles(filt.markers)


def _winter_summary(cfg: WinterConfig, n_frames: int, ang, ang_raw, ang_f) -> dict:
    """Step 3: ranges and extremes over the stride, RMS differences over the interior frames."""
    # comparison: interior frames (spec 4.5: ends degrade), i.e. without 5 frames at each end
    inner = slice(5, n_frames - 5)
    rms_f = np.sqrt(np.mean((ang[inner] - ang_f[inner]) ** 2, axis=0))
    rms_raw = np.sqrt(np.mean((ang[inner] - ang_raw[inner]) ** 2, axis=0))
    stride = slice(WINTER_EVENTS["HCR"][0] - 1, WINTER_EVENTS["HCR"][1])
    summary = {
        "n_frames": int(n_frames),
        "fc_hz": cfg.fc_hz,
        "hip_range_deg": float(np.ptp(ang[stride, 0])),
        "knee_range_deg": float(np.ptp(ang[stride, 1])),
        "ankle_range_deg": float(np.ptp(ang[stride, 2])),
        "knee_max_deg": float(ang[stride, 1].max()),
        "hip_max_deg": float(ang[stride, 0].max()),
        "hip_min_deg": float(ang[stride, 0].min()),
        "ankle_max_deg": float(ang[stride, 2].max()),
        "ankle_min_deg": float(ang[stride, 2].min()),
    }
    for k, j in enumerate(ISB_JOINTS):
        summary[f"rms_vs_filtered_{j}_deg"] = float(rms_f[k])
        summary[f"rms_vs_raw_{j}_deg"] = float(rms_raw[k])
    return summary


def _winter_figure(cfg: WinterConfig, out: Path, frame, ang, ang_raw, ang_f):
    """Step 4: angles.png, raw / filtered file / ours with the gait events."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(7, 7.5), sharex=True)
    for k, (ax, j) in enumerate(zip(axes, ISB_JOINTS)):
        ax.plot(frame, ang_raw[:, k], ".", color="0.6", ms=3, label="raw markers (Table A.1)")
        ax.plot(frame, ang_f[:, k], "k-", lw=2, label="filtered marker file (wn35b, unverified)")
        ax.plot(
            frame,
            ang[:, k],
            "C1-",
            lw=1.2,
            label=f"ours: quintic spline {cfg.fc_hz:g} Hz ({cfg.smooth})",
        )
        for ev, frs in WINTER_EVENTS.items():
            for f in frs:
                ax.axvline(f, color="C0" if ev == "HCR" else "C3", lw=0.6, ls=":")
        ax.set_ylabel(f"{j} (deg)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    axes[0].set_title(
        "Winter (2009) App. A: + flexion (hip, knee), + dorsiflexion (ankle); dotted: HCR (blue), TOR (red)",
        fontsize=8,
    )
    axes[-1].set_xlabel("frame (69.9 Hz)")
    figure(out / "angles.png", fig)


def _winter_notes(cfg: WinterConfig, out: Path, summary: dict):
    """Step 5: notes.md (method, comparison table)."""
    lines = [
        "Winter (2009) Appendix A, Table A.1 raw sagittal markers (cm -> m), 106 frames at 69.9 Hz, "
        f"smoothed with the natural quintic spline at {cfg.fc_hz:g} Hz ({cfg.smooth} smoothed), then "
        "relative angles from the segment lines of the data's PROVENANCE: hip = thigh - HAT "
        "(+ flexion), knee = thigh - leg (+ flexion), ankle = foot(heel -> MT5) - leg + 90 deg "
        "(+ dorsiflexion); segment angles CCW from +X of the lines pointing proximally "
        "(leg: malleolus -> fibula head, thigh: epicondyle -> trochanter, HAT: trochanter -> rib "
        "cage), which makes all three 0 in upright standing with the foot level.",
        "",
        "Winter's own tabulated angles (Table A.4) are not in the data folder, so they are not "
        "compared. Instead: RMS difference (deg, frames 6-101) from the angles of the filtered "
        "marker file `wn35b` (a low-pass-filtered version of the same trial, filter unknown; "
        "not Winter's Table A.2) and from the unsmoothed raw angles:",
        "",
        "| joint | vs filtered file | vs raw | range over the stride (HCR 28 -> 97) |",
        "|---|---|---|---|",
    ]
    for j in ISB_JOINTS:
        lines.append(
            f"| {j} | {summary[f'rms_vs_filtered_{j}_deg']:.2f} | {summary[f'rms_vs_raw_{j}_deg']:.2f} "
            f"| {summary[f'{j}_range_deg']:.1f} |"
        )
    lines += [
        "",
        "Differences from the filtered file of up to about a degree are the size expected from "
        "two different low-pass filters (the PROVENANCE quotes 2-5 mm RMS marker differences "
        "between the files) over 0.1-0.4 m segment lines.",
    ]
    (out / "notes.md").write_text("\n".join(lines) + "\n")


@study("gait_winter", WinterConfig)
def run_winter(cfg: WinterConfig, out: Path) -> dict:
    """Winter Table A.1 markers -> smoothed sagittal hip, knee, ankle angles (angles.csv)."""
    import jax

    jax.config.update("jax_enable_x64", True)
    raw, filt, t = _winter_load()
    ang, ang_raw, ang_f = _winter_angles(cfg, raw, filt, t)
    frame = np.arange(1, raw.n_frames + 1)
    write_csv(
        out / "angles.csv",
        {"frame": frame, "hip_deg": ang[:, 0], "knee_deg": ang[:, 1], "ankle_deg": ang[:, 2]},
        fmt="%.6g",
    )
    summary = _winter_summary(cfg, raw.n_frames, ang, ang_raw, ang_f)
    _winter_figure(cfg, out, frame, ang, ang_raw, ang_f)
    _winter_notes(cfg, out, summary)
    return summary


# ============================================================================ parameter studies (spec 11)
#
# ``gait_studies``: every parameter study of spec 11 on a synthetic 3-D walking trial (the
# source's capture data is not available). ``gait_sensitivity``: d tau / d (every segment
# parameter) by forward-mode autodiff, ranked. Both use the synthetic trial below.
#
# The synthetic trial (documented in notes.md of each run): a periodic gait cycle of a subject with
# the source's anthropometry (H = 1.48 m, M = 50.7 kg). Anatomical joint-angle curves (hip, knee,
# ankle in three planes, pelvis tilt / obliquity / rotation) are smooth Fourier series fitted to
# textbook key points of normal walking; the right leg runs half a cycle behind, mirrored. The
# root height keeps the lowest sole point of either foot (heel or metatarsal head) on the floor
# and the forward root velocity keeps that point still (a soft minimum over the four sole points),
# so the feet roll without sliding much; the lateral sway is prescribed (+-2 cm). The ground force
# on each foot is the total M (a_COM - g) of the two-leg tree split by a smooth double-support
# weight (left stance 0-60 %), so the forces are dynamically consistent; the COP runs from the
# heel to the metatarsal head along each stance foot, and the free moment is a small sinusoid.

GS_STANCE_END = 0.60  # left stance 0 .. 60 % of the cycle, double support 0-10 % and 50-60 %
GS_DOUBLE_SUPPORT = 0.10
GS_SOFTMIN_M = 0.003  # soft-minimum temperature of the sole heights (m)
GS_HARMONICS = 8  # Fourier harmonics of every periodic curve

# anatomical key points (percent of cycle, degrees): positive = flexion / dorsiflexion,
# adduction / inversion, internal rotation (spec 8.3), forward pelvis tilt
GS_KEYPOINTS = {
    "hip_flex": ((0, 25), (10, 23), (30, 6), (50, -10), (60, -5), (75, 20), (88, 28)),
    "hip_add": ((0, 1), (15, 7), (45, 3), (62, -5), (80, -3)),
    "hip_rot": ((0, 3), (30, 0), (55, -5), (80, 5)),
    "knee_flex": (
        (0, 3),
        (12, 17),
        (25, 11),
        (40, 4),
        (55, 15),
        (62, 38),
        (72, 60),
        (85, 30),
        (95, 3),
    ),
    "knee_add": ((0, 0), (15, 2), (50, 1), (72, -3)),
    "knee_rot": ((0, 2), (20, 5), (50, 0), (75, -4)),
    "ankle_flex": ((0, 0), (7, -6), (20, 2), (45, 10), (55, 2), (62, -17), (75, -3), (90, 1)),
    "ankle_add": ((0, 2), (15, -2), (50, 4), (70, 6)),
    "ankle_rot": ((0, -3), (30, -5), (60, 0), (80, -4)),
    "pelvis_tilt": ((0, 8), (25, 10), (50, 8), (75, 10)),
    "pelvis_obliquity": ((0, 0), (20, -4), (50, 0), (70, 4)),
    "pelvis_rotation": ((0, 5), (50, -5)),
}
GS_FOOT = {
    "ankle_height": 0.058,  # AJC above the floor in standing (m), ~0.039 H
    "toe_height": 0.020,  # 2nd metatarsal head above the floor (m)
    "heel_back": 0.045,  # heel sole point behind the ankle (m)
}


def _fourier_fit(phase, values, K):
    """Least-squares Fourier coefficients (a0, a_k, b_k) of a periodic sampled curve."""
    cols = [np.ones_like(phase)]
    for k in range(1, K + 1):
        cols += [np.cos(2 * np.pi * k * phase), np.sin(2 * np.pi * k * phase)]
    A = np.column_stack(cols)
    return np.linalg.lstsq(A, values, rcond=None)[0]


def _fourier_eval(coef, phase):
    import jax.numpy as jnp

    K = (coef.shape[0] - 1) // 2
    out = coef[0] * jnp.ones_like(phase)
    for k in range(1, K + 1):
        out = (
            out
            + coef[2 * k - 1] * jnp.cos(2 * np.pi * k * phase)
            + coef[2 * k] * jnp.sin(2 * np.pi * k * phase)
        )
    return out


def _keypoint_curve(points, K):
    """Fourier coefficients of a smooth periodic curve through key points (periodic cubic spline)."""
    from scipy.interpolate import CubicSpline

    x = np.array([p[0] for p in points] + [100.0]) / 100.0
    y = np.deg2rad(np.array([p[1] for p in points] + [points[0][1]], float))
    cs = CubicSpline(x, y, bc_type="periodic")
    ph = np.linspace(0, 1, 400, endpoint=False)
    return _fourier_fit(ph, cs(ph), K)


def _smooth_step(x):
    import jax.numpy as jnp

    x = jnp.clip(x, 0.0, 1.0)
    return 0.5 - 0.5 * jnp.cos(np.pi * x)


def _gs_foot_points(design):
    """Foot pitch beta (rad) in standing and the heel / metatarsal sole points in {FT} (m)."""
    import jaxkin as jk

    # foot frame: x from the ankle to the metatarsal head, pitched down by beta in standing
    Lft = float(np.linalg.norm(np.asarray(design.p_toe[0])))
    beta = float(np.arcsin((GS_FOOT["ankle_height"] - GS_FOOT["toe_height"]) / Lft))
    Rb = np.asarray(jk.spatial.roty(beta))
    heel_local = Rb.T @ np.array([-GS_FOOT["heel_back"], 0.0, -GS_FOOT["ankle_height"]])
    toe_local = Rb.T @ np.array([Lft * np.cos(beta), 0.0, -GS_FOOT["ankle_height"]])
    return beta, heel_local, toe_local


def _gs_rotations(beta):
    """q_rot(phase) -> (q_left, q_right) (15,) without root translation, from the key points."""
    import jax.numpy as jnp

    from jaxkin.mechanisms import gait_chain as gc

    coefs = {k: _keypoint_curve(v, GS_HARMONICS) for k, v in GS_KEYPOINTS.items()}
    sgnL, sgnR = gc.anatomical_sign("left"), gc.anatomical_sign("right")

    def leg_angles(ph, sgn):
        anat = jnp.stack(
            [
                _fourier_eval(coefs[f"{j}_{a}"], ph)
                for j in ("hip", "knee", "ankle")
                for a in ("flex", "add", "rot")
            ]
        )
        raw = (
            anat * jnp.asarray(sgn[6:])[:, None] if anat.ndim == 2 else anat * jnp.asarray(sgn[6:])
        )
        return raw.at[6].add(beta)  # raw ankle angle includes the foot frame's standing pitch

    def pelvis(ph):
        return jnp.stack(
            [
                _fourier_eval(coefs["pelvis_tilt"], ph),
                -_fourier_eval(coefs["pelvis_obliquity"], ph),
                _fourier_eval(coefs["pelvis_rotation"], ph),
            ]
        )

    def q_rot(ph):
        """Rotational coordinates (no root translation) of the left and right chains."""
        ub = pelvis(ph)
        qL = jnp.concatenate([jnp.zeros(3), ub, leg_angles(ph, sgnL)])
        qR = jnp.concatenate([jnp.zeros(3), ub, leg_angles(ph - 0.5, sgnR)])
        return qL, qR

    return q_rot


def _gs_root_motion(models, q_rot, heel_local, toe_local, sway_m, bounce_m, speed_variation):
    """q_fn(phase) -> (q_left, q_right) with the root trajectory, and the stride (m).

    Root height lowest in double support (5 %, 55 %) and highest in mid-stance; forward speed
    v (1 + eps cos) slowest in mid-stance; v and the mean height are chosen so that the left foot
    is on the floor and on average still in single support.
    """
    import jax
    import jax.numpy as jnp

    import jaxkin as jk
    from jaxkin.mechanisms import gait_chain as gc

    mL, _ = models

    def left_sole_points(ph):
        q = q_rot(ph)[0]
        R, p = jk.forward_kinematics(mL, q)
        return jnp.stack(
            [p[gc.BODY_FT] + R[gc.BODY_FT] @ jnp.asarray(loc) for loc in (heel_local, toe_local)]
        )  # (2, 3) left heel / toe relative to the root

    ph_f = np.linspace(0.15, 0.45, 31)
    P = np.asarray(jax.jit(jax.vmap(left_sole_points))(jnp.asarray(ph_f)))
    ankle_x = 0.5 * (P[:, 0, 0] + P[:, 1, 0])
    stride = -float(np.polyfit(ph_f, ankle_x, 1)[0])  # root travel per cycle (m)
    z0 = -float(np.min(P[np.argmin(np.abs(ph_f - 0.30)), :, 2]))  # foot flat at 30 %
    dz, eps = bounce_m, speed_variation

    def q_fn(ph):
        qL, qR = q_rot(ph)
        x = stride * ph + stride * eps / (4 * np.pi) * jnp.sin(4 * np.pi * (ph - 0.05))
        z = z0 - dz * jnp.cos(4 * np.pi * (ph - 0.05)) - dz
        root = jnp.stack([sway_m * jnp.sin(2 * np.pi * ph), x, z])
        return qL.at[:3].set(root), qR.at[:3].set(root)

    return q_fn, stride


def _gs_kinematics(q_fn, ph, cycle_s):
    """q, qd, qdd (T, 15) of both legs at the phases ph, exact (forward-mode autodiff in phase)."""
    import jax

    dq = jax.jacfwd(q_fn)
    ddq = jax.jacfwd(dq)

    @jax.jit
    def all_rates(ph):
        return jax.vmap(q_fn)(ph), jax.vmap(dq)(ph), jax.vmap(ddq)(ph)

    (qL, qR), (qdL, qdR), (qddL, qddR) = all_rates(ph)
    qdL, qdR = (x / cycle_s for x in (qdL, qdR))
    qddL, qddR = (x / cycle_s**2 for x in (qddL, qddR))
    return (qL, qdL, qddL), (qR, qdR, qddR)


def _gs_total_force(design, tree, q_fn, ph, cycle_s):
    """Total ground force M (a_COM - g) (T, 3) N of the two-leg tree along the trial."""
    import jax
    import jax.numpy as jnp

    import jaxkin as jk

    def com(p):
        qL, qR = q_fn(p)
        return jk.center_of_mass(tree, jnp.concatenate([qL, qR[6:]]))[1]

    mtot = float(jnp.sum(tree.mass))
    a_com = jax.jit(jax.vmap(jax.jacfwd(jax.jacfwd(com))))(ph) / cycle_s**2
    return mtot, mtot * (a_com + jnp.array([0.0, 0.0, float(design.gravity)]))


def _gs_left_weight(frac):
    """Share of the total force on the left foot: smooth double-support steps, 0 in left swing."""
    import jax.numpy as jnp

    wL = jnp.where(
        frac < GS_DOUBLE_SUPPORT,
        _smooth_step(frac / GS_DOUBLE_SUPPORT),
        jnp.where(
            frac < GS_STANCE_END - GS_DOUBLE_SUPPORT,
            1.0,
            1.0 - _smooth_step((frac - (GS_STANCE_END - GS_DOUBLE_SUPPORT)) / GS_DOUBLE_SUPPORT),
        ),
    )
    return jnp.where(frac < GS_STANCE_END, wL, 0.0)


def _gs_side(design, model, side, kin, wgt, F_tot, t, ph, shift, feet, free_moment_Nm):
    """The per-side entries of the trial dict: q, qd, qdd, wrench, segment poses, foot sliding."""
    import jax.numpy as jnp

    from jaxkin.mechanisms import gait_chain as gc

    heel_local, toe_local = feet
    q, qd, qdd = kin
    R, p = _jitted("forward_kinematics")(model, q)  # one compilation for both legs
    Rf, pf = R[:, gc.BODY_FT], p[:, gc.BODY_FT]
    heel = pf + jnp.einsum("tij,j->ti", Rf, jnp.asarray(heel_local))
    toe = pf + jnp.einsum("tij,j->ti", Rf, jnp.asarray(toe_local))
    sp = ((np.asarray(ph) - shift) % 1.0) / GS_STANCE_END  # stance progress 0..1
    s = jnp.asarray(np.clip(sp, 0, 1))
    cop = heel + s[:, None] * (toe - heel)
    cop = cop.at[:, 2].set(0.0)
    in_stance = sp < 1.0
    grf = np.asarray(wgt)[:, None] * np.asarray(F_tot)
    tz = np.where(in_stance, free_moment_Nm * np.sin(2 * np.pi * np.clip(sp, 0, 1)), 0.0) * (
        1 if side == "left" else -1
    )
    si = gc.SIDES.index(side)
    seg = {
        "R_UB": R[:, gc.BODY_UB],
        "R_TH": R[:, gc.BODY_TH],
        "R_SH": R[:, gc.BODY_SH],
        "R_FT": Rf,
        "O_UB": p[:, gc.BODY_UB],
        "HJC": p[:, gc.BODY_TH],
        "KJC": p[:, gc.BODY_SH],
        "AJC": pf,
        "TOE": pf + jnp.einsum("tij,j->ti", Rf, design.p_toe[si]),
    }
    out = {}
    out[f"q_{side}"], out[f"qd_{side}"], out[f"qdd_{side}"] = (np.asarray(x) for x in (q, qd, qdd))
    out[f"grf_{side}"], out[f"cop_{side}"], out[f"free_moment_{side}"] = (
        grf,
        np.asarray(cop),
        tz,
    )
    out[f"segments_{side}"] = {k: np.asarray(v) for k, v in seg.items()}
    # sliding of the lowest sole point during single support: its horizontal speed (m/s)
    ss = in_stance & (np.asarray(wgt) > 0.999)
    pts = np.stack([np.asarray(heel), np.asarray(toe)])
    vel = np.gradient(pts[..., :2], t, axis=1)
    low = np.argmin(pts[..., 2], axis=0)
    speed = np.linalg.norm(vel[low, np.arange(len(t))], axis=1)
    out[f"contact_speed_rms_{side}_mps"] = (
        float(np.sqrt(np.mean(speed[ss] ** 2))) if ss.any() else 0.0
    )
    return out


def synthetic_trial(
    design,
    cycle_s: float = 1.0,
    rate_hz: float = 120.0,
    t_start_cycles: float = 0.0,
    t_end_cycles: float = 1.0,
    sway_m: float = 0.02,
    bounce_m: float = 0.012,
    speed_variation: float = 0.1,
    free_moment_Nm: float = 2.0,
):
    """A synthetic 3-D walking trial for the chain (see the section comment above).

    Args:
        design: gait_chain.Design (geometry and masses of both legs; no added mass expected).
        cycle_s: stride time (s); rate_hz: camera rate (Hz); t_start_cycles / t_end_cycles: the
            record in cycles (0 = left foot strike); sway_m: lateral sway amplitude (m);
        free_moment_Nm: amplitude of the free moment during each stance (N m).
    Returns:
        dict of numpy arrays: t (T,), phase (T,), q_left / qd_left / qdd_left and the right ones
        (T, 15), grf / cop / free_moment per foot ("left", "right"), segments_left /
        segments_right (segment poses and joint centres from the chain's FK), foot_slip_m, and the
        functions q_fn(phase) -> (q_left, q_right) for further sampling.
    """
    import jax.numpy as jnp

    from jaxkin.mechanisms import gait_chain as gc

    beta, heel_local, toe_local = _gs_foot_points(design)
    q_rot = _gs_rotations(beta)
    models = gc.build(design, "left"), gc.build(design, "right")
    q_fn, stride = _gs_root_motion(
        models, q_rot, heel_local, toe_local, sway_m, bounce_m, speed_variation
    )
    t = (
        np.arange(
            int(round(t_start_cycles * cycle_s * rate_hz)),
            int(round(t_end_cycles * cycle_s * rate_hz)) + 1,
        )
        / rate_hz
    )
    ph = jnp.asarray(t / cycle_s)
    kin = _gs_kinematics(q_fn, ph, cycle_s)
    mtot, F_tot = _gs_total_force(design, gc.build_tree(design), q_fn, ph, cycle_s)
    wL = _gs_left_weight(np.asarray(ph) % 1.0)
    out = {
        "t": t,
        "phase": np.asarray(ph),
        "cycle_s": cycle_s,
        "mass_total": mtot,
        "stride_m": stride,
        "beta_rad": beta,
    }
    for k, (side, wgt, shift) in enumerate((("left", wL, 0.0), ("right", 1.0 - wL, 0.5))):
        out.update(
            _gs_side(
                design,
                models[k],
                side,
                kin[k],
                wgt,
                F_tot,
                t,
                ph,
                shift,
                (heel_local, toe_local),
                free_moment_Nm,
            )
        )
    out["q_fn"] = q_fn
    return out


# ---------------------------------------------------------------------------- gait_studies

GS_JOINTS = ("hip", "knee", "ankle")
# extensor-positive sagittal moments (spec 8.3): hip extensor = +tau7, knee extensor = -tau10,
# ankle plantarflexor = +tau13
GS_SAGITTAL = ((6, 1.0), (9, -1.0), (12, 1.0))


@dataclasses.dataclass(frozen=True)
class StudiesConfig:
    """Config of ``gait_studies`` (spec 11) and ``gait_sensitivity``.

    cycle_s: stride time of the synthetic trial (s); rate_hz: camera rate (Hz).
    kappas: mass scales of 11.2; lambdas: length scales of 11.4a.
    com_fracs: COM fractions of 11.3 (applied to all four segments).
    length_variation: relative amplitude of the time-varying thigh / shank / foot lengths (11.4b).
    added_mass_kg, added_mass_frac: the load of 11.5 on the left shank.
    pipeline: also run the full pipeline (segment poses -> joint angles -> quintic spline ->
        RNEA) on a longer record and compare with the exact moments.
    pipeline_fc_hz: cut-off of the spline (Hz).
    perturbation_rel / perturbation_m: sensitivity table: moment change for this relative change of
        a positive parameter resp. this displacement of a coordinate (gait_sensitivity).
    """

    cycle_s: float = 1.0
    rate_hz: float = 120.0
    kappas: tuple[float, ...] = (0.0, 1.0, 2.0)
    lambdas: tuple[float, ...] = (0.95, 1.0, 1.05)
    com_fracs: tuple[float, ...] = (0.0, 1.0)
    length_variation: float = 0.02
    added_mass_kg: float = 4.0
    added_mass_frac: float = 0.433
    pipeline: bool = True
    pipeline_fc_hz: float = 6.0
    perturbation_rel: float = 0.10
    perturbation_m: float = 0.01

    def validate(self):
        for k in ("cycle_s", "rate_hz", "pipeline_fc_hz", "perturbation_rel", "perturbation_m"):
            if not getattr(self, k) > 0:
                raise ValueError(f"config key {k!r} must be > 0, got {getattr(self, k)}")
        if self.rate_hz * self.cycle_s < 20:
            raise ValueError("config keys 'rate_hz' * 'cycle_s' must give >= 20 samples per cycle")
        if any(k < 0 for k in self.kappas):
            raise ValueError(f"config key 'kappas' must be >= 0, got {self.kappas}")
        if any(v <= 0 for v in self.lambdas):
            raise ValueError(f"config key 'lambdas' must be > 0, got {self.lambdas}")
        if not 0 <= self.length_variation < 0.5:
            raise ValueError(
                f"config key 'length_variation' must be in [0, 0.5), got {self.length_variation}"
            )
        if self.added_mass_kg < 0:
            raise ValueError(f"config key 'added_mass_kg' must be >= 0, got {self.added_mass_kg}")


def _sagittal(tau):
    tau = np.asarray(tau)
    return np.column_stack([s * tau[:, i] for i, s in GS_SAGITTAL])


def _peak(x):
    """Signed value of largest magnitude (nan for an empty phase)."""
    return float(x[np.argmax(np.abs(x))]) if len(x) else float("nan")


def _gs_trial(cfg):
    from jaxkin.mechanisms import gait_chain as gc

    design = gc.Design.paper()
    trial = synthetic_trial(design, cfg.cycle_s, cfg.rate_hz)
    return design, trial


def _moments(design, trial, side="left", **kw):
    """Raw tau (T, 15) of one leg of a trial (jitted: one compilation per Design structure)."""
    return np.asarray(
        _jitted("inverse_dynamics_kw")(
            design,
            trial[f"q_{side}"],
            trial[f"qd_{side}"],
            trial[f"qdd_{side}"],
            trial[f"grf_{side}"],
            trial[f"cop_{side}"],
            trial[f"free_moment_{side}"],
            side=side,
            **kw,
        )
    )


def _length_series(trial, amp):
    """Relative length factors (1 + amp sin) of thigh, shank, foot and their time derivatives."""
    ph = trial["phase"]
    w = 2 * np.pi / trial["cycle_s"]
    out = []
    for h, ph0 in ((1, 0.3), (2, 1.1), (1, 2.0)):
        s = 1 + amp * np.sin(2 * np.pi * h * ph + ph0)
        sd = amp * h * w * np.cos(2 * np.pi * h * ph + ph0)
        sdd = -amp * (h * w) ** 2 * np.sin(2 * np.pi * h * ph + ph0)
        out.append((s, sd, sdd))
    return out


def _time_varying_lengths(design, trial, amp):
    """Spec 11.4b: b1 (per-frame geometry) and b2 (prismatic length joints) moments, (T, 15)."""
    import jax
    import jax.numpy as jnp

    (sK, sdK, sddK), (sA, sdA, sddA), (sT, _, _) = _length_series(trial, amp)
    T = len(trial["t"])
    # b1: a Design per frame, p_K(t) = s_K(t) p_K etc. (rates of change ignored)
    dT = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (T,) + jnp.shape(x)), design)
    dT = dataclasses.replace(
        dT,
        p_knee=design.p_knee[None] * sK[:, None, None],
        p_ankle=design.p_ankle[None] * sA[:, None, None],
        p_toe=design.p_toe[None] * sT[:, None, None],
    )
    b1 = _moments(dT, trial, design_axis=0)
    # b2: 17 coordinates; the length coordinate is |p(t)| - |p_static| along the static axis
    LK = float(jnp.linalg.norm(design.p_knee[0]))
    LA = float(jnp.linalg.norm(design.p_ankle[0]))

    def ins(x, k, a):
        return np.concatenate(
            [x[:, :9], (LK * k)[:, None], x[:, 9:12], (LA * a)[:, None], x[:, 12:]], axis=1
        )

    q17 = ins(trial["q_left"], sK - 1, sA - 1)
    qd17 = ins(trial["qd_left"], sdK, sdA)
    qdd17 = ins(trial["qdd_left"], sddK, sddA)
    tau17 = np.asarray(
        _jitted("inverse_dynamics_kw")(
            design,
            q17,
            qd17,
            qdd17,
            trial["grf_left"],
            trial["cop_left"],
            trial["free_moment_left"],
            length_joints=True,
        )
    )
    b2 = np.delete(tau17, [9, 13], axis=1)
    return b1, b2


def _phase_masks(trial, side="left"):
    contact = trial[f"grf_{side}"][:, 2] > 20.0
    return contact, ~contact


def _gs_plot(out, name, title, pct, curves, ylabel="moment (N m)"):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6), sharex=True)
    labels = ("hip extensor", "knee extensor", "ankle plantarflexor")
    for j, ax in enumerate(axes):
        for lab, (y, style) in curves.items():
            ax.plot(pct, y[:, j], style, label=lab, lw=1.4)
        ax.axvline(GS_STANCE_END * 100, color="0.7", lw=0.8)
        ax.set_title(labels[j])
        ax.set_xlabel("gait cycle (%)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel(ylabel)
    axes[-1].legend(fontsize=7)
    fig.suptitle(title)
    figure(out / f"{name}.png", fig)


def _gs_compute(cfg: StudiesConfig, B, trial) -> dict:
    """Step 2: raw tau (T, 15) of every study of spec 11 on the baseline kinematics and wrench."""
    from jaxkin.mechanisms import gait_chain as gc

    tasks = [
        ("B", lambda: _moments(B, trial)),
        ("inertia_off", lambda: _moments(B.replace(inertia_scale=0.0), trial)),
    ]
    for k in cfg.kappas:
        tasks.append((f"mass_k{k:g}", lambda k=k: _moments(B.replace(mass_scale=k), trial)))
    for f in cfg.com_fracs:
        tasks.append(
            (f"com_f{f:g}", lambda f=f: _moments(B.replace(com_frac=np.full(4, f)), trial))
        )
    cop_local = np.asarray(gc.cop_in_foot(trial["segments_left"], trial["cop_left"]))
    for lam in cfg.lambdas:
        tasks.append(
            (f"length_l{lam:g}_world", lambda lam=lam: _moments(B.replace(length_scale=lam), trial))
        )
        Bf = dataclasses.replace(B.replace(length_scale=lam), cop_reference="foot_fixed")
        tasks.append(
            (f"length_l{lam:g}_footfixed", lambda Bf=Bf: _moments(Bf, trial, cop_local=cop_local))
        )
    tv = {}
    tasks.append(
        (
            "length_b1",
            lambda: tv.setdefault("b", _time_varying_lengths(B, trial, cfg.length_variation))[0],
        )
    )
    tasks.append(
        (
            "length_b2",
            lambda: tv.setdefault("b", _time_varying_lengths(B, trial, cfg.length_variation))[1],
        )
    )
    A = B.replace(added_mass=cfg.added_mass_kg, added_mass_frac=cfg.added_mass_frac)
    Ad = dataclasses.replace(A, added_mass_variant="distributed")
    tasks.append(("asym_concentrated", lambda: _moments(A, trial)))
    tasks.append(("asym_distributed", lambda: _moments(Ad, trial)))
    tasks.append(("right_B", lambda: _moments(B, trial, side="right")))
    tasks.append(("right_asym_concentrated", lambda: _moments(A, trial, side="right")))
    tasks.append(("right_asym_distributed", lambda: _moments(Ad, trial, side="right")))
    return {name: fn() for name, fn in progress(tasks, desc="gait_studies")}


def _gs_peaks(trial, curves) -> tuple[dict, dict]:
    """Step 3a: stance / swing peaks of every curve and their differences from the baseline.

    Returns:
        (summary entries, peaks.csv columns).
    """
    stance, swing = _phase_masks(trial)
    summary = {}
    rows = {"name": [], "joint": [], "phase": [], "peak": [], "peak_diff": [], "max_abs_diff": []}
    for name, y in curves.items():
        base = curves["right_B"] if name.startswith("right_") else curves["B"]
        st, sw = (stance, swing) if not name.startswith("right_") else _phase_masks(trial, "right")
        for j, jn in enumerate(GS_JOINTS):
            for ph_name, m in (("stance", st), ("swing", sw)):
                pk = _peak(y[m, j])
                pkB = _peak(base[m, j])
                mad = float(np.max(np.abs(y[m, j] - base[m, j]))) if m.any() else float("nan")
                summary[f"{name}_{jn}_{ph_name}_peak_Nm"] = pk
                if name not in ("B", "right_B"):
                    summary[f"{name}_{jn}_{ph_name}_peak_diff_Nm"] = pk - pkB
                    summary[f"{name}_{jn}_{ph_name}_max_abs_diff_Nm"] = mad
                rows["name"].append(name)
                rows["joint"].append(jn)
                rows["phase"].append(ph_name)
                rows["peak"].append(pk)
                rows["peak_diff"].append(pk - pkB)
                rows["max_abs_diff"].append(mad)
    return summary, rows


def _gs_identities(cfg: StudiesConfig, B, trial, raw) -> dict:
    """Step 3b: the exact identities of spec 11.2 / 7.3 and the generator's force balance."""
    _, swing = _phase_masks(trial)
    summary = {}
    # spec 11.2 identities: exactly equally spaced; kappa = 0 without contact: tau_7..15 = 0
    if {0.0, 1.0, 2.0} <= set(cfg.kappas):
        r0, r1, r2 = raw["mass_k0"], raw["mass_k1"], raw["mass_k2"]
        summary["mass_linearity_max_dev_Nm"] = float(np.max(np.abs((r2 - r1) - (r1 - r0))))
        summary["mass_k0_swing_max_abs_tau_Nm"] = float(np.max(np.abs(r0[swing][:, 6:])))
    if 1.0 in cfg.lambdas:
        summary["footfixed_vs_world_l1_max_diff_Nm"] = float(
            np.max(np.abs(raw["length_l1_footfixed"] - raw["length_l1_world"]))
        )
    # the tree check of the generator: both feet's forces balance M (a_COM - g) exactly
    tau_tree = _tree_root_force(B, trial)
    summary["tree_root_force_residual_max_N"] = float(np.max(np.abs(tau_tree)))
    return summary


def _gs_tables(out: Path, trial, pct, curves, rows):
    """Step 4: moments.csv (every curve), trial.csv (the left leg's inputs), peaks.csv."""
    import csv

    cols = {"percent": pct}
    for name, y in curves.items():
        for j, jn in enumerate(GS_JOINTS):
            cols[f"{name}_{jn}"] = y[:, j]
    write_csv(out / "moments.csv", cols)
    write_csv(
        out / "trial.csv",
        {
            "t": trial["t"],
            **{f"q{i + 1}_left": trial["q_left"][:, i] for i in range(15)},
            "grf_x_left": trial["grf_left"][:, 0],
            "grf_y_left": trial["grf_left"][:, 1],
            "grf_z_left": trial["grf_left"][:, 2],
            "cop_x_left": trial["cop_left"][:, 0],
            "cop_y_left": trial["cop_left"][:, 1],
            "free_moment_left": trial["free_moment_left"],
        },
    )
    with open(out / "peaks.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(list(rows))
        for r in zip(*rows.values()):
            w.writerow([x if isinstance(x, str) else f"{x:.6g}" for x in r])


def _gs_figures(out: Path, cfg: StudiesConfig, pct, curves):
    """Step 5: one figure per study (the source shows the moment curves of each study)."""
    base = {"B (baseline)": (curves["B"], "k-")}
    _gs_plot(
        out,
        "study_11_1_inertia",
        "11.1 inertia on / off",
        pct,
        {**base, "I_C = 0": (curves["inertia_off"], "r--")},
    )
    _gs_plot(
        out,
        "study_11_2_mass",
        "11.2 mass scale kappa",
        pct,
        {
            f"kappa = {k:g}": (curves[f"mass_k{k:g}"], s)
            for k, s in zip(cfg.kappas, ("b:", "k-", "r--", "g-."))
        },
    )
    _gs_plot(
        out,
        "study_11_3_com",
        "11.3 COM location",
        pct,
        {
            **base,
            **{
                f"f = {f:g}": (curves[f"com_f{f:g}"], s)
                for f, s in zip(cfg.com_fracs, ("b--", "r--", "g-."))
            },
        },
    )
    _gs_plot(
        out,
        "study_11_4a_length",
        "11.4a length scale lambda (solid: world COP, dashed: foot-fixed COP)",
        pct,
        {
            **{
                f"lambda {lam:g} world": (curves[f"length_l{lam:g}_world"], c + "-")
                for lam, c in zip(cfg.lambdas, "brgk")
            },
            **{
                f"lambda {lam:g} foot": (curves[f"length_l{lam:g}_footfixed"], c + "--")
                for lam, c in zip(cfg.lambdas, "brgk")
            },
        },
    )
    _gs_plot(
        out,
        "study_11_4b_varying_length",
        f"11.4b time-varying lengths (+-{100 * cfg.length_variation:g} %)",
        pct,
        {
            **base,
            "b1 per-frame geometry": (curves["length_b1"], "r--"),
            "b2 length joints": (curves["length_b2"], "b:"),
        },
    )
    _gs_plot(
        out,
        "study_11_5_added_mass",
        f"11.5 {cfg.added_mass_kg:g} kg on the left shank (right: the right leg)",
        pct,
        {
            **base,
            "concentrated": (curves["asym_concentrated"], "r--"),
            "distributed": (curves["asym_distributed"], "b:"),
            "right B": (curves["right_B"], "0.5"),
            "right concentrated": (curves["right_asym_concentrated"], "m--"),
        },
    )


@study("gait_studies", StudiesConfig)
def run_studies(cfg: StudiesConfig, out: Path) -> dict:
    """All parameter studies of spec 11 on the synthetic walking trial."""
    import jax

    jax.config.update("jax_enable_x64", True)
    B, trial = _gs_trial(cfg)  # step 1: the trial
    pct = 100.0 * (trial["phase"] - trial["phase"][0]) / (trial["phase"][-1] - trial["phase"][0])
    raw = _gs_compute(cfg, B, trial)
    curves = {name: _sagittal(tau) for name, tau in raw.items()}  # extensor positive, (T, 3)
    summary = {
        "n_samples": len(trial["t"]),
        "stride_m": trial["stride_m"],
        "contact_speed_rms_left_mps": trial["contact_speed_rms_left_mps"],
        "grf_peak_vertical_bw": float(trial["grf_left"][:, 2].max() / (trial["mass_total"] * 9.81)),
    }
    peaks, rows = _gs_peaks(trial, curves)
    summary.update(peaks)
    summary.update(_gs_identities(cfg, B, trial, raw))
    _gs_tables(out, trial, pct, curves, rows)
    _gs_figures(out, cfg, pct, curves)
    if cfg.pipeline:
        summary.update(_pipeline_check(cfg, B, out))
    _gs_notes(out, cfg, trial, summary)  # step 6: notes
    return summary


def _tree_root_force(design, trial):
    import jax
    import jax.numpy as jnp

    from jaxkin.mechanisms import gait_chain as gc

    qt = np.concatenate([trial["q_left"], trial["q_right"][:, 6:]], axis=1)
    qdt = np.concatenate([trial["qd_left"], trial["qd_right"][:, 6:]], axis=1)
    qddt = np.concatenate([trial["qdd_left"], trial["qdd_right"][:, 6:]], axis=1)
    grf = np.stack([trial["grf_left"], trial["grf_right"]], axis=1)
    cop = np.stack([trial["cop_left"], trial["cop_right"]], axis=1)
    tz = np.stack([trial["free_moment_left"], trial["free_moment_right"]], axis=1)
    # out of contact the COP is irrelevant (zero wrench): keep it finite
    cop = np.where(np.isfinite(cop), cop, 0.0)
    tau = jax.jit(jax.vmap(gc.inverse_dynamics_tree_sample, in_axes=(None, 0, 0, 0, 0, 0, 0)))(
        design, jnp.asarray(qt), qdt, qddt, grf, cop, tz
    )
    # only the force components are balanced by construction; below the 20 N threshold the
    # plate force is dropped, so compare where both feet are either loaded or clearly unloaded
    F = np.asarray(tau)[:, :3]
    ok = np.all((grf[:, :, 2] > 20.0) | (grf[:, :, 2] < 1e-9), axis=1)
    return F[ok]


def _pipeline_check(cfg, design, out):
    """Full pipeline on a longer record: poses -> joint_angles -> smooth -> inverse_dynamics."""
    from jaxkin.mechanisms import gait_chain as gc

    long = synthetic_trial(design, cfg.cycle_s, cfg.rate_hz, t_start_cycles=-0.3, t_end_cycles=1.3)
    q = np.asarray(gc.joint_angles(long["segments_left"]))
    qs, qd, qdd = (
        np.asarray(x) for x in _jitted("smooth")(long["t"], q, cfg.pipeline_fc_hz, order=5)
    )
    tau_p = np.asarray(
        _jitted("inverse_dynamics")(
            design, qs, qd, qdd, long["grf_left"], long["cop_left"], long["free_moment_left"]
        )
    )
    tau_e = _moments(design, long)
    inside = (long["phase"] >= 0) & (long["phase"] <= 1)
    e = _sagittal(tau_p)[inside] - _sagittal(tau_e)[inside]
    res = {
        f"pipeline_rms_{jn}_Nm": float(np.sqrt(np.mean(e[:, j] ** 2)))
        for j, jn in enumerate(GS_JOINTS)
    }
    res["pipeline_angle_max_err_rad"] = float(np.max(np.abs(q - long["q_left"])))
    return res


def _gs_parameter_rows():
    from jaxkin.mechanisms import gait_chain as gc

    m, _, I = (np.asarray(x) for x in gc.segment_parameters(gc.Design.paper()))
    quoted = (
        ("HAT mass (kg)", 34.375, m[0]),
        ("thigh mass (kg)", 5.070, m[1]),
        ("shank mass (kg)", 2.358, m[2]),
        ("foot mass (kg)", 0.735, m[3]),
        ("thigh transverse inertia (kg m^2)", 0.0696, I[1, 0, 0]),
        ("shank transverse inertia (kg m^2)", 0.0285, I[2, 0, 0]),
        ("HAT transverse inertia (kg m^2)", 1.536, I[0, 0, 0]),
    )
    return [f"| {n} | {a:g} | {b:.4g} |" for n, a, b in quoted]


def _gs_notes(out, cfg, trial, s):
    lines = [
        "Parameter studies of spec 11 (Song 2004) on a **synthetic** 3-D walking trial: the source's",
        "capture data is not available, so its figures cannot be compared number for number. The",
        f"trial: subject H = 1.48 m, M = 50.7 kg (the source's), stride {s['stride_m']:.2f} m in {cfg.cycle_s:g} s,",
        f"{cfg.rate_hz:g} Hz, anatomical joint-angle curves from textbook key points (Fourier series, 8",
        "harmonics), root height and speed prescribed (+-1.2 cm bounce, +-10 % speed, +-2 cm sway),",
        "ground force = M (a_COM - g) of the two-leg tree split by a smooth double-support weight,",
        "COP heel -> 2nd metatarsal head along the stance foot, free moment +-2 N m. The force balance",
        f"is exact (tree root force residual {s['tree_root_force_residual_max_N']:.1e} N); the moments are",
        "not (no optimisation), and the stance foot is not exactly still (lowest sole point speed",
        f"{s['contact_speed_rms_left_mps']:.2f} m/s RMS in single support). Peak vertical GRF"
        f" {s['grf_peak_vertical_bw']:.2f} BW.",
        "",
        "Segment parameters (Winter's table, fallback lengths of spec 5.3) against the values the",
        "spec quotes for the source's subject (spec 5.4):",
        "",
        "| quantity | spec 5.4 | ours |",
        "|---|---|---|",
        *_gs_parameter_rows(),
        "",
        "Moments: extensor-positive sagittal (hip = +tau7, knee = -tau10, ankle = +tau13), N m. Stance",
        "= left F_z > 20 N. Every study reuses the baseline q, qd, qdd and ground wrench (spec 11).",
        "",
        "| study | hip stance peak | knee stance peak | ankle stance peak | hip swing peak | knee swing peak |",
        "|---|---|---|---|---|---|",
    ]
    names = sorted(
        {k.rsplit("_hip_stance_peak_Nm", 1)[0] for k in s if k.endswith("_hip_stance_peak_Nm")},
        key=lambda n: (n != "B", n),
    )
    for n in names:
        lines.append(
            f"| {n} | {s[f'{n}_hip_stance_peak_Nm']:.1f} | {s[f'{n}_knee_stance_peak_Nm']:.1f} | "
            f"{s[f'{n}_ankle_stance_peak_Nm']:.1f} | {s[f'{n}_hip_swing_peak_Nm']:.1f} | {s[f'{n}_knee_swing_peak_Nm']:.1f} |"
        )
    lines += [
        "",
        "Checks: mass scale curves equally spaced to "
        f"{s.get('mass_linearity_max_dev_Nm', float('nan')):.1e} N m (spec 11.2, exact in theory); kappa = 0 in swing "
        f"|tau_7..15| <= {s.get('mass_k0_swing_max_abs_tau_Nm', float('nan')):.1e} N m; world and foot-fixed COP agree at "
        f"lambda = 1 to {s.get('footfixed_vs_world_l1_max_diff_Nm', float('nan')):.1e} N m.",
    ]
    if "pipeline_rms_hip_Nm" in s:
        lines += [
            "",
            f"Full pipeline (poses -> joint angles -> quintic spline {cfg.pipeline_fc_hz:g} Hz -> RNEA) on a",
            "record 0.3 cycles longer at each end, against the exact moments over the cycle: RMS "
            f"hip {s['pipeline_rms_hip_Nm']:.2f}, knee {s['pipeline_rms_knee_Nm']:.2f}, ankle "
            f"{s['pipeline_rms_ankle_Nm']:.2f} N m (smoothing bias of the 6 Hz cut-off on a 1 Hz gait).",
        ]
    lines += [
        "",
        "Gaps: the source's curves are of a real child's trial and are not reproduced; the asymmetric",
        "study uses the symmetric trial's kinematics and wrench (the source's loaded trial had its own),",
        "so it isolates the parameter effect. 11.4b uses a synthetic +-"
        f"{100 * cfg.length_variation:g} % length oscillation (soft-tissue-like), not measured lengths.",
    ]
    (out / "notes.md").write_text("\n".join(lines) + "\n")


# ---------------------------------------------------------------------------- gait_sensitivity


def _sensitivity_params(design):
    """(label, field, index, kind) of every segment parameter; kind 'rel' or 'len' (coordinate)."""
    segs = ("hat", "thigh", "shank", "foot")
    out = [("body_mass", "body_mass", (), "rel")]
    for f in ("mass_frac", "com_frac", "rho_sag", "rho_trans", "rho_long"):
        for k, sg in enumerate(segs):
            out.append((f"{f}[{sg}]", f, (k,), "rel"))
    for f in ("p_hip", "p_knee", "p_ankle", "p_toe"):
        for a, ax in enumerate("xyz"):
            out.append((f"{f}_left.{ax}", f, (0, a), "len"))
    for a, ax in enumerate("xyz"):
        out.append((f"s_ub.{ax}", "s_ub", (a,), "len"))
    out += [
        ("added_mass (per kg)", "added_mass", (), "abs"),
        ("mass_scale", "mass_scale", (), "rel"),
        ("inertia_scale", "inertia_scale", (), "rel"),
        ("length_scale", "length_scale", (), "rel"),
    ]
    return out


def _sens_compute(B, trial):
    """Step 2: the sagittal moments y0 (T, 3), their Jacobian (a Design of (T, 3, *leaf)) and
    ``sagittal(design)`` (jitted; reused for the finite variations)."""
    import jax
    import jax.numpy as jnp

    from jaxkin.mechanisms import gait_chain as gc

    sgn = jnp.array([s for _, s in GS_SAGITTAL])
    idx = np.array([i for i, _ in GS_SAGITTAL])

    def sagittal_moments(d):
        tau = gc.inverse_dynamics(
            d,
            trial["q_left"],
            trial["qd_left"],
            trial["qdd_left"],
            trial["grf_left"],
            trial["cop_left"],
            trial["free_moment_left"],
        )
        return tau[:, idx] * sgn

    sagittal = jax.jit(sagittal_moments)
    y0 = np.asarray(sagittal(B))
    J = jax.jit(jax.jacfwd(sagittal_moments))(B)
    return y0, J, sagittal


def _sens_rows(cfg: StudiesConfig, B, J) -> list:
    """Step 3: (label, kind, value, step, RMS (3), max (3)) per parameter, largest effect first."""
    rows = []
    for label, field, ix, kind in _sensitivity_params(B):
        d = np.asarray(getattr(J, field))[(slice(None), slice(None)) + ix]  # (T, 3)
        val = float(np.asarray(getattr(B, field))[ix])
        step = {"rel": cfg.perturbation_rel * val, "len": cfg.perturbation_m, "abs": 1.0}[kind]
        dy = d * step
        rows.append(
            (label, kind, val, step, *np.sqrt(np.mean(dy**2, axis=0)), *np.max(np.abs(dy), axis=0))
        )
    rows.sort(key=lambda r: -max(r[4:7]))
    return rows


def _sens_table(out: Path, rows):
    """Step 4: sensitivity.csv."""
    import csv

    with open(out / "sensitivity.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            [
                "parameter",
                "kind",
                "value",
                "step",
                "rms_hip_Nm",
                "rms_knee_Nm",
                "rms_ankle_Nm",
                "max_hip_Nm",
                "max_knee_Nm",
                "max_ankle_Nm",
            ]
        )
        for r in rows:
            w.writerow([r[0], r[1]] + [f"{x:.6g}" for x in r[2:]])


def _sens_summary(B, rows, y0, J, sagittal) -> tuple[dict, dict]:
    """Step 5: per-parameter RMS effects, the HAT check and the linear predictions of spec 11.

    Returns:
        (summary, {study: max error of the linear prediction (N m)}).
    """
    summary = {"n_parameters": len(rows)}
    for r in rows:
        key = r[0].replace("[", "_").replace("]", "").replace(".", "_").replace(" (per kg)", "")
        for j, jn in enumerate(GS_JOINTS):
            summary[f"sens_rms_{key}_{jn}_Nm"] = r[4 + j]
    hat = [r for r in rows if "[hat]" in r[0] or r[0].startswith("s_ub")]
    summary["hat_params_max_abs_effect_Nm"] = max(max(r[7:10]) for r in hat)
    # linearisation against the source's finite variations (spec 11)
    lin = {}
    for name, d_var, field, delta in (
        ("mass_k2", B.replace(mass_scale=2.0), "mass_scale", 1.0),
        ("inertia_off", B.replace(inertia_scale=0.0), "inertia_scale", -1.0),
        ("length_l1.05", B.replace(length_scale=1.05), "length_scale", 0.05),
    ):
        actual = np.asarray(sagittal(d_var)) - y0
        pred = np.asarray(getattr(J, field)) * delta
        lin[name] = float(np.max(np.abs(actual - pred)))
        summary[f"linear_prediction_max_err_{name.replace('.', '')}_Nm"] = lin[name]
        summary[f"actual_max_change_{name.replace('.', '')}_Nm"] = float(np.max(np.abs(actual)))
    return summary, lin


def _sens_figure(out: Path, rows):
    """Step 6: sensitivity_ranked.png, the top 15 by RMS effect."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    top = rows[:15][::-1]
    fig, ax = plt.subplots(figsize=(8, 5.5))
    yy = np.arange(len(top))
    for j, (jn, c) in enumerate(zip(GS_JOINTS, ("C0", "C1", "C2"))):
        ax.barh(yy + (j - 1) * 0.27, [r[4 + j] for r in top], height=0.27, color=c, label=jn)
    ax.set_yticks(
        yy,
        [
            f"{r[0]} ({'10 %' if r[1] == 'rel' else ('1 kg' if r[1] == 'abs' else '1 cm')})"
            for r in top
        ],
        fontsize=7,
    )
    ax.set_xlabel("RMS change of the sagittal moment over the cycle (N m)")
    ax.legend()
    ax.set_title("Joint-moment sensitivity to segment parameters (jax.jacfwd)")
    figure(out / "sensitivity_ranked.png", fig)


def _sens_notes(out: Path, cfg: StudiesConfig, rows, summary, lin):
    """Step 7: notes.md (method, the top 25, the checks)."""
    lines = [
        "Sensitivity of the sagittal hip, knee and ankle moments (extensor positive) over the synthetic",
        "gait cycle of `gait_studies` to every parameter of the Design, by forward-mode autodiff",
        "through the chain construction and the RNEA (the source varied three parameters by hand).",
        f"Effect = RMS (and max) over the cycle of (d tau / d p) times a {100 * cfg.perturbation_rel:g} % change of a",
        f"positive parameter, a {100 * cfg.perturbation_m:g} cm displacement of a coordinate, or 1 kg of added mass.",
        "",
        "| rank | parameter | step | hip RMS | knee RMS | ankle RMS | max over cycle |",
        "|---|---|---|---|---|---|---|",
    ]
    for k, r in enumerate(rows[:25]):
        lines.append(
            f"| {k + 1} | {r[0]} | {r[3]:.4g} | {r[4]:.3f} | {r[5]:.3f} | {r[6]:.3f} | {max(r[7:10]):.3f} |"
        )
    lines += [
        "",
        f"HAT parameters (mass, COM, radii, shoulder vector) change no joint moment: max effect "
        f"{summary['hat_params_max_abs_effect_Nm']:.1e} N m (spec 5.3: they enter only tau_1..6).",
        "Linear prediction d tau/d p * delta against the actual study (max error over the cycle, N m): "
        + ", ".join(
            f"{k} {v:.2e} (change {summary['actual_max_change_' + k.replace('.', '') + '_Nm']:.2f})"
            for k, v in lin.items()
        )
        + ". Mass scale and inertia on/off are exactly linear; the length scale is not.",
    ]
    (out / "notes.md").write_text("\n".join(lines) + "\n")


@study("gait_sensitivity", StudiesConfig)
def run_sensitivity(cfg: StudiesConfig, out: Path) -> dict:
    """d(hip, knee, ankle sagittal moment)(t) / d(every segment parameter) by jax.jacfwd, ranked."""
    import jax

    jax.config.update("jax_enable_x64", True)
    B, trial = _gs_trial(cfg)  # step 1: the trial
    y0, J, sagittal = _sens_compute(B, trial)
    rows = _sens_rows(cfg, B, J)
    _sens_table(out, rows)
    summary, lin = _sens_summary(B, rows, y0, J, sagittal)
    _sens_figure(out, rows)
    _sens_notes(out, cfg, rows, summary, lin)
    return summary
