"""Honest exits and clean caches (issue 22, item 6; the rules are docs/limits.md).

Each case a user met, run through the ``bikeopt`` command in a subprocess (``python -m
bikeopt.cli.main`` with this interpreter) where the command is the case:

- workers that cannot start: exit 2 and one line naming the interpreter and why, not exit 0 in
  silence;
- a read-only cache (a read-only bind mount: the user's ``Errno 30``) and an unwritable one
  (``chmod -w`` for a user without root's override: as root, the same process without its
  capabilities): what the cache holds is served and the hash memo is skipped; a product it would
  have to build is one named error;
- a build killed mid-way: its temporary folder is gone after the next run; ``bikeopt cache``
  lists products and prunes only the superseded ones and dead temporaries;
- Ctrl-C mid-batch and while ``data synth``'s workers start: one line, exit 130, no worker left;
- a closed stdout is quiet (exit 141); any other broken pipe is an error.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest
from bad_input_cases import SIM

from bikeopt import products, temporaries
from bikeopt.data import synthetic
from bikeopt.runtime import CacheUnwritableError

ERROR_LINE = re.compile(r"^bikeopt [a-z]+: error: .+ = .+; expected .+$")
LINUX = Path("/proc/self/stat").exists()


def bikeopt(argv, cwd, cache, prefix=(), **kw) -> subprocess.CompletedProcess:
    env = dict(os.environ, BIKEOPT_CACHE=str(cache))
    return subprocess.run([*prefix, sys.executable, "-m", "bikeopt.cli.main", *map(str, argv)],
                          cwd=cwd, env=env, stdin=subprocess.DEVNULL, capture_output=True,
                          text=True, **kw)


def one_error_line(result) -> str:
    assert "Traceback" not in result.stderr, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and ERROR_LINE.match(lines[0]), result.stderr
    return lines[0]


def snapshot(root: Path) -> dict:
    """Every entry below ``root``: path -> kind and content digest (links not followed)."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            path = Path(dirpath) / name
            mode = os.lstat(path).st_mode
            digest = hashlib.sha256(path.read_bytes()).hexdigest() if stat.S_ISREG(mode) else ""
            out[str(path.relative_to(root))] = (stat.S_IFMT(mode), digest)
    return out


def file_bytes(path: Path) -> int:
    return sum(os.lstat(Path(d) / f).st_size for d, _, fs in os.walk(path) for f in fs)


def dead_pid() -> int:
    """The number of a process that has ended (and been reaped)."""
    proc = subprocess.Popen([sys.executable, "-c", ""])
    proc.wait()
    return proc.pid


PROBLEM = """from bikeopt.estimation import FitSettings, NonparametricOutputs
from bikeopt.model.riders import zero_delay
from bikeopt.thesis.conditions import lateral_problem

GRID = {{"speed": {speeds!r}}}
SETTINGS = FitSettings(starts={starts})


def problem(speed=2.8):
    return lateral_problem(zero_delay(), "haptics-on", speed,
                           data=NonparametricOutputs(dataset={dataset!r}{fir}))
"""


def problem_file(path: Path, dataset, speeds=(2.8,), starts=1, fir=None) -> Path:
    path.write_text(PROBLEM.format(speeds=list(speeds), starts=starts, dataset=str(dataset),
                                   fir=f", fir={str(fir)!r}" if fir else ""))
    return path


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    """One lateral rider, haptics on, 2.8 and 3.6 m/s, 20 s runs (npy files of 1.4 MB: above
    the size whose hashes the cross-process memo keeps)."""
    settings = synthetic.default_settings("lateral", riders=1, speeds=(2.8, 3.6), duration=20.0,
                                          conditions=("haptics-on",))
    folder = synthetic.synthesize(settings, tmp_path_factory.mktemp("exits") / "data", workers=1)
    assert min(p.stat().st_size for p in (folder / "runs").iterdir()) >= products.MEMO_MIN_BYTES
    return folder


