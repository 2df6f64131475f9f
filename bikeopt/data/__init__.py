"""Perturbation experiments as data: the dataset format, loading with validation, synthetic
experiments with known ground truth, resampling and the built-in default datasets.

See docs/data.md for the format specification and the generator's levels.
"""

from bikeopt.data.default import default_dataset, default_dataset_path
from bikeopt.data.format import COLUMNS, CONDITIONS, SIGNALS, SUBSETS, Dataset, Run
from bikeopt.data.identity import DatasetIdentity, dataset_digest, dataset_identity
from bikeopt.data.loader import check_dataset, load_dataset
from bikeopt.data.resample import resample
from bikeopt.data.truth import truth_gains, truth_signals
from bikeopt.data.writer import write_dataset

__all__ = ["COLUMNS", "CONDITIONS", "SIGNALS", "SUBSETS", "Dataset", "DatasetIdentity", "Run",
           "check_dataset", "dataset_digest", "dataset_identity", "default_dataset",
           "default_dataset_path", "load_dataset", "resample", "truth_gains", "truth_signals",
           "write_dataset"]
