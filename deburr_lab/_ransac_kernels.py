"""Compiled MSAC/RANSAC loops for the hot model families (line, polynomial, circle).

Private to :mod:`deburr_lab.ransac`; the only module that imports numba, so that importing the
public module stays cheap for the families that run on the numpy path.

``run`` takes and returns models in absolute parameters; inside, everything works in *working
coordinates*: the centre ``(cx, cz)`` is subtracted and, for polynomials, x is scaled to
``u = (x - x0) / s`` with ``u`` in [-1, 1]. Working parameter vectors:

- line (family 0): ``(a, b, c)`` with ``a X + b Z = c`` and ``a**2 + b**2 = 1``.
- polynomial (family 1): ``(c0, ..., cd)`` with ``Z = sum c_k u**k``.
- circle (family 2): ``(xc, zc, r)``.

Distances: line exact; circle exact (``|d - r|``); polynomial the first-order orthogonal distance
``v / sqrt(1 + (dz/dx)**2)`` with ``v`` the vertical residual (error ~ v**2 * curvature, far below
the noise at the thresholds used).

Random numbers come from numba's own Mersenne Twister, seeded from the caller's
``numpy.random.Generator``: same seed, same samples.
"""
import math

import numpy as np
from numba import njit

FAMILY_LINE = 0
FAMILY_POLY = 1
FAMILY_CIRCLE = 2

# Status codes returned by ``run``.
OK = 0
NOT_FINITE = 1

# Largest polynomial degree with an in-kernel minimal solver (sizes the scratch arrays).
MAX_DEGREE = 6
# Degenerate minimal samples: points closer than this (mm), poly sample x closer than this in
# scaled u (1e-9 of the half-width), circle samples whose angle has |sin| below COLLINEAR_SIN
# (radius > ~1e6 x the sample's extent: indistinguishable from a line).
COINCIDENT = 1e-9
COINCIDENT_U = 1e-9
COLLINEAR_SIN = 1e-6
# The final local optimisation (and the one from a previous section's model) starts with a
# refit on the points within WIDE thresholds.
WIDE = 3.0
# Early rejection of a hypothesis after each block of 128 points (see _cost): Hoeffding bound
# exp(-2 * 2.5**2) = 4e-6 of rejecting one that is not worse than the best.
EARLY_SIGMAS = 2.5
# A previous model whose refined inliers are fewer than this fraction of the points does not
# describe the section: the loop then samples globally (a cold start with an incumbent).
MIN_POOL_RATIO = 0.3
# In-loop local optimisation runs only when t_max still exceeds the iterations by this much.
LO_MIN_SAVING = 10

_JIT = dict(cache=True, nogil=True, fastmath=False)
# Scoring passes: sums may be reassociated (so the compiler vectorises them, 4-8 points per
# instruction); still deterministic for a given machine and cache, but not the sequential order.
_JIT_SUM = dict(cache=True, nogil=True, fastmath={"reassoc", "nsz", "contract"})


@njit(**_JIT)
def _solve_inplace(A, b, n):
    """Gaussian elimination with partial pivoting on the leading n x n block; False if singular."""
    for k in range(n):
        p = k
        best = abs(A[k, k])
        for i in range(k + 1, n):
            if abs(A[i, k]) > best:
                best = abs(A[i, k])
                p = i
        if best < 1e-12:
            return False
        if p != k:
            for j in range(n):
                t = A[k, j]
                A[k, j] = A[p, j]
                A[p, j] = t
            t = b[k]
            b[k] = b[p]
            b[p] = t
        for i in range(k + 1, n):
            f = A[i, k] / A[k, k]
            if f != 0.0:
                for j in range(k, n):
                    A[i, j] -= f * A[k, j]
                b[i] -= f * b[k]
    for k in range(n - 1, -1, -1):
        s = b[k]
        for j in range(k + 1, n):
            s -= A[k, j] * b[j]
        b[k] = s / A[k, k]
    return True


@njit(**_JIT)
def _poly_dist(coef, deg, u, z, inv_s):
    """First-order orthogonal distance of (u, z) to z = p(u), with dz/dx = p'(u) * inv_s."""
    p = coef[deg]
    dp = 0.0
    for k in range(deg - 1, -1, -1):
        dp = dp * u + p
        p = p * u + coef[k]
    slope = dp * inv_s
    return (z - p) / math.sqrt(1.0 + slope * slope)


@njit(**_JIT)
def _poly_vg(coef, deg, u, z, inv_s):
    """Vertical residual v and g = 1 + (dz/dx)**2 at u: the orthogonal distance is v / sqrt(g)."""
    p = coef[deg]
    dp = 0.0
    for k in range(deg - 1, -1, -1):
        dp = dp * u + p
        p = p * u + coef[k]
    slope = dp * inv_s
    return z - p, 1.0 + slope * slope


