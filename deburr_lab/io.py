"""Readers and writers for profiles and scans; everything comes back in mm with a validity mask.

Data model (docs/design.md): a :class:`Profile` is one laser line ``x (M,)``, ``z (M,)`` with
``valid (M,)``; a :class:`Scan` is ``N`` profiles stacked into ``(N, M)`` arrays, padded with
invalid NaN rows after ``counts[i]`` real rows.

Conventions shared by every reader:

- Readers only open their input for reading; arrays come back as read-only copies.
- A dropout (empty or NaN z in CSV, NaN in NPZ, pixel value 0 in SICK JSON) is ``valid = False``
  with ``z = NaN``. A profile whose points are all dropouts is a valid profile with no data; a
  file with fewer than 2 valid points in total is a :class:`~deburr_lab.errors.DataError`.
- Unit guard (CSV, NPZ, point clouds): x spanning < 0.5 with ``|x| < 1`` looks like metres,
  a span > 5000 like micrometres; both raise DataError with a hint unless ``units=`` is given
  (``"mm"`` keeps the numbers, ``"m"`` and ``"um"`` convert x, z and y to mm).
- Every problem is a DataError naming the file (and, for CSV, the line and column).
- Writers take ``(data, path)`` (``(path, data)`` is accepted too) and return the path.
"""
import base64
import binascii
import io
import json
import os
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from deburr_lab.errors import DataError

__all__ = ["Profile", "Scan", "SICK_FILES", "read_profile_csv", "read_scan_csv", "read_scan_npz",
           "read_sick_json", "read_point_cloud", "read_scan", "load_sick", "write_profile_csv",
           "write_scan_csv", "write_scan_npz", "write_point_cloud"]


def _frozen_array(values, dtype, ndim=None, name="array"):
    arr = np.array(values, dtype=dtype, copy=True)
    if ndim is not None and arr.ndim != ndim:
        raise DataError(None, f"{name} must be {ndim}-D, got shape {arr.shape}")
    arr.flags.writeable = False
    return arr


def _owned_array(values, dtype, ndim=None, name="array"):
    """:func:`_frozen_array` for an array the caller hands over: no copy when it is already a
    writable array of that dtype that owns its memory (or views a buffer nobody else sees)."""
    if not (isinstance(values, np.ndarray) and values.dtype == dtype and values.flags.writeable):
        return _frozen_array(values, dtype, ndim, name)
    if ndim is not None and values.ndim != ndim:
        raise DataError(None, f"{name} must be {ndim}-D, got shape {values.shape}")
    values.flags.writeable = False
    return values


@dataclass(frozen=True, repr=False)
class Profile:
    """One laser-line profile.

    Attributes
    ----------
    x : (M,) float64
        Position across the laser line, mm.
    z : (M,) float64
        Height (towards the sensor), mm; NaN at dropouts.
    valid : (M,) bool
        True where the sensor returned a point.
    y : float
        Position along the scan, mm (NaN if unknown).
    id : int
        Profile number in its scan (or file).
    source : str or None
        File it was read from.
    """

    x: np.ndarray
    z: np.ndarray
    valid: np.ndarray
    y: float = float("nan")
    id: int = 0
    source: str | None = None

    def __post_init__(self):
        x = _frozen_array(self.x, np.float64, 1, "x")
        z = _frozen_array(self.z, np.float64, 1, "z")
        valid = _frozen_array(self.valid, bool, 1, "valid")
        if not (x.shape == z.shape == valid.shape):
            raise DataError(self.source, f"x, z, valid shapes differ: {x.shape}, {z.shape}, "
                                         f"{valid.shape}")
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "z", z)
        object.__setattr__(self, "valid", valid)
        object.__setattr__(self, "y", float(self.y))
        object.__setattr__(self, "id", int(self.id))

    @property
    def points(self):
        """(K, 2) float64 ``(x, z)`` of the valid points."""
        return np.column_stack((self.x[self.valid], self.z[self.valid]))

    @property
    def n_points(self):
        return int(self.x.size)

    @property
    def n_valid(self):
        return int(np.count_nonzero(self.valid))

    def __repr__(self):
        return (f"Profile(id={self.id}, y={self.y:g}, n_points={self.n_points}, "
                f"n_valid={self.n_valid}, source={self.source!r})")


