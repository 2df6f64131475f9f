"""Run a batch: resume, dispatch to the executor, persist each task as it finishes, summarize.

The parent process owns every file: workers return an :class:`~bikeopt.batch.tasks.Outcome`
and the parent writes it (figure first, then the result, each atomically). So remote Dask
workers need no shared output folder, nothing is written twice, and a run killed at any moment
loses only the tasks in flight. At most one task per worker is in flight: the pool never holds
a queue of work that a kill would throw away, and when a local worker process dies (a crash
inside IPOPT) the tasks it may have been running are known; they are run again one at a time,
and one that kills its worker twice is recorded as failed.
"""

from __future__ import annotations

import contextlib
import sys
import time
from collections import deque
from concurrent.futures import FIRST_COMPLETED, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field, replace
from pathlib import Path

from tqdm import tqdm

from bikeopt.batch.executors import ExecutorSpec, open_pool
from bikeopt.batch.mark import check as check_folder
from bikeopt.batch.store import TaskStore
from bikeopt.batch.tasks import Outcome, execute, warm_up
from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.experiment import Experiment
from bikeopt.estimation.result import FitResult

CRASHES_ALLOWED = 1
"""Worker deaths a task may be present at before it is recorded as failed."""


@dataclass(frozen=True)
class BatchSummary:
    """What a batch did.

    Attributes
    ----------
    total : int
        Tasks in the batch.
    done : int
        Tasks fitted in this run.
    resumed : int
        Tasks whose stored result was kept (``--resume``).
    redone : tuple of (str, str)
        ``(task id, reason)`` of stored files found corrupt or out of date and fitted again.
    failed : tuple of (str, str)
        ``(task id, error)`` of tasks that raised.
    wall_seconds : float
        Wall time of the run [s].
    executor : str
    results : tuple of FitResult
        Every finished task's result (resumed and new), in task order.
    task_ids : tuple of str
        Ids of :attr:`results`, same order (``<folder name>/<task id>`` when the batch writes
        to several folders).
    """

    total: int
    done: int
    resumed: int
    redone: tuple
    failed: tuple
    wall_seconds: float
    executor: str
    results: tuple = field(repr=False)
    task_ids: tuple = ()

    @property
    def throughput(self) -> float:
        """Tasks finished (done or failed) per hour of wall time in this run [1/h]."""
        n = self.done + len(self.failed)
        return 3600.0 * n / self.wall_seconds if self.wall_seconds > 0 else float("nan")

    def lines(self) -> list[str]:
        """The summary as printed by ``bikeopt run``."""
        where = f" on {self.executor}" if self.executor else ""
        out = [f"batch: {self.total} tasks{where}: {self.done} done, "
               f"{len(self.failed)} failed, {self.resumed} resumed, {len(self.redone)} redone; "
               f"wall time {self.wall_seconds:.1f} s, throughput {self.throughput:.1f} fits/h"]
        out += [f"  redone {tid}: {why}" for tid, why in self.redone]
        out += [f"  FAILED {tid}: {err}" for tid, err in self.failed]
        return out

    def to_dict(self) -> dict:
        """The summary as written to ``OUT/batch.json`` (without the results themselves).

        Returns
        -------
        dict
            The counts, ``redone`` and ``failed`` as lists of pairs, ``wall_seconds``,
            ``throughput_per_hour``, ``executor`` and the ``finished`` task ids.
        """
        return {"total": self.total, "done": self.done, "resumed": self.resumed,
                "redone": [list(r) for r in self.redone],
                "failed": [list(f) for f in self.failed], "wall_seconds": self.wall_seconds,
                "throughput_per_hour": self.throughput, "executor": self.executor,
                "finished": list(self.task_ids)}


def _stores(tasks, out) -> list:
    """One TaskStore per task; ``out`` is one folder or a mapping ``task.source -> folder``."""
    folders = {t.source: out for t in tasks} if isinstance(out, (str, Path)) else {
        str(src): folder for src, folder in out.items()}
    by_folder = {}  # one store (and one lock) per folder
    for folder in folders.values():
        by_folder.setdefault(Path(folder).resolve(), TaskStore(folder))
    stores = {src: by_folder[Path(folder).resolve()] for src, folder in folders.items()}
    missing = sorted({t.source for t in tasks} - set(stores))
    if missing:
        raise BikeoptInputError("out", sorted(stores), f"a folder for {missing[0]}")
    return [stores[t.source] for t in tasks]


def check_folders(tasks, stores, field: str = "out", patterns=()) -> None:
    """Refuse, before any work, output folders the batch may not write.

    Each folder must be new, empty of files or bikeopt's own for a batch, with ``fits/`` and
    ``figures/`` not links and no link, folder or device at a task's file names
    (:func:`bikeopt.batch.mark.check`).

    Parameters
    ----------
    tasks : sequence of Task
    stores : sequence of TaskStore
        The folder of each task (same order).
    field : str
        Named in errors (``--out`` for a command).
    patterns : sequence of str
        Glob patterns of further names written (the tables and summary figures,
        :data:`bikeopt.batch.outputs.PATTERNS`): existing matches must be regular files.
    """
    names = {}
    for t, s in zip(tasks, stores, strict=True):
        names.setdefault(Path(s.out).resolve(), (s, []))[1].extend(TaskStore.names(t.task_id))
    for store, files in names.values():
        check_folder(store.out, "batch", field, files=[*files, "batch.json"], patterns=patterns)


