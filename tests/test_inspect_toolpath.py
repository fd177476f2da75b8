"""inspect writes the robot's tool path (issue 15 req. 1, 3, 5): toolpath.csv, its checks, the report."""
import csv
import json

import numpy as np
import pytest
from inspect_cases import case

from deburr_lab.cli import main
from deburr_lab.inspect import inspect
from deburr_lab.inspect.toolpath import burr_spans, plan_toolpath
from deburr_lab.paths import data_file
from deburr_lab.robot.build import PathOptions, place_span
from deburr_lab.robot.path import read_toolpath_csv
from deburr_lab.robot.tool import Cutter

#: Issue 15 req. 1, exact and in this order.
COLUMNS = ["x", "y", "z", "i", "j", "k", "nx", "ny", "nz", "feed_mm_s", "burr_id", "pass", "s_mm",
           "kind"]
KINDS = {"approach", "lead_in", "cut", "lead_out", "retract", "link"}
IDENTITY = tuple(np.eye(4).ravel())
# non-default values of every path option of req. 2, so that each is seen to reach the path
OPTIONS = ["--placement", "end", "--tool-radius", "2.5", "--step", "0.5", "--max-depth", "0.5",
           "--feed", "20", "--feed-min", "4", "--clearance", "3", "--lead-radius", "1.5",
           "--max-tilt-rate", "4", "--gouge-tol", "0.02"]
# The module fixture below is two whole CLI inspect runs (about a minute of CPU each, mostly the
# collision checks); pytest-xdist builds a module fixture in every worker that gets one of its
# tests, so the tests that use it go to one worker (`make test` runs `--dist loadgroup`).
ONE_WORKER = pytest.mark.xdist_group("inspect_toolpath_two_runs")


@pytest.fixture(scope="module")
def small_scan(tmp_path_factory):
    """60 profiles of the featuretype part with its planted burrs (inspect_cases), already in the
    CAD frame (--init identity)."""
    sim = case(n_profiles=60, pose=IDENTITY)
    path = tmp_path_factory.mktemp("scan") / "part.npz"
    np.savez(path, x=sim.scan.x, z=np.where(sim.scan.valid, sim.scan.z, np.nan), y=sim.scan.y)
    return path


@pytest.fixture(scope="module")
def two_runs(small_scan, tmp_path_factory):
    base = tmp_path_factory.mktemp("out")
    outs = [base / "a", base / "b"]
    ref = str(data_file("cad", "featuretype.STL"))
    for out in outs:
        assert main(["inspect", str(small_scan), "--reference", ref, "--out", str(out),
                     "--init", "identity", "--quiet", *OPTIONS]) == 0
    return outs


def _rows(path):
    with open(path) as fh:
        return list(csv.reader(fh))


@ONE_WORKER
def test_toolpath_csv_has_the_exact_columns_and_covers_every_burr(two_runs):
    out = two_runs[0]
    rows = _rows(out / "toolpath.csv")
    assert rows[0] == COLUMNS
    path = read_toolpath_csv(out / "toolpath.csv")
    assert set(path.kind) <= KINDS and {"approach", "cut", "retract"} <= set(path.kind)
    np.testing.assert_allclose(np.linalg.norm(path.axis, axis=1), 1.0, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(path.normal, axis=1), 1.0, atol=1e-6)
    assert np.all(np.diff(path.s) >= 0)
    burrs = {int(r[0]) for r in _rows(out / "burrs.csv")[1:]}
    summary = json.loads((out / "toolpath.json").read_text())
    cut = set(np.unique(path.burr_id[path.is_cut]).tolist())
    assert len(burrs) == summary["n_burrs"] >= 2
    assert cut | set(summary["burrs_skipped_gouge"]) == burrs      # every burr: cut or listed
    # air moves between two burrs carry -1, every other row its burr
    kind = np.asarray(path.kind)
    assert np.all(kind[path.burr_id == -1] == "link")
    change = np.flatnonzero(path.burr_id[1:] != path.burr_id[:-1]) + 1
    assert np.all((path.burr_id[change] == -1) | (path.burr_id[change - 1] == -1))


