"""chaosmap --refine (shell.refined): computed points are the uniform finest map's points bit for bit,
the store's layout, resume across levels, the followed refined map, bad input; tiny grids, short runs,
in this process (the runner's Dask path is the uniform map's: tests/test_chaosmap.py)."""

import re

import numpy as np
import pytest

import fullcar_mj as fc
from analysis import refine as rf
from fullcar_mj import chaosmap
from fullcar_mj.model import with_value
from fullcar_mj.shell import cli, refined_figures
from fullcar_mj.studies import scan

RUNS = ["--periods", "40", "--keep", "16", "--lyapunov-periods", "30", "--scheduler", "none"]
#: a 3 x 3 coarse grid with periodic cells that agree and a quasi-periodic corner (with RUNS)
COARSE = ["--x", "alpha=0:120:3", "--y", "f=3.4:3.8:3"]
FINE = ["--x", "alpha=0:120:5", "--y", "f=3.4:3.8:5"]  # the same grid refined once, uniform
VARIABLES = ("label", "period", "lambda1", "lambda1_err", "amplitude", "lift_fraction", "min_tyre_load", "diverged")


@pytest.fixture(autouse=True)
def quiet(monkeypatch):
    monkeypatch.setenv("FULLCAR_NO_PROGRESS", "1")


def load(store):
    import xarray as xr
    with xr.open_zarr(store, chunks=None) as ds:
        return ds.load()


@pytest.fixture(scope="module")
def maps(tmp_path_factory):
    root = tmp_path_factory.mktemp("refine")
    assert cli.run(chaosmap.main, FINE + RUNS + ["--out", str(root / "uniform")]) == 0
    assert cli.run(chaosmap.main, COARSE + RUNS + ["--refine", "1", "--tile-points", "2", "--show-computed",
                                                   "--out", str(root / "refined")]) == 0
    return root / "uniform" / "map.zarr", root / "refined" / "map.zarr"


def test_computed_points_equal_the_uniform_finest_map_bit_for_bit(maps):
    u, r = load(maps[0]), load(maps[1])
    assert np.array_equal(u.alpha.values, r.alpha.values) and np.array_equal(u.f.values, r.f.values)
    c = r.computed.values
    assert 9 < c.sum() < 25 and c[::2, ::2].all()  # the coarse points, and some of the rest
    for name in VARIABLES:
        a, b = r[name].values[c], u[name].values[c]
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), name
    # a filled point carries the label of its cell: the one of all four corners of its coarse cell
    lab = r.label.values
    for iy, ix in zip(*np.nonzero(~c)):
        y0, x0 = iy // 2 * 2, ix // 2 * 2
        corners = lab[[y0, y0, min(y0 + 2, 4), min(y0 + 2, 4)], [x0, min(x0 + 2, 4), x0, min(x0 + 2, 4)]]
        assert (corners == lab[iy, ix]).all(), (iy, ix)
    assert r.done.values.all() and (r.label.values > 0).all()


def test_disagreeing_edges_only_compute_fewer_points_equal_to_the_uniform_map(maps, tmp_path):
    """--refine-edges disagreeing on the same grid: fewer points computed, each the uniform map's
    bit for bit; a skipped edge midpoint is filled from its edge's two ends (same label, lambda1
    their mean) and marked not computed; the setting is part of the fingerprint."""
    assert cli.run(chaosmap.main, COARSE + RUNS + ["--refine", "1", "--refine-edges", "disagreeing",
                                                   "--out", str(tmp_path / "e")]) == 0
    u, r, e = load(maps[0]), load(maps[1]), load(tmp_path / "e" / "map.zarr")
    c = e.computed.values
    assert c[::2, ::2].all() and c.sum() < r.computed.values.sum()
    for name in VARIABLES:
        a, b = e[name].values[c], u[name].values[c]
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), name
    assert e.attrs["settings"]["refine"]["edges"] == "disagreeing" and "edges" not in r.attrs["settings"]["refine"]
    assert e.attrs["fingerprint"] != r.attrs["fingerprint"]
    lab, lam = e.label.values, e.lambda1.values
    skipped = [(iy, ix) for iy, ix in zip(*np.nonzero(~c)) if (iy % 2) != (ix % 2)]  # edge midpoints
    checked = 0
    for iy, ix in skipped:
        ends = ((iy, ix - 1), (iy, ix + 1)) if iy % 2 == 0 else ((iy - 1, ix), (iy + 1, ix))
        if all(c[p] for p in ends) and e.level.values[iy, ix] == 0 and r.computed.values[iy, ix]:
            assert lab[ends[0]] == lab[ends[1]] == lab[iy, ix]
            assert lam[iy, ix] == pytest.approx(0.5 * (lam[ends[0]] + lam[ends[1]]))
            checked += 1
    assert checked >= 1  # a midpoint the every-edge rule computed, skipped here


