"""Row-per-profile CSV exports of laser line profilers (Keyence LJ-X / LJ-V, LMI Gocator).

What the exports look like (the sources this reader follows):

- **LMI Gocator** (Gocator Line Profile Sensors user manual, *Tools and Native Drivers > CSV
  file format*; e.g. the Gocator 2100 series manual pp. 709-714, and a real firmware 5.1 export,
  ``sample/replay_40959_2020-6-30(1).csv`` of the public GitHub repository
  ``BernieTs/GocatorDataCsv2PCD``, which carries no licence and is therefore not bundled): the
  file is a list of sections, each a name on its own line (``Info``, ``DeviceInfo``,
  ``RecordingFilter``, ``Profile``, ``Part``, ...) and closed by a line ``End``. A ``Part``
  section (surface data) holds one attribute header and value row (``Frame,Source,Time,...,
  X Offset,Y Offset,Z Offset``), then a header ``Y\\X,x0,x1,...`` of x positions (mm) and one
  row per profile: its y (mm), then the ranges (mm); an empty cell is no data. A ``Profile``
  section (uniformly resampled profiles) holds an attribute header and row, then the data
  header ``Frame,Source,Time,Encoder,Z Encoder,Inputs,Exposure,Y,Axis,x0,x1,...`` and one row
  per frame and axis: ``Axis`` ``Z`` rows are ranges, ``I`` rows intensities (skipped).
- **Keyence LJ-X / LJ-V**: the communication library's profile save file (LJ-V7000 series
  communication library reference manual, section 11.2 *Save file format*: tab-separated, a
  row of X coordinates, then one row of profile data per profile) and LJ-X Navigator's CSV
  export of profiles have the same shape: a first row of x positions, optionally behind label
  columns, then one row of z values per profile. Invalid points are written as a marker value
  (:data:`INVALID_MARKERS`: the markers named in issue 16; no real LJ-X export with a clear
  licence was found to check them against, so pass ``invalid=`` for other ones).

Both come down to one layout, ``rows``: optional metadata lines, a header row (label cells such
as ``Y\\X`` or ``Frame,...,Axis``, then numeric x positions), then one row per profile with the
same label cells and one z cell per x. Without a header row, ``x_pitch`` (and ``x_offset``)
give the x positions: ``x_j = x_offset + j * x_pitch``. Empty cells, ``nan`` and the invalid
markers are dropouts.
"""
from __future__ import annotations

import io as _io
import re

import numpy as np

from deburr_lab.errors import DataError
from deburr_lab.io.scan import Scan
from deburr_lab.io.units import read_text, unit_scale

__all__ = ['read_profiler_csv', 'INVALID_MARKERS', 'ROWS_LAYOUT']

#: Cell values that mean "no data" in profiler exports (issue 16 req 4: -99999, -99.999; with
#: the 4-decimal forms of the same markers).
INVALID_MARKERS = (-99999.0, -99999.9999, -99.999, -99.9999)

#: What the reader expects, for error messages.
ROWS_LAYOUT = ("row-per-profile CSV: a header row of x positions, then one row of z per "
               "profile, as LJ-X / Gocator export them")

# Label columns whose values are the profile's y (Gocator "Y\X" and "Y", or a plain "y").
_Y_LABEL = re.compile(r"^\s*y\s*(?:[\\/]\s*x)?\s*(?:\(mm\))?\s*$", re.IGNORECASE)

_SECTION_END = "end"


def _is_number(cell):
    try:
        float(cell)
    except ValueError:
        return False
    return cell.strip().lower() not in ("nan", "inf", "-inf", "+inf", "infinity")


def _delimiter(lines):
    sample = "\n".join(lines[:20])
    for delim in (",", "\t", ";"):
        if delim in sample:
            return delim
    return ","


def _split(line, delim):
    return [c.strip() for c in line.split(delim)]


def _header_split(cells):
    """(number of leading label cells, x positions) of a header row, or None if it is not one.

    A header has at least one non-empty, non-numeric label cell, then at least 3 numeric cells
    that are strictly monotonic (x positions along the laser line; a metadata line such as
    ``Range,-10,10`` is not a header)."""
    k = len(cells)
    while k > 0 and _is_number(cells[k - 1]):
        k -= 1
    if k == 0 or len(cells) - k < 3 or any(not c or _is_number(c) for c in cells[:k]):
        return None
    x = np.array([float(c) for c in cells[k:]])
    return (k, x) if _monotonic(x) else None


