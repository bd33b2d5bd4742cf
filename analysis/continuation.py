"""Periodic orbits of maps: Newton shooting, Floquet multipliers, pseudo-arclength continuation,
bifurcation detection and branch switching at period doubling (engine-agnostic: numpy + scipy).

A periodically forced system sampled once per forcing period is a map ``P: x_j -> x_{j+1}``; its
period-k orbits are the fixed points of ``P^k``. There is no phase condition and no trivial
multiplier: the stability of a fixed point of ``P^k`` is read from the eigenvalues (Floquet
multipliers ``mu``) of the monodromy ``M = D(P^k)``. Vocabulary of AUTO-07p (fixed points of maps
with labelled LP / PD / NS points) and BifurcationKit.jl (``continuation(prob, PALC(), opts)`` ->
a branch with stability and special points).

Protocol
--------
A parameter-dependent map is a callable ``tangent(x, p) -> (y, Jx, Jp)``: ONE application of the
map at the parameter value ``p`` (a float) to the state ``x`` (shape ``(d,)``), returning

* ``y  = P(x; p)``, shape ``(d,)``;
* ``Jx = D_x P(x; p)``, shape ``(d, d)``;
* ``Jp = D_p P(x; p)``, shape ``(d,)``, or ``None`` when not available (:func:`shoot` works
  without it; :func:`continuation` and :func:`switch_period_doubling` need it and raise a
  :class:`~analysis.validate.ParameterError` naming ``tangent`` when it is ``None``).

For a period-k orbit the module composes k applications by the chain rule: ``M = J_k ... J_1``
and ``D_p P^k = sum_i J_k ... J_{i+1} Jp_i`` (accumulated as ``Jp <- J_i Jp + Jp_i``). Each
evaluation of ``P^k`` therefore costs exactly k calls of ``tangent``; this module never calls
``tangent`` for anything else. ``tangent`` signals a diverged map application either by returning
non-finite values or by raising a ``RuntimeError`` (the engine's ``DivergenceError`` is one) or an
``ArithmeticError``; both end the Newton iteration at hand with a "divergence" reason, never with an
uncaught exception. Shapes that do not match are a ParameterError naming ``tangent``.

Cost (the car's map costs one batched simulation of one forcing period per call): every Newton
iteration evaluates ``P^k`` once at the current iterate and uses the Jacobians of that same
evaluation for its linear solve; the iteration stops as soon as that evaluation shows
``|G| <= tol``, and the Jacobians of that last evaluation ARE the monodromy, ``D_p P^k``, the
multipliers and the next branch tangent of the accepted point -- nothing is re-evaluated. A branch
point costs (corrector iterations + 1) evaluations: typically 3 (two Newton updates from the tangent
predictor, then the evaluation that confirms ``|G| <= tol``), i.e. about 3k calls, plus the
evaluations spent on rejected steps and on locating special points (each trial point of a location
costs one corrector, 1-3 evaluations; a location takes some 5-10 trials). Every result records its
``tangent_calls``.

Definitions and tolerances
--------------------------
* ``G(x; p) = P^k(x; p) - x``; a point is converged when ``|G| <= tol`` (Euclidean norm, ABSOLUTE,
  in the state's units). ``residual`` is ``|G|`` at the returned point, from the evaluation whose
  Jacobians are reported.
* Pseudo-arclength (PALC): the branch is a curve ``u(s) = (x(s), p(s))`` in R^(d+1); ``ds``,
  ``ds_min``, ``ds_max`` and ``locate_tol`` are lengths in that space with the plain Euclidean norm
  (state units and parameter units mixed unweighted: scale the state or the parameter when their
  magnitudes differ by orders of magnitude). The tangent ``t`` is the unit null vector of
  ``[G_x, G_p] = [M - I, D_p P^k]`` (d x (d+1), by SVD), oriented along the previous tangent (at
  the start: ``sign(t_p) = sign(p_stop - p0)``). Predictor ``u + ds t``; corrector: Newton on
  ``G(u) = 0, t . (u - u_pred) = 0``. A corrector that fails (no convergence in ``max_iter``,
  residual growth by 100, divergence, singular bordered matrix), moves farther than ``ds`` from the
  predictor (a jump to another branch) or turns the tangent by more than 60 degrees is rejected and
  ``ds`` is halved; convergence in <= 2 Newton iterations grows ``ds`` by 1.5, >= 5 shrinks it by
  0.6, always within ``[ds_min, ds_max]``.
* The parameter range is the closed interval between ``p0`` and ``p_stop``: when a step leaves it
  the point is replaced by the solution exactly at the boundary (Newton at fixed p from the
  interpolated state), so the last value is exactly ``p_stop`` (or exactly ``p0`` when the branch
  turned back at a fold and left through the start's side).
* Test functions (evaluated at every branch point from its own monodromy):
  fold ``det(M - I)``; period doubling ``det(M + I)``; Neimark-Sacker the bialternate-type product
  ``prod_{i<j} (mu_i mu_j - 1)``, used as ``sign(product) * min_{i<j} |mu_i mu_j - 1|`` (same sign
  and zero set, no overflow). A sign change between consecutive points is a detection. NS signs are
  taken only where ``min |mu_i mu_j - 1| > circle_tol`` (a conservative system, whose multipliers
  sit on the unit circle up to rounding, gives no NS noise); a located NS whose critical pair is
  real (``mu_i mu_j = 1``: a neutral saddle) is not reported. A ``det(M - I)`` sign change where
  ``dp/ds = t_p`` also changes sign is a fold (the branch turns back in the parameter); without
  the turn it is a branch point (transcritical/pitchfork crossing), kind ``"branch-point"``. A turn
  of ``t_p`` without a determinant sign change is still reported as a fold, located on ``t_p``.
* Location: Brent's method (scipy ``brentq``) on the test function along the branch between the two
  bracketing points, parametrised by the chord arclength ``sigma = t_a . (u - u_a)`` from the first
  one; each trial value of sigma is corrected back onto the branch (Newton on ``G = 0,
  t_a . (u - u_a) = sigma``). The bracket is shrunk to ``locate_tol / 2`` in sigma; since the
  branch tangent is a unit vector turning by less than 60 degrees within a step, the located
  parameter value (and state) is within ``locate_tol`` (ABSOLUTE, parameter units) of the zero of
  the test function of the map as given -- the accuracy of the map and its Jacobian comes on top.
* Fold clusters (``fold_merge`` > 0): a map that is only piecewise smooth -- the car's RK4 period map
  has kinks where a damper or tyre switches within a step -- makes a branch wiggle in the
  parameter at the level of those kinks, which matters only where the branch is nearly parallel
  to the state axes, i.e. at a fold: one turn is then detected as three (or five) folds a few 1e-6
  apart. Consecutive folds (with no other special point between them) whose values lie within
  ``fold_merge`` (absolute, parameter units) of their neighbours are one cluster: an odd cluster is
  one fold at its outermost value (``merged`` = the count), an even one no turn at all (dropped).
  Each merge is a sentence in ``Branch.notes``. 0 (the default) merges nothing.
* NS torus frequency: ``arg(mu) / (2 pi k forcing_period)`` with ``mu`` the critical multiplier in
  the upper half plane, ``forcing_period`` the physical duration of ONE map application and k the
  orbit period: Hz when ``forcing_period`` is in seconds. ``rotation = arg(mu) / (2 pi)`` is the
  rotation number per application of ``P^k``.
* Branch switching at a period doubling (:func:`switch_period_doubling`): v is the real unit
  eigenvector of the ``mu = -1`` multiplier at the located point (``M_k v = -v``, so ``v`` spans the
  kernel of ``M_k^2 - I``: the period-2k branch leaves the period-k branch, as fixed points of
  ``P^2k``, in the direction ``(v, 0)``). Instead of guessing the side and parameter offset, the first
  period-2k point is found at a prescribed amplitude ``h`` along v: Newton on
  ``G_2k(x, p) = 0, v . (x - x_pd) = h`` from ``(x_pd + h v, p_pd)``; the parameter comes out on the
  side where the 2k orbit exists (``p - p_pd ~ h^2`` for a generic PD). Amplitudes ``h, -h, 10h,
  -10h, h/10, -h/10`` are tried in turn; a solution counts only when it is a genuine period-2k orbit:
  ``|P^k(x) - x| > max(1e3 tol, |h| / 10)`` (a period-k orbit has 0). The branch from there is an
  ordinary continuation with period 2k, going away from the period doubling (its first tangent has
  a positive component along ``u - u_pd``) on whichever side of ``p_pd`` the 2k orbits exist, within
  the range between ``p_from`` (default ``p_pd``) and ``p_stop``; its period-doubling points can be
  switched again (a cascade). A period-2k branch that shrinks back onto a period-k orbit (at a second
  period doubling of that orbit: a period-2k "bubble") stops there with ``stop_reason = "merged"``
  once ``|P^k(x) - x|``, after growing beyond twice its value at the start, is back below it, or is
  below a tenth of its largest value with a fold or branch point in the last step (at a period
  doubling the 2k branch meets the period-k one tangentially to p = const, a fold of the 2k branch,
  or crosses it): beyond it the branch would only go round the same orbits again or retrace the
  period-k branch as fixed points of ``P^2k``. A note says where.

Results use the project's vocabulary: ``ok``, ``reason`` (empty when ok) and ``units``. Invalid
arguments raise :class:`~analysis.validate.ParameterError` naming the argument and its allowed
range; numerical failure (no convergence, divergence, singular Jacobian) is ``ok = False`` with a
``reason`` -- never a last iterate presented as converged.
"""

