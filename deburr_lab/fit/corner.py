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
import deburr_lab.fit._corner_kernels as CK
from deburr_lab.fit.consensus import (
    RansacResult,
    check_points,
    min_inlier_count,
    ransac,
    ransac_kernel,
)
from deburr_lab.models.base import PARALLEL_TOL
from deburr_lab.models.corner import Corner
from deburr_lab.models.line import Line
from deburr_lab.seeds import raw_draws

__all__ = ["fit_corner", "CornerResult", "CORNER_MAX_X_OVERLAP", "CORNER_MIN_SIN",
           "CORNER_TOP_FRACTION", "CORNER_TOP_COVER", "CORNER_RAY_FRACTION",
           "CORNER_REFINE_ROUNDS", "CORNER_LINE_FALLBACK", "CORNER_FALLBACK_POLY", "CORNER_MIN_SHARE",
           "CORNER_TOP_BIN_POINTS", "CORNER_TOP_MIN_BINS", "CORNER_TOP_MAX_BINS",
           "CORNER_GAP_MIN", "CORNER_GAP_FRACTION"]

# A second face whose inliers lie this much inside the first face's x-span is a ghost (multipath
# clutter under the first face, or the first face found again at an offset).
CORNER_MAX_X_OVERLAP = 0.2

# Faces closer than this in angle (|sin|) do not make a corner.
CORNER_MIN_SIN = 0.05

# A candidate face is clutter when a line above it holds >= 30 % as many points and spans >= 50 %
# of its x-span (burrs above a real face are local bumps: they never span half a face).
CORNER_TOP_FRACTION = 0.3

CORNER_TOP_COVER = 0.3

# ... "spans" counted in bins shared with the candidate: the line above has points in at least
# CORNER_TOP_COVER of the bins where the candidate has its own (equal bins over its 2-98 %
# x-span, about CORNER_TOP_BIN_POINTS candidate points each, within [MIN, MAX] bins). A surface
# above a multipath ghost interleaves with it bin by bin; flat-topped burrs replace the surface
# where they stand (one reading per sensor column) and share only their edge bins with it,
# however many of them line up along a face (30 of 40 shallow corners with many fins lost a
# face to the old test of the line's extent).
CORNER_TOP_BIN_POINTS = 3

CORNER_TOP_MIN_BINS = 16

CORNER_TOP_MAX_BINS = 512

# Default max_gap: the vertex lies at most max(CORNER_GAP_MIN, CORNER_GAP_FRACTION x the diagonal
# of the points' bounding box) from each face's nearest inlier (a dropout at the vertex plus a
# burr beside it take 3-4 mm of a 20 mm profile away; the diagonal, not the x-range, so that the
# steep faces of a sharp edge get the same allowance).
CORNER_GAP_MIN = 2.0

CORNER_GAP_FRACTION = 0.3

# Fraction of a face's inliers that must lie on one side of the vertex (a ray, not a line).
CORNER_RAY_FRACTION = 0.9

# Joint refinement of an accepted corner: rounds of "each point to the nearer ray, refit both
# faces" while the two-ray MSAC cost drops (2-3 settle it; a face that took the other's points
# near the vertex gives them back in the first).
CORNER_REFINE_ROUNDS = 4

# No corner: the single face is the fallback model when it holds at least this share of the
# points (a flat profile, no edge in view); otherwise a RANSAC polynomial of this family.
CORNER_LINE_FALLBACK = 0.6

CORNER_FALLBACK_POLY = "poly3"

# The two faces hold at least this share of the points: two short tangent segments of an arc
# (a rounded edge) meet near the data too, but they are not the profile's corner. Real edges
# keep >= 50 % with up to 50 % outliers.
CORNER_MIN_SHARE = 0.3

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
    fallback : str or None
        When no corner was found: the model used instead - ``"nominal"`` (the CAD corner
        passed as ``nominal``), ``"line"`` (one face holds most of the points: no edge in
        view) or ``"poly3"`` (a RANSAC polynomial); None on success or when nothing fits.
    fallback_model : CurveModel or None
        That model.
    fallback_inliers : (N,) bool or None
        Its inliers (within the threshold).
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
    fallback: str | None = None
    fallback_model: object = None
    fallback_inliers: np.ndarray | None = None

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
            "iterations": int(self.iterations), "fallback": self.fallback,
            "fallback_model": (None if self.fallback_model is None
                               else self.fallback_model.to_dict()),
        }


