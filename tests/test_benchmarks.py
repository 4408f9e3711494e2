"""The benchmarks keep up with the tree: every module a benchmark imports resolves (without running
it), and a benchmark reaches a test module only by ``_common.tests_module(name)``, which finds the
file wherever the tests' folders put it (a bare ``import test_x`` broke when the tests moved)."""

from __future__ import annotations

import ast
import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCHMARKS = sorted((ROOT / "benchmarks").glob("*.py"))


def _imports(tree: ast.AST) -> list[tuple[str, int]]:
    """(top-level module, line) of every absolute import, at any depth (function-level ones too)."""
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name.split(".")[0], node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.append((node.module.split(".")[0], node.lineno))
    return out


def _tests_modules(tree: ast.AST) -> list[str]:
    return [node.args[0].value for node in ast.walk(tree)
            if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "tests_module"
            and node.args and isinstance(node.args[0], ast.Constant)]


@pytest.mark.parametrize("path", BENCHMARKS, ids=lambda p: p.name)
def test_every_import_of_a_benchmark_resolves(path: Path, monkeypatch) -> None:
    tree = ast.parse(path.read_text(), filename=str(path))
    # a benchmark runs with its own folder and tests/ on the path (each inserts them)
    monkeypatch.setattr(sys, "path", [str(ROOT / "benchmarks"), str(ROOT / "tests"), *sys.path])
    for name, line in _imports(tree):
        assert not name.startswith("test_"), f"{path.name}:{line} imports {name} by name: use _common.tests_module"
        if name == "__future__":
            continue
        assert importlib.util.find_spec(name) is not None, f"{path.name}:{line}: no module {name!r}"
    for name in _tests_modules(tree):
        found = list((ROOT / "tests").rglob(f"{name}.py"))
        assert len(found) == 1, f"{path.name}: tests_module({name!r}) finds {len(found)} files"


def test_tests_module_imports_a_test_module_from_its_folder() -> None:
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        from _common import tests_module
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    mod = tests_module("test_sphere_arms")
    assert Path(mod.__file__).resolve() == ROOT / "tests" / "solver" / "robots" / "test_sphere_arms.py"
    with pytest.raises(ImportError, match="0 test modules"):
        tests_module("test_no_such_module")
