"""A simulated laser line profile sensor: ray casting against a mesh (paper Sec. 3, Figs. 4, 9).

The laser fans out in the x-z plane of the sensor's pose; the camera, offset from the laser by
the triangulation baseline, must also see the lit point, so walls shadow what lies behind them
(dropouts). Points lit or seen at grazing angles, or on specular faces that reflect the laser
away from the camera, drop out too; a few points are spikes (multi-path reflections); the
rest get Gaussian noise.

Profile coordinates (``deburr_lab.io`` convention): x across the laser line, z towards the
sensor. The reference plane is z = 0 at ``standoff`` from the sensor window, which sits at
``(0, standoff)``; the measuring range is ``|z| <= range_half``, so a sensor looking down sees
surfaces at ``z <= standoff``. A pose ``(4, 4)`` maps profile coordinates to the part:
``part = pose @ [x, 0, z, 1]``; its y axis is the direction of travel.

Field of view: the field is ``width_near`` wide at the near end of the range and ``width_far``
at the far end, linear in between (a fan whose virtual apex lies behind the window). Each of
the ``n_points`` columns is one ray of the fan, at evenly spaced fan positions.
"""
from __future__ import annotations

import weakref
from dataclasses import asdict, dataclass

import numpy as np

from deburr_lab.cad import _sensor_kernels as K
from deburr_lab.errors import DataError
from deburr_lab.io.scan import Scan

__all__ = ["LaserLineSensor", "LJX8080", "SensorScene", "SensorScan", "scan_mesh",
           "sensor_poses", "make_scene", "DROPOUT_REASONS"]

# Same order as the codes in deburr_lab._sensor_kernels.
DROPOUT_REASONS = ("valid", "miss", "range", "steep", "view", "dim", "shadow")

# Occlusion test: the shadow ray starts this far (mm) off the lit point towards the camera,
# well above float32 round-off on parts < 1 m (~6e-5 mm), and ends just short of the camera
# (fraction of the way; nothing of the part is at the camera).
_SHADOW_T_NEAR = 1e-3
_SHADOW_T_FAR = 1.0 - 1e-6


