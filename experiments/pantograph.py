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
from jaxkin.numerics import safe_sqrt, sym3_eigvals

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
    n_starts: int = 1024  # starts at the source's workspace (the source's design is start 0)
    outer: int = 5  # augmented-Lagrangian multiplier updates
    inner: int = 12  # adam steps per multiplier update
    learning_rate: float = 0.05  # adam, cosine-decayed within every inner loop
    mu0: float = 20.0  # initial penalty parameter
    n_region: int = 12  # region samples (positions x small rotations) of the objective
    region_half_mm: float = 20.0  # half-edge of the working cube around the reference pose
    region_tilt_deg: float = 10.0  # orientation range in the working region
    w_gpi_force: float = 0.25
    w_gpi_torque: float = 0.25
    w_gci_pos: float = 0.25
    w_gci_ori: float = 0.25
    bounds_mm: tuple[float, float] = (40.0, 250.0)  # every length
    # smooth surrogates: cylindrical grid on the 60 deg wedge (D3 symmetry) for the COW volume,
    # (phi, theta, sigma) grid at the reference pose for the tilt capability
    cow_dr_mm: float = 40.0
    cow_dz_mm: float = 40.0
    cow_r_max_mm: float = 300.0
    cow_z_mm: tuple[float, float] = (0.0, 480.0)
    cow_n_phi: int = 2
    tilt_n_phi: int = 4  # azimuths in [0, 60] deg
    tilt_n_theta: int = 3  # tilts in (0, theta_c] (theta_c: the source's exact capability)
    tilt_sigma_deg: tuple[float, ...] = (-20.0, 0.0, 20.0)
    margin_temperature: float = 0.01  # soft-min of the F1-F4 margins
    tau: float = 0.02  # sigmoid width of the smooth indicator (margin units)
    tol: float = 2e-3  # feasibility / convergence tolerance of the augmented Lagrangian
    gtol: float = 5e-2
    # Pareto front: the COW-volume bound as a fraction of the source's, n_pareto starts each
    pareto_levels: tuple[float, ...] = (0.5, 0.75, 1.25, 1.5)
    n_pareto: int = 16
    n_report: int = 8  # distinct optima re-evaluated exactly
    chunk: int = 256  # starts per compiled call (all chunks run the same vmapped program)
    h_mm: float = 10.0  # fine COW grid of the exact re-evaluation
    tilt_phi_step_deg: float = 10.0  # exact orientation workspace (spec 9.3)
    tilt_theta_step_deg: float = 1.0
    tilt_sigma_step_deg: float = 4.0
    de_popsize: int = 15  # differential_evolution population (per variable)
    de_time_factor: float = 1.0  # DE wall-time budget / the gradient method's wall time
    de_maxiter: int = 100000  # DE generations cap (the wall-time budget normally stops it)
    seed: int = 0

    def validate(self):
        for k in (
            "n_starts",
            "outer",
            "inner",
            "n_region",
            "cow_n_phi",
            "tilt_n_phi",
            "tilt_n_theta",
            "n_report",
            "de_popsize",
            "de_maxiter",
            "chunk",
        ):
            if getattr(self, k) < 1:
                raise ValueError(f"config key {k!r} must be >= 1")
        if self.n_pareto < 0:
            raise ValueError("config key 'n_pareto' must be >= 0")
        if not 0 < self.bounds_mm[0] < self.bounds_mm[1]:
            raise ValueError("config key 'bounds_mm' must be (lo, hi) with 0 < lo < hi")
        if not self.cow_z_mm[0] < self.cow_z_mm[1]:
            raise ValueError("config key 'cow_z_mm' must be (lo, hi) with lo < hi")
        for k in ("w_gpi_force", "w_gpi_torque", "w_gci_pos", "w_gci_ori"):
            if getattr(self, k) < 0:
                raise ValueError(f"config key {k!r} must be non-negative, got {getattr(self, k)}")
        if any(not lv > 0 for lv in self.pareto_levels):
            raise ValueError("config key 'pareto_levels' must be positive fractions")
        for k in (
            "learning_rate",
            "mu0",
            "region_half_mm",
            "h_mm",
            "cow_dr_mm",
            "cow_dz_mm",
            "cow_r_max_mm",
            "margin_temperature",
            "tau",
            "tol",
            "gtol",
            "tilt_phi_step_deg",
            "tilt_theta_step_deg",
            "tilt_sigma_step_deg",
            "de_time_factor",
        ):
            if not getattr(self, k) > 0:
                raise ValueError(f"config key {k!r} must be positive")
        if not self.tilt_sigma_deg:
            raise ValueError("config key 'tilt_sigma_deg' must list at least one torsion")


