"""Gray-box identification: problems built from objects, the cost, IPOPT multistart, results.

>>> from bikeopt.estimation import FitSettings, fit, load_problem  # doctest: +SKIP
>>> result = fit(load_problem("problems/vdrop_lateral.py"), FitSettings(starts=8))
"""

from bikeopt.estimation.cost import (
    CostTerm,
    FitRun,
    GrayBoxCost,
    effort_term,
    fit_term,
    without_effort,
)
from bikeopt.estimation.experiment import (
    DataProducts,
    Experiment,
    MeasuredSignals,
    NonparametricOutputs,
)
from bikeopt.estimation.fit import fit
from bikeopt.estimation.given import GivenRuns
from bikeopt.estimation.problem import ESTIMATORS, IdentificationProblem
from bikeopt.estimation.problemfile import ProblemFile, load_problem, load_problem_file
from bikeopt.estimation.result import FitResult
from bikeopt.estimation.settings import FitSettings
from bikeopt.estimation.tables import compare_published

__all__ = ["ESTIMATORS", "CostTerm", "DataProducts", "Experiment", "FitResult", "FitRun",
           "FitSettings", "GivenRuns", "GrayBoxCost", "IdentificationProblem",
           "MeasuredSignals", "NonparametricOutputs", "ProblemFile", "compare_published",
           "effort_term", "fit", "fit_term", "load_problem", "load_problem_file",
           "without_effort"]
