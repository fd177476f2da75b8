"""One call from a scan and a reference to judged points and 3D burrs.

:func:`inspect` registers the scan (:mod:`~deburr_lab.inspect.registration`), checks that the
registration holds, measures every point against the nominal of its section
(:mod:`~deburr_lab.inspect.nominal`), separates burrs from design (sign test beyond epsilon,
matched points only) and joins the burr points into 3D burrs
(:mod:`~deburr_lab.inspect.regions3d`).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from deburr_lab.errors import DataError
from deburr_lab.inspect.nominal import fit_segments, segment_ids
from deburr_lab.inspect.regions3d import label_burrs, measure_burrs
from deburr_lab.inspect.registration import (
    Registration,
    RegistrationError,
    apply,
    noise_sigma,
    register,
)
from deburr_lab.inspect.section_nominal import section_nominal
from deburr_lab.inspect.segment import segment_part
from deburr_lab.inspect.settings import DEFAULT
from deburr_lab.inspect.settings import KDTREE_WORKERS as _WORKERS

__all__ = ["InspectResult", "inspect", "check_registration", "NOMINALS"]

#: ``--nominal``: ``surface`` - each laser plane's crossing of the reference's surface patches,
#: moved by a bounded offset and slope (:func:`~deburr_lab.inspect.nominal.fit_segments`);
#: ``section`` - the paper's CAD section per profile, one curve model per segment chosen once
#: per reference patch, fitted with bounded parameters
#: (:mod:`~deburr_lab.inspect.section_nominal`; a golden-scan reference has no CAD section and
#: keeps the local-plane query of ``surface``).
NOMINALS = ("surface", "section")


@dataclass
class InspectResult:
    """Everything :func:`inspect` found, per valid scan point and per burr.

    Attributes
    ----------
    scan : ScanPoints
    reference : MeshReference or ScanReference
    registration : Registration
    deviation : (K,) float
        Signed distance to the fitted nominal, + outside the material (mm).
    signed : (K,) float
        Signed distance to the reference itself, before the bounded segment fit.
    matched, burr : (K,) bool
    burr_id, region, segment, patch : (K,) int64
    part : (K,) bool
        The points that were registered (segmentation / all).
    normal : (K, 3) float
        Outward unit normal of the reference at each point's foot (reference frame; zeros where
        unmatched): the contact normal a tool path (issue 15) needs.
    sigma_mm, eps_mm : float
    burrs : list of dict
        :data:`~deburr_lab.inspect.regions3d.BURR_COLUMNS` rows.
    timings : dict
        CPU seconds per stage (not written to any output file: outputs are byte-stable).
    nominal : str
        The nominal used (:data:`NOMINALS`; ``surface`` for a golden scan even when ``section``
        was asked for).
    section : SectionNominal or None
        The section nominal's pieces and per-patch families (``nominal == "section"``).
    """

    scan: object
    reference: object
    registration: Registration
    deviation: np.ndarray
    signed: np.ndarray
    matched: np.ndarray
    burr: np.ndarray
    burr_id: np.ndarray
    region: np.ndarray
    segment: np.ndarray
    patch: np.ndarray
    part: np.ndarray
    normal: np.ndarray
    sigma_mm: float
    eps_mm: float
    burrs: list
    max_distance: float
    timings: dict = field(default_factory=dict)
    nominal: str = "surface"
    section: object = None

    def points_ref(self):
        """(K, 3) scan points in the reference frame."""
        return apply(self.registration.transform, self.scan.points)

    def arrays(self):
        """The ``points.npz`` arrays: one entry per input point (see issue 14)."""
        sp = self.scan
        return {"deviation_mm": sp.scatter(np.round(self.deviation, 6), np.nan),
                "burr": sp.scatter(self.burr, False),
                "matched": sp.scatter(self.matched, False),
                "burr_id": sp.scatter(self.burr_id.astype(np.int64), np.int64(-1)),
                "region": sp.scatter(self.region.astype(np.int64), np.int64(-1))}

    def __repr__(self):
        return (f"InspectResult({len(self.scan)} points, matched {self.matched.mean():.3f}, "
                f"{len(self.burrs)} burrs, {int(self.burr.sum())} burr points, "
                f"sigma {self.sigma_mm * 1000:.2f} um, eps {self.eps_mm * 1000:.2f} um)")


def _overlap(reg_T, scan_points, part, reference, max_distance, rng):
    """Fraction of the reference's sensor-side surface, inside the scanned area, that the
    registered scan covers."""
    from deburr_lab.inspect.registration import _view_step

    ref_pts, _ = reference.view_points(_view_step(reference))
    if len(ref_pts) > 50_000:
        ref_pts = ref_pts[np.sort(rng.choice(len(ref_pts), 50_000, replace=False))]
    Ti = np.linalg.inv(reg_T)
    q = apply(Ti, ref_pts)
    src = scan_points.points[part]
    d2, _ = cKDTree(src[:, :2]).query(q[:, :2], k=1, workers=_WORKERS)
    inside = d2 < 2.0 * scan_points.pitch
    if inside.sum() < 10:
        return 0.0
    d3, _ = cKDTree(src).query(q[inside], k=1, workers=_WORKERS)
    tol = max(3.0 * scan_points.pitch, 0.25 * max_distance)
    return float(np.mean(d3 < tol))


def check_registration(reg, source=None, settings=DEFAULT):
    """Raise :class:`RegistrationError` (one line of numbers) unless ``reg`` holds."""
    problems = []
    if reg.fitness_part < settings.min_fitness:
        problems.append(f"fitness {reg.fitness_part:.3f} < {settings.min_fitness}")
    if reg.inliers < settings.min_inliers:
        problems.append(f"only {reg.inliers:.3f} of the part within "
                        f"{settings.inlier_sigma:g} noise sigmas (< {settings.min_inliers})")
    if reg.overlap < settings.min_overlap:
        problems.append(f"overlap {reg.overlap:.3f} < {settings.min_overlap}")
    if not reg.rmse_mm <= settings.max_rmse_sigma * reg.sigma_mm:
        problems.append(f"rmse {reg.rmse_mm:.4f} mm > {settings.max_rmse_sigma:g} x noise "
                        f"{reg.sigma_mm:.4f} mm")
    if reg.ambiguity >= 1.0 - settings.ambiguity_margin:
        problems.append(f"ambiguous: a distinct pose explains {reg.ambiguity:.3f} of what the best does")
    if problems:
        raise RegistrationError(source, "registration does not hold: " + "; ".join(problems)
                                + f" (fitness {reg.fitness:.3f}, rmse {reg.rmse_mm:.4f} mm, "
                                  f"overlap {reg.overlap:.3f})")


def inspect(scan_points, reference, init="auto", max_distance=None, eps="auto", plan=None,
            settings=DEFAULT, rng=None, check=True, nominal="surface"):
    """Register a scan to its reference and judge every point.

    Parameters
    ----------
    scan_points : ScanPoints
    reference : MeshReference or ScanReference
    init : "auto", "identity" or (4, 4) float
        See :func:`deburr_lab.inspect.registration.register`.
    max_distance : float, optional
        mm; points farther from the reference are not matched (default ``settings``).
    eps : float or "auto"
        Burr tolerance, mm; auto = ``eps_sigma`` noise sigmas of the deviations.
    plan : deburr_lab.plan.RegionPlan, optional
        Regions by profile x-range; each region's ``eps`` (when a number) replaces ``eps``
        there, and ``region`` is the plan's region index (else the reference patch).
    rng : {numpy.random.Generator, int}, optional
    check : bool
        Raise :class:`RegistrationError` when the registration does not hold.
    nominal : {"surface", "section"}
        See :data:`NOMINALS`.

    Returns
    -------
    InspectResult
    """
    if nominal not in NOMINALS:
        raise DataError(None, f"nominal must be one of {', '.join(NOMINALS)}, got {nominal!r}")
    rng = np.random.default_rng(rng)
    sp = scan_points
    max_distance = settings.max_distance if max_distance is None else float(max_distance)
    timings = {}
    t0 = time.process_time()
    sigma_scan = noise_sigma(sp)
    sigma_ref = getattr(reference, "sigma", 0.0)
    part = segment_part(sp, settings)
    timings["segment"] = time.process_time() - t0
    t0 = time.process_time()
    reg = register(sp.points, reference, part=part, init=init,
                   sigma=float(np.hypot(sigma_scan, sigma_ref)), settings=settings, rng=rng)
    timings["registration"] = time.process_time() - t0
    t0 = time.process_time()
    q = apply(reg.transform, sp.points)
    c = reference.closest(q, limit=max_distance)
    matched = (c.distance <= max_distance) & c.support
    reg.fitness = float(np.mean(matched))
    reg.fitness_part = float(np.mean(matched[part])) if part.any() else 0.0
    reg.overlap = _overlap(reg.transform, sp, part, reference, max_distance, rng)
    tol = max(settings.inlier_sigma * reg.sigma_mm, settings.inlier_floor)
    close = matched & (np.abs(np.nan_to_num(c.plane, nan=np.inf)) <= tol)
    reg.inliers = float(np.mean(close[part])) if part.any() else 0.0
    timings["closest"] = time.process_time() - t0
    if check:
        check_registration(reg, sp.source, settings)
    t0 = time.process_time()
    seg, n_seg = segment_ids(sp.row, c.patch)
    sig0 = _robust_sigma(c.signed[matched], reg.sigma_mm)
    section = None
    if nominal == "section" and getattr(reference, "mesh", None) is not None:
        section = section_nominal(sp, reference, reg.transform, c, matched, sig0, reg.rmse_mm,
                                  settings)
        dev = section.deviation
        seg = section.piece
        timings.update({f"section_{k}": v for k, v in section.timings.items()})
    else:
        nominal = "surface"
        corr, _, _ = fit_segments(c.signed, sp.points[:, 0], seg, n_seg, matched, sig0, settings)
        dev = c.signed - corr
    # no nominal beyond max_distance: NaN there, as at dropouts (and the same for every run)
    deviation = np.where(c.distance <= max_distance, dev, np.nan)
    sigma = _robust_sigma(deviation[matched], reg.sigma_mm)
    eps_pt = np.full(len(sp), settings.eps_sigma * sigma if eps == "auto" else float(eps))
    region = c.patch.copy()
    if plan is not None:
        region, eps_pt = _plan_regions(plan, sp.points[:, 0], eps_pt, sigma, settings)
    region = np.where(matched, region, -1)
    cand = matched & (deviation > eps_pt)
    timings["nominal"] = time.process_time() - t0
    t0 = time.process_time()
    link = matched & (deviation > settings.link_eps * eps_pt)
    label, background = label_burrs(sp, cand, ~matched, settings, link=link)
    matched = matched & ~background
    region = np.where(matched, region, -1)
    burr = label >= 0
    # the surface each point stands for: its cell, over the cosine of the surface's tilt
    n_scan = c.normal @ reg.transform[:3, :3]
    area = sp.pitch_area / np.maximum(np.abs(n_scan[:, 2]), 0.2)
    burrs = measure_burrs(label, q, deviation, sp.row, area, region)
    timings["burrs"] = time.process_time() - t0
    return InspectResult(sp, reference, reg, deviation, c.signed, matched, burr, label, region,
                         seg, c.patch, part, np.where(matched[:, None], c.normal, 0.0),
                         float(sigma),
                         float(np.median(eps_pt)) if len(eps_pt) else float("nan"), burrs,
                         max_distance, timings, nominal, section)


def _robust_sigma(r, floor):
    r = r[np.isfinite(r)]
    if r.size < 10:
        return float(floor)
    return float(max(1.4826 * np.median(np.abs(r - np.median(r))), floor))


def _plan_regions(plan, x, eps_pt, sigma, settings):
    """Region index and epsilon of every point from a plan's x-ranges."""
    region = np.full(len(x), -1, np.int64)
    eps_pt = eps_pt.copy()
    for k, reg in enumerate(plan.regions):
        lo = -np.inf if reg.x_min is None else reg.x_min
        hi = np.inf if reg.x_max is None else reg.x_max
        inside = (x >= lo) & (x < hi) & (region < 0)
        region[inside] = k
        if reg.eps != "auto" and reg.eps is not None:
            eps_pt[inside] = float(reg.eps)
    return region, eps_pt
