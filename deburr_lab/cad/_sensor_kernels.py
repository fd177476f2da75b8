"""Compiled per-ray loops of the simulated laser line sensor. Private to :mod:`deburr_lab.sensor`.

open3d casts the rays; these loops build the ray batches and turn first hits into profile
points and dropout reasons, one pass per ray instead of a dozen (N * M, 3) temporaries.
Geometry is in *shifted* part coordinates (the mesh centre subtracted), as the scene is.
"""
import math

import numpy as np
from numba import njit

_JIT = dict(cache=True, nogil=True, fastmath=False)

# Dropout reasons, stored per point in SensorScan.reason.
VALID = 0
MISS = 1        # the ray hits nothing
RANGE = 2       # hit outside the measuring range
STEEP = 3       # laser incidence beyond dropout_angle_deg
VIEW = 4        # camera views the face beyond view_angle_deg (or from behind)
DIM = 5         # returned intensity below min_intensity (specular face reflecting away)
SHADOW = 6      # the camera does not see the lit point
REASONS = ("valid", "miss", "range", "steep", "view", "dim", "shadow")
INVALID_ID = np.uint32(0xFFFFFFFF)   # open3d RaycastingScene.INVALID_ID


@njit(**_JIT)
def laser_rays(o2, d2, axes, shift):
    """Rays ``(N * M, 6)`` float32 of the laser fan ``o2, d2 (M, 2)`` for every pose."""
    n, m = axes.shape[0], o2.shape[0]
    rays = np.empty((n * m, 6), np.float32)
    for i in range(n):
        for j in range(m):
            k = i * m + j
            for c in range(3):
                rays[k, c] = shift[i, c] + o2[j, 0] * axes[i, 0, c] + o2[j, 1] * axes[i, 2, c]
                rays[k, 3 + c] = d2[j, 0] * axes[i, 0, c] + d2[j, 1] * axes[i, 2, c]
    return rays


@njit(**_JIT)
def shade(prim, m, o2, d2, axes, shift, normals, v0, cam, range_half, cos_steep, cos_view_min,
          specular, lobe_sigma, min_intensity, t_near):
    """Profile points of the first hits and why the others drop out.

    ``prim`` is open3d's uint32 primitive id per ray (0xFFFFFFFF on a miss).

    Returns
    -------
    px, pz : (R,) float64
        Hit point in profile coordinates (recomputed in float64 on the hit triangle's plane);
        where nothing is measured, px is where the ray crosses z = 0 and pz is NaN.
    reason : (R,) int8
        VALID for points still to pass the shadow test, else the dropout reason.
    shadow : (K, 6) float32
        Rays from each VALID point towards the camera, scaled so t = 1 is the camera.
    candidates : (K,) int64
        Ray index of each shadow ray.
    """
    r_total = prim.shape[0]
    px = np.empty(r_total)
    pz = np.full(r_total, np.nan)
    reason = np.full(r_total, MISS, np.int8)
    shadow = np.empty((r_total, 6), np.float32)
    candidates = np.empty(r_total, np.int64)
    x_ref = np.empty(m)
    for j in range(m):
        x_ref[j] = o2[j, 0] - d2[j, 0] * o2[j, 1] / d2[j, 1]
    k = 0
    for ray in range(r_total):
        i = ray // m
        j = ray - i * m
        px[ray] = x_ref[j]
        if prim[ray] == INVALID_ID:
            continue
        f = np.int64(prim[ray])
        nx = normals[f, 0] * axes[i, 0, 0] + normals[f, 1] * axes[i, 0, 1] + normals[f, 2] * axes[i, 0, 2]
        ny = normals[f, 0] * axes[i, 1, 0] + normals[f, 1] * axes[i, 1, 1] + normals[f, 2] * axes[i, 1, 2]
        nz = normals[f, 0] * axes[i, 2, 0] + normals[f, 1] * axes[i, 2, 1] + normals[f, 2] * axes[i, 2, 2]
        c = (normals[f, 0] * (v0[f, 0] - shift[i, 0]) + normals[f, 1] * (v0[f, 1] - shift[i, 1])
             + normals[f, 2] * (v0[f, 2] - shift[i, 2]))
        ox, oz, dx, dz = o2[j, 0], o2[j, 1], d2[j, 0], d2[j, 1]
        denom = nx * dx + nz * dz
        if denom == 0.0:
            reason[ray] = STEEP
            continue
        t = (c - nx * ox - nz * oz) / denom
        x = ox + t * dx
        z = oz + t * dz
        if abs(z) > range_half:
            reason[ray] = RANGE
            continue
        cos_in = abs(denom)
        if cos_in < cos_steep:
            reason[ray] = STEEP
            continue
        facing = -1.0 if denom > 0 else 1.0
        vx, vy, vz = cam[0] - x, cam[1], cam[2] - z
        dist = math.sqrt(vx * vx + vy * vy + vz * vz)
        vx, vy, vz = vx / dist, vy / dist, vz / dist
        if (nx * vx + ny * vy + nz * vz) * facing < cos_view_min:
            reason[ray] = VIEW
            continue
        intensity = (1.0 - specular) * cos_in
        if specular > 0.0:
            mx, my, mz = dx - 2 * denom * nx, -2 * denom * ny, dz - 2 * denom * nz
            cosl = min(1.0, max(-1.0, mx * vx + my * vy + mz * vz))
            lobe = math.acos(cosl) / lobe_sigma
            intensity += specular * math.exp(-0.5 * lobe * lobe)
        if intensity < min_intensity:
            reason[ray] = DIM
            continue
        reason[ray] = VALID
        px[ray] = x
        pz[ray] = z
        reach = dist - t_near
        for cc in range(3):
            view = vx * axes[i, 0, cc] + vy * axes[i, 1, cc] + vz * axes[i, 2, cc]
            start = shift[i, cc] + x * axes[i, 0, cc] + z * axes[i, 2, cc] + t_near * view
            shadow[k, cc] = start
            shadow[k, 3 + cc] = view * reach
        candidates[k] = ray
        k += 1
    return px, pz, reason, shadow[:k], candidates[:k]
