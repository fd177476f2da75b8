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
# measured (seed 1313, 8 profiles x 2 burrs): true segments / detected. Before the local epsilon
# (issue 13): world line 27/38, poly4 23/71, circle 25/50, corner 22/85; with it 27/28, 19/19,
# 24/24, 18/21; with the re-test beside each chain (burrs.beside_noise) 27/27, 16/16, 23/23,
# 18/18.
PRECISION_FAILS = {}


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
# measured (seed 1313, 10 clean profiles): profiles with a false segment. Before the local
# epsilon: world line 5 (23 segments), poly4 8 (28), circle 8 (60), corner 6 (30); with it
# line 0, poly4 0, circle 2 (2), corner 1 (1); with the re-test beside each chain 0 everywhere.
CLEAN_FAILS = {}


@pytest.mark.parametrize("gen, model", _cases(CLEAN_FAILS))
def test_clean_profiles_get_no_false_burr(gen, model):
    c = _clean(gen, model, 10)
    assert c["profiles_with_false"] <= FALSE_SHARE_MAX * c["profiles"], c


EPS_FAILS = {
    ("synthetic", "corner"): "corner epsilon is 1.84-2.35 true sigmas (median 2.03) on 10 clean "
                             "synthetic corners; not truncation: the MAD of all residuals "
                             "within 5 sigma is the same 0.63-0.77 sigma - the synthetic z-noise "
                             "seen along the steep faces' normals (x cos of the face slope); "
                             "epsilon is 3 of those orthogonal sigmas",
}


@pytest.mark.parametrize("gen, model", _cases(EPS_FAILS))
def test_epsilon_is_three_true_sigmas(gen, model):
    c = _clean(gen, model, 10)
    med = float(np.median(c["eps_over_sigma"]))
    assert EPS_OVER_SIGMA[0] <= med <= EPS_OVER_SIGMA[1], c["eps_over_sigma"]


# ---------------------------------------------------------------- scans, command line
# (before the per-section thresholds: 1 of 12 profiles of the world poly4 scan got a false
# segment; now none on either generator)
SCAN_FAILS = {}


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
# (before the second-face search beside the first face: fit_corner failed 2 of 16 synthetic
# and 4 of 16 world corners, skimage's sequential fit 0; now 0 and 0)
CORNER_FAILS = {}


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


# (before: 3 of 16 synthetic corners - 2 without a vertex, one 28.8 sigma off - and 4 of 16
# world corners without a vertex; now every vertex within 3 sigma)
VERTEX_FAILS = {}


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
# measured (200 planted + 200 clean profiles per case): recall, share of clean profiles with a
# false segment. Before the per-section thresholds and the local epsilon: line 1.000 / 61 %,
# poly4 1.000 / 62 %, circle 1.000 / 68 %, corner 0.977 / 62 %; with them 0.995 / 4.5 %,
# 0.997 / 4.0 %, 1.000 / 9.5 %, 0.995 / 7.5 %; with the re-test beside each chain
# (burrs.beside_noise, its lone-spike-run rule included) 0.992 / 0.5 %, 0.997 / 1.0 %,
# 1.000 / 0.5 %, 0.995 / 1.0 %.
SLOW_FAILS = {}


@pytest.mark.slow
@pytest.mark.parametrize("gen, model", _cases(SLOW_FAILS))
def test_slow_recall_and_false_burrs(gen, model):
    planted = _planted(gen, model, 200)
    clean = _clean(gen, model, 200)
    recall = planted["found"] / planted["groups"]
    false_share = clean["profiles_with_false"] / clean["profiles"]
    assert recall >= RECALL_MIN and false_share <= FALSE_SHARE_MAX, (recall, false_share)


# before: synthetic - fit_corner failed 13 of 200, skimage 0, 31 beyond 3 sigma; world - 39
# failed, skimage 0, 41 beyond 3 sigma
SLOW_CORNER_FAILS = {
    "world": "200 world corners: fit_corner fails 0, skimage 0; 2 beyond 3 sigma (3.2, 4.1)",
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
