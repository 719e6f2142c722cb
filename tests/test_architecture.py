"""The package layout: data flows one way, plant <- controllers <- analysis <- reports."""
from __future__ import annotations

import ast
import importlib
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
RANK = {"plant": 0, "controllers": 1, "analysis": 2, "reports": 3}


def _imports(path: Path, package: str):
    """Top-level project packages a module imports (absolute and relative, lazy too)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name.split(".")[0], node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                yield package, node.lineno          # relative: inside its own package
            elif node.module:
                yield node.module.split(".")[0], node.lineno


def _modules():
    for package in RANK:
        for path in sorted((ROOT / package).rglob("*.py")):
            yield package, path


@pytest.mark.parametrize("package,path", list(_modules()),
                         ids=[str(p.relative_to(ROOT)) for _, p in _modules()])
def test_no_module_imports_upward(package, path):
    for target, line in _imports(path, package):
        if target in RANK:
            assert RANK[target] <= RANK[package], (
                f"{path.relative_to(ROOT)}:{line} imports {target}: {package} may import "
                f"only {[k for k, v in RANK.items() if v <= RANK[package]]}")


def test_importing_analysis_loads_nothing_from_reports():
    code = ("import sys, analysis; bad = sorted(m for m in sys.modules "
            "if m == 'reports' or m.startswith('reports.')); print(bad); "
            "raise SystemExit(1 if bad else 0)")
    res = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True)
    assert res.returncode == 0, res.stdout + res.stderr


@pytest.mark.parametrize("package", list(RANK))
def test_no_submodule_is_shadowed_by_a_package_attribute(package):
    pkg = importlib.import_module(package)
    for info in pkgutil.iter_modules(pkg.__path__):
        mod = importlib.import_module(f"{package}.{info.name}")
        attr = getattr(pkg, info.name)
        assert attr is mod, (f"{package}.{info.name} is {attr!r}, not the module: a name "
                             "exported by the package shadows it")
