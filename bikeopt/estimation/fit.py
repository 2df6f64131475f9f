"""Fit a problem: IPOPT multistart with exact derivatives, then CVs from the exact Hessian."""

from __future__ import annotations

import time
from dataclasses import asdict, replace

import numpy as np

from bikeopt.errors import BikeoptInputError
from bikeopt.estimation import estimable, held, intervals, prewhiten
from bikeopt.estimation.assess import assess
from bikeopt.estimation.correction import correct
from bikeopt.estimation.cost import FitRun, GrayBoxCost
from bikeopt.estimation.experiment import Experiment, MeasuredSignals, NonparametricOutputs
from bikeopt.estimation.multistart import bounds, multistart, run_start, solve_starts
from bikeopt.estimation.problem import IdentificationProblem
from bikeopt.estimation.replay import Replay
from bikeopt.estimation.result import FitResult, versions
from bikeopt.estimation.settings import FitSettings
from bikeopt.estimation.structural import StructuralCost, structure_starts
from bikeopt.estimation.uncertainty import covariances

COST_ATOL = 1e-14
"""Absolute slack when counting starts at the best cost (noise-free optima are ~1e-16)."""

VAF_CHANNELS = ("phi", "delta", "psi")
"""Outputs whose VAF every result reports (thesis Tables 3.2-3.4)."""


def vaf_energy(runs, outputs, names, channel) -> float:
    """Eq. 3.13 in percent over all runs: ``1 - sum (y - yhat)^2 / sum y^2``.

    Parameters
    ----------
    runs : sequence of FitRun
        Targets.
    outputs : sequence of ndarray, shape (N, n_outputs)
        Simulated outputs of each run.
    names : sequence of str
        Output names (columns of ``outputs``).
    channel : str

    Returns
    -------
    float
        NaN when the channel is not simulated or has no target.
    """
    if channel not in names:
        return float("nan")
    col = names.index(channel)
    num = den = 0.0
    for r, out in zip(runs, outputs, strict=True):
        if channel not in r.targets:
            return float("nan")
        y = r.targets[channel]
        num += float(np.sum((y - out[:, col]) ** 2))
        den += float(np.sum(y**2))
    return 100.0 * (1.0 - num / den) if den > 0 else float("nan")


