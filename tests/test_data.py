"""The repository holds its data: every data set in jaxkin/data has a provenance note, the default
data root is inside the package, and no code refers to a folder beside the repository."""

import os
import re
from pathlib import Path

import pytest

from jaxkin import data_paths

ROOT = Path(__file__).resolve().parent.parent


def test_data_root_is_the_package_folder(monkeypatch):
    monkeypatch.delenv("JAXKIN_EXTERNAL_DATA", raising=False)
    root = data_paths.external_dir()
    assert root == data_paths.PACKAGE_DATA
    assert root.is_relative_to(Path(data_paths.__file__).resolve().parent)


def test_every_data_set_has_provenance():
    sets = [d for d in data_paths.PACKAGE_DATA.iterdir() if d.is_dir()]
    assert {d.name for d in sets} >= {
        "anthropometry",
        "isb_invdyn_benchmark_vandenbogert",
        "winter_appendix_a",
        "gait_c3d_samples",
    }
    for d in sets:
        note = (d / "PROVENANCE.md").read_text()
        for word in ("Source", "Licence", "Validates"):
            assert re.search(word, note, re.IGNORECASE), f"{d.name}/PROVENANCE.md lacks {word}"


def test_env_override_and_missing_file_error(tmp_path, monkeypatch):
    monkeypatch.setenv("JAXKIN_EXTERNAL_DATA", str(tmp_path))
    (tmp_path / "x.txt").write_text("1")
    assert data_paths.external_dir("x.txt") == tmp_path / "x.txt"
    with pytest.raises(FileNotFoundError, match="JAXKIN_EXTERNAL_DATA"):
        data_paths.external_dir("nope.txt")


def test_no_code_reads_beside_the_repository():
    pattern = re.compile(r"\.\./shared|parent\s*/\s*\"shared\"|/shared/data")
    offenders = []
    for base in ("jaxkin", "impact", "zmp", "experiments", "tests"):
        for p in (ROOT / base).rglob("*.py"):
            if p.resolve() == Path(__file__).resolve():
                continue
            if pattern.search(p.read_text()):
                offenders.append(str(p.relative_to(ROOT)))
    for name in ("Makefile", "pyproject.toml"):
        if (ROOT / name).exists() and pattern.search((ROOT / name).read_text()):
            offenders.append(name)
    assert not offenders, f"these read outside the repository: {offenders}"


@pytest.mark.skipif(os.name != "posix", reason="file sizes only")
def test_data_files_are_real_files():
    files = [p for p in data_paths.PACKAGE_DATA.rglob("*") if p.is_file()]
    assert len(files) >= 12
    assert all(p.stat().st_size > 0 for p in files)
