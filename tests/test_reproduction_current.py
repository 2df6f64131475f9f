"""The committed reproduction counts on this machine (issue 22): every committed fit is current
here, and refits of a sample land on the committed numbers within the tolerance.

``results/reproduction`` was fitted on one machine; this one may dispatch NumPy's linear algebra
to another OpenBLAS kernel (CI runs this file a second time under another kernel). The
identities of data and code make every fit current; the refits check that they are right to.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from bikeopt.batch import ExecutorSpec, recheck
from bikeopt.thesis import reproduction

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "results" / "reproduction"


@pytest.fixture(scope="module")
def checked():
    plan = reproduction.plan(out=COMMITTED)
    return plan, reproduction.checks(plan)


@pytest.mark.slow
def test_every_committed_fit_is_current_here(checked):
    plan, state = checked
    lines = reproduction.status(state)
    rows = [c for part in state.values() for _, c in part]
    assert len(rows) == len(plan.tasks) == 288
    assert lines[0].startswith("288 of 288 fits stored and current"), "\n".join(lines)


@pytest.mark.slow
def test_refits_of_committed_fits_land_on_them(checked):
    plan, state = checked
    stored = [row for rows in reproduction.collect(plan, state).values() for row in rows]
    # One thesis-estimator fit of each kind of data: lateral (VDROP) and steering.
    sample = [next((t, r) for t, r in stored if t.task_id == task_id)
              for task_id in ("vdrop_haptics-on_2.8", "cocontraction_rider01_2.68")]
    comparisons = recheck.recheck(sample, ExecutorSpec(workers=2), progress=False)
    lines = recheck.report_lines(comparisons)
    assert all(c.agrees for c in comparisons), "\n".join(lines)
    # The measure itself: an estimate moved by a tenth of its standard deviation disagrees.
    task, result = sample[0]
    gain = next(iter(result.estimates))
    moved = dict(result.estimates)
    moved[gain] += 0.1 * recheck.standard_deviation(result, gain)
    shifted = recheck.compare(result, dataclasses.replace(result, estimates=moved))
    assert not shifted.agrees and shifted.estimate_sd[gain] == pytest.approx(0.1)
