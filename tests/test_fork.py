"""Fork blade geometry and planted mesh burrs: analytic truths and invariants."""
import numpy as np
import pytest
import trimesh
from scipy.special import gamma

from deburr_lab.errors import DataError
from deburr_lab.sim import fork, mesh_burrs
from deburr_lab.studies import fork as fork_study


@pytest.fixture(scope="module")
def blade():
    return fork.ForkBlade()


@pytest.fixture(scope="module")
def case():
    return fork_study.fork_case(step=2.0)


def _superellipse_area(a, b, p):
    # closed form (e.g. Wikipedia "Superellipse", area): 4ab Gamma(1+1/p)^2 / Gamma(1+2/p)
    return 4.0 * a * b * gamma(1 + 1 / p) ** 2 / gamma(1 + 2 / p)


def test_superellipse_ring_on_curve():
    uv = fork.superellipse_ring(3.0, 2.0, 3.5, 64)
    np.testing.assert_allclose(np.abs(uv[:, 0] / 3) ** 3.5 + np.abs(uv[:, 1] / 2) ** 3.5, 1.0)
    np.testing.assert_allclose(uv[0], [3.0, 0.0])
    np.testing.assert_allclose(uv[16], [0.0, 2.0], atol=1e-8)  # cos(pi/2) ** (2/p) ~ 1e-9


def test_superellipse_distance_known_points():
    # on the axes the distance is exact: outside by 1 on u, inside by 0.5 on v
    d = fork.superellipse_distance([[4.0, 0.0], [0.0, 1.5], [3.0, 0.0]], 3.0, 2.0, 3.5)
    np.testing.assert_allclose(d, [1.0, -0.5, 0.0], atol=1e-7)


def test_blade_mesh_watertight_and_volume(blade):
    mesh = blade.blade_mesh(n_around=256, n_along=241)
    assert mesh.is_watertight and mesh.volume > 0
    # Pappus: sections are normal to the centreline and centred on it, so V = int A(t) ds
    t = np.linspace(-blade.crown_overlap / blade.length, 1.0, 20001)
    a, b = blade.half_axes(t)
    c = blade.centreline(t)
    ds = np.linalg.norm(np.diff(c, axis=0), axis=1)
    area = _superellipse_area(a, b, blade.p)
    volume = np.sum(0.5 * (area[1:] + area[:-1]) * ds)
    assert mesh.volume == pytest.approx(volume, rel=2e-3)


def test_crown_union_is_one_solid(blade):
    mesh = blade.mesh()
    assert mesh.metadata["crown_join"] in ("union", "concatenated")
    if mesh.metadata["crown_join"] == "union":
        assert mesh.is_watertight
        assert mesh.body_count == 1


def test_frames_orthonormal_right_handed_on_surface(blade):
    t = np.linspace(0.05, 0.95, 7)
    for side in (1, -1):
        F = blade.frames(t, side)
        R = F[:, :3, :3]
        np.testing.assert_allclose(R.transpose(0, 2, 1) @ R, np.broadcast_to(np.eye(3), R.shape),
                                   atol=1e-12)
        np.testing.assert_allclose(np.linalg.det(R), 1.0)
        np.testing.assert_allclose(blade.nominal_distance(F[:, :3, 3], t), 0.0, atol=1e-9)
        # 3 mm along local z (outward) is 3 mm outside the nominal surface
        np.testing.assert_allclose(blade.nominal_distance(F[:, :3, 3] + 3 * F[:, :3, 2], t), 3.0,
                                   atol=1e-9)


def test_section_params_describe_local_contour(blade):
    t = np.array([0.3])
    F = blade.frames(t)[0]
    prm = blade.section_params(t)[0]
    # a point of the nominal contour at local x = 4 mm (superellipse in local coordinates)
    x = 4.0
    z = prm["zc"] + prm["b"] * (1 - abs(x / prm["a"]) ** prm["p"]) ** (1 / prm["p"])
    point = F[:3, 3] + x * F[:3, 0] + z * F[:3, 2]
    assert abs(blade.nominal_distance(point[None], t)[0]) < 1e-6


