"""The paper's quantitative claims against our outputs: one Claim per statement of sections 3-4.

Every "ours" value is read from a stage's outputs (stages.py); the paper's values come from
paper.py. Status: one of statuses.STATUSES (agrees, close, differs, missing, outside), the
vocabulary the sweep's comparison.csv uses too.
"""

from __future__ import annotations

import csv
import math
import dataclasses
import json
from pathlib import Path

import numpy as np

from analysis.classify import MAX_PERIOD, PERIOD_TOL
from analysis.continuation import KINDS
from analysis.periodicity import recurrence_period

from ..model import COORDINATES
from . import paper
from .statuses import AGREES, CLOSE, OUTSIDE
from .stages import npz_meta
from .sweep_tables import MATCH_TOL

#: non-periodic alpha values at most this far apart are one band [deg] (short periodic windows
#: inside a chaotic band, which Fig. 5 shows, do not split it)
BAND_GAP_DEG = 5.0
#: the paper's band and ours are compared when they overlap within this margin [deg]
BAND_MARGIN_DEG = 10.0
NONPERIODIC = ("chaotic", "quasi-periodic")
#: the simultaneity claim tests each coordinate's strobe sequence for a period <= MAX_PERIOD to
#: PERIOD_TOL x its largest |value| (analysis.classify's tolerance: a looser 1e-2 takes thin tori
#: near a 1:15 resonance for period 15 in some coordinates only)
SIMULTANEITY_RTOL, SIMULTANEITY_MAX_PERIOD = PERIOD_TOL, MAX_PERIOD
#: the claim holds when this share of the alpha values has all coordinates periodic or none
SIMULTANEITY_SHARE = 0.95


def _periodic(x: np.ndarray) -> bool:
    return recurrence_period(x, SIMULTANEITY_RTOL * float(np.abs(x).max()), max_period=SIMULTANEITY_MAX_PERIOD)[0] > 0


@dataclasses.dataclass
class Claim:
    figure: str
    claim: str
    paper: str
    ours: str
    difference: str
    reading: str
    status: str  #: one of statuses.STATUSES: agrees, close, differs, missing, outside

    def row(self) -> list[str]:
        return list(dataclasses.astuple(self))


CLAIM_HEADER = [f.name for f in dataclasses.fields(Claim)]


def read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _direction(d: str) -> str:
    return "f increasing" if d == "up" else "f decreasing"


def sweep_claims(folder: Path) -> list[Claim]:
    """Section 3: every jump and region of paper.FEATURES, from the sweep's comparison.csv (found by
    reproduction.sweep_tables.comparison_rows on the computed response), with the nearest found feature for
    the ones not found."""
    meta = npz_meta(folder / "sweep.npz")
    s = meta["settings"]
    jumps, regions = read_csv(folder / "jumps.csv"), read_csv(folder / "regions.csv")
    out = []
    for r in read_csv(folder / "comparison.csv"):
        if not r["paper_hz"]:
            continue  # a feature the paper does not report (listed in the figure's section)
        d, c, kind, st = r["direction"], r["coordinate"], r["feature"], r["status"]
        note = r["paper_note"]
        claim = f"{c}, {_direction(d)}: {kind}" + ("" if note == kind else f" ({note})")
        paper_value = f"{r['paper_hz']} Hz"
        status = st  # the sweep's comparison decides it (sweep_tables.comparison_rows), in the same words
        if kind == "jump" and st in (AGREES, CLOSE):
            ours, diff = f"{r['found_hz']} Hz", f"{float(r['delta_hz']):+.3f} Hz"
            reading = (f"jump {r['found_detail']}" if st == AGREES else
                       f"a smaller step, {r['found_detail']}, below the 20 % jump threshold (found at 5 %)")
        elif st in (AGREES, CLOSE):  # a region
            lo, hi = (float(x) for x in r["delta_hz"].split("/"))
            ours, diff = f"{r['found_hz']} Hz", f"{lo:+.3f} / {hi:+.3f} Hz (start / end)"
            reading = f"found {r['found_detail']}"
        elif st == OUTSIDE:
            ours = f"not swept (grid {s['fmin']:g}-{s['fmax']:g} Hz)"
            diff, reading = "not computed", "outside this fidelity's frequency grid"
        else:  # missing (statuses.MISSING): the nearest feature of the same kind, direction and coordinate
            target = float(r["paper_hz"].split("-")[0])
            if kind == "jump":
                cand = [(abs(0.5 * (float(j["f_before"]) + float(j["f_after"])) - target),
                         0.5 * (float(j["f_before"]) + float(j["f_after"]))) for j in jumps
                        if j["direction"] == d and j["coordinate"] == c]
            else:
                cand = [(min(abs(float(g["f_lo"]) - target), abs(float(g["f_hi"]) - target)),
                         f"{float(g['f_lo']):g}-{float(g['f_hi']):g}") for g in regions
                        if g["direction"] == d and g["coordinate"] == c]
            if cand:
                dist, near = min(cand, key=lambda x: x[0])
                ours = f"none within {MATCH_TOL:g} Hz; nearest {kind} {near if isinstance(near, str) else f'{near:.4g}'} Hz"
                diff = f"{dist:.3f} Hz to the nearest"
            else:
                ours, diff = f"no {kind} of {c} in this direction", f"{len(jumps) + len(regions)} features elsewhere"
            reading = f"not found (grid df = {s['df']:g} Hz, {s['dwell']:g} s per step)"
        out.append(Claim("Fig. 3", claim, paper_value, ours, diff, reading, status))
    return out


