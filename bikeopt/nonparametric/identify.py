"""FIR identification of every run of a dataset (thesis 2.3.4, 3.2 steps 1-2).

For each run and output: the least-squares causal IRF from the perturbation ``w`` (eq. 2.6,
:func:`~bikeopt.nonparametric.fir.fir_lstsq`, at the data's own rate), its zero-phase 10 Hz
low-pass (:func:`~bikeopt.nonparametric.filters.filter_irf`) and the VAF of the FIR fit: the
measured output against the FIR model output ``dt W h`` of the unfiltered IRF, variance form
(eq. 2.8), in percent. A run is excluded from the later steps when the fit VAF of any of the
``exclusion_outputs`` (steer and roll, the outputs chapter 2 identified) is below the threshold
(60 %, 2.3.5); the exclusion records which output and value.
"""

from __future__ import annotations

import types
from collections.abc import Mapping
from dataclasses import asdict, dataclass

import numpy as np

from bikeopt.errors import BikeoptInputError
from bikeopt.nonparametric.filters import CUTOFF, ORDER, filter_irf
from bikeopt.nonparametric.fir import DEFAULT_LENGTH, METHODS, fir_lstsq, fir_predict, n_taps
from bikeopt.nonparametric.metrics import VAF_FORMS, vaf

OUTPUTS = ("delta", "phi", "psi", "T_delta")
"""Default FIR outputs: steer, roll, heading and steer torque (3.2 step 1)."""
EXCLUSION_OUTPUTS = ("delta", "phi")
"""Outputs whose fit VAF decides exclusion (the outputs chapter 2 identified)."""
CHANNELS = ("phidot", "deltadot", "phi", "delta", "psi", "T_delta")
"""Signals a FIR may be identified for (the perturbation ``w`` is the input)."""


