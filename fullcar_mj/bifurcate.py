"""Bifurcation diagrams: stroboscopic points of all 7 coordinates against a swept parameter.

    python -m fullcar_mj.bifurcate            # Fig. 4 of the paper: alpha = 0..359 deg

Defaults reproduce Fig. 4: f = 3.2 Hz, A = 0.06 m, beta = 9 deg, zero initial state for every value
(no continuation), 300 forcing cycles, the last 100 stroboscopic points (t_k = k/f). Any road or
vehicle parameter can be swept. Runs go in blocks through one mujoco.batch on all cores; the outputs
are rewritten (atomically) after every block, so an interrupted run keeps what it finished.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from . import cli, io, recording
from .errors import ParameterError
from .model import timestep_for
from .params import COORDINATES, PARAM_UNITS, ROAD_RANGES, UNITS, Params, Road
from .simulation import strobe

DEFAULT_OUT = Path("results/bifurcation")


def parse_values(args) -> np.ndarray:
    if args.values is not None:
        items = [x.strip() for x in args.values.split(",") if x.strip()]
        if not items:
            raise ParameterError("--values", args.values, "a non-empty comma-separated list of numbers")
        try:
            return np.array([float(x) for x in items])
        except ValueError:
            raise ParameterError("--values", args.values, "a comma-separated list of numbers") from None
    if args.param == "alpha" and args.start is None and args.stop is None and args.num is None:
        return np.arange(360.0)  # 0 <= alpha < 360 in 1 degree steps
    if args.start is None or args.stop is None or args.num is None:
        raise ParameterError("--start/--stop/--num", (args.start, args.stop, args.num),
                             f"all three (or --values) when sweeping {args.param}")
    try:
        start, stop = float(args.start), float(args.stop)
    except ValueError:
        raise ParameterError("--start/--stop", (args.start, args.stop), "numbers") from None
    return np.linspace(start, stop, cli.parse_int("--num", args.num, 1))


def runs_for(param: str, values: np.ndarray, params: Params, road: Road):
    """One (Params, Road) per swept value; every value is validated before anything runs."""
    if param not in cli.sweepable():
        raise ParameterError("--param", param, "one of " + ", ".join(cli.sweepable()))
    runs = []
    for v in values:
        try:
            if param in ROAD_RANGES:
                runs.append((params, road.replace(**{param: v})))
            else:
                runs.append((params.replace(**{param: v}), road))
        except ParameterError as e:
            raise ParameterError(f"--param {param}", float(v), e.allowed) from None
    return runs


_LABEL_COLORS = {"periodic": "tab:blue", "quasi-periodic": "tab:orange", "chaotic": "tab:red", "divergent": "k"}


def plot(values, q, param, meta, path, labels=None):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(4, 2, figsize=(11, 12), sharex=True, layout="constrained")
    x = np.repeat(values, q.shape[1])
    label = f"{param} [{PARAM_UNITS[param]}]"
    size = 0.3 if x.size > 5000 else 2.0
    for j, ax in enumerate(axes.flat[:7]):
        if labels is None:
            ax.scatter(x, q[:, :, j].ravel(), s=size, c="k", linewidths=0, rasterized=True)
        else:  # --lyapunov: points coloured by the classification of their value
            for lab, col in _LABEL_COLORS.items():
                sel = labels == lab
                if sel.any():
                    ax.scatter(np.repeat(values[sel], q.shape[1]), q[sel, :, j].ravel(), s=size, c=col,
                               linewidths=0, rasterized=True, label=f"{lab} ({int(sel.sum())})")
        ax.set_ylabel(f"{COORDINATES[j]} [{UNITS[COORDINATES[j]]}]")
        ax.set_title(f"({'abcdefg'[j]}) {COORDINATES[j]}", loc="left", fontsize=10)
    axes.flat[7].set_visible(labels is not None)
    if labels is not None:
        axes.flat[7].axis("off")
        axes.flat[7].legend(*axes.flat[0].get_legend_handles_labels(), loc="center", markerscale=6,
                            fontsize=9, title="classification (lambda1 + strobe)")
    axes[2, 1].xaxis.set_tick_params(labelbottom=True)
    axes[2, 1].set_xlabel(label)
    axes[3, 0].set_xlabel(label)
    road = meta["road"]
    fixed = ", ".join(f"{k} = {road[k]:g} {PARAM_UNITS[k]}" for k in ("A", "f", "alpha", "beta") if k != param)
    fig.suptitle(f"Bifurcation diagram: stroboscopic points t = k/f against {param}\n{fixed}; last "
                 f"{meta['keep']} of {meta['periods']} forcing cycles from rest; {meta['kinematics']} kinematics, "
                 f"{meta['steps_per_period']} RK4 steps/period", fontsize=10)
    io.save_figure(fig, path, meta)
    plt.close(fig)


def build_parser() -> cli.ArgumentParser:
    p = cli.ArgumentParser(prog="python -m fullcar_mj.bifurcate", description=__doc__.split("\n\n")[0])
    s = p.add_argument_group("sweep")
    s.add_argument("--param", default="alpha", help="swept parameter: " + ", ".join(cli.sweepable()))
    s.add_argument("--start", default=None)
    s.add_argument("--stop", default=None, help="inclusive")
    s.add_argument("--num", default=None)
    s.add_argument("--values", default=None, help="explicit values, e.g. 10,20.5,30")
    s.add_argument("--periods", default="300", help="forcing cycles per run (default 300)")
    s.add_argument("--keep", default="100", help="stroboscopic points kept per run (default 100)")
    cli.add_model_arguments(p)
    recording.add_arguments(p)
    s.add_argument("--lyapunov", action="store_true",
                   help="also lambda1 and a label per value (periodic/quasi-periodic/chaotic): lambda1 "
                        "continues each run from its end state, 20 periods of alignment then "
                        "--lyapunov-periods accumulated (fullcar_mj.lyap.classify_sweep)")
    s.add_argument("--lyapunov-periods", default="400", help="accumulated periods of lambda1 per value "
                   "(default 400 = 125 s at 3.2 Hz; docs/lyapunov.md)")
    p.add_argument("--out", default=str(DEFAULT_OUT), help=f"output folder (default {DEFAULT_OUT})")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    params, road = cli.model_from_args(args)
    steps_per_period, threads = cli.numerics_from_args(args)
    periods = cli.parse_int("--periods", args.periods, 1)
    keep = cli.parse_int("--keep", args.keep, 1)
    if keep > periods:
        raise ParameterError("--keep", keep, f"<= --periods = {periods}")
    values = parse_values(args)
    runs = runs_for(args.param, values, params, road)
    spp = [round(r.period / timestep_for(p, r, steps_per_period)) for p, r in runs][0]

    out = Path(args.out)
    n = len(values)
    q = np.full((n, keep, 7), np.nan)
    qdot = np.full((n, keep, 7), np.nan)
    t = np.full((n, keep), np.nan)
    diverged = np.zeros(n, bool)
    done = np.zeros(n, bool)
    base_meta = dict(
        job="bifurcate", param=args.param, values=values, periods=periods, keep=keep,
        initial_state="zero", strobe="t_k = k/f", steps_per_period=spp, kinematics=args.kinematics,
        threads=threads, model=str(Path(args.model).resolve()), params=params.asdict(), road=road.asdict(),
        state_order=list(COORDINATES), units={**UNITS, args.param: PARAM_UNITS[args.param]},
    )

    lyap_periods = cli.parse_int("--lyapunov-periods", args.lyapunov_periods, 20) if args.lyapunov else None
    if args.lyapunov:
        base_meta["lyapunov"] = dict(method="Benettin two-trajectory through the MuJoCo period map from each "
                                     "run's end state; classify() on the kept strobe points (q, qdot)",
                                     align_periods=20, periods=lyap_periods, units="lambda1: 1/s")
    extra = {}  # --lyapunov: lambda1, lambda1_err, label, period

    def save(complete: bool, wall: float):
        meta = io.metadata(command=io.command_line("fullcar_mj.bifurcate", argv), **base_meta, complete=complete, finished=int(done.sum()), wall_s=round(wall, 3),
                           diverged_values=values[diverged], divergence_reasons=[r for r in reasons if r])
        io.save_npz(out / "bifurcation.npz", meta, values=values, q=q, qdot=qdot, t=t, param=np.array(args.param),
                    done=done, diverged=diverged, **extra)
        return meta

    # blocks of runs keep the batch busy on all threads while letting an interrupt keep finished blocks
    block = max(16, math.ceil(n / 4))
    reasons: list[str] = []
    t0 = time.perf_counter()
    bar = cli.progress(n * periods, f"bifurcate {args.param}", "run-periods")
    try:
        for lo in range(0, n, block):
            hi = min(n, lo + block)
            ps, rs = zip(*runs[lo:hi])
            res = strobe(list(ps), list(rs), periods=periods, keep=keep, kinematics=args.kinematics,
                         steps_per_period=steps_per_period, threads=threads, model_path=args.model,
                         progress=lambda k, m=hi - lo: bar.update(m))
            q[lo:hi], qdot[lo:hi], t[lo:hi], diverged[lo:hi] = res.q, res.qdot, res.t, res.diverged
            reasons.extend(r for r in res.reasons if r)
            done[lo:hi] = True
            if hi < n:
                save(complete=False, wall=time.perf_counter() - t0)
    finally:
        bar.close()
    if args.lyapunov:
        from .lyap import classify_sweep

        save(complete=False, wall=time.perf_counter() - t0)
        bar = cli.progress(20 + lyap_periods, "lambda1 per value", "period")
        try:
            extra.update(classify_sweep(runs, q, qdot, periods=periods, lyapunov_periods=lyap_periods,
                                        kinematics=args.kinematics, steps_per_period=steps_per_period,
                                        threads=threads, progress=lambda k: bar.update(1), model_path=args.model))
        finally:
            bar.close()
    meta = save(complete=True, wall=time.perf_counter() - t0)
    plot(values, q, args.param, meta, out / "bifurcation.png", labels=extra.get("label"))
    if recording.wanted(args):
        with recording.open_recording(args.rrd, args.spawn, meta=meta,
                                      blueprint=recording.bifurcation_blueprint(args.param)) as rec:
            recording.log_bifurcation(rec, values, q, args.param)
    for r in reasons:
        print(f"warning: {r}")
    print(f"wrote {out / 'bifurcation.npz'} and {out / 'bifurcation.png'} "
          f"({n} values, {time.perf_counter() - t0:.1f} s, {int(diverged.sum())} diverged)")
    return 0


if __name__ == "__main__":
    raise SystemExit(cli.run(main))
