"""Detection and location of the special points of a branch: the test functions (fold
``det(M - I)``, period doubling ``det(M + I)``, Neimark-Sacker ``prod (mu_i mu_j - 1)``, the turn
of ``dp/ds``), their sign changes between consecutive points, Brent location along the chord
arclength, and the merging of fold clusters (see the package docstring for every definition)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.optimize import brentq

from .branch import BRANCH_POINT, FOLD, NEIMARK_SACKER, PERIOD_DOUBLING, ContinuationPar, SpecialPoint
from .newton import GROW_CORRECT, BranchState, PeriodMap, newton, null_tangent

__all__ = []


def ns_test(mu):
    """(value, critical factor magnitude, (i, j)): sign(prod_{i<j}(mu_i mu_j - 1)) * min |.|."""
    d = mu.size
    if d < 2:
        return math.nan, math.inf, None
    iu = np.triu_indices(d, 1)
    f = (mu[:, None] * mu[None, :])[iu] - 1.0
    a = np.abs(f)
    j = int(np.argmin(a))
    if a[j] == 0.0:
        return 0.0, 0.0, (int(iu[0][j]), int(iu[1][j]))
    s = np.prod(f / a)
    return float(np.sign(s.real)) * float(a[j]), float(a[j]), (int(iu[0][j]), int(iu[1][j]))


def bifurcation_functions(st: BranchState):
    d = st.M.shape[0]
    I = np.eye(d)
    return {FOLD: float(np.linalg.det(st.M - I)), PERIOD_DOUBLING: float(np.linalg.det(st.M + I)),
            NEIMARK_SACKER: ns_test(st.mu)[0], "tp": float(st.t[d])}


def is_complex(z) -> bool:
    return abs(z.imag) > 1e-8 * max(1.0, abs(z))


def eigvec(M, mu_c, real: bool):
    w, V = np.linalg.eig(M)
    v = V[:, int(np.argmin(np.abs(w - mu_c)))]
    if real:
        v = v.real
    v = v / np.linalg.norm(v)
    j = int(np.argmax(np.abs(v)))
    if real and v[j] < 0:
        v = -v
    return v


class Tracer:
    """The continuation's shared state: the map, options and counters."""

    def __init__(self, ev: PeriodMap, opts: ContinuationPar):
        self.ev, self.o = ev, opts
        self.d = ev.d

    # -- one corrected point on the branch at chord arclength sigma from point a
    def correct_at(self, a: BranchState, sigma, guess):
        n = a.t
        st, reason, _, _ = newton(self.ev, guess, n, float(n @ a.u) + sigma, self.o.tol,
                                   self.o.max_iter, GROW_CORRECT)
        if st is None:
            raise LocateFailed(reason)
        st.t = null_tangent(st, a.t)
        return st

    def land(self, a: BranchState, b: BranchState, value):
        """The branch point at p = value between a and b (fixed-p Newton from the interpolation)."""
        d = self.d
        pa, pb = a.u[d], b.u[d]
        w = (value - pa) / (pb - pa) if pb != pa else 1.0
        guess = a.u + w * (b.u - a.u)
        guess[d] = value
        n = np.zeros(d + 1)
        n[d] = 1.0
        st, reason, _, _ = newton(self.ev, guess, n, value, self.o.tol, self.o.max_iter, GROW_CORRECT)
        if st is not None:
            st.u[d] = value
            st.t = null_tangent(st, a.t)
        return st, reason

    # -- locate the zero of fn along the branch between a and b
    def locate(self, a: BranchState, b: BranchState, fn):
        sb = float(a.t @ (b.u - a.u))
        known = {0.0: a, sb: b}

        def at(s):
            if s in known:
                return known[s]
            keys = sorted(known)
            lo = max([k for k in keys if k <= s], default=keys[0])
            hi = min([k for k in keys if k >= s], default=keys[-1])
            w = (s - lo) / (hi - lo) if hi > lo else 0.0
            guess = known[lo].u + w * (known[hi].u - known[lo].u)
            st = self.correct_at(a, s, guess)
            known[s] = st
            return st

        s_star = brentq(lambda s: fn(at(s)), 0.0, sb, xtol=0.5 * self.o.locate_tol,
                        rtol=4 * np.finfo(float).eps, maxiter=200)
        return at(s_star)

    def special(self, kind, st: BranchState, index, turns_back, reason=""):
        d, k = self.d, self.ev.k
        mu = st.mu
        freq = rot = math.nan
        if kind == NEIMARK_SACKER:
            i, j = ns_test(mu)[2]
            crit = mu[i] if mu[i].imag > 0 else mu[j]
            rot = float(np.angle(crit)) / (2 * math.pi)
            freq = rot / (k * self.o.forcing_period)
            vec = eigvec(st.M, crit, real=False)
        else:
            target = -1.0 if kind == PERIOD_DOUBLING else 1.0
            crit = mu[int(np.argmin(np.abs(mu - target)))]
            vec = eigvec(st.M, crit, real=not is_complex(crit))
        return SpecialPoint(kind, float(st.u[d]), st.u[:d].copy(), k, mu.copy(), complex(crit), vec,
                            st.M, st.Jp, freq, rot, bool(turns_back), index, st.residual,
                            self.o.locate_tol, self.o.forcing_period, reason=reason,
                            options=self.o)

    def failed_special(self, kind, a, b, fa, fb, index, turns_back, why):
        w = fa / (fa - fb) if fa != fb else 0.5
        u = a.u + w * (b.u - a.u)
        near = a if w < 0.5 else b
        fake = BranchState.__new__(BranchState)
        fake.u, fake.M, fake.Jp, fake.mu, fake.residual = u, near.M, near.Jp, near.mu, math.nan
        return self.special(kind, fake, index, turns_back, reason=f"location failed: {why}")


