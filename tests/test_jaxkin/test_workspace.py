"""Workspace sampling (jaxkin.workspace): volumes and projections of shapes with known sizes,
tilt-and-torsion angles, orientation workspaces of known cones, and the pantograph device."""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxkin import spatial
from jaxkin import workspace as ws
from jaxkin.mechanisms import pantograph_haptic as ph

DEG = np.pi / 180
# angle round trips through atan2 / arctan2(hypot): float64 round-off
TOL_ANGLE = 1e-12


def _ball(p, R, c, r):
    return jnp.sum((p - c) ** 2) < r * r


def _cylinder(p, R, r, z_hi):
    return (p[0] ** 2 + p[1] ** 2 < r * r) & (p[2] >= 0) & (p[2] < z_hi)


def _cone(p, R, tilt_max, torsion_max):
    phi, theta, sigma = ws.matrix_to_tilt_torsion(R)
    return (theta <= tilt_max) & (jnp.abs(sigma) <= torsion_max)


def test_grid_axes_and_errors():
    np.testing.assert_allclose(ws.grid_axes(-0.3, 0.3, 0.1), np.linspace(-0.3, 0.3, 7), atol=1e-15)
    assert 0.0 in ws.grid_axes(-0.3, 0.3, 0.005)
    with pytest.raises(ValueError, match="h"):
        ws.grid_axes(0, 1, 0.0)
    with pytest.raises(ValueError, match="P must"):
        ws.evaluate(_ball, np.zeros((4, 2)), np.eye(3), jnp.zeros(3), 0.1)
    with pytest.raises(ValueError, match="R must"):
        ws.evaluate(_ball, np.zeros((4, 3)), np.eye(4), jnp.zeros(3), 0.1)
    with pytest.raises(ValueError, match="box"):
        ws.constant_orientation_workspace(_ball, jnp.zeros(3), 0.1, box=((0, 1), (0, 1)))
    with pytest.raises(ValueError, match="sigma_step"):
        ws.orientation_workspace(_cone, np.zeros(3), 0.1, 0.1, sigma_step=0.0)


def test_evaluate_equals_loop_and_pads_chunks():
    rng = np.random.default_rng(0)
    P = rng.uniform(-1, 1, (37, 3))
    c = jnp.array([0.1, 0.0, -0.2])
    out = ws.evaluate(_ball, P, np.eye(3), c, 0.7, chunk=16)
    ref = np.linalg.norm(P - np.asarray(c), axis=1) < 0.7
    np.testing.assert_array_equal(out, ref)


def test_cow_volume_of_a_ball_and_box_enlargement():
    r = 0.1
    # box too small on the +z side: the sampler must grow it
    cow = ws.constant_orientation_workspace(
        _ball,
        jnp.array([0.0, 0.0, 0.12]),
        r,
        h=0.005,
        box=((-0.15, 0.15), (-0.15, 0.15), (0.0, 0.15)),
    )
    assert not cow.touches_box
    # grid-count volume of a ball: relative error O(h / r) ~ a few percent at most
    assert abs(cow.volume - 4 / 3 * np.pi * r**3) < 0.03 * 4 / 3 * np.pi * r**3
    assert cow.points.shape == (int(cow.mask.sum()), 3)


def test_projection_measures_of_a_cylinder():
    r = 0.1
    cow = ws.constant_orientation_workspace(
        _cylinder, r, 0.2, h=0.005, box=((-0.2, 0.2), (-0.2, 0.2), (0.0, 0.3))
    )
    pm = ws.projection_measures(cow)
    assert abs(pm["area_m2"] - np.pi * r * r) < 0.03 * np.pi * r * r
    assert abs(pm["x_extent_m"] - 2 * r) <= 0.005 + 1e-12
    assert abs(pm["disc_diameter_m"] - 2 * r) <= 2 * 0.005 + 1e-12
    np.testing.assert_array_equal(cow.slice_at(0.1), cow.mask.any(axis=2))
    np.testing.assert_allclose(cow.volume, cow.mask.sum() * 0.005**3)


def test_tilt_torsion_round_trip_and_approach_vector():
    rng = np.random.default_rng(1)
    for _ in range(20):
        phi, theta, sigma = rng.uniform(-np.pi, np.pi), rng.uniform(0.05, 3.0), rng.uniform(-3, 3)
        R = ws.tilt_torsion_matrix(phi, theta, sigma)
        np.testing.assert_allclose(
            R[:, 2],
            [np.cos(phi) * np.sin(theta), np.sin(phi) * np.sin(theta), np.cos(theta)],
            atol=TOL_ANGLE,
        )
        back = ws.matrix_to_tilt_torsion(R)
        np.testing.assert_allclose(back, [phi, theta, sigma], atol=1e-10)
    # theta = 0: pure torsion about z
    ph0, th0, si0 = ws.matrix_to_tilt_torsion(spatial.rotz(0.7))
    np.testing.assert_allclose([ph0, th0, si0], [0.0, 0.0, 0.7], atol=TOL_ANGLE)


def test_orientation_workspace_of_a_cone():
    ow = ws.orientation_workspace(
        _cone,
        np.zeros(3),
        31 * DEG,
        25 * DEG,
        phi_step=30 * DEG,
        theta_step=2 * DEG,
        sigma_step=10 * DEG,
    )
    lo, hi = ow.capability()
    np.testing.assert_allclose([lo, hi], [30 * DEG, 30 * DEG], atol=TOL_ANGLE)
    assert ow.capability(sigma_zero=True)[0] == pytest.approx(30 * DEG)
    assert ow.mask.shape == (12, 46, 36)
    # torsion limit: at each tilt exactly the sigmas in [-25, 25] deg survive (5 samples)
    np.testing.assert_array_equal(ow.mask[:, 0, :].sum(axis=1), 5)


def test_tilt_reach_definition():
    proj = np.array([[True, True, False, True], [False, True, True, True], [True] * 4])
    np.testing.assert_allclose(
        ws.tilt_reach(proj, np.array([0.0, 1.0, 2.0, 3.0])), [1.0, np.nan, 3.0]
    )


def _feas(p, R, d):
    return ph.feasible(d, p, R)


def _feas_lim(p, R, d, lim):
    return ph.feasible(d, p, R, theta_lim=lim)


def test_pantograph_cow_converges_and_rrr_limit_shrinks_it():
    d = ph.Design.paper()
    v20 = ws.constant_orientation_workspace(_feas, d, h=0.02).volume
    v10 = ws.constant_orientation_workspace(_feas, d, h=0.01)
    lim = ws.constant_orientation_workspace(_feas_lim, d, 20 * DEG, h=0.01)
    # halving h changes the grid-count volume by a few percent only (about 8.9 L)
    assert abs(v20 - v10.volume) < 0.08 * v10.volume
    assert 7e-3 < v10.volume < 11e-3
    assert np.all(lim.mask <= v10.mask) and lim.volume < v10.volume
    # the reference pose lies inside
    p_ref, _, _ = ph.reference_pose(d)
    k = [
        int(np.argmin(np.abs(ax - float(p_ref[i]))))
        for i, ax in enumerate((v10.xs, v10.ys, v10.zs))
    ]
    assert v10.mask[k[0], k[1], k[2]]
