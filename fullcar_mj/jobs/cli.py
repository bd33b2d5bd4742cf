"""What every command-line job shares: model/road options, scanned values, one-line errors, progress."""

from __future__ import annotations

import argparse
import os
import sys
from typing import Callable

import numpy as np
from tqdm import tqdm

from ..model import (DEFAULT_STEPS_PER_PERIOD, KINEMATICS, MODEL_PATH, PARAM_RANGES, ROAD_RANGES,
                     DivergenceError, ParameterError, Params, Road, base_model)


class ArgumentParser(argparse.ArgumentParser):
    """argparse with its errors as one line on stderr (exit status 2)."""

    def error(self, message):
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        sys.exit(2)


def prog(module: str) -> str:
    """The program name every message of a job starts with."""
    return f"python -m {module}"


def add_model_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("road and vehicle (defaults: the paper's, from models/fullcar.xml)")
    road = Road()
    g.add_argument("--A", type=str, default=None, help=f"road amplitude [m] (default {road.A:g})")
    g.add_argument("--f", type=str, default=None, help=f"road frequency [Hz] (default {road.f:g})")
    g.add_argument("--alpha", type=str, default=None, help=f"front-rear phase [deg] (default {road.alpha:g})")
    g.add_argument("--beta", type=str, default=None, help=f"left-right phase [deg] (default {road.beta:g})")
    g.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="override a vehicle parameter (repeatable): " + ", ".join(PARAM_RANGES))
    g.add_argument("--kinematics", default="paper", help="paper (SPEC small-angle formula) or rigid (MuJoCo sites)")
    g.add_argument("--model", default=str(MODEL_PATH),
                   help="MJCF file with the fullcar layout; its values are the defaults (default models/fullcar.xml)")
    n = p.add_argument_group("numerics")
    n.add_argument("--steps-per-period", type=str, default=None,
                   help=f"RK4 steps per forcing period (default {DEFAULT_STEPS_PER_PERIOD})")
    n.add_argument("--threads", type=str, default="0", help="threads for batches (0: all cores)")


def parse_int(name: str, text, lo: int) -> int:
    try:
        x = int(str(text))
    except ValueError:
        raise ParameterError(name, text, f"an integer >= {lo}") from None
    if x < lo:
        raise ParameterError(name, text, f"an integer >= {lo}")
    return x


def model_from_args(args) -> tuple[Params, Road]:
    """Params and Road from --set and --A/--f/--alpha/--beta (validated; errors name the option)."""
    changes = {}
    for item in args.set:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep:
            raise ParameterError("--set", item, "NAME=VALUE with NAME one of " + ", ".join(PARAM_RANGES))
        if name not in PARAM_RANGES:
            raise ParameterError("--set", name, "a parameter name: one of " + ", ".join(PARAM_RANGES))
        changes[name] = value.strip()
    base_model(args.model)  # a missing, broken or foreign model file fails here, naming --model
    params = Params.from_model(args.model).replace(**changes)
    road = Road.from_model(args.model).replace(
        **{k: getattr(args, k) for k in ("A", "f", "alpha", "beta") if getattr(args, k) is not None})
    if args.kinematics not in KINEMATICS:
        raise ParameterError("--kinematics", args.kinematics, "one of " + ", ".join(KINEMATICS))
    return params, road


def parse_job(parser: argparse.ArgumentParser, argv) -> tuple:
    """(args, params, road, steps_per_period, threads) of a job's command line."""
    args = parser.parse_args(argv)
    params, road = model_from_args(args)
    return (args, params, road, *numerics_from_args(args))


def numerics_from_args(args) -> tuple[int | None, int]:
    spp = None if args.steps_per_period is None else parse_int("--steps-per-period", args.steps_per_period, 1)
    return spp, parse_int("--threads", args.threads, 0)


def scannable() -> tuple[str, ...]:
    """Names a scan (bifurcate, lyapunov --param) may vary: the road's and the vehicle's."""
    return tuple(k for k in ROAD_RANGES if k != "psi0") + tuple(PARAM_RANGES)


def add_scan_arguments(g, *, default: str | None, example: str) -> None:
    g.add_argument("--param", default=default, help="scanned parameter: " + ", ".join(scannable()))
    g.add_argument("--start", default=None)
    g.add_argument("--stop", default=None, help="inclusive")
    g.add_argument("--num", default=None)
    g.add_argument("--values", default=None, help=f"explicit values, e.g. {example}")


def scan_values(args) -> np.ndarray:
    """The values of a scan: --values, or --start/--stop/--num (stop inclusive); alpha alone
    defaults to 0..359 deg in 1 deg steps (Fig. 4)."""
    if args.values is not None:
        items = [x.strip() for x in args.values.split(",") if x.strip()]
        if not items:
            raise ParameterError("--values", args.values, "a non-empty comma-separated list of numbers")
        try:
            return np.array([float(x) for x in items])
        except ValueError:
            raise ParameterError("--values", args.values, "a comma-separated list of numbers") from None
    if args.param == "alpha" and args.start is None and args.stop is None and args.num is None:
        return np.arange(360.0)
    if args.start is None or args.stop is None or args.num is None:
        raise ParameterError("--start/--stop/--num", (args.start, args.stop, args.num),
                             f"all three (or --values) when scanning {args.param}")
    try:
        start, stop = float(args.start), float(args.stop)
    except ValueError:
        raise ParameterError("--start/--stop", (args.start, args.stop), "numbers") from None
    return np.linspace(start, stop, parse_int("--num", args.num, 1))


def scan_runs(param: str, values: np.ndarray, params: Params, road: Road) -> list[tuple[Params, Road]]:
    """One (Params, Road) per scanned value; every value is validated before anything runs."""
    if param not in scannable():
        raise ParameterError("--param", param, "one of " + ", ".join(scannable()))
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


def progress(total: int, desc: str, unit: str) -> tqdm:
    return tqdm(total=total, desc=desc, unit=unit, unit_scale=True, dynamic_ncols=True,
                disable=os.environ.get("FULLCAR_NO_PROGRESS") == "1", file=sys.stderr)


def run(main: Callable[[list[str] | None], int], argv: list[str] | None = None) -> int:
    """Run a job's main: bad input, divergence and write failures become one line on stderr
    (prefixed like argparse's own errors) and a non-zero exit."""
    module = sys.modules[main.__module__]
    spec = getattr(module, "__spec__", None)  # python -m runs a job as __main__; its spec keeps the name
    name = prog(spec.name if spec is not None else main.__module__)
    try:
        return main(argv)
    except (ParameterError, DivergenceError) as e:
        sys.stderr.write(f"{name}: error: {e}\n")
        return 2
    except OSError as e:  # a write that failed after the checks (full disk, removed folder)
        sys.stderr.write(f"{name}: error: cannot write {e.filename or 'an output'}: {e.strerror or e}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write(f"{name}: interrupted\n")
        return 130
