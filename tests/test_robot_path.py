"""deburr_lab.robot.path and .tool: the tool-path CSV contract, validation, the Fig. 7 placements."""
import doctest
import importlib

import numpy as np
import pytest

from deburr_lab.errors import DataError
from deburr_lab.robot.build import build_toolpath, place_span
from deburr_lab.robot.path import COLUMNS, KINDS, BurrSpan, RobotPath, read_toolpath_csv
from deburr_lab.robot.tool import Cutter

# Issue 15 requirement 1, in its words: "columns x,y,z (TCP ...), i,j,k (unit tool axis ...),
# nx,ny,nz (unit contact normal), feed_mm_s, burr_id (-1 for moves between burrs), pass, s_mm
# (arc length), kind (approach, lead_in, cut, lead_out, retract, link)".
ISSUE_COLUMNS = ("x", "y", "z", "i", "j", "k", "nx", "ny", "nz", "feed_mm_s", "burr_id", "pass",
                 "s_mm", "kind")
ISSUE_KINDS = ("approach", "lead_in", "cut", "lead_out", "retract", "link")

ROBOT_MODULES = ["tool", "path", "modifiers", "build", "collision", "removal", "export",
                 "export.frames", "export.krl", "export.rapid", "export.urscript",
                 "export.gcode"]


@pytest.mark.parametrize("name", ROBOT_MODULES)
def test_docstring_examples_run(name):
    module = importlib.import_module(f"deburr_lab.robot.{name}")
    result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0


def line_span(n=21, length=10.0, height=0.5, burr_id=0, y=0.0, normal=(0.0, 0.0, 1.0)):
    x = np.linspace(0.0, length, n)
    contact = np.column_stack([x, np.full(n, y), np.zeros(n)])
    return BurrSpan(contact, np.tile(normal, (n, 1)), np.tile([1.0, 0, 0], (n, 1)),
                    np.full(n, height), np.full(n, 0.2), burr_id=burr_id)


@pytest.fixture
def path():
    return build_toolpath([line_span(), line_span(burr_id=1, y=20.0, height=1.5)],
                          Cutter(placement="end"))


def test_columns_and_kinds_are_the_issue_contract():
    assert COLUMNS == ISSUE_COLUMNS and KINDS == ISSUE_KINDS


def test_csv_round_trip_and_byte_stable(path, tmp_path):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    path.to_csv(a)
    path.to_csv(b)
    assert a.read_bytes() == b.read_bytes()
    assert a.read_text().splitlines()[0] == ",".join(ISSUE_COLUMNS)
    back = read_toolpath_csv(a)
    assert len(back) == len(path)
    np.testing.assert_allclose(back.position, path.position, atol=1e-6)
    np.testing.assert_allclose(back.axis, path.axis, atol=1e-8)
    np.testing.assert_allclose(back.normal, path.normal, atol=1e-8)
    np.testing.assert_allclose(back.s, path.s, atol=1e-6)
    assert back.kind.tolist() == path.kind.tolist()
    assert back.burr_id.tolist() == path.burr_id.tolist()
    assert back.pass_no.tolist() == path.pass_no.tolist()


def test_s_is_the_tcp_arc_length(path):
    step = np.linalg.norm(np.diff(path.position, axis=0), axis=1)
    np.testing.assert_allclose(path.s, np.concatenate([[0.0], np.cumsum(step)]), atol=1e-12)


def _rows(tmp_path, path):
    f = tmp_path / "ok.csv"
    path.to_csv(f)
    return f.read_text().splitlines()


def _write(tmp_path, lines, name="bad.csv"):
    f = tmp_path / name
    f.write_text("\n".join(lines) + "\n")
    return f


def _set_cell(line, column, value):
    cells = line.split(",")
    cells[COLUMNS.index(column)] = value
    return ",".join(cells)


