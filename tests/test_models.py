"""Curve models: planted parameters recovered at 5 um noise, protocol invariants, degenerate input.

Noise is 5 um (the LJ-X8080 preset of deburr_lab.synthetic) and profiles sit in robot coordinates
(x near 700 mm) unless a test says otherwise. Each tolerance is ~5-10 standard errors of the
estimate (standard errors measured over 50 seeds; the figures are in the comments).
"""
import math

import numpy as np
import pytest

from deburr_lab import models as M
from deburr_lab.errors import DataError

NOISE = 0.005
X0, Z0 = 700.0, 50.0


def _rotate(points, angle, about=(X0, Z0)):
    c, s = math.cos(angle), math.sin(angle)
    r = np.array([[c, -s], [s, c]])
    return (np.asarray(points) - about) @ r.T + about


def _noisy(points, rng, sigma=NOISE):
    """Noise along z, as a laser line sensor looking down has it."""
    out = np.array(points, dtype=float)
    out[:, 1] += rng.normal(0.0, sigma, out.shape[0])
    return out


def _assert_least_squares(fit, truth, points):
    """A least-squares fit explains the points at least as well as the truth, and not much better
    (over-fitting 3,200 points with <= 6 parameters cannot remove more than ~0.2 % of the sum)."""
    ss_fit = np.sum(fit.residuals(points) ** 2)
    ss_true = np.sum(truth.residuals(points) ** 2)
    assert ss_fit <= ss_true * (1 + 1e-6)
    assert ss_fit >= 0.99 * ss_true


def _synthetic(family, seed, **kw):
    from deburr_lab.sim.synthetic import make_profile

    return make_profile(family, rng=seed, x_offset=X0, z_offset=Z0, **kw)


# --- planted parameters --------------------------------------------------------------------
@pytest.mark.parametrize("seed", range(5))
def test_line_recovers_planted_line(seed, rng):
    x = np.linspace(X0 - 16, X0 + 16, 3200)
    slope = np.random.default_rng(seed).uniform(-0.5, 0.5)
    truth = np.column_stack([x, Z0 + slope * (x - X0)])
    line = M.Line.from_estimate(_noisy(truth, np.random.default_rng(seed)))
    assert line
    # slope standard error sigma / (sqrt(n) std(x)) = 0.005 / (56.6 * 9.24) = 1e-5 rad
    assert abs(math.tan(line.phi - math.pi / 2) - slope) < 1e-4
    # offset standard error sigma / sqrt(n) = 0.09 um: the fitted line passes the truth within 1 um
    assert np.max(np.abs(line.residuals(truth))) < 1e-3
    assert math.sin(line.phi) >= 0


@pytest.mark.parametrize("family", ["poly2", "poly3", "poly4", "poly5", "poly6"])
def test_polynomial_recovers_planted_curve(family):
    for seed in range(3):
        prof = _synthetic(family, seed)
        model = M.get_model(family).from_estimate(prof.points)
        assert model
        truth = M.get_model(family).from_params(**prof.params)
        xs = np.linspace(*prof.x_range, 500)
        # pointwise standard error <= sigma sqrt((d + 1) / n) * 2.7 at the ends = 0.6 um (d = 6)
        assert np.max(np.abs(model(xs) - truth(xs))) < 4e-3
        # the leading (curvature-carrying) coefficient
        d = model.degree
        assert model.params[f"a{d}"] == pytest.approx(prof.params[f"a{d}"], rel=0.02)


def test_polynomial_params_are_centred_for_robot_coordinates():
    x = np.linspace(X0 - 10, X0 + 10, 201)
    z = 1.0 + 0.2 * (x - X0) - 0.01 * (x - X0) ** 2
    m = M.Poly2.from_estimate(np.column_stack([x, z]))
    p = m.params
    # z = sum a_k (x - x0)^k with x0 the data's centre: exact coefficients back
    assert p["x0"] == pytest.approx(X0)
    assert [p["a0"], p["a1"], p["a2"]] == pytest.approx([1.0, 0.2, -0.01], abs=1e-10)


