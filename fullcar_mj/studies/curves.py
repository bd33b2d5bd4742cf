"""Curves of the car's bifurcations in two parameters: the fold, period-doubling, Neimark-Sacker
and grazing points of its periodic orbits continued from a point located on a one-parameter
branch (studies.orbits) through a second parameter (analysis.continuation.bifurcation_curve and
event_curve on the engine's TwoParameterTangent), with their codimension-2 points.

Numerics of the car's curves (docs/continuation.md, "The car's curves"):

* The map: TwoParameterTangent with the state step eps = CURVE_EPS = 1e-4 (x FD_SCALE). The
  damper's kink makes the RK4 map's derivative jump wherever a switch moves from one RK stage to
  the next; with the branches' eps = 1e-6 the FD monodromy follows every jump, so the curves' test
  function (the bordered g, computed from the monodromy) jumps by up to ~3e-6 over 1e-6 in the
  state and Newton stalls there with |g| ~ 1e-6 (measured on the fold curve from alpha = 37.04).
  With 1e-4 each difference spans the jumps and the monodromy is smooth at Newton's scales; its
  multipliers stay within 5e-8 (180 deg) and 2e-7 (250 deg) of the exact RK4 variational map
  (the eps table of docs/continuation.md).
* Newton: |F| <= CURVE_TOL = 1e-9 (the fixed-point residual in state units and the test function
  together; g's rounding noise at a fold point is ~5e-11, measured), the second derivatives by
  differences of Jacobians with HESSIAN_STEP = 1e-4, reused through each corrector
  (``reuse_derivatives``; refreshed when an iteration contracts |F| by less than 10).
* The arclength: both parameters are measured in hundredths of their box (BOX_UNITS), so that a
  step means the same in degrees as in hertz; steps (CurveSteps) in those units.
* Chunks: each half of a curve is continued CHUNK steps at a time, each chunk restarted from the
  last point of the one before (its tangent's parameter part as the direction), so that a long
  curve is saved and reported as it grows; the shared point is computed twice, no interval is
  skipped by the detection.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

import numpy as np

from analysis.continuation import (FOLD, GRAZING, KINDS, NEIMARK_SACKER, PERIOD_DOUBLING, Branch, Curve,
                                   SpecialPoint, bifurcation_curve, event_curve)
from analysis.validate import integer

from ..engine import TwoParameterTangent, contact
from ..model import CORNERS, ParameterError, Params, Road, timestep_for
from ..model.drive import frequency

#: the kinds a curve can be of (the one-parameter table's kinds that have a curve)
CURVE_KINDS = (FOLD, PERIOD_DOUBLING, NEIMARK_SACKER, GRAZING)
#: Newton tolerance on |F| (state units), FD state step of the curves' map, second-derivative step
CURVE_TOL, CURVE_EPS, HESSIAN_STEP = 1e-9, 1e-4, 1e-4
#: codim-2 points located to this chord length in the scaled u (1e-6 of a box hundredth)
LOCATE_TOL = 1e-6
#: the box of a curve is BOX_UNITS wide in each scaled parameter
BOX_UNITS = 100.0
#: steps per chunk of a half-curve (each chunk is saved)
CHUNK = 10
#: a step grows after at most 4 corrector iterations and shrinks after at least 8: near its
#: tolerance the car's Newton is linear (kinks of the RK4 map, chord rows), 3-5 iterations at any
#: step size (measured on the alpha = 37 fold curve: the package's (2, 5) shrank the steps to
#: 1e-2 of a box hundredth)
STEP_ITERATIONS = (4, 8)
CODIM2_HEADER = ["kind", "label", "param", "value", "param2", "value2", "curve", "curve_period", "kappa",
                 "rotation", "torus_freq_hz", "normal_form", "detail", "ok", "reason"]


@dataclasses.dataclass(frozen=True)
class CurveSteps:
    """Arclength steps of a curve in hundredths of its box (both parameters scaled to 0..100)."""

    ds: float = 0.5
    ds_min: float = 1e-5
    ds_max: float = 3.0
    max_steps: int = 300


class ScaledMap:
    """A two-parameter tangent in scaled parameters q = (p - lo) / unit (unit = box width / 100),
    D_q = D_p diag(unit); the state is unscaled (multipliers unchanged)."""

    def __init__(self, tangent: TwoParameterTangent, box):
        self.tangent = tangent
        self.lo = np.array([b[0] for b in box], float)
        self.unit = np.array([(b[1] - b[0]) / BOX_UNITS for b in box], float)

    def p(self, q) -> np.ndarray:
        return self.lo + np.asarray(q, float) * self.unit

    def q(self, p) -> np.ndarray:
        return (np.asarray(p, float) - self.lo) / self.unit

    def __call__(self, x, q):
        y, Jx, Jp = self.tangent(x, self.p(q))
        return y, Jx, Jp * self.unit

    @property
    def box(self):
        return ((0.0, BOX_UNITS), (0.0, BOX_UNITS))


def first_of_kind(branches: list[Branch], kind: str, wheel: str | None = None) -> SpecialPoint:
    """The first located point of `kind` on the branches (branch order; a grazing of `wheel` if
    given). ParameterError naming --kind (with what was found) if there is none."""
    for br in branches:
        for sp in br.special:
            if sp.kind == kind and sp.ok and (wheel is None or kind != GRAZING or sp.detail == wheel):
                return sp
    found = sorted({f"{s.kind}{' ' + s.detail if s.detail else ''}" for b in branches for s in b.special if s.ok})
    raise ParameterError("--kind", kind + (f" ({wheel})" if wheel and kind == GRAZING else ""),
                         "a kind located on the one-parameter branch",
                         "found " + (", ".join(found) if found else "no special point at all"))


def forcing_frequency(names, P, road: Road) -> np.ndarray:
    """The road frequency [Hz] at each point P (n, 2) of a curve in `names`: f itself where it is
    continued, f of the drive where speed or wavelength is, else the road's f."""
    P = np.asarray(P, float).reshape(-1, 2)
    f = np.full(len(P), road.f if road.f is not None else math.nan)
    if "f" in names:
        f = P[:, names.index("f")].copy()
    elif road.is_drive and ("speed" in names or "wavelength" in names):
        sp = P[:, names.index("speed")] if "speed" in names else np.full(len(P), road.speed)
        wl = P[:, names.index("wavelength")] if "wavelength" in names else np.full(len(P), road.wavelength)
        f = np.array([frequency(s, w) for s, w in zip(sp, wl)])
    return f


