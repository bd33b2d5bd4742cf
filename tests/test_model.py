"""The MuJoCo realization of the model: equilibrium, mass matrix, cross-check against the analytic
ODE, linearization, rigid kinematics, parameters reaching the simulation, batches."""

import mujoco
import numpy as np
import pytest

import fullcar_mj as fc
from fullcar_mj.engine import callback, linearize, natural_frequencies
from fullcar_mj.model import build_model, qpos_from_public
from fullcar_mj.reference import ode


@pytest.mark.parametrize("kinematics", ["paper", "rigid"])
def test_rest_state_is_an_equilibrium_in_mujoco(kinematics):
    tr = fc.simulate(fc.Params(), fc.Road(A=0.0), duration=10.0, kinematics=kinematics)
    assert tr.t[-1] == pytest.approx(10.0, abs=tr.timestep)
    assert np.abs(tr.q).max() < 1e-9
    assert np.abs(tr.qdot).max() < 1e-9


def test_rest_state_is_an_equilibrium_in_the_ode():
    c, road = ode.constants(fc.Params()), fc.Road(A=0.0)
    assert np.abs(ode.rhs(0.0, np.zeros(14), c, road)).max() < 1e-12
    sol = ode.solve(fc.Params(), road, (0.0, 10.0))
    assert np.abs(sol.q).max() < 1e-9
    tr = ode.rk4(fc.Params(), road, dt=1e-3, nstep=10_000, record_every=100)
    assert np.abs(tr.q).max() < 1e-9


def test_gravity_is_balanced_by_the_callback_at_rest():
    """At q = 0 the passive forces the callback adds cancel MuJoCo's own gravity exactly."""
    m = build_model(road=fc.Road(A=0.0))
    d = mujoco.MjData(m)
    with callback.installed():
        mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.qfrc_passive, d.qfrc_bias, rtol=1e-12, atol=1e-9)
    assert d.qfrc_passive[0] == pytest.approx(fc.Params().m_s * 9.81, rel=1e-12)


def test_mass_matrix_is_the_papers_constant_diagonal_at_any_angle():
    p = fc.Params()
    m = build_model(p)
    d = mujoco.MjData(m)
    want = np.diag([p.m_s, p.I_th, p.I_phi, p.m_uf, p.m_uf, p.m_ur, p.m_ur])  # MuJoCo dof order
    rng = np.random.default_rng(1)
    for _ in range(20):
        d.qpos[:] = rng.uniform(-1, 1, 7) * [0.2, 0.6, 0.6, 0.1, 0.1, 0.1, 0.1]
        mujoco.mj_forward(m, d)
        M = np.zeros((7, 7))
        mujoco.mj_fullM(m, d, M)
        np.testing.assert_allclose(M, want, rtol=1e-12, atol=1e-9)


def test_another_joint_order_would_couple_pitch_and_roll():
    """Why the joint order matters: roll before pitch makes the mass matrix angle dependent."""
    xml = fc.MODEL_PATH.read_text()
    pitch = '<joint name="pitch" type="hinge" axis="0 1 0"/>'
    roll = '<joint name="roll" type="hinge" axis="1 0 0"/>'
    swapped = xml.replace(pitch, "@@").replace(roll, pitch).replace("@@", roll)
    m = mujoco.MjModel.from_xml_string(swapped)
    m.body_inertia[1] = (460, 2160, 1800)
    d = mujoco.MjData(m)
    d.qpos[1:3] = 0.3
    mujoco.mj_forward(m, d)
    M = np.zeros((7, 7))
    mujoco.mj_fullM(m, d, M)
    assert abs(M[1, 1] - 460) > 1.0 or abs(M[1, 2]) > 1.0


def test_mujoco_and_ode_agree_step_for_step_with_the_same_rk4():
    """alpha = 58 deg (chaotic regime), f = 3.2 Hz, 5 s, the same step: only round-off differs."""
    p, road = fc.Params(), fc.Road(alpha=58.0, f=3.2)
    tr = fc.simulate(p, road, duration=5.0)
    ref = ode.rk4(p, road, dt=tr.timestep, nstep=len(tr.t) - 1)
    np.testing.assert_array_equal(tr.t, ref.t)
    assert np.abs(tr.q).max() > 0.1  # a real, large motion was compared
    assert np.abs(tr.q - ref.q).max() < 1e-8
    assert np.abs(tr.qdot - ref.qdot).max() < 1e-8 * np.abs(ref.qdot).max()


