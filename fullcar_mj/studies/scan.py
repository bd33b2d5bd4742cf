"""Scans of many runs, one computation for all of them: the label of a list of (Params, Road) runs
(what `bifurcate --lyapunov` does per value and what every tile of a chaos map does per point),
λ1 of a list of runs (the `lyapunov` scan), and the tiles of the 2-D maps (their grid and zarr
store are the shell's: shell.maps).

Every function a tile runs takes plain, picklable data (Params/Road dataclasses, numbers, the
model path) and builds its mujoco.batch where it runs, so shell.runner can execute it in this
process or on any Dask worker; the numbers are bit-identical either way (a batch's results do not
depend on its composition or its thread count). Nothing here imports dask.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Callable, Sequence

import numpy as np

from analysis.classify import LABELS

from ..engine import strobe as engine_strobe
from ..model import Params, Road, with_value
from .exponents import label_values, lambda1_many

#: periods run from the end state of each run to align the perturbation before λ1 (not accumulated)
ALIGN_PERIODS = 20
#: label codes of the map (one table, stored in the store's attributes): 0 = not computed, then
#: analysis.classify.LABELS in order ("divergent": the run or its λ1 continuation diverged)
LABEL_CODES = ("not computed",) + tuple(LABELS)
#: the body coordinates whose max|x| over the kept strobe points the map stores
BODY = ("z_s", "phi", "theta")
FOLLOW = ("none", "up", "down", "both")


@dataclasses.dataclass(frozen=True)
class ScanSettings:
    """How each run of a scan is computed: `periods` forcing periods from its start state, the last
    `keep` strobe points kept (early exit: engine.settle); with `lyapunov_periods`, λ1 too (from the
    Floquet multipliers of a run that stopped on a stable orbit, else Benettin continued from its
    end state: `align_periods` of alignment, then `lyapunov_periods` accumulated) and a label."""

    periods: int = 300
    keep: int = 100
    lyapunov_periods: int | None = None
    align_periods: int = ALIGN_PERIODS
    kinematics: str = "paper"
    steps_per_period: int | None = None
    early_exit: bool = True
    threads: int = 0
    model_path: str | None = None

    def cost(self, chain_length: int = 1) -> int:
        """Batch calls of one forcing period a label_runs call makes at most (its progress total)."""
        return chain_length * self.periods + (self.align_periods + self.lyapunov_periods if self.lyapunov_periods else 0)


@dataclasses.dataclass(frozen=True)
class Labelled:
    """Per run: strobe points q, qdot (n, keep, 7) and t (n, keep), diverged, reason, stopped (periods
    simulated), orbit_period / orbit_lambda1 (a stable orbit it stopped on; 0 / NaN: none);
    lift_fraction, min_tyre_load (n, 4): the tyres' contact over the kept periods (engine.contact);
    with λ1: lambda1, lambda1_err [1/s], label (str) and period (0: none), else None."""

    q: np.ndarray
    qdot: np.ndarray
    t: np.ndarray
    diverged: np.ndarray
    reason: tuple
    stopped: np.ndarray
    orbit_period: np.ndarray
    orbit_lambda1: np.ndarray
    lift_fraction: np.ndarray
    min_tyre_load: np.ndarray
    lambda1: np.ndarray | None = None
    lambda1_err: np.ndarray | None = None
    label: np.ndarray | None = None
    period: np.ndarray | None = None

    @property
    def end(self) -> tuple[np.ndarray, np.ndarray]:
        """The state (q, qdot), (n, 7) each, at the end of each run (NaN where it diverged)."""
        return self.q[:, -1], self.qdot[:, -1]


def label_runs(runs: Sequence[tuple[Params, Road]], s: ScanSettings, *, chains=None, q0=None, qdot0=None,
               strobe: Callable | None = None, progress: Callable[[int], None] | None = None) -> Labelled:
    """Label a list of (Params, Road) runs: the one computation of `bifurcate --lyapunov` and the maps.

    Each run is simulated for s.periods forcing periods from t = 0 in one mujoco.batch (early exit
    per s.early_exit) and its last s.keep strobe points are kept. chains=None: every run starts
    from q0/qdot0 ((7,) or (n, 7); default rest). chains (m, L) of run indices: run chains[c, j]
    starts from the end state of chains[c, j - 1] (phase-continuous: every run is whole forcing
    periods, so the road phase psi0 is where it started), chain c's first run from q0/qdot0 (m, 7)
    and a run after a diverged one from rest; the m chains step together, one batch per link.
    With s.lyapunov_periods, λ1 and a label per run (see ScanSettings), all remaining runs in one
    batch. strobe: the rollout (default engine.strobe); progress(1) after every batch period.
    """
    strobe = engine_strobe if strobe is None else strobe
    n = len(runs)
    ps, rs = [p for p, _ in runs], [r for _, r in runs]
    chains = np.arange(n)[:, None] if chains is None else np.asarray(chains, int).reshape(len(chains), -1)
    m = len(chains)
    tick = (lambda k: progress(1)) if progress is not None else None
    q, qdot, t = np.full((n, s.keep, 7), np.nan), np.full((n, s.keep, 7), np.nan), np.full((n, s.keep), np.nan)
    diverged, reasons = np.zeros(n, bool), [""] * n
    stopped, orbit_period, orbit_lambda1 = np.full(n, s.periods, np.int64), np.zeros(n, np.int64), np.full(n, np.nan)
    lift_fraction, min_tyre_load = np.full((n, 4), np.nan), np.full((n, 4), np.nan)
    start_q = np.broadcast_to(np.zeros(7) if q0 is None else np.asarray(q0, float), (m, 7))
    start_v = np.broadcast_to(np.zeros(7) if qdot0 is None else np.asarray(qdot0, float), (m, 7))
    for j in range(chains.shape[1]):
        idx = chains[:, j]
        res = strobe([ps[i] for i in idx], [rs[i] for i in idx], periods=s.periods, keep=s.keep, q0=start_q,
                     qdot0=start_v, kinematics=s.kinematics, steps_per_period=s.steps_per_period, threads=s.threads,
                     early_exit=s.early_exit, progress=tick, model_path=s.model_path)
        q[idx], qdot[idx], t[idx], diverged[idx] = res.q, res.qdot, res.t, ~res.ok
        stopped[idx], orbit_period[idx], orbit_lambda1[idx] = res.stopped, res.orbit_period, res.lambda1
        lift_fraction[idx], min_tyre_load[idx] = res.contact.lift_fraction, res.contact.min_tyre_load
        for i, r in zip(idx, res.reason):
            reasons[i] = r
        lost = ~res.ok[:, None]
        start_q, start_v = np.where(lost, 0.0, res.q[:, -1]), np.where(lost, 0.0, res.qdot[:, -1])
    out = Labelled(q=q, qdot=qdot, t=t, diverged=diverged, reason=tuple(reasons), stopped=stopped,
                   orbit_period=orbit_period, orbit_lambda1=orbit_lambda1, lift_fraction=lift_fraction,
                   min_tyre_load=min_tyre_load)
    if not s.lyapunov_periods:
        return out
    # a run that stopped on a stable orbit has lambda1 = ln|mu|max / (k T) from its multipliers;
    # the others get Benettin's estimate, continued from their end state
    lam1, err, failed = orbit_lambda1.copy(), np.where(orbit_period > 0, 0.0, np.nan), diverged.copy()
    rest = np.flatnonzero((orbit_period == 0) & ~diverged)
    if rest.size:
        sub = [rs[i] for i in rest]
        lam = lambda1_many([ps[i] for i in rest], sub, transient=s.align_periods, periods=s.lyapunov_periods,
                           q0=q[rest, -1], qdot0=qdot[rest, -1], t0=s.periods * np.array([r.period for r in sub]),
                           kinematics=s.kinematics, steps_per_period=s.steps_per_period, threads=s.threads,
                           progress=tick, model_path=s.model_path)
        lam1[rest], err[rest], failed[rest] = lam.lambda1, lam.stderr, ~lam.ok
    elif progress is not None:
        progress(s.align_periods + s.lyapunov_periods)
    label, period = label_values(np.concatenate([q, qdot], axis=2), lam1, err, failed)
    return dataclasses.replace(out, lambda1=lam1, lambda1_err=err, label=label, period=period)


# ------------------------------------------------------------------------------------------------
# tasks: what shell.runner executes (in this process or on a Dask worker)


def label_task(task: dict) -> Labelled:
    """label_runs(**task): a block of a 1-D scan."""
    return label_runs(**task)


def lambda1_task(task: dict):
    """studies.exponents.lambda1_many(**task): a block of the lyapunov scan."""
    return lambda1_many(**task)


def concat_lambda1(parts: list):
    """The lambda1_many results of consecutive blocks as one (ManyLyapunovResult)."""
    first = parts[0]
    arrays = {f.name: np.concatenate([getattr(p, f.name) for p in parts])
              for f in dataclasses.fields(first) if isinstance(getattr(first, f.name), np.ndarray)}
    return dataclasses.replace(first, **arrays, reason=tuple(r for p in parts for r in p.reason))


def map_tile(task: dict) -> dict:
    """One tile of a chaos map: task = dict(settings, params, road, x=(name, values), y=(name,
    values), follow, follow_axis). Labels its points (label_runs; along the follow axis each line is
    one chain, up, down or up then down) and returns per branch and point (nb, ny, nx): label codes,
    period, lambda1, lambda1_err, diverged, amplitude (nb, ny, nx, 3) of the body coordinates and the
    tyres' lift_fraction and min_tyre_load (nb, ny, nx, 4)."""
    s, params, road = task["settings"], task["params"], task["road"]
    (xname, xs), (yname, ys) = task["x"], task["y"]
    follow, along_x = task.get("follow", "none"), task.get("follow_axis", "x") == "x"
    ny, nx = len(ys), len(xs)
    grid = [with_value(*with_value(params, road, yname, y), xname, x) for y in ys for x in xs]
    index = np.arange(ny * nx).reshape(ny, nx)
    if follow == "none":
        runs, chains, where = grid, None, index[None]
    else:
        lines = index if along_x else index.T  # one chain per line along the follow axis
        order = {"up": [lines], "down": [lines[:, ::-1]], "both": [lines, lines[:, ::-1]]}[follow]
        chain = np.concatenate(order, axis=1)
        runs = [grid[i] for i in chain.ravel()]
        chains = np.arange(chain.size).reshape(chain.shape)
        nb = len(order)
        where = np.empty((nb, ny, nx), int)  # run index of each (branch, y, x)
        for b, part in enumerate(order):
            pos = chains[:, b * lines.shape[1]:(b + 1) * lines.shape[1]]
            if follow == "down" or b == 1:
                pos = pos[:, ::-1]
            where[b] = pos if along_x else pos.T
    res = label_runs(runs, s, chains=chains)
    code = np.array([LABEL_CODES.index(x) for x in res.label], np.int8)
    amp = np.max(np.abs(res.q[:, :, :len(BODY)]), axis=1)
    return dict(label=code[where], period=res.period[where].astype(np.int16), lambda1=res.lambda1[where],
                lambda1_err=res.lambda1_err[where], diverged=res.diverged[where], amplitude=amp[where],
                lift_fraction=res.lift_fraction[where], min_tyre_load=res.min_tyre_load[where])


