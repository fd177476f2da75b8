"""CAD mesh sections along a deburring region's path (paper Sec. 2.1, steps 1-2, Fig. 2).

A deburring region is a 3D path on the part with a "sensor side" direction at every point:
a chain of sharp (processed) edges, a parting line, or a bow-shaped loop over a gate or riser.
Planes perpendicular to the path, one every ``step`` mm, cut the mesh; each cut is returned as
2D polylines in the plane's local frame, the same ``(x, z)`` frame the laser profiles use.

Frames are ``(4, 4)`` homogeneous poses whose columns are local x (in the plane, across the path),
y (the path tangent = the plane normal), z (in the plane, towards the sensor side) and the origin
(on the path), so a local point ``(x, z)`` is the part point ``T @ [x, 0, z, 1]``.
"""
from __future__ import annotations

import weakref
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from deburr_lab.errors import DataError

__all__ = [
    "UNIT_SCALE", "KNOWN_UNITS", "load_mesh", "Region", "sharp_edges", "parting_line",
    "parting_line_from_polyline", "gate_region", "resample_path", "section_frames", "Section",
    "cut_sections", "split_section", "simple_casting",
]

# Millimetres per unit; meshes are converted once, at load.
UNIT_SCALE = {"mm": 1.0, "inch": 25.4, "m": 1000.0}

# Units of the bundled CAD files (STL carries no unit tag): read from their extents, see
# data/README.md. fandisk.obj is in arbitrary units (about 1.7 wide); we state "inch" so the
# part is about 43 mm wide, the size of a small machined part.
KNOWN_UNITS = {
    "featuretype.stl": "inch",
    "angle_block.stl": "inch",
    "idler_riser.stl": "inch",
    "plate_holes.stl": "mm",
    "fandisk.obj": "inch",
    "sick_mesh_hinge.ply": "mm",
}

# Tolerances, in one place.
_EPS_LENGTH = 1e-9      # mm; shorter path steps are repeated points and are dropped
_EPS_DIRECTION = 1e-6   # norms below this mean "no direction" (up parallel to the tangent)
_EPS_POINT = 1e-9       # mm; section points closer than this are one point (float round-off)
_TURN_COLLINEAR = 1e-7  # rad; smaller turns are round-off on a straight edge


def load_mesh(path, units=None):
    """Load a triangle mesh (STL, OBJ, PLY) and convert it to mm.

    Parameters
    ----------
    path : str or os.PathLike
        Mesh file. Scenes with several bodies are concatenated into one mesh.
    units : {"mm", "inch", "m"} or float, optional
        Unit of the file's coordinates (a float is taken as mm per unit). None looks the file
        name up in :data:`KNOWN_UNITS`; a file that is not there must state its units.

    Returns
    -------
    mesh : trimesh.Trimesh
        Vertices in mm. ``mesh.metadata`` holds ``units="mm"``, ``source_units``,
        ``scale`` (mm per file unit), ``source`` and ``watertight``. A mesh that is not
        watertight is returned as it is (no warning): its sections may be open polylines, and
        :attr:`Section.closed` says so.

    Raises
    ------
    DataError
        Missing, unreadable, empty or non-mesh file, or unknown units.
    """
    import trimesh

    path = Path(path)
    if not path.is_file():
        raise DataError(path, "mesh file not found")
    if units is None:
        units = KNOWN_UNITS.get(path.name.lower())
        if units is None:
            raise DataError(path, "units unknown for this file: pass units='mm', 'inch' or 'm'")
    if isinstance(units, str):
        if units not in UNIT_SCALE:
            raise DataError(path, f"unknown units {units!r}; use one of {sorted(UNIT_SCALE)}")
        scale = UNIT_SCALE[units]
    else:
        scale = float(units)
        if not np.isfinite(scale) or scale <= 0:
            raise DataError(path, f"units scale must be a positive number of mm, got {units!r}")
    try:
        loaded = trimesh.load(str(path), force="mesh", process=True)
    except Exception as exc:  # trimesh raises many types for bad files
        raise DataError(path, f"cannot read mesh: {type(exc).__name__}: {exc}") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise DataError(path, "file holds no triangles (empty or not a mesh)")
    if not np.all(np.isfinite(loaded.vertices)):
        raise DataError(path, "mesh has non-finite vertex coordinates")
    mesh = trimesh.Trimesh(vertices=np.asarray(loaded.vertices, float) * scale,
                           faces=np.asarray(loaded.faces), process=True)
    if len(mesh.faces) == 0:
        raise DataError(path, "mesh has only degenerate triangles")
    mesh.metadata.update(units="mm", source_units=units if isinstance(units, str) else "scale",
                         scale=scale, source=str(path), watertight=bool(mesh.is_watertight))
    return mesh


