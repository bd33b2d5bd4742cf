"""The figures of every job, as matplotlib Figures built from arrays or result objects.

They use matplotlib's object API (matplotlib.figure.Figure, no pyplot): nothing selects a backend
or keeps global figure state, and a notebook gets a Figure it can show, restyle or save. The jobs
save them with jobs.output.save_figure (metadata in the PNG).
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from ..model import COORDINATES, CORNERS, PARAM_UNITS, UNITS
from . import paper

LABEL_COLORS = {"periodic": "tab:blue", "quasi-periodic": "tab:orange", "chaotic": "tab:red", "divergent": "k"}


def bifurcation(values, q, param: str, meta: dict, labels=None) -> Figure:
    """Strobe points q (n, keep, 7) against the scanned values (n,), one panel per coordinate;
    coloured by label (periodic / quasi-periodic / chaotic / divergent) when labels are given."""
    fig = Figure(figsize=(11, 12), layout="constrained")
    axes = fig.subplots(4, 2, sharex=True)
    x = np.repeat(values, q.shape[1])
    label = f"{param} [{PARAM_UNITS[param]}]"
    size = 0.3 if x.size > 5000 else 2.0
    for j, ax in enumerate(axes.flat[:7]):
        if labels is None:
            ax.scatter(x, q[:, :, j].ravel(), s=size, c="k", linewidths=0, rasterized=True)
        else:  # --lyapunov: points coloured by the classification of their value
            for lab, col in LABEL_COLORS.items():
                sel = labels == lab
                if sel.any():
                    ax.scatter(np.repeat(values[sel], q.shape[1]), q[sel, :, j].ravel(), s=size, c=col,
                               linewidths=0, rasterized=True, label=f"{lab} ({int(sel.sum())})")
        ax.set_ylabel(f"{COORDINATES[j]} [{UNITS[COORDINATES[j]]}]")
        ax.set_title(f"({'abcdefg'[j]}) {COORDINATES[j]}", loc="left", fontsize=10)
    axes.flat[7].set_visible(labels is not None)
    if labels is not None:
        axes.flat[7].axis("off")
        axes.flat[7].legend(*axes.flat[0].get_legend_handles_labels(), loc="center", markerscale=6,
                            fontsize=9, title="classification (lambda1 + strobe)")
    axes[2, 1].xaxis.set_tick_params(labelbottom=True)
    axes[2, 1].set_xlabel(label)
    axes[3, 0].set_xlabel(label)
    road = meta["road"]
    fixed = ", ".join(f"{k} = {road[k]:g} {PARAM_UNITS[k]}" for k in ("A", "f", "alpha", "beta") if k != param)
    fig.suptitle(f"Bifurcation diagram: stroboscopic points t = k/f against {param}\n{fixed}; last "
                 f"{meta['keep']} of {meta['periods']} forcing cycles from rest; {meta['kinematics']} kinematics, "
                 f"{meta['steps_per_period']} RK4 steps/period", fontsize=10)
    return fig


def poincare(q, qdot, meta: dict, title: str) -> Figure:
    """Section points (x, dx/dt) of each coordinate, q and qdot (N, 7), with a parameter box."""
    fig = Figure(figsize=(10, 13))
    axes = fig.subplots(4, 2)
    for j, ax in enumerate(axes.flat[:7]):
        c = COORDINATES[j]
        ax.plot(q[:, j], qdot[:, j], ",", color="k", alpha=0.8)
        ax.set_xlabel(f"{c} [{UNITS[c]}]")
        ax.set_ylabel(f"d{c}/dt [{UNITS[c]}/s]")
        ax.set_title(f"({'abcdefg'[j]}) {c}", loc="left", fontsize=10)
    axes.flat[7].axis("off")
    road = meta["road"]
    axes.flat[7].text(0.02, 0.5, "\n".join([
        f"A = {road['A']:g} m, f = {road['f']:g} Hz",
        f"alpha = {road['alpha']:g} deg, beta = {road['beta']:g} deg",
        f"{meta['n_points']} points after {meta['transient_periods']} transient periods",
        f"section: {meta['section']}",
        f"kinematics: {meta['kinematics']}, {meta['steps_per_period']} RK4 steps/period",
    ]), fontsize=10, va="center")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def timeresponse(t, q, road, coords, with_road: bool, meta: dict) -> Figure:
    """q (N, 7) of the named coordinates against t (N,), and the road (N, 4) if with_road."""
    n = len(coords) + int(with_road)
    fig = Figure(figsize=(11, 2.6 + 2.2 * n))
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    for ax, c in zip(axes, coords):
        ax.plot(t, q[:, COORDINATES.index(c)], lw=0.5, color="k")
        ax.set_ylabel(f"{c} [{UNITS[c]}]")
    if with_road:
        for k, c in enumerate(CORNERS):
            axes[-1].plot(t, road[:, k], lw=0.5, label=f"r_{c}")
        axes[-1].set_ylabel("road [m]")
        axes[-1].legend(loc="upper right", ncol=4, fontsize=8)
    axes[-1].set_xlabel("t [s]")
    axes[-1].set_xlim(t[0], t[-1])
    r = meta["road"]
    fig.suptitle(f"Time response (A = {r['A']:g} m, f = {r['f']:g} Hz, beta = {r['beta']:g} deg, "
                 f"alpha = {r['alpha']:g} deg; rest state at t = 0)")
    fig.tight_layout()
    return fig


def sweep(res, meta: dict) -> Figure:
    """Fig. 3: max|x| of the plotted coordinates against f, up and down, with the jumps and regions
    found and the paper's jumps (res: engine.stepped_sine.SweepResult)."""
    from ..engine.stepped_sine import DIRECTIONS

    fig = Figure(figsize=(12, 12), layout="constrained")
    axes = fig.subplots(4, 2, sharex=True)
    colors = {"period-2": "tab:green", "irregular": "tab:red"}
    for col, d in enumerate(DIRECTIONS):
        for row, c in enumerate(paper.FIG3_COORDINATES):
            ax = axes[row, col]
            j = COORDINATES.index(c)
            f, amp = res.f[col, :res.done], res.amp[col, :res.done, j]
            ax.plot(f, amp, "k-", lw=0.7)
            ax.plot(f, amp, "k.", ms=1.5)
            for r in res.regions(d, c):
                ax.axvspan(r.f_lo - res.settings.df / 2, r.f_hi + res.settings.df / 2, alpha=0.2, lw=0,
                           color=colors.get(r.kind, "tab:purple"))
            for jp in res.jumps(d, c):
                ax.axvline(jp.f_mid, color="tab:blue", lw=0.6, ls="--")
            for pd, pc, kind, lo, hi, _ in paper.FEATURES:
                if pd == d and pc == c and kind == "jump":
                    ax.plot([lo], [1.0], "v", color="tab:orange", ms=5, transform=ax.get_xaxis_transform(),
                            clip_on=False)
            letter = "abcdefgh"[2 * row + col]
            ax.set_title(f"({letter}) max|{c}|, f {'increasing' if d == 'up' else 'decreasing'}", loc="left",
                         fontsize=10)
            ax.set_ylabel(f"max|{c}| [{UNITS[c]}]")
        axes[3, col].set_xlabel("f [Hz]")
    handles = [Line2D([], [], color="tab:blue", ls="--", lw=0.8, label="jump found"),
               Line2D([], [], color="tab:orange", marker="v", ls="", label="jump in the paper"),
               Patch(color="tab:red", alpha=0.2, label="not periodic (beats/chaos)"),
               Patch(color="tab:green", alpha=0.2, label="period-2"),
               Patch(color="tab:purple", alpha=0.2, label="period-n, n > 2")]
    fig.legend(handles=handles, loc="outside lower center", ncol=5, fontsize=9)
    s = res.settings
    road = s.road
    fig.suptitle(f"Stepped-sine frequency response (cf. Fig. 3): A = {road.A:g} m, alpha = {road.alpha:g} deg, "
                 f"beta = {road.beta:g} deg\nf = {s.fmin:g}..{s.fmax:g} Hz, df = {s.df:g} Hz, {s.dwell:g} s per step, "
                 f"dt ~ {s.dt:g} s; amplitude = max|x| over the second half of each dwell"
                 + ("" if res.complete else f" (incomplete: {res.done} of {res.n} steps)"), fontsize=10)
    return fig


