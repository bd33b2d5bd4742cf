"""Early exit: stop simulating a run once the rest of it is known.

Once a run's strobe points nearly repeat with some period k <= MAX_PERIOD (to CANDIDATE_RTOL of
each coordinate's scale over two full repeats, analysis.periodicity.settled_period), its orbit is
solved for instead of waited for: Newton's method on P^k(x) = x from the current state, with one
Jacobian D(P^k) by forward finite differences of real MuJoCo period maps (15 simulations of k
periods in one batch) and chord iterations (one simulation each, until the orbit is exact to
NEWTON_RTOL of the scale, at most CHORD_ITERATIONS). The run stops only if

* Newton converged: |P^k(x*) - x*| and the next correction are below rtol / 10 of the scale;
* the orbit is stable: every Floquet multiplier has |mu| <= 1 - MARGIN (a run that merely
  passes near an unstable orbit, or still drifts near a Neimark-Sacker point, is not stopped);
* the run's remaining deviation from the orbit, propagated linearly (J^j (x - x*) over the j
  repeats until the last period), is below RTOL / SAFETY of the scale from the first period
  whose strobe point will be kept on: every filled point then equals the simulated one to RTOL of
  each coordinate's scale (docs/early-exit.md).

A candidate is only checked when the decay of its recurrences |x_j - x_(j-k)| over the last
3 MAX_PERIOD periods predicts that the check can pass (SettleWatch._promising): runs near a
Neimark-Sacker point or on a slow transient would otherwise pay for checks that fail.

A stopped run's later strobe points are the orbit's, and lambda1 = ln|mu|max / (k T) comes from
its multipliers. A run whose deviation would still show in its kept points is simulated to the
end (the deviation at a given later time does not depend on when the run would stop). A
candidate whose orbit is not found or not stable is looked at again after a cooldown that doubles
each time (COOLDOWN periods first), at most MAX_FAILURES times.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from analysis.periodicity import settled_period

from ..model import Params, Road
from . import callback
from .batch import Systems
from .periodmap import FD_SCALE

#: largest orbit period looked for [forcing periods]
MAX_PERIOD = 16
#: strobe points that repeat to this fraction of each coordinate's scale make a candidate
CANDIDATE_RTOL = 1e-3
#: filled points equal the simulated ones to this fraction of each coordinate's scale
RTOL = 1e-10
#: the linear propagation of the deviation must stay this many times below RTOL (it neglects the
#: quadratic terms and the strobe phases between multiples of k)
SAFETY = 10.0
#: scale floor of a coordinate that stays near 0 (m, rad, m/s, rad/s)
FLOOR = 1e-6
#: stability margin of the multipliers: |mu| <= 1 - MARGIN
MARGIN = 1e-3
#: forward-difference step of the Jacobian, relative to FD_SCALE (sqrt of the map's round-off)
FD_STEP = 1e-7
#: chord iterations after the Jacobian, at most (one or two from a candidate: each correction is
#: ~1e-3 or less of the one before)
CHORD_ITERATIONS = 4
#: the chord iterations stop once |P^k(x) - x| and the next correction are below this fraction of
#: each coordinate's scale (for every watch: a sweep's amplitudes come from the orbit)
NEWTON_RTOL = RTOL / 10
#: a candidate that failed is looked at again after this many periods at the earliest (then doubled)
COOLDOWN = 8
#: a run whose candidates failed this often is not looked at again
MAX_FAILURES = 4
#: a candidate that was not promising is looked at again after COOLDOWN periods, doubled with every
#: such miss up to this many times
MAX_MISS_DOUBLINGS = 4
#: the simulations one check costs at most, in units of k forcing periods of one simulation
CHECK_COST = 15 + CHORD_ITERATIONS
#: a candidate is checked only when the decay of its recurrences predicts a deviation at most this
#: many times what the check accepts (the prediction is rough: a generous slack costs a few checks,
#: a tight one delays a stop)
PREDICT_SLACK = 10.0


@dataclasses.dataclass(frozen=True)
class Settled:
    """A run whose rest is known: index, orbit period k, its k strobe states from the stop on
    (orbit[i] = the state i periods after the stop, modulo k), its Floquet multipliers (sorted by
    modulus) and lambda1 = ln|mu|max / (k T) [1/s]."""

    index: int
    period: int
    orbit: np.ndarray
    multipliers: np.ndarray
    lambda1: float


class SettleWatch:
    """Watches the strobe points of n runs (Params and Road per run, one kinematics and number of
    steps per period for all) and reports the runs whose rest is known (see the module docstring).

    backoff: a candidate that is not promising is looked at again after COOLDOWN periods, doubled
    with every such miss (for a watch of one run, whose look costs as much as stepping a few
    periods); without, a repeat later (a look at many runs at once costs little per run)."""

    def __init__(self, params, roads, *, kinematics="paper", steps_per_period=None, threads=0, model_path=None,
                 max_period: int = MAX_PERIOD, rtol: float = RTOL, backoff: bool = False):
        self.params, self.roads = list(params), list(roads)
        self.kw = dict(kinematics=kinematics, steps_per_period=steps_per_period, threads=threads,
                       model_path=model_path)
        n = len(self.params)
        self.max_period, self.rtol, self.backoff = max_period, rtol, backoff
        self.length = 3 * max_period
        self.history = np.full((n, self.length, 14), np.nan)
        self.count = np.zeros(n, np.int64)
        self.next_check = np.zeros(n, np.int64)
        self.failures = np.zeros(n, np.int64)
        self.misses = np.zeros(n, np.int64)  # candidates not promising enough to be checked
        self.candidate = np.zeros(n, np.int64)  # the period its strobe points nearly repeat with at the last look, 0 none
        self.checks = 0  # candidates whose orbit was solved for, for the record

    def push(self, ids, X, t, kept_from, periods_left) -> list[Settled]:
        """Add the strobe states X (len(ids), 14) of runs ids, reached at times t, or p consecutive
        ones per run, X (len(ids), p, 14), oldest first, the last reached at t; kept_from: in how
        many periods (>= 1) after the last the next strobe point that is kept comes; periods_left:
        how many periods each run has still to go. Returns the runs that may stop now (after the
        last point: pushing p at a time looks at a run once per p periods)."""
        ids = np.asarray(ids, dtype=np.int64)
        X = np.asarray(X, float)
        X = X[:, None] if X.ndim == 2 else X
        pushed, X = X.shape[1], X[:, -self.length:]
        p = X.shape[1]
        t, kept_from, left = (np.broadcast_to(np.asarray(v), ids.shape) for v in (t, kept_from, periods_left))
        self.history[ids, :self.length - p] = self.history[ids, p:]
        self.history[ids, self.length - p:] = X
        self.count[ids] += pushed
        X = X[:, -1]
        out = []
        look = np.flatnonzero((self.count[ids] >= 3) & (self.count[ids] >= self.next_check[ids])
                              & (self.failures[ids] < MAX_FAILURES))
        if look.size == 0:
            return out
        k, _ = settled_period(self.history[ids[look]], max_period=self.max_period, rtol=CANDIDATE_RTOL,
                              floor=FLOOR, count=self.count[ids[look]])
        self.candidate[ids[look]] = k
        worth = (k > 0) & (CHECK_COST * k < left[look])  # the check must cost less than what it saves
        if worth.any():
            hopeful = np.array([self._promising(int(i), int(kc), int(kf)) for i, kc, kf in
                                zip(ids[look[worth]], k[worth], kept_from[look[worth]])])
            later = ids[look[worth][~hopeful]]
            # look again a repeat later; with backoff after a wait that doubles with every miss (the
            # predicted deviation at the kept points is that at a fixed later time: it hardly
            # changes while the run decays as predicted)
            wait = k[worth][~hopeful]
            if self.backoff:
                wait = np.maximum(wait, COOLDOWN * 2 ** np.minimum(self.misses[later], MAX_MISS_DOUBLINGS))
            self.next_check[later] = self.count[later] + wait
            self.misses[later] += 1
            worth[worth] = hopeful
        cand, k = look[worth], k[worth]
        if cand.size == 0:
            return out
        self.checks += cand.size
        window = [self.history[i, self.length - 3 * kc:] for i, kc in zip(ids[cand], k)]
        scale = np.array([np.maximum(np.abs(w).max(axis=0), FLOOR) for w in window])
        found = self._check(ids[cand], X[cand], t[cand], k, scale, kept_from[cand], left[cand])
        for c, j, kc in zip(cand, ids[cand], k):
            j = int(j)
            if j in found and found[j][1] is None:
                out.append(found[j][0])
            elif j in found:
                # a stable orbit, but the run's deviation still shows in the points that are kept:
                # waiting would not change that (it decays as the multipliers say whenever the run
                # stops), so the run is simulated to its end
                self.failures[j] = MAX_FAILURES
            else:
                self.next_check[j] = self.count[j] + max(COOLDOWN, 2 * int(kc)) * 2 ** self.failures[j]
                self.failures[j] += 1
        return out

    def periods_to_next_look(self, i: int) -> int | None:
        """In how many strobe points run i is looked at again (0: at the next one); None: never."""
        if self.failures[i] >= MAX_FAILURES:
            return None
        return int(max(0, self.next_check[i] - self.count[i]))

    def _promising(self, i: int, k: int, kept_from: int) -> bool:
        """Whether the decay of run i's recurrences |x_j - x_(j-k)| predicts a deviation from the orbit
        small enough at the kept points for the check to pass (within PREDICT_SLACK): a check costs
        CHECK_COST k periods, and near a Neimark-Sacker point or on a slow transient most would fail.
        The recurrences of the oldest and the newest k points of the history give the decay per
        period q; the deviation now is at most e / (1 - q^k), and it decays by q per period."""
        n = int(min(self.count[i], self.length))
        h = self.history[i, self.length - n:]
        scale = np.maximum(np.abs(h).max(axis=0), FLOOR)
        e = (np.abs(h[k:] - h[:-k]) / scale).max(axis=1)   # (n - k,)
        now = float(e[-k:].max())
        if now * SAFETY <= self.rtol * MARGIN:
            return True   # settled to round-off: whatever the multipliers, the check can pass
        m = len(e) - k
        then = float(e[:k].max())
        if m < k or not then > 0:
            return False
        q = (now / then) ** (1.0 / m)
        if not q ** k < 1 - MARGIN:
            return False  # not contracting (yet), or too slowly for the stability margin
        dev = now / (1 - q ** k) * q ** max(0, kept_from - k)
        return dev * SAFETY <= PREDICT_SLACK * self.rtol

    def _check(self, ids, X, t, k, scale, kept_from, left) -> dict:
        """Newton (one FD Jacobian, chord iterations) for the orbits of the candidates, then the
        stability and deviation tests of the module docstring: {run: (Settled, None, None)} for a
        run that may stop now, {run: (Settled, J, worst)} for a stable orbit the run is still too
        far from (worst: its deviation in units of the tolerance); failed candidates are absent."""
        m = len(ids)
        sys_ = Systems([self.params[i] for i in ids], [self.roads[i] for i in ids], copies=15, **self.kw)
        h = FD_STEP * FD_SCALE

        def run(rows, Z, periods):
            """Advance batch rows (candidate c owns rows 15 c .. 15 c + 14) from states Z at the
            candidates' times by `periods` forcing periods each; return the end states, the strobe
            states along the way (len(rows), max periods, 14) and which rows diverged."""
            Z, bad = Z.copy(), np.zeros(len(rows), bool)
            path = np.full((len(rows), int(periods.max()), 14), np.nan)
            c = rows // 15
            with callback.installed():
                for p in range(int(periods.max())):
                    sel = np.flatnonzero((periods > p) & ~bad)
                    out, b = sys_.advance(rows[sel], Z[sel], t[c[sel]] + p * sys_.periods[c[sel]])
                    Z[sel], path[sel, p] = out, out
                    bad[sel[b]] = True
            return Z, path, bad

        # one forward-difference Jacobian of P^k at each candidate's state: rows x, x + h_j e_j
        rows = np.arange(15 * m)
        Z, _, bad = run(rows, np.concatenate([np.vstack([x[None], x + np.diag(h)]) for x in X]), np.repeat(k, 15))
        ok = ~bad.reshape(m, 15).any(axis=1)
        Z = Z.reshape(m, 15, 14)
        J = (Z[:, 1:] - Z[:, :1]).transpose(0, 2, 1) / h  # (m, 14, 14): column j = d P^k / d x_j
        A = J - np.eye(14)
        tol = self.rtol * scale

        def correction(c, G):
            with np.errstate(all="ignore"):
                return np.linalg.solve(A[c], G[..., None])[..., 0]

        # chord Newton: the same Jacobian, one simulation per step, until |P^k(x) - x| and the next
        # correction are both below NEWTON_RTOL of the scale (a candidate that has converged is not
        # stepped again): the orbit is then as exact as a strobe run's whatever the tolerance of the
        # deviation, so a sweep's amplitudes from it carry no error of its own
        x, G = X.copy(), Z[:, 0] - X
        step = correction(slice(None), G)
        path = np.full((m, int(k.max()), 14), np.nan)
        evaluated = np.zeros(m, bool)  # whether G is the residual of an x reached by a correction
        tight = NEWTON_RTOL * scale
        for _ in range(CHORD_ITERATIONS):
            going = ok & ~(evaluated & np.all(np.abs(G) <= tight, axis=1) & np.all(np.abs(step) <= tight, axis=1))
            c = np.flatnonzero(going)
            if c.size == 0:
                break
            x[c] = x[c] - step[c]
            Y, path_c, bad = run(15 * c, x[c], k[c])
            ok[c] &= ~bad
            G[c], path[c, :path_c.shape[1]], evaluated[c] = Y - x[c], path_c, True
            step[c] = correction(c, G[c])
        step = np.abs(step)
        found = {}
        for c in range(m):
            if not (ok[c] and evaluated[c] and np.all(np.isfinite(J[c])) and np.all(np.abs(G[c]) <= tol[c] / 10)
                    and np.all(step[c] <= tol[c] / 10)):
                continue
            mu = np.linalg.eigvals(J[c])
            mu = mu[np.argsort(-np.abs(mu), kind="stable")]
            rho = float(np.abs(mu[0]))
            if rho > 1 - MARGIN:
                continue
            orbit = np.vstack([x[c][None], path[c, :k[c] - 1]])  # x*, P(x*), ..., P^(k-1)(x*)
            s = Settled(int(ids[c]), int(k[c]), orbit, mu, float(np.log(rho) / (k[c] * self.roads[ids[c]].period)))
            worst = _worst_deviation(J[c], X[c] - x[c], int(k[c]), kept_from[c], left[c], tol[c])
            found[int(ids[c])] = (s, None, None) if SAFETY * worst <= 1.0 else (s, J[c], worst)
        return found


def _worst_deviation(J, dev, k, kept_from, left, tol) -> float:
    """The largest |deviation| / tol of the kept strobe points still to come, for a run that is
    `dev` from its orbit now: J^j dev at every k-th period, and |dev| itself standing for the phases
    before the first multiple of k."""
    worst = float(np.max(np.abs(dev) / tol)) if kept_from < k else 0.0
    for j in range(1, int(np.ceil(left / k)) + 1):
        dev = J @ dev
        if j * k >= kept_from - k + 1:
            worst = max(worst, float(np.max(np.abs(dev) / tol)))
    return worst


def metadata(enabled: bool) -> dict:
    """What a job's metadata says about early exit."""
    if not enabled:
        return dict(enabled=False, rule="every period simulated (--no-early-exit)")
    return dict(enabled=True, max_period=MAX_PERIOD, candidate_rtol=CANDIDATE_RTOL, rtol=RTOL, margin=MARGIN, rule=(
        f"a run whose strobe points repeat with a period k <= {MAX_PERIOD} to {CANDIDATE_RTOL:g} of each "
        "coordinate's scale over two repeats is solved for its orbit (Newton on P^k with a forward-difference "
        f"Jacobian); it stops if all |mu| <= 1 - {MARGIN:g} and its deviation from the orbit, propagated to the "
        f"points still kept, is below {RTOL:g} / {SAFETY:g} of the scale; its later points are the orbit's and "
        "lambda1 = ln|mu|max / (k T) (docs/early-exit.md)"))
