"""python -m fullcar_mj.chaosmap on Dask (a LocalCluster of 2 workers, tiny grids and short runs):
a line of the map is the 1-D job's answer, a killed worker or a killed job loses nothing, two maps
share one cluster without interference, bad input is one line; and the 1-D scans on the cluster
(bifurcate, lyapunov --param with --scheduler) and bifurcate --follow."""

import ast
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import fullcar_mj as fc
from fullcar_mj import bifurcate, chaosmap, lyapunov
from fullcar_mj.shell import cli
from fullcar_mj.studies import scan

ROOT = Path(__file__).resolve().parents[1]
#: short runs: 40 periods from rest, 16 kept, lambda1 over 20 + 30 periods
RUNS = ["--periods", "40", "--keep", "16", "--lyapunov-periods", "30"]
ALPHAS = "0,58,120,180"
GRID = ["--x", f"alpha={ALPHAS}", "--y", "f=3.2,3.3,3.4", "--tile-points", "2"] + RUNS  # 6 tiles of 1 x 2
VARIABLES = ("label", "period", "lambda1", "lambda1_err", "amplitude", "diverged", "done")


@pytest.fixture(autouse=True)
def quiet(monkeypatch):
    monkeypatch.setenv("FULLCAR_NO_PROGRESS", "1")


@pytest.fixture(scope="module")
def cluster():
    """A LocalCluster of 2 worker processes (one thread each) on loopback, shared by the tests."""
    import distributed
    c = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                 dashboard_address=None, silence_logs=40)
    client = distributed.Client(c)
    try:
        yield c, client
    finally:
        client.close()
        c.close()


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """GRID computed in this process (no cluster): what every cluster run must reproduce bit for bit."""
    out = tmp_path_factory.mktemp("ref") / "map"
    assert cli.run(chaosmap.main, GRID + ["--scheduler", "none", "--out", str(out)]) == 0
    return out / "map.zarr"


def load(store):
    import xarray as xr
    with xr.open_zarr(store, chunks=None) as ds:
        return ds.load()


def assert_same_store(a, b, rows=slice(None)):
    """The numbers of two stores are identical (NaN where NaN), and so are their settings."""
    da, db = load(a), load(b)
    for name in VARIABLES:
        x, y = da[name].values, db[name].values[rows]
        assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), name
    if rows == slice(None):
        assert da.attrs["fingerprint"] == db.attrs["fingerprint"]
        assert da.attrs["settings"] == db.attrs["settings"]


def done_tiles(store) -> int:
    import zarr
    try:
        return int(zarr.open_group(store, mode="r")["done"][:].sum()) // 2
    except Exception:  # not created yet
        return 0


