"""analysis.continuation: Newton shooting, Floquet multipliers, pseudo-arclength continuation,
bifurcation detection/location and branch switching at period doubling, on systems with known
answers. Each test states its tolerance; located values are compared with closed forms or
published values, never with the module's own output.

The ODE period maps are integrated here with their variational equations: classical RK4 (the
same stages applied to the state, the fundamental matrix and the parameter sensitivity, so that Jx
and Jp are the exact derivatives of the discrete map) or scipy's DOP853 at rtol = atol = 1e-12.
"""

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from analysis.continuation import (BRANCH_POINT, FOLD, NEIMARK_SACKER, PERIOD_DOUBLING, Branch,
                                   ContinuationPar, continuation, floquet, shoot, switch_period_doubling)
from analysis.validate import ParameterError


# --------------------------------------------------------------------------
# maps and period maps under test
# --------------------------------------------------------------------------
def logistic(x, r):
    return r * x * (1 - x), np.array([[r * (1 - 2 * x[0])]]), x * (1 - x)


def henon(b):
    def tangent(x, a):
        return (np.array([1 - a * x[0] ** 2 + x[1], b * x[0]]),
                np.array([[-2 * a * x[0], 1.0], [b, 0.0]]), np.array([-x[0] ** 2, 0.0]))
    return tangent


def delayed_logistic(x, a):
    """x_{n+1} = a x_n (1 - x_{n-1}) as the 2-D map (x_n, x_{n-1}) -> (x_{n+1}, x_n)."""
    return (np.array([a * x[0] * (1 - x[1]), x[0]]), np.array([[a * (1 - x[1]), -a * x[0]], [1.0, 0.0]]),
            np.array([x[0] * (1 - x[1]), 0.0]))


class Counted:
    """A tangent callable that counts its calls."""

    def __init__(self, tangent):
        self.tangent, self.calls = tangent, 0

    def __call__(self, x, p):
        self.calls += 1
        return self.tangent(x, p)


def rk4_tangent(f, fx, fp, duration, steps):
    """tangent(x, p) of `steps` RK4 steps over [0, duration] of x' = f(t, x, p), with the
    variational equations Z' = fx Z (+ fp in the last column) through the same stages."""
    h = duration / steps

    def tangent(x, p):
        n = len(x)
        X = np.array(x, float)
        Z = np.zeros((n, n + 1))
        Z[:, :n] = np.eye(n)

        def F(t, X, Z):
            dZ = fx(t, X, p) @ Z
            dZ[:, n] += fp(t, X, p)
            return f(t, X, p), dZ

        t = 0.0
        for _ in range(steps):
            k1, K1 = F(t, X, Z)
            k2, K2 = F(t + h / 2, X + h / 2 * k1, Z + h / 2 * K1)
            k3, K3 = F(t + h / 2, X + h / 2 * k2, Z + h / 2 * K2)
            k4, K4 = F(t + h, X + h * k3, Z + h * K3)
            X = X + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            Z = Z + h / 6 * (K1 + 2 * K2 + 2 * K3 + K4)
            t += h
        return X, Z[:, :n], Z[:, n]
    return tangent


def ivp_tangent(f, fx, fp, duration):
    """The same with scipy's DOP853, rtol = atol = 1e-12."""
    def tangent(x, p):
        n = len(x)

        def rhs(t, z):
            X, Z = z[:n], z[n:].reshape(n, n + 1)
            dZ = fx(t, X, p) @ Z
            dZ[:, n] += fp(t, X, p)
            return np.concatenate([f(t, X, p), dZ.ravel()])

        z0 = np.concatenate([x, np.hstack([np.eye(n), np.zeros((n, 1))]).ravel()])
        z = solve_ivp(rhs, (0.0, duration), z0, method="DOP853", rtol=1e-12, atol=1e-12).y[:, -1]
        Z = z[n:].reshape(n, n + 1)
        return z[:n], Z[:, :n], Z[:, n]
    return tangent


