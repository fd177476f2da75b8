"""Region plans: which model, tolerances and cutter to use where along a cross-section.

A section of a part is rarely one curve: a grooved block is a left face, a groove floor and a
right face (paper, Sec. 2.1 step 2: "the contours are divided into n segments ... and the
mathematical models for the different curves are determined accordingly"). A :class:`RegionPlan`
names those regions - by x-range in profile coordinates, or by segment index of a CAD section
polyline - and gives each its own curve model (or ``"auto"``), RANSAC threshold, burr tolerance
epsilon, sensor position and cutter radius. Plans are small YAML or JSON files, written by hand or
by the scan explorer (:mod:`deburr_lab.explorer`), and :func:`fit_with_plan` fits every region of a
profile with :func:`deburr_lab.pipeline.process_profile`.

Region x-ranges are half-open, ``x_min <= x < x_max``, so neighbouring regions may share a
boundary; rows outside every region are not fitted (inlier 0, burr 0, distance null).

Example plan (YAML)::

    name: stripgroove
    defaults: {sensor: [0.0, 200.0], tool_radius: 3.0, eps: auto}
    regions:
      - {name: left_face,    x_min: -23.0, x_max: 5.0,  model: line}
      - {name: groove_floor, x_min: 6.9,   x_max: 13.2, model: line, eps: 0.05}
      - {name: right_face,   x_min: 14.0,  x_max: 23.0, model: line}
"""
import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from deburr_lab.errors import DataError, PlanError

__all__ = [
    "Region", "RegionPlan", "RegionResult", "PlanResult", "ScanPlanResult",
    "load_plan", "save_plan", "plan_from_dict", "plan_from_section", "validate", "region_masks",
    "fit_with_plan", "fit_scan_with_plan", "AUTO",
]

AUTO = "auto"

# Keys a region may carry in a plan file; anything else is a typo worth an error.
_REGION_KEYS = ("name", "x_min", "x_max", "segment", "model", "threshold", "eps", "sensor",
                "tool_radius", "min_points")
_PLAN_KEYS = ("name", "regions", "defaults", "section", "notes")
# Default cutter: the paper's verification used a 6 mm four-edge end mill (Sec. 3).
DEFAULT_TOOL_RADIUS = 3.0


@dataclass(frozen=True)
class Region:
    """One region of a section, with the settings used to fit and deburr it.

    Parameters
    ----------
    name : str
        Unique id of the region within its plan (used in outputs as the burr segments' ``region``).
    x_min, x_max : float or None
        Half-open x-range ``[x_min, x_max)`` in profile coordinates, mm. None when ``segment`` is given.
    segment : int or None
        Index of a segment of the plan's CAD ``section`` polyline (segment k joins vertices k and
        k + 1); its x extent becomes the region's range.
    model : str
        A name from :data:`deburr_lab.models.MODELS`, or ``"auto"`` (lowest adequate order).
    threshold : float or None
        RANSAC inlier threshold, mm; None lets RANSAC choose it from the noise.
    eps : float or "auto"
        Burr tolerance epsilon, mm; ``"auto"`` estimates it from the residuals.
    sensor : (2,) tuple of float or None
        Sensor position ``(x, z)`` in profile coordinates; None means the pipeline's default
        (looking down from above).
    tool_radius : float
        Cutter radius, mm.
    min_points : int or None
        Fewest valid points worth fitting; a profile with fewer in this region (the ragged first
        and last lines of a real scan) gets an ``error`` instead of a fit. None: the pipeline's
        own minimum for the model.
    """

    name: str
    x_min: float | None = None
    x_max: float | None = None
    segment: int | None = None
    model: str = AUTO
    threshold: float | None = None
    eps: float | str = AUTO
    sensor: tuple[float, float] | None = None
    tool_radius: float = DEFAULT_TOOL_RADIUS
    min_points: int | None = None

    def to_dict(self):
        """JSON-able dict; keys left at None are omitted so files stay short."""
        out = {"name": self.name}
        if self.segment is not None:
            out["segment"] = int(self.segment)
        else:
            out["x_min"], out["x_max"] = float(self.x_min), float(self.x_max)
        out["model"] = self.model
        if self.threshold is not None:
            out["threshold"] = float(self.threshold)
        out["eps"] = self.eps if isinstance(self.eps, str) else float(self.eps)
        if self.sensor is not None:
            out["sensor"] = [float(self.sensor[0]), float(self.sensor[1])]
        out["tool_radius"] = float(self.tool_radius)
        if self.min_points is not None:
            out["min_points"] = int(self.min_points)
        return out


