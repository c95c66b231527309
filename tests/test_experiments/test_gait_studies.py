"""Smoke runs of the gait parameter studies (spec 11) and the sensitivity study."""

from __future__ import annotations

import json

import numpy as np
import pytest

from experiments.runner import run_study

# exact identities of the studies in float64 (tau is affine in mass at fixed kinematics)
TOL_IDENTITY = 1e-9


@pytest.mark.slow
def test_gait_studies_smoke(tmp_path):
    s = run_study("gait_studies", tmp_path, smoke=True)
    out = tmp_path / "gait_studies"
    assert json.loads((out / "summary.json").read_text())["n_samples"] == s["n_samples"]
    for f in (
        "moments.csv",
        "peaks.csv",
        "trial.csv",
        "notes.md",
        "study_11_2_mass.png",
        "study_11_5_added_mass.png",
    ):
        assert (out / f).exists(), f
    # spec 11.2: equally spaced curves, kappa = 0 in swing gives tau_7..15 = 0
    assert s["mass_linearity_max_dev_Nm"] < TOL_IDENTITY
    assert s["mass_k0_swing_max_abs_tau_Nm"] < TOL_IDENTITY
    # the generator's forces balance M (a_COM - g) on the two-leg tree
    assert s["tree_root_force_residual_max_N"] < 1e-6
    # a walking-like trial: stance moments of physiological size (N m for a 50.7 kg child)
    assert 10 < abs(s["B_hip_stance_peak_Nm"]) < 150
    assert 10 < abs(s["B_ankle_stance_peak_Nm"]) < 150
    assert 0.9 < s["grf_peak_vertical_bw"] < 1.6
    # the added mass on the left shank changes the left swing moments, never the right leg
    assert abs(s["asym_concentrated_hip_swing_peak_diff_Nm"]) > 1.0
    assert s["right_asym_concentrated_knee_swing_max_abs_diff_Nm"] == 0.0
    # a shank load cannot change the ankle moment (it acts above the ankle)
    assert abs(s["asym_concentrated_ankle_stance_max_abs_diff_Nm"]) < TOL_IDENTITY
    assert s["inertia_off_hip_swing_max_abs_diff_Nm"] > 0.1


def test_gait_sensitivity_smoke(tmp_path):
    s = run_study("gait_sensitivity", tmp_path, smoke=True)
    out = tmp_path / "gait_sensitivity"
    assert (out / "sensitivity.csv").exists() and (out / "sensitivity_ranked.png").exists()
    # HAT parameters enter only the root outputs (spec 5.3)
    assert s["hat_params_max_abs_effect_Nm"] < TOL_IDENTITY
    # tau is linear in the mass and inertia scales: the gradient predicts the studies exactly
    assert s["linear_prediction_max_err_mass_k2_Nm"] < TOL_IDENTITY
    assert s["linear_prediction_max_err_inertia_off_Nm"] < TOL_IDENTITY
    # ... but not in the length scale (nonzero, and small against the change itself)
    assert (
        0
        < s["linear_prediction_max_err_length_l105_Nm"]
        < 0.1 * s["actual_max_change_length_l105_Nm"]
    )
    # the thigh mass acts above the knee and ankle: no effect there
    assert s["sens_rms_mass_frac_thigh_ankle_Nm"] == pytest.approx(0.0, abs=TOL_IDENTITY)
    assert np.isfinite(s["sens_rms_length_scale_hip_Nm"])