@pytest.mark.parametrize("seed", range(5))
def test_circle_recovers_planted_circle(seed):
    prof = _synthetic("circle", seed)
    c = M.Circle.from_estimate(prof.points)
    assert c
    # arcs of 60-180 deg: centre/radius standard errors 0.3-3 um (the centre moves along the
    # arc's axis with the radius); 25 um covers the shortest arcs
    for k in ("xc", "zc", "r"):
        assert c.params[k] == pytest.approx(prof.params[k], abs=0.025)
    _assert_least_squares(c, M.Circle.from_params(**prof.params), prof.points)


def test_circle_is_unbiased_on_a_short_arc():
    """Kasa's algebraic fit is biased on short noisy arcs; the geometric refinement is not."""
    rng = np.random.default_rng(7)
    t = np.linspace(np.pi / 2 - 0.25, np.pi / 2 + 0.25, 3200)
    truth = np.column_stack([X0 + 20 * np.cos(t), Z0 + 20 * np.sin(t)])
    radii = [M.Circle.from_estimate(truth + rng.normal(0, 0.05, truth.shape)).r for _ in range(20)]
    # 50 um isotropic noise on a 29 deg arc: Kasa's bias is -sigma^2/r * n/... ~ -0.1 mm; the
    # geometric fit's mean over 20 seeds stays within 3 standard errors (std 0.13 mm / sqrt(20))
    assert abs(np.mean(radii) - 20.0) < 0.1


@pytest.mark.parametrize("seed", range(5))
def test_ellipse_recovers_planted_ellipse(seed):
    prof = _synthetic("ellipse", seed)
    e = M.Ellipse.from_estimate(prof.points)
    assert e
    truth = M.Ellipse.from_params(**prof.params).canonical()
    assert e.a >= e.b
    # only the sensor-side arc is seen: a, b correlate with the centre; the curve itself is pinned
    assert np.max(np.abs(e.residuals(prof.true_curve(400)))) < 2e-3
    _assert_least_squares(e, truth, prof.points)
    for k in ("xc", "zc", "a", "b"):
        assert e.params[k] == pytest.approx(truth.params[k], abs=0.1), k
    assert abs(math.sin(e.theta - truth.theta)) < 2e-3 or abs(truth.a - truth.b) < 0.5


def test_ellipse_full_view_parameters_tight():
    rng = np.random.default_rng(11)
    truth = M.Ellipse(X0, Z0, 12.0, 7.0, 0.4)
    pts = _noisy(truth.evaluate(n=3200), rng)
    e = M.Ellipse.from_estimate(pts)
    for k, tol in (("xc", 1e-3), ("zc", 1e-3), ("a", 1e-3), ("b", 1e-3), ("theta", 1e-4)):
        assert e.params[k] == pytest.approx(truth.params[k], abs=tol), k


def test_superellipse_recovers_planted_shape():
    """A view covering 3/4 of the curve pins all six parameters (the top arc alone does not)."""
    rng = np.random.default_rng(5)
    truth = M.Superellipse(X0, Z0, 12.0, 8.0, 0.2, 4.0)
    t = np.linspace(-0.25 * np.pi, 1.25 * np.pi, 3200)
    pts = _noisy(truth._param_points(t), rng)
    s = M.Superellipse.from_estimate(pts)
    assert s
    for k, tol in (("xc", 5e-3), ("zc", 5e-3), ("a", 5e-3), ("b", 5e-3), ("theta", 1e-3),
                   ("p", 0.02)):
        assert s.params[k] == pytest.approx(truth.params[k], abs=tol), k
    _assert_least_squares(s, truth, pts)


def test_superellipse_top_arc_fits_to_noise():
    prof = _synthetic("superellipse", 0)
    s = M.Superellipse.from_estimate(prof.points)
    assert s
    _assert_least_squares(s, M.Superellipse.from_params(**prof.params), prof.points)
    assert s.p == pytest.approx(prof.params["p"], abs=0.1)


