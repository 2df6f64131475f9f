"""Resumable Monte Carlo loops shared by the benchmark scripts: realizations on a process pool.

Each finished realization's rows are appended to a JSON-lines file at once, so an interrupted
run loses at most the realizations in flight and a rerun continues with the missing ones.
"""

from __future__ import annotations

import json
import time
from concurrent.futures import FIRST_COMPLETED, wait

from bikeopt.parallel import ProcessPool


def run_realizations(work, todo: list, workers: int, path, args: tuple = ()) -> list:
    """Run ``work(case, seed, *args)`` for every ``(case, seed)`` of ``todo``.

    Parameters
    ----------
    work : callable
        Importable by name in the workers; returns a list of JSON-ready rows.
    todo : list of (str, int)
    workers : int
    path : Path
        The JSON-lines file the rows are appended to.
    args : tuple
        Extra arguments of ``work``.

    Returns
    -------
    list of dict
        The new rows; a realization that raises is reported and the others go on.
    """
    rows, todo, t0 = [], list(todo), time.perf_counter()
    with ProcessPool(workers) as pool, open(path, "a") as fh:
        inflight = {}
        while todo or inflight:
            while todo and len(inflight) < workers:
                case, seed = todo.pop(0)
                inflight[pool.submit(work, case, seed, *args)] = (case, seed)
            finished, _ = wait(list(inflight), return_when=FIRST_COMPLETED)
            for future in finished:
                case, seed = inflight.pop(future)
                try:
                    new = future.result()
                except Exception as exc:  # a failed realization is reported, the rest go on
                    print(f"  {case} seed {seed} failed: {type(exc).__name__}: {exc}")
                    continue
                for r in new:
                    fh.write(json.dumps(r) + "\n")
                fh.flush()
                rows += new
                print(f"  {case} seed {seed} done ({time.perf_counter() - t0:.0f} s)",
                      flush=True)
    return rows


def stored_rows(path) -> list:
    """The rows of ``path`` made by this code; rows of other code are set aside, with a line.

    Parameters
    ----------
    path : Path
        A JSON-lines file of :func:`run_realizations` (may not exist yet).

    Returns
    -------
    list of dict
    """
    from bikeopt.runtime import code_identity

    rows = [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []
    other = [r for r in rows if r.get("code") != code_identity()]
    if other:
        print(f"{len(other)} stored realizations come from other code: set aside (move "
              f"{path} away to start afresh)")
    return [r for r in rows if r.get("code") == code_identity()]
