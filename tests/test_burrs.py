"""Burr sign test: orientation, epsilon, planted burrs found, clean profiles clean, invariance."""
import math

import numpy as np
import pytest

from deburr_lab import burrs
from deburr_lab.engine.profile import process_profile
from deburr_lab.errors import DataError
from deburr_lab.models import get_model
from deburr_lab.sim.synthetic import FAMILIES, make_profile

NOISE = 0.005   # the synthetic LJ-X8080 preset's z noise, mm


def _flat(n=401, half_width=2.0):
    x = np.linspace(-half_width, half_width, n)
    return x, np.zeros(n)


def _line(phi=math.pi / 2, rho=0.0):
    return get_model("line").from_params(phi=phi, rho=rho)


def _segment_f1(found, planted):
    """Per-burr F1: a planted burr is found when a detected segment overlaps its x-span."""
    def overlaps(a, b):
        return a[0] <= b[1] and b[0] <= a[1]

    det = [(s.x_start, s.x_end) for s in found]
    tru = [(s["x_start"], s["x_end"]) for s in planted]
    tp = sum(any(overlaps(t, d) for d in det) for t in tru)
    fp = sum(not any(overlaps(d, t) for t in tru) for d in det)
    fn = len(tru) - tp
    return tp, fp, fn


# ------------------------------------------------------------------ orientation (Fig. 5a)

@pytest.mark.parametrize("sensor, expected", [((0.0, 50.0), 1), ((0.0, -50.0), -1), ((3.0, 0.1), 1)])
def test_orientation_of_a_line_follows_the_sensor(sensor, expected):
    assert burrs.orientation(_line(), sensor) == expected


def test_orientation_of_a_circle_inside_and_outside():
    circle = get_model("circle").from_params(xc=0.0, zc=0.0, r=10.0)
    assert burrs.orientation(circle, (0.0, 30.0)) == 1      # outside: the model's own sign
    assert burrs.orientation(circle, (0.0, 2.0)) == -1      # sensor inside a bore: flipped
    pts = np.array([[0.0, 10.5], [0.0, 9.5]])
    # With the sensor inside, material is outside: the outer point is inside the workpiece.
    np.testing.assert_allclose(burrs.oriented_distance(circle, pts, (0.0, 2.0)), [-0.5, 0.5])


def test_sensor_on_the_boundary_is_an_error():
    with pytest.raises(DataError, match="lies on the fitted boundary"):
        burrs.orientation(_line(), (1.0, 0.0))


def test_workpiece_region_of_a_square_is_where_every_f_is_nonpositive():
    # Fig. 5b: a square [0, 10]^2 of four lines, sensor far outside along a diagonal.
    line = get_model("line")
    square = [line.from_params(phi=math.pi / 2, rho=10.0), line.from_params(phi=math.pi / 2, rho=0.0),
              line.from_params(phi=0.0, rho=0.0), line.from_params(phi=0.0, rho=10.0)]
    # Each side's sensor: one point outside that side only is enough to orient it.
    sensors = [(5.0, 20.0), (5.0, -20.0), (-20.0, 5.0), (20.0, 5.0)]
    pts = np.array([[5.0, 5.0], [0.5, 9.5], [5.0, 11.0], [-1.0, 5.0], [11.0, 11.0]])
    inside = np.ones(len(pts), dtype=bool)
    for model, sensor in zip(square, sensors):
        inside &= burrs.workpiece_region([model], pts, sensor)
    assert inside.tolist() == [True, True, False, False, False]
    # With one sensor for all four sides the far sides point the wrong way: the region is empty.
    assert not burrs.workpiece_region(square, pts, (5.0, 20.0)).any()


# ------------------------------------------------------------------ epsilon

def test_auto_epsilon_is_three_robust_sigmas_with_a_sensor_floor():
    r = np.random.default_rng(3).normal(0.0, 0.02, 50_000)
    assert burrs.auto_epsilon(r) == pytest.approx(0.06, rel=0.02)
    # A few gross outliers do not move a MAD-based scale.
    r[:500] = 5.0
    assert burrs.auto_epsilon(r) == pytest.approx(0.06, rel=0.03)
    assert burrs.auto_epsilon(np.zeros(100), sensor_precision=0.004) == pytest.approx(0.012)
    assert burrs.auto_epsilon(np.zeros(100), k=2.0) == pytest.approx(2 * burrs.SENSOR_PRECISION)


