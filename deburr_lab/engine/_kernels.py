"""Compiled per-profile steps of :mod:`deburr_lab.fastscan` (numba, cached on disk).

Private to :mod:`deburr_lab.fastscan`. Whole-scan (or chunk) calls around the RANSAC kernels of
:mod:`deburr_lab._ransac_kernels` (called from Python, so that their own cache stays the only
compiled copy of them):

- :func:`gather_all` (:func:`gather` per profile): the valid rows of each profile -> contiguous
  points (+ row numbers when a row was dropped) and the default sensor position;
- :func:`finish_all` (:func:`finish` per profile): from the fitted model (a kernel vector turned
  into the family parameters by :func:`prm_from_kernel`, see below) and the fit's inlier mask,
  everything the scan's NPZ needs: the oriented distances (rounded to 1 nm as the NPZ writer
  does), the automatic epsilon, the exceedance chains and burr mask, the longest run, the burr
  count and the fit's r2, written straight into the rows of the (N, M) output arrays.

The arithmetic follows the reference implementation operation by operation
(:meth:`deburr_lab.models.Line.residuals`, :meth:`Polynomial.residuals` with its Newton foot
points - the same iteration cap and the same scan-wide stopping rule per call -,
:meth:`Circle.residuals`, :func:`deburr_lab.burrs.detect_burrs`,
:func:`deburr_lab.pipeline.fit_r_squared`); only sums (the r2 sums, the sensor's mean x) run in four
interleaved lanes instead of numpy's pairwise order (a difference of ~1e-16 relative).

Model parameter vectors ``prm``:

- line (family 0): ``(cos phi, sin phi, rho)``: residual ``x cos phi + z sin phi - rho``;
- polynomial (family 1): ``(c_0 .. c_d, x0, scale)`` with ``z = sum c_k ((x - x0) / scale)**k``;
- circle (family 2): ``(xc, zc, r)``: residual ``hypot(x - xc, z - zc) - r``.
"""
import math

import numpy as np
from numba import njit

FAMILY_LINE = 0
FAMILY_POLY = 1
FAMILY_CIRCLE = 2

# Status codes of ``finish``.
OK = 0
SENSOR_ON_BOUNDARY = 1

_JIT = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")


@njit(**_JIT)
def gather(X, Z, V, i, k, P, rows):
    """Valid rows (``V`` and finite x, z) of the first ``k`` rows of profile ``i`` into
    ``P[:nv]`` (x, z) and ``rows[:nv]``; ``rows`` is written only when a row is dropped
    (``nv < k``; else the rows are ``0..nv-1``).

    Returns ``(nv, sx, sz)`` with ``(sx, sz)`` :func:`deburr_lab.burrs.default_sensor` of the
    points: ``(mean x, max z + max(x span, z span, 10 mm))`` (NaN when ``nv == 0``; the mean
    summed in four lanes, not numpy's pairwise order: it only places the sensor)."""
    nv = 0
    dense = True       # rows[:nv] are 0..nv-1 (written only from the first gap on)
    for j in range(k):
        x = X[i, j]
        z = Z[i, j]
        if V[i, j] and math.isfinite(x) and math.isfinite(z):
            P[nv, 0] = x
            P[nv, 1] = z
            if not dense:
                rows[nv] = j
            nv += 1
        elif dense:
            dense = False
            for q in range(nv):
                rows[q] = q
    if nv == 0:
        return 0, math.nan, math.nan
    # sums and ranges in four interleaved lanes (one would wait for every operation)
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    s3 = 0.0
    xl0 = xl1 = xl2 = xl3 = math.inf
    xh0 = xh1 = xh2 = xh3 = -math.inf
    zl0 = zl1 = zl2 = zl3 = math.inf
    zh0 = zh1 = zh2 = zh3 = -math.inf
    n4 = nv & ~3
    for j in range(0, n4, 4):
        x0 = P[j, 0]
        x1 = P[j + 1, 0]
        x2 = P[j + 2, 0]
        x3 = P[j + 3, 0]
        z0 = P[j, 1]
        z1 = P[j + 1, 1]
        z2 = P[j + 2, 1]
        z3 = P[j + 3, 1]
        s0 += x0
        s1 += x1
        s2 += x2
        s3 += x3
        xl0 = min(xl0, x0)
        xl1 = min(xl1, x1)
        xl2 = min(xl2, x2)
        xl3 = min(xl3, x3)
        xh0 = max(xh0, x0)
        xh1 = max(xh1, x1)
        xh2 = max(xh2, x2)
        xh3 = max(xh3, x3)
        zl0 = min(zl0, z0)
        zl1 = min(zl1, z1)
        zl2 = min(zl2, z2)
        zl3 = min(zl3, z3)
        zh0 = max(zh0, z0)
        zh1 = max(zh1, z1)
        zh2 = max(zh2, z2)
        zh3 = max(zh3, z3)
    for j in range(n4, nv):
        x0 = P[j, 0]
        z0 = P[j, 1]
        s0 += x0
        xl0 = min(xl0, x0)
        xh0 = max(xh0, x0)
        zl0 = min(zl0, z0)
        zh0 = max(zh0, z0)
    sxs = (s0 + s1) + (s2 + s3)
    xlo = min(min(xl0, xl1), min(xl2, xl3))
    xhi = max(max(xh0, xh1), max(xh2, xh3))
    zlo = min(min(zl0, zl1), min(zl2, zl3))
    zhi = max(max(zh0, zh1), max(zh2, zh3))
    span = max(xhi - xlo, zhi - zlo, 10.0)
    return nv, sxs / nv, zhi + span