def _least_loads(tangent: TwoParameterTangent, X, P, period: int, threads: int) -> np.ndarray:
    """min_paper_load (n, 4) over one turn of the period-k orbits from X (n, 14) at P (n, 2)."""
    runs = []
    for p in np.asarray(P, float).reshape(-1, 2):
        pr, rd = tangent.at(p)
        runs.append((pr, rd, tangent.kinematics, timestep_for(pr, rd, tangent.spp)))
    res = contact.of_orbits(runs, np.asarray(X, float).reshape(-1, 14), np.zeros(len(runs)),
                            np.full(len(runs), period), threads=threads, model_path=tangent.model_path)
    return res.min_paper_load


def _unscale(cv: Curve, m: ScaledMap, box) -> Curve:
    sp = tuple(dataclasses.replace(s, params=m.p(s.params)) for s in cv.special)
    return dataclasses.replace(cv, params=m.p(cv.params) if len(cv.params) else cv.params, special=sp, box=tuple(box))


def _half(m: ScaledMap, x0, q0, kind, sign, period, wheel_index, steps: CurveSteps, threads, on_chunk, reuse=True):
    """One half of a curve (direction sign along param2 at the start), in chunks of CHUNK steps."""
    chunks, x, q, direction, left = [], np.asarray(x0, float), np.asarray(q0, float), (0.0, float(sign)), steps.max_steps
    ds = steps.ds
    while left > 0:
        kw = dict(period=period, direction=direction, ds=ds, ds_min=steps.ds_min, ds_max=steps.ds_max,
                  max_steps=min(CHUNK, left), tol=CURVE_TOL, locate_tol=LOCATE_TOL, reuse_derivatives=reuse,
                  step_iterations=STEP_ITERATIONS)
        if kind == GRAZING:
            def many(X, Q):
                return _least_loads(m.tangent, X, m.p(Q), period, threads)
            cv = event_curve(m, x, q, lambda xx, qq: many(xx[None], np.asarray(qq)[None])[0], m.box,
                             component=wheel_index, event_many=many, **kw)
        else:
            cv = bifurcation_curve(m, x, q, kind, m.box, hessian_step=HESSIAN_STEP, **kw)
        chunks.append(cv)
        on_chunk(cv)
        if cv.stop_reason != "max_steps" or len(cv.params) < 2:
            break
        left -= len(cv.params) - 1
        x, q = cv.x[-1], cv.params[-1]
        direction = tuple(cv.tangents[-1][len(x):len(x) + 2])
        if not np.any(direction):
            break
        ds = float(np.clip(np.linalg.norm(cv.params[-1] - cv.params[-2]) + np.linalg.norm(cv.x[-1] - cv.x[-2]),
                           steps.ds_min, steps.ds_max))
    return chunks


