"""Lyapunov exponents of the full car (fullcar_mj.lyap, python -m fullcar_mj.lyapunov, bifurcate --lyapunov).

Reference values measured with this code (docs/lyapunov.md, "Results"):
  alpha = 58 deg, f = 3.2 Hz, 200 s transient + 1500 s: lambda1 = 0.136 +- 0.004 1/s (MuJoCo Benettin)
  alpha = 180 deg: a stable period-1 response, lambda1 = -0.62 1/s.
Tolerances are stated at each assertion.
"""

import json
import subprocess
import sys

import numpy as np
import pytest

import fullcar_mj as fc
from analysis import exponents as alyap
from fullcar_mj import engine
from fullcar_mj.studies import exponents as lyap
from fullcar_mj.reproduction.paper import WOLF_BITS as PAPER_WOLF_BITS
from fullcar_mj.reference import OdeTangent

P = fc.Params()
CHAOTIC, PERIODIC = fc.Road(alpha=58.0), fc.Road(alpha=180.0)


def _settled(road, periods=100):
    pm = engine.period_map(P, road)
    X = np.zeros((1, 14))
    for _ in range(periods):
        X = pm(X)
    return X[0], pm.time


@pytest.fixture(scope="module")
def on_attractor():
    return {a: _settled(r) for a, r in ((58, CHAOTIC), (180, PERIODIC))}


def test_period_map_is_one_forcing_period_of_mujoco_at_absolute_time():
    pm = engine.period_map(P, CHAOTIC)
    X = np.zeros((2, 14))
    for _ in range(10):
        X = pm(X)
    assert pm.time == pytest.approx(10 * CHAOTIC.period, rel=1e-15)
    tr = fc.simulate(P, CHAOTIC, periods=10)
    # simulate accumulates time step by step, the map restarts at k T: equal to round-off
    np.testing.assert_allclose(X[0], tr.state[-1], rtol=0, atol=1e-10)
    np.testing.assert_array_equal(X[0], X[1])  # identical rows give identical results
    # starting at t0 = 5 T continues the same trajectory (road phase from absolute time)
    mid = fc.simulate(P, CHAOTIC, periods=5).state[-1]
    pm2 = engine.period_map(P, CHAOTIC, t0=5 * CHAOTIC.period)
    Y = mid[None]
    for _ in range(5):
        Y = pm2(Y)
    np.testing.assert_allclose(Y[0], tr.state[-1], rtol=0, atol=1e-10)


@pytest.mark.parametrize("alpha", [58, 180])
def test_mujoco_fd_tangent_map_agrees_with_the_ode_variational_rk4(on_attractor, alpha):
    """Same RK4 map in two independent implementations: states agree to round-off (measured 6e-14),
    the FD Jacobian agrees with the exact derivative of the RK4 map to FD accuracy (measured
    <= 3.4e-8 of max|J| over 15 periods; a difference straddling a damper switch is O(eps))."""
    x, t0 = on_attractor[alpha]
    road = fc.Road(alpha=float(alpha))
    mt, ot = engine.MujocoTangent(P, road, t0=t0), OdeTangent(P, road, t0=t0)
    for _ in range(3):
        y1, J1 = mt(x)
        y2, J2 = ot(x)
        assert np.abs(y1 - y2).max() < 1e-11
        assert np.abs(J1 - J2).max() < 1e-6 * np.abs(J2).max()
        x = y1
    assert mt.map.time == pytest.approx(ot.time)


@pytest.mark.parametrize("alpha,periods", [(180, 40), (58, 30)])
def test_qr_spectra_of_mujoco_and_ode_agree_on_the_same_trajectory(on_attractor, alpha, periods):
    """Short QR runs from the same attractor state: over this length the two integrations stay
    together (6e-14 per period, growing like exp(lambda1 t) < 1e3), so the whole spectra agree
    much more closely than their statistical error; tolerance 1e-5 1/s (FD error ~1e-8 relative)."""
    x, t0 = on_attractor[alpha]
    road = fc.Road(alpha=float(alpha))
    s1 = alyap.lyapunovspectrum(engine.MujocoTangent(P, road, t0=t0), x, road.period, periods, n_segments=2)
    s2 = alyap.lyapunovspectrum(OdeTangent(P, road, t0=t0), x, road.period, periods, n_segments=2)
    assert s1.ok and s2.ok
    np.testing.assert_allclose(s1.exponents, s2.exponents, rtol=0, atol=1e-5)
    # phase-volume contraction: every exponent finite, the sum strongly negative (damping)
    assert s1.sum < -50
    if alpha == 180:
        assert s1.exponents[0] < -0.3  # stable periodic response


