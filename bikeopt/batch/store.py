"""Persistence of a batch: one file per finished task, written atomically and checked on resume.

Layout of an output folder ``OUT``:

- ``OUT/fits/<task id>.json``: the :class:`~bikeopt.estimation.result.FitResult` of a finished
  task (readable by ``FitResult.load``), with the task's provenance and, in
  ``provenance["batch"]["result_sha256"]``, a checksum of its numbers;
- ``OUT/fits/<task id>.failed.json``: a task that raised (error, traceback, worker);
- ``OUT/figures/fit_<task id>.png``: its figure (removed when a newer result of the task has
  none, or the task failed, so no figure outlives the fit it shows);
- ``OUT/batch.json``: the summary of the last run.

The folder is bikeopt's own (:mod:`bikeopt.batch.folder`): every file is written through its
:class:`~bikeopt.batch.folder.OutputFolder`, to a temporary name, flushed to disk (``fsync``)
and renamed over the target, so a run killed at any moment (SIGKILL or power loss included)
leaves either the old file, the new one or none, never half of one; and a file is replaced or
removed only while it holds what bikeopt wrote there. A file that is nevertheless truncated or
altered (a full disk, a bad copy, a hand edit) fails the checks of :meth:`TaskStore.check` and
its task is done again (the altered file is kept beside it as ``NAME.kept``). The checksum
covers the deterministic content (estimates, costs, CVs, VAFs, every start without its timing,
the problem, the data used); two runs of the same task give the same checksum whatever executor
or number of workers ran them (:func:`result_digest`).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

from bikeopt.batch.folder import OutputFolder
from bikeopt.data.fingerprint import disagreement
from bikeopt.estimation.result import FitResult, clean
from bikeopt.runtime import code_identity

TIMING_KEYS = ("wall_seconds", "interval_seconds", "multistart_seconds")
"""Diagnostics that depend on the machine, left out of the checksum."""


def _canonical(obj) -> bytes:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()


def normalized(obj):
    """``obj`` as it reads back from JSON (tuples become lists, NaN and infinities None).

    Parameters
    ----------
    obj : object
        Anything :func:`bikeopt.estimation.result.clean` makes JSON-serializable.

    Returns
    -------
    object
        Plain dicts, lists, strings, numbers and None.
    """
    return json.loads(json.dumps(clean(obj)))


def result_digest(result: dict) -> str:
    """SHA-256 of the deterministic content of a result dict (``FitResult.to_dict()``).

    Left out: ``provenance`` (command line, versions, task id), the wall time in
    ``diagnostics`` and every start's ``seconds``.

    Parameters
    ----------
    result : dict
        A result as written or as read back; it is normalized first, so both give the same
        digest.

    Returns
    -------
    str
        64 hexadecimal digits.
    """
    content = {k: v for k, v in result.items() if k != "provenance"}
    content["diagnostics"] = {k: v for k, v in result.get("diagnostics", {}).items()
                              if k not in TIMING_KEYS}
    content["starts"] = [{k: v for k, v in s.items() if k != "seconds"}
                         for s in result.get("starts", [])]
    return hashlib.sha256(_canonical(normalized(content))).hexdigest()


def same_problem(stored, current) -> bool:
    """Whether two problem records (``to_dict``, as JSON reads it) describe the same fit.

    Equal as JSON, except that the fingerprint of runs given in memory
    (:attr:`bikeopt.estimation.given.GivenRuns.fingerprint`) is compared within
    :data:`bikeopt.data.fingerprint.RTOL`: simulated runs have other bytes on another CPU.

    Parameters
    ----------
    stored, current : dict

    Returns
    -------
    bool
    """
    if not isinstance(stored, dict) or not isinstance(current, dict):
        return stored == current
    a, b = dict(stored.get("data") or {}), dict(current.get("data") or {})
    if "fingerprint" in a or "fingerprint" in b:
        fa, fb = a.pop("fingerprint", None), b.pop("fingerprint", None)
        if (fa is not None or fb is not None) and disagreement(fa, fb):
            return False
        stored, current = {**stored, "data": a}, {**current, "data": b}
    return stored == current


@dataclass(frozen=True)
class Check:
    """State of a task's file.

    Attributes
    ----------
    state : {"done", "missing", "corrupt", "changed"}
        ``corrupt``: unreadable, truncated or failing its checksum; ``changed``: a valid result
        of a different problem (the problem file or the options changed since), of other data
        or FIR results, or made by other bikeopt code.
    reason : str
    result : FitResult or None
        The stored result when ``done``.
    """

    state: str
    reason: str = ""
    result: object = None


class TaskStore:
    """The files of one output folder (see the module docstring).

    Parameters
    ----------
    out : str or Path
        Output folder; ``fits/`` and ``figures/`` are created inside.
    """

    def __init__(self, out):
        self.out = Path(out)
        self.fits = self.out / "fits"
        self.figures = self.out / "figures"
        self.folder: OutputFolder | None = None  # while locked

    @staticmethod
    def names(task_id: str) -> list[str]:
        """The files a task may write or remove, relative to the folder.

        Parameters
        ----------
        task_id : str

        Returns
        -------
        list of str
            ``fits/<id>.json``, ``fits/<id>.failed.json``, ``figures/fit_<id>.png``.
        """
        return [f"fits/{task_id}.json", f"fits/{task_id}.failed.json",
                f"figures/fit_{task_id}.png"]

    def result_path(self, task_id: str) -> Path:
        """``OUT/fits/<task id>.json``, the stored result of a task.

        Parameters
        ----------
        task_id : str
            The task's id.

        Returns
        -------
        Path
        """
        return self.fits / f"{task_id}.json"

    def failed_path(self, task_id: str) -> Path:
        """``OUT/fits/<task id>.failed.json``, the record of a task that raised.

        Parameters
        ----------
        task_id : str
            The task's id.

        Returns
        -------
        Path
        """
        return self.fits / f"{task_id}.failed.json"

    def figure_path(self, task_id: str) -> Path:
        """``OUT/figures/fit_<task id>.png``, the figure of a task.

        Parameters
        ----------
        task_id : str
            The task's id.

        Returns
        -------
        Path
        """
        return self.figures / f"fit_{task_id}.png"

    def check(self, task, data=None) -> Check:
        """Whether ``task`` has a valid stored result (see :class:`Check`).

        Checked in the order of the true reason: the file itself, the bikeopt code that made
        it (a code change refits everything, whatever else changed with it), the problem, the
        settings, then the data (:meth:`DataProducts.disagreement
        <bikeopt.estimation.experiment.DataProducts.disagreement>`: identities exactly,
        fingerprints within floating-point tolerance, so a fit made on another CPU from the
        same data is current).

        Parameters
        ----------
        task : Task
        data : DataProducts, optional
            What the task's data are now; a result fitted to other data or FIR results is
            ``changed``. None: not known, not compared.

        Returns
        -------
        Check
        """
        path = self.result_path(task.task_id)
        if not path.is_file():
            return Check("missing")
        try:
            raw = json.loads(path.read_text())
            result = FitResult.load(path)
        except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as exc:
            return Check("corrupt", f"unreadable ({type(exc).__name__}: {exc})")
        if not isinstance(raw, dict):
            return Check("corrupt", "not a JSON object")
        provenance = raw.get("provenance") or {}
        stored = provenance.get("batch", {}).get("result_sha256")
        if stored is not None and stored != result_digest(raw):
            return Check("corrupt", "its content does not match its checksum")
        if stored is None:
            return Check("corrupt", "it has no checksum (edited, or not written by a batch)")
        code = (provenance.get("versions") or {}).get("bikeopt_code")
        if code != code_identity():
            return Check("changed", f"it was fitted by other bikeopt code ({_short(code)}, "
                         f"this is {_short(code_identity())}: bikeopt's version or source "
                         "changed since)")
        if not same_problem(raw.get("problem"), normalized(task.problem.to_dict())):
            return Check("changed", "it holds a fit of a different problem")
        if raw.get("settings") != normalized(task.settings.to_dict()):
            return Check("changed", "it was fitted with different settings")
        if data is not None:
            why = data.disagreement(provenance.get("data"))
            if why:
                return Check("changed", why)
        return Check("done", "", result)

    def save_result(self, task, result: dict, outcome=None) -> Path:
        """Persist a finished task (its checksum and batch provenance added).

        A failure record of an earlier attempt is removed.

        Parameters
        ----------
        task : Task
            The task that was run.
        result : dict
            Its ``FitResult.to_dict()``; not modified.
        outcome : Outcome, optional
            The worker's report; its ``worker`` and ``seconds`` go into
            ``provenance["batch"]``.

        Returns
        -------
        Path
            The result file.
        """
        result = dict(result)
        provenance = dict(result.get("provenance") or {})
        provenance["batch"] = {"result_sha256": result_digest(result),
                               "worker": getattr(outcome, "worker", ""),
                               "worker_seconds": getattr(outcome, "seconds", None)}
        result["provenance"] = provenance
        data = (json.dumps(normalized(result), indent=2) + "\n").encode()
        with self._writing() as folder:
            path = folder.write(f"fits/{task.task_id}.json", data)
            folder.remove(f"fits/{task.task_id}.failed.json")
        return path

    def save_failure(self, task, error: str, trace: str = "", worker: str = "") -> Path:
        """Record a failed task; the latest attempt wins (an older result and figure go).

        Parameters
        ----------
        task : Task
            The task that raised.
        error : str
            ``Type: message`` of the exception.
        trace : str
            Its formatted traceback.
        worker : str
            ``host:pid`` of the process that ran it.

        Returns
        -------
        Path
            The failure record.
        """
        record = {"task_id": task.task_id, "problem": normalized(task.problem.to_dict()),
                  "error": error, "traceback": trace, "worker": worker,
                  "provenance": normalized(task.full_provenance())}
        data = (json.dumps(record, indent=2) + "\n").encode()
        with self._writing() as folder:
            path = folder.write(f"fits/{task.task_id}.failed.json", data)
            folder.remove(f"fits/{task.task_id}.json")
            folder.remove(f"figures/fit_{task.task_id}.png")
        return path

    def save_figure(self, task_id: str, png: bytes) -> Path:
        """Write a task's figure durably to :meth:`figure_path`.

        Parameters
        ----------
        task_id : str
            The task's id.
        png : bytes
            The PNG file's content.

        Returns
        -------
        Path
        """
        with self._writing() as folder:
            return folder.write(f"figures/fit_{task_id}.png", png)

    def save_summary(self, summary: dict) -> Path:
        """Write ``OUT/batch.json``, the summary of the last run.

        Parameters
        ----------
        summary : dict
            :meth:`BatchSummary.to_dict` of this folder's tasks.

        Returns
        -------
        Path
        """
        with self._writing() as folder:
            return folder.write("batch.json", (json.dumps(summary, indent=2) + "\n").encode())

    def remove_figure(self, task_id: str) -> bool:
        """Remove a task's figure (one of an earlier result, when the new one has none).

        Parameters
        ----------
        task_id : str
            The task's id.

        Returns
        -------
        bool
            Whether there was one (and it was bikeopt's: any other file stays).
        """
        with self._writing() as folder:
            return folder.remove(f"figures/fit_{task_id}.png")

    @contextlib.contextmanager
    def lock(self, log=None):
        """Open the folder for the run: its lock held and the folder claimed or its mark read.

        :meth:`OutputFolder.open`: ``OUT/.batch.lock`` is held because two runs on one folder
        would do tasks twice; the kernel releases it when the process dies, SIGKILL included.

        Parameters
        ----------
        log : file, optional
            Where files moved aside or left alone are reported.

        Yields
        ------
        TaskStore
        """
        with OutputFolder(self.out, "batch", log=log).open() as folder:
            self.folder = folder
            try:
                yield self
            finally:
                self.folder = None

    @contextlib.contextmanager
    def _writing(self):
        """The open folder; outside :meth:`lock`, the folder opened for one change."""
        if self.folder is not None:
            yield self.folder
        else:
            with self.lock():
                yield self.folder


def _short(code) -> str:
    """A code identity as ``<version>+<12 hex digits>`` for messages."""
    if not isinstance(code, str):
        return "no code identity recorded"
    version, _, digest = code.partition("+")
    return f"{version}+{digest[:12]}"