def join(chunks: list[Curve]) -> dict:
    """The chunks of one half as arrays (the shared first point of each later chunk dropped)."""
    keys = ("params", "x", "multipliers", "stable", "kappa", "rotation", "normal_form", "residual", "iterations")
    parts = {k: [] for k in keys}
    for i, c in enumerate(chunks):
        s = slice(0 if i == 0 else 1, None)
        for k in keys:
            parts[k].append(np.asarray(getattr(c, k))[s])
    return {k: np.concatenate(v) if v else np.empty(0) for k, v in parts.items()}


def curve(params: Params, road: Road, names, start: SpecialPoint, value2: float, box, *, steps: CurveSteps = CurveSteps(),
          kinematics="paper", steps_per_period=None, threads=0, model_path=None,
          on_chunk: Callable[[int, Curve], None] | None = None, reuse: bool = True) -> dict:
    """The curve of `start`'s kind through the located point `start` (a SpecialPoint of a branch in
    names[0] at names[1] = value2), continued both ways along names[1] within box ((lo1, hi1), (lo2,
    hi2)). Returns dict(halves=[[Curve chunks up], [Curve chunks down]] with parameters in the
    parameters' units, tangent=the engine map). on_chunk(half, chunk) after every chunk; reuse:
    the second derivatives reused through each corrector (reuse_derivatives; False: fresh ones at
    every Newton iterate, for comparison)."""
    kind = start.kind
    if kind not in CURVE_KINDS:
        raise ParameterError("kind", kind, "one of " + ", ".join(CURVE_KINDS))
    period = integer("period", start.period, 1)
    wheel_index = CORNERS.index(start.detail) if kind == GRAZING else 0
    tangent = TwoParameterTangent(params, road, tuple(names), kinematics=kinematics, steps_per_period=steps_per_period,
                                  threads=threads, eps=CURVE_EPS, model_path=model_path)
    m = ScaledMap(tangent, box)
    q0 = m.q([start.value, value2])
    halves = [[], []]
    for h, sign in enumerate((1.0, -1.0)):
        def done(cv, h=h):
            u = _unscale(cv, m, box)
            halves[h].append(u)
            if on_chunk is not None:
                on_chunk(h, u)
        _half(m, start.x, q0, kind, sign, period, wheel_index, steps, threads, lambda cv: done(cv), reuse)
    return dict(halves=halves, tangent=tangent)


