"""Profile CSV (``x,z``) and long scan CSV (``profile,x,z``): exact round trips, a compiled parser
for large files, errors that name the line and column.
"""
from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np

from deburr_lab.errors import DataError
from deburr_lab.io.scan import Profile, Scan
from deburr_lab.io.units import read_text, unit_scale

__all__ = ['read_profile_csv', 'read_scan_csv', 'write_profile_csv', 'write_scan_csv']


def _parse_csv(path, text, columns):
    """Numeric rows of a CSV with header ``columns``; empty / NaN z cells become NaN.

    Returns ``(values (R, C) float64, lines (R,) int64)`` with the 1-based file line of each row.
    Blank lines are skipped. One call into numpy's C parser does the work; only a file it rejects
    goes through the cell-by-cell parser, which names the bad line and column.
    """
    stripped = text.lstrip()
    first = text[:len(text) - len(stripped)].count("\n")  # 0-based line of the header
    cut = stripped.find("\n")
    header_line = stripped if cut < 0 else stripped[:cut]
    header = [c.strip().lower() for c in header_line.split(",")]
    if header != list(columns):
        raise DataError(path, f"line {first + 1}: header must be {','.join(columns)!r}, got "
                              f"{header_line.strip()[:60]!r}")
    body = "" if cut < 0 else stripped[cut + 1:].rstrip()
    if not body:
        raise DataError(path, "header only, no data rows")
    parsed = _parse_with_kernel(body, len(columns)) if len(body) >= _KERNEL_MIN_CHARS else None
    if parsed is not None:
        values, line_no = parsed[0], parsed[1] + (first + 2)
    else:
        values, line_no = _parse_with_loadtxt(path, text, body, first, columns)
    bad = ~np.isfinite(values[:, :-1])
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise DataError(path, f"line {line_no[r]}, column {columns[c]!r}: "
                              f"{values[r, c]!r} is not a finite number")
    if np.isinf(values[:, -1]).any():
        r = int(np.flatnonzero(np.isinf(values[:, -1]))[0])
        raise DataError(path, f"line {line_no[r]}, column {columns[-1]!r}: infinite value")
    return values, line_no

def _parse_with_loadtxt(path, text, body, first, columns):
    if "\n\n" in body:
        kept = [(first + 2 + i, line) for i, line in enumerate(body.split("\n")) if line.strip()]
        line_no = np.array([n for n, _ in kept], dtype=np.int64)
        body = "\n".join(line for _, line in kept)
    else:
        line_no = np.arange(first + 2, first + 3 + body.count("\n"), dtype=np.int64)
    joined = body
    # empty cells -> nan, so numpy's C parser takes the whole body in one call
    for old, new in ((",\n", ",nan\n"), (",,", ",nan,"), (",,", ",nan,"), ("\n,", "\nnan,")):
        if old in joined:
            joined = joined.replace(old, new)
    if joined.endswith(","):
        joined += "nan"
    if joined.startswith(","):
        joined = "nan" + joined
    try:
        values = np.loadtxt(io.StringIO(joined), delimiter=",", comments=None, ndmin=2,
                            dtype=np.float64, quotechar=None)
        if values.shape != (line_no.size, len(columns)):
            raise ValueError("row count")  # e.g. whitespace-only lines: let the slow parser see
    except ValueError:
        values, line_no = _parse_csv_slowly(path, text.split("\n"), first, columns)
    return values, line_no

# Files smaller than this (characters after the header) skip the compiled parser: numba's import
# and cache load (~0.5 s) would cost more than numpy's parser saves.
_KERNEL_MIN_CHARS = 2_000_000

_P10 = np.array([10.0 ** k for k in range(23)])  # exact doubles: Clinger's fast path bound

_KERNEL = []

