"""RANSAC recovery of seeded synthetic superellipse profiles (issue 2 req. 5, issue 3).

Speed is measured in benchmarks/bench_ransac.py, not asserted here (timings depend on the machine).
"""
import numpy as np

from deburr_lab.fit.consensus import ransac
from deburr_lab.sim.synthetic import make_profile


def _profile(k=0):
    return make_profile("superellipse", noise=0.005, burrs=3, rng=k)


def test_ransac_superellipse_recovers_truth():
    """10 seeded profiles (5 um noise, 3 burrs, outliers): RMS distance of the true boundary to the
    fit. With up to 10 local-optimisation refits (ransac.LO_STEPS_NUMPY) all 40 of seeds 0-39
    measured below 2.3 um (median 0.22 um)."""
    rms = []
    for k in range(10):
        prof = _profile(k)
        fit = ransac(prof.points, "superellipse", rng=0)
        assert fit, fit.reason
        rms.append(1e3 * np.sqrt(np.mean(fit.model.residuals(prof.true_curve()) ** 2)))
    rms = np.array(rms)
    assert np.median(rms) < 1.0
    assert np.all(rms < 5.0)


def test_ransac_superellipse_is_reproducible():
    prof = _profile(3)
    a = ransac(prof.points, "superellipse", rng=7)
    b = ransac(prof.points, "superellipse", rng=7)
    assert a.model.params == b.model.params
    assert np.array_equal(a.inliers, b.inliers)
