"""Scan explorer for JupyterLab: step through a scan, edit a region plan, watch the fits update.

:class:`ScanExplorer` builds plain ipywidgets around a :class:`deburr_lab.io.Scan` and a
:class:`deburr_lab.plan.RegionPlan`: a profile slider, a region selector with its x-range, a model
selector over the catalog (``deburr_lab.models.MODELS`` plus ``auto``), threshold / epsilon /
cutter-radius sliders, and buttons to split or remove a region and to save the plan. Every change
refits the current profile with :func:`deburr_lab.plan.fit_with_plan` and redraws one static
matplotlib figure (fit, burr points, cutter path; residuals with the epsilon band) into an
``ipywidgets.Image`` - no ipympl or display needed, so the explorer also runs headless, with its
callbacks driven from code (``explorer.widgets["profile"].value = 10``).

:func:`scan_cloud` / :func:`render_scan3d` give the 3D view of a whole scan coloured by burr height
(pyvista; an unshown plotter, screenshot off screen).

:class:`PathExplorer` (from :mod:`deburr_lab.viz.pathview`, issue 15 req. 5) steps along a robot
tool path: a slider over its rows, the pose in its section and in 3D.
"""
import dataclasses
import html
import io
import os

import numpy as np

from deburr_lab.errors import DataError, PlanError
from deburr_lab.io.formats import read_scan
from deburr_lab.models import AUTO, MODELS, get_model
from deburr_lab.plan.fit import fit_scan_with_plan, fit_with_plan
from deburr_lab.plan.regions import Region, RegionPlan, load_plan, save_plan, validate
from deburr_lab.selection.residuals import residual_tests
from deburr_lab.viz import render3d
from deburr_lab.viz.images import png_bytes
from deburr_lab.viz.pathview import PathExplorer
from deburr_lab.viz.plotting import clip_to_view, robust_limits
from deburr_lab.viz.style import (
    COLORS,
    burr_cmap,
    category_colors,
    format_length,
    format_number,
    format_pvalue,
    house_style,
)

__all__ = [
    "ScanExplorer", "default_plan", "draw_plan_fit", "draw_plan_residuals", "region_colors",
    "verdict",
    "region_statistics", "scan_cloud", "render_scan3d", "burr_height_rows", "PathExplorer",
]

# Slider value meaning "let the pipeline choose" for threshold and epsilon.
AUTO_VALUE = 0.0


def region_colors(n):
    """``n`` distinct colour-blind-safe colours for regions (the house's Okabe-Ito, cycled), as
    RGB tuples."""
    from matplotlib.colors import to_rgb

    return [to_rgb(c) for c in category_colors(n)]


def default_plan(scan, model=AUTO):
    """One region over the whole x extent of ``scan`` (a starting point to split)."""

    x = scan.x[scan.valid]
    if x.size == 0:
        raise PlanError(scan.source, "scan has no valid points to make a plan for")
    pitch = _pitch(scan)
    lo, hi = float(np.min(x)), float(np.max(x)) + pitch
    return RegionPlan(regions=(Region("region1", lo, hi, model=model),), name="plan")


def _pitch(scan):
    dx = np.abs(np.diff(scan.x, axis=1))
    dx = dx[np.isfinite(dx) & (dx > 0)]
    return float(np.median(dx)) if dx.size else 0.1


def _model_of(summary):

    return get_model(summary["model"]).from_params(**summary["params"])


