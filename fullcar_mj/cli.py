"""What every command-line job shares: model/road options, one-line errors, progress."""

from __future__ import annotations

import argparse
import os
import sys
from typing import Callable

from tqdm import tqdm

from .errors import DivergenceError, ParameterError
from .model import DEFAULT_STEPS_PER_PERIOD, KINEMATICS
from .params import MODEL_PATH, PARAM_RANGES, ROAD_RANGES, Params, Road


class ArgumentParser(argparse.ArgumentParser):
    """argparse with its errors as one line on stderr (exit status 2)."""

    def error(self, message):
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        sys.exit(2)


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
    from .model import base_model

    base_model(args.model)  # a missing, broken or foreign model file fails here, naming --model
    params = Params.from_model(args.model).replace(**changes)
    road = Road.from_model(args.model).replace(
        **{k: getattr(args, k) for k in ("A", "f", "alpha", "beta") if getattr(args, k) is not None})
    if args.kinematics not in KINEMATICS:
        raise ParameterError("--kinematics", args.kinematics, "one of " + ", ".join(KINEMATICS))
    return params, road


def numerics_from_args(args) -> tuple[int | None, int]:
    spp = None if args.steps_per_period is None else parse_int("--steps-per-period", args.steps_per_period, 1)
    return spp, parse_int("--threads", args.threads, 0)


def sweepable() -> tuple[str, ...]:
    return tuple(k for k in ROAD_RANGES if k != "psi0") + tuple(PARAM_RANGES)


def progress(total: int, desc: str, unit: str) -> tqdm:
    return tqdm(total=total, desc=desc, unit=unit, unit_scale=True, dynamic_ncols=True,
                disable=os.environ.get("FULLCAR_NO_PROGRESS") == "1", file=sys.stderr)


def run(main: Callable[[list[str] | None], int], argv: list[str] | None = None) -> int:
    """Run a CLI main: bad input and divergence become one line on stderr and a non-zero exit."""
    prog = os.path.basename(sys.argv[0]) if argv is None else "fullcar_mj"
    try:
        return main(argv)
    except (ParameterError, DivergenceError) as e:
        sys.stderr.write(f"{prog}: error: {e}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write(f"{prog}: interrupted; finished work was kept\n")
        return 130
