"""The pure-numpy two-line corner fit: the test oracle of deburr_lab.fit.corner.fit_corner
(same steps in the same order, the same CornerResult up to float rounding).

The algorithm, step by step (``fit_corner``'s docstring has the why):

1. face A: a RANSAC line on all points (automatic or given threshold);
2. face A must be the top of its own x-span: when the points above it inside its 2-98 % x-span
   hold a line with >= 30 % of its inliers spanning >= half of that span, A was clutter (a
   multipath ghost under the surface); that line's points are then fitted again as face A;
3. face B is searched on the points off face A *beside* its x-span, the larger side first (seen
   from the sensor the surface is a function of x: whatever lies inside A's span, above or below
   it, is burr or clutter); a candidate is rejected when it is parallel to A, clutter (the same
   top test), or the lines meet too far from the data or not as two rays; a rejected
   candidate's inliers leave the side and the next is fitted (``max_candidates`` in all); the
   two faces must hold >= 30 % of the points;
4. joint refinement: every point is given to the nearer of the two rays (within the threshold)
   and both lines are refitted (total least squares) while the two-ray MSAC cost drops;
5. vertex covariance from the final faces;
6. no corner: a fallback model, said in ``fallback`` - the CAD nominal when given, else the
   single face when it holds most of the points ("line"), else a RANSAC polynomial ("poly3").
"""
from __future__ import annotations

import math

import numpy as np

from deburr_lab.fit.consensus import check_points, ransac
from deburr_lab.fit.corner import (
    CORNER_FALLBACK_POLY,
    CORNER_GAP_FRACTION,
    CORNER_GAP_MIN,
    CORNER_LINE_FALLBACK,
    CORNER_MIN_SHARE,
    CORNER_MIN_SIN,
    CORNER_RAY_FRACTION,
    CORNER_REFINE_ROUNDS,
    CORNER_TOP_BIN_POINTS,
    CORNER_TOP_MAX_BINS,
    CORNER_TOP_MIN_BINS,
    CORNER_TOP_COVER,
    CORNER_TOP_FRACTION,
    CornerResult,
)
from deburr_lab.fit.threshold import take_rows
from deburr_lab.models.base import PARALLEL_TOL
from deburr_lab.models.corner import Corner
from deburr_lab.models.line import Line


