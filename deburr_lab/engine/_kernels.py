"""Compiled steps of the engine (numba, cached on disk); imported by :mod:`deburr_lab.engine.batch`
and :mod:`deburr_lab.engine.backends` only.

What they compute, for a batch of profiles (profile ``i``'s valid points packed in
``P[i, :nv[i]]``, in profile order):

- :func:`gather_all`: the valid rows of each profile -> packed points, their input rows and the
  default sensor position (:func:`deburr_lab.burrs.default_sensor`);
- :func:`residuals_all`: the signed orthogonal distances of the compiled families' models
  (line, polynomial with its Newton foot points, circle), turned to the sensor side, and the
  foot points' x of a polynomial - the arithmetic of :meth:`Line.residuals`,
  :meth:`Polynomial.residuals` (the same iteration cap and the same per-call stopping rule) and
  :meth:`Circle.residuals`, operation by operation;
- :func:`feet_at`: the foot points (the models' ``project``) of chosen points;
- :func:`r2_all`: the fit's ``1 - SS_res / SS_tot`` on its inliers (all points without inliers),
  the sums in four interleaved lanes (a difference to numpy's pairwise order of ~1e-16);
- :func:`scatter_rows`: packed per-point results back to the input rows;
- :func:`prm_from_kernel`: a RANSAC kernel vector -> the model parameters below.

Model parameter rows ``prm`` (one per profile):

- line (:data:`KERNEL_LINE`): ``(cos phi, sin phi, rho)``: residual ``x cos phi + z sin phi - rho``;
- polynomial (:data:`KERNEL_POLY`): ``(c_0 .. c_d, x0, scale)``, ``z = sum c_k ((x - x0) / scale)**k``;
- circle (:data:`KERNEL_CIRCLE`): ``(xc, zc, r)``: residual ``hypot(x - xc, z - zc) - r``.
"""
import math
from collections import namedtuple

import numpy as np
from numba import njit

from deburr_lab.models.base import KERNEL_CIRCLE, KERNEL_LINE, KERNEL_POLY

_JIT = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")

# Status of a profile's distances (residuals_all).
OK = 0
SENSOR_ON_BOUNDARY = 1
NOT_FITTED = 2

# Flag bits of a point (those of deburr_lab._burr_kernels): inlier, burr, spike.
INLIER = 1
BURR = 2
SPIKE = 4

#: A compiled family: ``family`` code, polynomial ``deg``, and the foot-point Newton's
#: iteration cap ``iters`` and relative step tolerance ``xtol`` (``models.polynomial``).
Curve = namedtuple("Curve", ["family", "deg", "iters", "xtol"])
#: The packed points of a batch: ``P`` (N, M, 2), ``nv`` (N,), ``fitted`` (N,) bool.
Packed = namedtuple("Packed", ["P", "nv", "fitted"])
#: The distances: ``d`` (N, M) oriented distances, ``xfoot`` (N, M) a polynomial's foot x (not
#: written for lines and circles), ``sign`` (N,) +-1 (0 where not fitted), ``status`` (N,).
Distances = namedtuple("Distances", ["d", "xfoot", "sign", "status"])
#: A gathered batch: ``P`` (N, M, 2) points, ``rows`` (N, M) their input rows, ``nv`` (N,),
#: ``sensor`` (N, 2) the default sensor positions.
Gathered = namedtuple("Gathered", ["P", "rows", "nv", "sensor"])
#: Row outputs of :func:`scatter_rows`: ``inlier``, ``burr``, ``spike`` (N, M) bool and
#: ``distance`` (N, M) float (NaN where a row has no distance).
Rows = namedtuple("Rows", ["inlier", "burr", "spike", "distance"])
#: A polynomial ready to evaluate: coefficients (in t) of f, f', f'', degree, x0, scale, and
#: ``c12`` the coefficients of f' and f'' padded with zeros to deg + 1 (one fused Horner loop).
Poly = namedtuple("Poly", ["c0", "c1", "c2", "deg", "x0", "scale", "c12"])


