"""deburr_lab.robot.removal: dexel burr volumes and the cutters' sweep, against known answers."""
import math

import numpy as np
import pytest
import trimesh

from deburr_lab.robot.build import build_toolpath
from deburr_lab.robot.modifiers import bow_over
from deburr_lab.robot.path import BurrSpan
from deburr_lab.robot.removal import (
    _line_cylinder,
    removal_from_points,
    save_removal_png,
    simulate_removal,
)
from deburr_lab.robot.tool import Cutter
from deburr_lab.sim import mesh_burrs
from deburr_lab.studies.robot import plate_case

RADIUS, HEIGHT = 2.0, 1.0
# trimesh.creation.cylinder(sections=32) is a 32-gon prism: its cross-section area
POLYGON = 16 * RADIUS ** 2 * math.sin(math.pi / 16)


@pytest.fixture(scope="module")
def stub_part():
    plate = trimesh.creation.box(extents=(40.0, 40.0, 10.0))
    stub, _ = mesh_burrs.stub([0.0, 0.0, 5.0], [0.0, 0.0, 1.0], radius=RADIUS, height=HEIGHT)
    burred = mesh_burrs.plant(plate, [stub])
    ring = np.linspace(0, 2 * np.pi, 32, endpoint=False)
    footprint = np.column_stack([RADIUS * np.cos(ring), RADIUS * np.sin(ring), np.full(32, 5.0)])
    span = bow_over(footprint, [0.0, 0.0, 1.0], HEIGHT, radius=3.0)
    path = build_toolpath([span], Cutter(placement="end"), max_depth=None)
    return plate, burred, path


def test_line_cylinder_interval_is_the_chord():
    o = np.array([[-10.0, 0.5, 1.0], [-10.0, 3.5, 1.0]])
    lo, hi = _line_cylinder(o, np.array([1.0, 0.0, 0.0]), np.array([[0.0, 0.0, 0.0]]),
                            np.array([[0.0, 0.0, 1.0]]), 3.0, 2.0)
    half = math.sqrt(9.0 - 0.25)
    np.testing.assert_allclose([lo[0, 0], hi[0, 0]], [10.0 - half, 10.0 + half])
    assert lo[1, 0] > hi[1, 0]                       # misses: 3.5 mm off the axis
    # along the axis: the slab [0, L] limits it
    lo, hi = _line_cylinder(np.array([[0.5, 0.0, -5.0]]), np.array([0.0, 0.0, 1.0]),
                            np.array([[0.0, 0.0, 0.0]]), np.array([[0.0, 0.0, 1.0]]), 3.0, 2.0)
    np.testing.assert_allclose([lo[0, 0], hi[0, 0]], [5.0, 7.0])


def test_burr_volume_is_the_stub_volume_and_the_bow_removes_it(stub_part):
    plate, burred, path = stub_part
    rep = simulate_removal(burred, plate, path, pitch=0.05)
    assert len(rep.regions) == 1
    assert rep.before_mm3 == pytest.approx(POLYGON * HEIGHT, rel=5e-3)
    assert rep.removed_pct > 99.99 and rep.max_left_mm < 1e-3
    np.testing.assert_allclose(rep.regions[0].direction, [0.0, 0.0, -1.0], atol=1e-9)


def test_a_path_lifted_by_a_fifth_of_the_height_leaves_that_fifth(stub_part):
    plate, burred, path = stub_part
    lifted = path.replace(position=path.position + [0.0, 0.0, 0.2 * HEIGHT])
    rep = simulate_removal(burred, plate, lifted, pitch=0.05)
    assert rep.removed_pct == pytest.approx(80.0, abs=0.2)
    assert rep.max_left_mm == pytest.approx(0.2 * HEIGHT, abs=1e-4)


