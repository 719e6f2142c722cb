"""A user's controllers: ``module:callable`` specs, the factory adapter, and plugins.

Three ways bring a controller that is not in the standard line-up into :func:`analysis.experiments.compare`
and the report; :func:`analysis.experiments.lineup.resolve_controllers` reads all three:

* a *spec* ``"module:callable"`` (``cartpole compare --controller Mine=mine:Mine``): the module
  is imported by name (the current directory is searched after ``sys.path``, so a ``mine.py``
  next to you works from the console script too), or, when the part before the colon ends in
  ``.py`` or names a file, loaded from that file (``path/to/mine.py:Mine``);
* a Python object in a mapping, ``{"Mine": Mine}``;
* an installed package's entry point in the group :data:`ENTRY_POINT_GROUP`
  (``cartpole.controllers``), whose name is the controller's name and whose object is a
  factory, a Controller class or an :class:`analysis.experiments.lineup.Entry`.

Whatever the object is, :class:`UserFactory` turns it into a factory ``factory(plant, dt=None)``
(:func:`build_controller` says how). A factory that raises, or returns something that is not a
Controller, fails at design time, which :func:`analysis.experiments.compare.run_pair` turns into a failed
row with the reason.
"""
from __future__ import annotations

import importlib
import importlib.util
import inspect
import os
import sys
import zlib
from dataclasses import dataclass
from pathlib import Path

__all__ = ["ENTRY_POINT_GROUP", "ModuleImportError", "UserFactory", "UnloadableFactory",
           "load_spec", "parse_controller_option", "build_controller", "plugin_entry_points"]

#: The entry-point group through which installed packages add controllers to the line-up.
ENTRY_POINT_GROUP = "cartpole.controllers"

_LOADED: dict = {}          # spec -> object, per process (a worker loads a spec once)


def _split(spec: str, what: str = "controller") -> tuple[str, str]:
    if not isinstance(spec, str):
        raise TypeError(f"{what} spec must be a string 'module:callable', got "
                        f"{type(spec).__name__}")
    where, sep, attr = spec.rpartition(":")
    if not sep or not where or not attr or not all(p.isidentifier() for p in attr.split(".")):
        raise ValueError(f"{what} spec {spec!r} must be 'module:callable' or "
                         "'path/to/file.py:callable'")
    return where, attr


def _is_file(where: str) -> bool:
    return where.endswith(".py") or os.sep in where or "/" in where


def _import_module(where: str, what: str = "controller"):
    if _is_file(where):
        path = Path(where).expanduser().resolve()
        if not path.is_file():
            raise ValueError(f"{what} spec: no such file {where!r}")
        name = f"cartpole_user_{zlib.crc32(str(path).encode()):08x}_{path.stem}"
        if name in sys.modules:
            return sys.modules[name]
        loader_spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(loader_spec)
        sys.modules[name] = module          # so classes defined there pickle by reference
        try:
            loader_spec.loader.exec_module(module)
        except (Exception, SystemExit) as exc:
            del sys.modules[name]
            raise ModuleImportError(where, exc) from exc
        except BaseException:
            del sys.modules[name]
            raise
        return module
    try:
        return _run_import(where)
    except ModuleNotFoundError as exc:
        top = where.split(".")[0]
        if exc.name != top or os.getcwd() in sys.path:
            raise
    sys.path.append(os.getcwd())            # after the installed packages: never shadows one
    return _run_import(where)


def _run_import(where: str):
    """``importlib.import_module(where)``; an error of the module's own code (not the
    module missing) as a :class:`ModuleImportError`."""
    try:
        return importlib.import_module(where)
    except ModuleNotFoundError as exc:
        parts = where.split(".")
        if exc.name in {".".join(parts[:i]) for i in range(1, len(parts) + 1)}:
            raise                           # the module itself (or its package) is missing
        raise ModuleImportError(where, exc) from exc
    except (Exception, SystemExit) as exc:
        raise ModuleImportError(where, exc) from exc