def map_points(task: dict) -> dict:
    """Points of a refined chaos map (shell.refined): task = dict(settings, params, road, x=(name,
    values), y=(name, values) -- one value pair per run --, and optionally chains (a list of lists of
    run indices, each chain's runs continued one from the end state of the one before; default
    every run alone) with q0, qdot0 ((number of chains, 7): each chain's start, default rest).
    Chains of one length step together (label_runs); a run's numbers do not depend on which others
    share its batch. Returns per run: what map_tile returns per point, and its end state end_q,
    end_qdot (n, 7), and cpu_s: the CPU seconds of this call's thread (a round's cost, whatever else
    runs on the machine)."""
    cpu0 = time.thread_time()
    s, params, road = task["settings"], task["params"], task["road"]
    (xname, xv), (yname, yv) = task["x"], task["y"]
    runs = [with_value(*with_value(params, road, yname, y), xname, x) for x, y in zip(xv, yv)]
    n = len(runs)
    chains = task.get("chains") or [[i] for i in range(n)]
    q0 = np.zeros((len(chains), 7)) if task.get("q0") is None else np.asarray(task["q0"], float)
    qd0 = np.zeros((len(chains), 7)) if task.get("qdot0") is None else np.asarray(task["qdot0"], float)
    out = dict(label=np.zeros(n, np.int8), period=np.zeros(n, np.int16), lambda1=np.full(n, np.nan),
               lambda1_err=np.full(n, np.nan), diverged=np.zeros(n, bool), amplitude=np.full((n, len(BODY)), np.nan),
               lift_fraction=np.full((n, 4), np.nan), min_tyre_load=np.full((n, 4), np.nan),
               end_q=np.full((n, 7), np.nan), end_qdot=np.full((n, 7), np.nan))
    for length in sorted({len(c) for c in chains}):
        pick = [k for k, c in enumerate(chains) if len(c) == length]
        order = np.array([chains[k] for k in pick], int)  # (m, length) run indices
        res = label_runs([runs[i] for i in order.ravel()], s, chains=np.arange(order.size).reshape(order.shape),
                         q0=q0[pick], qdot0=qd0[pick])
        idx = order.ravel()
        out["label"][idx] = [LABEL_CODES.index(x) for x in res.label]
        out["period"][idx], out["lambda1"][idx], out["lambda1_err"][idx] = res.period, res.lambda1, res.lambda1_err
        out["diverged"][idx] = res.diverged
        out["amplitude"][idx] = np.max(np.abs(res.q[:, :, :len(BODY)]), axis=1)
        out["lift_fraction"][idx], out["min_tyre_load"][idx] = res.lift_fraction, res.min_tyre_load
        out["end_q"][idx], out["end_qdot"][idx] = res.end
    out["cpu_s"] = time.thread_time() - cpu0
    return out


