"""Study ``gait_c3d``: gait from a standard C3D file (Plug-in Gait markers, force plates), both legs.

The pipeline is :func:`jaxkin.mechanisms.gait_chain.clinical.gait_from_c3d` (conventional gait
model joint centres, segment frames, the smoothing spline, the plates assigned to the feet, the
15-joint chain's RNEA). Outputs for the main file (``c3d``): ``left_timeseries.csv`` and
``right_timeseries.csv`` (one row per C3D frame, numbered as in the file; empty cells where a
value is not defined), ``cycles.csv`` (each gait cycle normalised to 0..100 %), ``events.csv``
(ours beside the file's EVENT group), ``gait.png`` (a clinical-style figure), ``notes.md`` and
``summary.json``. With ``reference`` (a file with Plug-in Gait outputs of the same trial, e.g.
c3d.org sample 03 ``gait-pig.c3d``) it also writes ``comparison.csv``: Pearson r and RMS
difference per side, joint, quantity and plane. Each file of ``also_c3d`` is run end to end into
its own folder (``<stem>/``) with the same per-side outputs.

(Registered from its own module, beside ``experiments/gait.py``, so that the existing gait
studies and their results are untouched.)
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from experiments.runner import figure, study

GAIT_C3D_FILTERS = {"quintic_spline": 5, "cubic_spline": 3}
# Plug-in Gait stores moments in N mm per kg and powers in W per kg (the power's total in the
# Z component). Its moments carry the opposite sign of ours in every plane: its positive
# sagittal moment is extensor / plantarflexor (the stance-phase ankle moment in gait-pig.c3d is
# positive), ours follows the angles (flexor / dorsiflexor positive, spec 8.3)
PIG_MOMENT_SIGN = -1.0
PIG_NAMES = {"hip": "Hip", "knee": "Knee", "ankle": "Ankle"}
QUANTITIES = ("angle", "moment", "power")


@dataclasses.dataclass(frozen=True)
class GaitC3DConfig:
    """Config of ``gait_c3d``.

    c3d: the C3D file (absolute, relative to the working directory, or to jaxkin/data).
    reference: optional file with Plug-in Gait outputs of the same trial ("" = none).
    also_c3d: further files run end to end (each into its own folder).
    moment_units: file name -> the plates' moment unit ("Nm" / "Nmm") where the file's
        ANALOG:UNITS are wrong (sample 03 labels N mm channels "Nm"; see notes.md).
    subject: subject measures of the main file (keys of gait_chain.markers.SUBJECT_KEYS).
    subject_file: a TOML file with the same keys ("" = none; keys in ``subject`` win).
    hjc: "davis" or "harrington".
    filter: "quintic_spline" (Woltring) or "cubic_spline", on the joint coordinates.
    fc_hz: its cut-off (Hz, half-amplitude).
    moment_frame: "distal", "proximal" or "joint".
    threshold_N: plate load threshold (N): COP and contact only above it.
    """

    c3d: str = "gait_c3d_samples/c3dorg_sample03_gait-raw.c3d"
    reference: str = ""
    also_c3d: tuple[str, ...] = ()
    moment_units: dict = dataclasses.field(default_factory=dict)
    subject: dict = dataclasses.field(default_factory=dict)
    subject_file: str = ""
    hjc: str = "davis"
    filter: str = "quintic_spline"
    fc_hz: float = 6.0
    moment_frame: str = "distal"
    threshold_N: float = 20.0

    def validate(self):
        from jaxkin.mechanisms.gait_chain.clinical import MOMENT_FRAMES
        from jaxkin.mechanisms.gait_chain.markers import HJC_METHODS, check_subject_dict

        if self.filter not in GAIT_C3D_FILTERS:
            raise ValueError(
                f"config key 'filter' must be one of {list(GAIT_C3D_FILTERS)}, got {self.filter!r}"
            )
        if not self.fc_hz > 0:
            raise ValueError(f"config key 'fc_hz' must be > 0, got {self.fc_hz}")
        if self.hjc not in HJC_METHODS:
            raise ValueError(f"config key 'hjc' must be one of {HJC_METHODS}, got {self.hjc!r}")
        if self.moment_frame not in MOMENT_FRAMES:
            raise ValueError(
                f"config key 'moment_frame' must be one of {MOMENT_FRAMES}, got {self.moment_frame!r}"
            )
        if not self.threshold_N > 0:
            raise ValueError(f"config key 'threshold_N' must be > 0, got {self.threshold_N}")
        if not isinstance(self.subject, dict) or not isinstance(self.moment_units, dict):
            raise ValueError("config keys 'subject' and 'moment_units' must be tables")
        check_subject_dict(self.subject, where="config key 'subject'")


def resolve_path(p: str) -> Path:
    """A data file: as given if it exists, else below the package data folder."""
    from jaxkin.data_paths import external_dir

    q = Path(p)
    if q.is_absolute() or q.exists():
        if not q.exists():
            raise FileNotFoundError(f"{q} not found")
        return q
    return external_dir(*q.parts)


# ----------------------------------------------------------------------------- tables


def value_columns(res, side: str) -> dict:
    """Column name -> (T,) values of one side (N m/kg and W/kg), in the CSV's order."""
    from jaxkin.mechanisms.gait_chain.clinical import JOINTS, PLANES

    S = res.side(side)
    cols = {}
    for j, jn in enumerate(JOINTS):
        for p, pn in enumerate(PLANES):
            cols[f"{jn}_angle_deg_{pn}"] = S.angle_deg[:, j, p]
        for p, pn in enumerate(PLANES):
            cols[f"{jn}_moment_Nm_per_kg_{pn}"] = S.moment_Nm[:, j, p] / res.mass_kg
        cols[f"{jn}_power_W_per_kg"] = S.power_W[:, j] / res.mass_kg
    return cols


