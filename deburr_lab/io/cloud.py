"""Point clouds (PLY, PCD, via open3d) binned into profiles along the scan axis, and written back."""
from __future__ import annotations

import numpy as np

from deburr_lab.errors import DataError
from deburr_lab.io.csv import writer_args
from deburr_lab.io.scan import Scan
from deburr_lab.io.units import check_path, unit_scale

__all__ = ['read_point_cloud', 'write_point_cloud', 'default_bin_width', 'read_cloud_points']


_AXES = {"x": 0, "y": 1}

# A binning into profiles may allocate at most this (x, z, valid and the file index of every
# cell: 25 bytes a cell), and at most _MAX_EMPTY cells per point: a cloud whose bins are mostly
# empty cells is the wrong bin width, not data (a 149,000-point cloud binned at its median level
# gap asked for 149,014 x 19,126 cells, 23.6 GB).
MAX_BIN_BYTES = 1 << 30
_CELL_BYTES = 25
_MAX_EMPTY = 8


def read_point_cloud(path, scan_axis="y", bin_width=None, units=None, max_bytes=MAX_BIN_BYTES):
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
        for a cloud written profile by profile (its scan coordinates repeat: 3 or more points per
        distinct value, median) the median gap between those values; for an unstructured cloud
        the mean point spacing over its footprint, ``sqrt(area / points)``.
    units : {"mm", "m", "um"}, optional
        See :func:`read_profile_csv`.
    max_bytes : int
        Memory budget of the binned arrays; a binning over it, or one with more than 8 cells per
        point (mostly empty), is a DataError that says to set ``bin_width`` (``--bin-width``).

    Returns
    -------
    Scan
        One profile per non-empty bin (``ids`` = bin index, ``y`` = mean scan coordinate of its
        points), points sorted by x within each profile. ``meta["rows"] (N, M)`` is the index in
        the file of every cell's point (-1 on padding), ``meta["n_file_points"]`` the number of
        points in the file (non-finite ones included, never binned).
    """
    p = check_path(path)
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
        cloud = o3d.io.read_point_cloud(str(p), format="auto", remove_nan_points=False,
                                        remove_infinite_points=False)
    pts = np.asarray(cloud.points, dtype=np.float64)
    if pts.size == 0:
        raise DataError(path, "no points (not a readable PLY/PCD point cloud?)")
    n_file = len(pts)
    finite = np.all(np.isfinite(pts), axis=1)
    file_index = np.flatnonzero(finite)
    pts = pts[finite]
    if pts.shape[0] < 2:
        raise DataError(path, "fewer than 2 finite points")
    s = pts[:, _AXES[scan_axis]]
    u = pts[:, 1 - _AXES[scan_axis]]
    h = pts[:, 2]
    if bin_width is None:
        bin_width = default_bin_width(s, u)
    if not bin_width > 0:
        raise DataError(path, f"bin_width must be > 0, got {bin_width}")
    index = np.floor((s - s.min()) / bin_width + 0.5).astype(np.int64)
    order = np.lexsort((u, index))
    index, s, u, h, file_index = index[order], s[order], u[order], h[order], file_index[order]
    scale = unit_scale(path, u, np.ones(u.size, bool), units)
    uniq, start, counts = np.unique(index, return_index=True, return_counts=True)
    n, m = uniq.size, int(counts.max())
    cells = n * m
    if cells * _CELL_BYTES > max_bytes or cells > _MAX_EMPTY * len(pts):
        raise DataError(path, f"binning {len(pts)} points into profiles {bin_width:g} wide gives "
                              f"{n} x {m} cells ({cells * _CELL_BYTES / 1e9:.2g} GB, "
                              f"{100.0 * len(pts) / cells:.2g} % filled); set the bin width "
                              f"(bin_width=, --bin-width) to the profile spacing along "
                              f"{scan_axis}, or --scan-axis to the axis the sensor moved along")
    group = np.repeat(np.arange(n), counts)
    col = np.arange(index.size) - np.repeat(start, counts)
    X, Z = np.full((n, m), np.nan), np.full((n, m), np.nan)
    V = np.zeros((n, m), bool)
    rows = np.full((n, m), -1, dtype=np.int64)
    X[group, col], Z[group, col], V[group, col] = u * scale, h * scale, True
    rows[group, col] = file_index
    y = np.add.reduceat(s, start) / counts * scale
    return Scan(X, Z, V, y=y, ids=uniq, counts=counts, source=str(path),
                meta={"reader": "point_cloud", "units": "mm", "scale_to_mm": scale,
                      "scan_axis": scan_axis, "bin_width": float(bin_width), "rows": rows,
                      "n_file_points": int(n_file)})


def read_cloud_points(path, units=None):
    """The points of a PLY/PCD cloud in file order, in mm, never binned.

    Returns
    -------
    points : (P, 3) float
        Every point of the file (non-finite ones included, as NaN rows).
    scale : float
        mm per file unit applied.
    """
    p = check_path(path)
    if p.suffix.lower() not in (".ply", ".pcd"):
        raise DataError(path, f"point clouds must be .ply or .pcd, got {p.suffix!r}")
    import open3d as o3d

    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        cloud = o3d.io.read_point_cloud(str(p), format="auto", remove_nan_points=False,
                                        remove_infinite_points=False)
    pts = np.asarray(cloud.points, dtype=np.float64)
    if pts.size == 0:
        raise DataError(path, "no points (not a readable PLY/PCD point cloud?)")
    finite = np.all(np.isfinite(pts), axis=1)
    if finite.sum() < 2:
        raise DataError(path, "fewer than 2 finite points")
    scale = unit_scale(path, pts[finite, 0], np.ones(int(finite.sum()), bool), units)
    return pts * scale, scale


def default_bin_width(s, u):
    """Profile pitch of a cloud written profile by profile, else its mean point spacing.

    Parameters
    ----------
    s, u : (P,) float
        Coordinates along and across the scan axis.
    """
    levels, counts = np.unique(np.round(s, 9), return_counts=True)
    if levels.size > 1 and np.median(counts) >= 3:
        return float(np.median(np.diff(levels)))
    area = max(float(np.ptp(s)) * float(np.ptp(u)), 1e-12)
    return float(np.sqrt(area / len(s))) if np.ptp(s) > 0 else 1.0


def write_point_cloud(scan, path, scan_axis="y", write_ascii=False):
    """Write a scan's valid points as a PLY/PCD cloud ``(x, y, z)``, scanned along ``scan_axis``."""
    scan, path = writer_args(scan, path)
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
