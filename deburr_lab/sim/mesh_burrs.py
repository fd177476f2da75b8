"""Planted burrs on meshes with their truth: parting-line flash, gate/riser stubs, edge beads.

A burr is added as its own watertight body overlapping the part (a loft of small cross-section
polygons along a path, or a cylinder stub), then concatenated with the part mesh. Ray casting only
sees the outer surface, so overlap is harmless for the simulated sensor; :func:`plant` can instead
try a manifold3d boolean union when a single solid is wanted.

Every planter returns a :class:`BurrTruth`: the burr's height and width at each station along the
path, measured from the nominal surface along the outward direction ``up`` in the station's
section plane. That is what the burr test of a section reports as ``height_mm``.

Examples
--------
>>> import numpy as np, trimesh
>>> path = np.column_stack([np.linspace(-5, 5, 11), np.zeros(11), np.full(11, 5.0)])
>>> up = np.tile([0.0, 0.0, 1.0], (11, 1)); across = np.tile([0.0, 1.0, 0.0], (11, 1))
>>> pieces, truth = fin_along(path, up, across, np.full(11, 0.5), np.full(11, 0.4))
>>> len(pieces), round(float(truth.height_at([0.0, 5.0])[1]), 3)
(1, 0.5)
"""
from dataclasses import dataclass, field

import numpy as np

from deburr_lab.cad.regions import resample_path
from deburr_lab.cad.sections import cut_sections, section_frames
from deburr_lab.errors import DataError

__all__ = ["BurrTruth", "fin_along", "bead_along", "loft_polygons", "stub", "plant",
           "validate_mesh", "smooth_profile", "edge_geometry", "plant_edge_burrs"]


@dataclass(frozen=True)
class BurrTruth:
    """Planted burr geometry along a path (the answer key).

    Attributes
    ----------
    kind : str
        "flash", "edge" or "stub".
    name : str
    s : (K,) float
        Arc length of the stations along the path (mm).
    height : (K,) float
        Height above the nominal surface along ``up`` (mm); 0 where there is no burr.
    width : (K,) float
        Base width across the path (mm).
    path : (K, 3) float
        Station points on the nominal surface (the burr's root line).
    up : (K, 3) float
        Outward unit directions the height is measured along.
    """

    kind: str
    name: str
    s: np.ndarray
    height: np.ndarray
    width: np.ndarray
    path: np.ndarray
    up: np.ndarray
    meta: dict = field(default_factory=dict)

    def height_at(self, s):
        """True height at arc lengths ``s`` (linear between stations, 0 outside the path)."""
        s = np.asarray(s, dtype=float)
        return np.interp(s, self.s, self.height, left=0.0, right=0.0)

    def width_at(self, s):
        """True base width at arc lengths ``s`` (0 outside the path)."""
        s = np.asarray(s, dtype=float)
        return np.interp(s, self.s, np.where(self.height > 0, self.width, 0.0),
                         left=0.0, right=0.0)

    @property
    def present(self):
        """(K,) bool: stations where the burr exists."""
        return self.height > 0

    def __repr__(self):
        h = self.height[self.present]
        rng = f"{h.min():.3f}..{h.max():.3f} mm" if len(h) else "none"
        return (f"BurrTruth(kind={self.kind!r}, name={self.name!r}, stations={len(self.s)}, "
                f"s=[{self.s[0]:.1f}, {self.s[-1]:.1f}] mm, height={rng})")

    def to_dict(self):
        return {"kind": self.kind, "name": self.name, "s": self.s.tolist(),
                "height": self.height.tolist(), "width": self.width.tolist(),
                "path": self.path.tolist(), "up": self.up.tolist(), "meta": dict(self.meta)}


def smooth_profile(s, mean, amplitude=0.0, period=100.0, phase=0.0, gaps=()):
    """A smooth height or width profile ``mean + amplitude sin(2 pi s / period + phase)``.

    Parameters
    ----------
    s : (K,) float
    mean, amplitude, period, phase : float
    gaps : sequence of (s0, s1)
        Stretches set to 0 (no burr there).

    Returns
    -------
    (K,) float
    """
    s = np.asarray(s, dtype=float)
    out = mean + amplitude * np.sin(2.0 * np.pi * s / period + phase)
    for s0, s1 in gaps:
        out = np.where((s > s0) & (s < s1), 0.0, out)
    return out


