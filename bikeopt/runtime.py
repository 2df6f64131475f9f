"""Where bikeopt keeps its derived files, how many BLAS threads it runs with, which code it is.

One place for the process-wide facts:

- the cache folder (:func:`cache_root`): ``$BIKEOPT_CACHE`` if set, else ``~/.cache/bikeopt``;
  generated datasets, data products and compiled step maps live below it, and a cache that
  cannot take a new product gives one :class:`CacheUnwritableError` (:func:`unwritable`);
- BLAS threads (:func:`single_blas_thread`): bikeopt's arrays are long vectors where a threaded
  BLAS only adds overhead (a 12,000-sample dot product took 11 ms instead of 2 us on a loaded
  2-core machine), and bikeopt parallelises over processes instead. The ``bikeopt`` command sets
  one thread before NumPy is imported; worker processes inherit the setting;
- the code identity (:func:`code_identity`): the version plus a SHA-256 of bikeopt's own source
  files. ``__version__`` alone stays the same while the code changes, so it cannot tell a stored
  fit or a cached product made by other code; the identity is part of every product's key and
  of every fit's provenance, and ``bikeopt run --resume`` refits what other code made.
"""

from __future__ import annotations

import ast
import contextlib
import errno
import functools
import hashlib
import io
import json
import os
import tokenize
from pathlib import Path

from bikeopt import __version__
from bikeopt.errors import BikeoptInputError

CACHE_VARIABLE = "BIKEOPT_CACHE"
"""Environment variable naming the cache folder."""

BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
"""Environment variables that set the thread count of the BLAS libraries NumPy may use."""


def cache_root() -> Path:
    """The cache folder: ``$BIKEOPT_CACHE``, or ``~/.cache/bikeopt`` when it is unset.

    Returns
    -------
    Path
        Not created here; the writers create what they need below it.
    """
    return Path(os.environ.get(CACHE_VARIABLE) or Path.home() / ".cache" / "bikeopt")


class CacheUnwritableError(BikeoptInputError):
    """The cache folder cannot take a product being built (read-only, not ours, or full).

    Made by :func:`unwritable`; its field is ``cache`` and its value the cache folder.

    Parameters
    ----------
    field : str
        ``cache``.
    value : object
        The cache folder.
    expected : str
        What the cache must be, with the reason and how to choose another.
    where : str, optional
        Context prefixed to the message.
    """


def unwritable(cache, what: str, exc: OSError, advise: bool = True) -> CacheUnwritableError:
    """The one error of a cache that cannot take ``what``, naming the cache and the reason.

    Parameters
    ----------
    cache : str or Path
        The cache folder.
    what : str
        The product, e.g. ``the FIR results of data/lateral``.
    exc : OSError
        What writing gave.
    advise : bool
        Say how to use another cache folder (not when the folder itself is the task).

    Returns
    -------
    CacheUnwritableError
    """
    reason = f"{type(exc).__name__}: [Errno {exc.errno}] {exc.strerror or exc}"
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return CacheUnwritableError("cache", str(cache), f"a cache folder with room for {what} "
                                    f"({reason}); free space ('bikeopt cache --prune' removes "
                                    f"superseded products) or set {CACHE_VARIABLE} to another")
    advice = f"; set {CACHE_VARIABLE} to one" if advise else ""
    return CacheUnwritableError("cache", str(cache), f"a writable cache folder for {what} "
                                f"({reason}){advice}")


def single_blas_thread(environ: dict | None = None) -> dict:
    """Ask for one BLAS thread, unless the user chose a number already.

    Effective only before NumPy is imported in this process; child processes started
    afterwards inherit it.

    Parameters
    ----------
    environ : dict, optional
        The environment to change (default ``os.environ``).

    Returns
    -------
    dict
        The changed environment.
    """
    env = os.environ if environ is None else environ
    for name in BLAS_THREAD_VARIABLES:
        env.setdefault(name, "1")
    return env


def blas_kernels() -> str:
    """The BLAS libraries loaded in this process and the CPU kernel each dispatches to.

    Floating-point results depend on the kernel (:mod:`bikeopt.data.fingerprint`), so results
    record it. Read with threadpoolctl, after NumPy and SciPy are imported (their OpenBLAS
    libraries load with them; ``OPENBLAS_CORETYPE`` chooses the kernel).

    Returns
    -------
    str
        E.g. ``openblas 0.3.30 Haswell, openblas 0.3.31.188.0 Haswell`` (sorted), or
        ``unknown`` where threadpoolctl cannot tell.
    """
    try:
        from threadpoolctl import threadpool_info

        found = sorted(f"{i.get('internal_api', '?')} {i.get('version') or '?'} "
                       f"{i.get('architecture') or '?'}" for i in threadpool_info()
                       if i.get("user_api") == "blas")
    except Exception:  # a diagnostic: never fail a fit over it
        return "unknown"
    return ", ".join(found) or "unknown"


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity where the system reports it)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


