"""Tests of deburr_lab.sections: loading in mm, regions, frames, sections, segments."""
import numpy as np
import pytest
import trimesh

from deburr_lab import cad as S
from deburr_lab.errors import DataError
from deburr_lab.io.mesh import load_mesh
from deburr_lab.paths import data_file
from deburr_lab.sim.castings import simple_casting


def _shoelace(poly):
    x, z = poly[:, 0], poly[:, 1]
    return 0.5 * abs(np.dot(x[:-1], z[1:]) - np.dot(x[1:], z[:-1]))


def _line_region(start, stop, up=(0, 0, 1), n=2):
    path = np.linspace(start, stop, n)
    return S.Region("edge", path, np.asarray(up, float))


# ---------------------------------------------------------------- loading

def test_load_featuretype_inch_to_mm():
    mesh = load_mesh(data_file("cad", "featuretype.STL"))
    # data/README.md: featuretype is 5 x 2.5 x 1.375 inch.
    np.testing.assert_allclose(mesh.extents, np.array([5.0, 2.5, 1.375]) * 25.4, atol=1e-6)
    assert mesh.metadata["units"] == "mm" and mesh.metadata["source_units"] == "inch"
    assert mesh.metadata["watertight"] is True


def test_load_units_stated_by_caller_override_table():
    mesh = load_mesh(data_file("cad", "featuretype.STL"), units="mm")
    np.testing.assert_allclose(mesh.extents, [5.0, 2.5, 1.375], atol=1e-9)
    metres = load_mesh(data_file("cad", "featuretype.STL"), units="m")
    np.testing.assert_allclose(metres.extents, np.array([5.0, 2.5, 1.375]) * 1000, atol=1e-6)


def test_unknown_file_needs_units(tmp_path):
    path = tmp_path / "part.stl"
    trimesh.creation.box(extents=(1, 2, 3)).export(path)
    with pytest.raises(DataError, match="units unknown"):
        load_mesh(path)
    with pytest.raises(DataError, match="unknown units"):
        load_mesh(path, units="furlong")
    np.testing.assert_allclose(load_mesh(path, units="inch").extents, [25.4, 50.8, 76.2])


@pytest.mark.parametrize("content", [b"", b"solid x\nendsolid x\n", b"this is not a mesh at all\n",
                                     b"\x00" * 84])
def test_malformed_mesh_is_a_clear_error(tmp_path, content):
    path = tmp_path / "broken.stl"
    path.write_bytes(content)
    with pytest.raises(DataError, match="broken.stl"):
        load_mesh(path, units="mm")


def test_point_cloud_is_not_a_mesh(tmp_path):
    path = tmp_path / "cloud.ply"
    trimesh.PointCloud(np.random.default_rng(0).random((20, 3))).export(path)
    with pytest.raises(DataError, match="no triangles"):
        load_mesh(path, units="mm")


def test_missing_mesh_file(tmp_path):
    with pytest.raises(DataError, match="not found"):
        load_mesh(tmp_path / "nothing.stl", units="mm")


def test_non_watertight_mesh_is_stated_and_sections_are_open(tmp_path):
    box = trimesh.creation.box(extents=(20, 10, 6))
    # Remove the two triangles of the +z face: the box is open at the top.
    top = np.flatnonzero(box.face_normals[:, 2] > 0.9)
    open_box = trimesh.Trimesh(box.vertices, np.delete(box.faces, top, axis=0), process=False)
    path = tmp_path / "open.stl"
    open_box.export(path)
    mesh = load_mesh(path, units="mm")
    assert mesh.metadata["watertight"] is False
    frames = S.section_frames(_line_region((-8, 0, 0), (8, 0, 0)), 2.0)
    sections = S.cut_sections(mesh, frames)
    assert all(not s.closed and len(s.polylines) == 1 for s in sections)
    # An open U: bottom (10 wide) and two walls (6 high) -> 22 mm of polyline.
    length = [np.linalg.norm(np.diff(s.polylines[0], axis=0), axis=1).sum() for s in sections]
    np.testing.assert_allclose(length, 22.0, atol=1e-9)


# ---------------------------------------------------------------- frames and sections

