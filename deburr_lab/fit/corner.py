"""Two-line processed edge (paper 2.4, Fig. 13): fit a line, remove its inliers, fit again.

:func:`fit_corner` returns a :class:`CornerResult` (the two line fits, their masks, the vertex
and its covariance, or the reason no corner was found). Where the time goes (3,200 points:
~70 us, of which ~37 us are the two line fits):

- the line fits call the compiled RANSAC loop (:func:`deburr_lab.fit.consensus.ransac_kernel`)
  directly, building the models and :class:`~deburr_lab.fit.consensus.RansacResult` as
  :func:`~deburr_lab.fit.consensus.ransac` does;
- everything around them - the points left by the first face, the x-spans and x-overlap, the
  points above a candidate, the vertex, the nearest inliers, the ray tests, the ray clipping of
  the masks and the covariance - runs in two compiled calls (:mod:`._corner_kernels`);
- an int ``rng`` gives the draws of ``numpy.random.default_rng(rng)`` without building the
  Generator (at the cost of the draws alone); a Generator is drawn from as before;
- scratch arrays are kept per thread between calls.

The pure-numpy form of the same algorithm is the test oracle ``tests/oracles/corner_reference.py``.
"""
from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np

from deburr_lab.errors import DataError
from deburr_lab.fit import _corner_kernels as CK
from deburr_lab.fit.consensus import check_points, min_inlier_count, ransac, ransac_kernel
from deburr_lab.models.base import PARALLEL_TOL
from deburr_lab.models.corner import Corner

__all__ = ["fit_corner", "CornerResult", "CORNER_MAX_X_OVERLAP", "CORNER_MIN_SIN",
           "CORNER_TOP_FRACTION", "CORNER_TOP_COVER", "CORNER_RAY_FRACTION"]

# A second face whose inliers lie this much inside the first face's x-span is a ghost (multipath
# clutter under the first face, or the first face found again at an offset).
CORNER_MAX_X_OVERLAP = 0.2

# Faces closer than this in angle (|sin|) do not make a corner.
CORNER_MIN_SIN = 0.05

# A candidate face is clutter when a line above it holds >= 30 % as many points and spans >= 50 %
# of its x-span (burrs above a real face are local bumps: they never span half a face).
CORNER_TOP_FRACTION = 0.3

CORNER_TOP_COVER = 0.5

# Fraction of a face's inliers that must lie on one side of the vertex (a ray, not a line).
CORNER_RAY_FRACTION = 0.9

@dataclass(frozen=True, repr=False)
class CornerResult:
    """Outcome of :func:`fit_corner`; falsy when no valid corner was found.

    Attributes
    ----------
    model : models.Corner or None
        Vertex and the directions of the two rays (towards each face's points).
    lines : tuple of (models.Line, models.Line) or ()
        The two faces, in the order they were fitted.
    fits : tuple of RansacResult
        The RANSAC results of the two faces (the second on the points left by the first).
    inliers1, inliers2 : (N,) bool
        Points of face 1 and face 2 (disjoint).
    corner : (2,) float
        The vertex (intersection of the two lines); NaN on failure.
    corner_cov : (2, 2) float
        Covariance of the vertex, mm**2, propagated from the two lines' least-squares covariances.
    success : bool
    reason : str or None
    threshold : float
    rejected : tuple of str
        Why second-face candidates were turned down (ghost / clutter lines, parallel, far vertex).
    iterations : int
        Hypotheses drawn over all RANSAC runs.
    """

    model: object
    lines: tuple
    fits: tuple
    inliers1: np.ndarray
    inliers2: np.ndarray
    corner: np.ndarray
    corner_cov: np.ndarray
    success: bool
    reason: str | None
    threshold: float
    rejected: tuple = ()
    iterations: int = 0

    def __bool__(self):
        return bool(self.success)

    @property
    def inliers(self):
        """(N,) bool: points of either face."""
        return self.inliers1 | self.inliers2

    @property
    def n_inliers(self):
        return int(np.count_nonzero(self.inliers))

    @property
    def corner_sigma(self):
        """(2,) standard deviations of the vertex, mm."""
        return np.sqrt(np.clip(np.diag(self.corner_cov), 0.0, None))

    def __repr__(self):
        state = "ok" if self.success else f"failed: {self.reason}"
        c = ", ".join(f"{v:.4f}" for v in self.corner)
        return (f"CornerResult({state}, corner=({c}), sigma={self.corner_sigma.max() * 1e3:.2g} um, "
                f"faces={int(self.inliers1.sum())}+{int(self.inliers2.sum())}, "
                f"rejected={len(self.rejected)})")

    def to_dict(self):
        return {
            "model": None if self.model is None else self.model.to_dict(),
            "corner": [float(v) for v in self.corner],
            "corner_cov": [[float(v) for v in row] for row in self.corner_cov],
            "n_face1": int(self.inliers1.sum()), "n_face2": int(self.inliers2.sum()),
            "success": bool(self.success), "reason": self.reason,
            "threshold": float(self.threshold), "rejected": list(self.rejected),
            "iterations": int(self.iterations),
        }


