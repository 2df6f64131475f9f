"""The data of a gray-box fit, as objects: which runs, which signals, prepared once.

An *experiment* is what a problem is fitted to, apart from the estimator (parmest's ``Experiment``):

- :class:`NonparametricOutputs`: thesis 3.2 steps 1-4. Every run's FIRs, filtered at 10 Hz;
  the IRFs of a subset's median rider (``rider="median"``) or of a named rider (chapter 4's
  individual fits), convolved with each of that rider's runs' measured disturbance.
- :class:`MeasuredSignals`: the measured signals of the same runs, resampled to the fit's rate.
- :class:`GivenRuns`: runs already in memory (simulations, tests, bootstrap replicates).

Preparing (:meth:`Experiment.prepare`) locates the dataset, establishes its identity and obtains
its FIR results (from the cache, :func:`bikeopt.nonparametric.fir_results`, or a ``bikeopt fir``
folder); the :class:`DataProducts` travel with a batch's tasks: a worker reads only what it needs.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np

from bikeopt.data.default import default_dataset_path
from bikeopt.data.fingerprint import disagreement
from bikeopt.data.format import CONDITIONS, SUBSETS
from bikeopt.data.identity import dataset_identity
from bikeopt.data.loader import load_run
from bikeopt.data.manifest import read_manifest
from bikeopt.data.resample import resample_columns, resample_run
from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.cost import FitRun
from bikeopt.estimation.given import GivenRuns
from bikeopt.nonparametric import FirResults, fir_results, nonparametric_output
from bikeopt.portable import portable_path

SPEED_MATCH = 0.05
"""Largest difference [m/s] between a run's nominal speed and the problem's speed."""


@dataclass(frozen=True)
class DataProducts:
    """Where an experiment's data lives once prepared, and what the data are.

    Attributes
    ----------
    dataset : str
        Identity of the dataset (:func:`bikeopt.data.identity.dataset_identity`): by recipe
        for generated data, by content for recorded data.
    path : str
        Dataset folder.
    fir : str
        Folder of its FIR results (cache product or ``bikeopt fir`` output), absolute; "" when
        not known (:meth:`Experiment.identity` of results from the cache).
    fir_identity : str
        :attr:`FirResults.identity` of those results ("" when not known); a worker refuses
        results that changed since.
    dataset_basis : {"recipe", "content"}
        What :attr:`dataset` is a digest of.
    dataset_fingerprint : dict or None
        Set fingerprint of the dataset's runs (recipe basis), compared within
        :data:`bikeopt.data.fingerprint.RTOL`.
    fir_fingerprint : dict or None
        :attr:`FirResults.fingerprint` of the FIR results, compared the same way.
    """

    dataset: str
    path: str
    fir: str
    fir_identity: str = ""
    dataset_basis: str = "content"
    dataset_fingerprint: dict | None = field(default=None, compare=False)
    fir_fingerprint: dict | None = field(default=None, compare=False)

    def record(self) -> dict:
        """What a fit records of its data (``provenance["data"]``), paths portable.

        Returns
        -------
        dict
            ``{"dataset": {"digest", "basis", "fingerprint"}, "fir": {"identity",
            "fingerprint", "folder"}}``.
        """
        return {"dataset": {"digest": self.dataset, "basis": self.dataset_basis,
                            "fingerprint": self.dataset_fingerprint},
                "fir": {"identity": self.fir_identity, "fingerprint": self.fir_fingerprint,
                        "folder": portable_path(self.fir)}}

    def disagreement(self, recorded) -> str:
        """Why a fit that recorded ``recorded`` was not fitted to these data, or ``""``.

        Identities are compared exactly, fingerprints within
        :data:`bikeopt.data.fingerprint.RTOL`; what is not known here ("" or None) is not
        compared.

        Parameters
        ----------
        recorded : dict
            A fit's ``provenance["data"]`` (:meth:`record`).

        Returns
        -------
        str
            The reason in words, ``""`` when the data agree.
        """
        if not isinstance(recorded, dict) or "dataset" not in recorded:
            return ("it records its data in an older form (by the bytes of the files, which "
                    "differ on every CPU)")
        data = recorded.get("dataset") or {}
        fir = recorded.get("fir") or {}
        where = f"{fir.get('folder') or 'its FIR folder'}"
        if data.get("digest") != self.dataset:
            return "it was fitted to other data (the dataset's content or recipe changed since)"
        if self.dataset_fingerprint is not None:
            why = disagreement(data.get("fingerprint"), self.dataset_fingerprint)
            if why:
                return (f"it was fitted to other data (the dataset made by the same recipe "
                        f"differs here: {why})")
        if self.fir_identity and fir.get("identity") != self.fir_identity:
            return (f"it was fitted to other FIR results (those of {where} are of other "
                    "settings or made other decisions: computed again?)")
        if self.fir_fingerprint is not None and fir.get("fingerprint") is not None:
            for role in ("nonparametric", "irfs"):
                why = disagreement((fir["fingerprint"] or {}).get(role),
                                   self.fir_fingerprint.get(role))
                if why:
                    return (f"it was fitted to other FIR results (the {role} outputs of {where} "
                            f"differ: {why})")
        return ""


def dataset_path(name: str, generate: bool = True) -> Path:
    """The folder of a dataset named ``default:KIND`` or by its path.

    Parameters
    ----------
    name : str
    generate : bool
        False: a built-in dataset only if it is in the cache already (else an input error).

    Returns
    -------
    Path
    """
    if name.startswith("default:") and not Path(name).exists():
        kind = name.split(":", 1)[1]
        if kind not in ("lateral", "steering"):
            raise BikeoptInputError("dataset", name, "default:lateral, default:steering or a "
                                    "dataset folder")
        return default_dataset_path(kind, generate=generate)
    path = Path(name)
    if not (path / "manifest.json").is_file():
        raise BikeoptInputError("dataset", name, "a dataset folder holding manifest.json, "
                                "default:lateral or default:steering")
    return path


@dataclass(frozen=True)
class Experiment:
    """Runs of one rider (or the median rider) of a dataset, at the problem's speed.

    Attributes
    ----------
    dataset : str
        ``default:lateral``, ``default:steering`` or a dataset folder.
    subset : {"train", "validation"}
    condition : {"haptics-on", "haptics-off"}
        Condition of the *data* (the thesis fits all three model conditions to haptics-on data).
    rider : str
        ``median`` (the subset's median rider, thesis 3.2 step 3) or a rider name (in any subset).
    fir : str or None
        Folder written by ``bikeopt fir`` to use; default: computed once into the cache.
    """

    dataset: str = "default:lateral"
    subset: str = "train"
    condition: str = "haptics-on"
    rider: str = "median"
    fir: str | None = None

    SOURCE: ClassVar[str] = ""

    def __post_init__(self):
        where = f"{type(self).__name__}"
        # A folder may be given as a path: kept as its string, as records store it.
        for name in ("dataset", "fir"):
            value = getattr(self, name)
            if isinstance(value, os.PathLike):
                object.__setattr__(self, name, os.fspath(value))
            elif not (isinstance(value, str) or (name == "fir" and value is None)):
                raise BikeoptInputError(name, value, "a dataset folder (a string or a path)"
                                        + (", or default:lateral or default:steering"
                                           if name == "dataset" else ", or None"), where)
        if self.subset not in SUBSETS:
            raise BikeoptInputError("subset", self.subset, f"one of {SUBSETS}", where)
        if self.condition not in CONDITIONS:
            raise BikeoptInputError("condition", self.condition, f"one of {CONDITIONS} "
                                    "(the condition of the recorded data)", where)
        if not isinstance(self.rider, str) or not self.rider:
            raise BikeoptInputError("rider", self.rider, "'median' or a rider name", where)

    @property
    def source(self) -> str:
        """``nonparametric`` or ``measured``: which signals are fitted."""
        return self.SOURCE

    def describe(self) -> str:
        """One line for tables and reports."""
        who = ("the median rider of the " + self.subset + " subset" if self.rider == "median"
               else f"rider {self.rider}")
        return f"{self.source} signals of {who}, {self.condition} data of {self.dataset}"

    def to_dict(self) -> dict:
        """The fields and the source, JSON-ready."""
        return {"source": self.source, **asdict(self)}

    def prepare(self, progress: bool | None = None) -> DataProducts:
        """Locate the dataset, establish its identity and obtain its FIR results.

        Parameters
        ----------
        progress : bool, optional
            Progress bar if the FIR step has to be computed; default: when stderr is a
            terminal.

        Returns
        -------
        DataProducts
        """
        path = dataset_path(self.dataset)
        data = dataset_identity(path)
        if self.fir is not None:
            given = FirResults.open(self.fir, data.digest)
            # A folder the user handed in is checked whole here, so a damaged file stops the
            # batch before it starts rather than failing every task.
            for name in ("irfs.npz", "nonparametric.npz"):
                given.file(name)
        else:
            given = fir_results(path, digest=data.digest, progress=progress)
        return DataProducts(dataset=data.digest, path=str(path),
                            fir=str(given.folder.resolve()), fir_identity=given.identity,
                            dataset_basis=data.basis, dataset_fingerprint=data.fingerprint,
                            fir_fingerprint=given.fingerprint)

    def identity(self) -> DataProducts:
        """What the data are, as far as this machine can tell without computing anything.

        For the resume check where the workers prepare their own data (a remote scheduler):
        no dataset is generated and no FIR step run here.

        Returns
        -------
        DataProducts
            The dataset's identity and fingerprint; the FIR results' identity and
            fingerprint for a given :attr:`fir` folder, "" and None when they come from the
            cache (keyed by the dataset identity, the settings and the code identity, all
            compared on resume).

        Raises
        ------
        BikeoptInputError
            If the dataset (or the ``fir`` folder) cannot be read on this machine.
        """
        path = dataset_path(self.dataset, generate=False)
        data = dataset_identity(path)
        fir = FirResults.open(self.fir) if self.fir is not None else None
        return DataProducts(dataset=data.digest, path=str(path),
                            fir=str(fir.folder.resolve()) if fir is not None else "",
                            fir_identity=fir.identity if fir is not None else "",
                            dataset_basis=data.basis, dataset_fingerprint=data.fingerprint,
                            fir_fingerprint=fir.fingerprint if fir is not None else None)

    def load(self, speed: float, channels, products: DataProducts | None = None,
             rate: float = 200.0) -> tuple[list[FitRun], dict]:
        """The runs at ``speed`` with their targets for ``channels``, at ``rate``.

        Parameters
        ----------
        speed : float
            [m/s].
        channels : sequence of str
            Signals to load as targets (fitted or only reported).
        products : DataProducts, optional
            From :meth:`prepare` (prepared now if not given).
        rate : float
            Sample rate of the fit [Hz].

        Returns
        -------
        runs : list of FitRun
        info : dict
            Rider, run ids, dataset identity and sample rate (the result's provenance).
        """
        products = products or self.prepare()
        fir = FirResults.open(products.fir, products.dataset)
        if products.fir_identity and fir.identity != products.fir_identity:
            raise BikeoptInputError("fir", products.fir, "the FIR results prepared for this "
                                    "fit (its fir.json changed after the data were prepared: "
                                    "computed again meanwhile with other settings?)")
        rider, chosen = self._choose(fir.summary, speed)
        runs = [self._fit_run(fir, products, r, channels, rate) for r in chosen]
        info = {"dataset": self.dataset, "dataset_identity": products.dataset,
                "path": portable_path(products.path), "rider": rider,
                "runs": [r.run_id for r in runs], "sample_rate": float(rate),
                "source": self.source, "subset": self.subset, "condition": self.condition}
        return runs, info

    def measured(self, run_id: str, channels, products: DataProducts,
                 rate: float = 200.0) -> dict:
        """One run's measured signals resampled to ``rate`` (figures, measured-signal fits).

        Parameters
        ----------
        run_id : str
        channels : sequence of str
        products : DataProducts
        rate : float
            [Hz].

        Returns
        -------
        dict of str -> ndarray, shape (N,)
        """
        run = recorded_run(products, run_id)
        if run.sample_rate != rate:
            run = resample_run(run, rate)
        return {c: np.asarray(run[c]) for c in ("w", *channels) if c in run.signals}

    def _choose(self, summary: dict, speed: float) -> tuple[str, list[dict]]:
        """The rider (the median rider resolved) and its runs at ``speed``."""
        runs = summary["runs"]
        rider = self.rider
        if rider == "median":
            group = next((g for g in summary["groups"] if g["subset"] == self.subset
                          and g["condition"] == self.condition), None)
            if group is None:
                mine = [r for r in runs if r["subset"] == self.subset
                        and r["condition"] == self.condition]
                if mine and all(r["excluded"] for r in mine):
                    listed = ", ".join(f"{r['run_id']} ({_vafs(r)})" for r in mine[:12])
                    raise BikeoptInputError(
                        "data", f"{self.subset}/{self.condition}", "runs that pass the FIR VAF "
                        f"threshold: every one of its {len(mine)} runs was excluded: {listed}"
                        + (" ..." if len(mine) > 12 else ""))
                present = sorted({f"{r['subset']}/{r['condition']}" for r in runs})
                raise BikeoptInputError("data", f"{self.subset}/{self.condition}",
                                        f"a subset/condition of the dataset: {present}")
            rider = group["median_rider"]
        else:
            riders = sorted({r["rider"] for r in runs})
            if rider not in riders:
                raise BikeoptInputError("rider", rider, f"a rider of the dataset: {riders}")
        own = self.rider != "median"
        chosen = [r for r in runs if r["rider"] == rider and (own or r["subset"] == self.subset)
                  and r["condition"] == self.condition and abs(r["speed"] - speed) < SPEED_MATCH]
        if not chosen:
            speeds = sorted({r["speed"] for r in runs if r["rider"] == rider
                             and r["condition"] == self.condition})
            raise BikeoptInputError("speed", speed, f"a speed of rider {rider} in the "
                                    f"{self.condition} data: {speeds}")
        # The FIR exclusion rule (2.3.5) keeps poorly fitted runs out of the mean and median
        # rider; a rider fitted to its own IRFs (chapter 4) keeps its runs.
        usable = ([r for r in chosen if not r["excluded"]]
                  if self.source == "nonparametric" and self.rider == "median" else chosen)
        if not usable:
            raise BikeoptInputError("runs", [r["run_id"] for r in chosen], "at least one run "
                                    "that passed the FIR VAF threshold: "
                                    + ", ".join(f"{r['run_id']} ({_vafs(r)})" for r in chosen))
        return rider, usable

    def _fit_run(self, fir, products, entry, channels, rate) -> FitRun:
        raise NotImplementedError


def _vafs(run: dict) -> str:
    # An all-zero output has no VAF (0/0); say so rather than leave the run unexplained.
    return ", ".join(f"VAF_{k} {v:.1f} %" if v is not None else f"VAF_{k} undefined"
                     for k, v in run["fit_vaf_percent"].items())


def recorded_run(products: DataProducts, run_id: str):
    """One run of the prepared dataset, read and validated on its own.

    Parameters
    ----------
    products : DataProducts
    run_id : str

    Returns
    -------
    Run
        At the recording rate.
    """
    folder = Path(products.path)
    manifest = read_manifest(folder)
    entry = next((e for e in manifest.runs if e.run_id == run_id), None)
    if entry is None:
        raise BikeoptInputError("run_id", run_id, f"a run of {folder}")
    return load_run(folder, entry, manifest.sample_rate)


@dataclass(frozen=True)
class NonparametricOutputs(Experiment):
    """The thesis's targets: IRF outputs (median rider's, or a rider's own) at the fit rate.

    Attributes
    ----------
    dataset, subset, condition, rider, fir
        As for :class:`Experiment`.
    """

    SOURCE: ClassVar[str] = "nonparametric"

    def _fit_run(self, fir, products, entry, channels, rate) -> FitRun:
        run_id = entry["run_id"]
        if self.rider == "median":
            np_rate, _, outputs = fir.nonparametric()
            if run_id not in outputs:
                raise BikeoptInputError("run", run_id, "a run with non-parametric outputs in "
                                        f"{fir.folder}")
            if abs(np_rate - rate) > 1e-9 * rate:
                raise BikeoptInputError("non-parametric rate", np_rate, f"{rate:g} Hz (the "
                                        "fit's rate)", str(fir.folder))
            data = outputs[run_id]
        else:
            run = recorded_run(products, run_id)
            outs = nonparametric_output(fir.filtered_irfs(run_id), run["w"], run.sample_rate)
            data = resample_columns({"w": run["w"], **outs}, run.sample_rate, rate)
        return FitRun(run_id, np.asarray(data["w"]),
                      {c: np.asarray(data[c]) for c in channels if c in data})


@dataclass(frozen=True)
class MeasuredSignals(Experiment):
    """The measured signals of the same runs, resampled to the fit's rate.

    Attributes
    ----------
    dataset, subset, condition, rider, fir
        As for :class:`Experiment`.
    """

    SOURCE: ClassVar[str] = "measured"

    def _fit_run(self, fir, products, entry, channels, rate) -> FitRun:
        data = self.measured(entry["run_id"], channels, products, rate)
        return FitRun(entry["run_id"], data["w"], {c: data[c] for c in channels if c in data})


EXPERIMENTS = {"nonparametric": NonparametricOutputs, "measured": MeasuredSignals}
"""Experiment classes by source name (for :func:`experiment_from_dict`)."""


def experiment_from_dict(data: dict):
    """The inverse of ``to_dict`` (in-memory runs come back without their arrays).

    Parameters
    ----------
    data : dict

    Returns
    -------
    Experiment or GivenRuns
    """
    data = dict(data)
    source = data.pop("source")
    if source == "given":
        return GivenRuns(runs=(), label=data.get("label", "given runs"),
                         source=data.get("targets", "simulated"),
                         recorded=data.get("fingerprint"))
    if source not in EXPERIMENTS:
        raise BikeoptInputError("data source", source, f"one of {sorted(EXPERIMENTS)} or "
                                "'given'")
    return EXPERIMENTS[source](**data)