@dataclass(frozen=True, repr=False)
class Scan:
    """Profiles stacked row by row.

    Attributes
    ----------
    x, z : (N, M) float64
        mm; z is NaN at dropouts and padding.
    valid : (N, M) bool
    y : (N,) float64
        Position of each profile along the scan, mm.
    ids : (N,) int64
    counts : (N,) int64
        Real rows per profile; columns ``counts[i]:`` are padding (invalid).
    source : str or None
    meta : dict
        Reader name, units, pixel sizes, origin, ...
    """

    x: np.ndarray
    z: np.ndarray
    valid: np.ndarray
    y: np.ndarray = None
    ids: np.ndarray = None
    counts: np.ndarray = None
    source: str | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        self._setup(_frozen_array)

    @classmethod
    def _owned(cls, x, z, valid, y=None, ids=None, counts=None, source=None, meta=None):
        """A Scan that takes ownership of ``x``, ``z`` (float64 (N, M)) and ``valid`` (bool
        (N, M)) instead of copying them (the caller keeps no other reference): the checks of the
        constructor, the arrays made read-only in place. For readers whose arrays are fresh."""
        self = cls.__new__(cls)
        for name, value in (("x", x), ("z", z), ("valid", valid), ("y", y), ("ids", ids),
                            ("counts", counts), ("source", source),
                            ("meta", {} if meta is None else meta)):
            object.__setattr__(self, name, value)
        self._setup(_owned_array)
        return self

    def _setup(self, frozen):
        z = frozen(self.z, np.float64, 2, "z")
        n, m = z.shape
        x = self.x
        if np.ndim(x) == 1:
            x = np.broadcast_to(np.asarray(x, dtype=np.float64), (n, m))
            x = _frozen_array(x, np.float64, 2, "x")
        else:
            x = frozen(x, np.float64, 2, "x")
        valid = frozen(self.valid, bool, 2, "valid")
        if not (x.shape == z.shape == valid.shape):
            raise DataError(self.source, f"x, z, valid shapes differ: {x.shape}, {z.shape}, "
                                         f"{valid.shape}")
        y = np.full(n, np.nan) if self.y is None else self.y
        ids = np.arange(n) if self.ids is None else self.ids
        counts = np.full(n, m) if self.counts is None else self.counts
        y = _frozen_array(y, np.float64, 1, "y")
        ids = _frozen_array(ids, np.int64, 1, "ids")
        counts = _frozen_array(counts, np.int64, 1, "counts")
        for name, arr in (("y", y), ("ids", ids), ("counts", counts)):
            if arr.shape != (n,):
                raise DataError(self.source, f"{name} has shape {arr.shape}, expected ({n},)")
        if np.any(counts < 0) or np.any(counts > m):
            raise DataError(self.source, f"counts must lie in [0, {m}]")
        for name, value in (("x", x), ("z", z), ("valid", valid), ("y", y), ("ids", ids),
                            ("counts", counts)):
            object.__setattr__(self, name, value)
        object.__setattr__(self, "meta", dict(self.meta))

    def __len__(self):
        return int(self.z.shape[0])

    def profile(self, i):
        """Profile ``i`` (negative counts from the end): its first ``counts[i]`` rows only."""
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f"profile index {i} out of range for a scan of {n} profiles")
        i = int(i) % n
        k = int(self.counts[i])
        return Profile(self.x[i, :k], self.z[i, :k], self.valid[i, :k], y=self.y[i],
                       id=self.ids[i], source=self.source)

    def __iter__(self):
        for i in range(len(self)):
            yield self.profile(i)

    @property
    def n_valid(self):
        return int(np.count_nonzero(self.valid))

    def __repr__(self):
        n, m = self.z.shape
        return (f"Scan(n_profiles={n}, max_points={m}, n_valid={self.n_valid}, "
                f"reader={self.meta.get('reader')!r}, source={self.source!r})")


# --------------------------------------------------------------------------- shared helpers

_UNITS = {"mm": 1.0, "m": 1000.0, "um": 0.001}
_METRE_SPAN = 0.5      # a profile narrower than this with |x| < 1 was probably written in metres
_MICRON_SPAN = 5000.0  # mm: a 5 m wide laser line is micrometres written as if mm


def _check_path(path):
    p = Path(path)
    if not p.exists():
        raise DataError(path, "no such file")
    if p.is_dir():
        raise DataError(path, "is a folder, not a file")
    return p


