"""Wall time of the Lyapunov jobs (fullcar_mj.studies.exponents), printed.

    python benchmarks/bench_lyapunov.py              # both benchmarks, all cores
    python benchmarks/bench_lyapunov.py --threads 2 --values 36   # a shorter scan

1. lambda1 at one point (alpha = 58 deg, f = 3.2 Hz): Benettin's two trajectories through the MuJoCo
   period map, 200 s transient + 1500 s accumulated (5440 forcing periods, 128 RK4 steps each,
   2 simulations in one batch: parallelism is limited to the 2 rows).
2. The alpha scan of lambda1 over --values values (default 360, 0..359 deg) from rest, in lockstep
   in one batch (2 simulations per value, all cores): per value --scan-transient s not accumulated
   (default 62.5 s = 200 periods) and --scan-duration s accumulated (default 125 s = 400 periods;
   the stderr of one value is then ~0.01-0.03 1/s, enough to separate chaos, lambda1 ~ 0.1-0.2,
   from periodic responses, lambda1 < -0.1; see docs/lyapunov.md).
Also reported: simulation steps per second (steps of all simulations together).
The rows also go into docs/benchmarks.md (benchmarks/record.py; --no-record: print only).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import record  # noqa: E402  (first: the run's steal measurement starts here)

import numpy as np  # noqa: E402

import fullcar_mj as fc  # noqa: E402
from fullcar_mj.studies import exponents as lyap


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--threads", type=int, default=0, help="0: all cores")
    ap.add_argument("--values", type=int, default=360)
    ap.add_argument("--scan-transient", type=float, default=62.5)
    ap.add_argument("--scan-duration", type=float, default=125.0)
    ap.add_argument("--skip-point", action="store_true")
    record.add_argument(ap)
    args = ap.parse_args()
    print(f"cores: {os.cpu_count()}, threads: {args.threads or 'all'}, mujoco batch, RK4 128 steps/period")
    p = fc.Params()
    rows = []
    if not args.skip_point:
        road = fc.Road(alpha=58.0)
        t = time.perf_counter()
        r = lyap.lambda1(p, road, transient=200, duration=1500, threads=args.threads)
        wall = time.perf_counter() - t
        steps = 2 * 128 * 5440
        print(f"lambda1(alpha=58, 200 s + 1500 s): {r.lambda1:.4f} +- {r.stderr:.4f} 1/s "
              f"({r.lambda1_bits:.4f} bits/s) in {wall:.1f} s  [{steps / wall / 1e3:.0f} k sim-steps/s]")
        rows.append(("lambda1 at alpha = 58 deg, 200 s + 1500 s (2 simulations x 5440 periods)", f"{wall:.1f} s",
                     f"{steps / wall / 1e3:.0f} k",
                     f"{r.lambda1:.4f} +- {r.stderr:.4f} 1/s ({r.lambda1_bits:.4f} bits/s)"))
    values = np.arange(float(args.values)) * (360.0 / args.values)
    roads = [fc.Road(alpha=a) for a in values]
    nt, n = int(round(args.scan_transient * 3.2)), int(round(args.scan_duration * 3.2))
    t = time.perf_counter()
    m = lyap.lambda1_many(p, roads, transient=nt, periods=n, threads=args.threads)
    wall = time.perf_counter() - t
    steps = len(values) * 2 * 128 * (nt + n)
    print(f"alpha scan, {len(values)} values x ({nt} + {n}) periods x 2 simulations: {wall:.1f} s "
          f"[{steps / wall / 1e3:.0f} k sim-steps/s]; median stderr {np.nanmedian(m.stderr):.4f} 1/s; "
          f"lambda1 > 0 beyond 2 stderr: {int(np.sum(m.lambda1 > 2 * m.stderr))} values; "
          f"failed: {int((~m.ok).sum())}")
    rows.append((f"alpha scan, {len(values)} values x ({nt} + {n}) periods x 2 simulations, one batch",
                 f"{wall:.1f} s", f"{steps / wall / 1e3:.0f} k",
                 f"median stderr {np.nanmedian(m.stderr):.4f} 1/s; {int(np.sum(m.lambda1 > 2 * m.stderr))} values "
                 f"lambda1 > 2 stderr; {int((~m.ok).sum())} failed"))
    record.record("bench_lyapunov", rows, ("run", "wall", "sim-steps/s", "result"), enabled=not args.no_record)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
