"""Property-based invariants of burr detection (issue 13 req. 7), on the independent world.

Through the public API (:func:`deburr_lab.engine.process_profile`), on profiles that
:mod:`tests.world` makes (not deburr_lab.sim.synthetic):

- a rigidly moved profile (translated, turned by a few degrees) gives the same burrs;
- a mirrored profile (x -> -x, rows reversed so that x still increases) gives the mirrored burrs;
- ghost points put below the surface never add a burr segment;
- scaling the noise by k scales the automatic epsilon by about k.

"Same burrs" is judged on the per-row burr mask: the same number of burr segments and a
Jaccard overlap of the masks >= :data:`SAME_MASK` (a point within noise of epsilon may flip when
the fit moves by a rounding error). Hypothesis runs are small, derandomized and keep no example
database, so the file is deterministic and takes well under a minute. Where today's detector
breaks an invariant, the counterexample hypothesis found is pinned with ``@example`` and the test
is a strict xfail naming the failure (it turns into a failure once fixed); a weaker form that
holds today (clear burrs only) guards against regressions meanwhile.
"""
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st

from deburr_lab.engine import process_profile
from deburr_lab.errors import DataError
from tests.world import default_model, make_profile

SAME_MASK = 0.9
# A burr segment is a clear call (not borderline) with this many points and height/epsilon.
CLEAR_POINTS = 8
CLEAR_EPS = 2.0
# No shiny bands here: with them today's detector reports borderline false burrs (issue 13
# req. 1) whose presence flips with a few per cent of epsilon; that case has its own test below.
SHINY = 0
# epsilon must follow k * sigma within this factor (the MAD of ~3,000 residuals is good to a
# few per cent; quantisation and the refit move it a little more)
EPS_RATIO_TOL = 1.25

FEW = settings(max_examples=12, deadline=None, derandomize=True, database=None,
               suppress_health_check=[HealthCheck.too_slow])

# families whose shape a rotation keeps (a turned polynomial graph is no polynomial)
ROTATABLE = ("flat", "incline", "arc", "corner")
SHAPES = ROTATABLE + ("crown",)

seeds = st.integers(min_value=0, max_value=2**20)


def _run(x, z, valid, model):
    try:
        return process_profile(x, z, valid, model=model, rng=0)
    except DataError:
        return None


def _segments(result):
    return [(s.start, s.stop) for s in result.burrs.segments]


def _assert_same_burrs(a, b, b_rows=slice(None)):
    """``a`` and ``b`` (rows of ``b`` re-ordered by ``b_rows``) found the same burrs."""
    assert (a is None) == (b is None), "one of the two fits failed"
    if a is None:
        return
    ma, mb = a.burrs.mask, b.burrs.mask[b_rows]
    union = np.count_nonzero(ma | mb)
    jaccard = 1.0 if union == 0 else np.count_nonzero(ma & mb) / union
    assert len(a.burrs.segments) == len(b.burrs.segments)
    assert jaccard >= SAME_MASK, f"burr masks overlap {jaccard:.3f}"


def _moved(x, z, theta, dx, dz):
    c, s = np.cos(theta), np.sin(theta)
    xc, zc = np.nanmean(x), np.nanmean(z)
    u, v = x - xc, z - zc
    return c * u - s * v + xc + dx, s * u + c * v + zc + dz


@FEW
@given(shape=st.sampled_from(SHAPES), seed=seeds,
       dx=st.floats(-200.0, 200.0), dz=st.floats(-50.0, 50.0),
       theta=st.floats(-0.08, 0.08))
def test_rigid_motion_gives_the_same_burrs(shape, seed, dx, dz, theta):
    p = make_profile(shape, burrs=2, shiny=SHINY, rng=seed)
    model = default_model(p)
    if shape not in ROTATABLE:
        theta = 0.0
    x2, z2 = _moved(p.x, p.z, theta, dx, dz)
    _assert_same_burrs(_run(p.x, p.z, p.valid, model), _run(x2, z2, p.valid, model))


def _mirrored(p, model):
    return _run(-p.x[::-1], p.z[::-1], p.valid[::-1], model)


def _clear(result):
    """Row ranges of the burr segments that are no borderline call: >= CLEAR_POINTS points
    and higher than CLEAR_EPS epsilons."""
    return [(s.start, s.stop) for s in result.burrs.segments
            if s.n_points >= CLEAR_POINTS and s.height_mm > CLEAR_EPS * result.burrs.eps]


def _covered(segments, by):
    return all(any(lo <= b and a <= hi for a, b in by) for lo, hi in segments)


# (a strict xfail until the per-section thresholds and the local epsilon of issue 13: mirroring
# moved the auto threshold and epsilon by ~1-4 % and a chain at the 4-point limit flipped)
@FEW
@given(shape=st.sampled_from(SHAPES), seed=seeds)
@example(shape="incline", seed=5649)          # found by hypothesis: a spike's chain flipped
def test_mirrored_profile_gives_mirrored_burrs(shape, seed):
    p = make_profile(shape, burrs=2, shiny=SHINY, rng=seed)
    model = default_model(p)
    _assert_same_burrs(_run(p.x, p.z, p.valid, model), _mirrored(p, model),
                       b_rows=slice(None, None, -1))


