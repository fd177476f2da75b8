"""A parametric bicycle-fork blade casting with its exact truth (the paper's case study, Sec. 3).

The blade is a loft of superellipse cross-sections ``|u/a|**p + |v/b|**p = 1`` along a gently
curved centreline, tapering from the crown to the tip, joined to a crown block. Everything a test
needs is analytic: the section planes, the section curves, the parting line (where the section's
u-axis meets the surface, ``u = +/-a``) and the distance of a point to the nominal surface.

Coordinates (part frame, mm): the blade runs along +Z from the crown (``t = 0``) to the tip
(``t = 1``) and bends forward in +Y (rake). The u-axis of every section is the part's +X (the bend
plane is Y-Z, so this frame is rotation-minimising), ``v = T x U``.

Section frames (columns of a 4x4, as ``sections.section_frames``): local x across the parting line
(``V``), local y along the path (``T``), local z towards the sensor (outward ``side * U``), origin on
the parting line. In a section's local ``(x, z)`` the nominal contour is exactly the superellipse
``xc = 0, zc = -a, a = b(t), b = a(t), theta = 0, p`` (design.md parameter names).

Examples
--------
>>> blade = ForkBlade()
>>> frames = blade.frames(blade.t_at_arclength([0.0, 100.0]))
>>> frames.shape
(2, 4, 4)
>>> bool(blade.mesh().is_watertight)
True
"""
from dataclasses import asdict, dataclass

import numpy as np

from deburr_lab.errors import DataError

__all__ = ["ForkBlade", "superellipse_ring", "superellipse_distance", "fork_case", "ForkCase",
           "default_flash_height", "ForkRun", "run_case", "scan_case", "GateRun", "run_gate_case"]

# Dense parameter sampling used to invert arc length; 20k samples over a 300 mm curve give
# ~15 um spacing, and linear interpolation on such a smooth curve is exact to far below 1 um.
_ARC_SAMPLES = 20001


def superellipse_ring(a, b, p, n):
    """Points ``(u, v)`` on ``|u/a|**p + |v/b|**p = 1``, counter-clockwise, first point at ``(a, 0)``.

    Parameters
    ----------
    a, b : float
        Semi-axes along u and v (mm).
    p : float
        Exponent (p = 2 ellipse; p > 2 boxier).
    n : int
        Number of points; a multiple of 4 puts points exactly on both axes.

    Returns
    -------
    uv : (n, 2) float
    """
    theta = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    c, s = np.cos(theta), np.sin(theta)
    u = a * np.sign(c) * np.abs(c) ** (2.0 / p)
    v = b * np.sign(s) * np.abs(s) ** (2.0 / p)
    return np.column_stack([u, v])


def superellipse_distance(points, a, b, p, n=8192):
    """Signed distance of 2D points ``(u, v)`` to the superellipse, positive outside.

    Computed against a dense polyline (point-to-segment, vectorised); with ``n = 8192`` the chord
    error is below 0.1 um for the semi-axes used here (tens of mm), far below the 10 um the tests
    check.

    Parameters
    ----------
    points : (N, 2) float
    a, b, p : float
    n : int

    Returns
    -------
    d : (N,) float
    """
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    ring = superellipse_ring(a, b, p, n)
    p0, p1 = ring, np.roll(ring, -1, axis=0)
    seg = p1 - p0
    seg_len2 = np.einsum("ij,ij->i", seg, seg)
    out = np.empty(len(pts))
    for i, q in enumerate(pts):
        w = q - p0
        lam = np.clip(np.einsum("ij,ij->i", w, seg) / seg_len2, 0.0, 1.0)
        d2 = np.sum((w - lam[:, None] * seg) ** 2, axis=1)
        out[i] = np.sqrt(d2.min())
    inside = np.abs(pts[:, 0] / a) ** p + np.abs(pts[:, 1] / b) ** p < 1.0
    return np.where(inside, -out, out)


