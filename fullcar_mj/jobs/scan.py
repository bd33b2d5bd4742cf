"""Scans of many runs, one computation for all of them: the label of a list of (Params, Road) runs
(what `bifurcate --lyapunov` does per value and what every tile of a chaos map does per point),
λ1 of a list of runs (the `lyapunov` scan), and the grid, tiles and zarr store of the 2-D maps.

Every function a tile runs takes plain, picklable data (Params/Road dataclasses, numbers, the
model path) and builds its mujoco.batch where it runs, so jobs.runner can execute it in this
process or on any Dask worker; the numbers are bit-identical either way (a batch's results do not
depend on its composition or its thread count). Nothing here imports dask.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from analysis.classify import LABELS

from ..engine import strobe as engine_strobe
from ..model import DEFAULT_STEPS_PER_PERIOD, PARAM_UNITS, ROAD_RANGES, ParameterError, Params, Road, timestep_for
from . import cli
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
    simulated), orbit_period / orbit_lambda1 (a stable orbit it stopped on; 0 / NaN: none); with
    λ1: lambda1, lambda1_err [1/s], label (str) and period (0: none), else None."""

    q: np.ndarray
    qdot: np.ndarray
    t: np.ndarray
    diverged: np.ndarray
    reason: tuple
    stopped: np.ndarray
    orbit_period: np.ndarray
    orbit_lambda1: np.ndarray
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
    start_q = np.broadcast_to(np.zeros(7) if q0 is None else np.asarray(q0, float), (m, 7))
    start_v = np.broadcast_to(np.zeros(7) if qdot0 is None else np.asarray(qdot0, float), (m, 7))
    for j in range(chains.shape[1]):
        idx = chains[:, j]
        res = strobe([ps[i] for i in idx], [rs[i] for i in idx], periods=s.periods, keep=s.keep, q0=start_q,
                     qdot0=start_v, kinematics=s.kinematics, steps_per_period=s.steps_per_period, threads=s.threads,
                     early_exit=s.early_exit, progress=tick, model_path=s.model_path)
        q[idx], qdot[idx], t[idx], diverged[idx] = res.q, res.qdot, res.t, ~res.ok
        stopped[idx], orbit_period[idx], orbit_lambda1[idx] = res.stopped, res.orbit_period, res.lambda1
        for i, r in zip(idx, res.reason):
            reasons[i] = r
        lost = ~res.ok[:, None]
        start_q, start_v = np.where(lost, 0.0, res.q[:, -1]), np.where(lost, 0.0, res.qdot[:, -1])
    out = Labelled(q=q, qdot=qdot, t=t, diverged=diverged, reason=tuple(reasons), stopped=stopped,
                   orbit_period=orbit_period, orbit_lambda1=orbit_lambda1)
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
# tasks: what jobs.runner executes (in this process or on a Dask worker)


def label_task(task: dict) -> Labelled:
    """label_runs(**task): a block of a 1-D scan."""
    return label_runs(**task)


def lambda1_task(task: dict):
    """jobs.exponents.lambda1_many(**task): a block of the lyapunov scan."""
    return lambda1_many(**task)


def concat_lambda1(parts: list):
    """The lambda1_many results of consecutive blocks as one (ManyLyapunovResult)."""
    first = parts[0]
    arrays = {f.name: np.concatenate([getattr(p, f.name) for p in parts])
              for f in dataclasses.fields(first) if isinstance(getattr(first, f.name), np.ndarray)}
    return dataclasses.replace(first, **arrays, reason=tuple(r for p in parts for r in p.reason))


def with_value(params: Params, road: Road, name: str, value: float) -> tuple[Params, Road]:
    """(params, road) with the road or vehicle parameter `name` set to value."""
    if name in ROAD_RANGES:
        return params, road.replace(**{name: float(value)})
    return params.replace(**{name: float(value)}), road


def map_tile(task: dict) -> dict:
    """One tile of a chaos map: task = dict(settings, params, road, x=(name, values), y=(name,
    values), follow, follow_axis). Labels its points (label_runs; along the follow axis each line is
    one chain, up, down or up then down) and returns per branch and point (nb, ny, nx): label codes,
    period, lambda1, lambda1_err, diverged and amplitude (nb, ny, nx, 3) of the body coordinates."""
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
                lambda1_err=res.lambda1_err[where], diverged=res.diverged[where], amplitude=amp[where])