LENGTHS = ("L1", "L2", "L3", "R0", "R1")  # the design variables of pantograph_optimize
REGION_INDICES = ("gpi_force_min", "gpi_torque_min", "gci_pos", "gci_ori")
CONSTRAINTS = ("cow_volume", "tilt", "region")  # c <= 0 each, scaled by the source's value


def _region(cfg):
    """Fixed region samples: offsets (n, 3) from the reference pose and rotations (n, 3, 3)."""
    rng = np.random.default_rng(cfg.seed)
    half = cfg.region_half_mm * 1e-3
    off = rng.uniform(-half, half, (cfg.n_region, 3))
    ang = rng.uniform(-cfg.region_tilt_deg, cfg.region_tilt_deg, (cfg.n_region, 3)) * DEG
    Rs = np.stack([np.asarray(ph.euler_xyz(*a)) for a in ang])
    return jnp.asarray(off), jnp.asarray(Rs)


def _cow_grid(cfg):
    """Surrogate COW grid: cell centres (n, 3) m on the wedge 0 <= phi <= 60 deg and their
    volumes (n,) m^3 times 6 (the COW at R = I has the device's D3 symmetry: three legs 120 deg
    apart and the mirror y -> -y, checked in the tests), so sum(weights) is the full cylinder."""
    dr, dz = cfg.cow_dr_mm * 1e-3, cfg.cow_dz_mm * 1e-3
    r = np.arange(dr / 2, cfg.cow_r_max_mm * 1e-3, dr)
    z = np.arange(cfg.cow_z_mm[0] * 1e-3 + dz / 2, cfg.cow_z_mm[1] * 1e-3, dz)
    dphi = (np.pi / 3) / cfg.cow_n_phi
    phi = dphi * (np.arange(cfg.cow_n_phi) + 0.5)
    Rr, Pp, Zz = np.meshgrid(r, phi, z, indexing="ij")
    pts = np.stack([Rr * np.cos(Pp), Rr * np.sin(Pp), Zz], axis=-1).reshape(-1, 3)
    w = 6.0 * (Rr * dr * dphi * dz).ravel()  # cylindrical volume element r dr dphi dz
    return jnp.asarray(pts), jnp.asarray(w)


def _tilt_grid(cfg, theta_c):
    """Surrogate tilt grid: rotations (n_phi, n_theta, n_sigma, 3, 3) R(phi, theta, sigma) of
    spec 9.3 with phi in [0, 60] deg (D3 symmetry of the projected orientation workspace on the
    base axis) and theta in (0, theta_c]."""
    phi = np.linspace(0.0, np.pi / 3, cfg.tilt_n_phi)
    th = theta_c * np.arange(1, cfg.tilt_n_theta + 1) / cfg.tilt_n_theta
    sg = np.asarray(cfg.tilt_sigma_deg, float) * DEG
    P, T, S = np.meshgrid(phi, th, sg, indexing="ij")
    Rs = jax.vmap(ws.tilt_torsion_matrix)(*(jnp.asarray(x.ravel()) for x in (P, T, S)))
    return Rs.reshape(P.shape + (3, 3))


# closed-form 3 x 3 eigenvalues (no LAPACK call in the long vmapped loop)
_sym3_eigvals = sym3_eigvals


def _gram_eigvals(Gv, Gw):
    """Ascending eigenvalues of the two 3 x 3 Gram matrices of a pose (closed form)."""
    return _sym3_eigvals(Gv), _sym3_eigvals(Gw)


def _design_of(L):
    """The source's design with the lengths L (5,) m = (L1, L2, L3, R0, R1)."""
    return ph.Design.paper().replace(**{n: L[k] for k, n in enumerate(LENGTHS)})


def _lengths_of(d):
    return jnp.asarray([getattr(d, n) for n in LENGTHS], float)


