"""Helpers shared by the subcommands: argument types that fail with a one-line message."""

from __future__ import annotations

import argparse


def float_list(text: str) -> list[float]:
    """Comma-separated floats, e.g. ``-111.62,1.8`` (use ``--opt=-1,...`` for a leading minus)."""
    try:
        return [float(part) for part in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a comma-separated list of numbers") from None


def speed_range(text: str) -> tuple[float, float, float]:
    """``START:STOP:STEP`` in m/s."""
    parts = text.split(":")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"{text!r} is not START:STOP:STEP")
    try:
        start, stop, step = (float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not START:STOP:STEP of numbers") from None
    if not step > 0 or not stop > start:
        raise argparse.ArgumentTypeError(f"{text!r}: need START < STOP and STEP > 0")
    return start, stop, step