def summarize(problem: IdentificationProblem, settings: FitSettings, cost: GrayBoxCost, records,
              rejected: int, data_info: dict, seconds: float,
              provenance: dict | None = None, meat: GrayBoxCost | None = None,
              replay: Replay | None = None) -> FitResult:
    """Turn start records into a :class:`FitResult`: uncertainty and intervals at the best start.

    Parameters
    ----------
    problem : IdentificationProblem
    settings : FitSettings
    cost : GrayBoxCost
    records : sequence of StartRecord
    rejected : int
        Unstable candidate starts set aside.
    data_info : dict
        Provenance of the data.
    seconds : float
        Wall time of the fit [s].
    provenance : dict, optional
    meat : GrayBoxCost, optional
        The same runs' measured signals, for the sandwich's scores (``settings.scores``).
    replay : Replay, optional
        The fit's pipeline, for a bias correction (``settings.correct``).

    Returns
    -------
    FitResult
    """
    rider = cost.loop.rider
    ok = [r for r in records if r.status == "converged"]
    nan = {g: float("nan") for g in cost.free}
    base = dict(problem=problem, settings=settings, fixed=rider.fixed_gains,
                units=cost.units(), starts=tuple(asdict(r) for r in records),
                n_converged=len(ok), rejected_starts=rejected,
                provenance={**(provenance or {}), "seed": settings.seed, "versions": versions()})
    diagnostics = {"wall_seconds": seconds, "evaluations": dict(cost.evaluations),
                   "data": data_info}
    if not ok:
        return FitResult(estimates=nan, cost=float("nan"), cv_thesis=nan, cv_asymptotic=nan,
                         std_asymptotic=nan, std_thesis=nan, at_bound=(), n_at_best=0,
                         vaf={c: float("nan") for c in VAF_CHANNELS}, diagnostics=diagnostics,
                         interval_95={g: [float("nan")] * 2 for g in cost.free},
                         interval_method=settings.interval, **base)
    best = min(ok, key=lambda r: r.cost)
    theta = np.array(best.x)
    n_at_best = sum(abs(r.cost - best.cost) <= settings.tolerance * abs(best.cost) + COST_ATOL
                    for r in ok)
    t_intervals = time.perf_counter()
    lower, upper = bounds(cost)
    n_terms = sum(1 for t in cost.terms if t.weight > 0)
    m = n_terms * cost.n_samples
    H = cost.hessian(theta)
    unc = covariances(cost.free, theta, cost.value(theta), H, m, lower, upper)
    bound = np.array([g in unc.at_bound for g in cost.free])
    use_meat = meat is not None and settings.scores != "fit"
    measured = meat if use_meat else None
    record, unidentified = identifiability_record(cost, theta, measured)
    diagnostics["identifiability"] = record
    bounded = (without_information(unidentified, record, cost.units(), theta, cost.free)
               if isinstance(cost, StructuralCost) else ())
    # Profiles (a few IPOPT solves per parameter at a bound) only for the method of interval_95,
    # and not for a parameter whose interval will be its bounds.
    profile = settings.profile and (set(cost.free) - set(bounded) if bounded else True)
    methods = {"parametric": intervals.model_based(
        cost, theta, H, lower, upper, bound, meat=measured,
        profile=settings.interval == "parametric" and profile, remnant=settings.remnant)}
    methods.update({"sandwich": intervals.sandwich(
                   cost, theta, H, lower, upper, bound, m, meat=measured,
                   profile=settings.interval == "sandwich" and profile),
               "white": intervals.classical(unc, theta, "white"),
               "thesis": intervals.classical(unc, theta, "thesis")})
    chosen = methods[settings.interval]
    fix = None
    if replay is not None:
        fix = correct(replay, theta, lower, upper, bound, hessian=H,
                      gradient=cost.gradient(theta), cov_free=chosen.cov_free)
        diagnostics["bias_correction"] = fix.to_dict()
        if fix.converged:
            chosen = intervals.corrected(chosen, fix, lower, upper)
            methods[f"{settings.interval}-corrected"] = chosen
        else:
            # No gains whose replay the estimator maps onto the estimate: the model cannot
            # reproduce its own estimate (a misspecified structure, or noise the replays lack).
            # The uncorrected intervals stand; the record says so ("applied": false).
            fix = None
    if cost.held:
        chosen = held.with_held(chosen, cost, theta, lower, upper, bound,
                                options=dict(settings.ipopt) or None)
        methods[f"{chosen.method}-held"] = chosen
    # A profile along a flat direction can end without an interval (NaN ends): the data leave
    # that parameter free within its bounds, so it is reported as undetermined too.
    failed = tuple(g for g in cost.free if g not in bounded and isinstance(cost, StructuralCost)
                   and any(v != v for v in (chosen.lower[g], chosen.upper[g])))
    bounded = tuple(bounded) + failed
    if bounded:
        chosen = undetermined_intervals(chosen, bounded, lower, upper, cost.free)
        methods[f"{chosen.method}-bounded"] = chosen
    quantities = reported_quantities(problem, cost, theta, H, methods["parametric"], chosen,
                                     record, fix)
    outputs = cost.outputs(theta)
    names = cost.loop.output_names
    vaf = {c: vaf_energy(cost.runs, outputs, names, c) for c in VAF_CHANNELS}
    # Where a bias correction applies, the model is checked at the corrected estimate: the
    # effort term's bias alone would leave the response to w in the residuals.
    at = theta if fix is None else np.asarray(fix.estimate, dtype=float)
    diagnostics["model_checks"] = model_checks_record(cost, at, settings, meat)
    if fix is not None:
        diagnostics["model_checks"]["at"] = "bias-corrected estimate"
    diagnostics.update(hessian_condition=unc.hessian_condition, n_residuals=m,
                       interval_seconds=time.perf_counter() - t_intervals,
                       multistart_seconds=seconds)
    return FitResult(
        estimates=dict(zip(cost.free, map(float, theta), strict=True)), cost=float(best.cost),
        cv_thesis=unc.cv_thesis, cv_asymptotic=unc.cv_asymptotic,
        std_asymptotic=unc.std_asymptotic, std_thesis=unc.std_thesis, at_bound=unc.at_bound,
        vaf=vaf, n_at_best=int(n_at_best), diagnostics=diagnostics,
        interval_95=chosen.pairs(), interval_method=chosen.method,
        uncertainty={k: v.to_dict() for k, v in methods.items()},
        estimate_corrected=(None if fix is None else
                            dict(zip(cost.free, map(float, fix.estimate), strict=True))),
        quantities=quantities, **base)


