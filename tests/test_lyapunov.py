"""Tests of analysis.lyapunov against systems with known exponents.

Reference values
----------------
Lorenz (10, 28, 8/3): (0.906, 0, -14.572) 1/s, sum = -(sigma + 1 + beta) = -13.667
Henon (1.4, 0.3):     (0.4192, -1.6232) per iteration, sum = ln 0.3 exactly
Ueda-Duffing x'' + 0.05 x' + x^3 = 7.5 cos t: lambda1 = 0.105 1/(unit time)
                      (own 10000-period QR run: 0.1046 +- 0.0013),
                      sum = -0.05 exactly (trace of the (x, v) Jacobian)
Damped linear oscillator: both exponents = -zeta*omega_n exactly.

Tolerances are stated at each assertion; statistical ones are >= ~4 standard
errors of the run length used (measured stderr quoted), systematic ones are
the measured integrator error times a safety factor.
"""
import math

import numpy as np
import pytest
from scipy.linalg import expm

from analysis.exponents import (
    BITS_PER_NAT,
    LyapunovResult,
    SpectrumResult,
    lyapunov,
    lyapunovspectrum,
    to_bits,
    to_nats,
)

# --------------------------------------------------------------------------
# test systems
# --------------------------------------------------------------------------
SIG, RHO, BETA = 10.0, 28.0, 8.0 / 3.0
LORENZ_SUM = -(SIG + 1.0 + BETA)


def _lorenz_f(X):
    a, b, c = X
    return np.array([SIG * (b - a), a * (RHO - c) - b, a * b - BETA * c])


def _lorenz_A(X):
    a, b, c = X
    return np.array([[-SIG, SIG, 0.0], [RHO - c, -1.0, -a], [b, a, -BETA]])


def lorenz_tangent_step(h, sub=1):
    """RK4 on the state and the variational equation Phi' = A(x) Phi together.

    One call advances dt = h*sub; J is the exact Jacobian of the RK4 map.
    """

    def tstep(x):
        X = np.array(x, dtype=float)
        P = np.eye(3)
        for _ in range(sub):
            k1, K1 = _lorenz_f(X), _lorenz_A(X) @ P
            X2, P2 = X + 0.5 * h * k1, P + 0.5 * h * K1
            k2, K2 = _lorenz_f(X2), _lorenz_A(X2) @ P2
            X3, P3 = X + 0.5 * h * k2, P + 0.5 * h * K2
            k3, K3 = _lorenz_f(X3), _lorenz_A(X3) @ P3
            X4, P4 = X + h * k3, P + h * K3
            k4, K4 = _lorenz_f(X4), _lorenz_A(X4) @ P4
            X = X + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            P = P + h / 6 * (K1 + 2 * K2 + 2 * K3 + K4)
        return X, P

    return tstep


HA, HB = 1.4, 0.3


def henon_tangent(x):
    return (np.array([1.0 - HA * x[0] ** 2 + x[1], HB * x[0]]),
            np.array([[-2.0 * HA * x[0], 1.0], [HB, 0.0]]))


def henon_step(X):
    return np.stack([1.0 - HA * X[:, 0] ** 2 + X[:, 1], HB * X[:, 0]], axis=1)


UK, UB = 0.05, 7.5
T_FORCE = 2.0 * np.pi


def ueda_step(nsub=100):
    """One forcing period of x'' + k x' + x^3 = B cos t by fixed RK4, vectorised over rows."""
    h = T_FORCE / nsub
    ts = h * np.arange(nsub)

    def step(X):
        assert X.ndim == 2 and X.shape[1] == 2
        x, v = X[:, 0].copy(), X[:, 1].copy()
        for t in ts:
            c0, c1, c2 = UB * np.cos(t), UB * np.cos(t + 0.5 * h), UB * np.cos(t + h)
            a1, b1 = v, c0 - UK * v - x ** 3
            x2, v2 = x + 0.5 * h * a1, v + 0.5 * h * b1
            a2, b2 = v2, c1 - UK * v2 - x2 ** 3
            x3, v3 = x + 0.5 * h * a2, v + 0.5 * h * b2
            a3, b3 = v3, c1 - UK * v3 - x3 ** 3
            x4, v4 = x + h * a3, v + h * b3
            a4, b4 = v4, c2 - UK * v4 - x4 ** 3
            x = x + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
            v = v + h / 6 * (b1 + 2 * b2 + 2 * b3 + b4)
        return np.stack([x, v], axis=1)

    return step