def test_user_epsilon_is_used_and_reported():
    x, z = _flat()
    res = burrs.detect_burrs(x, z + 0.04 * (np.abs(x) < 0.5), None, _line(), eps=0.05)
    assert res.eps == 0.05 and res.eps_rule == "user" and not res.segments
    res = burrs.detect_burrs(x, z + 0.04 * (np.abs(x) < 0.5), None, _line(), eps=0.03)
    assert len(res.segments) == 1 and res.segments[0].height_mm == pytest.approx(0.04)
    assert "auto" in burrs.detect_burrs(x, z, None, _line()).eps_rule


# ------------------------------------------------------------------ segments, heights, areas

def test_parabolic_burr_height_and_area_known_answer():
    # A parabolic bump h (1 - (2u/w)^2) on z = 0 has area 2/3 h w; the sampling is 0.01 mm.
    x, z = _flat(n=401)
    z, truth = burrs.plant_bumps(x, z, bumps=[(0.3, 0.8, 0.2)])
    res = burrs.detect_burrs(x, z, None, _line(), eps=0.01)
    (seg,) = res.segments
    assert seg.height_mm == pytest.approx(0.2, abs=1e-3)
    assert seg.area_mm2 == pytest.approx(2 / 3 * 0.2 * 0.8, rel=0.01)
    # The mask is the bump above epsilon: inside the truth, and almost all of it.
    assert not (res.mask & ~truth).any() and res.mask.sum() >= 0.85 * truth.sum()
    assert seg.x_start == pytest.approx(0.3 - 0.4 * math.sqrt(1 - 0.05), abs=0.011)


def test_dropouts_are_never_burr():
    x, z = _flat()
    z, _ = burrs.plant_bumps(x, z, bumps=[(0.0, 1.0, 0.3)])
    valid = np.ones(x.size, dtype=bool)
    valid[195:206] = False
    z[195:206] = np.nan
    res = burrs.detect_burrs(x, z, valid, _line(), eps=0.01)
    assert not res.mask[~valid].any() and np.isnan(res.distance[~valid]).all()
    assert len(res.segments) == 1          # a shadow inside a burr does not split it in two


def test_isolated_spikes_are_reported_apart_from_burrs():
    x, z = _flat()
    z[[50, 120, 121, 380, 381, 382]] = 1.0
    z, _ = burrs.plant_bumps(x, z, bumps=[(1.0, 0.5, 0.2)])
    res = burrs.detect_burrs(x, z, None, _line(), eps=0.01)
    assert len(res.segments) == 1 and res.segments[0].x_start > 0.7
    assert np.flatnonzero(res.spikes).tolist() == [50, 120, 121, 380, 381, 382]
    assert not (res.mask & res.spikes).any()


def test_only_spikes_mean_no_burr():
    x, z = _flat()
    z[[100, 250, 251]] = 0.5
    res = burrs.detect_burrs(x, z, None, _line(), eps=0.01)
    assert not res.segments and not res.burr_present and res.test.pvalue == 1.0
    assert res.spikes.sum() == 3


# ------------------------------------------------------------------ the burr test

def _exact_longest_run_tail(length, n, p):
    """P(longest run of successes >= length) in n Bernoulli(p) trials, by the run-length chain."""
    state = np.zeros(length)
    state[0] = 1.0
    hit = 0.0
    for _ in range(n):
        new = np.zeros(length)
        new[0] = state.sum() * (1 - p)
        new[1:] = state[:-1] * p
        hit += state[-1] * p
        state = new
    return hit


@pytest.mark.parametrize("length, n, p", [(4, 3200, 0.00135), (3, 500, 0.01), (5, 1000, 0.05),
                                          (8, 2000, 0.1)])
def test_longest_run_pvalue_matches_the_exact_chain(length, n, p):
    exact = _exact_longest_run_tail(length, n, p)
    assert burrs.longest_run_pvalue(length, n, p) == pytest.approx(exact, rel=0.05)


def test_longest_run_pvalue_edge_cases():
    assert burrs.longest_run_pvalue(0, 10, 0.5) == 1.0
    assert burrs.longest_run_pvalue(11, 10, 0.5) == 0.0
    assert burrs.longest_run_pvalue(3, 10, 0.0) == 0.0


