"""Issue 13's robustness numbers on both generators and on the bundled real SICK scans.

Prints, and writes ``benchmarks/robustness.md``:

(a) false burr segments (> 0.05 mm wide) on clean profiles of 50-profile scans whose noise changes
    from profile to profile (2-10 um), for line, poly4 and circle, through the command line
    (``deburr-lab scan IN.npz --model M --eps auto --json OUT.json``): without and with shiny
    bands (the world's along-profile noise);
(b) corners (bends 10-170 deg, faces >= 15 %, 0-50 % outliers, a burr on the vertex in half,
    dropouts at the vertex in a third): failures and vertex error in sigma, ours
    (``fit_corner``, automatic threshold and the same 3-sigma threshold as scikit-image) against
    scikit-image's sequential fit (``ransac`` + ``LineModelND`` twice, intersect), on the same
    profiles; and ``--model corner`` through the command line;
(c) ellipse / superellipse on near-flat faces: degenerate fits (axis ratio > 100) and points
    more than 3 sigma below the true surface reported as burr (also for line and poly4);
(d) epsilon / true sigma on multi-level profiles (step, plate, rib) with line and auto;
(e) the real SICK scans with ``--model auto`` and ``line``: profiles without a model (and whether
    stderr or the exit code said so), epsilon distribution, burr share.

Usage::

    python benchmarks/bench_robustness.py             # ~8 min CPU: SICK auto on every 5th profile
    python benchmarks/bench_robustness.py --full-sick # + auto on every SICK profile (~15 min more)
    python benchmarks/bench_robustness.py --quick     # ~6 min CPU: fewer synthetic profiles

``--model auto`` costs up to ~1 s of CPU per real profile (EdgeMatcher3D), so by default the SICK
scans are read, every 5th profile kept, and written as an NPZ that the command line then reads;
``line`` runs on the same subsample, so the two rows compare.
"""
import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import contextlib  # noqa: E402
import io  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from deburr_lab import __version__  # noqa: E402
from deburr_lab.cli import main as cli_main  # noqa: E402
from deburr_lab.io import SICK_FILES, read_scan  # noqa: E402
from deburr_lab.paths import data_file  # noqa: E402
from tests.world import generator as world  # noqa: E402
from tests.world import measure as M  # noqa: E402
from tests.world.scoring import score_burrs  # noqa: E402

SEED = 20240613
SCAN_MODELS = ("line", "poly4", "circle")


def _pct(values, qs=(50, 90, 99)):
    v = np.asarray([x for x in values if np.isfinite(x)], float)
    if v.size == 0:
        return "-"
    return " / ".join(f"{np.percentile(v, q):.2f}" for q in qs)


