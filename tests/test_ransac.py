import math

import numpy as np
import pytest

from deburr_lab import fit as R
from deburr_lab.errors import DataError
from deburr_lab.sim.synthetic import make_profile, make_sweep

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


# ------------------------------------------------------------------------- sequential fits
@pytest.mark.parametrize("seed", [0, 3, 7])
def test_fit_corner_recovers_the_vertex_within_its_uncertainty(seed):
    prof = make_profile("corner", outlier_fraction=0.4, burrs=2, spikes=3, rng=seed)
    res = R.fit_corner(prof.points, rng=1)
    assert res, res.reason
    truth = np.array([prof.params["xc"], prof.params["zc"]])
    err = res.corner - truth
    # Vertex error: well under a micron with 5 um noise on ~1000-point faces, and within
    # 5 sigma of the propagated covariance (the covariance is honest, not decorative).
    assert np.hypot(*err) < 0.002
    maha = float(err @ np.linalg.solve(res.corner_cov, err))
    assert maha < 25.0
    assert not np.any(res.inliers1 & res.inliers2)
    phis = sorted([res.model.params["phi1"], res.model.params["phi2"]])
    assert np.allclose(phis, sorted([prof.params["phi1"], prof.params["phi2"]]), atol=2e-3)


def test_fit_corner_rejects_a_ghost_line_under_the_surface(rng, edge_with_ghost):
    pts, is_ghost = edge_with_ghost(rng)
    # Without the guard the second face is the ghost: it is the biggest line left.
    first = R.ransac(pts, "line", threshold=0.015, rng=0)
    second = R.ransac(pts[~first.inliers], "line", threshold=0.015, rng=0)
    assert second.n_inliers > 700
    res = R.fit_corner(pts, threshold=0.015, rng=0)
    assert res, res.reason
    assert not np.any(res.inliers & is_ghost)
    assert np.allclose(res.corner, [10.0, 0.0], atol=0.002)


def test_fit_corner_fails_clearly_without_a_second_face(rng):
    x = np.linspace(-10, 10, 500)
    pts = np.column_stack((x, 0.1 * x + rng.normal(0, 0.003, x.size)))
    res = R.fit_corner(pts, threshold=0.012, rng=0)
    assert not res
    assert "second face" in res.reason
    assert np.isnan(res.corner).all()


def test_fit_head_tail_finds_the_split(rng):
    x = np.linspace(-12, 12, 2400)
    z = np.where(x < 2.0, 0.2 * x, 0.4 + 0.5 * (x - 2.0) - 0.05 * (x - 2.0) ** 2)
    z = z + rng.normal(0, 0.004, x.size)
    out = rng.random(x.size) < 0.2
    z[out] += rng.uniform(0.1, 1.0, out.sum())
    res = R.fit_head_tail(np.column_stack((x, z)), "line", "poly2", rng=0)
    assert res, res.reason
    assert abs(res.split_x - 2.0) < 0.05
    assert abs(res.head.model.params["phi"] - math.atan2(1.0, -0.2)) < 1e-3
    p = res.tail.model.params
    tail_true = 0.4 + 0.5 * (x[x > 3] - 2.0) - 0.05 * (x[x > 3] - 2.0) ** 2
    assert np.max(np.abs(res.tail.model(x[x > 3]) - tail_true)) < 0.003, p
    assert not np.any(res.inliers & out & (z > 0.3 + np.abs(x)))


# ------------------------------------------------------------------------------ tracking
@pytest.mark.parametrize("family", ["line", "poly4", "circle"])
def test_tracker_matches_cold_start_on_a_sweep(family):
    sweep = make_sweep(family, 12, drift=0.01, rng=21, outlier_fraction=0.3)
    tracker = R.Tracker(family, threshold=0.015, rng=0)
    for prof in sweep:
        warm = tracker.fit(prof.points)
        cold = R.ransac(prof.points, family, threshold=0.015, rng=1)
        assert warm and cold
        # Same model as a cold start: same inliers (but for a handful at the band's edge) and
        # the same curve to a fraction of a micron.
        assert np.mean(warm.inliers != cold.inliers) < 0.002
        curve = prof.true_curve(300)
        assert np.max(np.abs(warm.model.residuals(curve) - cold.model.residuals(curve))) < 5e-4
    assert tracker.n_warm == len(sweep) - 1 and tracker.n_cold == 1
    assert warm.iterations <= 3