def test_the_store_of_a_refined_map(maps):
    r = load(maps[1])
    assert r.label.dims == ("f", "alpha") and r.computed.dtype == bool and r.level.dtype == np.int8
    c, lev = r.computed.values, r.level.values
    assert (lev[::2, ::2] == 0).all() and (lev[c & (lev != 0)] == 1).all() and (lev[~c] == 0).all()
    assert r.attrs["complete"] is True and r.attrs["points_computed"] == c.sum()
    assert r.attrs["points_filled"] == (~c).sum() and r.attrs["rounds"] >= 2
    assert r.attrs["settings"]["refine"] == dict(levels=1, on=["label", "period", "sign"], sigmas=2.0, halo=0)
    assert r.attrs["settings"]["x"]["values"] == [0.0, 60.0, 120.0]  # the given grid; the store: the finest
    assert "--refine 1" in r.attrs["meta"]["command"]
    # each round's cost: its points add up to those computed, each round that computed took CPU time
    cost = r.attrs["rounds_last_run"]
    assert [rd["round"] for rd in cost] == list(range(r.attrs["rounds"]))
    assert sum(rd["points"] for rd in cost) == r.attrs["points_computed_last_run"] == c.sum()
    assert all((rd["cpu_s"] > 0) == (rd["points"] > 0) and rd["wall_s"] >= 0 for rd in cost)
    assert (maps[1].parent / "map.png").read_bytes().startswith(b"\x89PNG")


def test_the_figure_outlines_the_filled_cells():
    state = rf.refine(3, 3, 2, rf.Criterion(on=("label",)),
                      lambda r, iy, ix: dict(label=np.where(np.asarray(ix) >= 6, 2, 1)))
    outlines = refined_figures.cell_outlines(np.arange(9.0), np.arange(9.0) * 10, state)
    agreed = [c for c in rf.leaves(state.owner, 2) if c[0] < 2]
    assert len(outlines) == len(agreed) > 0
    lab = np.where(np.arange(9) >= 6, 2, 1)[None, None].repeat(9, axis=1)
    fig = refined_figures.chaosmap_refined(("alpha", np.arange(9.0)), ("f", 3 + np.arange(9.0) / 10), np.zeros((1, 9, 9)),
                                           lab, np.zeros((1, 9, 9), int), {}, state=state, show_computed=True)
    assert "refined 2 times" in fig.get_suptitle() and f"{state.known.sum()} points computed" in fig.get_suptitle()


