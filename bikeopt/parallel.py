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
- **Ctrl-C is the parent's**: the terminal sends SIGINT to every process of the command, and
  each worker used to print its own ``KeyboardInterrupt`` traceback. Workers ignore SIGINT
  (blocked from their start, so also while they import); the parent, interrupted, leaves the
  pool and that terminates the workers (:meth:`ProcessPool.__exit__`).
- **a named error when workers cannot start**: where the interpreter cannot be started as a
  child process, :mod:`multiprocessing` does not say so (it ignores the failed ``exec`` and
  its next write to the child raises ``BrokenPipeError``); the pool raises one
  :class:`~bikeopt.errors.BikeoptInputError` naming the interpreter and what starting it gives.

Workers never re-import the caller's main script: while a worker is being started the main
module's file is hidden from :mod:`multiprocessing` (tasks are bikeopt functions, which need no
``__main__``), so ``default_dataset()`` at the top level of a script, or from stdin, works
without an ``if __name__ == "__main__"`` guard. The price: a function defined in the main
script cannot be a task (submit one from an importable module).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import multiprocessing.spawn
import os
import signal
import subprocess
import sys
import threading
import time
import warnings
from concurrent.futures import ProcessPoolExecutor

from bikeopt.errors import BikeoptInputError
from bikeopt.runtime import BLAS_THREAD_VARIABLES

PARENT_POLL = 0.5
"""Seconds between a worker's checks that its parent is alive [s]."""


def _start_worker(parent: int) -> None:
    """Worker initializer: leave Ctrl-C to the parent, exit when the parent is gone."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):  # a SIGINT pending since the start is dropped
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    _watch_parent(parent)


def _watch_parent(parent: int) -> None:
    """Exit this worker when the process that started it is gone."""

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


@contextlib.contextmanager
def _sigint_blocked():
    """Block SIGINT in this thread while children are started: they inherit the mask, so a
    Ctrl-C before their initializer runs stays pending (and is then dropped) instead of
    interrupting their imports; this process gets its own SIGINT when the block ends."""
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _interpreter() -> str:
    """The interpreter multiprocessing starts children with."""
    return os.fsdecode(multiprocessing.spawn.get_executable())


def _start_failure() -> str | None:
    """Why the workers' interpreter cannot be started as a child process, or None if it can.

    Run directly, since multiprocessing hides the reason; ``-S`` (no site packages) keeps the
    check at about 20 ms.
    """
    try:
        proc = subprocess.run([_interpreter(), "-S", "-c", ""], stdin=subprocess.DEVNULL,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, timeout=60)
    except (OSError, subprocess.SubprocessError) as exc:
        return f"{type(exc).__name__}: {exc}"
    if proc.returncode != 0:
        last = (proc.stderr.decode(errors="replace").strip().splitlines() or [""])[-1]
        return f"it exits with status {proc.returncode}: {last[:200]}"
    return None


def _cannot_start(reason: str) -> BikeoptInputError:
    return BikeoptInputError("worker processes", _interpreter(), "an interpreter that can be "
                             f"started as a child process ({reason})")


@contextlib.contextmanager
def _starting_children():
    """Turn a failed start of worker processes into one named error.

    :class:`ProcessPool` checks first (:func:`_start_failure`), before any semaphore exists
    whose cleanup at exit would report the dead resource tracker; this covers a start that
    fails afterwards. Warnings meanwhile (the tracker's "process died unexpectedly,
    relaunching") are held back: repeated after a start that works, dropped after one that
    fails, whose error says more.
    """
    with warnings.catch_warnings(record=True) as held:
        try:
            yield
        except OSError as exc:  # BrokenPipeError from a child that never ran, EAGAIN from fork
            raise _cannot_start(_start_failure() or f"{type(exc).__name__}: {exc}") from None
    for w in held:
        warnings.showwarning(w.message, w.category, w.filename, w.lineno)


class ProcessPool(ProcessPoolExecutor):
    """A spawn-based process pool with one BLAS thread per worker and a parent watchdog.

    Parameters
    ----------
    workers : int
        Worker processes (at least 1).
    """

    def __init__(self, workers: int):
        if (reason := _start_failure()) is not None:
            raise _cannot_start(reason)
        with _starting_children():  # the queues' semaphores start the resource tracker
            super().__init__(max_workers=workers,
                             mp_context=multiprocessing.get_context("spawn"),
                             initializer=_start_worker, initargs=(os.getpid(),))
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
        with _blas_environment(), _main_hidden(), _sigint_blocked(), _starting_children():
            return super().submit(fn, *args, **kwargs)

    def __exit__(self, exc_type, exc, tb):
        """Leave the pool: wait for the work, or stop it at once after an exception or Ctrl-C.

        Parameters
        ----------
        exc_type, exc, tb
            The exception leaving the ``with`` block, or None.

        Returns
        -------
        bool
            False: the exception goes on.
        """
        if exc_type is None:
            return super().__exit__(exc_type, exc, tb)
        self.terminate()  # the workers ignore SIGINT: waiting would finish abandoned work
        return False

    def terminate(self) -> None:
        """Stop running work at once (ProcessPoolExecutor has no public way before 3.14)."""
        manager = getattr(self, "_executor_manager_thread", None)
        for process in list(getattr(self, "_processes", {}).values()):
            process.terminate()
        self.shutdown(wait=False, cancel_futures=True)
        # The pool's manager thread closes its wake-up pipe once it sees the workers gone;
        # the interpreter's exit hook writes to that pipe. Left to race, the write can meet a
        # descriptor closed between the hook's check and its write (EBADF, printed as an
        # "Exception ignored" traceback after bikeopt's own error line): wait for the close.
        if manager is not None and manager is not threading.current_thread():
            manager.join(timeout=10)

