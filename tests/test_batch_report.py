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


def fake(condition, speed, estimates, seconds=60.0, **fields):
    return FitResult(
        problem=lateral_problem(vdrop(), condition, speed), settings=FitSettings(),
        estimates=estimates, fixed={}, units={}, cost=1e-4,
        cv_thesis={g: 0.0123 for g in estimates}, cv_asymptotic={}, std_asymptotic={},
        std_thesis={}, at_bound=(), vaf={"phi": 80.0, "delta": 97.0, "psi": 95.0}, starts=(),
        n_converged=1, n_at_best=1, rejected_starts=0, diagnostics={"wall_seconds": seconds},
        **fields)


def test_our_numbers_sit_beside_the_thesis_cell_of_the_same_condition_and_speed():
    part = report.PARTS[2]  # Table 3.4
    gains = ("K_phidot", "K_deltadot", "K_phi", "K_delta", "K_psi")
    result = fake("no-torque-feedback", 3.6, dict(zip(gains, [-1.5, 2.5, -3.5, 4.5, -5.5],
                                                      strict=True)),
                  interval_95={"K_phidot": (-2.0, -1.0)})
    lines = lateral_section(part, thesis.TABLE_3_4, [(None, result)], [None])
    start = lines.index("### haptics on, without T_delta feedback")
    block = lines[start:lines.index("### haptics off, with T_delta feedback")]
    assert "| 3.6 | K_phidot | -22.08 | -1.50 |  | [-2.00, -1.00] | 33.58 | 123.00 |" in block
    assert "| 3.6 | K_Tdelta | - | - |  |  | - | - |" in block
    assert "| 3.6 | VAF_delta [%] | 79.27 | 97.00 |  |  |  |  |" in block
    other = lines[:start]  # the haptics-on block has no fit at 3.6
    assert "| 3.6 | K_phidot | -94.83 | - |  |  | - | 125.80 | - |" in other


def test_the_estimate_uses_the_stored_fits_times():
    plan = report.plan(PROBLEMS, "unused", only=["3.4"], recovery=False)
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


def test_the_plan_adds_the_other_estimators_and_the_tables_keep_the_own_one():
    plan = report.plan(PROBLEMS, "unused", only=["3.4"])
    assert len(plan.tasks) == 3 * 12 and len(plan.tables) == 12
    own = [t for t in plan.tasks if t.task_id in plan.tables]
    assert {t.problem.estimator for t in own} == {"thesis"}
    others = [t for t in plan.tasks if t.task_id not in plan.tables]
    assert sorted({t.problem.estimator for t in others}) == ["oe-measured", "oe-nonparametric"]
    # Same grid points, and the same runs: only the estimator differs.
    assert sorted([(t.problem.condition, t.problem.speed) for t in own] * 2) == sorted(
        (t.problem.condition, t.problem.speed) for t in others)


def test_recovery_cells_are_the_errors_against_the_truth():
    from types import SimpleNamespace

    from bikeopt.thesis.recovery import recovery_section

    truth = {"K_phidot": -10.0, "K_delta": 40.0}
    plain = fake("haptics-on", 2.8, {"K_phidot": -12.0, "K_delta": 41.0},
                 interval_95={"K_phidot": (-13.0, -11.0), "K_delta": (39.0, 43.0)})
    corrected = fake("haptics-on", 2.8, {"K_phidot": -12.0, "K_delta": 41.0},
                     interval_95={"K_phidot": (-11.0, -9.0), "K_delta": (39.0, 43.0)},
                     estimate_corrected={"K_phidot": -10.5, "K_delta": 40.2})
    corrected = corrected.__class__(**{**corrected.__dict__, "problem": corrected.problem
                                       .with_estimator("oe-nonparametric")})
    part = report.PARTS[2]
    plan = SimpleNamespace(parts=(part,))
    lines = recovery_section(plan, {part.stem: [(None, plain), (None, corrected)]},
                             {part.stem: [truth, truth]})
    # (-12 - -10) / 10 = -20 %, (41 - 40) / 40 = +2.5 %; corrected -5 %, +0.5 %.
    assert "| haptics on, with T_delta feedback | 2.8 | thesis | -20.0 (0/1) | +2.5 (1/1) |" \
        in lines
    assert ("| haptics on, with T_delta feedback | 2.8 | oe-nonparametric | -20.0 → -5.0 (1/1) "
            "| +2.5 → +0.5 (1/1) |") in lines


def test_tables_keep_estimators_apart_and_show_the_corrected_estimate(tmp_path):
    from bikeopt.batch.outputs import write_outputs

    thesis_fit = fake("haptics-on", 2.8, {"K_phi": -250.0},
                      interval_95={"K_phi": (-240.0, -220.0)},
                      estimate_corrected={"K_phi": -230.0})
    oe = fake("haptics-on", 2.8, {"K_phi": -226.0}, interval_95={"K_phi": (-236.0, -216.0)})
    oe = oe.__class__(**{**oe.__dict__, "problem": oe.problem.with_estimator("oe-measured")})
    paths = write_outputs([thesis_fit, oe], tmp_path, figures=False)
    assert sorted(p.name for p in paths) == [
        "table_vdrop__oe-measured.csv", "table_vdrop__oe-measured.md",
        "table_vdrop__thesis.csv", "table_vdrop__thesis.md"]
    thesis_md = (tmp_path / "table_vdrop__thesis.md").read_text()
    assert "| 2.8 | K_phi | -250.00 | -230.00 | -240.00 | -220.00 | 123.00 |" in thesis_md
    oe_md = (tmp_path / "table_vdrop__oe-measured.md").read_text()
    assert "| 2.8 | K_phi | -226.00 | -236.00 | -216.00 | 123.00 |" in oe_md
