"""Deburring regions on a CAD mesh (paper Sec. 2.1 step 1, Fig. 2): chains of sharp (processed)
edges, a parting line, a bow-shaped loop over a gate or riser; each a 3D path with a sensor side.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from deburr_lab.cad.tolerances import EPS_DIRECTION, EPS_LENGTH
from deburr_lab.errors import DataError

__all__ = ['Region', 'sharp_edges', 'parting_line', 'parting_line_from_polyline', 'gate_region', 'resample_path']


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
        if np.any(norm < EPS_DIRECTION) or not np.all(np.isfinite(path)):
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
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), EPS_LENGTH)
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
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), EPS_LENGTH)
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
    if np.linalg.norm(u) < EPS_DIRECTION:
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
    keep = np.r_[True, seg > EPS_LENGTH]
    path = path[keep]
    seg = seg[seg > EPS_LENGTH]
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
