"""The ``cartpole`` command line.

Each subcommand lives in its own module, which provides ``add_parser(subparsers)``; the parser
it adds sets ``func`` to a callable ``func(args) -> int``. Bad arguments (argparse's, a
``ValueError`` from the library, or an output path that cannot be written, checked before
the work) end with exit code 2 and a one-line message.

Interrupts: Ctrl-C (SIGINT) ends with exit code 130 and SIGTERM with 143, each with one line
on stderr, at any moment from start-up on; both unwind through the atomic file writer, so no
temporary or partial file is left behind.
"""
from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import re
import signal
import sys
import tempfile
from pathlib import Path

#: subcommand name -> module providing ``add_parser``
SUBCOMMANDS = {
    "simulate": "reports.cli.simulate",
    "tune": "reports.cli.tune",
    "margins": "reports.cli.margins",
    "reproduce": "reports.cli.reproduce",
    "compare": "reports.cli.compare",
    "report": "reports.cli.report",
    "robustness": "reports.cli.robustness",
    "animate": "reports.cli.animate",
    "identify": "reports.cli.identify",
    "rig": "reports.cli.rig",
}


#: What argparse should read as a negative number rather than an option: its own pattern
#: misses the exponent form (-3e2, -1e-1) and -inf.
NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$|^-inf(inity)?$",
                             re.IGNORECASE)


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line on stderr and exit code 2, and which
    reads ``-3e2`` as a number."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_NUMBER

    def error(self, message):  # noqa: D102 - argparse's hook
        self.exit(2, f"{self.prog}: error: {message}\n")


class UsageError(ValueError):
    """A bad combination of command-line options (reported like argparse's errors)."""


FIGURE_SUFFIXES = (".png", ".pdf", ".svg")


def check_figure_path(option: str, path) -> None:
    """A :class:`UsageError` unless ``path`` (if given) names a figure format we write, in a
    place that can be written (:func:`check_output_path`)."""
    if path is not None and Path(path).suffix.lower() not in FIGURE_SUFFIXES:
        raise UsageError(f"{option} must end in {', '.join(FIGURE_SUFFIXES)}; got {path}")
    check_output_path(option, path)


def check_output_path(option: str, path, *, directory: bool = False) -> None:
    """A :class:`UsageError` unless a file (or, with ``directory``, a folder of files) can be
    written at ``path``: checked before the work, by creating and removing a probe file in
    the nearest existing folder (so permissions, read-only mounts and ``/proc`` are all
    judged by the system itself)."""
    if path is None:
        return
    path = Path(path)
    if not directory and path.is_dir():
        raise UsageError(f"{option} {path} is a directory; give a file name")
    if directory and path.exists() and not path.is_dir():
        raise UsageError(f"{option} {path} is not a directory")
    folder = path if directory else path.parent
    folder = folder if str(folder) else Path(".")
    probe = folder
    while not probe.exists() and probe.parent != probe:
        probe = probe.parent
    if not probe.is_dir():
        raise UsageError(f"{option} {path}: {probe} is not a directory")
    from plant.storage import deferred_interrupts

    try:
        with deferred_interrupts():
            fd, tmp = tempfile.mkstemp(prefix=".cartpole-probe.", dir=probe)
            os.close(fd)
            os.unlink(tmp)
    except OSError as exc:
        raise UsageError(f"{option} {path}: cannot write in {probe} "
                         f"({exc.strerror or exc})") from None


def steps_note(t_final: float, dt: float) -> str | None:
    """A note saying what is run when ``t_final`` is not a whole number of steps ``dt``
    (the library takes ``N = ceil(t_final / dt)`` steps), else ``None``."""
    import math

    from analysis.simulation.harness import check_timing

    _, _, n = check_timing(t_final, dt)
    if math.isclose(n * dt, t_final, rel_tol=1e-9, abs_tol=0.0):
        return None
    return (f"note: t_final = {t_final:g} s is not a whole number of steps of dt = {dt:g} s; "
            f"running N = ceil(t_final / dt) = {n} steps, {n * dt:.10g} s")


