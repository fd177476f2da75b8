"""deburr_lab.fit.fit_corner: the same results as its numpy oracle, the guards' paths, the
fallbacks, and robustness on an independent generator against scikit-image's sequential fit."""
import json
import math

import numpy as np
import pytest

from deburr_lab import fit as R
from deburr_lab.errors import DataError
from deburr_lab.fit import corner as C
from deburr_lab.sim.synthetic import make_profile
from tests.oracles.corner_reference import fit_corner_reference

# The reference: ransac's numpy implementation (ransac.fit_corner is corner.fit_corner).
REFERENCE = fit_corner_reference

# Vertex, refined lines and covariance: sequential sums in the kernel instead of numpy's pairwise
# ones (a few ulps); everything else is compared exactly. A noise-free face has a covariance of
# rounding errors alone (~1e-34 mm**2): COV_ATOL (a vertex sigma of 1e-12 mm).
VERTEX_TOL = 1e-11
LINE_TOL = 1e-11
COV_RTOL = 1e-9
COV_ATOL = 1e-24


def _same_fit(f, g):
    assert type(f) is type(g)
    assert f.to_dict() == g.to_dict()
    assert np.array_equal(f.inliers, g.inliers)
    if f.model is None:
        assert g.model is None
        return
    assert f.model.params == g.model.params
    assert getattr(f.model, "x_range", None) == getattr(g.model, "x_range", None)
    assert f.model.t_range == g.model.t_range


def assert_same(new, ref):
    """``new`` (corner.fit_corner) equals ``ref`` (the reference implementation)."""
    assert type(new) is type(ref)
    assert new.success == ref.success
    assert new.reason == ref.reason
    assert new.rejected == ref.rejected
    assert new.iterations == ref.iterations
    assert new.threshold == ref.threshold or (math.isnan(new.threshold)
                                              and math.isnan(ref.threshold))
    assert np.array_equal(new.inliers1, ref.inliers1)
    assert np.array_equal(new.inliers2, ref.inliers2)
    assert len(new.fits) == len(ref.fits)
    for f, g in zip(new.fits, ref.fits):
        _same_fit(f, g)
    assert len(new.lines) == len(ref.lines)
    for a, b in zip(new.lines, ref.lines):
        assert abs(a.phi - b.phi) <= LINE_TOL and abs(a.rho - b.rho) <= LINE_TOL
    assert new.fallback == ref.fallback
    if ref.fallback_model is None:
        assert new.fallback_model is None
    else:
        assert new.fallback_model.params == ref.fallback_model.params
        assert np.array_equal(new.fallback_inliers, ref.fallback_inliers)
    np.testing.assert_allclose(new.corner, ref.corner, rtol=0, atol=VERTEX_TOL)
    np.testing.assert_allclose(new.corner_cov, ref.corner_cov, rtol=COV_RTOL, atol=COV_ATOL)
    if ref.model is None:
        assert new.model is None
    else:
        assert type(new.model) is type(ref.model)
        pn, pr = new.model.params, ref.model.params
        assert abs(pn["phi1"] - pr["phi1"]) <= LINE_TOL and abs(pn["phi2"] - pr["phi2"]) <= LINE_TOL
        assert abs(pn["xc"] - pr["xc"]) <= VERTEX_TOL and abs(pn["zc"] - pr["zc"]) <= VERTEX_TOL
    assert new.n_inliers == ref.n_inliers
    assert new.to_dict().keys() == ref.to_dict().keys()
    assert json.dumps(new.to_dict())   # JSON-able


def both(points, **kw):
    """(new, reference) on the same input; an int rng seeds both alike, a Generator is copied."""
    rng = kw.pop("rng", 0)
    if isinstance(rng, np.random.Generator):
        g_new = np.random.Generator(type(rng.bit_generator)())
        g_new.bit_generator.state = rng.bit_generator.state
        g_ref = np.random.Generator(type(rng.bit_generator)())
        g_ref.bit_generator.state = rng.bit_generator.state
        new = C.fit_corner(points, rng=g_new, **kw)
        ref = REFERENCE(points, rng=g_ref, **kw)
        # The Generators advanced alike.
        assert g_new.bit_generator.state == g_ref.bit_generator.state
        return new, ref
    return C.fit_corner(points, rng=rng, **kw), REFERENCE(points, rng=rng, **kw)


