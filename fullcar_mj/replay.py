"""Watch the car in the rerun viewer: simulate a chaotic run, or open an existing recording.

    python -m fullcar_mj.replay                     # alpha = 58 deg, 60 s, streamed to a new viewer
    python -m fullcar_mj.replay --rrd run.rrd       # the same, written to run.rrd (no viewer)
    python -m fullcar_mj.replay run.rrd             # open an existing recording in the viewer

The recording holds the 3-D scene, the time series of the 7 coordinates and 4 road inputs, the
stroboscopic points of the run, its metadata and the exact state (docs/recording.md).
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

from analysis.recording import read_meta
from analysis.sections import arrays, stroboscopic

from .engine import simulate
from .jobs import cli, output, rerun_log
from .model import COORDINATES, UNITS, ParameterError, timestep_for

DEFAULT_DURATION = 60.0


def build_parser() -> cli.ArgumentParser:
    p = cli.ArgumentParser(prog=cli.prog("fullcar_mj.replay"), description=__doc__.split("\n\n")[0])
    cli.option(p, "file", cli.Text("a recording file"), nargs="?", default=None,
               help="an existing .rrd to open in the viewer")
    cli.option(p, "--duration", cli.Real(0.0, cli.MAX_SECONDS, lo_open=True, unit="s"), default=DEFAULT_DURATION,
               help=f"simulated time [s] (default {DEFAULT_DURATION:g})")
    cli.option(p, "--record-every", cli.Int(1), default=1, help="log every n-th RK4 step (default 1)")
    cli.add_model_arguments(p)
    rerun_log.add_arguments(p)
    return p


def rerun_executable() -> str:
    """The `rerun` CLI of the installed rerun-sdk (next to the interpreter), else the one on PATH."""
    here = Path(sys.executable).parent / "rerun"
    return str(here) if here.exists() else "rerun"


def open_file(path: str) -> int:
    """Check that `path` is a fullcar_mj recording, then open it in the viewer (`rerun FILE`)."""
    try:
        read_meta(path)
    except (FileNotFoundError, ValueError) as e:
        raise ParameterError("FILE", path, "an existing .rrd written by fullcar_mj", str(e)) from None
    return subprocess.call([rerun_executable(), str(path)])


@cli.job
def main(argv: list[str] | None = None) -> int:
    args, params, road, steps_per_period, _ = cli.parse_job(build_parser(), argv)
    if args.file is not None:
        if args.rrd:
            raise ParameterError("--rrd", args.rrd, "unset when opening an existing FILE")
        return open_file(args.file)
    duration, every = args.duration, args.record_every
    steps = int(round(duration / timestep_for(params, road, steps_per_period)))
    if every > steps:
        raise ParameterError("--record-every", every, f"<= the run's {steps} RK4 steps ({duration:g} s)")
    # logged: the exact state (19 float64 columns) and the scene (~30 float32 numbers) per sample
    cli.check_budget("--duration/--record-every", (duration, every), memory=3 * 8 * 40 * steps / every,
                     disk=8 * 40 * steps / every, folder=Path(args.rrd).parent if args.rrd else ".", force=args.force)
    rerun_log.check_target(args)
    spawn = args.spawn or not args.rrd  # default: the viewer
    t0 = time.perf_counter()
    traj = simulate(params, road, duration=duration, kinematics=args.kinematics,
                    steps_per_period=steps_per_period, record_every=every)
    meta = output.metadata(command=output.command_line("fullcar_mj.replay", argv), job="replay", duration_s=float(traj.t[-1]), record_every=every, initial_state="zero",
                       steps_per_period=int(round(road.period / traj.timestep)), timestep=traj.timestep,
                       kinematics=args.kinematics, params=params.asdict(), road=road.asdict(),
                       state_order=list(COORDINATES), units=UNITS)
    with rerun_log.open_recording(args.rrd, spawn, meta=meta) as rec:
        rerun_log.log_trajectory(rec, traj)
        if traj.t[-1] > 2 * road.period:
            sec = stroboscopic(*arrays(traj), road.period, 0.0)
            rerun_log.log_poincare(rec, sec.x, sec.v)
    print(f"{'wrote ' + args.rrd if args.rrd else 'streamed'} {len(traj.t)} samples "
          f"({traj.t[-1]:.1f} s simulated, {time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(cli.run(main))
