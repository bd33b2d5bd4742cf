"""Periodic orbits of the car continued in alpha (studies.orbits on engine.ParameterTangent), checked
against what the continuation does not compute itself: the analytic ODE's exact RK4 tangent map,
runs from rest that settle on the orbit, runs started on the orbit that leave it or not, and the
brute-force amplitude of a turn. The continuation job's outputs and errors on bad input.

One module-wide branch: alpha from 180 to 300 deg at f = 3.2 Hz (the orbit of Fig. 4's periodic
band, through its Neimark-Sacker point near 288 deg).
"""

import json
import subprocess
import sys

import numpy as np
import pytest

from analysis.continuation import NEIMARK_SACKER, shoot
from analysis.recording import BRANCHES, load_points
from fullcar_mj import continuation as job
from fullcar_mj.engine import ParameterTangent, orbit_amplitudes, simulate, strobe
from fullcar_mj.studies import orbits
from fullcar_mj.model import COORDINATES, Params, Road
from fullcar_mj.reference.tangent import OdeTangent

ROAD = Road(alpha=180.0)


@pytest.fixture(scope="module")
def branch():
    x0 = orbits.start_state(Params(), ROAD, settle=300)
    [br] = orbits.branches(Params(), ROAD, "alpha", 180.0, [300.0], x0, steps=orbits.Steps(3.0, 1e-5, 6.0, 200))
    assert br.ok and br.stop_reason == "p_stop" and br.values[-1] == 300.0, br.reason
    return br


def test_fd_multipliers_of_the_mujoco_map_agree_with_the_exact_ode_tangent_map():
    """At the alpha = 180 orbit the multipliers of the centred-FD MuJoCo monodromy and those of the
    analytic ODE's exact RK4 variational map (no shared force code) agree to 1e-6 (measured 9.5e-9),
    and the orbit found by Newton on MuJoCo is a fixed point of the ODE's period map to 1e-7."""
    tangent = ParameterTangent(Params(), ROAD, "alpha")
    fp = shoot(tangent, orbits.start_state(Params(), ROAD, settle=300), 180.0, tol=1e-10)
    assert fp.ok and fp.residual <= 1e-10 and fp.stable
    y, M = OdeTangent(Params(), ROAD)(fp.x)
    assert np.max(np.abs(y - fp.x)) < 1e-7
    mu_ode = np.linalg.eigvals(M)
    mu_ode = mu_ode[np.argsort(-np.abs(mu_ode))]
    assert np.max(np.abs(np.abs(mu_ode) - np.abs(fp.multipliers))) < 1e-6
    # and D_p P: the alpha derivative against a centred difference of the ODE map (tol 1e-5 relative)
    h = 1e-4
    yp, _ = OdeTangent(Params(), ROAD.replace(alpha=180.0 + h))(fp.x)
    ym, _ = OdeTangent(Params(), ROAD.replace(alpha=180.0 - h))(fp.x)
    assert np.max(np.abs((yp - ym) / (2 * h) - fp.jp)) < 1e-5 * np.max(np.abs(fp.jp))


def test_stable_branch_points_are_where_runs_from_rest_settle(branch):
    """Two stable points of the branch (alpha = 180 and the one nearest 240) against 400 periods
    from rest at the same alpha: the last strobe state is the branch's state to 1e-8."""
    for i in (0, int(np.argmin(np.abs(branch.values - 240.0)))):
        assert branch.stable[i]
        res = strobe(Params(), ROAD.replace(alpha=float(branch.values[i])), periods=400, keep=1, early_exit=False)
        x = np.concatenate([res.q[0, -1], res.qdot[0, -1]])
        assert np.max(np.abs(x - branch.x[i])) < 1e-8, (branch.values[i], np.max(np.abs(x - branch.x[i])))


