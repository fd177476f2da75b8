"""Superellipse speed (issue 2 req. 5, issue 3) and RANSAC recovery of synthetic superellipse profiles.

Targets (3,200-point profile): residuals <= ~1 ms, from_sample <= ~2 ms, from_estimate <= ~20 ms from
the inliers, RANSAC well under 1 s. The bounds below are 2-2.5x those targets on the best of several
repetitions (a shared 2-core machine), far below the old polyline model's (2.3-4.5 ms, 0.3-1.2 s,
0.3-0.5 s, ~16 s), so a regression to it fails.
"""
import time

import numpy as np

from deburr_lab import models as M
from deburr_lab.ransac import ransac
from deburr_lab.synthetic import make_profile


def _best_ms(fn, reps):
    best = np.inf
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return 1e3 * best


def _profile(k=0):
    return make_profile("superellipse", noise=0.005, burrs=3, rng=k)


def test_superellipse_primitives_are_fast():
    prof = _profile()
    truth = M.Superellipse.from_params(**prof.params)
    pts = prof.points
    assert pts.shape[0] == 3200
    inliers = pts[np.abs(truth.residuals(pts)) < 0.015]          # compiles the kernel
    rng = np.random.default_rng(1)
    samples = [inliers[rng.choice(inliers.shape[0], 6, replace=False)] for _ in range(20)]
    M.Superellipse.from_estimate(inliers)                         # imports scipy.optimize
    assert _best_ms(lambda: truth.residuals(pts), 20) < 2.0
    per_sample = _best_ms(lambda: [M.Superellipse.from_sample(s) for s in samples], 3) / 20
    assert per_sample < 5.0
    assert _best_ms(lambda: M.Superellipse.from_estimate(inliers), 3) < 50.0


def test_ransac_superellipse_recovers_truth():
    """10 seeded profiles (5 um noise, 3 burrs, outliers): RMS distance of the true boundary to the
    fit. Measured: median 0.25 um, 9 of 10 below 5 um; the one above (seed 5, 8.8 um) ends with a
    fit biased towards its hypothesis - ransac's 3 local-optimisation refits stop before the
    inlier set spans the whole arc (10 refits: all 40 of seeds 0-39 below 2.3 um)."""
    rms, seconds = [], []
    for k in range(10):
        prof = _profile(k)
        t = time.perf_counter()
        fit = ransac(prof.points, "superellipse", rng=0)
        seconds.append(time.perf_counter() - t)
        assert fit, fit.reason
        rms.append(1e3 * np.sqrt(np.mean(fit.model.residuals(prof.true_curve()) ** 2)))
    rms = np.array(rms)
    assert np.median(rms) < 1.0
    assert np.count_nonzero(rms < 5.0) >= 8
    assert np.median(seconds) < 1.0


def test_ransac_superellipse_is_reproducible():
    prof = _profile(3)
    a = ransac(prof.points, "superellipse", rng=7)
    b = ransac(prof.points, "superellipse", rng=7)
    assert a.model.params == b.model.params
    assert np.array_equal(a.inliers, b.inliers)
