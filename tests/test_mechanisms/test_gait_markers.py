"""Conventional gait model constructions (gait_chain.markers), plate series, Zeni events."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxkin.mechanisms.gait_chain import events, markers, plates
from tests.helpers import check_jit_vmap

TOL64 = 1e-12
TOL32 = 2e-5  # m, float32 round-off on metre-scale coordinates
# Davis (1991) for L = 0.9 m (both legs), inter-ASIS 0.25 m, 14 mm marker: by hand in mm,
# C = 0.115*900 - 15.3 = 88.2, x_dis = 0.1288*900 - 48.56 = 67.36, r = 7:
# X = 88.2 cos(.5) sin(.314) - 74.36 cos(.314), Y = 125 - 88.2 sin(.5),
# Z = -88.2 cos(.5) cos(.314) - 74.36 sin(.314)
DAVIS_EXAMPLE_MM = (-46.81, 82.71, -96.60)
DAVIS_EXAMPLE_TOL_MM = 0.02  # the hand values are rounded to 0.01 mm
# Davis and Harrington on an adult pelvis: published comparisons report HJC estimates within
# about 1-3 cm of each other (Harrington et al. 2007); a loose plausibility bound
DAVIS_VS_HARRINGTON_M = 0.035


def _chord_case(rng, n):
    P = rng.normal(size=(n, 3)) * 0.05 + np.array([0.0, 0.08, 0.9])
    L = rng.normal(size=(n, 3)) * 0.02 + np.array([0.0, 0.15, 0.5])
    W = rng.normal(size=(n, 3)) * 0.02 + np.array([0.05, 0.2, 0.7])
    d = rng.uniform(0.04, 0.08, size=n)
    return P, W, L, d


@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
def test_chord_geometry(dtype):
    """|J - L| = delta, right angle at J, J in the plane P W L, on the side away from W."""
    P, W, L, d = (jnp.asarray(x, dtype) for x in _chord_case(np.random.default_rng(0), 16))
    J = np.asarray(markers.chord_joint_centre(P, W, L, d), float)
    P, W, L, d = (np.asarray(x, float) for x in (P, W, L, d))
    tol = TOL64 if dtype == jnp.float64 else TOL32
    np.testing.assert_allclose(np.linalg.norm(J - L, axis=1), d, atol=tol)
    np.testing.assert_allclose(np.sum((J - L) * (P - J), axis=1), 0.0, atol=tol)
    vol = np.einsum("ij,ij->i", np.cross(P - L, W - L), J - L)
    np.testing.assert_allclose(vol, 0.0, atol=tol)
    # away from the wand: (J - L) and (W - L) on opposite sides of the line L-P
    u = (P - L) / np.linalg.norm(P - L, axis=1, keepdims=True)
    side = lambda x: x - np.sum(x * u, axis=1, keepdims=True) * u  # noqa: E731
    assert np.all(np.sum(side(J - L) * side(W - L), axis=1) < 0)


def test_chord_jit_vmap():
    P, W, L, d = (jnp.asarray(x) for x in _chord_case(np.random.default_rng(1), 4))
    check_jit_vmap(markers.chord_joint_centre, (P, W, L, d), (0, 0, 0, 0))


def _pelvis_markers(R=None, o=None):
    # a pelvis in its own frame: ASIS at y = +-0.125, sacrum 0.16 m behind, 0.02 m higher
    lasi, rasi, sacr = np.array([0, 0.125, 0]), np.array([0, -0.125, 0]), np.array([-0.16, 0, 0.02])
    R = np.eye(3) if R is None else R
    o = np.zeros(3) if o is None else o
    return [o + R @ p for p in (lasi, rasi, sacr)]


def test_davis_hand_example_and_symmetry():
    lasi, rasi, sacr = _pelvis_markers()
    R = markers.pelvis_axes(lasi, rasi, sacr)
    O = markers.pelvis_origin(lasi, rasi)
    # the sacrum 0.02 m higher tilts the plane: the frame is the markers' own frame turned
    # about y; test the regression in the pelvis frame
    legs = jnp.array([0.9, 0.9])
    HL = markers.hip_joint_centre_davis(R, O, legs, 0.25, 0.007, "left")
    HR = markers.hip_joint_centre_davis(R, O, legs, 0.25, 0.007, "right")
    loc_L = np.asarray(R).T @ (np.asarray(HL) - np.asarray(O))
    loc_R = np.asarray(R).T @ (np.asarray(HR) - np.asarray(O))
    np.testing.assert_allclose(1e3 * loc_L, DAVIS_EXAMPLE_MM, atol=DAVIS_EXAMPLE_TOL_MM)
    np.testing.assert_allclose(loc_R, loc_L * np.array([1, -1, 1]), atol=TOL64)


def test_hjc_rigid_motion_invariance_and_harrington():
    """Moving the pelvis rigidly moves the HJC with it (both regressions)."""
    rng = np.random.default_rng(3)
    A = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    A = A * np.sign(np.linalg.det(A))
    t = rng.normal(size=3)
    m0 = _pelvis_markers()
    m1 = _pelvis_markers(A, t)
    legs = jnp.array([0.88, 0.92])
    for side in ("left", "right"):
        h = []
        for lasi, rasi, sacr in (m0, m1):
            R = markers.pelvis_axes(lasi, rasi, sacr)
            O = markers.pelvis_origin(lasi, rasi)
            h.append(
                (
                    np.asarray(markers.hip_joint_centre_davis(R, O, legs, 0.25, 0.007, side)),
                    np.asarray(markers.hip_joint_centre_harrington(R, O, 0.25, 0.16, side)),
                )
            )
        for k in range(2):
            np.testing.assert_allclose(h[1][k], A @ h[0][k] + t, atol=1e-12)
        assert np.linalg.norm(h[0][0] - h[0][1]) < DAVIS_VS_HARRINGTON_M


def test_pelvis_axes_orthonormal_vmapped():
    rng = np.random.default_rng(4)
    m = [np.stack([p + rng.normal(size=3) * 0.01 for _ in range(5)]) for p in _pelvis_markers()]
    R = check_jit_vmap(markers.pelvis_axes, tuple(jnp.asarray(x) for x in m), (0, 0, 0))
    for Rk in np.asarray(R):
        np.testing.assert_allclose(Rk.T @ Rk, np.eye(3), atol=1e-12)
        assert np.linalg.det(Rk) == pytest.approx(1.0, abs=1e-12)


def test_knee_and_ankle_wrappers():
    P, W, L, _ = _chord_case(np.random.default_rng(5), 3)
    K = markers.knee_joint_centre(P, W, L, 0.1, 0.007)
    np.testing.assert_allclose(np.linalg.norm(np.asarray(K) - L, axis=1), 0.057, atol=TOL64)
    A = markers.ankle_joint_centre(P, W, L, 0.07, 0.007)
    np.testing.assert_allclose(np.linalg.norm(np.asarray(A) - L, axis=1), 0.042, atol=TOL64)


# ----------------------------------------------------------------------------- subject


def test_subject_fallbacks_recorded():
    s = markers.subject_measures({"mass_kg": 70.0}, marker_leg_length=(0.9, 0.92))
    assert s.leg_length_m == (0.9, 0.92) and s.mass_kg == 70.0
    assert s.height_m == pytest.approx(0.91 / markers.LEG_LENGTH_FRAC)
    assert s.knee_width_m[0] == pytest.approx(markers.KNEE_WIDTH_FRAC * s.height_m)
    assert s.marker_diameter_m == markers.DEFAULT_MARKER_DIAMETER
    assert {"height_m", "left_knee_width_m", "marker_diameter_m"} <= set(s.estimated)
    s2 = markers.subject_measures({"height_m": 1.8}, marker_diameter_from_file=0.025)
    assert s2.leg_length_m[1] == pytest.approx(markers.LEG_LENGTH_FRAC * 1.8)
    assert s2.marker_diameter_m == 0.025 and s2.mass_kg is None


def test_subject_file_errors(tmp_path):
    good = tmp_path / "s.toml"
    good.write_text("mass_kg = 72.0\nheight_m = 1.78\nleft_knee_width_m = 0.105\n")
    assert markers.read_subject_toml(good) == {
        "mass_kg": 72.0,
        "height_m": 1.78,
        "left_knee_width_m": 0.105,
    }
    bad = tmp_path / "b.toml"
    bad.write_text("mass_kg = 72.0\nknee_wdth = 0.1\n")
    with pytest.raises(ValueError, match="knee_wdth"):
        markers.read_subject_toml(bad)
    neg = tmp_path / "n.toml"
    neg.write_text("left_ankle_width_m = -0.07\n")
    with pytest.raises(ValueError, match="left_ankle_width_m must be a positive"):
        markers.read_subject_toml(neg)
    with pytest.raises(ValueError, match="right_knee_width_m must be a positive"):
        markers.subject_measures({"height_m": 1.7, "right_knee_width_m": -0.1})
    with pytest.raises(ValueError, match="height_m or a leg length"):
        markers.subject_measures({})


# ----------------------------------------------------------------------------- events, plates


def test_zeni_events_sinusoid():
    """heel - sacrum = 0.3 sin(2 pi t): maxima (strikes) at t = 0.25 + k; toe lags by 0.1 s."""
    t = np.arange(0, 3.0, 0.01)
    sac = 1.2 * t
    heel = sac + 0.3 * np.sin(2 * np.pi * t)
    toe = sac + 0.3 * np.sin(2 * np.pi * (t - 0.1))
    fs, fo = events.zeni_events(t, heel, toe, sac)
    np.testing.assert_allclose(fs, [0.25, 1.25, 2.25], atol=1e-3)
    np.testing.assert_allclose(fo, [0.85, 1.85, 2.85], atol=1e-3)
    heel[120:130] = np.nan  # a gap drops the extremum inside it, nothing else
    fs2, _ = events.zeni_events(t, heel, toe, sac)
    np.testing.assert_allclose(fs2, [0.25, 2.25], atol=1e-3)


def test_plate_series_round_trip_and_threshold():
    rng = np.random.default_rng(6)
    T = 8
    grf = np.column_stack(
        [rng.normal(size=T) * 50, rng.normal(size=T) * 20, 300 + 400 * rng.random(T)]
    )
    grf[:2, 2] = 5.0  # below the threshold
    cop = np.column_stack([rng.random(T) * 0.4, rng.random(T) * 0.3, np.zeros(T)])
    Tz = rng.normal(size=T)
    O, s = np.array([0.2, 0.15, -0.04]), 0.04  # plate z up, origin 4 cm below the floor
    F, M = jax.vmap(lambda g, c, m: plates.ground_to_plate(g, c, m, O, None, s))(grf, cop, Tz)
    g2, c2, T2, on = plates.plate_series_to_ground(F, M, O, None, s, 20.0)
    np.testing.assert_array_equal(np.asarray(on), [False, False] + [True] * (T - 2))
    np.testing.assert_allclose(np.asarray(g2), grf, atol=1e-10)
    np.testing.assert_allclose(np.asarray(c2)[2:], cop[2:], atol=1e-10)
    np.testing.assert_allclose(np.asarray(T2)[2:], Tz[2:], atol=1e-10)
    np.testing.assert_array_equal(np.asarray(c2)[:2], 0.0)  # no COP at light load
    with pytest.raises(ValueError, match="F_p must have shape"):
        plates.plate_series_to_ground(F[0], M[0])