@dataclass(frozen=True)
class ForkBlade:
    """Tapered, curved fork blade of superellipse sections, plus a crown block at ``t = 0``.

    Parameters
    ----------
    length : float
        Axial length of the blade along +Z (mm).
    rake : float
        Forward offset of the tip in +Y; the centreline is ``(0, rake t**2, length t)``.
    a_root, a_tip : float
        Half-width along u (the parting-line axis) at the crown and at the tip.
    b_root, b_tip : float
        Half-depth along v at the crown and at the tip.
    p : float
        Superellipse exponent of every section.
    crown_size : (3,) float
        Crown block extent (X, Y, Z); the blade root sits ``crown_overlap`` mm inside it.
    crown_overlap : float
        How far the blade reaches into the crown (so the union is one solid).
    """

    length: float = 300.0
    rake: float = 40.0
    a_root: float = 14.0
    a_tip: float = 8.0
    b_root: float = 10.0
    b_tip: float = 6.0
    p: float = 3.5
    crown_size: tuple = (44.0, 32.0, 30.0)
    crown_overlap: float = 6.0

    def __post_init__(self):
        if not (self.length > 0 and min(self.a_root, self.a_tip, self.b_root, self.b_tip) > 0):
            raise DataError(None, f"fork blade needs positive length and semi-axes, got {self}")
        if not self.p >= 1.0:
            raise DataError(None, f"superellipse exponent p must be >= 1 (convex), got {self.p}")

    # --- analytic geometry -------------------------------------------------------------------
    def centreline(self, t):
        """Centreline points, ``(N, 3)``, for parameters ``t`` (N,)."""
        t = np.asarray(t, dtype=float)
        return np.column_stack([np.zeros_like(t), self.rake * t**2, self.length * t])

    def tangent(self, t):
        """Unit centreline tangents ``T``, ``(N, 3)``."""
        t = np.asarray(t, dtype=float)
        d = np.column_stack([np.zeros_like(t), 2.0 * self.rake * t, np.full_like(t, self.length)])
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def half_axes(self, t):
        """Semi-axes ``(a, b)`` of the sections at ``t``, each ``(N,)`` (linear taper)."""
        t = np.asarray(t, dtype=float)
        return (self.a_root + (self.a_tip - self.a_root) * t,
                self.b_root + (self.b_tip - self.b_root) * t)

    def axes(self, t):
        """Section axes ``U, V, T`` at ``t``, each ``(N, 3)``; ``V = T x U``."""
        T = self.tangent(t)
        U = np.broadcast_to([1.0, 0.0, 0.0], T.shape).copy()
        return U, np.cross(T, U), T

    def parting_line(self, t, side=1):
        """Parting-line points ``c(t) + side * a(t) U``, ``(N, 3)``."""
        a, _ = self.half_axes(t)
        U, _, _ = self.axes(t)
        return self.centreline(t) + side * a[:, None] * U

    def frames(self, t, side=1):
        """Section frames on the parting line, ``(N, 4, 4)``.

        Columns: local x (``side * V``: across the parting line), local y (``T``: the section
        normal, along the path), local z (``side * U``: outward, towards the sensor), origin. The
        frame is right-handed for both sides.

        The planes are the loft's own section planes (normal to the centreline), so the section
        curve is exactly the superellipse. The parting line's tangent ``c' + a' U`` leans from
        ``T`` by the taper angle ``atan(|a'| / |c'|)`` (1.1 deg for the default blade): the planes
        are normal to the parting line to within that angle, and the outward normal there is
        ``U`` to within it too.
        """
        U, V, T = self.axes(t)
        F = np.zeros((len(T), 4, 4))
        F[:, :3, 0] = side * V
        F[:, :3, 1] = T
        F[:, :3, 2] = side * U
        F[:, :3, 3] = self.parting_line(t, side)
        F[:, 3, 3] = 1.0
        return F

    def section_params(self, t):
        """Exact superellipse parameters of the nominal contour in each frame's local ``(x, z)``.

        Returns
        -------
        list of dict
            ``{"xc", "zc", "a", "b", "theta", "p"}`` per ``t`` (design.md names; ``a`` is along
            local x, which is the blade's v-axis).
        """
        a, b = self.half_axes(np.atleast_1d(t))
        return [dict(xc=0.0, zc=-float(ai), a=float(bi), b=float(ai), theta=0.0, p=float(self.p))
                for ai, bi in zip(a, b)]

    def _arc_table(self, side=1):
        t = np.linspace(0.0, 1.0, _ARC_SAMPLES)
        pts = self.parting_line(t, side)
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        return t, s

    def arclength(self, t, side=1):
        """Arc length of the parting line from ``t = 0`` to ``t`` (mm), ``(N,)``."""
        tt, ss = self._arc_table(side)
        return np.interp(np.asarray(t, dtype=float), tt, ss)

    def t_at_arclength(self, s, side=1):
        """Parameter ``t`` at parting-line arc length ``s`` (mm), ``(N,)``; inverse of `arclength`."""
        tt, ss = self._arc_table(side)
        s = np.atleast_1d(np.asarray(s, dtype=float))
        if np.any(s < -1e-9) or np.any(s > ss[-1] + 1e-9):
            raise DataError(None, f"arc length outside the parting line [0, {ss[-1]:.3f}] mm")
        return np.interp(s, ss, tt)

    def section_t(self, step, start=None, stop=None, side=1):
        """Parameters ``t`` of sections every ``step`` mm of parting line between ``start`` and ``stop``.

        The default starts just below the crown (so the sensor never sees it) and stops 2 mm
        short of the tip cap.
        """
        total = float(self.arclength([1.0], side)[0])
        start = self.crown_clearance() if start is None else float(start)
        stop = total - 2.0 if stop is None else float(stop)
        if not step > 0 or stop <= start:
            raise DataError(None, f"bad section range start={start}, stop={stop}, step={step}")
        s = np.arange(start, stop + 1e-9, step)
        return self.t_at_arclength(s, side), s

    def crown_clearance(self):
        """Arc length (mm) from the crown face after which section planes are clear of the crown.

        The crown's lower face is the plane ``Z = 0``; section planes tilt by at most
        ``atan(2 rake / length)`` (~15 deg), so at 10 mm plus the tilt times the half-depth they
        are clear of it.
        """
        tilt = np.arctan(2.0 * self.rake / self.length)
        return float(10.0 + np.tan(tilt) * self.b_root)

    def nominal_distance(self, points, t):
        """Signed distance of part-frame points to the nominal blade surface, positive outside.

        Each point is measured in the section plane of its own ``t`` (the plane through
        ``c(t)`` normal to ``T``), which is the plane the cutter centre lies in. The 3D distance
        differs from this by the cosine of the taper angle (~1 deg: < 0.02 % of the distance).

        Parameters
        ----------
        points : (N, 3) float
        t : (N,) float

        Returns
        -------
        d : (N,) float
        """
        points = np.atleast_2d(np.asarray(points, dtype=float))
        t = np.atleast_1d(np.asarray(t, dtype=float))
        U, V, _ = self.axes(t)
        rel = points - self.centreline(t)
        uv = np.column_stack([np.einsum("ij,ij->i", rel, U), np.einsum("ij,ij->i", rel, V)])
        a, b = self.half_axes(t)
        return np.array([superellipse_distance(q[None], ai, bi, self.p)[0]
                         for q, ai, bi in zip(uv, a, b)])

    # --- meshes -------------------------------------------------------------------------------
    def blade_mesh(self, n_around=256, n_along=241):
        """The blade alone as a watertight trimesh: vertex rings + centroid-fan caps.

        The root ring sits at ``t = -crown_overlap / length`` (inside the crown).
        """
        import trimesh

        if n_around % 4 or n_around < 8 or n_along < 2:
            raise DataError(None, "n_around must be a multiple of 4 (>= 8) and n_along >= 2")
        t0 = -self.crown_overlap / self.length
        t = np.linspace(t0, 1.0, n_along)
        U, V, _ = self.axes(t)
        a, b = self.half_axes(t)
        unit = superellipse_ring(1.0, 1.0, self.p, n_around)
        c = self.centreline(t)
        verts = (c[:, None, :] + (unit[None, :, 0] * a[:, None])[..., None] * U[:, None, :]
                 + (unit[None, :, 1] * b[:, None])[..., None] * V[:, None, :]).reshape(-1, 3)
        idx = np.arange(n_along * n_around).reshape(n_along, n_around)
        i0, i1 = idx[:-1], idx[1:]
        j0, j1 = i0, np.roll(i0, -1, axis=1)
        k0, k1 = i1, np.roll(i1, -1, axis=1)
        # ring goes counter-clockwise about +T (U -> V), so (j0, j1, k1) faces outward
        quads = np.concatenate([np.stack([j0, j1, k1], -1).reshape(-1, 3),
                                np.stack([j0, k1, k0], -1).reshape(-1, 3)])
        n_v = len(verts)
        verts = np.vstack([verts, c[0], c[-1]])
        first, last = idx[0], idx[-1]
        cap0 = np.column_stack([np.full(n_around, n_v), np.roll(first, -1), first])
        cap1 = np.column_stack([np.full(n_around, n_v + 1), last, np.roll(last, -1)])
        faces = np.vstack([quads, cap0, cap1])
        return trimesh.Trimesh(verts, faces, process=False)

    def crown_mesh(self):
        """The crown block: a box whose lower face is at ``z = 0`` offset by ``crown_overlap``."""
        import trimesh

        sx, sy, sz = self.crown_size
        box = trimesh.creation.box(extents=(sx, sy, sz))
        box.apply_translation((0.0, 0.0, -sz / 2.0))
        return box

    def mesh(self, n_around=256, n_along=241, crown=True):
        """Nominal casting: blade (+ crown, manifold3d boolean union when available).

        Falls back to concatenating the two watertight bodies (valid for ray casting, which only
        sees the outer surface) if the boolean fails; ``mesh.metadata["crown_join"]`` says which.
        """
        import trimesh

        blade = self.blade_mesh(n_around, n_along)
        if not crown:
            blade.metadata["crown_join"] = "none"
            return blade
        crown_body = self.crown_mesh()
        try:
            joined = trimesh.boolean.union([blade, crown_body], engine="manifold")
            if not joined.is_watertight:
                raise RuntimeError("union not watertight")
            joined.metadata["crown_join"] = "union"
        except Exception:  # manifold missing or failed: stated fallback
            joined = trimesh.util.concatenate([blade, crown_body])
            joined.metadata["crown_join"] = "concatenated"
        return joined

    def to_dict(self):
        """Parameters as JSON-able builtins."""
        d = asdict(self)
        d["crown_size"] = list(self.crown_size)
        return d


