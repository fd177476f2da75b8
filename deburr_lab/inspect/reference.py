"""The nominal surface a scan is judged against: a CAD mesh or a golden part's scan.

Both kinds answer the same three questions, so registration and deviation never ask which
one they have:

- :meth:`closest` - for points ``(K, 3)`` in the reference frame: the foot point on the surface,
  the unit outward normal there (outside of the material / towards the sensor), the signed
  distance (+ outside), the point-to-plane residual ICP minimises, and the surface patch;
- :meth:`view_points` - the surface as a sensor looking down the reference's +z axis sees it
  (a mesh is ray cast on a grid; a golden scan is its own points), for the coarse features and
  the overlap check;
- ``patches`` - surface pieces split at edges: a section of a profile crosses them as its
  segments (paper Sec. 2.1 step 2), and each gets its own bounded correction.

A mesh is queried exactly (open3d's BVH closest points, residuals in float64 on the foot
triangle's plane). A golden scan is queried locally: the local plane through the k nearest
reference points with their PCA normal (its own noise averaged over k points).
"""
from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from deburr_lab.errors import DataError
from deburr_lab.inspect.registration import noise_sigma
from deburr_lab.inspect.settings import DEFAULT
from deburr_lab.inspect.settings import KDTREE_WORKERS as _WORKERS
from deburr_lab.io.mesh import load_mesh

__all__ = ["MeshReference", "ScanReference", "Closest", "load_reference", "MESH_SUFFIXES"]

MESH_SUFFIXES = (".stl", ".obj", ".off", ".step", ".stp", ".glb", ".gltf")


class Closest:
    """Answer of :meth:`MeshReference.closest` / :meth:`ScanReference.closest` for K points.

    Attributes
    ----------
    foot : (K, 3) float
    normal : (K, 3) float
        Unit outward normal at the foot.
    distance : (K,) float
        Euclidean distance to the surface, mm.
    signed : (K,) float
        ``distance`` signed + outside (``(p - foot) . normal``'s sign).
    plane : (K,) float
        Point-to-plane residual ``(p - c) . normal`` (c on the foot's plane).
    patch : (K,) int64
    support : (K,) bool
        The reference has surface under the foot point (always, for a mesh; for a golden scan,
        its nearest point lies within ``support_pitch`` pitches of the foot along the surface:
        not across a shadow gap of the golden scan, where nothing is known).
    """

    __slots__ = ("foot", "normal", "distance", "signed", "plane", "patch", "support")

    def __init__(self, foot, normal, distance, signed, plane, patch, support=None):
        self.foot, self.normal, self.distance = foot, normal, distance
        self.signed, self.plane, self.patch = signed, plane, patch
        self.support = np.isfinite(distance) if support is None else support


# mm: edge length of the subdivided mesh whose vertices prefilter far points.
_PREFILTER_EDGE = 2.0


def _scatter_closest(c, near):
    """A :class:`Closest` for all points from the one of the ``near`` ones."""
    k = len(near)

    def put(a, fill):
        out = np.full((k,) + a.shape[1:], fill, dtype=a.dtype)
        out[near] = a
        return out

    return Closest(put(c.foot, np.nan), put(c.normal, 0.0), put(c.distance, np.inf),
                   put(c.signed, np.nan), put(c.plane, np.nan), put(c.patch, -1),
                   put(c.support, False))


def _mesh_patches(mesh, angle_deg):
    """Face -> patch id: faces joined across edges with a dihedral angle below ``angle_deg``."""
    adj = np.asarray(mesh.face_adjacency)
    keep = np.asarray(mesh.face_adjacency_angles) < np.radians(angle_deg)
    n = len(mesh.faces)
    a = adj[keep]
    g = coo_matrix((np.ones(len(a), bool), (a[:, 0], a[:, 1])), shape=(n, n))
    _, labels = connected_components(g, directed=False)
    return labels.astype(np.int64)