from __future__ import annotations

import math
import dataclasses
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np
from scipy.optimize import brentq

from .validate import ParameterError, integer, number, positive_finite

__all__ = [
    "FOLD", "PERIOD_DOUBLING", "NEIMARK_SACKER", "BRANCH_POINT", "STOP_REASONS",
    "FixedPoint", "SpecialPoint", "Branch",
    "floquet", "shoot", "continuation", "switch_period_doubling",
]

FOLD, PERIOD_DOUBLING, NEIMARK_SACKER, BRANCH_POINT = ("fold", "period-doubling", "neimark-sacker",
                                                       "branch-point")

#: the stop reasons of a Branch: range end reached at p_stop, range left through p0's side after a
#: turn, step budget used up, a switched period-2k branch merged back into a period-k orbit (at
#: another period doubling), step-size floor, divergence of the map, start not converged.
STOP_REASONS = ("p_stop", "p0", "max_steps", "merged", "ds_min", "diverged", "start")

UNITS = ("p, value, values: the parameter's units; x, residual, h: the state's units; multipliers, "
         "critical, rotation (cycles per application of P^k): dimensionless; frequency: cycles per unit "
         "of forcing_period (Hz when forcing_period is in s); ds, locate_tol: Euclidean length in (x, p)")

_COND_MAX = 1e14        # a Newton matrix with a larger condition number counts as singular
_GROW_SHOOT = 1e6       # shoot: residual growth that counts as divergence
_GROW_CORRECT = 1e2     # corrector: residual growth that rejects the step
_COS_MAX_TURN = 0.5     # cos(60 deg): largest tangent turn accepted within one step