def job(*argv, **kw):
    env = {**os.environ, "FULLCAR_NO_PROGRESS": "1"}
    return subprocess.Popen([sys.executable, "-m", "fullcar_mj.chaosmap", *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT, **kw)


def one_line_error(capsys, rc, *words):
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith("python -m fullcar_mj.chaosmap: error:"), err
    for w in words:
        assert w in err, (w, err)
    return err


# ------------------------------------------------------------------------------------------------
# a line of the map = the 1-D job


def test_the_row_at_3_2_hz_equals_bifurcate_lyapunov(tmp_path, capsys, reference):
    """The job's own local cluster (2 workers, dashboard printed); the row f = 3.2 Hz against
    bifurcate --lyapunov at the same alphas: labels, periods, strobe amplitudes and divergence are
    identical; lambda1 agrees to 1e-12 relative (the lockstep Benettin estimator's numpy reductions
    depend on how many systems step together; the batches themselves are bit-identical)."""
    out = tmp_path / "map"
    assert cli.run(chaosmap.main, GRID + ["--workers", "2", "--out", str(out)]) == 0
    stdout = capsys.readouterr().out
    assert re.search(r"Dask dashboard: http://127\.0\.0\.1:\d+/status", stdout), stdout
    assert_same_store(out / "map.zarr", reference)  # the cluster reproduces the in-process numbers
    assert cli.run(bifurcate.main, ["--values", ALPHAS, "--lyapunov", "--out", str(tmp_path / "b")] + RUNS) == 0
    b = np.load(tmp_path / "b" / "bifurcation.npz")
    row = load(out / "map.zarr").sel(f=3.2)
    assert [scan.LABEL_CODES[c] for c in row.label.values] == b["label"].tolist()
    np.testing.assert_array_equal(row.period.values, b["period"])
    np.testing.assert_array_equal(row.diverged.values, b["diverged"])
    np.testing.assert_array_equal(row.amplitude.values, np.abs(b["q"][:, :, :3]).max(axis=1))
    np.testing.assert_allclose(row.lambda1.values, b["lambda1"], rtol=1e-12, atol=0)
    np.testing.assert_allclose(row.lambda1_err.values, b["lambda1_err"], rtol=1e-9, atol=1e-15)


def test_store_layout_and_metadata(reference):
    ds = load(reference)
    assert ds.lambda1.dims == ("f", "alpha") and ds.amplitude.dims == ("f", "alpha", "coordinate")
    assert ds.f.attrs["units"] == "Hz" and ds.alpha.attrs["units"] == "deg" and ds.lambda1.attrs["units"] == "1/s"
    assert ds.attrs["label_codes"] == list(scan.LABEL_CODES) and ds.label.attrs["flag_values"] == [0, 1, 2, 3, 4]
    assert ds.done.values.all() and ds.attrs["complete"] is True
    meta = ds.attrs["meta"]
    assert "fullcar_mj.chaosmap" in meta["command"] and meta["versions"]["mujoco"]
    assert meta["params"] == fc.Params().asdict() and meta["periods"] == 40 and meta["follow"] == "none"
    assert ds.attrs["settings"]["tile"] == [1, 2]
    import zarr
    assert zarr.open_group(reference, mode="r")["lambda1"].chunks == (1, 2)  # one chunk per tile
    assert (reference.parent / "map.png").read_bytes().startswith(b"\x89PNG")


# ------------------------------------------------------------------------------------------------
# fault tolerance


def test_a_worker_killed_mid_run_loses_nothing(tmp_path, cluster, reference):
    c, client = cluster
    out = tmp_path / "map"
    rc = []
    th = threading.Thread(target=lambda: rc.append(cli.run(chaosmap.main, GRID + [
        "--scheduler", c.scheduler_address, "--out", str(out)])))
    th.start()
    victim = None
    deadline = time.monotonic() + 120
    while victim is None and th.is_alive() and time.monotonic() < deadline:
        busy = [w for w, keys in client.processing().items() if any(str(k).startswith("chaosmap-") for k in keys)]
        if busy and done_tiles(out / "map.zarr") >= 1:
            victim = client.run(os.getpid, workers=[busy[0]])[busy[0]]
            os.kill(victim, signal.SIGKILL)  # a worker process of our own cluster, mid-tile
            killed_at = done_tiles(out / "map.zarr")
        time.sleep(0.01)
    th.join(180)
    assert victim is not None and killed_at < 6, "the run ended before a worker could be killed"
    assert rc == [0]
    assert_same_store(out / "map.zarr", reference)
    client.wait_for_workers(2, timeout=60)  # the nanny restarted it


def test_a_killed_job_resumes_only_its_missing_tiles(tmp_path, capsys, reference):
    out = tmp_path / "map"
    proc = job(*GRID, "--workers", "2", "--no-dashboard", "--out", str(out), start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while proc.poll() is None and done_tiles(out / "map.zarr") < 2 and time.monotonic() < deadline:
            time.sleep(0.01)
        os.killpg(proc.pid, signal.SIGKILL)  # the job and its cluster's processes, all at once
    finally:
        proc.communicate(timeout=60)
    before = done_tiles(out / "map.zarr")
    assert 1 <= before < 6, f"{before} tiles were done when the job was killed"
    assert cli.run(chaosmap.main, GRID + ["--scheduler", "none", "--resume", "--out", str(out)]) == 0
    computed = int(re.search(r"computed (\d+) tiles, (\d+) were done", capsys.readouterr().out).group(1))
    assert computed == 6 - before
    assert_same_store(out / "map.zarr", reference)
    # resuming a complete store computes nothing
    assert cli.run(chaosmap.main, GRID + ["--scheduler", "none", "--resume", "--out", str(out)]) == 0
    assert "computed 0 tiles, 6 were done" in capsys.readouterr().out


def test_two_maps_share_a_cluster_without_interference(tmp_path, cluster, reference):
    c, _ = cluster
    common = ["--x", f"alpha={ALPHAS}", "--tile-points", "2", *RUNS, "--scheduler", c.scheduler_address]
    a = job(*common, "--y", "f=3.2,3.3", "--out", str(tmp_path / "a"))
    b = job(*common, "--y", "f=3.4,3.5", "--out", str(tmp_path / "b"))
    for p in (a, b):
        stdout, stderr = p.communicate(timeout=300)
        assert p.returncode == 0, stderr
    assert_same_store(tmp_path / "a" / "map.zarr", reference, rows=slice(0, 2))
    db, ref = load(tmp_path / "b" / "map.zarr"), load(reference)
    for name in VARIABLES:  # row f = 3.4 of b is row f = 3.4 of the reference
        x, y = db[name].sel(f=3.4).values, ref[name].sel(f=3.4).values
        assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), name


def test_resume_refuses_a_store_made_with_other_settings(tmp_path, capsys, reference):
    out = tmp_path / "map"
    shutil.copytree(reference.parent, out)
    rc = cli.run(chaosmap.main, GRID[:-6] + ["--periods", "41", "--keep", "16", "--lyapunov-periods", "30",
                                             "--scheduler", "none", "--resume", "--out", str(out)])
    one_line_error(capsys, rc, "--resume", "other periods", "without --resume")
    assert_same_store(out / "map.zarr", reference)  # untouched


# ------------------------------------------------------------------------------------------------
# bad input: one line, exit 2, nothing written, never a hang


@pytest.mark.parametrize("argv, words", [
    (["--x", "gamma=0:1:3"], ["--x"]),
    (["--y", "f=3:3:4"], ["--y", "START < STOP"]),
    (["--x", "alpha=10:0:5"], ["--x"]),
    (["--x", "alpha=0:10:0"], ["--x"]),
    (["--x", "alpha="], ["--x"]),
    (["--x", "alpha=3,2,1"], ["--x", "increasing"]),
    (["--x", "alpha=0:359:1000000", "--y", "f=2:6:1000000"], ["--x/--y", "memory", "--force"]),
    (["--y", "alpha=1,2"], ["--y", "another parameter"]),
    (["--alpha", "3"], ["--alpha", "--x scans alpha"]),
    (["--y", "f=0.001,3.2"], ["--steps-per-period"]),
    (["--y", "m_s=-1,3"], ["--y m_s"]),
    (["--keep", "50", "--periods", "40"], ["--keep"]),
    (["--keep", "3"], ["--keep"]),  # the label needs 4 strobe points
    (["--scheduler", str(Path("/nonexistent/scheduler.json"))], ["--scheduler", "no such file"]),
    (["--tile-points", "0"], ["--tile-points"]),
])
def test_bad_input_is_one_line_before_anything_runs(argv, words, tmp_path, capsys):
    rc = cli.run(chaosmap.main, argv + ["--out", str(tmp_path / "x")])
    one_line_error(capsys, rc, *words)
    assert list(tmp_path.iterdir()) == []


def test_an_unreachable_scheduler_is_one_line_within_the_timeout(tmp_path):
    t0 = time.monotonic()
    p = job("--scheduler", "tcp://127.0.0.1:9", "--connect-timeout", "1", "--out", str(tmp_path / "x"))
    stdout, stderr = p.communicate(timeout=60)
    assert p.returncode == 2 and stderr.count("\n") == 1 and "Traceback" not in stderr, stderr
    assert "--scheduler" in stderr and "reachable" in stderr
    assert time.monotonic() - t0 < 30 and not (tmp_path / "x").exists()
    rc = cli.run(bifurcate.main, ["--scheduler", "tcp://127.0.0.1:9", "--connect-timeout", "0.5",
                                  "--values", "1", "--periods", "2", "--keep", "1", "--out", str(tmp_path / "b")])
    assert rc == 2 and not (tmp_path / "b").exists()


# ------------------------------------------------------------------------------------------------
# the 1-D scans on the same runner; --follow


def test_bifurcate_and_the_lyapunov_scan_on_the_cluster_equal_in_process(tmp_path, cluster):
    c, _ = cluster
    tiny = ["--values", "0,58,120", "--periods", "12", "--keep", "4"]
    for sched, name in ((None, "local"), (c.scheduler_address, "dask")):
        extra = [] if sched is None else ["--scheduler", sched]
        assert cli.run(bifurcate.main, tiny + ["--lyapunov", "--lyapunov-periods", "20", "--out",
                                               str(tmp_path / f"b-{name}")] + extra) == 0
        assert cli.run(lyapunov.main, ["--param", "alpha", "--values", "58,120,180", "--transient", "2", "--duration",
                                       "8", "--segments", "2", "--out", str(tmp_path / f"l-{name}")] + extra) == 0
    for stem, keys in (("b-{}/bifurcation.npz", ("q", "qdot", "t", "label", "period", "stopped", "lambda1")),
                       ("l-{}/lyapunov_alpha.npz", ("lambda1", "lambda1_err", "label", "strobe"))):
        a, b = np.load(tmp_path / stem.format("local")), np.load(tmp_path / stem.format("dask"))
        for k in keys:
            if a[k].dtype.kind == "f":
                np.testing.assert_allclose(a[k], b[k], rtol=1e-12, atol=0, err_msg=k)
            else:
                np.testing.assert_array_equal(a[k], b[k], err_msg=k)
        assert "scheduler" in json.loads(str(b["meta"]))


def test_bifurcate_follow_carries_each_end_state_into_the_next_value(tmp_path):
    out = tmp_path / "b"
    assert cli.run(bifurcate.main, ["--values", "120,0,58", "--periods", "10", "--keep", "3", "--follow", "both",
                                    "--out", str(out)]) == 0
    d = np.load(out / "bifurcation.npz")
    assert d["values"].tolist() == [0, 58, 120, 120, 58, 0] and d["branch"].tolist() == [1, 1, 1, -1, -1, -1]
    runs = [(fc.Params(), fc.Road(alpha=a)) for a in d["values"]]
    q0 = qd0 = np.zeros(7)
    for i, (p, r) in enumerate(runs):  # each from the end state of the one before, t restarting at 0
        ref = fc.strobe(p, r, periods=10, keep=3, q0=q0, qdot0=qd0)
        np.testing.assert_array_equal(d["q"][i], ref.q[0])
        q0, qd0 = ref.q[0, -1], ref.qdot[0, -1]
    assert "continued (both)" in json.loads(str(d["meta"]))["initial_state"]


def test_a_followed_map_row_equals_bifurcate_follow(tmp_path, cluster):
    c, _ = cluster
    assert cli.run(chaosmap.main, ["--x", f"alpha={ALPHAS}", "--y", "f=3.2,3.3", "--follow", "both", *RUNS,
                                   "--scheduler", c.scheduler_address, "--out", str(tmp_path / "m")]) == 0
    assert cli.run(bifurcate.main, ["--values", ALPHAS, "--follow", "both", "--lyapunov", *RUNS,
                                    "--out", str(tmp_path / "b")]) == 0
    ds, b = load(tmp_path / "m" / "map.zarr"), np.load(tmp_path / "b" / "bifurcation.npz")
    assert ds.label.dims == ("branch", "f", "alpha") and ds.branch.values.tolist() == ["up", "down"]
    up, down = ds.sel(f=3.2, branch="up"), ds.sel(f=3.2, branch="down")
    labels = [scan.LABEL_CODES[c] for c in np.concatenate([up.label.values, down.label.values[::-1]])]
    assert labels == b["label"].tolist()
    lam = np.concatenate([up.lambda1.values, down.lambda1.values[::-1]])
    np.testing.assert_allclose(lam, b["lambda1"], rtol=1e-12, atol=0)


# ------------------------------------------------------------------------------------------------
# the layers: dask only in shell/runner.py, and only when asked for


def test_dask_is_imported_only_by_the_runner_and_only_on_demand(tmp_path):
    for path in sorted((ROOT / "fullcar_mj").rglob("*.py")) + sorted((ROOT / "analysis").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            if any(n.split(".")[0] in ("dask", "distributed") for n in names):
                assert path.name == "runner.py", f"{path.relative_to(ROOT)} imports {names}"
    code = ("import sys; from fullcar_mj import bifurcate, chaosmap, lyapunov; from fullcar_mj.shell import cli; "
            f"assert cli.run(bifurcate.main, ['--values', '0', '--periods', '2', '--keep', '1', '--out', {str(tmp_path / 'b')!r}]) == 0; "
            "bad = [m for m in ('dask', 'distributed') if m in sys.modules]; assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT, timeout=120,
                   env={**os.environ, "FULLCAR_NO_PROGRESS": "1"})


def test_every_value_option_declares_its_domain():
    for job_module in (chaosmap, bifurcate, lyapunov):
        parser = job_module.build_parser()
        missing = [a.option_strings[0] for a in parser._actions if a.nargs != 0 and a.option_strings
                   and "--help" not in a.option_strings and getattr(a, "domain", None) is None]
        assert not missing, missing


def test_map_to_rerun(tmp_path):
    """--rrd: both maps (label, lambda1) as grid points in the recording, y outer and x inner, each
    point's text naming the label and lambda1 that the store holds for it."""
    from analysis.recording import CHAOSMAP, load_points, read_entities
    out, rrd = tmp_path / "map", tmp_path / "map.rrd"
    argv = ["--x", "alpha=0,58,180", "--y", "f=3.2,3.3", "--scheduler", "none", "--out", str(out), "--rrd", str(rrd)]
    assert cli.run(chaosmap.main, argv + RUNS) == 0
    ds = load(out / "map.zarr")
    pts = load_points(rrd, CHAOSMAP)
    assert sorted(pts) == ["label", "lambda1"]
    grid = np.stack([a.ravel() for a in np.meshgrid([0.0, 58.0, 180.0], [3.2, 3.3])], axis=1).astype(np.float32)
    for name in pts:
        np.testing.assert_array_equal(pts[name], grid)
    texts = [b.column("Points2D:labels").to_pylist() for b in read_entities(rrd)[f"{CHAOSMAP}/label/points"]
             if "Points2D:labels" in b.schema.names]
    texts = [t for batch in texts for row in batch if row for t in row]
    labels = [scan.LABEL_CODES[k] for k in ds["label"].values.ravel()]
    lam = ds["lambda1"].values.ravel()
    assert len(texts) == len(labels) == 6
    for text, label, value in zip(texts, labels, lam):
        assert text.startswith(label) and text.endswith(f"lambda1 = {value:.4g} 1/s"), (text, label, value)
