"""The ``bgc`` command line: a thin layer over the API; user errors print and exit 2."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from . import __version__
from .diagnostics import BgcError, render_all
from .elaborate import load

EXIT_USER_ERROR = 2


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="bgc", description="bgc, a bond-graph compiler: .bg models to simulation code.",
        epilog="Run 'bgc COMMAND --help' for the options of a command.")
    parser.add_argument("--version", action="version", version=f"bgc {__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    check = commands.add_parser(
        "check", help="parse and validate a model, print a summary",
        description="Parse and validate a .bg model and print a summary: elements by kind, bonds, "
                    "parameters, signals, declared states, modes, events and outputs. Errors are "
                    "printed as file:line:col: error: ... and the exit code is 2.")
    _model_arguments(check)
    return parser


def _model_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("model", metavar="MODEL.bg", help="the bond-graph file")
    parser.add_argument("--model", dest="model_name", metavar="NAME",
                        help="which model of the file (default: the last one defined)")


def _check(args: argparse.Namespace) -> int:
    from .summary import summarise

    print(summarise(load(args.model, args.model_name)))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    handlers = {"check": _check}
    try:
        return handlers[args.command](args)
    except BgcError as error:
        sys.stderr.write(render_all(error, getattr(error, "sources", {})))
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        sys.stderr.write("bgc: interrupted\n")
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
