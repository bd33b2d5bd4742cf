"""A simulation that blows up is reported, never returned as a result (issue: reliability, item 1).

MuJoCo flags a bad acceleration/position/velocity with mjWarningStat (last DOF index, count) and
stops stepping that simulation. Divergence in DOF 0 (heave) leaves the "last index" at 0, so only
the count may be read; and the frozen clock must never pass for a finished run. The cases below
blow up heave (m_s = 1e-3 kg, DOF 0), roll (I_phi = 1e-4, a rotational DOF) and pitch.
"""

import json

import numpy as np
import pytest

import fullcar_mj as fc
from fullcar_mj import bifurcate, engine, sweep
from fullcar_mj.engine import stepped_sine
from fullcar_mj.shell import cli
from fullcar_mj.studies import exponents as lyap

HEAVE = fc.Params(m_s=1e-3)  # MuJoCo: "Nan, Inf or huge value in QACC at DOF 0" in the first step
ROLL = fc.Params(I_phi=1e-4)  # a rotational DOF (roll, MuJoCo DOF 2)
PITCH = fc.Params(I_phi=1e-2, I_th=1e-2)  # pitch, MuJoCo DOF 1
BLOW_UPS = {"heave (DOF 0)": HEAVE, "roll": ROLL, "pitch": PITCH}


@pytest.mark.parametrize("params", BLOW_UPS.values(), ids=BLOW_UPS.keys())
def test_simulate_raises(params):
    with pytest.raises(fc.DivergenceError) as e:
        fc.simulate(params, fc.Road(), periods=2)
    # the error names the run's values (vehicle and road) and a time inside the run asked for
    road = {f"road.{k}": v for k, v in fc.Road().asdict().items()}
    assert e.value.values == {**params.asdict(), **road}
    assert 0 < e.value.time <= 2 * fc.Road().period


@pytest.mark.parametrize("params", BLOW_UPS.values(), ids=BLOW_UPS.keys())
def test_strobe_marks_the_bad_runs_and_keeps_the_good_ones(params):
    good = fc.Params()
    res = fc.strobe([good, params, good], fc.Road(), periods=6, keep=3)
    assert res.ok.tolist() == [True, False, True]
    assert np.isnan(res.q[1]).all() and np.isnan(res.t[1]).all()
    assert np.isfinite(res.q[[0, 2]]).all()
    ref = fc.strobe(good, fc.Road(), periods=6, keep=3)
    np.testing.assert_array_equal(res.q[0], ref.q[0])  # the good rows are unaffected
    # the strobe times are those asked for: t_k = k/f
    np.testing.assert_allclose(res.t[0], np.arange(4, 7) / 3.2, rtol=1e-12)
    assert "m_s" in res.reason[1] and res.reason[0] == ""


@pytest.mark.parametrize("params", BLOW_UPS.values(), ids=BLOW_UPS.keys())
def test_period_and_tangent_maps_raise(params):
    with pytest.raises(fc.DivergenceError):
        engine.period_map(params, fc.Road())(np.zeros((2, 14)))
    with pytest.raises(fc.DivergenceError):
        engine.MujocoTangent(params, fc.Road())(np.zeros(14))


@pytest.mark.parametrize("params", BLOW_UPS.values(), ids=BLOW_UPS.keys())
def test_lambda1_paths(params):
    with pytest.raises(fc.DivergenceError):
        lyap.lambda1(params, fc.Road(), transient=1, duration=10)
    many = lyap.lambda1_many([fc.Params(), params], fc.Road(), transient=2, periods=20, keep=2)
    assert np.isfinite(many.lambda1[0]) and np.isnan(many.lambda1[1])
    assert "diverged" in many.reason[1] and many.reason[0] == ""
    assert np.isnan(many.states[1]).all() and np.isfinite(many.states[0]).all()


@pytest.mark.parametrize("params", [HEAVE, ROLL], ids=["heave (DOF 0)", "roll"])
def test_sweep_raises(params):
    s = stepped_sine.SweepSettings(fmin=3.0, fmax=3.2, df=0.1, dwell=4.0, dt=1e-3, params=params, settle=0)
    with pytest.raises(fc.DivergenceError, match="diverged"):
        stepped_sine.run_sweep(s)


def test_bifurcate_reports_the_diverged_values_and_keeps_the_rest(tmp_path, capsys):
    out = tmp_path / "bif"
    assert cli.run(bifurcate.main, ["--param", "m_s", "--values", "1500,1e-3", "--periods", "20",
                                    "--keep", "5", "--out", str(out)]) == 0
    stdout = capsys.readouterr().out
    assert "1 diverged" in stdout and "m_s" in stdout
    with np.load(out / "bifurcation.npz") as z:
        assert z["diverged"].tolist() == [False, True]
        assert np.isfinite(z["q"][0]).all() and np.isnan(z["q"][1]).all()
        meta = json.loads(str(z["meta"]))
    assert meta["diverged_values"] == [1e-3] and "m_s" in meta["divergence_reasons"][0]


def test_bifurcate_lyapunov_labels_a_diverged_value_and_classifies_the_others(tmp_path):
    out = tmp_path / "bif"
    assert cli.run(bifurcate.main, ["--param", "m_s", "--values", "1500,1e-3", "--alpha", "180",
                                    "--periods", "40", "--keep", "20", "--lyapunov", "--lyapunov-periods", "20",
                                    "--out", str(out)]) == 0
    with np.load(out / "bifurcation.npz") as z:
        assert z["label"].tolist() == ["periodic", "divergent"]
        assert np.isfinite(z["lambda1"][0]) and np.isnan(z["lambda1"][1])


def test_sweep_cli_reports_divergence_in_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("FULLCAR_NO_PROGRESS", "1")
    argv = ["--fmin", "3.0", "--fmax", "3.2", "--df", "0.1", "--dwell", "4", "--set", "m_s=1e-3",
            "--out", str(tmp_path / "s")]
    assert cli.run(sweep.main, argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "diverged" in err and "m_s" in err


def test_lyapunov_scan_reports_the_diverged_value_and_keeps_the_rest(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("FULLCAR_NO_PROGRESS", "1")
    from fullcar_mj import lyapunov

    out = tmp_path / "l"
    assert cli.run(lyapunov.main, ["--param", "m_s", "--values", "1500,1e-3", "--alpha", "180", "--transient", "2",
                                   "--duration", "10", "--out", str(out)]) == 0
    assert "m_s = 0.001: diverged" in capsys.readouterr().out
    with np.load(out / "lyapunov_m_s.npz") as z:
        assert z["diverged"].tolist() == [False, True] and z["label"].tolist() == ["periodic", "divergent"]
        assert np.isfinite(z["lambda1"][0]) and np.isnan(z["lambda1"][1])
        assert "m_s" in json.loads(str(z["meta"]))["failed"]["0.001"]


@pytest.mark.parametrize("job", ["poincare", "timeresponse", "replay"])
def test_single_run_jobs_fail_in_one_line_naming_the_values(job, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("FULLCAR_NO_PROGRESS", "1")
    import importlib

    main = importlib.import_module(f"fullcar_mj.{job}").main
    where = ["--rrd", str(tmp_path / "r.rrd")] if job == "replay" else ["--out", str(tmp_path / "o")]
    assert cli.run(main, ["--set", "m_s=1e-3"] + where) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "diverged" in err and "'m_s': 0.001" in err
    assert list(tmp_path.iterdir()) == []  # nothing half-written, no folder left
