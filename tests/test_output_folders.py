"""Output folders that are bikeopt's alone (issue 22, item 5).

A user reported that ``bikeopt run P --out DIR`` into a folder of theirs deleted four of their
files and overwrote the others, and that with ``DIR/figures`` a link to a folder of theirs the
figures were written into it and, on ``--resume``, their files there named like figures were
deleted. The refusals of folders that are not bikeopt's, before any work, are cases of
tests/bad_input_cases.py (``*-users-folder``, ``*-link``, ...); here the same refusals in a
folder a real batch made, and what bikeopt may do in its own folder: remove and replace only
what its ledger says it wrote, move aside (never replace) a file of the user's at one of its
names, keep a ledger that a kill cannot corrupt, adopt a folder an earlier bikeopt made, and
mark the committed results so that ``bikeopt reproduce`` still resumes into them.

Every batch here fits the same tiny problems (zero delay model, 1 start, 12 s of synthetic
data of one rider at two speeds, FIR results given), so a run takes seconds.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_bad_inputs import ERROR_LINE, bikeopt, snapshot

from bikeopt.batch.mark import MARKER, file_sha256, read_marker
from bikeopt.cli.main import main
from bikeopt.data import synthetic

ROOT = Path(__file__).resolve().parents[1]

PROBLEM = '''
from bikeopt.estimation import FitSettings, NonparametricOutputs
from bikeopt.model.riders import zero_delay
from bikeopt.thesis.conditions import lateral_problem

GRID = {{"speed": [2.8, 3.6]}}
SETTINGS = FitSettings(starts=1, seed=0)


def problem(speed=2.8):
    return lateral_problem(zero_delay(), "haptics-on", speed,
                           data=NonparametricOutputs(dataset={dataset!r}, fir={fir!r}))
'''

TASKS = ("zero-delay_haptics-on_2.8", "zero-delay_haptics-on_3.6")
TWO = ("--estimator", "thesis,oe-nonparametric")


@pytest.fixture(scope="module")
def made(tmp_path_factory) -> Path:
    """``bikeopt run`` of 4 fits (2 speeds x 2 estimators) on 2 workers into ``ROOT/out``."""
    root = tmp_path_factory.mktemp("folders")
    settings = synthetic.default_settings("lateral", riders=1, speeds=(2.8, 3.6), duration=12.0,
                                          conditions=("haptics-on",))
    dataset = synthetic.synthesize(settings, root / "data", workers=1)
    assert main(["fir", str(dataset), "--out", str(root / "fir"), "--no-progress",
                 "--no-figures"]) == 0
    (root / "p.py").write_text(PROBLEM.format(dataset=str(dataset), fir=str(root / "fir")))
    assert main(["run", str(root / "p.py"), "--out", str(root / "out"), "--workers", "2",
                 "--no-progress", *TWO]) == 0
    return root


def work_copy(made: Path, tmp_path: Path) -> Path:
    """A work folder holding the problem file and a copy of the bikeopt folder ``out``."""
    work = tmp_path / "work"
    work.mkdir()
    shutil.copy(made / "p.py", work / "p.py")
    shutil.copytree(made / "out", work / "out", symlinks=True)
    return work


def run(work: Path, *options) -> subprocess.CompletedProcess:
    return bikeopt(["run", "p.py", "--out", "out", "--workers", "1", "--no-progress", *options],
                   work, work.parent / "cache")


def ledger(folder: Path) -> dict:
    marker = read_marker(folder)
    assert marker is not None and not marker["pending"]
    return marker["files"]


def assert_ledger_holds(folder: Path) -> dict:
    """Every ledger entry is a relative path whose file has the recorded bytes."""
    files = ledger(folder)
    for rel, digest in files.items():
        assert not rel.startswith("/") and ".." not in rel.split("/"), rel
        assert file_sha256(folder / rel) == digest, rel
    assert str(folder.parent) not in (folder / MARKER).read_text()  # no path of this machine
    return files


def refused(result, *fragments) -> str:
    assert result.returncode == 2, (result.returncode, result.stderr)
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and ERROR_LINE.match(lines[0]), result.stderr
    assert "Traceback" not in result.stderr and result.stdout == ""
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    return lines[0]


# -- what a batch leaves in its folder -------------------------------------------------------

@pytest.mark.slow
def test_a_batch_marks_its_folder_and_lists_every_file_it_wrote(made):
    out = made / "out"
    marker = read_marker(out)
    assert marker["kind"] == "batch" and marker["made_by"] == "bikeopt run"
    files = assert_ledger_holds(out)
    # Two workers delivered the four fits: no entry lost.
    written = {p.relative_to(out).as_posix() for p in out.rglob("*")
               if p.is_file() and p.name not in (MARKER, ".batch.lock")}
    assert set(files) == written
    assert {f"fits/{t}{e}.json" for t in TASKS for e in ("", "_oe-nonparametric")} <= set(files)
    assert "batch.json" in files and "table_zero_delay__thesis.md" in files


# -- the user's files in a bikeopt folder ----------------------------------------------------

@pytest.mark.slow
def test_a_rerun_removes_only_files_bikeopt_wrote(made, tmp_path):
    """The second run (one estimator) makes the first run's tables and summary figures of
    two estimators stale; before, every file of their name patterns went, the user's too."""
    work = work_copy(made, tmp_path)
    out = work / "out"
    own = {"table_zero_delay__mine.md": "mine\n", "table_summary.csv": "mine\n",
           "figures/gains_vs_speed_mytalk.png": "my figure\n",
           "figures/vaf_boxplot_paper.png": "my figure\n", "figures/fit_sketch.png": "mine\n",
           "fits/notes.failed.json": "{}\n", "report.md": "mine\n"}
    for name, text in own.items():
        (out / name).write_text(text)
    edited = out / "table_zero_delay__oe-nonparametric.md"
    edited.write_text(edited.read_text() + "\nMy notes on this table.\n")
    edited_bytes = edited.read_bytes()
    result = run(work, "--resume")
    assert result.returncode == 0, result.stderr
    assert all((out / name).read_text() == text for name, text in own.items())
    assert edited.read_bytes() == edited_bytes  # changed by the user: theirs now
    assert result.stderr.count("table_zero_delay__oe-nonparametric.md") == 1
    # bikeopt's own stale files went, unchanged ones only.
    assert not (out / "table_zero_delay__oe-nonparametric.csv").exists()
    assert not (out / "figures" / "gains_vs_speed_zero_delay__oe-nonparametric.png").exists()
    assert (out / "table_zero_delay.md").is_file()
    files = assert_ledger_holds(out)
    assert edited.name not in files and not set(own) & set(files)