def model_checks_record(cost, theta, settings: FitSettings, meat=None) -> dict:
    """The residual tests of the fit (:mod:`bikeopt.estimation.modelchecks`), JSON-ready.

    The residuals of every fitted channel against the past perturbation (Ljung's
    cross-correlation test with the residuals' own colour, the regressors projected off the
    channel's sensitivities to the fitted parameters at ``theta``: a response to ``w`` that
    a change of the parameters could give is the estimate's error, not the structure's),
    and, where the fit has several
    runs, the VAF of each run at the estimate of the others (one warm-started IPOPT solve per
    held-out run). Output-error fits have no noise model: their residuals are the remnant
    coloured by the loop, so whiteness is not tested (recorded as such). A fit to
    non-parametric outputs is tested on the *measured* signals of its runs (``meat``): its
    targets are the FIR model's response to ``w`` itself, so their residuals are a function of
    ``w`` whatever the rider model.

    Parameters
    ----------
    cost : GrayBoxCost
    theta : ndarray, shape (p,)
        The point checked: the estimate, or its bias-corrected value.
    settings : FitSettings
    meat : GrayBoxCost, optional
        The same runs' measured signals (a fit to non-parametric outputs).

    Returns
    -------
    dict
        :meth:`ModelChecks.to_dict`, or ``{"error": ...}``.
    """
    from bikeopt.estimation.modelchecks import check_model

    names = cost.loop.output_names
    channels = [t.channel for t in cost.terms if t.kind == "fit" and t.weight > 0]
    measured = (meat if meat is not None else cost).runs
    try:
        residuals = {c: [r.targets[c] - out[:, names.index(c)]
                         for r, out in zip(measured, cost.outputs(theta), strict=True)]
                     for c in channels}
        # The outputs' sensitivities to the free parameters at the estimate: the check asks
        # for a response to w that no change of the fitted parameters could give.
        sens = cost.sensitivities(theta)
        rows = {t.channel: k for k, t in enumerate(cost.terms)}
        J = {c: [s[:, rows[c], :] for s in sens] for c in channels}
        checks = check_model(residuals, [r.w for r in cost.runs], cost.loop.dt,
                             sensitivities=J)
        held_out = held_out_vaf(cost, theta, settings) if len(cost.runs) > 1 else None
        checks = replace(checks, held_out_vaf=held_out)
    except (BikeoptInputError, ValueError, np.linalg.LinAlgError) as exc:
        return {"error": f"{type(exc).__name__}: {exc}"}
    return checks.to_dict()


def held_out_vaf(cost, theta, settings: FitSettings) -> dict:
    """VAF [%] of each run's ``phi``, ``delta``, ``psi`` at the estimate of the other runs.

    Leave one run out: IPOPT from the estimate on all runs (whose basin holds the others'
    optimum when the model is identifiable), then the held-out run simulated at it; the
    energy-form VAF over all held-out runs per channel. NaN where a fold's solve fails.

    Parameters
    ----------
    cost : GrayBoxCost
        With at least two runs.
    theta : ndarray, shape (p,)
    settings : FitSettings

    Returns
    -------
    dict of str -> float
    """
    from bikeopt.estimation.multistart import run_start

    lower, upper = bounds(cost)
    names = cost.loop.output_names
    held_runs, held_outputs = [], []
    for i, run in enumerate(cost.runs):
        train = cost.with_runs([r for j, r in enumerate(cost.runs) if j != i])
        rec = run_start(train, 0, np.asarray(theta, dtype=float), lower, upper,
                        dict(settings.ipopt) or None)
        if rec.status != "converged":
            return {c: float("nan") for c in VAF_CHANNELS}
        test = cost.with_runs([run])
        held_runs.append(run)
        held_outputs.append(test.outputs(np.array(rec.x))[0])
    return {c: vaf_energy(held_runs, held_outputs, names, c) for c in VAF_CHANNELS}


