"""Compiled per-profile steps of :mod:`deburr_lab.fastscan` (numba, cached on disk).

Private to :mod:`deburr_lab.fastscan`. Two calls per profile besides the RANSAC loop itself
(:func:`deburr_lab._ransac_kernels.run`, called from Python so that its own cache stays the
only compiled copy of it):

- :func:`gather`: the valid rows of profile ``i`` of a scan -> contiguous points + row numbers;
- :func:`finish`: from the fitted model (family parameters, see below) and the fit's inlier
  mask, everything the scan's NPZ needs: the oriented distances (rounded to 1 nm as the NPZ
  writer does), the automatic epsilon, the exceedance chains and burr mask, the longest run,
  the burr count and the fit's r2, written straight into the rows of the (N, M) output arrays.

The arithmetic follows the reference implementation operation by operation
(:meth:`deburr_lab.models.Line.residuals`, :meth:`Polynomial.residuals` with its Newton foot
points - the same iteration cap and the same scan-wide stopping rule per call -,
:meth:`Circle.residuals`, :func:`deburr_lab.burrs.detect_burrs`,
:func:`deburr_lab.pipeline._r_squared`); only sums (mean, SS_tot) run in sequential instead of
numpy's pairwise order (a difference of ~1e-16 relative).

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

_JIT = dict(cache=True, nogil=True, fastmath=False)


@njit(**_JIT)
def gather(X, Z, V, i, k, P, rows):
    """Valid rows (``V`` and finite x, z) of the first ``k`` rows of profile ``i`` into
    ``P[:nv]`` (x, z) and ``rows[:nv]``; returns ``nv``."""
    nv = 0
    for j in range(k):
        x = X[i, j]
        z = Z[i, j]
        if V[i, j] and math.isfinite(x) and math.isfinite(z):
            P[nv, 0] = x
            P[nv, 1] = z
            rows[nv] = j
            nv += 1
    return nv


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


# ------------------------------------------------------------------ one profile's outputs
@njit(**_JIT)
def finish(family, deg, prm, P, nv, rows, mask, sx, sz, has_sensor, eps_auto, eps_user, k_eps,
           precision, mad_to_sigma, max_gap, min_points, iters, xtol, inl_row, burr_row,
           dist_row):
    """Distances, epsilon, burrs and r2 of one fitted profile (see the module docstring).

    Parameters
    ----------
    P : (>= nv, 2) float64
        Valid points in ``P[:nv]``; ``rows[:nv]`` their input rows.
    mask : (nv,) bool
        The fit's inliers.
    sx, sz, has_sensor : sensor position (ignored when not ``has_sensor``: the default sensor).
    eps_auto, eps_user : automatic epsilon, or the user's value.
    inl_row, burr_row, dist_row : (M,) outputs (rows not written stay as they are).

    Returns
    -------
    status, sign, sensor x, sensor z, eps, sigma, longest run, n_burrs, r2
    """
    px = P[:nv, 0].copy()
    pz = P[:nv, 1].copy()
    if not has_sensor:
        # burrs.default_sensor: (mean x, max z + max(x span, z span, 10 mm))
        sxs = 0.0
        xlo = math.inf
        xhi = -math.inf
        zlo = math.inf
        zhi = -math.inf
        for j in range(nv):
            sxs += px[j]
            xlo = min(xlo, px[j])
            xhi = max(xhi, px[j])
            zlo = min(zlo, pz[j])
            zhi = max(zhi, pz[j])
        span = max(xhi - xlo, zhi - zlo, 10.0)
        sx = sxs / nv
        sz = zhi + span
    one_x = np.empty(1)
    one_z = np.empty(1)
    one = np.empty(1)
    one_x[0] = sx
    one_z[0] = sz
    _residuals(family, deg, prm, one_x, one_z, iters, xtol, one)
    v = one[0]
    if not math.isfinite(v) or abs(v) < 1e-12:
        return SENSOR_ON_BOUNDARY, 0, sx, sz, 0.0, 0.0, 0, 0, math.nan
    sign = 1 if v > 0 else -1
    res = np.empty(nv)
    _residuals(family, deg, prm, px, pz, iters, xtol, res)
    d = np.empty(nv)
    n_inl = 0
    for j in range(nv):
        d[j] = sign * res[j]
        if mask[j]:
            n_inl += 1
    # robust scale of the inliers' distances (all of them when there is no inlier)
    tmp = np.empty(nv)
    nt = 0
    for j in range(nv):
        if (n_inl == 0 or mask[j]) and math.isfinite(d[j]):
            tmp[nt] = d[j]
            nt += 1
    sigma = 0.0
    if nt > 0:
        med = np.median(tmp[:nt])
        for j in range(nt):
            tmp[j] = abs(tmp[j] - med)
        sigma = mad_to_sigma * np.median(tmp[:nt])
    if eps_auto:
        eps = k_eps * (sigma if not precision > sigma else precision)
    else:
        eps = eps_user
    # exceedance chains (gaps of <= max_gap points below eps merged); >= min_points: a burr
    burr = np.zeros(nv, np.bool_)
    longest = 0
    n_burrs = 0
    j = 0
    while j < nv:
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
                    burr[q] = True
                    run += 1
                    if run > longest:
                        longest = run
                else:
                    run = 0
        j = last + 1
    # r2 on the inliers (all points when there is none): orthogonal residuals, observed z
    if n_inl > 0:
        qx = np.empty(n_inl)
        qz = np.empty(n_inl)
        q = 0
        for j in range(nv):
            if mask[j]:
                qx[q] = px[j]
                qz[q] = pz[j]
                q += 1
        if family == FAMILY_POLY:
            e = np.empty(n_inl)
            _residuals(family, deg, prm, qx, qz, iters, xtol, e)
        else:
            e = np.empty(n_inl)
            q = 0
            for j in range(nv):
                if mask[j]:
                    e[q] = res[j]
                    q += 1
    else:
        qx = px
        qz = pz
        e = res
    m = qz.shape[0]
    mean = 0.0
    for j in range(m):
        mean += qz[j]
    mean /= m
    ss_tot = 0.0
    ss_res = 0.0
    for j in range(m):
        y = qz[j] - mean
        ss_tot += y * y
        ss_res += e[j] * e[j]
    r2 = math.nan if ss_tot == 0.0 else 1.0 - ss_res / ss_tot
    for j in range(nv):
        r = rows[j]
        inl_row[r] = mask[j]
        burr_row[r] = burr[j]
        dist_row[r] = np.rint(d[j] * 1e6) / 1e6
    return OK, sign, sx, sz, eps, sigma, longest, n_burrs, r2
