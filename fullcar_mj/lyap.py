"""Lyapunov exponents of the full car: the simulation side of analysis.lyapunov.

The car is a periodically forced system, so the natural interval of every estimator is one forcing
period T = 1/f: the stroboscopic (period) map x_k -> x_{k+1} is autonomous. This module provides

* `PeriodMap` -- `step(X)` for `analysis.lyapunov.lyapunov`: advances k states (k, 14) (public
  order: q then qdot) by one forcing period with MuJoCo (a persistent mujoco.batch.Batch reused
  across calls, the compiled passive callback, no Python per step), at absolute time t0 + k T.
* `MujocoTangent` -- `tangent_step(x)` for `analysis.lyapunov.lyapunovspectrum`: the tangent map of
  one period by centred finite differences of the period map (one batch of 1 + 2*14 simulations).
  MuJoCo 4.0.1's mjd_transitionFD refuses the RK4 integrator, hence differences of real MuJoCo runs.
* `OdeTangent` -- the analytic-ODE reference: the same classical RK4 map of fullcar_mj.ode and its
  exact derivative (the variational equation pushed through the same RK4 stages with
  ode.jacobian), Phi propagated as one 14 x 14 matrix.
* `lambda1` (one point) and `lambda1_many` (many parameter points in lockstep in one batch, two
  simulations per point) -- Benettin's two-trajectory estimate with its standard error.

Everything is per second (nats/s; `*_bits` in bits/s), see docs/lyapunov.md.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable, Sequence

import numpy as np

from analysis import lyapunov as alyap

from . import callback, ode
from .errors import DivergenceError, ParameterError
from .model import public_from_qpos, qpos_from_public, timestep_for
from .params import Params, Road
from .simulation import batch_of, diverged, warning_counts

__all__ = ["PeriodMap", "MujocoTangent", "OdeTangent", "period_map", "tangent_map", "ode_tangent_map",
           "lambda1", "lambda1_many", "spectrum", "ManyResult", "FD_EPS", "FD_SCALE"]


#: finite-difference step of the MuJoCo tangent map, relative to FD_SCALE (see docs/lyapunov.md:
#: measured against the exact derivative of the RK4 map, the error is smallest near 1e-6)
FD_EPS = 1e-6
#: per-coordinate scale of the FD step: positions/angles ~ 0.1 (m, rad), rates ~ 1 (m/s, rad/s)
FD_SCALE = np.array([0.1] * 7 + [1.0] * 7)


def _describe(params: Params, road: Road) -> dict:
    return {**params.asdict(), **{f"road.{k}": v for k, v in road.asdict().items()}}


def _check_count(name, x, lo):
    if isinstance(x, bool) or not isinstance(x, (int, np.integer)) or x < lo:
        raise ParameterError(name, x, f"an integer >= {lo}")
    return int(x)


def _check_seconds(name, x, lo_inclusive: bool):
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise ParameterError(name, x, ">= 0 s" if lo_inclusive else "> 0 s") from None
    if not math.isfinite(v) or v < 0 or (v == 0 and not lo_inclusive):
        raise ParameterError(name, x, ">= 0 s" if lo_inclusive else "> 0 s")
    return v


class _Systems:
    """n parameter points x `copies` simulations each, in one persistent-across-calls Batch.

    Row i * copies + j is copy j of system i. Every row carries its own model values (expanded
    fields), so systems may differ in any parameter; all share the number of steps per period.
    """

    def __init__(self, params: Sequence[Params], roads: Sequence[Road], *, copies: int,
                 kinematics: str = "paper", steps_per_period: int | None = None, threads: int = 0,
                 model_path=None):
        if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 0:
            raise ParameterError("threads", threads, "an integer >= 0 (0: all cores)")
        self.params, self.roads = list(params), list(roads)
        self.n, self.copies = len(self.params), int(copies)
        self.timesteps = np.array([timestep_for(p, r, steps_per_period) for p, r in zip(self.params, self.roads)])
        self.periods = np.array([r.period for r in self.roads])
        spp = np.rint(self.periods / self.timesteps).astype(int)
        if np.any(spp != spp[0]):
            raise ParameterError("steps_per_period", steps_per_period, "the same for every system")
        self.steps_per_period = int(spp[0])
        runs = [(p, r, kinematics, dt) for p, r, dt in zip(self.params, self.roads, self.timesteps)]
        self.batch = b = batch_of(runs, threads=threads, model_path=model_path, copies=self.copies)
        self.qpos, self.qvel, self.time = b.bind("qpos"), b.bind("qvel"), b.bind("time")

    def advance(self, ids: np.ndarray, X: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Set rows `ids` to public states X (len(ids), 14) at times t, step one forcing period;
        return (X_next, bad) with bad[i] True where MuJoCo flagged a bad state or it is non-finite."""
        b = self.batch
        self.qpos[ids] = qpos_from_public(X[:, :7])
        self.qvel[ids] = qpos_from_public(X[:, 7:])
        self.time[ids] = t
        before = warning_counts(b)
        b.step(ids=ids, nstep=self.steps_per_period)
        out = np.concatenate([public_from_qpos(self.qpos[ids]), public_from_qpos(self.qvel[ids])], axis=1)
        rows = ids // self.copies
        bad = diverged(b, before, ids, t_end=t + self.steps_per_period * self.timesteps[rows],
                       timestep=self.timesteps[rows])
        return out, bad


