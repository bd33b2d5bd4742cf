"""Time response of the full car: z_s(t) (and any other coordinate, and the road) over a window.

    python -m fullcar_mj.timeresponse          # Fig. 7 of the paper: z_s(t) at alpha = 58 deg

Defaults: alpha = 58 deg, f = 3.2 Hz, A = 0.06 m, beta = 9 deg, rest initial state, window
t = 200..300 s (the run from t = 0 is simulated; the plotted window starts after the 200 s
transient that the paper's Lyapunov analysis of the same motion also discards, and 100 s = 320
forcing periods is long enough to show the irregular beats the paper describes). The paper's figure
itself is not in the text we have, so the window is our choice (docs/recording.md); change it with
--start/--stop. Every RK4 step in the window is recorded.

--from FILE.rrd takes the window from a recording made at every RK4 step (python -m
fullcar_mj.replay --rrd FILE) instead of simulating: the same arrays as simulating it, with the
recording's road, parameters, kinematics and sampling (the options that set them are refused).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from analysis.sections import arrays, stroboscopic

from .engine import simulate
from .shell import cli, figures, output, recorded, rerun_log
from .model import COORDINATES, UNITS, ParameterError, timestep_for

DEFAULT_OUT = Path("results/timeresponse")
DEFAULT_START, DEFAULT_STOP = 200.0, 300.0


def build_parser() -> cli.ArgumentParser:
    p = cli.ArgumentParser(prog=cli.prog("fullcar_mj.timeresponse"), description=__doc__.split("\n\n")[0])
    w = p.add_argument_group("window")
    cli.option(w, "--start", cli.Real(0.0, cli.MAX_SECONDS, unit="s"), default=DEFAULT_START,
               help=f"window start [s] (default {DEFAULT_START:g})")
    cli.option(w, "--stop", cli.Real(0.0, cli.MAX_SECONDS, lo_open=True, unit="s"), default=DEFAULT_STOP,
               help=f"window end [s] (default {DEFAULT_STOP:g})")
    cli.option(w, "--coords", cli.Text("coordinate names"), default="z_s",
               help="comma-separated coordinates to plot (default z_s), from " + ",".join(COORDINATES))
    w.add_argument("--road", action="store_true", help="add a panel with the four road inputs r_k(t)")
    recorded.add_argument(w, "the window")
    cli.add_model_arguments(p)
    cli.option(p, "--out", cli.Text("a folder"), default=str(DEFAULT_OUT), help=f"output folder (default {DEFAULT_OUT})")
    rerun_log.add_arguments(p)
    return p


def parse_coords(text: str) -> list[str]:
    names = [x.strip() for x in text.split(",") if x.strip()]
    bad = [x for x in names if x not in COORDINATES]
    if not names or bad:
        raise ParameterError("--coords", text, "a comma-separated list of " + ", ".join(COORDINATES))
    return list(dict.fromkeys(names))


def parse_window(args) -> tuple[float, float]:
    if not args.start < args.stop:
        raise ParameterError("--start/--stop", (args.start, args.stop), "0 <= start < stop [s]")
    return args.start, args.stop


def window(params, road, start, stop, *, kinematics, steps_per_period):
    """The trajectory on [start, stop] (every step), continued from the rest state at t = 0."""
    q0 = qdot0 = None
    t0 = 0.0
    if start > 0:
        n_pre = max(1, int(round(start / timestep_for(params, road, steps_per_period))))
        pre = simulate(params, road, duration=start, kinematics=kinematics, steps_per_period=steps_per_period,
                       record_every=n_pre)  # the start state only: nothing of the transient is kept
        q0, qdot0, t0 = pre.q[-1], pre.qdot[-1], pre.t[-1]
    return simulate(params, road, duration=stop - t0, q0=q0, qdot0=qdot0, t0=t0, kinematics=kinematics,
                    steps_per_period=steps_per_period)


OUTPUTS = ("timeresponse.npz", "timeresponse.png")


@cli.job
def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args, params, road, steps_per_period, _ = cli.parse_job(parser, argv)
    start, stop = parse_window(args)
    coords = parse_coords(args.coords)
    t0 = time.perf_counter()  # wall_s: reading the recording, or simulating
    src = recorded.from_args(parser, argv, args)
    kinematics = args.kinematics
    if src is not None:
        params, road, kinematics = src.whole.params, src.whole.road_spec, src.whole.kinematics
        steps_per_period = src.sampling.steps_per_period
    samples = (stop - start) / timestep_for(params, road, steps_per_period) + 1
    # every RK4 step of the window: t, q, qdot, road (19 numbers), held about three times over
    cli.check_budget("--start/--stop", (start, stop), memory=3 * 8 * 19 * samples, disk=8 * 19 * samples, folder=args.out,
                     force=args.force)
    rerun_log.check_target(args)
    traj = None if src is None else recorded.window(src, start, stop)  # refused before the folder is claimed
    out = output.claim(args.out, OUTPUTS)
    if traj is None:
        traj = window(params, road, start, stop, kinematics=kinematics, steps_per_period=steps_per_period)
    wall = time.perf_counter() - t0
    spp = int(round(road.period / traj.timestep))
    meta = output.metadata(command=output.command_line("fullcar_mj.timeresponse", argv), job="timeresponse",
                           window_s=[float(traj.t[0]), float(traj.t[-1])], coords=coords,
                           road_panel=bool(args.road), initial_state="zero at t = 0", steps_per_period=spp,
                           timestep=traj.timestep, kinematics=kinematics, params=params.asdict(),
                           road=road.asdict(), state_order=list(COORDINATES), units=UNITS, wall_s=round(wall, 3),
                           **({} if src is None else {"source": src.description}))
    output.save_npz(out / "timeresponse.npz", meta, t=traj.t, q=traj.q, qdot=traj.qdot, road=traj.road)
    output.save_figure(figures.timeresponse(traj.t, traj.q, traj.road, coords, args.road, meta),
                       out / "timeresponse.png", meta)
    if rerun_log.wanted(args):
        # the window is itself a recording an analysis can start from (--from): its sampling
        sampling = recorded.sampling_meta(traj.timestep, 1, spp, len(traj.t), t0=float(traj.t[0]),
                                          first_step=int(round(traj.t[0] / traj.timestep)))
        with rerun_log.open_recording(args.rrd, args.spawn, meta={**meta, "sampling": sampling}) as rec:
            rerun_log.log_trajectory(rec, traj)
            if traj.t[-1] - traj.t[0] > 2 * road.period:
                sec = stroboscopic(*arrays(traj), road.period, 0.0)
                rerun_log.log_poincare(rec, sec.x, sec.v)
    print(f"wrote {out / 'timeresponse.npz'} and {out / 'timeresponse.png'}"
          + (f" and {args.rrd}" if args.rrd else "") + f" ({len(traj.t)} samples, {wall:.1f} s"
          + ("" if src is None else f", from {src.path}") + ")")
    return 0


if __name__ == "__main__":
    raise SystemExit(cli.run(main))
