"""What makes a folder bikeopt's: its mark, the mark's ledger, and the checks before any work.

The batch folders of ``bikeopt run``, ``bikeopt reproduce`` (its root and each part) and
``bikeopt bootstrap`` are resumed into, so bikeopt rewrites and removes files in them without
``--force`` (docs/limits.md, "Overwrite rules", rule 6). A folder bikeopt creates, or first
claims while it holds no file, gets a mark, ``.bikeopt-folder.json`` (:data:`MARKER`): its
kind, the command that claimed it, and a ledger of every file bikeopt wrote there (relative
path -> SHA-256 of the bytes written), kept by :class:`bikeopt.batch.folder.OutputFolder`.

:func:`check` refuses, before any work: an existing folder without the mark that holds any file
(naming some of them), a folder marked for another kind, a subfolder the command writes that is
a link or not a folder, and a link, folder or device at a name the command writes. Folders an
earlier bikeopt made before marks existed are marked by ``bikeopt adopt`` (:mod:`bikeopt.batch
.adopt`).
"""

from __future__ import annotations

import contextlib
import contextvars
import fnmatch
import hashlib
import json
import os
import re
import stat
from pathlib import Path, PurePosixPath

from bikeopt import __version__
from bikeopt.errors import BikeoptInputError
from bikeopt.io import atomic_write_bytes, path_kind, read_json

MARKER = ".bikeopt-folder.json"
"""The mark of a folder that is bikeopt's, holding its ledger."""

LOCK = ".batch.lock"
"""The lock held while a process writes into the folder."""

FORMAT = "bikeopt-folder"

KINDS = {"batch": (("fits", "figures"), "a batch of fits"),
         "reproduction": ((), "a reproduction's report"),
         "bootstrap": (("replicates",), "a bootstrap")}
"""Kind -> (the subfolders it writes, what it is)."""

SHOWN = 4
"""Names of foreign files a refusal lists."""

SCAN_LIMIT = 10_000
"""Entries a refusal counts at most (``--out ~`` is refused without walking the home folder)."""

_HEX = re.compile(r"^[0-9a-f]{64}$")
_CLAIMED_BY = contextvars.ContextVar("bikeopt_claimed_by", default="bikeopt (Python)")


@contextlib.contextmanager
def claimed_by(command: str):
    """A block whose newly claimed folders record ``command`` (``bikeopt run``) as their maker.

    Parameters
    ----------
    command : str
    """
    token = _CLAIMED_BY.set(command)
    try:
        yield
    finally:
        _CLAIMED_BY.reset(token)


def file_sha256(path) -> str | None:
    """SHA-256 of a regular file's bytes, never read through a link; None for anything else.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    str or None
        64 hexadecimal digits.
    """
    try:  # O_NONBLOCK: opening a FIFO must not wait for a writer
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError:
        return None
    with os.fdopen(fd, "rb") as fh:
        if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):
            return None
        digest = hashlib.sha256()
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _shown(name: str) -> str:
    """A file name as one printable piece of a one-line message."""
    return name if name.isprintable() else repr(name)


def _relative_name(name) -> str | None:
    """``name`` as a normalized relative POSIX path inside a folder, or None if it is not one."""
    if not isinstance(name, str) or not name or "\x00" in name or "\\" in name:
        return None
    parts = PurePosixPath(name).parts
    if name.startswith("/") or any(p in ("", ".", "..") for p in parts):
        return None
    return PurePosixPath(*parts).as_posix()


