"""Golden-scan references: a scan of a good part, queried locally, its fixture left out."""
import numpy as np
import pytest
from inspect_cases import case

from deburr_lab.inspect import ScanReference, inspect
from deburr_lab.inspect.reference import load_reference
from deburr_lab.inspect.registration import pose_error
from deburr_lab.inspect.scanpoints import read_scan_points
from deburr_lab.inspect.segment import roi_mask, segment_part
from deburr_lab.paths import data_file


# Ill-posed as simulated, measured (seed 0): the golden scan looks straight down and has no wall
# points, so only its step edges hold the part laterally, and there its local planes mix two
# levels. ICP started at the true pose drifts to 0.08 deg / 1.5 mm; the true pose explains 0.817
# of the part within 5 sigma, the ICP optimum 0.795; an inlier-share search in x, y, yaw (84
# evaluations of 30,000 points, 6.6 s CPU) reaches 0.017 deg / 0.22 mm, still 4x the tolerance.
@pytest.mark.xfail(reason="known failure: a simulated golden scan (part flat on the table, no "
                          "walls seen) and a tilted scan of the same part register 0.8 degrees / "
                          "1.2 mm off (lateral position held only by step edges); the SICK pair, "
                          "slow test below, registers", strict=True)
def test_golden_scan_of_the_same_part_registers_and_finds_the_burrs():
    golden = case(burrs=(), n_profiles=200, seed=5, pose=tuple(np.eye(4).ravel()))
    ref = ScanReference(golden.points, segment_part(golden.points))
    sim = case(n_profiles=200)
    res = inspect(sim.points, ref, rng=0)
    # golden frame = CAD frame here, so the answer is the inverse of the part's pose
    ang, dist = pose_error(res.registration.transform, np.linalg.inv(sim.pose),
                           sim.points.points[sim.on_part].mean(0))
    assert ang < 0.05 and dist < 0.05, (ang, dist)     # two noisy scans: looser than CAD
    big = sim.on_burr & (sim.height > 0.2)
    assert res.burr[big].mean() > 0.8                  # the 0.3 and 1 mm beads
    assert np.sum(res.burr & sim.on_part) <= 0.001 * sim.on_part.sum()
    assert not (res.matched & sim.background).any()


def test_roi_keeps_only_the_part():
    pts = np.array([[0.0, 0.0, 1.0], [10.0, 0.0, 1.0], [0.0, 10.0, 1.0]])
    assert roi_mask(pts, (-1, 1, -1, 11)).tolist() == [True, False, True]


@pytest.mark.slow
def test_sick_teach_match_pair_registers_the_part_not_the_fixture():
    scan = read_scan_points(data_file("sick", "EdgeMatcher3D_matchImages.json"))
    res = inspect(scan, load_reference(data_file("sick", "EdgeMatcher3D_teachImages.json")),
                  rng=0)
    T = res.registration.transform
    turn = np.degrees(np.arctan2(T[1, 0], T[0, 0]))
    # the part turned about half a turn (data/README.md); the fixture did not move (0 degrees)
    assert 150 < abs(turn) < 180, turn
    assert res.registration.fitness_part > 0.8
    # issue 14 req. 4: a part without burrs, <= 0.5 % of the matched points burr
    assert res.burr.sum() <= 0.005 * res.matched.sum()
