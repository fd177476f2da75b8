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

import numpy as np

from deburr_lab.cad.regions import resample_path
from deburr_lab.cad.tolerances import EPS_DIRECTION, EPS_LENGTH, EPS_POINT, TURN_COLLINEAR
from deburr_lab.errors import DataError

__all__ = ['section_frames', 'Section', 'cut_sections', 'split_section']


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
    keep = np.r_[True, np.linalg.norm(np.diff(region.path, axis=0), axis=1) > EPS_LENGTH]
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
    bad = np.linalg.norm(tangent, axis=1) < EPS_DIRECTION
    tangent[bad] = seg_dir[index[bad]]
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    t = (s - cum[index]) / np.maximum(cum[index + 1] - cum[index], EPS_LENGTH)
    up = (1 - t)[:, None] * up_path[index] + t[:, None] * up_path[index + 1]
    z = up - (up * tangent).sum(1, keepdims=True) * tangent
    bad = np.linalg.norm(z, axis=1) < EPS_DIRECTION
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
    keep[1:] = np.any(np.abs(ring[1:] - ring[:-1]) > EPS_POINT, axis=1)
    ring = ring[keep]
    if loop:
        while len(ring) > 1 and np.all(np.abs(ring[-1] - ring[0]) <= EPS_POINT):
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
        keep = np.concatenate(([0], np.flatnonzero(turn > TURN_COLLINEAR) + 1, [n - 1]))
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