def test_a_path_moved_sideways_leaves_a_circular_segment(stub_part):
    """Passes moved across so that the end face's band stops 1 mm short of the stub's centre
    line on one side: the circular segment beyond is left, r^2 acos(d/r) - d sqrt(r^2 - d^2)."""
    plate, burred, path = stub_part
    cut = path.position[path.is_cut]
    along = cut[1] - cut[0]
    across = np.cross([0.0, 0.0, 1.0], along / np.linalg.norm(along))
    edge = (cut @ across).min() - 3.0                     # the band's edge across the passes
    d = 1.0
    moved = path.replace(position=path.position + (-d - edge) * across)
    segment = RADIUS ** 2 * math.acos(d / RADIUS) - d * math.sqrt(RADIUS ** 2 - d ** 2)
    rep = simulate_removal(burred, plate, moved, pitch=0.05)
    assert rep.left_mm3 == pytest.approx(segment * HEIGHT, rel=0.03)


def test_removal_figure_is_byte_stable(stub_part, tmp_path):
    plate, burred, path = stub_part
    rep = simulate_removal(burred, plate, path.replace(position=path.position + [0, 0, 0.3]),
                           pitch=0.1)
    a = save_removal_png(rep, tmp_path / "a.png")
    b = save_removal_png(rep, tmp_path / "b.png")
    assert a.read_bytes() == b.read_bytes()
    assert a.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plate_case_meets_the_issue_targets():
    """Issue 15 requirement 3 on a simulated burred part: >= 95 % of the burr volume removed,
    no gouge beyond 0.01 mm, no holder collision (flash along a curve 0.3-0.7 mm high + a gate
    stub cut in three bow passes)."""
    case = plate_case(length=12.0, stub_radius=2.0, pitch=0.1)
    s = case.summary()
    assert s["removed_pct"] >= 95.0 and s["gouge_ok"] and s["holder_rows"] == 0
    stub = max(case.removal.regions, key=lambda r: r.before_mm3)
    assert stub.before_mm3 == pytest.approx(s["stub_mm3_truth"], rel=0.01)


def test_a_burr_over_a_hole_is_only_as_thick_as_itself():
    """A 0.5 mm flash bridging a through hole: the rays past the flash meet air, not burr."""
    plate = trimesh.creation.box(extents=(40.0, 40.0, 10.0))
    hole = trimesh.creation.box(extents=(10.0, 10.0, 20.0))
    holed = trimesh.boolean.difference([plate, hole], engine="manifold")
    flash = trimesh.creation.box(extents=(20.0, 5.0, 0.5))
    flash.apply_translation([0.0, 0.0, 5.25])
    burred = mesh_burrs.plant(holed, [flash])
    x = np.linspace(-10.0, 10.0, 41)
    path = build_toolpath([BurrSpan(np.column_stack([x, 0 * x, 0 * x + 5.0]), [[0, 0, 1.0]] * 41,
                                    [[1.0, 0, 0]] * 41, 0.5, 2.5)], Cutter(placement="end"))
    rep = simulate_removal(burred, holed, path, pitch=0.1)
    assert rep.before_mm3 == pytest.approx(20.0 * 5.0 * 0.5, rel=0.01)
    assert rep.regions[0].thickness.max() == pytest.approx(0.5, abs=1e-4)
    assert rep.removed_pct > 99.9


def test_removal_from_scan_points_matches_the_mesh_dexels(stub_part):
    """The stub as a scan would see it: points on its top, thickness = deviation from the face."""
    plate, burred, path = stub_part
    g = np.arange(-RADIUS, RADIUS, 0.05) + 0.025
    xx, yy = np.meshgrid(g, g)
    inside = np.hypot(xx, yy) < RADIUS
    top = np.column_stack([xx[inside], yy[inside], np.full(inside.sum(), 5.0 + HEIGHT)])
    thick = np.full(len(top), HEIGHT)
    full = removal_from_points(top, thick, [0.0, 0.0, -1.0], path, cell_area=0.05 ** 2)
    assert full.before_mm3 == pytest.approx(math.pi * RADIUS ** 2 * HEIGHT, rel=0.01)
    assert full.removed_pct > 99.99
    lifted = removal_from_points(top, thick, [0.0, 0.0, -1.0],
                                 path.replace(position=path.position + [0.0, 0.0, 0.3]))
    mesh = simulate_removal(burred, plate, path.replace(position=path.position + [0.0, 0.0, 0.3]))
    assert lifted.removed_pct == pytest.approx(mesh.removed_pct, abs=0.2)   # both 70 %
