"""Record once, analyse many: recordings written in chunks round-trip exactly, and `--from FILE.rrd`
gives the same arrays as the analysis of the same rollout simulated in memory (poincare's strobe
and hyperplane sections, timeresponse's window, Wolf per coordinate); foreign, truncated,
incomplete and wrongly sampled recordings, and options that contradict a recording, are one line
and exit 2 with nothing written."""

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rerun as rr

import fullcar_mj as fc
from analysis.recording import load_trajectory, read_meta
from analysis.sections import arrays, stroboscopic
from fullcar_mj import lyapunov, poincare, replay, timeresponse
from fullcar_mj.shell import cli, recorded, rerun_log
from fullcar_mj.shell import output as io
from fullcar_mj.studies.exponents import WOLF_EVERY, wolf_per_coordinate
from fullcar_mj.model import MODEL_PATH
from fullcar_mj.reproduction import paper

ROOT = Path(__file__).resolve().parents[1]
RERUN = Path(sys.executable).parent / "rerun"
ROAD = fc.Road()  # alpha = 58 deg, f = 3.2 Hz: the chaotic case


@pytest.fixture(autouse=True)
def _quiet(monkeypatch):
    monkeypatch.setenv("FULLCAR_NO_PROGRESS", "1")


def _record(path, *argv):
    rc = cli.run(replay.main, ["--rrd", str(path), *argv])
    assert rc == 0
    return path


@pytest.fixture(scope="module")
def rrds(tmp_path_factory):
    """Recordings made by the replay job: full rate (steps of 64 a period, for the hyperplane
    section), every 4th step (a divisor of 128), every 8th (Wolf's), every 3rd (off t = k/f)."""
    d = tmp_path_factory.mktemp("rrd")
    mp = pytest.MonkeyPatch()
    mp.setenv("FULLCAR_NO_PROGRESS", "1")
    mp.setattr(recorded, "CHUNK_SAMPLES", 700)  # several chunks in each recording
    try:
        return dict(
            full=_record(d / "full.rrd", "--periods", "40"),
            full64=_record(d / "full64.rrd", "--periods", "62", "--steps-per-period", "64"),
            every4=_record(d / "every4.rrd", "--periods", "50", "--record-every", "4"),
            every8=_record(d / "every8.rrd", "--duration", "32", "--record-every", "8"),
            every3=_record(d / "every3.rrd", "--periods", "50", "--record-every", "3"),
        )
    finally:
        mp.undo()


def _npz(folder, name):
    with np.load(folder / name) as z:
        return {k: z[k] for k in z.files if k != "meta"}, io.load_meta(z)


def _one_line_error(capsys, rc, *words):
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


def _check_source(meta, path):
    src = meta["source"]
    assert src["path"] == str(Path(path).resolve())
    assert src["sha256"] == hashlib.sha256(Path(path).read_bytes()).hexdigest()
    assert src["job"] == "replay" and src["command"].startswith("python -m fullcar_mj.replay --rrd")
    assert src["created"] == read_meta(path)["created"]


# ------------------------------------------------------------------------------------------------
# writing in chunks