def read_marker(root, field: str = "out") -> dict | None:
    """The mark of ``root``, validated; None when it has none.

    Parameters
    ----------
    root : str or Path
    field : str
        Named in the error.

    Returns
    -------
    dict or None
        ``format``, ``version``, ``kind``, ``made_by``, ``bikeopt``, ``files`` and ``pending``
        (relative path -> SHA-256).

    Raises
    ------
    BikeoptInputError
        For a mark that is a link (or not a file) or not one bikeopt writes.
    """
    path = Path(root) / MARKER
    kind = path_kind(path)
    if kind is None:
        return None
    what = "the mark bikeopt writes in its folders"
    if kind != "a regular file":
        raise BikeoptInputError(field, str(path), f"{what}, a regular file (this is {kind})")
    obj = read_json(path, field)
    problem = None
    if not isinstance(obj, dict) or obj.get("format") != FORMAT:
        problem = f"no {FORMAT} object"
    elif obj.get("version") != 1:
        problem = f"version {obj.get('version')!r}, this bikeopt reads version 1"
    elif obj.get("kind") not in KINDS:
        problem = f"kind {obj.get('kind')!r}"
    else:
        for key in ("files", "pending"):
            entries = obj.get(key)
            if not isinstance(entries, dict):
                problem = f"{key} is not an object"
                break
            bad = next((n for n, h in entries.items() if _relative_name(n) != n
                        or not isinstance(h, str) or not _HEX.match(h)), None)
            if bad is not None:
                problem = f"{key}[{bad!r}] is not a relative path with a SHA-256"
                break
    if problem:
        raise BikeoptInputError(field, str(path), f"{what} ({problem}; move it away, and adopt "
                                "the folder with 'bikeopt adopt' if bikeopt made it)")
    return obj


def foreign_files(root, limit: int = SCAN_LIMIT) -> tuple[int, list[str]]:
    """Entries other than folders in ``root``, an unmarked folder: files bikeopt did not write.

    Links are counted, not followed. Not counted: subfolders with their own mark (they are
    bikeopt's, checked on their own) and an empty ``.batch.lock`` (an earlier bikeopt's lock).

    Parameters
    ----------
    root : str or Path
    limit : int
        Stop counting here.

    Returns
    -------
    count : int
        At most ``limit``.
    names : list of str
        Their relative paths (sorted; at most ``limit``).
    """
    root = Path(root)
    names: list[str] = []
    pending = [root]
    while pending and len(names) < limit:
        folder = pending.pop()
        try:
            entries = sorted(os.scandir(folder), key=lambda e: e.name)
        except OSError:  # an unreadable subfolder may hold anything
            names.append(folder.relative_to(root).as_posix() + "/")
            continue
        for entry in entries:
            rel = Path(entry.path).relative_to(root).as_posix()
            if entry.is_dir(follow_symlinks=False):
                if path_kind(Path(entry.path) / MARKER) != "a regular file":
                    pending.append(Path(entry.path))
                continue
            if (folder == root and entry.name == LOCK and entry.is_file(follow_symlinks=False)
                    and entry.stat(follow_symlinks=False).st_size == 0):
                continue
            names.append(rel)
    return min(len(names), limit), sorted(names)[:limit]


