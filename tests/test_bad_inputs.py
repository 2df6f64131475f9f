"""Every bad input a named error, nothing destroyed (issue 14; the rules are docs/limits.md).

Each case of ``bad_input_cases.CASES`` runs the ``bikeopt`` command as a subprocess (``python -m
bikeopt.cli.main`` with this interpreter, so the code under test runs) in a fresh work folder
and asserts: exit status 2; the documented message (one line ``bikeopt CMD: error: FIELD =
VALUE; expected WHAT`` naming the case's fragments, or ``data check``'s report); no traceback
and no endless number on stderr; and the work folder exactly as before, byte for byte, links and
folders included. To add a case, append it to the table in tests/bad_input_cases.py.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest
from bad_input_cases import CASES, SIM, Case

ERROR_LINE = re.compile(r"^bikeopt [a-z]+: error: .+ = .+; expected .+$")
PROBLEM_LINE = re.compile(r"^  .+ = .+; expected .+$")


# --- machinery --------------------------------------------------------------------------------

@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory) -> Path:
    """One lateral rider at 2.8 m/s, both conditions, 12 s each, CSV (easy to edit)."""
    from bikeopt.data.synthetic import default_settings, synthesize

    settings = default_settings("lateral", riders=1, speeds=(2.8,), duration=12.0)
    return synthesize(settings, tmp_path_factory.mktemp("bad-inputs") / "data",
                      file_format="csv", workers=1)


def bikeopt(argv, cwd: Path, cache: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, BIKEOPT_CACHE=str(cache))
    return subprocess.run([sys.executable, "-m", "bikeopt.cli.main", *argv], cwd=cwd, env=env,
                          stdin=subprocess.DEVNULL, capture_output=True, text=True)


def snapshot(root: Path) -> dict:
    """Everything under ``root`` without following links: path -> kind and content."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            path = Path(dirpath) / name
            mode = os.lstat(path).st_mode
            rel = str(path.relative_to(root))
            if stat.S_ISLNK(mode):
                out[rel] = ("link", os.readlink(path))
            elif stat.S_ISDIR(mode):
                out[rel] = ("folder",)
            elif stat.S_ISREG(mode):
                out[rel] = ("file", hashlib.sha256(path.read_bytes()).hexdigest())
            else:
                out[rel] = ("other", stat.S_IFMT(mode))
    return out


def work_folder(case: Case, tmp_path: Path, tiny_dataset: Path) -> Path:
    work = tmp_path / "work"
    work.mkdir()
    if case.data:
        shutil.copytree(tiny_dataset, work / "data", symlinks=True)
    if case.setup is not None:
        case.setup(work)
    return work


def check_message(case: Case, result) -> None:
    err = result.stderr
    assert "Traceback" not in err, err
    assert not re.search(r"\d{25,}", err), "a number printed with absurdly many digits"
    lines = [line for line in err.splitlines() if line.strip()]
    if case.style == "error":
        assert len(lines) == 1, err
        message = lines[0]
        assert ERROR_LINE.match(message), message
    elif case.style == "check":
        assert lines and lines[0].startswith("FAILED:"), err
        assert len(lines) >= 2 and all(PROBLEM_LINE.match(line) for line in lines[1:]), err
        message = next((line for line in lines[1:] if case.expect[0] in line), lines[1])
    else:
        message = lines[-1]
        assert ERROR_LINE.match(message), f"the error does not start a line: {lines[-1]!r}"
        assert all("FIR" in line for line in lines[:-1]), err
    for fragment in case.expect:
        assert fragment in message, f"{fragment!r} not in {message!r}"


QUICK = {next(c.id for c in CASES if c.id.split("-")[0] == command)
         for command in dict.fromkeys(c.id.split("-")[0] for c in CASES)}
"""One case per command in the quick run (``-m "not slow"``); each case is a subprocess of
about 2 s, 121 of them about 4 minutes of CPU."""


@pytest.mark.parametrize("case", [pytest.param(c, id=c.id, marks=() if c.id in QUICK
                                               else pytest.mark.slow) for c in CASES])
def test_bad_input_is_refused_by_name_and_changes_nothing(case, tmp_path, tiny_dataset):
    if "/dev/full" in case.argv and not os.path.exists("/dev/full"):
        pytest.skip("no /dev/full on this system")
    work = work_folder(case, tmp_path, tiny_dataset)
    argv = [a.replace("{data}", str(work / "data")) for a in case.argv]
    before = snapshot(work)
    result = bikeopt(argv, work, tmp_path / "cache")
    assert result.returncode == 2, (result.returncode, result.stderr)
    check_message(case, result)
    assert snapshot(work) == before
    if case.after is not None:
        case.after(work, result)


def test_the_tiny_dataset_itself_passes(tmp_path, tiny_dataset):
    """The cases' refusals come from their edits: the unedited copy checks OK."""
    result = bikeopt(["data", "check", str(tiny_dataset)], tmp_path, tmp_path / "cache")
    assert result.returncode == 0, result.stderr


# --- what the rules allow ----------------------------------------------------------------------

