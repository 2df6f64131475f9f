"""What a dataset *is*: the recipe that made it, or the bytes it was given as.

Products derived from a dataset (its resampled copy, its FIR results and non-parametric
outputs) and every fit record the dataset's identity (:func:`dataset_identity`), not the
folder's name, so nothing derived from other data is ever used again. There are two bases:

- **content**: the SHA-256 of the manifest's bytes and of every run file's bytes
  (:func:`dataset_digest`). Recorded data are bytes the user gives: they are the same on every
  machine, and any edit of a run file changes the digest.
- **recipe**: for a dataset a bikeopt generator made (:data:`RECIPE_GENERATORS`: the synthetic
  generator, the resampler), the SHA-256 of its generator record (name, version, settings
  digest; for a resampled copy the source's identity, rate and resampler settings) and of the
  manifest without the per-file hashes and fingerprints. The bytes of generated data depend on
  the CPU (NumPy's OpenBLAS kernel; :mod:`bikeopt.data.fingerprint`), so the same recipe gives
  other bytes on another machine; identifying such data by its bytes made every committed fit
  look "fitted to other data" there. The recipe is trusted only for a dataset that verifies:
  every run's manifest entry has a SHA-256 that its file matches, and a fingerprint that the
  file's columns agree with within :data:`bikeopt.data.fingerprint.RTOL`. A generated dataset
  whose run was edited (with or without its hash) fails that check and falls back to its
  content digest, so it is other data.

The recipe says what the data *should* be; whether this machine's regeneration *is* that, to
floating-point tolerance, is checked against fingerprints recorded elsewhere: every fit stores
the set fingerprint of the dataset it used (:attr:`DatasetIdentity.fingerprint`), and
``--resume`` and ``bikeopt reproduce --status`` compare it within the tolerance.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

from bikeopt.data.fingerprint import disagreement, fingerprint, set_fingerprint
from bikeopt.data.manifest import MANIFEST, read_manifest
from bikeopt.data.resample import GENERATOR as RESAMPLER
from bikeopt.data.runfiles import decode_run
from bikeopt.data.synthsettings import GENERATOR as SYNTHETIC
from bikeopt.errors import BikeoptInputError
from bikeopt.io import inside
from bikeopt.products import file_sha256, remembered, save_hash_memo

RECIPE_GENERATORS = (SYNTHETIC, RESAMPLER)
"""Generators whose datasets are identified by their recipe (module docstring)."""

IDENTITY_FORMAT = 1
"""Version of the recipe record; part of every recipe digest."""


@dataclass(frozen=True)
class DatasetIdentity:
    """The identity of a dataset folder (module docstring).

    Attributes
    ----------
    digest : str
        64 hexadecimal digits.
    basis : {"recipe", "content"}
        What the digest is of.
    fingerprint : dict or None
        Set fingerprint of every run's columns (:func:`bikeopt.data.fingerprint.
        set_fingerprint`), for the recipe basis (the one whose bytes vary by machine); None for
        the content basis, whose digest is exact.
    """

    digest: str
    basis: str
    fingerprint: dict | None = None

    def to_json(self) -> dict:
        """``{"digest", "basis", "fingerprint"}``, JSON-ready."""
        return {"digest": self.digest, "basis": self.basis, "fingerprint": self.fingerprint}


def _run_files(folder: Path, manifest):
    """Every run entry with its file, checked to exist inside the folder."""
    for entry in manifest.runs:
        file = folder / entry.file
        if not file.is_file():
            raise BikeoptInputError("file", entry.file, f"an existing run file ({file})",
                                    str(folder / MANIFEST))
        if not inside(file, folder):  # never hash (or hang on) a file outside the dataset
            raise BikeoptInputError("file", entry.file, "a file inside the dataset folder (it "
                                    "is a link to a file outside, which bikeopt does not read)",
                                    str(folder / MANIFEST))
        yield entry, file


def dataset_digest(path) -> str:
    """SHA-256 over the manifest's bytes and, in manifest order, every run file's SHA-256.

    The content basis of :func:`dataset_identity`.

    Parameters
    ----------
    path : str or Path
        Dataset folder.

    Returns
    -------
    str
        64 hexadecimal digits.
    """
    folder = Path(path)
    manifest = read_manifest(folder)
    digest = hashlib.sha256((folder / MANIFEST).read_bytes())
    for entry, file in _run_files(folder, manifest):
        digest.update(f"\n{entry.run_id}\n{entry.file}\n{file_sha256(file)}".encode())
    save_hash_memo()
    return digest.hexdigest()


def file_fingerprint(file, sha256: str, where: str = "") -> dict:
    """The fingerprint of a run file's columns, remembered by the file's SHA-256.

    Parameters
    ----------
    file : str or Path
        A ``.npy`` or ``.csv`` run file.
    sha256 : str
        Its SHA-256 (the key of the memo).
    where : str
        For errors of a file that does not decode.

    Returns
    -------
    dict
        As :func:`bikeopt.data.fingerprint.fingerprint`.
    """
    file = Path(file)
    return remembered(f"fingerprint|{sha256}", lambda: fingerprint(
        decode_run(file.read_bytes(), file.suffix, where or str(file))))


def _recipe_fingerprint(folder: Path, manifest) -> dict | None:
    """The set fingerprint when every run verifies against its manifest entry, else None."""
    runs = []
    for entry, file in _run_files(folder, manifest):
        if entry.sha256 is None or entry.fingerprint is None:
            return None
        sha = file_sha256(file)
        if sha != entry.sha256:
            return None
        current = file_fingerprint(file, sha, f"{folder / entry.file}")
        if disagreement(entry.fingerprint, current):
            return None
        runs.append(current)
    return set_fingerprint(runs)


def recipe_digest(manifest) -> str:
    """SHA-256 of a generated dataset's recipe: generator record and manifest structure.

    Parameters
    ----------
    manifest : Manifest

    Returns
    -------
    str
        64 hexadecimal digits.
    """
    record = manifest.to_json()
    record["runs"] = [{k: v for k, v in run.items() if k not in ("sha256", "fingerprint")}
                      for run in record["runs"]]
    text = json.dumps({"identity": IDENTITY_FORMAT, "basis": "recipe", "manifest": record},
                      sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def dataset_identity(path) -> DatasetIdentity:
    """The identity of the dataset in folder ``path`` (module docstring).

    Parameters
    ----------
    path : str or Path
        Dataset folder.

    Returns
    -------
    DatasetIdentity
        By recipe for a generated dataset that verifies; by content otherwise.
    """
    folder = Path(path)
    manifest = read_manifest(folder)
    generator = manifest.generator or {}
    if generator.get("name") in RECIPE_GENERATORS:
        fp = _recipe_fingerprint(folder, manifest)
        save_hash_memo()
        if fp is not None:
            return DatasetIdentity(recipe_digest(manifest), "recipe", fp)
    return DatasetIdentity(dataset_digest(folder), "content")
