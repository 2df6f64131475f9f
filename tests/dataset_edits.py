"""Shared pieces of the stale-product tests: a problem file, and edits of a dataset's files
as a user might make them."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

PROBLEM = '''
from bikeopt.estimation import FitSettings, NonparametricOutputs
from bikeopt.model.riders import zero_delay
from bikeopt.thesis.conditions import lateral_problem

GRID = {{"speed": [3.6]}}
SETTINGS = FitSettings(starts=2)


def problem(speed=3.6):
    return lateral_problem(zero_delay(), "haptics-on", speed,
                           data=NonparametricOutputs(dataset={dataset!r}))
'''
"""A zero-delay problem file on ``{dataset}`` (fill it with ``str.format``), two starts."""


def checksum_less(folder: Path) -> Path:
    """Strip the manifest's checksums (as real recordings come), so run files can be edited."""
    manifest = json.loads((folder / "manifest.json").read_text())
    for run in manifest["runs"]:
        run.pop("sha256", None)
    (folder / "manifest.json").write_text(json.dumps(manifest, indent=1))
    return folder


def scale_outputs(folder: Path, run_id: str, factor: float) -> None:
    """Multiply one run file's measured outputs by ``factor`` in place."""
    path = folder / "runs" / f"{run_id}.npy"
    table = np.load(path)
    for name in ("phidot", "deltadot", "phi", "delta", "psi", "T_delta"):
        table[name] *= factor
    buf = io.BytesIO()
    np.save(buf, table, allow_pickle=False)
    path.write_bytes(buf.getvalue())
