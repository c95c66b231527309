"""``python -m experiments.reliability`` prints the figures and loses nothing (a small run)."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_reliability_script_small_run(tmp_path):
    out = tmp_path / "fig.json"
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "experiments.reliability",
            "--kills",
            "4",
            "--examples",
            "2",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=400,
        cwd=ROOT,
    )
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    assert "results lost: 0; new failures: 0" in p.stdout
    import json

    fig = json.loads(out.read_text())
    assert fig["sweep"]["kill_points"] >= 4 and fig["sweep"]["results_lost"] == 0
    assert fig["sweep"]["damaged_chunks_detected"] == 3
    assert fig["fuzz"]["public_functions"] >= 300
