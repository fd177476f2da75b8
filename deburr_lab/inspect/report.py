"""``report.html`` of an inspection: deviation map, burr map, histogram, registration, sections.

Figures are PNGs written by :func:`deburr_lab.figures.save_png` (no metadata: byte-stable);
the page links only files in its own folder and carries no timing, so reruns give the same bytes.
"""
import html
from pathlib import Path

import numpy as np

from deburr_lab.inspect.records import registration_dict
from deburr_lab.inspect.registration import apply
from deburr_lab.viz.images import save_png

__all__ = ["write_report", "deviation_figure", "section_figure", "worst_profiles"]


def _grid(sp, values, fill=np.nan):
    g = np.full(sp.shape, fill, dtype=float)
    g[sp.row, sp.col] = values
    return g


def deviation_figure(result, lim=None):
    """Deviation map, burr map and deviation histogram in one matplotlib figure."""
    import matplotlib.pyplot as plt

    sp = result.scan
    dev = np.where(result.matched, result.deviation, np.nan)
    lim = lim or max(4 * result.eps_mm, 1e-3)
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.6), gridspec_kw={"width_ratios": [1, 1, 0.8]})
    x, y = sp.points[:, 0], sp.points[:, 1]
    extent = (x.min(), x.max(), y.min(), y.max())
    if sp.grid:
        im = ax[0].imshow(_grid(sp, dev), origin="lower", aspect="auto", cmap="coolwarm",
                          vmin=-lim, vmax=lim, extent=extent, interpolation="nearest")
        ids = np.where(result.burr, result.burr_id % 20, np.nan)
        ax[1].imshow(_grid(sp, np.where(result.matched, 0.0, np.nan)), origin="lower",
                     aspect="auto", cmap="Greys", vmin=0, vmax=3, extent=extent,
                     interpolation="nearest")
        ax[1].imshow(_grid(sp, ids), origin="lower", aspect="auto", cmap="tab20", vmin=0,
                     vmax=19, extent=extent, interpolation="nearest")
    else:
        im = ax[0].scatter(x, y, c=dev, s=1, cmap="coolwarm", vmin=-lim, vmax=lim)
        ax[1].scatter(x[result.matched], y[result.matched], s=1, c="0.85")
        ax[1].scatter(x[result.burr], y[result.burr], s=2, c=result.burr_id[result.burr] % 20,
                      cmap="tab20", vmin=0, vmax=19)
    fig.colorbar(im, ax=ax[0], label="deviation from nominal (mm)")
    ax[0].set_title("deviation map (matched points)")
    ax[1].set_title(f"burr map: {len(result.burrs)} burrs, {int(result.burr.sum())} points")
    for a in ax[:2]:
        a.set_xlabel("scan x (mm)")
        a.set_ylabel("scan y (mm)")
    d = dev[np.isfinite(dev)]
    ax[2].hist(np.clip(d, -lim, 3 * lim), bins=120, color="0.4", log=True)
    ax[2].axvline(result.eps_mm, color="C3", label=f"eps {result.eps_mm * 1000:.1f} um")
    ax[2].set_xlabel("deviation (mm)")
    ax[2].set_ylabel("points")
    ax[2].legend()
    ax[2].set_title(f"sigma {result.sigma_mm * 1000:.2f} um")
    if fig.get_layout_engine() is None:   # (the house style brings its own)
        if fig.get_layout_engine() is None:
            fig.tight_layout()
    return fig


def worst_profiles(result, n=3):
    """Profiles holding the highest point of the ``n`` highest burrs."""
    rows = []
    for b in sorted(result.burrs, key=lambda b: -b["max_height_mm"])[:n]:
        pts = np.flatnonzero(result.burr_id == b["burr_id"])
        rows.append(int(result.scan.row[pts[np.argmax(result.deviation[pts])]]))
    return list(dict.fromkeys(rows))


