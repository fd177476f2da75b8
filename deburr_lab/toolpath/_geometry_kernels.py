"""Compiled distance of points to a polyline (numba, cached on disk); imported by
:mod:`deburr_lab.toolpath.geometry` only.

:func:`polyline_distance` gives, for each point, what the numpy form in ``geometry`` computes -
the nearest vertex (the first of equal squared distances, as ``argmin``), then the nearer of its
two segments - with the same arithmetic, so the distances are the same to the bit. On a polyline
whose x never decreases (a graph, a dense nominal contour) the nearest vertex is searched
outwards from the point's x (a vertex ``dx`` away is at least ``dx`` away), so a point costs a
few vertices instead of all of them; on any other polyline every vertex is tried.

:func:`offset_path` is the cutter placement of :func:`deburr_lab.toolpath.cutter_path` on a line
or a polynomial graph, with numpy's arithmetic step by step (``linspace``, ``interp``, the pairwise
sum of a length, the median): ``tests/test_toolpath.py`` holds it against the numpy placement
(``tests/oracles/cutter_reference.py``).
"""
import math
from collections import namedtuple

import numpy as np
from numba import njit

from deburr_lab.numeric import pairwise_sum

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


# Vertices per block of the nearest-vertex search (each block's bounding box bounds its distance).
BLOCK = 64


@njit(**_JIT)
def _blocks(poly):
    """Bounding boxes ``(x lo, x hi, z lo, z hi)`` of the polyline's blocks of BLOCK vertices."""
    n = poly.shape[0]
    nb = (n + BLOCK - 1) // BLOCK
    box = np.empty((nb, 4))
    for b in range(nb):
        xl = math.inf
        xh = -math.inf
        zl = math.inf
        zh = -math.inf
        for j in range(b * BLOCK, min(n, (b + 1) * BLOCK)):
            xl = min(xl, poly[j, 0])
            xh = max(xh, poly[j, 0])
            zl = min(zl, poly[j, 1])
            zh = max(zh, poly[j, 1])
        box[b, 0] = xl
        box[b, 1] = xh
        box[b, 2] = zl
        box[b, 3] = zh
    return box


@njit(**_JIT)
def _nearest_vertex(px, pz, poly, box):
    """Index of the first vertex at the smallest squared distance ``dx**2 + dz**2`` (numpy's
    ``argmin`` of them): the block whose box is nearest first, then every block whose box could
    still hold a nearer vertex (or an equal one earlier in the polyline)."""
    nb = box.shape[0]
    lb = np.empty(nb)
    first = 0
    for b in range(nb):
        lb[b] = _block_bound(px, pz, box, b)
        if lb[b] < lb[first]:
            first = b
    best, k = _scan_block(px, pz, poly, first, math.inf, 0)
    for b in range(nb):
        if b == first or lb[b] > best:
            continue
        if lb[b] == best and b * BLOCK > k:
            continue
        best, k = _scan_block(px, pz, poly, b, best, k)
    return k


@njit(**_JIT)
def _scan_block(px, pz, poly, b, best, k):
    """Block ``b``'s vertices into the running nearest ``(best, k)`` (the smaller squared
    distance, then the smaller index)."""
    for j in range(b * BLOCK, min(poly.shape[0], (b + 1) * BLOCK)):
        dx = poly[j, 0] - px
        dz = poly[j, 1] - pz
        d2 = dx * dx + dz * dz
        if d2 < best or (d2 == best and j < k):
            best = d2
            k = j
    return best, k


@njit(**_JIT)
def _block_bound(px, pz, box, b):
    dx = max(box[b, 0] - px, 0.0, px - box[b, 1])
    dz = max(box[b, 2] - pz, 0.0, pz - box[b, 3])
    return dx * dx + dz * dz


