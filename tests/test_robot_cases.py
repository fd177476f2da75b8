"""deburr_lab.studies.robot: simulated burred parts from scan to a checked path (issue 15 req. 3).

The targets: >= 95 % of the burr volume removed, no gouge beyond 0.01 mm, holder clear. Each
case scans a CAD-built part with the simulated LJ-X8080, fits every section and builds the path
from the burrs the sweep found (the plate case of test_robot_removal uses the planted truth).
"""
import pytest

from deburr_lab.studies.robot import edge_case, fork_flash_case, fork_gate_case


@pytest.mark.slow
def test_fork_flash_from_scan_to_path():
    case = fork_flash_case(start=100.0, stop=130.0)
    s = case.summary()
    assert s["burr_sections_found"] == s["burr_sections_planted"] > 0 and s["false_alarms"] == 0
    assert s["removed_pct"] >= 95.0 and s["gouge_ok"] and s["holder_rows"] == 0
    assert s["max_penetration_mm"] <= 0.01


@pytest.mark.slow
def test_fork_gate_stub_from_scan_to_bow_loop():
    case = fork_gate_case()
    s = case.summary()
    assert s["crossing_found"] == s["crossing"] and s["false_alarms"] == 0
    assert sorted(set(case.path.pass_no[case.path.is_cut].tolist())) == [1, 2, 3]   # 3 mm / 1 mm
    assert s["removed_pct"] >= 95.0 and s["gouge_ok"] and s["holder_rows"] == 0


@pytest.mark.slow
def test_edge_bead_needs_the_roll():
    """One pass on the bisector leaves the bead's flanks below the vertex plane (a third of it);
    rolling face to face removes it, without gouging either face."""
    rolled, flat = edge_case(roll=True), edge_case(roll=False)
    assert rolled.summary()["removed_pct"] >= 95.0 and rolled.collision.ok
    assert 55.0 < flat.summary()["removed_pct"] < 80.0 and flat.collision.ok
    assert rolled.removal.before_mm3 == pytest.approx(flat.removal.before_mm3)
