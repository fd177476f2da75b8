"""deburr_lab.robot.export: every format's conventions and a round trip through base and tool."""
import math
import warnings

import numpy as np
import pytest

from deburr_lab.errors import DataError
from deburr_lab.robot.build import build_toolpath
from deburr_lab.robot.export import (
    FORMATS,
    export_program,
    gcode,
    krl,
    rapid,
    read_program,
    urscript,
)
from deburr_lab.robot.export.frames import matrix_from_abc, parse_pose, pose_matrix, tool_frames
from deburr_lab.robot.path import BurrSpan
from deburr_lab.robot.tool import Cutter

EXT = {"krl": ".src", "rapid": ".mod", "urscript": ".script", "gcode": ".MPF"}
BASE = "250,-400,620,35,-15,170"
TOOL = "1.5,-2,180,0,-90,0"


def wavy_path(placement="flank"):
    """Two burrs on a curved, tilting surface (axes in every direction), one of two passes."""
    t = np.linspace(0.0, 1.0, 41)
    contact = np.column_stack([40 * t, 10 * np.sin(3 * t), 5 * t ** 2])
    normal = np.column_stack([0.4 * np.cos(5 * t), -0.5 * np.sin(4 * t), np.ones_like(t)])
    a = BurrSpan(contact, normal, np.gradient(contact, axis=0), 1.5 + 0.2 * np.sin(7 * t),
                 0.2 + 0 * t, burr_id=0)
    b = BurrSpan(contact + [0, 30, 0], [[0.1, 0, -1.0]] * 41, np.gradient(contact, axis=0),
                 0.4, 0.1, burr_id=1)
    return build_toolpath([a, b], Cutter(placement=placement))


@pytest.fixture(scope="module", params=["flank", "end"])
def path(request):
    return wavy_path(request.param)


def _angle_deg(a, b):
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=1), -1.0, 1.0)))


@pytest.mark.parametrize("fmt", sorted(FORMATS))
@pytest.mark.parametrize("max_lines", [None, 120])
def test_round_trip_through_base_and_tool(path, fmt, max_lines, tmp_path):
    """Parse what was written and compare with the CSV: positions 0.001 mm, axes 0.01 deg."""
    base, tool = parse_pose(BASE), parse_pose(TOOL)
    files = export_program(path, fmt, tmp_path / f"deburr{EXT[fmt]}", base=base, tool=tool,
                           max_lines=max_lines, speed=150.0)
    if max_lines:
        assert len(files) > 2
        assert all(len(f.read_text().splitlines()) <= max_lines for f in files)
    got = read_program(fmt, files[0])
    assert len(got["position"]) == len(path)
    inv = np.linalg.inv(base)
    pos = got["position"] @ inv[:3, :3].T + inv[:3, 3]
    assert np.abs(pos - path.position).max() <= 1e-3
    if fmt == "gcode":
        axis = got["axis"] @ inv[:3, :3].T
    else:
        R = np.einsum("ij,njk->nik", inv[:3, :3], got["rotation"])
        axis = -R[:, :, 2]
        x_rule = tool_frames(path.position, path.axis, path.is_cut)[:, :, 0]
        assert _angle_deg(R[:, :, 0], x_rule).max() <= 0.01
        np.testing.assert_allclose(got["tool"], tool, atol=1e-6)
    assert _angle_deg(axis, path.axis).max() <= 0.01
    air = np.isin(path.kind, ["approach", "retract", "link"])
    np.testing.assert_allclose(got["speed"], np.where(air, 150.0, path.feed), atol=1e-3)


@pytest.mark.parametrize("fmt", sorted(FORMATS))
def test_same_path_same_bytes(fmt, tmp_path):
    p = wavy_path()
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    a = export_program(p, fmt, tmp_path / "a" / f"deburr{EXT[fmt]}", max_lines=200)
    b = export_program(p, fmt, tmp_path / "b" / f"deburr{EXT[fmt]}", max_lines=200)
    assert len(a) == len(b) > 1
    assert [f.read_bytes() for f in a] == [f.read_bytes() for f in b]


