"""Studies of the three-pantograph 6-DOF haptic device (Yoon and Ryu 2001).

- ``pantograph_comparison`` (spec section 11): the proposed device, the UCI hand controller and
  the KAIST master along the axis O_z = 240 ... 290 mm (GPI, GCI, sensitivity), their
  constant-orientation workspaces and their orientation workspaces at (0, 0, 230 mm).
- ``pantograph_design_study`` (spec section 10): Table-1-style one-at-a-time sweeps of L1/L2,
  (L1 + L2)/L3, R0/R1 and SL1 (two readings), every index over the COW.
- ``pantograph_optimize`` (beyond the source): gradient-based design optimisation with optax of
  (L1, L2, L3, R0, R1) for a weighted, region-averaged GPI/GCI objective, with a smooth penalty
  that keeps a working region feasible, from many starts at once (vmap over designs).

Indices use the handle twist (v_P; omega) with lengths in metres (spec 1, 8).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from experiments.runner import figure, progress, study, write_csv
from jaxkin import indices, optimize
from jaxkin import workspace as ws
from jaxkin.mechanisms import haptic_rivals as hr
from jaxkin.mechanisms import pantograph_haptic as ph

DEG = math.pi / 180.0
DEVICES = ("proposed", "uci", "kaist")


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


# ----------------------------------------------------------------------------- per-pose kernels
# Module-level functions so that workspace.evaluate compiles each once (designs are traced args).


def _feas_prop(p, R, d):
    return ph.feasible(d, p, R)


def _feas_prop_lim(p, R, d, theta_lim):
    return ph.feasible(d, p, R, theta_lim=theta_lim)


def _feas_prop_motor(p, R, d):
    return ph.feasible(d, p, R, motor_range=(0.0, math.pi))


def _feas_rival(p, R, d, ball_limit):
    return hr.feasible(d, p, R, ball_limit=ball_limit)


def _local(J):
    pay = indices.payload_split(J)
    iso = indices.isotropy_split(J)
    S = indices.sensitivity(J)
    return {**pay, "iso_full": iso["full"], "iso_pos": iso["pos"], "iso_ori": iso["ori"], "S": S}


def _local_prop(p, R, d, theta_lim):
    out = _local(ph.jacobian(d, p, R))
    out["feasible"] = ph.feasible(d, p, R, theta_lim=theta_lim)
    return out


def _local_rival(p, R, d, ball_limit):
    out = _local(hr.jacobian(d, p, R))
    out["feasible"] = hr.feasible(d, p, R, ball_limit=ball_limit)
    return out


def _cube(center, half, n):
    g = np.linspace(-half, half, n)
    X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
    return np.asarray(center) + np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=-1)


def _device(name):
    return ph.Design.paper() if name == "proposed" else hr.Design.paper(name)


def _local_fn(name):
    return _local_prop if name == "proposed" else _local_rival


def _summ_local(loc, mask=None):
    """Workspace means of the local indices (NaN when no sample is feasible)."""
    m = np.ones(len(loc["max"]), bool) if mask is None else np.asarray(mask, bool)
    out = {}
    if not m.any():
        keys = [
            "gpi_max",
            "gpi_min",
            "gpi_force_max",
            "gpi_force_min",
            "gpi_torque_max",
            "gpi_torque_min",
            "gci",
            "gci_pos",
            "gci_ori",
        ]
        out = {k: math.nan for k in keys}
        for k in ("S_x", "S_y", "S_z", "S_u", "S_v", "S_gamma", "S_trans", "S_rot"):
            out[k + "_mean"] = math.nan
            out[k + "_median"] = math.nan
        return out
    mean = lambda k: float(np.mean(loc[k][m]))  # noqa: E731
    out.update(
        gpi_max=mean("max"),
        gpi_min=mean("min"),
        gpi_force_max=mean("force_max"),
        gpi_force_min=mean("force_min"),
        gpi_torque_max=mean("torque_max"),
        gpi_torque_min=mean("torque_min"),
        gci=mean("iso_full"),
        gci_pos=mean("iso_pos"),
        gci_ori=mean("iso_ori"),
    )
    S = loc["S"][m]  # at R = I the Euler sensitivities equal the omega rows (spec 10.3)
    cols = {
        "S_x": S[:, 0],
        "S_y": S[:, 1],
        "S_z": S[:, 2],
        "S_u": S[:, 3],
        "S_v": S[:, 4],
        "S_gamma": S[:, 5],
        "S_trans": S[:, :3].sum(1),
        "S_rot": S[:, 3:].sum(1),
    }
    for k, v in cols.items():
        out[k + "_mean"] = float(np.mean(v))
        out[k + "_median"] = float(np.median(v))
    return out


# ----------------------------------------------------------------------------- comparison (11)


@dataclasses.dataclass(frozen=True)
class ComparisonConfig:
    oz_mm: tuple[float, ...] = tuple(240.0 + 5.0 * k for k in range(11))
    cube_mm: float = 30.0  # edge of the averaging cube
    cube_n: int = 7  # samples per edge (7^3)
    h_mm: float = 5.0  # COW grid spacing
    theta_lim_deg: float = 20.0  # RRR limit of the proposed device
    ball_limits_deg: tuple[float, ...] = (30.0, 60.0)  # the two readings of the ball range
    ow_position_mm: tuple[float, float, float] = (0.0, 0.0, 230.0)
    phi_step_deg: float = 10.0
    theta_step_deg: float = 1.0
    sigma_step_deg: float = 4.0

    def validate(self):
        if not self.oz_mm:
            raise ValueError("config key 'oz_mm' must list at least one height")
        for k in ("cube_mm", "h_mm", "phi_step_deg", "theta_step_deg", "sigma_step_deg"):
            if not getattr(self, k) > 0:
                raise ValueError(f"config key {k!r} must be positive")
        if self.cube_n < 1:
            raise ValueError("config key 'cube_n' must be >= 1")
        if len(self.ball_limits_deg) < 1:
            raise ValueError("config key 'ball_limits_deg' needs at least one value")


def _axis_curves(cfg, devices):
    rows = {name: [] for name in devices}
    for oz in progress(cfg.oz_mm, desc="O_z"):
        c = np.array([0.0, 0.0, oz * 1e-3])
        pts = _cube(c, 0.5 * cfg.cube_mm * 1e-3, cfg.cube_n)
        for name, d in devices.items():
            arg = math.inf if name != "proposed" else cfg.theta_lim_deg * DEG
            both = ws.evaluate(_local_fn(name), np.vstack([pts, c[None]]), np.eye(3), d, arg)
            loc = {k: v[:-1] for k, v in both.items()}
            centre = {k: v[-1:] for k, v in both.items()}
            mask = loc["feasible"]
            s = _summ_local(loc, mask)
            s.update(oz_mm=oz, n_feasible=int(np.sum(mask)), n_samples=len(pts))
            pc = _summ_local(centre)
            for k in (
                "gpi_force_max",
                "gpi_force_min",
                "gpi_torque_max",
                "gpi_torque_min",
                "gci_pos",
                "gci_ori",
            ):
                s["point_" + k] = pc[k]
            s["S_z_point"] = float(centre["S"][0, 2])
            s["S_gamma_point"] = float(centre["S"][0, 5])
            rows[name].append(s)
    return rows


def _ratio_best(rows, key, better="max"):
    """Per height: proposed / the better rival (larger for 'max', smaller for 'min')."""
    prop = np.array([r[key] for r in rows["proposed"]])
    riv = np.array([[r[key] for r in rows[n]] for n in ("uci", "kaist")])
    best = riv.max(axis=0) if better == "max" else riv.min(axis=0)
    return prop / best


@study("pantograph_comparison", ComparisonConfig)
def run_comparison(cfg: ComparisonConfig, out: Path) -> dict:
    jax.config.update("jax_enable_x64", True)
    plt = _plt()
    devices = {n: _device(n) for n in DEVICES}
    rows = _axis_curves(cfg, devices)
    summary = _axis_summary(out, cfg, rows)
    _plot_axis_curves(plt, out, cfg, rows)
    cows = _comparison_cows(out, cfg, devices, summary)
    _plot_cows(plt, out, cfg, cows)
    ows = _comparison_ows(cfg, devices, summary)
    _plot_ows(plt, out, cfg, ows, summary)
    _comparison_notes(out, cfg, summary, rows, list(cows), devices)
    return summary


def _axis_summary(out, cfg, rows):
    """Axis tables (CSV per device) and the ratio / mean summary keys of the axis curves."""
    for name in DEVICES:
        cols = {k: [r[k] for r in rows[name]] for k in rows[name][0]}
        write_csv(out / f"axis_indices_{name}.csv", cols)
    summary: dict = {}
    rf = _ratio_best(rows, "gpi_force_max")
    rt = _ratio_best(rows, "gpi_torque_max")
    rz = _ratio_best(rows, "S_z_point", better="min")
    rg = _ratio_best(rows, "S_gamma_point", better="min")
    summary.update(
        gpi_force_max_ratio_min=float(np.nanmin(rf)),
        gpi_force_max_ratio_max=float(np.nanmax(rf)),
        gpi_torque_max_ratio_min=float(np.nanmin(rt)),
        gpi_torque_max_ratio_max=float(np.nanmax(rt)),
        sensitivity_z_ratio_max=float(np.nanmax(rz)),
        sensitivity_gamma_ratio_max=float(np.nanmax(rg)),
    )
    for name in DEVICES:
        for k in ("gpi_force_max", "gpi_torque_max", "gci_pos", "gci_ori"):
            summary[f"{k}_mean_over_oz_{name}"] = float(np.nanmean([r[k] for r in rows[name]]))
        summary[f"cube_feasible_fraction_min_{name}"] = float(
            min(r["n_feasible"] / r["n_samples"] for r in rows[name])
        )
    return summary


def _plot_axis_curves(plt, out, cfg, rows):
    """Figure axis_indices.png: every index against the height O_z, one line per device."""
    oz = np.array(cfg.oz_mm)
    panels = [
        ("gpi_force_max", "GPI force, max [N/(N m)]"),
        ("gpi_force_min", "GPI force, min [N/(N m)]"),
        ("gpi_torque_max", "GPI torque, max [-]"),
        ("gpi_torque_min", "GPI torque, min [-]"),
        ("gci_pos", "GCI position"),
        ("gci_ori", "GCI orientation"),
        ("S_z_point", "sensitivity S_z [mm/rad]"),
        ("S_gamma_point", "sensitivity S_gamma [rad/rad]"),
    ]
    fig, axs = plt.subplots(2, 4, figsize=(16, 7))
    for ax, (k, lab) in zip(axs.ravel(), panels):
        for name in DEVICES:
            v = np.array([r[k] for r in rows[name]]) * (1e3 if k == "S_z_point" else 1.0)
            ax.plot(oz, v, "o-", label=name)
        ax.set_xlabel("O_z [mm]")
        ax.set_title(lab, fontsize=9)
        ax.grid(alpha=0.3)
    axs[0, 0].legend()
    fig.suptitle(
        f"Indices along the axis ({cfg.cube_mm:g} mm cube averages; sensitivity at the centre)"
    )
    fig.tight_layout()
    figure(out / "axis_indices.png", fig)


def _comparison_cows(out, cfg, devices, summary):
    """Constant-orientation workspaces of every case (R = I): volumes and projection measures
    into the summary and cow_volumes.csv. Returns {case: COW}."""
    h = cfg.h_mm * 1e-3
    cows = {}
    cows["proposed"] = ws.constant_orientation_workspace(_feas_prop, devices["proposed"], h=h)
    cows["proposed_rrr"] = ws.constant_orientation_workspace(
        _feas_prop_lim, devices["proposed"], cfg.theta_lim_deg * DEG, h=h
    )
    # F5 variant: motor angles within [0, pi] (reported separately, spec 9.1)
    summary["cow_volume_L_proposed_motor_0_pi"] = (
        ws.constant_orientation_workspace(_feas_prop_motor, devices["proposed"], h=h).volume * 1e3
    )
    for name in ("uci", "kaist"):
        cows[name] = ws.constant_orientation_workspace(_feas_rival, devices[name], math.inf, h=h)
        for lim in cfg.ball_limits_deg:
            cows[f"{name}_ball{lim:g}"] = ws.constant_orientation_workspace(
                _feas_rival, devices[name], lim * DEG, h=h
            )
    vol_rows = {
        "case": [],
        "volume_L": [],
        "area_cm2": [],
        "x_extent_mm": [],
        "y_extent_mm": [],
        "disc_diameter_mm": [],
    }
    for key, cow in cows.items():
        summary[f"cow_volume_L_{key}"] = cow.volume * 1e3
        pm = ws.projection_measures(cow)
        summary[f"cow_disc_diameter_mm_{key}"] = pm["disc_diameter_m"] * 1e3
        vol_rows["case"].append(len(vol_rows["case"]))
        vol_rows["volume_L"].append(cow.volume * 1e3)
        vol_rows["area_cm2"].append(pm["area_m2"] * 1e4)
        vol_rows["x_extent_mm"].append(pm["x_extent_m"] * 1e3)
        vol_rows["y_extent_mm"].append(pm["y_extent_m"] * 1e3)
        vol_rows["disc_diameter_mm"].append(pm["disc_diameter_m"] * 1e3)
    tag = f"rrr{cfg.theta_lim_deg:g}"
    summary[f"cow_volume_L_proposed_{tag}"] = summary.pop("cow_volume_L_proposed_rrr")
    summary[f"cow_disc_diameter_mm_proposed_{tag}"] = summary.pop(
        "cow_disc_diameter_mm_proposed_rrr"
    )
    write_csv(out / "cow_volumes.csv", vol_rows)
    return cows


def _plot_cows(plt, out, cfg, cows):
    """Figures cow_sections.png (x-y and x-z projections) and cow_slices_proposed.png."""
    show = [
        "proposed",
        "proposed_rrr",
        "uci",
        f"uci_ball{cfg.ball_limits_deg[0]:g}",
        "kaist",
        f"kaist_ball{cfg.ball_limits_deg[0]:g}",
    ]
    fig, axs = plt.subplots(2, len(show), figsize=(3.2 * len(show), 6.4))
    for j, key in enumerate(show):
        cow = cows[key]
        proj = cow.mask.any(axis=2)
        ext = [cow.xs[0] * 1e3, cow.xs[-1] * 1e3, cow.ys[0] * 1e3, cow.ys[-1] * 1e3]
        axs[0, j].imshow(proj.T, origin="lower", extent=ext, cmap="Blues")
        axs[0, j].set_title(f"{key}\nx-y projection, {cow.volume * 1e3:.2f} L", fontsize=8)
        xz = cow.mask.any(axis=1)
        axs[1, j].imshow(
            xz.T,
            origin="lower",
            cmap="Greens",
            extent=[cow.xs[0] * 1e3, cow.xs[-1] * 1e3, cow.zs[0] * 1e3, cow.zs[-1] * 1e3],
            aspect="auto",
        )
        axs[1, j].set_title("x-z projection", fontsize=8)
        axs[1, j].set_xlabel("x [mm]")
    figure(out / "cow_sections.png", fig)
    # slices of the proposed COW
    zs_show = [200.0, 240.0, 270.0, 300.0]
    fig, axs = plt.subplots(1, len(zs_show), figsize=(3.2 * len(zs_show), 3.2))
    cow = cows["proposed"]
    for ax, z in zip(axs, zs_show):
        ax.imshow(
            cow.slice_at(z * 1e-3).T,
            origin="lower",
            cmap="Blues",
            extent=[cow.xs[0] * 1e3, cow.xs[-1] * 1e3, cow.ys[0] * 1e3, cow.ys[-1] * 1e3],
        )
        ax.set_title(f"proposed, z = {z:.0f} mm", fontsize=8)
    figure(out / "cow_slices_proposed.png", fig)


def _comparison_ows(cfg, devices, summary):
    """Orientation workspaces at ow_position_mm: tilt capability and reach into the summary.
    Returns {case: orientation workspace}."""
    p_ow = np.array(cfg.ow_position_mm) * 1e-3
    steps = dict(
        phi_step=cfg.phi_step_deg * DEG,
        theta_step=cfg.theta_step_deg * DEG,
        sigma_step=cfg.sigma_step_deg * DEG,
    )
    ows = {
        "proposed": ws.orientation_workspace(
            _feas_prop_lim, p_ow, devices["proposed"], cfg.theta_lim_deg * DEG, **steps
        )
    }
    for name in ("uci", "kaist"):
        for lim in cfg.ball_limits_deg:
            ows[f"{name}_ball{lim:g}"] = ws.orientation_workspace(
                _feas_rival, p_ow, devices[name], lim * DEG, **steps
            )
    for key, ow in ows.items():
        lo, hi = ow.capability()
        lo0, hi0 = ow.capability(sigma_zero=True)
        summary[f"tilt_capability_deg_{key}"] = lo / DEG
        summary[f"tilt_reach_max_deg_{key}"] = hi / DEG
        summary[f"tilt_capability_sigma0_deg_{key}"] = lo0 / DEG
    lim0 = f"ball{cfg.ball_limits_deg[0]:g}"
    for name in ("uci", "kaist"):
        summary[f"tilt_capability_deg_{name}"] = summary[f"tilt_capability_deg_{name}_{lim0}"]
    return ows


def _plot_ows(plt, out, cfg, ows, summary):
    """Figures orientation_workspace.png (projected, polar) and the proposed device's 3-D one."""
    fig, axs = plt.subplots(
        1, len(ows), subplot_kw={"projection": "polar"}, figsize=(3.6 * len(ows), 3.8)
    )
    for ax, (key, ow) in zip(np.atleast_1d(axs), ows.items()):
        Ph, Th = np.meshgrid(ow.phis, ow.thetas, indexing="ij")
        pr = ow.projected
        ax.scatter(Ph[pr], np.degrees(Th[pr]), s=2, c="tab:blue")
        ax.plot(np.r_[ow.phis, ow.phis[:1]], np.degrees(np.r_[ow.reach(), ow.reach()[:1]]), "r-")
        ax.set_rmax(np.degrees(ow.thetas[-1]))
        ax.set_title(
            f"{key}\ncapability {summary['tilt_capability_deg_' + key]:.0f} deg", fontsize=8
        )
    fig.suptitle(
        f"Projected orientation workspace at {tuple(cfg.ow_position_mm)} mm "
        "(radius: tilt theta [deg], angle: azimuth phi)",
        y=1.12,
    )
    figure(out / "orientation_workspace.png", fig)
    # 3-D orientation workspace of the proposed device (cylindrical: radius theta, angle phi,
    # height sigma)
    ow = ows["proposed"]
    Ph, Th, Si = np.meshgrid(ow.phis, ow.thetas, ow.sigmas, indexing="ij")
    m = ow.mask
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    th_deg = np.degrees(Th[m])
    sel = slice(None, None, max(1, int(m.sum() // 20000)))
    ax.scatter(
        (th_deg * np.cos(Ph[m]))[sel],
        (th_deg * np.sin(Ph[m]))[sel],
        np.degrees(Si[m])[sel],
        s=0.5,
        alpha=0.3,
    )
    ax.set_xlabel("theta cos(phi) [deg]")
    ax.set_ylabel("theta sin(phi) [deg]")
    ax.set_zlabel("sigma [deg]")
    ax.set_title("proposed: orientation workspace (tilt-and-torsion)", fontsize=9)
    figure(out / "orientation_workspace_3d_proposed.png", fig)


def _mm(x):
    return f"{float(x) * 1e3:g}"


def _comparison_notes(out, cfg, s, rows, case_names, devices):
    lim0 = f"ball{cfg.ball_limits_deg[0]:g}"
    rrr = f"rrr{cfg.theta_lim_deg:g}"
    p, u, k = devices["proposed"], devices["uci"], devices["kaist"]
    lines = [
        f"Three devices with base radius R0 = {_mm(p.R0)} / {_mm(u.R0)} / {_mm(k.R0)} mm and "
        f"handle radius R1 = {_mm(p.R1)} / {_mm(u.R1)} / {_mm(k.R1)} mm (spec 11.1): proposed "
        f"(L1 = {_mm(p.L1)}, L2 = {_mm(p.L2)}, L3 = {_mm(p.L3)} mm), UCI (L1 = {_mm(u.L1)}, "
        f"L2 = {_mm(u.L2)} mm), KAIST (L1 = {_mm(k.L1)}, L2 = {_mm(k.L2)}, B = {_mm(k.B)} mm); "
        "rival legs modelled as in spec 11.2 (tangential base hinge, ball joint at the tip).",
        f"Axis curves: O_z in {min(cfg.oz_mm):g}..{max(cfg.oz_mm):g} mm, indices averaged over a "
        f"{cfg.cube_mm:g} mm cube ({cfg.cube_n}^3 samples, R = I); sensitivities at the cube "
        "centre. Ratios are the proposed device over the better rival at each height.",
        "",
        "| quantity | value |",
        "|---|---|",
        f"| GPI_force,max ratio (min..max over O_z) | {s['gpi_force_max_ratio_min']:.3f} .. "
        f"{s['gpi_force_max_ratio_max']:.3f} |",
        f"| GPI_torque,max ratio (min..max) | {s['gpi_torque_max_ratio_min']:.3f} .. "
        f"{s['gpi_torque_max_ratio_max']:.3f} |",
        f"| S_z ratio, max over O_z | {s['sensitivity_z_ratio_max']:.3f} |",
        f"| S_gamma ratio, max over O_z | {s['sensitivity_gamma_ratio_max']:.3f} |",
        f"| COW volume proposed / + RRR {cfg.theta_lim_deg:g} deg [L] | "
        f"{s['cow_volume_L_proposed']:.2f} / {s['cow_volume_L_proposed_' + rrr]:.2f} |",
        f"| COW volume UCI: free / {lim0} [L] | {s['cow_volume_L_uci']:.2f} / "
        f"{s['cow_volume_L_uci_' + lim0]:.2f} |",
        f"| COW volume KAIST: free / {lim0} [L] | {s['cow_volume_L_kaist']:.2f} / "
        f"{s['cow_volume_L_kaist_' + lim0]:.2f} |",
        f"| tilt capability at {tuple(cfg.ow_position_mm)} mm: proposed / UCI / KAIST ({lim0}) "
        f"[deg] | {s['tilt_capability_deg_proposed']:.0f} / {s['tilt_capability_deg_uci']:.0f} / "
        f"{s['tilt_capability_deg_kaist']:.0f} |",
        "",
        "The source reports the comparison only as curves (GPI and sensitivity against height); "
        "the spec quotes no numbers from them, so no published value is tabulated beside ours. "
        "The rival models are the spec's assumptions (section 11.2), not the rivals' drawings: "
        "their workspaces in particular depend on the hinge and ball-range readings, reported "
        "for both ball readings. The proposed device's larger GPI follows from its shorter "
        "links (J scales with 1/length); the rivals' much larger unlimited COW comes from their "
        f"{_mm(u.L1)} mm links and is cut by the ball-joint range.",
    ]
    (out / "notes.md").write_text("\n".join(lines) + "\n")


# ----------------------------------------------------------------------------- design study (10)


@dataclasses.dataclass(frozen=True)
class DesignStudyConfig:
    n_values: int = 11  # values per ratio sweep in [q_lo, q_hi]
    q_lo: float = 0.5
    q_hi: float = 1.5
    sl1_mm: tuple[float, ...] = tuple(20.0 * k for k in range(11))
    h_mm: float = 10.0  # COW spacing of the sweeps
    h_final_mm: float = 5.0  # COW spacing of the selected design
    cube_mm: float = 30.0
    cube_n: int = 7
    p_d_mm: float = 10.0
    t_mm: float = 5.0
    theta_lim_deg: float = 20.0
    ow_position_mm: tuple[float, float, float] = (0.0, 0.0, 230.0)
    phi_step_deg: float = 10.0
    theta_step_deg: float = 1.0
    sigma_step_deg: float = 4.0
    sweeps: tuple[str, ...] = ("S1", "S2", "S3", "S4-A", "S4-B")
    rrr_study_deg: tuple[float, ...] = (10.0, 20.0, 30.0)  # spec 9.2 RRR-limit study

    def validate(self):
        if self.n_values < 2:
            raise ValueError("config key 'n_values' must be >= 2")
        if not 0 < self.q_lo < self.q_hi:
            raise ValueError("config keys 'q_lo' < 'q_hi' must be positive")
        for s in self.sweeps:
            if s not in ("S1", "S2", "S3", "S4-A", "S4-B"):
                raise ValueError(f"config key 'sweeps': unknown sweep {s!r}")
        for k in ("h_mm", "h_final_mm", "cube_mm", "p_d_mm", "t_mm"):
            if not getattr(self, k) > 0:
                raise ValueError(f"config key {k!r} must be positive")


SWEEP_PARAM = {"S1": "L1/L2", "S2": "(L1+L2)/L3", "S3": "R0/R1", "S4-A": "SL1_mm", "S4-B": "SL1_mm"}


def _sweep_designs(cfg):
    """(sweep, q, design, theta_lim or None) for every design of spec 10."""
    base = ph.Design.paper()
    L12 = base.L1 + base.L2
    qs = np.linspace(cfg.q_lo, cfg.q_hi, cfg.n_values)
    out = []
    for sw in cfg.sweeps:
        if sw == "S1":  # L1 / L2 = q at fixed L1 + L2
            out += [(sw, q, base.replace(L1=L12 * q / (1 + q), L2=L12 / (1 + q)), None) for q in qs]
        elif sw == "S2":  # (L1 + L2) / L3 = q
            out += [(sw, q, base.replace(L3=L12 / q), None) for q in qs]
        elif sw == "S3":  # R0 / R1 = q
            out += [(sw, q, base.replace(R0=base.R1 * q), None) for q in qs]
        elif sw == "S4-A":
            out += [(sw, sl, base.replace(SL1=sl * 1e-3), None) for sl in cfg.sl1_mm]
        else:
            for sl in cfg.sl1_mm:
                lim = float(ph.rrr_limit_angle(cfg.p_d_mm * 1e-3, cfg.t_mm * 1e-3, sl * 1e-3))
                d = base.replace(R0=base.R0 + sl * 1e-3, SL1=sl * 1e-3)  # R_Q = base R0
                out.append((sw, sl, d, lim))
    return out


def _trend(q, v, tol_rel: float = 0.02):
    """Classify a sweep: constant (range < 5 % of |v|max), increasing / decreasing (dips below
    tol_rel of the range ignored), else the interior maximum / minimum, else non-monotone."""
    v = np.asarray(v, float)
    ok = np.isfinite(v)
    if ok.sum() < 2:
        return "undefined"
    q, v = np.asarray(q)[ok], v[ok]
    rng = v.max() - v.min()
    if rng <= 0.05 * max(abs(v).max(), 1e-300):
        return "constant"
    dv = np.diff(v)
    tol = tol_rel * rng
    if np.all(dv >= -tol):
        return "increasing"
    if np.all(dv <= tol):
        return "decreasing"
    i_max, i_min = int(np.argmax(v)), int(np.argmin(v))
    if 0 < i_max < len(v) - 1:
        return f"max at {q[i_max]:.3g}"
    if 0 < i_min < len(v) - 1:
        return f"min at {q[i_min]:.3g}"
    return "non-monotone"


INDEX_KEYS = [
    "cow_volume_L",
    "cow_area_cm2",
    "gpi_max",
    "gpi_min",
    "gci",
    "gpi_force_max",
    "gpi_force_min",
    "gpi_torque_max",
    "gpi_torque_min",
    "gci_pos",
    "gci_ori",
    "S_trans_mean",
    "S_rot_mean",
    "S_trans_median",
    "S_rot_median",
]


@study("pantograph_design_study", DesignStudyConfig)
def run_design_study(cfg: DesignStudyConfig, out: Path) -> dict:
    jax.config.update("jax_enable_x64", True)
    plt = _plt()
    table = []
    for sw, q, d, lim in progress(_sweep_designs(cfg), desc="designs"):
        table.append(_design_row(cfg, sw, q, d, lim))
    # CSV (sweep index as a number) and markdown
    sweep_ids = {s: k for k, s in enumerate(SWEEP_PARAM)}
    cols = {k: [sweep_ids[r[k]] if k == "sweep" else r[k] for r in table] for k in table[0]}
    write_csv(out / "design_study.csv", cols)
    summary: dict = {}
    trend_lines = _sweep_trends(plt, out, cfg, table, summary)
    L_sel = _selected_design(cfg, table, summary)
    _design_notes(out, cfg, table, trend_lines, L_sel, summary)
    return summary


def _design_row(cfg, sw, q, d, lim):
    """One design of the sweeps: its COW (R = I) and the COW- and cube-averaged indices."""
    h = cfg.h_mm * 1e-3
    if lim is None:
        cow = ws.constant_orientation_workspace(_feas_prop, d, h=h)
    else:
        cow = ws.constant_orientation_workspace(_feas_prop_lim, d, lim, h=h)
    row = {
        "sweep": sw,
        "q": float(q),
        "L1_mm": float(d.L1) * 1e3,
        "L2_mm": float(d.L2) * 1e3,
        "L3_mm": float(d.L3) * 1e3,
        "R0_mm": float(d.R0) * 1e3,
        "R1_mm": float(d.R1) * 1e3,
        "SL1_mm": float(d.SL1) * 1e3,
        "theta_lim_deg": math.nan if lim is None else lim / DEG,
        "cow_volume_L": cow.volume * 1e3,
        "cow_area_cm2": ws.projection_measures(cow)["area_m2"] * 1e4,
    }
    pts = cow.points
    lim_arg = math.pi if lim is None else lim  # cos(pi) = -1: F6 never binds
    if len(pts):
        loc = ws.evaluate(_local_prop, pts, np.eye(3), d, lim_arg)
        row.update(_summ_local(loc))
    else:
        row.update(_summ_local({"max": np.zeros(0)}, np.zeros(0, bool)))
    # secondary: the cube at the reference pose
    p_ref, _, _ = ph.reference_pose(d)
    cube = _cube(np.asarray(p_ref), 0.5 * cfg.cube_mm * 1e-3, cfg.cube_n)
    locc = ws.evaluate(_local_prop, cube, np.eye(3), d, lim_arg)
    sc = _summ_local(locc, locc["feasible"])
    for k in ("gpi_force_max", "gpi_torque_max", "gci_pos", "gci_ori", "S_trans_mean"):
        row["cube_" + k] = sc[k]
    return row


SWEEP_TAG = {
    "S1": "L1_over_L2",
    "S2": "L12_over_L3",
    "S3": "R0_over_R1",
    "S4-A": "SL1_mm_A",
    "S4-B": "SL1_mm_B",
}


def _sweep_trends(plt, out, cfg, table, summary):
    """Per sweep: the trend of every index (markdown rows, returned), the argmax of the COW
    volume and of the GCI (summary) and the figure design_study.png."""
    trend_lines = [
        "| sweep | parameter | " + " | ".join(INDEX_KEYS) + " |",
        "|---|---|" + "---|" * len(INDEX_KEYS),
    ]
    fig, axs = plt.subplots(len(cfg.sweeps), 5, figsize=(18, 3.2 * len(cfg.sweeps)), squeeze=False)
    for r_i, sw in enumerate(cfg.sweeps):
        rs = [r for r in table if r["sweep"] == sw]
        q = np.array([r["q"] for r in rs])
        trends = [_trend(q, [r[k] for r in rs]) for k in INDEX_KEYS]
        trend_lines.append(f"| {sw} | {SWEEP_PARAM[sw]} | " + " | ".join(trends) + " |")
        vol = np.array([r["cow_volume_L"] for r in rs])
        tag = SWEEP_TAG[sw]
        summary[f"cow_argmax_{tag}"] = (
            float(q[int(np.nanargmax(vol))]) if np.any(vol > 0) else math.nan
        )
        gci = np.array([r["gci"] for r in rs])
        if np.any(np.isfinite(gci)):
            summary[f"gci_argmax_{tag}"] = float(q[int(np.nanargmax(gci))])
        panels = [
            ("cow_volume_L", "COW volume [L]"),
            ("gpi_force_max", "GPI force max"),
            ("gpi_torque_max", "GPI torque max"),
            ("gci_pos", "GCI pos / ori"),
            ("S_trans_median", "S_trans median [mm/rad]"),
        ]
        for c_i, (k, lab) in enumerate(panels):
            ax = axs[r_i, c_i]
            v = np.array([r[k] for r in rs]) * (1e3 if k.startswith("S_trans") else 1.0)
            ax.plot(q, v, "o-")
            if k == "gci_pos":
                ax.plot(q, [r["gci_ori"] for r in rs], "s--")
            if k == "gpi_force_max":
                ax.plot(q, [r["gpi_force_min"] for r in rs], "s--")
            if k == "gpi_torque_max":
                ax.plot(q, [r["gpi_torque_min"] for r in rs], "s--")
            ax.set_title(f"{sw}: {lab}", fontsize=9)
            ax.set_xlabel(SWEEP_PARAM[sw])
            ax.grid(alpha=0.3)
    figure(out / "design_study.png", fig)
    return trend_lines


def _selected_design(cfg, table, summary):
    """The selected design (baseline geometry, bracket offset L from (P28) for theta_lim): its
    workspaces at h_final, the RRR-limit study of spec 9.2 and the grid-convergence check.
    Returns L in m."""
    L_sel = float(
        ph.rrr_offset_for_limit(cfg.theta_lim_deg * DEG, cfg.p_d_mm * 1e-3, cfg.t_mm * 1e-3)
    )
    d_sel = ph.Design.paper()
    hf = cfg.h_final_mm * 1e-3
    cow_free = ws.constant_orientation_workspace(_feas_prop, d_sel, h=hf)
    cow_lim = ws.constant_orientation_workspace(
        _feas_prop_lim, d_sel, cfg.theta_lim_deg * DEG, h=hf
    )
    ow = ws.orientation_workspace(
        _feas_prop_lim,
        np.array(cfg.ow_position_mm) * 1e-3,
        d_sel,
        cfg.theta_lim_deg * DEG,
        phi_step=cfg.phi_step_deg * DEG,
        theta_step=cfg.theta_step_deg * DEG,
        sigma_step=cfg.sigma_step_deg * DEG,
    )
    summary["selected_rrr_offset_mm"] = L_sel * 1e3
    for tag, cow in (("free", cow_free), ("rrr", cow_lim)):
        pm = ws.projection_measures(cow)
        summary[f"selected_cow_volume_L_{tag}"] = cow.volume * 1e3
        summary[f"selected_x_extent_mm_{tag}"] = pm["x_extent_m"] * 1e3
        summary[f"selected_y_extent_mm_{tag}"] = pm["y_extent_m"] * 1e3
        summary[f"selected_disc_diameter_mm_{tag}"] = pm["disc_diameter_m"] * 1e3
        summary[f"selected_area_cm2_{tag}"] = pm["area_m2"] * 1e4
    # RRR-limit study of spec 9.2: loss of volume and projected area against theta_lim
    pm_free = ws.projection_measures(cow_free)
    for lim_deg in cfg.rrr_study_deg:
        c = ws.constant_orientation_workspace(_feas_prop_lim, d_sel, lim_deg * DEG, h=hf)
        pm = ws.projection_measures(c)
        summary[f"rrr{lim_deg:g}_volume_loss_pct"] = 100.0 * (1.0 - c.volume / cow_free.volume)
        summary[f"rrr{lim_deg:g}_area_loss_pct"] = 100.0 * (
            1.0 - pm["area_m2"] / pm_free["area_m2"]
        )
    # grid convergence: the baseline's volume at the sweep spacing and at h_final
    base_rows = [r for r in table if r["q"] == 1.0 and r["sweep"] in ("S1", "S2", "S3")]
    if base_rows:
        summary["baseline_cow_volume_L_h_sweep"] = base_rows[0]["cow_volume_L"]
        summary["baseline_cow_volume_rel_change_h_final"] = (
            cow_free.volume * 1e3 / base_rows[0]["cow_volume_L"] - 1.0
        )
    summary["selected_tilt_capability_deg"] = ow.capability()[0] / DEG
    summary["selected_tilt_reach_max_deg"] = ow.capability()[1] / DEG
    summary["n_designs"] = len(table)
    summary["n_empty_cow"] = int(sum(r["cow_volume_L"] == 0 for r in table))
    return L_sel


def _design_notes(out, cfg, table, trend_lines, L_sel, summary):
    """notes.md of the design study: the numeric table, the trends and the selected design."""
    base = ph.Design.paper()
    show = [
        "cow_volume_L",
        "gpi_force_max",
        "gpi_torque_max",
        "gci_pos",
        "gci_ori",
        "S_trans_median",
        "S_rot_median",
    ]
    lines = [
        "One-at-a-time sweeps of spec 10 (held-fixed quantities as its [choice] table); "
        f"COW at R = I, h = {cfg.h_mm:g} mm, F1-F4 (+F6 with theta_lim from (P28), L = SL1, "
        f"p_d = {cfg.p_d_mm:g}, t = {cfg.t_mm:g} mm, for S4-B); indices are means over "
        "the COW samples (sensitivity medians in m/rad and rad/rad).",
        "",
        "| sweep | q | " + " | ".join(show) + " |",
        "|---|---|" + "---|" * len(show),
    ]
    for r in table:
        vals = " | ".join(f"{r[k]:.4g}" for k in show)
        lines.append(f"| {r['sweep']} | {r['q']:.3g} | {vals} |")
    lines += ["", "Trends (increasing / decreasing / constant within 5 % / interior extremum):", ""]
    lines += trend_lines
    lines += [
        "",
        f"Selected configuration: baseline geometry with the RRR bracket offset "
        f"L = {L_sel * 1e3:.2f} mm, which gives theta_lim = {cfg.theta_lim_deg:g} deg by "
        f"(P28); COW {summary['selected_cow_volume_L_free']:.2f} L without and "
        f"{summary['selected_cow_volume_L_rrr']:.2f} L with the limit (h = "
        f"{cfg.h_final_mm:g} mm); projection disc diameter "
        f"{summary['selected_disc_diameter_mm_free']:.0f} / "
        f"{summary['selected_disc_diameter_mm_rrr']:.0f} mm; tilt capability at "
        f"{tuple(cfg.ow_position_mm)} mm: {summary['selected_tilt_capability_deg']:.0f} deg.",
        "",
        "RRR-limit study (spec 9.2, selected design, h = h_final): loss of COW volume / "
        "projected area relative to no limit: "
        + ", ".join(
            f"{x:g} deg: {summary[f'rrr{x:g}_volume_loss_pct']:.1f} % / "
            f"{summary[f'rrr{x:g}_area_loss_pct']:.1f} %"
            for x in cfg.rrr_study_deg
        )
        + ".",
        "",
        "Designs with an empty COW (NaN indices): "
        + (
            ", ".join(f"{r['sweep']} q = {r['q']:g}" for r in table if r["cow_volume_L"] == 0)
            or "none"
        )
        + f". Under S4-A with R1 = R0 = {_mm(base.R0)} mm, the plane condition (P2) at R = I "
        f"needs n_i.p <= L3 - SL1 on every leg; for SL1 >= L3 = {_mm(base.L3)} mm that is "
        "impossible because sum_i n_i.p = 0.",
        "",
        "The source's Table 1 gives trends only qualitatively and the spec quotes none of "
        "its numbers, so no published values are tabulated beside ours. Under S4-B the "
        "kinematics is unchanged and only the RRR limit varies; SL1 = 0 there gives "
        "theta_lim = 180 deg by (P28) (no clearance), hence an empty COW and NaN indices.",
    ]
    (out / "notes.md").write_text("\n".join(lines) + "\n")


# ----------------------------------------------------------------------------- optimisation


@dataclasses.dataclass(frozen=True)
class OptimizeConfig:
    n_starts: int = 16  # random starts (plus the source's design)
    n_steps: int = 300
    learning_rate: float = 0.03
    n_region: int = 96  # region samples (positions x small rotations)
    region_half_mm: float = 20.0  # half-edge of the working cube around the reference pose
    region_tilt_deg: float = 10.0  # orientation range in the working region
    w_gpi_force: float = 0.25
    w_gpi_torque: float = 0.25
    w_gci_pos: float = 0.25
    w_gci_ori: float = 0.25
    penalty: float = 50.0  # weight of the smooth workspace penalty
    bounds_mm: tuple[float, float] = (40.0, 250.0)  # every length
    h_mm: float = 10.0  # COW spacing for the reported workspaces
    seed: int = 0

    def validate(self):
        for k in ("n_starts", "n_steps", "n_region"):
            if getattr(self, k) < 1:
                raise ValueError(f"config key {k!r} must be >= 1")
        if not 0 < self.bounds_mm[0] < self.bounds_mm[1]:
            raise ValueError("config key 'bounds_mm' must be (lo, hi) with 0 < lo < hi")
        if min(self.w_gpi_force, self.w_gpi_torque, self.w_gci_pos, self.w_gci_ori) < 0:
            raise ValueError("config keys 'w_*' must be non-negative")
        for k in ("learning_rate", "region_half_mm", "h_mm"):
            if not getattr(self, k) > 0:
                raise ValueError(f"config key {k!r} must be positive")


LENGTHS = ("L1", "L2", "L3", "R0", "R1")  # the design variables of pantograph_optimize
REGION_INDICES = ("gpi_force_min", "gpi_torque_min", "gci_pos", "gci_ori")


def _region(cfg):
    """Fixed region samples: offsets (n, 3) from the reference pose and rotations (n, 3, 3)."""
    rng = np.random.default_rng(cfg.seed)
    half = cfg.region_half_mm * 1e-3
    off = rng.uniform(-half, half, (cfg.n_region, 3))
    ang = rng.uniform(-cfg.region_tilt_deg, cfg.region_tilt_deg, (cfg.n_region, 3)) * DEG
    Rs = np.stack([np.asarray(ph.euler_xyz(*a)) for a in ang])
    return jnp.asarray(off), jnp.asarray(Rs)


def _design_from(z, lo, hi):
    """The design of the unconstrained variables z (5,): every length boxed to (lo, hi) m."""
    L = optimize.box(z, lo, hi)
    return ph.Design.paper().replace(**{n: L[k] for k, n in enumerate(LENGTHS)})


def _z_from(d, lo, hi):
    """Inverse of :func:`_design_from` for the lengths of design d."""
    return optimize.unbox(jnp.asarray([getattr(d, n) for n in LENGTHS], float), lo, hi)


def _region_terms(d, off, Rs):
    """Region means of the four indices and the mean smooth constraint violation."""
    p_ref, _, _ = ph.reference_pose(d)
    L1, L2 = d.L1, d.L2

    def one(o, R):
        p = p_ref + o
        sol = ph.ik_full(d, p, R)
        J = ph.jacobian(d, p, R)
        pay = indices.payload_split(J)
        iso = indices.isotropy_split(J)
        margins = jnp.concatenate(
            [
                (sol.s - 0.1) / 0.1,  # F1 with a working margin
                (sol.Lm - jnp.abs(L1 - L2) - 0.01) / 0.01,  # F2 reach, 10 mm margins
                (L1 + L2 - sol.Lm - 0.01) / 0.01,
                (sol.Lm**2 - (L1**2 - L2**2) - 0.01 * jnp.maximum(L1, L2)) / (0.01 * (L1 + L2)),
                (sol.cos_alpha - 0.1) / 0.1,  # F3
                (sol.Q[:, 2] - 0.01) / 0.01,  # F4
            ]
        )
        viol = jnp.sum(jax.nn.softplus(-4.0 * margins) ** 2) / 16.0
        return jnp.stack([pay["force_min"], pay["torque_min"], iso["pos"], iso["ori"]]), viol

    vals, viol = jax.vmap(one)(off, Rs)
    return jnp.mean(vals, axis=0), jnp.mean(viol)


def _region_feasible(d, off, Rs):
    """Fraction of the region poses (around d's reference pose) where d is exactly feasible."""
    p_ref, _, _ = ph.reference_pose(d)
    return jnp.mean(jax.vmap(lambda o, R: ph.feasible(d, p_ref + o, R))(off, Rs))


@study("pantograph_optimize", OptimizeConfig)
def run_optimize(cfg: OptimizeConfig, out: Path) -> dict:
    jax.config.update("jax_enable_x64", True)
    lo, hi = (b * 1e-3 for b in cfg.bounds_mm)
    off, Rs = _region(cfg)
    paper = ph.Design.paper()
    ref_vals, _ = jax.jit(_region_terms)(paper, off, Rs)
    objective, of_design = _objective(cfg, off, Rs, ref_vals)
    Z, history = _optimize_starts(cfg, objective, paper, lo, hi)
    f_all, viol_all = (np.asarray(x) for x in jax.jit(jax.vmap(objective))(Z))
    # exact feasibility of the region for every final design
    frac = np.asarray(
        jax.jit(jax.vmap(lambda z: _region_feasible(_design_from(z, lo, hi), off, Rs)))(Z)
    )
    ok = frac >= 1.0
    score = np.where(ok & np.isfinite(f_all), f_all, -np.inf)
    best = int(np.argmax(score))
    d_best = _design_from(Z[best], lo, hi)
    vals_best, _ = jax.jit(_region_terms)(d_best, off, Rs)
    # the source's design under the same objective (the normalisation makes it 1)
    f_paper, _ = jax.jit(of_design)(paper)
    summary: dict = {
        "objective_paper": float(f_paper),
        "objective_best": float(f_all[best]),
        "improvement_pct": 100.0 * (float(f_all[best]) / float(f_paper) - 1.0),
        "best_start": best,
        "n_feasible_optima": int(ok.sum()),
        "region_feasible_fraction_paper": float(jax.jit(_region_feasible)(paper, off, Rs)),
        "region_feasible_fraction_best": float(frac[best]),
        "penalty_best": float(viol_all[best]),
    }
    for name in LENGTHS:
        summary[f"best_{name}_mm"] = float(getattr(d_best, name)) * 1e3
    for k, n in enumerate(REGION_INDICES):
        summary[f"region_{n}_paper"] = float(ref_vals[k])
        summary[f"region_{n}_best"] = float(vals_best[k])
    summary.update(_optimum_workspaces(cfg, paper, d_best))
    write_csv(
        out / "optima.csv",
        {
            "start": np.arange(len(f_all)),
            "objective": f_all,
            "penalty": viol_all,
            "region_feasible_fraction": frac,
            **{
                f"{n}_mm": [float(getattr(_design_from(z, lo, hi), n)) * 1e3 for z in Z]
                for n in LENGTHS
            },
        },
    )
    write_csv(
        out / "loss_history.csv",
        {
            "step": np.arange(len(history)),
            **{f"start{k}": history[:, k] for k in range(history.shape[1])},
        },
    )
    _plot_loss_history(out, history, best)
    _optimize_notes(out, cfg, summary)
    return summary


def _objective(cfg, off, Rs, ref_vals):
    """(objective, of_design): objective(z) -> (f, violation) with f = sum_k w_k I_k / I_k(paper)
    / sum_k w_k over the region (1 for the source's design) and violation the mean smooth
    constraint violation; of_design(d) the same for a design d."""
    w = jnp.array([cfg.w_gpi_force, cfg.w_gpi_torque, cfg.w_gci_pos, cfg.w_gci_ori])
    lo, hi = (b * 1e-3 for b in cfg.bounds_mm)

    def of_design(d):
        vals, viol = _region_terms(d, off, Rs)
        return jnp.sum(w * vals / ref_vals) / jnp.sum(w), viol

    def objective(z):
        return of_design(_design_from(z, lo, hi))

    return objective, of_design


def _optimize_starts(cfg, objective, paper, lo, hi):
    """Adam from the source's design and cfg.n_starts random starts at once (optimize.multistart)
    on loss = -f + penalty x violation. Returns the final z (n, 5) and the loss history
    (n_steps, n)."""
    import optax

    def loss(z):
        f, viol = objective(z)
        return -f + cfg.penalty * viol

    rng = np.random.default_rng(cfg.seed + 1)
    z0 = jnp.concatenate(
        [_z_from(paper, lo, hi)[None], jnp.asarray(rng.normal(0.0, 1.0, (cfg.n_starts, 5)))]
    )
    run = jax.jit(
        lambda z0: optimize.multistart(
            loss,
            z0,
            optax.adam(cfg.learning_rate),
            cfg.n_steps,
            progress="optax",
            nonfinite="entry",
        )
    )
    res = run(z0)
    return res.params, np.asarray(res.history).T


def _optimum_workspaces(cfg, paper, d_best):
    """COW volume (R = I, spacing h_mm) and COW-averaged indices of the source's design and the
    optimum."""
    h = cfg.h_mm * 1e-3
    out = {}
    for tag, d in (("paper", paper), ("best", d_best)):
        dn = jax.tree_util.tree_map(np.asarray, d)
        cow = ws.constant_orientation_workspace(_feas_prop, dn, h=h)
        out[f"cow_volume_L_{tag}"] = cow.volume * 1e3
        if len(cow.points):
            loc = ws.evaluate(_local_prop, cow.points, np.eye(3), dn, math.pi)
            s = _summ_local(loc)
            for n in (
                "gpi_force_max",
                "gpi_force_min",
                "gpi_torque_max",
                "gpi_torque_min",
                "gci_pos",
                "gci_ori",
            ):
                out[f"cow_{n}_{tag}"] = s[n]
    return out


def _plot_loss_history(out, history, best):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(history, lw=0.8)
    ax.plot(history[:, best], "k-", lw=2, label=f"best (start {best})")
    ax.set_xlabel("optax step")
    ax.set_ylabel("loss = -objective + penalty")
    ax.legend()
    figure(out / "loss_history.png", fig)


def _optimize_notes(out, cfg, summary):
    th_ref = np.degrees(np.asarray(ph.reference_theta())[:2])
    lines = [
        "Beyond the source: adam on (L1, L2, L3, R0, R1), each bounded to "
        f"[{cfg.bounds_mm[0]:g}, {cfg.bounds_mm[1]:g}] mm by a sigmoid, for the objective "
        "sum_k w_k I_k / I_k(paper) with I = (GPI_force,min, GPI_torque,min, GCI_pos, GCI_ori) "
        f"averaged over {cfg.n_region} fixed random poses within +-{cfg.region_half_mm:g} mm and "
        f"+-{cfg.region_tilt_deg:g} deg of each design's reference pose (theta = "
        f"{th_ref[0]:g}/{th_ref[1]:g} deg). "
        "A smooth penalty (softplus of the F1-F4 margins) keeps that working region feasible; "
        f"{cfg.n_starts + 1} starts (the source's design first) run at once under vmap, "
        f"{cfg.n_steps} steps at learning rate {cfg.learning_rate:g}, penalty weight "
        f"{cfg.penalty:g}.",
        "",
        "| | paper | optimum |",
        "|---|---|---|",
        *[
            f"| region {n} | {summary[f'region_{n}_paper']:.4g} | {summary[f'region_{n}_best']:.4g} |"
            for n in REGION_INDICES
        ],
        f"| COW volume [L] | {summary['cow_volume_L_paper']:.3g} | {summary['cow_volume_L_best']:.3g} |",
        f"| objective | {summary['objective_paper']:.4f} | {summary['objective_best']:.4f} |",
        "",
        f"Optimum (start {summary['best_start']}): "
        + ", ".join(f"{n} = {summary[f'best_{n}_mm']:.1f}" for n in LENGTHS)
        + f" mm; improvement {summary['improvement_pct']:.1f} %. "
        "The GPI terms reward smaller devices (J scales with 1/length) and are held back only "
        "by the working-region constraint; a different region or weights give a different "
        "optimum, so this is a demonstration of the differentiable pipeline, not a redesign. "
        "The constraint protects only the working region: the full COW of the optimum "
        f"({summary['cow_volume_L_best']:.2f} L) can be much smaller than the source's "
        f"({summary['cow_volume_L_paper']:.2f} L); a COW-volume term would need a smooth "
        "volume surrogate, which is not attempted here.",
    ]
    (out / "notes.md").write_text("\n".join(lines) + "\n")
