"""Poincare maps of the full car: stroboscopic points (x, dx/dt) of all 7 coordinates.

    python -m fullcar_mj.poincare             # Fig. 6 of the paper

Defaults reproduce Fig. 6: alpha = 58 deg, f = 3.2 Hz, A = 0.06 m, beta = 9 deg, rest initial
state, 10 000 stroboscopic points t_k = k/f after a transient of 640 forcing periods (200 s: the
paper starts its Lyapunov analysis of the same run at t = 200 s). One rollout in MuJoCo, recorded
once per period (the strobe instants fall exactly on RK4 steps); no Python per step.

--section NAME[=LEVEL] takes a hyperplane section instead (q_NAME = LEVEL, or dq_NAME/dt = LEVEL
with --section-of v, crossings in --direction) from the fully recorded trajectory, interpolated
by analysis.sections.poincaresos.

--from FILE.rrd takes the points from a recorded run instead of simulating (the same arrays as
simulating it: python -m fullcar_mj.replay --rrd FILE --periods 10640 --record-every 128 holds
Fig. 6; a hyperplane section needs every RK4 step). The road, the parameters, the kinematics and
the sampling are the recording's; the options that set them are refused.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from analysis.sections import arrays, poincaresos

from .engine import simulate
from .shell import cli, figures, output, recorded, rerun_log
from .model import COORDINATES, UNITS, ParameterError, timestep_for

DEFAULT_OUT = Path("results/poincare")
DEFAULT_POINTS = 10_000
DEFAULT_TRANSIENT = 640  # forcing periods = 200 s at 3.2 Hz
_CHUNK = 250  # forcing periods per rollout call (progress granularity; the result is identical)


def build_parser() -> cli.ArgumentParser:
    p = cli.ArgumentParser(prog=cli.prog("fullcar_mj.poincare"), description=__doc__.split("\n\n")[0])
    s = p.add_argument_group("section")
    cli.option(s, "--points", cli.Int(1), default=DEFAULT_POINTS, help=f"section points (default {DEFAULT_POINTS})")
    cli.option(s, "--transient", cli.Int(0), default=DEFAULT_TRANSIENT,
               help=f"forcing periods discarded first (default {DEFAULT_TRANSIENT} = 200 s at 3.2 Hz)")
    cli.option(s, "--section", cli.Text("NAME[=LEVEL]"), default=None, metavar="NAME[=LEVEL]",
               help="hyperplane section q_NAME = LEVEL (default level 0) instead of the stroboscopic map")
    cli.option(s, "--section-of", cli.Choice(("x", "v")), default="x",
               help="section on the position (x, default) or rate (v)")
    cli.option(s, "--direction", cli.Choice(("1", "+1", "-1", "0")), default="1",
               help="+1 (increasing), -1 (decreasing) or 0 (both); default +1")
    recorded.add_argument(s, "the section points")
    cli.add_model_arguments(p)
    cli.option(p, "--out", cli.Text("a folder"), default=str(DEFAULT_OUT), help=f"output folder (default {DEFAULT_OUT})")
    rerun_log.add_arguments(p)
    return p


def parse_section(args):
    if args.section is None:
        return None
    name, sep, level = args.section.partition("=")
    name = name.strip()
    if name not in COORDINATES:
        raise ParameterError("--section", args.section, "NAME[=LEVEL] with NAME one of " + ", ".join(COORDINATES))
    try:
        level = float(level) if sep else 0.0
    except ValueError:
        raise ParameterError("--section", args.section, "NAME=LEVEL with LEVEL a number") from None
    if not np.isfinite(level):
        raise ParameterError("--section", args.section, "a finite LEVEL")
    return COORDINATES.index(name), level, int(args.direction), args.section_of


def _chunks(total: int):
    done = 0
    while done < total:
        n = min(_CHUNK, total - done)
        yield n
        done += n


def stroboscopic_points(params, road, *, points, transient, kinematics, steps_per_period, bar=None):
    """(t, q, qdot) at t_k = k/f for k = transient+1 .. transient+points, from one continued rollout."""
    t_out, q_out, v_out = [], [], []
    q0 = qdot0 = None
    t0 = 0.0
    dt = timestep_for(params, road, steps_per_period)
    spp = int(round(road.period / dt))
    for n in _chunks(transient + points):
        tr = simulate(params, road, periods=n, q0=q0, qdot0=qdot0, t0=t0, kinematics=kinematics,
                      steps_per_period=steps_per_period, record_every=spp)
        t_out.append(tr.t[1:]); q_out.append(tr.q[1:]); v_out.append(tr.qdot[1:])
        q0, qdot0, t0 = tr.q[-1], tr.qdot[-1], tr.t[-1]
        if bar is not None:
            bar.update(n)
    t, q, v = (np.concatenate(x)[transient:] for x in (t_out, q_out, v_out))
    return t, q, v, spp


def hyperplane_points(params, road, section, *, points, transient, kinematics, steps_per_period, bar=None,
                      source=None):
    """(t, q, qdot) at the first `points` crossings of the hyperplane after the transient; with a
    recording (`source`, shell.recorded) its samples replace the simulation, chunk for chunk."""
    coord, level, direction, of = section
    dt = timestep_for(params, road, steps_per_period)
    spp = int(round(road.period / dt))
    q0 = qdot0 = None
    t0 = 0.0
    if source is None and transient > 0:
        tr = simulate(params, road, periods=transient, kinematics=kinematics, steps_per_period=steps_per_period,
                      record_every=spp)
        q0, qdot0, t0 = tr.q[-1], tr.qdot[-1], tr.t[-1]
    if bar is not None:
        bar.update(transient)
    got_t, got_q, got_v = [], [], []
    count, lo, hi = 0, np.inf, -np.inf
    max_periods = max(10 * points, 1000)
    used = 0
    while count < points and used < max_periods:
        n = min(_CHUNK, max_periods - used)
        if source is None:
            tr = simulate(params, road, periods=n, q0=q0, qdot0=qdot0, t0=t0, kinematics=kinematics,
                          steps_per_period=steps_per_period)  # chunk starts at the previous end sample
        else:
            tr = recorded.periods(source, transient + used, n, f"the forcing periods after --transient {transient} "
                                  f"with {points} crossings (--points; {count} found up to period {transient + used})")
        used += n
        if bar is not None:
            bar.update(n)
        y = (tr.q if of == "x" else tr.qdot)[:, coord]
        lo, hi = min(lo, y.min()), max(hi, y.max())
        if y.min() <= level <= y.max() and y.min() < y.max():
            sec = poincaresos(*arrays(tr), coord, level, direction, of=of)
            got_t.append(sec.t); got_q.append(sec.x); got_v.append(sec.v)
            count += len(sec)
        q0, qdot0, t0 = tr.q[-1], tr.qdot[-1], tr.t[-1]
        if count == 0:  # not crossed in a whole chunk after the transient: give up at once
            what = COORDINATES[coord] if of == "x" else f"d{COORDINATES[coord]}/dt"
            raise ParameterError("--section", f"{COORDINATES[coord]}={level:g}",
                                 f"a level that {what} crosses in direction {direction:+d}",
                                 f"its range over {used} periods after the transient is [{lo:.6g}, {hi:.6g}]")
    t, q, v = (np.concatenate(x)[:points] for x in (got_t, got_q, got_v))
    return t, q, v, spp


OUTPUTS = ("poincare.npz", "poincare.png")


@cli.job
def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args, params, road, steps_per_period, _ = cli.parse_job(parser, argv)
    points, transient = args.points, args.transient
    section = parse_section(args)
    cli.check_budget("--points", points, memory=3 * 8 * 15 * points, disk=8 * 15 * points, folder=args.out, force=args.force)
    rerun_log.check_target(args)
    t0 = time.perf_counter()  # wall_s: reading the recording, or simulating
    src = recorded.from_args(parser, argv, args)
    kinematics = args.kinematics
    if src is not None:  # the recording's road, parameters, kinematics and sampling
        params, road, kinematics = src.whole.params, src.whole.road_spec, src.whole.kinematics
        steps_per_period = src.sampling.steps_per_period
        if section is None:  # refused here, before the output folder is claimed
            strobe = recorded.strobe_points(src, points, transient)
        else:
            recorded.periods(src, transient, 0, f"the end of --transient {transient}")
    out = output.claim(args.out, OUTPUTS)

    total = transient + (points if section is None else max(10 * points, 1000))
    bar = cli.progress(total, "poincare", "periods")
    if src is not None and section is None:  # from a recording the stroboscopic points are taken already
        bar.update(total)
    try:
        kw = dict(points=points, transient=transient, kinematics=kinematics,
                  steps_per_period=steps_per_period, bar=bar)
        if section is None:
            t, q, qdot, spp = strobe if src is not None else stroboscopic_points(params, road, **kw)
            desc = "stroboscopic t_k = k/f"
        else:
            t, q, qdot, spp = hyperplane_points(params, road, section, source=src, **kw)
            coord, level, direction, of = section
            desc = f"{'' if of == 'x' else 'd/dt '}{COORDINATES[coord]} = {level:g}, direction {direction:+d}"
    finally:
        bar.close()
    wall = time.perf_counter() - t0
    meta = output.metadata(command=output.command_line("fullcar_mj.poincare", argv), job="poincare", section=desc,
                           n_points=int(len(t)), points=points, transient_periods=transient, initial_state="zero",
                           steps_per_period=spp, kinematics=kinematics, params=params.asdict(),
                           road=road.asdict(), state_order=list(COORDINATES), units=UNITS, wall_s=round(wall, 3),
                           **({} if src is None else {"source": src.description}))
    output.save_npz(out / "poincare.npz", meta, t=t, q=q, qdot=qdot)
    sec = ("stroboscopic $t_k = k/f$" if section is None else f"{figures.tex(COORDINATES[coord], dot=of != 'x')} = "
           f"{level:g}, direction {direction:+d}")
    title = f"Poincaré map ({sec}), $\\alpha$ = {road.alpha:g}°, $f$ = {road.f:g} Hz"
    output.save_figure(figures.poincare(q, qdot, meta, title), out / "poincare.png", meta)
    if rerun_log.wanted(args):
        with rerun_log.open_recording(args.rrd, args.spawn, meta=meta,
                                      blueprint=rerun_log.poincare_blueprint()) as rec:
            rerun_log.log_poincare(rec, q, qdot)
    print(f"wrote {out / 'poincare.npz'} and {out / 'poincare.png'}"
          + (f" and {args.rrd}" if args.rrd else "") + f" ({len(t)} points, {wall:.1f} s"
          + ("" if src is None else f", from {src.path}") + ")")
    return 0


if __name__ == "__main__":
    raise SystemExit(cli.run(main))
