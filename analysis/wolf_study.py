"""Sensitivity of Wolf et al.'s (1985) estimate to its settings (engine-agnostic: numpy + scipy).

Wolf's fixed-evolution-time method (:func:`analysis.wolf.wolf`) needs settings that a paper
often does not state: embedding dimension, delay, evolution time, minimum and maximum scale, the
length of the series, its sampling interval, and the unit the scale limits are given in. This
module runs the estimator over a grid of those settings on a set of named signals and says, per
signal, what range the estimates span, where a target value (a paper's) falls in it, and which
settings give one value for all signals (every generic observable of one attractor has the same
largest exponent). See docs/wolf-study.md.

* :class:`WolfSetting` -- one point of the grid (times in the grid's time unit);
* :class:`SettingsGrid` -- the axes and their values: a union of full-factorial blocks, the
  sampling rules (every k-th base sample), and the "reasonable" subset;
* :func:`run_study` -> :class:`WolfStudy` -- every estimate (nats per unit of dt, ``*_bits``
  views), with rejected settings (degenerate for a series: delay or evolution time below one
  sample, embedding window not shorter than the series, too short for 10 evolutions, minimum
  scale not below the maximum) and failed runs listed with their reason, never counted; and one
  surrogate test of determinism per signal (:func:`analysis.surrogates.determinism`, on the grid's
  default setting), not one per setting: the test asks whether the *series* is distinguishable
  from linear noise, which does not depend on Wolf's scale or angle limits, and every setting x 19
  surrogates would multiply the study's cost;
* :func:`summarize` -- per signal: the range over the reasonable settings and over all settings,
  whether a target lies inside, the closest setting; :func:`consistent` -- the settings with the
  smallest spread across the signals; :func:`closest_joint` -- the single settings whose values of
  all signals together come closest to a set of targets; :func:`lorenz_signals` -- the Lorenz
  test system.

Values invalid in themselves (a zero or negative evolution time, a dimension below 1, an unknown
sampling, ...) raise :class:`~analysis.validate.ParameterError` when the grid is made.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from dataclasses import dataclass
from typing import Callable, Mapping, Optional, Sequence

import numpy as np
from scipy.integrate import solve_ivp

from .exponents import BITS_PER_NAT
from .surrogates import MIN_SURROGATES, determinism
from .validate import ParameterError, integer, number
from .wolf import wolf

__all__ = ["AXES", "NUMERIC_AXES", "WolfSetting", "SettingsGrid", "WolfStudy", "run_study", "summarize",
           "consistent", "closest_joint", "describe", "lorenz_signals", "LORENZ_LAMBDA1", "STATUS"]

#: the grid's axes, in the order they are stored
AXES = ("sampling", "length", "dim", "tau", "evolve", "min_scale", "max_scale", "units", "max_angle")
NUMERIC_AXES = ("length", "dim", "tau", "evolve", "min_scale", "max_scale", "max_angle")
#: the state of one estimate
STATUS = ("ok", "rejected", "failed")
#: Lorenz (sigma 10, rho 28, beta 8/3): the largest exponent in nats per time unit
LORENZ_LAMBDA1 = 0.906


@dataclass(frozen=True)
class WolfSetting:
    """One setting of Wolf's method.

    sampling : name of a sampling rule of the grid (every k-th base sample)
    length : series length from its start, in the grid's time unit (inf: the whole series)
    dim : embedding dimension; tau, evolve : delay and evolution time in the grid's time unit
    min_scale, max_scale : scale limits as fractions of the scale reference (`units`)
    units : the scale reference: "ptp" (the signal's own peak-to-peak extent), "std" (its standard
        deviation: the z-scored signal), "absolute:<signal>" (the peak-to-peak extent of the named
        signal, the same numbers in the signals' own units for every signal, as one set of Wolf's
        scalmn/scalmx would be applied to every file)
    max_angle : orientation limit of a replacement [rad]
    """

    sampling: str
    length: float
    dim: int
    tau: float
    evolve: float
    min_scale: float
    max_scale: float
    units: str
    max_angle: float

    def asdict(self) -> dict:
        """The fields, with length None for the whole series (JSON has no infinity)."""
        return {k: _plain(v) for k, v in dataclasses.asdict(self).items()}


def _plain(v):
    """inf -> None (the whole series), numpy scalars -> Python: values JSON can hold."""
    if isinstance(v, (tuple, list)):
        return [_plain(x) for x in v]
    if isinstance(v, np.generic):
        v = v.item()
    return None if isinstance(v, float) and v == math.inf else v


def _check_value(axis: str, v, samplings) -> object:
    name = f"grid axis {axis}"
    if axis == "sampling":
        if v not in samplings:
            raise ParameterError(name, v, "one of the grid's samplings: " + ", ".join(samplings))
        return v
    if axis == "units":
        if not isinstance(v, str) or not (v in ("ptp", "std") or (v.startswith("absolute:") and len(v) > 9)):
            raise ParameterError(name, v, "ptp, std or absolute:<signal name>")
        return v
    if axis == "dim":
        return integer(name, v, 1)
    if axis == "length":
        if isinstance(v, (int, float)) and not isinstance(v, bool) and v == math.inf:
            return math.inf
        return number(name, v, 0.0, lo_open=True)
    if axis in ("tau", "evolve"):
        # an evolution time or delay of zero is no setting: nothing evolves, nothing is embedded
        return number(name, v, 0.0, lo_open=True)
    if axis == "min_scale":
        return number(name, v, 0.0)
    if axis == "max_scale":
        return number(name, v, 0.0, lo_open=True)
    if axis == "max_angle":
        return number(name, v, 0.0, math.pi / 2, lo_open=True, unit="rad")
    raise ParameterError("grid axis", axis, "one of " + ", ".join(AXES))


@dataclass(frozen=True)
class SettingsGrid:
    """The settings of a study: the union over `blocks` of the full-factorial product of each
    block's axes (axes a block does not name take their value from `defaults`), duplicates
    removed, in order.

    samplings : name -> k: the derived series takes every k-th sample of the base series
    time_unit : seconds (or the signal's time unit) per unit of tau, evolve and length
    time_unit_name : its name for descriptions ("T" for a forcing period, "s")
    reasonable : axis -> (lo, hi) inclusive bounds (numeric axes) or a tuple of allowed values (the
        others; for units a value "absolute" stands for every "absolute:<signal>"): the settings
        a careful user would choose for these signals; the others are in the grid to find where a
        value comes from, not to estimate lambda1
    reasonable_if : ((condition, bounds), ...): for settings whose axes equal every value of
        `condition` (axis -> value), `bounds` replace those of `reasonable` (e.g. the delay of a
        strobed series is one sample)
    """

    blocks: tuple
    defaults: Mapping
    samplings: Mapping
    time_unit: float = 1.0
    time_unit_name: str = "s"
    reasonable: Mapping = dataclasses.field(default_factory=dict)
    reasonable_if: tuple = ()

    def __post_init__(self):
        samplings = {str(k): integer(f"sampling {k}", v, 1) for k, v in dict(self.samplings).items()}
        if not samplings:
            raise ParameterError("samplings", samplings, "at least one sampling rule")
        object.__setattr__(self, "samplings", samplings)
        object.__setattr__(self, "time_unit", number("time_unit", self.time_unit, 0.0, lo_open=True))
        missing = [a for a in AXES if a not in self.defaults]
        if missing:
            raise ParameterError("defaults", sorted(self.defaults), "a value for every axis", f"missing {missing}")
        defaults = {a: _check_value(a, self.defaults[a], samplings) for a in AXES}
        extra = [a for a in self.defaults if a not in AXES]
        if extra:
            raise ParameterError("defaults", extra, "axes among " + ", ".join(AXES))
        object.__setattr__(self, "defaults", defaults)
        blocks = []
        for b in self.blocks:
            bad = [a for a in b if a not in AXES]
            if bad:
                raise ParameterError("grid block axis", bad[0], "one of " + ", ".join(AXES))
            vals = {a: tuple(_check_value(a, v, samplings) for v in b[a]) for a in b}
            empty = [a for a, v in vals.items() if not v]
            if empty:
                raise ParameterError(f"grid axis {empty[0]}", (), "a non-empty list of values")
            blocks.append(vals)
        if not blocks:
            raise ParameterError("blocks", (), "at least one block of settings")
        object.__setattr__(self, "blocks", tuple(blocks))
        for bounds in [self.reasonable] + [b for _, b in self.reasonable_if]:
            for a, r in dict(bounds).items():
                if a not in AXES:
                    raise ParameterError("reasonable", a, "axes among " + ", ".join(AXES))
                if a in NUMERIC_AXES and (len(r) != 2 or not r[0] <= r[1]):
                    raise ParameterError(f"reasonable {a}", r, "(lo, hi) with lo <= hi")
        for cond, _ in self.reasonable_if:
            bad = [a for a in cond if a not in AXES]
            if bad:
                raise ParameterError("reasonable_if condition", bad[0], "axes among " + ", ".join(AXES))

    def settings(self) -> list[WolfSetting]:
        seen, out = set(), []
        for b in self.blocks:
            names = list(b)
            for combo in itertools.product(*(b[a] for a in names)):
                s = WolfSetting(**{**self.defaults, **dict(zip(names, combo))})
                if s not in seen:
                    seen.add(s)
                    out.append(s)
        return out

    def is_reasonable(self, s: WolfSetting) -> bool:
        bounds = dict(self.reasonable)
        for cond, b in self.reasonable_if:
            if all(getattr(s, a) == v for a, v in cond.items()):
                bounds.update(b)
        for a, r in bounds.items():
            v = getattr(s, a)
            if a in NUMERIC_AXES:
                if not r[0] <= v <= r[1]:
                    return False
            elif a == "units" and v.startswith("absolute:"):
                if "absolute" not in r and v not in r:
                    return False
            elif v not in r:
                return False
        return True

    def axes(self) -> dict:
        """Every value each axis takes in the grid."""
        out = {a: [] for a in AXES}
        for s in self.settings():
            for a in AXES:
                if getattr(s, a) not in out[a]:
                    out[a].append(getattr(s, a))
        return out

    def asdict(self) -> dict:
        """The grid in JSON-able form (inf, the whole series or no upper bound: None)."""
        return dict(blocks=[{a: _plain(v) for a, v in b.items()} for b in self.blocks],
                    defaults={a: _plain(v) for a, v in self.defaults.items()}, samplings=dict(self.samplings),
                    time_unit=self.time_unit, time_unit_name=self.time_unit_name,
                    reasonable={a: _plain(v) for a, v in self.reasonable.items()},
                    reasonable_if=[[dict(c), {a: _plain(v) for a, v in b.items()}] for c, b in self.reasonable_if])


def _fmt_time(x: float, unit: str) -> str:
    if x == math.inf:
        return "all"
    frac = {0.0625: "1/16", 0.125: "1/8", 0.25: "1/4", 0.5: "1/2"}.get(x)
    return f"{frac or format(x, 'g')} {unit}".strip()


def describe(s: WolfSetting, grid: SettingsGrid) -> str:
    """One line: 'dim 6, tau 1/4 T, evolve 1 T, scales 0.001-0.1 ptp, angle 0.3, length 960 T (300 s),
    sampling x8' (length "all": the whole series)."""
    u = grid.time_unit_name
    length = _fmt_time(s.length, u)
    if s.length != math.inf and u not in ("", "s"):
        length += f" ({s.length * grid.time_unit:g} s)"
    return (f"dim {s.dim}, tau {_fmt_time(s.tau, u)}, evolve {_fmt_time(s.evolve, u)}, scales "
            f"{s.min_scale:g}-{s.max_scale:g} {s.units}, angle {s.max_angle:g}, length {length}, sampling {s.sampling}")


@dataclass(frozen=True)
class WolfStudy:
    """Every estimate of a study.

    settings (n,), signals (m,); lambda1, stderr (n, m): nats per unit of dt (1/s for signals in
    seconds), NaN unless status is "ok"; status (n, m): "ok", "rejected" (a degenerate setting for
    this series, never run) or "failed" (the estimator ran and gave no number); reason (n, m): why,
    empty when ok; samples, tau_samples, evolve_samples (n, m): what the setting meant for that
    series (0 where it was not run); reasonable (n,): the grid's reasonable subset;
    n_evolutions (n, m); seconds (n, m): what each estimate cost; wall_s: seconds the study took;
    determinism: signal -> the surrogate test of its series at the grid's default setting (a dict:
    deterministic True/False/None, p, statistic, description), one per signal, not per setting.
    """

    grid: SettingsGrid
    settings: tuple
    signals: tuple
    dt: tuple
    lambda1: np.ndarray
    stderr: np.ndarray
    status: np.ndarray
    reason: np.ndarray
    samples: np.ndarray
    tau_samples: np.ndarray
    evolve_samples: np.ndarray
    n_evolutions: np.ndarray
    reasonable: np.ndarray
    wall_s: float
    units: str = "lambda1, stderr: nats per unit of dt (1/s for signals in seconds); *_bits: bits"
    seconds: np.ndarray = None
    determinism: Mapping = dataclasses.field(default_factory=dict)

    @property
    def ok(self) -> np.ndarray:
        return self.status == "ok"

    @property
    def lambda1_bits(self) -> np.ndarray:
        return self.lambda1 * BITS_PER_NAT

    @property
    def stderr_bits(self) -> np.ndarray:
        return self.stderr * BITS_PER_NAT

    def rejected(self) -> list[tuple[int, str, str]]:
        """(setting index, signal, reason) of every rejected estimate."""
        return [(int(i), self.signals[j], str(self.reason[i, j])) for i, j in zip(*np.nonzero(self.status == "rejected"))]

    def failed(self) -> list[tuple[int, str, str]]:
        return [(int(i), self.signals[j], str(self.reason[i, j])) for i, j in zip(*np.nonzero(self.status == "failed"))]

    def columns(self) -> dict:
        """The grid as one array per axis (n,), for saving."""
        return {a: np.array([getattr(s, a) for s in self.settings]) for a in AXES}


def _series(base: np.ndarray, dt: float, k: int, length: float, time_unit: float):
    """Every k-th sample of base over its first `length` time units (inclusive of the end)."""
    n = base.size if length == math.inf else int(math.floor(length * time_unit / dt + 1e-9)) + 1
    return base[:n:k], n > base.size


class _Estimator:
    """Wolf's estimate of one (setting, signal) of a study: the derived series are made once and
    cached; picklable, so that worker processes each hold one."""

    def __init__(self, base: dict, dts: dict, grid: SettingsGrid, settings: tuple):
        self.base, self.dts, self.grid, self.settings = base, dts, grid, settings
        self.cache: dict = {}

    def derived(self, name, sampling, length):
        key = (name, sampling, length)
        if key not in self.cache:
            k = self.grid.samplings[sampling]
            x, short = _series(self.base[name], self.dts[name], k, length, self.grid.time_unit)
            self.cache[key] = (x, self.dts[name] * k, short, float(np.ptp(x)), float(np.std(x)))
        return self.cache[key]

    def samples(self, s: WolfSetting, d: float) -> tuple[int, int]:
        """(tau_samples, evolve_samples) of setting s on a series sampled every d: the nearest whole
        numbers of samples (below one sample the setting is rejected, see _degenerate)."""
        return int(round(s.tau * self.grid.time_unit / d)), int(round(s.evolve * self.grid.time_unit / d))

    def __call__(self, i: int, name: str) -> tuple:
        """(lambda1, stderr, status, reason, samples, tau, evolve, n_evolutions, seconds)."""
        t0 = time.perf_counter()
        s = self.settings[i]
        x, d, short, ptp, std = self.derived(name, s.sampling, s.length)
        ref = ptp if s.units == "ptp" else std if s.units == "std" else self.derived(s.units[9:], s.sampling, s.length)[3]
        tau, ev = self.samples(s, d)
        nan = float("nan")
        why = _degenerate(s, self.grid, x.size, d, tau, ev, short, ref, self.base[name].size * self.dts[name])
        if why:
            return nan, nan, "rejected", why, x.size, tau, ev, 0, 0.0
        try:
            # surrogates=0: the determinism test runs once per signal (determinism()), not per setting
            w = wolf(x, d, dim=s.dim, tau_samples=tau, evolve_samples=ev, min_scale=s.min_scale * ref,
                     max_scale=s.max_scale * ref, max_angle=s.max_angle, surrogates=0)
        except ParameterError as e:  # a degenerate case _degenerate does not foresee: not a number
            return nan, nan, "rejected", f"wolf refused it: {e}", x.size, tau, ev, 0, time.perf_counter() - t0
        if not w.ok:
            return nan, nan, "failed", w.reason, x.size, tau, ev, 0, time.perf_counter() - t0
        return w.lambda1, w.stderr, "ok", "", x.size, tau, ev, w.n_evolutions, time.perf_counter() - t0

    def determinism(self, name: str, surrogates: int, seed: int) -> dict:
        """The surrogate test of signal `name` on the series and embedding of the grid's default setting."""
        s = WolfSetting(**self.grid.defaults)
        x, d, short, ptp, _std = self.derived(name, s.sampling, s.length)
        tau, ev = self.samples(s, d)
        setting = describe(s, self.grid)
        why = _degenerate(s, self.grid, x.size, d, tau, ev, short, ptp, self.base[name].size * self.dts[name])
        if why:
            return dict(deterministic=None, p=None, statistic=None, setting=setting,
                        description=f"determinism not tested: the default setting is degenerate here ({why})")
        t = determinism(x, dim=s.dim, tau_samples=tau, horizon_samples=ev, theiler_samples=max(s.dim * tau, ev),
                        surrogates=surrogates, seed=seed)
        return dict(deterministic=t.deterministic, p=t.p if t.tested else None,
                    statistic=t.statistic if t.tested else None,
                    surrogate_statistics=[float(v) for v in t.surrogate_statistics], setting=setting,
                    description=t.describe())


_WORKER: Optional[_Estimator] = None


def _worker_init(est: _Estimator) -> None:
    global _WORKER
    _WORKER = est


def _worker_run(tasks: list) -> list:
    return [(i, name, _WORKER(i, name)) for i, name in tasks]


def run_study(signals: Mapping[str, np.ndarray], dt, grid: SettingsGrid, *,
              progress: Optional[Callable[[int], None]] = None, workers: int = 1,
              surrogates: int = MIN_SURROGATES, seed: int = 0) -> WolfStudy:
    """Wolf's estimate of every signal at every setting of `grid`.

    signals: name -> 1-D base series, all sampled every `dt` (a scalar, or name -> dt), in the time
    unit of grid.time_unit; the derived series (sampling rule, length) and the scale limits
    (`units`) are made here. Each setting is checked against each derived series before it runs;
    degenerate ones are "rejected" with their reason. progress(k) after every k estimates.
    workers > 1: the estimates are shared among that many processes
    (concurrent.futures.ProcessPoolExecutor, the signals sent once to each); the numbers are the
    same as with one process (each estimate is deterministic). surrogates, seed: the surrogate
    test of determinism run once per signal at the grid's default setting (surrogates=0: none).
    """
    t0 = time.perf_counter()
    workers = integer("workers", workers, 1, 64)
    names = tuple(signals)
    if not names:
        raise ParameterError("signals", {}, "at least one named signal")
    base = {}
    for name in names:
        x = np.asarray(signals[name], dtype=float)
        if x.ndim != 1 or x.size < 2 or not np.all(np.isfinite(x)):
            raise ParameterError(f"signal {name}", x.shape, "a finite 1-D series of at least 2 samples")
        base[name] = x
    dts = {n: number(f"dt of {n}", dt[n] if isinstance(dt, Mapping) else dt, 0.0, lo_open=True) for n in names}
    settings = tuple(grid.settings())
    for s in settings:
        if s.units.startswith("absolute:") and s.units[9:] not in names:
            raise ParameterError("grid axis units", s.units, "absolute:<one of the signals: " + ", ".join(names) + ">")
    n, m = len(settings), len(names)
    col = {name: j for j, name in enumerate(names)}
    lam, err, secs = np.full((n, m), np.nan), np.full((n, m), np.nan), np.zeros((n, m))
    status = np.full((n, m), "ok", dtype=object)
    reason = np.full((n, m), "", dtype=object)
    samples, taus, evs, nev = (np.zeros((n, m), np.int64) for _ in range(4))

    def store(i, name, r):
        j = col[name]
        lam[i, j], err[i, j], status[i, j], reason[i, j], samples[i, j], taus[i, j], evs[i, j], nev[i, j], \
            secs[i, j] = r

    est = _Estimator(base, dts, grid, settings)
    tests = {name: est.determinism(name, surrogates, seed) for name in names}
    tasks = [(i, name) for name in names for i in range(n)]  # one signal after another: its series stay cached
    if workers == 1:
        for i, name in tasks:
            store(i, name, est(i, name))
            if progress is not None:
                progress(1)
    else:
        from concurrent.futures import ProcessPoolExecutor
        chunks = [tasks[k::8 * workers] for k in range(8 * workers)]
        with ProcessPoolExecutor(workers, initializer=_worker_init, initargs=(est,)) as pool:
            for done in pool.map(_worker_run, chunks):
                for i, name, r in done:
                    store(i, name, r)
                if progress is not None:
                    progress(len(done))
    reasonable = np.array([grid.is_reasonable(s) for s in settings], dtype=bool)
    return WolfStudy(grid, settings, names, tuple(dts[n] for n in names), lam, err, status.astype(str),
                     reason.astype(str), samples, taus, evs, nev, reasonable, time.perf_counter() - t0,
                     seconds=secs, determinism=tests)


def _degenerate(s: WolfSetting, grid: SettingsGrid, N: int, d: float, tau: int, ev: int, short: bool, ref: float,
                available: float) -> str:
    """Why a setting cannot be run on a series of N samples every d (empty: it can)."""
    u = grid.time_unit_name
    if short:
        return (f"series length {s.length:g} {u} exceeds the signal ({available / grid.time_unit:.4g} {u} "
                "available)")
    if tau < 1:
        return f"delay tau = {s.tau:g} {u} is shorter than one sample ({d / grid.time_unit:.4g} {u}) at sampling {s.sampling}"
    if ev < 1:
        return (f"evolution time {s.evolve:g} {u} is zero samples at sampling {s.sampling} (one sample = "
                f"{d / grid.time_unit:.4g} {u})")
    window = (s.dim - 1) * tau
    if window >= N:
        return (f"embedding window (dim-1)*tau = {window} samples is not shorter than the series "
                f"({N} samples)")
    theiler = max(s.dim * tau, ev)
    need = window + 10 * ev + 2 * theiler + 2
    if N < need:
        return f"series of {N} samples too short for 10 evolutions (needs {need})"
    if not ref > 0:
        return "the scale reference is 0 (a constant signal)"
    if not s.max_scale > s.min_scale:
        return f"min_scale {s.min_scale:g} is not below max_scale {s.max_scale:g}"
    return ""


def _stats(v: np.ndarray) -> dict:
    if v.size == 0:
        return dict(n=0, min=None, max=None, median=None, p05=None, p95=None)
    return dict(n=int(v.size), min=float(v.min()), max=float(v.max()), median=float(np.median(v)),
                p05=float(np.percentile(v, 5)), p95=float(np.percentile(v, 95)))


def _entry(study: WolfStudy, i: int, j: int, scale: float, target) -> dict:
    s = study.settings[i]
    v = float(study.lambda1[i, j] * scale)
    err = float(study.stderr[i, j] * scale)
    e = {"index": int(i), "value": v, "stderr": err if math.isfinite(err) else None,
         "reasonable": bool(study.reasonable[i]), "setting": s.asdict(), "description": describe(s, study.grid),
         "samples": int(study.samples[i, j]), "tau_samples": int(study.tau_samples[i, j]),
         "evolve_samples": int(study.evolve_samples[i, j])}
    if target is not None:
        e["difference"] = v - float(target)
    return e


def summarize(study: WolfStudy, targets: Optional[Mapping[str, float]] = None, *, unit: str = "bits") -> dict:
    """Per signal: counts (ok, rejected, failed), the statistics of the estimates over the
    reasonable settings and over all settings (n, min, max, median, 5 and 95 % percentiles), the
    surrogate test of its series (determinism), and,
    with a target value (in `unit`, "bits" or "nats" per time unit): whether it lies inside the
    reasonable range [min, max] and inside the range of all settings, and the settings closest to
    it (among the reasonable ones and among all)."""
    if unit not in ("bits", "nats"):
        raise ParameterError("unit", unit, "bits or nats")
    scale = BITS_PER_NAT if unit == "bits" else 1.0
    targets = dict(targets or {})
    out = {}
    for j, name in enumerate(study.signals):
        ok = study.ok[:, j]
        vals = study.lambda1[:, j] * scale
        r = ok & study.reasonable
        d = dict(n_settings=len(study.settings), n_ok=int(ok.sum()),
                 n_rejected=int((study.status[:, j] == "rejected").sum()),
                 n_failed=int((study.status[:, j] == "failed").sum()),
                 reasonable=_stats(vals[r]), all=_stats(vals[ok]))
        if name in study.determinism:
            d["determinism"] = study.determinism[name]
        t = targets.get(name)
        if t is not None:
            t = float(t)
            d["target"] = t
            for key, mask in (("reasonable", r), ("all", ok)):
                st = d[key]
                d[f"target_inside_{key}"] = bool(st["n"] and st["min"] <= t <= st["max"])
                if mask.any():
                    idx = np.flatnonzero(mask)
                    i = int(idx[np.argmin(np.abs(vals[idx] - t))])
                    d["closest" if key == "all" else "closest_reasonable"] = _entry(study, i, j, scale, t)
                else:
                    d["closest" if key == "all" else "closest_reasonable"] = None
        out[name] = d
    return out


def consistent(study: WolfStudy, *, among: str = "reasonable", k: int = 5, unit: str = "bits",
               signals: Optional[Sequence[str]] = None) -> list[dict]:
    """The k settings whose estimates agree best across `signals` (default all): smallest
    coefficient of variation std/mean over the signals (ddof 0), among settings where every one of
    them gave a number and the mean is positive; `among` "reasonable" or "all"."""
    if among not in ("reasonable", "all"):
        raise ParameterError("among", among, "reasonable or all")
    k = integer("k", k, 1)
    scale = BITS_PER_NAT if unit == "bits" else 1.0
    cols = [study.signals.index(s) if s in study.signals else -1 for s in (signals or study.signals)]
    if -1 in cols:
        raise ParameterError("signals", signals, "names among " + ", ".join(study.signals))
    v = study.lambda1[:, cols] * scale
    keep = np.all(study.ok[:, cols], axis=1)
    if among == "reasonable":
        keep &= study.reasonable
    mean = v.mean(axis=1)
    keep &= mean > 0
    idx = np.flatnonzero(keep)
    cv = v[idx].std(axis=1) / mean[idx]
    order = idx[np.argsort(cv, kind="stable")][:k]
    names = [study.signals[c] for c in cols]
    return [{"index": int(i), "mean": float(mean[i]), "std": float(v[i].std()), "cv": float(v[i].std() / mean[i]),
             "spread": float(v[i].max() - v[i].min()), "values": dict(zip(names, map(float, v[i]))),
             "reasonable": bool(study.reasonable[i]), "setting": study.settings[i].asdict(),
             "description": describe(study.settings[i], study.grid)} for i in order]


def closest_joint(study: WolfStudy, targets: Mapping[str, float], *, among: str = "all", k: int = 5,
                  unit: str = "bits") -> list[dict]:
    """The k single settings whose estimates of all the targets' signals together come closest to
    the targets (one setting for every signal, as a paper that ran one configuration on each
    series): smallest root-mean-square difference, among settings where every one of them gave a
    number; with the Pearson correlation of the estimates and the targets across the signals."""
    if among not in ("reasonable", "all"):
        raise ParameterError("among", among, "reasonable or all")
    k = integer("k", k, 1)
    scale = BITS_PER_NAT if unit == "bits" else 1.0
    names = [n for n in targets if n in study.signals]
    if not names:
        raise ParameterError("targets", sorted(targets), "values for signals among " + ", ".join(study.signals))
    cols = [study.signals.index(n) for n in names]
    t = np.array([float(targets[n]) for n in names])
    v = study.lambda1[:, cols] * scale
    keep = np.all(study.ok[:, cols], axis=1) & (study.reasonable if among == "reasonable" else True)
    idx = np.flatnonzero(keep)
    rms = np.sqrt(np.mean((v[idx] - t) ** 2, axis=1))
    out = []
    for i in idx[np.argsort(rms, kind="stable")][:k]:
        corr = float(np.corrcoef(v[i], t)[0, 1]) if len(names) > 2 and np.std(v[i]) > 0 and np.std(t) > 0 else None
        out.append({"index": int(i), "rms": float(np.sqrt(np.mean((v[i] - t) ** 2))), "correlation": corr,
                    "values": dict(zip(names, map(float, v[i]))), "reasonable": bool(study.reasonable[i]),
                    "setting": study.settings[i].asdict(), "description": describe(study.settings[i], study.grid)})
    return out


def lorenz_signals(n: int, dt: float = 0.01, *, transient: float = 20.0, x0=(1.0, 1.0, 20.0),
                   sigma: float = 10.0, rho: float = 28.0, beta: float = 8.0 / 3.0) -> dict:
    """x, y, z of the Lorenz system, n samples every dt after `transient` time units (DOP853,
    rtol = atol = 1e-10). Its largest exponent is LORENZ_LAMBDA1 = 0.906 per time unit."""
    n = integer("n", n, 2)
    dt = number("dt", dt, 0.0, lo_open=True)
    transient = number("transient", transient, 0.0)

    def f(_t, u):
        x, y, z = u
        return (sigma * (y - x), x * (rho - z) - y, x * y - beta * z)

    t = transient + dt * np.arange(n)
    sol = solve_ivp(f, (0.0, t[-1]), list(x0), method="DOP853", rtol=1e-10, atol=1e-10, t_eval=t)
    if not sol.success:
        raise ParameterError("lorenz integration", sol.message, "a successful integration")
    return {"x": sol.y[0], "y": sol.y[1], "z": sol.y[2]}
