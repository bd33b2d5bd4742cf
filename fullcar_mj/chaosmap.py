"""2-D chaos maps: lambda1, label and period over a grid of two parameters, on a Dask cluster.

    python -m fullcar_mj.chaosmap                                    # the committed example (docs/chaosmap.md)
    python -m fullcar_mj.chaosmap --x alpha=0:350:36 --y A=0.02:0.1:9  # any two road or vehicle parameters
    python -m fullcar_mj.chaosmap --x A=0.02,0.04,0.06 --y f=3:4:11 --scheduler tcp://HOST:8786

Every grid point is labelled exactly as `bifurcate --lyapunov` labels a value (studies.scan.label_runs):
--periods forcing periods from rest at t = 0 (Fig. 4; or, with --follow, from the end state of
its neighbour along --follow-axis), the last --keep strobe points, lambda1 from the Floquet
multipliers of a run that stopped on a stable orbit or else Benettin continued from its end state,
and the label (periodic with period k, quasi-periodic, chaotic, divergent). Tiles of points run on
a Dask LocalCluster (one worker process per core, one thread each; --scheduler: an existing
cluster) and are written to map.zarr when complete; --resume computes only the missing ones.
map.png: lambda1 (diverging colours centred on 0) and the label/period map, with the lines of the
paper's Fig. 4 and Fig. 3 where they cross the grid; --rrd FILE / --spawn: both maps to rerun.
--refine N: only the cells whose points disagree halved, up to N times, the others filled (shell.refined).
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import time
from pathlib import Path

import numpy as np

from .engine import contact, settle
from .reproduction import paper
from .shell import cli, curve_figures, figures, maps, output, refined, refined_figures, rerun_log, runner
from .studies import scan
from .model import COORDINATES, ParameterError, sha256_of, timestep_for, unit_of

DEFAULT_OUT = Path("results/chaosmap")
#: the committed example (docs/chaosmap.md): alpha 0..354 deg by 6 deg, f 2.5..6 Hz by 0.1 Hz
DEFAULT_X, DEFAULT_Y = "alpha=0:354:60", "f=2.5:6:36"
LYAPUNOV_PERIODS = 400
#: a tile is about this many seconds of one worker thread, so that scheduling (ms) is negligible
TILE_SECONDS = 5.0
#: RK4 steps per second of one thread through the batch and the compiled callback (measured, NOTES)
STEPS_PER_SECOND = 1.5e5
STORE, FIGURE = "map.zarr", "map.png"


def build_parser() -> cli.ArgumentParser:
    p = cli.ArgumentParser(prog=cli.prog("fullcar_mj.chaosmap"), description=__doc__.split("\n\n")[0])
    g = p.add_argument_group("grid")
    cli.option(g, "--x", maps.Axis(), default=DEFAULT_X, metavar="NAME=START:STOP:NUM|NAME=V1,V2,...",
               help=f"first parameter (columns; stop inclusive): {maps.Axis.allowed} (default {DEFAULT_X})")
    cli.option(g, "--y", maps.Axis(), default=DEFAULT_Y, metavar="NAME=START:STOP:NUM|NAME=V1,V2,...",
               help=f"second parameter (rows), the same way (default {DEFAULT_Y})")
    cli.option(g, "--follow", cli.Choice(scan.FOLLOW), default="none",
               help="none (every point from rest, as Fig. 4; default), up / down (along --follow-axis, each point "
                    "from the end state of the one before, phase-continuous), both (two branches: up, then down)")
    cli.option(g, "--follow-axis", cli.Choice(("x", "y")), default="x", help="the axis --follow runs along (default x)")
    cli.option(g, "--tile-points", cli.Int(1, 10**5), default=None,
               help=f"grid points per tile (default: about {TILE_SECONDS:g} s of one worker; a followed line is one tile)")
    r = p.add_argument_group("runs")
    cli.option(r, "--periods", cli.Int(1), default=300, help="forcing cycles per run (default 300)")
    cli.option(r, "--keep", cli.Int(4), default=100, help="stroboscopic points kept per run (default 100; the "
               "label needs at least 4)")
    cli.option(r, "--lyapunov-periods", cli.Int(20), default=LYAPUNOV_PERIODS,
               help=f"accumulated periods of lambda1 per point (default {LYAPUNOV_PERIODS}, as bifurcate)")
    cli.add_model_arguments(p, early_exit=True)
    runner.add_arguments(p, default="local", local=True)
    refined.add_arguments(p)
    rerun_log.add_arguments(p)
    p.add_argument("--resume", action="store_true", help="compute only the tiles missing from an existing "
                   "map.zarr made with the same settings (every chunk they rely on checked; damaged tiles again)")
    p.add_argument("--verify", action="store_true", help="check the existing map.zarr made with these settings, "
                   "chunk by chunk, and say what is damaged; compute nothing (exit 1 when damaged)")
    cli.option(p, "--overlay", cli.Text("a curves.npz"), action="append", default=[], metavar="FILE",
               help="bifurcation curves (python -m fullcar_mj.curves) to draw over map.png (repeatable)")
    cli.option(p, "--out", cli.Text("a folder"), default=str(DEFAULT_OUT), help=f"output folder (default {DEFAULT_OUT})")
    return p


def _differences(old: dict, new: dict) -> list[str]:
    return sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))


def _counts(codes) -> str:
    return ", ".join(f"{name}: {int((codes == i).sum())}" for i, name in enumerate(scan.LABEL_CODES) if (codes == i).any())


def _finish_refined(args, got, out: Path, meta: dict, wall: float, overlays=()) -> int:
    """A refined map's attributes, figure, recording and summary (docs/chaosmap.md, refined maps)."""
    (xname, xs), (yname, ys), branches, d = got.store.x, got.store.y, got.store.branches, got.data
    known = int(got.state.known.sum())
    got.store.update_attrs(complete=True, points_computed=known, points_filled=got.state.known.size - known,
                           rounds=len(got.state.rounds), points_computed_last_run=got.computed_now,
                           wall_s_last_run=round(wall, 3), rounds_last_run=got.cost)
    fig = refined_figures.chaosmap_refined(
        (xname, xs), (yname, ys), d["lambda1"], d["label"], d["period"], meta, state=got.state, branches=branches,
        paper_lines=paper.figure_lines(), show_computed=args.show_computed)
    output.save_figure(curve_figures.overlay(fig, overlays, xname, yname), out / FIGURE, meta)
    if rerun_log.wanted(args):
        with rerun_log.open_recording(args.rrd, args.spawn, meta=meta, blueprint=rerun_log.chaosmap_blueprint(branches)) as rec:
            rerun_log.log_chaosmap(rec, (xname, xs), (yname, ys), d["lambda1"], d["label"], d["period"],
                                   branches=branches, computed=d["computed"])
    print(f"wrote {got.store.path} and {out / FIGURE} ({len(branches) * len(xs) * len(ys)} points of the finest grid "
          f"{len(xs)} x {len(ys)}, refined {args.refine} times: {got.counts}; {wall:.1f} s; {_counts(d['label'].ravel())})")
    cpu = [c["cpu_s"] for c in got.cost]
    if cpu and cpu[0] > 0:
        print(f"cost (CPU s of the tasks) per round: {', '.join(f'{c:.0f}' for c in cpu)}; "
              f"{sum(cpu) / cpu[0]:.2f} x round 0 (the given grid)")
    return 0