def bands(values: np.ndarray, flag: np.ndarray, gap: float = BAND_GAP_DEG) -> list[tuple[float, float, int]]:
    """Maximal runs of flagged values, consecutive ones at most `gap` apart: (lo, hi, count)."""
    v = np.sort(values[flag])
    out = []
    for x in v:
        if out and x - out[-1][1] <= gap + 1e-9:
            out[-1] = (out[-1][0], x, out[-1][2] + 1)
        else:
            out.append((x, x, 1))
    return out


def format_bands(bands) -> str:
    return ", ".join(f"{lo:g}-{hi:g}" for lo, hi, _ in bands) if bands else "none"


def alpha_claims(folder: Path) -> list[Claim]:
    """Section 4: the chaotic alpha ranges of Fig. 4, from the labels bifurcate --lyapunov computed
    (analysis.classify on the strobe points with lambda1)."""
    with np.load(folder / "bifurcation.npz") as z:
        values, labels, q = z["values"], z["label"].astype(str), z["q"]
    nonper = np.isin(labels, NONPERIODIC)
    ours_np, ours_ch = bands(values, nonper), bands(values, labels == "chaotic")
    vmin, vmax = float(values.min()), float(values.max())
    out = []
    for lo, hi in paper.ALPHA_BANDS:
        lo_eff, hi_eff = max(lo, vmin), min(hi, vmax)  # "290 <= alpha < 360": to the grid's end
        over = [b for b in ours_np if b[0] <= hi + BAND_MARGIN_DEG and b[1] >= lo - BAND_MARGIN_DEG]
        inside = (values >= lo) & (values <= hi)
        frac = float(nonper[inside].mean()) if inside.any() else float("nan")
        chaotic_in = [b for b in ours_ch if b[0] <= hi and b[1] >= lo]
        n_ch = int((labels[inside] == "chaotic").sum())
        n_in, n_qp = int(inside.sum()), int((labels[inside] == "quasi-periodic").sum())
        claim = f"{lo:g} <= alpha <= {hi:g} deg: where the motion is not periodic (band edges)"
        if over:
            flo, fhi = min(b[0] for b in over), max(b[1] for b in over)
            ours = f"non-periodic {flo:g}-{fhi:g} deg"
            worst = max(abs(flo - lo_eff), abs(fhi - hi_eff))
            diff = f"{flo - lo_eff:+g} / {fhi - hi_eff:+g} deg (start / end)"
            status = "agrees" if worst <= 2 * BAND_GAP_DEG else "close"
            margin = (f"; the larger edge difference, {worst:g} deg, is {worst / (2 * BAND_GAP_DEG):.0%} of the "
                      f"{2 * BAND_GAP_DEG:g} deg margin")
        else:
            ours, diff, status, margin = "periodic throughout", f"{frac:.0%} of the values non-periodic", "differs", ""
        reading = (f"{frac:.0%} of the {n_in} values in the paper's range are non-periodic" + margin +
                   " (the orbit rows below name the bifurcation at each edge)")
        out.append(Claim("Fig. 4", claim, f"{lo:g}-{hi:g} deg", ours, diff, reading, status))
        # the nature of the motion there: the paper calls the band chaotic
        nature = f"{lo:g} <= alpha <= {hi:g} deg: the non-periodic motion there is chaotic (lambda1 > 0)"
        ours = f"chaotic at {n_ch} of {n_in} values, quasi-periodic at {n_qp} of {n_in}"
        reading = (f"lambda1 > 0 in {format_bands(chaotic_in)} deg" if n_ch else
                   "no value with lambda1 > 0: the motion there is quasi-periodic (a torus), not chaotic")
        out.append(Claim("Fig. 4", nature, "chaotic", ours, f"{n_ch} chaotic values" if n_ch else "none chaotic",
                         reading, "agrees" if n_ch else "differs"))
    out.append(simultaneity_claim(values, q))
    return out


