"""Per-contact tool poses that clear the part: the planner's answer to a gouge (issue 15 req. 3).

A burr on a real part meets features a single placement cannot fit: the roll pass that puts the
end face on the wall of a pocket is a flat disc against a concave wall with the spindle across
the pocket; a flank cutter along a long straight edge has its 22 mm holder inside the face it
runs along. Trimming the contacts where that happens (what ``deburr-lab inspect`` did before)
keeps the gouge out but leaves the burr there. :func:`choose_poses` instead tries, contact by
contact, a short list of poses (:func:`candidates`) and keeps the first that clears the part:

1. the requested placement (``Cutter.placement``), then the same with the spindle on the other
   side (``BurrSpan.direction`` reversed: flank and across axes follow its sense);
2. flank only: the axis tilted from the travel toward the contact normal by ``FLANK_TILTS_DEG``
   (a lead or lag: the spindle rises away from the face so that the holder clears it; the
   contact then sits at the flutes' tip corner, ``BurrSpan.tilt_deg``);
3. the other placements (end face, across, flank), both senses; across also with its leads and
   approach along the tool axis (``BurrSpan.lead="axis"``; opt-in, ``axis_lead=True``): in a
   pocket the contact normal of the wall points at the island or the wall opposite, the axis
   out of the pocket.

"Clears" is the check of the whole tool (:func:`deburr_lab.robot.collision.check_path`: cutter,
shank, holder) at the pose of the pass on the nominal (the deepest), each contact alone: cutter
and holder no deeper than ``tol``. Consecutive contacts with the same pose become one
:class:`~deburr_lab.robot.path.BurrSpan` (its ``placement``, direction sense and tilt set), runs
shorter than ``MIN_RUN`` contacts and contacts no pose clears are left out, and the report says
per burr how many contacts each pose took and how many were left out (:class:`PoseReport`).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from deburr_lab.robot.build import build_toolpath, place_span, span_tcp
from deburr_lab.robot.collision import check_path
from deburr_lab.robot.modifiers import resample_span
from deburr_lab.robot.path import RobotPath
from deburr_lab.robot.tool import PLACEMENTS

__all__ = ["PoseChoice", "PoseReport", "candidates", "choose_poses", "FLANK_TILTS_DEG", "MIN_RUN"]

#: Lead/lag tilts of a flank cutter's axis toward the normal, deg. The holder (radius R = 11 mm
#: at L = 30 mm up the axis, cutter radius r = 3) clears a plane the flank runs on when
#: ``r + L sin(b) >= R cos(b)``: b >= 15 deg; 20 deg leaves ~3 mm, 35 deg is for a face that
#: rises ahead.
FLANK_TILTS_DEG = (20.0, 35.0)
#: Shortest run of contacts kept with one pose (a shorter one is a lead-in, a cut of under a
#: millimetre at the default 0.25 mm step, and a lead-out: left out, and reported).
MIN_RUN = 4
# The pose check of single contacts: no interpolation between them (each row is its own pose).
_NO_INTERPOLATION = 1e9
# Ray spacing of that screening, mm (the path's own check uses 0.1 mm round and 0.5 mm along):
# between rays 0.2 mm apart round a 3 mm cutter a smooth contact hides <= 0.2**2 / 24 = 1.7 um.
_SCREEN = {"resolution": 0.2, "resolution_along": 1.0, "holder_resolution": 2.0}
# Every this many contacts the screening also checks where a run's lead and approach would be.
_LEAD_STRIDE = 4


@dataclass(frozen=True)
class PoseChoice:
    """One candidate pose: placement, sense of the direction (+1 as given), flank tilt (deg),
    and the way its leads and approach go (``BurrSpan.lead``)."""

    placement: str
    sense: int = 1
    tilt_deg: float = 0.0
    lead: str = "normal"

    @property
    def label(self):
        side = "+" if self.sense > 0 else "-"
        return (f"{self.placement}{side}" + (f" tilt {self.tilt_deg:g}" if self.tilt_deg else "")
                + (" axis lead" if self.lead == "axis" else ""))


@dataclass(frozen=True)
class PoseReport:
    """Per burr: contacts planned, how many each pose took, how many no pose cleared.

    ``burrs`` maps ``burr_id`` to ``{"contacts": n, "poses": {label: n}, "left_out": n,
    "left_out_short_runs": n, "left_out_blocks": n}``: contacts no pose clears, contacts in
    runs too short to cut, contacts of runs whose leads or approach enter the part (roll
    orientations of a burr add up).
    """

    burrs: dict = field(default_factory=dict)

    def to_dict(self):
        return {str(k): v for k, v in sorted(self.burrs.items())}

    @property
    def left_out(self):
        return int(sum(v["left_out"] + v["left_out_short_runs"] + v["left_out_blocks"]
                       for v in self.burrs.values()))


def candidates(placement, axis_lead=False):
    """The poses tried at each contact, in order (see the module docstring).

    ``axis_lead`` adds the across poses led in along the tool axis. It is off by default: on
    ``test_inspect_toolpath``'s 60-profile featuretype case it let a run whose approach move
    gouged the part by 2.18 mm through the path's check (robot4, not yet understood).

    >>> [c.label for c in candidates("end")]
    ['end+', 'across+', 'across-', 'flank+', 'flank-', 'flank+ tilt 20', 'flank- tilt 20', 'flank+ tilt 35', 'flank- tilt 35']
    >>> [c.label for c in candidates("end", axis_lead=True)][:5]
    ['end+', 'across+', 'across-', 'across+ axis lead', 'across- axis lead']
    >>> [c.label for c in candidates("flank")][:6]
    ['flank+', 'flank-', 'flank+ tilt 20', 'flank- tilt 20', 'flank+ tilt 35', 'flank- tilt 35']
    """
    flank = [PoseChoice("flank", 1), PoseChoice("flank", -1)]
    flank += [PoseChoice("flank", s, t) for t in FLANK_TILTS_DEG for s in (1, -1)]
    across = [PoseChoice("across", 1), PoseChoice("across", -1)]
    if axis_lead:
        across += [PoseChoice("across", 1, lead="axis"), PoseChoice("across", -1, lead="axis")]
    groups = {"end": [PoseChoice("end", 1)], "across": across,
              "flank": flank}
    order = [placement] + [p for p in ("end", "across", "flank") if p != placement]
    assert set(order) == set(PLACEMENTS)
    return [c for p in order for c in groups[p]]


def _posed(span, choice):
    d = span.direction if choice.sense > 0 else -span.direction
    return replace(span, direction=d, placement=choice.placement, tilt_deg=choice.tilt_deg,
                   lead=choice.lead)


def _depths(span, cutter, solid, tol, opts=None):
    """Cutter and holder depth (mm) at each contact's pose on the nominal, each pose alone; with
    ``opts``, also where a run starting or ending there would put its lead arc's far end and its
    approach point (``lead_radius`` back along the travel, either way, and up the placement
    normal; ``clearance`` further up), checked at every ``_LEAD_STRIDE``-th contact and held
    over its neighbours."""
    axis, placed = place_span(span, cutter, None)
    tcp = span_tcp(span, cutter, span.contact, placed, axis)
    n = len(span)
    pos, ax = [tcp], [axis]
    if opts is not None:
        k = np.arange(0, n, _LEAD_STRIDE)
        off = (axis if span.lead == "axis" else placed)[k]
        travel = span.direction[k] - np.sum(span.direction[k] * off, axis=1,
                                            keepdims=True) * off
        travel /= np.maximum(np.linalg.norm(travel, axis=1, keepdims=True), 1e-12)
        r, c = opts.lead_radius, opts.clearance
        for sign in (1.0, -1.0):
            lead = tcp[k] + r * (off + sign * travel)
            pos += [lead, lead + c * off]
            ax += [axis[k], axis[k]]
    pos, ax = np.vstack(pos), np.vstack(ax)
    m = len(pos)
    path = RobotPath(position=pos, axis=ax, normal=ax, feed=np.ones(m),
                     burr_id=np.zeros(m, np.int64), pass_no=np.ones(m, np.int64),
                     kind=np.full(m, "cut"))
    rep = check_path(path, solid, cutter.with_placement(span.placement), gouge_tol=tol,
                     dense_step=_NO_INTERPOLATION, dense_angle_deg=_NO_INTERPOLATION,
                     **_SCREEN)
    pen, hpen = rep.penetration[:n].copy(), rep.holder_penetration[:n].copy()
    if opts is not None:
        lp = rep.penetration[n:].reshape(4, -1).max(axis=0)
        lh = rep.holder_penetration[n:].reshape(4, -1).max(axis=0)
        owner = np.minimum(np.arange(n) // _LEAD_STRIDE, len(k) - 1)
        for shift in (-1, 0, 1):
            o = np.clip(owner + shift, 0, len(k) - 1)
            pen, hpen = np.maximum(pen, lp[o]), np.maximum(hpen, lh[o])
    return pen, hpen


def _block_clears(span, cutter, opts, solid, tol):
    """The run's own block - approach, lead-in, every depth pass, lead-out, retract and the
    links between its passes, as the path builds it - keeps the cutter and the holder within
    ``tol`` of the part."""
    path = build_toolpath([span], cutter, replace(opts, order=False))
    rep = check_path(path, solid, cutter, gouge_tol=tol, **_SCREEN)
    return bool(rep.ok and rep.holder_clear)


def choose_poses(spans, solid, cutter, opts, tol, margin=0.5, blocks=False, axis_lead=False):
    """Line spans cut into runs of contacts, each run with the first pose that clears the part.

    Parameters
    ----------
    spans : list of BurrSpan
        One roll orientation each (``roll_deg == 0``); ``kind="area"`` spans pass unchanged.
    solid : trimesh.Trimesh
        The part (watertight).
    cutter : Cutter
    opts : PathOptions
        The path's options: the spans are resampled to its ``step`` first, so that the poses
        checked are the path's, and each run's block (leads, passes, approach and retract) is
        built with them and checked whole when ``blocks``; such a run whose block enters the
        part is left out (off by default: the caller's check of the whole path trims them).
    tol : float
        Gouge tolerance, mm; a pose clears when the cutter and the holder are within
        ``margin * tol`` (the path's smoothing and depth passes move it a little).
    axis_lead : bool
        Also try the across poses led in along the tool axis (:func:`candidates`).

    Returns
    -------
    spans : list of BurrSpan
    report : PoseReport
    """
    cands = candidates(cutter.placement, axis_lead)
    out, burrs = [], {}
    for sp in spans:
        if sp.kind != "line":
            out.append(sp)
            continue
        sp = resample_span(sp, opts.step)
        choice = np.full(len(sp), -1)
        for k, cand in enumerate(cands):
            todo = np.flatnonzero(choice < 0)
            if not len(todo):
                break
            trial = _posed(sp, cand)
            pen, hpen = _depths(trial, cutter, solid, tol, opts)
            ok = (pen <= margin * tol) & (hpen <= margin * tol)
            choice[todo[ok[todo]]] = k
        rec = burrs.setdefault(sp.burr_id, {"contacts": 0, "poses": {}, "left_out": 0,
                                            "left_out_short_runs": 0, "left_out_blocks": 0})
        rec["contacts"] += len(sp)
        rec["left_out"] += int(np.sum(choice < 0))
        edges = np.flatnonzero(np.diff(choice)) + 1
        for i0, i1 in zip(np.concatenate([[0], edges]), np.concatenate([edges, [len(sp)]])):
            k = int(choice[i0])
            if k < 0:
                continue
            if i1 - i0 < MIN_RUN:
                rec["left_out_short_runs"] += int(i1 - i0)
                continue
            run = _posed(sp.slice(i0, i1), cands[k])
            if blocks and not _block_clears(run, cutter, opts, solid, tol):
                rec["left_out_blocks"] += int(i1 - i0)
                continue
            label = cands[k].label
            rec["poses"][label] = rec["poses"].get(label, 0) + int(i1 - i0)
            out.append(run)
    return out, PoseReport(burrs)
