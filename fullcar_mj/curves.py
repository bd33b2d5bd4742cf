"""Bifurcation curves in two parameters: folds, period doublings, Neimark-Sacker points and grazings
of the car's periodic orbits continued through a second parameter, with their codimension-2 points.

    python -m fullcar_mj.curves --kind neimark-sacker --param alpha --start 10 --stop 25 --param2 f --range2 2.5:6
    python -m fullcar_mj.curves --kind fold --from results/continuation/bifurcations.csv --row 5 --param2 f --range2 2.5:6
    python -m fullcar_mj.curves --map docs/results/chaosmap_alpha_f.csv --overlay a/curves.npz --overlay b/curves.npz

The start is the first point of --kind on the one-parameter branch from --start to --stop (found as
the continuation job does: --settle periods from rest, Newton, pseudo-arclength), or a row of a
continuation's bifurcations.csv (--from, --row; its branch.npz next to it gives the state). The
curve is continued both ways along --param2 within --range x --range2 (studies.curves on the
engine's TwoParameterTangent; docs/continuation.md). Writes curves.npz, codim2.csv and curves.png
(over a chaos map with --map); without --kind, only draws the --overlay curves.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .model import CORNERS, COORDINATES, PARAM_RANGES, PARAM_UNITS, ROAD_RANGES, UNITS, ParameterError, with_value
from .reproduction import paper
from .shell import cli, curve_figures, figures, output, rerun_log
from .studies import curves, orbits

DEFAULT_OUT = Path("results/curves")
OUTPUTS = ("curves.npz", "codim2.csv", "curves.png", "branch.npz", "bifurcations.csv")


def build_parser() -> cli.ArgumentParser:
    p = cli.ArgumentParser(prog=cli.prog("fullcar_mj.curves"), description=__doc__.split("\n\n")[0])
    g = p.add_argument_group("curve")
    cli.option(g, "--kind", cli.Choice(curves.CURVE_KINDS), default=None, help="the curve's kind: "
               + ", ".join(curves.CURVE_KINDS) + " (omit it to only draw --overlay curves)")
    cli.option(g, "--param", cli.Choice(cli.scannable()), default=None, help="the branch's parameter (default alpha)")
    cli.option(g, "--start", cli.Real(), default=None, help="where the branch starts (default: the road's value)")
    cli.option(g, "--stop", cli.Real(), default=None, help="where it ends: the first --kind point on it starts the curve")
    cli.option(g, "--from", cli.Text("a bifurcations.csv"), dest="from_file", default=None, metavar="FILE",
               help="start from a row of a continuation's bifurcations.csv (its branch.npz next to it) instead")
    cli.option(g, "--row", cli.Int(1), default=None, help="the row of --from (1: first after the header; default: "
               "the first of --kind)")
    cli.option(g, "--wheel", cli.Choice(CORNERS), default=None, help="grazing: the wheel (default: the first grazing)")
    cli.option(g, "--param2", cli.Choice(cli.scannable()), default=None, help="the second parameter (required)")
    cli.option(g, "--range2", cli.Interval(), default=None, metavar="LO:HI", help="its range (required)")
    cli.option(g, "--range", cli.Interval(), default=None, metavar="LO:HI", help="the range of --param on the curve "
               "(default: -360:720 for a phase, else --start:--stop)")
    cli.option(g, "--period", cli.Int(1, 64), default=1, help="period k of the orbit (default 1)")
    cli.option(g, "--settle", cli.Int(1, 100_000), default=300, help="forcing periods from rest (default 300)")
    s = curves.CurveSteps()
    cli.option(g, "--ds", cli.Real(0.0, 100.0, lo_open=True), default=s.ds, help="first step in hundredths of the "
               f"box (both parameters scaled to 0..100; default {s.ds:g})")
    cli.option(g, "--ds-max", cli.Real(0.0, 100.0, lo_open=True), default=s.ds_max, help=f"largest step (default {s.ds_max:g})")
    cli.option(g, "--max-steps", cli.Int(1, 10**5), default=s.max_steps, help=f"steps per half (default {s.max_steps})")
    cli.option(g, "--overlay", cli.Text("a curves.npz"), action="append", default=[], metavar="FILE",
               help="more curves to draw in curves.png (repeatable)")
    cli.option(g, "--map", cli.Text("a chaos map table"), default=None, metavar="CSV",
               help="draw over this chaos map (the CSV of docs/results/chaosmap_alpha_f.csv)")
    cli.add_model_arguments(p)
    rerun_log.add_arguments(p)
    cli.option(p, "--out", cli.Text("a folder"), default=str(DEFAULT_OUT), help=f"output folder (default {DEFAULT_OUT})")
    return p


def _domain(option, name, lohi, params, road):
    """The range of a parameter checked against its domain (a phase: within two turns)."""
    if name in curve_figures.PHASES:
        if not (-720.0 <= lohi[0] and lohi[1] <= 720.0):
            raise ParameterError(option, f"{lohi[0]:g}:{lohi[1]:g}", "within -720:720 deg for a phase")
        return
    for v in lohi:
        try:
            with_value(params, road, name, v)
        except ParameterError as e:
            raise ParameterError(option, f"{lohi[0]:g}:{lohi[1]:g}", f"a range of {name} in {e.allowed}") from None


def _figure(curve_list, meta, map_file):
    if map_file is None:
        return curve_figures.plane(curve_list, meta)
    m = curve_figures.read_map(map_file)
    mmeta = dict(meta, road=m["settings"].get("road", meta.get("road", {})), periods=m["settings"].get("periods"),
                 lyapunov_periods=m["settings"].get("lyapunov_periods"))
    fig = figures.chaosmap(m["x"], m["y"], m["lambda1"], m["label"], m["period"], mmeta,
                           paper_lines=paper.figure_lines())
    return curve_figures.overlay(fig, curve_list, m["x"][0], m["y"][0])


@cli.job
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    overlays = [curve_figures.read_curves(f) for f in args.overlay]
    if args.map is not None:
        curve_figures.read_map(args.map)
    if args.kind is None:  # draw only
        if not overlays:
            raise ParameterError("--kind", None, "one of " + ", ".join(curves.CURVE_KINDS) + " (or --overlay to draw)")
        out = output.claim(args.out, ("curves.png",))
        meta = output.metadata(command=output.command_line("fullcar_mj.curves", argv), job="curves", drawn=args.overlay,
                               map=args.map, road=cli.model_from_args(args)[1].asdict())
        output.save_figure(_figure(overlays, meta, args.map), out / "curves.png", meta)
        print(f"wrote {out / 'curves.png'} ({len(overlays)} curves)")
        return 0
    row = side = None
    if args.from_file is not None:
        row, side = curve_figures.read_row(args.from_file, args.row, args.kind)
        if row["kind"] != args.kind:
            raise ParameterError("--row", row["row"], f"a row of kind {args.kind}", f"row {row['row']} is a {row['kind']}")
        if args.param not in (None, row["param"]):
            raise ParameterError("--param", args.param, f"{row['param']} (the parameter of {args.from_file}) or unset")
    param = row["param"] if row else (args.param or "alpha")
    if args.param2 is None or args.range2 is None:
        raise ParameterError("--param2" if args.param2 is None else "--range2", None, "given: the second parameter "
                             "and its range LO:HI")
    if args.param2 == param:
        raise ParameterError("--param2", args.param2, f"a parameter other than --param {param}")
    # --param2's own option (e.g. --alpha 58) is where the branch lies: its value starts the curve
    params, road = cli.model_from_args(args, scanned={param: "--param"})
    base = {**params.asdict(), **road.asdict()}
    if side is not None:
        for k, v in {**side["meta"].get("params", {}), **side["meta"].get("road", {})}.items():
            if k == param or k not in base or v == base[k]:
                continue
            if not (isinstance(v, (int, float)) and isinstance(base[k], (int, float)) and np.isclose(v, base[k])):
                raise ParameterError("--from", args.from_file, "a table computed with this road and vehicle",
                                     f"its {k} = {v}, here {base[k]} (give --{k} {v} or --set {k}={v})")
    value2 = float(base[args.param2])
    _domain("--range2", args.param2, args.range2, params, road)
    if not args.range2[0] <= value2 <= args.range2[1]:
        raise ParameterError("--range2", f"{args.range2[0]:g}:{args.range2[1]:g}", f"a range containing the branch's "
                             f"{args.param2} = {value2:g}")
    start = row["value"] if row else (args.start if args.start is not None else float(base[param]))
    if row is None and args.stop is None:
        raise ParameterError("--stop", None, "the end of the branch on which the --kind point is located (or --from)")
    if args.range is not None:
        box1 = args.range
    elif param in curve_figures.PHASES:
        box1 = (-360.0, 720.0)
    else:
        box1 = (min(start, args.stop), max(start, args.stop)) if row is None else \
            (float(np.min(side["branch"]["values"])), float(np.max(side["branch"]["values"])))
    _domain("--range", param, box1, params, road)
    if args.ds > args.ds_max:
        raise ParameterError("--ds", args.ds, f"<= --ds-max = {args.ds_max:g}")
    rerun_log.check_target(args)
    out = output.claim(args.out, OUTPUTS)
    t0 = time.perf_counter()
    kw = dict(kinematics=args.kinematics, steps_per_period=args.steps_per_period, threads=args.threads,
              model_path=args.model)
    meta0 = dict(job="curves", kind=args.kind, param=param, param2=args.param2, range=box1, range2=args.range2,
                 period=args.period, params=params.asdict(), road=road.asdict(), state_order=list(COORDINATES),
                 units={**UNITS, param: PARAM_UNITS[param], args.param2: PARAM_UNITS[args.param2]},
                 tolerances=dict(residual=curves.CURVE_TOL, locate=curves.LOCATE_TOL, fd_eps=curves.CURVE_EPS,
                                 hessian_step=curves.HESSIAN_STEP),
                 steps=dict(ds=args.ds, ds_max=args.ds_max, ds_min=curves.CurveSteps.ds_min, max_steps=args.max_steps,
                            units=f"hundredths of the box ({curves.BOX_UNITS:g} per parameter)"),
                 method="minimally augmented defining systems continued by pseudo-arclength on centred finite "
                        "differences of MuJoCo period maps (engine.TwoParameterTangent, analysis.continuation)")
    if row is not None:
        sp = curves.relocate(params, road, param, args.kind, row["value"], row["period"], row["wheel"] or args.wheel,
                             side["branch"], **kw)
        meta0["start"] = dict(source=f"{args.from_file} row {row['row']}", value=sp.value, located=sp.ok,
                              **({"note": sp.reason} if not sp.ok else {}))
        if not sp.ok:
            print(f"note: {sp.reason}")
    else:
        x0 = orbits.start_state(*orbits.at(params, road, param, start), settle=args.settle, period=args.period, **kw)
        steps = orbits.Steps.for_range(abs(args.stop - start) or 1.0)
        brs = orbits.branches(params, road, param, start, [args.stop], x0, period=args.period, steps=steps, **kw)
        try:
            sp = curves.first_of_kind(brs, args.kind, args.wheel)
        except ParameterError:  # what was computed is kept: the branch and its table
            bmeta = output.metadata(command=output.command_line("fullcar_mj.curves", argv), **meta0, complete=True)
            output.save_npz(out / "branch.npz", bmeta, **orbits.stack(brs))
            output.save_csv(out / "bifurcations.csv", orbits.table(brs, param, road), orbits.TABLE_HEADER)
            raise
        meta0["start"] = dict(source=f"branch {param} {start:g} -> {args.stop:g}", value=sp.value)
    meta0["start"].update(kind=sp.kind, wheel=sp.detail, param2=value2)
    halves: list = [[], []]

    def save(final: bool):
        a = curves.arrays(halves, (param, args.param2), road, args.kind, sp.period)
        if len(a["values"]):
            meta0["start"]["on_curve"] = [float(v) for v in curves.start_of(a)]
        rows = curves.codim2_rows(halves, (param, args.param2), road, args.kind, sp.period)
        ends = [dict(stop_reason=h[-1].stop_reason, reason=h[-1].reason, points=int(sum(len(c.params) for c in h) - len(h) + 1),
                     tangent_calls=int(sum(c.tangent_calls for c in h)), notes=[n for c in h for n in c.notes])
                for h in halves if h]
        meta = output.metadata(command=output.command_line("fullcar_mj.curves", argv), **meta0, complete=final,
                               wall_s=round(time.perf_counter() - t0, 3), halves=ends,
                               codim2=[dict(zip(curves.CODIM2_HEADER, r)) for r in rows])
        output.save_npz(out / "curves.npz", meta, kind=np.array(args.kind), **a)
        output.save_csv(out / "codim2.csv", rows, curves.CODIM2_HEADER)
        return meta, a, rows

    bar = cli.progress(2 * args.max_steps, f"{args.kind} curve in ({param}, {args.param2})", "step")

    def chunk(h, cv):
        halves[h].append(cv)
        bar.update(max(len(cv.params) - 1, 0))
        save(False)
    try:
        res = curves.curve(params, road, (param, args.param2), sp, value2, (tuple(box1), tuple(args.range2)),
                           steps=curves.CurveSteps(args.ds, curves.CurveSteps.ds_min, args.ds_max, args.max_steps),
                           on_chunk=chunk, **kw)
        cli.finish(bar, "both halves ended")
    finally:
        bar.close()
    meta, a, rows = save(True)
    this = curve_figures.read_curves(out / "curves.npz")
    output.save_figure(_figure([this] + overlays, meta, args.map), out / "curves.png", meta)
    if rerun_log.wanted(args):
        with rerun_log.open_recording(args.rrd, args.spawn, meta=meta) as rec:
            rerun_log.log_curve(rec, a["values"], a["stable"], rows, (param, args.param2), args.kind)
    if "on_curve" in meta0["start"]:
        first = meta0["start"]["on_curve"]
        print(f"start on the curve: {param} = {first[0]:.8g}, {args.param2} = {first[1]:.8g} (start: {sp.value:.8g})")
    for e in meta["halves"]:
        print(f"half: {e['points']} points, ended at {e['stop_reason']}" + (f": {e['reason']}" if e["reason"] else ""))
    for r in rows:
        print(f"  {r[1]:5s} {r[0]:28s} at {param} = {r[3]}, {args.param2} = {r[5]}" + (f" ({r[13]})" if r[13] else ""))
    print(f"wrote {out / 'curves.npz'}, {out / 'codim2.csv'} and {out / 'curves.png'} ({len(a['values'])} points, "
          f"{len(rows)} codim-2 points, {res['tangent'].calls} map Jacobians, {time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(cli.run(main))
