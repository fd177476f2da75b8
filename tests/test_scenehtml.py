"""The interactive HTML scene (issue 15 req. 5): offline, byte-stable, and the scene it shows."""
import base64
import io
import json
import re
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from deburr_lab.viz import render3d
from deburr_lab.viz.scenehtml import available, scene_html


def test_trame_vtk_is_installed():
    # environment.txt pins it; without it inspect writes the .vtp files but no page
    assert available()

_SCRIPT = """
import sys
from deburr_lab.viz import render3d
from deburr_lab.viz.scenehtml import scene_html
pv = render3d.pyvista()
p = render3d.new_plotter((320, 240))
p.add_mesh(pv.Sphere(radius=2.0, theta_resolution=12, phi_resolution=10), color="tan")
p.add_mesh(pv.Line((0, 0, 0), (3, 3, 3), resolution=4), color="red", line_width=3)
p.camera_position = [(10.0, -10.0, 8.0), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0)]
sys.stdout.buffer.write(scene_html(p, title="two objects"))
p.close()
"""


def _page():
    return subprocess.run([sys.executable, "-c", _SCRIPT], check=True, capture_output=True).stdout


def _state(page):
    text = page.decode("utf-8")
    b64 = re.search(r'const base64Str = "([^"]+)"', text).group(1)
    with zipfile.ZipFile(io.BytesIO(base64.b64decode(b64))) as z:
        info = z.infolist()
        return info, json.loads(z.read("index.json"))


def test_same_scene_same_bytes_in_two_processes():
    # two processes place the VTK objects at different addresses and export at different
    # times; without renaming the objects and fixing the zip's date the pages differ
    a, b = _page(), _page()
    assert a == b
    info, _ = _state(a)
    assert [i.date_time for i in info] == [(1980, 1, 1, 0, 0, 0)]


def test_page_is_offline_and_carries_the_scene():
    page = _page()
    text = page.decode("utf-8")
    assert text.lower().startswith("<!doctype html>") and "<title>two objects</title>" in text
    # vtk.js is inlined: no script, style or data is fetched when the page opens
    assert not re.search(r"""<(script|link|img)[^>]+(src|href)=["']?(https?:)?//""", text)
    _, state = _state(page)
    scene = state["scene"]
    actors = [n for n in _nodes(scene) if n.get("type", "").endswith("Actor")]
    assert len(actors) == 2
    # the embedded point arrays are the two objects: the sphere of radius 2 and the line's
    # 4 + 1 points from (0, 0, 0) to (3, 3, 3)
    points = [np.frombuffer(base64.b64decode(h["content"]), "<f4").reshape(-1, 3)
              for h in state["hashes"].values() if h["vtk"] == "vtkPoints"]
    assert len(points) == 2
    sphere = max(points, key=len)
    line = min(points, key=len)
    np.testing.assert_allclose(np.linalg.norm(sphere, axis=1), 2.0, rtol=1e-6)
    np.testing.assert_allclose(line, np.linspace(0, 3, 5)[:, None].repeat(3, 1), atol=1e-6)
    camera = [n for n in _nodes(scene) if n.get("type", "").endswith("Camera")]
    assert camera and np.allclose(camera[0]["properties"]["position"], (10.0, -10.0, 8.0))


def _nodes(node):
    if isinstance(node, dict):
        yield node
        for v in node.values():
            yield from _nodes(v)
    elif isinstance(node, list):
        for v in node:
            yield from _nodes(v)


def test_the_plotter_still_renders_after_the_export():
    pv = render3d.pyvista()
    p = render3d.new_plotter((160, 120))
    p.add_mesh(pv.Cube(), color="tan")
    scene_html(p)
    image = p.screenshot(return_img=True)
    p.close()
    assert image.shape == (120, 160, 3) and image.std() > 0


def test_parallel_views_stay_parallel_and_two_exports_agree():
    # the house 3D views are parallel projections; trame-vtk's camera alone would open them in
    # perspective from the camera's distance (a speck in the middle of the page)
    pv = render3d.pyvista()
    p = render3d.new_plotter((200, 150))
    p.add_mesh(pv.Cube(x_length=20.0), color="tan")
    render3d.parallel_camera(p, (0.0, 0.0, 0.0), (1.0, -1.0, 1.0), (0.0, 0.0, 1.0), 30.0)
    first, second = scene_html(p), scene_html(p)
    p.close()
    assert first == second              # the second export is whole, not the changes since the first
    _, state = _state(first)
    camera = [n for n in _nodes(state["scene"]) if n.get("type", "").endswith("Camera")][0]
    assert camera["properties"]["parallelProjection"] is True
    assert camera["properties"]["parallelScale"] == pytest.approx(15.0)
