"""Non-parametric identification: FIR least squares, filters, mean/median rider, chapter-2 metrics.

Array level: :mod:`~bikeopt.nonparametric.fir` (exact causal FIR least squares without the N x T
matrix), :mod:`~bikeopt.nonparametric.filters` (zero-phase 10 Hz Butterworth),
:mod:`~bikeopt.nonparametric.metrics` (VAF, power spectral centroid, relative delay),
:mod:`~bikeopt.nonparametric.riders` (mean and median rider, non-parametric output),
:mod:`~bikeopt.nonparametric.stats` (t-tests). Dataset level:
:mod:`~bikeopt.nonparametric.identify` (every run, exclusions),
:mod:`~bikeopt.nonparametric.groups` (riders per subset and condition),
:mod:`~bikeopt.nonparametric.haptics` and :mod:`~bikeopt.nonparametric.report` (chapter 2),
:mod:`~bikeopt.nonparametric.results` (files of ``bikeopt fir``),
:mod:`~bikeopt.nonparametric.store` (verified FIR results, cached by content).
See docs/nonparametric.md.
"""

from bikeopt.nonparametric.filters import filter_irf, smooth
from bikeopt.nonparametric.fir import FirSolution, fir_lstsq, fir_predict, n_taps
from bikeopt.nonparametric.groups import RiderAnalysis, analyse_riders, nonparametric_dataset
from bikeopt.nonparametric.haptics import HapticsAnalysis, analyse_haptics
from bikeopt.nonparametric.identify import FirSet, FirSettings, identify_run, identify_runs
from bikeopt.nonparametric.metrics import power_spectral_centroid, relative_delay, vaf
from bikeopt.nonparametric.results import write_results
from bikeopt.nonparametric.riders import mean_rider, median_rider, nonparametric_output
from bikeopt.nonparametric.stats import one_sample, two_sample
from bikeopt.nonparametric.store import FirResults, fir_results

__all__ = ["FirResults", "FirSet", "FirSettings", "FirSolution", "HapticsAnalysis",
           "RiderAnalysis", "analyse_haptics", "analyse_riders", "filter_irf", "fir_lstsq",
           "fir_predict", "fir_results", "identify_run", "identify_runs", "mean_rider",
           "median_rider", "n_taps", "nonparametric_dataset", "nonparametric_output",
           "one_sample", "power_spectral_centroid", "relative_delay", "smooth", "two_sample",
           "vaf", "write_results"]
