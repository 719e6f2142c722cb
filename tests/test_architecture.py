"""The package layout: data flows one way, plant <- controllers <- analysis <- reports."""
from __future__ import annotations

import ast
import functools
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


def _packages():
    """Every package of the project: the four top-level ones and their subpackages."""
    for top in RANK:
        for init in sorted((ROOT / top).rglob("__init__.py")):
            yield ".".join(init.parent.relative_to(ROOT).parts)


#: Packages of scripts, which run when imported (the examples the docs point to).
SCRIPT_PACKAGES = ("reports.examples",)


@pytest.mark.parametrize("package", [p for p in _packages() if p not in SCRIPT_PACKAGES])
def test_no_submodule_is_shadowed_by_a_package_attribute(package):
    pkg = importlib.import_module(package)
    for info in pkgutil.iter_modules(pkg.__path__):
        mod = importlib.import_module(f"{package}.{info.name}")
        attr = getattr(pkg, info.name)
        assert attr is mod, (f"{package}.{info.name} is {attr!r}, not the module: a name "
                             "exported by the package shadows it")


# --- one home per name: no re-exports, no cycles ---------------------------------------------

def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for _, p in _modules()}


@functools.lru_cache(maxsize=None)
def _top_level(name: str):
    """What module ``name`` binds at its top level: (defined names, {name: (module, name)}
    imported from project modules, ``__all__`` or None, is a package)."""
    path = MODULES[name]
    tree = ast.parse(path.read_text(), filename=str(path))
    defined, imported, exported = set(), {}, None
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            defined.add(node.name)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            defined.add(node.id)
        elif isinstance(node, ast.Import):
            for alias in node.names:
                defined.add(alias.asname or alias.name.split(".")[0])
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            for alias in node.names:
                if node.module.split(".")[0] in RANK:
                    imported[alias.asname or alias.name] = (node.module, alias.name)
                else:
                    defined.add(alias.asname or alias.name)
    for node in tree.body:
        if (isinstance(node, ast.Assign) and len(node.targets) == 1
                and isinstance(node.targets[0], ast.Name) and node.targets[0].id == "__all__"):
            exported = [e.value for e in node.value.elts]
    return defined, imported, exported, path.name == "__init__.py"


def _import_sites():
    """Every ``from <project module> import name`` in the project, its tests, benchmarks and
    the python blocks of its docs."""
    import re

    sources = [p for _, p in _modules()]
    sources += sorted((ROOT / "tests").glob("*.py")) + sorted((ROOT / "benchmarks").glob("*.py"))
    for path in sources:
        yield path, path.read_text()
    for path in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for block in re.findall(r"```python\n(.*?)```", path.read_text(), re.S):
            yield path, block


def test_every_name_is_imported_from_its_home():
    """A name comes from the module that defines it, or from a package ``__init__`` that
    exports it in ``__all__``: no module passes on a name it imported (no re-exports)."""
    bad = []
    for path, text in _import_sites():
        for node in ast.walk(ast.parse(text)):
            if not (isinstance(node, ast.ImportFrom) and node.module and not node.level
                    and node.module.split(".")[0] in RANK):
                continue
            assert node.module in MODULES, f"{path.name}: no module {node.module}"
            defined, imported, exported, is_package = _top_level(node.module)
            for alias in node.names:
                name = alias.name
                if name in defined or f"{node.module}.{name}" in MODULES:
                    continue
                if is_package and exported is not None and name in exported:
                    continue
                bad.append(f"{path.relative_to(ROOT)}: {name} from {node.module}, which "
                           f"imports it from {imported.get(name, ('?',))[0]}")
    assert not bad, "re-exported names:\n" + "\n".join(bad)


def test_a_package_exports_only_names_it_can_reach_and_a_module_only_its_own():
    for name in MODULES:
        defined, imported, exported, is_package = _top_level(name)
        if exported is None:
            continue
        missing = [n for n in exported if n not in defined and n not in imported
                   and f"{name}.{n}" not in MODULES]
        assert not missing, f"{name}.__all__ lists {missing}, which it does not bind"
        if not is_package:
            foreign = [n for n in exported if n not in defined]
            assert not foreign, f"{name}.__all__ lists imported names {foreign}"


def _graph() -> dict:
    """Module -> the project modules it names in an import (lazy ones too). Importing a
    submodule also runs its packages' ``__init__``; those implicit edges are not counted:
    a package importing its own submodules is how the public API is exported."""
    graph = {}
    for name, path in MODULES.items():
        edges = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and not node.level:
                for alias in node.names:
                    sub = f"{node.module}.{alias.name}"
                    edges.add(sub if sub in MODULES else node.module)
            elif isinstance(node, ast.Import):
                edges.update(a.name for a in node.names)
        graph[name] = {e for e in edges if e in MODULES and e != name}
    return graph


