"""Data products are addressed by content: an edited run file, a second dataset with the same
folder name and manifest, a damaged cache entry are never used silently (issue 12)."""

from __future__ import annotations

import io
import shutil

import pytest
from dataset_edits import PROBLEM, checksum_less, scale_outputs

from bikeopt.batch import ExecutorSpec, expand, run_batch
from bikeopt.cli.main import main
from bikeopt.data import synthetic
from bikeopt.data.identity import dataset_identity
from bikeopt.errors import BikeoptInputError
from bikeopt.estimation import NonparametricOutputs
from bikeopt.estimation.problemfile import load_problem_file
from bikeopt.nonparametric import FirResults
from bikeopt.products import obtain


@pytest.fixture()
def dataset(tmp_path):
    settings = synthetic.default_settings("lateral", riders=2, speeds=(3.6,), duration=20.0,
                                          conditions=("haptics-on",))
    return checksum_less(synthetic.synthesize(settings, tmp_path / "a" / "data", workers=1))


@pytest.mark.slow
def test_an_edited_run_file_changes_the_fit_and_resume_refits_it(dataset, tmp_path):
    problem_file = tmp_path / "p.py"
    problem_file.write_text(PROBLEM.format(dataset=str(dataset)))
    tasks = expand(load_problem_file(problem_file), figure=False)
    first = run_batch(tasks, tmp_path / "out", ExecutorSpec(workers=1), progress=False)
    rider = first.results[0].diagnostics["data"]["rider"]
    scale_outputs(dataset, f"{rider}_v3.6_haptics-on", 3.0)  # the fitted rider's own run
    log = io.StringIO()
    again = run_batch(tasks, tmp_path / "out", ExecutorSpec(workers=1), resume=True,
                      progress=False, log=log)
    assert again.resumed == 0 and again.done == 1
    assert "other data" in log.getvalue()
    before, after = first.results[0], again.results[0]
    assert after.diagnostics["data"]["dataset_identity"] != before.diagnostics["data"][
        "dataset_identity"]
    assert after.cost != pytest.approx(before.cost, rel=1e-3)


def test_two_datasets_with_the_same_name_and_manifest_share_no_product(dataset, tmp_path):
    twin = tmp_path / "b" / "data"
    shutil.copytree(dataset, twin)
    scale_outputs(twin, sorted(p.stem for p in (twin / "runs").glob("*.npy"))[0], 2.0)
    assert (twin / "manifest.json").read_bytes() == (dataset / "manifest.json").read_bytes()
    a = NonparametricOutputs(dataset=str(dataset)).prepare()
    b = NonparametricOutputs(dataset=str(twin)).prepare()
    assert a.dataset != b.dataset and a.fir != b.fir
    assert FirResults.open(a.fir).dataset_digest == dataset_identity(dataset).digest


def test_fir_results_of_another_dataset_are_refused(dataset, tmp_path):
    fir = tmp_path / "fir"
    assert main(["fir", str(dataset), "--out", str(fir), "--no-progress", "--no-figures"]) == 0
    digest = dataset_identity(dataset).digest
    assert FirResults.open(fir, digest).dataset_digest == digest
    scale_outputs(dataset, sorted(p.stem for p in (dataset / "runs").glob("*.npy"))[0], 2.0)
    with pytest.raises(BikeoptInputError, match="FIR results of the dataset fitted"):
        NonparametricOutputs(dataset=str(dataset), fir=str(fir)).prepare()


def test_a_damaged_fir_array_is_named_not_read(dataset, tmp_path):
    fir = tmp_path / "fir"
    assert main(["fir", str(dataset), "--out", str(fir), "--no-progress", "--no-figures"]) == 0
    path = fir / "nonparametric.npz"
    path.write_bytes(path.read_bytes()[:1000])
    with pytest.raises(BikeoptInputError, match="nonparametric.npz.*changed after it was"):
        FirResults.open(fir).nonparametric()
    (fir / "fir.json").write_text("{")
    with pytest.raises(BikeoptInputError, match="fir.json"):
        FirResults.open(fir)


def test_a_damaged_product_is_rebuilt_with_a_message(tmp_path, capsys):
    def make(folder):
        (folder / "a.txt").write_text("content")

    first = obtain("test", {"x": 1}, make, root=tmp_path)
    (first.folder / "a.txt").write_text("tampered")
    again = obtain("test", {"x": 1}, make, root=tmp_path, describe="the test product")
    err = capsys.readouterr().err
    assert "the test product" in err and "a.txt does not match its recorded SHA-256" in err
    assert (again.folder / "a.txt").read_text() == "content"
    other = obtain("test", {"x": 2}, make, root=tmp_path)
    assert other.folder != first.folder
