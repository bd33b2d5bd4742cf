"""Speed of the frequency sweep and the wall time it predicts for the presets (a script, not a test).

    python benchmarks/bench_sweep.py              # ~20 s: 12 dwells of 5 s each way at 3-6 Hz
    python benchmarks/bench_sweep.py --dwells 40  # a longer measurement

Runs fullcar_mj.engine.stepped_sine.run_sweep (the up and the down sweep as two simulations of one mujoco.batch,
two threads) on a short grid, reports simulation steps per second (both simulations together),
and extrapolates to the default and the paper presets: steps = (frequency steps + settle dwells)
x 2 simulations x round(dwell/dt). The sweep's cost is all inside MuJoCo (per dwell, Python only
sets the road and the step, and reduces the recorded second half), so the rate carries over; the
measured rate is that of this machine under its present load. The result also goes into
docs/benchmarks.md (benchmarks/record.py; --no-record: print only).
"""

from __future__ import annotations

import argparse
import os
import time

import record  # first: the run's steal measurement starts here (benchmarks/record.py)

from fullcar_mj import sweep
from fullcar_mj.engine.stepped_sine import SweepSettings, run_sweep


def measure(dwells: int, dwell: float, threads: int) -> float:
    fmin, fmax = 3.0, 6.0
    s = SweepSettings(fmin=fmin, fmax=fmax, df=(fmax - fmin) / (dwells - 1), dwell=dwell, dt=1e-3, settle=0)
    t0 = time.perf_counter()
    res = run_sweep(s, threads=threads).result
    wall = time.perf_counter() - t0
    return 2 * res.n * s.nstep / wall


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--dwells", type=int, default=12, help="frequency steps of the measurement (default 12)")
    p.add_argument("--dwell", type=float, default=5.0, help="seconds per step of the measurement (default 5)")
    p.add_argument("--threads", type=int, default=2, help="batch threads (default 2)")
    record.add_argument(p)
    args = p.parse_args()
    measure(2, 2.0, args.threads)  # warm-up: model compile, callback load
    rate = measure(args.dwells, args.dwell, args.threads)
    print(f"cores: {os.cpu_count()}, load average: {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"sweep: {rate:,.0f} simulation steps/s (up + down, {args.threads} threads, dt = 1 ms)")
    rows = [(f"short sweep, 3-6 Hz, {args.dwells} dwells of {args.dwell:g} s each way", f"{rate / 1e3:,.0f} k steps/s",
             f"up + down, {args.threads} threads, dt = 1 ms")]
    for name, preset in sweep.PRESETS.items():
        s = SweepSettings(**{k: preset[k] for k in ("fmin", "fmax", "df", "dwell", "dt")})
        steps = (s.frequencies.size + s.settle) * 2 * s.nstep
        wall = steps / rate
        print(f"preset {name:8s}: {s.frequencies.size} steps x {s.dwell:g} s each way = {steps:.3g} "
              f"simulation steps -> about {wall:,.0f} s ({wall / 3600:.2f} h) here")
        rows.append((f"preset `{name}`, predicted at this rate", f"{wall:,.0f} s ({wall / 60:.1f} min)",
                     f"{s.frequencies.size} steps x {s.dwell:g} s each way = {steps:.3g} simulation steps"))
    record.record("bench_sweep", rows, ("quantity", "value", "how"), enabled=not args.no_record)


if __name__ == "__main__":
    main()
