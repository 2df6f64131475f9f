"""Helpers shared by the subcommands: argument types that fail with a one-line message."""

from __future__ import annotations

import argparse
from pathlib import Path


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


def distinct_float_list(text: str) -> list[float]:
    """:func:`float_list` without repeats (options that select grid points, ``--speeds``).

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
        If a part is not a number or a value is given twice (it would select one grid point
        twice).
    """
    return _refuse_repeats(text, float_list(text), "values", "{:g}")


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


def distinct_names(text: str) -> tuple[str, ...]:
    """:func:`names` without repeats (options that select grid points, ``--conditions``).

    Parameters
    ----------
    text : str
        The option's value as typed.

    Returns
    -------
    tuple of str
    """
    return _refuse_repeats(text, names(text), "names", "{!r}")


def _refuse_repeats(text: str, parts, what: str, show: str):
    """``parts`` unless one is given twice (it would select one grid point twice)."""
    twice = next((p for i, p in enumerate(parts) if p in parts[:i]), None)
    if twice is not None:
        raise expected(text, f"different {what} ({show.format(twice)} is given twice)")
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


def at_least_two(text: str) -> int:
    """A whole number >= 2 (bootstrap replicates: one gives no spread).

    Parameters
    ----------
    text : str
        The option's value as typed.

    Returns
    -------
    int
    """
    return _integer(text, 2, "a whole number >= 2")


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


def check_data_speeds(tasks, speeds, field: str = "--speeds") -> None:
    """Refuse requested speeds at which a task's dataset has no run, before the batch starts.

    Without this check such a task fails in its worker after the data were prepared, and the
    batch ends with a recorded failure (exit 1) instead of a named error. Only the speeds the
    data have are compared (from the manifest, or from the settings of a built-in
    ``default:KIND`` dataset, which is not generated for this); which rider and condition have
    runs at a speed is still checked by the task itself.

    Parameters
    ----------
    tasks : sequence of Task
        The batch (:func:`bikeopt.batch.tasks.expand`).
    speeds : sequence of float or None
        The option's values [m/s]; None checks nothing.
    field : str
        The option's name, for the error.

    Raises
    ------
    BikeoptInputError
        Naming ``field``, the requested speeds and the speeds of the dataset.
    """
    if not speeds:
        return
    from bikeopt.data.manifest import read_manifest
    from bikeopt.data.synthetic import default_settings
    from bikeopt.errors import BikeoptInputError
    from bikeopt.estimation.experiment import SPEED_MATCH, Experiment, dataset_path

    known = {}
    for task in tasks:
        data = task.problem.data
        if not isinstance(data, Experiment):
            continue
        if data.dataset not in known:
            kind = data.dataset.partition(":")[2]
            if (data.dataset.startswith("default:") and kind in ("lateral", "steering")
                    and not Path(data.dataset).exists()):
                known[data.dataset] = sorted(set(default_settings(kind).speeds))
            else:
                folder = dataset_path(data.dataset)
                known[data.dataset] = sorted({r.speed for r in read_manifest(folder).runs})
        have = known[data.dataset]
        if not any(abs(task.problem.speed - v) < SPEED_MATCH for v in have):
            raise BikeoptInputError(field, ",".join(map(str, speeds)), "speeds of the data: "
                                    f"dataset {data.dataset} has runs at "
                                    f"{', '.join(f'{v:g}' for v in have)} m/s (none at "
                                    f"{task.problem.speed:g} m/s)")