def _read_text(path):
    """File contents as text; DataError for empty, binary or non-UTF-8 files."""
    p = _check_path(path)
    with open(p, "rb") as fh:
        raw = fh.read()
    if not raw or raw.isspace():
        raise DataError(path, "empty file")
    if b"\0" in raw:
        raise DataError(path, "binary data (NUL bytes), not a text CSV file")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise DataError(path, f"not UTF-8 text (byte {exc.start}): binary file?") from None
    if "\r" in text:
        text = text.replace("\r\n", "\n").replace("\r", "\n")
    return text


def _unit_scale(path, x, valid, units):
    """Scale factor to mm; without ``units`` a metre- or micron-looking x-span is an error."""
    if units is not None:
        if units not in _UNITS:
            raise DataError(path, f"unknown units {units!r}; use one of {sorted(_UNITS)}")
        return _UNITS[units]
    xv = x[valid]
    if xv.size < 2:
        return 1.0
    return _unit_check(path, float(np.ptp(xv)), float(np.max(np.abs(xv))))


def _unit_check(path, span, size):
    """:func:`_unit_scale` without ``units`` from the valid x's span and max |x| (>= 2 points)."""
    if span < _METRE_SPAN and size < 1.0:
        raise DataError(path, f"x spans only {span:g} (max |x| {size:g}): this looks like metres, "
                              f"not mm; pass units='m' to convert (or units='mm' to keep)")
    if span > _MICRON_SPAN:
        raise DataError(path, f"x spans {span:g}: this looks like micrometres, not mm; pass "
                              f"units='um' to convert (or units='mm' to keep)")
    return 1.0


# --------------------------------------------------------------------------- CSV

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
    text = _read_text(path)
    values, _ = _parse_csv(path, text, ("x", "z"))
    x, z = values[:, 0], values[:, 1]
    valid = np.isfinite(z)
    if np.count_nonzero(valid) < 2:
        what = "every z is a dropout" if not valid.any() else "only one valid point"
        raise DataError(path, f"{what}; a profile needs at least 2 valid points")
    scale = _unit_scale(path, x, valid, units)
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
    text = _read_text(path)
    values, line_no = _parse_csv(path, text, ("profile", "x", "z"))
    ids, x, z = values[:, 0], values[:, 1], values[:, 2]
    valid = np.isfinite(z)
    if np.count_nonzero(valid) < 2:
        what = "every z is a dropout" if not valid.any() else "only one valid point"
        raise DataError(path, f"{what}; a scan needs at least 2 valid points")
    scale = _unit_scale(path, x, valid, units)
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


def _writer_args(obj, path):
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
    profile, path = _writer_args(profile, path)
    (x, z, valid, _), = _profiles_of(profile)
    z = np.where(np.asarray(valid, bool), z, np.nan)
    body = "\n".join(f"{a},{b}" for a, b in zip(_fmt(x), _fmt(z)))
    path.write_text("x,z\n" + body + "\n", encoding="utf-8")
    return path


def write_scan_csv(scan, path):
    """Write a scan as long CSV ``profile,x,z`` (real rows only, dropouts as empty z)."""
    scan, path = _writer_args(scan, path)
    parts, last_x, x_text = ["profile,x,z"], None, None
    for x, z, valid, pid in _profiles_of(scan):
        z = np.where(np.asarray(valid, bool), z, np.nan)
        if last_x is None or not np.array_equal(x, last_x, equal_nan=True):
            last_x, x_text = x, _fmt(x)  # scans on one x grid format it once
        parts.extend(f"{pid},{a},{b}" for a, b in zip(x_text, _fmt(z)))
    path.write_text("\n".join(parts) + "\n", encoding="utf-8")
    return path


# --------------------------------------------------------------------------- NPZ

# Scans of at least this many points are checked by one compiled pass (numba); smaller ones by
# numpy (numba's import would cost more than the passes it saves).
_NPZ_KERNEL_MIN_POINTS = 200_000
_NPZ_KERNEL = []