@dataclass(frozen=True, eq=False)
class Region:
    """A deburring region: a path on the part and the side the sensor looks from.

    Attributes
    ----------
    kind : {"edge", "parting_line", "gate"}
    path : (K, 3) float
        Points along the region, mm, in order.
    up : (K, 3) float
        Unit "sensor side" direction at each path point (away from the material).
    name : str
    """

    kind: str
    path: np.ndarray
    up: np.ndarray
    name: str = ""

    def __post_init__(self):
        path = np.asarray(self.path, float)
        up = np.asarray(self.up, float)
        if up.shape == (3,):
            up = np.broadcast_to(up, path.shape)
        if self.kind not in ("edge", "parting_line", "gate"):
            raise DataError(None, f"region kind must be edge, parting_line or gate, got {self.kind!r}")
        if path.ndim != 2 or path.shape[1] != 3 or len(path) < 2:
            raise DataError(None, f"region path must be (K >= 2, 3), got shape {path.shape}")
        if up.shape != path.shape:
            raise DataError(None, f"region up {up.shape} must match path {path.shape}")
        norm = np.linalg.norm(up, axis=1, keepdims=True)
        if np.any(norm < _EPS_DIRECTION) or not np.all(np.isfinite(path)):
            raise DataError(None, "region has a zero 'up' direction or non-finite points")
        object.__setattr__(self, "path", path)
        object.__setattr__(self, "up", up / norm)

    @property
    def length(self):
        """Arc length of the path, mm."""
        return float(np.linalg.norm(np.diff(self.path, axis=0), axis=1).sum())

    @property
    def closed(self):
        """True when the path ends where it starts (a loop)."""
        return bool(np.linalg.norm(self.path[0] - self.path[-1]) < 1e-6 * max(self.length, 1.0))

    def __repr__(self):
        return (f"Region(kind={self.kind!r}, name={self.name!r}, points={len(self.path)}, "
                f"length={self.length:.2f} mm, closed={self.closed})")

    def to_dict(self):
        return {"kind": self.kind, "name": self.name, "path": self.path.tolist(),
                "up": self.up.tolist()}


def _chains(edges):
    """Order undirected edges ``(E, 2)`` into vertex chains; returns a list of index arrays.

    Chains break at vertices of degree other than 2; a closed loop repeats its first vertex.
    """
    from collections import defaultdict

    adjacency = defaultdict(list)
    for k, (a, b) in enumerate(edges):
        adjacency[a].append((b, k))
        adjacency[b].append((a, k))
    used = np.zeros(len(edges), bool)
    chains = []

    def walk(start):
        chain = [start]
        current = start
        while True:
            nxt = [(v, k) for v, k in adjacency[current] if not used[k]]
            if not nxt or (len(adjacency[current]) != 2 and current != start):
                break
            v, k = nxt[0]
            used[k] = True
            chain.append(v)
            current = v
            if current == start:
                break
        return chain

    # Open chains start at their ends (and at junctions), then what is left are loops.
    for vertex in sorted(adjacency):
        if len(adjacency[vertex]) != 2:
            while any(not used[k] for _, k in adjacency[vertex]):
                chains.append(np.array(walk(vertex)))
    for k in range(len(edges)):
        if not used[k]:
            chains.append(np.array(walk(edges[k][0])))
    return chains


def _chain_up(chain, edge_up, edges):
    """Per-vertex 'up' of a chain: mean of the up vectors of the edges meeting there."""
    lookup = {}
    for (a, b), u in zip(edges, edge_up):
        lookup[(min(a, b), max(a, b))] = u
    seg_up = np.array([lookup[(min(a, b), max(a, b))] for a, b in zip(chain[:-1], chain[1:])])
    up = np.empty((len(chain), 3))
    up[0], up[-1] = seg_up[0], seg_up[-1]
    up[1:-1] = seg_up[:-1] + seg_up[1:]
    if chain[0] == chain[-1]:
        up[0] = up[-1] = seg_up[0] + seg_up[-1]
    return up


def sharp_edges(mesh, angle_deg=60.0, min_length=1.0, turn_deg=45.0):
    """Chains of mesh edges whose dihedral angle exceeds ``angle_deg`` (processed edges).

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Part in mm.
    angle_deg : float
        Minimum angle between the normals of the two faces at an edge (0 = flat, 90 = a right
        angle corner).
    min_length : float
        Chains shorter than this (mm) are dropped.
    turn_deg : float
        Chains are split where the path turns by more than this (degrees): at a box corner the
        section plane is undefined, and each straight run is its own deburring pass.

    Returns
    -------
    regions : list of Region
        ``kind="edge"``, longest first; ``up`` is the bisector of the two face normals (it points
        out of the material, where the sensor and cutter come from). Convex and concave edges are
        both returned; ``name`` is ``"edge-<k>"``.
    """
    angles = np.asarray(mesh.face_adjacency_angles)
    mask = angles > np.radians(angle_deg)
    if not np.any(mask):
        return []
    edges = np.asarray(mesh.face_adjacency_edges)[mask]
    pairs = np.asarray(mesh.face_adjacency)[mask]
    normals = np.asarray(mesh.face_normals)
    edge_up = normals[pairs[:, 0]] + normals[pairs[:, 1]]
    regions = []
    vertices = np.asarray(mesh.vertices)
    for whole in _chains(edges):
        for chain in _split_at_turns(vertices[whole], whole, turn_deg):
            points = vertices[chain]
            length = np.linalg.norm(np.diff(points, axis=0), axis=1).sum()
            if length < min_length:
                continue
            regions.append((length, points, _chain_up(chain, edge_up, edges)))
    regions.sort(key=lambda r: -r[0])
    return [Region("edge", p, u, name=f"edge-{k}") for k, (_, p, u) in enumerate(regions)]


