"""Analysing a recording against simulating again (a script, not a test).

    python benchmarks/bench_from_recording.py [--points 10000] [--transient 640] [--wolf 200,500] [--out DIR]

At alpha = 58 deg (the paper's chaotic case, 128 RK4 steps a period), in one run:

* Fig. 6: `--points` strobe points after `--transient` periods. Recorded once with
  ``python -m fullcar_mj.replay --rrd fig6.rrd --periods N --record-every 128``; then timed:
  simulating again (fullcar_mj.poincare.stroboscopic_points, what ``poincare`` runs) against
  reading the recording and taking its points (shell.recorded.open_source + strobe_points, what
  ``poincare --from`` runs).
* The 7 Wolf exponents over t = 200..500 s. Recorded once with ``replay --duration 500
  --record-every 8``; timed: simulating again at every 8th step + wolf_per_coordinate (what
  ``lyapunov --wolf`` runs) against open_source + recorded.wolf.

Prints the one-time cost of recording, both times (from the recording: reading and checking the
file, then the analysis), the ratio from-recording / simulate, the file sizes, and whether both
ways give identical arrays (they must).
The rows also go into docs/benchmarks.md (benchmarks/record.py; --no-record: print only).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import record as bench_record  # first: the run's steal measurement starts here (benchmarks/record.py)

import numpy as np

import fullcar_mj as fc
from fullcar_mj import poincare, replay
from fullcar_mj.shell import cli, recorded
from fullcar_mj.studies.exponents import WOLF_EVERY, wolf_per_coordinate


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def record(path: Path, *argv) -> float:
    _, wall = timed(lambda: cli.run(replay.main, ["--rrd", str(path), *argv]))
    return wall


def fig6(folder: Path, points: int, transient: int) -> dict:
    params, road = fc.Params(), fc.Road()
    path = folder / "fig6.rrd"
    t_rec = record(path, "--periods", str(transient + points), "--record-every", "128")
    mem, t_sim = timed(lambda: poincare.stroboscopic_points(params, road, points=points, transient=transient,
                                                            kinematics="paper", steps_per_period=None))
    src, t_read = timed(lambda: recorded.open_source(path))
    got, t_take = timed(lambda: recorded.strobe_points(src, points, transient))
    same = all(np.array_equal(a, b) for a, b in zip(mem[:3], got[:3]))
    return dict(what=f"Fig. 6: {points} strobe points after {transient} periods", record=t_rec, simulate=t_sim,
                from_recording=t_read + t_take, read=t_read, identical=same, size=os.path.getsize(path))


def wolf(folder: Path, start: float, stop: float) -> dict:
    params, road = fc.Params(), fc.Road()
    path = folder / "wolf.rrd"
    t_rec = record(path, "--duration", f"{stop:g}", "--record-every", str(WOLF_EVERY))
    nt, n = round(start * road.f), round((stop - start) * road.f)

    def again():
        tr = fc.simulate(params, road, duration=(nt + n) * road.period, record_every=WOLF_EVERY)
        return wolf_per_coordinate(tr.t, tr.q, road.period, nt * road.period)
    (mem, _), t_sim = timed(again)
    src, t_read = timed(lambda: recorded.open_source(path))
    (got, _), t_take = timed(lambda: recorded.wolf(src, start, stop - start))
    return dict(what=f"Wolf x 7 coordinates, t = {start:g}..{stop:g} s", record=t_rec, simulate=t_sim,
                from_recording=t_read + t_take, read=t_read, identical=got == mem, size=os.path.getsize(path),
                bits={k: v["lambda1_bits"] for k, v in got.items()})


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--points", type=int, default=10_000)
    p.add_argument("--transient", type=int, default=640)
    p.add_argument("--wolf", default="200,500", help="Wolf window start,stop [s] (default 200,500)")
    p.add_argument("--out", default=None, help="folder for the recordings (default: a temporary folder)")
    bench_record.add_argument(p)
    a = p.parse_args()
    os.environ.setdefault("FULLCAR_NO_PROGRESS", "1")
    start, stop = (float(x) for x in a.wolf.split(","))
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(a.out or tmp)
        folder.mkdir(parents=True, exist_ok=True)
        rows = [fig6(folder, a.points, a.transient), wolf(folder, start, stop)]
    for r in rows:
        print(f"{r['what']}:\n  record once {r['record']:7.2f} s ({r['size'] / 1e6:.1f} MB)   simulate again "
              f"{r['simulate']:7.2f} s   from the recording {r['from_recording']:7.3f} s (reading it "
              f"{r['read']:.3f} s)   "
              f"ratio {r['from_recording'] / r['simulate']:.3f}   identical: {r['identical']}")
    bits = ", ".join(f"{k} {v:.3f}" for k, v in rows[1]["bits"].items() if v is not None)
    print("  Wolf [bits/s]: " + bits)
    bench_record.record("bench_from_recording", [
        (r["what"], f"{r['record']:.2f} s ({r['size'] / 1e6:.1f} MB)", f"{r['simulate']:.2f} s",
         f"{r['from_recording']:.3f} s (reading it {r['read']:.3f} s)", f"{r['from_recording'] / r['simulate']:.3f}",
         str(r["identical"])) for r in rows],
        ("analysis", "record once", "simulate again", "from the recording", "ratio", "identical arrays"),
        enabled=not a.no_record, note=f"Wolf [bits/s]: {bits}.")


if __name__ == "__main__":
    main()