class MeshReference:
    """A CAD mesh (mm) as the nominal surface.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The part in mm (:func:`deburr_lab.sections.load_mesh`). Open meshes work: the sign
        comes from the foot triangle's normal, not from inside/outside tests.
    settings : Settings, optional
    """

    kind = "mesh"

    def __init__(self, mesh, settings=DEFAULT):
        import open3d as o3d

        self.mesh = mesh
        self.settings = settings
        v = np.asarray(mesh.vertices, dtype=np.float64)
        f = np.asarray(mesh.faces, dtype=np.int64)
        if len(f) == 0:
            raise DataError(mesh.metadata.get("source"), "the reference mesh has no faces")
        # open3d works in float32: shift to the centre first (~1e-5 mm round-off on 300 mm parts)
        self.centre = v.mean(0)
        self.vertices, self.faces = v, f
        n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        self.face_normals = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
        self.face_patch = _mesh_patches(mesh, settings.patch_angle_deg)
        self.n_patches = int(self.face_patch.max()) + 1
        self.scene = o3d.t.geometry.RaycastingScene()
        self.scene.add_triangles(o3d.core.Tensor((v - self.centre).astype(np.float32)),
                                 o3d.core.Tensor(f.astype(np.uint32)))
        self.bounds = np.array([v.min(0), v.max(0)])
        self._view = {}
        # Vertices of the mesh subdivided to edges <= _PREFILTER_EDGE: every surface point lies
        # within that of one, so a point farther than ``limit + _PREFILTER_EDGE`` from all of
        # them is beyond ``limit`` (the BVH closest-point query costs most for far points).
        import trimesh

        fine_v, _ = trimesh.remesh.subdivide_to_size(v, f, max_edge=_PREFILTER_EDGE)
        self._near = cKDTree(fine_v)

    @property
    def extent(self):
        return float(np.linalg.norm(self.bounds[1] - self.bounds[0]))

    def closest(self, points, limit=None):
        """:class:`Closest` of ``points (K, 3)`` (reference frame, mm).

        With ``limit`` (mm), points certainly farther than it get ``distance = inf``, NaN
        residuals, zero normals and patch -1 (they are not looked up).
        """
        p = np.asarray(points, dtype=np.float64)
        if limit is None:
            return self._closest(p)
        # an approximate neighbour (within 2x the true distance) is enough to rule points out
        reach = limit + _PREFILTER_EDGE
        d, _ = self._near.query(p, k=1, eps=1.0, distance_upper_bound=2.0 * reach, workers=_WORKERS)
        near = d <= 2.0 * reach
        return _scatter_closest(self._closest(p[near]), near)

    def _closest(self, p):
        import open3d as o3d

        ans = self.scene.compute_closest_points(
            o3d.core.Tensor(np.ascontiguousarray(p - self.centre, dtype=np.float32)))
        ids = ans["primitive_ids"].numpy().astype(np.int64)
        normal = self.face_normals[ids]
        plane = np.einsum("ij,ij->i", p - self.vertices[self.faces[ids, 0]], normal)
        foot = ans["points"].numpy().astype(np.float64) + self.centre
        # The float32 foot is good to ~1e-5 mm; inside a face the float64 plane residual is exact.
        dist = np.linalg.norm(p - foot, axis=1)
        inside = np.abs(dist - np.abs(plane)) < 1e-4
        dist = np.where(inside, np.abs(plane), dist)
        sign = np.where(np.einsum("ij,ij->i", p - foot, normal) < 0, -1.0, 1.0)
        signed = np.where(inside, plane, sign * dist)
        foot = np.where(inside[:, None], p - plane[:, None] * normal, foot)
        return Closest(foot, normal, dist, signed, plane, self.face_patch[ids])

    def view_points(self, step):
        """Surface points seen from above (+z) on a ``step`` mm grid, with normals.

        Returns
        -------
        points, normals : (V, 3) float
        """
        key = float(step)
        if key not in self._view:
            import open3d as o3d

            lo, hi = self.bounds
            gx, gy = np.meshgrid(np.arange(lo[0], hi[0] + step, step),
                                 np.arange(lo[1], hi[1] + step, step))
            rays = np.zeros((gx.size, 6), dtype=np.float32)
            rays[:, 0] = gx.ravel() - self.centre[0]
            rays[:, 1] = gy.ravel() - self.centre[1]
            rays[:, 2] = hi[2] + 1.0 - self.centre[2]
            rays[:, 5] = -1.0
            ans = self.scene.cast_rays(o3d.core.Tensor(rays))
            t = ans["t_hit"].numpy()
            ok = np.isfinite(t)
            ids = ans["primitive_ids"].numpy()[ok].astype(np.int64)
            pts = rays[ok, :3].astype(np.float64) + self.centre
            pts[:, 2] -= t[ok]
            normals = self.face_normals[ids]
            up = normals[:, 2] > 0.05          # grazing walls are not what a sensor sees
            self._view[key] = (pts[up], normals[up])
        return self._view[key]

    def __repr__(self):
        return (f"MeshReference({len(self.faces)} faces, {self.n_patches} patches, "
                f"extent {self.extent:.1f} mm, source={self.mesh.metadata.get('source')!r})")


