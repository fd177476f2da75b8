"""Compiled guard arithmetic of :func:`deburr_lab.corner.fit_corner` (numba, cached on disk).

Private to :mod:`deburr_lab.corner`. The line fits themselves run in
:func:`deburr_lab._ransac_kernels.run`, called from Python (so that its own cache stays the only
compiled copy of it); around them, one call after the first face and one per candidate:

- :func:`prepare`: the points' columns, the points off the first face (contiguous, with their
  row numbers) for the second fit, and the first face's 2-98 % x-span;
- :func:`guard`: the rejection tests of a candidate in the reference's order - the x-overlap
  with the first face (ghost), the points above it inside its own x-span (the clutter test's
  precondition: the caller then fits them and calls :func:`decide` unless they are clutter),
  the vertex, the faces' nearest inliers to it (max_gap) and their side counts (a ray) - and for
  the accepted candidate the second face's mask, both masks clipped to their rays and the
  vertex covariance. It returns a status (``ACCEPT``, ``GHOST``, ``CLUTTER_TEST``,
  ``NO_VERTEX``, ``FAR``, ``NOT_A_RAY``) and its numbers in an output vector (``O_*``);
- :func:`drop`: a rejected candidate's inliers leave the remaining points.

The arithmetic follows :func:`deburr_lab.ransac.fit_corner` and its helpers (``_span``,
``_x_overlap``, ``_nearest``, ``_ray_angle``, ``_line_cov_terms``, ``_vertex_cov``) operation by
operation on the same rows, without building sub-arrays (mask passes instead of fancy indexing),
so that every count, mask and comparison is the reference's. Two places differ only by rounding:
the vertex is solved in closed form (LU with partial pivoting, as LAPACK, but without its
reciprocal scaling and fused multiply-adds), and the covariance sums are reassociated (and use
fused multiply-adds) instead of numpy's pairwise / BLAS order (~1e-15 relative). An int ``rng``'s
draws come from :func:`pcg64_draws` (numpy's SeedSequence and PCG64), bit for bit.
"""
import math

import numpy as np
from numba import njit

_JIT = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")
# Sums that only feed the covariance may be reassociated (vectorised) and use fused
# multiply-adds; no pass whose result is compared exactly uses these flags.
_JIT_SUM = dict(cache=True, nogil=True, fastmath={"reassoc", "nsz", "contract"},
                error_model="numpy")

# Number of points a face's x-span is taken from (``ransac._thin``'s k).
THIN = 256
# Bounds of the x-span (``ransac._span``): the 2 % and 98 % order statistics of the thinned x.
SPAN_LO = 0.02
SPAN_HI = 0.98
# ``models.PARALLEL_TOL``: |det| of the two unit normals below it: no vertex.
PARALLEL_TOL = 1e-9
# Squared distance of the points off a face (the nearest-inlier minimum skips them).
BIG = 1e308

# What ``guard`` / ``decide`` found (the reference's rejection reasons, in its order).
ACCEPT = 0        # a corner: masks and covariance written
GHOST = 1         # the candidate's inliers lie within the first face's x-span
CLUTTER_TEST = 2  # enough points above the candidate: the caller fits a line to them, then
                  # calls ``decide`` unless that line makes the candidate clutter
NO_VERTEX = 3     # the lines do not intersect
FAR = 4           # the vertex is more than max_gap from a face's nearest inlier
NOT_A_RAY = 5     # a face's inliers lie on both sides of the vertex

# Layout of the output vector ``out``.
O_OVERLAP = 0     # second-face inliers inside the first face's x-span (count)
O_LO2 = 1         # the second face's x-span
O_HI2 = 2
O_ABOVE = 3       # points above the candidate in its x-span (count; rows in ``above``)
O_VX = 4          # vertex
O_VZ = 5
O_GAP = 6         # distance from the vertex to the farther of the faces' nearest inliers, mm
O_MAX_GAP = 7     # max_gap used (the default computed when asked for)
O_PHI1 = 8        # ray directions (towards each face's points)
O_PHI2 = 9
O_CXX = 10        # vertex covariance
O_CXZ = 11
O_CZZ = 12
O_NEAR2 = 13      # distance from the vertex to the second face's nearest inlier, mm
O_SIDE2 = 14      # the second face's side of the vertex (+1 / -1) and the fraction on it
O_FRAC2 = 15
O_SIZE = 16


