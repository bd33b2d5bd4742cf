"""Speed of the continuation of periodic orbits (studies.orbits on engine.ParameterTangent), printed.

    python benchmarks/bench_continuation.py               # alpha 0-360 deg branch, all cores
    python benchmarks/bench_continuation.py --f-branch    # also f 2.5-6 Hz at alpha = 58 deg (minutes)

1. One call of the tangent (x, p) -> (P(x), D_x P, D_p P): 31 one-period simulations in one batch.
2. The period-1 orbit of Fig. 4 continued all the way round in alpha: from 180 to 360 and from 180 to
   0 deg at f = 3.2 Hz (the reproduction's orbits_alpha stage without --switch); target <= 60 s.
3. (--f-branch) the orbit of Fig. 3 from 2.5 to 6 Hz at alpha = 58 deg, period doublings not followed.
Reported: points, tangent calls, seconds per point and per call; the located bifurcations.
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

from fullcar_mj.engine import ParameterTangent  # noqa: E402
from fullcar_mj.studies import orbits
from fullcar_mj.model import Params, Road  # noqa: E402


def branch(param, start, stops, road, threads):
    x0 = orbits.start_state(Params(), road, settle=300, threads=threads)
    t = time.perf_counter()
    brs = orbits.branches(Params(), road, param, start, stops, x0, threads=threads)
    wall = time.perf_counter() - t
    n = sum(len(b.values) for b in brs)
    calls = sum(b.tangent_calls for b in brs)
    found = "; ".join(f"{s.kind} {s.value:.4f}" for b in brs for s in sorted(b.special, key=lambda s: s.value))
    print(f"{param} {start:g} -> {', '.join(f'{s:g}' for s in stops)}: {n} points, {calls} tangent calls in "
          f"{wall:.1f} s = {wall / n:.3f} s per point, {1e3 * wall / calls:.1f} ms per call "
          f"({'all ok' if all(b.ok for b in brs) else 'NOT ok: ' + '; '.join(b.reason for b in brs)})")
    print(f"  bifurcations: {found}")
    row = (f"{param} {start:g} -> {', '.join(f'{s:g}' for s in stops)}", str(n), str(calls), f"{wall:.1f} s",
           f"{wall / n:.3f} s", f"{1e3 * wall / calls:.1f} ms", found or "-")
    return wall, row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--threads", type=int, default=0, help="0: all cores")
    ap.add_argument("--f-branch", action="store_true", help="also the f branch 2.5-6 Hz (minutes)")
    record.add_argument(ap)
    args = ap.parse_args()
    print(f"cores: {os.cpu_count()}, threads: {args.threads or 'all'}, RK4 128 steps per period")
    road = Road(alpha=180.0)
    tangent = ParameterTangent(Params(), road, "alpha", threads=args.threads)
    x = orbits.start_state(Params(), road, settle=300, threads=args.threads)
    tangent(x, 180.0)
    t = time.perf_counter()
    for _ in range(20):
        tangent(x, 180.0)
    per_call = (time.perf_counter() - t) / 20
    print(f"one tangent call (31 one-period simulations in one batch): {1e3 * per_call:.1f} ms")
    rows = [("one tangent call (31 one-period simulations in one batch)", "-", "1", "-", "-",
             f"{1e3 * per_call:.1f} ms", "-")]
    wall, row = branch("alpha", 180.0, [360.0, 0.0], road, args.threads)
    rows.append(row)
    print(f"alpha 0-360 deg branch: {wall:.1f} s (target <= 60 s: {'met' if wall <= 60 else 'NOT met'})")
    if args.f_branch:
        rows.append(branch("f", 2.5, [6.0], Road(f=2.5), args.threads)[1])
    record.record("bench_continuation", rows,
                  ("run", "points", "tangent calls", "wall", "per point", "per call", "bifurcations"),
                  enabled=not args.no_record,
                  note=f"Target for the alpha branch: <= 60 s ({'met' if wall <= 60 else 'not met'}).")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
