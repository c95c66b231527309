"""Gait from C3D files (gait_chain.clinical.gait_from_c3d) and the ``gait_c3d`` study.

One pipeline run per sample file (module fixtures; the jitted steps compile once per shape).
"""

from __future__ import annotations

import csv
import dataclasses

import numpy as np
import pytest

from experiments import gait_c3d
from experiments.runner import run_study
from jaxkin.data_paths import external_dir
from jaxkin.io import force_plates, read_c3d
from jaxkin.mechanisms.gait_chain.clinical import gait_from_c3d

SAMPLE03 = ("gait_c3d_samples", "c3dorg_sample03_gait-raw.c3d")
SAMPLE03_PIG = ("gait_c3d_samples", "c3dorg_sample03_gait-pig.c3d")
BMC = ("gait_c3d_samples", "bmc_Gait.c3d")
# sample 03's moment channels are labelled "Nm" but hold N mm (the COP lands under the foot)
SAMPLE03_MOMENT_UNIT = "Nmm"
# our plate events against the file's EVENT group (Plug-in Gait's): within two frames at 50 Hz
EVENT_TOL_S = 0.04
# sagittal agreement with Plug-in Gait on the same trial (measured: angles r >= 0.999, moments
# r >= 0.90 with the hip the lowest); bounds with margin, not tuned values
SAGITTAL_ANGLE_R = 0.99
SAGITTAL_ANGLE_RMS_DEG = 2.0  # hip and knee; the ankle carries the static foot offset
SAGITTAL_MOMENT_R = 0.85
# a stance foot's COP lies under the foot: within a foot length of the ankle centre
COP_TO_AJC_M = 0.2


@pytest.fixture(scope="module")
def s03():
    return gait_from_c3d(external_dir(*SAMPLE03), moment_unit=SAMPLE03_MOMENT_UNIT)


@pytest.fixture(scope="module")
def bmc():
    return gait_from_c3d(external_dir(*BMC))


def _check_coverage(res):
    """Every frame inside a side's gait cycles has values (no NaN where markers are present)."""
    for side in ("left", "right"):
        S = res.side(side)
        assert S.cycles, side
        inside = np.isfinite(S.cycle_pct)
        assert inside.any()
        lo, hi = np.flatnonzero(inside)[[0, -1]]
        assert np.all(inside[lo : hi + 1]), side  # consecutive cycles cover every frame
        ok = inside & np.isfinite(S.angle_deg[:, 0, 0])
        assert ok.sum() == inside.sum(), side  # no gap inside the cycles of these files
        assert np.all(np.isfinite(S.angle_deg[ok])), side
        kin = inside & S.kinetics
        assert kin.sum() > 20
        assert np.all(np.isfinite(S.moment_Nm[kin])) and np.all(np.isfinite(S.power_W[kin]))
        # outside the known-force frames nothing is made up
        assert np.all(np.isnan(S.moment_Nm[~S.kinetics]))


def test_sample03_pipeline(s03):
    assert s03.frame[0] == 1 and s03.frame[-1] == 142
    assert s03.window == (1, 114)  # both ASIS markers are lost from frame 115 on
    assert "LASI" in s03.gaps and s03.gaps["LASI"] == [(115, 142)]
    _check_coverage(s03)
    assert s03.mass_estimated and 45.0 < s03.mass_kg < 80.0
    assert [c[2] for c in s03.plates[0]["contacts"]] == ["left"]
    assert [c[2] for c in s03.plates[1]["contacts"]] == ["right"]
    for p in s03.plates:
        assert p["cop_inside"] == 1.0
    for side in ("left", "right"):
        S = s03.side(side)
        on = np.isfinite(S.cop[:, 0])
        d = np.linalg.norm(S.cop[on, :2] - S.centres["AJC"][on, :2], axis=1)
        assert np.median(d) < COP_TO_AJC_M


