"""Parameters of the full-car model and of the road (SPEC sections 1-3).

The defaults are Table 1 of the paper and are read from models/fullcar.xml, the single source of
truth: the model file holds the masses and inertias, the geometry (corner sites), g (gravity) and the
force-law and road numerics. Every field can be overridden; values are validated on construction.
"""

from __future__ import annotations

import dataclasses
import math
from functools import lru_cache
from pathlib import Path

import mujoco
import numpy as np

from .errors import ParameterError

#: Public state order everywhere (arrays, files, logs): body heave, roll, pitch, wheel heaves.
COORDINATES = ("z_s", "phi", "theta", "z_fl", "z_fr", "z_rl", "z_rr")
CORNERS = ("fl", "fr", "rl", "rr")
#: units of every field of Params and Road, and of the state coordinates
PARAM_UNITS = {
    "m_s": "kg", "I_phi": "kg m^2", "I_th": "kg m^2", "m_uf": "kg", "m_ur": "kg",
    "k_sf": "N/m", "k_sr": "N/m", "n_sf": "1", "n_sr": "1", "c_up": "N s/m", "c_down": "N s/m",
    "k_tf": "N/m", "k_tr": "N/m", "n_tf": "1", "n_tr": "1", "c_t": "N s/m", "a": "m", "b": "m", "s": "m",
    "g": "m/s^2", "A": "m", "f": "Hz", "alpha": "deg", "beta": "deg", "psi0": "rad",
}
UNITS = {"z_s": "m", "phi": "rad", "theta": "rad", "z_fl": "m", "z_fr": "m", "z_rl": "m", "z_rr": "m"}

MODEL_PATH = Path(__file__).resolve().parents[1] / "models" / "fullcar.xml"

# name -> (lower bound, lower bound inclusive, upper bound); the allowed range of each field.
_POSITIVE = (0.0, False, math.inf)
_NONNEGATIVE = (0.0, True, math.inf)
_EXPONENT = (1.0, True, 3.0)  # n < 1 makes the stiffness infinite at the free length
PARAM_RANGES = {
    "m_s": _POSITIVE, "I_phi": _POSITIVE, "I_th": _POSITIVE, "m_uf": _POSITIVE, "m_ur": _POSITIVE,
    "k_sf": _POSITIVE, "k_sr": _POSITIVE, "n_sf": _EXPONENT, "n_sr": _EXPONENT,
    "c_up": _NONNEGATIVE, "c_down": _NONNEGATIVE,
    "k_tf": _POSITIVE, "k_tr": _POSITIVE, "n_tf": _EXPONENT, "n_tr": _EXPONENT, "c_t": _NONNEGATIVE,
    "a": _POSITIVE, "b": _POSITIVE, "s": _POSITIVE, "g": _POSITIVE,
}
ROAD_RANGES = {
    "A": (0.0, True, 1.0),
    "f": (0.0, False, 100.0),
    "alpha": (-math.inf, False, math.inf),
    "beta": (-math.inf, False, math.inf),
    "psi0": (-math.inf, False, math.inf),
}


def describe_range(lo: float, lo_inclusive: bool, hi: float) -> str:
    if math.isinf(lo) and math.isinf(hi):
        return "any finite number"
    if math.isinf(hi):
        return f"{'>=' if lo_inclusive else '>'} {lo:g}"
    return f"{'[' if lo_inclusive else '('}{lo:g}, {hi:g}]"


def check_number(name: str, value, bounds) -> float:
    """Coerce to float and check the range; raise ParameterError naming the field otherwise."""
    allowed = describe_range(*bounds)
    if isinstance(value, bool):
        raise ParameterError(name, value, allowed, "a number is required")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(name, value, allowed, "not a number") from None
    lo, lo_inclusive, hi = bounds
    if not math.isfinite(x) or x < lo or (x == lo and not lo_inclusive) or x > hi:
        raise ParameterError(name, value, allowed)
    return x


def load_mjcf(path: str | Path) -> mujoco.MjModel:
    """Compile an MJCF file, turning a missing or broken file into a ParameterError."""
    path = Path(path)
    if not path.is_file():
        raise ParameterError("model", str(path), "a readable MJCF file", "no such file")
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except Exception as e:  # mujoco raises ValueError with the parser's message
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise ParameterError("model", str(path), "a readable MJCF file", first) from None


@lru_cache(maxsize=8)
def _compiled(path: str) -> mujoco.MjModel:
    return load_mjcf(path)