@njit(**_JIT)
def _dist(family, prm, deg, inv_s, u, z):
    if family == FAMILY_LINE:
        return prm[0] * u + prm[1] * z - prm[2]
    if family == FAMILY_POLY:
        return _poly_dist(prm, deg, u, z, inv_s)
    dx = u - prm[0]
    dz = z - prm[1]
    return math.sqrt(dx * dx + dz * dz) - prm[2]


@njit(**_JIT_SUM)
def _line_block(a, b, c, U, Z, i, end, t2, msac):
    """Truncated cost of the line a X + b Z = c over points i..end-1 (no inlier count: the hot loop).

    Eight independent partial sums: without fastmath the compiler may not reorder a float sum,
    and a single accumulator would make every point wait for the previous addition.
    """
    k = i
    if msac:
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        s3 = 0.0
        s4 = 0.0
        s5 = 0.0
        s6 = 0.0
        s7 = 0.0
        while k + 8 <= end:
            d = a * U[k] + b * Z[k] - c
            s0 += min(d * d, t2)
            d = a * U[k + 1] + b * Z[k + 1] - c
            s1 += min(d * d, t2)
            d = a * U[k + 2] + b * Z[k + 2] - c
            s2 += min(d * d, t2)
            d = a * U[k + 3] + b * Z[k + 3] - c
            s3 += min(d * d, t2)
            d = a * U[k + 4] + b * Z[k + 4] - c
            s4 += min(d * d, t2)
            d = a * U[k + 5] + b * Z[k + 5] - c
            s5 += min(d * d, t2)
            d = a * U[k + 6] + b * Z[k + 6] - c
            s6 += min(d * d, t2)
            d = a * U[k + 7] + b * Z[k + 7] - c
            s7 += min(d * d, t2)
            k += 8
        while k < end:
            d = a * U[k] + b * Z[k] - c
            s0 += min(d * d, t2)
            k += 1
        return ((s0 + s1) + (s2 + s3)) + ((s4 + s5) + (s6 + s7))
    out = 0
    while k < end:
        d = a * U[k] + b * Z[k] - c
        out += d * d >= t2
        k += 1
    return float(out)


@njit(**_JIT_SUM)
def _poly_block(coef, deg, inv_s, U, Z, i, end, t2, msac):
    """Truncated cost of z = p(u) over points i..end-1, four points per step.

    Horner is a chain of dependent multiply-adds; interleaving four points gives the CPU four
    independent chains. Inliers need d**2 = v**2 / g < t**2 with g = 1 + (dz/dx)**2: compared
    without dividing, the division only for inliers.
    """
    out_cost = t2 if msac else 1.0
    cost = 0.0
    k = i
    cd = coef[deg]
    while k + 4 <= end:
        u0 = U[k]
        u1 = U[k + 1]
        u2 = U[k + 2]
        u3 = U[k + 3]
        p0 = cd
        p1 = cd
        p2 = cd
        p3 = cd
        q0 = 0.0
        q1 = 0.0
        q2 = 0.0
        q3 = 0.0
        for j in range(deg - 1, -1, -1):
            c = coef[j]
            q0 = q0 * u0 + p0
            q1 = q1 * u1 + p1
            q2 = q2 * u2 + p2
            q3 = q3 * u3 + p3
            p0 = p0 * u0 + c
            p1 = p1 * u1 + c
            p2 = p2 * u2 + c
            p3 = p3 * u3 + c
        for v, q in ((Z[k] - p0, q0), (Z[k + 1] - p1, q1), (Z[k + 2] - p2, q2),
                     (Z[k + 3] - p3, q3)):
            sl = q * inv_s
            g = 1.0 + sl * sl
            v2 = v * v
            if v2 < t2 * g:
                if msac:
                    cost += v2 / g
            else:
                cost += out_cost
        k += 4
    while k < end:
        v, g = _poly_vg(coef, deg, U[k], Z[k], inv_s)
        v2 = v * v
        if v2 < t2 * g:
            if msac:
                cost += v2 / g
        else:
            cost += out_cost
        k += 1
    return cost