class _Problem:
    """The objective and the smooth constraints of pantograph_optimize as functions of the
    lengths L (5,) m; ``z`` variants box them into the bounds (optimize.box)."""

    def __init__(self, cfg, theta_c):
        self.cfg = cfg
        self.lo, self.hi = (b * 1e-3 for b in cfg.bounds_mm)
        self.off, self.Rs = _region(cfg)
        self.cow_pts, self.cow_w = _cow_grid(cfg)
        self.tilt_Rs = _tilt_grid(cfg, theta_c)
        self.w = jnp.array([cfg.w_gpi_force, cfg.w_gpi_torque, cfg.w_gci_pos, cfg.w_gci_ori])
        paper = _lengths_of(ph.Design.paper())
        vals, sur = jax.jit(self.terms)(paper)
        self.ref_vals = vals
        self.ref_sur = sur  # (V_s [m^3], T_s, R_s) of the source's design

    def _ind(self, m):
        return jax.nn.sigmoid(m / self.cfg.tau)

    def _margin(self, d, p, R):
        return ph.smooth_feasible(d, p, R, temperature=self.cfg.margin_temperature)

    def terms(self, L):
        """(region means of the 4 indices (4,), surrogates (V_s m^3, T_s, R_s) (3,))."""
        d = _design_of(L)
        p_ref, _, _ = ph.reference_pose(d)
        eye = jnp.eye(3, dtype=p_ref.dtype)

        def one(o, R):
            p = p_ref + o
            Jv, Jw = indices.split_jacobian(ph.jacobian(d, p, R))
            # singular values of J_v, J_w (6, 3) from the eigenvalues of the 3 x 3 Gram matrices
            # (the same values as indices.payload_split / isotropy_split, in closed form: no LAPACK
            # call inside the long vmapped loop, which deadlocked XLA's CPU runtime; see
            # tests/test_reliability/lapack_deadlock.py)
            sv, sw = (safe_sqrt(e) for e in _gram_eigvals(Jv.T @ Jv, Jw.T @ Jw))  # ascending
            vals = jnp.stack([sv[0], sw[0], sv[0] / sv[-1], sw[0] / sw[-1]])
            return vals, self._ind(self._margin(d, p, R))

        vals, ind = jax.vmap(one)(self.off, self.Rs)
        cow = jax.vmap(lambda p: self._ind(self._margin(d, p, eye)))(self.cow_pts)
        V = jnp.sum(self.cow_w * cow)
        # tilt: exists sigma (soft-max over the torsions) for every (phi, theta) of the grid
        Rt = self.tilt_Rs.reshape(-1, 3, 3)
        mt = jax.vmap(lambda R: self._margin(d, p_ref, R))(Rt).reshape(self.tilt_Rs.shape[:3])
        reach = optimize.soft_max(mt, self.cfg.margin_temperature, axis=2, normalization="sum")
        T = jnp.mean(self._ind(reach))
        return jnp.mean(vals, axis=0), jnp.stack([V, T, jnp.mean(ind)])

    def f_c(self, L, level=1.0):
        """(objective f (1 for the source; larger is better), constraints c (3,) <= 0)."""
        vals, sur = self.terms(L)
        f = jnp.sum(self.w * vals / self.ref_vals) / jnp.sum(self.w)
        ref = self.ref_sur * jnp.stack([level, 1.0, 1.0])
        return f, 1.0 - sur / ref

    def L_of(self, z):
        return optimize.box(z, self.lo, self.hi)

    def z_of(self, L):
        return optimize.unbox(L, self.lo, self.hi)


def _exact(cfg, region, L):
    """Exact (non-smooth) re-evaluation of the lengths L (5,) m: COW volume on the fine grid
    (h_mm, enlarged box), tilt capability at the reference pose (spec 9.3 steps), the exact
    feasible fraction of the objective's region, and the objective itself."""
    d = jax.tree_util.tree_map(np.asarray, _design_of(jnp.asarray(L)))
    cow = ws.constant_orientation_workspace(_feas_prop, d, h=cfg.h_mm * 1e-3)
    p_ref = np.asarray(ph.reference_pose(d)[0])
    ow = ws.orientation_workspace(
        _feas_prop,
        p_ref,
        d,
        phi_step=cfg.tilt_phi_step_deg * DEG,
        theta_step=cfg.tilt_theta_step_deg * DEG,
        sigma_step=cfg.tilt_sigma_step_deg * DEG,
    )
    tilt = ow.capability()[0]
    region = float(
        np.mean(
            ws.evaluate(_feas_prop, np.asarray(p_ref + region[0]), np.asarray(region[1]), d).astype(
                float
            )
        )
    )
    return {
        "cow_volume_L": cow.volume * 1e3,
        "tilt_capability_deg": float(np.degrees(tilt)) if np.isfinite(tilt) else math.nan,
        "region_feasible_fraction": region,
    }


def _exact_ok(ex, ex_paper, level=1.0):
    """The design meets the constraints exactly: COW volume >= level x the source's, tilt
    capability >= the source's, the whole objective region feasible."""
    return bool(
        ex["cow_volume_L"] >= level * ex_paper["cow_volume_L"]
        and ex["tilt_capability_deg"] >= ex_paper["tilt_capability_deg"]
        and ex["region_feasible_fraction"] >= 1.0
    )


