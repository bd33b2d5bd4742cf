"""Points per second of a chaos map through the Dask local cluster, against the same grid in one
in-process mujoco.batch, and 2 workers against 1, measured in one run and printed as ratios.

    python benchmarks/bench_chaosmap.py                       # 12 x 4 points, tiles of 4 (a few s each)
    python benchmarks/bench_chaosmap.py --nx 24 --ny 4 --tile-points 8

1. in process: studies.scan.label_runs on every point at once, one batch on --threads threads (what a
   single big bifurcate --lyapunov would do);
2. the map's tiles (studies.scan.map_tile, tiles of --tile-points points, one thread each) through
   shell.runner on a LocalCluster of 2 worker processes, each finished tile written to a map.zarr
   (shell.maps.MapStore) as the job does; the cluster's start (and each worker's first, tiny run,
   which loads the model, the callback and scipy: once per process) is timed apart;
3. the same on a LocalCluster of 1 worker.
Targets (issue): cluster overhead <= 10 % (2 / 1 >= 0.9 in points per second), 2 workers >= 1.7 x 1.
The numbers of 1-3 are checked to be identical (labels, periods) and lambda1 equal to 1e-12.
The rows also go into docs/benchmarks.md (benchmarks/record.py; --no-record: print only).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import record  # noqa: E402  (first: the run's steal measurement starts here)

import numpy as np  # noqa: E402

import fullcar_mj as fc  # noqa: E402
from fullcar_mj.model import with_value  # noqa: E402
from fullcar_mj.shell import maps, runner  # noqa: E402
from fullcar_mj.studies import scan  # noqa: E402


def _cpu(pids) -> float:
    import psutil
    return sum(sum(psutil.Process(p).cpu_times()[:2]) for p in pids)


def warm() -> None:
    """One tiny labelled run: the first call in a process loads the model, the callback and scipy's
    spatial module; each phase is timed after it (printed apart as the start)."""
    scan.label_runs([(fc.Params(), fc.Road())], scan.ScanSettings(periods=8, keep=4, lyapunov_periods=20, threads=1))


def cluster_run(workers: int, tasks, grid, shape, path) -> tuple[float, float, float, dict]:
    """(start s, run s, CPU s of the workers, results by key) of the tiles on a LocalCluster of
    `workers` processes."""
    t0 = time.perf_counter()
    with runner.Runner("local", workers=workers, dashboard=False) as run:
        run.client.run(warm)
        started = time.perf_counter() - t0
        pids = list(run.client.run(os.getpid).values())
        cpu0 = _cpu(pids)
        (xname, xs), (yname, ys) = grid
        store = maps.MapStore(path, grid[0], grid[1], ("none",), shape)
        store.create({"benchmark": True})
        results = {}

        def finished(key, res):
            ysl, xsl = tasks[key][1]
            store.write(ysl, xsl, res)
            results[key] = res

        t1 = time.perf_counter()
        run.run(scan.map_tile, [(k, arg) for k, (arg, _) in tasks.items()], finished)
        return started, time.perf_counter() - t1, _cpu(pids) - cpu0, results


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--nx", type=int, default=12, help="alpha values over 0..360 deg (default 12)")
    ap.add_argument("--ny", type=int, default=4, help="f values from 3.0 Hz by 0.2 Hz (default 4)")
    ap.add_argument("--tile-points", type=int, default=4)
    ap.add_argument("--periods", type=int, default=300)
    ap.add_argument("--keep", type=int, default=100)
    ap.add_argument("--lyapunov-periods", type=int, default=400)
    ap.add_argument("--threads", type=int, default=2, help="threads of the in-process batch (default 2)")
    record.add_argument(ap)
    args = ap.parse_args()
    xs = np.arange(args.nx) * (360.0 / args.nx)
    ys = 3.0 + 0.2 * np.arange(args.ny)
    grid = (("alpha", xs), ("f", ys))
    n = len(xs) * len(ys)
    s = scan.ScanSettings(periods=args.periods, keep=args.keep, lyapunov_periods=args.lyapunov_periods,
                          threads=args.threads)
    p, r = fc.Params(), fc.Road()
    print(f"cores: {os.cpu_count()}; grid alpha x f = {len(xs)} x {len(ys)} = {n} points; {args.periods} periods "
          f"from rest, lambda1 over {scan.ALIGN_PERIODS} + {args.lyapunov_periods}; load average "
          f"{os.getloadavg()[0]:.1f} (other processes share these cores)")

    warm()
    t, c = time.perf_counter(), time.process_time()
    runs = [with_value(*with_value(p, r, "f", y), "alpha", x) for y in ys for x in xs]
    ref = scan.label_runs(runs, s)
    wall_batch, cpu_batch = time.perf_counter() - t, time.process_time() - c
    print(f"1. in process, one batch of {n} points on {args.threads} threads: {wall_batch:.1f} s "
          f"= {n / wall_batch:.2f} points/s; {cpu_batch:.1f} CPU s (= {cpu_batch / wall_batch:.2f} cores obtained)")
    rows = [(f"in process, one batch, {args.threads} threads", "-", f"{wall_batch:.1f} s", f"{n / wall_batch:.2f}",
             f"{cpu_batch:.1f}", f"{cpu_batch / wall_batch:.2f}")]

    shape = scan.tile_shape(len(xs), len(ys), args.tile_points, "none", True)
    tasks = {}
    for i, j, ysl, xsl in scan.tiles(len(ys), len(xs), shape):
        arg = dict(settings=scan.ScanSettings(periods=args.periods, keep=args.keep,
                                              lyapunov_periods=args.lyapunov_periods, threads=1),
                   params=p, road=r, x=("alpha", xs[xsl]), y=("f", ys[ysl]))
        tasks[f"bench-{i}-{j}"] = (arg, (ysl, xsl))
    walls, cpus = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for workers in (2, 1):
            start, wall, cpu, results = cluster_run(workers, tasks, grid, shape, Path(tmp) / f"w{workers}.zarr")
            walls[workers], cpus[workers] = wall, cpu
            lab = np.zeros((len(ys), len(xs)), np.int8)
            lam = np.zeros((len(ys), len(xs)))
            for key, res in results.items():
                ysl, xsl = tasks[key][1]
                lab[ysl, xsl], lam[ysl, xsl] = res["label"][0], res["lambda1"][0]
            codes = np.array([scan.LABEL_CODES.index(x) for x in ref.label]).reshape(lab.shape)
            assert np.array_equal(lab, codes), "labels differ from the in-process batch"
            np.testing.assert_allclose(lam.ravel(), ref.lambda1, rtol=1e-12, atol=0)
            print(f"{4 - workers}. LocalCluster, {workers} worker(s), {len(tasks)} tiles of {shape[0]} x {shape[1]} "
                  f"(~{wall * workers / len(tasks):.1f} s each): start {start:.1f} s, tiles {wall:.1f} s = "
                  f"{n / wall:.2f} points/s; workers' CPU {cpu:.1f} s (= {cpu / wall:.2f} cores obtained); "
                  "same labels and lambda1 as 1.")
            rows.append((f"LocalCluster, {workers} worker(s), {len(tasks)} tiles of {shape[0]} x {shape[1]}",
                         f"{start:.1f} s", f"{wall:.1f} s", f"{n / wall:.2f}", f"{cpu:.1f}", f"{cpu / wall:.2f}"))
    print(f"cluster (2 workers) / one in-process batch ({args.threads} threads), points per second: "
          f"{wall_batch / walls[2]:.3f}  (target >= 0.9: overhead <= 10 %); per CPU second: "
          f"{cpu_batch / cpus[2]:.3f}")
    print(f"2 workers / 1 worker, points per second: {walls[1] / walls[2]:.3f}  (target >= 1.7); cores obtained "
          f"{cpus[2] / walls[2]:.2f} vs {cpus[1] / walls[1]:.2f}; load average now {os.getloadavg()[0]:.1f}")
    print("(on a shared machine the wall ratios measure the cores the other processes left; the CPU-second "
          "ratio is the runner's own overhead)")
    record.record("bench_chaosmap", rows, ("run", "start", "tiles", "points/s", "CPU s", "cores obtained"),
                  enabled=not args.no_record,
                  note=f"{len(xs)} x {len(ys)} = {n} points (alpha x f), {args.periods} periods from rest. "
                       f"Cluster (2 workers) / in-process batch, points per second: {wall_batch / walls[2]:.3f} "
                       f"(target >= 0.9), per CPU second: {cpu_batch / cpus[2]:.3f}; 2 workers / 1 worker, "
                       f"points per second: {walls[1] / walls[2]:.3f} (target >= 1.7). Labels identical, lambda1 "
                       "within 1e-12 in all three.")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