def test_mujoco_strobe_points_match_dop853_in_a_periodic_regime():
    """alpha = 180 deg is period-1. MuJoCo RK4 at 1024 steps/period against DOP853 (rtol 1e-10),
    both from the same state at period 60; compared after 20 more periods."""
    p, road = fc.Params(), fc.Road(alpha=180.0)
    spp = 1024
    tr = fc.simulate(p, road, periods=80, steps_per_period=spp, record_every=spp)
    ref = ode.solve(p, road, (60 * road.period, 80 * road.period), q0=tr.q[60], qdot0=tr.qdot[60],
                    t_eval=np.arange(60, 81) * road.period, rtol=1e-10, atol=1e-12)
    last = slice(-5, None)
    assert np.ptp(ref.q[last], axis=0).max() < 1e-5 * np.abs(ref.q[last]).max()  # period 1
    rel = np.abs(tr.q[60:][last] - ref.q[last]).max(0) / np.abs(ref.q[last]).max(0)
    assert rel.max() < 1e-5, rel


@pytest.mark.parametrize("kinematics", ["paper", "rigid"])
def test_natural_frequencies_of_mujoco_equal_the_odes_eigen_analysis(kinematics):
    f_mj = natural_frequencies(kinematics=kinematics)
    f_ode = ode.natural_frequencies()
    np.testing.assert_allclose(f_mj, f_ode, rtol=1e-3)
    assert 1.0 < f_ode[0] < f_ode[-1] < 20.0


def test_linearization_of_mujoco_matches_the_analytic_jacobian_off_equilibrium():
    q, qdot, t = [0.02, 0.05, -0.08, 0.01, -0.02, 0.0, 0.03], [0.1, -0.2, 0.3, 0.5, -0.4, 0.2, 0.1], 0.37
    road = fc.Road(alpha=58.0)
    J_mj = linearize(fc.Params(), road, q, qdot, t=t)
    J = ode.jacobian(t, np.r_[q, qdot], ode.constants(fc.Params()), road)
    assert np.abs(J_mj - J).max() < 1e-6 * np.abs(J).max()


def test_rigid_kinematics_matches_paper_kinematics_for_small_motion():
    p, road = fc.Params(), fc.Road(A=0.001, alpha=58.0)
    a = fc.simulate(p, road, periods=30)
    b = fc.simulate(p, road, periods=30, kinematics="rigid")
    scale = np.abs(a.q).max(0)
    assert np.all(scale > 0)
    assert np.max(np.abs(a.q - b.q).max(0) / scale) < 1e-4
    # and for the paper's large motion they differ (the small-angle formula matters there)
    big = fc.Road(A=0.06, alpha=58.0)
    a, b = fc.simulate(p, big, periods=30), fc.simulate(p, big, periods=30, kinematics="rigid")
    assert np.max(np.abs(a.q - b.q)[:, 1] / np.abs(a.q[:, 1]).max()) > 1e-3


def _energy(m, d, tr, p, kinematics):
    """Kinetic (MuJoCo's mass matrix) + gravity + spring and tire potentials, per sample."""
    c = ode.constants(p)
    rest = m.body_pos[1, 2] - m.body_pos[2:6, 2]  # corner-to-hub height at q = 0 (sites at z=0)
    E = np.empty(len(tr.t))
    M = np.zeros((7, 7))
    for i, (q, v) in enumerate(zip(tr.q, tr.qdot)):
        d.qpos[:], d.qvel[:] = qpos_from_public(q), qpos_from_public(v)
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, M)
        if kinematics == "rigid":
            delta = d.site_xpos[:4, 2] - d.site_xpos[4:8, 2] - rest
        else:
            delta = q[0] + c.half_track * np.sin(q[1]) + c.lever * np.sin(q[2]) - q[3:]
        V_s = c.Ks * np.abs(delta - c.Ds) ** (c.ns + 1) / (c.ns + 1)
        V_t = c.Kt * np.abs(q[3:] - c.Dt) ** (c.nt + 1) / (c.nt + 1)
        gravity = p.g * (p.m_s * q[0] + c.m_u @ q[3:])
        E[i] = 0.5 * d.qvel @ M @ d.qvel + gravity + V_s.sum() + V_t.sum()
    return E


