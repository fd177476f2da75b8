"""Benchmark: a whole 3D sweep of the fork case, >= 1,000 sections, scan -> 3D tool path.

Targets: issue 5, req. 7: at most 10 s for the sweep of 1,000+ sections on this machine; issue 12,
req. 3: >= 16,000 sections/s per core (the LJ-X8080's profile rate), burr test and cutter pose
included. The sweep is what runs on the robot: scanned profiles in, 3D path out (fit, burr test,
cutter pose per section, mapping to the part frame), all sections through the engine as one
batch. The simulated scan itself (ray casting 3,200 points per section against the 139k-triangle
casting) is timed separately: on the robot the sensor makes it.

Usage::

    python benchmarks/bench_sweep.py [--step 0.28] [--repeats 3] [--json out.json]

Prints wall and CPU seconds per stage, the per-section cost (CPU time, best of ``--repeats``: the
machine is shared), where the time goes (cProfile, top functions), and the accuracy against the
planted truth, and writes them as JSON when asked.
"""
import argparse
import cProfile
import io
import json
import os
import pstats
import sys
import time
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

TARGET_S = 10.0
TARGET_RATE = 16_000.0      # sections per second per core


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--step", type=float, default=0.28, help="section spacing, mm (0.28: 1,030 sections)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--decimate", type=int, default=1)
    parser.add_argument("--profile", action="store_true", help="cProfile the sweep (slower)")
    parser.add_argument("--json", default=None, help="write the numbers to this file")
    args = parser.parse_args(argv)

    import numpy as np

    from deburr_lab import sweep
    from deburr_lab.studies import fork

    t0, c0 = time.perf_counter(), time.process_time()
    case = fork.fork_case(step=args.step)
    t1, c1 = time.perf_counter(), time.process_time()
    x, z, valid, poses = fork.scan_case(case, rng=1)
    t2, c2 = time.perf_counter(), time.process_time()
    # warm-up on a few sections: numba kernels load from their cache once per process
    sweep.sweep(x[:3], z[:3], valid[:3], poses[:3], models="poly4", s=case.s[:3],
                window=(-4.0, 4.0), rng=0, progress=False)
    kw = dict(models="poly4", s=case.s, window=(-4.0, 4.0), lead=20.0, rng=2, progress=None,
              decimate=args.decimate)
    best_cpu = best_wall = float("inf")
    for _ in range(args.repeats):
        t3, c3 = time.perf_counter(), time.process_time()
        result = sweep.sweep(x, z, valid, poses, **kw)
        t4, c4 = time.perf_counter(), time.process_time()
        best_cpu, best_wall = min(best_cpu, c4 - c3), min(best_wall, t4 - t3)
    if args.profile:
        prof = cProfile.Profile()
        prof.enable()
        sweep.sweep(x, z, valid, poses, **kw)
        prof.disable()
    else:
        prof = None
    t4 = time.perf_counter()
    csv = result.to_csv(Path(os.environ.get("TMPDIR", "/tmp")) / "bench_sweep_path.csv")
    t5 = time.perf_counter()

    n = len(result)
    dist = case.blade.nominal_distance(result.position[result.ok], case.t[result.ok])
    h = case.true_height()
    edge = fork.near_change(case.s, case.truth[0], 1.0)
    planted = (h > 0.1) & ~edge & result.ok
    rel = np.abs(result.height[planted] - h[planted]) / h[planted]
    out = {
        "sections": n, "step_mm": args.step, "decimate": args.decimate, "repeats": args.repeats,
        "points_per_profile": int(x.shape[1]),
        "points_in_window": float(np.mean(np.sum(valid & (np.abs(x) <= 4.0), axis=1))),
        "case_build_s": t1 - t0, "scan_s": t2 - t1, "scan_cpu_s": c2 - c1,
        "sweep_s": best_wall, "sweep_cpu_s": best_cpu, "csv_s": t5 - t4,
        "sweep_ms_per_section": 1e3 * best_cpu / n,
        "sections_per_cpu_s": n / best_cpu, "target_rate": TARGET_RATE,
        "meets_rate": bool(n / best_cpu >= TARGET_RATE),
        "target_s": TARGET_S, "meets_target": bool(best_wall <= TARGET_S),
        "ok_sections": int(result.ok.sum()), "burr_sections": int(result.burr.sum()),
        "missed": int((~result.burr[planted]).sum()),
        "height_rel_err_max": float(rel.max()), "height_rel_err_median": float(np.median(rel)),
        "centre_to_surface_err_max_um": float(1e3 * np.max(np.abs(dist - result.radius))),
        "load_average_1min": os.getloadavg()[0],
    }
    print(f"fork sweep: {n} sections, {out['points_in_window']:.0f} points per profile in the "
          f"+/- 4 mm window")
    print(f"  build case {out['case_build_s']:.2f} s | simulated scan {out['scan_s']:.2f} s "
          f"({n * x.shape[1] / 1e6:.2f} M rays)")
    print(f"  sweep scan -> 3D path (best of {args.repeats}): {out['sweep_s']:.3f} s wall, "
          f"{out['sweep_cpu_s']:.3f} s CPU = {out['sweep_ms_per_section']:.4f} ms/section = "
          f"{out['sections_per_cpu_s']:.0f} sections per CPU second (target >= "
          f"{TARGET_RATE:.0f}: {'met' if out['meets_rate'] else 'NOT met'}; load average "
          f"{out['load_average_1min']:.1f})")
    print(f"  accuracy: {out['missed']} missed of {int(planted.sum())} planted, height error "
          f"max {100 * out['height_rel_err_max']:.2f} %, centre-to-surface error max "
          f"{out['centre_to_surface_err_max_um']:.2f} um; path CSV {csv}")
    if prof:
        buf = io.StringIO()
        pstats.Stats(prof, stream=buf).sort_stats("tottime").print_stats(12)
        print("\nwhere the sweep's time goes (tottime):")
        print("\n".join(buf.getvalue().splitlines()[6:22]))
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