@njit(**_JIT)
def _nearest_vertex_sorted(px, pz, poly, box):
    """:func:`_nearest_vertex` (the same vertex) on a polyline whose x never decreases: the
    blocks visited outwards from the one at the point's x, nearer x gap first, each side left
    once its x gap alone exceeds the nearest squared distance found (the blocks beyond are
    farther in x still). A dense contour of ~16,000 vertices: a few blocks a point instead of a
    bound for each of its ~250 (cutter centres 3 mm off the contour: 1.6 -> ~0.2 us)."""
    nb = box.shape[0]
    a = 0
    c = nb - 1
    while a < c:                    # the first block whose x reaches px
        mid = (a + c) // 2
        if box[mid, 1] < px:
            a = mid + 1
        else:
            c = mid
    best, k = _scan_block(px, pz, poly, a, math.inf, 0)
    left = a - 1
    right = a + 1
    while left >= 0 or right < nb:
        gl = px - box[left, 1] if left >= 0 else math.inf
        gr = box[right, 0] - px if right < nb else math.inf
        gl = max(gl, 0.0)
        gr = max(gr, 0.0)
        if gl <= gr:
            if gl * gl > best:
                left = -1
                continue
            b = left
            left -= 1
        else:
            if gr * gr > best:
                right = nb
                continue
            b = right
            right += 1
        lb = _block_bound(px, pz, box, b)
        if lb > best or (lb == best and b * BLOCK > k):
            continue
        best, k = _scan_block(px, pz, poly, b, best, k)
    return k


@njit(**_JIT)
def polyline_distance(points, poly, out):
    """``out[k]``: distance of ``points[k]`` to the polyline ``poly`` (P >= 2 vertices)."""
    n = poly.shape[0]
    box = _blocks(poly)
    rising = True
    falling = True
    for j in range(n - 1):
        if not poly[j + 1, 0] >= poly[j, 0]:
            rising = False
        if not poly[j + 1, 0] <= poly[j, 0]:
            falling = False
    # x falling (a circle's arc evaluated by increasing angle): the sorted search on the mirror
    # image x -> -x, whose squared distances are the same to the bit (-a - -b == -(a - b)),
    # so the same vertex
    mirror = poly
    mbox = box
    sign = 1.0
    if falling and not rising:
        mirror = poly.copy()
        for j in range(n):
            mirror[j, 0] = -poly[j, 0]
        mbox = _blocks(mirror)
        sign = -1.0
    for k in range(points.shape[0]):
        px = points[k, 0]
        pz = points[k, 1]
        if (rising or falling) and math.isfinite(px) and math.isfinite(pz):
            idx = _nearest_vertex_sorted(sign * px, pz, mirror, mbox)
        else:
            idx = _nearest_vertex(px, pz, poly, box)
        lo = min(max(idx - 1, 0), n - 2)
        hi = min(max(idx, 0), n - 2)
        d_lo = _segment_distance(px, pz, poly[lo, 0], poly[lo, 1], poly[lo + 1, 0],
                                 poly[lo + 1, 1])
        d_hi = _segment_distance(px, pz, poly[hi, 0], poly[hi, 1], poly[hi + 1, 0],
                                 poly[hi + 1, 1])
        out[k] = min(d_lo, d_hi)


# ------------------------------------------------------------------ the cutter on a line or graph
#: A straight line, a polynomial graph or a circle, as the cutter placement reads it: ``kind`` 0 (line:
#: unit normal ``(nx, nz)``, ``rho``, its fitted ``t`` range ``t0, t1`` when ``has_t``) or 1
#: (graph: ``c0`` the coefficients of f and ``c1`` of f' in ``t = (x - x0) / scale``).
#: ``kind`` 2: a circle, centre ``(xc, zc)``, radius ``r``, evaluated on ``Circle.evaluate``'s
#: grid of angles (``coarse``: ``models.conic.ARC_COARSE``).
Shape = namedtuple("Shape", ["kind", "c0", "c1", "x0", "scale", "nx", "nz", "rho", "t0", "t1",
                             "has_t", "xc", "zc", "r", "coarse"])
#: The placement: the side of the sensor ``sign``, cutter ``radius``, pose ``step``, ``lead``,
#: ``whole`` contour or only ``ranges``, gouge ``tol``, the dense polyline's vertex ``spacing``.
Cut = namedtuple("Cut", ["sign", "radius", "step", "lead", "whole", "tol", "spacing"])

