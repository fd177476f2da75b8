"""Per-contact tool poses that clear the part (issue 15 req. 3; robot.poses): known answers on a
machined channel, where one placement for the whole bead either collides or leaves it."""
import numpy as np
import pytest

from deburr_lab.robot.build import PathOptions, build_toolpath
from deburr_lab.robot.collision import check_path, distance_function
from deburr_lab.robot.modifiers import roll_normals
from deburr_lab.robot.path import BurrSpan
from deburr_lab.robot.poses import candidates, choose_poses
from deburr_lab.robot.removal import simulate_removal
from deburr_lab.robot.tool import Cutter

LENGTH = 60.0


def _u_channel(width):
    """A U-channel along x (0..60 mm): ribs y in [-6, 0] and [width, width + 6] up to z = 10 on
    a floor up to z = 4."""
    import shapely.geometry
    import trimesh

    w = float(width)
    section = shapely.geometry.Polygon([(-6, 0), (w + 6, 0), (w + 6, 10), (w, 10), (w, 4),
                                        (0, 4), (0, 10), (-6, 10)])
    mesh = trimesh.creation.extrude_polygon(section, LENGTH)      # (y, z) extruded along +z
    # extrusion axis -> x: (y, z, x) -> (x, y, z)
    mesh.apply_transform(np.array([[0, 0, 1.0, 0], [1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 0, 1]]))
    assert mesh.is_watertight and mesh.volume > 0
    return mesh


@pytest.fixture(scope="module")
def channel():
    """The channel 20 mm wide and 6 mm deep: an end mill put with its end face on a rib's inner
    wall has its 30 mm stick-out and 22 mm holder across the channel, in the other rib; a 6 mm
    cutter fits inside the channel with its axis vertical."""
    return _u_channel(20.0)


def _edge_bead(mesh, y, height=0.3, width=0.6):
    """A planted bead on the rib's top edge at (y, z = 10) and its truth span (edge contacts,
    bisector normals, rolled 45 degrees face to face)."""
    from deburr_lab.cad.regions import sharp_edges
    from deburr_lab.sim import mesh_burrs

    edges = [e for e in sharp_edges(mesh, angle_deg=60.0, min_length=20.0)
             if np.allclose(np.median(e.path[:, 1:], axis=0), [y, 10.0], atol=0.01)]
    assert len(edges) == 1
    burred, truth = mesh_burrs.plant_edge_burrs(mesh, edges[0], height, width, margin=10.0)
    on = truth.height > 0
    contact = truth.path[on]
    span = BurrSpan(contact, truth.up[on], np.gradient(contact, axis=0), truth.height[on],
                    0.5 * width * truth.height[on], burr_id=0, edge=0, roll_deg=45.0)
    return burred, span


def _orientations(span, opts, mesh):
    """One span per roll normal; the outer two on the faces' own normals (as inspect's path
    takes them from the reference), looked up 0.3 mm into each face."""
    normals = roll_normals(span.normal, span.direction, span.roll_deg, opts.roll_passes)
    for k in (0, -1):
        away = span.normal - np.sum(span.normal * normals[k], axis=1, keepdims=True) * normals[k]
        away /= -np.linalg.norm(away, axis=1, keepdims=True)
        _, _, tri = mesh.nearest.on_surface(span.contact + 0.3 * away - 0.05 * normals[k])
        normals[k] = mesh.face_normals[tri]
    return [BurrSpan(span.contact, n, span.direction, span.height, span.area / len(normals),
                     span.burr_id, span.kind, span.edge) for n in normals]


def test_candidates_start_with_the_requested_placement():
    assert [c.label for c in candidates("across")][:3] == ["across+", "across-", "end+"]
    assert [c.label for c in candidates("flank")][6:] == ["end+", "across+", "across-"]
    assert [c.label for c in candidates("flank", axis_lead=True)][6:] == [
        "end+", "across+", "across-", "across+ axis lead", "across- axis lead"]


