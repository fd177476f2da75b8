"""Score deburr_lab's answers against the truth of either generator (this world or synthetic).

Shared by ``tests/test_world_stats.py`` and ``benchmarks/bench_robustness.py`` so both count
the same way. A profile of either generator is reduced to a :class:`Truth`; scoring only needs
burr x-ranges, the noise, and the corner vertex.

Rules (one home for each):

- a detected burr segment *matches* a true burr when their x-ranges overlap, each widened by
  :data:`MATCH_TOL`;
- a true burr counts toward recall when it can be seen: this world's ``n_visible >= 4`` (four
  points more than 4 local sigmas high: the detector chains >= 4 points above 3 sigma), the
  synthetic generator's burrs at least 5 noise sigmas high (README: "planted 5-20 sigma");
  burrs of one cluster form one group, found when any of them is matched;
- a *false burr segment* is a detected segment wider than :data:`FALSE_WIDTH` that matches no
  true burr (visible or not) - issue 13's count.
"""
from dataclasses import dataclass

import numpy as np

__all__ = ["MATCH_TOL", "FALSE_WIDTH", "Truth", "truth_of", "score_burrs", "vertex_error"]

MATCH_TOL = 0.1       # mm
FALSE_WIDTH = 0.05    # mm, issue 13
VISIBLE_POINTS = 4    # this world: points > 4 sigma high on a burr
VISIBLE_SIGMAS = 5.0  # synthetic: height / noise


@dataclass(frozen=True)
class Truth:
    """What scoring needs from a generated profile.

    Attributes
    ----------
    burrs : list of (x_lo, x_hi, height_mm, group, visible)
    sigma : float
        Median true noise sigma along the normal over the valid points, mm.
    vertex : (2,) float or None
        The corner's vertex.
    """

    burrs: list
    sigma: float
    vertex: object


def truth_of(profile):
    """:class:`Truth` of a :class:`tests.world.WorldProfile` or a synthetic profile."""
    if hasattr(profile, "sigma0"):                      # this world
        burrs = [(b["x_start"], b["x_end"], b["height_mm"], b["group"],
                  b["n_visible"] >= VISIBLE_POINTS) for b in profile.burr_segments]
        vertex = None
        if profile.shape == "corner":
            vertex = np.array([profile.params["xv"], profile.params["zv"]])
        return Truth(burrs, float(np.nanmedian(profile.sigma[profile.valid])), vertex)
    sigma = float(profile.noise)
    burrs = [(b["x_start"], b["x_end"], b["height_mm"], k,
              b["height_mm"] >= VISIBLE_SIGMAS * sigma)
             for k, b in enumerate(profile.burr_segments)]
    vertex = None
    if profile.family == "corner":
        vertex = np.array([profile.params["xc"], profile.params["zc"]])
    return Truth(burrs, sigma, vertex)


def _overlaps(a_lo, a_hi, b_lo, b_hi, tol=MATCH_TOL):
    return a_lo - tol <= b_hi and b_lo - tol <= a_hi


def score_burrs(truth, detected):
    """Counts for one profile.

    Parameters
    ----------
    truth : Truth
    detected : list of (x_start, x_end)
        The detector's burr segments.

    Returns
    -------
    dict
        ``groups`` (visible true groups), ``found`` (of those, matched), ``detected``,
        ``true_pos`` (detected segments matching any true burr), ``false_segments`` (wider than
        FALSE_WIDTH, matching none).
    """
    visible_groups = {g for *_, g, vis in truth.burrs if vis}
    found = set()
    true_pos = false = 0
    for lo, hi in detected:
        lo, hi = min(lo, hi), max(lo, hi)
        hits = [g for b_lo, b_hi, _, g, _ in truth.burrs if _overlaps(lo, hi, b_lo, b_hi)]
        if hits:
            true_pos += 1
            found.update(g for g in hits if g in visible_groups)
        elif hi - lo > FALSE_WIDTH:
            false += 1
    return {"groups": len(visible_groups), "found": len(found), "detected": len(detected),
            "true_pos": true_pos, "false_segments": false}


def vertex_error(truth, vertex):
    """Distance from a fitted vertex to the true one, in units of the true sigma (inf if none)."""
    if vertex is None or truth.vertex is None or not np.all(np.isfinite(vertex)):
        return float("inf")
    return float(np.hypot(*(np.asarray(vertex, float) - truth.vertex)) / truth.sigma)