def test_lambda1_is_negative_at_the_periodic_point_and_positive_at_58(on_attractor):
    """alpha = 180: a stable period-1 orbit, whose lambda1 is known exactly from its Floquet
    multipliers, f ln max|mu| (the eigenvalues of the monodromy matrix, here the FD Jacobian of
    the period map at the settled state: -0.621 1/s); Benettin's estimate over 60 s agrees within
    4 of its standard errors. alpha = 58 over 100 s after a 30 s transient: 0.17 +- 0.05 (long-run
    value 0.136 +- 0.004): positive, chaos."""
    x, t0 = on_attractor[180]
    y, M = engine.MujocoTangent(P, PERIODIC, t0=t0)(x)
    assert np.abs(y - x).max() < 1e-7  # 100 periods from rest: on the orbit
    floquet = PERIODIC.f * np.log(np.abs(np.linalg.eigvals(M)).max())
    assert floquet < -0.3
    per = lyap.lambda1(P, PERIODIC, transient=20, duration=60)
    assert per.ok and per.lambda1 + 4 * per.stderr < 0
    assert abs(per.lambda1 - floquet) < 4 * per.stderr, (per.lambda1, per.stderr, floquet)
    cha = lyap.lambda1(P, CHAOTIC, transient=30, duration=100)
    assert cha.ok and cha.lambda1 > 0.03
    assert cha.lambda1_bits == pytest.approx(cha.lambda1 / np.log(2))


def test_lockstep_many_equals_analysis_lyapunov_per_point():
    roads = [fc.Road(alpha=a) for a in (58.0, 180.0)]
    many = lyap.lambda1_many(P, roads, transient=10, periods=40, keep=5)
    for i, r in enumerate(roads):
        one = alyap.lyapunov(engine.period_map(P, r), np.zeros(14), r.period, 40, transient=10)
        assert many.lambda1[i] == pytest.approx(one.lambda1, abs=1e-12)
        assert many.stderr[i] == pytest.approx(one.stderr, abs=1e-12)
    assert many.states.shape == (2, 5, 14) and np.all(np.isfinite(many.states))
    assert many.ok.all()


def test_degenerate_input_gives_clear_errors():
    with pytest.raises(fc.ParameterError, match="duration"):
        lyap.lambda1(P, CHAOTIC, transient=0, duration=0)
    with pytest.raises(fc.ParameterError, match="forcing periods"):
        lyap.lambda1(P, CHAOTIC, transient=0, duration=1.0)  # 3 periods < 20 for 10 segments
    with pytest.raises(fc.ParameterError, match="transient"):
        lyap.lambda1(P, CHAOTIC, transient=-1, duration=100)
    with pytest.raises(fc.ParameterError, match="engine"):
        lyap.lambda1(P, CHAOTIC, transient=0, duration=10, engine="euler")
    with pytest.raises(fc.ParameterError, match="eps"):
        engine.MujocoTangent(P, CHAOTIC, eps=0.0)
    pm = engine.period_map(P, CHAOTIC)
    with pytest.raises(fc.ParameterError, match=r"\(k, 14\)"):
        pm(np.zeros(14))
    with pytest.raises(fc.ParameterError, match="finite"):
        pm(np.full((2, 14), np.nan))
    # a run that blows up (cubic tire from 0.5 m, as in test_model) raises DivergenceError
    X = np.zeros((2, 14))
    X[:, 3] = 0.5
    blow = engine.period_map(fc.Params(n_tf=3.0), CHAOTIC)
    with pytest.raises(fc.DivergenceError, match="n_tf"):
        for _ in range(20):
            X = blow(X)
    res = lyap.lambda1_many(P, [CHAOTIC, CHAOTIC], transient=0, periods=20,
                            q0=np.array([[0.0] * 7, [np.nan] * 7]))
    assert np.isfinite(res.lambda1[0]) and np.isnan(res.lambda1[1]) and res.reason[1]


def _cli(module, *args, cwd):
    env = {"FULLCAR_NO_PROGRESS": "1", "PATH": "/usr/bin:/bin"}
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, cwd=cwd,
                          env=env, timeout=300)


