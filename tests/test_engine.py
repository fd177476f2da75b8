"""The batch engine (deburr_lab.engine.run) against the numpy oracle that fits one profile at a time
(tests/oracles/engine_reference.py): the same arrays, models and failure reasons for every family,
option, seed scheme and kind of failure."""
import numpy as np
import pytest

from deburr_lab.engine import Batch, Options, ProfileFailure, run, run_scan
from deburr_lab.engine.backends import KernelBackend, ProtocolBackend, backend_for
from deburr_lab.errors import DataError
from deburr_lab.io.scan import Scan
from deburr_lab.models import MODELS, get_model
from deburr_lab.seeds import Seeds
from deburr_lab.sim.synthetic import make_sweep, to_scan

from oracles.engine_reference import reference_arrays

FLOAT_KEYS = ("distance_mm", "r2", "eps_mm", "pvalue")


def _scan(family, seed, n_profiles=4, n_points=500, shift=0.0):
    """Burrs, spikes, clutter and dropouts on every profile; profile 1 is all dropouts."""
    kw = dict(width=12.0) if get_model(family).capabilities.closed else {}
    sweep = make_sweep(family, n_profiles, n_points=n_points, rng=seed, burrs=2, dropouts=3,
                       spikes=3, outlier_fraction=0.3, **kw)
    scan = to_scan(sweep)
    z = np.array(scan.z) + shift
    z[1] = np.nan
    return Scan(x=scan.x, z=z, valid=np.isfinite(z), y=scan.y, ids=scan.ids, counts=scan.counts)


def _assert_same(got, want):
    """Every oracle array: integers and flags equal; floats equal to 1e-9 or after the 1 nm
    rounding of the outputs (r2 and sigma sums run in another order: ~1e-16)."""
    for key, ref in want.items():
        arr = got[key]
        assert arr.dtype == ref.dtype and arr.shape == ref.shape, key
        if key in FLOAT_KEYS:
            close = np.isclose(arr, ref, rtol=0.0, atol=1e-9, equal_nan=True)
            assert np.all(close | (np.round(arr, 6) == np.round(ref, 6))), key
        else:
            np.testing.assert_array_equal(arr, ref, err_msg=key)


OPTIONS = [
    dict(),                                            # threshold auto, eps auto, sensor above
    dict(threshold=0.02),                              # fixed threshold
    dict(eps=0.015),                                   # fixed eps
    dict(sensor=(0.0, -200.0)),                        # sensor below: the sign flips
    dict(sensor=(1.0, 150.0), threshold=0.015, eps=0.02),
]


@pytest.mark.parametrize("family", ["line", "poly4", "circle"])
@pytest.mark.parametrize("opts", OPTIONS, ids=lambda o: ",".join(sorted(o)) or "defaults")
def test_compiled_families_equal_the_oracle(family, opts):
    scan = _scan(family, seed=11)
    want, reasons = reference_arrays(scan, family, rng=5, **opts)
    res = run_scan(scan, model=family, rng=5, **opts)
    _assert_same(res.arrays(), want)
    assert [why for _, why in res.failures()] == reasons
    # the scan exercises what it should: burrs found, the all-dropout profile left empty
    arrays = res.arrays()
    # (a circle seen from below: the scanned upper arc faces away from the sensor, below the
    # surface at every foot point - issue 13 req. 4 - so it has no burrs)
    seen_from_below = family == "circle" and opts.get("sensor", (0.0, 1.0))[1] < 0
    assert (arrays["n_burrs"].sum() > 0 and arrays["burr"].any()) != seen_from_below
    assert arrays["model"][1] == "" and arrays["reason"][1] == "all 500 points are dropouts"
    assert set(arrays["model"][[0, 2, 3]]) - {""} == {family}
    # (seen from below, a straight run of the generator's ghosts 0.5-3 mm under the face stands
    # above it as a second level: that profile is "model does not fit", issue 13 req. 5)
    others = [why for why in arrays["reason"][[0, 2, 3]].tolist() if why]
    assert all(why.startswith("model does not fit") for why in others)
    assert len(others) <= (1 if "sensor" in opts else 0)


@pytest.mark.parametrize("family", ["poly1", "poly2", "poly6", "ellipse", "corner"])
def test_every_other_family_equals_the_oracle(family):
    scan = _scan(family, seed=4, n_profiles=3, n_points=400)
    want, reasons = reference_arrays(scan, family, rng=2)
    res = run_scan(scan, model=family, rng=2)
    _assert_same(res.arrays(), want)
    assert [why for _, why in res.failures()] == reasons


@pytest.mark.slow
def test_superellipse_equals_the_oracle():
    scan = _scan("superellipse", seed=4, n_profiles=3, n_points=300)
    want, _ = reference_arrays(scan, "superellipse", rng=2)
    _assert_same(run_scan(scan, model="superellipse", rng=2).arrays(), want)


