"""The car's bifurcation curves in two parameters (studies.curves on engine.TwoParameterTangent),
checked against what the curves do not compute themselves: the one-parameter tangents of the same
simulations, the independent analytic ODE, and the one-parameter continuation -- a curve point,
continued back in one parameter with the second one held, lands on the same bifurcation. The
curves job's outputs and its one-line errors; chaosmap --overlay.

One module-wide fold curve: the fold near alpha = 37.04 deg (f = 3.2 Hz, the paper's Fig. 4
band edge at 38 deg) continued a few steps each way in f.
"""

import json
import subprocess
import sys

import numpy as np
import pytest

from analysis.continuation import FOLD, NEIMARK_SACKER, continuation, shoot
from analysis.protocol import fix_parameter
from fullcar_mj import chaosmap
from fullcar_mj import curves as job
from fullcar_mj.engine import ParameterTangent, TwoParameterTangent
from fullcar_mj.model import ParameterError, Params, Road
from fullcar_mj.reference.tangent import OdeTangent
from fullcar_mj.shell import cli, curve_figures, figures
from fullcar_mj.studies import curves, orbits

ROAD = Road(alpha=35.0)
BOX = ((-90.0, 450.0), (2.5, 6.0))


@pytest.fixture(scope="module")
def fold():
    """The fold located on the alpha branch 35 -> 45 deg at f = 3.2 Hz, and its curve in f."""
    x0 = orbits.start_state(Params(), ROAD, settle=300)
    brs = orbits.branches(Params(), ROAD, "alpha", 35.0, [45.0], x0, steps=orbits.Steps(0.2, 1e-6, 1.0, 200))
    sp = curves.first_of_kind(brs, FOLD)
    res = curves.curve(Params(), ROAD, ("alpha", "f"), sp, 3.2, BOX, steps=curves.CurveSteps(0.5, 1e-5, 2.0, 4))
    a = curves.arrays(res["halves"], ("alpha", "f"), ROAD, FOLD, 1)
    return sp, res, a


def test_two_parameter_tangent_is_the_one_parameter_tangents_of_the_same_runs():
    """y and D_x P bit for bit those of ParameterTangent (the same 29 simulations), each column of
    D_p P bit for bit the one-parameter tangent's D_p P in that parameter; a repeated call is served
    from the cache (no simulation) with the same numbers."""
    x = orbits.start_state(Params(), ROAD, settle=100)
    two = TwoParameterTangent(Params(), ROAD, ("alpha", "f"))
    y, Jx, Jp = two(x, [35.0, 3.2])
    for i, name in enumerate(("alpha", "f")):
        y1, J1, jp1 = ParameterTangent(Params(), ROAD, name)(x, (35.0, 3.2)[i])
        assert np.array_equal(y, y1) and np.array_equal(Jx, J1) and np.array_equal(Jp[:, i], jp1)
    calls = two.calls
    y2, Jx2, Jp2 = two(x, [35.0, 3.2])
    assert two.calls == calls and two.hits == 1 and np.array_equal(Jp2, Jp) and np.array_equal(Jx2, Jx)


def test_parameter_columns_against_the_analytic_ode():
    """Both columns of D_p P (f and alpha) against centred differences (h = 1e-4) of the analytic
    ODE's RK4 period map (no shared force code): within 1e-5 of the largest entry (the ODE's own
    difference error is O(h^2) ~ 1e-8 relative)."""
    road = Road(alpha=180.0)
    x = orbits.start_state(Params(), road, settle=300)
    _, _, Jp = TwoParameterTangent(Params(), road, ("f", "alpha"))(x, [3.2, 180.0])
    for i, (name, v, h) in enumerate((("f", 3.2, 1e-4), ("alpha", 180.0, 1e-3))):
        yp, _ = OdeTangent(Params(), road.replace(**{name: v + h}))(x)
        ym, _ = OdeTangent(Params(), road.replace(**{name: v - h}))(x)
        ref = (yp - ym) / (2 * h)
        assert np.max(np.abs(ref - Jp[:, i])) < 1e-5 * np.max(np.abs(ref)), (name, np.max(np.abs(ref - Jp[:, i])))


def test_the_fold_curve_starts_at_the_located_fold_and_moves_in_both_parameters(fold):
    """The curve passes through the branch's fold: its start (converged by minimum-norm Newton steps
    from the fold, so next to it) within 1e-6 Hz of f = 3.2 Hz and 1e-5 deg of the fold's alpha (the
    branch's location tolerance 1e-6 plus the fold's spread between the branch's FD step 1e-6 and the
    curve's 1e-4); both halves made steps; every point is a fold: one multiplier at 1 to 1e-6."""
    sp, res, a = fold
    i = int(np.argmin(np.abs(a["values"][:, 1] - 3.2)))
    assert abs(a["values"][i, 1] - 3.2) < 1e-6 and abs(a["values"][i, 0] - sp.value) < 1e-5
    assert all(len(h) and len(h[0].params) > 1 for h in res["halves"])
    assert np.ptp(a["values"][:, 1]) > 1e-3 and np.ptp(a["values"][:, 0]) > 1e-2
    assert np.max(np.min(np.abs(a["multipliers"] - 1.0), axis=1)) < 1e-6


