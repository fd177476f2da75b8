"""deburr_lab.robot.collision: penetration of the cutter and holder into a mesh, known answers."""
import math

import numpy as np
import pytest
import trimesh

from deburr_lab.errors import DataError
from deburr_lab.robot.collision import check_path, dense_poses
from deburr_lab.robot.path import RobotPath
from deburr_lab.robot.tool import Cutter

TOP = 5.0   # the box's top face: trimesh.creation.box(extents=(60, 40, 10)) is centred at 0


@pytest.fixture(scope="module")
def box():
    return trimesh.creation.box(extents=(60.0, 40.0, 10.0))


def straight(z, axis=(0.0, 0.0, 1.0), x=(-8.0, 8.0), n=9, y=0.0):
    xs = np.linspace(*x, n)
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    return RobotPath(position=np.column_stack([xs, np.full(n, y), np.full(n, z)]),
                     axis=np.tile(a, (n, 1)), normal=np.tile([0.0, 0.0, 1.0], (n, 1)),
                     feed=np.full(n, 10.0), burr_id=np.zeros(n, int), pass_no=np.ones(n, int),
                     kind=["cut"] * n)


END = Cutter(placement="end")


def test_end_face_on_the_face_does_not_gouge(box):
    rep = check_path(straight(TOP), box, END)
    assert rep.ok and rep.holder_clear and rep.max_penetration < 1e-4


@pytest.mark.parametrize("depth", [0.005, 0.02, 0.3])
def test_end_face_below_the_face_penetrates_by_the_depth(box, depth):
    rep = check_path(straight(TOP - depth), box, END)
    assert rep.max_penetration == pytest.approx(depth, abs=2e-4)
    assert rep.ok == (depth <= 0.01)
    assert len(rep.gouge_rows) == (0 if depth <= 0.01 else 9)


def test_tilted_end_face_digs_in_with_its_rim(box):
    """Axis tilted by 2 degrees with the TCP on the face: the rim is r sin(2 deg) deep."""
    tilt = math.radians(2.0)
    rep = check_path(straight(TOP, axis=(math.sin(tilt), 0.0, math.cos(tilt))), box, END)
    assert rep.max_penetration == pytest.approx(3.0 * math.sin(tilt), abs=2e-3)


@pytest.mark.parametrize("placement, axis, y, x", [
    ("across", (0.0, 1.0, 0.0), -25.0, (-8.0, 8.0)),     # holder across, from y = 5 to 35
    ("flank", (1.0, 0.0, 0.0), 0.0, (-45.0, -35.0)),     # holder along, x = -15 .. 25 on top
])
def test_flank_cutters_on_a_flat_plate_have_their_holder_in_the_plate(box, placement, axis, y, x):
    """Flank placements on a wide flat face: the flutes touch (no gouge), the 11 mm holder 3 mm
    above the face dips 8 mm into it - the collision the check must report (the brief's flank,
    axis along the travel, has its holder behind it on the face it has just cut)."""
    rows = straight(TOP + 3.0, axis=axis, y=y, x=x)
    rep = check_path(rows, box, Cutter(placement=placement))
    assert rep.ok and rep.max_penetration < 1e-4
    assert not rep.holder_clear and len(rep.holder_rows) == len(rows)
    assert rep.holder_penetration.max() == pytest.approx(11.0 - 3.0, abs=0.05)
    assert not bool(rep)


def test_buried_cutter_is_a_deep_gouge(box):
    rep = check_path(straight(TOP - 6.0), box, END)
    assert len(rep.deep_rows) == 9 and rep.max_penetration >= 4.0


def test_link_moves_between_rows_are_checked(box):
    """Two rows in the air whose straight move cuts through the box: the move is flagged."""
    p = RobotPath(position=[[-40.0, 0, 0], [40.0, 0, 0]], axis=[[0, 0, 1.0]] * 2,
                  normal=[[0, 0, 1.0]] * 2, feed=[10.0] * 2, burr_id=[-1, 0], pass_no=[0, 1],
                  kind=["link", "cut"])
    rep = check_path(p, box, END, holder=False)
    assert rep.penetration[0] == 0.0 and rep.penetration[1] > 1.0


def test_dense_poses_respect_step_and_angle():
    pos = np.array([[0.0, 0, 0], [1.0, 0, 0], [1.0, 0, 0]])
    ax = np.array([[0, 0, 1.0], [0, 0, 1.0], [math.sin(0.1), 0, math.cos(0.1)]])
    p, a, row = dense_poses(pos, ax, dense_step=0.25, dense_angle_deg=1.0)
    assert row.tolist() == [0] + [1] * 4 + [2] * 6
    np.testing.assert_allclose(p[-1], pos[-1]) and np.testing.assert_allclose(a[-1], ax[-1])
    gap = np.linalg.norm(np.diff(p, axis=0), axis=1)
    turn = np.degrees(np.arccos(np.clip(np.sum(a[:-1] * a[1:], axis=1), -1, 1)))
    assert gap.max() <= 0.25 + 1e-12 and turn.max() <= 1.0 + 1e-9


def test_open_mesh_is_refused(box):
    opened = box.copy()
    opened.update_faces(np.arange(len(opened.faces)) != 0)
    with pytest.raises(DataError, match="not watertight"):
        check_path(straight(TOP), opened, END)
