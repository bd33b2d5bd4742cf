"""Reproduce the paper: every figure, the Lyapunov values, and a report that compares claim by claim.

    python -m fullcar_mj.reproduce                       # --fidelity quick: coarser grids, minutes
    python -m fullcar_mj.reproduce --fidelity paper      # the paper's protocol (about 1.5 h on 2 cores)
    python -m fullcar_mj.reproduce --only fig4,fig6      # a subset; the report uses every cached stage

Stages: fig3 (frequency-response sweeps up and down), fig4 (bifurcation in alpha, all 7
coordinates, with lambda1 and a label per value), fig5 (lambda1 against alpha on 34..136 deg, from
rest with the paper's 200 s transient), fig6 (Poincare maps at alpha = 58 deg), fig7 (time
response z_s(t)), lyapunov (lambda1, Wolf per coordinate as the paper, QR spectrum at 58 deg).
Each stage runs the project's own job (fullcar_mj.sweep, bifurcate, lyapunov, poincare,
timeresponse) into OUT/cache/<stage>/ and is skipped when its inputs have not changed: its
arguments, the model file, the source files that compute its numbers and the library versions
(stage.json holds their fingerprint). Then OUT/REPORT.md is written with the figures (OUT/fig*.png)
and the claim table (also OUT/claims.json, with the metadata), every "ours" value read from the
stage outputs. An interrupted run keeps the finished stages; an interrupted fig3 sweep resumes.
--fidelity smoke is a pipeline check in under a minute whose numbers mean nothing.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import hashlib
import json
import os
import shutil
import time
from pathlib import Path

import mujoco
import numpy as np
import scipy

from analysis.response import strobe_period

from . import bifurcate, cli, io, lyapunov, poincare, sweep, timeresponse
from .errors import ParameterError
from .params import COORDINATES, MODEL_PATH

DEFAULT_OUT = Path("report")
ROOT = Path(__file__).resolve().parent.parent


@dataclasses.dataclass(frozen=True)
class Stage:
    name: str
    title: str
    main: object  #: the job's main(argv)
    sources: tuple[str, ...]  #: files (relative to the repository) whose code computes its numbers
    outputs: tuple[str, ...]  #: files the report reads; the first PNG is the figure
    paper_figure: str  #: what the paper's figure shows (its caption and text, section 3-4)


#: every stage depends on the model and simulation core
_CORE = ("fullcar_mj/params.py", "fullcar_mj/model.py", "fullcar_mj/callback.py", "fullcar_mj/simulation.py",
         "fullcar_mj/csrc/passive.c", "fullcar_mj/cli.py", "fullcar_mj/errors.py")
_LYAP = ("fullcar_mj/lyap.py", "analysis/lyapunov.py", "analysis/classify.py")

STAGES = {
    "fig3": Stage("fig3", "Fig. 3: frequency response, f increasing and decreasing", sweep.main,
                  ("fullcar_mj/sweep.py", "analysis/response.py"),
                  ("sweep.png", "sweep.npz", "comparison.csv", "jumps.csv", "regions.csv"),
                  "max|x(t)| of z_s, phi, theta and z_fl against the forcing frequency, swept slowly up "
                  "(a, c, e, g) and down (b, d, f, h) over 0.01-10 Hz in steps of 0.001 Hz, 50 s each, at "
                  "alpha = 58 deg: jumps near 3.5, 3.9 and 4.8 Hz, beats between about 5.07 and 5.40 Hz in "
                  "both directions, and in the down sweep only an unstable region near 2.9-3.3 Hz."),
    "fig4": Stage("fig4", "Fig. 4: bifurcation diagram in alpha, all seven coordinates", bifurcate.main,
                  ("fullcar_mj/bifurcate.py",) + _LYAP, ("bifurcation.png", "bifurcation.npz"),
                  "the last 100 of 300 stroboscopic points from rest, for each of the seven coordinates, "
                  "against the front-rear phase alpha in [0, 360) deg (f = 3.2 Hz): scattered points, read "
                  "as chaos, for 0-20, 38-136 and 290-360 deg, a few points (periodic motion) elsewhere, "
                  "with body and wheels turning irregular together."),
    "fig5": Stage("fig5", "Fig. 5: enlargement 34-136 deg and lambda1 against alpha", lyapunov.main,
                  ("fullcar_mj/lyapunov.py", "fullcar_mj/bifurcate.py") + _LYAP,
                  ("lyapunov_alpha.png", "lyapunov_alpha.npz"),
                  "Fig. 4(a) (z_s) enlarged to 34 <= alpha <= 136 deg, with the largest Lyapunov exponent "
                  "at each alpha below it: periodic windows (lambda1 < 0) between chaotic ones (lambda1 > 0)."),
    "fig6": Stage("fig6", "Fig. 6: Poincare maps at alpha = 58 deg", poincare.main,
                  ("fullcar_mj/poincare.py", "analysis/poincare.py"), ("poincare.png", "poincare.npz"),
                  "10 000 stroboscopic points (x, dx/dt) of the seven coordinates at alpha = 58 deg, "
                  "f = 3.2 Hz: strange attractors (folded, layered point clouds)."),
    "fig7": Stage("fig7", "Fig. 7: time response z_s(t) at alpha = 58 deg", timeresponse.main,
                  ("fullcar_mj/timeresponse.py",), ("timeresponse.png", "timeresponse.npz"),
                  "z_s(t) of the chaotic motion at alpha = 58 deg: beat-like bursts that come at random."),
    "lyapunov": Stage("lyapunov", "Lyapunov exponents at alpha = 58 deg", lyapunov.main,
                      ("fullcar_mj/lyapunov.py",) + _LYAP, ("lyapunov.png", "lyapunov.json"),
                      "no figure: section 4 gives Wolf's dominant exponent of each coordinate's time series, "
                      "t = 200-1700 s, in bits/s."),
}
#: cheap stages first, so that an interrupted long run has the most figures
RUN_ORDER = ("fig7", "fig6", "lyapunov", "fig4", "fig5", "fig3")
REPORT_ORDER = ("fig3", "fig4", "fig5", "fig6", "fig7", "lyapunov")

#: the arguments of each stage's job, per fidelity (road and vehicle: the jobs' defaults, the paper's)
FIDELITIES = {
    "quick": {
        "fig3": ["--preset", "default"],  # 2.5-6 Hz, df 0.01 Hz, 20 s per step: every feature of section 3
        "fig4": ["--start", "0", "--stop", "358", "--num", "180", "--lyapunov"],  # 2 deg steps
        "fig5": ["--param", "alpha", "--start", "34", "--stop", "136", "--num", "52", "--duration", "125"],
        "fig6": ["--points", "10000"],
        "fig7": [],
        "lyapunov": ["--duration", "300", "--wolf", "--spectrum"],
    },
    "paper": {
        "fig3": ["--preset", "paper"],  # 0.01-10 Hz, df 0.001 Hz, 50 s per step
        "fig4": ["--lyapunov"],  # 0..359 deg in 1 deg steps
        "fig5": ["--param", "alpha", "--start", "34", "--stop", "136", "--num", "103"],  # 200 + 1500 s
        "fig6": ["--points", "10000"],
        "fig7": [],
        "lyapunov": ["--wolf", "--spectrum"],  # t = 200..1700 s
    },
    "smoke": {
        "fig3": ["--fmin", "2.8", "--fmax", "5.5", "--df", "0.05", "--dwell", "4", "--dt", "2e-3"],
        "fig4": ["--start", "0", "--stop", "350", "--num", "36", "--periods", "40", "--keep", "16",
                 "--lyapunov", "--lyapunov-periods", "30"],
        "fig5": ["--param", "alpha", "--start", "34", "--stop", "136", "--num", "7", "--transient", "5",
                 "--duration", "10", "--segments", "2"],
        "fig6": ["--points", "200", "--transient", "32"],
        "fig7": ["--start", "10", "--stop", "15"],
        "lyapunov": ["--transient", "5", "--duration", "40", "--segments", "4", "--wolf", "--spectrum"],
    },
}
FIDELITY_NOTES = {
    "quick": "coarser grids: the default sweep (2.5-6 Hz, df = 0.01 Hz, 20 s per step), alpha in 2 deg "
             "steps, lambda1 over 125 s (Fig. 5) and 300 s (alpha = 58 deg)",
    "paper": "the paper's protocol: sweeps over 0.01-10 Hz in 0.001 Hz steps of 50 s, alpha in 1 deg steps, "
             "Lyapunov exponents over t = 200-1700 s",
    "smoke": "a pipeline check: tiny grids and short runs, the numbers mean nothing",
}

# The paper's section 4 (not ours): alpha ranges read as chaotic in Fig. 4 [deg], inclusive
PAPER_ALPHA_BANDS = ((0.0, 20.0), (38.0, 136.0), (290.0, 360.0))
#: non-periodic alpha values at most this far apart are one band [deg] (short periodic windows
#: inside a chaotic band, which Fig. 5 shows, do not split it)
BAND_GAP_DEG = 5.0
#: the paper's band and ours are compared when they overlap within this margin [deg]
BAND_MARGIN_DEG = 10.0
NONPERIODIC = ("chaotic", "quasi-periodic")
#: recurrence test of each coordinate for the simultaneity claim: analysis.classify's defaults (a
#: looser 1e-2 takes thin tori near a 1:15 resonance for period 15 in some coordinates only)
SIMULTANEITY_RTOL, SIMULTANEITY_MAX_PERIOD = 1e-3, 16
#: the claim holds when this share of the alpha values has all coordinates periodic or none
SIMULTANEITY_SHARE = 0.95


# ------------------------------------------------------------------------------------------------
# stages: fingerprint, cache, run


def _sha(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def fingerprint(stage: Stage, argv: list[str], model: str) -> dict:
    """What determines the stage's numbers. --threads is left out: batches are bit-identical across
    thread counts (tests/test_simulation.py)."""
    return {
        "stage": stage.name, "argv": argv, "model_sha256": _sha(model),
        "sources": {s: _sha(ROOT / s) for s in _CORE + stage.sources},
        "versions": {"mujoco": mujoco.__version__, "numpy": np.__version__, "scipy": scipy.__version__},
    }


def _read_json(path: Path) -> dict | None:
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


def stage_argv(stage: str, fidelity: str, common: list[str]) -> list[str]:
    return list(FIDELITIES[fidelity][stage]) + common


def cached(stage: Stage, fp: dict, folder: Path) -> dict | None:
    """The stage's stage.json record if it finished with inputs fp and its outputs are there."""
    old = _read_json(folder / "stage.json")
    if old and old.get("status") == "done" and old.get("fingerprint") == fp and \
            all((folder / o).is_file() for o in stage.outputs):
        return {**old, "cached": True}
    return None