def _energy_drift(q0, kinematics, dt):
    """Peak-to-peak of the total energy over 10 s with dampers and road off, and the swing of the
    body's kinetic energy (how much energy really moves)."""
    p = fc.Params(c_up=0.0, c_down=0.0, c_t=0.0)
    road = fc.Road(A=0.0)
    tr = fc.simulate(p, road, duration=10.0, q0=q0, kinematics=kinematics, timestep=dt,
                     record_every=int(round(0.01 / dt)))
    m = build_model(p, road, kinematics=kinematics)
    E = _energy(m, mujoco.MjData(m), tr, p, kinematics)
    return np.ptp(E), np.ptp(0.5 * p.m_s * tr.qdot[:, 0] ** 2)


@pytest.mark.parametrize("kinematics", ["rigid", "paper"])
def test_energy_is_conserved_with_dampers_and_road_off(kinematics):
    """Springs stay on one side of their free length here, so the force laws are smooth and RK4's
    energy error is of high order: < 1e-5 of the energy swing, and 16x smaller at half the step."""
    q0 = [0.01, 0.01, -0.005, 0.0, 0.0, 0.0, 0.0]
    drift, swing = _energy_drift(q0, kinematics, 5e-4)
    assert swing > 10.0
    assert drift < 1e-5 * swing
    assert _energy_drift(q0, kinematics, 2.5e-4)[0] < drift / 16


def test_energy_is_conserved_at_large_angles_in_rigid_mode():
    """theta = -0.25 rad: springs and tires cross their free length, where |x|^n is not smooth, so
    RK4 loses order; the drift still vanishes under refinement (here ~ dt^2.5)."""
    q0 = [0.05, 0.15, -0.25, 0.02, -0.01, 0.03, 0.0]
    coarse, swing = _energy_drift(q0, "rigid", 5e-4)
    fine, _ = _energy_drift(q0, "rigid", 2.5e-4)
    assert swing > 1e4
    assert fine < coarse / 3
    assert fine < 2e-4 * swing


def test_energy_decays_with_the_dampers_on():
    p = fc.Params(c_t=0.0)
    q0 = [0.05, 0.05, -0.05, 0.0, 0.0, 0.0, 0.0]
    tr = fc.simulate(p, fc.Road(A=0.0), duration=2.0, q0=q0, record_every=41)
    m = build_model(p, fc.Road(A=0.0))
    E = _energy(m, mujoco.MjData(m), tr, p, "paper")
    assert np.all(np.diff(E) <= 1e-9 * E[0]) and E[-1] < 0.5 * E[0]


def test_changed_parameters_reach_the_simulation():
    base = fc.Params()
    changed = base.replace(m_s=1800.0, k_sf=50_000.0, n_tr=1.4, a=1.2, g=9.7)
    m = build_model(changed)
    # static offsets follow the formulas (callback-derived = ODE-derived) and moved
    np.testing.assert_allclose(callback.static_offsets(m), ode.static_offsets(changed), rtol=1e-13)
    assert np.all(np.abs(callback.static_offsets(m) / ode.static_offsets(base) - 1) > 1e-3)
    # q = 0 is still an equilibrium under the new weight
    tr = fc.simulate(changed, fc.Road(A=0.0), duration=2.0)
    assert np.abs(tr.q).max() < 1e-9
    # and the frequencies move as the eigen-analysis says
    f_new, f_old = natural_frequencies(changed), ode.natural_frequencies(base)
    np.testing.assert_allclose(f_new, ode.natural_frequencies(changed), rtol=1e-6)
    assert np.abs(f_new / f_old - 1).max() > 0.05


def test_batch_is_bit_identical_to_serial_runs():
    alphas = [0.0, 58.0, 121.0, 300.0]
    params = [fc.Params(), fc.Params(k_sf=40_000.0), fc.Params(m_s=1400.0), fc.Params()]
    roads = [fc.Road(alpha=a) for a in alphas]
    two = fc.strobe(params, roads, periods=12, keep=4, threads=2)
    one = fc.strobe(params, roads, periods=12, keep=4, threads=1)
    np.testing.assert_array_equal(two.q, one.q)
    np.testing.assert_array_equal(two.qdot, one.qdot)
    for i, (p, r) in enumerate(zip(params, roads)):
        tr = fc.simulate(p, r, periods=12, record_every=128)
        np.testing.assert_array_equal(two.q[i], tr.q[-4:])
        np.testing.assert_array_equal(two.qdot[i], tr.qdot[-4:])
    assert not np.array_equal(two.q[0], two.q[3])


