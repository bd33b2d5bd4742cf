"""Watch the car in the rerun viewer: simulate a chaotic run, or open an existing recording.

    python -m fullcar_mj.replay                     # alpha = 58 deg, 60 s, streamed to a new viewer
    python -m fullcar_mj.replay --rrd run.rrd       # the same, written to run.rrd (no viewer)
    python -m fullcar_mj.replay run.rrd             # open an existing recording in the viewer
    python -m fullcar_mj.replay --rrd fig6.rrd --periods 10640 --record-every 128   # record once ...
    python -m fullcar_mj.poincare --from fig6.rrd                                   # ... analyse many

The recording holds the 3-D scene, the time series of the 7 coordinates and 4 road inputs, the
stroboscopic points of the run, its metadata (with its sampling) and the exact state
(docs/recording.md). The run is simulated and logged in chunks of 20 000 samples, so a long one
takes bounded memory; it is about 800-860 bytes a sample on disk (--record-every N: every N-th RK4 step).
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

from analysis.recording import read_meta

from .shell import cli, output, recorded, rerun_log
from .model import COORDINATES, UNITS, ParameterError, timestep_for

DEFAULT_DURATION = 60.0


def build_parser() -> cli.ArgumentParser:
    p = cli.ArgumentParser(prog=cli.prog("fullcar_mj.replay"), description=__doc__.split("\n\n")[0])
    cli.option(p, "file", cli.Text("a recording file"), nargs="?", default=None,
               help="an existing .rrd to open in the viewer")
    cli.option(p, "--duration", cli.Real(0.0, cli.MAX_SECONDS, lo_open=True, unit="s"), default=None,
               help=f"simulated time [s] from rest at t = 0 (default {DEFAULT_DURATION:g})")
    cli.option(p, "--periods", cli.Int(1), default=None, help="simulated forcing periods (instead of --duration)")
    cli.option(p, "--record-every", cli.Int(1), default=1,
               help="log every n-th RK4 step (default 1; a divisor of the steps per period keeps t = k/f)")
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
    rerun_log.check_display("FILE", path, "opened where the viewer can show")
    return subprocess.call([rerun_executable(), str(path)])


@cli.job
def main(argv: list[str] | None = None) -> int:
    args, params, road, steps_per_period, _ = cli.parse_job(build_parser(), argv)
    if args.file is not None:
        if args.rrd:
            raise ParameterError("--rrd", args.rrd, "unset when opening an existing FILE")
        return open_file(args.file)
    if args.duration is not None and args.periods is not None:
        raise ParameterError("--duration/--periods", (args.duration, args.periods), "one of them, not both")
    every = args.record_every
    dt = timestep_for(params, road, steps_per_period)
    spp = int(round(road.period / dt))
    duration = DEFAULT_DURATION if args.duration is None else args.duration
    steps = args.periods * spp if args.periods is not None else int(round(duration / dt))
    if every > steps:
        raise ParameterError("--record-every", every, f"<= the run's {steps} RK4 steps ({steps * dt:g} s)")
    steps = max(steps - steps % every, every)  # whole samples, as simulate records them
    samples = steps // every + 1
    # logged in chunks: the memory of one chunk; on disk about BYTES_PER_SAMPLE a sample
    cli.check_budget("--duration/--periods/--record-every", (duration, args.periods, every),
                     memory=recorded.CHUNK_BYTES_PER_SAMPLE * min(samples, recorded.CHUNK_SAMPLES),
                     disk=recorded.BYTES_PER_SAMPLE * samples, folder=Path(args.rrd).parent if args.rrd else ".",
                     force=args.force)
    rerun_log.check_target(args)
    spawn = args.spawn or not args.rrd  # default: the viewer
    if spawn and not args.spawn:
        rerun_log.check_display("--rrd", None, "given where the viewer cannot open")
    t0 = time.perf_counter()
    meta = output.metadata(command=output.command_line("fullcar_mj.replay", argv), job="replay",
                           duration_s=steps * dt, record_every=every, initial_state="zero", steps_per_period=spp,
                           timestep=dt, kinematics=args.kinematics, params=params.asdict(), road=road.asdict(),
                           state_order=list(COORDINATES), units=UNITS,
                           sampling=recorded.sampling_meta(dt, every, spp, samples))
    bar = cli.progress(steps, "replay", "steps")
    try:
        with rerun_log.open_recording(args.rrd, spawn, meta=meta) as rec:
            n, t_end, sx, sv = recorded.write_rollout(rec, params, road, steps=steps, record_every=every,
                                                      kinematics=args.kinematics, steps_per_period=steps_per_period,
                                                      progress=bar.update)
            if t_end > 2 * road.period:
                rerun_log.log_poincare(rec, sx, sv)
    finally:
        bar.close()
    print(f"{'wrote ' + args.rrd if args.rrd else 'streamed'} {n} samples "
          f"({t_end:.1f} s simulated, {time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(cli.run(main))
