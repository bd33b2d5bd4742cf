"""python -m fullcar_mj.sweep: phase continuity, bit-exact resume, the linear car against its
analytic frequency response, the command line end to end, and bad input."""

import csv
import json

import numpy as np
import pytest

from fullcar_mj import sweep
from fullcar_mj.engine import stepped_sine
from fullcar_mj.shell import cli
from fullcar_mj.reproduction import paper, statuses
from fullcar_mj.model import COORDINATES, Params, Road, public_from_qpos
from fullcar_mj.reference import ode
from interrupt import Interrupt

TINY = ["--fmin", "5.0", "--fmax", "5.2", "--df", "0.1", "--dwell", "1.5"]


def run_cli(argv):
    return cli.run(sweep.main, argv)


def load(path):
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


# ------------------------------------------------------------------------------------------------
# phase continuity


def test_road_phase_is_continuous_across_frequency_steps():
    # a dwell of 1.37 s is not a whole number of periods, so psi0 changes from step to step
    s = stepped_sine.SweepSettings(fmin=5.0, fmax=5.3, df=0.1, dwell=1.37, dt=1e-3, settle=0,
                            road=Road(psi0=0.3))
    ck = stepped_sine.run_sweep(s)
    res, state = ck.result, ck.state
    assert res.complete
    for d in range(2):
        psi0 = res.psi0[d]
        assert psi0[0] == 0.3 and np.ptp(psi0) > 0.5  # the phases really move
        for k in range(res.n - 1):
            before = Road(f=res.f[d, k], psi0=psi0[k]).heights(res.t_end[d, k])
            after = Road(f=res.f[d, k + 1], psi0=psi0[k + 1]).heights(0.0)
            np.testing.assert_allclose(after, before, rtol=0, atol=1e-13)
            # and MuJoCo's clock ran the whole dwell: N steps of this step's dt
            assert abs(res.t_end[d, k] - s.nstep * res.dt[d, k]) < 1e-9
    # MuJoCo saw exactly that road: an independent RK4 (fullcar_mj.ode) through the same dwells,
    # each from t = 0 with its psi0, ends in the same state and finds the same amplitudes
    for d in range(2):
        q, v = np.zeros(7), np.zeros(7)
        for k in range(res.n):
            tr = ode.rk4(Params(), Road(f=res.f[d, k], psi0=res.psi0[d, k]), dt=res.dt[d, k], nstep=s.nstep,
                         q0=q, qdot0=v)
            q, v = tr.q[-1], tr.qdot[-1]
            np.testing.assert_allclose(np.abs(tr.q[s.nstep - s.half + 1:]).max(axis=0), res.amp[d, k],
                                       rtol=1e-8, atol=1e-12)
        qpos, qvel = state[d, 1:8], state[d, 8:15]  # mjSTATE_INTEGRATION rows: time, qpos, qvel, ...
        np.testing.assert_allclose(public_from_qpos(qpos), q, rtol=1e-8, atol=1e-11)
        np.testing.assert_allclose(public_from_qpos(qvel), v, rtol=1e-8, atol=1e-10)


def test_strobe_instants_fall_on_steps():
    s = stepped_sine.SweepSettings(fmin=2.5, fmax=6.0, df=0.01, dwell=20.0, dt=1e-3)
    f = s.frequencies
    assert f[0] == 2.5 and f[-1] == 6.0 and f.size == 351 and f[101] == 3.51
    nper = s.steps_per_period(f)
    np.testing.assert_allclose(nper * s.timesteps(f) * f, 1.0, rtol=1e-14)
    assert np.all(np.abs(s.timesteps(f) / 1e-3 - 1) < 0.01)
    assert np.all(s.strobe_counts(f) >= 24)


# ------------------------------------------------------------------------------------------------
# resume


def _arrays(npz):
    return {k: v for k, v in load(npz).items() if k != "meta"}


def test_resume_equals_an_uninterrupted_run_bit_for_bit(tmp_path):
    # 5.1-5.3 Hz is in the beat band, where any difference would grow
    grid = ["--fmin", "5.1", "--fmax", "5.3", "--df", "0.04", "--dwell", "1.5", "--checkpoint-every", "2"]
    assert run_cli(grid + ["--out", str(tmp_path / "full")]) == 0
    part = tmp_path / "part"
    assert run_cli(grid + ["--out", str(part), "--stop-after", "3"]) == 0
    ck = load(part / stepped_sine.CHECKPOINT_FILE)
    assert int(ck["done"]) == 3 and json.loads(str(ck["meta"]))["complete"] is False
    assert not (part / "jumps.csv").exists() and (part / "sweep.npz").exists()
    assert run_cli(grid + ["--out", str(part), "--resume", "--threads", "1"]) == 0
    a, b = _arrays(tmp_path / "full" / "sweep.npz"), _arrays(part / "sweep.npz")
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    for name in ("jumps.csv", "regions.csv", "comparison.csv"):
        assert (tmp_path / "full" / name).read_text() == (part / name).read_text()
    assert np.isfinite(a["amp"]).all() and (a["period"] != 1).any()


