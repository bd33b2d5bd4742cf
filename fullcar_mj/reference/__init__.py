"""The independent reference: an analytic ODE of the same equations (NumPy, written from docs/model.md, no
code shared with the compiled callback) and its exact variational period map. It cross-checks the
engine; it is not a production path.
"""

from . import ode
from .tangent import OdeTangent, ode_tangent_map

__all__ = ["OdeTangent", "ode", "ode_tangent_map"]
