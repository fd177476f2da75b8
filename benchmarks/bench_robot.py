"""Benchmark: burrs -> robot path -> gouge/holder check, removal simulation and export (issue 15).

Runs the fork case of :func:`deburr_lab.studies.robot.fork_flash_case` over the whole parting
line (flash over ~270 mm, 281 scanned sections) and the gate stub of
:func:`~deburr_lab.studies.robot.fork_gate_case`, then times each stage of the robot side on that
path, best of ``--repeat`` runs, in CPU seconds (``time.process_time``: the machine is shared,
wall time says more about the neighbours than about the code).

Usage::

    python benchmarks/bench_robot.py [--repeat 3] [--json out.json]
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
    args = parser.parse_args(argv)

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


def cutter_of(case):
    from deburr_lab.robot.tool import Cutter

    return Cutter(**case.path.meta["cutter"])


if __name__ == "__main__":
    main()
