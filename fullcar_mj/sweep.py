"""Stepped-sine frequency response (Fig. 3 of the paper): f swept up and down, jumps and regions.

    python -m fullcar_mj.sweep                  # default grid: 2.5-6 Hz, df = 0.01 Hz, 20 s per step
    python -m fullcar_mj.sweep --preset paper   # the paper's grid: 0.01-10 Hz, df = 0.001 Hz, 50 s

The up and the down sweep run concurrently, as two simulations of one mujoco.batch; each carries
its state from step to step with the road phase continuous across the frequency steps
(engine.stepped_sine, docs/sweep.md). A checkpoint is written after every block of dwells;
--resume continues an interrupted sweep bit for bit.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from .engine.stepped_sine import (CHECKPOINT_FILE, DIRECTIONS, MIN_STROBE, PERIOD_RTOL, REGION_MIN_STEPS,
                                  Checkpoint, StopSweep, SweepSettings, run_sweep)
from .jobs import cli, figures, output, paper, sweep_tables
from .model import COORDINATES, UNITS, ParameterError

DEFAULT_OUT = Path("results/sweep")
#: default checkpoint block: dwells of about this many simulation steps
CHECKPOINT_STEPS = 10_000_000
PRESETS = {
    # 351 steps of 20 s each way, 1.4e7 simulation steps
    "default": dict(fmin=2.5, fmax=6.0, df=0.01, dwell=20.0, dt=1e-3),
    # SPEC section 4 / the paper's section 3: 9991 steps of 50 s each way, 1e9 simulation steps
    "paper": paper.SWEEP_PROTOCOL,
}


def build_parser() -> cli.ArgumentParser:
    p = cli.ArgumentParser(prog=cli.prog("fullcar_mj.sweep"), description=__doc__.split("\n\n")[0])
    s = p.add_argument_group("sweep (defaults: --preset default)")
    s.add_argument("--preset", default="default", help="default (2.5-6 Hz, df 0.01 Hz, 20 s per step, dt 1 ms) "
                   "or paper (0.01-10 Hz, df 0.001 Hz, 50 s, dt 1 ms, A 0.06 m, alpha 58, beta 9); "
                   "the options below override it")
    for name, unit in (("fmin", "Hz"), ("fmax", "Hz, inclusive"), ("df", "Hz"), ("dwell", "s per step"),
                       ("dt", "s, the RK4 step is adjusted to a whole number per period")):
        s.add_argument(f"--{name}", default=None, help=f"[{unit}]")
    s.add_argument("--settle", default="1", help="unrecorded dwells at each sweep's first frequency, from rest "
                   "(default 1)")
    s.add_argument("--checkpoint-every", default=None, help="dwells between checkpoints (default: blocks of "
                   f"about {CHECKPOINT_STEPS:.0e} simulation steps, a minute or two; Ctrl-C always keeps every "
                   "finished dwell)")
    s.add_argument("--resume", action="store_true", help="continue the interrupted sweep in --out")
    # --stop-after N: a debugging aid (stop after N dwells with a checkpoint; the tests of --resume)
    s.add_argument("--stop-after", default=None, help=argparse.SUPPRESS)
    cli.add_model_arguments(p)
    p.add_argument("--out", default=str(DEFAULT_OUT), help=f"output folder (default {DEFAULT_OUT})")
    return p


def settings_from_args(args) -> SweepSettings:
    if args.preset not in PRESETS:
        raise ParameterError("--preset", args.preset, "one of " + ", ".join(PRESETS))
    if args.f is not None:
        raise ParameterError("--f", args.f, "unset: the sweep sets f (use --fmin/--fmax/--df)")
    if args.steps_per_period is not None:
        raise ParameterError("--steps-per-period", args.steps_per_period,
                             "unset: the sweep's step follows --dt (a whole number of steps per period)")
    preset = PRESETS[args.preset]
    for k in ("A", "alpha", "beta"):
        if getattr(args, k) is None and k in preset:
            setattr(args, k, str(preset[k]))
    params, road = cli.model_from_args(args)
    vals = {k: preset[k] if getattr(args, k) is None else getattr(args, k) for k in ("fmin", "fmax", "df", "dwell", "dt")}
    settle = cli.parse_int("--settle", args.settle, 0)
    try:
        return SweepSettings(**vals, params=params, road=road, kinematics=args.kinematics, model=args.model,
                             settle=settle)
    except ParameterError as e:  # name the options: fmin -> --fmin, fmin/fmax -> --fmin/--fmax
        raise ParameterError("/".join(f"--{x}" for x in e.name.split("/")), e.value, e.allowed, e.detail) from None


def load_checkpoint(path: Path, settings: SweepSettings) -> tuple[Checkpoint, dict]:
    """The checkpoint at path and its metadata, checked against settings (errors name --resume and
    the difference)."""
    if not path.is_file():
        raise ParameterError("--resume", str(path.parent), "a folder with a checkpoint of an earlier sweep",
                             f"no {path.name} there")
    try:
        with np.load(path) as z:
            meta = output.load_meta(z)
            arrays = {k: z[k] for k in z.files if k != "meta"}
    except Exception as e:  # noqa: BLE001 - a truncated or foreign file
        raise ParameterError("--resume", str(path), "a readable sweep checkpoint", type(e).__name__) from None
    try:
        return Checkpoint.restore(arrays, meta, settings), meta
    except ParameterError as e:
        raise ParameterError("--resume", str(path.parent), e.allowed,
                             f"{e.detail}; rerun without --resume (starts over) or use another --out") from None


def write_outputs(res, out: Path, meta: dict) -> dict:
    """sweep.npz always; sweep.png, jumps.csv, regions.csv, comparison.csv when complete."""
    paths = {"npz": output.save_npz(out / "sweep.npz", meta, directions=np.array(DIRECTIONS),
                                    coordinates=np.array(COORDINATES), **res.arrays())}
    if res.complete:
        paths["png"] = output.save_figure(figures.sweep(res, meta), out / "sweep.png", meta)
        paths["jumps"] = output.save_csv(out / "jumps.csv", sweep_tables.jump_rows(res), sweep_tables.JUMP_HEADER)
        paths["regions"] = output.save_csv(out / "regions.csv", sweep_tables.region_rows(res),
                                           sweep_tables.REGION_HEADER)
        paths["comparison"] = output.save_csv(out / "comparison.csv", sweep_tables.comparison_rows(res),
                                              sweep_tables.COMPARISON_HEADER)
    return paths


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    settings = settings_from_args(args)
    _, threads = cli.numerics_from_args(args)
    every = (max(1, CHECKPOINT_STEPS // (2 * settings.nstep)) if args.checkpoint_every is None
             else cli.parse_int("--checkpoint-every", args.checkpoint_every, 1))
    stop_after = None if args.stop_after is None else cli.parse_int("--stop-after", args.stop_after, 0)
    ckpt_path = Path(args.out) / CHECKPOINT_FILE
    resume, resume_meta = load_checkpoint(ckpt_path, settings) if args.resume else (None, {})
    out = output.check_folder(args.out)
    command = output.command_line("fullcar_mj.sweep", argv)
    wall0 = time.perf_counter()
    wall_before = float(resume_meta.get("wall_s", 0.0))
    base = dict(job="sweep", preset=args.preset, settings=settings.asdict(), nstep_per_dwell=settings.nstep,
                directions=list(DIRECTIONS), state_order=list(COORDINATES), units=dict(UNITS),
                method=dict(amplitude="max|x| over the second half of each dwell (every RK4 step)",
                            strobe="t = k/f from each dwell's start, second half; spread = max - min; period = "
                                   f"analysis.periodicity.recurrence_period, tol {PERIOD_RTOL:g} x amplitude",
                            phase="each dwell restarts MuJoCo time at 0 with psi0 = the road phase reached "
                                  "at the end of the previous dwell (mod 2 pi)",
                            initial_state="rest (q = 0) at fmin for the up sweep and at fmax for the down sweep, "
                                          "held for `settle` unrecorded dwells", checkpoint_every=every,
                            regions="analysis.frequency_response.find_regions on the strobe period, "
                                    f"min_steps {REGION_MIN_STEPS}",
                            jumps="analysis.frequency_response.find_jumps, defaults"))

    def meta_of(res, complete):
        return output.metadata(command=command, **base, complete=complete, done=res.done, n_steps=res.n,
                               wall_s=round(wall_before + time.perf_counter() - wall0, 3))

    def checkpoint(ck: Checkpoint):
        output.save_npz(ckpt_path, {**meta_of(ck.result, ck.result.complete), **ck.fields()}, **ck.arrays())

    n = settings.frequencies.size
    bar = cli.progress((n + settings.settle) * 2 * settings.nstep, "sweep up+down", "step")
    if resume is not None:
        bar.update((resume.result.done + settings.settle * resume.settled) * 2 * settings.nstep)
    try:
        result = run_sweep(settings, threads=threads, resume=resume, checkpoint=checkpoint,
                           checkpoint_every=every, stop_after=stop_after, progress=bar.update).result
    except StopSweep:
        bar.close()
        ck, _ = load_checkpoint(ckpt_path, settings)
        write_outputs(ck.result, out, meta_of(ck.result, False))
        print(f"stopped after {ck.result.done} of {n} steps; continue with --resume (checkpoint {ckpt_path})")
        return 0
    except BaseException:
        bar.close()
        try:  # keep what is finished: the partial sweep.npz next to the checkpoint
            ck, _ = load_checkpoint(ckpt_path, settings)
            write_outputs(ck.result, out, meta_of(ck.result, False))
        except Exception:  # noqa: BLE001 - the original error matters more
            pass
        raise
    bar.close()
    paths = write_outputs(result, out, meta_of(result, True))
    if any(not result.assessed(d).all() for d in range(2)):
        fcut = float(settings.frequencies[np.argmax(settings.strobe_counts(settings.frequencies) >= MIN_STROBE)])
        print(f"note: below f = {fcut:g} Hz a dwell's second half holds fewer than {MIN_STROBE} strobe "
              f"points: no spread/period (regions) there")
    rows = sweep_tables.comparison_rows(result)
    print("Comparison with the paper (section 3, Fig. 3); delta = found - paper [Hz]:")
    print(sweep_tables.format_table(rows, sweep_tables.COMPARISON_HEADER))
    wall = wall_before + time.perf_counter() - wall0
    print(f"wrote {', '.join(str(p) for p in paths.values())} ({n} steps each way, {wall:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(cli.run(main))
