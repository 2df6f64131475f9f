"""FIR results as a verified, content-addressed product, and the folders ``bikeopt fir`` writes.

A folder of FIR results (``fir.json``, ``irfs.npz``, ``nonparametric.npz``, see
:mod:`bikeopt.nonparametric.results`) records in ``fir.json`` the identity of the dataset it
was computed from (:func:`bikeopt.data.identity.dataset_identity`), the SHA-256 of each of its
arrays and their fingerprints. :class:`FirResults` opens such a folder and checks each array
file against its recorded hash when it is first read, so a truncated or edited file is named,
never used.

A folder is not identified by the bytes of ``fir.json`` (they differ on every machine that
computes the results again: the arrays' bytes depend on the CPU's BLAS kernel) but by
:attr:`FirResults.identity`, what the results are of: the dataset's identity, the settings and
every discrete outcome (which runs were excluded, which rider is the median of each group),
the same wherever the same data are analysed with the same settings. Their floating-point part
is compared within a tolerance through :attr:`FirResults.fingerprint`. Fits record both.

:func:`fir_results` is the cached route: the product ``fir`` keyed by the dataset identity, the
:class:`~bikeopt.nonparametric.identify.FirSettings` and the rate of the stored outputs.
"""

from __future__ import annotations

import hashlib
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bikeopt.data.fingerprint import arrays_fingerprint
from bikeopt.data.identity import dataset_identity
from bikeopt.data.loader import load_dataset
from bikeopt.data.resample import settings as resampler_settings
from bikeopt.errors import BikeoptInputError
from bikeopt.nonparametric.groups import analyse_riders
from bikeopt.nonparametric.identify import FirSettings, identify_runs
from bikeopt.nonparametric.results import IRFS, NONPARAMETRIC, SUMMARY, write_results
from bikeopt.products import file_sha256, obtain

NP_RATE = 200.0
"""Default rate of the stored non-parametric outputs [Hz]: the gray-box fits' rate."""


