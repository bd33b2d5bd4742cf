"""The one vocabulary of a comparison with the paper: every claim of the report (claims.Claim.status)
and every row of the sweep's comparison.csv (sweep_tables.comparison_rows) has one of these statuses,
defined here and nowhere else (REPORT.md's status line is written from this table).
"""

from __future__ import annotations

AGREES, CLOSE, DIFFERS, MISSING, OUTSIDE = "agrees", "close", "differs", "missing", "outside"
#: a status of the sweep's comparison.csv only: a feature found that the paper does not report (no claim)
EXTRA = "extra"

#: status -> its one-line definition, in the report's order. The margins are the code's:
#: sweep_tables.MATCH_TOL = 0.15 Hz, 2 x claims.BAND_GAP_DEG = 10 deg (tests/test_reproduce.py checks)
STATUSES = {
    AGREES: "a jump within 0.15 Hz, a region whose ends are within 0.15 Hz, an alpha band whose ends are "
            "within 10 deg, a Wolf exponent inside the range of our estimates over Wolf's reasonable settings",
    CLOSE: "found, but weaker (a step between 5 % and 20 %) or farther, or a Wolf exponent that only "
           "settings outside the reasonable set reach",
    DIFFERS: "a value outside those margins (for Wolf: outside every setting tried), or the opposite finding",
    MISSING: "not found",
    OUTSIDE: "not computed at this fidelity",
}
#: the count of each status as the report's and the sweep's summaries say it ("22 agree, 2 close")
VERBS = {AGREES: "agree", CLOSE: "close", DIFFERS: "differ", MISSING: "missing", OUTSIDE: "not computed"}
#: the statuses of the sweep's comparison.csv: EXTRA = found, but the paper does not report it
SWEEP_STATUSES = (AGREES, CLOSE, MISSING, OUTSIDE, EXTRA)
EXTRA_DEFINITION = "found, but not reported by the paper (no claim; listed under the figure)"


def legend() -> str:
    """The statuses and their definitions on one line, as REPORT.md prints them."""
    return "Status: " + "; ".join(f"*{k}*: {v}" for k, v in STATUSES.items()) + "."


def summary(statuses) -> str:
    """Counts of a list of statuses in the table's order: '22 agree, 2 close'."""
    statuses = list(statuses)
    return ", ".join(f"{statuses.count(k)} {VERBS[k]}" for k in STATUSES if statuses.count(k))
