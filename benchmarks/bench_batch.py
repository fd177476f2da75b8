"""Benchmark: batch throughput on a distributed.LocalCluster, 1 worker against 2 (issue 16 req 2).

Target: with 2 worker processes on the 2 cores, at least 1.7x the scans per second of 1 worker,
on a batch of 20 scans. The scans are seeded synthetic sweeps (``make_sweep("poly4", ...)``,
planted burrs), each run through ``deburr-lab scan --json`` exactly as ``deburr-lab batch`` does
(the same :class:`deburr_lab.batch.ScanTask`). Each cluster is started, and each worker warmed
with one small scan (imports, numba's cache), before the clock starts: the throughput is that of
a cell controller whose cluster is up, and the start-up is reported apart. Every configuration
runs ``--repeat`` times, alternating 1 and 2 workers so that both see the same neighbours on a
shared machine; the ratio is taken on the best (shortest) wall time of each, and the median is
printed too.

Usage::

    python benchmarks/bench_batch.py [--scans 20] [--profiles 150] [--repeat 3] [--json out.json]
"""
import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

TARGET_RATIO = 1.7


def make_scans(folder, n_scans, n_profiles, n_points):
    from deburr_lab.io import write_scan_npz
    from deburr_lab.sim.synthetic import make_sweep, to_scan

    paths = []
    for k in range(n_scans):
        sweep = make_sweep("poly4", n_profiles, rng=1000 + k, n_points=n_points, width=30.0,
                           burrs=2)
        path = Path(folder) / f"scan{k:02d}.npz"
        write_scan_npz(to_scan(sweep), path)
        paths.append(str(path))
    return paths


def tasks_for(paths):
    from deburr_lab.batch import ScanTask, write_scan_page
    from deburr_lab.cli.batch import run_command

    return [ScanTask(input=p, name=Path(p).stem, command="scan",
                     argv=(p, "--model", "poly4", "--seed=0", "--json", "{out}/result.json",
                           "--quiet"), runner=run_command, page=write_scan_page) for p in paths]


def _worker_cpu():
    import psutil

    t = psutil.Process().cpu_times()
    return t.user + t.system


def timed_batch(client, tasks, out):
    """(wall s, CPU s the workers used) of one batch on the client's cluster."""
    from deburr_lab.batch import run_batch

    before = client.run(_worker_cpu)
    start = time.perf_counter()
    result = run_batch(tasks, out, scheduler=client.scheduler.address, resume=False)
    wall = time.perf_counter() - start
    after = client.run(_worker_cpu)
    assert not result.failed, result.failed
    return wall, sum(after[w] - before[w] for w in after)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scans", type=int, default=20)
    parser.add_argument("--profiles", type=int, default=300,
                        help="profiles per scan (a few hundred: a real scan, and the issue's chunk)")
    parser.add_argument("--points", type=int, default=1600, help="points per profile")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--json", default=None, help="write the numbers to this file")
    args = parser.parse_args(argv)

    from distributed import Client

    from deburr_lab.batch.run import local_cluster

    work = Path(tempfile.mkdtemp(prefix="bench_batch_"))
    (work / "in").mkdir()
    (work / "warm").mkdir()
    tasks = tasks_for(make_scans(work / "in", args.scans, args.profiles, args.points))
    warm = tasks_for(make_scans(work / "warm", 2, 5, 200))
    clusters, clients, startup = {}, {}, {}
    walls = {1: [], 2: []}
    cores = {1: [], 2: []}
    try:
        for n in (1, 2):
            t0 = time.perf_counter()
            clusters[n] = local_cluster(n)       # the batch's own cluster settings
            clients[n] = Client(clusters[n])
            clients[n].wait_for_workers(n)
            timed_batch(clients[n], warm[:n], work / f"warm{n}")
            startup[n] = time.perf_counter() - t0
        for r in range(args.repeat):
            for n in ((1, 2) if r % 2 == 0 else (2, 1)):
                wall, cpu = timed_batch(clients[n], tasks, work / f"o{n}")
                walls[n].append(wall)
                cores[n].append(cpu / wall)
                print(f"run {r + 1}: {n} worker(s): {wall:.2f} s wall, "
                      f"{args.scans / wall:.3f} scans/s, workers used {cpu / wall:.2f} cores, "
                      f"load {os.getloadavg()[0]:.1f}", flush=True)
    finally:
        for n in clusters:
            clients[n].close()
            clusters[n].close()
    best = {n: min(w) for n, w in walls.items()}
    ratio = best[1] / best[2]
    median_ratio = statistics.median(walls[1]) / statistics.median(walls[2])
    load = os.getloadavg()
    print()
    print(f"{args.scans} scans x {args.profiles} profiles x {args.points} points, poly4, "
          f"scan --json per task; load average at the end {load[0]:.1f} (2 cores)")
    print("| workers | best wall (s) | median wall (s) | scans/s (best) | cores the workers got "
          "(CPU s / wall s, median) | cluster start + warm-up (s) |")
    print("|---|---|---|---|---|---|")
    for n in (1, 2):
        print(f"| {n} | {best[n]:.2f} | {statistics.median(walls[n]):.2f} | "
              f"{args.scans / best[n]:.3f} | {statistics.median(cores[n]):.2f} | "
              f"{startup[n]:.1f} |")
    verdict = "meets" if ratio >= TARGET_RATIO else "MISSES"
    print(f"throughput ratio 2/1 workers: {ratio:.2f}x on the best runs, {median_ratio:.2f}x on "
          f"the medians ({verdict} the {TARGET_RATIO}x target)")
    if args.json:
        Path(args.json).write_text(json.dumps({
            "scans": args.scans, "profiles": args.profiles, "points": args.points,
            "walls": walls, "cores": cores, "startup": startup, "ratio_best": ratio,
            "ratio_median": median_ratio, "loadavg": load}, indent=1) + "\n")
    return 0 if ratio >= TARGET_RATIO else 1


if __name__ == "__main__":
    sys.exit(main())