def region_statistics(result):
    """Residual statistics of every region of a :class:`deburr_lab.plan.PlanResult`.

    Returns
    -------
    list of dict
        Per region: ``name``, ``model``, ``r2``, ``eps_mm``, ``iterations``, ``n_valid``,
        ``n_inliers``, ``mean_mm`` / ``std_mm`` / ``max_abs_mm`` of the inlier residuals,
        ``n_burr_points``, ``n_burrs``, ``max_height_mm``, ``pvalue``, ``error``, and the paper's
        residual-plot criteria (:func:`deburr_lab.selection.residual_tests` on the inlier
        residuals along x): ``runs_pvalue``, ``durbin_watson``, ``structure_pvalue``,
        ``residuals_ok`` and ``residual_reasons`` (None when there are fewer than 12 inliers).
    """

    rows = []
    for k, region in enumerate(result.regions):
        s = region.summary
        mask = result.region_index == k
        inl = mask & result.inlier & np.isfinite(result.distance)
        res = result.distance[inl]
        heights = [b["height_mm"] for b in s["burrs"]]
        tests = None
        if res.size >= 12:
            order = np.argsort(result_x(result)[inl], kind="stable")
            try:
                tests = residual_tests(res[order], positions=result_x(result)[inl][order])
            except DataError:
                tests = None
        rows.append({
            "name": region.name, "model": s["model"], "r2": s["r2"], "eps_mm": s["eps_mm"],
            "iterations": s["iterations"], "n_valid": s["n_valid"], "n_inliers": int(inl.sum()),
            "mean_mm": float(np.mean(res)) if res.size else None,
            "std_mm": float(np.std(res)) if res.size else None,
            "max_abs_mm": float(np.max(np.abs(res))) if res.size else None,
            "n_burr_points": int((mask & result.burr).sum()), "n_burrs": len(s["burrs"]),
            "max_height_mm": max(heights) if heights else None, "pvalue": s["pvalue"],
            "error": s["error"],
            "runs_pvalue": None if tests is None else float(tests.runs_pvalue),
            "durbin_watson": None if tests is None else float(tests.durbin_watson),
            "structure_pvalue": None if tests is None else float(tests.structure_pvalue),
            "residuals_ok": None if tests is None else bool(tests.passed),
            "residual_reasons": None if tests is None else list(tests.reasons),
        })
    return rows


def result_x(result):
    """The x of every input row of a PlanResult (kept by :func:`deburr_lab.plan.fit_with_plan`)."""
    return result.x


def draw_plan_fit(ax, x, z, result, highlight=None, title=None):
    """Draw a profile fitted with a plan: points, region spans, fits, burr points, cutter path.

    Parameters
    ----------
    ax : matplotlib Axes
    x, z : (M,) float arrays
        The profile (z NaN at dropouts).
    result : deburr_lab.plan.PlanResult
    highlight : str, optional
        Name of a region to shade more strongly (the one being edited).

    Returns
    -------
    dict
        The artists drawn, by kind (``"points"``, ``"fits"``, ``"burrs"``, ``"toolpath"``).
    """
    plan = result.plan
    colors = region_colors(len(plan.regions))
    drawn = {"fits": [], "toolpath": []}
    ok = np.isfinite(z)
    drawn["points"] = ax.plot(x[ok], z[ok], ".", color=COLORS["outlier"], ms=1.5,
                              label="profile")[0]
    for k, (region, rr) in enumerate(zip(plan.regions, result.regions)):
        lo, hi = plan.x_range(region)
        ax.axvspan(lo, hi, color=colors[k], alpha=0.18 if region.name == highlight else 0.07,
                   lw=0)
        if not rr.ok:
            continue
        xs = x[rr.rows][np.isfinite(z[rr.rows])]
        span = (float(xs.min()), float(xs.max())) if xs.size else (lo, hi)
        curve = _model_of(rr.summary).evaluate(x_range=span, n=200)
        drawn["fits"].append(ax.plot(curve[:, 0], curve[:, 1], "-", color=colors[k], lw=1.0,
                                     label=f"{region.name}: {rr.model}")[0])
        path = np.asarray(rr.summary["toolpath"], dtype=float).reshape(-1, 4)
        if len(path):
            first = not drawn["toolpath"]
            drawn["toolpath"].append(ax.plot(path[:, 0], path[:, 1], "--", color=colors[k],
                                             lw=0.8, label="cutter centres" if first else None)[0])
    b = result.burr
    drawn["burrs"] = ax.plot(x[b], z[b], "o", color=COLORS["burr"], ms=2.5,
                             label="burr points")[0]
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("z (mm)")
    # Beside the axes: a legend inside would cover profile points somewhere on a wide scan.
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    if title:
        ax.set_title(title)
    return drawn