@njit(**_JIT_SUM)
def _cost(family, prm, deg, inv_s, U, Z, t2, msac, bail):
    """Truncated cost of a hypothesis; stops early once the cost exceeds ``bail``.

    Returns (cost, complete). MSAC: sum of min(d**2, t**2); RANSAC: the number of outliers.
    Inliers are counted only when a hypothesis becomes the best (:func:`_score_mask`).
    """
    n = U.shape[0]
    cost = 0.0
    blk = 128
    out_cost = t2 if msac else 1.0
    i = 0
    while i < n:
        end = min(i + blk, n)
        if family == FAMILY_LINE:
            cost += _line_block(prm[0], prm[1], prm[2], U, Z, i, end, t2, msac)
        elif family == FAMILY_CIRCLE:
            xc = prm[0]
            zc = prm[1]
            r = prm[2]
            # |rho - r| < t  <=>  lo2 < rho**2 < hi2: the square root only for inliers.
            lo2 = max(r - math.sqrt(t2), 0.0) ** 2
            hi2 = (r + math.sqrt(t2)) ** 2
            for k in range(i, end):
                dx = U[k] - xc
                dz = Z[k] - zc
                rho2 = dx * dx + dz * dz
                if lo2 < rho2 < hi2:
                    if msac:
                        d = math.sqrt(rho2) - r
                        cost += d * d
                else:
                    cost += out_cost
        else:
            cost += _poly_block(prm, deg, inv_s, U, Z, i, end, t2, msac)
        i = end
        # Exact: already worse than the best. Early: the points are in stratified order, so the
        # first i points are a sample of the profile; a hypothesis whose partial cost exceeds
        # the best's share by EARLY_SIGMAS * sqrt(i) * t**2 is worse with probability
        # > 1 - exp(-2 EARLY_SIGMAS**2) (Hoeffding, per-point costs in [0, t**2]).
        if cost > bail or cost > bail * (i / n) + EARLY_SIGMAS * math.sqrt(i) * out_cost:
            return cost, False
    return cost, True


@njit(**_JIT)
def _from_sample(family, U, Z, idx, ns, deg, out, A, rhs):
    """Minimal-sample model into ``out``; False for a degenerate sample."""
    if family == FAMILY_LINE:
        x0 = U[idx[0]]
        z0 = Z[idx[0]]
        dx = U[idx[1]] - x0
        dz = Z[idx[1]] - z0
        L = math.sqrt(dx * dx + dz * dz)
        if L < COINCIDENT:
            return False
        a = -dz / L
        b = dx / L
        out[0] = a
        out[1] = b
        out[2] = a * x0 + b * z0
        return True
    if family == FAMILY_CIRCLE:
        ax = U[idx[0]]
        az = Z[idx[0]]
        bx = U[idx[1]]
        bz = Z[idx[1]]
        cx = U[idx[2]]
        cz = Z[idx[2]]
        D = 2.0 * (ax * (bz - cz) + bx * (cz - az) + cx * (az - bz))
        # D / 2 = |ab| |ac| sin(angle at a): a nearly straight triple is degenerate.
        lab = math.sqrt((bx - ax) ** 2 + (bz - az) ** 2)
        lac = math.sqrt((cx - ax) ** 2 + (cz - az) ** 2)
        if lab < COINCIDENT or lac < COINCIDENT or abs(D) < 2.0 * COLLINEAR_SIN * lab * lac:
            return False
        a2 = ax * ax + az * az
        b2 = bx * bx + bz * bz
        c2 = cx * cx + cz * cz
        xc = (a2 * (bz - cz) + b2 * (cz - az) + c2 * (az - bz)) / D
        zc = (a2 * (cx - bx) + b2 * (ax - cx) + c2 * (bx - ax)) / D
        out[0] = xc
        out[1] = zc
        out[2] = math.sqrt((ax - xc) ** 2 + (az - zc) ** 2)
        return True
    m = deg + 1
    for i in range(m):
        u = U[idx[i]]
        for j in range(i):
            if abs(u - U[idx[j]]) < COINCIDENT_U:
                return False
        v = 1.0
        for j in range(m):
            A[i, j] = v
            v *= u
        rhs[i] = Z[idx[i]]
    if not _solve_inplace(A, rhs, m):
        return False
    for j in range(m):
        out[j] = rhs[j]
    return True


@njit(**_JIT_SUM)
def _poly_sums(U, Z, mask, deg, S, rhs):
    """Power sums ``S[j] = sum u**j`` (j <= 2 deg) and ``rhs[j] = sum z u**j`` (j <= deg) over the
    points of ``mask``; returns their count.

    Scalar accumulators (a sum kept in an array is a load and a store per point) and no branch:
    a point outside the mask enters with weight 0. Powers beyond the degree are computed and
    dropped (cheaper than a data-dependent loop, and |u| <= 1 keeps them finite).
    """
    n = U.shape[0]
    cnt = 0
    s0 = s1 = s2 = s3 = s4 = s5 = s6 = s7 = s8 = s9 = s10 = s11 = s12 = 0.0
    r0 = r1 = r2 = r3 = r4 = r5 = r6 = 0.0
    for k in range(n):
        inl = mask[k]
        cnt += 1 if inl else 0
        w = 1.0 if inl else 0.0
        u = U[k]
        z = Z[k]
        v1 = w * u
        v2 = v1 * u
        v3 = v2 * u
        v4 = v3 * u
        v5 = v4 * u
        v6 = v5 * u
        s0 += w
        s1 += v1
        s2 += v2
        s3 += v3
        s4 += v4
        s5 += v5
        s6 += v6
        r0 += w * z
        r1 += v1 * z
        r2 += v2 * z
        r3 += v3 * z
        r4 += v4 * z
        r5 += v5 * z
        r6 += v6 * z
        if deg > 3:
            v7 = v6 * u
            v8 = v7 * u
            s7 += v7
            s8 += v8
            if deg > 4:
                v9 = v8 * u
                v10 = v9 * u
                v11 = v10 * u
                v12 = v11 * u
                s9 += v9
                s10 += v10
                s11 += v11
                s12 += v12
    S[0] = s0
    S[1] = s1
    S[2] = s2
    S[3] = s3
    S[4] = s4
    S[5] = s5
    S[6] = s6
    S[7] = s7
    S[8] = s8
    S[9] = s9
    S[10] = s10
    S[11] = s11
    S[12] = s12
    rhs[0] = r0
    rhs[1] = r1
    rhs[2] = r2
    rhs[3] = r3
    rhs[4] = r4
    rhs[5] = r5
    rhs[6] = r6
    return cnt


