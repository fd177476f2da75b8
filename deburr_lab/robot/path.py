"""A 3D tool path as plain arrays, its CSV (issue 15, requirement 1) and the burrs it is built from.

One row per robot target, in the part's reference frame, mm:

==========  ===================================================================================
column      meaning
==========  ===================================================================================
x, y, z     tool centre point (TCP: centre of the end face)
i, j, k     unit tool axis, from the tool tip into the spindle
nx, ny, nz  unit contact normal (the nominal surface's outward normal at the contact)
feed_mm_s   speed of the move that ends at this row, mm/s
burr_id     the burr the row belongs to; -1 for link moves between burrs
pass        depth pass over the burr, 1 = first (highest); 0 on link moves
s_mm        arc length of the TCP along the whole path
kind        approach, lead_in, cut, lead_out, retract or link
==========  ===================================================================================

A row's ``kind`` says what the target is: ``approach`` the clearance point above a burr's entry,
``lead_in`` the points of the arc down onto the burr, ``cut`` the poses on the burr,
``lead_out`` the arc off it, ``retract`` the clearance point above the exit, ``link`` the
waypoints between two burrs (or two passes of one burr).

:class:`BurrSpan` is what the builder (:func:`deburr_lab.robot.build.build_toolpath`) takes: per
burr, ordered contact points on the nominal surface, the normals there, the local direction of
the edge or section path, and the burr's height and cross-section area at each contact.

Examples
--------
>>> import numpy as np
>>> path = RobotPath(position=[[0, 0, 5.0], [1, 0, 5.0]], axis=[[0, 0, 1.0]] * 2,
...                  normal=[[0, 0, 1.0]] * 2, feed=[10.0, 10.0], burr_id=[0, 0], pass_no=[1, 1],
...                  kind=["cut", "cut"])
>>> path.s.tolist(), path.n_cut
([0.0, 1.0], 2)
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from deburr_lab.errors import DataError
from deburr_lab.io.atomic import write_atomic

__all__ = ["COLUMNS", "KINDS", "UNIT_TOL", "RobotPath", "BurrSpan", "read_toolpath_csv",
           "arclength"]

#: The CSV columns, exactly as issue 15 requirement 1 names them, in this order.
COLUMNS = ("x", "y", "z", "i", "j", "k", "nx", "ny", "nz", "feed_mm_s", "burr_id", "pass", "s_mm",
           "kind")
#: Row kinds, in the order they occur around one burr (links between burrs last).
KINDS = ("approach", "lead_in", "cut", "lead_out", "retract", "link")

# Allowed |norm - 1| of the axes and normals in a CSV: the writer keeps 9 decimals (1e-9); a
# hand-made file with 5 decimals is off by up to ~1e-5. A larger error is a broken file, not
# round-off.
UNIT_TOL = 1e-4
# s_mm may step back by this much (the writer's 6 decimals round each value by 5e-7 mm).
_S_TOL = 1e-5

_FLOAT_FORMATS = ("%.6f",) * 3 + ("%.9f",) * 6 + ("%.6f",)


def arclength(points):
    """Cumulative distance along ``points`` (N, 3): (N,) float starting at 0."""
    p = np.asarray(points, dtype=float)
    if len(p) == 0:
        return np.zeros(0)
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])


def _array(values, shape_tail, dtype, name):
    a = np.array(values, dtype=dtype)
    if a.ndim != 1 + len(shape_tail) or a.shape[1:] != shape_tail:
        want = "(N" + "".join(f", {n}" for n in shape_tail) + ")"
        raise DataError(None, f"{name} must be {want}, got shape {a.shape}")
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class RobotPath:
    """A robot tool path: one row per target (see the module docstring for the columns).

    Parameters
    ----------
    position, axis, normal : (N, 3) float
        TCP (mm), unit tool axis (tip -> spindle), unit contact normal.
    feed : (N,) float
        mm/s of the move ending at each row.
    burr_id, pass_no : (N,) int
    kind : (N,) str
        One of :data:`KINDS`.
    s : (N,) float, optional
        TCP arc length (default: computed from ``position``).
    meta : dict
        What built the path (cutter, options); not written to the CSV.
    """

    position: np.ndarray
    axis: np.ndarray
    normal: np.ndarray
    feed: np.ndarray
    burr_id: np.ndarray
    pass_no: np.ndarray
    kind: np.ndarray
    s: np.ndarray = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        pos = _array(self.position, (3,), float, "position")
        n = len(pos)
        arrays = {"position": pos, "axis": _array(self.axis, (3,), float, "axis"),
                  "normal": _array(self.normal, (3,), float, "normal"),
                  "feed": _array(self.feed, (), float, "feed"),
                  "burr_id": _array(self.burr_id, (), np.int64, "burr_id"),
                  "pass_no": _array(self.pass_no, (), np.int64, "pass_no"),
                  "kind": _array(self.kind, (), "<U8", "kind")}
        s = arclength(pos) if self.s is None else self.s
        arrays["s"] = _array(s, (), float, "s")
        for name, a in arrays.items():
            if len(a) != n:
                raise DataError(None, f"{name} has {len(a)} rows, position has {n}")
            object.__setattr__(self, name, a)

    def __len__(self):
        return int(len(self.position))

    @property
    def is_cut(self):
        """(N,) bool: rows of kind ``cut``."""
        return self.kind == "cut"

    @property
    def n_cut(self):
        return int(self.is_cut.sum())

    def __repr__(self):
        kinds = ", ".join(f"{k}={int(np.sum(self.kind == k))}" for k in KINDS if np.any(self.kind == k))
        burrs = np.unique(self.burr_id[self.burr_id >= 0])
        length = float(self.s[-1]) if len(self) else 0.0
        return (f"RobotPath(rows={len(self)}, {kinds or 'empty'}, burrs={len(burrs)}, "
                f"length={length:.1f} mm)")

    def validate(self, path=None):
        """Raise :class:`DataError` (naming ``path``) unless the path can drive a robot.

        Checked: finite values, unit axes and normals (within :data:`UNIT_TOL`), known kinds,
        feed > 0, non-decreasing ``s``, at least one ``cut`` row. Returns ``self``.
        """
        if len(self) == 0:
            raise DataError(path, "the tool path has no rows")
        for name, values, columns in (("position", self.position, "x,y,z"),
                                      ("axis", self.axis, "i,j,k"),
                                      ("normal", self.normal, "nx,ny,nz"),
                                      ("feed", self.feed[:, None], "feed_mm_s"),
                                      ("s", self.s[:, None], "s_mm")):
            bad = ~np.isfinite(values).all(axis=1)
            if bad.any():
                raise DataError(path, f"row {_row(bad)}: NaN or inf in {columns}")
        for values, columns in ((self.axis, "tool axis i,j,k"), (self.normal, "normal nx,ny,nz")):
            norm = np.linalg.norm(values, axis=1)
            bad = np.abs(norm - 1.0) > UNIT_TOL
            if bad.any():
                k = int(np.flatnonzero(bad)[0])
                raise DataError(path, f"row {k + 1}: {columns} is not a unit vector "
                                      f"(length {norm[k]:.6g})")
        bad = ~np.isin(self.kind, KINDS)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise DataError(path, f"row {k + 1}: unknown kind {str(self.kind[k])!r} "
                                  f"(use {', '.join(KINDS)})")
        bad = ~(self.feed > 0)
        if bad.any():
            raise DataError(path, f"row {_row(bad)}: feed_mm_s must be > 0")
        back = np.diff(self.s) < -_S_TOL
        if back.any():
            raise DataError(path, f"row {_row(back) + 1}: s_mm decreases (it is the arc length)")
        if not self.is_cut.any():
            raise DataError(path, "the tool path has no cut rows (kind 'cut'): nothing to deburr")
        return self

    def unit(self):
        """The same path with axes and normals renormalised (after reading rounded values)."""
        return self.replace(axis=self.axis / np.linalg.norm(self.axis, axis=1, keepdims=True),
                            normal=self.normal / np.linalg.norm(self.normal, axis=1, keepdims=True))

    def replace(self, **changes):
        """A copy with some fields replaced (``s`` is recomputed when ``position`` changes)."""
        fields = {name: getattr(self, name) for name in ("position", "axis", "normal", "feed",
                                                         "burr_id", "pass_no", "kind", "s", "meta")}
        if "position" in changes and "s" not in changes:
            changes["s"] = None
        fields.update(changes)
        return RobotPath(**fields)

    def table(self):
        """The CSV body as text lines (no header), in :data:`COLUMNS` order, fixed decimals."""
        floats = np.column_stack([self.position, self.axis, self.normal, self.feed]) + 0.0
        s = self.s + 0.0
        fmt = ",".join(_FLOAT_FORMATS)
        return [f"{fmt % tuple(row)},{int(b)},{int(p)},{si:.6f},{kind}"
                for row, b, p, si, kind in zip(floats.tolist(), self.burr_id.tolist(),
                                               self.pass_no.tolist(), s.tolist(),
                                               self.kind.tolist())]

    def to_csv(self, path):
        """Write the CSV atomically (same path -> same bytes); returns the path."""
        self.validate()
        text = ",".join(COLUMNS) + "\n" + "\n".join(self.table()) + "\n"
        return write_atomic(Path(path), text.encode("ascii"))

    def to_dict(self):
        return {"n_rows": len(self), "n_cut": self.n_cut,
                "kinds": {k: int(np.sum(self.kind == k)) for k in KINDS},
                "burrs": np.unique(self.burr_id[self.burr_id >= 0]).tolist(),
                "length_mm": float(self.s[-1]) if len(self) else 0.0, "meta": dict(self.meta)}


def _row(mask):
    """1-based number of the first True row."""
    return int(np.flatnonzero(mask)[0]) + 1


def read_toolpath_csv(path):
    """Read and validate a tool-path CSV written by :meth:`RobotPath.to_csv` (or by hand).

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    RobotPath
        Axes and normals renormalised to unit length.

    Raises
    ------
    DataError
        Naming the file, and the line and column where that applies: empty file, a header that
        is not exactly :data:`COLUMNS`, a row with the wrong number of cells, a cell that is not a
        number (or an integer for ``burr_id`` and ``pass``), NaN or inf, an axis or normal that
        is not a unit vector, an unknown kind, no cut rows.
    """
    path = Path(path)
    if path.is_dir():
        raise DataError(path, "is a directory, not a tool-path CSV")
    try:
        text = path.read_bytes().decode("ascii")
    except UnicodeDecodeError:
        raise DataError(path, "not a text CSV (non-ASCII bytes)") from None
    lines = text.splitlines()
    if not lines or not lines[0].strip():
        raise DataError(path, "empty file (expected the header " + ",".join(COLUMNS) + ")")
    header = [h.strip() for h in lines[0].split(",")]
    if tuple(header) != COLUMNS:
        raise DataError(path, f"line 1: header must be exactly {','.join(COLUMNS)}, got "
                              f"{lines[0].strip()[:120]!r}")
    rows = [(no, line) for no, line in enumerate(lines[1:], start=2) if line.strip()]
    if not rows:
        raise DataError(path, "header only, no rows")
    n = len(rows)
    floats = np.empty((n, 10))
    ints = np.empty((n, 2), dtype=np.int64)
    s = np.empty(n)
    kinds = []
    for r, (no, line) in enumerate(rows):
        cells = [c.strip() for c in line.split(",")]
        if len(cells) != len(COLUMNS):
            raise DataError(path, f"line {no}: {len(cells)} cells, expected {len(COLUMNS)}")
        for c in range(10):
            floats[r, c] = _number(path, no, c, cells[c])
        for c in (10, 11):
            ints[r, c - 10] = _integer(path, no, c, cells[c])
        s[r] = _number(path, no, 12, cells[12])
        kinds.append(cells[13])
    bad = ~np.isfinite(floats).all(axis=1) | ~np.isfinite(s)
    if bad.any():
        r = int(np.flatnonzero(bad)[0])
        cols = [COLUMNS[c] for c in range(10) if not np.isfinite(floats[r, c])]
        cols += [] if np.isfinite(s[r]) else ["s_mm"]
        raise DataError(path, f"line {rows[r][0]}: NaN or inf in {', '.join(cols)}")
    for lo, what in ((3, "tool axis i,j,k"), (6, "normal nx,ny,nz")):
        norm = np.linalg.norm(floats[:, lo:lo + 3], axis=1)
        bad = np.abs(norm - 1.0) > UNIT_TOL
        if bad.any():
            r = int(np.flatnonzero(bad)[0])
            raise DataError(path, f"line {rows[r][0]}: {what} is not a unit vector "
                                  f"(length {norm[r]:.6g})")
    try:
        result = RobotPath(position=floats[:, :3], axis=floats[:, 3:6], normal=floats[:, 6:9],
                           feed=floats[:, 9], burr_id=ints[:, 0], pass_no=ints[:, 1], kind=kinds,
                           s=s, meta={"source": str(path)})
        result = result.validate()
    except DataError as err:
        # RobotPath numbers rows from 1 after the header: add the header line back
        raise DataError(path, _with_lines(err.message)) from None
    return result.unit()


def _with_lines(message):
    """'row k: ...' (1-based data rows) -> 'line k+1: ...' (file lines, header = line 1)."""
    if message.startswith("row "):
        head, _, rest = message[4:].partition(":")
        if head.isdigit():
            return f"line {int(head) + 1}:{rest}"
    return message


def _number(path, line_no, col, cell):
    try:
        return float(cell)
    except ValueError:
        raise DataError(path, f"line {line_no}, column {COLUMNS[col]}: not a number: "
                              f"{cell[:40]!r}") from None


def _integer(path, line_no, col, cell):
    try:
        return int(cell)
    except ValueError:
        raise DataError(path, f"line {line_no}, column {COLUMNS[col]}: not an integer: "
                              f"{cell[:40]!r}") from None


@dataclass(frozen=True, eq=False)
class BurrSpan:
    """One burr as the builder takes it: contacts along it on the nominal surface.

    Parameters
    ----------
    contact : (N, 3) float
        Ordered points on the nominal surface under the burr (mm), N >= 1.
    normal : (N, 3) float
        Unit outward normals of the nominal surface there (towards the sensor side).
    direction : (N, 3) float
        Local direction of the edge or section path, projected onto the tangent planes. Its
        sense fixes the flank placement's side (``Cutter.side``); the cut runs in the order of
        the contacts, whichever way that is.
    height : (N,) float
        Burr height above the nominal at each contact, mm (0 where there is none).
    area : (N,) float
        Burr cross-section area across the travel, mm^2 (what one mm of travel removes).
    burr_id : int
        Written to the CSV's ``burr_id``.
    kind : {"line", "area"}
        ``"line"``: a burr along an edge or parting line, cut along its contacts;
        ``"area"``: a gate or riser covered by a bow-shaped loop (:func:`modifiers.bow_span`);
        it is cut in the given order and never reversed by the ordering.
    edge : int
        Label of the edge/region the burr lies on (-1 unknown), used by the ordering.
    roll_deg : float
        A burr on a convex edge whose ``normal`` is the edge's bisector: the two faces' normals
        lie ``roll_deg`` either side of it, turned about ``direction`` (90 - half the interior
        angle: 45 for a square edge). The cutter then rolls over the edge in passes whose
        normals span the two faces (:func:`deburr_lab.robot.modifiers.roll_normals`); 0: none.
    placement : {"flank", "across", "end"} or None
        How this burr is cut (:class:`deburr_lab.robot.tool.Cutter`); None: the cutter's own.
        The bow loops over gates and risers are face milling: ``"end"``.
    tilt_deg : float
        Flank placement: the axis turned from the travel toward the contact normal by this
        much (a lead or lag, so that the spindle and holder rise away from the face the flank
        runs on); the contact is then at the flutes' tip corner (no ``flank_shift``). 0: none.
    lead : {"normal", "axis"}
        The plane of the lead arcs and the way to the approach and retract points: ``"normal"``
        (travel and placement normal: the cutter arrives off the surface it cuts) or ``"axis"``
        (travel and tool axis: it comes down its own axis, for an across cutter standing in a
        pocket whose contact normal points at the wall opposite).
    """

    contact: np.ndarray
    normal: np.ndarray
    direction: np.ndarray
    height: np.ndarray
    area: np.ndarray
    burr_id: int = 0
    kind: str = "line"
    edge: int = -1
    roll_deg: float = 0.0
    placement: str | None = None
    tilt_deg: float = 0.0
    lead: str = "normal"

    def __post_init__(self):
        c = _array(self.contact, (3,), float, "contact")
        n = len(c)
        if n == 0:
            raise DataError(None, f"burr {self.burr_id}: no contact points")
        arrays = {"contact": c, "normal": _array(self.normal, (3,), float, "normal"),
                  "direction": _array(self.direction, (3,), float, "direction"),
                  "height": _array(np.broadcast_to(self.height, n), (), float, "height"),
                  "area": _array(np.broadcast_to(self.area, n), (), float, "area")}
        for name, a in arrays.items():
            if len(a) != n:
                raise DataError(None, f"burr {self.burr_id}: {name} has {len(a)} rows, contact {n}")
            if not np.isfinite(a).all():
                raise DataError(None, f"burr {self.burr_id}: NaN or inf in {name}")
        for name in ("normal", "direction"):
            norm = np.linalg.norm(arrays[name], axis=1)
            if np.any(norm < 1e-9):
                raise DataError(None, f"burr {self.burr_id}: zero {name} vector")
            arrays[name] = arrays[name] / norm[:, None]
            arrays[name].setflags(write=False)
        if np.any(arrays["height"] < 0) or np.any(arrays["area"] < 0):
            raise DataError(None, f"burr {self.burr_id}: heights and areas must be >= 0")
        if self.kind not in ("line", "area"):
            raise DataError(None, f"burr {self.burr_id}: kind must be 'line' or 'area', got {self.kind!r}")
        for name, a in arrays.items():
            object.__setattr__(self, name, a)
        object.__setattr__(self, "burr_id", int(self.burr_id))
        object.__setattr__(self, "edge", int(self.edge))
        if not (np.isfinite(self.roll_deg) and 0.0 <= self.roll_deg < 90.0):
            raise DataError(None, f"burr {self.burr_id}: roll_deg must be in [0, 90), got "
                                  f"{self.roll_deg!r}")
        object.__setattr__(self, "roll_deg", float(self.roll_deg))
        if self.placement is not None and self.placement not in ("flank", "across", "end"):
            raise DataError(None, f"burr {self.burr_id}: placement must be flank, across, end or "
                                  f"None, got {self.placement!r}")
        if not (np.isfinite(self.tilt_deg) and 0.0 <= self.tilt_deg < 90.0):
            raise DataError(None, f"burr {self.burr_id}: tilt_deg must be in [0, 90), got "
                                  f"{self.tilt_deg!r}")
        object.__setattr__(self, "tilt_deg", float(self.tilt_deg))
        if self.lead not in ("normal", "axis"):
            raise DataError(None, f"burr {self.burr_id}: lead must be normal or axis, got "
                                  f"{self.lead!r}")

    def __len__(self):
        return int(len(self.contact))

    @property
    def length(self):
        """Arc length of the contacts, mm."""
        return float(arclength(self.contact)[-1])

    @property
    def ends(self):
        """(2, 3): first and last contact."""
        return np.stack([self.contact[0], self.contact[-1]])

    def reversed(self):
        """The same burr traversed the other way.

        ``direction`` keeps its sense: it is the edge's orientation in space, which fixes the
        side a flank cutter's spindle stands on; the travel follows the contacts' order.
        """
        return self.slice(None, None, -1)

    def slice(self, start, stop, step=None):
        """The contacts ``[start:stop:step]`` as a burr span with the same id and settings."""
        sl = slice(start, stop, step)
        return BurrSpan(self.contact[sl], self.normal[sl], self.direction[sl], self.height[sl],
                        self.area[sl], self.burr_id, self.kind, self.edge, self.roll_deg,
                        self.placement, self.tilt_deg, self.lead)

    def __repr__(self):
        return (f"BurrSpan(burr_id={self.burr_id}, kind={self.kind!r}, points={len(self)}, "
                f"length={self.length:.2f} mm, max_height={float(self.height.max()):.3f} mm)")