@dataclass(frozen=True)
class ForkCase:
    """The fork case study: nominal blade, the casting with flash, section stations and truth.

    Attributes
    ----------
    blade : ForkBlade
    nominal : trimesh.Trimesh
        Nominal casting (no burrs).
    mesh : trimesh.Trimesh
        Casting with the planted flash (outer surface is what a sensor sees).
    truth : list of mesh_burrs.BurrTruth
        Planted flash on each side, heights and widths along parting-line arc length.
    t : (F,) float
        Section parameters along the scanned side.
    s : (F,) float
        Parting-line arc length of each section (mm).
    frames : (F, 4, 4) float
        Section frames on the scanned side (``side = +1``).
    side : int
    """

    blade: ForkBlade
    nominal: object
    mesh: object
    truth: list
    t: np.ndarray
    s: np.ndarray
    frames: np.ndarray
    side: int = 1

    def section_params(self):
        """Exact superellipse parameters (local ``(x, z)``) of every section."""
        return self.blade.section_params(self.t)

    def true_height(self, s=None):
        """True flash height (mm) on the scanned side at arc length ``s`` (default: the sections)."""
        s = self.s if s is None else np.asarray(s, dtype=float)
        return self.truth[0].height_at(s)

    def __repr__(self):
        return (f"ForkCase(sections={len(self.s)}, s=[{self.s[0]:.1f}, {self.s[-1]:.1f}] mm, "
                f"faces={len(self.mesh.faces)}, flash={[t.name for t in self.truth]})")

    def to_dict(self):
        return {"blade": self.blade.to_dict(), "n_sections": int(len(self.s)),
                "s": self.s.tolist(), "truth": [t.to_dict() for t in self.truth]}


