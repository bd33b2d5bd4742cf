"""Features of stepped-sine frequency responses: amplitude jumps and non-period-1 regions.

Engine-agnostic (numpy only).  Inputs are per-frequency-step arrays in sweep order
(increasing ``f`` for a sweep up, decreasing for a sweep down):

* ``f``      -- forcing frequency of each step (strictly monotonic),
* ``amp``    -- steady amplitude of each step (e.g. ``max|x|`` over the second half of the dwell),
* ``spread`` -- how much the stroboscopic points of a step differ (0 for period-1),
  e.g. :func:`strobe_spread` of the step's strobe points,
* ``period`` -- optional integer period of the strobe sequence per step (1, 2, ... or
  0 for "not periodic"), e.g. :func:`analysis.periodicity.recurrence_period`.

Detection rules (see ``docs/analysis.md``):

* a **jump** between steps ``i`` and ``i+1`` is a step difference ``|amp[i+1]-amp[i]|``
  that is (a) larger than ``local_factor`` times the median of the ``|differences|``
  of the ``window`` neighbouring steps on each side (robust local scale of the smooth
  trend), (b) larger than ``rel_threshold`` times ``max(|amp[i]|, |amp[i+1]|)``, and
  (c) larger than ``abs_threshold`` if given; consecutive such steps of the same sign
  are merged into one jump;
* a step belongs to a **region** if its strobe ``period`` (when given) is not 1, or
  (without ``period``) if ``spread > max(atol, rtol * |amp|)``; consecutive flagged steps
  of the same kind are merged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .validate import ParameterError, integer, nonnegative

__all__ = ["Jump", "Region", "find_jumps", "find_regions", "strobe_spread"]


@dataclass(frozen=True)
class Jump:
    """An abrupt amplitude change between two consecutive steps of a sweep (in sweep order)."""

    f_before: float
    f_after: float
    amp_before: float
    amp_after: float
    index: int = -1  #: index of the step before the jump

    @property
    def f_mid(self) -> float:
        """Midpoint of the two frequencies: the best single estimate of the jump frequency."""
        return 0.5 * (self.f_before + self.f_after)

    @property
    def size(self) -> float:
        """``amp_after - amp_before`` (> 0: jump up, < 0: jump down)."""
        return self.amp_after - self.amp_before


@dataclass(frozen=True)
class Region:
    """A frequency interval ``[f_lo, f_hi]`` (frequencies of its first and last steps)."""

    f_lo: float
    f_hi: float
    kind: str  #: 'period-2', 'period-<n>' or 'irregular' (beats / quasi-periodic or chaotic)
    n_steps: int = 1


# ----------------------------------------------------------------------------- validation


def _freqs(f):
    f = np.asarray(f, dtype=float)
    if f.ndim != 1 or f.size < 2:
        raise ParameterError("f", f.shape, "a 1-D array of at least 2 frequency steps", "its shape")
    if not np.all(np.isfinite(f)):
        raise ParameterError("f", "non-finite values", "finite (no NaN/inf)")
    df = np.diff(f)
    if not (np.all(df > 0) or np.all(df < 0)):
        raise ParameterError("f", "not monotonic", "strictly monotonic (increasing for a sweep up, decreasing for a "
                             "sweep down)")
    return f


def _per_step(name, a, n, nonneg=False):
    a = np.asarray(a, dtype=float)
    if a.shape != (n,):
        raise ParameterError(name, a.shape, f"an array of shape (len(f),) = ({n},)", "its shape")
    if not np.all(np.isfinite(a)):
        raise ParameterError(name, "non-finite values", "finite (no NaN/inf)")
    if nonneg and np.any(a < 0):
        raise ParameterError(name, float(a.min()), ">= 0 at every step", "its smallest value")
    return a


# ----------------------------------------------------------------------------- jumps


def find_jumps(f, amp, *, rel_threshold=0.2, abs_threshold=None, local_factor=5.0, window=3) -> list[Jump]:
    """Abrupt amplitude changes between consecutive frequency steps.

    Parameters
    ----------
    f, amp : arrays (n,)
        Step frequencies (strictly monotonic, sweep order) and amplitudes.
    rel_threshold : float in [0, 1], default 0.2
        Minimum ``|amp[i+1] - amp[i]| / max(|amp[i]|, |amp[i+1]|)``.
    abs_threshold : float >= 0, optional
        Minimum ``|amp[i+1] - amp[i]|`` (in amplitude units).
    local_factor : float >= 1, default 5
        The difference must exceed ``local_factor`` times the robust local scale: the
        median ``|amp[j+1] - amp[j]|`` over ``j`` in ``[i - window, i + window]``, ``j != i``.
    window : int >= 1, default 3

    Returns
    -------
    list of Jump, in sweep order.  Consecutive flagged differences of the same sign are
    merged into one Jump spanning them (``f_before``/``f_after`` then are more than one
    step apart); ``index`` is the step before the jump.
    """
    f = _freqs(f)
    n = f.size
    amp = _per_step("amp", amp, n)
    rel_threshold = nonnegative("rel_threshold", rel_threshold)
    if rel_threshold > 1:
        raise ParameterError("rel_threshold", rel_threshold, "in [0, 1]")
    abs_threshold = None if abs_threshold is None else nonnegative("abs_threshold", abs_threshold)
    local_factor = nonnegative("local_factor", local_factor)
    if local_factor < 1:
        raise ParameterError("local_factor", local_factor, ">= 1")
    window = integer("window", window, 1)

    d = np.diff(amp)
    ad = np.abs(d)
    flagged = []
    for i in range(d.size):
        nb = np.r_[ad[max(0, i - window):i], ad[i + 1:i + 1 + window]]
        scale = float(np.median(nb)) if nb.size else 0.0
        big = max(abs(amp[i]), abs(amp[i + 1]))
        if ad[i] <= local_factor * scale or ad[i] <= rel_threshold * big:
            continue
        if abs_threshold is not None and ad[i] <= abs_threshold:
            continue
        flagged.append(i)
    # a run of consecutive flagged differences of the same sign is one jump (e.g. a fall that
    # did not finish within one dwell and completes in the next step)
    jumps = []
    for i in flagged:
        if jumps and jumps[-1][1] == i and np.sign(d[i]) == np.sign(d[jumps[-1][0]]):
            jumps[-1][1] = i + 1
        else:
            jumps.append([i, i + 1])
    return [Jump(float(f[a]), float(f[b]), float(amp[a]), float(amp[b]), a) for a, b in jumps]


# ----------------------------------------------------------------------------- regions


def find_regions(f, spread, amp, *, period=None, rtol=1e-3, atol=0.0, min_steps=1) -> list[Region]:
    """Frequency intervals where the response is not period-1.

    Parameters
    ----------
    f, spread, amp : arrays (n,)
        Step frequencies (strictly monotonic), strobe spread (>= 0) and amplitude per step.
    period : int array (n,), optional
        Period of the strobe sequence per step (1, 2, ..., or 0 = not periodic).  When
        given it decides: steps with ``period == 1`` are period-1, ``period == p >= 2``
        gives kind ``'period-p'``, ``period == 0`` gives ``'irregular'``.
    rtol, atol : float >= 0
        Without ``period``: a step is not period-1 if ``spread > max(atol, rtol * |amp|)``;
        its kind is then ``'irregular'`` (the spread alone cannot tell period-n from beats
        or chaos: pass ``period`` for that).
    min_steps : int >= 1
        Drop merged intervals with fewer steps (e.g. ``2`` to ignore isolated outliers).

    Returns
    -------
    list of Region in sweep order; ``f_lo <= f_hi`` are the frequencies of the first and
    last flagged steps of each run of consecutive steps of the same kind.
    """
    f = _freqs(f)
    n = f.size
    spread = _per_step("spread", spread, n, nonneg=True)
    amp = _per_step("amp", amp, n)
    rtol = nonnegative("rtol", rtol)
    atol = nonnegative("atol", atol)
    min_steps = integer("min_steps", min_steps, 1)

    if period is not None:
        p = np.asarray(period)
        if p.shape != (n,):
            raise ParameterError("period", p.shape, f"an array of shape (len(f),) = ({n},)", "its shape")
        if not (np.issubdtype(p.dtype, np.integer) or np.all(np.mod(p, 1) == 0)) or np.any(p < 0):
            raise ParameterError("period", "non-integer or negative values",
                                 "integers >= 0 (1 = period-1, 0 = not periodic)")
        p = p.astype(int)
        kinds = [None if pi == 1 else ("irregular" if pi == 0 else f"period-{pi}") for pi in p]
    else:
        flagged = spread > np.maximum(atol, rtol * np.abs(amp))
        kinds = ["irregular" if fl else None for fl in flagged]

    regions = []
    i = 0
    while i < n:
        if kinds[i] is None:
            i += 1
            continue
        j = i
        while j + 1 < n and kinds[j + 1] == kinds[i]:
            j += 1
        if j - i + 1 >= min_steps:
            lo, hi = sorted((float(f[i]), float(f[j])))
            regions.append(Region(lo, hi, kinds[i], j - i + 1))
        i = j + 1
    return regions


# ----------------------------------------------------------------------------- per-step helpers


def _points(points):
    y = np.asarray(points, dtype=float)
    if y.ndim == 1:
        y = y[:, None]
    if y.ndim != 2 or y.shape[0] < 1:
        raise ParameterError("points", np.shape(points), "an array of shape (M,) or (M, d) with M >= 1", "its shape")
    if not np.all(np.isfinite(y)):
        raise ParameterError("points", "non-finite values", "finite (no NaN/inf)")
    return y


def strobe_spread(points) -> float:
    """Spread of a step's strobe points: ``max`` over coordinates of ``max - min`` (0 for period-1).

    ``points``: (M,) or (M, d), e.g. ``stroboscopic(...).x`` over the second half of a dwell.
    """
    y = _points(points)
    return float(np.max(y.max(axis=0) - y.min(axis=0)))
