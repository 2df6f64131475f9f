"""Figures of bikeopt, one module per topic; all use matplotlib's non-interactive Agg backend."""

from __future__ import annotations

import io
import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402

from bikeopt.io import atomic_write_bytes, check_target  # noqa: E402


def render(fig, fmt: str = "png") -> bytes:
    """The figure's image bytes (and the figure closed).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    fmt : str
        Image format matplotlib knows (``png``, ``pdf``, ``svg``, ...).

    Returns
    -------
    bytes
    """
    buf = io.BytesIO()
    try:
        fig.savefig(buf, dpi=120, bbox_inches="tight", format=fmt)
    finally:
        plt.close(fig)
    return buf.getvalue()


def save(fig, path: str | os.PathLike, field: str = "output file") -> Path:
    """Save ``fig`` to ``path`` (folders created, written atomically) and close it.

    The file is written by the rules of :mod:`bikeopt.io`: links, folders and devices are never
    replaced, and an existing file only where overwriting is allowed.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure; closed afterwards.
    path : str or os.PathLike
        Destination; its suffix gives the format (default PNG), at 120 dpi.
    field : str
        Named in errors (``--plot``).

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    check_target(path, field=field)  # refused before the figure is rendered
    return atomic_write_bytes(path, render(fig, path.suffix.lstrip(".") or "png"), field=field)