# ------------------------------------------------------------------------------------------------
# the grid of a map


def map_names() -> tuple[str, ...]:
    return cli.scannable()


class Axis(cli.Domain):
    """An axis of a map: NAME=START:STOP:NUM (stop inclusive, START < STOP, NUM >= 2) or
    NAME=V1,V2,... (increasing), NAME a road or vehicle parameter; parsed to (NAME, values)."""

    allowed = ("NAME=START:STOP:NUM (START < STOP, 2 <= NUM <= 1e6, stop inclusive) or NAME=V1,V2,... "
               "(increasing finite numbers), NAME one of " + ", ".join(map_names()))

    def parse(self, text):
        name, sep, spec = str(text).partition("=")
        name = name.strip()
        if not sep or name not in map_names():
            raise ValueError("unknown parameter")
        if ":" in spec:
            parts = spec.split(":")
            if len(parts) != 3:
                raise ValueError("not START:STOP:NUM")
            start, stop = cli.Real().parse(parts[0]), cli.Real().parse(parts[1])
            num = cli.Int(2, 10**6).parse(parts[2])
            if not start < stop:
                raise ValueError("empty or reversed range")
            return name, np.linspace(start, stop, num)
        values = cli.Numbers().parse(spec)
        if np.any(np.diff(values) <= 0):
            raise ValueError("not increasing")
        return name, values


#: an axis longer than this is checked at every CHECK_STRIDE-th value and its ends (the ranges are intervals)
CHECK_ALL = 2000
CHECK_STRIDE = 1000


def check_grid(x, y, params: Params, road: Road, steps_per_period) -> None:
    """Every value of both axes is a valid parameter value (errors name --x/--y and the value), and
    the RK4 step is valid along the edges of the grid, before anything runs."""
    (xname, xs), (yname, ys) = x, y
    if xname == yname:
        raise ParameterError("--y", yname, f"another parameter than --x ({xname})")
    picked = {}
    for opt, (name, vals) in (("--x", x), ("--y", y)):
        if len(vals) > CHECK_ALL:
            vals = np.concatenate([vals[::CHECK_STRIDE], vals[-1:]])
        picked[opt] = vals
        for v in vals:
            try:
                with_value(params, road, name, v)
            except ParameterError as e:
                raise ParameterError(f"{opt} {name}", float(v), e.allowed, e.detail) from None
    for opt, (name, _), (oname, ovals) in (("--x", x, y), ("--y", y, x)):
        for v in picked[opt]:
            for o in (ovals[0], ovals[-1]):
                try:
                    timestep_for(*with_value(*with_value(params, road, oname, o), name, v), steps_per_period)
                except ParameterError as e:
                    raise ParameterError("--steps-per-period", steps_per_period or DEFAULT_STEPS_PER_PERIOD, e.allowed,
                                         f"{e.detail}; at {name} = {v:g}, {oname} = {o:g}") from None


def axis_units(name: str) -> str:
    return PARAM_UNITS.get(name, "SI")


def fingerprint(settings: dict) -> str:
    """A digest of what determines a map's numbers (a store made with other settings is refused)."""
    return hashlib.sha256(json.dumps(settings, sort_keys=True, default=_plain).encode()).hexdigest()


