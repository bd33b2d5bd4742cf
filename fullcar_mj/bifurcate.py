"""Bifurcation diagrams: stroboscopic points of all 7 coordinates against a scanned parameter.

    python -m fullcar_mj.bifurcate            # Fig. 4 of the paper: alpha = 0..359 deg

Defaults reproduce Fig. 4: f = 3.2 Hz, A = 0.06 m, beta = 9 deg, zero initial state for every value
(no continuation), 300 forcing cycles, the last 100 stroboscopic points (t_k = k/f). Any road or
vehicle parameter can be scanned. Runs go in blocks through one mujoco.batch on all cores; the
outputs are rewritten (atomically) after every block, so an interrupted run keeps what it finished.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from .engine import strobe
from .jobs import cli, figures, output, rerun_log
from .engine import settle
from .jobs.exponents import label_values, lambda1_many
from .model import COORDINATES, PARAM_UNITS, UNITS, ParameterError, timestep_for

DEFAULT_OUT = Path("results/bifurcation")
#: --lyapunov: periods run from the end state of each run to align the perturbation (not
#: accumulated), and the default number of accumulated periods (400 T = 125 s at 3.2 Hz)
ALIGN_PERIODS = 20
LYAPUNOV_PERIODS = 400


def build_parser() -> cli.ArgumentParser:
    p = cli.ArgumentParser(prog=cli.prog("fullcar_mj.bifurcate"), description=__doc__.split("\n\n")[0])
    s = p.add_argument_group("scan")
    cli.add_scan_arguments(s, default="alpha", example="10,20.5,30",
                           default_text=" (default alpha; alone it scans 0..359 deg in 1 deg steps, Fig. 4)")
    cli.option(s, "--periods", cli.Int(1), default=300, help="forcing cycles per run (default 300)")
    cli.option(s, "--keep", cli.Int(1), default=100, help="stroboscopic points kept per run (default 100)")
    s.add_argument("--lyapunov", action="store_true",
                   help=f"also lambda1 and a label per value (periodic/quasi-periodic/chaotic): lambda1 "
                        f"continues each run from its end state, {ALIGN_PERIODS} periods of alignment then "
                        "--lyapunov-periods accumulated")
    cli.option(s, "--lyapunov-periods", cli.Int(20), default=LYAPUNOV_PERIODS, help="accumulated periods of "
               "lambda1 per value (default 400 = 125 s at 3.2 Hz; docs/lyapunov.md)")
    cli.add_model_arguments(p, early_exit=True)
    rerun_log.add_arguments(p)
    cli.option(p, "--out", cli.Text("a folder"), default=str(DEFAULT_OUT), help=f"output folder (default {DEFAULT_OUT})")
    return p


OUTPUTS = ("bifurcation.npz", "bifurcation.png")


@cli.job
def main(argv: list[str] | None = None) -> int:
    args, params, road, steps_per_period, threads = cli.parse_job(build_parser(), argv)
    periods, keep = args.periods, args.keep
    if keep > periods:
        raise ParameterError("--keep", keep, f"<= --periods = {periods}")
    values = cli.scan_values(args)
    runs = cli.scan_runs(args.param, values, params, road)
    spp = [round(r.period / timestep_for(p, r, steps_per_period)) for p, r in runs][0]
    lyap_periods = args.lyapunov_periods if args.lyapunov else None
    n = len(values)
    # held at once: q, qdot (n, keep, 7), t (n, keep), and the npz written from them
    cli.check_budget("--num/--values/--keep", (n, keep), memory=3 * 8 * n * keep * 15, disk=8 * n * keep * 15,
                     folder=args.out, force=args.force)
    out = output.claim(args.out, OUTPUTS)

    q = np.full((n, keep, 7), np.nan)
    qdot = np.full((n, keep, 7), np.nan)
    t = np.full((n, keep), np.nan)
    diverged = np.zeros(n, bool)
    done = np.zeros(n, bool)
    stopped = np.full(n, periods, np.int64)  # periods simulated (early exit: fewer)
    orbit_period = np.zeros(n, np.int64)  # period of the stable orbit a run stopped on (0: none)
    orbit_lambda1 = np.full(n, np.nan)
    base_meta = dict(
        job="bifurcate", param=args.param, values=values, periods=periods, keep=keep,
        initial_state="zero", strobe="t_k = k/f", steps_per_period=spp, kinematics=args.kinematics,
        threads=threads, model=str(Path(args.model).resolve()), params=params.asdict(), road=road.asdict(),
        state_order=list(COORDINATES), units={**UNITS, args.param: PARAM_UNITS[args.param]},
        early_exit=settle.metadata(args.early_exit),
    )
    if args.lyapunov:
        base_meta["lyapunov"] = dict(method="Benettin two-trajectory through the MuJoCo period map from each "
                                     "run's end state; classify() on the kept strobe points (q, qdot)",
                                     align_periods=ALIGN_PERIODS, periods=lyap_periods, units="lambda1: 1/s")
    extra = {}  # --lyapunov: lambda1, lambda1_err, label, period
    reasons: list[str] = []

    def save(complete: bool, wall: float):
        meta = output.metadata(command=output.command_line("fullcar_mj.bifurcate", argv), **base_meta,
                               complete=complete, finished=int(done.sum()), wall_s=round(wall, 3),
                               diverged_values=values[diverged], divergence_reasons=reasons)
        output.save_npz(out / "bifurcation.npz", meta, values=values, q=q, qdot=qdot, t=t,
                        param=np.array(args.param), done=done, diverged=diverged, stopped=stopped,
                        orbit_period=orbit_period, **extra)
        return meta

    # blocks of runs keep the batch busy on all threads while letting an interrupt keep finished blocks
    block = max(16, math.ceil(n / 4))
    t0 = time.perf_counter()
    bar = cli.progress(n * periods, f"bifurcate {args.param}", "run-periods")
    try:
        for lo in range(0, n, block):
            hi = min(n, lo + block)
            ps, rs = zip(*runs[lo:hi])
            res = strobe(list(ps), list(rs), periods=periods, keep=keep, kinematics=args.kinematics,
                         steps_per_period=steps_per_period, threads=threads, early_exit=args.early_exit,
                         model_path=args.model, progress=lambda k, m=hi - lo: bar.update(m))
            q[lo:hi], qdot[lo:hi], t[lo:hi], diverged[lo:hi] = res.q, res.qdot, res.t, ~res.ok
            stopped[lo:hi], orbit_period[lo:hi], orbit_lambda1[lo:hi] = res.stopped, res.orbit_period, res.lambda1
            reasons.extend(r for r in res.reason if r)
            done[lo:hi] = True
            if hi < n:
                save(complete=False, wall=time.perf_counter() - t0)
    except KeyboardInterrupt:
        print(f"kept the {int(done.sum())} finished of {n} values in {out / 'bifurcation.npz'}")
        raise
    finally:
        bar.close()
    if args.lyapunov:
        save(complete=False, wall=time.perf_counter() - t0)
        # a value that stopped on a stable orbit has lambda1 = ln|mu|max / (k T) from its multipliers;
        # the others get Benettin's estimate, continued from their end state
        lam1, err, failed = orbit_lambda1.copy(), np.where(orbit_period > 0, 0.0, np.nan), diverged.copy()
        rest = np.flatnonzero((orbit_period == 0) & ~diverged)
        if rest.size:
            bar = cli.progress(ALIGN_PERIODS + lyap_periods, "lambda1 per value", "period")
            try:
                ps, rs = [runs[i][0] for i in rest], [runs[i][1] for i in rest]
                lam = lambda1_many(ps, rs, transient=ALIGN_PERIODS, periods=lyap_periods, q0=q[rest, -1],
                                   qdot0=qdot[rest, -1], t0=periods * np.array([r.period for r in rs]),
                                   kinematics=args.kinematics, steps_per_period=steps_per_period, threads=threads,
                                   progress=lambda k: bar.update(1), model_path=args.model)
            finally:
                bar.close()
            lam1[rest], err[rest], failed[rest] = lam.lambda1, lam.stderr, ~lam.ok
        label, period = label_values(np.concatenate([q, qdot], axis=2), lam1, err, failed)
        extra.update(lambda1=lam1, lambda1_err=err, label=label, period=period)
    meta = save(complete=True, wall=time.perf_counter() - t0)
    output.save_figure(figures.bifurcation(values, q, args.param, meta, labels=extra.get("label")),
                       out / "bifurcation.png", meta)
    if rerun_log.wanted(args):
        with rerun_log.open_recording(args.rrd, args.spawn, meta=meta,
                                      blueprint=rerun_log.bifurcation_blueprint(args.param)) as rec:
            rerun_log.log_bifurcation(rec, values, q, args.param)
    for r in reasons:
        print(f"warning: {r}")
    print(f"wrote {out / 'bifurcation.npz'} and {out / 'bifurcation.png'} ({n} values, "
          f"{time.perf_counter() - t0:.1f} s, {int(diverged.sum())} diverged, {int((orbit_period > 0).sum())} "
          f"stopped early on a stable orbit)")
    return 0


if __name__ == "__main__":
    raise SystemExit(cli.run(main))