def test_kuka_abc_are_intrinsic_zyx_degrees():
    """A, B, C = 30, 20, 10 is R = Rz(30) Ry(20) Rx(10) (KUKA: rotate about Z, new Y, new X)."""
    def rot(axis, deg):
        c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
        i, j = [(1, 2), (2, 0), (0, 1)][axis]
        m = np.eye(3)
        m[i, i] = m[j, j] = c
        m[i, j], m[j, i] = -s, s
        return m

    R = rot(2, 30) @ rot(1, 20) @ rot(0, 10)
    np.testing.assert_allclose(matrix_from_abc(30, 20, 10), R, atol=1e-12)
    line = krl.move(_move(R), None)[-1]
    assert "A 30.00000, B 20.00000, C 10.00000" in line


def _move(R, pos=(100.0, 0.0, 50.0)):
    from deburr_lab.robot.export import Move

    return Move(np.asarray(pos, float), R, 20.0)


def test_rapid_quaternion_order_is_w_x_y_z():
    R = matrix_from_abc(90, 0, 0)                         # 90 deg about z
    line = rapid.move(_move(R), None)[0]
    h = math.sqrt(0.5)
    assert f"[{h:.8f},0.00000000,0.00000000,{h:.8f}]" in line


def test_urscript_is_metres_and_a_rotation_vector():
    R = matrix_from_abc(0, 0, 90)                         # 90 deg about x
    line = urscript.move(_move(R, (100.0, -20.0, 50.0)), None)[0]
    assert "p[0.1000000, -0.0200000, 0.0500000, 1.5707963, 0.0000000, 0.0000000]" in line
    assert "v=0.020000" in line


def test_gcode_tool_vector_points_into_the_spindle():
    """Siemens: 'A3, B3, C3 ... the vector points towards the tool adapter' = the CSV's axis."""
    R = np.diag([1.0, -1.0, -1.0])                        # approach -z: the tool axis is +z
    line = gcode.move(_move(R), None)[0]
    assert "A3=0.0000000 B3=0.0000000 C3=1.0000000" in line and "F1200.000" in line


def test_tool_frame_rule_x_along_travel_then_no_spin():
    p = wavy_path("end")
    R = tool_frames(p.position, p.axis, p.is_cut)
    np.testing.assert_allclose(R[:, :, 2], -p.axis, atol=1e-12)
    np.testing.assert_allclose(np.einsum("nij,nik->njk", R, R), np.tile(np.eye(3), (len(p), 1, 1)),
                               atol=1e-12)
    assert np.all(np.linalg.det(R) > 0.999)
    first = np.flatnonzero(p.is_cut)[0]
    travel = p.position[first + 1] - p.position[first]
    travel -= (travel @ p.axis[first]) * p.axis[first]
    assert _angle_deg(R[first:first + 1, :, 0], (travel / np.linalg.norm(travel))[None])[0] < 1e-9
    # from row to row the frame turns only as far as its axis does: no spin about the axis
    rel = np.einsum("nji,njk->nik", R[:-1], R[1:])
    turn = np.degrees(np.arccos(np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1, 1)))
    np.testing.assert_allclose(turn, _angle_deg(p.axis[:-1], p.axis[1:]), atol=1e-5)


def test_gimbal_lock_rows_export_without_warnings(tmp_path):
    """Tool x vertical (B = -90 in KUKA angles): the angles are not unique, the pose still is."""
    n = 5
    contact = np.column_stack([np.zeros(n), np.linspace(0, 4, n), np.zeros(n)])
    span = BurrSpan(contact, [[1.0, 0, 0]] * n, [[0, 0, 1.0]] * n, 0.3, 0.1)
    p = build_toolpath([span], Cutter(placement="end"), order=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        files = export_program(p, "krl", tmp_path / "g.src")
    got = read_program("krl", files[0])
    assert _angle_deg(-got["rotation"][:, :, 2], p.axis).max() <= 0.01


def test_export_refuses_bad_options(path, tmp_path):
    with pytest.raises(DataError, match="unknown format"):
        export_program(path, "fanuc", tmp_path / "x.ls")
    with pytest.raises(DataError, match="--max-lines must be at least"):
        export_program(path, "krl", tmp_path / "x.src", max_lines=5)
    with pytest.raises(DataError, match="--speed"):
        export_program(path, "krl", tmp_path / "x.src", speed=-1.0)
    with pytest.raises(DataError, match="x,y,z,a,b,c"):
        parse_pose("1,2", "--base")
    np.testing.assert_allclose(pose_matrix([1, 2, 3])[:3, 3], [1, 2, 3])
    assert not list(tmp_path.iterdir())
