"""Pseudo-arclength continuation (PALC) of the fixed points of ``P^k`` in one parameter: the
predictor-corrector loop with step control, range ends and the merge test of switched branches
(:func:`continue_branch`), and :func:`continuation` (see the package docstring)."""

from __future__ import annotations

import math
from typing import Optional

import numpy as np

from ..validate import ParameterError, integer, number
from .branch import BRANCH_POINT, FOLD, Branch, ContinuationPar, failed_branch
from .detection import Tracer, detect_between, merge_folds, ns_test
from .newton import (GROW_CORRECT, GROW_SHOOT, BranchState, PeriodMap, check_state, check_tangent, newton,
                     null_tangent)

__all__ = ["continuation"]

COS_MAX_TURN = 0.5     # cos(60 deg): largest tangent turn accepted within one step


def continue_branch(ev: PeriodMap, start: BranchState, p0, p_stop, opts: ContinuationPar, origin=None,
                    orient=None) -> Branch:
    """The PALC loop from a converged start inside the closed range between p0 and p_stop (see
    the package docstring); the first tangent points along orient (default: towards p_stop)."""
    o = opts
    d = ev.d
    tr = Tracer(ev, o)
    direction = 1.0 if p_stop > p0 else -1.0
    if orient is None:
        orient = np.zeros(d + 1)
        orient[d] = direction
    start.t = null_tangent(start, orient)
    pts = [start]
    special = []
    last_ns = [None]
    if d >= 2:
        n0, gap0, _ = ns_test(start.mu)
        if gap0 > o.circle_tol:
            last_ns[0] = math.copysign(1.0, n0)
    ds = o.ds
    rejected = 0
    stop, reason = "max_steps", ""
    # a switched branch: its distance from being period k (|P^k(x) - x|, k = half its period)
    half = ev.k // 2 if origin is not None else 0
    gap_start = float(np.linalg.norm(start.orbit[half] - start.u[:d])) if half else 0.0
    grown, gap_max = False, gap_start
    last_failure, last_diverged = "", False
    while len(pts) - 1 < o.max_steps:
        a = pts[-1]
        u_pred = a.u + ds * a.t
        st, why, _, diverged = newton(ev, u_pred, a.t, float(a.t @ u_pred), o.tol, o.max_iter,
                                       GROW_CORRECT)
        if st is not None:
            jump = float(np.linalg.norm(st.u - u_pred))
            if jump > ds:
                st, why = None, (f"the corrector moved {jump:.3g} > ds = {ds:.3g} from the predictor "
                                 "(a jump to another branch)")
            else:
                st.t = null_tangent(st, a.t)
                if float(st.t @ a.t) < COS_MAX_TURN:
                    st, why = None, "the branch tangent turned by more than 60 degrees in one step"
        end = None
        if st is not None:
            pn = st.u[d]
            if (pn - p_stop) * direction >= 0:
                end = ("p_stop", p_stop)
            elif (pn - p0) * direction < 0:
                end = ("p0", p0)
            if end is not None:
                st, why = tr.land(a, st, end[1])
                diverged = False
        if st is None:
            rejected += 1
            last_failure, last_diverged = why, diverged
            ds *= 0.5
            if ds < o.ds_min:
                stop = "diverged" if diverged else "ds_min"
                reason = (f"the step size fell below ds_min = {o.ds_min:.3g} at p = {a.u[d]:.10g} "
                          f"after {len(pts) - 1} steps; last failure: {last_failure}")
                break
            continue
        pts.append(st)
        crossed = False
        if o.detect:
            new = detect_between(tr, a, st, len(pts) - 2, last_ns)
            crossed = any(sp.kind in (BRANCH_POINT, FOLD) for sp in new)
            special.extend(new)
        if end is not None:
            stop = end[0]
            break
        if half:
            gap = float(np.linalg.norm(st.orbit[half] - st.u[:d]))
            gap_max = max(gap_max, gap)
            grown = grown or gap > 2 * gap_start
            if grown and (gap <= gap_start or (crossed and gap < 0.1 * gap_max)):
                stop = "merged"
                # the fold / branch point of this last step is the period doubling itself (the 2k
                # branch meets the k one there), not a bifurcation of the 2k orbits
                special = [sp for sp in special if sp.index != len(pts) - 2 or sp.kind not in (FOLD, BRANCH_POINT)]
                notes_merged = (f"the period-{ev.k} orbit merged back into a period-{half} orbit near p = "
                                f"{st.u[d]:.10g} (|P^{half}(x) - x| = {gap:.3g}, as small as at its start): a "
                                "period doubling of that orbit there")
                break
        if st.iterations <= 2:
            ds = min(1.5 * ds, o.ds_max)
        elif st.iterations >= 5:
            ds = max(0.6 * ds, o.ds_min)
    special, notes = merge_folds(special, o.fold_merge)
    if stop == "merged":
        notes = notes + (notes_merged,)
    U = np.array([s.u for s in pts])
    mus = np.array([s.mu for s in pts])
    return Branch(values=U[:, d].copy(), x=U[:, :d].copy(), multipliers=mus,
                  stable=np.all(np.abs(mus) < 1.0, axis=1), residual=np.array([s.residual for s in pts]),
                  iterations=np.array([s.iterations for s in pts], dtype=np.int64),
                  monodromy=np.array([s.M for s in pts]), tangents=np.array([s.t for s in pts]),
                  period=ev.k, special=tuple(special), stop_reason=stop, tangent_calls=ev.calls,
                  rejected=rejected, forcing_period=o.forcing_period, origin=origin, reason=reason,
                  notes=notes, options=o)


