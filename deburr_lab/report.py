"""The burr report of a scan fitted with a region plan: figures, CSV tables and one HTML page.

:func:`make_report` fits every profile with :func:`deburr_lab.plan.fit_scan_with_plan` and writes,
into one folder:

- ``overview.png``: the example profile (the one with the most burr points) fitted region by region,
  with its residual plot;
- ``fit_<region>.png`` and ``residuals_<region>.png`` per region: fit overlay of the region's example
  profile, and its residuals together with the residual distribution over the whole scan;
- ``burr_map.png``: burr height over the scan (x across, y along), region boundaries marked;
- ``scan3d.png``: the point cloud coloured by burr height (pyvista, off screen; optional);
- ``burrs.csv``: one row per burr segment (profile, y, region, model, x range, height, area);
- ``regions.csv``: one row per region (model, fit statistics and burr counts over the scan);
- ``result.json`` (optional): the ``scan --json`` document of the fit (the per-row contract);
- ``report.html``: the page that ties them together; figures and tables are referenced by relative
  path inside the folder (no external CSS or JavaScript, nothing outside the folder).

Everything is deterministic for a given seed except the measured processing time and the date,
which appear in one place each: the ``<p id="timing">`` line and the ``<td id="date">`` cell of
the page's provenance table (package version, command line, seed, input SHA-256, date).

The page warns where a number should not be trusted: each region's residual-plot verdict over the
scan (:func:`region_verdicts`) stands next to its R^2 with a warning paragraph where it fails or
warns, and burrs at the scan's edge or next to a dropout (``at_scan_edge``) are flagged and left
out of the headline's heights.
"""
import csv
import hashlib
import html
import json
import math
import re
from collections import Counter
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from deburr_lab import __version__
from deburr_lab.errors import DataError
from deburr_lab.io.formats import read_scan
from deburr_lab.models import get_model
from deburr_lab.plan.fit import fit_scan_with_plan
from deburr_lab.plan.regions import RegionPlan, load_plan
from deburr_lab.viz.explorer import (
    draw_plan_fit,
    draw_plan_residuals,
    region_colors,
    region_statistics,
    render_scan3d,
    verdict,
)
from deburr_lab.viz.images import png_bytes, save_png
from deburr_lab.viz.style import (
    COLORS,
    SCREEN_DPI,
    burr_cmap,
    burr_norm,
    figsize,
    format_length,
    format_number,
    format_pvalue,
    house_style,
)

__all__ = ["Report", "make_report", "burr_rows", "region_rows", "region_verdicts",
           "provenance", "BURR_COLUMNS", "REGION_COLUMNS", "VERDICT_SHARE"]

BURR_COLUMNS = ("profile", "y_mm", "region", "model", "x_start", "x_end", "height_mm", "area_mm2",
                "at_scan_edge")
REGION_COLUMNS = ("region", "x_min", "x_max", "model_setting", "models_fitted", "n_profiles",
                  "n_fitted", "r2_min", "r2_median", "eps_median_mm", "iterations_mean",
                  "n_profiles_with_burrs", "n_burr_segments", "max_height_mm",
                  "mean_height_mm", "total_area_mm2", "residual_verdict", "residual_fail",
                  "residual_warn", "residual_reason")
# The page's region table: the residual-plot verdict right after the R^2 it qualifies.
_REGION_HTML = REGION_COLUMNS[:9] + ("residual_verdict", "residual_fail", "residual_warn") + \
    REGION_COLUMNS[9:16]
# A region's residual verdict over the scan: "fail" when the residual plots of at least this share
# of its fitted profiles fail the paper's criteria (a few ragged edge profiles of a real scan
# always fail; a model that does not describe the section fails nearly all), "warn" when any
# profile fails or this share warns.
VERDICT_SHARE = 0.25


@dataclass(frozen=True)
class Report:
    """What :func:`make_report` wrote.

    Attributes
    ----------
    out : Path
        The report folder.
    html : Path
        The page.
    files : tuple of Path
        Every file written (figures, tables, page), in writing order.
    result : deburr_lab.plan.ScanPlanResult
        The fit the report describes.
    """

    out: Path
    html: Path
    files: tuple
    result: object

    def __repr__(self):
        return f"Report({str(self.html)!r}, files={len(self.files)}, {self.result!r})"


def _round(value, digits=6):
    return None if value is None or not math.isfinite(value) else round(float(value), digits)