class PeriodMap:
    """`step(X)`: k public states (k, 14) -> their states one forcing period later (MuJoCo RK4).

    The road phase is kept right by absolute time: call number j (from 0) starts at
    t0 + j T (computed, not accumulated), the same for all k rows. The batch (capacity rows,
    grown when a call needs more) is built once and reused. Raises DivergenceError (with the
    parameter values) if MuJoCo flags a bad state or a state becomes non-finite.
    """

    def __init__(self, params: Params | None = None, road: Road | None = None, *, kinematics: str = "paper",
                 steps_per_period: int | None = None, threads: int = 0, t0: float = 0.0, capacity: int = 2,
                 model_path=None):
        self.params, self.road = params or Params(), road or Road()
        self.model_path = model_path
        self.kinematics, self.threads, self._spp_arg = kinematics, threads, steps_per_period
        self.t0 = float(t0)
        self.calls = 0
        self._sys = None
        self._build(max(1, int(capacity)))

    def _build(self, capacity: int):
        self._sys = _Systems([self.params], [self.road], copies=capacity, kinematics=self.kinematics,
                             steps_per_period=self._spp_arg, threads=self.threads, model_path=self.model_path)

    @property
    def dt(self) -> float:
        """The interval of one call: one forcing period [s]."""
        return self.road.period

    @property
    def steps_per_period(self) -> int:
        return self._sys.steps_per_period

    @property
    def timestep(self) -> float:
        return float(self._sys.timesteps[0])

    @property
    def time(self) -> float:
        """Absolute time at which the next call starts."""
        return self.t0 + self.calls * self.road.period

    def __call__(self, X) -> np.ndarray:
        X = np.asarray(X, float)
        if X.ndim != 2 or X.shape[1] != 14:
            raise ParameterError("X", X.shape, "an array of shape (k, 14): public q then qdot")
        if not np.all(np.isfinite(X)):
            # MuJoCo would silently reset such a state (and clear its warning): refuse it here
            raise ParameterError("X", "non-finite state", "finite states")
        k = X.shape[0]
        if k > self._sys.n * self._sys.copies:
            self._build(k)
        t = self.time
        with callback.installed():
            out, bad = self._sys.advance(np.arange(k), X, np.full(k, t))
        if bad.any():
            raise DivergenceError(
                f"simulation diverged in the forcing period starting at t = {t:.6g} s (MuJoCo bad-state "
                f"warning or non-finite state) with {_describe(self.params, self.road)}",
                time=t + self.road.period, values=_describe(self.params, self.road))
        self.calls += 1
        return out


def period_map(params: Params | None = None, road: Road | None = None, *, kinematics: str = "paper",
               steps_per_period: int | None = None, threads: int = 0, t0: float = 0.0,
               model_path=None) -> PeriodMap:
    """The MuJoCo period map as `step(X)` for analysis.lyapunov.lyapunov (see PeriodMap)."""
    return PeriodMap(params, road, kinematics=kinematics, steps_per_period=steps_per_period,
                     threads=threads, t0=t0, model_path=model_path)


