"""Every shipped study config, mutated (a renamed key, a wrong type, NaN/inf, out-of-range and
empty values, in the top level and in [smoke]): the runner loads it or answers with a one-line
ValueError naming the key path; a damaged file is named with its line."""

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from experiments import runner

from .config_fuzz import campaign

# mutations whose ValueError does not name the key (the two found by this fuzzer, in
# experiments/pantograph.py and experiments/redundant_arm.py, are fixed: none left)
KNOWN: set = set()


def _check(fig, configs):
    assert fig["configs"] == len(configs)
    found = {(f.split()[0], f.split()[2].rstrip(":")) for f in fig["failures"]}
    known = {k for k in KNOWN if k[0] in {c.name for c in configs}}
    assert found == known, sorted(found ^ known)
    # every renamed key, wrong type and NaN/inf was refused (a failure otherwise)
    assert fig["outcomes"]["ValueError naming the key"] >= sum(
        fig["by_kind"][k] for k in ("key", "type", "nonfinite")
    )


def test_mutations_of_four_shipped_configs_are_named(tmp_path):
    names = ("gait_isb", "landing_impulses", "pantograph_optimize", "redundant_arm")
    configs = [runner.CONFIG_DIR / f"{n}.toml" for n in names]
    fig = campaign(tmp_path, configs)
    assert fig["mutations_loaded"] > 200
    _check(fig, configs)


@pytest.mark.slow
def test_every_mutation_of_every_shipped_config_is_named(tmp_path):
    configs = sorted(runner.CONFIG_DIR.glob("*.toml"))
    fig = campaign(tmp_path, configs)
    assert fig["mutations_loaded"] > 2000
    _check(fig, configs)


_SHIPPED = sorted(runner.CONFIG_DIR.glob("*.toml"))


@settings(
    max_examples=25, deadline=2000, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    idx=st.integers(0, len(_SHIPPED) - 1),
    cut=st.floats(0.0, 1.0),
    flip=st.integers(0, 10**6),
    bit=st.integers(0, 7),
)
def test_truncated_or_byte_flipped_config_file_is_named(tmp_path, idx, cut, flip, bit):
    data = bytearray(_SHIPPED[idx].read_bytes())
    data = data[: int(cut * len(data))] if cut < 0.5 else data
    if data:
        data[flip % len(data)] ^= 1 << bit
    f = tmp_path / "damaged.toml"
    f.write_bytes(bytes(data))
    try:
        runner.load(str(f), smoke=True)
    except ValueError as e:
        msg = str(e)
        assert "\n" not in msg
        # a parse error names the file and its line; a config error the key or the study
        assert str(f) in msg or "config key" in msg or "study" in msg, msg


def test_unwritable_output_folder_is_one_line_error(tmp_path, capsys):
    from experiments.__main__ import main

    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    with pytest.raises(ValueError, match="output folder .*a_file/rnea_validation is not writable"):
        runner.run_study("rnea_validation", blocker, smoke=True)
    assert main(["run", "rnea_validation", "--smoke", "--out", str(blocker)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("error: output folder") and "not writable" in err[-1]


def test_study_name_with_a_dot_is_named(tmp_path):
    # found by the byte-flip fuzzer: 'n' -> '.' in "redundant_arm" made the runner import
    # experiments.redunda.t_arm and leak a ModuleNotFoundError
    f = tmp_path / "damaged.toml"
    f.write_text('study = "redunda.t_arm"\n')
    with pytest.raises(ValueError, match="unknown study 'redunda.t_arm'"):
        runner.load(str(f), smoke=True)
    f.write_text('study = "redundant_arm"\nmodule = "redunda.t_arm"\n')
    with pytest.raises(ValueError, match="config key 'module'"):
        runner.load(str(f), smoke=True)
