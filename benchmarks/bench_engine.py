"""Benchmark: the engine end to end through the command line (issue 12, requirement 3).

Every number is CPU time per *extra* profile through ``deburr_lab.cli.main`` in a fresh process:
``(T(n_big) - T(n_small)) / (n_big - n_small)``, each ``T`` the best of ``--repeats`` runs after
one run that loads the numba caches, on scans whose profiles differ from each other (each profile
a different seeded part: 2-10 um noise, 5-50 % outliers, dropouts; the recipe of
``benchmarks/bench_ransac.py``), so that tracking cannot help: every fit is a cold start.
``skimage.measure.ransac`` fits the same profiles in the same run, in this process, with the
same threshold (``bench_ransac.skimage_fit``; median CPU ms per profile), so the ratio is taken
between numbers measured under the same load.

Cases:

- ``scan --npz`` and ``scan --json`` per family (line, poly4, circle, corner; ``--model auto``
  on poly4 parts; ellipse/superellipse on a few profiles with ``--slow``);
- ``scan --plan`` (region-profiles per second) on the bundled real SICK StripGroove scan with
  its plan, ``--npz`` and ``--json``;
- the sweep is ``benchmarks/bench_sweep.py``.

Usage::

    python benchmarks/bench_engine.py [--quick] [--slow] [--json out.json] [--repo DIR]

``--repo DIR`` runs the command line of another checkout (e.g. an older revision extracted with
``git worktree add``), for before/after tables; the profiles and skimage fits stay this one's.
The machine is shared: the CPU time of the timed process is reported, not wall time.
"""
import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import textwrap  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

from bench_ransac import make_profiles, skimage_fit, threshold_of  # noqa: E402

from deburr_lab.io.npz import write_scan_npz  # noqa: E402
from deburr_lab.sim.synthetic import to_scan  # noqa: E402

# The command line inside a fresh process: one untimed run (imports, numba caches), then the
# best CPU time of REPEATS runs, each writing a new output file.
_TIMER = textwrap.dedent("""
    import os, sys, time
    from deburr_lab.cli import main
    repeats, args = int(sys.argv[1]), sys.argv[2:]
    code = main(args)
    assert code in (0, 1), code
    best = float("inf")
    for _ in range(repeats):
        os.unlink(args[-1])
        t0 = time.process_time()
        main(args)
        best = min(best, time.process_time() - t0)
    print(best)
""")


def cli_cpu(args, repeats, repo):
    env = dict(os.environ, PYTHONPATH=str(repo))
    out = subprocess.run([sys.executable, "-c", _TIMER, str(repeats), *args], env=env,
                         capture_output=True, text=True, cwd=str(repo))
    if out.returncode != 0:
        raise RuntimeError(f"{' '.join(args)}: {out.stderr.strip()[-400:]}")
    return float(out.stdout.split()[-1])


def per_extra(make_args, n_small, n_big, repeats, repo):
    """CPU ms per extra profile and the two totals (s)."""
    t_small = cli_cpu(make_args(n_small), repeats, repo)
    t_big = cli_cpu(make_args(n_big), repeats, repo)
    return 1e3 * (t_big - t_small) / (n_big - n_small), t_small, t_big


def skimage_ms(family, profiles):
    """Median CPU ms of ``skimage.measure.ransac`` per profile (same threshold and seeds)."""
    times = []
    for k, prof in enumerate(profiles):
        c0 = time.process_time()
        skimage_fit(family, prof.points, threshold_of(prof), 1000 + k)
        times.append(time.process_time() - c0)
    return 1e3 * statistics.median(times)