def _write_table(path: Path, columns: dict) -> None:
    """CSV with a header; NaN cells are left empty; integers as integers."""
    names = list(columns)
    arrs = [np.asarray(columns[n]) for n in names]
    lines = [",".join(names)]
    for i in range(len(arrs[0])):
        cells = []
        for a in arrs:
            v = a[i]
            if isinstance(v, str):
                cells.append(v)
            elif np.issubdtype(a.dtype, np.integer):
                cells.append(str(int(v)))
            elif not np.isfinite(v):
                cells.append("")
            else:
                cells.append(f"{float(v):.6g}")
        lines.append(",".join(cells))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")


def normalised_cycles(res, side: str, columns: dict | None = None, n: int = 101) -> list:
    """[(t0, t1, kinetics_complete, {column: (n,) values})] per gait cycle of one side."""
    from jaxkin.mechanisms.gait_chain.events import normalize_cycle

    cols = value_columns(res, side) if columns is None else columns
    out = []
    for t0, t1, ok in res.side(side).cycles:
        vals = {}
        for k, v in cols.items():
            vals[k] = np.asarray(normalize_cycle(res.time_s, np.asarray(v, float), t0, t1, n)[1])
        out.append((t0, t1, ok, vals))
    return out


def write_outputs(out: Path, res) -> dict:
    """The per-side CSVs, cycles.csv and events.csv of one file; returns the cycles per side."""
    cyc = {}
    for side in ("left", "right"):
        S = res.side(side)
        cols = {"frame": res.frame.astype(int), "time_s": res.time_s, "cycle_pct": S.cycle_pct}
        cols.update(value_columns(res, side))
        _write_table(out / f"{side}_timeseries.csv", cols)
        cyc[side] = normalised_cycles(res, side)
    rows = {"side": [], "cycle": [], "t_start_s": [], "t_end_s": [], "kinetics_complete": [],
            "pct": []}  # fmt: skip
    vals: dict = {}
    for side in ("left", "right"):
        for k, (t0, t1, ok, v) in enumerate(cyc[side]):
            n = len(next(iter(v.values())))
            rows["side"] += [side] * n
            rows["cycle"] += [k + 1] * n
            rows["t_start_s"] += [t0] * n
            rows["t_end_s"] += [t1] * n
            rows["kinetics_complete"] += [int(ok)] * n
            rows["pct"] += list(np.linspace(0, 100, n))
            for c, a in v.items():
                vals.setdefault(c, []).extend(a.tolist())
    table = {k: np.asarray(v, dtype=object if k == "side" else None) for k, v in rows.items()}
    table["side"] = np.asarray(rows["side"], dtype=str)
    table.update({k: np.asarray(v, float) for k, v in vals.items()})
    if rows["side"]:
        _write_table(out / "cycles.csv", table)
    ev = {"side": [], "kind": [], "time_s": [], "source": []}
    for side in ("left", "right"):
        for kind, tm, src in res.side(side).events:
            ev["side"].append(side)
            ev["kind"].append(kind)
            ev["time_s"].append(tm)
            ev["source"].append(src)
    for ctx, lab, tm in res.file_events:
        ev["side"].append(ctx.lower())
        ev["kind"].append({"Foot Strike": "FS", "Foot Off": "FO"}.get(lab, lab))
        ev["time_s"].append(tm)
        ev["source"].append("file")
    _write_table(
        out / "events.csv",
        {k: (np.asarray(v, float) if k == "time_s" else np.asarray(v, dtype=str))
         for k, v in ev.items()},
    )  # fmt: skip
    return cyc


