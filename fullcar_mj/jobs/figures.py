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


_SPECIAL_LABELS = {"fold": "LP", "period-doubling": "PD", "neimark-sacker": "NS", "branch-point": "BP"}


def read_overlay(path) -> dict:
    """Brute-force points to draw under branches: a sweep.npz (Fig. 3: max|x| up and down) or a
    bifurcation.npz (Fig. 4: strobe points per value); a ParameterError naming --overlay otherwise."""
    from ..model import ParameterError

    try:
        with np.load(path) as z:
            if {"f", "amp", "directions"} <= set(z.files):
                return dict(kind="sweep", f=z["f"], amp=z["amp"], done=int(z["f"].shape[1]))
            if {"values", "q", "param"} <= set(z.files):
                return dict(kind="bifurcation", values=z["values"], q=z["q"], param=str(z["param"]))
    except Exception as e:  # noqa: BLE001 - a missing, truncated or foreign file
        raise ParameterError("--overlay", str(path), "a sweep.npz or bifurcation.npz", type(e).__name__) from None
    raise ParameterError("--overlay", str(path), "a sweep.npz (keys f, amp) or bifurcation.npz (keys values, q)",
                         "it has neither")


def branches(pts: dict, amp, rows, param: str, meta: dict, overlay: dict | None = None) -> Figure:
    """Continued branches: max|x| over the orbit (or, over a Fig. 4 overlay, the orbit's strobe
    point) of z_s and theta against the parameter; stable solid, unstable dashed; LP/PD/NS marks."""
    coords = ("z_s", "theta")
    strobe_y = overlay is not None and overlay["kind"] == "bifurcation"
    fig = Figure(figsize=(10, 7.5), layout="constrained")
    axes = fig.subplots(len(coords), 1, sharex=True)
    for ax, c in zip(axes, coords):
        j = COORDINATES.index(c)
        if overlay is not None and overlay["kind"] == "sweep":
            for d, (mk, name) in enumerate((("^", "sweep up"), ("v", "sweep down"))):
                ax.plot(overlay["f"][d], overlay["amp"][d, :, j], mk, ms=2.5, color=("0.55", "0.75")[d], label=name)
        elif strobe_y:
            ov = overlay
            ax.plot(np.repeat(ov["values"], ov["q"].shape[1]), ov["q"][:, :, j].ravel(), ",", color="0.6",
                    label="strobe points from rest")
        y = pts["x"][:, j] if strobe_y else amp[:, j]
        for b in np.unique(pts["branch"]):
            sel = np.flatnonzero(pts["branch"] == b)
            v, yy, st = pts["values"][sel], y[sel], pts["stable"][sel]
            cuts = np.flatnonzero(np.diff(st.astype(int))) + 1
            for lo, hi in zip(np.r_[0, cuts], np.r_[cuts, len(sel)]):
                hi2 = min(hi + 1, len(sel))  # join the pieces
                ax.plot(v[lo:hi2], yy[lo:hi2], "-" if st[lo] else "--", lw=1.2,
                        color=f"C{int(pts['period'][sel[0]]).bit_length() - 1}")
        for kind, _, value, *_rest in rows:
            ax.axvline(float(value), color="tab:red", lw=0.6, ls=":")
            ax.text(float(value), 1.0, _SPECIAL_LABELS.get(kind, kind), transform=ax.get_xaxis_transform(),
                    ha="center", va="bottom", fontsize=8, color="tab:red")
        ax.set_ylabel(f"{c} at t = kT [{UNITS[c]}]" if strobe_y else f"max|{c}| over the orbit [{UNITS[c]}]")
        if overlay is not None:
            ax.legend(loc="upper right", fontsize=8, markerscale=3)
    axes[-1].set_xlabel(f"{param} [{PARAM_UNITS[param]}]")
    r = meta["road"]
    fixed = ", ".join(f"{k} = {r[k]:g} {PARAM_UNITS[k]}" for k in ("A", "f", "alpha", "beta") if k != param)
    fig.suptitle(f"Periodic orbits continued in {param} ({fixed})\nstable solid, unstable dashed; colour = orbit "
                 "period 1, 2, 4, ...; LP fold, PD period doubling, NS Neimark-Sacker", fontsize=10)
    return fig


