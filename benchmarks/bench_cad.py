"""Benchmark: CAD sections and simulated scans (issue 5, req. 7).

Targets on this machine (2 shared cores):
- 1,000 sections of a mesh in at most 2 s (``sections.cut_sections``, window 20 mm, segments split);
- a simulated scan of 1,000 profiles x 3,200 points in at most 2 s (``sensor.scan_mesh``, LJ-X8080:
  first-hit casts, shading, camera-shadow casts, noise and spikes).

Meshes: the real SICK hinge (17k triangles, not watertight), featuretype.STL (3.5k), the cast-like
bar built in code and, with ``--fork``, E2's bicycle-fork casting (``deburr_lab.sim.fork``). Paths: the
mesh's section by a plane through its centre (parting-line style), resampled to 1,000 frames.
Times are the best of ``--repeat`` runs (other jobs share the cores; the best run is the
machine's capability), after one warm-up (numba kernels load from the cache).

Usage::

    python benchmarks/bench_cad.py [--repeat 3] [--fork] [--json out.json]
"""
import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

TARGET_SECTIONS_S = 2.0
TARGET_SCAN_S = 2.0
N = 1000


def _best(func, repeat):
    times = []
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = func()
        times.append(time.perf_counter() - t0)
    return min(times), out


def _meshes(fork):
    from deburr_lab.io.mesh import load_mesh
    from deburr_lab.paths import data_file
    from deburr_lab.sim.castings import simple_casting

    meshes = {
        "SICK_Mesh_Hinge.ply": load_mesh(data_file("cad", "SICK_Mesh_Hinge.ply")),
        "featuretype.STL": load_mesh(data_file("cad", "featuretype.STL")),
        "simple_casting": simple_casting(length=80.0, width=36.0, height=24.0,
                                                  gate_radius=6.0, gate_height=8.0),
    }
    if fork:
        from deburr_lab.studies.fork import fork_case

        meshes["fork (deburr_lab.sim.fork)"] = fork_case().mesh
    return meshes


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--fork", action="store_true", help="also time E2's fork casting")
    parser.add_argument("--json", default=None, help="write the numbers to this file")
    args = parser.parse_args(argv)

    import numpy as np

    from deburr_lab import cad as sections
    from deburr_lab.cad import sensor

    rows = []
    for name, mesh in _meshes(args.fork).items():
        region = sections.parting_line(mesh, mesh.bounds.mean(0), (0.0, 0.0, 1.0))
        frames = sections.section_frames(region, region.length / (N - 0.5))[:N]
        sections.cut_sections(mesh, frames[:10])
        t_cut, cuts = _best(lambda: sections.cut_sections(mesh, frames, half_width=20.0), args.repeat)
        poses = sensor.sensor_poses(frames)
        ljx = sensor.LJX8080
        sensor.scan_mesh(mesh, poses[:4], sensor=ljx, rng=0)            # warm-up: scene, kernels
        t_scan, scan = _best(lambda: sensor.scan_mesh(mesh, poses, sensor=ljx, rng=0), args.repeat)
        row = {
            "mesh": name, "triangles": int(len(mesh.faces)), "watertight": bool(mesh.is_watertight),
            "frames": int(len(frames)), "sections_s": round(t_cut, 3),
            "mean_points_per_section": round(float(np.mean([len(c.points) for c in cuts])), 1),
            "closed_sections": int(sum(c.closed for c in cuts)),
            "scan_s": round(t_scan, 3), "profiles": int(scan.scan.z.shape[0]),
            "points_per_profile": int(scan.scan.z.shape[1]),
            "valid_fraction": round(float(scan.scan.valid.mean()), 3),
            "dropouts": scan.dropout_counts(),
        }
        rows.append(row)
        print(f"{name:26s} {row['triangles']:7d} tri  sections {t_cut:6.3f} s "
              f"(target {TARGET_SECTIONS_S} s)  scan {row['profiles']}x{row['points_per_profile']} "
              f"{t_scan:6.3f} s (target {TARGET_SCAN_S} s)  valid {row['valid_fraction']:.3f}", flush=True)
    ok = all(r["sections_s"] <= TARGET_SECTIONS_S and r["scan_s"] <= TARGET_SCAN_S for r in rows)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"all targets met: {ok}  (load average {load:.2f} on {os.cpu_count()} cores)")
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": rows, "targets_met": ok, "load": load}, indent=1))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
