"""analysis.continuation's curves in two parameters (bifurcation_curve, event_curve) and their
codimension-2 points, on maps with closed forms. Every expected value below is derived in the
test's docstring from the map (or root-found independently of the package), never taken from the
package's output; each test states its tolerance.
"""

import math

import numpy as np
import pytest
from scipy.optimize import fsolve

from analysis.continuation import (ARNOLD_TONGUE, CUSP, FLIP_NEIMARK_SACKER, FOLD, FOLD_FLIP, FOLD_NEIMARK_SACKER,
                                   GENERALIZED_PERIOD_DOUBLING, KINDS,
                                   NEIMARK_SACKER, PERIOD_DOUBLING, RESONANCE_1_1, RESONANCE_1_2, RESONANCE_1_3,
                                   RESONANCE_1_4, Curve, bifurcation_curve, continuation, event_curve)
from analysis.protocol import fix_parameter
from analysis.validate import ParameterError

TAU = 2 * math.pi


# --------------------------------------------------------------------------
# maps: tangent(x, p) with p = (p1, p2) and Jp (d, 2)
# --------------------------------------------------------------------------
def henon(x, p):
    """x' = 1 - a x^2 + y, y' = b x; p = (a, b)."""
    a, b = p
    return (np.array([1 - a * x[0] ** 2 + x[1], b * x[0]]), np.array([[-2 * a * x[0], 1.0], [b, 0.0]]),
            np.array([[-x[0] ** 2, 0.0], [0.0, x[0]]]))


def henon_fixed_point(a, b):
    x = (-(1 - b) + math.sqrt((1 - b) ** 2 + 4 * a)) / (2 * a)
    return np.array([x, b * x])


def predator_prey(x, p):
    """x' = alpha x (1 - x) - x y, y' = x y / beta; p = (alpha, beta)."""
    al, be = p
    X, Y = x
    return (np.array([al * X * (1 - X) - X * Y, X * Y / be]),
            np.array([[al * (1 - 2 * X) - Y, -X], [Y / be, X / be]]),
            np.array([[X * (1 - X), 0.0], [0.0, -X * Y / be ** 2]]))


def circle(x, p):
    """The sine circle map theta' = theta + Omega - K/(2 pi) sin(2 pi theta) on the unit circle of
    the plane, x = r (cos 2 pi theta, sin 2 pi theta), with r' = 1 + (r - 1)/2 (a radial multiplier
    1/2 that keeps the circle attracting): smooth on R^2 \\ 0, so a period-q orbit is a fixed point
    of P^q with no lift or modulo; p = (Omega, K)."""
    om, K = p
    x1, x2 = x
    r, th = math.hypot(x1, x2), math.atan2(x2, x1) / TAU
    th1, r1 = th + om - K / TAU * math.sin(TAU * th), 1 + (r - 1) / 2
    c, s = math.cos(TAU * th1), math.sin(TAU * th1)
    dy_dth1 = TAU * r1 * np.array([-s, c])
    Jx = (0.5 * np.outer([c, s], np.array([x1, x2]) / r)
          + (1 - K * math.cos(TAU * th)) * np.outer(dy_dth1, np.array([-x2, x1]) / (TAU * r * r)))
    return r1 * np.array([c, s]), Jx, np.outer(dy_dth1, [1.0, -math.sin(TAU * th) / TAU])


def generalized_henon(R, S):
    """MatContM's generalized Henon map (Systems/GeneralizedHenon.m of MatContM:
    x' = y, y' = a - b x - y^2 + R x y + S y^3), p = (a, b), R and S fixed."""
    def tangent(x, p):
        a, b = p
        X, Y = x
        return (np.array([Y, a - b * X - Y ** 2 + R * X * Y + S * Y ** 3]),
                np.array([[0.0, 1.0], [R * Y - b, R * X - 2 * Y + 3 * S * Y ** 2]]),
                np.array([[0.0, 0.0], [1.0, -X]]))
    return tangent


def skewed_flip(gamma):
    """f(u) = (-(1 + mu) u1 + u1^2 + beta u1^3 + gamma u1 u2, u2/2 + u1^2) seen in the coordinates
    X = T u + s(mu, beta) (T = [[1, 0.3], [0.2, 1]], s = (0.3 mu + 0.2 beta, 0.1 beta - 0.2 mu)):
    the fixed point X = s moves and the flip's eigenvectors are not the axes; p = (mu, beta)."""
    T = np.array([[1.0, 0.3], [0.2, 1.0]])
    Ti = np.linalg.inv(T)
    ds = np.array([[0.3, 0.2], [-0.2, 0.1]])     # d s / d(mu, beta)

    def tangent(x, p):
        mu, be = p
        s = ds @ np.array([mu, be])
        u1, u2 = Ti @ (np.asarray(x) - s)
        f = np.array([-(1 + mu) * u1 + u1 ** 2 + be * u1 ** 3 + gamma * u1 * u2, u2 / 2 + u1 ** 2])
        Df = np.array([[-(1 + mu) + 2 * u1 + 3 * be * u1 ** 2 + gamma * u2, gamma * u1], [2 * u1, 0.5]])
        fp = np.array([[-u1, u1 ** 3], [0.0, 0.0]])
        return T @ f + s, T @ Df @ Ti, T @ (fp - Df @ Ti @ ds) + ds
    return tangent