def simultaneity_claim(values: np.ndarray, q: np.ndarray) -> Claim:
    """Section 4: "the responses of sprung mass and unsprung masses become chaotic simultaneously":
    per alpha, is each coordinate's strobe sequence periodic (period <= 16, to 0.1 % of its own
    amplitude), and do all seven agree?"""
    ok = np.all(np.isfinite(q), axis=(1, 2))
    periodic = np.array([[_periodic(q[i, :, j])
                          for j in range(q.shape[2])] for i in np.flatnonzero(ok)]).reshape(-1, q.shape[2])
    agree = periodic.all(axis=1) | ~periodic.any(axis=1)
    bad = values[ok][~agree]
    n = int(ok.sum())
    shown = ", ".join(f"{v:g}" for v in bad[:12]) + (", ..." if bad.size > 12 else "")
    return Claim("Fig. 4", "body and wheels become chaotic simultaneously (all seven coordinates)",
                 "simultaneously", f"all seven periodic or all non-periodic at {int(agree.sum())} of {n} values",
                 f"{bad.size} values disagree", (f"disagreeing alpha [deg]: {shown}" if bad.size else
                 "no alpha where some coordinates are periodic and others not") +
                 f" (strobe period <= {SIMULTANEITY_MAX_PERIOD} to {SIMULTANEITY_RTOL:g} x each coordinate's "
                 "amplitude)", "agrees" if agree.mean() >= SIMULTANEITY_SHARE else "differs")


def fig5_claim(folder: Path) -> Claim:
    with np.load(folder / "lyapunov_alpha.npz") as z:
        values, labels, lam = z["values"], z["label"].astype(str), z["lambda1"]
    n = len(values)
    counts = {k: int((labels == k).sum()) for k in ("periodic", "quasi-periodic", "chaotic", "divergent")}
    both = counts["periodic"] > 0 and counts["chaotic"] > 0
    periodic_bands = bands(values, labels == "periodic", gap=float(np.min(np.diff(values))) if n > 1 else 1.0)
    ours = (f"chaotic {counts['chaotic']}, periodic {counts['periodic']}, quasi-periodic "
            f"{counts['quasi-periodic']} of {n} values")
    lam_ok = lam[np.isfinite(lam)]
    diff = "none: both kinds present" if both else "periodic or chaotic windows missing"
    reading = (f"lambda1 from {lam_ok.min():+.3f} to {lam_ok.max():+.3f} 1/s; periodic windows at "
               f"{format_bands(periodic_bands)} deg") if lam_ok.size else "no finite lambda1"
    return Claim("Fig. 5", "34-136 deg: periodic and chaotic motions alternate (lambda1 < 0 and > 0)",
                 "both observed", ours, diff, reading, "agrees" if both else "differs")


def lyapunov_claims(folder: Path) -> list[Claim]:
    """Section 4: the motion at alpha = 58 deg is chaotic (the system's lambda1 > 0). The seven Wolf
    values per coordinate are the wolf stage's (wolf_claims)."""
    res = json.loads((folder / "lyapunov.json").read_text())
    lam, err = res["lambda1_bits"], res["lambda1_err_bits"]
    window = f"t = {res['transient_s']:g}-{res['transient_s'] + res['duration_s']:g} s"
    nsig = lam / err if err > 0 else float("inf")
    return [Claim("Sec. 4", "the motion at alpha = 58 deg is chaotic (dominant exponent > 0)",
                  f"> 0 ({min(paper.WOLF_BITS.values()):g}-{max(paper.WOLF_BITS.values()):g} "
                  "bits/s by signal)", f"lambda1 = {lam:.4f} ± {err:.4f} bits/s (Benettin, {window})",
                  f"{nsig:+.1f} standard errors from 0",
                  "the system's exponent: positive, so chaotic" if nsig > 3 else
                  "not positive beyond 3 standard errors", "agrees" if nsig > 3 else "differs")]