# --- workers that cannot start ---------------------------------------------------------------

# multiprocessing starts its children with this executable; a child that cannot exec it dies
# unseen (multiprocessing.util.spawnv_passfds ignores the failed exec) and the parent's next
# write to it raises BrokenPipeError, which bikeopt took for a closed stdout: exit 0, no
# output. The user's interpreter could not be executed by their account; a file without
# execute permission gives the same failed exec here, even as root.
NO_EXEC = """import multiprocessing, sys
multiprocessing.set_executable(sys.argv[1])
from bikeopt.cli.main import main
sys.exit(main(sys.argv[2:]))
"""


@pytest.mark.parametrize("command", ["run", "synth"])
@pytest.mark.slow
def test_workers_that_cannot_start_are_a_named_error_not_silent_success(command, tmp_path,
                                                                        dataset):
    interpreter = tmp_path / "python-not-executable"
    interpreter.write_text("not a program\n")
    interpreter.chmod(0o644)
    if command == "run":
        argv = ["run", problem_file(tmp_path / "p.py", dataset), "--out", "o", "--workers",
                "2", "--no-progress"]
    else:
        argv = ["data", "synth", "--kind", "lateral", "--riders", "4", "--duration", "12",
                "--workers", "2", "--out", "ds"]
    result = subprocess.run([sys.executable, "-c", NO_EXEC, str(interpreter), *map(str, argv)],
                            cwd=tmp_path, capture_output=True, text=True,
                            env=dict(os.environ, BIKEOPT_CACHE=str(tmp_path / "cache")))
    assert result.returncode == 2, (result.returncode, result.stdout, result.stderr)
    line = one_error_line(result)
    assert re.match(r"^bikeopt (run|data): error: worker processes = '", line), line
    assert f"Permission denied: '{interpreter}'" in line, line
    assert "can be started as a child process" in line
    assert not (tmp_path / "o").exists()


# --- read-only and unwritable caches ---------------------------------------------------------

MOUNT_READ_ONLY = ('mount --bind "$0" "$0" && mount -o remount,bind,ro "$0" && exec "$@"')


def _works(cmd) -> bool:
    try:
        return subprocess.run(cmd, capture_output=True, timeout=60).returncode == 0
    except (OSError, subprocess.SubprocessError):
        return False


def read_only_prefix(mechanism: str, cache: Path) -> list:
    """A command prefix under which ``cache`` cannot be written, or skip.

    ``mount``: a read-only bind mount of ``cache`` in a private mount namespace (EROFS, what
    the user saw). ``chmod``: ``cache`` without write permission, for a process that permission
    bits bind: this one if it is not root, else root without its capabilities (EACCES)."""
    cache.mkdir(parents=True, exist_ok=True)
    write = [sys.executable, "-c", f"open({str(cache / 'probe')!r}, 'w')"]
    if mechanism == "mount":
        prefix = ["unshare", "-m", "sh", "-c", MOUNT_READ_ONLY, str(cache)]
        if shutil.which("unshare") is None or not _works([*prefix, "true"]):
            pytest.skip("no private mount namespace (unshare -m) here")
    else:
        prefix = [] if os.geteuid() != 0 else ["setpriv", "--bounding-set=-all",
                                               "--inh-caps=-all"]
        if prefix and (shutil.which("setpriv") is None or not _works([*prefix, "true"])):
            pytest.skip("root here, and no setpriv to drop its capabilities")
        for dirpath, dirnames, filenames in os.walk(cache):
            for name in [".", *dirnames, *filenames]:
                path = Path(dirpath) / name
                path.chmod(stat.S_IMODE(path.stat().st_mode) & ~0o222)
    assert not _works([*prefix, *write]), "the cache must not be writable under the prefix"
    return prefix


