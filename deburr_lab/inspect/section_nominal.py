"""The paper's nominal: each profile's CAD section, one curve model per segment, fitted as a prior.

Paper Sec. 2.1 steps 1-3 (``--nominal section``): the laser plane of every profile cuts the
registered reference mesh (:func:`deburr_lab.cad.sections.cut_sections`); the section's
polylines are split into *pieces* where the crossed mesh faces change surface patch
(:class:`~deburr_lab.inspect.reference.MeshReference` patches: faces joined below
``patch_angle_deg``, so corners and patch borders are the breaks). Each piece's curve family
comes from :func:`deburr_lab.selection.select.select_model` run ONCE PER PATCH on the piece of
that patch first met (a plane is a line in every section, a cylinder cut across its axis a
circle in every section), and is re-selected only where the family cannot describe a later
piece of the patch to within a fraction of the form tolerance. Per section there is then only:

1. the nominal of each piece: the family fitted to the noise-free section points;
2. the prior fit: the scanned points of the piece (matched points whose closest reference patch
   is the piece's) fitted by the same family with every parameter within a bound around the
   nominal's - bound_j = tol / max |d residual / d p_j| over the piece, so that no parameter
   alone moves the curve by more than ``tol = section_form_tol + section_rmse_factor * rmse``
   (:class:`~deburr_lab.inspect.settings.Settings`) - linearised about the nominal (the
   deviations are microns to a tenth of a mm; a step whose true fit is worse than the
   nominal's is halved: coupled parameters make the linear model wrong), weighted by Tukey's
   biweight and one-sided as in
   :func:`deburr_lab.inspect.nominal.fit_segments` (burrs stand out on the + side only);
3. deviation = signed distance to the fitted piece less the nominal model's own offset from the
   CAD polyline (the CAD section stays the nominal, the model carries the bounded correction),
   + outside the material (the mesh face normal's side), times the cosine of the cut (along the
   face normal, as ``--nominal surface`` measures). Points at a piece's end are measured against
   the section's other fitted pieces too, where they fall inside one; points past a corner, on
   faces cut at a grazing angle, on pieces no family describes (free-form blends) or without a
   piece of their patch are measured as ``--nominal surface`` measures them.

A golden-scan reference has no CAD section; :func:`deburr_lab.inspect.pipeline.inspect` keeps
its local-plane query there.
"""
from __future__ import annotations

import time

import numpy as np
from scipy.optimize import lsq_linear
from scipy.spatial import cKDTree

from deburr_lab import models as _models
from deburr_lab.cad.sections import cut_sections
from deburr_lab.engine.auto import AUTO_GATES
from deburr_lab.errors import DataError
from deburr_lab.inspect.nominal import fit_segments, section_frames_of, segment_ids
from deburr_lab.inspect.settings import DEFAULT
from deburr_lab.selection.select import select_model

__all__ = ["SectionNominal", "section_nominal", "piece_bounds", "fit_piece"]

# cos of the angle between a face's normal and the laser plane below which the section does not
# measure the face (60 degrees: its in-plane distances are more than twice the normal ones)
_MIN_COS = 0.5

# Selections per patch at most: a free-form patch (a blend no family describes over every
# section) then takes the best of its families so far (idler_riser: 50 s of selections without)
_MAX_SELECTIONS = 3

# Tukey's biweight width in noise sigmas: 95 % Gaussian efficiency (Holland & Welsch 1977), the
# same kernel as nominal.fit_segments.
_TUKEY_K = 4.685

# Halvings of a bounded step whose true fit is worse than the nominal's before the nominal is
# kept (2**-6: the step's move is then within a 64th of its bounds)
_BACKTRACK_STEPS = 6


class SectionNominal:
    """What :func:`section_nominal` found.

    Attributes
    ----------
    deviation : (K,) float
        Signed distance of each point to its fitted section piece (NaN where none: unmatched).
    piece : (K,) int64
        Piece of each point (-1 none); pieces are numbered over the whole scan.
    families : dict
        ``{patch: family name}`` the per-patch selection chose (first choice of each patch).
    n_pieces, n_fitted, n_selections : int
        Pieces cut, pieces with enough scanned points to be fitted, ``select_model`` runs.
    n_fallback : int
        Matched points whose section has no piece of their patch (measured to the reference
        surface instead).
    timings : dict
        CPU seconds: ``cut``, ``select``, ``fit``.
    """

    def __init__(self, deviation, piece, families, n_pieces, n_fitted, n_selections, n_fallback,
                 timings):
        self.deviation, self.piece, self.families = deviation, piece, families
        self.n_pieces, self.n_fitted, self.n_selections = n_pieces, n_fitted, n_selections
        self.n_fallback, self.timings = n_fallback, timings

    def __repr__(self):
        fam, cnt = np.unique(list(self.families.values()) or [""], return_counts=True)
        return (f"SectionNominal({self.n_pieces} pieces, {self.n_fitted} fitted, "
                f"{self.n_selections} selections: "
                + ", ".join(f"{c} {f}" for f, c in zip(fam, cnt)) + ")")