# --------------------------------------------------------------------------
# logistic map: PD at 3, branch switching, the Feigenbaum cascade
# --------------------------------------------------------------------------
def test_logistic_period_doubling_cascade_by_repeated_branch_switching():
    """PD of the fixed point at r = 3 (tol 1e-7); after switching, the period-2 branch's PD at
    1 + sqrt(6) (tol 1e-6), then 3.544090 and 3.564407 (tol 1e-5, the published cascade values
    r_3 = 3.5440903596, r_4 = 3.5644072661)."""
    br = continuation(logistic, [0.6], 2.5, 3.6, ds_max=0.02)
    assert br.ok and br.stop_reason == "p_stop" and br.values[-1] == 3.6
    assert [s.kind for s in br.special] == [PERIOD_DOUBLING]
    pd = br.special[0]
    assert abs(pd.value - 3.0) < 1e-7 and abs(pd.critical + 1) < 1e-6
    assert np.all(br.stable[br.values < 3.0 - 1e-6]) and not np.any(br.stable[br.values > 3.0 + 1e-6])
    # along the branch x = 1 - 1/r and mu = 2 - r (tol 1e-10: the corrector tolerance)
    assert np.max(np.abs(br.x[:, 0] - (1 - 1 / br.values))) < 1e-10
    assert np.max(np.abs(br.multipliers[:, 0] - (2 - br.values))) < 1e-9

    expected = [1 + math.sqrt(6), 3.544090, 3.564407]
    tols = [1e-6, 1e-5, 1e-5]
    for level, (target, tol) in enumerate(zip(expected, tols), start=1):
        k = 2 ** level
        br = switch_period_doubling(logistic, pd, 3.6, ds_max=0.02)
        assert br.ok and br.period == k and br.stop_reason == "p_stop" and br.origin is pd
        # a genuine period-k orbit: P^(k/2)(x) is far from x (tol: 100 x the Newton tolerance)
        x = br.x[0, 0]
        for _ in range(k // 2):
            x = br.values[0] * x * (1 - x)
        assert abs(x - br.x[0, 0]) > 1e-3
        pds = br.special_of(PERIOD_DOUBLING)
        assert len(pds) == 1, [(s.kind, s.value) for s in br.special]
        pd = pds[0]
        assert abs(pd.value - target) < tol, (k, pd.value, target)
        assert pd.period == k and abs(pd.critical + 1) < 1e-6
        assert br.stable[1] and not br.stable[-1]   # born stable, unstable beyond its PD


def test_logistic_transcritical_is_a_branch_point_not_a_fold():
    """The trivial fixed point x = 0 (mu = r) crosses the nontrivial one at r = 1: det(M - I)
    changes sign without a turn of dp/ds, so it is a branch point located at 1 (tol 1e-8)."""
    br = continuation(logistic, [0.0], 0.5, 1.5)
    assert [s.kind for s in br.special] == [BRANCH_POINT]
    assert abs(br.special[0].value - 1.0) < 1e-8 and not br.special[0].turns_back
    assert np.all(br.x == 0.0)


# --------------------------------------------------------------------------
# Henon map: PD at 3 (1 - b)^2 / 4, fold at -(1 - b)^2 / 4
# --------------------------------------------------------------------------
def test_henon_fixed_point_period_doubling():
    """b = 0.3: the fixed point period-doubles at a = 3(1 - b)^2/4 = 0.3675 (tol 1e-7); from a
    rough start (1.2, 0.36) at a = 0.1."""
    br = continuation(henon(0.3), [1.2, 0.36], 0.1, 1.0)
    assert br.ok and br.stop_reason == "p_stop"
    assert [s.kind for s in br.special] == [PERIOD_DOUBLING]
    assert abs(br.special[0].value - 0.3675) < 1e-7
    assert abs(br.special[0].critical + 1) < 1e-6
    a = br.values  # the fixed point x = (-(1-b) + sqrt((1-b)^2 + 4a)) / (2a) (tol 1e-9)
    assert np.max(np.abs(br.x[:, 0] - (-0.7 + np.sqrt(0.49 + 4 * a)) / (2 * a))) < 1e-9


def test_henon_fold_turns_back_and_changes_stability():
    """Decreasing a from 0.2 the stable fixed point meets the saddle at the fold
    a = -(1 - b)^2/4 = -0.1225 (tol 1e-7), x = (1 - b)/(-2a) = 2.857143; the branch turns back
    (dp/ds changes sign) and is unstable beyond (then it runs off to x -> inf as a -> 0-, so it ends
    at max_steps)."""
    br = continuation(henon(0.3), [1.0, 0.3], 0.2, -0.5, max_steps=100)
    assert br.ok and br.stop_reason == "max_steps" and len(br.values) == 101
    assert [s.kind for s in br.special] == [FOLD]
    f = br.special[0]
    assert abs(f.value + 0.1225) < 1e-7 and f.turns_back and abs(f.critical - 1) < 1e-6
    assert abs(f.x[0] - 0.7 / 0.245) < 1e-5
    i = f.index
    assert np.all(br.stable[:i + 1]) and not np.any(br.stable[i + 1:])
    assert br.values.min() == pytest.approx(-0.1225, abs=0.05) and br.values[-1] > br.values[i + 1]


def test_henon_period_two_branch_and_the_composed_jacobians():
    """Switching at the fixed point's PD gives the period-2 orbit, x1 + x2 = (1 - b)/a,
    x1 x2 = ((1 - b)^2 - a)/a^2, tr M = 4((1 - b)^2 - a) + 2b, det M = b^2: it period-doubles where
    1 + tr M + det M = 0, a = (1 + b)^2/4 + (1 - b)^2 = 0.9125 (tol 1e-7). The composed monodromy
    M = J(x2) J(x1) and D_a P^2 agree with central differences of P^2 (tol 1e-7)."""
    tangent = henon(0.3)
    pd = continuation(tangent, [1.2, 0.36], 0.1, 1.0).special[0]
    br = switch_period_doubling(tangent, pd, 1.2)
    assert br.ok and br.period == 2 and br.stop_reason == "p_stop"
    assert [s.kind for s in br.special] == [PERIOD_DOUBLING]
    assert abs(br.special[0].value - 0.9125) < 1e-7
    fp = shoot(tangent, br.x[5] + [1e-3, -1e-3], br.values[5], period=2)
    assert fp.ok and fp.iterations <= 4          # quadratic convergence needs the right Jacobian
    a, (x1, x2) = fp.p, (fp.orbit[0, 0], fp.orbit[1, 0])
    assert abs(x1 + x2 - 0.7 / a) < 1e-9 and abs(x1 * x2 - (0.49 - a) / a ** 2) < 1e-9

    def p2(x, a):
        return tangent(tangent(x, a)[0], a)[0]
    h = 1e-6
    fd = np.column_stack([(p2(fp.x + h * e, a) - p2(fp.x - h * e, a)) / (2 * h) for e in np.eye(2)])
    assert np.max(np.abs(fp.monodromy - fd)) < 1e-7
    assert np.max(np.abs(fp.jp - (p2(fp.x, a + h) - p2(fp.x, a - h)) / (2 * h))) < 1e-7


def test_area_preserving_henon_gives_no_neimark_sacker_noise():
    """b = -1 (det J = 1): the elliptic fixed point's multipliers stay on the unit circle up to
    rounding for 0 < a < 3, where a product mu1 mu2 - 1 = 0 +/- 1e-16 must not be read as NS
    crossings (circle_tol); the one special point is the PD at a = 3(1 - b)^2/4 = 3 (tol 1e-7)."""
    br = continuation(henon(-1.0), [0.4, -0.4], 0.5, 4.0)
    assert br.ok and br.stop_reason == "p_stop"
    assert [s.kind for s in br.special] == [PERIOD_DOUBLING], [(s.kind, s.value) for s in br.special]
    assert abs(br.special[0].value - 3.0) < 1e-7
    elliptic = br.values < 3.0
    assert np.all(np.abs(np.abs(br.multipliers[elliptic]) - 1) < 1e-12)


def cubic(x, p):
    """x -> x - (x^3 - x - p)/2: fixed points x^3 - x = p (an S-curve), mu = 1 - (3x^2 - 1)/2."""
    return x - 0.5 * (x ** 3 - x - p), np.array([[1 - 0.5 * (3 * x[0] ** 2 - 1)]]), np.array([0.5])


@pytest.mark.parametrize("ds_max", [0.1, 1.0])
def test_s_curve_folds_with_small_and_large_steps(ds_max):
    """Both folds of x^3 - x = p at p = +/-2/(3 sqrt 3) = +/-0.3849002 (tol 1e-8), x = -/+1/sqrt 3,
    passed with small and with large steps; stable outer branches, unstable middle one."""
    br = continuation(cubic, [-1.2], -0.528, 0.6, ds=ds_max / 2, ds_max=ds_max)
    assert br.ok and br.stop_reason == "p_stop" and br.values[-1] == 0.6
    assert [s.kind for s in br.special] == [FOLD, FOLD] and all(s.turns_back for s in br.special)
    pf = 2 / (3 * math.sqrt(3))
    assert abs(br.special[0].value - pf) < 1e-8 and abs(br.special[1].value + pf) < 1e-8
    assert abs(br.special[0].x[0] + 1 / math.sqrt(3)) < 1e-4   # x is flat in p at a fold: 1e-4
    assert np.max(np.abs(br.x[:, 0] ** 3 - br.x[:, 0] - br.values)) < 1e-9
    i, j = br.special[0].index, br.special[1].index
    assert np.all(br.stable[:i + 1]) and not np.any(br.stable[i + 1:j + 1]) and np.all(br.stable[j + 1:])


def test_branch_that_turns_back_stops_exactly_at_p0():
    """From the middle branch at p = 0 (x = 0) towards p = 0.6 the branch turns at the fold p = 0.3849
    and leaves the range through p0's side: stop 'p0', last point exactly p = 0 on the lower branch
    x = -1 (tol 1e-10)."""
    br = continuation(cubic, [0.05], 0.0, 0.6)
    assert br.ok and br.stop_reason == "p0" and br.reached_end
    assert br.values[-1] == 0.0 and abs(br.x[-1, 0] + 1) < 1e-10 and abs(br.x[0, 0]) < 1e-10
    assert [s.kind for s in br.special] == [FOLD]


# --------------------------------------------------------------------------
# delayed logistic map: Neimark-Sacker at a = 2
# --------------------------------------------------------------------------
def test_delayed_logistic_neimark_sacker_and_torus_frequency():
    """x* = 1 - 1/a; the Jacobian [[1, -(a - 1)], [1, 0]] has mu^2 - mu + (a - 1) = 0, det = a - 1:
    the complex pair reaches |mu| = 1 at a = 2 (tol 1e-6) with mu = (1 +/- i sqrt 3)/2 = exp(+/- i pi/3):
    rotation number 1/6 and, one map application lasting forcing_period = 0.25 s, the torus
    frequency 1/(6 * 0.25) = 2/3 Hz (tol 1e-6)."""
    br = continuation(delayed_logistic, [0.3, 0.3], 1.5, 2.5, forcing_period=0.25)
    assert br.ok and br.stop_reason == "p_stop"
    assert [s.kind for s in br.special] == [NEIMARK_SACKER]
    ns = br.special[0]
    assert abs(ns.value - 2.0) < 1e-6
    assert abs(ns.critical - complex(0.5, math.sqrt(3) / 2)) < 1e-6
    assert abs(ns.rotation - 1 / 6) < 1e-6 and abs(ns.frequency - 2 / 3) < 1e-6
    assert np.all(br.stable[br.values < 2 - 1e-6]) and not np.any(br.stable[br.values > 2 + 1e-6])
    # the same fixed point seen as a period-2 orbit: the pair is squared, frequency per 2 applications
    br2 = continuation(delayed_logistic, [0.3, 0.3], 1.5, 2.5, period=2, forcing_period=0.25)
    ns2 = br2.special_of(NEIMARK_SACKER)[0]
    assert abs(ns2.value - 2.0) < 1e-6 and abs(ns2.rotation - 1 / 3) < 1e-6
    assert abs(ns2.frequency - 2 / 3) < 1e-6


# --------------------------------------------------------------------------
# damped linear oscillator: multipliers exp((-zeta w_n +/- i w_d) T), independent of F
# --------------------------------------------------------------------------
def test_damped_linear_oscillator_multipliers_independent_of_forcing():
    """x'' + 2 zeta x' + x = F cos(Omega t), zeta = 0.05, Omega = 1.2, T = 2 pi/Omega: multipliers
    exp((-zeta +/- i w_d) T), |mu| = 0.769665, arg mu = +/-1.053747 (tol 1e-8, DOP853 at 1e-12),
    for F = 0.5 and F = 2; the fixed point is the analytic steady state (tol 1e-8); a linear map
    needs one Newton update (2 evaluations = 2 tangent calls)."""
    zeta, om = 0.05, 1.2
    T = 2 * math.pi / om
    tangent = ivp_tangent(lambda t, x, F: np.array([x[1], F * math.cos(om * t) - 2 * zeta * x[1] - x[0]]),
                          lambda t, x, F: np.array([[0.0, 1.0], [-1.0, -2 * zeta]]),
                          lambda t, x, F: np.array([0.0, math.cos(om * t)]), T)
    wd = math.sqrt(1 - zeta ** 2)
    mu = np.exp((-zeta + 1j * wd) * T)
    exact = np.array([mu, mu.conjugate()]) if mu.imag > 0 else np.array([mu.conjugate(), mu])
    assert abs(abs(mu) - 0.769665) < 1e-6 and abs(abs(np.angle(mu)) - 1.053747) < 1e-6
    results = []
    for F in (0.5, 2.0):
        counted = Counted(tangent)
        fp = shoot(counted, [0.0, 0.0], F)
        assert fp.ok and fp.stable and fp.residual <= 1e-10 and fp.iterations == 1
        assert counted.calls == fp.tangent_calls == 2
        assert np.max(np.abs(fp.multipliers - exact)) < 1e-8
        X = F / ((1 - om ** 2) + 2j * zeta * om)   # x(t) = Re(X e^{i om t})
        assert np.max(np.abs(fp.x - [X.real, -om * X.imag])) < 1e-8
        results.append(fp.multipliers)
    assert np.max(np.abs(results[0] - results[1])) < 1e-10
    assert np.allclose(np.abs(floquet(np.diag([0.1, -3.0, 2.0]))), [3, 2, 0.1])


# --------------------------------------------------------------------------
# Mathieu equation: the mu = -1 boundaries of the first tongue
# --------------------------------------------------------------------------
def mathieu(eps, steps):
    return rk4_tangent(lambda t, x, d: np.array([x[1], -(d + eps * math.cos(t)) * x[0]]),
                       lambda t, x, d: np.array([[0.0, 1.0], [-(d + eps * math.cos(t)), 0.0]]),
                       lambda t, x, d: np.array([0.0, -x[0]]), 2 * math.pi, steps)


def test_mathieu_first_tongue_boundaries():
    """x'' + (delta + eps cos t) x = 0, eps = 0.1, period 2 pi: continuing the trivial fixed point
    across the first tongue, the mu = -1 boundaries are delta = 0.198781 and 0.298719 (tol 1e-5;
    a_1, b_1 Mathieu characteristic values at q = 0.2, divided by 4). RK4 with 400 steps per
    period; the same with 800 steps moves them by < 1e-7 (checked once here at the lower one).
    The multipliers sit on the unit circle outside the tongue (conservative): no NS is reported."""
    br = continuation(mathieu(0.1, 400), [0.0, 0.0], 0.15, 0.35, ds_max=0.02)
    assert br.ok and br.stop_reason == "p_stop" and np.all(br.x == 0.0)
    assert [s.kind for s in br.special] == [PERIOD_DOUBLING, PERIOD_DOUBLING]
    lo, hi = (s.value for s in br.special)
    assert abs(lo - 0.198781) < 1e-5 and abs(hi - 0.298719) < 1e-5
    inside = (br.values > lo) & (br.values < hi)
    assert np.all(np.abs(br.multipliers[inside, 0].real) > 1)            # a real mu < -1
    assert np.all(np.abs(np.abs(br.multipliers[~inside]) - 1) < 1e-9)     # on the circle
    fine = continuation(mathieu(0.1, 800), [0.0, 0.0], 0.19, 0.21, ds_max=0.02)
    assert abs(fine.special[0].value - lo) < 1e-7


# --------------------------------------------------------------------------
# forced Duffing: the S-shaped response curve, folds vs a stepped sweep
# --------------------------------------------------------------------------
C, BETA, FORCE, STEPS = 0.05, 0.1, 0.18, 100


def _duffing_f(t, x, om):   # in the forcing phase tau = Omega t: one period is tau in [0, 2 pi]
    return np.array([x[1], FORCE * math.cos(t) - C * x[1] - x[0] - BETA * x[0] ** 3]) / om


duffing = rk4_tangent(_duffing_f,
                      lambda t, x, om: np.array([[0.0, 1.0], [-1.0 - 3 * BETA * x[0] ** 2, -C]]) / om,
                      lambda t, x, om: -_duffing_f(t, x, om) / om, 2 * math.pi, STEPS)


def duffing_strobe(q, v, om):
    """The same RK4 period map, state only, in plain floats (for the sweep)."""
    h, w, t = 2 * math.pi / STEPS, 1.0 / om, 0.0
    for _ in range(STEPS):
        c1, c2, c4 = math.cos(t), math.cos(t + h / 2), math.cos(t + h)
        a1, b1 = v * w, (FORCE * c1 - C * v - q - BETA * q ** 3) * w
        q2, v2 = q + h / 2 * a1, v + h / 2 * b1
        a2, b2 = v2 * w, (FORCE * c2 - C * v2 - q2 - BETA * q2 ** 3) * w
        q3, v3 = q + h / 2 * a2, v + h / 2 * b2
        a3, b3 = v3 * w, (FORCE * c2 - C * v3 - q3 - BETA * q3 ** 3) * w
        q4, v4 = q + h * a3, v + h * b3
        a4, b4 = v4 * w, (FORCE * c4 - C * v4 - q4 - BETA * q4 ** 3) * w
        q += h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
        v += h / 6 * (b1 + 2 * b2 + 2 * b3 + b4)
        t += h
    return q, v


def stepped_sweep(oms, x):
    """Strobe states after settling at each Omega in turn (state carried over; settled when one
    period moves the strobe point by < 1e-7, at most 5000 periods)."""
    out = []
    for om in oms:
        for _ in range(5000):
            q, v = duffing_strobe(x[0], x[1], om)
            moved = math.hypot(q - x[0], v - x[1])
            x = (q, v)
            if moved < 1e-7:
                break
        out.append(x)
    return np.array(out)


def jump(oms, states):
    """(Omega before, Omega after) the largest change of the strobe point between neighbours."""
    j = int(np.argmax(np.linalg.norm(np.diff(states, axis=0), axis=1)))
    return oms[j], oms[j + 1]


def harmonic_balance_folds(c, g, F):
    """The folds (Omega_lower, Omega_upper) of the first-harmonic balance of q'' + c q' + q + g q^3 =
    F cos(Omega t): the turning points of Omega(a) on [(1 - W^2 + 3 g a^2 / 4)^2 + (c W)^2] a^2 = F^2
    (its upper root in W^2). It neglects the third harmonic, of relative size ~ g a^2 / 32."""
    a = np.linspace(0.05, 4.0, 400_001)
    k, r = 1 + 0.75 * g * a ** 2, F ** 2 / a ** 2
    disc = (2 * k - c ** 2) ** 2 - 4 * (k ** 2 - r)
    real = disc >= 0  # amplitudes a that the forcing can reach at some Omega
    w = np.sqrt((2 * k[real] - c ** 2 + np.sqrt(disc[real])) / 2)
    turn = np.flatnonzero(np.diff(np.sign(np.diff(w))) != 0) + 1
    lo, hi = sorted(w[turn])
    return lo, hi


def test_duffing_folds_match_the_jumps_of_a_stepped_sweep():
    """q'' + 0.05 q' + q + 0.1 q^3 = 0.18 cos(Omega t): the continuation in Omega from 1.0 to 1.45
    passes both folds of the S-curve (dOmega/ds changes sign twice), each within 0.5 % of the folds
    of the first-harmonic balance (1.11559 and 1.26754; the RK4 map's are 1e-4 and 2e-3 above,
    the third harmonic's share at the upper fold's amplitude 2.8), the middle branch between
    them is unstable and the others stable; each fold lies within the sweep step (0.005) of the
    jump of a stepped sweep of the same map (up: at the upper fold; down: at the lower one)."""
    x = (0.0, 0.0)
    for _ in range(300):
        x = duffing_strobe(x[0], x[1], 1.0)
    br = continuation(duffing, np.array(x), 1.0, 1.45, ds_max=0.05)
    assert br.ok and br.stop_reason == "p_stop" and br.values[-1] == 1.45
    folds = br.special_of(FOLD)
    assert len(folds) == 2 and len(br.special) == 2, [(s.kind, s.value) for s in br.special]
    upper, lower = folds
    assert upper.turns_back and lower.turns_back
    hb_lower, hb_upper = harmonic_balance_folds(0.05, 0.1, 0.18)
    assert abs(upper.value - hb_upper) < 5e-3 * hb_upper and abs(lower.value - hb_lower) < 5e-3 * hb_lower, \
        (upper.value, hb_upper, lower.value, hb_lower)
    turns = np.sum(np.diff(np.sign(np.diff(br.values))) != 0)
    assert turns == 2
    i, j = upper.index, lower.index
    assert np.all(br.stable[:i + 1]) and not np.any(br.stable[i + 1:j + 1]) and np.all(br.stable[j + 1:])
    assert abs(upper.critical - 1) < 1e-6 and abs(lower.critical - 1) < 1e-6

    step = 0.005
    oms = np.round(np.arange(1.05, 1.40 + 1e-9, step), 10)
    up = stepped_sweep(oms, x)
    before, after = jump(oms, up)
    assert before - 1e-9 <= upper.value <= after + 1e-9, (before, after, upper.value)
    down = stepped_sweep(oms[::-1], tuple(up[-1]))
    before, after = jump(oms[::-1], down)
    assert after - 1e-9 <= lower.value <= before + 1e-9, (before, after, lower.value)


# --------------------------------------------------------------------------
# Liouville: det M = exp(integral of tr J over one period)
# --------------------------------------------------------------------------
def test_liouville_determinant_of_the_monodromy():
    """x'' + c(t) x' + x + 0.2 x^3 = 0.3 cos t with c(t) = 0.1 + 0.05 cos t: tr J = -c(t), so
    det M = exp(-2 pi 0.1) on every orbit (tol 1e-9 relative), checked on the periodic orbit found
    by shoot (det of the monodromy and the product of the multipliers) and at an arbitrary state."""
    c = lambda t: 0.1 + 0.05 * math.cos(t)
    tangent = ivp_tangent(lambda t, x, F: np.array([x[1], F * math.cos(t) - c(t) * x[1] - x[0]
                                                    - 0.2 * x[0] ** 3]),
                          lambda t, x, F: np.array([[0.0, 1.0], [-1.0 - 0.6 * x[0] ** 2, -c(t)]]),
                          lambda t, x, F: np.array([0.0, math.cos(t)]), 2 * math.pi)
    exact = math.exp(-2 * math.pi * 0.1)
    fp = shoot(tangent, [0.0, 0.0], 0.3)
    assert fp.ok and fp.residual <= 1e-10
    assert abs(np.linalg.det(fp.monodromy) / exact - 1) < 1e-9
    assert abs(np.prod(fp.multipliers).real / exact - 1) < 1e-9
    _, J, _ = tangent(np.array([1.3, -0.4]), 0.3)
    assert abs(np.linalg.det(J) / exact - 1) < 1e-9


# --------------------------------------------------------------------------
# cost, stopping, failures and bad input
# --------------------------------------------------------------------------
def test_tangent_calls_are_counted_and_few():
    """One evaluation (k calls) for a start that is already converged; the branch's count equals
    the callable's own; without detection a branch point costs <= 3.5 evaluations on average
    (measured ~3 on the logistic map), and the last point lands exactly on p_stop."""
    counted = Counted(logistic)
    fp = shoot(counted, [2 / 3], 3.0, period=2)
    assert fp.ok and fp.iterations == 0 and counted.calls == fp.tangent_calls == 2
    for period in (1, 2):
        counted = Counted(logistic)
        br = continuation(counted, [0.6], 2.5, 2.9, period=period, detect=False)
        assert br.tangent_calls == counted.calls and br.values[-1] == 2.9
        assert counted.calls / period / len(br.values) <= 3.5


def test_failures_are_reported_not_presented_as_converged():
    """No fixed point (x -> x + x^2 + 1), a singular M - I (x -> x + 1), a diverging map (NaN) and a
    tangent raising RuntimeError (as the engine's DivergenceError): ok False with a reason, the
    residual of the last iterate reported (> tol); a continuation from such a start: stop 'start'."""
    no_fp = lambda x, p: (x + x ** 2 + 1, np.array([[1 + 2 * x[0]]]), np.zeros(1))
    r = shoot(no_fp, [0.3], 0.0)
    assert not r.ok and not r.stable and r.reason and r.residual > 1e-10
    shifted = lambda x, p: (x + 1, np.eye(1), np.zeros(1))
    r = shoot(shifted, [0.0], 0.0)
    assert not r.ok and "singular" in r.reason and r.residual == pytest.approx(1.0)
    nan = lambda x, p: (np.full(1, np.nan), np.eye(1), np.zeros(1))
    r = shoot(nan, [0.0], 0.0)
    assert not r.ok and "non-finite" in r.reason

    def raising(x, p):
        raise RuntimeError("simulation diverged")
    r = shoot(raising, [0.0], 0.0)
    assert not r.ok and "simulation diverged" in r.reason
    br = continuation(no_fp, [0.3], 0.0, 1.0)
    assert isinstance(br, Branch) and not br.ok and br.stop_reason == "start"
    assert "starting point" in br.reason and br.values.size == 0


def test_stops_at_divergence_and_max_steps():
    """A map that diverges for p >= 1.5 (fixed point x = p below): the branch stops with
    'diverged' within ds_min-ish of 1.5, keeps its points; max_steps stops cleanly (ok)."""
    def fragile(x, p):
        if p >= 1.5:
            return np.full(1, np.nan), np.full((1, 1), np.nan), np.full(1, np.nan)
        return np.array([p]), np.zeros((1, 1)), np.ones(1)
    br = continuation(fragile, [0.0], 0.0, 3.0, ds=0.1, ds_min=1e-6, ds_max=0.2)
    assert not br.ok and br.stop_reason == "diverged" and "ds_min" in br.reason
    assert 1.5 - 1e-5 < br.values[-1] < 1.5 and np.all(np.diff(br.values) > 0)
    assert np.allclose(br.x[:, 0], br.values)
    br = continuation(logistic, [0.6], 2.5, 3.6, max_steps=5)
    assert br.ok and br.stop_reason == "max_steps" and len(br.values) == 6 and not br.reached_end


def test_bad_input_raises_parameter_errors():
    with pytest.raises(ParameterError) as e:
        shoot(logistic, [0.5], 3.0, period=0)
    assert e.value.name == "period"
    with pytest.raises(ParameterError) as e:
        continuation(logistic, [0.5], 2.5, 3.0, period=0)
    assert e.value.name == "period"
    with pytest.raises(ParameterError) as e:
        continuation(logistic, [0.5], 2.5, 3.0, ds=1e-3, ds_min=0.1, ds_max=0.01)
    assert e.value.name == "ds_min"
    with pytest.raises(ParameterError) as e:
        continuation(logistic, [0.5], 2.5, 3.0, ds=1.0, ds_max=0.1)
    assert e.value.name == "ds"
    for bad in ([np.nan], [np.inf, 0.0], [], [[0.1]]):
        with pytest.raises(ParameterError) as e:
            shoot(logistic, bad, 3.0)
        assert e.value.name == "x0"
    with pytest.raises(ParameterError) as e:
        continuation(logistic, [np.nan], 2.5, 3.0)
    assert e.value.name == "x0"
    with pytest.raises(ParameterError) as e:
        continuation(logistic, [0.5], 2.5, 2.5)
    assert e.value.name == "p_stop"
    with pytest.raises(ParameterError) as e:
        shoot(lambda x, p: (x, np.eye(2), None), [0.5], 3.0)   # Jx of the wrong shape
    assert e.value.name == "tangent"
    with pytest.raises(ParameterError) as e:
        continuation(lambda x, p: (0.5 * x, 0.5 * np.eye(1), None), [0.5], 1.0, 2.0)  # no Jp
    assert e.value.name == "tangent"
    assert shoot(lambda x, p: (0.5 * x, 0.5 * np.eye(1), None), [0.5], 1.0).ok   # shoot needs no Jp
    with pytest.raises(ParameterError) as e:
        shoot("not callable", [0.5], 3.0)
    assert e.value.name == "tangent"
    with pytest.raises(ParameterError) as e:
        floquet(np.ones((2, 3)))
    assert e.value.name == "M"
    br = continuation(logistic, [0.6], 2.5, 3.6, ds_max=0.02)
    with pytest.raises(ParameterError) as e:
        switch_period_doubling(logistic, br, 3.6)
    assert e.value.name == "point"
    with pytest.raises(ParameterError) as e:
        switch_period_doubling(logistic, br.special[0], 3.6, dss=0.1)
    assert e.value.name == "dss"


def test_options_are_a_continuation_par_kept_on_the_branch():
    # the keywords build a ContinuationPar; options= is the same run
    kw = continuation(logistic, [0.6], 2.5, 3.6, ds_max=0.02)
    opt = continuation(logistic, [0.6], 2.5, 3.6, options=ContinuationPar(ds_max=0.02))
    assert kw.options == opt.options == ContinuationPar(ds_max=0.02)
    assert np.array_equal(kw.values, opt.values) and np.array_equal(kw.x, opt.x)
    assert kw.tangent_calls == opt.tangent_calls
    # a keyword replaces one option of options=
    both = continuation(logistic, [0.6], 2.5, 3.6, options=ContinuationPar(ds_max=0.02), max_steps=3)
    assert both.options == ContinuationPar(ds_max=0.02, max_steps=3) and len(both.values) == 4
    with pytest.raises(dataclasses.FrozenInstanceError):
        kw.options.ds = 0.5
    # the located points carry the options of their branch; the switched branch starts from them
    pd = kw.special_of(PERIOD_DOUBLING)[0]
    assert pd.options == kw.options
    child = switch_period_doubling(logistic, pd, 3.4)
    assert child.options == kw.options and np.all(np.diff(child.values) <= 0.02 + 1e-12)
    short = switch_period_doubling(logistic, pd, 3.4, max_steps=2)
    assert short.options == dataclasses.replace(kw.options, max_steps=2) and len(short.values) == 3
    # bad options name what was passed
    with pytest.raises(ParameterError, match=r"ds = 0\.5 > ds_max = 0\.1") as e:
        ContinuationPar(ds=0.5, ds_max=0.1)
    assert e.value.name == "ds" and e.value.value == 0.5
    with pytest.raises(ParameterError, match=r"ds = 1e-08 < ds_min = 1e-07") as e:
        continuation(logistic, [0.6], 2.5, 3.6, ds=1e-8)
    assert e.value.name == "ds"
    with pytest.raises(ParameterError, match=r"ds_min = 0\.2 > ds_max = 0\.1") as e:
        ContinuationPar(ds_min=0.2, ds_max=0.1)
    assert e.value.name == "ds_min"
    with pytest.raises(ParameterError) as e:
        continuation(logistic, [0.6], 2.5, 3.6, dss=0.1)
    assert e.value.name == "dss"
    with pytest.raises(ParameterError) as e:
        continuation(logistic, [0.6], 2.5, 3.6, options=dict(ds=0.1))
    assert e.value.name == "options"


# --------------------------------------------------------------------------
# fold clusters of a wiggly (piecewise-smooth-like) branch, and switching to the far side of a PD
# --------------------------------------------------------------------------
def curve_map(c, dc):
    """The 1-D map x -> x + p - c(x): its fixed points are the curve p = c(x)."""
    def tangent(x, p):
        return np.array([x[0] + p - c(x[0])]), np.array([[1.0 - dc(x[0])]]), np.array([1.0])
    return tangent


W, A = 1e-3, 2e-5   # a wiggle of 2e-5 in p with a wavelength of 2 pi 1e-3 in x


def test_wiggled_fold_is_one_fold_when_merged():
    """p = -x^2 + A sin(x/W): near x = 0 the slope -2x + (A/W) cos(x/W) changes sign several times
    (an odd number), so one turn of the branch is detected as several folds within 4e-5 of each
    other; fold_merge = 1e-4 makes them one fold at the largest of them (the branch's maximum of p,
    checked against a dense evaluation of c to 1e-7), with the count and a note; without merging
    every detection is reported."""
    c = lambda x: -x * x + A * math.sin(x / W)
    dc = lambda x: -2 * x + A / W * math.cos(x / W)
    tangent = curve_map(c, dc)
    kw = dict(ds=1e-4, ds_min=1e-9, ds_max=2e-4, max_steps=20000, locate_tol=1e-10)
    raw = continuation(tangent, [-0.1], c(-0.1), 0.5, **kw)
    assert raw.ok and raw.stop_reason == "p0"
    folds = raw.special_of(FOLD)
    assert len(folds) >= 3 and len(folds) % 2 == 1 and not raw.notes
    merged = continuation(tangent, [-0.1], c(-0.1), 0.5, fold_merge=1e-4, **kw)
    assert [s.kind for s in merged.special] == [FOLD] and merged.special[0].merged == len(folds)
    xs = np.linspace(-0.02, 0.02, 400001)
    assert abs(merged.special[0].value - np.max(-xs * xs + A * np.sin(xs / W))) < 1e-7
    assert len(merged.notes) == 1 and "merged into one fold" in merged.notes[0]


def test_even_wiggle_on_a_monotone_branch_is_no_fold_when_merged():
    """p = 0.01 x + A sin(x/W) exp(-(x/3W)^2): the slope dips below 0 in pairs near x = 0, so
    the branch goes back and forth without turning; merged, no fold remains and a note says so."""
    c = lambda x: 0.01 * x + A * math.sin(x / W) * math.exp(-(x / (3 * W)) ** 2)
    dc = lambda x: 0.01 + A * math.exp(-(x / (3 * W)) ** 2) * (math.cos(x / W) / W
                                                                - 2 * x / (3 * W) ** 2 * math.sin(x / W))
    tangent = curve_map(c, dc)
    kw = dict(ds=1e-4, ds_min=1e-9, ds_max=2e-4, max_steps=20000, locate_tol=1e-10)
    raw = continuation(tangent, [-0.05], c(-0.05), c(0.05), **kw)
    assert raw.ok and raw.stop_reason == "p_stop"
    n = len(raw.special_of(FOLD))
    assert n >= 2 and n % 2 == 0
    merged = continuation(tangent, [-0.05], c(-0.05), c(0.05), fold_merge=1e-4, **kw)
    assert merged.special == () and len(merged.notes) == 1 and "dropped" in merged.notes[0]


def test_switching_follows_period_two_orbits_on_the_far_side_of_the_pd():
    """Continued downwards from r = 3.6, the logistic fixed point has its PD at r = 3, but the
    period-2 orbits exist above it. With the range ending at the PD (default p_from) that branch
    is refused with the reason; with p_from = 3.6 it is followed upwards to exactly 3.6, on the
    closed form x = (r + 1 +/- sqrt((r - 3)(r + 1))) / (2 r) (tol 1e-9 for r > 3.01; nearer the PD
    |M^2 - I| -> 0 makes x ill-conditioned: tol 1e-5)."""
    br = continuation(logistic, [1 - 1 / 3.6], 3.6, 2.5, ds_max=0.02)
    pd = br.special_of(PERIOD_DOUBLING)[0]
    refused = switch_period_doubling(logistic, pd, 2.5, ds_max=0.02)
    assert not refused.ok and refused.stop_reason == "start" and "not inside the range" in refused.reason
    two = switch_period_doubling(logistic, pd, 2.5, p_from=3.6, ds_max=0.02)
    assert two.ok and two.period == 2 and two.stop_reason == "p0" and two.values[-1] == 3.6
    assert np.all(np.diff(two.values) > 0)
    r, x = two.values, two.x[:, 0]
    root = np.sqrt((r - 3) * (r + 1))
    err = np.minimum(np.abs(x - (r + 1 + root) / (2 * r)), np.abs(x - (r + 1 - root) / (2 * r)))
    assert np.max(err[r > 3.01]) < 1e-9 and np.max(err) < 1e-5
    with pytest.raises(ParameterError, match="p_from"):
        switch_period_doubling(logistic, pd, 2.5, p_from=2.0)


def bubble(x, p):
    """x -> mu(p) x + x^3 with mu = -1 - a(p), a = (p - 1)(2 - p) / 2: the fixed point 0 doubles its
    period at p = 1 and p = 2; the period-2 orbit x = +/- sqrt(a) lives in between (a bubble)."""
    a = 0.5 * (p - 1) * (2 - p)
    mu = -1 - a
    return mu * x + x ** 3, np.array([[mu + 3 * x[0] ** 2]]), -(0.5 * (3 - 2 * p)) * x


def test_period_two_bubble_stops_where_it_merges_back():
    """Switched at the PD p = 1, the period-2 branch x^2 = a(p) (tol 1e-8: near the PDs
    |M^2 - I| -> 0 amplifies the 1e-10 residual) runs to the second PD at
    p = 2 and stops there ('merged', within 1e-3 of 2) instead of retracing the fixed point as a
    period-2 solution; the fixed point's two PDs are located at 1 and 2 (tol 1e-7)."""
    br = continuation(bubble, [0.0], 0.5, 2.5, ds_max=0.02)
    pds = br.special_of(PERIOD_DOUBLING)
    assert [round(s.value, 7) for s in pds] == [1.0, 2.0]
    two = switch_period_doubling(bubble, pds[0], 2.5, p_from=0.5, ds_max=0.02)
    assert two.ok and two.stop_reason == "merged" and abs(two.values[-1] - 2.0) < 1e-3
    assert np.all((two.values > 1.0) & (two.values < 2.0))
    a = 0.5 * (two.values - 1) * (2 - two.values)
    assert np.max(np.abs(two.x[:, 0] ** 2 - a)) < 1e-8
    assert any("merged back into a period-1 orbit" in n for n in two.notes)
    assert np.all(two.stable[1:-1])   # (x^3)' product (2a - 1)^2 < 1 inside the bubble