def run_stage(stage: Stage, argv: list[str], threads: list[str], fp: dict, folder: Path) -> dict:
    """Run one stage unless its cache (fingerprint fp) is valid; returns its stage.json record."""
    record_path = folder / "stage.json"
    hit = cached(stage, fp, folder)
    if hit is not None:
        print(f"[{stage.name}] inputs unchanged: cached ({hit['wall_s']:.1f} s when it ran)", flush=True)
        return hit
    old = _read_json(record_path)
    extra = []
    if stage.name == "fig3" and old and old.get("status") == "started" and old.get("fingerprint") == fp \
            and (folder / sweep.CHECKPOINT).is_file():
        extra = ["--resume"]  # continue the interrupted sweep bit for bit
    elif folder.exists():
        shutil.rmtree(folder)  # stale outputs of other inputs must not be mistaken for this run's
    job_argv = argv + threads + ["--out", str(folder)] + extra
    command = io.command_line(stage.main.__module__, job_argv)
    print(f"[{stage.name}] {stage.title}: {command}", flush=True)
    io.save_json(record_path, dict(status="started", fingerprint=fp, command=command))
    t0 = time.perf_counter()
    rc = stage.main(job_argv)
    wall = time.perf_counter() - t0
    if rc != 0:
        raise RuntimeError(f"stage {stage.name} failed (exit {rc}): {command}")
    missing = [o for o in stage.outputs if not (folder / o).is_file()]
    if missing:
        raise RuntimeError(f"stage {stage.name} did not write {', '.join(missing)}")
    if extra:  # a resumed sweep: its own wall time adds up the interrupted parts
        wall = float(_npz_meta(folder / "sweep.npz").get("wall_s", wall))
    record = dict(status="done", fingerprint=fp, command=command, wall_s=round(wall, 3),
                  finished=io.timestamp())
    io.save_json(record_path, record)
    print(f"[{stage.name}] done in {wall:.1f} s", flush=True)
    return {**record, "cached": False}


