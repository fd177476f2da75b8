"""``read_scan``: every scan format by its suffix, and the CSV layout by its content.

Suffixes: ``.csv`` (three layouts, told apart by the first lines: ``x,z`` one profile,
``profile,x,z`` long scan, ``rows`` the row-per-profile exports of laser profilers, see
:mod:`deburr_lab.io.profilers`), ``.npz``, ``.json`` (SICK AppEngine height maps), ``.ply`` and
``.pcd`` (point clouds). Any other suffix is an error that lists these.
"""
from __future__ import annotations

import numpy as np

from deburr_lab.errors import DataError
from deburr_lab.io.cloud import read_point_cloud
from deburr_lab.io.csv import read_profile_csv, read_scan_csv
from deburr_lab.io.npz import read_scan_npz
from deburr_lab.io.profilers import read_profiler_csv
from deburr_lab.io.scan import Scan
from deburr_lab.io.sick import read_sick_json
from deburr_lab.io.units import UNITS, check_path, read_text

__all__ = ['read_scan', 'SUFFIXES', 'CSV_LAYOUTS', 'sniff_csv_layout']

#: Scan file suffixes and their format.
SUFFIXES = {".csv": "csv", ".npz": "npz", ".json": "json", ".ply": "ply", ".pcd": "pcd"}

#: CSV layouts: ``xz`` (header ``x,z``: one profile), ``long`` (header ``profile,x,z``: one row
#: per point), ``rows`` (one row per profile: LJ-X / Gocator exports).
CSV_LAYOUTS = ("xz", "long", "rows")

_FORMATS = ("csv", "npz", "json", "ply", "pcd")

# Options that only the row-per-profile reader takes.
_ROWS_OPTIONS = ("x_pitch", "x_offset", "invalid", "section")

_SNIFF_CHARS = 4096


def _suffix_list():
    return ", ".join(SUFFIXES)


def sniff_csv_layout(path, text=None):
    """The layout of a CSV scan file (one of :data:`CSV_LAYOUTS`) from its first line.

    ``x,z`` -> ``xz``, ``profile,x,z`` -> ``long``; anything else is taken for a profiler's
    row-per-profile export (``rows``), whose reader says what it expected if it is not one.
    """
    text = read_text(path) if text is None else text
    head = text[:_SNIFF_CHARS]
    first = next((line for line in head.split("\n") if line.strip()), "")
    cells = [c.strip().lower() for c in first.split(",")]
    if cells == ["x", "z"]:
        return "xz"
    if cells == ["profile", "x", "z"]:
        return "long"
    return "rows"


def _check_units(path, units, fmt):
    if units is not None and units not in UNITS:
        raise DataError(path, f"unknown units {units!r}; use one of {', '.join(UNITS)}")
    if fmt == "json" and units not in (None, "mm"):
        raise DataError(path, f"SICK JSON height maps are in mm (their pixel sizes say so); "
                              f"--units {units} does not apply")


def read_scan(path, format=None, *, units=None, layout=None, **kw):
    """Read a scan, choosing the reader by ``format`` or the file suffix (and CSV content).

    Parameters
    ----------
    path : str or os.PathLike
    format : {"csv", "npz", "json", "ply", "pcd"}, optional
        Overrides the suffix (``"sick"`` is ``"json"``).
    units : {"mm", "m", "um"}, optional
        Units of the file (CSV, NPZ, clouds; SICK JSON is always mm).
    layout : {"xz", "long", "rows"}, optional
        CSV layout, when the first line cannot tell (default: :func:`sniff_csv_layout`).
    **kw
        Passed to the reader: ``y_pitch`` (CSV), ``x_pitch``, ``x_offset``, ``invalid``,
        ``section`` (``rows``), ``scan_axis``, ``bin_width`` (clouds).

    Returns
    -------
    Scan
    """
    p = check_path(path)
    fmt = format if format is not None else SUFFIXES.get(p.suffix.lower())
    if fmt == "sick":
        fmt = "json"
    if fmt not in _FORMATS:
        what = repr(format) if format is not None else (repr(p.suffix) if p.suffix else "none")
        raise DataError(path, f"unknown scan format {what}; use one of {_suffix_list()}")
    _check_units(path, units, fmt)
    if layout is not None and fmt != "csv":
        raise DataError(path, f"--layout applies to .csv files only, not {fmt}")
    given = [k for k in _ROWS_OPTIONS if kw.get(k) is not None]
    if given and fmt != "csv":
        raise DataError(path, f"{', '.join(given)} only apply to row-per-profile .csv files")
    if fmt == "csv":
        return _read_csv(path, layout, units, kw)
    kw = {k: v for k, v in kw.items() if k not in _ROWS_OPTIONS}
    if fmt == "npz":
        return read_scan_npz(path, units=units)
    if fmt == "json":
        return read_sick_json(path)
    return read_point_cloud(path, units=units, **kw)


def _read_csv(path, layout, units, kw):
    if layout is not None and layout not in CSV_LAYOUTS:
        raise DataError(path, f"unknown CSV layout {layout!r}; use one of {', '.join(CSV_LAYOUTS)}")
    rows_kw = {k: kw[k] for k in _ROWS_OPTIONS if kw.get(k) is not None}
    if layout is None:
        layout = "rows" if rows_kw else sniff_csv_layout(path)
    if layout != "rows" and rows_kw:
        raise DataError(path, f"{', '.join(rows_kw)} only apply to the 'rows' CSV layout "
                              f"(this file is {layout!r})")
    if layout == "xz":
        prof = read_profile_csv(path, units=units)
        return Scan(prof.x[None], prof.z[None], prof.valid[None], y=[np.nan], ids=[0],
                    counts=[prof.n_points], source=str(path),
                    meta={"reader": "profile_csv", "units": "mm", "layout": "xz"})
    if layout == "long":
        return read_scan_csv(path, units=units, y_pitch=kw.get("y_pitch"))
    return read_profiler_csv(path, units=units, y_pitch=kw.get("y_pitch"), **rows_kw)