# An int rng's draws are computed ahead (see fit_corner) for up to this many candidates.
MAX_PRECOMPUTED = 64
# Largest profile whose scratch arrays are kept between calls (per thread).
WORKSPACE_MAX = 1 << 16
_CORNER_FIELDS = tuple(CornerResult.__dataclass_fields__)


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
          np.empty(CK.O_SIZE))
    if n <= WORKSPACE_MAX:
        _LOCAL.ws = ws
    return ws


def _fit_line(P, thr, probability, max_trials, refine, draw, need):
    """``ransac(P, "line", threshold=thr, rng=gen, ...)`` for contiguous float64 points, with the
    seed from ``draw()`` (the Generator's ``bit_generator.random_raw``, or the same draws
    precomputed) as ``ransac.rng_seed`` takes it."""
    seed = int(draw() & 0xFFFFFFFF)
    return ransac_kernel(P, "line", 0, 1, thr, probability, max_trials, "msac", refine, seed,
                             None, None, need)


_CLUTTER = -1  # (a status of the clutter test, which runs here)
# Rejection reasons by the kernels' status codes.
_WHY = {_CLUTTER: "clutter: a surface lies above it across its x-span",
        CK.GHOST: "ghost: lies under the first face (x-spans overlap)",
        CK.NO_VERTEX: "parallel to the first face",
        CK.NOT_A_RAY: "a face extends across the vertex (not a corner)"}


def _fail(n, reason, thr, fits=(), in1=None, rejected=(), iters=0):
    """A failed :class:`CornerResult` (as the reference's ``fail``)."""
    empty = np.zeros(n, bool)
    return CornerResult(model=None, lines=tuple(f.model for f in fits), fits=tuple(fits),
                           inliers1=empty if in1 is None else in1, inliers2=empty,
                           corner=np.full(2, np.nan), corner_cov=np.full((2, 2), np.nan),
                           success=False, reason=reason,
                           threshold=float(thr if thr is not None else np.nan),
                           rejected=tuple(rejected), iterations=iters)


def _result(*values):
    """A :class:`CornerResult` without the frozen dataclass's per-field ``__setattr__``."""
    res = object.__new__(CornerResult)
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
    pts = check_points(points)  # (non-finite points: the first line fit raises)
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
        fit1 = ransac(pts, "line", threshold=None, rng=gen, probability=probability,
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
    need = min_inlier_count(min_face, 2)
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
        if sin < CORNER_MIN_SIN:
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
                        r2, thr, min_face, CORNER_MAX_X_OVERLAP, CORNER_TOP_FRACTION,
                        auto_gap, gap_arg, CORNER_RAY_FRACTION, idx, above, scratch, bscratch,
                        out, in1c, in2)
        if code == CK.CLUTTER_TEST:
            top_pts = above[: int(out[CK.O_ABOVE])]
            top = _fit_line(top_pts, thr, probability, max_trials, refine, draw, need)
            iters += top.iterations
            clutter = False
            if top and top.n_inliers >= CORNER_TOP_FRACTION * n2:
                xt = top_pts[:, 0][top.inliers]
                span = out[CK.O_HI2] - out[CK.O_LO2]
                clutter = (xt.max() - xt.min()) >= CORNER_TOP_COVER * span
            if clutter:
                code = _CLUTTER
            else:
                code = CK.decide(X, Z, in1, n1, a1, b1, r1, m, mask2, a2, b2, r2, thr, auto_gap,
                                 gap_arg, CORNER_RAY_FRACTION, idx, scratch, bscratch, out,
                                 in1c, in2)
        if code == CK.ACCEPT:
            o = out.tolist()
            vx, vz, phi1, phi2 = o[CK.O_VX], o[CK.O_VZ], o[CK.O_PHI1], o[CK.O_PHI2]
            cxx, cxz, czz = o[CK.O_CXX], o[CK.O_CXZ], o[CK.O_CZZ]
            if (math.isfinite(vx) and math.isfinite(vz) and math.isfinite(phi1)
                    and math.isfinite(phi2) and abs(math.sin(phi2 - phi1)) > PARALLEL_TOL):
                corner = Corner(vx, vz, phi1, phi2)
            else:  # (raises the reference's DataError)
                corner = Corner.from_params(xc=vx, zc=vz, phi1=phi1, phi2=phi2)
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