# ------------------------------------------------------------------ gathering
@njit(**_JIT)
def _gather(X, Z, V, i, k, P, rows):
    """Valid rows (``V`` and finite x, z) of the first ``k`` rows of profile ``i`` into
    ``P[:nv]`` (x, z) and their row numbers into ``rows[:nv]``.

    Returns ``(nv, sx, sz)`` with ``(sx, sz)`` :func:`deburr_lab.burrs.default_sensor` of the
    points: ``(mean x, max z + max(x span, z span, 10 mm))`` (NaN when ``nv == 0``; the mean
    summed in four lanes, not numpy's pairwise order: it only places the sensor)."""
    nv = 0
    for j in range(k):
        x = X[i, j]
        z = Z[i, j]
        if V[i, j] and math.isfinite(x) and math.isfinite(z):
            P[nv, 0] = x
            P[nv, 1] = z
            rows[nv] = j
            nv += 1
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


@njit(**_JIT)
def gather_all(X, Z, V, counts, out):
    """Every profile's valid points into ``out.P[i, :out.nv[i]]`` (the first ``counts[i]`` rows
    of ``X``, ``Z`` where ``V``), their rows into ``out.rows[i]``, its default sensor into
    ``out.sensor[i]``."""
    for i in range(X.shape[0]):
        nv, sx, sz = _gather(X, Z, V, i, counts[i], out.P[i], out.rows[i])
        out.nv[i] = nv
        out.sensor[i, 0] = sx
        out.sensor[i, 1] = sz


# ------------------------------------------------------------------ polynomial foot points
@njit(**_JIT)
def _horner(c, n, t):
    """``sum_k c[k] t**k`` over the first ``n`` coefficients, by Horner's rule (numpy's
    ``Polynomial._eval`` order)."""
    out = c[n - 1]
    for j in range(n - 2, -1, -1):
        out *= t
        out += c[j]
    return out


@njit(**_JIT)
def _poly(prm, deg):
    """The :class:`Poly` of a parameter row: coefficients (in t) of f, f', f'' as
    ``Polynomial._eval`` builds them (numpy's polyder, then / scale)."""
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
    c12 = np.zeros((deg + 1, 2))
    for j in range(deg):
        c12[j, 0] = c1[j]
    for j in range(n2):
        c12[j, 1] = c2[j]
    return Poly(c0, c1, c2, deg, prm[deg + 1], scale, c12)


@njit(**_JIT)
def _horner3(pl, t):
    """``(f, f', f'')`` at ``t``: the three Horner chains of :func:`_horner` in one loop (the
    zero coefficients padded on top of f' and f'' leave their values as they are)."""
    c0 = pl.c0
    c12 = pl.c12
    k = pl.deg
    f = c0[k]
    f1 = c12[k, 0]
    f2 = c12[k, 1]
    for j in range(k - 1, -1, -1):
        f = f * t + c0[j]
        f1 = f1 * t + c12[j, 0]
        f2 = f2 * t + c12[j, 1]
    return f, f1, f2


@njit(**_JIT)
def _newton_foot(pl, px, pz, x, vert, iters, tol, dist):
    """``Polynomial._newton_foot`` on the arrays (in place on ``x``; distances into ``dist``):
    at most ``iters`` steps, all points together, stopping when every step is <= tol."""
    m = px.shape[0]
    x0 = pl.x0
    scale = pl.scale
    for _ in range(iters):
        big = 0.0
        nan = False
        for j in range(m):
            t = (x[j] - x0) / scale
            f, f1, f2 = _horner3(pl, t)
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
        f = _horner(pl.c0, pl.deg + 1, t)
        dist[j] = math.hypot(x[j] - px[j], f - pz[j])


@njit(**_JIT)
def _foot_x(pl, px, pz, iters, xtol, x):
    """``Polynomial._foot_x``: the foot points' x of (px, pz) into ``x`` - Newton from the
    vertical foot, two more starts half the vertical distance to either side for points beyond
    the centre of curvature, the vertical foot where Newton ends farther than it."""
    m = px.shape[0]
    c0 = pl.c0
    c1 = pl.c1
    c2 = pl.c2
    deg = pl.deg
    n2 = c2.shape[0]
    tol = xtol * pl.scale
    vert = np.empty(m)
    dist = np.empty(m)
    nfar = 0
    far = np.empty(m, np.int64)
    for j in range(m):
        t = (px[j] - pl.x0) / pl.scale
        f = _horner(c0, deg + 1, t)
        f1 = _horner(c1, deg, t)
        f2 = _horner(c2, n2, t)
        vert[j] = abs(pz[j] - f)
        x[j] = px[j]
        if (1.0 + f1 * f1) + (f - pz[j]) * f2 <= 0:
            far[nfar] = j
            nfar += 1
    _newton_foot(pl, px, pz, x, vert, iters, tol, dist)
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
            _newton_foot(pl, fpx, fpz, fx, fv, iters, tol, fd)
            for jj in range(nfar):
                j = far[jj]
                if fd[jj] < dist[j]:
                    x[j] = fx[jj]
                    dist[j] = fd[jj]
    for j in range(m):
        if not dist[j] <= vert[j]:
            x[j] = px[j]