@pytest.mark.parametrize("slow", [False, pytest.param(True, marks=pytest.mark.slow)], ids=["last", "both-ends"])
def test_curve_points_continued_back_in_alpha_are_the_same_fold(fold, slow):
    """The key check, at the curve's last point (both ends: slow): a point (alpha*, f*), f held at f* (analysis.protocol.
    fix_parameter of the same map); on one of the two sheets that meet at the fold (Newton at alpha*
    -+ 0.01 deg from x* +- 0.1 v, v the eigenvector of the multiplier 1: an orbit within 0.5 of x*)
    the orbit is continued in alpha through alpha*: the one-parameter continuation locates a fold
    within 2e-6 deg of alpha* (its location tolerance orbits.LOCATE_TOL = 1e-6 deg, plus the curve
    point's |F| <= 1e-9 through dg/dalpha ~ 0.1/deg: 1e-8 deg; measured 1e-10 deg) and turns back."""
    _, res, a = fold
    for k in (-1,) if not slow else (0, -1):
        (al, f), x = a["values"][k], a["x"][k]
        one = fix_parameter(res["tangent"], 1, f)
        _, M, _ = res["tangent"](x, (al, f))
        w, V = np.linalg.eig(M)
        v = np.real(V[:, np.argmin(np.abs(w - 1))])
        starts = [(d, fp) for d in (-0.01, 0.01) for sgn in (1, -1)
                  for fp in [shoot(one, x + sgn * 0.1 * v / np.linalg.norm(v), al + d, tol=orbits.TOL)]
                  if fp.ok and np.linalg.norm(fp.x - x) < 0.5]
        assert starts, "no orbit next to the fold on either side"
        d, fp = starts[0]
        br = continuation(one, fp.x, al + d, al - np.sign(d) * 0.3, ds=0.01, ds_max=0.05, ds_min=1e-7, tol=orbits.TOL,
                          locate_tol=orbits.LOCATE_TOL, forcing_period=1 / f)
        folds = br.special_of(FOLD)
        assert folds and br.stop_reason == "p0", (br.stop_reason, [s.kind for s in br.special])
        assert min(abs(s.value - al) for s in folds) < 2e-6, [s.value - al for s in folds]


@pytest.mark.slow
def test_a_neimark_sacker_curve_point_continued_back_is_the_same_ns():
    """The NS point near alpha = 288.4 deg (Fig. 4's band edge at 290) continued 3 steps in f; its
    last point continued back in alpha at that f locates an NS within 2e-6 deg of it, with the same
    rotation (torus frequency) to 1e-5 of a turn."""
    road = Road(alpha=283.0)
    x0 = orbits.start_state(Params(), road, settle=300)
    brs = orbits.branches(Params(), road, "alpha", 283.0, [293.0], x0, steps=orbits.Steps(0.5, 1e-6, 2.0, 100))
    sp = curves.first_of_kind(brs, NEIMARK_SACKER)
    res = curves.curve(Params(), road, ("alpha", "f"), sp, 3.2, BOX, steps=curves.CurveSteps(0.5, 1e-5, 2.0, 3))
    a = curves.arrays(res["halves"], ("alpha", "f"), road, NEIMARK_SACKER, 1)
    (al, f), x, rot = a["values"][-1], a["x"][-1], a["rotation"][-1]
    one = fix_parameter(res["tangent"], 1, f)
    fp = shoot(one, x, al - 1.0, tol=orbits.TOL)
    br = continuation(one, fp.x, al - 1.0, al + 1.0, ds=0.1, ds_max=0.3, ds_min=1e-7, tol=orbits.TOL,
                      locate_tol=orbits.LOCATE_TOL, forcing_period=1 / f)
    ns = br.special_of(NEIMARK_SACKER)
    assert ns and min(abs(s.value - al) for s in ns) < 2e-6
    best = min(ns, key=lambda s: abs(s.value - al))
    assert abs(best.rotation - rot) < 1e-5


