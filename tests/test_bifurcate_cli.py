"""python -m fullcar_mj.bifurcate end to end, and its handling of bad input."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import fullcar_mj as fc
from fullcar_mj import bifurcate
from fullcar_mj.shell import cli


def run_cli(argv):
    return cli.run(bifurcate.main, argv)


def test_small_grid_end_to_end(tmp_path):
    out = tmp_path / "bif"
    assert run_cli(["--values", "0,58,180", "--periods", "6", "--keep", "3", "--out", str(out)]) == 0
    data = np.load(out / "bifurcation.npz")
    assert data["values"].tolist() == [0.0, 58.0, 180.0]
    assert data["q"].shape == (3, 3, 7) and data["qdot"].shape == (3, 3, 7)
    assert str(data["param"]) == "alpha"
    meta = json.loads(str(data["meta"]))
    assert meta["params"] == fc.Params().asdict() and meta["road"]["f"] == 3.2
    assert meta["periods"] == 6 and meta["keep"] == 3 and meta["complete"] is True
    assert "fullcar_mj.bifurcate" in meta["command"] and meta["versions"]["mujoco"]
    # the points are the strobe points of the same runs, t = k/f for the last 3 of 6 periods
    ref = fc.strobe(fc.Params(), [fc.Road(alpha=a) for a in (0.0, 58.0, 180.0)], periods=6, keep=3)
    np.testing.assert_array_equal(data["q"], ref.q)
    np.testing.assert_allclose(data["t"][0], np.arange(4, 7) / 3.2, rtol=1e-12)
    png = (out / "bifurcation.png").read_bytes()
    assert png.startswith(b"\x89PNG") and b"Description" in png and b"fullcar_mj" in png


def test_sweep_of_a_vehicle_parameter_with_overrides(tmp_path):
    out = tmp_path / "bif"
    argv = ["--param", "k_sf", "--start", "30000", "--stop", "40000", "--num", "2", "--set", "c_t=20",
            "--alpha", "90", "--periods", "4", "--keep", "2", "--out", str(out)]
    assert run_cli(argv) == 0
    data = np.load(out / "bifurcation.npz")
    meta = json.loads(str(data["meta"]))
    assert data["values"].tolist() == [30000.0, 40000.0]
    assert meta["params"]["c_t"] == 20.0 and meta["road"]["alpha"] == 90.0
    ref = fc.strobe([fc.Params(k_sf=v, c_t=20.0) for v in (30000.0, 40000.0)], fc.Road(alpha=90.0),
                    periods=4, keep=2)
    np.testing.assert_array_equal(data["q"], ref.q)
    assert not np.array_equal(data["q"][0], data["q"][1])


@pytest.mark.parametrize("argv, names", [
    (["--keep", "10", "--periods", "5"], "--keep"),
    (["--values", ""], "--values"),
    (["--values", " , "], "--values"),
    (["--values", "1,two"], "--values"),
    (["--param", "gamma", "--values", "1"], "--param"),
    (["--param", "f", "--values", "3,0"], "--param f"),
    (["--param", "k_sf", "--start", "1"], "--start/--stop/--num"),
    (["--num", "0", "--start", "0", "--stop", "1"], "--num"),
    (["--set", "m_s=-1"], "m_s"),
    (["--set", "m_s=nan"], "m_s"),
    (["--set", "k_sf=soft"], "k_sf"),
    (["--set", "mass=1"], "--set"),
    (["--set", "m_s"], "--set"),
    (["--f", "0"], "f"),
    (["--A", "abc"], "A"),
    (["--steps-per-period", "8"], "steps_per_period"),
    (["--periods", "0"], "--periods"),
    (["--threads", "-1"], "--threads"),
    (["--kinematics", "exact"], "--kinematics"),
    (["--model", "/nonexistent/fullcar.xml"], "model"),
])
def test_bad_input_is_one_line_on_stderr(argv, names, capsys, tmp_path):
    code = run_cli(argv + ["--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "error" in err and names in err
    assert "Traceback" not in err
    assert not (tmp_path / "x").exists()


def test_the_real_command_fails_without_traceback(tmp_path):
    env = {**os.environ, "FULLCAR_NO_PROGRESS": "1"}
    for argv in (["--keep", "400"], ["--frequency", "3"]):
        proc = subprocess.run([sys.executable, "-m", "fullcar_mj.bifurcate", *argv, "--out", str(tmp_path)],
                              capture_output=True, text=True, env=env, timeout=120)
        assert proc.returncode == 2
        assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr, proc.stderr


def test_rrd_output_holds_the_diagram_and_passes_rerun_verify(tmp_path):
    from pathlib import Path

    from analysis.recording import load_points, read_meta

    rrd = tmp_path / "bif.rrd"
    out = tmp_path / "bif"
    assert run_cli(["--values", "0,180", "--periods", "4", "--keep", "2", "--out", str(out), "--rrd", str(rrd)]) == 0
    data = np.load(out / "bifurcation.npz")
    points = load_points(rrd, "/bifurcation")
    assert sorted(points) == sorted(fc.COORDINATES)
    np.testing.assert_allclose(np.sort(points["z_s"][:, 1]), np.sort(data["q"][:, :, 0].ravel()), rtol=1e-6)
    assert read_meta(rrd)["param"] == "alpha"
    rerun = Path(sys.executable).parent / "rerun"
    proc = subprocess.run([str(rerun), "rrd", "verify", str(rrd)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr[-2000:]


def test_an_interrupted_run_keeps_the_finished_blocks(tmp_path, monkeypatch, capsys):
    """Ctrl-C during the second block: the first block's values are on disk, marked incomplete."""
    real = bifurcate.strobe
    calls = []

    def interrupted(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(bifurcate, "strobe", interrupted)
    out = tmp_path / "bif"
    values = ",".join(str(v) for v in range(20))  # blocks of 16 values
    assert run_cli(["--values", values, "--periods", "3", "--keep", "2", "--out", str(out)]) == 130
    assert "interrupted" in capsys.readouterr().err
    data = np.load(out / "bifurcation.npz")
    meta = json.loads(str(data["meta"]))
    assert meta["complete"] is False and meta["finished"] == 16
    assert data["done"].tolist() == [True] * 16 + [False] * 4
    assert np.isfinite(data["q"][:16]).all() and np.isnan(data["q"][16:]).all()
    assert not (out / "bifurcation.png").exists()