def burr_rows(scan_result):
    """Burr segments of a scan fit, one dict per segment with :data:`BURR_COLUMNS` keys.

    Profiles are in scan order and segments in plan (x) order within a profile, exactly as in
    ``scan_result.to_json_dict()["profiles"][i]["burrs"]``.
    """
    rows = []
    for pid, y, result in zip(scan_result.ids, scan_result.y, scan_result.profiles):
        for region in result.regions:
            for b in region.summary["burrs"]:
                rows.append({"profile": int(pid), "y_mm": _round(y), "region": b["region"],
                             "model": region.summary["model"], "x_start": b["x_start"],
                             "x_end": b["x_end"], "height_mm": b["height_mm"],
                             "area_mm2": b["area_mm2"],
                             "at_scan_edge": bool(b.get("at_scan_edge", False))})
    return rows


def region_verdicts(scan_result):
    """Each region's residual-plot verdict over the scan (issue 13 req. 6).

    Every fitted profile's region gets the explorer's verdict (:func:`deburr_lab.viz.explorer.verdict`
    on :func:`~deburr_lab.selection.residual_tests` of its inlier residuals along x: pass / warn /
    fail with the reason); the region's is ``"fail"`` when at least :data:`VERDICT_SHARE` of its
    fitted profiles fail, ``"warn"`` when any fails or that share warns, else ``"pass"``.

    Returns
    -------
    list of dict
        Per region: ``residual_verdict``, ``residual_fail`` and ``residual_warn`` (profile
        counts), ``residual_reason`` (the most common failing or warning reason, with its count).
    """
    plan = scan_result.plan
    words = [Counter() for _ in plan.regions]
    why = [Counter() for _ in plan.regions]
    for p in scan_result.profiles:
        for k, row in enumerate(region_statistics(p)):
            if row["error"]:
                continue
            word, reason = verdict(row)
            words[k][word] += 1
            if word != "pass":
                for label in _criteria(reason):
                    why[k][label] += 1
    out = []
    for k in range(len(plan.regions)):
        n = sum(words[k].values())
        n_fail, n_warn = words[k]["fail"], words[k]["warn"]
        if n and n_fail >= VERDICT_SHARE * n:
            word = "fail"
        elif n_fail or (n and n_warn >= VERDICT_SHARE * n):
            word = "warn"
        else:
            word = "pass" if n else "fail"
        ranked = sorted(why[k].items(), key=lambda kv: (-kv[1], kv[0]))[:3]
        reason = ("; ".join(f"{label} on {count} of {n} profiles" for label, count in ranked)
                  if ranked else ("residuals random on every profile" if n else
                                  "no profile fitted"))
        out.append({"residual_verdict": word, "residual_fail": n_fail, "residual_warn": n_warn,
                    "residual_reason": reason})
    return out


def _criteria(reason):
    """The criteria a verdict's reason names, without their numbers (``"Durbin-Watson"``,
    ``"unbounded"``, ``"predictable structure"``, ``"runs test p"``...), for counting over a
    scan."""
    text = reason.split(": ", 1)[1] if reason.startswith(("residual plot: ", "not fitted: ")) \
        else reason
    out = []
    for part in text.split("; "):
        label = re.split(r"[:(<\d]", part, maxsplit=1)[0].strip()
        if label in ("", "only", "fewer than"):
            # ("only 30 of 100 points are inliers", "fewer than 12 inliers"): the numbers go
            label = re.sub(r"\d+(\.\d+)?", "N", part.split(" (")[0].split(":")[0]).strip()
        if label and label not in out:
            out.append(label)
    return out