def _both_ways(tangent, x0, p0, kind, box, **kw):
    """The curve through (x0, p0) in both directions along p2."""
    return [bifurcation_curve(tangent, x0, p0, kind, box, direction=dr, **kw) for dr in ((0, 1), (0, -1))]


# --------------------------------------------------------------------------
# Henon: fold a = -(1 - b)^2/4, flip a = 3 (1 - b)^2/4, R1 and R2 at b = -1
# --------------------------------------------------------------------------
def test_henon_fold_and_flip_curves_match_their_closed_forms():
    """Fixed points a x^2 + (1 - b) x - 1 = 0, Jacobian [[-2 a x, 1], [b, 0]], det = -b. Fold:
    double root, a = -(1 - b)^2/4; on it the other multiplier is -b, so it meets 1 at b = -1: R1 at
    (a, b) = (-1, -1). Flip: mu = -1 where 1 - tr + det... 1 + 2 a x - b = 0, a = 3 (1 - b)^2/4; the
    other multiplier is b: R2 at (3, -1). Both curves from b = 0.3 over b in [-1.5, 0.9]: |a - closed
    form| <= 1e-10 at every point (tol 1e-12 on |F|), R1 and R2 located to 1e-9, nothing else found;
    stable (the non-critical multiplier inside the circle) exactly where |b| < 1."""
    b = 0.3
    box = ((-5.0, 10.0), (-1.5, 0.9))
    for kind, a_of, r_kind, r_point in ((FOLD, lambda b: -(1 - b) ** 2 / 4, RESONANCE_1_1, (-1.0, -1.0)),
                                        (PERIOD_DOUBLING, lambda b: 3 * (1 - b) ** 2 / 4, RESONANCE_1_2, (3.0, -1.0))):
        a = a_of(b)
        x0 = np.array([-(1 - b) / (2 * a), -b * (1 - b) / (2 * a)]) if kind == FOLD else henon_fixed_point(a, b)
        up, down = _both_ways(henon, x0, (a, b), kind, box, tol=1e-12, ds_max=0.05)
        for c in (up, down):
            assert isinstance(c, Curve) and c.ok and c.stop_reason == "box" and c.kind == kind, c.reason
            # quadratic convergence (<= 3 corrector iterations a point) needs the right second derivatives
            assert np.max(c.iterations) <= 3 and c.rejected == 0
            A, B = c.params[:, 0], c.params[:, 1]
            assert np.max(np.abs(A - a_of(B))) < 1e-10
            assert np.all(np.isnan(c.kappa)) and np.all(np.isnan(c.rotation))
        assert up.params[-1, 1] == 0.9 and down.params[-1, 1] == -1.5
        assert [s.kind for s in up.special] == []
        assert [s.kind for s in down.special] == [r_kind], [(s.kind, s.params) for s in down.special]
        r = down.special[0]
        assert r.ok and np.max(np.abs(r.params - r_point)) < 1e-9 and KINDS[r.kind][0] == ("R1" if kind == FOLD else "R2")
        assert np.all(down.stable == (np.abs(down.params[:, 1]) < 1))