def _distinct(Ls, order, n, tol_mm=1.0):
    """Up to n indices of ``order`` whose lengths differ from every earlier pick by > tol_mm."""
    picked = []
    for k in order:
        if all(np.max(np.abs(Ls[k] - Ls[j])) * 1e3 > tol_mm for j in picked):
            picked.append(int(k))
        if len(picked) >= n:
            break
    return picked


@study("pantograph_optimize", OptimizeConfig)
def run_optimize(cfg: OptimizeConfig, out: Path) -> dict:
    import time

    jax.config.update("jax_enable_x64", True)
    paper = ph.Design.paper()
    L_paper = np.asarray(_lengths_of(paper))
    # the source's exact workspace first: its tilt capability sets the tilt grid
    ex_paper = _exact(cfg, _region(cfg), L_paper)
    theta_c = ex_paper["tilt_capability_deg"] * DEG
    prob = _Problem(cfg, theta_c)
    f_paper, c_paper = (np.asarray(x) for x in jax.jit(prob.f_c)(jnp.asarray(L_paper)))

    t0 = time.perf_counter()
    res, levels = _al_starts(cfg, prob, L_paper)
    jax.block_until_ready(res.params)
    wall_grad = time.perf_counter() - t0
    Ls = np.asarray(jax.vmap(prob.L_of)(res.params))
    f_all = -np.asarray(res.objective)  # fun returned -f
    viol = np.asarray(res.max_violation)
    conv = np.asarray(res.converged)
    main = np.arange(cfg.n_starts + 1)  # the source's start + n_starts random starts
    feas = viol <= cfg.tol
    hist = np.asarray(res.history)
    # settled: feasible and the objective moved by <= 1e-3 (relative) over the last outer iteration
    settled = feas & (np.abs(hist[:, -1, 0] - hist[:, -2, 0]) <= 1e-3 * np.abs(hist[:, -1, 0]))
    # exact re-evaluation of the best distinct surrogate-feasible optima of the main level
    order = [k for k in main[np.argsort(-f_all[main])] if feas[k]]
    picks = _distinct(Ls, order, cfg.n_report)
    rows = []
    for k in picks:
        ex = _exact(cfg, (prob.off, prob.Rs), Ls[k])
        rows.append({"start": k, "objective": f_all[k], **ex, "exact_ok": _exact_ok(ex, ex_paper)})
    ok_rows = [r for r in rows if r["exact_ok"]]
    best_row = ok_rows[0] if ok_rows else (rows[0] if rows else None)

    summary: dict = {
        "n_starts": int(cfg.n_starts),
        "n_starts_total": int(len(f_all)),
        "objective_paper": float(f_paper),
        "cow_volume_L_paper": ex_paper["cow_volume_L"],
        "tilt_capability_deg_paper": ex_paper["tilt_capability_deg"],
        "region_feasible_fraction_paper": ex_paper["region_feasible_fraction"],
        "surrogate_cow_volume_L_paper": float(prob.ref_sur[0]) * 1e3,
        "surrogate_tilt_paper": float(prob.ref_sur[1]),
        "surrogate_region_paper": float(prob.ref_sur[2]),
        "converged_fraction": float(np.mean(conv[main])),
        "settled_fraction": float(np.mean(settled[main])),
        "feasible_fraction": float(np.mean(feas[main])),
        "n_exact_checked": len(rows),
        "n_exact_ok": len(ok_rows),
        "wall_s": wall_grad,
        "evaluations": int(len(f_all) * cfg.outer * (cfg.inner + 1)),
        "evaluations_main": int(len(main) * cfg.outer * (cfg.inner + 1)),
    }
    fm = f_all[main][feas[main]]
    summary.update(
        {
            "optima_objective_max": float(fm.max()) if fm.size else math.nan,
            "optima_objective_median": float(np.median(fm)) if fm.size else math.nan,
            "optima_objective_min": float(fm.min()) if fm.size else math.nan,
            "optima_within_1pct_of_best": int(np.sum(fm >= 0.99 * fm.max())) if fm.size else 0,
            "n_distinct_optima_1mm": len(_distinct(Ls, order, len(order))),
        }
    )
    if best_row is not None:
        k = best_row["start"]
        summary.update(
            {
                "best_start": k,
                "best_exact_ok": best_row["exact_ok"],
                "objective_best": float(best_row["objective"]),
                "improvement_pct": 100.0 * (float(best_row["objective"]) / float(f_paper) - 1.0),
                "cow_volume_L_best": best_row["cow_volume_L"],
                "tilt_capability_deg_best": best_row["tilt_capability_deg"],
                "region_feasible_fraction_best": best_row["region_feasible_fraction"],
                **{f"best_{n}_mm": float(Ls[k][i]) * 1e3 for i, n in enumerate(LENGTHS)},
            }
        )
        _, sur_b = jax.jit(prob.terms)(jnp.asarray(Ls[k]))
        summary["surrogate_cow_volume_L_best"] = float(sur_b[0]) * 1e3
        summary["surrogate_tilt_best"] = float(sur_b[1])
        vals_b, _ = jax.jit(prob.terms)(jnp.asarray(Ls[k]))
        for i, n in enumerate(REGION_INDICES):
            summary[f"region_{n}_paper"] = float(prob.ref_vals[i])
            summary[f"region_{n}_best"] = float(vals_b[i])
    # the Pareto front: best surrogate-feasible optimum at every volume bound, exactly checked
    pareto = _pareto(cfg, prob, Ls, f_all, feas, levels, ex_paper, rows, float(f_paper))
    summary["pareto_points"] = len(pareto)
    # the gradient-free practice with the same wall-time budget
    summary.update(_de_baseline(cfg, prob, ex_paper, wall_grad * cfg.de_time_factor))
    write_csv(
        out / "optima.csv",
        {
            "start": np.arange(len(f_all)),
            "level": levels,
            "objective": f_all,
            "max_violation": viol,
            "converged": conv.astype(float),
            **{f"{n}_mm": Ls[:, i] * 1e3 for i, n in enumerate(LENGTHS)},
        },
    )
    write_csv(
        out / "exact_checks.csv",
        {
            k: [float(r[k]) for r in rows]
            for k in (
                "start",
                "objective",
                "cow_volume_L",
                "tilt_capability_deg",
                "region_feasible_fraction",
                "exact_ok",
            )
        },
    )
    write_csv(
        out / "pareto.csv",
        {k: [p[k] for p in pareto] for k in pareto[0]} if pareto else {"level": []},
    )
    _plot_pareto(out, pareto, summary)
    _plot_al_history(out, np.asarray(res.history), cfg)
    _optimize_notes(out, cfg, summary, rows, pareto)
    return summary