def region_rows(scan_result, verdicts=None):
    """Per-region statistics over the scan, one dict per region with :data:`REGION_COLUMNS` keys
    (``verdicts``: :func:`region_verdicts`, computed when not given)."""
    plan = scan_result.plan
    verdicts = region_verdicts(scan_result) if verdicts is None else verdicts
    rows = []
    for k, region in enumerate(plan.regions):
        summaries = [p.regions[k].summary for p in scan_result.profiles]
        fitted = [s for s in summaries if s["error"] is None]
        r2 = [s["r2"] for s in fitted if s["r2"] is not None]
        eps = [s["eps_mm"] for s in fitted if s["eps_mm"] is not None]
        burrs = [b for s in fitted for b in s["burrs"]]
        heights = [b["height_mm"] for b in burrs]
        lo, hi = plan.x_range(region)
        rows.append({
            "region": region.name, "x_min": lo, "x_max": hi, "model_setting": region.model,
            "models_fitted": " ".join(sorted({s["model"] for s in fitted})),
            "n_profiles": len(summaries), "n_fitted": len(fitted),
            "r2_min": _round(min(r2)) if r2 else None,
            "r2_median": _round(float(np.median(r2))) if r2 else None,
            "eps_median_mm": _round(float(np.median(eps))) if eps else None,
            "iterations_mean": _round(float(np.mean([s["iterations"] for s in fitted])), 2)
            if fitted else None,
            "n_profiles_with_burrs": sum(bool(s["burr_present"]) for s in fitted),
            "n_burr_segments": len(burrs),
            "max_height_mm": _round(max(heights)) if heights else None,
            "mean_height_mm": _round(float(np.mean(heights))) if heights else None,
            "total_area_mm2": _round(float(np.sum([b["area_mm2"] for b in burrs]))) if burrs
            else 0.0,
            **verdicts[k],
        })
    return rows


def _write_csv(path, columns, rows):
    with open(path, "w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(columns), lineterminator="\n")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: "" if row[k] is None else (repr(row[k]) if isinstance(row[k], float)
                                                             else row[k]) for k in columns})
    return path


def _example_profile(scan_result, k=None):
    """Index of the profile with the most burr points (in region k, or anywhere); ties -> first;
    no burrs -> the fitted profile with the most valid points in the region (or overall)."""
    burr_counts, valid_counts = [], []
    for p in scan_result.profiles:
        mask = p.region_index == k if k is not None else p.region_index >= 0
        burr_counts.append(int((p.burr & mask).sum()))
        ok = [r.ok for r in p.regions] if k is None else [p.regions[k].ok]
        valid_counts.append(int(np.isfinite(p.distance[mask]).sum()) if any(ok) else -1)
    burr_counts = np.asarray(burr_counts)
    if burr_counts.max(initial=0) > 0:
        return int(np.argmax(burr_counts))
    return int(np.argmax(valid_counts))


def _safe_name(name):
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in name)


def _fig_overview(scan, scan_result, i, path, title):
    import matplotlib.pyplot as plt


    prof = scan.profile(i)
    result = scan_result.profiles[i]
    fig, (ax_fit, ax_res) = plt.subplots(2, 1, figsize=figsize("double", 120.0), sharex=True,
                                         height_ratios=(2, 1))
    draw_plan_fit(ax_fit, prof.x, prof.z, result,
                  title=f"{title}: profile {prof.id} (y = {prof.y:.2f} mm), all regions")
    draw_plan_residuals(ax_res, prof.x, result)
    return save_png(fig, path, dpi=SCREEN_DPI)


