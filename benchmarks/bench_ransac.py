"""Benchmark: deburr_lab.ransac against skimage.measure.ransac and sklearn RANSACRegressor.

Every method runs on the same seeded LJ-X8080-like profiles in the same run (3,200 points over
30-39 mm, noise 2-10 um, 5-50 % outliers: burrs of several shapes, sub-surface multipath clutter,
spikes; dropout gaps), with the same threshold (3 x the profile's noise, >= 3 um), P = 0.99 and
max_trials = 10,000. Writes ``benchmarks/results.md``.

Also (issue 12 req. 3, issue 13 reqs. 1-2): the two-line corner on an independent generator
(``tests/corner_cases.py``: bends of 10-170 deg, short faces, burrs and dropouts at the vertex)
against scikit-image's sequential fit; ``model="auto"``'s selection (time and accuracy on the
200-profile set of tests/test_selection.py's slow test, real SICK rows); the command line's CPU
time per extra profile on profiles that all differ (cold fits) per family, corner and auto
included, against scikit-image's bare fit of the same family in the same run; false burrs on
varied-noise scans through the engine.

Usage::

    python benchmarks/bench_ransac.py            # default size (200 profiles/family), ~5-10 min
    python benchmarks/bench_ransac.py --quick    # ~1 minute (6 profiles, no start-up timing)
"""
import os

# One thread per fit for every method: an idle multi-threaded BLAS keeps its threads spinning
# after each call, which bills CPU time (and takes a core) from whatever runs next.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import textwrap  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from deburr_lab import fit as R
from deburr_lab import models  # noqa: E402
from deburr_lab.burrs import detect_burrs  # noqa: E402
from deburr_lab.fit.tracking import _stack_sections
from deburr_lab.sim.synthetic import make_profile, make_sweep

FAMILIES = ("line", "corner", "poly4", "circle", "superellipse")
# Families of the command-line case (cold fits of profiles that differ).
CLI_FAMILIES = ("line", "poly4", "circle", "corner", "auto")
PROBABILITY = 0.99
MAX_TRIALS = 10_000
# A fit whose boundary is further than this from the truth (RMS) found the wrong structure.
FAIL_RMS = 0.05  # mm, 5x the largest noise


# ------------------------------------------------------------------------------ profiles
def make_profiles(family, n, seed):
    """Seeded LJ-X8080-like profiles with a random mix of noise, outliers and dropouts."""
    rng = np.random.default_rng([seed, FAMILIES.index(family)])
    out = []
    for _ in range(n):
        out.append(make_profile(
            family, n_points=3200, width=float(rng.uniform(30, 39)),
            noise=float(rng.uniform(0.002, 0.010)), outlier_fraction=float(rng.uniform(0.05, 0.5)),
            dropouts=int(rng.integers(0, 4)), rng=int(rng.integers(2**62))))
    return out


def threshold_of(prof):
    return max(3.0 * prof.noise, R.THRESHOLD_FLOOR)


# ------------------------------------------------------------------------------ methods
def ours(family, pts, thr, seed):
    if family == "corner":
        res = R.fit_corner(pts, threshold=thr, probability=PROBABILITY, max_trials=MAX_TRIALS,
                           rng=seed)
        return res.model if res else None
    res = R.ransac(pts, family, threshold=thr, probability=PROBABILITY, max_trials=MAX_TRIALS,
                   rng=seed)
    return res.model if res else None


class SkPoly4:
    """Degree-4 polynomial for skimage.measure.ransac (``from_estimate`` / ``residuals`` protocol).

    Centred and scaled x (as ours), vertical least squares, first-order orthogonal residuals
    ``|v| / sqrt(1 + p'(x)**2)`` (the distance ours uses, so the threshold means the same).
    """

    x0 = 0.0
    s = 1.0

    def __init__(self, coef):
        self.coef = coef

    @classmethod
    def from_estimate(cls, data):
        t = (data[:, 0] - cls.x0) / cls.s
        v = np.vander(t, 5, increasing=True)
        coef, _, rank, _ = np.linalg.lstsq(v, data[:, 1], rcond=None)
        return cls(coef) if rank == 5 else _SkFail()

    def residuals(self, data):
        t = (data[:, 0] - self.x0) / self.s
        p = np.polynomial.polynomial.polyval(t, self.coef)
        dp = np.polynomial.polynomial.polyval(t, np.polynomial.polynomial.polyder(self.coef)) / self.s
        return np.abs(data[:, 1] - p) / np.sqrt(1.0 + dp * dp)

    def to_model(self):
        a = self.coef / self.s ** np.arange(5)
        return models.get_model("poly4").from_params(x0=self.x0, **{f"a{k}": a[k] for k in range(5)})


class _SkFail:
    def __bool__(self):
        return False


def _sk_line(m):
    d = np.asarray(m.direction, float)
    nx, nz = -d[1], d[0]
    return models.Line(math.atan2(nz, nx), float(nx * m.origin[0] + nz * m.origin[1]))


