"""The Poincare, time-response and replay CLIs end to end on tiny settings (in-process via cli.run)."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import fullcar_mj as fc
from analysis.recording import load_points, load_trajectory
from fullcar_mj import poincare, replay, timeresponse
from fullcar_mj.shell import cli
from fullcar_mj.shell import output as io

RERUN = Path(sys.executable).parent / "rerun"


@pytest.fixture(autouse=True)
def _quiet(monkeypatch):
    monkeypatch.setenv("FULLCAR_NO_PROGRESS", "1")


def _png_meta(path):
    return json.loads(Image.open(path).text["Description"])


def _verify(path):
    r = subprocess.run([str(RERUN), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr[-2000:]


def _one_line_error(capsys, rc, *words):
    err = capsys.readouterr().err
    assert rc == 2
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


def test_poincare_cli_stroboscopic(tmp_path, capsys):
    out, rrd = tmp_path / "p", tmp_path / "p.rrd"
    rc = cli.run(poincare.main, ["--points", "30", "--transient", "20", "--out", str(out), "--rrd", str(rrd)])
    assert rc == 0, capsys.readouterr().err
    z = np.load(out / "poincare.npz")
    meta = io.load_meta(z)
    assert z["q"].shape == (30, 7) and z["qdot"].shape == (30, 7) and z["t"].shape == (30,)
    np.testing.assert_allclose(z["t"], np.arange(21, 51) / 3.2, rtol=1e-12)
    assert meta["job"] == "poincare" and meta["road"]["alpha"] == 58.0 and meta["transient_periods"] == 20
    assert meta["n_points"] == 30 and "command" in meta and "versions" in meta
    assert _png_meta(out / "poincare.png")["job"] == "poincare"
    # the same points as fullcar_mj.strobe of the same run
    res = fc.strobe(fc.Params(), fc.Road(), periods=50, keep=30)
    np.testing.assert_allclose(z["q"], res.q[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(z["qdot"], res.qdot[0], rtol=0, atol=1e-12)
    _verify(rrd)
    pts = load_points(rrd)
    np.testing.assert_allclose(pts["theta"][:, 0], z["q"][:, 2].astype(np.float32), rtol=0, atol=0)


def test_poincare_cli_hyperplane_section(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(poincare, "_CHUNK", 3)  # rollouts of 3 periods: crossings near the chunks' seams
    out = tmp_path / "h"
    rc = cli.run(poincare.main, ["--points", "15", "--transient", "10", "--section", "z_s=0", "--direction", "-1",
                                 "--out", str(out), "--steps-per-period", "64"])
    assert rc == 0, capsys.readouterr().err
    z = np.load(out / "poincare.npz")
    assert z["q"].shape == (15, 7)
    np.testing.assert_array_equal(z["q"][:, 0], 0.0)
    assert np.all(z["qdot"][:, 0] < 0) and np.all(np.diff(z["t"]) > 0) and z["t"][0] > 10 / 3.2
    assert "z_s = 0" in io.load_meta(z)["section"]
    # independently: the downward sign changes of z_s in one whole run from rest at the same step,
    # located by linear interpolation between the samples; the same crossings, none missed or twice,
    # each within linear interpolation's error h^2 max|z_s''| / 8, over |dz_s/dt| there, in time
    tr = fc.simulate(periods=60, steps_per_period=64)
    x, v, h = tr.q[:, 0], tr.qdot[:, 0], tr.timestep
    i = np.flatnonzero((x[:-1] > 0) & (x[1:] <= 0))
    t_lin = tr.t[i] + x[i] / (x[i] - x[i + 1]) * h
    bound = h * h * np.abs(np.diff(v) / h).max() / (8 * np.abs(v[i]))
    after = t_lin > 10 / 3.2
    t_lin, bound = t_lin[after][:15], bound[after][:15]
    assert len(t_lin) == 15
    assert np.all(np.abs(z["t"] - t_lin) <= bound), np.abs(z["t"] - t_lin) / bound


def test_poincare_cli_level_never_crossed_is_one_line(tmp_path, capsys):
    rc = cli.run(poincare.main, ["--points", "5", "--transient", "2", "--section", "z_s=5",
                                 "--out", str(tmp_path / "x"), "--steps-per-period", "64"])
    _one_line_error(capsys, rc, "--section", "range")
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("argv, word", [
    (["--points", "0"], "--points"),
    (["--section", "nope=1"], "--section"),
    (["--alpha", "abc"], "alpha"),
])
def test_poincare_cli_bad_input(tmp_path, capsys, argv, word):
    rc = cli.run(poincare.main, argv + ["--out", str(tmp_path / "x")])
    _one_line_error(capsys, rc, word)


def test_timeresponse_cli(tmp_path, capsys):
    out, rrd = tmp_path / "t", tmp_path / "t.rrd"
    rc = cli.run(timeresponse.main, ["--start", "2", "--stop", "4", "--coords", "z_s,theta", "--road",
                                     "--out", str(out), "--rrd", str(rrd)])
    assert rc == 0, capsys.readouterr().err
    z = np.load(out / "timeresponse.npz")
    meta = io.load_meta(z)
    dt = 1 / (3.2 * 128)
    assert z["t"][0] == pytest.approx(2.0, abs=dt) and z["t"][-1] == pytest.approx(4.0, abs=dt)
    assert z["q"].shape == (len(z["t"]), 7) and z["road"].shape == (len(z["t"]), 4)
    assert meta["coords"] == ["z_s", "theta"] and meta["road_panel"] is True
    assert _png_meta(out / "timeresponse.png")["job"] == "timeresponse"
    # the window continues the run from rest at t = 0
    whole = fc.simulate(duration=4.0)
    assert whole.t[-1] == z["t"][-1]
    np.testing.assert_allclose(z["q"][-1], whole.q[-1], rtol=0, atol=1e-12)
    back = load_trajectory(rrd)
    np.testing.assert_array_equal(back.t, z["t"])
    np.testing.assert_array_equal(back.q, z["q"])
    np.testing.assert_array_equal(back.qdot, z["qdot"])
    assert back.meta["job"] == "timeresponse"
    _verify(rrd)


def test_timeresponse_bad_coords(tmp_path, capsys):
    rc = cli.run(timeresponse.main, ["--coords", "z_s,yaw", "--out", str(tmp_path)])
    _one_line_error(capsys, rc, "--coords")


def test_replay_writes_a_file_without_viewer(tmp_path, capsys):
    rrd = tmp_path / "r.rrd"
    rc = cli.run(replay.main, ["--duration", "2", "--rrd", str(rrd)])
    assert rc == 0, capsys.readouterr().err
    back = load_trajectory(rrd)
    assert back.t[-1] == pytest.approx(2.0, abs=1 / (3.2 * 128)) and back.meta["job"] == "replay"
    ref = fc.simulate(duration=2.0)
    np.testing.assert_array_equal(back.q, ref.q)
    _verify(rrd)


def test_replay_of_bad_files_is_one_line(tmp_path, capsys):
    rc = cli.run(replay.main, [str(tmp_path / "missing.rrd")])
    _one_line_error(capsys, rc, "missing.rrd", "no such")
    bad = tmp_path / "bad.rrd"
    bad.write_bytes(b"\0garbage" * 100)
    rc = cli.run(replay.main, [str(bad)])
    _one_line_error(capsys, rc, "bad.rrd", "not a readable")


def test_replay_subprocess_error_is_one_line(tmp_path):
    r = subprocess.run([sys.executable, "-m", "fullcar_mj.replay", str(tmp_path / "nope.rrd")],
                       capture_output=True, text=True, timeout=60, cwd=Path(__file__).resolve().parents[1])
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "nope.rrd" in r.stderr, r.stderr