def test_ctrl_c_keeps_finished_dwells_and_resume_continues_exactly(tmp_path, monkeypatch):
    grid = ["--fmin", "5.1", "--fmax", "5.3", "--df", "0.05", "--dwell", "1.5", "--checkpoint-every", "10"]
    out = tmp_path / "run"
    with monkeypatch.context() as mp:
        # one thread (the up sweep, then the down sweep), so that the Ctrl-C lands at a known point:
        # the whole up sweep (the settling dwell and 5 dwells of 1500 steps), the down sweep's
        # settling dwell and 2 of its dwells, then into the third
        mp.setattr(cli, "progress", Interrupt(6 * 1500 + 3 * 1500 + 1))
        assert run_cli(grid + ["--threads", "1", "--out", str(out)]) == 130
    ck = load(out / stepped_sine.CHECKPOINT_FILE)
    assert int(ck["done"]) == 2 and ck["progress"].tolist() == [6, 3]
    partial = load(out / "sweep.npz")
    assert np.isfinite(partial["amp"][0]).all() and np.isfinite(partial["amp"][1, :2]).all()
    assert np.isnan(partial["amp"][1, 2:]).all()
    assert run_cli(grid + ["--out", str(out), "--resume"]) == 0
    assert run_cli(grid + ["--out", str(tmp_path / "ref")]) == 0
    a, b = _arrays(out / "sweep.npz"), _arrays(tmp_path / "ref" / "sweep.npz")
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_the_directions_run_independently_and_resume_bit_for_bit_from_uneven_progress():
    # 4.800-4.805 Hz, 50 s dwells, near the up sweep's jump at 4.82 Hz: both sweeps' dwells at
    # 4.801 (up) and 4.804 Hz (down) settle early, the down sweep's much sooner, so (on a thread
    # of its own) it starts its next dwell ~12000 steps ahead of the up sweep
    s = stepped_sine.SweepSettings(fmin=4.8, fmax=4.805, df=0.001, dwell=50.0, dt=1e-3)
    ref = stepped_sine.run_sweep(s).result
    assert ref.stopped[0, 1] > ref.stopped[1, 1] + 10_000 and ref.stopped[0, 2] == ref.stopped[1, 2] == s.nstep
    saved = []
    with pytest.raises(KeyboardInterrupt):
        # one thread runs the up sweep, then the down sweep, so the Ctrl-C lands at a known point:
        # steps reported (a skipped remainder counts) are 50000 a dwell, and at 170000 the up
        # sweep is in its third recorded dwell while the down sweep has not started
        stepped_sine.run_sweep(s, threads=1, progress=Interrupt(170_000).update, checkpoint=saved.append)
    ck = saved[-1]
    assert ck.progress.tolist() == [1 + 2, 0] and ck.result.done == 0  # the settling dwell + 2, and none
    resumed = stepped_sine.run_sweep(s, resume=ck).result  # both directions on their own threads again
    for k, v in ref.arrays().items():
        np.testing.assert_array_equal(getattr(resumed, k), v, err_msg=k)
    # on two threads the point a Ctrl-C lands on depends on the threads' pace; wherever it is, the
    # checkpoint holds whole dwells of each direction and the resumed run is the same bit for bit
    saved = []
    with pytest.raises(KeyboardInterrupt):
        stepped_sine.run_sweep(s, progress=Interrupt(170_000).update, checkpoint=saved.append)
    ck = saved[-1]
    assert 1 <= ck.progress.sum() <= 170_000 // s.nstep and ck.result.done == max(0, ck.progress.min() - s.settle)
    for d in range(2):
        rows = max(0, ck.progress[d] - s.settle)
        assert np.isfinite(ck.result.amp[d, :rows]).all() and np.isnan(ck.result.amp[d, rows:]).all()
    resumed = stepped_sine.run_sweep(s, resume=ck).result
    for k, v in ref.arrays().items():
        np.testing.assert_array_equal(getattr(resumed, k), v, err_msg=k)


# ------------------------------------------------------------------------------------------------
# the linear car