# ------------------------------------------------------------------ polynomial foot points
@njit(**_JIT)
def _horner(c, n, t):
    out = c[n - 1]
    for j in range(n - 2, -1, -1):
        out *= t
        out += c[j]
    return out


@njit(**_JIT)
def _poly_ders(prm, deg):
    """Coefficients (in t) of f, f', f'' as ``Polynomial._eval`` builds them (numpy's polyder,
    then / scale)."""
    scale = prm[deg + 2]
    c0 = np.empty(deg + 1)
    for j in range(deg + 1):
        c0[j] = prm[j]
    c1 = np.empty(deg)
    for j in range(deg, 0, -1):
        c1[j - 1] = (j * c0[j]) / scale
    n2 = max(deg - 1, 1)
    c2 = np.zeros(n2)
    if deg >= 2:
        for j in range(deg - 1, 0, -1):
            c2[j - 1] = (j * c1[j]) / scale
    else:
        c2[0] = (0.0 * c1[0]) / scale
    return c0, c1, c2


@njit(**_JIT)
def _newton_foot(c0, c1, c2, deg, x0, scale, px, pz, x, vert, iters, tol, dist):
    """``Polynomial._newton_foot`` on the arrays (in place on ``x``; distances into ``dist``):
    at most ``iters`` steps, all points together, stopping when every step is <= tol."""
    m = px.shape[0]
    n2 = c2.shape[0]
    for _ in range(iters):
        big = 0.0
        nan = False
        for j in range(m):
            t = (x[j] - x0) / scale
            f = _horner(c0, deg + 1, t)
            f1 = _horner(c1, deg, t)
            f2 = _horner(c2, n2, t)
            g = (x[j] - px[j]) + (f - pz[j]) * f1
            a = 1.0 + f1 * f1
            h = a + (f - pz[j]) * f2
            if not h > 0.1 * a:
                h = a
            step = g / h
            lo = -vert[j] - 1e-300
            hi = vert[j] + 1e-300
            if step < lo:
                step = lo
            if step > hi:
                step = hi
            x[j] = x[j] - step
            s = abs(step)
            if s != s:
                nan = True
            elif s > big:
                big = s
        if not nan and big <= tol:
            break
    for j in range(m):
        t = (x[j] - x0) / scale
        f = _horner(c0, deg + 1, t)
        dist[j] = math.hypot(x[j] - px[j], f - pz[j])