@dataclass(frozen=True)
class LaserLineSensor:
    """Configuration of a laser line triangulation sensor.

    Attributes
    ----------
    n_points : int
        Points per profile (camera columns).
    standoff : float
        Reference distance, mm, from the window to the middle of the measuring range (z = 0).
    range_half : float
        Half the measuring range, mm: valid points have ``|z| <= range_half``.
    width_near, width_far : float
        Field width, mm, at the near (z = +range_half) and far (z = -range_half) ends.
    noise : float
        Standard deviation of the Gaussian noise on z, mm.
    triangulation_angle_deg : float
        Angle between the laser axis and the camera's line of sight to the reference point.
    camera_offset : (3,) float or None
        Camera centre in profile coordinates ``(x, y, z)``; None puts it in the laser plane at
        ``(standoff * tan(angle), 0, standoff)`` (offset along x by the triangulation baseline).
    dropout_angle_deg : float
        Laser incidence angle (from the surface normal) beyond which too little light returns.
    view_angle_deg : float
        Camera viewing angle (from the surface normal) beyond which the spot is not imaged.
    specular : float
        Share of specular reflection, 0 (matte) to 1 (mirror). The diffuse part scales with the
        cosine of incidence; the specular lobe only reaches the camera when the mirror direction
        is within ``specular_width_deg`` of it.
    specular_width_deg : float
        Width (sigma) of the specular lobe.
    min_intensity : float
        Returned intensity (0..1) below which a point is a dropout.
    spike_rate : float
        Probability that a valid point is a spike.
    spike_height : float
        Spikes are displaced along z by +-U(0.2, 1) * spike_height, mm.
    frequency_hz : float
        Profile rate (for scan timing only).
    name : str
    """

    n_points: int = 3200
    standoff: float = 41.0
    range_half: float = 20.5
    width_near: float = 30.0
    width_far: float = 39.0
    noise: float = 0.002
    triangulation_angle_deg: float = 25.0
    camera_offset: tuple | None = None
    dropout_angle_deg: float = 80.0
    view_angle_deg: float = 85.0
    specular: float = 0.0
    specular_width_deg: float = 8.0
    min_intensity: float = 0.02
    spike_rate: float = 0.0
    spike_height: float = 2.0
    frequency_hz: float = 16000.0
    name: str = "laser line sensor"

    def __post_init__(self):
        checks = [
            (self.n_points >= 2, "n_points must be >= 2"),
            (self.standoff > self.range_half > 0, "need standoff > range_half > 0"),
            (self.width_far >= self.width_near > 0, "need width_far >= width_near > 0"),
            (self.noise >= 0, "noise must be >= 0"),
            (0 <= self.specular <= 1, "specular must lie in [0, 1]"),
            (0 <= self.spike_rate <= 1, "spike_rate must lie in [0, 1]"),
            (0 < self.triangulation_angle_deg < 90, "triangulation angle must lie in (0, 90)"),
        ]
        for ok, message in checks:
            if not ok:
                raise DataError(None, f"LaserLineSensor: {message}")
        if self.camera_offset is not None:
            object.__setattr__(self, "camera_offset", tuple(float(v) for v in self.camera_offset))

    @property
    def near(self):
        """Distance from the window to the near end of the range, mm."""
        return self.standoff - self.range_half

    @property
    def far(self):
        """Distance from the window to the far end of the range, mm."""
        return self.standoff + self.range_half

    def width_at(self, z):
        """Field width, mm, at profile height ``z`` (linear in the distance from the window)."""
        d = self.standoff - np.asarray(z, float)
        return self.width_near + (self.width_far - self.width_near) * (d - self.near) / (self.far - self.near)

    @property
    def camera(self):
        """Camera centre in profile coordinates, ``(3,)`` ``(x, y, z)``."""
        if self.camera_offset is not None:
            return np.asarray(self.camera_offset, float)
        baseline = self.standoff * np.tan(np.radians(self.triangulation_angle_deg))
        return np.array([baseline, 0.0, self.standoff])

    def rays(self):
        """The laser fan in profile coordinates.

        Returns
        -------
        origins : (M, 2) float
            Ray starts on the window line ``z = standoff``, ``(x, z)``.
        directions : (M, 2) float
            Unit directions, pointing down (-z).
        """
        u = np.linspace(-1.0, 1.0, self.n_points)
        slope = (self.width_far - self.width_near) / (self.far - self.near)   # d(width)/d(distance)
        width0 = self.width_near - slope * self.near                           # width at the window
        origins = np.c_[u * width0 / 2.0, np.full(self.n_points, self.standoff)]
        directions = np.c_[u * slope / 2.0, -np.ones(self.n_points)]
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        return origins, directions

    def profile(self, scene, pose, rng=None):
        """One profile of ``scene`` from ``pose``.

        Parameters
        ----------
        scene : SensorScene or trimesh.Trimesh
        pose : (4, 4) float
        rng : {numpy.random.Generator, int}, optional

        Returns
        -------
        x, z : (M,) float
            Profile coordinates, mm; z is NaN at dropouts, where x is the ray's x at z = 0.
        valid : (M,) bool
        """
        x, z, valid, _ = _measure(self, make_scene(scene), np.asarray(pose, float)[None],
                                  np.random.default_rng(rng))
        return x[0], z[0], valid[0]

    def to_dict(self):
        return asdict(self)


# Keyence LJ-X8080 (paper Sec. 3): 3,200 points per profile, measuring range 41 +/- 20.5 mm,
# field 30-39 mm widening with depth, repeatability 0.5 um, 16 kHz. The datasheet
# repeatability is the noise floor on an ideal target; use dataclasses.replace(LJX8080, noise=0.005) for a
# rough cast surface.
LJX8080 = LaserLineSensor(n_points=3200, standoff=41.0, range_half=20.5, width_near=30.0,
                          width_far=39.0, noise=0.0005, frequency_hz=16000.0,
                          name="Keyence LJ-X8080")