def wolf_study(car_bits, car_ok, car_reasonable, coords, paper_bits, lambda1_bits, lorenz_nats, lorenz_ok,
               lorenz_reasonable, lorenz_signals, lorenz_target, meta: dict) -> Figure:
    """The Wolf sensitivity study (docs/wolf-study.md): per coordinate, every estimate over the
    settings grid (reasonable settings in colour, the others grey; bar: 5-95 % and quartiles of the
    reasonable ones, white tick: median), the paper's value (red diamond) and the system's lambda1
    (dashed); beside it the same for Lorenz x, y, z against its known 0.906 per time unit."""
    fig = Figure(figsize=(11, 5))
    a1, a2 = fig.subplots(1, 2, gridspec_kw={"width_ratios": [7, 3]})
    rng = np.random.default_rng(0)

    def strip(ax, values, ok, reasonable, names):
        for j in range(len(names)):
            for sel, col, z in ((ok[:, j] & ~reasonable, "0.65", 1), (ok[:, j] & reasonable, "tab:blue", 2)):
                v = values[sel, j]
                ax.plot(j + rng.uniform(-0.3, 0.3, v.size), v, ".", ms=2.5, color=col, alpha=0.6, zorder=z)
            v = values[ok[:, j] & reasonable, j]
            if v.size:
                p05, p25, p50, p75, p95 = np.percentile(v, [5, 25, 50, 75, 95])
                ax.plot([j + 0.38] * 2, [p05, p95], color="k", lw=1, zorder=3)
                ax.plot([j + 0.38] * 2, [p25, p75], color="k", lw=4, zorder=3)
                ax.plot([j + 0.38], [p50], "_", color="w", ms=6, mew=1.5, zorder=4)
        ax.set_xticks(range(len(names)), names)
        ax.set_xlim(-0.6, len(names) - 0.4)

    strip(a1, np.asarray(car_bits), np.asarray(car_ok), np.asarray(car_reasonable), coords)
    a1.plot(range(len(coords)), paper_bits, "D", color="tab:red", ms=6, zorder=5, label="paper (Wolf, t = 200-1700 s)")
    a1.axhline(lambda1_bits, color="k", ls="--", lw=1, label=f"system lambda1 = {lambda1_bits:.3f} bits/s (same window)")
    a1.set_yscale("symlog", linthresh=1e-3, linscale=0.3)
    finite = np.asarray(car_bits)[np.asarray(car_ok)]
    a1.set_ylim(bottom=min(-0.05, 1.5 * float(finite.min())) if finite.size else -0.05)
    a1.set_ylabel("Wolf estimate [bits/s]")
    a1.set_title(f"(a) the car, alpha = {meta['road']['alpha']:g} deg, t = {meta['window_s'][0]:g}-"
                 f"{meta['window_s'][1]:g} s: {len(car_bits)} settings", loc="left", fontsize=10)
    a1.legend(handles=[Line2D([], [], ls="", marker=".", color="tab:blue", label="reasonable settings"),
                       Line2D([], [], ls="", marker=".", color="0.65", label="other settings"),
                       *a1.get_legend_handles_labels()[0]], fontsize=8, loc="upper center",
               bbox_to_anchor=(0.5, -0.08), ncol=4, frameon=False)
    strip(a2, np.asarray(lorenz_nats), np.asarray(lorenz_ok), np.asarray(lorenz_reasonable), lorenz_signals)
    a2.axhline(lorenz_target, color="k", ls="--", lw=1, label=f"lambda1 = {lorenz_target:g}")
    a2.set_ylabel("Wolf estimate [nats per time unit]")
    a2.set_title(f"(b) Lorenz: {len(lorenz_nats)} settings", loc="left", fontsize=10)
    a2.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.08), frameon=False)
    fig.suptitle(f"Wolf's method over a grid of its settings ({meta['fidelity']} fidelity)", fontsize=10)
    fig.tight_layout()
    return fig


