"""Model selection: R^2, residual tests against reference implementations, lowest adequate order
on seeded profiles with a planted model, invariance, segments, bad input."""
import json
import math

import numpy as np
import pytest

from deburr_lab import models as M
from deburr_lab import selection as S
from deburr_lab.errors import DataError
from deburr_lab.selection.select import TABLE_COLUMNS

X0, Z0 = 700.0, 50.0


def _profile(family, seed, **kw):
    from deburr_lab.sim.synthetic import make_profile

    return make_profile(family, rng=seed, x_offset=X0, z_offset=Z0, **kw)


def _expected(family):
    return "line" if family in ("line", "poly1") else family


# --- statistics with known answers ------------------------------------------------------------
def test_r_squared_known_values():
    # y = 1, 2, 3 (SS_tot = 2), residuals 0.1, -0.1, 0 (SS_res = 0.02): R^2 = 1 - 0.01 = 0.99
    assert S.r_squared([0.1, -0.1, 0.0], [1.0, 2.0, 3.0]) == pytest.approx(0.99)
    assert S.r_squared([0.0, 0.0], [1.0, 2.0]) == 1.0
    assert math.isnan(S.r_squared([0.0, 0.0], [5.0, 5.0]))
    # adjusted: 1 - (1 - 0.99) * (n - 1) / (n - k) with n = 10, k = 3 -> 1 - 0.01 * 9 / 7
    assert S.adjusted_r_squared(0.99, 10, 3) == pytest.approx(1 - 0.09 / 7)
    assert math.isnan(S.adjusted_r_squared(0.99, 3, 3))
    with pytest.raises(DataError):
        S.r_squared([0.0, 1.0], [1.0])


def test_flat_face_r_squared_is_near_zero_for_the_right_line():
    """The paper's rule breaks on a flat face: SS_tot is only noise."""
    prof = _profile("line", 0, params={"phi": math.pi / 2, "rho": Z0})
    line = M.Line.from_estimate(prof.points)
    r2 = S.r_squared(line.residuals(prof.points), prof.points[:, 1])
    assert abs(r2) < 0.01
    assert S.select_model(prof.points, rule="paper",
                          candidates=("line", "poly2", "circle")).accepted is False
    sel = S.select_model(prof.points)
    assert sel.accepted and sel.name == "line"


def test_information_criteria_known_values():
    e = np.array([1.0, -1.0, 1.0, -1.0])        # SS/n = 1: ln 1 = 0
    aic, bic = S.information_criteria(e, 2)
    assert aic == pytest.approx(4.0) and bic == pytest.approx(2 * math.log(4))


def test_runs_ljung_box_durbin_watson_match_statsmodels():
    from statsmodels.sandbox.stats.runs import runstest_1samp
    from statsmodels.stats.diagnostic import acorr_ljungbox
    from statsmodels.stats.stattools import durbin_watson

    e = np.random.default_rng(1).normal(size=500)
    z, p, ratio = S.runs_test(e)
    z_ref, p_ref = runstest_1samp(e, cutoff=0, correction=False)
    assert (z, p) == pytest.approx((z_ref, p_ref), rel=1e-12)
    q, p, acf = S.ljung_box(e, lags=10)
    ref = acorr_ljungbox(e, lags=[10])
    assert q == pytest.approx(float(ref["lb_stat"].iloc[0]), rel=1e-12)
    assert p == pytest.approx(float(ref["lb_pvalue"].iloc[0]), rel=1e-10)
    assert S.durbin_watson(e) == pytest.approx(durbin_watson(e), rel=1e-12)


def test_runs_test_counts_runs():
    # + + - - + : 3 runs; n1 = 3, n2 = 2: expected 2*3*2/5 + 1 = 3.4
    z, p, ratio = S.runs_test([1.0, 2.0, -1.0, -3.0, 4.0])
    assert ratio == pytest.approx(3 / 3.4)
    assert all(math.isnan(v) for v in S.runs_test([1.0, 2.0, 3.0]))


def test_estimate_noise_recovers_sigma_and_is_invariant():
    rng = np.random.default_rng(3)
    x = np.linspace(X0 - 16, X0 + 16, 3200)
    pts = np.column_stack([x, Z0 + 0.1 * (x - X0) + rng.normal(0, 0.005, x.size)])
    # slope 0.1: orthogonal noise = 5 um * cos(atan 0.1) = 4.975 um; the robust estimate on 3,200
    # points scatters by ~2 %
    assert S.estimate_noise(pts) == pytest.approx(0.005 / math.hypot(1, 0.1), rel=0.06)
    c, s = math.cos(0.7), math.sin(0.7)
    moved = (pts - [X0, Z0]) @ np.array([[c, -s], [s, c]]).T + [3.0, -9.0]
    assert S.estimate_noise(moved) == pytest.approx(S.estimate_noise(pts), rel=1e-9)
    # model-free: a circular arc with the same noise gives the same estimate
    arc = _profile("circle", 1)
    assert S.estimate_noise(arc.points) == pytest.approx(0.005, rel=0.2)