def test_sample03_events_vs_plug_in_gait(s03):
    theirs = read_c3d(external_dir(*SAMPLE03_PIG), length_points=False).events()
    assert len(theirs) == 9
    for side in ("left", "right"):
        ours = [(k, t) for k, t, src in s03.side(side).events if src == "plate"]
        assert len(ours) == 2  # one strike and one off on the plates per foot
        for kind, t in ours:
            lab = {"FS": "Foot Strike", "FO": "Foot Off"}[kind]
            near = min(abs(t - tm) for c, lb, tm in theirs if c.lower() == side and lb == lab)
            assert near < EVENT_TOL_S, (side, kind, t, near)


def test_sample03_against_plug_in_gait(s03):
    ref = gait_c3d.read_pig(external_dir(*SAMPLE03_PIG))
    rows = {
        (r["side"], r["joint"], r["quantity"], r["plane"]): r for r in gait_c3d.compare(s03, ref)
    }
    for side in ("left", "right"):
        for j in ("hip", "knee", "ankle"):
            a = rows[(side, j, "angle", "sagittal")]
            assert a["r"] > SAGITTAL_ANGLE_R, a
            if j != "ankle":
                assert a["rms"] < SAGITTAL_ANGLE_RMS_DEG, a
            assert rows[(side, j, "moment", "sagittal")]["r"] > SAGITTAL_MOMENT_R


def test_missing_marker_is_a_reported_gap(s03):
    data = read_c3d(external_dir(*SAMPLE03))
    mk = dict(data.points.markers)
    kne = mk["LKNE"].copy()
    kne[39:45] = np.nan  # file frames 40-45
    mk["LKNE"] = kne
    data = dataclasses.replace(data, points=dataclasses.replace(data.points, markers=mk))
    res = gait_from_c3d(data, moment_unit=SAMPLE03_MOMENT_UNIT)
    assert res.gaps["LKNE"] == [(40, 45)]
    gap = (res.frame >= 40) & (res.frame <= 45)
    assert np.all(np.isnan(res.left.angle_deg[gap])) and np.all(np.isnan(res.left.moment_Nm[gap]))
    assert np.all(np.isfinite(res.right.angle_deg[gap]))  # the other leg is unaffected
    # away from the gap the left leg is as before (up to the spline's reach)
    far = (res.frame >= 60) & (res.frame <= 110)
    np.testing.assert_allclose(res.left.angle_deg[far], s03.left.angle_deg[far], atol=0.5)


def test_bmc_end_to_end(bmc):
    assert "lab turned by 180 deg about Z (walking along +X)" in bmc.notes
    _check_coverage(bmc)
    assert [p["type"] for p in bmc.plates] == [4, 4]
    owners = sorted(c[2] for p in bmc.plates for c in p["contacts"])
    assert owners == ["left", "right"]
    for p in bmc.plates:
        assert p["cop_inside"] == 1.0
    for side in ("left", "right"):
        S = bmc.side(side)
        on = np.isfinite(S.cop[:, 0])
        d = np.linalg.norm(S.cop[on, :2] - S.centres["AJC"][on, :2], axis=1)
        assert np.median(d) < COP_TO_AJC_M
        # normal gait: peak swing knee flexion 50-75 deg, push-off ankle power > 1 W/kg
        assert 50.0 < np.nanmax(S.angle_deg[:, 1, 0]) < 75.0
        assert np.nanmax(S.power_W[:, 2]) / bmc.mass_kg > 1.0


def test_bad_inputs():
    path = external_dir(*SAMPLE03)
    data = read_c3d(path)
    with pytest.raises(ValueError, match="no force plates"):
        gait_from_c3d(dataclasses.replace(data, force_platform={}))
    with pytest.raises(ValueError, match="no force plates"):
        force_plates(dataclasses.replace(data, force_platform={}))
    with pytest.raises(ValueError, match="unknown marker name.*LKNEE"):
        gait_from_c3d(data, marker_names={"LKNEE": "LKNE"})
    with pytest.raises(ValueError, match="'XYZ' is not in the file"):
        gait_from_c3d(data, marker_names={"LKNE": "XYZ"})
    with pytest.raises(ValueError, match="unknown key.*knee_width"):
        gait_from_c3d(data, subject={"knee_width": 0.1})
    with pytest.raises(ValueError, match="left_knee_width_m must be a positive"):
        gait_from_c3d(data, subject={"left_knee_width_m": -0.1})
    mk = {k: v for k, v in data.points.markers.items() if k != "RTOE"}
    no_toe = dataclasses.replace(data, points=dataclasses.replace(data.points, markers=mk))
    with pytest.raises(ValueError, match="RTOE"):
        gait_from_c3d(no_toe)
    with pytest.raises(ValueError, match="moment_frame"):
        gait_from_c3d(data, moment_frame="global")


