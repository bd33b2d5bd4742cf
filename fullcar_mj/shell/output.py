"""Output files: the metadata every file carries, and atomic writes (a crash never leaves half a file)."""

from __future__ import annotations

import contextlib
import csv
import datetime
import fcntl
import hashlib
import io
import json
import os
import platform
import shlex
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Iterator

import mujoco
import numpy as np
import scipy

from ..engine import callback
from ..model import ParameterError


def _git_commit() -> str | None:
    try:
        here = Path(__file__).resolve().parent
        out = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=5)
        dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5)
        if out.returncode == 0:
            return out.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        pass
    return None


#: versions as they were when the running job started (output.begin_run): a job that writes
#: tracked files must not call its own source tree "-dirty" because of what it wrote
_SNAPSHOT: list = []


def begin_run() -> None:
    """Take the versions (and the git state) now, for every output of the job that starts."""
    _SNAPSHOT.append(_versions_now())


def end_run() -> None:
    if _SNAPSHOT:
        _SNAPSHOT.pop()


def versions() -> dict:
    """The versions of what determines results; within a job, as they were when it started."""
    return dict(_SNAPSHOT[0]) if _SNAPSHOT else _versions_now()


def _versions_now() -> dict:
    from .. import __version__
    return {
        "fullcar_mj": __version__, "git_commit": _git_commit(),
        "mujoco": mujoco.__version__, "mujoco_headers_of_callback": callback.HEADER_VERSION,
        "numpy": np.__version__, "scipy": scipy.__version__, "python": platform.python_version(),
    }


def command_line(module: str, argv: list[str] | None = None) -> str:
    """The command that ran `python -m module` with argv (default: this process's arguments)."""
    return shlex.join(["python", "-m", module, *(sys.argv[1:] if argv is None else argv)])


def timestamp() -> str:
    """Now, UTC, to the second (ISO 8601): the "created" time of every output."""
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def metadata(command: str | None = None, **fields) -> dict:
    """Metadata for an output file: the given fields plus command line, time and versions."""
    return {
        "command": command or shlex.join([Path(sys.executable).name, *sys.orig_argv[1:]]),
        "created": timestamp(),
        "versions": versions(),
        **fields,
    }


def json_default(x):
    """numpy arrays and scalars as JSON (json.dumps' `default`): the one conversion of every output."""
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"not JSON serializable: {type(x).__name__}")


def to_json(meta: dict) -> str:
    return json.dumps(meta, default=json_default, sort_keys=False)


def fingerprint(settings: dict) -> str:
    """A digest of what determines a run's numbers (a store or a checkpoint made with other
    settings is refused): SHA-256 of the settings as sorted JSON."""
    return hashlib.sha256(json.dumps(settings, sort_keys=True, default=json_default).encode()).hexdigest()


def check_target(path) -> Path:
    """path, if a file may be written there: new, or an existing regular file (never a device, a
    folder or a symbolic link, which an atomic rename would replace)."""
    path = Path(path)
    if path.is_symlink() or (path.exists() and not path.is_file()):
        kind = "a symbolic link" if path.is_symlink() else "a folder" if path.is_dir() else "not a regular file"
        raise ParameterError("output file", str(path), "a new name or an existing regular file", f"it is {kind}")
    return path


def nearest_existing(path) -> Path:
    """The deepest existing folder on the way to path (path itself if it exists)."""
    existing = Path(path).absolute()
    while True:
        try:
            if existing.exists():
                return existing
        except OSError:  # a name too long for the file system: not there either
            pass
        existing = existing.parent


def check_folder(folder) -> Path:
    """Make sure outputs can be written into `folder` before any compute is spent, without
    creating anything: it is a folder or a new name, every existing part of its path is a folder,
    the deepest existing one is writable, and each name fits the file system. Errors name the
    folder, in one line."""
    folder = Path(folder)
    if not str(folder).strip():
        raise ParameterError("--out", str(folder), "a folder name", "empty")
    limit = os.pathconf("/", "PC_NAME_MAX")
    long = [part for part in folder.parts if len(os.fsencode(part)) > limit]  # the bytes the OS gets
    if long:
        raise ParameterError("--out", str(folder), f"names of at most {limit} bytes", f"{long[0][:40]}... is longer")
    if folder.exists() and not folder.is_dir():
        raise ParameterError("--out", str(folder), "a folder (or a new name)", "it is an existing file")
    existing = nearest_existing(folder)
    if not existing.is_dir():
        raise ParameterError("--out", str(folder), "a path through folders", f"{existing} is a file")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise ParameterError("--out", str(folder), "a folder this user can write to", f"{existing} is not writable")
    return folder


