"""``model="auto"``: the family of a profile chosen by model selection on the consensus set of a
flexible robust prefit (a sixth-order polynomial or the two-line corner, whichever keeps more).
"""
from __future__ import annotations

import numpy as np

from deburr_lab import fit as ransac_mod
from deburr_lab.errors import DataError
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

def select_family(points, source, threshold=None, probability=0.99, rng=None):
    """Pick the family for ``model="auto"``: select on the consensus set of a flexible robust fit.

    Run on the raw points, the selector sees the burrs as structure in the residuals and rejects
    every candidate (then it also pays for the superellipse). A RANSAC fit of a sixth-order
    polynomial first removes burrs, clutter and spikes; the selector then judges the candidates
    on what is left. Cost: one compiled RANSAC run plus the selection (tens of ms).
    """
    try:
        pass
    except ImportError as err:
        raise DataError(source, f"model 'auto' needs deburr_lab.selection ({err})") from None
    # A sharp edge is no polynomial: the sixth-order consensus then holds one face only, so the
    # two-line corner is tried as a second prefilter and the larger consensus set wins.
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    best = None
    for fit in (ransac_mod.ransac(points, AUTO_PREFILTER, threshold=threshold,
                                  probability=probability, rng=gen),
                ransac_mod.fit_corner(points, threshold=threshold, probability=probability,
                                      rng=gen)):
        inliers = getattr(fit, "inliers", None)
        if not fit or inliers is None:
            continue
        inliers = np.asarray(inliers, dtype=bool)
        if best is None or np.count_nonzero(inliers) > np.count_nonzero(best):
            best = inliers
    pts = points
    if best is not None and int(np.count_nonzero(best)) >= AUTO_MIN_POINTS:
        pts = points[best]
    selection = select_model(pts, candidates=AUTO_CANDIDATES, noise=estimate_noise(points))
    name = getattr(selection, "name", None) or getattr(getattr(selection, "model", None), "name", None)
    if not name:
        raise DataError(source, "model selection found no adequate model")
    return name, selection