@njit(**_JIT)
def _poly_residuals(pl, px, pz, iters, xtol, out, x):
    """``Polynomial.residuals`` of (px, pz) into ``out``, the foot points' x into ``x``."""
    _foot_x(pl, px, pz, iters, xtol, x)
    deg = pl.deg
    for j in range(px.shape[0]):
        xf = x[j]
        t = (xf - pl.x0) / pl.scale
        f = _horner(pl.c0, deg + 1, t)
        f1 = _horner(pl.c1, deg, t)
        norm = math.sqrt(1.0 + f1 * f1)
        out[j] = (px[j] - xf) * (-f1 / norm) + (pz[j] - f) * (1.0 / norm)


@njit(**_JIT)
def _residuals(curve, prm, px, pz, out, x):
    """The model's own signed orthogonal residuals of (px, pz) into ``out`` (a polynomial's foot
    x into ``x``)."""
    m = px.shape[0]
    if curve.family == KERNEL_LINE:
        c = prm[0]
        s = prm[1]
        rho = prm[2]
        for j in range(m):
            out[j] = (px[j] * c + pz[j] * s) - rho
    elif curve.family == KERNEL_CIRCLE:
        xc = prm[0]
        zc = prm[1]
        r = prm[2]
        for j in range(m):
            out[j] = math.hypot(px[j] - xc, pz[j] - zc) - r
    else:
        _poly_residuals(_poly(prm, curve.deg), px, pz, curve.iters, curve.xtol, out, x)


@njit(**_JIT)
def residuals_all(curve, prm, packed, sensor, out):
    """Oriented distances of every fitted profile: the sign of the model's residual at the
    sensor (``out.status`` SENSOR_ON_BOUNDARY where it is not finite or below 1e-12 mm), then
    ``sign * residual`` of each point into ``out.d[i, :nv]``."""
    one_x = np.empty(1)
    one_z = np.empty(1)
    one = np.empty(1)
    one_f = np.empty(1)
    px = np.empty(packed.P.shape[1])
    pz = np.empty(packed.P.shape[1])
    for i in range(packed.P.shape[0]):
        out.sign[i] = 0
        if not packed.fitted[i]:
            out.status[i] = NOT_FITTED
            continue
        one_x[0] = sensor[i, 0]
        one_z[0] = sensor[i, 1]
        _residuals(curve, prm[i], one_x, one_z, one, one_f)
        v = one[0]
        if not math.isfinite(v) or abs(v) < 1e-12:
            out.status[i] = SENSOR_ON_BOUNDARY
            continue
        out.status[i] = OK
        sign = 1.0 if v > 0 else -1.0
        out.sign[i] = 1 if v > 0 else -1
        nv = packed.nv[i]
        d = out.d[i, :nv]
        # (x and z apart: the points' interleaved columns would be read with a stride)
        for j in range(nv):
            px[j] = packed.P[i, j, 0]
            pz[j] = packed.P[i, j, 1]
        _residuals(curve, prm[i], px[:nv], pz[:nv], d, out.xfoot[i, :nv])
        for j in range(nv):
            d[j] = sign * d[j]


@njit(**_JIT)
def feet_at(curve, prm, packed, dist, pairs, feet):
    """Foot points (the models' ``project``) of the points ``pairs[k] = (profile, point)``
    into ``feet[k]``: a line's ``p - r n``, a circle's ``c + r u`` (``u`` the unit vector from
    the centre, +z at the centre itself), a polynomial's ``(x, f(x))`` at the point's foot x
    (``dist.xfoot``, from :func:`residuals_all`)."""
    last = -1
    pl = _poly(prm[0], max(curve.deg, 1)) if curve.family == KERNEL_POLY else \
        _poly(np.ones(4), 1)
    for k in range(pairs.shape[0]):
        i = pairs[k, 0]
        j = pairs[k, 1]
        p = prm[i]
        px = packed.P[i, j, 0]
        pz = packed.P[i, j, 1]
        if curve.family == KERNEL_LINE:
            r = (px * p[0] + pz * p[1]) - p[2]
            feet[k, 0] = px - r * p[0]
            feet[k, 1] = pz - r * p[1]
        elif curve.family == KERNEL_CIRCLE:
            dx = px - p[0]
            dz = pz - p[1]
            rho = math.hypot(dx, dz)
            if rho > 0:
                feet[k, 0] = p[0] + p[2] * (dx / rho)
                feet[k, 1] = p[1] + p[2] * (dz / rho)
            else:
                feet[k, 0] = p[0] + p[2] * 0.0
                feet[k, 1] = p[1] + p[2] * 1.0
        else:
            if i != last:
                pl = _poly(p, curve.deg)
                last = i
            xf = dist.xfoot[i, j]
            feet[k, 0] = xf
            feet[k, 1] = _horner(pl.c0, pl.deg + 1, (xf - pl.x0) / pl.scale)


