"""The scan explorer runs headless; its widgets' callbacks are driven from code."""
import numpy as np
import pytest

from deburr_lab import plan as P
from deburr_lab.errors import PlanError


def _scan(rng, n=5):
    """Profiles of a flat face z = 2 (x < 0) and a circular bump (x >= 0, centre (5, -6),
    r = 10, its top at z = 4); profile 3 carries a planted 0.4 mm burr on the flat face."""
    from deburr_lab.io.scan import Scan

    x = np.tile(np.arange(-10.0, 10.0, 0.05), (n, 1))
    arc = -6.0 + np.sqrt(np.clip(100.0 - (x - 5.0) ** 2, 0, None))
    z = np.where(x < 0, 2.0, arc) + rng.normal(0, 0.005, x.shape)
    bump = (x[3] > -6.0) & (x[3] < -5.2)
    z[3, bump] += 0.4
    return Scan(x=x, z=z, valid=np.ones_like(x, bool), y=np.arange(n) * 1.0, ids=np.arange(n),
                counts=np.full(n, x.shape[1]), source="synthetic", meta={})


def _plan():
    return P.RegionPlan(regions=(P.Region("flat", -10.0, -0.5, model="line"),
                                 P.Region("arc", 0.5, 10.0, model="poly2")), name="two")


@pytest.fixture
def explorer(rng):
    from deburr_lab.viz.explorer import ScanExplorer

    return ScanExplorer(_scan(rng), _plan(), rng=0, figsize=(6, 4), dpi=50)


def test_widgets_and_initial_fit(explorer):
    for key in ("profile", "region", "x_range", "model", "threshold", "eps", "tool_radius",
                "split", "remove", "save", "stats", "figure"):
        assert key in explorer.widgets
    assert explorer.result.to_json_dict()["regions"][0]["model"] == "line"
    assert explorer.widgets["figure"].value[:8] == b"\x89PNG\r\n\x1a\n"
    assert "<th title='R² of the fit'>R²</th>" in explorer.widgets["stats"].value
    assert [s["name"] for s in explorer.stats] == ["flat", "arc"]


def test_profile_slider_changes_the_profile(explorer):
    before = explorer.state["updates"]
    assert explorer.result.burr_segments == []
    explorer.widgets["profile"].value = 3
    assert explorer.state["profile"] == 3 and explorer.state["updates"] == before + 1
    # Profile 3 is the one with the planted burr, on the flat region.
    segs = explorer.result.burr_segments
    assert [s["region"] for s in segs] == ["flat"]
    assert segs[0]["height_mm"] == pytest.approx(0.4, abs=0.05)


def test_model_selector_changes_the_fit(explorer):
    explorer.widgets["region"].value = "arc"
    assert explorer.widgets["model"].value == "poly2"
    poly2 = explorer.stats[1]
    explorer.widgets["model"].value = "circle"
    assert explorer.plan.region("arc").model == "circle"
    circle = explorer.stats[1]
    assert circle["model"] == "circle"
    # The planted arc is a circle of r = 10 around (5, -6): the circle fits it exactly, the
    # parabola only approximately.
    params = explorer.result.to_json_dict()["params"]
    assert params["arc.r"] == pytest.approx(10.0, abs=0.05)
    assert params["arc.xc"] == pytest.approx(5.0, abs=0.05)
    assert circle["std_mm"] < poly2["std_mm"]
    assert circle["r2"] > 0.999
    # The other region is untouched.
    assert explorer.plan.region("flat").model == "line"


def test_sliders_edit_the_plan(explorer):
    explorer.widgets["eps"].value = 0.25
    assert explorer.plan.region("flat").eps == 0.25
    assert explorer.result.regions[0].summary["eps_mm"] == pytest.approx(0.25)
    explorer.widgets["threshold"].value = 0.05
    assert explorer.plan.region("flat").threshold == pytest.approx(0.05)
    explorer.widgets["eps"].value = 0.0
    assert explorer.plan.region("flat").eps == "auto"
    explorer.widgets["x_range"].value = (-8.0, -1.0)
    assert explorer.plan.x_range("flat") == (-8.0, -1.0)
    x = explorer.scan.profile(0).x
    assert explorer.result.regions[0].summary["n_points"] == np.sum((x >= -8.0) & (x < -1.0))