def test_arclength_round_trip(blade):
    s = np.array([0.0, 17.5, 150.0, 290.0])
    t = blade.t_at_arclength(s)
    np.testing.assert_allclose(blade.arclength(t), s, atol=1e-6)
    with pytest.raises(DataError, match="arc length"):
        blade.t_at_arclength([1e4])


def test_flash_section_shows_planted_height(case):
    """Cut the burred mesh with a section plane: the top of the fin is the truth height."""
    blade = case.blade
    for k in (10, 60, 120):
        F = case.frames[k]
        origin, normal = F[:3, 3], F[:3, 1]
        lines = trimesh.intersections.mesh_plane(case.mesh, normal, origin)
        pts = lines.reshape(-1, 3) - origin
        x, z = pts @ F[:3, 0], pts @ F[:3, 2]
        near = np.abs(x) < 1.0
        assert near.any()
        assert z[near].max() == pytest.approx(case.true_height()[k], abs=2e-3)
    assert blade.nominal_distance(case.frames[:3, :3, 3], case.t[:3]) == pytest.approx(0.0)


def test_flash_truth_has_gap_and_range(case):
    h = case.true_height()
    assert (h == 0).sum() > 5 and (h > 0.25).sum() > 0.8 * len(h) - (h == 0).sum() - 5
    assert h.max() <= 0.9 + 1e-9


def test_fin_and_stub_and_bead_known_heights():
    K = 21
    path = np.column_stack([np.linspace(-10, 10, K), np.zeros(K), np.zeros(K)])
    up = np.tile([0.0, 0.0, 1.0], (K, 1))
    across = np.tile([0.0, 1.0, 0.0], (K, 1))
    h = np.linspace(0.2, 1.2, K)
    pieces, truth = mesh_burrs.fin_along(path, up, across, h, 0.5)
    assert len(pieces) == 1 and pieces[0].is_watertight and pieces[0].volume > 0
    assert pieces[0].vertices[:, 2].max() == pytest.approx(1.2)
    np.testing.assert_allclose(truth.height_at(truth.s), h)
    # a gap in the middle splits the fin in two pieces
    h_gap = np.where(np.abs(path[:, 0]) < 3, 0.0, 0.5)
    pieces, truth = mesh_burrs.fin_along(path, up, across, h_gap, 0.5)
    assert len(pieces) == 2 and not truth.present[K // 2]

    cyl, t_stub = mesh_burrs.stub([1.0, 2.0, 3.0], [0, 0, 2.0], radius=1.5, height=2.5)
    assert cyl.is_watertight
    assert cyl.vertices[:, 2].max() == pytest.approx(3.0 + 2.5)
    assert t_stub.height[0] == 2.5 and t_stub.width[0] == 3.0

    pieces, t_bead = mesh_burrs.bead_along(path, up, across, 0.4, 0.6, angle_deg=90.0)
    assert pieces[0].is_watertight
    assert pieces[0].vertices[:, 2].max() == pytest.approx(0.4)
    assert t_bead.kind == "edge"


def test_plant_union_on_box():
    box = trimesh.creation.box(extents=(20, 20, 10))
    K = 11
    path = np.column_stack([np.linspace(-8, 8, K), np.zeros(K), np.full(K, 5.0)])
    up = np.tile([0.0, 0.0, 1.0], (K, 1))
    across = np.tile([0.0, 1.0, 0.0], (K, 1))
    pieces, _ = mesh_burrs.fin_along(path, up, across, 0.5, 0.4)
    joined = mesh_burrs.plant(box, pieces, union=True)
    assert joined.metadata["burr_join"] == "union" and joined.is_watertight
    assert joined.volume == pytest.approx(box.volume + pieces[0].volume - 16 * 0.4 * 0.4,
                                          rel=1e-2)
    concat = mesh_burrs.plant(box, pieces)
    assert concat.metadata["burr_join"] == "concatenated"


@pytest.mark.parametrize("make, match", [
    (lambda: trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), int), process=False), "no triangle"),
    (lambda: trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [np.nan, 1, 0]], [[0, 1, 2]], process=False),
     "NaN"),
    (lambda: trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 1, 2]], process=False),
     "degenerate"),
    (lambda: "not a mesh", "not a triangle mesh"),
])
def test_malformed_mesh_clear_error(make, match):
    with pytest.raises(DataError, match=match):
        mesh_burrs.validate_mesh(make(), path="part.stl")