def _al_starts(cfg, prob, L_paper):
    """The augmented Lagrangian (optimize.augmented_lagrangian, adam inner loops) from the
    source's design, cfg.n_starts random starts and n_pareto starts per Pareto level, all at once
    (vmap). Returns (ALResult, levels (n,))."""
    import optax

    rng = np.random.default_rng(cfg.seed + 1)
    n_par = cfg.n_pareto * len(cfg.pareto_levels)
    z0 = np.concatenate(
        [
            np.asarray(prob.z_of(jnp.asarray(L_paper)))[None],
            rng.normal(0.0, 1.0, (cfg.n_starts + n_par, 5)),
        ]
    )
    levels = np.concatenate(
        [np.ones(cfg.n_starts + 1), np.repeat(np.asarray(cfg.pareto_levels, float), cfg.n_pareto)]
    )
    opt = optax.adam(optax.cosine_decay_schedule(cfg.learning_rate, cfg.inner, alpha=0.05))

    def one(z, level):
        def fc(zz):  # minimise -f subject to c <= 0
            f, c = prob.f_c(prob.L_of(zz), level)
            return -f, c

        return optimize.augmented_lagrangian(
            fc,
            z,
            opt,
            outer=cfg.outer,
            inner=cfg.inner,
            mu0=cfg.mu0,
            tol=cfg.tol,
            gtol=cfg.gtol,
        )

    # one device, cfg.chunk starts per call (one compilation, the last chunk padded): the whole
    # batch in one call, or split over two host devices, hung in XLA's CPU runtime here
    # (threads asleep, no progress; cf. issue 17)
    run = jax.jit(jax.vmap(one))
    n, ch = len(z0), min(cfg.chunk, len(z0))
    pad = (-n) % ch
    zp = np.concatenate([z0, np.repeat(z0[:1], pad, 0)])
    lp = np.concatenate([levels, np.repeat(levels[:1], pad)])
    parts = [
        jax.tree_util.tree_map(
            np.asarray, run(jnp.asarray(zp[i : i + ch]), jnp.asarray(lp[i : i + ch]))
        )
        for i in progress(range(0, n + pad, ch), desc="AL chunks")
    ]
    res = jax.tree_util.tree_map(lambda *xs: np.concatenate(xs)[:n], *parts)
    return res, levels