def test_job_writes_curve_table_and_figure_with_metadata(tmp_path):
    """The job from a branch 35 -> 40 deg: curves.npz (values (n, 2), x (n, 14), multipliers, kind,
    torus_freq_hz, meta with the command and the start), codim2.csv with its header, curves.png; a
    second curve drawn over a map from a CSV in draw-only mode; chaosmap's figure with --overlay."""
    out = tmp_path / "c"
    rc = job.main(["--kind", "fold", "--param", "alpha", "--start", "35", "--stop", "40", "--param2", "f",
                   "--range2", "3.1:3.3", "--range", "0:90", "--max-steps", "1", "--out", str(out),
                   "--rrd", str(tmp_path / "c.rrd")])
    assert rc == 0
    with np.load(out / "curves.npz") as z:
        meta = json.loads(str(z["meta"]))
        n = len(z["values"])
        assert z["values"].shape == (n, 2) and z["x"].shape == (n, 14) and z["multipliers"].shape == (n, 14)
        assert str(z["kind"]) == "fold" and z["torus_freq_hz"].shape == (n,) and np.all(np.isnan(z["torus_freq_hz"]))
        assert n >= 3 and np.any(np.abs(z["values"][:, 1] - 3.2) < 1e-6)
    assert meta["complete"] and meta["param"] == "alpha" and meta["param2"] == "f" and "fullcar_mj.curves" in meta["command"]
    assert abs(meta["start"]["value"] - 37.0396) < 1e-3 and meta["tolerances"]["residual"] == curves.CURVE_TOL
    assert np.allclose(meta["start"]["on_curve"], (meta["start"]["value"], 3.2), rtol=0, atol=1e-6)
    assert (out / "codim2.csv").read_text().splitlines()[0] == ",".join(curves.CODIM2_HEADER)
    assert (out / "curves.png").stat().st_size > 10_000 and (tmp_path / "c.rrd").stat().st_size > 0
    # draw only, over a small map table written here
    table = tmp_path / "map.csv"
    rows = ["f,alpha,label,period,lambda1"] + [f"{f},{al},1,1,-0.3" for f in (3.1, 3.2, 3.3) for al in (30, 40, 50)]
    table.write_text("\n".join(rows) + "\n")
    assert job.main(["--overlay", str(out / "curves.npz"), "--map", str(table), "--out", str(tmp_path / "d")]) == 0
    assert (tmp_path / "d" / "curves.png").stat().st_size > 10_000
    # the overlay on a chaos map figure: one curve line per map panel
    c = curve_figures.read_curves(out / "curves.npz")
    fig = figures.chaosmap(("alpha", np.array([30.0, 40.0, 50.0])), ("f", np.array([3.1, 3.2, 3.3])),
                           -np.ones((3, 3)), np.ones((3, 3), int), np.ones((3, 3), int), {"road": {}})
    before = [len(ax.lines) for ax in fig.axes[:2]]
    curve_figures.overlay(fig, [c], "alpha", "f")
    assert all(len(ax.lines) > b for ax, b in zip(fig.axes[:2], before))


def _run(argv, tmp_path, capsys, module=job):
    """The job as python -m runs it (cli.run: one-line errors, exit status), in this process."""
    capsys.readouterr()
    rc = cli.run(module.main, [*argv, "--out", str(tmp_path / "c")])
    return rc, capsys.readouterr().err


@pytest.mark.parametrize("argv, names", [
    (["--kind", "hopf"], "--kind"),
    (["--kind", "fold", "--stop", "40", "--param2", "f", "--range2", "-1:3"], "--range2"),
    (["--kind", "fold", "--stop", "40", "--param2", "f", "--range2", "3.3:4"], "--range2"),
    (["--kind", "fold", "--stop", "40", "--param2", "f", "--range2", "3:2"], "--range2"),
    (["--kind", "fold", "--stop", "40", "--param2", "alpha", "--range2", "0:90"], "--param2"),
    (["--kind", "fold", "--stop", "40", "--param2", "f"], "--range2"),
    (["--kind", "fold", "--param2", "f", "--range2", "3:4"], "--stop"),
    (["--overlay", "missing.npz"], "--overlay"),
    (["--kind", "fold", "--from", "missing.csv", "--param2", "f", "--range2", "3:4"], "--from"),
])
def test_bad_input_is_one_line_naming_the_option(tmp_path, capsys, argv, names):
    rc, err = _run(argv, tmp_path, capsys)
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1 and names in lines[0] and "Traceback" not in err, err
    assert not (tmp_path / "c" / "curves.npz").exists()


