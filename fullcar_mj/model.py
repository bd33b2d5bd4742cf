"""Building MuJoCo models of the full car for given parameters, road, kinematics and step.

`model_fields` is the one place that maps (Params, Road, kinematics, timestep) onto MjModel fields:
`build_model` writes them into one compiled model, and the batch runner writes the same values as
per-simulation rows of expanded fields.
"""

from __future__ import annotations

import copy
import math
from functools import lru_cache
from pathlib import Path

import mujoco
import numpy as np

from .errors import ParameterError
from .params import CORNERS, MODEL_PATH, Params, Road, load_mjcf

KINEMATICS = {"paper": 0, "rigid": 1}

#: public q = qpos[QPOS_OF_PUBLIC]; MuJoCo's dof order is heave, pitch, roll, wheels
QPOS_OF_PUBLIC = np.array([0, 2, 1, 3, 4, 5, 6])
#: qpos = q[PUBLIC_OF_QPOS]
PUBLIC_OF_QPOS = np.argsort(QPOS_OF_PUBLIC)

DEFAULT_STEPS_PER_PERIOD = 128
MIN_STEPS_PER_PERIOD = 16
#: RK4 accuracy bound on omega_max * dt (RK4's stability limit on the imaginary axis is 2.83)
MAX_OMEGA_DT = 0.5

_LAYOUT = dict(
    numeric=("fullcar", "suspension", "tire", "road"),
    site=tuple(f"corner_{k}" for k in CORNERS) + tuple(f"hub_{k}" for k in CORNERS),
    body=("world", "chassis") + tuple(f"wheel_{k}" for k in CORNERS),
    joint=("heave", "pitch", "roll") + tuple(f"wheel_{k}" for k in CORNERS),
)


def check_layout(m: mujoco.MjModel) -> None:
    """Raise ValueError unless m has the layout the compiled callback reads (see the MJCF header)."""
    counts = dict(numeric=m.nnumeric, site=m.nsite, body=m.nbody, joint=m.njnt)
    for kind, names in _LAYOUT.items():
        have = tuple(getattr(m, kind)(i).name for i in range(min(len(names), counts[kind])))
        if have != names:
            raise ValueError(f"model layout: {kind}s must start with {names}, found {have}")
    types = tuple(int(t) for t in m.jnt_type)
    slide, hinge = int(mujoco.mjtJoint.mjJNT_SLIDE), int(mujoco.mjtJoint.mjJNT_HINGE)
    if m.nv != 7 or types != (slide, hinge, hinge) + (slide,) * 4:
        raise ValueError("model layout: joints must be slide, hinge, hinge, then four slides")
    if list(m.site_bodyid[:8]) != [1] * 4 + [2, 3, 4, 5]:
        raise ValueError("model layout: corner sites on the chassis, hub sites on the wheels")
    if not np.allclose(m.body_quat[1:6], [1, 0, 0, 0]):
        raise ValueError("model layout: chassis and wheels must not be rotated at q = 0")


@lru_cache(maxsize=8)
def _base(path: str, visual: bool) -> mujoco.MjModel:
    m = load_mjcf(path)
    try:
        check_layout(m)
    except ValueError as e:
        raise ParameterError("model", path, "an MJCF file with the fullcar layout", str(e)) from None
    if not visual:
        # The geoms only draw the car (no mass, no contacts), yet MuJoCo places every one of them at
        # each of RK4's four stages: without them a step is ~8 % cheaper and bit-for-bit the same.
        spec = mujoco.MjSpec.from_file(path)
        for geom in list(spec.geoms):
            spec.delete(geom)
        m = spec.compile()
    return m


def base_model(model_path: str | Path | None = None, *, visual: bool = True) -> mujoco.MjModel:
    """A fresh copy of the compiled MJCF (default: models/fullcar.xml), layout checked; with
    visual=False, without its (purely visual) geoms, for simulation."""
    return copy.copy(_base(str(Path(model_path or MODEL_PATH).resolve()), visual))


def max_frequency(params: Params) -> float:
    """Upper bound of the natural angular frequencies [rad/s]: a wheel between its tire and its
    spring, linearized at the static equilibrium (k_eff = n W / D for a load W at offset D)."""
    worst = 0.0
    for front in (True, False):
        share = (params.b if front else params.a) / (2 * (params.a + params.b))
        Ws = share * params.m_s * params.g
        m_u = params.m_uf if front else params.m_ur
        Wt = Ws + m_u * params.g
        ks, ns = (params.k_sf, params.n_sf) if front else (params.k_sr, params.n_sr)
        kt, nt = (params.k_tf, params.n_tf) if front else (params.k_tr, params.n_tr)
        Ks, Kt = 100 ** (ns - 1) * ks, 100 ** (nt - 1) * kt
        k_eff = ns * Ks ** (1 / ns) * Ws ** (1 - 1 / ns) + nt * Kt ** (1 / nt) * Wt ** (1 - 1 / nt)
        worst = max(worst, math.sqrt(k_eff / m_u))
    return worst