def _npz_pass(x, z, counts, m, scale, valid):
    """One pass over a scan read from NPZ (compiled with numba; arrays (N, M) C-contiguous, ``x``
    and ``z`` owned by the reader): ``valid = isfinite(z) & isfinite(x) & (column < counts)``,
    ``z`` scaled in place where valid and NaN elsewhere, ``x`` scaled in place (``scale != 1``).

    Returns ``(n_valid, min x, max x, max |x|)`` over the valid points."""
    n = z.shape[0]
    nv = 0
    xlo = np.inf
    xhi = -np.inf
    for i in range(n):
        c = counts[i]
        for j in range(m):
            xv = x[i, j]
            zv = z[i, j]
            ok = j < c and np.isfinite(zv) and np.isfinite(xv)
            valid[i, j] = ok
            if ok:
                nv += 1
                xlo = min(xlo, xv)
                xhi = max(xhi, xv)
                z[i, j] = zv * scale
            else:
                z[i, j] = np.nan
            if scale != 1.0:
                x[i, j] = xv * scale
    return nv, xlo, xhi, max(abs(xlo), abs(xhi))


def _npz_kernel():
    if not _NPZ_KERNEL:
        try:
            from numba import njit
        except ImportError:  # numpy does the same in a few passes
            _NPZ_KERNEL.append(None)
        else:
            _NPZ_KERNEL.append(njit(cache=True, nogil=True)(_npz_pass))
    return _NPZ_KERNEL[0]


def _read_npy_member(fh, zf, info):
    """The array of one stored (uncompressed) ``.npy`` member, read straight into its buffer
    (one read, the CRC-32 checked as :mod:`zipfile` does), or None when the member is another
    kind (compressed, encrypted, an object dtype): :func:`numpy.load` then reads it."""
    if info.compress_type != zipfile.ZIP_STORED or info.flag_bits & 0x1:
        return None
    fh.seek(info.header_offset)
    local = fh.read(30)
    if len(local) != 30 or local[:4] != b"PK\x03\x04":
        return None
    start = info.header_offset + 30 + int.from_bytes(local[26:28], "little") + \
        int.from_bytes(local[28:30], "little")
    fh.seek(start)
    fmt = np.lib.format
    version = fmt.read_magic(fh)
    if version == (1, 0):
        shape, fortran, dtype = fmt.read_array_header_1_0(fh)
    elif version == (2, 0):
        shape, fortran, dtype = fmt.read_array_header_2_0(fh)
    else:
        return None
    if dtype.hasobject:
        return None
    header = fh.tell() - start
    count = 1
    for s in shape:
        count *= s
    if header + count * dtype.itemsize != info.file_size:
        return None
    fh.seek(start)
    head = fh.read(header)
    arr = np.empty(count, dtype=dtype)
    raw = arr.view(np.uint8)
    if fh.readinto(raw) != raw.size:
        return None
    check = _CrcCheck(info.filename, raw, head, info.CRC)
    if fortran:
        return arr.reshape(shape[::-1]).transpose(), check
    return arr.reshape(shape), check


# Members of at least this many bytes have their CRC-32 computed in a thread of their own while
# the reader goes on (zlib releases the GIL): ~0.25 ms per MB that need not add up.
_CRC_THREAD_BYTES = 1 << 20


class _CrcCheck:
    """The CRC-32 check of one member's bytes (``head`` + ``raw``), run now or in a thread."""

    def __init__(self, name, raw, head, crc):
        self.name, self.ok = name, None
        if raw.size < _CRC_THREAD_BYTES:
            self.thread = None
            self._run(raw, head, crc)
        else:
            import threading

            self.thread = threading.Thread(target=self._run, args=(raw, head, crc),
                                           name="npz-crc", daemon=True)
            self.thread.start()

    def _run(self, raw, head, crc):
        self.ok = zlib.crc32(raw, zlib.crc32(head)) == crc

    def wait(self):
        """None when the bytes match, else zipfile's message."""
        if self.thread is not None:
            self.thread.join()
            self.thread = None
        return None if self.ok else f"Bad CRC-32 for file {self.name!r}"


def _load_npz(p):
    """``({key: array}, checks)`` of an NPZ archive whose members are all stored ``.npy`` files,
    read directly (one read each; ``checks``: their CRC-32 checks, see :class:`_CrcCheck`), else
    None: :func:`numpy.load` then reads the file (and words the error of a malformed one)."""
    checks = []
    try:
        with open(p, "rb") as fh:
            with zipfile.ZipFile(fh) as zf:
                arrays = {}
                for info in zf.infolist():
                    name = info.filename
                    if not name.endswith(".npy"):
                        break
                    got = _read_npy_member(fh, zf, info)
                    if got is None:
                        break
                    arrays[name[:-4]], check = got
                    checks.append(check)
                else:
                    return arrays, checks
    except Exception:
        pass
    for check in checks:
        check.wait()
    return None