def reported_quantities(problem, cost, theta, hessian, parametric, chosen,
                        identifiability, fix=None) -> dict:
    """The quantities the data determine (:mod:`bikeopt.estimation.estimable`), JSON-ready.

    Where a bias correction is applied they are at the corrected estimate, with the corrected
    covariance (a gain the correction leaves without a variance keeps the estimate's), as the
    gains' intervals are.

    Parameters
    ----------
    problem : IdentificationProblem
    cost : GrayBoxCost
    theta : ndarray, shape (p,)
    hessian : ndarray, shape (p, p)
    parametric : Intervals
        The noise-model intervals (their score covariance).
    chosen : Intervals
        The reported intervals (their held ranges, if any).
    identifiability : dict
        The analysis at the estimate (its undetermined parameters).
    fix : BiasCorrection, optional
        An applied bias correction.

    Returns
    -------
    dict
        Name -> :meth:`Quantity.to_dict`, or ``{"error": ...}`` when they cannot be formed.
    """
    if parametric.score_cov is None:
        return {}
    try:
        point = estimable.fit_point(cost, theta if fix is None else fix.estimate, hessian,
                                    parametric.score_cov, chosen.details.get("held"),
                                    chosen.held_draws)
        if fix is not None:
            cov = np.asarray(fix.cov, dtype=float)
            point = replace(point, cov=np.where(np.isfinite(cov), cov, point.cov))
        found = estimable.fit_quantities(point, cost.units(), problem.quantities,
                                         identifiability.get("undetermined") or ())
    except (BikeoptInputError, np.linalg.LinAlgError) as exc:
        return {"error": str(exc)}
    return {k: q.to_dict() for k, q in found.items()}


def identifiability_record(cost, theta, meat=None):
    """What the data determine at the estimate (``bikeopt identifiability`` on the fit).

    The HAC effective information of the residuals at the estimate (those of the measured
    signals for a non-parametric fit), analysed with delays on a 25 ms scale
    (:func:`bikeopt.estimation.assess.assess`). Unlike the inverse of a sandwich covariance,
    it vanishes along a direction the outputs do not depend on.

    Parameters
    ----------
    cost : GrayBoxCost
    theta : ndarray, shape (p,)
    meat : GrayBoxCost, optional
        The same runs' measured signals.

    Returns
    -------
    record : dict
        :meth:`Identifiability.to_dict`, or ``{"error": ...}``.
    unidentified : tuple of str
        Parameters the analysis does not call determined (predicted standard deviation above
        a tenth of their scale, ``|theta|`` or 25 ms for a delay, or infinite): within their
        bounds the data leave them free or too loose for a linear interval to mean anything.
    """
    try:
        result = assess(meat or cost, theta, noise="hac")
    except BikeoptInputError as exc:
        return {"error": str(exc)}, ()
    return result.to_dict(), tuple(result.undetermined)


def without_information(unidentified, record, units, theta, names) -> tuple:
    """Which undetermined parameters get their bounds as their interval.

    A delay the analysis does not determine sits in a cost with several minima (the
    proprioceptive delay at 0 and 120 ms within 0.04 %): its bounds. A gain or filter
    parameter only where the analysis gives it no finite standard deviation (a null direction:
    with torque feedback and a free filter every gain) or one above its own magnitude: a gain
    known to 15-25 % (60 s of a rider with a coloured remnant and an upper body, issue 23) has
    an interval that says so, and the ranges of what a fit holds widen it honestly.

    Parameters
    ----------
    unidentified : sequence of str
        Parameters the analysis at the estimate does not call determined.
    record : dict
        The analysis (:meth:`Identifiability.to_dict`): its ``std`` per parameter.
    units : dict of str -> str
    theta : ndarray, shape (p,)
    names : sequence of str
        Free parameters, the order of ``theta``.

    Returns
    -------
    tuple of str
    """
    std = record.get("std") or {}
    out = []
    for n in unidentified:
        s = std.get(n)
        value = abs(float(theta[list(names).index(n)]))
        if units.get(n) == "s" or s is None or not np.isfinite(s) or s > value:
            out.append(n)
    return tuple(out)