def timestep_for(params: Params, road: Road, steps_per_period: int | None = None,
                 timestep: float | None = None) -> float:
    """The RK4 step: one forcing period / steps_per_period, or an explicit timestep; checked
    against the fastest mode of the car (omega_max dt <= MAX_OMEGA_DT)."""
    omega = max_frequency(params)
    dt_max = MAX_OMEGA_DT / omega
    if timestep is not None:
        if steps_per_period is not None:
            raise ParameterError("timestep", timestep, "unset when steps_per_period is given")
        try:
            dt = float(timestep)
        except (TypeError, ValueError):
            raise ParameterError("timestep", timestep, f"(0, {dt_max:.3g}] s") from None
        if not (0 < dt <= dt_max):
            raise ParameterError("timestep", timestep, f"(0, {dt_max:.3g}] s",
                                 f"RK4 accuracy needs omega_max dt <= {MAX_OMEGA_DT}, "
                                 f"omega_max = {omega:.1f} rad/s")
        return dt
    n = DEFAULT_STEPS_PER_PERIOD if steps_per_period is None else steps_per_period
    n_min = max(MIN_STEPS_PER_PERIOD, math.ceil(road.period / dt_max))
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < n_min:
        raise ParameterError("steps_per_period", n, f"an integer >= {n_min} at f = {road.f:g} Hz",
                             f"RK4 accuracy needs omega_max dt <= {MAX_OMEGA_DT}, "
                             f"omega_max = {omega:.1f} rad/s")
    return road.period / int(n)


def model_fields(base: mujoco.MjModel, params: Params, road: Road, kinematics: str,
                 timestep: float) -> dict[str, np.ndarray]:
    """MjModel field values (full arrays) that realize params/road/kinematics/timestep."""
    if kinematics not in KINEMATICS:
        raise ParameterError("kinematics", kinematics, "one of " + ", ".join(KINEMATICS))
    p = params
    body_mass = base.body_mass.copy()
    body_inertia = base.body_inertia.copy()
    body_pos = base.body_pos.copy()
    site_pos = base.site_pos.copy()
    numeric = base.numeric_data.copy()
    body_mass[1] = p.m_s
    body_inertia[1] = (p.I_phi, p.I_th, p.I_th)
    corner_xy = {"fl": (p.a, p.s / 2), "fr": (p.a, -p.s / 2), "rl": (-p.b, p.s / 2), "rr": (-p.b, -p.s / 2)}
    for k, name in enumerate(CORNERS):
        body_mass[2 + k] = p.m_uf if name[0] == "f" else p.m_ur
        site_pos[k, :2] = corner_xy[name]  # corner site on the chassis
        body_pos[2 + k, :2] = corner_xy[name]  # the wheel's slide joint right under it
    adr = base.numeric_adr
    numeric[adr[0] + 1] = KINEMATICS[kinematics]
    numeric[adr[1]:adr[1] + 6] = (p.k_sf, p.k_sr, p.n_sf, p.n_sr, p.c_up, p.c_down)
    numeric[adr[2]:adr[2] + 5] = (p.k_tf, p.k_tr, p.n_tf, p.n_tr, p.c_t)
    numeric[adr[3]:adr[3] + 5] = (road.A, road.f, road.alpha, road.beta, road.psi0)
    return {
        "body_mass": body_mass, "body_inertia": body_inertia, "body_pos": body_pos,
        "site_pos": site_pos, "numeric_data": numeric,
        "opt.gravity": np.array([0.0, 0.0, -p.g]), "opt.timestep": np.array(timestep),
    }


def set_field(m: mujoco.MjModel, name: str, value) -> None:
    if name.startswith("opt."):
        attr = name[4:]
        if np.ndim(value) == 0:
            setattr(m.opt, attr, float(value))
        else:
            getattr(m.opt, attr)[:] = value
    else:
        getattr(m, name)[:] = value


def build_model(params: Params | None = None, road: Road | None = None, *, kinematics: str = "paper",
                steps_per_period: int | None = None, timestep: float | None = None,
                model_path: str | Path | None = None, visual: bool = True) -> mujoco.MjModel:
    """A compiled MjModel of the car for these parameters (default Table 1) and road.

    The step is one forcing period / steps_per_period (default 128), so stroboscopic instants
    t_k = k/f fall on steps; or an explicit `timestep` (seconds) for sweeps over f. visual=False
    leaves out the geoms, which only draw the car.
    """
    params = params or Params()
    road = road or Road()
    m = base_model(model_path, visual=visual)
    dt = timestep_for(params, road, steps_per_period, timestep)
    for name, value in model_fields(m, params, road, kinematics, dt).items():
        set_field(m, name, value)
    mujoco.mj_setConst(m, mujoco.MjData(m))
    return m


def qpos_from_public(q) -> np.ndarray:
    return np.asarray(q, float)[..., PUBLIC_OF_QPOS]


def public_from_qpos(qpos) -> np.ndarray:
    return np.asarray(qpos, float)[..., QPOS_OF_PUBLIC]
