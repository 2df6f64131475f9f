"""Batches that really fit: kill and resume, Dask against local, failing and crashing tasks,
corrupt task files.

Every batch here fits the same tiny problems (zero delay model, 2 starts, 20 s of synthetic
data of 2 riders), so any two runs of a task must give bit-identical numbers: the reference is an
uninterrupted local run, compared through each result's checksum of its deterministic content
(estimates, costs, CVs, VAFs, every start) and through the estimates themselves.
"""

import dataclasses
import io
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bikeopt.batch import ExecutorSpec, expand, result_digest, run_batch
from bikeopt.batch.tasks import Task
from bikeopt.cli.main import main
from bikeopt.data import synthetic
from bikeopt.estimation import FitSettings, IdentificationProblem, NonparametricOutputs
from bikeopt.estimation.problemfile import load_problem_file
from bikeopt.model.riders import zero_delay
from bikeopt.thesis.conditions import lateral_problem

SPEEDS = (2.8, 3.6, 4.7, 5.7)

PROBLEM = '''
from bikeopt.estimation import FitSettings, NonparametricOutputs
from bikeopt.model.riders import zero_delay
from bikeopt.thesis.conditions import lateral_problem

GRID = {{"speed": {speeds!r}}}
SETTINGS = FitSettings(starts=2)


def problem(condition="haptics-on", speed=2.8):
    return lateral_problem(zero_delay(), condition, speed,
                           data=NonparametricOutputs(dataset={dataset!r}, fir={fir!r}))
'''


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """A 2-rider synthetic lateral dataset (20 s runs) and its ``bikeopt fir`` outputs."""
    root = tmp_path_factory.mktemp("batchdata")
    settings = synthetic.default_settings("lateral", riders=2, speeds=SPEEDS, duration=20.0)
    dataset = synthetic.synthesize(settings, root / "data")
    fir = root / "fir"
    assert main(["fir", str(dataset), "--out", str(fir), "--no-progress", "--no-figures"]) == 0
    return NonparametricOutputs(dataset=str(dataset), fir=str(fir))


def write_problem(path: Path, data: NonparametricOutputs, speeds=SPEEDS) -> Path:
    path.write_text(PROBLEM.format(speeds=list(speeds), dataset=data.dataset, fir=data.fir))
    return path


@pytest.fixture(scope="module")
def reference(data, tmp_path_factory):
    """An uninterrupted local run of the 4 tasks: task id -> checksum."""
    root = tmp_path_factory.mktemp("reference")
    tasks = expand(load_problem_file(write_problem(root / "tiny.py", data)), figure=False)
    summary = run_batch(tasks, root / "out", ExecutorSpec(workers=2), progress=False)
    assert summary.done == len(SPEEDS) and not summary.failed
    assert all(r.succeeded for r in summary.results)
    return {"out": root / "out", "digests": digests(root / "out"),
            "estimates": {i: r.estimates for i, r in zip(summary.task_ids, summary.results,
                                                          strict=True)}}


def digests(out: Path) -> dict:
    return {p.stem: result_digest(json.loads(p.read_text()))
            for p in sorted((out / "fits").glob("*.json")) if not p.name.endswith(".failed.json")}


@pytest.mark.slow
def test_killed_batch_resumes_to_identical_results(data, reference, tmp_path):
    problem = write_problem(tmp_path / "tiny.py", data)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "bikeopt.cli.main", "run", str(problem), "--out", str(out),
           "--workers", "1", "--no-figures", "--no-progress"]
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        while proc.poll() is None and not list((out / "fits").glob("*.json")):
            time.sleep(0.02)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the parent and its worker, mid-batch
        proc.wait()
    before = {p.name: (p.read_bytes(), p.stat().st_mtime_ns)
              for p in (out / "fits").glob("*.json")}
    assert 1 <= len(before) < len(SPEEDS), "the kill must land part-way through the batch"

    tasks = expand(load_problem_file(problem), figure=False)
    log = io.StringIO()
    summary = run_batch(tasks, out, ExecutorSpec(workers=1), resume=True, progress=False,
                        log=log)
    # Nothing finished before the kill is done again, everything else is done exactly once.
    assert summary.resumed == len(before)
    assert summary.done == len(SPEEDS) - len(before) and not summary.failed
    assert not summary.redone, log.getvalue()
    for name, (content, mtime) in before.items():
        path = out / "fits" / name
        assert path.read_bytes() == content and path.stat().st_mtime_ns == mtime
    assert digests(out) == reference["digests"]
    assert not list((out / "fits").glob(".*tmp*"))


