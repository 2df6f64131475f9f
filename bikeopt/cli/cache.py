"""``bikeopt cache``: list the cache's products and prune what the running bikeopt cannot use."""

from __future__ import annotations

import json

from bikeopt.cache import PRUNABLE, prune, short_code, survey
from bikeopt.runtime import CACHE_VARIABLE, cache_root, code_identity


def register(sub) -> None:
    """Add the ``bikeopt cache`` subcommand and its options.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        Subcommands of the ``bikeopt`` parser (:func:`bikeopt.cli.main.build_parser`).
    """
    p = sub.add_parser("cache", help="list the cache's products; prune superseded ones",
                       description=f"List what the cache folder (${CACHE_VARIABLE}, default "
                       "~/.cache/bikeopt) holds: every product with its kind, key, size, the "
                       "bikeopt code that made it and whether the running bikeopt uses it "
                       "(current) or never will (superseded), and temporary folders of builds, "
                       "dead or alive. --prune removes the superseded products and the dead "
                       "temporaries, nothing else (docs/limits.md).")
    p.add_argument("--prune", action="store_true",
                   help="remove superseded products and temporaries of killed builds")
    p.add_argument("--dry-run", action="store_true",
                   help="with --prune (or alone): say what would be removed, remove nothing")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object (entries, and what was removed)")
    p.set_defaults(func=run)


def human(size: int) -> str:
    """A size in bytes as ``695.3 MB`` (SI units, as ``du --si``).

    Parameters
    ----------
    size : int
        [bytes]

    Returns
    -------
    str
    """
    for unit in ("B", "kB", "MB", "GB"):
        if size < 1000 or unit == "GB":
            return f"{size:.0f} {unit}" if unit == "B" else f"{size:.1f} {unit}"
        size /= 1000
    return ""  # not reached


def run(args) -> int:
    """List the cache, or prune it, and print what was freed.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of ``bikeopt cache``.

    Returns
    -------
    int
        Exit status 0.
    """
    root = cache_root()
    entries = survey(root)
    pruning = args.prune or args.dry_run
    removed = prune(entries, dry_run=args.dry_run, root=root) if pruning else []
    freed = sum(e.size for e in removed)
    if args.json:
        print(json.dumps({"cache": str(root), "code": code_identity(),
                          "entries": [e.to_json() for e in entries],
                          "removed": [e.to_json() for e in removed], "freed_bytes": freed,
                          "dry_run": bool(args.dry_run)}, indent=1))
        return 0
    print(f"cache {root} (this bikeopt: {short_code(code_identity())})")
    if not pruning:
        if not entries:
            print("  empty")
            return 0
        print(f"  {'KIND':<11} {'KEY':<16} {'SIZE':>9}  {'MADE BY':<18}  STATE")
        for e in entries:
            note = f" ({e.note})" if e.note else ""
            print(f"  {e.kind or '-':<11} {e.key[:16]:<16} {human(e.size):>9}  "
                  f"{short_code(e.made_by):<18}  {e.state}{note}")
        prunable = [e for e in entries if e.prunable]
        print(f"total {human(sum(e.size for e in entries))} in {len(entries)} entries; "
              f"prunable ({', '.join(PRUNABLE)}): {human(sum(e.size for e in prunable))} in "
              f"{len(prunable)} (removed by 'bikeopt cache --prune')")
        return 0
    verb = "would remove" if args.dry_run else "removed"
    for e in removed:
        print(f"{verb} {e.state} {e.kind} {e.key[:16]} ({e.size:,} bytes): {e.path}")
    print(f"{'would free' if args.dry_run else 'freed'} {freed:,} bytes ({human(freed)}) in "
          f"{len(removed)} entr{'y' if len(removed) == 1 else 'ies'}")
    return 0
