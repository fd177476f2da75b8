"""Tests of deburr_lab.sensor: the simulated laser line sensor against meshes with known answers."""
from dataclasses import replace

import numpy as np
import pytest
import trimesh

from deburr_lab import cad as S
from deburr_lab.cad import sensor as SE
from deburr_lab.errors import DataError
from deburr_lab.sim.castings import simple_casting

QUIET = replace(SE.LJX8080, noise=0.0)


def _plate(top=0.0, size=200.0, thickness=6.0):
    plate = trimesh.creation.box(extents=(size, size, thickness))
    plate.apply_translation([0, 0, top - thickness / 2])
    return plate


def _looking_down(height=0.0, x=0.0, y=0.0):
    """Identity axes: profile x = world x, z = world z; reference plane at world z = height."""
    pose = np.eye(4)
    pose[:3, 3] = [x, y, height]
    return pose


def _slot_block(width=2.0, depth=10.0):
    """A 60 x 60 x 20 block, top at z = 0, with a slot along y centred at x = 0."""
    block = trimesh.creation.box(extents=(60, 60, 20))
    block.apply_translation([0, 0, -10])
    slot = trimesh.creation.box(extents=(width, 80, depth + 1))
    slot.apply_translation([0, 0, -depth / 2 + 0.5])
    return trimesh.boolean.difference([block, slot], engine="manifold")


def test_ljx8080_preset_is_the_datasheet():
    s = SE.LJX8080
    # Keyence LJ-X8080 as quoted in the paper, Sec. 3.
    assert (s.n_points, s.standoff, s.range_half, s.width_near, s.width_far) == (3200, 41.0, 20.5, 30.0, 39.0)
    assert s.noise == 0.0005 and s.frequency_hz == 16000.0
    assert (s.near, s.far) == (20.5, 61.5)
    assert s.width_at(20.5) == pytest.approx(30.0) and s.width_at(-20.5) == pytest.approx(39.0)


def test_flat_plate_at_known_height_gives_z_within_noise():
    plate = _plate(top=3.0)
    x, z, valid = SE.LJX8080.profile(plate, _looking_down(), rng=7)
    assert valid.all()
    sigma = SE.LJX8080.noise
    assert abs(z.mean() - 3.0) < 4 * sigma / np.sqrt(len(z))
    assert z.std() == pytest.approx(sigma, rel=0.05)
    _, z0, _ = QUIET.profile(plate, _looking_down(), rng=7)
    np.testing.assert_allclose(z0, 3.0, atol=1e-9)          # float64 hit refinement


@pytest.mark.parametrize("height", [15.0, 0.0, -15.0])
def test_field_width_widens_with_depth(height):
    x, z, valid = QUIET.profile(_plate(top=height), _looking_down())
    assert valid.all()
    assert np.ptp(x) == pytest.approx(QUIET.width_at(height), rel=1e-9)
    # evenly spaced columns across the field
    np.testing.assert_allclose(np.diff(x), np.ptp(x) / (QUIET.n_points - 1), rtol=1e-9)


def test_field_width_numbers_increase_from_near_to_far():
    widths = [np.ptp(QUIET.profile(_plate(top=h), _looking_down())[0]) for h in (20.0, 0.0, -20.0)]
    assert widths[0] < widths[1] < widths[2]
    assert widths[0] == pytest.approx(30.0 + 9.0 * 0.5 / 41.0, rel=1e-9)      # width_at(20)
    assert widths[2] == pytest.approx(39.0 - 9.0 * 0.5 / 41.0, rel=1e-9)      # width_at(-20)


def test_outside_the_measuring_range_is_a_dropout():
    scan = SE.scan_mesh(_plate(top=-25.0), _looking_down()[None], sensor=QUIET)
    assert not scan.scan.valid.any()
    assert scan.dropout_counts()["range"] == QUIET.n_points
    assert np.isnan(scan.scan.z).all() and np.isfinite(scan.scan.x).all()


