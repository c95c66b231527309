"""Tests of jaxkin.smoothing: natural smoothing splines (spec gait_chain 4) and the Butterworth equivalent."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.signal
from scipy.interpolate import make_smoothing_spline

from jaxkin import smoothing as sm
from tests.helpers import TraceCounter
from tests.reference.smoothing_numpy import natural_smoothing_spline

# two exact solvers of the same SPD system (banded Cholesky vs scipy / dense LU) in float64, on
# well-scaled problems (p' <= 1e4): round-off times the condition number, with margin
TOL_SPLINE = 1e-9
# spec 13.8: the quintic's gain at fc is 0.500 +- 0.005 on a long 120 Hz sinusoid
TOL_GAIN = 0.005
# interior derivative recovery of a band-limited signal (1.5 Hz and 0.7 Hz at fc = 6 Hz):
# the spline's attenuation is (f/fc)^6 < 2.5e-4, so relative errors stay below 1e-3
TOL_DERIV_REL = 1e-3
# float32 vs float64 at 120 Hz / 6 Hz (p' ~ 1e3): the normal equations lose ~eps32 * p' * 100
# (module docstring), i.e. ~1e-3 of the values and more for each derivative; interior only
TOL_F32 = (3e-3, 1e-2, 4e-2)
# spline vs Butterworth equivalent: same asymptotic gain, different exact transfer functions;
# on a 1 + 2 Hz signal at fc = 6 Hz both pass it to within ~1e-3 of its amplitude
TOL_SPLINE_VS_BW = 5e-3

# every call is jitted (eager dispatch of the many small ops is slow); one test checks jit == eager
_smooth = jax.jit(sm.smooth, static_argnames=("order", "cutoff_definition"))
_operators = jax.jit(sm.smoothing_operators, static_argnames=("order", "cutoff_definition"))


def _grid(n, fs):
    return np.arange(n) / fs


# ----------------------------------------------------------------------------- reference agreement


@pytest.mark.parametrize("uniform", [True, False])
def test_cubic_equals_scipy_smoothing_spline(uniform, rng):
    """m = 2 is the standard natural cubic smoothing spline (spec 4.3, 13.8)."""
    n = 40
    t = np.linspace(0.0, 2.0, n)
    if not uniform:
        t = t + np.concatenate([[0.0], rng.uniform(-0.3, 0.3, n - 2), [0.0]]) * (t[1] - t[0])
    y = np.sin(3 * t) + 0.1 * rng.standard_normal(n)
    lam = 1e-3
    ref = make_smoothing_spline(t, y, lam=lam)
    out = _smooth(t, y, p=lam, order=3)
    for d in range(3):
        scale = np.abs(ref(t, d)).max()
        np.testing.assert_allclose(out[d], ref(t, d), atol=TOL_SPLINE * scale, err_msg=f"d={d}")


def test_against_dense_reference(rng):
    """Quintic: banded JAX solver == dense SciPy-BSpline oracle (values, 1st, 2nd derivatives), 2 channels."""
    n = 50
    # non-uniform but not degenerate: a jittered grid (spacing 0.4 .. 1.6 of the mean)
    t = (np.arange(n) + np.concatenate([[0.0], rng.uniform(-0.3, 0.3, n - 2), [0.0]])) / (n - 1)
    y = np.stack([np.cos(4 * t), t**3 - t], axis=1) + 0.05 * rng.standard_normal((n, 2))
    p = 1e-7
    ref = natural_smoothing_spline(t, y, p, m=3)
    out = _smooth(t, y, p=p)
    for d in range(3):
        scale = np.abs(ref(t, d)).max()
        np.testing.assert_allclose(out[d], ref(t, d), atol=TOL_SPLINE * scale, err_msg=f"d={d}")


def test_natural_end_conditions_and_t_eval(rng):
    """Quintic: s''' = s'''' = 0 at both ends (spec 4.1); smooth(t_eval=...) evaluates the same fit."""
    t = np.linspace(0.0, 1.0, 40)
    y = np.sin(7 * t) + 0.1 * rng.standard_normal(40)

    @jax.jit
    def derivs(t, y):
        fit = sm.spline_fit(t, y, 1e-7, order=5)
        x = jnp.concatenate([t[:1], t[-1:]])
        mid = 0.5 * (t[1:] + t[:-1])  # e.g. plate samples between camera frames (spec 4.6)
        return (
            sm.spline_evaluate(fit, x, nder=4),
            sm.spline_evaluate(fit, t, nder=4),
            sm.smooth(t, y, p=1e-7, t_eval=mid),
            sm.spline_evaluate(fit, mid, 2),
            sm.smooth(t, y, p=1e-7),
        )

    ends, allv, via_smooth, via_fit, on_grid = derivs(t, y)
    scale3 = np.abs(allv[3]).max()
    scale4 = np.abs(allv[4]).max()
    np.testing.assert_allclose(ends[3], 0.0, atol=1e-9 * scale3)
    np.testing.assert_allclose(ends[4], 0.0, atol=1e-9 * scale4)
    assert scale3 > 1.0  # s''' is not zero everywhere (the check can fail)
    for d in range(3):
        np.testing.assert_allclose(via_smooth[d], via_fit[d], atol=1e-12 * np.abs(via_fit[d]).max())
        np.testing.assert_allclose(on_grid[d], allv[d], atol=1e-12 * np.abs(allv[d]).max())


