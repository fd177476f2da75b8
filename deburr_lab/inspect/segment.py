"""What is the part: a region of interest, or an automatic segmentation of a height map.

A golden scan holds its fixture and the table too, and a whole-scene registration locks onto
whatever did not move (issue 14: on the SICK EdgeMatcher3D pair, the fixture). The part is found
as the largest blob of smooth surface that does not run off the field of view (tables and
fixtures do), after an erosion that cuts the thin bridges where the part touches its fixture,
then grown back to the blob's convex outline (so that blocks standing on the part, separated
from it by shadows, belong to it).
"""
import numpy as np
from scipy import ndimage
from scipy.spatial import Delaunay

from deburr_lab.errors import DataError
from deburr_lab.inspect.settings import DEFAULT

__all__ = ["roi_mask", "segment_part", "parse_roi"]


def parse_roi(text):
    """``"XMIN,XMAX,YMIN,YMAX"`` -> (4,) float, with a clear error."""
    try:
        vals = [float(v) for v in str(text).split(",")]
    except ValueError:
        vals = []
    if len(vals) != 4 or not all(np.isfinite(vals)) or vals[0] >= vals[1] or vals[2] >= vals[3]:
        raise DataError(None, f"--roi must be XMIN,XMAX,YMIN,YMAX (mm, XMIN < XMAX, YMIN < YMAX), "
                              f"got {text!r}")
    return np.array(vals)


def roi_mask(points, roi):
    """(K,) bool: points whose ``(x, y)`` lie in ``roi = (xmin, xmax, ymin, ymax)``.

    >>> roi_mask(np.array([[0.0, 0.0, 1.0], [5.0, 0.0, 1.0]]), (-1, 1, -1, 1)).tolist()
    [True, False]
    """
    x0, x1, y0, y1 = roi
    p = np.asarray(points)
    return (p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1)


def segment_part(scan_points, settings=DEFAULT):
    """(K,) bool: the points of the part in a height map (all True for clouds).

    Parameters
    ----------
    scan_points : ScanPoints
    settings : Settings
        ``segment_jump`` (mm) separates surfaces, ``segment_erode_mm`` cuts bridges.

    Returns
    -------
    (K,) bool
        All True when nothing sensible is found (a part filling the view, a cloud).
    """
    sp = scan_points
    if not sp.grid or len(sp) < 100:
        return np.ones(len(sp), bool)
    n, m = sp.shape
    valid = np.zeros((n, m), bool)
    valid[sp.row, sp.col] = True
    z = np.full((n, m), np.nan)
    z[sp.row, sp.col] = sp.points[:, 2]
    slope = np.tan(np.radians(settings.segment_slope_deg))
    with np.errstate(invalid="ignore"):
        jx = ~(np.abs(np.diff(z, axis=1)) < max(slope * sp.pitch_x, settings.segment_jump_min))
        jy = ~(np.abs(np.diff(z, axis=0)) < max(slope * sp.pitch_y, settings.segment_jump_min))
    core = valid.copy()
    core[:, 1:] &= ~jx
    core[:, :-1] &= ~jx
    core[1:] &= ~jy
    core[:-1] &= ~jy
    rx = max(1, int(round(settings.segment_erode_mm / sp.pitch_x)))
    ry = max(1, int(round(settings.segment_erode_mm / sp.pitch_y)))
    box = (2 * ry + 1, 2 * rx + 1)
    eroded = _erode(core, box)
    lab, k = ndimage.label(eroded)
    if k == 0:
        return np.ones(len(sp), bool)
    size = np.bincount(lab.ravel())
    size[0] = 0
    # (the erosion moved every blob rx, ry cells away from the border it touched)
    band = np.r_[lab[:ry + 1].ravel(), lab[-ry - 1:].ravel(), lab[:, :rx + 1].ravel(),
                 lab[:, -rx - 1:].ravel()]
    border = np.unique(band[band > 0])
    background = _dilate(np.isin(lab, border), box) & valid
    size[border] = 0
    seed = int(np.argmax(size))
    if size[seed] < 0.02 * len(sp):
        return np.ones(len(sp), bool)
    seed_mask = lab == seed
    # the part: what hangs together with the seed once the background is gone (heights may jump
    # between its faces), cut at thin bridges (a fixture it touches) by the same erosion
    eight = np.ones((3, 3), int)
    rest, _ = ndimage.label(valid & ~background, structure=eight)
    whole = rest == np.bincount(rest[seed_mask]).argmax()
    cut, _ = ndimage.label(_erode(whole, box), structure=eight)
    pieces = np.bincount(cut.ravel())
    pieces[0] = 0
    keep = np.isin(cut, np.flatnonzero(pieces >= settings.segment_piece * pieces.max())) \
        if pieces.max() > 0 else seed_mask
    blob = _dilate(keep, box) & whole
    gi = sp.grid_index()
    xy = sp.points[gi[blob], :2]
    try:
        hull = Delaunay(xy[_hull_subset(xy)])
    except Exception:          # a degenerate (collinear) blob: keep the blob itself
        return blob[sp.row, sp.col]
    # inside the outline, but not the table or fixture that reaches in from the border
    return (hull.find_simplex(sp.points[:, :2]) >= 0) & ~background[sp.row, sp.col]


def _erode(mask, size):
    """Binary erosion by a ``size`` box (separable running means: fast for wide boxes)."""
    return ndimage.uniform_filter(mask.astype(np.float32), size=size, mode="constant") > 1 - 1e-4


def _dilate(mask, size):
    """Binary dilation by a ``size`` box."""
    return ndimage.uniform_filter(mask.astype(np.float32), size=size, mode="constant") > 1e-4


def _hull_subset(xy):
    """Indices of a few points that span the convex hull of ``xy`` (faster Delaunay)."""
    from scipy.spatial import ConvexHull

    return ConvexHull(xy).vertices