@njit(**_JIT)
def _poly_residuals(prm, deg, px, pz, iters, xtol, out):
    """``Polynomial.residuals`` of the points (px, pz) into ``out``."""
    m = px.shape[0]
    x0 = prm[deg + 1]
    scale = prm[deg + 2]
    c0, c1, c2 = _poly_ders(prm, deg)
    n2 = c2.shape[0]
    tol = xtol * scale
    vert = np.empty(m)
    x = np.empty(m)
    dist = np.empty(m)
    nfar = 0
    far = np.empty(m, np.int64)
    for j in range(m):
        t = (px[j] - x0) / scale
        f = _horner(c0, deg + 1, t)
        f1 = _horner(c1, deg, t)
        f2 = _horner(c2, n2, t)
        vert[j] = abs(pz[j] - f)
        x[j] = px[j]
        if (1.0 + f1 * f1) + (f - pz[j]) * f2 <= 0:
            far[nfar] = j
            nfar += 1
    _newton_foot(c0, c1, c2, deg, x0, scale, px, pz, x, vert, iters, tol, dist)
    if nfar > 0:
        fpx = np.empty(nfar)
        fpz = np.empty(nfar)
        fv = np.empty(nfar)
        fx = np.empty(nfar)
        fd = np.empty(nfar)
        for side in (-0.5, 0.5):
            for jj in range(nfar):
                j = far[jj]
                fpx[jj] = px[j]
                fpz[jj] = pz[j]
                fv[jj] = vert[j]
                fx[jj] = px[j] + side * vert[j]
            _newton_foot(c0, c1, c2, deg, x0, scale, fpx, fpz, fx, fv, iters, tol, fd)
            for jj in range(nfar):
                j = far[jj]
                if fd[jj] < dist[j]:
                    x[j] = fx[jj]
                    dist[j] = fd[jj]
    for j in range(m):
        xf = x[j] if dist[j] <= vert[j] else px[j]
        t = (xf - x0) / scale
        f = _horner(c0, deg + 1, t)
        f1 = _horner(c1, deg, t)
        norm = math.sqrt(1.0 + f1 * f1)
        out[j] = (px[j] - xf) * (-f1 / norm) + (pz[j] - f) * (1.0 / norm)


@njit(**_JIT)
def _residuals(family, deg, prm, px, pz, iters, xtol, out):
    """The model's own signed orthogonal residuals of the points into ``out``."""
    m = px.shape[0]
    if family == FAMILY_LINE:
        c = prm[0]
        s = prm[1]
        rho = prm[2]
        for j in range(m):
            out[j] = (px[j] * c + pz[j] * s) - rho
    elif family == FAMILY_CIRCLE:
        xc = prm[0]
        zc = prm[1]
        r = prm[2]
        for j in range(m):
            out[j] = math.hypot(px[j] - xc, pz[j] - zc) - r
    else:
        _poly_residuals(prm, deg, px, pz, iters, xtol, out)


# ------------------------------------------------------------------ exact median, branch-free
@njit(**_JIT)
def _kth(vals, n, k, centre, s1, s2):
    """k-th smallest (0-based) of ``w = |vals[:n] - centre|`` (``centre`` NaN: of ``vals``
    itself); ``vals`` is kept, ``s1`` and ``s2`` are scratch.

    Quickselect whose partition has no data-dependent branch (each value is written to both
    ends, the pointers advance by the comparison's result): profile residuals are noise, so a
    branching partition mispredicts about every other point (~3x slower). The first pass reads
    ``vals`` (taking ``|v - centre|`` on the fly), the others alternate between the scratch
    arrays.
    """
    absdev = centre == centre
    src = vals
    dst = s1
    lo = 0
    hi = n
    first = True
    while hi - lo > 16:
        x = src[lo]
        y = src[(lo + hi) >> 1]
        z = src[hi - 1]
        if first and absdev:
            x = abs(x - centre)
            y = abs(y - centre)
            z = abs(z - centre)
        p = max(min(x, y), min(max(x, y), z))      # median of three
        left = lo
        right = hi - 1
        if first and absdev:
            for j in range(lo, hi):
                v = abs(src[j] - centre)
                b = 1 if v < p else 0
                dst[left] = v
                dst[right] = v
                left += b
                right -= 1 - b
        else:
            for j in range(lo, hi):
                v = src[j]
                b = 1 if v < p else 0
                dst[left] = v
                dst[right] = v
                left += b
                right -= 1 - b
        first = False
        other = s2 if dst is s1 else s1
        if left == lo:
            # nothing below the pivot (it is the minimum): split off the values equal to it
            right = hi - 1
            for j in range(lo, hi):
                v = dst[j]
                b = 1 if v <= p else 0
                other[left] = v
                other[right] = v
                left += b
                right -= 1 - b
            if k < left:
                return p
            lo = left
            src = other
            dst = s2 if other is s1 else s1
            continue
        if k < left:
            hi = left
        else:
            lo = left
        src = dst
        dst = other
    if first:
        for j in range(lo, hi):
            s1[j] = abs(vals[j] - centre) if absdev else vals[j]
        src = s1
    # insertion sort of the rest
    for i in range(lo + 1, hi):
        v = src[i]
        j = i - 1
        while j >= lo and src[j] > v:
            src[j + 1] = src[j]
            j -= 1
        src[j + 1] = v
    return src[k]


