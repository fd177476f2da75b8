"""Degenerate closed curves (issue 13 req. 4): the degeneracy test of circle, ellipse and
superellipse, and its use in RANSAC and in model selection."""
import math

import numpy as np
import pytest

from deburr_lab import fit as R
from deburr_lab import models as M
from deburr_lab import selection as S


def _flat_face(rng, n=2000, noise=0.005, below=True):
    """A near-flat face over 40 mm (a 0.02 mm sag), and - when ``below`` - multipath clutter up
    to 10 mm under it past both ends, where a sliver ellipse along the face ends."""
    x = np.linspace(-20.0, 20.0, n)
    z = -0.02 * (x / 20.0) ** 2 + rng.normal(0.0, noise, n)
    pts = np.column_stack((x, z))
    if below:
        xc = np.concatenate([rng.uniform(-26, -21, 150), rng.uniform(21, 26, 150)])
        clutter = np.column_stack((xc, -rng.uniform(2.0, 10.0, xc.size)))
        pts = np.concatenate([pts, clutter])
    return pts[np.argsort(pts[:, 0], kind="stable")]


@pytest.mark.parametrize("model, why", [
    (M.Ellipse(0.0, 0.0, 24.0, 0.07, 0.0), "axis ratio 343 > 100"),
    (M.Superellipse(0.0, 0.0, 24.0, 0.07, 0.0, 3.0), "axis ratio 343 > 100"),
    (M.Circle(0.0, -50000.0, 50000.0), "semi-axis 5e+04 mm > 1000 x"),
    (M.Circle(0.0, -8.0, 8.0), "does not span the points"),
    (M.Ellipse(0.0, 0.0, 8.0, 4.0, math.pi / 2), "does not span the points"),
])
def test_degenerate_curves_say_why(model, why):
    pts = np.column_stack((np.linspace(-20, 20, 401), np.zeros(401)))
    assert why in model.degeneracy(pts)


def test_sound_curves_are_not_degenerate():
    pts = np.column_stack((np.linspace(-9.0, 9.0, 181), np.zeros(181)))
    for model in (M.Circle(0.0, -5.0, 10.0), M.Ellipse(0.0, -3.0, 10.0, 4.0, 0.0),
                  M.Superellipse(0.0, -3.0, 10.0, 4.0, 0.1, 4.0)):
        assert model.degeneracy(pts) is None
    # The x-extent of a rotated ellipse: hypot(a cos(theta), b sin(theta)) around xc
    # (10.0 and 4.0 at theta = 0 and pi / 2).
    assert np.allclose(M.Ellipse(1.0, 0.0, 10.0, 4.0, 0.0)._x_extent(), (-9.0, 11.0))
    assert np.allclose(M.Ellipse(1.0, 0.0, 10.0, 4.0, math.pi / 2)._x_extent(), (-3.0, 5.0))
    # A superellipse's sampled extent: its axis-aligned p = 4 curve reaches +-a exactly.
    lo, hi = M.Superellipse(0.0, 0.0, 10.0, 4.0, 0.0, 4.0)._x_extent()
    assert abs(lo + 10.0) < 1e-9 and abs(hi - 10.0) < 1e-9


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_ransac_never_returns_a_sliver_ellipse_on_a_flat_face(seed, monkeypatch):
    # Without the test, RANSAC's best ellipse on these faces is a sliver along them (a ~ 50-90
    # mm, b ~ 6 um: axis ratios of 8,000-15,000; measured); with it, the degenerate
    # hypotheses and refits are skipped and what comes back is a sound curve (or a failure).
    pts = _flat_face(np.random.default_rng(seed))
    fit = R.ransac(pts, "ellipse", threshold=0.015, rng=1)
    assert not fit or fit.model.degeneracy(pts) is None
    monkeypatch.setattr(M.Ellipse, "degeneracy", lambda self, points: None)
    old = R.ransac(pts, "ellipse", threshold=0.015, rng=1)
    monkeypatch.undo()
    assert old and "axis ratio" in old.model.degeneracy(pts)


def test_a_circle_that_does_not_span_the_profile_is_rejected(rng):
    # A round bump 4 mm wide on a 40 mm flat face: circles through the bump leave most of the
    # profile beside them; the compiled loop skips such hypotheses, and a fit that ends with
    # one fails with the reason.
    x = np.linspace(-20.0, 20.0, 3200)
    z = np.where(np.abs(x) < 2.0, np.sqrt(np.maximum(4.0 - x * x, 0.0)), 0.0)
    pts = np.column_stack((x, z + rng.normal(0, 0.003, x.size)))
    fit = R.ransac(pts, "circle", threshold=0.01, rng=0)
    assert not fit or fit.model.degeneracy(pts) is None
    if not fit:
        assert "degenerate" in fit.reason or "inliers" in fit.reason
    # The same hypotheses without the test: the bump's own circle wins, and it is degenerate.
    plain = R.ransac(pts[np.abs(pts[:, 0]) < 2.5], "circle", threshold=0.01, rng=0)
    assert plain and "does not span" in plain.model.degeneracy(pts)
    # A circle that spans its profile is fitted as before.
    t = np.linspace(0.3, math.pi - 0.3, 2000)
    arc = np.column_stack((10 * np.cos(t), 10 * np.sin(t) + rng.normal(0, 0.003, t.size)))
    good = R.ransac(arc, "circle", threshold=0.01, rng=0)
    assert good and abs(good.model.r - 10.0) < 0.01


def test_selection_rejects_degenerate_candidates(rng):
    pts = _flat_face(rng, below=False)
    sel = S.select_model(pts, candidates=("ellipse", "poly2"), exhaustive=True)
    rows = {r["name"]: r for r in sel.table}
    if rows["ellipse"]["reason"].startswith("degenerate"):
        assert not rows["ellipse"]["accepted"]
    assert sel.name in ("poly2", "ellipse")
    if sel.name == "ellipse":
        assert sel.model.degeneracy(pts) is None
