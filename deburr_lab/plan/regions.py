"""Region plans: which model, tolerances and cutter to use where along a cross-section.

A section of a part is rarely one curve: a grooved block is a left face, a groove floor and a
right face (paper, Sec. 2.1 step 2: "the contours are divided into n segments ... and the
mathematical models for the different curves are determined accordingly"). A :class:`RegionPlan`
names those regions - by x-range in profile coordinates, or by segment index of a CAD section
polyline - and gives each its own curve model (or ``"auto"``), RANSAC threshold, burr tolerance
epsilon, sensor position and cutter radius. Plans are small YAML or JSON files, written by hand or
by the scan explorer (:mod:`deburr_lab.viz.explorer`); :mod:`deburr_lab.plan.fit` fits them.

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
from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from deburr_lab import models
from deburr_lab.errors import PlanError
from deburr_lab.toolpath.path import DEFAULT_RADIUS

__all__ = ['Region', 'RegionPlan', 'load_plan', 'save_plan', 'plan_from_dict', 'plan_from_section', 'validate', 'region_masks', 'AUTO']


AUTO = models.AUTO

# Keys a region may carry in a plan file; anything else is a typo worth an error.
_REGION_KEYS = ("name", "x_min", "x_max", "segment", "model", "threshold", "eps", "sensor",
                "tool_radius", "min_points")

_PLAN_KEYS = ("name", "regions", "defaults", "section", "notes")

# Default cutter: the paper's 6 mm end mill (deburr_lab.toolpath.DEFAULT_RADIUS).
DEFAULT_TOOL_RADIUS = DEFAULT_RADIUS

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
