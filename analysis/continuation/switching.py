"""Branch switching at a period doubling: the period-2k branch born at a located period-doubling
point of a period-k branch (see the package docstring, "Branch switching")."""

from __future__ import annotations

from typing import Optional

import numpy as np

from ..validate import ParameterError, number, positive_finite
from .branch import PERIOD_DOUBLING, Branch, ContinuationPar, SpecialPoint, failed_branch
from .newton import GROW_SHOOT, PeriodMap, check_tangent, newton
from .palc import continue_branch

__all__ = ["switch_period_doubling"]


def switch_period_doubling(tangent, point: SpecialPoint, p_stop: float, *, p_from: Optional[float] = None,
                           h: Optional[float] = None, options: Optional[ContinuationPar] = None,
                           **option_values) -> Branch:
    """The period-2k branch born at a located period-doubling point of a period-k branch,
    continued away from it within the range between ``p_from`` and ``p_stop`` (see the package
    docstring for the method).

    ``p_from``: the other end of the range (default the PD value itself: then a 2k branch that
    exists only on the far side of the PD from p_stop is not followed, and the reason says so;
    pass the period-k branch's start to follow it there too).
    ``h``: amplitude of the first period-2k point along the critical eigenvector, state units
    (default ``1e-3 max(1, |x_pd|)``); ``options``: a :class:`ContinuationPar`, default the options
    of the branch the point was located on (``point.options``; for a point without them, the
    defaults with the point's ``forcing_period``); keyword arguments (``ds``, ``ds_max``, ... the
    fields of ContinuationPar) replace single ones, as in :func:`continuation`. The returned branch has
    ``period = 2k`` and ``origin = point``; its own period-doubling points can be switched again.
    When no genuine period-2k orbit is found the branch has ``ok = False``, ``stop_reason =
    "start"`` and a reason listing every attempt.
    """
    tangent = check_tangent(tangent)
    if not isinstance(point, SpecialPoint) or point.kind != PERIOD_DOUBLING or not point.ok:
        raise ParameterError("point", getattr(point, "kind", type(point).__name__),
                             "a located period-doubling SpecialPoint (kind 'period-doubling', ok)")
    p_stop = number("p_stop", p_stop)
    if p_stop == point.value:
        raise ParameterError("p_stop", p_stop, f"a finite number different from the PD value {point.value:g}")
    p_from = point.value if p_from is None else number("p_from", p_from)
    if (p_from - point.value) * (p_stop - point.value) > 0:
        raise ParameterError("p_from", p_from, f"a number on the other side of the PD value {point.value:g} "
                             f"from p_stop = {p_stop:g} (or equal to it)")
    if options is not None and not isinstance(options, ContinuationPar):
        raise ParameterError("options", type(options).__name__, "a ContinuationPar or None")
    # the options of the branch the point was located on (its forcing period in any case), unless
    # overridden: the 2k branch is continued like its parent
    if options is None:
        options = point.options if point.options is not None else ContinuationPar(
            forcing_period=point.forcing_period)
    o = ContinuationPar.build(options, **option_values)
    x_pd, p_pd, k = np.asarray(point.x, float), float(point.value), point.period
    d = x_pd.size
    if h is None:
        h = 1e-3 * max(1.0, float(np.linalg.norm(x_pd)))
    h = positive_finite("h", h)
    v = np.asarray(point.eigenvector, dtype=float)
    ev = PeriodMap(tangent, d, 2 * k, need_jp=True)
    n = np.append(v, 0.0)
    attempts = []
    for amp in (h, -h, 10 * h, -10 * h, 0.1 * h, -0.1 * h):
        u0 = np.append(x_pd + amp * v, p_pd)
        st, why, _, _ = newton(ev, u0, n, float(v @ x_pd) + amp, o.tol, 3 * o.max_iter, GROW_SHOOT)
        if st is None:
            attempts.append(f"h = {amp:.3g}: {why}")
            continue
        gap = float(np.linalg.norm(st.orbit[k] - st.u[:d]))
        if gap > max(1e3 * o.tol, 0.1 * abs(amp)):
            p1 = float(st.u[d])
            if st.iterations == 0:
                # at the PD itself M^2 = I, so |G_2k| = O(h^3) can pass tol with no Newton step:
                # that point is not on the 2k branch (whose p differs from p_pd by O(h^2))
                attempts.append(f"h = {amp:.3g}: already within tol at the PD itself (h too small to "
                                "resolve the branch)")
                continue
            if (p1 - p_from) * (p1 - p_stop) >= 0:
                attempts.append(f"h = {amp:.3g}: the period-{2 * k} orbit lies at p = {p1:.10g}, not inside "
                                f"the range ({min(p_from, p_stop):g}, {max(p_from, p_stop):g}]")
                continue
            away = st.u - np.append(x_pd, p_pd)
            return continue_branch(ev, st, p_from, p_stop, o, origin=point, orient=away / np.linalg.norm(away))
        attempts.append(f"h = {amp:.3g}: converged to the period-{k} orbit (|P^k(x) - x| = {gap:.3g})")
    return failed_branch(d, 2 * k, ev.calls, o, "no period-%d orbit found near the period doubling at "
                          "p = %.10g: %s" % (2 * k, p_pd, "; ".join(attempts)), origin=point)