# --------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class FixedPoint:
    """Result of :func:`shoot`: a fixed point of ``P^k`` (a period-k orbit) and its stability.

    x (d,), p: the point (on failure: the last Newton iterate, NOT a solution; check ``ok``);
    period: k; residual: ``|P^k(x) - x|`` at x (state units); iterations: Newton updates made;
    monodromy (d, d): ``D(P^k)`` at x; jp (d,): ``D_p P^k`` at x (None if tangent gave none);
    multipliers (d,): eigenvalues of the monodromy, complex, by modulus descending; orbit (k, d):
    x, P(x), ..., P^{k-1}(x); tangent_calls: calls of ``tangent`` spent; tol: the tolerance used.
    ``stable``: ok and all ``|mu| < 1``.
    """

    x: np.ndarray
    p: float
    period: int
    residual: float
    iterations: int
    monodromy: np.ndarray
    multipliers: np.ndarray
    jp: Optional[np.ndarray]
    orbit: np.ndarray
    tangent_calls: int
    tol: float
    reason: str = ""
    units: str = UNITS

    @property
    def ok(self) -> bool:
        return self.reason == ""

    @property
    def stable(self) -> bool:
        return self.ok and bool(np.all(np.abs(self.multipliers) < 1.0))


@dataclass(frozen=True)
class SpecialPoint:
    """A located bifurcation point of a branch.

    kind: "fold", "period-doubling", "neimark-sacker" or "branch-point"; value: the parameter;
    x (d,): the state; period: k of the branch; multipliers (d,) at the located point (modulus
    descending); critical: the critical multiplier (closest to +1 for folds and branch points,
    to -1 for period doubling, the upper-half-plane one of the pair for NS); eigenvector (d,): its
    unit eigenvector of the monodromy (real for real multipliers, largest component positive);
    monodromy (d, d) and jp (d,) at the point; frequency: NS torus frequency
    ``arg(mu) / (2 pi k forcing_period)`` (NaN for the other kinds); rotation: ``arg(mu) / (2 pi)``
    per application of P^k (NaN except NS); turns_back: the branch turns back in the parameter
    (``dp/ds`` changes sign) across the point; index: the point lies between ``values[index]`` and
    ``values[index + 1]`` of its branch; residual: ``|G|`` at x; locate_tol: the absolute parameter
    tolerance of the location; ok / reason: False with the reason when the location failed (then
    value and x are linear interpolations of the test function between the bracketing points);
    merged: how many fold detections within ``fold_merge`` of each other this fold stands for (1
    unless a non-smooth map made the branch wiggle at a fold; see "Fold clusters").
    """

    kind: str
    value: float
    x: np.ndarray
    period: int
    multipliers: np.ndarray
    critical: complex
    eigenvector: np.ndarray
    monodromy: np.ndarray
    jp: Optional[np.ndarray]
    frequency: float
    rotation: float
    turns_back: bool
    index: int
    residual: float
    locate_tol: float
    forcing_period: float
    reason: str = ""
    merged: int = 1
    units: str = UNITS

    @property
    def ok(self) -> bool:
        return self.reason == ""


@dataclass(frozen=True)
class Branch:
    """Result of :func:`continuation` / :func:`switch_period_doubling`: a branch of period-k orbits.

    values (n,): the parameter at each point; x (n, d): the states; multipliers (n, d) complex by
    modulus descending; stable (n,) bool (all ``|mu| < 1``); residual (n,): ``|G|`` of each point;
    iterations (n,): corrector iterations of each point; monodromy (n, d, d); tangents (n, d + 1):
    the unit branch tangents ``(dx/ds, dp/ds)``; period: k; special: the located bifurcation points
    in branch order; stop_reason: one of :data:`STOP_REASONS`; reason: empty when ok (stopped at
    p_stop, at p0's side or at max_steps), else why the branch ended (step floor, divergence, start
    not converged); tangent_calls: all calls of ``tangent`` spent, including rejected steps and
    locations; rejected: steps rejected (and retried with half the step); forcing_period: the
    duration of one map application; origin: the SpecialPoint a switched branch started from;
    notes: what the branch's detection merged or dropped (fold clusters), as sentences.
    ``reached_end``: the branch ended at a range boundary (p_stop or p0).
    """

    values: np.ndarray
    x: np.ndarray
    multipliers: np.ndarray
    stable: np.ndarray
    residual: np.ndarray
    iterations: np.ndarray
    monodromy: np.ndarray
    tangents: np.ndarray
    period: int
    special: tuple
    stop_reason: str
    tangent_calls: int
    rejected: int
    forcing_period: float
    origin: Optional[SpecialPoint] = None
    reason: str = ""
    notes: tuple = ()
    units: str = UNITS

    @property
    def ok(self) -> bool:
        return self.reason == ""

    @property
    def reached_end(self) -> bool:
        return self.stop_reason in ("p_stop", "p0")

    def special_of(self, kind: str) -> list:
        """The special points of one kind, in branch order."""
        return [s for s in self.special if s.kind == kind]


# --------------------------------------------------------------------------
# the map P^k and its Jacobians, with a call counter
# --------------------------------------------------------------------------
class _Diverged(Exception):
    pass


