"""Two-line processed edge (paper 2.4, Fig. 13): the fast implementation of ``fit_corner``.

Same function, same results as the reference :func:`deburr_lab.ransac.fit_corner`: the same
line fits with the same seeds, the same guards in the same order, the same
:class:`~deburr_lab.ransac.CornerResult` (models, masks, iterations, rejection reasons; the vertex
and its covariance up to float rounding). What changed is where the time goes (3,200 points:
~310 -> ~70 us here, of which ~37 us are the two line fits):

- the line fits call the compiled loop (:func:`deburr_lab._ransac_kernels.run`) directly,
  building the models and :class:`~deburr_lab.ransac.RansacResult` as :func:`ransac` does;
- everything around them - the points left by the first face, the x-spans and x-overlap, the
  points above a candidate, the vertex, the nearest inliers, the ray tests, the ray clipping of
  the masks and the covariance - runs in two compiled calls (:mod:`deburr_lab._corner_kernels`)
  instead of ~100 numpy calls;
- an int ``rng`` gives the draws of ``numpy.random.default_rng(rng)`` without building the
  Generator (at the cost of the draws alone); a Generator is drawn from as before;
- scratch arrays are kept per thread between calls.

:mod:`deburr_lab.ransac` is imported on first use, so ransac.py may bind its ``fit_corner`` to
this one at its end.
"""
import math
import threading

import numpy as np

from deburr_lab.errors import DataError

__all__ = ["fit_corner"]

# Imported on first use: deburr_lab.ransac (which may import this module at its end, to
# delegate its fit_corner here), and the kernels (numba).
_R = None       # deburr_lab.ransac
_K = None       # deburr_lab._ransac_kernels
_CK = None      # deburr_lab._corner_kernels
_CORNER = None  # models.Corner
_WHY = None     # rejection reasons by status
_O_VX = _O_VZ = _O_PHI1 = _O_PHI2 = _O_CXX = _O_CXZ = _O_CZZ = None
_CORNER_FIELDS = None
_PARALLEL_TOL = 1e-9  # models.PARALLEL_TOL
# An int rng's draws are computed ahead (see fit_corner) for up to this many candidates.
MAX_PRECOMPUTED = 64
# Largest profile whose scratch arrays are kept between calls (per thread).
WORKSPACE_MAX = 1 << 16


def _kernels():
    global _R, _K, _CK, _CORNER, _WHY, _CORNER_FIELDS
    global _O_VX, _O_VZ, _O_PHI1, _O_PHI2, _O_CXX, _O_CXZ, _O_CZZ
    from deburr_lab import _corner_kernels, _ransac_kernels, models, ransac

    _R, _CK, _CORNER = ransac, _corner_kernels, models.Corner
    _CORNER_FIELDS = tuple(ransac.CornerResult.__dataclass_fields__)
    _WHY = _why()
    # (slots of the kernels' output vector read on the accepted path)
    _O_VX, _O_VZ, _O_PHI1, _O_PHI2 = _CK.O_VX, _CK.O_VZ, _CK.O_PHI1, _CK.O_PHI2
    _O_CXX, _O_CXZ, _O_CZZ = _CK.O_CXX, _CK.O_CXZ, _CK.O_CZZ
    _K = _ransac_kernels  # (last: the others are set once it is)
    return _K


_LOCAL = threading.local()


def _workspace(n):
    """Scratch arrays for ``n`` points, kept per thread between calls (~200 kB for a 3,200-point
    profile: allocating them afresh costs ~2 us a call). Profiles of more than WORKSPACE_MAX
    points get their own."""
    ws = getattr(_LOCAL, "ws", None)
    if ws is not None and ws[0] >= n:
        return ws
    cap = max(n, 4096)
    ws = (cap, np.empty(cap), np.empty(cap), np.empty((cap, 2)), np.empty(cap), np.empty(cap),
          np.empty(cap, np.int64), np.empty(cap), np.empty(cap, np.bool_), np.empty((cap, 2)),
          np.empty(_CK.O_SIZE))
    if n <= WORKSPACE_MAX:
        _LOCAL.ws = ws
    return ws


def _fit_line(P, thr, probability, max_trials, refine, draw, need):
    """``ransac(P, "line", threshold=thr, rng=gen, ...)`` for contiguous float64 points, with the
    seed from ``draw()`` (the Generator's ``bit_generator.random_raw``, or the same draws
    precomputed) as ``ransac._rng_seed`` takes it."""
    seed = int(draw() & 0xFFFFFFFF)
    return _R._ransac_kernel(P, "line", 0, 1, thr, probability, max_trials, "msac", refine, seed,
                             None, None, need)


_CLUTTER = -1  # (a status of the clutter test, which runs here)


