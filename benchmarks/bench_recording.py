"""Cost of rerun logging relative to the simulation it records (a script, not a test).

    python benchmarks/bench_recording.py [--periods 10000] [--record-every 1] [--out DIR]

Simulates `periods` forcing periods at the Fig. 6 setting (alpha = 58 deg, 128 RK4 steps/period),
then logs the trajectory (exact state + 3-D scene, fullcar_mj.shell.rerun_log.log_trajectory) and its
stroboscopic points into an .rrd, and prints simulate time, log+save time, their ratio, file size
and the time to read the exact state back (analysis.recording.load_trajectory).
The rows also go into docs/benchmarks.md (benchmarks/record.py; --no-record: print only).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import record  # first: the run's steal measurement starts here (benchmarks/record.py)

import fullcar_mj as fc
from analysis.sections import arrays, stroboscopic
from analysis.recording import load_trajectory
from fullcar_mj.shell import rerun_log as recording


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--periods", type=int, default=10_000)
    p.add_argument("--record-every", type=int, default=1)
    p.add_argument("--out", default=None, help="folder for the .rrd (default: a temporary folder)")
    record.add_argument(p)
    a = p.parse_args()
    road = fc.Road()
    t0 = time.perf_counter()
    traj = fc.simulate(fc.Params(), road, periods=a.periods, record_every=a.record_every)
    t_sim = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(a.out or tmp) / "bench.rrd"
        t0 = time.perf_counter()
        with recording.open_recording(path, meta={"job": "bench"}) as rec:
            recording.log_trajectory(rec, traj)
            sec = stroboscopic(*arrays(traj), road.period, 0.0)
            recording.log_poincare(rec, sec.x, sec.v)
        t_log = time.perf_counter() - t0
        size = os.path.getsize(path)
        t0 = time.perf_counter()
        back = load_trajectory(path)
        t_read = time.perf_counter() - t0
    n = len(traj.t)
    print(f"periods {a.periods}, record_every {a.record_every}: {n} samples, {len(sec)} strobe points")
    print(f"simulate   {t_sim:8.2f} s  ({a.periods * 128 / t_sim / 1e3:.0f} k RK4 steps/s)")
    print(f"log + save {t_log:8.2f} s  ({n / t_log / 1e3:.0f} k samples/s)  file {size / 1e6:.1f} MB "
          f"({size / n:.0f} B/sample)")
    print(f"read back  {t_read:8.2f} s  (exact state, {back.q.shape})")
    print(f"ratio log+save / simulate = {t_log / t_sim:.2f}")
    record.record("bench_recording", [
        ("run", f"{a.periods} periods, every {a.record_every}. step: {n} samples, {len(sec)} strobe points"),
        ("simulate", f"{t_sim:.2f} s ({a.periods * 128 / t_sim / 1e3:.0f} k RK4 steps/s)"),
        ("log + save", f"{t_log:.2f} s ({n / t_log / 1e3:.0f} k samples/s); file {size / 1e6:.1f} MB "
                       f"({size / n:.0f} B/sample)"),
        ("read back (exact state)", f"{t_read:.2f} s"),
        ("ratio log + save / simulate", f"{t_log / t_sim:.2f}"),
    ], ("quantity", "value"), enabled=not a.no_record)


if __name__ == "__main__":
    main()
