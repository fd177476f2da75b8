"""The independent world itself: seeded, self-consistent truth, LJ-X8080 geometry, independence."""
import ast
import doctest
from pathlib import Path

import numpy as np
import pytest

from deburr_lab.io import read_scan
from tests.world import SHAPES, generator, make_profile, make_scan, noise, optics, scoring, shapes

HERE = Path(__file__).resolve().parent


def test_imports_nothing_from_deburr_lab():
    """Independence (issue 13 req. 7): no module of the world imports the package under test."""
    for path in HERE.glob("*.py"):
        if path.name.startswith("test_") or path.name == "measure.py":   # (the bridge)
            continue
        tree = ast.parse(path.read_text())
        names = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
        names += [n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
        assert not [m for m in names if m.startswith("deburr_lab")], path.name


@pytest.mark.parametrize("module", [generator, optics, noise, shapes, scoring])
def test_doctests(module):
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.failed == 0


@pytest.mark.parametrize("shape", SHAPES)
def test_same_seed_same_arrays(shape):
    a = make_profile(shape, burrs=2, rng=7)
    b = make_profile(shape, burrs=2, rng=np.random.default_rng(7))
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.z, b.z)
    np.testing.assert_array_equal(a.burr, b.burr)
    assert a.burr_segments == b.burr_segments
    c = make_profile(shape, burrs=2, rng=8)
    assert not np.array_equal(a.z, c.z, equal_nan=True)


@pytest.mark.parametrize("shape", SHAPES)
def test_masks_are_disjoint_and_on_valid_points(shape):
    p = make_profile(shape, burrs=3, clutter_fraction=0.1, spikes=4, speckle=10, rng=11)
    masks = np.stack([p.burr, p.clutter, p.spike, p.speckle])
    assert masks.sum(axis=0).max() <= 1
    assert not (masks.any(axis=0) & ~p.valid).any()
    assert np.all(np.isnan(p.z[~p.valid])) and np.all(np.isfinite(p.z[p.valid]))
    assert set(np.unique(p.dropout_reason[~p.valid])) <= {"miss", "range", "grazing", "shadow",
                                                           "dark", "vertex"}
    assert np.all(p.dropout_reason[p.valid] == "")


def test_fan_geometry_is_the_ljx8080():
    """3,200 rays; field 30 mm at the near end (z = +20.5) and 39 mm at the far end (z = -20.5)
    (Keyence LJ-X8080 datasheet figures as quoted in the paper's Sec. 3); x not uniform."""
    head = optics.LJX8080_HEAD
    assert head.ray_angles().size == 3200
    for z, width in ((20.5, 30.0), (-20.5, 39.0)):
        flat = np.array([[-40.0, z], [40.0, z]])
        pts, seg = optics.cast(head.apex, head.ray_angles(), flat)
        assert np.all(seg == 0)
        assert pts[-1, 0] - pts[0, 0] == pytest.approx(width, rel=1e-9)
    p = make_profile("flat", shiny=0, rng=1)
    dx = np.diff(p.x[p.valid])
    assert dx.std() / dx.mean() > 1e-3          # a fan, not a uniform grid


def test_noise_sigma_is_what_the_points_show():
    """On a clean flat face without bands or trend, the residuals to the true surface have the
    per-point sigma the truth states (within sampling error of 3,000 AR(1) points)."""
    p = make_profile("flat", sigma0=0.005, shiny=0, ramp=0.0, clutter_fraction=0.0, spikes=0,
                     speckle=0, dark_runs=0, quantum=0.0005, phi=0.3, rng=5)
    r = p.distance[p.valid]
    s = p.sigma[p.valid]
    assert np.std(r / s) == pytest.approx(1.0, abs=0.06)
    assert abs(np.mean(r)) < 3 * np.median(s) / np.sqrt(r.size / 2)


def test_shiny_band_multiplies_the_noise():
    p = make_profile("flat", sigma0=0.003, shiny=2, clutter_fraction=0.0, spikes=0, speckle=0,
                     rng=21)
    assert p.bands, "seed 21 draws at least one band"
    c, w, g = p.bands[0]
    inside = p.valid & (np.abs(p.x - c) < 0.3 * w)
    far = p.valid & np.all([np.abs(p.x - cb) > 0.5 * wb + 1.0 for cb, wb, _ in p.bands], axis=0)
    ratio = np.median(p.sigma[inside]) / np.median(p.sigma[far])
    assert 0.8 * g < ratio < 1.3 * g