def writable_again(cache: Path) -> None:
    for dirpath, dirnames, filenames in os.walk(cache):
        for name in [".", *dirnames, *filenames]:
            path = Path(dirpath) / name
            path.chmod(stat.S_IMODE(path.stat().st_mode) | 0o200)


@pytest.mark.parametrize("mechanism", ["mount", "chmod"])
@pytest.mark.slow
def test_a_read_only_cache_serves_what_it_holds_and_names_what_it_cannot_build(
        mechanism, tmp_path, dataset):
    cache = tmp_path / "cache"
    # Warm: the compiled maps of simulate, the hashes of the dataset's files.
    assert bikeopt([*SIM, "--out", "warm.csv"], tmp_path, cache).returncode == 0
    assert bikeopt(["fir", dataset, "--out", "fo1", "--no-progress", "--no-figures"], tmp_path,
                   cache).returncode == 0
    copy = tmp_path / "data2"  # the same content in new files: not yet hashed
    shutil.copytree(dataset, copy)
    prefix = read_only_prefix(mechanism, cache)
    try:
        before = snapshot(cache)
        result = bikeopt(["fir", copy, "--out", "fo2", "--no-progress", "--no-figures"],
                         tmp_path, cache, prefix)
        assert result.returncode == 0, result.stderr  # before: OSError from save_hash_memo
        result = bikeopt([*SIM, "--out", "again.csv"], tmp_path, cache, prefix)
        assert result.returncode == 0, result.stderr
        assert (tmp_path / "again.csv").read_bytes() == (tmp_path / "warm.csv").read_bytes()
        # The fit needs the FIR product of the copy, which is not in the cache.
        result = bikeopt(["run", problem_file(tmp_path / "p.py", copy), "--out", "o",
                          "--workers", "1", "--no-progress"], tmp_path, cache, prefix)
        assert result.returncode == 2, result.stderr
        line = one_error_line(result)
        reason = "Read-only file system" if mechanism == "mount" else "Permission denied"
        assert f"cache = '{cache}'; expected a writable cache folder for the FIR results" in line
        assert reason in line and "set BIKEOPT_CACHE to one" in line
        assert snapshot(cache) == before
    finally:
        writable_again(cache)


def test_a_cold_read_only_cache_runs_the_loop_uncompiled_with_one_warning(tmp_path):
    cache = tmp_path / "cold"
    prefix = read_only_prefix("mount", cache)
    result = bikeopt([*SIM, "--out", "a.csv"], tmp_path, cache, prefix)
    assert result.returncode == 0, result.stderr
    assert "Traceback" not in result.stderr
    assert result.stderr.count("CasADi functions run uncompiled") == 1, result.stderr
    assert "expected a writable cache folder for the compiled step map" in result.stderr
    assert len((tmp_path / "a.csv").read_text().splitlines()) == 601


def test_an_unwritable_memo_never_fails_and_a_build_there_is_one_named_error(tmp_path,
                                                                            monkeypatch,
                                                                            dataset):
    """A cache folder below a regular file can be neither created nor written (ENOTDIR), for
    root too: the memo is skipped; building a product raises the cache's error."""
    from bikeopt.data.identity import dataset_digest

    (tmp_path / "file").write_text("mine\n")
    monkeypatch.setenv("BIKEOPT_CACHE", str(tmp_path / "file" / "cache"))
    copy = tmp_path / "data"
    shutil.copytree(dataset, copy)
    assert dataset_digest(copy) == dataset_digest(dataset)  # before: NotADirectoryError
    with pytest.raises(CacheUnwritableError, match=r"^cache = '.*file/cache'; expected a "
                       r"writable cache folder for the test thing \(NotADirectoryError: "
                       r"\[Errno 20\] Not a directory\); set BIKEOPT_CACHE to one$"):
        products.obtain("test", {"x": 1}, lambda folder: None, describe="the test thing")
    assert (tmp_path / "file").read_text() == "mine\n"