def _superellipse_normal_offsets(s, t, d):
    """Points ``C(t) + d n(t)`` (outward unit normal n from the implicit function's gradient)."""
    foot = s._param_points(t)
    uv = s._frame(foot)
    gu = np.sign(uv[:, 0]) * np.abs(uv[:, 0] / s.a) ** (s.p - 1) / s.a
    gv = np.sign(uv[:, 1]) * np.abs(uv[:, 1] / s.b) ** (s.p - 1) / s.b
    c, sn = math.cos(s.theta), math.sin(s.theta)
    n = np.column_stack([gu * c - gv * sn, gu * sn + gv * c])
    n /= np.hypot(n[:, 0], n[:, 1])[:, None]
    return foot + d[:, None] * n, foot, n


@pytest.mark.parametrize("p", [1.5, 2.0, 3.3, 5.0, 9.0])
def test_superellipse_distance_is_exact_along_normals(p):
    """Known answer: a point d along the curve's normal at C(t) is at signed distance d, foot C(t)
    (inside: d below the smallest radius of curvature; outside a convex curve: any d)."""
    s = M.Superellipse(X0, Z0, 10.0, 6.0, 0.3, p)
    rng = np.random.default_rng(7)
    t = rng.uniform(0, 2 * np.pi, 2000)
    # p < 2: the vertices have infinite curvature, so only outside offsets keep their foot
    d = rng.uniform(-0.05 if p >= 2 else 0.0, 2.0, t.size)
    pts, foot, n = _superellipse_normal_offsets(s, t, d)
    assert np.max(np.abs(s.residuals(pts) - d)) < 1e-10
    assert np.max(np.abs(s.project(pts) - foot)) < 1e-8
    assert np.max(np.abs(s.normal(pts) - n)) < 1e-8


def test_superellipse_truth_points_have_zero_residual():
    """Noise-free synthetic profiles lie on their truth: residuals ~1e-11 mm (the 4,096-vertex
    polyline the model used before was up to 0.035 um off on these parts of 20-30 mm)."""
    from deburr_lab.sim.synthetic import make_profile

    worst = max(np.max(np.abs(M.Superellipse.from_params(**prof.params).residuals(prof.points)))
                for prof in (make_profile("superellipse", noise=0, rng=k) for k in range(20)))
    assert worst < 1e-9


def test_superellipse_distance_matches_brute_force():
    """Exact distance: never above the distance to any curve point, and within the 2,000,000-point
    curve's own sampling error (spacing ~25 nm) of the nearest one; far and inside points too."""
    s = M.Superellipse(0.0, 0.0, 10.0, 6.0, 0.3, 5.0)
    rng = np.random.default_rng(2)
    t = rng.uniform(0, 2 * np.pi, 500)
    pts = s._param_points(t) + rng.normal(0, 0.5, (500, 2))
    pts = np.vstack([pts, rng.uniform(-15, 15, (200, 2))])
    dense = s._param_points(np.linspace(0, 2 * np.pi, 2_000_000, endpoint=False))
    from scipy.spatial import cKDTree

    brute = cKDTree(dense).query(pts)[0]
    res = s.residuals(pts)
    assert np.all(np.abs(res) <= brute + 1e-12)
    assert np.max(brute - np.abs(res)) < 2e-5
    inside = s._implicit(s._frame(pts)) < 0
    assert np.array_equal(res < 0, inside)


def test_superellipse_jacobian_matches_finite_differences():
    s = M.Superellipse(X0, Z0, 10.0, 6.0, 0.3, 4.5)
    rng = np.random.default_rng(8)
    pts = s._param_points(rng.uniform(0, 2 * np.pi, 300)) + rng.normal(0, 0.3, (300, 2))
    res, jac = s._res_jac(pts)
    base = np.array([s.xc, s.zc, s.a, s.b, s.theta, s.p])
    h = 1e-6
    for j in range(6):
        up, dn = base.copy(), base.copy()
        up[j] += h
        dn[j] -= h
        fd = (M.Superellipse(*up).residuals(pts) - M.Superellipse(*dn).residuals(pts)) / (2 * h)
        assert np.max(np.abs(fd - jac[:, j])) < 1e-6 * max(1.0, np.max(np.abs(fd))), j