@lru_cache(maxsize=8)
def _defaults_from(path: str) -> dict:
    m = _compiled(path)
    body, site, numeric = m.body, m.site, m.numeric
    su, ti = numeric("suspension").data, numeric("tire").data
    inertia = body("chassis").inertia
    fl, rl, fr = site("corner_fl").pos, site("corner_rl").pos, site("corner_fr").pos
    return dict(
        m_s=body("chassis").mass[0], I_phi=inertia[0], I_th=inertia[1],
        m_uf=body("wheel_fl").mass[0], m_ur=body("wheel_rl").mass[0],
        k_sf=su[0], k_sr=su[1], n_sf=su[2], n_sr=su[3], c_up=su[4], c_down=su[5],
        k_tf=ti[0], k_tr=ti[1], n_tf=ti[2], n_tr=ti[3], c_t=ti[4],
        a=fl[0], b=-rl[0], s=fl[1] - fr[1], g=-m.opt.gravity[2],
    )


@lru_cache(maxsize=8)
def _road_defaults_from(path: str) -> dict:
    ro = _compiled(path).numeric("road").data
    return dict(A=ro[0], f=ro[1], alpha=ro[2], beta=ro[3], psi0=ro[4])


_D = {k: float(v) for k, v in _defaults_from(str(MODEL_PATH)).items()}
_R = {k: float(v) for k, v in _road_defaults_from(str(MODEL_PATH)).items()}


@dataclasses.dataclass(frozen=True)
class Params:
    """Vehicle parameters in SI units (names are SPEC's symbols). Defaults: Table 1, from the MJCF.

    ``c_up``/``c_down`` are the rebound (dDelta >= 0) and compression damping, front and rear.
    """

    m_s: float = _D["m_s"]
    I_phi: float = _D["I_phi"]
    I_th: float = _D["I_th"]
    m_uf: float = _D["m_uf"]
    m_ur: float = _D["m_ur"]
    k_sf: float = _D["k_sf"]
    k_sr: float = _D["k_sr"]
    n_sf: float = _D["n_sf"]
    n_sr: float = _D["n_sr"]
    c_up: float = _D["c_up"]
    c_down: float = _D["c_down"]
    k_tf: float = _D["k_tf"]
    k_tr: float = _D["k_tr"]
    n_tf: float = _D["n_tf"]
    n_tr: float = _D["n_tr"]
    c_t: float = _D["c_t"]
    a: float = _D["a"]
    b: float = _D["b"]
    s: float = _D["s"]
    g: float = _D["g"]

    def __post_init__(self):
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, check_number(f.name, getattr(self, f.name), PARAM_RANGES[f.name]))
        if self.I_phi > 2 * self.I_th:
            # diag(I_phi, I_th, I_th) must satisfy the triangle inequality for MuJoCo to accept it
            raise ParameterError("I_phi", self.I_phi, f"<= 2 I_th = {2 * self.I_th:g}",
                                 "the chassis inertia (I_phi, I_th, I_th) must be physical")

    @classmethod
    def from_model(cls, path: str | Path) -> "Params":
        """The parameters stored in another MJCF file of the same layout."""
        return cls(**_defaults_from(str(Path(path).resolve())))

    def replace(self, **changes) -> "Params":
        unknown = sorted(set(changes) - set(PARAM_RANGES))
        if unknown:
            raise ParameterError("parameter", unknown[0], "one of " + ", ".join(PARAM_RANGES))
        return dataclasses.replace(self, **changes)

    def asdict(self) -> dict:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class Road:
    """Phased sinusoidal road (SPEC section 2); angles in degrees, held fixed when f changes.

    r_fr = A sin(psi), r_fl = A sin(psi + beta), r_rr = A sin(psi + alpha),
    r_rl = A sin(psi + alpha + beta), with psi = 2 pi f t + psi0.
    """

    A: float = _R["A"]
    f: float = _R["f"]
    alpha: float = _R["alpha"]
    beta: float = _R["beta"]
    psi0: float = _R["psi0"]

    def __post_init__(self):
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, check_number(f.name, getattr(self, f.name), ROAD_RANGES[f.name]))

    @property
    def period(self) -> float:
        return 1.0 / self.f

    def phases(self) -> np.ndarray:
        """Phase of each corner (fl, fr, rl, rr) relative to the front-right wheel, in radians."""
        al, be = np.deg2rad(self.alpha), np.deg2rad(self.beta)
        return np.array([be, 0.0, al + be, al])

    def heights(self, t) -> np.ndarray:
        """Road heights (..., 4) under fl, fr, rl, rr at times t."""
        psi = 2 * np.pi * self.f * np.asarray(t, float)[..., None] + self.psi0
        return self.A * np.sin(psi + self.phases())

    @classmethod
    def from_model(cls, path: str | Path) -> "Road":
        """The road stored in another MJCF file of the same layout."""
        return cls(**_road_defaults_from(str(Path(path).resolve())))

    def replace(self, **changes) -> "Road":
        unknown = sorted(set(changes) - set(ROAD_RANGES))
        if unknown:
            raise ParameterError("road parameter", unknown[0], "one of " + ", ".join(ROAD_RANGES))
        return dataclasses.replace(self, **changes)

    def asdict(self) -> dict:
        return dataclasses.asdict(self)