# ----------------------------------------------------------------------------- reference


def read_pig(path: Path) -> dict:
    """Plug-in Gait outputs: (side, joint, quantity) -> (T, 3) in deg, N m/kg (signs as ours), W/kg."""
    from jaxkin.io import read_c3d

    d = read_c3d(path, length_points=False)
    mk = d.points.markers
    pre = {n.split(":", 1)[0] + ":" for n in mk if ":" in n}
    pre = pre.pop() if len(pre) == 1 else ""
    out = {}
    for side, P in (("left", "L"), ("right", "R")):
        for jn, J in PIG_NAMES.items():
            names = {
                "angle": f"{pre}{P}{J}Angles",
                "moment": f"{pre}{P}{J}Moment",
                "power": f"{pre}{P}{J}Power",
            }
            for q, nm in names.items():
                if nm not in mk:
                    continue
                v = np.asarray(mk[nm], float).copy()
                if q == "moment":
                    v = PIG_MOMENT_SIGN * v * 1e-3  # N mm/kg -> N m/kg
                out[(side, jn, q)] = v
    for side, P in (("left", "L"), ("right", "R")):
        nm = f"{pre}{P}AnkleForce"
        if nm in mk:
            out[(side, "ankle", "force")] = np.asarray(mk[nm], float)  # N/kg
    events = d.events()
    return {"series": out, "events": events}


def implied_reference_mass(res, ref: dict) -> float:
    """The body mass the reference normalised by: median |our GRF| / |its ankle force (N/kg)|
    over loaded stance (F_z > 300 N; the foot's weight and inertia make it ~1-2 % low)."""
    ratios = []
    for side in ("left", "right"):
        F = ref["series"].get((side, "ankle", "force"))
        if F is None:
            continue
        S = res.side(side)
        on = np.isfinite(S.cop[:, 0]) & (S.grf[:, 2] > 300.0) & np.all(np.isfinite(F), axis=1)
        if on.any():
            ratios += list(np.linalg.norm(S.grf[on], axis=1) / np.linalg.norm(F[on], axis=1))
    return float(np.median(ratios)) if ratios else float("nan")


def compare(res, ref: dict) -> list[dict]:
    """Rows of r and RMS difference (ours - reference) per side, joint, quantity, plane."""
    from jaxkin.mechanisms.gait_chain.clinical import JOINTS, PLANES

    rows = []
    for side in ("left", "right"):
        S = res.side(side)
        for j, jn in enumerate(JOINTS):
            for q in QUANTITIES:
                key = (side, jn, q)
                if key not in ref["series"]:
                    continue
                R = ref["series"][key]
                planes = PLANES if q != "power" else ("total",)
                for p, pn in enumerate(planes):
                    if q == "angle":
                        a, b = S.angle_deg[:, j, p], R[:, p]
                    elif q == "moment":
                        a, b = S.moment_Nm[:, j, p] / res.mass_kg, R[:, p]
                    else:
                        a, b = S.power_W[:, j] / res.mass_kg, R[:, 2]
                    ok = np.isfinite(a) & np.isfinite(b)
                    if q != "angle":
                        ok &= S.kinetics  # the reference is 0 where it has no kinetics
                    n = int(ok.sum())
                    if n < 3:
                        continue
                    d = a[ok] - b[ok]
                    r = float(np.corrcoef(a[ok], b[ok])[0, 1])
                    rows.append({
                        "side": side, "joint": jn, "quantity": q, "plane": pn, "n": n, "r": r,
                        "rms": float(np.sqrt(np.mean(d**2))), "mean_diff": float(d.mean()),
                        "rms_minus_offset": float(np.std(d)),
                        "ref_range": float(np.ptp(b[ok])),
                    })  # fmt: skip
    return rows