class ModuleImportError(Exception):
    """A user's module that raised while it was imported (a syntax error, an exception, a
    call of ``sys.exit``): a failed row of its controller, not an error of the comparison.

    Parameters
    ----------
    where : str
        The module or file.
    exc : BaseException
        What its code raised (also the ``__cause__``).
    """

    def __init__(self, where: str, exc: BaseException):
        what = (f"SystemExit({exc.code!r})" if isinstance(exc, SystemExit)
                else f"{type(exc).__name__}: {exc}".splitlines()[0])
        super().__init__(f"importing {where} failed: {what}")
        self.where = where


def load_spec(spec: str, what: str = "controller"):
    """The object a ``"module:callable"`` spec names (imported once per process).

    Parameters
    ----------
    spec : str
        ``"package.module:name"`` (``name`` may be dotted, ``Class.factory``), or
        ``"path/to/file.py:name"``. A module not found on ``sys.path`` is looked up in the
        current directory.
    what : str
        What the object is for, named in the messages (``"controller"``, ``"plant"``).

    Returns
    -------
    object

    Raises
    ------
    ValueError
        A malformed spec, a module or file that does not exist, or a missing name (the
        message names the spec).
    ModuleImportError
        The module's own code raised while it was imported (a syntax error, any exception,
        ``sys.exit``), with that error as its cause.
    """
    if spec in _LOADED:
        return _LOADED[spec]
    where, attr = _split(spec, what)
    try:
        obj = _import_module(where, what)
    except ModuleNotFoundError as exc:
        raise ValueError(f"{what} spec {spec!r}: no module named {exc.name!r} (not on "
                         "sys.path nor in the current directory)") from None
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise ValueError(f"{what} spec {spec!r}: {where!r} has no {part!r}") from None
    if not callable(obj):
        kind = ("a factory or a Controller class" if what == "controller"
                else "a function")
        raise ValueError(f"{what} spec {spec!r} names a {type(obj).__name__}, not {kind}")
    _LOADED[spec] = obj
    return obj


def parse_controller_option(text: str) -> tuple[str, str]:
    """``"NAME=module:callable"`` -> ``(name, spec)`` (the ``--controller`` option).

    Parameters
    ----------
    text : str
    """
    name, sep, spec = str(text).partition("=")
    name = name.strip()
    if not sep or not name or not spec.strip():
        raise ValueError(f"--controller {text!r} must be NAME=module:callable (e.g. "
                         "Mine=mine:Mine or Mine=path/to/mine.py:Mine)")
    _split(spec.strip())
    return name, spec.strip()


def _accepts(func, keyword: str) -> tuple[bool, bool]:
    """``(takes a positional argument, accepts keyword)`` of a callable's signature
    (``(True, True)`` when it cannot be read)."""
    try:
        sig = inspect.signature(func)
    except (TypeError, ValueError):
        return True, True
    params = list(sig.parameters.values())
    positional = any(p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD, p.VAR_POSITIONAL)
                     for p in params)
    kw = any(p.kind == p.VAR_KEYWORD or (p.name == keyword and p.kind in (
        p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)) for p in params)
    return positional, kw


def build_controller(target, plant, dt=None):
    """One controller from a user's factory or Controller class.

    * A class whose constructor takes an argument is called ``cls(plant)``; one whose
      constructor takes none, ``cls()``.
    * Any other callable is a factory, called ``factory(plant)``.
    * ``dt=dt`` is added when ``dt`` is given (a scenario's controller sample time) and the
      callable accepts a ``dt`` keyword; otherwise the controller keeps its own ``dt`` (and
      :func:`analysis.experiments.compare.run_pair` fails the row if it differs from the scenario's).

    Parameters
    ----------
    target : callable
        The factory or the class.
    plant : CartPole
        The design model.
    dt : float or None

    Returns
    -------
    Controller

    Raises
    ------
    TypeError
        The result is not a Controller (``dt``, ``reset()``, ``__call__(t, s)``).
    """
    from controllers.base import Controller

    positional, takes_dt = _accepts(target, "dt")
    args = (plant,) if positional else ()
    kwargs = {"dt": dt} if dt is not None and takes_dt else {}
    ctrl = target(*args, **kwargs)
    if not isinstance(ctrl, Controller):
        raise TypeError(f"{_label(target)} returned a {type(ctrl).__name__}, not a Controller "
                        "(dt, reset(), __call__(t, s))")
    return ctrl


