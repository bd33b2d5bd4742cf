"""The layout's rules, checked on the source: the floors of docs/architecture.md (a module imports
only from its own package or from packages on lower floors), analysis/ engine-agnostic, no module
reaching into another's private names, the top-level modules of fullcar_mj/ thin command-line jobs,
and docs/architecture.md describing the packages and modules as they are."""

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FORBIDDEN_IN_ANALYSIS = ("mujoco", "dask", "distributed", "fullcar_mj", "xarray", "zarr")
SOURCES = sorted((ROOT / "fullcar_mj").rglob("*.py")) + sorted((ROOT / "analysis").rglob("*.py"))
ARCHITECTURE = ROOT / "docs" / "architecture.md"

#: the floors, lowest first; packages on one floor import neither each other nor anything above.
#: "fullcar_mj" is the top floor: the python -m jobs and the package's public API (__init__.py)
FLOORS = (("analysis",), ("fullcar_mj.model",), ("fullcar_mj.engine", "fullcar_mj.reference"),
          ("fullcar_mj.studies",), ("fullcar_mj.shell",), ("fullcar_mj.reproduction",), ("fullcar_mj",))
FLOOR_OF = {pkg: i for i, floor in enumerate(FLOORS) for pkg in floor}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _package_of(module: str) -> str:
    """The floor package a module belongs to: analysis, fullcar_mj.<subpackage>, or fullcar_mj."""
    parts = module.split(".")
    if parts[0] == "analysis":
        return "analysis"
    if len(parts) > 1 and f"fullcar_mj.{parts[1]}" in FLOOR_OF:
        return f"fullcar_mj.{parts[1]}"
    return "fullcar_mj"