@njit(**_JIT_SUM)
def _refit(family, U, Z, mask, deg, out, A, rhs, polish, S):
    """Least-squares model on the points of ``mask`` into ``out``; False if it cannot be fitted.

    line: total least squares; polynomial: vertical least squares (normal equations from power
    sums, u in [-1, 1]); circle: algebraic (Kasa) fit, then ``polish`` Gauss-Newton steps on the
    geometric distance.
    """
    n = U.shape[0]
    if family == FAMILY_LINE:
        # Total least squares from the inliers' moments (S, filled by _score_mask).
        cnt = S[0]
        if cnt < 2:
            return False
        mx = S[1] / cnt
        mz = S[2] / cnt
        cxx = S[3] / cnt - mx * mx
        czz = S[4] / cnt - mz * mz
        cxz = S[5] / cnt - mx * mz
        theta = 0.5 * math.atan2(2.0 * cxz, cxx - czz)
        a = -math.sin(theta)
        b = math.cos(theta)
        out[0] = a
        out[1] = b
        out[2] = a * mx + b * mz
        return True
    if family == FAMILY_POLY:
        m = deg + 1
        S = np.zeros(2 * MAX_DEGREE + 1)
        cnt = _poly_sums(U, Z, mask, deg, S, rhs)
        if cnt < m:
            return False
        for i in range(m):
            for j in range(m):
                A[i, j] = S[i + j]
        if not _solve_inplace(A, rhs, m):
            return False
        for j in range(m):
            out[j] = rhs[j]
        return True
    for i in range(3):
        rhs[i] = 0.0
        for j in range(3):
            A[i, j] = 0.0
    cnt = 0
    for k in range(n):
        if mask[k]:
            cnt += 1
            x = U[k]
            z = Z[k]
            w = -(x * x + z * z)
            A[0, 0] += x * x
            A[0, 1] += x * z
            A[0, 2] += x
            A[1, 1] += z * z
            A[1, 2] += z
            A[2, 2] += 1.0
            rhs[0] += x * w
            rhs[1] += z * w
            rhs[2] += w
    if cnt < 3:
        return False
    A[1, 0] = A[0, 1]
    A[2, 0] = A[0, 2]
    A[2, 1] = A[1, 2]
    if not _solve_inplace(A, rhs, 3):
        return False
    xc = -0.5 * rhs[0]
    zc = -0.5 * rhs[1]
    r2 = xc * xc + zc * zc - rhs[2]
    if r2 <= 0.0:
        return False
    r = math.sqrt(r2)
    for _ in range(polish):
        for i in range(3):
            rhs[i] = 0.0
            for j in range(3):
                A[i, j] = 0.0
        for k in range(n):
            if not mask[k]:
                continue
            ex = U[k] - xc
            ez = Z[k] - zc
            dd = math.sqrt(ex * ex + ez * ez)
            if dd == 0.0:
                continue
            j0 = -ex / dd
            j1 = -ez / dd
            res = dd - r
            A[0, 0] += j0 * j0
            A[0, 1] += j0 * j1
            A[0, 2] -= j0
            A[1, 1] += j1 * j1
            A[1, 2] -= j1
            A[2, 2] += 1.0
            rhs[0] -= j0 * res
            rhs[1] -= j1 * res
            rhs[2] += res
        A[1, 0] = A[0, 1]
        A[2, 0] = A[0, 2]
        A[2, 1] = A[1, 2]
        if not _solve_inplace(A, rhs, 3):
            break
        xc += rhs[0]
        zc += rhs[1]
        r += rhs[2]
    out[0] = xc
    out[1] = zc
    out[2] = abs(r)
    return True


