"""Stepped-sine frequency response (Fig. 3 of the paper): f swept up and down, jumps and regions.

    python -m fullcar_mj.sweep                  # default grid: 2.5-6 Hz, df = 0.01 Hz, 20 s per step
    python -m fullcar_mj.sweep --preset paper   # the paper's grid: 0.01-10 Hz, df = 0.001 Hz, 50 s

The up and the down sweep run concurrently, as two simulations of one mujoco.batch. Each sweep
carries its state from step to step, and the road phase is continuous across the frequency steps:
every dwell restarts MuJoCo's clock at t = 0 with the road phase psi0 set to the phase the road had
reached at the end of the previous dwell (docs/sweep.md). Per dwell and coordinate: the amplitude
max|x| over the second half of the dwell, min and max, the spread and the period of the stroboscopic
points (t = k/f) of the second half. A checkpoint is written after every block of dwells; --resume
continues an interrupted sweep bit for bit.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import hashlib
import io as _io
import math
import time
from pathlib import Path
from typing import Callable

import mujoco
import mujoco.batch
import numpy as np

from analysis.response import find_jumps, find_regions, strobe_period, strobe_spread

from . import callback, cli, io
from .errors import DivergenceError, ParameterError
from .model import (MAX_OMEGA_DT, MIN_STEPS_PER_PERIOD, base_model, max_frequency, model_fields,
                    public_from_qpos, qpos_from_public, set_field)
from .params import COORDINATES, MODEL_PATH, UNITS, Params, Road
from .simulation import diverged, warning_counts

DEFAULT_OUT = Path("results/sweep")
DIRECTIONS = ("up", "down")
#: stroboscopic points a dwell's second half must hold for a spread and a period (period 2 needs 4)
MIN_STROBE = 4
#: relative tolerance of strobe_period (times the dwell's amplitude of that coordinate)
PERIOD_RTOL = 1e-2
#: regions of fewer steps are dropped (an isolated unsettled dwell right after a jump is no region)
REGION_MIN_STEPS = 2
#: a paper feature and a found one match when they are this close [Hz]
MATCH_TOL = 0.15
#: a paper jump that find_jumps' default (20 % of the amplitude) misses is looked for down to this
WEAK_REL_THRESHOLD = 0.05

PRESETS = {
    # 1.4e7 simulation steps: 116 s measured on a shared 2-core machine, ~50 s on 2 free cores
    "default": dict(fmin=2.5, fmax=6.0, df=0.01, dwell=20.0, dt=1e-3),
    # SPEC section 4 / the paper's section 3: 9991 steps of 50 s each way, 1e9 simulation steps (1-2 h)
    "paper": dict(fmin=0.01, fmax=10.0, df=0.001, dwell=50.0, dt=1e-3, A=0.06, alpha=58.0, beta=9.0),
}

# ------------------------------------------------------------------------------------------------
# THE PAPER'S VALUES (Zhu & Ishitobi 2006, section 3, text on Fig. 3; A = 0.06 m, alpha = 58 deg,
# beta = 9 deg). Not ours: this table is what the comparison compares against.
#   (direction, coordinate, feature, f_lo, f_hi, note); a jump has f_lo == f_hi, "direction" is the
#   sweep direction, "note" the paper's wording.
PAPER_FEATURES = (
    ("up", "z_s", "jump", 3.51, 3.51, "jump"),
    ("up", "z_s", "jump", 3.91, 3.91, "jump"),
    ("up", "z_s", "jump", 4.82, 4.82, "jump"),
    ("up", "z_s", "region", 5.07, 5.39, "beats"),
    ("down", "z_s", "jump", 4.76, 4.76, "small upward jump"),
    ("down", "z_s", "jump", 2.92, 2.92, "several small upward jumps around"),
    ("down", "z_s", "region", 5.07, 5.39, "beats (begin 5.39, end 5.07)"),
    ("down", "z_s", "region", 2.92, 3.34, "unstable region, not in the up sweep"),
    ("up", "phi", "region", 5.09, 5.39, "unstable region"),
    ("down", "phi", "region", 5.07, 5.39, "unstable region"),
    ("down", "phi", "region", 2.93, 3.55, "unstable region"),
    ("down", "phi", "jump", 3.55, 3.55, "only a small jump"),
    ("up", "theta", "jump", 3.51, 3.51, "upward jump"),
    ("up", "theta", "jump", 3.91, 3.91, "several downward jumps around"),
    ("up", "theta", "region", 5.09, 5.40, "beats"),
    ("down", "theta", "jump", 3.55, 3.55, "only one upward jump"),
    ("down", "theta", "region", 5.09, 5.40, "beats"),
    ("down", "theta", "region", 2.90, 3.30, "beating oscillations"),
    ("up", "z_fl", "jump", 3.51, 3.51, "downward jump"),
    ("up", "z_fl", "region", 5.08, 5.40, "beats, surrounded by two period-2 regions"),
    ("down", "z_fl", "jump", 3.55, 3.55, "upward jump"),
    ("down", "z_fl", "jump", 2.92, 2.92, "several small upward jumps around"),
    ("down", "z_fl", "region", 5.06, 5.40, "unstable region"),
    ("down", "z_fl", "region", 2.93, 3.34, "unstable region"),
)
#: the coordinates plotted, as in Fig. 3 (a)-(h)
FIG3_COORDINATES = ("z_s", "phi", "theta", "z_fl")

_ROAD_SLOT_F, _ROAD_SLOT_PSI0 = 1, 4  # offsets in the "road" numeric [A f alpha beta psi0]
CHECKPOINT = "checkpoint.npz"
#: default checkpoint block: dwells of about this many simulation steps (~1 min at 150 k steps/s)
CHECKPOINT_STEPS = 10_000_000
_CHECKPOINT_FORMAT = 1


# ------------------------------------------------------------------------------------------------
# settings


def frequency_grid(fmin: float, fmax: float, df: float) -> np.ndarray:
    """fmin, fmin + df, ... <= fmax (rounded to 1e-9 Hz, so 2.5 + 101 * 0.01 prints as 3.51)."""
    n = int(math.floor((fmax - fmin) / df + 1e-9)) + 1
    return np.round(fmin + df * np.arange(n), 9)


@dataclasses.dataclass(frozen=True)
class SweepSettings:
    """Everything that determines a sweep's result (the checkpoint is tied to it)."""

    fmin: float
    fmax: float
    df: float
    dwell: float  #: requested dwell per frequency step [s]; each dwell is N = round(dwell/dt) steps
    dt: float  #: requested RK4 step [s]; each step's is 1/(f n), n = round(1/(f dt)) steps per period
    params: Params = Params()
    road: Road = Road()  #: A, alpha, beta and the initial phase psi0; its f is not used
    kinematics: str = "paper"
    model: str | None = None
    settle: int = 1  #: unrecorded dwells at each sweep's first frequency, from rest


    def __post_init__(self):
        vals = {}
        for name in ("fmin", "fmax", "df", "dwell", "dt"):
            x = getattr(self, name)
            try:
                x = float(x)
            except (TypeError, ValueError):
                raise ParameterError(f"--{name}", x, "a number") from None
            if not math.isfinite(x) or x <= 0:
                raise ParameterError(f"--{name}", x, "a finite number > 0")
            vals[name] = x
            object.__setattr__(self, name, x)
        if vals["fmax"] > 100.0:
            raise ParameterError("--fmax", vals["fmax"], "<= 100 Hz")
        if vals["fmin"] >= vals["fmax"]:
            raise ParameterError("--fmin/--fmax", (vals["fmin"], vals["fmax"]), "fmin < fmax")
        if vals["df"] > vals["fmax"] - vals["fmin"]:
            raise ParameterError("--df", vals["df"], f"<= fmax - fmin = {vals['fmax'] - vals['fmin']:g} Hz",
                                 "a sweep needs at least two frequency steps")
        if (vals["fmax"] - vals["fmin"]) / vals["df"] > 1e6:
            raise ParameterError("--df", vals["df"], f">= (fmax - fmin) / 1e6 = {(vals['fmax'] - vals['fmin']) / 1e6:g} Hz")
        if isinstance(self.settle, bool) or not isinstance(self.settle, (int, np.integer)) or self.settle < 0:
            raise ParameterError("--settle", self.settle, "an integer >= 0")
        if self.model is not None:
            object.__setattr__(self, "model", str(Path(self.model).resolve()))
        dt_max = MAX_OMEGA_DT / max_frequency(self.params)
        if vals["dt"] > dt_max:
            raise ParameterError("--dt", vals["dt"], f"(0, {dt_max:.3g}] s",
                                 f"RK4 accuracy needs omega_max dt <= {MAX_OMEGA_DT}")
        n = self.nstep
        if n < 2:
            raise ParameterError("--dwell", vals["dwell"], f">= 2 dt = {2 * vals['dt']:g} s")
        nper = self.steps_per_period(np.array([vals["fmax"]]))[0]
        if nper < MIN_STEPS_PER_PERIOD:
            raise ParameterError("--dt", vals["dt"], f"<= 1/({MIN_STEPS_PER_PERIOD} fmax) = "
                                 f"{1 / (MIN_STEPS_PER_PERIOD * vals['fmax']):.3g} s",
                                 f"at least {MIN_STEPS_PER_PERIOD} steps per forcing period")
        dts = self.timesteps(self.frequencies)
        if dts.max() > dt_max:
            raise ParameterError("--dt", vals["dt"], f"(0, {dt_max:.3g}] s for every step",
                                 f"the step at fmax is {dts.max():.3g} s")
        k = self.strobe_counts(np.array([vals["fmax"]]))[0]
        if k < MIN_STROBE:
            need = 2 * (MIN_STROBE + 1) / vals["fmax"]
            raise ParameterError("--dwell", vals["dwell"], f">= {need:.3g} s",
                                 f"the second half of a dwell holds {k} stroboscopic points at fmax; "
                                 f"the strobe spread and period need >= {MIN_STROBE}")

    @property
    def frequencies(self) -> np.ndarray:
        """The frequency steps in increasing order (the up sweep; the down sweep is reversed)."""
        return frequency_grid(self.fmin, self.fmax, self.df)

    @property
    def nstep(self) -> int:
        """RK4 steps per dwell (the same for every frequency step and both directions)."""
        return int(round(self.dwell / self.dt))

    @property
    def half(self) -> int:
        """Steps in the recorded (second) half of a dwell."""
        return self.nstep // 2

    def steps_per_period(self, f) -> np.ndarray:
        return np.maximum(1, np.round(1.0 / (np.asarray(f, float) * self.dt))).astype(np.int64)

    def timesteps(self, f) -> np.ndarray:
        """The RK4 step at frequency f: one period / round(1/(f dt)), so strobe instants fall on steps."""
        return 1.0 / (np.asarray(f, float) * self.steps_per_period(f))

    def strobe_counts(self, f) -> np.ndarray:
        """Stroboscopic instants (multiples of a period from the dwell start) in the second half."""
        nper = self.steps_per_period(f)
        first = self.nstep - self.half
        return self.nstep // nper - first // nper

    def asdict(self) -> dict:
        d = {k: getattr(self, k) for k in ("fmin", "fmax", "df", "dwell", "dt", "settle", "kinematics")}
        d["params"] = self.params.asdict()
        d["road"] = {k: v for k, v in self.road.asdict().items() if k != "f"}
        d["model"] = self.model
        return d

    def fingerprint(self) -> dict:
        """What a checkpoint must match to be resumed: the settings, the model file's contents and
        the MuJoCo version (a resumed run is bit-identical only on the same MuJoCo)."""
        d = self.asdict()
        data = Path(self.model or MODEL_PATH).read_bytes()
        d["model_sha256"] = hashlib.sha256(data).hexdigest()
        d["mujoco"] = mujoco.__version__
        return d


