"""A benchmark's latest result, written into docs/benchmarks.md between markers of its own.

Each benchmark calls, at its end,

    record.record("bench_core", rows, columns=("quantity", "value", "ratio"))

which replaces what lies between the lines ``<!-- bench_core:begin -->`` and
``<!-- bench_core:end -->`` of docs/benchmarks.md (appending both, under a heading, if the file has
none) with a line naming the date, the command, the code (git), the machine (cores, CPU model, the
share of CPU time the host took, "steal" in /proc/stat, from this module's import to the write, and
the load average) and a Markdown table of `rows`. Every other byte of the file stays as it was.
The file is written atomically (a temporary file in the same folder, then os.replace) under an
exclusive lock on the folder, so two benchmarks finishing together do not lose each other's rows.

Not written when the benchmark runs with ``--no-record`` (see add_argument) or with
FULLCAR_BENCH_NO_RECORD=1 in the environment; FULLCAR_BENCH_DOC=PATH writes another file instead.
"""

from __future__ import annotations

import contextlib
import datetime
import fcntl
import os
import shlex
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Iterable, Sequence

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "benchmarks.md"
ENV_SKIP = "FULLCAR_BENCH_NO_RECORD"
ENV_DOC = "FULLCAR_BENCH_DOC"


def cpu_times(stat: str | Path = "/proc/stat") -> tuple[int, int] | None:
    """(steal, total) jiffies of all CPUs from /proc/stat's "cpu" line, or None where unreadable.
    The total is user + nice + system + idle + iowait + irq + softirq + steal (guest time is
    already counted in user)."""
    try:
        with open(stat) as f:
            for line in f:
                if line.startswith("cpu "):
                    v = [int(x) for x in line.split()[1:9]]
                    return (v[7] if len(v) > 7 else 0), sum(v)
    except (OSError, ValueError):
        pass
    return None


_START = cpu_times()  # the benchmark imports this module first thing: its run starts here


def start() -> None:
    """Start the steal measurement again (it starts when this module is imported)."""
    global _START
    _START = cpu_times()


def steal_share(since: tuple[int, int] | None = None, now: tuple[int, int] | None = None) -> float | None:
    """Share of all CPU time the host took from this machine between `since` (default: import or
    start()) and `now` (default: now); None where /proc/stat cannot tell."""
    since = _START if since is None else since
    now = cpu_times() if now is None else now
    if since is None or now is None or now[1] <= since[1]:
        return None
    return (now[0] - since[0]) / (now[1] - since[1])


def cpu_model(cpuinfo: str | Path = "/proc/cpuinfo") -> str:
    try:
        with open(cpuinfo) as f:
            for line in f:
                if line.lower().startswith(("model name", "hardware")):
                    return " ".join(line.split(":", 1)[1].split())
    except OSError:
        pass
    return "CPU model unknown"


def machine() -> str:
    """'2 cores, <CPU model>, the host took 3.1 % of the CPU time, load average 1.9'."""
    parts = [f"{os.cpu_count()} cores", cpu_model()]
    s = steal_share()
    parts.append("steal not measurable" if s is None else f"the host took {100 * s:.1f} % of the CPU time (steal)")
    with contextlib.suppress(OSError):
        parts.append(f"load average {os.getloadavg()[0]:.1f} at the end")
    return ", ".join(parts)


def code_version() -> str:
    """git describe of the checkout (with -dirty), and mujoco's version when it is loaded."""
    out = []
    try:
        r = subprocess.run(["git", "-C", str(ROOT), "describe", "--always", "--dirty"], capture_output=True,
                           text=True, timeout=10)
        if r.returncode == 0 and r.stdout.strip():
            out.append(f"git {r.stdout.strip()}")
    except (OSError, subprocess.SubprocessError):
        pass
    mj = sys.modules.get("mujoco")
    if mj is not None and getattr(mj, "__version__", None):
        out.append(f"mujoco {mj.__version__}")
    return ", ".join(out) or "version unknown"