def _monotonic(x):
    step = np.diff(x)
    return bool(np.all(step > 0) or np.all(step < 0))


def _sections(lines):
    """Gocator sections ``{name: (first line index, lines)}`` if the file is sectioned, else None."""
    names = [i for i, line in enumerate(lines) if line.strip().lower() == _SECTION_END]
    if not names:
        return None
    out, i = {}, 0
    while i < len(lines):
        name = lines[i].strip()
        if not name:
            i += 1
            continue
        if any(d in name for d in (",", "\t", ";")):
            return None
        j = i + 1
        while j < len(lines) and lines[j].strip().lower() != _SECTION_END:
            j += 1
        out.setdefault(name, (i + 1, lines[i + 1:j]))
        i = j + 1
    return out


def _find_header(path, lines, delim, x_pitch):
    """(index of the header line or None, label count, x) of a rows block.

    The header is the first line with label cells then x positions; a first line of numbers
    only is a header when they are strictly monotonic (x positions without labels)."""
    seen = False
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        cells = _split(line, delim)
        if x_pitch is not None and all(not c or _is_number(c) for c in cells):
            return None, 0, None
        head = _header_split(cells)
        if head is not None:
            return i, head[0], head[1]
        if not seen and len(cells) >= 3 and all(_is_number(c) for c in cells):
            x = np.array([float(c) for c in cells])
            if _monotonic(x):
                return i, 0, x
        seen = True
    raise DataError(path, f"no header row of x positions (expected a {ROWS_LAYOUT}; a one-"
                          "profile CSV starts with 'x,z', a long scan with 'profile,x,z'); for "
                          "rows of z only, give --x-pitch MM [--x-offset MM]")


def _parse_values(path, rows, line_no, ncols, delim):
    """(R, ncols) float64 of the value cells; empty / nan cells are NaN; errors name the line."""
    body = "\n".join(rows)
    joined = body
    for old, new in ((f"{delim}\n", f"{delim}nan\n"), (f"{delim}{delim}", f"{delim}nan{delim}"),
                     (f"{delim}{delim}", f"{delim}nan{delim}"), (f"\n{delim}", f"\nnan{delim}")):
        joined = joined.replace(old, new)
    if joined.endswith(delim):
        joined += "nan"
    if joined.startswith(delim):
        joined = "nan" + joined
    try:
        values = np.loadtxt(_io.StringIO(joined), delimiter=delim, comments=None, ndmin=2,
                            dtype=np.float64, quotechar=None)
        if values.shape == (len(rows), ncols):
            return values
    except ValueError:
        pass
    out = np.full((len(rows), ncols), np.nan)
    for r, (row, line) in enumerate(zip(rows, line_no)):
        cells = row.split(delim)
        if len(cells) != ncols:
            raise DataError(path, f"line {line}: {len(cells)} values where the header has {ncols} "
                                  f"x positions (expected a {ROWS_LAYOUT})")
        for c, cell in enumerate(cells):
            cell = cell.strip()
            if not cell:
                continue
            try:
                out[r, c] = float(cell)
            except ValueError:
                raise DataError(path, f"line {line}, value {c + 1}: {cell[:30]!r} is not a "
                                      "number") from None
    return out


def _rows_block(path, lines, first, delim, x_pitch, x_offset):
    """x (M,), z (N, M), y (N,), lines (N,) of one rows block starting at file line ``first``."""
    h, k, x = _find_header(path, lines, delim, x_pitch)
    labels = _split(lines[h], delim)[:k] if h is not None else []
    start = 0 if h is None else h + 1
    keep, line_no, label_rows = [], [], []
    axis = next((j for j, name in enumerate(labels) if name.lower() == "axis"), None)
    for i in range(start, len(lines)):
        line = lines[i]
        if not line.strip():
            continue
        head = line.split(delim, k) if k else [line]
        if k and len(head) <= k:
            raise DataError(path, f"line {first + i + 1}: {len(head)} cells where the header has "
                                  f"{k} labels and {x.size} x positions (expected a {ROWS_LAYOUT})")
        if axis is not None and head[axis].strip().upper() not in ("Z", ""):
            continue   # intensity rows of a Gocator Profile section
        keep.append(head[-1])
        label_rows.append(head[:k])
        line_no.append(first + i + 1)
    if not keep:
        raise DataError(path, f"header only, no profile rows (expected a {ROWS_LAYOUT})")
    ncols = x.size if x is not None else len(keep[0].split(delim))
    z = _parse_values(path, keep, line_no, ncols, delim)
    if x is None:
        x = x_offset + x_pitch * np.arange(ncols, dtype=np.float64)
    y = np.full(len(keep), np.nan)
    ycol = next((j for j, name in enumerate(labels) if _Y_LABEL.match(name)), None)
    if ycol is not None:
        try:
            y = np.array([float(r[ycol]) for r in label_rows])
        except ValueError:
            pass
    return x, z, y, np.array(line_no, dtype=np.int64)


