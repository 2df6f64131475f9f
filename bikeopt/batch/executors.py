"""Where the tasks of a batch run: local worker processes or a dask.distributed cluster.

- Local (default): :class:`bikeopt.parallel.ProcessPool` of ``workers`` processes (default:
  every core): spawned, one BLAS thread each, and gone within a second of their parent's death.
- ``scheduler="ADDRESS"``: the same tasks go to a running dask.distributed scheduler through
  ``Client(address).get_executor()``; the workers must have bikeopt installed and see the data.
- ``scheduler="local"``: a :class:`distributed.LocalCluster` of ``workers`` single-threaded
  worker processes is started for the batch and closed afterwards.

Processes, never threads: IPOPT with MUMPS is not thread-safe (casadi#3456). Every worker runs
with one BLAS thread (Dask's nanny sets the same), so a fit's numbers are the same in any
executor and for any number of workers.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

from bikeopt.errors import BikeoptInputError
from bikeopt.parallel import ProcessPool
from bikeopt.runtime import available_cores


@dataclass(frozen=True)
class ExecutorSpec:
    """How to run a batch.

    Attributes
    ----------
    workers : int or None
        Local worker processes (or LocalCluster workers); default: every core.
    scheduler : str or None
        ``None`` (local processes), ``"local"`` (a LocalCluster) or the address of a running
        dask.distributed scheduler, e.g. ``tcp://10.0.0.5:8786``.
    connect_timeout : float
        Seconds to wait for a remote scheduler [s].
    """

    workers: int | None = None
    scheduler: str | None = None
    connect_timeout: float = 20.0

    def __post_init__(self):
        if self.workers is not None and (not isinstance(self.workers, int)
                                         or isinstance(self.workers, bool) or self.workers < 1):
            raise BikeoptInputError("--workers", self.workers, "a whole number >= 1")
        if self.scheduler is not None and not str(self.scheduler).strip():
            raise BikeoptInputError("--scheduler", self.scheduler,
                                    "'local' or a scheduler address such as tcp://host:8786")
        if self.scheduler not in (None, "local") and self.workers is not None:
            raise BikeoptInputError("--workers", self.workers, "no --workers with a remote "
                                    "--scheduler (its cluster decides the workers)")

    @property
    def local_machine(self) -> bool:
        """Whether the workers run on this machine (they then share its caches)."""
        return self.scheduler in (None, "local")


class Pool:
    """A running executor: submit tasks, know how many to keep in flight, restart after a crash.

    Parameters
    ----------
    spec : ExecutorSpec
        Where to run; nothing starts until :meth:`start`.

    Attributes
    ----------
    description : str
        For the summary, e.g. ``2 local processes``.
    """

    def __init__(self, spec: ExecutorSpec):
        self.spec = spec
        self._executor = self._client = self._cluster = None
        self.description = ""

    def start(self) -> Pool:
        """Start the local processes, the LocalCluster or the connection to the scheduler.

        Returns
        -------
        Pool
            ``self``, started.

        Raises
        ------
        BikeoptInputError
            If a remote scheduler cannot be reached within ``spec.connect_timeout``.
        """
        spec = self.spec
        if spec.scheduler is None:
            n = spec.workers or available_cores()
            self._executor = ProcessPool(n)
            self.description = f"{n} local process{'es' if n > 1 else ''}"
            self._local_workers = n
            return self
        from distributed import Client, LocalCluster

        if spec.scheduler == "local":
            n = spec.workers or available_cores()
            self._cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                         dashboard_address=None)
            self._client = Client(self._cluster)
            self.description = f"Dask LocalCluster of {n} worker{'s' if n > 1 else ''}"
        else:
            try:
                self._client = Client(spec.scheduler, timeout=spec.connect_timeout)
            except (OSError, TimeoutError, ValueError) as exc:
                raise BikeoptInputError(
                    "--scheduler", spec.scheduler, "the address of a running dask.distributed "
                    f"scheduler ({type(exc).__name__}: {exc})") from None
            self.description = f"Dask scheduler {spec.scheduler}"
        self._executor = self._client.get_executor(pure=False)
        return self

    def capacity(self) -> int:
        """Tasks to keep in flight: one per worker process (per Dask worker thread)."""
        if self._client is None:
            return self._local_workers
        workers = self._client.scheduler_info().get("workers", {})
        return max(1, sum(int(w.get("nthreads", 1)) for w in workers.values()))

    def submit(self, fn, *args):
        """Run ``fn(*args)`` on a worker.

        Parameters
        ----------
        fn : callable
            A picklable module-level function.
        *args
            Its (picklable) arguments.

        Returns
        -------
        concurrent.futures.Future
            The future of its result.
        """
        return self._executor.submit(fn, *args)

    def warm(self, fn) -> None:
        """Start every local worker now on ``fn``, so that it imports while the parent works.

        Parameters
        ----------
        fn : callable
            A picklable module-level function without arguments; its result is ignored.
        """
        if self._client is None and self._executor is not None:
            for _ in range(self._local_workers):
                self._executor.submit(fn)

    @property
    def restartable(self) -> bool:
        """Local process pools break when a worker dies and are restarted; Dask reschedules."""
        return self._client is None

    def restart(self) -> None:
        """Cancel pending work and start afresh (a local pool is broken once a worker died)."""
        self._executor.shutdown(wait=False, cancel_futures=True)
        self.start()

    def close(self, abort: bool = False) -> None:
        """Shut down the executor and any client and cluster it started.

        Parameters
        ----------
        abort : bool
            The batch is abandoned (an exception or Ctrl-C): stop running local fits at once
            instead of waiting for them. Pending work is cancelled either way.
        """
        if self._executor is not None:
            if abort and self._client is None:
                self._executor.terminate()
            elif self._client is None:
                self._executor.shutdown(wait=True, cancel_futures=True)
            else:
                self._executor.shutdown(wait=False)  # ClientExecutor: pending work cancelled
        if self._client is not None:
            self._client.close()
        if self._cluster is not None:
            self._cluster.close()
        self._executor = self._client = self._cluster = None


@contextlib.contextmanager
def open_pool(spec: ExecutorSpec):
    """Start the executor of ``spec`` for the duration of a ``with`` block.

    Parameters
    ----------
    spec : ExecutorSpec
        Where to run.

    Yields
    ------
    Pool
        The started pool; it is closed on leaving the block (aborted on an exception).
    """
    pool = Pool(spec).start()
    try:
        yield pool
    except BaseException:
        pool.close(abort=True)
        raise
    pool.close()