class LocateFailed(Exception):
    pass


def detect_between(tr: Tracer, a: BranchState, b: BranchState, index: int, last_ns):
    """Special points between consecutive branch points a, b (in branch order); updates the last
    definite NS sign `last_ns` (a one-element list)."""
    o = tr.o
    ta, tb = bifurcation_functions(a), bifurcation_functions(b)
    turns = ta["tp"] * tb["tp"] < 0
    found = []   # (sigma, SpecialPoint)

    def sigma_of(sp):
        return float(a.t @ (np.append(sp.x, sp.value) - a.u))

    def run(kind, fn, fa, fb, turns_back, keep=None):
        try:
            st = tr.locate(a, b, fn)
        except (LocateFailed, ValueError, RuntimeError) as e:
            sp = tr.failed_special(kind, a, b, fa, fb, index, turns_back, str(e))
            found.append((sigma_of(sp), sp))
            return
        if keep is not None and not keep(st):
            return
        sp = tr.special(kind, st, index, turns_back)
        found.append((sigma_of(sp), sp))

    # fold / branch point: det(M - I) sign change, or a turn of dp/ds alone
    if ta[FOLD] * tb[FOLD] < 0:
        run(FOLD if turns else BRANCH_POINT, lambda s: bifurcation_functions(s)[FOLD], ta[FOLD], tb[FOLD], turns)
    elif turns:
        run(FOLD, lambda s: float(s.t[tr.d]), ta["tp"], tb["tp"], True)
    # period doubling
    if ta[PERIOD_DOUBLING] * tb[PERIOD_DOUBLING] < 0:
        run(PERIOD_DOUBLING, lambda s: bifurcation_functions(s)[PERIOD_DOUBLING], ta[PERIOD_DOUBLING],
            tb[PERIOD_DOUBLING], turns)
    # Neimark-Sacker: signs only where no multiplier product sits within circle_tol of 1
    nb, gap_b, _ = ns_test(b.mu)
    if b.mu.size >= 2 and gap_b > o.circle_tol:
        sb = math.copysign(1.0, nb)
        if last_ns[0] is not None and sb != last_ns[0]:
            na = ta[NEIMARK_SACKER]

            def genuine(st):
                i, j = ns_test(st.mu)[2]
                return is_complex(st.mu[i]) and is_complex(st.mu[j])

            if na * nb < 0:
                run(NEIMARK_SACKER, lambda s: ns_test(s.mu)[0], na, nb, turns, keep=genuine)
            elif genuine(a):   # a sits on the circle within circle_tol: a is the point
                sp = tr.special(NEIMARK_SACKER, a, index, turns)
                found.append((0.0, sp))
        last_ns[0] = sb
    found.sort(key=lambda e: e[0])
    return [sp for _, sp in found]


def merge_folds(special, tol):
    """Runs of consecutive folds (nothing else between) whose values lie within tol of their
    neighbours are one turn of the branch wiggled by a non-smooth map: an odd run is one fold at
    its outermost value, an even run no turn at all (see "Fold clusters")."""
    if tol <= 0:
        return tuple(special), ()
    out, notes, run = [], [], []

    def flush():
        if not run:
            return
        if len(run) == 1:
            out.append(run[0])
        elif len(run) % 2:
            # the first detection is a maximum of p when the second lies below it (and a minimum
            # otherwise); the branch's net turn is the outermost extremum of that kind
            vals = [sp.value for sp in run]
            pick = (max if run[1].value < run[0].value else min)(run, key=lambda sp: sp.value)
            out.append(dataclasses.replace(pick, merged=len(run)))
            notes.append(f"{len(run)} fold detections within {max(vals) - min(vals):.3g} of each other "
                         f"(at {min(vals):.10g}..{max(vals):.10g}) merged into one fold at {pick.value:.10g}")
        else:
            vals = [sp.value for sp in run]
            notes.append(f"{len(run)} fold detections within {max(vals) - min(vals):.3g} of each other "
                         f"(at {min(vals):.10g}..{max(vals):.10g}) dropped: the branch wiggles there but "
                         "does not turn back")
        run.clear()

    for sp in special:
        if sp.kind == FOLD and sp.ok and (not run or abs(sp.value - run[-1].value) <= tol):
            run.append(sp)
            continue
        flush()
        if sp.kind == FOLD and sp.ok:
            run.append(sp)
        else:
            out.append(sp)
    flush()
    return tuple(out), tuple(notes)