def _thin(a, k=256):
    """Every m-th element so that about k remain (quantiles of a face from a subsample)."""
    step = max(1, a.shape[0] // k)
    return a[::step]


def _span(x):
    """2-98 % range of x (order statistics of the thinned values)."""
    t = np.sort(_thin(x))
    m = t.shape[0] - 1
    return float(t[int(0.02 * m)]), float(t[int(math.ceil(0.98 * m))])


def _abr(line):
    """``(a, b, r)``: the line ``a x + b z = r`` with its unit normal ``(a, b)``."""
    return math.cos(line.phi), math.sin(line.phi), line.rho


def _vertex(l1, l2):
    """Intersection of two lines, or None when parallel (``|det| <= PARALLEL_TOL``, as
    ``Line.intersect``): ``n1 . v = r1, n2 . v = r2`` by LU with partial pivoting, written out
    (the kernel's operations, so both give the same bits)."""
    a1, b1, r1 = _abr(l1)
    a2, b2, r2 = _abr(l2)
    if abs(a1 * b2 - b1 * a2) <= PARALLEL_TOL:
        return None
    p00, p01, q0, p10, p11, q1 = a1, b1, r1, a2, b2, r2
    if abs(a2) > abs(a1):
        p00, p01, q0, p10, p11, q1 = a2, b2, r2, a1, b1, r1
    f = p10 / p00
    vz = (q1 - f * q0) / (p11 - f * p01)
    vx = (q0 - p01 * vz) / p00
    return np.array([vx, vz])


def _ray(line, pts, v):
    """Direction ``(dx, dz)`` of the ray from ``v`` along ``line`` towards most of ``pts``; the
    fraction of ``pts`` strictly on that side; and the distance from ``v`` to the nearest."""
    a, b, _ = _abr(line)
    dx, dz = b, -a
    t = (pts[:, 0] - v[0]) * dx + (pts[:, 1] - v[1]) * dz
    side = 1.0 if np.count_nonzero(t >= 0) * 2 >= t.shape[0] else -1.0
    frac = float(np.count_nonzero(t * side > 0)) / max(t.shape[0], 1)
    ex = pts[:, 0] - v[0]
    ez = pts[:, 1] - v[1]
    near = math.sqrt(float(np.min(ex * ex + ez * ez))) if pts.shape[0] else math.inf
    return (side * dx, side * dz), frac, near


def _top_test(pts, cand_mask, line, pool, thr, need, gen, kw, top_fraction=CORNER_TOP_FRACTION):
    """Is the candidate (inliers ``cand_mask`` of all points) clutter under a surface?

    The points of ``pool`` (bool over all points) that are not its inliers, lie inside its
    2-98 % x-span and more than ``thr`` above it: when they hold a line with >= 30 % of its
    inliers that has points in >= 30 % of the candidate's own bins (:func:`_occupancy`), yes.
    Returns ``(clutter, top_fit_or_None, iterations, above)``.
    """
    x = pts[:, 0]
    lo, hi = _span(x[cand_mask])
    a, b, r = _abr(line)
    res = x * a + pts[:, 1] * b - r     # (Line.residuals, as the kernel computes it)
    above = pool & ~cand_mask & (x >= lo) & (x <= hi) & (res > thr)
    n_c = int(np.count_nonzero(cand_mask))
    if np.count_nonzero(above) < max(need, top_fraction * n_c):
        return False, None, 0, above
    sub = take_rows(pts, above)
    top = ransac(sub, "line", threshold=thr, rng=gen, **kw)
    if not (top and top.n_inliers >= top_fraction * n_c):
        return False, top, top.iterations, above
    bins = min(max(n_c // CORNER_TOP_BIN_POINTS, CORNER_TOP_MIN_BINS), CORNER_TOP_MAX_BINS)
    occ_top = _occupancy(sub[top.inliers, 0], lo, hi, bins)
    occ_cand = _occupancy(x[cand_mask], lo, hi, bins)
    shared = int(np.count_nonzero(occ_top & occ_cand))
    return bool(shared >= CORNER_TOP_COVER * np.count_nonzero(occ_cand)), top, top.iterations, above


def _occupancy(x, lo, hi, bins):
    """(bins,) bool: which of ``bins`` equal bins of ``[lo, hi]`` hold at least one of ``x``.

    A line above a candidate face that shares most of its bins lies over it where the candidate
    itself was seen: a surface over a multipath ghost, whose points interleave with its own.
    Burrs replace the surface where they stand (one reading per sensor column): their tops share
    only their edge bins with it, however many burrs line up along the face."""
    occ = np.zeros(bins, bool)
    if hi > lo:
        k = np.floor((x - lo) * (bins / (hi - lo))).astype(np.int64)
        occ[k[(k >= 0) & (k < bins)]] = True
    return occ


def _tls(pts):
    """Total least squares line through ``pts`` in closed form: ``(a, b, r)`` or None."""
    n = pts.shape[0]
    if n < 2:
        return None
    cx = float(np.sum(pts[:, 0])) / n
    cz = float(np.sum(pts[:, 1])) / n
    qx = pts[:, 0] - cx
    qz = pts[:, 1] - cz
    sxx = float(qx @ qx)
    szz = float(qz @ qz)
    sxz = float(qx @ qz)
    if sxx + szz <= 0.0:
        return None
    alpha = 0.5 * math.atan2(2.0 * sxz, sxx - szz)   # direction of the largest spread
    a, b = -math.sin(alpha), math.cos(alpha)
    return a, b, a * cx + b * cz


def _assign(pts, v, u1, u2, l1, l2, thr):
    """(cost, m1, m2): points within ``thr`` of the nearer ray (ties to ray 1); the two-ray MSAC
    cost. Squared distances: to the line beside a ray, to the vertex behind it."""
    ex = pts[:, 0] - v[0]
    ez = pts[:, 1] - v[1]
    e2 = ex * ex + ez * ez
    q = []
    for u, line in ((u1, l1), (u2, l2)):
        a, b, _ = _abr(line)
        t = ex * u[0] + ez * u[1]
        r = ex * a + ez * b
        q.append(np.where(t >= 0.0, r * r, e2))
    q1, q2 = q
    d = np.minimum(q1, q2)
    t2 = thr * thr
    inl = d < t2
    m1 = inl & (q1 <= q2)
    m2 = inl & (q2 < q1)
    cost = float(np.sum(np.where(inl, d, t2)))
    return cost, m1, m2


def _toward(line, pts, v):
    """Direction of the ray from ``v`` along ``line`` towards the centroid of ``pts`` (its
    face's points after an assignment: all on that side but for the noise at the vertex)."""
    a, b, _ = _abr(line)
    dx, dz = b, -a
    n = pts.shape[0]
    t = (float(np.sum(pts[:, 0])) / n - v[0]) * dx + (float(np.sum(pts[:, 1])) / n - v[1]) * dz
    side = 1.0 if t >= 0.0 else -1.0
    return (side * dx, side * dz)


def _refine(pts, l1, l2, v, u1, u2, thr, rounds):
    """Joint refinement of the two faces (step 4): returns ``(l1, l2, v, u1, u2, m1, m2)``.
    A round is kept when it lowers the two-ray cost; the rounds end once the faces' point
    counts move by at most max(2, 0.2 %)."""
    cost, m1, m2 = _assign(pts, v, u1, u2, l1, l2, thr)
    c1, c2 = int(np.count_nonzero(m1)), int(np.count_nonzero(m2))
    for _ in range(rounds):
        if c1 < 2 or c2 < 2:
            break
        f1 = _tls(take_rows(pts, m1))
        f2 = _tls(take_rows(pts, m2))
        if f1 is None or f2 is None:
            break
        g1 = Line(math.atan2(f1[1], f1[0]), f1[2])
        g2 = Line(math.atan2(f2[1], f2[0]), f2[2])
        w = _vertex(g1, g2)
        if w is None:
            break
        w1 = _toward(g1, take_rows(pts, m1), w)
        w2 = _toward(g2, take_rows(pts, m2), w)
        c, n1, n2 = _assign(pts, w, w1, w2, g1, g2, thr)
        if not c < cost:
            break
        k1, k2 = int(np.count_nonzero(n1)), int(np.count_nonzero(n2))
        settled = abs(k1 - c1) + abs(k2 - c2) <= max(2, (k1 + k2) // 500)
        cost, m1, m2, l1, l2, v, u1, u2, c1, c2 = c, n1, n2, g1, g2, w, w1, w2, k1, k2
        if settled:
            break
    return l1, l2, v, u1, u2, m1, m2


def _vertex_cov(l1, p1, l2, p2, v):
    """First-order covariance of the intersection of two TLS lines (see fit_corner)."""
    var_e = []
    for line, p in ((l1, p1), (l2, p2)):
        a, b, _ = _abr(line)
        dx, dz = b, -a
        n = p.shape[0]
        cx = float(np.sum(p[:, 0])) / n
        cz = float(np.sum(p[:, 1])) / n
        qx = p[:, 0] - cx
        qz = p[:, 1] - cz
        r = qx * a + qz * b
        t = qx * dx + qz * dz
        var = float(r @ r) / max(n - 2, 1)
        stt = float(t @ t)
        u = (v[0] - cx) * dx + (v[1] - cz) * dz
        var_e.append(var * (1.0 / n + (u * u / stt if stt > 0 else 0.0)))
    a1, b1, _ = _abr(l1)
    a2, b2, _ = _abr(l2)
    det = a1 * b2 - b1 * a2
    g1 = (b2 / det, -a2 / det)
    g2 = (-b1 / det, a1 / det)
    v1, v2 = var_e
    cxx = v1 * g1[0] * g1[0] + v2 * g2[0] * g2[0]
    cxz = v1 * g1[0] * g1[1] + v2 * g2[0] * g2[1]
    czz = v1 * g1[1] * g1[1] + v2 * g2[1] * g2[1]
    return np.array([[cxx, cxz], [cxz, czz]])


def _fallback(pts, fit1, thr, nominal, gen, kw):
    """(name, model, inliers, iterations) of the fallback model (step 6)."""
    n = pts.shape[0]
    if nominal is not None:
        return "nominal", nominal, np.abs(nominal.residuals(pts)) < thr, 0
    if fit1 is not None and fit1.model is not None and fit1.n_inliers >= CORNER_LINE_FALLBACK * n:
        return "line", fit1.model, fit1.inliers, 0
    poly = ransac(pts, CORNER_FALLBACK_POLY, threshold=thr, rng=gen, **kw)
    if poly:
        return CORNER_FALLBACK_POLY, poly.model, poly.inliers, poly.iterations
    if fit1 is not None and fit1:
        return "line", fit1.model, fit1.inliers, poly.iterations
    return None, None, np.zeros(n, bool), poly.iterations


def fit_corner_reference(points, *, threshold=None, probability=0.99, max_trials=10_000, rng=None,
                         max_gap=None, max_candidates=4, min_face=None, refine=True, nominal=None,
                         fallback=True):
    """The numpy form of :func:`deburr_lab.fit.corner.fit_corner` (same parameters and
    results; see its docstring), the readable reference tests/test_corner.py checks the
    compiled one against."""
    pts = check_points(points)  # (non-finite points: the first ransac call raises)
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    n = pts.shape[0]
    min_face = max(10, n // 100) if min_face is None else int(min_face)
    if max_gap is None:
        max_gap = (max(CORNER_GAP_MIN, CORNER_GAP_FRACTION * math.hypot(*np.ptp(pts, axis=0)))
                   if n else CORNER_GAP_MIN)
    empty = np.zeros(n, bool)
    kw = dict(probability=probability, max_trials=max_trials, refine=refine, min_inliers=min_face)

    def fail(reason, thr, fits=(), in1=empty, rejected=(), iters=0, fit1=None):
        name, model, inl, it = (None, None, empty, 0)
        if fallback and thr is not None and math.isfinite(thr) and n >= 2:
            name, model, inl, it = _fallback(pts, fit1, thr, nominal, gen, kw)
        return CornerResult(model=None, lines=tuple(f.model for f in fits), fits=tuple(fits),
                            inliers1=in1, inliers2=empty, corner=np.full(2, np.nan),
                            corner_cov=np.full((2, 2), np.nan), success=False, reason=reason,
                            threshold=float(thr if thr is not None else np.nan),
                            rejected=tuple(rejected), iterations=iters + it, fallback=name,
                            fallback_model=model, fallback_inliers=inl)

    fit1 = ransac(pts, "line", threshold=threshold, rng=gen, **kw)
    if not fit1:
        return fail(f"first face: {fit1.reason}", fit1.threshold, iters=fit1.iterations)
    thr = fit1.threshold
    iters = fit1.iterations
    rejected = []
    # Step 2: face A is the top of its own x-span.
    pool = np.ones(n, bool)
    clutter, _, it, _ = _top_test(pts, fit1.inliers, fit1.model, pool, thr, min_face, gen, kw)
    iters += it
    if clutter:
        rejected.append("first face: clutter: a surface lies above it across its x-span")
        pool = ~fit1.inliers
        rows = np.flatnonzero(pool)
        again = ransac(take_rows(pts, rows), "line", threshold=thr, rng=gen, **kw)
        iters += again.iterations
        if not again:
            return fail(f"first face: clutter, and above it: {again.reason}", thr,
                        iters=iters, rejected=rejected)
        full = np.zeros(n, bool)
        full[rows[again.inliers]] = True
        fit1 = _as_fit(again, full)
    in1 = fit1.inliers
    l1 = fit1.model
    p1 = take_rows(pts, in1)
    x = pts[:, 0]
    lo1, hi1 = _span(p1[:, 0])
    rest = pool & ~in1
    sides = [rest & (x < lo1), rest & (x > hi1)]
    if np.count_nonzero(sides[1]) > np.count_nonzero(sides[0]):
        sides.reverse()
    tried = 0
    a1, b1, _ = _abr(l1)
    for side in sides:
        while tried < int(max_candidates):
            if np.count_nonzero(side) < min_face:
                break
            tried += 1
            rows = np.flatnonzero(side)
            sub = take_rows(pts, rows)
            fit2 = ransac(sub, "line", threshold=thr, rng=gen, **kw)
            iters += fit2.iterations
            if not fit2:
                rejected.append(f"second face: {fit2.reason}")
                break
            l2 = fit2.model
            in2 = np.zeros(n, bool)
            in2[rows[fit2.inliers]] = True
            a2, b2, _ = _abr(l2)
            sin = abs(a1 * b2 - b1 * a2)
            why = None
            if sin < CORNER_MIN_SIN:
                why = f"parallel to the first face (|sin| = {sin:.3f})"
            else:
                clutter, _, it, _ = _top_test(pts, in2, l2, side, thr, min_face, gen, kw)
                iters += it
                if clutter:
                    why = "clutter: a surface lies above it across its x-span"
            if why is None:
                v = _vertex(l1, l2)
                if v is None:
                    why = "parallel to the first face"
                else:
                    p2 = take_rows(pts, in2)
                    u1, f1, g1 = _ray(l1, p1, v)
                    u2, f2, g2 = _ray(l2, p2, v)
                    if max(g1, g2) > max_gap:
                        why = f"faces meet {max(g1, g2):.2f} mm from the data (> {max_gap:.3g} mm)"
                    elif min(f1, f2) < CORNER_RAY_FRACTION:
                        why = "a face extends across the vertex (not a corner)"
                    elif fit1.n_inliers + fit2.n_inliers < CORNER_MIN_SHARE * n:
                        share = 100.0 * (fit1.n_inliers + fit2.n_inliers) / n
                        why = (f"the faces hold {share:.0f} % of the points "
                               f"(< {100 * CORNER_MIN_SHARE:.0f} %)")
            if why is not None:
                rejected.append(why)
                side = side & ~in2
                continue
            return _accept(pts, fit1, fit2, l1, l2, v, u1, u2, thr, refine, rejected, iters)
    reason = "no second face" + (f" ({'; '.join(rejected)})" if rejected else "")
    return fail(reason, thr, (fit1,), in1, rejected, iters, fit1)


def _as_fit(fit, mask):
    """``fit`` with its inliers over all points (a face refitted on a subset)."""
    from dataclasses import replace

    return replace(fit, inliers=mask, n_inliers=int(np.count_nonzero(mask)))


def _accept(pts, fit1, fit2, l1, l2, v, u1, u2, thr, refine, rejected, iters):
    """The corner of two accepted faces: joint refinement, masks, covariance."""
    if refine:
        l1, l2, v, u1, u2, m1, m2 = _refine(pts, l1, l2, v, u1, u2, thr, CORNER_REFINE_ROUNDS)
    else:
        _, m1, m2 = _assign(pts, v, u1, u2, l1, l2, thr)
    p1, p2 = take_rows(pts, m1), take_rows(pts, m2)
    cov = _vertex_cov(l1, p1, l2, p2, v)
    corner = Corner.from_params(xc=float(v[0]), zc=float(v[1]), phi1=math.atan2(u1[1], u1[0]),
                                phi2=math.atan2(u2[1], u2[0]))
    return CornerResult(model=corner, lines=(l1, l2), fits=(fit1, fit2), inliers1=m1,
                        inliers2=m2, corner=np.asarray(v, float), corner_cov=cov, success=True,
                        reason=None, threshold=thr, rejected=tuple(rejected), iterations=iters)