# Status of offset_path.
PATH_OK = 0
PATH_NOT_ON_CURVE = 1       # the evaluated curve misses the feet: the caller's numpy path
PATH_POINT = 2              # the contour is one point: the caller's numpy path


@njit(**_JIT)
def _horner(c, t):
    """``sum_k c[k] t**k`` by Horner's rule (``Polynomial._eval``'s order)."""
    out = c[c.shape[0] - 1]
    for j in range(c.shape[0] - 2, -1, -1):
        out *= t
        out += c[j]
    return out


@njit(**_JIT)
def _linspace(start, stop, num, out):
    """``numpy.linspace(start, stop, num)`` into ``out[:num]`` (its arithmetic)."""
    div = num - 1
    delta = stop - start
    if div > 0:
        step = delta / div
        if step == 0:
            for i in range(num):
                out[i] = (i / div) * delta + start
        else:
            for i in range(num):
                out[i] = i * step + start
        out[num - 1] = stop
    elif num == 1:
        out[0] = 0.0 * delta + start


@njit(**_JIT)
def _circle_at(shape, t, out, i):
    """``Circle._param_points``: the point at angle ``t`` into ``out[i]``."""
    out[i, 0] = shape.xc + shape.r * math.cos(t)
    out[i, 1] = shape.zc + shape.r * math.sin(t)


@njit(**_JIT)
def _radial(shape, px, pz):
    """``Circle._radial``'s unit vector from the centre to ``(px, pz)`` (+z at the centre)."""
    dx = px - shape.xc
    dz = pz - shape.zc
    rho = math.hypot(dx, dz)
    if rho > 0:
        return dx / rho, dz / rho
    return 0.0, 1.0


@njit(**_JIT)
def _circle_grid(shape, lo, hi, size, stride):
    """The elements of ``ClosedCurve._arc_ends``' grid of ``size`` angles ``2 pi k / size``, in
    angle order: ``(start, length, inside, z)`` - every ``stride``-th angle, the interval to the
    next one decided (all inside or all outside the x range ``[lo, hi]``) when its ends are
    further than twice the longest coarse chord inside (outside), else its angles one by one."""
    step = 2 * math.pi / size
    nc = (size + stride - 1) // stride
    pc = np.empty((nc, 2))
    for q in range(nc):
        _circle_at(shape, (q * stride) * step, pc, q)
    total = nc if stride == 1 else size
    start = np.empty(total, np.int64)
    length = np.empty(total, np.int64)
    inside = np.empty(total, np.bool_)
    z = np.empty(total)
    if stride == 1:
        for q in range(nc):
            start[q] = q
            length[q] = 1
            inside[q] = pc[q, 0] >= lo and pc[q, 0] <= hi
            z[q] = pc[q, 1]
        return start, length, inside, z, nc
    margin = 0.0
    for q in range(nc):
        nq = (q + 1) % nc
        h = math.hypot(pc[nq, 0] - pc[q, 0], pc[nq, 1] - pc[q, 1])
        if h > margin:
            margin = h
    margin = 2.0 * margin
    one = np.empty((1, 2))
    e = 0
    for q in range(nc):
        nq = (q + 1) % nc
        k0 = q * stride
        span = (size if q == nc - 1 else (q + 1) * stride) - k0
        x0 = min(pc[q, 0], pc[nq, 0])
        x1 = max(pc[q, 0], pc[nq, 0])
        sure = (x0 - margin >= lo) and (x1 + margin <= hi)
        unsure = (not sure) and (x1 + margin >= lo) and (x0 - margin <= hi)
        if not unsure:
            start[e] = k0
            length[e] = span
            inside[e] = sure
            z[e] = pc[q, 1]
            e += 1
            continue
        for j in range(span):
            _circle_at(shape, (k0 + j) * step, one, 0)
            start[e] = k0 + j
            length[e] = 1
            inside[e] = one[0, 0] >= lo and one[0, 0] <= hi
            z[e] = one[0, 1]
            e += 1
    return start, length, inside, z, e


