"""Scan-to-reference registration: coarse without a hint, then robust fine ICP.

Coarse (:func:`coarse`): both clouds on a voxel grid of a few thousand points, FPFH features
(open3d, Rusu et al. 2009), nearest features as correspondences, and a seeded RANSAC over
3-correspondence samples (numpy: open3d's own RANSAC is multi-threaded and not repeatable,
and the outputs must be byte-stable). Hypotheses tilting the sensor axis beyond
``max_tilt_deg`` are dropped. The best pose is then tried again turned about the sensor axis in
``yaw_candidates`` steps; each candidate is refined and scored, which both rescues a wrong
basin and detects symmetric parts (two distinct poses that fit equally well: an error).

Fine (:func:`refine`): point-to-plane Gauss-Newton with Tukey's biweight (Zhang 1994;
open3d's ``TukeyLoss``), stage by stage with more points and a narrower kernel; points
beyond the kernel (burrs taller than it, fixture, table) get no weight, so they do not pull.
Residuals come from the reference's exact closest points (a mesh) or local planes (a golden
scan), see :mod:`deburr_lab.inspect.reference`.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from deburr_lab.errors import DeburrLabError
from deburr_lab.inspect.settings import DEFAULT
from deburr_lab.inspect.settings import KDTREE_WORKERS as _WORKERS

__all__ = ["Registration", "RegistrationError", "register", "coarse", "refine", "voxel_down",
           "apply", "pose_error", "noise_sigma"]


class RegistrationError(DeburrLabError):
    """The registration does not hold (low fitness, RMSE far above the noise, ambiguous)."""

    def __init__(self, path, message):
        self.path = None if path is None else str(path)
        self.message = message
        super().__init__(f"{self.path}: {message}" if self.path else message)


@dataclass
class Registration:
    """A registration and the numbers that say whether it holds.

    Attributes
    ----------
    transform : (4, 4) float
        Maps scan coordinates into the reference frame.
    rmse_mm : float
        RMS point-to-plane residual of the points inside the final Tukey kernel.
    sigma_mm : float
        Noise sigma the RMSE is compared with.
    method : str
    converged : bool
    candidates : list of dict
        Coarse candidates after refinement: ``yaw_deg`` offset, ``score``, distinct or not.
    ambiguity : float
        Share of the scan the best distinct rival pose explains over the winner's (1.0:
        ambiguous), see :func:`_duel`.
    fitness, fitness_part, overlap, inliers : float
        Filled in by :func:`deburr_lab.inspect.pipeline.inspect` once all points are judged.
    """

    transform: np.ndarray
    rmse_mm: float
    sigma_mm: float
    method: str
    converged: bool
    candidates: list = field(default_factory=list)
    ambiguity: float = 0.0
    fitness: float = float("nan")
    fitness_part: float = float("nan")
    overlap: float = float("nan")
    inliers: float = float("nan")


def apply(T, points):
    """``points (K, 3)`` mapped by the 4x4 ``T``."""
    return points @ T[:3, :3].T + T[:3, 3]


def pose_error(T, T_true, at=None):
    """``(degrees, mm)`` between two poses: the rotation angle of ``T_true^-1 T`` and the
    distance between the images of ``at`` (default the origin)."""
    D = np.linalg.inv(T_true) @ T
    ang = np.degrees(np.arccos(np.clip((np.trace(D[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)))
    at = np.zeros(3) if at is None else np.asarray(at, float)
    return float(ang), float(np.linalg.norm(apply(T, at[None]) - apply(T_true, at[None])))


def noise_sigma(scan_points):
    """Noise sigma of a scan (mm) from second differences along its profiles.

    A trimmed RMS (the 90 % smallest ``|d2|``, scaled back for a Gaussian, divided by sqrt(6))
    rather than a MAD: quantised heights (SICK: 0.02 mm steps) give a MAD of 0 on flat faces.
    """
    sp = scan_points
    if sp.grid:
        order = np.lexsort((sp.col, sp.row))
        r, c, z = sp.row[order], sp.col[order], sp.points[order, 2]
        ok = (r[2:] == r[:-2]) & (c[2:] - c[:-2] <= 3)
        d2 = (z[:-2] - 2.0 * z[1:-1] + z[2:])[ok]
    else:
        tree = cKDTree(sp.points[:, :2])
        _, idx = tree.query(sp.points[::7, :2], k=3)
        z = sp.points[:, 2]
        d2 = z[idx[:, 1]] - 2.0 * z[idx[:, 0]] + z[idx[:, 2]]
    a = np.abs(d2[np.isfinite(d2)])
    if a.size < 10:
        return DEFAULT.sigma_floor
    cut = np.quantile(a, 0.9)
    rms = np.sqrt(np.mean(a[a <= cut] ** 2)) * 1.267   # E[x^2 | |x| < 1.645 s] = 0.623 s^2
    return max(float(rms / np.sqrt(6.0)), DEFAULT.sigma_floor)


def voxel_down(points, voxel, normals=None):
    """Centroids of the points in each occupied voxel (sorted by voxel key: repeatable).

    Returns
    -------
    (V, 3) float, and (V, 3) unit mean normals when ``normals`` is given.
    """
    key = np.floor((points - points.min(0)) / voxel).astype(np.int64)
    k = (key[:, 0] * 1_000_003 + key[:, 1]) * 1_000_003 + key[:, 2]
    _, inv, cnt = np.unique(k, return_inverse=True, return_counts=True)
    out = np.stack([np.bincount(inv, points[:, d]) for d in range(3)], 1) / cnt[:, None]
    if normals is None:
        return out
    nn = np.stack([np.bincount(inv, normals[:, d]) for d in range(3)], 1)
    return out, nn / np.maximum(np.linalg.norm(nn, axis=1, keepdims=True), 1e-12)


def _voxel_for(points, target):
    """A voxel size leaving about ``target`` points of a surface scan."""
    ext = np.ptp(points[:, :2], axis=0)
    area = max(float(ext[0] * ext[1]), 1e-6)
    v = np.sqrt(area / target)
    for _ in range(4):
        n = len(voxel_down(points, v))
        v *= np.sqrt(n / target)
    return float(v)


def _features(points, voxel, settings, normals=None):
    import open3d as o3d

    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    if normals is None:
        pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(
            radius=settings.normal_radius_vox * voxel, max_nn=30))
        n = np.asarray(pc.normals)
        pc.normals = o3d.utility.Vector3dVector(np.where(n[:, 2:3] < 0, -n, n))
    else:
        pc.normals = o3d.utility.Vector3dVector(normals)
    f = o3d.pipelines.registration.compute_fpfh_feature(
        pc, o3d.geometry.KDTreeSearchParamHybrid(radius=settings.feature_radius_vox * voxel,
                                                 max_nn=100))
    return np.asarray(f.data).T.copy()


def _kabsch(a, b):
    """Batched rigid fits ``b ~ R a + t`` for (B, n, 3) arrays -> R (B, 3, 3), t (B, 3)."""
    ca, cb = a.mean(1, keepdims=True), b.mean(1, keepdims=True)
    H = np.einsum("bni,bnj->bij", a - ca, b - cb)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.einsum("bij,bjk->bik", U, Vt)))
    D = np.ones((len(a), 3))
    D[:, 2] = d
    R = np.einsum("bji,bj,bkj->bik", Vt, D, U)
    t = cb[:, 0] - np.einsum("bij,bj->bi", R, ca[:, 0])
    return R, t


def _to_T(R, t):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def coarse(src, ref_points, ref_normals, settings=DEFAULT, rng=None, return_all=False):
    """Coarse pose scan -> reference from FPFH correspondences and RANSAC (no initial guess).

    Parameters
    ----------
    src : (K, 3) float
        Scan points (the part, as far as it is known).
    ref_points, ref_normals : (V, 3) float
        The reference's sensor-side surface (:meth:`view_points`).
    rng : {numpy.random.Generator, int}, optional

    Returns
    -------
    T : (4, 4) float
    voxel : float
        The voxel size used (mm).
    n_inliers : int
        With ``return_all``, ``T`` is a list of up to ``coarse_starts`` distinct poses, best
        first (by geometric fitness).
    """
    rng = np.random.default_rng(rng)
    voxel = _voxel_for(ref_points, settings.coarse_points)
    s = voxel_down(src, voxel)
    r, rn = voxel_down(ref_points, voxel, ref_normals)
    # the same normal estimate on both sides: FPFH compares histograms of normals
    fs, fr = _features(s, voxel, settings), _features(r, voxel, settings)
    _, j = cKDTree(fr).query(fs, k=settings.feature_neighbours, workers=_WORKERS)
    a = np.repeat(s, settings.feature_neighbours, axis=0)
    b = r[j.ravel()]
    n = len(a)
    thr = settings.ransac_inlier_vox * voxel
    cos_tilt = np.cos(np.radians(settings.max_tilt_deg))
    pool_R, pool_t, pool_c = [], [], []
    for _ in range(settings.ransac_batches):
        idx = rng.integers(0, n, size=(settings.ransac_batch, 3))
        A, B = a[idx], b[idx]
        da = np.linalg.norm(A - np.roll(A, 1, axis=1), axis=2)
        db = np.linalg.norm(B - np.roll(B, 1, axis=1), axis=2)
        ok = np.all((np.minimum(da, db) > 0.9 * np.maximum(da, db)) & (da > 2 * voxel), axis=1)
        if not ok.any():
            continue
        R, t = _kabsch(A[ok], B[ok])
        keep = R[:, 2, 2] > cos_tilt
        R, t = R[keep], t[keep]
        if len(R) == 0:
            continue
        moved = np.einsum("hij,nj->hni", R, a) + t[:, None, :]
        count = (np.linalg.norm(moved - b[None], axis=2) < thr).sum(1)
        top = np.argsort(-count, kind="stable")[:settings.ransac_keep]
        pool_R.append(R[top])
        pool_t.append(t[top])
        pool_c.append(count[top])
    if not pool_R:
        return ([np.eye(4)] if return_all else np.eye(4)), voxel, 0
    R, t, count = np.concatenate(pool_R), np.concatenate(pool_t), np.concatenate(pool_c)
    # the hypotheses most correspondences agree with are judged by the geometry itself: the
    # share of scan voxels with reference surface within the inlier distance (open3d's fitness)
    top = np.argsort(-count, kind="stable")[:settings.ransac_verify]
    tree = cKDTree(r)
    fit = np.array([np.mean(tree.query(s @ R[h].T + t[h], k=1, distance_upper_bound=thr,
                                       workers=_WORKERS)[0] < thr) for h in top])
    poses = []
    for h in top[np.argsort(-fit, kind="stable")]:
        Rh, th = R[h], t[h]
        inl = np.linalg.norm(a @ Rh.T + th - b, axis=1) < thr
        if inl.sum() >= 3:
            R2, t2 = _kabsch(a[inl][None], b[inl][None])
            Rh, th = R2[0], t2[0]
        T = _to_T(Rh, th)
        centre = s.mean(0)
        if all(_distinct(T, P, centre, settings) for P, _ in poses):
            poses.append((T, int(count[h])))
        if len(poses) == settings.coarse_starts:
            break
    if not return_all:
        return poses[0][0], voxel, poses[0][1]
    return [P for P, _ in poses], voxel, poses[0][1]


def _tukey(r, k):
    u = np.clip(np.abs(r) / k, 0.0, 1.0)
    return (1.0 - u * u) ** 2


def point_normals(points, k=16):
    """(K, 3) unit normals of scan points (open3d, ``k`` nearest neighbours), towards +z."""
    import open3d as o3d

    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    pc.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(k))
    n = np.asarray(pc.normals)
    return np.where(n[:, 2:3] < 0, -n, n)


def refine(points, reference, T, k, iterations=30, tol=1e-6, normals=None,
           max_normal_deg=DEFAULT.max_normal_deg):
    """Robust point-to-plane ICP from ``T``: Gauss-Newton steps with Tukey weights of width ``k``.

    Parameters
    ----------
    points : (K, 3) float
        Scan points (scan frame).
    reference : MeshReference or ScanReference
    T : (4, 4) float
        Start pose, scan -> reference.
    k : float
        Tukey kernel width, mm: residuals beyond it get no weight.
    normals : (K, 3) float, optional
        The points' own normals: pairs whose normals differ by more than ``max_normal_deg``
        get no weight (a wall the reference lacks next to a face it has).

    Returns
    -------
    T : (4, 4) float
    rmse : float
        Weighted RMS of the plane residuals at the end.
    n_used : int
        Points with weight > 0.
    converged : bool
        A step moved the part by less than ``tol`` (mm, rotation times the reference's extent
        plus translation) or was no shorter than the one before (points trading faces at an
        edge: a limit cycle of microns).
    """
    T = np.array(T, dtype=float)
    converged = False
    rmse, used, last = float("inf"), 0, float("inf")
    for it in range(iterations):
        p = apply(T, points)
        c = reference.closest(p, limit=k)
        # no say for points over a golden scan's shadow gaps: a local plane extrapolated there
        # pulls (from the true pose, 2.7 degrees off in one stage without this)
        w = _tukey(c.distance, k) * c.support
        if normals is not None:
            cos = np.einsum("ij,ij->i", normals @ T[:3, :3].T, c.normal)
            w = w * (cos > np.cos(np.radians(max_normal_deg)))
        used = int(np.count_nonzero(w))
        if used < 6:
            break
        r, nrm = _residuals(p, c, w)
        rmse = float(np.sqrt(np.sum(w * r * r) / np.sum(w)))
        mu = np.average(p, axis=0, weights=w)
        J = np.hstack((np.cross(p - mu, nrm), nrm))
        H = (J * w[:, None]).T @ J
        g = (J * w[:, None]).T @ r
        try:
            x = -np.linalg.solve(H + 1e-12 * np.eye(6), g)
        except np.linalg.LinAlgError:
            break
        step = np.linalg.norm(x[:3]) * max(reference.extent, 1.0) + np.linalg.norm(x[3:])
        if step > k:
            # beyond the kernel the linearisation says nothing: a step along a direction only
            # a few points hold (a plain block's length, its end walls out of the kernel) threw
            # a half-turn twin 65 mm off in one step
            x = x * (k / step)
        D = np.eye(4)
        D[:3, :3] = Rotation.from_rotvec(x[:3]).as_matrix()
        D[:3, 3] = mu + x[3:] - D[:3, :3] @ mu
        T = D @ T
        # a step no shorter than the one before: a limit cycle of points trading faces at an
        # edge (microns, measured), not progress
        if step < tol or (it >= 2 and step > _STALL * last):
            converged = True
            break
        last = step
    return T, rmse, used, converged


def _residuals(p, c, w):
    """Residuals ``(K,)`` and their directions ``(K, 3)`` for one Gauss-Newton step.

    Point-to-plane on the foot's face; but where the foot lies on an edge or a corner (a point
    past a face's border: farther from the foot than from its face's plane) point-to-point along
    ``p - foot``. The face plane there says "no error" for a point that is off the part sideways,
    and those points held the pose back: angle_block.STL, held laterally by its few wall
    points, crept 1 degree -> 0.06 degree in 17 steps of 0.25 mm kernel (bench_inspect pose).
    A golden scan's foot is on its local plane, so there nothing changes.
    """
    plane = np.where(w > 0, c.plane, 0.0)
    d = np.where(w[:, None] > 0, p - c.foot, 0.0)
    dist = np.linalg.norm(d, axis=1)
    edge = dist > np.abs(plane) + _EDGE_TOL
    r = np.where(edge, dist, plane)
    nrm = np.where(edge[:, None], d / np.maximum(dist, 1e-12)[:, None], c.normal)
    return r, nrm


# a Gauss-Newton step at least this fraction of the one before ends an ICP stage
_STALL = 0.9

# mm: a foot this much farther than the face plane is off the face (MeshReference's float32 foot
# points are good to ~1e-5 mm)
_EDGE_TOL = 1e-4


def _sample(n, m, rng):
    return np.sort(rng.choice(n, size=min(n, m), replace=False))


def _score(points, reference, T, k):
    c = reference.closest(apply(T, points), limit=k)
    return float(np.mean(_tukey(c.distance, k) * c.support))


def _yaw_about(T, centre, deg):
    """``T`` preceded by a turn of ``deg`` about the scan's z axis through ``centre``."""
    Rz = _to_T(Rotation.from_euler("z", deg, degrees=True).as_matrix(), np.zeros(3))
    C, Ci = _to_T(np.eye(3), centre), _to_T(np.eye(3), -centre)
    return T @ C @ Rz @ Ci