def test_resume_across_levels(maps, tmp_path, monkeypatch, capsys):
    """Interrupted inside round 1 (after round 0 and one task of round 1 were written), --resume
    computes only the points missing and ends with the uninterrupted store's numbers."""
    out = tmp_path / "m"
    calls, real = [], scan.map_points

    def flaky(task):
        calls.append(1)
        if len(calls) == 7:  # round 0: 9 points in 5 tasks of 2; then one task of round 1
            raise KeyboardInterrupt
        return real(task)

    monkeypatch.setattr(scan, "map_points", flaky)
    argv = COARSE + RUNS + ["--refine", "1", "--tile-points", "2", "--out", str(out)]
    assert cli.run(chaosmap.main, argv) == 130
    assert "kept 11 computed points" in capsys.readouterr().out
    partial = load(out / "map.zarr")
    assert partial.computed.values.sum() == 11 and partial.attrs["complete"] is False
    monkeypatch.setattr(scan, "map_points", real)
    assert cli.run(chaosmap.main, argv + ["--resume"]) == 0
    text = capsys.readouterr().out
    total = int(load(maps[1]).computed.values.sum())
    assert f"{total} computed ({total - 11} in this run, 11 were in the store)" in text, text
    a, b = load(out / "map.zarr"), load(maps[1])
    for name in VARIABLES + ("computed", "level", "done"):
        x, y = a[name].values, b[name].values
        assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), name
    assert cli.run(chaosmap.main, argv + ["--verify"]) == 0
    assert "nothing damaged; complete" in capsys.readouterr().out


def test_follow_in_a_refined_map(tmp_path):
    """--follow up along x: the coarse points are the uniform followed coarse map's; a refinement
    point continues from the end state (stored) of the point before it on its line, or from rest
    where its line has none before it."""
    grid = ["--x", "alpha=0:120:3", "--y", "f=3.4,3.8", "--follow", "up"]
    assert cli.run(chaosmap.main, grid + RUNS + ["--refine", "1", "--out", str(tmp_path / "r")]) == 0
    assert cli.run(chaosmap.main, grid + RUNS + ["--out", str(tmp_path / "u")]) == 0
    r, u = load(tmp_path / "r" / "map.zarr"), load(tmp_path / "u" / "map.zarr")
    assert r.end_state.dims == ("f", "alpha", "state") and r.attrs["meta"]["follow"] == "up"
    for name in VARIABLES:
        a, b = r[name].values[::2, ::2], u[name].values
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), name
    c = r.computed.values
    s = scan.ScanSettings(periods=40, keep=16, lyapunov_periods=30)
    alphas, fs = r.alpha.values, r.f.values
    checked = 0
    for iy, ix in zip(*np.nonzero(c)):
        if iy % 2 == 0 and ix % 2 == 0:
            continue
        before = [j for j in range(ix) if c[iy, j]]
        start = r.end_state.values[iy, before[-1]] if before else np.zeros(14)
        run = with_value(*with_value(fc.Params(), fc.Road(), "f", fs[iy]), "alpha", alphas[ix])
        if before and (iy, before[-1]) != (iy, ix - 1):
            continue  # continued from a point farther back: the same rule, not checked here
        one = scan.label_runs([run], s, q0=start[:7], qdot0=start[7:])
        assert scan.LABEL_CODES.index(one.label[0]) == r.label.values[iy, ix]
        assert np.array_equal(one.lambda1[0], r.lambda1.values[iy, ix], equal_nan=True)
        assert np.array_equal(one.end[0][0], r.end_state.values[iy, ix, :7])
        checked += 1
    assert checked >= 2


@pytest.mark.parametrize("argv, words", [
    (["--refine", "-1"], ["--refine", "[0, 20]"]),
    (["--refine", "21"], ["--refine", "[0, 20]"]),
    (["--refine", "20"], ["--refine", "1e6 points per axis"]),
    (["--refine", "9", "--x", "alpha=0:350:100", "--y", "f=2:6:100"], ["--x/--y/--refine", "--force"]),
    (["--refine", "1", "--x", "alpha=5"], ["--refine", "at least 2 values"]),
    (["--refine", "1", "--refine-on", "colour"], ["--refine-on", "subset"]),
    (["--refine", "1", "--refine-halo", "-2"], ["--refine-halo"]),
])
def test_bad_refine_input_is_one_line(argv, words, tmp_path, capsys):
    rc = cli.run(chaosmap.main, argv + ["--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    for w in words:
        assert w in err, (w, err)
    assert list(tmp_path.iterdir()) == []