def test_force_replaces_a_regular_file_and_missing_folders_are_made_inside_the_cwd(tmp_path):
    (tmp_path / "old.csv").write_text("mine\n")
    result = bikeopt([*SIM, "--out", "old.csv", "--force"], tmp_path, tmp_path / "cache")
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "old.csv").read_text().startswith("time,w,phidot")
    result = bikeopt([*SIM, "--out", "sub/dir/a.csv"], tmp_path, tmp_path / "cache")
    assert result.returncode == 0, result.stderr
    assert len((tmp_path / "sub" / "dir" / "a.csv").read_text().splitlines()) == 601
    assert not list(tmp_path.rglob(".*.tmp*"))


@pytest.mark.slow
def test_synth_force_removes_only_what_the_old_manifest_named(tmp_path, tiny_dataset):
    out = tmp_path / "data"
    shutil.copytree(tiny_dataset, out)
    old_runs = sorted(p.name for p in (out / "runs").iterdir())
    (out / "runs" / "notes.txt").write_text("mine\n")
    (out / "README").write_text("mine too\n")
    result = bikeopt(["data", "synth", "--kind", "steering", "--riders", "1", "--duration",
                      "12", "--out", "data", "--force"], tmp_path, tmp_path / "cache")
    assert result.returncode == 0, result.stderr
    names = sorted(p.name for p in (out / "runs").iterdir())
    assert "notes.txt" in names and (out / "README").read_text() == "mine too\n"
    assert not set(old_runs) & set(names)  # the lateral runs went with their manifest
    assert bikeopt(["data", "check", "data"], tmp_path, tmp_path / "cache").returncode == 0


def test_a_name_created_while_writing_is_not_replaced(tmp_path, monkeypatch):
    """Without overwrite the finished file is hard-linked into place, which fails on a name
    that appeared after the last check (a check-then-rename would replace it). The checks are
    switched off here to open that window."""
    import bikeopt.io
    from bikeopt.errors import BikeoptInputError
    from bikeopt.io import atomic_open

    monkeypatch.setattr(bikeopt.io, "check_target", lambda path, *a, **k: path)
    target = tmp_path / "out.csv"
    with pytest.raises(BikeoptInputError, match="created it meanwhile"):
        with atomic_open(target, overwrite=False) as fh:
            fh.write(b"new\n")
            target.write_text("theirs\n")
    assert target.read_text() == "theirs\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv"]


def test_synth_help_gives_the_defaults_of_the_code(tmp_path):
    from bikeopt.data.synthetic import REMNANT_STD, SPREAD, SynthSettings, default_settings

    text = " ".join(bikeopt(["data", "synth", "--help"], tmp_path, tmp_path).stdout.split())
    assert (f"default {REMNANT_STD['lateral']:g} lateral, {REMNANT_STD['steering']:g} "
            "steering") in text
    assert f"default {default_settings('lateral').riders} lateral" in text
    assert f"default {SPREAD['lateral']:g} relative" in text
    assert f"seconds per run (default {SynthSettings.duration:g})" in text


@pytest.mark.parametrize("damage", ["truncated", "empty"])
def test_a_damaged_compiled_map_is_rebuilt_not_loaded(tmp_path, damage):
    """Issue 14: a truncated ``.so`` killed ``simulate`` with SIGBUS and an empty one raised
    "file too short". Each library is verified against its recorded SHA-256 before loading, and
    one that does not verify is rebuilt (said on stderr), giving the same rows."""
    cache = tmp_path / "cache"
    first = bikeopt([*SIM, "--out", "a.csv"], tmp_path, cache)
    assert first.returncode == 0, first.stderr
    libraries = list(cache.rglob("*.so"))
    assert libraries
    for lib in libraries:
        lib.write_bytes(lib.read_bytes()[:5000] if damage == "truncated" else b"")
    again = bikeopt([*SIM, "--out", "b.csv"], tmp_path, cache)
    assert again.returncode == 0, again.stderr
    assert "does not verify" in again.stderr and "rebuilding it" in again.stderr
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()
    assert all(lib.stat().st_size > 5000 for lib in cache.rglob("*.so"))


@pytest.mark.slow
def test_an_output_folder_may_end_with_a_slash(tmp_path):
    result = bikeopt(["data", "synth", "--kind", "lateral", "--riders", "1", "--duration", "12",
                      "--out", "data/"], tmp_path, tmp_path / "cache")
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "data" / "manifest.json").is_file()


def test_unpublished_speeds_and_tables_are_named_errors_and_problems_still_build():
    from bikeopt.errors import BikeoptInputError
    from bikeopt.model.riders import vdrop
    from bikeopt.thesis.conditions import lateral_problem
    from bikeopt.thesis.published import lateral_gains

    with pytest.raises(BikeoptInputError, match=r"speed = 3.0; expected a speed of the table"):
        lateral_gains("3.4", "haptics-on", 3.0)
    with pytest.raises(BikeoptInputError, match="table = '3.9'"):
        lateral_gains("3.9", "haptics-on", 2.8)
    with pytest.raises(BikeoptInputError, match="condition = 'haptics-off'; expected haptics-on"):
        lateral_gains("D.1", "haptics-off", 2.8)
    # A thesis problem at a speed the table does not print has nothing to compare with.
    assert lateral_problem(vdrop(), "haptics-on", 3.0, table="3.4").published == ()
    assert dict(lateral_problem(vdrop(), "haptics-on", 2.8, table="3.4").published) == (
        lateral_gains("3.4", "haptics-on", 2.8))