def test_frames_are_orthonormal_right_handed_and_follow_the_path():
    mesh = load_mesh(data_file("cad", "fandisk.obj"))
    region = S.parting_line(mesh, mesh.bounds.mean(0), (0.3, 0.2, 1.0))
    frames = S.section_frames(region, 0.7)
    rot = frames[:, :3, :3]
    np.testing.assert_allclose(np.einsum("fji,fjk->fik", rot, rot), np.broadcast_to(np.eye(3), rot.shape),
                               atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-12)
    np.testing.assert_allclose(frames[:, 3], np.broadcast_to([0, 0, 0, 1], (len(frames), 4)))
    steps = np.linalg.norm(np.diff(frames[:, :3, 3], axis=0), axis=1)
    assert np.all(steps <= 0.7 + 1e-9) and np.median(steps) > 0.69
    # y is the plane normal: the path tangent (a bisector at polyline vertices, turns < 95 deg).
    seg = np.diff(region.path, axis=0)
    seg /= np.linalg.norm(seg, axis=1, keepdims=True)
    nearest = np.argmin(np.linalg.norm(region.path[None, :-1] - frames[:, None, :3, 3], axis=2), axis=1)
    cos = np.maximum(np.einsum("fi,fi->f", frames[:, :3, 1], seg[nearest]),
                     np.einsum("fi,fi->f", frames[:, :3, 1], seg[nearest - 1]))
    assert np.all(cos > 0.6)


def test_frames_on_a_circle_match_the_analytic_tangent_and_normal():
    t = np.linspace(0, 2 * np.pi, 721)
    path = np.c_[25 * np.cos(t), 25 * np.sin(t), np.zeros_like(t)]
    region = S.Region("edge", path, np.c_[np.cos(t), np.sin(t), np.zeros_like(t)])   # up = outwards
    assert region.closed
    frames = S.section_frames(region, 1.0)
    origin = frames[:, :3, 3]
    angle = np.arctan2(origin[:, 1], origin[:, 0])
    np.testing.assert_allclose(np.hypot(origin[:, 0], origin[:, 1]), 25.0, atol=2e-3)  # chord sag
    tangent = np.c_[-np.sin(angle), np.cos(angle), np.zeros_like(angle)]
    outward = np.c_[np.cos(angle), np.sin(angle), np.zeros_like(angle)]
    np.testing.assert_allclose(frames[:, :3, 1], tangent, atol=5e-3)    # half a 0.5 deg facet
    np.testing.assert_allclose(frames[:, :3, 2], outward, atol=5e-3)
    # x = y cross z = tangent cross outward = -z of the world
    np.testing.assert_allclose(frames[:, :3, 0], np.tile([0, 0, -1], (len(frames), 1)), atol=1e-12)


def test_section_points_lie_in_their_planes_and_on_the_mesh():
    mesh = load_mesh(data_file("cad", "fandisk.obj"))
    region = S.parting_line(mesh, mesh.bounds.mean(0), (0.3, 0.2, 1.0))
    frames = S.section_frames(region, 2.0)
    sections = S.cut_sections(mesh, frames, half_width=15.0)
    assert sum(len(s.polylines) > 0 for s in sections) == len(sections)
    for s in sections[::5]:
        world = s.to_world(s.points)
        np.testing.assert_allclose((world - s.frame[:3, 3]) @ s.frame[:3, 1], 0.0, atol=1e-9)
        _, dist, _ = mesh.nearest.on_surface(world)
        assert dist.max() < 1e-6
        assert np.all(np.abs(s.points) <= 15.0 + 1e-9)


def test_closed_part_gives_closed_sections_with_the_right_area():
    box = trimesh.creation.box(extents=(40.0, 12.0, 8.0))
    frames = S.section_frames(_line_region((-15, 0, 0), (15, 0, 0)), 1.5)
    sections = S.cut_sections(box, frames)
    assert len(sections) == 21
    for s in sections:
        assert s.closed and len(s.polylines) == 1
        poly = s.polylines[0]
        np.testing.assert_allclose(poly[0], poly[-1])
        assert _shoelace(poly) == pytest.approx(12.0 * 8.0, abs=1e-9)
        np.testing.assert_allclose(np.ptp(poly, axis=0), [12.0, 8.0], atol=1e-9)
        assert len(s.segments) in (4, 5)     # four sides; a start mid-side splits one in two


def test_window_cuts_big_sections_open():
    box = trimesh.creation.box(extents=(40.0, 100.0, 8.0))
    frames = S.section_frames(_line_region((-5, 0, 0), (5, 0, 0)), 5.0)
    for s in S.cut_sections(box, frames, half_width=20.0):
        assert not s.closed and len(s.polylines) == 2    # top and bottom lines, cut at |x| = 20
        for poly in s.polylines:
            assert np.ptp(poly[:, 0]) == pytest.approx(40.0)


