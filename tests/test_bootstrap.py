"""The parametric bootstrap: reproducible from its seed, resumable after a kill, and its noise
estimate recovers the generator's levels (ground truth of the synthetic data)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from bikeopt.batch.bootstrap import run_bootstrap
from bikeopt.batch.executors import ExecutorSpec
from bikeopt.data import synthetic
from bikeopt.estimation import FitSettings, MeasuredSignals, fit
from bikeopt.estimation.noise import estimate_noise
from bikeopt.estimation.replay import Replay
from bikeopt.model.riders import vdrop
from bikeopt.thesis.conditions import lateral_problem


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    root = tmp_path_factory.mktemp("bootstrap")
    settings = synthetic.default_settings("lateral", riders=1, speeds=(2.8,), spread=0.0,
                                          conditions=("haptics-on",), duration=30.0, seed=4)
    folder = synthetic.synthesize(settings, root / "data", workers=1)
    problem = lateral_problem(vdrop(), "haptics-on", 2.8, data=MeasuredSignals(
        dataset=str(folder), rider="rider01")).with_estimator("oe-measured")
    result = fit(problem, FitSettings(starts=2))
    path = result.save(root / "fit.json")
    return root, result, path, settings


def test_the_noise_estimate_recovers_the_generators_levels(fitted):
    _, result, _, settings = fitted
    products = result.problem.data.prepare()
    cost, _ = result.problem.build(products)
    theta = np.array([result.estimates[g] for g in cost.free])
    noise = estimate_noise(Replay.of(result.problem, cost, products), theta, products)
    assert noise.remnant_std == pytest.approx(settings.remnant_std, rel=0.15)
    for channel, std in dict(settings.sensor_std).items():
        if channel in noise.sensor_std:
            assert noise.sensor_std[channel] == pytest.approx(std, rel=0.05), channel
    # The perturbation's own noise, under its pulses (robust to their edges).
    assert noise.input_std == pytest.approx(dict(settings.sensor_std)["w"], rel=0.05)
    # At the fit's rate the step means carry 1/5 of its variance (5 samples per 5 ms step).
    from bikeopt.estimation import parametric

    level = parametric.estimate(cost, theta)
    assert level.input_std == pytest.approx(dict(settings.sensor_std)["w"] / np.sqrt(5),
                                            rel=0.05)
    assert level.remnant_std == pytest.approx(settings.remnant_std, rel=0.15)


@pytest.mark.slow
def test_same_seed_same_replicates_whatever_the_split(fitted, tmp_path):
    _, result, _, _ = fitted
    a = run_bootstrap(result, tmp_path / "a", 6, seed=3, spec=ExecutorSpec(workers=1),
                      chunk=2)
    b = run_bootstrap(result, tmp_path / "b", 6, seed=3, spec=ExecutorSpec(workers=2),
                      chunk=3)
    c = run_bootstrap(result, tmp_path / "c", 6, seed=4, spec=ExecutorSpec(workers=1),
                      chunk=6)
    assert [r["x"] for r in a["rows"]] == [r["x"] for r in b["rows"]]
    assert [r["x"] for r in a["rows"]] != [r["x"] for r in c["rows"]]
    assert a["summary"]["n_replicates"] == 6


@pytest.mark.slow
def test_a_killed_bootstrap_resumes_to_the_same_replicates(fitted, tmp_path):
    _, result, path, _ = fitted
    reference = run_bootstrap(result, tmp_path / "ref", 8, seed=1,
                              spec=ExecutorSpec(workers=1), chunk=2)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "bikeopt.cli.main", "bootstrap", str(path), "--replicates",
           "8", "--seed", "1", "--chunk", "2", "--workers", "1", "--out", str(out)]
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        while proc.poll() is None and not list((out / "replicates").glob("chunk_*.json")):
            time.sleep(0.02)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    kept = sorted(p.name for p in (out / "replicates").glob("chunk_*.json"))
    assert 1 <= len(kept) < 4, "the kill must land part-way"
    assert subprocess.run(cmd, capture_output=True).returncode == 0
    again = json.loads((out / "bootstrap.json").read_text())
    assert [r["x"] for r in again["rows"]] == [r["x"] for r in reference["rows"]]


@pytest.mark.slow
def test_bootstrap_json_names_its_fit_and_data_and_a_changed_fit_is_not_resumed(fitted,
                                                                                 tmp_path):
    """bootstrap.json held only the problem's name: it now records the fit file (its path, the
    SHA-256 of its bytes), the fit's problem and settings and the data's identity; the chunks'
    digest covers the refits' IPOPT settings and the data."""
    import dataclasses
    import hashlib
    import io

    from bikeopt.batch.store import normalized
    from bikeopt.data.identity import dataset_identity
    from bikeopt.portable import resolve_path

    root, result, path, _ = fitted
    out = tmp_path / "boot"
    content = run_bootstrap(result, out, 2, seed=0, spec=ExecutorSpec(workers=1), chunk=2,
                            fit_file=path)
    stored = json.loads((out / "bootstrap.json").read_text())
    assert resolve_path(stored["fit_file"]["path"]).absolute() == path.absolute()
    assert stored["fit_file"]["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    assert stored["fit_file"]["result_sha256"] is None  # saved by fit(), not by a batch
    assert stored["problem"] == normalized(result.problem.to_dict())
    assert stored["settings"] == normalized(result.settings.to_dict())
    assert stored["data"]["dataset"]["digest"] == dataset_identity(root / "data").digest
    assert stored["data"]["name"] == str(root / "data")
    assert content["digest"] == stored["digest"]
    log = io.StringIO()
    run_bootstrap(result, out, 2, seed=0, spec=ExecutorSpec(workers=1), chunk=2, log=log)
    assert "(2 kept, 0 to compute)" in log.getvalue()
    other = dataclasses.replace(result, settings=result.settings.with_changes(
        ipopt=(("ipopt.max_iter", 2999),)))
    log = io.StringIO()
    changed = run_bootstrap(other, out, 2, seed=0, spec=ExecutorSpec(workers=1), chunk=2,
                            log=log)
    assert "(0 kept, 2 to compute)" in log.getvalue()
    assert changed["digest"] != content["digest"]


def test_an_output_that_is_a_file_is_refused_before_any_work(fitted, tmp_path, monkeypatch):
    """``--out FILE`` failed only when the first chunk was written."""
    import bikeopt.batch.bootstrap as module
    from bikeopt.cli.main import main
    from bikeopt.errors import BikeoptInputError

    _, result, path, _ = fitted
    (tmp_path / "afile").write_text("mine\n")

    def no_work(*args, **kwargs):
        raise AssertionError("the bootstrap started")

    monkeypatch.setattr(module, "open_pool", no_work)
    monkeypatch.setattr(type(result.problem.data), "prepare", no_work)
    with pytest.raises(BikeoptInputError, match=r"^out = .*afile'; expected a folder"):
        run_bootstrap(result, tmp_path / "afile", 4, spec=ExecutorSpec(workers=1))
    monkeypatch.setattr(module, "estimate_noise", no_work)
    assert main(["bootstrap", str(path), "--out", str(tmp_path / "afile")]) == 2
    assert (tmp_path / "afile").read_text() == "mine\n"
