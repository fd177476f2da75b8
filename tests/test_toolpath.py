"""Cutter placement: the centre is exactly the radius from the nominal, no gouging, both modes."""
import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from deburr_lab import toolpath
from deburr_lab.models import get_model
from deburr_lab.sim.synthetic import FAMILIES, make_profile

UM = 1e-3   # 1 micrometre in mm: the acceptance tolerance of the placement


def _corner(xc, zc, phi1, phi2):
    return get_model("corner").from_params(xc=xc, zc=zc, phi1=phi1, phi2=phi2)


@pytest.mark.parametrize("family", FAMILIES)
def test_flank_centre_is_the_radius_from_the_nominal_on_every_family(family):
    p = make_profile(family, rng=42)
    model = p.truth_model()
    path = toolpath.cutter_path(model, sensor=p.sensor, whole=True, points=p.points)
    assert len(path) > 100
    # Distance to the true visible boundary, by brute force on a 1 um polyline of the synthetic
    # truth (independent of the models' foot-point solvers): every kept pose is exactly r away.
    curve = p.true_curve(n=int(np.ptp(p.x) / 0.001) + 1)
    d = cKDTree(curve).query(path.centres)[0]
    np.testing.assert_allclose(d, 3.0, atol=UM)
    assert toolpath.gouge_check(path, model)
    # The axis is a unit vector towards the sensor side.
    np.testing.assert_allclose(np.hypot(path.points[:, 2], path.points[:, 3]), 1.0, atol=1e-12)
    side = np.sign(model.residuals(np.asarray(p.sensor)[None]))[0]
    assert np.all(side * model.residuals(path.centres) > 0)


def test_line_path_known_answer():
    # z = 0.5 x + 1, sensor above: the normal is (-1, 2)/sqrt(5), centres 3 mm along it.
    line = get_model("poly1").from_params(x0=0.0, a0=1.0, a1=0.5)
    pts = np.column_stack([np.linspace(0, 10, 1001), 1.0 + 0.5 * np.linspace(0, 10, 1001)])
    path = toolpath.cutter_path(line, sensor=(5.0, 50.0), points=pts, whole=True, step=0.5)
    n = np.array([-1.0, 2.0]) / math.sqrt(5)
    np.testing.assert_allclose(path.points[:, 2:], np.tile(n, (len(path), 1)), atol=1e-12)
    np.testing.assert_allclose(path.centres - path.feet, np.tile(3 * n, (len(path), 1)), atol=1e-12)
    # Poses every 0.5 mm of arc length, covering the data: 10 * sqrt(1.25) / 0.5 = 22.36 -> 24 poses.
    steps = np.hypot(*np.diff(path.feet, axis=0).T)
    np.testing.assert_allclose(steps[:-1], 0.5, atol=1e-9)
    assert len(path) == 24 and steps[-1] <= 0.5 + 1e-9
    # End mode: tool centre point on the contour, same axis.
    end = toolpath.cutter_path(line, sensor=(5.0, 50.0), points=pts, whole=True, step=0.5, mode="end")
    np.testing.assert_allclose(end.points[:, :2], path.feet, atol=1e-12)
    np.testing.assert_allclose(line.residuals(end.points[:, :2]), 0.0, atol=1e-12)


def test_path_covers_burr_ranges_plus_lead_only():
    line = get_model("line").from_params(phi=math.pi / 2, rho=0.0)
    pts = np.column_stack([np.linspace(-10, 10, 2001), np.zeros(2001)])
    path = toolpath.cutter_path(line, sensor=(0, 30), points=pts, x_ranges=[(-5.0, -4.0), (2.0, 2.5)],
                                lead=1.0, step=0.1)
    x = path.feet[:, 0]
    assert x.min() == pytest.approx(-6.0, abs=0.1) and x.max() == pytest.approx(3.5, abs=0.1)
    assert not np.any((x > -2.9) & (x < 0.9))
    empty = toolpath.cutter_path(line, sensor=(0, 30), points=pts, x_ranges=[])
    assert len(empty) == 0 and empty.points.shape == (0, 4)