def test_superellipse_from_sample_interpolates_six_points():
    truth = M.Superellipse(X0, Z0, 12.0, 8.0, 0.2, 4.0)
    for t in (np.linspace(0.2, 2.9, 6), np.array([0.1, 0.9, 1.5, 2.2, 3.3, 4.4])):
        s = M.Superellipse.from_sample(truth._param_points(t))
        assert s
        for k, v in truth.params.items():
            assert s.params[k] == pytest.approx(v, abs=1e-8), k


@pytest.mark.parametrize("pts, reason", [
    (np.column_stack([np.linspace(0, 5, 6), 2 * np.linspace(0, 5, 6) + 1]), "degenerate"),
    (np.zeros((6, 2)), "coincident"),
    (np.ones((5, 2)), "needs 6"),
])
def test_superellipse_degenerate_samples_fail(pts, reason):
    s = M.Superellipse.from_sample(pts)
    assert not s and reason in s.message


@pytest.mark.parametrize("seed", range(5))
def test_corner_recovers_planted_vertex(seed):
    prof = _synthetic("corner", seed)
    c = M.Corner.from_estimate(prof.points)
    assert c
    # each side: 1,000+ points over 8+ mm; the vertex (line intersection) standard error ~1 um
    assert math.hypot(c.xc - prof.params["xc"], c.zc - prof.params["zc"]) < 0.01
    for k in ("phi1", "phi2"):
        assert abs(math.sin(c.params[k] - prof.params[k])) < 1e-3
    l1, l2 = c.lines
    assert isinstance(l1, M.Line) and isinstance(l2, M.Line)
    assert abs(l1.residuals([c.vertex])[0]) < 1e-9 and abs(l2.residuals([c.vertex])[0]) < 1e-9


# --- protocol invariants ---------------------------------------------------------------------
def _fitted_models():
    rng = np.random.default_rng(3)
    out = {}
    for family in ("line", "poly3", "circle", "ellipse", "corner"):
        out[family] = M.get_model(family).from_estimate(_synthetic(family, 1).points)
    s = M.Superellipse(X0, Z0, 12.0, 8.0, 0.2, 4.0)
    out["superellipse"] = M.Superellipse.from_estimate(
        _noisy(s._param_points(np.linspace(0, np.pi, 800)), rng))
    return out


FITTED = None


def _models():
    global FITTED
    if FITTED is None:
        FITTED = _fitted_models()
    return FITTED


@pytest.mark.parametrize("family", ["line", "poly3", "circle", "ellipse", "superellipse", "corner"])
def test_project_normal_residual_consistency(family):
    model = _models()[family]
    rng = np.random.default_rng(4)
    curve = model.evaluate(n=200)
    curve = curve[10:-10] if family == "corner" else curve
    pts = curve + rng.normal(0, 0.05, curve.shape)
    res, foot, nrm = model.residuals(pts), model.project(pts), model.normal(pts)
    assert res.shape == (pts.shape[0],) and foot.shape == nrm.shape == pts.shape
    assert np.allclose(np.hypot(*nrm.T), 1.0)
    # foot points lie on the curve; p = foot + residual * normal (orthogonal, signed distance)
    assert np.max(np.abs(model.residuals(foot))) < 1e-9
    assert np.allclose(foot + res[:, None] * nrm, pts, atol=1e-9)
    # no point of the curve is closer than the foot point
    dense = model.evaluate(n=20000)
    from scipy.spatial import cKDTree

    brute = cKDTree(dense).query(pts)[0]
    assert np.all(np.abs(res) <= brute + 1e-6)


