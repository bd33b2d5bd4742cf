"""The Wolf sensitivity study (docs/wolf-study.md): its settings grids per fidelity, and the seven
claim rows of the paper's per-coordinate Wolf exponents read from its summary (wolfstudy.json).

The grids are analysis.wolf_study.SettingsGrid's: the car's in units of the forcing period T
(delay, evolution time, series length) on the base series recorded every RK4 step; Lorenz's in
its time unit on a series sampled every 0.01. `wolf_rows(summary)` turns the job's summary into
(claim, paper, ours, difference, reading, status) tuples, status one of

* agrees: the paper's value lies inside the range of the estimates over the reasonable settings
  of that signal;
* close: it lies inside the range over all settings tried, but only settings outside the
  reasonable set reach it (named: the closest one);
* differs: outside every setting tried (the closest one named);
* missing: no estimate of that signal; outside: the study was not run (no summary).
"""

from __future__ import annotations

import math

from analysis.wolf_study import LORENZ_LAMBDA1, SettingsGrid

from ..model import COORDINATES
from . import paper

FIDELITIES = ("smoke", "quick", "paper")
#: the series accumulated after the transient [s] and the Lorenz samples, per fidelity
CAR_DURATION_S = {"smoke": 40.0, "quick": 300.0, "paper": 1500.0}
LORENZ_SAMPLES = {"smoke": 4000, "quick": 20_000, "paper": 50_000}
LORENZ_DT = 0.01
#: the Lorenz check: the settings most consistent across x, y, z recover LORENZ_LAMBDA1 to this
#: relative tolerance (Wolf's method scatters ~10 % over reasonable settings: docs/lyapunov.md)
LORENZ_TOLERANCE = 0.15
#: the system's λ1 at the paper's window (docs/lyapunov.md: MuJoCo two trajectories, 200 + 1500 s)
LAMBDA1_BITS = 0.1959
#: the settings shared by every grid when an axis is not varied (the project's own Wolf settings:
#: 16 samples per period, dimension 6, delay T/4, evolution one period, scales 1e-3 / 0.1 ptp)
CAR_DEFAULTS = dict(sampling="x8", length=math.inf, dim=6, tau=0.25, evolve=1.0, min_scale=1e-3, max_scale=0.1,
                    units="ptp", max_angle=0.3)
LORENZ_DEFAULTS = dict(sampling="dt0.01", length=math.inf, dim=3, tau=0.1, evolve=0.15, min_scale=1e-3,
                       max_scale=0.1, units="ptp", max_angle=0.3)
#: what "reasonable" means (docs/wolf-study.md), per system
CAR_REASONABLE_TEXT = (
    "dim 6 - 8 (the embedding theorem asks for dim > 2 D = 6.3 for the forced flow, D = 3.14 from the measured "
    "spectrum; dim 4 shows false neighbours); delay T/16 - T/4 (resolves the forcing phase; a strobed series: one "
    "sample, the period map's delay coordinates); evolution time T/4 - 4 T; max scale 0.02 - 0.2 and min scale "
    "<= 0.01 of the signal's own extent (ptp) or 0.08 - 0.8 and <= 0.04 of its standard deviation (std, about "
    "ptp/4), never limits shared by all signals in one unit (absolute:*); orientation limit 0.1 - 0.8 rad; a "
    "series of at least 300 s (or the whole series when it is shorter); any sampling")
LORENZ_REASONABLE_TEXT = (
    "dim 3 - 8 (Wolf et al. embed Lorenz in 3; the attractor's dimension is 2.06); delay 0.05 - 0.3 (up to "
    "about a third of its mean orbital period); evolution time 0.05 - 0.6; scales as for the car; a series of "
    "at least 100 time units (or the whole series); any sampling")
_SCALES = dict(min_scale=(0.0, 0.01), max_scale=(0.02, 0.2))
_STD_SCALES = ({"units": "std"}, dict(min_scale=(0.0, 0.04), max_scale=(0.08, 0.8)))


