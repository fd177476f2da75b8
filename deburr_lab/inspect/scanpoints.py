"""A scan as 3D points in its own frame, with the map back to the file's own order.

Every reader of :mod:`deburr_lab.io` gives a :class:`~deburr_lab.io.Scan` (profiles x points);
inspection works on the valid points as ``(x, y, z)`` in the scan's frame (x across the laser
line, y along the scan, z towards the sensor) and writes one result per *input* point:
row-major over the ``(N, M)`` grid for height maps, NPZ and CSV scans (dropouts included), the
file's point order for PLY/PCD clouds (whose reader records it in ``meta["rows"]``).
"""
from dataclasses import dataclass

import numpy as np

from deburr_lab.errors import DataError
from deburr_lab.io import read_scan
from deburr_lab.io.cloud import default_bin_width, read_cloud_points

__all__ = ["ScanPoints", "from_scan", "read_scan_points", "SCAN_UNITS"]

# mm per unit of the scan files ``--units`` accepts.
SCAN_UNITS = {"mm": 1.0, "m": 1000.0, "inch": 25.4, "um": 0.001}


@dataclass(frozen=True, eq=False)
class ScanPoints:
    """Valid scan points and where each result goes.

    Attributes
    ----------
    points : (K, 3) float64
        Valid points ``(x, y, z)`` in the scan's frame, mm.
    out_index : (K,) int64
        Position of each point in the per-input-point outputs.
    n_out : int
        Length of the outputs (grid cells, or points in the cloud file).
    row, col : (K,) int64
        Profile and position within the profile of each point.
    shape : (int, int)
        ``(N, M)`` of the grid the points come from.
    grid : bool
        True for height maps and profile scans (results row-major over ``shape``), False for
        clouds (results in file order).
    pitch : float
        Typical spacing of neighbouring points, mm (the larger of the across and along pitch).
    pitch_x, pitch_y : float
        Median spacing across the laser line and between profiles, mm.
    source : str or None
    """

    points: np.ndarray
    out_index: np.ndarray
    n_out: int
    row: np.ndarray
    col: np.ndarray
    shape: tuple
    grid: bool
    pitch: float
    pitch_x: float
    pitch_y: float
    source: str | None = None

    @property
    def pitch_area(self):
        """Area of the scan plane one point stands for, mm^2."""
        return self.pitch_x * self.pitch_y

    def __len__(self):
        return int(len(self.points))

    def scatter(self, values, fill):
        """(n_out,) array with ``values (K,)`` at the points' output positions, ``fill`` elsewhere."""
        values = np.asarray(values)
        out = np.full(self.n_out, fill, dtype=values.dtype)
        out[self.out_index] = values
        return out

    def grid_index(self):
        """(N, M) int64: the point index at each grid cell, -1 where there is none."""
        g = np.full(self.shape, -1, dtype=np.int64)
        g[self.row, self.col] = np.arange(len(self.points))
        return g

    def __repr__(self):
        kind = "grid" if self.grid else "cloud"
        return (f"ScanPoints({len(self)} points, {kind} {self.shape[0]} x {self.shape[1]}, "
                f"pitch={self.pitch:.4g} mm, source={self.source!r})")


def _median_pitch(values, axis):
    d = np.abs(np.diff(values, axis=axis))
    d = d[np.isfinite(d) & (d > 0)]
    return float(np.median(d)) if d.size else 1.0


