"""Tests of jaxkin.io on the real external files (shapes, units, known values from PROVENANCE)."""

from __future__ import annotations

import numpy as np
import pytest

from jaxkin import io
from jaxkin.data_paths import external_dir

C3D_DIR = "gait_c3d_samples"


@pytest.fixture(scope="module")
def isb():
    return io.read_isb_benchmark()


# ----------------------------------------------------------------------------- ISB benchmark


def test_isb_shapes_units_and_rate(isb):
    n = 6001  # PROVENANCE: 6001 samples at 10 kHz
    assert isb.n_samples == n
    for f in ("hip_m", "knee_m", "ankle_m", "toe_m", "grf_N", "cop_m"):
        assert getattr(isb, f).shape == (n, 2), f
    assert isb.moment_Nm.shape == (n, 3) and isb.force_magnitude_N.shape == (n, 3)
    np.testing.assert_allclose(np.diff(isb.time_s), 1e-4, atol=1e-15)
    assert isb.units["moment_Nm"] == "N m" and isb.units["hip_m"] == "m"
    assert isb.heel_strike == 3000  # sample 3001, 1-based
    np.testing.assert_array_equal(isb.cop_m[:, 1], 0.0)


def test_isb_known_values(isb):
    """Sample 4000 (1-based): the moments of all.mom; PROVENANCE's own recursion agrees to ~0.2 N m."""
    k = 3999
    np.testing.assert_allclose(
        isb.moment_Nm[k], [-37.722713471, 100.9163661, -144.96734881], atol=1e-8
    )
    np.testing.assert_allclose(isb.moment_Nm[k], [-37.74, 100.78, -144.96], atol=0.2)
    np.testing.assert_allclose(isb.force_magnitude_N[k], [945.44, 1068.62, 1113.40], atol=0.01)
    np.testing.assert_allclose(isb.grf_N[k], [-74.86586, 1121.812], atol=1e-4)
    # heel strike: no ground force before sample 3001, contact from it on
    assert np.all(isb.grf_N[:3000] == 0.0)
    assert isb.grf_N[3001, 1] > 0.0
    # rigid segments: lengths are constant (simulated model)
    for a, b in (("hip_m", "knee_m"), ("knee_m", "ankle_m"), ("ankle_m", "toe_m")):
        L = np.linalg.norm(getattr(isb, a) - getattr(isb, b), axis=1)
        assert L.std() < 1e-6 and 0.1 < L.mean() < 0.5
    assert io.ISB_SEGMENTS["thigh"]["mass_kg"] == 6.85
    assert io.ISB_SEGMENTS["foot"]["com_fraction"] == 0.0


def _write_isb(folder, n=10, kin_cols=8, frc_rows=None):
    folder.mkdir()
    rng = np.random.default_rng(0)
    np.savetxt(folder / "all.kin", rng.standard_normal((n, kin_cols)))
    np.savetxt(folder / "all.frc", rng.standard_normal((frc_rows or n, 3)))
    np.savetxt(folder / "all.mom", rng.standard_normal((n, 3)))
    np.savetxt(folder / "all.fmg", rng.standard_normal((n, 3)))
    return folder


def test_isb_malformed_files(tmp_path):
    with pytest.raises(ValueError, match=r"all\.kin.*expected 8 columns"):
        io.read_isb_benchmark(_write_isb(tmp_path / "a", kin_cols=7))
    with pytest.raises(ValueError, match="differ in length"):
        io.read_isb_benchmark(_write_isb(tmp_path / "b", frc_rows=9))
    c = _write_isb(tmp_path / "c")
    (c / "all.mom").write_text("1 2 3\n4 x 6\n")
    with pytest.raises(ValueError, match=r"all\.mom, line 2: non-numeric"):
        io.read_isb_benchmark(c)
    d = _write_isb(tmp_path / "d")
    (d / "all.fmg").unlink()
    with pytest.raises(FileNotFoundError, match="all.fmg"):
        io.read_isb_benchmark(d)
    ok = io.read_isb_benchmark(_write_isb(tmp_path / "e"))
    assert ok.n_samples == 10


# ----------------------------------------------------------------------------- Winter


def test_winter_table_a1():
    w = io.read_winter_table_a1()
    assert w.n_frames == 106 and w.rate_hz == 69.9  # PROVENANCE
    assert w.names == list(io.WINTER_MARKERS)
    for n in w.names:
        assert w[n].shape == (106, 2)
    # first row of the file, cm -> m
    np.testing.assert_allclose(w["rib"][0], [0.4698, 1.0441], atol=1e-12)
    np.testing.assert_allclose(w["toe"][-1], [2.8777, 0.0452], atol=1e-12)
    np.testing.assert_allclose(w.time_s[1], 0.014)
    assert w.missing() == {}
    w.require_complete()


def test_winter_filtered_is_metres_and_close_to_raw():
    """PROVENANCE: the filtered file is in m; mean difference ~0, RMS difference 2-5 mm."""
    raw = io.read_winter_table_a1()
    f = io.read_winter_filtered()
    assert f.n_frames == raw.n_frames
    np.testing.assert_allclose(f["hip"][0], [0.4494103, 0.7891239], atol=1e-9)
    for n in raw.names:
        d = f[n] - raw[n]
        rms = np.sqrt(np.mean(d**2))
        assert 1e-3 < rms < 6e-3, (n, rms)
        assert np.abs(d.mean()) < 2e-3, n