def chaosmap(x, y, lambda1, label, period, meta: dict, branches=("none",)) -> Figure:
    """A 2-D chaos map (python -m fullcar_mj.chaosmap): per branch (nb), lambda1 (nb, ny, nx) with a
    diverging colour map centred on 0, and the label/period map (label codes of jobs.scan.LABEL_CODES,
    period k of periodic points); x, y = (name, values). The lines of the paper's Fig. 4 (alpha
    scanned at f = 3.2 Hz) and Fig. 3 (f swept at alpha = 58 deg) are drawn where they cross the grid."""
    from matplotlib import colormaps
    from matplotlib.colors import BoundaryNorm, ListedColormap, TwoSlopeNorm

    from ..model import Road

    (xname, xs), (yname, ys) = x, y
    lambda1, label, period = (np.asarray(a).reshape(-1, len(ys), len(xs)) for a in (lambda1, label, period))
    nb = lambda1.shape[0]
    fig = Figure(figsize=(13, 4.6 * nb + 0.8), layout="constrained")
    axes = np.asarray(fig.subplots(nb, 2, squeeze=False))
    # categories of the label/period panel: not computed, periodic k = 1, 2, 3, 4, 5-16, periodic
    # (lambda1 < 0, k not found), quasi-periodic, chaotic, divergent
    names = ("not computed", "period 1", "period 2", "period 3", "period 4", "period 5-16",
             "periodic (lambda1 < 0, k not found)", "quasi-periodic", "chaotic", "divergent")
    colours = ("white", "#c6dbef", "#6baed6", "#2171b5", "#08306b", "#6a51a3", "#9ecae1", "tab:orange",
               "tab:red", "k")
    cat = np.select([label == 1, label == 2, label == 3, label == 4], [
        np.where(period == 0, 6, np.clip(period, 1, 5)), 7, 8, 9], 0)
    lam = np.where(np.isfinite(lambda1), lambda1, np.nan)
    span = max(np.nanmax(np.abs(lam)) if np.isfinite(lam).any() else 1.0, 1e-6)
    norm = TwoSlopeNorm(vcenter=0.0, vmin=-span, vmax=span)
    cmap = ListedColormap(colours)
    road = meta.get("road", {})
    sweep = paper.SWEEP_PROTOCOL
    fig4 = Road()  # the model's defaults are Fig. 4's setting (f = 3.2 Hz, A, beta)
    lines = (("Fig. 4", "alpha", {"f": fig4.f, "A": fig4.A, "beta": fig4.beta}),
             ("Fig. 3", "f", {k: sweep[k] for k in ("alpha", "A", "beta")}))

    def paper_lines(ax):
        for name, varied, fixed in lines:
            for axis, (other, values) in (("x", (yname, ys)), ("y", (xname, xs))):
                scanned = xname if axis == "x" else yname
                if scanned != varied or other not in fixed or not values[0] <= fixed[other] <= values[-1]:
                    continue
                if any(k != other and not np.isclose(road.get(k, v), v) for k, v in fixed.items()):
                    continue
                v = fixed[other]
                text = f"{name}: {other} = {v:g} {PARAM_UNITS.get(other, '')}"
                (ax.axhline if axis == "x" else ax.axvline)(v, color="k", ls="--" if name == "Fig. 4" else ":",
                                                            lw=1.4, label=text)

    for b in range(nb):
        a1, a2 = axes[b]
        m = a1.pcolormesh(xs, ys, lam[b], cmap=colormaps["RdBu_r"].with_extremes(bad="0.8"), norm=norm,
                          shading="nearest", rasterized=True)
        fig.colorbar(m, ax=a1, label="lambda1 [1/s]  (grey: not computed or diverged)")
        a2.pcolormesh(xs, ys, cat[b], cmap=cmap, norm=BoundaryNorm(np.arange(len(names) + 1) - 0.5, len(names)),
                      shading="nearest", rasterized=True)
        handles = [Patch(facecolor=c, edgecolor="0.5", label=f"{n} ({int((cat[b] == i).sum())})")
                   for i, (n, c) in enumerate(zip(names, colours)) if (cat[b] == i).any()]
        for ax, title in ((a1, "largest Lyapunov exponent"), (a2, "label and period")):
            paper_lines(ax)
            ax.set_xlabel(f"{xname} [{PARAM_UNITS.get(xname, 'SI')}]")
            ax.set_ylabel(f"{yname} [{PARAM_UNITS.get(yname, 'SI')}]")
            branch = "" if branches[b] == "none" else f" ({branches[b]})"
            ax.set_title(f"({'ab'[ax is a2]}{b + 1 if nb > 1 else ''}) {title}{branch}", loc="left", fontsize=10)
        a2.legend(handles=handles + a2.get_legend_handles_labels()[0], fontsize=7, loc="upper left",
                  bbox_to_anchor=(1.01, 1.0), frameon=False)
        if a1.get_legend_handles_labels()[0]:
            a1.legend(fontsize=7, loc="lower right", framealpha=0.8)
    fixed = ", ".join(f"{k} = {road[k]:g} {PARAM_UNITS[k]}" for k in ("A", "f", "alpha", "beta")
                      if k in road and k not in (xname, yname))
    start = "from rest" if meta.get("follow", "none") == "none" else f"followed {meta['follow']} along {meta['follow_axis']}"
    fig.suptitle(f"Chaos map over {xname} x {yname}: {fixed}; {meta.get('periods')} forcing cycles {start}, "
                 f"lambda1 over {meta.get('lyapunov_periods')} more; {len(xs)} x {len(ys)} points", fontsize=10)
    return fig
