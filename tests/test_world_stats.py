"""The statistical suite on both generators (issue 13 req. 7): deburr_lab.sim.synthetic and the
independent tests.world, the same checks on each.

- burr recall and precision on planted burrs;
- false burr segments (> 0.05 mm wide) on clean profiles, one by one and in a scan whose noise
  changes from profile to profile (through the command line, ``--eps auto``);
- the corner's vertex against the truth, against scikit-image's sequential fit;
- the automatic epsilon against the true sigma.

Small seeded sizes here; the 200+ profile versions are marked ``slow``. Where today's code misses
an issue-13 target on a generator, the case is a strict xfail whose reason carries the measured
numbers (so it fails once the detector is fixed, and the mark must go). Counting rules:
``tests/world/scoring.py``; runs: ``tests/world/measure.py``.
"""
import functools

import numpy as np
import pytest

from tests.world import measure as M
from tests.world.scoring import score_burrs, truth_of

SEED = 1313
MODELS = ("line", "poly4", "circle", "corner")
RECALL_MIN = 0.9         # README: F1 = 1.0 on the project's own generator; 0.9 leaves room
PRECISION_MIN = 0.9
FALSE_SHARE_MAX = 0.01   # issue 13 req. 1: false segments on <= 1 % of clean profiles
EPS_OVER_SIGMA = (2.4, 3.6)  # eps = 3 sigma (burrs.EPS_K) up to the MAD's and the model's error
VERTEX_SIGMAS = 3.0      # issue 13 req. 2


@functools.lru_cache(maxsize=None)
def _planted(gen, model, n):
    profiles = [M.profile_of(gen, model, [SEED, k], burrs=2) for k in range(n)]
    return M.burr_counts(profiles, model)


@functools.lru_cache(maxsize=None)
def _clean(gen, model, n):
    profiles = [M.profile_of(gen, model, [SEED, 1, k], clean=True) for k in range(n)]
    return M.burr_counts(profiles, model)


def _xfail(reason):
    return pytest.mark.xfail(strict=True, reason=f"issue 13: {reason}")


def _cases(failing):
    """pytest params over (generator, model); ``failing`` maps a case to its xfail reason."""
    return [pytest.param(g, m, marks=[_xfail(failing[g, m])] if (g, m) in failing else [],
                         id=f"{g}-{m}") for g in M.GENERATORS for m in MODELS]


# ---------------------------------------------------------------- planted burrs
RECALL_FAILS = {}
# measured on today's code (seed 1313, 8 profiles x 2 burrs): true segments / detected
PRECISION_FAILS = {
    ("world", "line"): "precision 27/38 on the world (shiny bands: epsilon from the pooled MAD)",
    ("world", "poly4"): "precision 23/71 on the world (shiny bands, slope noise)",
    ("world", "circle"): "precision 25/50 on the world (shiny bands, slope noise)",
    ("world", "corner"): "precision 22/85 on the world (one epsilon for two faces)",
}


@pytest.mark.parametrize("gen, model", _cases(RECALL_FAILS))
def test_recall_on_planted_burrs(gen, model):
    c = _planted(gen, model, 8)
    assert c["groups"] >= 8
    assert c["found"] / c["groups"] >= RECALL_MIN, c


@pytest.mark.parametrize("gen, model", _cases(PRECISION_FAILS))
def test_precision_on_planted_burrs(gen, model):
    c = _planted(gen, model, 8)
    assert c["detected"] > 0
    assert c["true_pos"] / c["detected"] >= PRECISION_MIN, c


# ---------------------------------------------------------------- clean profiles
# measured on today's code (seed 1313, 10 clean profiles): profiles with a false segment
CLEAN_FAILS = {
    ("world", "line"): "5 of 10 clean world profiles get false segments (23 in all)",
    ("world", "poly4"): "8 of 10 clean world profiles get false segments (28 in all)",
    ("world", "circle"): "8 of 10 clean world profiles get false segments (60 in all)",
    ("world", "corner"): "6 of 10 clean world profiles get false segments (30 in all)",
}


@pytest.mark.parametrize("gen, model", _cases(CLEAN_FAILS))
def test_clean_profiles_get_no_false_burr(gen, model):
    c = _clean(gen, model, 10)
    assert c["profiles_with_false"] <= FALSE_SHARE_MAX * c["profiles"], c


EPS_FAILS = {
    ("synthetic", "corner"): "corner epsilon is 1.9-2.3 true sigmas on 10 clean synthetic "
                             "corners (the MAD of threshold-truncated face inliers)",
}


@pytest.mark.parametrize("gen, model", _cases(EPS_FAILS))
def test_epsilon_is_three_true_sigmas(gen, model):
    c = _clean(gen, model, 10)
    med = float(np.median(c["eps_over_sigma"]))
    assert EPS_OVER_SIGMA[0] <= med <= EPS_OVER_SIGMA[1], c["eps_over_sigma"]


# ---------------------------------------------------------------- scans, command line
SCAN_FAILS = {
    ("world", "poly4"): "1 of 12 profiles of a world poly4 scan (noise 2-10 um per profile, no "
                        "shiny bands) gets a false segment through `scan --eps auto`",
}