@njit(**_JIT)
def _circle_ends(shape, lo, hi, size, stride):
    """``ClosedCurve._arc_ends``: ``(status, ta, tb)``, status 0 (no grid angle inside the x
    range), 1 (all inside) or 2 (the highest run of inside elements, mean z weighted by the
    elements' lengths, the first of equal ones: its first and last grid angles)."""
    start, length, inside, z, ne = _circle_grid(shape, lo, hi, size, stride)
    begin = -1
    n_in = 0
    for p in range(ne):
        if inside[p]:
            n_in += 1
        elif begin < 0:
            begin = p
    if n_in == 0:
        return 0, 0.0, 0.0
    if n_in == ne:
        return 1, 0.0, 0.0
    wz = np.empty(ne)
    found = False
    best = 0.0
    ba = 0
    bb = 0
    p = 0
    while p < ne:
        if not inside[(begin + p) % ne]:
            p += 1
            continue
        a = p
        w = 0
        m = 0
        while p < ne and inside[(begin + p) % ne]:
            q = (begin + p) % ne
            wz[m] = length[q] * z[q]
            w += length[q]
            m += 1
            p += 1
        mean = pairwise_sum(wz, m) / w
        if not found or mean > best:        # (Python's max: the first of equal keys)
            found = True
            best = mean
            ba = a
            bb = p
    step = 2 * math.pi / size
    ka = start[(begin + ba) % ne]
    last = (begin + bb - 1) % ne
    kb = start[last] + length[last] - 1
    ta = ka * step
    tb = kb * step
    if tb < ta:
        tb += 2 * math.pi
    return 2, ta, tb