# ----------------------------------------------------------------------------- figure


def gait_figure(path: Path, res, cyc: dict, ref: dict | None, title: str) -> None:
    """Rows hip, knee, ankle; columns: angles (3 planes), moments (3 planes), power."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from jaxkin.mechanisms.gait_chain.clinical import JOINTS, PLANES
    from jaxkin.mechanisms.gait_chain.events import normalize_cycle

    fig, ax = plt.subplots(3, 7, figsize=(21, 8.5), sharex=True)
    colors = {"left": "tab:red", "right": "tab:green"}
    pct = np.linspace(0, 100, 101)
    for side in ("left", "right"):
        for k, (t0, t1, _ok, v) in enumerate(cyc[side]):
            for j, jn in enumerate(JOINTS):
                keys = [f"{jn}_angle_deg_{p}" for p in PLANES]
                keys += [f"{jn}_moment_Nm_per_kg_{p}" for p in PLANES] + [f"{jn}_power_W_per_kg"]
                for c, key in enumerate(keys):
                    ax[j, c].plot(pct, v[key], color=colors[side], lw=1.4,
                                  label=f"{side} (ours)" if (j, c, k) == (0, 0, 0) else None)  # fmt: skip
                if ref is None:
                    continue
                for c in range(7):
                    q = "angle" if c < 3 else ("moment" if c < 6 else "power")
                    R = ref["series"].get((side, jn, q))
                    if R is None:
                        continue
                    col = R[:, c % 3] if q != "power" else R[:, 2]
                    y = np.asarray(normalize_cycle(res.time_s, col, t0, t1)[1])
                    ax[j, c].plot(pct, y, color=colors[side], ls="--", lw=1.0,
                                  label=f"{side} (reference)" if (j, c, k) == (0, 0, 0) else None)  # fmt: skip
    for j, jn in enumerate(JOINTS):
        for c in range(7):
            if c < 3:
                ax[j, c].set_title(f"{jn} angle, {PLANES[c]} (deg)", fontsize=9)
            elif c < 6:
                ax[j, c].set_title(f"{jn} moment, {PLANES[c - 3]} (N m/kg)", fontsize=9)
            else:
                ax[j, c].set_title(f"{jn} power (W/kg)", fontsize=9)
            ax[j, c].axhline(0, color="0.7", lw=0.5)
            if j == 2:
                ax[j, c].set_xlabel("gait cycle (%)")
    ax[0, 0].legend(fontsize=7)
    fig.suptitle(title + "  (moments internal; + = flexor / adductor / internal rotator)")
    fig.tight_layout()
    figure(path, fig)


# ----------------------------------------------------------------------------- run


def _subject(cfg: GaitC3DConfig) -> dict:
    from jaxkin.mechanisms.gait_chain.markers import read_subject_toml

    d = read_subject_toml(resolve_path(cfg.subject_file)) if cfg.subject_file else {}
    d.update(cfg.subject)
    return d


def run_file(cfg: GaitC3DConfig, path: Path, subject: dict | None):
    from jaxkin.mechanisms.gait_chain.clinical import gait_from_c3d

    return gait_from_c3d(
        path,
        subject=subject,
        hjc=cfg.hjc,
        fc_hz=cfg.fc_hz,
        order=GAIT_C3D_FILTERS[cfg.filter],
        moment_frame=cfg.moment_frame,
        threshold=cfg.threshold_N,
        moment_unit=cfg.moment_units.get(path.name) or None,
    )


def _event_match(ours: list, theirs: list, side: str) -> list:
    """(kind, ours - file) in s for each file event of that side matched within 0.2 s."""
    out = []
    for ctx, lab, tm in theirs:
        if ctx.lower() != side:
            continue
        kind = {"Foot Strike": "FS", "Foot Off": "FO"}.get(lab)
        cand = [t for k, t, _ in ours if k == kind]
        if cand:
            d = min(cand, key=lambda t: abs(t - tm)) - tm
            if abs(d) < 0.2:
                out.append((kind, d))
    return out


def file_summary(res, prefix: str) -> dict:
    s = {
        f"{prefix}n_frames": int(res.frame.size),
        f"{prefix}window_first_frame": res.window[0],
        f"{prefix}window_last_frame": res.window[1],
        f"{prefix}mass_kg": res.mass_kg,
        f"{prefix}mass_estimated": res.mass_estimated,
        f"{prefix}height_m": res.subject.height_m,
        f"{prefix}n_gap_markers": len(res.gaps),
    }
    for p in res.plates:
        s[f"{prefix}plate{p['index'] + 1}_cop_inside_fraction"] = p["cop_inside"]
        s[f"{prefix}plate{p['index'] + 1}_n_contacts"] = len(p["contacts"])
    for side in ("left", "right"):
        S = res.side(side)
        s[f"{prefix}{side}_n_cycles"] = len(S.cycles)
        s[f"{prefix}{side}_n_cycles_with_kinetics"] = sum(c[2] for c in S.cycles)
        s[f"{prefix}{side}_n_events_plate"] = sum(e[2] == "plate" for e in S.events)
        s[f"{prefix}{side}_n_events_markers"] = sum(e[2] == "markers" for e in S.events)
        s[f"{prefix}{side}_peak_knee_flexion_deg"] = float(np.nanmax(S.angle_deg[:, 1, 0]))
        s[f"{prefix}{side}_peak_ankle_power_W_per_kg"] = float(
            np.nanmax(S.power_W[:, 2]) / res.mass_kg
        )
        # COP and foot consistency: mean horizontal distance from the COP to the ankle-toe midpoint
        ok = np.isfinite(S.cop[:, 0]) & np.isfinite(S.centres["AJC"][:, 0])
        if ok.any():
            d = np.linalg.norm(S.cop[ok, :2] - S.centres["AJC"][ok, :2], axis=1)
            s[f"{prefix}{side}_cop_to_ajc_median_m"] = float(np.median(d))
    return s


@study("gait_c3d", GaitC3DConfig)
def run_gait_c3d(cfg: GaitC3DConfig, out: Path) -> dict:
    """A C3D file end to end (both legs), against Plug-in Gait where a reference is given."""
    import jax

    jax.config.update("jax_enable_x64", True)
    main = resolve_path(cfg.c3d)
    res = run_file(cfg, main, _subject(cfg))
    cyc = write_outputs(out, res)
    summary = file_summary(res, "")
    summary["mass_single_support_kg"] = res.mass_candidates.get("single_support_kg")
    summary["mass_impulse_kg"] = res.mass_candidates.get("impulse_kg")
    ref = None
    rows = []
    file_events = list(res.file_events)
    if cfg.reference:
        ref = read_pig(resolve_path(cfg.reference))
        rows = compare(res, ref)
        if not file_events:
            file_events = ref["events"]
        _write_table(
            out / "comparison.csv",
            {k: np.asarray([r[k] for r in rows], dtype=str if k in ("side", "joint",
             "quantity", "plane") else float) for k in (rows[0] if rows else {})},
        )  # fmt: skip
        summary["reference_implied_mass_kg"] = implied_reference_mass(res, ref)
        for r in rows:
            key = f"cmp_{r['side']}_{r['joint']}_{r['quantity']}_{r['plane']}"
            summary[key + "_r"] = r["r"]
            summary[key + "_rms"] = r["rms"]
    ev_rows = []
    for side in ("left", "right"):
        m = _event_match(res.side(side).events, file_events, side)
        ev_rows += [(side, k, d) for k, d in m]
        for kind in ("FS", "FO"):
            dd = [abs(d) for k, d in m if k == kind]
            if dd:
                summary[f"{side}_{kind}_vs_file_max_abs_s"] = max(dd)
    summary["n_file_events"] = len(file_events)
    gait_figure(out / "gait.png", res, cyc, ref, main.name)
    extra = {}
    for p in cfg.also_c3d:
        path = resolve_path(p)
        r2 = run_file(cfg, path, None)
        sub = out / path.stem
        c2 = write_outputs(sub, r2)
        gait_figure(sub / "gait.png", r2, c2, None, path.name)
        s2 = file_summary(r2, f"{path.stem}_")
        summary.update(s2)
        extra[path.name] = (r2, s2)
    _notes(out, cfg, main, res, rows, ev_rows, file_events, extra, summary)
    (out / "subject.json").write_text(
        json.dumps({"subject": dataclasses.asdict(res.subject), "mass_kg": res.mass_kg,
                    "mass_estimated": res.mass_estimated}, indent=2, default=str) + "\n"
    )  # fmt: skip
    return summary


def _table_md(rows: list, quantities=QUANTITIES) -> list[str]:
    lines = [
        "| side | joint | quantity | plane | n | r | RMS | mean diff | RMS - offset | ref range |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    unit = {"angle": "deg", "moment": "N m/kg", "power": "W/kg"}
    for r in rows:
        if r["quantity"] not in quantities:
            continue
        lines.append(
            f"| {r['side']} | {r['joint']} | {r['quantity']} ({unit[r['quantity']]}) | {r['plane']} "
            f"| {r['n']} | {r['r']:.3f} | {r['rms']:.3g} | {r['mean_diff']:+.3g} "
            f"| {r['rms_minus_offset']:.3g} | {r['ref_range']:.3g} |"
        )
    return lines


def _notes(out, cfg, main, res, rows, ev_rows, file_events, extra, summary) -> None:
    L = [f"# gait_c3d: {main.name}", ""]
    L += [
        "Pipeline: `jaxkin.mechanisms.gait_chain.clinical.gait_from_c3d` -- conventional gait",
        f"model joint centres (HJC: {cfg.hjc}; knee and ankle by the chord construction, or the",
        "midpoint of lateral and medial markers where the file has both), segment frames and Euler",
        f"YXZ joint angles (spec 1.2, 3), {cfg.filter} at {cfg.fc_hz} Hz on the joint coordinates,",
        "force plates assigned to the feet by the foot markers, inverse dynamics of each leg's",
        "15-joint chain through `jk.rnea` / `jk.joint_wrenches`.",
        f"Moments: internal, components in the {cfg.moment_frame} frame, clinical signs (+ flexor /",
        "dorsiflexor, adductor, internal rotator); powers sum_k tau_k qd_k.",
        "",
        f"Analysis window: frames {res.window[0]}-{res.window[1]} (every required marker of both",
        f"legs present at the ends). Body mass {res.mass_kg:.1f} kg"
        + (" (ESTIMATED from the single-support vertical force)." if res.mass_estimated else "."),
        "",
        "Subject measures filled by fallbacks (markers.subject_measures):",
    ]
    L += [f"- {k}: {v}" for k, v in res.subject.estimated.items()] or ["- none"]
    L += ["", "Pipeline notes:"] + [f"- {n}" for n in res.notes]
    L += ["", "Plates:"]
    for p in res.plates:
        L.append(
            f"- plate {p['index'] + 1} (TYPE {p['type']}): contacts {p['contacts']}, loaded COP "
            f"inside the plate outline in {100 * p['cop_inside']:.0f} % of frames; {'; '.join(p['notes'])}"
        )
    L += ["", "Marker gaps (file frames):"]
    L += [f"- {k}: {v}" for k, v in res.gaps.items()] or ["- none"]
    L += ["", "## Events (ours vs the file's EVENT group)", ""]
    for side in ("left", "right"):
        ev = ", ".join(f"{k} {t:.3f} s ({src})" for k, t, src in res.side(side).events)
        L.append(f"- {side}: {ev}")
    fe = ", ".join(f"{c} {lab} {t:.3f} s" for c, lab, t in file_events)
    L.append(f"- file: {fe or 'none'}")
    if ev_rows:
        L.append(
            "- ours - file: " + ", ".join(f"{s} {k} {1000 * d:+.0f} ms" for s, k, d in ev_rows)
        )
    if rows:
        L += ["", "## Against Plug-in Gait (the reference file)", ""]
        L += [
            "Per side, joint, quantity and plane over the frames where both are defined (kinetics:",
            "where our foot force is known). r = Pearson correlation; RMS of (ours - PiG); mean diff",
            "= the mean offset; 'RMS - offset' = the standard deviation of the difference. PiG",
            f"moments are multiplied by {PIG_MOMENT_SIGN:+.0f} (its sign convention, see the module).",
            "",
        ]
        L += _table_md(rows)
        m_ref = summary.get("reference_implied_mass_kg", float("nan"))
        L += [
            "",
            f"Body mass: ours {res.mass_kg:.1f} kg (estimated: impulse-momentum "
            f"{res.mass_candidates.get('impulse_kg', float('nan')):.1f} kg, single-support mean "
            f"{res.mass_candidates.get('single_support_kg', float('nan')):.1f} kg); the reference's "
            f"own normalisation implies {m_ref:.1f} kg (median |our ground force| / |its ankle "
            "force in N/kg| in loaded stance). Every per-kg value of ours is scaled by their ratio "
            f"({m_ref / res.mass_kg:.3f}) relative to the reference; we keep our estimate (the file "
            "does not store the mass) and report the gap instead of adopting theirs.",
        ]
        L += ["", _CAUSES]
    for name, (r2, s2) in extra.items():
        L += ["", f"## {name} (end to end)", ""]
        L.append(f"Window frames {r2.window}; body mass {r2.mass_kg:.1f} kg"
                 + (" (estimated)" if r2.mass_estimated else "") + ".")  # fmt: skip
        L += [f"- {n}" for n in r2.notes]
        for p in r2.plates:
            L.append(f"- plate {p['index'] + 1} (TYPE {p['type']}): contacts {p['contacts']}, "
                     f"COP inside {100 * p['cop_inside']:.0f} %; {'; '.join(p['notes'])}")  # fmt: skip
        for side in ("left", "right"):
            ev = ", ".join(f"{k} {t:.3f} s ({src})" for k, t, src in r2.side(side).events)
            L.append(f"- {side} events: {ev}")
            key = f"{Path(name).stem}_{side}_cop_to_ajc_median_m"
            if key in s2:
                L.append(f"- {side}: median horizontal COP-to-ankle-centre distance in stance "
                         f"{s2[key]:.3f} m (the COP lies under the foot's markers)")  # fmt: skip
    (out / "notes.md").write_text("\n".join(L) + "\n")


_CAUSES = """Causes of the differences that remain (none is tuned away):
- Static-trial offsets. Plug-in Gait calibrates on a static trial: the thigh rotation offset (KAD),
  tibial torsion, and the foot's plantarflexion and rotation offsets (the foot axis made parallel to
  the floor in standing). The sample has no static trial and does not store these offsets, so our
  foot runs from the ankle centre to the toe marker as is. In sample 03 this shows as the near-
  constant -13 deg offset of the ankle's sagittal angle (the 'mean diff' column; the RMS after
  removing it is ~0.5 deg); the knee's transverse angle agrees within 1 deg, so this PiG run
  applied no thigh or tibia rotation offsets.
