"""Errors that name what went wrong in the user's terms."""

from analysis.validate import ParameterError

__all__ = ["ParameterError", "DivergenceError", "JobFailed"]


class DivergenceError(RuntimeError):
    """A simulation blew up (non-finite state, a MuJoCo bad-acceleration/position/velocity warning,
    on which MuJoCo stops or resets it, or a clock that did not reach its target time)."""

    def __init__(self, message: str, *, time: float | None = None, values: dict | None = None):
        self.time, self.values = time, values or {}
        super().__init__(message)


class JobFailed(RuntimeError):
    """A job that another job ran (a reproduction stage) failed; it printed its own error first."""