def _split_at_turns(points, chain, turn_deg):
    """Split a vertex chain where consecutive edges turn by more than ``turn_deg``."""
    if len(chain) < 3:
        return [chain]
    d = np.diff(points, axis=0)
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), _EPS_LENGTH)
    cos_turn = (d[:-1] * d[1:]).sum(1)
    cuts = np.flatnonzero(cos_turn < np.cos(np.radians(turn_deg))) + 1
    pieces, start = [], 0
    for c in cuts:
        pieces.append(chain[start:c + 1])
        start = c
    pieces.append(chain[start:])
    return pieces


def _up_from_normals(path, normals):
    """Face normals made perpendicular to the path tangent (the sensor looks across the line)."""
    tangent = np.gradient(path, axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), _EPS_LENGTH)
    up = normals - (normals * tangent).sum(1, keepdims=True) * tangent
    return up


def parting_line(mesh, plane_origin, plane_normal, name="parting-line"):
    """The mesh's intersection with a parting plane, as one (the longest) closed loop.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    plane_origin, plane_normal : (3,) float
        The parting plane, mm.

    Returns
    -------
    region : Region
        ``kind="parting_line"``; ``up`` is the outward surface normal along the line (the
        direction the flash sticks out), made perpendicular to the path.

    Raises
    ------
    DataError
        The plane misses the mesh.
    """
    import trimesh

    segments, faces = trimesh.intersections.mesh_plane(
        mesh, plane_normal=plane_normal, plane_origin=plane_origin, return_faces=True)
    if len(segments) == 0:
        raise DataError(None, "the parting plane does not cut the mesh")
    points, inverse = np.unique(np.round(segments.reshape(-1, 3), 9), axis=0, return_inverse=True)
    edges = inverse.reshape(-1, 2)
    keep = edges[:, 0] != edges[:, 1]
    edges, faces = edges[keep], faces[keep]
    chains = _chains(edges)
    lengths = [np.linalg.norm(np.diff(points[c], axis=0), axis=1).sum() for c in chains]
    chain = chains[int(np.argmax(lengths))]
    edge_up = np.asarray(mesh.face_normals)[faces]
    path = points[chain]
    # Flash grows in the parting plane: the sensor side is the outward normal within it.
    n = np.asarray(plane_normal, float) / np.linalg.norm(plane_normal)
    outward = _chain_up(chain, edge_up, edges)
    outward -= (outward @ n)[:, None] * n
    up = _up_from_normals(path, outward)
    return Region("parting_line", path, up, name=name)


def parting_line_from_polyline(points, up=None, mesh=None, name="parting-line"):
    """A parting line given as a polyline (e.g. picked in CAD).

    Parameters
    ----------
    points : (K, 3) float
        The line, mm.
    up : (3,) or (K, 3) float, optional
        Sensor side. Default: the normal of the nearest ``mesh`` face at each point (made
        perpendicular to the line), or +z without a mesh.
    mesh : trimesh.Trimesh, optional
    """
    points = np.asarray(points, float)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) < 2:
        raise DataError(None, f"parting line polyline must be (K >= 2, 3), got {points.shape}")
    if up is None:
        if mesh is not None:
            _, _, tri = mesh.nearest.on_surface(points)
            up = _up_from_normals(points, np.asarray(mesh.face_normals)[tri])
        else:
            up = np.array([0.0, 0.0, 1.0])
    return Region("parting_line", points, up, name=name)


