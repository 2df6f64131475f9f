"""Test configuration: an isolated cache and one BLAS thread per process.

Tests never touch the user's cache (``~/.cache/bikeopt``): everything they generate or derive
(datasets, FIR results, compiled step maps) goes to ``.bikeopt-cache/tests`` in the repository
(ignored by git), kept between runs so the built-in datasets are generated once per checkout.
``BIKEOPT_TEST_CACHE`` moves it. The machines have two cores; multithreaded BLAS inside tests
that also run worker processes made generation about 8x slower under load.
"""

import os
from pathlib import Path

from bikeopt.runtime import CACHE_VARIABLE, single_blas_thread

single_blas_thread()
os.environ[CACHE_VARIABLE] = os.environ.get(
    "BIKEOPT_TEST_CACHE", str(Path(__file__).resolve().parent.parent / ".bikeopt-cache" / "tests"))