@ONE_WORKER
def test_path_options_reach_the_path(two_runs):
    path = read_toolpath_csv(two_runs[0] / "toolpath.csv")
    summary = json.loads((two_runs[0] / "toolpath.json").read_text())
    assert summary["placement"] == "end" and summary["tool_radius_mm"] == 2.5
    assert summary["gouge_tol_mm"] == 0.02
    opts = summary["options"]
    assert (opts["step"], opts["max_depth"], opts["feed"], opts["feed_min"], opts["clearance"],
            opts["lead_radius"], opts["max_tilt_rate"]) == (0.5, 0.5, 20.0, 4.0, 3.0, 1.5, 4.0)
    cut = path.is_cut
    assert np.all(path.feed[cut] <= 20.0 + 1e-9) and np.all(path.feed[cut] >= 4.0 - 1e-9)
    same = cut[1:] & cut[:-1] & (path.pass_no[1:] == path.pass_no[:-1]) \
        & (path.burr_id[1:] == path.burr_id[:-1])
    # --step 0.5 is the contact spacing: the TCPs of one pass follow it (wider where the pass
    # is offset outward over a convex edge, and where a contact's pose is a flank or across one
    # (robot.poses) standing r = 2.5 mm off a bend: up to (1 + r / R) times the step)
    steps = np.linalg.norm(np.diff(path.position, axis=0), axis=1)[same]
    assert 0.45 <= np.median(steps) <= 0.5 + 1e-3 and steps.max() <= 0.5 * 1.25
    # --max-tilt-rate 4 (deg per mm of contact travel) over 0.5 mm contact steps: at most 2
    # degrees of axis turn between rows (the end placement's axis: the smoothed normal)
    turn = np.degrees(np.arccos(np.clip(np.sum(path.axis[1:] * path.axis[:-1], axis=1), -1, 1)))
    assert 0.0 < turn[same].max() <= 4.0 * 0.5 + 0.01
    # --max-depth 0.5 and a 1 mm bead: that burr is cut in more than one pass
    assert max(len(np.unique(path.pass_no[cut & (path.burr_id == b)]))
               for b in np.unique(path.burr_id[cut])) >= 2


@ONE_WORKER
def test_toolpath_files_are_byte_stable_and_in_the_report(two_runs):
    a, b = two_runs
    names = sorted(p.name for p in a.iterdir())
    assert {"toolpath.csv", "toolpath.json", "toolpath_3d.png", "toolpath_coverage.png",
            "toolpath_scene_path.vtp", "toolpath_scene.html"} <= set(names)
    for name in names:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    page = (a / "report.html").read_text()
    summary = json.loads((a / "toolpath.json").read_text())
    assert "toolpath_3d.png" in page and "largest penetration of the part" in page
    assert "<a href='toolpath_scene.html'>" in page             # the interactive 3D scene
    assert "shank/holder collisions" in page and "measured burr (scan points) cut" in page
    g = summary["gouge"]
    assert g["poses"] > len(read_toolpath_csv(a / "toolpath.csv"))    # moves were interpolated
    # the path as written was checked after trimming the contacts that gouged: none left
    assert g["ok"] and g["gouge_rows"] == 0 and g["max_penetration_mm"] <= 0.02
    assert f"{g['max_penetration_mm'] * 1000:.2f} µm" in page