def gate_region(outline=None, centre=None, size=None, step=2.0, normal=(0.0, 0.0, 1.0),
                direction=None, name="gate"):
    """A bow-shaped (back-and-forth) loop over a gate or riser area.

    Give either a closed ``outline`` or a rectangle ``centre`` + ``size``. Passes run along
    ``direction``, ``step`` mm apart, alternating in sense, joined at their ends.

    Parameters
    ----------
    outline : (K, 3) float, optional
        Boundary of the area (roughly planar), mm.
    centre : (3,) float, optional
        Centre of a rectangular area.
    size : (2,) float, optional
        Rectangle lengths along ``direction`` and across it, mm.
    step : float
        Distance between passes, mm.
    normal : (3,) float
        Sensor side (out of the gate face). With an outline it defaults to the outline's
        best-fit plane normal oriented like this vector.
    direction : (3,) float, optional
        Pass direction (projected into the area's plane); default the plane's first axis.

    Returns
    -------
    region : Region
        ``kind="gate"``, ``up`` = the area normal at every point.
    """
    normal = np.asarray(normal, float)
    normal = normal / np.linalg.norm(normal)
    if step <= 0:
        raise DataError(None, f"gate pass step must be > 0, got {step}")
    if outline is not None:
        outline = np.asarray(outline, float)
        if outline.ndim != 2 or outline.shape[1] != 3 or len(outline) < 3:
            raise DataError(None, f"gate outline must be (K >= 3, 3), got {outline.shape}")
        origin = outline.mean(0)
        _, _, vt = np.linalg.svd(outline - origin)
        plane_normal = vt[2] if vt[2] @ normal >= 0 else -vt[2]
        normal = plane_normal
    elif centre is not None and size is not None:
        origin = np.asarray(centre, float)
    else:
        raise DataError(None, "gate_region needs an outline or a centre and a size")
    if direction is None:
        seed = np.eye(3)[int(np.argmin(np.abs(normal)))]
        direction = np.cross(normal, seed)
    u = np.asarray(direction, float) - (np.asarray(direction, float) @ normal) * normal
    if np.linalg.norm(u) < _EPS_DIRECTION:
        raise DataError(None, "gate pass direction is parallel to the gate normal")
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    if outline is not None:
        import shapely

        poly = shapely.Polygon(np.c_[(outline - origin) @ u, (outline - origin) @ v])
        if not poly.is_valid or poly.area <= 0:
            raise DataError(None, "gate outline is not a simple polygon")
        umin, vmin, umax, vmax = poly.bounds
    else:
        half = np.asarray(size, float) / 2.0
        umin, vmin, umax, vmax = -half[0], -half[1], half[0], half[1]
        poly = None
    n_pass = max(int(np.floor((vmax - vmin) / step)) + 1, 1)
    offset = ((vmax - vmin) - (n_pass - 1) * step) / 2.0
    corners = []
    for k in range(n_pass):
        vk = vmin + offset + k * step
        if poly is None:
            ua, ub = umin, umax
        else:
            import shapely

            cut = poly.intersection(shapely.LineString([(umin - 1, vk), (umax + 1, vk)]))
            if cut.is_empty:
                continue
            xs = np.asarray(shapely.get_coordinates(cut))[:, 0]
            ua, ub = xs.min(), xs.max()
        pair = [(ua, vk), (ub, vk)]
        corners.extend(pair if len(corners) % 4 == 0 else pair[::-1])
    corners = np.asarray(corners)
    path = origin + corners[:, :1] * u + corners[:, 1:] * v
    return Region("gate", path, normal, name=name)


def resample_path(path, step):
    """Points every ``step`` mm of arc length along a polyline, ends included.

    Returns
    -------
    points : (F, 3) float
    s : (F,) float
        Arc length of each point, mm.
    index : (F,) int
        The segment of ``path`` (below) each point lies on.
    path : (K', 3) float
        The input polyline without repeated points (what ``index`` refers to).
    """
    path = np.asarray(path, float)
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    keep = np.r_[True, seg > _EPS_LENGTH]
    path = path[keep]
    seg = seg[seg > _EPS_LENGTH]
    if len(path) < 2:
        raise DataError(None, "region path has zero length")
    if step <= 0:
        raise DataError(None, f"section step must be > 0, got {step}")
    cum = np.r_[0.0, np.cumsum(seg)]
    n = int(np.floor(cum[-1] / step + 1e-9))
    s = np.arange(n + 1) * step
    if cum[-1] - s[-1] > 1e-6 * step:
        s = np.r_[s, cum[-1]]
    index = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1)
    t = (s - cum[index]) / seg[index]
    points = path[index] + t[:, None] * (path[index + 1] - path[index])
    return points, s, index, path


def section_frames(region, step):
    """Section poses every ``step`` mm along a region.

    Parameters
    ----------
    region : Region
    step : float
        Arc-length spacing of the cut planes, mm.

    Returns
    -------
    frames : (F, 4, 4) float
        Columns: local x (in the plane, across the path), y (path tangent = plane normal),
        z (in the plane, towards the sensor side), origin (on the path). ``x = y cross z``,
        so the frame is right-handed and orthonormal.
    """
    points, s, index, path = resample_path(region.path, step)
    keep = np.r_[True, np.linalg.norm(np.diff(region.path, axis=0), axis=1) > _EPS_LENGTH]
    up_path = region.up[keep]
    seg_dir = np.diff(path, axis=0)
    seg_dir /= np.linalg.norm(seg_dir, axis=1, keepdims=True)
    # Tangent: the segment's direction, averaged with the neighbour at a shared vertex so
    # planes at polyline vertices bisect the corner.
    tangent = seg_dir[index].copy()
    cum = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))]
    at_vertex = np.isclose(s, cum[index], atol=1e-9) & (index > 0)
    tangent[at_vertex] += seg_dir[index[at_vertex] - 1]
    if region.closed and len(s) > 1:
        for k in (0, len(s) - 1):
            tangent[k] = seg_dir[0] + seg_dir[-1]
    bad = np.linalg.norm(tangent, axis=1) < _EPS_DIRECTION
    tangent[bad] = seg_dir[index[bad]]
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    t = (s - cum[index]) / np.maximum(cum[index + 1] - cum[index], _EPS_LENGTH)
    up = (1 - t)[:, None] * up_path[index] + t[:, None] * up_path[index + 1]
    z = up - (up * tangent).sum(1, keepdims=True) * tangent
    bad = np.linalg.norm(z, axis=1) < _EPS_DIRECTION
    if np.any(bad):  # up along the tangent: any perpendicular will do
        seed = np.eye(3)[np.argmin(np.abs(tangent[bad]), axis=1)]
        z[bad] = np.cross(tangent[bad], seed)
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    x = np.cross(tangent, z)
    frames = np.zeros((len(points), 4, 4))
    frames[:, :3, 0], frames[:, :3, 1], frames[:, :3, 2] = x, tangent, z
    frames[:, :3, 3] = points
    frames[:, 3, 3] = 1.0
    return frames