def skimage_fit(family, pts, thr, seed):
    from skimage.measure import CircleModel, LineModelND, ransac

    kw = dict(residual_threshold=thr, max_trials=MAX_TRIALS, stop_probability=PROBABILITY, rng=seed)
    if family == "line":
        m, _ = ransac(pts, LineModelND, 2, **kw)
        return _sk_line(m) if m else None
    if family == "circle":
        m, _ = ransac(pts, CircleModel, 3, **kw)
        return models.Circle(float(m.center[0]), float(m.center[1]), float(m.radius)) if m else None
    if family == "poly4":
        SkPoly4.x0 = 0.5 * (pts[:, 0].min() + pts[:, 0].max())
        SkPoly4.s = 0.5 * (pts[:, 0].max() - pts[:, 0].min())
        m, _ = ransac(pts, SkPoly4, 5, **kw)
        return m.to_model() if m else None
    if family == "corner":
        # Sequential LineModelND fits, no guards: line, remove its inliers, line, intersect.
        m1, in1 = ransac(pts, LineModelND, 2, **kw)
        if not m1:
            return None
        rest = pts[~in1]
        if rest.shape[0] < 2:
            return None
        m2, in2 = ransac(rest, LineModelND, 2, **kw)
        if not m2:
            return None
        l1, l2 = _sk_line(m1), _sk_line(m2)
        v = l1.intersect(l2)
        if not isinstance(v, np.ndarray):
            return None
        angles = []
        for line, p in ((l1, pts[in1]), (l2, rest[in2])):
            d = line.direction
            side = 1.0 if np.median((p - v) @ d) >= 0 else -1.0
            angles.append(math.atan2(side * d[1], side * d[0]))
        if abs(math.sin(angles[1] - angles[0])) < 1e-6:
            return None
        return models.Corner(float(v[0]), float(v[1]), *angles)
    return "n/a"


def sklearn_fit(family, pts, thr, seed):
    if family not in ("line", "poly4"):
        return "n/a"
    from sklearn.linear_model import LinearRegression, RANSACRegressor
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import PolynomialFeatures

    deg = 1 if family == "line" else 4
    x0 = 0.5 * (pts[:, 0].min() + pts[:, 0].max())
    s = 0.5 * (pts[:, 0].max() - pts[:, 0].min())
    est = make_pipeline(PolynomialFeatures(deg, include_bias=False), LinearRegression())
    reg = RANSACRegressor(estimator=est, min_samples=deg + 1, residual_threshold=thr,
                          max_trials=MAX_TRIALS, stop_probability=PROBABILITY, random_state=seed)
    try:
        reg.fit(((pts[:, 0] - x0) / s)[:, None], pts[:, 1])
    except ValueError:
        return None
    lin = reg.estimator_[-1]
    coef = np.r_[lin.intercept_, lin.coef_] / s ** np.arange(deg + 1)
    if family == "line":
        # z = c0 + c1 (x - x0): normal (-c1, 1) / |.|
        c0, c1 = coef
        nrm = math.hypot(c1, 1.0)
        return models.Line(math.atan2(1.0 / nrm, -c1 / nrm), (c0 - c1 * x0) / nrm)
    return models.get_model("poly4").from_params(x0=x0, **{f"a{k}": coef[k] for k in range(5)})


METHODS = {"deburr_lab": ours, "skimage": skimage_fit, "sklearn": sklearn_fit}


# ------------------------------------------------------------------------------ scoring
def score(prof, model, thr):
    """(boundary RMS mm, tp, fp, fn) of a fitted model against the truth."""
    rms = float(np.sqrt(np.mean(model.residuals(prof.true_curve(800)) ** 2)))
    burr = detect_burrs(prof.x, prof.z, prof.valid, model, eps=thr, sensor=prof.sensor)
    truth = prof.burr & (prof.displacement > thr)
    pred = burr.mask
    return rms, int(np.sum(pred & truth)), int(np.sum(pred & ~truth)), int(np.sum(~pred & truth))


def _timed(fn, *args):
    """(result, CPU seconds, wall seconds). CPU time (this process) is the headline: the machine is
    shared, and wall time then measures the neighbours as much as the code."""
    c0, w0 = time.process_time(), time.perf_counter()
    out = fn(*args)
    return out, time.process_time() - c0, time.perf_counter() - w0


STREAM_BLOCK = 10
TRACK_REPEATS = 3


def run_streaming(family, profiles, methods):
    """CPU seconds per fit when each method fits a block of STREAM_BLOCK profiles in a row, as it
    would fit a scan's profiles one after the other; the methods take turns block by block (the
    first method rotating), so that changing load on the shared machine hits all alike."""
    names = list(methods)
    cpu = {name: [] for name in names}
    wall = {name: [] for name in names}
    for b, start in enumerate(range(0, len(profiles), STREAM_BLOCK)):
        block = profiles[start:start + STREAM_BLOCK]
        order = names[b % len(names):] + names[:b % len(names)]
        for name in order:
            for j, prof in enumerate(block):
                model, c, w = _timed(methods[name], family, prof.points, threshold_of(prof),
                                     1000 + start + j)
                if isinstance(model, str):
                    break
                cpu[name].append(c)
                wall[name].append(w)
    return cpu, wall