def default_flash_height(s, total):
    """The flash height profile of the case study (mm) along arc length ``s``.

    A 0.5 mm fin swelling to ~0.9 mm, with a clean stretch (no flash) between 40 % and 50 % of the
    parting line so the sweep must also report "no burr".
    """
    s = np.asarray(s, dtype=float)
    h = 0.6 + 0.3 * np.sin(2.0 * np.pi * s / 90.0)
    gap = (s > 0.40 * total) & (s < 0.50 * total)
    return np.where(gap, 0.0, h)


def fork_case(step=1.0, blade=None, flash_height=None, flash_width=None, both_sides=True,
              n_around=256, n_along=241, start=None, stop=None, rng=None):
    """Build the fork case: blade + crown, flash along the parting line, section frames, truth.

    Parameters
    ----------
    step : float
        Section spacing along the parting line (mm).
    blade : ForkBlade, optional
    flash_height, flash_width : callable(s) -> (N,) float, optional
        Height / base width of the flash (mm) along parting-line arc length ``s``. Defaults:
        `default_flash_height`; width ``0.5 + 0.2 cos(2 pi s / 70)`` mm.
    both_sides : bool
        Plant flash on both parting lines (a real casting has both); the sweep scans ``side = +1``.
    n_around, n_along : int
        Mesh resolution of the blade.
    start, stop : float, optional
        Arc-length range of the sections (default: clear of the crown to 2 mm before the tip).
    rng : {numpy.random.Generator, int}, optional
        Adds a small seeded jitter (+/- 5 %) to the flash heights when given; None = smooth profile.

    Returns
    -------
    ForkCase
    """
    from deburr_lab import mesh_burrs

    blade = ForkBlade() if blade is None else blade
    total = float(blade.arclength([1.0])[0])
    if flash_height is None:
        def flash_height(s):
            return default_flash_height(s, total)
    if flash_width is None:
        def flash_width(s):
            return 0.5 + 0.2 * np.cos(2.0 * np.pi * np.asarray(s, dtype=float) / 70.0)
    nominal = blade.mesh(n_around, n_along)
    # flash stations: dense enough that linear interpolation of h(s) between them is < 1 um off
    t_f = np.linspace(0.0, 1.0, 1201)
    jitter = None
    if rng is not None:
        jitter = 1.0 + 0.05 * np.random.default_rng(rng).uniform(-1, 1, size=len(t_f))
    pieces, truths = [], []
    for side in ((1, -1) if both_sides else (1,)):
        F = blade.frames(t_f, side)
        s_f = blade.arclength(t_f, side)
        h = np.asarray(flash_height(s_f), dtype=float)
        if jitter is not None:
            h = h * jitter
        w = np.asarray(flash_width(s_f), dtype=float)
        meshes, truth = mesh_burrs.fin_along(F[:, :3, 3], F[:, :3, 2], F[:, :3, 0], h, w,
                                              s=s_f, kind="flash",
                                              name="flash+" if side > 0 else "flash-")
        pieces += meshes
        truths.append(truth)
    mesh = mesh_burrs.plant(nominal, pieces)
    t, s = blade.section_t(step, start, stop, side=1)
    return ForkCase(blade=blade, nominal=nominal, mesh=mesh, truth=truths, t=t, s=s,
                    frames=blade.frames(t, 1), side=1)