def _resample(poly, spacing, n_min=16, n_max=400):
    """``(n, 2)`` points evenly spaced by arc length along ``poly (P, 2)``, and the polyline edge
    each lies on."""
    seg = np.linalg.norm(np.diff(poly, axis=0), axis=1)
    s = np.r_[0.0, np.cumsum(seg)]
    n = int(np.clip(np.ceil(s[-1] / spacing) + 1, n_min, n_max))
    t = np.linspace(0.0, s[-1], n)
    edge = np.clip(np.searchsorted(s, t, side="right") - 1, 0, len(seg) - 1)
    return np.column_stack((np.interp(t, s, poly[:, 0]), np.interp(t, s, poly[:, 1]))), edge


def _pieces(sections, rows, reference, spacing):
    """Split every section at patch changes: list of ``(row, patch, points (n, 2), outward (2,),
    cos (n,))``.

    The patch of a polyline edge is the patch of the mesh face its midpoint lies on (one closest
    point query for all edges of all sections); the outward normal is that face's normal in the
    section's ``(x, z)`` frame, and ``cos`` at each point the length of the face normal's part in
    the plane: a distance in the plane times it is the distance along the face normal (a face
    the plane cuts obliquely looks thicker in the section than it is).
    """
    mids, owner = [], []
    for f, sec in enumerate(sections):
        for k, pl in enumerate(sec.polylines):
            if len(pl) >= 2:
                mids.append(sec.to_world(0.5 * (pl[1:] + pl[:-1])))
                owner.append((f, k, len(pl) - 1))
    if not mids:
        return []
    c = reference.closest(np.concatenate(mids))
    out, at = [], 0
    for f, k, n_edges in owner:
        sec = sections[f]
        pl = sec.polylines[k]
        patch = c.patch[at:at + n_edges]
        nrm = c.normal[at:at + n_edges]
        at += n_edges
        local = np.column_stack((nrm @ sec.frame[:3, 0], nrm @ sec.frame[:3, 2]))
        breaks = np.r_[0, np.flatnonzero(np.diff(patch)) + 1, n_edges]
        length = np.linalg.norm(local, axis=1)
        for a, b in zip(breaks[:-1], breaks[1:]):
            pts, edge = _resample(pl[a:b + 1], spacing)
            o = local[(a + b) // 2]
            o = o / max(np.linalg.norm(o), 1e-12)
            out.append((int(rows[f]), int(patch[a]), pts, o, length[a + edge]))
    return out


def _jacobian(model, pts, r0, step):
    """``(n, P)`` d residual / d parameter by forward differences, and the parameter names."""
    cls = type(model)
    p0 = model.params
    names = list(cls.param_names)
    J = np.empty((len(pts), len(names)))
    for j, name in enumerate(names):
        h = step * max(1.0, abs(float(p0[name])))
        q = dict(p0)
        q[name] = float(p0[name]) + h
        J[:, j] = (cls.from_params(**q).residuals(pts) - r0) / h
    return J, names


def piece_bounds(model, nominal_pts, tol, step=1e-7):
    """(P,) bound of each parameter: the change that moves the curve by ``tol`` somewhere on the
    piece (``nominal_pts (n, 2)``).

    >>> flat = np.c_[np.linspace(-5, 5, 11), np.zeros(11)]      # a 10 mm flat piece
    >>> line = _models.get_model(_models.ORDER[0]).from_estimate(flat)   # the lowest order: a line
    >>> np.round(piece_bounds(line, flat, 0.01), 6).tolist()     # angle (rad), offset (mm)
    [0.002, 0.01]
    """
    r0 = model.residuals(nominal_pts)
    J, names = _jacobian(model, nominal_pts, r0, step)
    gain = np.max(np.abs(J), axis=0)
    # a parameter the curve hardly depends on (a superellipse's exponent on a flat arc) would get
    # a bound that makes the model invalid: at most a tenth of its own size (or of 1)
    size = np.array([max(abs(float(model.params[n])), 1.0) for n in names])
    return np.where(gain > 1e-12, np.minimum(tol / np.maximum(gain, 1e-300), 0.1 * size), 0.0)


def fit_piece(model, pts, sign, sigma, bounds, min_points, base=None, iterations=5, step=1e-7):
    """Bounded robust fit of scanned ``pts (n, 2)`` around the nominal ``model``.

    Parameters
    ----------
    model : CurveModel
        The piece's nominal.
    pts : (n, 2) float
        Scanned points of the piece, section ``(x, z)``.
    sign : float
        +1 or -1: the model's residual times ``sign`` is + outside the material.
    sigma : float
        Noise sigma, mm (Tukey width ``4.685 sigma``; + residuals beyond 2 sigma get no weight).
    bounds : (P,) float
        :func:`piece_bounds`.
    min_points : int
        Fewer points with weight: the nominal is kept as it is.
    base : (n,) float, optional
        The nominal model's own signed offset from the CAD section at each point's foot: the
        fit moves the model for what differs from the CAD section, not for what the family
        cannot describe of it (a free-form blend fitted by a sixth-order polynomial).

    Returns
    -------
    fitted : CurveModel
    delta : (P,) float
        Parameter change from the nominal.
    """
    raw = model.residuals(pts)
    r0 = sign * raw - (0.0 if base is None else base)
    J, names = _jacobian(model, pts, raw, step)
    J *= sign
    delta = np.zeros(len(names))
    k = _TUKEY_K * sigma
    # First weights around the lower quartile of the residuals (+ 0.674 sigma, its offset on pure
    # noise), not around the nominal: a piece whose whole surface lies outside it (form error
    # outward) would otherwise have every point beyond the one-sided cut and never move, while
    # burrs covering up to three quarters of a piece still stay out of the start.
    shift = np.percentile(r0, 25) + 0.674 * sigma
    for it in range(iterations):
        r = r0 + J @ delta
        if it == 0:
            u = np.clip(np.abs(r - shift) / k, 0.0, 1.0)
            w = (1.0 - u * u) ** 2
        else:
            u = np.clip(np.abs(r) / k, 0.0, 1.0)
            w = (1.0 - u * u) ** 2 * (r < 2.0 * sigma)
        if np.count_nonzero(w) < min_points:
            break
        sw = np.sqrt(w)
        new = lsq_linear(J * sw[:, None], -r0 * sw, bounds=(-bounds, bounds + 1e-300),
                         method="bvls").x
        if np.allclose(new, delta, rtol=0.0, atol=1e-12):
            delta = new
            break
        delta = new
    return _backtrack(model, names, delta, pts, sign, r0, sigma)


def _backtrack(model, names, delta, pts, sign, r0, sigma):
    """The fitted model at ``delta`` (halved until its true residuals fit the points no worse
    than the nominal's), and the step taken.

    The bounded step is solved on the model linearised about the nominal; where the family's
    parameters are strongly coupled (a superellipse with a semi-axis near 0, a polynomial's
    shift against its coefficients) the linear model is wrong by far more than the bounds:
    idler_riser's blends took steps that each parameter's bound allowed but that moved the
    curve 0.1-0.5 mm off the CAD section, and 18 design points stood out by 5-20 sigma.
    """
    p0 = model.params
    offset = r0 - sign * model.residuals(pts)     # the base (nominal's offset from the CAD)

    def cost(m):
        r = sign * m.residuals(pts) + offset
        u = np.clip(np.abs(r) / (_TUKEY_K * sigma), 0.0, 1.0)
        return float(np.sum(1.0 - (1.0 - u * u) ** 3))   # Tukey's rho, up to a constant

    c0 = cost(model)
    for _ in range(_BACKTRACK_STEPS):
        if not np.any(delta):
            break
        q = {n: float(p0[n]) + float(d) for n, d in zip(names, delta)}
        try:
            fitted = type(model).from_params(**q)
        except DataError:      # the bounded step left the family's domain: a shorter one
            fitted = None
        if fitted is not None and cost(fitted) <= c0:
            return fitted, delta
        delta = 0.5 * delta
    return model, np.zeros(len(names))


class _Families:
    """Per-patch model family: selected once on the first piece of a patch, reused after."""

    def __init__(self, sigma, max_rms, candidates=None):
        self.sigma, self.max_rms, self.candidates = sigma, max_rms, candidates
        self.first = {}
        self.chosen = {}
        self.runs = {}
        self.n_selections = 0

    def _select(self, pts):
        self.n_selections += 1
        # the engine's gates: the slow closed curves only where the cheaper ones came close
        sel = select_model(pts, candidates=self.candidates, noise=self.sigma, quick=True,
                           gates=AUTO_GATES)
        return sel.model, sel.accepted

    def nominal(self, patch, pts):
        """The nominal model of a piece of ``patch`` with section points ``pts (n, 2)``: the
        first of the patch's families so far that describes it, else a new selection; and
        whether it describes the piece (RMS within ``max_rms``)."""
        best, best_rms = None, np.inf
        for name in self.chosen.get(patch, ()):
            m = _models.get_model(name).from_estimate(pts)
            if not m:
                continue
            rms = float(np.sqrt(np.mean(m.residuals(pts) ** 2)))
            if rms <= self.max_rms:
                return m, True
            if rms < best_rms:
                best, best_rms = m, rms
        runs = self.runs.get(patch, 0)
        if best is not None and runs >= _MAX_SELECTIONS:
            return best, False   # a patch no family describes everywhere: no new run
        self.runs[patch] = runs + 1
        m, accepted = self._select(pts)
        if m is not None:
            self.first.setdefault(patch, m.name)
            # an adequate family is the patch's; a fallback (none adequate: the lowest BIC) is
            # kept for reuse only once the patch has used up its selections
            names = self.chosen.setdefault(patch, [])
            if (accepted or runs + 1 >= _MAX_SELECTIONS) and m.name not in names:
                names.append(m.name)
            return m, bool(np.sqrt(np.mean(m.residuals(pts) ** 2)) <= self.max_rms)
        return None, False


def section_nominal(scan_points, reference, transform, closest, matched, sigma, rmse,
                    settings=DEFAULT, families=None):
    """Deviation of every scan point from its profile's fitted CAD section.

    Parameters
    ----------
    scan_points : ScanPoints
        Height map or profile scan (profiles at constant scan y); a cloud's profile bins are
        cut at their median y.
    reference : MeshReference
    transform : (4, 4) float
        Registration (scan -> reference).
    closest : Closest
        The reference's answer for the registered scan points (patch and sign of each point).
    matched : (K,) bool
    sigma, rmse : float
        Noise sigma and registration RMSE, mm.
    settings : Settings
        ``section_form_tol``, ``section_rmse_factor`` (the bounds), ``section_min_points``.
    families : sequence of str, optional
        Candidate families of the per-patch selection (default: the registry's ORDER).

    Returns
    -------
    SectionNominal
    """
    sp = scan_points
    timings = {}
    t0 = time.process_time()
    pieces = _cut(sp, reference, transform, settings)
    timings["cut"] = time.process_time() - t0
    tol = settings.section_form_tol + settings.section_rmse_factor * rmse
    fam = _Families(sigma, settings.section_family_rms * tol, families)
    out = _Measured(len(sp))
    t_sel = t_fit = 0.0
    for idx, cand in _groups(sp.row, closest.patch, matched, pieces, reference.n_patches):
        xz = sp.points[idx][:, [0, 2]]
        ta = time.process_time()
        noms = _nominals(cand, pieces, fam, xz, settings.max_distance)
        tb = time.process_time()
        t_sel += tb - ta
        if noms:
            _fit_group(noms, idx, xz, closest.signed, sigma, tol, settings, out)
        t_fit += time.process_time() - tb
    tb = time.process_time()
    _past_ends(out, pieces, sp, closest.signed, settings.max_distance, tol)
    t_fit += time.process_time() - tb
    # The section curve is part of the surface, so a point's distance to it in the laser plane is
    # at least its 3D distance; far more means its surface is seen edge-on in this plane (a wall
    # facing along the scan) and the section says nothing about it. Those points, the matched
    # points whose section has no piece of their patch, and those of pieces no family describes
    # (a free-form blend) are measured as --nominal surface does: to the reference surface, with
    # its bounded offset and slope per (profile, patch).
    edge_on = np.abs(out.deviation) > closest.distance + 2.0 * tol
    out.piece[edge_on] = -1
    fallback = matched & (out.piece < 0)
    seg, n_seg = segment_ids(sp.row, closest.patch)
    corr, _, _ = fit_segments(closest.signed, sp.points[:, 0], seg, n_seg, fallback, sigma,
                              settings)
    out.deviation[fallback] = (closest.signed - corr)[fallback]
    timings["select"], timings["fit"] = t_sel, t_fit
    return SectionNominal(out.deviation, out.piece, dict(fam.first), len(pieces), out.n_fitted,
                          fam.n_selections, int(fallback.sum()), timings)


class _Measured:
    """What the piece fits have measured so far, per point and per fitted piece."""

    def __init__(self, n):
        self.deviation = np.full(n, np.nan)
        self.piece = np.full(n, -1, np.int64)
        self.at_end = np.zeros(n, bool)
        self.done = {}   # piece -> (centre, section points, cos, sign, model error, fitted model)
        self.n_fitted = 0


def _cut(sp, reference, transform, settings):
    """The pieces of every profile's section (:func:`_pieces`), profiles cut at their mean y."""
    rows, inv = np.unique(sp.row, return_inverse=True)
    y = np.bincount(inv, sp.points[:, 1]) / np.bincount(inv)
    # the window holds the whole profile and what lies within max_distance of it
    half = float(np.max(np.abs(sp.points[:, [0, 2]]))) + 2.0 * settings.max_distance + 1.0
    sections = cut_sections(reference.mesh, section_frames_of(transform, y), half_width=half,
                            split=False)
    return _pieces(sections, rows, reference, max(sp.pitch_x, 0.02))


def _groups(row, patch, matched, pieces, n_patches):
    """``(point indices, candidate pieces)`` of every (profile, reference patch) with points."""
    key_pt = row.astype(np.int64) * (n_patches + 1) + patch
    order = np.flatnonzero(matched & (patch >= 0))
    order = order[np.argsort(key_pt[order], kind="stable")]
    keys, starts = np.unique(key_pt[order], return_index=True)
    ends = np.r_[starts[1:], len(order)]
    by_key = {}
    for i, (r, p, *_) in enumerate(pieces):
        by_key.setdefault(r * (n_patches + 1) + p, []).append(i)
    for key, a, b in zip(keys.tolist(), starts.tolist(), ends.tolist()):
        cand = by_key.get(key)
        if cand:
            yield order[a:b], cand


def _nominals(cand, pieces, fam, xz, reach):
    """``[(piece, centre, centred section points, outward, cos, nominal model, describes it)]`` of
    the candidate pieces within ``reach`` of the points ``xz``."""
    if len(cand) > 1:
        tree = cKDTree(xz)
        cand = [i for i in cand if np.isfinite(
            tree.query(pieces[i][2], distance_upper_bound=reach)[0]).any()]
    noms = []
    for i in cand:
        _, patch, npts, outward, cos = pieces[i]
        # piece-centred coordinates: the parameter bounds then mean the same for a piece at the
        # origin and one 100 mm away (a line's angle turns it about the origin)
        centre = npts.mean(axis=0)
        model, ok = fam.nominal(patch, npts - centre)
        if model is not None:
            noms.append((i, centre, npts - centre, outward, cos, model, ok))
    return noms


def _fit_group(noms, idx, xz, signed3d, sigma, tol, settings, out):
    """Fit the pieces of one (profile, patch) to its points ``idx`` and measure them."""
    which = np.zeros(len(idx), np.int64)
    if len(noms) > 1:
        # the plane crosses the patch more than once (or a loop starts inside it): each point
        # belongs to the piece it lies closest to, ends included
        d = [np.abs(_piece_deviation(m, q, o, cs, xz - c, signed3d[idx], sigma, tol, settings,
                                     fit=False)[0]) for _, c, q, o, cs, m, _ in noms]
        which = np.argmin(np.stack(d), axis=0)
    for j, (i, centre, npts, outward, cos, model, ok) in enumerate(noms):
        sel = which == j
        if not sel.any() or not ok:     # no family describes the piece: the surface nominal
            continue
        k = idx[sel]
        dev, at_end, fit_model, sign, err, fitted = _piece_deviation(
            model, npts, outward, cos, xz[sel] - centre, signed3d[k], sigma, tol, settings)
        out.n_fitted += int(fitted)
        out.deviation[k], out.at_end[k], out.piece[k] = dev, at_end, i
        out.done[i] = (centre, npts, cos, sign, err, fit_model)


def _orientation(model, npts, outward):
    """+1 or -1: the model's residual times it is + outside the material (the face normal)."""
    mid = npts[len(npts) // 2]
    probe = model.residuals(np.vstack((mid, mid + 1e-3 * outward)))
    return 1.0 if probe[1] >= probe[0] else -1.0


def _measure(model, sign, npts, cos, err, xz, signed3d, slack):
    """Signed distance of ``xz (n, 2)`` to one piece (``npts`` on ``model``), along the face
    normal, and which points lie at or past the piece's ends (their foot nearest an end point:
    the next piece may explain them better, and a curve's model is least sure at its ends).

    ``err (len(npts),)`` is the nominal model's own signed offset from the CAD section at each
    section point (tessellation, a family that describes the section to a few microns): it is
    taken off, so that the fitted model carries the bounded correction and the CAD section stays
    the nominal. A point more than ``slack`` mm past an end (within it the piece runs on: form
    error lengthens faces too) is measured as the reference surface's signed distance ``signed3d``
    less the fit's move of that end: past a corner the section has no normal of its own.
    """
    r_fit = model.residuals(xz)
    along = model.project(npts)
    foot = model.project(xz)
    _, near = cKDTree(along).query(foot)
    dev = (sign * r_fit - err[near]) * cos[near]
    # a face the plane cuts at a grazing angle (a wall facing along the scan): its section says
    # little about the distance along its normal - measured to the reference surface
    grazing = cos[near] < _MIN_COS
    dev[grazing] = signed3d[grazing]
    step = np.linalg.norm(along[1] - along[0]) if len(along) > 1 else 0.0
    at_end = (near == 0) | (near == len(along) - 1)
    past = at_end & (np.linalg.norm(foot - along[near], axis=1) > max(step, slack))
    if past.any():
        e = near[past]
        # the nominal's points lie this far outside the fitted curve: minus the fit's outward move
        lag = sign * model.residuals(npts[e]) - err[e]
        dev[past] = signed3d[past] + lag * cos[e]
    return dev, at_end


def _piece_deviation(model, npts, outward, cos, xz, signed3d, sigma, tol, settings, fit=True):
    """Bounded fit of one piece (none when not ``fit`` or too few points) and the deviation of
    ``xz (n, 2)`` from it: ``(deviation, at_end, fitted model, sign, err, fitted?)``."""
    sign = _orientation(model, npts, outward)
    err = sign * model.residuals(npts)
    fitted = fit and len(xz) >= settings.section_min_points
    if fitted:
        bounds = piece_bounds(model, npts, tol)
        _, near = cKDTree(model.project(npts)).query(model.project(xz))
        model, _ = fit_piece(model, xz, sign, sigma, bounds, settings.section_min_points,
                             base=err[near])
    dev, at_end = _measure(model, sign, npts, cos, err, xz, signed3d, tol)
    return dev, at_end, model, sign, err, fitted


def _past_ends(out, pieces, sp, signed3d, reach, slack):
    """Points at their own piece's ends measured against the other fitted pieces of their
    section too, where their foot falls inside that piece: where a face ends, the next face
    (moved by its own fit) takes over, so a casting's form error at an edge is not a distance to
    the first face's nominal corner. (A point whose foot falls past the other piece's end as well
    - a bead standing out of a convex edge - keeps its own measure.)"""
    by_row = {}
    for i, entry in out.done.items():
        by_row.setdefault(pieces[i][0], []).append((i, entry))
    ends = np.flatnonzero(out.at_end)
    ends = ends[np.argsort(sp.row[ends], kind="stable")]
    rows, starts = np.unique(sp.row[ends], return_index=True)
    for r, k in zip(rows.tolist(), np.split(ends, starts[1:])):
        xz_all = sp.points[k][:, [0, 2]]
        for i, (centre, npts, cos, sign, err, model) in by_row.get(r, ()):
            lo, hi = npts.min(0) + centre - reach, npts.max(0) + centre + reach
            near = (out.piece[k] != i) & np.all((xz_all >= lo) & (xz_all <= hi), axis=1)
            if not near.any():
                continue
            kk = k[near]
            d, at_end = _measure(model, sign, npts, cos, err, xz_all[near] - centre,
                                 signed3d[kk], slack)
            better = ~at_end & (np.abs(d) < np.abs(out.deviation[kk]))
            out.deviation[kk[better]] = d[better]