def undetermined_intervals(chosen, undetermined, lower, upper, names):
    """``chosen`` with every unidentified parameter's interval set to its bounds.

    Along a direction the outputs do not depend on, a sandwich covariance is 0/0 and its
    interval means nothing; the data leave such a parameter anywhere within its bounds. A
    delay known only to tens of ms sits in a cost with several minima (the proprioceptive
    delay of ``problems/vdrop_structure_lateral.py`` at 0 and 120 ms within 0.04 % of the
    cost): a Wald interval around one of them covered the truth in 44 of 59 realizations.

    Parameters
    ----------
    chosen : Intervals
    undetermined : sequence of str
    lower, upper : ndarray, shape (p,)
    names : sequence of str

    Returns
    -------
    Intervals
    """
    lo, hi = dict(chosen.lower), dict(chosen.upper)
    for name in undetermined:
        i = list(names).index(name)
        lo[name], hi[name] = float(lower[i]), float(upper[i])
    details = {**chosen.details, "unidentified": list(undetermined),
               "unidentified interval": "the parameter's bounds (not determined: a delay with "
                                        "a predicted sd above 2.5 ms, another parameter with "
                                        "no finite sd or one above its magnitude)"}
    return replace(chosen, lower=lo, upper=hi, details=details)


def measured_meat(problem: IdentificationProblem, cost: GrayBoxCost, products):
    """The cost on the same runs' measured signals, for a non-parametric fit's sandwich.

    Parameters
    ----------
    problem : IdentificationProblem
    cost : GrayBoxCost
    products : DataProducts or None

    Returns
    -------
    GrayBoxCost or None
        None when the data are not non-parametric outputs of a dataset.
    """
    data = problem.data
    if not isinstance(data, NonparametricOutputs) or products is None:
        return None
    fields = {k: getattr(data, k) for k in ("dataset", "subset", "condition", "rider", "fir")}
    channels = sorted({t.channel for t in cost.terms if t.kind == "fit"})
    runs = [FitRun(r.run_id, r.w, {c: measured[c] for c in channels}) for r in cost.runs
            for measured in [MeasuredSignals(**fields).measured(r.run_id, channels, products,
                                                                1.0 / problem.dt)]]
    for run, mine in zip(runs, cost.runs, strict=True):
        if run.w.size != mine.w.size:
            return None
    return cost.with_runs(runs)


def fit(problem: IdentificationProblem, settings: FitSettings | None = None, *, progress=None,
        provenance: dict | None = None, cost: GrayBoxCost | None = None,
        products=None) -> FitResult:
    """Fit ``problem`` by IPOPT from ``settings.starts`` seeded space-filling stable starts.

    Parameters
    ----------
    problem : IdentificationProblem
    settings : FitSettings, optional
        Default ``FitSettings()`` (16 starts, seed 0).
    progress : callable, optional
        Called with each :class:`StartRecord` as it finishes.
    provenance : dict, optional
        Extra provenance (problem file, hash) stored in the result.
    cost : GrayBoxCost, optional
        A prebuilt cost of this problem (default: built from the problem's data).
    products : DataProducts, optional
        The problem's prepared data (see :meth:`Experiment.prepare`).

    Returns
    -------
    FitResult
    """
    settings = settings or FitSettings()
    t0 = time.perf_counter()
    if products is None and isinstance(problem.data, Experiment):
        products = problem.data.prepare()
    if cost is None:
        cost, info = problem.build(products)
    else:
        info = {"source": "given"}
    meat = measured_meat(problem, cost, products)
    replay = None
    if isinstance(problem.data, Experiment) and not (problem.rider.structure
                                                     or problem.rider.held) and (
            settings.correct == "on" or (settings.correct == "auto"
                                         and isinstance(problem.data, NonparametricOutputs))):
        replay = Replay.of(problem, cost, products)
    if settings.prewhiten and (meat is not None or replay is not None):
        raise BikeoptInputError("prewhiten", settings.prewhiten,
                                "0 for a fit to non-parametric outputs or with a bias "
                                "correction (prewhitening weights measured residuals)",
                                f"problem {problem.name}")
    stage = None
    if isinstance(cost, StructuralCost) and cost.structure:
        records, rejected, stage = structural_multistart(problem, cost, settings, progress)
    else:
        records, rejected = multistart(cost, settings.starts, settings.seed,
                                       ipopt_options=dict(settings.ipopt) or None,
                                       progress=progress, max_rounds=settings.max_rounds)
    whitening = None
    if settings.prewhiten:
        records, cost, whitening = prewhitened_stage(cost, records, settings)
    result = summarize(problem, settings, cost, records, rejected, info,
                       time.perf_counter() - t0, provenance, meat, replay)
    result.diagnostics["wall_seconds"] = time.perf_counter() - t0
    if stage is not None:
        result.diagnostics["gains_stage"] = stage
    if whitening is not None:
        result.diagnostics["prewhitening"] = whitening
    return result


