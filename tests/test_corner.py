"""deburr_lab.corner.fit_corner: the same results as the reference ransac.fit_corner."""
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

# Vertex and covariance: closed-form solve and reassociated sums instead of LAPACK and numpy's
# pairwise sums (a few ulps); everything else is compared exactly. A noise-free face has a
# covariance of rounding errors alone (~1e-34 mm**2): COV_ATOL (a vertex sigma of 1e-12 mm).
VERTEX_TOL = 1e-11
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
        assert a.params == b.params
    np.testing.assert_allclose(new.corner, ref.corner, rtol=0, atol=VERTEX_TOL)
    np.testing.assert_allclose(new.corner_cov, ref.corner_cov, rtol=COV_RTOL, atol=COV_ATOL)
    if ref.model is None:
        assert new.model is None
    else:
        assert type(new.model) is type(ref.model)
        pn, pr = new.model.params, ref.model.params
        assert pn["phi1"] == pr["phi1"] and pn["phi2"] == pr["phi2"]
        assert abs(pn["xc"] - pr["xc"]) <= VERTEX_TOL and abs(pn["zc"] - pr["zc"]) <= VERTEX_TOL
    assert new.n_inliers == ref.n_inliers
    assert new.to_dict().keys() == ref.to_dict().keys()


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


def test_ghost_rejection(rng, edge_with_ghost):
    pts, _ = edge_with_ghost(rng)
    new, ref = both(pts, threshold=0.015, rng=0)
    assert new, new.reason
    assert any("ghost" in why for why in new.rejected)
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
    new, _ = both(pts, rng=5, max_candidates=1, threshold=0.015)
    assert not new and "no second face (ghost" in new.reason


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
    # One point off the first face, min_face=1: the second fit has too few points.
    x = np.linspace(-10, 10, 300)
    pts = np.column_stack((x, 0.0 * x))
    pts = np.concatenate([pts, [[0.0, 3.0]]])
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
    from deburr_lab.fit import _corner_kernels as CK

    seeds = [0, 1, 2, 12345, 2**31, 2**32 - 1, 2**32, 2**32 + 1, 2**40 + 5, 2**62 + 77, 2**64 - 1]
    seeds += [int(s) for s in np.random.default_rng(9).integers(0, 2**63, 200)]
    for seed in seeds:
        out = np.empty(9, np.uint64)
        CK.pcg64_draws(seed & 0xFFFFFFFF, seed >> 32, 1 if seed < 2**32 else 2, out)
        assert np.array_equal(out, np.random.default_rng(seed).bit_generator.random_raw(9)), seed
    # Seeds beyond 64 bits, numpy integers and bools go through the Generator: same results.
    prof = _profile(3)
    for rng in (2**70 + 3, np.int64(17), np.uint32(5), True):
        new, ref = both(prof.points, threshold=0.015, rng=rng)
        assert_same(new, ref)