def _npz_meta(path: Path) -> dict:
    with np.load(path) as z:
        return io.load_meta(z)


# ------------------------------------------------------------------------------------------------
# claims: the paper's quantitative statements against the stage outputs


@dataclasses.dataclass
class Claim:
    figure: str
    claim: str
    paper: str
    ours: str
    difference: str
    reading: str
    status: str  #: agrees, close, differs, missing (a paper feature not found), outside (not computed)

    def row(self) -> list[str]:
        return list(dataclasses.astuple(self))


CLAIM_HEADER = [f.name for f in dataclasses.fields(Claim)]


def _read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _direction(d: str) -> str:
    return "f increasing" if d == "up" else "f decreasing"


def sweep_claims(folder: Path) -> list[Claim]:
    """Section 3: every jump and region of PAPER_FEATURES, from the sweep's comparison.csv (found by
    fullcar_mj.sweep.comparison_rows on the computed response), with the nearest found feature for
    the ones not found."""
    meta = _npz_meta(folder / "sweep.npz")
    s = meta["settings"]
    jumps, regions = _read_csv(folder / "jumps.csv"), _read_csv(folder / "regions.csv")
    out = []
    for r in _read_csv(folder / "comparison.csv"):
        if not r["paper_hz"]:
            continue  # a feature the paper does not report (listed in the figure's section)
        d, c, kind, st = r["direction"], r["coordinate"], r["feature"], r["status"]
        note = r["paper_note"]
        claim = f"{c}, {_direction(d)}: {kind}" + ("" if note == kind else f" ({note})")
        paper = f"{r['paper_hz']} Hz"
        if st in ("match", "weak"):
            ours, diff = f"{r['found_hz']} Hz", f"{float(r['delta_hz']):+.3f} Hz"
            reading = (f"jump {r['found_detail']}" if st == "match" else
                       f"a smaller step, {r['found_detail']}, below the 20 % jump threshold (found at 5 %)")
            status = "agrees" if st == "match" else "close"
        elif st == "overlap":
            lo, hi = (float(x) for x in r["delta_hz"].split("/"))
            ours, diff = f"{r['found_hz']} Hz", f"{lo:+.3f} / {hi:+.3f} Hz (start / end)"
            reading = f"found {r['found_detail']}"
            status = "agrees" if max(abs(lo), abs(hi)) <= sweep.MATCH_TOL else "close"
        elif st == "outside":
            ours = f"not swept (grid {s['fmin']:g}-{s['fmax']:g} Hz)"
            diff, reading, status = "not computed", "outside this fidelity's frequency grid", "outside"
        else:  # missing: the nearest feature of the same kind, direction and coordinate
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
                ours = f"none within {sweep.MATCH_TOL:g} Hz; nearest {kind} {near if isinstance(near, str) else f'{near:.4g}'} Hz"
                diff = f"{dist:.3f} Hz to the nearest"
            else:
                ours, diff = f"no {kind} of {c} in this direction", f"{len(jumps) + len(regions)} features elsewhere"
            reading, status = f"not found (grid df = {s['df']:g} Hz, {s['dwell']:g} s per step)", "missing"
        out.append(Claim("Fig. 3", claim, paper, ours, diff, reading, status))
    return out