def car_grid(fidelity: str, steps_per_period: int, series_periods: float, period: float) -> SettingsGrid:
    """The car's grid: tau, evolve and length in forcing periods T (`period` seconds); samplings
    of the base series recorded every RK4 step: rk4 (every step), x8 (every 8th: 16 per period at
    128 steps), strobe (once per period, at the forcing phase of the window's start). The paper
    grid is the quick one with one more series length."""
    spp = int(steps_per_period)
    samplings = {"rk4": 1, "x8": max(1, spp // 16), "strobe": spp}
    lengths = {"smoke": (32.0,), "quick": (96.0, 320.0), "paper": (96.0, 320.0, 960.0)}[fidelity] + (math.inf,)
    if fidelity == "smoke":
        blocks = (dict(dim=(4, 6), evolve=(1.0, 2.0)),
                  dict(sampling=("strobe",), tau=(0.25, 1.0)),  # a strobe has no T/4 delay: rejected
                  dict(units=("ptp", "absolute:z_s")),
                  dict(length=lengths))
    else:
        blocks = (
            # embedding and evolution, 16 samples per period, the whole series
            dict(dim=(2, 3, 4, 6, 8), tau=(1 / 16, 1 / 8, 1 / 4, 1 / 2, 1.0), evolve=(0.25, 1.0, 4.0)),
            dict(dim=(6, 8), tau=(1 / 16, 1 / 8, 1 / 4), evolve=(0.5, 2.0)),
            # scale limits and their unit: each signal's own, or one set in SI units for all (absolute:*)
            dict(max_scale=(0.02, 0.05, 0.1, 0.2, 0.5), units=("ptp", "std", "absolute:z_s", "absolute:phi")),
            dict(min_scale=(0.0, 1e-2), max_scale=(0.05, 0.2)),
            dict(units=("absolute:z_s",), max_scale=(0.2, 0.5), dim=(4, 6), tau=(0.25, 0.5)),
            # sampling interval and series length
            dict(sampling=("rk4", "x8", "strobe"), length=lengths, tau=(0.25, 1.0), evolve=(1.0, 4.0)),
            # orientation limit
            dict(max_angle=(0.1, 0.2, 0.5, 0.8)),
        )
    reasonable = dict(dim=(6, 8), tau=(1 / 16, 0.25), evolve=(0.25, 4.0), units=("ptp", "std"), max_angle=(0.1, 0.8),
                      length=(min(960.0, float(series_periods)), math.inf), **_SCALES)
    return SettingsGrid(blocks=blocks, defaults=CAR_DEFAULTS, samplings=samplings, time_unit=period,
                        time_unit_name="T", reasonable=reasonable,
                        reasonable_if=(({"sampling": "strobe"}, dict(tau=(1.0, 1.0))), _STD_SCALES))


def lorenz_grid(fidelity: str, samples: int) -> SettingsGrid:
    """Lorenz's grid, in its time unit, on x, y, z sampled every LORENZ_DT."""
    samplings = {"dt0.01": 1, "dt0.02": 2, "dt0.05": 5}
    span = (samples - 1) * LORENZ_DT
    lengths = {"smoke": (20.0,), "quick": (50.0, 100.0), "paper": (50.0, 100.0, 200.0)}[fidelity] + (math.inf,)
    if fidelity == "smoke":
        blocks = (dict(dim=(3, 4), tau=(0.1, 0.2)), dict(length=lengths))
    else:
        blocks = (
            dict(dim=(2, 3, 4, 6), tau=(0.05, 0.1, 0.2, 0.3), evolve=(0.1, 0.3)),
            dict(dim=(3, 6), tau=(0.1, 0.2), evolve=(0.05, 0.15, 0.6)),
            dict(min_scale=(0.0, 1e-2), max_scale=(0.02, 0.05, 0.2, 0.5), units=("ptp", "std")),
            dict(sampling=tuple(samplings), length=lengths),
        )
    reasonable = dict(dim=(3, 8), tau=(0.05, 0.3), evolve=(0.05, 0.6), units=("ptp", "std"), max_angle=(0.1, 0.8),
                      length=(min(100.0, span), math.inf), **_SCALES)
    return SettingsGrid(blocks=blocks, defaults=LORENZ_DEFAULTS, samplings=samplings, time_unit=1.0,
                        time_unit_name="", reasonable=reasonable, reasonable_if=(_STD_SCALES,))


def _window(summary: dict) -> str:
    w = summary.get("window_s")
    return f" (t = {w[0]:g}-{w[1]:g} s)" if w else ""


def wolf_rows(summary: dict | None) -> list[tuple[str, str, str, str, str, str]]:
    """The seven rows (claim, paper, ours, difference, reading, status) of the paper's Wolf
    exponents from the study's summary (wolfstudy.json; None: the study was not run)."""
    rows = []
    coords = (summary or {}).get("coordinates", {})
    lam = (summary or {}).get("lambda1_bits")
    system = f"; the system's lambda1 is {lam:.3f} bits/s" if lam is not None else ""
    for name in COORDINATES:
        p = paper.WOLF_BITS[name]
        claim = f"Wolf exponent of {name}{_window(summary or {})}"
        if summary is None:
            rows.append((claim, f"{p:g} bits/s", "not computed", "not computed",
                         "the Wolf sensitivity study was not run at this fidelity", "outside"))
            continue
        c = coords.get(name)
        if not c or not c["all"]["n"]:
            why = "no entry for this signal" if not c else f"all {c['n_settings']} settings rejected or failed"
            rows.append((claim, f"{p:g} bits/s", "no estimate", "not computed", f"Wolf's method gave no value: {why}",
                         "missing"))
            continue
        r, a = c["reasonable"], c["all"]
        best = c.get("closest_reasonable") if c.get("target_inside_reasonable") else c.get("closest")
        near = (f"closest {best['value']:.3f} bits/s at {best['description']}" if best else "")
        if r["n"]:
            ours = (f"{r['min']:.3f}-{r['max']:.3f} bits/s over {r['n']} reasonable settings (median "
                    f"{r['median']:.3f}; {a['min']:.3f}-{a['max']:.3f} over all {a['n']})")
        else:
            ours = f"{a['min']:.3f}-{a['max']:.3f} bits/s over all {a['n']} settings (none reasonable)"
        if c.get("target_inside_reasonable"):
            diff = f"inside the reasonable range ({p - r['median']:+.3f} bits/s from its median)"
            reading = f"within the range of Wolf estimates for this signal: {near}"
            status = "agrees"
        elif c.get("target_inside_all"):
            edge = (r["min"] if p < r["min"] else r["max"]) if r["n"] else None
            diff = (f"{p - edge:+.3f} bits/s beyond the reasonable range" if edge is not None
                    else "no reasonable setting")
            reading = f"reached only by settings outside the reasonable set: {near}"
            status = "close"
        else:
            edge = a["min"] if p < a["min"] else a["max"]
            diff = f"{p - edge:+.3f} bits/s beyond every setting tried"
            reading = f"outside every setting tried: {near}"
            status = "differs"
        rows.append((claim, f"{p:g} bits/s", ours, diff, reading + system, status))
    return rows


def consistency_row(summary: dict | None) -> tuple[str, str, str, str, str, str]:
    """One more row: the reasonable setting at which the seven signals agree best (theory: every
    generic observable of one attractor has the same λ1), against the system's λ1. Status differs:
    the paper's 500-fold spread across signals is not what its signals give at that setting."""
    claim = "the seven signals' Wolf exponents (theory: one value, the system's lambda1)"
    p = f"{min(paper.WOLF_BITS.values()):g}-{max(paper.WOLF_BITS.values()):g} bits/s by signal"
    if not summary or not summary.get("consistent"):
        return (claim, p, "not computed", "not computed", "no reasonable setting gave a value for every signal",
                "outside" if not summary else "missing")
    best = summary["consistent"][0]
    lam = summary.get("lambda1_bits")
    vals = best["values"].values()
    ours = f"{min(vals):.3f}-{max(vals):.3f} bits/s (mean {best['mean']:.3f}, cv {best['cv']:.2f})"
    diff = (f"mean {best['mean'] - lam:+.3f} bits/s ({best['mean'] / lam - 1:+.0%}) from the system's lambda1 "
            f"{lam:.3f}") if lam else "no system lambda1"
    return (claim, p, ours, diff, f"the most consistent reasonable setting: {best['description']}", "differs")


def joint_row(summary: dict | None) -> tuple[str, str, str, str, str, str]:
    """One more row: the single setting (one configuration for all seven series, as the paper ran
    one) whose seven values come closest to the paper's seven (root-mean-square difference)."""
    claim = "the seven Wolf exponents together (one setting for every signal)"
    p = ", ".join(f"{paper.WOLF_BITS[c]:g}" for c in COORDINATES) + " bits/s"
    if not summary or not summary.get("closest_to_paper"):
        return (claim, p, "not computed", "not computed", "no setting gave a value for every signal",
                "outside" if not summary else "missing")
    j = summary["closest_to_paper"][0]
    ours = ", ".join(f"{j['values'][c]:.3f}" for c in COORDINATES) + " bits/s"
    corr = f", correlation {j['correlation']:.2f}" if j.get("correlation") is not None else ""
    return (claim, p, ours, f"rms {j['rms']:.3f} bits/s{corr}",
            f"closest single setting: {j['description']}" + ("" if j["reasonable"] else " (not a reasonable one)"),
            "agrees" if j["rms"] <= 0.05 else "close" if j["rms"] <= 0.1 else "differs")


__all__ = ["FIDELITIES", "CAR_DURATION_S", "LORENZ_SAMPLES", "LORENZ_DT", "LORENZ_TOLERANCE", "LORENZ_LAMBDA1",
           "LAMBDA1_BITS", "car_grid", "lorenz_grid", "wolf_rows", "consistency_row", "joint_row", "CAR_REASONABLE_TEXT",
           "LORENZ_REASONABLE_TEXT"]
