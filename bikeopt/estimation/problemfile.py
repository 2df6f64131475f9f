"""Problem files: plain Python files in ``problems/`` that state identification problems.

A problem file defines

- ``problem(**grid_point) -> IdentificationProblem`` (required), whose keyword parameters are
  the grid's keywords;
- ``GRID`` (optional): keyword -> list of values; ``bikeopt run`` fits every combination;
- ``SETTINGS`` (optional): a :class:`~bikeopt.estimation.settings.FitSettings` (default
  ``FitSettings()``).

Importing a problem file does no work beyond defining these. Loading one checks all of it
before any fit starts, and a file that does not load is named with the line that failed.
"""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import itertools
import sys
import traceback
from dataclasses import dataclass
from pathlib import Path

from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.problem import IdentificationProblem
from bikeopt.estimation.settings import FitSettings


@dataclass(frozen=True)
class ProblemFile:
    """A loaded problem file.

    Attributes
    ----------
    path : Path
    sha256 : str
        Hash of the file's text (recorded in every result).
    factory : callable
        ``problem(**kw) -> IdentificationProblem``.
    grid : dict
        Keyword -> tuple of values; the file's ``GRID`` (empty if none).
    settings : FitSettings
        The file's ``SETTINGS``.
    """

    path: Path
    sha256: str
    factory: object
    grid: dict
    settings: FitSettings

    @property
    def keywords(self) -> tuple:
        """The keyword parameters of ``problem()``."""
        return _keywords(self.factory)

    def points(self, **overrides) -> list[dict]:
        """The grid points, an override replacing that keyword's grid values.

        Parameters
        ----------
        **overrides
            Keyword -> value or sequence of values.

        Returns
        -------
        list of dict
        """
        grid = dict(self.grid)
        for key, value in overrides.items():
            if key not in self.keywords:
                raise BikeoptInputError(key, value, f"a keyword of problem() in {self.path.name}"
                                        f": {list(self.keywords)}", str(self.path))
            values = tuple(value) if isinstance(value, (list, tuple)) else (value,)
            if not values:
                raise BikeoptInputError(key, list(values), "at least one value", str(self.path))
            grid[key] = values
        keys = list(grid)
        return [dict(zip(keys, combo, strict=True))
                for combo in itertools.product(*(grid[k] for k in keys))]

    def make(self, point: dict) -> IdentificationProblem:
        """The problem of one grid point.

        Parameters
        ----------
        point : dict
            Keyword -> value.

        Returns
        -------
        IdentificationProblem
        """
        try:
            problem = self.factory(**point)
        except BikeoptInputError:
            raise
        except (Exception, SystemExit) as exc:
            raise BikeoptInputError("problem()", point, f"a call that returns a problem "
                                    f"({_where(exc, self.path)})", str(self.path)) from None
        if not isinstance(problem, IdentificationProblem):
            raise BikeoptInputError("problem()", type(problem).__name__,
                                    "an IdentificationProblem", str(self.path))
        return problem

    def problems(self, **overrides) -> list[IdentificationProblem]:
        """One problem per grid point (see :meth:`points`).

        Parameters
        ----------
        **overrides
            Keyword -> value or values.

        Returns
        -------
        list of IdentificationProblem
        """
        return [self.make(point) for point in self.points(**overrides)]


def _keywords(factory) -> tuple:
    params = inspect.signature(factory).parameters.values()
    return tuple(p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY))


def _where(exc: BaseException, path: Path) -> str:
    """``Type: message`` with the line of ``path`` where it happened, if any."""
    line = None
    if isinstance(exc, SyntaxError) and exc.filename and Path(exc.filename) == path:
        line = exc.lineno
    for frame in traceback.extract_tb(exc.__traceback__):
        if Path(frame.filename).resolve() == path.resolve():
            line = frame.lineno
    text = f"{type(exc).__name__}: {exc}".strip()
    return f"line {line}: {text}" if line else text


def _check_grid(grid, keywords, path: Path) -> dict:
    where = str(path)
    if not isinstance(grid, dict):
        raise BikeoptInputError("GRID", grid, "a dict of keyword -> list of values", where)
    checked = {}
    for key, values in grid.items():
        if key not in keywords:
            raise BikeoptInputError(f"GRID[{key!r}]", values, "a keyword parameter of problem()"
                                    f" ({list(keywords)}; not one taken by **kwargs, which "
                                    "would give the same fit twice)", where)
        if not isinstance(values, (list, tuple)):
            raise BikeoptInputError(f"GRID[{key!r}]", values, "a list of values", where)
        if not values:
            raise BikeoptInputError(f"GRID[{key!r}]", list(values), "at least one value", where)
        checked[key] = tuple(values)
    return checked


def load_problem_file(path) -> ProblemFile:
    """Import a problem file and check its ``problem``, ``GRID`` and ``SETTINGS``.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    ProblemFile
    """
    path = Path(path)
    if not path.is_file() or path.suffix != ".py":
        raise BikeoptInputError("PROBLEM", str(path), "an existing problem file (*.py)")
    text = path.read_bytes()
    name = "bikeopt_problem_" + hashlib.sha1(str(path.resolve()).encode()).hexdigest()[:8]
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except BikeoptInputError:
        raise
    except (Exception, SystemExit) as exc:  # any error inside the file is the file's, named
        # with its line; sys.exit() in it too (it ended bikeopt silently with the file's status).
        # KeyboardInterrupt is not caught: Ctrl-C stops the command.
        raise BikeoptInputError("PROBLEM", str(path),
                                f"a problem file that loads ({_where(exc, path)})") from None
    finally:
        sys.modules.pop(name, None)
    factory = getattr(module, "problem", None)
    if not callable(factory):
        raise BikeoptInputError("PROBLEM", str(path), "a file defining problem(**kw)")
    settings = getattr(module, "SETTINGS", FitSettings())
    if not isinstance(settings, FitSettings):
        raise BikeoptInputError("SETTINGS", type(settings).__name__, "a FitSettings",
                                str(path))
    grid = _check_grid(getattr(module, "GRID", {}), _keywords(factory), path)
    return ProblemFile(path=path, sha256=hashlib.sha256(text).hexdigest(), factory=factory,
                       grid=grid, settings=settings)


def load_problem(path, **overrides) -> IdentificationProblem:
    """The first problem of a file after ``overrides`` (see :meth:`ProblemFile.points`).

    Parameters
    ----------
    path : str or Path
    **overrides
        Keyword -> value or values.

    Returns
    -------
    IdentificationProblem
    """
    pfile = load_problem_file(path)
    return pfile.make(pfile.points(**overrides)[0])