- Subject measures. The file stores neither mass nor height, leg lengths, knee and ankle widths
  or the marker size; ours come from the markers and documented proportions (listed above), and
  the mass from the plates (above). A different mass scales every N m/kg and W/kg value;
  different widths move the knee and ankle centres.
- Segment parameters. Plug-in Gait uses Dempster's segment masses and its own COM and gyration
  radii; the chain here uses Winter's table (spec 5). The swing-phase moments and the hip in
  general are the most sensitive to this.
- Filtering. PiG filters the marker trajectories (Woltring, MSE mode); we smooth the joint
  coordinates with a quintic spline at the given cut-off and use the plate force unfiltered
  (frame means of the analog samples), so impact transients differ.
- Conventions. Plug-in Gait's ankle uses its own foot axes (long axis = z) and its frontal and
  transverse moment axes differ slightly from our distal-frame components; the transverse planes
  are small and the most affected. Seen in the table: our ankle frontal angle is ~0 by
  construction (the foot frame takes its medio-lateral axis from the shank's, spec 1.2), PiG's
  is a 2-5 deg curve from its static foot offsets; the knee's transverse moment is strongly
  anti-correlated with PiG's and the hip's uncorrelated, i.e. PiG's transverse sign or axis
  differs from ours there (we do not flip a sign per plane to make the numbers agree; the one
  sign applied to PiG's moments is the documented convention for all planes).
- Events. Our foot strikes on the plates come 15-34 ms (about one frame at 50 Hz) before the file's
  (20 N threshold on frame-mean forces; PiG's own threshold and event editing are not stored);
  the foot offs agree within a few ms. Cycles start at our events, so the normalised curves are
  shifted by that much against PiG's.
"""