def wolf_claims(folder: Path) -> list[Claim]:
    """Section 4: the seven Wolf exponents (bits/s) against the study over Wolf's settings
    (fullcar_mj.wolfstudy; reproduction.wolf_claims.wolf_rows gives each row and its status)."""
    summary = json.loads((folder / "wolfstudy.json").read_text())
    return [Claim("Sec. 4", *row) for row in summary["rows"]]


def claims_for(stage: str, folder: Path, others: dict | None = None) -> list[Claim]:
    """The claims of one stage from its folder; others: the folders of the other stages in this
    report (the orbits_f rows name our sweep's nearest jump when fig3 is there)."""
    others = others or {}
    if stage == "orbits_f":
        return jump_claims(folder, others.get("fig3"))
    if stage == "orbits_alpha":
        return band_edge_claims(folder)
    if stage == "fig3":
        return sweep_claims(folder)
    if stage == "fig4":
        return alpha_claims(folder)
    if stage == "fig5":
        return [fig5_claim(folder)]
    if stage == "lyapunov":
        return lyapunov_claims(folder)
    if stage == "wolf":
        return wolf_claims(folder)
    return []


#: a jump of Fig. 3 (Hz) or an edge of a Fig. 4 band (deg) counts as explained by a bifurcation of
#: the continued orbits within the margins the brute-force claims use
ORBIT_MATCH_HZ, ORBIT_MATCH_DEG = MATCH_TOL, 2 * BAND_GAP_DEG


def bifurcation_rows(folder: Path) -> list[dict]:
    """The located bifurcations of a continuation stage (bifurcations.csv), values as floats."""
    rows = read_csv(folder / "bifurcations.csv")
    for r in rows:
        r["value"] = float(r["value"])
    return rows


def describe_bifurcation(r: dict, unit: str) -> str:
    torus = f", torus {float(r['torus_freq_hz']):.3g} Hz" if r["torus_freq_hz"] else ""
    mu = complex(float(r["mu_re"]), float(r["mu_im"]))
    return (f"{KINDS[r['kind']][1] if r['kind'] in KINDS else r['kind']} of the period-{r['branch_period']} orbit at {r['value']:.4f} "
            f"{unit} (mu = {mu.real:.3f}{mu.imag:+.3f}i{torus})")


def _stability_beside(folder: Path, value: float, width: float) -> str:
    """Whether the period-1 orbit is stable just below and just above value (branch.npz)."""
    with np.load(folder / "branch.npz") as z:
        v, st, per = z["values"], z["stable"], z["period"]
    words = []
    for side, sel in (("below", (v < value) & (v > value - width)), ("above", (v > value) & (v < value + width))):
        sel &= per == 1
        if sel.any():
            frac = st[sel].mean()
            words.append(f"{'stable' if frac == 1 else 'unstable' if frac == 0 else 'partly stable'} {side}")
    return " and ".join(words) if words else "no period-1 points beside it"