def test_polynomials_below_degree_m_are_reproduced():
    """Polynomials of degree < m are in the penalty's null space: reproduced exactly with derivatives."""
    t = _grid(240, 120.0)
    y = 0.3 + 1.2 * t - 0.7 * t**2
    ys, yd, ydd = _smooth(t, y, 6.0)
    np.testing.assert_allclose(ys, y, atol=1e-9)
    np.testing.assert_allclose(yd, 1.2 - 1.4 * t, atol=1e-8)
    np.testing.assert_allclose(ydd, -1.4, atol=1e-7)


# ----------------------------------------------------------------------------- cut-off map and gain


def test_cutoff_map_spec_value():
    """Spec 4.2: fc = 6 Hz, T = 1/120 s, m = 3 gives p = 4.180e-8 s^5; half-power factor 1.158."""
    p = sm.smoothing_parameter(6.0, 1 / 120, order=5)
    np.testing.assert_allclose(p, 4.180e-8, rtol=1e-3)
    np.testing.assert_allclose(p, 1.0 / ((1 / 120) * (2 * np.pi * 6.0) ** 6), rtol=1e-12)
    np.testing.assert_allclose(sm.cutoff_frequency(p, 1 / 120, order=5), 6.0, rtol=1e-12)
    ph = sm.smoothing_parameter(6.0, 1 / 120, order=5, cutoff_definition="half_power")
    # w0 = 1.158 * 2 pi fc for m = 3  =>  p scales by 1.158^-6
    np.testing.assert_allclose((p / ph) ** (1 / 6), (np.sqrt(2) - 1) ** (-1 / 6), rtol=1e-12)
    np.testing.assert_allclose((np.sqrt(2) - 1) ** (-1 / 6), 1.158, atol=5e-4)
    for cd in sm.CUTOFF_DEFINITIONS:
        pc = sm.smoothing_parameter(4.0, 0.01, order=3, cutoff_definition=cd)
        np.testing.assert_allclose(
            sm.cutoff_frequency(pc, 0.01, order=3, cutoff_definition=cd), 4.0, rtol=1e-12
        )


@pytest.mark.parametrize(
    "cutoff_definition, gain_at_fc", [("half_amplitude", 0.5), ("half_power", 1 / np.sqrt(2))]
)
def test_gain_on_long_sinusoid(cutoff_definition, gain_at_fc):
    """Spec 13.8: gain 1/(1 + (f/6)^6) on a long 120 Hz sinusoid; 0.500 +- 0.005 at 6 Hz."""
    fs, n = 120.0, 1200
    t = _grid(n, fs)
    inner = slice(300, 900)  # 2.5 s away from the ends (spec 4.5)
    freqs = np.array([3.0, 6.0, 9.0])
    y = np.sin(2 * np.pi * freqs[None, :] * t[:, None])
    p = sm.smoothing_parameter(6.0, 1 / fs, 5, cutoff_definition)
    ys = np.asarray(_smooth(t, y, p=p)[0])
    gain = np.sqrt(np.mean(ys[inner] ** 2, axis=0) / np.mean(y[inner] ** 2, axis=0))
    expect = np.asarray(sm.transfer_function(freqs, 6.0, 5, cutoff_definition))
    np.testing.assert_allclose(gain, expect, atol=TOL_GAIN)
    assert abs(gain[1] - gain_at_fc) < TOL_GAIN


