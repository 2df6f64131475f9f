"""A fit's data pipeline replayed on records simulated from gains (bias correction, bootstrap).

For a problem fitted to a dataset, :class:`Replay` holds the runs' recorded perturbations and
the pipeline's settings, and turns gains into what the estimator would have seen had the data
come from the problem's own model at those gains:

1. the loop (the problem's plant, rider and neuromuscular filter) is simulated at 5 ms from
   rest, driven by the step mean of each run's recorded ``w`` (the input the fit assumed), with
   an optional remnant;
2. the record is rebuilt at the recording rate between the steps (exact zero-order hold,
   :func:`bikeopt.data.recording.record`), with optional white sensor noise; its ``w`` column
   is the run's own record (noise included, as the pipeline saw it);
3. the experiment's pipeline runs on it: for :class:`MeasuredSignals` the resampling to the
   fit's rate; for :class:`NonparametricOutputs` the FIR identification of every run with the
   dataset's FIR settings (3.08 s, 10 Hz low-pass), the IRFs convolved with the run's ``w``,
   then the resampling;
4. the problem's cost on those targets is minimised by IPOPT from a given point.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from bikeopt.data.format import SIGNALS, Run
from bikeopt.data.recording import DT, record
from bikeopt.data.resample import resample_columns, step_mean
from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.cost import FitRun, GrayBoxCost
from bikeopt.estimation.experiment import (
    DataProducts,
    Experiment,
    NonparametricOutputs,
    recorded_run,
)
from bikeopt.estimation.multistart import bounds, run_start
from bikeopt.nonparametric import FirResults, FirSettings, identify_run, nonparametric_output


@dataclass(frozen=True, eq=False)
class Replay:
    """The pipeline of one problem's fit, ready to replay.

    Attributes
    ----------
    problem : IdentificationProblem
    run_ids : tuple of str
        The fitted runs, in the cost's order.
    w : tuple of ndarray
        Each run's recorded perturbation at :attr:`rate` [N or N m].
    rate : float
        Recording rate [Hz], a whole multiple of the 200 Hz loop rate.
    fir : FirSettings
        The FIR settings of the non-parametric step (used for non-parametric targets).
    channels : tuple of str
        Target channels of the cost.
    """

    problem: object
    run_ids: tuple
    w: tuple
    rate: float
    fir: FirSettings
    channels: tuple

    @classmethod
    def of(cls, problem, cost: GrayBoxCost, products: DataProducts) -> Replay:
        """The replay of ``problem``'s fit on ``cost``'s runs of the prepared data.

        Parameters
        ----------
        problem : IdentificationProblem
            With an :class:`Experiment` as data.
        cost : GrayBoxCost
            Its cost (gives the runs and channels).
        products : DataProducts

        Returns
        -------
        Replay
        """
        if not isinstance(problem.data, Experiment) or products is None:
            raise BikeoptInputError("data", type(problem.data).__name__, "a dataset's runs "
                                    "(a replay needs their recorded perturbation)",
                                    problem.name)
        runs = [recorded_run(products, r.run_id) for r in cost.runs]
        rate = runs[0].sample_rate
        up = rate * DT
        if abs(up - round(up)) > 1e-9:
            raise BikeoptInputError("sample rate", rate, "a whole multiple of 200 Hz",
                                    problem.name)
        summary = FirResults.open(products.fir, products.dataset).summary
        channels = tuple(sorted({t.channel for t in cost.terms if t.kind == "fit"}))
        # Each output's FIR is a least-squares problem of its own: the fitted ones suffice.
        fir = replace(FirSettings(**summary["settings"]), outputs=channels,
                      exclusion_outputs=())
        return cls(problem=problem, run_ids=tuple(r.run_id for r in runs),
                   w=tuple(np.asarray(r["w"]) for r in runs), rate=rate, fir=fir,
                   channels=channels)

    @property
    def up(self) -> int:
        """Record samples per loop step."""
        return int(round(self.rate * DT))

    def records(self, theta, remnant_std: float = 0.0, sensor_std=None, rng=None) -> list:
        """Records of every run simulated at the free gains ``theta``.

        Parameters
        ----------
        theta : array_like, shape (p,)
            Free gains (the problem's rider model's free gains, in order).
        remnant_std : float
            White remnant on the neural command per 5 ms step [N m].
        sensor_std : dict, optional
            Channel -> standard deviation of white noise added at the recording rate (``w``:
            to the perturbation's record, not to the input that drove the loop).
        rng : numpy.random.Generator, optional
            Needed when there is noise.

        Returns
        -------
        list of dict
            Per run: channel -> ndarray at :attr:`rate`.
        """
        loop = self.problem.loop()
        gains = dict(self.problem.rider.fixed_gains)
        gains.update(zip(self.problem.rider.free_gains, map(float, theta), strict=True))
        out = []
        for w_record in self.w:
            w5 = step_mean(w_record, self.rate, 1.0 / DT)
            remnant = (remnant_std * rng.standard_normal(w5.size) if remnant_std
                       else np.zeros(w5.size))
            columns = record(loop, gains, w5, remnant, self.up)
            n = min(w_record.size, columns["w"].size)
            columns = {k: v[:n] for k, v in columns.items()}
            columns["w"] = w_record[:n]
            # Noise on "w" goes on its record only: the loop was driven by the recorded input,
            # so the pipeline sees an input with noise on it, as on real data.
            for name, std in (sensor_std or {}).items():
                if std:
                    columns[name] = columns[name] + std * rng.standard_normal(n)
            out.append(columns)
        return out

    def targets(self, records) -> list[FitRun]:
        """The experiment's pipeline on ``records``: the fit's runs and targets.

        Parameters
        ----------
        records : list of dict
            From :meth:`records`.

        Returns
        -------
        list of FitRun
        """
        rate_out = 1.0 / self.problem.dt
        runs = []
        for run_id, columns in zip(self.run_ids, records, strict=True):
            if isinstance(self.problem.data, NonparametricOutputs):
                n = columns["w"].size
                kind = "lateral" if self.problem.plant.has_heading else "steering"
                run = Run(run_id=run_id, rider="replay", speed=self.problem.speed,
                          condition="haptics-on", perturbation=kind, subset="train",
                          sample_rate=self.rate, time=np.arange(n) / self.rate,
                          signals={s: columns.get(s, np.zeros(n)) for s in SIGNALS})
                fir = identify_run(run, self.fir)
                columns = {"w": columns["w"],
                           **nonparametric_output({c: fir.filtered[c] for c in self.channels},
                                                  columns["w"], self.rate)}
            low = resample_columns({c: columns[c] for c in ("w", *self.channels)}, self.rate,
                                   rate_out)
            runs.append(FitRun(run_id, low["w"], {c: low[c] for c in self.channels}))
        return runs

    def cost(self, records) -> GrayBoxCost:
        """The problem's cost on the replayed targets.

        Parameters
        ----------
        records : list of dict

        Returns
        -------
        GrayBoxCost
        """
        loop = self.problem.loop()
        return GrayBoxCost(loop, self.targets(records), self.problem.cost,
                           loop.rider.free_gains)

    def refit(self, records, x0, ipopt_options=None):
        """Minimise the replayed cost by one IPOPT solve from ``x0``.

        Parameters
        ----------
        records : list of dict
        x0 : array_like, shape (p,)
        ipopt_options : dict, optional

        Returns
        -------
        StartRecord
        """
        cost = self.cost(records)
        lower, upper = bounds(cost)
        return run_start(cost, 0, np.clip(x0, lower, upper), lower, upper, ipopt_options)

    def newton(self, records, x0, fixed=None, steps: int = 6, rtol: float = 1e-10,
               bounded: bool = True):
        """Minimise the replayed cost by Newton steps from a nearby ``x0``.

        For replays close to the fitted data (bias correction) a few exact Newton steps reach
        the minimum that IPOPT would, at a fraction of its cost. Gains in ``fixed`` (at a
        bound) stay where they are; a step that does not lower the cost is halved.

        Parameters
        ----------
        records : list of dict
        x0 : array_like, shape (p,)
        fixed : array_like of bool, shape (p,), optional
        steps : int
            Newton steps at most.
        rtol : float
            Stop when a step is below ``rtol * max(|x|, 1)``.
        bounded : bool
            Keep the steps inside the gains' bounds. Without, the free gains follow the cost's
            local minimum wherever it is: the smooth map a bias correction inverts (its
            solution maps onto the interior estimate, so the bounds do not matter there).

        Returns
        -------
        x : ndarray, shape (p,) or None
            The iterate where a step fell below ``rtol`` or, failing that, after ``steps``
            steps (not checked further: started at the estimate, the replays' minima are a few
            steps away); None when no step lowered the cost or the loop diverged.
        cost : GrayBoxCost
            The replayed cost.
        """
        cost = self.cost(records)
        lower, upper = bounds(cost) if bounded else (-np.inf, np.inf)
        x = np.clip(np.asarray(x0, dtype=float), lower, upper)
        free = ~np.asarray(fixed, dtype=bool) if fixed is not None else np.ones(x.size, bool)
        value = cost.value(x)
        for _ in range(steps):
            g, H = cost.gradient(x)[free], cost.hessian(x)[np.ix_(free, free)]
            if not (np.isfinite(value) and np.all(np.isfinite(H))):
                return None, cost
            delta = np.zeros(x.size)
            delta[free] = -np.linalg.solve(H, g)
            if np.max(np.abs(delta) / np.maximum(np.abs(x), 1.0)) < rtol:
                break  # at the minimum already: a step this small cannot lower the cost
            for _ in range(20):
                trial = np.clip(x + delta, lower, upper)
                new = cost.value(trial)
                # Rounding of a cost near its minimum is forgiven (1e-12 relative).
                if np.isfinite(new) and new <= value * (1.0 + 1e-12):
                    break
                delta /= 2.0
            else:
                return None, cost
            moved = np.max(np.abs(trial - x) / np.maximum(np.abs(x), 1.0))
            x, value = trial, new
            if moved < rtol:
                break
        return x, cost