def test_overlapping_boundary_is_refused_with_a_message(explorer):
    explorer.widgets["x_range"].value = (-10.0, 3.0)   # would overlap "arc" at 0.5
    assert explorer.plan.x_range("flat") == (-10.0, -0.5)
    assert "overlap" in explorer.widgets["message"].value
    assert explorer.widgets["x_range"].value == pytest.approx((-10.0, -0.5))


def test_split_and_remove_regions(explorer):
    explorer.split_region(at=-5.0)
    assert explorer.plan.names == ("flat", "flat_2", "arc")
    assert explorer.plan.x_range("flat_2") == (-5.0, -0.5)
    assert len(explorer.result.regions) == 3
    explorer.remove_region("flat_2")
    assert explorer.plan.names == ("flat", "arc")
    with pytest.raises(PlanError):
        explorer.split_region(at=5.0)


def test_save_plan_round_trips(explorer, tmp_path):
    explorer.widgets["region"].value = "arc"
    explorer.widgets["model"].value = "circle"
    explorer.widgets["plan_path"].value = str(tmp_path / "edited.yaml")
    explorer.widgets["save"].click()
    assert "saved" in explorer.widgets["message"].value
    assert P.load_plan(tmp_path / "edited.yaml") == explorer.plan
    assert P.load_plan(tmp_path / "edited.yaml").region("arc").model == "circle"


def test_default_plan_covers_the_scan(rng):
    from deburr_lab.viz.explorer import ScanExplorer

    ex = ScanExplorer(_scan(rng, n=4), figsize=(4, 3), dpi=40)
    assert ex.plan.names == ("region1",)
    assert ex.result.regions[0].summary["n_points"] == 400


def test_3d_view_renders_off_screen(explorer):
    png = explorer.show_3d(window_size=(300, 200))
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert explorer.widgets["image3d"].value == png


def test_scan_cloud_carries_burr_height(rng):
    from deburr_lab.viz.explorer import scan_cloud

    scan = _scan(rng)
    result = P.fit_scan_with_plan(scan, _plan(), rng=0, progress=False)
    cloud = scan_cloud(scan, result)
    assert cloud.n_points == scan.valid.sum()
    height = cloud.point_data["burr_height"]
    # Only the planted burr on profile 3 is high; its crest is 0.4 mm.
    assert height.max() == pytest.approx(0.4, abs=0.05)
    high = cloud.points[height > 0.1]
    assert np.all(high[:, 1] == 3.0) and np.all((high[:, 0] > -6.0) & (high[:, 0] < -5.2))


def test_residual_criteria_flag_the_wrong_model(rng):
    """A line through the circular arc leaves a bowed residual plot (paper, Fig. 3c: unsuitable
    model); the circle's residuals are random."""
    from deburr_lab.viz.explorer import ScanExplorer

    ex = ScanExplorer(_scan(rng), _plan(), rng=0, figsize=(4, 3), dpi=40)
    ex.widgets["region"].value = "arc"
    ex.widgets["model"].value = "circle"
    assert ex.stats[1]["residuals_ok"] is True
    ex.widgets["model"].value = "line"
    assert ex.stats[1]["residuals_ok"] is False and ex.stats[1]["residual_reasons"]
    import html

    assert html.escape(ex.stats[1]["residual_reasons"][0]) in ex.widgets["stats"].value


def test_changing_the_model_keeps_a_range_wider_than_the_scan(rng):
    from deburr_lab.viz.explorer import ScanExplorer

    wide = P.RegionPlan(regions=(P.Region("all", -50.0, 50.0, model="line"),))
    ex = ScanExplorer(_scan(rng), wide, rng=0, figsize=(4, 3), dpi=40)
    assert ex.widgets["x_range"].value[0] > -50.0          # the slider shows the scan's extent
    ex.widgets["model"].value = "poly2"
    assert ex.plan.x_range("all") == (-50.0, 50.0)


