"""The table of bad inputs run by tests/test_bad_inputs.py, and the set-up helpers of its cases.

To add a case, append a :class:`Case` to :data:`CASES`: the arguments, the fragments its error
line must hold (field, value, what was expected), and how to prepare the work folder.
"""

from __future__ import annotations

import json
import os
import shutil
import stat
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

GAINS = "--gains=-111.62,1.80,-248.74,45.60,-94.18,4.66"  # VDROP, Table 3.4, 2.8 m/s
SIM = ("simulate", "--model", "vdrop", "--speed", "2.8", GAINS, "--pulse", "100,0.2,0.5",
       "--duration", "3")
MISSING = "/nonexistent-bikeopt-test-dir"


@dataclass(frozen=True)
class Case:
    """One bad input.

    Attributes
    ----------
    id : str
    argv : tuple of str
        Arguments after ``bikeopt``; ``{data}`` is the work copy of the tiny dataset.
    expect : tuple of str
        Fragments the error line must hold: the field, the value, what was expected.
    setup : callable, optional
        ``setup(work)`` prepares the work folder (existing files, links, edits of the dataset).
    data : bool
        Copy the tiny dataset into ``work/data`` first.
    style : {"error", "check", "progress"}
        ``error``: stderr is the one error line. ``check``: ``data check``'s report (a FAILED
        line, then one problem per line). ``progress``: progress-bar output, then the error
        line, starting a line of its own.
    after : callable, optional
        ``after(work, result)``: further assertions (things outside the work folder).
    """

    id: str
    argv: tuple
    expect: tuple
    setup: Callable | None = None
    data: bool = False
    style: str = "error"
    after: Callable | None = None


# --- set-up helpers -------------------------------------------------------------------------

def steps(*functions):
    def run(work):
        for f in functions:
            f(work)
    return run


def file(name, text="mine\n"):
    def make(work):
        (work / name).parent.mkdir(parents=True, exist_ok=True)
        (work / name).write_text(text)
    return make


def folder(name):
    return lambda work: (work / name).mkdir(parents=True, exist_ok=True)


def link(name, target):
    def make(work):
        (work / name).parent.mkdir(parents=True, exist_ok=True)
        os.symlink(target, work / name)
    return make


def manifest_edit(change):
    """Edit ``data/manifest.json`` as JSON with ``change(obj)``."""
    def make(work):
        path = work / "data" / "manifest.json"
        obj = json.loads(path.read_text())
        change(obj)
        path.write_text(json.dumps(obj, indent=1))
    return make


def manifest_text(text):
    return lambda work: (work / "data" / "manifest.json").write_text(text)


def _first_run(work) -> Path:
    obj = json.loads((work / "data" / "manifest.json").read_text())
    return work / "data" / obj["runs"][0]["file"]


def _drop_checksums(obj):
    for r in obj["runs"]:
        r.pop("sha256", None)


def run_value(column, value, rows=None):
    """Set ``column`` of the first run's CSV to ``value`` (in row ``rows`` only, or in all)."""
    def make(work):
        path = _first_run(work)
        lines = path.read_text().rstrip("\n").split("\n")
        j = lines[0].split(",").index(column)
        for i in range(1, len(lines)):
            if rows is None or i - 1 in rows:
                parts = lines[i].split(",")
                parts[j] = value
                lines[i] = ",".join(parts)
        path.write_text("\n".join(lines) + "\n")
        manifest_edit(_drop_checksums)(work)
    return make


def duplicate_with_dot(obj):
    entry = dict(obj["runs"][0], run_id="copy")
    entry["file"] = entry["file"].replace("runs/", "runs/./")
    obj["runs"].append(entry)


def first_run_links_to(target):
    def make(work):
        path = _first_run(work)
        path.unlink()
        os.symlink(target, path)
        manifest_edit(_drop_checksums)(work)
    return make


def runs_folder_outside(work):
    shutil.move(work / "data" / "runs", work / "outside")
    os.symlink(work / "outside", work / "data" / "runs")


# --- problem files ------------------------------------------------------------------------------

HEAD = """from bikeopt.estimation import FitSettings, NonparametricOutputs
from bikeopt.model.riders import zero_delay
from bikeopt.thesis.conditions import lateral_problem

SETTINGS = FitSettings(starts=1, seed=0)
"""