def _fig_region(scan, scan_result, k, fit_path, res_path):
    import matplotlib.pyplot as plt


    plan = scan_result.plan
    region = plan.regions[k]
    color = region_colors(len(plan.regions))[k]
    lo, hi = plan.x_range(region)
    i = _example_profile(scan_result, k)
    prof = scan.profile(i)
    result = scan_result.profiles[i]
    rr = result.regions[k]
    rows = rr.rows
    x, z = prof.x[rows], prof.z[rows]
    ok = np.isfinite(z)

    fig, ax = plt.subplots(figsize=figsize("double", 85.0))
    ax.plot(x[ok], z[ok], ".", color=COLORS["outlier"], ms=2, label="profile points")
    if rr.ok:
        inl = result.inlier[rows]
        ax.plot(x[inl], z[inl], ".", color=color, ms=2, label="RANSAC inliers")
        curve = get_model(rr.model).from_params(**rr.summary["params"]).evaluate(
            x_range=(float(x[ok].min()), float(x[ok].max())), n=300)
        # the R^2 never stands alone: a failing residual plot is said beside it
        word = verdict(region_statistics(result)[k])[0]
        ax.plot(curve[:, 0], curve[:, 1], "-", color="k", lw=0.9,
                label=f"{rr.model} fit, R$^2$ = {rr.r2:.5f}"
                + ("" if word == "pass" else f" (residual plot: {word.upper()})"))
        path = np.asarray(rr.summary["toolpath"], dtype=float).reshape(-1, 4)
        if len(path):
            # The path holds cutter centres [x, z, nx, nz]; at this zoom draw where the cutter's
            # edge touches (centre - r n), the centres are r mm off the plot.
            contact = path[:, :2] - region.tool_radius * path[:, 2:]
            ax.plot(contact[:, 0], contact[:, 1], "-", color=COLORS["cutter"], lw=2.0, alpha=0.7,
                    label=f"cutter contact (centre r = {region.tool_radius:g} mm along n)")
        b = result.burr[rows]
        ax.plot(x[b], z[b], "o", color=COLORS["burr"], ms=2.5, label=f"burr points ({int(b.sum())})")
        msg = ""
    else:
        msg = f" - not fitted: {rr.summary['error']}"
    ax.set_xlim(lo, hi)
    # Zoom on the fit: inliers and burr points (stray points far off, e.g. reflections, would
    # flatten the view; they are counted in the title instead).
    zs = z[ok & (result.inlier[rows] | result.burr[rows])] if rr.ok else z[ok]
    if rr.ok and zs.size:
        pad = max(0.2, 0.1 * float(zs.max() - zs.min()))
        n_off = int(np.sum(ok & ((z < zs.min() - pad) | (z > zs.max() + pad))))
        if n_off:
            msg = f" - {n_off} stray points off the plot"
    if zs.size:
        pad = max(0.2, 0.1 * float(zs.max() - zs.min()))
        ax.set_ylim(float(zs.min()) - pad, float(zs.max()) + pad)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("z (mm)")
    ax.set_title(f"region {region.name}: profile {prof.id} (y = {prof.y:.2f} mm){msg}")
    fig.legend(loc="outside lower center", ncol=5, frameon=False)
    save_png(fig, fit_path, dpi=SCREEN_DPI)

    fig, (ax_r, ax_h) = plt.subplots(1, 2, figsize=figsize("double", 70.0), width_ratios=(2, 1),
                                     sharey=True)
    all_d = np.concatenate([p.distance[p.regions[k].rows][p.inlier[p.regions[k].rows]]
                            for p in scan_result.profiles if p.regions[k].ok] or [np.zeros(0)])
    all_d = all_d[np.isfinite(all_d)]
    eps = rr.summary["eps_mm"] if rr.ok else None
    # Residuals in µm, the view held to the inliers' spread and the burrs (a reflection tens of
    # mm off would flatten everything else).
    lim = float(np.quantile(np.abs(all_d), 0.999)) if all_d.size else 1e-3
    lim = max(lim, 1e-3)
    beyond = []
    if rr.ok:
        d = result.distance[rows]
        good = np.isfinite(d)
        inl = result.inlier[rows] & good
        ax_r.plot(x[inl], 1e3 * d[inl], ".", color=color, ms=2, label="inliers")
        ax_r.plot(x[good & ~inl], 1e3 * d[good & ~inl], "x", color="0.4", ms=2.5, mew=0.5,
                  label="outliers")
        bb = result.burr[rows] & good
        ax_r.plot(x[bb], 1e3 * d[bb], "o", mfc="none", color=COLORS["burr"], ms=3, mew=0.6,
                  label="burr points")
        if eps is not None:
            ax_r.axhline(1e3 * eps, color=COLORS["eps"], ls="--", lw=0.7,
                         label=f"+ε = {format_length(eps)}")
            ax_r.axhline(-1e3 * eps, color=COLORS["eps"], ls="--", lw=0.7)
        # The view is the noise's scale (where the fit is judged); taller burr points are
        # counted, not drawn to scale (the fit overlay shows them).
        view = max(1.6 * lim, 2.5 * eps if eps is not None else 0.0)
        ax_r.set_ylim(-1e3 * view, 1e3 * view)
        above = good & (d > view)
        n_below = int(np.sum(good & (d < -view)))
        beyond = []
        if above.any():
            beyond.append(f"{int(above.sum())} point(s) above the view (up to "
                          f"{format_length(float(d[above].max()))})")
        if n_below:
            beyond.append(f"{n_below} below")
        if beyond:
            note = "; ".join(beyond)
        fig.legend(loc="outside lower center", ncol=4, frameon=False)
    ax_r.axhline(0, color="0.3", lw=0.5)
    ax_r.set_xlabel("x (mm)")
    ax_r.set_ylabel("residual (µm, + sensor side)")
    ax_r.set_title(f"{region.name}: residuals, profile {prof.id}"
                   + (f"\n{note}" if rr.ok and beyond else ""))
    if all_d.size:
        ax_h.hist(1e3 * np.clip(all_d, -lim, lim), bins=60, color=color, orientation="horizontal")
    ax_h.set_xlabel("inlier points, all profiles")
    ax_h.set_title(f"all profiles: sd = {format_length(float(np.std(all_d)))}" if all_d.size
                   else "no fitted points")
    save_png(fig, res_path, dpi=SCREEN_DPI)
    return int(prof.id), bool(result.burr[rows].any())


