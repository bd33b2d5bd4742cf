"""What early exit (engine.settle) saves, measured with and without it in one run, printed.

    python benchmarks/bench_early_exit.py                 # all three, all cores (about 10 min on 2)
    python benchmarks/bench_early_exit.py --skip-sweep    # only the bifurcation diagram

1. The default Fig. 4 run (python -m fullcar_mj.bifurcate: 360 values x 300 periods, the last 100
   kept) with and without early exit: wall times, their ratio, how many values stopped, the
   largest difference of the kept strobe points (target: >= 1.5 x and <= 30 s on 2 cores).
2. The default (fast) sweep, 2.5-6 Hz in 0.01 Hz steps of 20 s, with and without.
3. The paper-preset sweep (0.01-10 Hz in 0.001 Hz steps of 50 s: 9991 dwells each way): slices of
   --slice dwells at a few frequencies across the range, each after the settling dwell, with and
   without early exit; the cost per dwell interpolated in f and summed over the whole grid gives
   the preset's extrapolated wall time (target: <= 25 min on 2 cores).

Each line also gives the simulation steps done (every mujoco.batch call, the early-exit checks
included) and their ratio: the work saved, which does not depend on how busy the machine is.
The rows also go into docs/benchmarks.md (benchmarks/record.py; --no-record: print only).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("FULLCAR_NO_PROGRESS", "1")

import record  # noqa: E402  (first: the run's steal measurement starts here)

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from fullcar_mj import bifurcate  # noqa: E402
from fullcar_mj.engine.stepped_sine import SweepSettings, frequency_grid, run_sweep  # noqa: E402
from fullcar_mj.reproduction import paper

SLICE_FREQUENCIES = (0.3, 1.5, 3.0, 4.5, 6.0, 8.0, 9.8)


class StepCount:
    """Simulation steps done by every mujoco.batch call while active, checks included: the work,
    which unlike wall time does not depend on how busy the machine is (a virtual machine whose host
    takes CPU time from it can run 2 x slower for minutes)."""

    steps = 0
    _lock = threading.Lock()  # the sweep's two directions call batches from two threads

    @classmethod
    def add(cls, n: int) -> None:
        with cls._lock:
            cls.steps += n

    @classmethod
    def install(cls) -> None:
        Batch = mujoco.batch.Batch
        step, rollout = Batch.step, Batch.rollout

        def counted_step(self, ids=None, nstep=1, *a, **k):
            cls.add(nstep * (self.nsim if ids is None else len(ids)))
            return step(self, ids, nstep, *a, **k)

        def counted_rollout(self, nstep, *a, ids=None, **k):
            cls.add(nstep * (self.nsim if ids is None else len(ids)))
            return rollout(self, nstep, *a, ids=ids, **k)

        Batch.step, Batch.rollout = counted_step, counted_rollout


def timed(fn):
    """(wall time, simulation steps, result) of fn()."""
    n, t = StepCount.steps, time.perf_counter()
    out = fn()
    return time.perf_counter() - t, StepCount.steps - n, out


def bench_bifurcate(threads: int) -> list:
    with tempfile.TemporaryDirectory() as d:
        runs = {}
        for name, extra in (("early exit", []), ("full", ["--no-early-exit"])):
            out = Path(d) / name.replace(" ", "_")
            wall, steps, rc = timed(lambda: bifurcate.main(["--threads", str(threads), "--out", str(out)] + extra))
            assert rc == 0
            with np.load(out / "bifurcation.npz") as z:
                runs[name] = (wall, steps, z["q"].copy(), z["orbit_period"].copy())
        (w1, n1, q1, k1), (w0, n0, q0, _) = runs["early exit"], runs["full"]
        stopped = k1 > 0
        diff = float(np.max(np.abs(q1[stopped] - q0[stopped]))) if stopped.any() else 0.0
        same = bool(np.array_equal(q1[~stopped], q0[~stopped], equal_nan=True))
        print(f"bifurcate default (360 x 300 periods): full {w0:.1f} s, early exit {w1:.1f} s = {w0 / w1:.2f} x "
              f"(target >= 1.5 x, <= 30 s); steps simulated (checks included) {n0 / 1e6:.2f} M and {n1 / 1e6:.2f} M "
              f"= {n0 / n1:.2f} x; {int(stopped.sum())} of {len(k1)} values stopped; stopped values within "
              f"{diff:.1e}, the others bit-identical: {same}")
    return [("default `bifurcate` (360 values x 300 periods)", f"{w0:.1f} s",
             f"{w1:.1f} s ({int(stopped.sum())} of {len(k1)} stop; within {diff:.1e}, the rest bit-identical: {same})",
             f"{w0 / w1:.2f} x ({n0 / n1:.2f} x)", ">= 1.5 x, <= 30 s")]


def sweep_pair(settings: dict, threads: int):
    """(wall, steps) without and with early exit, and both results."""
    w1, n1, fast = timed(lambda: run_sweep(SweepSettings(**settings), threads=threads).result)
    w0, n0, full = timed(lambda: run_sweep(SweepSettings(**settings, early_exit=False), threads=threads).result)
    return (w0, n0), (w1, n1), fast, full


def bench_sweeps(threads: int, slice_dwells: int) -> list:
    s = dict(fmin=2.5, fmax=6.0, df=0.01, dwell=20.0, dt=1e-3)
    (w0, n0), (w1, n1), fast, full = sweep_pair(s, threads)
    print(f"default sweep (2.5-6 Hz, df 0.01 Hz, 20 s per step): full {w0:.1f} s, early exit {w1:.1f} s = "
          f"{w0 / w1:.2f} x (steps {n0 / n1:.2f} x); {int((fast.stopped < full.stopped).sum())} of "
          f"{fast.stopped.size} dwells stopped; amplitudes within {np.max(np.abs(fast.amp - full.amp)):.1e}")
    rows = [(f"default sweep ({int((fast.stopped < full.stopped).sum())} of {fast.stopped.size} dwells stop)",
             f"{w0:.1f} s", f"{w1:.1f} s (amplitudes within {np.max(np.abs(fast.amp - full.amp)):.1e})",
             f"{w0 / w1:.2f} x ({n0 / n1:.2f} x)", "-")]
    p = paper.SWEEP_PROTOCOL
    grid = frequency_grid(p["fmin"], p["fmax"], p["df"])
    per_dwell = {"full": [], "early exit": []}
    steps_per_dwell = {"full": [], "early exit": []}
    print(f"paper preset ({p['fmin']:g}-{p['fmax']:g} Hz, df {p['df']:g} Hz, {p['dwell']:g} s per step, "
          f"{len(grid)} dwells each way), slices of {slice_dwells} dwells:")
    for f0 in SLICE_FREQUENCIES:
        s = dict(fmin=f0, fmax=f0 + (slice_dwells - 1) * p["df"], df=p["df"], dwell=p["dwell"], dt=p["dt"],
                 settle=1)
        (w0, n0), (w1, n1), fast, full = sweep_pair(s, threads)
        n = fast.stopped.size  # dwells of both directions (the settling dwells come on top)
        per_dwell["full"].append(w0 / n)
        per_dwell["early exit"].append(w1 / n)
        steps_per_dwell["full"].append(n0 / n)
        steps_per_dwell["early exit"].append(n1 / n)
        print(f"  {f0:5.2f} Hz: full {w0 / n:.3f} s per dwell, early exit {w1 / n:.3f} s = {w0 / w1:.2f} x "
              f"(steps {n0 / n1:.2f} x); {int((fast.stopped < full.stopped).sum())} of {n} stopped; amplitudes "
              f"within {np.max(np.abs(fast.amp - full.amp)):.1e}")
        rows.append((f"paper slice at {f0:g} Hz ({slice_dwells} dwells each way; "
                     f"{int((fast.stopped < full.stopped).sum())} of {n} stop)", f"{w0 / n:.3f} s a dwell",
                     f"{w1 / n:.3f} s a dwell", f"{w0 / w1:.2f} x ({n0 / n1:.2f} x)", "-"))
    ext = {}
    for name, cost in per_dwell.items():
        total = 2 * float(np.sum(np.interp(grid, SLICE_FREQUENCIES, cost)))
        work = 2 * float(np.sum(np.interp(grid, SLICE_FREQUENCIES, steps_per_dwell[name])))
        print(f"  extrapolated paper preset, {name}: {total / 60:.1f} min, {work / 1e9:.2f} G steps" +
              (" (target <= 25 min)" if name == "early exit" else ""))
        ext[name] = (total, work)
    (t0, s0), (t1, s1) = ext["full"], ext["early exit"]
    rows.append(("paper preset, extrapolated from the slices", f"{t0 / 60:.1f} min, {s0 / 1e9:.2f} G steps",
                 f"{t1 / 60:.1f} min, {s1 / 1e9:.2f} G steps", f"{t0 / t1:.2f} x ({s0 / s1:.2f} x)", "<= 25 min"))
    return rows


def main() -> int:
    StepCount.install()
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--threads", type=int, default=0, help="0: all cores")
    ap.add_argument("--skip-sweep", action="store_true")
    ap.add_argument("--skip-bifurcate", action="store_true")
    ap.add_argument("--slice", type=int, default=20, help="dwells per paper-preset slice (default 20)")
    record.add_argument(ap)
    args = ap.parse_args()
    print(f"cores: {os.cpu_count()}, threads: {args.threads or 'all'}")
    rows = []
    if not args.skip_bifurcate:
        rows += bench_bifurcate(args.threads)
    if not args.skip_sweep:
        rows += bench_sweeps(args.threads or 2, args.slice)
    record.record("bench_early_exit", rows, ("run", "without early exit", "with", "ratio (steps)", "target"),
                  enabled=not args.no_record and bool(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