def ueda_tangent_step(nsub=100):
    """One forcing period of state + variational equation (RK4 on the 6-vector)."""
    h = T_FORCE / nsub
    ts = h * np.arange(nsub)

    def f(t, s):
        x, v, p11, p12, p21, p22 = s
        j = -3.0 * x * x
        return np.array([v, UB * np.cos(t) - UK * v - x ** 3,
                         p21, p22, j * p11 - UK * p21, j * p12 - UK * p22])

    def tstep(xv):
        s = np.array([xv[0], xv[1], 1.0, 0.0, 0.0, 1.0])
        for t in ts:
            k1 = f(t, s)
            k2 = f(t + h / 2, s + h / 2 * k1)
            k3 = f(t + h / 2, s + h / 2 * k2)
            k4 = f(t + h, s + h * k3)
            s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return s[:2], s[2:].reshape(2, 2)

    return tstep


def damped_linear_map(zeta=0.1, omega=1.0, Omega=1.3, F=1.0):
    """Exact one-forcing-period map of x'' + 2 zeta omega x' + omega^2 x = F cos(Omega t)."""
    A = np.array([[0.0, 1.0], [-omega ** 2, -2.0 * zeta * omega]])
    T = 2.0 * np.pi / Omega
    Phi = expm(A * T)
    G = F / (omega ** 2 - Omega ** 2 + 2j * zeta * omega * Omega)
    xp = np.array([G.real, (1j * Omega * G).real])  # steady state at t = 0 mod T
    return Phi, xp, T


# --------------------------------------------------------------------------
# units
# --------------------------------------------------------------------------
def test_unit_conversions():
    assert BITS_PER_NAT == pytest.approx(1.0 / math.log(2.0), rel=1e-15)
    assert to_bits(math.log(2.0)) == pytest.approx(1.0, rel=1e-15)
    assert to_nats(1.0) == pytest.approx(math.log(2.0), rel=1e-15)
    np.testing.assert_allclose(to_nats(to_bits(np.array([0.3, -2.0]))), [0.3, -2.0], rtol=1e-15)


# --------------------------------------------------------------------------
# QR spectrum
# --------------------------------------------------------------------------
def test_lorenz_spectrum():
    # T = 500 time units after a 20-unit transient; measured stderr ~0.013 (l1),
    # 0.006 (l2), 0.008 (l3).  Tolerances: l1 +-0.05 (~4 sigma), |l2| < 0.05,
    # l3 +-0.3 (the reference -14.572 = sum - 0.906).
    r = lyapunovspectrum(lorenz_tangent_step(0.01), [1.0, 1.0, 20.0], 0.01, 50_000,
                         transient=2000)
    assert isinstance(r, SpectrumResult) and r.ok
    l1, l2, l3 = r.exponents
    assert abs(l1 - 0.906) < 0.05
    assert abs(l2) < 0.05
    assert abs(l3 - (-14.572)) < 0.3
    assert np.all(np.diff(r.exponents) < 0)  # sorted descending
    np.testing.assert_allclose(r.exponents_bits, r.exponents * BITS_PER_NAT, rtol=1e-14)
    assert np.all(r.stderr < 0.03)
    assert r.running.shape == (50_000, 3)
    np.testing.assert_allclose(r.running[-1], r.exponents, rtol=1e-12)
    assert "nats" in r.units and "bits" in r.units
    # the sum is the average of log|det J| per unit time; for the RK4 map it
    # equals the trace -(sigma+1+beta) up to the O(h^4) integrator error
    # (measured 7.5e-6 relative at h = 0.01)
    assert r.sum == pytest.approx(LORENZ_SUM, rel=2e-5)


def test_lorenz_sum_rule_integrator_order():
    # Sum rule: sum of exponents = <tr J_flow> = -(sigma+1+beta) exactly for
    # the flow.  For the discrete RK4 map it holds up to the integrator error,
    # which is systematic (not statistical), so a short run suffices.  At
    # h = 0.005 the measured relative error is ~5e-7 -> tolerance 1e-6; and
    # halving h must reduce the error by ~2^4 = 16 (RK4 order; accept 10-25).
    errs = []
    for h, sub in [(0.01, 1), (0.005, 2)]:
        r = lyapunovspectrum(lorenz_tangent_step(h, sub), [1.0, 1.0, 20.0], 0.01, 1000,
                             transient=100)
        errs.append(abs(r.sum / LORENZ_SUM - 1.0))
    assert errs[1] < 1e-6
    assert 10 < errs[0] / errs[1] < 25