# Output folders held by this process: (folder, lock file descriptor, whether we created it).
_CLAIMS: list[tuple[Path, int, bool]] = []
LOCK = ".fullcar-mj.lock"


def claim(folder, outputs: tuple = (), *, resume: bool = False) -> Path:
    """Take `folder` for this run before computing: checked (check_folder), created, and locked,
    so a second run into the same folder is refused instead of mixing its files with ours; the
    `outputs` an earlier run left there are removed (unless resuming it), so an interrupted run
    never leaves another run's figure beside its own partial data. Released by cli.job."""
    folder = check_folder(folder)
    created = not folder.exists()
    folder.mkdir(parents=True, exist_ok=True)
    while True:
        fd = os.open(folder / LOCK, os.O_CREAT | os.O_RDWR, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.read(fd, 64).decode(errors="replace").strip() or "another process"
            os.close(fd)
            raise ParameterError("--out", str(folder), "a folder no other run is writing into",
                                 f"it is locked by {holder}") from None
        try:  # the run that held it may have removed the file between our open and our lock
            if os.stat(folder / LOCK).st_ino == os.fstat(fd).st_ino:
                break
        except FileNotFoundError:
            pass
        os.close(fd)
    os.ftruncate(fd, 0)
    os.write(fd, f"pid {os.getpid()}".encode())
    _CLAIMS.append((folder, fd, created))
    if not resume:
        for name in outputs:
            for old in [folder / name, *folder.glob(f".{name}.*.tmp")]:
                old.unlink(missing_ok=True)
    return folder


def claims_held() -> int:
    return len(_CLAIMS)


def release_claims(mark: int = 0, ok: bool = True) -> None:
    """Unlock the folders claimed after `mark` and remove their lock files (while still holding
    the lock: a run waiting to claim the folder then checks that the file it locked is still the
    one there); a folder created by a run that failed is removed again if it is left empty."""
    while len(_CLAIMS) > mark:
        folder, fd, created = _CLAIMS.pop()
        try:
            (folder / LOCK).unlink(missing_ok=True)
            if not ok and created and not any(folder.iterdir()):
                folder.rmdir()
        except OSError:  # a folder removed or made read-only under us: nothing left to tidy
            pass
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)


@contextlib.contextmanager
def replacing(path) -> Iterator[Path]:
    """A temporary file next to `path`, renamed onto it when the block ends without an error and
    removed otherwise: a crash or a full disk never leaves half a file under the final name."""
    path = check_target(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; outputs get the usual permissions
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _atomic(path: Path, write) -> Path:
    with replacing(path) as tmp, open(tmp, "wb") as f:
        write(f)
        f.flush()
        os.fsync(f.fileno())
    return Path(path)


def save_npz(path, meta: dict, **arrays) -> Path:
    """np.savez to path atomically, with meta stored as a JSON string under 'meta'."""
    return _atomic(path, lambda f: np.savez(f, meta=np.array(to_json(meta)), **arrays))


def save_bytes(path, data: bytes) -> Path:
    return _atomic(path, lambda f: f.write(data))


def save_csv(path, rows: list, header: list) -> Path:
    """A CSV file (header, then rows) written atomically."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows(rows)
    return save_bytes(path, buf.getvalue().encode())


def save_json(path, obj: dict) -> Path:
    return _atomic(path, lambda f: f.write((json.dumps(obj, default=json_default, indent=2) + "\n").encode()))


def save_figure(fig, path, meta: dict) -> Path:
    """A PNG with the metadata JSON in its Description text chunk."""
    return _atomic(path, lambda f: fig.savefig(f, format="png", dpi=130,
                                               metadata={"Description": to_json(meta)}))


def load_meta(npz) -> dict:
    return json.loads(str(npz["meta"]))


def load_partial(path, expected: dict, *, option: str = "--resume", ignore: tuple = ("threads",)) -> dict | None:
    """The arrays (and `meta`) of the npz an interrupted run left at `path`, if it was made with the
    same settings: every field of `expected` but `ignore` (what does not change the numbers) equal
    in its metadata, compared as JSON. None when there is no such file; a ParameterError naming
    `option` when it cannot be read or was made with other settings."""
    path = Path(path)
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        meta = json.loads(str(arrays.pop("meta")))
    except (OSError, ValueError, KeyError, EOFError) as e:
        raise ParameterError(option, str(path), "an output of an interrupted run of this job",
                             f"it cannot be read ({type(e).__name__})") from None
    norm = json.loads(to_json({k: v for k, v in expected.items() if k not in ignore}))
    diff = [k for k, v in norm.items() if meta.get(k) != v]
    if diff:
        raise ParameterError(option, str(path), "an output made with the same settings",
                             "it was made with other " + ", ".join(diff) + f"; run without {option} to replace it")
    return dict(arrays, meta=meta)
