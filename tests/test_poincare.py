"""Known-answer tests for analysis.poincare (numpy/scipy only, no MuJoCo)."""

import math
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicHermiteSpline

from analysis.sections import Section, accel_estimate, arrays, hermite_eval, poincaresos, stroboscopic
from analysis.validate import ParameterError

# ----------------------------------------------------------------------------- linear forced oscillator

ZETA, OMEGA, BIG_OMEGA, FORCE = 0.2, 1.3, 1.0, 0.7
T_FORCE = 2 * math.pi / BIG_OMEGA


def _linear_rhs(t, y):
    x, v = y
    return [v, -2 * ZETA * OMEGA * v - OMEGA**2 * x + FORCE * math.cos(BIG_OMEGA * t)]


def _linear_fixed_point():
    """Closed-form steady state x = A cos(Omega t - phi) sampled at t = k T."""
    amp = FORCE / math.hypot(OMEGA**2 - BIG_OMEGA**2, 2 * ZETA * OMEGA * BIG_OMEGA)
    phi = math.atan2(2 * ZETA * OMEGA * BIG_OMEGA, OMEGA**2 - BIG_OMEGA**2)
    return amp * math.cos(phi), amp * BIG_OMEGA * math.sin(phi)


def _simulate(t_eval):
    sol = solve_ivp(_linear_rhs, (0.0, t_eval[-1]), [0.3, -0.2], method="DOP853", t_eval=t_eval,
                    rtol=1e-11, atol=1e-13)
    assert sol.success
    return sol.t, sol.y[0], sol.y[1]


T_TRANSIENT = 80.0  # exp(-zeta*omega*80) = 9e-10


def test_linear_oscillator_fixed_point_interpolated():
    # samples every 0.037 (not commensurate with T = 2 pi), with jitter: interpolation path only
    rng = np.random.default_rng(1)
    t = np.arange(0.0, 25 * T_FORCE + 1.0, 0.037)
    t[1:-1] += rng.uniform(-0.01, 0.01, t.size - 2)
    t, x, v = _simulate(t)
    sec = stroboscopic(t, x, v, T_FORCE, t_start=T_TRANSIENT)
    x_star, v_star = _linear_fixed_point()
    assert len(sec) >= 2
    np.testing.assert_allclose(sec.t, sec.k * T_FORCE, rtol=0, atol=1e-12)
    assert sec.t[0] >= T_TRANSIENT and sec.t[-1] <= t[-1]
    assert np.min(np.abs(sec.t[:, None] - t[None, :])) > 1e-6  # no sample fell on an instant
    err = max(np.abs(sec.x[:, 0] - x_star).max(), np.abs(sec.v[:, 0] - v_star).max())
    assert err < 1e-6, err


def test_linear_oscillator_fixed_point_aligned_exact():
    t = np.arange(0, 25 * 50 + 1) * (T_FORCE / 50)  # every 50th sample is a strobe instant
    t, x, v = _simulate(t)
    sec = stroboscopic(t, x, v, T_FORCE, t_start=T_TRANSIENT)
    idx = sec.k * 50
    # exact path: the samples themselves, bit for bit
    assert np.array_equal(sec.x[:, 0], x[idx]) and np.array_equal(sec.v[:, 0], v[idx])
    x_star, v_star = _linear_fixed_point()
    assert np.abs(sec.x[:, 0] - x_star).max() < 1e-6
    assert np.abs(sec.v[:, 0] - v_star).max() < 1e-6


def test_strobe_tolerance_absorbs_clock_roundoff():
    # a clock built by repeated additions drifts by round-off; samples still count as exact
    dt = 0.01
    t = np.cumsum(np.full(2001, dt)) - dt
    x = np.sin(t)
    v = np.cos(t)
    sec = stroboscopic(t, x, v, 1.0)
    assert np.array_equal(sec.x[:, 0], x[sec.k * 100])
    # and an explicit atol = 0 forces interpolation, which agrees to round-off
    sec0 = stroboscopic(t, x, v, 1.0, atol=0.0)
    np.testing.assert_allclose(sec0.x[:, 0], np.sin(sec0.t), atol=1e-12)


# ----------------------------------------------------------------------------- period-2 and quasi-periodic


def test_period_two_signal_alternates_between_two_points():
    om = 1.7
    t = np.arange(0.0, 40 * 2 * math.pi / om, 0.041)
    x = np.cos(om * t) + 0.3 * np.cos(om * t / 2)
    v = -om * np.sin(om * t) - 0.15 * om * np.sin(om * t / 2)
    sec = stroboscopic(t, x, v, 2 * math.pi / om)
    even = sec.k % 2 == 0
    assert even.sum() >= 10 and (~even).sum() >= 10
    assert np.abs(sec.x[even, 0] - 1.3).max() < 1e-6
    assert np.abs(sec.x[~even, 0] - 0.7).max() < 1e-6
    assert np.abs(sec.v[:, 0]).max() < 1e-6