def test_clutter_is_below_and_spikes_above_the_surface():
    p = make_profile("crown", clutter_fraction=0.15, spikes=5, rng=3)
    assert p.clutter.sum() > 100
    assert np.all(p.distance[p.clutter] < 0)
    assert np.all(p.distance[p.spike] > 0.03)


@pytest.mark.parametrize("form", ["rolled", "ragged", "sawtooth", "cluster"])
def test_burrs_are_material_above_the_nominal(form):
    p = make_profile("arc", burrs=2, burr_forms=(form,), sigma0=0.003, rng=13)
    assert len(p.burr_segments) >= 2
    for b in p.burr_segments:
        assert b["height_mm"] > 0.015
        on = p.burr & (p.x >= b["x_start"] - 0.01) & (p.x <= b["x_end"] + 0.01)
        assert on.any()
        assert np.nanmax(p.height[on]) <= b["height_mm"] + 1e-5   # (piece vertices only)
    assert np.all(p.height[p.burr] > 0)
    clean = p.valid & ~p.outlier
    assert np.nanmax(np.abs(p.height[clean])) < 1e-6


def test_rolled_burr_hides_what_lies_under_its_curl():
    """The fan sees the top of a curl, never the surface under it."""
    p = make_profile("flat", burrs=1, burr_forms=("rolled",), sigma0=0.002, rng=2)
    b = p.burr_segments[0]
    under = p.valid & (p.x > b["x_start"]) & (p.x < b["x_end"]) & ~p.burr
    assert not (under & (np.abs(p.height) < 1e-6) & (p.x < b["x_end"] - 0.15 * (b["x_end"] - b["x_start"]))).any()


@pytest.mark.parametrize("bend", [10.0, 30.0, 90.0, 150.0, 170.0])
def test_corner_faces_hold_fifteen_percent(bend):
    p = make_profile("corner", bend_deg=bend, rng=int(bend))
    left = np.mean(p.x[p.valid] < p.params["xv"])
    assert generator.MIN_FACE_SHARE <= left <= 1 - generator.MIN_FACE_SHARE
    assert p.params["bend_deg"] == bend


def test_vertex_burr_and_vertex_dropout():
    p = make_profile("corner", bend_deg=40, vertex_burr=True, rng=4)
    assert any(b["at_vertex"] for b in p.burr_segments)
    q = make_profile("corner", bend_deg=40, vertex_dropout=True, rng=4)
    assert (q.dropout_reason == "vertex").sum() > 5


@pytest.mark.parametrize("shape", shapes.MULTI_LEVEL)
def test_multi_level_profiles_have_levels(shape):
    p = make_profile(shape, rng=9)
    z = p.z[p.valid & ~p.outlier]
    gap = np.max(np.diff(np.sort(z)))
    assert gap > 0.3          # two clusters of heights at least 0.3 mm apart
    assert len(p.params["levels"]) >= 2


def test_scan_noise_varies_per_profile():
    sc = make_scan("flat", 12, rng=3, shiny=0)
    assert sc.x.shape == (12, 3200) and len(sc) == 12
    assert sc.sigma0.min() >= 0.002 and sc.sigma0.max() <= 0.010
    assert np.unique(sc.sigma0).size >= 2
    med = [np.nanmedian(p.sigma) for p in sc.profiles]
    np.testing.assert_allclose(med, sc.sigma0, rtol=0.15)
    again = make_scan("flat", 12, rng=3, shiny=0)
    np.testing.assert_array_equal(sc.z, again.z)


def test_scan_writes_an_npz_the_reader_takes(tmp_path):
    sc = make_scan("arc", 3, rng=1)
    scan = read_scan(sc.write_npz(tmp_path / "s.npz"))
    assert len(scan) == 3
    np.testing.assert_array_equal(scan.valid, sc.valid)


def test_outline_signed_distance_on_a_corner():
    o = optics.Outline(shapes.densify(np.array([[-5.0, -5.0], [0.0, 0.0], [5.0, -5.0]])))
    d = o.signed_distance(np.array([[0.0, 1.0], [0.0, -1.0], [-2.5, -2.5]]))
    np.testing.assert_allclose(d, [1.0, -np.sqrt(0.5), 0.0], atol=1e-12)