def prewhitened_stage(cost: GrayBoxCost, records, settings: FitSettings):
    """The output-error fit's best start refitted with its residuals prewhitened.

    (:mod:`bikeopt.estimation.prewhiten`.) Where no output-error start converged, or the
    filters cannot be formed, or the prewhitened solve fails, the output-error fit stands and
    the record says why.

    Parameters
    ----------
    cost : GrayBoxCost
        The output-error cost.
    records : sequence of StartRecord
        Its starts.
    settings : FitSettings
        With ``prewhiten`` > 0.

    Returns
    -------
    records : list of StartRecord
        The prewhitened solve alone, or ``records`` where it is not applied.
    cost : GrayBoxCost
        The prewhitened cost, or ``cost``.
    info : dict
        :func:`bikeopt.estimation.prewhiten.record`, with ``applied`` and the output-error
        starts.
    """
    ok = [r for r in records if r.status == "converged"]
    starts = {"starts": len(records), "converged": len(ok)}
    if not ok:
        return list(records), cost, {"order": settings.prewhiten, "applied": False,
                                     "reason": "no output-error start converged",
                                     "output_error_starts": starts}
    best = min(ok, key=lambda r: r.cost)
    try:
        whitened = prewhiten.prewhitened(cost, np.array(best.x), settings.prewhiten)
    except BikeoptInputError as exc:
        return list(records), cost, {"order": settings.prewhiten, "applied": False,
                                     "reason": str(exc), "output_error_starts": starts}
    lower, upper = bounds(whitened)
    rec = run_start(whitened, 0, np.array(best.x), lower, upper, dict(settings.ipopt) or None)
    info = {**prewhiten.record(whitened, settings.prewhiten, best, rec),
            "applied": rec.status == "converged", "output_error_starts": starts}
    if rec.status != "converged":
        return list(records), cost, info
    return [rec], whitened, info


def structural_multistart(problem: IdentificationProblem, cost: StructuralCost,
                          settings: FitSettings, progress=None):
    """Gains first at the nominal structure, then gains and structure together.

    The gains-only multistart (``settings.starts``, the ordinary fit) finds the gains'
    optimum at the thesis's structure; ``settings.structure_starts`` IPOPT solves of the whole
    vector start from it, the first at the nominal structure, the others space-filling in the
    structure's start box (docs/structure.md).

    Parameters
    ----------
    problem : IdentificationProblem
    cost : StructuralCost
    settings : FitSettings
    progress : callable, optional

    Returns
    -------
    records : list of StartRecord
        The structural starts.
    rejected : int
    stage : dict
        The gains stage: best cost, converged starts, seconds.
    """
    t0 = time.perf_counter()
    options = dict(settings.ipopt) or None
    gains_cost = GrayBoxCost(problem.loop(), cost.runs, cost.terms, problem.rider.free_gains)
    first, rejected = multistart(gains_cost, settings.starts, settings.seed,
                                 ipopt_options=options, max_rounds=settings.max_rounds)
    ok = [r for r in first if r.status == "converged"]
    stage = {"starts": len(first), "converged": len(ok), "rejected_starts": rejected,
             "seconds": time.perf_counter() - t0,
             "best_cost": min((r.cost for r in ok), default=float("nan"))}
    if not ok:
        records, more = multistart(cost, settings.structure_starts, settings.seed,
                                   ipopt_options=options, progress=progress,
                                   max_rounds=settings.max_rounds)
        return records, rejected + more, stage
    best = min(ok, key=lambda r: r.cost)
    starts, more = structure_starts(cost, best.x, settings.structure_starts, settings.seed)
    return solve_starts(cost, starts, options, progress), rejected + more, stage