def arrays(halves, names, road: Road, kind: str, period: int) -> dict:
    """One curve from its two halves: the second reversed, then the first (their common start once):
    values (n, 2), x (n, 14), multipliers (n, 14), stable, kappa, rotation, torus_freq_hz (NS:
    rotation f / k at each point; NaN otherwise), normal_form, residual, iterations, half (n,)."""
    up, down = join(halves[0]) if halves[0] else None, join(halves[1]) if halves[1] else None
    out = {}
    for k in ("params", "x", "multipliers", "stable", "kappa", "rotation", "normal_form", "residual", "iterations"):
        a = [] if down is None else [down[k][::-1][:-1] if up is not None and len(up[k]) else down[k][::-1]]
        b = [] if up is None else [up[k]]
        out[k] = np.concatenate(a + b) if a + b else np.empty(0)
    n_down = 0 if down is None else max(len(down["params"]) - (1 if up is not None and len(up["params"]) else 0), 0)
    values = out.pop("params").reshape(-1, 2)
    f = forcing_frequency(names, values, road)
    torus = out["rotation"] * f / period if kind == NEIMARK_SACKER else np.full(len(values), np.nan)
    return dict(values=values, torus_freq_hz=torus, half=np.r_[np.full(n_down, -1), np.full(len(values) - n_down, 1)],
                x=out["x"].reshape(-1, 14), multipliers=out["multipliers"].reshape(-1, 14), stable=out["stable"].astype(bool),
                kappa=out["kappa"], rotation=out["rotation"], normal_form=out["normal_form"], residual=out["residual"],
                iterations=out["iterations"].astype(np.int64))


def start_of(a: dict) -> np.ndarray:
    """The (param, param2) of the curve's start in arrays(): the down half comes first, reversed."""
    n_down = int(np.sum(a["half"] < 0))
    return a["values"][n_down if np.any(a["half"] > 0) else n_down - 1]


def codim2_rows(halves, names, road: Road, curve_kind: str, period: int) -> list[list]:
    """One row per codimension-2 point of both halves (CODIM2_HEADER), repeats (a point located
    again at a chunk's restart or by both halves: the same kind within 1e-6 relative in both
    parameters) dropped."""
    rows, seen = [], []
    for chunks in halves:
        for c in chunks:
            for s in c.special:
                p = np.asarray(s.params, float)
                if any(k == (s.kind, s.detail) and np.all(np.abs(p - q) <= 1e-6 * np.maximum(1.0, np.abs(q)))
                       for k, q in seen):
                    continue
                seen.append(((s.kind, s.detail), p))
                f = forcing_frequency(names, s.params, road)[0]
                torus = s.rotation * f / period if np.isfinite(s.rotation) else math.nan
                rows.append([s.kind, KINDS.get(s.kind, ("",))[0], names[0], f"{s.params[0]:.8g}", names[1],
                             f"{s.params[1]:.8g}", curve_kind, period, _num(s.kappa), _num(s.rotation), _num(torus),
                             _num(s.normal_form), s.detail, bool(s.ok), s.reason])
    return rows


def _num(v) -> str:
    return "" if v is None or not np.isfinite(v) else f"{v:.8g}"


def _criticality(kind: str, mu) -> float:
    """How far the multipliers (n, 14) of branch points are from the kind's crossing (0 on it)."""
    mu = np.asarray(mu)
    if kind == FOLD:
        return np.min(np.abs(mu - 1.0), axis=1)
    if kind == PERIOD_DOUBLING:
        return np.min(np.abs(mu + 1.0), axis=1)
    if kind == NEIMARK_SACKER:
        return np.min(np.where(np.abs(mu.imag) > 1e-9, np.abs(np.abs(mu) - 1.0), np.inf), axis=1)
    return np.zeros(len(mu))


