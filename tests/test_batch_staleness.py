"""Nothing stale survives: fits of recomputed FIR results, fits and products made by other
code, fits resumed on a remote scheduler after the data changed, figures and tables of an
earlier run (review of the batch layer)."""

from __future__ import annotations

import io
import json
import shutil
from pathlib import Path

import pytest
from dataset_edits import PROBLEM, checksum_less, scale_outputs

import bikeopt
from bikeopt import products
from bikeopt.batch import ExecutorSpec, expand, run_batch
from bikeopt.cli.main import main
from bikeopt.data import synthetic
from bikeopt.estimation.problemfile import load_problem_file
from bikeopt.nonparametric import FirResults
from bikeopt.runtime import CODE_DIGESTS, code_identity, source_digest

TASK = "zero-delay_haptics-on_3.6"


@pytest.fixture()
def dataset(tmp_path):
    """A 2-rider synthetic lateral dataset of one speed (20 s runs)."""
    settings = synthetic.default_settings("lateral", riders=2, speeds=(3.6,), duration=20.0,
                                          conditions=("haptics-on",))
    return synthetic.synthesize(settings, tmp_path / "data", workers=1)


def remote_on_local_processes(monkeypatch) -> ExecutorSpec:
    """A remote-scheduler spec whose tasks run on a local process instead.

    The runner treats it as remote (workers prepare their own data); no scheduler is
    contacted.
    """
    from bikeopt.batch import runner
    from bikeopt.batch.executors import open_pool

    monkeypatch.setattr(runner, "open_pool", lambda spec: open_pool(ExecutorSpec(workers=1)))
    return ExecutorSpec(scheduler="tcp://127.0.0.1:8786")


def package_copy(root: Path) -> Path:
    copy = root / "bikeopt"
    shutil.copytree(Path(bikeopt.__file__).parent, copy,
                    ignore=shutil.ignore_patterns("__pycache__"))
    return copy


# -- code identity ---------------------------------------------------------------------------

def test_the_source_digest_follows_every_source_file_and_nothing_else(tmp_path):
    copy = package_copy(tmp_path)
    # Same files elsewhere (an installed copy beside an editable checkout): same digest.
    assert source_digest(copy) == source_digest()
    assert code_identity() == f"{bikeopt.__version__}+{source_digest()}"
    # Byte-compiled files and non-source files do not count.
    (copy / "__pycache__").mkdir(exist_ok=True)
    (copy / "__pycache__" / "io.cpython-311.pyc").write_bytes(b"\0" * 64)
    (copy / "notes.txt").write_text("not code")
    assert source_digest(copy) == source_digest()
    # One statement added to one module changes it, and so does a new module.
    module = copy / "batch" / "store.py"
    original = module.read_text()
    module.write_text(original + "EDITED = 1\n")
    edited = source_digest(copy)
    assert edited != source_digest()
    (copy / "batch" / "extra.py").write_text("X = 1\n")
    assert source_digest(copy) not in (edited, source_digest())


@pytest.mark.slow
def test_the_code_digest_map_is_a_cache_only(tmp_path, monkeypatch):
    # Without the map, with a corrupt one, with a read-only cache folder: the same digest.
    expected = source_digest()
    cache = tmp_path / "cache"
    monkeypatch.setenv("BIKEOPT_CACHE", str(cache))
    assert source_digest() == expected
    stored = json.loads((cache / CODE_DIGESTS).read_text())
    assert len(stored) == len(list(Path(bikeopt.__file__).parent.rglob("*.py")))
    (cache / CODE_DIGESTS).write_text("{not json")
    assert source_digest() == expected
    # The corrupt map was replaced by a good one.
    assert json.loads((cache / CODE_DIGESTS).read_text()) == stored
    monkeypatch.setenv("BIKEOPT_CACHE", str(tmp_path / "file-not-folder"))
    (tmp_path / "file-not-folder").write_text("")
    assert source_digest() == expected


def test_docstrings_and_comments_do_not_change_the_code_identity(tmp_path):
    # Issue 24: editing a docstring must not invalidate the committed reproduction or rebuild
    # products. Every module's docstrings and comments edited at once: the same digest.
    copy = package_copy(tmp_path)
    for module in copy.rglob("*.py"):
        text = module.read_text()
        text = text.replace('"""', '"""Edited. ', 1) if '"""' in text else text
        module.write_text("# an edited comment\n" + text.replace("\n\n\n", "\n\n\n# more\n"))
    assert source_digest(copy) == source_digest()
    # A string that is a value, not a docstring, does count: the test can fail.
    store = copy / "batch" / "store.py"
    store.write_text(store.read_text() + "\nLABEL = 'a value'\n")
    assert source_digest(copy) != source_digest()


def test_a_product_made_by_other_code_is_not_reused(tmp_path, monkeypatch):
    made = []

    def make(folder):
        made.append(folder)
        (folder / "a.txt").write_text("content")

    first = products.obtain("test", {"x": 1}, make, root=tmp_path)
    assert products.obtain("test", {"x": 1}, make, root=tmp_path).folder == first.folder
    assert len(made) == 1
    monkeypatch.setattr(products, "code_identity", lambda: f"{bikeopt.__version__}+{'f' * 64}",
                        raising=False)
    other = products.obtain("test", {"x": 1}, make, root=tmp_path)
    assert other.folder != first.folder and len(made) == 2
    assert json.loads((other.folder / "product.json").read_text())["bikeopt"].endswith("f" * 64)


# -- FIR results used ------------------------------------------------------------------------

