"""Helpers shared by the subcommands: argument types that fail with a one-line message."""

from __future__ import annotations

import argparse


def expected(text: str, what: str) -> argparse.ArgumentTypeError:
    """The error of an option value that is not ``what``.

    The parser of :mod:`bikeopt.cli.main` prints it as ``bikeopt CMD: error: --OPTION = 'TEXT';
    expected WHAT``, the one form of every bikeopt input error.

    Parameters
    ----------
    text : str
        The value as typed.
    what : str
        What was expected.

    Returns
    -------
    argparse.ArgumentTypeError
    """
    return argparse.ArgumentTypeError(f"= {text!r}; expected {what}")

def float_list(text: str) -> list[float]:
    """Comma-separated floats, e.g. ``-111.62,1.8`` (use ``--opt=-1,...`` for a leading minus).

    Parameters
    ----------
    text : str
        The option's value.

    Returns
    -------
    list of float

    Raises
    ------
    argparse.ArgumentTypeError
        If a part is not a number (argparse prints it as a one-line usage error).
    """
    try:
        return [float(part) for part in text.split(",")]
    except ValueError:
        raise expected(text, "a comma-separated list of numbers") from None


def speed_range(text: str) -> tuple[float, float, float]:
    """``START:STOP:STEP`` in m/s.

    Parameters
    ----------
    text : str
        The option's value.

    Returns
    -------
    start, stop, step : float
        Speeds [m/s] with ``start < stop`` and ``step > 0``.

    Raises
    ------
    argparse.ArgumentTypeError
        If the value is not three numbers of that form.
    """
    parts = text.split(":")
    if len(parts) != 3:
        raise expected(text, "START:STOP:STEP")
    try:
        start, stop, step = (float(p) for p in parts)
    except ValueError:
        raise expected(text, "START:STOP:STEP of numbers") from None
    if not step > 0 or not stop > start:
        raise expected(text, "START:STOP:STEP with START < STOP and STEP > 0")
    return start, stop, step


def names(text: str) -> tuple[str, ...]:
    """Comma-separated names, e.g. ``delta,phi``.

    Parameters
    ----------
    text : str
        The option's value as typed.

    Returns
    -------
    tuple of str
    """
    parts = tuple(p.strip() for p in text.split(",") if p.strip())
    if not parts:
        raise expected(text, "a comma-separated list of names")
    return parts


def _integer(text: str, low: int, what: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise expected(text, what) from None
    if value < low:
        raise expected(text, what)
    return value


def positive_int(text: str) -> int:
    """A whole number >= 1.

    Parameters
    ----------
    text : str
        The option's value as typed.

    Returns
    -------
    int
    """
    return _integer(text, 1, "a whole number >= 1")


def non_negative_int(text: str) -> int:
    """A whole number >= 0 (seeds).

    Parameters
    ----------
    text : str
        The option's value as typed.

    Returns
    -------
    int
    """
    return _integer(text, 0, "a whole number >= 0")
