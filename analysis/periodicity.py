"""Periodicity of a sequence of stroboscopic points: the one detector every layer uses.

A sequence x_0, x_1, ... (once per forcing period) has period p when every point comes back after p
steps: max_k |x_{k+p} - x_k| <= tol (Euclidean norm of each point; for one coordinate, its absolute
value). The smallest such p is the period; p is tested only when the sequence holds it at least
twice (N >= 2p), so that every phase of the orbit repeats at least once. What "tol" is relative to
(the attractor's size, a coordinate's amplitude) is the caller's choice and is stated there.
"""

from __future__ import annotations

import numpy as np

from .validate import ParameterError, integer, nonnegative

__all__ = ["recurrence_period"]


def recurrence_period(points, tol: float, *, max_period: int = 16) -> tuple[int, float]:
    """(p, error): the smallest period p <= max_period of `points` (N,) or (N, d) to absolute
    tolerance `tol`, 0 if there is none; error is max_k |x_{k+p} - x_k| for that p, or the smallest
    such error over the tested p when none passes (inf when no p could be tested)."""
    x = np.asarray(points, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[0] < 1:
        raise ParameterError("points", np.shape(points), "an array of shape (N,) or (N, d) with N >= 1")
    if not np.all(np.isfinite(x)):
        raise ParameterError("points", "non-finite values", "finite points")
    tol = nonnegative("tol", tol)
    max_period = integer("max_period", max_period, 1)
    best = float("inf")
    for p in range(1, min(max_period, x.shape[0] // 2) + 1):
        err = float(np.max(np.linalg.norm(x[p:] - x[:-p], axis=1)))
        if err <= tol:
            return p, err
        best = min(best, err)
    return 0, best


def settled_period(history, *, max_period: int = 16, rtol: float = 1e-10, floor: float = 1e-9,
                   repeats: int = 2, count=None) -> tuple[np.ndarray, np.ndarray]:
    """Whether sequences of strobe points have settled on a periodic orbit, to a tolerance.

    history (n, L, d): the last L strobe points of n sequences, oldest first; count (n,): how many
    of them are real (the last count; default L). For each sequence, the smallest k <= max_period
    for which the last `repeats` full repeats (repeats * k recurrences, so (repeats + 1) k points)
    all satisfy |x_j - x_{j-k}| <= tol per coordinate, with tol = rtol * max(max_j |x_j|, floor)
    over those points (each coordinate's scale, at least `floor` in its units). Returns
    (k (n,), 0 where none; change (n, d): the largest |x_j - x_{j-k}| / tol over the last k
    recurrences, i.e. how far the latest repeat still moved, in units of the tolerance; inf where
    k = 0).
    """
    h = np.asarray(history, dtype=float)
    if h.ndim != 3:
        raise ParameterError("history", h.shape, "an array of shape (n, L, d)")
    max_period = integer("max_period", max_period, 1)
    repeats = integer("repeats", repeats, 1)
    n, L, d = h.shape
    count = np.full(n, L) if count is None else np.minimum(np.asarray(count), L)
    k_found = np.zeros(n, np.int64)
    change = np.full((n, d), np.inf)
    # a cheap necessary condition first: the latest point must already repeat for some k (to the
    # tolerance of the whole history's scale, which is no smaller than any window's)
    kmax = min(max_period, L - 1)
    with np.errstate(invalid="ignore"):
        loose = rtol * np.maximum(np.nanmax(np.abs(h), axis=1), floor)  # (n, d)
        last = np.abs(h[:, -1:] - h[:, L - 1 - kmax:L - 1][:, ::-1]) <= loose[:, None, :]  # (n, kmax, d)
    maybe = np.flatnonzero(np.any(np.all(last, axis=2), axis=1))
    if maybe.size < n:
        if maybe.size:
            k_found[maybe], change[maybe] = settled_period(h[maybe], max_period=max_period, rtol=rtol, floor=floor,
                                                           repeats=repeats, count=count[maybe])
        return k_found, change
    # only the k whose latest recurrence passed the necessary condition for some sequence can pass
    for k in np.flatnonzero(np.any(np.all(last, axis=2), axis=0)) + 1:
        w = (repeats + 1) * k
        if w > L:
            break
        win = h[:, L - w:]
        tol = rtol * np.maximum(np.abs(win).max(axis=1), floor)[:, None, :]  # (n, 1, d)
        with np.errstate(invalid="ignore"):
            rec = np.abs(win[:, k:] - win[:, :-k]) / tol  # (n, repeats k, d)
            new = (k_found == 0) & (count >= w) & np.all(rec <= 1.0, axis=(1, 2))
        k_found[new] = k
        change[new] = rec[new, -k:].max(axis=1)
        if np.all(k_found > 0):
            break
    return k_found, change