def _bands(values: np.ndarray, flag: np.ndarray, gap: float = BAND_GAP_DEG) -> list[tuple[float, float, int]]:
    """Maximal runs of flagged values, consecutive ones at most `gap` apart: (lo, hi, count)."""
    v = np.sort(values[flag])
    bands = []
    for x in v:
        if bands and x - bands[-1][1] <= gap + 1e-9:
            bands[-1] = (bands[-1][0], x, bands[-1][2] + 1)
        else:
            bands.append((x, x, 1))
    return bands


def _fmt_bands(bands) -> str:
    return ", ".join(f"{lo:g}-{hi:g}" for lo, hi, _ in bands) if bands else "none"


def alpha_claims(folder: Path) -> list[Claim]:
    """Section 4: the chaotic alpha ranges of Fig. 4, from the labels bifurcate --lyapunov computed
    (analysis.classify on the strobe points with lambda1)."""
    with np.load(folder / "bifurcation.npz") as z:
        values, labels, q = z["values"], z["label"].astype(str), z["q"]
    nonper = np.isin(labels, NONPERIODIC)
    ours_np, ours_ch = _bands(values, nonper), _bands(values, labels == "chaotic")
    vmin, vmax = float(values.min()), float(values.max())
    out = []
    for lo, hi in PAPER_ALPHA_BANDS:
        lo_eff, hi_eff = max(lo, vmin), min(hi, vmax)  # "290 <= alpha < 360": to the grid's end
        over = [b for b in ours_np if b[0] <= hi + BAND_MARGIN_DEG and b[1] >= lo - BAND_MARGIN_DEG]
        inside = (values >= lo) & (values <= hi)
        frac = float(nonper[inside].mean()) if inside.any() else float("nan")
        chaotic_in = [b for b in ours_ch if b[0] <= hi and b[1] >= lo]
        n_ch = int((labels[inside] == "chaotic").sum())
        claim = f"chaotic responses possible for {lo:g} <= alpha <= {hi:g} deg"
        if over:
            flo, fhi = min(b[0] for b in over), max(b[1] for b in over)
            ours = f"non-periodic {flo:g}-{fhi:g} deg"
            diff = f"{flo - lo_eff:+g} / {fhi - hi_eff:+g} deg (start / end)"
            status = "agrees" if max(abs(flo - lo_eff), abs(fhi - hi_eff)) <= 2 * BAND_GAP_DEG else "close"
        else:
            ours, diff, status = "periodic throughout", f"{frac:.0%} of the values non-periodic", "differs"
        reading = (f"{frac:.0%} of the {int(inside.sum())} values in the paper's range are non-periodic; "
                   f"chaotic (lambda1 > 0) at {n_ch}" + (f", in {_fmt_bands(chaotic_in)} deg" if n_ch else ""))
        out.append(Claim("Fig. 4", claim, f"{lo:g}-{hi:g} deg", ours, diff, reading, status))
    out.append(_simultaneity_claim(values, q))
    return out


