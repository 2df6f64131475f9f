"""Generate riders in parallel worker processes.

Workers are plain ``python -m bikeopt.data.workers JOB`` subprocesses that get their jobs as a
JSON argument and answer in JSON on stdout. Unlike a ``multiprocessing`` pool they never
re-import the caller's main script (so ``default_dataset()`` works at the top level of any
script, or from stdin), and each starts with one BLAS thread: the workers already occupy the
cores, and OpenBLAS threads spinning against each other made generation several times slower.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

from bikeopt.errors import BikeoptInputError

_BLAS_THREADS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def run_riders(settings, jobs: list, folder: str, suffix: str, workers: int) -> list:
    """Run ``_make_rider`` for every ``(index, subset)`` of ``jobs`` in ``workers`` processes.

    Parameters
    ----------
    settings : SynthSettings
        Generator settings (:mod:`bikeopt.data.synthetic`), sent to the workers as JSON.
    jobs : list of (int, str)
        ``(rider index, subset)`` of each rider to generate.
    folder : str
        Dataset folder the workers write the run files into.
    suffix : {".npy", ".csv"}
        Run file format.
    workers : int
        Number of worker processes (each takes every ``workers``-th job).

    Returns
    -------
    list of (str, dict, list)
        Per job, in the order of ``jobs`` as the serial path would return them: the rider id,
        its ground-truth record and its runs as ``(RunEntry, truth_info, facts)``.

    Raises
    ------
    BikeoptInputError
        A worker's input error, re-raised with its field, value and expectation.
    RuntimeError
        If a worker fails otherwise (with the end of its stderr).
    """
    env = dict(os.environ, **{k: "1" for k in _BLAS_THREADS})
    shares = [share for share in (jobs[i::workers] for i in range(workers)) if share]
    procs = []
    try:
        for share in shares:
            # The jobs go on the command line (a few kB), so every worker starts at once.
            job = json.dumps({"settings": settings.to_json(), "jobs": share, "folder": folder,
                              "suffix": suffix})
            procs.append(subprocess.Popen([sys.executable, "-m", "bikeopt.data.workers", job],
                                          env=env, stdin=subprocess.DEVNULL,
                                          stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                          text=True))
        replies = [proc.communicate() for proc in procs]
    finally:
        for proc in procs:
            if proc.poll() is None:  # interrupted: do not leave workers writing files
                proc.kill()
                proc.wait()
    answers = {}
    for (out, err), proc in zip(replies, procs, strict=True):
        if proc.returncode != 0:
            try:
                e = json.loads(out)["error"]
            except (ValueError, KeyError, TypeError):
                raise RuntimeError(f"synthetic-data worker failed (exit {proc.returncode}):\n"
                                   f"{err[-2000:]}") from None
            raise BikeoptInputError(e["field"], e["value"], e["expected"], e["where"])
        for item in json.loads(out)["results"]:
            answers[item[0]] = item[1]
    from bikeopt.data.manifest import RunEntry

    results = []
    for index, _ in jobs:
        rider, record, runs = answers[index]
        results.append((rider, record, [(RunEntry(**entry), truth_info, facts)
                                        for entry, truth_info, facts in runs]))
    return results


def main() -> int:
    """Worker entry point: generate the riders of the JSON job in ``sys.argv[1]``.

    Prints ``{"results": [...]}`` on stdout, or ``{"error": {...}}`` for an input error.

    Returns
    -------
    int
        Exit status: 0 on success, 1 after an input error.
    """
    from bikeopt.data.synthetic import SynthSettings, _make_rider

    job = json.loads(sys.argv[1])
    settings = SynthSettings.from_json(job["settings"])
    results = []
    try:
        for index, subset in job["jobs"]:
            rider, record, runs = _make_rider(settings, index, subset, job["folder"],
                                              job["suffix"])
            results.append([index, [rider, record, [[entry.to_json(), truth_info, facts]
                                                     for entry, truth_info, facts in runs]]])
    except BikeoptInputError as exc:
        value = exc.value if isinstance(exc.value, (int, float, str, type(None))) \
            else repr(exc.value)
        json.dump({"error": {"field": exc.field, "value": value,
                             "expected": exc.expected, "where": exc.where}}, sys.stdout)
        return 1
    json.dump({"results": results}, sys.stdout)
    return 0


if __name__ == "__main__":
    sys.exit(main())