@pytest.mark.slow
def test_a_fit_of_recomputed_fir_results_is_refit_on_resume(dataset, tmp_path, monkeypatch,
                                                            capsys):
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    (work / "p.py").write_text(PROBLEM.format(dataset=str(dataset)))
    fir = ["fir", str(dataset), "--out", "fir", "--no-progress", "--no-figures"]
    assert main(fir) == 0
    run = ["run", "p.py", "--fir", "fir", "--out", "out", "--workers", "1", "--no-figures",
           "--no-progress"]
    assert main(run) == 0
    path = work / "out" / "fits" / f"{TASK}.json"
    first = json.loads(path.read_text())
    # Stored absolute, so the fit can be resumed or bootstrapped from any folder.
    assert first["problem"]["data"]["fir"] == str((work / "fir").resolve())
    identity = FirResults.open(work / "fir").identity
    assert first["provenance"]["data"]["fir"]["identity"] == identity

    assert main([*fir, "--cutoff", "5", "--force"]) == 0
    capsys.readouterr()
    assert main([*run, "--resume"]) == 0
    printed = capsys.readouterr()
    assert "0 resumed" in printed.out and "1 redone" in printed.out
    assert "other FIR results" in printed.out  # the summary's reason
    again = json.loads(path.read_text())
    assert again["provenance"]["data"]["fir"]["identity"] != identity
    assert again["cost"] != pytest.approx(first["cost"], rel=1e-6)
    # Unchanged since: kept.
    assert main([*run, "--resume"]) == 0
    assert "1 resumed" in capsys.readouterr().out


def test_identifiability_takes_the_fir_folder_absolute(tmp_path, monkeypatch):
    from bikeopt.cli import identifiability
    from bikeopt.cli.main import build_parser

    monkeypatch.chdir(tmp_path)
    (tmp_path / "p.py").write_text(PROBLEM.format(dataset="default:lateral"))
    args = build_parser().parse_args(["identifiability", "p.py", "--fir", "fir"])
    problem, _ = identifiability._problem(args)
    assert problem.data.fir == str((tmp_path / "fir").resolve())



# -- remote schedulers -----------------------------------------------------------------------

@pytest.mark.slow
def test_a_remote_resume_refits_a_fit_of_data_changed_since(dataset, tmp_path, monkeypatch):
    checksum_less(dataset)
    (tmp_path / "p.py").write_text(PROBLEM.format(dataset=str(dataset)))
    tasks = expand(load_problem_file(tmp_path / "p.py"), figure=False)
    remote = remote_on_local_processes(monkeypatch)
    first = run_batch(tasks, tmp_path / "out", remote, progress=False)
    assert first.done == 1 and first.results[0].succeeded
    assert first.executor == "1 local process"  # the stand-in for the cluster
    log = io.StringIO()
    same = run_batch(tasks, tmp_path / "out", remote, resume=True, progress=False, log=log)
    assert same.resumed == 1, log.getvalue()
    rider = first.results[0].diagnostics["data"]["rider"]
    scale_outputs(dataset, f"{rider}_v3.6_haptics-on", 3.0)  # the fitted rider's own run
    again = run_batch(tasks, tmp_path / "out", remote, resume=True, progress=False, log=log)
    assert again.resumed == 0 and again.done == 1
    assert "other data" in log.getvalue()
    assert again.results[0].cost != pytest.approx(first.results[0].cost, rel=1e-3)


def test_a_dataset_this_machine_cannot_read_is_reported_on_remote_resume(tmp_path,
                                                                         monkeypatch):
    (tmp_path / "p.py").write_text(PROBLEM.format(dataset=str(tmp_path / "on-the-cluster")))
    tasks = expand(load_problem_file(tmp_path / "p.py"), figure=False)
    log = io.StringIO()
    summary = run_batch(tasks, tmp_path / "out", remote_on_local_processes(monkeypatch),
                        resume=True, progress=False, log=log)
    assert "on-the-cluster cannot be read here" in log.getvalue()
    assert "does not detect changes of its data for 1 task" in log.getvalue()
    assert len(summary.failed) == 1  # nor can the stand-in worker: the task fails, no crash


# -- figures and tables of earlier runs ------------------------------------------------------

@pytest.mark.slow
def test_figures_and_tables_of_an_earlier_run_do_not_survive_a_refit(dataset, tmp_path):
    (tmp_path / "p.py").write_text(PROBLEM.format(dataset=str(dataset)))
    out = tmp_path / "out"
    run = ["run", str(tmp_path / "p.py"), "--out", str(out), "--workers", "1", "--no-progress"]
    assert main([*run, "--estimator", "thesis,oe-measured"]) == 0
    figures = out / "figures"
    assert {p.name for p in out.glob("table_*.md")} == {"table_zero_delay__thesis.md",
                                                        "table_zero_delay__oe-measured.md"}
    assert (figures / f"fit_{TASK}.png").is_file()
    assert len(list(figures.glob("gains_vs_speed_zero_delay__*.png"))) == 2
    own = {"table_notes.txt": "mine", "figures/sketch.png": "mine", "notes.md": "mine"}
    for name, text in own.items():
        (out / name).write_text(text)
    others = sorted(p.name for p in figures.glob("fit_*oe-measured*.png"))
    assert len(others) == 1

    assert main([*run, "--no-figures"]) == 0  # the thesis estimator's fit, refitted
    # Its figure showed the old fit; the other estimator's fit (still stored) keeps its own.
    assert not (figures / f"fit_{TASK}.png").exists()
    assert sorted(p.name for p in figures.glob("fit_*.png")) == others
    assert {p.name for p in out.glob("table_*")} == {"table_zero_delay.csv",
                                                     "table_zero_delay.md", "table_notes.txt"}
    assert not list(figures.glob("gains_vs_speed_*")) and not list(figures.glob("vaf_box*"))
    assert all((out / name).read_text() == text for name, text in own.items())
