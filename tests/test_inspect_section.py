"""``--nominal section``: the paper's CAD section per profile, one family per reference patch,
the bounded fit that takes up form error and never burrs (issue 14 req. 2)."""
import dataclasses
import functools

import numpy as np
import pytest
import trimesh
from inspect_cases import SMALL, POSE, case, mesh

from deburr_lab.cli import main
from deburr_lab.inspect import inspect, simulate
from deburr_lab.inspect.reference import MeshReference
from deburr_lab.inspect.registration import apply
from deburr_lab.inspect.section_nominal import fit_piece, piece_bounds, section_nominal
from deburr_lab.inspect.settings import DEFAULT
from deburr_lab.models import get_model
from deburr_lab.paths import data_file


@functools.lru_cache(maxsize=None)
def section_result(name="featuretype.STL"):
    sim = case(name)
    return sim, inspect(sim.points, sim.reference, rng=0, nominal="section")


def _f1(res, sim):
    truth = sim.on_burr & (sim.height > res.eps_mm)
    tp, fp = np.sum(res.burr & truth), np.sum(res.burr & ~truth)
    fn = np.sum(~res.burr & truth)
    return 2 * tp / (2 * tp + fp + fn)


def test_section_nominal_finds_the_planted_beads_and_no_design_point_stands_out():
    sim, res = section_result()
    assert res.nominal == "section" and res.section.n_fitted > 500
    assert _f1(res, sim) >= 0.97                          # issue 14 req. 4, per point
    design = sim.on_part & res.matched
    assert np.sum(design & (res.deviation > 5 * res.sigma_mm)) == 0     # req. 2
    assert np.sum(res.burr & sim.on_part) <= 0.001 * sim.on_part.sum()
    # the design points are measured against their section pieces; the few that are not (a
    # face seen edge-on in its laser plane, a blend no family describes: 0.19 % here) as
    # --nominal surface measures them
    assert np.sum(design & (res.section.piece < 0)) <= 0.01 * design.sum()
    # the deviation of a design point is its distance to the CAD section (noise: 5 um)
    assert np.median(np.abs(res.deviation[design])) < 2 * SMALL.noise


def test_each_patch_family_is_the_one_its_cad_section_has():
    # a box with a cylinder (axis along the scan, y) lying beside it: laser planes y = const cut
    # the box's top in a line and the cylinder in a circle (tessellation: 256 facets, sagitta
    # 10 (1 - cos(pi / 256)) = 0.8 um, below the 5 um noise)
    box = trimesh.creation.box(extents=[30.0, 40.0, 10.0])
    box.apply_translation([-20.0, 0.0, 5.0])
    cyl = trimesh.creation.cylinder(radius=10.0, height=40.0, sections=256)
    cyl.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    cyl.apply_translation([15.0, 0.0, 10.0])
    part = trimesh.util.concatenate([box, cyl])
    sim = simulate.simulate_scan(part, np.eye(4), burrs=(), n_profiles=40, sensor=SMALL, rng=1,
                                 fixture=False)
    res = inspect(sim.points, sim.reference, init="identity", rng=0, check=False,
                  nominal="section")
    ref = res.reference
    top = ref.face_patch[np.argmax(ref.face_normals[:len(box.faces), 2])]
    side = ref.face_patch[len(box.faces) + np.argmax(np.abs(ref.face_normals[len(box.faces):, 0]))]
    assert res.section.families[top] == "line"
    assert res.section.families[side] == "circle"
    # chosen once per patch, not once per section: far fewer selections than pieces fitted
    assert res.section.n_selections <= len(res.section.families) + 2 < res.section.n_fitted / 10


def _bent(amplitude):
    """featuretype bent along its y axis: z += amplitude ((y - y_c) / half length)^2 (a casting
    that sagged in the mould), finely subdivided so that it bends smoothly."""
    m = mesh()
    v, f = trimesh.remesh.subdivide_to_size(m.vertices, m.faces, max_edge=3.0)
    lo, hi = m.bounds
    v = v.copy()
    v[:, 2] += amplitude * ((v[:, 1] - (lo[1] + hi[1]) / 2) / ((hi[1] - lo[1]) / 2)) ** 2
    return trimesh.Trimesh(v, f, process=False)


@pytest.mark.slow          # 40 s: a 94,000-face bent part simulated and inspected
def test_form_error_is_taken_up_by_the_bounded_fit_not_by_a_rigid_nominal():
    # 0.06 mm of sag at the ends (12 noise sigmas) against the straight CAD part; the scan runs
    # along the bend, so each section is offset as a whole and no rigid pose explains them all
    pose = simulate.pose_matrix(0.0, 3.0, -2.0, (5.0, -8.0, 2.0))
    sim = simulate.simulate_scan(_bent(0.06), pose, burrs=(0.3,), n_profiles=200, sensor=SMALL,
                                 rng=2)
    reference = MeshReference(mesh())
    res = inspect(sim.points, reference, rng=0, nominal="section", check=False)
    design = sim.on_part & res.matched
    out = np.sum(design & (res.deviation > 5 * res.sigma_mm))
    # the same sections with the bounds at zero (the rigid nominal): the sag stands out
    rigid = dataclasses.replace(DEFAULT, section_form_tol=0.0, section_rmse_factor=0.0)
    q = apply(res.registration.transform, sim.points.points)
    c = reference.closest(q, limit=DEFAULT.max_distance)
    matched = (c.distance <= DEFAULT.max_distance) & c.support
    stiff = section_nominal(sim.points, reference, res.registration.transform, c, matched,
                            res.sigma_mm, res.registration.rmse_mm, rigid)
    out_rigid = np.sum(design & (stiff.deviation > 5 * res.sigma_mm))
    assert out_rigid > 0.1 * design.sum(), out_rigid
    assert out <= 0.002 * design.sum(), out
    assert out_rigid > 100 * max(out, 1)


