"""Entry point of the ``bikeopt`` command.

Each subcommand lives in its own module of :mod:`bikeopt.cli` with ``register(subparsers)``
(adds its parser and sets ``func``). Bad input raises :class:`~bikeopt.errors.BikeoptInputError`,
printed here as a one-line error with exit status 2.
"""

from __future__ import annotations

from bikeopt.runtime import single_blas_thread

single_blas_thread()  # before NumPy is imported (bikeopt.runtime says why)

import argparse  # noqa: E402
import importlib  # noqa: E402
import sys  # noqa: E402

from bikeopt import __version__  # noqa: E402
from bikeopt.errors import BikeoptError  # noqa: E402

SUBCOMMANDS = ("eig", "simulate", "figures", "data", "sensors", "fir", "haptics", "run",
               "compare", "reproduce", "identifiability")


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (no usage dump) with exit status 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    """The ``bikeopt`` parser with every subcommand of :data:`SUBCOMMANDS` registered.

    Returns
    -------
    argparse.ArgumentParser
        Its usage errors are one line with exit status 2.
    """
    parser = _Parser(prog="bikeopt", description="Identification of bicycle rider control.")
    parser.add_argument("--version", action="version", version=f"bikeopt {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                parser_class=_Parser)
    for name in SUBCOMMANDS:
        importlib.import_module(f"bikeopt.cli.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the ``bikeopt`` command.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments without the program name (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit status: the subcommand's, 2 after a :class:`~bikeopt.errors.BikeoptError` (printed
        as ``bikeopt <cmd>: error: ...``), 0 when the output pipe was closed early.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except BikeoptError as exc:
        print(f"bikeopt {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into head and friends
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    sys.exit(main())
