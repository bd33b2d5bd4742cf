"""Refined chaos maps (chaosmap --refine N): the coarse grid, then only the cells whose points
disagree halved, up to N times (analysis.refine), each round's points run on the scan runner and
written to map.zarr as they finish; the agreed cells filled at the end (docs/chaosmap.md).

The store is the finest grid, (n - 1) * 2**N + 1 points per axis, with the uniform map's variables
plus `computed` (simulated, not filled) and `level`; with --follow also `end_state` (the state each
computed run ended in, which the next round's runs start from). Chunks of CHUNK x CHUNK points,
written whole (zarr writes a chunk atomically): the data first, `computed` and `done` last, so a
killed job loses no finished point and --resume replays the rounds from the stored values.
"""

from __future__ import annotations

import dataclasses
import shutil
import time

import numpy as np

from analysis import refine as rf

from ..model import COORDINATES, ParameterError
from ..studies import scan
from . import cli, maps

#: points per side of a refined store's chunks
CHUNK = 16
EXTRA = {
    "computed": ("bool", None, "", "the point was simulated (False: filled from the agreed cell that holds it)"),
    "level": ("i1", None, "", "refinement level: of the grid a computed point belongs to (0: the given grid), "
              "of the agreed cell a filled point was filled from (-1: not yet known)"),
}
END_STATE = {"end_state": ("f8", float("nan"), "m, rad, m/s, rad/s", "state (q, qdot) at the end of the run "
                           "(computed points of a followed map)")}
STATE_NAMES = tuple(COORDINATES) + tuple(f"d{c}" for c in COORDINATES)
#: the variables a refined run fills per point and branch (the store's, but done and computed)
FLOATS = ("lambda1", "lambda1_err", "amplitude", "lift_fraction", "min_tyre_load")
CATEGORIES = ("label", "period", "diverged")


class Criteria(cli.Domain):
    allowed = "a comma-separated non-empty subset of " + ", ".join(rf.CRITERIA)

    def parse(self, text):
        items = tuple(x.strip() for x in str(text).split(",") if x.strip())
        if not items or any(x not in rf.CRITERIA for x in items):
            raise ValueError("not a subset")
        return tuple(dict.fromkeys(items))


def add_arguments(p) -> None:
    g = p.add_argument_group("adaptive refinement (docs/chaosmap.md, refined maps)")
    cli.option(g, "--refine", cli.Int(0, rf.MAX_LEVELS), default=0,
               help="halve every cell whose points disagree up to N times, fill the agreed cells (default 0: "
                    "the uniform grid); the store is the finest grid, (n-1)*2^N+1 points per axis")
    cli.option(g, "--refine-on", Criteria(), default=",".join(rf.CRITERIA),
               help="what the points of a cell are compared by: label, period, sign (of lambda1 beyond "
                    "--refine-sigmas standard errors) (default all three)")
    cli.option(g, "--refine-sigmas", cli.Real(0.0, 100.0), default=2.0,
               help="lambda1's sign counts beyond max(K x stderr, 1e-3 1/s) (default 2, as the label)")
    cli.option(g, "--refine-halo", cli.Int(0, 16), default=0,
               help="also split a cell when a point within H cells of its size disagrees (default 0: its own "
                    "corners and edges)")
    cli.option(g, "--refine-edges", cli.Choice(rf.EDGES), default="all",
               help="the new points of a split cell: all (its edge midpoints and centre, default) or "
                    "disagreeing (the centre, and the midpoints of edges whose points disagree; the others "
                    "filled from their edge)")
    g.add_argument("--show-computed", action="store_true", help="mark the computed points in map.png")