def _scan_cases():
    out = []
    for gen in M.GENERATORS:
        for model in ("line", "poly4", "circle"):
            marks = [_xfail(SCAN_FAILS[gen, model])] if (gen, model) in SCAN_FAILS else []
            out.append(pytest.param(gen, model, marks=marks, id=f"{gen}-{model}"))
    return out


@pytest.mark.parametrize("gen, model", _scan_cases())
def test_scan_with_noise_changing_per_profile(gen, model, tmp_path):
    kw = {"shiny": 0} if gen == "world" else {}
    x, z, valid, truths, _ = M.scan_of(gen, model, 12, [SEED, 2], **kw)
    code, doc, _ = M.cli_scan(x, z, valid, model, workdir=tmp_path)
    assert code == 0
    c = M.scan_counts(doc, truths)
    assert c["unfitted"] == 0
    assert c["profiles_with_false"] <= FALSE_SHARE_MAX * c["profiles"], c


# ---------------------------------------------------------------- corners
CORNER_FAILS = {
    "synthetic": "fit_corner (auto threshold) fails 2 of 16 corners, skimage's sequential fit 0",
    "world": "fit_corner (auto threshold) fails 4 of 16 world corners, skimage's 0",
}


@functools.lru_cache(maxsize=None)
def _corners(gen, n, seed):
    return M.corner_trials(M.corner_profiles(gen, n, [seed, 3]))


@pytest.mark.parametrize("gen", [pytest.param(g, marks=[_xfail(CORNER_FAILS[g])]
                                              if g in CORNER_FAILS else [])
                                 for g in M.GENERATORS])
def test_corner_fails_no_more_than_skimage(gen):
    rows = _corners(gen, 16, SEED)
    ours = sum(not np.isfinite(r["ours_auto"]) for r in rows)
    theirs = sum(not np.isfinite(r["skimage"]) for r in rows)
    assert ours <= theirs, [r["reason"] for r in rows if r["reason"]]


VERTEX_FAILS = {
    "synthetic": "3 of 16 synthetic corners: 2 without a vertex, one 28.8 sigma off",
    "world": "4 of 16 world corners without a vertex (no second face)",
}


@pytest.mark.parametrize("gen", [pytest.param(g, marks=[_xfail(VERTEX_FAILS[g])]
                                              if g in VERTEX_FAILS else [])
                                 for g in M.GENERATORS])
def test_corner_vertex_within_three_sigma(gen):
    rows = _corners(gen, 16, SEED)
    errors = np.array([r["ours_auto"] for r in rows])
    assert np.all(errors <= VERTEX_SIGMAS), np.round(errors, 2).tolist()


def test_scoring_counts_a_planted_false_segment():
    """The scoring is not blind: a made-up segment away from every burr is a false one."""
    p = M.profile_of("world", "line", 0, clean=True)
    assert score_burrs(truth_of(p), [(0.0, 0.2)])["false_segments"] == 1
    assert score_burrs(truth_of(p), [(0.0, 0.04)])["false_segments"] == 0


# ---------------------------------------------------------------- slow, 200+ profiles
# measured on today's code (200 planted + 200 clean profiles per case): recall, share of clean
# profiles with a false segment
SLOW_FAILS = {
    ("world", "line"): "world line: recall 1.000, false segments on 61 % of clean profiles",
    ("world", "poly4"): "world poly4: recall 1.000, false segments on 62 % of clean profiles",
    ("world", "circle"): "world circle: recall 1.000, false segments on 68 % of clean profiles",
    ("world", "corner"): "world corner: recall 0.977, false segments on 62 % of clean profiles",
}


@pytest.mark.slow
@pytest.mark.parametrize("gen, model", _cases(SLOW_FAILS))
def test_slow_recall_and_false_burrs(gen, model):
    planted = _planted(gen, model, 200)
    clean = _clean(gen, model, 200)
    recall = planted["found"] / planted["groups"]
    false_share = clean["profiles_with_false"] / clean["profiles"]
    assert recall >= RECALL_MIN and false_share <= FALSE_SHARE_MAX, (recall, false_share)


SLOW_CORNER_FAILS = {
    "synthetic": "200 synthetic corners: fit_corner fails 13, skimage 0; 31 beyond 3 sigma",
    "world": "200 world corners: fit_corner fails 39, skimage 0; 41 beyond 3 sigma",
}


@pytest.mark.slow
@pytest.mark.parametrize("gen", [pytest.param(g, marks=[_xfail(SLOW_CORNER_FAILS[g])]
                                              if g in SLOW_CORNER_FAILS else [])
                                 for g in M.GENERATORS])
def test_slow_corners_against_skimage(gen):
    rows = _corners(gen, 200, SEED + 1)
    ours = sum(not np.isfinite(r["ours_auto"]) for r in rows)
    theirs = sum(not np.isfinite(r["skimage"]) for r in rows)
    errors = np.array([r["ours_auto"] for r in rows])
    assert ours <= theirs and np.all(errors <= VERTEX_SIGMAS), (
        ours, theirs, int(np.sum(errors > VERTEX_SIGMAS)))
