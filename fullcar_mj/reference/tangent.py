"""The analytic-ODE reference period map with its exact tangent map.

`OdeTangent` is ``tangent_step(x) -> (x_next, J)`` for one forcing period: classical RK4 on
reference.ode.rhs with the engine's steps per period (stage times t, t+h/2, t+h/2, t+h, as MuJoCo),
and the exact derivative of that RK4 map -- the same stages applied to the variational equation
with ode.jacobian (one-sided damper derivative, the branch rhs uses), Phi propagated as one 14 x 14
matrix. It shares no force code with the compiled callback, so it checks MuJoCo's FD tangent maps.
Python runs per RK4 step here: a reference, not a production path.
"""

from __future__ import annotations

import numpy as np

from ..model import DivergenceError, ParameterError, Params, Road, describe, timestep_for
from . import ode


class OdeTangent:
    """Call j starts at t0 + j T (see the module docstring)."""

    def __init__(self, params: Params | None = None, road: Road | None = None, *,
                 steps_per_period: int | None = None, t0: float = 0.0):
        self.params, self.road = params or Params(), road or Road()
        self.c = ode.constants(self.params)
        self.h = timestep_for(self.params, self.road, steps_per_period)
        self.steps_per_period = int(round(self.road.period / self.h))
        self.dt = self.road.period
        self.t0, self.calls = float(t0), 0

    @property
    def time(self) -> float:
        return self.t0 + self.calls * self.road.period

    def __call__(self, x):
        y = np.array(x, float)
        if y.shape != (14,):
            raise ParameterError("x", y.shape, "a state of shape (14,)")
        P = np.eye(14)
        h, c, road, rhs, jac = self.h, self.c, self.road, ode.rhs, ode.jacobian
        t0 = self.time
        for i in range(self.steps_per_period):
            t = t0 + i * h
            k1 = rhs(t, y, c, road)
            D1 = jac(t, y, c, road)
            y2 = y + h / 2 * k1
            k2 = rhs(t + h / 2, y2, c, road)
            D2 = jac(t + h / 2, y2, c, road) @ (np.eye(14) + h / 2 * D1)
            y3 = y + h / 2 * k2
            k3 = rhs(t + h / 2, y3, c, road)
            D3 = jac(t + h / 2, y3, c, road) @ (np.eye(14) + h / 2 * D2)
            y4 = y + h * k3
            k4 = rhs(t + h, y4, c, road)
            D4 = jac(t + h, y4, c, road) @ (np.eye(14) + h * D3)
            y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            P = (np.eye(14) + h / 6 * (D1 + 2 * D2 + 2 * D3 + D4)) @ P
        if not np.all(np.isfinite(y)):
            raise DivergenceError(f"the ODE diverged in the forcing period starting at t = {t0:.6g} s with "
                                  f"{describe(self.params, self.road)}", time=t0,
                                  values=describe(self.params, self.road))
        self.calls += 1
        return y, P


def ode_tangent_map(params=None, road=None, **kw) -> OdeTangent:
    return OdeTangent(params, road, **kw)
