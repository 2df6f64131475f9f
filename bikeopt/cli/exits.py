"""How the ``bikeopt`` command ends when it does not finish: Ctrl-C and broken pipes.

- **Ctrl-C** (``KeyboardInterrupt``) prints one line, ``bikeopt CMD: interrupted`` and, for a
  command that continues where it stopped, how (``; rerun with --resume to continue``: the
  subcommand's ``resume_hint`` default), and exits with :data:`INTERRUPTED`. Worker processes
  leave the interrupt to the command (:mod:`bikeopt.parallel`), so nothing else is printed.
- **A closed stdout** (``bikeopt eig --json | head -1``: the reader left) ends the command
  quietly with :data:`BROKEN_STDOUT`, the status a shell reports for a program stopped by
  SIGPIPE: quiet, because the reader has what it wanted; not 0, because the command did not
  finish (under ``set -o pipefail`` a script sees it).
- **Any other broken pipe** (a child process that died or never started) is an error: one line
  naming where it happened, exit status 1. Before, every ``BrokenPipeError`` was taken for a
  closed stdout and the command exited 0 in silence, also when no worker could start.
"""

from __future__ import annotations

import os
import select
import stat
import sys
import traceback

INTERRUPTED = 130
"""Exit status after Ctrl-C (128 + SIGINT), as shells report it."""

BROKEN_STDOUT = 141
"""Exit status when stdout's reader has gone (128 + SIGPIPE), as shells report it."""


def interrupted_line(command: str, hint: str = "") -> str:
    """The one line printed after Ctrl-C.

    Parameters
    ----------
    command : str
        The subcommand, e.g. ``run``.
    hint : str
        How to continue, e.g. ``rerun with --resume to continue``; empty when the command
        cannot continue.

    Returns
    -------
    str
    """
    return f"bikeopt {command}".rstrip() + ": interrupted" + (f"; {hint}" if hint else "")


def stdout_is_broken() -> bool:
    """Whether stdout is a pipe or socket whose reading end has been closed.

    Returns
    -------
    bool
        False when stdout is a file or terminal, or still has a reader.
    """
    try:
        fd = sys.stdout.fileno()
        mode = os.fstat(fd).st_mode
    except (AttributeError, OSError, ValueError):
        return False
    if not (stat.S_ISFIFO(mode) or stat.S_ISSOCK(mode)):
        return False
    if hasattr(select, "poll"):
        poller = select.poll()
        poller.register(fd, select.POLLOUT)
        return any(ev & (select.POLLERR | select.POLLHUP) for _, ev in poller.poll(0))
    try:  # no poll(): a flush of the pending output fails the same way
        sys.stdout.flush()
    except BrokenPipeError:
        return True
    return False


def silence_stdout() -> None:
    """Point stdout at the null device, so the interpreter's last flush cannot fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (AttributeError, OSError, ValueError):
        pass


def broken_pipe_line(command: str, exc: BrokenPipeError) -> str:
    """The error line of a broken pipe that is not stdout's, naming where it broke.

    Parameters
    ----------
    command : str
    exc : BrokenPipeError

    Returns
    -------
    str
    """
    frames = traceback.extract_tb(exc.__traceback__)
    where = ""
    if frames:
        last = frames[-1]
        where = f" in {os.path.basename(last.filename)} line {last.lineno} ({last.name})"
    return (f"bikeopt {command}".rstrip() + f": error: a pipe to another process broke{where} "
            f"({type(exc).__name__}: {exc}); stdout was not the broken pipe")