def _csv_kernel(buf, ncols, p10, out, lines, fb_row, fb_col, fb_start, fb_end):
    """Parse ASCII CSV bytes of ``ncols`` numeric columns into ``out`` (compiled with numba).

    A decimal with at most 2**53 as integer mantissa and a power of ten within 1e+-22 is one
    exactly rounded IEEE multiplication or division (Clinger 1990), so it equals Python's
    ``float``; any other number is handed back as a text span (``fb_*``) for ``float``. Empty and
    ``nan`` cells give NaN (empty only in the last column). Returns ``(status, rows, n_fallback)``;
    status 0 is success, negative means "let the general parser look at this file".
    """
    n = buf.size
    maxrows, maxfb = out.shape[0], fb_row.size
    i, row, line, nfb = 0, 0, 0, 0
    while i < n:
        j = i
        while j < n and (buf[j] == 32 or buf[j] == 9 or buf[j] == 13):
            j += 1
        if j >= n:
            break
        if buf[j] == 10:  # blank line
            i = j + 1
            line += 1
            continue
        if row >= maxrows:
            return -1, row, nfb
        col = 0
        while True:
            while i < n and (buf[i] == 32 or buf[i] == 9):
                i += 1
            start = i
            neg = False
            if i < n and (buf[i] == 45 or buf[i] == 43):
                neg = buf[i] == 45
                i += 1
            mant, exp10, ndig, exact = 0, 0, 0, True
            while i < n and 48 <= buf[i] <= 57:
                if mant < 100000000000000000:
                    mant = mant * 10 + (np.int64(buf[i]) - 48)
                else:
                    exact = False
                ndig += 1
                i += 1
            if i < n and buf[i] == 46:
                i += 1
                while i < n and 48 <= buf[i] <= 57:
                    if mant < 100000000000000000:
                        mant = mant * 10 + (np.int64(buf[i]) - 48)
                        exp10 -= 1
                    else:
                        exact = False
                    ndig += 1
                    i += 1
            value = 0.0
            if ndig > 0:
                if i < n and (buf[i] == 101 or buf[i] == 69):
                    i += 1
                    eneg = False
                    if i < n and (buf[i] == 45 or buf[i] == 43):
                        eneg = buf[i] == 45
                        i += 1
                    ed, ev = 0, 0
                    while i < n and 48 <= buf[i] <= 57:
                        if ev < 100000:
                            ev = ev * 10 + (np.int64(buf[i]) - 48)
                        ed += 1
                        i += 1
                    if ed == 0:
                        return -2, row, nfb
                    exp10 += -ev if eneg else ev
                if exact and mant <= 9007199254740992 and -22 <= exp10 <= 22:
                    if exp10 >= 0:
                        value = np.float64(mant) * p10[exp10]
                    else:
                        value = np.float64(mant) / p10[-exp10]
                    if neg:
                        value = -value
                else:
                    if nfb >= maxfb:
                        return -3, row, nfb
                    fb_row[nfb], fb_col[nfb], fb_start[nfb], fb_end[nfb] = row, col, start, i
                    nfb += 1
            elif i + 3 <= n and (buf[i] | 32) == 110 and (buf[i + 1] | 32) == 97 \
                    and (buf[i + 2] | 32) == 110:
                value = np.nan
                i += 3
            elif i == start and (i >= n or buf[i] == 44 or buf[i] == 10 or buf[i] == 13):
                if col != ncols - 1:
                    return -2, row, nfb
                value = np.nan
            else:
                return -2, row, nfb
            while i < n and (buf[i] == 32 or buf[i] == 9 or buf[i] == 13):
                i += 1
            if col >= ncols:
                return -2, row, nfb
            out[row, col] = value
            col += 1
            if i < n and buf[i] == 44:
                i += 1
                continue
            if i >= n or buf[i] == 10:
                if col != ncols:
                    return -2, row, nfb
                lines[row] = line
                row += 1
                line += 1
                i += 1
                break
            return -2, row, nfb
    return 0, row, nfb

def _compiled_kernel():
    if not _KERNEL:
        try:
            from numba import njit
        except ImportError:  # the numpy parser still works
            _KERNEL.append(None)
        else:
            _KERNEL.append(njit(cache=True, nogil=True)(_csv_kernel))
    return _KERNEL[0]

def warm_up():
    """Compile (or load from numba's cache) the parser of large CSV files."""
    if _compiled_kernel() is not None:
        _parse_with_kernel("1.5,2.25\n3,4\n", 2)


