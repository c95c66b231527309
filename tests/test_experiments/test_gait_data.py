"""Tests of the gait data studies: gait_isb, gait_isb_sweep, gait_winter (experiments/gait.py)."""

from __future__ import annotations

import csv

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxkin as jk
from experiments import gait
from experiments.runner import load, run_study
from jaxkin.smoothing import smooth

# spec 16 / brief: clean benchmark data recovered to well under 0.5 N m RMS at every joint
ISB_CLEAN_RMS_NM = 0.5
# the same moments from the 15-joint chain and from an independent planar model through the
# same RNEA: the smoother's round-off depends on the number of channels it solves at once
# (15 vs 5; ~1e-10 relative in qdd of O(3e3) rad/s^2), seen as ~7e-7 N m in the moments
TOL_PLANAR_NM = 1e-5


def test_gait_isb_smoke(tmp_path):
    s = run_study("gait_isb", tmp_path, smoke=True)
    for j in ("hip", "knee", "ankle"):
        # smoke: 1 kHz, fc = 100 Hz, force filtered; the full 10 kHz run is in the slow test
        assert 0.0 < s[f"rms_error_{j}_Nm"] < 0.1 * ISB_CLEAN_RMS_NM, (j, s)
    assert s["n_samples"] == 601 and s["n_metric_samples"] > 100
    assert 140 < s["peak_true_moment_Nm"] < 150  # ankle peak, about 145 N m at sample 4000
    out = tmp_path / "gait_isb"
    for f in ("moments.csv", "moments.png", "notes.md", "summary.json"):
        assert (out / f).exists(), f


def test_gait_isb_sweep_smoke(tmp_path):
    s = run_study("gait_isb_sweep", tmp_path, smoke=True)
    rows = list(csv.DictReader(open(tmp_path / "gait_isb_sweep" / "sweep.csv")))
    assert len(rows) == 4  # 2 cut-offs x force raw / filtered
    for j in ("hip", "knee", "ankle"):
        for tag in ("raw", "filtered"):
            assert s[f"best_fc_{j}_{tag}_hz"] in (6.0, 15.0)
            assert np.isfinite(s[f"best_rms_error_{j}_{tag}_Nm"])
    # 6 Hz on running data with an unfiltered force: the impact mismatch gives large errors;
    # matched filtering reduces them at the hip (Kristianslund et al. 2012)
    assert s["rms_error_hip_6hz_filtered_Nm"] < s["rms_error_hip_6hz_raw_Nm"]


def test_gait_winter_smoke(tmp_path):
    s = run_study("gait_winter", tmp_path, smoke=True)
    out = tmp_path / "gait_winter"
    rows = list(csv.DictReader(open(out / "angles.csv")))
    assert list(rows[0]) == ["frame", "hip_deg", "knee_deg", "ankle_deg"]
    assert len(rows) == 106 and rows[0]["frame"] == "1" and rows[-1]["frame"] == "106"
    knee = np.array([float(r["knee_deg"]) for r in rows])
    # swing-phase knee flexion peaks around 60-70 deg in normal gait (Winter's trial ~65 deg)
    assert 55.0 < knee.max() < 75.0 and s["knee_max_deg"] == pytest.approx(knee[27:97].max())
    for j in ("hip", "knee", "ankle"):
        assert s[f"rms_vs_filtered_{j}_deg"] < 1.5
        assert s[f"rms_vs_raw_{j}_deg"] < 3.0
    assert (out / "angles.png").exists() and (out / "notes.md").exists()


def test_winter_angle_signs():
    """Upright posture (segments vertical, foot level) is 0 everywhere; flexions are positive."""
    z = np.zeros((1, 2))
    mk = {
        "rib": z + [0.0, 1.3],
        "hip": z + [0.0, 0.9],
        "knee": z + [0.0, 0.5],
        "fibula": z + [0.0, 0.45],
        "ankle": z + [0.0, 0.08],
        "heel": z + [-0.05, 0.02],
        "mt5": z + [0.12, 0.02],
        "toe": z + [0.18, 0.01],
    }
    np.testing.assert_allclose(gait.winter_joint_angles(mk), 0.0, atol=1e-12)
    # hip flexion: the knee moves forward (thigh line tilts back); knee flexion: ankle moves back
    mk2 = dict(mk, knee=z + [0.2, 0.55], fibula=z + [0.2, 0.5], ankle=z + [0.0, 0.2])
    a = gait.winter_joint_angles(mk2)[0]
    assert a[0] > 10 and a[1] > 10


