"""Run files: CSV and .npy with the same columns, encoded to and decoded from bytes.

- CSV: UTF-8, a header line naming the columns (any order), then one comma-separated row of
  numbers per sample. Written with ``%.17g`` so every float64 survives the round trip exactly.
- .npy: a one-dimensional NumPy structured array whose field names are the columns (float64),
  written with :func:`numpy.save` (no timestamps, so the same data gives the same bytes).

Both decoders check only the structure (columns present once, numbers parse, rows complete);
the meaning (finite values, regular time, length) is checked by :mod:`bikeopt.data.loader`.
"""

from __future__ import annotations

import io

import numpy as np

from bikeopt.data.format import COLUMNS
from bikeopt.errors import BikeoptInputError


def encode_run(columns: dict, order=COLUMNS, suffix: str = ".npy") -> bytes:
    """Bytes of a run file holding ``columns`` (name -> (N,) array) in ``order``.

    Parameters
    ----------
    columns : dict of str to ndarray, shape (N,)
        The columns to write, at least every name of ``order``.
    order : sequence of str
        Column order in the file.
    suffix : {".npy", ".csv"}
        File format.

    Returns
    -------
    bytes
        The file's content; the same columns always give the same bytes.
    """
    arrays = [np.asarray(columns[name], dtype=np.float64) for name in order]
    if suffix == ".npy":
        table = np.empty(arrays[0].shape[0], dtype=[(name, "<f8") for name in order])
        for name, a in zip(order, arrays, strict=True):
            table[name] = a
        buf = io.BytesIO()
        np.save(buf, table, allow_pickle=False)
        return buf.getvalue()
    if suffix == ".csv":
        buf = io.StringIO()
        buf.write(",".join(order) + "\n")
        np.savetxt(buf, np.column_stack(arrays), fmt="%.17g", delimiter=",")
        return buf.getvalue().encode("utf-8")
    raise BikeoptInputError("suffix", suffix, "'.npy' or '.csv'")


def decode_run(data: bytes, suffix: str, where: str) -> dict[str, np.ndarray]:
    """Columns of a run file: name -> float64 array of shape (N,).

    Parameters
    ----------
    data : bytes
        The file's content.
    suffix : {".csv", ".npy"}
        File format, from the file name.
    where : str
        The file, for error messages.

    Returns
    -------
    dict of str -> ndarray, shape (N,)
        Every name of :data:`~bikeopt.data.format.COLUMNS`.

    Raises
    ------
    BikeoptInputError
        Naming the file (``where``), the column or row, and what was expected, for a missing,
        extra or repeated column, text that is not a number, or an incomplete row.
    """
    if suffix == ".csv":
        return _decode_csv(data, where)
    if suffix == ".npy":
        return _decode_npy(data, where)
    raise BikeoptInputError("file", where, "a .csv or .npy run file")


def _check_names(names: list[str], where: str) -> None:
    missing = [c for c in COLUMNS if c not in names]
    extra = [n for n in names if n not in COLUMNS]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if missing:
        raise BikeoptInputError("columns", names, f"column(s) {missing} present too: each of "
                                f"{list(COLUMNS)} exactly once", where)
    if extra:
        raise BikeoptInputError("columns", names, f"no column(s) {extra}: only "
                                f"{list(COLUMNS)}", where)
    if repeated:
        raise BikeoptInputError("columns", names, f"column(s) {repeated} once each", where)


def _decode_npy(data: bytes, where: str) -> dict[str, np.ndarray]:
    try:
        table = np.load(io.BytesIO(data), allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise BikeoptInputError("file", where, f"a readable .npy file ({exc})") from None
    if not isinstance(table, np.ndarray) or table.dtype.names is None or table.ndim != 1:
        shape = getattr(table, "shape", None)
        raise BikeoptInputError("array", f"dtype {getattr(table, 'dtype', None)}, shape {shape}",
                                "a one-dimensional structured array with one field per column",
                                where)
    names = list(table.dtype.names)
    _check_names(names, where)
    out = {}
    for name in COLUMNS:
        if table.dtype[name].kind not in "fiu":
            raise BikeoptInputError(f"column {name!r}", str(table.dtype[name]),
                                    "a real numeric dtype (float64)", where)
        out[name] = np.ascontiguousarray(table[name], dtype=np.float64)
    return out


def _decode_csv(data: bytes, where: str) -> dict[str, np.ndarray]:
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise BikeoptInputError("file", where, f"UTF-8 text ({exc})") from None
    header, _, body = text.partition("\n")
    names = [n.strip() for n in header.strip().split(",")]
    _check_names(names, where)
    try:
        values = np.loadtxt(io.StringIO(body), delimiter=",", dtype=np.float64, ndmin=2)
    except ValueError:
        _locate_csv_problem(body, len(names), where)
        raise  # _locate_csv_problem always raises; kept for the type checker
    if values.shape[0] and values.shape[1] != len(names):
        raise BikeoptInputError("row 0 (line 2)", f"{values.shape[1]} fields",
                                f"{len(names)} fields like the header", where)
    if values.shape[0] == 0:
        values = np.empty((0, len(names)))
    return {name: np.ascontiguousarray(values[:, j]) for j, name in enumerate(names)}


def _locate_csv_problem(body: str, n_fields: int, where: str):
    """Find the first bad row of a CSV body that NumPy refused, and raise naming it."""
    for row, line in enumerate(body.split("\n")):
        if not line.strip():
            continue
        fields = line.split(",")
        label = f"row {row} (line {row + 2})"
        if len(fields) != n_fields:
            raise BikeoptInputError(label, f"{len(fields)} fields",
                                    f"{n_fields} comma-separated fields like the header", where)
        for j, f in enumerate(fields):
            try:
                float(f)
            except ValueError:
                raise BikeoptInputError(f"{label}, field {j + 1}", f.strip(), "a number",
                                        where) from None
    raise BikeoptInputError("file", where, "comma-separated numbers under the header")