def relocate(params: Params, road: Road, param: str, kind: str, value: float, period: int, wheel: str,
             branch: dict, **kw) -> SpecialPoint:
    """A row of a continuation's bifurcations.csv located again: from the point of its branch.npz
    (branch: values, x, multipliers, period) of the row's period next to it -- the nearer end of the
    branch step that brackets the row's value with the multipliers closest to the kind's crossing,
    or (a fold, where the branch turns; no bracket) the most critical of the points nearest to it in
    the parameter --, the one-parameter branch is
    continued a little past the row's value (studies.orbits.branches) and the located point of
    that kind nearest to it is returned. If none is found there (a fold whose branch wiggles, an
    NS between two coarse points) and the row lies within the branch's step of that branch point,
    the branch point itself is returned as the start (ok False, the reason says so): the curve's
    first corrector converges it onto the curve. kw: the engine options of orbits.branches."""
    from . import orbits

    values, X = np.asarray(branch["values"], float), np.asarray(branch["x"], float)
    ok = np.flatnonzero(np.asarray(branch["period"]) == period)
    if not len(ok):
        raise ParameterError("--from", f"a {kind} of period {period}", "a row whose branch is in the branch.npz "
                             "next to the table", f"the branch.npz has no period-{period} points")
    span = max(float(np.ptp(values)), 1e-9)
    ids = np.asarray(branch.get("branch", np.zeros(len(values))))
    crit = np.full(len(values), np.inf)
    crit[ok] = _criticality(kind, np.asarray(branch["multipliers"])[ok])
    # the branch steps that bracket the row's value, the most critical first (an NS or a period
    # doubling lies between two points; a fold, where the branch turns, has no bracket)
    pairs = [k for k in ok if k + 1 < len(values) and np.isfinite(crit[k + 1]) and ids[k] == ids[k + 1]
             and (values[k] - value) * (values[k + 1] - value) <= 0]
    if pairs and kind != FOLD:
        k = min(pairs, key=lambda k: min(crit[k], crit[k + 1]))
        i = k if abs(values[k] - value) <= abs(values[k + 1] - value) else k + 1
    else:  # the most critical of the points nearest in the parameter (another fold's points may be
        # more critical, a little farther off: the 3.5298 and 3.5530 Hz folds of the f branch)
        dist = np.abs(values[ok] - value)
        near = ok[dist <= max(10 * float(dist.min()), 1e-4 * span)]
        i = int(near[np.argmin(crit[near])])
    # a few points back along its own branch, so that the point is approached as it was found
    first = int(np.flatnonzero(ids == ids[i])[0])
    j = max(first, i - 3)
    gap = abs(value - values[j])
    sign = np.sign(value - values[j]) or np.sign(values[i] - values[j]) or 1.0
    reach = 1.5 * gap + max(1e-3 * span, 10 * orbits.LOCATE_TOL)
    stop = values[j] + sign * reach
    steps = orbits.Steps(ds=reach / 20, ds_min=reach * 1e-7, ds_max=reach / 5, max_steps=400)
    brs = orbits.branches(params, road, param, float(values[j]), [float(stop)], X[j], period=period, steps=steps, **kw)
    near = [s for b in brs for s in b.special if s.kind == kind and s.ok and (kind != GRAZING or s.detail == wheel)]
    if near:
        return min(near, key=lambda s: abs(s.value - value))
    local = max([abs(values[k] - values[i]) for k in (i - 1, i + 1) if 0 <= k < len(values) and ids[k] == ids[i]]
                + [0.0])
    if kind == GRAZING or abs(values[i] - value) > max(local, 1e-3 * span):  # within the branch's local step
        raise ParameterError("--from", f"{kind} at {param} = {value:.8g}", "a row the branch locates again",
                             f"continued from {param} = {values[j]:.8g} to {stop:.8g}: no {kind} found")
    # Not found again (a fold whose branch wiggles, an NS between two coarse points): the branch
    # point itself is the start; the curve's first corrector (minimum-norm Newton on the defining
    # system) converges it onto the curve next to it (the job records where: meta start.on_curve).
    mu = np.asarray(branch["multipliers"])[i]
    return SpecialPoint(kind=kind, value=float(values[i]), x=X[i].copy(), period=period, multipliers=mu,
                        critical=complex("nan"), eigenvector=np.full(len(X[i]), np.nan),
                        monodromy=np.full((len(X[i]),) * 2, np.nan), jp=None, frequency=math.nan,
                        rotation=math.nan, turns_back=False, index=i, residual=math.nan, locate_tol=math.nan,
                        forcing_period=math.nan,
                        reason=f"not located again (continued from {param} = {values[j]:.8g} to {stop:.8g}): "
                               f"the curve starts from the branch point at {param} = {values[i]:.8g}")