@pytest.mark.slow
def test_a_file_at_a_name_bikeopt_writes_is_moved_aside_never_replaced(made, tmp_path):
    work = work_copy(made, tmp_path)
    out = work / "out"
    replaced = {"batch.json": b"my summary\n", "table_zero_delay__thesis.md": b"my table\n"}
    for name, data in replaced.items():
        (out / name).write_bytes(data)
    fit = out / "fits" / f"{TASKS[0]}.json"
    truncated = fit.read_bytes()[:1000]
    fit.write_bytes(truncated)  # a bad copy: the fit is redone, its bytes are kept
    result = run(work, "--resume", *TWO)
    assert result.returncode == 0, result.stderr
    for name, data in replaced.items():
        assert (out / f"{name}.kept").read_bytes() == data
        assert (out / name).read_bytes() != data
    assert (fit.parent / f"{fit.name}.kept").read_bytes() == truncated
    assert "1 redone" in result.stdout
    assert result.stderr.count("kept as") == 3, result.stderr
    files = assert_ledger_holds(out)
    assert "batch.json" in files and not any(n.endswith(".kept") for n in files)
    # The next run finds nothing of the user's at its names: nothing moved again.
    again = run(work, "--resume", *TWO)
    assert again.returncode == 0 and "kept as" not in again.stderr, again.stderr
    assert not list(out.rglob("*.kept-2"))


@pytest.mark.parametrize("sub", ["figures", "fits"])
@pytest.mark.slow
def test_a_subfolder_that_is_a_link_is_refused_before_any_work(made, tmp_path, sub):
    """The issue's second case: ``DIR/figures`` (or ``DIR/fits``) a link to a user's folder
    in a folder bikeopt made, and ``--resume``."""
    work = work_copy(made, tmp_path)
    out = work / "out"
    users = work / "talk"
    shutil.move(out / sub, users)  # the user's folder now, with bikeopt's files and theirs
    for name in ("gains_vs_speed_mytalk.png", "vaf_boxplot_paper.png", "notes.json"):
        (users / name).write_text("mine\n")
    os.symlink("../talk", out / sub)
    before = snapshot(work)
    result = run(work, "--resume")
    refused(result, "--out", f"'out/{sub}'", "a folder that is not a symbolic link")
    assert snapshot(work) == before  # every user file byte for byte, nothing created
    assert not (work.parent / "cache").exists()  # no data prepared