def test_neimark_sacker_point_and_the_stability_flags_against_runs_started_on_the_orbit(branch):
    """One NS point between 280 and 295 deg (Fig. 4's band edge near 290), |mu| = 1 to 1e-6 and a
    torus frequency between 0.4 and 0.7 Hz; the branch is stable below it and unstable above it.
    Brute force: a run started 1e-7 off the orbit, for the n periods in which the largest |mu|
    would shrink or grow the deviation 1e3-fold, comes back (deviation x < 3e-2) at a stable point
    5 deg below the NS and leaves (x > 30) at an unstable point 5 deg above."""
    [ns] = [s for s in branch.special if s.kind == NEIMARK_SACKER]
    assert 280.0 < ns.value < 295.0 and abs(abs(ns.critical) - 1.0) < 1e-6 and 0.4 < ns.frequency < 0.7
    assert np.all(branch.stable[branch.values < ns.value - 1e-3])
    assert not np.any(branch.stable[branch.values > ns.value + 1e-3])
    for target, grows in ((ns.value - 5.0, False), (ns.value + 5.0, True)):
        i = int(np.argmin(np.abs(branch.values - target)))
        x = branch.x[i]
        rng = np.random.default_rng(1)
        d0 = 1e-7 * rng.standard_normal(14)
        mu = float(np.max(np.abs(branch.multipliers[i])))
        n = int(np.ceil(np.log(1e3) / abs(np.log(mu))))
        assert (mu > 1) == grows and n < 5000
        res = strobe(Params(), ROAD.replace(alpha=float(branch.values[i])), periods=n, keep=1,
                     q0=x[:7] + d0[:7], qdot0=x[7:] + d0[7:], early_exit=False)
        d = np.linalg.norm(np.concatenate([res.q[0, -1], res.qdot[0, -1]]) - x) / np.linalg.norm(d0)
        assert (d > 30) if grows else (d < 3e-2), (branch.values[i], mu, n, d)


def test_amplitudes_are_the_max_of_a_simulated_turn(branch):
    """engine.orbit_amplitudes (one batch over orbit turns) against the maximum |q| of the stable
    alpha = 180 orbit found from a run from rest, every RK4 step (tol 1e-8 m or rad)."""
    amp = orbit_amplitudes(Params(), ROAD, "alpha", branch.values[:1], branch.x[:1], [1])
    tr = simulate(Params(), ROAD, periods=400)
    spp = int(round(ROAD.period / tr.timestep))
    turn = np.abs(tr.q[-spp:]).max(axis=0)
    assert np.max(np.abs(amp[0] - turn)) < 1e-8


def test_job_writes_branch_table_and_figure_with_metadata(tmp_path):
    """A short alpha branch by the job: branch.npz with states, multipliers, stability and the
    metadata (parameters, command, tolerances), bifurcations.csv with the header, branch.png."""
    out = tmp_path / "c"
    rc = job.main(["--param", "alpha", "--start", "180", "--stop", "190", "--settle", "200",
                   "--ds", "2", "--ds-max", "5", "--out", str(out), "--rrd", str(tmp_path / "b.rrd")])
    assert rc == 0
    with np.load(out / "branch.npz") as z:
        meta = json.loads(str(z["meta"]))
        assert z["values"][0] == 180.0 and z["values"][-1] == 190.0 and z["x"].shape[1] == 14
        assert np.all(z["stable"]) and np.all(np.abs(z["multipliers"]).max(axis=1) < 1)
        assert z["amplitude"].shape == (len(z["values"]), 7) and np.all(z["amplitude"] > 0)
    assert meta["complete"] and meta["param"] == "alpha" and meta["tolerances"]["residual"] == orbits.TOL
    assert meta["road"]["f"] == 3.2 and "fullcar_mj.continuation" in meta["command"]
    assert (out / "bifurcations.csv").read_text().splitlines()[0] == ",".join(orbits.TABLE_HEADER)
    assert (out / "branch.png").stat().st_size > 10_000
    # the recording: per coordinate the stable points (value, amplitude), as in branch.npz
    with np.load(out / "branch.npz") as z:
        values, amp = z["values"], z["amplitude"]
    pts = load_points(tmp_path / "b.rrd", BRANCHES)
    assert sorted(pts) == sorted(COORDINATES)
    for j, c in enumerate(COORDINATES):
        np.testing.assert_allclose(pts[c], np.stack([values, amp[:, j]], 1).astype(np.float32))


