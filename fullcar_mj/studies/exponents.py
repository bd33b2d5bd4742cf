"""Lyapunov exponents of the car and a label per value: the engine's period maps fed to the
estimators of analysis.exponents, and analysis.classify on the strobe points.

Everything is per second (nats/s; ``*_bits`` in bits/s), see docs/lyapunov.md. The car is a
periodically forced system, so the natural interval of every estimator is one forcing period.
"""

from __future__ import annotations

import dataclasses
from typing import Callable, Sequence

import numpy as np

from analysis.classify import classify
from analysis.exponents import lyapunov, lyapunov_many, lyapunovspectrum
from analysis.validate import integer, number
from analysis.wolf import wolf

from ..engine import FD_EPS, LockstepPeriodMaps, MujocoTangent, period_map
from ..engine.settle import SettleWatch
from ..model import COORDINATES, ParameterError, Params, Road, describe, initial_state
from ..reference import OdeTangent

#: Wolf settings (docs/lyapunov.md): the series is sampled every WOLF_EVERY RK4 steps (16 samples per
#: period at the default 128 steps), embedded in WOLF_DIM dimensions with delay T/4, and evolved for
#: one forcing period between replacements
WOLF_EVERY, WOLF_DIM = 8, 6


def _lengths(road: Road, transient, duration, n_segments) -> tuple[int, int]:
    transient = number("transient", transient, 0.0, unit="s")
    duration = number("duration", duration, 0.0, lo_open=True, unit="s")
    nt, n = int(round(transient * road.f)), int(round(duration * road.f))
    if n < 2 * n_segments:
        raise ParameterError("duration", duration,
                             f">= {2 * n_segments} forcing periods = {2 * n_segments / road.f:.4g} s "
                             f"(2 x n_segments = {n_segments} segments for the uncertainty)")
    return nt, n


def lambda1(params: Params | None = None, road: Road | None = None, *, transient: float = 200.0,
            duration: float = 1500.0, engine: str = "mujoco", kinematics: str = "paper",
            steps_per_period: int | None = None, threads: int = 0, d0: float = 1e-8,
            n_segments: int = 10, q0=None, qdot0=None, model_path=None):
    """Largest Lyapunov exponent from rest (or q0, qdot0) at t = 0.

    The first `transient` seconds are run (whole forcing periods) with renormalisation but without
    accumulation; the next `duration` seconds are accumulated. engine="mujoco": Benettin's two
    trajectories through the MuJoCo period map (d0, renormalised every period) -> LyapunovResult.
    engine="ode": the top exponent of the QR method on the analytic ODE tangent maps (k = 1) ->
    SpectrumResult (its .lambda1, .stderr[0]). Raises DivergenceError if the response diverges.
    """
    params, road = params or Params(), road or Road()
    n_segments = integer("n_segments", n_segments, 2)
    nt, n = _lengths(road, transient, duration, n_segments)
    x0 = initial_state(q0, qdot0)
    if engine == "mujoco":
        step = period_map(params, road, kinematics=kinematics, steps_per_period=steps_per_period, threads=threads,
                          model_path=model_path)
        return lyapunov(step, x0, road.period, n, d0=d0, transient=nt, n_segments=n_segments)
    if engine == "ode":
        if kinematics != "paper":
            raise ParameterError("kinematics", kinematics, "paper (the analytic ODE has only the paper's kinematics)")
        return lyapunovspectrum(OdeTangent(params, road, steps_per_period=steps_per_period), x0,
                                road.period, n, k=1, transient=nt, n_segments=n_segments)
    raise ParameterError("engine", engine, "mujoco or ode")


def spectrum(params: Params | None = None, road: Road | None = None, *, transient: float = 200.0,
             duration: float = 1500.0, engine: str = "mujoco", k: int = 14, kinematics: str = "paper",
             steps_per_period: int | None = None, threads: int = 0, n_segments: int = 10,
             q0=None, qdot0=None, eps: float = FD_EPS, model_path=None):
    """The k largest exponents by QR (analysis.exponents.lyapunovspectrum) from MuJoCo FD tangent
    maps (engine="mujoco") or the analytic ODE's (engine="ode"); lengths as in `lambda1`."""
    params, road = params or Params(), road or Road()
    n_segments = integer("n_segments", n_segments, 2)
    nt, n = _lengths(road, transient, duration, n_segments)
    x0 = initial_state(q0, qdot0)
    if engine == "mujoco":
        ts = MujocoTangent(params, road, kinematics=kinematics, steps_per_period=steps_per_period,
                           threads=threads, eps=eps, model_path=model_path)
    elif engine == "ode":
        ts = OdeTangent(params, road, steps_per_period=steps_per_period)
    else:
        raise ParameterError("engine", engine, "mujoco or ode")
    return lyapunovspectrum(ts, x0, road.period, n, k=k, transient=nt, n_segments=n_segments)


