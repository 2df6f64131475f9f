"""The output folders of a reproduction: its root and one batch folder per part.

``bikeopt reproduce --out OUT`` writes ``OUT/report.md`` and ``OUT/table_3_1.json`` into the
root, a folder of kind ``reproduction``, and each part's fits, tables and figures into
``OUT/<problem file stem>/``, a folder of kind ``batch`` (the layout of ``bikeopt run``). All
are bikeopt's own folders (:mod:`bikeopt.batch.folder`): :func:`check_folders` refuses, before
any work, those the reproduction may not write, and :func:`root_folder` is the root opened for
writing. :func:`adopt` marks a folder an earlier bikeopt made (``bikeopt adopt DIR``): a
reproduction's root with its parts (each part as :func:`bikeopt.batch.adopt.survey` verifies a
batch folder; the root's ``report.md`` when it starts with the report's title and
``table_3_1.json`` when it is a list, once a part verifies), or any batch or bootstrap folder.
"""

from __future__ import annotations

from pathlib import Path

from bikeopt.batch import adopt as adoption
from bikeopt.batch.folder import OutputFolder
from bikeopt.batch.mark import check as check_folder
from bikeopt.batch.mark import read_marker
from bikeopt.batch.outputs import PATTERNS
from bikeopt.batch.runner import check_folders as check_part_folders
from bikeopt.batch.store import TaskStore
from bikeopt.errors import BikeoptInputError
from bikeopt.io import path_kind

REPORT_TITLE = "# Reproduction of the thesis's tables"
"""How ``report.md`` begins (:func:`bikeopt.thesis.report.render`)."""


def check_folders(p, field: str = "out") -> None:
    """Refuse, before any work, a root or part folder the reproduction may not write.

    Each part's folder must be new, empty of files or a batch folder of bikeopt's, and the root
    new, empty of files (beside its marked parts) or a reproduction's own, its part folders not
    links (:func:`bikeopt.batch.mark.check`). The parts are checked first, so a link or a
    user's file inside one is named as such.

    Parameters
    ----------
    p : Plan
        The reproduction (:func:`bikeopt.thesis.reproduction.plan`).
    field : str
        Named in errors (``--out`` for the command).
    """
    if path_kind(p.out) == "a symbolic link":  # not looked through for its parts
        raise BikeoptInputError(field, str(p.out), "a folder that is not a symbolic link "
                                "(bikeopt never writes through a link)")
    check_part_folders(p.tasks, [TaskStore(p.outs[t.source]) for t in p.tasks], field,
                       PATTERNS)
    check_folder(p.out, "reproduction", field, subfolders=[part.stem for part in p.parts],
                 files=("report.md", "table_3_1.json"))


def root_folder(p, log=None) -> OutputFolder:
    """The reproduction's root as an output folder (``report.md``, ``table_3_1.json``).

    Parameters
    ----------
    p : Plan
        The reproduction.
    log : file, optional
        Where files moved aside are reported.

    Returns
    -------
    OutputFolder
        Not yet open.
    """
    return OutputFolder(p.out, "reproduction", subfolders=[part.stem for part in p.parts],
                        log=log)


def survey(root, stems) -> adoption.Adoption:
    """What adopting ``root`` would mark, without writing anything.

    A reproduction with its parts, or else a batch or bootstrap folder
    (:func:`bikeopt.batch.adopt.survey`).

    Parameters
    ----------
    root : str or Path
        A folder without bikeopt's mark.
    stems : sequence of str
        The part folders a reproduction may have (the stems of
        :data:`bikeopt.thesis.reproduction.PARTS`).

    Returns
    -------
    Adoption
    """
    root = adoption.unmarked(root)
    parts = [root / stem for stem in stems if path_kind(root / stem) == "a folder"]
    if not parts or path_kind(root / "fits") is not None:
        return adoption.survey(root)
    files, inner, verified = {}, [], False
    for sub in parts:
        if read_marker(sub, "DIR") is not None:
            verified = True  # bikeopt's already
            continue
        try:
            inner.append(adoption.survey(sub, "batch"))
        except BikeoptInputError:  # nothing of it verifies: its files stay, out of any ledger
            continue
        verified = True
    if verified:
        report = root / "report.md"
        adoption.add_if(report, root, adoption.is_text(report)
                        and report.read_text(encoding="utf-8").startswith(REPORT_TITLE), files)
        table = root / "table_3_1.json"
        adoption.add_if(table, root, isinstance(adoption.read_or_none(table), list), files)
    return adoption.adoption_of(root, "reproduction", files, inner)


def adopt(root, stems, dry_run: bool = False) -> adoption.Adoption:
    """Mark ``root`` (and the folders adopted with it) as bikeopt's, with verified ledgers.

    Parameters
    ----------
    root : str or Path
        A folder an earlier bikeopt made (a reproduction, a batch or a bootstrap), without a
        mark.
    stems : sequence of str
        The part folders a reproduction may have.
    dry_run : bool
        Only survey: write nothing.

    Returns
    -------
    Adoption
        What was (or would be) marked.
    """
    found = survey(Path(root), stems)
    if not dry_run:
        adoption.mark(found)
    return found