class _Map:
    """P^k at (x, p) from k calls of ``tangent``: (y, M, Jp, orbit); counts the calls."""

    def __init__(self, tangent, d: int, period: int, *, need_jp: bool):
        self.tangent, self.d, self.k, self.need_jp = tangent, d, period, need_jp
        self.calls = 0

    def _allowed(self) -> str:
        d = self.d
        return (f"a callable tangent(x, p) -> (y, Jx, Jp) with y of shape ({d},), Jx of shape ({d}, {d}) "
                f"and Jp of shape ({d},)" + ("" if self.need_jp else " or None"))

    def __call__(self, x, p):
        d = self.d
        X = np.array(x, dtype=float)
        M = np.eye(d)
        Jp = np.zeros(d)
        orbit = np.empty((self.k, d))
        for i in range(self.k):
            orbit[i] = X
            self.calls += 1
            try:
                with np.errstate(over="ignore", invalid="ignore"):
                    out = self.tangent(X.copy(), float(p))
            except (RuntimeError, ArithmeticError) as e:
                raise _Diverged(f"tangent raised {type(e).__name__} at p = {p:.10g} "
                                f"(application {i + 1} of {self.k}): {e}") from None
            try:
                y, jx, jp = out
            except (TypeError, ValueError):
                raise ParameterError("tangent", type(out).__name__, self._allowed(),
                                     "it must return a 3-tuple (y, Jx, Jp)") from None
            try:
                y = np.asarray(y, dtype=float)
                jx = np.asarray(jx, dtype=float)
                jp = None if jp is None else np.asarray(jp, dtype=float)
            except (TypeError, ValueError):
                raise ParameterError("tangent", "non-numeric output", self._allowed()) from None
            if y.size != d or jx.size != d * d or (jp is not None and jp.size != d):
                raise ParameterError("tangent", f"y {y.shape}, Jx {jx.shape}, Jp "
                                     f"{None if jp is None else jp.shape}", self._allowed())
            if jp is None and self.need_jp:
                raise ParameterError("tangent", "Jp = None", self._allowed(),
                                     "continuation needs D_p P")
            y, jx = y.reshape(d), jx.reshape(d, d)
            with np.errstate(over="ignore", invalid="ignore"):
                if jp is None or Jp is None:
                    Jp = None
                else:
                    Jp = jx @ Jp + jp.reshape(d)
                M = jx @ M
            if not (np.all(np.isfinite(y)) and np.all(np.isfinite(M))
                    and (Jp is None or np.all(np.isfinite(Jp)))):
                raise _Diverged(f"the map returned non-finite values at p = {p:.10g} (application "
                                f"{i + 1} of {self.k}): divergence")
            X = y
        return X, M, Jp, orbit


class _State:
    """A converged point of a branch: u = (x, p), its Jacobians, multipliers, tangent."""

    __slots__ = ("u", "M", "Jp", "mu", "orbit", "residual", "iterations", "t")

    def __init__(self, u, M, Jp, orbit, residual, iterations):
        self.u, self.M, self.Jp, self.orbit = u, M, Jp, orbit
        self.mu = floquet(M)
        self.residual, self.iterations = residual, iterations
        self.t = None


def _newton(ev: _Map, u0, n, c, tol, max_iter, grow):
    """Newton on G(u) = P^k(x; p) - x = 0 with the linear side condition n . u = c (u = (x, p)).

    Returns (state, reason, last, diverged): state is a _State when |G| <= tol at an evaluated point
    (reason ""); otherwise None with the reason, `last` = (u, M, Jp, orbit, residual, iterations) of
    the last evaluated iterate (None if none) and diverged True when the map diverged."""
    d = ev.d
    u = np.array(u0, dtype=float)
    I = np.eye(d)
    r0 = None
    last = None
    for it in range(max_iter + 1):
        try:
            y, M, Jp, orbit = ev(u[:d], u[d])
        except _Diverged as e:
            return None, f"{e} (Newton iteration {it})", last, True
        G = y - u[:d]
        r = float(np.linalg.norm(G))
        last = (u.copy(), M, Jp, orbit, r, it)
        if r <= tol:
            return _State(u, M, Jp, orbit, r, it), "", last, False
        if it == max_iter:
            return None, (f"Newton did not converge in {max_iter} iterations: residual |P^k(x) - x| = "
                          f"{r:.3g} > tol = {tol:.3g} at p = {u[d]:.10g} (|x| = {np.linalg.norm(u[:d]):.3g})"), last, False
        if r0 is None:
            r0 = r
        elif r > grow * r0:
            return None, (f"Newton diverged: the residual grew from {r0:.3g} to {r:.3g} in {it} "
                          f"iterations (p = {u[d]:.10g})"), last, False
        A = np.empty((d + 1, d + 1))
        A[:d, :d] = M - I
        A[:d, d] = 0.0 if Jp is None else Jp
        A[d] = n
        rhs = np.empty(d + 1)
        rhs[:d] = -G
        rhs[d] = c - float(n @ u)
        with np.errstate(all="ignore"):
            cond = np.linalg.cond(A)
        if not np.isfinite(cond) or cond > _COND_MAX:
            what = ("M - I" if (n[d] == 1.0 and not np.any(n[:d])) else "the bordered matrix "
                    "[[M - I, D_p P^k], [n]]")
            return None, (f"singular Jacobian: {what} has condition number {cond:.3g} at iteration {it} "
                          f"(p = {u[d]:.10g}, |x| = {np.linalg.norm(u[:d]):.3g}); a multiplier at +1 (a "
                          "fold), no isolated fixed point here, or iterates running away"), last, False
        u = u + np.linalg.solve(A, rhs)
        if not np.all(np.isfinite(u)):
            return None, f"Newton diverged: non-finite iterate at iteration {it + 1}", last, True
    raise AssertionError("unreachable")


