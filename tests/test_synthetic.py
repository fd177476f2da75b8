import numpy as np
import pytest


def run_lengths(mask):
    edges = np.flatnonzero(np.diff(np.concatenate(([0], mask.astype(int), [0]))))
    return edges[1::2] - edges[::2]

from deburr_lab.errors import DataError
from deburr_lab.sim.synthetic import (
    FAMILIES,
    LJX8080,
    make_profile,
    make_sweep,
    random_params,
    to_scan,
    true_normal,
    true_z,
)

PARAM_NAMES = {
    "line": {"phi", "rho"},
    "circle": {"xc", "zc", "r"},
    "ellipse": {"xc", "zc", "a", "b", "theta"},
    "superellipse": {"xc", "zc", "a", "b", "theta", "p"},
    "corner": {"xc", "zc", "phi1", "phi2"},
    **{f"poly{n}": {"x0", *(f"a{k}" for k in range(n + 1))} for n in range(1, 7)},
}


@pytest.mark.parametrize("family", FAMILIES)
def test_same_seed_same_arrays_other_seed_differs(family):
    kw = dict(burrs=2, spikes=3, clutter_fraction=0.05, dropouts=2)
    a, b = make_profile(family, rng=7, **kw), make_profile(family, rng=7, **kw)
    c = make_profile(family, rng=8, **kw)
    for name in ("x", "z", "valid", "burr", "spike", "clutter", "displacement"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.params == b.params and a.burr_segments == b.burr_segments
    assert not np.array_equal(a.z, c.z, equal_nan=True)


def test_generator_and_int_seed_agree():
    a = make_profile("poly3", rng=np.random.default_rng(5), burrs=1)
    b = make_profile("poly3", rng=5, burrs=1)
    np.testing.assert_array_equal(a.z, b.z)


@pytest.mark.parametrize("family", FAMILIES)
def test_params_names_and_clean_points_on_truth(family):
    p = make_profile(family, rng=3, **LJX8080)
    assert set(p.params) == PARAM_NAMES[family]
    assert p.x.shape == (3200,) and p.valid.all() and not p.outlier.any()
    assert p.x_range == pytest.approx((-16.0, 16.0))
    residual = p.z - true_z(family, p.params, p.x)
    # 3200 Gaussian draws: the sample std is within ~3 % of sigma at 1e-6 risk
    assert residual.std() == pytest.approx(0.005, rel=0.1)
    assert abs(residual.mean()) < 0.001
    assert np.all(np.diff(p.x) > 0)
    curve = p.true_curve(500)
    assert curve.shape == (500, 2)
    np.testing.assert_allclose(curve[:, 1], true_z(family, p.params, curve[:, 0]))


@pytest.mark.parametrize("family", ["circle", "ellipse", "superellipse"])
def test_closed_curves_lie_on_their_implicit_equation(family):
    params = random_params(family, rng=11)
    x = np.linspace(-16, 16, 101)
    z = true_z(family, params, x)
    p = 2.0 if family == "circle" else params.get("p", 2.0)
    if family == "circle":
        np.testing.assert_allclose(np.hypot(x - params["xc"], z - params["zc"]), params["r"])
        return
    c, s = np.cos(params["theta"]), np.sin(params["theta"])

    def level(zz):
        uu = (x - params["xc"]) * c + (zz - params["zc"]) * s
        vv = -(x - params["xc"]) * s + (zz - params["zc"]) * c
        return np.abs(uu / params["a"]) ** p + np.abs(vv / params["b"]) ** p

    np.testing.assert_allclose(level(z), 1.0, atol=1e-12)
    # the upper root: outside just above, inside just below
    assert np.all(level(z + 0.01) > 1) and np.all(level(z - 0.01) < 1)
    assert np.all(true_normal(family, params, x)[:, 1] > 0)


@pytest.mark.parametrize("family", FAMILIES)
def test_normals_are_unit_and_perpendicular_to_the_curve(family):
    params = random_params(family, rng=4)
    x = np.linspace(-15, 15, 301)
    if family == "corner":
        x = x[np.abs(x - params["xc"]) > 0.05]
    n = true_normal(family, params, x)
    np.testing.assert_allclose(np.hypot(n[:, 0], n[:, 1]), 1.0)
    assert np.all(n[:, 1] > 0)  # toward the sensor
    h = 1e-6
    tangent = np.column_stack((np.full(x.size, 2 * h),
                               true_z(family, params, x + h) - true_z(family, params, x - h)))
    np.testing.assert_allclose(np.sum(n * tangent, axis=1) / np.hypot(*tangent.T), 0.0, atol=1e-6)


@pytest.mark.parametrize("order", range(1, 7))
def test_poly_top_order_term_matters(order):
    # a fit of one order less leaves a clear misfit, the true order fits to the noise
    for seed in range(3):
        p = make_profile(f"poly{order}", noise=0.005, rng=seed)
        u = (p.x - p.params["x0"]) / 16.0
        lower = np.polynomial.polynomial.Polynomial.fit(u, p.z, order - 1)
        exact = np.polynomial.polynomial.Polynomial.fit(u, p.z, order)
        assert np.sqrt(np.mean((p.z - lower(u)) ** 2)) > 0.05
        assert np.sqrt(np.mean((p.z - exact(u)) ** 2)) == pytest.approx(0.005, rel=0.1)
        assert abs(p.params[f"a{order}"]) * 16.0 ** order >= 0.3


def test_line_slope_and_corner_geometry_ranges():
    for seed in range(20):
        line = random_params("line", rng=seed)
        assert abs(-1.0 / np.tan(line["phi"])) <= 0.5
        corner = random_params("corner", rng=seed)
        interior = np.rad2deg(corner["phi2"] - corner["phi1"])
        assert 70 <= interior <= 110
        assert -8 <= corner["xc"] <= 8
        z = true_z("corner", corner, np.array([corner["xc"] - 5, corner["xc"], corner["xc"] + 5]))
        assert z[1] > z[0] and z[1] > z[2]  # convex peak
        circle = random_params("circle", rng=seed)
        assert max(8.0, 16 * 1.1) <= circle["r"] <= 40


@pytest.mark.parametrize("family", ["line", "poly4", "circle", "superellipse", "corner"])
def test_planted_burrs_height_area_and_orthogonal_offset(family):
    specs = [{"x": -9.0, "height": 0.3, "width": 1.2, "shape": "triangle"},
             {"x": 2.5, "height": 0.15, "width": 0.8, "shape": "round"},
             {"x": 10.0, "height": 0.4, "width": 0.6, "shape": "flash"}]
    params = random_params(family, rng=1)
    if family == "corner":
        params["xc"] = -4.0
    p = make_profile(family, params=params, burrs=specs, noise=0.0, rng=2)
    assert len(p.burr_segments) == 3
    dx = p.x[1] - p.x[0]
    nominal_area = {"triangle": 0.3 * 1.2 / 2, "round": 0.15 * 0.8 * 2 / np.pi,
                    "flash": 0.4 * 0.6 * 0.925}  # flat 0.85, flanks 0.15 / 2
    for spec, seg in zip(specs, p.burr_segments):
        assert seg["x_start"] == pytest.approx(spec["x"] - spec["width"] / 2)
        assert seg["x_end"] == pytest.approx(spec["x"] + spec["width"] / 2)
        # max over points 0.01 mm apart: within one grid step of the peak
        assert spec["height"] * (1 - 2 * dx / spec["width"]) <= seg["height_mm"] <= spec["height"]
        assert seg["area_mm2"] == pytest.approx(nominal_area[spec["shape"]], rel=0.02)
    assert p.burr.sum() == pytest.approx(sum(s["width"] for s in specs) / dx, abs=6)
    # noise-free: points moved along the normal by their displacement, toward the sensor
    if family in ("line", "circle"):
        if family == "line":
            dist = p.x * np.cos(p.params["phi"]) + p.z * np.sin(p.params["phi"]) - p.params["rho"]
        else:
            dist = np.hypot(p.x - p.params["xc"], p.z - p.params["zc"]) - p.params["r"]
        np.testing.assert_allclose(dist, p.displacement, atol=1e-9)
    assert np.all(p.z[p.burr] > true_z(family, p.params, p.x[p.burr]) - 1e-12)
    np.testing.assert_array_equal(p.burr, p.displacement > 0)


def test_random_burrs_keep_margins():
    for seed in range(10):
        p = make_profile("poly2", burrs=5, rng=seed)
        spans = sorted((s["x_start"], s["x_end"]) for s in p.burr_segments)
        assert spans[0][0] >= -16 + 1.0 and spans[-1][1] <= 16 - 1.0
        for (_, hi), (lo, _) in zip(spans, spans[1:]):
            assert lo - hi >= 1.0
        for s in p.burr_segments:
            assert 0.05 * 0.9 <= s["height_mm"] <= 0.5


def test_overlapping_or_edge_burrs_are_rejected():
    with pytest.raises(DataError, match="closer than"):
        make_profile("line", burrs=[{"x": 0, "height": 0.1, "width": 1},
                                    {"x": 1.2, "height": 0.1, "width": 1}], rng=0)
    with pytest.raises(DataError, match="inside the x-range"):
        make_profile("line", burrs=[{"x": 15.5, "height": 0.1, "width": 1}], rng=0)
    with pytest.raises(DataError, match="unknown burr shape"):
        make_profile("line", burrs=[{"x": 0, "height": 0.1, "width": 1, "shape": "cube"}], rng=0)


def test_clutter_spikes_dropouts_masks_and_geometry():
    p = make_profile("circle", burrs=2, spikes=6, clutter_fraction=0.1, dropouts=3, rng=12)
    masks = [p.burr, p.spike, p.clutter, ~p.valid]
    for i in range(4):
        for j in range(i + 1, 4):
            assert not np.any(masks[i] & masks[j])
    assert p.clutter.sum() == 320
    depth = true_z("circle", p.params, p.x[p.clutter]) - p.z[p.clutter]
    assert depth.min() > 0.5 - 0.03 and depth.max() < 3.0 + 0.03   # below the surface (noise 5 um)
    runs = run_lengths(p.clutter)
    assert np.all((runs >= 20) & (runs <= 200))
    spike_runs = run_lengths(p.spike)
    assert spike_runs.size == 6 and np.all((spike_runs >= 1) & (spike_runs <= 3))
    offset = np.abs(p.z[p.spike] - true_z("circle", p.params, p.x[p.spike]))
    assert offset.min() > 0.2 - 0.03 and offset.max() < 2.0 + 0.03
    gaps = run_lengths(~p.valid)
    assert gaps.size <= 3 and np.all((gaps >= 5) & (gaps <= 100 * 3))
    assert np.all(np.isnan(p.z[~p.valid])) and not np.isnan(p.z[p.valid]).any()
    assert p.points.shape == (p.valid.sum(), 2)
    assert p.sensor[1] > true_z("circle", p.params, p.x).max()


@pytest.mark.parametrize("fraction", [0.0, 0.05, 0.2, 0.35, 0.5])
def test_outlier_fraction_is_exact(fraction):
    p = make_profile("poly3", outlier_fraction=fraction, dropouts=2, rng=21)
    assert p.outlier[p.valid].sum() == round(fraction * p.valid.sum())
    if fraction >= 0.2:
        assert p.burr.any() and p.spike.any() and p.clutter.any()


def test_outlier_fraction_bad_values():
    with pytest.raises(DataError, match="outlier_fraction"):
        make_profile("line", outlier_fraction=0.7)
    with pytest.raises(DataError, match="exceed"):
        make_profile("line", outlier_fraction=0.01, clutter_fraction=0.2, rng=0)
    with pytest.raises(DataError, match="unknown synthetic family"):
        make_profile("spline")


def test_sweep_drifts_slowly_and_is_seeded():
    sweep = make_sweep("circle", 30, drift=0.01, rng=4, burrs=1)
    again = make_sweep("circle", 30, drift=0.01, rng=4, burrs=1)
    assert len(sweep) == 30
    r = np.array([p.params["r"] for p in sweep])
    xc = np.array([p.params["xc"] for p in sweep])
    assert 0 < np.abs(np.diff(r)).max() < 0.06 and 0 < np.abs(np.diff(xc)).max() < 0.06
    np.testing.assert_array_equal(sweep[-1].z, again[-1].z)
    assert not np.array_equal(sweep[0].z, sweep[1].z)
    corners = make_sweep("corner", 40, drift=0.05, rng=1)
    for p in corners:
        assert np.cos(p.params["phi1"]) < 0 < np.cos(p.params["phi2"])


def test_to_scan_pads_different_lengths():
    profiles = [make_profile("line", n_points=n, dropouts=1, rng=n) for n in (100, 150, 120)]
    scan = to_scan(profiles, y=[0.0, 0.5, 1.0])
    assert scan.x.shape == (3, 150) and scan.counts.tolist() == [100, 150, 120]
    assert not scan.valid[0, 100:].any() and np.isnan(scan.z[0, 100:]).all()
    for p, q in zip(profiles, scan):
        np.testing.assert_array_equal(p.z, q.z)
        np.testing.assert_array_equal(p.valid, q.valid)
    assert scan.profile(1).y == 0.5 and len(scan) == 3


def test_arrays_are_read_only():
    p = make_profile("line", rng=0)
    with pytest.raises(ValueError):
        p.z[0] = 1.0


def test_truth_model_rebuilds_the_truth_in_deburr_lab_models():
    from deburr_lab import models

    for family in FAMILIES:
        p = make_profile(family, rng=5, noise=0.0)
        model = p.truth_model()
        assert isinstance(model, models.get_model(family))
        # models.Superellipse measures distance to a 4096-vertex polyline (~1e-5 mm chord error)
        atol = 3e-5 if family == "superellipse" else 1e-6
        np.testing.assert_allclose(model.residuals(p.points), 0.0, atol=atol)


@pytest.mark.parametrize("family", ["circle", "ellipse", "superellipse"])
def test_coverage_sets_the_fraction_of_the_x_extent(family):
    from deburr_lab.sim.synthetic import _x_extent

    default = make_profile(family, rng=9)
    for coverage in (0.5, 0.9):
        p = make_profile(family, coverage=coverage, rng=9)
        lo, hi = _x_extent(family, p.params)
        mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        reach = max(abs(p.x_range[0] - mid), abs(p.x_range[1] - mid)) / half
        assert reach == pytest.approx(coverage, abs=2e-3)
        assert p.x_range == pytest.approx((-16.0, 16.0))
        # only the size changes: centre (and rotation, exponent) are the default draw's
        assert p.params["xc"] == default.params["xc"]
        for key in ("theta", "p", "b"):
            assert p.params.get(key) == default.params.get(key)
    steep = make_profile(family, coverage=0.9, rng=9)
    slope = np.abs(np.diff(steep.true_curve(2000)[:, 1])).max() / (32 / 1999)
    assert slope > 1.0  # reaches down the flanks
    with pytest.raises(DataError, match="coverage"):
        make_profile(family, coverage=0.95)
