"""The 3D sweep: planted answers on synthetic sections and on the fork, frames and export."""
import numpy as np
import pytest

from deburr_lab import sweep
from deburr_lab.errors import DataError
from deburr_lab.studies import edge as edge_study
from deburr_lab.studies import fork as fork_study


def _straight_frames(F, step=0.5):
    """Section frames along +Y at z = 0, local x = +X, local z = +Z (sensor above)."""
    frames = np.tile(np.eye(4), (F, 1, 1))
    frames[:, 1, 3] = np.arange(F) * step
    return frames


def _flat_scan(F, M=401, half=4.0, bump_height=None, bump_width=0.6, noise=0.002, rng=0):
    """Flat profiles z = 0 (+ noise) with a rectangular burr of known height centred at x = 0.5."""
    gen = np.random.default_rng(rng)
    x = np.tile(np.linspace(-half, half, M), (F, 1))
    z = gen.normal(0.0, noise, (F, M))
    if bump_height is not None:
        on = np.abs(x - 0.5) <= bump_width / 2
        z = np.where(on, z + np.asarray(bump_height)[:, None], z)
    return x, z


@pytest.fixture(scope="module")
def flat():
    F = 30
    h = np.where(np.arange(F) < 20, np.linspace(0.2, 0.6, F), 0.0)
    x, z = _flat_scan(F, bump_height=h)
    frames = _straight_frames(F)
    result = sweep.sweep(x, z, None, frames, models="line", lead=2.0, rng=3, progress=False)
    return h, frames, result


def test_flat_sweep_finds_planted_heights(flat):
    h, frames, r = flat
    assert r.ok.all()
    np.testing.assert_array_equal(r.burr, h > 0)
    np.testing.assert_allclose(r.height[h > 0], h[h > 0], rtol=0.05)
    # the cutter touches the burr peak, or the path point x = 0 where there is no burr
    assert np.all(np.abs(r.x_cut[h > 0] - 0.5) <= 0.3 + 1e-9)
    np.testing.assert_allclose(r.x_cut[h == 0], 0.0, atol=0.05)


def test_flank_pose_in_part_frame(flat):
    h, frames, r = flat
    # nominal z = 0 plane, sensor above: contact normal +Z, cutter centre r above the contact,
    # tool axis along the path (+Y) in flank mode
    np.testing.assert_allclose(r.normal, np.tile([0, 0, 1.0], (len(h), 1)), atol=2e-3)
    np.testing.assert_allclose(r.position - r.contact, 3.0 * r.normal, atol=1e-9)
    np.testing.assert_allclose(r.position[:, 2], 3.0, atol=0.01)
    np.testing.assert_allclose(r.axis, np.tile([0, 1.0, 0], (len(h), 1)))
    np.testing.assert_allclose(r.position[:, 1], frames[:, 1, 3])


def test_lead_steps_and_csv(flat, tmp_path):
    h, frames, r = flat
    assert r.step == pytest.approx(0.5) and r.lead_steps == 4
    np.testing.assert_array_equal(r.cut_step, np.arange(len(h)) + 4)
    path = r.to_csv(tmp_path / "path.csv")
    header = path.read_text().splitlines()[0].split(",")
    assert header[:6] == ["x", "y", "z", "i", "j", "k"]
    back = np.loadtxt(path, delimiter=",", skiprows=1)
    np.testing.assert_allclose(back[:, :3], r.position, atol=1e-6)
    np.testing.assert_allclose(back[:, header.index("cut_step")], r.cut_step)


def test_hand_eye_gives_same_part_path(flat):
    """Flange poses + hand-eye must give the same path as the sensor poses themselves."""
    h, frames, r = flat
    c, s = np.cos(0.3), np.sin(0.3)
    H = np.array([[c, 0, s, 10.0], [0, 1, 0, -5.0], [-s, 0, c, 120.0], [0, 0, 0, 1]])
    flange = frames @ np.linalg.inv(H)
    x, z = _flat_scan(len(h), bump_height=h)
    r2 = sweep.sweep(x, z, None, flange, models="line", hand_eye=H, lead=2.0, rng=3,
                     progress=False)
    np.testing.assert_allclose(r2.position, r.position, atol=1e-9)
    np.testing.assert_allclose(r2.axis, r.axis, atol=1e-12)


def test_end_mode_axis_is_normal():
    F = 5
    x, z = _flat_scan(F, bump_height=np.full(F, 0.4))
    r = sweep.sweep(x, z, None, _straight_frames(F), models="line", mode="end", rng=1,
                    progress=False)
    np.testing.assert_allclose(r.axis, r.normal)
    np.testing.assert_allclose(r.position, r.contact)


def test_same_seed_same_path():
    F = 6
    x, z = _flat_scan(F, bump_height=np.full(F, 0.3))
    a = sweep.sweep(x, z, None, _straight_frames(F), models="poly2", rng=7, progress=False)
    b = sweep.sweep(x, z, None, _straight_frames(F), models="poly2", rng=7, progress=False)
    np.testing.assert_array_equal(a.position, b.position)


