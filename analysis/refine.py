"""Adaptive refinement of 2-D maps: compute a coarse grid, then halve only the cells whose points
disagree, and fill the cells whose points agree from them (docs/chaosmap.md, "Refined maps").

Plain functions on arrays, engine-agnostic: the map function is a callback, so the same code refines
the car's chaos map (fullcar_mj.shell.refined) and a synthetic label function (the tests).

The grid. A coarse grid of ny x nx points refined `levels` times is the finest grid of
fine_size(ny, levels) x fine_size(nx, levels) points, (n - 1) * 2**levels + 1 per axis; the coarse
points are every 2**levels-th fine point (fine_axis: a coarse axis that is np.linspace(a, b, n) gives
np.linspace(a, b, fine_n), the values a uniform map of the finest grid has, to the bit). Every point
is addressed by its integer indices on the finest grid. A cell of level l (0: a cell of the coarse
grid) spans 2**(levels - l) finest intervals along both axes; its closure holds its corners and
every point on its edges.

The rounds (refine). Round 0 computes the coarse points. Each next round splits every leaf cell of
level < levels whose *known* (computed) points in its closure -- widened by `halo` cells of its
own size on every side -- disagree (Criterion.key: the label, the period, the sign of lambda1 beyond
its error), into its four children, and computes their new corners (the edge midpoints and the
centre, at the child level). The rounds end when no leaf splits. A leaf's closure also sees the points
that a finer neighbour computed on their common edge, so a boundary found next to an agreed cell
reopens it. The decisions depend on the computed values only, so the same values give the same
rounds (resume: replay with the stored values).

The fill (fill_plan). A point not computed lies in agreed leaves only (all of them with the same key:
they share the known points of their common edge) and is filled from the finest leaf that holds it:
the categorical values from its nearest corner, the real ones bilinear in its four corners.

What a filled point can miss: a feature of the map that lies inside an agreed cell and touches
none of its known points -- an island smaller than the cell, or a tongue that enters and leaves
it between two known points of an edge. The coarse spacing bounds it (a feature that holds a
coarse point is found), and so do `halo` (a cell next to a disagreeing one is split too) and the
keys compared (Criterion.on, Criterion.sigmas).
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np

from .validate import ParameterError

#: what a cell's points are compared by (Criterion.on)
CRITERIA = ("label", "period", "sign")
#: which edge midpoints a split cell computes (Criterion.edges)
EDGES = ("all", "disagreeing")
#: at most this many levels (2**20 finest intervals per coarse one)
MAX_LEVELS = 20


def fine_size(n: int, levels: int) -> int:
    """Points per axis of the finest grid: (n - 1) * 2**levels + 1."""
    return (int(n) - 1) * 2 ** int(levels) + 1


def fine_axis(values, levels: int) -> np.ndarray:
    """The finest grid's values of an axis: np.linspace(v[0], v[-1], fine_size) when the axis is that
    linspace of its own length (START:STOP:NUM; bit for bit the axis of a uniform map of the finest
    grid), else every interval halved `levels` times at its midpoints (a given list of values)."""
    v = np.asarray(values, float)
    if v.ndim != 1 or v.size < 2:
        raise ParameterError("values", v.shape, "an axis of at least 2 values")
    n = fine_size(v.size, levels)
    if np.array_equal(v, np.linspace(v[0], v[-1], v.size)):
        return np.linspace(v[0], v[-1], n)
    for _ in range(levels):
        mid = 0.5 * (v[:-1] + v[1:])
        v = np.insert(v, np.arange(1, v.size), mid)
    return v


def grid_level(iy, ix, levels: int) -> np.ndarray:
    """The coarsest level whose grid holds each finest-grid point (0: a coarse point)."""
    def valuation(i):
        i = np.asarray(i, np.int64)
        out = np.full(i.shape, levels, np.int64)
        for k in range(levels - 1, -1, -1):
            out = np.where(i % (2 ** (k + 1)) != 0, np.minimum(out, k), out)
        return out
    return levels - np.minimum(valuation(iy), valuation(ix))


@dataclasses.dataclass(frozen=True)
class Criterion:
    """When the points of a cell disagree: their `on` keys differ (label: the label code; period: the
    period of a periodic point; sign: the sign of lambda1 beyond max(sigmas * stderr, floor) -- +1,
    -1, or 0 inside the band, NaN its own value). halo: a cell is also split when a known point
    within `halo` cells of its own size disagrees with the others (0: its closure only). edges: which
    new points a split cell computes -- "all" its edge midpoints and centre, or "disagreeing": the
    centre, and an edge midpoint only where the known points on that edge disagree (the others are
    skipped: filled from the edge's ends, which agree)."""

    on: tuple = CRITERIA
    sigmas: float = 2.0
    floor: float = 1e-3
    halo: int = 0
    edges: str = "all"

    def __post_init__(self):
        if not self.on or any(c not in CRITERIA for c in self.on):
            raise ParameterError("on", self.on, "a non-empty subset of " + ", ".join(CRITERIA))
        if self.edges not in EDGES:
            raise ParameterError("edges", self.edges, "one of " + ", ".join(EDGES))
        if not (np.isfinite(self.sigmas) and self.sigmas >= 0):
            raise ParameterError("sigmas", self.sigmas, "a finite number >= 0")
        if not (isinstance(self.halo, (int, np.integer)) and 0 <= self.halo <= 16):
            raise ParameterError("halo", self.halo, "an integer in [0, 16]")

    def key(self, label, period=None, lambda1=None, lambda1_err=None) -> np.ndarray:
        """One int64 per point: equal keys = the points agree."""
        label = np.asarray(label, np.int64)
        key = np.zeros(label.shape, np.int64)
        if "label" in self.on:
            key = key * 256 + label
        if "period" in self.on:
            key = key * 65536 + np.asarray(period if period is not None else 0, np.int64)
        if "sign" in self.on:
            lam = np.asarray(lambda1 if lambda1 is not None else 0.0, float)
            err = np.nan_to_num(np.asarray(lambda1_err if lambda1_err is not None else 0.0, float))
            band = np.maximum(self.sigmas * err, self.floor)
            sign = np.select([~np.isfinite(lam), lam > band, lam < -band], [3, 2, 0], 1)
            key = key * 4 + sign
        return key


@dataclasses.dataclass
class Refinement:
    """The state of a refinement: known (fine grid bool), key (int64, valid where known or skipped),
    owner (the level of the leaf holding each finest cell, (nyf - 1, nxf - 1)), computed_in (the
    round each known point was computed in, -1 not), rounds (the fine indices computed in each
    round), skipped (edge midpoints of split cells not computed: Criterion.edges "disagreeing"; their
    key is their edge's)."""

    levels: int
    known: np.ndarray
    key: np.ndarray
    owner: np.ndarray
    computed_in: np.ndarray
    rounds: list
    skipped: np.ndarray


def coarse_points(ny: int, nx: int, levels: int) -> tuple[np.ndarray, np.ndarray]:
    """Fine indices (iy, ix) of the coarse grid, row-major."""
    s = 2 ** levels
    gy, gx = np.meshgrid(np.arange(ny) * s, np.arange(nx) * s, indexing="ij")
    return gy.ravel(), gx.ravel()


def leaves(owner: np.ndarray, levels: int) -> list[tuple[int, int, int]]:
    """(level, cell row, cell column) of every leaf, coarsest first, row-major."""
    out = []
    for lev in range(levels + 1):
        s = 2 ** (levels - lev)
        out += [(lev, int(i), int(j)) for i, j in np.argwhere(owner[::s, ::s] == lev)]
    return out


def to_split(state: Refinement, criterion: Criterion) -> list[tuple[int, int, int]]:
    """The leaves of level < levels whose known points (closure widened by the halo) disagree."""
    N, out = state.levels, []
    nyf, nxf = state.known.shape
    for lev, i, j in leaves(state.owner, N):
        if lev >= N:
            continue
        s, h = 2 ** (N - lev), criterion.halo * 2 ** (N - lev)
        ys = slice(max(0, i * s - h), min(nyf, (i + 1) * s + h + 1))
        xs = slice(max(0, j * s - h), min(nxf, (j + 1) * s + h + 1))
        k = state.key[ys, xs][state.known[ys, xs]]
        if k.size and (k != k[0]).any():
            out.append((lev, i, j))
    return out


def new_points(cells, levels: int, known: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fine indices (iy, ix), row-major and unique, of the children's corners of `cells` not known yet."""
    mark = np.zeros(known.shape, bool)
    for lev, i, j in cells:
        s = 2 ** (levels - lev)
        mark[i * s:(i + 1) * s + 1:s // 2, j * s:(j + 1) * s + 1:s // 2] = True
    iy, ix = np.nonzero(mark & ~known)
    return iy, ix


def edge_points(cells, levels: int, known: np.ndarray, key: np.ndarray, skipped: np.ndarray):
    """Criterion.edges "disagreeing": the new points of `cells` to compute, (iy, ix) row-major and
    unique -- each centre, and each edge midpoint whose edge's known or skipped points disagree --,
    and those to skip, (sy, sx, their key: the edge's). A midpoint is decided by its edge alone, so a
    common edge of two split cells is decided once; a point skipped earlier is computed once a
    point computed since on its edge disagrees."""
    have = known | skipped
    mark = np.zeros(known.shape, bool)
    skip = {}
    for lev, i, j in cells:
        s = 2 ** (levels - lev)
        h, y0, x0 = s // 2, i * s, j * s
        mark[y0 + h, x0 + h] = True
        for seg, mid in (((y0, slice(x0, x0 + s + 1)), (y0, x0 + h)), ((y0 + s, slice(x0, x0 + s + 1)), (y0 + s, x0 + h)),
                         ((slice(y0, y0 + s + 1), x0), (y0 + h, x0)), ((slice(y0, y0 + s + 1), x0 + s), (y0 + h, x0 + s))):
            k = key[seg][have[seg]]
            if k.size and (k == k[0]).all():
                skip[mid] = k[0]
            else:
                mark[mid] = True
    iy, ix = np.nonzero(mark & ~known)
    rest = sorted(m for m in skip if not mark[m] and not known[m])
    sy = np.array([m[0] for m in rest], np.int64)
    sx = np.array([m[1] for m in rest], np.int64)
    return iy, ix, sy, sx, np.array([skip[m] for m in rest], np.int64)


def refine(ny: int, nx: int, levels: int, criterion: Criterion,
           evaluate: Callable[[int, np.ndarray, np.ndarray], dict]) -> Refinement:
    """Refine a coarse ny x nx grid `levels` times. evaluate(round, iy, ix) computes the points at the
    fine indices (iy, ix) and returns a dict of arrays for them: label, and where the criterion uses
    them period, lambda1, lambda1_err (or their criterion.key as "key"). Returns the final Refinement (fill_plan fills the rest)."""
    if not (isinstance(levels, (int, np.integer)) and 0 <= levels <= MAX_LEVELS):
        raise ParameterError("levels", levels, f"an integer in [0, {MAX_LEVELS}]")
    if ny < 2 or nx < 2:
        raise ParameterError("grid", f"{ny} x {nx}", "at least 2 x 2 coarse points")
    shape = (fine_size(ny, levels), fine_size(nx, levels))
    state = Refinement(levels, np.zeros(shape, bool), np.zeros(shape, np.int64),
                       np.zeros((shape[0] - 1, shape[1] - 1), np.int8), np.full(shape, -1, np.int16), [],
                       np.zeros(shape, bool))
    iy, ix = coarse_points(ny, nx, levels)
    r = 0
    while True:
        if iy.size:
            got = evaluate(r, iy, ix)
            state.key[iy, ix] = got["key"] if "key" in got else criterion.key(
                got["label"], got.get("period"), got.get("lambda1"), got.get("lambda1_err"))
            state.known[iy, ix] = True
            state.skipped[iy, ix] = False
            state.computed_in[iy, ix] = r
        state.rounds.append((iy, ix))
        cells = to_split(state, criterion)
        if not cells:
            return state
        for lev, i, j in cells:
            s = 2 ** (levels - lev)
            state.owner[i * s:(i + 1) * s, j * s:(j + 1) * s] = lev + 1
        if criterion.edges == "all":
            iy, ix = new_points(cells, levels, state.known)
        else:
            iy, ix, sy, sx, skey = edge_points(cells, levels, state.known, state.key, state.skipped)
            state.key[sy, sx], state.skipped[sy, sx] = skey, True
        r += 1


@dataclasses.dataclass(frozen=True)
class FillPlan:
    """For each point not known, (iy, ix), the corners of its leaf (y0, y1, x0, x1, fine indices), its
    place in the leaf (ty, tx in [0, 1]), the nearest corner (ny_, nx_) and the leaf's level."""

    iy: np.ndarray
    ix: np.ndarray
    y0: np.ndarray
    y1: np.ndarray
    x0: np.ndarray
    x1: np.ndarray
    ty: np.ndarray
    tx: np.ndarray
    level: np.ndarray

    @property
    def nearest(self) -> tuple[np.ndarray, np.ndarray]:
        return np.where(self.ty > 0.5, self.y1, self.y0), np.where(self.tx > 0.5, self.x1, self.x0)

    def bilinear(self, a: np.ndarray) -> np.ndarray:
        """a (nyf, nxf, ...) at the planned points, bilinear in the four corners of each leaf."""
        ty, tx = (t.reshape(t.shape + (1,) * (a.ndim - 2)) for t in (self.ty, self.tx))
        return ((1 - ty) * ((1 - tx) * a[self.y0, self.x0] + tx * a[self.y0, self.x1])
                + ty * ((1 - tx) * a[self.y1, self.x0] + tx * a[self.y1, self.x1]))


def edge_fill_plans(state: Refinement) -> list[FillPlan]:
    """How the skipped edge midpoints are filled, one plan per grid level, coarsest first (apply them
    in this order, before fill_plan: an edge's ends are of a coarser level): from the two ends of the
    edge (degenerate leaves: the categorical values from an end, the real ones their mean)."""
    if not state.skipped.any():
        return []
    N = state.levels
    iy, ix = np.nonzero(state.skipped)
    g = grid_level(iy, ix, N)
    plans = []
    for lev in range(1, N + 1):
        pick = g == lev
        if not pick.any():
            continue
        py, px, h = iy[pick], ix[pick], 2 ** (N - lev)
        horizontal = py % (2 * h) == 0  # on a row of the coarser grid: the edge runs along x
        y0, y1 = np.where(horizontal, py, py - h), np.where(horizontal, py, py + h)
        x0, x1 = np.where(horizontal, px - h, px), np.where(horizontal, px + h, px)
        plans.append(FillPlan(iy=py, ix=px, y0=y0, y1=y1, x0=x0, x1=x1, ty=np.where(horizontal, 0.0, 0.5),
                              tx=np.where(horizontal, 0.5, 0.0), level=np.full(py.shape, lev - 1)))
    return plans


def fill_plan(state: Refinement) -> FillPlan:
    """How each point neither known nor skipped is filled: from the finest leaf among the (up to
    four) finest cells around it (they agree: see the module docstring)."""
    N, owner = state.levels, state.owner.astype(np.int64)
    iy, ix = np.nonzero(~(state.known | state.skipped))
    ncy, ncx = owner.shape
    best = np.full(iy.shape, -1)
    cy, cx = np.zeros_like(iy), np.zeros_like(ix)
    for dy in (-1, 0):
        for dx in (-1, 0):
            a, b = np.clip(iy + dy, 0, ncy - 1), np.clip(ix + dx, 0, ncx - 1)
            lev = owner[a, b]
            better = lev > best
            best, cy, cx = np.where(better, lev, best), np.where(better, a, cy), np.where(better, b, cx)
    s = 2 ** (N - best)
    y0, x0 = cy // s * s, cx // s * s
    return FillPlan(iy=iy, ix=ix, y0=y0, y1=y0 + s, x0=x0, x1=x0 + s, ty=(iy - y0) / s, tx=(ix - x0) / s,
                    level=best)


def levels_of(state: Refinement, plan: FillPlan | None = None) -> np.ndarray:
    """Per fine point: a computed point's grid level, a filled point's leaf level (a skipped edge
    midpoint: the level of the cell whose edge it halves) (int8)."""
    plan = fill_plan(state) if plan is None else plan
    gy, gx = np.meshgrid(np.arange(state.known.shape[0]), np.arange(state.known.shape[1]), indexing="ij")
    out = grid_level(gy, gx, state.levels).astype(np.int8)
    for p in edge_fill_plans(state) + [plan]:
        out[p.iy, p.ix] = p.level
    return out


def follow_chains(known: np.ndarray, iy, ix, along_x: bool, follow: str) -> list[tuple]:
    """The runs of a round of a followed map, as chains: (start, runs), runs a list of (branch, iy,
    ix) each continued from the end state of the one before, start None (rest) or the (branch, iy,
    ix) of a known point whose end state on that branch the chain starts from.

    Along each line of the follow axis, over the points known or in the round, in the follow order
    (up: increasing; down: decreasing; both: up on branch 0, then down on branch 1): every point in
    the round continues from the point before it. A run of round points is one chain, started from
    the known point just before it, or from rest when there is none; with both, the down chain that
    starts at the line's end continues the up chain that ends there (as a uniform followed line).
    On a coarse round with nothing known this is the uniform map's followed lines exactly."""
    todo = np.zeros(known.shape, bool)
    todo[np.asarray(iy), np.asarray(ix)] = True
    todo &= ~known
    K, T = (known, todo) if along_x else (known.T, todo.T)
    out = []
    for line in np.flatnonzero(T.any(axis=1)):
        pos = np.flatnonzero(K[line] | T[line])
        new = T[line, pos]
        at = (lambda p: (line, p)) if along_x else (lambda p: (p, line))

        def segments(order, branch):
            segs, cur, before = [], [], None
            for p, n in zip(order, new[np.searchsorted(pos, order)]):
                if n:
                    cur.append((branch, *at(int(p))))
                else:
                    if cur:
                        segs.append([before, cur])
                    cur, before = [], (branch, *at(int(p)))
            if cur:
                segs.append([before, cur])
            return segs

        if follow in ("up", "both"):
            ups = segments(pos, 0)
        if follow == "up":
            out += [tuple(s) for s in ups]
        elif follow == "down":
            out += [tuple(s) for s in segments(pos[::-1], 0)]
        else:
            downs = segments(pos[::-1], 1)
            if downs and downs[0][0] is None:  # the down chain from the line's end continues the up one
                end = ups[-1]
                end[1] = end[1] + downs.pop(0)[1]
            out += [tuple(s) for s in ups + downs]
    return out
