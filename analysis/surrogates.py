"""Surrogate-data test of determinism (Theiler et al. 1992; Schreiber & Schmitz 1996, 2000).

A positive exponent from a time series (Wolf et al. 1985) means something only if the series is
not just coloured noise: linearly correlated noise, finely sampled, has nearby points that separate,
and Wolf's method turns that into a positive "exponent". The null hypothesis tested here is *a
linear Gaussian process, observed through a monotonic static function*; its realisations are
iAAFT surrogates (:func:`iaaft`), which keep the series' power spectrum and its amplitude
distribution and randomise everything else. The discriminating statistic is the error of a
nearest-neighbour prediction in the delay embedding the estimator uses (:func:`prediction_error`):
a deterministic series is more predictable than its surrogates. One-sided rank test: with 19
surrogates the null is rejected at 5 % when the series' error is below every surrogate's.

* :func:`determinism` -> :class:`DeterminismTest` -- the test;
* :func:`iaaft` -- one surrogate; :func:`matched_segment` -- the part of the series the test uses
  (end points matched, so the FFT's periodic continuation adds no jump); :func:`prediction_error`
  -- the statistic.

Cost is bounded: the test uses at most :data:`MAX_TEST_SAMPLES` samples of the series, so on long
series it takes a fixed ~0.5 s of CPU (measured: 5.5 % of Wolf's estimate on 1e5 Lorenz samples, 20 %
on the car's 76 801-sample series in dimension 6). docs/lyapunov.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np
from scipy.spatial import cKDTree

from .embedding import delay_embed
from .validate import ParameterError, integer

__all__ = ["SIGNIFICANCE", "MIN_SURROGATES", "MAX_TEST_SAMPLES", "DeterminismTest", "determinism", "iaaft",
           "matched_segment", "prediction_error"]

#: level of the one-sided rank test
SIGNIFICANCE = 0.05
#: the fewest surrogates with which the rank test can reach SIGNIFICANCE: 1 / (19 + 1) = 0.05
MIN_SURROGATES = 19
#: the test uses (at most) this many samples: iAAFT's cost grows with the length, the power of the
#: test hardly does beyond a few thousand prediction points (Lorenz x and the car's seven signals:
#: errors below every surrogate's by a factor >= 2 at this length)
MAX_TEST_SAMPLES = 2 ** 13
#: iAAFT stops when the rank order repeats or after this many iterations
IAAFT_ITERATIONS = 30
#: prediction points of the statistic (evenly spaced over the test half of the series)
MAX_QUERIES = 2000


@dataclass(frozen=True)
class DeterminismTest:
    """Result of :func:`determinism`.

    deterministic : True: the series is more predictable than all its surrogates (the linear
        stochastic null is rejected at SIGNIFICANCE); False: indistinguishable from them; None: not
        tested (surrogates = 0, or too short to test).
    p : the rank test's p-value (1 + #surrogates at least as predictable) / (surrogates + 1); NaN untested.
    statistic : normalised prediction error of the series (RMS error / std; 0 perfect, ~1.41 for
        white noise); surrogate_statistics : the same for each surrogate.
    surrogates, samples, seed : what was run (samples: the end-matched test length).
    horizon_samples : prediction horizon.
    note : why it was not tested (empty when it was).
    """

    deterministic: Optional[bool]
    p: float
    statistic: float
    surrogate_statistics: np.ndarray
    surrogates: int
    samples: int
    horizon_samples: int
    seed: int
    note: str = ""

    @property
    def tested(self) -> bool:
        return self.deterministic is not None

    def describe(self) -> str:
        """One line saying what the test found."""
        if not self.tested:
            return f"determinism not tested ({self.note})"
        s = self.surrogate_statistics
        what = ("deterministic" if self.deterministic else
                "indistinguishable from its surrogates (linear Gaussian noise, rescaled)")
        return (f"surrogate test: {what}; nearest-neighbour prediction error {self.statistic:.3g} vs "
                f"{s.min():.3g}-{s.max():.3g} over {self.surrogates} iAAFT surrogates, rank p = {self.p:.3g} "
                f"(reject at <= {SIGNIFICANCE:g}), {self.samples} samples, horizon {self.horizon_samples}")


def _fast_length(n: int) -> int:
    """The largest 2^a 3^b 5^c <= n: numpy's FFT of a length with a large prime factor is ~20x slower."""
    best = 1
    p2 = 1
    while p2 <= n:
        p3 = p2
        while p3 <= n:
            p5 = p3
            while p5 <= n:
                best = max(best, p5)
                p5 *= 5
            p3 *= 3
        p2 *= 2
    return best


def matched_segment(x: np.ndarray, max_samples: int = MAX_TEST_SAMPLES) -> tuple[int, int]:
    """(start, length) of the part of x the test uses: a fast FFT length <= min(max_samples, 0.9 N),
    at the start whose last value and last slope best match the first ones (squared jumps over the
    variances of the series and of its increments). The FFT treats the segment as periodic; a jump
    at the wrap would give the surrogates high-frequency power the series does not have, make them
    less predictable, and the test would reject falsely."""
    n = x.size
    length = _fast_length(min(max_samples, max(3, int(0.9 * n))))
    starts = np.arange(0, n - length + 1)
    dx = np.diff(x)
    jump = (x[starts + length - 1] - x[starts]) ** 2 / max(float(np.var(x)), 1e-300)
    slope = (dx[starts + length - 2] - dx[starts]) ** 2 / max(float(np.var(dx)), 1e-300)
    return int(starts[np.argmin(jump + slope)]), length