# An int rng's draws are computed ahead (see fit_corner) for up to this many candidates.
MAX_PRECOMPUTED = 64
# Largest profile whose scratch arrays are kept between calls (per thread).
WORKSPACE_MAX = 1 << 16
_CORNER_FIELDS = tuple(CornerResult.__dataclass_fields__)


_LOCAL = threading.local()


class _Work:
    """Scratch of one fit (:mod:`._corner_kernels`' packed arrays), kept per thread."""

    __slots__ = ("cap", "F", "B", "L", "S", "SUB", "ABOVE", "IDX")

    def __init__(self, cap):
        self.cap = cap
        self.F = np.empty((CK.F_ROWS, cap))
        self.B = np.zeros((CK.B_ROWS, cap), np.bool_)
        self.L = np.zeros(CK.L_SIZE)
        self.S = np.zeros(CK.S_SIZE)
        self.SUB = np.empty((cap, 2))
        self.ABOVE = np.empty((cap, 2))
        self.IDX = np.empty(cap, np.int64)


def _workspace(n):
    """Scratch arrays for ``n`` points, kept per thread between calls (~250 kB for a 3,200-point
    profile: allocating them afresh costs a few us a call). Profiles of more than WORKSPACE_MAX
    points get their own."""
    ws = getattr(_LOCAL, "ws", None)
    if ws is not None and ws.cap >= n:
        return ws
    ws = _Work(max(n, 4096))
    if n <= WORKSPACE_MAX:
        _LOCAL.ws = ws
    return ws