# ------------------------------------------------------------------- seeded synthetic profiles
def _profile(i):
    """30 seeded corner profiles: burrs, clutter (ghost points under the surface), spikes,
    outliers, dropouts, several widths, noises and point counts."""
    gen = np.random.default_rng([4242, i])
    kind = i % 5
    kw = dict(n_points=int(gen.choice([800, 1600, 3200])), width=float(gen.uniform(24, 39)),
              noise=float(gen.uniform(0.002, 0.010)), rng=int(gen.integers(2**62)))
    if kind == 0:
        kw.update(burrs=int(gen.integers(1, 4)))
    elif kind == 1:
        kw.update(clutter_fraction=float(gen.uniform(0.05, 0.3)))
    elif kind == 2:
        kw.update(spikes=int(gen.integers(2, 8)), burrs=1)
    elif kind == 3:
        kw.update(outlier_fraction=float(gen.uniform(0.05, 0.5)), dropouts=int(gen.integers(0, 4)))
    else:
        kw.update(outlier_fraction=0.4, burrs=2, spikes=3, clutter_fraction=0.1)
    return make_profile("corner", **kw)


@pytest.mark.parametrize("i", range(30))
def test_same_result_as_the_reference_on_seeded_profiles(i):
    prof = _profile(i)
    thr = max(3.0 * prof.noise, R.THRESHOLD_FLOOR)
    new, ref = both(prof.points, threshold=thr, rng=100 + i)
    assert_same(new, ref)
    # The automatic threshold, and a Generator as the rng.
    new, ref = both(prof.points, rng=np.random.default_rng(i))
    assert_same(new, ref)


def test_same_result_on_the_benchmark_mix():
    """The profiles of benchmarks/bench_ransac.py (corner): noise 2-10 um, 5-50 % outliers,
    dropouts."""
    rng = np.random.default_rng([2022, 10])
    for k in range(12):
        prof = make_profile("corner", n_points=3200, width=float(rng.uniform(30, 39)),
                            noise=float(rng.uniform(0.002, 0.010)),
                            outlier_fraction=float(rng.uniform(0.05, 0.5)),
                            dropouts=int(rng.integers(0, 4)), rng=int(rng.integers(2**62)))
        thr = max(3.0 * prof.noise, R.THRESHOLD_FLOOR)
        new, ref = both(prof.points, threshold=thr, rng=1000 + k)
        assert new, new.reason
        assert_same(new, ref)


def test_the_reference_is_not_the_fast_path():
    assert REFERENCE is not C.fit_corner
    assert R.fit_corner in (REFERENCE, C.fit_corner)


def test_same_seed_same_result():
    prof = _profile(4)
    a = C.fit_corner(prof.points, threshold=0.015, rng=7)
    b = C.fit_corner(prof.points, threshold=0.015, rng=7)
    assert a.to_dict() == b.to_dict()
    assert np.array_equal(a.inliers1, b.inliers1) and np.array_equal(a.inliers2, b.inliers2)
    assert np.array_equal(a.corner_cov, b.corner_cov)
    g1, g2 = np.random.default_rng(3), np.random.default_rng(3)
    a = C.fit_corner(prof.points, rng=g1)
    b = C.fit_corner(prof.points, rng=g2)
    assert a.to_dict() == b.to_dict()
    assert g1.bit_generator.state == g2.bit_generator.state
    # An int seed is the Generator it seeds.
    a = C.fit_corner(prof.points, threshold=0.015, rng=11)
    b = C.fit_corner(prof.points, threshold=0.015, rng=np.random.default_rng(11))
    assert a.to_dict() == b.to_dict()


# ------------------------------------------------------------------------- the guards' paths


