"""Laser fan, camera and ray casting against a 2D outline, written apart from deburr_lab.

The outline of a section is an ordered polyline ``(K, 2)`` of ``(x, z)`` vertices traversed with
the material on its right (left to right along a top surface, up a wall that faces -x, ...), so
the left normal of every segment points into the air. Nothing here assumes the outline is a
function of x: walls, overhangs (a rolled-over burr) and back faces are cast like any segment, and
a ray keeps its first hit.

Geometry of the Keyence LJ-X8080 (datasheet figures, as quoted in the paper's Sec. 3): reference
distance 41 mm, measuring range +/- 20.5 mm, field 30 mm wide at the near end and 39 mm at the
far end, 3,200 points per profile. A width that grows linearly with depth is a fan whose virtual
apex lies behind the window; its rays are spaced evenly in *angle* (the imager's columns), so the
x spacing of the points depends on the angle and on the depth of each hit.
"""
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["Head", "LJX8080_HEAD", "cast", "first_hits", "Outline"]


@dataclass(frozen=True)
class Head:
    """A laser line head in profile coordinates (z up, toward the head).

    Attributes
    ----------
    n_points : int
        Rays of the fan.
    reference : float
        Distance from the window to the plane z = 0, mm.
    range_half : float
        Measuring range +/- this about z = 0, mm.
    width_near, width_far : float
        Field width at z = +range_half and z = -range_half, mm.
    camera_dx, camera_dz : float
        Camera centre relative to the window centre ``(0, reference)``, projected on the
        profile plane, mm. The LJ-X's baseline runs along the scan (y), so its projection sits
        above the window centre; from there, 6 mm above the window, it sees walls at other
        angles than the fan's apex far behind the window, and it is shadowed behind them.
    max_incidence_deg : float
        Beyond this angle between a ray and the surface normal the spot is too dim: dropout.
    """

    n_points: int = 3200
    reference: float = 41.0
    range_half: float = 20.5
    width_near: float = 30.0
    width_far: float = 39.0
    camera_dx: float = 0.0
    camera_dz: float = 6.0
    max_incidence_deg: float = 86.5

    @property
    def apex(self):
        """(2,) virtual apex of the fan: where the linearly widening field has zero width."""
        depth = 2.0 * self.range_half
        slope = (self.width_far - self.width_near) / depth          # width per mm of depth
        behind = self.width_near / slope - (self.reference - self.range_half)
        return np.array([0.0, self.reference + behind])

    @property
    def camera(self):
        """(2,) camera centre ``(x, z)``."""
        return np.array([self.camera_dx, self.reference + self.camera_dz])

    def ray_angles(self):
        """(n_points,) ray angles from straight down, radians, increasing (left to right)."""
        apex_z = self.apex[1]
        half = np.arctan(0.5 * self.width_far / (apex_z + self.range_half))
        return np.linspace(-half, half, self.n_points)

    def in_range(self, z):
        return np.abs(z) <= self.range_half


LJX8080_HEAD = Head()


def _angle_of(origin, pts):
    """Angle from straight down of the direction origin -> pts (radians)."""
    return np.arctan2(pts[..., 0] - origin[0], origin[1] - pts[..., 1])


def first_hits(origin, angles, outline):
    """First intersection of rays from ``origin`` with the polyline ``outline``.

    Parameters
    ----------
    origin : (2,) float
    angles : (R,) float
        Ray angles from straight down (radians), any order.
    outline : (K, 2) float
        Polyline vertices; every vertex must lie below ``origin``.

    Returns
    -------
    t : (R,) float
        Distance from the origin to the hit, mm (inf where the ray misses).
    seg : (R,) int
        Segment index of the hit (-1 for a miss).
    s : (R,) float
        Position of the hit along its segment, in [0, 1].
    """
    angles = np.asarray(angles, dtype=float)
    order = np.argsort(angles, kind="stable")
    sorted_angles = angles[order]
    a = _angle_of(origin, outline)
    lo = np.minimum(a[:-1], a[1:])
    hi = np.maximum(a[:-1], a[1:])
    first = np.searchsorted(sorted_angles, lo, side="left")
    last = np.searchsorted(sorted_angles, hi, side="right")
    counts = np.maximum(last - first, 0)
    seg = np.repeat(np.arange(lo.size), counts)
    # ray positions (in sorted order) paired with each segment: first[k], first[k]+1, ...
    offsets = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    ray = np.repeat(first, counts) + offsets
    d = np.column_stack((np.sin(sorted_angles[ray]), -np.cos(sorted_angles[ray])))
    p0, p1 = outline[seg], outline[seg + 1]
    e = p1 - p0
    w = p0 - origin
    # origin + t d = p0 + s e  ->  t d - s e = w (Cramer's rule)
    den = d[:, 0] * (-e[:, 1]) - d[:, 1] * (-e[:, 0])
    ok = np.abs(den) > 1e-15
    den = np.where(ok, den, 1.0)
    t = (w[:, 0] * (-e[:, 1]) - w[:, 1] * (-e[:, 0])) / den
    s = (d[:, 0] * w[:, 1] - d[:, 1] * w[:, 0]) / den
    ok &= (t > 0) & (s >= -1e-12) & (s <= 1 + 1e-12)
    ray, seg, t, s = ray[ok], seg[ok], t[ok], np.clip(s[ok], 0.0, 1.0)
    best_t = np.full(angles.size, np.inf)
    best_seg = np.full(angles.size, -1)
    best_s = np.zeros(angles.size)
    if ray.size:
        pick = np.lexsort((t, ray))
        ray, seg, t, s = ray[pick], seg[pick], t[pick], s[pick]
        keep = np.r_[True, ray[1:] != ray[:-1]]
        best_t[order[ray[keep]]] = t[keep]
        best_seg[order[ray[keep]]] = seg[keep]
        best_s[order[ray[keep]]] = s[keep]
    return best_t, best_seg, best_s