def fig_burr_map(scan, scan_result, path, title, dpi=None):
    """Burr height over the scan (x across, y along), region limits marked -> the PNG's path.

    The scan's points are one light grey (the part); burr points are drawn on top, larger, in
    the house burr-height colour map (:func:`deburr_lab.viz.style.burr_cmap`, light = low, dark
    = high), so a burr at the scan's edge still shows.
    """
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    height = scan_result.burr_height_map()
    n, m = scan.x.shape
    x = scan.x
    y = np.broadcast_to(np.asarray(scan.y, dtype=float)[:, None], (n, m))
    if not np.all(np.isfinite(y)):
        y = np.broadcast_to(np.arange(n, dtype=float)[:, None], (n, m))
    with house_style():
        fig, ax = plt.subplots(figsize=figsize("double", 110.0))
        ok = scan.valid & np.isfinite(scan.z)
        ax.scatter(x[ok], y[ok], s=0.3, color="0.82", marker="s", lw=0, rasterized=True)
        burr = np.isfinite(height) & (height > 0)
        top = float(np.max(height[burr])) if burr.any() else 0.1
        order = np.argsort(height[burr], kind="stable")     # the tallest drawn last, on top
        sc = ax.scatter(x[burr][order], y[burr][order], c=height[burr][order], s=5.0,
                        cmap=burr_cmap(), norm=burr_norm(top), marker="s", lw=0)
        fig.colorbar(sc, ax=ax, label="burr height (mm)", fraction=0.04, pad=0.02)
        plan = scan_result.plan
        for k, region in enumerate(plan.regions):
            lo, hi = plan.x_range(region)
            for edge in (lo, hi):
                ax.axvline(edge, color=COLORS["fit"], lw=0.5, ls="--")
            # above the axes, every other label a line higher so narrow regions do not collide
            ax.text(0.5 * (lo + hi), 1.005 + 0.035 * (k % 2), region.name,
                    transform=ax.get_xaxis_transform(), ha="center", va="bottom", fontsize=6.5,
                    color=COLORS["fit"])
        fig.legend(handles=[Line2D([], [], marker="s", ls="none", color="0.82", ms=4,
                                  label="scan points (no burr)"),
                           Line2D([], [], ls="--", color=COLORS["fit"], lw=0.5,
                                  label="region limits")],
                   loc="outside lower left", ncol=2, frameon=False)
        ax.set_xlabel("x across the laser line (mm)")
        ax.set_ylabel("y along the scan (mm)")
        n_seg = sum(len(r.summary["burrs"]) for p in scan_result.profiles for r in p.regions)
        ax.set_title(f"{title}: burr map, {int(burr.sum()):,} burr points in {n_seg:,} segments",
                     pad=16)
        return save_png(fig, path, dpi=SCREEN_DPI if dpi is None else dpi)


def _fig_scan3d(scan, scan_result, path, max_profiles=400):

    stride = max(1, math.ceil(len(scan) / max_profiles))
    sub = scan.every(stride)
    sel = np.arange(0, len(scan), stride)
    sub_result = type(scan_result)(plan=scan_result.plan,
                                   profiles=tuple(scan_result.profiles[i] for i in sel),
                                   ids=scan_result.ids[sel], y=scan_result.y[sel],
                                   width=scan_result.width, elapsed_s=0.0)
    plotter = render_scan3d(sub, sub_result, window_size=(1200, 800))
    try:
        image = plotter.screenshot(return_img=True)
    finally:
        plotter.close()
    Path(path).write_bytes(png_bytes(image))
    return Path(path)


_VERDICT_MARK = {"pass": "pass", "warn": "⚠ warn", "fail": "⚠ FAIL"}