def _pareto(cfg, prob, Ls, f_all, feas, levels, ex_paper, rows, f_paper):
    """One point per volume bound: the best surrogate-feasible optimum, re-evaluated exactly.
    The bound 1 reuses the main study's exact check."""
    pts = [
        {
            "level": 0.0,
            "objective": f_paper,
            "cow_volume_L": ex_paper["cow_volume_L"],
            "tilt_capability_deg": ex_paper["tilt_capability_deg"],
            "exact_ok": 1.0,
            "is_paper": 1.0,
        }
    ]
    by_level = {1.0: [r for r in rows if r["exact_ok"]][:1]}
    for lv in cfg.pareto_levels:
        idx = np.nonzero((levels == lv) & feas)[0]
        if not len(idx):
            continue
        # the best few candidates, the first that meets the exact tilt and region checks
        cand = []
        for k in idx[np.argsort(-f_all[idx])][:3]:
            ex = _exact(cfg, (prob.off, prob.Rs), Ls[k])
            ok = _exact_ok(ex, ex_paper, level=0.0)
            cand.append({"objective": f_all[k], **ex, "exact_ok": ok})
            if ok:
                break
        by_level[lv] = [c for c in cand if c["exact_ok"]][:1] or cand[-1:]
    for lv, cs in sorted(by_level.items()):
        for c in cs:
            pts.append(
                {
                    "level": lv,
                    "objective": float(c["objective"]),
                    "cow_volume_L": c["cow_volume_L"],
                    "tilt_capability_deg": c["tilt_capability_deg"],
                    "exact_ok": float(c["exact_ok"]),
                    "is_paper": 0.0,
                }
            )
    # non-dominated: no other exactly-feasible point has both a larger volume and objective
    for p in pts:
        p["dominated"] = float(
            any(
                q is not p
                and q["exact_ok"]
                and q["cow_volume_L"] >= p["cow_volume_L"]
                and q["objective"] >= p["objective"]
                and (q["cow_volume_L"], q["objective"]) != (p["cow_volume_L"], p["objective"])
                for q in pts
            )
        )
    return pts


def _de_baseline(cfg, prob, ex_paper, budget_s):
    """scipy.optimize.differential_evolution on the same objective and smooth constraints (the
    lengths directly, in the same bounds), the population evaluated in one jit-compiled batch,
    stopped when its wall time reaches ``budget_s``; its optimum re-evaluated exactly."""
    from experiments.baselines import budgeted_de

    batch = jax.jit(jax.vmap(prob.f_c))

    def fc(Xp):  # (npop, 5) -> (-f (npop,), c (npop, 3)): DE minimises, the objective is maximised
        f, c = batch(jnp.asarray(Xp))
        return -np.asarray(f), np.asarray(c)

    r = budgeted_de(
        fc,
        [(prob.lo, prob.hi)] * 5,
        budget_s,
        popsize=cfg.de_popsize,
        maxiter=cfg.de_maxiter,
        seed=cfg.seed,
        n_constraints=3,
    )
    wall = r.wall_s
    L = np.asarray(r.x)
    f, c = (np.asarray(x) for x in jax.jit(prob.f_c)(jnp.asarray(L)))
    ex = _exact(cfg, (prob.off, prob.Rs), L)
    out = {
        "baseline.method": "scipy.optimize.differential_evolution",
        "baseline.objective_best": float(f),
        "baseline.wall_s": wall,
        "baseline.budget_s": budget_s,
        "baseline.evaluations": r.evaluations,
        "baseline.nfev_scipy": r.nfev,
        "baseline.generations": r.generations,
        "baseline.surrogate_max_violation": float(max(np.max(c), 0.0)),
        "baseline.cow_volume_L": ex["cow_volume_L"],
        "baseline.tilt_capability_deg": ex["tilt_capability_deg"],
        "baseline.region_feasible_fraction": ex["region_feasible_fraction"],
        "baseline.exact_ok": _exact_ok(ex, ex_paper),
        **{f"baseline.{n}_mm": float(L[i]) * 1e3 for i, n in enumerate(LENGTHS)},
    }
    return out