def test_plane_missing_the_part_gives_an_empty_section():
    box = trimesh.creation.box(extents=(4.0, 4.0, 4.0))
    frames = S.section_frames(_line_region((50, 0, 0), (60, 0, 0)), 5.0)
    sections = S.cut_sections(box, frames)
    assert [len(s.polylines) for s in sections] == [0, 0, 0]
    assert not any(s.closed for s in sections)


def test_bad_frames_shape():
    with pytest.raises(DataError, match="frames"):
        S.cut_sections(trimesh.creation.box(), np.eye(3))


# ---------------------------------------------------------------- regions

def test_sharp_edges_of_a_box_are_its_twelve_edges():
    a, b, c = 30.0, 20.0, 10.0
    box = trimesh.creation.box(extents=(a, b, c))
    regions = S.sharp_edges(box, angle_deg=60)
    assert len(regions) == 12
    lengths = sorted(round(r.length, 9) for r in regions)
    assert lengths == [c] * 4 + [b] * 4 + [a] * 4
    for r in regions:
        mid = r.path.mean(0)
        # the up vector is the outward bisector of the two faces: equal parts of the two axes.
        assert np.all(np.abs(r.up @ (np.sign(mid) * (np.abs(mid) > 1e-9))) > 0.7)
    assert S.sharp_edges(box, angle_deg=100) == []


def test_sharp_edges_skip_smooth_cylinder_side():
    cyl = trimesh.creation.cylinder(radius=10, height=5, sections=64)
    regions = S.sharp_edges(cyl, angle_deg=30)
    # only the two rims (90 deg) - the 5.6 deg facets of the side are not edges.
    assert len(regions) == 2 and all(r.closed for r in regions)
    for r in regions:
        np.testing.assert_allclose(np.hypot(r.path[:, 0], r.path[:, 1]), 10.0, atol=1e-9)


def test_parting_line_of_the_casting_is_its_outline():
    part = simple_casting(length=60.0, width=30.0, height=24.0)
    assert part.is_watertight
    region = S.parting_line(part, (0, 0, 0), (0, 0, 1))
    assert region.kind == "parting_line" and region.closed
    np.testing.assert_allclose(region.path[:, 2], 0.0, atol=1e-9)
    # The widest outline of a stadium bar in its mid plane is the 60 x 30 rectangle.
    assert region.length == pytest.approx(2 * (60.0 + 30.0), abs=1e-6)
    assert np.all(np.einsum("ki,ki->k", region.up, region.path) > 0)   # outwards
    np.testing.assert_allclose(region.up[:, 2], 0.0, atol=1e-9)


def test_parting_plane_missing_the_part():
    with pytest.raises(DataError, match="does not cut"):
        S.parting_line(trimesh.creation.box(), (0, 0, 5), (0, 0, 1))


def test_parting_line_from_polyline_uses_mesh_normals():
    box = trimesh.creation.box(extents=(10, 10, 10))
    line = np.c_[np.linspace(-4, 4, 5), np.full(5, 5.0), np.zeros(5)]     # on the +y face
    region = S.parting_line_from_polyline(line, mesh=box)
    np.testing.assert_allclose(region.up, np.tile([0, 1, 0], (5, 1)), atol=1e-12)
    with pytest.raises(DataError):
        S.parting_line_from_polyline(np.zeros((1, 3)))


def test_gate_region_is_a_bow_over_the_area():
    region = S.gate_region(centre=(15, 0, 18), size=(8, 6), step=2.0, direction=(1, 0, 0))
    assert region.kind == "gate"
    path = region.path
    assert len(path) == 8                                   # 4 passes at y = -3, -1, 1, 3
    np.testing.assert_allclose(sorted(set(np.round(path[:, 1], 9))), [-3, -1, 1, 3])
    np.testing.assert_allclose(path[:, 0].min(), 11.0)
    np.testing.assert_allclose(path[:, 0].max(), 19.0)
    # back and forth: consecutive passes run in opposite x directions
    dx = np.diff(path[:, 0])[::2]
    assert np.all(dx[:-1] * dx[1:] < 0)
    np.testing.assert_allclose(region.up, np.tile([0, 0, 1], (8, 1)))
    circle = np.c_[4 * np.cos(np.linspace(0, 2 * np.pi, 41)), 4 * np.sin(np.linspace(0, 2 * np.pi, 41)),
                   np.full(41, 18.0)]
    bow = S.gate_region(outline=circle, step=1.0)
    assert np.all(np.hypot(bow.path[:, 0], bow.path[:, 1]) <= 4.0 + 1e-9)
    np.testing.assert_allclose(bow.up[0], [0, 0, 1], atol=1e-12)
    with pytest.raises(DataError):
        S.gate_region(step=1.0)


