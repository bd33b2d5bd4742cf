"""Tests for analysis.response: jumps of a forced Duffing oscillator against harmonic balance,
and region detection on synthetic data (numpy/scipy only, no MuJoCo)."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from analysis.frequency_response import Jump, Region, find_jumps, find_regions, strobe_spread
from analysis.validate import ParameterError

# ----------------------------------------------------------------------------- Duffing: harmonic balance
# x'' + 2 zeta x' + x + gamma x^3 = F cos(Omega t).  With these values the nonlinearity at the upper
# fold is gamma a^2 ~ 0.6, for which single-harmonic balance is off by a few 1e-3 in frequency
# (Lindstedt: backbone error ~ 3 (gamma a^2)^2 / 256 = 0.004), below the 0.01 grid step; the test
# measures this error on the simulated branches instead of assuming it.

ZETA, GAMMA, FORCE = 0.05, 0.1, 0.3
DF = 0.01  # frequency step of the sweep
KAPPA = 0.75 * GAMMA


def _hb_cubic(w):
    """Coefficients of the HB equation as a cubic in u = a^2: k^2 u^3 + 2 s k u^2 + (s^2 + c^2) u - F^2."""
    s, c = 1.0 - w * w, 2.0 * ZETA * w
    return KAPPA**2, 2 * s * KAPPA, s * s + c * c, -FORCE**2


def _hb_discriminant(w):
    a, b, c, d = _hb_cubic(w)
    return 18 * a * b * c * d - 4 * b**3 * d + b * b * c * c - 4 * a * c**3 - 27 * a * a * d * d


def _hb_amplitudes(w):
    r = np.roots(_hb_cubic(w))
    r = r[(np.abs(r.imag) < 1e-9 * np.abs(r)) & (r.real > 0)].real
    return np.sort(np.sqrt(r))


def _hb_folds():
    """(lower fold, upper fold): where the discriminant of the HB cubic changes sign."""
    w = np.linspace(0.5, 2.0, 3001)
    disc = _hb_discriminant(w)
    idx = np.nonzero(np.diff(np.sign(disc)))[0]
    assert idx.size == 2, "expected exactly two folds (one hysteresis band)"
    return tuple(brentq(_hb_discriminant, w[i], w[i + 1], xtol=1e-14) for i in idx)


def _hb_frequencies(a):
    """The (up to two) frequencies at which the HB curve has amplitude a: a quadratic in Omega^2."""
    c0 = 1.0 + KAPPA * a * a
    b = c0 - 2 * ZETA**2
    disc = b * b - c0 * c0 + (FORCE / a) ** 2
    if disc < 0:
        return np.array([])
    w2 = np.array([b - math.sqrt(disc), b + math.sqrt(disc)])
    return np.sqrt(w2[w2 > 0])


def test_harmonic_balance_folds_bound_the_three_solution_band():
    lo, hi = _hb_folds()
    assert 1.0 < lo < hi
    assert _hb_amplitudes(0.5 * (lo + hi)).size == 3
    assert _hb_amplitudes(lo - 0.01).size == 1 and _hb_amplitudes(hi + 0.01).size == 1
    assert GAMMA * _hb_amplitudes(hi - 1e-6)[-1] ** 2 < 0.7  # nonlinearity strength at the upper fold


# ----------------------------------------------------------------------------- Duffing: stepped-sine sweep


def _duffing_sweep(freqs, n_periods=80, n_sub=48):
    """Stepped-sine sweep with fixed-step RK4: state carried over, forcing phase continuous.

    Each step dwells n_periods forcing periods (n_sub RK4 steps each); amplitude = max|x| over
    the second half of the dwell (parabolic refinement around the largest sample).
    """
    x = v = 0.0
    phase = 0.0
    z2, g, F = 2 * ZETA, GAMMA, FORCE
    amps = []
    for w in freqs:
        h = 2 * math.pi / w / n_sub
        n_tot = n_periods * n_sub
        rec = []
        for n in range(n_tot):
            tt = n * h
            f1 = F * math.cos(w * tt + phase)
            f2 = F * math.cos(w * (tt + 0.5 * h) + phase)
            f4 = F * math.cos(w * (tt + h) + phase)
            a1 = f1 - z2 * v - x - g * x * x * x
            x2, v2 = x + 0.5 * h * v, v + 0.5 * h * a1
            a2 = f2 - z2 * v2 - x2 - g * x2 * x2 * x2
            x3, v3 = x + 0.5 * h * v2, v + 0.5 * h * a2
            a3 = f2 - z2 * v3 - x3 - g * x3 * x3 * x3
            x4, v4 = x + h * v3, v + h * a3
            a4 = f4 - z2 * v4 - x4 - g * x4 * x4 * x4
            x += h / 6 * (v + 2 * v2 + 2 * v3 + v4)
            v += h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
            if n >= n_tot // 2:
                rec.append(x)
        phase = math.fmod(phase + w * h * n_tot, 2 * math.pi)
        y = np.abs(np.asarray(rec))
        i = int(np.clip(np.argmax(y), 1, y.size - 2))
        den = y[i - 1] - 2 * y[i] + y[i + 1]
        amps.append(y[i] - 0.125 * (y[i + 1] - y[i - 1]) ** 2 / den if den < 0 else y[i])
    return np.array(amps)


def _branch_frequency_error(freqs, amps, folds):
    """Max horizontal distance of simulated (Omega, amp) points to the HB curve, >= 2 steps from the folds."""
    errs = []
    for w, a in zip(freqs, amps):
        if min(abs(w - folds[0]), abs(w - folds[1])) < 2 * DF:
            continue
        ws = _hb_frequencies(a)
        if ws.size:
            errs.append(np.min(np.abs(ws - w)))
    return max(errs)


@pytest.mark.parametrize("offset", [0.0, 0.0075])  # 0.0075: the fall spreads over two steps (merged)
def test_duffing_stepped_sine_jumps_at_harmonic_balance_folds(offset):
    lo, hi = _hb_folds()  # 1.15178, 1.21159
    freqs = np.round(np.arange(0.95, 1.30 + 1e-9, DF) + offset, 10)
    amp_up = _duffing_sweep(freqs)
    amp_dn = _duffing_sweep(freqs[::-1])

    # accuracy of single-harmonic balance for this gamma, measured on both sweeps' branches
    e_hb = max(_branch_frequency_error(freqs, amp_up, (lo, hi)),
               _branch_frequency_error(freqs[::-1], amp_dn, (lo, hi)))
    assert e_hb < DF, e_hb  # HB is accurate to better than the grid step

    up = find_jumps(freqs, amp_up)
    dn = find_jumps(freqs[::-1], amp_dn)
    assert len(up) == 1 and len(dn) == 1, (up, dn)
    (ju,), (jd,) = up, dn
    assert ju.size < 0 and jd.size > 0  # fall off the upper branch going up; jump up going down
    assert ju.f_before < ju.f_after and jd.f_before > jd.f_after
    # tolerance: one grid step (where in the step the fold falls, plus one step of stepped-sine lag)
    # plus the measured HB frequency error
    assert abs(ju.f_mid - hi) <= DF + e_hb, (ju, hi, e_hb)
    assert abs(jd.f_mid - lo) <= DF + e_hb, (jd, lo, e_hb)
    # both branches seen on the two sweeps in the hysteresis band
    band = (freqs > lo + DF) & (freqs < hi - DF)
    assert np.all(amp_up[band] > 1.5) and np.all(amp_dn[::-1][band] < 1.5)


# ----------------------------------------------------------------------------- jumps: synthetic data


def _linear_amp(f, zeta):
    return 1.0 / np.sqrt((1 - f * f) ** 2 + (2 * zeta * f) ** 2)


@pytest.mark.parametrize("zeta,df", [(0.05, 0.01), (0.1, 0.02), (0.2, 0.05), (0.05, 0.005)])
def test_smooth_linear_response_has_no_jumps(zeta, df):
    f = np.arange(0.3, 2.0, df)
    assert find_jumps(f, _linear_amp(f, zeta)) == []
    assert find_jumps(f[::-1], _linear_amp(f[::-1], zeta)) == []


def test_synthetic_jumps_found_exactly():
    rng = np.random.default_rng(3)
    f = np.arange(0.5, 2.0 + 1e-9, 0.01)
    amp = _linear_amp(f, 0.3) * (1 + 1e-3 * rng.standard_normal(f.size))
    amp[f > 1.234] *= 0.4  # a drop between 1.23 and 1.24
    amp[f > 1.705] += 0.8  # a rise between 1.70 and 1.71
    jumps = find_jumps(f, amp)
    assert [(round(j.f_before, 2), round(j.f_after, 2)) for j in jumps] == [(1.23, 1.24), (1.70, 1.71)]
    assert jumps[0].size < 0 < jumps[1].size
    assert isinstance(jumps[0], Jump) and jumps[0].index == 73
    assert jumps[0].amp_before == amp[73] and jumps[0].amp_after == amp[74]
    # sweep-down order: same places, reversed
    down = find_jumps(f[::-1], amp[::-1])
    assert [(round(j.f_before, 2), round(j.f_after, 2)) for j in down] == [(1.71, 1.70), (1.24, 1.23)]
    # thresholds
    assert len(find_jumps(f, amp, abs_threshold=0.7)) == 1  # only the +0.8 rise (the drop is ~0.6)
    assert find_jumps(f, amp, rel_threshold=0.9) == []


def test_jump_spread_over_two_steps_is_merged():
    f = np.arange(1.0, 1.2, 0.01)
    amp = np.where(f < 1.1, 2.0, 0.5)
    amp[10] = 1.0  # half-way fall at 1.10
    (j,) = find_jumps(f, amp)
    assert (round(j.f_before, 2), round(j.f_after, 2), j.amp_before, j.amp_after) == (1.09, 1.11, 2.0, 0.5)


# ----------------------------------------------------------------------------- regions


def test_period_two_band_found_with_bounds():
    rng = np.random.default_rng(5)
    f = np.round(np.arange(0.5, 2.0 + 1e-9, 0.01), 10)
    amp = _linear_amp(f, 0.3)
    spread = 1e-6 * rng.random(f.size)  # period-1: numerical noise only
    period = np.ones(f.size, dtype=int)
    p2 = (f >= 1.10) & (f <= 1.30)
    irr = (f >= 1.60) & (f <= 1.65)
    spread[p2] = 0.2 * amp[p2]
    period[p2] = 2
    spread[irr] = 0.5
    period[irr] = 0
    regions = find_regions(f, spread, amp, period=period)
    assert regions == [Region(1.10, 1.30, "period-2", 21), Region(1.60, 1.65, "irregular", 6)]
    # sweep down: same bounds (f_lo <= f_hi), sweep order
    down = find_regions(f[::-1], spread[::-1], amp[::-1], period=period[::-1])
    assert [(r.f_lo, r.f_hi, r.kind) for r in down] == [(1.60, 1.65, "irregular"), (1.10, 1.30, "period-2")]
    # without the period array: same intervals from the spread, kind unknown
    nop = find_regions(f, spread, amp)
    assert [(r.f_lo, r.f_hi, r.kind) for r in nop] == [(1.10, 1.30, "irregular"), (1.60, 1.65, "irregular")]
    # adjacent bands of different kinds stay separate; min_steps drops a lone outlier
    period2 = period.copy()
    period2[f == 1.31] = 4
    period2[f == 1.90] = 0
    kinds = [(r.f_lo, r.f_hi, r.kind) for r in find_regions(f, spread, amp, period=period2, min_steps=2)]
    assert kinds == [(1.10, 1.30, "period-2"), (1.60, 1.65, "irregular")]
    kinds = [(r.f_lo, r.f_hi, r.kind) for r in find_regions(f, spread, amp, period=period2)]
    assert kinds == [(1.10, 1.30, "period-2"), (1.31, 1.31, "period-4"), (1.60, 1.65, "irregular"),
                     (1.90, 1.90, "irregular")]
    assert find_regions(f, spread[:] * 0, amp) == []


def test_strobe_spread():
    # period-2 strobe points alternating 1.3 / 0.7 (and their rates): the spread is the larger range
    pts = np.c_[np.tile([1.3, 0.7], 10), np.tile([0.1, -0.2], 10)]
    assert strobe_spread(pts) == pytest.approx(0.6, abs=1e-15)
    assert strobe_spread(np.ones(10)) == 0.0


# ----------------------------------------------------------------------------- bad input


def test_bad_input_raises_value_error():
    f = np.linspace(1, 2, 11)
    a = np.ones(11)
    with pytest.raises(ParameterError, match=r"amp must be an array of shape \(len\(f\),\) = \(11,\), got \(10,\)"):
        find_jumps(f, a[:-1])
    with pytest.raises(ParameterError, match="f must be strictly monotonic"):
        find_jumps(np.r_[f[:5], f[4:9], f[10]], a)
    with pytest.raises(ValueError, match="at least 2"):
        find_jumps(f[:1], a[:1])
    with pytest.raises(ValueError, match=r"rel_threshold must be in \[0, 1\]"):
        find_jumps(f, a, rel_threshold=1.5)
    with pytest.raises(ValueError, match="abs_threshold must be a finite number >= 0"):
        find_jumps(f, a, abs_threshold=-1)
    with pytest.raises(ValueError, match="local_factor must be >= 1"):
        find_jumps(f, a, local_factor=0.5)
    with pytest.raises(ValueError, match="window must be an integer >= 1"):
        find_jumps(f, a, window=0)
    with pytest.raises(ParameterError, match=r"spread must be >= 0 at every step, got -1\.0"):
        find_regions(f, -a, a)
    with pytest.raises(ParameterError, match=r"spread must be an array of shape \(len\(f\),\) = \(11,\), got \(3,\)"):
        find_regions(f, a[:3], a)
    with pytest.raises(ParameterError, match="period must be integers >= 0"):
        find_regions(f, a, a, period=np.full(11, 1.5))
    with pytest.raises(ParameterError, match=r"period must be an array of shape \(len\(f\),\) = \(11,\), got \(3,\)"):
        find_regions(f, a, a, period=np.ones(3, dtype=int))
    with pytest.raises(ValueError, match="min_steps"):
        find_regions(f, a, a, min_steps=0)
    with pytest.raises(ValueError, match="finite"):
        find_jumps(f, np.r_[a[:-1], np.nan])
