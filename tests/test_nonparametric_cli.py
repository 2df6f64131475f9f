"""``bikeopt fir`` and ``bikeopt haptics``: files written, their contents, input errors."""

import json

import numpy as np
import pytest

from bikeopt import __version__
from bikeopt.cli.main import main
from bikeopt.data import load_dataset, synthetic
from bikeopt.data.resample import resample, step_mean
from bikeopt.nonparametric.store import FirResults


@pytest.fixture(scope="module")
def dataset_dir(tmp_path_factory):
    """Two riders at 3.6 m/s, both conditions, 30 s runs with the default noise."""
    settings = synthetic.default_settings("lateral", riders=2, speeds=(3.6,), duration=30.0)
    return synthetic.synthesize(settings, tmp_path_factory.mktemp("cli") / "data")


@pytest.fixture(scope="module")
def fir_out(dataset_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("fir") / "out"
    assert main(["fir", str(dataset_dir), "--out", str(out), "--no-progress"]) == 0
    return out


@pytest.mark.slow
def test_fir_writes_provenance_and_one_entry_per_run(fir_out, dataset_dir):
    summary = json.loads((fir_out / "fir.json").read_text())
    assert summary["bikeopt_version"] == __version__
    assert summary["dataset"]["path"] == str(dataset_dir)
    assert summary["settings"]["length"] == 3.08 and summary["taps"] == 3080
    dataset = load_dataset(dataset_dir)
    assert sorted(r["run_id"] for r in summary["runs"]) == sorted(r.run_id for r in dataset.runs)
    assert all(40.0 < r["fit_vaf_percent"]["delta"] <= 100.0 for r in summary["runs"])
    for name in ("fir-vaf.png", "mean-irfs-train.png", "rider-irfs-train-haptics-on.png"):
        assert (fir_out / "figures" / name).stat().st_size > 1000


@pytest.mark.slow
def test_fir_nonparametric_outputs_are_the_stored_median_irfs_convolved_with_w(fir_out,
                                                                              dataset_dir):
    summary = json.loads((fir_out / "fir.json").read_text())
    dataset = load_dataset(dataset_dir)
    rate, time, outputs = FirResults.open(fir_out).nonparametric()
    assert rate == 200.0 and time[1] - time[0] == pytest.approx(0.005)
    with np.load(fir_out / "irfs.npz") as irfs:
        for group in summary["groups"]:
            runs = dataset.select(subset=group["subset"], condition=group["condition"]).runs
            for run in runs:
                h = irfs[f"median/{group['subset']}/{group['condition']}/3.6/phi"]
                y = np.convolve(run["w"], h)[: run.n_samples] / run.sample_rate
                np.testing.assert_allclose(outputs[run.run_id]["phi"],
                                           resample(y, run.sample_rate, 200.0),
                                           rtol=0, atol=1e-9 * np.abs(y).max())
                # The perturbation is the models' zero-order-hold input: its step means.
                np.testing.assert_allclose(outputs[run.run_id]["w"],
                                           step_mean(run["w"], run.sample_rate, 200.0))


@pytest.mark.slow
def test_fir_reports_every_exclusion(dataset_dir, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["fir", str(dataset_dir), "--out", str(out), "--no-progress", "--no-figures",
                 "--threshold", "99.9"]) == 0
    printed = capsys.readouterr().out
    summary = json.loads((out / "fir.json").read_text())
    assert len(summary["exclusions"]) == 4 and summary["groups"] == []
    for e in summary["exclusions"]:
        assert e["vaf_percent"] < 99.9 and f"excluded {e['run_id']}: {e['reason']}" in printed
    assert len(summary["nonparametric"]["missing"]) == 4


@pytest.mark.slow
def test_haptics_report_and_figures(dataset_dir, tmp_path, capsys):
    out = tmp_path / "hap"
    assert main(["haptics", str(dataset_dir), "--out", str(out), "--no-progress"]) == 0
    report = json.loads((out / "haptics.json").read_text())
    (speed,) = report["speeds"]
    test = speed["psc_x_ttest"]
    assert test["dof"] == 2 and [s["n"] for s in test["samples"]] == [2, 2]
    assert speed["delay_ttest"]["dof"] == 1
    assert set(speed["delay_ms"]) == {"rider01", "rider02"}
    text = (out / "haptics.md").read_text()
    assert "t(2) = " in text and "| 3.6 |" in text
    assert "t(2) = " in capsys.readouterr().out
    for name in ("psc.png", "mean-irfs.png", "vaf-delay.png"):
        assert (out / "figures" / name).stat().st_size > 1000


def _error(argv, capsys):
    code = main(argv)
    err = capsys.readouterr().err
    return code, err


def test_fir_missing_dataset_is_a_one_line_error(tmp_path, capsys):
    code, err = _error(["fir", str(tmp_path / "nope"), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "DIR" in err and err.count("\n") == 1


def test_fir_unknown_default_dataset(tmp_path, capsys):
    code, err = _error(["fir", "default:bogus", "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "default:lateral" in err


def test_fir_out_must_not_be_a_file(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    code, err = _error(["fir", str(tmp_path), "--out", str(f)], capsys)
    assert code == 2 and "--out" in err


def test_fir_rejects_negative_np_rate(tmp_path, capsys):
    code, err = _error(["fir", str(tmp_path), "--out", str(tmp_path / "o"), "--np-rate", "-1"],
                       capsys)
    assert code == 2 and "--np-rate" in err


@pytest.mark.slow
def test_fir_rejects_unknown_output_names(dataset_dir, tmp_path, capsys):
    code, err = _error(["fir", str(dataset_dir), "--out", str(tmp_path / "o"),
                        "--outputs", "delta,yaw"], capsys)
    assert code == 2 and "outputs" in err


@pytest.mark.slow
def test_haptics_needs_both_conditions(dataset_dir, tmp_path, capsys):
    from bikeopt.data import write_dataset

    only_on = load_dataset(dataset_dir).select(condition="haptics-on")
    path = write_dataset(tmp_path / "on", only_on)
    code, err = _error(["haptics", str(path), "--out", str(tmp_path / "o"), "--no-progress"],
                       capsys)
    assert code == 2 and "conditions" in err