def test_a_curve_point_continued_back_in_one_parameter_is_the_same_bifurcation():
    """Points of the fold and flip curves, at three values of b each, continued in a alone (the
    existing one-parameter continuation on fix_parameter(henon, 1, b)) across them: the fold / PD
    located there is the curve's a to 1e-8 (the one-parameter locate_tol)."""
    box = ((-5.0, 10.0), (-0.9, 0.9))
    fold = bifurcation_curve(henon, [2.0, 0.6], (-0.13, 0.3), FOLD, box, tol=1e-12, direction=(0, -1))
    flip = bifurcation_curve(henon, henon_fixed_point(0.37, 0.3), (0.37, 0.3), PERIOD_DOUBLING, box, tol=1e-12,
                             direction=(0, -1))
    assert fold.ok and flip.ok
    for curve, kind in ((fold, FOLD), (flip, PERIOD_DOUBLING)):
        for i in (0, len(curve.params) // 2, len(curve.params) - 1):
            a, b = curve.params[i]
            if kind == FOLD:   # from the stable node above the fold, down through it
                br = continuation(fix_parameter(henon, 1, b), henon_fixed_point(a + 0.2, b), a + 0.2, a - 0.5,
                                  max_steps=60)
            else:
                br = continuation(fix_parameter(henon, 1, b), henon_fixed_point(a - 0.2, b), a - 0.2, a + 0.3)
            found = br.special_of(kind)
            assert len(found) == 1 and abs(found[0].value - a) < 1e-8, (kind, b, [(s.kind, s.value) for s in br.special])


# --------------------------------------------------------------------------
# predator-prey map: the NS curve alpha (1 - 2 beta) = 1, kappa = (5 - alpha)/4
# --------------------------------------------------------------------------
def test_predator_prey_neimark_sacker_curve_strong_resonances_and_tongues():
    """x' = alpha x (1 - x) - x y, y' = x y / beta. The coexistence fixed point is x = beta,
    y = alpha (1 - beta) - 1, with Jacobian [[1 - alpha beta, -beta], [y / beta, 1]]: trace
    2 - alpha beta, det alpha (1 - 2 beta). NS curve: det = 1, beta = (1 - 1/alpha)/2, where
    kappa = cos theta = trace/2 = (5 - alpha)/4. So R4 (kappa = 0) at alpha = 5, R3 (-1/2) at
    alpha = 7, R2 (-1) at alpha = 9 (beta = (alpha - 1)/(2 alpha)), and the Arnold tongues
    rotation p/q at alpha = 5 - 4 cos(2 pi p/q): 1/6 at 3, 1/5 at 3.763932, 2/5 at 8.236068.
    From alpha = 4 both ways over alpha in [2, 9.5]: the curve to 1e-10, kappa, the rotation number
    theta/2pi = arccos(kappa)/2pi and the frequency (forcing_period 0.5: rotation / 0.5) to 1e-10,
    every codim-2 point to 1e-9, in order."""
    al = 4.0
    be = (1 - 1 / al) / 2
    box = ((2.0, 9.5), (0.0, 1.0))
    curves = [bifurcation_curve(predator_prey, [be, al * (1 - be) - 1], (al, be), NEIMARK_SACKER, box,
                                direction=dr, tol=1e-12, forcing_period=0.5) for dr in ((1, 0), (-1, 0))]
    expected = [[(RESONANCE_1_4, 5.0, ""), (RESONANCE_1_3, 7.0, ""), (ARNOLD_TONGUE, 5 - 4 * math.cos(TAU * 2 / 5), "2/5"),
                 (RESONANCE_1_2, 9.0, "")],
                [(ARNOLD_TONGUE, 5 - 4 * math.cos(TAU / 5), "1/5"), (ARNOLD_TONGUE, 3.0, "1/6")]]
    for c, exp in zip(curves, expected):
        assert c.ok and c.stop_reason == "box" and c.kind == NEIMARK_SACKER, c.reason
        assert np.max(c.iterations) <= 3 and c.rejected == 0      # quadratic: the NS rows are right
        A, B = c.params.T
        assert np.max(np.abs(B - (1 - 1 / A) / 2)) < 1e-10
        assert np.max(np.abs(c.kappa - (5 - A) / 4)) < 1e-10
        inside = np.abs(c.kappa) <= 1
        assert np.max(np.abs(c.rotation[inside] - np.arccos((5 - A[inside]) / 4) / TAU)) < 1e-10
        assert np.allclose(c.frequency[inside], c.rotation[inside] / 0.5, rtol=0, atol=1e-12)
        assert np.all(np.isnan(c.rotation[~inside]))           # beyond R2: a neutral saddle
        got = [(s.kind, s.detail) for s in c.special]
        assert got == [(k, d) for k, _, d in exp], got
        for s, (_, alpha, _) in zip(c.special, exp):
            assert s.ok and abs(s.params[0] - alpha) < 1e-9 and abs(s.params[1] - (alpha - 1) / (2 * alpha)) < 1e-9
            assert abs(s.x[0] - s.params[1]) < 1e-9
    r4 = curves[0].special[0]
    assert abs(r4.rotation - 0.25) < 1e-9 and abs(r4.kappa) < 1e-9 and abs(r4.frequency - 0.5) < 1e-9
    r2 = curves[0].special[-1]
    assert abs(r2.kappa + 1) < 1e-9 and abs(r2.rotation - 0.5) < 1e-6
    # max_denominator 4: the strong resonances only
    c = bifurcation_curve(predator_prey, [be, al * (1 - be) - 1], (al, be), NEIMARK_SACKER, box, direction=(1, 0),
                          max_denominator=4)
    assert [s.kind for s in c.special] == [RESONANCE_1_4, RESONANCE_1_3, RESONANCE_1_2]


def predator_prey_extended(kind):
    """The predator-prey map with three more coordinates z (d = 5): z2' = z2/2 + z1 x,
    z3' = -0.4 z3 + z1^2, and for PDNS z1' = (m(alpha) + x - beta) z1 (z1 = 0, multiplier
    m = -1 + (6 - alpha)/5), for LPNS z1' = z1 + (6 - alpha)/5 - z1^2 (z1 = +-sqrt((6 - alpha)/5), a
    fold at alpha = 6, multiplier 1 - 2 z1). The other multipliers are 1/2 and -0.4."""
    def tangent(u, p):
        al, be = p
        y, Jx, Jp = predator_prey(u[:2], p)
        X, z = u[0], u[2:]
        J = np.zeros((5, 5))
        P = np.zeros((5, 2))
        J[:2, :2], P[:2] = Jx, Jp
        if kind == FLIP_NEIMARK_SACKER:
            m = -1 + (6 - al) / 5
            z1 = (m + X - be) * z[0]
            J[2, 0], J[2, 2] = z[0], m + X - be
            P[2] = (-z[0] / 5, -z[0])
        else:
            z1 = z[0] + (6 - al) / 5 - z[0] ** 2
            J[2, 2] = 1 - 2 * z[0]
            P[2] = (-0.2, 0.0)
        J[3, 0], J[3, 2], J[3, 3] = z[0], X, 0.5
        J[4, 2], J[4, 4] = 2 * z[0], -0.4
        return np.concatenate([y, [z1, z[1] / 2 + z[0] * X, -0.4 * z[2] + z[0] ** 2]]), J, P
    return tangent


@pytest.mark.parametrize("kind", [FOLD_NEIMARK_SACKER, FLIP_NEIMARK_SACKER])
def test_a_third_multiplier_at_plus_or_minus_one_on_the_neimark_sacker_curve(kind):
    """d = 5 (the second derivatives then come from differences along the bordered null vectors,
    not the coordinate axes; predator_prey_extended): the NS curve and kappa are the planar map's,
    beta = (1 - 1/alpha)/2, kappa = (5 - alpha)/4, and a third multiplier reaches -1 (PDNS) or +1
    (LPNS, where z1 has its fold) at alpha = 6, beta = 5/12; R4 at alpha = 5 before it. From
    alpha = 4 over alpha in [4, 6.5]: the PDNS curve goes on to 6.5; the LPNS curve goes through the
    fold in z1 (from z1 > 0 to z1 < 0) and so back over the same parameters to alpha = 4, meeting R4
    again. The curve to 1e-10, the points to 1e-9; the non-critical multipliers are inside the
    circle before alpha = 6 (first pass) and not after it."""
    al = 4.0
    be = (1 - 1 / al) / 2
    z1 = 0.0 if kind == FLIP_NEIMARK_SACKER else math.sqrt((6 - al) / 5)
    x0 = [be, al * (1 - be) - 1, z1, 2 * z1 * be, z1 ** 2 / 1.4]
    c = bifurcation_curve(predator_prey_extended(kind), x0, (al, be), NEIMARK_SACKER, ((4.0, 6.5), (0.0, 1.0)),
                          direction=(1, 0), tol=1e-12)
    assert c.ok and c.stop_reason == "box", c.reason
    A, B = c.params.T
    assert np.max(np.abs(B - (1 - 1 / A) / 2)) < 1e-10 and np.max(np.abs(c.kappa - (5 - A) / 4)) < 1e-10
    assert np.max(c.iterations) <= 3
    expected = [(RESONANCE_1_4, 5.0), (kind, 6.0)] + ([(RESONANCE_1_4, 5.0)] if kind == FOLD_NEIMARK_SACKER else [])
    assert [s.kind for s in c.special] == [k for k, _ in expected], [(s.kind, s.params) for s in c.special]
    for s, (_, alpha) in zip(c.special, expected):
        assert s.ok and abs(s.params[0] - alpha) < 1e-9 and abs(s.params[1] - (alpha - 1) / (2 * alpha)) < 1e-9
    i = c.special[1].index
    assert A[-1] == (6.5 if kind == FLIP_NEIMARK_SACKER else 4.0)
    assert np.all(c.stable[:i + 1]) and not np.any(c.stable[i + 1:])


# --------------------------------------------------------------------------
# the circle map: the tongues 0/1 and 1/2
# --------------------------------------------------------------------------
def _lift(th, om, K):
    return th + om - K / TAU * np.sin(TAU * th)


def half_tongue_edge(K, side):
    """(theta_0, Omega) of the fold of the period-2 orbit of the 1/2 tongue at K, by fsolve on
    F(F(theta)) = theta + 1, F'(theta) F'(F(theta)) = 1 (the lift; independent of the package)."""
    def G(z):
        th, om = z
        t1 = _lift(th, om, K)
        return [_lift(t1, om, K) - th - 1, (1 - K * np.cos(TAU * th)) * (1 - K * np.cos(TAU * t1)) - 1]
    def DG(z):
        th, om = z
        t1 = _lift(th, om, K)
        d0, d1 = 1 - K * math.cos(TAU * th), 1 - K * math.cos(TAU * t1)
        s0, s1 = TAU * K * math.sin(TAU * th), TAU * K * math.sin(TAU * t1)
        return np.array([[d1 * d0 - 1, d1 + 1], [s0 * d1 + d0 * s1 * d0, d0 * s1]])
    guess = [0.125, 0.5 + K ** 2 / (8 * math.pi)] if side > 0 else [0.375, 0.5 - K ** 2 / (8 * math.pi)]
    z = fsolve(G, guess, fprime=DG, xtol=1e-12)
    for _ in range(3):          # Newton polish to rounding
        z = z - np.linalg.solve(DG(z), G(z))
    assert np.max(np.abs(G(z))) < 1e-14
    return z


def test_circle_map_tongue_boundaries():
    """0/1 tongue: fixed points sin(2 pi theta) = 2 pi Omega / K with multiplier 1 - K cos(2 pi theta):
    folds exactly at Omega = +-K/(2 pi) (asserted 1e-12 over K in [0.05, 0.95]). 1/2 tongue: the folds
    of the period-2 orbit, continued as period-2 fold curves from K = 0.5 over K in [0.1, 0.9]: at
    every point Omega equals the independent root-find at that K to 1e-11, and the small-K expansion
    Omega = 1/2 +- K^2/(8 pi) + O(K^4) (second-order averaging of P^2) holds to 0.05 K^4 at K = 0.1."""
    for sign in (1, -1):
        th = 0.25 if sign > 0 else 0.75
        for c in _both_ways(circle, [math.cos(TAU * th), math.sin(TAU * th)], (sign * 0.5 / TAU, 0.5), FOLD,
                            ((-1.0, 1.0), (0.05, 0.95)), tol=1e-13):
            assert c.ok and c.stop_reason == "box" and c.special == (), c.reason
            assert np.max(np.abs(c.params[:, 0] - sign * c.params[:, 1] / TAU)) < 1e-12
    for side in (1, -1):
        th, om = half_tongue_edge(0.5, side)
        ends = []
        for c in _both_ways(circle, [math.cos(TAU * th), math.sin(TAU * th)], (om, 0.5), FOLD, ((0.0, 1.0), (0.1, 0.9)),
                            period=2, tol=1e-13, ds_max=0.05):
            assert c.ok and c.stop_reason == "box" and c.period == 2 and c.special == (), c.reason
            err = max(abs(om_k - half_tongue_edge(K, side)[1]) for om_k, K in c.params)
            assert err < 1e-11, err
            ends.append(c.params[-1])
        K, om_low = ends[1][1], ends[1][0]
        assert K == 0.1 and abs(om_low - 0.5 - side * K ** 2 / (8 * math.pi)) < 0.05 * K ** 4


# --------------------------------------------------------------------------
# codimension-2 points from normal forms: cusp and fold-flip (generalized Henon), GPD
# --------------------------------------------------------------------------
def test_generalized_henon_fold_curve_cusp_fold_flips_and_resonances():
    """MatContM's generalized Henon map x' = y, y' = a - b x - y^2 + R x y + S y^3 (R = S = 1/2),
    continued in (a, b). Its fixed points x = y = xi are the roots of h(xi) = a - (b + 1) xi +
    (R - 1) xi^2 + S xi^3, and the Jacobian [[0, 1], [R xi - b, (R - 2) xi + 3 S xi^2]] has
    det(J - I) = -h'(xi): the fold curve is the double roots, b = -1 - 2(1 - R) xi + 3 S xi^2,
    a = (b + 1) xi - (R - 1) xi^2 - S xi^3. Cusp (triple root, h'' = 0, the fold coefficient a = 0):
    xi = (1 - R)/(3 S) = 1/3, (a, b) = (-S xi^3, -1 - 3 S xi^2) = (-1/54, -7/6). Fold-flip (the other
    multiplier det J = -1, trace 0): xi = 0, (0, -1), and xi = (2 - R)/(3 S) = 1, (1/2, -1/2). R1
    (trace 2): 3 S xi^2 + (R - 2) xi - 2 = 0, xi = (3/2 +- sqrt(57/4))/3. All located to 1e-9 in
    that order along the curve from xi = 0.5 (the curve to 1e-10)."""
    R = S = 0.5
    tangent = generalized_henon(R, S)

    def on_fold(xi):
        b = -1 - 2 * (1 - R) * xi + 3 * S * xi ** 2
        return np.array([(b + 1) * xi - (R - 1) * xi ** 2 - S * xi ** 3, b])

    r1 = [(1.5 - math.sqrt(57 / 4)) / 3, (1.5 + math.sqrt(57 / 4)) / 3]
    box = ((-10.0, 10.0), (-3.0, 3.0))
    xi0 = 0.5
    both = [bifurcation_curve(tangent, [xi0, xi0], on_fold(xi0), FOLD, box, tol=1e-12, direction=dr, ds_max=0.05)
            for dr in ((1, 0), (-1, 0))]
    found = []
    for c in both:
        assert c.ok and c.stop_reason == "box", c.reason
        assert np.max(np.abs(c.params - np.array([on_fold(xi) for xi in c.x[:, 0]]))) < 1e-10
        assert np.max(np.abs(c.x[:, 0] - c.x[:, 1])) < 1e-10
        found += [(s.kind, s.x[0], s) for s in c.special]
    found.sort(key=lambda e: e[1])
    expected = [(RESONANCE_1_1, r1[0]), (FOLD_FLIP, 0.0), (CUSP, 1 / 3), (FOLD_FLIP, 1.0), (RESONANCE_1_1, r1[1])]
    assert [k for k, _, _ in found] == [k for k, _ in expected], [(k, xi) for k, xi, _ in found]
    for (_, xi, s), (_, xi_exp) in zip(found, expected):
        assert s.ok and abs(xi - xi_exp) < 1e-9 and np.max(np.abs(s.params - on_fold(xi_exp))) < 1e-9
    cusp = found[2][2]
    assert abs(cusp.normal_form) < 1e-6 and np.max(np.abs(cusp.params - (-1 / 54, -7 / 6))) < 1e-9


def test_generalized_period_doubling_where_the_flip_coefficient_vanishes():
    """u -> (-(1 + mu) u1 + u1^2 + beta u1^3 + gamma u1 u2, u2/2 + u1^2), in skewed moving coordinates
    (skewed_flip). Its flip curve is mu = 0 for every beta. Centre manifold u2 = 2 u1^2 + O(u1^3)
    (from h(-u1) = h(u1)/2 + u1^2), so on it u1 -> -u1 + u1^2 + (beta + 2 gamma) u1^3, and for
    -x + a x^2 + b x^3 the second iterate is x - 2 (a^2 + b) x^3: the flip coefficient
    c = 1 + beta + 2 gamma vanishes, a GPD, at beta = -1 - 2 gamma = -2 for gamma = 1/2. The curve
    from beta = 0 down to -4: mu = 0 to 1e-10, the GPD at beta = -2 to 1e-7 (the third derivative
    is a second difference of Jacobians: rounding ~ 1e-16/h^2 = 1e-8), c > 0 above and < 0 below."""
    tangent = skewed_flip(0.5)
    ds = np.array([[0.3, 0.2], [-0.2, 0.1]])
    c = bifurcation_curve(tangent, ds @ [0.0, 0.0], (0.0, 0.0), PERIOD_DOUBLING, ((-1.0, 1.0), (-4.0, 1.0)),
                          direction=(0, -1), tol=1e-12, ds_max=0.2)
    assert c.ok and c.stop_reason == "box", c.reason
    assert np.max(np.abs(c.params[:, 0])) < 1e-10
    assert np.max(np.abs(c.x - c.params @ ds.T)) < 1e-10
    assert [s.kind for s in c.special] == [GENERALIZED_PERIOD_DOUBLING]
    gpd = c.special[0]
    assert gpd.ok and abs(gpd.params[1] + 2) < 1e-7 and abs(gpd.params[0]) < 1e-10
    beta = c.params[:, 1]
    assert np.all(c.normal_form[beta > -1.9] > 0) and np.all(c.normal_form[beta < -2.1] < 0)


def resonance_1_1_normal_form(s):
    """A map with a 1:1 resonance built on a published normal form: the unit Euler step of the
    Bogdanov-Takens normal form xi' = eta, eta' = beta1 + beta2 xi + xi^2 + s xi eta (Kuznetsov,
    *Elements of Applied Bifurcation Theory*, 3rd ed., Springer 2004, Sec. 8.4; Sec. 9.5.2
    approximates the 1:1 resonance of maps by that flow): xi' = xi + eta,
    eta' = eta + beta1 + beta2 xi + xi^2 + s xi eta; p = (beta1, beta2)."""
    def tangent(x, p):
        b1, b2 = p
        xi, eta = x
        return (np.array([xi + eta, eta + b1 + b2 * xi + xi ** 2 + s * xi * eta]),
                np.array([[1.0, 1.0], [b2 + 2 * xi + s * eta, 1 + s * xi]]),
                np.array([[0.0, 0.0], [1.0, xi]]))
    return tangent


def test_resonance_1_1_normal_form_ns_curve_ends_on_the_fold_curve():
    """The codimension-2 point of a published normal form: the 1:1 resonance at beta = 0 of the map
    above (s = -1), where the NS curve ends on the fold curve. Derived here: fixed
    points eta = 0, xi0^2 + beta2 xi0 + beta1 = 0; Jacobian [[1, 1], [beta2 + 2 xi0, 1 + s xi0]].
    Fold (det(J - I) = -(beta2 + 2 xi0) = 0): (beta1, beta2) = (xi0^2, -2 xi0), its other multiplier
    1 + s xi0 = 1 - xi0: R1 at xi0 = 0, beta = (0, 0), and LPPD at xi0 = 2, (4, -4). NS (det = 1:
    s xi0 = beta2 + 2 xi0): (beta1, beta2) = (2 xi0^2, -3 xi0) with kappa = trace/2 = 1 - xi0/2, so
    R1 (kappa = 1) at xi0 = 0 -- the same point (0, 0) --, R4 at xi0 = 2 (8, -6), R3 at 3 (18, -9),
    R2 at 4 (32, -12), the tongue p/q at xi0 = 2 (1 - cos 2 pi p/q); past R1 (xi0 < 0) and R2 the
    curve goes on as a neutral saddle. From xi0 = 1.2 both ways over beta1 in [-1, 40], beta2 in
    [-13, 1]: both curves to 1e-10, kappa to 1e-10, every codim-2 point to 1e-9 in order (the NS
    curve's R1 to 1e-7 in xi: the NS defining system is singular there, 3.3e-8 reached), and the fold
    curve's R1 is the NS curve's."""
    tangent = resonance_1_1_normal_form(-1.0)
    box = ((-1.0, 40.0), (-13.0, 1.0))
    tongue = lambda p, q: 2 * (1 - math.cos(TAU * p / q))  # noqa: E731
    xi0 = 1.2
    ns = [bifurcation_curve(tangent, [xi0, 0.0], (2 * xi0 ** 2, -3 * xi0), NEIMARK_SACKER, box, direction=dr,
                            tol=1e-12, ds_max=0.05, max_denominator=6) for dr in ((0, -1), (0, 1))]
    expected = [[(ARNOLD_TONGUE, tongue(1, 5), "1/5"), (RESONANCE_1_4, 2.0, ""), (RESONANCE_1_3, 3.0, ""),
                 (ARNOLD_TONGUE, tongue(2, 5), "2/5"), (RESONANCE_1_2, 4.0, "")],
                [(ARNOLD_TONGUE, 1.0, "1/6"), (RESONANCE_1_1, 0.0, "")]]
    for c, exp in zip(ns, expected):
        assert c.ok and c.stop_reason == "box" and c.kind == NEIMARK_SACKER, c.reason
        xi = c.x[:, 0]
        assert np.max(np.abs(c.x[:, 1])) < 1e-10
        assert np.max(np.abs(c.params - np.c_[2 * xi ** 2, -3 * xi])) < 1e-10
        assert np.max(np.abs(c.kappa - (1 - xi / 2))) < 1e-10
        got = [(s.kind, s.detail) for s in c.special]
        assert got == [(k, d) for k, _, d in exp], got
        for sp, (kind, x_exp, _) in zip(c.special, exp):
            # the NS system is singular at R1 (the pair's two eigenvectors merge): 3.3e-8 in xi reached there
            err = 1e-7 if kind == RESONANCE_1_1 else 1e-9
            assert sp.ok and abs(sp.x[0] - x_exp) < err, (sp.kind, sp.x)
            assert np.max(np.abs(sp.params - (2 * x_exp ** 2, -3 * x_exp))) < 3 * err
    r1_ns = ns[1].special[-1]
    fold = [bifurcation_curve(tangent, [xi0, 0.0], (xi0 ** 2, -2 * xi0), FOLD, box, direction=dr, tol=1e-12,
                              ds_max=0.05) for dr in ((0, -1), (0, 1))]
    found = []
    for c in fold:
        assert c.ok and c.stop_reason == "box", c.reason
        assert np.max(np.abs(c.params - np.c_[c.x[:, 0] ** 2, -2 * c.x[:, 0]])) < 1e-10
        found += [(sp.kind, sp) for sp in c.special]
    assert [k for k, _ in found] == [FOLD_FLIP, RESONANCE_1_1], [k for k, _ in found]
    lppd, r1_fold = found[0][1], found[1][1]
    assert np.max(np.abs(lppd.params - (4.0, -4.0))) < 1e-9
    assert np.max(np.abs(r1_fold.params)) < 1e-9
    assert np.max(np.abs(r1_fold.params - r1_ns.params)) < 3e-7


# --------------------------------------------------------------------------
# event curves
# --------------------------------------------------------------------------
def test_event_curve_of_the_period_two_orbit_touching_x_zero():
    """Henon's period-2 orbit has x1 + x2 = (1 - b)/a and x1 x2 = ((1 - b)^2 - a)/a^2: its smaller
    x is 0 exactly on a = (1 - b)^2 (inside the orbit's existence a > 3 (1 - b)^2 / 4). The event
    min(x over the orbit) continued from b = 0.3 over b in [-0.8, 0.8] matches it to 1e-10 (the
    event's derivative by differences, event_step 1e-6), with the event function as the plain
    callable and as event_many."""
    def smallest_x(x, p):
        return min(x[0], henon(x, p)[0][0])

    def smallest_many(X, P):
        return np.array([smallest_x(x, p) for x, p in zip(X, P)])

    b = 0.3
    a = (1 - b) ** 2
    x0 = np.array([0.0, b * (1 - b) / a])
    for kw in ({}, {"event_many": smallest_many}):
        for dr in ((0, 1), (0, -1)):
            c = event_curve(henon, x0, (a, b), smallest_x, ((0.0, 5.0), (-0.8, 0.8)), period=2, direction=dr,
                            tol=1e-12, **kw)
            assert c.ok and c.stop_reason == "box" and c.kind == "grazing" and c.period == 2, c.reason
            assert np.max(np.abs(c.params[:, 0] - (1 - c.params[:, 1]) ** 2)) < 1e-10
            assert np.max(np.abs(c.x[:, 0])) < 1e-10
            assert c.special == ()


def test_event_curve_meets_the_neimark_sacker_curve():
    """The predator-prey map's coexistence point has x = beta for every alpha: the event
    x - 0.4 = 0 is the line beta = 0.4, which meets the NS curve alpha (1 - 2 beta) = 1 at alpha = 5
    (and det(J + I) = 3 + alpha - 3 alpha beta = 0 at alpha = 15, outside). Continued in alpha from
    3 to 8: beta = 0.4 to 1e-12 and one NS crossing at (5, 0.4) to 1e-9."""
    c = event_curve(predator_prey, [0.4, 3 * 0.6 - 1], (3.0, 0.4), lambda x, p: x[0] - 0.4, ((3.0, 8.0), (0.1, 0.9)),
                    direction=(1, 0), tol=1e-12)
    assert c.ok and c.stop_reason == "box", c.reason
    assert np.max(np.abs(c.params[:, 1] - 0.4)) < 1e-12
    assert [s.kind for s in c.special] == [NEIMARK_SACKER]
    assert np.max(np.abs(c.special[0].params - (5.0, 0.4))) < 1e-9


# --------------------------------------------------------------------------
# arguments and failures
# --------------------------------------------------------------------------
def test_bad_arguments_name_the_argument():
    x0, p0, box = henon_fixed_point(0.37, 0.3), (0.37, 0.3), ((-5, 10), (-1, 1))
    for kwargs, name in (({"kind": "cusp"}, "kind"), ({"box": ((1, 0), (-1, 1))}, "box"),
                         ({"p0": (20.0, 0.3)}, "p0"), ({"p0": (1.0,)}, "p0"), ({"direction": (0, 0)}, "direction"),
                         ({"hessian_step": 0.0}, "hessian_step"), ({"period": 0}, "period"), ({"ds_max": -1}, "ds_max")):
        args = {"kind": PERIOD_DOUBLING, "box": box, "p0": p0, **kwargs}
        with pytest.raises(ParameterError) as e:
            bifurcation_curve(henon, x0, args.pop("p0"), args.pop("kind"), args.pop("box"), **args)
        assert e.value.name == name
    with pytest.raises(ParameterError) as e:
        event_curve(henon, x0, p0, "not callable", box)
    assert e.value.name == "event"
    with pytest.raises(ParameterError) as e:
        fix_parameter(henon, 2, 0.3)
    assert e.value.name == "index"


def test_a_start_far_from_any_curve_fails_with_a_reason():
    """Henon at (a, b) = (0.1, 0.3) has no flip anywhere near; from there the start either fails to
    converge or lands outside a tight box: ok False, stop 'start', no points."""
    c = bifurcation_curve(henon, henon_fixed_point(0.1, 0.3), (0.1, 0.3), PERIOD_DOUBLING, ((0.0, 0.2), (0.2, 0.4)))
    assert not c.ok and c.stop_reason == "start" and c.params.shape == (0, 2) and c.reason


@pytest.mark.parametrize("kind", [FOLD, NEIMARK_SACKER])
def test_reused_derivatives_give_the_same_curve_and_codim2_points_for_fewer_evaluations(kind):
    """reuse_derivatives=True (the extra rows' second derivatives of a corrector's first iterate
    kept for its later ones) on the generalized Henon fold curve from xi = 0.5 towards decreasing a
    (CP at (-1/54, -7/6), LPPD at (0, -1), R1 at xi = (3/2 - sqrt(57/4))/3: the closed forms of the
    test above) and on the predator-prey NS curve
    (R4 at alpha = 5, R3 at 7): every curve point on the closed form to 1e-10, the same codim-2
    points to 1e-9, in fewer evaluations of the map than without reuse."""
    if kind == FOLD:
        R = S = 0.5
        tangent = generalized_henon(R, S)
        xi = 0.5
        b = -1 - 2 * (1 - R) * xi + 3 * S * xi ** 2
        x0, p0, box = [xi, xi], ((b + 1) * xi - (R - 1) * xi ** 2 - S * xi ** 3, b), ((-1.0, 1.0), (-3.0, 3.0))
        kw = dict(direction=(-1, 0), ds_max=0.05)
    else:
        tangent, al = predator_prey, 4.0
        be = (1 - 1 / al) / 2
        x0, p0, box = [be, al * (1 - be) - 1], (al, be), ((2.0, 7.5), (0.0, 1.0))
        kw = dict(direction=(1, 0), max_denominator=4)

    calls = {}

    def counted(flag):
        def t(x, p):
            calls[flag] = calls.get(flag, 0) + 1
            return tangent(x, p)
        return bifurcation_curve(t, x0, p0, kind, box, tol=1e-12, reuse_derivatives=flag, **kw)

    plain, reused = counted(False), counted(True)
    assert plain.ok and reused.ok and reused.stop_reason == "box", reused.reason
    A, B = reused.params.T
    if kind == FOLD:
        xi = reused.x[:, 0]
        assert np.max(np.abs(B - (-1 - 2 * (1 - R) * xi + 3 * S * xi ** 2))) < 1e-10
        r1 = (1.5 - math.sqrt(57 / 4)) / 3
        b1 = -1 - 2 * (1 - R) * r1 + 3 * S * r1 ** 2
        expected = {(CUSP, -1 / 54, -7 / 6), (FOLD_FLIP, 0.0, -1.0),
                    (RESONANCE_1_1, (b1 + 1) * r1 - (R - 1) * r1 ** 2 - S * r1 ** 3, b1)}
    else:
        assert np.max(np.abs(B - (1 - 1 / A) / 2)) < 1e-10
        expected = {(RESONANCE_1_4, 5.0, 0.4), (RESONANCE_1_3, 7.0, 3 / 7)}
    got = [(s.kind, *s.params) for s in reused.special]
    assert len(got) == len(expected), got
    for k, a, b in expected:
        assert any(g[0] == k and abs(g[1] - a) < 1e-9 and abs(g[2] - b) < 1e-9 for g in got), (k, a, b, got)
    assert [s.kind for s in reused.special] == [s.kind for s in plain.special]
    assert calls[True] < calls[False], calls
