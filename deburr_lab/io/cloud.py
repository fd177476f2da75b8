"""Point clouds (PLY, PCD, via open3d) binned into profiles along the scan axis, and written back."""
from __future__ import annotations

import numpy as np

from deburr_lab.errors import DataError
from deburr_lab.io.csv import writer_args
from deburr_lab.io.scan import Scan
from deburr_lab.io.units import check_path, unit_scale

__all__ = ['read_point_cloud', 'write_point_cloud']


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
    scale = unit_scale(path, u, np.ones(u.size, bool), units)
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
