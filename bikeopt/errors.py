"""Errors raised by bikeopt on bad input.

Every check in bikeopt raises :class:`BikeoptInputError` (a ``ValueError``) with a message that
names the field, the value found and what was expected, so that users never see a NumPy traceback
from deep inside a computation.
"""

from __future__ import annotations

import math
from typing import Any


class BikeoptError(Exception):
    """Base class of bikeopt's own errors."""


class BikeoptInputError(BikeoptError, ValueError):
    """Bad input: names the field, the value and what was expected.

    Parameters
    ----------
    field : str
        Name of the offending parameter, column, argument or file.
    value : object
        The value that was found.
    expected : str
        What would have been accepted.
    where : str, optional
        Context (a file, a parameter set, a command) prefixed to the message.
    """

    def __init__(self, field: str, value: Any, expected: str, where: str | None = None):
        self.field = field
        self.value = value
        self.expected = expected
        self.where = where
        prefix = f"{where}: " if where else ""
        super().__init__(f"{prefix}{field} = {_short(value)}; expected {expected}")

    def __reduce__(self):
        # Rebuilt from its parts when it crosses a process boundary (a worker's error).
        return type(self), (self.field, self.value, self.expected, self.where)


def _short(value: Any) -> str:
    if hasattr(value, "item") and getattr(value, "ndim", 1) == 0:
        value = value.item()  # numpy scalars print as plain numbers
    text = repr(value)
    if len(text) <= 80:
        return text
    if isinstance(value, str):  # keep both ends: a path's file name is at its end
        return text[:30] + "..." + text[-47:]
    return text[:77] + "..."


def require_finite(field: str, value: float, where: str | None = None) -> float:
    """Return ``value`` as float, raising :class:`BikeoptInputError` if it is NaN or infinite.

    Parameters
    ----------
    field : str
        Name of the checked input, used in the error message.
    value : float or object
        The value to check; anything ``float()`` accepts.
    where : str, optional
        Context prefixed to the error message (a file, a parameter set, a command).

    Returns
    -------
    float
        ``value`` as a finite float.

    Raises
    ------
    BikeoptInputError
        If ``value`` is not a real number or is NaN or infinite.
    """
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise BikeoptInputError(field, value, "a real number", where) from None
    if not math.isfinite(number):
        raise BikeoptInputError(field, value, "a finite real number", where)
    return number


def require_positive(field: str, value: float, where: str | None = None) -> float:
    """Return ``value`` as float, raising unless it is finite and strictly positive.

    Parameters
    ----------
    field : str
        Name of the checked input, used in the error message.
    value : float or object
        The value to check; anything ``float()`` accepts.
    where : str, optional
        Context prefixed to the error message (a file, a parameter set, a command).

    Returns
    -------
    float
        ``value`` as a finite float > 0.

    Raises
    ------
    BikeoptInputError
        If ``value`` is not a finite real number > 0.
    """
    number = require_finite(field, value, where)
    if number <= 0.0:
        raise BikeoptInputError(field, value, "a value > 0", where)
    return number
