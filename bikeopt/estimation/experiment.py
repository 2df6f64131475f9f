"""The data of a gray-box fit, as objects: which runs, which signals, prepared once.

An *experiment* is what a problem is fitted to, apart from the estimator (parmest's ``Experiment``):

- :class:`NonparametricOutputs`: thesis 3.2 steps 1-4. Every run's FIRs, filtered at 10 Hz;
  the IRFs of a subset's median rider (``rider="median"``) or of a named rider (chapter 4's
  individual fits), convolved with each of that rider's runs' measured disturbance.
- :class:`MeasuredSignals`: the measured signals of the same runs, resampled to the fit's rate.
- :class:`GivenRuns`: runs already in memory (simulations, tests, bootstrap replicates).

Preparing (:meth:`Experiment.prepare`) locates the dataset, digests its content and obtains its
FIR results (from the cache, :func:`bikeopt.nonparametric.fir_results`, or a ``bikeopt fir``
folder); the :class:`DataProducts` travel with a batch's tasks: a worker reads only what it needs.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np

from bikeopt.data.default import default_dataset_path
from bikeopt.data.format import CONDITIONS, SUBSETS
from bikeopt.data.identity import dataset_digest
from bikeopt.data.loader import load_run
from bikeopt.data.manifest import read_manifest
from bikeopt.data.resample import resample_columns, resample_run
from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.cost import FitRun
from bikeopt.estimation.given import GivenRuns
from bikeopt.nonparametric import FirResults, fir_results, nonparametric_output

SPEED_MATCH = 0.05
"""Largest difference [m/s] between a run's nominal speed and the problem's speed."""


@dataclass(frozen=True)
class DataProducts:
    """Where an experiment's data lives once prepared.

    Attributes
    ----------
    dataset : str
        Content digest of the dataset (:func:`bikeopt.data.identity.dataset_digest`).
    path : str
        Dataset folder.
    fir : str
        Folder of its FIR results (cache product or ``bikeopt fir`` output), absolute.
    fir_digest : str
        :attr:`FirResults.digest` of those results ("" when not known); a worker refuses
        results that changed since.
    """

    dataset: str
    path: str
    fir: str
    fir_digest: str = ""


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
        """Locate the dataset, digest its content and obtain its FIR results.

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
        digest = dataset_digest(path)
        if self.fir is not None:
            given = FirResults.open(self.fir, digest)
            # A folder the user handed in is checked whole here, so a damaged file stops the
            # batch before it starts rather than failing every task.
            for name in ("irfs.npz", "nonparametric.npz"):
                given.file(name)
        else:
            given = fir_results(path, digest=digest, progress=progress)
        return DataProducts(dataset=digest, path=str(path), fir=str(given.folder.resolve()),
                            fir_digest=given.digest)

    def identity(self) -> tuple[str, str]:
        """The dataset's content digest and the given FIR results' digest, computing nothing.

        For the resume check where the workers prepare their own data (a remote scheduler):
        no dataset is generated and no FIR step run here.

        Returns
        -------
        dataset_digest : str
        fir_digest : str
            :attr:`FirResults.digest` of :attr:`fir`; "" when the FIR results come from the
            cache (keyed by the dataset digest, the settings and the code identity, all
            compared on resume).

        Raises
        ------
        BikeoptInputError
            If the dataset (or the ``fir`` folder) cannot be read on this machine.
        """
        path = dataset_path(self.dataset, generate=False)
        digest = dataset_digest(path)
        fir = FirResults.open(self.fir).digest if self.fir is not None else ""
        return digest, fir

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
            Rider, run ids, dataset digest and sample rate (the result's provenance).
        """
        products = products or self.prepare()
        fir = FirResults.open(products.fir, products.dataset)
        if products.fir_digest and fir.digest != products.fir_digest:
            raise BikeoptInputError("fir", products.fir, "the FIR results prepared for this "
                                    "fit (its fir.json changed after the data were prepared: "
                                    "computed again meanwhile?)")
        rider, chosen = self._choose(fir.summary, speed)
        runs = [self._fit_run(fir, products, r, channels, rate) for r in chosen]
        info = {"dataset": self.dataset, "dataset_digest": products.dataset,
                "path": products.path, "rider": rider,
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
                         source=data.get("targets", "simulated"), recorded=data.get("digest", ""))
    if source not in EXPERIMENTS:
        raise BikeoptInputError("data source", source, f"one of {sorted(EXPERIMENTS)} or "
                                "'given'")
    return EXPERIMENTS[source](**data)
