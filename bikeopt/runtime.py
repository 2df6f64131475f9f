"""Where bikeopt keeps its derived files, and how many BLAS threads it runs with.

One place for the two process-wide settings:

- the cache folder (:func:`cache_root`): ``$BIKEOPT_CACHE`` if set, else ``~/.cache/bikeopt``;
  generated datasets, data products and compiled step maps live below it;
- BLAS threads (:func:`single_blas_thread`): bikeopt's arrays are long vectors where a threaded
  BLAS only adds overhead (a 12,000-sample dot product took 11 ms instead of 2 us on a loaded
  2-core machine), and bikeopt parallelises over processes instead. The ``bikeopt`` command sets
  one thread before NumPy is imported; worker processes inherit the setting.
"""

from __future__ import annotations

import os
from pathlib import Path

CACHE_VARIABLE = "BIKEOPT_CACHE"
"""Environment variable naming the cache folder."""

BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
"""Environment variables that set the thread count of the BLAS libraries NumPy may use."""


def cache_root() -> Path:
    """The cache folder: ``$BIKEOPT_CACHE``, or ``~/.cache/bikeopt`` when it is unset.

    Returns
    -------
    Path
        Not created here; the writers create what they need below it.
    """
    return Path(os.environ.get(CACHE_VARIABLE) or Path.home() / ".cache" / "bikeopt")


def single_blas_thread(environ: dict | None = None) -> dict:
    """Ask for one BLAS thread, unless the user chose a number already.

    Effective only before NumPy is imported in this process; child processes started
    afterwards inherit it.

    Parameters
    ----------
    environ : dict, optional
        The environment to change (default ``os.environ``).

    Returns
    -------
    dict
        The changed environment.
    """
    env = os.environ if environ is None else environ
    for name in BLAS_THREAD_VARIABLES:
        env.setdefault(name, "1")
    return env


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity where the system reports it)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1