@pytest.mark.parametrize("family", ["line", "poly4", "circle"])
def test_track_batch_matches_cold_starts_and_planted_truth(family):
    sweep = make_sweep(family, 15, drift=0.01, rng=22, outlier_fraction=0.3)
    res = R.track([p.points for p in sweep], family, threshold=0.015, rng=3)
    assert len(res) == 15 and res.success.all() and res.cold.tolist() == [True] + [False] * 14
    assert (res.iterations[1:] <= 3).all()
    for i, prof in enumerate(sweep):
        cold = R.ransac(prof.points, family, threshold=0.015, rng=i)
        k = prof.points.shape[0]
        assert np.mean(res.inliers[i, :k] != cold.inliers) < 0.002
        assert abs(int(res.n_inliers[i]) - cold.n_inliers) <= 0.002 * k
        curve = prof.true_curve(300)
        model = res.model(i)
        # planted truth recovered to a fraction of the 5 um noise
        assert np.sqrt(np.mean(model.residuals(curve) ** 2)) < 2e-3
        # planted outliers never among the inliers (burr points clear of the band, clutter, spikes)
        clear = (prof.displacement > 0.015 + 5 * prof.noise)[prof.valid]
        gross = (prof.clutter | prof.spike)[prof.valid]
        assert not np.any(res.inliers[i, :k] & (clear | gross))
        one = res.result(i)
        assert one and one.n_inliers == res.n_inliers[i] and one.model.name == family
    named = dict(zip(res.param_names, res.params[5]))
    assert named == pytest.approx(res.model(5).params, rel=1e-12, abs=1e-12)


def test_track_continues_a_tracker_bit_for_bit():
    # track(initial=, initial_ratio=, seeds=) picks up where Tracker.fit(points, rng=int) left off
    sweep = make_sweep("poly2", 8, drift=0.02, rng=24, outlier_fraction=0.25)
    secs = [p.points for p in sweep]
    tracker = R.Tracker("poly2", threshold=0.015)
    first = tracker.fit(secs[0], rng=50)
    rest = [tracker.fit(p, rng=51 + i) for i, p in enumerate(secs[1:])]
    cont = R.track(secs[1:], "poly2", threshold=0.015, seeds=np.arange(51, 58),
                   initial=first.model, initial_ratio=first.inlier_ratio)
    for i, res in enumerate(rest):
        assert cont.model(i).params == res.model.params
        np.testing.assert_array_equal(cont.inliers[i, : len(res.inliers)], res.inliers)
        assert cont.iterations[i] == res.iterations
    assert not cont.cold.any()
    with pytest.raises(DataError, match="initial model"):
        R.track(secs, "line", threshold=0.015, initial=first.model)


def test_track_same_seed_same_result_and_failures_reported():
    sweep = make_sweep("line", 6, drift=0.01, rng=23, outlier_fraction=0.2)
    secs = [p.points for p in sweep]
    secs[3] = secs[3][:3]                          # too few points for min_inliers
    bad = secs[4].copy()
    bad[10, 1] = np.nan
    secs[4] = bad
    a = R.track(secs, "line", threshold=0.015, rng=7)
    b = R.track(secs, "line", threshold=0.015, rng=7)
    np.testing.assert_array_equal(a.params, b.params)
    np.testing.assert_array_equal(a.inliers, b.inliers)
    assert a.success.tolist() == [True, True, True, False, False, True]
    assert "NaN" in a.reason[4] and "too few" in a.reason[3]
    assert a.model(3) is None and not a.result(4)
    assert not a.inliers[3].any() and not a.inliers[4].any()
    # the section after the failures still tracks (from section 2's model)
    assert not a.cold[5]
    with pytest.raises(DataError, match="compiled families"):
        R.track(secs, "ellipse", threshold=0.015)
    auto = R.track(secs[:3], "line", rng=0)        # automatic threshold from the first section
    assert auto.success.all() and 0.003 <= auto.threshold < 0.05


