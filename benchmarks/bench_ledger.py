"""What the ledger of bikeopt's output folders costs a 288-task reproduction.

The parent process of a batch writes each finished task's figure and result and removes an
earlier failure record. In a folder that is bikeopt's own (:mod:`bikeopt.batch.folder`) each
write first rewrites the folder's ledger (``.bikeopt-folder.json``: the whole ledger, atomically,
with ``fsync``) and a replacement first hashes the file it replaces. This script replays the
parent's file work of the committed reproduction (``results/reproduction``: 288 fits and their
figures in the five part folders, the same bytes) into temporary folders twice per variant:

- ``plain``: ``bikeopt.io.atomic_write_bytes(..., durable=True)`` and an unlink, what the batch
  did before folders had ledgers;
- ``ledger``: :meth:`OutputFolder.write` and :meth:`OutputFolder.remove`, what it does now;

first into new folders (a first run), then over the files of the first pass (a refit, which
hashes each file before replacing it). Reported: seconds per pass and milliseconds per task,
and the difference against the reproduction's wall time (830.9 s on 2 workers, commit
17da085). Best of ``--repeat`` passes each, on this machine's disk. ``--one-folder`` writes all
288 tasks into one folder (a ledger of 576 entries at the end, the largest a batch of this size
makes) instead of the reproduction's five.

Run: python benchmarks/bench_ledger.py [--repeat 3] [--one-folder] [--results results/reproduction]
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import tempfile
import time
from pathlib import Path

from bikeopt.batch.folder import OutputFolder
from bikeopt.io import atomic_write_bytes

REPRODUCTION_WALL = 830.9
"""Wall time of the committed 288-fit reproduction [s] (its batch.json)."""


def load(results: Path) -> dict:
    """Part -> [(task id, figure bytes or None, result bytes)] of the committed fits."""
    parts = {}
    for part in sorted(p for p in results.iterdir() if (p / "fits").is_dir()):
        rows = []
        for fit in sorted((part / "fits").glob("*.json")):
            figure = part / "figures" / f"fit_{fit.stem}.png"
            rows.append((fit.stem, figure.read_bytes() if figure.is_file() else None,
                         fit.read_bytes()))
        parts[part.name] = rows
    return parts


def plain(root: Path, parts: dict) -> None:
    for name, rows in parts.items():
        out = root / name
        for task, png, data in rows:
            if png is not None:
                atomic_write_bytes(out / "figures" / f"fit_{task}.png", png, durable=True)
            atomic_write_bytes(out / "fits" / f"{task}.json", data, durable=True)
            with contextlib.suppress(FileNotFoundError):
                (out / "fits" / f"{task}.failed.json").unlink()


def ledger(root: Path, parts: dict) -> None:
    for name, rows in parts.items():
        with OutputFolder(root / name, "batch").open() as folder:
            for task, png, data in rows:
                if png is not None:
                    folder.write(f"figures/fit_{task}.png", png)
                folder.write(f"fits/{task}.json", data)
                folder.remove(f"fits/{task}.failed.json")


def timed(fn, root: Path, parts: dict, repeat: int) -> tuple[float, float]:
    """Best (first pass, second pass) over ``repeat`` fresh folders [s]."""
    first, second = [], []
    for k in range(repeat):
        here = root / f"{fn.__name__}{k}"
        t = time.perf_counter()
        fn(here, parts)
        first.append(time.perf_counter() - t)
        t = time.perf_counter()
        fn(here, parts)
        second.append(time.perf_counter() - t)
        shutil.rmtree(here)
    return min(first), min(second)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--results", default="results/reproduction")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--one-folder", action="store_true")
    args = ap.parse_args()
    parts = load(Path(args.results))
    if args.one_folder:
        parts = {"all": [row for rows in parts.values() for row in rows]}
    tasks = sum(len(rows) for rows in parts.values())
    size = sum(len(d) + len(p or b"") for rows in parts.values() for _, p, d in rows)
    print(f"{tasks} tasks in {len(parts)} folders, {size / 1e6:.1f} MB of fits and figures")
    with tempfile.TemporaryDirectory(dir=os.getcwd(), prefix=".bench-ledger-") as tmp:
        times = {fn.__name__: timed(fn, Path(tmp), parts, args.repeat) for fn in (plain, ledger)}
    for name, (a, b) in times.items():
        print(f"  {name:6}: first run {a:6.2f} s ({1e3 * a / tasks:5.1f} ms per task), "
              f"refit {b:6.2f} s ({1e3 * b / tasks:5.1f} ms per task)")
    for label, k in (("first run", 0), ("refit", 1)):
        extra = times["ledger"][k] - times["plain"][k]
        print(f"  ledger cost, {label}: {extra:+.2f} s = {100 * extra / REPRODUCTION_WALL:+.2f} % "
              f"of the reproduction's {REPRODUCTION_WALL} s")


if __name__ == "__main__":
    main()
