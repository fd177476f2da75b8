"""Compiled distance of points to a polyline (numba, cached on disk); imported by
:mod:`deburr_lab.toolpath.geometry` only.

:func:`polyline_distance` gives, for each point, what the numpy form in ``geometry`` computes -
the nearest vertex (the first of equal squared distances, as ``argmin``), then the nearer of its
two segments - with the same arithmetic, so the distances are the same to the bit. On a polyline
whose x never decreases (a graph, a dense nominal contour) the nearest vertex is searched
outwards from the point's x (a vertex ``dx`` away is at least ``dx`` away), so a point costs a
few vertices instead of all of them; on any other polyline every vertex is tried.
"""
import math

from numba import njit

_JIT = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")


@njit(**_JIT)
def _segment_distance(px, pz, ax, az, bx, bz):
    """``point_segment_distance`` of one point: the clipped projection's distance."""
    abx = bx - ax
    abz = bz - az
    denom = max(abx * abx + abz * abz, 1e-300)
    t = ((px - ax) * abx + (pz - az) * abz) / denom
    t = min(max(t, 0.0), 1.0)
    return math.hypot((px - ax) - t * abx, (pz - az) - t * abz)


@njit(**_JIT)
def _nearest_vertex(px, pz, poly, monotone):
    """Index of the first vertex at the smallest squared distance ``dx**2 + dz**2``."""
    n = poly.shape[0]
    if not monotone:
        best = math.inf
        k = 0
        for j in range(n):
            dx = poly[j, 0] - px
            dz = poly[j, 1] - pz
            d2 = dx * dx + dz * dz
            if d2 < best:
                best = d2
                k = j
        return k
    # the first vertex with x >= px, then outwards while a vertex could still be nearer
    lo = 0
    hi = n
    while lo < hi:
        mid = (lo + hi) >> 1
        if poly[mid, 0] < px:
            lo = mid + 1
        else:
            hi = mid
    start = min(lo, n - 1)
    best = math.inf
    k = start
    j = start
    while j < n:                 # rightwards: a later vertex must be strictly nearer
        dx = poly[j, 0] - px
        if dx * dx > best:
            break
        dz = poly[j, 1] - pz
        d2 = dx * dx + dz * dz
        if d2 < best:
            best = d2
            k = j
        j += 1
    j = start - 1
    while j >= 0:                # leftwards: an earlier vertex wins a tie
        dx = poly[j, 0] - px
        if dx * dx > best:
            break
        dz = poly[j, 1] - pz
        d2 = dx * dx + dz * dz
        if d2 <= best:
            best = d2
            k = j
        j -= 1
    return k


@njit(**_JIT)
def polyline_distance(points, poly, out):
    """``out[k]``: distance of ``points[k]`` to the polyline ``poly`` (P >= 2 vertices)."""
    n = poly.shape[0]
    monotone = True
    for j in range(1, n):
        if poly[j, 0] < poly[j - 1, 0]:
            monotone = False
            break
    for k in range(points.shape[0]):
        px = points[k, 0]
        pz = points[k, 1]
        idx = _nearest_vertex(px, pz, poly, monotone)
        lo = min(max(idx - 1, 0), n - 2)
        hi = min(max(idx, 0), n - 2)
        d_lo = _segment_distance(px, pz, poly[lo, 0], poly[lo, 1], poly[lo + 1, 0],
                                 poly[lo + 1, 1])
        d_hi = _segment_distance(px, pz, poly[hi, 0], poly[hi, 1], poly[hi + 1, 0],
                                 poly[hi + 1, 1])
        out[k] = min(d_lo, d_hi)