# Buckets of the histogram selection (the bucket of the wanted rank holds ~1 % of the residuals).
_NB = 256


@njit(**_JIT)
def _bucket_kth(vals, n, centre, absdev, ids, bucket, r, s1, s2, s3):
    """r-th smallest value of histogram bucket ``bucket`` (``ids``: each value's bucket;
    branch-free compaction, then :func:`_kth` on the few values collected)."""
    m = 0
    for j in range(n):
        s1[m] = abs(vals[j] - centre) if absdev else vals[j]
        m += 1 if ids[j] == bucket else 0
    return _kth(s1, m, r, math.nan, s2, s3)


@njit(**_JIT)
def _median(vals, n, centre, lo, hi, s1, s2):
    """``np.median(w)`` exactly for ``w = |vals[:n] - centre|`` (``centre`` NaN: ``vals[:n]``),
    given bounds ``lo <= w <= hi``: the middle value, or the mean of the two middle values as
    ``(a + b) / 2``.

    Histogram selection: [lo, hi] in ``_NB`` equal buckets (``int((w - lo) * inv)`` is
    monotone in w, so bucket order is value order), the counts give the bucket of each middle
    rank and its rank inside, and only that bucket's values are selected from. Two passes over
    the values without data-dependent branches (a quickselect's partition mispredicts on noise).
    ``vals`` is kept; ``s1`` and ``s2`` (>= n) are scratch.
    """
    absdev = centre == centre
    half = n >> 1
    ka = half if n & 1 else half - 1
    kb = half
    if not hi > lo:
        return lo
    inv = _NB / (hi - lo)
    if not math.isfinite(inv):
        # a range too narrow for the bucket scale: plain selection
        for j in range(n):
            s1[j] = abs(vals[j] - centre) if absdev else vals[j]
        s3 = np.empty(n)
        a = _kth(s1, n, ka, math.nan, s2, s3)
        b = a if kb == ka else _kth(s1, n, kb, math.nan, s2, s3)
        return a if kb == ka else (a + b) / 2
    # four interleaved histograms: noise puts runs of values into the same bucket, and one
    # counter would make every increment wait for the previous one's store
    c4 = np.zeros(4 * _NB, np.int64)
    ids = np.empty(n, np.uint8)
    n4 = n & ~3
    if absdev:
        for j in range(0, n4, 4):
            for q in range(4):
                b = min(int((abs(vals[j + q] - centre) - lo) * inv), _NB - 1)
                ids[j + q] = b
                c4[q * _NB + b] += 1
    else:
        for j in range(0, n4, 4):
            for q in range(4):
                b = min(int((vals[j + q] - lo) * inv), _NB - 1)
                ids[j + q] = b
                c4[q * _NB + b] += 1
    for j in range(n4, n):
        v = abs(vals[j] - centre) if absdev else vals[j]
        b = min(int((v - lo) * inv), _NB - 1)
        ids[j] = b
        c4[b] += 1
    counts = np.empty(_NB, np.int64)
    for b in range(_NB):
        counts[b] = c4[b] + c4[_NB + b] + c4[2 * _NB + b] + c4[3 * _NB + b]
    ba = -1
    bb = -1
    below_a = 0
    below_b = 0
    cum = 0
    for b in range(_NB):
        c = counts[b]
        if ba < 0 and ka < cum + c:
            ba = b
            below_a = cum
        if kb < cum + c:
            bb = b
            below_b = cum
            break
        cum += c
    s3 = np.empty(n)
    a = _bucket_kth(vals, n, centre, absdev, ids, ba, ka - below_a, s1, s2, s3)
    if kb == ka:
        return a
    if bb == ba:
        b = _kth(s1, int(counts[ba]), kb - below_b, math.nan, s2, s3)
    else:
        b = _bucket_kth(vals, n, centre, absdev, ids, bb, kb - below_b, s1, s2, s3)
    return (a + b) / 2


