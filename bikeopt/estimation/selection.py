"""Model selection: rank rider models fitted to the same runs by an honest likelihood.

Evidence per model (docs/model_selection.md):

- ``p``, the free parameters (every name in :attr:`FitResult.estimates`: gains, and delays or
  neuromuscular parameters when a fit estimates them);
- AIC, AICc and BIC of the Gaussian likelihood of the output errors counted by their effective
  number of samples (:mod:`bikeopt.estimation.evidence`): ``n_eff = N / c`` with ``c`` the
  information inflation of the scores (``neff="scores"``, default), or per channel Bartlett's
  ``N gamma_0 / Omega`` of the residuals (``neff="residuals"``). The scale of the best-fitting
  model (the one with the highest white likelihood) is applied to every model: a scale that
  differed between models would make their differences depend on the units of the signals;
- cross-validation over runs (:mod:`bikeopt.estimation.crossval`): held-out ``V_N``, mean and
  standard error over the folds.

Models are ranked by the criterion (BIC by default). A model *ties* with the best when the
evidence cannot tell them apart: ``tie_rule="ic"``: its criterion is within ``tie_threshold``
of the best's (2: Kass & Raftery 1995's "not worth more than a bare mention"); ``"cv"``: its
held-out score exceeds the best's by at most one standard error of the fold-wise difference;
``"either"`` (default): by either of the two.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np

from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.crossval import cross_validate, paired, run_folds
from bikeopt.estimation.evidence import BANDWIDTHS, criteria, evidence_of, inflation
from bikeopt.estimation.fit import fit
from bikeopt.estimation.given import GivenRuns, runs_fingerprint
from bikeopt.estimation.problem import IdentificationProblem
from bikeopt.estimation.result import FitResult, clean, versions
from bikeopt.estimation.settings import FitSettings
from bikeopt.io import write_json

CRITERIA = ("bic", "aic", "aicc")
NEFF_METHODS = ("scores", "residuals")
TIE_RULES = ("either", "ic", "cv")


@dataclass(frozen=True)
class SelectionSettings:
    """How models are compared.

    Attributes
    ----------
    criterion : {"bic", "aic", "aicc"}
        The information criterion that ranks.
    tie_rule : {"either", "ic", "cv"}
        When a model ties with the best (module docstring).
    tie_threshold : float
        Largest criterion difference of a tie.
    folds : int or None
        Cross-validation folds over runs; None: leave one run out; 0: no cross-validation.
    seed : int
        Seed of the folds and of the folds' extra starts.
    cv_starts : int
        Extra seeded starts per fold besides the warm start.
    kernel : {"bartlett", "parzen", "qs"}
        Kernel of the residuals' long-run variance.
    bandwidth : {"plateau", "andrews", "newey-west"} or float
        Its bandwidth rule (:func:`bikeopt.estimation.evidence.long_run`) or bandwidth
        [samples].
    neff : {"scores", "residuals"}
        How the effective number of samples is found (module docstring).
    """

    criterion: str = "bic"
    tie_rule: str = "either"
    tie_threshold: float = 2.0
    folds: int | None = None
    seed: int = 0
    cv_starts: int = 0
    kernel: str = "qs"
    bandwidth: object = "plateau"
    neff: str = "scores"

    def __post_init__(self):
        where = "selection settings"
        bw = self.bandwidth
        if not (bw in BANDWIDTHS if isinstance(bw, str) else
                isinstance(bw, (int, float)) and not isinstance(bw, bool) and bw >= 0):
            raise BikeoptInputError("bandwidth", bw, f"one of {BANDWIDTHS} or a number of "
                                    "samples >= 0", where)
        if self.neff not in NEFF_METHODS:
            raise BikeoptInputError("neff", self.neff, f"one of {NEFF_METHODS}", where)
        if self.criterion not in CRITERIA:
            raise BikeoptInputError("criterion", self.criterion, f"one of {CRITERIA}", where)
        if self.tie_rule not in TIE_RULES:
            raise BikeoptInputError("tie rule", self.tie_rule, f"one of {TIE_RULES}", where)
        if not (isinstance(self.tie_threshold, (int, float)) and self.tie_threshold >= 0):
            raise BikeoptInputError("tie threshold", self.tie_threshold, "a number >= 0", where)
        for name in ("seed", "cv_starts"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise BikeoptInputError(name, v, "a whole number >= 0", where)
        if self.folds is not None and (isinstance(self.folds, bool)
                                       or not isinstance(self.folds, int) or self.folds < 0
                                       or self.folds == 1):
            raise BikeoptInputError("folds", self.folds, "None (leave one run out), 0 (no "
                                    "cross-validation) or a whole number >= 2", where)
        if self.tie_rule == "cv" and self.folds == 0:
            raise BikeoptInputError("tie rule", "cv", "cross-validation (folds != 0)", where)

    def to_dict(self) -> dict:
        """The fields, JSON-ready."""
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass(frozen=True)
class SelectionResult:
    """The ranking of models fitted to the same runs, with the evidence behind it.

    Attributes
    ----------
    models : tuple of dict
        Per model, best first: label, model, problem, p, parameters, cost, vaf, channels,
        n_eff (its own residuals'), loglik, aic, aicc, bic (common scale), delta, cv, tie, rank.
    ranking : tuple of str
        Labels, best first.
    tie : tuple of str
        The best and every model tied with it.
    reference : str
        The model whose residuals set the effective-sample ratios.
    ratios : dict
        Channel -> ``n_eff / N`` used for every model.
    data : dict
        Run ids, samples and fingerprint (:func:`bikeopt.estimation.given.runs_fingerprint`)
        of the common data.
    settings : SelectionSettings
    problems : tuple of dict
        Every model's problem (:meth:`IdentificationProblem.to_dict`).
    provenance : dict
        Versions and seeds.
    statements : tuple of str
        The conclusion in words (which models the data cannot tell apart).
    """

    models: tuple
    ranking: tuple
    tie: tuple
    reference: str
    ratios: dict
    data: dict
    settings: SelectionSettings
    problems: tuple
    provenance: dict = field(default_factory=dict)
    statements: tuple = ()

    @property
    def best(self) -> str:
        """The label ranked first."""
        return self.ranking[0]

    def to_dict(self) -> dict:
        """Every field, JSON-ready."""
        data = {k: getattr(self, k) for k in self.__dataclass_fields__}
        data["settings"] = self.settings.to_dict()
        return clean(data)

    def save(self, path, overwrite: bool | None = None):
        """Write the result as JSON, atomically.

        Parameters
        ----------
        path : str or Path
        overwrite : bool, optional
            As for :func:`bikeopt.io.write_json`.

        Returns
        -------
        Path
        """
        return write_json(path, self.to_dict(), overwrite=overwrite)

    def lines(self) -> list[str]:
        """The ranking table and the statements, for the terminal."""
        c = self.settings.criterion.upper()
        out = [f"{'rank':>4}  {'model':<16}{'p':>3}{'cost':>12}{'VAF d/psi %':>14}"
               f"{'n_eff':>9}{'AIC':>11}{'AICc':>11}{'BIC':>11}{'d' + c:>8}"
               f"{'CV mean +- se':>22}  tie"]
        for m in self.models:
            cv = m["cv"]
            cvtext = (f"{cv['mean']:.4g} +- {cv['se']:.2g}" if cv else "-")
            vaf = f"{m['vaf'].get('delta', np.nan):.1f}/{m['vaf'].get('psi', np.nan):.1f}"
            out.append(f"{m['rank']:>4}  {m['label']:<16}{m['p']:>3}{m['cost']:>12.5g}"
                       f"{vaf:>14}{m['n_eff']:>9.0f}{m['aic']:>11.1f}{m['aicc']:>11.1f}"
                       f"{m['bic']:>11.1f}{m['delta']:>8.1f}{cvtext:>22}  "
                       + ("yes" if m["tie"] else "no"))
        ref = ", ".join(f"{k} {v:.3g}" for k, v in self.ratios.items())
        how = ("scores" if self.settings.neff == "scores" else "residuals")
        out.append(f"effective samples ({how} of {self.reference}, applied to every model): "
                   f"n_eff / N = {ref}; {self.models[0]['n_eff_common']:.0f} effective of "
                   f"{self.data['samples'] * len(self.ratios)} residual samples")
        return out + list(self.statements)


def _data_key(cost) -> tuple:
    """What must agree for a comparison: runs, fitted signals, terms and time step."""
    h = hashlib.sha256()
    for r in cost.runs:
        h.update(r.run_id.encode())
        for name in ("w", *sorted(r.targets)):
            h.update(name.encode())
            h.update(np.ascontiguousarray(r.w if name == "w" else r.targets[name],
                                          dtype=float).tobytes())
    terms = tuple((t.channel, t.kind, t.weight, t.scale) for t in cost.terms)
    return h.hexdigest(), terms, cost.loop.dt


def _labels(problems) -> list[str]:
    kinds = [p.model for p in problems]
    labels = kinds if len(set(kinds)) == len(kinds) else [p.name for p in problems]
    if len(set(labels)) != len(labels):
        raise BikeoptInputError("models", labels, "models with distinct names")
    return labels


def _cost_of(result: FitResult):
    data = result.problem.data
    if isinstance(data, GivenRuns) and not data.runs:
        raise BikeoptInputError("data", result.problem.name, "runs in memory (a result read "
                                "back from JSON keeps only the fingerprint of given runs: fit its "
                                "problem again)")
    return result.problem.build()[0]


def _fits(candidates, fit_settings):
    out = []
    for i, c in enumerate(candidates):
        if isinstance(c, IdentificationProblem):
            c = fit(c, fit_settings or FitSettings())
        if not isinstance(c, FitResult):
            raise BikeoptInputError(f"candidates[{i}]", type(c).__name__, "a FitResult or an "
                                    "IdentificationProblem")
        if not c.succeeded:
            raise BikeoptInputError("fit", c.problem.name, "a fit with a converged start (none "
                                    "of its starts converged)")
        out.append(c)
    return out


def select(candidates, settings: SelectionSettings | None = None,
           fit_settings: FitSettings | None = None, costs=None) -> SelectionResult:
    """Rank models fitted to the same runs (docstring of the module).

    Parameters
    ----------
    candidates : sequence of FitResult or IdentificationProblem
        At least two; problems are fitted with ``fit_settings`` first.
    settings : SelectionSettings, optional
    fit_settings : FitSettings, optional
        For the problems among ``candidates`` (default ``FitSettings()``).
    costs : sequence of GrayBoxCost, optional
        The candidates' costs if already built (saves loading the data again).

    Returns
    -------
    SelectionResult
    """
    settings = settings or SelectionSettings()
    candidates = list(candidates)
    if len(candidates) < 2:
        raise BikeoptInputError("models", len(candidates), "at least two models to compare")
    results = _fits(candidates, fit_settings)
    costs = list(costs) if costs is not None else [_cost_of(r) for r in results]
    labels = _labels([r.problem for r in results])
    keys = [_data_key(c) for c in costs]
    for label, key in zip(labels, keys, strict=True):
        if key != keys[0]:
            what = ("runs and signals" if key[0] != keys[0][0] else
                    "cost terms" if key[1] != keys[0][1] else "time step")
            raise BikeoptInputError("data", label, f"the same {what} as {labels[0]} (models are "
                                    "compared on the same runs)")
    thetas = [np.array([r.estimates[g] for g in c.free]) for r, c in zip(results, costs,
                                                                          strict=True)]
    evidence = [evidence_of(c, th, settings.kernel, settings.bandwidth)
                for c, th in zip(costs, thetas, strict=True)]
    white = [sum(ch.loglik_white for ch in ev) for ev in evidence]
    ref = int(np.argmax(white))
    if settings.neff == "scores":
        infl = [inflation(c, th, ev, settings.kernel, settings.bandwidth)
                for c, th, ev in zip(costs, thetas, evidence, strict=True)]
        own = [sum(ch.n for ch in ev) / c for ev, (c, _) in zip(evidence, infl, strict=True)]
        ratios = {ch.channel: 1.0 / infl[ref][0] for ch in evidence[ref]}
    else:
        infl = [(float("nan"), np.array([]))] * len(costs)
        own = [sum(ch.n_eff for ch in ev) for ev in evidence]
        ratios = {ch.channel: ch.n_eff / ch.n for ch in evidence[ref]}
    n_runs = len(costs[0].runs)
    folds = None
    if settings.folds != 0 and n_runs >= 2:
        folds = run_folds(n_runs, settings.folds, settings.seed)
    elif settings.tie_rule == "cv":
        raise BikeoptInputError("runs", n_runs, "at least 2 runs for the cv tie rule")
    cvs = [cross_validate(c, th, folds, settings.cv_starts, settings.seed,
                          dict(r.settings.ipopt) or None) if folds else None
           for r, c, th in zip(results, costs, thetas, strict=True)]
    rows = []
    for i, (r, ev) in enumerate(zip(results, evidence, strict=True)):
        p = len(r.estimates)
        rows.append({"label": labels[i], "model": r.problem.model, "problem": r.problem.name,
                     "p": p, "parameters": list(r.estimates), "estimates": dict(r.estimates),
                     "cost": r.cost, "vaf": dict(r.vaf),
                     "channels": [ch.to_dict() for ch in ev],
                     "n_eff": own[i], "inflation": infl[i][0],
                     "inflation_eigenvalues": list(infl[i][1]), "loglik_white": white[i],
                     **_scaled(criteria(ev, ratios, p)),
                     "cv": cvs[i].to_dict() if cvs[i] else None})
    return _rank(rows, cvs, labels, settings, results, costs, ref, ratios, folds)


def _scaled(values: dict) -> dict:
    return {"loglik": values["loglik"], "n_eff_common": values["n_eff"], "aic": values["aic"],
            "aicc": values["aicc"], "bic": values["bic"]}


def _rank(rows, cvs, labels, settings, results, costs, ref, ratios, folds) -> SelectionResult:
    crit = settings.criterion
    values = np.array([r[crit] for r in rows], dtype=float)
    if settings.tie_rule == "cv":
        means = np.array([cv.mean for cv in cvs])
        order = np.argsort(np.where(np.isfinite(means), means, np.inf), kind="stable")
    else:
        order = np.argsort(np.where(np.isfinite(values), values, np.inf), kind="stable")
    best = int(order[0])
    statements = []
    for i, row in enumerate(rows):
        row["delta"] = float(values[i] - values[best])
        tie_ic = bool(row["delta"] < settings.tie_threshold)
        tie_cv = None
        if cvs[i] is not None:
            d, se = paired(cvs[i], cvs[best])
            row["cv_difference"] = {"mean": d, "se": se}
            tie_cv = bool(i == best or (np.isfinite(d) and np.isfinite(se) and d <= se))
        row["tie_ic"], row["tie_cv"] = tie_ic, tie_cv
        rule = settings.tie_rule
        row["tie"] = bool(i == best or (tie_ic if rule == "ic" else tie_cv if rule == "cv"
                                        else tie_ic or bool(tie_cv)))
        if i != best and row["tie"]:
            why = []
            if tie_ic and rule != "cv":
                why.append(f"d{crit.upper()} {row['delta']:.2f} < {settings.tie_threshold:g}")
            if tie_cv and rule != "ic":
                why.append(f"held-out difference {d:.3g} within one standard error "
                           f"{se:.3g}")
            statements.append(f"{labels[i]} is statistically indistinguishable from "
                              f"{labels[best]} on these data (" + "; ".join(why) + ")")
    ranked = [rows[i] for i in order]
    for k, row in enumerate(ranked, 1):
        row["rank"] = k
    tie = tuple(r["label"] for r in ranked if r["tie"])
    if len(tie) == 1:
        statements.append(f"{labels[best]} is selected: every other model is worse by the "
                          f"{settings.tie_rule} rule")
    else:
        statements.append("tie: " + ", ".join(tie) + " (the data cannot tell them apart)")
    if cvs[best] is None:
        statements.append("no cross-validation: " + ("switched off" if settings.folds == 0
                                                     else "the data have one run"))
    else:
        cv_best = labels[int(np.nanargmin([cv.mean for cv in cvs]))]
        if cv_best != labels[best]:
            statements.append(f"note: cross-validation ranks {cv_best} first")
    runs = costs[0].runs
    data = {"runs": [r.run_id for r in runs], "samples": int(costs[0].n_samples),
            "fingerprint": runs_fingerprint(runs),
            "folds": [list(f) for f in folds or ()]}
    provenance = {"versions": versions(), "seed": settings.seed,
                  "fit_seeds": {lab: r.settings.seed for lab, r in zip(labels, results,
                                                                        strict=True)}}
    return SelectionResult(models=tuple(ranked), ranking=tuple(r["label"] for r in ranked),
                           tie=tie, reference=labels[ref], ratios=ratios, data=data,
                           settings=settings, problems=tuple(r.problem.to_dict()
                                                             for r in results),
                           provenance=provenance, statements=tuple(statements))
