"""The limits bikeopt enforces on its inputs, with their reasons (listed in docs/limits.md).

- forward speeds of simulations and eigenvalue analyses;
- physical plausibility ranges of every recorded channel: a value outside is a broken sensor,
  a unit mistake or a crash, never a measurement a rider-control model can use;
- memory and disk estimates, so that a command refuses a job that cannot fit before it starts
  (the constants are measured; the commands that measured them are in docs/limits.md).
"""

from __future__ import annotations

import math
import os
import shutil
from pathlib import Path

from bikeopt.errors import BikeoptInputError, require_finite

MAX_SPEED = 20.0
"""Fastest forward speed [m/s] (72 km/h). The linear Whipple model neglects tyre slip and air
drag, both large at racing speeds, and every rider model here was identified between 2.68 and
5.7 m/s; beyond 20 m/s results would be extrapolation without meaning."""

PLAUSIBLE = {
    "w/lateral": (1000.0, "N", "about the weight of bicycle and rider, a pull that would throw "
                  "the rider off; experiments pull with 60-140 N"),
    "w/steering": (100.0, "N m", "twice the steer torque a strong rider can exert; "
                   "experiments use 5 N m pulses"),
    "phidot": (10.0, "rad/s", "a bicycle falling over from upright reaches about 3 rad/s"),
    "deltadot": (30.0, "rad/s", "three times the fastest human steering movements"),
    "phi": (math.pi / 2, "rad", "at 90 degrees of roll the bicycle lies on the ground"),
    "delta": (math.pi, "rad", "half a turn of the handlebar; mechanical stops are near 1.5 rad"),
    "psi": (1000.0, "rad", "about 160 full turns of unwrapped heading"),
    "T_delta": (100.0, "N m", "twice the steer torque a strong rider can exert"),
    "speed": (30.0, "m/s", "108 km/h, far above any perturbation experiment"),
}
"""Largest plausible absolute value of each channel: ``(limit, unit, reason)``. ``w`` depends on
the perturbation kind (``w/lateral``, ``w/steering``)."""


def plausible_limit(channel: str, kind: str = "lateral") -> tuple[float, str, str]:
    """``(limit, unit, reason)`` of a channel (:data:`PLAUSIBLE`).

    Parameters
    ----------
    channel : str
        A signal of :data:`bikeopt.data.format.SIGNALS`.
    kind : {"lateral", "steering"}
        The perturbation kind (it sets the unit and limit of ``w``).

    Returns
    -------
    limit : float
    unit, reason : str
    """
    return PLAUSIBLE[f"w/{kind}" if channel == "w" else channel]


def check_speed(field: str, value: float, allow_zero: bool = False,
                where: str | None = None) -> float:
    """A forward speed in ``(0, MAX_SPEED]`` m/s (``[0, MAX_SPEED]`` with ``allow_zero``).

    Simulations need ``v > 0``: at rest steering produces no roll moment, so no rider can
    balance, and the models describe forward riding only. Eigenvalues exist at ``v = 0``.

    Parameters
    ----------
    field : str
        The option, for the error.
    value : float
        The speed [m/s].
    allow_zero : bool
        Accept ``v = 0``.
    where : str, optional
        Context of the error.

    Returns
    -------
    float
    """
    v = require_finite(field, value, where)
    low_ok = v >= 0 if allow_zero else v > 0
    if not (low_ok and v <= MAX_SPEED):
        low = "0 <=" if allow_zero else "0 <"
        why = "" if allow_zero else "; at rest no rider can balance"
        raise BikeoptInputError(field, value, f"{low} v <= {MAX_SPEED:g} m/s (forward riding"
                                f"{why}; above {MAX_SPEED:g} m/s the linear model does not "
                                "hold; docs/limits.md)", where)
    return v


def memory_budget() -> int:
    """Bytes a single job may plan to use: half the memory the system reports available.

    That is half of ``MemAvailable`` of /proc/meminfo, or 4 GiB where it is unknown.

    Returns
    -------
    int
    """
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024 // 2
    except (OSError, ValueError, IndexError):
        pass
    return 4 * 2**30


def free_disk(path) -> int:
    """Free bytes on the file system that holds ``path`` (or its nearest existing folder).

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    int
    """
    p = Path(os.path.abspath(path))
    while not p.exists() and p != p.parent:
        p = p.parent
    try:
        return shutil.disk_usage(p).free
    except OSError:
        return 2**62


def size_text(n: float) -> str:
    """Bytes for a message, in decimal units: ``"23.4 GB"``.

    Parameters
    ----------
    n : float
        Bytes.

    Returns
    -------
    str
    """
    if n < 1000:
        return f"{int(n)} B"
    for unit in ("kB", "MB", "GB", "TB"):
        n /= 1000.0
        if n < 1000:
            return f"{n:.3g} {unit}"
    return f"{n / 1000.0:.3g} PB"


def check_memory(field: str, value, memory: float, what: str) -> None:
    """Refuse a job whose estimated peak memory exceeds :func:`memory_budget`.

    Parameters
    ----------
    field : str
        The option that sets the size.
    value : object
        Its value.
    memory : float
        Estimated peak memory [bytes].
    what : str
        The job, for the message (``"2e9 steps of 5 ms"``).
    """
    budget = memory_budget()
    if not memory <= budget:
        raise BikeoptInputError(field, value, f"a smaller job: {what} need about "
                                f"{size_text(memory)} of memory, more than the "
                                f"{size_text(budget)} available (half the free memory)")


def check_disk(field: str, value, disk: float, folder, what: str) -> None:
    """Refuse a job that would write more than the free space on the disk of ``folder``.

    Parameters
    ----------
    field : str
        The option that sets the size.
    value : object
        Its value.
    disk : float
        Estimated bytes written.
    folder : str or Path
        Where the output goes.
    what : str
        The job, for the message.
    """
    free = free_disk(folder)
    if not disk <= free:
        raise BikeoptInputError(field, value, f"a smaller job: {what} write about "
                                f"{size_text(disk)}, more than the {size_text(free)} free on "
                                f"the disk of {os.path.abspath(folder)}")


def check_fits(field: str, value, memory: float, disk: float, folder, what: str) -> None:
    """:func:`check_memory` and :func:`check_disk` for one option.

    Parameters
    ----------
    field : str
    value : object
    memory, disk : float
        Estimated peak memory and bytes written.
    folder : str or Path
    what : str
    """
    check_memory(field, value, memory, what)
    check_disk(field, value, disk, folder, what)
