"""Rerun recordings: the marker through the file, exact round trip, `rerun rrd verify`, the logged 3-D transforms against
MuJoCo's own kinematics, sections of a rollout against fullcar_mj.strobe, clear errors."""

import json
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest
import rerun as rr

import fullcar_mj as fc
from analysis.sections import arrays, stroboscopic
from analysis.recording import MARKER as READER_MARKER
from analysis.recording import PROPERTY, load_points, load_trajectory, read_entities, read_meta
from fullcar_mj.shell import rerun_log as recording
from fullcar_mj.model import build_model, qpos_from_public

RERUN = Path(sys.executable).parent / "rerun"
ROAD = fc.Road()  # alpha = 58 deg: the chaotic case


@pytest.fixture(scope="module")
def traj():
    return fc.simulate(fc.Params(), ROAD, periods=12)


@pytest.fixture(scope="module")
def rrd(traj, tmp_path_factory):
    path = tmp_path_factory.mktemp("rrd") / "traj.rrd"
    with recording.open_recording(path, meta={"job": "test", "road": ROAD.asdict()}) as rec:
        recording.log_trajectory(rec, traj)
        sec = stroboscopic(*arrays(traj), ROAD.period, 0.0)
        recording.log_poincare(rec, sec.x, sec.v)
    return path


