"""Tests of analysis.classify on synthetic stroboscopic point sets."""
import math

import numpy as np
import pytest

from analysis.classify import Classification, classify, correlation_dimension, stretching_rate

GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


def periodic_strobe(p, n=300, d=4, noise=1e-7, seed=0):
    """n strobe points cycling through p distinct random points (+ tiny noise)."""
    rng = np.random.default_rng(seed)
    base = rng.uniform(-1.0, 1.0, size=(p, d))
    X = base[np.arange(n) % p]
    return X + noise * rng.standard_normal(X.shape)


def circle_strobe(n=1000, w=GOLDEN, distort=False):
    th = 2.0 * np.pi * w * np.arange(n)
    if distort:  # smooth invariant curve with non-uniform rotation (conjugate to a rotation)
        ph = th + 0.4 * np.sin(th)
        return np.c_[np.cos(ph) + 0.3 * np.cos(2 * ph), 0.5 * np.sin(ph) + 0.1 * np.cos(3 * ph)]
    return np.c_[np.cos(th), np.sin(th)]


def logistic_strobe(n=1000, r=4.0, x0=0.3):
    x = np.empty(n)
    v = x0
    for i in range(200 + n):
        v = r * v * (1.0 - v)
        if i >= 200:
            x[i - 200] = v
    return x[:, None]


def henon_strobe(n=1000):
    X = np.empty((n, 2))
    a = b = 0.1
    for i in range(200 + n):
        a, b = 1.0 - 1.4 * a * a + b, 0.3 * a
        if i >= 200:
            X[i - 200] = a, b
    return X


@pytest.mark.parametrize("p", [1, 2, 3])
def test_periodic_with_tiny_noise(p):
    # noise 1e-7 on an O(1) orbit: recurrence error ~1e-7 << tol = 1e-3
    c = classify(periodic_strobe(p))
    assert isinstance(c, Classification)
    assert c.label == "periodic" and c.period == p
    assert c.recurrence_error < 1e-5
    assert not c.used_lambda


def test_periodic_smallest_period_and_lambda_ignored():
    # period 2 also recurs at 4, 6, ...: the smallest is reported.  A supplied
    # negative lambda1 (stable periodic orbit) is consistent and not needed.
    c = classify(periodic_strobe(2, seed=3), lambda1=-0.2, lambda1_err=0.01)
    assert c.label == "periodic" and c.period == 2


def test_period_longer_than_max_period():
    X = periodic_strobe(7)
    c = classify(X, max_period=5, lambda1=-0.3, lambda1_err=0.01)
    # no recurrence <= 5 cycles, but lambda1 < 0 beyond 2 sigma -> stable periodic
    assert c.label == "periodic" and c.period is None and "period > 5" in c.evidence
    assert classify(X, max_period=8).period == 7


def test_noise_above_tolerance_is_not_periodic():
    # period-1 cluster with 1 % noise on an O(1) point is not periodic at tol 1e-3
    c = classify(periodic_strobe(1, noise=1e-2), lambda1=0.5, lambda1_err=0.01)
    assert c.label == "chaotic"


def test_quasi_periodic_with_lambda():
    c = classify(circle_strobe(), lambda1=0.0, lambda1_err=0.01)
    assert c.label == "quasi-periodic" and c.period is None and c.used_lambda
    # structure measures: a curve (D2 ~ 1, measured 1.09) without stretching
    assert 0.8 < c.correlation_dimension < 1.3
    assert abs(c.stretching) < 0.05


def test_quasi_periodic_structure_only():
    for distort in (False, True):
        c = classify(circle_strobe(distort=distort))
        assert c.label == "quasi-periodic", c.evidence
        assert "structure" in c.evidence and not c.used_lambda


def test_chaotic_logistic_and_henon():
    lx = logistic_strobe()
    c = classify(lx, lambda1=math.log(2.0), lambda1_err=0.01)
    assert c.label == "chaotic" and c.period is None and c.used_lambda
    # without lambda1 the strobe itself shows stretching ~ ln 2 per cycle
    c = classify(lx)
    assert c.label == "chaotic" and "structure" in c.evidence
    assert c.stretching == pytest.approx(math.log(2.0), abs=0.1)  # measured 0.693
    h = henon_strobe()
    c = classify(h, lambda1=0.42, lambda1_err=0.005)
    assert c.label == "chaotic"
    c = classify(h)
    assert c.label == "chaotic"
    assert c.stretching == pytest.approx(0.42, abs=0.1)  # measured 0.45


def test_evidence_names_the_unit_and_what_the_significance_test_decided():
    """A positive lambda1 within 2 standard errors of 0 is labelled quasi-periodic on a curve: the
    evidence says so on one line, with lambda1's unit and the rule a chaotic label needs."""
    c = classify(circle_strobe(), lambda1=0.11, lambda1_err=0.06, lambda_unit="1/s")
    assert c.label == "quasi-periodic"
    assert "lambda1 = 0.11 +- 0.06 1/s (+- 1 standard error) is not significantly nonzero" in c.evidence
    assert "|lambda1| <= max(2 stderr, lambda_tol) = 0.12 1/s" in c.evidence
    assert "chaotic needs lambda1 > 0.12 1/s or a stretching > 0.1 nats/cycle" in c.evidence
    assert "\n" not in c.evidence
    # beyond the band: significantly positive, chaotic; the default unit is the caller's 1/time
    c = classify(circle_strobe(), lambda1=0.13, lambda1_err=0.06)
    assert c.label == "chaotic" and "> max(2 stderr, lambda_tol) = 0.12 per unit time: significantly positive" in c.evidence
    c = classify(periodic_strobe(7), max_period=5, lambda1=-0.3, lambda1_err=0.01, lambda_unit="per cycle")
    assert "lambda1 = -0.3 +- 0.01 per cycle" in c.evidence and "< -max(2 stderr, lambda_tol) = -0.02 per cycle" in c.evidence


def test_lambda_near_zero_but_stretching_is_chaotic_not_quasi():
    # Henon points with a lambda1 "consistent with 0" (poorly converged):
    # the strobe shows stretching, so it must not be called quasi-periodic
    c = classify(henon_strobe(), lambda1=0.01, lambda1_err=0.01)
    assert c.label == "chaotic" and "weakly" in c.evidence


def test_divergent():
    X = circle_strobe(200)
    X[150] = np.nan
    assert classify(X).label == "divergent"
    X = circle_strobe(200)
    X[10, 1] = np.inf
    c = classify(X, lambda1=0.1)
    assert c.label == "divergent" and "non-finite" in c.evidence


def test_bad_input():
    with pytest.raises(ValueError, match="N >= 4"):
        classify(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="max_period"):
        classify(circle_strobe(100), max_period=0)
    with pytest.raises(ValueError, match="lambda1"):
        classify(circle_strobe(20))  # non-periodic, too few points, no lambda1
    with pytest.raises(ValueError, match="lambda1_err"):
        classify(circle_strobe(100), lambda1=0.0, lambda1_err=-1.0)


def test_structure_measures():
    # D2 of a random 2-D cloud ~2 (measured 1.95), of a circle ~1 (measured 1.09)
    rng = np.random.default_rng(2)
    assert correlation_dimension(rng.random((1000, 2))) == pytest.approx(2.0, abs=0.2)
    assert correlation_dimension(circle_strobe()) == pytest.approx(1.0, abs=0.2)
    # a rigid rotation is an isometry: stretching exactly 0 up to round-off
    assert abs(stretching_rate(circle_strobe())) < 1e-10
