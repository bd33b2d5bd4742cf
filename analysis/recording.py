"""Read back a rerun recording (.rrd) written by fullcar_mj (rerun + numpy only; no MuJoCo).

    rec = load_trajectory("run.rrd")
    rec.t (N,), rec.q (N, 7), rec.qdot (N, 7), rec.road (N, 4), rec.meta (dict)

This module defines the recording format that fullcar_mj.jobs.rerun_log writes: the marker, the
property and the entity paths. The exact state lives in float64 scalar columns (docs/recording.md):
/state/t, /state/q/<coord>, /state/qdot/<coord>, /state/road/<corner>, aligned by the ``sample``
sequence timeline; the coordinate names come from the recording itself (its metadata's
``state_order``, else the entities present). The file must carry the project's marker (recording
property ``fullcar_mj``); missing, corrupt and foreign files raise FileNotFoundError / ValueError
with a one-line message that names the file.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: identifies a recording made by this project (stored in the recording property PROPERTY)
MARKER = "fullcar-mj/recording/v1"
PROPERTY = "fullcar_mj"
_PROPERTY_PATH = f"/__properties/{PROPERTY}"
#: entity roots: the exact state, the 3-D scene, point clouds, the metadata document
STATE, WORLD, POINCARE, BIFURCATION, META = "/state", "/world", "/poincare", "/bifurcation", "/meta"

__all__ = ["MARKER", "PROPERTY", "RecordedTrajectory", "load_trajectory", "load_points", "read_chunks",
           "read_entities", "read_meta"]


@dataclass(frozen=True)
class RecordedTrajectory:
    t: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    road: np.ndarray
    meta: dict = field(default_factory=dict)
    sample: np.ndarray | None = None

    @property
    def state(self) -> np.ndarray:
        return np.concatenate([self.q, self.qdot], axis=1)


def read_chunks(path) -> list:
    """All chunks of the recording in `path` (errors name the file)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such recording file")
    try:
        from rerun.chunk import RrdReader

        with warnings.catch_warnings():  # a file without footer (truncated, or old) is still scanned
            warnings.filterwarnings("ignore", message=".*no footer.*")
            chunks = list(RrdReader(str(path)).stream().to_chunks())
    except Exception as e:  # rerun raises various errors for garbage; reduce them to one line
        first = (str(e).strip().splitlines() or [type(e).__name__])[0]
        raise ValueError(f"{path}: not a readable rerun recording ({first[:200]})") from None
    if not chunks:
        raise ValueError(f"{path}: not a readable rerun recording (no data in it)")
    return chunks


def read_entities(path, chunks=None) -> dict:
    """{entity_path: [pyarrow.RecordBatch, ...]} of the recording."""
    out: dict = {}
    for ch in (read_chunks(path) if chunks is None else chunks):
        b = ch.to_record_batch()
        ent = (b.schema.metadata or {}).get(b"rerun:entity_path", b"").decode()
        out.setdefault(ent, []).append(b)
    return out


def _first_string(batches, column):
    for b in batches:
        if column in b.schema.names:
            for v in b.column(column).to_pylist():
                if v:
                    return v[0] if isinstance(v, list) else v
    return None


def read_meta(path, entities=None) -> dict:
    """The metadata dict stored by the project; ValueError if the file lacks the project marker."""
    entities = read_entities(path) if entities is None else entities
    props = entities.get(_PROPERTY_PATH, [])
    marker = _first_string(props, "marker")
    if marker != MARKER:
        found = f"marker {marker!r}" if marker else "no fullcar_mj marker"
        raise ValueError(f"{path}: not a fullcar_mj recording ({found}; expected {MARKER!r})")
    text = _first_string(props, "meta")
    try:
        return json.loads(text) if text else {}
    except json.JSONDecodeError:
        raise ValueError(f"{path}: fullcar_mj recording with unreadable metadata JSON") from None


def _children(entities, root: str) -> list[str]:
    """Names of the entities directly under root, in the order they first appear."""
    out = []
    for ent in entities:
        if ent.startswith(root + "/"):
            name = ent[len(root) + 1:].split("/")[0]
            if name not in out:
                out.append(name)
    return out


def _scalar_series(path, entities, ent) -> tuple[np.ndarray, np.ndarray]:
    """(sample, values) of a single-scalar entity, sorted by sample."""
    batches = [b for b in entities.get(ent, []) if "Scalars:scalars" in b.schema.names and "sample" in b.schema.names]
    if not batches:
        raise ValueError(f"{path}: fullcar_mj recording without the exact-state column {ent}")
    samples, values = [], []
    for b in batches:
        s = b.column("sample").to_numpy(zero_copy_only=False)
        col = b.column("Scalars:scalars")
        lens = np.diff(col.offsets.to_numpy())
        if np.any(lens != 1):
            raise ValueError(f"{path}: {ent} holds {lens.max()} scalars per row, expected 1")
        samples.append(np.asarray(s, np.int64))
        values.append(col.values.to_numpy(zero_copy_only=False).astype(np.float64, copy=False))
    s, v = np.concatenate(samples), np.concatenate(values)
    order = np.argsort(s, kind="stable")
    return s[order], v[order]


def load_trajectory(path) -> RecordedTrajectory:
    """t, q, qdot, road (exact float64) and meta of a trajectory recording written by fullcar_mj."""
    entities = read_entities(path)
    meta = read_meta(path, entities)
    sample, t = _scalar_series(path, entities, f"{STATE}/t")
    if len(np.unique(sample)) != len(sample):
        raise ValueError(f"{path}: duplicate samples in /state/t (several trajectories in one file?)")

    def column(ent):
        s, v = _scalar_series(path, entities, ent)
        if not np.array_equal(s, sample):
            raise ValueError(f"{path}: {ent} is not aligned with /state/t ({len(s)} vs {len(sample)} samples)")
        return v

    coords = meta.get("state_order") or _children(entities, f"{STATE}/q")
    corners = _children(entities, f"{STATE}/road")
    if not coords or not corners:
        raise ValueError(f"{path}: fullcar_mj recording without the exact state ({STATE}/q, {STATE}/road)")
    q = np.stack([column(f"{STATE}/q/{c}") for c in coords], axis=1)
    qdot = np.stack([column(f"{STATE}/qdot/{c}") for c in coords], axis=1)
    road = np.stack([column(f"{STATE}/road/{c}") for c in corners], axis=1)
    return RecordedTrajectory(t=t, q=q, qdot=qdot, road=road, meta=meta, sample=sample)


def load_points(path, root: str = POINCARE) -> dict:
    """{coord: (M, 2) float32 positions} of the point clouds under root (/poincare or /bifurcation)."""
    entities = read_entities(path)
    read_meta(path, entities)
    out = {}
    for c in _children(entities, root):
        for b in entities.get(f"{root}/{c}/points", []):
            if "Points2D:positions" in b.schema.names:
                col = b.column("Points2D:positions")
                for row in col.to_pylist():
                    if row:
                        out[c] = np.asarray(row, np.float32)
    return out