def check(args, x, y) -> tuple[tuple, tuple]:
    """The finest grid's axes (name, values), or one error naming --refine."""
    (xname, xs), (yname, ys) = x, y
    if len(xs) < 2 or len(ys) < 2:
        raise ParameterError("--refine", args.refine, "0 for a map with an axis of one value",
                             "refining needs at least 2 values on both axes")
    nyf, nxf = rf.fine_size(len(ys), args.refine), rf.fine_size(len(xs), args.refine)
    if max(nyf, nxf) > 10**6:
        raise ParameterError("--refine", args.refine, f"a finest grid of at most 1e6 points per axis (this one "
                             f"would be {nxf} x {nyf})")
    return (xname, rf.fine_axis(xs, args.refine)), (yname, rf.fine_axis(ys, args.refine))


def criterion(args) -> rf.Criterion:
    return rf.Criterion(on=args.refine_on, sigmas=args.refine_sigmas, halo=args.refine_halo, edges=args.refine_edges)


def store_for(path, x, y, branches, follow: str) -> maps.MapStore:
    shape = (min(len(y[1]), CHUNK), min(len(x[1]), CHUNK))
    return maps.MapStore(path, x, y, branches, shape, extra={**EXTRA, **(END_STATE if follow != "none" else {})},
                         trailing={"end_state": ("state", STATE_NAMES)} if follow != "none" else None)


