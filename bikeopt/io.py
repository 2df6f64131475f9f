"""Safe file writing shared by every command (the rules are docs/limits.md, "Overwrite rules").

Two promises. A killed run never leaves half a file: every file is written to a temporary name
in its own folder (:func:`temporary_name`) and moved into place, so a reader sees the old file,
the new one or none; ``durable=True`` also flushes the data and the folder entry to disk
(``fsync``), so the rename survives a power cut (batches use it for finished fits). And nothing
bikeopt does not own is destroyed:

- a symbolic link, folder, device node, FIFO or socket at an output path is never replaced or
  written through (:func:`check_target` refuses it, whatever the overwrite setting);
- an existing regular file is replaced only where overwriting is allowed. Library calls allow it
  (a batch rewrites its own files); a command allows it only with ``--force``, by running under
  :func:`overwrite_allowed`;
- without overwriting, the finished file is hard-linked into place, which fails when the name
  exists: nothing is replaced even if another process creates the name meanwhile.
"""

from __future__ import annotations

import contextlib
import contextvars
import errno
import io
import json
import os
import stat
import sys
import uuid
from pathlib import Path

import numpy as np

from bikeopt.errors import BikeoptInputError

_OVERWRITE = contextvars.ContextVar("bikeopt_overwrite", default=True)
_KINDS = ((stat.S_ISLNK, "a symbolic link"), (stat.S_ISDIR, "a folder"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket"))


def temporary_name(path: Path) -> Path:
    """A hidden temporary name beside ``path``, unique to this process: ``.NAME.tmpPID-XXXX``.

    The process id lets cleaners tell a live writer's file from a dead one's.

    Parameters
    ----------
    path : Path

    Returns
    -------
    Path
    """
    return path.with_name(f".{path.name}.tmp{os.getpid()}-{uuid.uuid4().hex[:8]}")


@contextlib.contextmanager
def overwrite_allowed(allowed: bool):
    """A block in which writes replace existing regular files only if ``allowed``.

    It sets the default of every write without an explicit ``overwrite`` (a command's
    ``--force``).

    Parameters
    ----------
    allowed : bool
    """
    token = _OVERWRITE.set(bool(allowed))
    try:
        yield
    finally:
        _OVERWRITE.reset(token)


def _policy(overwrite: bool | None) -> bool:
    return _OVERWRITE.get() if overwrite is None else bool(overwrite)


def path_kind(path) -> str | None:
    """What is at ``path`` without following a link.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    str or None
        None (nothing, or a name that cannot exist), ``"a regular file"``, ``"a symbolic
        link"``, ``"a folder"``, ``"a character device"``, ...
    """
    try:
        mode = os.lstat(path).st_mode
    except (OSError, ValueError):  # missing, a file as a folder, a name too long, a NUL byte
        return None
    if stat.S_ISREG(mode):
        return "a regular file"
    return next((name for test, name in _KINDS if test(mode)), "a special file")


def check_target(path, overwrite: bool | None = None, field: str = "output file") -> Path:
    """Refuse an output path bikeopt may not write; return it as a Path.

    Parameters
    ----------
    path : str or Path
    overwrite : bool, optional
        Whether an existing regular file may be replaced (default: the active setting, see
        :func:`overwrite_allowed`).
    field : str
        Named in the error (``--out``).

    Returns
    -------
    Path

    Raises
    ------
    BikeoptInputError
        For a link, folder, device, FIFO or socket at ``path``, and for an existing regular
        file when overwriting is not allowed.
    """
    path = Path(path)
    kind = path_kind(path)
    if kind is None:
        return path
    if kind == "a folder":
        raise BikeoptInputError(field, str(path), "a file name (this is a folder)")
    if kind != "a regular file":
        raise BikeoptInputError(field, str(path), f"a new file name or a regular file (this is "
                                f"{kind}, which bikeopt never replaces or writes through)")
    if not _policy(overwrite):
        raise BikeoptInputError(field, str(path), "a name that does not exist yet (the file "
                                "exists; --force replaces it)")
    return path


def _publish(tmp: Path, path: Path, overwrite: bool, field: str) -> None:
    check_target(path, overwrite, field)
    if overwrite:
        os.replace(tmp, path)
        return
    try:
        os.link(tmp, path)
    except FileExistsError:
        raise BikeoptInputError(field, str(path), "a name that does not exist yet (another "
                                "process created it meanwhile; --force replaces it)") from None
    except OSError as exc:
        if exc.errno not in (errno.EPERM, errno.EOPNOTSUPP, errno.EMLINK, errno.EXDEV):
            raise
        os.rename(tmp, path)  # a file system without hard links: checked just above
        return
    os.unlink(tmp)


@contextlib.contextmanager
def atomic_open(path, overwrite: bool | None = None, field: str = "output file",
                durable: bool = False):
    """Open a temporary file beside ``path`` for binary writing; on success move it to ``path``.

    The temporary file is created exclusively (``O_EXCL``, never through a link) and removed on
    any failure. Missing folders above ``path`` are created (commands check first where they
    may be, see :mod:`bikeopt.cli.outputs`).

    Parameters
    ----------
    path : str or Path
        Target file.
    overwrite : bool, optional
        Whether an existing regular file may be replaced (default: the active setting).
    field : str
        Named in errors.
    durable : bool
        Also ``fsync`` the file and its folder.

    Yields
    ------
    file object
        Opened ``"wb"``.
    """
    path = Path(path)
    overwrite = _policy(overwrite)
    check_target(path, overwrite, field)
    tmp = temporary_name(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0),
                     0o666)
    except OSError as exc:
        raise BikeoptInputError(field, str(path), f"a location bikeopt can write "
                                f"({exc.strerror})") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            yield fh
            if durable:
                fh.flush()
                os.fsync(fh.fileno())
        _publish(tmp, path, overwrite, field)
        if durable:
            folder = os.open(path.parent, os.O_RDONLY)
            try:
                os.fsync(folder)
            finally:
                os.close(folder)
    except OSError as exc:
        raise BikeoptInputError(field, str(path), f"a location bikeopt can write "
                                f"({exc.strerror})") from None
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def atomic_write_bytes(path, data: bytes, durable: bool = False, *,
                       overwrite: bool | None = None, field: str = "output file") -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_open`).

    Parameters
    ----------
    path : str or Path
        Target file; its folder is created if missing.
    data : bytes
    durable : bool
        Also ``fsync`` the file and its folder.
    overwrite : bool, optional
        Whether an existing regular file may be replaced (default: the active setting).
    field : str
        Named in errors.

    Returns
    -------
    Path
    """
    with atomic_open(path, overwrite, field, durable) as fh:
        fh.write(data)
    return Path(path)


def atomic_write_text(path, text: str, durable: bool = False, *,
                      overwrite: bool | None = None, field: str = "output file") -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (see :func:`atomic_open`).

    Parameters
    ----------
    path : str or Path
    text : str
    durable, overwrite, field
        As for :func:`atomic_write_bytes`.

    Returns
    -------
    Path
    """
    return atomic_write_bytes(path, text.encode("utf-8"), durable, overwrite=overwrite,
                              field=field)


def write_json(path, obj, durable: bool = False, *, overwrite: bool | None = None) -> Path:
    """Write ``obj`` as indented JSON, atomically.

    Parameters
    ----------
    path : str or Path
    obj : object
        JSON-serialisable.
    durable, overwrite
        As for :func:`atomic_write_bytes`.

    Returns
    -------
    Path
    """
    return atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=False) + "\n", durable,
                             overwrite=overwrite)


def write_csv(path, columns: dict, *, overwrite: bool | None = None,
              field: str = "output file") -> Path:
    """Write equal-length columns with a header row, full double precision, atomically.

    Parameters
    ----------
    path : str or Path
    columns : dict of str -> array_like, shape (N,)
    overwrite, field
        As for :func:`atomic_write_bytes`.

    Returns
    -------
    Path
    """
    names = list(columns)
    data = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    buf = io.StringIO()
    np.savetxt(buf, data, delimiter=",", fmt="%.17g", header=",".join(names), comments="")
    return atomic_write_text(path, buf.getvalue(), overwrite=overwrite, field=field)


def read_json(path, field: str = "file", where: str | None = None):
    """Parse a JSON file, naming the file for every way it can be unreadable.

    Besides invalid text this covers what :func:`json.loads` raises on hostile input: integers
    beyond Python's digit limit (ValueError) and nesting beyond the recursion limit.

    Parameters
    ----------
    path : str or Path
    field : str
        Named in the error (``manifest``).
    where : str, optional
        Context prefixed to the error.

    Returns
    -------
    object
        The decoded JSON.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise BikeoptInputError(field, str(path), f"UTF-8 JSON text ({exc.reason} at byte "
                                f"{exc.start})", where) from None
    except OSError as exc:
        raise BikeoptInputError(field, str(path), f"a readable file ({exc.strerror})",
                                where) from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise BikeoptInputError(field, str(path), f"valid JSON ({exc.msg} at line {exc.lineno}, "
                                f"column {exc.colno})", where) from None
    except RecursionError:
        raise BikeoptInputError(field, str(path), "JSON nested at most a few hundred levels "
                                "deep", where) from None
    except ValueError:  # "Exceeds the limit (4300 digits) for integer string conversion"
        raise BikeoptInputError(field, str(path), f"JSON whose integers have at most "
                                f"{sys.get_int_max_str_digits()} digits (one has more)",
                                where) from None


def inside(path, folder) -> bool:
    """Whether ``path``, with every link resolved, lies inside ``folder`` (also resolved).

    Parameters
    ----------
    path, folder : str or Path

    Returns
    -------
    bool
    """
    try:
        Path(os.path.realpath(path)).relative_to(os.path.realpath(folder))
    except ValueError:
        return False
    return True


def files_named_by(folder, manifest_name: str) -> list[Path]:
    """Regular files inside ``folder`` that its manifest names, and so on through named JSON.

    These are the files a previous bikeopt run wrote there, which ``--force`` may remove.

    An unreadable manifest names nothing.

    Parameters
    ----------
    folder : str or Path
    manifest_name : str
        The manifest's file name in ``folder`` (``manifest.json``, ``raw.json``).

    Returns
    -------
    list of Path
    """
    folder = Path(folder)
    found: list[Path] = []
    pending = [folder / manifest_name]
    seen: set[str] = set()
    while pending:
        current = pending.pop()
        try:
            obj = read_json(current)
        except BikeoptInputError:
            continue
        stack = [obj]
        while stack:  # iterative: deep nesting cannot exhaust the stack
            item = stack.pop()
            if isinstance(item, dict):
                stack.extend(item.values())
            elif isinstance(item, list):
                stack.extend(item)
            elif isinstance(item, str) and item and item not in seen and "\x00" not in item:
                candidate = folder / item
                if not Path(item).is_absolute() and path_kind(candidate) == "a regular file" \
                        and inside(candidate, folder):
                    seen.add(item)
                    found.append(candidate)
                    if candidate.suffix == ".json":
                        pending.append(candidate)
    return found