def _quiet_cli(argv):
    """cli.main with stderr captured: (exit code, stderr text)."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = cli_main(argv)
    return code, err.getvalue().strip()


def part_a(n_scans, n_profiles, seed):
    rows = []
    for gen in M.GENERATORS:
        for shiny in ((0, None) if gen == "world" else (0,)):
            for model in SCAN_MODELS:
                tot = {"profiles": 0, "unfitted": 0, "false_segments": 0,
                       "profiles_with_false": 0, "eps_over_sigma": [], "groups": 0,
                       "found": 0}
                for k in range(n_scans):
                    kw = {"shiny": shiny} if gen == "world" else {}
                    x, z, valid, truths, _ = M.scan_of(gen, model, n_profiles,
                                                       [seed, k, SCAN_MODELS.index(model)], **kw)
                    _, doc, argv = M.cli_scan(x, z, valid, model)
                    for key, v in M.scan_counts(doc, truths).items():
                        tot[key] += v
                    # the same kind of scan with 2 burrs per profile: the recall
                    x, z, valid, truths, _ = M.scan_of(gen, model, n_profiles,
                                                       [seed, k, SCAN_MODELS.index(model), 1],
                                                       clean=False, **kw)
                    _, doc, _ = M.cli_scan(x, z, valid, model)
                    for prof, truth in zip(doc["profiles"], truths):
                        sc = score_burrs(truth, [(b["x_start"], b["x_end"])
                                                 for b in prof["burrs"]])
                        tot["groups"] += sc["groups"]
                        tot["found"] += sc["found"]
                label = gen if gen == "synthetic" else (
                    "world, no shiny bands" if shiny == 0 else "world, 0-2 shiny bands")
                rows.append((label, model, tot))
    lines = ["## (a) False burr segments on clean scans, noise 2-10 um changing per profile",
             "",
             f"{n_scans} scans x {n_profiles} profiles per row, no burrs (noise, spikes, clutter "
             "0-15 %, dropouts). Command line: `deburr-lab scan IN.npz --model M --eps auto "
             "--json OUT.json`. Target (issue 13 req. 1): false segments on <= 1 % of profiles.",
             "",
             "| generator | model | profiles | with a false segment | false segments | unfitted "
             "| eps / true sigma p50 / p10 / p90 | recall (same scans, 2 burrs per profile) |",
             "|---|---|---|---|---|---|---|---|"]
    for label, model, t in rows:
        share = 100.0 * t["profiles_with_false"] / max(t["profiles"], 1)
        lines.append(f"| {label} | {model} | {t['profiles']} | {t['profiles_with_false']} "
                     f"({share:.1f} %) | {t['false_segments']} | {t['unfitted']} | "
                     f"{_pct(t['eps_over_sigma'], (50, 10, 90))} | "
                     f"{t['found']}/{t['groups']} ({t['found'] / max(t['groups'], 1):.3f}) |")
    return lines, rows


def _corner_cli(profiles):
    """``--model corner`` through the command line on the profiles as one NPZ scan: profiles
    without a model, exit code, stderr."""
    x = np.stack([p.x for p in profiles])
    z = np.stack([p.z for p in profiles])
    valid = np.stack([p.valid for p in profiles])
    with tempfile.TemporaryDirectory() as tmp:
        src, out = Path(tmp) / "c.npz", Path(tmp) / "c.json"
        np.savez(src, x=x, z=np.where(valid, z, np.nan), y=np.arange(len(z), dtype=float))
        code, err = _quiet_cli(["scan", str(src), "--model", "corner", "--quiet", "--json",
                                str(out)])
        doc = json.loads(out.read_text()) if out.exists() else {"profiles": []}
    unfitted = sum(p.get("model") is None for p in doc["profiles"])
    stand_in = {}
    for p in doc["profiles"]:
        if p.get("fallback"):
            stand_in[p["fallback"]] = stand_in.get(p["fallback"], 0) + 1
    return unfitted, stand_in, code, err


def part_b(n, seed):
    lines = ["## (b) Corners: bends 10-170 deg, faces >= 15 %, 0-50 % outliers, burr and dropouts "
             "at the vertex", "",
             f"{n} profiles per generator. Failure = no vertex; error = |vertex - truth| / true "
             "sigma. Ours auto = `fit_corner(points)` (what `--model corner` runs); ours 3 sigma "
             "and scikit-image get the same threshold, 3 x the true sigma. Target (issue 13 req. "
             "2): failures <= scikit-image's, vertex error within 3 sigma.", "",
             "| generator | bends (deg) | method | failures | error > 3 sigma | error p50 / p90 / "
             "p99 (sigma) |", "|---|---|---|---|---|---|"]
    cli_lines = []
    for gen in M.GENERATORS:
        profiles = M.corner_profiles(gen, n, [seed, 2, M.GENERATORS.index(gen)])
        trials = M.corner_trials(profiles, seed=0)
        for lo, hi in ((10, 45), (45, 135), (135, 170), (10, 170)):
            sel = [t for t in trials if lo <= t["bend"] <= hi]
            for key, name in (("ours_auto", "ours, auto threshold"), ("ours", "ours, 3 sigma"),
                              ("skimage", "skimage sequential, 3 sigma")):
                e = np.array([t[key] for t in sel])
                lines.append(f"| {gen} | {lo}-{hi} ({len(sel)}) | {name} | "
                             f"{int(np.sum(~np.isfinite(e)))} | {int(np.sum(e > 3))} | "
                             f"{_pct(e)} |")
        reasons = {}
        for t in trials:
            if t["reason"]:
                key = t["reason"].split(" (")[0]
                reasons[key] = reasons.get(key, 0) + 1
        unfitted, stand_in, code, err = _corner_cli(profiles)
        cli_lines.append(f"- {gen}: `deburr-lab scan --model corner` on the {n} profiles as one "
                         f"scan: {unfitted} without a model, by a fallback "
                         f"{stand_in or 'none'}, exit code {code}, stderr "
                         f"{'empty' if not err else repr(err[:160])}; fit_corner reasons: "
                         f"{reasons or 'none'}")
    return lines + [""] + cli_lines


def part_c(n, seed):
    lines = ["## (c) Conics on near-flat faces; points below the surface reported as burr", "",
             f"{n} world profiles per row (flat and inclined faces, clutter 0-15 % 0.15-3 mm "
             "below, 0-2 burrs). Degenerate: axis ratio > 100. Below: burr points more than 3 "
             "true sigmas below the true surface.", "",
             "| model | profiles | failed | degenerate | profiles with burr points below | burr "
             "points below |", "|---|---|---|---|---|---|"]
    rng = np.random.default_rng([seed, 3])
    profiles = [world.make_profile(("flat", "incline")[k % 2], burrs=int(rng.integers(0, 3)),
                                   rng=int(rng.integers(2**62))) for k in range(n)]
    for model in ("line", "poly4", "ellipse", "superellipse"):
        failed = degenerate = with_below = below = 0
        for p in profiles:
            r = M._fit(p, model)
            if r is None:
                failed += 1
                continue
            prm = r.model.params
            if "a" in prm and "b" in prm:
                a, b = abs(prm["a"]), abs(prm["b"])
                degenerate += max(a, b) / max(min(a, b), 1e-12) > 100
            k = int(np.count_nonzero(r.burrs.mask & p.valid & (p.distance < -3 * np.nanmedian(
                p.sigma))))
            below += k
            with_below += k > 0
        lines.append(f"| {model} | {n} | {failed} | {degenerate} | {with_below} | {below} |")
    return lines


def part_d(n, seed):
    lines = ["## (d) Epsilon on multi-level profiles", "",
             f"{n} world profiles per shape (no burrs). eps / true sigma (p50 / p90 / max); target "
             "~3 (epsilon from the fitted segment's inliers).", "",
             "| shape | model | eps / sigma p50 / p90 / max | eps > 10 sigma | largest eps (mm) |",
             "|---|---|---|---|---|"]
    rng = np.random.default_rng([seed, 4])
    for shape in world.shapes.MULTI_LEVEL:
        profiles = [world.make_profile(shape, rng=int(rng.integers(2**62))) for _ in range(n)]
        for model in ("line", "auto"):
            ratios, largest = [], 0.0
            for p in profiles:
                r = M._fit(p, model)
                if r is not None:
                    ratios.append(r.burrs.eps / np.nanmedian(p.sigma))
                    largest = max(largest, r.burrs.eps)
            v = np.array(ratios)
            lines.append(f"| {shape} | {model} | {_pct(v, (50, 90, 100))} | "
                         f"{int(np.sum(v > 10))} of {len(v)} | {largest:.3f} |")
    return lines


def part_e(step):
    lines = ["## (e) Real SICK scans (data/sick)", "",
             "`deburr-lab scan FILE --model M --json OUT.json` (every "
             f"{'profile' if step == 1 else f'{step}th profile, as an NPZ'}).", "",
             "| scan | model | profiles | without a model | by a fallback | exit code | stderr | "
             "eps (mm) p10 / p50 / p90 | burr share of valid points | CPU s |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for name, fname in SICK_FILES.items():
        path = data_file("sick", fname)
        for model in ("auto", "line", "corner"):
            with tempfile.TemporaryDirectory() as tmp:
                src = str(path)
                if step > 1:
                    scan = read_scan(path)
                    src = str(Path(tmp) / "sub.npz")
                    np.savez(src, x=scan.x[::step], z=scan.z[::step], y=scan.y[::step])
                out = Path(tmp) / "out.json"
                t0 = time.process_time()
                code, err = _quiet_cli(["scan", src, "--model", model, "--quiet", "--json",
                                        str(out)])
                cpu = time.process_time() - t0
                doc = json.loads(out.read_text()) if out.exists() else {"profiles": []}
            profs = doc["profiles"]
            missing = [p for p in profs if p.get("model") is None]
            stand_in = sum(p.get("fallback") is not None for p in profs)
            eps = [p["eps_mm"] for p in profs if p.get("eps_mm") is not None]
            burr = sum(sum(p["burr"]) for p in profs)
            valid = sum(p["n_valid"] for p in profs)
            why = {}
            for p in missing:
                key = str(p.get("error", "?")).split(" (")[0]
                why[key] = why.get(key, 0) + 1
            top = "; ".join(f"{k}: {v}" for k, v in sorted(why.items(), key=lambda t: -t[1])[:2])
            lines.append(f"| {name} | {model} | {len(profs)} | {len(missing)}"
                         f"{' (' + top + ')' if top else ''} | {stand_in} | {code} | "
                         f"{'empty' if not err else err[:80]} | "
                         f"{_pct(eps, (10, 50, 90))} | {100.0 * burr / max(valid, 1):.2f} % | "
                         f"{cpu:.1f} |")
    return lines


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer synthetic profiles")
    ap.add_argument("--full-sick", action="store_true", help="every SICK profile (slow with auto)")
    ap.add_argument("--seed", type=int, default=SEED)
    ap.add_argument("--out", default=str(HERE / "robustness.md"))
    args = ap.parse_args(argv)
    quick = args.quick
    n_scans, n_prof = (1, 20) if quick else (4, 50)
    n_corner, n_small = (40, 10) if quick else (200, 40)
    sick_step = 1 if args.full_sick else 5
    cmd = "python benchmarks/bench_robustness.py" + " ".join(
        [""] + (["--quick"] if quick else []) + (["--full-sick"] if args.full_sick else []) + (["--seed", str(args.seed)]
                                                  if args.seed != SEED else []))
    t0 = time.process_time()
    head = ["# Robustness on data the team did not make (issue 13)", "",
            f"Command: `{cmd}` (seed {args.seed}); deburr_lab {__version__}, Python "
            f"{platform.python_version()}, numpy {np.__version__}. Generators: `deburr_lab."
            "synthetic` and the independent `tests/world` (ray-cast LJ-X8080 fan, slope- and "
            "band-dependent AR(1) range noise, ghosts, rolled/ragged/sawtooth/cluster/vertex "
            "burrs). Scoring rules: `tests/world/scoring.py`.", ""]
    sections = []
    for part in (lambda: part_a(n_scans, n_prof, args.seed)[0],
                 lambda: part_b(n_corner, args.seed), lambda: part_c(n_small, args.seed),
                 lambda: part_d(n_small, args.seed), lambda: part_e(sick_step)):
        t = time.process_time()
        lines = part()
        lines.append("")
        lines.append(f"(CPU {time.process_time() - t:.0f} s)")
        print("\n".join(lines) + "\n", flush=True)
        sections += lines + [""]
    tail = [f"Total CPU {time.process_time() - t0:.0f} s on a shared 2-core machine."]
    text = "\n".join(head + sections + tail) + "\n"
    Path(args.out).write_text(text)
    print(tail[0])
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
