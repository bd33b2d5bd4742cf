"""Wolf et al. (1985) from a scalar series (analysis.wolf) and its surrogate test of determinism
(analysis.surrogates), against series whose answer is known.

Reference values: Lorenz (10, 28, 8/3) lambda1 = 0.906 1/s = 1.307 bits/s; Henon (1.4, 0.3)
0.4192 per iteration; a quasi-periodic two-tone signal 0. Noise has no exponent, but Wolf's method
gives it a positive one (white noise ~9 1/s, AR(1) noise ~4 1/s at the settings below): the
surrogate test must catch both. docs/lyapunov.md.
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.signal import lfilter

from analysis.exponents import BITS_PER_NAT
from analysis.surrogates import MIN_SURROGATES, determinism, iaaft, prediction_error
from analysis.validate import ParameterError
from analysis.wolf import WolfResult, wolf

SIG, RHO, BETA = 10.0, 28.0, 8.0 / 3.0
LORENZ_LAMBDA1 = 0.906
HA, HB = 1.4, 0.3
LORENZ_SETTINGS = dict(dim=3, tau_samples=10, evolve_samples=15)


@pytest.fixture(scope="module")
def lorenz_x():
    dt = 0.01
    t = 20.0 + dt * np.arange(30_000)

    def f(_t, u):
        a, b, c = u
        return [SIG * (b - a), a * (RHO - c) - b, a * b - BETA * c]

    sol = solve_ivp(f, (0.0, t[-1]), [1.0, 1.0, 20.0], method="DOP853", rtol=1e-10, atol=1e-10, t_eval=t)
    return sol.y[0], dt


@pytest.fixture(scope="module")
def lorenz_wolf(lorenz_x):
    x, dt = lorenz_x
    return wolf(x, dt, **LORENZ_SETTINGS)


def _red_noise(seed, n=10_000, phi=0.99):
    """AR(1) noise x[k] = phi x[k-1] + e[k]: linear, strongly correlated (150 samples to decay by
    1/e^1.5), the kind of series that makes nearby embedded points separate slowly."""
    return lfilter([1.0], [1.0, -phi], np.random.default_rng(seed).standard_normal(n))


# --------------------------------------------------------------------------
# known exponents
# --------------------------------------------------------------------------
def test_wolf_lorenz_is_deterministic_and_recovers_the_exponent(lorenz_wolf, lorenz_x):
    x, dt = lorenz_x
    r = lorenz_wolf
    assert isinstance(r, WolfResult) and r.ok and r.reason == ""
    # Wolf reports bits/s; 0.906 nats/s = 1.307 bits/s.  Wolf's method has a
    # ~10 % scatter over embedding/evolution choices (measured 0.79-1.04 over
    # tau in 8..12, evolve 10..20, two initial conditions; 0.949 here), so the
    # tolerance is 15 %.
    assert r.lambda1 == pytest.approx(LORENZ_LAMBDA1, rel=0.15)
    assert r.lambda1_bits == pytest.approx(LORENZ_LAMBDA1 * BITS_PER_NAT, rel=0.15)
    assert r.lambda1 == pytest.approx(r.lambda1_bits / BITS_PER_NAT, rel=1e-14)
    assert r.n_evolutions > 1000 and r.n_replacements > 100
    assert r.max_scale == pytest.approx(0.1 * np.ptp(x)) and r.theiler_samples == 30
    # one unit: running is nats per second like lambda1, and ends on it exactly
    assert r.running[-1] == r.lambda1 and r.times[-1] == pytest.approx(r.n_evolutions * 15 * dt)
    assert r.tau_s == pytest.approx(0.1) and r.evolve_s == pytest.approx(0.15)
    # the surrogate test: Lorenz x predicts 0.15 s ahead ~20x better than linear noise with its spectrum
    t = r.determinism
    assert r.deterministic is True and r.determinism_p == pytest.approx(1 / 20)
    assert t.surrogates == MIN_SURROGATES and t.surrogate_statistics.shape == (MIN_SURROGATES,)
    assert t.statistic < 0.2 < 0.5 < t.surrogate_statistics.min()
    assert "deterministic" in t.describe()


def test_wolf_henon_map():
    # For a map the delay embedding (x_n, x_{n+1}) is the state; evolve = 1.
    x = np.empty(6000)
    a, b = 0.1, 0.1
    for i in range(6200):
        a, b = 1.0 - HA * a * a + b, HB * a
        if i >= 200:
            x[i - 200] = a
    r = wolf(x, 1.0, dim=2, tau_samples=1, evolve_samples=1, theiler_samples=1)
    assert r.lambda1 == pytest.approx(0.4192, rel=0.1)  # measured 0.429 +- 0.005
    assert r.ok and r.deterministic is True


def test_wolf_periodic_signal_near_zero():
    # A quasi-periodic two-tone signal has lambda1 = 0: |estimate| < 0.1 1/s
    # (measured 0.004 +- 0.02), i.e. an order of magnitude below Lorenz.
    t = 0.01 * np.arange(20_000)
    s = np.sin(t) + 0.5 * np.sin(np.sqrt(2.0) * t)
    r = wolf(s, 0.01, dim=3, tau_samples=40, evolve_samples=20, surrogates=0)
    assert abs(r.lambda1) < 0.1


# --------------------------------------------------------------------------
# honesty: noise is reported as noise
# --------------------------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 1])
def test_white_noise_is_indistinguishable_from_its_surrogates_and_not_ok(seed):
    x = np.random.default_rng(seed).standard_normal(10_000)
    r = wolf(x, 0.01, **LORENZ_SETTINGS)
    # Wolf's loop alone gives a large positive number (measured 8.4-9.0 1/s) ...
    assert r.lambda1 > 1.0
    # ... which is not claimed: the series is no more predictable than its surrogates
    assert not r.ok and r.deterministic is False and r.determinism_p > 0.05
    assert "surrogate test of determinism" in r.reason and "indistinguishable" in r.reason
    # iid noise: a nearest-neighbour prediction errs by sqrt(2) std (two independent draws)
    assert r.determinism.statistic == pytest.approx(np.sqrt(2), rel=0.05)


@pytest.mark.parametrize("seed", [0, 1])
def test_red_noise_is_not_mistaken_for_chaos(seed):
    # correlated linear noise is predictable a little (statistic ~0.7 < sqrt 2); a surrogate that
    # did not keep the spectrum (a shuffle) would be far less predictable and the test would
    # reject: here only surrogates with the same spectrum are a fair comparison
    x = _red_noise(seed)
    r = wolf(x, 0.01, **LORENZ_SETTINGS)
    assert r.lambda1 > 1.0 and not r.ok and r.deterministic is False
    assert "surrogate test" in r.reason
    shuffled = np.random.default_rng(seed).permutation(x)
    assert prediction_error(shuffled, 3, 10, 15, 30) > 1.3 > 0.9 > r.determinism.statistic


def _autocorrelation(v, lags=100):
    v = v - v.mean()
    return np.array([np.dot(v[:v.size - k], v[k:]) for k in range(lags)]) / np.dot(v, v)


def test_iaaft_keeps_the_values_and_the_spectrum_and_randomises_the_rest():
    x = _red_noise(3, n=4096, phi=0.95) ** 3  # a static nonlinearity on linear noise: non-Gaussian values
    s = iaaft(x, np.random.default_rng(0))
    np.testing.assert_array_equal(np.sort(s), np.sort(x))           # the same values, exactly
    # the same power spectrum, i.e. autocorrelation: within 0.05 over 100 lags (measured 0.018; a
    # shuffle, which keeps only the values, differs by 0.9, one iteration by 0.28)
    assert np.abs(_autocorrelation(s) - _autocorrelation(x)).max() < 0.05
    assert abs(np.corrcoef(x, s)[0, 1]) < 0.2                       # but not the same series


def test_the_surrogate_test_is_seeded_and_can_be_switched_off(lorenz_x):
    x = _red_noise(4, n=5000)
    kw = dict(dim=3, tau_samples=10, horizon_samples=15, theiler_samples=30)
    a, b, c = determinism(x, seed=7, **kw), determinism(x, seed=7, **kw), determinism(x, seed=8, **kw)
    np.testing.assert_array_equal(a.surrogate_statistics, b.surrogate_statistics)
    assert a.p == b.p and not np.array_equal(a.surrogate_statistics, c.surrogate_statistics)
    # surrogates=0: nothing claimed about determinism, the estimate is Wolf's alone
    r = wolf(x, 0.01, **LORENZ_SETTINGS, surrogates=0)
    assert r.ok and r.deterministic is None and np.isnan(r.determinism_p)
    assert r.determinism.describe().startswith("determinism not tested")
    # the estimate itself does not depend on the test
    assert r.lambda1 == wolf(x, 0.01, **LORENZ_SETTINGS).lambda1
    with pytest.raises(ParameterError, match="surrogates must be 0 .* >= 19"):
        wolf(x, 0.01, **LORENZ_SETTINGS, surrogates=5)


# --------------------------------------------------------------------------
# units and degenerate input
# --------------------------------------------------------------------------
def test_a_20_sample_series_is_refused_naming_the_length_it_needs():
    x = np.random.default_rng(0).standard_normal(20)
    # dim 3, tau 5, evolve 5: theiler max(15, 5) = 15, so (dim-1)*tau + 10*evolve + 2*theiler + 2 = 92
    with pytest.raises(ParameterError, match=r"signal must be a series of at least .* = 92 samples, got 20"):
        wolf(x, 0.01, dim=3, tau_samples=5, evolve_samples=5)


@pytest.mark.parametrize("kw, word", [
    (dict(tau_samples=0), "tau_samples must be an integer >= 1"),
    (dict(tau_samples=2.5), "tau_samples must be an integer >= 1, got 2.5"),
    (dict(evolve_samples=0), "evolve_samples must be an integer >= 1"),
    (dict(evolve_samples=1.5), "evolve_samples must be an integer"),
    (dict(theiler_samples=-1), "theiler_samples must be an integer >= 0"),
    (dict(dim=0), "dim must be an integer >= 1"),
    (dict(dim=12, tau_samples=1000), "longer than the embedding window"),
    (dict(max_angle=2.0), "max_angle must be"),
    (dict(min_scale=1.0, max_scale=0.5), "max_scale must be a finite number > 1"),
    (dict(min_scale=-1.0), "min_scale must be"),
    (dict(seed=-1), "seed must be"),
])
def test_invalid_settings_raise_a_parameter_error_naming_the_argument(kw, word):
    x = np.random.default_rng(0).standard_normal(5000)
    with pytest.raises(ParameterError, match=word):
        wolf(x, 0.01, **{**LORENZ_SETTINGS, **kw})


def test_invalid_series_raise_a_parameter_error_naming_the_signal():
    rng = np.random.default_rng(0)
    with pytest.raises(ParameterError, match="signal must be a non-constant series"):
        wolf(np.full(5000, 3.0), 0.01, **LORENZ_SETTINGS)
    s = rng.standard_normal(5000)
    s[17] = np.nan
    with pytest.raises(ParameterError, match="signal must be finite.*sample 17"):
        wolf(s, 0.01, **LORENZ_SETTINGS)
    with pytest.raises(ParameterError, match="signal must be a 1-D"):
        wolf(np.ones((100, 2)), 0.01, **LORENZ_SETTINGS)
    with pytest.raises(ParameterError, match="dt must be"):
        wolf(rng.standard_normal(5000), 0.0, **LORENZ_SETTINGS)