def test_a_recording_written_in_chunks_is_the_rollout_bit_for_bit(tmp_path):
    path = tmp_path / "chunks.rrd"
    steps = 30 * 128
    ref = fc.simulate(fc.Params(), ROAD, periods=30, record_every=2)
    meta = {"job": "test", "sampling": recorded.sampling_meta(ref.timestep, 2, 128, steps // 2 + 1)}
    with rerun_log.open_recording(path, meta=meta) as rec:
        n, t_end, sx, sv = recorded.write_rollout(rec, fc.Params(), ROAD, steps=steps, record_every=2,
                                                  chunk_samples=333)
    assert n == len(ref.t) == steps // 2 + 1 and t_end == ref.t[-1]
    back = load_trajectory(path)
    np.testing.assert_array_equal(back.sample, np.arange(n))
    for k in ("t", "q", "qdot", "road"):
        np.testing.assert_array_equal(getattr(back, k), getattr(ref, k), err_msg=k)
    sec = stroboscopic(*arrays(ref), ROAD.period, 0.0)  # the strobe points of the whole run, once each
    np.testing.assert_array_equal(sx, sec.x)
    np.testing.assert_array_equal(sv, sec.v)
    r = subprocess.run([str(RERUN), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr[-2000:]


def test_the_replay_recording_states_its_sampling(rrds):
    meta = read_meta(rrds["every4"])
    assert meta["sampling"] == dict(timestep=ROAD.period / 128, record_every=4, steps_per_period=128, first_step=0,
                                    t0=0.0, samples=50 * 128 // 4 + 1, origin="rest at t = 0")
    back = load_trajectory(rrds["every4"])
    ref = fc.simulate(periods=50, record_every=4)
    np.testing.assert_array_equal(back.q, ref.q)
    np.testing.assert_array_equal(back.qdot, ref.qdot)


# ------------------------------------------------------------------------------------------------
# --from gives the in-memory results


@pytest.mark.parametrize("which", ["full", "every4"])
def test_poincare_from_a_recording_equals_the_simulation(rrds, which, tmp_path, capsys):
    path = rrds[which]
    common = ["--points", "25", "--transient", "12"]
    assert cli.run(poincare.main, common + ["--out", str(tmp_path / "mem")]) == 0
    assert cli.run(poincare.main, common + ["--from", str(path), "--out", str(tmp_path / "rec")]) == 0, \
        capsys.readouterr().err
    mem, mem_meta = _npz(tmp_path / "mem", "poincare.npz")
    rec, rec_meta = _npz(tmp_path / "rec", "poincare.npz")
    for k in ("t", "q", "qdot"):
        np.testing.assert_array_equal(rec[k], mem[k], err_msg=k)  # identical, not close
    assert rec["q"].shape == (25, 7)
    _check_source(rec_meta, path)
    assert "source" not in mem_meta
    for k in ("params", "road", "kinematics", "steps_per_period", "section", "transient_periods"):
        assert rec_meta[k] == mem_meta[k], k


def test_a_hyperplane_section_from_a_recording_equals_the_simulation(rrds, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(poincare, "_CHUNK", 25)  # chunks of 25 periods, in memory and from the recording
    common = ["--points", "12", "--transient", "10", "--section", "z_s=0", "--direction", "-1"]
    assert cli.run(poincare.main, common + ["--steps-per-period", "64", "--out", str(tmp_path / "mem")]) == 0
    assert cli.run(poincare.main, common + ["--from", str(rrds["full64"]), "--out", str(tmp_path / "rec")]) == 0, \
        capsys.readouterr().err
    mem, _ = _npz(tmp_path / "mem", "poincare.npz")
    rec, meta = _npz(tmp_path / "rec", "poincare.npz")
    for k in ("t", "q", "qdot"):
        np.testing.assert_array_equal(rec[k], mem[k], err_msg=k)
    assert rec["q"].shape == (12, 7) and meta["steps_per_period"] == 64
    _check_source(meta, rrds["full64"])
    # more crossings than the recording holds: refused, naming --from
    rc = cli.run(poincare.main, ["--points", "200", "--transient", "10", "--section", "z_s=0",
                                 "--from", str(rrds["full64"]), "--out", str(tmp_path / "short")])
    _one_line_error(capsys, rc, "--from", "crossings")
    assert not (tmp_path / "short").exists()


def test_timeresponse_from_a_recording_equals_the_simulation(rrds, tmp_path, capsys):
    common = ["--start", "2.3", "--stop", "9", "--coords", "z_s,theta", "--road"]
    assert cli.run(timeresponse.main, common + ["--out", str(tmp_path / "mem")]) == 0
    rrd = tmp_path / "window.rrd"
    assert cli.run(timeresponse.main, common + ["--from", str(rrds["full"]), "--out", str(tmp_path / "rec"),
                                                "--rrd", str(rrd)]) == 0, capsys.readouterr().err
    mem, _ = _npz(tmp_path / "mem", "timeresponse.npz")
    rec, meta = _npz(tmp_path / "rec", "timeresponse.npz")
    for k in ("t", "q", "qdot", "road"):
        np.testing.assert_array_equal(rec[k], mem[k], err_msg=k)
    _check_source(meta, rrds["full"])
    # the window it wrote is itself a source: its steps are counted from rest at t = 0
    again = tmp_path / "again"
    assert cli.run(timeresponse.main, ["--start", "3", "--stop", "8", "--from", str(rrd), "--out", str(again)]) == 0
    sub, _ = _npz(again, "timeresponse.npz")
    assert cli.run(timeresponse.main, ["--start", "3", "--stop", "8", "--out", str(tmp_path / "mem2")]) == 0
    mem2, _ = _npz(tmp_path / "mem2", "timeresponse.npz")
    np.testing.assert_array_equal(sub["q"], mem2["q"])
    # a window the recording does not cover
    rc = cli.run(timeresponse.main, ["--start", "1", "--stop", "30", "--from", str(rrd), "--out", str(tmp_path / "x")])
    _one_line_error(capsys, rc, "--from", "--start/--stop")
    assert not (tmp_path / "x").exists()


def test_wolf_from_a_recording_equals_the_lyapunov_jobs_simulation(rrds):
    transient, duration = 6.0, 25.0
    nt, n = round(transient * ROAD.f), round(duration * ROAD.f)
    # what fullcar_mj.lyapunov --wolf simulates and analyses
    tr = fc.simulate(fc.Params(), ROAD, duration=(nt + n) * ROAD.period, record_every=WOLF_EVERY)
    want, want_settings = wolf_per_coordinate(tr.t, tr.q, ROAD.period, nt * ROAD.period)
    src = recorded.open_source(rrds["every8"])
    got, settings = recorded.wolf(src, transient, duration)
    assert settings == want_settings
    assert got == want  # the same floats: the method is deterministic on the same samples
    assert all(got[c]["lambda1_bits"] is not None for c in fc.COORDINATES)
    # a full-rate recording holds the same samples (every 8th of its steps)
    assert recorded.wolf(recorded.open_source(rrds["full"]), 2.0, 10.0)[0] == \
        recorded.wolf(recorded.open_source(rrds["every8"]), 2.0, 10.0)[0]
    with pytest.raises(fc.ParameterError, match="--from.*record_every dividing 8.*record_every 3"):
        recorded.wolf(recorded.open_source(rrds["every3"]), 2.0, 10.0)
    with pytest.raises(fc.ParameterError, match="--from.*covers t = 6 to 46 s"):
        recorded.wolf(src, 6.0, 40.0)


def test_the_lyapunov_job_gets_wolf_from_a_recording_with_wolf_job(rrds, tmp_path, capsys):
    argv = ["--from", str(rrds["every8"]), "--wolf", "--transient", "6", "--duration", "25", "--out", str(tmp_path / "l")]
    assert lyapunov.main(argv) == 0
    res = json.loads((tmp_path / "l" / "lyapunov.json").read_text())
    want, _ = recorded.wolf(recorded.open_source(rrds["every8"]), 6.0, 25.0, paper_bits=paper.WOLF_BITS)
    assert res["wolf"] == json.loads(json.dumps(want))
    _check_source(res["meta"], rrds["every8"])
    assert res["meta"]["road"]["alpha"] == 58.0 and "Wolf z_s" in capsys.readouterr().out
    for bad in (["--spectrum"], ["--alpha", "30"], ["--d0", "1e-9"], ["--values", "40,58"]):
        argv2 = argv[:-1] + [str(tmp_path / "bad")] + bad
        rc = cli.run(lyapunov.main, argv2)
        _one_line_error(capsys, rc, bad[0], "--from")
    assert not (tmp_path / "bad").exists()


# ------------------------------------------------------------------------------------------------
# refusals: one line, exit 2, nothing written


def _foreign(path):
    r = rr.RecordingStream("someone_else")
    r.save(str(path))
    r.log("x", rr.Scalars(1.0))
    r.flush()
    r.disconnect()
    return path


def _without_sampling(path):
    traj = fc.simulate(periods=3)
    meta = {"job": "test", "params": fc.Params().asdict(), "road": ROAD.asdict(), "kinematics": "paper"}
    with rerun_log.open_recording(path, meta=meta) as rec:
        rerun_log.log_trajectory(rec, traj)
    return path


def _cut_at_a_chunk(path):
    """A recording whose data ends cleanly after fewer samples than its metadata announces (a file
    cut between two of rerun's messages reads as a shorter recording)."""
    meta = {"job": "replay", "params": fc.Params().asdict(), "road": ROAD.asdict(), "kinematics": "paper",
            "sampling": recorded.sampling_meta(ROAD.period / 128, 1, 128, 128 * 30 + 1)}
    with rerun_log.open_recording(path, meta=meta) as rec:
        recorded.write_rollout(rec, fc.Params(), ROAD, steps=128 * 20)
    return path


def _bad_recordings(rrds, d):
    data = Path(rrds["every4"]).read_bytes()
    cases = {
        "missing": (d / "missing.rrd", "no such"),
        "garbage": (d / "garbage.rrd", "not a readable rerun recording"),
        "another program's": (_foreign(d / "other.rrd"), "not a fullcar_mj recording"),
        "without sampling": (_without_sampling(d / "nosampling.rrd"), "no sampling"),
        "off t = k/f": (rrds["every3"], "record_every dividing 128"),
        "too short": (rrds["every4"], "covers forcing periods 20 to 100"),
        "ending early": (_cut_at_a_chunk(d / "early.rrd"), "holds 2561 of the 3841 samples"),
    }
    (d / "garbage.rrd").write_bytes(b"\0garbage" * 100)
    for frac in (0.3, 0.6, 0.9, 0.99):
        cut = d / f"cut{int(frac * 100)}.rrd"
        cut.write_bytes(data[: int(len(data) * frac)])
        cases[f"truncated at {frac:.0%}"] = (cut, "")
    return cases


def test_bad_recordings_are_one_line_and_exit_2(rrds, tmp_path, capsys):
    d = tmp_path / "in"
    d.mkdir()
    assert cli.run(poincare.main, ["--points", "5", "--transient", "2", "--out", str(tmp_path / "p"),
                                   "--rrd", str(d / "points.rrd")]) == 0
    cases = _bad_recordings(rrds, d)
    cases["poincare points, no trajectory"] = (d / "points.rrd", "exact-state")
    for what, (path, word) in cases.items():
        out = tmp_path / "out"
        rc = cli.run(poincare.main, ["--from", str(path), "--points", "80", "--transient", "20", "--out", str(out)])
        line = _one_line_error(capsys, rc, "--from", path.name, word)
        assert not out.exists(), what
        print(f"{what}: {line}")
    for job, argv, word in ((timeresponse, ["--start", "1", "--stop", "2"], "every RK4 step"),
                            (poincare, ["--section", "z_s", "--points", "3"], "every RK4 step")):
        rc = cli.run(job.main, argv + ["--from", str(rrds["every4"]), "--out", str(tmp_path / "out")])
        _one_line_error(capsys, rc, "--from", "record_every 4", word)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("job, flag, value", [
    (poincare, "--alpha", "30"), (poincare, "--set", "m_s=1000"), (poincare, "--steps-per-period", "64"),
    (poincare, "--kinematics", "paper"), (timeresponse, "--beta", "9"), (timeresponse, "--model", str(MODEL_PATH)),
])
def test_options_that_contradict_the_recording_are_refused(rrds, tmp_path, capsys, job, flag, value):
    rc = cli.run(job.main, ["--from", str(rrds["full"]), flag, value, "--out", str(tmp_path / "o")])
    _one_line_error(capsys, rc, flag, "--from", "unset")
    assert list(tmp_path.iterdir()) == []


def test_a_subprocess_run_from_a_foreign_file_is_one_line(tmp_path):
    other = _foreign(tmp_path / "other.rrd")
    r = subprocess.run([sys.executable, "-m", "fullcar_mj.poincare", "--from", str(other), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=120, cwd=ROOT,
                       env={**os.environ, "FULLCAR_NO_PROGRESS": "1"})
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "--from" in r.stderr and "other.rrd" in r.stderr and "not a fullcar_mj recording" in r.stderr
    assert not (tmp_path / "o").exists()