def _simultaneity_claim(values: np.ndarray, q: np.ndarray) -> Claim:
    """Section 4: "the responses of sprung mass and unsprung masses become chaotic simultaneously":
    per alpha, is each coordinate's strobe sequence periodic (period <= 16, to 0.1 % of its own
    amplitude), and do all seven agree?"""
    ok = np.all(np.isfinite(q), axis=(1, 2))
    periodic = np.array([[strobe_period(q[i, :, j], rtol=SIMULTANEITY_RTOL, max_period=SIMULTANEITY_MAX_PERIOD) > 0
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
    periodic_bands = _bands(values, labels == "periodic", gap=float(np.min(np.diff(values))) if n > 1 else 1.0)
    ours = (f"chaotic {counts['chaotic']}, periodic {counts['periodic']}, quasi-periodic "
            f"{counts['quasi-periodic']} of {n} values")
    lam_ok = lam[np.isfinite(lam)]
    diff = "none: both kinds present" if both else "periodic or chaotic windows missing"
    reading = (f"lambda1 from {lam_ok.min():+.3f} to {lam_ok.max():+.3f} 1/s; periodic windows at "
               f"{_fmt_bands(periodic_bands)} deg") if lam_ok.size else "no finite lambda1"
    return Claim("Fig. 5", "34-136 deg: periodic and chaotic motions alternate (lambda1 < 0 and > 0)",
                 "both observed", ours, diff, reading, "agrees" if both else "differs")


def lyapunov_claims(folder: Path) -> list[Claim]:
    """Section 4: the seven Wolf exponents (bits/s) and the chaos at alpha = 58 deg they support."""
    res = json.loads((folder / "lyapunov.json").read_text())
    lam, err = res["lambda1_bits"], res["lambda1_err_bits"]
    window = f"t = {res['transient_s']:g}-{res['transient_s'] + res['duration_s']:g} s"
    nsig = lam / err if err > 0 else float("inf")
    out = [Claim("Sec. 4", "the motion at alpha = 58 deg is chaotic (dominant exponent > 0)",
                 f"> 0 ({min(lyapunov.PAPER_WOLF_BITS.values()):g}-{max(lyapunov.PAPER_WOLF_BITS.values()):g} "
                 "bits/s by signal)", f"lambda1 = {lam:.4f} +- {err:.4f} bits/s (Benettin, {window})",
                 f"{nsig:+.1f} standard errors from 0",
                 "the system's exponent: positive, so chaotic" if nsig > 3 else
                 "not positive beyond 3 standard errors", "agrees" if nsig > 3 else "differs")]
    for name in COORDINATES:
        w = res["wolf"][name]
        paper = w["paper_bits"]
        if w["lambda1_bits"] is None:
            out.append(Claim("Sec. 4", f"Wolf exponent of {name}", f"{paper:g} bits/s",
                             "no estimate", "not computed", f"Wolf's method failed: {w['reason']}", "missing"))
            continue
        x, e = w["lambda1_bits"], w["stderr_bits"]
        ratio = x / paper if paper else float("inf")
        same_sign = (x > 0) == (paper > 0)
        out.append(Claim("Sec. 4", f"Wolf exponent of {name} ({window})", f"{paper:g} bits/s",
                         f"{x:.3f} +- {e:.3f} bits/s", f"{x - paper:+.3f} bits/s ({ratio:.3g} x the paper's)",
                         f"{'positive' if x > 0 else 'not positive'}, {'as' if same_sign else 'unlike'} the "
                         f"paper's; the system's lambda1 is {lam:.3f} bits/s, which every signal should give",
                         "agrees" if abs(x - paper) <= max(3 * e, 0.05) else "differs"))
    return out


# ------------------------------------------------------------------------------------------------
# the report


def _md_cell(x) -> str:
    return str(x).replace("|", "\\|").replace("\n", " ")


def _md_table(header, rows) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_md_cell(x) for x in r) + " |" for r in rows]
    return "\n".join(lines)


def _our_figure_note(name: str, folder: Path) -> str:
    """One line of what our run did, from the stage's own metadata."""
    if name == "fig3":
        m = _npz_meta(folder / "sweep.npz")
        s = m["settings"]
        rows = [r for r in _read_csv(folder / "comparison.csv") if r["status"] == "extra"]
        extra = "; ".join(f"{r['direction']} {r['coordinate']} {r['feature']} {r['found_hz']} Hz ({r['found_detail']})"
                          for r in rows[:8])
        return (f"{s['fmin']:g}-{s['fmax']:g} Hz, df = {s['df']:g} Hz, {s['dwell']:g} s per step, dt ~ {s['dt']:g} s, "
                f"alpha = {s['road']['alpha']:g} deg. Features found that the paper does not report ({len(rows)}): "
                + (extra + ("; ..." if len(rows) > 8 else "") if rows else "none") + " (all in comparison.csv).")
    if name == "fig4":
        with np.load(folder / "bifurcation.npz") as z:
            m, labels, values = io.load_meta(z), z["label"].astype(str), z["values"]
        c = {k: int((labels == k).sum()) for k in ("periodic", "quasi-periodic", "chaotic", "divergent")}
        return (f"{len(values)} values {values.min():g}-{values.max():g} deg, {m['periods']} cycles from rest, last "
                f"{m['keep']} strobe points; label per value from lambda1 ({m['lyapunov']['periods']} periods) and "
                f"the strobe points: {c['chaotic']} chaotic, {c['quasi-periodic']} quasi-periodic, {c['periodic']} "
                f"periodic, {c['divergent']} divergent. Non-periodic bands: "
                f"{_fmt_bands(_bands(values, np.isin(labels, NONPERIODIC)))} deg; chaotic: "
                f"{_fmt_bands(_bands(values, labels == 'chaotic'))} deg.")
    if name == "fig5":
        with np.load(folder / "lyapunov_alpha.npz") as z:
            m = io.load_meta(z)
        return (f"{len(m['values'])} values of alpha, each from rest: {m['transient_s']:g} s transient, lambda1 "
                f"accumulated over {m['duration_s']:g} s (Benettin two-trajectory); colour = label.")
    if name == "fig6":
        m = _npz_meta(folder / "poincare.npz")
        return (f"{m['n_points']} stroboscopic points after {m['transient_periods']} forcing periods from rest, "
                f"{m['steps_per_period']} RK4 steps per period.")
    if name == "fig7":
        with np.load(folder / "timeresponse.npz") as z:
            t = z["t"]
        return f"t = {t[0]:g}-{t[-1]:g} s of the run from rest (the paper's window is not stated)."
    res = json.loads((folder / "lyapunov.json").read_text())
    sp = res.get("spectrum")
    line = (f"lambda1 = {res['lambda1']:.4f} +- {res['lambda1_err']:.4f} 1/s over {res['duration_s']:g} s after "
            f"{res['transient_s']:g} s (running estimate in the figure).")
    if sp:
        line += (" QR spectrum [1/s]: " + ", ".join(f"{x:.3f}" for x in sp["exponents"][:4]) + ", ..., "
                 f"sum {sp['sum']:.2f} (a dissipative system: the sum is negative; not in the paper).")
    return line


def _copy(src: Path, dst: Path) -> Path:
    return io.save_bytes(dst, Path(src).read_bytes())


def claims_for(stage: str, folder: Path) -> list[Claim]:
    if stage == "fig3":
        return sweep_claims(folder)
    if stage == "fig4":
        return alpha_claims(folder)
    if stage == "fig5":
        return [fig5_claim(folder)]
    if stage == "lyapunov":
        return lyapunov_claims(folder)
    return []


def write_report(out: Path, fidelity: str, records: dict, command: str, total_wall: float) -> dict:
    """REPORT.md, fig*.png and claims.json in out, from the stages cached there."""
    out = Path(out)
    docs = Path(os.path.relpath(ROOT / "docs", out.resolve())).as_posix()  # links work from out
    claims, sections, stage_rows, absent = [], [], [], []
    for name in REPORT_ORDER:
        st, folder = STAGES[name], out / "cache" / name
        rec = records.get(name)
        if rec is None:
            absent.append(name)
            sections.append(f"### {st.title}\n\nNot run: `python -m fullcar_mj.reproduce --fidelity {fidelity} "
                            f"--only {name}` makes it.\n")
            continue
        png = _copy(folder / st.outputs[0], out / f"{name}.png")
        claims += claims_for(name, folder)
        sections.append(f"### {st.title}\n\n![{name}]({png.name})\n\n*The paper:* {st.paper_figure}\n\n"
                        f"*Here:* {_our_figure_note(name, folder)}\n")
        stage_rows.append([name, f"`{rec['command']}`", f"{rec['wall_s']:.1f}", "cached" if rec["cached"] else "ran"])
    counts = {k: sum(c.status == k for c in claims) for k in ("agrees", "close", "differs", "missing", "outside")}
    verbs = {"agrees": "agree", "close": "close", "differs": "differ", "missing": "missing",
             "outside": "not computed"}
    summary = ", ".join(f"{v} {verbs[k]}" for k, v in counts.items() if v)
    meta = io.metadata(command=command, job="reproduce", fidelity=fidelity, fidelity_note=FIDELITY_NOTES[fidelity],
                       stages={k: dict(command=v["command"], wall_s=v["wall_s"], cached=v["cached"],
                                       fingerprint=v["fingerprint"]) for k, v in records.items()},
                       total_wall_s=round(total_wall, 3), counts=counts, absent=absent)
    io.save_json(out / "claims.json", dict(meta=meta, header=CLAIM_HEADER, rows=[c.row() for c in claims]))
    stage_wall = sum(r["wall_s"] for r in records.values())
    v = meta["versions"]
    text = "\n".join([
        f"# Reproduction of Zhu & Ishitobi (2006) in MuJoCo: fidelity `{fidelity}`",
        "",
        f"Written by `{command}` on {meta['created']} (git {v['git_commit']}, mujoco {v['mujoco']}, numpy "
        f"{v['numpy']}, scipy {v['scipy']}, Python {v['python']}). Fidelity `{fidelity}`: "
        f"{FIDELITY_NOTES[fidelity]}. The stages took {stage_wall:.0f} s ({stage_wall / 60:.1f} min) when they "
        f"ran; this command took {total_wall:.0f} s, as cached stages are not rerun. Every value in the claim table is read from "
        "the stage outputs in `cache/`; `claims.json` holds the table with all metadata, and every PNG carries "
        "its own in its Description chunk.",
        "",
        f"**Agreement:** {len(claims)} quantitative claims of the paper: {summary}."
        + (f" Stages not in this report: {', '.join(absent)}." if absent else ""),
        "",
        "Status: *agrees*: a jump within 0.15 Hz, a region whose ends are within 0.15 Hz, an alpha band whose "
        f"ends are within {2 * BAND_GAP_DEG:g} deg, a Wolf exponent within 3 standard errors or 0.05 bits/s; "
        "*close*: found, but weaker (a step between 5 % and 20 %) or farther; *differs*: a value outside "
        "those margins, or the opposite finding; *missing*: not found; *outside*: not computed at this "
        "fidelity.",
        "",
        "## Figures",
        "",
        *sections,
        "## Claims",
        "",
        _md_table(CLAIM_HEADER, [c.row() for c in claims]),
        "",
        "Section 3 (Fig. 3) rows come from `cache/fig3/comparison.csv` (fullcar_mj.sweep: jumps by "
        "analysis.response.find_jumps, regions by the period of the stroboscopic points); the alpha bands from "
        "the label of every alpha of Fig. 4 (analysis.classify with lambda1): non-periodic (chaotic or "
        f"quasi-periodic) values at most {BAND_GAP_DEG:g} deg apart form one band, as a short periodic window "
        "does not split the paper's bands (Fig. 5 shows such windows inside 38-136 deg).",
        "",
        "## Modelling and method decisions that could explain differences",
        "",
        "- The equations are SPEC's corrected ones: the printed paper has typos (signs, a missing factor) "
        f"resolved as in [docs/model.md]({docs}/model.md#typos-of-the-printed-paper-and-how-they-are-resolved); "
        "the paper's small-angle corner kinematics is used (`--kinematics rigid` shows what it changes: 3 % in "
        "roll at A = 6 cm).",
        "- Integrator: fixed-step RK4 with a whole number of steps per forcing period (128 by default, 1 ms "
        "in sweeps), against the paper's MATLAB Runge-Kutta with absolute tolerance 1e-6. Chaotic trajectories "
        "are not reproducible point by point between integrators: alpha bands, attractor shapes and exponents "
        f"are, single points of a chaotic run are not ([docs/model.md]({docs}/model.md#numerics)).",
        "- Jumps and regions of Fig. 3 are found by fixed rules (a step of 20 % of the amplitude and 5 times its "
        "neighbours; a region = at least two steps without period 1), where the paper reads its plot by eye; "
        f"the paper's Fig. 3 itself is not in the text we have ([docs/sweep.md]({docs}/sweep.md)).",
        "- Chaos in Fig. 4 is read from a label per alpha (lambda1 with its standard error and the "
        "strobe points' structure), where the paper reads the scatter; quasi-periodic (torus) motion also "
        f"scatters and counts as non-periodic here ([docs/lyapunov.md]({docs}/lyapunov.md)).",
        "- The paper's seven Wolf exponents range from 0.001 to 0.501 bits/s, although all signals of one "
        "attractor have the same largest exponent; ours come from Wolf's algorithm with our embedding "
        "(6 dimensions, delay T/4) and the system exponent from Benettin's method, which the Wolf values "
        f"should approach ([docs/lyapunov.md]({docs}/lyapunov.md)).",
        "",
        "## Stages",
        "",
        _md_table(["stage", "command", "wall [s]", "this run"], stage_rows),
        "",
    ])
    io.save_bytes(out / "REPORT.md", text.encode())
    return meta


# ------------------------------------------------------------------------------------------------
# command line


def build_parser() -> cli.ArgumentParser:
    p = cli.ArgumentParser(prog="python -m fullcar_mj.reproduce", description=__doc__.split("\n\n")[0])
    p.add_argument("--fidelity", default="quick", help="quick (minutes), paper (the paper's protocol, about "
                   "1.5 h on 2 cores) or smoke (a pipeline check, meaningless numbers); default quick")
    p.add_argument("--only", default=None, help="comma-separated stages to run: " + ",".join(REPORT_ORDER)
                   + " (the report includes every stage cached in --out)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="override a vehicle parameter in every stage (repeatable)")
    p.add_argument("--kinematics", default="paper", help="paper or rigid, for every stage (default paper)")
    p.add_argument("--model", default=str(MODEL_PATH), help="MJCF file (default models/fullcar.xml)")
    p.add_argument("--threads", default="0", help="threads for batches (0: all cores)")
    p.add_argument("--out", default=str(DEFAULT_OUT), help=f"report folder (default {DEFAULT_OUT}/)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.fidelity not in FIDELITIES:
        raise ParameterError("--fidelity", args.fidelity, "one of " + ", ".join(FIDELITIES))
    only = REPORT_ORDER if args.only is None else tuple(x.strip() for x in args.only.split(",") if x.strip())
    bad = [x for x in only if x not in STAGES]
    if bad or not only:
        raise ParameterError("--only", args.only, "a comma-separated list of " + ", ".join(REPORT_ORDER))
    cli.parse_int("--threads", args.threads, 0)
    # validate the model options once, here, with their own names (every stage would reject them later)
    cli.model_from_args(_model_namespace(args))
    common = [x for s in args.set for x in ("--set", s)]
    if args.kinematics != "paper":
        common += ["--kinematics", args.kinematics]
    if Path(args.model).resolve() != MODEL_PATH.resolve():
        common += ["--model", args.model]
    out = Path(args.out)
    command = io.command_line("fullcar_mj.reproduce", argv)
    t0 = time.perf_counter()
    # fingerprints of the code as it was imported: an edit during a long run cannot pass for its input
    argvs = {name: stage_argv(name, args.fidelity, common) for name in RUN_ORDER}
    fps = {name: fingerprint(STAGES[name], argvs[name], args.model) for name in RUN_ORDER}
    records = {}
    for name in RUN_ORDER:
        folder = out / "cache" / name
        if name in only:
            records[name] = run_stage(STAGES[name], argvs[name], ["--threads", args.threads], fps[name], folder)
        else:  # not asked for: in the report if its cache is valid for these inputs
            hit = cached(STAGES[name], fps[name], folder)
            if hit is not None:
                records[name] = hit
    meta = write_report(out, args.fidelity, records, command, time.perf_counter() - t0)
    print(f"wrote {out / 'REPORT.md'} ({meta['counts']}; {time.perf_counter() - t0:.1f} s)")
    return 0


def _model_namespace(args) -> argparse.Namespace:
    """The model options of args in the shape cli.model_from_args expects."""
    return argparse.Namespace(set=args.set, kinematics=args.kinematics, model=args.model,
                              A=None, f=None, alpha=None, beta=None)


if __name__ == "__main__":
    raise SystemExit(cli.run(main))
