"""Every change bikeopt makes in one of its own output folders, checked against its ledger.

An :class:`OutputFolder` is a folder of :mod:`bikeopt.batch.mark` opened for writing: its lock
(``.batch.lock``) held, its mark read (or written, when bikeopt claims the folder), and every
write, replacement and removal done by :meth:`OutputFolder.write` and
:meth:`OutputFolder.remove`, so the rules live here alone:

- a file is replaced or removed only while it holds the bytes its ledger entry records;
- a file at a name bikeopt must write that is not bikeopt's (the user's own, or bikeopt's
  changed since) is first moved aside to ``NAME.kept`` (``NAME.kept-2``, ...), byte for byte,
  and reported: it is never replaced;
- a file bikeopt would remove that is not bikeopt's stays; one bikeopt wrote and the user changed
  since is reported once and leaves the ledger (it is the user's now);
- before a file is published, the ledger is rewritten atomically (temporary file, fsync,
  rename) with the new file's hash as *pending*. A kill at any moment (SIGKILL, power loss)
  therefore leaves a ledger that knows every file bikeopt wrote: the next opening settles the
  pending entries against the files found, and removes the temporary files of those writes,
  which it recognises by their exact names (``.NAME.tmpPID-XXXXXXXX`` of a pending ``NAME``, or
  of the mark, written by a process that is dead). They are the only files bikeopt removes
  without a ledger entry.

The parent process of a batch writes every file and holds the lock, so ledger updates are never
concurrent; the ledger lives in memory while the folder is open and each rewrite carries all of
it, so no entry is lost when results arrive from many workers.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import os
import re
import sys
from pathlib import Path, PurePosixPath

from bikeopt.batch.mark import (
    KINDS,
    LOCK,
    MARKER,
    check,
    file_sha256,
    new_marker,
    write_marker,
)
from bikeopt.errors import BikeoptInputError
from bikeopt.io import atomic_write_bytes, path_kind
from bikeopt.temporaries import process_exists


class OutputFolder:
    """One of bikeopt's own output folders, opened for writing with :meth:`open`.

    Parameters
    ----------
    root : str or Path
        The folder (created and claimed when missing or empty of files).
    kind : str
        One of :data:`bikeopt.batch.mark.KINDS` (``batch``, ``reproduction``, ``bootstrap``).
    field : str
        Named in errors.
    subfolders : sequence of str, optional
        Subfolders written (default: those of ``kind``), which must not be links.
    log : file, optional
        Where files moved aside or left alone are reported (default stderr).
    """

    def __init__(self, root, kind: str, field: str = "out", subfolders=None, log=None):
        if kind not in KINDS:
            raise ValueError(f"kind {kind!r} is not one of {sorted(KINDS)}")
        self.root = Path(root)
        self.kind = kind
        self.field = field
        self.subfolders = tuple(KINDS[kind][0] if subfolders is None else subfolders)
        self.log = log
        self._marker: dict | None = None
        self._dirty = False
        self._reported: set[str] = set()

    # -- opening ---------------------------------------------------------------------------

    @contextlib.contextmanager
    def open(self):
        """Lock the folder, claim it or read its mark, and write the ledger back at the end.

        Yields
        ------
        OutputFolder
            ``self``, open.

        Raises
        ------
        BikeoptInputError
            As :func:`bikeopt.batch.mark.check`; for a folder that cannot be created; for a
            folder another process holds the lock of.
        """
        check(self.root, self.kind, self.field, self.subfolders)  # nothing created if refused
        with self.locked() as created:
            try:
                marker = check(self.root, self.kind, self.field, self.subfolders)
            except BikeoptInputError:  # a file appeared before the lock was taken
                if created:
                    with contextlib.suppress(OSError):
                        os.unlink(self.root / LOCK)
                raise
            self._marker = marker if marker is not None else new_marker(self.kind)
            self._dirty = marker is None
            try:
                self._settle()
                yield self
            finally:
                self.flush()
                self._marker = None

    @contextlib.contextmanager
    def locked(self):
        """Create the folder if missing and hold its lock (``.batch.lock``) for the block.

        The kernel releases the lock when the process dies, SIGKILL included.

        Yields
        ------
        bool
            Whether the lock file was created here.
        """
        fd, created = self._lock()
        try:
            yield created
        finally:
            os.close(fd)

    def _lock(self) -> tuple[int, bool]:
        """Create the folder if missing and hold its lock: ``(descriptor, lock file created)``."""
        try:
            self.root.mkdir(parents=True, exist_ok=True)
        except OSError as exc:  # a file on the way, a read-only disk: the folder's fault
            raise BikeoptInputError("out", str(self.root), "a folder bikeopt can create and "
                                    f"write to ({type(exc).__name__}: {exc.strerror})") from None
        path = self.root / LOCK
        created = path_kind(path) is None
        try:  # never truncated, never through a link: the name may be a file of the user's
            fd = os.open(path, os.O_RDONLY | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK
                         | os.O_CLOEXEC, 0o666)
        except OSError as exc:
            raise BikeoptInputError("out", str(self.root), "a folder bikeopt can create and "
                                    f"write to ({type(exc).__name__}: {exc.strerror})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise BikeoptInputError("--out", str(self.root), "a folder no other batch is "
                                    "writing to (another bikeopt run holds its lock)") from None
        return fd, created

    def _settle(self) -> None:
        """Settle the pending entries of a killed writer and remove its temporary files."""
        files, pending = self._marker["files"], self._marker["pending"]
        names = [MARKER]
        for rel, digest in sorted(pending.items()):
            if file_sha256(self.root / rel) == digest:
                files[rel] = digest
            names.append(rel)
        for rel in names:
            path = self.root / rel
            if path_kind(path.parent) != "a folder":
                continue
            form = re.compile(rf"^\.{re.escape(path.name)}\.tmp(\d+)-[0-9a-f]{{8}}$")
            for entry in path.parent.iterdir():
                found = form.match(entry.name)
                if found and not process_exists(int(found.group(1))) \
                        and path_kind(entry) == "a regular file":
                    with contextlib.suppress(FileNotFoundError):
                        entry.unlink()
        if pending:
            self._marker["pending"] = {}
            self._dirty = True

    # -- the ledger ------------------------------------------------------------------------

    @property
    def ledger(self) -> dict:
        """The files bikeopt wrote here: relative path -> SHA-256 (a copy)."""
        self._require_open()
        return dict(self._marker["files"])

    def relative(self, path) -> str:
        """``path`` as the ledger names it.

        Parameters
        ----------
        path : str or Path
            Relative to the folder, or absolute inside it.

        Returns
        -------
        str
            A relative POSIX path inside the folder.
        """
        path = Path(path)
        if path.is_absolute():
            path = Path(os.path.abspath(path)).relative_to(os.path.abspath(self.root))
        if not path.parts or ".." in path.parts:
            raise ValueError(f"{path} is not a file inside {self.root}")
        return PurePosixPath(*path.parts).as_posix()

    def owns(self, path) -> bool:
        """Whether the file at ``path`` holds the bytes bikeopt wrote there.

        Parameters
        ----------
        path : str or Path
            Relative to the folder, or absolute inside it.

        Returns
        -------
        bool
        """
        self._require_open()
        rel = self.relative(path)
        digest = file_sha256(self.root / rel)
        return digest is not None and digest in (self._marker["files"].get(rel),
                                                 self._marker["pending"].get(rel))

    def flush(self, durable: bool = True) -> None:
        """Write the ledger back (atomically, ``fsync`` unless ``durable`` is False) if changed.

        Parameters
        ----------
        durable : bool
        """
        if self._marker is None or not self._dirty:
            return
        write_marker(self.root, self._marker, durable, self.field)
        self._dirty = False

    # -- changes ---------------------------------------------------------------------------

    def write(self, path, data: bytes, durable: bool = True) -> Path:
        """Write ``data`` at ``path`` atomically, replacing only a file bikeopt wrote there.

        A file there that is not bikeopt's is first moved aside (module docstring).

        Parameters
        ----------
        path : str or Path
            Relative to the folder, or absolute inside it; missing subfolders are created.
        data : bytes
            The whole content.
        durable : bool
            ``fsync`` the file, its folder and the ledger (a batch's finished fits).

        Returns
        -------
        Path
            The file written.

        Raises
        ------
        BikeoptInputError
            For a link, folder or device at ``path`` or on the way to it.
        """
        self._require_open()
        rel = self.relative(path)
        target = self.root / rel
        self._check_parents(rel)
        kind = path_kind(target)
        if kind not in (None, "a regular file"):
            raise BikeoptInputError(self.field, str(target), f"a new file name or a regular file "
                                    f"(this is {kind}, which bikeopt never replaces or writes "
                                    "through)")
        replace = kind is not None and self.owns(rel)
        if kind is not None and not replace:
            self._set_aside(rel)
        digest = hashlib.sha256(data).hexdigest()
        self._marker["pending"][rel] = digest
        self._dirty = True
        self.flush(durable)  # before the file exists: a kill after it leaves a known file
        atomic_write_bytes(target, data, durable, overwrite=replace, field=self.field)
        self._marker["files"][rel] = digest
        del self._marker["pending"][rel]
        self._dirty = True  # written with the next change, or when the folder closes
        return target

    def remove(self, path) -> bool:
        """Remove the file at ``path`` if it holds the bytes bikeopt wrote there.

        Anything else stays; a file bikeopt wrote and the user changed since is reported once
        and leaves the ledger.

        Parameters
        ----------
        path : str or Path
            Relative to the folder, or absolute inside it.

        Returns
        -------
        bool
            Whether a file was removed.
        """
        self._require_open()
        rel = self.relative(path)
        target = self.root / rel
        files = self._marker["files"]
        if path_kind(target) is None:
            if files.pop(rel, None) is not None:
                self._dirty = True
            return False
        if self.owns(rel):
            with contextlib.suppress(FileNotFoundError):
                target.unlink()
            files.pop(rel, None)
            self._dirty = True
            return True
        if rel in files:
            del files[rel]
            self._dirty = True
            self._report(rel, f"bikeopt: {rel} in {self.root} was changed since bikeopt wrote "
                         "it: left as it is (it is no longer bikeopt's to remove)")
        return False

    def _set_aside(self, rel: str) -> Path:
        """Move the file at ``rel`` (not bikeopt's) to a new name beside it, byte for byte."""
        source = self.root / rel
        for n in range(1, 10_000):
            target = source.with_name(f"{source.name}.kept" + (f"-{n}" if n > 1 else ""))
            try:
                os.link(source, target, follow_symlinks=False)  # fails on a taken name
            except FileExistsError:
                continue
            except OSError as exc:
                if exc.errno not in (errno.EPERM, errno.EOPNOTSUPP, errno.EMLINK, errno.EXDEV):
                    raise
                if path_kind(target) is not None:  # no hard links here: check, then rename
                    continue
                os.rename(source, target)
            else:
                os.unlink(source)  # its bytes stay under the new name
            break
        else:
            raise BikeoptInputError(self.field, str(source), "a name bikeopt can move aside "
                                    "(NAME.kept-1 to NAME.kept-9999 are all taken)")
        self._marker["files"].pop(rel, None)
        kept = PurePosixPath(rel).with_name(target.name).as_posix()
        self._report(rel, f"bikeopt: {rel} in {self.root} is not the file bikeopt wrote there; "
                     f"kept as {kept}, byte for byte, and {rel} written anew")
        return target

    def _check_parents(self, rel: str) -> None:
        """Refuse a link (or a file) among the folders between the root and ``rel``."""
        here = self.root
        for part in PurePosixPath(rel).parts[:-1]:
            here = here / part
            kind = path_kind(here)
            if kind == "a symbolic link":
                raise BikeoptInputError(self.field, str(here), "a folder that is not a "
                                        "symbolic link (bikeopt never writes through a link)")
            if kind not in (None, "a folder"):
                raise BikeoptInputError(self.field, str(here), f"a folder (this is {kind})")

    def _report(self, rel: str, line: str) -> None:
        if rel not in self._reported:
            self._reported.add(rel)
            print(line, file=self.log or sys.stderr)

    def _require_open(self) -> None:
        if self._marker is None:
            raise RuntimeError(f"{self.root} is not open (use OutputFolder.open())")

