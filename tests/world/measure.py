"""Issue 13's measurements on both generators: the bridge from the worlds to deburr_lab.

Unlike the generator modules, this one calls the package under test (the pipeline, the command
line, the corner fit) and, for the comparisons, :mod:`deburr_lab.sim.synthetic` and scikit-image. It
is shared by ``tests/test_world_stats.py`` (small seeded runs, slow 200+ profile runs) and
``benchmarks/bench_robustness.py`` (the numbers of the issue's closing note).
"""
import json
import math
import tempfile
from pathlib import Path

import numpy as np

from deburr_lab.cli import main as cli_main
from deburr_lab.engine import process_profile
from deburr_lab.errors import DataError
from deburr_lab.fit import THRESHOLD_FLOOR, fit_corner
from deburr_lab.sim import synthetic
from tests.world import generator as world
from tests.world.scoring import score_burrs, truth_of, vertex_error

__all__ = ["GENERATORS", "profile_of", "burr_counts", "scan_of", "cli_scan", "scan_counts",
           "corner_profiles", "corner_trials", "skimage_corner"]

GENERATORS = ("synthetic", "world")
# synthetic families for the world's shapes (the same deburr_lab model fits both)
_SYNTHETIC = {"line": "line", "poly4": "poly4", "circle": "circle", "corner": "corner"}
_WORLD = {"line": "incline", "poly4": "crown", "circle": "arc", "corner": "corner"}


def profile_of(gen, model, rng, *, burrs=0, sigma=None, clean=False, **kw):
    """One profile of ``gen`` ("synthetic" or "world") that ``model`` describes.

    ``clean``: no burrs; noise, spikes, clutter and dropouts only (issue 13's clean profiles).
    The synthetic one gets a world-like mix: 3,200 points over 30-39 mm, noise 2-10 um,
    clutter 0-15 %, 0-5 spikes, 0-3 dropout gaps.
    """
    rng = np.random.default_rng(rng)
    sigma = float(rng.uniform(*world.SIGMA_RANGE)) if sigma is None else float(sigma)
    n_burrs = 0 if clean else burrs
    if gen == "world":
        return world.make_profile(_WORLD[model], sigma0=sigma, burrs=n_burrs, rng=rng, **kw)
    return synthetic.make_profile(
        _SYNTHETIC[model], n_points=3200, width=float(rng.uniform(30, 39)), noise=sigma,
        burrs=n_burrs, clutter_fraction=float(rng.uniform(0.0, 0.15)),
        spikes=int(rng.integers(0, 6)), dropouts=int(rng.integers(0, 4)), rng=rng, **kw)


def _fit(p, model, eps="auto", seed=0):
    try:
        return process_profile(p.x, p.z, p.valid, model=model, eps=eps, rng=seed)
    except DataError:
        return None


def burr_counts(profiles, model):
    """Summed :func:`score_burrs` counts over profiles, plus ``failed`` fits, ``eps_over_sigma``
    (list) and ``below`` (points reported as burr that are > 3 sigma below the true surface)."""
    tot = {"profiles": 0, "failed": 0, "groups": 0, "found": 0, "detected": 0, "true_pos": 0,
           "false_segments": 0, "profiles_with_false": 0, "below": 0, "eps_over_sigma": []}
    for p in profiles:
        tot["profiles"] += 1
        r = _fit(p, model)
        truth = truth_of(p)
        if r is None:
            tot["failed"] += 1
            detected = []
        else:
            detected = [(s.x_start, s.x_end) for s in r.burrs.segments]
            tot["eps_over_sigma"].append(r.burrs.eps / truth.sigma)
            tot["below"] += int(np.count_nonzero(r.burrs.mask & _below(p, truth.sigma)))
        sc = score_burrs(truth, detected)
        for k, v in sc.items():
            tot[k] += v
        tot["profiles_with_false"] += sc["false_segments"] > 0
    return tot


def _below(p, sigma):
    """(M,) rows more than 3 sigma below the true surface (multipath ghosts, deep noise)."""
    if hasattr(p, "distance"):
        return p.valid & (p.distance < -3 * sigma)
    return p.valid & p.clutter


# --------------------------------------------------------------------------- scans
def scan_of(gen, model, n, rng, *, sigma_range=world.SIGMA_RANGE, clean=True, **kw):
    """``(x, z, valid, truths, sigmas)`` of an n-profile scan whose noise changes per profile
    (blocks of 2-8 profiles per level, log-uniform in sigma_range)."""
    rng = np.random.default_rng(rng)
    if gen == "world":
        sc = world.make_scan(_WORLD[model], n, sigma_range=sigma_range, rng=rng,
                             burrs=0 if clean else 2, **kw)
        return sc.x, sc.z, sc.valid, [truth_of(p) for p in sc.profiles], sc.sigma0
    sig = world._sigma_blocks(rng, n, *sigma_range)
    params = synthetic.random_params(_SYNTHETIC[model], rng, width=34.0)
    profs = [synthetic.make_profile(_SYNTHETIC[model], params=params, n_points=3200, width=34.0,
                                    noise=float(s), burrs=0 if clean else 2,
                                    clutter_fraction=float(rng.uniform(0.0, 0.15)),
                                    spikes=int(rng.integers(0, 6)),
                                    dropouts=int(rng.integers(0, 4)), rng=rng, **kw) for s in sig]
    return (np.stack([p.x for p in profs]), np.stack([p.z for p in profs]),
            np.stack([p.valid for p in profs]), [truth_of(p) for p in profs], sig)