class MujocoTangent:
    """`tangent_step(x) -> (x_next, J)`: one forcing period of MuJoCo and its Jacobian by centred
    finite differences, all 1 + 2*14 runs in one batch call (x, x +- h_j e_j).

    h_j = eps * FD_SCALE[j] (default eps = FD_EPS = 1e-6: 1e-7 m / rad on positions, 1e-6 m/s on
    rates). The RK4 map is smooth except where a stage crosses a damper switch (dDelta = 0) or a
    free length (|x|^n), where its derivative jumps by O(h c); a centred difference that straddles
    such a point averages the two one-sided derivatives. See docs/lyapunov.md for the eps scan.
    """

    def __init__(self, params: Params | None = None, road: Road | None = None, *, kinematics: str = "paper",
                 steps_per_period: int | None = None, threads: int = 0, t0: float = 0.0, eps: float = FD_EPS,
                 model_path=None):
        try:
            eps = float(eps)
        except (TypeError, ValueError):
            raise ParameterError("eps", eps, "a number in (0, 1e-2]") from None
        if not (0 < eps <= 1e-2):
            raise ParameterError("eps", eps, "a number in (0, 1e-2]")
        self.h = eps * FD_SCALE
        self.map = PeriodMap(params, road, kinematics=kinematics, steps_per_period=steps_per_period,
                             threads=threads, t0=t0, capacity=29, model_path=model_path)
        self.dt = self.map.dt

    def __call__(self, x):
        x = np.asarray(x, float)
        if x.shape != (14,):
            raise ParameterError("x", x.shape, "a state of shape (14,)")
        E = np.diag(self.h)
        X = np.vstack([x[None], x + E, x - E])
        Y = self.map(X)
        J = (Y[1:15] - Y[15:29]).T / (2 * self.h)
        return Y[0], J


def tangent_map(params=None, road=None, **kw) -> MujocoTangent:
    """The MuJoCo FD tangent map of one period as `tangent_step` (see MujocoTangent)."""
    return MujocoTangent(params, road, **kw)


class OdeTangent:
    """The analytic-ODE reference `tangent_step(x) -> (x_next, J)`: one forcing period of classical
    RK4 on fullcar_mj.ode.rhs with steps_per_period steps (stage times t, t+h/2, t+h/2, t+h as
    MuJoCo), and the exact derivative of that RK4 map: the same stages applied to the variational
    equation with ode.jacobian (one-sided damper derivative, the branch rhs uses).
    Call j starts at t0 + j T. Python per step (about 40 ms per period at 128 steps)."""

    def __init__(self, params: Params | None = None, road: Road | None = None, *,
                 steps_per_period: int | None = None, t0: float = 0.0):
        self.params, self.road = params or Params(), road or Road()
        self.c = ode.constants(self.params)
        self.h = timestep_for(self.params, self.road, steps_per_period)
        self.steps_per_period = int(round(self.road.period / self.h))
        self.dt = self.road.period
        self.t0, self.calls = float(t0), 0

    @property
    def time(self) -> float:
        return self.t0 + self.calls * self.road.period

    def __call__(self, x):
        y = np.array(x, float)
        if y.shape != (14,):
            raise ParameterError("x", y.shape, "a state of shape (14,)")
        P = np.eye(14)
        h, c, road, rhs, jac = self.h, self.c, self.road, ode.rhs, ode.jacobian
        t0 = self.time
        for i in range(self.steps_per_period):
            t = t0 + i * h
            k1 = rhs(t, y, c, road)
            D1 = jac(t, y, c, road)
            y2 = y + h / 2 * k1
            k2 = rhs(t + h / 2, y2, c, road)
            D2 = jac(t + h / 2, y2, c, road) @ (np.eye(14) + h / 2 * D1)
            y3 = y + h / 2 * k2
            k3 = rhs(t + h / 2, y3, c, road)
            D3 = jac(t + h / 2, y3, c, road) @ (np.eye(14) + h / 2 * D2)
            y4 = y + h * k3
            k4 = rhs(t + h, y4, c, road)
            D4 = jac(t + h, y4, c, road) @ (np.eye(14) + h * D3)
            y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            P = (np.eye(14) + h / 6 * (D1 + 2 * D2 + 2 * D3 + D4)) @ P
        if not np.all(np.isfinite(y)):
            raise DivergenceError(f"the ODE diverged in the forcing period starting at t = {t0:.6g} s with "
                                  f"{_describe(self.params, self.road)}", time=t0,
                                  values=_describe(self.params, self.road))
        self.calls += 1
        return y, P