def test_burr_test_result_object():
    x, z = _flat()
    z = z + np.random.default_rng(0).normal(0.0, NOISE, x.size)
    z, _ = burrs.plant_bumps(x, z, bumps=[(0.0, 0.6, 0.1)])
    res = burrs.detect_burrs(x, z, None, _line())
    t = res.test
    assert t.burr_present and t.pvalue < 1e-10 and t.statistic >= 20 and t.n == x.size
    assert t.p0 == pytest.approx(0.5 * math.erfc(3 / math.sqrt(2)), rel=1e-9)
    assert "burr_present=True" in repr(t) and "BurrResult(n_burrs=1" in repr(res)
    ci = t.ci()
    assert ci.low < t.n_exceed / t.n < ci.high and ci.low > t.p0
    assert res.to_dict()["test"]["burr_present"] is True


# ------------------------------------------------------------------ planted burrs on every family

@pytest.mark.parametrize("family", FAMILIES)
def test_planted_burrs_are_found_on_every_family(family):
    """F1 >= 0.98 over seeded profiles, burrs 5-20 noise sigmas high (the pipeline's own fit).

    The superellipse's RANSAC takes ~15 s per profile, so it is scored against its true model.
    """
    tp = fp = fn = 0
    for seed in range(4):
        p = make_profile(family, burrs=3, burr_height=(5 * NOISE, 20 * NOISE), spikes=2,
                         dropouts=1, rng=1000 * seed + len(family))
        if family == "superellipse":
            found = burrs.detect_burrs(p.x, p.z, p.valid, p.truth_model(), sensor=p.sensor).segments
        else:
            found = process_profile(p.x, p.z, p.valid, model=family, sensor=p.sensor,
                                    rng=seed).burrs.segments
        a, b, c = _segment_f1(found, p.burr_segments)
        tp, fp, fn = tp + a, fp + b, fn + c
    f1 = 2 * tp / (2 * tp + fp + fn)
    assert f1 >= 0.98, (tp, fp, fn)


def test_clean_profiles_give_no_burr_segment():
    """At most 1 % of 500 seeded burr-free profiles (half with spikes) show a burr segment."""
    families = ("line", "poly2", "poly3", "poly4", "circle")
    false = 0
    for seed in range(500):
        family = families[seed % len(families)]
        p = make_profile(family, n_points=800, width=16.0, spikes=2 * (seed % 2), rng=seed)
        res = process_profile(p.x, p.z, p.valid, model=family, sensor=p.sensor, rng=seed)
        false += bool(res.burrs.segments) or res.burr_present
    assert false <= 5


# ------------------------------------------------------------------ invariance

def _rigid(points, angle, shift):
    c, s = math.cos(angle), math.sin(angle)
    return points @ np.array([[c, s], [-s, c]]) + shift


@pytest.mark.parametrize("family", ["line", "circle", "corner"])
def test_burr_mask_is_unchanged_by_a_rigid_motion(family):
    p = make_profile(family, burrs=3, spikes=2, dropouts=1, rng=7)
    base = burrs.detect_burrs(p.x, p.z, p.valid, p.truth_model(), sensor=p.sensor)
    angle, shift = 0.7, np.array([120.0, -35.0])
    pts = _rigid(np.column_stack([p.x, np.nan_to_num(p.z)]), angle, shift)
    sensor = _rigid(np.asarray(p.sensor)[None, :], angle, shift)[0]
    truth = p.params
    if family == "line":
        moved = get_model("line").from_params(phi=truth["phi"] + angle,
                                               rho=truth["rho"] + shift @ [math.cos(truth["phi"] + angle),
                                                                           math.sin(truth["phi"] + angle)])
    elif family == "circle":
        centre = _rigid(np.array([[truth["xc"], truth["zc"]]]), angle, shift)[0]
        moved = get_model("circle").from_params(xc=centre[0], zc=centre[1], r=truth["r"])
    else:
        vertex = _rigid(np.array([[truth["xc"], truth["zc"]]]), angle, shift)[0]
        moved = get_model("corner").from_params(xc=vertex[0], zc=vertex[1], phi1=truth["phi1"] + angle,
                                                 phi2=truth["phi2"] + angle)
    res = burrs.detect_burrs(pts[:, 0], pts[:, 1], p.valid, moved, sensor=sensor)
    assert base.mask.any()
    np.testing.assert_array_equal(res.mask, base.mask)
    np.testing.assert_array_equal(res.spikes, base.spikes)
    np.testing.assert_allclose(res.distance, base.distance, atol=1e-9)
    # Flipping the sensor to the other side flips the sign: the burrs are then inside the material.
    other = burrs.detect_burrs(p.x, p.z, p.valid, p.truth_model(),
                               sensor=2 * np.asarray(p.truth_model().project(np.asarray(p.sensor)[None]))[0]
                               - np.asarray(p.sensor))
    assert other.sign == -base.sign and not (other.mask & base.mask).any()