def test_a_full_cache_names_the_space_and_how_to_free_it(tmp_path):
    def make(folder):
        raise OSError(28, "No space left on device", str(folder / "part.npy"))

    with pytest.raises(CacheUnwritableError, match=r"a cache folder with room for the test "
                       r"product .*No space left on device\); free space \('bikeopt cache "
                       r"--prune'"):
        products.obtain("test", {"x": 1}, make, root=tmp_path, describe="the test product")
    assert not [p for p in (tmp_path / "products" / "test").iterdir()]  # no temporary left


# --- temporaries of killed builds, and bikeopt cache -----------------------------------------

KILLED_BUILD = """import sys, time
from bikeopt.products import obtain

def make(folder):
    (folder / "part.bin").write_bytes(bytes(100_000))
    print(folder, flush=True)
    time.sleep(600)

obtain("compiled", {"test": "killed"}, make)
"""


def killed_build(cache: Path) -> Path:
    """The temporary folder of a product build killed with SIGKILL mid-way."""
    proc = subprocess.Popen([sys.executable, "-c", KILLED_BUILD], stdout=subprocess.PIPE,
                            text=True, env=dict(os.environ, BIKEOPT_CACHE=str(cache)))
    try:
        folder = Path(proc.stdout.readline().strip())
    finally:
        proc.kill()
        proc.wait()
    assert folder.is_dir() and (folder / "part.bin").is_file()
    return folder


def test_a_killed_builds_temporary_folder_is_gone_after_the_next_run(tmp_path):
    cache = tmp_path / "cache"
    dead = killed_build(cache)
    kind = dead.parent
    # What the next run must leave: not bikeopt's, a live build, another machine's build, a
    # build of earlier bikeopt (no host recorded) that changed lately.
    pid = temporaries.parse(dead).pid
    keep = [kind / ".mine.tmp", kind / f".{'a' * 32}.tmp{pid}-zzzzzzzz",
            temporaries.temporary_path(kind / ("b" * 32)),
            kind / f".{'c' * 32}.tmp{pid}-0123abcd@another-host_{temporaries.pid_namespace()}",
            kind / f".{'d' * 32}.tmp{pid}-0123abcd"]
    for path in keep:
        path.mkdir()
        (path / "x").write_text("mine\n")
    stale = kind / f".{'e' * 32}.old{pid}-0123abcd"  # earlier bikeopt's, unchanged for 2 days
    stale.mkdir()
    (stale / "x").write_text("old\n")
    two_days_ago = time.time() - 2 * 86400
    for path in (stale / "x", stale):
        os.utime(path, (two_days_ago, two_days_ago))

    result = bikeopt([*SIM, "--out", "a.csv"], tmp_path, cache)  # obtains compiled maps
    assert result.returncode == 0, result.stderr
    assert not dead.exists() and not stale.exists()
    assert all(path.is_dir() for path in keep)
    assert re.search(r"removed 2 temporary folder\(s\) or file\(s\) of killed builds from "
                     r".*compiled \(0\.1 MB\)", result.stderr), result.stderr


def make_cache(root: Path, monkeypatch) -> dict:
    """A cache with one entry of every state: path -> expected state."""
    def make(folder):
        (folder / "data.bin").write_bytes(bytes(50_000))

    current = products.obtain("test", {"x": 1}, make, root=root).folder
    with monkeypatch.context() as m:  # products of another bikeopt
        m.setattr(products, "code_identity", lambda: "0.0.9+" + "0" * 64)
        superseded = products.obtain("test", {"x": 2}, make, root=root).folder
        users = products.obtain("test", {"x": 3}, make, root=root).folder
    (users / "notes.txt").write_text("mine\n")  # no longer only bikeopt's
    kind = current.parent
    dead = kind / f".{current.name}.tmp{dead_pid()}-0123abcd@{temporaries.host()}_" \
                  f"{temporaries.pid_namespace()}"
    live = temporaries.temporary_path(kind / ("f" * 32))
    for path in (dead, live):
        path.mkdir()
        (path / "part.bin").write_bytes(bytes(30_000))
    (kind / "mine").mkdir()
    (root / "notes.txt").write_text("mine\n")
    return {current: "current", superseded: "superseded", users: "not a product",
            dead: "dead temporary", live: "temporary", kind / "mine": "not a product",
            root / "notes.txt": "not a product"}