@pytest.mark.slow
def test_a_batch_folder_another_process_holds_is_refused(made, tmp_path):
    work = work_copy(made, tmp_path)
    from bikeopt.batch.folder import OutputFolder

    with OutputFolder(work / "out", "batch").open():
        result = run(work, "--resume")
    refused(result, "--out", "no other batch is writing to")


# -- a kill at any moment --------------------------------------------------------------------

@pytest.mark.slow
def test_the_ledger_survives_a_kill_and_resume_settles_it(made, tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    shutil.copy(made / "p.py", work / "p.py")
    out = work / "out"
    cmd = [sys.executable, "-m", "bikeopt.cli.main", "run", "p.py", "--out", "out",
           "--workers", "1", "--no-progress", *TWO]
    proc = subprocess.Popen(cmd, cwd=work, start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        while proc.poll() is None and not list((out / "fits").glob("*.json")):
            time.sleep(0.01)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    marker = read_marker(out)  # readable whatever the moment of the kill
    for rel, digest in marker["files"].items():
        assert file_sha256(out / rel) == digest, rel
    for rel in {p.relative_to(out).as_posix() for p in out.rglob("*.json")} - {MARKER}:
        assert rel in marker["files"] or rel in marker["pending"], rel  # no file unknown
    result = run(work, "--resume", *TWO)
    assert result.returncode == 0, result.stderr
    files = assert_ledger_holds(out)
    assert {f"fits/{t}{e}.json" for t in TASKS for e in ("", "_oe-nonparametric")} <= set(files)
    assert not [p for p in out.rglob(".*.tmp*")] and "kept as" not in result.stderr


# -- folders of an earlier bikeopt -----------------------------------------------------------

@pytest.mark.slow
def test_an_old_bikeopt_folder_is_refused_until_adopted(made, tmp_path):
    work = work_copy(made, tmp_path)
    out = work / "out"
    (out / MARKER).unlink()  # as bikeopt left its folders before marks
    (out / "notes.md").write_text("mine\n")
    tampered = out / "fits" / f"{TASKS[1]}.json"
    record = json.loads(tampered.read_text())
    record["estimates"]["K_phi"] += 1.0  # valid JSON, but not what the batch computed
    tampered.write_text(json.dumps(record))
    tampered_bytes = tampered.read_bytes()
    before = snapshot(work)
    refused(run(work, "--resume", *TWO), "--out", "'out'", "files bikeopt did not write",
            "'bikeopt adopt out' marks it")
    assert snapshot(work) == before

    result = bikeopt(["adopt", "out", "--dry-run"], work, work.parent / "cache")
    assert result.returncode == 0 and "would be marked" in result.stdout, result.stderr
    assert snapshot(work) == before
    result = bikeopt(["adopt", "out"], work, work.parent / "cache")
    assert result.returncode == 0, result.stderr
    # Left out: the user's file, the tampered fit and the figure of that fit.
    assert "3 other files left as they are" in result.stdout, result.stdout
    files = assert_ledger_holds(out)
    assert read_marker(out)["made_by"] == "bikeopt adopt"
    assert f"fits/{TASKS[0]}.json" in files and f"figures/fit_{TASKS[0]}.png" in files
    assert "table_zero_delay__thesis.csv" in files and "batch.json" in files
    assert "notes.md" not in files and f"fits/{TASKS[1]}.json" not in files
    assert f"figures/fit_{TASKS[1]}.png" not in files

    result = run(work, "--resume", *TWO)
    assert result.returncode == 0, result.stderr
    assert (out / "notes.md").read_text() == "mine\n"
    assert (tampered.parent / f"{tampered.name}.kept").read_bytes() == tampered_bytes
    assert "1 redone" in result.stdout
    again = bikeopt(["adopt", "out"], work, work.parent / "cache")
    refused(again, "DIR", "'out'", "it is bikeopt's already")


# -- the committed results -------------------------------------------------------------------

def test_the_committed_reproduction_is_marked_and_resumable():
    from bikeopt.thesis.folders import check_folders
    from bikeopt.thesis.reproduction import PARTS, plan

    results = ROOT / "results" / "reproduction"
    assert read_marker(results)["kind"] == "reproduction"
    assert {"report.md", "table_3_1.json"} <= set(assert_ledger_holds(results))
    for part in PARTS:
        folder = results / part.stem
        assert read_marker(folder)["kind"] == "batch"
        files = assert_ledger_holds(folder)
        fits = {p.relative_to(folder).as_posix() for p in (folder / "fits").glob("*.json")}
        assert fits and fits <= set(files)
    check_folders(plan(out=results), "--out")  # what `bikeopt reproduce` checks first
