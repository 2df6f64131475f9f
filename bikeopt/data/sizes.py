"""Memory and disk estimates of a synthetic generation, checked before it starts.

The constants are upper bounds of what ``bikeopt data synth`` measured (docs/limits.md gives the
commands): a 600 s lateral run at 1000 Hz took 354 B of peak memory per recorded sample with
.npy files and 606 B with CSV, and 88 B (npy) or 201 B (CSV) of disk per sample, truth included.
"""

from __future__ import annotations

from bikeopt.limits import check_disk, check_memory

RECORD_BYTES = {".npy": 72, ".csv": 200}
"""Disk per recorded sample: nine float64 columns, or a CSV row of ``%.17g`` numbers."""
TRUTH_BYTES_PER_STEP = 112
"""Disk per 5 ms step of ``truth/<run_id>.npy`` (up to 14 float64 fields)."""
MEMORY_PER_SAMPLE = {".npy": 400, ".csv": 700}
"""Peak memory per recorded sample while one run is simulated and written."""
MEMORY_PER_STEP = 1000
"""Peak memory per 5 ms step of the closed-loop simulation."""
BASE_BYTES = 300_000_000
"""Memory of a generating process before its first run (imports, compiled maps)."""


def estimate(settings, suffix: str, workers: int) -> tuple[float, float]:
    """``(peak memory, disk)`` in bytes of generating ``settings`` with ``workers`` processes.

    Parameters
    ----------
    settings : bikeopt.data.synthetic.SynthSettings
    suffix : {".npy", ".csv"}
        (Anything else is estimated as CSV, the larger; the writer refuses it.)
    workers : int
    """
    n_rec = settings.duration * settings.sample_rate
    n_steps = n_rec / settings.up
    n_runs = settings.riders * len(settings.speeds) * len(settings.conditions)
    per_run_disk = n_rec * RECORD_BYTES.get(suffix, 200) + n_steps * TRUTH_BYTES_PER_STEP
    per_run_memory = n_rec * MEMORY_PER_SAMPLE.get(suffix, 700) + n_steps * MEMORY_PER_STEP
    parallel = max(1, min(workers, settings.riders))
    return BASE_BYTES + parallel * per_run_memory, n_runs * per_run_disk


def check_size(settings, suffix: str, workers: int, folder,
               fields: tuple = ("riders", "duration")) -> None:
    """Refuse a generation that would not fit in memory or on the disk of ``folder``.

    Parameters
    ----------
    settings : bikeopt.data.synthetic.SynthSettings
    suffix : {".npy", ".csv"}
    workers : int
        Processes generating at the same time.
    folder : str or Path
        Where the dataset goes.
    fields : tuple of str
        Names of the rider count and the duration in the error (``--riders``, ...): memory
        grows with the duration of a run, disk with riders times duration.

    Raises
    ------
    BikeoptInputError
        With the estimate and what is available.
    """
    memory, disk = estimate(settings, suffix, workers)
    n_runs = settings.riders * len(settings.speeds) * len(settings.conditions)
    what = (f"{n_runs:,} runs of {settings.duration:g} s at {settings.sample_rate:g} Hz "
            f"({max(1, min(workers, settings.riders))} at a time)")
    check_memory(fields[1], settings.duration, memory, what)
    if settings.riders > 1:
        check_disk(fields[0], settings.riders, disk, folder, what)
    check_disk(fields[1], settings.duration, disk, folder, what)
