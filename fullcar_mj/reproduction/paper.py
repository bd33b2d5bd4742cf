"""Everything this project takes from the paper (Zhu & Ishitobi 2006) other than the model itself:
the values its figures and text report, and what its figures show. Not ours: the comparisons and
the report compare against these. The model's numbers (Table 1) are in models/fullcar.xml.
"""

from __future__ import annotations

#: Section 3, text on Fig. 3 (A = 0.06 m, alpha = 58 deg, beta = 9 deg):
#: (direction, coordinate, feature, f_lo, f_hi, note); a jump has f_lo == f_hi, "direction" is the
#: sweep direction, "note" the paper's wording.
FEATURES = (
    ("up", "z_s", "jump", 3.51, 3.51, "jump"),
    ("up", "z_s", "jump", 3.91, 3.91, "jump"),
    ("up", "z_s", "jump", 4.82, 4.82, "jump"),
    ("up", "z_s", "region", 5.07, 5.39, "beats"),
    ("down", "z_s", "jump", 4.76, 4.76, "small upward jump"),
    ("down", "z_s", "jump", 2.92, 2.92, "several small upward jumps around"),
    ("down", "z_s", "region", 5.07, 5.39, "beats (begin 5.39, end 5.07)"),
    ("down", "z_s", "region", 2.92, 3.34, "unstable region, not in the up sweep"),
    ("up", "phi", "region", 5.09, 5.39, "unstable region"),
    ("down", "phi", "region", 5.07, 5.39, "unstable region"),
    ("down", "phi", "region", 2.93, 3.55, "unstable region"),
    ("down", "phi", "jump", 3.55, 3.55, "only a small jump"),
    ("up", "theta", "jump", 3.51, 3.51, "upward jump"),
    ("up", "theta", "jump", 3.91, 3.91, "several downward jumps around"),
    ("up", "theta", "region", 5.09, 5.40, "beats"),
    ("down", "theta", "jump", 3.55, 3.55, "only one upward jump"),
    ("down", "theta", "region", 5.09, 5.40, "beats"),
    ("down", "theta", "region", 2.90, 3.30, "beating oscillations"),
    ("up", "z_fl", "jump", 3.51, 3.51, "downward jump"),
    ("up", "z_fl", "region", 5.08, 5.40, "beats, surrounded by two period-2 regions"),
    ("down", "z_fl", "jump", 3.55, 3.55, "upward jump"),
    ("down", "z_fl", "jump", 2.92, 2.92, "several small upward jumps around"),
    ("down", "z_fl", "region", 5.06, 5.40, "unstable region"),
    ("down", "z_fl", "region", 2.93, 3.34, "unstable region"),
)
#: the coordinates Fig. 3 plots, (a)-(h)
FIG3_COORDINATES = ("z_s", "phi", "theta", "z_fl")
#: the paper's section 3 (docs/model.md, Experiments): the stepped-sine protocol of Fig. 3
SWEEP_PROTOCOL = dict(fmin=0.01, fmax=10.0, df=0.001, dwell=50.0, dt=1e-3, A=0.06, alpha=58.0, beta=9.0)



def figure_lines() -> tuple:
    """The paper's Fig. 4 (alpha scanned at f = 3.2 Hz) and Fig. 3 (f swept at alpha = 58 deg) as
    lines of a parameter plane: (name, scanned parameter, {fixed parameter: value})."""
    from ..model import Road
    fig4 = Road()  # the model's defaults are Fig. 4's setting (f = 3.2 Hz, A, beta)
    return (("Fig. 4", "alpha", {"f": fig4.f, "A": fig4.A, "beta": fig4.beta}),
            ("Fig. 3", "f", {k: SWEEP_PROTOCOL[k] for k in ("alpha", "A", "beta")}))


#: Section 4: alpha ranges read as chaotic in Fig. 4 [deg], inclusive
ALPHA_BANDS = ((0.0, 20.0), (38.0, 136.0), (290.0, 360.0))

#: Section 4: Wolf's algorithm on each coordinate, t = 200..1700 s, alpha = 58 deg [bits/s]
WOLF_BITS = {"z_s": 0.128, "phi": 0.001, "theta": 0.013, "z_fl": 0.087, "z_fr": 0.043,
             "z_rl": 0.501, "z_rr": 0.172}
#: the window of those exponents [s]
WOLF_WINDOW = (200.0, 1700.0)

#: what each figure of the paper shows (its caption and text, sections 3-4)
FIGURES = {
    "fig3": "max|x(t)| of z_s, phi, theta and z_fl against the forcing frequency, swept slowly up "
            "(a, c, e, g) and down (b, d, f, h) over 0.01-10 Hz in steps of 0.001 Hz, 50 s each, at "
            "alpha = 58 deg: jumps near 3.5, 3.9 and 4.8 Hz, beats between about 5.07 and 5.40 Hz in "
            "both directions, and in the down sweep only an unstable region near 2.9-3.3 Hz.",
    "fig4": "the last 100 of 300 stroboscopic points from rest, for each of the seven coordinates, "
            "against the front-rear phase alpha in [0, 360) deg (f = 3.2 Hz): scattered points, read "
            "as chaos, for 0-20, 38-136 and 290-360 deg, a few points (periodic motion) elsewhere, "
            "with body and wheels turning irregular together.",
    "fig5": "Fig. 4(a) (z_s) enlarged to 34 <= alpha <= 136 deg, with the largest Lyapunov exponent "
            "at each alpha below it: periodic windows (lambda1 < 0) between chaotic ones (lambda1 > 0).",
    "fig6": "10 000 stroboscopic points (x, dx/dt) of the seven coordinates at alpha = 58 deg, "
            "f = 3.2 Hz: strange attractors (folded, layered point clouds).",
    "fig7": "z_s(t) of the chaotic motion at alpha = 58 deg: beat-like bursts that come at random.",
    "lyapunov": "no figure: section 4 calls the motion at alpha = 58 deg chaotic, from the positive dominant "
                "exponents of its time series.",
    "wolf": "no figure: section 4 gives Wolf's dominant exponent of each coordinate's time series, "
            "t = 200-1700 s, in bits/s (0.001 to 0.501 bits/s).",
}
