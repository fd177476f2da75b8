"""What a batch writes besides the scan folders: ``summary.csv``, ``summary.parquet``,
``index.html``, and the summary page of a scan folder whose command writes none.

Every file is written atomically (a temporary file renamed into place).
"""
from __future__ import annotations

import csv
import html
import io
import json
import math
from pathlib import Path

from deburr_lab.batch.tasks import COLUMNS
from deburr_lab.io.atomic import write_atomic

__all__ = ['write_summary_csv', 'write_summary_parquet', 'write_index', 'write_scan_page',
           'PAGE']

#: The page of each scan folder that ``index.html`` links.
PAGE = "report.html"

_STYLE = ("body{font-family:sans-serif;margin:2em}table{border-collapse:collapse}"
          "td,th{border:1px solid #bbb;padding:2px 8px;text-align:right}"
          "td.l,th.l{text-align:left}.failed{background:#fdd}.skipped{color:#555}")


def _cell(value):
    if value is None:
        return ""
    if isinstance(value, float):
        return "" if not math.isfinite(value) else repr(round(value, 6))
    return str(value)


def write_summary_csv(rows, path):
    """``summary.csv``: one row per input, columns :data:`deburr_lab.batch.tasks.COLUMNS`."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(COLUMNS)
    for row in rows:
        writer.writerow([_cell(row.get(c)) for c in COLUMNS])
    return write_atomic(path, buf.getvalue().encode("utf-8"))


def write_summary_parquet(rows, path):
    """``summary.parquet``: the same table with typed columns (pandas + pyarrow)."""
    import pandas as pd

    frame = pd.DataFrame([{c: row.get(c) for c in COLUMNS} for row in rows], columns=COLUMNS)
    for c in ("n_profiles", "n_fitted", "n_burrs"):
        frame[c] = frame[c].astype("Int64")
    for c in ("max_height_mm", "seconds"):
        frame[c] = frame[c].astype("float64")
    for c in ("file", "sha256", "status", "error"):
        frame[c] = frame[c].astype("string")

    def write(fh):
        frame.to_parquet(fh, engine="pyarrow", index=False)

    return write_atomic(path, write)


def _num(value, digits=None):
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return ""
    return f"{value:.{digits}f}" if digits is not None else str(value)


def write_index(rows, root, title="Batch"):
    """``index.html``: a table of every input, linking the page of each finished scan."""
    root = Path(root)
    head = "".join(f"<th class='l'>{c}</th>" if c in ("file", "status", "error") else
                   f"<th>{c}</th>" for c in ("file", "status", "n_profiles", "n_fitted",
                                             "n_burrs", "max_height_mm", "seconds", "error"))
    body = []
    for row in rows:
        name = Path(row["file"]).name
        page = root / row.get("folder", "") / PAGE if row.get("folder") else None
        link = (f"<a href='{html.escape(row['folder'])}/{PAGE}'>{html.escape(name)}</a>"
                if page is not None and row["status"] != "failed" and page.exists()
                else html.escape(name))
        body.append(f"<tr class='{html.escape(row['status'])}'><td class='l'>{link}</td>"
                    f"<td class='l'>{html.escape(row['status'])}</td>"
                    f"<td>{_num(row.get('n_profiles'))}</td><td>{_num(row.get('n_fitted'))}</td>"
                    f"<td>{_num(row.get('n_burrs'))}</td>"
                    f"<td>{_num(row.get('max_height_mm'), 3)}</td>"
                    f"<td>{_num(row.get('seconds'), 1)}</td>"
                    f"<td class='l'>{html.escape(row.get('error') or '')}</td></tr>")
    failed = sum(r["status"] == "failed" for r in rows)
    page = ["<!DOCTYPE html>", "<html>", "<head><meta charset='utf-8'>",
            f"<title>{html.escape(title)}</title><style>{_STYLE}</style></head>", "<body>",
            f"<h1>{html.escape(title)}</h1>",
            f"<p>{len(rows)} scans, {len(rows) - failed} done, {failed} failed. "
            "Tables: <a href='summary.csv'>summary.csv</a>, "
            "<a href='summary.parquet'>summary.parquet</a>.</p>",
            f"<table><tr>{head}</tr>", *body, "</table>", "</body>", "</html>", ""]
    return write_atomic(root / "index.html", "\n".join(page).encode("utf-8"))


def write_scan_page(folder, row):
    """``report.html`` of a ``scan`` folder: the summary numbers and the largest burrs (from
    ``result.json`` when the scan wrote one)."""
    folder = Path(folder)
    burrs = []
    result = folder / "result.json"
    if result.exists():
        doc = json.loads(result.read_text(encoding="utf-8"))
        burrs = [{"profile": p.get("profile"), **b} for p in doc.get("profiles", ())
                 for b in p.get("burrs", ())]
        burrs.sort(key=lambda b: (-(b.get("height_mm") or 0.0), b["profile"], b["x_start"]))
    name = Path(row["file"]).name
    lines = ["<!DOCTYPE html>", "<html>", "<head><meta charset='utf-8'>",
             f"<title>Burrs: {html.escape(name)}</title><style>{_STYLE}</style></head>",
             "<body>", f"<h1>Burrs: {html.escape(name)}</h1>",
             f"<p>Input <code>{html.escape(row['file'])}</code> (sha256 "
             f"<code>{html.escape(row['sha256'] or '')}</code>).</p>",
             f"<p>{_num(row['n_profiles'])} profiles, {_num(row['n_fitted'])} fitted, "
             f"{_num(row['n_burrs'])} burrs"
             + (f", max {row['max_height_mm']:.3f} mm" if _num(row['max_height_mm']) else "")
             + ".</p>"]
    files = sorted(p.name for p in folder.iterdir() if p.is_file())
    lines.append("<p>Files: " + ", ".join(f"<a href='{html.escape(f)}'>{html.escape(f)}</a>"
                                          for f in files) + ".</p>")
    if burrs:
        keys = ("profile", "x_start", "x_end", "height_mm", "area_mm2")
        lines.append("<h2>Largest burr segments</h2><table><tr>"
                     + "".join(f"<th>{k}</th>" for k in keys) + "</tr>")
        lines += ["<tr>" + "".join(f"<td>{_cell(b.get(k))}</td>" for k in keys) + "</tr>"
                  for b in burrs[:20]]
        lines.append("</table>")
    lines += ["</body>", "</html>", ""]
    write_atomic(folder / PAGE, "\n".join(lines).encode("utf-8"))
    return PAGE
