import math

import numpy as np
import pytest

from deburr_lab import ransac as R
from deburr_lab.errors import DataError
from deburr_lab.synthetic import make_profile, make_sweep, true_z

# Hartley & Zisserman, "Multiple View Geometry", 2nd ed., Table 4.3: trials N for P = 0.99,
# rows = sample size s, columns = proportion of outliers e.
HZ_OUTLIERS = (0.05, 0.10, 0.20, 0.25, 0.30, 0.40, 0.50)
HZ_TABLE_4_3 = {
    2: (2, 3, 5, 6, 7, 11, 17),
    3: (3, 4, 7, 9, 11, 19, 35),
    4: (3, 5, 9, 13, 17, 34, 72),
    5: (4, 6, 12, 17, 26, 57, 146),
    6: (4, 7, 16, 24, 37, 97, 293),
    7: (4, 8, 20, 33, 54, 163, 588),
    8: (5, 9, 26, 44, 78, 272, 1177),
}


@pytest.mark.parametrize("s", sorted(HZ_TABLE_4_3))
def test_max_trials_matches_hartley_zisserman_table(s):
    got = tuple(R.max_trials_for(0.99, 1.0 - e, s) for e in HZ_OUTLIERS)
    assert got == HZ_TABLE_4_3[s]


def test_max_trials_edge_cases():
    import sys

    assert R.max_trials_for(0.99, 1.0, 4) == 1
    assert R.max_trials_for(0.0, 0.3, 4) == 1
    assert R.max_trials_for(0.99, 0.0, 2) == sys.maxsize
    assert R.max_trials_for(1.0, 0.5, 2) == sys.maxsize
    with pytest.raises(DataError):
        R.max_trials_for(1.5, 0.5, 2)
    with pytest.raises(DataError):
        R.max_trials_for(0.99, 0.5, 0)


def _boundary_rms(model, prof):
    """RMS orthogonal distance of the true curve to the fitted model, mm."""
    return float(np.sqrt(np.mean(model.residuals(prof.true_curve(400)) ** 2)))


@pytest.mark.parametrize("family", ["line", "poly4", "circle", "poly2", "poly6"])
@pytest.mark.parametrize("fraction", [0.2, 0.5])
def test_planted_model_recovered_with_outliers(family, fraction):
    prof = make_profile(family, outlier_fraction=fraction, burrs=3, spikes=4, rng=11)
    fit = R.ransac(prof.points, family, rng=3)
    assert fit, fit.reason
    assert fit.model.name == family
    # Noise is 5 um; a fit through the inliers sits on the truth to well under that.
    assert _boundary_rms(fit.model, prof) < 0.004
    valid = prof.valid
    clear = (prof.displacement > fit.threshold + 5 * prof.noise)[valid]
    gross = (prof.clutter | prof.spike)[valid]
    assert not np.any(fit.inliers & clear)
    assert not np.any(fit.inliers & gross)
    # Nearly every clean point is an inlier.
    clean = ~prof.outlier[valid]
    assert fit.inliers[clean].mean() > 0.98


def test_line_parameters_exact_on_planted_line(rng):
    x = np.linspace(-15, 15, 1000)
    phi, rho = 1.3, 2.0
    z = (rho - x * math.cos(phi)) / math.sin(phi) + rng.normal(0, 0.002, x.size)
    out = rng.random(x.size) < 0.4
    z[out] += rng.uniform(0.1, 2.0, out.sum())
    fit = R.ransac(np.column_stack((x, z)), "line", threshold=0.008, rng=0)
    assert fit
    assert abs(fit.model.params["phi"] - phi) < 2e-4
    assert abs(fit.model.params["rho"] - rho) < 2e-3
    assert not np.any(fit.inliers & out)


def test_same_seed_same_result():
    prof = make_profile("poly4", outlier_fraction=0.4, rng=5)
    a = R.ransac(prof.points, "poly4", rng=42)
    b = R.ransac(prof.points, "poly4", rng=42)
    assert a.model.params == b.model.params
    assert np.array_equal(a.inliers, b.inliers)
    assert (a.iterations, a.t_max, a.score) == (b.iterations, b.t_max, b.score)
    gen1, gen2 = np.random.default_rng(9), np.random.default_rng(9)
    assert R.ransac(prof.points, "line", rng=gen1).to_dict() == \
        R.ransac(prof.points, "line", rng=gen2).to_dict()


