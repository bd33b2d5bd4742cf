"""Speed of the core, as ratios measured in one run (a script, not a test).

    python benchmarks/bench_core.py            # everything, including the default bifurcate run
    python benchmarks/bench_core.py --quick    # skip the ~1 minute bifurcate run
    python benchmarks/bench_core.py --no-record  # print only (by default the result also goes
                                                 # into docs/benchmarks.md, benchmarks/record.py)

Single-simulation rates use mujoco.mj_step(m, d, nstep) (the loop runs in C) on one thread; the
pure-Python callback is the same force law in scalar Python (checked against the C callback first).
Every rate is with MuJoCo's stage timer off (engine.callback.NO_TIMER, as the jobs step), and one
with the Python bindings' default timer, which reads the clock 100 times an RK4 step.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import subprocess
import sys
import tempfile
import time

import record  # first: the run's steal measurement starts here (benchmarks/record.py)

import mujoco
import mujoco.batch
import numpy as np

import fullcar_mj as fc
from fullcar_mj.engine import callback
from fullcar_mj.reference import ode
from fullcar_mj.model import build_model, qpos_from_public


def python_passive(p: fc.Params, road: fc.Road):
    """mjcb_passive in pure Python: docs/model.md's equations, paper kinematics, MuJoCo dof order."""
    c = ode.constants(p)
    Ks, ns, Ds = c.Ks.tolist(), c.ns.tolist(), c.Ds.tolist()
    Kt, nt, Dt = c.Kt.tolist(), c.nt.tolist(), c.Dt.tolist()
    half, lever = c.half_track.tolist(), c.lever.tolist()
    w = 2 * math.pi * road.f
    phase = road.phases().tolist()
    spow = lambda x, n: math.copysign(abs(x) ** n, x)  # noqa: E731

    def cb(m, d):
        q, v, f = d.qpos, d.qvel, d.qfrc_passive
        z, th, ph = q[0], q[1], q[2]
        sph, cph, sth, cth = math.sin(ph), math.cos(ph), math.sin(th), math.cos(th)
        for k in range(4):
            zk, dzk = q[3 + k], v[3 + k]
            delta = z + half[k] * sph + lever[k] * sth - zk
            dr, dp = half[k] * cph, lever[k] * cth
            ddelta = v[0] + dr * v[2] + dp * v[1] - dzk
            F = Ks[k] * spow(delta - Ds[k], ns[k]) + (c.c_up if ddelta >= 0 else c.c_down) * ddelta
            arg = w * d.time + road.psi0 + phase[k]
            P = Kt[k] * spow(zk - road.A * math.sin(arg) - Dt[k], nt[k]) + c.c_t * (dzk - road.A * w * math.cos(arg))
            f[0] -= F
            f[1] -= F * dp
            f[2] -= F * dr
            f[3 + k] += F - P

    return cb


@contextlib.contextmanager
def stage_timer(timer):
    """mjcb_time for the block: callback.NO_TIMER as in production, or None for the bindings'
    default that reads the clock (the bindings' default is back afterwards)."""
    mujoco.set_mjcb_time(timer)
    try:
        yield
    finally:
        mujoco.set_mjcb_time(None)


def rate(m, nstep, cb=None, repeat=3, timer=callback.NO_TIMER) -> float:
    """Best of `repeat` single-thread steps/s, stepping from rest in C (mj_step with nstep)."""
    best = 0.0
    for _ in range(repeat):
        d = mujoco.MjData(m)
        mujoco.set_mjcb_passive(cb)
        try:
            with stage_timer(timer):
                t0 = time.perf_counter()
                mujoco.mj_step(m, d, nstep=nstep)
                best = max(best, nstep / (time.perf_counter() - t0))
        finally:
            mujoco.set_mjcb_passive(None)
    return best