def add_scenario_option(parser) -> None:
    """``--scenarios``: a scenario TOML file or folder (default: the standard suite)."""
    from pathlib import Path

    parser.add_argument("--scenarios", type=Path, default=None, metavar="PATH",
                        help="a scenario TOML file or a folder of them (default: the standard "
                             "suite shipped in analysis/scenarios/suite)")


def add_mechanism_option(parser) -> None:
    """``--plant NAME``: run on a mechanism instead of the cart-pole (read back by
    :func:`mechanism_scenarios`)."""
    from analysis.scenarios.scenario import LIBRARY_PLANTS

    parser.add_argument("--plant", default=None, metavar="NAME",
                        help="run on a mechanism instead of the cart-pole: one of the "
                             f"library's {', '.join(LIBRARY_PLANTS)}, or a function of "
                             "yours returning a plant.Mechanism, module:function or "
                             "path/to/file.py:function; its shipped suite runs (a function "
                             "of yours: a generated balance scenario) unless --scenarios "
                             "names scenarios on that plant; a controller that does not "
                             "apply to it shows as not applicable, with why")


def mechanism_scenarios(args) -> tuple:
    """The scenarios of ``--plant``: ``--scenarios`` (each must name that plant) or
    :func:`analysis.scenarios.scenario.mechanism_suite`; a :class:`UsageError` for options
    that name a cart-pole beside it (``--params``)."""
    from analysis.scenarios.scenario import load_scenarios, mechanism_suite, named_plant

    if getattr(args, "params", None) is not None:
        raise UsageError("--params is a cart-pole plant file; with --plant give the "
                         "mechanism's parameters in a scenario's [params] table")
    try:
        named_plant(args.plant)
    except ValueError as exc:
        raise UsageError(f"--{exc}") from None
    if args.scenarios is None:
        return mechanism_suite(args.plant)
    scenarios = load_scenarios(args.scenarios)
    other = [s for s in scenarios if s.mechanism != args.plant]
    if other:
        raise UsageError(f"--scenarios: scenario {other[0].name!r} is not on --plant "
                         f"{args.plant} (its plant: {other[0].mechanism or other[0].preset})")
    return scenarios


def add_params_option(parser) -> None:
    """``--params FILE``: a plant file (read back by :func:`params_from_args`)."""
    parser.add_argument("--params", type=Path, default=None, metavar="FILE.toml",
                        help="the plant from a plant file (TOML, as written by cartpole "
                             "identify --out or PlantParams.to_toml): the controllers are "
                             "designed on it and it is simulated, in place of --preset's")


def params_from_args(args):
    """The :class:`plant.PlantParams` of ``--params``, or ``None`` when it is not given; a
    :class:`UsageError` for a missing file (a bad one is a ``ValueError`` naming it)."""
    path = getattr(args, "params", None)
    if path is None:
        return None
    if not Path(path).is_file():
        raise UsageError(f"--params {path}: no such file")
    from plant import PlantParams

    return PlantParams.from_toml(path)


def scenarios_on_params(args, scenarios) -> tuple:
    """With ``--params``, the scenarios on the paper's preset moved onto the plant file (their
    overrides still apply; scenarios on other presets are left alone)."""
    if getattr(args, "params", None) is None:
        return tuple(scenarios)
    from analysis.scenarios.scenario import on_plant

    return on_plant(scenarios, args.params)


def lineup_names(option: str, names) -> list:
    """``names`` in the line-up's spelling (matched in any case,
    :func:`analysis.experiments.lineup.canonical_name`), each once, in the order given; a
    :class:`UsageError` naming ``option`` for a name outside the line-up.

    Parameters
    ----------
    option : str
        The command-line option, for the message.
    names : iterable of str
        The names given.
    """
    from analysis.experiments.lineup import canonical_name

    out = []
    for name in names:
        try:
            out.append(canonical_name(name))
        except ValueError as exc:
            raise UsageError(f"{option}: {exc}") from None
    return list(dict.fromkeys(out))