def test_bottom_of_a_deep_narrow_slot_is_shadowed():
    block = _slot_block(width=2.0, depth=10.0)
    result = SE.scan_mesh(block, _looking_down()[None], sensor=QUIET)
    x, z, valid = result.scan.x[0], result.scan.z[0], result.scan.valid[0]
    reason = result.reason[0]
    in_slot = np.abs(x) < 1.0 - 1e-6
    # The camera sits 41 tan(25 deg) = 19.1 mm to the side: over a 10 mm deep slot its line
    # of sight moves 19.1 / 51 * 10 = 3.7 mm sideways, more than the 2 mm width.
    assert in_slot.sum() > 100
    assert not valid[in_slot].any()
    # Rays that reach the bottom are shadowed; the few outer rays of the fan that graze the
    # slot walls are too steep instead.
    shadow, steep = SE.DROPOUT_REASONS.index("shadow"), SE.DROPOUT_REASONS.index("steep")
    assert set(np.unique(reason[in_slot])) <= {shadow, steep}
    assert np.mean(reason[in_slot] == shadow) > 0.9
    top = np.abs(x) > 2.0
    assert valid[top].all()
    np.testing.assert_allclose(z[top], 0.0, atol=1e-9)
    # The same slot seen by a camera right beside the laser: the bottom is measured, 10 mm down.
    coaxial = replace(QUIET, camera_offset=(0.0, 0.0, QUIET.standoff))
    x2, z2, v2 = coaxial.profile(block, _looking_down())
    bottom = np.abs(x2) < 0.9
    assert v2[bottom].all()
    np.testing.assert_allclose(z2[bottom], -10.0, atol=1e-9)


def test_steep_faces_drop_out_and_moderate_ones_do_not():
    for angle, expect_valid in ((30.0, True), (85.0, False)):
        plate = _plate(top=0.0, size=60.0, thickness=2.0)
        plate.apply_transform(trimesh.transformations.rotation_matrix(np.radians(angle), [0, 1, 0]))
        result = SE.scan_mesh(plate, _looking_down()[None], sensor=QUIET)
        hits = result.reason[0] != SE.DROPOUT_REASONS.index("miss")
        assert hits.sum() > 50
        if expect_valid:
            valid = result.scan.valid[0]
            assert valid[np.abs(result.scan.x[0]) < 10].all()
            # on the tilted plane z = -tan(angle) x
            np.testing.assert_allclose(result.scan.z[0][valid], -np.tan(np.radians(angle)) * result.scan.x[0][valid],
                                       atol=1e-9)
        else:
            assert not result.scan.valid[0].any()
            assert set(np.unique(result.reason[0][hits])) <= {SE.DROPOUT_REASONS.index("steep"),
                                                              SE.DROPOUT_REASONS.index("view"),
                                                              SE.DROPOUT_REASONS.index("range")}


def test_mirror_face_reflects_the_laser_away_from_the_camera():
    mirror = replace(QUIET, specular=1.0)
    x, _, valid = mirror.profile(_plate(), _looking_down())
    # Known answer in 2D: a ray (dx, dz) mirrors to (dx, -dz); the point is seen only where
    # that direction is within the lobe of the direction to the camera.
    _, d = mirror.rays()
    cam = mirror.camera
    to_cam = np.c_[cam[0] - x, np.full_like(x, cam[2])]
    to_cam /= np.linalg.norm(to_cam, axis=1, keepdims=True)
    lobe = np.degrees(np.arccos(d[:, 0] * to_cam[:, 0] - d[:, 1] * to_cam[:, 1]))
    expected = np.exp(-0.5 * (lobe / mirror.specular_width_deg) ** 2) >= mirror.min_intensity
    np.testing.assert_array_equal(valid, expected)
    assert 0 < valid.sum() < 0.5 * len(valid)   # only where the mirror sends light to the camera
    assert not valid[x < 0].any()
    half = replace(QUIET, specular=0.5)
    _, z, valid = half.profile(_plate(), _looking_down())
    assert valid.all()                      # the diffuse half still returns enough light
    np.testing.assert_allclose(z, 0.0, atol=1e-9)


def test_spikes_are_rare_and_large():
    spiky = replace(QUIET, spike_rate=0.01, spike_height=2.0)
    result = SE.scan_mesh(_plate(), np.repeat(_looking_down()[None], 20, axis=0), sensor=spiky, rng=3)
    z = result.scan.z[result.scan.valid]
    spikes = np.abs(z) > 0.39                        # spikes are 0.2 .. 1.0 x 2 mm
    n = z.size
    assert abs(spikes.sum() - 0.01 * n) < 4 * np.sqrt(0.01 * 0.99 * n)
    assert np.all(np.abs(z[~spikes]) < 1e-9)
    assert np.abs(z).max() <= 2.0 + 1e-9


def test_same_seed_same_scan_and_other_seed_differs():
    block = _slot_block()
    poses = np.repeat(_looking_down()[None], 3, axis=0)
    poses[:, 1, 3] = [0.0, 1.0, 2.0]
    sensor = replace(SE.LJX8080, noise=0.003, spike_rate=0.002)
    a = SE.scan_mesh(block, poses, sensor=sensor, rng=11).scan
    b = SE.scan_mesh(block, poses, sensor=sensor, rng=11).scan
    c = SE.scan_mesh(block, poses, sensor=sensor, rng=12).scan
    np.testing.assert_array_equal(a.z, b.z)
    np.testing.assert_array_equal(a.valid, b.valid)
    assert not np.allclose(a.z[a.valid], c.z[c.valid])