def _cell(column, value):
    """A table cell as a reader needs it (the CSV files keep every digit): heights and areas with
    their unit by magnitude, positions to the scan's 1 um, R^2 to 4 decimals, p-values floored."""
    if column == "residual_verdict":
        return _VERDICT_MARK.get(value, str(value))
    if column == "at_scan_edge":
        return "⚠ at scan edge / dropout" if value else ""
    if not isinstance(value, float):
        return "" if value is None else str(value)
    if not math.isfinite(value):
        return "–"
    if column.endswith("_mm") and column not in ("y_mm",):
        return format_length(value)
    if column.startswith("r2"):
        return f"{value:.4f}"
    if "pvalue" in column:
        return format_pvalue(value)
    if column in ("x_min", "x_max", "x_start", "x_end", "y_mm", "tool_radius", "threshold",
                  "eps"):
        return f"{value:.3f}"
    return format_number(value, 3)


def _td(column, row):
    """One cell; the verdict's and the edge flag's carry a class (their colour) and the reason."""
    text = html.escape(_cell(column, row[column]))
    if column == "residual_verdict":
        return (f"<td class='{html.escape(row[column])}' "
                f"title='{html.escape(row.get('residual_reason', ''), quote=True)}'>{text}</td>")
    if column == "at_scan_edge" and row[column]:
        return f"<td class='warn'>{text}</td>"
    return f"<td>{text}</td>"


def _table_html(columns, rows):
    head = "".join(f"<th>{html.escape(c)}</th>" for c in columns)
    body = []
    for row in rows:
        body.append(f"<tr>{''.join(_td(c, row) for c in columns)}</tr>")
    # (a wrapper that scrolls: a wide table never overflows the page or its print width)
    return (f"<div class='table'><table>\n<tr>{head}</tr>\n" + "\n".join(body)
            + "\n</table></div>")


# Tables fit the page: a scrolling wrapper on screen; in print (175 mm text width on A4) the
# cells wrap, headers break at underscores' word boundaries, and the font shrinks.
_CSS = """body{font-family:sans-serif;max-width:1000px;margin:2em auto;color:#222}
div.table{max-width:100%;overflow-x:auto;margin:0.5em 0 1.5em}
table{border-collapse:collapse;font-size:0.85em}
td,th{border:1px solid #bbb;padding:2px 6px;text-align:right}th{background:#eee;
overflow-wrap:anywhere}
td.fail{color:#b2182b;font-weight:bold}td.warn{color:#a6611a;font-weight:bold}
td.pass{color:#1b7837}p.warning{border-left:4px solid #b2182b;padding:0.2em 0.6em;
background:#fbeaea}
img{max-width:100%;border:1px solid #ddd;margin:0.3em 0}code{background:#f4f4f4;
overflow-wrap:anywhere}
@page{size:A4;margin:17.5mm}
@media print{body{max-width:175mm;margin:0;font-size:9pt}div.table{overflow:visible}
table{width:100%;table-layout:fixed;font-size:6.5pt}td,th{padding:1px 2px;
overflow-wrap:anywhere;word-break:break-word}}"""


def _burr_summary(burrs, n_profiles):
    """The headline: burr counts and heights of the burrs not at the scan's edge; the flagged
    ones counted apart (a ragged first row must not head the report as its "largest burr")."""
    trusted = [b for b in burrs if not b.get("at_scan_edge")]
    edge = [b for b in burrs if b.get("at_scan_edge")]
    n_with = len({b["profile"] for b in burrs})
    text = f"{len(burrs)} burr segments in {n_with} of {n_profiles} profiles"
    heights = [b["height_mm"] for b in (trusted or edge)]
    if heights:
        text += (f"; height max {format_length(max(heights))}, median "
                 f"{format_length(float(np.median(heights)))}")
    if edge and trusted:
        text += (f"; {len(edge)} at the edge of the scan or next to a dropout (flagged, up to "
                 f"{format_length(max(b['height_mm'] for b in edge))}, not in the heights)")
    elif edge:
        # (a tall burr casts its own shadow: every flash of the fork lies next to a dropout)
        text += " (all at the edge of the scan or next to a dropout: flagged)"
    return text


def _warnings(regions):
    """One visible warning per region whose residual plots fail or warn."""
    out = []
    for r in regions:
        word = r["residual_verdict"]
        if word == "pass":
            continue
        what = ("the residual plot FAILS the paper's criteria" if word == "fail" else
                "the residual plot warns")
        r2 = "" if r["r2_median"] is None else f" (median R² {r['r2_median']:.5f})"
        out.append(f"<p class='warning'>⚠ Region <b>{html.escape(r['region'])}</b>: {what} on "
                   f"{r['residual_fail']} (fail) / {r['residual_warn']} (warn) of "
                   f"{r['n_fitted']} fitted profiles{html.escape(r2)}: "
                   f"{html.escape(r['residual_reason'])}. A high R² does not make the model "
                   "right here; its burrs and epsilon are doubtful.</p>")
    return out