def test_winter_malformed(tmp_path):
    p = tmp_path / "a1.txt"
    p.write_text("'FRAME' 'TIME' 'X'\n'N' 'S'\n1 0 1\n")
    with pytest.raises(ValueError, match="not Winter's Table A.1"):
        io.read_winter_table_a1(p)
    src = external_dir("winter_appendix_a", "WinterTableA1.txt").read_text().splitlines()
    p.write_text("\n".join(src[:5] + [src[5] + " 7"] + src[6:]) + "\n")
    with pytest.raises(ValueError, match="line 6: expected 18 columns"):
        io.read_winter_table_a1(p)
    with pytest.raises(FileNotFoundError):
        io.read_winter_table_a1(tmp_path / "none.txt")


# ----------------------------------------------------------------------------- C3D


@pytest.fixture(scope="module")
def raw_c3d():
    return io.read_c3d(external_dir(C3D_DIR, "c3dorg_sample03_gait-raw.c3d"))


def test_c3d_raw_sample(raw_c3d):
    """PROVENANCE: 27 markers at 50 Hz, 142 frames; 30 analog channels at 800 Hz."""
    c = raw_c3d
    assert c.points.n_frames == 142 and c.points.rate_hz == 50.0
    assert len(c.points.names) == 27 and "RKNE" in c.points.names
    assert c.analog_rate_hz == 800.0 and c.analog.shape == (142 * 16, 30)
    assert c.point_units == "mm"
    # metres: a lab of a few metres, feet near the floor
    finite = np.concatenate([v[np.all(np.isfinite(v), axis=1)] for v in c.points.markers.values()])
    assert np.abs(finite).max() < 5.0 and np.abs(finite).max() > 0.5
    assert list(c.force_platform["TYPE"]) == [2, 2]
    assert c.force_platform["CORNERS"].shape == (2, 4, 3)
    np.testing.assert_allclose(np.diff(c.points.time_s), 0.02)


def test_c3d_missing_markers_reported(raw_c3d):
    """NaN gaps are reported with frames, and require_complete raises naming marker and frames."""
    pts = raw_c3d.points
    gaps = pts.missing()
    assert gaps["RKNE"] == [(130, 141)]
    assert np.all(np.isnan(pts["RKNE"][130:]))
    assert np.all(np.isfinite(pts["RKNE"][:130]))
    with pytest.raises(ValueError, match=r"'RKNE' \(frames 130-141; 12 missing\)"):
        pts.require_complete(["RKNE", "SACR"])
    pts.require_complete(["RKNE"], frames=slice(0, 130))  # complete before the gap
    with pytest.raises(ValueError, match="not in"):
        pts.require_complete(["NOPE"])
    with pytest.raises(ValueError, match="marker 'NOPE' not in"):
        pts["NOPE"]
    w = pts.weights(["RKNE"])
    assert w.sum() == 130 and w[130:].sum() == 0


def test_c3d_type4_plates_and_units():
    """PROVENANCE: bmc_Gait.c3d, 33 markers at 100 Hz, 487 frames, 2 TYPE-4 plates, 1000 Hz."""
    c = io.read_c3d(external_dir(C3D_DIR, "bmc_Gait.c3d"))
    assert c.points.n_frames == 487 and c.points.rate_hz == 100.0
    assert c.analog_rate_hz == 1000.0 and c.analog.shape[1] == 28
    assert list(c.force_platform["TYPE"]) == [4, 4]
    assert c.force_platform["CAL_MATRIX"].shape == (2, 6, 6)
    assert c.analog_units[c.analog_labels.index("F1Z")] == "N"
    assert c.analog_channel("F1Z").shape == (487 * 10,)
    with pytest.raises(ValueError, match="analog channel 'F9Z'"):
        c.analog_channel("F9Z")


def test_c3d_bad_file(tmp_path):
    p = tmp_path / "bad.c3d"
    p.write_bytes(b"this is not a c3d file" * 40)
    with pytest.raises(ValueError, match="not a readable C3D file"):
        io.read_c3d(p)
    with pytest.raises(FileNotFoundError):
        io.read_c3d(tmp_path / "none.c3d")


def test_c3d_empty_short_and_damaged_header_are_value_errors(tmp_path):
    # regression: an empty or short file raised struct.error, a flipped parameter byte
    # IndexError, from inside the c3d package
    src = external_dir("gait_c3d_samples", "c3dorg_sample03_gait-raw.c3d").read_bytes()
    p = tmp_path / "damaged.c3d"
    for data, match in (
        (b"", r"damaged.c3d: not a readable C3D file \(0 bytes"),
        (src[:100], r"damaged.c3d: not a readable C3D file \(100 bytes"),
        (src[:700], r"damaged.c3d: not a readable C3D file at byte \d+ of 700"),
    ):
        p.write_bytes(data)
        with pytest.raises(ValueError, match=match):
            io.read_c3d(p)
    rng = np.random.default_rng(8)
    for _ in range(30):  # flipped bytes in the header and parameter section
        b = bytearray(src)
        for i in rng.integers(0, 512, size=4):
            b[i] ^= 1 << int(rng.integers(0, 8))
        p.write_bytes(bytes(b))
        try:
            io.read_c3d(p, length_points=False)
        except ValueError as e:
            assert "damaged.c3d" in str(e)
