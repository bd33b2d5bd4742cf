"""Wolf et al. (1985): the largest Lyapunov exponent from one scalar time series (engine-agnostic:
numpy + scipy only), checked for determinism by a surrogate-data test.

* :func:`wolf` -> :class:`WolfResult` -- the fixed-evolution-time estimate (Wolf's FET1 program) in a
  delay embedding, and the test of :func:`analysis.surrogates.determinism` on the same embedding.

Units
-----
Delay, evolution time and Theiler window are **whole samples** (``tau_samples``,
``evolve_samples``, ``theiler_samples``): the method indexes the sampled series, so a time in
seconds would have to be rounded to samples somewhere, and a silent rounding changes the estimate.
The caller, who knows its sampling, converts (``fullcar_mj.studies.exponents.wolf_per_coordinate``:
a quarter and one forcing period; ``analysis.wolf_study``: its grid's time unit) and the result
gives the times back in the unit of ``dt`` (``tau_s``, ``evolve_s``). ``lambda1``, ``stderr`` and
``running`` are nats per unit of ``dt`` (1/s); ``*_bits`` properties give Wolf's bits/s.

Honesty
-------
Coloured noise gives Wolf's method a positive "exponent" too. By default the series is tested
against 19 iAAFT surrogates (linear Gaussian noise with its spectrum and amplitude distribution);
a series indistinguishable from them has ``ok`` False and a ``reason`` naming the surrogate test,
its number kept but not claimed. ``surrogates=0`` skips the test: ``deterministic`` is None and
``determinism.describe()`` says "determinism not tested". docs/lyapunov.md.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Optional

import numpy as np
from scipy.spatial import cKDTree

from .embedding import delay_embed
from .exponents import BITS_PER_NAT, UNITS, to_bits
from .surrogates import MIN_SURROGATES, SIGNIFICANCE, DeterminismTest, determinism
from .results import Result
from .validate import ParameterError, integer, number, positive_finite

__all__ = ["WolfResult", "wolf"]

#: evolution intervals the estimate needs at least; its standard error uses this many segments
N_SEGMENTS = 10


@dataclass(frozen=True)
class WolfResult(Result):
    """Result of :func:`wolf` (Wolf et al. 1985 fixed-evolution-time method).

    Attributes
    ----------
    lambda1 : float
        Largest exponent estimate in nats per unit of dt (1/s); ``lambda1_bits`` in Wolf's bits/s.
    stderr : float
        Standard error from 10 consecutive segments of the evolution steps (NaN when fewer than 20
        evolution steps).
    running : ndarray
        Running estimate (nats per unit of dt, as lambda1: ``running[-1] == lambda1``) after each
        evolution interval.
    times : ndarray
        Accumulated evolution time (unit of dt) at each entry of ``running``.
    n_evolutions, n_replacements, n_kept : int
        Evolution intervals accumulated; replacements of the neighbour by a new point; times no
        admissible replacement was found and the evolved neighbour was kept.
    dim : int
        Embedding dimension.
    tau_samples, evolve_samples, theiler_samples : int
        Delay, evolution time and Theiler window in samples (``tau_s``, ``evolve_s``: in the unit of dt).
    min_scale, max_scale, max_angle : float
        Scale limits (signal units) and orientation limit (rad) actually used.
    attractor_scale : float
        Peak-to-peak extent of the signal (the reference for the defaults).
    dt : float
        Sampling interval.
    determinism : DeterminismTest
        The surrogate test (``deterministic``: True, False, or None when not tested;
        ``determinism_p``: its rank p-value).
    units : str
    reason : str
        Empty on success; why ``ok`` is False otherwise (Wolf's method broke down, or the series is
        indistinguishable from its surrogates, or the test could not be run).
    """

    lambda1: float
    stderr: float
    running: np.ndarray
    times: np.ndarray
    n_evolutions: int
    n_replacements: int
    n_kept: int
    dim: int
    tau_samples: int
    evolve_samples: int
    theiler_samples: int
    min_scale: float
    max_scale: float
    max_angle: float
    attractor_scale: float
    dt: float
    determinism: DeterminismTest
    units: str = dataclasses.field(default=UNITS, kw_only=True)

    @property
    def ok(self) -> bool:
        return super().ok and bool(np.isfinite(self.lambda1))

    @property
    def lambda1_bits(self) -> float:
        return to_bits(self.lambda1)

    @property
    def stderr_bits(self) -> float:
        return to_bits(self.stderr)

    @property
    def deterministic(self) -> Optional[bool]:
        return self.determinism.deterministic

    @property
    def determinism_p(self) -> float:
        return self.determinism.p

    @property
    def tau_s(self) -> float:
        return self.tau_samples * self.dt

    @property
    def evolve_s(self) -> float:
        return self.evolve_samples * self.dt


def _segment_stderr(logs: np.ndarray, interval_time: float, n_segments: int) -> float:
    """Standard error of the rates of n_segments consecutive segments of the per-interval logs
    (the same operations as analysis.exponents' segment statistics, so the numbers are theirs)."""
    parts = np.array_split(np.asarray(logs, dtype=float), n_segments)
    rates = np.array([p.sum(axis=0) / (len(p) * interval_time) for p in parts])
    return float(np.std(rates, axis=0, ddof=1) / np.sqrt(rates.shape[0]))


def _check_signal(signal) -> tuple[np.ndarray, float]:
    """The series as floats and its peak-to-peak extent; ParameterError when it is no series."""
    s = np.asarray(signal, dtype=float)
    if s.ndim != 1:
        raise ParameterError("signal", s.shape, "a 1-D scalar time series (shape (N,))")
    bad = np.flatnonzero(~np.isfinite(s))
    if bad.size:
        raise ParameterError("signal", f"sample {bad[0]} = {s[bad[0]]}", "finite (no NaN or inf)",
                             f"{bad.size} non-finite samples")
    A = float(np.ptp(s)) if s.size else 0.0
    if not A > 0 or A <= 1e-12 * max(1.0, float(np.max(np.abs(s)))):
        raise ParameterError("signal", f"peak-to-peak extent {A:g}", "a non-constant series",
                             "signal is constant: no attractor to measure")
    return s, A


def wolf(
    signal,
    dt: float,
    *,
    dim: int,
    tau_samples: int,
    evolve_samples: int,
    min_scale: Optional[float] = None,
    max_scale: Optional[float] = None,
    theiler_samples: Optional[int] = None,
    max_angle: float = 0.3,
    surrogates: int = MIN_SURROGATES,
    seed: int = 0,
) -> WolfResult:
    """Largest exponent from one scalar series, Wolf et al. (1985) fixed evolution time.

    The series is delay-embedded, ``Y[i] = (s[i], s[i+tau], ..., s[i+(dim-1)*tau])``.
    Starting from the first point, the nearest neighbour (outside the Theiler
    window, at distance >= ``min_scale``) is found; both are evolved for
    ``evolve_samples`` samples and ``log2(L_final / L_initial)`` is accumulated.  The
    neighbour is then replaced following Wolf's published FET1 program: among
    the admissible points whose distance to the evolved fiducial point lies in
    ``[min_scale, max_scale]`` (small length), take the one whose separation
    line makes the smallest angle with the evolved separation line, and
    accept it if that angle is <= ``max_angle`` (orientation constraint).
    The evolved neighbour itself (angle 0) therefore stays as long as it is
    within the scale limits.  If nothing is acceptable the length limit is
    relaxed to 2, 3, 4, 5 x ``max_scale``, then the angle limit is doubled
    and the search repeated (up to pi/2); if still nothing, the evolved
    neighbour is kept.  (Taking instead the *shortest* point inside the
    angle cone biases Lorenz estimates high by ~60 % at 0.3 rad; see
    docs/lyapunov.md.)  Neighbour queries use ``scipy.spatial.cKDTree``
    ball queries with vectorised filtering (no O(N^2) loop).

    Then the determinism test (:func:`analysis.surrogates.determinism`, same ``dim``,
    ``tau_samples``, horizon ``evolve_samples``, gap ``theiler_samples``): a series no more
    predictable than its iAAFT surrogates gets ``ok`` False, the reason naming the test.

    Parameters
    ----------
    signal : array_like, shape (N,)
        Scalar, uniformly sampled, finite, non-constant time series.
    dt : float
        Sampling interval (seconds); the unit of ``lambda1`` is 1/(unit of dt).
    dim : int
        Embedding dimension (>= 1).
    tau_samples, evolve_samples : int
        Delay and fixed evolution time, in samples (whole numbers >= 1; convert a time ``T`` as
        ``round(T / dt)`` knowing your sampling).
    min_scale, max_scale : float, optional
        Length limits for admissible neighbours, in signal units.  Defaults:
        ``min_scale = 1e-3 * A`` and ``max_scale = 0.1 * A`` where
        ``A = ptp(signal)`` is the attractor extent (Wolf et al. suggest
        replacing before separations exceed ~10% of the attractor and keeping
        them above the noise level).
    theiler_samples : int, optional
        Exclude neighbours with ``|i - j| <= theiler_samples`` (temporal correlation).
        Default ``max(dim*tau_samples, evolve_samples)``.
    max_angle : float
        Orientation limit in radians, in (0, pi/2] (default 0.3 rad ~ 17 deg,
        Wolf's suggested value).
    surrogates : int
        iAAFT surrogates of the determinism test: 0 (not tested) or >= 19 (default 19, a
        one-sided rank test at 5 %).
    seed : int
        Seed of the surrogates' ``numpy.random.default_rng`` (the result is reproducible).

    Returns
    -------
    WolfResult
        ``lambda1_bits`` (bits/s) and ``lambda1`` (nats/s); ``deterministic`` and ``determinism``.

    Raises
    ------
    ParameterError
        An argument outside its range, naming it: a delay or evolution time that is not a whole
        number of samples >= 1, a series too short for 10 evolution intervals (the required length
        is in the message), a constant or non-finite series, scale or angle limits out of range.
    """
    dt = positive_finite("dt", dt)
    dim = integer("dim", dim, 1)
    tau = integer("tau_samples", tau_samples, 1)
    evolve = integer("evolve_samples", evolve_samples, 1)
    s, A = _check_signal(signal)
    N = s.size
    window = (dim - 1) * tau
    if window >= N:
        raise ParameterError("signal", N, f"a series longer than the embedding window (dim-1)*tau_samples = "
                             f"{window} samples", "reduce dim or tau_samples or supply more data")
    if theiler_samples is None:
        theiler_samples = max(dim * tau, evolve)
    theiler = integer("theiler_samples", theiler_samples, 0)
    M = N - window
    min_needed = window + N_SEGMENTS * evolve + 2 * theiler + 2
    if M < N_SEGMENTS * evolve + 2 * theiler + 2:
        raise ParameterError("signal", N, f"a series of at least (dim-1)*tau_samples + 10*evolve_samples + "
                             f"2*theiler_samples + 2 = {min_needed} samples",
                             "too short for 10 evolution intervals")
    if min_scale is None:
        min_scale = 1e-3 * A
    if max_scale is None:
        max_scale = 0.1 * A
    min_scale = number("min_scale", min_scale, 0.0)
    max_scale = number("max_scale", max_scale, min_scale, lo_open=True)
    max_angle = number("max_angle", max_angle, 0.0, np.pi / 2, lo_open=True, unit="rad")
    # the test first: its arguments are checked before the (longer) estimate runs
    test = determinism(s, dim=dim, tau_samples=tau, horizon_samples=evolve, theiler_samples=theiler,
                       surrogates=surrogates, seed=seed)

    Y = delay_embed(s, dim, tau)
    tree = cKDTree(Y)
    last_ok = M - evolve  # admissible indices j satisfy j < last_ok (j+evolve exists)

    def candidates(i, r):
        idx = np.asarray(tree.query_ball_point(Y[i], r), dtype=np.intp)
        if idx.size == 0:
            return idx, np.empty((0, dim)), np.empty(0)
        keep = (np.abs(idx - i) > theiler) & (idx < last_ok)
        idx = idx[keep]
        vec = Y[idx] - Y[i]
        dist = np.sqrt(np.einsum("ij,ij->i", vec, vec))
        keep = dist >= max(min_scale, 1e-300)
        return idx[keep], vec[keep], dist[keep]

    def nearest(i):
        # initial neighbour: nearest admissible point, growing the search radius
        r = max_scale
        for _ in range(12):
            idx, _vec, dist = candidates(i, r)
            if idx.size:
                return int(idx[np.argmin(dist)])
            r *= 2
        return -1

    def replacement(i, sep):
        # Wolf et al. (1985) FET1 rule: among admissible points within the
        # length limits, take the one with the smallest angle between its
        # separation line and the evolved separation line (|cos|: the sign of
        # a separation is irrelevant); accept it if that angle <= max_angle.
        # Otherwise relax: length limit x2, x3, x4, x5, then double the angle
        # limit and repeat (up to pi/2); -1 if nothing is ever acceptable.
        lsep = float(np.linalg.norm(sep))
        ang = max_angle
        cache = {}
        while True:
            for fac in (1.0, 2.0, 3.0, 4.0, 5.0):
                if fac not in cache:
                    idx, vec, dist = candidates(i, fac * max_scale)
                    if idx.size:
                        cosang = np.abs(vec @ sep) / (dist * lsep)
                        best = int(np.argmax(cosang))
                        cache[fac] = (int(idx[best]), float(cosang[best]))
                    else:
                        cache[fac] = (-1, -1.0)
                jbest, cbest = cache[fac]
                if jbest >= 0 and cbest >= math.cos(ang):
                    return jbest
            if ang >= np.pi / 2:
                return -1
            ang = min(2 * ang, np.pi / 2)

    nan = float("nan")

    def result(lambda1, stderr, running, times, n_evolutions, n_replacements, n_kept, reason):
        return WolfResult(lambda1, stderr, running, times, n_evolutions, n_replacements, n_kept, dim, tau, evolve,
                          theiler, min_scale, max_scale, max_angle, A, dt, test, reason=reason)

    def _fail(reason):
        return result(nan, nan, np.empty(0), np.empty(0), 0, 0, 0, reason)

    i = 0
    j = nearest(i)
    if j < 0:
        return _fail("no admissible initial neighbour (all points inside the Theiler window or "
                     "closer than min_scale)")
    logs = []
    n_rep = n_kept = 0
    while i + evolve < M and j + evolve < M:
        di = float(np.linalg.norm(Y[j] - Y[i]))
        i2, j2 = i + evolve, j + evolve
        sep = Y[j2] - Y[i2]
        df = float(np.linalg.norm(sep))
        if df == 0.0 or di == 0.0:
            return _fail(f"zero separation at fiducial sample {i}: identical embedded points "
                         "(increase min_scale)")
        logs.append(math.log2(df / di))
        i = i2
        if i + evolve >= M:
            break
        jn = replacement(i, sep)
        if jn >= 0:
            if jn != j2:
                n_rep += 1
            j = jn
        elif j2 < last_ok:
            j = j2
            n_kept += 1
        else:
            jn = nearest(i)
            if jn < 0:
                break
            j = jn
            n_rep += 1

    logs = np.asarray(logs)
    ne = logs.size
    if ne == 0:
        return _fail("no evolution interval could be completed")
    step_t = evolve * dt
    times = step_t * np.arange(1, ne + 1)
    running_bits = np.cumsum(logs) / times
    lam_bits = float(running_bits[-1])
    err_bits = _segment_stderr(logs, step_t, N_SEGMENTS) if ne >= 2 * N_SEGMENTS else nan
    if test.deterministic is None and test.surrogates:
        reason = f"the surrogate test of determinism could not run: {test.note}"
    elif test.deterministic is False:
        reason = (f"the series is indistinguishable from its {test.surrogates} iAAFT surrogates (surrogate test of "
                  f"determinism, rank p = {test.p:.3g} > {SIGNIFICANCE:g}): the exponent is not evidence of chaos")
    else:
        reason = ""
    # lambda1 = running[-1] exactly: the same division of the same double
    return result(lam_bits / BITS_PER_NAT, err_bits / BITS_PER_NAT, running_bits / BITS_PER_NAT, times, ne, n_rep,
                  n_kept, reason)