@dataclass(frozen=True, eq=False)
class Section:
    """One planar cut of a mesh, in the plane's local frame.

    Attributes
    ----------
    frame : (4, 4) float
        Pose of the plane (see :func:`section_frames`); part point = ``frame @ [x, 0, z, 1]``.
    polylines : list of (K, 2) float
        Cut curves in local ``(x, z)`` mm, nearest to the path point first. A closed loop
        repeats its first point at the end.
    closed : bool
        True when every polyline is a closed loop (a watertight part cut entirely inside the
        window). Open polylines come from non-watertight meshes or from the ``half_width`` window.
    segments : list of (int, int, int)
        ``(polyline, start, stop)`` point index ranges (stop inclusive of the shared breakpoint,
        i.e. ``poly[start:stop + 1]``) of pieces with one curve character each, for model
        selection.
    """

    frame: np.ndarray
    polylines: list
    closed: bool
    segments: list = field(default_factory=list)

    @property
    def points(self):
        """All polyline points stacked, ``(K, 2)``."""
        if not self.polylines:
            return np.empty((0, 2))
        return np.concatenate(self.polylines)

    def to_world(self, points):
        """Local ``(K, 2)`` ``(x, z)`` points to part coordinates ``(K, 3)``."""
        p = np.asarray(points, float)
        return p[:, :1] * self.frame[:3, 0] + p[:, 1:2] * self.frame[:3, 2] + self.frame[:3, 3]

    def segment_points(self, k):
        """Points ``(K, 2)`` of segment ``k``."""
        poly, start, stop = self.segments[k]
        return self.polylines[poly][start:stop + 1]

    def __repr__(self):
        return (f"Section(origin={np.round(self.frame[:3, 3], 3).tolist()}, "
                f"polylines={len(self.polylines)}, points={len(self.points)}, "
                f"closed={self.closed}, segments={len(self.segments)})")

    def to_dict(self):
        return {"frame": self.frame.tolist(), "polylines": [p.tolist() for p in self.polylines],
                "closed": self.closed, "segments": [list(map(int, s)) for s in self.segments]}


_CACHE = {}   # id(mesh) -> (weakref, content hash, tables); never stored on the mesh itself


def _mesh_cache(mesh):
    """Edge and face tables of a mesh, cached while the mesh lives and its geometry is unchanged."""
    key, fingerprint = id(mesh), hash(mesh)     # trimesh hashes the vertex and face arrays
    entry = _CACHE.get(key)
    if entry is not None and entry[0]() is mesh and entry[1] == fingerprint:
        return entry[2]
    vertices = np.asarray(mesh.vertices, float)
    edges = np.asarray(mesh.edges_unique)
    face_edges = np.asarray(mesh.faces_unique_edges)
    # Faces of each unique edge (one or two): edges_unique_inverse maps face edges to unique.
    inverse = np.asarray(mesh.edges_unique_inverse)
    face_of = np.repeat(np.arange(len(mesh.faces)), 3)
    order = np.argsort(inverse, kind="stable")
    starts = np.searchsorted(inverse[order], np.arange(len(edges) + 1))
    faces = np.asarray(mesh.faces)
    corners = vertices[faces]
    cache = {"vertices": vertices, "edges": edges, "faces": faces, "face_edges": face_edges,
             "edge_faces": face_of[order], "edge_face_starts": starts,
             "face_lo": corners.min(1), "face_hi": corners.max(1)}
    _CACHE[key] = (weakref.ref(mesh, lambda _, k=key: _CACHE.pop(k, None)), fingerprint, cache)
    return cache


