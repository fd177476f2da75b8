"""Benchmark: burrs -> robot path -> gouge/holder check, removal simulation and export (issue 15).

Runs the fork case of :func:`deburr_lab.studies.robot.fork_flash_case` over the whole parting
line (flash over ~270 mm, 281 scanned sections) and the gate stub of
:func:`~deburr_lab.studies.robot.fork_gate_case`, then times each stage of the robot side on that
path, best of ``--repeat`` runs, in CPU seconds (``time.process_time``: the machine is shared,
wall time says more about the neighbours than about the code).

With ``--inspect PLACEMENT`` it instead runs ``inspect``'s path on the simulated burred
featuretype part (320 profiles, seed 0, 4 burrs found) once and prints the poses chosen per
burr, the check and the burred-mesh removal (docs/robot.md, "Measured through inspect").
Measured 2026-12-22 on the loaded 2-core machine (CPU s: poses 30-34, build + checks 27-29,
removal 14-16): end 4,122 rows, 5.7 um max penetration, 6 holder rows, scan burr 99.29 % cut,
burred mesh 81.80 % removed (was 37.0 %); flank 4,241 rows, 2.5 um, 7 holder rows (was 1,463),
96.35 % / 78.66 % (was 34.7 %).

Usage::

    python benchmarks/bench_robot.py [--repeat 3] [--json out.json] [--inspect end|flank]
"""
import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def best_cpu(func, repeat):
    times = []
    for _ in range(repeat):
        t = time.process_time()
        out = func()
        times.append(time.process_time() - t)
    return min(times), out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--json", default=None, help="write the numbers to this file")
    parser.add_argument("--inspect", default=None, choices=("end", "flank", "across"),
                        help="run inspect's path on the simulated featuretype part instead")
    args = parser.parse_args(argv)
    if args.inspect:
        return inspect_case(args.inspect, args.json)

    from deburr_lab.robot.build import build_toolpath
    from deburr_lab.robot.collision import check_path
    from deburr_lab.robot.export import export_program
    from deburr_lab.robot.removal import simulate_removal
    from deburr_lab.studies.robot import fork_flash_case, fork_gate_case

    results = {}
    for name, make in (("fork flash, whole parting line", lambda: fork_flash_case(20.0, 300.0)),
                       ("fork gate stub, 3 passes", fork_gate_case)):
        case = make()
        path, cutter = case.path, cutter_of(case)
        row = {"rows": len(path), "cut_rows": path.n_cut, "path_mm": float(path.s[-1])}
        row["build_s"], _ = best_cpu(lambda: build_toolpath(case.spans, cutter), args.repeat)
        row["collision_s"], rep = best_cpu(lambda: check_path(path, case.nominal, cutter),
                                           args.repeat)
        row["removal_s"], rem = best_cpu(lambda: simulate_removal(case.burred, case.nominal, path,
                                                                  cutter), args.repeat)
        row.update(poses=rep.n_poses, max_penetration_mm=rep.max_penetration,
                   holder_rows=int(len(rep.holder_rows)), burr_mm3=rem.before_mm3,
                   removed_pct=rem.removed_pct)
        with tempfile.TemporaryDirectory() as tmp:
            for fmt, ext in (("krl", ".src"), ("rapid", ".mod"), ("urscript", ".script"),
                             ("gcode", ".MPF")):
                row[f"export_{fmt}_s"], _ = best_cpu(
                    lambda: export_program(path, fmt, Path(tmp) / f"p{ext}"), args.repeat)
        results[name] = row
    print(f"CPU seconds, best of {args.repeat} (load average {os.getloadavg()[0]:.1f} on "
          f"{os.cpu_count()} cores)")
    keys = ["rows", "path_mm", "poses", "build_s", "collision_s", "removal_s", "export_krl_s",
            "export_rapid_s", "export_urscript_s", "export_gcode_s", "max_penetration_mm",
            "removed_pct"]
    print("| case | " + " | ".join(keys) + " |")
    print("|---" * (len(keys) + 1) + "|")
    for name, row in results.items():
        print(f"| {name} | " + " | ".join(f"{row[k]:.4g}" if isinstance(row[k], float) else
                                          str(row[k]) for k in keys) + " |")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1) + "\n")


def inspect_case(placement, json_out=None):
    """inspect's path (poses per contact, checks, removal) on the simulated featuretype part."""
    import dataclasses

    import numpy as np

    from deburr_lab.inspect import inspect, simulate
    from deburr_lab.inspect.toolpath import plan_toolpath
    from deburr_lab.io.mesh import load_mesh
    from deburr_lab.paths import data_file
    from deburr_lab.robot.tool import Cutter

    mesh = load_mesh(data_file("cad", "featuretype.STL"))
    sensor = dataclasses.replace(simulate.WIDE, n_points=1000)
    sim = simulate.simulate_scan(mesh, np.eye(4), burrs=(0.1, 0.3, 1.0), n_profiles=320,
                                 sensor=sensor, rng=0)
    burred, _ = simulate.plant_burrs(mesh, heights=(0.1, 0.3, 1.0))
    res = inspect(sim.points, sim.reference, init="identity", rng=0)
    tp = plan_toolpath(res, Cutter(placement=placement), burred=burred, nominal=mesh)
    s = tp.summary()
    out = {"placement": placement, "rows": s["rows"], "gouge": s["gouge"],
           "coverage": s["coverage"], "removal": s["removal"], "poses": s["poses"],
           "cpu_s": tp.seconds}
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(json.dumps(out, indent=1))
    if json_out:
        Path(json_out).write_text(json.dumps(out, indent=1) + "\n")


def cutter_of(case):
    from deburr_lab.robot.tool import Cutter

    return Cutter(**case.path.meta["cutter"])


if __name__ == "__main__":
    main()