def test_tracker_falls_back_to_a_cold_start_when_the_section_changes():
    a = make_profile("line", params={"phi": 1.5, "rho": 0.0}, outlier_fraction=0.2, rng=1)
    b = make_profile("line", params={"phi": 1.9, "rho": 3.0}, outlier_fraction=0.2, rng=2)
    tracker = R.Tracker("line", threshold=0.015, rng=0)
    tracker.fit(a.points)
    res = tracker.fit(b.points)
    # The previous line holds almost none of the new points: either the wide-band refit from the
    # crossing lands on the new line, or the loop samples globally (a cold start with the old
    # model as the one to beat); in both cases the new line, with the inliers of a cold start.
    assert res
    assert abs(res.model.params["phi"] - 1.9) < 1e-3
    cold = R.ransac(b.points, "line", threshold=0.015, rng=5)
    assert abs(res.n_inliers - cold.n_inliers) <= 0.002 * cold.n_inliers
    cold = R.ransac(b.points, "line", threshold=0.015, rng=1)
    assert np.mean(res.inliers != cold.inliers) < 0.002


def test_fit_corner_rejects_clutter_under_the_second_face(rng, edge_with_ghost):
    # Ghost parallel to the chamfer, 1 mm under it, with more points than the chamfer itself.
    pts, _ = edge_with_ghost(rng, ghost_points=0, face2_points=500)
    xg = rng.uniform(10.5, 15.5, 900)
    ghost = np.column_stack((xg, -(xg - 10.0) - 1.0 + rng.normal(0, 0.004, xg.size)))
    allp = np.concatenate([pts, ghost])
    res = R.fit_corner(allp, threshold=0.015, rng=0)
    assert res, res.reason
    assert any("clutter" in why for why in res.rejected)
    assert not np.any(res.inliers[len(pts):])
    assert np.allclose(res.corner, [10.0, 0.0], atol=0.002)