def _walk(n_nodes, seg):
    """Chain segments ``(S, 2)`` of local node ids into polylines; returns (list of arrays, closed)."""
    nbr = [[] for _ in range(n_nodes)]
    for a, b in seg.tolist():
        if len(nbr[a]) < 2 and len(nbr[b]) < 2:
            nbr[a].append(b)
            nbr[b].append(a)
    seen = [False] * n_nodes
    chains, closed = [], []
    ends = [i for i in range(n_nodes) if len(nbr[i]) == 1]
    for start in ends + list(range(n_nodes)):
        if seen[start] or not nbr[start]:
            continue
        chain = [start]
        seen[start] = True
        prev, cur, is_loop = -1, start, False
        while True:
            options = [v for v in nbr[cur] if v != prev] if prev != -1 else nbr[cur][:1]
            if not options:
                break
            nxt = options[0]
            if nxt == start:
                is_loop = len(chain) > 2
                if is_loop:
                    chain.append(start)
                break
            if seen[nxt]:
                break
            seen[nxt] = True
            chain.append(nxt)
            prev, cur = cur, nxt
        if len(chain) >= 2:
            chains.append(np.array(chain))
            closed.append(is_loop)
    return chains, closed


def _dedupe(poly, loop):
    """Drop repeated consecutive points (a vertex on the plane is the end of several edges)."""
    ring = poly[:-1] if loop else poly
    keep = np.empty(len(ring), bool)
    keep[0] = True
    keep[1:] = np.any(np.abs(ring[1:] - ring[:-1]) > _EPS_POINT, axis=1)
    ring = ring[keep]
    if loop:
        while len(ring) > 1 and np.all(np.abs(ring[-1] - ring[0]) <= _EPS_POINT):
            ring = ring[:-1]
        ring = np.concatenate((ring, ring[:1]))
    return ring