def test_cli_one_point_writes_the_documented_keys(tmp_path):
    out = tmp_path / "one"
    r = _cli("fullcar_mj.lyapunov", "--transient", "5", "--duration", "10", "--wolf", "--spectrum",
             "--out", str(out), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "lambda1 =" in r.stdout and "bits/s" in r.stdout
    d = json.loads((out / "lyapunov.json").read_text())
    for key in ("lambda1", "lambda1_bits", "lambda1_err", "wolf", "spectrum", "meta"):
        assert key in d
    assert d["lambda1_bits"] == pytest.approx(d["lambda1"] / np.log(2))
    assert set(d["wolf"]) == set(fc.COORDINATES)
    assert all(d["wolf"][k]["paper_bits"] == PAPER_WOLF_BITS[k] for k in fc.COORDINATES)
    assert len(d["spectrum"]["exponents"]) == 14
    assert d["meta"]["road"]["alpha"] == 58.0 and d["meta"]["params"]["m_s"] == 1500.0
    assert "fullcar_mj.lyapunov" in d["meta"]["command"] and "mujoco" in d["meta"]["versions"]
    assert (out / "lyapunov.png").stat().st_size > 0


def test_cli_sweep_and_errors(tmp_path):
    out = tmp_path / "sweep"
    r = _cli("fullcar_mj.lyapunov", "--param", "alpha", "--values", "58,180", "--transient", "5",
             "--duration", "10", "--out", str(out), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    d = np.load(out / "lyapunov_alpha.npz")
    assert list(d["values"]) == [58.0, 180.0]
    assert d["lambda1"].shape == d["lambda1_err"].shape == d["label"].shape == (2,)
    assert d["lambda1"][1] < 0 and d["label"][1] == "periodic"
    assert (out / "lyapunov_alpha.png").stat().st_size > 0
    for bad, word in ((["--duration", "0"], "--duration"), (["--transient", "-3"], "--transient"),
                      (["--duration", "2"], "forcing periods"), (["--d0", "1"], "--d0"),
                      (["--alpha", "x"], "alpha"), (["--param", "alpha", "--values", "1", "--wolf"], "--wolf")):
        r = _cli("fullcar_mj.lyapunov", *bad, "--out", str(tmp_path / "x"), cwd=tmp_path)
        assert r.returncode == 2, (bad, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and "error" in lines[0] and word in lines[0], (bad, r.stderr)


def test_bifurcate_lyapunov_writes_labels(tmp_path):
    out = tmp_path / "bif"
    r = _cli("fullcar_mj.bifurcate", "--values", "58,100,180", "--periods", "100", "--keep", "60",
             "--lyapunov", "--lyapunov-periods", "40", "--out", str(out), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    d = np.load(out / "bifurcation.npz")
    for key in ("lambda1", "lambda1_err", "label", "period"):
        assert d[key].shape == (3,)
    assert set(d["label"]) <= {"periodic", "quasi-periodic", "chaotic", "divergent"}
    assert d["label"][2] == "periodic" and d["period"][2] == 1 and d["lambda1"][2] < 0
    assert "lyapunov" in json.loads(str(d["meta"]))


# ------------------------------------------------------------------------------------------------
# long runs (make test-slow)
# ------------------------------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("alpha", [58.0, 180.0])
def test_slow_qr_spectra_mujoco_vs_ode_statistically(alpha):
    """Independent long QR runs from rest (200 s transient, 300 s accumulated): the chaotic
    trajectories decorrelate, so the top exponents must agree within 4 combined standard errors
    (plus 0.01 1/s for the O(1/t) finite-time bias); at alpha = 180 both are -0.62 to 1e-4."""
    road = fc.Road(alpha=alpha)
    s1 = lyap.spectrum(P, road, transient=200, duration=300, engine="mujoco", k=3)
    s2 = lyap.spectrum(P, road, transient=200, duration=300, engine="ode", k=3)
    err = np.hypot(s1.stderr[0], s2.stderr[0])
    assert abs(s1.exponents[0] - s2.exponents[0]) < 4 * err + 0.01
    if alpha == 180.0:
        assert s1.exponents[0] == pytest.approx(s2.exponents[0], abs=1e-4) and s1.exponents[0] < -0.3
    else:
        assert s1.exponents[0] > 0.05


@pytest.mark.slow
def test_slow_lambda1_mujoco_benettin_vs_ode_qr_at_58():
    """The paper's window (200 s transient, 1500 s): MuJoCo Benettin vs ODE variational QR
    within 4 combined standard errors (measured 0.136 +- 0.004 and the ODE value in
    docs/lyapunov.md)."""
    a = lyap.lambda1(P, CHAOTIC, transient=200, duration=1500)
    b = lyap.lambda1(P, CHAOTIC, transient=200, duration=1500, engine="ode")
    assert a.ok and b.ok
    assert abs(a.lambda1 - b.lambda1) < 4 * np.hypot(a.stderr, b.stderr[0])
    assert a.lambda1 > 0.08