def test_translation_of_a_polynomial_profile_through_the_pipeline():
    p = make_profile("poly4", burrs=2, rng=21)
    a = process_profile(p.x, p.z, p.valid, model="poly4", rng=5)
    b = process_profile(p.x + 250.0, p.z - 40.0, p.valid, model="poly4", rng=5)
    np.testing.assert_array_equal(a.burrs.mask, b.burrs.mask)
    assert len(a.burrs.segments) == 2


# ------------------------------------------------------------------ bad input

def test_bad_inputs_raise_data_error():
    x, z = _flat()
    with pytest.raises(DataError, match="differ in length"):
        burrs.detect_burrs(x, z[:-1], None, _line())
    with pytest.raises(DataError, match="all dropouts"):
        burrs.detect_burrs(x, np.full(x.size, np.nan), None, _line())
    with pytest.raises(DataError, match="eps must be"):
        burrs.detect_burrs(x, z, None, _line(), eps=-1.0)
    with pytest.raises(DataError, match="eps must be"):
        burrs.detect_burrs(x, z, None, _line(), eps="big")
    with pytest.raises(DataError, match="fitted model"):
        burrs.detect_burrs(x, z, None, None)
    with pytest.raises(DataError, match="inliers has"):
        burrs.detect_burrs(x, z, None, _line(), inliers=np.ones(3, dtype=bool))


def test_plant_bumps_leaves_dropouts_alone():
    x = np.linspace(0.0, 1.0, 11)
    z = np.zeros(11)
    z[5] = np.nan
    z2, truth = burrs.plant_bumps(x, z, bumps=[(0.5, 0.6, 1.0)])
    assert np.isnan(z2[5]) and not truth[5] and truth[[3, 4, 6, 7]].all()


@pytest.mark.slow
def test_clean_full_size_profiles_of_every_fast_family():
    """The same bound on 500 full LJ-X8080 profiles (3,200 points) over nine families."""
    families = ("line", "poly1", "poly2", "poly3", "poly4", "poly5", "poly6", "circle", "corner")
    false = 0
    for seed in range(500):
        family = families[seed % len(families)]
        p = make_profile(family, spikes=2 * (seed % 2), dropouts=seed % 3, rng=10_000 + seed)
        res = process_profile(p.x, p.z, p.valid, model=family, sensor=p.sensor, rng=seed)
        false += bool(res.burrs.segments) or res.burr_present
    assert false <= 5


# ------------------------------------------------------------------ the compiled burr stage
@pytest.mark.parametrize("family", FAMILIES)
def test_compiled_stage_equals_the_numpy_detector(family):
    """detect_burrs runs the compiled batch stage (burrs.find_burrs); the numpy detector it
    replaced (tests/oracles/burrs_reference.py) gives the same masks, segments, epsilon and test,
    to the bit, on planted burrs, spikes and clutter, with every option."""
    from oracles.burrs_reference import detect_burrs_reference

    for seed in range(3):
        p = make_profile(family, n_points=800, burrs=3, spikes=3, outlier_fraction=0.2,
                         dropouts=1, rng=seed)
        model = p.truth_model()
        for kw in (dict(), dict(eps=0.01), dict(sensor=(0.0, -100.0)),
                   dict(inliers=p.valid & ~p.burr), dict(min_points=2, max_gap=0)):
            want = detect_burrs_reference(p.x, p.z, p.valid, model, **kw)
            got = burrs.detect_burrs(p.x, p.z, p.valid, model, **kw)
            np.testing.assert_array_equal(got.mask, want.mask)
            np.testing.assert_array_equal(got.spikes, want.spikes)
            np.testing.assert_array_equal(got.distance, want.distance)
            assert got.segments == want.segments and got.test == want.test
            assert (got.eps, got.sigma, got.sign, got.eps_rule) == \
                (want.eps, want.sigma, want.sign, want.eps_rule)