@njit(**_JIT_SUM)
def _score_mask(family, prm, deg, inv_s, U, Z, t2, msac, mask, S):
    """Full cost of a hypothesis, its inlier count, and its inlier mask written into ``mask``.

    One loop per family (not a per-point dispatch) so that each loop compiles tight. For a line,
    ``S`` (6,) receives the inliers' moments (n, sx, sz, sxx, szz, sxz): the least-squares refit
    then needs no pass of its own.
    """
    n = U.shape[0]
    cost = 0.0
    cnt = 0
    out_cost = t2 if msac else 1.0
    if family == FAMILY_LINE:
        a = prm[0]
        b = prm[1]
        c = prm[2]
        sx = 0.0
        sz = 0.0
        sxx = 0.0
        szz = 0.0
        sxz = 0.0
        # Branch-free: inliers and outliers mix at random, and a mispredicted branch per
        # outlier cost more than the pass itself. Adding w * x with w = 0 leaves a sum unchanged,
        # so the sums are the ones of the branching loop, bit for bit.
        in_cost = 1.0 if msac else 0.0
        for k in range(n):
            x = U[k]
            z = Z[k]
            d = a * x + b * z - c
            e = d * d
            inl = e < t2
            mask[k] = inl
            w = 1.0 if inl else 0.0
            cnt += 1 if inl else 0
            cost += e * in_cost if inl else out_cost
            sx += w * x
            sz += w * z
            sxx += w * (x * x)
            szz += w * (z * z)
            sxz += w * (x * z)
        S[0] = cnt
        S[1] = sx
        S[2] = sz
        S[3] = sxx
        S[4] = szz
        S[5] = sxz
    elif family == FAMILY_CIRCLE:
        xc = prm[0]
        zc = prm[1]
        r = prm[2]
        in_cost = 1.0 if msac else 0.0
        for k in range(n):
            dx = U[k] - xc
            dz = Z[k] - zc
            d = math.sqrt(dx * dx + dz * dz) - r
            d2 = d * d
            inl = d2 < t2
            mask[k] = inl
            cnt += 1 if inl else 0
            cost += d2 * in_cost if inl else out_cost
    else:
        # Four points per step (independent Horner chains), as in _poly_block.
        cd = prm[deg]
        k = 0
        while k < n:
            m = min(4, n - k)
            p0 = cd
            p1 = cd
            p2 = cd
            p3 = cd
            q0 = 0.0
            q1 = 0.0
            q2 = 0.0
            q3 = 0.0
            u0 = U[k]
            u1 = U[k + 1] if m > 1 else 0.0
            u2 = U[k + 2] if m > 2 else 0.0
            u3 = U[k + 3] if m > 3 else 0.0
            for j in range(deg - 1, -1, -1):
                c = prm[j]
                q0 = q0 * u0 + p0
                q1 = q1 * u1 + p1
                q2 = q2 * u2 + p2
                q3 = q3 * u3 + p3
                p0 = p0 * u0 + c
                p1 = p1 * u1 + c
                p2 = p2 * u2 + c
                p3 = p3 * u3 + c
            for jj in range(m):
                if jj == 0:
                    v = Z[k] - p0
                    sl = q0 * inv_s
                elif jj == 1:
                    v = Z[k + 1] - p1
                    sl = q1 * inv_s
                elif jj == 2:
                    v = Z[k + 2] - p2
                    sl = q2 * inv_s
                else:
                    v = Z[k + 3] - p3
                    sl = q3 * inv_s
                g = 1.0 + sl * sl
                v2 = v * v
                inl = v2 < t2 * g
                mask[k + jj] = inl
                if inl:
                    cnt += 1
                    cost += v2 / g if msac else 0.0
                else:
                    cost += out_cost
            k += m
    return cost, cnt


@njit(**_JIT)
def _t_max(log1mp, ratio, ns, cap):
    """ceil(log(1-P) / log(1-r**n)), clipped to [1, cap]; log1mp = log(1-P) (-inf for P = 1)."""
    if ratio >= 1.0:
        return 1
    if ratio <= 0.0:
        return cap
    pn = ratio ** ns
    den = math.log1p(-pn)
    if den == 0.0:
        return cap
    t = log1mp / den
    if not t < cap:  # also catches inf and nan
        return cap
    return max(1, int(math.ceil(t)))


@njit(**_JIT)
def _draw(n_pool, pool, ns, idx, spread, order, stride, q, rem):
    """Draw ns distinct indices; ``spread`` keeps them apart along x (index gap >= pool/(3 ns))."""
    min_gap = n_pool // (3 * ns) if spread else 0
    for attempt in range(64):
        ok = True
        for i in range(ns):
            j = np.random.randint(0, n_pool)
            for k in range(i):
                if idx[k] == j or (min_gap > 0 and abs(idx[k] - j) < min_gap):
                    ok = False
                    break
            if not ok:
                break
            idx[i] = j
        if ok:
            break
    if not ok:
        # Crowded pool: fall back to distinct indices without the gap rule.
        i = 0
        while i < ns:
            j = np.random.randint(0, n_pool)
            dup = False
            for k in range(i):
                if idx[k] == j:
                    dup = True
            if not dup:
                idx[i] = j
                i += 1
    for i in range(ns):
        p = idx[i]
        if pool.shape[0] > 0:
            p = pool[p]  # pool entries are already working positions
        else:
            if order.shape[0] > 0:
                p = order[p]
            p = _position(p, stride, q, rem)
        idx[i] = p


