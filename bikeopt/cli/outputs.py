"""Checks of a command's output paths, run before any work (docs/limits.md, "Overwrite rules").

Every command that writes calls :func:`file_output` or :func:`folder_output` on its ``--out``
(and :func:`plot_output` on ``--plot``) first, then writes under :func:`policy`, so that:

- nothing exists at an output name unless ``--force`` is given, and even then only a regular
  file is replaced: a link, folder, device node, FIFO or socket is always refused;
- an output folder may exist (its other files are left alone) but must not be a link or a file;
  the batch folders of ``run``, ``reproduce`` and ``bootstrap`` must moreover be new, empty of
  files or bikeopt's own, checked by :func:`bikeopt.batch.mark.check` before any work;
- missing folders are created only inside the current folder; elsewhere the folder that will
  hold the output must exist, except that a command's own output folder may be created in an
  existing one. A mistyped absolute path therefore never creates folders from the root.

Nothing is created by these checks: the writers create the folders as they write.
"""

from __future__ import annotations

import fnmatch
import os
from pathlib import Path

from bikeopt.errors import BikeoptInputError
from bikeopt.io import check_target, overwrite_allowed, path_kind


def add_force(parser, what: str = "output files") -> None:
    """Add the ``--force`` option of a writing command.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The command's parser.
    what : str
        What ``--force`` replaces, for the help text.
    """
    parser.add_argument("--force", action="store_true",
                        help=f"replace {what} that already exist (regular files only; links, "
                        "folders and devices are never replaced)")


def policy(args):
    """The overwrite setting of a command: ``with policy(args): ...`` around its writes.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options (``args.force``; absent means False).

    Returns
    -------
    contextlib.AbstractContextManager
        :func:`bikeopt.io.overwrite_allowed` with ``--force``.
    """
    return overwrite_allowed(bool(getattr(args, "force", False)))


def _name_check(text: str, field: str) -> Path:
    path = Path(text)
    if not text or path.name in ("", ".", "..") or text.endswith(("/", os.sep)):
        raise BikeoptInputError(field, text, "a file name")
    if "\x00" in text:
        raise BikeoptInputError(field, text, "a path without NUL characters")
    return path


def check_creatable(folder: Path, field: str, text: str, own: bool = False) -> Path:
    """Check that ``folder`` exists or the rule allows creating it (module docstring).

    Nothing is created here: the writers create missing folders when they write, so a command
    refused later leaves no empty folder behind.

    Parameters
    ----------
    folder : Path
        The folder that must exist.
    field, text : str
        The option and its value, for the error.
    own : bool
        ``folder`` is the command's own output folder (it may be created in an existing one
        anywhere).
    """
    folder = Path(os.path.abspath(folder))
    existing, missing = folder, []
    while path_kind(existing) is None and existing != existing.parent:
        missing.append(existing)
        existing = existing.parent
    kind = path_kind(existing)
    if kind == "a symbolic link" and os.path.isdir(existing):
        kind = "a folder"
    if kind != "a folder":
        raise BikeoptInputError(field, text, f"a path inside a folder ({existing} is {kind})")
    if not missing:
        return folder
    cwd = os.path.realpath(os.getcwd())
    here = os.path.realpath(existing)
    inside_cwd = here == cwd or here.startswith(cwd.rstrip(os.sep) + os.sep)
    if not (inside_cwd or (own and len(missing) == 1)):
        raise BikeoptInputError(field, text, f"a path in an existing folder ({missing[-1]} does "
                                "not exist; bikeopt creates missing folders only inside the "
                                f"current folder {cwd})")
    return folder


def file_output(text: str, force: bool, field: str = "--out",
                suffixes: tuple | None = None) -> Path:
    """Check an output file path, and that its folder exists or may be created.

    Parameters
    ----------
    text : str
        The option's value.
    force : bool
        ``--force``: an existing regular file may be replaced.
    field : str
        The option's name.
    suffixes : tuple of str, optional
        Accepted endings (lower case, with the dot).
    """
    path = _name_check(text, field)
    if suffixes and path.suffix.lower() not in suffixes:
        raise BikeoptInputError(field, text, f"a file name ending in {', '.join(suffixes)}")
    check_target(path, force, field)
    check_creatable(path.parent, field, text)
    return path


def plot_formats() -> tuple[str, ...]:
    """File endings matplotlib's Agg backend can write (``.png``, ``.pdf``, ``.svg``, ...)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    return tuple(f".{ext}" for ext in sorted(FigureCanvasAgg.get_supported_filetypes()))


def plot_output(text: str | None, force: bool, field: str = "--plot",
                other: Path | None = None) -> Path | None:
    """:func:`file_output` for a figure (a format matplotlib writes); None passes through.

    Parameters
    ----------
    text : str or None
        The option's value.
    force : bool
        ``--force``.
    field : str
        The option's name.
    other : Path, optional
        A second output of the command, which the figure must not overwrite.

    Returns
    -------
    Path or None
    """
    if text is None:
        return None
    path = _name_check(text, field)
    formats = plot_formats()
    if path.suffix.lower() not in formats:
        raise BikeoptInputError(field, text, f"a figure file ending in one of "
                                f"{', '.join(formats)}")
    if other is not None and os.path.abspath(path) == os.path.abspath(other):
        raise BikeoptInputError(field, text, "a file other than --out")
    return file_output(text, force, field)


def folder_output(text: str, force: bool, field: str = "--out", files=(),
                  patterns=()) -> Path:
    """Check an output folder (new, or existing) and the files the command will write into it.

    Parameters
    ----------
    text : str
        The option's value.
    force : bool
        ``--force``.
    field : str
    files : sequence of str
        Names (relative to the folder) the command writes: each must be free, or a regular
        file with ``force``.
    patterns : sequence of str
        Glob patterns (relative, ``figures/rider-irfs-*.png``) of names only known once the work
        is done: an existing match counts as taken.
    """
    # A folder may be written with a trailing slash (``--out results/fir/``).
    stripped = text.rstrip("/" + os.sep) if len(text) > 1 else text
    path = _name_check(stripped or text, field)
    kind = path_kind(path)
    if kind == "a symbolic link":
        raise BikeoptInputError(field, text, "a folder that is not a symbolic link (bikeopt "
                                "never writes through a link)")
    if kind not in (None, "a folder"):
        raise BikeoptInputError(field, text, f"a folder (this is {kind})")
    for sub in sorted({str(Path(n).parent) for n in (*files, *patterns)} - {"."}):
        if path_kind(path / sub) == "a symbolic link":
            raise BikeoptInputError(field, str(path / sub), "a folder that is not a symbolic "
                                    "link (bikeopt never writes through a link)")
    for name in files:
        check_target(path / name, force, field)
    for pattern in patterns:
        parent = path / Path(pattern).parent
        if path_kind(parent) != "a folder":
            continue
        for entry in sorted(parent.iterdir()):
            if fnmatch.fnmatchcase(entry.name, Path(pattern).name):
                check_target(entry, force, field)
    check_creatable(path, field, text, own=True)
    return path
