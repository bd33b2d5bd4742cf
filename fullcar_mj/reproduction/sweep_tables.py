"""The sweep's tables: its jumps and regions, and their comparison with the paper's section 3.

Rows are plain lists (written by the sweep job as jumps.csv, regions.csv and comparison.csv, and
read by the reproduction's claims).
"""

from __future__ import annotations

from ..engine.stepped_sine import DIRECTIONS, SweepResult
from ..model import COORDINATES
from . import paper
from .statuses import AGREES, CLOSE, EXTRA, MISSING, OUTSIDE

#: a paper feature and a found one match when they are this close [Hz]
MATCH_TOL = 0.15
#: a paper jump that find_jumps' default (20 % of the amplitude) misses is looked for down to this
WEAK_REL_THRESHOLD = 0.05
JUMP_HEADER = ["direction", "coordinate", "f_before", "f_after", "amp_before", "amp_after"]
REGION_HEADER = ["direction", "coordinate", "f_lo", "f_hi", "kind"]


def jump_rows(res: SweepResult) -> list[list]:
    rows = []
    for d in DIRECTIONS:
        for c in COORDINATES:
            for jp in res.jumps(d, c):
                rows.append([d, c, _g(jp.f_before), _g(jp.f_after), _g(jp.amp_before), _g(jp.amp_after)])
    return rows


def region_rows(res: SweepResult) -> list[list]:
    rows = []
    for d in DIRECTIONS:
        for c in COORDINATES:
            for r in res.regions(d, c):
                rows.append([d, c, _g(r.f_lo), _g(r.f_hi), r.kind])
    return rows


def _g(x: float) -> str:
    return f"{x:.10g}"


def _merged_regions(res: SweepResult, d: str, c: str) -> list[tuple[float, float, str]]:
    """Found regions of any kind, merged where they are at most two steps apart."""
    out = []
    for r in sorted(res.regions(d, c), key=lambda r: r.f_lo):
        if out and r.f_lo - out[-1][1] <= 2.5 * res.settings.df:
            lo, hi, kinds = out[-1]
            out[-1] = (lo, max(hi, r.f_hi), kinds | {r.kind})
        else:
            out.append((r.f_lo, r.f_hi, {r.kind}))
    return [(lo, hi, "+".join(sorted(k))) for lo, hi, k in out]


COMPARISON_HEADER = ["direction", "coordinate", "feature", "paper_hz", "paper_note", "found_hz",
                     "found_detail", "delta_hz", "status"]


def comparison_rows(res: SweepResult) -> list[list]:
    """The paper's features (paper.FEATURES) next to the ones found, then the found ones the paper
    does not report, with the report's statuses (statuses.STATUSES): agrees (a jump within MATCH_TOL,
    or found regions overlapping the paper's, widened by MATCH_TOL, whose printed start and end
    differences are both within MATCH_TOL), close (a jump there only with rel_threshold =
    WEAK_REL_THRESHOLD instead of 0.2, or an overlapping region with an end farther away), missing
    (the grid covers it, nothing found), outside (the grid does not cover it), extra (found, not in
    the paper)."""
    rows = []
    used_j, used_r = set(), set()
    for d, c, kind, lo, hi, note in paper.FEATURES:
        paper_hz = f"{lo:g}" if kind == "jump" else f"{lo:g}-{hi:g}"
        covered = res.settings.fmin - MATCH_TOL <= lo and hi <= res.settings.fmax + MATCH_TOL
        if kind == "jump":
            jumps = res.jumps(d, c)
            near = [(abs(j.f_mid - lo), i, j) for i, j in enumerate(jumps) if abs(j.f_mid - lo) <= MATCH_TOL]
            if near:
                near.sort(key=lambda x: x[0])
                for _, i, _j in near:
                    used_j.add((d, c, i))
                j = near[0][2]
                found = f"{j.f_mid:.4g}"
                detail = "; ".join(f"{x.f_before:g}->{x.f_after:g} ({'up' if x.size > 0 else 'down'} "
                                   f"{_rel(x):+.0%})" for _, _, x in sorted(near, key=lambda x: x[2].f_mid))
                rows.append([d, c, kind, paper_hz, note, found, detail, f"{j.f_mid - lo:+.3f}", AGREES])
            else:
                # a smaller jump (5 % < step < 20 % of the amplitude, still 5x its neighbours' steps)?
                weak = [j for j in res.jumps(d, c, rel_threshold=WEAK_REL_THRESHOLD) if abs(j.f_mid - lo) <= MATCH_TOL]
                if weak:
                    j = min(weak, key=lambda j: abs(j.f_mid - lo))
                    rows.append([d, c, kind, paper_hz, note, f"{j.f_mid:.4g}",
                                 f"{j.f_before:g}->{j.f_after:g} ({'up' if j.size > 0 else 'down'} {_rel(j):+.0%})",
                                 f"{j.f_mid - lo:+.3f}", CLOSE])
                else:
                    rows.append([d, c, kind, paper_hz, note, "", "", "", MISSING if covered else OUTSIDE])
        else:
            regs = _merged_regions(res, d, c)
            over = [(i, r) for i, r in enumerate(regs) if r[0] <= hi + MATCH_TOL and r[1] >= lo - MATCH_TOL]
            if over:
                for i, _ in over:
                    used_r.add((d, c, i))
                flo, fhi = min(r[0] for _, r in over), max(r[1] for _, r in over)
                detail = "; ".join(f"{r[0]:g}-{r[1]:g} {r[2]}" for _, r in over)
                delta = (f"{flo - lo:+.3f}", f"{fhi - hi:+.3f}")  # decided on the printed values
                rows.append([d, c, kind, paper_hz, note, f"{flo:g}-{fhi:g}", detail, "/".join(delta),
                             AGREES if max(abs(float(x)) for x in delta) <= MATCH_TOL else CLOSE])
            else:
                rows.append([d, c, kind, paper_hz, note, "", "", "", MISSING if covered else OUTSIDE])
    for d in DIRECTIONS:
        for c in paper.FIG3_COORDINATES:
            for i, j in enumerate(res.jumps(d, c)):
                if (d, c, i) not in used_j:
                    rows.append([d, c, "jump", "", "not in the paper", f"{j.f_mid:.4g}",
                                 f"{j.f_before:g}->{j.f_after:g} ({'up' if j.size > 0 else 'down'} {_rel(j):+.0%})",
                                 "", EXTRA])
            for i, r in enumerate(_merged_regions(res, d, c)):
                if (d, c, i) not in used_r:
                    rows.append([d, c, "region", "", "not in the paper", f"{r[0]:g}-{r[1]:g}", r[2], "", EXTRA])
    return rows


def _rel(j) -> float:
    return j.size / max(abs(j.amp_before), 1e-300)