def _distinct(T1, T2, centre, settings):
    ang, dist = pose_error(T1, T2, centre)
    return ang > settings.distinct_deg or dist > settings.distinct_mm


def register(points, reference, part=None, init="auto", sigma=None, settings=DEFAULT, rng=None):
    """Register scan points to a reference.

    Parameters
    ----------
    points : (K, 3) float
        All valid scan points (scan frame).
    reference : MeshReference or ScanReference
    part : (K,) bool, optional
        The points that are the part (segmentation / ROI): the ones registered.
    init : "auto", "identity" or (4, 4) float
        ``auto``: coarse FPFH + RANSAC first; otherwise the fine stages start from it.
    sigma : float, optional
        Scan noise sigma, mm (default :func:`noise_sigma` is the caller's business).
    rng : {numpy.random.Generator, int}, optional

    Returns
    -------
    Registration
        Its ``fitness``/``overlap`` are filled in by the caller (they need every point).
    """
    rng = np.random.default_rng(rng)
    src = points if part is None else points[part]
    sigma = settings.sigma_floor if sigma is None else float(sigma)
    centre = np.median(src, axis=0)
    # normal test for golden scans only: against an exact mesh it dropped the wall points that
    # hold the part laterally (bench_inspect.py: angle_block 2 degrees off with it)
    src_n = point_normals(src) if reference.kind == "scan" else None
    candidates = []
    if isinstance(init, str) and init == "auto":
        ref_pts, ref_n = reference.view_points(_view_step(reference))
        found, voxel, _ = coarse(src, ref_pts, ref_n, settings, rng, return_all=True)
        T0 = found[0]
        probe = src[_sample(len(src), settings.probe_points, rng)]
        k0 = max(settings.fine_schedule[0][1], 2.0 * voxel)
        starts = [(0.0, T) for T in found] + [(360.0 * j / settings.yaw_candidates,
                                 _yaw_about(T0, centre, 360.0 * j / settings.yaw_candidates))
                                for j in range(1, settings.yaw_candidates)]
        for yaw, T in starts:
            # (no normal test here: candidates start degrees off, where it drops the very
            # points that would pull them in - measured, a wrong candidate then won)
            T, _, _, _ = refine(probe, reference, T, k0, settings.probe_iterations)
            T, _, _, _ = refine(probe, reference, T, settings.fine_schedule[1][1],
                                settings.probe_iterations)
            candidates.append({"yaw_deg": yaw, "T": T})
        kscore = max(settings.fine_schedule[2][1], 6.0 * sigma)
        for c in candidates:
            c["score"] = _score(probe, reference, c["T"], kscore)
        order = sorted(range(len(candidates)), key=lambda i: -candidates[i]["score"])
        best = candidates[order[0]]
        rival = next((candidates[i] for i in order[1:]
                      if _distinct(candidates[i]["T"], best["T"], centre, settings)), None)
        T, ambiguity = _duel(src, src_n, reference, best, rival, centre, sigma, settings, rng)
        method = "fpfh-ransac+tukey-icp"
    else:
        T = np.eye(4) if isinstance(init, str) else np.asarray(init, dtype=float)
        ambiguity = 0.0
        method = "init+tukey-icp"
    converged, rmse = False, float("inf")
    # the last stage's kernel a few noise sigmas wide: a low burr (0.05 mm) inside a wider
    # kernel still pulls the pose by microns along its edge
    final = (settings.fine_schedule[-1][0], settings.final_kernel_sigma * sigma)
    stages = (*settings.fine_schedule, final)
    for i, (n_pts, k) in enumerate(stages):
        k = max(k, 4.0 * sigma)
        pick = _sample(len(src), n_pts, rng)
        tol = settings.final_tol if i == len(stages) - 1 else settings.stage_tol
        T, rmse, _, converged = refine(src[pick], reference, T, k, settings.fine_iterations,
                                       tol=tol, normals=None if src_n is None else src_n[pick],
                                       max_normal_deg=settings.max_normal_deg)
    cand = [{"yaw_deg": round(c["yaw_deg"], 6), "score": round(c["score"], 6),
             "distinct": bool(_distinct(c["T"], T, centre, settings))} for c in candidates]
    return Registration(T, rmse, sigma, method, converged, cand, float(ambiguity))