@cli.job
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    (xname, xs), (yname, ys) = args.x, args.y
    for opt, name in (("--x", xname), ("--y", yname)):
        if getattr(args, name, None) is not None or name in dict(args.set):
            given = f"--{name}" if getattr(args, name, None) is not None else f"--set {name}=..."
            raise ParameterError(given, f"with {opt} {name}", f"unset: {opt} scans {name}")
    params, road = cli.model_from_args(args, scanned={xname: "--x", yname: "--y"})
    steps = args.steps_per_period
    if args.keep > args.periods:
        raise ParameterError("--keep", args.keep, f"<= --periods = {args.periods}")
    branches = ("up", "down") if args.follow == "both" else (args.follow,)
    gx, gy = refined.check(args, args.x, args.y) if args.refine else (args.x, args.y)  # the store's grid
    nb, ny, nx = len(branches), len(gy[1]), len(gx[1])
    # the figure holds label, period, lambda1 and its error of the whole grid (and copies)
    cli.check_budget("--x/--y/--refine" if args.refine else "--x/--y", f"{nx} x {ny} points",
                     memory=4 * nb * nx * ny * (maps.BYTES_PER_POINT + 120 * bool(args.refine)),
                     disk=nb * nx * ny * maps.BYTES_PER_POINT, folder=args.out, force=args.force)
    maps.check_grid(args.x, args.y, params, road, steps)
    overlays = [curve_figures.read_curves(f) for f in args.overlay]
    spp = round(road.period / timestep_for(params, road, steps))
    s = scan.ScanSettings(periods=args.periods, keep=args.keep, lyapunov_periods=args.lyapunov_periods,
                          kinematics=args.kinematics, steps_per_period=steps, early_exit=args.early_exit,
                          threads=args.threads, model_path=args.model)
    per_point = (s.periods + 2 * (s.align_periods + s.lyapunov_periods)) * spp / STEPS_PER_SECOND
    points = args.tile_points or max(1, round(TILE_SECONDS / per_point))
    shape = refined.store_for(args.out, gx, gy, branches, args.follow).shape if args.refine else \
        scan.tile_shape(nx, ny, points, args.follow, args.follow_axis == "x")
    scheduler = None if args.verify else runner.check_scheduler(args.scheduler)  # a check computes nothing
    rerun_log.check_target(args)
    output.check_folder(args.out)
    settings = json.loads(output.to_json(dict(
        x=dict(name=xname, values=xs), y=dict(name=yname, values=ys), params=params.asdict(), road=road.asdict(),
        periods=s.periods, keep=s.keep, lyapunov_periods=s.lyapunov_periods, align_periods=s.align_periods,
        kinematics=s.kinematics, steps_per_period=spp, early_exit=s.early_exit, follow=args.follow,
        follow_axis=args.follow_axis, tile=list(shape), model_sha256=sha256_of(args.model),
        **(dict(refine=dict(levels=args.refine, on=list(args.refine_on), sigmas=args.refine_sigmas,
                            halo=args.refine_halo, **({"edges": args.refine_edges} if args.refine_edges != "all"
                                                      else {}))) if args.refine else {}))))
    fp = output.fingerprint(settings)
    t0 = time.perf_counter()
    with runner.Runner(scheduler, workers=args.workers, dashboard=args.dashboard,
                       connect_timeout=args.connect_timeout) as run:
        out = output.claim(args.out, (FIGURE,), resume=args.resume or args.verify)
        store = maps.MapStore(out / STORE, args.x, args.y, branches, shape)
        task_s = s if run.in_process else dataclasses.replace(s, threads=1)  # one thread per worker
        meta = output.metadata(
            command=output.command_line("fullcar_mj.chaosmap", argv), job="chaosmap", **settings,
            initial_state="zero at t = 0 (as Fig. 4)" if args.follow == "none" else
            f"continued ({args.follow} along {args.follow_axis}): each point from the end state of the one before "
            "(time restarts at 0 after whole periods: the road phase is continuous); a line starts from rest"
            + ("; with --refine, a refinement point continues from the computed point before it on its line, or from "
               "rest where there is none" if args.refine else ""),
            model=str(Path(args.model).resolve()), state_order=list(COORDINATES), label_codes=list(scan.LABEL_CODES),
            units={xname: unit_of(xname), yname: unit_of(yname), "lambda1": "1/s"},
            early_exit_rule=settle.metadata(s.early_exit), contact=contact.METADATA, fingerprint=fp,
            **runner.describe(run))
        attrs = dict(title="fullcar-mj chaos map", fingerprint=fp, settings=settings, complete=False,
                     meta=json.loads(output.to_json(meta)), label_codes=list(scan.LABEL_CODES))
        if args.refine:
            got = refined.job(args, run, out / STORE, gx, gy, branches, settings=settings, fingerprint=fp, attrs=attrs,
                              scan_settings=task_s, params=params, road=road, points=points)
            if isinstance(got, int):
                return got
            return _finish_refined(args, got, out, meta, time.perf_counter() - t0, overlays)
        every = scan.tiles(ny, nx, shape)
        if (args.resume or args.verify) and store.path.exists():
            option = "--verify" if args.verify else "--resume"
            old = store.attrs()
            if old.get("fingerprint") != fp:
                diff = _differences(old.get("settings", {}), settings) or ["the store's layout"]
                raise ParameterError(option, str(store.path), "a store made with the same settings",
                                     "it was made with other " + ", ".join(diff) + "; run without --resume to replace it")
            done, problems = store.verify(every)
            done = done.reshape(nb, ny, nx)
            if problems:
                print(f"{store.path}: {len(problems)} damaged tile(s), {'to be computed again' if args.resume else 'not changed'}"
                      f": {'; '.join(problems[:5])}{'; ...' if len(problems) > 5 else ''}")
            if args.verify:
                whole = sum(bool(done[:, ysl, xsl].all()) for _, _, ysl, xsl in every)
                print(f"{store.path}: {whole} of {len(every)} tiles complete and intact"
                      + ("" if problems else ", nothing damaged"))
                return 1 if problems else 0
        elif args.verify:
            raise ParameterError("--verify", str(store.path), "an existing map store", "there is none")
        else:
            if store.path.is_symlink() or (store.path.exists() and not (store.path / ".zgroup").is_file()):
                raise ParameterError("--out", str(out), f"a folder whose {STORE} is a map store (or absent)",
                                     f"{store.path} is something else; not replaced")
            if store.path.exists():
                shutil.rmtree(store.path)
            store.create({**attrs, "dims": list(store.dims)})
            done = np.zeros((nb, ny, nx), bool)
        todo = {f"chaosmap-{fp[:16]}-{i}-{j}": (ysl, xsl) for i, j, ysl, xsl in every
                if not done[:, ysl, xsl].all()}
        tasks = [(key, dict(settings=task_s, params=params, road=road, x=(xname, xs[xsl]), y=(yname, ys[ysl]),
                            follow=args.follow, follow_axis=args.follow_axis)) for key, (ysl, xsl) in todo.items()]
        bar = cli.progress(len(todo), f"chaosmap {yname} x {xname} ({nx * ny} points)", "tile")
        computed = []

        def finished(key, result):
            store.write(*todo[key], result)
            computed.append(key)
            bar.update(1)

        try:
            run.run(scan.map_tile, tasks, finished)
        except KeyboardInterrupt:
            print(f"kept {len(every) - len(todo) + len(computed)} of {len(every)} tiles in {store.path} "
                  "(rerun with --resume for the others)")
            raise
        finally:
            bar.close()
    wall = time.perf_counter() - t0
    store.update_attrs(complete=True, tiles=len(every), tiles_computed_last_run=len(computed),
                       wall_s_last_run=round(wall, 3))
    ds = store.load()
    cube = {k: ds[k].values.reshape(nb, ny, nx) for k in ("lambda1", "label", "period")}
    fig = figures.chaosmap((xname, xs), (yname, ys), cube["lambda1"], cube["label"], cube["period"], meta,
                           branches=branches, paper_lines=paper.figure_lines())
    output.save_figure(curve_figures.overlay(fig, overlays, xname, yname), out / FIGURE, meta)
    if rerun_log.wanted(args):
        with rerun_log.open_recording(args.rrd, args.spawn, meta=meta, blueprint=rerun_log.chaosmap_blueprint(branches)) as rec:
            rerun_log.log_chaosmap(rec, (xname, xs), (yname, ys), cube["lambda1"], cube["label"], cube["period"],
                                   branches=branches)
    counts = _counts(cube["label"].ravel())
    print(f"wrote {store.path} and {out / FIGURE} ({nb * nx * ny} points in {len(every)} tiles of {shape[0]} x "
          f"{shape[1]}; computed {len(computed)} tiles, {len(every) - len(todo)} were done; {wall:.1f} s; {counts})")
    return 0


if __name__ == "__main__":
    raise SystemExit(cli.run(main))