# ------------------------------------------------------------------ one profile's outputs
@njit(**_JIT)
def finish(family, deg, prm, P, nv, rows, dense, mask, sx, sz, eps_auto, eps_user, k_eps,
           precision, mad_to_sigma, max_gap, min_points, iters, xtol, inl_row, burr_row,
           dist_row):
    """Distances, epsilon, burrs and r2 of one fitted profile (see the module docstring).

    Parameters
    ----------
    P : (>= nv, 2) float64
        Valid points in ``P[:nv]``; ``rows[:nv]`` their input rows (``dense``: rows ``0..nv-1``,
        ``rows`` is not read).
    mask : (nv,) bool
        The fit's inliers.
    sx, sz : float
        Sensor position.
    eps_auto, eps_user : automatic epsilon, or the user's value.
    inl_row, burr_row, dist_row : (M,) outputs (rows not written stay as they are; ``burr_row``
        must come in all False).

    Returns
    -------
    status, eps, sigma, longest run, n_burrs, r2
    """
    px = P[:nv, 0]
    pz = P[:nv, 1]
    one_x = np.empty(1)
    one_z = np.empty(1)
    one = np.empty(1)
    one_x[0] = sx
    one_z[0] = sz
    _residuals(family, deg, prm, one_x, one_z, iters, xtol, one)
    v = one[0]
    if not math.isfinite(v) or abs(v) < 1e-12:
        return SENSOR_ON_BOUNDARY, 0.0, 0.0, 0, 0, math.nan
    sign = 1.0 if v > 0 else -1.0
    d = np.empty(nv)
    if family == FAMILY_POLY:
        res = np.empty(nv)
        _residuals(family, deg, prm, px, pz, iters, xtol, res)
    else:
        res = d     # not read: lines and circles compute their residuals in the pass below
    p0 = prm[0]
    p1 = prm[1]
    p2 = prm[2]
    # the residuals (lines, circles: Line/Circle.residuals' arithmetic) -> oriented distances
    if family == FAMILY_LINE:
        for j in range(nv):
            d[j] = sign * ((px[j] * p0 + pz[j] * p1) - p2)
    elif family == FAMILY_CIRCLE:
        for j in range(nv):
            d[j] = sign * (math.hypot(px[j] - p0, pz[j] - p1) - p2)
    else:
        for j in range(nv):
            d[j] = sign * res[j]
    # the inliers' finite distances, compacted (branch-free) for the noise scale
    tmp = np.empty(nv + 1)
    nt = 0
    n_inl = 0
    for j in range(nv):
        dj = d[j]
        inl = mask[j]
        n_inl += 1 if inl else 0
        tmp[nt] = dj
        nt += 1 if (inl and math.isfinite(dj)) else 0
    # their range, and the r2 sums of lines and circles (residuals per point: the inliers' own;
    # r * r == d * d), in four interleaved lanes (one would wait for every operation)
    lo0 = math.inf
    lo1 = math.inf
    lo2 = math.inf
    lo3 = math.inf
    hi0 = -math.inf
    hi1 = -math.inf
    hi2 = -math.inf
    hi3 = -math.inf
    n4 = nt & ~3
    for j in range(0, n4, 4):
        lo0 = min(lo0, tmp[j])
        lo1 = min(lo1, tmp[j + 1])
        lo2 = min(lo2, tmp[j + 2])
        lo3 = min(lo3, tmp[j + 3])
        hi0 = max(hi0, tmp[j])
        hi1 = max(hi1, tmp[j + 1])
        hi2 = max(hi2, tmp[j + 2])
        hi3 = max(hi3, tmp[j + 3])
    for j in range(n4, nt):
        lo0 = min(lo0, tmp[j])
        hi0 = max(hi0, tmp[j])
    lo = min(min(lo0, lo1), min(lo2, lo3))
    hi = max(max(hi0, hi1), max(hi2, hi3))
    s0 = 0.0
    s1_ = 0.0
    s2_ = 0.0
    s3 = 0.0
    z0 = 0.0
    z1 = 0.0
    z2 = 0.0
    z3 = 0.0
    n4 = nv & ~3
    for j in range(0, n4, 4):
        s0 += d[j] * d[j] if mask[j] else 0.0
        s1_ += d[j + 1] * d[j + 1] if mask[j + 1] else 0.0
        s2_ += d[j + 2] * d[j + 2] if mask[j + 2] else 0.0
        s3 += d[j + 3] * d[j + 3] if mask[j + 3] else 0.0
        z0 += pz[j] if mask[j] else 0.0
        z1 += pz[j + 1] if mask[j + 1] else 0.0
        z2 += pz[j + 2] if mask[j + 2] else 0.0
        z3 += pz[j + 3] if mask[j + 3] else 0.0
    for j in range(n4, nv):
        s0 += d[j] * d[j] if mask[j] else 0.0
        z0 += pz[j] if mask[j] else 0.0
    ss_res = (s0 + s1_) + (s2_ + s3)
    sum_z = (z0 + z1) + (z2 + z3)
    if n_inl == 0:
        nt = 0
        for j in range(nv):
            tmp[nt] = d[j]
            keep = math.isfinite(d[j])
            nt += 1 if keep else 0
            lo = min(lo, d[j] if keep else math.inf)
            hi = max(hi, d[j] if keep else -math.inf)
    sigma = 0.0
    if nt > 0:
        s1 = np.empty(nt)
        s2 = np.empty(nt)
        med = _median(tmp, nt, math.nan, lo, hi, s1, s2)
        # |d - med| lies in [0, max(med - lo, hi - med)] (rounded up a little: any upper bound
        # serves, and the rounding of |d - med| may exceed the exact difference by an ulp)
        top = max(med - lo, hi - med)
        sigma = mad_to_sigma * _median(tmp, nt, med, 0.0, top + abs(top) * 1e-12 + 5e-324,
                                       s1, s2)
    if eps_auto:
        eps = k_eps * (sigma if not precision > sigma else precision)
    else:
        eps = eps_user
    # exceedance chains (gaps of <= max_gap points below eps merged); >= min_points: a burr
    # (written straight into the output row)
    longest = 0
    n_burrs = 0
    j = 0
    while j < nv:
        # blocks of 8 points without an exceedance are skipped with one test
        while j + 8 <= nv and not ((d[j] > eps) | (d[j + 1] > eps) | (d[j + 2] > eps)
                                   | (d[j + 3] > eps) | (d[j + 4] > eps) | (d[j + 5] > eps)
                                   | (d[j + 6] > eps) | (d[j + 7] > eps)):
            j += 8
        if j >= nv:
            break
        if not d[j] > eps:
            j += 1
            continue
        first = j
        last = j
        count = 1
        jj = j + 1
        while jj < nv:
            if d[jj] > eps:
                if jj - last > max_gap + 1:
                    break
                last = jj
                count += 1
            jj += 1
        if count >= min_points:
            n_burrs += 1
            run = 0
            for q in range(first, last + 1):
                if d[q] > eps:
                    burr_row[q if dense else rows[q]] = True
                    run += 1
                    if run > longest:
                        longest = run
                else:
                    run = 0
        j = last + 1
    # r2 on the inliers (all points when there is none): orthogonal residuals, observed z
    if n_inl == 0:
        ss_res = 0.0
        sum_z = 0.0
        for j in range(nv):
            ss_res += d[j] * d[j]       # (-r)**2 == r**2
            sum_z += pz[j]
    elif family == FAMILY_POLY:
        # Polynomial.residuals of the inliers alone (its Newton stopping rule is per call)
        qx = np.empty(n_inl)
        qz = np.empty(n_inl)
        q = 0
        for j in range(nv):
            qx[q] = px[j]
            qz[q] = pz[j]
            q += 1 if mask[j] else 0
        e = np.empty(n_inl)
        _residuals(family, deg, prm, qx, qz, iters, xtol, e)
        ss_res = 0.0
        for j in range(n_inl):
            ss_res += e[j] * e[j]
    cnt = n_inl if n_inl > 0 else nv
    mean = sum_z / cnt
    # (four interleaved partial sums: one would wait for every addition; r2 is compared to the
    # pipeline's pairwise numpy sums to ~1e-16 anyway)
    t0 = 0.0
    t1 = 0.0
    t2 = 0.0
    t3 = 0.0
    all_in = n_inl == 0
    n4 = nv & ~3
    for j in range(0, n4, 4):
        y0 = pz[j] - mean
        y1 = pz[j + 1] - mean
        y2 = pz[j + 2] - mean
        y3 = pz[j + 3] - mean
        t0 += y0 * y0 if (mask[j] or all_in) else 0.0
        t1 += y1 * y1 if (mask[j + 1] or all_in) else 0.0
        t2 += y2 * y2 if (mask[j + 2] or all_in) else 0.0
        t3 += y3 * y3 if (mask[j + 3] or all_in) else 0.0
    for j in range(n4, nv):
        y0 = pz[j] - mean
        t0 += y0 * y0 if (mask[j] or all_in) else 0.0
    ss_tot = (t0 + t1) + (t2 + t3)
    # the rows (distances rounded to 1 nm as the NPZ writer does); contiguous without dropouts
    if dense:
        for j in range(nv):
            inl_row[j] = mask[j]
            dist_row[j] = np.rint(d[j] * 1e6) / 1e6
    else:
        for j in range(nv):
            rr = rows[j]
            inl_row[rr] = mask[j]
            dist_row[rr] = np.rint(d[j] * 1e6) / 1e6
    r2 = math.nan if ss_tot == 0.0 else 1.0 - ss_res / ss_tot
    return OK, eps, sigma, longest, n_burrs, r2


