"""``model="auto"``: the family of a profile chosen by model selection on the consensus set of a
flexible robust prefit (a sixth-order polynomial or the two-line corner, whichever keeps more).

Where the time goes (3,200 points, 6-9 ms; real SICK rows of 300-650 points, 8-15 ms, on the
shared machine; 30-50 and 50-190 ms before): the
two prefits (compiled RANSAC, ~0.3 ms), then the selection on an evenly strided subsample of
AUTO_SUBSAMPLE consensus points (residual tests ~0.3 ms a candidate), with the prefit's corner
reused, candidates that fail the rule's residual-scale part rejected without their residual
tests, and the slow closed curves gated (AUTO_GATES): the ellipse is fitted only when the
quartic came within 10 noise sigmas, the superellipse only when the ellipse came within 4.
"""
from __future__ import annotations

import numpy as np

from deburr_lab import fit as ransac_mod
from deburr_lab.errors import DataError
from deburr_lab.models.corner import Corner
from deburr_lab.selection.noise import estimate_noise
from deburr_lab.selection.select import select_model

# The model selector's residual tests need at least this many points.
AUTO_MIN_POINTS = 12

#: Candidates for ``model="auto"``: :data:`deburr_lab.models.ORDER` with the two-line corner
#: (4 parameters) after the cubic, so a processed edge is recognised as such.
AUTO_CANDIDATES = ("line", "poly2", "circle", "poly3", "corner", "poly4", "ellipse", "poly5",
                   "poly6", "superellipse")

#: The flexible family whose RANSAC inliers the selection is run on (burrs, clutter and spikes
#: would otherwise fail every candidate's residual tests).
AUTO_PREFILTER = "poly6"

# Consensus points the selection judges the candidates on (an evenly strided subsample, in
# profile order): the residual tests keep their power on a few hundred points (the 200-profile
# selection set: 198/200 on all 3,200 points, the same 198 on 400), and the fits cost 3-10x
# less.
AUTO_SUBSAMPLE = 400

# A slow closed curve is fitted only when the cheaper family it refines came within so many
# noise sigmas (robust residual scale): the ellipse after the quartic (its equal-order
# polynomial; 10, not 4: an ellipse of the 200-profile set needs 8.2), the superellipse after
# the ellipse. Beyond that they lose to the lowest-BIC polynomial anyway. What was traded: on
# real rows where no candidate passes (AnalyzeHeightMap), a superellipse whose ellipse was not
# within 4 noise is no longer tried (2 of 30 rows chose one before, as the lowest BIC of
# inadequate fits; a superellipse fit costs 10-30 ms).
AUTO_GATES = {"ellipse": ("poly4", 10.0), "superellipse": ("ellipse", 4.0)}


def _subsample(points, k=AUTO_SUBSAMPLE):
    """Every m-th point so that at most ``k`` remain (in order)."""
    step = max(1, -(-points.shape[0] // k))
    return points[::step]


def select_family(points, source, threshold=None, probability=0.99, rng=None):
    """Pick the family for ``model="auto"``: select on the consensus set of a flexible robust fit.

    Run on the raw points, the selector sees the burrs as structure in the residuals and rejects
    every candidate (then it also pays for the superellipse). A RANSAC fit of a sixth-order
    polynomial first removes burrs, clutter and spikes, and so does the two-line corner fit (a
    sharp edge is no polynomial: the sixth-order consensus then holds one face only); the larger
    consensus set wins and the selector judges the candidates on an evenly strided subsample of
    it, the corner candidate being the corner fit's own model. The corner is a candidate only
    when that fit found one: a family the engine cannot fit afterwards is never proposed.

    Parameters
    ----------
    points : (N, 2) float array
        The profile's valid points, in profile order.
    source : str or None
        File name for error messages.
    threshold, probability : optional
        As for :func:`deburr_lab.fit.ransac` (None: the automatic threshold).
    rng : numpy.random.Generator or int, optional

    Returns
    -------
    (str, Selection)

    Raises
    ------
    DataError
        When no candidate can be fitted at all.
    """
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    poly = ransac_mod.ransac(points, AUTO_PREFILTER, threshold=threshold,
                             probability=probability, rng=gen)
    corner = ransac_mod.fit_corner(points, threshold=threshold, probability=probability, rng=gen,
                                   fallback=False)
    best = None
    for fit in (poly, corner):
        inliers = getattr(fit, "inliers", None)
        if not fit or inliers is None:
            continue
        inliers = np.asarray(inliers, dtype=bool)
        if best is None or np.count_nonzero(inliers) > np.count_nonzero(best):
            best = inliers
    pts = points
    if best is not None and int(np.count_nonzero(best)) >= AUTO_MIN_POINTS:
        pts = points[best]
    sub = _subsample(pts)
    if sub.shape[0] < AUTO_MIN_POINTS:
        sub = pts
    candidates = AUTO_CANDIDATES if corner else tuple(c for c in AUTO_CANDIDATES
                                                      if c != Corner.name)
    fitted = {Corner.name: corner.model} if corner else {}
    selection = select_model(sub, candidates=candidates, noise=estimate_noise(points),
                             gates=AUTO_GATES, fitted=fitted, quick=True)
    name = getattr(selection, "name", None)
    if not name:
        raise DataError(source, "model selection found no adequate model")
    return name, selection

