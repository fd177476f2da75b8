"""Two-model contours (paper Sec. 2.2 step 3): the profile is split into a head and a tail section,
each fitted with its own model; the split is chosen by the total MSAC cost.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from deburr_lab.errors import DataError
from deburr_lab.fit.consensus import RansacResult, check_points, failure_result, ransac
from deburr_lab.fit.threshold import THRESHOLD_FLOOR, THRESHOLD_SIGMAS, estimate_threshold

__all__ = ['HeadTailResult', 'fit_head_tail']


@dataclass(frozen=True, repr=False)
class HeadTailResult:
    """Outcome of :func:`fit_head_tail`: one contour holding two model types (paper 2.2, step 3).

    Attributes
    ----------
    head, tail : RansacResult
        Fits on the points left (x < split_x) and right of the split.
    split_x : float
        Where the contour changes model, mm.
    inliers : (N,) bool
        Inliers of either fit, in the input order.
    score : float
        head.score + tail.score.
    success : bool
    reason : str or None
    threshold : float
    """

    head: RansacResult
    tail: RansacResult
    split_x: float
    inliers: np.ndarray
    score: float
    success: bool
    reason: str | None
    threshold: float

    def __bool__(self):
        return bool(self.success)

    def __repr__(self):
        state = "ok" if self.success else f"failed: {self.reason}"
        return (f"HeadTailResult({state}, split_x={self.split_x:.4f}, head={self.head!r}, "
                f"tail={self.tail!r})")

    def to_dict(self):
        return {"head": self.head.to_dict(), "tail": self.tail.to_dict(),
                "split_x": float(self.split_x), "score": float(self.score),
                "success": bool(self.success), "reason": self.reason,
                "threshold": float(self.threshold)}

def fit_head_tail(points, model_head, model_tail, *, threshold=None, n_splits=15, min_fraction=0.1,
                  rng=None, **ransac_kw):
    """Fit a contour made of two models, head (small x) and tail (large x), and find the split.

    Candidate splits at ``n_splits`` x-quantiles between ``min_fraction`` and ``1 - min_fraction``
    are scored by the sum of the two MSAC costs; at the best one, each point is labelled by the
    model it is closer to and the split moves to the index that disagrees least with the labels;
    both models are then refitted on their sides (from the coarse models).

    Parameters
    ----------
    points : (N, 2) float array
    model_head, model_tail : str or CurveModel class
    threshold : float, optional
        None: a first guess from :func:`estimate_threshold`, then 3 robust sigmas of the inliers.
    n_splits : int
    min_fraction : float
        Each side keeps at least this fraction of the points.
    rng : numpy.random.Generator or int, optional
    **ransac_kw
        Passed to :func:`ransac` (probability, max_trials, ...).

    Returns
    -------
    HeadTailResult
    """
    pts = check_points(points)
    if not np.isfinite(pts).all():
        raise DataError(None, "points contain NaN or inf (drop dropouts before fitting)")
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    order = np.argsort(pts[:, 0], kind="stable")
    sp = pts[order]
    n = sp.shape[0]
    auto = threshold is None
    thr = estimate_threshold(sp) if auto else float(threshold)

    def fit_at(k, t, init_h=None, init_t=None):
        h = ransac(sp[:k], model_head, threshold=t, rng=gen, initial=init_h, **ransac_kw)
        tl = ransac(sp[k:], model_tail, threshold=t, rng=gen, initial=init_t, **ransac_kw)
        cost = (h.score if h else math.inf) + (tl.score if tl else math.inf)
        return h, tl, cost

    lo = int(math.ceil(min_fraction * n))
    ks = np.unique(np.linspace(lo, n - lo, int(n_splits)).round().astype(int))
    best = None
    for k in ks:
        if k < 2 or n - k < 2:
            continue
        h, tl, cost = fit_at(int(k), thr)
        if best is None or cost < best[3]:
            best = (int(k), h, tl, cost)
    if best is None or not math.isfinite(best[3]):
        h, tl = (best[1], best[2]) if best else (None, None)
        dummy = failure_result(None, 0, 0, 0, thr, "too few points", "msac")
        h = h or dummy
        tl = tl or dummy
        return HeadTailResult(head=h, tail=tl, split_x=math.nan, inliers=np.zeros(len(pts), bool),
                              score=math.inf, success=False,
                              reason=f"no split gives two fits (head: {h.reason}; tail: {tl.reason})",
                              threshold=thr)
    k, h, tl, _ = best
    if auto:
        res = np.concatenate([h.model.residuals(sp[:k][h.inliers]),
                              tl.model.residuals(sp[k:][tl.inliers])])
        thr = max(THRESHOLD_SIGMAS * 1.4826 * float(np.median(np.abs(res - np.median(res)))),
                  THRESHOLD_FLOOR)
    # Move the split to where the points change from the head model to the tail model.
    rh = np.abs(h.model.residuals(sp))
    rt = np.abs(tl.model.residuals(sp))
    near = np.minimum(rh, rt) < thr
    head_lab = near & (rh < rt)
    tail_lab = near & (rt <= rh)
    # errors(k) = tail labels before k + head labels from k on.
    err = np.concatenate([[0], np.cumsum(tail_lab)]) + (head_lab.sum() - np.concatenate(
        [[0], np.cumsum(head_lab)]))
    lo_k, hi_k = max(lo, 2), min(n - lo, n - 2)
    k = int(lo_k + np.argmin(err[lo_k:hi_k + 1]))
    h, tl, cost = fit_at(k, thr, h.model, tl.model)
    split_x = 0.5 * (sp[k - 1, 0] + sp[k, 0])
    inl_sorted = np.concatenate([h.inliers, tl.inliers])
    inliers = np.zeros(n, bool)
    inliers[order] = inl_sorted
    ok = bool(h) and bool(tl)
    reason = None if ok else f"head: {h.reason}; tail: {tl.reason}"
    return HeadTailResult(head=h, tail=tl, split_x=float(split_x), inliers=inliers, score=cost,
                          success=ok, reason=reason, threshold=thr)
