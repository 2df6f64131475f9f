"""Derived data products, addressed by the content of what made them.

Everything bikeopt derives and keeps (generated datasets, resampled copies, FIR results and
non-parametric outputs, compiled step maps) is a *product*: a folder below
``<cache>/products/<kind>/`` named by the SHA-256 key of

- the product kind and its format version,
- the bikeopt code identity (:func:`bikeopt.runtime.code_identity`: the version and a digest
  of bikeopt's source, so a product made by other code is never reused),
- its inputs: content hashes of the data it was made from and every setting that shapes it
  (a JSON-serialisable dict given by the caller).

A product folder holds its files and ``product.json`` (kind, key, inputs, and the SHA-256 of
every file). :func:`obtain` returns a product only after checking that record and every file's
hash; a product that does not verify (a truncated file, an edit, a half-copied folder) is
rebuilt, with a message naming it, and never used. Products are built in a temporary folder and
renamed into place, so a killed build leaves nothing that looks complete, and two processes
building the same product at once both end with one verified copy. A temporary's name records
its process and machine (:mod:`bikeopt.temporaries`); the next :func:`obtain` of its kind on
that machine removes it once the process is gone. A read-only cache serves verified products
(the hash memo then stays in memory); building into it raises one ``CacheUnwritableError``.
"""

from __future__ import annotations

import contextlib
import errno
import functools
import hashlib
import json
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

from bikeopt import temporaries
from bikeopt.errors import BikeoptInputError
from bikeopt.runtime import cache_root, code_identity, unwritable

RECORD = "product.json"
"""The record of a product folder."""

FORMAT = 1
"""Version of the product layout; part of every key."""


def canonical_json(obj) -> bytes:
    """Canonical JSON bytes (sorted keys, no whitespace, no NaN) of ``obj``.

    Parameters
    ----------
    obj : object
        JSON-serialisable.

    Returns
    -------
    bytes
    """
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()


def product_key(kind: str, inputs: dict) -> str:
    """The SHA-256 key of a product of ``kind`` made from ``inputs``.

    Parameters
    ----------
    kind : str
        Product kind (``fir``, ``resampled``, ``synthetic``, ``compiled``).
    inputs : dict
        Content hashes and settings; JSON-serialisable.

    Returns
    -------
    str
        64 hexadecimal digits.
    """
    record = {"format": FORMAT, "kind": kind, "bikeopt": code_identity(), "inputs": inputs}
    return hashlib.sha256(canonical_json(record)).hexdigest()


MEMO_MIN_BYTES = 1 << 20
"""Files at least this large have their hash remembered across processes [bytes]."""


def file_sha256(path) -> str:
    """SHA-256 of a file's bytes.

    Remembered by the file's identity and change times (device, inode, size, modification
    and status-change times in ns): within the process for every file, and across processes in
    ``<cache>/products/hashes.json`` for large ones, so checking an unchanged 660 MB dataset
    costs a ``stat`` per file. Any write to a file changes its status-change time, which a user
    cannot set back, so an edited file is always hashed again.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    str
    """
    st = os.stat(path)
    real = os.path.realpath(path)
    identity = (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)
    if st.st_size < MEMO_MIN_BYTES:
        return _hash_file(real, *identity)
    memo = _memo()
    key = f"{real}|{'|'.join(map(str, identity))}"
    if key not in memo:
        memo[key] = _hash_file(real, *identity)
        _MEMO_DIRTY.add(key)
    return memo[key]


@functools.lru_cache(maxsize=4096)
def _hash_file(path: str, *identity) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 22), b""):
            digest.update(block)
    return digest.hexdigest()


_MEMO: dict = {}
_MEMO_DIRTY: set = set()
_MEMO_UNWRITABLE: set = set()


def remembered(key: str, compute):
    """A JSON value remembered across processes under ``key`` in the memo of file hashes.

    For facts derived from a file's content that are costly to compute again (a run file's
    fingerprint, keyed by its SHA-256): computed once, kept in ``<cache>/products/hashes.json``
    when :func:`save_hash_memo` runs next.

    Parameters
    ----------
    key : str
        Unique key, with a prefix naming what it is (``fingerprint|<sha256>``).
    compute : callable
        ``compute()`` returns the JSON-serialisable value.

    Returns
    -------
    object
        The remembered value, as JSON reads it back.
    """
    memo = _memo()
    if key not in memo:
        memo[key] = json.loads(json.dumps(compute()))
        _MEMO_DIRTY.add(key)
    return memo[key]


