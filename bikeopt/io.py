"""Atomic file writing shared by every command (a killed run never leaves half a file).

Every file goes to a temporary name in its own folder and is renamed over the target with
:func:`os.replace`, so a reader sees the old file, the new one or none. ``durable=True`` also
flushes the data and the folder entry to disk (``fsync``), so the rename survives a power cut:
batches use it for finished fits.
"""

from __future__ import annotations

import io
import json
import os
import uuid
from pathlib import Path

import numpy as np


def temporary_name(path: Path) -> Path:
    """A hidden temporary name beside ``path``, unique to each call: ``.NAME.tmpPID-XXXXXXXX``.

    The process id lets cleaners tell a live writer's file from a dead one's; the 8 random hex
    digits keep two writes of one process apart.

    Parameters
    ----------
    path : Path
        The file to be written.

    Returns
    -------
    Path
        A name in the same folder (so that ``os.replace`` is a rename on one file system).
    """
    return path.with_name(f".{path.name}.tmp{os.getpid()}-{uuid.uuid4().hex[:8]}")


def atomic_write_bytes(path, data: bytes, durable: bool = False) -> Path:
    """Write ``data`` to ``path`` through a temporary file and ``os.replace``.

    Parameters
    ----------
    path : str or Path
        Target file; its folder is created if missing.
    data : bytes
    durable : bool
        Also ``fsync`` the file and its folder.

    Returns
    -------
    Path
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_name(path)
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            if durable:
                fh.flush()
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    if durable:
        fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    return path


def atomic_write_text(path, text: str, durable: bool = False) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (see :func:`atomic_write_bytes`).

    Parameters
    ----------
    path : str or Path
    text : str
    durable : bool

    Returns
    -------
    Path
    """
    return atomic_write_bytes(path, text.encode("utf-8"), durable)


def write_json(path, obj, durable: bool = False) -> Path:
    """Write ``obj`` as indented JSON, atomically.

    Parameters
    ----------
    path : str or Path
    obj : object
        JSON-serialisable.
    durable : bool

    Returns
    -------
    Path
    """
    return atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=False) + "\n", durable)


def write_csv(path, columns: dict) -> Path:
    """Write equal-length columns with a header row, full double precision, atomically.

    Parameters
    ----------
    path : str or Path
    columns : dict of str -> array_like, shape (N,)

    Returns
    -------
    Path
    """
    names = list(columns)
    data = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    buf = io.StringIO()
    np.savetxt(buf, data, delimiter=",", fmt="%.17g", header=",".join(names), comments="")
    return atomic_write_text(path, buf.getvalue())