def test_callback_leaves_other_models_untouched():
    xml = """<mujoco><worldbody><body><joint type="hinge" axis="0 1 0"/>
             <geom type="capsule" fromto="0 0 0 0 0 -1" size="0.05"/></body></worldbody></mujoco>"""
    other = mujoco.MjModel.from_xml_string(xml)
    assert not callback.is_fullcar(other) and callback.is_fullcar(build_model())

    def run():
        d = mujoco.MjData(other)
        d.qpos[0] = 0.5
        for _ in range(200):
            mujoco.mj_step(other, d)
        return d.qpos.copy(), d.qfrc_passive.copy()

    free = run()
    with callback.installed():
        inside = run()
    np.testing.assert_array_equal(free[0], inside[0])
    assert not inside[1].any()
    assert mujoco.get_mjcb_passive() is None  # uninstalled afterwards


def test_callback_refuses_to_replace_a_foreign_callback():
    mujoco.set_mjcb_passive(lambda m, d: None)
    try:
        with pytest.raises(RuntimeError, match="another mjcb_passive"):
            with callback.installed():
                pass
    finally:
        mujoco.set_mjcb_passive(None)


def test_a_diverging_run_is_reported_not_reset():
    """A cubic tire (n_t = 3) driven from 0.5 m above equilibrium stiffens beyond what RK4 can
    integrate at this step, and the state blows up."""
    p = fc.Params(n_tf=3.0)
    q0 = [0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0]
    with pytest.raises(fc.DivergenceError, match="n_tf") as e:
        fc.simulate(p, fc.Road(), periods=20, q0=q0)
    assert e.value.values["n_tf"] == 3.0 and 0 < e.value.time < 20 / 3.2
    res = fc.strobe([p, fc.Params()], fc.Road(), periods=20, keep=5, q0=q0)
    assert list(~res.ok) == [True, False]
    assert np.isnan(res.q[0]).all() and np.isfinite(res.q[1]).all()
    assert "n_tf" in res.reason[0] and res.reason[1] == ""


def test_the_simulation_model_without_visual_geoms_steps_bit_for_bit_the_same():
    """simulate/strobe step a copy without the geoms (they only draw the car): same numbers."""
    visual, bare = build_model(fc.Params(), fc.Road()), build_model(fc.Params(), fc.Road(), visual=False)
    assert visual.ngeom > 0 and bare.ngeom == 0
    out = []
    with callback.installed():
        for m in (visual, bare):
            d = mujoco.MjData(m)
            mujoco.mj_step(m, d, nstep=2000)
            out.append(np.concatenate([d.qpos, d.qvel]))
    np.testing.assert_array_equal(out[0], out[1])
    tr = fc.simulate(fc.Params(), fc.Road(), duration=2000 * visual.opt.timestep, record_every=2000)
    np.testing.assert_array_equal(tr.q[-1], out[0][[0, 2, 1, 3, 4, 5, 6]])


def test_the_clockless_stage_timer_changes_no_number_and_is_put_back():
    """installed() swaps the bindings' clock-reading mjcb_time (100 calls an RK4 step) for one
    that returns 0: the states are bit-for-bit those stepped with the clock, mjData.timer stays
    zero inside, and the bindings' own timer is back afterwards; a timer somebody set stays."""
    m = build_model(fc.Params(), fc.Road(), visual=False)

    def run():
        d = mujoco.MjData(m)
        d.qpos[0] = 0.05
        mujoco.mj_step(m, d, nstep=3000)
        return np.concatenate([d.qpos, d.qvel]), d.timer[mujoco.mjtTimer.mjTIMER_STEP].duration

    with callback.installed():
        assert mujoco.get_mjcb_time() is callback.NO_TIMER
        fast, fast_timer = run()
        mujoco.set_mjcb_time(None)  # the bindings' clock, inside the same block
        timed, timed_timer = run()
        mujoco.set_mjcb_time(callback.NO_TIMER)
    assert mujoco.get_mjcb_time() is None  # the bindings' default again
    np.testing.assert_array_equal(fast, timed)
    assert fast_timer == 0 and timed_timer > 0

    calls = []
    mujoco.set_mjcb_time(lambda: calls.append(1) or 0.0)
    try:
        with callback.installed():
            run()
        assert len(calls) >= 3000  # somebody's timer was left in place
    finally:
        mujoco.set_mjcb_time(None)
