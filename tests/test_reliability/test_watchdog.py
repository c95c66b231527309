"""The watchdog plugin ends a test blocked in native code (as in the XLA futex hang) and fails."""

import os
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def test_watchdog_ends_a_hung_test(tmp_path):
    (tmp_path / "test_hang.py").write_text(
        "import threading, pytest\n"
        "@pytest.mark.time_limit(2)\n"
        "def test_hang():\n"
        "    threading.Event().wait(60)  # a native wait, like XLA's futex\n"
    )
    env = {**os.environ, "PYTHONPATH": str(HERE.parent)}
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            "-p",
            "test_reliability.watchdog",
            "-c",
            os.devnull,
            "--rootdir",
            str(tmp_path),
            str(tmp_path / "test_hang.py"),
        ],
        capture_output=True,
        text=True,
        timeout=50,
        env=env,
        cwd=tmp_path,
    )
    assert p.returncode != 0
    assert "Timeout" in p.stderr and "test_hang" in p.stderr, p.stderr[-2000:]