# ------------------------------------------------------------------------------------------------
# results


@dataclasses.dataclass
class SweepResult:
    """Per-dwell results of both sweeps; arrays are indexed [direction (0 up, 1 down), step, ...]
    in sweep order (f increases along the up sweep and decreases along the down sweep).

    amp, xmin, xmax (2, n, 7): max|x|, min x, max x over the second half of each dwell.
    spread (2, n, 7): max - min of the second half's stroboscopic points (NaN where the second half
    holds fewer than MIN_STROBE of them); period (2, n, 7): strobe_period of those points (1 period-1,
    p >= 2 period-p, 0 not periodic, -1 not assessed). f, psi0, t_end, dt (2, n): frequency, road
    phase at the dwell start (t = 0), MuJoCo time at its end, RK4 step. done: dwells finished.
    """

    settings: SweepSettings
    f: np.ndarray
    amp: np.ndarray
    xmin: np.ndarray
    xmax: np.ndarray
    spread: np.ndarray
    period: np.ndarray
    psi0: np.ndarray
    t_end: np.ndarray
    dt: np.ndarray
    n_strobe: np.ndarray
    done: int = 0

    ARRAYS = ("f", "amp", "xmin", "xmax", "spread", "period", "psi0", "t_end", "dt", "n_strobe")

    @classmethod
    def empty(cls, settings: SweepSettings) -> "SweepResult":
        up = settings.frequencies
        n = up.size
        f = np.stack([up, up[::-1]])
        nan7 = lambda: np.full((2, n, 7), np.nan)  # noqa: E731
        return cls(settings=settings, f=f, amp=nan7(), xmin=nan7(), xmax=nan7(), spread=nan7(),
                   period=np.full((2, n, 7), -1, np.int64), psi0=np.full((2, n), np.nan),
                   t_end=np.full((2, n), np.nan), dt=settings.timesteps(f),
                   n_strobe=settings.strobe_counts(f), done=0)

    @property
    def n(self) -> int:
        return self.f.shape[1]

    @property
    def complete(self) -> bool:
        return self.done == self.n

    def arrays(self) -> dict:
        return {k: getattr(self, k) for k in self.ARRAYS}

    def assessed(self, d: int) -> np.ndarray:
        """Finished steps of direction d whose strobe spread and period exist."""
        ok = np.zeros(self.n, bool)
        ok[:self.done] = self.n_strobe[d, :self.done] >= MIN_STROBE
        return ok

    def jumps(self, direction: str, coordinate: str, **kwargs):
        d, j = DIRECTIONS.index(direction), COORDINATES.index(coordinate)
        if self.done < 2:
            return []
        return find_jumps(self.f[d, :self.done], self.amp[d, :self.done, j], **kwargs)

    def regions(self, direction: str, coordinate: str, min_steps: int = REGION_MIN_STEPS):
        d, j = DIRECTIONS.index(direction), COORDINATES.index(coordinate)
        ok = self.assessed(d)
        if ok.sum() < 2:
            return []
        return find_regions(self.f[d, ok], self.spread[d, ok, j], self.amp[d, ok, j],
                            period=self.period[d, ok, j], min_steps=min_steps)