@pytest.mark.parametrize("edit, message", [
    (lambda L: [], "empty file"),
    (lambda L: L[:1], "header only"),
    (lambda L: ["x,y,z"] + L[1:], "line 1: header must be exactly"),
    (lambda L: L[:3] + [L[3] + ",7"] + L[4:], "line 4: 15 cells"),
    (lambda L: L[:3] + [_set_cell(L[3], "y", "abc")] + L[4:], "line 4, column y: not a number"),
    (lambda L: L[:3] + [_set_cell(L[3], "x", "nan")] + L[4:], "line 4: NaN or inf in x"),
    (lambda L: L[:3] + [_set_cell(L[3], "k", "1.1")] + L[4:], "line 4: tool axis i,j,k is not a unit"),
    (lambda L: L[:3] + [_set_cell(L[3], "nz", "0.5")] + L[4:], "line 4: normal nx,ny,nz is not a unit"),
    (lambda L: L[:3] + [_set_cell(L[3], "kind", "plunge")] + L[4:], "line 4: unknown kind 'plunge'"),
    (lambda L: L[:3] + [_set_cell(L[3], "burr_id", "1.5")] + L[4:], "column burr_id: not an integer"),
    (lambda L: L[:3] + [_set_cell(L[3], "feed_mm_s", "0")] + L[4:], "line 4: feed_mm_s must be > 0"),
    (lambda L: [L[0]] + [_set_cell(r, "kind", "link") for r in L[1:]], "no cut rows"),
])
def test_bad_csv_is_a_data_error_naming_file_and_line(path, tmp_path, edit, message):
    bad = _write(tmp_path, edit(_rows(tmp_path, path)))
    with pytest.raises(DataError) as err:
        read_toolpath_csv(bad)
    assert err.value.path == str(bad)
    assert message in err.value.message


def test_binary_junk_is_a_data_error(tmp_path):
    f = tmp_path / "junk.csv"
    f.write_bytes(b"\x89PNG\x00\xff")
    with pytest.raises(DataError, match="not a text CSV"):
        read_toolpath_csv(f)


def test_validate_rejects_a_path_without_cut_rows():
    p = RobotPath(position=[[0, 0, 0.0]], axis=[[0, 0, 1.0]], normal=[[0, 0, 1.0]], feed=[1.0],
                  burr_id=[-1], pass_no=[0], kind=["link"])
    with pytest.raises(DataError, match="no cut rows"):
        p.validate()


def test_burr_span_checks_its_arrays():
    with pytest.raises(DataError, match="NaN"):
        BurrSpan([[0, 0, np.nan]], [[0, 0, 1.0]], [[1.0, 0, 0]], [0.1], [0.1])
    with pytest.raises(DataError, match="zero normal"):
        BurrSpan([[0, 0, 0.0]], [[0, 0, 0.0]], [[1.0, 0, 0]], [0.1], [0.1])
    with pytest.raises(DataError, match=">= 0"):
        BurrSpan([[0, 0, 0.0]], [[0, 0, 1.0]], [[1.0, 0, 0]], [-0.1], [0.1])
    span = line_span()
    rev = span.reversed()
    np.testing.assert_array_equal(rev.contact, span.contact[::-1])
    # the edge's orientation (direction) stays: it fixes the flank's side in space
    np.testing.assert_array_equal(rev.direction, span.direction[::-1])


