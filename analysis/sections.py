"""Poincare sections of sampled trajectories: stroboscopic maps and hyperplane sections.

Engine-agnostic (numpy + scipy only).  Inputs are plain arrays, as in
:func:`scipy.integrate.solve_ivp` output:

* ``t`` -- shape ``(N,)``, strictly increasing sample times,
* ``x`` -- shape ``(N, d)`` (or ``(N,)``) positions,
* ``v`` -- shape ``(N, d)`` (or ``(N,)``) velocities ``dx/dt`` at the same instants.

For a trajectory object (attributes ``t, q, qdot`` as the project's rollouts, or ``t, x, v``
as a :class:`Section`), :func:`arrays` gives the three arrays::

    stroboscopic(*arrays(traj), period)
    poincaresos(*arrays(traj), 0, 0.0, -1, of="v")       # dz_s/dt = 0 going down

Vocabulary follows DynamicalSystems.jl (``stroboscopic``, ``poincaresos``).

Interpolation between samples is piecewise **cubic Hermite** on the positions,
using the recorded velocities as slopes (the interpolant of
:class:`scipy.interpolate.CubicHermiteSpline`, evaluated only on the bracketing
intervals so that long trajectories need no ``4 N d`` coefficient array):
error ``<= h**4 max|x''''| / 384`` for sample spacing ``h``.
Velocities between samples are a **cubic Hermite of v** whose end slopes are
accelerations estimated at the two samples by :func:`accel_estimate` (quintic
through ``(x, v)`` at three consecutive samples, ``O(h**4)``): error about
``h**4 max|v''''| / 384``.  The derivative of the position cubic would be only
``O(h**3)`` (about ``h**3 max|x''''| / 125``; 3000x larger for v = 0 crossings at
~100 samples per period, see tests).  So the interpolated ``v`` is not exactly
``d/dt`` of the interpolated ``x``; both equal the recorded samples at the samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from .validate import ParameterError, finite, integer, number, positive_finite

__all__ = ["Section", "arrays", "stroboscopic", "poincaresos", "hermite_eval", "accel_estimate"]

#: Default tolerance for "a sample falls on the strobe instant", relative to the local sample spacing.
EXACT_RTOL = 1e-6


@dataclass(frozen=True)
class Section:
    """Points of a Poincare section (result of :func:`stroboscopic` / :func:`poincaresos`).

    Attributes
    ----------
    t : ndarray, shape (M,)
        Section times.
    x : ndarray, shape (M, d)
        Positions at those times.
    v : ndarray, shape (M, d)
        Velocities at those times.
    k : ndarray of int, shape (M,)
        For :func:`stroboscopic`: the strobe index, ``t[m] = t0 + k[m] * period``.
        For :func:`poincaresos`: index ``i`` of the sample that starts the bracketing
        interval, ``t_i < t[m] <= t_{i+1}`` of the input.
    """

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    k: np.ndarray

    def __len__(self) -> int:
        return int(self.t.shape[0])


# ----------------------------------------------------------------------------- input handling


def arrays(traj) -> tuple:
    """(t, x, v) of a trajectory object: attributes t, q, qdot (a rollout) or t, x, v (a Section)."""
    if hasattr(traj, "t") and hasattr(traj, "q") and hasattr(traj, "qdot"):
        return traj.t, traj.q, traj.qdot
    if hasattr(traj, "t") and hasattr(traj, "x") and hasattr(traj, "v"):
        return traj.t, traj.x, traj.v
    raise ParameterError("traj", type(traj).__name__, "a trajectory with attributes (t, q, qdot) or (t, x, v)",
                         f"arrays: {type(traj).__name__} has neither")


def _validate(t, x, v):
    """Return float arrays t (N,), x (N, d), v (N, d) or raise ParameterError."""
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    v = np.asarray(v, dtype=float)
    if t.ndim != 1:
        raise ParameterError("t", t.shape, "1-D of shape (N,)", "its shape")
    n = t.shape[0]
    if n < 2:
        raise ParameterError("t", n, "an array of at least 2 samples", "its length")
    if x.ndim == 1:
        x = x[:, None]
    if v.ndim == 1:
        v = v[:, None]
    if x.ndim != 2 or x.shape[0] != n:
        raise ParameterError("x", x.shape, f"of shape (N, d) with N = len(t) = {n}", "its shape")
    if v.shape != x.shape:
        raise ParameterError("v", v.shape, f"of the same shape as x {x.shape}", "its shape")
    if not np.all(np.isfinite(t)):
        raise ParameterError("t", "non-finite values", "finite (no NaN/inf)")
    dt = np.diff(t)
    if np.any(dt <= 0):
        i = int(np.argmax(dt <= 0))
        raise ParameterError("t", "not increasing", "strictly increasing",
                             f"t[{i + 1}] = {t[i + 1]!r} <= t[{i}] = {t[i]!r}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(v))):
        raise ParameterError("x, v", "non-finite values", "finite (no NaN/inf)")
    return t, x, v


# ----------------------------------------------------------------------------- interpolation


def _hermite(y0, y1, m0, m1, s):
    """Cubic Hermite with end values ``y0, y1`` and end slopes ``m0, m1`` (per unit s) at ``s``."""
    s = s[:, None]
    s2 = s * s
    s3 = s2 * s
    return (2 * s3 - 3 * s2 + 1) * y0 + (s3 - 2 * s2 + s) * m0 + (-2 * s3 + 3 * s2) * y1 + (s3 - s2) * m1


def accel_estimate(t, x, v, nodes):
    """Acceleration estimates at sample indices ``nodes`` from positions and velocities.

    At each node, the quintic through ``(x, v)`` at three consecutive samples (the node
    and its two neighbours; the first/last three at the ends of the data) is
    differentiated twice: error ``O(h**4)`` on any (non-uniform) grid.  For uniform
    spacing this is ``a_i = 2 (x_{i+1} - 2 x_i + x_{i-1}) / h**2 - (v_{i+1} - v_{i-1}) / (2 h)``.
    With only two samples it falls back to the secant ``(v_1 - v_0) / h``.
    """
    nodes = np.asarray(nodes, dtype=np.intp)
    n = len(t)
    if n < 3:
        a = (v[1] - v[0]) / (t[1] - t[0])
        return np.broadcast_to(a, (nodes.size, v.shape[1])).copy()
    c = np.clip(nodes, 1, n - 2)
    sten = np.stack([c - 1, c, c + 1], axis=1)  # (M, 3)
    H = t[c + 1] - t[c - 1]  # (M,)
    sig = (t[sten] - t[nodes][:, None]) / H[:, None]  # (M, 3), one entry is 0
    k = np.arange(6)
    rows_x = sig[:, :, None] ** k  # (M, 3, 6)
    rows_v = k * sig[:, :, None] ** np.maximum(k - 1, 0)
    A = np.concatenate([rows_x, rows_v], axis=1)  # (M, 6, 6)
    rhs = np.concatenate([x[sten], H[:, None, None] * v[sten]], axis=1)  # (M, 6, d)
    b = np.linalg.solve(A, rhs)
    return 2.0 * b[:, 2, :] / (H * H)[:, None]


def hermite_eval(t, x, v, i, s):
    """State at fraction ``s`` in [0, 1] of the intervals ``[t[i], t[i+1]]``.

    ``i``, ``s``: arrays (M,).  Returns ``(x_i, v_i)``, each (M, d): ``x_i`` is the
    cubic Hermite of ``x`` with slopes ``v``; ``v_i`` the cubic Hermite of ``v`` with
    slopes from :func:`accel_estimate`.  Inputs must already be validated arrays.
    """
    i = np.asarray(i, dtype=np.intp)
    s = np.asarray(s, dtype=float)
    h = (t[i + 1] - t[i])[:, None]
    nodes, inv = np.unique(np.concatenate([i, i + 1]), return_inverse=True)
    acc = accel_estimate(t, x, v, nodes)[inv]
    a0, a1 = acc[: i.size], acc[i.size:]
    xs = _hermite(x[i], x[i + 1], h * v[i], h * v[i + 1], s)
    vs = _hermite(v[i], v[i + 1], h * a0, h * a1, s)
    return xs, vs


# ----------------------------------------------------------------------------- stroboscopic map


def stroboscopic(t, x, v, period, t0=0.0, *, t_start=None, atol=None) -> Section:
    """Stroboscopic map: the state sampled at ``t_k = t0 + k * period``.

    Parameters
    ----------
    t, x, v : arrays (N,), (N, d), (N, d) (``*arrays(traj)`` for a trajectory object)
    period : float > 0
        Strobe period (e.g. the forcing period ``2 pi / Omega``).
    t0 : float
        Phase reference: strobe instants are ``t0 + k * period`` for integer ``k``
        (``k`` may be negative if ``t0`` lies after the start of the data).
    t_start : float, optional
        Discard instants before ``t_start`` (e.g. the transient). Default: ``t[0]``.
    atol : float >= 0, optional
        A strobe instant within ``atol`` of a sample time takes that sample as is (no
        interpolation). Default ``1e-6`` times the local sample spacing, which absorbs
        the round-off of accumulated ``time += dt`` clocks.

    Returns
    -------
    Section
        ``t`` are the exact strobe instants ``t0 + k * period``; ``x, v`` come from the
        sample itself when one falls on the instant, otherwise from the cubic Hermite
        interpolant (see module docstring); ``k`` are the strobe indices.

    Raises
    ------
    ParameterError (a ValueError)
        Bad shapes, non-monotonic ``t``, ``period <= 0``, ``atol < 0``, or no strobe
        instant inside ``[t_start, t[-1]]``.
    """
    t, x, v = _validate(t, x, v)
    period = positive_finite("period", period)
    t0 = finite("t0", t0)
    if atol is not None:
        atol = number("atol", atol, 0.0)
    t_first, t_end = t[0], t[-1]
    if t_start is None:
        t_lo = t_first
    else:
        t_start = finite("t_start", t_start)
        if t_start > t_end:
            raise ParameterError("t_start", t_start, f"<= t[-1] = {t_end!r}")
        t_lo = max(t_start, t_first)

    # candidate strobe indices (one spare on each side; the tolerance test below decides)
    k_lo = math.ceil((t_lo - t0) / period) - 1
    k_hi = math.floor((t_end - t0) / period) + 1
    k = np.arange(k_lo, k_hi + 1, dtype=np.int64)
    ts = t0 + k * period

    # nearest sample and tolerance from the local spacing
    j = np.clip(np.searchsorted(t, ts), 1, len(t) - 1)  # t[j-1] < ts <= t[j] when inside
    left_closer = (ts - t[j - 1]) <= (t[j] - ts)
    near = np.where(left_closer, j - 1, j)
    if atol is None:
        tol = EXACT_RTOL * (t[j] - t[j - 1])
    else:
        tol = np.full(ts.shape, atol)
    exact = np.abs(t[near] - ts) <= tol
    inside = (ts > t_first) & (ts < t_end)
    keep = (exact | inside) & (ts >= t_lo - tol)
    if not np.any(keep):
        raise ParameterError("period", period, "shorter than the data span",
                             f"no strobe instant t0 + k*period (t0={t0!r}, period={period!r}) in "
                             f"[t_start, t_end] = [{t_lo!r}, {t_end!r}]")
    k, ts, j, near, exact = k[keep], ts[keep], j[keep], near[keep], exact[keep]

    xs = np.empty((len(ts), x.shape[1]))
    vs = np.empty_like(xs)
    xs[exact] = x[near[exact]]
    vs[exact] = v[near[exact]]
    interp = ~exact
    if np.any(interp):
        i = j[interp] - 1
        s = (ts[interp] - t[i]) / (t[i + 1] - t[i])
        xs[interp], vs[interp] = hermite_eval(t, x, v, i, s)
    return Section(t=ts, x=xs, v=vs, k=k)


# ----------------------------------------------------------------------------- hyperplane section


def poincaresos(t, x, v, coord, level=0.0, direction=1, *, of="x") -> Section:
    """Hyperplane Poincare section: where ``x[:, coord]`` (or ``v[:, coord]``) crosses ``level``.

    Parameters
    ----------
    t, x, v : arrays (N,), (N, d), (N, d) (``*arrays(traj)`` for a trajectory object)
    coord : int in [0, d-1]
        Index of the coordinate that defines the plane.
    level : float, default 0.0
        Plane ``coordinate == level``.
    direction : {+1, -1, 0}, default +1
        +1: only crossings with the coordinate increasing; -1: decreasing; 0: both.
    of : {'x', 'v'}
        Whether ``coord`` indexes positions or velocities (``of='v', coord=0,
        direction=-1`` is the "dz_s/dt = 0 going down", i.e. local maxima of ``z_s``).

    Crossings are bracketed by a sign change of ``coordinate - level`` between
    consecutive samples (rule: up-crossing if ``g_i < 0 <= g_{i+1}``, down-crossing if
    ``g_i > 0 >= g_{i+1}``), then located by :func:`scipy.optimize.brentq` on the
    interpolant inside the bracket: the cubic Hermite for ``of='x'``, its derivative (a
    quadratic) for ``of='v'``.  All coordinates are interpolated at the crossing time;
    the section coordinate is set to exactly ``level``.

    Returns
    -------
    Section
        ``k`` is the index of the sample starting each bracketing interval.  Empty if the
        level is crossed, but never in the requested direction.

    Raises
    ------
    ParameterError (a ValueError)
        Bad shapes/arguments, or the coordinate never reaches ``level`` (message gives
        the coordinate's range).
    """
    t, x, v = _validate(t, x, v)
    d = x.shape[1]
    if of not in ("x", "v"):
        raise ParameterError("of", of, "'x' or 'v'")
    coord = integer("coord", coord, 0, d - 1)
    level = finite("level", level)
    if isinstance(direction, (bool, np.bool_)) or direction not in (-1, 0, 1):
        raise ParameterError("direction", direction, "+1, -1 or 0")
    direction = int(direction)

    y = (x if of == "x" else v)[:, coord]
    lo, hi = float(y.min()), float(y.max())
    if not (lo <= level <= hi) or lo == hi:
        raise ParameterError("level", level, f"a level inside the range of {of}[:, {coord}] over the data",
                             f"{of}[:, {coord}] never crosses level {level!r}: its range over the data is "
                             f"[{lo!r}, {hi!r}]")
    g = y - level
    up = (g[:-1] < 0) & (g[1:] >= 0)
    down = (g[:-1] > 0) & (g[1:] <= 0)
    mask = up if direction == 1 else down if direction == -1 else (up | down)
    idx = np.nonzero(mask)[0]
    if idx.size == 0:
        empty = np.empty((0, d))
        return Section(t=np.empty(0), x=empty, v=empty.copy(), k=np.empty(0, dtype=np.int64))

    # per-bracket cubic Hermite in s in [0, 1] of the section coordinate: p(s) = c3 s^3 + c2 s^2 + c1 s + c0
    h = t[idx + 1] - t[idx]
    if of == "x":
        y0, y1, m0, m1 = x[idx, coord], x[idx + 1, coord], v[idx, coord] * h, v[idx + 1, coord] * h
    else:
        acc = accel_estimate(t, x[:, [coord]], v[:, [coord]], np.concatenate([idx, idx + 1]))[:, 0]
        y0, y1, m0, m1 = v[idx, coord], v[idx + 1, coord], acc[: idx.size] * h, acc[idx.size:] * h
    c3 = 2 * (y0 - y1) + m0 + m1
    c2 = -3 * (y0 - y1) - 2 * m0 - m1
    coefs = np.stack([c3, c2, m0, y0 - level], axis=1)

    s_root = np.empty(idx.size)
    for n, (a3, a2, a1, a0) in enumerate(coefs):
        fa, fb = a0, a3 + a2 + a1 + a0
        if fb == 0.0:
            s_root[n] = 1.0
        elif fa == 0.0:
            s_root[n] = 0.0
        elif fa * fb > 0:
            # interpolant disagrees with sample sign only by round-off: take the nearer end
            s_root[n] = 0.0 if abs(fa) < abs(fb) else 1.0
        else:
            s_root[n] = brentq(lambda s: ((a3 * s + a2) * s + a1) * s + a0, 0.0, 1.0,
                               xtol=1e-15, rtol=4 * np.finfo(float).eps)
    tc = t[idx] + s_root * h
    xs, vs = hermite_eval(t, x, v, idx, s_root)
    (xs if of == "x" else vs)[:, coord] = level
    return Section(t=tc, x=xs, v=vs, k=idx.astype(np.int64))