# ---------------------------------------------------------------- segments

def test_split_stadium_section_into_lines_and_arcs():
    part = simple_casting(length=60.0, width=30.0, height=24.0, fillet_sections=24)
    # A plane across the bar away from the gate cuts the stadium: 2 lines + 2 half circles.
    frames = S.section_frames(_line_region((-20, 0, 0), (-10, 0, 0)), 10.0)
    section = S.cut_sections(part, frames, half_width=20.0)[0]
    assert section.closed
    kinds, spans = [], []
    for k in range(len(section.segments)):
        pts = section.segment_points(k)
        centred = pts - pts.mean(0)
        line_residual = np.linalg.svd(centred, compute_uv=False)[-1]
        if line_residual < 1e-9:
            kinds.append("line")
        else:
            # arc of radius 12 around (+-3, 0): points of a 48-gon, on its vertices (r = 12)
            # or on its chords (r >= 12 cos(3.75 deg) = 11.974).
            centre = np.array([np.sign(pts[:, 0].mean()) * 3.0, 0.0])
            r = np.hypot(*(pts - centre).T)
            assert r.max() == pytest.approx(12.0, abs=1e-5) and r.min() > 11.974   # manifold round-off
            kinds.append("arc")
            spans.append(np.ptp(pts[:, 1]))
    assert kinds.count("arc") in (2, 3) and kinds.count("line") in (2, 3)
    assert 4 <= len(kinds) <= 5
    assert max(spans) == pytest.approx(24.0, abs=1e-5)   # a whole half circle: the bar's height


def test_region_render_is_byte_stable(tmp_path):
    from deburr_lab.viz import render3d

    box = trimesh.creation.box(extents=(30.0, 20.0, 10.0))
    regions = S.sharp_edges(box)
    paths = []
    for k in range(2):
        p = render3d.regions_plotter(box, regions, window_size=(320, 240))
        paths.append(render3d.save_screenshot(p, tmp_path / f"r{k}.png"))
    a, b = (p.read_bytes() for p in paths)
    assert a == b and a[:8] == b"\x89PNG\r\n\x1a\n"
    from PIL import Image

    image = np.asarray(Image.open(paths[0]))
    assert image.shape == (240, 320, 3)
    # the edge tubes are drawn, in the house's vermillion (#D55E00) however they are shaded
    red = (image[..., 0] > 120) & (image[..., 1] < 0.6 * image[..., 0]) & (image[..., 2] < 60)
    assert red.sum() > 50


@pytest.mark.parametrize("name", ["angle_block.STL", "idler_riser.STL"])
def test_section_areas_integrate_to_the_mesh_volume(name):
    # Cavalieri: the volume is the integral of the cross-section areas along the cut direction.
    import shapely

    mesh = load_mesh(data_file("cad", name))
    lo, hi = mesh.bounds
    centre = mesh.bounds.mean(0)
    n = int(round((hi[0] - lo[0]) / 0.2))
    step = (hi[0] - lo[0]) / n           # n slabs of equal width, one plane in the middle of each
    start = np.array([lo[0] + step / 2, centre[1], centre[2]])
    stop = np.array([hi[0] - step / 2, centre[1], centre[2]])
    frames = S.section_frames(_line_region(start, stop), step)
    half = float(np.max(mesh.extents)) + 1.0
    sections = S.cut_sections(mesh, frames, half_width=half, split=False)
    assert all(s.closed for s in sections if s.polylines)
    areas = []
    for s in sections:
        loops = [shapely.Polygon(p) for p in s.polylines if len(p) >= 4]
        # even-odd: a loop inside an odd number of others is a hole
        depth = [sum(o.contains(shapely.Point(lp.exterior.coords[0])) for o in loops if o is not lp)
                 for lp in loops]
        areas.append(sum(lp.area * (-1) ** d for lp, d in zip(loops, depth)))
    assert len(frames) == n and np.allclose(np.diff(frames[:, 0, 3]), step)
    volume = np.sum(areas) * step        # midpoint rule
    assert volume == pytest.approx(mesh.volume, rel=0.001), (volume, mesh.volume)
