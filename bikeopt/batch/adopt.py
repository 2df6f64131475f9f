"""Adopting a folder an earlier bikeopt made before folders were marked (``bikeopt adopt DIR``).

bikeopt replaces and removes files in its output folders only where the mark's ledger says it
wrote them (:mod:`bikeopt.batch.folder`). A folder made before marks existed has no mark, so
``run``, ``reproduce`` and ``bootstrap`` refuse it like any folder of the user's. Adopting it
writes the mark, with a ledger of the files that verifiably are bikeopt's:

- a batch folder (it has ``fits/``): each ``fits/<id>.json`` whose numbers match the checksum a
  batch stores in it (``provenance.batch.result_sha256``, :func:`bikeopt.batch.store
  .result_digest`) and whose ``provenance.task_id`` is ``<id>``; each ``fits/<id>.failed.json``
  holding exactly the fields of a failure record of task ``<id>``; ``figures/fit_<id>.png`` (a
  PNG) of a verified fit; and, once a fit verifies, the tables and summary figures named as a
  batch of the verified fits names them (``table_<model>[__<estimator>].csv`` / ``.md``,
  ``figures/gains_vs_speed_<model>[__<estimator>].png``, ``figures/vaf_boxplot[__<estimator>]
  .png``) and a ``batch.json`` holding exactly a batch summary's fields. Bootstrap folders under
  ``fits/`` (``<id>.bootstrap``, the default of ``bikeopt bootstrap``) are adopted with it;
- a bootstrap folder (``bootstrap.json`` or ``replicates/``): ``bootstrap.json`` holding exactly a
  bootstrap's fields, and each ``replicates/chunk_<k>.json`` holding a digest and rows.

A reproduction's root and parts are surveyed by :func:`bikeopt.thesis.folders.survey` (it knows
the thesis's parts), with :func:`adoption_of` and :func:`mark` from here.

Every other file stays as it is, out of the ledger: bikeopt never replaces or removes it (one
at a name bikeopt writes is moved aside to ``NAME.kept`` first). Nothing is written for a
folder in which nothing verifies.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from bikeopt.batch.folder import OutputFolder
from bikeopt.batch.mark import (
    KINDS,
    file_sha256,
    foreign_files,
    new_marker,
    read_marker,
    write_marker,
)
from bikeopt.batch.store import result_digest
from bikeopt.errors import BikeoptInputError
from bikeopt.io import path_kind

PNG = b"\x89PNG\r\n\x1a\n"
FAILURE_FIELDS = {"task_id", "problem", "error", "traceback", "worker", "provenance"}
SUMMARY_FIELDS = {"total", "done", "resumed", "redone", "failed", "wall_seconds",
                  "throughput_per_hour", "executor", "finished"}
BOOTSTRAP_FIELDS = {"fit", "estimator", "seed", "replicates", "fit_file", "problem", "settings",
                    "data", "noise", "digest", "summary", "rows", "versions"}


@dataclass(frozen=True)
class Adoption:
    """What adopting a folder marks (or marked) as bikeopt's.

    Attributes
    ----------
    root : Path
    kind : str
        ``batch``, ``reproduction`` or ``bootstrap``.
    files : dict
        The ledger: relative path -> SHA-256 of the files verified as bikeopt's.
    others : tuple of str
        Files left out of it (relative paths; they stay as they are).
    inner : tuple of Adoption
        Folders adopted with it (a reproduction's parts, a batch's bootstraps); already
        marked ones are not listed.
    """

    root: Path
    kind: str
    files: dict
    others: tuple = ()
    inner: tuple = ()

    def lines(self, done: bool = True) -> list[str]:
        """What was adopted (``done``) or would be, as ``bikeopt adopt`` prints it.

        Parameters
        ----------
        done : bool

        Returns
        -------
        list of str
        """
        out = []
        for part in self.inner:
            out += part.lines(done)
        shown = ", ".join(self.others[:4]) + (f" and {len(self.others) - 4} more"
                                              if len(self.others) > 4 else "")
        verb = "marked" if done else "would be marked"
        out.append(f"{self.root}: {verb} as bikeopt's ({KINDS[self.kind][1]}), "
                   f"{len(self.files)} files in its ledger"
                   + (f"; {len(self.others)} other files left as they are: {shown}"
                      if self.others else ""))
        return out


def read_or_none(path: Path):
    """The JSON of the regular file at ``path``, or None for anything else.

    Parameters
    ----------
    path : Path

    Returns
    -------
    object or None
    """
    if path_kind(path) != "a regular file":  # never read through a link, never wait on a FIFO
        return None
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return None


def add_if(path: Path, root: Path, ok: bool, files: dict) -> None:
    """Put a verified regular file in a ledger being built.

    Parameters
    ----------
    path, root : Path
        The file, and the folder its ledger path is relative to.
    ok : bool
        It verified as bikeopt's.
    files : dict
        The ledger being built; changed in place.
    """
    digest = file_sha256(path) if ok else None
    if digest is not None:
        files[path.relative_to(root).as_posix()] = digest


def _batch(root: Path) -> tuple[dict, list]:
    """The verified files of a batch folder, and the bootstrap folders under its ``fits/``."""
    files: dict = {}
    pairs = set()  # (model, estimator) of the verified fits
    bootstraps = []
    fits = root / "fits"
    for path in sorted(fits.iterdir()) if path_kind(fits) == "a folder" else ():
        if path.name.endswith(".bootstrap") and path_kind(path) == "a folder":
            bootstraps.append(path)
            continue
        if path.name.endswith(".failed.json"):
            raw = read_or_none(path)
            add_if(path, root, isinstance(raw, dict) and set(raw) == FAILURE_FIELDS
                and raw["task_id"] == path.name.removesuffix(".failed.json"), files)
            continue
        if path.suffix != ".json":
            continue
        raw = read_or_none(path)
        batch = ((raw.get("provenance") or {}).get("batch") or {}) if isinstance(raw, dict) \
            else {}
        try:
            ok = (isinstance(batch, dict) and batch.get("result_sha256") == result_digest(raw)
                  and raw["provenance"].get("task_id") == path.stem)
        except (AttributeError, KeyError, TypeError, ValueError):
            ok = False
        add_if(path, root, ok, files)
        if ok:
            figure = root / "figures" / f"fit_{path.stem}.png"
            add_if(figure, root, _starts(figure, PNG), files)
            problem = raw.get("problem") or {}
            pairs.add((str(problem.get("model", "")).replace("-", "_"),
                       str(problem.get("estimator", ""))))
    if not files:
        return files, bootstraps
    names = {m for m, _ in pairs} | {f"{m}__{e}" for m, e in pairs}
    boxes = {"vaf_boxplot"} | {f"vaf_boxplot__{e}" for m, e in pairs if m == "cocontraction"}
    for name in sorted(names):
        for suffix in (".csv", ".md"):
            path = root / f"table_{name}{suffix}"
            add_if(path, root, is_text(path), files)
        path = root / "figures" / f"gains_vs_speed_{name}.png"
        add_if(path, root, _starts(path, PNG), files)
    for name in sorted(boxes) if any(m == "cocontraction" for m, _ in pairs) else ():
        path = root / "figures" / f"{name}.png"
        add_if(path, root, _starts(path, PNG), files)
    summary = read_or_none(root / "batch.json")
    ok = isinstance(summary, dict) and set(summary) == SUMMARY_FIELDS
    add_if(root / "batch.json", root, ok, files)
    return files, bootstraps


def _bootstrap(root: Path) -> dict:
    files: dict = {}
    content = read_or_none(root / "bootstrap.json")
    add_if(root / "bootstrap.json", root, isinstance(content, dict)
        and set(content) == BOOTSTRAP_FIELDS, files)
    chunks = root / "replicates"
    for path in sorted(chunks.glob("chunk_*.json")) if path_kind(chunks) == "a folder" else ():
        chunk = read_or_none(path)
        add_if(path, root, isinstance(chunk, dict) and set(chunk) == {"digest", "rows"}
            and isinstance(chunk["rows"], list), files)
    return files


def _starts(path: Path, magic: bytes) -> bool:
    if path_kind(path) != "a regular file":
        return False
    try:
        with open(path, "rb") as fh:
            return fh.read(len(magic)) == magic
    except OSError:
        return False


def is_text(path: Path) -> bool:
    """Whether ``path`` is a readable UTF-8 text file.

    Parameters
    ----------
    path : Path

    Returns
    -------
    bool
    """
    if path_kind(path) != "a regular file":
        return False
    try:
        path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return False
    return True


def unmarked(root) -> Path:
    """``root`` as a Path, refused unless an existing folder (not a link) without a mark.

    Parameters
    ----------
    root : str or Path

    Returns
    -------
    Path
    """
    root = Path(root)
    if path_kind(root) != "a folder":
        raise BikeoptInputError("DIR", str(root), "an existing folder that is not a link")
    marker = read_marker(root, "DIR")
    if marker is not None:
        raise BikeoptInputError("DIR", str(root), f"a folder without bikeopt's mark (it is "
                                f"bikeopt's already, {len(marker['files'])} files in its "
                                "ledger)")
    return root


def survey(root, kind: str | None = None) -> Adoption:
    """What adopting a batch or bootstrap folder would mark, without writing anything.

    Parameters
    ----------
    root : str or Path
        A folder without a mark.
    kind : {"batch", "bootstrap"}, optional
        Its kind (default: recognised from its content).

    Returns
    -------
    Adoption
    """
    root = unmarked(root)
    if kind is None:
        if path_kind(root / "bootstrap.json") or path_kind(root / "replicates") == "a folder":
            kind = "bootstrap"
        elif path_kind(root / "fits") == "a folder":
            kind = "batch"
        else:
            raise BikeoptInputError("DIR", str(root), "a folder an earlier bikeopt run, "
                                    "reproduce or bootstrap made (it has no fits/, "
                                    "bootstrap.json, replicates/ or part folders of a "
                                    "reproduction)")
    inner = []
    if kind == "batch":
        files, bootstraps = _batch(root)
        for sub in bootstraps:
            if read_marker(sub, "DIR") is None and _bootstrap(sub):
                inner.append(survey(sub, "bootstrap"))
    else:
        files = _bootstrap(root)
    return adoption_of(root, kind, files, inner)


def adoption_of(root: Path, kind: str, files: dict, inner=()) -> Adoption:
    """The adoption of ``root`` with the verified ``files``: every other file listed as left.

    Parameters
    ----------
    root : Path
    kind : str
    files : dict
        Its ledger (relative path -> SHA-256).
    inner : sequence of Adoption
        Folders adopted with it.

    Returns
    -------
    Adoption

    Raises
    ------
    BikeoptInputError
        When nothing in it verifies: nothing is marked.
    """
    adopted = {a.root.relative_to(root).as_posix() for a in inner}
    everything = foreign_files(root)[1]
    others = tuple(n for n in everything if n not in files
                   and not any(n.startswith(sub + "/") for sub in adopted))
    if not files and not inner:
        raise BikeoptInputError("DIR", str(root), f"a folder an earlier bikeopt made (none of "
                                f"its {len(everything)} files verifies as bikeopt's: "
                                f"{', '.join(everything[:4]) or 'it holds none'})")
    return Adoption(root=root, kind=kind, files=files, others=others, inner=tuple(inner))


def mark(adoption: Adoption) -> None:
    """Write the marks of an adoption: its inner folders first, then its root.

    Each file is hashed again under the folder's lock; one changed since the survey is left
    out of the ledger.

    Parameters
    ----------
    adoption : Adoption
    """
    for inner in adoption.inner:  # the parts first: a reproduction root is checked with them
        mark(inner)
    root = adoption.root
    with OutputFolder(root, adoption.kind).locked():
        if read_marker(root, "DIR") is not None:
            raise BikeoptInputError("DIR", str(root), "a folder without bikeopt's mark (another "
                                    "process marked it meanwhile)")
        ledger = {rel: digest for rel, digest in adoption.files.items()
                  if file_sha256(root / rel) == digest}
        write_marker(root, new_marker(adoption.kind, "bikeopt adopt", ledger), field="DIR")
