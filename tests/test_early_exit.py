"""Early exit (engine.settle) against the full simulation: what stops is within 1e-9 of what the
full run gives, what does not stop is bit-identical, and runs that only look periodic for a while
(next to an unstable orbit, or approaching a stable one with |mu| near 1) are not cut short
wrongly. docs/early-exit.md gives the rule and the argument.
"""

import numpy as np
import pytest

from analysis.continuation import shoot
from fullcar_mj import bifurcate
from fullcar_mj.engine import ParameterTangent, strobe
from fullcar_mj.engine.stepped_sine import SweepSettings, run_sweep
from fullcar_mj.studies import orbits
from fullcar_mj.reproduction import sweep_tables
from fullcar_mj.model import Params, Road


def _bifurcation(tmp_path, name, argv):
    out = tmp_path / name
    assert bifurcate.main(argv + ["--out", str(out), "--threads", "2"]) == 0
    with np.load(out / "bifurcation.npz") as z:
        return {k: z[k] for k in z.files if k != "meta"}


def _compare_grid(tmp_path, argv, min_stopped):
    """bifurcate with and without early exit: labels identical, stopped values within 1e-9 (q,
    m or rad) and 1e-8 (qdot, rates ~10x the positions), the others bit-identical."""
    fast = _bifurcation(tmp_path, "fast", argv)
    full = _bifurcation(tmp_path, "full", argv + ["--no-early-exit"])
    assert fast["label"].tolist() == full["label"].tolist()
    stopped = fast["orbit_period"] > 0
    assert stopped.sum() >= min_stopped, stopped.sum()
    assert not np.any(full["orbit_period"] > 0)
    assert np.all(fast["label"][stopped] == "periodic")
    for key, tol in (("q", 1e-9), ("qdot", 1e-8)):
        assert np.max(np.abs(fast[key][stopped] - full[key][stopped])) < tol
        assert np.array_equal(fast[key][~stopped], full[key][~stopped], equal_nan=True)
    return fast, full


def test_fig4_subset_with_and_without_early_exit(tmp_path):
    """Every 10th degree of Fig. 4 (36 values, 300 periods, the last 100 kept, labels with lambda1
    over 100 periods): about 40 % of the values stop early (at least 8 required)."""
    _compare_grid(tmp_path, ["--start", "0", "--stop", "350", "--num", "36", "--lyapunov",
                             "--lyapunov-periods", "100"], min_stopped=8)


@pytest.mark.slow
def test_fig4_whole_grid_with_and_without_early_exit(tmp_path):
    """The default grid, 0..359 deg in 1 deg steps, as bifurcate runs it."""
    _compare_grid(tmp_path, ["--lyapunov"], min_stopped=80)


def _features(res):
    """The jumps (direction, coordinate, f before, f after) and regions of a sweep, without amplitudes."""
    return [r[:4] for r in sweep_tables.jump_rows(res)], sweep_tables.region_rows(res)


def test_sweep_across_the_jumps_with_and_without_early_exit():
    """4.50-4.90 Hz in 0.01 Hz steps of 50 s, across the jumps at 4.82 (up) and 4.76 Hz (down): a
    quarter of the dwells stop early (measured 25 of 82; at least 10 required); jumps, regions and
    strobe periods identical; amplitudes within 1e-8 m or rad (measured 6.5e-9: the dwells'
    early-exit tolerance is 1e-6 of each coordinate's scale, engine.stepped_sine.EARLY_EXIT_RTOL;
    at 1e-8 only 2 of the 82 dwells stop, so no tighter tolerance pays)."""
    s = dict(fmin=4.50, fmax=4.90, df=0.01, dwell=50.0, dt=1e-3)
    fast = run_sweep(SweepSettings(**s), threads=2).result
    full = run_sweep(SweepSettings(**s, early_exit=False), threads=2).result
    assert np.count_nonzero(fast.stopped < full.stopped) >= 10
    assert np.array_equal(fast.period, full.period)
    assert np.max(np.abs(fast.amp - full.amp)) < 1e-8
    jumps, regions = _features(full)
    assert len(jumps) >= 4 and _features(fast) == (jumps, regions)
    assert {j[0] for j in jumps} == {"up", "down"}