def test_auto_groups_profiles_by_family_as_the_oracle_tracks_them():
    """model="auto": each profile's family from the selection, then the profiles of a family
    tracked among themselves (one tracker per family in the oracle)."""
    parts = make_sweep("line", 2, n_points=400, rng=1, burrs=1) + \
        make_sweep("poly2", 2, n_points=400, rng=2, burrs=1) + \
        make_sweep("line", 2, n_points=400, rng=3, burrs=1, z_offset=1.0)
    scan = to_scan(parts)
    want, _ = reference_arrays(scan, "auto", rng=6)
    res = run_scan(scan, model="auto", rng=6)
    _assert_same(res.arrays(), want)
    assert len(set(res.model.tolist())) >= 2
    assert res.profile(0).selection is not None


def test_generator_and_none_seeds_follow_the_oracle():
    scan = _scan("line", seed=3, n_profiles=3, n_points=300)
    want, _ = reference_arrays(scan, "line", rng=np.random.default_rng(8))
    _assert_same(run_scan(scan, model="line", rng=np.random.default_rng(8)).arrays(), want)


def test_spawned_seeds_are_the_spawned_generators():
    """Seeds.spawned: profile i fitted with child i of default_rng(rng).spawn(n), the warm fit
    its first draw and the cold fit the next (what a Tracker given the Generator does)."""
    from deburr_lab.fit import Tracker

    scan = _scan("poly4", seed=9, n_profiles=5, n_points=400)
    res = run(Batch.from_scan(scan), "poly4", seeds=Seeds.spawned(3, len(scan)))
    children = np.random.default_rng(3).spawn(len(scan))
    tracker = Tracker("poly4")
    for i in range(len(scan)):
        p = scan.profile(i)
        pts = np.column_stack([p.x[p.valid], p.z[p.valid]])
        if len(pts) < 10:
            assert not res.ok[i]
            continue
        fit = tracker.fit(pts, rng=children[i])
        np.testing.assert_array_equal(res.profile(i).inlier[p.valid], fit.inliers)
        assert res.profile(i).model.params == pytest.approx(fit.model.params, abs=1e-12)


def test_section_changes_follow_the_trackers_cold_fallback():
    """Two different parts in one scan: at the change the warm start keeps few inliers, a cold
    start runs and the better score wins - as Tracker.fit decides."""
    first = make_sweep("poly4", 3, n_points=400, rng=21, burrs=1)
    second = make_sweep("poly4", 3, n_points=400, rng=22, burrs=1, outlier_fraction=0.45,
                        z_offset=3.0)
    scan = to_scan(first + second)
    for opts in (dict(), dict(threshold=0.02)):
        want, _ = reference_arrays(scan, "poly4", rng=4, **opts)
        res = run_scan(scan, model="poly4", rng=4, **opts)
        _assert_same(res.arrays(), want)
    # the scan does exercise the fallback: a tracker goes cold at the change
    from deburr_lab.fit import Tracker

    tracker = Tracker("poly4", threshold=0.02)
    for i in range(len(scan)):
        p = scan.profile(i)
        tracker.fit(np.column_stack([p.x[p.valid], p.z[p.valid]]), rng=i)
    assert tracker.n_cold >= 2


def _hard_scan(family, seed):
    """A sweep with a profile too short to fit, an all-dropout one, an empty one (counts 0), a
    pure-noise one (the fit fails) and a part change, before and after the first good fit."""
    parts = make_sweep(family, 4, n_points=300, rng=seed, burrs=1) + \
        make_sweep(family, 4, n_points=300, rng=seed + 1, burrs=1, z_offset=2.0,
                   outlier_fraction=0.4)
    scan = to_scan(parts)
    z, x = np.array(scan.z), np.array(scan.x)
    counts = np.array(scan.counts)
    z[0] = np.nan                                       # all dropouts, before any model
    z[1, 4:] = np.nan                                   # 4 valid points: too few
    counts[3] = 0                                       # no points
    z[5] = np.random.default_rng(seed).uniform(-30.0, 30.0, z.shape[1])
    valid = np.isfinite(z) & (np.arange(z.shape[1]) < counts[:, None])
    return Scan(x=x, z=np.where(valid, z, np.nan), valid=valid, y=scan.y, ids=scan.ids,
                counts=counts)


@pytest.mark.parametrize("family", ["line", "poly2", "corner"])
def test_failures_are_named_in_place(family):
    scan = _hard_scan(family, seed=31)
    for opts in (dict(), dict(threshold=0.02)):
        want, reasons = reference_arrays(scan, family, rng=3, **opts)
        res = run_scan(scan, model=family, rng=3, **opts)
        _assert_same(res.arrays(), want)
        assert [why for _, why in res.failures()] == reasons
        arrays = res.arrays()
        assert len(reasons) >= 3 and arrays["model"][2] == family
        for i, why in res.failures():
            assert arrays["reason"][i] == why and arrays["model"][i] == ""
            failure = res.profile(i)
            assert isinstance(failure, ProfileFailure) and failure.to_json_dict()["error"] == why


def test_rigid_shift_in_z_keeps_the_burr_masks():
    base = run_scan(_scan("poly4", seed=9), model="poly4", rng=3).arrays()
    moved = run_scan(_scan("poly4", seed=9, shift=25.0), model="poly4", rng=3).arrays()
    np.testing.assert_array_equal(moved["burr"], base["burr"])
    np.testing.assert_array_equal(moved["n_burrs"], base["n_burrs"])