def cast(origin, angles, outline):
    """Hit points of rays from ``origin``: ``(R, 2)`` (NaN for a miss) and the segment index."""
    t, seg, _ = first_hits(origin, angles, outline)
    d = np.column_stack((np.sin(angles), -np.cos(angles)))
    pts = origin + t[:, None] * d
    pts[seg < 0] = np.nan
    return pts, seg


class Outline:
    """A polyline with the air on its left: normals and signed distances (positive in the air).

    Parameters
    ----------
    vertices : (K, 2) float
        Ordered vertices; consecutive duplicates are dropped.
    labels : (K - 1,) int, optional
        A label per segment (0 = nominal surface, k > 0 = burr k); default all 0.

    Examples
    --------
    >>> import numpy as np
    >>> o = Outline(np.array([[-1.0, 0.0], [1.0, 0.0]]))
    >>> o.signed_distance(np.array([[0.0, 0.5], [0.2, -0.25]])).tolist()
    [0.5, -0.25]
    """

    def __init__(self, vertices, labels=None):
        v = np.asarray(vertices, dtype=float)
        lab = np.zeros(len(v) - 1, dtype=int) if labels is None else np.asarray(labels, int)
        step = np.hypot(*np.diff(v, axis=0).T)
        keep = step > 1e-12
        self.vertices = np.vstack((v[:1], v[1:][keep]))
        self.labels = lab[keep]
        e = np.diff(self.vertices, axis=0)
        length = np.hypot(e[:, 0], e[:, 1])
        self.tangents = e / length[:, None]
        self.normals = np.column_stack((-self.tangents[:, 1], self.tangents[:, 0]))
        # angle-weighted vertex pseudo-normals decide the sign where the foot is a vertex
        pn = np.zeros_like(self.vertices)
        pn[:-1] += self.normals
        pn[1:] += self.normals
        self.vertex_normals = pn / np.hypot(pn[:, 0], pn[:, 1])[:, None]
        self._tree = None

    @property
    def segments(self):
        return len(self.vertices) - 1

    def _nearest(self, pts, k=8):
        if self._tree is None:
            self._tree = cKDTree(self.vertices)
        k = min(k, len(self.vertices))
        _, idx = self._tree.query(pts, k=k)
        idx = np.atleast_2d(idx.reshape(len(pts), -1))
        # segments touching the nearest vertices
        cand = np.concatenate((idx - 1, idx), axis=1).clip(0, self.segments - 1)
        p0 = self.vertices[cand]
        e = self.vertices[cand + 1] - p0
        rel = pts[:, None, :] - p0
        s = np.clip((rel * e).sum(-1) / (e * e).sum(-1), 0.0, 1.0)
        foot = p0 + s[..., None] * e
        dist = np.hypot(*(pts[:, None, :] - foot).transpose(2, 0, 1))
        j = np.argmin(dist, axis=1)
        rows = np.arange(len(pts))
        return cand[rows, j], s[rows, j], foot[rows, j], dist[rows, j]

    def signed_distance(self, points):
        """(N,) distance to the outline, positive on the air side, mm (NaN rows stay NaN)."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        out = np.full(len(pts), np.nan)
        ok = np.all(np.isfinite(pts), axis=1)
        if not ok.any():
            return out
        seg, s, foot, dist = self._nearest(pts[ok])
        n = self.normals[seg].copy()
        at0, at1 = s <= 1e-12, s >= 1 - 1e-12
        n[at0] = self.vertex_normals[seg[at0]]
        n[at1] = self.vertex_normals[seg[at1] + 1]
        sign = np.where(((pts[ok] - foot) * n).sum(-1) >= 0, 1.0, -1.0)
        out[ok] = sign * dist
        return out

    def foot(self, points):
        """(N, 2) nearest points on the outline and (N, 2) the air-side unit normal there."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        seg, _, foot, _ = self._nearest(pts)
        return foot, self.normals[seg]