def test_no_such_point_on_the_branch_is_one_line_and_the_branch_is_kept(tmp_path):
    """A period doubling asked for on the alpha branch 180 -> 185 deg (it has none), by python -m:
    exit 2, one line naming --kind and what the branch has, the branch and its table kept."""
    r = subprocess.run([sys.executable, "-m", "fullcar_mj.curves", "--kind", "period-doubling", "--start", "180",
                        "--stop", "185", "--settle", "200", "--param2", "f", "--range2", "3:4",
                        "--out", str(tmp_path / "c")], capture_output=True, text=True, timeout=300)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and "--kind" in lines[0] and "found" in lines[0], r.stderr
    with np.load(tmp_path / "c" / "branch.npz") as z:
        assert z["values"][0] == 180.0 and z["values"][-1] == 185.0
    assert (tmp_path / "c" / "bifurcations.csv").exists() and not (tmp_path / "c" / "curves.npz").exists()


def test_a_row_not_located_again_starts_the_curve_from_its_branch_point(fold, monkeypatch):
    """When the one-parameter continuation does not find a row's fold again (stubbed here), the
    curve starts from the branch point nearest to the row -- here the fold's state 0.3 deg off it,
    so off the curve -- and its first corrector converges onto the fold curve next to it: a
    multiplier at 1 to 1e-6, within 0.5 deg and 0.02 Hz of the fold. A row farther from its nearest
    branch point than that point's neighbours (and 1e-3 of the branch's span) is still refused,
    naming --from."""
    sp, _, _ = fold
    branch = dict(values=np.array([sp.value - 0.3, sp.value + 1.0]), x=np.array([sp.x, sp.x]),
                  multipliers=np.array([sp.multipliers, sp.multipliers]), period=np.array([1, 1]), branch=np.zeros(2))
    monkeypatch.setattr(orbits, "branches", lambda *a, **k: [])
    start = curves.relocate(Params(), ROAD, "alpha", FOLD, sp.value, 1, "", branch)
    assert not start.ok and "not located again" in start.reason and start.value == sp.value - 0.3
    res = curves.curve(Params(), ROAD, ("alpha", "f"), start, 3.2, BOX, steps=curves.CurveSteps(0.5, 1e-5, 2.0, 1))
    a = curves.arrays(res["halves"], ("alpha", "f"), ROAD, FOLD, 1)
    assert len(a["values"]) >= 2
    assert np.max(np.min(np.abs(a["multipliers"] - 1.0), axis=1)) < 1e-6
    first = curves.start_of(a)
    assert np.all(np.abs(first - (sp.value, 3.2)) < (0.5, 0.02)), first
    with pytest.raises(ParameterError) as e:
        curves.relocate(Params(), ROAD, "alpha", FOLD, sp.value + 3.0, 1, "", branch)
    assert "--from" in str(e.value)


def test_codim2_rows_drop_a_point_found_twice_and_keep_a_neighbour():
    """A codimension-2 point located again (at a chunk's restart, or by both halves) 1e-9 off is one
    row; the same kind 1e-3 deg away is another."""
    from types import SimpleNamespace as NS

    def point(a, f):
        return NS(kind="arnold-tongue", detail="1/6", params=np.array([a, f]), rotation=1 / 6, kappa=0.5,
                  normal_form=float("nan"), ok=True, reason="")
    halves = [[NS(special=[point(261.5757712, 2.8491146)]), NS(special=[point(261.5757708, 2.8491146)])],
              [NS(special=[point(261.5757712 + 1e-9, 2.8491146), point(261.5767712, 2.8491146)])]]
    rows = curves.codim2_rows(halves, ("alpha", "f"), ROAD, NEIMARK_SACKER, 1)
    assert len(rows) == 2 and [r[3] for r in rows] == ["261.57577", "261.57677"]
    assert all(len(r) == len(curves.CODIM2_HEADER) for r in rows)


def test_chaosmap_refuses_a_bad_overlay_before_computing(tmp_path, capsys):
    rc, err = _run(["--x", "alpha=0,10", "--y", "f=3.2", "--overlay", str(tmp_path / "none.npz"),
                    "--scheduler", "none"], tmp_path, capsys, chaosmap)
    assert rc == 2 and "--overlay" in err.strip().splitlines()[-1] and "Traceback" not in err, err
    assert not (tmp_path / "c").exists()


def test_a_point_outside_the_parameters_ranges_is_a_failed_map_not_an_error():
    """A Newton iterate of a curve can leave the box: f = 1.1 Hz (below the RK4 step's range at 128
    steps a period) and A < 0 are a DivergenceError (a failed map: the step is rejected), never
    the ParameterError of a bad argument."""
    from fullcar_mj.model import DivergenceError

    x = np.zeros(14)
    with pytest.raises(DivergenceError):
        TwoParameterTangent(Params(), ROAD, ("alpha", "f"))(x, [30.0, 1.1])
    with pytest.raises(DivergenceError):
        TwoParameterTangent(Params(), ROAD, ("f", "A"))(x, [3.2, -0.01])