# ------------------------------------------------------------------ r2
@njit(**_JIT)
def _r2(curve, prm, P, nv, flags, d):
    """``1 - SS_res / SS_tot`` of one profile on its inliers (all points when none): orthogonal
    residuals, observed z; a polynomial's inlier residuals from a call of their own (its Newton
    stopping rule is per call, as ``model.residuals(inlier points)``); NaN when SS_tot is 0."""
    pz = P[:nv, 1]
    n_inl = 0
    for j in range(nv):
        n_inl += 1 if (flags[j] & INLIER) != 0 else 0
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    s3 = 0.0
    z0 = 0.0
    z1 = 0.0
    z2 = 0.0
    z3 = 0.0
    if n_inl == 0:
        ss_res = 0.0
        sum_z = 0.0
        for j in range(nv):
            ss_res += d[j] * d[j]       # (-r)**2 == r**2
            sum_z += pz[j]
    else:
        n4 = nv & ~3
        for j in range(0, n4, 4):
            m0 = (flags[j] & INLIER) != 0
            m1 = (flags[j + 1] & INLIER) != 0
            m2 = (flags[j + 2] & INLIER) != 0
            m3 = (flags[j + 3] & INLIER) != 0
            s0 += d[j] * d[j] if m0 else 0.0
            s1 += d[j + 1] * d[j + 1] if m1 else 0.0
            s2 += d[j + 2] * d[j + 2] if m2 else 0.0
            s3 += d[j + 3] * d[j + 3] if m3 else 0.0
            z0 += pz[j] if m0 else 0.0
            z1 += pz[j + 1] if m1 else 0.0
            z2 += pz[j + 2] if m2 else 0.0
            z3 += pz[j + 3] if m3 else 0.0
        for j in range(n4, nv):
            m0 = (flags[j] & INLIER) != 0
            s0 += d[j] * d[j] if m0 else 0.0
            z0 += pz[j] if m0 else 0.0
        ss_res = (s0 + s1) + (s2 + s3)
        sum_z = (z0 + z1) + (z2 + z3)
        if curve.family == KERNEL_POLY:
            qx = np.empty(n_inl)
            qz = np.empty(n_inl)
            q = 0
            for j in range(nv):
                qx[q] = P[j, 0]
                qz[q] = P[j, 1]
                q += 1 if (flags[j] & INLIER) != 0 else 0
            e = np.empty(n_inl)
            xf = np.empty(n_inl)
            _residuals(curve, prm, qx, qz, e, xf)
            ss_res = 0.0
            for j in range(n_inl):
                ss_res += e[j] * e[j]
    cnt = n_inl if n_inl > 0 else nv
    mean = sum_z / cnt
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
        t0 += y0 * y0 if (all_in or (flags[j] & INLIER) != 0) else 0.0
        t1 += y1 * y1 if (all_in or (flags[j + 1] & INLIER) != 0) else 0.0
        t2 += y2 * y2 if (all_in or (flags[j + 2] & INLIER) != 0) else 0.0
        t3 += y3 * y3 if (all_in or (flags[j + 3] & INLIER) != 0) else 0.0
    for j in range(n4, nv):
        y0 = pz[j] - mean
        t0 += y0 * y0 if (all_in or (flags[j] & INLIER) != 0) else 0.0
    ss_tot = (t0 + t1) + (t2 + t3)
    return math.nan if ss_tot == 0.0 else 1.0 - ss_res / ss_tot