#: The fields of a :class:`controllers.factories.Factory` a :class:`UserFactory` wrapping one
#: answers with (a plugin's :class:`analysis.experiments.lineup.Entry` names such a factory).
FORWARDED = ("estimator", "sample_time", "run_cost", "offers_linear_loop", "design")


def _label(obj) -> str:
    return getattr(obj, "__qualname__", None) or type(obj).__name__


@dataclass(frozen=True)
class UserFactory:
    """A user's controller as a line-up factory ``factory(plant, dt=None) -> Controller``.

    Give either ``target`` (a Python factory or Controller class) or ``spec`` (loaded with
    :func:`load_spec` when first called, in each worker process, so a factory named by a spec
    always ships to a worker).

    Attributes
    ----------
    target : callable or None
    spec : str or None
        ``"module:callable"`` or ``"path/to/file.py:callable"``.
    description : str
        The report's legend entry (default: where it comes from).
    """

    target: object = None
    spec: str | None = None
    description: str = ""

    def __post_init__(self):
        if (self.target is None) == (self.spec is None):
            raise ValueError("UserFactory needs exactly one of target and spec")
        if self.target is not None and not callable(self.target):
            raise ValueError(f"target must be a factory or a Controller class, got "
                             f"{type(self.target).__name__}")
        if self.spec is not None:
            _split(self.spec)
            where, attr = self.spec.rpartition(":")[::2]
            if _is_file(where):         # a worker may start elsewhere: an absolute path
                object.__setattr__(self, "spec",
                                   f"{Path(where).expanduser().resolve()}:{attr}")
        if not self.description:
            what = self.spec if self.spec is not None else (
                f"{getattr(self.target, '__module__', '?')}.{_label(self.target)}")
            object.__setattr__(self, "description", f"a user's controller, {what}")

    def load(self):
        """The factory or class itself (the spec loaded on first use)."""
        return self.target if self.target is not None else load_spec(self.spec)

    def __getattr__(self, name):
        """A wrapped :class:`controllers.factories.Factory`'s own fields (:data:`FORWARDED`:
        its estimator, rate, cost of a run, linear loop and design), which the comparison reads
        from a factory; any other object has none, and the reader's default applies."""
        if name not in FORWARDED:                   # also while unpickling: no recursion
            raise AttributeError(name)
        from controllers.factories import Factory

        try:
            target = self.load()
        except (ValueError, ModuleImportError):      # its run says why it cannot load
            raise AttributeError(name) from None
        if not isinstance(target, Factory):
            raise AttributeError(name)
        return getattr(target, name)

    def __call__(self, plant, dt=None):
        """A fresh controller (:func:`build_controller`).

        Parameters
        ----------
        plant : CartPole
        dt : float or None
        """
        return build_controller(self.load(), plant, dt)


def plugin_entry_points() -> dict:
    """``name -> EntryPoint`` of the installed plugins (group :data:`ENTRY_POINT_GROUP`), in
    the order ``importlib.metadata`` finds them; the first of a repeated name wins. Nothing is
    imported."""
    from importlib.metadata import entry_points

    out = {}
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        out.setdefault(ep.name, ep)
    return out


@dataclass(frozen=True)
class UnloadableFactory:
    """The factory of a plugin that could not be loaded: designing it raises, so each of its
    rows fails with the reason (the rest of the comparison runs).

    Attributes
    ----------
    name : str
        The plugin's name.
    reason : str
        Why it could not be loaded.
    """

    name: str
    reason: str

    @property
    def description(self) -> str:
        """The report's legend entry."""
        return f"plugin {self.name!r}, not loaded ({self.reason})"

    def __call__(self, plant, dt=None):
        """Raise ``RuntimeError`` with the reason.

        Parameters
        ----------
        plant : CartPole
        dt : float or None
        """
        raise RuntimeError(f"plugin {self.name!r} could not be loaded: {self.reason}")