def test_sensor_below_puts_the_cutter_below():
    line = get_model("line").from_params(phi=math.pi / 2, rho=0.0)
    pts = np.column_stack([np.linspace(0, 1, 11), np.zeros(11)])
    path = toolpath.cutter_path(line, sensor=(0.5, -30.0), points=pts, whole=True)
    np.testing.assert_allclose(path.centres[:, 1], -3.0)
    np.testing.assert_allclose(path.points[:, 3], -1.0)


def test_convex_corner_rolls_around_the_vertex():
    # A roof: rays down-left and down-right at 45 deg, vertex (0, 0), sensor above.
    roof = _corner(0.0, 0.0, -3 * math.pi / 4, -math.pi / 4)
    pts = roof.evaluate(x_range=(-5, 5), n=1001)
    path = toolpath.cutter_path(roof, sensor=(0.0, 40.0), points=pts, whole=True, step=0.05)
    at_vertex = np.all(np.abs(path.feet) < 1e-12, axis=1)
    assert at_vertex.sum() >= 3
    # Around the vertex the centre is on the circle of radius r; the axis sweeps 90 deg.
    np.testing.assert_allclose(np.hypot(*path.centres[at_vertex].T), 3.0, atol=1e-12)
    angles = np.degrees(np.arctan2(path.points[at_vertex, 3], path.points[at_vertex, 2]))
    assert angles.min() > 45.0 - 1e-9 and angles.max() < 135.0 + 1e-9
    assert np.all(np.diff(np.unwrap(np.radians(angles))) < 0)     # monotone, no back-tracking
    report = toolpath.gouge_check(path, roof)
    assert report and report.min_clearance == pytest.approx(3.0, abs=1e-9)
    # Consecutive centres never jump by more than the step (a continuous tool motion).
    assert np.hypot(*np.diff(path.centres, axis=0).T).max() <= 0.05 + 1e-9


@pytest.mark.parametrize("opening_deg", [60.0, 90.0, 135.0])
def test_concave_corner_is_not_gouged(opening_deg):
    # A V-groove of the given opening, vertex (0, 0), sensor above (inside the sector).
    half = math.radians(opening_deg) / 2
    groove = _corner(0.0, 0.0, math.pi / 2 + half, math.pi / 2 - half)
    pts = groove.evaluate(x_range=(-8, 8), n=2001)
    path = toolpath.cutter_path(groove, sensor=(0.0, 40.0), points=pts, whole=True, step=0.05)
    report = toolpath.gouge_check(path, groove)
    assert report, report
    # The deepest pose touches both faces: the centre on the bisector at r / sin(half).
    deepest = path.centres[np.argmin(path.centres[:, 1])]
    np.testing.assert_allclose(deepest, [0.0, 3.0 / math.sin(half)], atol=1e-9)
    # Both faces as separate infinite lines (the two-line model of Fig. 13) agree.
    assert toolpath.gouge_check(path, list(groove.lines))
    # Every centre is exactly r from the nearer face.
    np.testing.assert_allclose(np.abs(groove.residuals(path.centres)), 3.0, atol=1e-9)


def test_a_tight_concave_curve_is_clipped_not_gouged():
    # Bore seen from inside: r_circle = 2 mm < cutter radius 3 mm. Nothing fits; everything clipped.
    bore = get_model("circle").from_params(xc=0.0, zc=0.0, r=2.0)
    theta = np.linspace(-2.5, -0.6, 200)
    pts = np.column_stack([2 * np.cos(theta), 2 * np.sin(theta)])
    path = toolpath.cutter_path(bore, sensor=(0.0, 0.5), points=pts, whole=True)
    assert len(path) == 0 and path.clipped > 0
    # A parabola z = 0.25 x^2 (curvature radius 2 mm at the bottom) clips only near the bottom.
    para = get_model("poly2").from_params(x0=0.0, a0=0.0, a1=0.0, a2=0.25)
    x = np.linspace(-6, 6, 601)
    path = toolpath.cutter_path(para, sensor=(0.0, 30.0), points=np.column_stack([x, 0.25 * x**2]),
                                whole=True)
    assert path.clipped > 0 and len(path) > 0
    assert toolpath.gouge_check(path, para)
    assert np.abs(path.feet[:, 0]).min() > 0.5