@dataclass(frozen=True)
class RegionPlan:
    """An ordered set of non-overlapping regions of one cross-section.

    Parameters
    ----------
    regions : tuple of Region
        Sorted by x (``validate`` checks order-independent overlap; :func:`plan_from_dict` sorts).
    name : str
        Short name of the plan (the part or feature).
    section : tuple of (x, z) tuples or None
        CAD section polyline in profile coordinates, mm, for regions given by ``segment``.
    notes : str
        Free text kept in the file (where the plan came from, which scan).
    source : str or None
        File the plan was loaded from (not part of equality).
    """

    regions: tuple
    name: str = "plan"
    section: tuple | None = None
    notes: str = ""
    source: str | None = field(default=None, compare=False, repr=False)

    def __post_init__(self):
        validate(self)

    @property
    def names(self):
        """Region names in plan order."""
        return tuple(r.name for r in self.regions)

    def region(self, name):
        """The region called ``name`` (KeyError if there is none)."""
        for r in self.regions:
            if r.name == name:
                return r
        raise KeyError(f"no region {name!r} in plan {self.name!r}; regions: {list(self.names)}")

    def x_range(self, region):
        """Half-open ``(x_min, x_max)`` of a region (a Region or its name), segments resolved."""
        region = self.region(region) if isinstance(region, str) else region
        return _x_range(region, self.section)

    def replace_region(self, name, **changes):
        """A new plan with region ``name`` changed (validated)."""
        regions = tuple(dataclasses.replace(r, **changes) if r.name == name else r
                        for r in self.regions)
        return dataclasses.replace(self, regions=regions)

    def to_dict(self):
        """JSON-able dict in the plan-file layout (what :func:`save_plan` writes)."""
        out = {"name": self.name}
        if self.notes:
            out["notes"] = self.notes
        if self.section is not None:
            out["section"] = [[float(x), float(z)] for x, z in self.section]
        out["regions"] = [r.to_dict() for r in self.regions]
        return out


def _x_range(region, section):
    if region.segment is None:
        return float(region.x_min), float(region.x_max)
    (x0, _), (x1, _) = section[region.segment], section[region.segment + 1]
    return float(min(x0, x1)), float(max(x0, x1))


def _number(value, what, path):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise PlanError(path, f"{what} must be a finite number, got {value!r}")
    return float(value)