def ode_tangent_map(params=None, road=None, **kw) -> OdeTangent:
    return OdeTangent(params, road, **kw)


def _initial_state(q0, qdot0) -> np.ndarray:
    out = []
    for name, x in (("q0", q0), ("qdot0", qdot0)):
        x = np.zeros(7) if x is None else np.asarray(x, float)
        if x.shape != (7,) or not np.all(np.isfinite(x)):
            raise ParameterError(name, "array", "7 finite values in the order z_s, phi, theta, z_fl, z_fr, z_rl, z_rr")
        out.append(x)
    return np.concatenate(out)


def _lengths(road: Road, transient, duration, n_segments) -> tuple[int, int]:
    transient = _check_seconds("transient", transient, True)
    duration = _check_seconds("duration", duration, False)
    nt = int(round(transient * road.f))
    n = int(round(duration * road.f))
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
    trajectories through the MuJoCo period map (analysis.lyapunov.lyapunov, d0, renormalised every
    period) -> LyapunovResult. engine="ode": the top exponent of the QR method on the analytic ODE
    tangent maps (k = 1) -> SpectrumResult (its .lambda1, .stderr[0]). Raises DivergenceError if the
    response diverges.
    """
    params, road = params or Params(), road or Road()
    n_segments = _check_count("n_segments", n_segments, 2)
    nt, n = _lengths(road, transient, duration, n_segments)
    x0 = _initial_state(q0, qdot0)
    if engine == "mujoco":
        step = period_map(params, road, kinematics=kinematics, steps_per_period=steps_per_period, threads=threads,
                          model_path=model_path)
        return alyap.lyapunov(step, x0, road.period, n, d0=d0, transient=nt, n_segments=n_segments)
    if engine == "ode":
        if kinematics != "paper":
            raise ParameterError("kinematics", kinematics, "paper (the analytic ODE has only the paper's kinematics)")
        return alyap.lyapunovspectrum(OdeTangent(params, road, steps_per_period=steps_per_period), x0,
                                      road.period, n, k=1, transient=nt, n_segments=n_segments)
    raise ParameterError("engine", engine, "mujoco or ode")


def spectrum(params: Params | None = None, road: Road | None = None, *, transient: float = 200.0,
             duration: float = 1500.0, engine: str = "mujoco", k: int = 14, kinematics: str = "paper",
             steps_per_period: int | None = None, threads: int = 0, n_segments: int = 10,
             q0=None, qdot0=None, eps: float = FD_EPS, model_path=None):
    """The k largest exponents by QR (analysis.lyapunov.lyapunovspectrum) from MuJoCo FD tangent
    maps (engine="mujoco") or the analytic ODE's (engine="ode"); lengths as in `lambda1`."""
    params, road = params or Params(), road or Road()
    n_segments = _check_count("n_segments", n_segments, 2)
    nt, n = _lengths(road, transient, duration, n_segments)
    x0 = _initial_state(q0, qdot0)
    if engine == "mujoco":
        ts = MujocoTangent(params, road, kinematics=kinematics, steps_per_period=steps_per_period,
                           threads=threads, eps=eps, model_path=model_path)
    elif engine == "ode":
        ts = OdeTangent(params, road, steps_per_period=steps_per_period)
    else:
        raise ParameterError("engine", engine, "mujoco or ode")
    return alyap.lyapunovspectrum(ts, x0, road.period, n, k=k, transient=nt, n_segments=n_segments)