def linear_amplitudes(params: Params, road: Road, f) -> np.ndarray:
    """|X_j(i omega)| (len(f), 7) of M q'' + C q' + K q = sum_k (K_t,k + i omega c_t) r_k e_k with
    r_k = A e^{i(omega t + phase_k)}: the steady response of the car linearized at rest."""
    c = ode.constants(params)
    J = ode.jacobian(0.0, np.zeros(14), c, Road(A=0.0))
    M = np.diag(c.M)
    K, C = -M @ J[7:, :7], -M @ J[7:, 7:]
    out = []
    for fi in np.atleast_1d(f):
        w = 2 * np.pi * fi
        u = np.zeros(7, complex)
        u[3:] = (c.Kt + 1j * w * c.c_t) * road.A * np.exp(1j * road.phases())
        out.append(np.abs(np.linalg.solve(K - w * w * M + 1j * w * C, u)))
    return np.array(out)


def test_linear_car_sweep_equals_its_analytic_frequency_response():
    # n = 1 and c_up = c_down make the force laws linear; a small road keeps sin(phi) ~ phi
    params = Params(n_sf=1.0, n_sr=1.0, n_tf=1.0, n_tr=1.0, c_down=1000.0)
    road = Road(A=0.002)
    # 24 s dwells: the slowest mode decays as exp(-0.92 t), so the 12 s first half leaves ~2e-5 of
    # the step change; a peak sampled every step (>= 125 per period) is low by <= (pi/125)^2/2 = 3.2e-4
    s = stepped_sine.SweepSettings(fmin=0.8, fmax=8.0, df=1.2, dwell=24.0, dt=1e-3, params=params, road=road)
    res = stepped_sine.run_sweep(s).result
    for d in range(2):
        want = linear_amplitudes(params, road, res.f[d])  # measured: within 7e-5 (max|x|), 3e-4 (max x)
        np.testing.assert_allclose(res.amp[d], want, rtol=4e-4)
        np.testing.assert_allclose(res.xmax[d], want, rtol=4e-4)
        np.testing.assert_allclose(-res.xmin[d], want, rtol=4e-4)
        assert np.all(res.period[d] == 1)
        assert np.all(res.spread[d] < 1e-4 * want)
    # the two directions pass through the same frequencies and land on the same steady state
    np.testing.assert_allclose(res.amp[0], res.amp[1][::-1], rtol=5e-4)  # peak sampling: different phases


# ------------------------------------------------------------------------------------------------
# command line


