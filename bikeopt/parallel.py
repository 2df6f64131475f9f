"""The local process pool that batches and data generation share.

:class:`ProcessPool` is a :class:`concurrent.futures.ProcessPoolExecutor` with three settings
that every bikeopt worker needs:

- **spawn**: a clean interpreter per worker (forking a parent that holds threads and CasADi
  state is unsafe); the parent's ``sys.path`` travels with it, so a bikeopt importable only
  through ``sys.path`` works in the workers too.
- **one BLAS thread** per worker (:func:`bikeopt.runtime.single_blas_thread`): the workers
  already occupy the cores, and BLAS threads spinning against each other made synthetic-data
  generation several times slower.
- **no orphans**: a watchdog thread in every worker exits within
  :data:`PARENT_POLL` seconds once its parent process is gone (a ``SIGKILL`` of
  ``bikeopt run`` leaves no worker behind).

Workers never re-import the caller's main script: while a worker is being started the main
module's file is hidden from :mod:`multiprocessing` (tasks are bikeopt functions, which need no
``__main__``), so ``default_dataset()`` at the top level of a script, or from stdin, works
without an ``if __name__ == "__main__"`` guard. The price: a function defined in the main
script cannot be a task (submit one from an importable module).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor

from bikeopt.runtime import BLAS_THREAD_VARIABLES

PARENT_POLL = 0.5
"""Seconds between a worker's checks that its parent is alive [s]."""


def _watch_parent(parent: int) -> None:
    """Worker initializer: exit when the process that started this worker is gone."""

    def watch():
        while os.getppid() == parent:
            time.sleep(PARENT_POLL)
        os._exit(3)  # no cleanup: the parent that would collect the result is dead

    threading.Thread(target=watch, name="bikeopt-parent-watchdog", daemon=True).start()


@contextlib.contextmanager
def _main_hidden():
    """Hide ``__main__``'s file and spec, so that spawned workers do not re-run the script."""
    main = sys.modules.get("__main__")
    saved = {k: main.__dict__[k] for k in ("__file__", "__spec__") if main and k in main.__dict__}
    try:
        if main is not None:
            main.__dict__.pop("__file__", None)
            main.__dict__["__spec__"] = None
        yield
    finally:
        if main is not None:
            main.__dict__.pop("__spec__", None)
            main.__dict__.update(saved)


@contextlib.contextmanager
def _blas_environment():
    """Spawned workers start with one BLAS thread (the parent's own BLAS is already running)."""
    saved = {k: os.environ.get(k) for k in BLAS_THREAD_VARIABLES}
    os.environ.update({k: "1" for k in BLAS_THREAD_VARIABLES})
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


class ProcessPool(ProcessPoolExecutor):
    """A spawn-based process pool with one BLAS thread per worker and a parent watchdog.

    Parameters
    ----------
    workers : int
        Worker processes (at least 1).
    """

    def __init__(self, workers: int):
        super().__init__(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                         initializer=_watch_parent, initargs=(os.getpid(),))
        self.workers = workers

    def submit(self, fn, /, *args, **kwargs):
        """Submit ``fn(*args, **kwargs)``; workers started now inherit the settings above.

        Parameters
        ----------
        fn : callable
            A module-level function (it travels to the worker by reference).
        *args, **kwargs
            Its arguments (pickled).

        Returns
        -------
        concurrent.futures.Future
        """
        with _blas_environment(), _main_hidden():
            return super().submit(fn, *args, **kwargs)

    def terminate(self) -> None:
        """Stop running work at once (ProcessPoolExecutor has no public way before 3.14)."""
        for process in list(getattr(self, "_processes", {}).values()):
            process.terminate()
        self.shutdown(wait=False, cancel_futures=True)