def test_bikeopt_cache_lists_every_entry_and_prunes_only_superseded_and_dead(tmp_path,
                                                                            monkeypatch):
    cache = tmp_path / "cache"
    expected = make_cache(cache, monkeypatch)
    listing = bikeopt(["cache", "--json"], tmp_path, cache)
    assert listing.returncode == 0, listing.stderr
    states = {Path(e["path"]): e["state"] for e in json.loads(listing.stdout)["entries"]}
    assert {p: s for p, s in states.items() if p in expected} == expected
    text = bikeopt(["cache"], tmp_path, cache)
    assert "superseded" in text.stdout and "0.0.9+000000000000" in text.stdout

    before = snapshot(cache)
    dry = bikeopt(["cache", "--prune", "--dry-run", "--json"], tmp_path, cache)
    assert dry.returncode == 0, dry.stderr
    assert snapshot(cache) == before
    prunable = {p for p, s in expected.items() if s in ("superseded", "dead temporary")}
    sizes = {p: file_bytes(p) for p in prunable}
    assert {Path(e["path"]) for e in json.loads(dry.stdout)["removed"]} == prunable

    pruned = bikeopt(["cache", "--prune"], tmp_path, cache)
    assert pruned.returncode == 0, pruned.stderr
    assert f"freed {sum(sizes.values()):,} bytes" in pruned.stdout
    assert not any(p.exists() for p in prunable)
    kept = {rel: v for rel, v in before.items()
            if not any((cache / rel) == p or p in (cache / rel).parents for p in prunable)}
    assert snapshot(cache) == kept
    again = json.loads(bikeopt(["cache", "--json"], tmp_path, cache).stdout)
    assert not [e for e in again["entries"] if e["prunable"]]


# --- Ctrl-C ---------------------------------------------------------------------------------

