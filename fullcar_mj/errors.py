"""Errors that name what went wrong in the user's terms."""


class ParameterError(ValueError):
    """A user-supplied value is outside its allowed range (the message names both)."""

    def __init__(self, name: str, value, allowed: str, detail: str = ""):
        self.name, self.value, self.allowed = name, value, allowed
        msg = f"{name} = {value!r} is invalid: allowed {allowed}"
        super().__init__(msg + (f" ({detail})" if detail else ""))


class DivergenceError(RuntimeError):
    """A simulation blew up (non-finite state, or MuJoCo's bad-acceleration/position/velocity
    warning, on which MuJoCo would silently reset the state)."""

    def __init__(self, message: str, *, time: float | None = None, values: dict | None = None):
        self.time, self.values = time, values or {}
        super().__init__(message)
