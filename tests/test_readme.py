"""The README: its first two commands, and its "Using it from Python" example run as written."""

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def test_the_readme_is_a_short_users_document():
    """At most 200 lines: what it is, the two commands, a paragraph per capability, the jobs, links;
    measurement history lives in docs/benchmarks.md."""
    assert len(README.splitlines()) <= 200


def test_readme_starts_with_the_two_commands():
    first = re.search(r"```\n(.*?)```", README, re.S).group(1).split()
    assert first == ["make", "demo", "make", "test"]


def test_the_python_example_runs(tmp_path):
    """The code block under "Using it from Python", executed in an empty folder: it must finish and
    make the figure it says it makes."""
    section = README.split("## Using it from Python", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    (tmp_path / "example.py").write_text(code)
    r = subprocess.run([sys.executable, "example.py"], cwd=tmp_path, capture_output=True, text=True, timeout=600,
                       env={"FULLCAR_NO_PROGRESS": "1", "PATH": "/usr/bin:/bin", "HOME": str(tmp_path),
                            "MPLBACKEND": "Agg", "PYTHONPATH": str(ROOT)})
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "poincare.png").stat().st_size > 10_000
    assert "lambda1 =" in r.stdout


def test_every_link_and_image_of_the_readme_exists():
    """Relative links and images of the README and docs/ point at files of the repository."""
    checked = 0
    for page in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", page.read_text()):
            if "://" in target:
                continue
            assert (page.parent / target).exists(), f"{page.relative_to(ROOT)} links to missing {target}"
            checked += 1
    assert checked >= 40, checked  # the pages link to each other dozens of times: a regex gone wrong checks none


def test_nothing_in_the_repository_points_outside_it():
    """The project stands alone: no source, model, doc or report names a file outside the repository
    (a specification or notes kept beside it), and no relative link of the docs leaves it."""
    outside = re.compile("|".join((r"\.\./" + "shared", "shared/" + "SPEC", "SPEC" + r"\.md", "NOTES" + "-apis",
                                   r"\bSPEC" + " (section|§)")))  # spelt in pieces: this file must pass itself
    skip = {".git", ".venv", "build", "results", "__pycache__", ".pytest_cache"}
    for path in sorted(ROOT.rglob("*")):
        rel = path.relative_to(ROOT)
        if skip & set(rel.parts) or not path.is_file() or path.suffix not in (".py", ".md", ".xml", ".c", ".h",
                                                                               ".toml", ".cfg", ".txt", ""):
            continue
        text = path.read_text(errors="replace")
        assert not outside.search(text), f"{rel} points outside the repository: {outside.search(text).group(0)}"
        if path.suffix == ".md":
            for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text):
                if "://" not in target:
                    assert (path.parent / target).resolve().is_relative_to(ROOT), f"{rel} links outside: {target}"