def provenance(scan, rng, command=None, date=None):
    """What a report was made from (issue 13 req. 6): ``[(field, value)]`` of package version,
    command line, seed, input checksum and date (UTC; the one field that differs between two
    runs of the same input and seed).

    The checksum is the SHA-256 of the input file when the scan came from one that still exists,
    else of the scan's arrays (``x, z, valid`` as float64/bool bytes, marked "arrays").
    """
    src = Path(scan.source) if scan.source else None
    if src is not None and src.is_file():
        digest = hashlib.sha256(src.read_bytes()).hexdigest()
        checksum = f"sha256 {digest} ({src.name})"
    else:
        h = hashlib.sha256()
        for a in (scan.x, scan.z, scan.valid):
            h.update(np.ascontiguousarray(a).tobytes())
        checksum = f"sha256 {h.hexdigest()} (arrays)"
    seed = rng if isinstance(rng, (int, np.integer)) or rng is None else type(rng).__name__
    date = date or datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    return [("package", f"deburr_lab {__version__}"),
            ("command", command or "deburr_lab.report.make_report (Python)"),
            ("seed", str(seed)), ("input", checksum), ("date", date)]


def _provenance_html(fields):
    ids = {"date": " id='date'"}
    rows = "".join(f"<tr><th>{html.escape(k)}</th><td{ids.get(k, '')}>"
                   f"<code>{html.escape(v)}</code></td></tr>" for k, v in fields)
    return ("<h2>Provenance</h2><div class='table'><table class='provenance'>"
            + rows + "</table></div>")


def _page(title, source, plan, regions, burrs, n_profiles, figures, tables, timing,
          prov=()):
    plan_cols = ("name", "x_min", "x_max", "segment", "model", "threshold", "eps", "sensor",
                 "tool_radius")
    plan_rows = []
    for r in plan.regions:
        lo, hi = plan.x_range(r)
        plan_rows.append({"name": r.name, "x_min": lo, "x_max": hi, "segment": r.segment,
                          "model": r.model, "threshold": r.threshold if r.threshold is not None
                          else "auto", "eps": r.eps,
                          "sensor": "default" if r.sensor is None else
                          f"({r.sensor[0]:g}, {r.sensor[1]:g})", "tool_radius": r.tool_radius})
    parts = [
        "<!DOCTYPE html>", "<html lang='en'>", "<head>", "<meta charset='utf-8'>",
        f"<title>{html.escape(title)}</title>", f"<style>{_CSS}</style>", "</head>", "<body>",
        f"<h1>{html.escape(title)}</h1>",
        f"<p>Scan: <code>{html.escape(source)}</code>, {n_profiles} profiles. "
        f"Plan: <code>{html.escape(plan.name)}</code>"
        + (f" ({html.escape(plan.notes.rstrip('.'))})" if plan.notes else "") + ".</p>",
        f"<p><b>{html.escape(_burr_summary(burrs, n_profiles))}</b></p>",
        *_warnings(regions),
        f"<p id='timing'>{html.escape(timing)}</p>",
        "<h2>Regions of the plan</h2>", _table_html(plan_cols, plan_rows),
        "<h2>Fitted models and burrs per region</h2>", _table_html(_REGION_HTML, regions),
        "<p>residual_verdict: the paper's residual-plot criteria on every fitted profile "
        "(hover for the most common reason); residual_fail / residual_warn: profiles.</p>",
        "<p>Tables: " + ", ".join(f"<a href='{html.escape(t)}'>{html.escape(t)}</a>"
                                  for t in tables) + ".</p>",
        "<h2>Figures</h2>",
    ]
    for fname, caption in figures:
        parts.append(f"<figure><img src='{html.escape(fname)}' alt='{html.escape(caption)}'>"
                     f"<figcaption>{html.escape(caption)}</figcaption></figure>")
    if burrs:
        parts.append("<h2>Largest burr segments</h2>")
        # burrs at the scan's edge after the others: flagged, they never head the table
        top = sorted(burrs, key=lambda b: (bool(b.get("at_scan_edge")), -b["height_mm"],
                                           b["profile"], b["x_start"]))[:20]
        parts.append(_table_html(BURR_COLUMNS, top))
    if prov:
        parts.append(_provenance_html(prov))
    parts += ["</body>", "</html>", ""]
    return "\n".join(parts)