# ------------------------------------------------------------------------------------------------
# tiles of a map

def tile_shape(nx: int, ny: int, points: int, follow: str, along_x: bool) -> tuple[int, int]:
    """(rows, cols) of a tile of about `points` points; a followed line is never split."""
    if follow != "none":
        return (max(1, min(ny, points // nx)), nx) if along_x else (ny, max(1, min(nx, points // ny)))
    cols = min(nx, points)
    return max(1, min(ny, points // cols)), cols


def tiles(ny: int, nx: int, shape: tuple[int, int]) -> list[tuple[int, int, slice, slice]]:
    """(tile row, tile column, y slice, x slice) of every tile, row-major."""
    ty, tx = shape
    return [(i, j, slice(i * ty, min(ny, (i + 1) * ty)), slice(j * tx, min(nx, (j + 1) * tx)))
            for i in range(math.ceil(ny / ty)) for j in range(math.ceil(nx / tx))]


def blocks(done: np.ndarray, block: int, chained: bool = False) -> list[tuple[int, int]]:
    """(lo, hi) of the blocks of a 1-D scan still to run: the values not done, in runs of at most
    `block` (a followed scan, chained, goes on in order from its first value not done); with
    nothing done, the blocks of the whole scan."""
    todo = np.flatnonzero(~done)
    if chained:
        todo = np.arange(todo[0], len(done)) if todo.size else todo
    out = []
    for run in np.split(todo, np.flatnonzero(np.diff(todo) > 1) + 1) if todo.size else []:
        out += [(int(run[i]), int(run[min(i + block, len(run)) - 1]) + 1) for i in range(0, len(run), block)]
    return out
