"""Persistence of a batch: one file per finished task, written atomically and checked on resume.

Layout of an output folder ``OUT``:

- ``OUT/fits/<task id>.json``: the :class:`~bikeopt.estimation.result.FitResult` of a finished
  task (readable by ``FitResult.load``), with the task's provenance and, in
  ``provenance["batch"]["result_sha256"]``, a checksum of its numbers;
- ``OUT/fits/<task id>.failed.json``: a task that raised (error, traceback, worker);
- ``OUT/figures/fit_<task id>.png``: its figure (removed when a newer result of the task has
  none, or the task failed, so no figure outlives the fit it shows).

Every file is written to a temporary name, flushed to disk (``fsync``) and renamed over the
target, so a run killed at any moment (SIGKILL or power loss included) leaves either the old
file, the new one or none, never half of one. A file that is nevertheless truncated or altered
(a full disk, a bad copy, a hand edit) fails the checks of :meth:`TaskStore.check` and its task is
done again. The checksum covers the deterministic content (estimates, costs, CVs, VAFs, every
start without its timing, the problem, the data used); two runs of the same task give the same
checksum whatever executor or number of workers ran them (:func:`result_digest`).
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import re
from dataclasses import dataclass
from pathlib import Path

from bikeopt.data.fingerprint import disagreement
from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.result import FitResult, clean
from bikeopt.io import atomic_write_bytes
from bikeopt.runtime import code_identity

TIMING_KEYS = ("wall_seconds", "interval_seconds", "multistart_seconds")
"""Diagnostics that depend on the machine, left out of the checksum."""


def durable_write(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically and durably (temporary file, fsync, rename).

    Parameters
    ----------
    path : str or Path
        Target file; its folder is created if missing.
    data : bytes
        The whole new content.

    Returns
    -------
    Path
        ``path``.
    """
    return atomic_write_bytes(path, data, durable=True)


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
        path = durable_write(self.result_path(task.task_id),
                             (json.dumps(normalized(result), indent=2) + "\n").encode())
        with contextlib.suppress(FileNotFoundError):
            self.failed_path(task.task_id).unlink()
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
        path = durable_write(self.failed_path(task.task_id),
                             (json.dumps(record, indent=2) + "\n").encode())
        with contextlib.suppress(FileNotFoundError):
            self.result_path(task.task_id).unlink()
        self.remove_figure(task.task_id)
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
        return durable_write(self.figure_path(task_id), png)

    def remove_figure(self, task_id: str) -> bool:
        """Remove a task's figure (one of an earlier result, when the new one has none).

        Parameters
        ----------
        task_id : str
            The task's id.

        Returns
        -------
        bool
            Whether there was one.
        """
        try:
            self.figure_path(task_id).unlink()
        except FileNotFoundError:
            return False
        return True

    def clean_temporaries(self) -> list[Path]:
        """Remove temporary files left by killed runs (those of live processes are kept)."""
        removed = []
        for folder in (self.fits, self.figures):
            for tmp in folder.glob(".*.tmp*") if folder.is_dir() else ():
                pid = re.match(r"\d+", tmp.name.rsplit(".tmp", 1)[-1])
                if pid and _alive(int(pid.group())):
                    continue
                with contextlib.suppress(FileNotFoundError):
                    tmp.unlink()
                    removed.append(tmp)
        return removed

    @contextlib.contextmanager
    def lock(self):
        """Hold ``OUT/.batch.lock`` for the run: two runs on one folder would do tasks twice.

        The kernel releases the lock when the process dies, SIGKILL included.
        """
        try:
            self.out.mkdir(parents=True, exist_ok=True)
            fh = open(self.out / ".batch.lock", "w")
        except OSError as exc:  # a file on the way, a read-only disk: the folder's fault
            raise BikeoptInputError("out", str(self.out), "a folder bikeopt can create and "
                                    f"write to ({type(exc).__name__}: {exc.strerror})") from None
        try:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise BikeoptInputError("--out", str(self.out),
                                        "a folder no other batch is writing to (another "
                                        "bikeopt run holds its lock)") from None
            yield self
        finally:
            fh.close()


def _short(code) -> str:
    """A code identity as ``<version>+<12 hex digits>`` for messages."""
    if not isinstance(code, str):
        return "no code identity recorded"
    version, _, digest = code.partition("+")
    return f"{version}+{digest[:12]}"


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