def from_scan(scan, scale=1.0):
    """:class:`ScanPoints` of a :class:`~deburr_lab.io.Scan`.

    Parameters
    ----------
    scan : deburr_lab.io.Scan
        A profile scan or height map; clouds read by :func:`deburr_lab.io.read_point_cloud`
        carry ``meta["rows"]`` (file index of every cell) and ``meta["n_file_points"]``.
    scale : float
        Extra factor to mm (for readers without a ``units`` option).

    Returns
    -------
    ScanPoints
    """
    x, z, valid = np.asarray(scan.x), np.asarray(scan.z), np.asarray(scan.valid)
    n, m = z.shape
    y = np.asarray(scan.y, dtype=float)
    if not np.all(np.isfinite(y)):
        # profiles without a position (a long CSV without y): one unit of the median x pitch
        y = np.arange(n, dtype=float) * _median_pitch(x, 1)
    rows, cols = np.nonzero(valid)
    pts = np.column_stack((x[rows, cols], y[rows], z[rows, cols])) * scale
    meta = scan.meta
    cloud = "rows" in meta and meta.get("reader") == "point_cloud"
    if cloud:
        out_index = np.asarray(meta["rows"])[rows, cols].astype(np.int64)
        n_out = int(meta["n_file_points"])
        if meta.get("scan_axis") == "x":       # profile x was the cloud's Y: back to (X, Y, Z)
            pts = pts[:, [1, 0, 2]]
    else:
        out_index = (rows * m + cols).astype(np.int64)
        n_out = n * m
    if len(pts) < 3:
        raise DataError(scan.source, "fewer than 3 valid points")
    px = _median_pitch(x * scale, 1)
    py = _median_pitch(y * scale, 0) if n > 1 else px
    return ScanPoints(pts, out_index, n_out, rows.astype(np.int64), cols.astype(np.int64),
                      (n, m), not cloud, max(px, py), px, py, scan.source)


def read_scan_points(path, units=None, scan_axis="y", bin_width=None):
    """Read any scan file :func:`deburr_lab.io.read_scan` reads as :class:`ScanPoints`.

    Parameters
    ----------
    path : str or os.PathLike
    units : {"mm", "m", "inch", "um"}, optional
        Units of the file; None keeps the reader's own rule (SICK files are mm, others are
        checked for metre- or micrometre-looking spans).
    scan_axis : {"y", "x"}
        Point clouds: the axis the sensor moved along.
    bin_width : float, optional
        Point clouds: profile bin width, file units (see :func:`deburr_lab.io.read_point_cloud`).
    """
    if units is not None and units not in SCAN_UNITS:
        raise DataError(path, f"unknown units {units!r}; use one of {', '.join(SCAN_UNITS)}")
    suffix = str(path).lower().rsplit(".", 1)[-1]
    kw, scale = {}, 1.0
    if suffix in ("ply", "pcd"):
        return _cloud_points(path, units, scan_axis, bin_width)
    if bin_width is not None or scan_axis != "y":
        raise DataError(path, "--scan-axis and --bin-width apply to point clouds (.ply, .pcd) only")
    if suffix == "json":
        if units not in (None, "mm"):
            raise DataError(path, "SICK height maps are in mm (their PixelSize); --units must be mm")
    elif units == "inch":
        kw["units"], scale = "mm", SCAN_UNITS["inch"]   # the readers know m, mm, um
    elif units is not None:
        kw["units"] = units
    scan = read_scan(path, **kw)
    if len(scan) == 0:
        raise DataError(path, "the scan has no profiles")
    return from_scan(scan, scale=scale)


def _cloud_points(path, units, scan_axis, bin_width):
    """A cloud as :class:`ScanPoints` without any grid: ``row`` is the profile bin of each point
    along ``scan_axis`` (the segments of the nominal fit), results in file order."""
    if scan_axis not in ("x", "y"):
        raise DataError(path, f"--scan-axis must be x or y, got {scan_axis!r}")
    inch = units == "inch"
    pts, _ = read_cloud_points(path, units="mm" if inch else units)
    if inch:
        pts = pts * SCAN_UNITS["inch"]
    finite = np.flatnonzero(np.all(np.isfinite(pts), axis=1))
    p = pts[finite]
    a = 1 if scan_axis == "y" else 0
    s, u = p[:, a], p[:, 1 - a]
    width = default_bin_width(s, u) if bin_width is None else float(bin_width) * (
        SCAN_UNITS["inch"] if inch else 1.0)
    row = np.floor((s - s.min()) / width + 0.5).astype(np.int64)
    _, row = np.unique(row, return_inverse=True)
    col = np.zeros(len(p), np.int64)
    # spacing of the points: the median distance to the nearest other point
    from scipy.spatial import cKDTree

    sample = p[:: max(1, len(p) // 20000)]
    d, _ = cKDTree(p).query(sample, k=2, workers=-1)
    spacing = float(np.median(d[:, 1])) if len(sample) else 1.0
    return ScanPoints(p, finite.astype(np.int64), len(pts), row.astype(np.int64), col,
                      (int(row.max()) + 1, 1), False, max(spacing, width), spacing, spacing,
                      str(path))