def iaaft(x: np.ndarray, rng: np.random.Generator, *, iterations: int = IAAFT_ITERATIONS) -> np.ndarray:
    """An iterative amplitude-adjusted Fourier-transform surrogate of x (Schreiber & Schmitz 1996):
    starting from a random shuffle, impose the amplitudes of x's Fourier transform, then x's values
    in the new rank order, until the order repeats. The result has exactly x's values and, up to the
    last rank adjustment, its power spectrum."""
    n = x.size
    sorted_x = np.sort(x)
    amplitude = np.abs(np.fft.rfft(x))
    s = rng.permutation(x)
    order = np.argsort(s)
    for _ in range(iterations):
        spectrum = np.fft.rfft(s)
        s = np.fft.irfft(spectrum * (amplitude / np.maximum(np.abs(spectrum), 1e-300)), n)
        new = np.argsort(s)
        s = np.empty(n)
        s[new] = sorted_x
        if np.array_equal(new, order):
            break
        order = new
    return s


def prediction_error(x: np.ndarray, dim: int, tau_samples: int, horizon_samples: int, gap_samples: int, *,
                     max_queries: int = MAX_QUERIES) -> float:
    """Normalised error of a nearest-neighbour prediction ``horizon_samples`` ahead in the delay
    embedding (dim, tau_samples): the library is the first half of the embedded points, the
    predictions are made for points of the second half more than ``gap_samples`` after it (no
    temporally correlated neighbours); RMS(prediction - truth) / std(x). NaN when the series leaves
    no library or no prediction point."""
    Y = delay_embed(x, dim, tau_samples)
    window = (dim - 1) * tau_samples
    m = Y.shape[0]
    half = m // 2
    library = half - horizon_samples          # library points j < library: their futures exist
    first = half + gap_samples                # prediction points i in [first, last)
    last = m - horizon_samples
    if library < 1 or last - first < 1:
        return math.nan
    queries = np.unique(np.linspace(first, last - 1, min(max_queries, last - first)).astype(np.intp))
    _, j = cKDTree(Y[:library]).query(Y[queries], k=1)
    error = x[j + window + horizon_samples] - x[queries + window + horizon_samples]
    return float(np.sqrt(np.mean(error * error)) / max(float(np.std(x)), 1e-300))


def determinism(signal, *, dim: int, tau_samples: int, horizon_samples: int, theiler_samples: int,
                surrogates: int = MIN_SURROGATES, seed: int = 0) -> DeterminismTest:
    """Is the series distinguishable from linear Gaussian noise (rescaled) with its spectrum and
    amplitude distribution? The prediction error of the series (at most MAX_TEST_SAMPLES samples,
    end-matched: matched_segment) against that of ``surrogates`` iAAFT surrogates drawn with
    ``numpy.random.default_rng(seed)``; one-sided rank test at SIGNIFICANCE. ``surrogates = 0``:
    not tested. The embedding arguments are those of the estimate being checked; theiler_samples is
    the gap between the library and the predicted points."""
    surrogates = integer("surrogates", surrogates, 0)
    if 0 < surrogates < MIN_SURROGATES:
        raise ParameterError("surrogates", surrogates, f"0 (no test) or an integer >= {MIN_SURROGATES}",
                             f"a one-sided rank test at {SIGNIFICANCE:g} needs at least {MIN_SURROGATES}")
    seed = integer("seed", seed, 0)
    dim = integer("dim", dim, 1)
    tau_samples = integer("tau_samples", tau_samples, 1)
    horizon_samples = integer("horizon_samples", horizon_samples, 1)
    theiler_samples = integer("theiler_samples", theiler_samples, 0)
    x = np.asarray(signal, dtype=float)
    if x.ndim != 1 or not np.all(np.isfinite(x)):
        raise ParameterError("signal", x.shape, "a finite 1-D series")
    nan = math.nan

    def untested(note, n=0):
        return DeterminismTest(None, nan, nan, np.empty(0), surrogates, n, horizon_samples, seed, note)

    if surrogates == 0:
        return untested("surrogates=0")
    start, length = matched_segment(x)
    x = x[start:start + length]
    statistic = prediction_error(x, dim, tau_samples, horizon_samples, theiler_samples)
    if not math.isfinite(statistic):
        return untested(f"a series of {x.size} samples leaves no prediction points for dim {dim}, tau "
                        f"{tau_samples}, horizon {horizon_samples}, gap {theiler_samples}", x.size)
    rng = np.random.default_rng(seed)
    stats = np.array([prediction_error(iaaft(x, rng), dim, tau_samples, horizon_samples, theiler_samples)
                      for _ in range(surrogates)])
    p = (1 + int(np.sum(stats <= statistic))) / (surrogates + 1)
    return DeterminismTest(bool(p <= SIGNIFICANCE), p, statistic, stats, surrogates, x.size, horizon_samples, seed)