def _parse_with_kernel(body, ncols):
    """``(values (R, ncols), line offsets (R,))`` via the compiled parser, or None to fall back."""
    kernel = _compiled_kernel()
    data = body.encode("utf-8")
    if kernel is None or len(data) != len(body):  # non-ASCII text: the general parsers decide
        return None
    buf = np.frombuffer(data, dtype=np.uint8)
    maxrows = data.count(b"\n") + 1
    out = np.empty((maxrows, ncols))
    lines = np.empty(maxrows, dtype=np.int64)
    maxfb = max(10_000, maxrows * ncols // 20)
    fb = [np.empty(maxfb, dtype=np.int64) for _ in range(4)]
    status, rows, nfb = kernel(buf, ncols, _P10, out, lines, *fb)
    if status != 0:
        return None
    fb_row, fb_col, fb_start, fb_end = (a[:nfb] for a in fb)
    for r, c, a, b in zip(fb_row.tolist(), fb_col.tolist(), fb_start.tolist(), fb_end.tolist()):
        out[r, c] = float(body[a:b])
    return out[:rows], lines[:rows]

def _parse_csv_slowly(path, lines, first, columns):
    """Cell-by-cell parse that names the first bad line and column (only runs on bad files)."""
    rows, line_no = [], []
    for i in range(first + 1, len(lines)):
        line = lines[i]
        if not line.strip():
            continue
        line_no.append(i + 1)
        cells = line.split(",")
        if len(cells) != len(columns):
            raise DataError(path, f"line {i + 1}: expected {len(columns)} columns "
                                  f"({','.join(columns)}), got {len(cells)}")
        row = []
        for name, cell in zip(columns, cells):
            cell = cell.strip()
            if cell == "" and name == columns[-1]:
                row.append(np.nan)
                continue
            try:
                row.append(float(cell))
            except ValueError:
                what = "empty cell" if cell == "" else f"{cell[:30]!r} is not a number"
                raise DataError(path, f"line {i + 1}, column {name!r}: {what}") from None
        rows.append(row)
    return (np.array(rows, dtype=np.float64).reshape(-1, len(columns)),
            np.array(line_no, dtype=np.int64))

def read_profile_csv(path, units=None):
    """Read one profile from a CSV with header ``x,z``.

    Parameters
    ----------
    path : str or os.PathLike
    units : {"mm", "m", "um"}, optional
        Units of the file. Without it, an x-span that looks like metres (< 0.5 with |x| < 1) or
        micrometres (> 5000) raises DataError with a hint.

    Returns
    -------
    Profile
        ``x (M,)``, ``z (M,)`` in mm in file order; an empty or NaN z is a dropout
        (``valid = False``, ``z = NaN``).

    Raises
    ------
    DataError
        Empty file, header only, wrong header, a non-numeric or empty x cell, a wrong column
        count, binary junk, fewer than 2 valid points (so all-dropout too).
    """
    text = read_text(path)
    values, _ = _parse_csv(path, text, ("x", "z"))
    x, z = values[:, 0], values[:, 1]
    valid = np.isfinite(z)
    if np.count_nonzero(valid) < 2:
        what = "every z is a dropout" if not valid.any() else "only one valid point"
        raise DataError(path, f"{what}; a profile needs at least 2 valid points")
    scale = unit_scale(path, x, valid, units)
    return Profile(x * scale, z * scale, valid, y=np.nan, id=0, source=str(path))

def _group_rows(path, ids, x, z, valid, line_no, meta, y_pitch):
    """Pad long-format rows into (N, M) arrays, profiles by ascending id, rows in input order."""
    if np.any(ids != np.round(ids)):
        r = int(np.flatnonzero(ids != np.round(ids))[0])
        raise DataError(path, f"line {line_no[r]}, column 'profile': {ids[r]!r} is not an integer")
    ids = ids.astype(np.int64)
    if np.all(ids[1:] >= ids[:-1]):  # the usual file: profile after profile
        order = np.arange(ids.size)
    else:
        order = np.argsort(ids, kind="stable")
    sorted_ids = ids[order]
    start = np.flatnonzero(np.concatenate(([True], sorted_ids[1:] != sorted_ids[:-1])))
    counts = np.diff(np.append(start, sorted_ids.size))
    uniq = sorted_ids[start]
    n, m = uniq.size, int(counts.max())
    group = np.repeat(np.arange(n), counts)
    col = np.arange(order.size) - np.repeat(start, counts)
    X, Z = np.full((n, m), np.nan), np.full((n, m), np.nan)
    V = np.zeros((n, m), bool)
    rows = np.full((n, m), -1, dtype=np.int64)
    X[group, col], Z[group, col], V[group, col] = x[order], z[order], valid[order]
    rows[group, col] = order
    meta["rows"] = rows
    meta["lines"] = line_no
    y = uniq * float(y_pitch) if y_pitch is not None else np.full(n, np.nan)
    return Scan(X, Z, V, y=y, ids=uniq, counts=counts, source=str(path), meta=meta)

def read_scan_csv(path, units=None, y_pitch=None):
    """Read a scan from a long CSV with header ``profile,x,z`` (one row per point).

    Parameters
    ----------
    path : str or os.PathLike
    units : {"mm", "m", "um"}, optional
        See :func:`read_profile_csv`.
    y_pitch : float, optional
        Profile spacing along the scan (mm): ``y = profile * y_pitch``; NaN when None.

    Returns
    -------
    Scan
        Profiles in ascending ``profile`` id; each profile's rows keep their input order and the
        profiles may have different numbers of rows (padding is invalid NaN).
        ``meta["rows"] (N, M)`` is the 0-based data-row index of every cell (-1 on padding),
        ``meta["lines"]`` the file line of every data row. A profile whose z are all dropouts is
        kept (a valid profile with no data); a file with fewer than 2 valid points is an error.
    """
    text = read_text(path)
    values, line_no = _parse_csv(path, text, ("profile", "x", "z"))
    ids, x, z = values[:, 0], values[:, 1], values[:, 2]
    valid = np.isfinite(z)
    if np.count_nonzero(valid) < 2:
        what = "every z is a dropout" if not valid.any() else "only one valid point"
        raise DataError(path, f"{what}; a scan needs at least 2 valid points")
    scale = unit_scale(path, x, valid, units)
    meta = {"reader": "scan_csv", "units": "mm", "scale_to_mm": scale}
    return _group_rows(path, ids, x * scale, z * scale, valid, line_no, meta, y_pitch)

def _profiles_of(obj):
    """(x, z, valid, id) of each profile of a Scan, a Profile-like or a sequence of them."""
    if isinstance(obj, Scan):
        return [(p.x, p.z, p.valid, p.id) for p in obj]
    if hasattr(obj, "x") and hasattr(obj, "z"):
        return [(obj.x, obj.z, getattr(obj, "valid", np.isfinite(obj.z)), getattr(obj, "id", 0))]
    return [(p.x, p.z, getattr(p, "valid", np.isfinite(p.z)), getattr(p, "id", i))
            for i, p in enumerate(obj)]

def _fmt(values):
    """Shortest round-trip text of each float (empty for NaN)."""
    return ["" if v != v else repr(v) for v in np.asarray(values, dtype=float).tolist()]

def writer_args(obj, path):
    if isinstance(obj, (str, os.PathLike)) and not isinstance(path, (str, os.PathLike)):
        obj, path = path, obj
    return obj, Path(path)

def write_profile_csv(profile, path):
    """Write one profile as CSV ``x,z`` (dropouts as empty z); returns the path.

    Parameters
    ----------
    profile : Profile or anything with ``x``, ``z`` (and ``valid``) arrays
    path : str or os.PathLike
    """
    profile, path = writer_args(profile, path)
    (x, z, valid, _), = _profiles_of(profile)
    z = np.where(np.asarray(valid, bool), z, np.nan)
    body = "\n".join(f"{a},{b}" for a, b in zip(_fmt(x), _fmt(z)))
    path.write_text("x,z\n" + body + "\n", encoding="utf-8")
    return path

def write_scan_csv(scan, path):
    """Write a scan as long CSV ``profile,x,z`` (real rows only, dropouts as empty z)."""
    scan, path = writer_args(scan, path)
    parts, last_x, x_text = ["profile,x,z"], None, None
    for x, z, valid, pid in _profiles_of(scan):
        z = np.where(np.asarray(valid, bool), z, np.nan)
        if last_x is None or not np.array_equal(x, last_x, equal_nan=True):
            last_x, x_text = x, _fmt(x)  # scans on one x grid format it once
        parts.extend(f"{pid},{a},{b}" for a, b in zip(x_text, _fmt(z)))
    path.write_text("\n".join(parts) + "\n", encoding="utf-8")
    return path
