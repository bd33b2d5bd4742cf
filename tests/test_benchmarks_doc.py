"""benchmarks/record.py: a benchmark rewrites only its own section of docs/benchmarks.md, atomically."""

import importlib.util
import os
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "benchmarks.md"
BENCHMARKS = sorted(p.stem for p in (ROOT / "benchmarks").glob("bench_*.py"))
assert len(BENCHMARKS) >= 8, BENCHMARKS  # a glob that found nothing would make the loops below vacuous


def load_record():
    spec = importlib.util.spec_from_file_location("bench_record", ROOT / "benchmarks" / "record.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


record = load_record()
FIELDS = dict(when="2026-12-21 14:00 UTC", command="python benchmarks/bench_x.py", host="2 cores, a CPU",
              version="git abc1234")


@pytest.fixture
def doc(tmp_path, monkeypatch):
    """A copy of docs/benchmarks.md in an empty folder, with CRLF and non-ASCII bytes outside the
    sections to show they are kept as they are."""
    monkeypatch.delenv(record.ENV_SKIP, raising=False)
    monkeypatch.delenv(record.ENV_DOC, raising=False)
    path = tmp_path / "benchmarks.md"
    path.write_bytes(DOC.read_bytes() + "\r\nα = 58°, a CRLF line\r\n".encode())
    return path


def split(data: bytes, name: str):
    begin, end = (m.encode() for m in record.markers(name))
    i, j = data.index(begin) + len(begin), data.index(end)
    return data[:i], data[i:j], data[j:]


def test_every_benchmark_has_its_section_and_calls_record():
    text = DOC.read_text()
    for name in BENCHMARKS:
        begin, end = record.markers(name)
        assert text.count(begin) == 1 and text.count(end) == 1, name
        assert text.index(begin) < text.index(end), name
        src = (ROOT / "benchmarks" / f"{name}.py").read_text()
        assert re.search(rf"record\(\s*\"{name}\"", src), f"{name} does not record its result"
        assert "add_argument(" in src and "no_record" in src, f"{name} has no --no-record"


def test_record_replaces_only_its_own_section(doc):
    before = doc.read_bytes()
    rows = [("C callback", "182.4 k steps/s", "cost over none 9.9 %"), ("a | in a cell", 1.5, None)]
    assert record.record("bench_core", rows, ("quantity", "value", "ratio"), path=doc, **FIELDS) == doc
    after = doc.read_bytes()
    head0, _, tail0 = split(before, "bench_core")
    head1, body, tail1 = split(after, "bench_core")
    assert head1 == head0 and tail1 == tail0  # every other byte as it was, CRLF and all
    body = body.decode()
    assert body.startswith("\nLast run 2026-12-21 14:00 UTC: `python benchmarks/bench_x.py` (git abc1234); "
                           "2 cores, a CPU.\n\n| quantity | value | ratio |\n|---|---|---|\n")
    assert "| C callback | 182.4 k steps/s | cost over none 9.9 % |\n" in body
    assert "| a \\| in a cell | 1.5 |  |\n" in body
    # a second run replaces the first, nothing accumulates, the other sections are untouched
    record.record("bench_core", rows[:1], ("quantity", "value", "ratio"), path=doc, note="a note", **FIELDS)
    head2, body2, tail2 = split(doc.read_bytes(), "bench_core")
    assert (head2, tail2) == (head0, tail0)
    assert body2.decode().count("Last run") == 1 and body2.decode().rstrip().endswith("a note")
    for name in BENCHMARKS:
        if name != "bench_core":
            assert split(doc.read_bytes(), name)[1] == split(before, name)[1]


def test_the_write_is_atomic(doc, monkeypatch):
    """The new text goes to a temporary file of the same folder, then os.replace; a failure before
    the replace leaves the file and the folder as they were."""
    before = doc.read_bytes()
    calls = []
    real_replace = os.replace

    def spy(src, dst):
        src, dst = Path(src), Path(dst)
        calls.append((src, dst))
        assert src.parent == dst.parent and src != dst
        assert doc.read_bytes() == before  # the file itself is not written in place
        real_replace(src, dst)

    monkeypatch.setattr(record.os, "replace", spy)
    record.record("bench_sweep", [("rate", "400 k steps/s")], path=doc, **FIELDS)
    assert len(calls) == 1 and calls[0][1] == doc
    assert sorted(p.name for p in doc.parent.iterdir()) == ["benchmarks.md"]

    written = doc.read_bytes()

    def fail(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(record.os, "replace", fail)
    with pytest.raises(OSError):
        record.record("bench_sweep", [("rate", "1 k steps/s")], path=doc, **FIELDS)
    assert doc.read_bytes() == written
    assert sorted(p.name for p in doc.parent.iterdir()) == ["benchmarks.md"]


def test_a_missing_section_is_appended_and_bad_markers_refused(doc):
    before = doc.read_bytes()
    record.record("bench_new", [("x", "1")], path=doc, **FIELDS)
    after = doc.read_bytes()
    assert after.startswith(before)
    assert after[len(before):].decode().startswith("\n## `bench_new`\n\n<!-- bench_new:begin -->\nLast run")
    begin, end = record.markers("bench_core")
    doc.write_bytes(before + f"\n{begin}\n".encode())
    with pytest.raises(ValueError):
        record.record("bench_core", [("x", "1")], path=doc, **FIELDS)
    doc.write_bytes(f"{end}\n{begin}\n".encode())
    with pytest.raises(ValueError):
        record.record("bench_core", [("x", "1")], path=doc, **FIELDS)
    with pytest.raises(ValueError):  # a row of the wrong width
        record.table([("a",)], ("quantity", "value"))


def test_recording_can_be_switched_off(doc, monkeypatch):
    before = doc.read_bytes()
    assert record.record("bench_core", [("x", "1")], path=doc, enabled=False, **FIELDS) is None
    monkeypatch.setenv(record.ENV_SKIP, "1")
    assert record.record("bench_core", [("x", "1")], path=doc, **FIELDS) is None
    assert doc.read_bytes() == before
    monkeypatch.delenv(record.ENV_SKIP)
    monkeypatch.setenv(record.ENV_DOC, str(doc))
    assert record.record("bench_core", [("x", "1")], **FIELDS) == doc
    assert doc.read_bytes() != before


def test_the_machine_line(tmp_path):
    stat = tmp_path / "stat"
    stat.write_text("cpu  100 0 50 800 10 0 5 35 0 0\ncpu0 50 0 25 400 5 0 2 18 0 0\n")
    t0 = record.cpu_times(stat)
    assert t0 == (35, 1000)
    stat.write_text("cpu  200 0 100 1500 20 0 10 170 7 0\n")
    t1 = record.cpu_times(stat)
    assert t1 == (170, 2000)
    assert record.steal_share(t0, t1) == pytest.approx(0.135)
    assert record.steal_share(None, t1) is None and record.cpu_times(tmp_path / "none") is None
    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nvendor_id\t: AuthenticAMD\nmodel name\t: AMD  EPYC 7B13\n")
    assert record.cpu_model(info) == "AMD EPYC 7B13"
    line = record.machine()
    assert line.startswith(f"{os.cpu_count()} cores, ") and ("steal" in line)