class SensorScene:
    """A mesh ready for ray casting (open3d RaycastingScene) with float64 geometry beside it.

    Coordinates are shifted by the mesh centre before the float32 conversion open3d needs, and
    hits are recomputed in float64 on the hit triangle's plane, so heights stay exact to
    ~1e-9 mm instead of float32's ~1e-5 mm.
    """

    def __init__(self, mesh):
        import open3d as o3d

        vertices = np.asarray(mesh.vertices, float)
        faces = np.asarray(mesh.faces, np.int64)
        if len(faces) == 0:
            raise DataError(None, "cannot scan an empty mesh")
        self.centre = vertices.mean(0)
        self.vertices = vertices - self.centre
        self.faces = faces
        a, b, c = (self.vertices[faces[:, k]] for k in range(3))
        normals = np.cross(b - a, c - a)
        self.normals = np.ascontiguousarray(
            normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300))
        self.v0 = np.ascontiguousarray(a)
        self.scene = o3d.t.geometry.RaycastingScene()
        self.scene.add_triangles(o3d.core.Tensor(self.vertices.astype(np.float32)),
                                 o3d.core.Tensor(faces.astype(np.uint32)))

    def first_hits(self, rays):
        """Hit triangle of each ray ``(R, 6)`` float32 in shifted coordinates, uint32
        (``RaycastingScene.INVALID_ID`` on a miss)."""
        import open3d as o3d

        return self.scene.cast_rays(o3d.core.Tensor.from_numpy(rays))["primitive_ids"].numpy()

    def occluded(self, rays):
        """True where a shadow ray ``(K, 6)`` (shifted coordinates, t = 1 at its end) is blocked."""
        import open3d as o3d

        occ = self.scene.test_occlusions(o3d.core.Tensor.from_numpy(np.ascontiguousarray(rays)),
                                         tnear=0.0, tfar=_SHADOW_T_FAR)
        return occ.numpy().astype(bool)


_SCENES = {}   # id(mesh) -> (weakref, content hash, SensorScene); not stored on the mesh


def make_scene(mesh_or_scene):
    """A :class:`SensorScene` for a trimesh (cached while the mesh lives unchanged), or the scene itself."""
    if isinstance(mesh_or_scene, SensorScene):
        return mesh_or_scene
    mesh = mesh_or_scene
    key, fingerprint = id(mesh), hash(mesh)
    entry = _SCENES.get(key)
    if entry is not None and entry[0]() is mesh and entry[1] == fingerprint:
        return entry[2]
    scene = SensorScene(mesh)
    _SCENES[key] = (weakref.ref(mesh, lambda _, k=key: _SCENES.pop(k, None)), fingerprint, scene)
    return scene


def _measure(sensor, scene, poses, rng):
    """Cast every profile of ``poses`` (N, 4, 4) at once.

    One batched open3d call finds the first hits; a compiled pass recomputes each hit in
    float64 on its triangle's plane (in the profile's 2D frame) and applies the range, angle
    and intensity tests; a second batched call checks that the camera sees what is left.

    Returns
    -------
    x, z : (N, M) float
        z is NaN at dropouts, where x is where the ray crosses z = 0.
    valid : (N, M) bool
    reason : (N, M) int8
        Dropout reason per point (``_sensor_kernels.REASONS``).
    """

    n, m = len(poses), sensor.n_points
    o2, d2 = sensor.rays()
    axes = np.ascontiguousarray(poses[:, :3, :3].transpose(0, 2, 1))   # (N, 3, 3) rows ex, ey, ez
    shift = np.ascontiguousarray(poses[:, :3, 3] - scene.centre)        # pose origins, shifted
    prim = scene.first_hits(K.laser_rays(o2, d2, axes, shift))
    px, pz, reason, shadow, cand = K.shade(
        prim, m, o2, d2, axes, shift, scene.normals, scene.v0, sensor.camera,
        sensor.range_half, np.cos(np.radians(sensor.dropout_angle_deg)),
        np.cos(np.radians(sensor.view_angle_deg)), sensor.specular,
        np.radians(sensor.specular_width_deg), sensor.min_intensity, _SHADOW_T_NEAR)
    if len(cand):
        blocked = cand[scene.occluded(shadow)]
        reason[blocked] = K.SHADOW
        px[blocked] = (o2[:, 0] - d2[:, 0] * o2[:, 1] / d2[:, 1])[blocked % m]   # x at z = 0
        pz[blocked] = np.nan
    valid = reason == K.VALID
    x, z = px, pz
    k = int(np.count_nonzero(valid))
    if sensor.noise > 0:
        z[valid] += rng.normal(0.0, sensor.noise, k)
    if sensor.spike_rate > 0:
        spike = rng.random(k) < sensor.spike_rate
        s = int(spike.sum())
        where = np.flatnonzero(valid)[spike]
        z[where] += rng.choice([-1.0, 1.0], s) * rng.uniform(0.2, 1.0, s) * sensor.spike_height
    shape = (n, m)
    return x.reshape(shape), z.reshape(shape), valid.reshape(shape), reason.reshape(shape)