def test_flank_placement_is_fig7b():
    """The brief's Fig. 7b: axis along the path (the contour direction), centre r along n, the
    contact flank_shift up the flutes; the section plane cuts the cutter in the paper's circle."""
    tool = Cutter(radius=3.0, flank_shift=2.0)
    rng = np.random.default_rng(5)
    n = rng.normal(size=(50, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    t = rng.normal(size=(50, 3))
    p = rng.normal(size=(50, 3))
    tcp, axis = tool.place(p, n, t)
    np.testing.assert_allclose(np.linalg.norm(axis, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.sum(axis * n, axis=1), 0.0, atol=1e-12)   # in the tangent plane
    t_tan = t - np.sum(t * n, axis=1, keepdims=True) * n
    t_tan /= np.linalg.norm(t_tan, axis=1, keepdims=True)
    np.testing.assert_allclose(axis, t_tan, atol=1e-12)                     # along the travel
    np.testing.assert_allclose(tcp, p + 3.0 * n - 2.0 * axis, atol=1e-12)
    # the section plane through p (normal to the travel) holds the circle's centre p + r n
    np.testing.assert_allclose(np.sum((tcp + 2.0 * axis - p) * t_tan, axis=1), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(tcp + 2.0 * axis - p, axis=1), 3.0, atol=1e-12)
    np.testing.assert_allclose(Cutter(side=-1).axes(n, t), -axis, atol=1e-12)


def test_across_placement_is_the_in_plane_variant():
    """Axis in the section plane (n x t), across the travel; same TCP rule."""
    tool = Cutter(radius=3.0, flank_shift=2.0, placement="across")
    rng = np.random.default_rng(6)
    n = rng.normal(size=(50, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    t = rng.normal(size=(50, 3))
    p = rng.normal(size=(50, 3))
    tcp, axis = tool.place(p, n, t)
    np.testing.assert_allclose(np.sum(axis * n, axis=1), 0.0, atol=1e-12)
    t_tan = t - np.sum(t * n, axis=1, keepdims=True) * n
    np.testing.assert_allclose(np.sum(axis * t_tan, axis=1), 0.0, atol=1e-12)  # across the travel
    np.testing.assert_allclose(tcp, p + 3.0 * n - 2.0 * axis, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(tcp + 2.0 * axis - p, axis=1), 3.0, atol=1e-12)
    flipped = Cutter(side=-1, placement="across").axes(n, t)
    np.testing.assert_allclose(flipped, -axis, atol=1e-12)


def test_flank_axis_is_the_sweeps_axis():
    """robot's flank and sweep's flank agree: spans_from_sweep takes the sweep's axis as the
    direction, and the flank puts the tool axis along it."""
    t = np.column_stack([np.cos(np.linspace(0, 1, 20)), np.sin(np.linspace(0, 1, 20)),
                         np.zeros(20)])
    n = np.tile([0.0, 0.0, 1.0], (20, 1))
    span = BurrSpan(np.cumsum(t, axis=0), n, t, np.full(20, 0.2), np.full(20, 0.1))
    axis, placed = place_span(span, Cutter(), None)
    np.testing.assert_allclose(axis, t, atol=1e-12)
    np.testing.assert_allclose(placed, n, atol=1e-12)


def test_a_span_placement_overrides_the_cutters():
    x = np.linspace(0.0, 4.0, 9)
    span = BurrSpan(np.column_stack([x, 0 * x, 0 * x]), [[0, 0, 1.0]] * 9, [[1.0, 0, 0]] * 9,
                    0.3, 0.1, placement="end")
    path = build_toolpath([span], Cutter(placement="flank"))
    np.testing.assert_allclose(path.axis[path.is_cut], [[0, 0, 1.0]] * path.n_cut, atol=1e-12)
    np.testing.assert_allclose(path.position[path.is_cut][:, 2], 0.0, atol=1e-12)
    with pytest.raises(DataError, match="placement"):
        BurrSpan([[0, 0, 0.0]], [[0, 0, 1.0]], [[1.0, 0, 0]], 0.1, 0.1, placement="side")


def test_end_placement_is_fig7a():
    tool = Cutter(placement="end")
    tcp, axis = tool.place([[1.0, 2.0, 3.0]], [[0.0, 0.6, 0.8]], [[1.0, 0, 0]])
    np.testing.assert_allclose(tcp, [[1.0, 2.0, 3.0]])
    np.testing.assert_allclose(axis, [[0.0, 0.6, 0.8]])


def test_cutter_rejects_bad_geometry():
    with pytest.raises(DataError, match="placement"):
        Cutter(placement="sideways")
    with pytest.raises(DataError, match="radius"):
        Cutter(radius=0.0)
    with pytest.raises(DataError, match="stick_out"):
        Cutter(stick_out=5.0)
    with pytest.raises(DataError, match="along the normal"):
        Cutter().axes([[0, 0, 1.0]], [[0, 0, 1.0]])