@njit(**_JIT)
def _position(i, stride, q, rem):
    """Working position of input point i in the stratified order (see ``run``)."""
    r = i % stride
    return r * q + min(r, rem) + i // stride


@njit(**_JIT)
def _local_opt(family, U, Z, deg, inv_s, t2, msac, best, best_mask, cost, cnt, lo, lo_mask, A, rhs,
               steps, polish, wide, Sb, Sl):
    """Refit on the inliers while that lowers the cost; best/best_mask (and the line moments Sb)
    updated in place.

    ``wide`` > 1 first refits on the points within ``wide * threshold`` (a model a few thresholds
    off, e.g. the previous section's, holds only a band of the true inliers at the threshold).
    The loop stops when a refit does not lower the cost or the inlier count settles.
    """
    k = best.shape[0]
    refits = 0
    if wide > 1.0 and steps > 0:
        _score_mask(family, best, deg, inv_s, U, Z, t2 * wide * wide, msac, lo_mask, Sl)
        if _refit(family, U, Z, lo_mask, deg, lo, A, rhs, polish, Sl):
            refits += 1
            c, m = _score_mask(family, lo, deg, inv_s, U, Z, t2, msac, lo_mask, Sl)
            if c < cost:
                cost = c
                cnt = m
                for j in range(k):
                    best[j] = lo[j]
                best_mask[:] = lo_mask
                Sb[:] = Sl
    for _ in range(steps):
        if not _refit(family, U, Z, best_mask, deg, lo, A, rhs, polish, Sb):
            break
        refits += 1
        c, m = _score_mask(family, lo, deg, inv_s, U, Z, t2, msac, lo_mask, Sl)
        if c < cost:
            cost = c
            # Another round only if the inlier set still moved noticeably (> 0.2 %).
            # (A line refit costs no pass of its own: it stops only when the count is unchanged.)
            settled = abs(m - cnt) <= max(2, cnt // 500)
            if family == FAMILY_LINE:
                settled = m == cnt
            cnt = m
            for j in range(k):
                best[j] = lo[j]
            best_mask[:] = lo_mask
            Sb[:] = Sl
            if settled:
                break
        else:
            break
    return cost, cnt, refits


@njit(**_JIT)
def run(family, P, deg, threshold, log1mp, max_trials, msac, refine, seed, spread, init, has_init,
        lo_steps, mask):
    """The adaptive MSAC/RANSAC loop on profile points ``P``.

    Parameters
    ----------
    family : int
        FAMILY_LINE, FAMILY_POLY or FAMILY_CIRCLE.
    P : (N, 2) float64
        Points (x, z), mm.
    deg : int
        Polynomial degree (ignored otherwise).
    threshold : float
        Inlier distance, mm.
    log1mp : float
        ``log(1 - P)``.
    max_trials : int
        Cap on hypotheses.
    msac, refine, spread, has_init : bool
        Truncated-quadratic scoring; local optimisation; spread samples; ``init`` is a model to try first.
    seed : int
        Seed of the sampler.
    init : (K,) float64
        Previous model in absolute parameters (the layout of the returned ``params``).
    lo_steps : int
        Local-optimisation rounds per new best model (the final polish runs them again).
    mask : (N,) bool
        Output: inliers of the returned model.

    Returns
    -------
    status : int
    params : (K + 4,) float64
        Absolute parameters: line ``(a, b, rho)`` with ``a x + b z = rho``; circle ``(xc, zc, r)``;
        polynomial ``(a_0 .. a_d, x0)`` with ``z = sum a_k (x - x0)**k``; then the inliers'
        extent ``(xmin, xmax, zmin, zmax)``.
    iterations, t_max : int
    cost : float
    n_inliers, n_degenerate, n_refits : int
    """
    n = P.shape[0]
    if family == FAMILY_LINE:
        ns = 2
        k = 3
    elif family == FAMILY_CIRCLE:
        ns = 3
        k = 3
    else:
        ns = deg + 1
        k = deg + 1
    # Parameters, then the extent of the inliers (xmin, xmax, zmin, zmax).
    nout = k + 1 if family == FAMILY_POLY else k
    out = np.zeros(nout + 4)
    # Frame, in one pass: centre on the first point (any data point keeps mm coordinates exact
    # enough in float64), finite check, x extent and order. Polynomials then re-centre at the
    # middle of the x extent and scale x to [-1, 1].
    cx = P[0, 0]
    cz = P[0, 1]
    U = np.empty(n)
    Z = np.empty(n)
    xlo = math.inf
    xhi = -math.inf
    sorted_x = True
    prev = -math.inf
    # Stratified order: working position of point i is (i % stride, i // stride) row-major, so
    # every prefix of the working arrays samples the whole profile (early rejection relies on it).
    stride = max(1, n // 128)
    q = n // stride
    rem = n % stride
    if family == FAMILY_POLY:
        # x extent and order (the scale and the spread samples need them)
        for i in range(n):
            x = P[i, 0]
            if x < prev:
                sorted_x = False
            prev = x
            xlo = min(xlo, x)
            xhi = max(xhi, x)
    # Read the input in order (a fresh profile is not in cache: sequential reads let the
    # prefetcher work) and scatter into the working arrays: point i = j * stride + r goes to
    # r * q + min(r, rem) + j.
    # (x - x is 0 for a finite x and NaN otherwise: one test after the loop, no branch per point.)
    bad = 0.0
    r = 0
    pos = 0
    for i in range(n):
        x = P[i, 0]
        z = P[i, 1]
        bad += (x - x) + (z - z)
        U[pos] = x - cx
        Z[pos] = z - cz
        r += 1
        pos += q + (1 if r <= rem else 0)
        if r == stride:
            r = 0
            pos = (i + 1) // stride
    if not bad == 0.0:
        return NOT_FINITE, out, 0, 0, math.inf, 0, 0, 0
    s = 1.0
    if family == FAMILY_POLY:
        mid = 0.5 * (xlo + xhi)
        s = max(0.5 * (xhi - xlo), 1e-9)
        shift_u = mid - cx
        for i in range(n):
            U[i] = (U[i] - shift_u) / s
        cx = mid
    inv_s = 1.0 / s
    order = np.empty(0, np.int64)
    if spread and not sorted_x:
        order = np.argsort(P[:, 0])

    best = np.zeros(k)
    cand = np.zeros(k)
    lo = np.zeros(k)
    lo_mask = np.empty(n, np.bool_)
    wmask = np.empty(n, np.bool_)  # inliers of the best model, in working order
    Sb = np.zeros(6)  # line moments of the best model's inliers
    Sl = np.zeros(6)
    A = np.zeros((MAX_DEGREE + 1, MAX_DEGREE + 1))
    rhs = np.zeros(MAX_DEGREE + 1)
    idx = np.zeros(ns, np.int64)
    np.random.seed(seed)
    t2 = threshold * threshold
    best_cost = math.inf
    best_cnt = 0
    have = False
    iters = 0
    n_degen = 0
    n_refits = 0
    t_max = max_trials
    pool = np.empty(0, np.int64)
    n_pool = n
    steps = lo_steps if refine else 0
    polished = False
    if has_init:
        iters = 1
        if family == FAMILY_LINE:
            best[0] = init[0]
            best[1] = init[1]
            best[2] = init[2] - init[0] * cx - init[1] * cz
        elif family == FAMILY_CIRCLE:
            best[0] = init[0] - cx
            best[1] = init[1] - cz
            best[2] = init[2]
        else:
            # Taylor shift of sum a_j (x - x0)**j to the variable u, x = cx + s u (Horner on
            # polynomials in u: multiply by (cx - x0) + s u, add a_j).
            shift = cx - init[deg + 1]
            for j in range(k):
                best[j] = 0.0
            for j in range(deg, -1, -1):
                for jj in range(deg, 0, -1):  # (not q: the stratified order's row length)
                    best[jj] = best[jj] * shift + best[jj - 1] * s
                best[0] = best[0] * shift + init[j]
            best[0] -= cz
        best_cost, best_cnt = _score_mask(family, best, deg, inv_s, U, Z, t2, msac, wmask, Sb)
        have = True
        if refine:
            # A previous section's model is often a few thresholds off: start from a wide band.
            best_cost, best_cnt, r = _local_opt(family, U, Z, deg, inv_s, t2, msac, best, wmask,
                                                best_cost, best_cnt, lo, lo_mask, A, rhs, steps, 1,
                                                WIDE, Sb, Sl)
            n_refits += r
            polished = True
        if best_cnt >= ns and best_cnt >= MIN_POOL_RATIO * n:
            # Sample near the (refined) previous model: from its inliers. A sample from this
            # pool is all-inlier with probability 1, so t_max asks for one more hypothesis, a
            # check that no better model sits in the pool.
            pool = np.flatnonzero(wmask)
            n_pool = pool.shape[0]
            order = np.empty(0, np.int64)
            t_max = min(max_trials, iters + 1)
        else:
            # The previous model does not describe this section: sample globally, keeping it
            # as the model to beat.
            t_max = min(max_trials, iters + _t_max(log1mp, best_cnt / n, ns, max_trials))
    while iters < t_max:
        iters += 1
        _draw(n_pool, pool, ns, idx, spread, order, stride, q, rem)
        if not _from_sample(family, U, Z, idx, ns, deg, cand, A, rhs):
            n_degen += 1
            continue
        c, complete = _cost(family, cand, deg, inv_s, U, Z, t2, msac, best_cost)
        if not complete or c >= best_cost:
            continue
        best_cost, best_cnt = _score_mask(family, cand, deg, inv_s, U, Z, t2, msac, wmask, Sb)
        have = True
        for j in range(k):
            best[j] = cand[j]
        polished = False
        if n_pool == n:
            t_max = min(max_trials, _t_max(log1mp, best_cnt / n, ns, max_trials))
        # Refit now only when more inliers could still shorten the loop noticeably; the final
        # polish below refits the winner anyway.
        if refine and t_max - iters > LO_MIN_SAVING:
            best_cost, best_cnt, r = _local_opt(family, U, Z, deg, inv_s, t2, msac, best, wmask,
                                                best_cost, best_cnt, lo, lo_mask, A, rhs, 1, 0, 0.0, Sb, Sl)
            n_refits += r
            if n_pool == n:
                t_max = min(max_trials, _t_max(log1mp, best_cnt / n, ns, max_trials))
    if not have:
        for i in range(n):
            mask[i] = False
        return OK, out, iters, t_max, math.inf, 0, n_degen, n_refits
    if refine and not polished:
        # Final polish: full local optimisation (Gauss-Newton for circles).
        # (Lines skip the wide start here: a winner from a cold line loop sits within the noise.)
        best_cost, best_cnt, r = _local_opt(family, U, Z, deg, inv_s, t2, msac, best, wmask,
                                            best_cost, best_cnt, lo, lo_mask, A, rhs, steps, 1,
                                            WIDE if family != FAMILY_LINE else 0.0, Sb, Sl)
        n_refits += r
    # Inliers back in input order, and their extent.
    ilo = math.inf
    ihi = -math.inf
    jlo = math.inf
    jhi = -math.inf
    r = 0
    p = 0
    for i in range(n):
        inl = wmask[p]
        mask[i] = inl
        r += 1
        p += q + (1 if r <= rem else 0)
        if r == stride:
            r = 0
            p = (i + 1) // stride
        # branch-free: an outlier enters as +-inf (no effect on the extremes)
        x = P[i, 0]
        z = P[i, 1]
        ilo = min(ilo, x if inl else math.inf)
        ihi = max(ihi, x if inl else -math.inf)
        jlo = min(jlo, z if inl else math.inf)
        jhi = max(jhi, z if inl else -math.inf)
    out[nout] = ilo
    out[nout + 1] = ihi
    out[nout + 2] = jlo
    out[nout + 3] = jhi
    if family == FAMILY_LINE:
        out[0] = best[0]
        out[1] = best[1]
        out[2] = best[2] + best[0] * cx + best[1] * cz
    elif family == FAMILY_CIRCLE:
        out[0] = best[0] + cx
        out[1] = best[1] + cz
        out[2] = best[2]
    else:
        f = 1.0
        for j in range(k):
            out[j] = best[j] * f
            f *= inv_s
        out[0] += cz
        out[k] = cx
    return OK, out, iters, t_max, best_cost, best_cnt, n_degen, n_refits


@njit(**_JIT)
def circle_arc_ends(P, mask, xc, zc):
    """``(ok, fx, fz, lx, lz)``: offsets from the centre of the first and last inlier
    counter-clockwise, when the inliers lie in an open half-plane through the centre (then they
    cover less than half the circle and the gap between those two is the largest one); ``ok``
    False otherwise.

    In the half-plane ``dot(p - c, m) > 0`` (m: the inliers' mean direction) the angular order
    is the sign of the cross product, so only two ``atan2`` are needed instead of one per point
    and a sort (``Circle._fit_arc``); the caller takes them with numpy's arctan2, as _fit_arc.
    """
    n = P.shape[0]
    mx = 0.0
    mz = 0.0
    cnt = 0
    for i in range(n):
        if mask[i]:
            mx += P[i, 0] - xc
            mz += P[i, 1] - zc
            cnt += 1
    if cnt == 0:
        return False, 0.0, 0.0, 0.0, 0.0
    fx = 0.0
    fz = 0.0
    lx = 0.0
    lz = 0.0
    have = False
    for i in range(n):
        if not mask[i]:
            continue
        dx = P[i, 0] - xc
        dz = P[i, 1] - zc
        if not dx * mx + dz * mz > 0.0:
            return False, 0.0, 0.0, 0.0, 0.0
        if not have:
            fx = dx
            fz = dz
            lx = dx
            lz = dz
            have = True
            continue
        if fx * dz - fz * dx < 0.0:  # clockwise of the first so far
            fx = dx
            fz = dz
        if lx * dz - lz * dx > 0.0:  # counter-clockwise of the last so far
            lx = dx
            lz = dz
    return True, fx, fz, lx, lz