def run_family(family, profiles, methods, log):
    """Accuracy, and the time per fit twice: streaming (:func:`run_streaming`, the headline) and
    interleaved - each profile fitted by every method back to back, then scored, so that every
    fit starts with its code and data evicted from the caches by the others."""
    stream_cpu, stream_wall = run_streaming(family, profiles, methods)
    acc = {name: dict(cpu=[], wall=[], rms=[], tp=0, fp=0, fn=0, fails=0, na=False)
           for name in methods}
    for i, prof in enumerate(profiles):
        pts = prof.points
        thr = threshold_of(prof)
        for name, fn in methods.items():
            a = acc[name]
            if a["na"]:
                continue
            model, cpu, wall = _timed(fn, family, pts, thr, 1000 + i)
            if isinstance(model, str):
                a["na"] = True
                continue
            a["cpu"].append(cpu)
            a["wall"].append(wall)
            if model is None:
                a["fails"] += 1
                a["rms"].append(math.nan)
                continue
            rms, tp, fp, fn_ = score(prof, model, thr)
            a["rms"].append(rms)
            a["fails"] += int(not rms < FAIL_RMS)
            a["tp"] += tp
            a["fp"] += fp
            a["fn"] += fn_
    rows = {}
    for name, a in acc.items():
        if a["na"] or not a["cpu"]:
            rows[name] = None
            continue
        t = np.array(a["cpu"])
        r = np.array(a["rms"])
        tp, fp, fn_ = a["tp"], a["fp"], a["fn"]
        prec = tp / (tp + fp) if tp + fp else math.nan
        rec = tp / (tp + fn_) if tp + fn_ else math.nan
        f1 = 2 * prec * rec / (prec + rec) if prec + rec else math.nan
        st = np.array(stream_cpu[name])
        rows[name] = dict(n=len(t), median_ms=1e3 * float(np.median(st)),
                          wall_ms=1e3 * float(np.median(stream_wall[name])),
                          pps=1.0 / float(np.mean(st)),
                          inter_ms=1e3 * float(np.median(t)),
                          rms_med=1e3 * float(np.nanmedian(r)) if np.isfinite(r).any() else math.nan,
                          rms_p90=1e3 * float(np.nanpercentile(np.where(np.isfinite(r), r, 1e9), 90)),
                          precision=prec, recall=rec, f1=f1, failures=a["fails"])
        log(f"  {family:12s} {name:10s} median {rows[name]['median_ms']:9.3f} ms CPU streaming "
            f"({rows[name]['inter_ms']:.3f} interleaved)  RMS p50/p90 {rows[name]['rms_med']:.2f}/"
            f"{rows[name]['rms_p90']:.2f} um  F1 {f1:.3f}  failures {a['fails']}/{len(t)}")
    return rows


# ------------------------------------------------------------------------------ tracking
def run_tracking(families, n_profiles, seed, log):
    """A sweep of similar sections: ``ransac.track`` (one compiled call for the sweep, the
    headline), ``Tracker.fit`` (one Python call per section) and cold starts, CPU time."""
    out = {}
    for family in families:
        sweep = make_sweep(family, n_profiles, drift=0.01, rng=[seed, 7], outlier_fraction=0.2,
                           noise=0.005)
        pts = [np.ascontiguousarray(p.points) for p in sweep]
        # The sensor's fixed-width profiles as one (S, M, 2) array (what a scan reader gives).
        P3, counts = _stack_sections(pts)
        thr = 0.015
        R.track(P3[:2], family, threshold=thr, counts=counts[:2], rng=seed)   # compile/load
        # Each timing is the best of TRACK_REPEATS runs of the whole sweep (same seed, same
        # result): a throughput on the shared machine, not its neighbours' load.
        t_batch = t_warm = t_cold = math.inf
        for _ in range(TRACK_REPEATS):
            t0 = time.process_time()
            batch = R.track(P3, family, threshold=thr, counts=counts, rng=seed)
            t_batch = min(t_batch, time.process_time() - t0)
            tracker = R.Tracker(family, threshold=thr, rng=seed)
            tracker.fit(pts[0])  # the first section is a cold start; time the tracked ones
            t0 = time.process_time()
            warm = [tracker.fit(p) for p in pts[1:]]
            t_warm = min(t_warm, time.process_time() - t0)
            gen = np.random.default_rng(seed)
            t0 = time.process_time()
            cold = [R.ransac(p, family, threshold=thr, rng=gen) for p in pts[1:]]
            t_cold = min(t_cold, time.process_time() - t0)
        curves = [s.true_curve(200) for s in sweep[1:]]
        diff = max(float(np.max(np.abs(batch.model(i + 1).residuals(c)
                                       - cm.model.residuals(c))))
                   for i, (cm, c) in enumerate(zip(cold, curves)))
        diff_warm = max(float(np.max(np.abs(w.model.residuals(c) - cm.model.residuals(c))))
                        for w, cm, c in zip(warm, cold, curves))
        k = len(pts) - 1
        out[family] = dict(n=len(pts), us_batch=1e6 * t_batch / len(pts),
                           pps_batch=len(pts) / t_batch, ok_batch=int(batch.success.sum()),
                           hyp_batch=float(batch.iterations[1:].mean()),
                           n_cold_batch=int(batch.cold[1:].sum()),
                           us_warm=1e6 * t_warm / k, pps_warm=k / t_warm,
                           us_cold=1e6 * t_cold / k, pps_cold=k / t_cold,
                           hyp=float(np.mean([w.iterations for w in warm])),
                           n_cold=tracker.n_cold - 1, max_diff_um=1e3 * diff,
                           max_diff_warm_um=1e3 * diff_warm)
        log(f"  tracking {family:8s} track() {out[family]['us_batch']:7.1f} us/section "
            f"({out[family]['pps_batch']:,.0f}/s), Tracker.fit {out[family]['us_warm']:7.1f} us "
            f"({out[family]['pps_warm']:,.0f}/s), cold {out[family]['us_cold']:7.1f} us, "
            f"max |tracked - cold| {out[family]['max_diff_um']:.3f} um")
    return out


