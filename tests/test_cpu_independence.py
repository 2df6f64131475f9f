"""The same answers on every machine (issue 22): identities that survive the CPU, fingerprints
compared within a tolerance, records without the making machine's paths.

The bytes of generated data and of everything computed from them depend on the OpenBLAS kernel
NumPy and SciPy dispatch to (measured in :mod:`bikeopt.data.fingerprint`). These tests run the
generator and a short fit under two kernels in subprocesses and compare within the tolerance,
check that a generated dataset is identified by its recipe and that a truly changed one is not,
and that no committed result holds an absolute path.
"""

from __future__ import annotations

import io
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from dataset_edits import PROBLEM, scale_outputs

from bikeopt.batch import ExecutorSpec, expand, run_batch
from bikeopt.batch.store import TaskStore
from bikeopt.data import dataset_digest, dataset_identity, synthetic
from bikeopt.data.default import resampled_product
from bikeopt.data.fingerprint import RTOL, disagreement, signal_fingerprint
from bikeopt.estimation.problemfile import load_problem_file
from bikeopt.portable import portable_path, resolve_path
from bikeopt.runtime import cache_root

ROOT = Path(__file__).resolve().parents[1]

SCRIPT = r"""
import json, sys
from pathlib import Path
from bikeopt.data import dataset_identity, load_dataset, synthetic
from bikeopt.data.fingerprint import fingerprint
from bikeopt.estimation import FitSettings, NonparametricOutputs, fit
from bikeopt.model.riders import zero_delay
from bikeopt.runtime import blas_kernels
from bikeopt.thesis.conditions import lateral_problem

out = Path(sys.argv[1])
settings = synthetic.default_settings("lateral", riders=2, speeds=(3.6,), duration=20.0,
                                      conditions=("haptics-on",))
folder = synthetic.synthesize(settings, out / "data", workers=1)
identity = dataset_identity(folder)
problem = lateral_problem(zero_delay(), "haptics-on", 3.6,
                          data=NonparametricOutputs(dataset=str(folder)))
products = problem.data.prepare()
result = fit(problem, FitSettings(starts=2), cost=problem.build(products)[0])
print(json.dumps({
    "kernels": blas_kernels(), "identity": identity.digest, "basis": identity.basis,
    "fir": products.fir_identity, "fir_fingerprint": products.fir_fingerprint,
    "runs": {r.run_id: fingerprint({"time": r.time, **r.signals})
             for r in load_dataset(folder).runs},
    "cost": result.cost, "estimates": result.estimates, "std": result.std_asymptotic}))
"""


def second_kernel() -> str:
    """``Sandybridge``, or ``Prescott`` where this OpenBLAS does not offer it (as .ci/run)."""
    probe = ("import numpy, scipy.linalg; from bikeopt.runtime import blas_kernels; "
             "print(blas_kernels())")
    env = dict(os.environ, OPENBLAS_CORETYPE="Sandybridge")
    shown = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True,
                           text=True, check=True).stdout
    return "Sandybridge" if "Sandybridge" in shown else "Prescott"