def lyapunov_running(res, meta: dict) -> Figure:
    """The running λ1 estimate of a LyapunovResult against the accumulation time."""
    fig = Figure(figsize=(7, 4))
    ax = fig.subplots()
    ax.plot(res.times, res.running, color="k", lw=1)
    ax.axhline(res.lambda1, color="tab:red", lw=0.8,
               label=f"lambda1 = {res.lambda1:.4f} +- {res.stderr:.4f} 1/s ({res.lambda1_bits:.4f} bits/s)")
    ax.axhline(0, color="0.6", lw=0.5)
    tail = res.running[len(res.running) // 20:]  # the first 5 % are O(1/t) noise: keep them off the scale
    if tail.size:
        lo, hi = min(tail.min(), 0.0), max(tail.max(), 0.0)
        ax.set_ylim(lo - 0.2 * (hi - lo + 1e-3), hi + 0.2 * (hi - lo + 1e-3))
    ax.set_xlabel("accumulation time after the transient [s]")
    ax.set_ylabel("running lambda1 [1/s]")
    road = meta["road"]
    ax.set_title(f"alpha = {road['alpha']:g} deg, f = {road['f']:g} Hz, A = {road['A']:g} m, beta = {road['beta']:g} deg",
                 fontsize=10)
    ax.legend(fontsize=9)
    fig.tight_layout()
    return fig


def lyapunov_scan(values, lam, err, labels, strobe_zs, param: str, meta: dict) -> Figure:
    """Fig. 5: (a) the z_s strobe points and (b) λ1 with its error against the scanned values."""
    fig = Figure(figsize=(8, 7))
    a1, a2 = fig.subplots(2, 1, sharex=True)
    for lab, col in LABEL_COLORS.items():
        sel = labels == lab
        if not sel.any():
            continue
        k = strobe_zs.shape[1]
        a1.plot(np.repeat(values[sel], k), strobe_zs[sel].ravel(), ",", color=col, alpha=0.8)
        a2.errorbar(values[sel], lam[sel], yerr=err[sel], fmt=".", ms=3, lw=0.6, color=col, label=lab)
    a1.set_ylabel("z_s at t = k/f [m]")
    a1.set_title("(a) stroboscopic points of the reference trajectory", loc="left", fontsize=10)
    a2.axhline(0, color="0.5", lw=0.5)
    a2.set_ylabel("lambda1 [1/s]")
    a2.set_xlabel(f"{param} [{PARAM_UNITS.get(param, '')}]")
    a2.set_title(f"(b) largest Lyapunov exponent ({meta['transient_s']:g} s transient, "
                 f"{meta['duration_s']:g} s accumulated)", loc="left", fontsize=10)
    a2.legend(fontsize=8)
    road = meta["road"]
    fig.suptitle(f"A = {road['A']:g} m, f = {road['f']:g} Hz, beta = {road['beta']:g} deg"
                 + ("" if param == "alpha" else f", alpha = {road['alpha']:g} deg"), fontsize=10)
    fig.tight_layout()
    return fig
