"""The experiment runner: configs (unknown keys, bad values), registry, outputs, report."""

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import pytest

from experiments import runner


@dataclasses.dataclass(frozen=True)
class _Cfg:
    n: int = 3
    fc_hz: float = 6.0
    name: str = "a"
    flag: bool = False
    cutoffs: tuple[float, ...] = (4.0, 6.0)

    def validate(self):
        if self.n < 1:
            raise ValueError(f"n must be >= 1, got {self.n}")


def test_make_config_types_and_errors():
    cfg = runner.make_config(_Cfg, {"n": 5, "fc_hz": 8, "cutoffs": [1, 2.5]})
    assert cfg.n == 5 and cfg.fc_hz == 8.0 and cfg.cutoffs == (1.0, 2.5)
    with pytest.raises(ValueError, match="unknown config key 'bogus'"):
        runner.make_config(_Cfg, {"bogus": 1})
    with pytest.raises(ValueError, match="'n' must be an integer"):
        runner.make_config(_Cfg, {"n": 2.5})
    with pytest.raises(ValueError, match="'flag' must be true or false"):
        runner.make_config(_Cfg, {"flag": 1})
    with pytest.raises(ValueError, match="'fc_hz' must be a number"):
        runner.make_config(_Cfg, {"fc_hz": "six"})
    with pytest.raises(ValueError, match="n must be >= 1"):
        runner.make_config(_Cfg, {"n": 0})


def _register_tmp_study():
    @runner.study("tmp_runner_study", _Cfg)
    def run(cfg, out: Path):
        runner.write_csv(out / "t.csv", {"a": [1, 2, 3], "b": [4.0, 5.0, 6.0]})
        (out / "notes.md").write_text("tmp notes\n")
        return {"n_times_two": 2 * cfg.n, "nan_is_null": float("nan")}

    return run


def test_run_study_writes_outputs_and_report(tmp_path):
    _register_tmp_study()
    cfg_file = tmp_path / "c.toml"
    cfg_file.write_text('study = "tmp_runner_study"\nn = 4\n[smoke]\nn = 1\n')
    s = runner.run_study(str(cfg_file), tmp_path / "res")
    assert s["n_times_two"] == 8
    s = runner.run_study(str(cfg_file), tmp_path / "res", smoke=True)
    assert s["n_times_two"] == 2
    out = tmp_path / "res" / "tmp_runner_study"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["n_times_two"] == 2 and summary["nan_is_null"] is None
    assert "n = 1" in (out / "config.toml").read_text()
    report = runner.write_report(tmp_path / "res").read_text()
    assert "tmp notes" in report and "`n_times_two` | 2" in report
    bad = tmp_path / "bad.toml"
    bad.write_text('study = "tmp_runner_study"\nnn = 4\n')
    with pytest.raises(ValueError, match="unknown config key 'nn'"):
        runner.run_study(str(bad), tmp_path / "res")


def test_unknown_study_and_shipped_configs_parse():
    with pytest.raises(ValueError, match="unknown study 'no_such_study'"):
        runner.load("no_such_study")
    names = runner.list_studies()
    assert "rnea_validation" in names
    for p in runner.CONFIG_DIR.glob("*.toml"):
        raw = runner.read_toml(p)
        assert raw.get("study") == p.stem, f"{p.name}: study key must equal the file name"
        assert isinstance(raw.get("smoke", {}), dict)


