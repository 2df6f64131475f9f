"""Run a parametric bootstrap on the batch executors, resumably.

The replicates of :mod:`bikeopt.estimation.bootstrap` are split into chunks, one task each, on
the same executors as fits (local processes or a Dask cluster). Each finished chunk is written
atomically to ``OUT/replicates/chunk_<k>.json`` with the digest of the bootstrap's
specification; a rerun keeps the chunks of the same specification and computes the rest, so a
bootstrap killed at any moment loses only the chunks in flight. ``OUT/bootstrap.json`` holds the
specification (the fit file with its checksums, the fit's problem and settings, the data's
identity, noise levels, seed), every replicate and the summary. ``OUT`` is bikeopt's own folder
(:class:`~bikeopt.batch.folder.OutputFolder`, kind ``bootstrap``): it is refused before any
work unless new, empty of files or marked by an earlier bootstrap, and a file in it is replaced
only while it holds what bikeopt wrote there.
"""

from __future__ import annotations

import hashlib
import json
import sys
from concurrent.futures import FIRST_COMPLETED, wait
from pathlib import Path

import numpy as np

from bikeopt.batch.executors import ExecutorSpec, open_pool
from bikeopt.batch.folder import OutputFolder
from bikeopt.batch.mark import check as check_folder
from bikeopt.batch.tasks import data_identity
from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.bootstrap import BootstrapSpec, replicates, summarize
from bikeopt.estimation.experiment import Experiment
from bikeopt.estimation.noise import estimate_noise
from bikeopt.estimation.replay import Replay
from bikeopt.estimation.result import FitResult, clean, versions
from bikeopt.portable import portable_path