def _as_path(path, up, across):
    path = np.asarray(path, dtype=float)
    up = np.asarray(up, dtype=float)
    across = np.asarray(across, dtype=float)
    if path.ndim != 2 or path.shape[1] != 3 or len(path) < 2:
        raise DataError(None, f"burr path must be (K >= 2, 3) points, got shape {path.shape}")
    if up.shape != path.shape or across.shape != path.shape:
        raise DataError(None, "burr path, up and across must have the same (K, 3) shape")
    if not (np.isfinite(path).all() and np.isfinite(up).all() and np.isfinite(across).all()):
        raise DataError(None, "burr path / directions contain NaN or inf")
    nu = np.linalg.norm(up, axis=1)
    na = np.linalg.norm(across, axis=1)
    if np.any(nu < 1e-12) or np.any(na < 1e-12):
        raise DataError(None, "burr up / across directions must be non-zero")
    return path, up / nu[:, None], across / na[:, None]


def loft_polygons(path, up, across, polygons):
    """Watertight loft of one cross-section polygon per station.

    Parameters
    ----------
    path, up, across : (K, 3) float
        Station origins and the in-section axes (local z = ``up``, local x = ``across``).
    polygons : (K, P, 2) float
        Convex polygon ``(x, z)`` at each station, same vertex count ``P >= 3``.

    Returns
    -------
    trimesh.Trimesh
        Closed, outward-oriented (positive volume).
    """
    import trimesh

    polygons = np.asarray(polygons, dtype=float)
    K, P = polygons.shape[:2]
    verts = (path[:, None, :] + polygons[..., 0:1] * across[:, None, :]
             + polygons[..., 1:2] * up[:, None, :]).reshape(-1, 3)
    idx = np.arange(K * P).reshape(K, P)
    j0, j1 = idx[:-1], np.roll(idx[:-1], -1, axis=1)
    k0, k1 = idx[1:], np.roll(idx[1:], -1, axis=1)
    sides = np.concatenate([np.stack([j0, j1, k1], -1).reshape(-1, 3),
                            np.stack([j0, k1, k0], -1).reshape(-1, 3)])
    fan = np.arange(1, P - 1)
    cap0 = np.column_stack([np.full(P - 2, idx[0, 0]), idx[0, fan + 1], idx[0, fan]])
    cap1 = np.column_stack([np.full(P - 2, idx[-1, 0]), idx[-1, fan], idx[-1, fan + 1]])
    mesh = trimesh.Trimesh(verts, np.vstack([sides, cap0, cap1]), process=False)
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def _runs(mask):
    """(start, stop) index pairs of the True runs of a boolean array (stop exclusive)."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def _arclength(path):
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])


def _lofts(path, up, across, polygons, present):
    pieces = []
    for i0, i1 in _runs(present):
        if i1 - i0 >= 2:
            pieces.append(loft_polygons(path[i0:i1], up[i0:i1], across[i0:i1], polygons[i0:i1]))
    return pieces


def fin_along(path, up, across, height, width, s=None, kind="flash", name="flash",
              embed=0.4, top_ratio=0.6, min_height=0.01):
    """A thin fin (parting-line flash) along a surface path.

    The fin's cross-section is a trapezoid in the station's ``(across, up)`` plane: base width
    ``width`` at ``z = -embed`` (inside the part, so it joins the surface), top width
    ``top_ratio * width`` at ``z = height``. Stations with ``height < min_height`` have no fin.

    Parameters
    ----------
    path, up, across : (K, 3) float
        Root line on the nominal surface, outward normals, and the across-path directions.
    height, width : (K,) float
        Fin height above the surface and base width (mm).
    s : (K,) float, optional
        Arc length of the stations (default: along ``path``).
    kind, name : str
    embed, top_ratio, min_height : float

    Returns
    -------
    pieces : list of trimesh.Trimesh
        One watertight fin per contiguous run of stations with a fin.
    truth : BurrTruth
    """
    path, up, across = _as_path(path, up, across)
    height = np.broadcast_to(np.asarray(height, dtype=float), len(path)).copy()
    width = np.broadcast_to(np.asarray(width, dtype=float), len(path)).copy()
    if np.any(~np.isfinite(height)) or np.any(height < 0) or np.any(width <= 0):
        raise DataError(None, "fin heights must be finite and >= 0, widths > 0")
    present = height >= min_height
    height = np.where(present, height, 0.0)
    hw, tw = width / 2.0, top_ratio * width / 2.0
    z0 = np.full_like(height, -embed)
    polys = np.stack([np.column_stack([-hw, z0]), np.column_stack([hw, z0]),
                      np.column_stack([tw, height]), np.column_stack([-tw, height])], axis=1)
    pieces = _lofts(path, up, across, polys, present)
    s = _arclength(path) if s is None else np.asarray(s, dtype=float)
    truth = BurrTruth(kind, name, s, height, width, path, up,
                      meta={"embed": embed, "top_ratio": top_ratio, "profile": "trapezoid"})
    return pieces, truth


def bead_along(path, up, across, height, width, angle_deg=90.0, s=None, name="edge",
               min_height=0.01, top_angle_deg=15.0):
    """An edge burr (a bead rolled over a sharp edge) along an edge path.

    The bead's cross-section is a convex polygon in the ``(across, up)`` plane: a blunt top, an
    arc of radius ``height`` about the edge vertex spanning ``+/- top_angle_deg`` around the
    bisector ``up`` (a sharp apex would be missed by the laser's ~10 um sampling by several
    percent), side vertices ``(+/- width/2, -(width/2) cot(angle/2) - 0.05)`` just inside the two
    faces that meet at the edge with interior angle ``angle_deg``, and a bottom vertex inside the
    part. Every top point is ``height`` from the edge: the corner model's orthogonal (outward)
    distance, which is what the burr test reports.

    Parameters
    ----------
    path, up, across : (K, 3) float
        Edge polyline, the outward bisector, and the across direction (in the section plane).
    height, width : (K,) float or float
    angle_deg : float or (K,) float
        Interior angle of the edge (90 for a box edge).
    s, name, min_height : see `fin_along`.

    Returns
    -------
    pieces : list of trimesh.Trimesh
    truth : BurrTruth
    """
    path, up, across = _as_path(path, up, across)
    K = len(path)
    height = np.broadcast_to(np.asarray(height, dtype=float), K).copy()
    width = np.broadcast_to(np.asarray(width, dtype=float), K).copy()
    half = np.radians(np.broadcast_to(np.asarray(angle_deg, dtype=float), K)) / 2.0
    if np.any(half <= 0) or np.any(half >= np.pi / 2):
        raise DataError(None, "edge angle must be in (0, 180) degrees (a convex edge)")
    present = height >= min_height
    height = np.where(present, height, 0.0)
    hw = width / 2.0
    zs = -hw / np.tan(half) - 0.05
    bottom = np.minimum(zs, 0.0) - hw
    # the top: an arc of radius ``height`` about the edge vertex, from +top_angle to -top_angle
    arc = np.radians(np.linspace(top_angle_deg, -top_angle_deg, 5))
    top = np.stack([np.column_stack([height * np.sin(a), height * np.cos(a)]) for a in arc], axis=1)
    rest = np.stack([np.column_stack([-hw, zs]), np.column_stack([np.zeros(K), bottom]),
                     np.column_stack([hw, zs])], axis=1)
    polys = np.concatenate([top, rest], axis=1)
    pieces = _lofts(path, up, across, polys, present)
    s = _arclength(path) if s is None else np.asarray(s, dtype=float)
    truth = BurrTruth("edge", name, s, height, width, path, up,
                      meta={"profile": "arc top", "top_angle_deg": top_angle_deg,
                            "angle_deg": np.degrees(2 * half).tolist()})
    return pieces, truth


def stub(base, axis, radius, height, embed=2.0, sections=32, name="gate"):
    """A gate or riser stub: a cylinder standing ``height`` mm proud of the surface at ``base``.

    Parameters
    ----------
    base : (3,) float
        Point on the nominal surface.
    axis : (3,) float
        Outward direction (the surface normal there).
    radius, height, embed : float
        Stub radius, height above the surface, and depth below it.

    Returns
    -------
    piece : trimesh.Trimesh
    truth : BurrTruth
        One station (``s = [0]``) holding the height and diameter.
    """
    import trimesh

    base = np.asarray(base, dtype=float)
    axis = np.asarray(axis, dtype=float)
    n = np.linalg.norm(axis)
    if base.shape != (3,) or axis.shape != (3,) or not n > 0 or not (radius > 0 and height > 0):
        raise DataError(None, "stub needs a 3D base, a non-zero axis and positive radius/height")
    axis = axis / n
    total = height + embed
    cyl = trimesh.creation.cylinder(radius=radius, height=total, sections=sections)
    T = trimesh.geometry.align_vectors([0, 0, 1], axis)
    T[:3, 3] = base + axis * (height - total / 2.0)
    cyl.apply_transform(T)
    truth = BurrTruth("stub", name, np.array([0.0]), np.array([float(height)]),
                      np.array([2.0 * radius]), base[None], axis[None], meta={"embed": embed})
    return cyl, truth


def plant(mesh, pieces, union=False):
    """The part with burr bodies added.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The nominal part.
    pieces : list of trimesh.Trimesh
    union : bool
        Try a manifold3d boolean union (one watertight solid). Falls back to concatenation (the
        stated fallback; exact for ray casting) if the union fails.

    Returns
    -------
    trimesh.Trimesh
        ``metadata["burr_join"]`` is "union", "concatenated" or "none".
    """
    import trimesh

    validate_mesh(mesh)
    if not pieces:
        out = mesh.copy()
        out.metadata["burr_join"] = "none"
        return out
    if union:
        try:
            out = trimesh.boolean.union([mesh, *pieces], engine="manifold")
            if out.is_watertight:
                out.metadata["burr_join"] = "union"
                return out
        except Exception:  # boolean engines fail on some inputs: fall back below
            pass
    out = trimesh.util.concatenate([mesh, *pieces])
    out.metadata["burr_join"] = "concatenated"
    # caches other modules keep in the nominal mesh's metadata describe the nominal, not this mesh
    for key in [k for k in out.metadata if k.startswith("_")]:
        del out.metadata[key]
    return out


def validate_mesh(mesh, path=None):
    """Check a mesh is usable for sectioning / ray casting, or raise a clear `DataError`.

    Rejected: not a triangle mesh, no faces, NaN/inf vertices, face indices out of range, all
    faces degenerate (zero area). Accepted with a stated fallback: open (non-watertight) meshes -
    ray casting only needs the outer surface, so they are used as they are and the returned dict
    says ``watertight: False``.

    Returns
    -------
    dict
        ``{"n_vertices", "n_faces", "watertight", "extent_mm"}``
    """
    faces = getattr(mesh, "faces", None)
    verts = getattr(mesh, "vertices", None)
    if faces is None or verts is None:
        raise DataError(path, f"not a triangle mesh (got {type(mesh).__name__})")
    faces = np.asarray(faces)
    verts = np.asarray(verts, dtype=float)
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
        raise DataError(path, f"mesh has no triangle faces (faces shape {faces.shape})")
    if verts.ndim != 2 or verts.shape[1] != 3 or len(verts) < 3:
        raise DataError(path, f"mesh has no usable vertices (shape {verts.shape})")
    if not np.isfinite(verts).all():
        raise DataError(path, f"mesh has {int((~np.isfinite(verts)).any(axis=1).sum())} "
                              "vertices with NaN or inf coordinates")
    if faces.min() < 0 or faces.max() >= len(verts):
        raise DataError(path, f"mesh face indices out of range [0, {len(verts)})")
    tri = verts[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    if not np.any(area > 0):
        raise DataError(path, "every mesh face is degenerate (zero area)")
    return {"n_vertices": int(len(verts)), "n_faces": int(len(faces)),
            "watertight": bool(getattr(mesh, "is_watertight", False)),
            "extent_mm": (verts.max(0) - verts.min(0)).tolist()}


def edge_geometry(mesh, region, probe=1.5):
    """Convexity and interior angle of a sharp edge, read from the nominal mesh's section.

    The mesh is cut at the middle of the region; the two contour points ``probe`` mm from the
    vertex give the face directions.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    region : sections.Region
        ``kind="edge"``, as from :func:`deburr_lab.sections.sharp_edges`.
    probe : float
        Distance from the vertex (mm) at which the face directions are read.

    Returns
    -------
    convex : bool
        Both faces run down from the vertex (away from the sensor side ``up``).
    angle_deg : float
        Interior angle between the two faces.
    """

    frames = section_frames(region, max(region.length / 2.0, 1e-3))
    frame = frames[len(frames) // 2][None]
    sec = cut_sections(mesh, frame, half_width=3.0 * probe, split=False)[0]
    if not sec.polylines:
        raise DataError(None, f"{region.name}: the section at the edge's middle misses the mesh")
    pts = sec.polylines[0]
    r = np.hypot(pts[:, 0], pts[:, 1])
    if r.min() > 1e-3 * max(1.0, probe):
        raise DataError(None, f"{region.name}: the section does not pass through the edge")
    dirs = []
    for side in (-1, 1):
        mask = np.sign(pts[:, 0]) == side
        if not mask.any():
            raise DataError(None, f"{region.name}: one face of the edge is missing in the section")
        q = pts[mask]
        rq = np.hypot(q[:, 0], q[:, 1])
        order = np.argsort(rq)
        xs = np.interp(probe, rq[order], q[order, 0])
        zs = np.interp(probe, rq[order], q[order, 1])
        dirs.append(np.array([xs, zs]) / max(np.hypot(xs, zs), 1e-12))
    # convex: both faces run down from the vertex (away from the sensor side)
    convex = bool(dirs[0][1] < 0 and dirs[1][1] < 0)
    angle = float(np.degrees(np.arccos(np.clip(dirs[0] @ dirs[1], -1.0, 1.0))))
    return convex, angle


def plant_edge_burrs(mesh, region, height, width, step=0.25, angle_deg=None, margin=2.0,
                     name=None):
    """Plant a bead of chosen height/width profile along a sharp edge of a CAD mesh.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Nominal part (mm).
    region : sections.Region
        A convex edge (``kind="edge"``).
    height, width : callable(s) -> (K,) float, or float
        Bead height above the edge (along the bisector) and width, as functions of arc length.
    step : float
        Station spacing of the bead (mm).
    angle_deg : float, optional
        Interior edge angle (default: measured by :func:`edge_geometry`).
    margin : float
        No bead within ``margin`` mm of the edge's ends (where the section plane meets other faces).
    name : str, optional

    Returns
    -------
    burred : trimesh.Trimesh
    truth : BurrTruth
        ``s`` is arc length along ``region.path`` (the same ``s`` as ``section_frames``).

    Raises
    ------
    DataError
        A concave edge (a bead cannot be planted where the cutter cannot reach) or a broken mesh.
    """

    validate_mesh(mesh)
    convex, measured = edge_geometry(mesh, region)
    if not convex:
        raise DataError(None, f"{region.name}: concave edge; edge burrs are planted on convex edges")
    angle = measured if angle_deg is None else float(angle_deg)
    points, s, index, path = resample_path(region.path, step)
    up_path = region.up[np.r_[True, np.linalg.norm(np.diff(region.path, axis=0), axis=1) > 1e-9]]
    seg = np.diff(path, axis=0)
    tangent = seg[index] / np.linalg.norm(seg[index], axis=1, keepdims=True)
    up = up_path[index] - (up_path[index] * tangent).sum(1, keepdims=True) * tangent
    up /= np.linalg.norm(up, axis=1, keepdims=True)
    across = np.cross(tangent, up)
    h = np.asarray(height(s) if callable(height) else np.full(len(s), height), dtype=float)
    w = np.asarray(width(s) if callable(width) else np.full(len(s), width), dtype=float)
    h = np.where((s < margin) | (s > s[-1] - margin), 0.0, h)
    pieces, truth = bead_along(points, up, across, h, w, angle_deg=angle, s=s,
                               name=name or f"{region.name}-bead")
    return plant(mesh, pieces), truth
