"""Compile and cache every numba kernel once, so that no user run pays for the JIT.

``make`` runs ``python -m deburr_lab.warmup`` right after installing (scripts/bootstrap.sh). numba
writes the compiled code next to the sources (``__pycache__``, ``cache=True``), where every later
process - the command line, notebooks, tests - loads it in well under a second instead of
compiling for ~15 s. Each step goes through the public API on a tiny seeded input.
"""
import sys
import time

import numpy as np
import trimesh

from deburr_lab import fit as ransac
from deburr_lab import models
from deburr_lab.cad import sensor
from deburr_lab.engine import run_scan
from deburr_lab.engine.serialize import round_mm_array, scan_json_bytes
from deburr_lab.fit import corner
from deburr_lab.seeds import Seeds
from deburr_lab.io import csv as io_csv
from deburr_lab.io import npz as io_npz
from deburr_lab.sim import synthetic

__all__ = ["warm_up"]


def _kernel_families():
    """One model name per compiled family (a polynomial's degree is an argument, not a kernel)."""
    first = {}
    for name, (code, _) in models.KERNEL_MODELS.items():
        first.setdefault(code, name)
    return tuple(first.values())


def _ransac():
    for family in _kernel_families():
        prof = synthetic.make_profile(family, n_points=400, burrs=1, rng=0)
        assert ransac.ransac(prof.points, family, rng=0), family
    tracker = ransac.Tracker("line")
    prof = synthetic.make_profile("line", n_points=400, rng=1)
    tracker.fit(prof.points, rng=0)
    tracker.fit(prof.points, rng=0)
    assert ransac.track([prof.points, prof.points], "line", threshold=0.02, rng=0).success.all()


def _corner():
    prof = synthetic.make_profile("corner", n_points=600, rng=0)
    assert corner.fit_corner(prof.points, threshold=0.015, rng=0)
    # A rejected candidate (a ghost line under the first face).
    x = np.linspace(-16.0, 10.0, 520)
    x2 = np.linspace(10.0, 16.0, 121)[1:]
    xg = np.linspace(-10.0, 0.0, 160)
    pts = np.concatenate([np.column_stack((x, 0.0 * x)), np.column_stack((x2, 10.0 - x2)),
                          np.column_stack((xg, -1.0 + 0.1 * xg))])
    corner.fit_corner(pts, threshold=0.015, rng=0)
    # Points above the second face that are not clutter (a burr): the vertex tests after the
    # clutter fit.
    xb = np.linspace(11.0, 12.0, 40)
    pts = np.concatenate([pts[:640], np.column_stack((xb, 10.5 - xb))])
    assert corner.fit_corner(pts, threshold=0.015, rng=0)


def _engine():
    sequential = next(n for n, c in models.MODELS.items() if c.capabilities.sequential)
    for family in (*_kernel_families(), sequential):
        closed = models.get_model(family).capabilities.closed
        scan = synthetic.to_scan(synthetic.make_sweep(family, 3, n_points=300, burrs=1, rng=0,
                                                      **(dict(width=12.0) if closed else {})))
        res = run_scan(scan, model=family, rng=0)
        assert res.model[0] == family, family
        scan_json_bytes(res)
        run_scan(scan, model=family, rng=0, threshold=0.02, eps=0.01, sensor=(0.0, 50.0))
    round_mm_array(np.array([0.5, -1e-7, np.nan]))
    Seeds.spawned(0, 3).kernel_pairs([0, 1, 2])


def _superellipse():
    prof = synthetic.make_profile("superellipse", n_points=200, rng=0)
    models.Superellipse.from_params(**prof.params).residuals(prof.points)


def _sensor():
    box = trimesh.creation.box(extents=(40.0, 40.0, 10.0))
    pose = np.eye(4)
    pose[2, 3] = 5.0
    sensor.scan_mesh(box, pose[None], sensor.LaserLineSensor(n_points=64), rng=0)


STEPS = (("ransac kernels", _ransac), ("engine kernels", _engine), ("superellipse distance", _superellipse),
         ("CSV parser", io_csv.warm_up), ("NPZ reader", io_npz.warm_up), ("sensor shading", _sensor),
         ("corner kernels", _corner))


def warm_up(verbose=True):
    """Run every compiled path once; returns ``{step: seconds}``."""
    times = {}
    for name, step in STEPS:
        t0 = time.perf_counter()
        step()
        times[name] = time.perf_counter() - t0
        if verbose:
            print(f"warmup: {name}: {times[name]:.1f} s", flush=True)
    return times


if __name__ == "__main__":
    warm_up()
    sys.exit(0)
