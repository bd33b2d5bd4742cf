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