def test_polynomial_residual_is_orthogonal_not_vertical():
    m = M.Poly2.from_params(x0=0.0, a0=0.0, a1=0.0, a2=1.0)      # z = x^2
    # (0, 1) to the parabola: minimum at x^2 = 1/2, distance sqrt(3)/2 (vertical distance 1)
    assert m.residuals([[0.0, 1.0]])[0] == pytest.approx(math.sqrt(3) / 2, rel=1e-12)
    assert m.vertical_residuals([[0.0, 1.0]])[0] == pytest.approx(1.0)
    # steep side: 1 mm below the curve at x = 3 (slope 6): brute-force minimum over a fine grid
    xs = np.linspace(2.0, 4.0, 2_000_001)
    brute = np.min(np.hypot(xs - 3.0, xs ** 2 - 8.0))
    assert m.residuals([[3.0, 8.0]])[0] == pytest.approx(-brute, abs=1e-9)
    assert brute < 0.17


def test_sign_conventions():
    line = M.Line.from_params(phi=math.pi / 2, rho=1.0)                 # z = 1
    assert line.residuals([[0, 2], [0, 0]]).tolist() == [1.0, -1.0]    # positive above
    vertical = M.Line.from_params(phi=math.pi, rho=-3.0)                # x = 3, flipped to +x
    assert vertical.phi == pytest.approx(0.0) and vertical.rho == pytest.approx(3.0)
    assert vertical.residuals([[4.0, 0.0]])[0] == pytest.approx(1.0)
    circle = M.Circle.from_params(xc=0, zc=0, r=1)
    assert circle.residuals([[2, 0], [0.5, 0]]).tolist() == [1.0, -0.5]  # positive outside
    ell = M.Ellipse.from_params(xc=0, zc=0, a=2, b=1, theta=0)
    assert ell.residuals([[3, 0], [0, 0.5]]) == pytest.approx([1.0, -0.5])
    sup = M.Superellipse.from_params(xc=0, zc=0, a=2, b=1, theta=0, p=4)
    assert sup.residuals([[3, 0], [0, 0.5]]) == pytest.approx([1.0, -0.5], abs=1e-12)
    # a V-groove opening upwards: rays to the upper left and upper right of the vertex
    corner = M.Corner.from_params(xc=0, zc=0, phi1=math.radians(135), phi2=math.radians(45))
    inside, outside = corner.residuals([[0, 1], [0, -1]])
    assert inside == pytest.approx(-math.sqrt(0.5)) and outside == pytest.approx(1.0)
    assert corner.angle == pytest.approx(math.pi / 2)


@pytest.mark.parametrize("family", ["line", "circle", "ellipse", "corner", "superellipse"])
def test_fits_are_invariant_under_rotation_and_translation(family):
    pts = _synthetic(family, 2).points
    angle, shift = 0.35, np.array([-512.0, 83.0])
    moved = _rotate(pts, angle) + shift
    a = M.get_model(family).from_estimate(pts)
    b = M.get_model(family).from_estimate(moved)
    # the same curve: residuals of the moved points to the moved fit equal the originals (the
    # superellipse's b and centre are ill-determined by a top arc: its optimiser stops within
    # 0.1 um along that flat valley)
    atol = 1e-4 if family == "superellipse" else 1e-7
    assert np.allclose(a.residuals(pts), b.residuals(moved), atol=atol)


def test_polynomial_fit_is_translation_invariant():
    """Centring and scaling inside: a profile at x ~ 700 mm fits exactly as one at x ~ 0."""
    prof = _synthetic("poly6", 4)
    near0 = prof.points - [X0, Z0]
    a = M.Poly6.from_estimate(prof.points)
    b = M.Poly6.from_estimate(near0)
    assert np.allclose(a.residuals(prof.points), b.residuals(near0), atol=1e-9)
    _assert_least_squares(a, M.Poly6.from_params(**prof.params), prof.points)


