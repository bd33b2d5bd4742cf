"""Simulation of the full car in MuJoCo: single rollouts and batches on all cores.

All stepping happens inside MuJoCo (mujoco.batch, GIL released, the compiled passive callback):
Python runs once per recorded block or per forcing period, never per step.
"""

from __future__ import annotations

import dataclasses
from typing import Callable, Sequence

import mujoco
import mujoco.batch
import numpy as np

from . import callback
from .errors import DivergenceError, ParameterError
from .model import (PUBLIC_OF_QPOS, base_model, build_model, model_fields,
                    public_from_qpos, qpos_from_public, set_field, timestep_for)
from .params import Params, Road

#: MuJoCo's warnings on which it stops (or resets) a simulation: a bad position, velocity or
#: acceleration at some DOF
BAD_WARNINGS = [int(mujoco.mjtWarning.mjWARN_BADQACC), int(mujoco.mjtWarning.mjWARN_BADQPOS),
                int(mujoco.mjtWarning.mjWARN_BADQVEL)]
_TIME = mujoco.mjtState.mjSTATE_TIME
_BLOCK_STEPS = 20_000  # rollout block: bounds memory of long runs
# fields of model_fields that mj_setConst reads (masses and the body tree geometry)
_SETCONST_INPUTS = {"body_mass", "body_inertia", "body_pos", "site_pos", "opt.gravity", "opt.timestep"}


@dataclasses.dataclass(frozen=True)
class Trajectory:
    """A rollout in the public state order (SPEC section 1).

    t (N,) [s]; q, qdot (N, 7): z_s, phi, theta, z_fl, z_fr, z_rl, z_rr and their rates;
    road (N, 4): road heights under fl, fr, rl, rr.
    """

    t: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    road: np.ndarray
    params: Params
    road_spec: Road
    kinematics: str
    timestep: float

    @property
    def state(self) -> np.ndarray:
        """(N, 14): q then qdot."""
        return np.concatenate([self.q, self.qdot], axis=1)


def _initial(q0, qdot0, n: int = 1) -> tuple[np.ndarray, np.ndarray]:
    out = []
    for name, x in (("q0", q0), ("qdot0", qdot0)):
        x = np.zeros(7) if x is None else np.asarray(x, float)
        if x.shape[-1:] != (7,) or not np.all(np.isfinite(x)):
            raise ParameterError(name, "array", "7 finite values in the order z_s, phi, theta, z_fl, z_fr, z_rl, z_rr")
        out.append(np.broadcast_to(qpos_from_public(x), (n, 7)))
    return out[0], out[1]


def warning_counts(b: mujoco.batch.Batch) -> np.ndarray:
    """(n, 3) counters of the bad-qacc/qpos/qvel warnings of every simulation of a batch.

    Batch.warning[i, kind] is MuJoCo's mjWarningStat (last info, number): the first column is the
    index of the last offending DOF (0 for heave), only the second one counts."""
    return np.array(b.warning[:, BAD_WARNINGS, 1])


def diverged(b: mujoco.batch.Batch, before: np.ndarray, ids=None, *, t_end=None, timestep=None) -> np.ndarray:
    """Which simulations (rows `ids`, default all) diverged since `before` = warning_counts(b):
    a bad-state warning was counted, the state is non-finite, or (given t_end, the time every row
    must have reached, and the rows' timestep) the clock stopped short: MuJoCo stops stepping a
    simulation once it has flagged it, so its frozen state must never pass for a result."""
    ids = np.arange(b.warning.shape[0]) if ids is None else np.asarray(ids)
    bad = np.any(warning_counts(b)[ids] > before[ids], axis=1)
    qpos, qvel = b.bind("qpos")[ids], b.bind("qvel")[ids]
    bad |= ~(np.all(np.isfinite(qpos), axis=1) & np.all(np.isfinite(qvel), axis=1))
    if t_end is not None:
        time = b.bind("time")[ids]
        bad |= ~(np.abs(time - t_end) <= 0.5 * np.asarray(timestep))
    return bad


def _describe(params: Params, road: Road) -> dict:
    return {**params.asdict(), **{f"road.{k}": v for k, v in road.asdict().items()}}


def batch_of(runs: Sequence[tuple], *, threads: int = 0, model_path=None, copies: int = 1) -> mujoco.batch.Batch:
    """A reset mujoco.batch.Batch with one simulation per (Params, Road, kinematics, timestep) run,
    each repeated `copies` times (row i * copies + j is copy j of run i). The first run's values go
    into the shared model; fields that differ between runs are expanded per simulation."""
    m = base_model(model_path, visual=False)
    rows = [model_fields(m, p, r, k, dt) for p, r, k, dt in runs]
    for name, value in rows[0].items():
        set_field(m, name, value)
    mujoco.mj_setConst(m, mujoco.MjData(m))
    b = mujoco.batch.Batch(m, len(rows) * copies, threads)
    varying = [name for name in rows[0] if any(np.any(row[name] != rows[0][name]) for row in rows[1:])]
    for name in varying:
        field = b.expand(name)
        field[:] = np.repeat(np.stack([row[name] for row in rows]), copies, axis=0).reshape(field.shape)
    if set(varying) & _SETCONST_INPUTS:
        b.set_const()
    b.reset()
    return b