def _digest(result: FitResult, noise, seed: int, dataset: str) -> str:
    """The chunks' specification: a change of the fit (problem, estimate, IPOPT settings of the
    refits), of the noise, the seed or the data's identity gives other chunks."""
    text = json.dumps(clean({"problem": result.problem.to_dict(), "estimate": result.estimates,
                             "ipopt": dict(result.settings.ipopt), "noise": noise.to_dict(),
                             "seed": seed, "dataset_identity": dataset}), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def fit_source(result: FitResult, fit_file=None) -> dict:
    """Which stored fit a bootstrap is of: its file, the file's SHA-256 and its own checksum.

    Parameters
    ----------
    result : FitResult
    fit_file : str or Path, optional
        The JSON the result was read from (None for a result in memory).

    Returns
    -------
    dict
        ``path`` (:func:`bikeopt.portable.portable_path`), ``sha256`` of the file's bytes, and
        ``result_sha256``, the checksum of its numbers a batch stores (None for a fit saved
        outside a batch).
    """
    batch = result.provenance.get("batch") if isinstance(result.provenance, dict) else None
    stored = batch.get("result_sha256") if isinstance(batch, dict) else None
    if fit_file is None:
        return {"path": None, "sha256": None, "result_sha256": stored}
    path = Path(fit_file).absolute()
    try:
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError as exc:
        raise BikeoptInputError("fit", str(fit_file), f"a readable fit file ({exc.strerror})"
                                ) from None
    return {"path": portable_path(path), "sha256": digest, "result_sha256": stored}


def run_bootstrap(result: FitResult, out, replicates_n: int = 200, seed: int = 0,
                  spec: ExecutorSpec | None = None, chunk: int = 10, resume: bool = True,
                  log=None, fit_file=None) -> dict:
    """The parametric bootstrap of ``result``, written to ``out``.

    Parameters
    ----------
    result : FitResult
        A fit to a dataset (its problem's data an :class:`Experiment`).
    out : str or Path
        Output folder.
    replicates_n : int
        Replicates (200 give percentile intervals whose ends move by a few percent of the
        interval between seeds).
    seed : int
    spec : ExecutorSpec, optional
        Where the chunks run (default every local core).
    chunk : int
        Replicates per task.
    resume : bool
        Keep chunks of the same specification already in ``out``.
    log : file, optional
        Progress lines (default stderr).
    fit_file : str or Path, optional
        The file ``result`` was read from, recorded with its checksum in ``bootstrap.json``.

    Returns
    -------
    dict
        The content of ``bootstrap.json``.
    """
    log = log or sys.stderr
    problem = result.problem
    if not isinstance(problem.data, Experiment):
        raise BikeoptInputError("fit", problem.name, "a fit to a dataset (the bootstrap "
                                "replays its recorded runs)")
    if not (isinstance(replicates_n, int) and replicates_n >= 2):
        raise BikeoptInputError("--replicates", replicates_n, "a whole number >= 2")
    if not (isinstance(seed, int) and seed >= 0):
        raise BikeoptInputError("--seed", seed, "a whole number >= 0")
    out = Path(out)
    if out.exists() and not out.is_dir():  # before the work, not when the first chunk is done
        raise BikeoptInputError("out", str(out), "a folder for the bootstrap (this is not one)")
    check_folder(out, "bootstrap", files=("bootstrap.json",))
    source = fit_source(result, fit_file)
    products = problem.data.prepare()
    recorded = result.provenance.get("data") if isinstance(result.provenance, dict) else None
    why = products.disagreement(recorded) if recorded else ""
    if why:
        raise BikeoptInputError("fit", source["path"] or problem.name, "a fit of the data as "
                                f"they are now ({why.removeprefix('it was ')}: "
                                f"{problem.data.dataset})")
    cost, _ = problem.build(products)
    theta = np.array([result.estimates[g] for g in cost.free])
    noise = estimate_noise(Replay.of(problem, cost, products), theta, products)
    digest = _digest(result, noise, seed, products.dataset)
    job = BootstrapSpec(problem=problem, products=products, theta=tuple(map(float, theta)),
                        noise=noise, seed=seed, ipopt=result.settings.ipopt)
    stored = out / "replicates"
    chunks = [list(range(k, min(k + chunk, replicates_n))) for k in range(0, replicates_n, chunk)]
    rows, todo = {}, []
    for k, indices in enumerate(chunks):
        path = stored / f"chunk_{k:04d}.json"
        kept = _read(path, digest, indices) if resume else None
        if kept is None:
            todo.append((k, indices))
        else:
            rows.update({r["index"]: r for r in kept})
    print(f"bikeopt bootstrap: {replicates_n} replicates of {problem.name} "
          f"({len(rows)} kept, {sum(len(i) for _, i in todo)} to compute); remnant "
          f"{noise.remnant_std:.3g} N m", file=log)
    with OutputFolder(out, "bootstrap", log=log).open() as folder, \
            open_pool(spec or ExecutorSpec()) as pool:
        inflight = {}
        queue = list(todo)
        while queue or inflight:
            while queue and len(inflight) < pool.capacity():
                k, indices = queue.pop(0)
                inflight[pool.submit(replicates, job, indices)] = (k, indices)
            done, _ = wait(list(inflight), return_when=FIRST_COMPLETED)
            for future in done:
                k, indices = inflight.pop(future)
                chunk_rows = future.result()
                folder.write(f"replicates/chunk_{k:04d}.json", json.dumps(clean(
                    {"digest": digest, "rows": chunk_rows})).encode())
                rows.update({r["index"]: r for r in chunk_rows})
                print(f"bikeopt bootstrap: {len(rows)}/{replicates_n} replicates", file=log,
                      flush=True)
        ordered = [rows[b] for b in range(replicates_n)]
        summary = summarize(cost.free, theta, ordered)
        content = clean({"fit": problem.name, "estimator": result.estimator, "seed": seed,
                         "replicates": replicates_n, "fit_file": source,
                         "problem": problem.to_dict(), "settings": result.settings.to_dict(),
                         "data": {"name": problem.data.dataset,
                                  "path": portable_path(products.path),
                                  **data_identity(products)},
                         "noise": noise.to_dict(), "digest": digest,
                         "summary": summary.to_dict(), "rows": ordered, "versions": versions()})
        folder.write("bootstrap.json", (json.dumps(content, indent=1) + "\n").encode())
    return content


def _read(path: Path, digest: str, indices) -> list | None:
    """A stored chunk of the same specification and indices, or None."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or data.get("digest") != digest:
        return None
    rows = data.get("rows")
    if not isinstance(rows, list) or [r.get("index") for r in rows] != list(indices):
        return None
    return rows