def test_quasi_periodic_points_on_invariant_curve():
    # x = cos t + cos(sqrt2 t); strobe at 2 pi: x_k = 1 + cos(phi_k), v_k = -sqrt2 sin(phi_k),
    # phi_k = 2 pi sqrt2 k: points on the ellipse (x - 1)^2 + (v / sqrt2)^2 = 1, dense on it
    r2 = math.sqrt(2.0)
    t = np.arange(0.0, 200 * 2 * math.pi, 0.05)
    x = np.cos(t) + np.cos(r2 * t)
    v = -np.sin(t) - r2 * np.sin(r2 * t)
    sec = stroboscopic(t, x, v, 2 * math.pi)
    xs, vs = sec.x[:, 0], sec.v[:, 0]
    phi = 2 * math.pi * r2 * sec.k
    assert np.abs(xs - (1 + np.cos(phi))).max() < 1e-6
    assert np.abs(vs - (-r2 * np.sin(phi))).max() < 1e-6
    assert np.abs((xs - 1) ** 2 + (vs / r2) ** 2 - 1).max() < 2e-6
    # not periodic: the points spread all around the curve
    ang = np.sort(np.mod(np.arctan2(-vs / r2, xs - 1), 2 * math.pi))
    assert np.diff(np.r_[ang, ang[0] + 2 * math.pi]).max() < 0.2


# ----------------------------------------------------------------------------- hyperplane sections


def test_velocity_zero_crossings_are_n_pi_over_omega():
    om = 1.3
    h = 0.1  # ~48 samples per period
    t = np.arange(0.0123, 60.0, h)
    x = np.c_[np.cos(om * t), np.sin(om * t)]
    v = np.c_[-om * np.sin(om * t), om * np.cos(om * t)]
    both = poincaresos(t, x, v, 0, 0.0, 0, of="v")
    n = np.round(both.t * om / math.pi)
    assert np.array_equal(n, np.arange(1, n.size + 1))  # every one, none twice
    assert np.abs(both.t - n * math.pi / om).max() < 1e-6
    assert np.all(both.v[:, 0] == 0.0)
    assert np.abs(both.x[:, 0] - np.cos(n * math.pi)).max() < 1e-6  # interpolated other coordinates
    assert np.abs(both.x[:, 1]).max() < 1e-6
    assert np.abs(both.v[:, 1] - om * np.cos(n * math.pi)).max() < 1e-6
    assert np.all((t[both.k] < both.t) & (both.t <= t[both.k + 1]))
    # direction: v = -om sin(om t) goes down through 0 at even n (maxima of x), up at odd n
    down = poincaresos(t, x, v, 0, 0.0, -1, of="v")
    up = poincaresos(t, x, v, 0, 0.0, +1, of="v")
    assert np.all(np.round(down.t * om / math.pi) % 2 == 0)
    assert np.all(np.round(up.t * om / math.pi) % 2 == 1)
    assert len(up) + len(down) == len(both)
    assert np.all(down.x[:, 0] > 0.99)


def test_velocity_interpolation_beats_derivative_of_position_cubic():
    # documents why v gets its own cubic: the derivative of the position cubic is O(h^3)
    om, h = 1.3, 0.05
    t = np.arange(0.0123, 60.0, h)
    x, v = np.cos(om * t)[:, None], (-om * np.sin(om * t))[:, None]
    err_ours = np.abs(poincaresos(t, x, v, 0, of="v").t % (math.pi / om)).max()
    spl = CubicHermiteSpline(t, x[:, 0], v[:, 0]).derivative()
    roots = spl.solve(0.0, extrapolate=False)
    err_deriv = np.abs((roots + 0.5 * math.pi / om) % (math.pi / om) - 0.5 * math.pi / om).max()
    err_ours = min(err_ours, math.pi / om - err_ours)
    assert err_ours < 1e-8 and err_deriv > 100 * err_ours


def test_position_crossings_and_level():
    om = 0.9
    t = np.linspace(0.0, 50.0, 900)
    x, v = np.cos(om * t)[:, None], (-om * np.sin(om * t))[:, None]
    sec = poincaresos(t, x, v, 0, level=0.5, direction=+1)
    # cos(om t) = 0.5 going up: om t = 2 pi m - pi/3
    m = np.round((om * sec.t + math.pi / 3) / (2 * math.pi))
    assert np.abs(sec.t - (2 * math.pi * m - math.pi / 3) / om).max() < 1e-6
    assert np.all(sec.x[:, 0] == 0.5) and np.all(sec.v[:, 0] > 0)