# --- residual tests -------------------------------------------------------------------------------
def _white(n=3200, seed=0, sigma=0.005):
    return np.random.default_rng(seed).normal(0, sigma, n)


def test_white_residuals_pass():
    for seed in range(10):
        t = S.residual_tests(_white(seed=seed), noise=0.005)
        assert t.passed, t
        assert 0.9 < t.runs_ratio < 1.1 and 1.8 < t.durbin_watson < 2.2
    assert "passed=True" in repr(t)
    json.dumps(t.to_dict())


@pytest.mark.parametrize("kind, words", [
    ("offset", "mean"),
    ("trend", "predictable structure"),
    ("heteroscedastic", "uneven spread"),
    ("ar1", "Durbin-Watson"),
    ("outliers", "unbounded"),
])
def test_structured_residuals_fail(kind, words):
    n = 3200
    e = _white(n, seed=5)
    s = np.linspace(-1, 1, n)
    if kind == "offset":
        e = e + 0.004                                # 0.8 noise off 0
    elif kind == "trend":
        e = e + 0.01 * (s ** 2 - 1 / 3)             # U-shape, 0.6 noise rms
    elif kind == "heteroscedastic":
        e = e * np.linspace(0.5, 2.0, n)             # spread grows 4x along the profile
    elif kind == "ar1":
        rng = np.random.default_rng(6)
        e = np.zeros(n)
        for i in range(1, n):                        # AR(1), phi = 0.8: DW ~ 0.4
            e[i] = 0.8 * e[i - 1] + rng.normal(0, 0.003)
    elif kind == "outliers":
        e[::20] += 0.05                              # 5 % gross outliers
    t = S.residual_tests(e, positions=s, noise=0.005)
    assert not t.passed
    assert any(words in r for r in t.reasons), t.reasons


def test_residual_tests_bad_input():
    with pytest.raises(DataError, match="N >= 12"):
        S.residual_tests([0.1, 0.2])
    with pytest.raises(DataError, match="NaN"):
        S.residual_tests(np.r_[_white(20), np.nan])


# --- selection ---------------------------------------------------------------------------------
FAMILIES = ("line", "poly2", "poly3", "poly4", "poly5", "poly6", "circle", "ellipse")


@pytest.mark.parametrize("family", FAMILIES)
def test_selector_picks_planted_family(family):
    for seed in (100, 101):
        prof = _profile(family, seed)
        sel = S.select_model(prof.points)
        assert sel.accepted and sel.name == _expected(family), sel.format_table()


def test_selector_picks_corner_when_asked():
    prof = _profile("corner", 3)
    sel = S.select_model(prof.points, candidates=("line", "poly2", "circle", "corner"))
    assert sel.name == "corner" and sel.accepted
    assert math.hypot(sel.model.xc - prof.params["xc"], sel.model.zc - prof.params["zc"]) < 0.01


def test_too_low_an_order_fails_and_table_is_complete():
    prof = _profile("poly4", 7)
    sel = S.select_model(prof.points, exhaustive=True)
    rows = {r["name"]: r for r in sel.table}
    assert [r["name"] for r in sel.table] == list(M.ORDER)
    for r in sel.table:
        assert set(TABLE_COLUMNS) <= set(r)
    for low in ("line", "poly2", "circle", "poly3"):
        assert not rows[low]["accepted"] and "predictable structure" in rows[low]["reason"]
    assert rows["poly4"]["accepted"] and rows["poly4"]["reason"] == ""
    assert "lower" in rows["poly6"]["reason"]
    assert rows["poly4"]["noise_ratio"] == pytest.approx(1.0, abs=0.15)
    text = sel.format_table()
    assert "poly4" in text and "yes" in text
    json.dumps(sel.to_dict())
    assert "poly4" in repr(sel)


@pytest.mark.parametrize("family", ["line", "poly3", "circle", "ellipse"])
def test_noise_free_points_select_the_exact_model(family):
    """CAD sections have no noise: the exact model wins, judged against round-off."""
    prof = _profile(family, 21, noise=0.0)
    sel = S.select_model(prof.points)
    assert sel.accepted and sel.name == _expected(family), sel.format_table()