# ------------------------------------------------------------------------------ start-up
_STARTUP = textwrap.dedent("""
    import time
    t0 = time.perf_counter()
    import numpy as np
    from deburr_lab.fit import ransac
    x = np.linspace(0, 30, 3200)
    pts = np.column_stack((x, 0.1 * x))
    ransac(pts, "line", threshold=0.01, rng=0)
    t1 = time.perf_counter()
    ransac(pts, "poly4", threshold=0.01, rng=0)
    ransac(pts, "circle", threshold=0.01, rng=0)
    print(t1 - t0, time.perf_counter() - t0)
""")


def run_startup(log):
    """First-call time with an empty numba cache, then with the cache written by that call."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=str(HERE.parent))
        res = []
        for _ in range(2):
            out = subprocess.run([sys.executable, "-c", _STARTUP], env=env, capture_output=True,
                                 text=True, check=True, cwd=str(HERE.parent))
            res.append([float(v) for v in out.stdout.split()])
    log(f"  start-up: cold cache {res[0][0]:.2f} s to the first fit ({res[0][1]:.2f} s for all "
        f"three families), warm cache {res[1][0]:.2f} s ({res[1][1]:.2f} s)")
    return res


# ------------------------------------------------------------------------------ CLI
CLI_REPEATS = 5


_CLI_TIMER = textwrap.dedent("""
    import os, sys, time
    from deburr_lab.cli import main
    args = sys.argv[2:]
    assert main(args) == 0          # loads the numba caches, the process's one-off cost
    best = float("inf")
    for _ in range(int(sys.argv[1])):
        os.unlink(args[-1])         # (untimed: replacing an old output frees its pages)
        t0 = time.perf_counter()
        assert main(args) == 0
        best = min(best, time.perf_counter() - t0)
    print(best)