@pytest.mark.parametrize("argv, names", [
    (["--period", "0"], "--period"),
    (["--stop", "180", "--start", "180"], "--stop"),
    (["--start", "180"], "--stop"),
    (["--stop", "190", "--overlay", "missing.npz"], "--overlay"),
    (["--stop", "190", "--from", "missing.npz"], "--from"),
    (["--param", "k9", "--stop", "1"], "--param"),
])
def test_bad_input_is_one_line_naming_the_option(tmp_path, argv, names):
    r = subprocess.run([sys.executable, "-m", "fullcar_mj.continuation", *argv, "--out", str(tmp_path / "c")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and names in lines[0] and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "c" / "branch.npz").exists()


def test_start_that_does_not_converge_is_refused(tmp_path):
    """A --from state far from any period-1 orbit (the wheels 0.2 m off, 30 m/s up) at alpha = 180:
    Newton does not converge, the job exits 2 naming --start and its reason."""
    bad = tmp_path / "bad.npz"
    np.savez(bad, x=np.r_[np.zeros(3), 0.2 * np.ones(4), 30 * np.ones(7)])
    r = subprocess.run([sys.executable, "-m", "fullcar_mj.continuation", "--start", "180",
                        "--stop", "190", "--from", str(bad), "--out", str(tmp_path / "c")],
                       capture_output=True, text=True, timeout=300)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and "--start" in lines[0] and "Newton" in lines[0], r.stderr


def test_fd_step_of_the_monodromy_sits_between_the_kinks_and_rounding():
    """The damper's kink makes the centred difference straddle two one-sided derivatives at large
    steps, rounding dominates at tiny ones: against the exact ODE monodromy at the alpha = 180
    orbit the multiplier error at the default eps = 1e-6 (measured 3e-10) is below 1e-8, and at
    least 100 x smaller than at eps = 1e-3 (measured 3e-5) and 10 x smaller than at 1e-9 (3e-6)."""
    x0 = orbits.start_state(Params(), ROAD, settle=300)
    fp = shoot(ParameterTangent(Params(), ROAD, "alpha"), x0, 180.0, tol=1e-12)
    _, M = OdeTangent(Params(), ROAD)(fp.x)
    ref = np.sort(np.abs(np.linalg.eigvals(M)))
    err = {}
    for eps in (1e-3, 1e-6, 1e-9):
        _, J, _ = ParameterTangent(Params(), ROAD, "alpha", eps=eps)(fp.x, 180.0)
        err[eps] = float(np.max(np.abs(np.sort(np.abs(np.linalg.eigvals(J))) - ref)))
    assert err[1e-6] < 1e-8 and err[1e-6] * 100 < err[1e-3] and err[1e-6] * 10 < err[1e-9], err


def test_amplitude_of_stable_branch_points_equals_the_sweeps():
    """The f branch from 2.5 to 2.6 Hz (alpha = 58 deg) with 400 RK4 steps per period, against the
    first dwell of each direction of a stepped sweep over the same two frequencies (each after a
    settling dwell at its frequency; dt = 1 ms: 400 steps per period at 2.5 Hz, 385 at 2.6 Hz). Up
    at 2.5 Hz, the same discretisation: max|x| within 2e-6 relative (the sweep's early-exit
    tolerance 1e-6 on the settled orbit); down at 2.6 Hz within the sweep's sampling of the peak,
    (pi / 385)^2 / 2 = 3.3e-5 relative (tol 1e-4)."""
    from fullcar_mj.engine.stepped_sine import EARLY_EXIT_RTOL, SweepSettings, run_sweep

    road = Road(f=2.5)
    x0 = orbits.start_state(Params(), road, settle=300, steps_per_period=400)
    [br] = orbits.branches(Params(), road, "f", 2.5, [2.6], x0, steps_per_period=400,
                           steps=orbits.Steps(0.02, 1e-6, 0.05, 50))
    assert br.ok and br.values[0] == 2.5 and br.values[-1] == 2.6 and br.stable[0] and br.stable[-1]
    amp = orbit_amplitudes(Params(), road, "f", br.values[[0, -1]], br.x[[0, -1]], [1, 1], steps_per_period=400)
    res = run_sweep(SweepSettings(fmin=2.5, fmax=2.6, df=0.1, dwell=20.0, dt=1e-3), threads=2).result
    assert res.f[0, 0] == pytest.approx(2.5) and res.f[1, 0] == pytest.approx(2.6)
    assert res.period[0, 0].tolist() == [1] * 7 and res.period[1, 0].tolist() == [1] * 7
    assert np.max(np.abs(res.amp[0, 0] - amp[0]) / amp[0]) < 2 * EARLY_EXIT_RTOL
    assert np.max(np.abs(res.amp[1, 0] - amp[1]) / amp[1]) < 1e-4


def test_an_overlay_of_the_wrong_kind_is_one_line_before_computing(tmp_path):
    """An npz that is neither a sweep.npz nor a bifurcation.npz (here a branch-like file with x)."""
    wrong = tmp_path / "wrong.npz"
    np.savez(wrong, x=np.zeros(14))
    r = subprocess.run([sys.executable, "-m", "fullcar_mj.continuation", "--stop", "190", "--overlay", str(wrong),
                        "--out", str(tmp_path / "c")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "--overlay" in r.stderr.strip().splitlines()[-1], r.stderr
    assert "it has neither" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "c" / "branch.npz").exists()