def test_selection_stops_early_by_default():
    sel = S.select_model(_profile("circle", 2).points)
    rows = {r["name"]: r for r in sel.table}
    assert sel.name == "circle"
    assert rows["superellipse"]["reason"].startswith("not tried")
    assert math.isnan(rows["superellipse"]["r2"])


def test_no_adequate_candidate_returns_lowest_bic_unaccepted():
    prof = _profile("poly6", 8)
    sel = S.select_model(prof.points, candidates=("line", "poly2", "poly3"))
    assert not sel.accepted and sel.name == "poly3"
    assert all(not r["accepted"] for r in sel.table)


@pytest.mark.parametrize("family", ["line", "circle", "ellipse"])
def test_selection_is_invariant_under_rotation_and_translation(family):
    prof = _profile(family, 12)
    angle = 0.3
    c, s = math.cos(angle), math.sin(angle)
    moved = (prof.points - [X0, Z0]) @ np.array([[c, -s], [s, c]]).T + [-650.0, 120.0]
    # polynomials are z = f(x): only translation keeps them; the rest are geometric
    cands = ("line", "circle", "ellipse")
    a = S.select_model(prof.points, candidates=cands)
    b = S.select_model(moved, candidates=cands)
    assert a.name == b.name == _expected(family)
    # every candidate up to the accepted one (a circle fitted to a straight line is ill-posed:
    # its huge radius is not reproducible to 1e-5, and it is rightly rejected either way)
    for ra, rb in zip(a.table, b.table):
        for k in ("rms", "noise_ratio", "durbin_watson", "structure_ratio", "runs_ratio"):
            assert ra[k] == pytest.approx(rb[k], rel=1e-5, abs=1e-9, nan_ok=True), (ra["name"], k)
        if ra["accepted"]:
            break


def test_polynomial_selection_is_translation_invariant():
    prof = _profile("poly5", 13)
    a = S.select_model(prof.points)
    b = S.select_model(prof.points - [X0, Z0])
    assert a.name == b.name == "poly5"
    for ra, rb in zip(a.table, b.table):
        assert ra["noise_ratio"] == pytest.approx(rb["noise_ratio"], rel=1e-6, nan_ok=True)


def test_select_model_bad_input():
    with pytest.raises(DataError, match="at least 12"):
        S.select_model(np.zeros((5, 2)))
    with pytest.raises(DataError, match="NaN"):
        S.select_model(np.full((20, 2), np.nan))
    pts = _profile("line", 1).points
    with pytest.raises(DataError, match="rule"):
        S.select_model(pts, rule="bic")
    with pytest.raises(ValueError, match="unknown curve model"):
        S.select_model(pts, candidates=("line", "spline"))
    with pytest.raises(DataError, match="noise"):
        S.select_model(pts, noise=-1.0)


@pytest.mark.slow
def test_selector_accuracy_on_200_seeded_profiles():
    """At least 95 % of 200 seeded profiles (25 per family, random parameters) get the planted
    family and order. The superellipse is left out: seen from above, its top arc is often a
    polynomial within the noise, and the lowest adequate order then rightly wins."""
    hits, misses = 0, []
    for family in FAMILIES:
        for seed in range(25):
            prof = _profile(family, 1000 + seed)
            sel = S.select_model(prof.points)
            if sel.accepted and sel.name == _expected(family):
                hits += 1
            else:
                misses.append((family, seed, sel.name))
    assert hits >= 190, misses


# --- segments ------------------------------------------------------------------------------------
def test_split_segments_curvature_finds_corner_vertex():
    prof = _profile("corner", 4)
    segs = S.split_segments(prof.points)
    assert len(segs) == 2 and segs[0][0] == 0 and segs[-1][1] == len(prof.points)
    vertex_index = int(np.argmin(np.abs(prof.points[:, 0] - prof.params["xc"])))
    assert abs(segs[0][1] - vertex_index) <= 3
    assert S.split_segments(_profile("circle", 4).points) == [(0, 3200)]


