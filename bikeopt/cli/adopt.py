"""``bikeopt adopt DIR``: mark an output folder an earlier bikeopt made as bikeopt's own."""

from __future__ import annotations

from bikeopt.thesis.folders import adopt
from bikeopt.thesis.reproduction import PARTS


def register(sub) -> None:
    """Add the ``adopt`` subcommand to ``sub``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The ``add_subparsers()`` object of the ``bikeopt`` parser.
    """
    p = sub.add_parser("adopt", help="mark a folder an earlier bikeopt made as bikeopt's",
                       description="run, reproduce and bootstrap write only into new or empty "
                       "folders or folders bikeopt marked as its own (.bikeopt-folder.json, "
                       "with a ledger of the files it wrote). A folder an earlier bikeopt made "
                       "before marks existed is refused like any other; this command marks it, "
                       "listing in its ledger only the files it can verify as bikeopt's (fits "
                       "whose checksum holds, their figures, tables and summaries named as a "
                       "batch of them names them, bootstrap chunks, a reproduction's parts and "
                       "report). Every other file stays as it is and bikeopt never replaces or "
                       "removes it.")
    p.add_argument("folder", metavar="DIR", help="the folder (a run, reproduce or bootstrap "
                   "--out)")
    p.add_argument("--dry-run", action="store_true",
                   help="only print what would be marked")
    p.set_defaults(func=run)


def run(args) -> int:
    """Adopt the folder and print what was marked.

    Parameters
    ----------
    args : argparse.Namespace

    Returns
    -------
    int
        Exit status.
    """
    adoption = adopt(args.folder, [part.stem for part in PARTS], dry_run=args.dry_run)
    for line in adoption.lines(done=not args.dry_run):
        print(line)
    return 0
