"""Inspection against a golden part and against CAD (issue 14, notebook 08).

- ``fig30_inspect_real``: the real SICK EdgeMatcher3D match scan registered to its teach scan
  (the golden part, turned about half a turn in a fixture that did not move): deviation map, burr
  map, histogram, and the worst section against the golden scan.
- ``fig31_inspect_casting``: a simulated burred part (featuretype.STL with edge beads 0.05, 0.3,
  1 mm and a gate stub), misplaced by half a turn, 7/-5 degrees of tilt and a shift, on a table
  beside a fixture, against its CAD model.
"""
from pathlib import Path

import matplotlib.pyplot as plt

from deburr_lab.figures import figure
from deburr_lab.inspect import inspect
from deburr_lab.inspect.reference import ScanReference
from deburr_lab.inspect.report import deviation_figure, section_figure, worst_profiles
from deburr_lab.inspect.scanpoints import from_scan
from deburr_lab.inspect.segment import segment_part
from deburr_lab.inspect.simulate import pose_matrix, simulate_scan
from deburr_lab.io import Scan
from deburr_lab.io.mesh import load_mesh
from deburr_lab.io.sick import read_sick_json
from deburr_lab.paths import data_file, figures_dir
from deburr_lab.viz.images import save_png

__all__ = ["fig30_inspect_real", "fig31_inspect_casting", "real_pair", "casting"]

SEED = 0


def _sick(name, stride):
    scan = read_sick_json(data_file("sick", name))
    if stride > 1:          # every stride-th profile: the image tests' small variant
        scan = Scan(scan.x[::stride], scan.z[::stride], scan.valid[::stride],
                    y=scan.y[::stride], source=scan.source)
    return from_scan(scan)


def real_pair(stride=1):
    """The SICK teach/match pair inspected: ``InspectResult`` of match against teach."""
    scan = _sick("EdgeMatcher3D_matchImages.json", stride)
    ref = _sick("EdgeMatcher3D_teachImages.json", stride)
    return inspect(scan, ScanReference(ref, segment_part(ref)), rng=SEED)


def casting(n_profiles=400):
    """A simulated burred part on a table, misplaced, and its inspection: ``(sim, result)``."""
    sim = simulate_scan(load_mesh(data_file("cad", "featuretype.STL")),
                        pose_matrix(150.0, 7.0, -5.0, (10.0, -15.0, 3.0)),
                        burrs=(0.05, 0.3, 1.0), n_profiles=n_profiles, rng=SEED)
    return sim, inspect(sim.points, sim.reference, rng=SEED)


def _save(result, path, title):
    fig = deviation_figure(result)
    fig.suptitle(title, fontsize=10)
    if fig.get_layout_engine() is None:   # (the house style brings its own)
        if fig.get_layout_engine() is None:
            fig.tight_layout()
    paths = [save_png(fig, path)]
    worst = worst_profiles(result, n=1)
    if worst:
        fig, ax = plt.subplots(figsize=(9, 3.6))
        section_figure(result, worst[0], ax=ax)
        if fig.get_layout_engine() is None:
            fig.tight_layout()
        paths.append(save_png(fig, path.with_name(path.stem + "_section.png")))
    return paths


@figure("fig30_inspect_real", notebook="08-inspect-real-part.py", test_params={"stride": 4},
        caption="Inspection of the real SICK EdgeMatcher3D match scan against its teach scan (the "
                "golden part, turned about half a turn inside a fixture that did not move): the "
                "part segmented automatically, registered (FPFH + RANSAC, Tukey ICP), deviation "
                "map of the matched points, burr map, deviation histogram with epsilon, and the "
                "section through the highest remaining point against the golden scan.")
def fig30_inspect_real(out=None, stride=1):
    """Real SICK match scan against its golden teach scan."""
    out = Path(out) if out is not None else figures_dir()
    res = real_pair(stride)
    reg = res.registration
    return _save(res, out / "fig30_inspect_real.png",
                 f"SICK EdgeMatcher3D match vs teach: fitness {reg.fitness_part:.3f} (part), "
                 f"rmse {reg.rmse_mm * 1000:.0f} um, {int(res.burr.sum())} burr points of "
                 f"{int(res.matched.sum())} matched")


@figure("fig31_inspect_casting", notebook="08-inspect-real-part.py",
        test_params={"n_profiles": 120},
        caption="Inspection of a simulated burred part against its CAD model: featuretype.STL "
                "with beads of 0.05, 0.3 and 1 mm on three edges and a gate stub, turned 150 "
                "degrees, tilted 7/-5 degrees and shifted, on a table beside two fixture blocks; "
                "deviation map, the burrs as 3D regions, histogram, and the worst section with "
                "the CAD section cut in the laser plane.")
def fig31_inspect_casting(out=None, n_profiles=400):
    """Simulated burred part against its CAD model."""
    out = Path(out) if out is not None else figures_dir()
    _, res = casting(n_profiles)
    return _save(res, out / "fig31_inspect_casting.png",
                 f"featuretype.STL, burred, misplaced: {len(res.burrs)} burrs, "
                 f"rmse {res.registration.rmse_mm * 1000:.1f} um")