def validate(plan, path=None):
    """Check a plan; raise :class:`deburr_lab.errors.PlanError` naming the first problem.

    Checks: at least one region; unique non-empty names; each region has either an x-range or a
    segment of the plan's section; non-empty ranges (``x_min < x_max``); no two regions overlap
    (touching boundaries are fine, ranges are half-open); models known to
    :mod:`deburr_lab.models` (or ``"auto"``); positive threshold, epsilon and cutter radius, a sensor of two numbers.

    Parameters
    ----------
    plan : RegionPlan
    path : str or Path, optional
        File named in the error (defaults to ``plan.source``).

    Returns
    -------
    RegionPlan
        The same plan, for chaining.
    """
    path = path if path is not None else getattr(plan, "source", None)
    if not plan.regions:
        raise PlanError(path, "plan has no regions")
    section = plan.section
    if section is not None:
        if len(section) < 2:
            raise PlanError(path, f"section needs at least 2 vertices, got {len(section)}")
        for k, vertex in enumerate(section):
            if len(vertex) != 2:
                raise PlanError(path, f"section vertex {k} must be [x, z], got {list(vertex)!r}")
            for value in vertex:
                _number(value, f"section vertex {k}", path)
    seen = set()
    ranges = []
    for region in plan.regions:
        if not isinstance(region, Region):
            raise PlanError(path, f"regions must be Region objects, got {type(region).__name__}")
        name = region.name
        if not isinstance(name, str) or not name.strip():
            raise PlanError(path, f"every region needs a non-empty name, got {name!r}")
        if name in seen:
            raise PlanError(path, f"region name {name!r} is used twice")
        seen.add(name)
        where = f"region {name!r}"
        if region.segment is not None:
            if region.x_min is not None or region.x_max is not None:
                raise PlanError(path, f"{where}: give either x_min/x_max or segment, not both")
            if section is None:
                raise PlanError(path, f"{where}: segment {region.segment} given but the plan "
                                      "has no section")
            if (isinstance(region.segment, bool) or not isinstance(region.segment, int)
                    or not 0 <= region.segment < len(section) - 1):
                raise PlanError(path, f"{where}: segment must be an integer in "
                                      f"0..{len(section) - 2}, got {region.segment!r}")
        else:
            if region.x_min is None or region.x_max is None:
                raise PlanError(path, f"{where}: needs x_min and x_max (or a segment)")
            _number(region.x_min, f"{where}: x_min", path)
            _number(region.x_max, f"{where}: x_max", path)
        lo, hi = _x_range(region, section)
        if not lo < hi:
            raise PlanError(path, f"{where}: empty x-range [{lo:g}, {hi:g}) (x_min must be "
                                  "below x_max)")
        ranges.append((lo, hi, name))
        _check_model(region.model, where, path)
        if region.threshold is not None and _number(region.threshold, f"{where}: threshold",
                                                    path) <= 0:
            raise PlanError(path, f"{where}: threshold must be > 0 mm, got {region.threshold!r}")
        if isinstance(region.eps, str):
            if region.eps != AUTO:
                raise PlanError(path, f"{where}: eps must be a number or 'auto', got {region.eps!r}")
        elif _number(region.eps, f"{where}: eps", path) <= 0:
            raise PlanError(path, f"{where}: eps must be > 0 mm, got {region.eps!r}")
        if _number(region.tool_radius, f"{where}: tool_radius", path) <= 0:
            raise PlanError(path, f"{where}: tool_radius must be > 0 mm, got {region.tool_radius!r}")
        if region.min_points is not None and (isinstance(region.min_points, bool)
                                              or not isinstance(region.min_points, int)
                                              or region.min_points < 1):
            raise PlanError(path, f"{where}: min_points must be a positive integer, got "
                                  f"{region.min_points!r}")
        if region.sensor is not None:
            if len(region.sensor) != 2:
                raise PlanError(path, f"{where}: sensor must be [x, z], got {region.sensor!r}")
            for value in region.sensor:
                _number(value, f"{where}: sensor", path)
    ranges.sort()
    for (lo_a, hi_a, a), (lo_b, hi_b, b) in zip(ranges, ranges[1:]):
        if lo_b < hi_a:
            raise PlanError(path, f"regions {a!r} [{lo_a:g}, {hi_a:g}) and {b!r} "
                                  f"[{lo_b:g}, {hi_b:g}) overlap")
    return plan


def _check_model(name, where, path):
    if name == AUTO:
        return
    if not isinstance(name, str):
        raise PlanError(path, f"{where}: model must be a name, got {name!r}")
    from deburr_lab import models

    if name not in models.MODELS:
        raise PlanError(path, f"{where}: unknown model {name!r}; known: "
                              f"{', '.join([AUTO, *models.MODELS])}")