def test_the_stage_sums_in_numpys_order():
    """The burr areas' sum is numpy's pairwise sum to the bit (any length)."""
    from deburr_lab.numeric import pairwise_sum

    rng = np.random.default_rng(1)
    for n in list(range(0, 300)) + [1000, 3199, 20000]:
        a = rng.normal(size=n) * 10 ** rng.uniform(-5, 5, size=n)
        assert pairwise_sum(a, n) == float(np.sum(a)), n


def test_a_batch_of_profiles_is_each_profile_alone():
    """find_burrs on several packed profiles = find_burrs on each one (rows do not mix)."""
    profs = [make_profile("poly2", n_points=300 + 50 * k, burrs=2, rng=k) for k in range(4)]
    m = max(len(p.points) for p in profs)
    d = np.zeros((4, m))
    x = np.zeros((4, m))
    nv = np.array([len(p.points) for p in profs])
    for k, p in enumerate(profs):
        pts = p.points
        r = p.truth_model().residuals(pts)
        d[k, : len(r)], x[k, : len(r)] = r, pts[:, 0]
    feet = [p.truth_model().project(p.points) for p in profs]
    both = burrs.find_burrs(d, x, nv, None, "auto", feet=lambda i: feet[i])
    for k in range(4):
        one = burrs.find_burrs(d[k: k + 1, : nv[k]], x[k: k + 1, : nv[k]], nv[k: k + 1], None,
                               "auto", feet=lambda i, k=k: feet[k])
        assert both.eps[k] == one.eps[0] and both.pvalue[k] == one.pvalue[0]
        np.testing.assert_array_equal(both.burr(k), one.burr(0))
        assert both.segment_list(k) == one.segment_list(0)


def test_local_scale_lets_epsilon_follow_a_shiny_band():
    """find_burrs' local_scale (the engine's: local_noise_scales of the distances, relative): a
    band of 4x the noise gets 4x epsilon - no noise chains there - and a 30 um burr on the matte
    part (6 sigma) is still found; without it the band's noise is called burr."""
    from deburr_lab.fit.threshold import local_noise_scales

    gen = np.random.default_rng(13)
    x = np.linspace(-15.0, 15.0, 3000)
    sigma = np.where(np.abs(x - 5.0) < 3.0, 0.02, 0.005)
    d = gen.normal(0.0, 1.0, x.size) * sigma
    d[(x > -8.0) & (x < -7.5)] += 0.03
    nv = np.array([x.size])
    rel = local_noise_scales(x[None], d[None], nv, relative=True)
    plain = burrs.find_burrs(d[None], x[None], nv, None, "auto", significance=False)
    local = burrs.find_burrs(d[None], x[None], nv, None, "auto", local_scale=rel,
                             significance=False)
    band = lambda t: [(a, b) for a, b in zip(t.x_start, t.x_end) if abs(0.5 * (a + b) - 5) < 3]
    assert band(plain.segments) and not band(local.segments)
    # the re-test against the noise beside each chain (the default) rejects the band's chains
    # even without the local scale
    assert not band(burrs.find_burrs(d[None], x[None], nv, None, "auto").segments)
    segs = list(zip(local.segments.x_start, local.segments.x_end))
    assert len(segs) == 1 and -8.0 <= segs[0][0] < segs[0][1] <= -7.5
    # heights are read on the real distances, not the scaled ones
    assert local.segments.height[0] == pytest.approx(d[(x > -8.0) & (x < -7.5)].max())


# ------------------------------------------------------------------ the re-test beside each chain
def _ar1_band(seed, burr=None):
    """A profile's distances: AR(1) noise (phi 0.5, 5 um) with a 4x band over x in 0..6 mm,
    and a 12-point bump of ``burr`` mm on the matte part; (x, d, band mask)."""
    gen = np.random.default_rng(seed)
    x = np.linspace(-15.0, 15.0, 3000)
    e = np.empty(x.size)
    e[0] = gen.normal()
    for j in range(1, x.size):
        e[j] = 0.5 * e[j - 1] + math.sqrt(1 - 0.25) * gen.normal()
    band = (x > 0.0) & (x < 6.0)
    d = e * np.where(band, 0.02, 0.005)
    if burr is not None:
        d[1000:1012] += burr
    return x, d, band


