"""Paths as results record them: relative to an anchor, resolved again where they are read.

A fit made on one machine and committed (``results/``) or copied to another must not carry the
making machine's folders: ``/root/.cache/bikeopt/products/fir/1426...`` means nothing
elsewhere, and it tells whoever reads the file where someone's home was. Every path bikeopt
writes into a result goes through :func:`portable_path`, which writes it relative to the first
anchor that holds it:

===================== ==========================================================
``cache:REL``         below the cache folder (:func:`bikeopt.runtime.cache_root`)
``bikeopt.problems:REL`` below the problem files installed with bikeopt
``REL``               below the current folder when the result was made
===================== ==========================================================

and :func:`resolve_path` turns the text back into a path on the reading machine (the cache
and the installed problems of *that* machine; a relative path against its current folder).
Paths outside every anchor stay absolute: they are the user's own, on the user's machine,
and nothing else would find them again. Records written before this scheme (absolute paths)
resolve to themselves.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

from bikeopt.runtime import cache_root

CACHE = "cache:"
"""Prefix of a path below the cache folder."""

PROBLEMS = "bikeopt.problems:"
"""Prefix of a path below the problem files installed with bikeopt."""


def _problems_folder() -> Path:
    return Path(resources.files("bikeopt.problems"))


def _below(path: str, folder) -> str | None:
    """``path`` relative to ``folder`` (POSIX separators) when it lies inside, else None."""
    base = os.path.realpath(folder)
    real = os.path.realpath(path)
    if real == base:
        return "."
    if real.startswith(base.rstrip(os.sep) + os.sep):
        return Path(os.path.relpath(real, base)).as_posix()
    return None


def portable_path(path) -> str:
    """The text a result records for ``path`` (module docstring).

    Parameters
    ----------
    path : str or Path
        A path on this machine (absolute or relative to the current folder). An empty
        string stays empty, and text that is already portable is returned unchanged.

    Returns
    -------
    str
        ``cache:REL``, ``bikeopt.problems:REL``, a path relative to the current folder, or
        the absolute path when no anchor holds it.
    """
    text = str(path)
    if not text or text.startswith((CACHE, PROBLEMS)):
        return text
    for prefix, folder in ((CACHE, cache_root()), (PROBLEMS, _problems_folder())):
        rel = _below(text, folder)
        if rel is not None:
            return prefix + rel
    rel = _below(text, os.getcwd())
    return rel if rel is not None else os.path.abspath(text)


def resolve_path(text) -> Path | None:
    """The path on this machine of a recorded path (the inverse of :func:`portable_path`).

    Parameters
    ----------
    text : str or None
        As recorded; None or "" give None.

    Returns
    -------
    Path or None
        Absolute for the anchored forms and recorded absolute paths; relative to the current
        folder otherwise.
    """
    if not text:
        return None
    text = str(text)
    if text.startswith(CACHE):
        return cache_root() / text[len(CACHE):]
    if text.startswith(PROBLEMS):
        return _problems_folder() / text[len(PROBLEMS):]
    return Path(text)


def command_line(argv) -> str:
    """A command line as results record it: the program's name without its folder.

    Parameters
    ----------
    argv : sequence of str
        ``sys.argv``.

    Returns
    -------
    str
        ``bikeopt run problems/vdrop_lateral.py --conditions haptics-on``, never
        ``/home/me/venv/bin/bikeopt ...``; arguments that are paths go through
        :func:`portable_path` when they exist.
    """
    if not argv:
        return ""
    words = [Path(argv[0]).name]
    for word in argv[1:]:
        words.append(portable_path(word) if os.path.isabs(word) and os.path.exists(word)
                     else word)
    return " ".join(words)
