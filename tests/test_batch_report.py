"""The reproduction report: thesis transcription, Table 3.1 evaluation, table layout, estimate."""

from pathlib import Path

import numpy as np
import pytest

from bikeopt.cli.main import main
from bikeopt.data import synthetic
from bikeopt.estimation import FitSettings, NonparametricOutputs
from bikeopt.estimation.result import FitResult
from bikeopt.model.riders import vdrop
from bikeopt.thesis import published as thesis
from bikeopt.thesis import reproduction as report
from bikeopt.thesis.conditions import lateral_problem
from bikeopt.thesis.report import lateral_section

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"


def test_gains_removed_from_a_model_are_blank_in_the_thesis_tables():
    for table in (thesis.TABLE_3_2, thesis.TABLE_3_3, thesis.TABLE_3_4):
        for cond, speeds in table.items():
            for row in speeds.values():
                assert (row["value"]["K_Tdelta"] is None) == (cond == "no-torque-feedback")
    assert all(row["value"]["K_deltadot"] is None for row in thesis.TABLE_D_1.values())


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    root = tmp_path_factory.mktemp("reportdata")
    settings = synthetic.default_settings("lateral", riders=2, speeds=(3.6,), duration=20.0)
    dataset = synthetic.synthesize(settings, root / "data")
    assert main(["fir", str(dataset), "--out", str(root / "fir"), "--no-progress",
                 "--no-figures"]) == 0
    return NonparametricOutputs(dataset=str(dataset), fir=str(root / "fir"))


def test_validation_vafs_simulate_the_training_gains_on_the_validation_rider(tiny):
    problem = lateral_problem(vdrop(), "haptics-on", 3.6, data=tiny)
    gains = thesis.lateral_gains("3.4", "haptics-on", 3.6)
    got = report.validation_vafs(problem, gains)
    # Independently: the validation runs' targets against ClosedLoop.simulate at the gains.
    validation = NonparametricOutputs(dataset=tiny.dataset, fir=tiny.fir, subset="validation")
    runs, info = validation.load(3.6, ("phi", "delta", "psi"))
    train_rider = tiny.load(3.6, ("phi",))[1]["rider"]
    assert got["data"]["rider"] == info["rider"] != train_rider
    loop = problem.loop()
    for ch in ("phi", "delta", "psi"):
        num = den = 0.0
        for r in runs:
            y = r.targets[ch]
            num += np.sum((y - loop.simulate(r.w, gains)[ch]) ** 2)
            den += np.sum(y**2)
        assert got["vaf"][ch] == pytest.approx(100 * (1 - num / den), abs=1e-9)
    assert 50.0 < got["vaf"]["delta"] <= 100.0


def fake(condition, speed, estimates, seconds=60.0):
    return FitResult(
        problem=lateral_problem(vdrop(), condition, speed), settings=FitSettings(),
        estimates=estimates, fixed={}, units={}, cost=1e-4,
        cv_thesis={g: 0.0123 for g in estimates}, cv_asymptotic={}, std_asymptotic={},
        std_thesis={}, at_bound=(), vaf={"phi": 80.0, "delta": 97.0, "psi": 95.0}, starts=(),
        n_converged=1, n_at_best=1, rejected_starts=0, diagnostics={"wall_seconds": seconds})


def test_our_numbers_sit_beside_the_thesis_cell_of_the_same_condition_and_speed():
    part = report.PARTS[2]  # Table 3.4
    gains = ("K_phidot", "K_deltadot", "K_phi", "K_delta", "K_psi")
    result = fake("no-torque-feedback", 3.6, dict(zip(gains, [-1.5, 2.5, -3.5, 4.5, -5.5],
                                                      strict=True)))
    lines = lateral_section(part, thesis.TABLE_3_4, [(None, result)], [None])
    start = lines.index("### haptics on, without T_delta feedback")
    block = lines[start:lines.index("### haptics off, with T_delta feedback")]
    assert "| 3.6 | K_phidot | -22.08 | -1.50 | 33.58 | 123.00 |" in block
    assert "| 3.6 | K_Tdelta | - | - | - | - |" in block
    assert "| 3.6 | VAF_delta [%] | 79.27 | 97.00 |  |  |" in block
    other = lines[:start]  # the haptics-on block has no fit at 3.6
    assert "| 3.6 | K_phidot | -94.83 | - | - | 125.80 | - |" in other


def test_the_estimate_uses_the_stored_fits_times():
    plan = report.plan(PROBLEMS, "unused", only=["3.4"])
    first = plan.tasks[0]
    assert first.problem.condition == "haptics-on"
    found = {"vdrop_lateral": [(first, fake("haptics-on", 2.8, {"K_phi": -200.0}, 60.0))]}
    lines = report.estimate(plan, found, workers=2)
    # 11 fits left at 60 s each (the model's mean stands in for the untimed conditions).
    assert lines[0] == ("  Table 3.4 (vdrop_lateral): 1 of 12 fits stored, 11 to do, about "
                        "11 min of one core")
    assert lines[-1] == "estimated remaining wall time on 2 worker(s): about 6 min"


def test_unknown_parts_are_an_input_error():
    from bikeopt.errors import BikeoptInputError

    with pytest.raises(BikeoptInputError, match="--only"):
        report.plan(PROBLEMS, "unused", only=["3.9"])