def test_gouge_check_reports_a_gouge():
    line = get_model("line").from_params(phi=math.pi / 2, rho=0.0)
    centres = np.array([[0.0, 3.0], [1.0, 2.5], [2.0, 3.2]])
    report = toolpath.gouge_check(centres, line, radius=3.0)
    assert not report and report.n_violations == 1 and report.worst == 1
    assert report.min_clearance == pytest.approx(2.5)
    # A finite segment: beyond its end the distance is to the end point.
    far = toolpath.gouge_check(np.array([[10.0, 1.0]]), [(line, (-1.0, 1.0))], radius=3.0)
    assert far and far.min_clearance == pytest.approx(math.hypot(9.0, 1.0), rel=1e-4)


def test_to_csv_round_trips(tmp_path):
    line = get_model("line").from_params(phi=math.pi / 2, rho=1.0)
    pts = np.column_stack([np.linspace(0, 1, 11), np.ones(11)])
    path = toolpath.cutter_path(line, sensor=(0, 20), points=pts, whole=True, step=0.25)
    out = path.to_csv(tmp_path / "path.csv")
    back = np.loadtxt(out, delimiter=",", skiprows=1)
    assert out.read_text().splitlines()[0] == "x,z,nx,nz"
    np.testing.assert_allclose(back, path.points, atol=1e-6)
    np.testing.assert_allclose(back[:, 1], 4.0)


def test_bad_options():
    line = get_model("line").from_params(phi=math.pi / 2, rho=0.0)
    with pytest.raises(ValueError, match="mode"):
        toolpath.cutter_path(line, sensor=(0, 1), whole=True, mode="side")
    with pytest.raises(ValueError, match="radius"):
        toolpath.cutter_path(line, sensor=(0, 1), whole=True, radius=0.0)


def test_toolpath_is_the_design_array():
    line = get_model("line").from_params(phi=math.pi / 2, rho=0.0)
    pts = np.column_stack([np.linspace(0, 1, 11), np.zeros(11)])
    path = toolpath.cutter_path(line, sensor=(0, 30), points=pts, whole=True, step=0.5)
    arr = np.asarray(path)
    assert arr.shape == (3, 4)
    np.testing.assert_allclose(arr, [[0, 3, 0, 1], [0.5, 3, 0, 1], [1, 3, 0, 1]], atol=1e-12)


def _polyline_distance_numpy(points, poly, chunk=64):
    """The numpy form of geometry.polyline_distance (brute force over the vertices): the oracle
    of the compiled one."""
    from deburr_lab.toolpath.geometry import point_segment_distance

    idx = np.empty(len(points), dtype=np.intp)
    for start in range(0, len(points), chunk):
        block = points[start:start + chunk]
        d2 = (block[:, None, 0] - poly[None, :, 0]) ** 2 + (block[:, None, 1] - poly[None, :, 1]) ** 2
        idx[start:start + chunk] = np.argmin(d2, axis=1)
    lo = np.clip(idx - 1, 0, len(poly) - 2)
    hi = np.clip(idx, 0, len(poly) - 2)
    return np.minimum(point_segment_distance(points, poly[lo], poly[lo + 1]),
                      point_segment_distance(points, poly[hi], poly[hi + 1]))


def test_compiled_polyline_distance_is_the_brute_force_one():
    """Searching outwards from x on a graph (and every vertex elsewhere) finds numpy's nearest
    vertex - ties and repeated x included - and the same distances to the bit."""
    from deburr_lab.toolpath.geometry import polyline_distance

    rng = np.random.default_rng(0)
    for t in range(120):
        n = int(rng.integers(2, 3000))
        x = np.sort(rng.uniform(-10, 10, n)) if t % 3 else rng.uniform(-10, 10, n)
        if t % 7 == 0:
            x = np.round(x, 1)
        poly = np.column_stack([x, np.sin(x) * rng.uniform(0, 3)])
        pts = rng.uniform(-12, 12, (50, 2))
        if t % 5 == 0:
            pts[:10] = poly[rng.integers(0, n, 10)]
        np.testing.assert_array_equal(polyline_distance(pts, poly),
                                      _polyline_distance_numpy(pts, poly))
    # a dense arc (x increasing, as a cutter path's contour) and cutter centres 3 mm off it
    t = np.linspace(2.6, 0.6, 16_000)
    arc = np.column_stack([7.0 * np.cos(t), 7.0 * np.sin(t)])
    centres = arc[::97] * (1.0 + rng.choice([-3.0, 3.0], (len(arc[::97]), 1)) / 7.0)
    np.testing.assert_array_equal(polyline_distance(centres, arc),
                                  _polyline_distance_numpy(centres, arc))
    np.testing.assert_array_equal(polyline_distance(centres, arc[::-1].copy()),     # x falling
                                  _polyline_distance_numpy(centres, arc[::-1]))
    for t in range(30):                        # falling x, repeated x, points on vertices
        x = -np.round(np.sort(rng.uniform(-10, 10, int(rng.integers(2, 2000)))), 1 + t % 2)
        poly = np.column_stack([x, np.cos(x) * rng.uniform(0, 3)])
        pts = rng.uniform(-12, 12, (50, 2))
        pts[:10] = poly[rng.integers(0, len(x), 10)]
        np.testing.assert_array_equal(polyline_distance(pts, poly),
                                      _polyline_distance_numpy(pts, poly))