@pytest.mark.parametrize("name", sorted(M.MODELS))
def test_params_round_trip(name):
    cls = M.MODELS[name]
    params = {
        "line": dict(phi=1.2, rho=700.0),
        "circle": dict(xc=700.0, zc=40.0, r=12.0),
        "ellipse": dict(xc=700.0, zc=40.0, a=12.0, b=7.0, theta=0.3),
        "superellipse": dict(xc=700.0, zc=40.0, a=12.0, b=7.0, theta=0.3, p=4.0),
        "corner": dict(xc=700.0, zc=40.0, phi1=-2.5, phi2=-0.7),
    }.get(name)
    if params is None:
        d = cls.degree
        params = {"x0": 700.0, **{f"a{k}": 0.5 / (k + 1) for k in range(d + 1)}}
    model = cls.from_params(**params)
    assert set(model.params) == set(cls.param_names)
    assert model.params == pytest.approx(params)
    assert cls.from_params(**model.params).params == pytest.approx(model.params, rel=1e-12)
    assert model.to_dict()["name"] == name
    assert cls.n_params == len(cls.param_names) - (1 if name.startswith("poly") else 0)
    assert np.all(np.isfinite(model.evaluate(n=50)))


def test_min_samples_and_from_sample_hits_the_sample():
    rng = np.random.default_rng(9)
    for name, truth in (("line", M.Line(1.3, 5.0)), ("circle", M.Circle(1.0, 2.0, 5.0)),
                        ("ellipse", M.Ellipse(1.0, 2.0, 5.0, 3.0, 0.3)),
                        ("poly3", M.Poly3.from_params(x0=0, a0=1, a1=0.5, a2=-0.2, a3=0.05))):
        cls = M.MODELS[name]
        curve = truth.evaluate((-3, 3), n=400) if name.startswith("poly") else truth.evaluate(n=400)
        sample = curve[np.sort(rng.choice(400, cls.min_samples, replace=False))]
        model = cls.from_sample(sample)
        assert model, name
        assert np.max(np.abs(model.residuals(sample))) < 1e-8, name
        assert np.max(np.abs(model.residuals(curve))) < 1e-6, name


# --- degenerate samples: failures with a reason, never exceptions, NaN or warnings -------------
@pytest.mark.parametrize("name, sample, words", [
    ("line", [[1.0, 2.0], [1.0, 2.0]], "coincident"),
    ("line", [[700.0, 50.0]], "needs 2"),
    ("circle", [[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]], "collinear"),
    ("circle", [[700.0, 50.0], [700.5, 50.5], [701.0, 51.0]], "collinear"),
    ("circle", [[0.0, 0.0], [0.0, 0.0], [1.0, 1.0]], "coincident"),
    ("poly2", [[1.0, 0.0], [1.0, 1.0], [2.0, 3.0]], "repeated x"),
    ("poly3", [[700.0, 0.0], [700.0 + 1e-13, 1.0], [701.0, 2.0], [702.0, 0.0]], "repeated x"),
    ("ellipse", [[-2.0, 0.0], [-1.0, 0.0], [0.0, 0.0], [1.0, 0.0], [2.0, 0.0]], "conic"),
    ("ellipse", [[1.0, 1.0], [2.0, 0.5], [4.0, 0.25], [0.5, 2.0], [0.25, 4.0]], "not an ellipse"),
    ("corner", [[0.0, 0.0], [1.0, 1.0], [2.0, 2.0], [3.0, 3.0]], "no corner"),
    ("corner", [[0.0, 0.0], [1.0, 0.0], [2.0, 1.0], [3.0, 1.0]], "parallel"),
])
def test_degenerate_sample_is_a_failure(name, sample, words):
    result = M.MODELS[name].from_sample(np.array(sample))
    assert not result
    assert isinstance(result, M.EstimateFailure)
    assert words in result.message


@pytest.mark.parametrize("name", ["circle", "ellipse", "superellipse"])
def test_collinear_points_fail_to_estimate(name):
    x = np.linspace(0, 10, 100)
    result = M.MODELS[name].from_estimate(np.column_stack([x, 0.5 * x + 1]))
    assert not result and result.message