def problem_file(name, grid='{"speed": [2.8]}', body="", rider="zero_delay()", data="",
                 signature="speed=2.8", settings=""):
    """A problem file in the work folder: HEAD, ``settings``, ``GRID = grid``, ``body``, and a
    ``problem()`` on ``rider``; ``data`` is the NonparametricOutputs keywords (default data)."""
    data_arg = f", data=NonparametricOutputs({data})" if data else ""
    text = (HEAD + settings + (f"GRID = {grid}\n" if grid else "") + body
            + f"\n\ndef problem({signature}):\n"
            + f"    return lateral_problem({rider}, 'haptics-on', speed{data_arg})\n")
    return file(name, text)


VDROP_FILE = ("from bikeopt.estimation import NonparametricOutputs\n"
              "from bikeopt.model.riders import vdrop\n"
              "from bikeopt.thesis.conditions import lateral_problem\n\n"
              "GRID = {'speed': [2.8]}\n\n\n"
              "def problem(speed=2.8):\n"
              "    return lateral_problem(vdrop(), 'haptics-on', speed, table='3.4',\n"
              "                           data=NonparametricOutputs('data'))\n")
"""A problem with published values on the tiny dataset: ``identifiability`` does its whole
analysis on it (the cases below would otherwise be refused for want of ``--at``)."""


def fir_folder(damage):
    """``bikeopt fir data --out fo`` in the work folder, then ``damage(folder)``."""
    def make(work):
        import subprocess
        import sys
        subprocess.run([sys.executable, "-m", "bikeopt.cli.main", "fir", str(work / "data"),
                        "--out", str(work / "fo"), "--no-progress", "--no-figures"], check=True,
                       capture_output=True, env=dict(os.environ,
                                                     BIKEOPT_CACHE=str(work.parent / "cache")))
        damage(work / "fo")
    return make


def truncate(name, size):
    def cut(folder):
        data = (folder / name).read_bytes()
        (folder / name).write_bytes(data[:size])
    return cut


# --- checks of things outside the work folder -------------------------------------------------

def still_char_device(path):
    def check(work, result):
        assert stat.S_ISCHR(os.lstat(path).st_mode)
    return check


def not_created(path):
    def check(work, result):
        assert not os.path.lexists(path)
    return check


def no_work(work, result):
    """Refused before any work: no data prepared (the cache is untouched), nothing printed."""
    assert not (work.parent / "cache").exists(), "data were prepared before the refusal"
    assert result.stdout == ""


# --- output folders that are bikeopt's alone (issue 22, item 5) -------------------------------

USERS_FILES = ("table_summary.csv", "table_mine.md", "report.md", "batch.json",
               "figures/gains_vs_speed_talk.png", "fits/vdrop_haptics-on_2.8.json")
"""A user's folder, named like bikeopt's outputs (the issue's report)."""

USERS_FOLDER = steps(*(file(f"DIR/{name}", f"mine: {name}\n") for name in USERS_FILES))
REFUSED_USERS_FOLDER = ("--out", "'DIR'", "expected a new or empty folder or one bikeopt made",
                        "it holds 6 files bikeopt did not write: batch.json, "
                        "figures/gains_vs_speed_talk.png, fits/vdrop_haptics-on_2.8.json, "
                        "report.md and 2 more", "'bikeopt adopt DIR' marks it")
TALK = steps(file("talk/gains_vs_speed_mytalk.png", "my figure\n"),
             file("talk/vaf_boxplot_paper.png", "my figure\n"))
"""A user's folder of figures named like bikeopt's summary figures."""


def marked(name, kind, made_by="bikeopt run"):
    """A folder with bikeopt's mark of ``kind`` (an empty ledger)."""
    def make(work):
        from bikeopt.batch.mark import new_marker, write_marker

        (work / name).mkdir(parents=True, exist_ok=True)
        write_marker(work / name, new_marker(kind, made_by))
    return make


def passwd_not_echoed(work, result):
    first = Path("/etc/passwd").read_text().split("\n")[0]
    assert first and first not in result.stdout + result.stderr