def check(root, kind: str, field: str = "out", subfolders=None, files=(),
          patterns=()) -> dict | None:
    """Refuse, before any work, a folder bikeopt may not write as its own folder of ``kind``.

    Parameters
    ----------
    root : str or Path
        The output folder (missing: it will be created and claimed).
    kind : str
        One of :data:`KINDS`.
    field : str
        Named in errors (``--out``).
    subfolders : sequence of str, optional
        Subfolders the command writes (default: those of ``kind``): each must be missing or a
        folder, not a link.
    files : sequence of str
        Names (relative) the command writes: each must be missing or a regular file.
    patterns : sequence of str
        Glob patterns (relative) of names found at the end: existing matches must be regular
        files.

    Returns
    -------
    dict or None
        The folder's mark, or None for a folder that will be claimed.

    Raises
    ------
    BikeoptInputError
        For a link at ``root``, an unmarked folder holding any file, a mark of another kind, a
        subfolder that is a link, a link, folder or device at a name of ``files``.
    """
    root = Path(root)
    here = path_kind(root)
    if here == "a symbolic link":
        raise BikeoptInputError(field, str(root), "a folder that is not a symbolic link "
                                "(bikeopt never writes through a link)")
    if here != "a folder":
        return None  # new: claimed when created; a file: the writer names it
    for sub in KINDS[kind][0] if subfolders is None else subfolders:
        there = path_kind(root / sub)
        if there == "a symbolic link":
            raise BikeoptInputError(field, str(root / sub), "a folder that is not a symbolic "
                                    "link (bikeopt never writes through a link)")
        if there not in (None, "a folder"):
            raise BikeoptInputError(field, str(root / sub), f"a folder (this is {there})")
    named = [root / n for n in (LOCK, *files)]
    for pattern in patterns:
        parent = root / Path(pattern).parent
        if path_kind(parent) == "a folder":
            named += [p for p in sorted(parent.iterdir())
                      if fnmatch.fnmatchcase(p.name, Path(pattern).name)]
    for path in named:
        there = path_kind(path)
        if there not in (None, "a regular file"):
            raise BikeoptInputError(field, str(path), f"a new file name or a regular file "
                                    f"(this is {there}, which bikeopt never replaces or writes "
                                    "through)")
    marker = read_marker(root, field)
    if marker is None:
        count, names = foreign_files(root)
        if count:
            more = f" and {count - SHOWN}{'+' if count >= SCAN_LIMIT else ''} more" \
                if count > SHOWN else ""
            listing = ", ".join(_shown(n) for n in names[:SHOWN]) + more
            noun = "file" if count == 1 else "files"
            raise BikeoptInputError(field, str(root), f"a new or empty folder or one bikeopt "
                                    f"made (it holds {count} {noun} bikeopt did not write: "
                                    f"{listing}; if an earlier bikeopt made it, "
                                    f"'bikeopt adopt {_shown(str(root))}' marks it)")
    elif marker["kind"] != kind:
        raise BikeoptInputError(field, str(root), f"a new or empty folder or one bikeopt made "
                                f"for {KINDS[kind][1]} (this one {marker.get('made_by')} made "
                                f"for {KINDS[marker['kind']][1]})")
    return marker


def new_marker(kind: str, made_by: str | None = None, files: dict | None = None) -> dict:
    """A mark for a folder bikeopt claims now.

    Parameters
    ----------
    kind : str
        One of :data:`KINDS`.
    made_by : str, optional
        The claiming command (default: the one of :func:`claimed_by`).
    files : dict, optional
        Its ledger to begin with (relative path -> SHA-256).

    Returns
    -------
    dict
        As :func:`read_marker` returns it.
    """
    made_by = _CLAIMED_BY.get() if made_by is None else made_by
    return {"format": FORMAT, "version": 1, "kind": kind, "made_by": made_by,
            "bikeopt": __version__,
            "note": "This folder is bikeopt's. 'files' lists every file bikeopt wrote here "
                    "(path relative to this folder -> SHA-256 of the bytes written); bikeopt "
                    "replaces or removes a file only while it still has those bytes, and "
                    "leaves every other file alone (docs/limits.md, 'Overwrite rules').",
            "files": dict(files or {}), "pending": {}}



def write_marker(root, marker: dict, durable: bool = True, field: str = "out") -> Path:
    """Write a folder's mark atomically (temporary file, ``fsync`` unless not ``durable``, rename).

    Parameters
    ----------
    root : str or Path
    marker : dict
        As :func:`new_marker` makes it; its ledger is written sorted.
    durable : bool
    field : str
        Named in errors.

    Returns
    -------
    Path
        The mark.
    """
    marker = dict(marker, files=dict(sorted(marker["files"].items())),
                  pending=dict(sorted(marker["pending"].items())))
    return atomic_write_bytes(Path(root) / MARKER, (json.dumps(marker, indent=1) + "\n").encode(),
                              durable, overwrite=True, field=field)
