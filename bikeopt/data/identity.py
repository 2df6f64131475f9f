"""What a dataset *is*: a digest of its manifest and of every run file's bytes.

Products derived from a dataset (its resampled copy, its FIR results and non-parametric
outputs) are keyed by this digest, not by the folder's name or the checksums its manifest may
or may not list: editing one run file of a dataset changes its digest, so nothing derived from
the old bytes is used again, and two datasets with the same folder name and manifest but
different run files never share a product.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from bikeopt.data.manifest import MANIFEST, read_manifest
from bikeopt.errors import BikeoptInputError
from bikeopt.io import inside
from bikeopt.products import file_sha256, save_hash_memo


def dataset_digest(path) -> str:
    """SHA-256 over the manifest's bytes and, in manifest order, every run file's SHA-256.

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
    for entry in manifest.runs:
        file = folder / entry.file
        if not file.is_file():
            raise BikeoptInputError("file", entry.file, f"an existing run file ({file})",
                                    str(folder / MANIFEST))
        if not inside(file, folder):  # never hash (or hang on) a file outside the dataset
            raise BikeoptInputError("file", entry.file, "a file inside the dataset folder (it "
                                    "is a link to a file outside, which bikeopt does not read)",
                                    str(folder / MANIFEST))
        digest.update(f"\n{entry.run_id}\n{entry.file}\n{file_sha256(file)}".encode())
    save_hash_memo()
    return digest.hexdigest()