def _crossings(cache, frames, half_width, chunk_cells=4_000_000):
    """Every (plane, edge) crossing near the window, with its local ``(x, z)``.

    Planes are processed in chunks of consecutive frames. A chunk only looks at the faces that
    can reach one of its windows: face bounding box against the box of the windows, and face
    against the slab around the chunk's middle plane that holds all of its windows. Every face
    whose cut passes through a window is kept with all three edges, so the work is (edges near
    the sections) x (planes in the chunk), done with array operations.
    """
    vertices, edges, faces = cache["vertices"], cache["edges"], cache["faces"]
    # slab_max: half thickness (mm) of the slab a chunk's windows may span before the chunk is
    # split; thin slabs keep (faces near) x (planes) small on tight turns.
    slab_max = max(1.0, 0.1 * half_width)
    origin, normal = frames[:, :3, 3], frames[:, :3, 1]
    reach = half_width * np.sqrt(2.0)
    out = []
    n = len(frames)
    start = 0
    chunk = 64
    block_stop = 0
    while start < n:
        if start >= block_stop:
            # blocks of 256 frames pre-select the faces their chunks test
            block_stop = min(start + 256, n)
            ob = origin[start:block_stop]
            block = np.flatnonzero(np.all((cache["face_hi"] >= ob.min(0) - reach)
                                          & (cache["face_lo"] <= ob.max(0) + reach), axis=1))
            block_lo, block_hi = cache["face_lo"][block], cache["face_hi"][block]
        stop = min(start + chunk, n, block_stop)
        o = origin[start:stop]
        ref = (start + stop) // 2
        n0, o0 = normal[ref], origin[ref]
        # |distance to the middle plane| of any window point of plane k is at most this
        slab = np.max(np.abs((o - o0) @ n0) + half_width * (np.abs(frames[start:stop, :3, 0] @ n0)
                                                            + np.abs(frames[start:stop, :3, 2] @ n0)))
        if slab > slab_max and stop - start > 1:     # a tight turn: fewer planes per chunk
            chunk = max(1, (stop - start) // 2)
            continue
        lo, hi = o.min(0) - reach, o.max(0) + reach
        cand = block[np.all((block_hi >= lo) & (block_lo <= hi), axis=1)]
        dist = (vertices[faces[cand]] - o0) @ n0
        cand = cand[(dist.max(1) >= -slab) & (dist.min(1) <= slab)]
        mask = np.zeros(len(edges), bool)
        mask[cache["face_edges"][cand].ravel()] = True
        near = np.flatnonzero(mask)
        if len(near) * (stop - start) > chunk_cells and stop - start > 1:
            chunk = max(1, (stop - start) // 2)
            continue
        nrm = normal[start:stop]
        offset = (o * nrm).sum(1)
        e = edges[near]
        d0 = vertices[e[:, 0]] @ nrm.T - offset       # (E_near, chunk) signed distances
        d1 = vertices[e[:, 1]] @ nrm.T - offset
        # d >= 0 counts as above, so a vertex on the plane is on one side only and each crossed
        # face has exactly two crossed edges.
        ei, fi = np.nonzero((d0 >= 0) != (d1 >= 0))
        da, db = d0[ei, fi], d1[ei, fi]
        f = fi + start
        eg = near[ei]
        va, vb = vertices[edges[eg, 0]], vertices[edges[eg, 1]]
        t = da / (da - db)
        p = va + t[:, None] * (vb - va) - origin[f]
        lx = (p * frames[f, :3, 0]).sum(1)
        lz = (p * frames[f, :3, 2]).sum(1)
        out.append((f, eg, lx, lz))
        start = stop
        chunk = min(2 * chunk, 64)
    if not out:
        return (np.empty(0, int), np.empty(0, int), np.empty(0), np.empty(0))
    return tuple(np.concatenate(k) for k in zip(*out))


def _clip_to_window(plane, lx, lz, ends, seg_plane, h):
    """Clip segments to the square ``|x|, |z| <= h`` (Liang-Barsky) and renumber the nodes.

    A clipped end becomes a new node of its own, so the chain stops there (an open polyline).
    Returns the node table (plane, x, z) sorted by plane and the segments in the new numbering.
    """
    p0 = np.c_[lx[ends[:, 0]], lz[ends[:, 0]]]
    p1 = np.c_[lx[ends[:, 1]], lz[ends[:, 1]]]
    d = p1 - p0
    t0 = np.zeros(len(d))
    t1 = np.ones(len(d))
    keep = np.ones(len(d), bool)
    with np.errstate(divide="ignore", invalid="ignore"):
        for k in range(2):
            flat = d[:, k] == 0
            keep &= ~(flat & (np.abs(p0[:, k]) > h))
            ta = (-h - p0[:, k]) / d[:, k]
            tb = (h - p0[:, k]) / d[:, k]
            t0 = np.where(flat, t0, np.maximum(t0, np.minimum(ta, tb)))
            t1 = np.where(flat, t1, np.minimum(t1, np.maximum(ta, tb)))
    keep &= t0 <= t1
    ends, seg_plane, p0, d, t0, t1 = ends[keep], seg_plane[keep], p0[keep], d[keep], t0[keep], t1[keep]
    new_x, new_z, new_plane = [lx], [lz], [plane]
    ends = ends.copy()
    n_nodes = len(lx)
    for col, t, cut in ((0, t0, t0 > 0), (1, t1, t1 < 1)):
        pts = p0[cut] + t[cut, None] * d[cut]
        ends[cut, col] = n_nodes + np.arange(cut.sum())
        n_nodes += cut.sum()
        new_x.append(pts[:, 0])
        new_z.append(pts[:, 1])
        new_plane.append(seg_plane[cut])
    lx, lz, plane = np.concatenate(new_x), np.concatenate(new_z), np.concatenate(new_plane)
    used_mask = np.zeros(len(lx), bool)
    used_mask[ends.ravel()] = True
    used = np.flatnonzero(used_mask)
    order = used[np.argsort(plane[used], kind="stable")]
    renumber = np.full(len(lx), -1)
    renumber[order] = np.arange(len(order))
    return plane[order], lx[order], lz[order], renumber[ends], seg_plane


def cut_sections(mesh, frames, half_width=20.0, split=True):
    """Cut a mesh with the planes of ``frames`` and keep the curves near each path point.

    The planes are cut with array operations over the mesh edges near the frame origins
    (chunks of consecutive frames), then each plane's crossing points are chained into
    polylines through the faces they share.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Part in mm (watertight or not).
    frames : (F, 4, 4) or (4, 4) float
        Section poses from :func:`section_frames`.
    half_width : float
        Window half size, mm: only the curves with ``|x| <= half_width`` and
        ``|z| <= half_width`` are kept (a curve leaving the window is cut open there).
    split : bool
        Fill :attr:`Section.segments` with :func:`split_section` (default parameters).

    Returns
    -------
    sections : list of Section
        One per frame (empty ``polylines`` where the plane misses the part near the path).
    """
    frames = np.asarray(frames, float)
    if frames.ndim == 2:
        frames = frames[None]
    if frames.ndim != 3 or frames.shape[1:] != (4, 4):
        raise DataError(None, f"frames must be (F, 4, 4), got {frames.shape}")
    c = _mesh_cache(mesh)
    plane, edge, lx, lz = _crossings(c, frames, half_width)
    # Nodes grouped by plane. Every face next to a crossed edge is itself crossed and has
    # exactly two crossed edges (d >= 0 rule), so each (plane, face) key turns up twice among
    # the (node, adjacent face) pairs: the two nodes of that face's segment.
    order = np.argsort(plane, kind="stable")
    plane, edge, lx, lz = plane[order], edge[order], lx[order], lz[order]
    starts = c["edge_face_starts"]
    n_adj = starts[edge + 1] - starts[edge]
    node = np.repeat(np.arange(len(edge)), n_adj)
    offs = np.arange(n_adj.sum()) - np.repeat(np.cumsum(n_adj) - n_adj, n_adj)
    face = c["edge_faces"][starts[edge[node]] + offs]
    fkey = plane[node] * len(c["face_edges"]) + face
    o = np.argsort(fkey, kind="stable")
    fkey, node = fkey[o], node[o]
    pair = np.flatnonzero(fkey[1:] == fkey[:-1])
    ends = np.stack((node[pair], node[pair + 1]), axis=1)
    seg_plane = plane[ends[:, 0]] if len(ends) else np.empty(0, int)
    plane, lx, lz, ends, seg_plane = _clip_to_window(plane, lx, lz, ends, seg_plane, half_width)
    sections = []
    node_start = np.searchsorted(plane, np.arange(len(frames) + 1))
    seg_order = np.argsort(seg_plane, kind="stable")
    ends, seg_plane = ends[seg_order], seg_plane[seg_order]
    seg_start = np.searchsorted(seg_plane, np.arange(len(frames) + 1))
    for f in range(len(frames)):
        n0, n1 = node_start[f], node_start[f + 1]
        seg = ends[seg_start[f]:seg_start[f + 1]] - n0
        chains, closed = _walk(n1 - n0, seg)
        xz = np.stack((lx[n0:n1], lz[n0:n1]), axis=1)
        polylines = [_dedupe(xz[ch], loop) for ch, loop in zip(chains, closed)]
        dist = [float(np.min(np.hypot(pl[:, 0], pl[:, 1]))) for pl in polylines]
        idx = np.argsort(dist, kind="stable")
        polylines = [polylines[i] for i in idx]
        closed_all = bool(polylines) and all(closed[i] for i in idx)
        section = Section(frames[f].copy(), polylines, closed_all)
        if split:
            section = Section(section.frame, polylines, closed_all, split_section(section))
        sections.append(section)
    return sections


def split_section(section, corner_deg=30.0, long_ratio=2.5):
    """Break a section's polylines into segments of one curve character each.

    A tessellated CAD section is straight lines (one long edge once collinear points are
    merged) and arcs or fillets (runs of short chords turning a little at each vertex).
    Breakpoints are corners (turning angle above ``corner_deg``) and the vertices where a long
    edge meets a short one, so each segment is a candidate for one curve model (line, circle,
    ...). Points lying exactly on a straight edge (where the cut crosses a triangle diagonal)
    are merged first so they do not fake a change of character.

    Parameters
    ----------
    section : Section
    corner_deg : float
        Turning angle, degrees, above which a vertex is a corner.
    long_ratio : float
        An edge (after merging collinear points) longer than this times the median edge of its
        polyline is a straight line of its own.

    Returns
    -------
    segments : list of (int, int, int)
        ``(polyline, start, stop)``; segment points are ``polylines[polyline][start:stop + 1]``.
        A closed loop is split at its first point too.
    """
    segments = []
    for k, poly in enumerate(section.polylines):
        n = len(poly)
        if n < 2:
            continue
        d = np.diff(poly, axis=0)
        heading = np.arctan2(d[:, 1], d[:, 0])
        turn = np.abs(np.angle(np.exp(1j * np.diff(heading))))      # at vertices 1..n-2
        # Reduced polyline: the ends and every vertex where the curve really turns.
        keep = np.concatenate(([0], np.flatnonzero(turn > _TURN_COLLINEAR) + 1, [n - 1]))
        if len(keep) < 3:
            segments.append((k, 0, n - 1))
            continue
        rturn = np.zeros(len(keep))
        rturn[1:-1] = turn[keep[1:-1] - 1]
        length = np.linalg.norm(np.diff(poly[keep], axis=0), axis=1)
        long_edge = length > long_ratio * np.median(length)
        corner = rturn > np.radians(corner_deg)
        change = np.zeros(len(keep), bool)
        change[1:-1] = long_edge[1:] != long_edge[:-1]
        breaks = keep[corner | change]
        breaks = sorted({0, n - 1, *breaks.tolist()})
        segments.extend((k, a, b) for a, b in zip(breaks[:-1], breaks[1:]))
    return segments


def simple_casting(length=60.0, width=30.0, height=24.0, gate_radius=4.0, gate_height=6.0,
                   fillet_sections=24):
    """A small cast-like part: a rounded bar split by a parting plane, with a gate stub.

    The body is a stadium-section bar (two half cylinders and a box) lying along x, its
    parting plane z = 0; a cylindrical gate stub stands on the top face at x = length/4.

    Returns
    -------
    mesh : trimesh.Trimesh
        Watertight, mm. ``metadata`` holds ``parting_plane`` (origin, normal) and ``gate``
        (centre of the stub's top face, radius).
    """
    import trimesh

    r = height / 2.0
    box = trimesh.creation.box(extents=(length, width - height, height))
    ends = []
    for sign in (-1, 1):
        cyl = trimesh.creation.cylinder(radius=r, height=length, sections=fillet_sections * 2)
        cyl.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
        cyl.apply_translation([0, sign * (width - height) / 2.0, 0])
        ends.append(cyl)
    gate = trimesh.creation.cylinder(radius=gate_radius, height=gate_height + 1.0,
                                     sections=fillet_sections)
    gate.apply_translation([length / 4.0, 0, r + gate_height / 2.0 - 0.5])
    mesh = trimesh.boolean.union([box, *ends, gate], engine="manifold")
    mesh.metadata.update(units="mm", parting_plane=((0.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
                         gate=((length / 4.0, 0.0, r + gate_height), gate_radius),
                         watertight=bool(mesh.is_watertight))
    return mesh