def test_retest_removes_noise_chains_an_underestimated_epsilon_finds():
    """Epsilon set from the matte part's noise (the user's sigma, given as the level that the
    stage's MAD would be with no band at all) chains the band's noise into burrs; re-tested
    against the noise beside them they are spikes - and the statistics follow - while a 10-sigma
    bump on the matte part stays a burr. (Known answer: the band holds 600 points of noise at
    4x; with eps at 3 matte sigmas = 0.75 band sigmas ~45 % of them exceed it.)"""
    x, d, band = _ar1_band(3, burr=0.05)
    nv = np.array([x.size])
    # the fit's inliers: the matte part only (a threshold carried from a matte profile)
    inl = (~band)[None]
    off = burrs.find_burrs(d[None], x[None], nv, inl, "auto", significance=False)
    on = burrs.find_burrs(d[None], x[None], nv, inl, "auto")
    in_band = lambda t: int(np.count_nonzero((t.x_start > 0.0) & (t.x_end < 6.0)))
    assert in_band(off.segments) >= 5 and in_band(on.segments) == 0
    kept = list(zip(on.segments.first.tolist(), on.segments.last.tolist()))
    assert kept == [(1000, 1011)]
    # nothing else moved: the same epsilon, exceedances; the dropped chains' points are spikes
    assert on.eps[0] == off.eps[0] and on.n_exceed[0] == off.n_exceed[0]
    assert on.n_burrs[0] == 1 and on.burr(0).sum() == 12
    assert on.n_spikes[0] == off.n_spikes[0] + off.burr(0).sum() - 12
    assert on.spikes(0).sum() == on.n_spikes[0]
    assert on.longest[0] == 12


def test_retest_leaves_a_users_epsilon_alone():
    x, d, band = _ar1_band(4)
    nv = np.array([x.size])
    for eps in (0.01, np.array([0.01])):
        a = burrs.find_burrs(d[None], x[None], nv, None, eps)
        b = burrs.find_burrs(d[None], x[None], nv, None, eps, significance=False)
        assert len(a.segments) == len(b.segments) > 0
        np.testing.assert_array_equal(a.flags, b.flags)


def test_retest_reads_the_noise_below_the_surface_only():
    """A wide low burr (3.5 sigma over 300 points) broken into several chains by noise dips is
    kept whole: the material beside each chain is above the surface, not noise."""
    gen = np.random.default_rng(5)
    x = np.linspace(-15.0, 15.0, 3000)
    d = gen.normal(0.0, 0.005, x.size)
    d[1200:1500] += 0.0175
    found = burrs.find_burrs(d[None], x[None], np.array([x.size]), None, "auto")
    off = burrs.find_burrs(d[None], x[None], np.array([x.size]), None, "auto",
                           significance=False)
    assert len(off.segments) >= 2
    np.testing.assert_array_equal(found.flags, off.flags)


def test_retest_does_not_count_a_lone_spike_run():
    """A 3-point spike (50 sigma) merged over the 2-point gap with one noise point at 3.5 sigma
    is no burr (the min_points rule calls the run alone a spike); a burr whose tall 3-point top
    has 4 flank points above epsilon, and a sawtooth of two tall 2-point teeth with noise points
    between them, are."""
    gen = np.random.default_rng(7)
    sigma = 0.005
    d = gen.normal(0.0, 1.0, 3000).clip(-2.5, 2.5) * sigma
    d[500:506] = np.array([50.0, 50.0, 50.0, 0.0, 0.0, 3.5]) * sigma         # spike + noise
    d[1500:1507] = np.array([4.0, 5.0, 40.0, 60.0, 40.0, 5.0, 4.0]) * sigma   # burr, tall top
    d[2500:2506] = np.array([40.0, 40.0, 0.0, 0.0, 40.0, 40.0]) * sigma      # two teeth
    x = np.linspace(-15.0, 15.0, 3000)
    nv = np.array([x.size])
    sig = np.array([sigma])
    chains = np.array([[0, 500, 505, 4], [0, 1500, 1506, 7], [0, 2500, 2505, 4]])
    assert burrs.beside_noise(d[None], chains, sig, np.array([np.nan])).tolist() == \
        [False, True, True]
    found = burrs.find_burrs(d[None], x[None], nv, None, "auto")
    off = burrs.find_burrs(d[None], x[None], nv, None, "auto", significance=False)
    assert off.segments.first.tolist() == [500, 1500, 2500]
    assert found.segments.first.tolist() == [1500, 2500]