def read_profiler_csv(path, units=None, x_pitch=None, x_offset=0.0, y_pitch=None,
                      invalid=INVALID_MARKERS, section=None):
    """Read a row-per-profile CSV export of a laser line profiler (Keyence LJ-X, LMI Gocator).

    Parameters
    ----------
    path : str or os.PathLike
    units : {"mm", "m", "um"}, optional
        Units of x and z in the file (as for :func:`deburr_lab.io.read_scan_csv`).
    x_pitch : float, optional
        Spacing of the points along the laser line, for files whose rows are z values only (no
        header row of x positions): ``x_j = x_offset + j * x_pitch``.
    x_offset : float, optional
        x of the first point with ``x_pitch`` (file units).
    y_pitch : float, optional
        Profile spacing along the scan: ``y = row * y_pitch`` when the file gives no y column.
    invalid : sequence of float, optional
        Cell values that mean "no data" (default :data:`INVALID_MARKERS`).
    section : str, optional
        Section of a Gocator export to read (default: ``Profile``, else ``Part``).

    Returns
    -------
    Scan
        ``x (N, M)`` (every profile shares the header's x), ``z (N, M)`` with NaN at dropouts,
        ``y (N,)`` from a ``Y`` / ``Y\\X`` column when there is one, ids 0..N-1 in file order,
        ``meta``: ``reader`` ``"profiler_csv"``, ``layout``, ``lines`` (file line of each
        profile), ``section`` for Gocator files.

    Raises
    ------
    DataError
        Naming the layout expected: no header row of x positions (and no ``x_pitch``), a row
        with the wrong number of values, a non-numeric cell, header only, fewer than 2 valid
        points in the file.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "ljx.csv"
    >>> _ = path.write_text("y,0,10,20\\n0.0,1.5,,1.7\\n0.5,1.6,-99999,1.8\\n")
    >>> scan = read_profiler_csv(path)
    >>> scan.z.tolist(), scan.y.tolist()
    ([[1.5, nan, 1.7], [1.6, nan, 1.8]], [0.0, 0.5])
    """
    text = read_text(path)
    lines = text.split("\n")
    first = 0
    meta = {"reader": "profiler_csv", "units": "mm", "layout": "rows"}
    sections = _sections(lines)
    if sections is not None:
        wanted = [section] if section else ["Profile", "Part"]
        name = next((s for s in wanted if s in sections), None)
        if name is None:
            raise DataError(path, f"Gocator export without a {' or '.join(wanted)} section "
                                  f"(sections: {', '.join(sections) or 'none'})")
        first, lines = sections[name]
        meta["section"] = name
    delim = _delimiter([line for line in lines if line.strip()])
    x, z, y, line_no = _rows_block(path, lines, first, delim, x_pitch, x_offset)
    if len(invalid):
        z[np.isin(z, np.asarray(invalid, dtype=np.float64))] = np.nan
    z[~np.isfinite(z)] = np.nan
    valid = np.isfinite(z)
    if np.count_nonzero(valid) < 2:
        what = "every z is a dropout" if not valid.any() else "only one valid point"
        raise DataError(path, f"{what}; a scan needs at least 2 valid points")
    n, m = z.shape
    X = np.broadcast_to(x, (n, m))
    scale = unit_scale(path, X, np.ones((n, m), bool), units)
    if np.isnan(y).all() and y_pitch is not None:
        y = np.arange(n) * float(y_pitch)
    meta.update(scale_to_mm=scale, lines=line_no)
    return Scan(np.array(X) * scale, z * scale, valid, y=y * scale, ids=np.arange(n),
                counts=np.full(n, m), source=str(path), meta=meta)