def test_polynomial_estimate_with_too_few_distinct_x_fails():
    pts = np.array([[1.0, 0.0], [1.0, 1.0], [2.0, 0.0], [2.0, 1.0], [2.0, 5.0]])
    result = M.Poly4.from_estimate(pts)
    assert not result and "repeated x" in result.message


@pytest.mark.parametrize("bad, words", [
    (np.zeros((5, 3)), "(N, 2)"),
    (np.zeros(5), "(N, 2)"),
    ([[0.0, 1.0], [np.nan, 1.0], [2.0, 2.0]], "NaN"),
    ("abc", "float"),
])
def test_bad_input_raises_data_error(bad, words):
    with pytest.raises(DataError, match=words.replace("(", r"\(").replace(")", r"\)")):
        M.Line.from_estimate(bad)
    with pytest.raises(DataError):
        M.Circle(0, 0, 1).residuals(bad)


def test_get_model_unknown_name_lists_known():
    with pytest.raises(ValueError, match="known: .*circle"):
        M.get_model("spline")
    assert M.get_model("POLY4") is M.Poly4
    assert M.Polynomial.with_degree(4) is M.Poly4
    with pytest.raises(DataError):
        M.Polynomial.with_degree(7)


def test_order_is_by_parameter_count():
    assert M.ORDER[0] == "line" and M.ORDER[-1] == "superellipse"
    assert set(M.ORDER) <= set(M.MODELS) and "corner" not in M.ORDER
    counts = [M.MODELS[n].n_params for n in M.ORDER[:-1]]
    assert counts == sorted(counts)


def test_weights_drop_points():
    prof = _synthetic("circle", 0)
    pts = prof.points.copy()
    pts[:300, 1] += 1.0                               # a gross burr
    w = np.ones(len(pts))
    w[:300] = 0.0
    c = M.Circle.from_estimate(pts, weights=w)
    clean = M.Circle.from_estimate(prof.points[300:])
    assert c.params == pytest.approx(clean.params, abs=1e-6)
    with pytest.raises(DataError):
        M.Circle.from_estimate(pts, weights=-w)


def test_estimate_failure_is_falsy_with_repr():
    f = M.EstimateFailure("collinear sample")
    assert not f and "collinear sample" in repr(f)


@pytest.mark.parametrize("seed", range(6))
def test_closed_curve_arc_over_x_range_matches_the_whole_grid_search(seed):
    # the coarse-then-local search of the arc's ends gives the very points of the search over
    # all 16 n grid angles (tests/oracles/arc_reference.py), for dense nominals (n in the
    # thousands) and narrow or wide ranges, on each closed family
    from deburr_lab.models import Circle, Ellipse, Superellipse
    from tests.oracles.arc_reference import evaluate_upper_arc

    rng = np.random.default_rng(seed)
    curves = [Circle.from_params(xc=rng.normal(), zc=rng.normal(), r=rng.uniform(1, 40)),
              Ellipse.from_params(xc=0.0, zc=0.0, a=rng.uniform(1, 40), b=rng.uniform(1, 40),
                                  theta=rng.uniform(0, 3)),
              Superellipse.from_params(xc=0.0, zc=0.0, a=rng.uniform(1, 40),
                                       b=rng.uniform(1, 40), theta=rng.uniform(0, 3),
                                       p=rng.uniform(2.5, 6))]
    for m in curves:
        x_max = float(m.evaluate(n=4000)[:, 0].max())
        for lo, width in [(rng.uniform(-30, 30), w) for w in (0.01, 2.0, 30.0)] + [
                (x_max - 0.004, 1.0), (x_max - 0.2, 0.01)]:   # slivers at the curve's x-extreme
            for n in (400, 5000):
                got = m.evaluate(x_range=(lo, lo + width), n=n)
                want = evaluate_upper_arc(m, (lo, lo + width), n)
                assert got.shape == want.shape
                np.testing.assert_array_equal(got, want)