def _cycles(graph) -> list:
    """The strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_the_cycle_finder_finds_a_planted_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycle_anywhere():
    cycles = _cycles(_graph())
    assert not cycles, f"modules that import each other: {cycles}"


def test_analysis_keeps_its_concepts_in_subpackages():
    direct = sorted(p.stem for p in (ROOT / "analysis").glob("*.py") if p.stem != "__init__")
    assert len(direct) <= 8, f"analysis/ holds {len(direct)} modules directly: {direct}"
    subpackages = sorted(p.parent.name for p in (ROOT / "analysis").glob("*/__init__.py"))
    assert len(subpackages) >= 6, subpackages
    for package in _packages():
        doc = importlib.import_module(package).__doc__
        assert doc and len(doc.split()) >= 8, f"{package}/__init__.py says what it holds"


# -- short signatures -------------------------------------------------------------------------
#: Most parameters a public function or a public class's ``__init__`` takes (``self`` not
#: counted; ``*args`` and ``**kwargs`` count one each). Options beyond it go into a settings
#: object (``MPCSettings``, ``PIDSettings``, ``EKFSettings``, ``SearchSettings``,
#: ``AttractionSettings``, ``ObjectiveSettings``).
MAX_PARAMETERS = 10

_NUMBA_DECORATORS = {"njit", "jit", "register_jitable", "generated_jit", "vectorize",
                     "guvectorize", "cfunc"}


def _numba_call(node) -> bool:
    """``node`` is a numba decorator, bare or called: ``numba.njit``, ``njit(cache=True)``,
    ``register_jitable``."""
    if isinstance(node, ast.Call):
        node = node.func
    name = node.attr if isinstance(node, ast.Attribute) else getattr(node, "id", None)
    return name in _NUMBA_DECORATORS


def _numba_kernels(tree) -> set:
    """Names of the module's functions that numba compiles: decorated with a numba
    decorator, or handed to one (``numba.njit(...)(fn)``) or to a module function that applies
    one (``_compile(fn, ...)``)."""
    defs = {n.name: n for n in tree.body if isinstance(n, ast.FunctionDef)}
    kernels = {name for name, n in defs.items() if any(map(_numba_call, n.decorator_list))}
    compilers = {name for name, n in defs.items()
                 if any(isinstance(c, ast.Call) and _numba_call(c.func) for c in ast.walk(n))}
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Name):
            func = node.func
            if _numba_call(func) or (isinstance(func, ast.Name) and func.id in compilers):
                kernels.add(node.args[0].id)
    return kernels & set(defs)


def _long_signatures():
    """``(where, count)`` of every public function, method and public class ``__init__`` in
    the four packages above :data:`MAX_PARAMETERS`, numba kernels left out."""
    out = []
    for _, path in _modules():
        tree = ast.parse(path.read_text(), filename=str(path))
        kernels = _numba_kernels(tree)
        rel = path.relative_to(ROOT).as_posix()

        def visit(body, owner):
            for n in body:
                if isinstance(n, ast.ClassDef) and not n.name.startswith("_"):
                    visit(n.body, n.name)
                elif isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    public = n.name == "__init__" or not n.name.startswith("_")
                    if not public or (owner is None and n.name in kernels):
                        continue
                    a = n.args
                    names = [x.arg for x in a.posonlyargs + a.args + a.kwonlyargs]
                    if owner and names and names[0] in ("self", "cls"):
                        names = names[1:]
                    count = len(names) + (a.vararg is not None) + (a.kwarg is not None)
                    if count > MAX_PARAMETERS:
                        out.append((f"{rel}:{owner + '.' if owner else ''}{n.name}", count))

        visit(tree.body, None)
    return out


def test_no_public_signature_takes_more_than_ten_parameters():
    long = dict(_long_signatures())
    assert not long, f"more than {MAX_PARAMETERS} parameters (use a settings object): {long}"


def test_the_signature_rule_sees_long_signatures_and_exempts_numba_kernels():
    tree = ast.parse(
        "import numba\n"
        "@numba.njit(cache=True)\n"
        "def kernel(a, b, c, d, e, f, g, h, i, j, k): pass\n"
        "def plain(a, b, c, d, e, f, g, h, i, j, k): pass\n"
        "def _compile(fn): return numba.njit(fn)\n"
        "def traced(a, b, c, d, e, f, g, h, i, j, k): pass\n"
        "traced_kernel = _compile(traced)\n")
    assert _numba_kernels(tree) == {"kernel", "traced"}
    from controllers import MPC
    import inspect

    assert len(inspect.signature(MPC.__init__).parameters) - 1 <= MAX_PARAMETERS