class _Fit:
    """What the steps of one :func:`fit_corner` call share: the points, the workspace, the
    line-fit options and the seeds."""

    __slots__ = ("P", "n", "w", "thr", "probability", "max_trials", "refine", "draw", "need",
                 "iters", "rejected")

    def line(self, P):
        """``ransac(P, "line", threshold=thr, rng=gen, ...)`` for contiguous float64 points,
        with the seed from ``draw()`` as ``ransac.rng_seed`` takes it; counts its hypotheses."""
        seed = int(self.draw() & 0xFFFFFFFF)
        fit = ransac_kernel(P, "line", 0, 1, self.thr, self.probability, self.max_trials,
                            "msac", self.refine, seed, None, None, self.need)
        self.iters += fit.iterations
        return fit

    def line_on(self, row):
        """A line fit on the points of mask ``B[row]``: ``(fit, m)``, its inliers scattered
        into ``B[B_CAND]`` (m: the points it was fitted on)."""
        w = self.w
        m = CK.gather(w.F, w.B, row, w.S, w.SUB, w.IDX)
        fit = self.line(w.SUB[:m])
        if fit:
            CK.scatter(w.B, CK.B_CAND, w.S, w.IDX, fit.inliers)
        return fit, m

    def set_line(self, k, line):
        """Line ``k`` (0: face A, 1: the candidate) of ``L`` from a model."""
        L = self.w.L
        L[3 * k] = math.cos(line.phi)
        L[3 * k + 1] = math.sin(line.phi)
        L[3 * k + 2] = line.rho

    def clutter(self, cand, pool, line_k):
        """The top test of candidate ``B[cand]`` (its line: ``line_k`` of ``L``) among the
        points of ``B[pool]``: True when a surface lies above it (see fit_corner)."""
        w = self.w
        k = CK.top_points(w.F, w.B, cand, pool, w.L, line_k, w.S, w.ABOVE)
        n_c = int(w.S[CK.S_COUNT])
        if k < max(self.need, CORNER_TOP_FRACTION * n_c):
            return False
        top = self.line(w.ABOVE[:k])
        if not (top and top.n_inliers >= CORNER_TOP_FRACTION * n_c):
            return False
        bins = min(max(n_c // CORNER_TOP_BIN_POINTS, CORNER_TOP_MIN_BINS), CORNER_TOP_MAX_BINS)
        shared, occupied = CK.top_shared(w.F, w.B, cand, w.S, w.ABOVE, top.inliers, bins)
        return shared >= CORNER_TOP_COVER * occupied


def _full_fit(fit, mask):
    """``fit`` (on a subset of the points) with its inliers over all of them."""
    res = object.__new__(RansacResult)
    res.__dict__.update(fit.__dict__)
    res.__dict__.update(inliers=mask, n_inliers=int(np.count_nonzero(mask)))
    return res


def _fail(ctx, reason, fits=(), in1=None, fit1=None, fallback=True, nominal=None, pts=None):
    """A failed :class:`CornerResult` with its fallback model (the oracle's ``fail``)."""
    n = ctx.n
    empty = np.zeros(n, bool)
    thr = ctx.thr
    name, model, inl = None, None, empty
    if fallback and thr is not None and math.isfinite(thr) and n >= 2:
        name, model, inl = _fallback(ctx, pts, fit1, nominal)
    return CornerResult(model=None, lines=tuple(f.model for f in fits), fits=tuple(fits),
                        inliers1=empty if in1 is None else in1, inliers2=empty,
                        corner=np.full(2, np.nan), corner_cov=np.full((2, 2), np.nan),
                        success=False, reason=reason,
                        threshold=float(thr if thr is not None else np.nan),
                        rejected=tuple(ctx.rejected), iterations=ctx.iters, fallback=name,
                        fallback_model=model, fallback_inliers=inl)


def _fallback(ctx, pts, fit1, nominal):
    """``(name, model, inliers)`` when no corner was found: the CAD nominal when given, the
    single face when it holds CORNER_LINE_FALLBACK of the points, else a RANSAC
    CORNER_FALLBACK_POLY (the single face if that fails too)."""
    n = ctx.n
    if nominal is not None:
        return "nominal", nominal, np.abs(nominal.residuals(pts)) < ctx.thr
    if fit1 is not None and fit1.model is not None and fit1.n_inliers >= CORNER_LINE_FALLBACK * n:
        return "line", fit1.model, fit1.inliers
    seed = int(ctx.draw() & 0xFFFFFFFF)
    poly = ransac(pts, CORNER_FALLBACK_POLY, threshold=ctx.thr, probability=ctx.probability,
                  max_trials=ctx.max_trials, refine=ctx.refine, rng=seed, min_inliers=ctx.need)
    ctx.iters += poly.iterations
    if poly:
        return CORNER_FALLBACK_POLY, poly.model, poly.inliers
    if fit1 is not None and fit1:
        return "line", fit1.model, fit1.inliers
    return None, None, np.zeros(n, bool)


def _result(*values):
    """A :class:`CornerResult` without the frozen dataclass's per-field ``__setattr__``."""
    res = object.__new__(CornerResult)
    res.__dict__.update(zip(_CORNER_FIELDS, values))
    return res


def fit_corner(points, *, threshold=None, probability=0.99, max_trials=10_000, rng=None,
               max_gap=None, max_candidates=4, min_face=None, refine=True, nominal=None,
               fallback=True):
    """Two-line processed edge (paper 2.4, Fig. 13): fit a line, then the second face beside it.

    1. Face A: a RANSAC line on all points.
    2. Face A must be the top of its own x-span: when the points above it, inside its 2-98 %
       x-span, hold a line with >= 30 % of its inliers that has points in >= 30 % of the bins
       where A has its own, A is a multipath ghost under the surface; its points leave and
       face A is fitted again on the rest.
    3. Face B is searched on the remaining points *beside* face A's x-span, the side with more
       points first: seen from the sensor the surface is a function of x, so whatever lies
       inside A's span, above or below it, is burr or clutter (searching there, a ghost line
       under a face or a row of burr tops wins over a short second face). A candidate is
       rejected, its points removed and the next one fitted (``max_candidates`` in all) when it
       is nearly parallel to A (``|sin| < 0.05``), when it is clutter (the test of step 2), or
       when the faces do not meet near the data: the vertex more than ``max_gap`` from either
       face's nearest inlier, or a face's inliers not on one side of it (a ray), or when the
       two faces hold < 30 % of the points (tangent segments of a rounded edge).
    4. Joint refinement (``refine``): every point is given to the nearer of the two rays within
       the threshold, both faces are refitted by total least squares and the vertex moved while
       the two-ray MSAC cost drops (a first face that took the other's points near the vertex -
       a shallow bend - gives them back).
    5. The vertex covariance from the final faces.
    6. No corner: the result is falsy and ``fallback`` says what to use instead, with
       ``fallback_model`` - ``"nominal"`` (the CAD corner ``nominal``), ``"line"`` (face A holds
       >= 60 % of the points: no edge in view) or ``"poly3"`` (a RANSAC polynomial).

    Parameters
    ----------
    points : (N, 2) float array
    threshold : float, optional
        Inlier distance, mm; None: the automatic threshold of the first line fit
        (:func:`~deburr_lab.fit.ransac`).
    probability, max_trials, refine :
        As for :func:`~deburr_lab.fit.ransac` (``refine`` also switches step 4).
    rng : numpy.random.Generator or int, optional
    max_gap : float, optional
        Largest distance, mm, from the vertex to the nearest inlier of each face; default
        ``max(2 mm, 30 % of the diagonal of the points' bounding box)`` (a dropout at the vertex
        and a burr beside it take a few mm of points away).
    max_candidates : int
        Second-face candidates tried before giving up.
    min_face : int, optional
        Fewest inliers of a face (default: ``max(10, 1 % of N)``).
    nominal : models.Corner, optional
        The CAD corner, the fallback when no corner is found.
    fallback : bool
        Compute the fallback model of a failed fit.

    Returns
    -------
    CornerResult

    Examples
    --------
    >>> x = np.linspace(-10.0, 10.0, 2001)
    >>> res = fit_corner(np.column_stack((x, -np.abs(x))), threshold=0.01, rng=0)
    >>> bool(res), [abs(round(float(v), 6)) for v in res.corner]
    (True, [0.0, 0.0])
    """
    pts = check_points(points)  # (non-finite points: the first line fit raises)
    n_cand = int(max_candidates)
    ctx = _Fit()
    ctx.rejected = []
    ctx.iters = 0
    ctx.n = n = pts.shape[0]
    ctx.thr = None
    draw = None
    if (threshold is not None and (type(rng) is int or isinstance(rng, np.integer))
            and 0 <= rng < 2**64 and n_cand <= MAX_PRECOMPUTED):
        # The draws of default_rng(rng), at most one per line fit (first face, the top test of
        # face A and its refit, a second face and a top test per candidate, the fallback
        # polynomial), without building the Generator.
        seed = int(rng)
        draw = iter(raw_draws(seed, 4 + 2 * max(n_cand, 0)).tolist()).__next__
    else:
        gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    min_face = max(10, n // 100) if min_face is None else int(min_face)
    ctx.need = need = min_inlier_count(min_face, 2)
    ctx.refine = refine = bool(refine)
    ctx.probability = probability
    if threshold is None:
        fit1 = ransac(pts, "line", threshold=None, rng=gen, probability=probability,
                      max_trials=max_trials, refine=refine, min_inliers=min_face)
        ctx.max_trials = int(max_trials)
        ctx.draw = gen.bit_generator.random_raw
        ctx.iters = fit1.iterations
        if not fit1:
            ctx.thr = fit1.threshold
            return _fail(ctx, f"first face: {fit1.reason}", fallback=fallback, nominal=nominal,
                         pts=pts)
        ctx.thr = thr = fit1.threshold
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
        ctx.thr = thr
        ctx.max_trials = max_trials
        ctx.draw = draw if draw is not None else gen.bit_generator.random_raw
    P = np.ascontiguousarray(pts)
    ctx.P = P
    ctx.w = w = _workspace(n)
    if threshold is not None:
        fit1 = ctx.line(P)
        if not fit1:
            return _fail(ctx, f"first face: {fit1.reason}", fallback=fallback, nominal=nominal,
                         pts=pts)
    return _faces(ctx, pts, fit1, max_gap, n_cand, min_face, fallback, nominal)


def _faces(ctx, pts, fit1, max_gap, n_cand, min_face, fallback, nominal):
    """Steps 2-6 of :func:`fit_corner` after the first line fit."""
    w = ctx.w
    n = ctx.n
    B, S = w.B, w.S
    S[CK.S_N] = n
    S[CK.S_THR] = ctx.thr
    diag = CK.load(ctx.P, w.F)
    if max_gap is None:
        max_gap = max(CORNER_GAP_MIN, CORNER_GAP_FRACTION * diag) if n else CORNER_GAP_MIN
    B[CK.B_IN1, :n] = fit1.inliers
    B[CK.B_POOL, :n] = True
    ctx.set_line(0, fit1.model)
    if ctx.clutter(CK.B_IN1, CK.B_POOL, 0):
        ctx.rejected.append("first face: clutter: a surface lies above it across its x-span")
        np.logical_not(B[CK.B_IN1, :n], out=B[CK.B_POOL, :n])
        again, _ = ctx.line_on(CK.B_POOL)
        if not again:
            return _fail(ctx, f"first face: clutter, and above it: {again.reason}",
                         fallback=fallback, nominal=nominal, pts=pts)
        fit1 = _full_fit(again, B[CK.B_CAND, :n].copy())
        B[CK.B_IN1, :n] = fit1.inliers
        ctx.set_line(0, fit1.model)
        CK.span_of(w.F, B, CK.B_IN1, S)
    # (S holds face A's x-span: from its top test, or from the line refitted after it)
    cl, cr = CK.sides(w.F, B, S)
    order = ((CK.B_RIGHT, cr), (CK.B_LEFT, cl)) if cr > cl else ((CK.B_LEFT, cl),
                                                                  (CK.B_RIGHT, cr))
    a1, b1 = w.L[CK.L_A1], w.L[CK.L_B1]
    tried = 0
    for side, count in order:
        while tried < n_cand:
            if count < min_face:
                break
            tried += 1
            fit2, _ = ctx.line_on(side)
            if not fit2:
                ctx.rejected.append(f"second face: {fit2.reason}")
                break
            l2 = fit2.model
            ctx.set_line(1, l2)
            a2, b2 = w.L[CK.L_A2], w.L[CK.L_B2]
            sin = abs(a1 * b2 - b1 * a2)
            why = None
            if sin < CORNER_MIN_SIN:
                why = f"parallel to the first face (|sin| = {sin:.3f})"
            elif ctx.clutter(CK.B_CAND, side, 1):
                why = "clutter: a surface lies above it across its x-span"
            elif not CK.vertex_test(w.F, B, w.L, S):
                why = "parallel to the first face"
            else:
                gap = max(S[CK.S_G1], S[CK.S_G2])
                if gap > max_gap:
                    why = f"faces meet {gap:.2f} mm from the data (> {max_gap:.3g} mm)"
                elif min(S[CK.S_F1], S[CK.S_F2]) < CORNER_RAY_FRACTION:
                    why = "a face extends across the vertex (not a corner)"
                elif fit1.n_inliers + fit2.n_inliers < CORNER_MIN_SHARE * n:
                    share = 100.0 * (fit1.n_inliers + fit2.n_inliers) / n
                    why = (f"the faces hold {share:.0f} % of the points "
                           f"(< {100 * CORNER_MIN_SHARE:.0f} %)")
            if why is not None:
                ctx.rejected.append(why)
                row = B[side, :n]
                row &= ~B[CK.B_CAND, :n]
                count -= fit2.n_inliers
                continue
            return _accept(ctx, fit1, fit2)
    reason = "no second face" + (f" ({'; '.join(ctx.rejected)})" if ctx.rejected else "")
    return _fail(ctx, reason, (fit1,), fit1.inliers, fit1, fallback, nominal, pts)


def _line_of(L, k):
    """``models.Line`` of line ``k`` of ``L`` (canonical: the kernel's lines already are)."""
    return Line(math.atan2(L[3 * k + 1], L[3 * k]), L[3 * k + 2])


def _accept(ctx, fit1, fit2):
    """The corner of two accepted faces: joint refinement, masks, covariance (steps 4-5)."""
    w = ctx.w
    n = ctx.n
    S = w.S
    CK.refine(w.F, w.B, w.L, S, CORNER_REFINE_ROUNDS if ctx.refine else 0)
    s = S.tolist()
    vx, vz = s[CK.S_VX], s[CK.S_VZ]
    phi1 = math.atan2(s[CK.S_U1Z], s[CK.S_U1X])
    phi2 = math.atan2(s[CK.S_U2Z], s[CK.S_U2X])
    if (math.isfinite(vx) and math.isfinite(vz) and abs(math.sin(phi2 - phi1)) > PARALLEL_TOL):
        corner = Corner(vx, vz, phi1, phi2)
    else:  # (raises the oracle's DataError)
        corner = Corner.from_params(xc=vx, zc=vz, phi1=phi1, phi2=phi2)
    if s[CK.S_KEPT] > 0:
        lines = (_line_of(w.L, 0), _line_of(w.L, 1))
    else:
        lines = (fit1.model, fit2.model)
    cxx, cxz, czz = s[CK.S_CXX], s[CK.S_CXZ], s[CK.S_CZZ]
    return _result(corner, lines, (fit1, fit2), w.B[CK.B_M1, :n].copy(),
                   w.B[CK.B_M2, :n].copy(), np.array([vx, vz]),
                   np.array([[cxx, cxz], [cxz, czz]]), True, None, ctx.thr,
                   tuple(ctx.rejected), ctx.iters, None, None, None)