""")


def run_cli(n_small, n_big, seed, log):
    """Seconds per extra profile through ``deburr-lab scan --npz`` (model line).

    The marginal cost: (T(n_big) - T(n_small)) / (n_big - n_small), each T the best of CLI_REPEATS
    runs of the command line's ``main`` in a fresh process after one run that loads the numba
    caches (the start of a process - imports, caches - varies by +-0.1 s, as much as the whole
    signal), each writing a new output file. Both scans are large enough (>= 200,000 points) for the reader's compiled pass.
    The whole process (``python -m deburr_lab scan ...``) is timed too, for the start-up cost.
    """
    from deburr_lab.io.npz import write_scan_npz
    from deburr_lab.sim.synthetic import to_scan

    sweep = make_sweep("line", n_big, drift=0.01, rng=[seed, 9], outlier_fraction=0.2, noise=0.005)
    times, whole = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, PYTHONPATH=str(HERE.parent))
        for n in (n_small, n_big):
            src = Path(tmp) / f"scan{n}.npz"
            write_scan_npz(to_scan(sweep[:n]), src)
            args = ["scan", str(src), "--model", "line", "--npz", str(Path(tmp) / f"out{n}.npz")]
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "deburr_lab", *args], env=env,
                           capture_output=True, check=True)
            whole[n] = time.perf_counter() - t0
            out = subprocess.run([sys.executable, "-c", _CLI_TIMER, str(CLI_REPEATS), *args],
                                 env=env, capture_output=True, text=True, check=True)
            times[n] = float(out.stdout.split()[-1])
    per = (times[n_big] - times[n_small]) / (n_big - n_small)
    log(f"  CLI: {times[n_small]:.3f} s for {n_small} profiles, {times[n_big]:.3f} s for {n_big}: "
        f"{1e3 * per:.3f} ms per extra profile (whole processes {whole[n_small]:.2f} s / "
        f"{whole[n_big]:.2f} s)")
    return dict(n_small=n_small, n_big=n_big, t_small=times[n_small], t_big=times[n_big],
                whole_small=whole[n_small], whole_big=whole[n_big], per_profile_ms=1e3 * per)


# ------------------------------------------------------------------------------ corners
def run_corner_cases(log):
    """Failures (no corner, or the vertex > FAIL_RMS from the truth) and vertex errors of
    fit_corner and of scikit-image's sequential fit on tests/corner_cases.py's profiles, the
    same threshold (3 z-noise sigmas) for both; ours also with its automatic threshold."""
    from tests.corner_cases import corner_set, shallow_set

    out = {}
    for label, cases in (("shallow (20-45 deg, 30-45 % outliers)", shallow_set()),
                         ("all (10-170 deg, faces >= 15 %, 0-50 % outliers)", corner_set())):
        row = {}
        for name in ("deburr_lab", "deburr_lab (automatic threshold)", "skimage"):
            errs, cpu = [], []
            for i, c in enumerate(cases):
                thr = max(3.0 * c.noise, R.THRESHOLD_FLOOR)
                if name == "skimage":
                    model, t, _ = _timed(skimage_fit, "corner", c.points, thr, i)
                    v = model.vertex if model is not None else None
                else:
                    auto = "automatic" in name
                    res, t, _ = _timed(lambda p, th, s: R.fit_corner(p, threshold=th, rng=s),
                                       c.points, None if auto else thr, i)
                    v = res.corner if res else None
                cpu.append(t)
                errs.append(float(np.hypot(*(v - c.vertex))) if v is not None else math.inf)
            e = np.array(errs)
            sig = np.array([c.noise for c in cases])
            row[name] = dict(n=len(cases), fails=int(np.sum(~(e < FAIL_RMS))),
                             within3=int(np.sum(e <= 3 * sig)),
                             med_um=1e3 * float(np.median(e[np.isfinite(e)])),
                             ms=1e3 * float(np.median(cpu)))
            log(f"  corner {label[:8]:8s} {name:34s} failures {row[name]['fails']}/{len(cases)}, "
                f"vertex within 3 sigma {row[name]['within3']}, median {row[name]['med_um']:.2f} um, "
                f"{row[name]['ms']:.3f} ms")
        out[label] = row
    return out


# ------------------------------------------------------------------------------ auto
def run_auto(log, n_seeds=25):
    """``model="auto"``'s family choice: CPU ms per profile and the planted family found on the
    200-profile set of tests/test_selection.py's slow test; ms per real SICK row."""
    from deburr_lab import io
    from deburr_lab.engine.auto import select_family

    fams = ("line", "poly2", "poly3", "poly4", "poly5", "poly6", "circle", "ellipse")
    hits, times = 0, []
    for fam in fams:
        for seed in range(n_seeds):
            prof = make_profile(fam, rng=1000 + seed, x_offset=700.0, z_offset=50.0)
            (name, _), t, _ = _timed(select_family, prof.points, None, None, PROBABILITY, seed)
            times.append(t)
            hits += name == ("line" if fam == "line" else fam)
    out = dict(n=len(times), hits=hits, synth_ms=1e3 * float(np.median(times)))
    for scan_name in ("AnalyzeHeightMap", "StripGroove"):
        scan = io.load_sick(scan_name)
        ts = []
        for i in range(0, len(scan), max(1, len(scan) // 30)):
            pts = scan.profile(i).points
            if pts.shape[0] >= 12:
                ts.append(_timed(select_family, pts, None, None, PROBABILITY, i)[1])
        out[scan_name] = 1e3 * float(np.median(ts))
    log(f"  auto: {hits}/{len(times)} planted families, median {out['synth_ms']:.1f} ms; "
        f"SICK rows {out['AnalyzeHeightMap']:.1f} / {out['StripGroove']:.1f} ms")
    return out


# ------------------------------------------------------------------------------ CLI, cold fits
_CLI_COLD = textwrap.dedent("""
    import os, sys, time
    from deburr_lab.cli import main
    args = sys.argv[2:]
    assert main(args) == 0
    best = float("inf")
    for _ in range(int(sys.argv[1])):
        os.unlink(args[-1])
        t0 = time.process_time()
        assert main(args) == 0
        best = min(best, time.process_time() - t0)
    print(best)
""")


def run_cli_cold(families, n_small, n_big, seed, log):
    """CPU seconds per extra profile through ``deburr-lab scan IN.npz --model F --npz OUT``
    on profiles that all differ (the benchmark mix, cold fits: no tracking benefit), best of
    CLI_REPEATS in a fresh process, against scikit-image's bare fit of the same profiles in this
    process (auto: against skimage's poly4 fit)."""
    from deburr_lab.io.npz import write_scan_npz
    from deburr_lab.sim.synthetic import to_scan

    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, PYTHONPATH=str(HERE.parent))
        for family in families:
            gen_family = "poly4" if family == "auto" else family
            profiles = make_profiles(gen_family, n_big, seed + 7)
            times = {}
            for n in (n_small, n_big):
                src = Path(tmp) / f"{family}{n}.npz"
                write_scan_npz(to_scan(profiles[:n]), src)
                args = ["scan", str(src), "--model", family, "--npz",
                        str(Path(tmp) / f"out_{family}{n}.npz")]
                res = subprocess.run([sys.executable, "-c", _CLI_COLD, str(CLI_REPEATS), *args],
                                     env=env, capture_output=True, text=True, check=True)
                times[n] = float(res.stdout.split()[-1])
            per = (times[n_big] - times[n_small]) / (n_big - n_small)
            sk = [_timed(skimage_fit, gen_family, p.points, threshold_of(p), i)[1]
                  for i, p in enumerate(profiles[:n_big])]
            sk_ms = 1e3 * float(np.median(sk))
            out[family] = dict(per_ms=1e3 * per, sk_ms=sk_ms, ratio=sk_ms / (1e3 * per))
            log(f"  CLI cold {family:7s}: {1e3 * per:.3f} ms per extra profile; skimage "
                f"{gen_family} {sk_ms:.3f} ms: {sk_ms / (1e3 * per):.1f}x")
    return out


# ------------------------------------------------------------------------------ varied noise
def run_noise(log, n=50):
    """False burr segments (> 0.05 mm) on clean profiles and recall of planted burrs through
    the engine (``process_scan``, eps auto) on scans whose noise varies profile by profile
    (2-10 um), with and without shiny bands (3-5x over 3-8 mm of half the profiles); and with 3
    x ``fit.threshold.local_noise_scale`` as epsilon on the engine's distances (what the burr
    stage can use)."""
    from tests.noise_cases import evaluate, make_scan

    out = {}
    for bands in (False, True):
        for family in ("line", "poly4", "circle"):
            fi = ("line", "poly4", "circle").index(family)
            clean, ct = make_scan(family, n, [1, fi, int(bands)], burrs=False, bands=bands)
            dirty, dt = make_scan(family, n, [2, fi, int(bands)], burrs=True, bands=bands)
            for local in (False, True):
                fp = evaluate(family, clean, ct, local)[0]
                _, found, total = evaluate(family, dirty, dt, local)
                key = (("bands" if bands else "per-profile noise"), family,
                       "local eps" if local else "engine eps")
                out[key] = dict(false=fp, n=n, found=found, total=total)
                log(f"  noise {key[0]:17s} {family:6s} {key[2]:10s}: false burrs on {fp}/{n} "
                    f"clean profiles, recall {found}/{total}")
    return out


# ------------------------------------------------------------------------------ report
def _fmt(v, spec):
    return "n/a" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)


