"""A parametric bicycle-fork blade casting with its exact truth (the paper's case study, Sec. 3).

The blade is a loft of superellipse cross-sections ``|u/a|**p + |v/b|**p = 1`` along a gently
curved centreline, tapering from the crown to the tip, joined to a crown block. Everything a test
needs is analytic: the section planes, the section curves, the parting line (where the section's
u-axis meets the surface, ``u = +/-a``) and the distance of a point to the nominal surface.

Coordinates (part frame, mm): the blade runs along +Z from the crown (``t = 0``) to the tip
(``t = 1``) and bends forward in +Y (rake). The u-axis of every section is the part's +X (the bend
plane is Y-Z, so this frame is rotation-minimising), ``v = T x U``.

Section frames (columns of a 4x4, as ``sections.section_frames``): local x across the parting line
(``V``), local y along the path (``T``), local z towards the sensor (outward ``side * U``), origin on
the parting line. In a section's local ``(x, z)`` the nominal contour is exactly the superellipse
``xc = 0, zc = -a, a = b(t), b = a(t), theta = 0, p`` (design.md parameter names).

The case runners on this part (flash on the parting line, a gate stub on the crown) live in
:mod:`deburr_lab.studies.fork`.

Examples
--------
>>> blade = ForkBlade()
>>> frames = blade.frames(blade.t_at_arclength([0.0, 100.0]))
>>> frames.shape
(2, 4, 4)
>>> bool(blade.mesh().is_watertight)
True
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from deburr_lab.errors import DataError

__all__ = ['ForkBlade', 'superellipse_ring', 'superellipse_distance']


# Dense parameter sampling used to invert arc length; 20k samples over a 300 mm curve give
# ~15 um spacing, and linear interpolation on such a smooth curve is exact to far below 1 um.
_ARC_SAMPLES = 20001

def superellipse_ring(a, b, p, n):
    """Points ``(u, v)`` on ``|u/a|**p + |v/b|**p = 1``, counter-clockwise, first point at ``(a, 0)``.

    Parameters
    ----------
    a, b : float
        Semi-axes along u and v (mm).
    p : float
        Exponent (p = 2 ellipse; p > 2 boxier).
    n : int
        Number of points; a multiple of 4 puts points exactly on both axes.

    Returns
    -------
    uv : (n, 2) float
    """
    theta = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    c, s = np.cos(theta), np.sin(theta)
    u = a * np.sign(c) * np.abs(c) ** (2.0 / p)
    v = b * np.sign(s) * np.abs(s) ** (2.0 / p)
    return np.column_stack([u, v])

def superellipse_distance(points, a, b, p, n=8192):
    """Signed distance of 2D points ``(u, v)`` to the superellipse, positive outside.

    Computed against a dense polyline (point-to-segment, vectorised); with ``n = 8192`` the chord
    error is below 0.1 um for the semi-axes used here (tens of mm), far below the 10 um the tests
    check.

    Parameters
    ----------
    points : (N, 2) float
    a, b, p : float
    n : int

    Returns
    -------
    d : (N,) float
    """
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    ring = superellipse_ring(a, b, p, n)
    p0, p1 = ring, np.roll(ring, -1, axis=0)
    seg = p1 - p0
    seg_len2 = np.einsum("ij,ij->i", seg, seg)
    out = np.empty(len(pts))
    for i, q in enumerate(pts):
        w = q - p0
        lam = np.clip(np.einsum("ij,ij->i", w, seg) / seg_len2, 0.0, 1.0)
        d2 = np.sum((w - lam[:, None] * seg) ** 2, axis=1)
        out[i] = np.sqrt(d2.min())
    inside = np.abs(pts[:, 0] / a) ** p + np.abs(pts[:, 1] / b) ** p < 1.0
    return np.where(inside, -out, out)

@dataclass(frozen=True)
class ForkBlade:
    """Tapered, curved fork blade of superellipse sections, plus a crown block at ``t = 0``.

    Parameters
    ----------
    length : float
        Axial length of the blade along +Z (mm).
    rake : float
        Forward offset of the tip in +Y; the centreline is ``(0, rake t**2, length t)``.
    a_root, a_tip : float
        Half-width along u (the parting-line axis) at the crown and at the tip.
    b_root, b_tip : float
        Half-depth along v at the crown and at the tip.
    p : float
        Superellipse exponent of every section.
    crown_size : (3,) float
        Crown block extent (X, Y, Z); the blade root sits ``crown_overlap`` mm inside it.
    crown_overlap : float
        How far the blade reaches into the crown (so the union is one solid).
    """

    length: float = 300.0
    rake: float = 40.0
    a_root: float = 14.0
    a_tip: float = 8.0
    b_root: float = 10.0
    b_tip: float = 6.0
    p: float = 3.5
    crown_size: tuple = (44.0, 32.0, 30.0)
    crown_overlap: float = 6.0

    def __post_init__(self):
        if not (self.length > 0 and min(self.a_root, self.a_tip, self.b_root, self.b_tip) > 0):
            raise DataError(None, f"fork blade needs positive length and semi-axes, got {self}")
        if not self.p >= 1.0:
            raise DataError(None, f"superellipse exponent p must be >= 1 (convex), got {self.p}")

    # --- analytic geometry -------------------------------------------------------------------
    def centreline(self, t):
        """Centreline points, ``(N, 3)``, for parameters ``t`` (N,)."""
        t = np.asarray(t, dtype=float)
        return np.column_stack([np.zeros_like(t), self.rake * t**2, self.length * t])

    def tangent(self, t):
        """Unit centreline tangents ``T``, ``(N, 3)``."""
        t = np.asarray(t, dtype=float)
        d = np.column_stack([np.zeros_like(t), 2.0 * self.rake * t, np.full_like(t, self.length)])
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def half_axes(self, t):
        """Semi-axes ``(a, b)`` of the sections at ``t``, each ``(N,)`` (linear taper)."""
        t = np.asarray(t, dtype=float)
        return (self.a_root + (self.a_tip - self.a_root) * t,
                self.b_root + (self.b_tip - self.b_root) * t)

    def axes(self, t):
        """Section axes ``U, V, T`` at ``t``, each ``(N, 3)``; ``V = T x U``."""
        T = self.tangent(t)
        U = np.broadcast_to([1.0, 0.0, 0.0], T.shape).copy()
        return U, np.cross(T, U), T

    def parting_line(self, t, side=1):
        """Parting-line points ``c(t) + side * a(t) U``, ``(N, 3)``."""
        a, _ = self.half_axes(t)
        U, _, _ = self.axes(t)
        return self.centreline(t) + side * a[:, None] * U

    def frames(self, t, side=1):
        """Section frames on the parting line, ``(N, 4, 4)``.

        Columns: local x (``side * V``: across the parting line), local y (``T``: the section
        normal, along the path), local z (``side * U``: outward, towards the sensor), origin. The
        frame is right-handed for both sides.

        The planes are the loft's own section planes (normal to the centreline), so the section
        curve is exactly the superellipse. The parting line's tangent ``c' + a' U`` leans from
        ``T`` by the taper angle ``atan(|a'| / |c'|)`` (1.1 deg for the default blade): the planes
        are normal to the parting line to within that angle, and the outward normal there is
        ``U`` to within it too.
        """
        U, V, T = self.axes(t)
        F = np.zeros((len(T), 4, 4))
        F[:, :3, 0] = side * V
        F[:, :3, 1] = T
        F[:, :3, 2] = side * U
        F[:, :3, 3] = self.parting_line(t, side)
        F[:, 3, 3] = 1.0
        return F

    def section_params(self, t):
        """Exact superellipse parameters of the nominal contour in each frame's local ``(x, z)``.

        Returns
        -------
        list of dict
            ``{"xc", "zc", "a", "b", "theta", "p"}`` per ``t`` (design.md names; ``a`` is along
            local x, which is the blade's v-axis).
        """
        a, b = self.half_axes(np.atleast_1d(t))
        return [dict(xc=0.0, zc=-float(ai), a=float(bi), b=float(ai), theta=0.0, p=float(self.p))
                for ai, bi in zip(a, b)]

    def _arc_table(self, side=1):
        t = np.linspace(0.0, 1.0, _ARC_SAMPLES)
        pts = self.parting_line(t, side)
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        return t, s

    def arclength(self, t, side=1):
        """Arc length of the parting line from ``t = 0`` to ``t`` (mm), ``(N,)``."""
        tt, ss = self._arc_table(side)
        return np.interp(np.asarray(t, dtype=float), tt, ss)

    def t_at_arclength(self, s, side=1):
        """Parameter ``t`` at parting-line arc length ``s`` (mm), ``(N,)``; inverse of `arclength`."""
        tt, ss = self._arc_table(side)
        s = np.atleast_1d(np.asarray(s, dtype=float))
        if np.any(s < -1e-9) or np.any(s > ss[-1] + 1e-9):
            raise DataError(None, f"arc length outside the parting line [0, {ss[-1]:.3f}] mm")
        return np.interp(s, ss, tt)

    def section_t(self, step, start=None, stop=None, side=1):
        """Parameters ``t`` of sections every ``step`` mm of parting line between ``start`` and ``stop``.

        The default starts just below the crown (so the sensor never sees it) and stops 2 mm
        short of the tip cap.
        """
        total = float(self.arclength([1.0], side)[0])
        start = self.crown_clearance() if start is None else float(start)
        stop = total - 2.0 if stop is None else float(stop)
        if not step > 0 or stop <= start:
            raise DataError(None, f"bad section range start={start}, stop={stop}, step={step}")
        s = np.arange(start, stop + 1e-9, step)
        return self.t_at_arclength(s, side), s

    def crown_clearance(self):
        """Arc length (mm) from the crown face after which section planes are clear of the crown.

        The crown's lower face is the plane ``Z = 0``; section planes tilt by at most
        ``atan(2 rake / length)`` (~15 deg), so at 10 mm plus the tilt times the half-depth they
        are clear of it.
        """
        tilt = np.arctan(2.0 * self.rake / self.length)
        return float(10.0 + np.tan(tilt) * self.b_root)

    def nominal_distance(self, points, t):
        """Signed distance of part-frame points to the nominal blade surface, positive outside.

        Each point is measured in the section plane of its own ``t`` (the plane through
        ``c(t)`` normal to ``T``), which is the plane the cutter centre lies in. The 3D distance
        differs from this by the cosine of the taper angle (~1 deg: < 0.02 % of the distance).

        Parameters
        ----------
        points : (N, 3) float
        t : (N,) float

        Returns
        -------
        d : (N,) float
        """
        points = np.atleast_2d(np.asarray(points, dtype=float))
        t = np.atleast_1d(np.asarray(t, dtype=float))
        U, V, _ = self.axes(t)
        rel = points - self.centreline(t)
        uv = np.column_stack([np.einsum("ij,ij->i", rel, U), np.einsum("ij,ij->i", rel, V)])
        a, b = self.half_axes(t)
        return np.array([superellipse_distance(q[None], ai, bi, self.p)[0]
                         for q, ai, bi in zip(uv, a, b)])

    # --- meshes -------------------------------------------------------------------------------
    def blade_mesh(self, n_around=256, n_along=241):
        """The blade alone as a watertight trimesh: vertex rings + centroid-fan caps.

        The root ring sits at ``t = -crown_overlap / length`` (inside the crown).
        """
        import trimesh

        if n_around % 4 or n_around < 8 or n_along < 2:
            raise DataError(None, "n_around must be a multiple of 4 (>= 8) and n_along >= 2")
        t0 = -self.crown_overlap / self.length
        t = np.linspace(t0, 1.0, n_along)
        U, V, _ = self.axes(t)
        a, b = self.half_axes(t)
        unit = superellipse_ring(1.0, 1.0, self.p, n_around)
        c = self.centreline(t)
        verts = (c[:, None, :] + (unit[None, :, 0] * a[:, None])[..., None] * U[:, None, :]
                 + (unit[None, :, 1] * b[:, None])[..., None] * V[:, None, :]).reshape(-1, 3)
        idx = np.arange(n_along * n_around).reshape(n_along, n_around)
        i0, i1 = idx[:-1], idx[1:]
        j0, j1 = i0, np.roll(i0, -1, axis=1)
        k0, k1 = i1, np.roll(i1, -1, axis=1)
        # ring goes counter-clockwise about +T (U -> V), so (j0, j1, k1) faces outward
        quads = np.concatenate([np.stack([j0, j1, k1], -1).reshape(-1, 3),
                                np.stack([j0, k1, k0], -1).reshape(-1, 3)])
        n_v = len(verts)
        verts = np.vstack([verts, c[0], c[-1]])
        first, last = idx[0], idx[-1]
        cap0 = np.column_stack([np.full(n_around, n_v), np.roll(first, -1), first])
        cap1 = np.column_stack([np.full(n_around, n_v + 1), last, np.roll(last, -1)])
        faces = np.vstack([quads, cap0, cap1])
        return trimesh.Trimesh(verts, faces, process=False)

    def crown_mesh(self):
        """The crown block: a box whose lower face is at ``z = 0`` offset by ``crown_overlap``."""
        import trimesh

        sx, sy, sz = self.crown_size
        box = trimesh.creation.box(extents=(sx, sy, sz))
        box.apply_translation((0.0, 0.0, -sz / 2.0))
        return box

    def mesh(self, n_around=256, n_along=241, crown=True):
        """Nominal casting: blade (+ crown, manifold3d boolean union when available).

        Falls back to concatenating the two watertight bodies (valid for ray casting, which only
        sees the outer surface) if the boolean fails; ``mesh.metadata["crown_join"]`` says which.
        """
        import trimesh

        blade = self.blade_mesh(n_around, n_along)
        if not crown:
            blade.metadata["crown_join"] = "none"
            return blade
        crown_body = self.crown_mesh()
        try:
            joined = trimesh.boolean.union([blade, crown_body], engine="manifold")
            if not joined.is_watertight:
                raise RuntimeError("union not watertight")
            joined.metadata["crown_join"] = "union"
        except Exception:  # manifold missing or failed: stated fallback
            joined = trimesh.util.concatenate([blade, crown_body])
            joined.metadata["crown_join"] = "concatenated"
        return joined

    def to_dict(self):
        """Parameters as JSON-able builtins."""
        d = asdict(self)
        d["crown_size"] = list(self.crown_size)
        return d