@njit(**_JIT)
def _evaluate(shape, lo, hi, n):
    """``model.evaluate(x_range=(lo, hi), n)``: (n, 2) points of the line or graph; a circle's
    upper arc over the range ((0, 2) where no grid angle is inside it)."""
    if shape.kind == 2:
        size = 16 * n
        status, ta, tb = _circle_ends(shape, lo, hi, size, max(1, size // shape.coarse))
        if status == 0:
            return np.empty((0, 2))
        if status == 1:
            ta, tb = 0.0, 2 * math.pi
        t = np.empty(n)
        _linspace(ta, tb, n, t)
        pts = np.empty((n, 2))
        for i in range(n):
            _circle_at(shape, t[i], pts, i)
        return pts
    out = np.empty((n, 2))
    t = np.empty(n)
    if shape.kind == 0:
        dx = shape.nz                   # direction (sin phi, -cos phi)
        dz = -shape.nx
        fx = shape.rho * shape.nx
        fz = shape.rho * shape.nz
        if abs(dx) > 1e-6:
            _linspace((lo - fx) / dx, (hi - fx) / dx, n, t)
        elif shape.has_t:
            _linspace(shape.t0, shape.t1, n, t)
        else:
            _linspace(-1.0, 1.0, n, t)
        for i in range(n):
            out[i, 0] = fx + t[i] * dx
            out[i, 1] = fz + t[i] * dz
    else:
        _linspace(lo, hi, n, t)
        for i in range(n):
            out[i, 0] = t[i]
            out[i, 1] = _horner(shape.c0, (t[i] - shape.x0) / shape.scale)
    return out


@njit(**_JIT)
def _length(poly):
    """``numpy.sum(numpy.hypot(*numpy.diff(poly, axis=0).T))``."""
    n = poly.shape[0] - 1
    seg = np.empty(max(n, 0))
    for i in range(n):
        seg[i] = math.hypot(poly[i + 1, 0] - poly[i, 0], poly[i + 1, 1] - poly[i, 1])
    return pairwise_sum(seg, n)


@njit(**_JIT)
def _knot(x, xp, j):
    """The last knot ``<= x`` of the sorted ``xp``, searched forwards from knot ``j`` (the
    targets of a resampling increase)."""
    n = xp.shape[0]
    j = max(j, 0)
    while j + 1 < n and xp[j + 1] <= x:
        j += 1
    return j


@njit(**_JIT)
def _interp(x, xp, fp, j):
    """``numpy.interp(x, xp, fp)`` of one value at knot ``j`` (:func:`_knot`; numpy's rules at
    the ends and on a knot)."""
    n = xp.shape[0]
    if x != x:
        return x
    if x < xp[0]:
        return fp[0]
    if x > xp[n - 1]:
        return fp[n - 1]
    if j == n - 1 or xp[j] == x:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    res = slope * (x - xp[j]) + fp[j]
    if res != res:
        res = slope * (x - xp[j + 1]) + fp[j + 1]
        if res != res and fp[j] == fp[j + 1]:
            res = fp[j]
    return res


@njit(**_JIT)
def _resample(poly, step):
    """``geometry.resample``: points every ``step`` of arc length (both ends kept)."""
    n = poly.shape[0]
    s = np.empty(n)
    s[0] = 0.0
    acc = 0.0
    for i in range(n - 1):
        acc += math.hypot(poly[i + 1, 0] - poly[i, 0], poly[i + 1, 1] - poly[i, 1])
        s[i + 1] = acc
    if s[n - 1] <= 0:
        return poly[:1].copy()
    k = max(int(math.floor(s[n - 1] / step + 1e-9)), 1)
    extra = 1 if s[n - 1] - k * step > 1e-9 else 0
    m = k + 1 + extra
    out = np.empty((m, 2))
    xs = poly[:, 0].copy()
    zs = poly[:, 1].copy()
    j = 0
    for i in range(k + 1):
        target = i * step
        j = _knot(target, s, j)
        out[i, 0] = _interp(target, s, xs, j)
        out[i, 1] = _interp(target, s, zs, j)
    if extra:
        j = _knot(s[n - 1], s, j)
        out[m - 1, 0] = _interp(s[n - 1], s, xs, j)
        out[m - 1, 1] = _interp(s[n - 1], s, zs, j)
    return out


@njit(**_JIT)
def resample(poly, step):
    """``poly`` (P, 2), P >= 2, resampled every ``step`` of arc length (both ends kept):
    ``geometry.resample``."""
    return _resample(poly, step)


@njit(**_JIT)
def _median(v):
    """``numpy.median`` of ``v``: the middle value, or the mean of the two middle ones."""
    w = np.sort(v)
    m = w.shape[0]
    return w[m // 2] if m % 2 else (w[m // 2 - 1] + w[m // 2]) / 2


@njit(**_JIT)
def _on_curve(shape, poly, feet, length):
    """``dense_nominal``'s test: the median distance of 64 of the feet (evenly spread) to the
    polyline is below 1e-6 of its length (the evaluated arc is the one the feet are on)."""
    nf = feet.shape[0]
    k = min(nf, 64)
    probe = np.empty(k)
    _linspace(0.0, nf - 1.0, k, probe)
    near = np.empty((k, 2))
    for i in range(k):
        j = int(probe[i])
        near[i, 0] = feet[j, 0]
        near[i, 1] = feet[j, 1]
    d = np.empty(k)
    if shape.kind == 0:
        n = poly.shape[0]
        for i in range(k):
            d[i] = _segment_distance(near[i, 0], near[i, 1], poly[0, 0], poly[0, 1],
                                     poly[n - 1, 0], poly[n - 1, 1])
    else:
        polyline_distance(near, poly, d)
    return _median(d) < 1e-6 * max(1.0, length)


@njit(**_JIT)
def offset_path(shape, cut, feet, ranges):
    """The cutter path of :func:`deburr_lab.toolpath.cutter_path` on a line, a graph or a
    circle, for
    the profile points' feet ``feet`` (K, 2): the contour sampled every ``cut.step`` of arc
    length on its dense polyline over the feet's x extent (points snapped onto the curve), the
    normals turned to the sensor, the poses within ``ranges`` (R, 2) +- ``cut.lead`` (or all),
    the centres ``foot + r n``, those closer than ``r - tol`` to the contour removed.

    Returns ``(status, feet, normals, centres, clipped, lo, hi)``; ``status`` PATH_OK, or
    PATH_NOT_ON_CURVE / PATH_POINT where the caller places the cutter in numpy."""
    empty = np.empty((0, 2))
    lo = math.inf
    hi = -math.inf
    for j in range(feet.shape[0]):
        lo = min(lo, feet[j, 0])
        hi = max(hi, feet[j, 0])
    if hi - lo < 1e-9:
        return PATH_POINT, empty, empty, empty, 0, lo, hi
    probe = _evaluate(shape, lo, hi, 400)
    if probe.shape[0] < 2:
        return PATH_NOT_ON_CURVE, empty, empty, empty, 0, lo, hi
    length = _length(probe)
    n = int(min(max(math.ceil(length / cut.spacing) + 1, 400), 200_000))
    dense = _evaluate(shape, lo, hi, n)
    if dense.shape[0] < 2 or not _on_curve(shape, dense, feet, length):
        return PATH_NOT_ON_CURVE, empty, empty, empty, 0, lo, hi
    if dense[0, 0] > dense[n - 1, 0]:
        dense = dense[::-1].copy()
    pts = _resample(dense, cut.step)
    m = pts.shape[0]
    foot = np.empty((m, 2))
    nrm = np.empty((m, 2))
    for i in range(m):
        if shape.kind == 0:
            r = (pts[i, 0] * shape.nx + pts[i, 1] * shape.nz) - shape.rho
            foot[i, 0] = pts[i, 0] - r * shape.nx
            foot[i, 1] = pts[i, 1] - r * shape.nz
            ax = shape.nx
            az = shape.nz
        elif shape.kind == 2:
            # Circle.project (c + r u), then Circle.normal at that foot (its own u)
            ux, uz = _radial(shape, pts[i, 0], pts[i, 1])
            foot[i, 0] = shape.xc + shape.r * ux
            foot[i, 1] = shape.zc + shape.r * uz
            ax, az = _radial(shape, foot[i, 0], foot[i, 1])
        else:
            t = (pts[i, 0] - shape.x0) / shape.scale
            foot[i, 0] = pts[i, 0]
            foot[i, 1] = _horner(shape.c0, t)
            f1 = _horner(shape.c1, t)
            norm = math.sqrt(1.0 + f1 * f1)
            ax = -f1 / norm
            az = 1.0 / norm
        ax = cut.sign * ax
        az = cut.sign * az
        length_n = math.sqrt(ax * ax + az * az)
        nrm[i, 0] = ax / length_n
        nrm[i, 1] = az / length_n
    keep = np.zeros(m, np.bool_)
    for i in range(m):
        if cut.whole:
            keep[i] = True
            continue
        for q in range(ranges.shape[0]):
            if (foot[i, 0] >= ranges[q, 0] - cut.lead - 1e-9
                    and foot[i, 0] <= ranges[q, 1] + cut.lead + 1e-9):
                keep[i] = True
    k = 0
    for i in range(m):
        if keep[i]:
            foot[k] = foot[i]
            nrm[k] = nrm[i]
            k += 1
    foot = foot[:k]
    nrm = nrm[:k]
    centres = np.empty((k, 2))
    for i in range(k):
        centres[i, 0] = foot[i, 0] + cut.radius * nrm[i, 0]
        centres[i, 1] = foot[i, 1] + cut.radius * nrm[i, 1]
    clearance = np.empty(k)
    if shape.kind == 0:
        for i in range(k):
            clearance[i] = abs((centres[i, 0] * shape.nx + centres[i, 1] * shape.nz) - shape.rho)
    elif k:
        polyline_distance(centres, dense, clearance)
    fine = 0
    for i in range(k):
        if clearance[i] >= cut.radius - cut.tol:
            foot[fine] = foot[i]
            nrm[fine] = nrm[i]
            centres[fine] = centres[i]
            fine += 1
    return PATH_OK, foot[:fine].copy(), nrm[:fine].copy(), centres[:fine].copy(), k - fine, lo, hi
