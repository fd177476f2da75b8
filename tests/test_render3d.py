"""3D views render off screen on a machine without a display, without VTK's X11 warnings."""
import os
import subprocess
import sys

import pytest

SCRIPT = """
from deburr_lab.sim.synthetic import make_sweep, to_scan
from deburr_lab.viz.explorer import render_scan3d
scan = to_scan(make_sweep("line", 4, n_points=200, burrs=1, rng=0))
image = render_scan3d(scan).screenshot(return_img=True)
print("rendered", image.shape)
"""


@pytest.mark.parametrize("display", [None, ":999"])
def test_offscreen_render_has_no_x_server_warning(display):
    # Without $DISPLAY (CI, a headless lab) and with a DISPLAY that leads nowhere: VTK's X11
    # window prints "bad X server connection" unless the render goes through viz.render3d.pyvista.
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "PYVISTA_OFF_SCREEN")}
    if display:
        env["DISPLAY"] = display
    out = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "rendered" in out.stdout
    assert "x server" not in out.stderr.lower(), out.stderr[-2000:]