def cli_scan(x, z, valid, model, extra=(), workdir=None):
    """``deburr-lab scan IN.npz --model MODEL --eps auto --json OUT.json``; returns (exit code,
    the JSON document or None, the argv used)."""
    with tempfile.TemporaryDirectory(dir=workdir) as tmp:
        src, out = Path(tmp) / "scan.npz", Path(tmp) / "out.json"
        np.savez(src, x=x, z=np.where(valid, z, np.nan), y=np.arange(len(z), dtype=float))
        argv = ["scan", str(src), "--model", model, "--eps", "auto", *extra, "--json", str(out)]
        code = cli_main(argv)
        doc = json.loads(out.read_text()) if out.exists() else None
    return code, doc, argv


def scan_counts(doc, truths):
    """Per-scan counts from the CLI's JSON: false segments, unfitted profiles, eps / sigma."""
    tot = {"profiles": len(truths), "unfitted": 0, "false_segments": 0, "profiles_with_false": 0,
           "eps_over_sigma": []}
    for prof, truth in zip(doc["profiles"], truths):
        if prof.get("model") is None:
            tot["unfitted"] += 1
            continue
        sc = score_burrs(truth, [(b["x_start"], b["x_end"]) for b in prof["burrs"]])
        tot["false_segments"] += sc["false_segments"]
        tot["profiles_with_false"] += sc["false_segments"] > 0
        tot["eps_over_sigma"].append(prof["eps_mm"] / truth.sigma)
    return tot


# --------------------------------------------------------------------------- corners
def corner_profiles(gen, n, rng, *, bends=(10.0, 170.0), outliers=(0.0, 0.5)):
    """Corner profiles with bends uniform in ``bends`` (deg), faces >= 15 %, outlier shares
    uniform in ``outliers`` (burrs on the faces, a burr on the vertex in half of them, clutter),
    dropouts at the vertex in a third."""
    rng = np.random.default_rng(rng)
    out = []
    for _ in range(int(n)):
        bend = float(rng.uniform(*bends))
        share = float(rng.uniform(*outliers))
        seed = int(rng.integers(2**62))
        if gen == "world":
            out.append(world.make_profile(
                "corner", bend_deg=bend, burrs=int(rng.integers(0, 3)),
                vertex_burr=bool(rng.random() < 0.5), vertex_dropout=bool(rng.random() < 1 / 3),
                clutter_fraction=max(0.0, share - 0.05), rng=seed))
        else:
            out.append(_synthetic_corner(bend, share, rng, seed))
    return out


def _synthetic_corner(bend, share, rng, seed):
    """A synthetic corner with the given bend (interior = 180 - bend around a downward bisector
    tilted so both faces keep >= 15 % of the x-range) and outlier share."""
    interior = math.radians(180.0 - bend)
    room = max(0.0, math.radians(85.0) - 0.5 * (math.pi - interior))
    tilt = float(rng.uniform(-min(room, 0.25), min(room, 0.25)))
    bis = -0.5 * math.pi + tilt
    params = {"xc": float(rng.uniform(-0.3, 0.3) * 34.0 * 0.7), "zc": 0.0,
              "phi1": bis - 0.5 * interior, "phi2": bis + 0.5 * interior}
    for _ in range(50):
        try:
            return synthetic.make_profile("corner", params=params, n_points=3200, width=34.0,
                                          noise=float(rng.uniform(*world.SIGMA_RANGE)),
                                          outlier_fraction=share, dropouts=int(rng.integers(0, 3)),
                                          rng=seed)
        except DataError:
            seed += 1
    raise DataError(None, f"no synthetic corner for bend {bend}")


def _sk_line(model):
    """(normal n, offset rho) of a skimage LineModelND: n . p = rho."""
    d = np.asarray(model.direction, float)
    n = np.array([-d[1], d[0]])
    return n, float(n @ np.asarray(model.origin, float))


def skimage_corner(points, threshold, seed):
    """Sequential corner fit with scikit-image: ``ransac`` with LineModelND, remove its inliers,
    ``ransac`` again, intersect (no guards). Returns the vertex (2,) or None."""
    from skimage.measure import LineModelND, ransac

    kw = dict(residual_threshold=threshold, max_trials=10_000, stop_probability=0.99, rng=seed)
    m1, in1 = ransac(points, LineModelND, 2, **kw)
    if m1 is None or in1 is None:
        return None
    rest = points[~in1]
    if rest.shape[0] < 2:
        return None
    m2, in2 = ransac(rest, LineModelND, 2, **kw)
    if m2 is None or in2 is None:
        return None
    (n1, r1), (n2, r2) = _sk_line(m1), _sk_line(m2)
    a = np.vstack((n1, n2))
    if abs(np.linalg.det(a)) < 1e-9:
        return None
    return np.linalg.solve(a, [r1, r2])


def corner_trials(profiles, seed=0):
    """Per profile: vertex error / sigma for ours (auto threshold; and 3 true sigmas, as
    skimage gets) and scikit-image's sequential fit, inf where a method gave no vertex."""
    rows = []
    for p in profiles:
        truth = truth_of(p)
        pts = p.points
        thr = max(3.0 * truth.sigma, THRESHOLD_FLOOR)
        auto = fit_corner(pts, rng=seed)
        same = fit_corner(pts, threshold=thr, rng=seed)
        sk = skimage_corner(pts, thr, seed)
        bend = p.params.get("bend_deg") if hasattr(p, "sigma0") else 180.0 - math.degrees(
            abs(p.params["phi2"] - p.params["phi1"]))
        rows.append({"bend": float(bend),
                     "ours_auto": vertex_error(truth, auto.corner if auto else None),
                     "ours": vertex_error(truth, same.corner if same else None),
                     "skimage": vertex_error(truth, sk),
                     "reason": None if auto else auto.reason})
    return rows