def _explained(points, reference, T, sigma, settings):
    """Fraction of ``points`` within ``inlier_sigma`` noise sigmas of the reference at ``T``."""
    tol = max(settings.inlier_sigma * sigma, settings.inlier_floor)
    # the limit on the distance to the surface's nearest sample, not to its plane: a golden
    # scan's points are a pitch apart (0.16 mm and more), far beyond the tolerance
    c = reference.closest(apply(T, points), limit=max(tol, settings.duel_schedule[-1][1]))
    return float(np.mean((np.abs(np.nan_to_num(c.plane, nan=np.inf)) <= tol) & c.support))


def _duel(src, src_n, reference, best, rival, centre, sigma, settings, rng):
    """The best coarse candidate against its best distinct rival, both refined further.

    The probes leave candidates a degree or a millimetre off, where a part whose top view is
    symmetric (angle_block.STL: a flat rectangle) scores alike either way round; refined, the
    walls the scan sees tell them apart. Each is refined by ``duel_schedule`` and judged by the
    share of ``duel_points`` scan points it explains (within ``inlier_sigma`` noise sigmas).

    Returns
    -------
    T : (4, 4) float
        The winner's pose.
    ambiguity : float
        Explained share of the loser over the winner's (1: the loser explains the scan as
        well: a symmetric part; 0 without a distinct rival). Measured (bench_inspect poses):
        a plain 60 x 30 x 20 block 0.998, angle_block.STL 0.978, idler_riser 0.66, fandisk 0.09.
    """
    judge = src[_sample(len(src), settings.duel_points, rng)]
    finalists = []
    for c in (best, rival):
        if c is None:
            continue
        T = c["T"]
        for n_pts, k in settings.duel_schedule:
            pick = _sample(len(src), n_pts, rng)
            T, _, _, _ = refine(src[pick], reference, T, max(k, 4.0 * sigma),
                                settings.probe_iterations, tol=settings.stage_tol,
                                normals=None if src_n is None else src_n[pick],
                                max_normal_deg=settings.max_normal_deg)
        c["T"] = T
        c["explained"] = _explained(judge, reference, T, sigma, settings)
        finalists.append(c)
    finalists.sort(key=lambda c: -c["explained"])
    win = finalists[0]
    if len(finalists) < 2 or not _distinct(finalists[1]["T"], win["T"], centre, settings):
        return win["T"], 0.0
    return win["T"], float(finalists[1]["explained"] / max(win["explained"], 1e-12))


def _view_step(reference):
    """Grid step of the reference's top view: ~250,000 rays over its footprint."""
    ext = np.ptp(reference.bounds[:, :2], axis=0)
    return float(max(np.sqrt(ext[0] * ext[1] / 250_000.0), 0.05))