def _plot_pareto(out, pareto, summary):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4))
    pts = [p for p in pareto if not p["is_paper"]]
    ok = [p for p in pts if p["exact_ok"]]
    bad = [p for p in pts if not p["exact_ok"]]
    ax.plot(
        [p["cow_volume_L"] for p in ok],
        [p["objective"] for p in ok],
        "o-",
        label="optima (exact checks pass)",
    )
    if bad:
        ax.plot(
            [p["cow_volume_L"] for p in bad],
            [p["objective"] for p in bad],
            "x",
            label="optima (exact check fails)",
        )
    ax.plot(
        [summary["cow_volume_L_paper"]],
        [summary["objective_paper"]],
        "k*",
        ms=12,
        label="source's design",
    )
    if "baseline.objective_best" in summary:
        ax.plot(
            [summary["baseline.cow_volume_L"]],
            [summary["baseline.objective_best"]],
            "s",
            mfc="none",
            label="differential evolution",
        )
    ax.set_xlabel("COW volume (exact, h grid) [L]")
    ax.set_ylabel("objective (source = 1)")
    ax.legend(fontsize=8)
    figure(out / "pareto.png", fig)


def _plot_al_history(out, hist, cfg):
    plt = _plt()
    fig, axs = plt.subplots(1, 2, figsize=(9, 3.5))
    k = np.arange(1, hist.shape[1] + 1)
    axs[0].plot(k, np.median(-hist[: cfg.n_starts + 1, :, 0], axis=0), "k-", label="median")
    axs[0].plot(k, np.max(-hist[: cfg.n_starts + 1, :, 0], axis=0), "b--", label="max")
    axs[0].set_xlabel("outer iteration")
    axs[0].set_ylabel("objective")
    axs[0].legend()
    axs[1].semilogy(k, np.median(hist[: cfg.n_starts + 1, :, 1], axis=0) + 1e-12, "k-")
    axs[1].set_xlabel("outer iteration")
    axs[1].set_ylabel("median max violation")
    figure(out / "al_history.png", fig)