def _report_figures(scan, result, plan, out, title, render3d, files, figures):
    """Write the report's figures into ``out``; appends to ``files`` and ``(name, caption)``s."""
    i = _example_profile(result)
    files.append(_fig_overview(scan, result, i, out / "overview.png", title))
    figures.append(("overview.png", f"Profile {int(scan.ids[i])} (most burr points) fitted region "
                                    "by region; below, residuals with the ± ε bands."))
    files.append(fig_burr_map(scan, result, out / "burr_map.png", title))
    figures.append(("burr_map.png", "Burr height over the scan; dashed lines: region limits."))
    for k, region in enumerate(plan.regions):
        stem = _safe_name(region.name)
        fit_png, res_png = out / f"fit_{stem}.png", out / f"residuals_{stem}.png"
        pid, has_burrs = _fig_region(scan, result, k, fit_png, res_png)
        files += [fit_png, res_png]
        why = "most burr points in the region" if has_burrs else "no burrs in the region; the " \
              "profile with the most fitted points"
        figures.append((fit_png.name, f"Region {region.name}: fit overlay of profile {pid} "
                                      f"({why})."))
        figures.append((res_png.name, f"Region {region.name}: residuals of profile {pid}, and "
                                      "the inlier residual distribution over the whole scan."))
    if render3d:
        files.append(_fig_scan3d(scan, result, out / "scan3d.png"))
        figures.append(("scan3d.png", "The scan as a point cloud coloured by burr height "
                                      "(pyvista, off screen)."))


def make_report(scan, plan, out, rng=0, title=None, render3d=True, write_json=True,
                progress=None, command=None):
    """Fit a scan with a plan and write the burr report folder (see the module docstring).

    Parameters
    ----------
    scan : deburr_lab.io.Scan or path
        The scan, or a file :func:`deburr_lab.io.read_scan` reads.
    plan : deburr_lab.plan.RegionPlan or path
        The plan, or a plan file.
    out : path
        Report folder (created; existing files of the same names are overwritten).
    rng : {numpy.random.Generator, int}, optional
        Seed of the fit (:func:`deburr_lab.plan.fit_scan_with_plan`).
    title : str, optional
        Page title (default: ``"Burr report: <scan file name>"``).
    render3d : bool
        Also render ``scan3d.png`` with pyvista off screen.
    write_json : bool
        Also write ``result.json`` (the ``scan --json`` document; large for big scans).
    progress : bool or None
        tqdm progress bar of the fit (None: only on a terminal).
    command : str, optional
        The command line that made the report (its provenance; the CLI passes its own).

    Returns
    -------
    Report
    """

    if not isinstance(plan, RegionPlan):
        plan = load_plan(plan)
    if isinstance(scan, (str, Path)):

        scan = read_scan(scan)
    if len(scan) == 0:
        raise DataError(scan.source, "scan has no profiles")
    source = Path(scan.source).name if scan.source else "(in memory)"
    title = title or f"Burr report: {source}"
    result = fit_scan_with_plan(scan, plan, rng=rng, progress=progress)
    if not any(r.ok for p in result.profiles for r in p.regions):
        raise DataError(scan.source, "no region of any profile could be fitted with plan "
                                     f"{plan.name!r}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    figures = []
    with house_style():
        _report_figures(scan, result, plan, out, title, render3d, files, figures)

    burrs = burr_rows(result)
    regions = region_rows(result)
    prov = provenance(scan, rng, command)
    files.append(_write_csv(out / "burrs.csv", BURR_COLUMNS, burrs))
    files.append(_write_csv(out / "regions.csv", REGION_COLUMNS, regions))
    tables = ["burrs.csv", "regions.csv"]
    if write_json:
        json_path = out / "result.json"
        json_path.write_text(json.dumps(result.to_json_dict()) + "\n", encoding="utf-8")
        files.append(json_path)
        tables.append("result.json")
    timing = (f"Processing time (fit of {len(scan)} profiles x {len(plan.regions)} regions): "
              f"{result.elapsed_s:.2f} s.")
    page = _page(title, source, plan, regions, burrs, len(scan), figures, tables, timing, prov)
    html_path = out / "report.html"
    html_path.write_text(page, encoding="utf-8")
    files.append(html_path)
    return Report(out=out, html=html_path, files=tuple(files), result=result)