def test_cutter_circle_is_tangent_to_both_faces_in_a_concave_corner():
    from deburr_lab.figures.fig_ransac import cutter_circle
    from deburr_lab.models import Corner

    # A 90-degree V groove opening upwards (faces at +-45 deg from the vertex).
    x = np.linspace(-10, 10, 2001)
    pts = np.column_stack((x, np.abs(x)))
    res = R.fit_corner(pts, threshold=0.01, rng=0)
    assert res and isinstance(res.model, Corner)
    centre, concave = cutter_circle(res, radius=3.0)
    assert concave
    for line in res.lines:
        assert abs(abs(line.residuals(centre[None])[0]) - 3.0) < 1e-9
    # Centre on the bisector, r / sin(45 deg) above the vertex.
    assert np.allclose(centre, [0.0, 3.0 / math.sin(math.pi / 4)], atol=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("family", ["line", "poly4", "circle", "corner"])
def test_200_profile_statistics(family):
    """Benchmark mix (noise 2-10 um, 5-50 % outliers, dropouts): <= 1 % failures, p90 boundary
    RMS under 1 um and no planted clutter or spike among the inliers."""
    gen = np.random.default_rng(77)
    rms, fails = [], 0
    for _ in range(200):
        prof = make_profile(family, width=float(gen.uniform(30, 39)),
                            noise=float(gen.uniform(0.002, 0.010)),
                            outlier_fraction=float(gen.uniform(0.05, 0.5)),
                            dropouts=int(gen.integers(0, 4)), rng=int(gen.integers(2**62)))
        thr = max(3 * prof.noise, R.THRESHOLD_FLOOR)
        if family == "corner":
            fit = R.fit_corner(prof.points, threshold=thr, rng=gen)
        else:
            fit = R.ransac(prof.points, family, threshold=thr, rng=gen)
        if not fit:
            fails += 1
            continue
        rms.append(_boundary_rms(fit.model, prof))
        assert not np.any(fit.inliers & (prof.clutter | prof.spike)[prof.valid])
    assert fails <= 2
    assert np.percentile(rms, 90) < 0.001


def test_automatic_threshold_widens_on_real_quantised_rows():
    """Real SICK heights are quantised (z step 4.5 um) and textured: the 10 % quantile of the
    second differences is 0, and the 3 um floor it would give keeps < 35 % of the plane under
    the lying cylinder (AnalyzeHeightMap row 450, x in (-35, -3) mm: a flat face, see
    fig03_residuals_real). The automatic rule must reach the data's scatter: the first guess
    comes from the 25 % quantile, and the band around the first fit says how wide it is."""
    from deburr_lab import fit as R
    from deburr_lab import io

    pts = io.load_sick("AnalyzeHeightMap").profile(450).points
    seg = pts[(pts[:, 0] > -35) & (pts[:, 0] < -3)]
    z = seg[:, 1]
    d2 = np.abs(z[:-2] - 2 * z[1:-1] + z[2:])
    assert np.quantile(d2, 0.1) == 0.0
    narrow = R.ransac(seg, "line", threshold=R.THRESHOLD_FLOOR, rng=0)
    assert narrow.n_inliers < 0.35 * seg.shape[0]
    fit = R.ransac(seg, "line", rng=0)
    assert fit
    assert fit.n_inliers >= 0.8 * seg.shape[0]
    assert fit.threshold > 0.02


def test_automatic_threshold_is_not_widened_by_a_model_that_does_not_fit():
    # A line on a parabola (5 um noise): the band around the best line holds evenly spread
    # residuals (the curve, not noise); the cap from second differences keeps the threshold
    # near the noise instead of covering the curve (it reached 0.41 mm without it).
    from deburr_lab.fit.threshold import noise_from_differences

    prof = make_profile("poly2", burrs=2, spikes=2, rng=101)
    fit = R.ransac(prof.points, "line", rng=0)
    _, sigma_med = noise_from_differences(prof.points)
    assert fit.threshold <= 12 * sigma_med + 1e-12
    assert fit.threshold < 0.07


@pytest.mark.parametrize("deg", [2, 4, 6])
@pytest.mark.parametrize("n, moved", [(3200, 0), (3200, 37), (3203, 150), (3203, 190), (801, 700)])
def test_power_sums_carried_between_masks_match_a_fresh_pass(deg, n, moved):
    # The local optimisation carries a polynomial's power sums from one inlier mask to the next
    # (only the points that moved); they must equal a fresh pass over the new mask, including an
    # odd length (tail after the last 8-byte word) and the fallback when most points moved.
    from deburr_lab.fit import _ransac_kernels as K
    rng = np.random.default_rng(deg * 1000 + moved)
    U = np.sort(rng.uniform(-1, 1, n))
    Z = rng.normal(0, 2.0, n)
    old = rng.random(n) < 0.8
    new = old.copy()
    flip = rng.choice(n - 1, moved, replace=False)
    flip[:1] = n - 1  # (always one in the tail after the last 8-byte word, if any)
    new[flip] = ~new[flip]
    S = np.zeros(K.S_SIZE)
    K._poly_sums(U, Z, old, deg, S)
    K._poly_sums_update(U, Z, old, new, deg, S)
    fresh = np.zeros(K.S_SIZE)
    K._poly_sums(U, Z, new, deg, fresh)
    used = list(range(2 * deg + 1)) + [K.POLY_RHS + j for j in range(deg + 1)] + [K.POLY_COUNT]
    np.testing.assert_allclose(S[used], fresh[used], rtol=1e-12, atol=1e-9)
    assert S[K.POLY_COUNT] == new.sum()