@njit(**_JIT)
def _span(t, k):
    """``(lo, hi)`` of ``ransac._span`` from the thinned values ``t[:k]`` (``(nan, nan)``
    without values): the order statistics of their sorted copy; a profile in x order thins to
    sorted values, which need no sort."""
    if k <= 0:
        return math.nan, math.nan
    ordered = True
    for i in range(1, k):
        ordered &= t[i - 1] <= t[i]
    s = t[:k] if ordered else np.sort(t[:k])
    m = k - 1
    return s[int(SPAN_LO * m)], s[int(math.ceil(SPAN_HI * m))]


@njit(**_JIT)
def _thin_len(cnt):
    """``(step, length)`` of ``ransac._thin`` for ``cnt`` values."""
    step = max(1, cnt // THIN)
    return step, (cnt + step - 1) // step


@njit(**_JIT)
def _span_of(A, mask, cnt):
    """``ransac._span`` of ``A[i]`` over the ``cnt`` entries with ``mask`` (in order): the
    inliers of rank 0, step, 2 step, ... (branches: the masks come in long runs, and a pick is
    rare, so both are predicted)."""
    step, k = _thin_len(cnt)
    t = np.empty(k + 1)
    j = 0
    r = 0
    nxt = 0
    for i in range(mask.shape[0]):
        if mask[i]:
            if r == nxt and j < k:
                t[j] = A[i]
                j += 1
                nxt += step
            r += 1
    return _span(t, j)


@njit(**_JIT)
def prepare(P, in1, X, Z, sub, subX, subZ, idx, D):
    """Columns of the points (``X``, ``Z``) and the points off the first face (``~in1``) into
    ``sub[:m]`` (and its columns ``subX``, ``subZ``) with their rows in ``idx[:m]``; ``D`` is
    scratch (as long as ``X``).

    Returns ``(m, n1, lo1, hi1)``: ``n1`` the first face's inliers and ``(lo1, hi1)`` their
    x-span (``ransac._span``: every ``max(1, n1 // THIN)``-th of them in order, here from their
    row numbers)."""
    n = P.shape[0]
    rows = D.view(np.int64)
    r = 0
    m = 0
    for i in range(n):
        # (branches: a face's inliers come in long runs)
        x = P[i, 0]
        z = P[i, 1]
        X[i] = x
        Z[i] = z
        if in1[i]:
            rows[r] = i
            r += 1
        else:
            sub[m, 0] = x
            sub[m, 1] = z
            subX[m] = x
            subZ[m] = z
            idx[m] = i
            m += 1
    step, k = _thin_len(r)
    t = np.empty(max(k, 1))
    for j in range(k):
        t[j] = X[rows[j * step]]
    lo1, hi1 = _span(t, k)
    return m, r, lo1, hi1


@njit(**_JIT)
def _min_bits(D, k):
    """Minimum of the non-negative ``D[:k]`` (``BIG`` when empty) from their bit patterns, which
    order as integers: a vectorised integer reduction instead of a float compare chain. Leaves
    ``D[0]`` holding it."""
    if k == 0:
        return BIG
    Dv = D.view(np.int64)
    b = Dv[0]
    for i in range(k):
        v = Dv[i]
        b = v if v < b else b
    Dv[0] = b
    return D[0]


@njit(**_JIT)
def _ray_result(D, k, nonneg, pos, neg, n_face):
    """``ransac._nearest`` (squared: the minimum of ``D[:k]``, the face's squared distances to
    the vertex, BIG off the face) and ``ransac._ray_angle``'s side and fraction from the counts
    of the face's inliers at ``t >= 0``, ``t > 0`` and ``t < 0`` along its line."""
    best = _min_bits(D, k)
    side = 1.0 if nonneg * 2 >= n_face else -1.0
    cnt = pos if side > 0 else neg
    return best, side, float(cnt) / max(n_face, 1)


@njit(**_JIT)
def _vertex(a1, b1, r1, a2, b2, r2):
    """``(ok, vx, vz)``: n1 . v = r1, n2 . v = r2 by LU with partial pivoting; ``ok`` False when
    |det| <= PARALLEL_TOL (``models.Line.intersect``)."""
    det = a1 * b2 - b1 * a2
    p00, p01, q0, p10, p11, q1 = a1, b1, r1, a2, b2, r2
    if abs(a2) > abs(a1):
        p00, p01, q0, p10, p11, q1 = a2, b2, r2, a1, b1, r1
    f = p10 / p00
    vz = (q1 - f * q0) / (p11 - f * p01)
    vx = (q0 - p01 * vz) / p00
    return abs(det) > PARALLEL_TOL, vx, vz


@njit(**_JIT)
def guard(X, Z, in1, n1, lo1, hi1, a1, b1, r1, subX, subZ, m, mask2, n2, a2, b2, r2, thr,
          min_face, max_overlap, top_fraction, auto_gap, max_gap, ray_fraction, idx, above, D, B,
          out, out1, out2):
    """The rejection tests of a second-face candidate, in the reference's order; returns a
    status (``ACCEPT``, ``GHOST``, ... ) and fills ``out`` (``O_*``).

    ``X``, ``Z`` / ``in1`` / ``n1``: all points (columns) and the first face's inliers, with
    their x-span ``(lo1, hi1)``; ``subX[:m]``, ``subZ[:m]`` the points the candidate was
    fitted on, ``mask2``
    its inliers (``n2``), ``idx`` their rows. Lines ``a x + b z = r`` with the unit normal
    ``(a, b) = (cos phi, sin phi)`` of the models (direction ``(b, -a)``). On ``CLUTTER_TEST``,
    ``above`` holds the points off the candidate, inside its x-span and above it by more than
    ``thr`` (in order). ``D`` (float) and ``B`` (bool) are scratch as long as ``X``. On
    ``ACCEPT``, ``out1`` / ``out2`` are the two faces' masks over all points, clipped to their
    rays. ``auto_gap``: max_gap is the default, ``max(2, 0.2 x-range)``."""
    vok, vx, vz = _vertex(a1, b1, r1, a2, b2, r2)
    if not vok:
        vx = 0.0
        vz = 0.0
    lo2, hi2 = _span_of(subX, mask2, n2)
    out[O_LO2] = lo2
    out[O_HI2] = hi2
    # One pass over the candidate's points: the x-overlap (its inliers inside the first face's
    # x-span), the points above it inside its own x-span, and its nearest inlier to the vertex
    # and side counts along the line (the ray test).
    d2x = b2
    d2z = -a2
    ov = 0
    k = 0
    nonneg = 0
    pos = 0
    neg = 0
    for i in range(m):
        x = subX[i]
        z = subZ[i]
        f = mask2[i]
        ov += f & (x >= lo1) & (x <= hi1)
        res = x * a2 + z * b2 - r2
        k += (not f) & (x >= lo2) & (x <= hi2) & (res > thr)
        ex = x - vx
        ez = z - vz
        d = ex * ex + ez * ez
        D[i] = d if f else BIG
        t = ex * d2x + ez * d2z
        nonneg += f & (t >= 0)
        pos += f & (t > 0)
        neg += f & (t < 0)
    g2, s2, f2 = _ray_result(D, m, nonneg, pos, neg, n2)
    out[O_OVERLAP] = ov
    out[O_ABOVE] = k
    out[O_NEAR2] = math.sqrt(g2)
    out[O_SIDE2] = s2
    out[O_FRAC2] = f2
    if ov / max(n2, 1) > max_overlap:
        return GHOST
    if k >= max(min_face, top_fraction * n2):
        # The clutter test's points.
        j = 0
        for i in range(m):
            x = subX[i]
            z = subZ[i]
            above[j, 0] = x
            above[j, 1] = z
            res = x * a2 + z * b2 - r2
            j += (not mask2[i]) & (x >= lo2) & (x <= hi2) & (res > thr)
        return CLUTTER_TEST
    return decide(X, Z, in1, n1, a1, b1, r1, m, mask2, a2, b2, r2, thr, auto_gap, max_gap,
                  ray_fraction, idx, D, B, out, out1, out2)


@njit(**_JIT)
def decide(X, Z, in1, n1, a1, b1, r1, m, mask2, a2, b2, r2, thr, auto_gap, max_gap,
           ray_fraction, idx, D, B, out, out1, out2):
    """The vertex tests of :func:`guard` (after the clutter test; the second face's numbers
    are in ``out``) and, for a corner, the clipped masks and the vertex covariance."""
    vok, vx, vz = _vertex(a1, b1, r1, a2, b2, r2)
    if not vok:
        return NO_VERTEX
    out[O_VX] = vx
    out[O_VZ] = vz
    d1x = b1
    d1z = -a1
    d2x = b2
    d2z = -a2
    g2 = out[O_NEAR2]
    s2 = out[O_SIDE2]
    f2 = out[O_FRAC2]
    # The second face's mask over all points, and the ray directions: the second face's, and
    # both candidates of the first face's (its side comes out of the same pass).
    n = in1.shape[0]
    for i in range(n):
        out2[i] = False
    for j in range(m):
        if mask2[j]:
            out2[idx[j]] = True
    phi2 = math.atan2(s2 * d2z, s2 * d2x)
    phi1p = math.atan2(d1z, d1x)
    phi1m = math.atan2(-d1z, -d1x)
    u2x = math.cos(phi2)
    u2z = math.sin(phi2)
    upx = math.cos(phi1p)
    upz = math.sin(phi1p)
    umx = math.cos(phi1m)
    umz = math.sin(phi1m)
    lim = -thr
    # One pass over all points: the first face's nearest inlier and side counts, and the ray
    # clipping of both faces (a face is a ray: points near a line's extension beyond the
    # vertex are not on it); exact comparisons only.
    nonneg = 0
    pos = 0
    neg = 0
    for i in range(n):
        f = in1[i]
        ex = X[i] - vx
        ez = Z[i] - vz
        d = ex * ex + ez * ez
        D[i] = d if f else BIG
        t = ex * d1x + ez * d1z
        nonneg += f & (t >= 0)
        pos += f & (t > 0)
        neg += f & (t < 0)
        out1[i] = f & (ex * upx + ez * upz > lim)
        B[i] = f & (ex * umx + ez * umz > lim)
        out2[i] = out2[i] & (ex * u2x + ez * u2z > lim)
    g1, s1, f1 = _ray_result(D, n, nonneg, pos, neg, n1)
    g1 = math.sqrt(g1)
    gap = max(g1, g2)
    out[O_GAP] = gap
    if auto_gap:
        max_gap = 2.0
        if gap > 2.0:  # (the default is at least 2 mm: the x range only when it matters)
            xmin = math.inf
            xmax = -math.inf
            for i in range(n):
                xmin = min(xmin, X[i])
                xmax = max(xmax, X[i])
            max_gap = max(2.0, 0.2 * (xmax - xmin))
    out[O_MAX_GAP] = max_gap
    if gap > max_gap:
        return FAR
    if min(f1, f2) < ray_fraction:
        return NOT_A_RAY
    phi1 = phi1p
    if s1 < 0:
        phi1 = phi1m
        for i in range(n):
            out1[i] = B[i]
    out[O_PHI1] = phi1
    out[O_PHI2] = phi2
    _, _, v1, v2 = _faces_var(X, Z, out1, out2, a1, b1, d1x, d1z, a2, b2, d2x, d2z, vx, vz)
    # Cov = var1 g1 g1^T + var2 g2 g2^T, g1, g2 the columns of N^-1 (ransac._vertex_cov).
    det = a1 * b2 - b1 * a2
    g1x = b2 / det
    g1z = -a2 / det
    g2x = -b1 / det
    g2z = a1 / det
    out[O_CXX] = v1 * g1x * g1x + v2 * g2x * g2x
    out[O_CXZ] = v1 * g1x * g1z + v2 * g2x * g2z
    out[O_CZZ] = v1 * g1z * g1z + v2 * g2z * g2z
    return ACCEPT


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


@njit(**_JIT_SUM)
def _faces_var(X, Z, m1, m2, a1, b1, d1x, d1z, a2, b2, d2x, d2z, vx, vz):
    """``(n1, n2, var(e1), var(e2))`` of the two faces at the vertex (``ransac._line_cov_terms``
    and the variances of ``ransac._vertex_cov``): centroids, then the residual and along-line
    sums about them (two passes, as the reference: no cancellation even for noise-free
    faces), sums reassociated."""
    n = m1.shape[0]
    c1 = 0
    c2 = 0
    sx1 = 0.0
    sz1 = 0.0
    sx2 = 0.0
    sz2 = 0.0
    for i in range(n):
        w1 = 1.0 if m1[i] else 0.0
        w2 = 1.0 if m2[i] else 0.0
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
        w1 = 1.0 if m1[i] else 0.0
        w2 = 1.0 if m2[i] else 0.0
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


# ------------------------------------------------------------------------------ seeds
# numpy's SeedSequence (pool of 4 uint32 words, hashmix / mix) and PCG64 (128-bit LCG, XSL-RR
# output), so that an int ``rng`` gives the raw draws of ``default_rng(rng)`` without building
# the Generator (~8 us, as much as the rest of a corner fit). Checked against numpy in the tests.
_U32 = np.uint64(0xFFFFFFFF)
_S16 = np.uint64(16)
_S32 = np.uint64(32)
_INIT_A = np.uint64(0x43B0D7E5)
_MULT_A = np.uint64(0x931E8875)
_INIT_B = np.uint64(0x8B51F9DD)
_MULT_B = np.uint64(0x58F38DED)
_MIX_L = np.uint64(0xCA01F9DD)
_MIX_R = np.uint64(0x4973F715)
_PCG_MULT_HI = np.uint64(2549297995355413924)
_PCG_MULT_LO = np.uint64(4865540595714422341)


@njit(**_JIT)
def _hashmix(value, hc):
    value = value ^ hc[0]
    hc[0] = (hc[0] * _MULT_A) & _U32
    value = (value * hc[0]) & _U32
    return value ^ (value >> _S16)


@njit(**_JIT)
def _mix(x, y):
    r = (_MIX_L * x - _MIX_R * y) & _U32
    return r ^ (r >> _S16)


@njit(**_JIT)
def _mul64(a, b):
    """Full 128-bit product of two uint64: ``(hi, lo)``."""
    a0 = a & _U32
    a1 = a >> _S32
    b0 = b & _U32
    b1 = b >> _S32
    p00 = a0 * b0
    p01 = a0 * b1
    p10 = a1 * b0
    p11 = a1 * b1
    mid = (p00 >> _S32) + (p01 & _U32) + (p10 & _U32)
    lo = (p00 & _U32) | ((mid & _U32) << _S32)
    hi = p11 + (p01 >> _S32) + (p10 >> _S32) + (mid >> _S32)
    return hi, lo


@njit(**_JIT)
def _pcg_step(s_hi, s_lo, i_hi, i_lo):
    """``state * MULT + inc`` mod 2**128."""
    hi, lo = _mul64(s_lo, _PCG_MULT_LO)
    hi = hi + s_lo * _PCG_MULT_HI + s_hi * _PCG_MULT_LO
    lo2 = lo + i_lo
    carry = np.uint64(1) if lo2 < lo else np.uint64(0)
    return hi + i_hi + carry, lo2


@njit(**_JIT)
def pcg64_draws(w0, w1, n_words, out):
    """``out[:] = default_rng(seed).bit_generator.random_raw(len(out))`` for ``0 <= seed <
    2**64`` given as its 32-bit words ``w0`` (low), ``w1`` and their count (1 or 2)."""
    ent = np.zeros(4, np.uint64)
    ent[0] = w0
    ent[1] = w1
    hc = np.empty(1, np.uint64)
    hc[0] = _INIT_A
    pool = np.empty(4, np.uint64)
    for i in range(4):
        pool[i] = _hashmix(ent[i] if i < n_words else np.uint64(0), hc)
    for s in range(4):
        for d in range(4):
            if s != d:
                pool[d] = _mix(pool[d], _hashmix(pool[s], hc))
    hb = _INIT_B
    st = np.empty(8, np.uint64)
    for i in range(8):
        v = pool[i % 4] ^ hb
        hb = (hb * _MULT_B) & _U32
        v = (v * hb) & _U32
        st[i] = v ^ (v >> _S16)
    v0 = st[0] | (st[1] << _S32)
    v1 = st[2] | (st[3] << _S32)
    v2 = st[4] | (st[5] << _S32)
    v3 = st[6] | (st[7] << _S32)
    # pcg64_set_seed: state (v0, v1), increment ((v2, v3) << 1) | 1; srandom: step, add, step.
    i_hi = (v2 << np.uint64(1)) | (v3 >> np.uint64(63))
    i_lo = (v3 << np.uint64(1)) | np.uint64(1)
    s_hi, s_lo = _pcg_step(np.uint64(0), np.uint64(0), i_hi, i_lo)
    lo = s_lo + v1
    carry = np.uint64(1) if lo < s_lo else np.uint64(0)
    s_hi = s_hi + v0 + carry
    s_lo = lo
    s_hi, s_lo = _pcg_step(s_hi, s_lo, i_hi, i_lo)
    for k in range(out.shape[0]):
        s_hi, s_lo = _pcg_step(s_hi, s_lo, i_hi, i_lo)
        x = s_hi ^ s_lo
        r = s_hi >> np.uint64(58)
        out[k] = (x >> r) | (x << ((np.uint64(64) - r) & np.uint64(63)))
