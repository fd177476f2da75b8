"""Compiled guard arithmetic of :func:`deburr_lab.corner.fit_corner` (numba, cached on disk).

Private to :mod:`deburr_lab.corner`. The line fits themselves run in
:func:`deburr_lab._ransac_kernels.run`, called from Python (so that its own cache stays the only
compiled copy of it); around them, three calls per candidate face:

- :func:`prepare`: after the first face, the points off it (contiguous, with their row numbers)
  for the second fit, the 2-98 % x-span of the first face's inliers and the x range of all points;
- :func:`guard`: everything the rejection rules of one candidate look at, in one call: the
  x-overlap with the first face, the candidate's own x-span, the points above it in that span
  (written out for the clutter fit), the vertex, the nearest inlier of each face to it and the
  side counts of each face's inliers along its line (the ray test);
- :func:`drop` (a rejected candidate: its inliers leave the remaining points) or :func:`finish`
  (the accepted one: the second face's mask, both masks clipped to their rays, and the sums of
  the vertex covariance).

The arithmetic follows :func:`deburr_lab.ransac.fit_corner` and its helpers (``_span``,
``_x_overlap``, ``_nearest``, ``_ray_angle``, ``_line_cov_terms``) operation by operation, on
the same rows in the same order, without building the sub-arrays (mask passes instead of fancy
indexing). Two places differ only by rounding: the vertex is solved in closed form (LU with
partial pivoting, as LAPACK, but without its reciprocal scaling and fused multiply-adds) and the
covariance sums run in sequential instead of numpy's pairwise / BLAS order (~1e-16 relative).
"""
import math

import numpy as np
from numba import njit

_JIT = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")
# Sums that only feed the covariance may be reassociated (vectorised); never contracted to fused
# multiply-adds, and no pass whose result is compared exactly uses these flags.
_JIT_SUM = dict(cache=True, nogil=True, fastmath={"reassoc", "nsz"}, error_model="numpy")

# Number of points a face's x-span is taken from (``ransac._thin``'s k).
THIN = 256
# Bounds of the x-span (``ransac._span``): the 2 % and 98 % order statistics of the thinned x.
SPAN_LO = 0.02
SPAN_HI = 0.98
# ``models.PARALLEL_TOL``: |det| of the two unit normals below it: no vertex.
PARALLEL_TOL = 1e-9
# Squared distance of the points off a face (the nearest-inlier minimum skips them).
BIG = 1e308

# Layout of ``guard``'s output vector.
G_OVERLAP = 0     # second-face inliers inside the first face's x-span (count)
G_LO2 = 1         # the second face's x-span
G_HI2 = 2
G_ABOVE = 3       # points above the candidate in its x-span (count; rows in ``above``)
G_VERTEX_OK = 4   # 1.0 when the lines intersect (|det| > PARALLEL_TOL)
G_VX = 5          # vertex
G_VZ = 6
G_NEAR1 = 7       # squared distance from the vertex to the nearest inlier of face 1 / face 2
G_NEAR2 = 8
G_SIDE1 = 9       # +1 / -1: the side of the vertex (along the line) the face's inliers lie on
G_FRAC1 = 10      # fraction of the face's inliers strictly on that side
G_SIDE2 = 11
G_FRAC2 = 12
G_SIZE = 13



@njit(**_JIT)
def _span(t, k):
    """``(lo, hi)`` of ``ransac._span`` from the thinned values ``t[:k]`` (``(nan, nan)``
    without values)."""
    if k <= 0:
        return math.nan, math.nan
    s = np.sort(t[:k])
    m = k - 1
    return s[int(SPAN_LO * m)], s[int(math.ceil(SPAN_HI * m))]