@dataclass(frozen=True, repr=False)
class ForkRun:
    """One run of the fork case study: scan of the burred casting, sweep, comparison with truth.

    Attributes
    ----------
    case : ForkCase
    x, z, valid : (F, M) arrays
        The simulated scan (one laser profile per section).
    poses : (F, 4, 4) float
        Profile -> part transforms of the scan (``pose @ [x, 0, z, 1]``).
    result : sweep.SweepResult
    model : str
        The model family used (chosen from the CAD sections when ``model="cad"``).
    true_height : (F,) float
        Planted flash height at each section.
    surface_distance : (F,) float
        True distance of every cutter centre to the nominal surface (mm; ``radius`` is perfect).
    residual : (K,) float
        Flash height left after the simulated removal at the truth stations ``case.truth[0].s``.
    seconds : dict
        Wall time of the stages (case, scan, sweep).
    """

    case: ForkCase
    x: np.ndarray
    z: np.ndarray
    valid: np.ndarray
    poses: np.ndarray
    result: object
    model: str
    true_height: np.ndarray
    surface_distance: np.ndarray
    residual: np.ndarray
    seconds: dict

    def summary(self, min_height=0.1):
        """Numbers to report: height errors, detection counts, cutter-to-surface error, timings.

        Sections within 1 mm of a flash start/end are left out of the height statistics (there
        the fin ends inside the laser line's footprint and the planted height is ambiguous).
        """
        r, h = self.result, self.true_height
        edge = _near_change(self.case.s, self.case.truth[0], 1.0)
        planted = (h >= min_height) & ~edge & r.ok
        clean = (h == 0) & ~edge & r.ok
        rel = (r.height[planted] - h[planted]) / h[planted]
        found = r.burr[planted]
        dist_err = np.abs(self.surface_distance[r.ok] - r.radius)
        return {
            "sections": int(len(h)), "ok": int(r.ok.sum()), "model": self.model,
            "planted_sections": int(planted.sum()), "found": int(found.sum()),
            "false_alarms": int(r.burr[clean].sum()), "clean_sections": int(clean.sum()),
            "height_rel_err_median": float(np.median(np.abs(rel[found]))) if found.any() else None,
            "height_rel_err_max": float(np.max(np.abs(rel[found]))) if found.any() else None,
            "centre_to_surface_err_max_um": float(1e3 * dist_err.max()) if len(dist_err) else None,
            "centre_to_surface_err_median_um": float(1e3 * np.median(dist_err)) if len(dist_err) else None,
            "residual_max_mm": float(self.residual[(self.case.truth[0].s >= self.case.s[0])
                                                   & (self.case.truth[0].s <= self.case.s[-1])].max()),
            "seconds": dict(self.seconds),
        }

    def __repr__(self):
        return f"ForkRun({self.case!r}, {self.result!r})"