def _plain(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(type(x).__name__)


def file_digest(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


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


# ------------------------------------------------------------------------------------------------
# the zarr store (through xarray)

#: per point and branch: (dtype, fill, units, description)
VARIABLES = {
    "label": ("i1", None, "", "code of the label (see label_codes): 0 not computed, then " + ", ".join(
        f"{i} {x}" for i, x in enumerate(LABEL_CODES) if i)),
    "period": ("i2", None, "forcing periods", "strobe period k of a periodic point (0: none or not periodic)"),
    "lambda1": ("f8", float("nan"), "1/s", "largest Lyapunov exponent (nats/s)"),
    "lambda1_err": ("f8", float("nan"), "1/s", "standard error of lambda1 (0: from Floquet multipliers)"),
    "amplitude": ("f8", float("nan"), "m, rad, rad", "max|x| of the kept strobe points (z_s, phi, theta)"),
    "diverged": ("bool", None, "", "the run or its lambda1 continuation diverged"),
    "done": ("bool", None, "", "the point's tile is complete (written last, also for an all-NaN tile)"),
}
BYTES_PER_POINT = 1 + 2 + 8 + 8 + 24 + 1 + 1


class MapStore:
    """map.zarr: one chunk per tile, the two parameters as labelled dimensions, a `done` array.

    Written by the job's own process only: the template once (coordinates, empty arrays, the
    attributes), then every tile when it is complete (its data first, `done` last)."""

    def __init__(self, path, x: tuple, y: tuple, branches: tuple, shape: tuple[int, int]):
        self.path, self.x, self.y, self.branches, self.shape = Path(path), x, y, branches, shape
        self.dims = (("branch",) if len(branches) > 1 else ()) + (y[0], x[0])

    def _dims(self, name: str) -> tuple:
        return self.dims + (("coordinate",) if name == "amplitude" else ())

    def create(self, attrs: dict) -> None:
        import xarray as xr
        import zarr
        (xname, xs), (yname, ys) = self.x, self.y
        coords = {yname: (yname, ys, {"units": axis_units(yname), "long_name": yname}),
                  xname: (xname, xs, {"units": axis_units(xname), "long_name": xname}),
                  "coordinate": ("coordinate", np.array(BODY))}
        if len(self.branches) > 1:
            coords["branch"] = ("branch", np.array(self.branches))
        xr.Dataset(coords=coords, attrs=attrs).to_zarr(self.path, mode="w-", zarr_format=2, consolidated=False)
        g = zarr.open_group(self.path, mode="r+", zarr_format=2)
        sizes = {"branch": len(self.branches), yname: len(ys), xname: len(xs), "coordinate": len(BODY)}
        chunk = {"branch": 1, yname: self.shape[0], xname: self.shape[1], "coordinate": len(BODY)}
        for name, (dtype, fill, units, text) in VARIABLES.items():
            dims = self._dims(name)
            extra = {"flag_values": list(range(len(LABEL_CODES))), "flag_meanings": " ".join(
                x.replace(" ", "_") for x in LABEL_CODES)} if name == "label" else {}
            g.create_array(name, shape=tuple(sizes[d] for d in dims), chunks=tuple(chunk[d] for d in dims),
                           dtype=dtype, fill_value=fill,
                           attributes={"_ARRAY_DIMENSIONS": list(dims), "units": units, "description": text, **extra})
        zarr.consolidate_metadata(self.path)

    def attrs(self) -> dict:
        import zarr
        return dict(zarr.open_group(self.path, mode="r").attrs)

    def update_attrs(self, **attrs) -> None:
        import zarr
        zarr.open_group(self.path, mode="r+").attrs.update(attrs)
        zarr.consolidate_metadata(self.path)

    def done(self) -> np.ndarray:
        """(branch..., y, x) bool: points whose tile was written completely."""
        import zarr
        return zarr.open_group(self.path, mode="r")["done"][:]

    def write(self, ys: slice, xs: slice, result: dict) -> None:
        import xarray as xr
        lead = (slice(None),) if len(self.branches) > 1 else (0,)
        data = {k: (self._dims(k), np.asarray(v)[lead]) for k, v in result.items()}
        region = {self.y[0]: ys, self.x[0]: xs}
        if len(self.branches) > 1:
            region["branch"] = slice(None)
        xr.Dataset(data).to_zarr(self.path, region=region, mode="r+", consolidated=False)
        done = np.ones(data["label"][1].shape, bool)
        xr.Dataset({"done": (self.dims, done)}).to_zarr(self.path, region=region, mode="r+", consolidated=False)

    def load(self):
        """The store as an xarray Dataset held in memory."""
        import xarray as xr
        with xr.open_zarr(self.path, chunks=None, consolidated=True) as ds:
            return ds.load()
