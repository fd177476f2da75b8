"""Unit guard and conversion shared by the readers (mm, m, um), and the checks on input paths."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from deburr_lab.errors import DataError

UNITS = {"mm": 1.0, "m": 1000.0, "um": 0.001}

_METRE_SPAN = 0.5      # a profile narrower than this with |x| < 1 was probably written in metres

_MICRON_SPAN = 5000.0  # mm: a 5 m wide laser line is micrometres written as if mm

def check_path(path):
    p = Path(path)
    if not p.exists():
        raise DataError(path, "no such file")
    if p.is_dir():
        raise DataError(path, "is a folder, not a file")
    return p

def read_text(path):
    """File contents as text; DataError for empty, binary or non-UTF-8 files."""
    p = check_path(path)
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

def unit_scale(path, x, valid, units):
    """Scale factor to mm; without ``units`` a metre- or micron-looking x-span is an error."""
    if units is not None:
        if units not in UNITS:
            raise DataError(path, f"unknown units {units!r}; use one of {sorted(UNITS)}")
        return UNITS[units]
    xv = x[valid]
    if xv.size < 2:
        return 1.0
    return unit_check(path, float(np.ptp(xv)), float(np.max(np.abs(xv))))

def unit_check(path, span, size):
    """:func:`unit_scale` without ``units`` from the valid x's span and max |x| (>= 2 points)."""
    if span < _METRE_SPAN and size < 1.0:
        raise DataError(path, f"x spans only {span:g} (max |x| {size:g}): this looks like metres, "
                              f"not mm; pass units='m' to convert (or units='mm' to keep)")
    if span > _MICRON_SPAN:
        raise DataError(path, f"x spans {span:g}: this looks like micrometres, not mm; pass "
                              f"units='um' to convert (or units='mm' to keep)")
    return 1.0