def test_derivatives_of_analytic_signal_in_interior():
    """Velocity and acceleration of a smooth signal are recovered away from the ends (spec 13.8)."""
    fs = 120.0
    t = _grid(240, fs)
    w1, w2 = 2 * np.pi * 1.5, 2 * np.pi * 0.7
    y = np.sin(w1 * t) + 0.3 * np.cos(w2 * t)
    yd = w1 * np.cos(w1 * t) - 0.3 * w2 * np.sin(w2 * t)
    ydd = -(w1**2) * np.sin(w1 * t) - 0.3 * w2**2 * np.cos(w2 * t)
    ys, yds, ydds = (np.asarray(a) for a in _smooth(t, y, 6.0))
    inner = (t > 0.3) & (t < t[-1] - 0.3)
    for got, want in ((ys, y), (yds, yd), (ydds, ydd)):
        scale = np.abs(want).max()
        assert np.abs(got[inner] - want[inner]).max() < TOL_DERIV_REL * scale
    # spec 4.5: the ends are worse (this is why the cycle must sit inside the record)
    ends = ~inner
    assert np.abs(ydds[ends] - ydd[ends]).max() > np.abs(ydds[inner] - ydd[inner]).max()


def test_operators_match_smooth(rng):
    """S_d @ y == smooth(t, y)[d] (spec 4.3's precomputed linear maps)."""
    t = _grid(30, 100.0)
    y = rng.standard_normal((30, 30))  # C = 30, the shape of the operators' identity
    S = _operators(t, 8.0)
    out = _smooth(t, y, 8.0)
    for d in range(3):
        np.testing.assert_allclose(S[d] @ y, out[d], atol=1e-9 * np.abs(out[d]).max())


def test_zero_weight_ignores_sample_and_bridges_nan():
    """A zero-weight sample (a gap, NaN) does not influence the fit; NaN with weight propagates."""
    t = _grid(240, 120.0)
    y = np.sin(2 * np.pi * t)
    w = np.ones(240)
    w[100:110] = 0.0
    y3 = np.stack([y, y, y], axis=1)
    y3[100:110, 0] = np.nan  # a gap
    y3[100:110, 1] = 100.0  # garbage with zero weight
    a = [np.asarray(v) for v in _smooth(t, y3, 6.0, w=w)]
    for d in range(3):
        assert np.all(np.isfinite(a[d]))
        np.testing.assert_allclose(a[d][:, 0], a[d][:, 1], atol=1e-12 * np.abs(a[d]).max())
    # the bridged values are close to the truth (a smooth 1 Hz signal)
    assert np.abs(a[0][100:110, 0] - y[100:110]).max() < 0.01
    # with full weight a NaN is not silently replaced: it propagates
    c = _smooth(t, y3, 6.0, w=np.ones(240))
    assert np.isnan(np.asarray(c[0])[:, 0]).any()


# ----------------------------------------------------------------------------- Butterworth