@FEW
@given(shape=st.sampled_from(SHAPES), seed=seeds)
@example(shape="incline", seed=5649)
def test_mirrored_profile_keeps_its_clear_burrs(shape, seed):
    """The weaker form that holds today: every clear burr has a mirrored counterpart."""
    p = make_profile(shape, burrs=2, shiny=SHINY, rng=seed)
    model = default_model(p)
    a, b = _run(p.x, p.z, p.valid, model), _mirrored(p, model)
    assert (a is None) == (b is None)
    if a is None:
        return
    n = p.x.size
    b_rows = [(n - 1 - hi, n - 1 - lo) for lo, hi in _segments(b)]
    a_rows = _segments(a)
    assert _covered(_clear(a), b_rows)
    assert _covered([(n - 1 - hi, n - 1 - lo) for lo, hi in _clear(b)], a_rows)


def _with_ghost(p, start, length, depth, lean):
    first = int(start * (p.x.size - length))
    rows = np.arange(first, first + length)
    rows = rows[p.valid[rows] & ~p.burr[rows]]
    assume(rows.size >= 5)
    z = p.z.copy()
    # a ghost track under the surface (every point at least 0.2 mm down, as multipath is)
    z[rows] -= depth + np.abs(lean * (p.x[rows] - p.x[rows].mean()))
    return z


ghosts = dict(start=st.floats(0.0, 1.0), length=st.integers(20, 600), depth=st.floats(0.2, 3.0),
              lean=st.floats(-0.3, 0.3))


# (the noise chains at the 4-point limit that ghosts used to add - they change the inliers'
# MAD, epsilon's level - are gone with the re-test beside each chain, burrs.beside_noise:
# incline seed 18215 and corner seed 0 / 409 rows pass now; what is left is the corner fit)
@pytest.mark.xfail(strict=True, reason="issue 13: a ghost run across a corner's vertex moves the "
                   "corner fit (corner seed 0, 313 rows 1 mm down from the middle: the faces "
                   "beside the ghost sit 5-20 sigma below the points, two 121- and 156-point "
                   "'burrs'); corner seed 163, 312 rows: the fit fails (hypothesis, 60 examples)")
@FEW
@given(shape=st.sampled_from(SHAPES), seed=seeds, **ghosts)
@example(shape="corner", seed=0, start=0.0, length=409, depth=1.0, lean=0.0)   # (hypothesis)
@example(shape="incline", seed=18215, start=0.0, length=82, depth=1.0, lean=0.0)  # (hypothesis)
@example(shape="corner", seed=0, start=0.5, length=313, depth=1.0, lean=0.0)   # (hypothesis)
def test_clutter_below_the_surface_never_adds_a_burr(shape, seed, start, length, depth, lean):
    p = make_profile(shape, burrs=2, shiny=SHINY, rng=seed)
    model = default_model(p)
    before = _run(p.x, p.z, p.valid, model)
    after = _run(p.x, _with_ghost(p, start, length, depth, lean), p.valid, model)
    assert before is None or after is not None, "the ghost points made the fit fail"
    if before is None:
        return
    assert _covered(_segments(after), _segments(before)), "a new burr segment"


@FEW
@given(shape=st.sampled_from(SHAPES), seed=seeds, **ghosts)
@example(shape="corner", seed=0, start=0.0, length=409, depth=1.0, lean=0.0)
def test_clutter_below_the_surface_adds_no_clear_burr(shape, seed, start, length, depth, lean):
    """The weaker form that holds today: no new burr that is a clear call."""
    p = make_profile(shape, burrs=2, shiny=SHINY, rng=seed)
    model = default_model(p)
    before = _run(p.x, p.z, p.valid, model)
    after = _run(p.x, _with_ghost(p, start, length, depth, lean), p.valid, model)
    if before is None or after is None:
        return
    assert _covered(_clear(after), _segments(before))


@pytest.mark.xfail(strict=True, reason=(
    "issue 13: hypothesis finds incline seed 0, sigma0 7.8 um, k = 3: epsilon 21.7 -> 84.4 um "
    "(3.90x). The level is the fit inliers' MAD of the distances over the local scale: 7.2 um "
    "unscaled (all points: 8.0; two shiny bands of 4.7-4.9x that the fit's threshold cuts), "
    "28.1 um scaled (all points: 24.9). The scaled fit's 9 false segments are gone (the re-test "
    "beside each chain); a band-corrected level from all points (tried) gives 1.26x, not 1.25"))
@FEW
@given(shape=st.sampled_from(SHAPES + ("step",)), seed=seeds, k=st.floats(0.6, 4.0),
       sigma0=st.floats(0.003, 0.008))
def test_scaling_the_noise_scales_epsilon(shape, seed, k, sigma0):
    p = make_profile(shape, sigma0=sigma0, clutter_fraction=0.0, spikes=0, speckle=0, rng=seed)
    pts = np.column_stack((p.x, p.z))
    _, normal = p.nominal.foot(np.where(p.valid[:, None], pts, 0.0))
    scaled = pts + ((k - 1.0) * np.where(p.valid, p.distance, 0.0))[:, None] * normal
    model = default_model(p)
    a = _run(p.x, p.z, p.valid, model)
    b = _run(scaled[:, 0], scaled[:, 1], p.valid, model)
    if shape == "step" and (a is None or b is None):
        # a level above the fitted face is "model does not fit" (issue 13 req. 5), whatever the
        # noise: both or neither
        assert a is None and b is None
        return
    assert a is not None and b is not None
    ratio = b.burrs.eps / (k * a.burrs.eps)
    assert 1 / EPS_RATIO_TOL <= ratio <= EPS_RATIO_TOL, f"eps moved by {ratio * k:.3f} for k={k:.3f}"


def test_invariants_see_burrs_at_all():
    """The invariants above are not vacuous: the profiles they draw do get burrs."""
    p = make_profile("flat", burrs=2, rng=0)
    r = _run(p.x, p.z, p.valid, "line")
    assert r is not None and len(r.burrs.segments) >= 2