CASES = [
    # Overwrite rules: nothing replaced without --force; links, folders, devices never.
    Case("simulate-out-exists", SIM + ("--out", "old.csv"), ("--out", "'old.csv'", "--force"),
         file("old.csv")),
    Case("simulate-out-link-force", SIM + ("--out", "link.csv", "--force"),
         ("--out", "'link.csv'", "symbolic link"), steps(file("target.csv"),
                                                         link("link.csv", "target.csv"))),
    Case("simulate-out-dangling-link", SIM + ("--out", "link.csv"),
         ("--out", "'link.csv'", "symbolic link"), link("link.csv", "nowhere.csv")),
    Case("simulate-out-folder", SIM + ("--out", "d"), ("--out", "'d'", "folder"), folder("d")),
    Case("simulate-out-device", SIM + ("--out", "/dev/full", "--force"),
         ("--out", "'/dev/full'", "character device"), after=still_char_device("/dev/full")),
    Case("simulate-out-missing-root-folder", SIM + ("--out", f"{MISSING}/dir/a.csv"),
         ("--out", MISSING, "does not exist"), after=not_created(MISSING)),
    Case("simulate-out-under-a-file", SIM + ("--out", "f.txt/a.csv"),
         ("--out", "'f.txt/a.csv'", "is a regular file"), file("f.txt")),
    Case("simulate-plot-format", SIM + ("--out", "a.csv", "--plot", "x.xyz"),
         ("--plot", "'x.xyz'", ".png")),
    Case("simulate-plot-is-out", SIM + ("--out", "a.png", "--plot", "a.png"),
         ("--plot", "'a.png'", "other than --out")),
    Case("eig-plot-exists", ("eig", "--bicycle", "benchmark", "--plot", "rl.png"),
         ("--plot", "'rl.png'", "--force"), file("rl.png")),
    Case("fir-out-file", ("fir", "{data}", "--out", "o.txt"), ("--out", "'o.txt'", "a folder"),
         file("o.txt"), data=True),
    Case("fir-out-earlier-results", ("fir", "{data}", "--out", "fo", "--no-progress"),
         ("--out", "fir.json", "--force"), file("fo/fir.json"), data=True),
    Case("fir-out-earlier-figure", ("fir", "{data}", "--out", "fo", "--no-progress"),
         ("--out", "rider-irfs-train-haptics-on.png", "--force"),
         file("fo/figures/rider-irfs-train-haptics-on.png"), data=True),
    Case("fir-out-link", ("fir", "{data}", "--out", "fo", "--no-progress"),
         ("--out", "'fo'", "symbolic link"), steps(folder("real"), link("fo", "real")),
         data=True),
    Case("fir-figures-link", ("fir", "{data}", "--out", "fo", "--no-progress"),
         ("--out", "figures", "symbolic link"), steps(folder("elsewhere"),
                                                      link("fo/figures", "../elsewhere")),
         data=True),
    Case("haptics-out-earlier-report", ("haptics", "{data}", "--out", "ho", "--no-progress"),
         ("--out", "haptics.md", "--force"), file("ho/haptics.md"), data=True),
    Case("figures-out-earlier", ("figures", "closedloop", "--out", "figs"),
         ("--out", "models_after_first_pull.png", "--force"),
         file("figs/models_after_first_pull.png")),
    Case("figures-out-file", ("figures", "closedloop", "--out", "figs"),
         ("--out", "'figs'", "a folder"), file("figs")),
    Case("synth-out-file", ("data", "synth", "--kind", "lateral", "--out", "a.csv"),
         ("--out", "'a.csv'", "a folder"), file("a.csv")),
    Case("synth-out-dataset", ("data", "synth", "--kind", "lateral", "--riders", "1",
                               "--duration", "12", "--out", "data"),
         ("--out", "'data'", "--force"), data=True),
    Case("synth-out-missing-root-folder", ("data", "synth", "--kind", "lateral", "--out",
                                           f"{MISSING}/ds"),
         ("--out", MISSING, "does not exist"), after=not_created(MISSING)),
    Case("synth-runs-link", ("data", "synth", "--kind", "lateral", "--riders", "1",
                             "--duration", "12", "--out", "ds", "--force"),
         ("--out", "runs", "symbolic link"), steps(folder("elsewhere"),
                                                  link("ds/runs", "../elsewhere"))),
    Case("sensors-synth-existing", ("sensors", "synth", "raw", "--rides", "1"),
         ("RAW_DIR", "'raw'", "--force"), file("raw/raw.json", "{}")),
    Case("sensors-convert-existing", ("sensors", "convert", "raw", "--out", "data"),
         ("--out", "'data'", "--force"), data=True),
    Case("sensors-figures-existing", ("sensors", "figures", "raw", "--out", "sf"),
         ("--out", "fig_b1_roll.png", "--force"), file("sf/fig_b1_roll.png")),
    # simulate: sizes, speeds, pulses, gains.
    Case("simulate-duration-memory", SIM[:-1] + ("1e7", "--out", "a.csv"),
         ("--duration", "10000000.0", "of memory")),
    Case("simulate-duration-inf", SIM[:-1] + ("inf", "--out", "a.csv"),
         ("--duration", "inf", "finite")),
    Case("simulate-duration-one-step", SIM[:-1] + ("0.001", "--out", "a.csv"),
         ("--duration", "0.001", "two 5 ms steps")),
    *[Case(f"simulate-speed-{v}", SIM[:3] + (f"--speed={v}",) + SIM[5:] + ("--out", "a.csv"),
           ("--speed", shown, "0 < v <= 20 m/s"))
      for v, shown in (("-3", "-3.0"), ("0", "0.0"), ("1e9", "1000000000.0"))],
    Case("simulate-speed-nan", SIM[:3] + ("--speed=nan",) + SIM[5:] + ("--out", "a.csv"),
         ("--speed", "nan", "finite")),
    Case("simulate-pulse-after-end", SIM[:6] + ("--pulse", "100,0.2,5", "--duration", "3",
                                                "--out", "a.csv"),
         ("--pulse", "'100,0.2,5'", "before the end of the run")),
    Case("simulate-pulse-huge", SIM[:6] + ("--pulse=1e300,0.2,0.5", "--duration", "3", "--out",
                                           "a.csv"),
         ("--pulse AMPLITUDE", "1e+300", "1000 N")),
    Case("simulate-pulse-zero", SIM[:6] + ("--pulse", "0,0.2,0.5", "--duration", "3", "--out",
                                           "a.csv"),
         ("--pulse", "0,0.2,0.5", "not zero")),
    Case("simulate-unstable", SIM[:5] + ("--gains=-1000,1,1,1,1,1",) + SIM[6:-1]
         + ("30", "--out", "a.csv"), ("simulated", "UNSTABLE", "nothing was written")),
    Case("simulate-gains-1e150", SIM[:5] + ("--gains=1e150,1,1,1,1,1",) + SIM[6:]
         + ("--out", "a.csv"), ("simulated", "UNSTABLE", "nothing was written")),
    Case("simulate-gains-nan", SIM[:5] + ("--gains=nan,1,1,1,1,1",) + SIM[6:]
         + ("--out", "a.csv"), ("--gains K_phidot", "nan", "finite")),
    # eig: speeds outside 0..20 m/s.
    Case("eig-negative-speeds", ("eig", "--bicycle", "steer-by-wire", "--speeds=-5:5:0.5"),
         ("--speeds START", "-5.0", "0 <= v <= 20 m/s")),
    Case("eig-too-fast", ("eig", "--bicycle", "benchmark", "--speeds=0:1e6:1000"),
         ("--speeds STOP", "1000000.0", "0 <= v <= 20 m/s")),
    # data synth: sizes estimated first.
    Case("synth-duration-memory", ("data", "synth", "--kind", "lateral", "--duration", "1e9",
                                   "--out", "ds"), ("--duration", "1000000000.0", "of memory")),
    Case("synth-riders-disk", ("data", "synth", "--kind", "lateral", "--riders", "100000000",
                               "--out", "ds"), ("--riders", "100000000", "free on the disk")),
    Case("synth-duration-inf", ("data", "synth", "--kind", "lateral", "--duration", "inf",
                                "--out", "ds"), ("--duration", "inf", "finite")),
    Case("sensors-synth-duration-memory", ("sensors", "synth", "raw", "--duration", "1e9"),
         ("--duration", "1000000000.0", "of memory")),
    Case("sensors-synth-rides-disk", ("sensors", "synth", "raw", "--rides", "100000000"),
         ("--rides", "100000000", "free on the disk")),
    # Manifests that break Python's JSON parser.
    Case("manifest-5000-digit-integer", ("data", "check", "{data}"),
         ("manifest", "manifest.json", "digits"),
         manifest_text('{"format": "bikeopt-dataset", "version": ' + "9" * 5000 + "}"),
         data=True),
    Case("manifest-nested-100000-deep", ("data", "check", "{data}"),
         ("manifest", "manifest.json", "nested"), manifest_text("[" * 100_000 + "]" * 100_000),
         data=True),
    # An unknown key of a channel is named (before: "expected an object with 'name' and 'unit'",
    # which it was).
    Case("manifest-channel-unknown-key", ("data", "check", "{data}"),
         ("channels[2]", "['colour']", "only the keys ['name', 'unit']"),
         manifest_edit(lambda obj: obj["channels"][2].update(colour="red")), data=True),
    Case("manifest-channel-missing-unit", ("data", "check", "{data}"),
         ("channels[2].unit", "'missing'", "a value"),
         manifest_edit(lambda obj: obj["channels"][2].pop("unit")), data=True),
    # Datasets: one file twice, links out of the folder, implausible values.
    Case("dataset-dot-path-twice", ("data", "check", "{data}"),
         ("runs[2].file", "runs/", "a file of its own"), manifest_edit(duplicate_with_dot),
         data=True),
    Case("dataset-link-to-system-file", ("data", "check", "{data}", "--no-checksums"),
         ("file", "runs/", "link to a file outside"), first_run_links_to("/etc/passwd"),
         data=True, style="check", after=passwd_not_echoed),
    Case("dataset-runs-folder-is-link", ("data", "check", "{data}"),
         ("file", "runs/", "link to a file outside"), runs_folder_outside, data=True,
         style="check"),
    Case("dataset-value-1e300", ("data", "check", "{data}"),
         ("column 'phi', row 4", "1e+300", "1.5708 rad"), run_value("phi", "1e300", {4}),
         data=True, style="check"),
    Case("fir-value-1e300", ("fir", "{data}", "--out", "fo", "--no-progress"),
         ("column 'T_delta', row 7", "-1e+300", "100 N m"), run_value("T_delta", "-1e300", {7}),
         data=True),
    # The FIR progress bar: absent with --no-progress; otherwise ended before the error.
    Case("fir-no-progress", ("fir", "{data}", "--out", "fo", "--no-progress"),
         ("w", "'all zeros'", "not identically zero"), run_value("w", "0"), data=True),
    Case("fir-progress-then-error", ("fir", "{data}", "--out", "fo"),
         ("w", "'all zeros'", "not identically zero"), run_value("w", "0"), data=True,
         style="progress"),
    # Problem files: which file and line, exit 2, nothing fitted, nothing written.
    Case("run-problem-syntax-error", ("run", "p.py"), ("PROBLEM", "'p.py'", "line 6"),
         file("p.py", HEAD + 'GRID = {"speed": [2.8]\n')),
    Case("run-problem-raises", ("run", "p.py"), ("PROBLEM", "'p.py'", "line 6: RuntimeError"),
         file("p.py", HEAD + 'raise RuntimeError("boom")\n')),
    Case("run-problem-import-error", ("run", "p.py"), ("PROBLEM", "'p.py'", "line 1: "
         "ModuleNotFoundError"), file("p.py", "import bikeopt_nonexistent_module\n")),
    Case("run-problem-txt", ("run", "p.txt"), ("PROBLEM", "'p.txt'", "(*.py)"),
         problem_file("p.txt")),
    Case("run-grid-list", ("run", "p.py"), ("GRID", "[2.8, 3.6]", "a dict of keyword"),
         problem_file("p.py", grid="[2.8, 3.6]")),
    Case("run-grid-scalar", ("run", "p.py"), ("GRID['speed']", "2.8", "a list of values"),
         problem_file("p.py", grid='{"speed": 2.8}')),
    Case("run-grid-empty", ("run", "p.py"), ("GRID['speed']", "[]", "at least one value"),
         problem_file("p.py", grid='{"speed": []}')),
    Case("run-grid-swallowed-by-kwargs", ("run", "p.py"), ("GRID['rider']", "['a', 'b']",
         "not one taken by **kwargs"), problem_file("p.py", grid='{"speed": [2.8], "rider": '
                                                     '["a", "b"]}', signature="speed=2.8, **kw")),
    Case("run-name-too-long", ("run", "p.py"), ("problem name", "xxx", "at most 150 characters"),
         file("p.py", HEAD + 'import dataclasses\n\nGRID = {"speed": [2.8]}\n\n\n'
              'def problem(speed=2.8):\n    p = lateral_problem(zero_delay(), "haptics-on", '
              'speed)\n    return dataclasses.replace(p, name="x" * 300)\n')),
    Case("run-start-box-inverted", ("run", "p.py"), ("start box of K_phi", "(10.0, -10.0)",
         "low < high"), problem_file("p.py", rider="zero_delay().with_start_box(K_phi=(10, "
                                     "-10))")),
    Case("run-start-box-unknown-gain", ("run", "p.py"), ("gain", "'K_nope'", "one of"),
         problem_file("p.py", rider="zero_delay().with_start_box(K_nope=(-1, 1))")),
    Case("run-every-gain-fixed", ("run", "p.py"), ("rider", "every gain fixed",
         "at least one free gain"), problem_file("p.py", rider="zero_delay().fix(**dict.fromkeys"
                                                 "(zero_delay().gain_names, 0.0))")),
    Case("run-starts-not-whole", ("run", "p.py"), ("starts", "2.5", "a whole number >= 1"),
         problem_file("p.py", settings="SETTINGS = FitSettings(starts=2.5)\n")),
    Case("run-out-existing-file", ("run", "p.py", "--out", "f.txt"), ("--out", "'f.txt'",
         "a folder"), steps(problem_file("p.py"), file("f.txt"))),
    Case("run-seed-negative", ("run", "p.py", "--seed", "-5"), ("--seed", "'-5'",
         "a whole number >= 0"), problem_file("p.py")),
    Case("compare-seed-negative", ("compare", "p.py", "--seed", "-5"), ("--seed", "'-5'",
         "a whole number >= 0"), problem_file("p.py")),
    # Data of a problem: the rider that is not there, the runs that are all excluded.
    Case("compare-unknown-rider", ("compare", "p.py"), ("rider", "'rider99'", "['rider01']"),
         problem_file("p.py", data="'data', rider='rider99'"), data=True, style="progress"),
    Case("compare-every-run-excluded", ("compare", "p.py"), ("data", "'train/haptics-on'",
         "every one of its 1 runs was excluded: rider01_v2.8_haptics-on (VAF_delta undefined"),
         steps(*(run_value(c, "0") for c in ("phidot", "deltadot", "phi", "delta", "psi",
                                              "T_delta")), problem_file("p.py", data="'data'")),
         data=True, style="progress"),
    Case("run-fir-unreadable-json", ("run", "p.py", "--fir", "fo", "--out", "o"),
         ("file", "fir.json", "the readable fir.json"), steps(problem_file("p.py", data="'data'"),
         fir_folder(lambda fo: (fo / "fir.json").write_text('{"x": '))), data=True),
    Case("run-fir-truncated-npz", ("run", "p.py", "--fir", "fo", "--out", "o"),
         ("file", "nonparametric.npz", "whose SHA-256 fir.json records"),
         steps(problem_file("p.py", data="'data'"), fir_folder(truncate("nonparametric.npz",
                                                                         1000))), data=True),
    # Output folders of run and reproduce, the figure of identifiability (issue: h11).
    Case("run-out-under-a-file", ("run", "p.py", "--out", "f.txt/sub"),
         ("--out", "'f.txt/sub'", "is a regular file"), steps(problem_file("p.py"), file("f.txt"))),
    Case("run-out-missing-root-folder", ("run", "p.py", "--out", f"{MISSING}/deep/dir"),
         ("--out", MISSING, "does not exist"), problem_file("p.py"), after=not_created(MISSING)),
    Case("run-out-link", ("run", "p.py", "--out", "o"), ("--out", "'o'", "symbolic link"),
         steps(problem_file("p.py"), folder("real"), link("o", "real"))),
    # Output folders that are bikeopt's alone (issue 22, item 5): a folder without bikeopt's mark
    # that holds files, subfolders that are links, names bikeopt writes that are links.
    Case("run-out-users-folder", ("run", "p.py", "--out", "DIR"), REFUSED_USERS_FOLDER,
         steps(problem_file("p.py"), USERS_FOLDER), after=no_work),
    Case("reproduce-out-users-folder", ("reproduce", "--only", "D.1", "--out", "DIR"),
         REFUSED_USERS_FOLDER, USERS_FOLDER, after=no_work),
    Case("bootstrap-out-users-folder", ("bootstrap", "fit.json", "--out", "DIR"),
         REFUSED_USERS_FOLDER, steps(file("fit.json", "{}"), USERS_FOLDER), after=no_work),
    Case("run-out-one-file", ("run", "p.py", "--out", "DIR"),
         ("--out", "'DIR'", "it holds 1 file bikeopt did not write: notes/today.txt;"),
         steps(problem_file("p.py"), file("DIR/notes/today.txt"), folder("DIR/empty")),
         after=no_work),
    Case("run-figures-link", ("run", "p.py", "--out", "DIR"),
         ("--out", "'DIR/figures'", "not a symbolic link"),
         steps(problem_file("p.py"), TALK, link("DIR/figures", "../talk")), after=no_work),
    Case("run-fits-link", ("run", "p.py", "--out", "DIR"),
         ("--out", "'DIR/fits'", "not a symbolic link"),
         steps(problem_file("p.py"), file("myfits/zero-delay_haptics-on_2.8.json"),
               link("DIR/fits", "../myfits")), after=no_work),
    Case("run-figures-link-in-a-bikeopt-folder", ("run", "p.py", "--out", "DIR", "--resume"),
         ("--out", "'DIR/figures'", "not a symbolic link"),
         steps(problem_file("p.py"), marked("DIR", "batch"), TALK,
               link("DIR/figures", "../talk")), after=no_work),
    Case("run-lock-link", ("run", "p.py", "--out", "DIR"),
         ("--out", "'DIR/.batch.lock'", "symbolic link"),
         steps(problem_file("p.py"), file("mine.txt"), link("DIR/.batch.lock", "../mine.txt")),
         after=no_work),
    Case("run-fit-name-is-a-link", ("run", "p.py", "--out", "DIR"),
         ("--out", "'DIR/fits/zero-delay_haptics-on_2.8.json'", "symbolic link"),
         steps(problem_file("p.py"), marked("DIR", "batch"), file("mine.json"),
               link("DIR/fits/zero-delay_haptics-on_2.8.json", "../../mine.json")),
         after=no_work),
    Case("run-table-name-is-a-link", ("run", "p.py", "--out", "DIR"),
         ("--out", "'DIR/table_zero_delay.md'", "symbolic link"),
         steps(problem_file("p.py"), marked("DIR", "batch"), file("mine.md"),
               link("DIR/table_zero_delay.md", "../mine.md")), after=no_work),
    Case("run-out-broken-mark", ("run", "p.py", "--out", "DIR"),
         ("--out", "'DIR/.bikeopt-folder.json'", "valid JSON"),
         steps(problem_file("p.py"), file("DIR/.bikeopt-folder.json", "{")), after=no_work),
    Case("run-out-mark-with-absolute-path", ("run", "p.py", "--out", "DIR"),
         ("--out", "'DIR/.bikeopt-folder.json'", "the mark bikeopt writes",
          "files['/etc/passwd'] is not a relative path"),
         steps(problem_file("p.py"), file("DIR/.bikeopt-folder.json", json.dumps(
             {"format": "bikeopt-folder", "version": 1, "kind": "batch", "pending": {},
              "files": {"/etc/passwd": "0" * 64}}))), after=no_work),
    Case("run-out-reproduction-root", ("run", "p.py", "--out", "DIR"),
         ("--out", "'DIR'", "made for a batch of fits", "bikeopt reproduce made for a "
          "reproduction's report"),
         steps(problem_file("p.py"), marked("DIR", "reproduction", "bikeopt reproduce")),
         after=no_work),
    Case("bootstrap-out-batch-folder", ("bootstrap", "fit.json", "--out", "DIR"),
         ("--out", "'DIR'", "made for a bootstrap", "bikeopt run made for a batch of fits"),
         steps(file("fit.json", "{}"), marked("DIR", "batch")), after=no_work),
    Case("bootstrap-replicates-link", ("bootstrap", "fit.json", "--out", "DIR"),
         ("--out", "'DIR/replicates'", "not a symbolic link"),
         steps(file("fit.json", "{}"), file("mine/chunk_0000.json", "{}"),
               link("DIR/replicates", "../mine")), after=no_work),
    Case("reproduce-part-link", ("reproduce", "--only", "D.1", "--out", "DIR"),
         ("--out", "'DIR/vdrop_no_steer_rate'", "not a symbolic link"),
         steps(file("elsewhere/table_vdrop.md"), link("DIR/vdrop_no_steer_rate", "../elsewhere")),
         after=no_work),
    Case("reproduce-part-figures-link", ("reproduce", "--only", "D.1", "--out", "DIR"),
         ("--out", "'DIR/vdrop_no_steer_rate/figures'", "not a symbolic link"),
         steps(TALK, link("DIR/vdrop_no_steer_rate/figures", "../../talk")), after=no_work),
    Case("reproduce-part-users-folder", ("reproduce", "--only", "D.1", "--out", "DIR"),
         ("--out", "'DIR/vdrop_no_steer_rate'", "it holds 1 file bikeopt did not write: "
          "fits/x.json"),
         steps(marked("DIR", "reproduction", "bikeopt reproduce"),
               file("DIR/vdrop_no_steer_rate/fits/x.json")), after=no_work),
    Case("adopt-users-folder", ("adopt", "DIR"),
         ("DIR", "'DIR'", "none of its 6 files verifies as bikeopt's"), USERS_FOLDER),
    Case("reproduce-out-file", ("reproduce", "--only", "D.1", "--out", "f.txt"),
         ("--out", "'f.txt'", "a folder"), file("f.txt")),
    Case("reproduce-out-missing-root-folder", ("reproduce", "--only", "D.1", "--out",
                                               f"{MISSING}/deep/dir"),
         ("--out", MISSING, "does not exist"), after=not_created(MISSING)),
    Case("identifiability-plot-exists", ("identifiability", "p.py", "--profile", "K_phi",
                                         "--plot", "P.png"), ("--plot", "'P.png'", "--force"),
         steps(file("p.py", VDROP_FILE), file("P.png")), data=True),
    Case("identifiability-plot-format", ("identifiability", "p.py", "--plot", "x.xyz"),
         ("--plot", "'x.xyz'", ".png"), file("p.py", VDROP_FILE), data=True),
    Case("identifiability-plot-missing-root-folder", ("identifiability", "p.py", "--plot",
                                                      f"{MISSING}/deep/P.png"),
         ("--plot", MISSING, "does not exist"), file("p.py", VDROP_FILE), data=True,
         after=not_created(MISSING)),
    Case("bootstrap-replicates-1", ("bootstrap", "fit.json", "--replicates", "1"),
         ("--replicates", "'1'", "a whole number >= 2"), file("fit.json", "{}")),
    # Problem files and the options that narrow their grid.
    Case("run-problem-sys-exit", ("run", "p.py"), ("PROBLEM", "'p.py'", "line 7: SystemExit"),
         file("p.py", HEAD + "import sys\nsys.exit(3)\n")),
    Case("run-problem-call-sys-exit", ("run", "p.py"), ("problem()", "{'speed': 2.8}",
         "SystemExit: 4"), problem_file("p.py", body="import sys\n",
                                        rider="sys.exit(4)")),
    Case("bootstrap-out-file", ("bootstrap", "fit.json", "--out", "f.txt"),
         ("--out", "'f.txt'", "a folder"), steps(file("fit.json", "{}"), file("f.txt"))),
    Case("data-check-default-unknown", ("data", "check", "default:nope"),
         ("dataset", "'default:nope'", "default:lateral")),
    Case("run-speeds-twice", ("run", "p.py", "--speeds", "2.8,2.8"),
         ("--speeds", "'2.8,2.8'", "different values"), problem_file("p.py")),
    Case("run-speeds-not-in-data", ("run", "p.py", "--speeds", "3.0"),
         ("--speeds", "3.0", "2.8"), problem_file("p.py", data="'data'", signature="speed=3.0"),
         data=True),
    # Delays and the neuromuscular filter as parameters (docs/structure.md).
    Case("run-free-delays-of-zero-delay", ("run", "p.py"),
         ("model", "'zero-delay'", "a model with delays"),
         problem_file("p.py", rider="zero_delay().with_free_delays()")),
    Case("run-free-delays-bad-bounds", ("run", "p.py"),
         ("bounds of tau_vestibular", "(-0.1, 0.3)", "a lower bound >= 0 s"),
         problem_file("p.py", body="from bikeopt.model.riders import vdrop\n",
                      rider="vdrop().with_free_delays(bounds=(-0.1, 0.3))")),
    Case("identifiability-at-unknown-parameter",
         ("identifiability", "p.py", "--at", "tau_smell=0.1"),
         ("--at", "'tau_smell'", "a free parameter"), file("p.py", VDROP_FILE), data=True),
    # Model selection (issue 15, item 4).
    Case("select-one-file-without-models", ("select", "p.py"),
         ("PROBLEM", "'p.py'", "two or more problem files"), file("p.py", VDROP_FILE)),
    Case("select-unknown-model", ("select", "p.py", "--models", "vdrop,nope"),
         ("--models", "'nope'", "zero-delay"), file("p.py", VDROP_FILE)),
    Case("select-one-model", ("select", "p.py", "--models", "vdrop"),
         ("--models", "'vdrop'", "two or more models"), file("p.py", VDROP_FILE)),
    Case("select-models-with-two-files", ("select", "p.py", "q.py", "--models", "vdrop,dop"),
         ("--models", "'vdrop,dop'", "one problem file"),
         steps(file("p.py", VDROP_FILE), file("q.py", VDROP_FILE))),
    Case("select-option-not-in-grid", ("select", "p.py", "--models", "vdrop,dop", "--rider",
                                       "r1"), ("--rider", "'r1'", "problem files' grids"),
         file("p.py", VDROP_FILE)),
    Case("select-out-not-json", ("select", "p.py", "--models", "vdrop,dop", "--out", "x.txt"),
         ("--out", "'x.txt'", ".json"), file("p.py", VDROP_FILE)),
    Case("select-out-exists", ("select", "p.py", "--models", "vdrop,dop", "--out", "o.json"),
         ("--out", "'o.json'", "--force"), steps(file("p.py", VDROP_FILE), file("o.json"))),
    Case("select-missing-problem", ("select", "nothere.py", "--models", "vdrop,dop"),
         ("PROBLEM", "'nothere.py'", "an existing problem file")),
]