def _why():
    CK = _CK
    return {_CLUTTER: "clutter: a surface lies above it across its x-span",
            CK.GHOST: "ghost: lies under the first face (x-spans overlap)",
            CK.NO_VERTEX: "parallel to the first face",
            CK.NOT_A_RAY: "a face extends across the vertex (not a corner)"}


def _fail(n, reason, thr, fits=(), in1=None, rejected=(), iters=0):
    """A failed :class:`CornerResult` (as the reference's ``fail``)."""
    empty = np.zeros(n, bool)
    return _R.CornerResult(model=None, lines=tuple(f.model for f in fits), fits=tuple(fits),
                           inliers1=empty if in1 is None else in1, inliers2=empty,
                           corner=np.full(2, np.nan), corner_cov=np.full((2, 2), np.nan),
                           success=False, reason=reason,
                           threshold=float(thr if thr is not None else np.nan),
                           rejected=tuple(rejected), iterations=iters)


def _result(*values):
    """A :class:`CornerResult` without the frozen dataclass's per-field ``__setattr__``."""
    res = object.__new__(_R.CornerResult)
    res.__dict__.update(zip(_CORNER_FIELDS, values))
    return res


def fit_corner(points, *, threshold=None, probability=0.99, max_trials=10_000, rng=None,
               max_gap=None, max_candidates=4, min_face=None, refine=True):
    """Two-line processed edge (paper 2.4, Fig. 13): fit a line, remove its inliers, fit again.

    Guards against the known failure where a ghost reflection or a clutter line below the surface
    wins over a real face. A second-face candidate is rejected, its points removed and the next
    one tried (up to ``max_candidates``) when

    - it is nearly parallel to the first face (``|sin| < 0.05``);
    - its inliers lie within the first face's x-span (> 20 %): seen from the sensor the surface
      is a function of x, so a line under a face is a multipath ghost, not material;
    - it is not the top of its own x-span: the points above it hold a line with >= 30 % of its
      inliers spanning >= half of its x-span (it is clutter under the real face);
    - the faces do not meet near the data: the vertex is more than ``max_gap`` mm from both
      faces' nearest inliers, or a face's inliers do not lie on one side of the vertex (a ray).

    Parameters
    ----------
    points : (N, 2) float array
    threshold : float, optional
        Inlier distance, mm; None: estimated by the first line fit (:func:`ransac`).
    probability, max_trials, refine :
        As for :func:`ransac`.
    rng : numpy.random.Generator or int, optional
    max_gap : float, optional
        Largest distance, mm, from the vertex to the nearest inlier of each face; default
        ``max(2 mm, 20 % of the x-span)`` (a burr on the edge or a dropout gap takes the points near
        the vertex away, so this is a few mm, not a few um).
    max_candidates : int
        Second-face candidates tried before giving up.
    min_face : int, optional
        Fewest inliers of a face (default: ``max(10, 1 % of N)``).

    Returns
    -------
    CornerResult
    """
    if _K is None:
        _kernels()
    CK = _CK
    R = _R
    pts = R._check_points(points)  # (non-finite points: the first line fit raises)
    n_cand = int(max_candidates)
    draw = None
    if (threshold is not None and (type(rng) is int or isinstance(rng, np.integer))
            and 0 <= rng < 2**64 and n_cand <= MAX_PRECOMPUTED):
        # The draws of default_rng(rng), at most one per line fit (first face, then a second
        # face and a clutter fit per candidate), without building the Generator.
        seed = int(rng)
        raw = np.empty(1 + 2 * max(n_cand, 0), np.uint64)
        CK.pcg64_draws(seed & 0xFFFFFFFF, seed >> 32, 1 if seed < 2**32 else 2, raw)
        draw = iter(raw.tolist()).__next__
    else:
        gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    n = pts.shape[0]
    min_face = max(10, n // 100) if min_face is None else int(min_face)
    if threshold is None:
        fit1 = R.ransac(pts, "line", threshold=None, rng=gen, probability=probability,
                      max_trials=max_trials, refine=refine, min_inliers=min_face)
        if not fit1:
            return _fail(n, f"first face: {fit1.reason}", fit1.threshold, iters=fit1.iterations)
        thr = fit1.threshold
        max_trials = int(max_trials)
    else:
        # ransac()'s checks, in its order.
        if not (0.0 < probability < 1.0):
            raise DataError(None, f"probability must lie in (0, 1), got {probability!r}")
        max_trials = int(max_trials)
        if max_trials < 1:
            raise DataError(None, f"max_trials must be >= 1, got {max_trials}")
        thr = float(threshold)
        if not thr > 0.0:
            raise DataError(None, f"threshold must be > 0 mm, got {thr!r}")
    P = np.ascontiguousarray(pts)
    refine = bool(refine)
    need = R._min_inliers(min_face, 2)
    if draw is None:
        draw = gen.bit_generator.random_raw
    if threshold is not None:
        fit1 = _fit_line(P, thr, probability, max_trials, refine, draw, need)
        if not fit1:
            return _fail(n, f"first face: {fit1.reason}", fit1.threshold, iters=fit1.iterations)
    in1 = fit1.inliers
    l1 = fit1.model
    iters = fit1.iterations
    rejected = []
    _, X, Z, sub, subX, subZ, idx, scratch, bscratch, above, out = _workspace(n)
    m, n1, lo1, hi1 = CK.prepare(P, in1, X, Z, sub, subX, subZ, idx, scratch)
    a1, b1 = math.cos(l1.phi), math.sin(l1.phi)
    r1 = l1.rho
    auto_gap = max_gap is None
    gap_arg = 0.0 if auto_gap else float(max_gap)
    in1c = in2 = None
    for _ in range(n_cand):
        if m < min_face:
            break
        fit2 = _fit_line(sub[:m], thr, probability, max_trials, refine, draw, need)
        iters += fit2.iterations
        if not fit2:
            rejected.append(f"second face: {fit2.reason}")
            break
        l2 = fit2.model
        mask2 = fit2.inliers
        n2 = fit2.n_inliers
        a2, b2 = math.cos(l2.phi), math.sin(l2.phi)
        sin = abs(float(a1 * b2 - b1 * a2))
        if sin < R.CORNER_MIN_SIN:
            rejected.append(f"parallel to the first face (|sin| = {sin:.3f})")
            m = CK.drop(sub, subX, subZ, idx, m, mask2)
            continue
        if n2 == 0:  # (the reference's _span of no points)
            raise IndexError("index 0 is out of bounds for axis 0 with size 0")
        if in1c is None:
            in1c = np.empty(n, np.bool_)
            in2 = np.empty(n, np.bool_)
        r2 = l2.rho
        code = CK.guard(X, Z, in1, n1, lo1, hi1, a1, b1, r1, subX, subZ, m, mask2, n2, a2, b2,
                        r2, thr, min_face, R.CORNER_MAX_X_OVERLAP, R.CORNER_TOP_FRACTION,
                        auto_gap, gap_arg, R.CORNER_RAY_FRACTION, idx, above, scratch, bscratch,
                        out, in1c, in2)
        if code == CK.CLUTTER_TEST:
            top_pts = above[: int(out[CK.O_ABOVE])]
            top = _fit_line(top_pts, thr, probability, max_trials, refine, draw, need)
            iters += top.iterations
            clutter = False
            if top and top.n_inliers >= R.CORNER_TOP_FRACTION * n2:
                xt = top_pts[:, 0][top.inliers]
                span = out[CK.O_HI2] - out[CK.O_LO2]
                clutter = (xt.max() - xt.min()) >= R.CORNER_TOP_COVER * span
            if clutter:
                code = _CLUTTER
            else:
                code = CK.decide(X, Z, in1, n1, a1, b1, r1, m, mask2, a2, b2, r2, thr, auto_gap,
                                 gap_arg, R.CORNER_RAY_FRACTION, idx, scratch, bscratch, out,
                                 in1c, in2)
        if code == CK.ACCEPT:
            o = out.tolist()
            vx, vz, phi1, phi2 = o[_O_VX], o[_O_VZ], o[_O_PHI1], o[_O_PHI2]
            cxx, cxz, czz = o[_O_CXX], o[_O_CXZ], o[_O_CZZ]
            if (math.isfinite(vx) and math.isfinite(vz) and math.isfinite(phi1)
                    and math.isfinite(phi2) and abs(math.sin(phi2 - phi1)) > _PARALLEL_TOL):
                corner = _CORNER(vx, vz, phi1, phi2)
            else:  # (raises the reference's DataError)
                corner = _CORNER.from_params(xc=vx, zc=vz, phi1=phi1, phi2=phi2)
            return _result(corner, (l1, l2), (fit1, fit2), in1c, in2, np.array([vx, vz]),
                           np.array([[cxx, cxz], [cxz, czz]]), True, None, thr, tuple(rejected),
                           iters)
        if code == CK.FAR:
            gap = float(out[CK.O_GAP])
            mg = float(out[CK.O_MAX_GAP]) if auto_gap else max_gap
            rejected.append(f"faces meet {gap:.2f} mm from the data (> {mg:.3g} mm)")
        else:
            rejected.append(_WHY[code])
        m = CK.drop(sub, subX, subZ, idx, m, mask2)
    reason = "no second face" + (f" ({'; '.join(rejected)})" if rejected else "")
    return _fail(n, reason, thr, (fit1,), in1, rejected, iters)