def draw_plan_residuals(ax, x, result, title=None):
    """Residual plot (signed distance, + on the sensor side) of every region with its +-eps band.

    Returns
    -------
    list
        One scatter artist per fitted region.
    """
    plan = result.plan
    colors = region_colors(len(plan.regions))
    drawn = []
    keep = [0.0]           # what the view must show: the eps bands, the burr points
    for k, (region, rr) in enumerate(zip(plan.regions, result.regions)):
        if not rr.ok:
            continue
        rows = rr.rows
        d = result.distance[rows]
        ok = np.isfinite(d)
        inl = result.inlier[rows] & ok
        drawn.append(ax.plot(x[rows][inl], d[inl], ".", color=colors[k], ms=1.5,
                             label=region.name)[0])
        ax.plot(x[rows][ok & ~inl], d[ok & ~inl], "x", color=colors[k], ms=2.5, mew=0.5)
        eps = rr.summary["eps_mm"]
        if eps is not None:
            lo, hi = plan.x_range(region)
            ax.hlines([eps, -eps], lo, hi, colors=[colors[k]], linestyles="--", lw=0.7)
            keep += [eps, -eps]
        b = result.burr[rows] & ok
        if b.any():
            keep.append(float(d[b].max()))
    # robust limits: a few stray points far off are drawn at the edge and counted
    ok = np.isfinite(result.distance) & (result.region_index >= 0)
    lo, hi = robust_limits(result.distance[ok], include=keep)
    n_out = sum(clip_to_view(ax, x[ok], result.distance[ok], lo, hi))
    if n_out:
        ax.text(0.99, 0.02, f"{n_out} point(s) beyond the view, at its edge", ha="right",
                va="bottom", transform=ax.transAxes, fontsize=6, color="0.3")
    ax.axhline(0.0, color="0.3", lw=0.5)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("residual (mm, ± ε dashed)")
    if drawn:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    if title:
        ax.set_title(title)
    return drawn


def _fmt(value, spec=".4g"):
    return "-" if value is None else format(value, spec)


def _length(value):
    return "–" if value is None else format_length(value)


def verdict(row, alpha=0.01):
    """A region's verdict for the live table: ``(word, reason)``, word pass / warn / fail.

    - fail: the region was not fitted, or its residual plot fails the paper's criteria
      (:func:`deburr_lab.selection.residual_tests`: the model does not describe the section);
    - warn: the residual tests could not run (fewer than 12 inliers), or a test is significant
      (p < ``alpha``) with an effect below its limit (structure the model leaves, small enough
      not to fail), or fewer than half of the valid points are inliers;
    - pass: otherwise.
    """
    if row["error"]:
        return "fail", f"not fitted: {row['error']}"
    if row["residuals_ok"] is None:
        return "warn", "fewer than 12 inliers: residual plot not tested"
    if not row["residuals_ok"]:
        return "fail", "residual plot: " + "; ".join(row["residual_reasons"])
    notes = []
    if row["runs_pvalue"] is not None and row["runs_pvalue"] < alpha:
        notes.append(f"runs test p {format_pvalue(row['runs_pvalue'])} (effect within limit)")
    if row["structure_pvalue"] is not None and row["structure_pvalue"] < alpha:
        notes.append(f"structure p {format_pvalue(row['structure_pvalue'])} "
                     "(effect within limit)")
    if row["n_valid"] and row["n_inliers"] < 0.5 * row["n_valid"]:
        notes.append(f"only {row['n_inliers']} of {row['n_valid']} points are inliers")
    if notes:
        return "warn", "; ".join(notes)
    return "pass", "residuals random: every residual-plot criterion met"


_VERDICT_STYLE = {"pass": COLORS["pass"], "warn": COLORS["warn"], "fail": COLORS["fail"]}
# One-line headers; the unit is in the header, so the cells carry numbers only where a reader
# compares columns (R², counts), and lengths written with their unit (µm below 1 mm).
_HEADERS = (("region", "region"), ("model", "model"), ("R²", "R² of the fit"),
            ("verdict", "residual plot verdict (hover for the reason)"),
            ("ε", "burr threshold epsilon"), ("iter", "RANSAC iterations"),
            ("inliers", "inliers / valid points"), ("sd", "inlier residual standard deviation"),
            ("max |r|", "largest inlier residual"), ("burrs", "burr segments"),
            ("max h", "tallest burr"), ("burr p", "p-value of the longest run beyond epsilon"),
            ("runs p", "runs test p-value of the residual plot"),
            ("DW", "Durbin-Watson statistic (2 = no autocorrelation)"))
# The verdict stands next to the R² it qualifies (issue 13 req. 6), marked where it is not a pass.
_VERDICT_MARK = {"pass": "pass", "warn": "⚠ warn", "fail": "⚠ fail"}


