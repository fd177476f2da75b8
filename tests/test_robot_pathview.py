"""Seeing a tool path (issue 15 req. 5): the path explorer steps along rows; the 3D view renders."""
import numpy as np
import pytest
import trimesh

from deburr_lab.robot.build import build_toolpath
from deburr_lab.robot.path import BurrSpan
from deburr_lab.robot.tool import Cutter
from deburr_lab.viz.explorer import PathExplorer
from deburr_lab.viz.pathview import path_plotter, row_text, section_frame, travel_directions


@pytest.fixture(scope="module")
def plate_path():
    """Two straight burrs on the top face (z = 0) of a 60 x 40 x 10 mm block, end placement."""
    box = trimesh.creation.box(extents=[60.0, 40.0, 10.0])
    box.apply_translation([0.0, 0.0, -5.0])
    x = np.linspace(-20.0, 0.0, 21)
    spans = [BurrSpan(np.column_stack([x, np.full_like(x, y), 0 * x]), [[0, 0, 1.0]] * len(x),
                      [[1.0, 0, 0]] * len(x), 0.3, 0.1, burr_id=b)
             for b, y in ((0, -10.0), (1, 10.0))]
    return box, build_toolpath(spans, Cutter(placement="end"))


def test_section_frame_is_right_handed_with_the_travel_as_its_normal():
    frame = section_frame([1.0, 2.0, 3.0], [0.0, 2.0, 0.0], [0.0, 0.3, 1.0])
    u, t, w = frame[:3]
    np.testing.assert_allclose(t, [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(w, [0, 0, 1], atol=1e-12)       # the normal made normal to t
    np.testing.assert_allclose(np.cross(t, w), u, atol=1e-12)
    d = travel_directions([[0, 0, 0], [0, 0, 0], [2.0, 0, 0]])
    np.testing.assert_allclose(d, [[1, 0, 0]] * 3, atol=1e-12)  # a row that does not move


def test_explorer_steps_along_the_path(plate_path):
    box, path = plate_path
    ex = PathExplorer(path, mesh=box, with_3d=False)
    assert path.kind[ex.row] == "cut" and path.burr_id[ex.row] == 0    # starts on the first cut
    first = ex.widgets["figure"].value
    assert first[:8] == b"\x89PNG\r\n\x1a\n"
    ex.next_burr()
    assert path.burr_id[ex.row] == 1 and path.kind[ex.row] == "cut"
    assert path.kind[ex.row - 1] != "cut"                              # the burr's first cut row
    assert ex.widgets["figure"].value != first
    info = row_text(path, ex.row)
    assert info["burr_id"] == 1 and info["kind"] == "cut"
    assert f"x {path.position[ex.row, 0]:.3f}" in ex.widgets["info"].value
    ex.widgets["row"].value = 0                                        # the slider drives it
    assert "approach" in ex.widgets["info"].value


def test_3d_view_renders_the_cutter_at_a_row(plate_path):
    box, path = plate_path
    p = path_plotter(box, path, row=int(np.flatnonzero(path.is_cut)[0]), window_size=(320, 240),
                     focus_on="cutter")
    try:
        img = p.screenshot(return_img=True)
    finally:
        p.close()
    assert img.shape[:2] == (240, 320)
    assert len(np.unique(img.reshape(-1, img.shape[-1]), axis=0)) > 10   # not a blank image
    ex = PathExplorer(path, mesh=box, with_3d=True, window_size=(320, 240))
    assert ex.widgets["figure"].value[:4] == b"\x89PNG"
