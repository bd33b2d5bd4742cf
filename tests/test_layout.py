"""The layout's rules, checked on the source (docs/architecture.md): analysis/ is engine-agnostic,
no module reaches into another's private names, and the top-level modules of fullcar_mj/ are
thin command-line jobs."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FORBIDDEN_IN_ANALYSIS = ("mujoco", "dask", "distributed", "fullcar_mj", "xarray", "zarr")
SOURCES = sorted((ROOT / "fullcar_mj").rglob("*.py")) + sorted((ROOT / "analysis").rglob("*.py"))


def _imports(path: Path):
    tree = ast.parse(path.read_text(), str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, None, node.lineno
        elif isinstance(node, ast.ImportFrom):
            for a in node.names:
                yield (node.module or ""), a.name, node.lineno


@pytest.mark.parametrize("path", sorted((ROOT / "analysis").rglob("*.py")), ids=lambda p: p.name)
def test_analysis_imports_neither_mujoco_nor_a_cluster_library(path):
    for module, _, line in _imports(path):
        assert module.split(".")[0] not in FORBIDDEN_IN_ANALYSIS, f"{path.name}:{line} imports {module}"


def test_importing_analysis_loads_no_engine():
    code = ("import sys, analysis.classify, analysis.exponents, analysis.frequency_response, analysis.periodicity, "
            "analysis.recording, analysis.sections, analysis.validate, analysis.wolf, analysis.surrogates, "
            "analysis.embedding, analysis.wolf_study; "
            "bad = [m for m in ('mujoco', 'fullcar_mj', 'dask', 'distributed') if m in sys.modules]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT, timeout=60)


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_module_imports_a_private_name_of_another(path):
    for module, name, line in _imports(path):
        if name is not None and name.startswith("_") and not name.startswith("__"):
            pytest.fail(f"{path.relative_to(ROOT)}:{line} imports the private {name} from {module}")


def test_top_level_modules_are_thin_jobs():
    for path in sorted((ROOT / "fullcar_mj").glob("*.py")):
        if path.name == "__init__.py":
            continue
        text = path.read_text()
        assert 'if __name__ == "__main__":' in text, f"{path.name} is not a python -m job"
        assert len(text.splitlines()) <= 250, f"{path.name} has {len(text.splitlines())} lines"