def test_failed_section_is_reported_not_fatal():
    F = 4
    x, z = _flat_scan(F)
    z[2] = np.nan                       # an all-dropout profile
    r = sweep.sweep(x, z, None, _straight_frames(F), models="line", rng=0, progress=False)
    assert r.ok.tolist() == [True, True, False, True]
    assert "dropout" in r.errors[2]
    assert np.isnan(r.position[2]).all()


@pytest.mark.parametrize("kwargs, match", [
    (dict(poses=np.tile(np.eye(4), (3, 1, 1))), "one \\(4, 4\\) pose per section"),
    (dict(mode="side"), "mode"),
    (dict(tool_radius=0.0), "radius"),
    (dict(hand_eye=np.eye(3)), "hand_eye"),
    (dict(models=["line"] * 2), "one model per section"),
])
def test_bad_sweep_input(kwargs, match):
    F = 4
    x, z = _flat_scan(F)
    args = dict(poses=_straight_frames(F))
    args.update(kwargs)
    poses = args.pop("poses")
    with pytest.raises(DataError, match=match):
        sweep.sweep(x, z, None, poses, progress=False, **args)


def test_empty_sweep_is_clear_error():
    with pytest.raises(DataError, match="no sections"):
        sweep.sweep(np.empty((0, 5)), np.empty((0, 5)), None, np.empty((0, 4, 4)))


def test_removal_residual_model():
    F = 10
    x, z = _flat_scan(F, bump_height=np.r_[np.full(5, 0.5), np.zeros(5)])
    r = sweep.sweep(x, z, None, _straight_frames(F), models="line", rng=0, progress=False)
    s_truth = r.s
    h = np.full(F, 0.5)
    w = np.full(F, 0.4)
    left = sweep.removal_residual(h, w, s_truth, r)
    # engaged: burr sections 0-4 widened by 1 mm = 2 sections -> 0-6; a station is cut when both
    # sections around it are engaged, leaving the cusp below the cylinder (|x_cut| + w/2)^2 / 2r
    np.testing.assert_array_equal(r.engaged, np.arange(F) <= 6)
    expect = (np.abs(r.x_cut[:7]) + 0.2) ** 2 / 6.0
    np.testing.assert_allclose(left[:7], np.minimum(0.5, expect))
    np.testing.assert_allclose(left[7:], 0.5)      # spindle lifted there: nothing cut


# --- the fork case study: flash on the parting line, simulated LJ-X8080 scan -----------------

@pytest.fixture(scope="module")
def fork_run():

    return fork_study.run_case(step=3.0, rng=11, progress=False, keep=True)


def test_fork_flash_heights_within_10_percent(fork_run):
    """Planted flash along the parting line is found with its height within 10 %."""
    from deburr_lab.studies.fork import near_change

    r, h = fork_run.result, fork_run.true_height
    edge = near_change(fork_run.case.s, fork_run.case.truth[0], 1.0)
    planted = (h > 0.1) & ~edge
    assert planted.sum() > 60 and r.ok.all()
    assert r.burr[planted].all()
    np.testing.assert_allclose(r.height[planted], h[planted], rtol=0.10)
    # the clean stretch of the parting line reports no burr
    clean = (h == 0) & ~edge
    assert clean.sum() >= 5 and not r.burr[clean].any()


def test_fork_cutter_centre_is_radius_from_nominal_surface(fork_run):
    """Cutter centres sit at the cutter radius from the analytic nominal surface, within 10 um."""
    r = fork_run.result
    np.testing.assert_allclose(fork_run.surface_distance[r.ok], r.radius, atol=0.010)
    # flank mode: tool axis along the parting line, i.e. the section normal (frame y)
    np.testing.assert_allclose(np.abs(np.einsum("ij,ij->i", r.axis, fork_run.case.frames[:, :3, 1])),
                               1.0, atol=1e-9)


def test_fork_removal_leaves_only_cusps(fork_run):
    truth = fork_run.case.truth[0]
    inside = (truth.s > fork_run.case.s[0]) & (truth.s < fork_run.case.s[-1])
    # the cusp under a 3 mm cylinder beside a fin <= 0.7 mm wide is < 0.1 mm
    assert fork_run.residual[inside].max() < 0.1
    assert truth.height[inside].max() > 0.8


def test_fork_model_from_cad_section():
    """Paper step 1: the model family comes from the CAD section over the sensor window."""
    from deburr_lab.cad.sections import cut_sections

    case = fork_study.fork_case(step=40.0)
    cad = cut_sections(case.nominal, case.frames, half_width=5.0, split=False)
    name, votes = sweep.cad_models(cad, window=(-4.0, 4.0), n_select=2)
    assert sum(votes.values()) == 2
    # over +/- 4 mm a 4th-order polynomial matches the superellipse section to 1.5 um, below the
    # 2 um noise level: the lowest adequate order is poly4 (the paper's model for the fork)
    assert name == "poly4"


