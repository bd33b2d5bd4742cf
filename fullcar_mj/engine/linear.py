"""The car linearized in MuJoCo: the continuous-time Jacobian at a state, and natural frequencies.

mujoco.mjd_transitionFD would give the discrete map, but it refuses the RK4 integrator (4.0.1), so
the Jacobian comes from centred finite differences of mj_forward's qacc with the callback
installed: it holds MuJoCo's mass matrix, gravity and the compiled forces.
"""

from __future__ import annotations

import mujoco
import numpy as np

from ..model import (MAX_OMEGA_DT, QPOS_OF_PUBLIC_14, Params, Road, build_model, initial_state, max_frequency,
                     qpos_from_public)
from . import callback


def linearize(params: Params | None = None, road: Road | None = None, q=None, qdot=None, *,
              t: float = 0.0, kinematics: str = "paper", eps: float = 1e-7) -> np.ndarray:
    """Continuous-time Jacobian d(qdot, qddot)/d(q, qdot) (14, 14, public order) of the MuJoCo
    model at state (q, qdot) (default: rest) and time t."""
    params, road = params or Params(), road or Road()
    # nothing is stepped here: any valid RK4 step will do, so take the largest one (a stiff car is
    # no reason to refuse a linearization, and steps_per_period is no argument of this function)
    m = build_model(params, road, kinematics=kinematics, timestep=MAX_OMEGA_DT / max_frequency(params))
    d = mujoco.MjData(m)
    x = initial_state(q, qdot)
    x0 = np.concatenate([qpos_from_public(x[:7]), qpos_from_public(x[7:])])
    J = np.zeros((14, 14))
    with callback.installed():
        def qacc(y):
            d.qpos[:], d.qvel[:], d.time = y[:7], y[7:], t
            mujoco.mj_forward(m, d)
            return d.qacc.copy()
        for i in range(14):
            e = np.zeros(14)
            e[i] = eps
            J[7:, i] = (qacc(x0 + e) - qacc(x0 - e)) / (2 * eps)
    J[:7, 7:] = np.eye(7)
    return J[np.ix_(QPOS_OF_PUBLIC_14, QPOS_OF_PUBLIC_14)]


def natural_frequencies(params: Params | None = None, *, kinematics: str = "paper") -> np.ndarray:
    """Undamped natural frequencies [Hz] of the MuJoCo model at its rest state, ascending: the
    imaginary parts of the eigenvalues of `linearize` with the dampers off."""
    params = (params or Params()).replace(c_up=0.0, c_down=0.0, c_t=0.0)
    lam = np.linalg.eigvals(linearize(params, Road(A=0.0), kinematics=kinematics))
    return np.sort(np.abs(lam.imag))[::2] / (2 * np.pi)  # conjugate pairs
