"""The landing studies run in smoke mode and write their summaries."""

import json

import numpy as np
import pytest

from experiments.runner import run_study


@pytest.mark.slow
def test_landing_impulses_smoke(tmp_path):
    s = run_study("landing_impulses", tmp_path, smoke=True)
    for p in ("straight", "bent"):
        for c in ("free", "locked"):
            for j in ("external", "hip", "knee", "ankle"):
                assert np.isfinite(s[f"{p}.{c}.{j}_impulse_Ns"])
                assert np.isfinite(s[f"{p}.{c}.sticking.{j}_impulse_Ns"])
            # with free joints only the light foot is stopped: far below the locked value
        assert s[f"{p}.locked.external_impulse_Ns"] > 20 * s[f"{p}.free.external_impulse_Ns"]
    assert (tmp_path / "landing_impulses" / "impulses_bar.png").exists()
    assert json.loads((tmp_path / "landing_impulses" / "summary.json").read_text())


@pytest.mark.slow
def test_landing_simulation_smoke(tmp_path):
    s = run_study("landing_simulation", tmp_path, smoke=True)
    for p in ("straight", "bent"):
        for k in ("min_stability_index_phase34", "final_stability_index", "heel_impulse_Ns"):
            assert s[f"{p}.{k}"] is not None and np.isfinite(s[f"{p}.{k}"])
        for j in ("hip", "knee", "ankle"):
            assert s[f"{p}.peak_{j}_torque_Nm"] > 0
        assert s[f"{p}.min_stability_index_phase34"] <= s[f"{p}.final_stability_index"]


@pytest.mark.slow
def test_landing_optimization_smoke(tmp_path):
    s = run_study("landing_optimization", tmp_path, smoke=True)
    for k in ("best.objective", "straight.objective", "bent.objective", "locked.best.objective"):
        assert np.isfinite(s[k])
    assert s["best.objective"] > 0 and s["locked.best.objective"] > s["best.objective"]
    assert 10.0 <= s["best.foot_deg"] <= 50.0
    assert (tmp_path / "landing_optimization" / "pareto.png").exists()


@pytest.mark.slow
def test_landing_mujoco_smoke(tmp_path):
    pytest.importorskip("mujoco")
    s = run_study("landing_mujoco", tmp_path, smoke=True)
    assert s["closed_form.locked_impulse_Ns"] > 20 * s["closed_form.free_impulse_Ns"]
    # weak servos give a small impulse, stiff ones one of the order of the locked value
    assert s["weakest.toe_impulse_Ns"] < 0.1 * s["closed_form.locked_impulse_Ns"]
    assert s["stiffest.toe_impulse_Ns"] > 0.5 * s["closed_form.locked_impulse_Ns"]
