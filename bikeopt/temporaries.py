"""Temporary names that say which process on which machine made them, so a dead one is known.

bikeopt builds every cache product in a temporary folder beside its final place and renames it
into place when complete (:mod:`bikeopt.products`); a product being replaced is first renamed
aside, then deleted. A process killed meanwhile (SIGKILL, out of memory, power loss) leaves
the temporary behind, and only its name can say whose it was::

    .<name>.<role><pid>-<8 hex digits>@<host>_<PID namespace>

``role`` is ``tmp`` (being built) or ``old`` (being deleted), ``host`` the machine's host name
(letters, digits, ``.`` and ``-``) and the PID namespace the inode number of
``/proc/self/ns/pid`` (0 where there is none), e.g.
``.3f5a0c...tmp4711-1c2d3e4f@lab-pc-03_4026531836``.

A temporary is **dead** (:func:`is_dead`) when it was made on this host, in this PID
namespace, by a process that no longer exists. A cache may be shared between machines over a
network file system, or between containers through a volume: a process number means nothing
elsewhere, so a temporary of another host or namespace is never dead here; the next build on
its own machine removes it. A process number that has been reused keeps a dead temporary until
that process ends (never the other way round).

Names of earlier bikeopt (``.<name>.tmp<pid>-<8 hex>``, no host) are dead when no process of
that number exists here and nothing in them changed for :data:`LEGACY_IDLE` seconds: no build
goes a day without writing, so a live build of another machine sharing the cache is safe.

Locks were considered instead of names (a build holding ``flock`` on its folder): they cannot be
taken on a folder over NFS, and some network file systems keep locks local to each client, so
they would not say more than the host and process number.
"""

from __future__ import annotations

import contextlib
import functools
import os
import re
import shutil
import socket
import stat
import time
import uuid
from dataclasses import dataclass
from pathlib import Path

from bikeopt.errors import BikeoptInputError

ROLES = ("tmp", "old")
"""``tmp``: a folder or file being built; ``old``: a folder moved aside to be deleted."""

LEGACY_IDLE = 24 * 3600.0
"""Seconds without a change after which a temporary of the host-less naming is dead [s]."""

_NAME = re.compile(r"^\.(?P<name>.+)\.(?P<role>tmp|old)(?P<pid>\d+)-(?P<hex>[0-9a-f]{8})"
                   r"(?:@(?P<host>[A-Za-z0-9.-]+)_(?P<ns>\d+))?$")


@functools.lru_cache(maxsize=1)
def host() -> str:
    """This machine's host name as it appears in temporary names (``[A-Za-z0-9.-]``).

    Returns
    -------
    str
        At most 64 characters; ``unknown-host`` when the system gives none.
    """
    return re.sub(r"[^A-Za-z0-9.-]", "-", socket.gethostname())[:64] or "unknown-host"


@functools.lru_cache(maxsize=1)
def pid_namespace() -> int:
    """The PID namespace of this process (inode of ``/proc/self/ns/pid``), 0 where unknown.

    Returns
    -------
    int
    """
    try:
        return os.stat("/proc/self/ns/pid").st_ino
    except OSError:
        return 0


def temporary_path(final, role: str = "tmp") -> Path:
    """A new temporary name beside ``final``, naming this process, host and PID namespace.

    Parameters
    ----------
    final : str or Path
        The file or folder the temporary becomes (``tmp``) or was (``old``).
    role : {"tmp", "old"}

    Returns
    -------
    Path
        Not created here.
    """
    if role not in ROLES:
        raise BikeoptInputError("role", role, f"one of {list(ROLES)}")
    final = Path(final)
    return final.with_name(f".{final.name}.{role}{os.getpid()}-{uuid.uuid4().hex[:8]}"
                           f"@{host()}_{pid_namespace()}")


