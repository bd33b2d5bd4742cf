"""fullcar-mj: the nonlinear 7-DOF full-vehicle model of Zhu & Ishitobi (2006) in MuJoCo.

model (MJCF + Params) -> simulation (MuJoCo with a compiled passive callback, batches) -> analysis
(engine-agnostic, on arrays) -> command-line jobs and plots. State order: COORDINATES.
"""

from .errors import DivergenceError, ParameterError
from .params import COORDINATES, CORNERS, MODEL_PATH, Params, Road
from .model import build_model
from .simulation import StrobeResult, Trajectory, simulate, strobe

__version__ = "0.1.0"
__all__ = ["COORDINATES", "CORNERS", "MODEL_PATH", "DivergenceError", "ParameterError", "Params", "Road",
           "StrobeResult", "Trajectory", "build_model", "simulate", "strobe"]