def simulate(params: Params | None = None, road: Road | None = None, *, duration: float | None = None,
             periods: int | None = None, q0=None, qdot0=None, t0: float = 0.0,
             kinematics: str = "paper", steps_per_period: int | None = None,
             timestep: float | None = None, record_every: int = 1,
             model_path=None) -> Trajectory:
    """Integrate the car with MuJoCo's RK4 from (q0, qdot0) at time t0 (default: rest at t0 = 0).

    Give the length as `periods` (forcing periods) or `duration` (seconds; rounded to whole
    steps). Every `record_every`-th step is recorded, plus the initial state. Raises
    DivergenceError (with the parameter values) if the state becomes non-finite or MuJoCo flags a
    bad acceleration, position or velocity, on which it would otherwise reset silently.
    """
    params, road = params or Params(), road or Road()
    dt = timestep_for(params, road, steps_per_period, timestep)
    if (duration is None) == (periods is None):
        raise ParameterError("duration/periods", (duration, periods), "exactly one of them")
    if periods is not None:
        if isinstance(periods, bool) or not isinstance(periods, (int, np.integer)) or periods < 1:
            raise ParameterError("periods", periods, "an integer >= 1")
        nstep = int(round(periods * road.period / dt))
    else:
        try:
            duration = float(duration)
        except (TypeError, ValueError):
            raise ParameterError("duration", duration, "> 0 s") from None
        if not duration > 0 or not np.isfinite(duration):
            raise ParameterError("duration", duration, "> 0 s")
        nstep = int(round(duration / dt))
    if isinstance(record_every, bool) or not isinstance(record_every, (int, np.integer)) or record_every < 1:
        raise ParameterError("record_every", record_every, "an integer >= 1")
    nstep = max(nstep - nstep % record_every, record_every)

    qpos0, qvel0 = _initial(q0, qdot0)
    b = batch_of([(params, road, kinematics, dt)], threads=1, model_path=model_path)
    b.bind("qpos")[:] = qpos0
    b.bind("qvel")[:] = qvel0
    b.bind("time")[:] = t0

    t_out, qpos_out, qvel_out = [np.array([t0])], [qpos0.copy()], [qvel0.copy()]
    done = 0
    with callback.installed():
        while done < nstep:
            block = min(_BLOCK_STEPS - _BLOCK_STEPS % record_every, nstep - done)
            before = warning_counts(b)
            rec = b.rollout(block, record=(_TIME, "qpos", "qvel"))
            t, qp, qv = rec[_TIME][0, :, 0], rec["qpos"][0], rec["qvel"][0]
            finite = np.all(np.isfinite(qp), axis=1) & np.all(np.isfinite(qv), axis=1)
            t_end = t0 + (done + block) * dt
            if diverged(b, before, t_end=t_end, timestep=dt)[0] or not finite.all():
                k = int(np.argmin(finite)) if not finite.all() else block - 1
                raise DivergenceError(
                    f"simulation diverged near t = {t[k]:.6g} s (MuJoCo bad-state warning or "
                    f"non-finite state) with {_describe(params, road)}",
                    time=float(t[k]), values=_describe(params, road))
            sel = slice(record_every - 1, None, record_every)
            t_out.append(t[sel]); qpos_out.append(qp[sel]); qvel_out.append(qv[sel])
            done += block
    t = np.concatenate(t_out)
    return Trajectory(t=t, q=public_from_qpos(np.concatenate(qpos_out)),
                      qdot=public_from_qpos(np.concatenate(qvel_out)), road=road.heights(t),
                      params=params, road_spec=road, kinematics=kinematics, timestep=dt)


@dataclasses.dataclass(frozen=True)
class StrobeResult:
    """Stroboscopic samples (t_k = k/f) of many runs: q, qdot (n, keep, 7) in public order, t (n, keep).

    diverged[i] is True for a run that blew up (its samples are NaN from then on); reasons[i] says
    why and with which values.
    """

    q: np.ndarray
    qdot: np.ndarray
    t: np.ndarray
    diverged: np.ndarray
    reasons: tuple