# ------------------------------------------------------------------ whole-scan loops
@njit(**_JIT)
def gather_all(X, Z, V, counts, P3, rows, nv_out, sx_out, sz_out):
    """:func:`gather` of every profile: profile ``i``'s valid points into ``P3[i, :nv_out[i]]``,
    their rows into ``rows[i]``, its default sensor into ``(sx_out[i], sz_out[i])``."""
    for i in range(X.shape[0]):
        nv, sx, sz = gather(X, Z, V, i, counts[i], P3[i], rows[i])
        nv_out[i] = nv
        sx_out[i] = sx
        sz_out[i] = sz


@njit(**_JIT)
def prm_from_kernel(family, deg, w, prm):
    """``prm`` (finish's parameters) of a kernel vector ``w`` (``run``'s ``params``): the model's
    own parameters, as :func:`deburr_lab.ransac.build_model` makes them (a line in the
    canonical form of :func:`deburr_lab.models.line_canonical`, operation by operation)."""
    if family == FAMILY_LINE:
        phi = math.atan2(w[1], w[0])
        rho = w[2]
        nx = math.cos(phi)
        nz = math.sin(phi)
        if abs(nz) <= 1e-15:
            phi = 0.0
            rho = rho if nx > 0 else -rho
        else:
            if nz < 0:
                phi = phi + math.pi
                rho = -rho
            phi = math.atan2(math.sin(phi), math.cos(phi))
        prm[0] = math.cos(phi)
        prm[1] = math.sin(phi)
        prm[2] = rho
    elif family == FAMILY_CIRCLE:
        prm[0] = w[0]
        prm[1] = w[1]
        prm[2] = w[2]
    else:
        for j in range(deg + 2):
            prm[j] = w[j]
        prm[deg + 2] = 1.0


