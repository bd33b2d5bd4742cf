"""The notebooks of examples/: every one runs top to bottom without an error (their own asserts
check the results against the paper or against known values), and git carries them stripped.

Each notebook is executed in memory with nbclient on a python3 kernel of this interpreter (ipykernel
in the same environment), working directory the repository root and PYTHONPATH pointing at it, so
the kernel imports this checkout's code; the committed file is never rewritten.
"""

import json
import os
import sys
import time
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
NOTEBOOKS = sorted(EXAMPLES.glob("*.ipynb"))
#: seconds a single cell may take (each whole notebook takes well under a minute on 2 idle cores)
CELL_TIMEOUT = 300
STRIP = "python tests/test_examples.py"  # strips examples/*.ipynb in place (strip() below)


def strip(path: Path) -> bool:
    """Remove the outputs and execution counts of a notebook in place; True if it changed."""
    nb = nbformat.read(path, as_version=4)
    changed = False
    for c in nb.cells:
        if c.cell_type == "code" and (c.outputs or c.execution_count is not None):
            c.outputs, c.execution_count, changed = [], None, True
    if nb.metadata.pop("widgets", None) is not None:
        changed = True
    if changed:
        nbformat.write(nb, path)
    return changed


def test_the_examples_are_there():
    names = {p.name for p in NOTEBOOKS}
    assert {"paper_in_ten_minutes.ipynb", "analysis_on_your_own_system.ipynb"} <= names, names
    assert (EXAMPLES / "README.md").exists()


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_the_committed_notebook_is_stripped(path):
    """No outputs and no execution counts in the file (so git never carries outputs); strip with
    `python tests/test_examples.py` (or `jupyter nbconvert --clear-output --inplace examples/*.ipynb`)."""
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    dirty = [i for i, c in enumerate(nb.cells)
             if c.cell_type == "code" and (c.get("outputs") or c.get("execution_count") is not None)]
    assert not dirty, f"{path.name}: cells {dirty} have outputs or execution counts; strip them: {STRIP}"
    assert "widgets" not in nb.metadata, f"{path.name} carries widget state in its metadata"


@pytest.fixture
def this_python_kernel(tmp_path, monkeypatch):
    """A python3 kernelspec running this interpreter, found before any other installed one."""
    spec = tmp_path / "kernels" / "python3"
    spec.mkdir(parents=True)
    (spec / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "Python 3 (this interpreter)", "language": "python"}))
    monkeypatch.setenv("JUPYTER_PATH", str(tmp_path))
    return "python3"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_the_notebook_runs(path, this_python_kernel):
    nb = nbformat.read(path, as_version=4)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])),
           "FULLCAR_NO_PROGRESS": "1", "MPLBACKEND": "module://matplotlib_inline.backend_inline"}
    client = NotebookClient(nb, timeout=CELL_TIMEOUT, kernel_name=this_python_kernel, allow_errors=False,
                            resources={"metadata": {"path": str(ROOT)}})  # the kernel's working directory
    t0 = time.perf_counter()
    client.execute(env=env)  # raises CellExecutionError (the cell and its traceback) on any error
    wall = time.perf_counter() - t0
    images = sum("image/png" in o.get("data", {}) for c in nb.cells if c.cell_type == "code" for o in c.outputs)
    assert images >= 2, f"{path.name}: {images} figures rendered (headless, inline)"
    print(f"{path.name}: {wall:.1f} s")


if __name__ == "__main__":
    for nb_path in NOTEBOOKS:
        print(f"{nb_path.relative_to(ROOT)}: {'stripped' if strip(nb_path) else 'already stripped'}")