def run_under(kernel: str | None, folder: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_CORETYPE"}
    if kernel:
        env["OPENBLAS_CORETYPE"] = kernel
    env["BIKEOPT_CACHE"] = str(folder / "cache")  # nothing shared: both compute everything
    done = subprocess.run([sys.executable, "-c", SCRIPT, str(folder)], env=env,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_generator_and_a_fit_agree_under_two_openblas_kernels(tmp_path):
    kernel = second_kernel()
    a = run_under(None, tmp_path / "default")
    b = run_under(kernel, tmp_path / "other")
    assert a["kernels"] != b["kernels"], (a["kernels"], b["kernels"])  # truly two kernels
    # What the data are does not depend on the kernel ...
    assert a["basis"] == b["basis"] == "recipe"
    assert a["identity"] == b["identity"] and a["fir"] == b["fir"]
    # ... and the numbers agree within the tolerance the identities promise.
    assert sorted(a["runs"]) == sorted(b["runs"])
    for run_id in a["runs"]:
        assert not disagreement(a["runs"][run_id], b["runs"][run_id]), run_id
    for role in ("irfs", "nonparametric"):
        assert not disagreement(a["fir_fingerprint"][role], b["fir_fingerprint"][role]), role
    assert b["cost"] == pytest.approx(a["cost"], rel=1e-8)
    for gain, value in a["estimates"].items():
        assert abs(b["estimates"][gain] - value) <= 1e-3 * a["std"][gain], gain


# -- fingerprints ----------------------------------------------------------------------------

def test_a_fingerprint_sees_small_changes_of_any_shape_and_ignores_rounding():
    rng = np.random.default_rng(3)
    x = rng.standard_normal(60_000)
    fp = signal_fingerprint(x)
    rms = fp[1]
    # Rounding noise of the size different BLAS kernels produce (2e-16 of the RMS) agrees.
    assert not disagreement({"x": fp}, {"x": signal_fingerprint(x * (1 + 2e-16))})
    # One sample moved by 1e-6 of the RMS, the samples permuted, the run reversed: all seen,
    # though a permutation keeps the mean and the RMS exactly.
    nudged = x.copy()
    nudged[12_345] += 1e-6 * rms
    for changed in (nudged, rng.permutation(x), x[::-1]):
        assert "x projection" in disagreement({"x": fp}, {"x": signal_fingerprint(changed)})
    # A change just inside and just outside the tolerance (a constant offset moves the mean).
    assert not disagreement({"x": fp}, {"x": signal_fingerprint(x + 0.5 * RTOL * rms)})
    assert "x mean" in disagreement({"x": fp}, {"x": signal_fingerprint(x + 3 * RTOL * rms)})


# -- dataset identity ------------------------------------------------------------------------

@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    settings = synthetic.default_settings("lateral", riders=2, speeds=(3.6,), duration=20.0,
                                          conditions=("haptics-on",))
    return synthetic.synthesize(settings, tmp_path_factory.mktemp("gen") / "data", workers=1)


def copy_of(folder: Path, to: Path) -> Path:
    import shutil

    return Path(shutil.copytree(folder, to))


def manifest_of(folder: Path) -> dict:
    return json.loads((folder / "manifest.json").read_text())


def test_a_generated_dataset_is_identified_by_its_recipe(generated, tmp_path):
    identity = dataset_identity(generated)
    assert identity.basis == "recipe" and identity.fingerprint["count"] == 2
    # Other bytes from the same recipe (what another CPU writes): the same identity. Made here
    # by rewriting a run with a change of the size of rounding, its hash updated.
    other = copy_of(generated, tmp_path / "other")
    manifest = manifest_of(other)
    entry = manifest["runs"][0]
    path = other / entry["file"]
    table = np.load(path)
    table["phi"] = table["phi"] * (1 + 4e-16) + 1e-19
    buf = io.BytesIO()
    np.save(buf, table, allow_pickle=False)
    path.write_bytes(buf.getvalue())
    import hashlib

    entry["sha256"] = hashlib.sha256(buf.getvalue()).hexdigest()
    (other / "manifest.json").write_text(json.dumps(manifest, indent=1))
    assert dataset_digest(other) != dataset_digest(generated)  # other bytes ...
    assert dataset_identity(other).digest == identity.digest  # ... same data
    # A truly changed run whose hash was updated too: caught by its fingerprint, so the
    # dataset is identified by content and differs.
    scale_outputs(other, entry["run_id"], 1.001)
    entry["sha256"] = hashlib.sha256(path.read_bytes()).hexdigest()
    (other / "manifest.json").write_text(json.dumps(manifest, indent=1))
    changed = dataset_identity(other)
    assert changed.basis == "content" and changed.digest != identity.digest


def test_a_dataset_without_hashes_or_fingerprints_is_identified_by_content(generated, tmp_path):
    for key in ("sha256", "fingerprint"):
        other = copy_of(generated, tmp_path / key)
        manifest = manifest_of(other)
        for run in manifest["runs"]:
            run.pop(key)
        (other / "manifest.json").write_text(json.dumps(manifest, indent=1))
        identity = dataset_identity(other)
        assert identity.basis == "content" and identity.fingerprint is None, key
        assert identity.digest == dataset_digest(other)


def test_a_resampled_copy_is_identified_by_its_recipe(generated, tmp_path):
    product = resampled_product(generated, 200.0, cache=tmp_path / "cache")
    identity = dataset_identity(product.folder)
    assert identity.basis == "recipe"
    assert manifest_of(product.folder)["generator"]["source"] == dataset_identity(
        generated).digest


def test_the_manifest_refuses_a_malformed_fingerprint(generated, tmp_path):
    from bikeopt.data.manifest import read_manifest
    from bikeopt.errors import BikeoptInputError

    other = copy_of(generated, tmp_path / "bad")
    manifest = manifest_of(other)
    manifest["runs"][1]["fingerprint"]["phi"] = [0.0, -1.0, 0.0]
    (other / "manifest.json").write_text(json.dumps(manifest, indent=1))
    with pytest.raises(BikeoptInputError, match=r"runs\[1\]\.fingerprint\.phi.*rms >= 0"):
        read_manifest(other)


# -- resume and status -----------------------------------------------------------------------

@pytest.mark.slow
def test_a_fit_from_another_cpu_is_current_and_a_code_edit_is_named_first(generated, tmp_path,
                                                                          monkeypatch):
    (tmp_path / "p.py").write_text(PROBLEM.format(dataset=str(generated)))
    tasks = expand(load_problem_file(tmp_path / "p.py"), figure=False)
    first = run_batch(tasks, tmp_path / "out", ExecutorSpec(workers=1), progress=False)
    assert first.done == 1
    store = TaskStore(tmp_path / "out")
    path = store.result_path(tasks[0].task_id)
    record = json.loads(path.read_text())
    data = record["provenance"]["data"]
    assert data["dataset"]["basis"] == "recipe"
    products = tasks[0].problem.data.prepare()
    assert store.check(tasks[0], products).state == "done"
    # What another CPU records: the same identities, fingerprints a rounding apart.
    for stats in data["dataset"]["fingerprint"]["signals"].values():
        stats[2] *= 1 + 1e-13
    path.write_text(json.dumps(record))
    _rechecksum(store, tasks[0], path)
    assert store.check(tasks[0], products).state == "done"
    # Fingerprints that differ beyond the tolerance: other data, said so.
    for stats in data["dataset"]["fingerprint"]["signals"].values():
        stats[2] *= 1 + 1e-6
    path.write_text(json.dumps(record))
    _rechecksum(store, tasks[0], path)
    check = store.check(tasks[0], products)
    assert check.state == "changed" and "same recipe differs here" in check.reason
    # Code edited and data different: the code is the reason given (it refits everything).
    monkeypatch.setattr("bikeopt.batch.store.code_identity", lambda: "0.1.0+" + "e" * 64)
    check = store.check(tasks[0], products)
    assert check.state == "changed" and "other bikeopt code" in check.reason


def _rechecksum(store, task, path):
    """Store ``path``'s edited record again with its checksum (as a batch would write it)."""
    record = json.loads(path.read_text())
    record["provenance"].pop("batch", None)
    store.save_result(task, record)


def test_a_record_of_the_older_form_is_refit_with_that_reason(generated, tmp_path):
    from bikeopt.estimation.experiment import DataProducts

    products = DataProducts(dataset="d" * 64, path=str(generated), fir="")
    why = products.disagreement({"dataset_digest": "d" * 64, "fir_digest": "f" * 64})
    assert "older form" in why


# -- portable records ------------------------------------------------------------------------

def test_paths_are_recorded_relative_to_their_anchor(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    inside = cache_root() / "products" / "fir" / "abc"
    assert portable_path(inside) == "cache:products/fir/abc"
    assert resolve_path("cache:products/fir/abc") == inside
    problems = resolve_path("bikeopt.problems:vdrop_lateral.py")
    assert problems.is_file() and portable_path(problems) == "bikeopt.problems:vdrop_lateral.py"
    (tmp_path / "mine").mkdir()
    assert portable_path(tmp_path / "mine" / "p.py") == "mine/p.py"
    assert resolve_path("/old/absolute/record") == Path("/old/absolute/record")


ABSOLUTE = re.compile(r"(?<![\w.:/-])/(?:root|home|Users|tmp|work|var|opt|mnt|srv|usr|private)"
                      r"/")


def test_no_committed_result_holds_an_absolute_path():
    listed = subprocess.run(["git", "ls-files", "results"], cwd=ROOT, capture_output=True,
                            text=True)
    files = (listed.stdout.split() if listed.returncode == 0
             else [str(p.relative_to(ROOT)) for p in (ROOT / "results").rglob("*")])
    found = []
    for rel in files:
        path = ROOT / rel
        if not path.is_file() or path.suffix not in (".json", ".jsonl", ".md", ".txt", ".csv"):
            continue
        text = path.read_text(errors="replace")
        hit = ABSOLUTE.search(text) or (str(ROOT) in text and re.search(re.escape(str(ROOT)),
                                                                      text))
        if hit:
            found.append(f"{rel}: ...{text[max(0, hit.start() - 40):hit.end() + 40]}...")
    assert not found, "\n".join(found[:10]) + f"\n({len(found)} files)"


def test_a_record_written_before_portable_paths_still_loads_and_is_refit():
    """A committed fit of 17da085 (absolute paths, data by content digest)."""
    from bikeopt.estimation.experiment import DataProducts
    from bikeopt.estimation.result import FitResult

    path = Path(__file__).parent / "data" / "fit_record_before_issue22.json"
    result = FitResult.load(path)
    assert result.estimates["K_phi"] == pytest.approx(-250.0)
    recorded = result.diagnostics["data"]["path"]
    assert recorded.startswith("/") and resolve_path(recorded) == Path(recorded)
    current = DataProducts(dataset=result.provenance["data"]["dataset_digest"], path="", fir="")
    assert "older form" in current.disagreement(result.provenance["data"])