def jump_claims(folder: Path, sweep_folder: Path | None = None) -> list[Claim]:
    """Issue 11: each jump of Fig. 3 (paper.FEATURES) against the nearest fold of the orbits
    continued in f (stage orbits_f), and the nearest bifurcation of any kind when that is closer."""
    rows = bifurcation_rows(folder)
    meta = npz_meta(folder / "branch.npz")
    lo, hi = sorted((meta["start"], *meta["stops"]))[::len(meta["stops"])]
    ours_jumps = read_csv(sweep_folder / "jumps.csv") if sweep_folder is not None else []
    jumps: dict = {}
    for d, c, kind, f_lo, _, _ in paper.FEATURES:
        if kind == "jump":
            jumps.setdefault((d, f_lo), []).append(c)
    out = []
    for (d, f), coords in sorted(jumps.items(), key=lambda x: x[0][1]):
        claim = f"{_direction(d)}: the jump at {f:g} Hz ({', '.join(coords)}) is a fold of the periodic orbit"
        if not lo <= f <= hi:
            out.append(Claim("Fig. 3 / orbits", claim, f"{f:g} Hz", f"not continued ({lo:g}-{hi:g} Hz)",
                             "not computed", "outside the continued range", "outside"))
            continue
        folds = [r for r in rows if r["kind"] == "fold"]
        near_fold = min(folds, key=lambda r: abs(r["value"] - f)) if folds else None
        near_any = min(rows, key=lambda r: abs(r["value"] - f)) if rows else None
        if near_fold is not None and abs(near_fold["value"] - f) <= ORBIT_MATCH_HZ:
            ours, diff = describe_bifurcation(near_fold, "Hz"), f"{near_fold['value'] - f:+.3f} Hz"
            reading = "a stable orbit ends at a fold (mu = +1): the sweep must jump to another attractor"
            if near_any is not near_fold and abs(near_any["value"] - f) < abs(near_fold["value"] - f):
                reading += (f"; nearer still: {describe_bifurcation(near_any, 'Hz')}, "
                            f"{near_any['value'] - f:+.3f} Hz")
            status = "agrees"
        elif near_any is not None and abs(near_any["value"] - f) <= ORBIT_MATCH_HZ:
            ours, diff = describe_bifurcation(near_any, "Hz"), f"{near_any['value'] - f:+.3f} Hz"
            reading = (f"no fold within {ORBIT_MATCH_HZ:g} Hz"
                       + (f" (nearest at {near_fold['value']:.4f} Hz)" if near_fold else "")
                       + f": the jump sits at a {KINDS[near_any['kind']][1]} instead, where the orbit loses "
                         "stability to a " + ("period-2 orbit" if near_any["kind"] == "period-doubling" else
                                              "torus (beating)" if near_any["kind"] == "neimark-sacker" else
                                              "nearby orbit"))
            status = "close"
        else:
            ours = ("no bifurcation within " f"{ORBIT_MATCH_HZ:g} Hz" + (f"; nearest: {describe_bifurcation(near_any, 'Hz')}"
                                                                         if near_any else ""))
            diff = f"{near_any['value'] - f:+.3f} Hz" if near_any else "no bifurcation found"
            reading = ("the continued orbits do not explain this jump: the sweep leaves a branch that was not "
                       "continued (another period-1 branch, or a period-k orbit) or the paper's jump is elsewhere")
            status = "differs"
        if ours_jumps:
            mids = [0.5 * (float(j["f_before"]) + float(j["f_after"])) for j in ours_jumps if j["direction"] == d]
            if mids:
                m = min(mids, key=lambda x: abs(x - f))
                reading += f"; our sweep's nearest {d} jump: {m:.4g} Hz"
        out.append(Claim("Fig. 3 / orbits", claim, f"{f:g} Hz", ours, diff, reading, status))
    return out


def band_edge_claims(folder: Path) -> list[Claim]:
    """Issue 11: each edge of a chaotic alpha band of Fig. 4 (paper.ALPHA_BANDS; 0 and 360 deg are
    the same phase, not edges) against the nearest bifurcation of the orbits continued in alpha
    (stage orbits_alpha), with the period-1 orbit's stability on either side."""
    rows = bifurcation_rows(folder)
    out = []
    for lo, hi in paper.ALPHA_BANDS:
        for e, side in ((lo, "start"), (hi, "end")):
            if e in (0.0, 360.0):
                continue
            claim = f"the chaotic band {lo:g}-{hi:g} deg {side}s at {e:g} deg: a bifurcation of the periodic orbit"
            if not rows:
                out.append(Claim("Fig. 4 / orbits", claim, f"{e:g} deg", "no bifurcation found", "none",
                                 "the continued branch has no located bifurcation", "differs"))
                continue
            r = min(rows, key=lambda r: abs(math.remainder(r["value"] - e, 360.0)))
            delta = math.remainder(r["value"] - e, 360.0)
            beside = _stability_beside(folder, r["value"], 3.0)
            ok = abs(delta) <= ORBIT_MATCH_DEG
            reading = (f"the period-1 orbit is {beside}"
                       + ("" if ok else f"; no bifurcation within {ORBIT_MATCH_DEG:g} deg of the paper's edge"))
            if ok and r["kind"] == "neimark-sacker":
                reading += ": it loses stability to a torus (quasi-periodic motion) that breaks up into the chaos"
            out.append(Claim("Fig. 4 / orbits", claim, f"{e:g} deg", describe_bifurcation(r, "deg"),
                             f"{delta:+.2f} deg", reading, "agrees" if ok else "differs"))
    return out
