"""Benchmark of ``deburr-lab inspect`` (issue 14): pose error, burr scores and CPU time per stage.

Simulated: each bundled CAD part that fits the wide sensor's field (featuretype, angle_block,
idler_riser, fandisk; plate_holes is wider than the field, the hinge taller than its range) is
given burrs (edge beads 0.05 / 0.3 / 1.0 mm, a gate stub), misplaced by a seeded random pose
(any turn about the sensor axis, up to 10 degrees of tilt, up to 20 mm of shift), set on a table
beside a fixture, scanned 1,000 x 3,200 (:mod:`deburr_lab.inspect.simulate`) and inspected.
Real: the SICK EdgeMatcher3D match scan against its teach scan (golden part), both ways.

Each simulated scan is inspected with both nominals (``--nominal surface``, the default, and
``section``, the paper's CAD section per profile); the golden-scan pair has no CAD section and
runs with the surface's local-plane query only.

CPU seconds (``time.process_time``: the machine is shared, wall time means little), one run
each. Writes ``benchmarks/results_inspect.md``.

    python benchmarks/bench_inspect.py [--quick] [--nominal surface,section]
"""
import argparse
import os
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from deburr_lab.inspect import inspect
from deburr_lab.inspect.reference import load_reference
from deburr_lab.inspect.registration import apply, pose_error
from deburr_lab.inspect.scanpoints import read_scan_points
from deburr_lab.inspect.simulate import pose_matrix, simulate_scan
from deburr_lab.io.mesh import load_mesh
from deburr_lab.paths import data_file

PARTS = ("featuretype.STL", "angle_block.STL", "idler_riser.STL", "fandisk.obj")


def random_pose(rng):
    """Any turn about z, a tilt of up to 10 degrees in a random direction, a shift <= 20 mm."""
    tilt = rng.uniform(0, 10)
    direction = rng.uniform(0, 2 * np.pi)
    shift = rng.normal(size=3)
    shift *= rng.uniform(0, 20) / np.linalg.norm(shift)
    return pose_matrix(rng.uniform(-180, 180), tilt * np.cos(direction), tilt * np.sin(direction),
                       shift)


def burr_scores(sim, res):
    truth = sim.on_burr & (sim.height > res.eps_mm)
    tp, fp = np.sum(res.burr & truth), np.sum(res.burr & ~truth)
    fn = np.sum(~res.burr & truth)
    f1 = 2 * tp / max(2 * tp + fp + fn, 1)
    false_design = np.sum(res.burr & sim.on_part) / max(sim.on_part.sum(), 1)
    out5 = int(np.sum(sim.on_part & res.matched & (res.deviation > 5 * res.sigma_mm)))
    errs = []
    cad = apply(np.linalg.inv(sim.pose), sim.points.points)
    beads = [t for t in sim.truths if t.kind == "edge"]
    # each burr point belongs to its nearest bead (idler_riser's 0.3 and 1 mm beads run on
    # neighbouring chamfer edges, within one another's reach)
    dist = np.stack([cKDTree(t.path).query(cad, k=1)[0] for t in beads]) if beads else None
    for j, t in enumerate(beads):
        h = t.height.max()
        # this bead's burr points: on a burr body near its root line, nearer it than the others
        on = (sim.on_burr & res.burr & (dist[j] <= t.width.max() + h)
              & (dist[j] == dist.min(axis=0)))
        ids, cnt = np.unique(res.burr_id[on], return_counts=True)
        if len(ids):
            got = res.burrs[int(ids[np.argmax(cnt)])]["max_height_mm"]
            errs.append((h, got, len(ids)))
    return f1, false_design, out5, errs


def _stage_times(t):
    """The nominal stage's time, with the section nominal's cut / select / fit inside it."""
    inner = ""
    if "section_cut" in t:
        inner = (f" [cut {t['section_cut']:.2f}, select {t['section_select']:.2f}, "
                 f"fit {t['section_fit']:.2f}]")
    return (f"{t['segment']:.2f}, {t['registration']:.2f}, {t['closest']:.2f}, "
            f"{t['nominal']:.2f}{inner}, {t['burrs']:.2f}")