@dataclass(frozen=True)
class Temporary:
    """A temporary file or folder recognised by its name.

    Attributes
    ----------
    path : Path
    final : str
        Name of what it becomes or was (the product folder's name).
    role : {"tmp", "old"}
    pid : int
        The process that made it.
    host : str or None
        Its host name; None for a name of earlier bikeopt, which recorded none.
    namespace : int or None
        Its PID namespace; None with ``host``.
    """

    path: Path
    final: str
    role: str
    pid: int
    host: str | None
    namespace: int | None

    @property
    def here(self) -> bool:
        """Whether it was made on this host and in this PID namespace (False if unknown)."""
        return self.host == host() and self.namespace == pid_namespace()

    def describe(self) -> str:
        """Whose it is, for listings: ``process 4711 on this machine``, ``... on lab-pc-03``."""
        if self.host is None:
            return f"process {self.pid}, machine not recorded"
        return f"process {self.pid} on " + ("this machine" if self.here else self.host)


def parse(path) -> Temporary | None:
    """The temporary that ``path`` names, or None when the name is not one bikeopt makes.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    Temporary or None
    """
    path = Path(path)
    m = _NAME.match(path.name)
    if m is None:
        return None
    return Temporary(path, m["name"], m["role"], int(m["pid"]), m["host"],
                     None if m["ns"] is None else int(m["ns"]))


def process_exists(pid: int) -> bool:
    """Whether a process with this number exists here (one of another user counts).

    Parameters
    ----------
    pid : int

    Returns
    -------
    bool
    """
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def last_change(path) -> float:
    """The latest modification time of ``path`` and of everything below it [s since epoch].

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    float
        ``-inf`` when nothing can be read.
    """
    latest = float("-inf")
    for dirpath, dirnames, filenames in os.walk(path):
        for name in (".", *dirnames, *filenames):
            try:
                latest = max(latest, os.lstat(os.path.join(dirpath, name)).st_mtime)
            except OSError:
                continue
    if latest == float("-inf"):  # a file, not a folder
        try:
            latest = os.lstat(path).st_mtime
        except OSError:
            pass
    return latest


def is_dead(tmp: Temporary, now: float | None = None) -> bool:
    """Whether the process that made ``tmp`` is known to be gone (the rules above).

    Parameters
    ----------
    tmp : Temporary
    now : float, optional
        The current time [s since epoch] (default :func:`time.time`).

    Returns
    -------
    bool
    """
    if tmp.host is not None:
        return tmp.here and not process_exists(tmp.pid)
    if process_exists(tmp.pid):
        return False
    now = time.time() if now is None else now
    return now - last_change(tmp.path) >= LEGACY_IDLE


def tree_size(path) -> int:
    """Bytes in the regular files of ``path`` and below, links not followed (``du -sb``).

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    int
    """
    try:
        st = os.lstat(path)
    except OSError:
        return 0
    if not stat.S_ISDIR(st.st_mode):
        return st.st_size if stat.S_ISREG(st.st_mode) else 0
    total = 0
    for dirpath, _, filenames in os.walk(path):
        for name in filenames:
            with contextlib.suppress(OSError):
                st = os.lstat(os.path.join(dirpath, name))
                total += st.st_size if stat.S_ISREG(st.st_mode) else 0
    return total


def remove(path) -> bool:
    """Delete a temporary file or folder (links inside are removed, never followed).

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    bool
        Whether it is gone (False where the folder cannot be written).
    """
    try:
        if stat.S_ISDIR(os.lstat(path).st_mode):
            shutil.rmtree(path)
        else:
            os.unlink(path)
    except FileNotFoundError:
        return True  # another process removed it first
    except OSError:
        return not os.path.lexists(path)
    return True


def remove_dead(folder) -> list[tuple[Temporary, int]]:
    """Remove the dead temporaries directly in ``folder``.

    Parameters
    ----------
    folder : str or Path

    Returns
    -------
    list of (Temporary, int)
        What was removed, with its size [bytes]; a folder that cannot be listed or written
        gives what could be removed (nothing on a read-only cache).
    """
    try:
        names = sorted(os.listdir(folder))
    except OSError:
        return []
    removed = []
    for name in names:
        tmp = parse(Path(folder) / name)
        if tmp is not None and is_dead(tmp):
            size = tree_size(tmp.path)
            if remove(tmp.path):
                removed.append((tmp, size))
    return removed