def _imports(path: Path):
    tree = ast.parse(path.read_text(), str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, None, node.lineno
        elif isinstance(node, ast.ImportFrom):
            for a in node.names:
                yield (node.module or ""), a.name, node.lineno


def _project_imports(path: Path):
    """(imported module, imported name, line) of every import of a project module, relative
    imports resolved (`from . import x` imports the module x of the package)."""
    me = _module_name(path)
    yield from _project_imports_of(path.read_text(), me if path.name == "__init__.py" else me.rpartition(".")[0])


def _project_imports_of(text: str, package: str):
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[:len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            for a in node.names:
                target = module if node.module else f"{module}.{a.name}"
                if target.split(".")[0] in ("fullcar_mj", "analysis"):
                    yield target, a.name, node.lineno
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] in ("fullcar_mj", "analysis"):
                    yield a.name, None, node.lineno


def package_graph() -> dict:
    """{package: set of other floor packages it imports}, from the source."""
    graph = {pkg: set() for pkg in FLOOR_OF}
    for path in SOURCES:
        mine = _package_of(_module_name(path))
        for target, name, _ in _project_imports(path):
            other = _package_of(target)
            if other != mine and not (other == "fullcar_mj" and name == "__version__"):
                graph[mine].add(other)
    return graph


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_import_goes_to_the_same_package_or_a_lower_floor(path):
    mine = _package_of(_module_name(path))
    for target, name, line in _project_imports(path):
        other = _package_of(target)
        if other == mine or (other == "fullcar_mj" and name == "__version__"):  # the version is no floor
            continue
        assert FLOOR_OF[other] < FLOOR_OF[mine], (
            f"{path.relative_to(ROOT)}:{line} imports {target} ({other}, floor {FLOOR_OF[other]}) from "
            f"{mine} (floor {FLOOR_OF[mine]}): imports only go down (docs/architecture.md)")


def test_the_floor_rule_catches_an_import_that_goes_up():
    """The rule itself, on a module of fullcar_mj.model: importing the shell (relative or absolute)
    goes up, importing analysis or a sibling does not."""
    for text, up in (("from ..shell import output\n", True), ("import fullcar_mj.studies.scan\n", True),
                     ("from analysis.validate import number\n", False), ("from .params import Params\n", False)):
        floors = [FLOOR_OF[_package_of(t)] for t, _, _ in _project_imports_of(text, "fullcar_mj.model")]
        assert any(f > FLOOR_OF["fullcar_mj.model"] for f in floors) == up, text


@pytest.mark.parametrize("path", sorted((ROOT / "analysis").rglob("*.py")), ids=lambda p: p.name)
def test_analysis_imports_neither_mujoco_nor_a_cluster_library(path):
    for module, _, line in _imports(path):
        assert module.split(".")[0] not in FORBIDDEN_IN_ANALYSIS, f"{path.name}:{line} imports {module}"


def test_importing_analysis_loads_no_engine():
    modules = ", ".join(sorted(_module_name(p) for p in (ROOT / "analysis").rglob("*.py")))
    code = (f"import sys, {modules}; "
            "bad = [m for m in ('mujoco', 'fullcar_mj', 'dask', 'distributed') if m in sys.modules]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT, timeout=60)


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_module_imports_a_private_name_of_another(path):
    for module, name, line in _imports(path):
        if name is not None and name.startswith("_") and not name.startswith("__"):
            pytest.fail(f"{path.relative_to(ROOT)}:{line} imports the private {name} from {module}")


def test_top_level_modules_are_thin_jobs():
    assert len(list((ROOT / "fullcar_mj").glob("*.py"))) >= 10
    for path in sorted((ROOT / "fullcar_mj").glob("*.py")):
        if path.name == "__init__.py":
            continue
        text = path.read_text()
        assert 'if __name__ == "__main__":' in text, f"{path.name} is not a python -m job"
        assert len(text.splitlines()) <= 250, f"{path.name} has {len(text.splitlines())} lines"


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_module_is_over_700_lines(path):
    n = len(path.read_text().splitlines())
    assert n <= 700, f"{path.relative_to(ROOT)} has {n} lines: split it by concept"


# ------------------------------------------------------------------------------------------------
# docs/architecture.md is the code's


def _doc_rows() -> list[tuple[int, list[str], set[str]]]:
    """(floor, packages, imported packages) of each row of the floor table of docs/architecture.md:
    | floor | packages | what | imports |, packages written as paths (`fullcar_mj/model/`)."""
    def packages(cell):
        return [p.strip("/").replace("/", ".") for p in re.findall(r"`([\w./]+)`", cell)]
    rows = []
    for row in re.findall(r"^\| \d \| .+$", ARCHITECTURE.read_text(), re.M):
        cells = [c.strip() for c in row.strip().strip("|").split("|")]
        rows.append((int(cells[0]), packages(cells[1]), set(packages(cells[-1]))))
    return rows


def _doc_floors() -> list[tuple[str, ...]]:
    floors = {}
    for floor, pkgs, _ in _doc_rows():
        floors.setdefault(floor, []).extend(pkgs)
    return [tuple(sorted(floors[k])) for k in sorted(floors)]


def _doc_imports() -> dict:
    return {pkg: imported for _, pkgs, imported in _doc_rows() for pkg in pkgs}


def test_the_architecture_doc_has_the_floors_of_the_code():
    assert _doc_floors() == [tuple(sorted(f)) for f in FLOORS]


def test_the_architecture_doc_says_what_each_package_imports():
    """The "imports" column of every floor is what its modules import, no more, no less."""
    assert _doc_imports() == package_graph()


def test_the_architecture_doc_names_every_module_and_only_modules_that_exist():
    text = ARCHITECTURE.read_text()
    named = set(re.findall(r"^- `((?:fullcar_mj|analysis)/[\w/]+\.py)`", text, re.M))
    actual = {p.relative_to(ROOT).as_posix() for p in SOURCES if p.name != "__init__.py"}
    assert named == actual, (f"missing from docs/architecture.md: {sorted(actual - named)}; "
                             f"named there but absent: {sorted(named - actual)}")
