"""Entry point of the ``bikeopt`` command.

Each subcommand lives in its own module of :mod:`bikeopt.cli` with ``register(subparsers)``
(adds its parser and sets ``func``, and ``resume_hint`` where a rerun continues an interrupted
run). Bad input raises :class:`~bikeopt.errors.BikeoptInputError`, printed here as a one-line
error with exit status 2; Ctrl-C and broken pipes end as :mod:`bikeopt.cli.exits` says.
"""

from __future__ import annotations

from bikeopt.runtime import single_blas_thread

single_blas_thread()  # before NumPy is imported (bikeopt.runtime says why)

import argparse  # noqa: E402
import importlib  # noqa: E402
import re  # noqa: E402
import sys  # noqa: E402

from bikeopt import __version__  # noqa: E402
from bikeopt.cli import exits  # noqa: E402
from bikeopt.errors import BikeoptError  # noqa: E402

SUBCOMMANDS = ("eig", "simulate", "figures", "data", "sensors", "fir", "haptics", "run",
               "bootstrap", "compare", "reproduce", "identifiability", "select", "cache",
               "adopt", "checks")


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (no usage dump) with exit status 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {_one_form(message)} (see '{self.prog} --help')\n")


_VALUE = re.compile(r"^argument (?P<opt>[^:]+): = (?P<rest>.+)$", re.S)
_CHOICE = re.compile(r"^argument (?P<opt>[^:]+): invalid choice: (?P<value>.+?) "
                     r"\(choose from (?P<choices>.+)\)$", re.S)
_TYPE = re.compile(r"^argument (?P<opt>[^:]+): invalid (?P<type>\w+) value: (?P<value>.+)$", re.S)


def _one_form(message: str) -> str:
    """argparse's value errors in bikeopt's ``FIELD = VALUE; expected WHAT`` form."""
    if m := _VALUE.match(message):
        return f"{m['opt']} = {m['rest']}"
    if m := _CHOICE.match(message):
        return f"{m['opt']} = {m['value']}; expected one of {m['choices']}"
    if m := _TYPE.match(message):
        what = {"float": "a real number", "int": "a whole number"}.get(m["type"], m["type"])
        return f"{m['opt']} = {m['value']}; expected {what}"
    return message


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The ``bikeopt`` parser with every subcommand of :data:`SUBCOMMANDS` registered.

    Parameters
    ----------
    only : str, optional
        Register just this subcommand (some subcommands import heavy modules for their help
        texts: building one parser saves most of a second).

    Returns
    -------
    argparse.ArgumentParser
        Its usage errors are one line with exit status 2.
    """
    parser = _Parser(prog="bikeopt", description="Identification of bicycle rider control.")
    parser.add_argument("--version", action="version", version=f"bikeopt {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                parser_class=_Parser)
    for name in SUBCOMMANDS if only is None else (only,):
        importlib.import_module(f"bikeopt.cli.{name}").register(sub)
    return parser


def _subcommand(argv: list[str]) -> str | None:
    """The subcommand named by ``argv`` (top-level options take no values, so it is the first
    word that is not an option), or None."""
    first = next((a for a in argv if not a.startswith("-")), None)
    return first if first in SUBCOMMANDS else None


def main(argv: list[str] | None = None) -> int:
    """Run the ``bikeopt`` command.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments without the program name (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit status: the subcommand's; 2 after a :class:`~bikeopt.errors.BikeoptError`
        (printed as ``bikeopt <cmd>: error: ...``); 130 after Ctrl-C (one line); 141, quietly,
        when stdout's reader has gone; 1 after a broken pipe that is not stdout's.
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    command, hint = _subcommand(argv) or "", ""
    try:
        parser = build_parser(_subcommand(argv))
        args = parser.parse_args(argv)
        command, hint = args.command, getattr(args, "resume_hint", "")
        status = int(args.func(args) or 0)
        sys.stdout.flush()  # output still buffered fails here, not in the interpreter's exit
        return status
    except BikeoptError as exc:
        print(f"bikeopt {command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(exits.interrupted_line(command, hint), file=sys.stderr)
        return exits.INTERRUPTED
    except BrokenPipeError as exc:
        if exits.stdout_is_broken():  # output piped into head and friends
            exits.silence_stdout()
            return exits.BROKEN_STDOUT
        print(exits.broken_pipe_line(command, exc), file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