def plan_from_dict(data, path=None):
    """Build and validate a plan from the plan-file layout (see the module docstring).

    ``defaults`` (optional) gives values every region inherits unless it sets its own.

    Raises
    ------
    PlanError
        Anything malformed: wrong types, unknown keys, overlaps, unknown models.
    """
    if not isinstance(data, dict):
        raise PlanError(path, f"a plan must be a mapping with a 'regions' list, got "
                              f"{type(data).__name__}")
    unknown = sorted(set(data) - set(_PLAN_KEYS))
    if unknown:
        raise PlanError(path, f"unknown plan key(s) {unknown}; allowed: {list(_PLAN_KEYS)}")
    defaults = data.get("defaults") or {}
    if not isinstance(defaults, dict):
        raise PlanError(path, "defaults must be a mapping")
    bad = sorted(set(defaults) - (set(_REGION_KEYS) - {"name", "x_min", "x_max", "segment"}))
    if bad:
        raise PlanError(path, f"unknown default key(s) {bad}")
    raw_regions = data.get("regions")
    if not isinstance(raw_regions, list) or not raw_regions:
        raise PlanError(path, "plan has no regions (expected a non-empty 'regions' list)")
    regions = []
    for k, raw in enumerate(raw_regions):
        if not isinstance(raw, dict):
            raise PlanError(path, f"region {k} must be a mapping, got {type(raw).__name__}")
        unknown = sorted(set(raw) - set(_REGION_KEYS))
        if unknown:
            raise PlanError(path, f"region {raw.get('name', k)!r}: unknown key(s) {unknown}; "
                                  f"allowed: {list(_REGION_KEYS)}")
        merged = {**defaults, **raw}
        if "name" not in merged:
            raise PlanError(path, f"region {k} has no name")
        if merged.get("sensor") is not None:
            sensor = merged["sensor"]
            if not isinstance(sensor, (list, tuple)) or len(sensor) != 2:
                raise PlanError(path, f"region {merged['name']!r}: sensor must be [x, z], "
                                      f"got {sensor!r}")
            merged["sensor"] = tuple(sensor)
        for key in ("x_min", "x_max", "threshold", "tool_radius"):
            if merged.get(key) is not None:
                merged[key] = _number(merged[key], f"region {merged['name']!r}: {key}", path)
        if merged.get("eps") is not None and not isinstance(merged["eps"], str):
            merged["eps"] = _number(merged["eps"], f"region {merged['name']!r}: eps", path)
        if merged.get("eps") is None:
            merged.pop("eps", None)
        if merged.get("tool_radius") is None:
            merged.pop("tool_radius", None)
        if merged.get("model") is None:
            merged.pop("model", None)
        regions.append(Region(**merged))
    section = data.get("section")
    if section is not None:
        if not isinstance(section, list):
            raise PlanError(path, "section must be a list of [x, z] vertices")
        section = tuple(tuple(v) if isinstance(v, (list, tuple)) else (v,) for v in section)
    notes = data.get("notes") or ""
    name = data.get("name") or "plan"
    try:
        probe = RegionPlan(regions=tuple(regions), name=str(name), section=section,
                           notes=str(notes), source=None if path is None else str(path))
    except PlanError as err:
        raise PlanError(path, err.message) from None
    regions.sort(key=lambda r: probe.x_range(r))
    return dataclasses.replace(probe, regions=tuple(regions))


def plan_from_section(breakpoints, models, name="plan", min_width=1e-6, **settings):
    """A plan with one region per segment of a CAD section's breakpoint polyline.

    Parameters
    ----------
    breakpoints : (K, 2) array_like
        Section vertices ``(x, z)`` in profile coordinates, mm, in order along the contour - e.g.
        the first point of each :class:`deburr_lab.sections.Section` segment plus the last one.
        Segment k joins vertices k and k + 1.
    models : str or sequence of str
        One model for every segment, or one per segment (K - 1).
    name : str
    min_width : float
        Segments narrower than this in x (walls seen edge-on by the sensor) get no region.
    **settings
        Region settings shared by all regions (``eps``, ``sensor``, ``tool_radius``, ...).

    Returns
    -------
    RegionPlan
        Regions named ``segment<k>`` with ``segment=k``.
    """
    section = tuple((float(x), float(z)) for x, z in np.asarray(breakpoints, dtype=float))
    n = len(section) - 1
    if n < 1:
        raise PlanError(None, f"a section needs at least 2 breakpoints, got {len(section)}")
    models = [models] * n if isinstance(models, str) else list(models)
    if len(models) != n:
        raise PlanError(None, f"{len(models)} models given for {n} segments")
    regions = tuple(Region(f"segment{k}", segment=k, model=models[k], **settings)
                    for k in range(n)
                    if abs(section[k + 1][0] - section[k][0]) > min_width)
    return RegionPlan(regions=regions, name=name, section=section)