def add_controller_options(parser, default: str) -> None:
    """``--controllers NAME ...`` and ``--controller NAME=module:callable`` (repeatable), read
    back by :func:`controllers_from_args`.

    Parameters
    ----------
    parser : argparse.ArgumentParser
    default : str
        What runs when neither is given (for the help text).
    """
    from analysis.experiments.lineup import standard_names

    parser.add_argument("--controllers", nargs="+", default=None, metavar="NAME",
                        help="which controllers, by name: the line-up's ("
                             + ", ".join(standard_names()) + "; any case) and those "
                             "installed packages add through the 'cartpole.controllers' "
                             f"entry points (default: {default})")
    parser.add_argument("--controller", action="append", default=None,
                        metavar="NAME=MODULE:CALLABLE",
                        help="add your own controller, repeatable: NAME=module:callable "
                             "(a module on the path or in the current directory) or "
                             "NAME=path/to/file.py:callable; the callable is a factory "
                             "taking the plant (and optionally dt=) or a Controller class "
                             "(built with the plant if its constructor takes an argument, "
                             "else with none). Added to --controllers, or to the default "
                             "set; an error in it is a failed row with the reason")


def controllers_from_args(args, *, quick: bool = False):
    """The controller choice of :func:`add_controller_options` in the shape
    :func:`analysis.experiments.lineup.resolve_controllers` reads: ``None`` (the default set), or a list
    of names and ``"NAME=spec"`` items; a :class:`UsageError` for a malformed
    ``--controller``."""
    from analysis.experiments.plugins import parse_controller_option

    specs = list(getattr(args, "controller", None) or ())
    for text in specs:
        try:
            parse_controller_option(text)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    names = getattr(args, "controllers", None)
    if not specs:
        return names
    if names is None:
        from analysis.experiments.lineup import plugin_names, quick_names, standard_names

        names = list(quick_names() if quick else standard_names()) + list(plugin_names())
    return list(names) + specs


def add_plant_options(parser) -> None:
    """``--preset``, ``--params`` and ``--friction``: which plant (read back by
    :func:`plant_from_args`)."""
    from plant import FRICTION_MODELS, PRESETS

    parser.add_argument("--preset", choices=sorted(PRESETS), default=None,
                        help="plant parameters (default: paper)")
    add_params_option(parser)
    parser.add_argument("--friction", choices=FRICTION_MODELS, default=None,
                        help="override the preset's (or the plant file's) friction model")


def plant_from_args(args):
    """The :class:`plant.CartPole` that :func:`add_plant_options` describes."""
    from dataclasses import replace

    from plant import CartPole, preset

    params = params_from_args(args)
    if params is not None and args.preset is not None:
        raise UsageError("--preset and --params both name the plant; give one")
    if params is None:
        params = preset(args.preset if args.preset is not None else "paper")
    if args.friction is not None:
        params = replace(params, friction=args.friction)
    return CartPole(params)


def add_rollout_options(parser, what: str = "simulated time") -> None:
    """``--theta0``, ``--t-final``, ``--dt``, ``--integrator`` and ``--theta-limit``."""
    import math

    from plant import INTEGRATORS

    parser.add_argument("--theta0", type=float, default=math.pi / 4, metavar="RAD",
                        help="initial rod angle in rad (default: pi/4)")
    parser.add_argument("--t-final", type=float, default=15.0, metavar="S",
                        help=f"{what} in s (default: %(default)s)")
    parser.add_argument("--dt", type=float, default=1e-3, metavar="S",
                        help="plant step in s (default: %(default)s)")
    parser.add_argument("--integrator", choices=INTEGRATORS, default="paper",
                        help="update scheme (default: %(default)s, the paper's)")
    parser.add_argument("--theta-limit", type=float, default=None, metavar="RAD",
                        help="count a rollout as failed once |theta| exceeds this "
                             "(default: no limit)")


def add_quiet_option(parser) -> None:
    """``--quiet``: no progress bars (every subcommand that shows them)."""
    parser.add_argument("--quiet", action="store_true", help="no progress bars")


