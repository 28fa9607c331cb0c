"""The package layering: no lower floor imports a higher one.

The floors are read from the table in ``docs/ARCHITECTURE.md``, so the
document and this test cannot disagree.  Every ``import`` of a gaitkit
module is checked, at module level and inside functions alike: a
deferred import hides an edge of the graph but is still one.
"""
from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "gaitkit"
ARCHITECTURE = ROOT / "docs" / "ARCHITECTURE.md"



def _floors():
    """``{top-level name: floor}`` from the floors table of ARCHITECTURE.md."""
    text = ARCHITECTURE.read_text(encoding="utf-8")
    floors = {}
    for line in text.splitlines():
        m = re.match(r"\|\s*(\d+)\s*\|([^|]*)\|", line)
        if not m:
            continue
        for name in re.findall(r"`gaitkit\.(\w+)`", m.group(2)):
            floors[name] = int(m.group(1))
    return floors


def _unit(path: Path) -> str:
    """The top-level part of gaitkit a file belongs to (package or module)."""
    rel = path.relative_to(PACKAGE).with_suffix("")
    return rel.parts[0]


def _gaitkit_imports(tree):
    """``(line, imported module, inside a function)`` for every gaitkit import."""
    out = []

    def visit(node, in_function):
        for child in ast.iter_child_nodes(node):
            nested = in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef))
            if isinstance(child, ast.ImportFrom) and child.module and child.level == 0:
                if child.module.split(".")[0] == "gaitkit":
                    out.append((child.lineno, child.module, in_function))
            elif isinstance(child, ast.Import):
                for alias in child.names:
                    if alias.name.split(".")[0] == "gaitkit":
                        out.append((child.lineno, alias.name, in_function))
            visit(child, nested)

    visit(tree, False)
    return out


def _sources():
    return sorted(p for p in PACKAGE.rglob("*.py") if p.name != "__main__.py")


def test_every_part_of_the_package_has_a_floor():
    floors = _floors()
    units = {_unit(p) for p in _sources()} - {"__init__"}
    assert units - set(floors) == set(), "add these to the floors table of docs/ARCHITECTURE.md"
    assert set(floors) - units == set(), "the floors table names parts that do not exist"


def test_no_import_runs_up_or_across_the_floors():
    floors = _floors()
    wrong = []
    for path in _sources():
        unit = _unit(path)
        if unit == "__init__":
            continue
        for line, module, _ in _gaitkit_imports(ast.parse(path.read_text(encoding="utf-8"))):
            parts = module.split(".")
            target = parts[1] if len(parts) > 1 else None
            if target is None or target == unit:
                continue
            if floors[target] >= floors[unit]:
                wrong.append(f"{path.relative_to(ROOT)}:{line}: {unit} (floor {floors[unit]}) "
                             f"imports {module} (floor {floors[target]})")
    assert wrong == []


def test_floor_reader_sees_the_table():
    """The table parse itself: a floor with two packages, the ground floor."""
    floors = _floors()
    assert floors["errors"] == 0
    assert floors["cli"] == max(floors.values())
    assert floors["train"] == floors["decode"] == floors["synth"]


@pytest.mark.parametrize("source, expected", [
    ("import gaitkit.htk.param\n", [(1, "gaitkit.htk.param", False)]),
    ("def f():\n    from gaitkit.synth import mlpg\n", [(2, "gaitkit.synth", True)]),
    ("from . import x\nimport numpy\n", []),
])
def test_import_walker(source, expected):
    assert _gaitkit_imports(ast.parse(source)) == expected


#: optional dependencies: the only modules a function may import, each
#: with a comment (on its line or the line before) saying why
OPTIONAL = ("matplotlib", "PIL", "numba", "dask", "distributed")
#: gaitkit modules that exist only with an optional dependency
OPTIONAL_GAITKIT = ("gaitkit.synth._kernels", "gaitkit.decode._kernels")


def _function_imports(path):
    """``(line, module, commented)`` of every import inside a function of `path`."""
    source = path.read_text(encoding="utf-8")
    lines = source.splitlines()
    out = []
    for fn in ast.walk(ast.parse(source)):
        if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        for node in ast.walk(fn):
            if isinstance(node, ast.ImportFrom):
                names = [node.module or ""] if node.module not in (
                    "gaitkit.synth", "gaitkit.decode") else \
                    [f"{node.module}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                continue
            # the comment is on the line, or above it (over a ``try:`` or
            # the imports of the same block)
            k = node.lineno - 1
            commented = "#" in lines[k]
            j = k - 1
            while not commented and j >= 0:
                above = lines[j].strip()
                commented = above.startswith("#")
                if not (above == "try:" or above.startswith(("from ", "import "))):
                    break
                j -= 1
            out.extend((node.lineno, name, commented) for name in names)
    return out


def test_functions_import_only_optional_dependencies_and_say_why():
    wrong = []
    for path in _sources():
        for line, module, commented in _function_imports(path):
            optional = module.split(".")[0] in OPTIONAL or module in OPTIONAL_GAITKIT
            if not optional:
                wrong.append(f"{path.relative_to(ROOT)}:{line}: {module} imported in a function")
            elif not commented:
                wrong.append(f"{path.relative_to(ROOT)}:{line}: {module}: say why it is "
                             "imported here (a comment)")
    assert wrong == []