def test_bead_on_a_channel_wall_is_cut_inside_the_channel(channel):
    """The bead on the inner top edge of a rib (y = 20): the end placement rolled face to face
    puts its shank and holder into the other rib on the wall's pass (the known collision); the
    poses chosen per contact cut the wall side with the cutter's side, axis vertical, inside the
    channel: no gouge, holder clear, >= 95 % of the planted bead's volume removed."""
    burred, span = _edge_bead(channel, 20.0)
    tool, opts = Cutter(placement="end"), PathOptions()
    avoid = distance_function(channel)
    old = check_path(build_toolpath([span], tool, opts, avoid=avoid), channel, tool)
    assert not old.holder_clear and old.holder_penetration.max() > 1.0
    spans, report = choose_poses(_orientations(span, opts, channel), channel, tool, opts, 0.01)
    poses = report.to_dict()["0"]["poses"]
    assert poses.get("end+", 0) > 0 and poses.get("across+", 0) + poses.get("across-", 0) > 0, poses
    path = build_toolpath(spans, tool, opts, avoid=avoid)
    rep = check_path(path, channel, tool)
    assert rep.ok and rep.holder_clear, rep
    # the wall pass: axis straight up out of the channel, cutter 3 mm off the wall
    wall = path.is_cut & (np.abs(path.normal[:, 1] + 1.0) < 1e-6)
    assert wall.any()
    np.testing.assert_allclose(path.axis[wall], np.tile([0, 0, 1.0], (wall.sum(), 1)), atol=1e-9)
    np.testing.assert_allclose(path.position[wall, 1], 17.0, atol=1e-6)
    removed = simulate_removal(burred, channel, path, tool)
    assert removed.removed_pct >= 95.0, removed


def test_flank_on_a_rib_tilts_its_holder_out_of_the_rib(channel):
    """The bead on the outer top edge of a rib (y = 26) with the flank placement (axis along the
    edge): untilted, the 11 mm holder 3 mm above the rib's top dips 8 mm into it (the known
    answer of a flank on a face that goes on along the path); with the poses chosen per contact
    the axis is tilted toward the normal (lead/lag) and the holder stays out of the material,
    with no gouge."""
    burred, span = _edge_bead(channel, 26.0)
    tool, opts = Cutter(placement="flank"), PathOptions()
    avoid = distance_function(channel)
    old = check_path(build_toolpath([span], tool, opts, avoid=avoid), channel, tool)
    assert not old.holder_clear
    spans, report = choose_poses(_orientations(span, opts, channel), channel, tool, opts, 0.01)
    poses = report.to_dict()["0"]["poses"]
    assert any("tilt" in k for k in poses), poses
    path = build_toolpath(spans, tool, opts, avoid=avoid)
    rep = check_path(path, channel, tool)
    assert rep.ok and rep.holder_clear, rep
    tilted = [s for s in spans if s.tilt_deg > 0]
    assert tilted and all(s.placement == "flank" for s in tilted)
    removed = simulate_removal(burred, channel, path, tool)
    # the tilted flank cuts with its tip corner: measured 93.1 % of the bead (the untilted
    # flank's line contact leaves less of the bead's flank on the rib's top)
    assert removed.removed_pct >= 90.0, removed


def test_bead_in_a_narrow_channel_is_led_in_along_the_tool_axis():
    """A channel 7 mm wide (featuretype's pocket has a 5.66 mm gap to its island): the across
    cutter fits on the rib's inner wall (y = 7) with its axis vertical, 1 mm off the opposite
    rib, but its lead arc (2 mm) and approach (5 mm) along the wall's normal put it into that
    rib (y = 7 - 3 - 2 - 3 = -1 < 0). Led in and out along its own axis it comes down from
    above the channel: the wall pass is cut (the poses report the axis lead), no gouge, holder
    clear, every approach and retract point above the ribs' top (z = 10)."""
    narrow = _u_channel(7.0)
    burred, span = _edge_bead(narrow, 7.0)
    tool, opts = Cutter(placement="end"), PathOptions()
    spans, report = choose_poses(_orientations(span, opts, narrow), narrow, tool, opts, 0.01,
                                 axis_lead=True)
    poses = report.to_dict()["0"]["poses"]
    axis_lead = sum(n for k, n in poses.items() if k.endswith("axis lead"))
    assert axis_lead > 0 and not any(k.startswith("across") and not k.endswith("axis lead")
                                     for k in poses), poses
    path = build_toolpath(spans, tool, opts, avoid=distance_function(narrow))
    rep = check_path(path, narrow, tool)
    assert rep.ok and rep.holder_clear, rep
    wall = path.is_cut & (np.abs(path.normal[:, 1] + 1.0) < 1e-6)
    assert wall.sum() >= 0.9 * axis_lead
    np.testing.assert_allclose(path.axis[wall], np.tile([0, 0, 1.0], (wall.sum(), 1)), atol=1e-9)
    np.testing.assert_allclose(path.position[wall, 1], 4.0, atol=1e-6)   # 3 mm off the wall
    air = np.isin(path.kind, ["approach", "retract"]) & np.isin(path.burr_id, [0])
    assert np.all(path.position[air, 2] > 10.0)
    removed = simulate_removal(burred, narrow, path, tool)
    # measured 99.97 %; without the axis-lead poses the wall's 161 of 483 contacts are left out
    # and 80.0 % is removed
    assert removed.removed_pct >= 95.0, removed