def test_open_mesh_is_accepted_with_stated_fallback():
    box = trimesh.creation.box()
    open_mesh = trimesh.Trimesh(box.vertices, box.faces[:-2], process=False)
    info = mesh_burrs.validate_mesh(open_mesh)
    assert info["watertight"] is False and info["n_faces"] == 10


@pytest.mark.parametrize("kwargs", [dict(p=0.5), dict(length=-1.0), dict(a_tip=0.0)])
def test_bad_blade_parameters(kwargs):
    with pytest.raises(DataError):
        fork.ForkBlade(**kwargs)


def test_bad_burr_path():
    with pytest.raises(DataError, match="shape"):
        mesh_burrs.fin_along(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)), 1.0, 1.0)
    K = 3
    path = np.zeros((K, 3))
    with pytest.raises(DataError, match="non-zero"):
        mesh_burrs.fin_along(path, np.zeros((K, 3)), np.ones((K, 3)), 1.0, 1.0)


def test_gate_stub_on_crown_found_with_height():
    """A 3 mm gate stub on the crown face, swept along a bow: found in every crossing section."""
    run = fork_study.run_gate_case(radius=4.0, height=3.0, size=(12.0, 10.0), pass_step=5.0, step=1.0,
                             rng=3, progress=False)
    s = run.summary()
    assert s["ok"] == s["sections"] and s["crossing"] >= 10 and s["clear"] >= 5
    assert s["found"] == s["crossing"] and s["false_alarms"] == 0
    assert s["height_rel_err_max"] < 0.10
    # the path runs over the crown face, the tool 3 mm (its radius) off it along -Z
    r = run.result
    np.testing.assert_allclose(r.position[:, 2], -30.0 - 3.0, atol=0.01)


def test_nominal_distance_agrees_with_mesh_proximity(blade):
    """The analytic distance and trimesh's closest point on the nominal mesh agree (chord error)."""
    t = np.linspace(0.1, 0.9, 9)
    F = blade.frames(t)
    pts = F[:, :3, 3] + 3.0 * F[:, :3, 2] + 0.7 * F[:, :3, 0]
    _, dist, _ = trimesh.proximity.closest_point(blade.blade_mesh(), pts)
    np.testing.assert_allclose(blade.nominal_distance(pts, t), dist, atol=2e-3)


@pytest.mark.slow
def test_fork_figures_byte_stable(tmp_path):
    """The fork figures are written and a fresh run gives the same bytes (seeded, no metadata)."""
    from deburr_lab.figures import fig_fork

    params = dict(step=4.0)
    names = []
    for out in (tmp_path / "a", tmp_path / "b"):
        fig_fork._cached_run.cache_clear()
        paths = (fig_fork.fig11_fork_section(out=out, **params)
                 + fig_fork.fig12_fork_before_after(out=out, **params)
                 + fig_fork.fig14_fork_burr_map(out=out, **params))
        names.append([p.name for p in paths])
    assert names[0] == ["fig11_fork_section.png", "fig12_fork_before_after.png",
                        "fig14_fork_burr_map.png"]
    for name in names[0]:
        a, b = (tmp_path / "a" / name).read_bytes(), (tmp_path / "b" / name).read_bytes()
        assert a == b and len(a) < 300_000
