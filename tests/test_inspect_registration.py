"""Registration: known poses recovered, bad or ambiguous registrations refused."""
import numpy as np
import pytest
import trimesh
from inspect_cases import POSE, SMALL, case, mesh, result

from deburr_lab.inspect import RegistrationError, inspect, simulate
from deburr_lab.inspect.reference import MeshReference
from deburr_lab.inspect.registration import noise_sigma, pose_error, refine, voxel_down


def test_half_turn_tilt_and_shift_recovered_to_issue_tolerance():
    sim, res = result()
    ang, dist = pose_error(res.registration.transform, np.linalg.inv(sim.pose),
                           sim.points.points.mean(0))
    # issue 14 req. 1: <= 0.02 degrees and <= 0.02 mm
    assert ang <= 0.02 and dist <= 0.02, (ang, dist)
    assert res.registration.rmse_mm < 3 * SMALL.noise
    # the table and the fixture blocks are never matched, never burr
    assert not (res.matched & sim.background).any()


def test_identity_init_keeps_a_scan_already_in_the_cad_frame():
    sim, res = result(pose=tuple(np.eye(4).ravel()), burrs=(), init="identity")
    ang, dist = pose_error(res.registration.transform, np.eye(4), sim.points.points.mean(0))
    # straight down, no tilt, at this test's 0.16 x 0.44 mm pitch only the few walls of holes and
    # pockets hold x and y: 0.03 mm here (full resolution, tilted: <= 0.014 mm, results_inspect.md)
    assert ang <= 0.02 and dist <= 0.03, (ang, dist)
    assert res.registration.method.startswith("init")


@pytest.mark.slow       # (the command-line test of exit 2 covers this in the fast suite)
def test_wrong_reference_does_not_hold():
    sim = case()
    other = MeshReference(mesh("angle_block.STL"))
    with pytest.raises(RegistrationError, match="registration does not hold.*fitness"):
        inspect(sim.points, other, rng=0)


def test_symmetric_part_is_ambiguous():
    # a plain block: turned half a turn it fits exactly as well - an error, not a guess
    box = trimesh.creation.box(extents=[60.0, 30.0, 20.0])
    box.apply_translation([0, 0, 10.0])
    sim = simulate.simulate_scan(box, POSE, burrs=(), n_profiles=200, sensor=SMALL,
                                 fixture=False, rng=1)
    with pytest.raises(RegistrationError, match="ambiguous"):
        inspect(sim.points, MeshReference(box), rng=0)


def test_noise_sigma_recovers_the_simulated_noise():
    sim = case(burrs=())
    assert noise_sigma(sim.points) == pytest.approx(SMALL.noise, rel=0.25)


def test_voxel_down_is_repeatable_and_averages():
    pts = np.array([[0.1, 0.1, 0.0], [0.3, 0.3, 0.0], [1.5, 0.2, 0.0]])
    out = voxel_down(pts, 1.0)
    assert out.tolist() == [[0.2, 0.2, 0.0], [1.5, 0.2, 0.0]]


def test_face_borders_hold_a_flat_part_sideways():
    # only the top face of a 20 x 20 mm block is seen (0.1 mm grid over all of it): its plane says
    # nothing about x and y, but the points hanging over its borders when the pose is 0.3 mm off
    # are pulled back to the edges (point-to-point at a border), until none hangs over
    box = trimesh.creation.box(extents=[20.0, 20.0, 10.0])
    g = np.arange(-9.95, 10.0, 0.1)
    gx, gy = np.meshgrid(g, g)
    top = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, 5.0)])
    start = np.eye(4)
    start[:3, 3] = [0.3, -0.2, 0.0]
    T, _, _, converged = refine(top, MeshReference(box), start, k=1.0)
    # (face plane residuals alone: it stays 0.3 mm off; any offset up to half a grid step fits)
    assert converged and np.all(np.abs(T[:2, 3]) <= 0.05 + 1e-6), T[:3, 3]
