"""Compiled arithmetic of :func:`deburr_lab.fit.corner.fit_corner` (numba, cached on disk).

Private to :mod:`deburr_lab.fit.corner`. The line fits run in the RANSAC kernel, called from
Python (its own cache stays the only compiled copy of it); around them these kernels do every
pass over the points, on a few packed arrays with named slots instead of long argument lists:

- ``F`` (F_ROWS, cap) float64: the points' columns (``F_X``, ``F_Z``) and scratch (``F_D``);
- ``B`` (B_ROWS, cap) bool: masks over all points - face A (``B_IN1``), the points still in play
  (``B_POOL``), the two sides of face A (``B_LEFT``, ``B_RIGHT``), a candidate face
  (``B_CAND``), the final faces (``B_M1``, ``B_M2``) and scratch;
- ``L`` (L_SIZE,) float64: the two lines ``a x + b z = r`` (``L_A1`` .. ``L_R2``, unit normals);
- ``S`` (S_SIZE,) float64: the scalars in and out (threshold, spans, vertex, rays, gaps,
  covariance; ``S_*``).

What each kernel computes, in the order :func:`fit_corner` calls them:

- :func:`load`: the columns, and the diagonal of the points' bounding box (default max_gap);
- :func:`span_of`: the 2-98 % x-span of a mask's points (every ``max(1, k // 256)``-th of them);
- :func:`top_points`: the top test's points - off the candidate, in the pool, inside its
  x-span, more than the threshold above it - gathered for a line fit;
- :func:`top_shared`: bins of the candidate's span where both it and the line above it have
  points (the top test's verdict);
- :func:`sides`: the points in play off face A, left and right of its x-span (two masks);
- :func:`gather` / :func:`scatter`: a mask's points into a contiguous (m, 2) array with their
  rows, and a fit's inliers on those rows back into a mask over all points;
- :func:`vertex_test`: the vertex of the two lines, each face's ray from it (direction, the
  share of its points on that side, the nearest point's distance);
- :func:`refine`: joint refinement - each point to the nearer ray within the threshold (one
  pass that also sums each face's moments), both faces refitted by total least squares from
  those moments, while the two-ray MSAC cost drops - then the final faces' masks and the vertex
  covariance.

The arithmetic is the oracle's (``tests/oracles/corner_reference.py``) operation by operation
on the same rows; sums of squares (total least squares, covariance) run sequentially, the
refinement's from one-pass moments about the vertex, instead of numpy's pairwise order after a
centring pass (~1e-15 relative). An int ``rng``'s draws come from :func:`deburr_lab.seeds.raw_draws`
(numpy's SeedSequence and PCG64), bit for bit.
"""
import math

import numpy as np
from numba import njit

_JIT = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")
# Passes whose sums only feed a refit, a cost compared with another one or the covariance may
# be reassociated (vectorised, 4 points per instruction) and use fused multiply-adds; their
# comparisons against the threshold stay exact.
_JIT_SUM = dict(cache=True, nogil=True, fastmath={"reassoc", "nsz", "contract"},
                error_model="numpy")

# Number of points a face's x-span is taken from, and its bounds (the 2 % and 98 % order
# statistics of those).
THIN = 256
SPAN_LO = 0.02
SPAN_HI = 0.98
# models.base.PARALLEL_TOL: |det| of the two unit normals below it: no vertex.
PARALLEL_TOL = 1e-9
BIG = 1e308