@dataclass(frozen=True)
class FirSettings:
    """How the runs are identified.

    Attributes
    ----------
    length : float
        IRF length T [s] (3.08, 2.3.4).
    outputs : tuple of str
        Signals to identify, from :data:`CHANNELS`.
    vaf_threshold : float
        Runs whose fit VAF [%] of any exclusion output is below this are excluded (60).
    exclusion_outputs : tuple of str
        Outputs checked against the threshold (a subset of ``outputs``).
    vaf_form : {"variance", "energy"}
        Form of the fit VAF (variance, eq. 2.8: offsets of the measurement do not count).
    cutoff : float
        Low-pass cut-off of the IRFs [Hz] (10, 3.2 step 2).
    order : int
        Butterworth design order of the low-pass (8, 2.3.4).
    method : {"pcg", "cholesky"}
        Least-squares solver (:func:`~bikeopt.nonparametric.fir.fir_lstsq`).
    """

    length: float = DEFAULT_LENGTH
    outputs: tuple = OUTPUTS
    vaf_threshold: float = 60.0
    exclusion_outputs: tuple = EXCLUSION_OUTPUTS
    vaf_form: str = "variance"
    cutoff: float = CUTOFF
    order: int = ORDER
    method: str = "pcg"

    def __post_init__(self):
        where = "FIR settings"
        object.__setattr__(self, "outputs", tuple(self.outputs))
        object.__setattr__(self, "exclusion_outputs", tuple(self.exclusion_outputs))
        if not (np.isfinite(self.length) and self.length > 0):
            raise BikeoptInputError("length", self.length, "an IRF length > 0 s", where)
        if not self.outputs or any(o not in CHANNELS for o in self.outputs) \
                or len(set(self.outputs)) != len(self.outputs):
            raise BikeoptInputError("outputs", self.outputs,
                                    f"distinct names from {list(CHANNELS)}", where)
        if any(o not in self.outputs for o in self.exclusion_outputs):
            raise BikeoptInputError("exclusion_outputs", self.exclusion_outputs,
                                    f"some of the identified outputs {list(self.outputs)}", where)
        if not (np.isfinite(self.vaf_threshold) and self.vaf_threshold <= 100):
            raise BikeoptInputError("vaf_threshold", self.vaf_threshold,
                                    "a VAF threshold <= 100 %", where)
        if self.vaf_form not in VAF_FORMS:
            raise BikeoptInputError("vaf_form", self.vaf_form, f"one of {list(VAF_FORMS)}",
                                    where)
        if self.method not in METHODS:
            raise BikeoptInputError("method", self.method, f"one of {list(METHODS)}", where)
        if not (np.isfinite(self.cutoff) and self.cutoff > 0):
            raise BikeoptInputError("cutoff", self.cutoff, "a cut-off > 0 Hz", where)

    def to_json(self) -> dict:
        """The settings as a JSON object (tuples as lists)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}


@dataclass(frozen=True)
class Exclusion:
    """Why a run was left out: an exclusion output fitted below the threshold.

    Attributes
    ----------
    run_id : str
    output : str
        The first exclusion output below the threshold.
    vaf : float
        Its fit VAF [%].
    threshold : float
        [%].
    """

    run_id: str
    output: str
    vaf: float
    threshold: float

    @property
    def reason(self) -> str:
        """The exclusion as a sentence, e.g. ``FIR fit VAF of phi = 41.2 % < 60 % threshold``."""
        return (f"FIR fit VAF of {self.output} = {self.vaf:.1f} % < {self.threshold:g} % "
                "threshold")


@dataclass(frozen=True, eq=False)
class RunFir:
    """The FIR model of one run.

    Attributes
    ----------
    run_id, rider, condition, subset : str
    speed : float
        Nominal speed [m/s].
    sample_rate : float
        [Hz]; the IRFs have one tap per sample.
    irf : Mapping[str, ndarray (T,)]
        Least-squares IRF per output [output unit / (w unit s)].
    filtered : Mapping[str, ndarray (T,)]
        The same, zero-phase low-pass filtered (the IRFs used downstream).
    fit_vaf : Mapping[str, float]
        VAF [%] of the FIR fit per output (form in the settings).
    method : str
        Solver used.
    iterations : int
        Conjugate-gradient iterations.
    exclusion : Exclusion or None
    """

    run_id: str
    rider: str
    speed: float
    condition: str
    subset: str
    sample_rate: float
    irf: Mapping
    filtered: Mapping
    fit_vaf: Mapping
    method: str
    iterations: int
    exclusion: Exclusion | None

    @property
    def excluded(self) -> bool:
        """Whether the run is left out (:attr:`exclusion` is set)."""
        return self.exclusion is not None

    @property
    def lags(self) -> np.ndarray:
        """Lags of the taps [s], shape (T,)."""
        taps = next(iter(self.irf.values())).shape[0]
        return np.arange(taps) / self.sample_rate


@dataclass(frozen=True, eq=False)
class FirSet:
    """FIR models of a dataset's runs.

    Attributes
    ----------
    kind : str
        Dataset kind.
    sample_rate : float
        [Hz].
    settings : FirSettings
    runs : tuple of RunFir
        Every run, in dataset order (excluded ones too, flagged).
    """

    kind: str
    sample_rate: float
    settings: FirSettings
    runs: tuple

    @property
    def included(self) -> tuple:
        """Runs that passed the VAF threshold."""
        return tuple(r for r in self.runs if not r.excluded)

    @property
    def exclusions(self) -> tuple:
        """:class:`Exclusion` of every excluded run."""
        return tuple(r.exclusion for r in self.runs if r.excluded)

    def run(self, run_id: str) -> RunFir:
        """The FIR model of run ``run_id``.

        Parameters
        ----------
        run_id : str
            Id of a run of the set.

        Returns
        -------
        RunFir

        Raises
        ------
        BikeoptInputError
            If no run has that id.
        """
        for r in self.runs:
            if r.run_id == run_id:
                return r
        raise BikeoptInputError("run_id", run_id, "a run of the FIR set", "FIR set")


def identify_run(run, settings: FirSettings = FirSettings()) -> RunFir:
    """The FIR model of one :class:`~bikeopt.data.Run`.

    Parameters
    ----------
    run : bikeopt.data.Run
    settings : FirSettings

    Returns
    -------
    RunFir
    """
    fs = run.sample_rate
    taps = n_taps(settings.length, fs)
    if taps > run.n_samples:
        raise BikeoptInputError("length", settings.length, f"an IRF no longer than the run "
                                f"({run.duration:g} s)", f"run {run.run_id!r}")
    w = run["w"]
    y = run.stack(settings.outputs)
    try:
        sol = fir_lstsq(w, y, taps, 1.0 / fs, method=settings.method)
    except BikeoptInputError as exc:
        raise BikeoptInputError(exc.field, exc.value, exc.expected,
                                f"run {run.run_id!r}") from None
    yhat = fir_predict(sol.irf, w, 1.0 / fs)
    filtered = filter_irf(sol.irf, fs, settings.cutoff, settings.order)
    fit = {o: vaf(y[:, j], yhat[:, j], settings.vaf_form)
           for j, o in enumerate(settings.outputs)}
    exclusion = None
    for o in settings.exclusion_outputs:
        if not fit[o] >= settings.vaf_threshold:  # NaN (a flat signal) is excluded too
            exclusion = Exclusion(run.run_id, o, fit[o], settings.vaf_threshold)
            break
    proxy = types.MappingProxyType
    return RunFir(run_id=run.run_id, rider=run.rider, speed=run.speed, condition=run.condition,
                  subset=run.subset, sample_rate=fs,
                  irf=proxy({o: sol.irf[:, j].copy() for j, o in enumerate(settings.outputs)}),
                  filtered=proxy({o: filtered[:, j].copy()
                                  for j, o in enumerate(settings.outputs)}),
                  fit_vaf=proxy(fit), method=sol.method, iterations=sol.iterations,
                  exclusion=exclusion)


def identify_runs(dataset, settings: FirSettings = FirSettings(), *, progress: bool = False
                  ) -> FirSet:
    """FIR models of every run of ``dataset`` (a :class:`~bikeopt.data.Dataset`).

    Parameters
    ----------
    dataset : bikeopt.data.Dataset
    settings : FirSettings
    progress : bool
        Show a tqdm progress bar over the runs (on stderr). The bar's line is always ended,
        also when a run fails, so an error message starts on a line of its own.

    Returns
    -------
    FirSet
    """
    if not dataset.runs:
        raise BikeoptInputError("runs", 0, "a dataset with at least one run", "FIR")
    results = []
    if progress:
        from tqdm import tqdm

        with tqdm(total=len(dataset.runs), desc="FIR", unit="run") as bar:
            for run in dataset.runs:
                results.append(identify_run(run, settings))
                bar.update()
    else:
        results = [identify_run(run, settings) for run in dataset.runs]
    return FirSet(kind=dataset.kind, sample_rate=dataset.sample_rate, settings=settings,
                  runs=tuple(results))
