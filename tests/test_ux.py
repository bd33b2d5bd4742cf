"""What a user meets: help that lists only accepted options, conflicting options refused, the viewer
refused fast without a display, small progress output in redirected logs, outputs that do not touch
tracked files, a finished sweep without its checkpoint, and the Python API's exports."""

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import fullcar_mj as fc
from fullcar_mj import bifurcate, reproduce, sweep
from fullcar_mj.engine import stepped_sine
from fullcar_mj.shell import cli, output

ROOT = Path(__file__).resolve().parents[1]


def _run(args, env=None, timeout=120):
    return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, **(env or {})}, cwd=ROOT)


def test_help_lists_only_accepted_options_and_says_the_defaults():
    text = sweep.build_parser().format_help()
    assert "--f " not in text and "--f F" not in text          # the sweep sets f itself
    assert "--A" in text and "--alpha" in text
    text = bifurcate.build_parser().format_help()
    assert "0..359 deg" in text                                 # the default grid
    assert "paper" in text and "rigid" in text                  # --kinematics' choices


@pytest.mark.parametrize("argv, word", [
    (["--param", "f", "--values", "3.2", "--f", "3.0"], "--f"),
    (["--param", "k_sf", "--values", "1e4", "--set", "k_sf=2e4"], "--set k_sf"),
    (["--set", "m_s=1000", "--set", "m_s=1200"], "m_s is set twice"),
])
def test_conflicting_options_are_refused(argv, word, tmp_path, capsys):
    rc = cli.run(bifurcate.main, argv + ["--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert rc == 2 and word in err and err.count("\n") == 1, err


def test_negative_values_need_no_equals_sign(tmp_path):
    args = bifurcate.build_parser().parse_args(["--param", "beta", "--values", "-10,10", "--alpha", "-20"])
    assert list(args.values) == [-10.0, 10.0] and args.alpha == -20.0


@pytest.mark.parametrize("argv", [["fullcar_mj.replay"], ["fullcar_mj.replay", "--spawn", "--rrd", "x.rrd"],
                                  ["fullcar_mj.poincare", "--spawn"]])
def test_viewer_without_a_display_is_one_line_within_seconds(argv, tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    t = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", *argv], capture_output=True, text=True, timeout=60, env=env,
                       cwd=tmp_path, stdin=subprocess.DEVNULL)
    assert time.perf_counter() - t < 30
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "--rrd FILE" in r.stderr, r.stderr
    assert list(tmp_path.iterdir()) == []


def test_progress_in_a_redirected_log_stays_small(tmp_path):
    """stderr to a file: a line every 30 s at most, not a bar redrawn ten times a second."""
    env = {k: v for k, v in os.environ.items() if k != "FULLCAR_NO_PROGRESS"}
    log = tmp_path / "err.log"
    with open(log, "w") as f:
        r = subprocess.run([sys.executable, "-m", "fullcar_mj.bifurcate", "--start", "0", "--stop", "350",
                            "--num", "36", "--out", str(tmp_path / "b")], stderr=f, stdout=subprocess.DEVNULL,
                           env=env, cwd=ROOT, timeout=300)
    assert r.returncode == 0
    assert log.stat().st_size < 2000, log.read_text()


def test_reproduce_writes_to_an_untracked_folder_by_default():
    r = subprocess.run(["git", "-C", str(ROOT), "check-ignore", "-q", str(reproduce.DEFAULT_OUT / "REPORT.md")])
    assert r.returncode == 0, f"{reproduce.DEFAULT_OUT} is not ignored by git"


def test_versions_of_a_job_are_taken_when_it_starts(monkeypatch, tmp_path):
    """A job that writes tracked files must not call the tree dirty because of its own writes: every
    output's git state is the one at the job's start."""
    states = iter(["abc", "abc-dirty", "abc-dirty", "abc-dirty"])
    monkeypatch.setattr(output, "_versions_now", lambda: {"git_commit": next(states)})

    @cli.job
    def job(argv=None):
        first = output.metadata()["versions"]["git_commit"]
        second = output.metadata()["versions"]["git_commit"]
        assert first == second == "abc"
        return 0

    assert job() == 0
    assert output.versions()["git_commit"] == "abc-dirty"     # outside a job: as it is now


def test_a_finished_sweep_leaves_no_checkpoint_and_a_short_summary(tmp_path, capsys):
    out = tmp_path / "s"
    grid = ["--fmin", "3.0", "--fmax", "3.2", "--df", "0.05", "--dwell", "3.2", "--out", str(out)]
    assert cli.run(sweep.main, grid) == 0
    text = capsys.readouterr().out
    assert not (out / stepped_sine.CHECKPOINT_FILE).exists() and (out / "comparison.csv").exists()
    assert len(text.strip().splitlines()) <= 4 and "comparison.csv" in text, text


def test_python_api_exports():
    for name in ("simulate", "strobe", "lambda1", "spectrum", "linearize", "natural_frequencies", "period_map",
                 "tangent_map", "Params", "Road", "ParameterError", "DivergenceError"):
        assert hasattr(fc, name) and name in fc.__all__, name
    f = fc.natural_frequencies(fc.Params())
    assert f.shape == (7,) and np.all(np.diff(f) >= 0) and f[0] > 0


def test_a_bar_whose_work_stopped_early_ends_at_100_percent_saying_why(tmp_path):
    """Values that settle on a stable orbit stop early (periodic window of Fig. 4 at 180-200 deg):
    the bar ends at 100 % and says how many stopped, instead of ending short of its estimate."""
    env = {k: v for k, v in os.environ.items() if k != "FULLCAR_NO_PROGRESS"}
    log = tmp_path / "err.log"
    with open(log, "w") as f:
        r = subprocess.run([sys.executable, "-m", "fullcar_mj.bifurcate", "--values", "180,190,200",
                            "--out", str(tmp_path / "b")], stderr=f, stdout=subprocess.PIPE, text=True,
                           env=env, cwd=ROOT, timeout=300)
    assert r.returncode == 0 and "3 stopped early" in r.stdout, r.stdout
    lines = log.read_text().splitlines()
    assert "\r" not in log.read_text() and lines, lines  # a log gets lines, not a bar redrawn in place
    assert "100%" in lines[-1] and "3 values stopped early on a stable orbit" in lines[-1], lines
    counts = [ln.split("[")[0] for ln in lines]
    assert len(counts) == len(set(counts)), lines  # each state once: the final one not again on closing
