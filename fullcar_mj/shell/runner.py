"""One runner for the tiles of every scan (chaosmap, bifurcate, the lyapunov scan): in this process,
or on Dask distributed -- a LocalCluster started here, or an existing cluster (--scheduler).

The only module of the project that imports dask/distributed, and only when a cluster is asked
for: `python -m fullcar_mj.bifurcate` without --scheduler never loads it. A task is a module-level
function of studies.scan and plain data; a worker builds its own mujoco.batch and installs the
compiled callback in its own process (neither travels). Task keys are deterministic (the job's
settings fingerprint and the tile index), so a retried or a resubmitted tile is the same task; a
tile whose worker died is run again by the scheduler, with bit-identical results.
"""

from __future__ import annotations

import json
import logging
import os
import re
import socket
import sys
import time
from pathlib import Path
from typing import Callable, Iterable

from ..model import JobFailed, ParameterError
from . import cli

#: a tile that raised is retried this often (a worker that died is handled by the scheduler, which
#: runs the tile elsewhere up to distributed.scheduler.allowed-failures times)
RETRIES = 2
#: seconds to wait for a scheduler (--connect-timeout default)
CONNECT_TIMEOUT = 10.0
_ADDRESS = re.compile(r"^([a-z]+://)?[^\s/:]+:\d+$")


def add_arguments(p, *, default: str | None, local: bool = False) -> None:
    """--scheduler and --connect-timeout (and, for jobs whose default is a local cluster, --workers
    and --no-dashboard)."""
    g = p.add_argument_group("cluster (docs/chaosmap.md)")
    text = ("local (a Dask LocalCluster on this machine), none (in this process), a scheduler address "
            "tcp://HOST:PORT or a scheduler file")
    cli.option(g, "--scheduler", cli.Text(text), default=default,
               help=f"where the tiles run: {text} (default {default or 'in this process'})")
    cli.option(g, "--connect-timeout", cli.Real(0.1, 3600.0, unit="s"), default=CONNECT_TIMEOUT,
               help=f"seconds to wait for the scheduler and the local cluster (default {CONNECT_TIMEOUT:g})")
    if local:
        cli.option(g, "--workers", cli.Int(1, 1024), default=None,
                   help="worker processes of the local cluster, one thread each (default: cores)")
        g.add_argument("--no-dashboard", dest="dashboard", action="store_false",
                       help="start the local cluster without its dashboard")


def check_scheduler(text: str | None, option: str = "--scheduler") -> str | None:
    """None (in this process), "local", an address or an existing scheduler file; else one error."""
    if text is None or text == "none":
        return None
    if text == "local" or _ADDRESS.match(text):
        return text
    if Path(text).is_file():
        return text
    raise ParameterError(option, text, "local, none, an address tcp://HOST:PORT or an existing scheduler file",
                         "no such file")


#: what a Dask scheduler sends first on every connection: its handshake (msgpack, holding this key)
_HANDSHAKE_KEY = b"pickle-protocol"


def scheduler_file_address(path: str, option: str = "--scheduler") -> str:
    """The address in a Dask scheduler file (JSON with an "address"), or one error naming the file."""
    try:
        info = json.loads(Path(path).read_text())
        address = info["address"]
        if not isinstance(address, str) or not _ADDRESS.match(address):
            raise ValueError(address)
        return address
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError):
        raise ParameterError(option, path, "a Dask scheduler file (JSON with the scheduler's \"address\")",
                             "this file is not one") from None


def _what_answers(host: str, port: int, data: bytes, seconds: float) -> str:
    """What a service that sent `data` (maybe nothing) instead of a Dask handshake is, in words."""
    if data:
        return f"it sent {data[:24]!r}, not a Dask handshake"
    try:  # a web server (the dashboard's port 8787 is an easy typo for the scheduler's 8786) answers this
        with socket.create_connection((host, port), timeout=seconds) as sk:
            sk.settimeout(seconds)
            sk.sendall(b"GET / HTTP/1.0\r\nHost: " + host.encode() + b"\r\n\r\n")
            reply = sk.recv(64)
    except OSError:
        reply = b""
    if reply.startswith(b"HTTP/"):
        return "an HTTP server answers there (a Dask dashboard? the scheduler's own port is another, 8786 by default)"
    return "it accepted the connection but sent no Dask handshake"