def continuation(tangent, x0, p0: float, p_stop: float, *, period: int = 1,
                 options: Optional[ContinuationPar] = None, **option_values) -> Branch:
    """Pseudo-arclength continuation of the period-k orbits (fixed points of ``P^k``) in one
    parameter, from ``(x0, p0)`` towards ``p_stop``, with detection and location of folds,
    period doublings and Neimark-Sacker points (see the package docstring for every definition).

    ``tangent``: a model with the method ``tangent(x, p) -> (y, Jx, Jp)`` (:mod:`analysis.protocol`)
    or that callable itself. ``options``: a :class:`ContinuationPar` (default: its defaults); the
    keyword arguments ``ds``, ``ds_min``, ``ds_max``, ``max_steps``, ``tol``, ``max_iter``,
    ``forcing_period``, ``locate_tol``, ``circle_tol``, ``detect``, ``fold_merge`` (its fields,
    documented there) replace single options: ``continuation(f, x0, 0, 1, ds_max=0.02)`` is
    ``continuation(f, x0, 0, 1, options=ContinuationPar(ds_max=0.02))``. The branch keeps them as
    ``branch.options``.

    The start is first converged by Newton at fixed ``p0`` (up to ``3 max_iter`` iterations; a
    start that does not converge gives ``ok = False``, ``stop_reason = "start"`` and the reason).

    Stops at: ``"p_stop"`` (last value exactly p_stop), ``"p0"`` (the branch turned back and left the
    range through p0's side: last value exactly p0), ``"max_steps"`` (all ok), ``"merged"`` (a
    switched branch only, see the package docstring; ok), ``"ds_min"`` (the
    step size fell below ds_min: ``ok`` False) or ``"diverged"`` (the last failures were a diverged
    map: ``ok`` False); the points computed so far are kept in every case.
    """
    tangent = check_tangent(tangent)
    x0 = check_state("x0", x0)
    p0 = number("p0", p0)
    p_stop = number("p_stop", p_stop)
    if p_stop == p0:
        raise ParameterError("p_stop", p_stop, f"a finite number different from p0 = {p0:g}")
    period = integer("period", period, 1)
    if options is not None and not isinstance(options, ContinuationPar):
        raise ParameterError("options", type(options).__name__, "a ContinuationPar or None")
    o = ContinuationPar.build(options, **option_values)
    d = x0.size
    ev = PeriodMap(tangent, d, period, need_jp=True)
    n = np.zeros(d + 1)
    n[d] = 1.0
    st, why, _, _ = newton(ev, np.append(x0, p0), n, p0, o.tol, 3 * o.max_iter, GROW_SHOOT)
    if st is None:
        return failed_branch(d, period, ev.calls, o, f"the starting point did not converge at p0 = "
                             f"{p0:.10g}: {why}")
    st.u[d] = p0
    return continue_branch(ev, st, p0, p_stop, o)