def test_hermite_matches_scipy_and_accel_is_fourth_order():
    rng = np.random.default_rng(0)
    t = np.unique(np.sort(rng.uniform(0.0, 20.0, 400)))
    x = np.c_[np.cos(t), np.sin(2 * t)]
    v = np.c_[-np.sin(t), 2 * np.cos(2 * t)]
    tq = np.array([0.5, 3.3, 7.7, 19.0])
    i = np.searchsorted(t, tq) - 1
    xs, _ = hermite_eval(t, x, v, i, (tq - t[i]) / (t[i + 1] - t[i]))
    np.testing.assert_allclose(xs, CubicHermiteSpline(t, x, v, axis=0)(tq), atol=1e-14)
    errs = []
    for h in (0.1, 0.05):
        tt = np.arange(0.0, 10.0, h)
        a = accel_estimate(tt, np.cos(tt)[:, None], -np.sin(tt)[:, None], np.arange(tt.size))
        errs.append(np.abs(a[:, 0] + np.cos(tt)).max())
    assert errs[1] < errs[0] / 12  # ~16 for 4th order (ends included)


def test_never_crossed_level_raises_with_range():
    t = np.linspace(0, 10, 200)
    x, v = np.cos(t), -np.sin(t)
    with pytest.raises(ValueError, match=r"never crosses level 2\.0.*range"):
        poincaresos(t, x, v, 0, level=2.0)
    with pytest.raises(ValueError, match="never crosses"):
        poincaresos(t, np.ones_like(t), np.zeros_like(t), 0, level=1.0)
    # crossed, but never in the requested direction: empty section
    tt = np.linspace(0, 3, 100)
    sec = poincaresos(tt, np.cos(tt), -np.sin(tt), 0, 0.0, +1)
    assert len(sec) == 0 and sec.x.shape == (0, 1)


# ----------------------------------------------------------------------------- trajectory objects


def test_trajectory_objects_through_arrays():
    t = np.arange(0.0, 30.0, 0.02)
    q = np.stack([np.cos(t + i) for i in range(7)], axis=1)
    qdot = np.stack([-np.sin(t + i) for i in range(7)], axis=1)
    traj = SimpleNamespace(t=t, q=q, qdot=qdot)
    a = stroboscopic(*arrays(traj), 2 * math.pi, 0.5, t_start=1.0)
    b = stroboscopic(t, q, qdot, 2 * math.pi, 0.5, t_start=1.0)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.t, b.t)
    assert a.x.shape[1] == 7 and isinstance(a, Section)
    s1 = poincaresos(*arrays(traj), 3, 0.0, -1, of="v")
    s2 = poincaresos(t, q, qdot, 3, 0.0, -1, of="v")
    assert np.array_equal(s1.t, s2.t) and s1.t.size > 0
    # a Section is itself a (t, x, v) object
    dense = Section(t=t, x=q, v=qdot, k=np.arange(t.size))
    assert np.array_equal(poincaresos(*arrays(dense), 0, 0.0, 0).t, poincaresos(t, q, qdot, 0, 0.0, 0).t)
    with pytest.raises(ParameterError, match="traj must be a trajectory with attributes .*neither"):
        arrays(SimpleNamespace(t=t, q=q))
    with pytest.raises(TypeError):
        stroboscopic(traj, 2 * math.pi)  # the section functions take arrays only


# ----------------------------------------------------------------------------- bad input


def test_bad_input_raises_value_error():
    t = np.linspace(0, 10, 101)
    x, v = np.sin(t), np.cos(t)
    with pytest.raises(ParameterError, match=r"x must be of shape \(N, d\) with N = len\(t\) = 101, got \(100, 1\)"):
        stroboscopic(t, x[:-1], v[:-1], 1.0)
    with pytest.raises(ParameterError, match=r"v must be of the same shape as x \(101, 1\), got \(100, 1\)"):
        stroboscopic(t, x, v[:-1], 1.0)
    bad_t = t.copy()
    bad_t[50] = bad_t[48]
    with pytest.raises(ValueError, match="strictly increasing"):
        stroboscopic(bad_t, x, v, 1.0)
    with pytest.raises(ValueError, match="strictly increasing"):
        poincaresos(bad_t, x, v, 0)
    for p in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="period must be a finite number > 0"):
            stroboscopic(t, x, v, p)
    with pytest.raises(ValueError, match="no strobe instant"):
        stroboscopic(t, x, v, 1.0, t0=20.5, t_start=9.99)
    with pytest.raises(ValueError, match="t_start must be <="):
        stroboscopic(t, x, v, 1.0, t_start=11.0)
    with pytest.raises(ValueError, match="atol"):
        stroboscopic(t, x, v, 1.0, atol=-1.0)
    xx = np.c_[x, x, x]
    for c in (3, -1, 1.0, True, None):
        with pytest.raises(ValueError, match=r"coord must be an integer in \[0, 2\]"):
            poincaresos(t, xx, xx, c)
    with pytest.raises(ValueError, match="direction must be"):
        poincaresos(t, x, v, 0, 0.0, 2)
    with pytest.raises(ValueError, match="of must be 'x' or 'v'"):
        poincaresos(t, x, v, 0, of="a")
    with pytest.raises(ValueError, match="finite"):
        stroboscopic(t, np.where(t > 5, np.nan, x), v, 1.0)
    with pytest.raises(ValueError, match="at least 2"):
        stroboscopic(t[:1], x[:1], v[:1], 1.0)
