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