# --- real CAD meshes: a bead planted along a machined edge -----------------------------------

@pytest.mark.parametrize("name, step", [("angle_block.STL", 2.0), ("featuretype.STL", 4.0)])
def test_cad_edge_bead_found_with_height(name, step):
    """A bead planted on the longest machined edge of a bundled CAD mesh is found, height within 10 %."""
    run = edge_study.run_edge_case(name, step=step, rng=5, progress=False)
    r, h = run.result, run.true_height
    assert run.angle_deg == pytest.approx(90.0, abs=0.1)        # machined right-angle edges
    assert (h > 0.1).all() and len(h) >= 8
    # every processed section finds the bead; at most one section in ten may fail to fit
    # (a neighbouring feature in the window), and says so
    assert r.ok.mean() >= 0.9
    assert all(e for e, ok in zip(r.errors, r.ok) if not ok)
    assert r.burr[r.ok].all()
    np.testing.assert_allclose(r.height[r.ok], h[r.ok], rtol=0.10)
    # corner placement: the cutter centre is the radius away from the nominal CAD mesh
    np.testing.assert_allclose(run.surface_distance()[r.ok], r.radius, atol=0.010)


def test_concave_edge_refused():
    """Beads go on convex edges only: a concave edge is a clear error."""
    import trimesh

    from deburr_lab.cad.regions import sharp_edges
    from deburr_lab.sim import mesh_burrs

    # an L-shaped block: the inner edge of the L is concave
    a = trimesh.creation.box(extents=(20, 40, 10))
    b = trimesh.creation.box(extents=(20, 40, 10))
    b.apply_translation((10, 0, 10))
    a.apply_translation((0, 0, 0))
    L = trimesh.boolean.union([a, b], engine="manifold")
    concave = []
    for region in sharp_edges(L, 60.0):
        if region.length > 30:
            convex, _ = mesh_burrs.edge_geometry(L, region)
            if not convex:
                concave.append(region)
    assert concave
    with pytest.raises(DataError, match="concave"):
        mesh_burrs.plant_edge_burrs(L, concave[0], 0.3, 0.5)


def test_sweep_sections_are_the_engines_profiles():
    """The sweep runs its sections through the engine as one batch: each section's burrs are the
    engine's for the same rows and seeds, and its pose sits at the tallest segment's middle."""
    from deburr_lab.engine import Batch, run
    from deburr_lab.seeds import Seeds

    F = 6
    h = np.array([0.3, 0.4, 0.0, 0.5, 0.2, 0.0])
    x, z = _flat_scan(F, bump_height=h)
    frames = _straight_frames(F)
    r = sweep.sweep(x, z, None, frames, models="line", rng=4, progress=False, keep=True)
    res = run(Batch.from_arrays(x, z, np.isfinite(z)), "line", seeds=Seeds.spawned(4, F))
    np.testing.assert_array_equal(r.burr, h > 0)
    for k in range(F):
        mine, engine = r.results[k], res.profile(k)
        assert mine.burrs.segments == engine.burrs.segments
        np.testing.assert_array_equal(mine.inlier, engine.inlier)
        if h[k] > 0:
            top = max(engine.burrs.segments, key=lambda g: g.height_mm)
            assert r.height[k] == top.height_mm
            assert r.x_cut[k] == 0.5 * (top.x_start + top.x_end)
    assert r.results[0].toolpath is not None and len(r.results[0].toolpath) > 0


def test_fork_with_5um_sensor_noise(fork_run):
    """At 5 um noise (10x the LJ-X8080 preset) heights stay within 10 % and centres within 10 um.

    The burr height is the largest oriented distance in the segment, so it is biased up by about
    +3 noise sigmas: ~5 % on the 0.3 mm fin at 5 um (measured), ~10 % at 10 um.
    """
    from deburr_lab.studies.fork import near_change

    run = fork_study.run_case(step=3.0, rng=12, noise=0.005, progress=False, case=fork_run.case)
    r, h = run.result, run.true_height
    planted = (h > 0.1) & ~near_change(run.case.s, run.case.truth[0], 1.0)
    assert r.burr[planted].all() and not r.burr[h == 0].any()
    np.testing.assert_allclose(r.height[planted], h[planted], rtol=0.10)
    np.testing.assert_allclose(run.surface_distance[r.ok], r.radius, atol=0.010)


def test_tracking_warm_starts(flat):
    """Similar consecutive sections are fitted from the previous model (warm starts)."""
    h, frames, r = flat
    counts = r.tracking["line"]
    assert counts["warm"] + counts["cold"] == len(h)
    assert counts["warm"] >= len(h) - 3
    x, z = _flat_scan(len(h), bump_height=h)
    cold = sweep.sweep(x, z, None, frames, models="line", track=False, rng=3, progress=False)
    assert cold.tracking == {}
    np.testing.assert_array_equal(cold.burr, r.burr)
