"""Every public object has a docstring, and numpydoc ``Parameters`` sections match the
signatures they document (a stale parameter list is a bug)."""
import importlib
import inspect
import pkgutil
import re

import pytest

PACKAGES = ("plant", "controllers", "analysis", "reports")


def _modules():
    for pkg_name in PACKAGES:
        pkg = importlib.import_module(pkg_name)
        yield pkg
        for info in pkgutil.walk_packages(pkg.__path__, pkg_name + "."):
            if ".examples" in info.name:
                continue
            yield importlib.import_module(info.name)


def _public_objects():
    seen = set()
    for mod in _modules():
        for name, obj in vars(mod).items():
            if name.startswith("_") or getattr(obj, "__module__", None) != mod.__name__:
                continue
            if not (inspect.isfunction(obj) or inspect.isclass(obj)):
                continue
            key = (mod.__name__, name)
            if key in seen:
                continue
            seen.add(key)
            yield f"{mod.__name__}.{name}", obj
            if inspect.isclass(obj):
                for mname, meth in vars(obj).items():
                    if not mname.startswith("_") and inspect.isfunction(meth):
                        yield f"{mod.__name__}.{name}.{mname}", meth


OBJECTS = list(_public_objects())


def documented_parameters(doc: str):
    """Parameter names listed in a numpydoc 'Parameters' section, or None without one."""
    lines = inspect.cleandoc(doc).splitlines()
    for i, line in enumerate(lines[:-1]):
        if line.strip() == "Parameters" and re.fullmatch(r"-{3,}", lines[i + 1].strip()):
            break
    else:
        return None
    names = []
    for line, nxt in zip(lines[i + 2:], lines[i + 3:] + [""]):
        if re.fullmatch(r"-{3,}", nxt.strip()) and line.strip():
            break                                   # the next section begins
        m = re.match(r"^(\*{0,2}\w+(?:\s*,\s*\*{0,2}\w+)*)\s*(?::|$)", line)
        if m and not line.startswith(" "):
            names += [n.strip().lstrip("*") for n in m.group(1).split(",")]
    return names


def test_there_is_something_to_check():
    assert len(OBJECTS) > 30


@pytest.mark.parametrize("qualname,obj", OBJECTS, ids=[q for q, _ in OBJECTS])
def test_public_object_has_docstring(qualname, obj):
    assert inspect.getdoc(obj), f"{qualname} has no docstring"


#: The objects whose docstring has a Parameters section: only those have one to check (an
#: object without one is not a passed check, so it is not a test case).
WITH_PARAMETERS = [(q, o) for q, o in OBJECTS if documented_parameters(o.__doc__ or "")
                   is not None]


def test_there_are_parameters_sections_to_check():
    assert len(WITH_PARAMETERS) > 30


@pytest.mark.parametrize("qualname,obj", WITH_PARAMETERS, ids=[q for q, _ in WITH_PARAMETERS])
def test_documented_parameters_match_signature(qualname, obj):
    names = documented_parameters(obj.__doc__)
    target = obj.__init__ if inspect.isclass(obj) else obj
    try:
        sig = inspect.signature(target)
    except (TypeError, ValueError) as exc:
        pytest.skip(f"{qualname}: no signature to check its Parameters against ({exc})")
    actual = [p for p in sig.parameters if p not in ("self", "cls")]
    assert set(names) <= set(actual), f"{qualname} documents unknown {set(names) - set(actual)}"
    kinds = {p.name: p.kind for p in sig.parameters.values()}
    missing = {p for p in actual if p not in names
               and kinds[p] not in (inspect.Parameter.VAR_POSITIONAL,
                                    inspect.Parameter.VAR_KEYWORD)}
    assert not missing, f"{qualname} does not document {missing}"


def test_parser_reads_a_numpydoc_section():
    doc = """Summary.

    Parameters
    ----------
    a, b : float
        Two numbers.
    c : int
        Continued
        over lines: not a parameter.

    Returns
    -------
    x : float
    """
    assert documented_parameters(doc) == ["a", "b", "c"]
