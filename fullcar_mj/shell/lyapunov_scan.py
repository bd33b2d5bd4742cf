"""The lyapunov job's scan (Fig. 5): λ1 against a scanned parameter, in blocks of values run in this
process or on Dask (shell.runner), each finished block kept in a partial file so that an
interrupted scan (Ctrl-C, SIGTERM) continues with --resume where it stopped.

A batch's results depend neither on its composition nor on its thread count, so the blocks, and a
resumed scan, give the numbers of one batch of all values bit for bit.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from analysis.exponents import ManyLyapunovResult

from ..engine import settle
from ..model import ParameterError, timestep_for, unit_of
from ..studies import scan as scans
from ..studies.exponents import label_values
from . import cli, figures, output, runner

#: the per-value arrays of a ManyLyapunovResult that a partial file keeps (and its scalars)
ARRAYS = ("lambda1", "stderr", "segments", "failed_at", "states", "dt", "settled_at")
SCALARS = ("n", "d0", "renorm_every", "n_segments", "transient")


def run_scan(args, argv, params, road, transient, duration, steps_per_period, threads, d0, segments, out) -> int:
    """λ1 against the scanned parameter (Fig. 5): lyapunov_<param>.npz and .png in `out`."""
    values = cli.scan_values(args)
    runs = cli.scan_runs(args.param, values, params, road)
    ps, rs = [p for p, _ in runs], [r for _, r in runs]
    f = np.array([r.f for r in rs])
    nt = np.rint(transient * f).astype(int)
    n = np.rint(duration * f).astype(int)
    if np.any(n != n[0]) or np.any(nt != nt[0]):  # a scan over f: the lengths in periods are fixed
        nt, n = nt[:1], n[:1]
    nt, n = int(nt[0]), int(n[0])
    if n < 2 * segments:
        raise ParameterError("--duration", args.duration, f">= {2 * segments} forcing periods "
                             f"({2 * segments / f.min():.4g} s) for {segments} segments")
    keep = min(100, n)
    # lambda1_many keeps one log per value and period, and the last `keep` states of each value
    cli.check_budget("--duration/--values/--num", (duration, len(values)), memory=3 * 8 * len(values) * (n + 14 * keep),
                     folder=out, force=args.force)
    stem = f"lyapunov_{args.param}"
    runner.check_scheduler(args.scheduler)
    out = output.claim(out, (f"{stem}.npz", f"{stem}.png"), resume=args.resume)
    t0 = time.perf_counter()
    task = dict(transient=nt, periods=n, kinematics=args.kinematics, steps_per_period=steps_per_period,
                threads=threads, d0=d0, n_segments=segments, keep=keep, early_exit=args.early_exit,
                model_path=args.model)
    settings = dict(task, values=values, params=params.asdict(), road=road.asdict())
    partial = out / f"{stem}.partial.npz"
    m = len(ps)
    done, arrays, reasons, scalars = np.zeros(m, bool), {}, [""] * m, {}
    old = output.load_partial(partial, settings) if args.resume else None
    if old is not None:  # the blocks an interrupted run finished, as it finished them
        done[:] = old["done"]
        arrays = {k: old[k] for k in ARRAYS}
        reasons = [str(r) for r in old["reason"]]
        scalars = dict(old["meta"]["result"])

    def keep_block(lo, hi, r: ManyLyapunovResult):
        for k in ARRAYS:
            a = np.asarray(getattr(r, k))
            if k not in arrays:
                arrays[k] = np.full((m, *a.shape[1:]), np.nan if a.dtype.kind == "f" else 0, a.dtype)
            arrays[k][lo:hi] = a
        reasons[lo:hi] = list(r.reason)
        scalars.update({k: getattr(r, k) for k in SCALARS})
        done[lo:hi] = True
        if not done.all():
            output.save_npz(partial, output.metadata(command=output.command_line("fullcar_mj.lyapunov", argv),
                                                     **settings, result=scalars, complete=False),
                            **arrays, reason=np.array(reasons), done=done)

    with runner.Runner(args.scheduler, connect_timeout=args.connect_timeout) as run:
        ran_on = runner.describe(run)
        # in this process blocks of at least 16 values keep every thread busy; on a cluster a few
        # blocks per worker thread
        block = max(16, math.ceil(m / 4)) if run.in_process else max(1, math.ceil(m / (4 * run.parallelism)))
        key = f"lyapunov-{output.fingerprint(settings)[:16]}"
        todo = {f"{key}-{lo}": (lo, hi) for lo, hi in scans.blocks(done, block)}
        in_process = run.in_process
        bar = cli.progress(len(todo) * (nt + n) if in_process else int((~done).sum()), f"lyapunov {args.param}",
                           "period" if in_process else "value")
        tasks = [(k, dict(task, params=ps[lo:hi], roads=rs[lo:hi], **(dict(progress=lambda _: bar.update(1))
                                                                          if in_process else dict(threads=1))))
                 for k, (lo, hi) in todo.items()]

        def finished(k, r):
            keep_block(*todo[k], r)
            if in_process:  # a block whose values all stopped early: its periods not run count as done
                bar.update(max(0, (list(todo).index(k) + 1) * (nt + n) - bar.n))
            else:
                bar.update(len(r.lambda1))
        try:
            run.run(scans.lambda1_task, tasks, finished)
            cli.finish(bar, "every value settled on a stable orbit early")
        except KeyboardInterrupt:
            print(f"kept {int(done.sum())} of {m} values in {partial}; continue with --resume")
            raise
        finally:
            bar.close()
    res = ManyLyapunovResult(**{k: arrays[k] for k in ARRAYS if k != "settled_at"}, **scalars,
                             settled_at=arrays["settled_at"], reason=tuple(reasons))
    labels, period = label_values(res.states, res.lambda1, res.stderr, ~res.ok)
    spp = int(round(rs[0].period / timestep_for(ps[0], rs[0], steps_per_period)))
    meta = output.metadata(command=output.command_line("fullcar_mj.lyapunov", argv), job="lyapunov-scan",
                           param=args.param, values=values, transient_s=transient,
                           duration_s=duration, transient_periods=nt, periods=n, n_segments=segments, d0=d0,
                           method="Benettin two-trajectory through the MuJoCo period map, renormalised every period",
                           initial_state="zero at t = 0", kinematics=args.kinematics, threads=threads,
                           model=str(Path(args.model).resolve()),
                           steps_per_period=spp, params=params.asdict(), road=road.asdict(),
                           units={"lambda1": "1/s (nats/s)", "lambda1_bits": "bits/s",
                                  args.param: unit_of(args.param)},
                           wall_s=round(time.perf_counter() - t0, 3), early_exit=settle.metadata(args.early_exit),
                           failed={float(v): r for v, r in zip(values, res.reason) if r}, **ran_on)
    output.save_npz(out / f"{stem}.npz", meta, values=values, lambda1=res.lambda1, lambda1_err=res.stderr,
                    lambda1_bits=res.lambda1_bits, lambda1_err_bits=res.stderr_bits, label=labels, period=period,
                    diverged=~res.ok, strobe=res.states, param=np.array(args.param),
                    stopped=np.where(res.settled_at > 0, res.settled_at, nt + n))
    partial.unlink(missing_ok=True)  # the scan is whole: nothing left to resume
    output.save_figure(figures.lyapunov_scan(values, res.lambda1, res.stderr, labels, res.states[:, :, 0],
                                             args.param, meta, segments=res.segments), out / f"{stem}.png", meta)
    for v, r in zip(values, res.reason):
        if r:
            print(f"warning: {args.param} = {v:g}: {r}")
    counts = ", ".join(f"{k}: {int((labels == k).sum())}" for k in figures.LABEL_COLORS if (labels == k).any())
    print(f"wrote {out / (stem + '.npz')} and {out / (stem + '.png')} ({len(values)} values, "
          f"{time.perf_counter() - t0:.1f} s; {counts})")
    return 0