def section_figure(result, profile, ax=None):
    """One profile against its nominal section: scan points, burr points, nominal curve."""
    import matplotlib.pyplot as plt

    sp = result.scan
    on = sp.row == profile
    if ax is None:
        _, ax = plt.subplots(figsize=(9, 3.6))
    x, z = sp.points[on, 0], sp.points[on, 2]
    ax.plot(x, z, ".", ms=1.5, color="0.6", label="scan")
    b = result.burr[on]
    ax.plot(x[b], z[b], ".", ms=3, color="C3", label="burr")
    if result.reference.kind == "mesh" and sp.grid:
        from deburr_lab.inspect.nominal import section_curves

        sec = section_curves(result.reference.mesh, result.registration.transform,
                             [sp.points[on, 1][0]])[0]
        for k, poly in enumerate(sec.polylines):
            ax.plot(poly[:, 0], poly[:, 1], "-", lw=0.8, color="C0",
                    label="nominal (CAD section)" if k == 0 else None)
    else:
        ref = result.reference
        Ti = np.linalg.inv(result.registration.transform)
        q = apply(Ti, ref.points)
        near = np.abs(q[:, 1] - sp.points[on, 1][0]) < sp.pitch_y / 2
        ax.plot(q[near, 0], q[near, 2], ".", ms=1, color="C0", label="nominal (golden scan)")
    foot = sp.points[on, 2] - result.deviation[on]
    ax.plot(x[result.matched[on]], foot[result.matched[on]], ",", color="C2",
            label="fitted nominal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("z (mm)")
    ax.set_title(f"profile {profile}")
    ax.legend(loc="best", fontsize=7, markerscale=4)
    return ax


def write_report(result, out, extra_html=""):
    """Write ``report.html`` and its PNGs into ``out``; returns the page's path.

    ``extra_html`` (the tool path's section, :func:`deburr_lab.inspect.toolpath.report_section`)
    goes after the sections."""
    import matplotlib.pyplot as plt

    out = Path(out)
    save_png(deviation_figure(result), out / "deviation.png")
    sections = []
    for i, prof in enumerate(worst_profiles(result)):
        fig, ax = plt.subplots(figsize=(9, 3.6))
        section_figure(result, prof, ax=ax)
        if fig.get_layout_engine() is None:
            fig.tight_layout()
        save_png(fig, out / f"section_{i}.png")
        sections.append((prof, f"section_{i}.png"))

    reg = registration_dict(result)
    rows = "".join(f"<tr><td>{html.escape(k)}</td><td>{html.escape(str(v))}</td></tr>"
                   for k, v in reg.items() if k != "candidates")
    burrs = "".join("<tr>" + "".join(f"<td>{v:.4g}</td>" if isinstance(v, float) else
                                     f"<td>{v}</td>" for v in b.values()) + "</tr>"
                    for b in sorted(result.burrs, key=lambda b: -b["max_height_mm"])[:30])
    head = "".join(f"<th>{k}</th>" for k in (result.burrs[0] if result.burrs else {}))
    secs = "".join(f"<h3>profile {p}</h3><img src='{f}' width='800'>" for p, f in sections)
    page = f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>deburr-lab inspect: {html.escape(str(result.scan.source))}</title>
<style>body{{font-family:sans-serif;margin:2em}} td,th{{padding:2px 8px;border-bottom:1px solid #ddd}}</style>
</head><body>
<h1>Inspection of {html.escape(str(result.scan.source))}</h1>
<p>{len(result.scan)} valid points, {int(result.matched.sum())} matched to the {result.reference.kind}
reference, {int(result.burr.sum())} burr points in {len(result.burrs)} burrs
(epsilon {result.eps_mm * 1000:.2f} um = 5 noise sigmas unless set).</p>
<h2>Deviation, burrs, histogram</h2><img src="deviation.png" width="1100">
<h2>Registration</h2><table>{rows}</table>
<h2>Burrs (highest first)</h2><p>All of them: <a href="burrs.csv">burrs.csv</a>;
per point: <code>points.npz</code>.</p><table><tr>{head}</tr>{burrs}</table>
<h2>Worst sections: scan, nominal, fitted nominal, burr points</h2>{secs}
{extra_html}
</body></html>
"""
    path = out / "report.html"
    path.write_text(page, encoding="utf-8")
    return path