def _crc_failure(checks):
    """zipfile's message for the first member whose CRC-32 does not match (None: all match)."""
    bad = None
    for check in checks:
        msg = check.wait()
        bad = bad or msg
    return bad


def read_scan_npz(path, units=None):
    """Read a scan from NPZ: ``z (N, M)`` (NaN = dropout), ``x (M,)`` or ``(N, M)``, ``y (N,)``.

    ``y`` is optional (NaN when absent). Optional keys written by :func:`write_scan_npz`:
    ``ids (N,)``, ``counts (N,)``. A ``z (M,)`` array is one profile. ``units`` as in
    :func:`read_profile_csv`.

    Returns
    -------
    Scan
        ``valid = isfinite(z) & isfinite(x)``; all-dropout profiles are kept, an all-dropout file
        is an error.
    """
    p = _check_path(path)
    loaded = _load_npz(p)
    if loaded is None:
        try:
            with np.load(p, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
        except (ValueError, OSError, zipfile.BadZipFile, EOFError) as exc:
            raise DataError(path, f"not a readable NPZ archive ({exc})") from None
        return _scan_from_npz(path, arrays, units)
    arrays, checks = loaded
    # The CRC checks run beside the validation pass; a damaged member is the error to report
    # (as numpy.load would, before looking at the arrays) whatever else went wrong.
    try:
        scan = _scan_from_npz(path, arrays, units)
    except DataError:
        bad = _crc_failure(checks)
        if bad:
            raise DataError(path, f"not a readable NPZ archive ({bad})") from None
        raise
    bad = _crc_failure(checks)
    if bad:
        raise DataError(path, f"not a readable NPZ archive ({bad})")
    return scan


def _scan_from_npz(path, arrays, units):
    """:func:`read_scan_npz` from the archive's arrays (the reader's own: worked on in place)."""
    missing = [k for k in ("x", "z") if k not in arrays]
    if missing:
        raise DataError(path, f"missing key(s) {missing}; found {sorted(arrays)} "
                              f"(need x (M,) or (N, M), z (N, M), optional y (N,))")
    # The arrays are the reader's own (fresh from the file): they are worked on in place and
    # handed to the Scan without copies.
    try:
        z = np.asarray(arrays["z"], dtype=np.float64)
        x = np.asarray(arrays["x"], dtype=np.float64)
    except (TypeError, ValueError):
        raise DataError(path, "x and z must be numeric arrays") from None
    if z.ndim == 1:
        z = z[None, :]
    if z.ndim != 2 or z.size == 0:
        raise DataError(path, f"z must be a non-empty (N, M) array, got shape {arrays['z'].shape}")
    n, m = z.shape
    if x.shape == (m,):
        x = np.broadcast_to(x, (n, m))
    if x.shape != (n, m):
        raise DataError(path, f"shape mismatch: x {arrays['x'].shape} vs z {z.shape} "
                              f"(x must be (M,) or (N, M))")
    extras = {}
    for key in ("y", "ids", "counts"):
        if key in arrays:
            value = np.asarray(arrays[key]).reshape(-1)
            if value.shape != (n,):
                raise DataError(path, f"shape mismatch: {key} {arrays[key].shape}, expected ({n},)")
            extras[key] = value
    counts = extras.get("counts")
    if counts is not None:
        counts = counts.astype(np.int64)
        if np.any(counts < 0) or np.any(counts > m):
            raise DataError(path, f"counts must lie in [0, {m}]")
    pre = _UNITS.get(units, 1.0) if units is not None else 1.0
    kernel = _npz_kernel() if z.size >= _NPZ_KERNEL_MIN_POINTS else None
    if kernel is not None:
        # (fresh arrays: only a broadcast x (M,), a read-only or a Fortran-order one is copied)
        z = np.ascontiguousarray(z)
        if not z.flags.writeable:
            z = z.copy()
        if not (x.flags.writeable and x.flags.c_contiguous):
            x = np.array(x, order="C")
        valid = np.empty((n, m), dtype=bool)
        cnt = counts if counts is not None else np.full(n, m, dtype=np.int64)
        n_valid, xlo, xhi, xabs = kernel(x, z, np.ascontiguousarray(cnt), m, pre, valid)
    else:
        valid = np.isfinite(z) & np.isfinite(x)
        if counts is not None:
            valid &= np.arange(m) < counts[:, None]
        n_valid = np.count_nonzero(valid)
    if n_valid < 2:
        raise DataError(path, "fewer than 2 valid points (all z are NaN?)")
    if kernel is not None:
        scale = _unit_scale(path, None, None, units) if units is not None else \
            _unit_check(path, float(xhi - xlo), float(xabs))
        # (x and z are already scaled by ``pre``, which is ``scale`` whenever no error was raised)
    else:
        scale = _unit_scale(path, x, valid, units)
        z = np.where(valid, z * scale, np.nan)
        if scale != 1.0:
            x = x * scale
    y = extras.get("y")
    y = None if y is None else y.astype(np.float64) * scale
    return Scan._owned(x, z, valid, y=y, ids=extras.get("ids"), counts=counts,
                       source=str(path), meta={"reader": "scan_npz", "units": "mm",
                                               "scale_to_mm": scale})


def write_scan_npz(scan, path, compress=False):
    """Write a scan as NPZ: ``x, z (N, M)`` (NaN = dropout), ``y``, ``ids``, ``counts``."""
    scan, path = _writer_args(scan, path)
    if not isinstance(scan, Scan):
        from deburr_lab.synthetic import to_scan

        scan = to_scan(scan if isinstance(scan, (list, tuple)) else [scan])
    save = np.savez_compressed if compress else np.savez
    with open(path, "wb") as fh:
        save(fh, x=np.asarray(scan.x), z=np.where(scan.valid, scan.z, np.nan),
             y=np.asarray(scan.y), ids=np.asarray(scan.ids), counts=np.asarray(scan.counts))
    return path


# --------------------------------------------------------------------------- SICK AppEngine JSON

SICK_FILES = {
    "StripGroove": "StripGroove_image_9.json",
    "AnalyzeHeightMap": "AnalyzeHeightMap_heightMap.json",
    "HighLowPoint": "HighLowPoint_image_4.json",
    "EdgeMatcher3D": "EdgeMatcher3D_teachImages.json",
}


def read_sick_json(path):
    """Read a SICK AppEngine ``Object.save`` JSON height map; each image row is one profile.

    The first object of class ``Image`` with ``data.Data.ImageType == "uint16"`` is the range
    image (base64 pixels, ``Pixels.endian`` byte order, ``Height x Width``):
    ``z = Origin.z + value * PixelSize.z``, ``x = Origin.x + col * PixelSize.x``,
    ``y = Origin.y + row * PixelSize.y`` (mm); a pixel value of 0 is no data (dropout).

    Returns
    -------
    Scan
        ``meta``: ``reader``, ``units``, ``pixel_size``, ``origin`` (dicts of x, y, z), ``shape``
        (Height, Width), ``endian``, ``handle_zero_pixels``, ``encoder`` (per-row encoder values of
        a ``SensorData`` object, or None), ``has_reflectance``.
    """
    p = _check_path(path)
    with open(p, "rb") as fh:
        raw = fh.read()
    if not raw.strip():
        raise DataError(path, "empty file")
    try:
        doc = json.loads(raw)
    except (ValueError, UnicodeDecodeError) as exc:
        raise DataError(path, f"not JSON ({exc})") from None
    objects = doc if isinstance(doc, list) else [doc]
    images = [o for o in objects if isinstance(o, dict) and o.get("class") == "Image"]

    def image_type(obj):
        try:
            return obj["data"]["Data"]["ImageType"]
        except (KeyError, TypeError):
            return None

    range_images = [o for o in images if image_type(o) == "uint16"]
    if not range_images:
        raise DataError(path, "no uint16 Image object (SICK AppEngine range image) in the JSON")
    data = range_images[0]["data"]
    try:
        img = data["Data"]
        width, height = int(img["Width"]), int(img["Height"])
        pixels = img["Pixels"]
        endian = pixels.get("endian", "big")
        buf = base64.b64decode(pixels["data"], validate=True)
        size, origin = data["PixelSize"], data["Origin"]
        sx, sy, sz = (float(size[k]) for k in "xyz")
        ox, oy, oz = (float(origin[k]) for k in "xyz")
    except (KeyError, TypeError, ValueError, binascii.Error) as exc:
        raise DataError(path, f"malformed SICK range image ({type(exc).__name__}: {exc})") from None
    if endian not in ("big", "little"):
        raise DataError(path, f"unknown pixel byte order {endian!r}")
    if width <= 0 or height <= 0 or len(buf) != 2 * width * height:
        raise DataError(path, f"range image has {len(buf)} bytes, expected 2 x {height} x {width}")
    values = np.frombuffer(buf, dtype=">u2" if endian == "big" else "<u2").reshape(height, width)
    valid = values != 0
    if not valid.any():
        raise DataError(path, "every pixel of the range image is 0 (no data)")
    z = np.where(valid, oz + values.astype(np.float64) * sz, np.nan)
    x = ox + np.arange(width, dtype=np.float64) * sx
    y = oy + np.arange(height, dtype=np.float64) * sy
    encoder = None
    for o in objects:
        if isinstance(o, dict) and o.get("class") == "SensorData":
            try:
                content = o["data"]["MetaData"]["data"]["Content"]
            except (KeyError, TypeError):
                continue
            for item in content:
                if isinstance(item, dict) and item.get("Key") == "EncoderValue":
                    encoder = list(item.get("Value") or [])
    meta = {"reader": "sick_json", "units": "mm",
            "pixel_size": {"x": sx, "y": sy, "z": sz}, "origin": {"x": ox, "y": oy, "z": oz},
            "shape": (height, width), "endian": endian,
            "handle_zero_pixels": data.get("HandleZeroPixels"), "encoder": encoder,
            "has_reflectance": any(image_type(o) == "uint8" for o in images)}
    return Scan(np.broadcast_to(x, (height, width)), z, valid, y=y, ids=np.arange(height),
                counts=np.full(height, width), source=str(path), meta=meta)


def load_sick(name):
    """One of the bundled SICK height maps as a Scan: ``"StripGroove"``, ``"AnalyzeHeightMap"``,
    ``"HighLowPoint"`` or ``"EdgeMatcher3D"`` (see data/README.md)."""
    if name not in SICK_FILES:
        raise DataError(None, f"unknown SICK sample {name!r}; known: {', '.join(SICK_FILES)}")
    from deburr_lab.paths import data_file

    return read_sick_json(data_file("sick", SICK_FILES[name]))


# --------------------------------------------------------------------------- point clouds

_AXES = {"x": 0, "y": 1}


def read_point_cloud(path, scan_axis="y", bin_width=None, units=None):
    """Read a PLY/PCD point cloud (open3d) and group its points into profiles.

    Parameters
    ----------
    path : str or os.PathLike
        ``.ply`` or ``.pcd`` (mesh PLY files give their vertices).
    scan_axis : {"y", "x"}
        The cloud axis along which the sensor moved. Profile coordinates: with ``"y"``, profile
        x = cloud X; with ``"x"``, profile x = cloud Y. Height is always cloud Z.
    bin_width : float, optional
        Width of the bins along the scan axis that make one profile (cloud units). When None:
        the median gap between consecutive distinct scan coordinates (rounded to 1e-9), i.e. the
        profile pitch of a cloud written profile by profile.
    units : {"mm", "m", "um"}, optional
        See :func:`read_profile_csv`.

    Returns
    -------
    Scan
        One profile per non-empty bin (``ids`` = bin index, ``y`` = mean scan coordinate of its
        points), points sorted by x within each profile.
    """
    p = _check_path(path)
    if scan_axis not in _AXES:
        raise DataError(path, f"scan_axis must be 'x' or 'y', got {scan_axis!r}")
    if p.suffix.lower() not in (".ply", ".pcd"):
        raise DataError(path, f"point clouds must be .ply or .pcd, got {p.suffix!r}")
    with open(p, "rb") as fh:
        head = fh.read(64)
    if not head.strip():
        raise DataError(path, "empty file")
    import open3d as o3d

    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        cloud = o3d.io.read_point_cloud(str(p), format="auto")
    pts = np.asarray(cloud.points, dtype=np.float64)
    if pts.size == 0:
        raise DataError(path, "no points (not a readable PLY/PCD point cloud?)")
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if pts.shape[0] < 2:
        raise DataError(path, "fewer than 2 finite points")
    s = pts[:, _AXES[scan_axis]]
    u = pts[:, 1 - _AXES[scan_axis]]
    h = pts[:, 2]
    if bin_width is None:
        levels = np.unique(np.round(s, 9))
        gaps = np.diff(levels)
        bin_width = float(np.median(gaps)) if gaps.size else 1.0
    if not bin_width > 0:
        raise DataError(path, f"bin_width must be > 0, got {bin_width}")
    index = np.floor((s - s.min()) / bin_width + 0.5).astype(np.int64)
    order = np.lexsort((u, index))
    index, s, u, h = index[order], s[order], u[order], h[order]
    scale = _unit_scale(path, u, np.ones(u.size, bool), units)
    uniq, start, counts = np.unique(index, return_index=True, return_counts=True)
    n, m = uniq.size, int(counts.max())
    group = np.repeat(np.arange(n), counts)
    col = np.arange(index.size) - np.repeat(start, counts)
    X, Z = np.full((n, m), np.nan), np.full((n, m), np.nan)
    V = np.zeros((n, m), bool)
    X[group, col], Z[group, col], V[group, col] = u * scale, h * scale, True
    y = np.add.reduceat(s, start) / counts * scale
    return Scan(X, Z, V, y=y, ids=uniq, counts=counts, source=str(path),
                meta={"reader": "point_cloud", "units": "mm", "scale_to_mm": scale,
                      "scan_axis": scan_axis, "bin_width": float(bin_width)})


def write_point_cloud(scan, path, scan_axis="y", write_ascii=False):
    """Write a scan's valid points as a PLY/PCD cloud ``(x, y, z)``, scanned along ``scan_axis``."""
    scan, path = _writer_args(scan, path)
    import open3d as o3d

    if scan_axis not in _AXES:
        raise DataError(path, f"scan_axis must be 'x' or 'y', got {scan_axis!r}")
    yy = np.broadcast_to(np.asarray(scan.y, dtype=float)[:, None], scan.x.shape)
    pts = np.zeros((int(scan.valid.sum()), 3))
    pts[:, _AXES[scan_axis]] = yy[scan.valid]
    pts[:, 1 - _AXES[scan_axis]] = scan.x[scan.valid]
    pts[:, 2] = scan.z[scan.valid]
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    if not o3d.io.write_point_cloud(str(path), cloud, write_ascii=write_ascii):
        raise DataError(path, "open3d could not write the point cloud")
    return path


# --------------------------------------------------------------------------- dispatch

_FORMATS = {".csv": "csv", ".txt": "csv", ".npz": "npz", ".json": "json", ".ply": "ply",
            ".pcd": "pcd"}


def read_scan(path, format=None, **kw):
    """Read a scan, choosing the reader by ``format`` or the file suffix.

    ``"csv"`` (long ``profile,x,z``; an ``x,z`` file becomes a one-profile scan), ``"npz"``,
    ``"json"`` (SICK AppEngine), ``"ply"`` / ``"pcd"`` (point clouds; ``scan_axis``,
    ``bin_width``). Keyword arguments go to the reader.
    """
    p = _check_path(path)
    fmt = format if format is not None else _FORMATS.get(p.suffix.lower())
    if fmt == "sick":
        fmt = "json"
    if fmt not in ("csv", "npz", "json", "ply", "pcd"):
        raise DataError(path, f"unknown scan format {format or p.suffix!r}; known suffixes: "
                              f"{', '.join(sorted(_FORMATS))}")
    if fmt == "csv":
        text = _read_text(path)
        first = next(line for line in text.split("\n") if line.strip())
        if [c.strip().lower() for c in first.split(",")] == ["x", "z"]:
            prof = read_profile_csv(path, **kw)
            return Scan(prof.x[None], prof.z[None], prof.valid[None], y=[np.nan], ids=[0],
                        counts=[prof.n_points], source=str(path),
                        meta={"reader": "profile_csv", "units": "mm"})
        return read_scan_csv(path, **kw)
    if fmt == "npz":
        return read_scan_npz(path, **kw)
    if fmt == "json":
        return read_sick_json(path, **kw)
    return read_point_cloud(path, **kw)