def processes_of_group(pgid: int) -> list[int]:
    """Live (not zombie) processes of process group ``pgid``, from /proc."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":
            found.append(int(entry.name))
    return found


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
@pytest.mark.slow
def test_workers_exit_when_the_parent_is_killed_and_resume_completes(data, reference, tmp_path):
    """Issue 14: SIGKILL of the parent of a two-worker batch leaves no worker behind after
    10 s, and ``--resume`` then completes the batch with results identical to an uninterrupted
    run."""
    problem = write_problem(tmp_path / "tiny.py", data)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "bikeopt.cli.main", "run", str(problem), "--out", str(out),
           "--workers", "2", "--no-figures", "--no-progress"]
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        while proc.poll() is None and not list((out / "fits").glob("*.json")):
            time.sleep(0.02)
        assert len(processes_of_group(proc.pid)) >= 3, "the parent and both workers run"
        os.kill(proc.pid, signal.SIGKILL)  # the parent only
        proc.wait()
        deadline = time.monotonic() + 10.0
        while processes_of_group(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.1)
        left = processes_of_group(proc.pid)
    finally:
        for pid in processes_of_group(proc.pid):
            os.kill(pid, signal.SIGKILL)
    assert not left, f"worker processes {left} outlived their parent by 10 s"
    assert main(["run", str(problem), "--out", str(out), "--resume", "--workers", "2",
                 "--no-figures", "--no-progress"]) == 0
    assert digests(out) == reference["digests"]


@pytest.mark.slow
def test_dask_local_cluster_with_two_workers_matches_the_local_run(data, reference, tmp_path):
    tasks = expand(load_problem_file(write_problem(tmp_path / "tiny.py", data)), figure=False)
    summary = run_batch(tasks, tmp_path / "out", ExecutorSpec(workers=2, scheduler="local"),
                        progress=False)
    assert "LocalCluster" in summary.executor and summary.done == len(SPEEDS)
    assert digests(tmp_path / "out") == reference["digests"]
    for task_id, result in zip(summary.task_ids, summary.results, strict=True):
        assert result.estimates == reference["estimates"][task_id]
    workers = {json.loads(p.read_text())["provenance"]["batch"]["worker"]
               for p in (tmp_path / "out" / "fits").glob("*.json")}
    assert len(workers) == 2, workers


@pytest.mark.slow
def test_a_running_scheduler_at_an_address_gets_the_same_tasks(data, reference, tmp_path):
    from distributed import LocalCluster

    problem = write_problem(tmp_path / "tiny.py", data, speeds=(2.8, 4.7))
    tasks = expand(load_problem_file(problem), figure=False)
    with LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=None) as cluster:
        address = cluster.scheduler_address  # as if started by `dask scheduler`
        summary = run_batch(tasks, tmp_path / "out", ExecutorSpec(scheduler=address),
                            progress=False)
    assert summary.executor == f"Dask scheduler {address}"
    assert digests(tmp_path / "out") == {k: reference["digests"][k] for k in summary.task_ids}
    assert summary.task_ids == ("zero-delay_haptics-on_2.8", "zero-delay_haptics-on_4.7")


@pytest.mark.slow
def test_a_failing_task_is_recorded_and_the_batch_completes(data, reference, tmp_path, capsys):
    # 9.9 m/s is not in the dataset: that fit raises in its worker. Through the command line,
    # with figures.
    problem = write_problem(tmp_path / "tiny.py", data, speeds=(9.9, 2.8, 3.6))
    out = tmp_path / "out"
    code = main(["run", str(problem), "--out", str(out), "--workers", "2", "--no-progress"])
    printed = capsys.readouterr().out
    bad = "zero-delay_haptics-on_9.9"
    assert code == 1
    assert f"FAILED {bad}: BikeoptInputError: speed = 9.9" in printed
    assert "3 tasks on 2 local processes: 2 done, 1 failed" in printed
    record = json.loads((out / "fits" / f"{bad}.failed.json").read_text())
    assert "speed = 9.9" in record["error"] and "_choose" in record["traceback"]
    good = ("zero-delay_haptics-on_2.8", "zero-delay_haptics-on_3.6")
    assert digests(out) == {k: reference["digests"][k] for k in good}
    assert sorted(p.name for p in (out / "figures").glob("fit_*.png")) == [
        f"fit_{k}.png" for k in good]
    table = (out / "table_zero_delay.md").read_text()
    k_psi = reference["estimates"]["zero-delay_haptics-on_3.6"]["K_psi"]
    assert f"| 3.6 | K_psi | {k_psi:.2f} |" in table


class CrashingProblem(IdentificationProblem):
    """A problem whose build kills its worker process (as a segfault in the solver would)."""

    def build(self, products=None):
        os._exit(3)


@pytest.mark.slow
def test_a_task_that_kills_its_worker_fails_alone(data, reference, tmp_path):
    ok = expand(load_problem_file(write_problem(tmp_path / "tiny.py", data, speeds=(2.8, 3.6))),
                figure=False)
    base = lateral_problem(zero_delay(), "haptics-on", 4.7, data=data)
    crash = CrashingProblem(**{f: getattr(base, f) for f in base.__dataclass_fields__})
    settings = FitSettings(starts=2)
    tasks = [ok[0], Task("crash", 1, crash, settings),
             Task(ok[1].task_id, 2, ok[1].problem, settings)]
    summary = run_batch(tasks, tmp_path / "out", ExecutorSpec(workers=2), progress=False)
    assert [tid for tid, _ in summary.failed] == ["crash"]
    assert "worker process died 2 times" in dict(summary.failed)["crash"]
    assert digests(tmp_path / "out") == {k: reference["digests"][k] for k in summary.task_ids}


@pytest.mark.slow
def test_a_truncated_task_file_is_reported_and_redone(data, reference, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(reference["out"], out)
    victim = out / "fits" / "zero-delay_haptics-on_3.6.json"
    victim.write_bytes(victim.read_bytes()[: victim.stat().st_size // 2])
    others = {p.name: p.read_bytes() for p in (out / "fits").glob("*.json") if p != victim}
    tasks = expand(load_problem_file(write_problem(tmp_path / "tiny.py", data)), figure=False)
    log = io.StringIO()
    summary = run_batch(tasks, out, ExecutorSpec(workers=1), resume=True, progress=False,
                        log=log)
    assert [tid for tid, _ in summary.redone] == ["zero-delay_haptics-on_3.6"]
    assert str(victim) in log.getvalue() and "corrupt" in log.getvalue()
    assert summary.resumed == len(SPEEDS) - 1 and summary.done == 1
    assert digests(out) == reference["digests"]
    assert {n: (out / "fits" / n).read_bytes() for n in others} == others


def test_an_altered_number_fails_the_checksum(data, reference, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(reference["out"], out)
    path = out / "fits" / "zero-delay_haptics-on_2.8.json"
    record = json.loads(path.read_text())
    record["estimates"]["K_psi"] *= 1.0 + 1e-12  # still valid JSON and a valid FitResult
    path.write_text(json.dumps(record))
    tasks = expand(load_problem_file(write_problem(tmp_path / "tiny.py", data)), figure=False)
    from bikeopt.batch import TaskStore

    check = TaskStore(out).check(tasks[0])
    assert check.state == "corrupt" and "checksum" in check.reason
    assert TaskStore(out).check(tasks[1]).state == "done"
    # The same file read for a task with other settings is out of date, not a result.
    changed = Task(tasks[1].task_id, 1, tasks[1].problem, tasks[1].settings.with_changes(starts=3))
    assert TaskStore(out).check(changed).state == "changed"
    # Edited numbers with the checksum removed are not trusted either.
    del record["provenance"]["batch"]["result_sha256"]
    path.write_text(json.dumps(record))
    check = TaskStore(out).check(tasks[0])
    assert check.state == "corrupt" and "no checksum" in check.reason


def test_a_result_fitted_to_other_data_is_out_of_date(data, reference):
    from bikeopt.batch import TaskStore

    task = expand(load_problem_file(write_problem(reference["out"].parent / "tiny.py", data)),
                  figure=False)[0]
    store = TaskStore(reference["out"])
    current = task.problem.data.prepare()
    assert store.check(task, current).state == "done"
    # Another dataset has another identity.
    check = store.check(task, dataclasses.replace(current, dataset="0" * 64))
    assert check.state == "changed" and "other data" in check.reason


def test_a_result_fitted_by_other_code_is_out_of_date(data, reference, tmp_path):
    from bikeopt.batch import TaskStore
    from bikeopt.runtime import code_identity

    task = expand(load_problem_file(write_problem(reference["out"].parent / "tiny.py", data)),
                  figure=False)[0]
    shutil.copytree(reference["out"] / "fits", tmp_path / "out" / "fits")
    store = TaskStore(tmp_path / "out")
    assert store.check(task).state == "done"
    path = store.result_path(task.task_id)
    record = json.loads(path.read_text())
    assert record["provenance"]["versions"]["bikeopt_code"] == code_identity()
    # The same version string, other source (what an edit of bikeopt does).
    record["provenance"]["versions"]["bikeopt_code"] = code_identity()[:-64] + "0" * 64
    path.write_text(json.dumps(record))
    check = store.check(task)
    assert check.state == "changed" and "other bikeopt code" in check.reason
    # A fit from before code identities were recorded is out of date too.
    del record["provenance"]["versions"]["bikeopt_code"]
    path.write_text(json.dumps(record))
    assert store.check(task).state == "changed"