def test_butterworth_coefficients_match_scipy():
    for fc, fs, N in ((6.0, 120.0, 3), (10.0, 1000.0, 2), (6.0, 69.9, 4)):
        b, a = sm.butterworth_coefficients(fc, fs, N)
        b_ref, a_ref = scipy.signal.butter(N, fc / (fs / 2))
        np.testing.assert_allclose(b, b_ref, rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(a, a_ref, rtol=1e-10, atol=1e-14)


def test_butterworth_filtfilt_matches_scipy(rng):
    y = np.cumsum(rng.standard_normal((300, 2)), axis=0)
    pad = 40
    out = jax.jit(lambda y: sm.butterworth_filtfilt(y, 6.0, 120.0, 3, pad=pad))(y)
    b, a = scipy.signal.butter(3, 6.0 / 60.0)
    ref = scipy.signal.filtfilt(b, a, y, axis=0, padtype="odd", padlen=pad)
    np.testing.assert_allclose(out, ref, atol=1e-9 * np.abs(ref).max())


def test_butterworth_equivalent_gain_and_agreement():
    """Spec 4.4: third-order zero-lag Butterworth has gain 1/2 at fc and tracks the quintic spline."""
    fs, n = 120.0, 1200
    t = _grid(n, fs)
    inner = slice(300, 900)
    y6 = np.sin(2 * np.pi * 6.0 * t)
    # band-limited signal: both smoothers agree in value and derivatives (interior)
    yb = np.sin(2 * np.pi * 1.0 * t) + 0.5 * np.sin(2 * np.pi * 2.0 * t + 0.3)
    y = np.stack([y6, yb, yb], axis=1)
    bw = [np.asarray(v) for v in jax.jit(lambda y: sm.butterworth_smooth(t, y, 6.0, order=3))(y)]
    gain = np.sqrt(np.mean(bw[0][inner, 0] ** 2) / np.mean(y6[inner] ** 2))
    assert abs(gain - 0.5) < TOL_GAIN
    p = sm.smoothing_parameter(6.0, 1 / fs, 5)
    a = [np.asarray(v) for v in _smooth(t, y, p=p)]
    for d in range(3):
        scale = np.abs(a[d][inner, 1]).max()
        assert np.abs(a[d][inner, 1] - bw[d][inner, 1]).max() < TOL_SPLINE_VS_BW * scale, d


# ----------------------------------------------------------------------------- transforms


def test_vmap_over_channels_one_trace(rng):
    """vmap over channels == loop == the (T, C) call; one trace for new data and a new cut-off."""
    t = _grid(24, 100.0)
    Y = np.cumsum(rng.standard_normal((3, 24)), axis=1) * 0.1  # (B, T)
    counter = TraceCounter(lambda t, y, fc: sm.smooth(t, y, fc))
    batched = jax.jit(jax.vmap(counter, in_axes=(None, 0, None)))
    out = batched(t, Y, 8.0)
    other = batched(t, Y + 1.0, 9.0)
    assert counter.count == 1
    assert not np.allclose(other[0], out[0])
    multi = _smooth(t, Y.T, 8.0)  # channels as columns
    for d in range(3):
        np.testing.assert_allclose(np.asarray(out[d]).T, multi[d], atol=1e-10)
        for k in range(3):
            np.testing.assert_allclose(out[d][k], _smooth(t, Y[k], 8.0)[d], atol=1e-10)


@pytest.mark.slow  # eager dispatch of the smoother's many small ops costs ~10-30 s of compiling
def test_jit_equals_eager(rng):
    t = _grid(24, 100.0)
    y = np.cumsum(rng.standard_normal(24)) * 0.1
    eager = sm.smooth(t, y, 8.0)
    jitted = _smooth(t, y, 8.0)
    for d in range(3):
        np.testing.assert_allclose(jitted[d], eager[d], atol=1e-10)


def test_float32():
    t = _grid(240, 120.0)
    y = np.sin(2 * np.pi * 1.3 * t) + 0.2 * t
    ref = _smooth(t, y, 6.0)
    out = _smooth(jnp.asarray(t, jnp.float32), jnp.asarray(y, jnp.float32), 6.0)
    inner = slice(24, -24)
    for d in range(3):
        assert out[d].dtype == jnp.float32
        scale = np.abs(np.asarray(ref[d])).max()
        np.testing.assert_allclose(
            np.asarray(out[d], float)[inner], np.asarray(ref[d])[inner], atol=TOL_F32[d] * scale
        )


def test_gradients_wrt_data_and_cutoff(rng):
    """The smoother is linear in y (grad = column sums of S_0) and differentiable in fc."""
    t = _grid(30, 100.0)
    y = rng.standard_normal(30)

    def f(y, fc):
        ys, _, ydd = sm.smooth(t, y, fc)
        return jnp.stack([jnp.sum(ys), jnp.sum(ydd**2)])

    jac = jax.jit(jax.jacrev(f, argnums=(0, 1)))
    g_y, g_fc = jac(y, 8.0)
    S0 = _operators(t, 8.0)[0]
    np.testing.assert_allclose(g_y[0], np.asarray(S0).sum(axis=0), atol=1e-10)
    fj = jax.jit(f)
    h = 1e-5
    fd = (fj(y, 8.0 + h)[1] - fj(y, 8.0 - h)[1]) / (2 * h)
    np.testing.assert_allclose(g_fc[1], fd, rtol=1e-5)


# ----------------------------------------------------------------------------- bad inputs


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"order": 4}, "order"),
        ({"order": 1}, "order"),
        ({"fc_hz": -1.0}, "fc_hz"),
        ({"fc_hz": 0.0}, "fc_hz"),
        ({"cutoff_definition": "3dB"}, "cutoff_definition"),
        ({"w": np.ones(5)}, "w"),
    ],
)
def test_bad_parameters_raise(kwargs, name):
    t = _grid(20, 100.0)
    with pytest.raises(ValueError, match=name):
        sm.smooth(t, np.sin(t), **kwargs)


def test_bad_shapes_raise():
    t = _grid(20, 100.0)
    with pytest.raises(ValueError, match="y must"):
        sm.smooth(t, np.zeros(19))
    with pytest.raises(ValueError, match="t must"):
        sm.smooth(np.zeros((20, 1)), np.zeros(20))
    with pytest.raises(ValueError, match="at least 6 samples"):
        sm.smooth(t[:5], np.zeros(5))
    with pytest.raises(ValueError, match="nder"):
        sm.spline_evaluate({"m": 3}, t, nder=6)
    with pytest.raises(ValueError, match="fc_hz"):
        sm.butterworth_coefficients(70.0, 120.0)
    with pytest.raises(ValueError, match="order"):
        sm.butterworth_coefficients(6.0, 120.0, order=0)
    with pytest.raises(ValueError, match="dt"):
        sm.smoothing_parameter(6.0, -0.01)