# Rows of F.
F_X = 0
F_Z = 1
F_D = 2
F_ROWS = 3
# Rows of B.
B_IN1 = 0
B_POOL = 1
B_LEFT = 2
B_RIGHT = 3
B_CAND = 4
B_M1 = 5
B_M2 = 6
B_TMP = 7
B_ROWS = 8
# Slots of L.
L_A1 = 0
L_B1 = 1
L_R1 = 2
L_A2 = 3
L_B2 = 4
L_R2 = 5
L_SIZE = 6
# Slots of S.
S_THR = 0         # inlier distance (in)
S_LO = 1          # a span (out of top_points: the candidate's)
S_HI = 2
S_COUNT = 3       # points of the spanned mask
S_VX = 4          # vertex
S_VZ = 5
S_U1X = 6         # ray directions (towards each face's points)
S_U1Z = 7
S_U2X = 8
S_U2Z = 9
S_F1 = 10         # share of each face's points on its ray's side
S_F2 = 11
S_G1 = 12         # distance from the vertex to each face's nearest point
S_G2 = 13
S_CXX = 14        # vertex covariance
S_CXZ = 15
S_CZZ = 16
S_KEPT = 17       # refits kept by the joint refinement
S_N1 = 18         # final face sizes
S_N2 = 19
S_N = 20          # points (in; the workspace may be longer)
S_SIZE = 21


@njit(**_JIT)
def load(P, F):
    """The columns of the (N, 2) points into ``F[F_X]``, ``F[F_Z]``; returns the diagonal of
    their bounding box (0 without points)."""
    n = P.shape[0]
    xlo = math.inf
    xhi = -math.inf
    zlo = math.inf
    zhi = -math.inf
    for i in range(n):
        x = P[i, 0]
        z = P[i, 1]
        F[F_X, i] = x
        F[F_Z, i] = z
        xlo = min(xlo, x)
        xhi = max(xhi, x)
        zlo = min(zlo, z)
        zhi = max(zhi, z)
    if n == 0:
        return 0.0
    return math.hypot(xhi - xlo, zhi - zlo)


@njit(**_JIT)
def _span_sorted(t, k):
    """(lo, hi): the SPAN_LO / SPAN_HI order statistics of ``t[:k]`` (sorted here unless it
    already is: a profile in x order thins to sorted values)."""
    if k <= 0:
        return math.nan, math.nan
    ordered = True
    for i in range(1, k):
        ordered &= t[i - 1] <= t[i]
    s = t[:k] if ordered else np.sort(t[:k])
    m = k - 1
    return s[int(SPAN_LO * m)], s[int(math.ceil(SPAN_HI * m))]


