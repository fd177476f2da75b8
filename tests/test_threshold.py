"""Noise and thresholds per profile (issue 13 req. 1): the band estimate that a stale threshold
does not truncate, per-section thresholds in tracking, the local noise scale along a profile."""
import math

import numpy as np
import pytest

from deburr_lab import fit as R
from deburr_lab.errors import DataError
from deburr_lab.fit import threshold as T
from tests.oracles.noise_reference import local_noise_scale_reference


def _line_sweep(sigmas, n=3200, seed=0):
    """Sections of one tilted line, each with its own z-noise (2-10 um: matte and shiny areas of
    a casting), plus 10 % clutter 0.5-3 mm below."""
    gen = np.random.default_rng(seed)
    x = np.linspace(-16.0, 16.0, n)
    out = []
    for s in sigmas:
        z = 0.05 * x + gen.normal(0.0, s, n)
        k = gen.choice(n, n // 10, replace=False)
        z[k] -= gen.uniform(0.5, 3.0, k.size)
        out.append(np.column_stack((x, z)))
    return np.stack(out)


@pytest.mark.parametrize("ratio", [1.0, 0.5, 0.25])
def test_band_sigma_is_not_truncated_by_a_stale_threshold(ratio):
    # Residuals of sigma 10 um and a threshold of ratio x 3 sigma: the MAD of the inliers
    # shrinks with the threshold (to 0.87 sigma at 1.5 sigma, 0.53 at 0.75), the band's
    # corrected estimate stays within 10 % of the noise.
    r = np.random.default_rng(3).normal(0.0, 0.010, 5000)
    t = ratio * 0.030
    inl = r[np.abs(r) < t]
    mad = 1.4826 * np.median(np.abs(inl))
    band = T.band_sigma(r, T.BAND_FACTOR * t)
    assert abs(band / 0.010 - 1.0) < 0.1
    assert mad < {1.0: 1.05, 0.5: 0.9, 0.25: 0.6}[ratio] * 0.010


def test_band_sigma_says_wider_when_the_band_is_all_noise():
    r = np.random.default_rng(4).normal(0.0, 0.05, 2000)
    # A band of a fifth of the noise sees residuals spread evenly: "at least band / 0.25".
    assert T.band_sigma(r, 0.01) == pytest.approx(0.01 / T.TRUNC_C[0])
    assert math.isnan(T.band_sigma(r, 1e-7))


def test_automatic_threshold_follows_each_sections_noise():
    sigmas = [0.002, 0.002, 0.010, 0.010, 0.004, 0.008]
    secs = _line_sweep(sigmas)
    res = R.track(secs, "line", rng=5)
    assert res.success.all()
    ratio = res.thresholds / (3 * np.array(sigmas))
    assert np.all((ratio > 0.8) & (ratio < 1.25)), ratio
    assert np.all(np.abs(res.noise / np.array(sigmas) - 1.0) < 0.15)
    # The Tracker (one call per section) estimates every section's threshold too, by the same
    # rule: the same thresholds as the compiled sweep.
    tracker = R.Tracker("line")
    seeds = np.random.default_rng(5).integers(0, 2**32, size=(len(sigmas), 2))
    fits = [tracker.fit(s, rng=int(seed)) for s, seed in zip(secs, seeds[:, 0])]
    assert all(fits)
    same = R.track(secs, "line", seeds=seeds[:, 0])
    np.testing.assert_allclose([f.threshold for f in fits], same.thresholds, rtol=1e-12)
    # A threshold carried from the first section truncates the noisy ones: their inliers keep
    # less than 60 % of the clean points (the bug of the first-profile threshold).
    stale = R.track(secs, "line", threshold=res.thresholds[0], rng=5)
    assert np.all(stale.n_inliers[2:4] < 0.6 * 0.9 * secs.shape[1])
    assert np.all(res.n_inliers[2:4] > 0.85 * 0.9 * secs.shape[1])


def test_per_section_threshold_array():
    secs = _line_sweep([0.003, 0.006, 0.009])
    thr = np.array([0.01, np.nan, 0.03])
    res = R.track(secs, "line", threshold=thr, rng=1)
    assert res.thresholds[0] == 0.01 and res.thresholds[2] == 0.03
    assert 0.012 < res.thresholds[1] < 0.024          # the automatic one, 3 x 6 um
    assert res.result(1).threshold == res.thresholds[1]
    with pytest.raises(DataError, match="one per section"):
        R.track(secs, "line", threshold=[0.01, 0.02])
    with pytest.raises(DataError, match="> 0 mm"):
        R.track(secs, "line", threshold=[0.01, -1.0, 0.02])


def test_ransac_reports_the_noise_it_measured():
    secs = _line_sweep([0.007])
    fit = R.ransac(secs[0], "line", threshold=0.005, rng=0)     # a threshold below the noise
    assert abs(fit.noise / 0.007 - 1.0) < 0.1
    assert fit.to_dict()["noise"] == pytest.approx(fit.noise)


def test_local_noise_scale_follows_a_shiny_band():
    gen = np.random.default_rng(6)
    x = np.linspace(-16, 16, 3200)
    band = (x > -2) & (x < 4)
    sigma = np.where(band, 0.025, 0.005)
    z = 0.02 * x ** 2 / 16 + gen.normal(0, 1, x.size) * sigma
    s = T.local_noise_scale(np.column_stack((x, z)))
    inside = band & (np.abs(x - 1) < 2)
    outside = np.abs(x) > 8
    assert 0.9 < np.median(s[inside]) / 0.025 < 1.3
    assert 0.9 < np.median(s[outside]) / 0.005 < 1.3
    # Over a steep face the scale is of the orthogonal distances: z-noise x cos(slope).
    zs = 1.0 * x + gen.normal(0, 0.005, x.size)
    ss = T.local_noise_scale(np.column_stack((x, zs)))
    assert 0.9 < np.median(ss) / (0.005 / math.sqrt(2)) < 1.3
    assert T.local_noise_scale(np.zeros((2, 2))).shape == (2,)


@pytest.mark.parametrize("n, block", [(3, 128), (200, 128), (3200, 128), (1001, 64), (517, 8)])
def test_local_noise_scale_equals_its_numpy_oracle(n, block):
    """The compiled scale against tests/oracles/noise_reference.py: a band, dropout-like gaps
    in x, repeated x (undefined chords: NaN), a floor."""
    gen = np.random.default_rng(n)
    x = np.sort(gen.uniform(-15, 15, n))
    x[n // 3: n // 3 + 3] = x[n // 3]
    z = 0.3 * x + gen.normal(0, 1, n) * np.where(np.abs(x) < 4, 0.02, 0.004)
    z[::97] += 0.3
    pts = np.column_stack((x, z))
    for floor in (0.0, 0.006):
        got = T.local_noise_scale(pts, block=block, floor=floor)
        want = local_noise_scale_reference(pts, block=block, floor=floor)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=0.0)


def test_noise_from_differences_on_quantised_heights():
    # z in steps of 4.5 um, noise below a step: the 10 % quantile is 0, the 25 % stands in.
    gen = np.random.default_rng(7)
    x = np.linspace(0, 30, 600)
    z = np.round(gen.normal(0, 0.004, x.size) / 0.0045) * 0.0045
    d2 = np.abs(z[:-2] - 2 * z[1:-1] + z[2:])
    assert np.quantile(d2, 0.1) == 0.0
    sq, smed = T.noise_from_differences(np.column_stack((x, z)))
    assert sq > 0 and smed > 0
    assert T.estimate_threshold(np.column_stack((x, z))) > T.THRESHOLD_FLOOR


@pytest.mark.slow
@pytest.mark.parametrize("family", ["line", "poly4", "circle"])
def test_varied_noise_scans_through_the_engine(family):
    """Issue 13 req. 1 on tests/noise_cases.py's scans (noise 2-10 um per profile): with each
    profile's own threshold no clean profile gets a false burr (measured 0/50 per family; the
    first profile's threshold carried through the scan gave 1-2 of 50), recall >= 98 %. With
    shiny bands, 3 x local_noise_scale as epsilon keeps false burrs at <= 2 of 50 (measured 0-2;
    the engine's global epsilon: 25-30 of 50)."""
    from tests.noise_cases import evaluate, make_scan

    fi = ("line", "poly4", "circle").index(family)
    clean, ct = make_scan(family, 50, [1, fi, 0], burrs=False, bands=False)
    dirty, dt = make_scan(family, 50, [2, fi, 0], burrs=True, bands=False)
    assert evaluate(family, clean, ct)[0] == 0
    _, found, total = evaluate(family, dirty, dt)
    assert found >= 0.98 * total
    clean, ct = make_scan(family, 50, [1, fi, 1], burrs=False, bands=True)
    assert evaluate(family, clean, ct, local=True)[0] <= 2