def family_cases(families, n_small, n_big, repeats, repo, tmp, log, seed):
    rows = []
    for family, model in families:
        profiles = make_profiles(family, n_big, seed)
        paths = {}
        for n in (n_small, n_big):
            paths[n] = Path(tmp) / f"{family}-{n}.npz"
            write_scan_npz(to_scan(profiles[:n]), paths[n])
        sk = skimage_ms(family, profiles[: min(n_big, 40)])
        row = {"family": family, "model": model, "skimage_ms": sk}
        for fmt in ("npz", "json"):
            def args(n, fmt=fmt):
                return ["scan", str(paths[n]), "--model", model, f"--{fmt}",
                        str(Path(tmp) / f"out-{family}-{model}-{n}.{fmt}")]
            ms, ts, tb = per_extra(args, n_small, n_big, repeats, repo)
            row[f"{fmt}_ms"] = ms
            row[f"{fmt}_totals_s"] = (ts, tb)
        row["json_over_npz"] = row["json_ms"] / row["npz_ms"] if row["npz_ms"] > 0 else None
        row["npz_vs_skimage"] = sk / row["npz_ms"] if row["npz_ms"] > 0 else None
        row["json_vs_skimage"] = sk / row["json_ms"] if row["json_ms"] > 0 else None
        log(f"  {family:12s} --model {model:12s} npz {row['npz_ms']:8.3f} ms  json "
            f"{row['json_ms']:8.3f} ms  skimage {sk:8.3f} ms  (npz {row['npz_vs_skimage']:.1f}x, "
            f"json {row['json_vs_skimage']:.1f}x faster; json/npz {row['json_over_npz']:.2f})")
        rows.append(row)
    return rows


def plan_case(repeats, repo, tmp, log, n_small=50):
    """Region-profiles per second of ``scan --plan`` on the real StripGroove scan."""
    from deburr_lab.io.sick import load_sick
    from deburr_lab.io.scan import Scan

    scan = load_sick("StripGroove")
    plan = HERE.parent / "data" / "plans" / "stripgroove.yaml"
    n_big = len(scan)
    paths = {}
    for n in (n_small, n_big):
        sub = Scan(x=scan.x[:n], z=scan.z[:n], valid=scan.valid[:n], y=scan.y[:n],
                   ids=scan.ids[:n], counts=scan.counts[:n])
        paths[n] = Path(tmp) / f"strip-{n}.npz"
        write_scan_npz(sub, paths[n])
    out = {"scan": "StripGroove", "profiles": n_big, "regions": 3}
    for fmt in ("npz", "json"):
        def args(n, fmt=fmt):
            return ["scan", str(paths[n]), "--plan", str(plan), f"--{fmt}",
                    str(Path(tmp) / f"plan-{n}.{fmt}")]
        ms, ts, tb = per_extra(args, n_small, n_big, repeats, repo)
        out[f"{fmt}_ms_per_profile"] = ms
        out[f"{fmt}_region_profiles_per_s"] = 3e3 / ms if ms > 0 else None
        log(f"  plan StripGroove --{fmt}: {ms:.3f} ms per profile = "
            f"{out[f'{fmt}_region_profiles_per_s']:.0f} region-profiles/s (target >= 5,000)")
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small scans, one repeat")
    ap.add_argument("--slow", action="store_true", help="also ellipse and superellipse")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seed", type=int, default=20240)
    ap.add_argument("--repo", default=str(HERE.parent), help="checkout whose CLI is timed")
    ap.add_argument("--only", default=None, help="comma-separated families (and 'plan')")
    ap.add_argument("--json", default=None, help="write the numbers to this file")
    args = ap.parse_args(argv)

    def log(msg):
        print(msg, flush=True)

    repeats = 1 if args.quick else args.repeats
    n_small, n_big = (10, 40) if args.quick else (20, 200)
    families = [("line", "line"), ("poly4", "poly4"), ("circle", "circle"),
                ("corner", "corner"), ("poly4", "auto")]
    if args.only:
        keep = set(args.only.split(","))
        families = [f for f in families if f[0] in keep or f[1] in keep]
    log(f"[bench_engine] CLI of {args.repo}; load average {os.getloadavg()[0]:.1f} on "
        f"{os.cpu_count()} cores; CPU time, best of {repeats}; {n_small} vs {n_big} profiles")
    result = {"repo": args.repo, "repeats": repeats, "n_small": n_small, "n_big": n_big,
              "load_average_start": os.getloadavg()[0]}
    with tempfile.TemporaryDirectory() as tmp:
        result["families"] = family_cases(families, n_small, n_big, repeats, args.repo, tmp, log,
                                          args.seed)
        if args.slow:
            result["families"] += family_cases([("superellipse", "superellipse")], 3, 8, 1,
                                               args.repo, tmp, log, args.seed)
        if not args.only or "plan" in args.only.split(","):
            result["plan"] = plan_case(repeats, args.repo, tmp, log)
    result["load_average_end"] = os.getloadavg()[0]
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