def _grid_components(valid, z, ok_right, ok_up):
    """Labels (N, M) of 4-connected grid cells joined where ``ok_right`` / ``ok_up`` allow."""
    n, m = valid.shape
    idx = np.arange(n * m).reshape(n, m)
    a = np.concatenate([idx[:, :-1][ok_right], idx[:-1, :][ok_up]])
    b = np.concatenate([idx[:, 1:][ok_right], idx[1:, :][ok_up]])
    g = coo_matrix((np.ones(len(a), bool), (a, b)), shape=(n * m, n * m))
    _, labels = connected_components(g, directed=False)
    return labels.reshape(n, m)


class ScanReference:
    """A golden part's scan (or cloud) as the nominal surface, queried locally.

    Parameters
    ----------
    ref : ScanPoints
        The golden scan in its own frame (which is the reference frame).
    keep : (K,) bool, optional
        The points that are the part (``--roi`` or the automatic segmentation); the rest
        (fixture, background) is not reference.
    settings : Settings, optional
    """

    kind = "scan"

    def __init__(self, ref, keep=None, settings=DEFAULT):
        import open3d as o3d

        keep = np.ones(len(ref), bool) if keep is None else np.asarray(keep, bool)
        if keep.sum() < 100:
            raise DataError(ref.source, f"only {int(keep.sum())} reference points in the region "
                                        "of interest; check --roi")
        self.source = ref.source
        self.settings = settings
        self.pitch = ref.pitch
        self.sigma = noise_sigma(ref)
        self.points = ref.points[keep]
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(self.points))
        pc.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(max(3 * settings.reference_knn, 16)))
        normals = np.asarray(pc.normals)
        # a golden scan looks down its own z axis: outward is towards the sensor
        self.normals = np.where(normals[:, 2:3] < 0, -normals, normals)
        self.tree = cKDTree(self.points)
        self.patch = self._patches(ref, keep)
        self.n_patches = int(self.patch.max()) + 1
        self.bounds = np.array([self.points.min(0), self.points.max(0)])

    def _patches(self, ref, keep):
        """Patches: grid neighbours of similar normal and height (a radius graph for clouds)."""
        cos_max = np.cos(np.radians(self.settings.patch_angle_deg))
        jump = 3.0 * self.pitch
        if ref.grid:
            n, m = ref.shape
            gi = np.full((n, m), -1, dtype=np.int64)
            gi[ref.row[keep], ref.col[keep]] = np.arange(len(self.points))
            valid = gi >= 0
            nz = np.zeros((n, m, 3))
            nz[valid] = self.normals[gi[valid]]
            zz = np.full((n, m), np.nan)
            zz[valid] = self.points[gi[valid], 2]

            def ok(sl_a, sl_b):
                both = valid[sl_a] & valid[sl_b]
                dot = np.einsum("ijk,ijk->ij", nz[sl_a], nz[sl_b])
                return both & (dot > cos_max) & (np.abs(zz[sl_a] - zz[sl_b]) < jump)

            lab = _grid_components(valid, zz, ok((slice(None), slice(0, -1)),
                                                 (slice(None), slice(1, None))),
                                   ok((slice(0, -1), slice(None)), (slice(1, None), slice(None))))
            labels = lab[ref.row[keep], ref.col[keep]]
        else:
            pairs = self.tree.query_pairs(jump, output_type="ndarray")
            dot = np.einsum("ij,ij->i", self.normals[pairs[:, 0]], self.normals[pairs[:, 1]])
            pairs = pairs[dot > cos_max]
            k = len(self.points)
            g = coo_matrix((np.ones(len(pairs), bool), (pairs[:, 0], pairs[:, 1])), shape=(k, k))
            _, labels = connected_components(g, directed=False)
        _, labels = np.unique(labels, return_inverse=True)
        return labels.astype(np.int64)

    @property
    def extent(self):
        return float(np.linalg.norm(self.bounds[1] - self.bounds[0]))

    def closest(self, points, limit=None):
        """:class:`Closest` of ``points (K, 3)``: the local plane of the k nearest points
        (``limit`` as for :meth:`MeshReference.closest`)."""
        p = np.asarray(points, dtype=np.float64)
        if limit is not None:
            d, _ = self.tree.query(p, k=1, distance_upper_bound=limit, workers=_WORKERS)
            near = np.isfinite(d)
            return _scatter_closest(self.closest(p[near]), near)
        k = self.settings.reference_knn
        dist, idx = self.tree.query(p, k=k, workers=_WORKERS)
        nearest = idx[:, 0]
        normal = self.normals[nearest]
        centre = self.points[idx].mean(axis=1)
        plane = np.einsum("ij,ij->i", p - centre, normal)
        foot = p - plane[:, None] * normal
        lateral = np.linalg.norm(self.points[nearest] - foot, axis=1)
        support = lateral <= self.settings.support_pitch * self.pitch
        return Closest(foot, normal, dist[:, 0], plane, plane, self.patch[nearest], support)

    def view_points(self, step):
        """The reference points (all of them are seen from above) and their normals."""
        return self.points, self.normals

    def __repr__(self):
        return (f"ScanReference({len(self.points)} points, {self.n_patches} patches, "
                f"extent {self.extent:.1f} mm, source={self.source!r})")