def test_profile_results_are_views_of_the_arrays():
    """ProfileResult is built from the ScanResult's arrays: its rows, burrs and JSON match them."""
    scan = _scan("circle", seed=5)
    res = run_scan(scan, model="circle", rng=1)
    arrays = res.arrays()
    for i in np.flatnonzero(res.ok):
        prof = res.profile(i)
        k = prof.n_points
        np.testing.assert_array_equal(prof.inlier, arrays["inlier"][i, :k])
        np.testing.assert_array_equal(prof.burrs.mask, arrays["burr"][i, :k])
        assert len(prof.burrs.segments) == arrays["n_burrs"][i]
        assert prof.burrs.eps == arrays["eps_mm"][i] and prof.r2 == arrays["r2"][i]
        assert prof.model.name == "circle" and prof.fit.success
        d = prof.to_json_dict()
        assert d["burr"] == arrays["burr"][i, :k].astype(int).tolist()


def test_backend_is_chosen_from_the_capabilities():
    for name, cls in MODELS.items():
        backend = backend_for(cls)
        want = KernelBackend if cls.capabilities.kernel is not None else ProtocolBackend
        assert type(backend) is want, name


def test_bad_options_are_one_clear_error():
    with pytest.raises(DataError, match="eps must be"):
        Options(eps="big")
    with pytest.raises(DataError, match="tool radius"):
        Options(tool_radius=-1.0)
    with pytest.raises(DataError, match="threshold must be > 0"):
        Options(threshold=0.0)
    with pytest.raises(DataError, match="unknown model"):
        run_scan(_scan("line", seed=1, n_profiles=2, n_points=100), model="spline")


def test_auto_never_drops_a_profile_whose_chosen_family_fails(monkeypatch):
    """model="auto": when the selected family does not fit (a corner chosen on a flat face: no
    second face), the profile takes the next candidate of its selection - it is not dropped."""
    import sys

    from deburr_lab.selection.select import select_model

    engine_stages = sys.modules["deburr_lab.engine.stages"]

    def corner_first(points, source, threshold, probability, rng):
        sel = select_model(points, candidates=("line", "poly2"))
        return "corner", sel

    monkeypatch.setattr(engine_stages, "select_family", corner_first)
    scan = to_scan(make_sweep("line", 3, n_points=400, rng=5, burrs=1))
    res = run_scan(scan, model="auto", rng=1)
    assert res.ok.all() and set(res.model.tolist()) <= {"line", "poly2"}
    assert res.failures() == []
    assert res.arrays()["burr_present"].all()


def test_points_below_a_closed_curve_are_never_burrs():
    """A flat world face with ghosts (multipath clutter) under it, fitted by a superellipse:
    the points whose foot lies on the arc the sensor cannot see are below the surface, not
    burrs (issue 13 req. 4; without the rule 178 of these 472 ghost points were burr)."""
    from tests.world import generator as world

    rng = np.random.default_rng([20240613, 3])
    p = world.make_profile("flat", burrs=int(rng.integers(0, 3)), rng=int(rng.integers(2**62)))
    below = p.valid & (p.distance < -3 * np.nanmedian(p.sigma))
    res = run_scan(Scan(x=p.x[None], z=np.where(p.valid, p.z, np.nan)[None], valid=p.valid[None]),
                   model="superellipse", rng=0)
    assert res.ok[0] and below.sum() > 100
    assert not np.any(res.burr[0] & below)
    assert np.all(res.distance[0][below] < 0)


def test_compiled_circle_decides_the_side_at_each_foot_point():
    """Issue 13 req. 4 on the compiled path: points under a circle's hidden lower arc are below
    the workpiece, never a burr, as on the numpy path (ellipse). Known answer: an upper arc of
    r = 20 mm (top at z = 0, 5 um noise) with 250 ghost rows at z = -45 (5 mm outside the
    circle's bottom, 12.5 % of the points: no second level); one sign per profile called them a
    5 mm burr. A 0.1 mm bump on the visible arc stays a burr."""
    gen = np.random.default_rng(0)
    x = np.linspace(-10.0, 10.0, 2000)
    z = np.sqrt(400.0 - x ** 2) - 20.0 + gen.normal(0.0, 0.005, x.size)
    ghost = np.abs(x) < 1.25
    z[ghost] = -45.0 + gen.normal(0.0, 0.005, ghost.sum())
    bump = (x > 5.0) & (x < 5.3)
    z[bump] += 0.1
    from deburr_lab.engine import process_profile

    for model in ("circle", "ellipse"):
        r = process_profile(x, z, None, model=model, rng=0)
        assert not (r.burrs.mask & ghost).any(), model
        assert np.all(r.burrs.distance[ghost] < (-4.9 if model == "circle" else 0.0)), model
        assert [(round(s.x_start, 1), round(s.x_end, 1)) for s in r.burrs.segments] == \
            [(5.0, 5.3)], model