def _optimize_notes(out, cfg, s, rows, pareto):
    def g(k, fmt=".4g"):
        v = s.get(k, math.nan)
        return format(v, fmt) if isinstance(v, float) else str(v)

    lines = [
        "Beyond the source: design optimisation of (L1, L2, L3, R0, R1), each boxed to "
        f"[{cfg.bounds_mm[0]:g}, {cfg.bounds_mm[1]:g}] mm by a sigmoid.",
        "",
        "Objective: f = sum_k w_k I_k / I_k(source) / sum_k w_k (the source's design = 1, "
        "larger is better) with I = (GPI_force,min, GPI_torque,min, GCI_pos, GCI_ori) averaged "
        f"over {cfg.n_region} fixed random poses within +-{cfg.region_half_mm:g} mm and "
        f"+-{cfg.region_tilt_deg:g} deg of each design's reference pose.",
        "",
        "Constraints (each c <= 0, scaled by the source's value), all smooth surrogates built "
        "from the signed F1-F4 margins of spec 9.1 (pantograph_haptic.feasibility_margins, "
        f"soft-min with temperature {cfg.margin_temperature:g}) through a sigmoid of width "
        f"{cfg.tau:g}: (1) the COW volume at R = I, sum of sigmoid-weighted cells of a fixed "
        f"cylindrical grid (dr = {cfg.cow_dr_mm:g} mm, dz = {cfg.cow_dz_mm:g} mm, "
        f"{cfg.cow_n_phi} azimuths on the 60 deg wedge, times 6 by the D3 symmetry), at least "
        "the source's surrogate volume; (2) the tilt capability at the reference pose: the "
        f"sigmoid-weighted fraction of {cfg.tilt_n_phi} azimuths x {cfg.tilt_n_theta} tilts in "
        "(0, theta_c] (theta_c = the source's exact tilt capability) where some torsion of "
        f"{list(cfg.tilt_sigma_deg)} deg is feasible (soft-max over the torsions), at least "
        "the source's; (3) the sigmoid-weighted feasible fraction of the objective's region, at "
        "least the source's.",
        "",
        f"Method: augmented Lagrangian (jaxkin.optimize.augmented_lagrangian, {cfg.outer} "
        f"multiplier updates x {cfg.inner} adam steps, lr {cfg.learning_rate:g} cosine-decayed "
        f"per inner loop, mu0 = {cfg.mu0:g}) from the source's design and {cfg.n_starts} random "
        f"starts, plus {cfg.n_pareto} starts at each Pareto volume bound "
        f"{list(cfg.pareto_levels)}, all at once under vmap ({s['n_starts_total']} starts, "
        f"{g('wall_s', '.1f')} s including compilation).",
        "",
        "Every reported optimum is re-evaluated exactly: the COW volume on the fine grid "
        f"(h = {cfg.h_mm:g} mm, spec 9.2 box, enlarged where touched), the tilt capability by "
        f"the orientation workspace of spec 9.3 (phi {cfg.tilt_phi_step_deg:g} deg, theta "
        f"{cfg.tilt_theta_step_deg:g} deg, sigma {cfg.tilt_sigma_step_deg:g} deg steps) at the "
        "reference pose, and the exact feasible fraction of the region (must be 1).",
        "",
        "| | source | gradient optimum | differential evolution |",
        "|---|---|---|---|",
        f"| objective | {g('objective_paper')} | {g('objective_best')} | {g('baseline.objective_best')} |",
        f"| COW volume [L], exact | {g('cow_volume_L_paper')} | {g('cow_volume_L_best')} | {g('baseline.cow_volume_L')} |",
        f"| COW volume [L], surrogate | {g('surrogate_cow_volume_L_paper')} | {g('surrogate_cow_volume_L_best')} | |",
        f"| tilt capability [deg], exact | {g('tilt_capability_deg_paper')} | {g('tilt_capability_deg_best')} | {g('baseline.tilt_capability_deg')} |",
        f"| region feasible fraction, exact | {g('region_feasible_fraction_paper')} | {g('region_feasible_fraction_best')} | {g('baseline.region_feasible_fraction')} |",
        f"| exact constraints hold | yes | {g('best_exact_ok')} | {g('baseline.exact_ok')} |",
        f"| wall time [s] | | {g('wall_s', '.1f')} | {g('baseline.wall_s', '.1f')} |",
        f"| design evaluations | | {g('evaluations_main')} main ({g('evaluations')} all, value+gradient) | {g('baseline.evaluations')} (value) |",
        *[
            f"| {n} [mm] | {v:g} | {g(f'best_{n}_mm', '.1f')} | {g(f'baseline.{n}_mm', '.1f')} |"
            for n, v in zip(LENGTHS, np.asarray(_lengths_of(ph.Design.paper())) * 1e3)
        ],
        "",
        f"Starts: converged fraction {g('converged_fraction', '.3f')} (feasible within tol = "
        f"{cfg.tol:g}, stationarity <= {cfg.gtol:g}, complementarity, objective settled); "
        f"settled fraction {g('settled_fraction', '.3f')} (feasible, objective change <= 1e-3 "
        "over the last outer iteration); surrogate-feasible "
        f"fraction {g('feasible_fraction', '.3f')}; feasible optima: objective min / median / "
        f"max {g('optima_objective_min')} / {g('optima_objective_median')} / "
        f"{g('optima_objective_max')}, {g('optima_within_1pct_of_best')} within 1 % of the "
        f"best, {g('n_distinct_optima_1mm')} distinct at 1 mm. Of the {len(rows)} best distinct "
        f"optima checked exactly, {g('n_exact_ok')} meet every constraint exactly; the reported "
        "optimum is the best of those.",
        "",
        "Pareto front (best optimum per COW-volume bound, exact volume): "
        + "; ".join(
            f"bound {p['level']:g}: f = {p['objective']:.4f}, V = {p['cow_volume_L']:.2f} L, "
            f"tilt {p['tilt_capability_deg']:.0f} deg{'' if p['exact_ok'] else ' (fails exact check)'}"
            f"{' (dominated)' if p['dominated'] else ''}"
            for p in pareto
            if not p["is_paper"]
        )
        + ". See pareto.png (the source's design marked).",
        "",
        "Findings (from the numbers above, not tuned): "
        + (
            "the gradient optimum meets every constraint exactly and changes the objective by "
            f"{g('improvement_pct', '+.1f')} % against the source"
            if s.get("best_exact_ok")
            else "no checked gradient optimum meets every exact constraint; the one reported fails"
        )
        + f"; differential evolution reached {g('baseline.objective_best')} on the surrogate "
        + (
            "and its optimum also passes the exact checks"
            if s.get("baseline.exact_ok")
            else "but its optimum fails the exact re-check (it sits on the surrogate's boundary, "
            "and the surrogate's volume error is a few per cent)"
        )
        + f" in the same wall time ({g('baseline.evaluations')} design evaluations against "
        f"{g('evaluations_main')} value-and-gradient evaluations). The smooth surrogates are "
        "coarse (their error against the exact values is the gap between the surrogate and "
        "exact rows of the table), so every optimum is screened exactly and the reported one is "
        "the best that passes; the AL's strict convergence test (stationarity) is met by few "
        "starts in the short schedule, the settled fraction is the more useful figure. Only "
        f"{cfg.n_pareto} starts per Pareto bound are run, so the front is coarse (dominated "
        "points are marked).",
    ]
    (out / "notes.md").write_text("\n".join(lines) + "\n")