@njit(**_JIT)
def span_of(F, B, row, S):
    """The 2-98 % x-span of the points of ``B[row]`` (the first ``S[S_N]``) from every
    ``max(1, k // THIN)``-th of them in order (k their count) into ``S[S_LO]``, ``S[S_HI]``,
    k into ``S[S_COUNT]``."""
    n = int(S[S_N])
    X = F[F_X]
    M = B[row]
    cnt = 0
    for i in range(n):
        cnt += M[i]
    step = max(1, cnt // THIN)
    k = (cnt + step - 1) // step
    t = np.empty(max(k, 1))
    j = 0
    r = 0
    nxt = 0
    for i in range(n):
        if M[i]:
            if r == nxt and j < k:
                t[j] = X[i]
                j += 1
                nxt += step
            r += 1
    lo, hi = _span_sorted(t, j)
    S[S_LO] = lo
    S[S_HI] = hi
    S[S_COUNT] = cnt


@njit(**_JIT)
def top_points(F, B, cand, pool, L, line, S, ABOVE):
    """The top test's points of candidate ``B[cand]`` (line ``line`` of ``L``: 0 face 1, 1
    face 2): those of ``B[pool]`` off the candidate, inside its x-span (:func:`span_of`, left
    in ``S``) and more than ``S[S_THR]`` above it, gathered in order into ``ABOVE``; returns
    their count."""
    span_of(F, B, cand, S)
    n = int(S[S_N])
    lo = S[S_LO]
    hi = S[S_HI]
    thr = S[S_THR]
    a = L[3 * line]
    b = L[3 * line + 1]
    r = L[3 * line + 2]
    X = F[F_X]
    Z = F[F_Z]
    C = B[cand]
    Q = B[pool]
    k = 0
    for i in range(n):
        x = X[i]
        z = Z[i]
        ABOVE[k, 0] = x
        ABOVE[k, 1] = z
        k += Q[i] & (not C[i]) & (x >= lo) & (x <= hi) & (x * a + z * b - r > thr)
    return k


@njit(**_JIT)
def _occupy(occ, x, lo, scale, bins):
    k = math.floor((x - lo) * scale)
    if k >= 0 and k < bins:
        occ[int(k)] = True


@njit(**_JIT)
def top_shared(F, B, cand, S, ABOVE, top_mask, bins):
    """``(shared, occupied)``: of ``bins`` equal bins over the candidate's x-span
    (``S[S_LO]``, ``S[S_HI]``), those holding a point of the candidate ``B[cand]``, and those
    holding one of it and one of the line above it (``ABOVE[top_mask]``)."""
    n = int(S[S_N])
    lo = S[S_LO]
    hi = S[S_HI]
    if not hi > lo:
        return 0, 0
    scale = bins / (hi - lo)
    occ_c = np.zeros(bins, np.bool_)
    occ_t = np.zeros(bins, np.bool_)
    X = F[F_X]
    C = B[cand]
    for i in range(n):
        if C[i]:
            _occupy(occ_c, X[i], lo, scale, bins)
    for j in range(top_mask.shape[0]):
        if top_mask[j]:
            _occupy(occ_t, ABOVE[j, 0], lo, scale, bins)
    shared = 0
    occupied = 0
    for q in range(bins):
        occupied += occ_c[q]
        shared += occ_c[q] & occ_t[q]
    return shared, occupied


@njit(**_JIT)
def sides(F, B, S):
    """``B[B_LEFT]`` / ``B[B_RIGHT]``: the points of ``B[B_POOL]`` off face A (``B[B_IN1]``)
    with x below / above its span ``S[S_LO]``, ``S[S_HI]``; returns their counts."""
    n = int(S[S_N])
    lo = S[S_LO]
    hi = S[S_HI]
    X = F[F_X]
    cl = 0
    cr = 0
    for i in range(n):
        rest = B[B_POOL, i] & (not B[B_IN1, i])
        x = X[i]
        le = rest & (x < lo)
        ri = rest & (x > hi)
        B[B_LEFT, i] = le
        B[B_RIGHT, i] = ri
        cl += le
        cr += ri
    return cl, cr


@njit(**_JIT)
def gather(F, B, row, S, SUB, IDX):
    """The points of ``B[row]`` (the first ``S[S_N]``) in order into ``SUB[:m]`` with their
    rows in ``IDX[:m]``; returns m."""
    n = int(S[S_N])
    X = F[F_X]
    Z = F[F_Z]
    M = B[row]
    m = 0
    for i in range(n):
        SUB[m, 0] = X[i]
        SUB[m, 1] = Z[i]
        IDX[m] = i
        m += M[i]
    return m


@njit(**_JIT)
def scatter(B, row, S, IDX, sub_mask):
    """``B[row]`` (the first ``S[S_N]``) = the rows ``IDX[j]`` where ``sub_mask[j]`` (a fit on
    gathered points)."""
    n = int(S[S_N])
    M = B[row]
    for i in range(n):
        M[i] = False
    for j in range(sub_mask.shape[0]):
        if sub_mask[j]:
            M[IDX[j]] = True


@njit(**_JIT)
def _vertex(a1, b1, r1, a2, b2, r2):
    """``(ok, vx, vz)``: n1 . v = r1, n2 . v = r2 by LU with partial pivoting; ``ok`` False
    when |det| <= PARALLEL_TOL (``models.Line.intersect``)."""
    if abs(a1 * b2 - b1 * a2) <= PARALLEL_TOL:
        return False, 0.0, 0.0
    p00, p01, q0, p10, p11, q1 = a1, b1, r1, a2, b2, r2
    if abs(a2) > abs(a1):
        p00, p01, q0, p10, p11, q1 = a2, b2, r2, a1, b1, r1
    f = p10 / p00
    vz = (q1 - f * q0) / (p11 - f * p01)
    vx = (q0 - p01 * vz) / p00
    return True, vx, vz


@njit(**_JIT)
def _ray(X, Z, M, n, a, b, vx, vz):
    """The ray from ``(vx, vz)`` along the line with unit normal ``(a, b)`` towards most of the
    points of mask ``M``: ``(ux, uz, share on that side, nearest point's distance)``."""
    dx = b
    dz = -a
    cnt = 0
    nonneg = 0
    pos = 0
    neg = 0
    near = BIG
    for i in range(n):
        if M[i]:
            ex = X[i] - vx
            ez = Z[i] - vz
            t = ex * dx + ez * dz
            cnt += 1
            nonneg += t >= 0
            pos += t > 0
            neg += t < 0
            near = min(near, ex * ex + ez * ez)
    side = 1.0 if nonneg * 2 >= cnt else -1.0
    frac = (pos if side > 0 else neg) / max(cnt, 1)
    return side * dx, side * dz, frac, (math.sqrt(near) if cnt else math.inf)


@njit(**_JIT)
def vertex_test(F, B, L, S):
    """The vertex of the lines of ``L`` and the rays of face A (``B[B_IN1]``) and the candidate
    (``B[B_CAND]``) from it into ``S`` (S_VX .. S_G2); returns False when they are parallel."""
    ok, vx, vz = _vertex(L[L_A1], L[L_B1], L[L_R1], L[L_A2], L[L_B2], L[L_R2])
    if not ok:
        return False
    n = int(S[S_N])
    X = F[F_X]
    Z = F[F_Z]
    S[S_VX] = vx
    S[S_VZ] = vz
    S[S_U1X], S[S_U1Z], S[S_F1], S[S_G1] = _ray(X, Z, B[B_IN1], n, L[L_A1], L[L_B1], vx, vz)
    S[S_U2X], S[S_U2Z], S[S_F2], S[S_G2] = _ray(X, Z, B[B_CAND], n, L[L_A2], L[L_B2], vx, vz)
    return True


@njit(**_JIT)
def _canon(a, b, r):
    """``(cos phi, sin phi, rho)`` of ``models.Line(atan2(b, a), r)``: the normal turned so
    that nz >= 0 (+x for a vertical line), as ``line_canonical`` does it."""
    phi = math.atan2(b, a)
    nx = math.cos(phi)
    nz = math.sin(phi)
    if abs(nz) <= 1e-15:
        phi = 0.0
        r = r if nx > 0 else -r
    else:
        if nz < 0:
            phi = phi + math.pi
            r = -r
        phi = math.atan2(math.sin(phi), math.cos(phi))
    return math.cos(phi), math.sin(phi), r


@njit(**_JIT_SUM)
def _assign(X, Z, n, g, L, thr, M1, M2, mom):
    """Each point to the nearer of the two rays from the vertex (``g`` = (vx, vz, u1x, u1z,
    u2x, u2z): vertex and ray directions, lines of ``L``) when within ``thr`` of it, into
    ``M1`` / ``M2`` (ties to ray 1); returns the two-ray MSAC cost ``sum(min(d**2, thr**2))``
    and the two counts. Squared distances (no root): to the line beside a ray, to the vertex
    behind it. ``mom`` (2, 6) receives each face's moments about the vertex (count, sums of
    x, z, x**2, z**2, x z), from which :func:`_tls_moments` refits it without another pass."""
    t2 = thr * thr
    cost = 0.0
    vx = g[0]
    vz = g[1]
    u1x, u1z, u2x, u2z = g[2], g[3], g[4], g[5]
    a1, b1, a2, b2 = L[L_A1], L[L_B1], L[L_A2], L[L_B2]
    n1 = n2 = 0
    x1 = z1 = xx1 = zz1 = xz1 = 0.0
    x2 = z2 = xx2 = zz2 = xz2 = 0.0
    for i in range(n):
        ex = X[i] - vx
        ez = Z[i] - vz
        e2 = ex * ex + ez * ez
        r = ex * a1 + ez * b1
        q1 = r * r if ex * u1x + ez * u1z >= 0.0 else e2
        r = ex * a2 + ez * b2
        q2 = r * r if ex * u2x + ez * u2z >= 0.0 else e2
        d = min(q1, q2)
        inl = d < t2
        f1 = inl & (q1 <= q2)
        f2 = inl & (q2 < q1)
        M1[i] = f1
        M2[i] = f2
        cost += d if inl else t2
        w1 = 1.0 if f1 else 0.0
        w2 = 1.0 if f2 else 0.0
        n1 += f1
        n2 += f2
        x1 += w1 * ex
        z1 += w1 * ez
        xx1 += w1 * (ex * ex)
        zz1 += w1 * (ez * ez)
        xz1 += w1 * (ex * ez)
        x2 += w2 * ex
        z2 += w2 * ez
        xx2 += w2 * (ex * ex)
        zz2 += w2 * (ez * ez)
        xz2 += w2 * (ex * ez)
    mom[0, 0], mom[0, 1], mom[0, 2], mom[0, 3], mom[0, 4], mom[0, 5] = n1, x1, z1, xx1, zz1, xz1
    mom[1, 0], mom[1, 1], mom[1, 2], mom[1, 3], mom[1, 4], mom[1, 5] = n2, x2, z2, xx2, zz2, xz2
    return cost, n1, n2


@njit(**_JIT)
def _tls_moments(mom, k, vx, vz):
    """``(ok, a, b, r, cx, cz)``: the total least squares line of face ``k`` from its moments
    about the vertex ``(vx, vz)`` (:func:`_assign`) - the centroid, the centred second moments,
    the direction of the largest spread at half the angle ``atan2(2 sxz, sxx - szz)`` -
    canonical (:func:`_canon`), and the centroid."""
    cnt = mom[k, 0]
    if cnt < 2:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0
    mx = mom[k, 1] / cnt
    mz = mom[k, 2] / cnt
    sxx = mom[k, 3] - cnt * mx * mx
    szz = mom[k, 4] - cnt * mz * mz
    sxz = mom[k, 5] - cnt * mx * mz
    if not sxx + szz > 0.0:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0
    alpha = 0.5 * math.atan2(2.0 * sxz, sxx - szz)
    a = -math.sin(alpha)
    b = math.cos(alpha)
    cx = vx + mx
    cz = vz + mz
    a, b, r = _canon(a, b, a * cx + b * cz)
    return True, a, b, r, cx, cz


@njit(**_JIT)
def _toward(a, b, cx, cz, vx, vz):
    """Direction of the ray from ``(vx, vz)`` along the line with unit normal ``(a, b)``
    towards the point ``(cx, cz)`` (a face's centroid)."""
    t = (cx - vx) * b + (cz - vz) * -a
    side = 1.0 if t >= 0.0 else -1.0
    return side * b, side * -a


@njit(**_JIT)
def refine(F, B, L, S, rounds):
    """The accepted corner (lines ``L``, vertex and rays in ``S``) refined jointly: the points
    to the nearer ray (:func:`_assign`, one pass that also sums each face's moments), both
    faces refitted from those moments (:func:`_tls_moments`), the new vertex and the rays
    towards each face's centroid kept while the two-ray cost drops, at most ``rounds`` times
    and until the faces' point counts move by at most max(2, 0.2 %); then the final masks in
    ``B[B_M1]``, ``B[B_M2]``, lines in ``L``, vertex, rays and covariance in ``S``. ``rounds``
    0: the masks of the corner as it is."""
    n = int(S[S_N])
    X = F[F_X]
    Z = F[F_Z]
    thr = S[S_THR]
    g = np.empty(6)
    g[0] = S[S_VX]
    g[1] = S[S_VZ]
    g[2] = S[S_U1X]
    g[3] = S[S_U1Z]
    g[4] = S[S_U2X]
    g[5] = S[S_U2Z]
    M1 = B[B_M1]
    M2 = B[B_M2]
    T1 = B[B_TMP]
    T2 = B[B_CAND]
    mom = np.empty((2, 6))
    tmom = np.empty((2, 6))
    cost, c1, c2 = _assign(X, Z, n, g, L, thr, M1, M2, mom)
    cand = np.empty(L_SIZE)
    w = np.empty(6)
    kept = 0
    for _ in range(rounds):
        if c1 < 2 or c2 < 2:
            break
        ok1, cand[L_A1], cand[L_B1], cand[L_R1], cx1, cz1 = _tls_moments(mom, 0, g[0], g[1])
        ok2, cand[L_A2], cand[L_B2], cand[L_R2], cx2, cz2 = _tls_moments(mom, 1, g[0], g[1])
        if not (ok1 and ok2):
            break
        ok, w[0], w[1] = _vertex(cand[L_A1], cand[L_B1], cand[L_R1], cand[L_A2], cand[L_B2],
                                 cand[L_R2])
        if not ok:
            break
        w[2], w[3] = _toward(cand[L_A1], cand[L_B1], cx1, cz1, w[0], w[1])
        w[4], w[5] = _toward(cand[L_A2], cand[L_B2], cx2, cz2, w[0], w[1])
        c, k1, k2 = _assign(X, Z, n, w, cand, thr, T1, T2, tmom)
        if not c < cost:
            break
        settled = abs(k1 - c1) + abs(k2 - c2) <= max(2, (k1 + k2) // 500)
        cost, c1, c2 = c, k1, k2
        for j in range(L_SIZE):
            L[j] = cand[j]
        for j in range(6):
            g[j] = w[j]
        for j in range(2):
            for q in range(6):
                mom[j, q] = tmom[j, q]
        for i in range(n):
            M1[i] = T1[i]
            M2[i] = T2[i]
        kept += 1
        if settled:
            break
    S[S_VX] = g[0]
    S[S_VZ] = g[1]
    S[S_U1X] = g[2]
    S[S_U1Z] = g[3]
    S[S_U2X] = g[4]
    S[S_U2Z] = g[5]
    S[S_KEPT] = kept
    S[S_N1] = c1
    S[S_N2] = c2
    _covariance(X, Z, M1, M2, n, L, S)


@njit(**_JIT_SUM)
def _face_var(X, Z, M, n, a, b, vx, vz):
    """Variance of a TLS face's offset at the vertex: ``s**2 (1/k + u**2 / S_tt)`` with ``s**2``
    the residual variance about the face's centroid (k - 2 dof), ``u`` the vertex's distance
    from the centroid along the face and ``S_tt`` the points' spread along it."""
    cnt = 0
    sx = 0.0
    sz = 0.0
    for i in range(n):
        if M[i]:
            cnt += 1
            sx += X[i]
            sz += Z[i]
    if cnt == 0:
        return math.nan
    cx = sx / cnt
    cz = sz / cnt
    dx = b
    dz = -a
    rr = 0.0
    tt = 0.0
    for i in range(n):
        if M[i]:
            qx = X[i] - cx
            qz = Z[i] - cz
            r = qx * a + qz * b
            t = qx * dx + qz * dz
            rr += r * r
            tt += t * t
    var = rr / max(cnt - 2, 1)
    u = (vx - cx) * dx + (vz - cz) * dz
    return var * (1.0 / cnt + (u * u / tt if tt > 0 else 0.0))


@njit(**_JIT)
def _covariance(X, Z, M1, M2, n, L, S):
    """First-order covariance of the vertex of two TLS faces into ``S[S_CXX..S_CZZ]``: the
    vertex solves n1 . v = r1, n2 . v = r2, so dv = N^-1 (e1, e2) and Cov = var1 g1 g1^T +
    var2 g2 g2^T with g1, g2 the columns of N^-1 and var_k of :func:`_face_var`."""
    vx = S[S_VX]
    vz = S[S_VZ]
    a1, b1, a2, b2 = L[L_A1], L[L_B1], L[L_A2], L[L_B2]
    v1 = _face_var(X, Z, M1, n, a1, b1, vx, vz)
    v2 = _face_var(X, Z, M2, n, a2, b2, vx, vz)
    det = a1 * b2 - b1 * a2
    g1x = b2 / det
    g1z = -a2 / det
    g2x = -b1 / det
    g2z = a1 / det
    S[S_CXX] = v1 * g1x * g1x + v2 * g2x * g2x
    S[S_CXZ] = v1 * g1x * g1z + v2 * g2x * g2z
    S[S_CZZ] = v1 * g1z * g1z + v2 * g2z * g2z