def _stats_html(rows, current=None):
    head = "".join(f"<th title='{html.escape(tip)}'>{html.escape(h)}</th>"
                   for h, tip in _HEADERS)
    body = []
    for r in rows:
        style = " style='font-weight:bold'" if r["name"] == current else ""
        word, reason = verdict(r)
        cell = (f"<td title='{html.escape(reason, quote=True)}' "
                f"style='color:{_VERDICT_STYLE[word]};font-weight:bold'>{_VERDICT_MARK[word]}</td>")
        if r["error"]:
            body.append(f"<tr{style}><td>{html.escape(r['name'])}</td><td>–</td><td>–</td>"
                        f"{cell}<td colspan={len(_HEADERS) - 4}>not fitted</td></tr>")
            continue
        r2 = "–" if r["r2"] is None else f"{r['r2']:.4f}"
        body.append(
            f"<tr{style}><td>{html.escape(r['name'])}</td><td>{html.escape(r['model'])}</td>"
            f"<td>{r2}</td>{cell}<td>{_length(r['eps_mm'])}</td><td>{r['iterations']}</td>"
            f"<td>{r['n_inliers']}/{r['n_valid']}</td><td>{_length(r['std_mm'])}</td>"
            f"<td>{_length(r['max_abs_mm'])}</td><td>{r['n_burrs']}</td>"
            f"<td>{_length(r['max_height_mm'])}</td><td>{format_pvalue(r['pvalue'])}</td>"
            f"<td>{format_pvalue(r['runs_pvalue'])}</td>"
            f"<td>{'–' if r['durbin_watson'] is None else format_number(r['durbin_watson'], 2)}"
            f"</td></tr>")
    reasons = [f"<li><b>{html.escape(r['name'])}</b>: {html.escape(verdict(r)[1])}</li>"
               for r in rows if verdict(r)[0] != "pass"]
    below = f"<ul style='margin:0.2em 0;font-size:0.85em'>{''.join(reasons)}</ul>" if reasons else ""
    return (f"<table style='border-collapse:collapse;white-space:nowrap'>"
            f"<tr>{head}</tr>{''.join(body)}</table>{below}")