@dataclasses.dataclass(frozen=True)
class ManyResult:
    """Largest exponents of n parameter points (lockstep Benettin, see lambda1_many).

    lambda1, stderr (n,) in nats/s (NaN where failed), *_bits in bits/s; reasons[i] is empty on
    success; strobe (n, keep, 14): the reference trajectory's states at the last `keep` periods
    (NaN for failed points); transient, n: periods; dt: the forcing periods (n,).
    """

    lambda1: np.ndarray
    stderr: np.ndarray
    reasons: tuple
    strobe: np.ndarray
    transient: int
    n: int
    n_segments: int
    d0: float
    dt: np.ndarray

    @property
    def lambda1_bits(self):
        return self.lambda1 * alyap.BITS_PER_NAT

    @property
    def stderr_bits(self):
        return self.stderr * alyap.BITS_PER_NAT

    @property
    def ok(self):
        return np.array([r == "" for r in self.reasons])


def lambda1_many(params: Sequence[Params] | Params, roads: Sequence[Road] | Road, *, transient: int = 640,
                 periods: int = 4800, q0=None, qdot0=None, t0=0.0, kinematics: str = "paper",
                 steps_per_period: int | None = None, threads: int = 0, d0: float = 1e-8,
                 n_segments: int = 10, keep: int = 0,
                 progress: Callable[[int], None] | None = None, model_path=None) -> ManyResult:
    """λ1 of many parameter points at once: two MuJoCo simulations per point in one batch, all
    advanced one forcing period per batch call (parallel on `threads`, 0 = all cores).

    Exactly Benettin's two-trajectory method of analysis.lyapunov.lyapunov (same seeded initial
    direction, renormalisation to d0 every period, `transient` periods not accumulated, standard
    error from n_segments consecutive segments), run in lockstep: a point's result equals
    alyap.lyapunov with the period map of that point (tested). Lengths are in forcing periods.
    q0/qdot0: (7,) or (n, 7) public start states at time t0 (scalar or (n,)). A point that
    diverges gets NaN and a reason; the others go on. progress(j) after each period.
    """
    n_pts = max(len(x) if isinstance(x, (list, tuple)) else 1 for x in (params, roads))
    ps = list(params) if isinstance(params, (list, tuple)) else [params] * n_pts
    rs = list(roads) if isinstance(roads, (list, tuple)) else [roads] * n_pts
    if not (len(ps) == len(rs) == n_pts) or n_pts == 0:
        raise ParameterError("params/roads", (len(ps), len(rs)), "one value, or the same number of each (>= 1)")
    transient = _check_count("transient", transient, 0)
    periods = _check_count("periods", periods, 1)
    n_segments = _check_count("n_segments", n_segments, 2)
    keep = _check_count("keep", keep, 0)
    if periods < 2 * n_segments:
        raise ParameterError("periods", periods, f">= 2 x n_segments = {2 * n_segments}")
    if keep > periods:
        raise ParameterError("keep", keep, f"<= periods = {periods}")
    d = 14
    q0 = np.zeros((n_pts, 7)) if q0 is None else np.broadcast_to(np.asarray(q0, float), (n_pts, 7))
    qdot0 = np.zeros((n_pts, 7)) if qdot0 is None else np.broadcast_to(np.asarray(qdot0, float), (n_pts, 7))
    x0 = np.concatenate([q0, qdot0], axis=1)
    # the same admissible range of d0 as analysis.lyapunov (it is called there for one point)
    scale = np.maximum(1.0, np.linalg.norm(np.nan_to_num(x0), axis=1))
    if not (np.isfinite(d0) and np.all(100 * np.finfo(float).eps * scale < d0) and np.all(d0 <= 1e-2 * scale)):
        raise ParameterError("d0", d0, "(100 eps, 1e-2] x max(1, |x0|)")
    sysm = _Systems(ps, rs, copies=2, kinematics=kinematics, steps_per_period=steps_per_period, threads=threads,
                    model_path=model_path)
    T = sysm.periods
    t0 = np.broadcast_to(np.asarray(t0, float), (n_pts,))

    u = alyap._make_rng(None).standard_normal(d)  # analysis.lyapunov's seeded direction (rng=None)
    u /= np.linalg.norm(u)
    X = np.empty((n_pts, 2, d))
    X[:, 0] = x0
    X[:, 1] = x0 + d0 * u
    logs = np.zeros((n_pts, periods))
    strobe = np.full((n_pts, keep, d), np.nan)
    reasons = [""] * n_pts
    bad0 = ~np.all(np.isfinite(x0), axis=1)
    for i in np.flatnonzero(bad0):
        reasons[i] = "non-finite initial state (the run it continues diverged)"
    active = np.flatnonzero(~bad0)
    log_d0 = math.log(d0)
    with callback.installed():
        for it in range(transient + periods):
            if active.size == 0:
                break
            ids = (2 * active[:, None] + np.arange(2)).ravel()
            tt = np.repeat(t0[active] + it * T[active], 2)
            out, bad = sysm.advance(ids, X[active].reshape(-1, d), tt)
            out = out.reshape(-1, 2, d)
            bad = bad.reshape(-1, 2).any(axis=1)
            delta = out[:, 1] - out[:, 0]
            dist = np.linalg.norm(delta, axis=1)
            zero = (dist == 0.0) & ~bad
            for i in active[bad]:
                reasons[i] = (f"diverged in forcing period {it + 1} (t <= {t0[i] + (it + 1) * T[i]:.6g} s): "
                              f"{_describe(ps[i], rs[i])}")
            for i in active[zero]:
                reasons[i] = f"underflow: the two trajectories coincide after period {it + 1}"
            good = ~(bad | zero)
            a, out, delta, dist = active[good], out[good], delta[good], dist[good]
            if it >= transient:
                j = it - transient
                logs[a, j] = np.log(dist) - log_d0
                if j >= periods - keep:
                    strobe[a, j - (periods - keep)] = out[:, 0]
            out[:, 1] = out[:, 0] + delta * (d0 / dist)[:, None]
            X[a] = out
            active = a
            if progress is not None:
                progress(it + 1)
    lam = np.full(n_pts, np.nan)
    err = np.full(n_pts, np.nan)
    for i in range(n_pts):
        if reasons[i]:
            continue
        lam[i] = logs[i].sum() / (periods * T[i])
        err[i] = float(alyap._stderr(alyap._segment_rates(logs[i], T[i], n_segments)))
    strobe[[bool(r) for r in reasons]] = np.nan
    return ManyResult(lambda1=lam, stderr=err, reasons=tuple(reasons), strobe=strobe, transient=transient,
                      n=periods, n_segments=n_segments, d0=float(d0), dt=T)


