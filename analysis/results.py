"""The one result base class of analysis/: ``ok``, ``reason``, ``units`` (in the spirit of scipy's
``OdeResult``: a result says whether it worked and why not, instead of raising).

Every estimator and the continuation return a frozen dataclass derived from :class:`Result`:
``reason`` is empty on success and a sentence on failure, ``ok`` is derived from it (a subclass may
add a numerical condition, e.g. finite exponents), ``units`` says in words what unit each field is
in. Invalid arguments are not results: they raise :class:`~analysis.validate.ParameterError`.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Result"]


@dataclass(frozen=True, kw_only=True)
class Result:
    """What every result shares. Both fields are keyword-only, so a subclass keeps its own
    positional fields first; a subclass sets its ``units`` default with
    ``units: str = dataclasses.field(default=..., kw_only=True)``."""

    units: str = ""
    reason: str = ""

    @property
    def ok(self) -> bool:
        return self.reason == ""