def test_cli_list_and_bad_key(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "experiments", "list"], capture_output=True, text=True, check=True
    )
    assert "rnea_validation" in out.stdout.split()
    bad = tmp_path / "bad.toml"
    bad.write_text('study = "rnea_validation"\nmax_bodys = 3\n')
    r = subprocess.run(
        [sys.executable, "-m", "experiments", "run", str(bad), "--out", str(tmp_path)],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and "max_bodys" in r.stderr


def test_rnea_validation_smoke(tmp_path):
    s = runner.run_study("rnea_validation", tmp_path, smoke=True, overrides={"max_bodies": 3})
    assert s["all_within_tolerance"] is True
    for k in ("rnea_pin", "rnea_fext_pin", "crba_pin", "rnea_mujoco"):
        assert s[f"max_abs_err_{k}"] < 1e-9
    assert (tmp_path / "rnea_validation" / "errors_vs_size.png").exists()


def test_timings_recorded_and_used_as_estimate(tmp_path):
    _register_tmp_study()
    cfg_file = tmp_path / "c.toml"
    cfg_file.write_text(
        'study = "tmp_runner_study"\nexpected_s = 42\nlong = "why"\n[smoke]\nn = 1\n'
    )
    est, src = runner.expected_seconds(str(cfg_file), tmp_path / "res", smoke=False)
    assert est == 42.0 and "measured" in src
    assert runner.expected_seconds(str(cfg_file), tmp_path / "res", smoke=True) == (None, "")
    assert runner.long_note(str(cfg_file)) == "why"
    runner.run_study(str(cfg_file), tmp_path / "res", smoke=True)
    t = runner.read_timings(tmp_path / "res")
    assert set(t) == {"smoke"} and t["smoke"]["tmp_runner_study"] >= 0.0
    est, src = runner.expected_seconds(str(cfg_file), tmp_path / "res", smoke=True)
    assert est == t["smoke"]["tmp_runner_study"] and src == "last run here"
    assert runner.fmt_duration(30) == "30 s" and runner.fmt_duration(150) == "2.5 min"


def test_compare_summaries_and_runs(tmp_path):
    before = {"a": 1.0, "b": "x", "wall_time_s": 3.0, "rate.states_per_s": 1e6, "gone": 1}
    after = {"a": 1.0 + 1e-9, "b": "x", "wall_time_s": 9.0, "rate.states_per_s": 2e6, "new": 2}
    diffs = runner.compare_summaries(before, after)
    # timing keys are left out; a key on one side only is a difference
    assert [d[0] for d in diffs] == ["gone", "new"]
    assert runner.compare_summaries({"a": 1.0}, {"a": 1.001}) == [("a", 1.0, 1.001)]
    assert runner.compare_summaries({"a": 1.0}, {"a": 1.001}, rtol=1e-2) == []
    for root, s in (("b", before), ("c", before), ("d", after)):
        (tmp_path / root / "st").mkdir(parents=True)
        (tmp_path / root / "st" / "summary.json").write_text(json.dumps(s))
    assert runner.compare_runs(tmp_path / "b", tmp_path / "c") == {"st": []}
    assert len(runner.compare_runs(tmp_path / "b", tmp_path / "d")["st"]) == 2
    r = subprocess.run(
        [sys.executable, "-m", "experiments", "compare", str(tmp_path / "b"), str(tmp_path / "d")],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 1 and "st: 2 differ" in r.stdout


def test_writes_are_atomic_and_an_interrupted_run_leaves_no_summary(tmp_path, monkeypatch):
    out = tmp_path / "s"
    runner.write_summary(out, {"a": 1.0})
    runner.write_csv(out / "t.csv", {"a": [1.0, 2.0]})

    def boom(src, dst):
        raise KeyboardInterrupt  # interrupted between the temporary write and the rename

    monkeypatch.setattr(runner.os, "replace", boom)
    for write in (
        lambda: runner.write_summary(out, {"a": 2.0}),
        lambda: runner.write_csv(out / "t.csv", {"a": [3.0, 4.0]}),
        lambda: runner.write_text(out / "notes.md", "x"),
    ):
        with pytest.raises(KeyboardInterrupt):
            write()
    monkeypatch.undo()
    assert json.loads((out / "summary.json").read_text()) == {"a": 1.0}  # the old file, whole
    assert (out / "t.csv").read_text().splitlines() == ["a", "1", "2"]
    assert sorted(p.name for p in out.iterdir()) == ["summary.json", "t.csv"]  # no temporaries

    # a study interrupted after a finished run: its old summary is gone, the report skips it
    calls = {"n": 0}

    @runner.study("tmp_interrupted_study", _Cfg)
    def run(cfg, out: Path):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return {"x": 1}

    cfg_file = tmp_path / "i.toml"
    cfg_file.write_text('study = "tmp_interrupted_study"\n')
    runner.run_study(str(cfg_file), tmp_path / "res")
    assert (tmp_path / "res" / "tmp_interrupted_study" / "summary.json").exists()
    with pytest.raises(KeyboardInterrupt):
        runner.run_study(str(cfg_file), tmp_path / "res")
    assert not (tmp_path / "res" / "tmp_interrupted_study" / "summary.json").exists()
    assert "tmp_interrupted_study" not in runner.write_report(tmp_path / "res").read_text()


def test_config_errors_name_the_key_path_and_file(tmp_path):
    _register_tmp_study()
    f = tmp_path / "c.toml"
    f.write_text('study = "tmp_runner_study"\n[smoke]\nnn = 1\n')
    with pytest.raises(ValueError, match="unknown config key 'smoke.nn'"):
        runner.load(str(f), smoke=True)
    f.write_text('study = "tmp_runner_study"\n[smoke]\ncutoffs = [1.0, "a"]\n')
    with pytest.raises(ValueError, match=r"'smoke.cutoffs\[1\]' must be a number"):
        runner.load(str(f), smoke=True)
    f.write_text('study = "tmp_runner_study"\nfc_hz = nan\n')
    with pytest.raises(ValueError, match="'fc_hz' must be a finite number"):
        runner.load(str(f))
    f.write_text('study = "tmp_runner_study"\nsmoke = 3\n')
    with pytest.raises(ValueError, match=r"\[smoke\] must be a table"):
        runner.load(str(f))
    f.write_text('study = "tmp_runner_study"\nn = = 2\n')
    with pytest.raises(ValueError, match=r"c.toml: not valid TOML: .*line 2"):
        runner.load(str(f))


_SLEEPING_STUDY = """
import dataclasses, sys, time
from pathlib import Path
from experiments import runner

@dataclasses.dataclass(frozen=True)
class C:
    n: int = 1

@runner.study("tmp_sleeping_study", C)
def run(cfg, out):
    time.sleep(60)
    return {"n": cfg.n}

cfg = Path(sys.argv[1]) / "c.toml"
cfg.write_text('study = "tmp_sleeping_study"\\n')
runner.run_study(str(cfg), Path(sys.argv[1]) / "res", time_limit_s=float(sys.argv[2]))
"""


def test_time_limit_ends_a_stuck_study(tmp_path):
    """A study past its time limit ends the process (stacks printed, status 1), no summary."""
    t_limit_s = 1.0
    r = subprocess.run(
        [sys.executable, "-c", _SLEEPING_STUDY, str(tmp_path), str(t_limit_s)],
        capture_output=True,
        text=True,
        timeout=50,
    )
    assert r.returncode == 1, r.stderr
    assert "Timeout" in r.stderr and "time limit 1 s" in r.stderr
    assert not (tmp_path / "res" / "tmp_sleeping_study" / "summary.json").exists()
    for bad in (0, -1.0, float("nan"), "10", True):
        with pytest.raises(ValueError, match="time_limit_s must be a number of seconds > 0"):
            runner.run_study("rnea_validation", tmp_path, smoke=True, time_limit_s=bad)


def test_smoke_tests_carry_a_time_limit(request):
    """The collection hook of tests/test_experiments/conftest.py marks every smoke test (this
    test's name has "smoke" in it, so it is marked too, with the default limit)."""
    own = request.node.get_closest_marker("time_limit")
    assert own is not None and own.args[0] == 600.0
    for item in request.session.items:
        if "smoke" in item.name and "test_experiments" in str(item.path):
            mark = item.get_closest_marker("time_limit")
            assert mark is not None and 0 < mark.args[0] <= 900.0, item.nodeid


def test_compile_cache_folder_from_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("JAXKIN_JAX_CACHE", "off")
    assert runner.compile_cache_dir() is None and runner.enable_compile_cache() is None
    monkeypatch.setenv("JAXKIN_JAX_CACHE", str(tmp_path / "c"))
    assert runner.compile_cache_dir() == tmp_path / "c"
    monkeypatch.delenv("JAXKIN_JAX_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert runner.compile_cache_dir() == tmp_path / "xdg" / "jaxkin" / "jax"


def test_run_fills_the_compile_cache_and_benchmarks_do_not_use_it(tmp_path):
    """``python -m experiments run`` writes compiled programs to the cache folder; a second run
    of the same study reads them (no new entries)."""
    import os

    cache = tmp_path / "cache"
    env = dict(os.environ, JAXKIN_JAX_CACHE=str(cache))
    cmd = [sys.executable, "-m", "experiments", "run", "landing_impulses", "--smoke"]
    r = subprocess.run(
        [*cmd, "--out", str(tmp_path / "a")], capture_output=True, text=True, env=env, timeout=300
    )
    assert r.returncode == 0, r.stderr
    assert f"JAX compile cache: {cache}" in r.stderr
    first = {p.name for p in cache.iterdir()}
    assert first, "no compiled program was cached"
    r = subprocess.run(
        [*cmd, "--out", str(tmp_path / "b")], capture_output=True, text=True, env=env, timeout=300
    )
    assert r.returncode == 0, r.stderr
    assert {p.name for p in cache.iterdir()} == first
    # benchmarks: no cache (its output folder is a file, so it stops before any work)
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "experiments",
            "run",
            "benchmarks",
            "--smoke",
            "--out",
            str(blocker),
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert r.returncode == 2 and "JAX compile cache" not in r.stderr