def probe_scheduler(address: str, timeout: float, option: str = "--scheduler") -> None:
    """Refuse, within `timeout` seconds, an address where no Dask scheduler answers: the TCP connection
    and the scheduler's handshake (which it sends first on every connection) are both awaited with
    that deadline, so a silent listener or a web server is one error, not a hang in distributed.Client.
    Only tcp:// addresses are probed (tls:// and others are left to distributed)."""
    scheme, _, rest = address.rpartition("://")
    if scheme not in ("", "tcp"):
        return
    host, _, port = rest.rpartition(":")
    host = host.strip("[]")
    t0 = time.monotonic()
    deadline, wait_until = t0 + timeout, t0 + 0.75 * timeout  # the last quarter: to say what answers instead
    try:
        sk = socket.create_connection((host, int(port)), timeout=0.75 * timeout)
    except (OSError, ValueError) as e:
        raise ParameterError(option, address, "a reachable Dask scheduler",
                             f"none answered within {timeout:g} s: {e}") from None
    data = b""
    with sk:
        while _HANDSHAKE_KEY not in data and len(data) < 1 << 16:
            left = wait_until - time.monotonic()
            if left <= 0:
                break
            sk.settimeout(left)
            try:
                chunk = sk.recv(4096)
            except OSError:  # a timeout, or a reset
                break
            if not chunk:
                break
            data += chunk
    if _HANDSHAKE_KEY in data:
        return
    what = _what_answers(host, int(port), data, max(0.05, deadline - time.monotonic()))
    raise ParameterError(option, address, "a Dask scheduler", f"no Dask handshake within {timeout:g} s: {what}")


class Runner:
    """Executes tasks (a module-level function, one picklable argument each) in this process or on
    Dask; `with Runner(...) as r: r.run(fn, tasks, on_result)`. Closes what it started, also on
    errors and interrupts."""

    def __init__(self, scheduler: str | None = None, *, workers: int | None = None, dashboard: bool = True,
                 connect_timeout: float = CONNECT_TIMEOUT, option: str = "--scheduler"):
        self.scheduler = check_scheduler(scheduler, option)
        self.workers, self.dashboard, self.timeout, self.option = workers, dashboard, connect_timeout, option
        self.client = self.cluster = None
        self.dashboard_link = None

    @property
    def in_process(self) -> bool:
        return self.scheduler is None

    def __enter__(self) -> "Runner":
        try:
            self.start()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def start(self) -> None:
        if self.in_process:
            return
        import distributed
        try:
            if self.scheduler == "local":
                workers = self.workers or os.cpu_count() or 1
                self.cluster = distributed.LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                    dashboard_address="127.0.0.1:0" if self.dashboard else None, silence_logs=logging.ERROR,
                    worker_dashboard_address=None, timeout=self.timeout)
                self.client = distributed.Client(self.cluster, timeout=self.timeout)
                if self.dashboard:
                    self.dashboard_link = self.cluster.dashboard_link
                    print(f"Dask dashboard: {self.dashboard_link} (local cluster of {workers} worker processes, "
                          "1 thread each)", flush=True)
            else:
                address = scheduler_file_address(self.scheduler, self.option) if Path(self.scheduler).is_file() \
                    else self.scheduler
                probe_scheduler(address, self.timeout, self.option)
                self.client = distributed.Client(address, timeout=self.timeout)
        except ParameterError:
            raise
        except (OSError, TimeoutError, ValueError) as e:
            what = "a local cluster that starts" if self.scheduler == "local" else "a reachable Dask scheduler"
            first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            raise ParameterError(self.option, self.scheduler, what,
                                 f"none answered within {self.timeout:g} s: {first[:200]}") from None

    def close(self) -> None:
        client, cluster, self.client, self.cluster = self.client, self.cluster, None, None
        for thing in (client, cluster):
            if thing is not None:
                try:
                    thing.close()
                except Exception:  # closing after a failure: report the failure, not this
                    pass

    @property
    def parallelism(self) -> int:
        """Tasks that run at once: worker threads of the cluster (1 in this process)."""
        if self.in_process:
            return 1
        return max(1, sum(self.client.nthreads().values()))

    def run(self, fn: Callable, tasks: Iterable[tuple[str, object]], on_result: Callable[[str, object], None],
            *, retries: int = RETRIES) -> None:
        """fn(arg) for each (key, arg); on_result(key, result) as each finishes (in this process:
        in order, and `tasks` may be a generator that reads earlier results). A task error is raised
        here (after its retries); a task that kept killing its workers is a JobFailed."""
        if self.in_process:
            for key, arg in tasks:
                on_result(key, fn(arg))
            return
        import distributed
        futures = [self.client.submit(fn, arg, key=key, retries=retries, pure=False) for key, arg in tasks]
        try:
            for fut in distributed.as_completed(futures):
                try:
                    result = fut.result()
                except distributed.KilledWorker as e:
                    raise JobFailed(f"tile {fut.key} was lost with its worker too often: {e}") from None
                on_result(fut.key, result)
                fut.release()
        finally:
            for fut in futures:
                fut.release()


def describe(runner: Runner) -> dict:
    """What a job's metadata says about where its tiles ran (the results do not depend on it)."""
    if runner.in_process:
        return dict(scheduler="in process")
    return dict(scheduler=runner.scheduler, dask=_version("dask"), distributed=_version("distributed"),
                workers=runner.parallelism)


def _version(name: str) -> str | None:
    module = sys.modules.get(name)
    return getattr(module, "__version__", None)