def test_split_segments_sequential_finds_tangent_join():
    """Line into a tangent arc: no kink for the curvature method, the fit notices."""
    rng = np.random.default_rng(8)
    x = np.linspace(0.0, 16.0, 1600)              # the arc turns 37 deg, smoothly
    r = 10.0
    z = np.where(x < 10.0, 0.0, -(r - np.sqrt(np.maximum(r * r - (x - 10.0) ** 2, 0.0))))
    pts = np.column_stack([x + X0, z + Z0 + rng.normal(0, 0.005, x.size)])
    assert len(S.split_segments(pts)) == 1
    segs = S.split_segments(pts, method="sequential", noise=0.005)
    assert segs[0][0] == 0 and segs[-1][1] == len(pts)
    join = segs[0][1]
    # the arc leaves the line by < 1 noise within ~0.3 mm of the join (sagitta d^2 / 2r)
    assert abs(x[join] - 10.0) < 1.0, segs
    for a, b in segs:
        sel = S.select_model(pts[a:b], candidates=("line", "circle"), noise=0.005)
        assert sel.accepted


def test_split_segments_breaks_at_gaps():
    prof = _profile("line", 2)
    pts = np.delete(prof.points, np.s_[1000:1100], axis=0)     # a 1 mm shadow
    assert S.split_segments(pts) == [(0, 1000), (1000, 3100)]
    assert S.split_segments(pts, max_gap=None) == [(0, 3100)]


def test_split_segments_bad_input():
    with pytest.raises(DataError, match="method"):
        S.split_segments(np.zeros((100, 2)) + np.arange(100)[:, None], method="spline")
    assert S.split_segments(_profile("line", 0).points[:30]) == [(0, 30)]


# --- real SICK profiles -------------------------------------------------------------------------
def _real_window(name, row, lo_hi):
    from deburr_lab.io.sick import load_sick

    pts = load_sick(name).profile(row).points
    return pts[(pts[:, 0] > lo_hi[0]) & (pts[:, 0] < lo_hi[1])]


def test_real_groove_bottom_is_a_line_and_block_top_is_not():
    from deburr_lab.figures.fig_selection import REAL

    for row in (100, 275, 450):
        bottom = _real_window("StripGroove", row, REAL["groove_bottom"])
        sel = S.select_model(bottom)
        assert sel.accepted and sel.name == "line", sel.format_table()
        # the real sensor's noise (z quantised in 4.5 um steps) is 10-30 um
        assert 0.005 < sel.noise < 0.04
        top = _real_window("StripGroove", row, REAL["groove_top"])
        rows = {r["name"]: r for r in S.select_model(top, exhaustive=True,
                                                      candidates=("line", "poly2")).table}
        assert not rows["line"]["accepted"] and "structure" in rows["line"]["reason"]


def test_real_cylinder_arc_rejects_line_and_accepts_a_smooth_model():
    from deburr_lab.figures.fig_selection import ARC_CANDIDATES, REAL

    arc = _real_window("AnalyzeHeightMap", REAL["cylinder_row"], REAL["arc"])
    sel = S.select_model(arc, candidates=ARC_CANDIDATES, exhaustive=True)
    rows = {r["name"]: r for r in sel.table}
    assert rows["line"]["noise_ratio"] > 20 and not rows["line"]["accepted"]
    assert sel.accepted and sel.name in ("circle", "poly4", "ellipse", "poly5", "poly6")


def test_fig03_is_written_and_byte_stable(tmp_path):
    from deburr_lab.figures import fig_selection

    first = fig_selection.fig03_residuals(out=tmp_path / "a", n_points=300)
    second = fig_selection.fig03_residuals(out=tmp_path / "b", n_points=300)
    assert [p.name for p in first] == ["fig03_residuals.png"]
    assert first[0].read_bytes() == second[0].read_bytes()
    # (the robust residual limits draw strays as markers at the plot's edge: ~320 kB since)
    assert 10_000 < first[0].stat().st_size < 450_000


def test_plotting_helpers_return_what_they_drew():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from deburr_lab.viz import plotting

    prof = _profile("circle", 5)
    sel = S.select_model(prof.points, candidates=("line", "circle"), exhaustive=True)
    fig, axes = plt.subplots(1, 3)
    dots = plotting.plot_profile(prof.points, ax=axes[0])
    line = plotting.plot_fit(sel.model, ax=axes[0])
    out = plotting.plot_residuals(prof.points, sel.model, ax=axes[1], noise=sel.noise)
    table = plotting.plot_selection_table(sel, ax=axes[2])
    assert dots.get_offsets().shape == (len(prof.points), 2)
    assert line.get_xdata().size == 400 and line.get_label() == "circle"
    assert np.allclose(out["residuals"], sel.model.residuals(prof.points))
    assert out["band"] is not None
    assert [table[i, 0].get_text().get_text() for i in (1, 2)] == ["line", "circle"]
    plt.close(fig)