def write_report(path, args, fam_rows, tracking, startup, cli, wall, extra=None):
    lines = [
        "# RANSAC benchmark",
        "",
        f"Written by `benchmarks/bench_ransac.py{' --quick' if args.quick else ''}` "
        f"(seed {args.seed}); do not edit by hand. Wall time {wall:.0f} s.",
        f"Machine: {platform.machine()}, {os.cpu_count()} CPUs (shared), Python "
        f"{platform.python_version()}, numpy {np.__version__}; one thread per fit (BLAS threads = 1).",
        "",
        "Profiles: `deburr_lab.synthetic.make_profile`, 3,200 points over 30-39 mm, noise 2-10 um,",
        "5-50 % outliers (burrs: triangle/round/flash, sub-surface multipath clutter, spikes),",
        "0-3 dropout gaps. Every method gets the same points, threshold (3 x noise, >= 3 um),",
        f"P = {PROBABILITY} and max_trials = {MAX_TRIALS:,}.",
        "Times are CPU seconds of the benchmark process (`time.process_time`; the 2 cores are shared",
        "with other jobs, so wall time, also listed, depends on the neighbours; ratios are taken on",
        f"CPU time), measured twice: *streaming* (the headline) - each method fits blocks of",
        f"{STREAM_BLOCK} profiles in a row, as it would the profiles of a scan, the methods taking",
        "turns block by block - and *interleaved* - each profile fitted by every method back to",
        "back and then scored, so that every fit starts with its code and data evicted from the",
        "caches by the others (a fit of ~0.05 ms pays tens of us for that, one of 2 ms hardly).",
        "Every fit is a cold start (no tracking).",
        "Boundary RMS: orthogonal distance of the true curve to the fitted one (um).",
        "Burrs: `deburr_lab.burrs.detect_burrs` with eps = threshold on each method's model; truth",
        "= planted burr points displaced by more than eps; micro-averaged over the profiles.",
        f"Failure: no model, or boundary RMS > {FAIL_RMS * 1e3:.0f} um. Ratio = peer median time /",
        "deburr_lab median time. sklearn fits vertical residuals (`RANSACRegressor`, polynomial",
        "pipeline), on line and poly4 only. skimage corner = two sequential `LineModelND` fits.",
        "",
    ]
    for family, rows in fam_rows.items():
        ref = rows.get("deburr_lab")
        lines += [f"## {family}", "",
                  "| method | profiles | median ms/profile (CPU, streaming) | median ms (wall) "
                  "| profiles/s (CPU) | median ms (CPU, interleaved) "
                  "| RMS p50 (um) | RMS p90 (um) | burr P | burr R | burr F1 | failures "
                  "| time ratio (streaming) | time ratio (interleaved) |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for name, row in rows.items():
            if row is None:
                lines.append(f"| {name} | n/a (no such model) | | | | | | | | | | | | |")
                continue
            own = name == "deburr_lab" or not ref
            ratio = None if own else row["median_ms"] / ref["median_ms"]
            inter = None if own else row["inter_ms"] / ref["inter_ms"]
            lines.append(
                f"| {name} | {row['n']} | {_fmt(row['median_ms'], '.3f')} | {_fmt(row['wall_ms'], '.3f')} "
                f"| {_fmt(row['pps'], ',.0f')} | {_fmt(row['inter_ms'], '.3f')} "
                f"| {_fmt(row['rms_med'], '.2f')} | {_fmt(row['rms_p90'], '.2f')} "
                f"| {_fmt(row['precision'], '.3f')} | {_fmt(row['recall'], '.3f')} "
                f"| {_fmt(row['f1'], '.3f')} | {row['failures']} "
                f"| {_fmt(ratio, '.1f') + 'x' if ratio else '-'} "
                f"| {_fmt(inter, '.1f') + 'x' if inter else '-'} |")
        lines.append("")
    lines += ["## Tracking (sweep of similar 3,200-point sections, 20 % outliers, 5 um noise; CPU time)",
              "",
              "`ransac.track` fits the whole sweep in one compiled call (the sections as one (S, M, 2)",
              "array, as a scan reader delivers them); `Tracker.fit` is one Python call per section",
              "(returning a RansacResult each); cold = `ransac()` per section without tracking.",
              f"Each time is the best of {TRACK_REPEATS} runs of the whole sweep (same seeds, same results).",
              "max abs(tracked - cold): the largest difference of the two models on the true curve",
              "over the sweep (a cold fit that ends a few um off at a curve end counts fully).",
              "",
              "| family | sections | us/section track() | sections/s track() | hypotheses/section "
              "| cold fallbacks | us/section Tracker.fit | sections/s Tracker.fit | us/section cold "
              "| max abs(tracked - cold) (um) |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for family, t in tracking.items():
        lines.append(f"| {family} | {t['n']} | {t['us_batch']:.1f} | {t['pps_batch']:,.0f} | "
                     f"{t['hyp_batch']:.2f} | {t['n_cold_batch']} | {t['us_warm']:.1f} | "
                     f"{t['pps_warm']:,.0f} | {t['us_cold']:.1f} | {t['max_diff_um']:.3f} |")
    lines.append("")
    if startup:
        lines += ["## Start-up (numba cache)", "",
                  f"- empty cache (what `make` pays once at install, in `python -m deburr_lab.warmup`): "
                  f"{startup[0][0]:.2f} s to the first line fit, {startup[0][1]:.2f} s for line + "
                  "poly4 + circle (one compiled kernel for the three);",
                  f"- cache written (every later run, the first one after install included): "
                  f"{startup[1][0]:.2f} s to the first fit (import included), {startup[1][1]:.2f} s "
                  "for all three.", ""]
    if cli:
        lines += ["## Command line (`deburr-lab scan IN.npz --model line --npz OUT.npz`)", "",
                  f"- {cli['n_small']} profiles: {cli['t_small']:.3f} s; {cli['n_big']} profiles: "
                  f"{cli['t_big']:.3f} s (wall, the command line's `main`, best of {CLI_REPEATS} "
                  f"in a fresh process after one run that loads the numba caches); "
                  f"**{cli['per_profile_ms']:.3f} ms per extra profile** (read, tracked fit, burr "
                  "test, NPZ output).",
                  f"- whole processes (`python -m deburr_lab scan ...`, start-up included): "
                  f"{cli['whole_small']:.2f} s and {cli['whole_big']:.2f} s.", ""]
        sk = fam_rows.get("line", {}).get("skimage")
        if sk:
            lines += [f"- skimage's line fit alone takes {sk['median_ms']:.3f} ms/profile (CPU, "
                      f"streaming): the CLI's whole per-profile time is "
                      f"{sk['median_ms'] / cli['per_profile_ms']:.1f}x less.", ""]
    if extra:
        lines += _extra_report(extra)
    Path(path).write_text("\n".join(lines))


def _extra_report(extra):
    """The report's sections of the corner-case, auto, cold CLI and varied-noise cases."""
    lines = ["## Corners on an independent generator (tests/corner_cases.py)", "",
             "Failure: no corner, or the vertex more than 50 um from the truth; same threshold (3 "
             "z-noise sigmas) for both methods. CPU ms: median per profile.", "",
             "| set | method | failures | vertex within 3 sigma | median vertex error (um) "
             "| ms |", "|---|---|---|---|---|---|"]
    for label, row in extra["corners"].items():
        for name, r in row.items():
            lines.append(f"| {label} | {name} | {r['fails']}/{r['n']} | {r['within3']} | "
                         f"{r['med_um']:.2f} | {r['ms']:.3f} |")
    a = extra["auto"]
    lines += ["", "## model=auto (engine.auto.select_family)", "",
              f"- the 200-profile selection set of tests/test_selection.py: {a['hits']}/{a['n']} "
              f"planted families, median {a['synth_ms']:.1f} ms CPU per 3,200-point profile;",
              f"- real SICK rows: median {a['AnalyzeHeightMap']:.1f} ms (AnalyzeHeightMap), "
              f"{a['StripGroove']:.1f} ms (StripGroove).", ""]
    if "cli_cold" in extra:
        lines += ["## Command line, cold fits (`deburr-lab scan IN.npz --model F --npz OUT.npz`)",
                  "", "Profiles that all differ (the benchmark mix): CPU ms per extra profile "
                  "(best of 5 in a fresh process) against skimage's bare fit of the same profiles "
                  "(auto: poly4 profiles, against skimage's poly4 fit).", "",
                  "| model | CLI ms/profile | skimage ms/profile | ratio |", "|---|---|---|---|"]
        for fam, r in extra["cli_cold"].items():
            lines.append(f"| {fam} | {r['per_ms']:.3f} | {r['sk_ms']:.3f} | {r['ratio']:.1f}x |")
        lines.append("")
    lines += ["## Varied noise through the engine (tests/noise_cases.py)", "",
              "50-profile scans, noise 2-10 um per profile; bands: 3-5x the noise over 3-8 mm of "
              "half the profiles. False: clean profiles with a burr segment wider than 0.05 mm. "
              "Engine eps: process_scan's automatic epsilon; local eps: 3 x "
              "fit.threshold.local_noise_scale on the engine's distances.", "",
              "| scans | family | epsilon | false burrs | recall |", "|---|---|---|---|---|"]
    for (kind, fam, eps), r in extra["noise"].items():
        lines.append(f"| {kind} | {fam} | {eps} | {r['false']}/{r['n']} | "
                     f"{r['found']}/{r['total']} |")
    lines.append("")
    return lines


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small run (~20 s)")
    ap.add_argument("--profiles", type=int, default=None, help="profiles per family")
    ap.add_argument("--seed", type=int, default=2022)
    ap.add_argument("--out", default=str(HERE / "results.md"))
    ap.add_argument("--families", default=",".join(FAMILIES))
    ap.add_argument("--no-cli", action="store_true")
    ap.add_argument("--no-startup", action="store_true")
    ap.add_argument("--no-extra", action="store_true",
                    help="skip the corner-case, auto, cold CLI and varied-noise cases")
    args = ap.parse_args(argv)
    n = args.profiles or (6 if args.quick else 200)
    # superellipse runs the numpy path over models.Superellipse, whose minimal-sample fit is a
    # nonlinear least squares (~0.5-1 s each): a couple of profiles only, none in --quick.
    n_super = 0 if args.quick else 2
    n_track = 200 if args.quick else 1000
    start = time.perf_counter()
    log = lambda s: print(s, flush=True)  # noqa: E731
    # Compile (or load) the kernels before timing anything.
    R.ransac(np.column_stack((np.arange(10.0), np.zeros(10))), "line", threshold=0.01, rng=0)
    families = [f for f in args.families.split(",") if f]
    fam_rows = {}
    for family in families:
        k = n_super if family == "superellipse" else n
        if k == 0:
            log(f"[bench] {family}: skipped in --quick")
            continue
        log(f"[bench] {family}: {k} profiles")
        profiles = make_profiles(family, k, args.seed)
        methods = METHODS if family != "superellipse" else {"deburr_lab": ours,
                                                            "skimage": skimage_fit,
                                                            "sklearn": sklearn_fit}
        fam_rows[family] = run_family(family, profiles, methods, log)
    log("[bench] tracking")
    tracking = run_tracking([f for f in ("line", "poly4", "circle") if f in families] or ["line"],
                            n_track, args.seed, log)
    startup = None if (args.no_startup or args.quick) else run_startup(log)
    cli = None
    if not args.no_cli:
        try:
            cli = run_cli(10 if args.quick else 100, 40 if args.quick else 1600, args.seed, log)
        except (subprocess.CalledProcessError, ImportError) as exc:
            log(f"  CLI benchmark skipped: {exc}")
    extra = None
    if not args.no_extra:
        log("[bench] corner cases, auto, command line (cold fits), varied noise")
        extra = dict(corners=run_corner_cases(log), auto=run_auto(log, 3 if args.quick else 25),
                     noise=run_noise(log, 10 if args.quick else 50))
        if not args.no_cli:
            extra["cli_cold"] = run_cli_cold(CLI_FAMILIES, 10 if args.quick else 40,
                                             30 if args.quick else 200, args.seed, log)
    wall = time.perf_counter() - start
    write_report(args.out, args, fam_rows, tracking, startup, cli, wall, extra)
    log(f"[bench] wrote {args.out} ({wall:.0f} s)")


if __name__ == "__main__":
    main()
