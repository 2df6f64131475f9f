"""What the cache folder holds, and removing what the running bikeopt can never use.

A product's key includes the code identity of the bikeopt that made it
(:func:`bikeopt.products.product_key`), so a product made by other code is never used again:
after an update, or by a checkout with other source, the old products only take space. And a
killed build leaves its temporary folder, removed by the next build of its kind on the same
machine (:mod:`bikeopt.temporaries`), or by :func:`prune`.

:func:`survey` lists every entry below ``<cache>/products/`` with its state:

- ``current``: a product the running bikeopt would use (its recorded key is the key this code
  gives its recorded inputs);
- ``superseded``: a product of other code (another code identity or product format);
- ``dead temporary``: a temporary whose process is gone (this machine, :func:`is_dead`);
- ``temporary``: a build in progress, or one of another machine;
- ``hash memo``: ``products/hashes.json``, the remembered hashes of large files;
- ``not a product``: anything else, also a product folder holding a file its record does not
  list, or a link; and everything in the cache folder outside ``products/``.

:func:`prune` removes the superseded products and the dead temporaries, nothing else. A product
is removed only when it is verifiably one: a real folder ``products/<kind>/<32 hex>`` whose
``product.json`` names that kind and a key beginning with the folder's name, and whose files
are all listed in it. Removal renames the folder aside first, like a rebuild, so a reader never
sees half a product. Several bikeopt versions sharing one cache each see the others' products
as superseded: pruning removes them, and each rebuilds its own on next use.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import stat
from dataclasses import dataclass
from pathlib import Path

from bikeopt import temporaries
from bikeopt.errors import BikeoptInputError
from bikeopt.products import RECORD, product_key
from bikeopt.runtime import cache_root, unwritable

PRUNABLE = ("superseded", "dead temporary")
"""States :func:`prune` removes."""

MEMO = "hashes.json"

_KEY = re.compile(r"^[0-9a-f]{64}$")


@dataclass(frozen=True)
class Entry:
    """One entry of the cache folder.

    Attributes
    ----------
    path : Path
    kind : str
        The product kind (the folder it is in below ``products/``); empty outside.
    key : str
        The product's key, a temporary's product folder name, or the entry's name.
    size : int
        Bytes in its regular files (``du -sb``).
    state : str
        One of the states of the module docstring.
    made_by : str or None
        The code identity its record names (products only).
    note : str
        Why it has its state: whose temporary, what a non-product lacks.
    """

    path: Path
    kind: str
    key: str
    size: int
    state: str
    made_by: str | None = None
    note: str = ""

    @property
    def prunable(self) -> bool:
        """Whether :func:`prune` removes it."""
        return self.state in PRUNABLE

    def to_json(self) -> dict:
        """The entry as a JSON object (``path`` as a string, ``prunable`` included)."""
        return {"path": str(self.path), "kind": self.kind, "key": self.key, "size": self.size,
                "state": self.state, "made_by": self.made_by, "note": self.note,
                "prunable": self.prunable}


def product_record(folder, kind: str) -> tuple[dict | None, str]:
    """The record of a folder that is verifiably a bikeopt product of ``kind``.

    File contents are not hashed (that is :func:`bikeopt.products.verify`'s job): this only
    decides whether the folder is bikeopt's to remove.

    Parameters
    ----------
    folder : str or Path
    kind : str
        The name of the folder it is in.

    Returns
    -------
    record : dict or None
    why : str
        What is missing when it is not a product.
    """
    folder = Path(folder)
    if not stat.S_ISDIR(os.lstat(folder).st_mode):
        return None, "not a folder (a link or a file)"
    try:
        record = json.loads((folder / RECORD).read_text())
    except FileNotFoundError:
        return None, f"no {RECORD}"
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        return None, f"{RECORD} unreadable ({type(exc).__name__})"
    if not isinstance(record, dict) or record.get("kind") != kind:
        return None, f"{RECORD} does not name the kind {kind!r}"
    key, files = record.get("key"), record.get("files")
    if not (isinstance(key, str) and _KEY.match(key) and key[:32] == folder.name):
        return None, f"{RECORD} does not name the key of folder {folder.name}"
    if not isinstance(files, dict) or not isinstance(record.get("inputs"), dict):
        return None, f"{RECORD} lists no files or inputs"
    for dirpath, dirnames, filenames in os.walk(folder):
        for name in dirnames + filenames:
            path = Path(dirpath) / name
            mode = os.lstat(path).st_mode
            rel = path.relative_to(folder).as_posix()
            if stat.S_ISDIR(mode):
                continue
            if not stat.S_ISREG(mode) or (rel not in files and rel != RECORD):
                return None, f"holds {rel}, which its {RECORD} does not list"
    return record, ""


def short_code(code) -> str:
    """A code identity as ``<version>+<12 hex digits>``, for listings.

    Parameters
    ----------
    code : str or None

    Returns
    -------
    str
        ``-`` for None.
    """
    if not isinstance(code, str):
        return "-"
    version, plus, digest = code.partition("+")
    return f"{version}{plus}{digest[:12]}"


def _entry(path: Path, kind: str) -> Entry:
    """The entry of ``path``, directly below ``products/<kind>/`` (or ``products/``)."""
    size = temporaries.tree_size(path)
    tmp = temporaries.parse(path)
    if tmp is not None:
        state = "dead temporary" if temporaries.is_dead(tmp) else "temporary"
        return Entry(path, kind, tmp.final, size, state, note=tmp.describe())
    if not kind:
        if path.name == MEMO and path.is_file():
            return Entry(path, "", MEMO, size, "hash memo")
        return Entry(path, "", path.name, size, "not a product", note="not a kind's folder")
    record, why = product_record(path, kind)
    if record is None:
        return Entry(path, kind, path.name, size, "not a product", note=why)
    try:
        current = product_key(kind, record["inputs"]) == record["key"]
    except (TypeError, ValueError):  # inputs this code cannot even serialise
        current = False
    made_by = record.get("bikeopt")
    return Entry(path, kind, record["key"], size, "current" if current else "superseded",
                 made_by if isinstance(made_by, str) else None)


def survey(root=None) -> list[Entry]:
    """Every entry of the cache folder, products first, with its state.

    Parameters
    ----------
    root : str or Path, optional
        The cache folder (default :func:`bikeopt.runtime.cache_root`).

    Returns
    -------
    list of Entry
        Below ``products/``: one per product folder, temporary or other entry of each kind's
        folder, and one per file of ``products/`` itself; then one per entry of the cache
        folder beside ``products/`` (state ``not a product``). Empty if there is no folder.
    """
    root = Path(root or cache_root())
    products = root / "products"
    entries = []
    try:
        for child in sorted(products.iterdir()) if products.is_dir() else ():
            if stat.S_ISDIR(os.lstat(child).st_mode) and temporaries.parse(child) is None:
                entries.extend(e for p in sorted(child.iterdir()) if (e := _found(p, child.name)))
            elif e := _found(child, ""):
                entries.append(e)
        for child in sorted(root.iterdir()) if root.is_dir() else ():
            if child != products:
                entries.append(Entry(child, "", child.name, temporaries.tree_size(child),
                                     "not a product", note="outside products/"))
    except OSError as exc:
        raise BikeoptInputError("cache", str(root), "a cache folder bikeopt can read "
                                f"({type(exc).__name__}: {exc.strerror})") from None
    return entries


def _found(path: Path, kind: str) -> Entry | None:
    """:func:`_entry`, or None for an entry removed meanwhile (a build renamed into place)."""
    try:
        return _entry(path, kind)
    except FileNotFoundError:
        return None


def prune(entries, dry_run: bool = False, root=None) -> list[Entry]:
    """Remove the prunable entries (superseded products, dead temporaries).

    Parameters
    ----------
    entries : list of Entry
        From :func:`survey`; the others are left alone.
    dry_run : bool
        Remove nothing; return what would be removed.
    root : str or Path, optional
        The cache folder, for the error message.

    Returns
    -------
    list of Entry
        What was (or would be) removed; an entry gone meanwhile is left out.

    Raises
    ------
    bikeopt.runtime.CacheUnwritableError
        When the cache folder does not let an entry be removed.
    """
    removed = []
    for entry in entries:
        if not entry.prunable or not os.path.lexists(entry.path):
            continue
        if not dry_run:
            # Check again: only what is still verifiably bikeopt's goes.
            if entry.state == "superseded" and product_record(entry.path, entry.kind)[0] is None:
                continue
            try:
                target = entry.path
                if entry.state == "superseded":  # aside first: no reader sees half a product
                    target = temporaries.temporary_path(entry.path, "old")
                    os.rename(entry.path, target)
                if stat.S_ISDIR(os.lstat(target).st_mode):
                    shutil.rmtree(target)
                else:
                    os.unlink(target)
            except FileNotFoundError:
                continue  # removed meanwhile (by a build that found it dead)
            except OSError as exc:
                raise unwritable(root or cache_root(), "pruning", exc, advise=False) from None
        removed.append(entry)
    return removed