def _memo_path() -> Path:
    return cache_root() / "products" / "hashes.json"


def _memo() -> dict:
    path = _memo_path()
    if not _MEMO.get(path):
        try:
            _MEMO[path] = dict(json.loads(path.read_text()))
        except (OSError, ValueError, TypeError):
            _MEMO[path] = {}
    return _MEMO[path]


def save_hash_memo() -> None:
    """Write the hashes computed by this process into the cross-process memo (atomically).

    The memo only saves time: where it cannot be written (a read-only or full cache) the
    hashes stay in this process's memory and nothing fails.
    """
    path = _memo_path()
    if not _MEMO_DIRTY or path not in _MEMO or path in _MEMO_UNWRITABLE:
        return
    try:
        on_disk = dict(json.loads(path.read_text()))
    except (OSError, ValueError, TypeError):
        on_disk = {}
    on_disk.update({k: _MEMO[path][k] for k in _MEMO_DIRTY if k in _MEMO[path]})
    tmp = temporaries.temporary_path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_text(json.dumps(on_disk))
        os.replace(tmp, path)
    except OSError:
        _MEMO_UNWRITABLE.add(path)  # not again in this process: each try costs a failed write
        temporaries.remove(tmp)
        return
    _MEMO_DIRTY.clear()


@dataclass(frozen=True)
class Product:
    """A verified product folder.

    Attributes
    ----------
    kind : str
    key : str
        SHA-256 of kind, format, bikeopt code identity and inputs.
    folder : Path
    inputs : dict
        What it was made from.
    files : dict
        Relative file name -> SHA-256, every file of the folder but the record.
    """

    kind: str
    key: str
    folder: Path
    inputs: dict = field(compare=False)
    files: dict = field(compare=False)

    def path(self, name: str) -> Path:
        """Path of one of the product's files.

        Parameters
        ----------
        name : str
            Relative name, a key of :attr:`files`.

        Returns
        -------
        Path
        """
        if name not in self.files:
            raise BikeoptInputError("file", name, f"one of the files of the {self.kind} product "
                                    f"{self.folder}: {sorted(self.files)[:8]}")
        return self.folder / name


def folder_of(kind: str, key: str, root=None) -> Path:
    """Where the product of ``kind`` with ``key`` lives below the cache.

    Parameters
    ----------
    kind : str
    key : str
    root : str or Path, optional
        Cache folder (default :func:`bikeopt.runtime.cache_root`).

    Returns
    -------
    Path
    """
    return Path(root or cache_root()) / "products" / kind / key[:32]


def verify(folder, kind: str, key: str) -> tuple[Product | None, str]:
    """Check a product folder against its record.

    Parameters
    ----------
    folder : str or Path
    kind, key : str
        What the folder must hold.

    Returns
    -------
    product : Product or None
        The product when it verifies.
    reason : str
        Why it does not (``"missing"`` when there is no folder).
    """
    folder = Path(folder)
    record_path = folder / RECORD
    if not record_path.is_file():
        return None, "missing" if not folder.exists() else f"{RECORD} is missing"
    try:
        record = json.loads(record_path.read_text())
        files = dict(record["files"])
        if record["kind"] != kind or record["key"] != key:
            return None, f"{RECORD} describes another product ({record['kind']} {record['key']})"
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as exc:
        return None, f"{RECORD} is unreadable ({type(exc).__name__}: {exc})"
    for name, digest in files.items():
        path = folder / name
        if not path.is_file():
            return None, f"{name} is missing"
        if file_sha256(path) != digest:
            return None, f"{name} does not match its recorded SHA-256"
    present = {p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file()}
    extra = sorted(present - set(files) - {RECORD})
    if extra:
        return None, f"{extra[0]} is not part of the product"
    return Product(kind, key, folder, dict(record.get("inputs", {})), files), ""


def find(kind: str, inputs: dict, *, root=None) -> Product | None:
    """The verified product of ``kind`` made from ``inputs`` if it exists; nothing is built.

    Parameters
    ----------
    kind : str
    inputs : dict
    root : str or Path, optional
        Cache folder (default :func:`bikeopt.runtime.cache_root`).

    Returns
    -------
    Product or None
    """
    key = product_key(kind, inputs)
    return verify(folder_of(kind, key, root), kind, key)[0]