#: bifurcate --lyapunov: periods run from the end state of each run to align the perturbation
#: (not accumulated), and the default number of accumulated periods (400 T = 125 s at 3.2 Hz)
SWEEP_ALIGN_PERIODS = 20
SWEEP_PERIODS = 400


def classify_sweep(runs, q, qdot, *, periods: int, lyapunov_periods: int = SWEEP_PERIODS,
                   kinematics: str = "paper", steps_per_period: int | None = None, threads: int = 0,
                   progress: Callable[[int], None] | None = None, model_path=None) -> dict:
    """λ1 and the analysis.classify label of every run of a sweep (bifurcate --lyapunov).

    runs: [(Params, Road)]; q, qdot (n, keep, 7): the strobe points of runs that started from rest
    at t = 0 and ran `periods` forcing periods. λ1 continues each run from its last strobe state at
    t = periods T: SWEEP_ALIGN_PERIODS periods of alignment, then `lyapunov_periods` accumulated
    (lambda1_many, all values in one batch). The label classifies the run's strobe points (q, qdot)
    with that λ1. Returns arrays lambda1, lambda1_err (1/s), label (str), period (0: none).
    """
    ps, rs = [p for p, _ in runs], [r for _, r in runs]
    t0 = periods * np.array([r.period for r in rs])
    res = lambda1_many(ps, rs, transient=SWEEP_ALIGN_PERIODS, periods=lyapunov_periods, q0=q[:, -1],
                       qdot0=qdot[:, -1], t0=t0, kinematics=kinematics, steps_per_period=steps_per_period,
                       threads=threads, progress=progress, model_path=model_path)
    from analysis.classify import classify

    labels, period = [], np.zeros(len(runs), int)
    for i in range(len(runs)):
        pts = np.concatenate([q[i], qdot[i]], axis=1)
        if res.reasons[i] or not np.all(np.isfinite(pts)):
            labels.append("divergent")
            continue
        c = classify(pts, res.lambda1[i], res.stderr[i])
        labels.append(c.label)
        period[i] = c.period or 0
    return dict(lambda1=res.lambda1, lambda1_err=res.stderr, label=np.array(labels), period=period)
