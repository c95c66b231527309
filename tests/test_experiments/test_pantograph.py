"""Smoke runs of the pantograph studies: summary keys, files and a few values."""

import json

import numpy as np
import pytest

from experiments.runner import run_study


def _load(tmp_path, name):
    return json.loads((tmp_path / name / "summary.json").read_text())


@pytest.mark.slow
def test_pantograph_comparison_smoke(tmp_path):
    s = run_study("pantograph_comparison", tmp_path, smoke=True)
    assert s == pytest.approx(_load(tmp_path, "pantograph_comparison"), nan_ok=True)
    for k in (
        "gpi_force_max_ratio_min",
        "gpi_force_max_ratio_max",
        "gpi_torque_max_ratio_min",
        "sensitivity_z_ratio_max",
        "sensitivity_gamma_ratio_max",
        "cow_volume_L_proposed",
        "cow_volume_L_uci",
        "cow_volume_L_kaist",
        "cow_volume_L_uci_ball30",
        "tilt_capability_deg_proposed",
        "tilt_capability_deg_uci",
        "tilt_capability_deg_kaist",
    ):
        assert k in s and np.isfinite(s[k]), k
    assert s["gpi_force_max_ratio_min"] <= s["gpi_force_max_ratio_max"]
    # the proposed device's short links give it the larger payload gains (J ~ 1/length)
    assert s["gpi_force_max_ratio_min"] > 1.0
    # a ball-joint limit can only shrink the rivals' workspaces; F6 only shrinks the proposed one
    assert s["cow_volume_L_uci_ball30"] < s["cow_volume_L_uci"]
    assert s["cow_volume_L_proposed_rrr20"] <= s["cow_volume_L_proposed"]
    assert 0.0 < s["tilt_capability_deg_proposed"] <= 90.0
    out = tmp_path / "pantograph_comparison"
    for f in (
        "axis_indices.png",
        "cow_sections.png",
        "orientation_workspace.png",
        "notes.md",
        "axis_indices_proposed.csv",
        "cow_volumes.csv",
    ):
        assert (out / f).exists(), f


def test_pantograph_design_study_smoke(tmp_path):
    s = run_study("pantograph_design_study", tmp_path, smoke=True)
    assert "cow_argmax_L1_over_L2" in s and np.isfinite(s["cow_argmax_L1_over_L2"])
    assert "cow_argmax_R0_over_R1" in s and np.isfinite(s["cow_argmax_R0_over_R1"])
    assert s["cow_argmax_L1_over_L2"] in (0.5, 1.0, 1.5)
    # (P28) inverse for 20 deg with p_d = 10, t = 5 mm (spec T13: 28.4 mm gives 19.97 deg)
    assert s["selected_rrr_offset_mm"] == pytest.approx(28.356, abs=1e-2)
    assert s["selected_cow_volume_L_rrr"] <= s["selected_cow_volume_L_free"]
    # S4-B at SL1 = 0: (P28) leaves no clearance, so the COW is empty and its indices NaN
    assert s["n_empty_cow"] >= 1
    out = tmp_path / "pantograph_design_study"
    notes = (out / "notes.md").read_text()
    assert "| S1 |" in notes and "Trends" in notes
    assert (out / "design_study.csv").exists() and (out / "design_study.png").exists()


@pytest.mark.slow
def test_pantograph_optimize_smoke(tmp_path):
    s = run_study("pantograph_optimize", tmp_path, smoke=True)
    for k in (
        "improvement_pct",
        "objective_best",
        "best_L1_mm",
        "cow_volume_L_best",
        "cow_volume_L_paper",
        "region_gci_pos_best",
    ):
        assert k in s and np.isfinite(s[k]), k
    # the objective is normalised by the source's design: computed for it, it is 1
    assert s["objective_paper"] == pytest.approx(1.0, abs=1e-12)
    lo, hi = 40.0, 250.0
    for n in ("L1", "L2", "L3", "R0", "R1"):
        assert lo <= s[f"best_{n}_mm"] <= hi


def test_bad_config_key_is_rejected(tmp_path):
    with pytest.raises(ValueError, match="sweeps"):
        run_study("pantograph_design_study", tmp_path, smoke=True, overrides={"sweeps": ["S9"]})
    with pytest.raises(ValueError, match="unknown config key"):
        run_study("pantograph_comparison", tmp_path, smoke=True, overrides={"oz": [1.0]})