def lambda1_many(params: Sequence[Params] | Params, roads: Sequence[Road] | Road, *, transient: int = 640,
                 periods: int = 4800, q0=None, qdot0=None, t0=0.0, kinematics: str = "paper",
                 steps_per_period: int | None = None, threads: int = 0, d0: float = 1e-8,
                 n_segments: int = 10, keep: int = 0, early_exit: bool = False,
                 progress: Callable[[int], None] | None = None, model_path=None):
    """λ1 of many parameter points at once: two MuJoCo simulations per point in one batch, all
    advanced one forcing period per batch call (analysis.exponents.lyapunov_many on
    engine.LockstepPeriodMaps). Lengths are in forcing periods; q0/qdot0: (7,) or (n, 7) start
    states at time t0 (scalar or (n,)). A point that diverges gets NaN and a reason naming its
    parameters; the others go on. early_exit: a point whose reference trajectory settles on a
    stable periodic orbit stops there with lambda1 = ln|mu|max / (k T) from its Floquet multipliers
    (engine.settle). Returns analysis.exponents.ManyLyapunovResult (states: the reference
    trajectory's last `keep` strobe states, (n, keep, 14)).
    """
    maps = LockstepPeriodMaps(params, roads, copies=2, t0=t0, kinematics=kinematics,
                              steps_per_period=steps_per_period, threads=threads, model_path=model_path)
    n = len(maps.params)
    x0 = np.concatenate([np.broadcast_to(np.zeros(7) if x is None else np.asarray(x, float), (n, 7))
                         for x in (q0, qdot0)], axis=1)
    hook = None
    if early_exit:
        watch = SettleWatch(maps.params, maps.roads, kinematics=kinematics, steps_per_period=steps_per_period,
                            threads=threads, model_path=model_path)

        def hook(it, ids, X, kept_from, left):
            t = maps.t0[ids] + it * maps.periods[ids]
            return {s.index: (s.lambda1, s.orbit) for s in watch.push(ids, X, t, kept_from, left)}
    res = lyapunov_many(maps, x0, maps.periods, periods, d0=d0, transient=transient, n_segments=n_segments,
                        keep=keep, progress=progress, settle=hook)
    reasons = list(res.reason)
    for i in np.flatnonzero(maps.diverged_at):
        k = int(maps.diverged_at[i])
        reasons[i] = (f"diverged in forcing period {k} (t <= {maps.t0[i] + k * maps.periods[i]:.6g} s): "
                      f"{describe(maps.params[i], maps.roads[i])}")
    return dataclasses.replace(res, reason=tuple(reasons))


def label_values(points: np.ndarray, lambda1: np.ndarray, stderr: np.ndarray, failed) -> tuple[np.ndarray, np.ndarray]:
    """A label per value (analysis.classify on its strobe points (n, k, 14) with its λ1) and its
    period (0: none or not periodic): "divergent" where the run failed or a point is not finite."""
    labels, period = [], np.zeros(len(points), int)
    for i, pts in enumerate(points):
        if failed[i] or not np.all(np.isfinite(pts)):
            labels.append("divergent")
            continue
        c = classify(pts, lambda1[i], stderr[i])
        labels.append(c.label)
        period[i] = c.period or 0
    return np.array(labels), period


def wolf_per_coordinate(t, q, period: float, start: float, *, paper_bits: dict | None = None,
                        progress: Callable[[int], None] | None = None) -> tuple[dict, dict]:
    """Wolf et al.'s estimate from each coordinate's time series q (N, 7) sampled uniformly at t
    (N,), over t >= start (WOLF_DIM dimensions, delay a quarter of the forcing period, evolution
    one period; docs/lyapunov.md), next to paper_bits[coordinate] where given (the paper's values,
    which the caller holds). Returns (per coordinate, settings)."""
    t, q = np.asarray(t, float), np.asarray(q, float)
    sel = t >= start - 1e-9
    dt = float(np.median(np.diff(t)))
    per = max(1, int(round(period / dt)))
    settings = dict(sample_dt_s=dt, dim=WOLF_DIM, tau_samples=max(1, per // 4), evolve_samples=per,
                    window_s=[float(t[sel][0]), float(t[-1])], samples=int(sel.sum()),
                    max_scale="0.1 x peak-to-peak", min_scale="1e-3 x peak-to-peak", max_angle_rad=0.3,
                    determinism_test="19 iAAFT surrogates, seed 0 (analysis.surrogates)")

    def quoted(name):
        return {} if paper_bits is None else {"paper_bits": paper_bits[name]}

    out = {}
    for j, name in enumerate(COORDINATES):
        try:
            w = wolf(q[sel, j], dt, dim=WOLF_DIM, tau_samples=settings["tau_samples"], evolve_samples=per)
            out[name] = dict(lambda1_bits=w.lambda1_bits, stderr_bits=w.stderr_bits, lambda1=w.lambda1,
                             stderr=w.stderr, **quoted(name), reason=w.reason,
                             deterministic=w.deterministic, determinism=w.determinism.describe())
        except ValueError as e:  # e.g. a constant signal (a coordinate that is not excited)
            out[name] = dict(lambda1_bits=None, stderr_bits=None, lambda1=None, stderr=None,
                             **quoted(name), reason=str(e), deterministic=None, determinism="not tested")
        if progress is not None:
            progress(1)
    return out, settings