def test_explorer_opens_scan_and_plan_files(rng, tmp_path):
    from deburr_lab.io.npz import write_scan_npz
    from deburr_lab.viz.explorer import ScanExplorer

    write_scan_npz(_scan(rng), tmp_path / "s.npz")
    P.save_plan(_plan(), tmp_path / "p.json")
    ex = ScanExplorer(tmp_path / "s.npz", tmp_path / "p.json", figsize=(4, 3), dpi=40)
    assert ex.plan == _plan() and len(ex.scan) == 5
    ex.widgets["profile"].value = 3
    assert [s["region"] for s in ex.result.burr_segments] == ["flat"]


def _row(**kw):
    row = {"name": "r", "model": "line", "r2": 0.999, "eps_mm": 0.012, "iterations": 20,
           "n_valid": 400, "n_inliers": 390, "mean_mm": 0.0, "std_mm": 0.004,
           "max_abs_mm": 0.011, "n_burr_points": 0, "n_burrs": 0, "max_height_mm": None,
           "pvalue": 0.5, "error": None, "runs_pvalue": 0.4, "durbin_watson": 1.98,
           "structure_pvalue": 0.3, "residuals_ok": True, "residual_reasons": []}
    row.update(kw)
    return row


@pytest.mark.parametrize("changes, word, words_in_reason", [
    ({}, "pass", "random"),
    ({"runs_pvalue": 1e-9}, "warn", "runs test p < 1e-6"),
    ({"n_inliers": 150}, "warn", "150 of 400"),
    ({"residuals_ok": None, "residual_reasons": None}, "warn", "fewer than 12"),
    ({"residuals_ok": False, "residual_reasons": ["runs: 0.13 of the expected sign changes"]},
     "fail", "runs: 0.13"),
    ({"error": "too few points"}, "fail", "not fitted: too few points"),
])
def test_verdict_is_pass_warn_or_fail_with_a_reason(changes, word, words_in_reason):
    from deburr_lab.viz.explorer import verdict

    got, reason = verdict(_row(**changes))
    assert got == word and words_in_reason in reason


def test_stats_table_reads_at_a_glance():
    """One-line headers, lengths in µm below 1 mm, tiny p-values as < 1e-6, the verdict's reason
    on hover (title) and, for a warn or fail, listed below the table."""
    import re

    from deburr_lab.viz.explorer import _stats_html

    page = _stats_html([_row(pvalue=4.53e-19, max_height_mm=0.4213),
                        _row(name="bad", residuals_ok=False,
                             residual_reasons=["runs: 0.13 of the expected sign changes"])])
    headers = re.findall(r"<th[^>]*>(.*?)</th>", page)
    assert all("<br" not in h and len(h) <= 8 for h in headers), headers
    assert "< 1e-6" in page and "e-19" not in page
    assert "12 µm" in page and "421 µm" in page and "4.0 µm" in page
    assert ">pass</td>" in page and ">⚠ fail</td>" in page
    assert headers[headers.index("R²") + 1] == "verdict"      # next to the R² it qualifies
    assert "title='residual plot: runs: 0.13" in page
    assert "<li><b>bad</b>: residual plot: runs: 0.13" in page


def test_3d_view_colours_burrs_with_the_house_burr_map(rng):
    """The explorer's 3D view uses the same burr-height map as the report's burr map
    (viz.style.burr_cmap): its coloured pixels are colours of that map."""
    from deburr_lab.viz.explorer import render_scan3d
    from deburr_lab.viz.style import burr_cmap

    scan = _scan(rng)
    result = P.fit_scan_with_plan(scan, _plan(), rng=0, progress=False)
    plotter = render_scan3d(scan, result, window_size=(400, 300), point_size=6.0)
    plotter.remove_scalar_bar()
    image = plotter.screenshot(return_img=True)[..., :3].astype(float)
    plotter.close()
    lut = burr_cmap()(np.linspace(0, 1, 256))[:, :3] * 255
    # not the white background nor the light-grey scan points (the tallest burr is near black)
    plain = (np.linalg.norm(image - 255.0, axis=-1) < 40) | \
        (np.linalg.norm(image - 211.0, axis=-1) < 40)
    coloured = image[~plain]
    assert len(coloured) > 20
    nearest = np.min(np.linalg.norm(coloured[:, None, :] - lut[None], axis=-1), axis=1)
    assert np.median(nearest) < 30