def _null_tangent(st: _State, ref) -> np.ndarray:
    """Unit null vector of [M - I, Jp], oriented so that t . ref >= 0."""
    d = st.M.shape[0]
    H = np.hstack([st.M - np.eye(d), st.Jp[:, None]])
    t = np.linalg.svd(H)[2][-1]
    if float(t @ ref) < 0:
        t = -t
    return t


# --------------------------------------------------------------------------
# argument checks
# --------------------------------------------------------------------------
def _check_tangent(tangent):
    if not callable(tangent):
        raise ParameterError("tangent", type(tangent).__name__, "a callable tangent(x, p) -> (y, Jx, Jp)")
    return tangent


def _check_state(name, x0):
    try:
        x = np.array(x0, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(name, x0, "a non-empty 1-D array of finite numbers (shape (d,))") from None
    if x.ndim == 0:
        x = x.reshape(1)
    if x.ndim != 1 or x.size == 0:
        raise ParameterError(name, x.shape, "a non-empty 1-D state vector (shape (d,))")
    if not np.all(np.isfinite(x)):
        raise ParameterError(name, "non-finite state", "finite (no NaN or inf)")
    return x


def floquet(M) -> np.ndarray:
    """Floquet multipliers: the eigenvalues of the monodromy ``M`` (d, d), complex, sorted by
    modulus descending (within equal moduli, larger imaginary part first)."""
    try:
        A = np.array(M, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError("M", "non-numeric", "a finite square matrix (d, d)") from None
    if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] == 0:
        raise ParameterError("M", A.shape, "a finite square matrix (d, d) with d >= 1")
    if not np.all(np.isfinite(A)):
        raise ParameterError("M", "non-finite entries", "a finite square matrix (d, d)")
    mu = np.linalg.eigvals(A).astype(complex)
    order = np.lexsort((-mu.imag, -np.round(np.abs(mu), 12)))
    return mu[order]


# --------------------------------------------------------------------------
# 1. shooting
# --------------------------------------------------------------------------
def shoot(tangent: Callable, x0, p: float, *, period: int = 1, tol: float = 1e-10,
          max_iter: int = 30) -> FixedPoint:
    """Newton's method on ``G(x) = P^k(x; p) - x`` (k = ``period``) from ``x0`` at parameter ``p``.

    Every iteration evaluates ``P^k`` once (k calls of ``tangent``) and solves
    ``(M - I) dx = -G`` with that evaluation's monodromy; it stops when ``|G| <= tol`` (absolute,
    Euclidean, state units) at an evaluated point, whose monodromy and multipliers are returned
    (a start that is already converged costs one evaluation). Failure -- no convergence within
    ``max_iter`` updates, residual growth by 1e6 (divergence), a diverged map, a singular
    ``M - I`` (condition number > 1e14) -- returns ``ok = False`` with the reason, the last iterate
    and its residual. ``Jp`` may be None here.
    """
    tangent = _check_tangent(tangent)
    x0 = _check_state("x0", x0)
    p = number("p", p)
    period = integer("period", period, 1)
    tol = positive_finite("tol", tol)
    max_iter = integer("max_iter", max_iter, 0)
    d = x0.size
    ev = _Map(tangent, d, period, need_jp=False)
    n = np.zeros(d + 1)
    n[d] = 1.0
    st, reason, last, _ = _newton(ev, np.append(x0, p), n, p, tol, max_iter, _GROW_SHOOT)
    if st is not None:
        return FixedPoint(st.u[:d].copy(), p, period, st.residual, st.iterations, st.M, st.mu, st.Jp,
                          st.orbit, ev.calls, tol)
    if last is None:
        nan = np.full((d, d), np.nan)
        return FixedPoint(x0, p, period, math.nan, 0, nan, np.full(d, np.nan, complex), None,
                          np.full((period, d), np.nan), ev.calls, tol, reason=reason)
    u, M, Jp, orbit, r, it = last
    return FixedPoint(u[:d].copy(), p, period, r, it, M, floquet(M), Jp, orbit, ev.calls, tol,
                      reason=reason)


# --------------------------------------------------------------------------
# 3./4. continuation with detection and location
# --------------------------------------------------------------------------
def _check_options(ds, ds_min, ds_max, max_steps, tol, max_iter, forcing_period, locate_tol,
                   circle_tol, detect, fold_merge=0.0):
    ds_min = positive_finite("ds_min", ds_min)
    ds_max = positive_finite("ds_max", ds_max)
    if ds_min > ds_max:
        raise ParameterError("ds_min", ds_min, f"a number <= ds_max = {ds_max:g}")
    ds = number("ds", ds, ds_min, ds_max)
    if not isinstance(detect, (bool, np.bool_)):
        raise ParameterError("detect", detect, "True or False")
    return dict(ds=ds, ds_min=ds_min, ds_max=ds_max, max_steps=integer("max_steps", max_steps, 1),
                tol=positive_finite("tol", tol), max_iter=integer("max_iter", max_iter, 1),
                forcing_period=positive_finite("forcing_period", forcing_period),
                locate_tol=positive_finite("locate_tol", locate_tol),
                circle_tol=number("circle_tol", circle_tol, 0.0), detect=bool(detect),
                fold_merge=number("fold_merge", fold_merge, 0.0))


def _ns_test(mu):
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


def _test_values(st: _State):
    d = st.M.shape[0]
    I = np.eye(d)
    return {FOLD: float(np.linalg.det(st.M - I)), PERIOD_DOUBLING: float(np.linalg.det(st.M + I)),
            NEIMARK_SACKER: _ns_test(st.mu)[0], "tp": float(st.t[d])}


def _is_complex(z) -> bool:
    return abs(z.imag) > 1e-8 * max(1.0, abs(z))


def _eigvec(M, mu_c, real: bool):
    w, V = np.linalg.eig(M)
    v = V[:, int(np.argmin(np.abs(w - mu_c)))]
    if real:
        v = v.real
    v = v / np.linalg.norm(v)
    j = int(np.argmax(np.abs(v)))
    if real and v[j] < 0:
        v = -v
    return v


class _Tracer:
    """The continuation's shared state: the map, options and counters."""

    def __init__(self, ev: _Map, opts: dict):
        self.ev, self.o = ev, opts
        self.d = ev.d

    # -- one corrected point on the branch at chord arclength sigma from point a
    def correct_at(self, a: _State, sigma, guess):
        n = a.t
        st, reason, _, _ = _newton(self.ev, guess, n, float(n @ a.u) + sigma, self.o["tol"],
                                   self.o["max_iter"], _GROW_CORRECT)
        if st is None:
            raise _LocateFailed(reason)
        st.t = _null_tangent(st, a.t)
        return st

    def land(self, a: _State, b: _State, value):
        """The branch point at p = value between a and b (fixed-p Newton from the interpolation)."""
        d = self.d
        pa, pb = a.u[d], b.u[d]
        w = (value - pa) / (pb - pa) if pb != pa else 1.0
        guess = a.u + w * (b.u - a.u)
        guess[d] = value
        n = np.zeros(d + 1)
        n[d] = 1.0
        st, reason, _, _ = _newton(self.ev, guess, n, value, self.o["tol"], self.o["max_iter"], _GROW_CORRECT)
        if st is not None:
            st.u[d] = value
            st.t = _null_tangent(st, a.t)
        return st, reason

    # -- locate the zero of fn along the branch between a and b
    def locate(self, a: _State, b: _State, fn):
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

        s_star = brentq(lambda s: fn(at(s)), 0.0, sb, xtol=0.5 * self.o["locate_tol"],
                        rtol=4 * np.finfo(float).eps, maxiter=200)
        return at(s_star)

    def special(self, kind, st: _State, index, turns_back, reason=""):
        d, k = self.d, self.ev.k
        mu = st.mu
        freq = rot = math.nan
        if kind == NEIMARK_SACKER:
            i, j = _ns_test(mu)[2]
            crit = mu[i] if mu[i].imag > 0 else mu[j]
            rot = float(np.angle(crit)) / (2 * math.pi)
            freq = rot / (k * self.o["forcing_period"])
            vec = _eigvec(st.M, crit, real=False)
        else:
            target = -1.0 if kind == PERIOD_DOUBLING else 1.0
            crit = mu[int(np.argmin(np.abs(mu - target)))]
            vec = _eigvec(st.M, crit, real=not _is_complex(crit))
        return SpecialPoint(kind, float(st.u[d]), st.u[:d].copy(), k, mu.copy(), complex(crit), vec,
                            st.M, st.Jp, freq, rot, bool(turns_back), index, st.residual,
                            self.o["locate_tol"], self.o["forcing_period"], reason=reason)

    def failed_special(self, kind, a, b, fa, fb, index, turns_back, why):
        w = fa / (fa - fb) if fa != fb else 0.5
        u = a.u + w * (b.u - a.u)
        near = a if w < 0.5 else b
        fake = _State.__new__(_State)
        fake.u, fake.M, fake.Jp, fake.mu, fake.residual = u, near.M, near.Jp, near.mu, math.nan
        return self.special(kind, fake, index, turns_back, reason=f"location failed: {why}")


class _LocateFailed(Exception):
    pass


def _detect(tr: _Tracer, a: _State, b: _State, index: int, last_ns):
    """Special points between consecutive branch points a, b (in branch order); updates the last
    definite NS sign `last_ns` (a one-element list)."""
    o = tr.o
    ta, tb = _test_values(a), _test_values(b)
    turns = ta["tp"] * tb["tp"] < 0
    found = []   # (sigma, SpecialPoint)

    def sigma_of(sp):
        return float(a.t @ (np.append(sp.x, sp.value) - a.u))

    def run(kind, fn, fa, fb, turns_back, keep=None):
        try:
            st = tr.locate(a, b, fn)
        except (_LocateFailed, ValueError, RuntimeError) as e:
            sp = tr.failed_special(kind, a, b, fa, fb, index, turns_back, str(e))
            found.append((sigma_of(sp), sp))
            return
        if keep is not None and not keep(st):
            return
        sp = tr.special(kind, st, index, turns_back)
        found.append((sigma_of(sp), sp))

    # fold / branch point: det(M - I) sign change, or a turn of dp/ds alone
    if ta[FOLD] * tb[FOLD] < 0:
        run(FOLD if turns else BRANCH_POINT, lambda s: _test_values(s)[FOLD], ta[FOLD], tb[FOLD], turns)
    elif turns:
        run(FOLD, lambda s: float(s.t[tr.d]), ta["tp"], tb["tp"], True)
    # period doubling
    if ta[PERIOD_DOUBLING] * tb[PERIOD_DOUBLING] < 0:
        run(PERIOD_DOUBLING, lambda s: _test_values(s)[PERIOD_DOUBLING], ta[PERIOD_DOUBLING],
            tb[PERIOD_DOUBLING], turns)
    # Neimark-Sacker: signs only where no multiplier product sits within circle_tol of 1
    nb, gap_b, _ = _ns_test(b.mu)
    if b.mu.size >= 2 and gap_b > o["circle_tol"]:
        sb = math.copysign(1.0, nb)
        if last_ns[0] is not None and sb != last_ns[0]:
            na = ta[NEIMARK_SACKER]

            def genuine(st):
                i, j = _ns_test(st.mu)[2]
                return _is_complex(st.mu[i]) and _is_complex(st.mu[j])

            if na * nb < 0:
                run(NEIMARK_SACKER, lambda s: _ns_test(s.mu)[0], na, nb, turns, keep=genuine)
            elif genuine(a):   # a sits on the circle within circle_tol: a is the point
                sp = tr.special(NEIMARK_SACKER, a, index, turns)
                found.append((0.0, sp))
        last_ns[0] = sb
    found.sort(key=lambda e: e[0])
    return [sp for _, sp in found]


def _continue(ev: _Map, start: _State, p0, p_stop, opts, origin=None, orient=None) -> Branch:
    """The PALC loop from a converged start inside the closed range between p0 and p_stop (see
    the module docstring); the first tangent points along orient (default: towards p_stop)."""
    o = opts
    d = ev.d
    tr = _Tracer(ev, o)
    direction = 1.0 if p_stop > p0 else -1.0
    if orient is None:
        orient = np.zeros(d + 1)
        orient[d] = direction
    start.t = _null_tangent(start, orient)
    pts = [start]
    special = []
    last_ns = [None]
    if d >= 2:
        n0, gap0, _ = _ns_test(start.mu)
        if gap0 > o["circle_tol"]:
            last_ns[0] = math.copysign(1.0, n0)
    ds = o["ds"]
    rejected = 0
    stop, reason = "max_steps", ""
    # a switched branch: its distance from being period k (|P^k(x) - x|, k = half its period)
    half = ev.k // 2 if origin is not None else 0
    gap_start = float(np.linalg.norm(start.orbit[half] - start.u[:d])) if half else 0.0
    grown, gap_max = False, gap_start
    last_failure, last_diverged = "", False
    while len(pts) - 1 < o["max_steps"]:
        a = pts[-1]
        u_pred = a.u + ds * a.t
        st, why, _, diverged = _newton(ev, u_pred, a.t, float(a.t @ u_pred), o["tol"], o["max_iter"],
                                       _GROW_CORRECT)
        if st is not None:
            jump = float(np.linalg.norm(st.u - u_pred))
            if jump > ds:
                st, why = None, (f"the corrector moved {jump:.3g} > ds = {ds:.3g} from the predictor "
                                 "(a jump to another branch)")
            else:
                st.t = _null_tangent(st, a.t)
                if float(st.t @ a.t) < _COS_MAX_TURN:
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
            if ds < o["ds_min"]:
                stop = "diverged" if diverged else "ds_min"
                reason = (f"the step size fell below ds_min = {o['ds_min']:.3g} at p = {a.u[d]:.10g} "
                          f"after {len(pts) - 1} steps; last failure: {last_failure}")
                break
            continue
        pts.append(st)
        crossed = False
        if o["detect"]:
            new = _detect(tr, a, st, len(pts) - 2, last_ns)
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
            ds = min(1.5 * ds, o["ds_max"])
        elif st.iterations >= 5:
            ds = max(0.6 * ds, o["ds_min"])
    special, notes = _merge_folds(special, o["fold_merge"])
    if stop == "merged":
        notes = notes + (notes_merged,)
    U = np.array([s.u for s in pts])
    mus = np.array([s.mu for s in pts])
    return Branch(values=U[:, d].copy(), x=U[:, :d].copy(), multipliers=mus,
                  stable=np.all(np.abs(mus) < 1.0, axis=1), residual=np.array([s.residual for s in pts]),
                  iterations=np.array([s.iterations for s in pts], dtype=np.int64),
                  monodromy=np.array([s.M for s in pts]), tangents=np.array([s.t for s in pts]),
                  period=ev.k, special=tuple(special), stop_reason=stop, tangent_calls=ev.calls,
                  rejected=rejected, forcing_period=o["forcing_period"], origin=origin, reason=reason,
                  notes=notes)


def _merge_folds(special, tol):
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


def _failed_branch(d, period, calls, opts, reason, origin=None) -> Branch:
    return Branch(values=np.empty(0), x=np.empty((0, d)), multipliers=np.empty((0, d), complex),
                  stable=np.empty(0, bool), residual=np.empty(0), iterations=np.empty(0, np.int64),
                  monodromy=np.empty((0, d, d)), tangents=np.empty((0, d + 1)), period=period,
                  special=(), stop_reason="start", tangent_calls=calls, rejected=0,
                  forcing_period=opts["forcing_period"], origin=origin, reason=reason)


def continuation(tangent: Callable, x0, p0: float, p_stop: float, *, period: int = 1,
                 ds: float = 1e-2, ds_min: float = 1e-7, ds_max: float = 1e-1, max_steps: int = 1000,
                 tol: float = 1e-10, max_iter: int = 10, forcing_period: float = 1.0,
                 locate_tol: float = 1e-8, circle_tol: float = 1e-9, detect: bool = True,
                 fold_merge: float = 0.0) -> Branch:
    """Pseudo-arclength continuation of the period-k orbits (fixed points of ``P^k``) in one
    parameter, from ``(x0, p0)`` towards ``p_stop``, with detection and location of folds,
    period doublings and Neimark-Sacker points (see the module docstring for every definition).

    The start is first converged by Newton at fixed ``p0`` (up to ``3 max_iter`` iterations; a
    start that does not converge gives ``ok = False``, ``stop_reason = "start"`` and the reason).
    ``ds`` (initial), ``ds_min``, ``ds_max``: arclength steps in (x, p); ``max_steps``: accepted
    steps at most; ``tol``: absolute ``|G|`` tolerance of every point; ``max_iter``: corrector
    iterations per step; ``forcing_period``: duration of one map application (for NS frequencies);
    ``locate_tol``: absolute parameter tolerance of the located special points; ``circle_tol``:
    see NS detection; ``detect=False`` skips detection; ``fold_merge``: see "Fold clusters".

    Stops at: ``"p_stop"`` (last value exactly p_stop), ``"p0"`` (the branch turned back and left the
    range through p0's side: last value exactly p0), ``"max_steps"`` (all ok), ``"merged"`` (a
    switched branch only, see the module docstring; ok), ``"ds_min"`` (the
    step size fell below ds_min: ``ok`` False) or ``"diverged"`` (the last failures were a diverged
    map: ``ok`` False); the points computed so far are kept in every case.
    """
    tangent = _check_tangent(tangent)
    x0 = _check_state("x0", x0)
    p0 = number("p0", p0)
    p_stop = number("p_stop", p_stop)
    if p_stop == p0:
        raise ParameterError("p_stop", p_stop, f"a finite number different from p0 = {p0:g}")
    period = integer("period", period, 1)
    o = _check_options(ds, ds_min, ds_max, max_steps, tol, max_iter, forcing_period, locate_tol,
                       circle_tol, detect, fold_merge)
    d = x0.size
    ev = _Map(tangent, d, period, need_jp=True)
    n = np.zeros(d + 1)
    n[d] = 1.0
    st, why, _, _ = _newton(ev, np.append(x0, p0), n, p0, o["tol"], 3 * o["max_iter"], _GROW_SHOOT)
    if st is None:
        return _failed_branch(d, period, ev.calls, o, f"the starting point did not converge at p0 = "
                              f"{p0:.10g}: {why}")
    st.u[d] = p0
    return _continue(ev, st, p0, p_stop, o)


# --------------------------------------------------------------------------
# 5. branch switching at a period doubling
# --------------------------------------------------------------------------
def switch_period_doubling(tangent: Callable, point: SpecialPoint, p_stop: float, *,
                           p_from: Optional[float] = None, h: Optional[float] = None, **options) -> Branch:
    """The period-2k branch born at a located period-doubling point of a period-k branch,
    continued away from it within the range between ``p_from`` and ``p_stop`` (see the module
    docstring for the method).

    ``p_from``: the other end of the range (default the PD value itself: then a 2k branch that
    exists only on the far side of the PD from p_stop is not followed, and the reason says so;
    pass the period-k branch's start to follow it there too).
    ``h``: amplitude of the first period-2k point along the critical eigenvector, state units
    (default ``1e-3 max(1, |x_pd|)``); ``options``: those of :func:`continuation` (``ds``,
    ``ds_min``, ``ds_max``, ``max_steps``, ``tol``, ``max_iter``, ``forcing_period`` -- default the
    point's --, ``locate_tol``, ``circle_tol``, ``detect``, ``fold_merge``). The returned branch has
    ``period = 2k`` and ``origin = point``; its own period-doubling points can be switched again.
    When no genuine period-2k orbit is found the branch has ``ok = False``, ``stop_reason =
    "start"`` and a reason listing every attempt.
    """
    tangent = _check_tangent(tangent)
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
    known = {"ds", "ds_min", "ds_max", "max_steps", "tol", "max_iter", "forcing_period", "locate_tol",
             "circle_tol", "detect", "fold_merge"}
    for key in options:
        if key not in known:
            raise ParameterError(key, options[key], "not an option of switch_period_doubling; options: "
                                 + ", ".join(sorted(known)))
    kw = dict(ds=1e-2, ds_min=1e-7, ds_max=1e-1, max_steps=1000, tol=1e-10, max_iter=10,
              forcing_period=point.forcing_period, locate_tol=1e-8, circle_tol=1e-9, detect=True, fold_merge=0.0)
    kw.update(options)
    o = _check_options(**kw)
    x_pd, p_pd, k = np.asarray(point.x, float), float(point.value), point.period
    d = x_pd.size
    if h is None:
        h = 1e-3 * max(1.0, float(np.linalg.norm(x_pd)))
    h = positive_finite("h", h)
    v = np.asarray(point.eigenvector, dtype=float)
    ev = _Map(tangent, d, 2 * k, need_jp=True)
    n = np.append(v, 0.0)
    attempts = []
    for amp in (h, -h, 10 * h, -10 * h, 0.1 * h, -0.1 * h):
        u0 = np.append(x_pd + amp * v, p_pd)
        st, why, _, _ = _newton(ev, u0, n, float(v @ x_pd) + amp, o["tol"], 3 * o["max_iter"], _GROW_SHOOT)
        if st is None:
            attempts.append(f"h = {amp:.3g}: {why}")
            continue
        gap = float(np.linalg.norm(st.orbit[k] - st.u[:d]))
        if gap > max(1e3 * o["tol"], 0.1 * abs(amp)):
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
            return _continue(ev, st, p_from, p_stop, o, origin=point, orient=away / np.linalg.norm(away))
        attempts.append(f"h = {amp:.3g}: converged to the period-{k} orbit (|P^k(x) - x| = {gap:.3g})")
    return _failed_branch(d, 2 * k, ev.calls, o, "no period-%d orbit found near the period doubling at "
                          "p = %.10g: %s" % (2 * k, p_pd, "; ".join(attempts)), origin=point)