@njit(**_JIT)
def r2_all(curve, prm, packed, flags, d, r2):
    """:func:`_r2` of every fitted profile into ``r2`` (NaN elsewhere). ``curve.family`` < 0:
    the distances' squares are the residuals' (a model on the numpy path)."""
    for i in range(packed.P.shape[0]):
        r2[i] = math.nan
        if packed.fitted[i]:
            nv = packed.nv[i]
            r2[i] = _r2(curve, prm[i], packed.P[i], nv, flags[i, :nv], d[i, :nv])


# ------------------------------------------------------------------ back to the rows
@njit(**_JIT)
def scatter_rows(flags, d, rows, packed, out):
    """Packed per-point flags and distances back to the input rows: ``out.inlier``,
    ``out.burr``, ``out.spike`` (which come in all False) and ``out.distance`` (NaN at the rows
    without a valid point, and everywhere in a profile not fitted)."""
    for i in range(flags.shape[0]):
        drow = out.distance[i]
        for j in range(drow.shape[0]):
            drow[j] = math.nan
        if not packed.fitted[i]:
            continue
        nv = packed.nv[i]
        for j in range(nv):
            r = rows[i, j]
            f = flags[i, j]
            out.inlier[i, r] = (f & INLIER) != 0
            out.burr[i, r] = (f & BURR) != 0
            out.spike[i, r] = (f & SPIKE) != 0
            drow[r] = d[i, j]


@njit(**_JIT)
def prm_from_kernel(family, deg, w, prm):
    """``prm`` (finish's parameters) of a kernel vector ``w`` (``run``'s ``params``): the model's
    own parameters, as :func:`deburr_lab.ransac.build_model` makes them (a line in the
    canonical form of :func:`deburr_lab.models.line_canonical`, operation by operation)."""
    if family == KERNEL_LINE:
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
    elif family == KERNEL_CIRCLE:
        prm[0] = w[0]
        prm[1] = w[1]
        prm[2] = w[2]
    else:
        for j in range(deg + 2):
            prm[j] = w[j]
        prm[deg + 2] = 1.0




@njit(**_JIT)
def prm_from_kernels(family, deg, W, which, prm):
    """:func:`prm_from_kernel` of the rows ``which`` of ``W`` into the same rows of ``prm``."""
    for k in range(which.shape[0]):
        i = which[k]
        prm_from_kernel(family, deg, W[i], prm[i])


@njit(**_JIT)
def normals_at(curve, prm, packed, dist, which, point, out):
    """``out[k]``: the model's own unit normal (``model.normal``) at the foot of point
    ``point[k]`` of profile ``which[k]``: a line's ``(cos phi, sin phi)``, a circle's unit vector
    from the centre (+z at the centre itself), a polynomial's ``(-f', 1) / |.|`` at the point's
    foot x (``dist.xfoot``)."""
    for k in range(which.shape[0]):
        i = which[k]
        j = point[k]
        p = prm[i]
        if curve.family == KERNEL_LINE:
            out[k, 0] = p[0]
            out[k, 1] = p[1]
        elif curve.family == KERNEL_CIRCLE:
            dx = packed.P[i, j, 0] - p[0]
            dz = packed.P[i, j, 1] - p[1]
            rho = math.hypot(dx, dz)
            if rho > 0:
                out[k, 0] = dx / rho
                out[k, 1] = dz / rho
            else:
                out[k, 0] = 0.0
                out[k, 1] = 1.0
        else:
            pl = _poly(p, curve.deg)
            f1 = _horner(pl.c1, pl.deg, (dist.xfoot[i, j] - pl.x0) / pl.scale)
            norm = math.sqrt(1.0 + f1 * f1)
            out[k, 0] = -f1 / norm
            out[k, 1] = 1.0 / norm


@njit(**_JIT)
def nearest_points(P, nv, target, out):
    """``out[i]``: the first of profile ``i``'s valid points whose x is nearest ``target[i]``
    (``argmin |x - target|``; 0 for a profile without points)."""
    for i in range(P.shape[0]):
        best = math.inf
        k = 0
        t = target[i]
        for j in range(nv[i]):
            dx = abs(P[i, j, 0] - t)
            if dx < best:
                best = dx
                k = j
        out[i] = k


@njit(**_JIT)
def count_flag(flags, nv, bit, out):
    """``out[i]``: the points of profile ``i`` (its first ``nv[i]``) with flag ``bit`` set."""
    for i in range(flags.shape[0]):
        c = 0
        for j in range(nv[i]):
            c += 1 if (flags[i, j] & bit) != 0 else 0
        out[i] = c
