"""Batch tasks and options without fitting: grid expansion, task ids, input errors, locks."""

import json
import os
from pathlib import Path

import pytest

from bikeopt.batch import ExecutorSpec, TaskStore, expand, run_batch
from bikeopt.batch.executors import Pool
from bikeopt.batch.tasks import Task
from bikeopt.cli.main import main
from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.problemfile import load_problem_file
from bikeopt.model.riders import zero_delay
from bikeopt.thesis.conditions import lateral_problem

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"


def test_a_grid_expands_to_the_problem_files_problems_with_their_names_as_ids():
    pfile = load_problem_file(PROBLEMS / "vdrop_lateral.py")
    tasks = expand(pfile, changes={"seed": 7})
    problems = pfile.problems()  # ProblemFile's own expansion
    assert [t.problem for t in tasks] == problems
    assert all(t.settings == pfile.settings.with_changes(seed=7) for t in tasks)
    assert len(tasks) == 12 and [t.index for t in tasks] == list(range(12))
    # Ids are the file names the sequential `bikeopt run` used (results stay resumable).
    assert [t.task_id for t in tasks] == [p.name.replace("/", "_") for p in problems]
    assert tasks[0].task_id == "vdrop_haptics-on_2.8" and tasks[0].seed == 7
    assert dict(tasks[5].point) == {"condition": "no-torque-feedback", "speed": 3.6}
    assert tasks[0].full_provenance()["problem_sha256"] == pfile.sha256


def test_overrides_narrow_the_grid():
    pfile = load_problem_file(PROBLEMS / "vdrop_lateral.py")
    tasks = expand(pfile, {"speed": [3.6], "condition": ["haptics-off", "haptics-on"]})
    assert [t.task_id for t in tasks] == ["vdrop_haptics-off_3.6", "vdrop_haptics-on_3.6"]


def test_grid_points_with_the_same_problem_name_get_distinct_stable_ids(tmp_path):
    path = tmp_path / "seeds.py"
    path.write_text("from bikeopt.model.riders import zero_delay\n"
                    "from bikeopt.thesis.conditions import lateral_problem\n"
                    "GRID = {'scale': [0.3, 0.4, 0.5]}\n"
                    "def problem(scale=0.4):\n"
                    "    return lateral_problem(zero_delay(), 'haptics-on', 2.8,\n"
                    "                           description=f'scale {scale}')\n")
    first = [t.task_id for t in expand(load_problem_file(path))]
    again = [t.task_id for t in expand(load_problem_file(path))]
    assert first == again and len(set(first)) == 3
    assert all(i.startswith("zero-delay_haptics-on_2.8__") for i in first)


def test_a_factory_that_returns_no_problem_is_an_input_error(tmp_path):
    path = tmp_path / "bad.py"
    path.write_text("def problem():\n    return 42\n")
    with pytest.raises(BikeoptInputError, match="IdentificationProblem"):
        expand(load_problem_file(path))


def test_workers_must_be_at_least_one():
    with pytest.raises(BikeoptInputError, match="--workers"):
        ExecutorSpec(workers=0)


def test_workers_cannot_be_given_with_a_remote_scheduler():
    with pytest.raises(BikeoptInputError, match="--workers"):
        ExecutorSpec(workers=2, scheduler="tcp://10.0.0.5:8786")


def test_an_empty_scheduler_is_an_input_error():
    with pytest.raises(BikeoptInputError, match="--scheduler"):
        ExecutorSpec(scheduler=" ")


def test_an_unreachable_scheduler_is_an_input_error():
    with pytest.raises(BikeoptInputError, match="--scheduler.*running dask.distributed"):
        Pool(ExecutorSpec(scheduler="tcp://127.0.0.1:9", connect_timeout=0.5)).start()


def test_duplicate_task_ids_are_refused(tmp_path):
    p = lateral_problem(zero_delay(), "haptics-on", 2.8)
    with pytest.raises(BikeoptInputError, match="unique task ids"):
        run_batch([Task("a", 0, p), Task("a", 1, p.with_changes(speed=3.6))], tmp_path)


def test_a_folder_another_batch_is_writing_to_is_refused(tmp_path):
    with TaskStore(tmp_path).lock(), pytest.raises(BikeoptInputError, match="--out"):
        run_batch([Task("a", 0, lateral_problem(zero_delay(), "haptics-on", 2.8))], tmp_path)


def test_run_refuses_zero_starts(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["run", str(PROBLEMS / "vdrop_lateral.py"), "--starts", "0"])
    assert exit_.value.code == 2
    assert "--starts = '0'; expected a whole number >= 1" in capsys.readouterr().err


def test_temporaries_of_killed_writes_are_removed_and_nothing_else(tmp_path):
    """A write killed after its ledger entry leaves a temporary file; the next opening removes
    it (its name is the pending file's, its process dead). Files that only look like
    temporaries, a live process's and those of names bikeopt was not writing stay: before,
    every ``.*.tmp*`` of a dead or unparsable process id was deleted."""
    from bikeopt.batch.mark import MARKER

    store = TaskStore(tmp_path / "out")
    with store.lock():
        store.save_figure("a", b"png")
    marker = json.loads((store.out / MARKER).read_text())
    marker["pending"]["fits/a.json"] = "0" * 64  # a write of fits/a.json in flight ...
    (store.out / MARKER).write_text(json.dumps(marker))
    dead = store.fits / ".a.json.tmp999999999-0123abcd"  # ... killed: pid above Linux's largest
    store.fits.mkdir()
    kept = {store.fits / f".a.json.tmp{os.getpid()}-0123abcd": "{",  # a live process's
            store.fits / ".b.json.tmp999999999-0123abcd": "{",  # not pending
            store.fits / ".a.json.tmp999999999": "{",  # not the form bikeopt writes
            store.fits / ".notes.tmpx": "mine"}
    for path, text in {dead: "{", **kept}.items():
        path.write_text(text)
    with store.lock():
        pass
    assert not dead.exists()
    assert all(path.read_text() == text for path, text in kept.items())
    assert json.loads((store.out / MARKER).read_text())["pending"] == {}


def test_a_batch_folder_that_cannot_be_made_is_a_named_error(tmp_path):
    """``--out`` under a regular file ended in a NotADirectoryError traceback from the lock;
    the commands now refuse it first, and the library names ``out`` too."""
    (tmp_path / "afile").write_text("mine\n")
    for out in (tmp_path / "afile" / "sub", tmp_path / "afile"):
        with pytest.raises(BikeoptInputError, match=r"^out = .*afile.*; expected a folder "
                           r"bikeopt can create and write to \((NotADirectory|FileExists)"):
            with TaskStore(out).lock():
                pass
    assert (tmp_path / "afile").read_text() == "mine\n"