def test_henon_spectrum():
    # 30000 iterations: measured stderr ~0.0016 -> tolerance 0.01 (~6 sigma).
    r = lyapunovspectrum(henon_tangent, [0.1, 0.1], 1.0, 30_000, transient=1000)
    assert r.ok
    assert r.exponents[0] == pytest.approx(0.4192, abs=0.01)
    assert r.exponents[1] == pytest.approx(-1.6232, abs=0.01)
    # det J = -b exactly, so the sum is ln(0.3) up to round-off accumulated over
    # 3e4 QR steps (~1e-15 each)
    assert r.sum == pytest.approx(math.log(HB), rel=1e-9)
    # k = 1 gives the same leading exponent
    r1 = lyapunovspectrum(henon_tangent, [0.1, 0.1], 1.0, 30_000, k=1, transient=1000)
    assert r1.exponents.shape == (1,)
    assert r1.exponents[0] == pytest.approx(r.exponents[0], rel=1e-10)


def test_henon_two_trajectory():
    r = lyapunov(henon_step, [0.1, 0.1], 1.0, 30_000, transient=1000, rng=1)
    assert isinstance(r, LyapunovResult) and r.ok and r.reason == ""
    assert r.lambda1 == pytest.approx(0.4192, abs=0.01)
    assert r.lambda1_bits == pytest.approx(r.lambda1 / math.log(2.0), rel=1e-14)
    assert 0 < r.stderr < 0.005
    assert r.running.shape == r.times.shape == (30_000,)
    assert r.running[-1] == pytest.approx(r.lambda1, rel=1e-12)
    # renormalising every 2 iterations (separation 1e-8 * e^(0.84)) gives the same
    r2 = lyapunov(henon_step, [0.1, 0.1], 1.0, 30_000, transient=1000, renorm_every=2, rng=1)
    assert r2.lambda1 == pytest.approx(0.4192, abs=0.01)
    assert r2.running.shape == (15_000,)


# --------------------------------------------------------------------------
# forced Ueda-Duffing oscillator (the forced, explicit-time analogue of the car)
# --------------------------------------------------------------------------
def test_ueda_two_trajectory():
    # 1000 forcing periods, RK4 with 100 steps/period (h = 0.063).  Measured
    # 0.105 +- 0.003; a 10000-period run at 200 steps/period gives 0.10.
    # Tolerance 0.10 +- 0.02 (statistics ~4 sigma + RK4 bias).
    r = lyapunov(ueda_step(100), [2.5, 0.0], T_FORCE, 1000, transient=50)
    assert r.ok
    assert r.lambda1 == pytest.approx(0.10, abs=0.02)
    assert r.stderr < 0.01
    assert r.dt == T_FORCE and r.n == 1000


def test_ueda_spectrum_and_sum():
    r = lyapunovspectrum(ueda_tangent_step(100), [2.5, 0.0], T_FORCE, 1000, transient=50)
    assert r.ok and r.exponents.shape == (2,)
    assert r.exponents[0] == pytest.approx(0.10, abs=0.02)  # as in the two-trajectory test
    # For the forced system with explicit time there is no zero exponent: the
    # 2 exponents of (x, v) sum to the trace -k = -0.05.  RK4 error per period
    # at 100 steps: measured |sum + 0.05| = 3.3e-5 -> tolerance 1e-4.
    assert r.sum == pytest.approx(-UK, abs=1e-4)


def test_ueda_sum_rule_fine_steps():
    # With 200 RK4 steps per period the trace rule holds to ~1e-6 (measured
    # 9e-7); systematic, so 50 periods suffice.  Tolerance 5e-6.
    r = lyapunovspectrum(ueda_tangent_step(200), [2.5, 0.0], T_FORCE, 50, transient=10,
                         n_segments=5)
    assert r.sum == pytest.approx(-UK, abs=5e-6)


@pytest.mark.slow
def test_ueda_long_consistency():
    # 4000 periods at 200 RK4 steps/period (stderr ~0.002 each): both methods
    # agree with each other within 4 combined standard errors and lie in
    # 0.105 +- 0.01 (reference: 10000 periods, QR, 200 steps/period ->
    # 0.1046 +- 0.0013).
    r2 = lyapunov(ueda_step(200), [2.5, 0.0], T_FORCE, 4000, transient=50)
    rs = lyapunovspectrum(ueda_tangent_step(200), [2.5, 0.0], T_FORCE, 4000, transient=50)
    assert abs(r2.lambda1 - rs.exponents[0]) < 4 * math.hypot(r2.stderr, rs.stderr[0])
    assert r2.lambda1 == pytest.approx(0.105, abs=0.01)
    assert rs.exponents[0] == pytest.approx(0.105, abs=0.01)
    assert rs.sum == pytest.approx(-UK, abs=5e-6)