def _near_change(s, truth, margin):
    """(F,) bool: sections within ``margin`` mm of a station where the flash starts or stops."""
    present = truth.height > 0
    change = truth.s[1:][present[1:] != present[:-1]]
    if len(change) == 0:
        return np.zeros(len(s), bool)
    return np.min(np.abs(np.asarray(s)[:, None] - change[None, :]), axis=1) <= margin


def run_case(step=1.0, window=(-4.0, 4.0), model="cad", lead=20.0, radius=3.0, noise=None,
             rng=0, progress=None, case=None, keep=False):
    """The fork case study end to end: casting with flash -> simulated scan -> sweep -> truth.

    Parameters
    ----------
    step : float
        Section spacing along the parting line (mm).
    window : (2,) float
        Local x range of the profile that is processed (the scan centred on the parting line,
        Fig. 4). Over +/- 4 mm a 4th-order polynomial matches the superellipse section to 1.5 um
        (the paper's own model choice for the fork, Sec. 2.2 step 3).
    model : str
        Model family, or ``"cad"``: chosen by :func:`sweep.cad_models` on the CAD sections.
    lead : float
        Laser line -> cutter distance along the path (mm, Fig. 10).
    radius : float
        Cutter radius (mm; the paper's 6 mm end mill).
    noise : float, optional
        Sensor noise sigma (mm) passed to the sensor model when it takes one.
    rng : {numpy.random.Generator, int}, optional
    progress : bool or None
    case : ForkCase, optional
        Reuse a built case (its ``step`` wins).
    keep : bool
        Keep per-section pipeline results (for figures).

    Returns
    -------
    ForkRun
    """
    import time

    from deburr_lab import sweep as sweep_mod

    gen = np.random.default_rng(rng)
    scan_rng, sweep_rng = gen.spawn(2)
    t0 = time.perf_counter()
    case = fork_case(step=step) if case is None else case
    t1 = time.perf_counter()
    x, z, valid, poses = scan_case(case, rng=scan_rng, noise=noise)
    t2 = time.perf_counter()
    # paper step 1: the family comes from the CAD (nominal) sections over the sensor's window
    if model == "cad":
        from deburr_lab.sections import cut_sections

        cad = cut_sections(case.nominal, case.frames[:: max(1, len(case.frames) // 5)],
                           half_width=max(abs(window[0]), abs(window[1])) + 1.0, split=False)
        model, _ = sweep_mod.cad_models(cad, window=window)
    t_select = time.perf_counter()
    result = sweep_mod.sweep(x, z, valid, poses, models=model, s=case.s, lead=lead,
                             tool_radius=radius, window=window, rng=sweep_rng, progress=progress,
                             keep=keep)
    t3 = time.perf_counter()
    dist = np.full(len(case.s), np.nan)
    dist[result.ok] = case.blade.nominal_distance(result.position[result.ok], case.t[result.ok])
    truth = case.truth[0]
    residual = sweep_mod.removal_residual(truth.height, truth.width, truth.s, result,
                                          surface_distance=np.nan_to_num(dist, nan=radius))
    return ForkRun(case=case, x=x, z=z, valid=valid, poses=poses, result=result, model=str(model),
                   true_height=case.true_height(), surface_distance=dist, residual=residual,
                   seconds={"case": t1 - t0, "scan": t2 - t1, "model_selection": t_select - t2,
                            "sweep": t3 - t_select})


def scan_case(case, rng=None, noise=None):
    """Simulated laser scan of the burred casting, one profile per section frame.

    Uses :func:`deburr_lab.sensor.scan_mesh` with the LJ-X8080 preset looking along each frame's
    local -z from :func:`deburr_lab.sensor.sensor_poses`.

    Returns
    -------
    x, z, valid : (F, M) arrays
    poses : (F, 4, 4) float
        Profile -> part transforms.
    """
    from deburr_lab import sensor as sensor_mod

    preset = sensor_mod.LJX8080
    if noise is not None and hasattr(preset, "__dataclass_fields__") and "noise" in preset.__dataclass_fields__:
        import dataclasses

        preset = dataclasses.replace(preset, noise=noise)
    poses = sensor_mod.sensor_poses(case.frames, standoff=getattr(preset, "standoff", 41.0))
    scanned = sensor_mod.scan_mesh(case.mesh, poses, preset, rng=rng)
    scan = scanned.scan
    return np.asarray(scan.x), np.asarray(scan.z), np.asarray(scan.valid), np.asarray(scanned.poses)


@dataclass(frozen=True, repr=False)
class GateRun:
    """A gate stub on the crown's free face, swept with a bow-shaped gate region.

    Attributes
    ----------
    mesh : trimesh.Trimesh
        The casting with the stub.
    truth : mesh_burrs.BurrTruth
        The stub (one station: height and diameter).
    region : sections.Region
    frames, poses : (F, 4, 4) float
    offset : (F,) float
        Distance (mm) of the stub's axis from each section plane.
    true_height : (F,) float
        Stub height where the section plane cuts the stub (``offset < radius``), else 0.
    result : sweep.SweepResult
    """

    mesh: object
    truth: object
    region: object
    frames: np.ndarray
    poses: np.ndarray
    offset: np.ndarray
    true_height: np.ndarray
    result: object

    def summary(self, edge=0.3):
        """Detection and height numbers; sections within ``edge`` mm of the stub's rim are left out."""
        r, h = self.result, self.true_height
        radius = self.truth.width[0] / 2.0
        crossing = (self.offset < radius - edge) & r.ok
        clear = (self.offset > radius + edge) & r.ok
        rel = np.abs(r.height[crossing] - h[crossing]) / h[crossing]
        return {"sections": int(len(h)), "ok": int(r.ok.sum()),
                "crossing": int(crossing.sum()), "found": int(r.burr[crossing].sum()),
                "clear": int(clear.sum()), "false_alarms": int(r.burr[clear].sum()),
                "height_rel_err_max": float(rel.max()) if len(rel) else None}

    def __repr__(self):
        return f"GateRun({self.region!r}, {self.result!r})"


def run_gate_case(blade=None, radius=4.0, height=3.0, size=(16.0, 14.0), pass_step=3.5,
                  step=0.5, window=(-8.0, 8.0), rng=0, progress=None):
    """Gate stub on the crown's free face (paper Fig. 2c): plant, scan along a bow, sweep.

    The crown's free face is the plane ``Z = -crown_size[2]`` (outward normal -Z); a cylinder
    stub of ``radius`` stands ``height`` mm proud at its centre. The sensor follows a
    back-and-forth region over ``size`` mm (:func:`deburr_lab.sections.gate_region`), sections
    every ``step`` mm, and the flat face is the model ("line").

    Returns
    -------
    GateRun
    """
    from deburr_lab import mesh_burrs
    from deburr_lab import sensor as sensor_mod
    from deburr_lab import sweep as sweep_mod
    from deburr_lab.sections import gate_region, section_frames

    blade = ForkBlade() if blade is None else blade
    gen = np.random.default_rng(rng)
    scan_rng, sweep_rng = gen.spawn(2)
    face = np.array([0.0, 0.0, -float(blade.crown_size[2])])
    normal = np.array([0.0, 0.0, -1.0])
    piece, truth = mesh_burrs.stub(face, normal, radius, height, name="gate")
    mesh = mesh_burrs.plant(blade.mesh(), [piece])
    region = gate_region(centre=face, size=size, step=pass_step, normal=normal,
                         direction=(1.0, 0.0, 0.0))
    frames = section_frames(region, step)
    poses = sensor_mod.sensor_poses(frames)
    scanned = sensor_mod.scan_mesh(mesh, poses, sensor_mod.LJX8080, rng=scan_rng)
    scan = scanned.scan
    x, z, valid = np.asarray(scan.x), np.asarray(scan.z), np.asarray(scan.valid)
    offset = np.abs(np.einsum("ij,ij->i", face - frames[:, :3, 3], frames[:, :3, 1]))
    true_height = np.where(offset < radius, height, 0.0)
    result = sweep_mod.sweep(x, z, valid, scanned.poses, models="line", window=window,
                             rng=sweep_rng, progress=progress, step=step)
    return GateRun(mesh=mesh, truth=truth, region=region, frames=frames, poses=scanned.poses,
                   offset=offset, true_height=true_height, result=result)
