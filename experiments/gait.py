"""Gait studies (spec gait_chain.md): external-data validation and the source's parameter studies.

Studies in this module:
- ``gait_isb``: the ISB inverse-dynamics benchmark (van den Bogert & de Koning 1996) through the
  pipeline of the spec (joint angles -> quintic smoothing spline -> RNEA of the 15-joint chain
  with the ground wrench), RMS moment errors by the metric of spec 16.
- ``gait_isb_sweep``: the same, decimated and with marker noise, over a range of cut-offs, with
  and without matched filtering of the ground wrench.
- ``gait_winter``: Winter's Table A.1 raw markers -> smoothed sagittal hip, knee, ankle angles.
- (the parameter studies of spec 11 follow in their own section.)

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

        from jaxkin.mechanisms import gait_chain as gc
        from jaxkin.smoothing import smooth

        fns = {
            "smooth": jax.jit(smooth, static_argnames=("order",)),
            "inverse_dynamics": jax.jit(gc.inverse_dynamics),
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


@study("gait_winter", WinterConfig)
def run_winter(cfg: WinterConfig, out: Path) -> dict:
    """Winter Table A.1 markers -> smoothed sagittal hip, knee, ankle angles (angles.csv)."""
    import jax

    jax.config.update("jax_enable_x64", True)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from jaxkin.io import read_winter_filtered, read_winter_table_a1
    from jaxkin.smoothing import smooth

    raw = read_winter_table_a1()
    raw.require_complete()
    names = raw.names
    # the file's TIME column is rounded to 1 ms; the trial is uniformly sampled at 69.9 Hz
    t = np.arange(raw.n_frames) / raw.rate_hz
    sm = jax.jit(smooth, static_argnames=("order",))
    if cfg.smooth == "markers":
        Y = np.concatenate([raw[n] for n in names], axis=1)
        Ys = np.asarray(sm(t, Y, cfg.fc_hz, order=cfg.order)[0])
        mk = {n: Ys[:, 2 * i : 2 * i + 2] for i, n in enumerate(names)}
        ang = winter_joint_angles(mk)
    else:
        ang = np.asarray(sm(t, winter_joint_angles(raw.markers), cfg.fc_hz, order=cfg.order)[0])
    ang_raw = winter_joint_angles(raw.markers)
    filt = read_winter_filtered()
    ang_f = winter_joint_angles(filt.markers)
    frame = np.arange(1, raw.n_frames + 1)
    write_csv(
        out / "angles.csv",
        {"frame": frame, "hip_deg": ang[:, 0], "knee_deg": ang[:, 1], "ankle_deg": ang[:, 2]},
        fmt="%.6g",
    )
    # comparison: interior frames (spec 4.5: ends degrade), i.e. without 5 frames at each end
    inner = slice(5, raw.n_frames - 5)
    rms_f = np.sqrt(np.mean((ang[inner] - ang_f[inner]) ** 2, axis=0))
    rms_raw = np.sqrt(np.mean((ang[inner] - ang_raw[inner]) ** 2, axis=0))
    fig, axes = plt.subplots(3, 1, figsize=(7, 7.5), sharex=True)
    for k, (ax, j) in enumerate(zip(axes, ("hip", "knee", "ankle"))):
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
    stride = slice(WINTER_EVENTS["HCR"][0] - 1, WINTER_EVENTS["HCR"][1])
    summary = {
        "n_frames": int(raw.n_frames),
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
    for k, j in enumerate(("hip", "knee", "ankle")):
        summary[f"rms_vs_filtered_{j}_deg"] = float(rms_f[k])
        summary[f"rms_vs_raw_{j}_deg"] = float(rms_raw[k])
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
    for k, j in enumerate(("hip", "knee", "ankle")):
        lines.append(f"| {j} | {rms_f[k]:.2f} | {rms_raw[k]:.2f} | {np.ptp(ang[stride, k]):.1f} |")
    lines += [
        "",
        "Differences from the filtered file of up to about a degree are the size expected from "
        "two different low-pass filters (the PROVENANCE quotes 2-5 mm RMS marker differences "
        "between the files) over 0.1-0.4 m segment lines.",
    ]
    (out / "notes.md").write_text("\n".join(lines) + "\n")
    return summary