class RefinedRun:
    """A refined map's rounds on a runner (shell.runner) into a store (store_for, created or resumed):
    `run()` -> the analysis.refine state, the data (per variable, (nb, nyf, nxf, ...)) filled."""

    def __init__(self, runner, store: maps.MapStore, *, key: str, settings, params, road, levels: int,
                 crit: rf.Criterion, follow: str, follow_axis: str, points: int):
        self.runner, self.store, self.key, self.s = runner, store, key, settings
        self.params, self.road, self.levels, self.crit = params, road, levels, crit
        self.follow, self.along_x, self.points = follow, follow_axis == "x", max(1, points)
        (self.xname, self.xs), (self.yname, self.ys) = store.x, store.y
        nb, shape = len(store.branches), (len(self.ys), len(self.xs))
        self.nb, self.shape = nb, shape
        self.data = {name: np.full((nb, *shape) + ((len(store.trailing[name][1]),) if name in store.trailing else ()),
                                   fill if fill is not None else 0, dtype)
                     for name, (dtype, fill, _, _) in store.variables.items()}
        self.data["level"][:] = -1
        self.cached = np.zeros(shape, bool)  # computed in the store before this run (--resume)
        self.known = np.zeros(shape, bool)  # known to the rounds so far (the replay's, not the store's)
        self.computed_now = 0
        self.interrupted_points = 0
        #: per round of this run: points computed, wall seconds, CPU seconds of its tasks
        self.cost = []

    def load(self, computed: np.ndarray) -> None:
        """Take the points computed in the store (`computed`: (nb, nyf, nxf) after verify) as done."""
        ds = self.store.load()
        for name in self.data:
            self.data[name][...] = ds[name].values.reshape(self.data[name].shape)
        self.cached = computed.reshape(self.nb, *self.shape).all(axis=0)
        self.data["computed"][:] = self.cached

    # -------------------------------------------------------------------------------- a round
    def _tasks(self, r: int, iy: np.ndarray, ix: np.ndarray) -> list:
        """(key, task, runs) of the round's points not cached; runs: (branch, iy, ix) per task run."""
        if self.follow == "none":
            chains = [(None, [(b, int(a), int(c)) for b in range(self.nb)]) for a, c in zip(iy, ix)
                      if not self.cached[a, c]]
        else:
            chains = rf.follow_chains(self.known | self.cached, iy, ix, self.along_x, self.follow)
        groups, cur, size = [], [], 0
        for chain in chains:
            cur.append(chain)
            size += len(chain[1])
            if size >= self.points:
                groups.append(cur)
                cur, size = [], 0
        groups += [cur] if cur else []
        out = []
        for k, group in enumerate(groups):
            runs = [run for _, rs in group for run in rs]
            starts = [self._start(start) for start, _ in group]
            task = dict(settings=self.s, params=self.params, road=self.road,
                        x=(self.xname, [self.xs[c] for _, _, c in runs]), y=(self.yname, [self.ys[a] for _, a, _ in runs]))
            if self.follow != "none":
                offsets = np.cumsum([0] + [len(rs) for _, rs in group])
                task.update(chains=[list(range(offsets[i], offsets[i + 1])) for i in range(len(group))],
                            q0=np.array([q for q, _ in starts]), qdot0=np.array([v for _, v in starts]))
            out.append((f"{self.key}-r{r}-{k}", task, runs))
        return out

    def _start(self, start) -> tuple[np.ndarray, np.ndarray]:
        if start is None:
            return np.zeros(7), np.zeros(7)
        b, a, c = start
        state = self.data["end_state"][b, a, c]
        return (np.zeros(7), np.zeros(7)) if not np.all(np.isfinite(state)) else (state[:7], state[7:])

    def _finished(self, runs, result) -> None:
        for j, (b, a, c) in enumerate(runs):
            for name, value in result.items():
                if name in ("end_q", "end_qdot", "cpu_s"):
                    continue
                self.data[name][b, a, c] = value[j]
            if "end_state" in self.data:
                self.data["end_state"][b, a, c] = np.concatenate([result["end_q"][j], result["end_qdot"][j]])
        pts = {(a, c) for _, a, c in runs}
        self.cost[-1]["points"] += len(pts)
        self.cost[-1]["cpu_s"] += float(result.get("cpu_s", 0.0))
        for a, c in pts:
            self.data["computed"][:, a, c] = True
            self.data["done"][:, a, c] = True
            self.data["level"][:, a, c] = rf.grid_level(a, c, self.levels)
        self.computed_now += len(pts)
        self._write({(a // self.store.shape[0], c // self.store.shape[1]) for a, c in pts})

    def _write(self, chunks) -> None:
        ty, tx = self.store.shape
        for i, j in sorted(chunks):
            ys, xs = slice(i * ty, (i + 1) * ty), slice(j * tx, (j + 1) * tx)
            region = {k: v[:, ys, xs] for k, v in self.data.items() if k not in ("computed", "done")}
            self.store.write(ys, xs, region, marks={k: self.data[k][:, ys, xs] for k in ("computed", "done")})

    def evaluate(self, r: int, iy: np.ndarray, ix: np.ndarray) -> dict:
        tasks = self._tasks(r, iy, ix)
        self.cost.append(dict(round=r, points=0, wall_s=0.0, cpu_s=0.0))
        t0 = time.perf_counter()
        if tasks:
            by_key = {key: runs for key, _, runs in tasks}
            bar = cli.progress(len(tasks), f"chaosmap round {r} ({len(iy)} points, {sum(map(len, by_key.values())) // self.nb} "
                               f"to compute)", "task")
            try:
                self.runner.run(scan.map_points, [(key, task) for key, task, _ in tasks],
                                lambda key, res: (self._finished(by_key[key], res), bar.update(1)))
            finally:
                bar.close()
                self.cost[-1]["wall_s"] = time.perf_counter() - t0
        self.known[iy, ix] = True
        keys = [self.crit.key(*(self.data[k][b, iy, ix] for k in ("label", "period", "lambda1", "lambda1_err")))
                for b in range(self.nb)]
        return dict(key=keys[0] if self.nb == 1 else keys[0] * (1 << 32) + keys[1])

    def run(self) -> rf.Refinement:
        ny, nx = (len(self.ys) - 1) // 2 ** self.levels + 1, (len(self.xs) - 1) // 2 ** self.levels + 1
        return rf.refine(ny, nx, self.levels, self.crit, self.evaluate)

    def fill(self, state: rf.Refinement) -> rf.FillPlan:
        """Fill every point not computed from its leaf and write the whole store (done everywhere)."""
        plan = rf.fill_plan(state)
        for p in rf.edge_fill_plans(state) + [plan]:  # skipped edge midpoints first, coarsest first
            ny_, nx_ = p.nearest
            for name in CATEGORIES:
                self.data[name][:, p.iy, p.ix] = self.data[name][:, ny_, nx_]
            for name in FLOATS:
                for b in range(self.nb):
                    self.data[name][b, p.iy, p.ix] = p.bilinear(self.data[name][b])
        self.data["level"][:] = rf.levels_of(state, plan)[None]
        self.data["computed"][:] = state.known[None]
        self.data["done"][:] = True
        ty, tx = self.store.shape
        self._write({(i, j) for i in range(-(-len(self.ys) // ty)) for j in range(-(-len(self.xs) // tx))})
        return plan


@dataclasses.dataclass
class Outcome:
    """What a refined job computed: the store, its data (per variable, (nb, nyf, nxf, ...)), the
    refinement, how many points this run computed and how many were in the store before."""

    store: maps.MapStore
    data: dict
    state: rf.Refinement
    computed_now: int
    cached: int
    cost: list

    @property
    def counts(self) -> str:
        known = int(self.state.known.sum())
        return (f"{known} computed ({self.computed_now} in this run, {self.cached} were in the store), "
                f"{self.state.known.size - known} filled, {len(self.state.rounds)} rounds")


def job(args, runner, path, x, y, branches, *, settings: dict, fingerprint: str, attrs: dict, scan_settings,
        params, road, points: int) -> Outcome | int:
    """chaosmap --refine: create (or --resume / --verify) the refined store at `path` over the finest
    grid (x, y), run the rounds and fill. Returns the Outcome, or --verify's exit status."""
    store = store_for(path, x, y, branches, args.follow)
    every = scan.tiles(len(y[1]), len(x[1]), store.shape)
    rr = RefinedRun(runner, store, key=f"chaosmap-{fingerprint[:16]}", settings=scan_settings, params=params,
                    road=road, levels=args.refine, crit=criterion(args), follow=args.follow,
                    follow_axis=args.follow_axis, points=points)
    if (args.resume or args.verify) and store.path.exists():
        option = "--verify" if args.verify else "--resume"
        old = store.attrs()
        if old.get("fingerprint") != fingerprint:
            old_s = old.get("settings", {})
            diff = sorted(k for k in set(old_s) | set(settings) if old_s.get(k) != settings.get(k)) or ["layout"]
            raise ParameterError(option, str(store.path), "a store made with the same settings",
                                 "it was made with other " + ", ".join(diff) + "; run without --resume to replace it")
        computed, problems = store.verify(every, mark="computed")
        if problems:
            print(f"{store.path}: {len(problems)} damaged chunk(s), {'to be computed again' if args.resume else 'not changed'}"
                  f": {'; '.join(problems[:5])}{'; ...' if len(problems) > 5 else ''}")
        if args.verify:
            n = int(computed.reshape(len(branches), -1).all(axis=0).sum())
            print(f"{store.path}: {n} computed points intact" + ("" if problems else ", nothing damaged")
                  + ("; complete" if old.get("complete") else "; not complete"))
            return 1 if problems else 0
        rr.load(computed)
    elif args.verify:
        raise ParameterError("--verify", str(store.path), "an existing map store", "there is none")
    else:
        if store.path.is_symlink() or (store.path.exists() and not (store.path / ".zgroup").is_file()):
            raise ParameterError("--out", str(store.path.parent), "a folder whose map.zarr is a map store (or absent)",
                                 f"{store.path} is something else; not replaced")
        if store.path.exists():
            shutil.rmtree(store.path)
        store.create({**attrs, "dims": list(store.dims)})
    try:
        state = rr.run()
    except KeyboardInterrupt:
        print(f"kept {int(rr.cached.sum()) + rr.computed_now} computed points in {store.path} "
              "(rerun with --resume for the others)")
        raise
    rr.fill(state)
    return Outcome(store=store, data=rr.data, state=state, computed_now=rr.computed_now, cached=int(rr.cached.sum()),
                   cost=[{k: round(v, 3) if isinstance(v, float) else v for k, v in c.items()} for c in rr.cost])
