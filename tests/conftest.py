"""Test configuration: one BLAS thread per process.

The machines have two cores; multithreaded BLAS inside tests that also run worker processes
made generation about 8x slower under load (measured while writing the data tests).
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
