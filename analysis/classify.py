"""Classify a settled forced response from its stroboscopic (Poincare) points.

Engine-agnostic: numpy + scipy only.  One function, :func:`classify`, returns
a small frozen :class:`Classification` with a label among

* ``'periodic'`` -- the strobe points repeat with period ``p`` forcing cycles
  (``period = p``), or the supplied ``lambda1`` is clearly negative (a stable
  periodic orbit whose period exceeds ``max_period`` or that has not settled;
  ``period = None``);
* ``'quasi-periodic'`` -- not periodic, ``lambda1`` consistent with 0, and the
  points lie on a low-dimensional set without stretching (a closed invariant
  curve of the stroboscopic map, i.e. a 2-torus of the flow);
* ``'chaotic'`` -- not periodic and ``lambda1`` positive beyond its
  uncertainty (or, without ``lambda1``, the strobe shows exponential
  stretching of nearby points);
* ``'divergent'`` -- some strobe points are non-finite.

The target system is a forced (non-autonomous) system integrated with
explicit time: it has no zero exponent from the flow direction, a stable
periodic response has ``lambda1 < 0`` and a quasi-periodic (torus) response
has ``lambda1 = 0``.

Structure measures (used for the quasi-periodic test and when ``lambda1`` is
not given; documented in docs/lyapunov.md):

* correlation dimension ``D2`` (Grassberger-Procaccia slope of log C(r) vs
  log r between the 0.2 % and 5 % quantiles of the pairwise distances, on
  at most 1500 evenly spaced points): ~1 for an invariant curve;
* stretching rate ``s`` (nats per forcing cycle): median over points of
  ``log(|x_{i+m}-x_{j+m}| / |x_i-x_j|) / m`` with ``j`` the nearest
  neighbour of ``i`` and ``m = 4``.  A rotation on an invariant curve is
  (conjugate to) an isometry, so ``s ~ 0``; chaos gives ``s ~ lambda1`` per
  cycle.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Optional

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.distance import pdist

from .periodicity import recurrence_period
from .results import Result
from .validate import ParameterError, integer

__all__ = ["LABELS", "Classification", "classify", "correlation_dimension", "stretching_rate",
           "PERIOD_TOL", "MAX_PERIOD"]

LABELS = ("periodic", "quasi-periodic", "chaotic", "divergent")

#: default recurrence tolerance of the periodicity test, relative to the attractor scale
PERIOD_TOL = 1e-3
#: default largest period tested [forcing cycles]
MAX_PERIOD = 16

#: minimum number of strobe points for the structure measures
MIN_STRUCTURE_POINTS = 50
#: correlation dimension accepted as "a curve"
CURVE_MAX_D2 = 1.5
#: stretching (nats per forcing cycle) above which nearby points separate exponentially
STRETCH_THRESHOLD = 0.1
#: horizon (forcing cycles) of the stretching measure
STRETCH_STEPS = 4


UNITS = ("period: forcing cycles; lambda1, lambda1_err: as supplied by the caller; scale: the strobe's "
         "units; recurrence_error: relative to scale; correlation_dimension: dimensionless; stretching: "
         "nats per forcing cycle")


@dataclass(frozen=True)
class Classification(Result):
    """Result of :func:`classify`.

    Attributes
    ----------
    label : str
        ``'periodic'``, ``'quasi-periodic'``, ``'chaotic'`` or ``'divergent'``.
    period : int or None
        Period in forcing cycles for ``'periodic'`` (None if periodicity is
        inferred from ``lambda1 < 0`` only); None otherwise.
    evidence : str
        Human-readable justification on one line, including whether ``lambda1``
        was used: its value and standard error in ``lambda_unit`` and what the
        significance test (``|lambda1| <= max(2 stderr, lambda_tol)``: not
        significantly nonzero) and the structure test decided.
    used_lambda : bool
        Whether ``lambda1`` entered the decision.
    lambda1, lambda1_err : float or None
        The values supplied (units as supplied by the caller).
    scale : float
        Attractor scale used for the relative periodicity tolerance.
    recurrence_error : float
        ``max_k |x_{k+p} - x_k| / scale`` for the reported period (or the
        smallest over p <= max_period when not periodic).
    correlation_dimension : float
        D2 of the strobe set (NaN if not computed).
    stretching : float
        Stretching rate in nats per forcing cycle (NaN if not computed).
    units, reason, ok : str, str, bool
        As every result (:class:`~analysis.results.Result`); a classification is always ok
        (``'divergent'`` is a label, not a failure; what cannot be classified raises).
    """

    label: str
    period: Optional[int]
    evidence: str
    used_lambda: bool = False
    lambda1: Optional[float] = None
    lambda1_err: Optional[float] = None
    scale: float = float("nan")
    recurrence_error: float = float("nan")
    correlation_dimension: float = float("nan")
    stretching: float = float("nan")
    units: str = dataclasses.field(default=UNITS, kw_only=True)


def correlation_dimension(points, *, max_points: int = 1500, q_lo: float = 2e-3,
                          q_hi: float = 5e-2) -> float:
    """Grassberger-Procaccia correlation dimension of a point set (N, d).

    Slope of log C(r) against log r, fitted by least squares at 12
    log-spaced radii between the ``q_lo`` and ``q_hi`` quantiles of the
    pairwise distances (at most ``max_points`` evenly spaced points are
    used).  Returns NaN if the range is degenerate.
    """
    X = np.asarray(points, dtype=float)
    if X.ndim == 1:
        X = X[:, None]
    if X.shape[0] > max_points:
        X = X[np.linspace(0, X.shape[0] - 1, max_points).astype(int)]
    dist = np.sort(pdist(X))
    dist = dist[dist > 0]
    if dist.size < 100:
        return float("nan")
    r_lo, r_hi = np.quantile(dist, [q_lo, q_hi])
    if not (r_hi > r_lo > 0):
        return float("nan")
    r = np.geomspace(r_lo, r_hi, 12)
    C = np.searchsorted(dist, r, side="right") / dist.size
    slope = np.polyfit(np.log(r), np.log(C), 1)[0]
    return float(slope)


def stretching_rate(points, *, steps: int = STRETCH_STEPS) -> float:
    """Median nearest-neighbour stretching rate of a strobe sequence (nats per step).

    For each point ``x_i`` (``i < N - steps``) its nearest neighbour ``x_j``
    among the same points is found with a KD-tree; the rate is the median of
    ``log(|x_{i+steps} - x_{j+steps}| / |x_i - x_j|) / steps``.  Pairs with
    zero initial or final distance are ignored.  Returns NaN if no pair is
    usable.
    """
    X = np.asarray(points, dtype=float)
    if X.ndim == 1:
        X = X[:, None]
    n = X.shape[0] - steps
    if n < 3:
        return float("nan")
    base = X[:n]
    tree = cKDTree(base)
    dist, idx = tree.query(base, k=2)
    j = idx[:, 1]
    d_i = dist[:, 1]
    i = np.arange(n)
    d_f = np.linalg.norm(X[i + steps] - X[j + steps], axis=1)
    ok = (d_i > 0) & (d_f > 0) & np.isfinite(d_f)
    if not np.any(ok):
        return float("nan")
    return float(np.median(np.log(d_f[ok] / d_i[ok])) / steps)


def _fmt(x):
    return f"{x:.4g}"


def classify(
    strobe,
    lambda1: Optional[float] = None,
    lambda1_err: Optional[float] = None,
    *,
    max_period: int = MAX_PERIOD,
    tol: float = PERIOD_TOL,
    lambda_tol: float = 1e-3,
    scale: Optional[float] = None,
    lambda_unit: str = "per unit time",
) -> Classification:
    """Label a settled forced response from its stroboscopic points.

    Parameters
    ----------
    strobe : array_like, shape (N, d) (or (N,) for a scalar)
        Once-per-forcing-cycle states of a settled response, in time order.
    lambda1 : float, optional
        Largest Lyapunov exponent of the response (any consistent unit, e.g.
        1/s or per forcing cycle; ``lambda_tol`` must use the same unit).
    lambda1_err : float, optional
        Its one-sigma uncertainty (e.g. ``LyapunovResult.stderr``); 0 if None.
    max_period : int
        Largest period (forcing cycles) tested; periods up to
        ``min(max_period, N // 2)`` are tested.
    tol : float
        Relative recurrence tolerance: period ``p`` is accepted when
        ``max_k |x_{k+p} - x_k| <= tol * scale``.
    lambda_tol : float
        ``lambda1`` is considered zero when ``|lambda1| <= max(2*lambda1_err,
        lambda_tol)``; positive (chaotic) / negative beyond that band.
    scale : float, optional
        Attractor scale; default ``max(diagonal of the bounding box, RMS norm
        of the points)`` (the RMS norm gives a period-1 cluster a scale).
    lambda_unit : str
        The unit of ``lambda1``, ``lambda1_err`` and ``lambda_tol`` as the
        ``evidence`` names it (the numbers are used as given): default
        ``"per unit time"`` (the caller's unit of 1/time); the car's studies
        pass ``"1/s"``.

    Returns
    -------
    Classification
    """
    X = np.asarray(strobe, dtype=float)
    if X.ndim == 1:
        X = X[:, None]
    if X.ndim != 2 or X.shape[0] < 4 or X.shape[1] < 1:
        raise ParameterError("strobe", np.shape(strobe), "an array of shape (N, d) with N >= 4 points")
    max_period = integer("max_period", max_period, 1)
    if not (np.isfinite(tol) and tol > 0):
        raise ParameterError("tol", tol, "a finite number > 0")
    if not (np.isfinite(lambda_tol) and lambda_tol >= 0):
        raise ParameterError("lambda_tol", lambda_tol, "a finite number >= 0")
    if lambda1 is not None:
        lambda1 = float(lambda1)
    if lambda1_err is not None:
        lambda1_err = float(lambda1_err)
        if not lambda1_err >= 0:
            raise ParameterError("lambda1_err", lambda1_err, ">= 0")
    common = dict(lambda1=lambda1, lambda1_err=lambda1_err)

    # ---- divergent -------------------------------------------------------
    bad = ~np.all(np.isfinite(X), axis=1)
    if np.any(bad):
        first = int(np.argmax(bad))
        return Classification("divergent", None,
                              f"{int(bad.sum())} of {X.shape[0]} strobe points are non-finite "
                              f"(first at index {first}): the response diverged", **common)
    if lambda1 is not None and not np.isfinite(lambda1):
        if lambda1 > 0:
            return Classification("divergent", None, "lambda1 is +inf: the response diverged",
                                  used_lambda=True, **common)
        raise ParameterError("lambda1", lambda1, "finite (or None)")

    N = X.shape[0]
    if scale is None:
        bbox = float(np.linalg.norm(np.ptp(X, axis=0)))
        rms = float(np.sqrt(np.mean(np.sum(X * X, axis=1))))
        scale = max(bbox, rms)
    scale = float(scale)
    if not (np.isfinite(scale) and scale >= 0):
        raise ParameterError("scale", scale, "finite and >= 0")
    if scale == 0.0:
        return Classification("periodic", 1, "all strobe points are identical (zero scale): period 1",
                              scale=0.0, recurrence_error=0.0, **common)

    # ---- periodic: smallest p with x_{k+p} ~ x_k for all k ---------------
    pmax = min(max_period, N // 2)
    p, err = recurrence_period(X, tol * scale, max_period=max_period)
    best_err = err / scale
    if p:
        return Classification(
            "periodic", p,
            f"period {p}: max_k |x(k+{p}) - x(k)| = {_fmt(best_err)} * scale <= tol = {_fmt(tol)} "
            f"over {N - p} pairs (decided from the strobe recurrence)",
            used_lambda=False, scale=scale, recurrence_error=best_err, **common)
    notper = (f"no period <= {pmax} (smallest relative recurrence error {_fmt(best_err)} > tol "
              f"{_fmt(tol)})")

    # ---- structure --------------------------------------------------------
    if N >= MIN_STRUCTURE_POINTS:
        d2 = correlation_dimension(X)
        s = stretching_rate(X)
    else:
        d2 = s = float("nan")
    have_struct = np.isfinite(d2) and np.isfinite(s)
    struct_txt = (f"D2 = {_fmt(d2)}, stretching = {_fmt(s)} nats/cycle" if have_struct
                  else f"structure measures unavailable (N = {N} < {MIN_STRUCTURE_POINTS} points)")
    curve = have_struct and d2 <= CURVE_MAX_D2 and s <= STRETCH_THRESHOLD
    stretches = have_struct and s > STRETCH_THRESHOLD
    extra = dict(scale=scale, recurrence_error=best_err, correlation_dimension=d2, stretching=s,
                 **common)

    if lambda1 is not None:
        err = lambda1_err or 0.0
        band = max(2.0 * err, lambda_tol)
        u = lambda_unit
        lam_txt = f"lambda1 = {_fmt(lambda1)} +- {_fmt(err)} {u} (+- 1 standard error)"
        # the significance test: lambda1 counts as nonzero only beyond max(2 stderr, lambda_tol)
        zero_txt = f"is not significantly nonzero: |lambda1| <= max(2 stderr, lambda_tol) = {_fmt(band)} {u}"
        rule = f"chaotic needs lambda1 > {_fmt(band)} {u} or a stretching > {STRETCH_THRESHOLD} nats/cycle"
        if lambda1 > band:
            return Classification("chaotic", None,
                                  f"{notper}; {lam_txt} > max(2 stderr, lambda_tol) = {_fmt(band)} {u}: "
                                  f"significantly positive; {struct_txt}", used_lambda=True, **extra)
        if lambda1 < -band:
            return Classification("periodic", None,
                                  f"{notper}, but {lam_txt} < -max(2 stderr, lambda_tol) = -{_fmt(band)} "
                                  f"{u}: a stable periodic orbit of period > {pmax} cycles or not yet "
                                  f"settled; {struct_txt}", used_lambda=True, **extra)
        # lambda1 consistent with zero
        if curve:
            return Classification("quasi-periodic", None,
                                  f"{notper}; {lam_txt} {zero_txt} ({rule}); points on a curve without "
                                  f"stretching: {struct_txt}", used_lambda=True, **extra)
        if stretches:
            return Classification("chaotic", None,
                                  f"{notper}; {lam_txt} {zero_txt}, but the strobe shows exponential "
                                  f"stretching ({struct_txt} > {STRETCH_THRESHOLD}): weakly chaotic -- a "
                                  "longer lambda1 run is advised", used_lambda=True, **extra)
        return Classification("quasi-periodic", None,
                              f"{notper}; {lam_txt} {zero_txt} ({rule}); "
                              f"{struct_txt}" + ("" if not have_struct else
                                                 f"; D2 > {CURVE_MAX_D2}: possibly a "
                                                 "higher-dimensional torus or noisy data"),
                              used_lambda=True, **extra)

    # ---- no lambda1: decide from the strobe structure alone ---------------
    if not have_struct:
        raise ParameterError("lambda1", lambda1, f"given for a non-periodic strobe of fewer than "
                             f"{MIN_STRUCTURE_POINTS} points",
                             f"cannot classify a non-periodic strobe of N = {N} points without lambda1: "
                             f"supply lambda1 or at least {MIN_STRUCTURE_POINTS} strobe points")
    if stretches:
        return Classification("chaotic", None,
                              f"{notper}; no lambda1 given -- decided from the strobe structure "
                              f"alone: nearby points separate exponentially ({struct_txt} > "
                              f"{STRETCH_THRESHOLD})", **extra)
    return Classification("quasi-periodic", None,
                          f"{notper}; no lambda1 given -- decided from the strobe structure "
                          f"alone: no stretching ({struct_txt})"
                          + ("" if d2 <= CURVE_MAX_D2 else
                             f"; D2 > {CURVE_MAX_D2}: possibly a higher-dimensional torus"),
                          **extra)
