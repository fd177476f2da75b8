"""Burrs: planted burrs found with their heights, designed geometry never burr, 3D regions."""
import dataclasses

import numpy as np
from inspect_cases import result
from scipy.spatial import cKDTree

from deburr_lab.inspect.nominal import fit_segments, segment_ids
from deburr_lab.inspect.regions3d import BURR_COLUMNS, label_burrs
from deburr_lab.inspect.registration import apply
from deburr_lab.inspect.settings import DEFAULT


def _scores(res, sim):
    truth = sim.on_burr & (sim.height > res.eps_mm)
    tp = np.sum(res.burr & truth)
    fp = np.sum(res.burr & ~truth)
    fn = np.sum(~res.burr & truth)
    return 2 * tp / (2 * tp + fp + fn), np.sum(res.burr & sim.on_part) / sim.on_part.sum()


def test_planted_burrs_found_design_never_burr():
    sim, res = result()
    f1, false_design = _scores(res, sim)
    assert f1 >= 0.95, f1                       # 0.97 at full resolution (README numbers)
    assert false_design <= 0.001                # issue 14 req. 4
    # req. 2: designed points more than 5 sigma out: none
    design = sim.on_part & res.matched
    assert np.sum(design & (res.deviation > 5 * res.sigma_mm)) == 0


def test_each_edge_bead_is_one_burr_with_its_height():
    sim, res = result()
    cad = apply(np.linalg.inv(sim.pose), sim.points.points)
    beads = [t for t in sim.truths if t.kind == "edge"]
    assert len(beads) == 3
    for t in beads:
        h = t.height.max()
        # this bead's points: on a burr body, near its root line (CAD frame)
        d, station = cKDTree(t.path).query(cad, distance_upper_bound=t.width.max() + h)
        near = sim.on_burr & np.isfinite(d)
        seen = near & (sim.height > res.eps_mm)
        seen_length = np.ptp(t.s[station[seen]])          # the part of the bead in view
        ids, counts = np.unique(res.burr_id[near & res.burr], return_counts=True)
        # one burr along the edge; the 0.1 mm bead at this coarse test pitch (0.16 x 0.44 mm)
        # is lost where the camera does not see the edge: its main piece holds >= 90 %
        assert len(ids) == 1 or (h < 0.2 and counts.max() >= 0.9 * counts.sum()), (t.name, ids)
        row = res.burrs[int(ids[np.argmax(counts)])]
        # issue 14 req. 4: 5 % or 2 sigma; the 0.1 mm bead's 0.05 mm wide top falls between
        # this coarse test grid's 0.16 mm points (at 0.05 mm pitch: within 2 sigma, README)
        tol = max(0.05 * h, 2 * res.sigma_mm) if h >= 0.2 else 0.2 * h
        assert abs(row["max_height_mm"] - h) <= tol, (t.name, row["max_height_mm"])
        if h >= 0.2:     # one burr along the whole edge, not one per profile
            # (at this coarse pitch ~20 % of the 1 mm bead next to a corner is missed: see the
            # README numbers for the full-resolution scan)
            assert row["length_mm"] > 0.75 * seen_length > 10.0, (row["length_mm"], seen_length)
    assert set(res.burrs[0]) == set(BURR_COLUMNS)


def test_clean_part_has_no_burrs():
    sim, res = result(burrs=(), seed=3)
    assert len(res.burrs) == 0 and not res.burr.any()


def test_segment_fit_is_bounded_and_ignores_burr_points():
    rng = np.random.default_rng(0)
    x = np.linspace(-5, 5, 400)
    signed = 0.004 + 0.0005 * x + rng.normal(0, 0.001, x.size)
    signed[100:140] += 0.2                      # a burr: + side only
    seg = np.zeros(x.size, np.int64)
    corr, a, b = fit_segments(signed, x, seg, 1, np.ones(x.size, bool), 0.001, DEFAULT)
    assert abs(a[0] - 0.004) < 0.0005 and abs(b[0] - 0.0005) < 0.0002
    # a whole segment 1 mm out is not form error: the nominal stays, its points stand out
    _, a2, _ = fit_segments(signed + 1.0, x, seg, 1, np.ones(x.size, bool), 0.001, DEFAULT)
    assert a2[0] == 0.0
    # an offset within reach of the kernel but beyond the prior's bound is clipped to it
    tight = dataclasses.replace(DEFAULT, prior_offset=0.0, prior_offset_sigma=1.0)
    _, a3, _ = fit_segments(0.02 + rng.normal(0, 0.002, x.size), x, seg, 1,
                            np.ones(x.size, bool), 0.01, tight)
    assert a3[0] == 0.01
    assert segment_ids(np.array([0, 0, 1]), np.array([-1, 2, 2]))[1] == 3


def _grid_points(z, pitch=0.1):
    """ScanPoints of a height map ``z (N, M)`` on a square ``pitch`` grid (all cells valid)."""
    from deburr_lab.inspect.scanpoints import ScanPoints

    n, m = z.shape
    row, col = np.divmod(np.arange(n * m), m)
    pts = np.column_stack([col * pitch, row * pitch, z.ravel()])
    return ScanPoints(pts, np.arange(n * m), n * m, row, col, (n, m), True, pitch, pitch, pitch)


def test_a_low_bead_dipping_into_the_noise_is_one_burr():
    # a bead along y over 200 profiles (crest at column 5, flanks at 4 and 6) whose crest drops
    # below epsilon (0.025) on 2 profiles of every 4, still above half epsilon there: the gaps
    # (3 pitches) are wider than the join radius (2.5 pitches)
    dev = np.zeros((200, 11))
    dev[:, 5], dev[:, 4], dev[:, 6] = 0.05, 0.03, 0.03
    dip = (np.arange(200) % 4) < 2
    dev[dip, 4:7] = [0.015, 0.02, 0.015]
    sp = _grid_points(np.zeros_like(dev))
    cand, none = (dev > 0.025).ravel(), np.zeros(dev.size, bool)
    alone, _ = label_burrs(sp, cand, none)
    label, _ = label_burrs(sp, cand, none, link=(dev > 0.0125).ravel())
    assert alone.max() + 1 == 50                # without link points: one per stretch
    assert label.max() + 1 == 1 and np.array_equal(label >= 0, cand)   # links never burr