def test_a_ghost_under_the_first_face_is_never_a_candidate(rng, edge_with_ghost):
    # The ghost (800 points, more than the chamfer's 600) lies inside the top face's x-span:
    # face B is searched beside that span only.
    pts, is_ghost = edge_with_ghost(rng)
    new, ref = both(pts, threshold=0.015, rng=0)
    assert new, new.reason
    assert not np.any(new.inliers & is_ghost)
    assert np.allclose(new.corner, [10.0, 0.0], atol=0.002)
    assert_same(new, ref)


def test_a_ghost_as_the_first_face_gives_way_to_the_surface_above_it(rng):
    # A multipath ghost 1 mm under the top face holds the most points (interleaved with the
    # face's own: one reading per column); the top test finds the face above it.
    xt = np.sort(rng.uniform(-16.0, 0.0, 1500))
    ghost = rng.random(xt.size) < 0.6
    top = np.column_stack((xt, np.where(ghost, -1.0 - 0.02 * xt, 0.0)))
    x2 = np.linspace(0.0, 8.0, 801)[1:]
    chamfer = np.column_stack((x2, -0.6 * x2))
    pts = np.concatenate([top, chamfer])
    pts[:, 1] += rng.normal(0, 0.003, pts.shape[0])
    is_ghost = np.r_[ghost, np.zeros(x2.size, bool)]
    first = R.ransac(pts, "line", threshold=0.01, rng=0)
    assert np.mean(is_ghost[first.inliers]) > 0.9          # plain RANSAC takes the ghost
    new, ref = both(pts, threshold=0.01, rng=0)
    assert new, new.reason
    assert new.rejected[0].startswith("first face: clutter")
    assert not np.any(new.inliers & is_ghost)
    assert np.allclose(new.corner, [0.0, 0.0], atol=0.003)
    assert_same(new, ref)


def test_clutter_rejection(rng, edge_with_ghost):
    pts, _ = edge_with_ghost(rng, ghost_points=0, face2_points=500)
    xg = rng.uniform(10.5, 15.5, 900)
    ghost = np.column_stack((xg, -(xg - 10.0) - 1.0 + rng.normal(0, 0.004, xg.size)))
    allp = np.concatenate([pts, ghost])
    new, ref = both(allp, threshold=0.015, rng=0)
    assert new, new.reason
    assert any("clutter" in why for why in new.rejected)
    assert_same(new, ref)


def test_points_above_that_are_not_clutter():
    # A burr-like cluster above the chamfer: the clutter fit runs and finds a short line, so
    # the candidate goes on to the vertex tests and is the second face.
    x = np.linspace(-16.0, 10.0, 520)
    x2 = np.linspace(10.0, 16.0, 101)[1:]
    xb = np.linspace(11.0, 12.0, 40)
    pts = np.concatenate([np.column_stack((x, 0.0 * x)), np.column_stack((x2, 10.0 - x2)),
                          np.column_stack((xb, 10.5 - xb))])
    pts[:, 1] += np.random.default_rng(2).normal(0, 0.003, pts.shape[0])
    new, ref = both(pts, threshold=0.015, rng=0)
    assert new and not new.rejected
    assert_same(new, ref)
    # The iterations count the clutter fit: more than the two faces' own.
    assert new.iterations > new.fits[0].iterations + new.fits[1].iterations


def test_parallel_rejection(rng):
    # Two parallel steps: the second line found is parallel to the first.
    x1 = np.linspace(-10, 0, 1500)
    x2 = np.linspace(0.5, 10, 1000)
    pts = np.concatenate([np.column_stack((x1, 0.0 * x1)), np.column_stack((x2, 1.0 + 0.0 * x2))])
    pts[:, 1] += rng.normal(0, 0.003, pts.shape[0])
    new, ref = both(pts, threshold=0.01, rng=2)
    assert not new
    assert any("parallel" in why for why in new.rejected)
    assert_same(new, ref)