def test_config_errors():
    with pytest.raises(ValueError, match="rate_hz"):
        load("gait_isb", overrides={"rate_hz": 300.0})
    with pytest.raises(ValueError, match="fc_hz"):
        load("gait_isb", overrides={"rate_hz": 200.0, "fc_hz": 150.0})
    with pytest.raises(ValueError, match="noise_mm"):
        load("gait_isb", overrides={"noise_mm": -1.0})
    with pytest.raises(ValueError, match="unknown config key 'fc'"):
        load("gait_isb", overrides={"fc": 6.0})
    with pytest.raises(ValueError, match="smooth"):
        load("gait_winter", overrides={"smooth": "both"})
    with pytest.raises(ValueError, match="n_repeats"):
        load("gait_isb_sweep", overrides={"n_repeats": 0})


def _planar_moments(trial, fc_hz):
    """Benchmark moments from an independent planar model (jk.Model.from_tree + jk.rnea)."""
    S = trial["segments"]
    H, K, A, T = (trial[k] for k in ("hip", "knee", "ankle", "toe"))
    L_th = np.mean(np.linalg.norm(H - K, axis=1))
    L_sh = np.mean(np.linalg.norm(K - A, axis=1))

    def phi(p, d):  # rotation about +Y taking z to the unit vector p - d
        v = p - d
        return np.unwrap(np.arctan2(v[:, 0], v[:, 2]))

    ph_th, ph_sh = phi(H, K), phi(K, A)
    v = T - A
    ph_ft = np.unwrap(np.arctan2(-v[:, 2], v[:, 0]))  # foot x axis along ankle -> toe
    q = np.stack([H[:, 0], H[:, 2], ph_th, ph_sh - ph_th, ph_ft - ph_sh], axis=1)
    y = (0.0, 1.0, 0.0)
    joints = [
        jk.Joint("prismatic", (1.0, 0.0, 0.0)),
        jk.Joint("prismatic", (0.0, 0.0, 1.0), parent=0),
        jk.Joint("revolute", y, parent=1),
        jk.Joint("revolute", y, parent=2, origin=(0.0, 0.0, -L_th)),
        jk.Joint("revolute", y, parent=3, origin=(0.0, 0.0, -L_sh)),
    ]

    def body(name, L):
        s = S[name]
        return jk.Body(
            s["mass_kg"],
            com=(0.0, 0.0, -s["com_fraction"] * L),
            inertia=np.full(3, s["inertia_kgm2"]),
        )

    bodies = [
        jk.Body(0.0),
        jk.Body(0.0),
        body("thigh", L_th),
        body("shank", L_sh),
        body("foot", 0.0),
    ]
    model = jk.Model.from_tree(joints, bodies, gravity=(0.0, 0.0, -9.81))
    t = trial["t"]
    qs, qd, qdd = jax.jit(smooth)(t, q, fc_hz)
    F = trial["grf"] * (trial["grf"][:, 2:3] > 20.0)  # the chain's contact threshold (spec 7.1)
    c = trial["cop"]
    f_ext = np.zeros((len(t), 5, 6))
    f_ext[:, 4, :3] = np.cross(c, F)  # moment about the world origin
    f_ext[:, 4, 3:] = F
    tau = jax.jit(jax.vmap(lambda a, b, cc, f: jk.rnea(model, a, b, cc, f)))(
        qs, qd, qdd, jnp.asarray(f_ext)
    )
    return -np.asarray(tau)[:, 2:5]


@pytest.mark.slow  # compiles a second RNEA (the planar model); ~10 s of CPU
def test_isb_chain_equals_independent_planar_model():
    """The sagittal 15-joint chain and a 5-joint planar model give the same benchmark moments."""
    trial = gait.isb_trial(1000.0)
    q = gait.isb_joint_angles(trial)
    M_chain = gait.isb_moments(trial, q, 100.0)
    M_planar = _planar_moments(trial, 100.0)
    np.testing.assert_allclose(M_chain, M_planar, atol=TOL_PLANAR_NM)
    assert np.abs(M_chain).max() > 100.0  # a real signal (the check can fail)


@pytest.mark.slow
def test_isb_clean_10khz_recovered():
    """Clean 10 kHz benchmark: RMS moment errors well under 0.5 N m at every joint (spec 16)."""
    trial = gait.isb_trial(10000.0)
    q = gait.isb_joint_angles(trial)
    design = gait.isb_design(trial)
    filt = gait.isb_rms(trial, gait.isb_moments(trial, q, 100.0, 5, True, design))
    assert np.all(filt < 0.1 * ISB_CLEAN_RMS_NM), filt
    raw = gait.isb_rms(trial, gait.isb_moments(trial, q, 200.0, 5, False, design))
    assert np.all(raw < 0.5 * ISB_CLEAN_RMS_NM), raw


def test_isb_missing_frames_raise():
    """NaN markers (missing frames) stop the pipeline with an error naming the frames."""
    trial = gait.isb_trial(500.0)
    trial["knee"] = trial["knee"].copy()
    trial["knee"][40:43] = np.nan
    with pytest.raises(ValueError, match=r"NaN.*frames \[40, 41, 42\]"):
        gait.isb_joint_angles(trial)
