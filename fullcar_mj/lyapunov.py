"""Largest Lyapunov exponent of the full car at one parameter point, or against a scanned parameter.

    python -m fullcar_mj.lyapunov                         # alpha = 58 deg, f = 3.2 Hz, t = 200..1700 s
    python -m fullcar_mj.lyapunov --wolf --spectrum       # + Wolf per coordinate (paper), QR spectrum
    python -m fullcar_mj.lyapunov --param alpha --start 34 --stop 136 --num 103   # Fig. 5

One point: lambda1 by Benettin's two-trajectory method through the MuJoCo period map (renormalised
every forcing period, d0 = 1e-8 in the public state norm), from rest at t = 0, the first
--transient seconds not accumulated, then --duration seconds; the uncertainty is the standard error
of 10 consecutive segments. Writes lyapunov.json (and lyapunov.png, the running estimate).
--wolf adds Wolf et al.'s estimate from each coordinate's time series over the same window, next
to the paper's values; --spectrum adds the QR spectrum from MuJoCo finite-difference tangent maps.

A scan (--param with --start/--stop/--num or --values): every value from rest at t = 0, two
simulations per value, all in one mujoco.batch on all cores; writes lyapunov_<param>.npz/.png with
lambda1, its error, and the classification of the reference trajectory's last strobe points.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from analysis.exponents import lyapunov, lyapunovspectrum

from .engine import FD_EPS, period_map, simulate, tangent_map
from .shell import cli, figures, lyapunov_scan, output, recorded, runner
from .reproduction import paper
from .studies.exponents import WOLF_EVERY, wolf_per_coordinate
from .model import COORDINATES, UNITS, ParameterError, timestep_for

DEFAULT_OUT = Path("results/lyapunov")


def build_parser() -> cli.ArgumentParser:
    p = cli.ArgumentParser(prog=cli.prog("fullcar_mj.lyapunov"), description=__doc__.split("\n\n")[0])
    g = p.add_argument_group("exponent")
    cli.option(g, "--transient", cli.Real(0.0, cli.MAX_SECONDS, unit="s"), default=200.0,
               help="seconds run first, not accumulated (default 200, the paper's)")
    cli.option(g, "--duration", cli.Real(0.0, cli.MAX_SECONDS, lo_open=True, unit="s"), default=1500.0,
               help="seconds accumulated after the transient (default 1500)")
    cli.option(g, "--segments", cli.Int(2, 10**4), default=10, help="segments for the standard error (default 10)")
    cli.option(g, "--d0", cli.Real(2e-14, 1e-2, lo_open=True), default=1e-8,
               help="separation of the two trajectories (default 1e-8)")
    g.add_argument("--spectrum", action="store_true", help="also the QR spectrum (MuJoCo FD tangent maps)")
    g.add_argument("--wolf", action="store_true", help="also Wolf et al. (1985) per coordinate, as the paper")
    recorded.add_argument(g, "Wolf per coordinate (--wolf; nothing else)")
    cli.add_scan_arguments(p.add_argument_group("scan (Fig. 5)"), default=None, example="40,58,120")
    cli.add_model_arguments(p, early_exit=True)
    runner.add_arguments(p, default=None)
    cli.option(p, "--out", cli.Text("a folder"), default=str(DEFAULT_OUT), help=f"output folder (default {DEFAULT_OUT})")
    p.add_argument("--resume", action="store_true", help="with --param: continue an interrupted scan from the values "
                   "it finished (kept in --out/lyapunov_<param>.partial.npz, same settings)")
    return p


def _counted(fn, bar):
    def wrapped(x):
        out = fn(x)
        bar.update(1)
        return out
    return wrapped


@cli.job
def main(argv: list[str] | None = None) -> int:
    args, params, road, steps_per_period, threads = cli.parse_job(build_parser(), argv)
    if args.source is not None:
        return recorded.wolf_job(build_parser(), args, argv, paper_bits=paper.WOLF_BITS)
    transient, duration, segments, d0 = args.transient, args.duration, args.segments, args.d0
    if args.param is not None:
        if args.spectrum or args.wolf:
            raise ParameterError("--spectrum/--wolf", "with --param", "only at one parameter point (no --param)")
        return lyapunov_scan.run_scan(args, argv, params, road, transient, duration, steps_per_period, threads, d0,
                                      segments, args.out)
    if args.start is not None or args.stop is not None or args.num is not None or args.values is not None:
        raise ParameterError("--start/--stop/--num/--values", "without --param", "only with --param")
    if args.scheduler is not None:
        raise ParameterError("--scheduler", args.scheduler, "only with --param (one point runs in this process)")
    if args.resume:
        raise ParameterError("--resume", True, "only with --param (a scan keeps its finished values; one point does not)")

    nt, n = int(round(transient * road.f)), int(round(duration * road.f))
    if n < 2 * segments:
        raise ParameterError("--duration", args.duration, f">= {2 * segments} forcing periods "
                             f"({2 * segments / road.f:.4g} s at f = {road.f:g} Hz) for {segments} segments")
    samples = (nt + n) * road.period / timestep_for(params, road, steps_per_period) / WOLF_EVERY if args.wolf else 0
    cli.check_budget("--transient/--duration", (transient, duration), memory=3 * 8 * (n * (1 + 14 * args.spectrum) + 15 * samples),
                     folder=args.out, force=args.force)
    out = output.claim(args.out, ("lyapunov.json", "lyapunov.png"))
    t0 = time.perf_counter()
    step = period_map(params, road, kinematics=args.kinematics, steps_per_period=steps_per_period,
                      threads=threads, model_path=args.model)
    x0 = np.zeros(14)
    bar = cli.progress(nt + n, "lambda1 (two trajectories)", "period")
    try:
        res = lyapunov(_counted(step, bar), x0, road.period, n, d0=d0, transient=nt, n_segments=segments)
    finally:
        bar.close()
    if not res.ok:
        raise ParameterError("the run", "lambda1", "a finite exponent", res.reason)
    result = dict(
        lambda1=res.lambda1, lambda1_bits=res.lambda1_bits, lambda1_err=res.stderr,
        lambda1_err_bits=res.stderr_bits,
        units="lambda1, lambda1_err: nats/s (1/s); *_bits: bits/s (1 bit = ln 2 nats)",
        method=("Benettin two-trajectory (analysis.exponents.lyapunov) through the MuJoCo period map, "
                f"renormalised to d0 = {d0:g} every forcing period; error = standard error of {segments} segments"),
        transient_s=transient, duration_s=duration, transient_periods=nt, periods=n, n_segments=segments,
        d0=d0, segments=res.segments, wall_s={"lambda1": round(time.perf_counter() - t0, 3)},
    )
    if args.wolf:
        tw = time.perf_counter()
        bar = cli.progress(7, "Wolf per coordinate", "signal")
        try:
            tr = simulate(params, road, duration=(nt + n) * road.period, kinematics=args.kinematics,
                          steps_per_period=steps_per_period, record_every=WOLF_EVERY, model_path=args.model)
            result["wolf"], result["wolf_settings"] = wolf_per_coordinate(tr.t, tr.q, road.period, nt * road.period,
                                                                          paper_bits=paper.WOLF_BITS, progress=bar.update)
        finally:
            bar.close()
        result["wall_s"]["wolf"] = round(time.perf_counter() - tw, 3)
    if args.spectrum:
        ts = time.perf_counter()
        tangent = tangent_map(params, road, kinematics=args.kinematics, steps_per_period=steps_per_period,
                              threads=threads, model_path=args.model)
        bar = cli.progress(nt + n, "QR spectrum (MuJoCo FD tangent maps)", "period")
        try:
            sp = lyapunovspectrum(_counted(tangent, bar), x0, road.period, n, transient=nt, n_segments=segments)
        finally:
            bar.close()
        result["spectrum"] = dict(exponents=sp.exponents, exponents_bits=sp.exponents_bits, stderr=sp.stderr,
                                  stderr_bits=sp.stderr_bits, sum=sp.sum, sum_stderr=sp.sum_stderr,
                                  method=f"QR on centred-FD tangent maps of one period (eps = {FD_EPS:g} x "
                                         "(0.1 positions, 1 rates)), analysis.exponents.lyapunovspectrum",
                                  reason=sp.reason)
        result["wall_s"]["spectrum"] = round(time.perf_counter() - ts, 3)
    meta = output.metadata(command=output.command_line("fullcar_mj.lyapunov", argv), job="lyapunov",
                           transient_s=transient, duration_s=duration, kinematics=args.kinematics,
                           steps_per_period=step.steps_per_period, threads=threads, initial_state="zero at t = 0",
                           model=str(Path(args.model).resolve()),
                           params=params.asdict(), road=road.asdict(), state_order=list(COORDINATES), units=UNITS)
    result["meta"] = meta
    output.save_json(out / "lyapunov.json", result)
    output.save_figure(figures.lyapunov_running(res, meta), out / "lyapunov.png", meta)
    print(f"lambda1 = {res.lambda1:.5f} +- {res.stderr:.5f} nats/s = {res.lambda1_bits:.5f} +- "
          f"{res.stderr_bits:.5f} bits/s  (alpha = {road.alpha:g} deg, f = {road.f:g} Hz; "
          f"{transient:g} s transient, {n * road.period:g} s accumulated)")
    if args.wolf:
        for name, w in result["wolf"].items():
            val = "n/a" if w["lambda1_bits"] is None else f"{w['lambda1_bits']:.4f} +- {w['stderr_bits']:.4f}"
            print(f"  Wolf {name:6s}: {val} bits/s   (paper {w['paper_bits']:.3f})")
    if args.spectrum:
        sp = result["spectrum"]
        print(f"  QR spectrum [1/s] (sum {sp['sum']:.4f}; 'zero' = within 2 standard errors of 0: a forced "
              "system has no neutral direction, so such an exponent is an estimate that has not converged "
              "away from 0, not evidence of hyperchaos):")
        for i, (x, e) in enumerate(zip(sp["exponents"], sp["stderr"]), start=1):
            sign = "positive" if x > 2 * e else "negative" if x < -2 * e else "zero"
            print(f"    lambda{i:<2d} = {x:+.4f} ± {e:.4f}  ({sign})")
    print(f"wrote {out / 'lyapunov.json'} and {out / 'lyapunov.png'} ({time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(cli.run(main))