@ONE_WORKER
def test_bad_path_option_is_one_line_exit_2(small_scan, tmp_path, capsys):
    code = main(["inspect", str(small_scan), "--reference", str(data_file("cad", "featuretype.STL")),
                 "--out", str(tmp_path / "x"), "--init", "identity", "--tool-radius", "0"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "--tool-radius" in err[0]
    assert not (tmp_path / "x").exists()


def test_flank_default_puts_the_axis_along_the_burr():
    """The brief's flank (Fig. 7b) on inspect's own burr spans: the axis follows the burr's
    direction (it leaves the section plane), in the contact's tangent plane, TCP = p + r n -
    flank_shift a; the path's cut rows use those axes."""
    sim = case(n_profiles=60, pose=IDENTITY)
    res = inspect(sim.points, sim.reference, init="identity", rng=0)
    tool = Cutter()
    line = [s for s in burr_spans(res, tool) if s.kind == "line"]
    assert line, "the beads are line burrs"
    for span in line:
        axis, placed = place_span(span, tool, None)
        t = span.direction - np.sum(span.direction * placed, axis=1, keepdims=True) * placed
        t /= np.linalg.norm(t, axis=1, keepdims=True)
        np.testing.assert_allclose(np.abs(np.sum(axis * t, axis=1)), 1.0, atol=1e-9)
        np.testing.assert_allclose(np.sum(axis * placed, axis=1), 0.0, atol=1e-9)
        tcp = tool.tcp(span.contact, placed, axis)
        np.testing.assert_allclose(tcp, span.contact + 3.0 * placed - 3.0 * axis, atol=1e-9)
    path = plan_toolpath(res, tool, PathOptions(max_tilt_rate=None), check=False).path
    cut = path.is_cut & np.isin(path.burr_id, [s.burr_id for s in line])
    np.testing.assert_allclose(np.sum(path.axis[cut] * path.normal[cut], axis=1), 0.0, atol=1e-6)


def test_a_golden_scan_is_checked_against_the_solid_under_its_surface():
    """A golden scan has no mesh: the path is checked against the closed height field under it.
    Known answers on a 20 x 10 mm plate at z = 2 with a 1 mm step up for x > 0."""
    from deburr_lab.inspect.toolpath import heightfield_solid

    x, y = np.meshgrid(np.arange(-10.0, 10.0, 0.1), np.arange(-5.0, 5.0, 0.1))
    z = np.where(x > 0, 3.0, 2.0)
    solid = heightfield_solid(np.column_stack([x.ravel(), y.ravel(), z.ravel()]), cell=0.1)
    assert solid.is_watertight and solid.volume > 0
    inside = solid.contains([[-5.0, 0.0, 1.9], [5.0, 0.0, 2.9]])
    outside = solid.contains([[-5.0, 0.0, 2.1], [5.0, 0.0, 3.1], [15.0, 0.0, 1.0]])
    assert inside.all() and not outside.any()


def test_edge_contacts_sit_on_the_faces_intersection():
    """A contact 0.09 mm onto the top face of a square edge (where the feet of a faint bead's
    points put it) is moved onto the edge: the roll pass on the front face would otherwise sit
    0.09 mm inside the front face (and gouged the part by its whole radius through inspect).
    Known answer: a 40 x 20 x 10 mm box, edge at y = -10, z = 5; bisector at 45 degrees."""
    import trimesh

    from deburr_lab.inspect.reference import MeshReference
    from deburr_lab.inspect.toolpath import _edge_bisectors

    ref = MeshReference(trimesh.creation.box(extents=(40.0, 20.0, 10.0)))
    x = np.linspace(-10.0, 10.0, 5)
    contact = np.column_stack([x, np.full(5, -10.0 + 0.09), np.full(5, 5.0)])
    bisector, roll, edge = _edge_bisectors(ref, contact, np.tile([0, 0, 1.0], (5, 1)),
                                           np.tile([1.0, 0, 0], (5, 1)))
    np.testing.assert_allclose(roll, 45.0, atol=0.5)
    np.testing.assert_allclose(bisector, np.tile([0, -np.sqrt(0.5), np.sqrt(0.5)], (5, 1)),
                               atol=1e-6)
    np.testing.assert_allclose(edge, np.column_stack([x, np.full(5, -10.0), np.full(5, 5.0)]),
                               atol=1e-6)