def load_plan(path):
    """Read a plan file: YAML (``.yaml``/``.yml``) or JSON (``.json``), by suffix.

    Raises
    ------
    PlanError
        Missing or unparsable file, or an invalid plan (the message names the file).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".yaml", ".yml", ".json"):
        raise PlanError(path, f"unknown plan format {suffix!r}; use .yaml, .yml or .json")
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise PlanError(path, f"cannot read plan: {err.strerror or err}") from None
    try:
        if suffix == ".json":
            data = json.loads(text)
        else:
            import yaml

            data = yaml.safe_load(text)
    except (ValueError, Exception) as err:  # yaml.YAMLError is not a ValueError
        raise PlanError(path, f"cannot parse plan: {str(err).splitlines()[0]}") from None
    return plan_from_dict(data, path=path)


def save_plan(plan, path):
    """Write ``plan`` as YAML or JSON (by suffix); returns the path. ``load_plan`` reads it back equal."""
    path = Path(path)
    validate(plan, path)
    suffix = path.suffix.lower()
    data = plan.to_dict()
    if suffix == ".json":
        text = json.dumps(data, indent=2) + "\n"
    elif suffix in (".yaml", ".yml"):
        import yaml

        text = yaml.safe_dump(data, sort_keys=False, default_flow_style=None)
    else:
        raise PlanError(path, f"unknown plan format {suffix!r}; use .yaml, .yml or .json")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return path


def region_masks(x, plan):
    """Rows of a profile in each region.

    Parameters
    ----------
    x : (M,) float array
        Profile x, mm (NaN rows belong to no region).
    plan : RegionPlan

    Returns
    -------
    index : (M,) int array
        Region index into ``plan.regions`` per row, -1 outside every region.
    """
    x = np.asarray(x, dtype=float)
    index = np.full(x.shape, -1, dtype=np.int64)
    for k, region in enumerate(plan.regions):
        lo, hi = plan.x_range(region)
        index[(x >= lo) & (x < hi)] = k
    return index


# --------------------------------------------------------------------------- fitting

def _region_kwargs(region):
    """Keyword arguments of ``pipeline.process_profile`` for one region (None = pipeline default)."""
    kwargs = {"model": region.model, "eps": region.eps, "tool_radius": region.tool_radius}
    if region.threshold is not None:
        kwargs["threshold"] = region.threshold
    if region.sensor is not None:
        kwargs["sensor"] = tuple(region.sensor)
    return kwargs


def _nan_to_none(value):
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


@dataclass(frozen=True)
class RegionResult:
    """The fit of one region of one profile.

    ``summary`` is the region's entry of the ``regions`` list in the JSON output: ``name``,
    ``x_min``, ``x_max``, ``model`` (the fitted model, ``"auto"`` resolved), ``params``, ``r2``,
    ``eps_mm``, ``iterations``, ``n_points``, ``n_valid``, ``burr_present``, ``pvalue``, ``burrs``
    (each with ``region``), ``corner``, ``toolpath`` and ``error`` (None, or why the region could
    not be fitted, e.g. too few valid points). ``rows`` are the region's row indices in the profile.
    """

    name: str
    rows: np.ndarray = field(repr=False)
    summary: dict = field(repr=False)
    result: object = field(default=None, repr=False, compare=False)

    @property
    def model(self):
        return self.summary["model"]

    @property
    def r2(self):
        return self.summary["r2"]

    @property
    def ok(self):
        return self.summary["error"] is None

    def __repr__(self):
        s = self.summary
        if not self.ok:
            return f"RegionResult({self.name!r}, error={s['error']!r})"
        return (f"RegionResult({self.name!r}, model={s['model']!r}, r2={s['r2']}, "
                f"eps_mm={s['eps_mm']}, n_burrs={len(s['burrs'])})")


@dataclass(frozen=True)
class PlanResult:
    """A profile fitted region by region.

    Attributes
    ----------
    plan : RegionPlan
    regions : tuple of RegionResult
        In plan order.
    region_index : (M,) int array
        Region of each input row (index into ``plan.regions``), -1 outside every region.
    inlier, burr : (M,) bool arrays
        Per input row; False outside every region.
    distance : (M,) float array
        Signed orthogonal distance to the row's region fit, mm, + on the sensor side; NaN at
        dropouts, outside every region and in regions that could not be fitted.
    n_points, n_valid : int
    x : (M,) float array
        The input x (for plotting and residual order).
    """

    plan: RegionPlan = field(repr=False)
    regions: tuple
    region_index: np.ndarray = field(repr=False)
    inlier: np.ndarray = field(repr=False)
    burr: np.ndarray = field(repr=False)
    distance: np.ndarray = field(repr=False)
    n_points: int = 0
    n_valid: int = 0
    x: np.ndarray = field(default=None, repr=False, compare=False)

    @property
    def burr_segments(self):
        """All burr segments, each with its ``region``, in plan order."""
        return [b for r in self.regions for b in r.summary["burrs"]]

    def to_json_dict(self):
        """The CLI profile JSON contract, plus ``regions`` and a ``region`` on every burr segment.

        Top-level keys describe the whole plan: ``model`` is ``"plan"``; ``params`` holds every
        region's parameters as ``"<region>.<param>"``; ``r2`` is the worst (smallest) region R^2;
        ``eps_mm`` the largest region epsilon; ``iterations`` the sum over regions; ``corner`` the
        first region corner found (or null); ``toolpath`` the region tool paths concatenated in
        plan (x) order; ``burr_present`` is true if any region has burrs and ``pvalue`` is the
        smallest region p-value (not corrected for the number of regions). Regions that could not
        be fitted are left out of these aggregates (their ``error`` says why).
        """
        fitted = [r.summary for r in self.regions if r.ok]
        r2s = [s["r2"] for s in fitted if s["r2"] is not None]
        epss = [s["eps_mm"] for s in fitted if s["eps_mm"] is not None]
        pvalues = [s["pvalue"] for s in fitted if s["pvalue"] is not None]
        corners = [s["corner"] for s in fitted if s["corner"] is not None]
        params = {f"{s['name']}.{k}": v for s in fitted for k, v in s["params"].items()}
        return {
            "model": "plan",
            "params": params,
            "r2": min(r2s) if r2s else None,
            "eps_mm": max(epss) if epss else None,
            "n_points": int(self.n_points),
            "n_valid": int(self.n_valid),
            "iterations": int(sum(s["iterations"] or 0 for s in fitted)),
            "inlier": self.inlier.astype(int).tolist(),
            "burr": self.burr.astype(int).tolist(),
            "distance_mm": [_nan_to_none(d) for d in self.distance],
            "burrs": self.burr_segments,
            "corner": corners[0] if corners else None,
            "toolpath": [row for s in fitted for row in s["toolpath"]],
            "burr_present": any(bool(s["burr_present"]) for s in fitted),
            "pvalue": min(pvalues) if pvalues else None,
            "regions": [{k: v for k, v in r.summary.items()} for r in self.regions],
        }


def _failed_summary(region, lo, hi, rows, n_valid, message):
    return {"name": region.name, "x_min": lo, "x_max": hi, "model": region.model, "params": {},
            "r2": None, "eps_mm": None, "iterations": 0, "n_points": int(len(rows)),
            "n_valid": int(n_valid), "burr_present": False, "pvalue": None, "burrs": [],
            "corner": None, "toolpath": [], "error": message}


def fit_with_plan(x, z, valid=None, plan=None, rng=None, trackers=None):
    """Fit each region of a profile with its own model, tolerances and cutter.

    Region k is fitted exactly as by hand:
    ``pipeline.process_profile(x[rows], z[rows], valid[rows], model=, eps=, sensor=, tool_radius=,
    threshold=, rng=np.random.default_rng(rng).spawn(len(plan.regions))[k], tracker=trackers[k])``
    with ``rows`` the input rows inside the region's x-range (settings left at None in the plan are
    left to the pipeline's defaults). Results are scattered back to the input rows.

    Parameters
    ----------
    x, z : (M,) float arrays
        Profile coordinates, mm (z NaN at dropouts).
    valid : (M,) bool array, optional
        Valid rows (default: finite z).
    plan : RegionPlan
    rng : {numpy.random.Generator, int}, optional
        Seeds every region's RANSAC (one spawned child generator per region).
    trackers : sequence or None, optional
        One pipeline tracker per region (in plan order), carried from profile to profile along a
        scan: a :class:`deburr_lab.ransac.Tracker`, or a dict (family -> Tracker) as
        :func:`deburr_lab.pipeline.process_scan` uses.

    Returns
    -------
    PlanResult
        A region with too few points (or other bad data) gets an ``error`` instead of a fit; the
        other regions are unaffected.

    Raises
    ------
    DataError
        Arrays of different lengths.
    """
    from deburr_lab.pipeline import process_profile

    if plan is None:
        raise PlanError(None, "fit_with_plan needs a plan")
    x = np.asarray(x, dtype=float)
    z = np.asarray(z, dtype=float)
    valid = np.isfinite(z) if valid is None else np.asarray(valid, dtype=bool)
    if not (x.ndim == 1 and x.shape == z.shape == valid.shape):
        raise DataError(None, f"x, z and valid must be 1-D arrays of one length, got shapes "
                              f"{x.shape}, {z.shape}, {valid.shape}")
    valid = valid & np.isfinite(z) & np.isfinite(x)
    n_regions = len(plan.regions)
    if trackers is not None and len(trackers) != n_regions:
        raise DataError(None, f"need one tracker per region ({n_regions}), got {len(trackers)}")
    rngs = np.random.default_rng(rng).spawn(n_regions)
    index = region_masks(x, plan)
    inlier = np.zeros(x.shape, dtype=bool)
    burr = np.zeros(x.shape, dtype=bool)
    distance = np.full(x.shape, np.nan)
    results = []
    for k, region in enumerate(plan.regions):
        lo, hi = plan.x_range(region)
        rows = np.flatnonzero(index == k)
        n_valid = int(valid[rows].sum())
        if region.min_points is not None and n_valid < region.min_points:
            message = (f"only {n_valid} valid points; the plan asks for at least "
                       f"{region.min_points}")
            results.append(RegionResult(region.name, rows,
                                        _failed_summary(region, lo, hi, rows, n_valid, message)))
            continue
        try:
            res = process_profile(x[rows], z[rows], valid[rows], rng=rngs[k],
                                  tracker=None if trackers is None else trackers[k],
                                  **_region_kwargs(region))
        except DataError as err:
            results.append(RegionResult(region.name, rows,
                                        _failed_summary(region, lo, hi, rows, n_valid,
                                                        err.message)))
            continue
        d = res.to_json_dict()
        inlier[rows] = np.asarray(d["inlier"], dtype=bool)
        burr[rows] = np.asarray(d["burr"], dtype=bool)
        distance[rows] = np.array([np.nan if v is None else v for v in d["distance_mm"]],
                                  dtype=float)
        summary = {
            "name": region.name, "x_min": lo, "x_max": hi, "model": d["model"],
            "params": d["params"], "r2": d["r2"], "eps_mm": d["eps_mm"],
            "iterations": d["iterations"], "n_points": d["n_points"], "n_valid": d["n_valid"],
            "burr_present": bool(d["burr_present"]), "pvalue": d["pvalue"],
            "burrs": [{**b, "region": region.name} for b in d["burrs"]],
            "corner": d["corner"], "toolpath": d["toolpath"], "error": None,
        }
        results.append(RegionResult(region.name, rows, summary, res))
    return PlanResult(plan=plan, regions=tuple(results), region_index=index, inlier=inlier,
                      burr=burr, distance=distance, n_points=int(x.size),
                      n_valid=int(valid.sum()), x=x)


@dataclass(frozen=True)
class ScanPlanResult:
    """Every profile of a scan fitted with one plan.

    Attributes
    ----------
    plan : RegionPlan
    profiles : tuple of PlanResult
        One per scan profile, in scan order.
    ids : (N,) int array
        Profile ids.
    y : (N,) float array
        Profile positions along the scan, mm.
    width : int
        M, the scan's row count per profile (for the (N, M) arrays).
    elapsed_s : float
        Wall time of the fit, seconds (the only non-deterministic number; not compared).
    """

    plan: RegionPlan = field(repr=False)
    profiles: tuple = field(repr=False)
    ids: np.ndarray = field(repr=False)
    y: np.ndarray = field(repr=False)
    width: int = 0
    elapsed_s: float = field(default=0.0, compare=False)

    def __repr__(self):
        n_burrs = sum(len(p.burr_segments) for p in self.profiles)
        return (f"ScanPlanResult(plan={self.plan.name!r}, n_profiles={len(self.profiles)}, "
                f"regions={list(self.plan.names)}, n_burr_segments={n_burrs}, "
                f"elapsed_s={self.elapsed_s:.2f})")

    def __len__(self):
        return len(self.profiles)

    def to_json_dict(self):
        """``{"profiles": [...]}`` (each profile's :meth:`PlanResult.to_json_dict` plus ``profile``,
        its id) and ``plan`` (the plan as in its file)."""
        profiles = []
        for pid, result in zip(self.ids, self.profiles):
            profiles.append({"profile": int(pid), **result.to_json_dict()})
        return {"profiles": profiles, "plan": self.plan.to_dict()}

    def arrays(self):
        """The ``scan --npz`` arrays: ``inlier``, ``burr`` (N, M) bool, ``distance_mm`` (N, M)
        (NaN where undefined), ``region`` (N, M) int (-1 outside), per-profile ``model``
        ("plan"), ``r2``, ``eps_mm``, ``iterations``, ``burr_present``, ``profile`` (ids), ``y``,
        and per profile and region ``region_names`` (R,), ``region_model``, ``region_r2``,
        ``region_eps_mm``, ``region_iterations``, ``region_burr_present`` (N, R)."""
        n, m, n_regions = len(self.profiles), self.width, len(self.plan.regions)
        out = {
            "inlier": np.zeros((n, m), dtype=bool), "burr": np.zeros((n, m), dtype=bool),
            "distance_mm": np.full((n, m), np.nan), "region": np.full((n, m), -1, dtype=np.int16),
            "model": np.array(["plan"] * n), "r2": np.full(n, np.nan), "eps_mm": np.full(n, np.nan),
            "iterations": np.zeros(n, dtype=np.int64), "burr_present": np.zeros(n, dtype=bool),
            "profile": np.asarray(self.ids, dtype=np.int64), "y": np.asarray(self.y, dtype=float),
            "region_names": np.array(self.plan.names),
            "region_model": np.full((n, n_regions), "", dtype=object),
            "region_r2": np.full((n, n_regions), np.nan),
            "region_eps_mm": np.full((n, n_regions), np.nan),
            "region_iterations": np.zeros((n, n_regions), dtype=np.int64),
            "region_burr_present": np.zeros((n, n_regions), dtype=bool),
        }
        for i, result in enumerate(self.profiles):
            k = result.n_points
            out["inlier"][i, :k] = result.inlier
            out["burr"][i, :k] = result.burr
            out["distance_mm"][i, :k] = result.distance
            out["region"][i, :k] = result.region_index
            top = result.to_json_dict()
            out["r2"][i] = np.nan if top["r2"] is None else top["r2"]
            out["eps_mm"][i] = np.nan if top["eps_mm"] is None else top["eps_mm"]
            out["iterations"][i] = top["iterations"]
            out["burr_present"][i] = top["burr_present"]
            for j, region in enumerate(result.regions):
                s = region.summary
                out["region_model"][i, j] = s["model"] if region.ok else ""
                out["region_r2"][i, j] = np.nan if s["r2"] is None else s["r2"]
                out["region_eps_mm"][i, j] = np.nan if s["eps_mm"] is None else s["eps_mm"]
                out["region_iterations"][i, j] = s["iterations"] or 0
                out["region_burr_present"][i, j] = s["burr_present"]
        out["region_model"] = out["region_model"].astype(str)
        return out

    def burr_height_map(self):
        """(N, M) burr height, mm: the sensor-side distance at burr rows, 0 elsewhere (NaN at
        rows that are not valid fitted data)."""
        arrays = self.arrays()
        height = np.where(arrays["burr"], arrays["distance_mm"], 0.0)
        height[~np.isfinite(arrays["distance_mm"])] = np.nan
        return height


def _make_trackers(n):
    # What pipeline.process_scan passes as ``tracker``: a dict family -> ransac.Tracker that the
    # pipeline fills on first use (with the region's threshold), so a region is tracked exactly
    # as a whole profile is, also with model "auto".
    return [{} for _ in range(n)]


def fit_scan_with_plan(scan, plan, rng=None, track=True, progress=None):
    """Fit every profile of a scan with a plan, tracking each region's model along the scan.

    Parameters
    ----------
    scan : deburr_lab.io.Scan
    plan : RegionPlan
    rng : {numpy.random.Generator, int}, optional
        Profile i uses ``np.random.default_rng(rng).spawn(len(scan))[i]`` as its ``rng`` in
        :func:`fit_with_plan`.
    track : bool
        Carry one tracker per region from profile to profile (the region's fit on the previous
        profile seeds the next, :class:`deburr_lab.ransac.Tracker`; this makes long scans fast).
    progress : bool or None
        tqdm progress bar; None shows it only on a terminal.

    Returns
    -------
    ScanPlanResult
    """
    import time

    from tqdm.auto import tqdm

    n = len(scan)
    rngs = np.random.default_rng(rng).spawn(n)
    trackers = _make_trackers(len(plan.regions)) if track else None
    start = time.perf_counter()
    results = []
    disable = None if progress is None else not progress
    for i in tqdm(range(n), desc=f"plan {plan.name}", unit="profile", disable=disable,
                  leave=False):
        prof = scan.profile(i)
        results.append(fit_with_plan(prof.x, prof.z, prof.valid, plan, rng=rngs[i],
                                     trackers=trackers))
    elapsed = time.perf_counter() - start
    return ScanPlanResult(plan=plan, profiles=tuple(results), ids=np.asarray(scan.ids),
                          y=np.asarray(scan.y, dtype=float), width=int(scan.x.shape[1]),
                          elapsed_s=elapsed)