def test_far_vertex_rejection(rng):
    # The lines meet 60 mm away from the data.
    x1 = np.linspace(-10, 0, 1500)
    x2 = np.linspace(2, 10, 1000)
    pts = np.concatenate([np.column_stack((x1, 0.0 * x1)), np.column_stack((x2, 5.0 + 0.1 * x2))])
    pts[:, 1] += rng.normal(0, 0.003, pts.shape[0])
    new, ref = both(pts, threshold=0.01, rng=3)
    assert not new
    assert any("faces meet" in why for why in new.rejected)
    assert_same(new, ref)


def test_ray_rejection(rng):
    # The second face runs across the vertex (x = 5): not a ray from it.
    x1 = np.linspace(-10, 0, 1500)
    x2 = np.linspace(2, 8, 1000)
    pts = np.concatenate([np.column_stack((x1, 0.0 * x1)),
                          np.column_stack((x2, 2.0 * x2 - 10.0))])
    pts[:, 1] += rng.normal(0, 0.003, pts.shape[0])
    new, ref = both(pts, threshold=0.01, rng=4, max_gap=10.0)
    assert not new
    assert any("extends across the vertex" in why for why in new.rejected)
    assert_same(new, ref)


def test_max_candidates_and_automatic_threshold_on_rejections(rng, edge_with_ghost):
    pts, _ = edge_with_ghost(rng)
    for kw in (dict(max_candidates=1, threshold=0.015), dict(max_candidates=1), dict(),
               dict(min_face=50, threshold=0.015), dict(refine=False, threshold=0.015),
               dict(probability=0.9, max_trials=50, threshold=0.015)):
        new, ref = both(pts, rng=5, **kw)
        assert_same(new, ref)
    # One candidate only, and it is the clutter under the chamfer: no corner, the reason says
    # why, and a fallback model is given.
    pts, _ = edge_with_ghost(rng, ghost_points=0, face2_points=500)
    xg = rng.uniform(10.5, 15.5, 900)
    allp = np.concatenate([pts, np.column_stack((xg, -(xg - 10.0) - 1.0))])
    new, ref = both(allp, rng=5, max_candidates=1, threshold=0.015)
    assert not new and new.reason.startswith("no second face (clutter")
    assert new.fallback in ("line", "poly3") and new.fallback_model is not None
    assert_same(new, ref)


def test_no_second_face(rng):
    x = np.linspace(-10, 10, 500)
    pts = np.column_stack((x, 0.1 * x + rng.normal(0, 0.003, x.size)))
    for kw in (dict(threshold=0.012), dict()):
        new, ref = both(pts, rng=0, **kw)
        assert not new
        assert "second face" in new.reason
        assert np.isnan(new.corner).all() and np.isnan(new.corner_cov).all()
        assert_same(new, ref)


def test_second_face_too_few_points(rng):
    # One point beside the first face, min_face=1: the second fit has too few points.
    x = np.linspace(-10, 10, 300)
    pts = np.column_stack((x, 0.0 * x))
    pts = np.concatenate([pts, [[12.0, 3.0]]])
    new, ref = both(pts, threshold=0.01, rng=0, min_face=1)
    assert not new
    assert "too few points" in new.reason
    assert_same(new, ref)


def test_first_face_failures():
    for pts in (np.zeros((1, 2)), np.zeros((0, 2))):
        new, ref = both(pts, threshold=0.01, rng=0)
        assert not new and new.reason.startswith("first face: too few points")
        assert_same(new, ref)
    x = np.linspace(-10, 10, 200)
    pts = np.column_stack((x, np.random.default_rng(1).uniform(-5, 5, x.size)))
    new, ref = both(pts, threshold=0.001, rng=0, min_face=150)
    assert not new and new.reason.startswith("first face: too few inliers")
    assert_same(new, ref)