def prepare_data(tasks, progress: bool | None = None) -> list:
    """Prepare each distinct experiment's data once, before the workers start.

    Locating a dataset, digesting its content and obtaining its FIR results happen here, in
    the parent, so that no two workers compute the same FIR step at once and every worker reads
    only the small files its fit needs.

    Parameters
    ----------
    tasks : sequence of Task
    progress : bool, optional
        Progress bar of an FIR step computed here; default: when stderr is a terminal.

    Returns
    -------
    list of Task
        The tasks with their :attr:`Task.products` set (in-memory data: unchanged).
    """
    prepared = {}
    out = []
    for t in tasks:
        data = t.problem.data
        if isinstance(data, Experiment):
            if data not in prepared:
                prepared[data] = data.prepare(progress=progress)
            t = replace(t, products=prepared[data])
        out.append(t)
    return out


def data_identities(tasks, log=sys.stderr) -> dict:
    """What the data are, for tasks whose workers prepare their own data, read here for resume.

    Where the data are not prepared in this process (a remote scheduler), the stored fits are
    still compared with the data as this machine reads them: the dataset's identity and
    fingerprint and those of a given ``fir`` folder (:meth:`Experiment.identity`; no dataset is
    generated and no FIR step run). A dataset this machine cannot read is reported: changes of
    its data go undetected for those tasks.

    Parameters
    ----------
    tasks : sequence of Task
    log : file
        Where an unreadable dataset is reported.

    Returns
    -------
    dict
        ``id(task) -> DataProducts`` for the tasks whose data could be read.
    """
    seen, unreadable = {}, {}
    for t in tasks:
        data = t.problem.data
        if not isinstance(data, Experiment) or t.products is not None or data in seen:
            continue
        try:
            seen[data] = data.identity()
        except (BikeoptInputError, OSError) as exc:
            seen[data] = None
            unreadable[data] = exc
    for data, exc in unreadable.items():
        n = sum(t.problem.data == data for t in tasks)
        print(f"bikeopt: warning: the dataset {data.dataset} cannot be read here ({exc}); "
              f"--resume does not detect changes of its data for {n} task(s)", file=log)
    return {id(t): seen[t.problem.data] for t in tasks
            if isinstance(t.problem.data, Experiment) and seen.get(t.problem.data) is not None}


def run_batch(tasks, out, spec: ExecutorSpec | None = None, resume: bool = False,
              progress: bool = True, log=sys.stderr, prepare: bool = True) -> BatchSummary:
    """Run ``tasks``, persisting each one under ``out`` as it finishes.

    Parameters
    ----------
    tasks : sequence of Task
        Ids unique within each output folder (see :func:`bikeopt.batch.tasks.expand`).
    out : str, Path or dict
        Output folder, or ``{task.source: folder}`` for tasks of several problem files.
    spec : ExecutorSpec, optional
        Where to run (default: every local core).
    resume : bool
        Keep tasks whose stored result is valid and of the same problem; without it every task
        is fitted again and its file replaced.
    progress : bool
        Progress bar with ETA over the tasks (on ``log``).
    log : file
        Where reports of corrupt files and the progress bar go.
    prepare : bool
        Prepare the data in this process first (dataset digests, FIR results; local executors
        only: remote workers prepare their own). Stored results of other data or FIR results
        are refitted either way (:func:`data_identities` where the data are not prepared).

    Returns
    -------
    BatchSummary
    """
    spec = spec or ExecutorSpec()
    tasks = list(tasks)
    store_list = _stores(tasks, out)
    check_folders(tasks, store_list)
    with contextlib.ExitStack() as early:
        pool = None
        if spec.scheduler is None and (not resume or any(
                not s.result_path(t.task_id).is_file()
                for t, s in zip(tasks, store_list, strict=True))):
            # Local workers import bikeopt (about 1.7 s) while this process prepares the data.
            pool = early.enter_context(open_pool(spec))
            pool.warm(warm_up)
        return _run(tasks, store_list, spec, resume, progress, log, prepare, pool)