#: The largest ``--workers`` count.
MAX_WORKERS = 1024


def add_workers_option(parser, *, dask: bool = False) -> None:
    """``--workers``: where the work runs (read back by :func:`executor_from_args`).

    Parameters
    ----------
    parser : argparse.ArgumentParser
    dask : bool
        Also accept ``dask`` (a Dask ``LocalCluster`` on this machine) and a Dask scheduler
        address (``tcp://host:8786``).
    """
    extra = ("; 'dask' starts a Dask LocalCluster on this machine and a scheduler address "
             "(tcp://host:8786) runs on that cluster (both need the dask extra)") if dask else ""
    parser.add_argument("--workers", default=None, metavar="N|ADDR|dask" if dask else "N",
                        help="worker processes (default: one per core; 1 runs everything in "
                             f"this process; the same results either way){extra}")


def workers_from_args(args, *, dask: bool = False):
    """The ``--workers`` value: ``None`` (the default), an ``int`` in 1..MAX_WORKERS, or,
    with ``dask``, ``"dask"`` or a scheduler address (a ``str`` with ``://``)."""
    value = args.workers
    if value is None:
        return None
    if dask and (value == "dask" or "://" in value):
        return value
    try:
        n = int(value)
    except ValueError:
        allowed = "an integer >= 1, 'dask' or a scheduler address" if dask else "an integer"
        raise UsageError(f"--workers must be {allowed}; got {value!r}") from None
    if not 1 <= n <= MAX_WORKERS:
        raise UsageError(f"--workers must be in 1..{MAX_WORKERS}; got {n}")
    return n


@contextlib.contextmanager
def executor_from_args(workers):
    """The executor for a ``--workers`` value (:func:`workers_from_args`), closed at the end:
    the value itself for the default (``None``) and a number of processes (see
    :func:`analysis.common.executors.resolve`), a Dask ``LocalCluster``'s client for
    ``"dask"``, or a client of the scheduler at an address.

    Parameters
    ----------
    workers : None, int or str
    """
    if workers is None or isinstance(workers, int):
        yield workers
        return
    from analysis.common import executors

    client = executors.local_cluster() if workers == "dask" else executors.connect(workers)
    try:
        yield client
    finally:
        cluster = getattr(client, "cluster", None)
        client.close()
        if cluster is not None and workers == "dask":
            cluster.close()