def check_python_callback(m, cb) -> float:
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(5):
        d.qpos[:] = qpos_from_public(rng.normal(0, 0.05, 7))
        d.qvel[:] = rng.normal(0, 0.5, 7)
        d.time = rng.uniform(0, 10)
        out = []
        for c in (callback.PASSIVE, cb):
            mujoco.set_mjcb_passive(c)
            mujoco.mj_forward(m, d)
            out.append(d.qfrc_passive.copy())
        mujoco.set_mjcb_passive(None)
        worst = max(worst, np.abs(out[0] - out[1]).max() / np.abs(out[0]).max())
    if worst > 1e-10:
        raise SystemExit(f"the Python callback differs from the C one ({worst:.2e}); benchmark void")
    return worst


def batch_rate(m, nsim, nthread, nstep, with_callback=True) -> float:
    b = mujoco.batch.Batch(m, nsim, nthread)
    b.reset()
    with callback.installed() if with_callback else stage_timer(callback.NO_TIMER):
        b.step(nstep=64)
        t0 = time.perf_counter()
        b.step(nstep=nstep)
        return nsim * nstep / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="skip the default bifurcate run")
    record.add_argument(ap)
    args = ap.parse_args()
    p, road = fc.Params(), fc.Road(alpha=58.0)
    m = build_model(p, road, visual=False)  # the model simulate/strobe step (geoms only draw)
    print(f"fullcar-mj core benchmark: mujoco {mujoco.__version__}, {os.cpu_count()} CPUs, "
          f"RK4 dt = {m.opt.timestep * 1e3:.4f} ms (128 steps per 3.2 Hz period)\n")

    cb = python_passive(p, road)
    err = check_python_callback(m, cb)
    # interleaved best-of-5, so that a slow spell of the machine hits every variant alike
    variants = {"none": (None, 40_000, callback.NO_TIMER), "C": (callback.PASSIVE, 40_000, callback.NO_TIMER),
                "python": (cb, 8_000, callback.NO_TIMER), "C, clock": (callback.PASSIVE, 40_000, None)}
    best = {k: 0.0 for k in variants}
    for _ in range(5):
        for k, (fn, nstep, timer) in variants.items():
            best[k] = max(best[k], rate(m, nstep, fn, repeat=1, timer=timer))
    r_none, r_c, r_py = best["none"], best["C"], best["python"]
    cost_c, cost_py = 1 / r_c - 1 / r_none, 1 / r_py - 1 / r_none  # seconds per step spent in callbacks
    print("single simulation, one thread (mj_step loop in C), best of 5 interleaved runs:")
    print(f"  no callback (free fall)   {r_none / 1e3:8.1f} k steps/s")
    print(f"  C callback                {r_c / 1e3:8.1f} k steps/s   cost over none: {100 * (r_none / r_c - 1):5.1f} %")
    print(f"  pure-Python callback      {r_py / 1e3:8.1f} k steps/s   stepping with C is {r_c / r_py:5.1f}x faster "
          f"(same forces to {err:.0e})")
    print(f"  time in the callback per step: C {cost_c * 1e9:6.0f} ns, Python {cost_py * 1e9:6.0f} ns "
          f"({cost_py / max(cost_c, 1e-12):.0f}x)")
    print(f"  C callback, the bindings' clock as mjcb_time {best['C, clock'] / 1e3:8.1f} k steps/s: switching the "
          f"stage timer off (as every job does) is {r_c / best['C, clock']:4.2f}x faster")

    c = ode.constants(p)
    t0 = time.perf_counter()
    sol = ode.solve(p, road, (0.0, 20.0))
    t_ode = time.perf_counter() - t0
    sim_c = r_c * m.opt.timestep
    print(f"  analytic ODE, solve_ivp DOP853 rtol 1e-10: {20.0 / t_ode:6.2f} sim-s/s "
          f"({sol.sol.nfev / t_ode / 1e3:.1f} k rhs/s); MuJoCo + C callback: {sim_c:6.1f} sim-s/s "
          f"= {sim_c / (20.0 / t_ode):.0f}x")
    del c
    rows = [
        ("one simulation, one thread: no callback (free fall)", f"{r_none / 1e3:.1f} k steps/s", ""),
        ("one simulation, one thread: C callback", f"{r_c / 1e3:.1f} k steps/s",
         f"cost over none {100 * (r_none / r_c - 1):.1f} %"),
        ("one simulation, one thread: pure-Python callback", f"{r_py / 1e3:.1f} k steps/s",
         f"C {r_c / r_py:.1f} x faster"),
        ("time in the callback per step, C / Python", f"{cost_c * 1e9:.0f} ns / {cost_py * 1e9:.0f} ns",
         f"{cost_py / max(cost_c, 1e-12):.0f} x"),
        ("C callback with the bindings' clock as mjcb_time", f"{best['C, clock'] / 1e3:.1f} k steps/s",
         f"timer off {r_c / best['C, clock']:.2f} x faster"),
        ("analytic ODE, solve_ivp DOP853 rtol 1e-10", f"{20.0 / t_ode:.2f} sim-s/s",
         f"MuJoCo + C callback {sim_c:.1f} sim-s/s = {sim_c / (20.0 / t_ode):.0f} x"),
    ]

    print("\nmujoco.batch, 72 simulations, best of 3 interleaved runs:")
    rates = {k: 0.0 for k in ("none1", "c1", "c2")}
    for _ in range(3):
        rates["none1"] = max(rates["none1"], batch_rate(m, 72, 1, 1000, with_callback=False))
        rates["c1"] = max(rates["c1"], batch_rate(m, 72, 1, 1000))
        rates["c2"] = max(rates["c2"], batch_rate(m, 72, 2, 1000))
    print(f"  1 thread, no callback  {rates['none1'] / 1e3:8.1f} k sim-steps/s")
    print(f"  1 thread, C callback   {rates['c1'] / 1e3:8.1f} k sim-steps/s   cost over none: "
          f"{100 * (rates['none1'] / rates['c1'] - 1):5.1f} %")
    print(f"  2 threads, C callback  {rates['c2'] / 1e3:8.1f} k sim-steps/s   speed-up over 1 thread "
          f"{rates['c2'] / rates['c1']:4.2f}x")
    rows += [
        ("mujoco.batch, 72 simulations, 1 thread, no callback", f"{rates['none1'] / 1e3:.1f} k sim-steps/s", ""),
        ("mujoco.batch, 72 simulations, 1 thread, C callback", f"{rates['c1'] / 1e3:.1f} k sim-steps/s",
         f"cost over none {100 * (rates['none1'] / rates['c1'] - 1):.1f} %"),
        ("mujoco.batch, 72 simulations, 2 threads, C callback", f"{rates['c2'] / 1e3:.1f} k sim-steps/s",
         f"{rates['c2'] / rates['c1']:.2f} x 1 thread"),
    ]

    if not args.quick:
        with tempfile.TemporaryDirectory() as tmp:
            env = {**os.environ, "FULLCAR_NO_PROGRESS": "1"}
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "fullcar_mj.bifurcate", "--out", tmp], check=True, env=env,
                           stdout=subprocess.DEVNULL)
            wall = time.perf_counter() - t0
        steps = 360 * 300 * 128
        print(f"\ndefault `python -m fullcar_mj.bifurcate` (360 values x 300 periods x 128 steps = "
              f"{steps / 1e6:.1f} M steps): {wall:.1f} s wall, {steps / wall / 1e3:.0f} k steps/s")
        rows.append(("default `python -m fullcar_mj.bifurcate` (360 values x 300 periods)", f"{wall:.1f} s",
                     f"{steps / wall / 1e3:.0f} k steps/s"))
    record.record("bench_core", rows, ("quantity", "value", "ratio"), enabled=not args.no_record,
                  note=None if not args.quick else "(`--quick`: the default `bifurcate` run skipped)")


if __name__ == "__main__":
    main()