@dataclass(frozen=True, eq=False)
class SensorScan:
    """A simulated scan: the profiles (``deburr_lab.io.Scan``) and the sensor poses.

    Attributes
    ----------
    scan : deburr_lab.io.Scan
        ``x, z, valid`` (N, M); ``y`` the arc length of the pose origins, mm.
    poses : (N, 4, 4) float
        Pose of each profile: ``part = pose @ [x, 0, z, 1]``.
    reason : (N, M) int8
        Why each point is missing: index into :data:`DROPOUT_REASONS` (0 = valid).
    """

    scan: object
    poses: np.ndarray
    reason: np.ndarray = None

    def dropout_counts(self):
        """``{reason: number of points}`` over the whole scan."""
        counts = np.bincount(self.reason.ravel(), minlength=len(DROPOUT_REASONS))
        return {name: int(c) for name, c in zip(DROPOUT_REASONS, counts)}

    def points_3d(self, i=None):
        """Valid points in part coordinates, ``(K, 3)`` (all profiles, or profile ``i``)."""
        rows = range(len(self.poses)) if i is None else [i]
        out = []
        for r in rows:
            v = self.scan.valid[r]
            x, z = self.scan.x[r, v], self.scan.z[r, v]
            T = self.poses[r]
            out.append(T[:3, 3] + x[:, None] * T[:3, 0] + z[:, None] * T[:3, 2])
        return np.concatenate(out) if out else np.empty((0, 3))

    def __repr__(self):
        return f"SensorScan(profiles={len(self.poses)}, points={self.scan.z.shape[1]}, valid={self.scan.valid.mean():.3f})"


def scan_mesh(mesh, poses, sensor=LJX8080, rng=None, y=None, source=None):
    """Move a sensor through ``poses`` over a mesh: one profile per pose, all cast at once.

    Parameters
    ----------
    mesh : trimesh.Trimesh or SensorScene
        Part, mm.
    poses : (N, 4, 4) or (4, 4) float
        Profile frames (see :func:`sensor_poses`).
    sensor : LaserLineSensor
    rng : {numpy.random.Generator, int}, optional
    y : (N,) float, optional
        Position along the scan; default the cumulative distance between pose origins.
    source : str, optional
        Stored as ``scan.source``.

    Returns
    -------
    result : SensorScan
        ``result.scan`` is a :class:`deburr_lab.io.Scan` with ``meta`` holding ``reader``
        ("sensor"), ``units``, ``sensor`` (the configuration dict) and ``poses``.
    """

    poses = np.asarray(poses, float)
    if poses.ndim == 2:
        poses = poses[None]
    if poses.ndim != 3 or poses.shape[1:] != (4, 4) or len(poses) == 0:
        raise DataError(None, f"poses must be (N >= 1, 4, 4), got {poses.shape}")
    rot = poses[:, :3, :3]
    if not np.allclose(np.einsum("nji,njk->nik", rot, rot), np.eye(3), atol=1e-6):
        raise DataError(None, "pose rotations must be orthonormal")
    rng = np.random.default_rng(rng)
    x, z, valid, reason = _measure(sensor, make_scene(mesh), poses, rng)
    if y is None:
        y = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1))]
    meta = {"reader": "sensor", "units": "mm", "sensor": sensor.to_dict(), "poses": poses.copy()}
    scan = Scan(x, z, valid, y=np.asarray(y, float), ids=np.arange(len(poses)),
                counts=np.full(len(poses), sensor.n_points), source=source, meta=meta)
    return SensorScan(scan, poses.copy(), reason)


def sensor_poses(frames, standoff=41.0, sensor=LJX8080, lead=0.0):
    """Profile frames that put the sensor above each section, on its local +z side.

    Parameters
    ----------
    frames : (F, 4, 4) float
        Section frames (:func:`deburr_lab.sections.section_frames`).
    standoff : float
        Distance, mm, from the sensor window to the path point. With the sensor's own
        ``standoff`` the path point sits on the reference plane (z = 0) of the profile.
    sensor : LaserLineSensor
    lead : float
        Shift, mm, along the direction of travel (the laser line ahead of the cutter, Fig. 10).

    Returns
    -------
    poses : (F, 4, 4) float
        Same axes as the frames; origin moved by ``(standoff - sensor.standoff)`` along z
        and ``lead`` along y. The path point is at profile height ``sensor.standoff - standoff``.
    """
    frames = np.asarray(frames, float)
    single = frames.ndim == 2
    frames = frames[None] if single else frames
    poses = frames.copy()
    poses[:, :3, 3] += (standoff - sensor.standoff) * frames[:, :3, 2] + lead * frames[:, :3, 1]
    return poses[0] if single else poses