def verify(path):
    r = subprocess.run([str(RERUN), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr[-2000:]


def _batches(path, entity):
    return read_entities(path)[entity]


def _property_only(path, marker):
    """A recording holding nothing but the project's recording property, written with rerun's own
    API (not with rerun_log): the format as analysis.recording defines it, independently of the writer."""
    r = rr.RecordingStream("fullcar_mj")
    r.save(str(path))
    r.send_property(PROPERTY, rr.AnyValues(marker=marker, meta=json.dumps({"job": "by hand"})))
    r.flush()
    r.disconnect()
    return path


def test_the_reader_recognises_the_writers_marker_and_refuses_another(rrd, tmp_path, monkeypatch):
    """The marker travels through the file: the writer's recording carries the reader's marker in
    its recording property (read from the raw column, not through read_meta); a recording made by
    hand with that marker is accepted, one with another marker is refused naming what it found, and
    so is a writer's recording once the writer's marker differs from the reader's."""
    props = read_entities(rrd)[f"/__properties/{PROPERTY}"]
    stored = [row for b in props if "marker" in b.schema.names for row in b.column("marker").to_pylist() if row]
    assert stored and {v for row in stored for v in (row if isinstance(row, list) else [row])} == {READER_MARKER}
    assert read_meta(_property_only(tmp_path / "hand.rrd", READER_MARKER)) == {"job": "by hand"}
    with pytest.raises(ValueError, match=r"old\.rrd.*marker 'fullcar-mj/recording/v0'") as e:
        read_meta(_property_only(tmp_path / "old.rrd", "fullcar-mj/recording/v0"))
    assert "\n" not in str(e.value)
    monkeypatch.setattr(recording, "MARKER", "fullcar-mj/recording/v2")  # a writer out of step with the reader
    other = tmp_path / "v2.rrd"
    with recording.open_recording(other, meta={"job": "test"}) as rec:
        recording.log_trajectory(rec, fc.simulate(fc.Params(), ROAD, periods=1))
    with pytest.raises(ValueError, match=r"v2\.rrd.*not a fullcar_mj recording.*recording/v2"):
        load_trajectory(other)


def test_round_trip_is_exact(traj, rrd):
    back = load_trajectory(rrd)
    assert back.t.shape == traj.t.shape and back.q.shape == traj.q.shape
    # float64 scalars: bit-exact
    np.testing.assert_array_equal(back.t, traj.t)
    np.testing.assert_array_equal(back.q, traj.q)
    np.testing.assert_array_equal(back.qdot, traj.qdot)
    np.testing.assert_array_equal(back.road, traj.road)
    assert back.meta["job"] == "test" and back.meta["road"]["alpha"] == 58.0
    np.testing.assert_array_equal(back.sample, np.arange(len(traj.t)))


def test_the_time_timeline_matches_t(traj, rrd):
    b = _batches(rrd, "/state/t")
    ns = np.concatenate([x.column("time").cast("int64").to_numpy() for x in b])
    np.testing.assert_allclose(np.sort(ns) * 1e-9, traj.t, atol=1e-9)


def test_rrd_verify_accepts_trajectory_poincare_and_bifurcation_files(rrd, tmp_path):
    verify(rrd)
    res = fc.strobe(fc.Params(), [ROAD.replace(alpha=a) for a in (0.0, 58.0)], periods=6, keep=3)
    path = tmp_path / "bif.rrd"
    with recording.open_recording(path, meta={"job": "bifurcate"}, blueprint=recording.bifurcation_blueprint()) as rec:
        recording.log_bifurcation(rec, np.array([0.0, 58.0]), res.q, "alpha")
    verify(path)
    pts = load_points(path, "/bifurcation")
    assert pts["z_s"].shape == (6, 2)
    np.testing.assert_allclose(pts["z_s"][:, 1], res.q[:, :, 0].ravel(), rtol=1e-6, atol=1e-7)
    np.testing.assert_array_equal(pts["z_s"][:, 0], [0, 0, 0, 58, 58, 58])


def test_poincare_points_round_trip_to_float32(traj, rrd):
    sec = stroboscopic(*arrays(traj), ROAD.period, 0.0)
    pts = load_points(rrd)
    for j, c in enumerate(fc.COORDINATES):
        np.testing.assert_allclose(pts[c], np.stack([sec.x[:, j], sec.v[:, j]], 1).astype(np.float32), rtol=0, atol=0)


def _read_transforms(path, entity):
    out = {}
    for b in _batches(path, entity):
        for name in ("translation", "quaternion"):
            col = f"Transform3D:{name}"
            if col in b.schema.names:
                rows = b.column(col).to_pylist()
                out[name] = np.array([r[0] for r in rows], np.float64)
                out.setdefault("sample", np.asarray(b.column("sample").to_numpy()))
    return out


def _rotate(quat_xyzw, v):
    x, y, z, w = quat_xyzw
    u = np.array([x, y, z])
    return v + 2 * np.cross(u, np.cross(u, v) + w * v)


def test_logged_body_transform_reproduces_mujoco_corner_positions(traj, rrd):
    """Read the logged body translation/quaternion back, move the corner points (x = +a/-b,
    y = +-s/2) with them and compare with MuJoCo's site_xpos at the same q (float32 tolerance)."""
    body = _read_transforms(rrd, "/world/body")
    assert len(body["sample"]) == len(traj.t)
    p = fc.Params()
    corners = np.array([(p.a, p.s / 2, 0), (p.a, -p.s / 2, 0), (-p.b, p.s / 2, 0), (-p.b, -p.s / 2, 0)])
    m = build_model(p, ROAD)
    d = mujoco.MjData(m)
    i_theta = np.argmax(np.abs(traj.q[:, 2]))  # include the largest pitch of the run
    samples = sorted({1, len(traj.t) // 3, len(traj.t) // 2, int(i_theta), len(traj.t) - 1})
    worst = 0.0
    for i in samples:
        k = int(np.nonzero(body["sample"] == i)[0][0])
        d.qpos[:] = qpos_from_public(traj.q[i])
        mujoco.mj_kinematics(m, d)
        got = np.array([body["translation"][k] + _rotate(body["quaternion"][k], c) for c in corners])
        want = d.site_xpos[:4]
        worst = max(worst, np.abs(got - want).max())
        # the rigid form of the corner height: z_s + sigma s/2 sin(phi) cos(theta) - l sin(theta)
        phi, th = traj.q[i, 1], traj.q[i, 2]
        zc = m.body("chassis").pos[2] + traj.q[i, 0] + corners[:, 1] * np.sin(phi) * np.cos(th) - corners[:, 0] * np.sin(th)
        np.testing.assert_allclose(want[:, 2], zc, atol=1e-12)
    assert worst < 5e-6, worst
    assert np.abs(traj.q[samples, 2]).max() > 0.05  # really rotated


def test_quaternion_matches_mujoco_xquat():
    m = build_model()
    d = mujoco.MjData(m)
    rng = np.random.default_rng(3)
    for _ in range(10):
        q = rng.uniform(-0.6, 0.6, 7)
        d.qpos[:] = qpos_from_public(q)
        mujoco.mj_kinematics(m, d)
        w, x, y, z = d.xquat[1]
        np.testing.assert_allclose(recording.body_quaternion_xyzw(q[1], q[2]), [x, y, z, w], atol=1e-14)
        np.testing.assert_allclose(recording.rotation_matrices(q[1], q[2]), d.xmat[1].reshape(3, 3), atol=1e-14)


def test_logged_wheels_and_road_patches_follow_the_trajectory(traj, rrd):
    m = build_model()
    for k, c in enumerate(fc.CORNERS):
        w = _read_transforms(rrd, f"/world/wheel_{c}")["translation"]
        np.testing.assert_allclose(w[:, 2], m.body(f"wheel_{c}").pos[2] + traj.q[:, 3 + k], atol=2e-7)
        r = _read_transforms(rrd, f"/world/road_{c}")["translation"]
        np.testing.assert_allclose(r[:, 2], traj.road[:, k], atol=1e-7)


def test_section_of_a_rollout_equals_strobe():
    periods = 40
    tr = fc.simulate(fc.Params(), ROAD, periods=periods)
    sec = stroboscopic(*arrays(tr), ROAD.period, 0.0, t_start=ROAD.period * (periods - 10 + 0.5))
    res = fc.strobe(fc.Params(), ROAD, periods=periods, keep=10)
    np.testing.assert_allclose(sec.t, res.t[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(sec.x, res.q[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(sec.v, res.qdot[0], rtol=0, atol=1e-12)


def test_missing_corrupt_and_foreign_files_give_one_line_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.rrd") as e:
        load_trajectory(tmp_path / "nope.rrd")
    assert "\n" not in str(e.value)
    bad = tmp_path / "bad.rrd"
    bad.write_bytes(b"not an rrd at all" * 10)
    with pytest.raises(ValueError, match="bad.rrd.*not a readable rerun recording") as e:
        load_trajectory(bad)
    assert "\n" not in str(e.value)
    other = tmp_path / "other.rrd"
    r = rr.RecordingStream("someone_else")
    r.save(str(other))
    r.log("x", rr.Scalars(1.0))
    r.flush()
    r.disconnect()
    with pytest.raises(ValueError, match="other.rrd.*not a fullcar_mj recording") as e:
        load_trajectory(other)
    assert "\n" not in str(e.value)


def test_truncated_file_is_rejected(rrd, tmp_path):
    cut = tmp_path / "cut.rrd"
    data = Path(rrd).read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="cut.rrd") as e:
        load_trajectory(cut)
    assert "\n" not in str(e.value)


def test_an_error_while_logging_leaves_no_file(tmp_path):
    path = tmp_path / "x.rrd"
    with pytest.raises(RuntimeError):
        with recording.open_recording(path, meta={"job": "test"}):
            raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_reader_does_not_import_mujoco(traj, rrd, tmp_path):
    code = ("import sys; import numpy as np; from analysis.recording import load_trajectory; "
            "r = load_trajectory(sys.argv[1]); "
            "assert 'mujoco' not in sys.modules and 'fullcar_mj' not in sys.modules; np.save(sys.argv[2], r.q)")
    out = subprocess.run([sys.executable, "-c", code, str(rrd), str(tmp_path / "q.npy")], capture_output=True,
                         text=True, timeout=60, cwd=Path(__file__).resolve().parents[1])
    assert out.returncode == 0, out.stderr
    # what the reader gave without MuJoCo is the simulated trajectory itself (12 periods of 128 steps)
    q = np.load(tmp_path / "q.npy")
    assert q.shape == (12 * 128 + 1, 7)
    np.testing.assert_array_equal(q, traj.q)