def test_cli_end_to_end_on_a_tiny_grid(tmp_path, capsys):
    out = tmp_path / "sweep"
    assert run_cli(TINY + ["--alpha", "60", "--out", str(out)]) == 0
    stdout = capsys.readouterr().out
    assert "features the paper does not report" in stdout and "comparison.csv" in stdout
    for name in ("sweep.npz", "sweep.png", "jumps.csv", "regions.csv", "comparison.csv"):
        assert (out / name).is_file(), name
    assert not (out / stepped_sine.CHECKPOINT_FILE).exists()  # removed once the sweep is whole
    z = load(out / "sweep.npz")
    meta = json.loads(str(z["meta"]))
    assert meta["complete"] is True and meta["settings"]["road"]["alpha"] == 60.0
    assert meta["settings"]["df"] == 0.1 and "fullcar_mj.sweep" in meta["command"]
    assert z["f"].tolist() == [[5.0, 5.1, 5.2], [5.2, 5.1, 5.0]]
    for k in ("amp", "xmin", "xmax", "spread", "period"):
        assert z[k].shape == (2, 3, 7), k
    assert z["coordinates"].tolist() == list(COORDINATES) and z["directions"].tolist() == ["up", "down"]
    assert np.all(z["xmin"] <= z["xmax"]) and np.all(z["amp"] >= np.maximum(z["xmax"], -z["xmin"]) - 1e-15)
    with open(out / "jumps.csv") as f:
        assert next(csv.reader(f)) == ["direction", "coordinate", "f_before", "f_after", "amp_before", "amp_after"]
    with open(out / "regions.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["direction", "coordinate", "f_lo", "f_hi", "kind"]
    assert all(r[0] in ("up", "down") and r[1] in COORDINATES for r in rows[1:])
    with open(out / "comparison.csv") as f:
        rows = list(csv.DictReader(f))
    assert len([r for r in rows if r["paper_hz"]]) == len(paper.FEATURES)
    # the report's vocabulary (reproduction.statuses), and the summary line counts it in the report's words
    assert {r["status"] for r in rows} <= {"agrees", "close", "missing", "outside", "extra"}
    assert set(statuses.SWEEP_STATUSES) == {"agrees", "close", "missing", "outside", "extra"}
    said = statuses.summary(r["status"] for r in rows if r["paper_hz"])
    assert said and f"the paper's {len(paper.FEATURES)} features: {said};" in stdout
    png = (out / "sweep.png").read_bytes()
    assert png.startswith(b"\x89PNG") and b"fullcar_mj.sweep" in png


def test_paper_preset_settings():
    args = sweep.build_parser().parse_args(["--preset", "paper"])
    s = sweep.settings_from_args(args)
    assert (s.fmin, s.fmax, s.df, s.dwell, s.dt) == (0.01, 10.0, 0.001, 50.0, 1e-3)
    assert (s.road.A, s.road.alpha, s.road.beta) == (0.06, 58.0, 9.0)
    assert s.frequencies.size == 9991 and s.nstep == 50_000
    # below ~0.16 Hz the second half of a 50 s dwell holds fewer than 4 periods: not assessed
    counts = s.strobe_counts(s.frequencies)
    assert counts[0] == 0 and counts[-1] == 250
    args = sweep.build_parser().parse_args(["--preset", "paper", "--fmin", "3", "--alpha", "40"])
    s = sweep.settings_from_args(args)
    assert s.fmin == 3.0 and s.road.alpha == 40.0


@pytest.mark.parametrize("argv, names", [
    (["--fmin", "5", "--fmax", "5"], "--fmin/--fmax"),
    (["--fmin", "6", "--fmax", "5"], "--fmin/--fmax"),
    (["--df", "0"], "--df"),
    (["--df", "-0.01"], "--df"),
    (["--df", "10"], "--df"),
    (["--df", "x"], "--df"),
    (["--dwell", "0.5"], "--dwell"),
    (["--dwell", "nan"], "--dwell"),
    (["--dt", "0.01"], "--dt"),
    (["--fmax", "200"], "--fmax"),
    (["--preset", "fast"], "--preset"),
    (["--f", "3"], "--f"),
    (["--steps-per-period", "128"], "--steps-per-period"),
    (["--checkpoint-every", "0"], "--checkpoint-every"),
    (["--settle", "-1"], "--settle"),
    (["--set", "n_sf=0.5"], "n_sf"),
    (["--resume"], "--resume"),
])
def test_bad_input_is_one_line_on_stderr(argv, names, capsys, tmp_path):
    code = run_cli(argv + ["--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "error" in err and names in err, err
    assert "Traceback" not in err
    assert not (tmp_path / "x" / "sweep.npz").exists()


@pytest.mark.parametrize("change, key", [
    (["--df", "0.05"], "df"),
    (["--alpha", "30"], "road.alpha"),
    (["--set", "c_t=20"], "params.c_t"),
    (["--dwell", "1.6"], "dwell"),
])
def test_resume_refuses_other_settings(change, key, capsys, tmp_path):
    out = ["--out", str(tmp_path / "x")]
    assert run_cli(TINY + out + ["--stop-after", "1"]) == 0
    capsys.readouterr()
    assert run_cli(TINY + change + out + ["--resume"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--resume" in err and f"{key} was" in err, err


def test_resume_of_a_finished_sweep_says_so_and_keeps_the_outputs(tmp_path, capsys):
    out = ["--out", str(tmp_path / "x")]
    assert run_cli(TINY + out) == 0
    before = (tmp_path / "x" / "sweep.npz").read_bytes()
    capsys.readouterr()
    assert run_cli(TINY + out + ["--resume"]) == 0
    assert "complete" in capsys.readouterr().out
    assert (tmp_path / "x" / "sweep.npz").read_bytes() == before
    # other settings: no checkpoint to resume, one line naming --resume
    assert run_cli(TINY + out + ["--resume", "--dwell", "2"]) == 2


# ------------------------------------------------------------------------------------------------
# the paper's jumps (slow)


@pytest.mark.slow
def test_paper_jumps_on_a_coarse_grid():
    """Fig. 3's main jumps on a coarse quick grid (0.02 Hz, 10 s per step): z_s up at 3.51 and
    3.91 Hz, theta and z_fl down at 3.55 Hz, z_s down at 4.76 and 2.92 Hz (docs/sweep.md)."""
    s = stepped_sine.SweepSettings(fmin=2.8, fmax=4.9, df=0.02, dwell=10.0, dt=1e-3)
    res = stepped_sine.run_sweep(s).result

    def near(d, c, f0, tol=0.1):
        return [j for j in res.jumps(d, c) if abs(j.f_mid - f0) <= tol]

    assert near("up", "z_s", 3.51) and near("up", "z_s", 3.91)
    assert near("down", "theta", 3.55) and near("down", "z_fl", 3.55)
    assert near("down", "z_s", 4.76) and near("down", "z_s", 2.92)
    regions = [r for r in res.regions("down", "z_s") if r.kind == "irregular"]
    assert any(r.f_lo <= 3.0 and r.f_hi >= 3.25 for r in regions)  # the paper's 2.92-3.34
    assert not any(r.f_lo <= 3.2 <= r.f_hi for r in res.regions("up", "z_s"))