def _run(tasks, store_list, spec, resume, progress, log, prepare, pool) -> BatchSummary:
    """:func:`run_batch` once its local pool, if any, is started (``pool`` or None)."""
    if prepare and spec.local_machine:
        tasks = prepare_data(tasks, progress=None if progress else False)
    known = data_identities(tasks, log) if resume else {}
    unique = list({id(s): s for s in store_list}.values())
    # Ids are file names: unique within a folder; qualified by the folder when there are many.
    labels = [t.task_id if len(unique) == 1 else f"{s.out.name}/{t.task_id}"
              for t, s in zip(tasks, store_list, strict=True)]
    if len(set(labels)) != len(labels):
        raise BikeoptInputError("tasks", sorted({i for i in labels if labels.count(i) > 1}),
                                "unique task ids")
    label = {id(t): lab for t, lab in zip(tasks, labels, strict=True)}
    stores = {id(t): s for t, s in zip(tasks, store_list, strict=True)}
    t0 = time.perf_counter()
    with contextlib.ExitStack() as locks:
        for store in unique:  # also removes the temporary files of a killed run
            locks.enter_context(store.lock(log))
        results, todo, redone = _resumable(tasks, stores, label, resume, log, known)
        resumed = len(results)
        failed = {}
        if todo:
            with tqdm(total=len(todo), unit="fit", desc="batch", file=log, disable=not progress,
                      dynamic_ncols=True) as bar, (
                    contextlib.nullcontext(pool) if pool is not None else open_pool(spec)
            ) as pool:
                description = pool.description
                bar.set_postfix_str(description)

                def finished(task, outcome: Outcome):
                    store, key = stores[id(task)], label[id(task)]
                    if outcome.status == "done":
                        if outcome.figure is not None:
                            store.save_figure(task.task_id, outcome.figure)
                        else:  # one of an earlier result would no longer show this fit
                            store.remove_figure(task.task_id)
                        if outcome.figure_error:
                            print(f"bikeopt: figure of {key}: {outcome.figure_error}",
                                  file=log)
                        # Read back: new and resumed results are the same objects.
                        results[key] = FitResult.load(store.save_result(task, outcome.result,
                                                                        outcome))
                    else:
                        store.save_failure(task, outcome.error, outcome.traceback,
                                           outcome.worker)
                        failed[key] = outcome.error
                    bar.update(1)

                _dispatch(pool, todo, finished)
        else:
            description = ""
        wall = time.perf_counter() - t0
        order = [i for i in labels if i in results]
        summary = BatchSummary(
            total=len(tasks), done=len(todo) - len(failed), resumed=resumed,
            redone=tuple(redone), failed=tuple((i, failed[i]) for i in labels if i in failed),
            wall_seconds=wall, executor=description,
            results=tuple(results[i] for i in order), task_ids=tuple(order))
        for store in unique:
            mine = {label[id(t)] for t in tasks if stores[id(t)] is store}
            part = summary.to_dict()
            part["finished"] = [i for i in order if i in mine]
            store.save_summary(part)
    return summary


def _resumable(tasks, stores, label, resume, log, known):
    """Stored results to keep and tasks to run: ``(results by label, todo, redone)``.

    ``known``: ``id(task) -> DataProducts`` (identities only) of tasks not prepared here.
    """
    results, todo, redone = {}, [], []
    for t in tasks:
        if not resume:
            todo.append(t)
            continue
        check = stores[id(t)].check(t, t.products or known.get(id(t)))
        if check.state == "done":
            results[label[id(t)]] = check.result
            continue
        if check.state in ("corrupt", "changed"):
            print(f"bikeopt: {stores[id(t)].result_path(t.task_id)} is {check.state}: "
                  f"{check.reason}; fitting again", file=log)
            redone.append((label[id(t)], f"{check.state}: {check.reason}"))
        todo.append(t)
    return results, todo, redone


def _dispatch(pool, todo, finished) -> None:
    """Keep one task per worker in flight until every task has finished."""
    queue = deque(todo)
    suspects = deque()  # tasks in flight when a worker died, rerun alone
    crashes = {}
    inflight = {}
    while queue or suspects or inflight:
        # A pool can break between two looks at it: then a submit fails, the task waits.
        broken = False
        if suspects and not inflight:
            broken = not _submit(pool, suspects, inflight)
        elif not suspects:
            while queue and len(inflight) < pool.capacity() and not broken:
                broken = not _submit(pool, queue, inflight)
        if inflight and not broken:
            done, _ = wait(list(inflight), return_when=FIRST_COMPLETED)
            for future in done:
                task = inflight.pop(future)
                try:
                    outcome = future.result()
                except BrokenProcessPool:
                    broken = True
                    _crashed(task, crashes, suspects, finished)
                    continue
                except Exception as exc:  # e.g. Dask's KilledWorker: the task fails, not the batch
                    outcome = Outcome(task.task_id, "failed",
                                      error=f"{type(exc).__name__}: {exc}")
                finished(task, outcome)
        if broken:
            if not pool.restartable:
                raise RuntimeError(f"the executor ({pool.description}) broke")
            for task in list(inflight.values()):  # they died with the pool
                _crashed(task, crashes, suspects, finished)
            inflight.clear()
            pool.restart()


def _submit(pool, waiting: deque, inflight: dict) -> bool:
    """Submit the first waiting task; False (the task stays waiting) if the pool is broken."""
    try:
        future = pool.submit(execute, waiting[0])
    except BrokenProcessPool:
        return False
    inflight[future] = waiting.popleft()
    return True


def _crashed(task, crashes, suspects, finished) -> None:
    n = crashes[id(task)] = crashes.get(id(task), 0) + 1
    if n > CRASHES_ALLOWED:
        finished(task, Outcome(task.task_id, "failed", error=f"its worker process died {n} "
                               "times while running it (a crash in the solver or out of "
                               "memory)"))
    else:
        suspects.append(task)