def test_bounded_fit_moves_within_its_bounds_and_ignores_burr_points():
    rng = np.random.default_rng(0)
    x = np.linspace(-10, 10, 400)
    nominal = get_model("line").from_estimate(np.c_[x, np.zeros_like(x)])
    sign = 1.0 if nominal.residuals([[0.0, 1.0]])[0] > 0 else -1.0
    z = 0.01 + 0.0005 * x + rng.normal(0, 0.002, x.size)
    z[100:160] += 0.3                                   # a burr
    bounds = piece_bounds(nominal, np.c_[x, np.zeros_like(x)], 0.05)
    fitted, delta = fit_piece(nominal, np.c_[x, z], sign, 0.002, bounds, 20)
    assert np.all(np.abs(delta) <= bounds * (1 + 1e-9))
    clean = np.r_[0:100, 160:400]
    r = sign * fitted.residuals(np.c_[x, z])
    assert abs(np.median(r[clean])) < 0.001 and np.median(r[100:160]) > 0.29
    # a whole piece 1 mm off is not form error: clipped at the bound, its points stand out
    tight = piece_bounds(nominal, np.c_[x, np.zeros_like(x)], 0.02)
    far, d2 = fit_piece(nominal, np.c_[x, z + 1.0], sign, 0.002, tight, 20)
    assert np.all(np.abs(d2) <= tight * (1 + 1e-9))
    assert np.min(sign * far.residuals(np.c_[x, z + 1.0])) > 0.9


@pytest.fixture(scope="module")
def small_npz(tmp_path_factory):
    sim = case(n_profiles=80)
    path = tmp_path_factory.mktemp("scan") / "part.npz"
    np.savez(path, x=sim.scan.x, z=np.where(sim.scan.valid, sim.scan.z, np.nan), y=sim.scan.y)
    return path, sim


def test_cli_nominal_section_keeps_the_contract_byte_stable(small_npz, tmp_path, capsys):
    path, sim = small_npz
    ref = str(data_file("cad", "featuretype.STL"))
    outs = [tmp_path / "a", tmp_path / "b"]
    for out in outs:
        assert main(["inspect", str(path), "--reference", ref, "--out", str(out), "--seed", "3",
                     "--nominal", "section", "--quiet"]) == 0
    names = sorted(p.name for p in outs[0].iterdir())
    assert {"registration.json", "points.npz", "burrs.csv", "report.html"} <= set(names)
    for name in names:
        assert (outs[0] / name).read_bytes() == (outs[1] / name).read_bytes(), name
    with np.load(outs[0] / "points.npz") as z:
        assert sorted(z.files) == ["burr", "burr_id", "deviation_mm", "matched", "region"]
        assert z["burr"].sum() > 0 and z["deviation_mm"].shape == (sim.scan.z.size,)
    capsys.readouterr()
    code = main(["inspect", str(path), "--reference", ref, "--out", str(tmp_path / "c"),
                 "--nominal", "cad"])
    err = capsys.readouterr().err
    assert code == 2 and "--nominal" in err and err.count("\n") == 1
    assert not (tmp_path / "c").exists()


def test_golden_scan_reference_keeps_the_local_plane_query():
    from deburr_lab.inspect.reference import ScanReference

    sim = case(n_profiles=60, burrs=())
    ref = ScanReference(sim.points)
    res = inspect(sim.points, ref, init="identity", rng=0, check=False, nominal="section")
    assert res.nominal == "surface" and res.section is None


def test_bounded_fit_of_a_coupled_family_stays_on_the_cad_section():
    # idler_riser's 1.15 mm chamfer between two blends, as the per-patch selection modelled it
    # in benchmarks/bench_inspect.py's scan (profile 344, piece-centred): a superellipse with a
    # semi-axis of 2 nm, i.e. a straight segment whose parameters are strongly coupled, and the
    # 15 scanned points of the chamfer (5.7 um noise, no burr, 3D distances to the CAD <= 7 um).
    # The step solved on the model linearised about it kept every parameter within its bound
    # but moved the true curve 0.19 mm off the section, and put these points up to 0.117 mm
    # (20 sigma) "out"; the fit must take no step its true residuals do not bear out.
    nominal = get_model("superellipse").from_params(
        xc=-0.05953859545361266, zc=0.0719400867434848, a=0.7036070747546239,
        b=2.4377485820632986e-06, theta=-0.8794691368124523, p=12.0)
    section = np.linspace(-1.0, 1.0, 24)[:, None] * np.array([0.36567937, -0.44187155])
    scan = np.array([[-0.3491, 0.4175], [-0.3015, 0.3708], [-0.254, 0.3072], [-0.2064, 0.2542],
                     [-0.1589, 0.1839], [-0.1113, 0.1324], [-0.0637, 0.0795], [-0.0161, 0.0216],
                     [0.0315, -0.0272], [0.0791, -0.0989], [0.1267, -0.1472],
                     [0.1743, -0.2151], [0.222, -0.2696], [0.2696, -0.3228], [0.3173, -0.3839]])
    sigma, sign = 0.00568, 1.0           # the section's outward side is the model's + side
    fitted, delta = fit_piece(nominal, scan, sign, sigma, piece_bounds(nominal, section, 0.0633),
                              6)
    assert np.max(sign * fitted.residuals(scan)) < 2 * sigma
    assert np.max(np.abs(fitted.residuals(section))) < 0.1