def test_scan_along_a_region_returns_a_scan_on_the_part():
    part = simple_casting()
    region = S.parting_line(part, (0, 0, 0), (0, 0, 1))
    frames = S.section_frames(region, 2.0)
    poses = SE.sensor_poses(frames)
    result = SE.scan_mesh(part, poses, sensor=QUIET, source="casting")
    scan = result.scan
    from deburr_lab.io.scan import Scan
    assert isinstance(scan, Scan)
    assert scan.z.shape == (len(frames), 3200) and len(scan) == len(frames)
    np.testing.assert_allclose(scan.y, np.r_[0, np.cumsum(np.linalg.norm(np.diff(frames[:, :3, 3], axis=0), axis=1))])
    np.testing.assert_array_equal(scan.meta["poses"], poses)
    assert scan.meta["sensor"]["name"] == "Keyence LJ-X8080" and scan.source == "casting"
    assert 0.2 < scan.valid.mean() < 1.0
    points = result.points_3d()
    _, dist, _ = part.nearest.on_surface(points[::97])
    assert dist.max() < 1e-6
    # Sections and profiles share the local frame: the profile at the path point sits on z = 0.
    centre = np.argmin(np.abs(scan.x), axis=1)
    ok = scan.valid[np.arange(len(scan)), centre]
    assert ok.mean() > 0.9
    np.testing.assert_allclose(scan.z[np.arange(len(scan)), centre][ok], 0.0, atol=0.02)


def test_sensor_poses_standoff_and_lead():
    frames = S.section_frames(S.Region("edge", [(0, 0, 0), (10, 0, 0)], (0, 0, 1)), 5.0)
    poses = SE.sensor_poses(frames, standoff=45.0, lead=3.0)
    np.testing.assert_allclose(poses[:, :3, :3], frames[:, :3, :3])
    np.testing.assert_allclose(poses[:, :3, 3] - frames[:, :3, 3], np.tile([3.0, 0, 4.0], (3, 1)))
    _, z, valid = QUIET.profile(_plate(top=0.0), poses[1])
    assert valid.all()
    np.testing.assert_allclose(z, QUIET.standoff - 45.0, atol=1e-9)    # the path point is 4 mm low


def test_bad_inputs():
    with pytest.raises(DataError, match="poses"):
        SE.scan_mesh(_plate(), np.eye(3))
    bad = np.eye(4)
    bad[0, 0] = 2.0
    with pytest.raises(DataError, match="orthonormal"):
        SE.scan_mesh(_plate(), bad)
    with pytest.raises(DataError, match="range_half"):
        SE.LaserLineSensor(standoff=10.0, range_half=20.0)
    with pytest.raises(DataError, match="specular"):
        SE.LaserLineSensor(specular=2.0)


def test_cached_scene_follows_the_mesh_and_keeps_it_copyable():
    plate = _plate(top=1.0)
    _, z, _ = QUIET.profile(plate, _looking_down())
    np.testing.assert_allclose(z, 1.0, atol=1e-9)
    S.cut_sections(plate, _looking_down()[None])
    copy = plate.copy()                       # no unpicklable cache in the metadata
    assert not any(k.startswith("_") for k in copy.metadata)
    plate.apply_translation([0, 0, 2.0])      # moved: the cached scene must not be reused
    _, z, _ = QUIET.profile(plate, _looking_down())
    np.testing.assert_allclose(z, 3.0, atol=1e-9)
    frame = np.eye(4)
    frame[:3, :3] = [[0, 1, 0], [0, 0, 1], [1, 0, 0]]   # columns: x = world z, y = world x, z = world y
    top = S.cut_sections(plate, frame[None], half_width=5.0)[0]
    assert top.points[:, 0].max() == pytest.approx(3.0)


def test_camera_offset_along_the_scan_direction_looks_down_the_slot():
    # The same 2 x 10 mm slot (along y), camera 19.1 mm behind the laser plane instead of beside
    # it: the line of sight runs along the slot, so its bottom is measured at z = -10.
    block = _slot_block(width=2.0, depth=10.0)
    behind = replace(QUIET, camera_offset=(0.0, QUIET.standoff * np.tan(np.radians(25.0)), QUIET.standoff))
    x, z, valid = behind.profile(block, _looking_down())
    bottom = np.abs(x) < 0.9
    assert bottom.sum() > 100 and valid[bottom].all()
    np.testing.assert_allclose(z[bottom], -10.0, atol=1e-9)