def load_reference(path, units=None, scan_axis="y", bin_width=None, roi=None, settings=DEFAULT):
    """A :class:`MeshReference` (mesh files) or :class:`ScanReference` (scan and cloud files).

    Parameters
    ----------
    path : str or os.PathLike
        STL, OBJ, OFF, STEP (through cascadio, in the units the file declares), or any scan
        or cloud :func:`deburr_lab.io.read_scan` reads. A ``.ply`` with faces is a mesh, one
        without is a cloud.
    units : str, optional
        Units of the file (meshes: ``mm``, ``inch``, ``m``, ``um``; scans: as ``--units``).
    roi : (4,) float, optional
        ``xmin, xmax, ymin, ymax`` in the reference's frame (golden scans: the part to judge).
    """
    from pathlib import Path

    from deburr_lab.inspect.scanpoints import read_scan_points
    from deburr_lab.inspect.segment import roi_mask, segment_part

    p = Path(path)
    if not p.exists():
        raise DataError(path, "no such file")
    suffix = p.suffix.lower()
    if suffix in MESH_SUFFIXES or (suffix == ".ply" and _ply_has_faces(p)):
        return MeshReference(load_mesh(p, units=units), settings=settings)
    ref = read_scan_points(p, units=units, scan_axis=scan_axis, bin_width=bin_width)
    keep = roi_mask(ref.points, roi) if roi is not None else segment_part(ref, settings)
    return ScanReference(ref, keep, settings=settings)


def _ply_has_faces(path):
    """True when a PLY header declares a non-empty face element."""
    with open(path, "rb") as fh:
        head = fh.read(4096)
    for line in head.split(b"\n"):
        parts = line.split()
        if len(parts) == 3 and parts[0] == b"element" and parts[1] == b"face":
            return int(parts[2]) > 0
        if line.strip() == b"end_header":
            break
    return False
