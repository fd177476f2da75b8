"""Small seeded simulated inspections shared by the tests/test_inspect_*.py modules."""
import dataclasses
import functools

import numpy as np

from deburr_lab.inspect import simulate
from deburr_lab.io.mesh import load_mesh
from deburr_lab.paths import data_file

#: A coarser WIDE sensor: 1,000 points a profile (0.16 mm pitch) keep each test small.
SMALL = dataclasses.replace(simulate.WIDE, n_points=1000)

#: Misplacement of issue 14 req. 1: half a turn about the sensor axis, tilt, shift.
POSE = simulate.pose_matrix(150.0, 7.0, -5.0, (10.0, -15.0, 3.0))


@functools.lru_cache(maxsize=None)
def mesh(name="featuretype.STL"):
    return load_mesh(data_file("cad", name))


@functools.lru_cache(maxsize=None)
def case(name="featuretype.STL", burrs=(0.1, 0.3, 1.0), n_profiles=320, seed=0, pose=None):
    """A simulated inspection (cached per arguments: the tests only read it)."""
    P = POSE if pose is None else np.asarray(pose, float).reshape(4, 4)
    return simulate.simulate_scan(mesh(name), P, burrs=burrs, n_profiles=n_profiles,
                                  sensor=SMALL, rng=seed)


@functools.lru_cache(maxsize=None)
def result(name="featuretype.STL", burrs=(0.1, 0.3, 1.0), n_profiles=320, seed=0, pose=None,
           init="auto"):
    """:func:`deburr_lab.inspect.inspect` of :func:`case` (cached: tests only read it)."""
    from deburr_lab.inspect import inspect

    sim = case(name, burrs, n_profiles, seed, pose)
    return sim, inspect(sim.points, sim.reference, init=init, rng=0)
