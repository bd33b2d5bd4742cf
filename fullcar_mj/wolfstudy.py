"""Sensitivity of Wolf's per-signal exponent to its settings, on the car at alpha = 58 deg and on Lorenz.

    python -m fullcar_mj.wolfstudy                       # --fidelity quick: t = 200-500 s, a few minutes
    python -m fullcar_mj.wolfstudy --fidelity paper      # the paper's window t = 200-1700 s

One rollout from rest (the road and vehicle of the paper, alpha = 58 deg), recorded every RK4 step
over --transient + --duration seconds; the seven coordinates after the transient are the signals.
Wolf's method (analysis.wolf.wolf) runs on each of them over a grid of the settings the paper
does not state (analysis.wolf_study; the grids in fullcar_mj.reproduction.wolf_claims): embedding
dimension, delay, evolution time, scale limits and their unit, series length and sampling
(every RK4 step, every 8th, once per period). The same study on x, y, z of the Lorenz system
(lambda1 = 0.906 per time unit) measures the method's own sensitivity. Writes wolfstudy.npz and
wolfstudy.csv (every setting and estimate), wolfstudy.json (per coordinate: range over the
reasonable settings, the paper's value inside?, the closest settings; the most consistent
settings; Lorenz) and wolfstudy.png. See docs/wolf-study.md.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from analysis.wolf_study import AXES, closest_joint, consistent, lorenz_signals, run_study, summarize

from .engine import simulate
from .shell import cli, figures, output
from .reproduction import paper
from .reproduction import wolf_claims as wc
from .studies.exponents import lambda1 as system_lambda1
from .model import COORDINATES, ParameterError, timestep_for

DEFAULT_OUT = Path("results/wolfstudy")
OUTPUTS = ("wolfstudy.npz", "wolfstudy.csv", "wolfstudy.json", "wolfstudy.png")
CSV_HEADER = ["system", "setting", "signal", "reasonable", "status", "lambda1_bits", "stderr_bits", "lambda1",
              "stderr", "samples", "tau_samples", "evolve_samples", "n_evolutions", *AXES, "time_unit_s", "seconds", "reason"]


def build_parser() -> cli.ArgumentParser:
    p = cli.ArgumentParser(prog=cli.prog("fullcar_mj.wolfstudy"), description=__doc__.split("\n\n")[0])
    g = p.add_argument_group("study")
    cli.option(g, "--fidelity", cli.Choice(wc.FIDELITIES), default="quick",
               help="the grid and the lengths: quick (t = 200-500 s, 2e4 Lorenz samples; a few minutes), paper "
                    "(t = 200-1700 s, 5e4 samples) or smoke (a tiny grid, a pipeline check); default quick")
    cli.option(g, "--transient", cli.Real(0.0, cli.MAX_SECONDS, unit="s"), default=200.0,
               help="seconds run first and not analysed (default 200, the paper's)")
    cli.option(g, "--duration", cli.Real(0.0, cli.MAX_SECONDS, lo_open=True, unit="s"), default=None,
               help="seconds analysed after the transient (default: quick 300, paper 1500, smoke 40)")
    cli.option(g, "--lorenz-samples", cli.Int(1000, 10**7), default=None,
               help="Lorenz samples, every 0.01 (default: quick 20000, paper 50000, smoke 4000)")
    cli.option(g, "--workers", cli.Int(1, 64), default=1,
               help="processes sharing the estimates (default 1; the numbers do not depend on it)")
    cli.option(g, "--lambda1-bits", cli.Real(0.0, 100.0, lo_open=True, unit="bits/s"), default=None,
               help="the system's lambda1 to mark in the figure and the rows (default: computed over the same "
                    "window, Benettin's two trajectories through the MuJoCo period map; "
                    f"{wc.LAMBDA1_BITS} at t = 200-1700 s)")
    cli.add_model_arguments(p)
    cli.option(p, "--out", cli.Text("a folder"), default=str(DEFAULT_OUT), help=f"output folder (default {DEFAULT_OUT})")
    return p


def _cell(v):
    return "all" if v == float("inf") else v


def _csv_rows(system: str, st, time_unit: float) -> list:
    rows = []
    for i, s in enumerate(st.settings):
        for j, name in enumerate(st.signals):
            ok = st.status[i, j] == "ok"
            num = (lambda x: f"{x:.6g}" if ok else "")
            rows.append([system, i, name, int(st.reasonable[i]), st.status[i, j], num(st.lambda1_bits[i, j]),
                         num(st.stderr_bits[i, j]), num(st.lambda1[i, j]), num(st.stderr[i, j]), st.samples[i, j],
                         st.tau_samples[i, j], st.evolve_samples[i, j], st.n_evolutions[i, j],
                         *[_cell(getattr(s, a)) for a in AXES], time_unit, f"{st.seconds[i, j]:.3f}",
                         st.reason[i, j]])
    return rows


def _arrays(prefix: str, st) -> dict:
    cols = {f"{prefix}_{a}": v for a, v in st.columns().items()}
    return {**cols, f"{prefix}_signals": np.array(st.signals), f"{prefix}_lambda1": st.lambda1,
            f"{prefix}_lambda1_bits": st.lambda1_bits, f"{prefix}_stderr": st.stderr,
            f"{prefix}_stderr_bits": st.stderr_bits, f"{prefix}_status": st.status, f"{prefix}_reason": st.reason,
            f"{prefix}_samples": st.samples, f"{prefix}_tau_samples": st.tau_samples,
            f"{prefix}_evolve_samples": st.evolve_samples, f"{prefix}_n_evolutions": st.n_evolutions,
            f"{prefix}_reasonable": st.reasonable, f"{prefix}_seconds": st.seconds}


def _rejections(st) -> dict:
    """Distinct reasons of the rejected and failed estimates, with their counts."""
    out = {}
    for kind in ("rejected", "failed"):
        reasons = {}
        for _, _, why in (st.rejected() if kind == "rejected" else st.failed()):
            reasons[why] = reasons.get(why, 0) + 1
        out[kind] = dict(count=sum(reasons.values()), reasons=reasons)
    return out


def lorenz_part(st, samples: int) -> dict:
    """The Lorenz summary: per signal (nats), the most consistent reasonable settings across x, y, z
    (the 'best' settings, chosen without the known answer) and the spread over the grid."""
    per = summarize(st, {s: wc.LORENZ_LAMBDA1 for s in st.signals}, unit="nats")
    cons = consistent(st, unit="nats", k=5)
    vals = st.lambda1[st.ok & st.reasonable[:, None]]
    allv = st.lambda1[st.ok]
    best = cons[0] if cons else None
    err = (best["mean"] / wc.LORENZ_LAMBDA1 - 1) if best else None
    med = float(np.median([c["mean"] for c in cons])) if cons else None
    q = (lambda v: dict(n=int(v.size), min=float(v.min()), max=float(v.max()), median=float(np.median(v)),
                        p05=float(np.percentile(v, 5)), p95=float(np.percentile(v, 95))) if v.size else dict(n=0))
    return dict(units="nats per time unit", target_nats=wc.LORENZ_LAMBDA1, samples=samples, dt=wc.LORENZ_DT,
                tolerance=wc.LORENZ_TOLERANCE, best=best, best_relative_error=err,
                best5_median=med, best5_relative_error=None if med is None else med / wc.LORENZ_LAMBDA1 - 1,
                recovered=bool(best is not None and abs(err) <= wc.LORENZ_TOLERANCE
                               and abs(med / wc.LORENZ_LAMBDA1 - 1) <= wc.LORENZ_TOLERANCE),
                spread_reasonable=q(vals), spread_all=q(allv), signals=per, consistent=cons,
                reasonable_definition=wc.LORENZ_REASONABLE_TEXT, **_rejections(st), wall_s=round(st.wall_s, 2))


@cli.job
def main(argv: list[str] | None = None) -> int:
    args, params, road, steps_per_period, threads = cli.parse_job(build_parser(), argv)
    fid = args.fidelity
    duration = wc.CAR_DURATION_S[fid] if args.duration is None else args.duration
    n_lor = wc.LORENZ_SAMPLES[fid] if args.lorenz_samples is None else args.lorenz_samples
    nt, n = int(round(args.transient * road.f)), int(round(duration * road.f))
    if n < 20:
        raise ParameterError("--duration", duration, f">= 20 forcing periods ({20 / road.f:.4g} s at f = {road.f:g} Hz)")
    dt = timestep_for(params, road, steps_per_period)
    spp = int(round(road.period / dt))
    grid = wc.car_grid(fid, spp, n, road.period)
    lgrid = wc.lorenz_grid(fid, n_lor)
    ns, nl = len(grid.settings()), len(lgrid.settings())
    steps = (nt + n) * spp
    cli.check_budget("--transient/--duration/--lorenz-samples", (args.transient, duration, n_lor),
                     memory=8 * (3 * 15 * steps + 8 * n_lor), disk=200 * (7 * ns + 3 * nl) + 2e6,
                     folder=args.out, force=args.force)
    out = output.claim(args.out, OUTPUTS)
    t0 = time.perf_counter()
    tr = simulate(params, road, duration=(nt + n) * road.period, kinematics=args.kinematics,
                  steps_per_period=steps_per_period, record_every=1, model_path=args.model)
    sel = tr.t >= nt * road.period - 1e-9
    signals = {c: tr.q[sel, j] for j, c in enumerate(COORDINATES)}
    window = [float(tr.t[sel][0]), float(tr.t[-1])]
    base_dt = float(tr.t[1] - tr.t[0])
    del tr
    t_sim = time.perf_counter() - t0
    lor = lorenz_signals(n_lor, wc.LORENZ_DT)
    bar = cli.progress(7 * ns + 3 * nl, "Wolf study", "estimate")
    try:
        car = run_study(signals, base_dt, grid, progress=bar.update, workers=args.workers)
        lst = run_study(lor, wc.LORENZ_DT, lgrid, progress=bar.update, workers=args.workers)
    finally:
        bar.close()
    if args.lambda1_bits is None:
        tl = time.perf_counter()
        r = system_lambda1(params, road, transient=nt * road.period, duration=n * road.period,
                           kinematics=args.kinematics, steps_per_period=steps_per_period, threads=threads,
                           model_path=args.model)
        lam, lam_err, lam_src = r.lambda1_bits, r.stderr_bits, ("Benettin two trajectories through the MuJoCo "
                                                                  "period map over the same window")
        t_lam = time.perf_counter() - tl
    else:
        lam, lam_err, lam_src, t_lam = args.lambda1_bits, None, "--lambda1-bits", 0.0
    per = summarize(car, paper.WOLF_BITS, unit="bits")
    for name, c in per.items():
        c["paper_bits"] = paper.WOLF_BITS[name]
        c["verdict"] = ("agrees" if c["target_inside_reasonable"] else "close" if c["target_inside_all"]
                        else "differs" if c["n_ok"] else "missing")
    cons = consistent(car, k=5, unit="bits")
    wall = dict(simulate=round(t_sim, 2), car=round(car.wall_s, 2), lorenz=round(lst.wall_s, 2),
                lambda1=round(t_lam, 2), total=round(time.perf_counter() - t0, 2))
    meta = output.metadata(command=output.command_line("fullcar_mj.wolfstudy", argv), job="wolfstudy", fidelity=fid,
                           transient_s=args.transient, duration_s=n * road.period, window_s=window,
                           base_dt_s=base_dt, steps_per_period=spp, kinematics=args.kinematics,
                           model=str(Path(args.model).resolve()), params=params.asdict(), road=road.asdict(),
                           initial_state="zero at t = 0", car_grid=grid.asdict(), lorenz_grid=lgrid.asdict(),
                           lorenz=dict(samples=n_lor, dt=wc.LORENZ_DT, x0=[1.0, 1.0, 20.0], transient=20.0,
                                       sigma=10.0, rho=28.0, beta=8.0 / 3.0, method="DOP853, rtol = atol = 1e-10"),
                           units={"lambda1, stderr": "nats per unit of dt (car: 1/s; Lorenz: per time unit)",
                                  "*_bits": "bits per unit of dt", "tau, evolve, length": "the grid's time unit "
                                  "(car: forcing periods T; Lorenz: its time unit)", "min_scale, max_scale":
                                  "fractions of the scale reference named by units"},
                           wall_s=wall, processes=args.workers)
    summary = dict(window_s=window, fidelity=fid, units="bits/s", lambda1_bits=lam, lambda1_err_bits=lam_err,
                   lambda1_source=lam_src, reasonable_definition=wc.CAR_REASONABLE_TEXT, n_settings=ns,
                   n_lorenz_settings=nl, coordinates=per, consistent=cons,
                   consistent_all=consistent(car, among="all", k=5),
                   closest_to_paper=closest_joint(car, paper.WOLF_BITS, k=5),
                   **_rejections(car), lorenz=lorenz_part(lst, n_lor), wall_s=wall)
    summary["rows"] = [list(r) for r in wc.wolf_rows(summary)]
    output.save_npz(out / "wolfstudy.npz", meta, **_arrays("car", car), **_arrays("lorenz", lst),
                    car_time_unit_s=road.period, lorenz_time_unit=1.0, paper_bits=np.array(
                        [paper.WOLF_BITS[c] for c in COORDINATES]), lambda1_bits=lam)
    output.save_csv(out / "wolfstudy.csv", _csv_rows("car", car, road.period) + _csv_rows("lorenz", lst, 1.0),
                    CSV_HEADER)
    output.save_json(out / "wolfstudy.json", {**summary, "meta": meta})
    output.save_figure(figures.wolf_study(car.lambda1_bits, car.ok, car.reasonable, list(COORDINATES),
                                          [paper.WOLF_BITS[c] for c in COORDINATES], lam, lst.lambda1, lst.ok,
                                          lst.reasonable, list(lst.signals), wc.LORENZ_LAMBDA1, meta),
                       out / "wolfstudy.png", meta)
    for name, c in per.items():
        r = c["reasonable"]
        rng = f"{r['min']:.3f}-{r['max']:.3f}" if r["n"] else "none"
        print(f"  {name:6s} paper {c['paper_bits']:.3f}  reasonable {rng} bits/s ({r['n']} settings)  {c['verdict']}")
    if cons:
        print(f"  most consistent: {cons[0]['description']}: mean {cons[0]['mean']:.3f} bits/s, cv {cons[0]['cv']:.3f}")
    lz = summary["lorenz"]
    if lz["best"]:
        sr = lz["spread_reasonable"]
        print(f"  Lorenz: {lz['best']['mean']:.3f} nats at the most consistent setting "
              f"({lz['best_relative_error']:+.1%} of 0.906), {lz['best5_median']:.3f} median of the 5 most "
              f"consistent; reasonable spread {sr['min']:.3f}-{sr['max']:.3f}")
    if summary["closest_to_paper"]:
        j = summary["closest_to_paper"][0]
        r = "" if j["correlation"] is None else f", r = {j['correlation']:.2f}"
        print(f"  closest to the paper's seven: {j['description']}: rms {j['rms']:.3f} bits/s{r}")
    print(f"  system lambda1 {lam:.3f} bits/s ({lam_src})")
    print(f"wrote {out}/wolfstudy.{{npz,csv,json,png}} ({ns} + {nl} settings, {wall['total']:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(cli.run(main))