def strobe(params: Sequence[Params] | Params, roads: Sequence[Road] | Road, *, periods: int = 300,
           keep: int = 100, q0=None, qdot0=None, kinematics: str | Sequence[str] = "paper",
           steps_per_period: int | None = None, threads: int = 0,
           progress: Callable[[int], None] | None = None, model_path=None) -> StrobeResult:
    """Run n simulations in one mujoco.batch (on `threads` threads, 0 = all cores) for `periods`
    forcing periods each and keep the stroboscopic states of the last `keep` periods.

    params/roads/kinematics are one value for all runs or one per run; each run gets its own model
    values through expanded fields. progress(k) is called after each forcing period with k periods
    done (so the total is `periods`).
    """
    n = max(len(x) if isinstance(x, (list, tuple)) else 1 for x in (params, roads, kinematics))
    ps = list(params) if isinstance(params, (list, tuple)) else [params] * n
    rs = list(roads) if isinstance(roads, (list, tuple)) else [roads] * n
    ks = list(kinematics) if isinstance(kinematics, (list, tuple)) else [kinematics] * n
    if not (len(ps) == len(rs) == len(ks) == n) or n == 0:
        raise ParameterError("params/roads", (len(ps), len(rs), len(ks)), "one value, or the same number of each (>= 1)")
    for name, x, lo in (("periods", periods, 1), ("keep", keep, 1)):
        if isinstance(x, bool) or not isinstance(x, (int, np.integer)) or x < lo:
            raise ParameterError(name, x, f"an integer >= {lo}")
    if keep > periods:
        raise ParameterError("keep", keep, f"<= periods = {periods}")
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 0:
        raise ParameterError("threads", threads, "an integer >= 0 (0: all cores)")
    spp = steps_per_period
    dts = [timestep_for(p, r, spp) for p, r in zip(ps, rs)]
    spp_eff = int(round(rs[0].period / dts[0]))
    periods_of = np.array([r.period for r in rs])

    b = batch_of(list(zip(ps, rs, ks, dts)), threads=threads, model_path=model_path)
    qpos0, qvel0 = _initial(q0, qdot0, n)
    qpos, qvel, time = b.bind("qpos"), b.bind("qvel"), b.bind("time")
    qpos[:], qvel[:], time[:] = qpos0, qvel0, 0.0

    q_out = np.full((n, keep, 7), np.nan)
    v_out = np.full((n, keep, 7), np.nan)
    t_out = np.full((n, keep), np.nan)
    failed = np.zeros(n, bool)
    reasons = [""] * n
    active = np.arange(n)
    with callback.installed():
        for period in range(periods):
            if active.size == 0:
                break
            before = warning_counts(b)
            b.step(ids=None if active.size == n else active, nstep=spp_eff)
            bad = diverged(b, before, active, t_end=(period + 1) * periods_of[active],
                           timestep=np.asarray(dts)[active])
            for i in active[bad]:
                failed[i] = True
                reasons[i] = (f"diverged in forcing period {period + 1} (t <= {(period + 1) * rs[i].period:.6g} s): "
                              f"{_describe(ps[i], rs[i])}")
            active = active[~bad]
            j = period - (periods - keep)
            if j >= 0:
                q_out[active, j] = qpos[active]
                v_out[active, j] = qvel[active]
                t_out[active, j] = time[active]
            if progress is not None:
                progress(period + 1)
    return StrobeResult(q=public_from_qpos(q_out), qdot=public_from_qpos(v_out), t=t_out,
                        diverged=failed, reasons=tuple(reasons))



def linearize(params: Params | None = None, road: Road | None = None, q=None, qdot=None, *,
              t: float = 0.0, kinematics: str = "paper", eps: float = 1e-7) -> np.ndarray:
    """Continuous-time Jacobian d(qdot, qddot)/d(q, qdot) (14, 14, public order) of the MuJoCo
    model at state (q, qdot, t): centred finite differences of mj_forward's qacc, with the
    callback installed (so it holds MuJoCo's mass matrix, gravity and the compiled forces).

    mujoco.mjd_transitionFD would give the discrete map, but it refuses the RK4 integrator.
    """
    params, road = params or Params(), road or Road()
    m = build_model(params, road, kinematics=kinematics)
    d = mujoco.MjData(m)
    qpos0, qvel0 = (x[0] for x in _initial(q, qdot))
    x0 = np.concatenate([qpos0, qvel0])
    J = np.zeros((14, 14))
    with callback.installed():
        def qacc(x):
            d.qpos[:], d.qvel[:], d.time = x[:7], x[7:], t
            mujoco.mj_forward(m, d)
            return d.qacc.copy()
        for i in range(14):
            e = np.zeros(14)
            e[i] = eps
            J[7:, i] = (qacc(x0 + e) - qacc(x0 - e)) / (2 * eps)
    J[:7, 7:] = np.eye(7)
    perm = np.concatenate([PUBLIC_OF_QPOS, 7 + PUBLIC_OF_QPOS])
    return J[np.ix_(perm, perm)]


def natural_frequencies(params: Params | None = None, *, kinematics: str = "paper") -> np.ndarray:
    """Undamped natural frequencies [Hz] of the MuJoCo model at its rest state, ascending: the
    imaginary parts of the eigenvalues of `linearize` with the dampers off."""
    params = (params or Params()).replace(c_up=0.0, c_down=0.0, c_t=0.0)
    lam = np.linalg.eigvals(linearize(params, Road(A=0.0), kinematics=kinematics))
    return np.sort(np.abs(lam.imag))[::2] / (2 * np.pi)  # conjugate pairs
