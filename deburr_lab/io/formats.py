"""``read_scan``: every scan format by its suffix (CSV, NPZ, SICK JSON, PLY/PCD)."""
from __future__ import annotations

import numpy as np

from deburr_lab.errors import DataError
from deburr_lab.io.cloud import read_point_cloud
from deburr_lab.io.csv import read_profile_csv, read_scan_csv
from deburr_lab.io.npz import read_scan_npz
from deburr_lab.io.scan import Scan
from deburr_lab.io.sick import read_sick_json
from deburr_lab.io.units import check_path, read_text

__all__ = ['read_scan']


_FORMATS = {".csv": "csv", ".txt": "csv", ".npz": "npz", ".json": "json", ".ply": "ply",
            ".pcd": "pcd"}

def read_scan(path, format=None, **kw):
    """Read a scan, choosing the reader by ``format`` or the file suffix.

    ``"csv"`` (long ``profile,x,z``; an ``x,z`` file becomes a one-profile scan), ``"npz"``,
    ``"json"`` (SICK AppEngine), ``"ply"`` / ``"pcd"`` (point clouds; ``scan_axis``,
    ``bin_width``). Keyword arguments go to the reader.
    """
    p = check_path(path)
    fmt = format if format is not None else _FORMATS.get(p.suffix.lower())
    if fmt == "sick":
        fmt = "json"
    if fmt not in ("csv", "npz", "json", "ply", "pcd"):
        raise DataError(path, f"unknown scan format {format or p.suffix!r}; known suffixes: "
                              f"{', '.join(sorted(_FORMATS))}")
    if fmt == "csv":
        text = read_text(path)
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