def build_parser() -> argparse.ArgumentParser:
    """The full parser with every subcommand registered."""
    parser = OneLineParser(
        prog="cartpole",
        description="Compare controllers on the inverted pendulum on a cart: simulate, tune, "
                    "analyse stability margins, and write comparison reports.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)
    sub.required = True
    for module in SUBCOMMANDS.values():
        importlib.import_module(module).add_parser(sub)
    return parser


class Terminated(BaseException):
    """Raised by the SIGTERM handler of :func:`main` (a ``BaseException``, like
    ``KeyboardInterrupt``, so that only cleanup code sees it)."""


EXIT_CODES = {signal.SIGINT: 130, signal.SIGTERM: 143}
_SIGNAL_WORDS = {signal.SIGINT: "interrupted", signal.SIGTERM: "terminated"}


class _Signals:
    """The first interrupt seen by :func:`main` and whether the work is over."""

    received: int | None = None
    swallowed: int | None = None      # an interrupt a C callback swallowed (resent)
    finished = False
    keep = False                      # main() runs as the program (see keep_signal_handlers)
    command = "cartpole"
    previous_hook = staticmethod(sys.__unraisablehook__)


def _on_signal(signum, frame):
    if _Signals.received is not None:      # already unwinding: one exception is enough
        return
    _Signals.received = signum
    if _Signals.finished:                  # after the work: every file is complete
        if not _Signals.keep:              # main() called from code, returning now
            return
        _report_signal()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(EXIT_CODES[signum])
    exc = KeyboardInterrupt() if signum == signal.SIGINT else Terminated(signum)
    writer = sys.modules.get("plant.storage")
    if writer is not None:
        writer.interrupt(exc)              # deferred while a temporary file is being named
    else:
        raise exc


def _on_unraisable(unraisable):
    """An interrupt raised inside a callback from C (llvmlite calls Python through ctypes
    while numba compiles) is swallowed there and printed as "Exception ignored": say nothing,
    and send the signal again a moment later, when it can unwind the work."""
    signum = _Signals.received
    if signum is None or not isinstance(unraisable.exc_value, (KeyboardInterrupt, Terminated)):
        _Signals.previous_hook(unraisable)
        return
    import threading

    _Signals.received = None          # the next delivery raises again
    _Signals.swallowed = signum
    timer = threading.Timer(0.02, os.kill, (os.getpid(), signum))
    timer.daemon = True
    timer.start()


def _report_signal() -> int:
    signum = _Signals.received
    print(f"{_Signals.command}: {_SIGNAL_WORDS[signum]}; no partial files were left",
          file=sys.stderr)
    return EXIT_CODES[signum]


def main(argv=None, *, keep_signal_handlers: bool | None = None) -> int:
    """Entry point of the ``cartpole`` console script.

    Parameters
    ----------
    argv : list of str or None
        Arguments (default ``sys.argv[1:]``).
    keep_signal_handlers : bool or None
        Leave the SIGINT/SIGTERM handlers installed on return (default: when ``argv`` is
        None, i.e. when run as the program, so that a signal arriving while the process
        exits is still one line and the right exit code).
    """
    keep = argv is None if keep_signal_handlers is None else keep_signal_handlers
    _Signals.received, _Signals.finished, _Signals.command = None, False, "cartpole"
    _Signals.swallowed, _Signals.keep = None, keep
    previous = {}
    for signum in EXIT_CODES:
        try:
            previous[signum] = signal.signal(signum, _on_signal)
        except ValueError:                 # not the main thread: leave signals alone
            pass
    previous_hook = sys.unraisablehook
    if previous:
        _Signals.previous_hook = staticmethod(previous_hook)
        sys.unraisablehook = _on_unraisable
    try:
        try:
            parser = build_parser()
            args = parser.parse_args(argv)
            _Signals.command = f"cartpole {args.command}"
            rc = int(args.func(args) or 0)
        except ValueError as exc:
            rc = 2
            if _Signals.received is None:
                print(f"{_Signals.command}: error: {exc}", file=sys.stderr)
        except BrokenPipeError:             # stdout closed early (| head): stop quietly
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            rc = 1
        except OSError as exc:
            rc = 2
            where = f" ({exc.filename})" if getattr(exc, "filename", None) else ""
            if _Signals.received is None:
                print(f"{_Signals.command}: error: {exc.strerror or exc}{where}",
                      file=sys.stderr)
        except (KeyboardInterrupt, Terminated):
            if _Signals.received is None:   # a KeyboardInterrupt not from our handler
                _Signals.received = signal.SIGINT
        except Exception:
            if _Signals.received is None:
                raise
            # the interrupt, wrapped on its way (a RuntimeError from __set_name__ during an
            # import, for one): report it as the interrupt it is
        except SystemExit as exc:           # argparse's --help and usage errors
            if not keep:
                raise
            rc = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        if _Signals.received is None:
            _Signals.received = _Signals.swallowed
        if _Signals.received is not None:   # also when a library swallowed the interrupt
            rc = _report_signal()
        _Signals.finished = True
        if keep:
            # As the program, exit here: during the interpreter's own shutdown a signal would
            # meet the default handlers again, and an interrupt that passed through code run
            # by PyRun_* at start-up makes it re-raise SIGINT whatever the exit status. Every
            # file is complete (atomic_writer) and the streams are flushed.
            try:
                sys.stdout.flush()
                sys.stderr.flush()
            except OSError:
                pass
            os._exit(rc)
        return rc
    finally:
        if not keep:
            for signum, handler in previous.items():
                signal.signal(signum, handler)
            sys.unraisablehook = previous_hook


if __name__ == "__main__":   # pragma: no cover
    sys.exit(main())