def spawned_children(pid: int) -> list[int]:
    """Worker processes (multiprocessing's spawn_main) whose parent is ``pid``."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
                cmdline = (entry / "cmdline").read_bytes()
            except (OSError, IndexError):
                continue
            if ppid == pid and b"spawn_main" in cmdline:
                found.append(int(entry.name))
    return found


def interrupt(argv, cwd, cache, ready) -> tuple[subprocess.CompletedProcess, bool]:
    """Run ``bikeopt argv`` in its own process group and, once ``ready(proc)``, send SIGINT to
    the whole group, as a terminal's Ctrl-C does. Returns the result and whether a process of
    the group outlived the command by 10 s."""
    out, err = cwd / "stdout.txt", cwd / "stderr.txt"
    with open(out, "w") as fo, open(err, "w") as fe:
        proc = subprocess.Popen([sys.executable, "-m", "bikeopt.cli.main", *map(str, argv)],
                                cwd=cwd, stdout=fo, stderr=fe, start_new_session=True,
                                env=dict(os.environ, BIKEOPT_CACHE=str(cache)))
        try:
            deadline = time.monotonic() + 300
            while proc.poll() is None and not ready(proc) and time.monotonic() < deadline:
                time.sleep(0.02)
            assert proc.poll() is None, "the command must still be running when interrupted"
            os.killpg(proc.pid, signal.SIGINT)
            proc.wait(timeout=120)
            deadline = time.monotonic() + 10
            while time.monotonic() < deadline and _group_alive(proc.pid):
                time.sleep(0.1)
            left = _group_alive(proc.pid)
        finally:
            with_suppressed_kill(proc.pid)
    result = subprocess.CompletedProcess(argv, proc.returncode, out.read_text(), err.read_text())
    return result, left


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


def with_suppressed_kill(pgid: int) -> None:
    try:
        os.killpg(pgid, signal.SIGKILL)
    except ProcessLookupError:
        pass


@pytest.mark.skipif(not LINUX, reason="needs /proc")
@pytest.mark.slow
def test_ctrl_c_mid_batch_prints_one_line_and_the_batch_resumes(tmp_path, dataset):
    fir = tmp_path / "fir"
    assert bikeopt(["fir", dataset, "--out", fir, "--no-progress", "--no-figures"], tmp_path,
                   tmp_path / "cache").returncode == 0
    problem = problem_file(tmp_path / "p.py", dataset, speeds=(2.8, 3.6), starts=6, fir=fir)
    argv = ["run", problem, "--out", "o", "--workers", "2", "--no-progress", "--no-figures"]
    fits = tmp_path / "o" / "fits"
    # Mid-batch: the batch holds its folder and both workers run (fitting or importing to).
    result, left = interrupt(argv, tmp_path, tmp_path / "cache", lambda proc: (
        (tmp_path / "o").is_dir() and len(spawned_children(proc.pid)) == 2))
    assert result.returncode == 130, result.stderr
    assert result.stderr.splitlines() == [
        "bikeopt run: interrupted; rerun with --resume to continue"], result.stderr
    assert not left, "a process of the command outlived it"
    assert not list(fits.glob(".*tmp*"))
    again = bikeopt([*argv, "--resume"], tmp_path, tmp_path / "cache")
    assert again.returncode == 0, again.stderr
    assert sorted(p.name for p in fits.glob("*.json")) == [
        "zero-delay_haptics-on_2.8.json", "zero-delay_haptics-on_3.6.json"]


@pytest.mark.skipif(not LINUX, reason="needs /proc")
@pytest.mark.slow
def test_ctrl_c_while_synth_workers_start_prints_one_line(tmp_path):
    """SIGINT while the workers import bikeopt: before, each printed its own traceback."""
    argv = ["data", "synth", "--kind", "lateral", "--riders", "4", "--duration", "12",
            "--workers", "2", "--out", "ds"]
    result, left = interrupt(argv, tmp_path, tmp_path / "cache",
                             lambda proc: len(spawned_children(proc.pid)) == 2)
    assert result.returncode == 130, result.stderr
    assert result.stderr.splitlines() == ["bikeopt data: interrupted"], result.stderr
    assert not left, "a process of the command outlived it"


# --- broken pipes -----------------------------------------------------------------------------

@pytest.mark.parametrize("argv", [["eig", "--bicycle", "benchmark", "--json"],
                                  ["eig", "--bicycle", "benchmark"]])
def test_a_closed_stdout_ends_quietly_with_the_sigpipe_status(argv, tmp_path):
    read, write = os.pipe()
    os.close(read)  # the reader has gone before the first line
    try:
        proc = subprocess.run([sys.executable, "-m", "bikeopt.cli.main", *argv], stdout=write,
                              stderr=subprocess.PIPE, text=True, cwd=tmp_path,
                              env=dict(os.environ, BIKEOPT_CACHE=str(tmp_path / "cache")))
    finally:
        os.close(write)
    assert proc.returncode == 141, proc.stderr
    assert proc.stderr == ""


def test_a_broken_pipe_that_is_not_stdout_is_an_error(monkeypatch, capsys):
    import bikeopt.cli.eig
    from bikeopt.cli.main import main

    def broken(args):
        raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(bikeopt.cli.eig, "run", broken)
    assert main(["eig", "--bicycle", "benchmark"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("bikeopt eig: error: a pipe to another process broke in "
                          "test_exits_and_cache.py"), err
    assert "stdout was not the broken pipe" in err and len(err.splitlines()) == 1