def test_bad_input_raises_like_the_reference():
    x = np.linspace(-10, 10, 200)
    pts = np.column_stack((x, np.abs(x)))
    bad = pts.copy()
    bad[5, 1] = np.nan
    cases = [(bad, dict(threshold=0.01)), (bad, dict()), (pts, dict(threshold=-1.0)),
             (pts, dict(threshold=0.01, probability=1.0)),
             (pts, dict(threshold=0.01, max_trials=0)), (pts[:, :1], dict(threshold=0.01))]
    for p, kw in cases:
        with pytest.raises(DataError) as e_ref:
            REFERENCE(p, rng=0, **kw)
        with pytest.raises(DataError) as e_new:
            C.fit_corner(p, rng=0, **kw)
        assert str(e_new.value) == str(e_ref.value)


def test_v_groove_and_list_input():
    x = np.linspace(-10, 10, 2001)
    pts = np.column_stack((x, np.abs(x)))
    new, ref = both(pts, threshold=0.01, rng=0)
    assert new
    assert_same(new, ref)
    # Non-contiguous and list input.
    wide = np.column_stack((x, np.abs(x), x))[:, :2]
    assert_same(C.fit_corner(wide, threshold=0.01, rng=0), ref)
    assert_same(C.fit_corner(pts.tolist(), threshold=0.01, rng=0), ref)


def test_int_seeds_draw_what_default_rng_draws():
    from deburr_lab.seeds import raw_draws

    seeds = [0, 1, 2, 12345, 2**31, 2**32 - 1, 2**32, 2**32 + 1, 2**40 + 5, 2**62 + 77, 2**64 - 1]
    seeds += [int(s) for s in np.random.default_rng(9).integers(0, 2**63, 200)]
    for seed in seeds:
        out = raw_draws(seed, 9)
        assert np.array_equal(out, np.random.default_rng(seed).bit_generator.random_raw(9)), seed
    # Seeds beyond 64 bits, numpy integers and bools go through the Generator: same results.
    prof = _profile(3)
    for rng in (2**70 + 3, np.int64(17), np.uint32(5), True):
        new, ref = both(prof.points, threshold=0.015, rng=rng)
        assert_same(new, ref)


# ------------------------------------------------------------------------------- fallbacks
def test_fallbacks_say_what_they_used(rng):
    # A flat face (no edge in view): the face itself.
    x = np.linspace(-10, 10, 800)
    flat = np.column_stack((x, 0.05 * x + rng.normal(0, 0.003, x.size)))
    new, ref = both(flat, threshold=0.01, rng=1)
    assert not new and new.fallback == "line"
    assert new.fallback_model.name == "line" and new.fallback_inliers.mean() > 0.95
    assert_same(new, ref)
    # A rounded edge (an arc, no two straight faces): a polynomial.
    t = np.linspace(-1.2, 1.2, 1600)
    arc = np.column_stack((8 * np.sin(t), 8 * np.cos(t) + rng.normal(0, 0.003, t.size)))
    new, ref = both(arc, threshold=0.01, rng=2)
    assert not new and new.fallback == R.corner.CORNER_FALLBACK_POLY
    assert new.fallback_model.name == "poly3"
    assert_same(new, ref)
    # The CAD nominal, when given, comes first; without fallback there is none.
    from deburr_lab.models import Corner
    nominal = Corner(0.0, 8.0, math.radians(-150), math.radians(-30))
    new, ref = both(arc, threshold=0.01, rng=2, nominal=nominal)
    assert new.fallback == "nominal" and new.fallback_model is nominal
    assert_same(new, ref)
    new, ref = both(arc, threshold=0.01, rng=2, fallback=False)
    assert new.fallback is None and new.fallback_model is None
    assert_same(new, ref)


# ------------------------------------------- the independent generator (tests/corner_cases.py)
def _skimage_corner(pts, thr, seed):
    """scikit-image's sequential fit: LineModelND, remove its inliers, LineModelND, intersect."""
    from skimage.measure import LineModelND, ransac

    kw = dict(residual_threshold=thr, max_trials=10_000, stop_probability=0.99, rng=seed)
    m1, in1 = ransac(pts, LineModelND, 2, **kw)
    if m1 is None or np.count_nonzero(~in1) < 2:
        return None
    m2, _ = ransac(pts[~in1], LineModelND, 2, **kw)
    if m2 is None:
        return None
    lines = []
    for m in (m1, m2):
        o, d = (np.asarray(v, float) for v in (m.origin, m.direction))
        lines.append(R.ransac.__globals__["models"].Line(math.atan2(d[0], -d[1]),
                                                         float(-d[1] * o[0] + d[0] * o[1])))
    v = lines[0].intersect(lines[1])
    return v if isinstance(v, np.ndarray) else None