@njit(**_JIT)
def finish_all(family, deg, W, convert, PRM, P3, NV, counts, ROWS, MASK, SX, SZ, todo, lo, hi,
               eps_auto, eps_user, k_eps, precision, mad_to_sigma, max_gap, min_points, iters,
               xtol, inlier, burr, distance, st_out, eps_out, sigma_out, longest_out, nb_out,
               r2_out):
    """:func:`finish` of the profiles ``i`` in ``[lo, hi)`` with ``todo[i]``: model ``PRM[i]``
    (``convert[i]``: made from the kernel vector ``W[i]`` first, :func:`prm_from_kernel`),
    points ``P3[i, :NV[i]]`` of ``counts[i]`` rows (rows ``ROWS[i]`` when some were dropped),
    inliers ``MASK[i, :NV[i]]``, sensor ``(SX[i], SZ[i])``: rows of ``inlier``, ``burr`` and
    ``distance`` written (``distance`` comes in uninitialised: every row of the range is
    written, NaN where there is no distance), the scalars into the ``*_out`` arrays."""
    for i in range(lo, hi):
        nv = NV[i]
        dense = nv == counts[i]
        drow = distance[i]
        if not (todo[i] and dense):
            drow[:] = np.nan
        if not todo[i]:
            continue
        if convert[i]:
            prm_from_kernel(family, deg, W[i], PRM[i])
        st, e, sg, lg, nb, rr = finish(family, deg, PRM[i], P3[i], nv, ROWS[i], dense,
                                       MASK[i, :nv], SX[i], SZ[i], eps_auto, eps_user, k_eps,
                                       precision, mad_to_sigma, max_gap, min_points, iters, xtol,
                                       inlier[i], burr[i], drow)
        if dense:
            if st == OK:
                drow[nv:] = np.nan
            else:
                drow[:] = np.nan
        st_out[i] = st
        eps_out[i] = e
        sigma_out[i] = sg
        longest_out[i] = lg
        nb_out[i] = nb
        r2_out[i] = rr