def test_gait_c3d_smoke(tmp_path):
    s = run_study("gait_c3d", tmp_path, smoke=True)
    out = tmp_path / "gait_c3d"
    for f in ("left_timeseries.csv", "right_timeseries.csv", "cycles.csv", "events.csv",
              "comparison.csv", "gait.png", "notes.md", "summary.json"):  # fmt: skip
        assert (out / f).exists(), f
    rows = list(csv.DictReader(open(out / "left_timeseries.csv")))
    assert len(rows) == 142 and rows[0]["frame"] == "1" and rows[-1]["frame"] == "142"
    cols = list(rows[0])
    assert cols[:3] == ["frame", "time_s", "cycle_pct"]
    for j in ("hip", "knee", "ankle"):
        for p in ("sagittal", "frontal", "transverse"):
            assert f"{j}_angle_deg_{p}" in cols and f"{j}_moment_Nm_per_kg_{p}" in cols
        assert f"{j}_power_W_per_kg" in cols
    assert rows[130]["hip_angle_deg_sagittal"] == ""  # outside the analysis window: empty
    assert rows[50]["hip_angle_deg_sagittal"] != ""
    for side in ("left", "right"):
        assert s[f"cmp_{side}_knee_angle_sagittal_r"] > SAGITTAL_ANGLE_R
    assert s["n_file_events"] == 9 and s["mass_estimated"]
    cyc = list(csv.DictReader(open(out / "cycles.csv")))
    assert {r["side"] for r in cyc} == {"left", "right"} and len(cyc) % 101 == 0


def test_gait_c3d_config_errors(tmp_path):
    from experiments.runner import load

    with pytest.raises(ValueError, match="unknown key.*knee"):
        load("gait_c3d", overrides={"subject": {"knee": 0.1}})
    with pytest.raises(ValueError, match="left_ankle_width_m must be a positive"):
        load("gait_c3d", overrides={"subject": {"left_ankle_width_m": -0.07}})
    with pytest.raises(ValueError, match="'filter' must be one of"):
        load("gait_c3d", overrides={"filter": "butter"})
    f = tmp_path / "subj.toml"
    f.write_text("mass_kg = 70.0\nheight = 1.8\n")
    _, cfg, _, _ = load("gait_c3d", overrides={"subject_file": str(f)})
    with pytest.raises(ValueError, match="unknown key.*'height'"):
        gait_c3d._subject(cfg)


def test_marker_diameter_from_file_plate_type_and_harrington(s03):
    data = read_c3d(external_dir(*SAMPLE03))
    with_md = dataclasses.replace(data, parameters={"PROCESSING": {"MARKERDIAMETER": 25.0}})
    assert with_md.marker_diameter() == pytest.approx(0.025)
    res = gait_from_c3d(with_md, moment_unit=SAMPLE03_MOMENT_UNIT, hjc="harrington")
    assert res.subject.marker_diameter_m == pytest.approx(0.025)
    assert res.subject.estimated["marker_diameter_m"] == "from the C3D file"
    # another HJC regression and marker size move the hip angles by a few degrees at most
    ok = np.isfinite(res.left.angle_deg[:, 0, 0]) & np.isfinite(s03.left.angle_deg[:, 0, 0])
    d = np.abs(res.left.angle_deg[ok, 0] - s03.left.angle_deg[ok, 0])
    assert 0.0 < d.max() < 5.0
    fp = dict(data.force_platform, TYPE=np.array([3, 2]))
    with pytest.raises(ValueError, match="TYPE 3 not supported"):
        force_plates(dataclasses.replace(data, force_platform=fp))
