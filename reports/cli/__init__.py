"""The ``cartpole`` command line.

Each subcommand lives in its own module, which provides ``add_parser(subparsers)``; the parser
it adds sets ``func`` to a callable ``func(args) -> int``. Bad arguments (argparse's or a
``ValueError`` from the library) end with exit code 2 and a one-line message.
"""
from __future__ import annotations

import argparse
import importlib
import sys

#: subcommand name -> module providing ``add_parser``
SUBCOMMANDS = {
    "simulate": "reports.cli.simulate",
    "tune": "reports.cli.tune",
    "margins": "reports.cli.margins",
    "reproduce": "reports.cli.reproduce",
    "robustness": "reports.cli.robustness",
}


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line on stderr and exit code 2."""

    def error(self, message):  # noqa: D102 - argparse's hook
        self.exit(2, f"{self.prog}: error: {message}\n")


class UsageError(ValueError):
    """A bad combination of command-line options (reported like argparse's errors)."""


FIGURE_SUFFIXES = (".png", ".pdf", ".svg")


def check_figure_path(option: str, path) -> None:
    """A :class:`UsageError` unless ``path`` (if given) names a figure format we write."""
    if path is not None and path.suffix.lower() not in FIGURE_SUFFIXES:
        raise UsageError(f"{option} must end in {', '.join(FIGURE_SUFFIXES)}; got {path}")


def add_plant_options(parser) -> None:
    """``--preset`` and ``--friction``: which plant (read back by :func:`plant_from_args`)."""
    from plant import FRICTION_MODELS, PRESETS

    parser.add_argument("--preset", choices=sorted(PRESETS), default="paper",
                        help="plant parameters (default: %(default)s)")
    parser.add_argument("--friction", choices=FRICTION_MODELS, default=None,
                        help="override the preset's friction model")


def plant_from_args(args):
    """The :class:`plant.CartPole` that :func:`add_plant_options` describes."""
    from dataclasses import replace

    from plant import CartPole, preset

    params = preset(args.preset)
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


def main(argv=None) -> int:
    """Entry point of the ``cartpole`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ValueError as exc:
        print(f"cartpole {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"cartpole {args.command}: interrupted; no partial files were left",
              file=sys.stderr)
        return 130


if __name__ == "__main__":   # pragma: no cover
    sys.exit(main())