def _seal(tmp: Path, kind: str, key: str, inputs: dict) -> None:
    files = {p.relative_to(tmp).as_posix(): file_sha256(p)
             for p in sorted(tmp.rglob("*")) if p.is_file()}
    record = {"kind": kind, "key": key, "bikeopt": code_identity(), "format": FORMAT,
              "inputs": inputs, "files": files}
    (tmp / RECORD).write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")


def _cache_fault(exc: OSError, tmp: Path) -> bool:
    """Whether an error of a product's ``make`` is the cache's (writing it), not the inputs'."""
    if exc.errno in (errno.EROFS, errno.ENOSPC, errno.EDQUOT):
        return True
    return any(f and os.path.abspath(f).startswith(os.path.abspath(tmp) + os.sep)
               for f in (exc.filename, exc.filename2))


def obtain(kind: str, inputs: dict, make, *, root=None, describe: str = "",
           log=None) -> Product:
    """The verified product of ``kind`` made from ``inputs``, built with ``make`` if needed.

    Dead temporaries of killed builds of this kind are removed first (said on ``log``).

    Parameters
    ----------
    kind : str
    inputs : dict
        Content hashes and settings (the key).
    make : callable
        ``make(folder)`` writes the product's files into the (new, empty) ``folder``.
    root : str or Path, optional
        Cache folder (default :func:`bikeopt.runtime.cache_root`).
    describe : str
        What the product is, for messages.
    log : file, optional
        Where rebuilds and removed temporaries are reported (default stderr).

    Returns
    -------
    Product

    Raises
    ------
    bikeopt.runtime.CacheUnwritableError
        When the product must be built and the cache folder cannot take it.
    """
    key = product_key(kind, inputs)
    folder = folder_of(kind, key, root)
    what = describe or f"the {kind} product"
    _sweep(folder.parent, log)
    product, reason = verify(folder, kind, key)
    if product is not None:
        save_hash_memo()
        return product
    if reason != "missing":
        print(f"bikeopt: {what} at {folder} does not verify ({reason}); rebuilding it",
              file=log or sys.stderr)
    cache = Path(root or cache_root())
    tmp = temporaries.temporary_path(folder)
    try:
        folder.parent.mkdir(parents=True, exist_ok=True)
        tmp.mkdir()
    except OSError as exc:
        raise unwritable(cache, what, exc) from None
    try:
        try:
            make(tmp)
            _seal(tmp, kind, key, inputs)
        except OSError as exc:
            if not _cache_fault(exc, tmp):
                raise
            raise unwritable(cache, what, exc) from None
        # Another process may have finished the same product first: keep a copy that verifies.
        if verify(folder, kind, key)[0] is None:
            discard(folder)
            with contextlib.suppress(OSError):  # lost a race with an identical product
                os.rename(tmp, folder)
    finally:
        discard(tmp)
    product, reason = verify(folder, kind, key)
    save_hash_memo()
    if product is None:
        raise BikeoptInputError("cache", str(folder), f"a product that verifies after it was "
                                f"built ({reason}; is the cache folder writable and not full?)")
    return product


_SWEPT: set = set()


def _sweep(kind_folder: Path, log) -> None:
    """Remove dead temporaries of a kind's folder and of the memo's, once per process."""
    for folder in {kind_folder, kind_folder.parent} - _SWEPT:
        _SWEPT.add(folder)
        if removed := temporaries.remove_dead(folder):
            print(f"bikeopt: removed {len(removed)} temporary folder(s) or file(s) of killed "
                  f"builds from {folder} ({sum(n for _, n in removed) / 1e6:.1f} MB)",
                  file=log or sys.stderr)


def discard(folder) -> None:
    """Remove a product folder (moved aside first, so a reader never sees it half-deleted).

    Parameters
    ----------
    folder : str or Path
        Nothing happens when it does not exist or cannot be moved.
    """
    folder = Path(folder)
    if not folder.exists():
        return
    aside = temporaries.temporary_path(folder, "old")
    try:
        os.rename(folder, aside)
    except OSError:
        return
    temporaries.remove(aside)