@pytest.mark.slow
def test_sweep_on_the_papers_grid_across_both_jumps_with_and_without_early_exit():
    """The paper's grid (0.001 Hz steps of 50 s) over 4.765-4.820 Hz, across the up sweep's jump
    at 4.812-4.814 Hz and the down sweep's at 4.773-4.770 Hz: half the dwells stop early (measured
    57 of 112); jumps, regions and strobe periods identical, amplitudes within 1e-9 m or rad
    (measured 9.98e-10: at the edge; the small frequency steps start every dwell close to its orbit)."""
    s = dict(fmin=4.765, fmax=4.82, df=0.001, dwell=50.0, dt=1e-3)
    fast = run_sweep(SweepSettings(**s), threads=2).result
    full = run_sweep(SweepSettings(**s, early_exit=False), threads=2).result
    assert np.count_nonzero(fast.stopped < full.stopped) >= 40
    assert np.array_equal(fast.period, full.period)
    assert np.max(np.abs(fast.amp - full.amp)) <= 1e-9
    jumps, regions = _features(full)
    assert {j[0] for j in jumps} == {"up", "down"} and _features(fast) == (jumps, regions)


def _orbit(alpha, x0, p0):
    fp = shoot(ParameterTangent(Params(), Road(alpha=p0), "alpha"), x0, alpha, tol=1e-11)
    assert fp.ok, fp.reason
    return fp


def test_start_next_to_an_unstable_orbit_is_not_stopped():
    """The period-1 orbit at alpha = 300 deg (beyond the Neimark-Sacker point at 288.4 deg, |mu| > 1),
    reached by Newton from the stable orbit at 280 deg. Started 1e-9 off it, the strobe points
    stay within 1e-6 of it for 40 periods -- early exit's candidate test (1e-3) fires -- but the orbit
    is unstable, so the run is not stopped: bit-identical to the full run, which has left the orbit
    by the end."""
    x = orbits.start_state(Params(), Road(alpha=280.0), settle=600)
    fp = _orbit(290.0, _orbit(280.0, x, 280.0).x, 290.0)
    fp = _orbit(300.0, fp.x, 300.0)
    assert np.max(np.abs(fp.multipliers)) > 1.0
    d = 1e-9 * np.random.default_rng(3).standard_normal(14)
    kw = dict(periods=300, keep=300, q0=fp.x[:7] + d[:7], qdot0=fp.x[7:] + d[7:])
    fast = strobe(Params(), Road(alpha=300.0), **kw)
    full = strobe(Params(), Road(alpha=300.0), early_exit=False, **kw)
    assert fast.orbit_period[0] == 0 and fast.stopped[0] == 300
    assert np.array_equal(fast.q, full.q) and np.array_equal(fast.qdot, full.qdot)
    x = np.concatenate([full.q[0], full.qdot[0]], axis=1)          # (300, 14): every period
    assert np.max(np.abs(x[:40] - fp.x)) < 1e-6                     # periodic-looking for 40 periods
    assert np.max(np.abs(x[-1] - fp.x)) > 1e-3                      # and gone by period 300


def test_slow_approach_near_the_neimark_sacker_point_is_exact_or_not_stopped():
    """From rest at alpha = 288.0 deg, 0.4 deg before the NS point: the orbit is stable with |mu| close
    to 1, the approach is slow. Whatever early exit decides, the kept points are within 1e-9 of the
    full simulation (and bit-identical when it did not stop)."""
    kw = dict(periods=300, keep=100)
    fast = strobe(Params(), Road(alpha=288.0), **kw)
    full = strobe(Params(), Road(alpha=288.0), early_exit=False, **kw)
    if fast.orbit_period[0] == 0:
        assert np.array_equal(fast.q, full.q)
    else:
        assert np.max(np.abs(fast.multipliers[0])) <= 1 - 1e-3
        assert np.max(np.abs(fast.q - full.q)) < 1e-9