# --------------------------------------------------------------------------
# stable periodic response: lambda1 < 0
# --------------------------------------------------------------------------
def test_damped_linear_oscillator_negative_exponent():
    zeta, omega = 0.1, 1.0
    Phi, xp, T = damped_linear_map(zeta, omega)

    def step(X):
        return (X - xp) @ Phi.T + xp

    def tstep(x):
        return (Phi @ (x - xp) + xp, Phi)

    exact = -zeta * omega
    r = lyapunov(step, [1.0, 0.0], T, 400, transient=10)
    assert r.lambda1 < 0
    # Underdamped: the separation decays as e^(-zeta omega t) times a bounded
    # oscillating factor, so the finite-time error is O(1/t) ~ 1e-3 over
    # t = 400 T = 1933: tolerance 2 %.
    assert r.lambda1 == pytest.approx(exact, rel=0.02)
    s = lyapunovspectrum(tstep, [1.0, 0.0], T, 400, transient=10)
    np.testing.assert_allclose(s.exponents, [exact, exact], rtol=0.02)
    # det Phi = exp(-2 zeta omega T) exactly
    assert s.sum == pytest.approx(2 * exact, rel=1e-10)


# --------------------------------------------------------------------------
# degenerate input
# --------------------------------------------------------------------------
def test_lyapunov_parameter_errors():
    with pytest.raises(ValueError, match="d0"):
        lyapunov(henon_step, [0.1, 0.1], 1.0, 100, d0=0.0)
    with pytest.raises(ValueError, match="d0"):
        lyapunov(henon_step, [0.1, 0.1], 1.0, 100, d0=0.5)  # > 1e-2 * scale
    with pytest.raises(ValueError, match="n too small"):
        lyapunov(henon_step, [0.1, 0.1], 1.0, 5, n_segments=10)
    with pytest.raises(ValueError, match="renorm_every"):
        lyapunov(henon_step, [0.1, 0.1], 1.0, 101, renorm_every=2)
    with pytest.raises(ValueError, match="dt"):
        lyapunov(henon_step, [0.1, 0.1], -1.0, 100)
    with pytest.raises(ValueError, match="x0"):
        lyapunov(henon_step, [np.nan, 0.1], 1.0, 100)
    with pytest.raises(ValueError, match="shape"):
        lyapunov(lambda X: X[0], [0.1, 0.1], 1.0, 100)
    with pytest.raises(ValueError, match="n too small"):
        lyapunovspectrum(henon_tangent, [0.1, 0.1], 1.0, 5)
    with pytest.raises(ValueError, match="k must"):
        lyapunovspectrum(henon_tangent, [0.1, 0.1], 1.0, 100, k=3)


def test_lyapunov_underflow_returns_nan_with_reason():
    # a superstable map collapses both trajectories onto one point
    r = lyapunov(lambda X: np.zeros_like(X), [0.3, 0.2], 1.0, 100)
    assert math.isnan(r.lambda1) and math.isnan(r.lambda1_bits) and not r.ok
    assert "underflow" in r.reason
    # strong contraction with infrequent renormalisation: 1e-8 * 1e-200^2 -> 0
    r = lyapunov(lambda X: 1e-200 * X, [0.3, 0.2], 1.0, 100, renorm_every=2)
    assert math.isnan(r.lambda1) and "underflow" in r.reason
    s = lyapunovspectrum(lambda x: (0 * x, np.zeros((2, 2))), [0.3, 0.2], 1.0, 100)
    assert np.all(np.isnan(s.exponents)) and "underflow" in s.reason and not s.ok


def test_lyapunov_overflow_returns_nan_with_reason():
    def blowup(X):
        with np.errstate(over="ignore", invalid="ignore"):
            return X ** 2 + 1.0

    # x -> x^2 + 1 grows so that d0 = 1e-8 is lost below the state's
    # floating-point resolution before the state overflows
    r = lyapunov(blowup, [2.0, 1.0], 1.0, 100)
    assert math.isnan(r.lambda1) and "resolution" in r.reason and "divergence" in r.reason

    def explode(X):
        with np.errstate(over="ignore", invalid="ignore"):
            return np.exp(X)  # 2 -> 7.4 -> 1618 -> inf

    r = lyapunov(explode, [2.0, 1.0], 1.0, 100)
    assert math.isnan(r.lambda1) and "overflow" in r.reason
    assert r.running.shape == (2,)  # two valid intervals before the overflow

    def tblow(x):
        with np.errstate(over="ignore", invalid="ignore"):
            return x ** 2 + 1.0, np.diag(2 * x)

    s = lyapunovspectrum(tblow, [2.0, 1.0], 1.0, 100)
    assert np.all(np.isnan(s.exponents)) and "overflow" in s.reason
