"""What a cluster or a batch system does to the jobs, beyond a terminal: a wrong service on the
scheduler's address, a file that is not a scheduler file, SIGTERM, damaged stores, odd paths."""

import contextlib
import http.server
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from fullcar_mj import bifurcate, chaosmap
from fullcar_mj.shell import cli

ROOT = Path(__file__).resolve().parents[1]
SMALL_MAP = ["--x", "alpha=0,58", "--y", "f=3.2,3.3", "--periods", "8", "--keep", "4", "--lyapunov-periods", "20"]


@contextlib.contextmanager
def silent_listener():
    """A TCP port on loopback that accepts connections and never says anything."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(8)
        held, stop = [], threading.Event()

        def accept():
            s.settimeout(0.1)
            while not stop.is_set():
                try:
                    held.append(s.accept()[0])
                except OSError:
                    pass
        th = threading.Thread(target=accept, daemon=True)
        th.start()
        try:
            yield f"tcp://127.0.0.1:{s.getsockname()[1]}"
        finally:
            stop.set()
            th.join()
            for c in held:
                c.close()


@contextlib.contextmanager
def http_server():
    """A web server on loopback (what the Dask dashboard's port holds)."""
    class Page(http.server.BaseHTTPRequestHandler):
        def do_GET(self):
            self.send_response(200)
            self.end_headers()
            self.wfile.write(b"<html>dashboard</html>")

        def log_message(self, *a):
            pass

    class Server(http.server.ThreadingHTTPServer):
        def handle_error(self, request, client_address):  # a client that hung up early: not our test's concern
            pass
    srv = Server(("127.0.0.1", 0), Page)
    th = threading.Thread(target=srv.serve_forever, daemon=True)
    th.start()
    try:
        yield f"tcp://127.0.0.1:{srv.server_address[1]}"
    finally:
        srv.shutdown()
        srv.server_close()
        th.join()


def one_line(capsys, rc, *words):
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for w in words:
        assert w in err, (w, err)
    return err


@pytest.mark.parametrize("service, words", [(silent_listener, ["no Dask handshake", "sent no Dask handshake"]),
                                            (http_server, ["no Dask handshake", "HTTP server"])],
                         ids=["silent listener", "HTTP server"])
@pytest.mark.parametrize("job", ["chaosmap", "bifurcate"])
def test_a_wrong_service_on_the_scheduler_address_is_one_line_within_the_timeout(service, words, job, tmp_path,
                                                                                  capsys):
    main, args = (chaosmap.main, SMALL_MAP) if job == "chaosmap" else \
        (bifurcate.main, ["--values", "1", "--periods", "2", "--keep", "1"])
    with service() as address:
        t0 = time.monotonic()
        rc = cli.run(main, args + ["--scheduler", address, "--connect-timeout", "2", "--out", str(tmp_path / "x")])
        took = time.monotonic() - t0
    err = one_line(capsys, rc, "--scheduler", address, *words)
    # the probe's deadline (2 s), plus the job's start and `import distributed` (up to 2-3 s on two
    # busy cores); without the probe distributed.Client waited for ever here
    assert took < 2 + 4, (took, err)
    assert not (tmp_path / "x").exists()


def test_a_file_that_is_not_a_scheduler_file_is_one_line(tmp_path, capsys):
    for text in ("# a README, not JSON\n", '{"type": "Scheduler"}', '{"address": 8786}'):
        bad = tmp_path / "scheduler.json"
        bad.write_text(text)
        rc = cli.run(chaosmap.main, SMALL_MAP + ["--scheduler", str(bad), "--out", str(tmp_path / "x")])
        one_line(capsys, rc, "--scheduler", "not one", "scheduler file")
        assert not (tmp_path / "x").exists()


def test_a_scheduler_file_of_a_wrong_service_is_probed_like_its_address(tmp_path, capsys):
    with silent_listener() as address:
        f = tmp_path / "scheduler.json"
        f.write_text('{"address": "%s"}' % address)
        rc = cli.run(chaosmap.main, SMALL_MAP + ["--scheduler", str(f), "--connect-timeout", "1",
                                                 "--out", str(tmp_path / "x")])
    one_line(capsys, rc, "--scheduler", "no Dask handshake")


def test_a_stiff_car_linearizes_and_its_wheel_hop_is_the_one_mass_estimate():
    """natural_frequencies takes no step and no steps_per_period, so a stiff tyre is no reason to
    refuse it (it once failed naming steps_per_period). With rigid-ish tyres (1e10 N/m) the wheel
    hops against its tyre alone: the top frequency is the one-mass estimate sqrt(k_eff/m_u)/(2 pi)
    of the static linearization (body coupling is 1e-5 of it)."""
    import math

    import fullcar_mj as fc
    from fullcar_mj.model import max_frequency
    stiff = fc.Params(k_tf=1e10, k_tr=1e10)
    top = fc.natural_frequencies(stiff)[-1]
    assert top == pytest.approx(max_frequency(stiff) / (2 * math.pi), rel=1e-4)
    assert fc.linearize(stiff).shape == (14, 14)


def run_job(module, *argv, timeout=300):
    env = {**os.environ, "FULLCAR_NO_PROGRESS": "1", "MPLBACKEND": "Agg"}
    return subprocess.run([sys.executable, "-m", module, *argv], capture_output=True, env=env, cwd=ROOT,
                          timeout=timeout)


def test_a_path_of_undecodable_bytes_works_or_is_one_line(tmp_path):
    """Any name the OS accepts: a folder whose name is not UTF-8 gets the outputs (and is printed
    as its bytes); rerun, which writes UTF-8 paths only, refuses one in one line."""
    odd = os.fsdecode(os.fsencode(tmp_path) + b"/caf\xe9-\xff")  # Latin-1 bytes: a str with surrogates
    r = run_job("fullcar_mj.timeresponse", "--start", "1", "--stop", "2", "--out", odd)
    assert r.returncode == 0 and b"Traceback" not in r.stderr, r.stderr.decode(errors="replace")
    assert sorted(os.listdir(odd)) == ["timeresponse.npz", "timeresponse.png"]
    assert os.fsencode(odd) in r.stdout  # the bytes of the name, not a replacement character
    r = run_job("fullcar_mj.replay", "--duration", "1", "--rrd", odd + ".rrd")
    assert r.returncode == 2 and r.stderr.count(b"\n") == 1 and b"UTF-8" in r.stderr, r.stderr
    assert not os.path.exists(odd + ".rrd")


def test_a_finished_run_leaves_no_lock_file_and_a_held_folder_is_still_refused(tmp_path):
    from fullcar_mj.shell import output
    folder = tmp_path / "out"
    output.claim(folder)
    held = subprocess.run([sys.executable, "-c", "import sys; from fullcar_mj.shell import output; "
                           f"output.claim({str(folder)!r})"], capture_output=True, text=True, cwd=ROOT)
    assert held.returncode != 0 and "locked by pid" in held.stderr, held.stderr
    output.release_claims()
    assert list(folder.iterdir()) == []  # the lock went with the run
    again = subprocess.run([sys.executable, "-c", "from fullcar_mj.shell import output; "
                            f"output.claim({str(folder)!r}); output.release_claims()"], cwd=ROOT)
    assert again.returncode == 0 and list(folder.iterdir()) == []


# ------------------------------------------------------------------------------------------------
# SIGTERM: what timeout, SLURM, Kubernetes and docker stop send


def start_job(module, *argv):
    env = {**os.environ, "FULLCAR_NO_PROGRESS": "1", "MPLBACKEND": "Agg"}
    return subprocess.Popen([sys.executable, "-m", module, *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env=env, cwd=ROOT, text=True)


def terminate_when(p, ready, timeout=240):
    """SIGTERM to p once ready() holds; its (rc, stdout, stderr)."""
    t0 = time.monotonic()
    while not ready():
        assert p.poll() is None, ("the job ended before it could be terminated", p.communicate())
        assert time.monotonic() - t0 < timeout, "the job never got ready"
        time.sleep(0.05)
    p.send_signal(15)
    out, err = p.communicate(timeout=120)
    return p.returncode, out, err


def hidden(folder):
    return [q.name for q in Path(folder).rglob(".*") if q.name != ".fullcar-mj.lock"]


def same_npz(a, b, skip=("meta",)):
    import numpy as np
    with np.load(a) as x, np.load(b) as y:
        assert sorted(x.files) == sorted(y.files)
        for k in x.files:
            if k not in skip:
                assert np.array_equal(x[k], y[k], equal_nan=x[k].dtype.kind == "f"), k


@pytest.mark.slow  # three runs each; the default suite terminates bifurcate and replay
def test_sigterm_to_bifurcate_keeps_the_finished_blocks_and_resume_is_bit_identical(tmp_path):
    import numpy as np
    args = ["--param", "alpha", "--start", "0", "--stop", "350", "--num", "40", "--periods", "160", "--keep", "8",
            "--no-early-exit", "--threads", "1"]
    ref, part = tmp_path / "ref", tmp_path / "part"
    assert run_job("fullcar_mj.bifurcate", *args, "--out", str(ref)).returncode == 0
    p = start_job("fullcar_mj.bifurcate", *args, "--out", str(part))
    rc, out, err = terminate_when(p, lambda: (part / "bifurcation.npz").exists())
    assert rc == 143 and "terminated (SIGTERM)" in err and err.count("\n") == 1 and "Traceback" not in err, err
    assert "kept the" in out and "--resume" in out, out
    with np.load(part / "bifurcation.npz") as z:
        kept = int(z["done"].sum())
    assert 0 < kept < 40 and hidden(part) == [] and not (part / ".fullcar-mj.lock").exists()
    r = run_job("fullcar_mj.bifurcate", *args, "--resume", "--out", str(part))
    assert r.returncode == 0, r.stderr
    same_npz(ref / "bifurcation.npz", part / "bifurcation.npz")
    changed = [("120" if a == "160" else a) for a in args]  # --periods 120: other numbers, refused
    other = run_job("fullcar_mj.bifurcate", *changed, "--resume", "--out", str(part))
    assert other.returncode == 2 and b"--resume" in other.stderr and b"periods" in other.stderr, other.stderr


@pytest.mark.slow  # three runs each; the default suite terminates bifurcate and replay
def test_sigterm_to_a_sweep_keeps_what_the_time_checkpoint_saved_and_resume_is_bit_identical(tmp_path):
    args = ["--fmin", "3.0", "--fmax", "3.6", "--df", "0.03", "--dwell", "8", "--no-early-exit", "--threads", "1"]
    ref, part = tmp_path / "ref", tmp_path / "part"
    assert run_job("fullcar_mj.sweep", *args, "--out", str(ref)).returncode == 0
    p = start_job("fullcar_mj.sweep", *args, "--checkpoint-seconds", "0.5", "--out", str(part))
    rc, out, err = terminate_when(p, lambda: (part / "checkpoint.npz").exists())
    assert rc == 143 and "terminated (SIGTERM)" in err and "Traceback" not in err, err
    assert "continue with --resume" in out and hidden(part) == [], (out, hidden(part))
    r = run_job("fullcar_mj.sweep", *args, "--resume", "--out", str(part))
    assert r.returncode == 0, r.stderr
    same_npz(ref / "sweep.npz", part / "sweep.npz")


def test_sigterm_to_bifurcate_ends_it_in_one_line_keeping_the_finished_blocks(tmp_path):
    """The default suite's SIGTERM check (the slow suite also resumes and compares bit for bit):
    exit 143 in one line, the finished blocks in bifurcation.npz marked done, no hidden file, no lock."""
    import numpy as np
    part = tmp_path / "part"
    p = start_job("fullcar_mj.bifurcate", "--param", "alpha", "--start", "0", "--stop", "350", "--num", "40",
                  "--periods", "160", "--keep", "8", "--no-early-exit", "--threads", "1", "--out", str(part))
    rc, out, err = terminate_when(p, lambda: (part / "bifurcation.npz").exists())
    assert rc == 143 and "terminated (SIGTERM)" in err and err.count("\n") == 1 and "Traceback" not in err, err
    assert "kept the" in out and "--resume" in out, out
    with np.load(part / "bifurcation.npz") as z:
        done, q = z["done"], z["q"]
    assert 0 < done.sum() < 40 and np.isfinite(q[done]).all() and np.isnan(q[~done]).all()
    assert hidden(part) == [] and not (part / ".fullcar-mj.lock").exists()


def test_sigterm_to_replay_leaves_no_temporary_recording(tmp_path):
    rrd = tmp_path / "long.rrd"
    p = start_job("fullcar_mj.replay", "--duration", "3000", "--rrd", str(rrd))
    rc, out, err = terminate_when(p, lambda: any(tmp_path.glob(".long.rrd.*")))
    assert rc == 143 and "terminated (SIGTERM)" in err, err
    assert list(tmp_path.iterdir()) == []  # neither the recording nor its hidden temporary file


@pytest.mark.slow  # three runs each; the default suite terminates bifurcate and replay
def test_sigterm_to_chaosmap_keeps_its_tiles_and_resume_is_bit_identical(tmp_path):
    import zarr
    args = ["--x", "alpha=0:350:6", "--y", "f=3.1,3.2,3.3", "--periods", "100", "--keep", "8",
            "--lyapunov-periods", "20", "--tile-points", "3", "--scheduler", "none", "--no-early-exit"]
    ref, part = tmp_path / "ref", tmp_path / "part"
    assert run_job("fullcar_mj.chaosmap", *args, "--out", str(ref)).returncode == 0

    def some_tiles():
        try:
            return 0 < zarr.open_group(part / "map.zarr", mode="r")["done"][:].sum()
        except Exception:  # noqa: BLE001 - the store is being created
            return False
    p = start_job("fullcar_mj.chaosmap", *args, "--out", str(part))
    rc, out, err = terminate_when(p, some_tiles)
    assert rc == 143 and "terminated (SIGTERM)" in err and "Traceback" not in err, err
    assert "--resume" in out
    r = run_job("fullcar_mj.chaosmap", *args, "--resume", "--out", str(part))
    assert r.returncode == 0, r.stderr
    a, b = zarr.open_group(ref / "map.zarr", mode="r"), zarr.open_group(part / "map.zarr", mode="r")
    for name, _ in a.arrays():
        import numpy as np
        assert np.array_equal(a[name][:], b[name][:], equal_nan=a[name].dtype.kind == "f"), name


# ------------------------------------------------------------------------------------------------
# a chaos-map store damaged on disk


MAP = ["--x", "alpha=0:300:6", "--y", "f=3.1,3.2", "--periods", "60", "--keep", "8", "--lyapunov-periods", "20",
       "--tile-points", "3", "--scheduler", "none", "--no-early-exit"]


@pytest.fixture(scope="module")
def map_store(tmp_path_factory):
    out = tmp_path_factory.mktemp("map") / "m"
    assert cli.run(chaosmap.main, MAP + ["--out", str(out)]) == 0
    return out


def store_arrays(path):
    import numpy as np
    import zarr
    g = zarr.open_group(path, mode="r")
    return {name: np.asarray(a[:]) for name, a in g.arrays()}


@pytest.mark.parametrize("damage", ["delete", "truncate"])
def test_a_damaged_chunk_is_found_said_and_recomputed_bit_identically(damage, map_store, tmp_path, capsys):
    import shutil

    import numpy as np
    out = tmp_path / "m"
    shutil.copytree(map_store, out)
    chunk = out / "map.zarr" / "lambda1" / "1.1"
    assert chunk.is_file()
    if damage == "delete":
        chunk.unlink()
    else:
        chunk.write_bytes(chunk.read_bytes()[:7])
    rc = cli.run(chaosmap.main, MAP + ["--verify", "--out", str(out)])
    said = capsys.readouterr().out
    assert rc == 1 and "1 damaged tile" in said and "tile 1,1" in said and "3 of 4 tiles" in said, said
    assert (chunk.exists() if damage == "truncate" else not chunk.exists())  # --verify changes nothing
    assert cli.run(chaosmap.main, MAP + ["--resume", "--out", str(out)]) == 0
    said = capsys.readouterr().out
    assert "1 damaged tile" in said and "to be computed again" in said and "computed 1 tiles, 3 were done" in said, said
    want, got = store_arrays(map_store / "map.zarr"), store_arrays(out / "map.zarr")
    for name in want:
        assert np.array_equal(want[name], got[name], equal_nan=want[name].dtype.kind == "f"), name
    assert cli.run(chaosmap.main, MAP + ["--verify", "--out", str(out)]) == 0
    assert "4 of 4 tiles complete and intact, nothing damaged" in capsys.readouterr().out


def test_a_periodic_point_without_lambda1_is_damage(map_store, tmp_path, capsys):
    """A chunk replaced by one of NaNs (a store written by something else, or bits lost) is readable,
    but a periodic point with no lambda1 cannot come from the job: that tile is computed again."""
    import shutil

    import numpy as np
    import zarr
    out = tmp_path / "m"
    shutil.copytree(map_store, out)
    g = zarr.open_group(out / "map.zarr", mode="r+")
    label, period = g["label"][:], g["period"][:]
    periodic = np.argwhere((label == 1) & (period > 0))
    assert periodic.size, "the grid has no periodic point to damage"
    y, x = periodic[0]
    lam = g["lambda1"][:]
    lam[y, x] = np.nan
    g["lambda1"][:] = lam
    rc = cli.run(chaosmap.main, MAP + ["--verify", "--out", str(out)])
    assert rc == 1 and "a periodic point has no lambda1" in capsys.readouterr().out


def test_from_a_recording_still_being_written_is_said_as_such(tmp_path, capsys):
    """A recording gets its name only when complete (it is written to a hidden temporary file):
    --from its name, or from that temporary file, says that a run is still writing it."""
    from fullcar_mj import poincare
    tmp = tmp_path / ".run.rrd.x1y2z3.tmp"
    tmp.write_bytes(b"\x00" * 64)  # what a writer has so far
    for given in (tmp_path / "run.rrd", tmp):
        rc = cli.run(poincare.main, ["--from", str(given), "--out", str(tmp_path / "p")])
        one_line(capsys, rc, "--from", "still being written")
    tmp.unlink()
    rc = cli.run(poincare.main, ["--from", str(tmp_path / "run.rrd"), "--out", str(tmp_path / "p")])
    err = one_line(capsys, rc, "--from")
    assert "still being written" not in err  # an absent recording is just absent


@pytest.mark.slow  # three runs each; the default suite terminates bifurcate and replay
def test_sigterm_to_the_lyapunov_scan_keeps_its_blocks_and_resume_is_bit_identical(tmp_path):
    args = ["--param", "alpha", "--start", "0", "--stop", "350", "--num", "36", "--transient", "10", "--duration",
            "15", "--segments", "4", "--no-early-exit", "--threads", "1"]
    ref, part = tmp_path / "ref", tmp_path / "part"
    assert run_job("fullcar_mj.lyapunov", *args, "--out", str(ref)).returncode == 0
    p = start_job("fullcar_mj.lyapunov", *args, "--out", str(part))
    rc, out, err = terminate_when(p, lambda: (part / "lyapunov_alpha.partial.npz").exists())
    assert rc == 143 and "terminated (SIGTERM)" in err and "Traceback" not in err, err
    assert "continue with --resume" in out, out
    r = run_job("fullcar_mj.lyapunov", *args, "--resume", "--out", str(part))
    assert r.returncode == 0, r.stderr
    same_npz(ref / "lyapunov_alpha.npz", part / "lyapunov_alpha.npz")
    assert not (part / "lyapunov_alpha.partial.npz").exists()  # whole: nothing left to resume
