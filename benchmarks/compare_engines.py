"""Old and new engine side by side on one corpus: the largest difference per output.

Extracts a git revision (default ``aa230c5``, the layout commit, whose engine was two: the
compiled ``engine.fast`` for ``scan --npz`` with line/poly/circle, the per-profile numpy pipeline
for everything else) into a temporary folder, then runs the command line and the sweep of both
trees on the same inputs, each in a fresh process, and compares every output file:

- ``profile`` JSON of synthetic profiles of every family (burrs, spikes, dropouts, 30 % outliers;
  default options, ``--eps``, a sensor below, ``--threshold``) and of ``--model auto``;
- ``scan --json`` and ``scan --npz`` of synthetic sweeps of every family, of scans whose profiles
  differ (cold fits), of a scan with profiles that cannot be fitted, of the four bundled SICK
  height maps (line, poly2, corner) and ``--model auto`` on rows of one;
- ``scan --plan`` (JSON and NPZ) of the bundled StripGroove scan and plan;
- the fork sweep and the featuretype edge sweep (``studies``): positions, heights, burr flags.

For each case it reports whether the bytes are identical and otherwise the largest difference of
params, inlier / burr (rows that differ), distance_mm, eps, r2, pvalue and toolpath.

Usage::

    python benchmarks/compare_engines.py [--old REV] [--quick] [--out benchmarks/compare_engines.md]
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(HERE))

# Runs inside either tree: every case's command line, or a sweep saved as NPZ.
_RUNNER = textwrap.dedent("""
    import json, sys, time, contextlib, io
    import numpy as np
    from deburr_lab.cli import main
    cases = json.load(open(sys.argv[1]))
    out = {}
    for case in cases:
        t0 = time.process_time()
        err = io.StringIO()
        if case["kind"] == "cli":
            with contextlib.redirect_stderr(err):
                code = main(case["argv"])
        else:
            from deburr_lab.studies import edge, fork
            if case["kind"] == "sweep_fork":
                r = fork.run_case(step=case["step"], rng=11, progress=False).result
            else:
                r = edge.run_edge_case(case["mesh"], step=case["step"], rng=5, progress=False).result
            np.savez(case["out"], ok=r.ok, burr=r.burr, height=r.height, position=r.position,
                     axis=r.axis, x_cut=r.x_cut, eps=r.eps, iterations=r.iterations)
            code = 0
        out[case["name"]] = {"code": code, "stderr": err.getvalue().strip(),
                             "cpu_s": time.process_time() - t0}
    json.dump(out, open(sys.argv[2], "w"))