def dwell_features(q: np.ndarray, strobe_idx: np.ndarray) -> tuple:
    """amp, min, max (7,) of the second-half states q (M, 7), and spread, period (7,) of the
    strobe points q[strobe_idx] (NaN / -1 if there are fewer than MIN_STROBE)."""
    amp = np.abs(q).max(axis=0)
    xmin, xmax = q.min(axis=0), q.max(axis=0)
    spread = np.full(7, np.nan)
    period = np.full(7, -1, np.int64)
    if strobe_idx.size >= MIN_STROBE:
        pts = q[strobe_idx]
        for j in range(7):
            spread[j] = strobe_spread(pts[:, j])
            period[j] = strobe_period(pts[:, j], rtol=0.0, atol=PERIOD_RTOL * amp[j])
    return amp, xmin, xmax, spread, period


# ------------------------------------------------------------------------------------------------
# the sweep


class StopSweep(Exception):
    """Raised by run_sweep after stop_after dwells (a debugging aid, e.g. to test --resume)."""


def _road_slot(m: mujoco.MjModel) -> int:
    return int(m.numeric_adr[3])


def _describe(settings: SweepSettings, d: int, f: float) -> dict:
    return {"direction": DIRECTIONS[d], "f": float(f), **settings.params.asdict(),
            **{f"road.{k}": v for k, v in settings.road.asdict().items() if k != "f"}}