def simulated(n_profiles, seed, nominals=("surface", "section")):
    lines = ["| part | nominal | pose (yaw, tilt deg) | pose error deg / mm | F1 | false burr / design | "
             "design > 5 sigma | bead heights true -> found (burrs it is split into) | CPU s: segment, "
             "register, closest, nominal [section: cut, select, fit], burrs |",
             "|---|---|---|---|---|---|---|---|---|"]
    rng = np.random.default_rng(seed)
    for name in PARTS:
        mesh = load_mesh(data_file("cad", name))
        P = random_pose(rng)
        sim = simulate_scan(mesh, P, burrs=(0.05, 0.3, 1.0), n_profiles=n_profiles, rng=seed)
        for nominal in nominals:
            t0 = time.process_time()
            res = inspect(sim.points, sim.reference, rng=seed, check=False, nominal=nominal)
            total = time.process_time() - t0
            ang, dist = pose_error(res.registration.transform, np.linalg.inv(P),
                                   sim.points.points[sim.on_part].mean(0))
            f1, fd, out5, errs = burr_scores(sim, res)
            yaw = np.degrees(np.arctan2(P[1, 0], P[0, 0]))
            tilt = np.degrees(np.arccos(np.clip(P[2, 2], -1, 1)))
            beads = ", ".join(f"{h:g} -> {g:.4f} ({k})" for h, g, k in errs)
            extra = ""
            if res.section is not None:
                extra = f" <br>{res.section!r}"
            lines.append(f"| {name} | {nominal} | {yaw:.1f}, {tilt:.1f} | {ang:.4f} / {dist:.4f} | "
                         f"{f1:.3f} | {fd:.2e} | {out5} | {beads}{extra} | {_stage_times(res.timings)} "
                         f"(total {total:.2f}) |")
            print(lines[-1], flush=True)
    return lines


def real():
    lines = ["| scan vs golden | turn found (deg) | fitness (all / part) | rmse mm | noise sigma mm "
             "| matched | burr points (% of matched) | burrs | CPU s |", "|---|---|---|---|---|---|---|---|---|"]
    for scan, ref in (("match", "teach"), ("teach", "match")):
        sp = read_scan_points(data_file("sick", f"EdgeMatcher3D_{scan}Images.json"))
        t0 = time.process_time()
        reference = load_reference(data_file("sick", f"EdgeMatcher3D_{ref}Images.json"))
        res = inspect(sp, reference, rng=0)
        total = time.process_time() - t0
        reg = res.registration
        yaw = np.degrees(np.arctan2(reg.transform[1, 0], reg.transform[0, 0]))
        nb = int(res.burr.sum())
        lines.append(f"| {scan} vs {ref} | {yaw:.2f} | {reg.fitness:.3f} / {reg.fitness_part:.3f} | "
                     f"{reg.rmse_mm:.4f} | {reg.sigma_mm:.4f} | {int(res.matched.sum())} | {nb} "
                     f"({100.0 * nb / max(res.matched.sum(), 1):.3f} %) | {len(res.burrs)} | "
                     f"{total:.1f} |")
        print(lines[-1], flush=True)
    return lines


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="300 profiles instead of 1,000")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--nominal", default="surface,section",
                    help="comma-separated nominals to run on the simulated scans")
    args = ap.parse_args()
    n = 300 if args.quick else 1000
    out = ["# deburr-lab inspect benchmark", "",
           f"Simulated 1 scan per part, {n} x 3,200 points, seed {args.seed}; CPU seconds on a "
           f"shared 2-core machine (load average {os.getloadavg()[0]:.1f} at the start).", ""]
    out += simulated(n, args.seed, tuple(args.nominal.split(","))) + ["", "Real SICK EdgeMatcher3D teach/match pair:", ""] + real()
    path = Path(__file__).with_name("results_inspect.md")
    path.write_text("\n".join(out) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