@pytest.mark.parametrize("family", ["line", "poly1", "poly2", "poly4", "poly6", "circle"])
def test_compiled_placement_is_the_numpy_one(family):
    """Lines, polynomial graphs and circles are placed by one compiled call (offset_path): the
    numpy placement it replaced (tests/oracles/cutter_reference.py) gives the same poses - to
    the bit on graphs and circles (the circle's arc found on ClosedCurve.evaluate's grid of
    angles), within 1e-14 mm on lines (numpy's matmul runs through BLAS' fused multiply-adds) -
    with every mode, the whole contour, another radius and lead, and a sensor on either side."""
    from deburr_lab.engine import process_profile
    from oracles.cutter_reference import cutter_path_reference

    for seed in range(3):
        p = make_profile(family, n_points=1600, burrs=3, rng=seed)
        for sensor in ((0.0, 100.0), (0.0, -100.0)):
            r = process_profile(p.x, p.z, p.valid, model=family, rng=seed, sensor=sensor)
            ranges = [(s.x_start, s.x_end) for s in r.burrs.segments]
            for kw in (dict(), dict(mode="end"), dict(whole=True), dict(radius=8.0, lead=0.3)):
                want = cutter_path_reference(r.model, sensor=sensor, x_ranges=ranges,
                                             points=p.points, **kw)
                got = toolpath.cutter_path(r.model, sensor=sensor, x_ranges=ranges,
                                           points=p.points, **kw)
                assert got.points.shape == want.points.shape
                assert (got.clipped, got.x_extent, got.mode) == \
                    (want.clipped, want.x_extent, want.mode)
                if family == "line":
                    np.testing.assert_allclose(got.points, want.points, rtol=0, atol=1e-14)
                else:
                    np.testing.assert_array_equal(got.points, want.points)
                    np.testing.assert_array_equal(got.centres, want.centres)


def test_compiled_resample_is_numpy_s():
    """geometry.resample (compiled) against its numpy form (tests/oracles/cutter_reference.py)
    to the bit: arcs of a dense circle, noisy polylines with repeated vertices (zero-length
    segments), a length that is a whole number of steps, one segment shorter than a step."""
    from oracles.cutter_reference import resample_reference

    from deburr_lab.toolpath.geometry import resample

    rng = np.random.default_rng(11)
    t = np.linspace(0.3, 2.9, 15_001)
    cases = [np.column_stack([4.0 + 7.5 * np.cos(t), -2.0 + 7.5 * np.sin(t)]),
             np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([[0.0, 0.0], [0.05, 0.0]]),
             np.array([[0.0, 0.0], [0.0, 0.0], [0.3, 0.4]])]
    for _ in range(20):
        p = np.cumsum(rng.normal(0.0, 0.05, (rng.integers(2, 400), 2)), axis=0)
        p[rng.integers(0, len(p), 3)] = p[0]
        cases.append(np.repeat(p, rng.integers(1, 3, len(p)), axis=0))
    for poly in cases:
        for step in (0.1, 0.05, 0.37):
            got, want = resample(poly, step), resample_reference(poly, step)
            assert got.shape == want.shape
            assert np.array_equal(got, want) and np.array_equal(np.signbit(got), np.signbit(want))