@dataclass(frozen=True, eq=False)
class FirResults:
    """An opened folder of FIR results.

    Attributes
    ----------
    folder : Path
    summary : dict
        The parsed ``fir.json``.
    """

    folder: Path
    summary: dict
    _checked: set = field(default_factory=set, init=False, repr=False, compare=False)

    @classmethod
    def open(cls, folder, dataset: str | None = None) -> FirResults:
        """Open ``folder`` (written by ``bikeopt fir`` or the cache).

        Parameters
        ----------
        folder : str or Path
        dataset : str, optional
            Dataset identity the results must come from (refused otherwise).

        Returns
        -------
        FirResults
        """
        folder = Path(folder)
        path = folder / SUMMARY
        if not path.is_file():
            raise BikeoptInputError("fir", str(folder), "a folder written by 'bikeopt fir' "
                                    f"(it has no {SUMMARY})")
        try:
            raw = path.read_bytes()
            summary = json.loads(raw)
            recorded = summary["dataset"].get("digest")
        except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError,
                AttributeError) as exc:
            raise BikeoptInputError("file", str(path), f"the readable {SUMMARY} of a "
                                    f"'bikeopt fir' folder ({type(exc).__name__}: {exc})"
                                    ) from None
        if dataset is not None and recorded != dataset:
            raise BikeoptInputError("fir", str(folder), f"FIR results of the dataset fitted "
                                    f"(identity {dataset[:16]}...); these come from "
                                    f"{(recorded or 'an unrecorded dataset')[:16]}...")
        return cls(folder, summary)

    @property
    def dataset_digest(self) -> str | None:
        """Identity of the dataset the results were computed from."""
        return self.summary["dataset"].get("digest")

    @property
    def identity(self) -> str:
        """SHA-256 of what the results are of: dataset, settings and discrete outcomes.

        The dataset's identity, the FIR settings, the IRF taps and step, the rate of the
        non-parametric outputs, and per run whether it was excluded, per group its median
        rider and eligible riders. Numbers computed in floating point (VAFs, scores, solver
        iterations) are left out; their agreement is :attr:`fingerprint`'s.
        """
        s = self.summary
        record = {"dataset": s["dataset"].get("digest"), "settings": s.get("settings"),
                  "taps": s.get("taps"), "dt": s.get("dt"),
                  "np_rate": (s.get("nonparametric") or {}).get("sample_rate"),
                  "np_runs": (s.get("nonparametric") or {}).get("runs"),
                  "runs": [[r.get("run_id"), bool(r.get("excluded"))]
                           for r in s.get("runs", [])],
                  "groups": [[g.get("subset"), g.get("condition"), g.get("median_rider"),
                              g.get("eligible_riders")] for g in s.get("groups", [])]}
        text = json.dumps(record, sort_keys=True, separators=(",", ":"), allow_nan=False)
        return hashlib.sha256(text.encode()).hexdigest()

    @property
    def fingerprint(self) -> dict:
        """Fingerprints of ``irfs.npz`` and ``nonparametric.npz`` (as ``fir.json`` records).

        Results written before fingerprints were recorded get them computed from the files.

        Returns
        -------
        dict
            ``{"irfs": ..., "nonparametric": ...}``, each as
            :func:`bikeopt.data.fingerprint.arrays_fingerprint`.
        """
        recorded = self.summary.get("fingerprint")
        if isinstance(recorded, dict) and set(recorded) == {"irfs", "nonparametric"}:
            return recorded
        out = {}
        for role, name in (("irfs", IRFS), ("nonparametric", NONPARAMETRIC)):
            try:
                with np.load(self.file(name)) as data:
                    out[role] = arrays_fingerprint({k: data[k] for k in data.files})
            except (OSError, ValueError) as exc:
                raise BikeoptInputError("file", str(self.folder / name), f"a readable {name} "
                                        f"({type(exc).__name__}: {exc})") from None
        return out

    def file(self, name: str) -> Path:
        """Path of one of the array files, checked against its recorded SHA-256 once.

        Parameters
        ----------
        name : {"irfs.npz", "nonparametric.npz"}

        Returns
        -------
        Path
        """
        path = self.folder / name
        if name not in self._checked:
            recorded = {f["file"]: f.get("sha256") for f in self.summary.get("files", {})
                        .values() if isinstance(f, dict)}
            if not path.is_file():
                raise BikeoptInputError("file", str(path), f"the {name} that {SUMMARY} lists")
            if recorded.get(name) and file_sha256(path) != recorded[name]:
                raise BikeoptInputError("file", str(path), f"the {name} whose SHA-256 "
                                        f"{SUMMARY} records (it changed after it was written); "
                                        "delete the folder or run 'bikeopt fir' again")
            self._checked.add(name)
        return path

    def nonparametric(self) -> tuple[float, np.ndarray, dict]:
        """The stored non-parametric outputs.

        Returns
        -------
        sample_rate : float
            [Hz].
        time : ndarray, shape (N,)
            [s].
        outputs : dict
            ``outputs[run_id][name]`` for ``w`` and every identified output, shape (N,).
        """
        path = self.file(NONPARAMETRIC)
        try:
            with np.load(path) as data:
                rate = float(data["sample_rate"])
                time = data["time"]
                outputs: dict = {}
                for key in data.files:
                    if "/" in key:
                        run_id, name = key.rsplit("/", 1)
                        outputs.setdefault(run_id, {})[name] = data[key]
        except (OSError, ValueError, KeyError, EOFError) as exc:
            raise BikeoptInputError("file", str(path), f"a readable {NONPARAMETRIC} "
                                    f"({type(exc).__name__}: {exc})") from None
        return rate, time, outputs

    def filtered_irfs(self, run_id: str) -> dict:
        """The filtered IRFs of one run, by output.

        Parameters
        ----------
        run_id : str

        Returns
        -------
        dict of str -> ndarray, shape (taps,)
        """
        path = self.file(IRFS)
        prefix = f"filtered/{run_id}/"
        try:
            with np.load(path) as arrays:
                irfs = {k[len(prefix):]: arrays[k] for k in arrays.files if k.startswith(prefix)}
        except (OSError, ValueError) as exc:
            raise BikeoptInputError("file", str(path), f"a readable {IRFS} "
                                    f"({type(exc).__name__}: {exc})") from None
        if not irfs:
            raise BikeoptInputError("run_id", run_id, f"a run with IRFs in {path}")
        return irfs


def fir_results(dataset_path, settings: FirSettings | None = None, np_rate: float = NP_RATE,
                *, cache=None, progress: bool | None = None, digest: str | None = None,
                log=None) -> FirResults:
    """FIR results of the dataset at ``dataset_path``, computed once into the cache.

    Parameters
    ----------
    dataset_path : str or Path
        Dataset folder.
    settings : FirSettings, optional
        Default: the thesis's (3.08 s IRFs, 10 Hz low-pass, 60 % exclusion threshold).
    np_rate : float
        Rate of the stored non-parametric outputs [Hz].
    cache : str or Path, optional
        Cache folder (default :func:`bikeopt.runtime.cache_root`).
    progress : bool, optional
        Progress bar while the FIR step runs; default: when stderr is a terminal.
    digest : str, optional
        The dataset's identity (:func:`bikeopt.data.identity.dataset_identity`), if already
        known.
    log : file, optional
        Where computing the FIR step is announced (default stderr).

    Returns
    -------
    FirResults
    """
    settings = settings or FirSettings()
    digest = digest or dataset_identity(dataset_path).digest
    inputs = {"dataset": digest, "settings": settings.to_json(), "np_rate": float(np_rate),
              "resampler": resampler_settings()}

    def make(folder: Path) -> None:
        print(f"bikeopt: FIR identification of {dataset_path} (once; the results are kept in "
              "the cache)", file=log or sys.stderr)
        dataset = load_dataset(dataset_path)
        show = sys.stderr.isatty() if progress is None else progress
        firset = identify_runs(dataset, settings, progress=show)
        write_results(folder, firset, analyse_riders(firset, dataset), dataset, np_rate,
                      digest=digest)

    product = obtain("fir", inputs, make, root=cache,
                     describe=f"the FIR results of {dataset_path}")
    return FirResults.open(product.folder, digest)