CODE_DIGESTS = "code-digests.json"
"""File in the cache folder that maps a source file's SHA-256 to its code's (:func:`code_text`):
stripping docstrings and comments takes about a second for the whole package, reading the
map a few milliseconds, so each process does the work only for files it has not seen."""


def source_digest(package=None) -> str:
    """SHA-256 over the sorted relative paths and the code of a package's ``.py`` files.

    The code of a module is its source without docstrings, comments, trailing blanks and
    empty lines (:func:`code_text`): a docstring or a comment cannot change a result, so
    editing one leaves every stored fit and cached product current (issue 24). Per file the
    code's digest is looked up by the file's own digest in :data:`CODE_DIGESTS` and added
    there when new (where the cache cannot be read or written it is computed every time).

    Parameters
    ----------
    package : str or Path, optional
        The package folder (default: the folder of the bikeopt being run, installed or
        editable: the same files either way). Byte-compiled caches are not read.

    Returns
    -------
    str
        64 hexadecimal digits.
    """
    root = Path(package) if package is not None else Path(__file__).resolve().parent
    store = cache_root() / CODE_DIGESTS
    try:
        known = json.loads(store.read_text())
        known = known if isinstance(known, dict) else {}
    except (OSError, ValueError):
        known = {}
    used = {}
    digest = hashlib.sha256()
    for rel in sorted(p.relative_to(root).as_posix() for p in root.rglob("*.py")
                      if "__pycache__" not in p.parts):
        data = (root / rel).read_bytes()
        raw = hashlib.sha256(data).hexdigest()
        code = known.get(raw)
        if not isinstance(code, str):
            code = hashlib.sha256(code_text(data.decode("utf-8")).encode()).hexdigest()
        used[raw] = code
        # Name first, so no two different file sets give the same stream.
        digest.update(f"{rel}\0{code}\0".encode())
    if any(k not in known for k in used):
        # Other checkouts sharing the cache keep their entries, up to a bound.
        merged = {**known, **used} if len(known) < 20000 else used
        tmp = store.with_name(f"{store.name}.{os.getpid()}.tmp")
        try:
            store.parent.mkdir(parents=True, exist_ok=True)
            tmp.write_text(json.dumps(merged))
            os.replace(tmp, store)
        except OSError:
            # A read-only or full cache: the digest is the same, only slower next time.
            with contextlib.suppress(OSError):
                tmp.unlink(missing_ok=True)
    return digest.hexdigest()


def code_text(source: str) -> str:
    """A module's source without its docstrings and comments, blank lines dropped.

    Docstrings are the string constants that stand as statements (module, class, function
    and attribute docstrings), found by :mod:`ast`; comments by :mod:`tokenize`. Both give
    positions that do not depend on the Python version, so the identity is the same under
    every supported one. Strings that are values (assigned, passed, returned) are code.

    Parameters
    ----------
    source : str

    Returns
    -------
    str
    """
    lines = source.splitlines(keepends=True)

    def column(line: int, byte_col: int) -> int:
        # ast gives UTF-8 byte offsets, tokenize characters.
        return len(lines[line - 1].encode("utf-8")[:byte_col].decode("utf-8", errors="ignore"))

    spans = []
    for node in ast.walk(ast.parse(source)):
        for field in ("body", "orelse", "finalbody"):
            statements = getattr(node, field, None)
            for st in statements if isinstance(statements, list) else ():
                if (isinstance(st, ast.Expr) and isinstance(st.value, ast.Constant)
                        and isinstance(st.value.value, str)):
                    spans.append((st.lineno, column(st.lineno, st.col_offset),
                                  st.end_lineno, column(st.end_lineno, st.end_col_offset)))
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT:
            spans.append((*tok.start, *tok.end))
    text = list(lines)
    for l0, c0, l1, c1 in sorted(spans, reverse=True):
        if l0 == l1:
            text[l0 - 1] = text[l0 - 1][:c0] + text[l0 - 1][c1:]
        else:
            text[l0 - 1] = text[l0 - 1][:c0]
            text[l0:l1 - 1] = [""] * (l1 - 1 - l0)
            text[l1 - 1] = text[l1 - 1][c1:]
    kept = (line.rstrip() for line in "".join(text).splitlines())
    return "\n".join(line for line in kept if line.strip())


@functools.lru_cache(maxsize=1)
def code_identity() -> str:
    """Which bikeopt code this process runs: ``<version>+<source_digest()>``.

    Computed once per process (the source is read at the first call).

    Returns
    -------
    str
        E.g. ``0.1.0+3f5a...`` (the version, ``+``, 64 hexadecimal digits).
    """
    return f"{__version__}+{source_digest()}"