def test_stops_exactly_at_t_max_and_caps():
    prof = make_profile("line", outlier_fraction=0.5, rng=2)
    fit = R.ransac(prof.points, "line", threshold=0.015, rng=1, refine=False)
    assert fit.iterations == fit.t_max
    # t_max follows from the final inlier ratio (the best model was the last to update it).
    assert fit.t_max == R.max_trials_for(0.99, fit.n_inliers / len(fit.inliers), 2)
    capped = R.ransac(prof.points, "poly6", threshold=0.015, rng=1, max_trials=3)
    assert capped.iterations == 3


def test_ransac_scoring_also_works():
    prof = make_profile("circle", outlier_fraction=0.3, rng=4)
    fit = R.ransac(prof.points, "circle", scoring="ransac", rng=2)
    assert fit and fit.scoring == "ransac"
    assert fit.score == len(fit.inliers) - fit.n_inliers
    assert _boundary_rms(fit.model, prof) < 0.004


def test_too_few_points_is_a_failure_not_an_error():
    fit = R.ransac(np.array([[0.0, 0.0], [1.0, 1.0]]), "circle", threshold=0.01)
    assert not fit
    assert "too few points" in fit.reason
    assert fit.model is None and fit.inliers.shape == (2,)
    fit = R.ransac(np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]), "line", threshold=0.01)
    assert not fit and "too few inliers" in fit.reason


@pytest.mark.parametrize("model", ["line", "poly3", "circle"])
def test_degenerate_input_is_a_failure(model):
    pts = np.tile([[1.0, 2.0]], (50, 1))
    fit = R.ransac(pts, model, threshold=0.01, rng=0, max_trials=200)
    assert not fit
    assert fit.reason == "all samples degenerate"
    assert fit.trials_degenerate == fit.iterations == 200


def test_collinear_points_are_degenerate_for_a_circle():
    x = np.linspace(0, 10, 40)
    fit = R.ransac(np.column_stack((x, 2 * x)), "circle", threshold=0.01, rng=0, max_trials=100)
    assert not fit and fit.reason == "all samples degenerate"


def test_bad_input_raises_data_error():
    with pytest.raises(DataError, match=r"\(N, 2\)"):
        R.ransac(np.zeros((10, 3)), "line")
    pts = np.column_stack((np.arange(10.0), np.zeros(10)))
    pts[3, 1] = np.nan
    with pytest.raises(DataError, match="NaN"):
        R.ransac(pts, "line", threshold=0.01)
    with pytest.raises(DataError, match="NaN"):
        R.ransac(pts, "line")
    with pytest.raises(DataError, match="scoring"):
        R.ransac(pts[:3], "line", threshold=0.01, scoring="lmeds")


def test_automatic_threshold_is_three_sigmas_of_the_noise():
    prof = make_profile("poly4", noise=0.008, outlier_fraction=0.4, rng=8)
    fit = R.ransac(prof.points, "poly4", rng=0)
    assert 2.5 * 0.008 < fit.threshold < 3.5 * 0.008
    quiet = make_profile("line", noise=0.0, rng=8)
    assert R.ransac(quiet.points, "line", rng=0).threshold == R.THRESHOLD_FLOOR


def test_numpy_path_recovers_an_ellipse():
    prof = make_profile("ellipse", outlier_fraction=0.3, n_points=800, rng=6)
    fit = R.ransac(prof.points, "ellipse", threshold=0.02, rng=1)
    assert fit, fit.reason
    assert _boundary_rms(fit.model, prof) < 0.01
    assert not np.any(fit.inliers & (prof.clutter | prof.spike)[prof.valid])


def test_initial_model_tried_first():
    prof = make_profile("poly4", outlier_fraction=0.3, rng=12)
    cold = R.ransac(prof.points, "poly4", threshold=0.015, rng=1)
    warm = R.ransac(prof.points, "poly4", threshold=0.015, rng=2, initial=cold.model)
    assert warm.iterations <= 3
    assert np.array_equal(warm.inliers, cold.inliers)
    assert _boundary_rms(warm.model, prof) < 0.004