def run_sweep(settings: SweepSettings, *, threads: int = 2, resume: dict | None = None,
              checkpoint: Callable[[SweepResult, np.ndarray, np.ndarray], None] | None = None,
              checkpoint_every: int = 10, stop_after: int | None = None,
              progress: Callable[[int], None] | None = None) -> tuple[SweepResult, np.ndarray, np.ndarray]:
    """Run (or continue) the up and down sweeps as two simulations of one mujoco.batch.

    resume: a loaded checkpoint (`load_checkpoint`) to continue from. checkpoint(result, state,
    psi) is called after every `checkpoint_every` dwells and before returning or raising (also on
    KeyboardInterrupt) with the state rows (2, nstate) and road phases (2,) at the last finished
    dwell boundary. stop_after: raise StopSweep once that many dwells are done in total.
    progress(k) gets the number of simulation steps just done. Returns (result, state, psi).
    """
    s = settings
    m = base_model(s.model, visual=False)
    road0 = s.road.replace(f=float(s.frequencies[0]))
    for name, value in model_fields(m, s.params, road0, s.kinematics, float(s.timesteps(s.fmin))).items():
        set_field(m, name, value)
    mujoco.mj_setConst(m, mujoco.MjData(m))
    b = mujoco.batch.Batch(m, 2, 1 if threads == 1 else 2)  # two simulations: at most two threads
    numeric = b.expand("numeric_data")
    timestep = b.expand("opt.timestep")
    slot = _road_slot(m)
    b.reset()
    if resume is None:
        res = SweepResult.empty(s)
        b.bind("qpos")[:] = qpos_from_public(np.zeros(7))
        b.bind("qvel")[:] = 0.0
        b.bind("time")[:] = 0.0
        psi = np.full(2, s.road.psi0)
    else:
        res = resume["result"]
        if resume["state"].shape != b.state.shape:
            raise ParameterError("--resume", "checkpoint", f"a state of shape {b.state.shape}",
                                 f"the checkpoint holds {resume['state'].shape}")
        b.state[:] = resume["state"]
        psi = resume["psi"].copy()
    state = b.state.copy()  # state rows at the last finished dwell boundary
    n, N, half = res.n, s.nstep, s.half
    first = N - half
    time_ = b.bind("time")
    last_saved = res.done

    def save():
        nonlocal last_saved
        if checkpoint is not None:
            checkpoint(res, state, psi)
        last_saved = res.done

    def dwell(fk, dtk, k):
        """One dwell of both simulations at frequencies fk from t = 0 with road phases psi; record
        its features in row k (None: a settling dwell), advance psi to the phase reached."""
        for d in range(2):
            numeric[d, slot + _ROAD_SLOT_F] = fk[d]
            numeric[d, slot + _ROAD_SLOT_PSI0] = psi[d]
            timestep[d] = dtk[d]
        b.set_const()
        time_[:] = 0.0
        before = warning_counts(b)
        b.step(nstep=first)
        if progress is not None:
            progress(2 * first)
        rec = b.rollout(half, record=("qpos",))["qpos"]
        if progress is not None:
            progress(2 * half)
        bad = diverged(b, before, t_end=N * dtk, timestep=dtk)
        bad |= ~np.all(np.isfinite(rec), axis=(1, 2))
        if bad.any():
            d = int(np.argmax(bad))
            raise DivergenceError(
                f"the {DIRECTIONS[d]} sweep diverged in its dwell at f = {fk[d]:g} Hz (MuJoCo "
                f"bad-state warning or non-finite state) with {_describe(s, d, fk[d])}",
                values=_describe(s, d, fk[d]))
        t_end = time_.copy()
        for d in range(2):
            if k is not None:
                q = public_from_qpos(rec[d])
                # rec[i] is the state after step first + 1 + i; strobe instants are multiples of nper
                p = int(s.steps_per_period(fk[d]))
                j = np.arange((first // p + 1) * p, N + 1, p)
                (res.amp[d, k], res.xmin[d, k], res.xmax[d, k], res.spread[d, k],
                 res.period[d, k]) = dwell_features(q, j - first - 1)
                res.psi0[d, k] = psi[d]
                res.t_end[d, k] = t_end[d]
            # the phase the road reached, as the callback computes it: omega t + psi0
            psi[d] = math.fmod(2 * math.pi * fk[d] * t_end[d] + psi[d], 2 * math.pi)

    try:
        with callback.installed():
            if resume is None and s.settle:
                # unrecorded dwells at the first frequency of each sweep, from rest: the recorded
                # sweep starts on the settled response, as the paper's down sweep starts from the
                # end of its up sweep
                for _ in range(s.settle):
                    dwell(res.f[:, 0], res.dt[:, 0], None)
                state = b.state.copy()
            while res.done < n:
                k = res.done
                if stop_after is not None and k >= stop_after:
                    raise StopSweep(f"stopped after {k} dwells")
                dwell(res.f[:, k], res.dt[:, k], k)
                res.done = k + 1
                state = b.state.copy()
                if res.done - last_saved >= checkpoint_every and res.done < n:
                    save()
    except BaseException:  # StopSweep, KeyboardInterrupt, DivergenceError: keep the finished dwells
        save()
        raise
    save()
    return res, state, psi


# ------------------------------------------------------------------------------------------------
# checkpoint


def save_checkpoint(path: Path, res: SweepResult, state: np.ndarray, psi: np.ndarray, meta: dict) -> Path:
    """Atomic npz: every finished dwell, the batch's state rows and the road phases at the boundary."""
    return io.save_npz(path, {**meta, "checkpoint_format": _CHECKPOINT_FORMAT,
                              "fingerprint": res.settings.fingerprint(), "done": res.done},
                       state=state, psi=psi, done=np.array(res.done), **res.arrays())


def load_checkpoint(path: Path, settings: SweepSettings) -> dict:
    """The checkpoint at path, checked against settings (ParameterError naming the difference)."""
    path = Path(path)
    if not path.is_file():
        raise ParameterError("--resume", str(path.parent), "a folder with a checkpoint of an earlier sweep",
                             f"no {path.name} there")
    try:
        with np.load(path) as z:
            meta = io.load_meta(z)
            data = {k: z[k] for k in z.files if k != "meta"}
    except Exception as e:  # noqa: BLE001 - a truncated or foreign file
        raise ParameterError("--resume", str(path), "a readable sweep checkpoint", type(e).__name__) from None
    if meta.get("checkpoint_format") != _CHECKPOINT_FORMAT:
        raise ParameterError("--resume", str(path), f"a sweep checkpoint of format {_CHECKPOINT_FORMAT}")
    want, have = settings.fingerprint(), meta["fingerprint"]
    diff = _first_difference(have, want)
    if diff is not None:
        key, old, new = diff
        raise ParameterError("--resume", str(path.parent), "the settings the checkpoint was made with",
                             f"{key} was {old!r} there and is {new!r} now; rerun without --resume "
                             f"(starts over) or use another --out")
    res = SweepResult(settings=settings, done=int(data["done"]), **{k: data[k] for k in SweepResult.ARRAYS})
    return {"result": res, "state": data["state"], "psi": data["psi"], "meta": meta}


def _first_difference(a, b, prefix=""):
    if isinstance(a, dict) and isinstance(b, dict):
        for k in list(a) + [k for k in b if k not in a]:
            d = _first_difference(a.get(k), b.get(k), f"{prefix}{k}.")
            if d is not None:
                return d
        return None
    return None if a == b else (prefix.rstrip("."), a, b)


# ------------------------------------------------------------------------------------------------
# outputs


def _csv(rows: list[list], header: list[str]) -> bytes:
    buf = _io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows(rows)
    return buf.getvalue().encode()


def _save_csv(path: Path, rows, header) -> Path:
    return io.save_bytes(path, _csv(rows, header))


def jump_rows(res: SweepResult) -> list[list]:
    rows = []
    for d in DIRECTIONS:
        for c in COORDINATES:
            for jp in res.jumps(d, c):
                rows.append([d, c, _g(jp.f_before), _g(jp.f_after), _g(jp.amp_before), _g(jp.amp_after)])
    return rows


def region_rows(res: SweepResult) -> list[list]:
    rows = []
    for d in DIRECTIONS:
        for c in COORDINATES:
            for r in res.regions(d, c):
                rows.append([d, c, _g(r.f_lo), _g(r.f_hi), r.kind])
    return rows


def _g(x: float) -> str:
    return f"{x:.10g}"


def _merged_regions(res: SweepResult, d: str, c: str) -> list[tuple[float, float, str]]:
    """Found regions of any kind, merged where they are at most two steps apart."""
    out = []
    for r in sorted(res.regions(d, c), key=lambda r: r.f_lo):
        if out and r.f_lo - out[-1][1] <= 2.5 * res.settings.df:
            lo, hi, kinds = out[-1]
            out[-1] = (lo, max(hi, r.f_hi), kinds | {r.kind})
        else:
            out.append((r.f_lo, r.f_hi, {r.kind}))
    return [(lo, hi, "+".join(sorted(k))) for lo, hi, k in out]


COMPARISON_HEADER = ["direction", "coordinate", "feature", "paper_hz", "paper_note", "found_hz",
                     "found_detail", "delta_hz", "status"]


def comparison_rows(res: SweepResult) -> list[list]:
    """The paper's features (PAPER_FEATURES) next to the ones found, then the found ones the paper
    does not report. status: match (a jump within MATCH_TOL), weak (a jump there only with
    rel_threshold = WEAK_REL_THRESHOLD instead of 0.2), overlap (a found region overlaps the
    paper's, widened by MATCH_TOL), missing, outside (the grid does not cover it), extra (not in the paper)."""
    rows = []
    used_j, used_r = set(), set()
    for d, c, kind, lo, hi, note in PAPER_FEATURES:
        paper = f"{lo:g}" if kind == "jump" else f"{lo:g}-{hi:g}"
        covered = res.settings.fmin - MATCH_TOL <= lo and hi <= res.settings.fmax + MATCH_TOL
        if kind == "jump":
            jumps = res.jumps(d, c)
            near = [(abs(j.f_mid - lo), i, j) for i, j in enumerate(jumps) if abs(j.f_mid - lo) <= MATCH_TOL]
            if near:
                near.sort(key=lambda x: x[0])
                for _, i, _j in near:
                    used_j.add((d, c, i))
                j = near[0][2]
                found = f"{j.f_mid:.4g}"
                detail = "; ".join(f"{x.f_before:g}->{x.f_after:g} ({'up' if x.size > 0 else 'down'} "
                                   f"{_rel(x):+.0%})" for _, _, x in sorted(near, key=lambda x: x[2].f_mid))
                rows.append([d, c, kind, paper, note, found, detail, f"{j.f_mid - lo:+.3f}", "match"])
            else:
                # a smaller jump (5 % < step < 20 % of the amplitude, still 5x its neighbours' steps)?
                weak = [j for j in res.jumps(d, c, rel_threshold=WEAK_REL_THRESHOLD) if abs(j.f_mid - lo) <= MATCH_TOL]
                if weak:
                    j = min(weak, key=lambda j: abs(j.f_mid - lo))
                    rows.append([d, c, kind, paper, note, f"{j.f_mid:.4g}",
                                 f"{j.f_before:g}->{j.f_after:g} ({'up' if j.size > 0 else 'down'} {_rel(j):+.0%})",
                                 f"{j.f_mid - lo:+.3f}", "weak"])
                else:
                    rows.append([d, c, kind, paper, note, "", "", "", "missing" if covered else "outside"])
        else:
            regs = _merged_regions(res, d, c)
            over = [(i, r) for i, r in enumerate(regs) if r[0] <= hi + MATCH_TOL and r[1] >= lo - MATCH_TOL]
            if over:
                for i, _ in over:
                    used_r.add((d, c, i))
                flo, fhi = min(r[0] for _, r in over), max(r[1] for _, r in over)
                detail = "; ".join(f"{r[0]:g}-{r[1]:g} {r[2]}" for _, r in over)
                rows.append([d, c, kind, paper, note, f"{flo:g}-{fhi:g}", detail,
                             f"{flo - lo:+.3f}/{fhi - hi:+.3f}", "overlap"])
            else:
                rows.append([d, c, kind, paper, note, "", "", "", "missing" if covered else "outside"])
    for d in DIRECTIONS:
        for c in FIG3_COORDINATES:
            for i, j in enumerate(res.jumps(d, c)):
                if (d, c, i) not in used_j:
                    rows.append([d, c, "jump", "", "not in the paper", f"{j.f_mid:.4g}",
                                 f"{j.f_before:g}->{j.f_after:g} ({'up' if j.size > 0 else 'down'} {_rel(j):+.0%})",
                                 "", "extra"])
            for i, r in enumerate(_merged_regions(res, d, c)):
                if (d, c, i) not in used_r:
                    rows.append([d, c, "region", "", "not in the paper", f"{r[0]:g}-{r[1]:g}", r[2], "", "extra"])
    return rows


def _rel(j) -> float:
    return j.size / max(abs(j.amp_before), 1e-300)


def format_table(rows: list[list], header: list[str]) -> str:
    cols = list(zip(*([header] + [[str(x) for x in r] for r in rows]))) if rows else [[h] for h in header]
    width = [max(len(x) for x in col) for col in cols]
    lines = ["  ".join(h.ljust(w) for h, w in zip(header, width))]
    lines += ["  ".join(str(x).ljust(w) for x, w in zip(r, width)) for r in rows]
    return "\n".join(lines)


def plot(res: SweepResult, meta: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(4, 2, figsize=(12, 12), sharex=True, layout="constrained")
    colors = {"period-2": "tab:green", "irregular": "tab:red"}
    for col, d in enumerate(DIRECTIONS):
        for row, c in enumerate(FIG3_COORDINATES):
            ax = axes[row, col]
            j = COORDINATES.index(c)
            f, amp = res.f[col, :res.done], res.amp[col, :res.done, j]
            ax.plot(f, amp, "k-", lw=0.7)
            ax.plot(f, amp, "k.", ms=1.5)
            for r in res.regions(d, c):
                ax.axvspan(r.f_lo - res.settings.df / 2, r.f_hi + res.settings.df / 2, alpha=0.2, lw=0,
                           color=colors.get(r.kind, "tab:purple"))
            for jp in res.jumps(d, c):
                ax.axvline(jp.f_mid, color="tab:blue", lw=0.6, ls="--")
            for pd, pc, kind, lo, hi, _ in PAPER_FEATURES:
                if pd == d and pc == c and kind == "jump":
                    ax.plot([lo], [1.0], "v", color="tab:orange", ms=5, transform=ax.get_xaxis_transform(),
                            clip_on=False)
            letter = "abcdefgh"[2 * row + col]
            ax.set_title(f"({letter}) max|{c}|, f {'increasing' if d == 'up' else 'decreasing'}", loc="left",
                         fontsize=10)
            ax.set_ylabel(f"max|{c}| [{UNITS[c]}]")
        axes[3, col].set_xlabel("f [Hz]")
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = [Line2D([], [], color="tab:blue", ls="--", lw=0.8, label="jump found"),
               Line2D([], [], color="tab:orange", marker="v", ls="", label="jump in the paper"),
               Patch(color="tab:red", alpha=0.2, label="not periodic (beats/chaos)"),
               Patch(color="tab:green", alpha=0.2, label="period-2"),
               Patch(color="tab:purple", alpha=0.2, label="period-n, n > 2")]
    fig.legend(handles=handles, loc="outside lower center", ncol=5, fontsize=9)
    s = res.settings
    road = s.road
    fig.suptitle(f"Stepped-sine frequency response (cf. Fig. 3): A = {road.A:g} m, alpha = {road.alpha:g} deg, "
                 f"beta = {road.beta:g} deg\nf = {s.fmin:g}..{s.fmax:g} Hz, df = {s.df:g} Hz, {s.dwell:g} s per step, "
                 f"dt ~ {s.dt:g} s; amplitude = max|x| over the second half of each dwell"
                 + ("" if res.complete else f" (incomplete: {res.done} of {res.n} steps)"), fontsize=10)
    io.save_figure(fig, path, meta)
    plt.close(fig)


def write_outputs(res: SweepResult, out: Path, meta: dict) -> dict:
    """sweep.npz always; sweep.png, jumps.csv, regions.csv, comparison.csv when complete."""
    out = Path(out)
    paths = {"npz": io.save_npz(out / "sweep.npz", meta, directions=np.array(DIRECTIONS),
                                coordinates=np.array(COORDINATES), **res.arrays())}
    if res.complete:
        plot(res, meta, out / "sweep.png")
        paths["png"] = out / "sweep.png"
        paths["jumps"] = _save_csv(out / "jumps.csv", jump_rows(res),
                                   ["direction", "coordinate", "f_before", "f_after", "amp_before", "amp_after"])
        paths["regions"] = _save_csv(out / "regions.csv", region_rows(res),
                                     ["direction", "coordinate", "f_lo", "f_hi", "kind"])
        paths["comparison"] = _save_csv(out / "comparison.csv", comparison_rows(res), COMPARISON_HEADER)
    return paths


# ------------------------------------------------------------------------------------------------
# command line


def build_parser() -> cli.ArgumentParser:
    p = cli.ArgumentParser(prog="python -m fullcar_mj.sweep", description=__doc__.split("\n\n")[0])
    s = p.add_argument_group("sweep (defaults: --preset default)")
    s.add_argument("--preset", default="default", help="default (2.5-6 Hz, df 0.01 Hz, 20 s per step, dt 1 ms) "
                   "or paper (0.01-10 Hz, df 0.001 Hz, 50 s, dt 1 ms, A 0.06 m, alpha 58, beta 9); "
                   "the options below override it")
    for name, unit in (("fmin", "Hz"), ("fmax", "Hz, inclusive"), ("df", "Hz"), ("dwell", "s per step"),
                       ("dt", "s, the RK4 step is adjusted to a whole number per period")):
        s.add_argument(f"--{name}", default=None, help=f"[{unit}]")
    s.add_argument("--settle", default="1", help="unrecorded dwells at each sweep's first frequency, from rest "
                   "(default 1)")
    s.add_argument("--checkpoint-every", default=None, help="dwells between checkpoints (default: blocks of "
                   f"about {CHECKPOINT_STEPS:.0e} simulation steps, a minute or two; Ctrl-C always keeps every "
                   "finished dwell)")
    s.add_argument("--resume", action="store_true", help="continue the interrupted sweep in --out")
    # --stop-after N: a debugging aid (stop after N dwells with a checkpoint; the tests of --resume)
    s.add_argument("--stop-after", default=None, help=argparse.SUPPRESS)
    cli.add_model_arguments(p)
    p.add_argument("--out", default=str(DEFAULT_OUT), help=f"output folder (default {DEFAULT_OUT})")
    return p


def settings_from_args(args) -> SweepSettings:
    if args.preset not in PRESETS:
        raise ParameterError("--preset", args.preset, "one of " + ", ".join(PRESETS))
    if args.f is not None:
        raise ParameterError("--f", args.f, "unset: the sweep sets f (use --fmin/--fmax/--df)")
    if args.steps_per_period is not None:
        raise ParameterError("--steps-per-period", args.steps_per_period,
                             "unset: the sweep's step follows --dt (a whole number of steps per period)")
    preset = PRESETS[args.preset]
    for k in ("A", "alpha", "beta"):
        if getattr(args, k) is None and k in preset:
            setattr(args, k, str(preset[k]))
    params, road = cli.model_from_args(args)
    vals = {}
    for k in ("fmin", "fmax", "df", "dwell", "dt"):
        text = getattr(args, k)
        if text is None:
            vals[k] = preset[k]
        else:
            try:
                vals[k] = float(text)
            except ValueError:
                raise ParameterError(f"--{k}", text, "a number") from None
    settle = cli.parse_int("--settle", args.settle, 0)
    return SweepSettings(**vals, params=params, road=road, kinematics=args.kinematics, model=args.model,
                         settle=settle)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    settings = settings_from_args(args)
    _, threads = cli.numerics_from_args(args)
    every = (max(1, CHECKPOINT_STEPS // (2 * settings.nstep)) if args.checkpoint_every is None
             else cli.parse_int("--checkpoint-every", args.checkpoint_every, 1))
    stop_after = None if args.stop_after is None else cli.parse_int("--stop-after", args.stop_after, 0)
    out = Path(args.out)
    ckpt_path = out / CHECKPOINT
    resume = load_checkpoint(ckpt_path, settings) if args.resume else None
    command = io.command_line("fullcar_mj.sweep", argv)
    wall0 = time.perf_counter()
    wall_before = float(resume["meta"].get("wall_s", 0.0)) if resume else 0.0
    base = dict(job="sweep", preset=args.preset, settings=settings.asdict(), nstep_per_dwell=settings.nstep,
                directions=list(DIRECTIONS), state_order=list(COORDINATES), units=dict(UNITS),
                method=dict(amplitude="max|x| over the second half of each dwell (every RK4 step)",
                            strobe="t = k/f from each dwell's start, second half; spread = max - min; "
                                   f"period = analysis.response.strobe_period, tol {PERIOD_RTOL:g} x amplitude",
                            phase="each dwell restarts MuJoCo time at 0 with psi0 = the road phase reached "
                                  "at the end of the previous dwell (mod 2 pi)",
                            initial_state="rest (q = 0) at fmin for the up sweep and at fmax for the down sweep, "
                                          "held for `settle` unrecorded dwells", checkpoint_every=every,
                            regions=f"analysis.response.find_regions on the strobe period, min_steps {REGION_MIN_STEPS}",
                            jumps="analysis.response.find_jumps, defaults"))

    def meta_of(res, complete):
        return io.metadata(command=command, **base, complete=complete, done=res.done, n_steps=res.n,
                           wall_s=round(wall_before + time.perf_counter() - wall0, 3))

    def checkpoint(res, state, psi):
        save_checkpoint(ckpt_path, res, state, psi, meta_of(res, res.complete))

    n = settings.frequencies.size
    total = (n + settings.settle) * 2 * settings.nstep
    bar = cli.progress(total, "sweep up+down", "step")
    if resume is not None:
        bar.update((resume["result"].done + settings.settle) * 2 * settings.nstep)
    result = None
    try:
        result, _, _ = run_sweep(settings, threads=threads, resume=resume, checkpoint=checkpoint,
                                 checkpoint_every=every, stop_after=stop_after, progress=bar.update)
    except StopSweep:
        bar.close()
        ck = load_checkpoint(ckpt_path, settings)
        write_outputs(ck["result"], out, meta_of(ck["result"], False))
        print(f"stopped after {ck['result'].done} of {n} steps; continue with --resume (checkpoint {ckpt_path})")
        return 0
    except BaseException:
        bar.close()
        try:  # keep what is finished: the partial sweep.npz next to the checkpoint
            ck = load_checkpoint(ckpt_path, settings)
            write_outputs(ck["result"], out, meta_of(ck["result"], False))
        except Exception:  # noqa: BLE001 - the original error matters more
            pass
        raise
    bar.close()
    meta = meta_of(result, True)
    paths = write_outputs(result, out, meta)
    low = [DIRECTIONS[d] for d in range(2) if not result.assessed(d).all()]
    if low:
        fcut = float(settings.frequencies[np.argmax(settings.strobe_counts(settings.frequencies) >= MIN_STROBE)])
        print(f"note: below f = {fcut:g} Hz a dwell's second half holds fewer than {MIN_STROBE} strobe "
              f"points: no spread/period (regions) there")
    rows = comparison_rows(result)
    print("Comparison with the paper (section 3, Fig. 3); delta = found - paper [Hz]:")
    print(format_table(rows, COMPARISON_HEADER))
    wall = wall_before + time.perf_counter() - wall0
    print(f"wrote {', '.join(str(p) for p in paths.values())} ({n} steps each way, {wall:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(cli.run(main))
