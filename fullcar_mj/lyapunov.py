"""Largest Lyapunov exponent of the full car at one parameter point, or against a swept parameter.

    python -m fullcar_mj.lyapunov                         # alpha = 58 deg, f = 3.2 Hz, t = 200..1700 s
    python -m fullcar_mj.lyapunov --wolf --spectrum       # + Wolf per coordinate (paper), QR spectrum
    python -m fullcar_mj.lyapunov --param alpha --start 34 --stop 136 --num 103   # Fig. 5

One point: lambda1 by Benettin's two-trajectory method through the MuJoCo period map (renormalised
every forcing period, d0 = 1e-8 in the public state norm), from rest at t = 0, the first
--transient seconds not accumulated, then --duration seconds; the uncertainty is the standard error
of 10 consecutive segments. Writes lyapunov.json (and lyapunov.png, the running estimate).
--wolf adds Wolf et al.'s estimate from each coordinate's time series over the same window, next
to the paper's values; --spectrum adds the QR spectrum from MuJoCo finite-difference tangent maps.

A sweep (--param with --start/--stop/--num or --values): every value from rest at t = 0, two
simulations per value, all in one mujoco.batch on all cores; writes lyapunov_<param>.npz/.png with
lambda1, its error, and the classification of the reference trajectory's last strobe points.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from analysis import lyapunov as alyap
from analysis.classify import classify

from fullcar_mj import cli, io, lyap
from fullcar_mj.bifurcate import parse_values, runs_for
from fullcar_mj.errors import ParameterError
from fullcar_mj.model import timestep_for
from fullcar_mj.params import COORDINATES, UNITS
from fullcar_mj.simulation import simulate

DEFAULT_OUT = Path("results/lyapunov")
#: Zhu & Ishitobi (2006) section 4, Wolf's algorithm on t = 200..1700 s, bits/s
PAPER_WOLF_BITS = {"z_s": 0.128, "phi": 0.001, "theta": 0.013, "z_fl": 0.087, "z_fr": 0.043,
                   "z_rl": 0.501, "z_rr": 0.172}
#: Wolf settings (docs/lyapunov.md): the series is sampled every WOLF_EVERY RK4 steps (16 samples per
#: period at the default 128 steps), embedded in WOLF_DIM dimensions with delay T/4, and evolved for
#: one forcing period between replacements
WOLF_EVERY, WOLF_DIM = 8, 6
_UNITS = {"A": "m", "f": "Hz", "alpha": "deg", "beta": "deg"}
_COLORS = {"chaotic": "tab:red", "quasi-periodic": "tab:orange", "periodic": "tab:blue", "divergent": "k"}


def _seconds(name: str, text, positive: bool) -> float:
    allowed = "> 0 s" if positive else ">= 0 s"
    try:
        x = float(str(text))
    except ValueError:
        raise ParameterError(name, text, allowed) from None
    if not np.isfinite(x) or x < 0 or (positive and x == 0):
        raise ParameterError(name, text, allowed)
    return x


def build_parser() -> cli.ArgumentParser:
    p = cli.ArgumentParser(prog="python -m fullcar_mj.lyapunov", description=__doc__.split("\n\n")[0])
    g = p.add_argument_group("exponent")
    g.add_argument("--transient", default="200", help="seconds run first, not accumulated (default 200, the paper's)")
    g.add_argument("--duration", default="1500", help="seconds accumulated after the transient (default 1500)")
    g.add_argument("--segments", default="10", help="segments for the standard error (default 10)")
    g.add_argument("--d0", default="1e-8", help="separation of the two trajectories (default 1e-8)")
    g.add_argument("--spectrum", action="store_true", help="also the QR spectrum (MuJoCo FD tangent maps)")
    g.add_argument("--wolf", action="store_true", help="also Wolf et al. (1985) per coordinate, as the paper")
    s = p.add_argument_group("sweep (Fig. 5)")
    s.add_argument("--param", default=None, help="swept parameter: " + ", ".join(cli.sweepable()))
    s.add_argument("--start", default=None)
    s.add_argument("--stop", default=None, help="inclusive")
    s.add_argument("--num", default=None)
    s.add_argument("--values", default=None, help="explicit values, e.g. 40,58,120")
    cli.add_model_arguments(p)
    p.add_argument("--out", default=str(DEFAULT_OUT), help=f"output folder (default {DEFAULT_OUT})")
    return p


def _counted(fn, bar):
    def wrapped(x):
        out = fn(x)
        bar.update(1)
        return out
    return wrapped


def _wolf(params, road, args, transient, duration, steps_per_period, bar) -> tuple[dict, dict]:
    tr = simulate(params, road, duration=transient + duration, kinematics=args.kinematics,
                  steps_per_period=steps_per_period, record_every=WOLF_EVERY, model_path=args.model)
    sel = tr.t >= transient - 1e-9
    dt = WOLF_EVERY * tr.timestep
    per = max(1, int(round(road.period / dt)))
    settings = dict(sample_dt_s=dt, dim=WOLF_DIM, tau_samples=max(1, per // 4), evolve_samples=per,
                    window_s=[transient, transient + duration], samples=int(sel.sum()),
                    max_scale="0.1 x peak-to-peak", min_scale="1e-3 x peak-to-peak", max_angle_rad=0.3)
    out = {}
    for j, name in enumerate(COORDINATES):
        try:
            w = alyap.wolf(tr.q[sel, j], dt, dim=WOLF_DIM, tau=settings["tau_samples"], evolve=per)
            out[name] = dict(lambda1_bits=w.lambda1_bits, stderr_bits=w.stderr_bits, lambda1=w.lambda1,
                             stderr=w.stderr, paper_bits=PAPER_WOLF_BITS[name], reason=w.reason)
        except ValueError as e:  # e.g. a constant signal (a coordinate that is not excited)
            out[name] = dict(lambda1_bits=None, stderr_bits=None, lambda1=None, stderr=None,
                             paper_bits=PAPER_WOLF_BITS[name], reason=str(e))
        bar.update(1)
    return out, settings


def plot_running(res, meta, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(res.times, res.running, color="k", lw=1)
    ax.axhline(res.lambda1, color="tab:red", lw=0.8,
               label=f"lambda1 = {res.lambda1:.4f} +- {res.stderr:.4f} 1/s ({res.lambda1_bits:.4f} bits/s)")
    ax.axhline(0, color="0.6", lw=0.5)
    tail = res.running[len(res.running) // 20:]  # the first 5 % are O(1/t) noise: keep them off the scale
    if tail.size:
        lo, hi = min(tail.min(), 0.0), max(tail.max(), 0.0)
        ax.set_ylim(lo - 0.2 * (hi - lo + 1e-3), hi + 0.2 * (hi - lo + 1e-3))
    ax.set_xlabel("accumulation time after the transient [s]")
    ax.set_ylabel("running lambda1 [1/s]")
    road = meta["road"]
    ax.set_title(f"alpha = {road['alpha']:g} deg, f = {road['f']:g} Hz, A = {road['A']:g} m, beta = {road['beta']:g} deg",
                 fontsize=10)
    ax.legend(fontsize=9)
    fig.tight_layout()
    io.save_figure(fig, path, meta)
    plt.close(fig)


def plot_sweep(values, lam, err, labels, strobe_zs, param, meta, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    unit = _UNITS.get(param, "")
    for lab, col in _COLORS.items():
        sel = labels == lab
        if not sel.any():
            continue
        k = strobe_zs.shape[1]
        a1.plot(np.repeat(values[sel], k), strobe_zs[sel].ravel(), ",", color=col, alpha=0.8)
        a2.errorbar(values[sel], lam[sel], yerr=err[sel], fmt=".", ms=3, lw=0.6, color=col, label=lab)
    a1.set_ylabel("z_s at t = k/f [m]")
    a1.set_title("(a) stroboscopic points of the reference trajectory", loc="left", fontsize=10)
    a2.axhline(0, color="0.5", lw=0.5)
    a2.set_ylabel("lambda1 [1/s]")
    a2.set_xlabel(f"{param} [{unit}]")
    a2.set_title(f"(b) largest Lyapunov exponent ({meta['transient_s']:g} s transient, "
                 f"{meta['duration_s']:g} s accumulated)", loc="left", fontsize=10)
    a2.legend(fontsize=8)
    road = meta["road"]
    fig.suptitle(f"A = {road['A']:g} m, f = {road['f']:g} Hz, beta = {road['beta']:g} deg"
                 + ("" if param == "alpha" else f", alpha = {road['alpha']:g} deg"), fontsize=10)
    fig.tight_layout()
    io.save_figure(fig, path, meta)
    plt.close(fig)


def _sweep(args, argv, params, road, transient, duration, steps_per_period, threads, d0, segments, out):
    values = parse_values(args)
    runs = runs_for(args.param, values, params, road)
    ps, rs = [p for p, _ in runs], [r for _, r in runs]
    f = np.array([r.f for r in rs])
    nt = np.rint(transient * f).astype(int)
    n = np.rint(duration * f).astype(int)
    if np.any(n != n[0]) or np.any(nt != nt[0]):  # a sweep over f: the lengths in periods are fixed
        nt, n = nt[:1], n[:1]
    nt, n = int(nt[0]), int(n[0])
    if n < 2 * segments:
        raise ParameterError("--duration", args.duration, f">= {2 * segments} forcing periods "
                             f"({2 * segments / f.min():.4g} s) for {segments} segments")
    keep = min(100, n)
    t0 = time.perf_counter()
    bar = cli.progress(nt + n, f"lyapunov {args.param}", "period")
    try:
        res = lyap.lambda1_many(ps, rs, transient=nt, periods=n, kinematics=args.kinematics,
                                steps_per_period=steps_per_period, threads=threads, d0=d0,
                                n_segments=segments, keep=keep, progress=lambda k: bar.update(1),
                                model_path=args.model)
    finally:
        bar.close()
    labels, period = [], np.zeros(len(values), int)
    for i in range(len(values)):
        if res.reasons[i]:
            labels.append("divergent")
            continue
        c = classify(res.strobe[i], res.lambda1[i], res.stderr[i])
        labels.append(c.label)
        period[i] = c.period or 0
    labels = np.array(labels)
    spp = int(round(rs[0].period / timestep_for(ps[0], rs[0], steps_per_period)))
    meta = io.metadata(command=io.command_line("fullcar_mj.lyapunov", argv), job="lyapunov-sweep", param=args.param, values=values, transient_s=transient,
                       duration_s=duration, transient_periods=nt, periods=n, n_segments=segments, d0=d0,
                       method="Benettin two-trajectory through the MuJoCo period map, renormalised every period",
                       initial_state="zero at t = 0", kinematics=args.kinematics, threads=threads,
                       model=str(Path(args.model).resolve()),
                       steps_per_period=spp, params=params.asdict(), road=road.asdict(),
                       units={"lambda1": "1/s (nats/s)", "lambda1_bits": "bits/s", args.param: _UNITS.get(args.param, "SI")},
                       wall_s=round(time.perf_counter() - t0, 3),
                       failed={float(v): r for v, r in zip(values, res.reasons) if r})
    stem = f"lyapunov_{args.param}"
    io.save_npz(out / f"{stem}.npz", meta, values=values, lambda1=res.lambda1, lambda1_err=res.stderr,
                lambda1_bits=res.lambda1_bits, lambda1_err_bits=res.stderr_bits, label=labels, period=period,
                diverged=np.array([bool(r) for r in res.reasons]), strobe=res.strobe, param=np.array(args.param))
    plot_sweep(values, res.lambda1, res.stderr, labels, res.strobe[:, :, 0], args.param, meta, out / f"{stem}.png")
    for v, r in zip(values, res.reasons):
        if r:
            print(f"warning: {args.param} = {v:g}: {r}")
    counts = ", ".join(f"{k}: {int((labels == k).sum())}" for k in _COLORS if (labels == k).any())
    print(f"wrote {out / (stem + '.npz')} and {out / (stem + '.png')} ({len(values)} values, "
          f"{time.perf_counter() - t0:.1f} s; {counts})")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    params, road = cli.model_from_args(args)
    steps_per_period, threads = cli.numerics_from_args(args)
    transient = _seconds("--transient", args.transient, positive=False)
    duration = _seconds("--duration", args.duration, positive=True)
    segments = cli.parse_int("--segments", args.segments, 2)
    try:
        d0 = float(args.d0)
    except ValueError:
        raise ParameterError("--d0", args.d0, "a number in (2e-14, 1e-2]") from None
    if not (np.isfinite(d0) and 2e-14 < d0 <= 1e-2):
        raise ParameterError("--d0", args.d0, "a number in (2e-14, 1e-2]")
    out = Path(args.out)
    if args.param is not None:
        if args.spectrum or args.wolf:
            raise ParameterError("--spectrum/--wolf", "with --param", "only at one parameter point (no --param)")
        return _sweep(args, argv, params, road, transient, duration, steps_per_period, threads, d0, segments, out)
    if args.start is not None or args.stop is not None or args.num is not None or args.values is not None:
        raise ParameterError("--start/--stop/--num/--values", "without --param", "only with --param")

    nt, n = int(round(transient * road.f)), int(round(duration * road.f))
    if n < 2 * segments:
        raise ParameterError("--duration", args.duration, f">= {2 * segments} forcing periods "
                             f"({2 * segments / road.f:.4g} s at f = {road.f:g} Hz) for {segments} segments")
    t0 = time.perf_counter()
    step = lyap.period_map(params, road, kinematics=args.kinematics, steps_per_period=steps_per_period,
                           threads=threads, model_path=args.model)
    x0 = np.zeros(14)
    bar = cli.progress(nt + n, "lambda1 (two trajectories)", "period")
    try:
        res = alyap.lyapunov(_counted(step, bar), x0, road.period, n, d0=d0, transient=nt, n_segments=segments)
    finally:
        bar.close()
    if not res.ok:
        raise ParameterError("the run", "lambda1", "a finite exponent", res.reason)
    result = dict(
        lambda1=res.lambda1, lambda1_bits=res.lambda1_bits, lambda1_err=res.stderr,
        lambda1_err_bits=res.stderr_bits,
        units="lambda1, lambda1_err: nats/s (1/s); *_bits: bits/s (1 bit = ln 2 nats)",
        method=("Benettin two-trajectory (analysis.lyapunov.lyapunov) through the MuJoCo period map, "
                f"renormalised to d0 = {d0:g} every forcing period; error = standard error of {segments} segments"),
        transient_s=transient, duration_s=duration, transient_periods=nt, periods=n, n_segments=segments,
        d0=d0, segments=res.segments, wall_s={"lambda1": round(time.perf_counter() - t0, 3)},
    )
    if args.wolf:
        tw = time.perf_counter()
        bar = cli.progress(7, "Wolf per coordinate", "signal")
        try:
            result["wolf"], result["wolf_settings"] = _wolf(params, road, args, nt * road.period,
                                                          n * road.period, steps_per_period, bar)
        finally:
            bar.close()
        result["wall_s"]["wolf"] = round(time.perf_counter() - tw, 3)
    if args.spectrum:
        ts = time.perf_counter()
        tangent = lyap.tangent_map(params, road, kinematics=args.kinematics, steps_per_period=steps_per_period,
                                   threads=threads, model_path=args.model)
        bar = cli.progress(nt + n, "QR spectrum (MuJoCo FD tangent maps)", "period")
        try:
            sp = alyap.lyapunovspectrum(_counted(tangent, bar), x0, road.period, n, transient=nt,
                                        n_segments=segments)
        finally:
            bar.close()
        result["spectrum"] = dict(exponents=sp.exponents, exponents_bits=sp.exponents_bits, stderr=sp.stderr,
                                  stderr_bits=sp.stderr_bits, sum=sp.sum, sum_stderr=sp.sum_stderr,
                                  method=f"QR on centred-FD tangent maps of one period (eps = {lyap.FD_EPS:g} x "
                                         "(0.1 positions, 1 rates)), analysis.lyapunov.lyapunovspectrum",
                                  reason=sp.reason)
        result["wall_s"]["spectrum"] = round(time.perf_counter() - ts, 3)
    meta = io.metadata(command=io.command_line("fullcar_mj.lyapunov", argv), job="lyapunov", transient_s=transient, duration_s=duration, kinematics=args.kinematics,
                       steps_per_period=step.steps_per_period, threads=threads, initial_state="zero at t = 0",
                       model=str(Path(args.model).resolve()),
                       params=params.asdict(), road=road.asdict(), state_order=list(COORDINATES), units=UNITS)
    result["meta"] = meta
    io.save_json(out / "lyapunov.json", result)
    plot_running(res, meta, out / "lyapunov.png")
    print(f"lambda1 = {res.lambda1:.5f} +- {res.stderr:.5f} nats/s = {res.lambda1_bits:.5f} +- "
          f"{res.stderr_bits:.5f} bits/s  (alpha = {road.alpha:g} deg, f = {road.f:g} Hz; "
          f"{transient:g} s transient, {n * road.period:g} s accumulated)")
    if args.wolf:
        for name, w in result["wolf"].items():
            val = "n/a" if w["lambda1_bits"] is None else f"{w['lambda1_bits']:.4f} +- {w['stderr_bits']:.4f}"
            print(f"  Wolf {name:6s}: {val} bits/s   (paper {w['paper_bits']:.3f})")
    if args.spectrum:
        sp = result["spectrum"]
        print("  spectrum [1/s]: " + " ".join(f"{x:.4f}" for x in sp["exponents"][:4]) + " ... "
              f"sum {sp['sum']:.4f}")
    print(f"wrote {out / 'lyapunov.json'} and {out / 'lyapunov.png'} ({time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(cli.run(main))