def _vertex_errors(cases, auto=False):
    """(ours, skimage): vertex errors (mm, inf for no corner) on the same profiles and
    thresholds (3 z-noise sigmas for skimage, and for ours unless ``auto``)."""
    ours, peer = [], []
    for i, c in enumerate(cases):
        thr = max(3.0 * c.noise, R.THRESHOLD_FLOOR)
        res = R.fit_corner(c.points, threshold=None if auto else thr, rng=i)
        ours.append(float(np.hypot(*(res.corner - c.vertex))) if res else math.inf)
        v = _skimage_corner(c.points, thr, i)
        peer.append(float(np.hypot(*(v - c.vertex))) if v is not None else math.inf)
    return np.array(ours), np.array(peer)


# A fit whose vertex is further than this from the truth found the wrong structure (5x the
# largest noise, the benchmark's failure distance).
FAIL_MM = 0.05


def test_shallow_corners_fail_no_more_than_skimage():
    """Issue 13 req. 2: 40 shallow corners (20-45 deg bends, 30-45 % outliers: burrs on the
    faces and at the vertex, sub-surface clutter, dropouts) from an independent generator.
    Measured: ours 1 failure (given threshold and automatic), skimage 9; 39 of 40 vertices
    within 3 z-noise sigmas."""
    from tests.corner_cases import shallow_set

    cases = shallow_set()
    ours, peer = _vertex_errors(cases)
    fails, peer_fails = int(np.sum(~(ours < FAIL_MM))), int(np.sum(~(peer < FAIL_MM)))
    assert fails <= min(peer_fails, 2), (fails, peer_fails)
    sigma = np.array([c.noise for c in cases])
    assert np.sum(ours <= 3 * sigma) >= 0.95 * len(cases)


@pytest.mark.slow
@pytest.mark.parametrize("auto", [False, True])
def test_corner_cases_fail_no_more_than_skimage(auto):
    """120 corners over bends of 10-170 deg, faces down to 15 % of the profile, 0-50 %
    outliers, burrs and dropouts at the vertex, ghosts and clutter below the faces. Measured:
    ours 1 failure with the given threshold, 3 with the automatic one; skimage 10."""
    from tests.corner_cases import corner_set

    cases = corner_set()
    ours, peer = _vertex_errors(cases, auto=auto)
    fails, peer_fails = int(np.sum(~(ours < FAIL_MM))), int(np.sum(~(peer < FAIL_MM)))
    assert fails <= min(peer_fails, 4), (fails, peer_fails)
    sigma = np.array([c.noise for c in cases])
    assert np.sum(ours <= 3 * sigma) >= 0.94 * len(cases)


def test_the_joint_refinement_gives_back_the_points_near_the_vertex():
    """A 12 deg bend: the first face's band holds the second face's points for ~0.1 mm past
    the vertex; refined jointly, the vertex is closer to the truth (mean over 8 seeds)."""
    from tests.corner_cases import corner_case

    err = {True: [], False: []}
    for k in range(8):
        c = corner_case([5, k], bend_deg=12.0, outlier_fraction=0.1, vertex_burr=False,
                        vertex_dropout=False, noise=0.008)
        for refine in (True, False):
            res = R.fit_corner(c.points, threshold=3 * c.noise, rng=k, refine=refine)
            assert res, res.reason
            err[refine].append(float(np.hypot(*(res.corner - c.vertex))))
    assert np.mean(err[True]) < np.mean(err[False])
    assert max(err[True]) < 3 * 0.008