def add_argument(parser) -> None:
    """--no-record on an argparse parser: measure and print only."""
    parser.add_argument("--no-record", action="store_true",
                        help="do not write the result into docs/benchmarks.md (also: FULLCAR_BENCH_NO_RECORD=1)")


def markers(name: str) -> tuple[str, str]:
    return f"<!-- {name}:begin -->", f"<!-- {name}:end -->"


def _cell(x) -> str:
    s = x if isinstance(x, str) else ("" if x is None else str(x))
    return " ".join(s.replace("|", "\\|").split())


def table(rows: Iterable[Sequence], columns: Sequence[str]) -> str:
    lines = ["| " + " | ".join(_cell(c) for c in columns) + " |", "|" + "---|" * len(columns)]
    for row in rows:
        row = list(row)
        if len(row) != len(columns):
            raise ValueError(f"a row of {len(row)} cells for {len(columns)} columns: {row!r}")
        lines.append("| " + " | ".join(_cell(c) for c in row) + " |")
    return "\n".join(lines)


def section(name: str, rows, columns, note: str | None = None, *, when: str | None = None,
            command: str | None = None, host: str | None = None, version: str | None = None) -> str:
    """The text between the markers: the run's line, the table, an optional note."""
    when = when or datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    command = command or shlex.join(["python", f"benchmarks/{Path(sys.argv[0]).name}", *sys.argv[1:]])
    host = host or machine()
    version = version or code_version()
    parts = [f"Last run {when}: `{command}` ({version}); {host}.", "", table(rows, columns)]
    if note:
        parts += ["", note.strip()]
    return "\n".join(parts)


def replace_section(text: str, name: str, body: str) -> str:
    """`text` with what lies between `name`'s marker lines replaced by `body`; the markers (and a
    heading) appended at the end when absent. Everything outside the two marker lines is kept."""
    begin, end = markers(name)
    if text.count(begin) > 1 or text.count(end) > 1:
        raise ValueError(f"{name}: its markers appear more than once")
    i, j = text.find(begin), text.find(end)
    if i < 0 and j < 0:
        sep = "" if not text or text.endswith("\n\n") else ("\n" if text.endswith("\n") else "\n\n")
        return f"{text}{sep}## `{name}`\n\n{begin}\n{body}\n{end}\n"
    if i < 0 or j < 0 or j < i:
        raise ValueError(f"{name}: begin and end markers missing or out of order")
    head = text[: i + len(begin)]
    return f"{head}\n{body}\n{text[j:]}"


def write_atomic(path: Path, data: bytes) -> None:
    """data into path through a temporary file of the same folder and os.replace (same mode)."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        with contextlib.suppress(FileNotFoundError):
            os.chmod(tmp, path.stat().st_mode & 0o7777)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def _locked(folder: Path):
    fd = os.open(folder, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # releases the lock


def record(name: str, rows: Iterable[Sequence], columns: Sequence[str] = ("quantity", "value"), *,
           note: str | None = None, path: str | Path | None = None, enabled: bool = True, **fields) -> Path | None:
    """Write `rows` (one sequence of cells per row, as many as `columns`) as `name`'s section of
    docs/benchmarks.md (or `path`, or $FULLCAR_BENCH_DOC); `fields` (when, command, host, version)
    override what the run's line says. Returns the file written, or None when recording is off
    (enabled=False, e.g. from --no-record, or FULLCAR_BENCH_NO_RECORD set)."""
    if not enabled or os.environ.get(ENV_SKIP, "") not in ("", "0"):
        return None
    path = Path(path or os.environ.get(ENV_DOC) or DOC)
    body = section(name, list(rows), columns, note, **fields)
    with _locked(path.parent):
        old = path.read_bytes().decode("utf-8") if path.exists() else ""
        write_atomic(path, replace_section(old, name, body).encode("utf-8"))
    print(f"recorded in {path}: {name}", file=sys.stderr)
    return path
