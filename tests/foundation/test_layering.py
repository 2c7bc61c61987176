"""The import-direction contract (DESIGN.md): a module imports only from its own layer or a lower one, and the
units within one layer (calibration and cimpc; backends and record) do not import each other.

The graph is read with ast from quadcal/'s sources, every `import` and `from ... import` anywhere in a file,
deferred imports inside functions included (they run just the same); `if TYPE_CHECKING:` blocks are left out
(they never run). A unit is quadcal/'s first-level package or module."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import quadcal

# Lowest first; units in one layer do not import each other. Departures from the layer list of the issue, and
# why: model sits below backends (the MuJoCo backend builds its world with quadcal.model); record sits below
# control (the experiments' runner writes its log through record, calibration's plots draw through record.plots);
# run files, sweeps and output paths are the CLI's helpers, above the experiment registry they read.
LAYERS: tuple[frozenset[str], ...] = tuple(frozenset(units) for units in (
    {"quadcal", "robot", "constants", "units", "rotations", "errors", "jit"},
    {"yaml_text", "resources", "schema", "stop_signals", "provenance", "run_folder"},
    {"robot_model", "identification"},
    {"profile"},
    {"safety"},
    {"model"},
    {"backends", "record"},
    {"control"},
    {"calibration", "cimpc"},
    {"experiments"},
    {"runfile", "output_paths", "profile_inspect"},
    {"sweep"},
    {"cli"},
    {"__main__"},
))

Edge = tuple[str, str, str]  # (importing module, imported module, where: file:line)


def _unit(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(tree: ast.AST, package_dir: Path) -> list[tuple[str, int]]:
    """(imported quadcal module, line) of every import that can run."""
    out: list[tuple[str, int]] = []
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            stack.extend(node.orelse)
            continue
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            # `from quadcal import yaml_text` imports the submodule: name it (`__version__` is the package's)
            out += [(f"{node.module}.{a.name}" if node.module == "quadcal" and _is_submodule(package_dir, a.name)
                     else node.module, node.lineno) for a in node.names]
        stack.extend(ast.iter_child_nodes(node))
    return [(m, line) for m, line in out if m == "quadcal" or m.startswith("quadcal.")]


def _is_submodule(package_dir: Path, name: str) -> bool:
    return (package_dir / f"{name}.py").is_file() or (package_dir / name / "__init__.py").is_file()


def import_graph(package_dir: Path) -> list[Edge]:
    edges: list[Edge] = []
    for path in sorted(package_dir.rglob("*.py")):
        rel = path.relative_to(package_dir.parent).with_suffix("")
        parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
        module = ".".join(parts)
        for imported, line in _imports(ast.parse(path.read_text(), str(path)), package_dir):
            edges.append((module, imported, f"{path}:{line}"))
    return edges


def violations(edges: list[Edge], layers: tuple[frozenset[str], ...]) -> list[str]:
    """One line per import against the layering; a unit in no layer is a violation too (place it)."""
    rank = {unit: i for i, units in enumerate(layers) for unit in units}
    out = []
    for module, imported, where in edges:
        a, b = _unit(module), _unit(imported)
        if a not in rank or b not in rank:
            out.append(f"{where}: {a if a not in rank else b} is in no layer")
        elif a != b and rank[b] >= rank[a]:
            relation = "a sibling" if rank[b] == rank[a] else "a higher layer"
            out.append(f"{where}: {module} imports {imported} ({relation})")
    return out


def test_quadcal_keeps_its_layering() -> None:
    edges = import_graph(Path(quadcal.__file__).parent)
    assert len(edges) > 300  # the graph was read (about 800 imports)
    assert violations(edges, LAYERS) == []


def test_every_unit_has_a_layer() -> None:
    package = Path(quadcal.__file__).parent
    units = {p.stem for p in package.glob("*.py") if p.stem != "__init__"} | {
        p.parent.name for p in package.glob("*/__init__.py")}
    placed = set().union(*LAYERS)
    assert units - placed == set()


def _write(root: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        path = root / "quadcal" / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return root / "quadcal"


SYNTHETIC = {
    "__init__.py": "",
    "robot.py": "import numpy\n",
    "model/__init__.py": "",
    "model/kin.py": "from quadcal.robot import x\n",
    "control/__init__.py": "",
    "control/mpc.py": ("from typing import TYPE_CHECKING\nfrom quadcal.model.kin import y\n"
                       "from quadcal import __version__\nif TYPE_CHECKING:\n    from quadcal.cli import z\n"),
    "cli/__init__.py": "",
    "cli/main.py": "import quadcal.control.mpc\n",
}
SYNTHETIC_LAYERS = (frozenset({"quadcal", "robot"}), frozenset({"model"}), frozenset({"control"}),
                    frozenset({"cli"}))


def test_contract_passes_a_clean_synthetic_graph(tmp_path: Path) -> None:
    edges = import_graph(_write(tmp_path, SYNTHETIC))
    assert {(a, b) for a, b, _ in edges} == {("quadcal.model.kin", "quadcal.robot"),
                                              ("quadcal.control.mpc", "quadcal.model.kin"),
                                              ("quadcal.control.mpc", "quadcal"),
                                              ("quadcal.cli.main", "quadcal.control.mpc")}
    assert violations(edges, SYNTHETIC_LAYERS) == []


@pytest.mark.parametrize("file, text, expected", [
    ("robot.py", "from quadcal.model.kin import y\n", "quadcal.robot imports quadcal.model.kin (a higher layer)"),
    ("model/kin.py", "def f():\n    from quadcal.cli.main import g\n",  # deferred: it still runs
     "quadcal.model.kin imports quadcal.cli.main (a higher layer)"),
    ("control/mpc.py", "from quadcal import cli\n", "quadcal.control.mpc imports quadcal.cli (a higher layer)"),
    ("control/extra.py", "import quadcal.plugins.x\n", "plugins is in no layer"),
])
def test_contract_fails_on_a_wrong_import(tmp_path: Path, file: str, text: str, expected: str) -> None:
    package = _write(tmp_path, {**SYNTHETIC, file: text})
    found = violations(import_graph(package), SYNTHETIC_LAYERS)
    assert len(found) == 1 and found[0].endswith(expected), found


def test_siblings_may_not_import_each_other(tmp_path: Path) -> None:
    layers = (frozenset({"quadcal", "robot"}), frozenset({"model", "control"}), frozenset({"cli"}))
    found = violations(import_graph(_write(tmp_path, SYNTHETIC)), layers)
    assert len(found) == 1 and found[0].endswith("quadcal.control.mpc imports quadcal.model.kin (a sibling)")