class ScanExplorer:
    """Interactive region-plan editor over a scan (ipywidgets + a static matplotlib figure).

    Parameters
    ----------
    scan : deburr_lab.io.Scan or path
        The scan, or any file :func:`deburr_lab.io.read_scan` reads (CSV, NPZ, SICK JSON, PLY/PCD).
    plan : deburr_lab.plan.RegionPlan or path, optional
        Starting plan or plan file (default: :func:`default_plan`, one ``auto`` region).
    rng : {numpy.random.Generator, int}, optional
        Seed of every refit (the same seed each time, so moving a slider back restores the fit).
    figsize : (2,) tuple of float
        Figure size, inches.
    dpi : int
        Resolution of the figure image.

    Attributes
    ----------
    widgets : dict of str -> ipywidgets.Widget
        ``profile``, ``region``, ``x_range``, ``model``, ``threshold``, ``eps``, ``tool_radius``,
        ``split``, ``remove``, ``plan_path``, ``save``, ``view3d``, ``stats``, ``message``,
        ``figure``, ``image3d``. Setting a value runs the same callbacks as the user would.
    state : dict
        ``profile`` (index), ``region`` (name being edited), ``updates`` (refits so far).
    plan : RegionPlan
        The plan as edited so far.
    result : deburr_lab.plan.PlanResult
        Fit of the current profile with the current plan.
    stats : list of dict
        :func:`region_statistics` of ``result`` (what the stats table shows).
    ui : ipywidgets.VBox
        The assembled interface (also shown when the explorer is the last expression of a cell).
    """

    def __init__(self, scan, plan=None, rng=0, figsize=(9.0, 6.0), dpi=80):
        import ipywidgets as w
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure


        if isinstance(scan, (str, os.PathLike)):

            scan = read_scan(scan)
        if plan is not None and not isinstance(plan, RegionPlan):
            plan = load_plan(plan)
        if len(scan) == 0:
            raise PlanError(scan.source, "scan has no profiles")
        self.scan = scan
        self.plan = validate(plan) if plan is not None else default_plan(scan)
        self.rng = rng
        self.dpi = dpi
        self.state = {"profile": 0, "region": self.plan.regions[0].name, "updates": 0}
        self.result = None
        self.stats = []
        self._syncing = False
        self._figure = Figure(figsize=figsize)
        FigureCanvasAgg(self._figure)

        x = scan.x[scan.valid]
        pitch = _pitch(scan)
        self._x_lo = float(np.min(x)) - pitch
        self._x_hi = float(np.max(x)) + 2 * pitch
        region = self.plan.regions[0]
        lo, hi = self.plan.x_range(region)
        layout = w.Layout(width="95%")
        style = {"description_width": "initial"}
        self.widgets = {
            "profile": w.IntSlider(value=0, min=0, max=len(scan) - 1, description="profile",
                                   continuous_update=False, layout=layout),
            "region": w.Dropdown(options=list(self.plan.names), value=region.name,
                                 description="region"),
            "x_range": w.FloatRangeSlider(value=(max(lo, self._x_lo), min(hi, self._x_hi)),
                                          min=self._x_lo, max=self._x_hi, step=pitch,
                                          description="x range (mm)", readout_format=".2f",
                                          continuous_update=False, layout=layout, style=style),
            "model": w.Dropdown(options=[AUTO, *MODELS], value=region.model,
                                description="model"),
            "threshold": w.FloatSlider(value=region.threshold or AUTO_VALUE, min=0.0, max=1.0,
                                       step=0.005, readout_format=".3f",
                                       description="RANSAC threshold (0 = auto)",
                                       continuous_update=False, layout=layout, style=style),
            "eps": w.FloatSlider(value=AUTO_VALUE if isinstance(region.eps, str) else region.eps,
                                 min=0.0, max=1.0, step=0.005, readout_format=".3f",
                                 description="epsilon mm (0 = auto)", continuous_update=False,
                                 layout=layout, style=style),
            "tool_radius": w.FloatSlider(value=region.tool_radius, min=0.0, max=10.0, step=0.1,
                                         description="cutter radius mm", continuous_update=False,
                                         layout=layout, style=style),
            "split": w.Button(description="split region"),
            "remove": w.Button(description="remove region"),
            "plan_path": w.Text(value=f"{self.plan.name}.yaml", description="plan file"),
            "save": w.Button(description="save plan"),
            "view3d": w.Button(description="3D burr view"),
            "stats": w.HTML(),
            "message": w.HTML(),
            "figure": w.Image(format="png"),
            "image3d": w.Image(format="png"),
        }
        wd = self.widgets
        wd["profile"].observe(self._on_profile, names="value")
        wd["region"].observe(self._on_region, names="value")
        for key in ("x_range", "model", "threshold", "eps", "tool_radius"):
            wd[key].observe(self._on_setting, names="value")
        wd["split"].on_click(lambda _: self.split_region())
        wd["remove"].on_click(lambda _: self.remove_region())
        wd["save"].on_click(lambda _: self._save_clicked())
        wd["view3d"].on_click(lambda _: self.show_3d())
        self.ui = w.VBox([
            wd["profile"],
            w.HBox([wd["region"], wd["model"], wd["split"], wd["remove"]]),
            wd["x_range"], wd["threshold"], wd["eps"], wd["tool_radius"],
            wd["stats"], wd["figure"],
            w.HBox([wd["plan_path"], wd["save"], wd["view3d"]]), wd["message"], wd["image3d"],
        ])
        self.update()

    # ------------------------------------------------------------------ callbacks
    def _on_profile(self, change):
        self.state["profile"] = int(change["new"])
        self.update()

    def _on_region(self, change):
        if self._syncing or change["new"] is None:
            return
        self.state["region"] = change["new"]
        self._sync_controls()
        self.update()

    def _on_setting(self, change):
        if self._syncing:
            return
        wd = self.widgets
        lo, hi = wd["x_range"].value
        changes = {
            "model": wd["model"].value,
            "threshold": None if wd["threshold"].value <= AUTO_VALUE else float(wd["threshold"].value),
            "eps": "auto" if wd["eps"].value <= AUTO_VALUE else float(wd["eps"].value),
            "tool_radius": float(wd["tool_radius"].value),
        }
        region = self.plan.region(self.state["region"])
        # Only a move of the range slider changes the range: the slider clamps a plan range that
        # reaches past the scan, and another setting's change must not write that clamp back.
        if region.segment is None and change.get("owner") is wd["x_range"]:
            changes.update(x_min=float(lo), x_max=float(hi))
        try:
            self.plan = self.plan.replace_region(region.name, **changes)
        except PlanError as err:
            self._message(f"not applied: {err.message}", error=True)
            self._sync_controls()
            return
        self._message("")
        self.update()

    def _sync_controls(self):
        """Show the current region's settings in the controls without triggering refits."""
        region = self.plan.region(self.state["region"])
        lo, hi = self.plan.x_range(region)
        wd = self.widgets
        self._syncing = True
        try:
            wd["region"].options = list(self.plan.names)
            wd["region"].value = region.name
            wd["x_range"].value = (max(lo, self._x_lo), min(hi, self._x_hi))
            wd["x_range"].disabled = region.segment is not None
            wd["model"].value = region.model
            wd["threshold"].value = region.threshold or AUTO_VALUE
            wd["eps"].value = AUTO_VALUE if isinstance(region.eps, str) else region.eps
            wd["tool_radius"].value = region.tool_radius
        finally:
            self._syncing = False

    def _message(self, text, error=False):
        color = "crimson" if error else "black"
        self.widgets["message"].value = (f"<span style='color:{color}'>{html.escape(text)}</span>"
                                         if text else "")

    def _save_clicked(self):
        try:
            path = self.save_plan(self.widgets["plan_path"].value)
        except PlanError as err:
            self._message(str(err), error=True)
            return
        self._message(f"saved {path}")

    # ------------------------------------------------------------------ actions
    def update(self):
        """Refit the current profile with the current plan and redraw the figure and statistics."""

        prof = self.scan.profile(self.state["profile"])
        self.result = fit_with_plan(prof.x, prof.z, prof.valid, self.plan, rng=self.rng)
        self.stats = region_statistics(self.result)
        self.state["updates"] += 1
        self.widgets["stats"].value = _stats_html(self.stats, self.state["region"])
        self.widgets["figure"].value = self.render_png()
        return self.result

    def render_png(self):
        """The explorer's figure (fit above, residuals below) of the current state, PNG bytes."""
        prof = self.scan.profile(self.state["profile"])
        fig = self._figure
        fig.clear()
        with house_style():
            fig.set_layout_engine("constrained")
            ax_fit, ax_res = fig.subplots(2, 1, sharex=True, height_ratios=(2, 1))
            y = f", y = {prof.y:.2f} mm" if np.isfinite(prof.y) else ""
            draw_plan_fit(ax_fit, prof.x, prof.z, self.result, highlight=self.state["region"],
                          title=f"profile {prof.id}{y}  (plan {self.plan.name})")
            draw_plan_residuals(ax_res, prof.x, self.result)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=self.dpi, metadata={"Software": None})
        return buf.getvalue()

    def split_region(self, at=None):
        """Split the current region in two at ``at`` (default: its middle); edits ``plan``."""

        region = self.plan.region(self.state["region"])
        lo, hi = self.plan.x_range(region)
        at = 0.5 * (lo + hi) if at is None else float(at)
        if not lo < at < hi:
            raise PlanError(None, f"split point {at:g} is not inside region {region.name!r} "
                                  f"[{lo:g}, {hi:g})")
        base = dataclasses.replace(region, segment=None)
        names = set(self.plan.names)
        k = 2
        while f"{region.name}_{k}" in names:
            k += 1
        left = dataclasses.replace(base, x_min=lo, x_max=at)
        right = dataclasses.replace(base, name=f"{region.name}_{k}", x_min=at, x_max=hi)
        regions = []
        for r in self.plan.regions:
            regions.extend((left, right) if r.name == region.name else (r,))
        self.plan = dataclasses.replace(self.plan, regions=tuple(regions))
        self._sync_controls()
        self.update()
        return self.plan

    def remove_region(self, name=None):
        """Remove a region (default: the current one); the last region cannot be removed."""
        name = self.state["region"] if name is None else name
        if len(self.plan.regions) == 1:
            self._message("a plan needs at least one region", error=True)
            return self.plan
        regions = tuple(r for r in self.plan.regions if r.name != name)
        self.plan = dataclasses.replace(self.plan, regions=regions)
        self.state["region"] = regions[0].name
        self._sync_controls()
        self.update()
        return self.plan

    def save_plan(self, path):
        """Write the current plan (YAML or JSON by suffix); returns the path."""

        return save_plan(self.plan, path)

    def show_3d(self, stride=None, rng=0, window_size=(800, 500)):
        """Fit the whole scan (every ``stride``-th profile) with the current plan and show a static
        off-screen render of the point cloud coloured by burr height in ``widgets["image3d"]``.

        Returns
        -------
        bytes
            The PNG shown.
        """

        n = len(self.scan)
        stride = max(1, n // 200) if stride is None else int(stride)
        scan = self.scan.every(stride)
        result = fit_scan_with_plan(scan, self.plan, rng=rng, progress=False)
        plotter = render_scan3d(scan, result, window_size=window_size)
        try:
            image = plotter.screenshot(return_img=True)
        finally:
            plotter.close()
        png = png_bytes(image)
        self.widgets["image3d"].value = png
        return png

    def _ipython_display_(self):
        from IPython.display import display

        display(self.ui)


# --------------------------------------------------------------------------- 3D view

def burr_height_rows(scan_result):
    """(N, M) burr height, mm, of a :class:`deburr_lab.plan.ScanPlanResult`: the sensor-side
    distance at burr rows, 0 at other fitted rows, NaN where nothing was fitted."""
    return scan_result.burr_height_map()


def scan_cloud(scan, scan_result=None):
    """The scan as a pyvista point cloud ``(x, y, z)`` with point data ``burr_height`` (mm).

    Parameters
    ----------
    scan : deburr_lab.io.Scan
    scan_result : deburr_lab.plan.ScanPlanResult, optional
        Fit of the scan; without it every point has burr height 0.

    Returns
    -------
    pyvista.PolyData
        Valid points only; ``burr_height`` is 0 away from burrs (and where nothing was fitted).
    """
    pv = render3d.pyvista()

    y = np.broadcast_to(np.asarray(scan.y, dtype=float)[:, None], scan.x.shape)
    y = np.where(np.isfinite(y), y, np.arange(len(scan))[:, None].astype(float))
    valid = scan.valid & np.isfinite(scan.z)
    pts = np.column_stack([scan.x[valid], y[valid], scan.z[valid]])
    if scan_result is None:
        height = np.zeros(len(pts))
    else:
        h = scan_result.burr_height_map()
        height = np.nan_to_num(h[valid], nan=0.0)
    cloud = pv.PolyData(pts)
    cloud.point_data["burr_height"] = height
    return cloud


def render_scan3d(scan, scan_result=None, window_size=(900, 600), point_size=2.0, clim=None,
                  cmap=None):
    """An unshown off-screen pyvista plotter of the scan coloured by burr height.

    Points away from burrs are light grey; burr points are drawn larger, coloured by height.

    Call ``plotter.screenshot(path)`` (or ``.show()`` where there is a display), then
    ``plotter.close()``.

    Parameters
    ----------
    scan : deburr_lab.io.Scan
    scan_result : deburr_lab.plan.ScanPlanResult, optional
    clim : (2,) tuple of float, optional
        Colour range of burr height, mm (default 0 .. the largest height, at least 0.1 mm).
    cmap : matplotlib colormap, optional
        Default: the house burr-height map (:func:`deburr_lab.viz.style.burr_cmap`), the same as
        the report's burr map.

    Returns
    -------
    pyvista.Plotter
    """
    pv = render3d.pyvista()

    cloud = scan_cloud(scan, scan_result)
    height = cloud.point_data["burr_height"]
    if clim is None:
        top = float(np.max(height)) if height.size else 0.0
        clim = (0.0, max(top, 0.1))
    cmap = burr_cmap() if cmap is None else cmap
    plotter = pv.Plotter(off_screen=True, window_size=list(window_size))
    plotter.set_background("white")
    burr = height > 0
    if (~burr).any():
        plotter.add_points(cloud.extract_points(~burr, adjacent_cells=False), color="lightgray",
                           point_size=point_size, render_points_as_spheres=False)
    if burr.any():
        plotter.add_points(cloud.extract_points(burr, adjacent_cells=False),
                           scalars="burr_height", cmap=cmap, clim=clim,
                           point_size=2.5 * point_size, render_points_as_spheres=False,
                           scalar_bar_args={"title": "burr height (mm)", "color": "black",
                                            "vertical": True, "position_x": 0.88,
                                            "position_y": 0.15, "height": 0.7, "width": 0.06,
                                            "title_font_size": 14, "label_font_size": 12,
                                            "n_labels": 5, "fmt": "%.2f"})
    plotter.view_isometric()
    plotter.enable_parallel_projection()
    return plotter