@njit(**_JIT)
def _thin_len(cnt):
    """``(step, length)`` of ``ransac._thin`` for ``cnt`` values."""
    step = max(1, cnt // THIN)
    return step, (cnt + step - 1) // step


@njit(**_JIT)
def _span_of(X, mask, cnt):
    """``ransac._span`` of ``X[i]`` over the ``cnt`` entries with ``mask`` (in order)."""
    step, k = _thin_len(cnt)
    t = np.empty(max(k, 1))
    j = 0
    r = 0
    for i in range(mask.shape[0]):
        if mask[i]:
            if r == j * step and j < k:
                t[j] = X[i]
                j += 1
            r += 1
    return _span(t, j)


@njit(**_JIT)
def prepare(P, in1, n1, X, Z, sub, subX, subZ, idx):
    """Columns of the points (``X``, ``Z``) and the points off the first face (``~in1``) into
    ``sub[:m]`` (and its columns) with their rows in ``idx[:m]``.

    ``n1`` is the first face's inlier count (the fit's). Returns ``(m, lo1, hi1, xmin, xmax)``:
    ``(lo1, hi1)`` the first face's x-span (``ransac._span``), ``(xmin, xmax)`` the x range of
    all points."""
    n = P.shape[0]
    xmin = math.inf
    xmax = -math.inf
    for i in range(n):
        x = P[i, 0]
        X[i] = x
        Z[i] = P[i, 1]
        xmin = min(xmin, x)
        xmax = max(xmax, x)
    step, k = _thin_len(n1)
    t = np.empty(max(k, 1))
    j = 0
    nxt = 0
    m = 0
    for i in range(n):
        x = X[i]
        z = Z[i]
        sub[m, 0] = x
        sub[m, 1] = z
        subX[m] = x
        subZ[m] = z
        idx[m] = i
        f = in1[i]
        # Thinning: every step-th inlier (rank i - m among the inliers).
        if f and i - m == nxt and j < k:
            t[j] = x
            j += 1
            nxt += step
        m += np.int64(1) - np.int64(f)
    if n - m != n1:  # (not the fit's count: thin again from the mask)
        lo1, hi1 = _span_of(X, in1, n - m)
    else:
        lo1, hi1 = _span(t, j)
    return m, lo1, hi1, xmin, xmax


@njit(**_JIT)
def _ray_counts(X, Z, k, mask, n_face, dx, dz, vx, vz, D):
    """``ransac._nearest`` (squared) and ``ransac._ray_angle``'s side and fraction for the
    entries ``[:k]`` with ``mask`` (exact: comparisons, integer counts and a minimum, taken on
    the bit patterns of the non-negative squared distances, which order as integers)."""
    nonneg = 0
    pos = 0
    neg = 0
    for i in range(k):
        f = mask[i]
        ex = X[i] - vx
        ez = Z[i] - vz
        d = ex * ex + ez * ez
        D[i] = d if f else BIG
        t = ex * dx + ez * dz
        nonneg += f & (t >= 0)
        pos += f & (t > 0)
        neg += f & (t < 0)
    if k == 0:
        return BIG, 1.0, 0.0
    Dv = D.view(np.int64)
    b = Dv[0]
    for i in range(k):
        v = Dv[i]
        b = v if v < b else b
    Dv[0] = b
    best = D[0]
    side = 1.0 if nonneg * 2 >= n_face else -1.0
    cnt = pos if side > 0 else neg
    return best, side, float(cnt) / max(n_face, 1)


@njit(**_JIT)
def guard(X, Z, in1, n1, lo1, hi1, a1, b1, r1, d1x, d1z, sub, subX, subZ, m, mask2, n2, a2, b2,
          r2, d2x, d2z, thr, above, out, D):
    """The rejection tests' numbers for a second-face candidate, into ``out`` (``G_*``).

    ``X``, ``Z`` / ``in1`` / ``n1``: all points and the first face's inliers; ``sub[:m]``
    (columns ``subX``, ``subZ``) the points the candidate was fitted on, ``mask2`` its inliers
    (``n2``). Lines ``a x + b z = r`` (unit normal ``(a, b)`` = ``(cos phi, sin phi)``,
    direction ``d``) as the models give them. ``above`` receives the points off the candidate,
    inside its x-span and above it by more than ``thr`` (the clutter test's points, in order);
    ``D`` is scratch (as long as ``X``)."""
    # x-overlap: candidate inliers inside the first face's x-span.
    ov = 0
    for i in range(m):
        x = subX[i]
        ov += mask2[i] & (x >= lo1) & (x <= hi1)
    out[G_OVERLAP] = ov
    lo2, hi2 = _span_of(subX, mask2, n2)
    out[G_LO2] = lo2
    out[G_HI2] = hi2
    # Points above the candidate within its x-span, not on either face.
    k = 0
    for i in range(m):
        x = subX[i]
        z = subZ[i]
        above[k, 0] = x
        above[k, 1] = z
        res = x * a2 + z * b2 - r2
        k += (not mask2[i]) & (x >= lo2) & (x <= hi2) & (res > thr)
    out[G_ABOVE] = k
    # Vertex: n1 . v = r1, n2 . v = r2 (LU with partial pivoting).
    det = a1 * b2 - b1 * a2
    if not abs(det) > PARALLEL_TOL:
        out[G_VERTEX_OK] = 0.0
        for j in range(G_VX, G_SIZE):
            out[j] = math.nan
        return
    out[G_VERTEX_OK] = 1.0
    p00, p01, q0, p10, p11, q1 = a1, b1, r1, a2, b2, r2
    if abs(a2) > abs(a1):
        p00, p01, q0, p10, p11, q1 = a2, b2, r2, a1, b1, r1
    f = p10 / p00
    vz = (q1 - f * q0) / (p11 - f * p01)
    vx = (q0 - p01 * vz) / p00
    out[G_VX] = vx
    out[G_VZ] = vz
    g1, s1, f1 = _ray_counts(X, Z, X.shape[0], in1, n1, d1x, d1z, vx, vz, D)
    g2, s2, f2 = _ray_counts(subX, subZ, m, mask2, n2, d2x, d2z, vx, vz, D)
    out[G_NEAR1] = g1
    out[G_NEAR2] = g2
    out[G_SIDE1] = s1
    out[G_FRAC1] = f1
    out[G_SIDE2] = s2
    out[G_FRAC2] = f2


@njit(**_JIT)
def drop(sub, subX, subZ, idx, m, mask2):
    """Remove a rejected candidate's inliers from the remaining points ``sub[:m]`` (and its
    columns, ``idx[:m]``), in place, order kept; returns the new count."""
    k = 0
    for i in range(m):
        x = subX[i]
        z = subZ[i]
        sub[k, 0] = x
        sub[k, 1] = z
        subX[k] = x
        subZ[k] = z
        idx[k] = idx[i]
        k += np.int64(1) - np.int64(mask2[i])
    return k


@njit(**_JIT)
def _clip(X, Z, in1, idx, m, mask2, vx, vz, u1x, u1z, u2x, u2z, thr, out1, out2):
    """``out2``: the second face's inliers over all points; both faces clipped to their rays
    (exact comparisons, no sums)."""
    n = X.shape[0]
    for i in range(n):
        out2[i] = False
    for j in range(m):
        if mask2[j]:
            out2[idx[j]] = True
    lim = -thr
    for i in range(n):
        rx = X[i] - vx
        rz = Z[i] - vz
        out1[i] = in1[i] & (rx * u1x + rz * u1z > lim)
        out2[i] = out2[i] & (rx * u2x + rz * u2z > lim)


@njit(**_JIT_SUM)
def _faces_var(X, Z, m1, m2, a1, b1, d1x, d1z, a2, b2, d2x, d2z, vx, vz):
    """``(n1, n2, var(e1), var(e2))`` of the two faces at the vertex (``ransac._line_cov_terms``
    and the variances of ``ransac._vertex_cov``), sums reassociated."""
    n = X.shape[0]
    c1 = 0
    c2 = 0
    sx1 = 0.0
    sz1 = 0.0
    sx2 = 0.0
    sz2 = 0.0
    for i in range(n):
        w1 = np.float64(m1[i])
        w2 = np.float64(m2[i])
        c1 += m1[i]
        c2 += m2[i]
        sx1 += w1 * X[i]
        sz1 += w1 * Z[i]
        sx2 += w2 * X[i]
        sz2 += w2 * Z[i]
    cx1 = sx1 / c1
    cz1 = sz1 / c1
    cx2 = sx2 / c2
    cz2 = sz2 / c2
    rr1 = 0.0
    tt1 = 0.0
    rr2 = 0.0
    tt2 = 0.0
    for i in range(n):
        w1 = np.float64(m1[i])
        w2 = np.float64(m2[i])
        qx = X[i] - cx1
        qz = Z[i] - cz1
        r = qx * a1 + qz * b1
        t = qx * d1x + qz * d1z
        rr1 += w1 * (r * r)
        tt1 += w1 * (t * t)
        qx = X[i] - cx2
        qz = Z[i] - cz2
        r = qx * a2 + qz * b2
        t = qx * d2x + qz * d2z
        rr2 += w2 * (r * r)
        tt2 += w2 * (t * t)
    u1 = (vx - cx1) * d1x + (vz - cz1) * d1z
    u2 = (vx - cx2) * d2x + (vz - cz2) * d2z
    v1 = rr1 / max(c1 - 2, 1) * (1.0 / c1 + (u1 * u1 / tt1 if tt1 > 0 else 0.0))
    v2 = rr2 / max(c2 - 2, 1) * (1.0 / c2 + (u2 * u2 / tt2 if tt2 > 0 else 0.0))
    return c1, c2, v1, v2


@njit(**_JIT)
def finish(X, Z, in1, idx, m, mask2, vx, vz, u1x, u1z, u2x, u2z, thr, a1, b1, d1x, d1z, a2, b2,
           d2x, d2z, out1, out2):
    """The accepted candidate: ``out2`` its inliers over all points, both faces clipped to
    their rays (``out1`` = ``in1`` and ``out2`` keep the points whose offset from the vertex
    along the ray direction ``u`` exceeds ``-thr``); returns ``(n1, n2, var_e1, var_e2)`` of
    the clipped faces (``ransac._vertex_cov``)."""
    _clip(X, Z, in1, idx, m, mask2, vx, vz, u1x, u1z, u2x, u2z, thr, out1, out2)
    return _faces_var(X, Z, out1, out2, a1, b1, d1x, d1z, a2, b2, d2x, d2z, vx, vz)