""")


def build_corpus(root, quick):
    """Input files and the cases (a list of dicts) that run on them."""
    from deburr_lab.io.csv import write_profile_csv
    from deburr_lab.io.npz import write_scan_npz
    from deburr_lab.io.scan import Scan
    from deburr_lab.io.sick import SICK_FILES
    from deburr_lab.models import MODELS, get_model
    from deburr_lab.paths import data_file
    from deburr_lab.sim.synthetic import make_profile, make_sweep, to_scan

    from bench_ransac import make_profiles

    root = Path(root)
    (root / "in").mkdir()
    cases = []

    def cli(name, argv):
        cases.append({"name": name, "kind": "cli", "argv": [str(a) for a in argv]})

    seeds = (0, 1) if quick else (0, 1, 2)
    options = {"defaults": [], "eps": ["--eps", "0.01"], "sensor-below": ["--sensor=0,-200"],
               "threshold": ["--threshold", "0.02"]}
    for family, cls in MODELS.items():
        kw = dict(width=12.0) if cls.capabilities.closed else {}
        for seed in seeds:
            p = make_profile(family, n_points=1200, burrs=2, spikes=2, dropouts=1,
                             outlier_fraction=0.3, rng=seed, **kw)
            path = write_profile_csv(p, root / "in" / f"{family}-{seed}.csv")
            for opt, extra in options.items():
                if quick and opt not in ("defaults", "sensor-below"):
                    continue
                cli(f"profile {family} seed {seed} {opt}",
                    ["profile", path, "--model", family, "--seed", seed, *extra, "--json",
                     root / "out" / "{tree}" / f"profile-{family}-{seed}-{opt}.json"])
        n = 4 if cls.capabilities.kernel is None else 10
        sweep = make_sweep(family, n, n_points=800, burrs=2, dropouts=2, spikes=2,
                           outlier_fraction=0.3, rng=7, **kw)
        scan = to_scan(sweep)
        z = np.array(scan.z)
        z[1] = np.nan                                   # all dropouts
        z[2, 6:] = np.nan                               # too few points
        scan = Scan(x=scan.x, z=z, valid=np.isfinite(z), y=scan.y, ids=scan.ids,
                    counts=scan.counts)
        path = root / "in" / f"sweep-{family}.npz"
        write_scan_npz(scan, path)
        for fmt in ("json", "npz"):
            for opt, extra in options.items():
                if opt == "eps" or (quick and opt != "defaults"):
                    continue
                cli(f"scan sweep {family} {opt} --{fmt}",
                    ["scan", path, "--model", family, *extra, f"--{fmt}",
                     root / "out" / "{tree}" / f"sweep-{family}-{opt}.{fmt}"])
    for family in ("line", "poly4", "circle", "corner"):
        n = 8 if quick else 20
        path = root / "in" / f"differ-{family}.npz"
        write_scan_npz(to_scan(make_profiles(family, n, 20240)), path)
        for fmt in ("json", "npz"):
            cli(f"scan differing {family} --{fmt}",
                ["scan", path, "--model", family, f"--{fmt}",
                 root / "out" / "{tree}" / f"differ-{family}.{fmt}"])
    for name, file in SICK_FILES.items():
        for family in ("line", "poly2", "corner"):
            if quick and family != "line":
                continue
            for fmt in ("npz", "json"):
                cli(f"scan SICK {name} {family} --{fmt}",
                    ["scan", data_file("sick", file), "--model", family, f"--{fmt}",
                     root / "out" / "{tree}" / f"sick-{name}-{family}.{fmt}"])
    from deburr_lab.io.sick import load_sick

    strip = load_sick("StripGroove")
    k = 6 if quick else 20
    sub = Scan(x=strip.x[200:200 + k], z=strip.z[200:200 + k], valid=strip.valid[200:200 + k],
               y=strip.y[200:200 + k], ids=strip.ids[200:200 + k], counts=strip.counts[200:200 + k])
    path = root / "in" / "strip-rows.npz"
    write_scan_npz(sub, path)
    for fmt in ("json", "npz"):
        cli(f"scan SICK StripGroove rows auto --{fmt}",
            ["scan", path, "--model", "auto", f"--{fmt}",
             root / "out" / "{tree}" / f"strip-auto.{fmt}"])
        cli(f"scan SICK StripGroove plan --{fmt}",
            ["scan", data_file("sick", SICK_FILES["StripGroove"]), "--plan",
             REPO / "data" / "plans" / "stripgroove.yaml", f"--{fmt}",
             root / "out" / "{tree}" / f"strip-plan.{fmt}"])
    for family in ("poly4", "corner"):
        p = make_profile(family, n_points=1600, burrs=2, outlier_fraction=0.2, rng=101)
        path = write_profile_csv(p, root / "in" / f"auto-{family}.csv")
        cli(f"profile auto on {family}",
            ["profile", path, "--model", "auto", "--json",
             root / "out" / "{tree}" / f"auto-{family}.json"])
    cases.append({"name": "sweep fork (step 3 mm)", "kind": "sweep_fork", "step": 3.0,
                  "out": str(root / "out" / "{tree}" / "sweep-fork.npz")})
    if not quick:
        cases.append({"name": "sweep featuretype edge", "kind": "sweep_edge",
                      "mesh": "featuretype.STL", "step": 1.0,
                      "out": str(root / "out" / "{tree}" / "sweep-edge.npz")})
    del get_model
    return cases


def run_tree(tree, label, cases, root):
    (root / "out" / label).mkdir(parents=True, exist_ok=True)
    mine = json.loads(json.dumps(cases).replace("{tree}", label))
    (root / f"cases-{label}.json").write_text(json.dumps(mine))
    env = dict(os.environ, PYTHONPATH=str(tree), MPLBACKEND="Agg")
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", _RUNNER, str(root / f"cases-{label}.json"),
                          str(root / f"result-{label}.json")], env=env, cwd=str(tree),
                         capture_output=True, text=True)
    if out.returncode:
        raise RuntimeError(f"{label}: {out.stderr[-2000:]}")
    print(f"[compare] {label}: {len(cases)} cases in {time.perf_counter() - t0:.0f} s", flush=True)
    return json.loads((root / f"result-{label}.json").read_text()), mine


def _json_rows(doc):
    return doc["profiles"] if "profiles" in doc else [doc]


def _max_abs(a, b):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape:
        return float("inf")
    both = np.isfinite(a) & np.isfinite(b)
    if np.any(np.isfinite(a) != np.isfinite(b)):
        return float("inf")
    return float(np.max(np.abs(a[both] - b[both]), initial=0.0))


def _num(v):
    return np.nan if v is None else float(v)


def compare_json(a, b):
    """Per output: the largest absolute difference (counts of rows for inlier/burr)."""
    diff = {}
    ra, rb = _json_rows(a), _json_rows(b)
    if len(ra) != len(rb):
        return {"profiles": "count differs"}

    def put(key, value):
        diff[key] = max(diff.get(key, 0.0), value)

    for pa, pb in zip(ra, rb):
        if (pa.get("model") is None) != (pb.get("model") is None):
            put("fitted", float("inf"))
        if pa.get("error") != pb.get("error"):
            put("error", 1.0)
        ka, kb = pa.get("params", {}), pb.get("params", {})
        if set(ka) != set(kb):
            put("params", float("inf"))
        else:
            put("params", max((abs(ka[k] - kb[k]) for k in ka), default=0.0))
        for key in ("inlier", "burr"):
            put(key, float(np.sum(np.asarray(pa[key]) != np.asarray(pb[key])))
                if len(pa[key]) == len(pb[key]) else float("inf"))
        put("distance_mm", _max_abs([_num(v) for v in pa["distance_mm"]],
                                    [_num(v) for v in pb["distance_mm"]]))
        for key in ("eps_mm", "r2", "pvalue"):
            put(key, _max_abs([_num(pa[key])], [_num(pb[key])]))
        ta, tb = np.asarray(pa["toolpath"], float), np.asarray(pb["toolpath"], float)
        put("toolpath", _max_abs(ta, tb) if ta.shape == tb.shape else float("inf"))
        put("burrs", float(len(pa["burrs"]) != len(pb["burrs"])) * float("inf") if
            len(pa["burrs"]) != len(pb["burrs"]) else max(
                (abs(sa[k] - sb[k]) for sa, sb in zip(pa["burrs"], pb["burrs"])
                 for k in ("x_start", "x_end", "height_mm", "area_mm2")), default=0.0))
    return diff


def compare_npz(pa, pb):
    diff = {}
    with np.load(pa) as a, np.load(pb) as b:
        for key in sorted(set(a.files) | set(b.files)):
            if key not in a.files or key not in b.files:
                diff[key] = "only in " + ("new" if key in b.files else "old")
                continue
            x, y = a[key], b[key]
            if x.dtype.kind in "fc":
                diff[key] = _max_abs(x, y)
            elif x.shape != y.shape:
                diff[key] = float("inf")
            else:
                diff[key] = float(np.sum(x != y))
    return diff


KEYS = ("params", "inlier", "burr", "distance_mm", "burrs", "eps_mm", "r2", "pvalue", "toolpath")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old", default="aa230c5", help="git revision of the old engine")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default=str(HERE / "compare_engines.md"))
    ap.add_argument("--keep", default=None, help="keep the outputs in this folder")
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="compare-engines-"))
    try:
        old = tmp / "old"
        old.mkdir()
        archive = subprocess.run(["git", "-C", str(REPO), "archive", args.old], check=True,
                                 capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(old)], input=archive, check=True)
        cases = build_corpus(tmp, args.quick)
        print(f"[compare] {len(cases)} cases; old {args.old}, new {REPO}", flush=True)
        res_old, cases_old = run_tree(old, "old", cases, tmp)
        res_new, cases_new = run_tree(REPO, "new", cases, tmp)
        rows, worst = [], {}
        for co, cn in zip(cases_old, cases_new):
            name = co["name"]
            ro, rn = res_old[name], res_new[name]
            po = Path(co["argv"][-1] if co["kind"] == "cli" else co["out"])
            pn = Path(cn["argv"][-1] if cn["kind"] == "cli" else cn["out"])
            note = ""
            if ro["code"] != rn["code"]:
                note = f"exit {ro['code']} -> {rn['code']}"
            if not po.exists() or not pn.exists():
                rows.append((name, "no output" if not (po.exists() or pn.exists())
                             else "output only in " + ("new" if pn.exists() else "old"), {}, note,
                             rn["stderr"]))
                continue
            if po.read_bytes() == pn.read_bytes():
                rows.append((name, "identical", {}, note, rn["stderr"]))
                continue
            if po.suffix == ".json":
                diff = compare_json(json.loads(po.read_text()), json.loads(pn.read_text()))
            else:
                diff = compare_npz(po, pn)
            for k, v in diff.items():
                if isinstance(v, float):
                    worst[k] = max(worst.get(k, 0.0), v)
            rows.append((name, "differs", diff, note, rn["stderr"]))
        lines = [f"# Old ({args.old}) and new engine on one corpus", "",
                 f"{len(rows)} cases, {sum(r[1] == 'identical' for r in rows)} byte-identical. "
                 "Largest difference per output over the cases that differ (mm, or rows for "
                 "inlier/burr; NPZ keys by name):", "",
                 "| output | largest difference |", "|---|---|"]
        lines += [f"| {k} | {v:.3g} |" for k, v in sorted(worst.items())]
        lines += ["", "| case | bytes | differences | note | new stderr |", "|---|---|---|---|---|"]
        for name, state, diff, note, err in rows:
            d = ", ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}"
                          for k, v in diff.items() if v) or ""
            lines.append(f"| {name} | {state} | {d} | {note} | {err[:80]} |")
        Path(args.out).write_text("\n".join(lines) + "\n")
        print("\n".join(lines[:len(worst) + 8]))
        print(f"[compare] table: {args.out}")
        if args.keep:
            shutil.copytree(tmp / "out", args.keep, dirs_exist_ok=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
