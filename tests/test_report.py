"""The burr report: figures, CSV tables that agree with the JSON output, an HTML page whose links
all resolve inside the report folder."""
import csv
import json
import re

import numpy as np
import pytest

from deburr_lab import plan as P


def _scan(rng, n=6):
    """A step profile: face z = 0 for x < 0, face z = -3 for x > 1 (the step in between has no
    points). Profiles 1 and 4 carry a planted 0.5 mm burr on the upper face, profile 4 a second
    one (0.3 mm) on the lower face."""
    from deburr_lab.io.scan import Scan

    x = np.tile(np.arange(-6.0, 6.0, 0.05), (n, 1))
    z = np.where(x < 0.5, 0.0, -3.0) + rng.normal(0, 0.005, x.shape)
    z[:, (x[0] > -0.2) & (x[0] < 1.2)] = np.nan

    def bump(i, lo, hi, h):
        sel = (x[i] > lo) & (x[i] < hi)
        z[i, sel] += h * np.sin(np.pi * (x[i, sel] - lo) / (hi - lo))

    bump(1, -4.0, -3.4, 0.5)
    bump(4, -4.0, -3.4, 0.5)
    bump(4, 3.0, 3.6, 0.3)
    return Scan(x=x, z=z, valid=np.isfinite(z), y=np.arange(n) * 0.2, ids=np.arange(10, 10 + n),
                counts=np.full(n, x.shape[1]), source="step.npz", meta={})


PLAN = P.RegionPlan(regions=(P.Region("upper", -6.0, -0.3, model="line", sensor=(0.0, 20.0)),
                             P.Region("lower", 1.3, 6.0, model="line", sensor=(0.0, 20.0))),
                    name="step")


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    from deburr_lab.report import make_report

    out = tmp_path_factory.mktemp("report")
    return make_report(_scan(np.random.default_rng(5)), PLAN, out, rng=0, progress=False)


def test_report_writes_every_file(report):
    names = {p.name for p in report.files}
    assert {"overview.png", "burr_map.png", "fit_upper.png", "fit_lower.png",
            "residuals_upper.png", "residuals_lower.png", "scan3d.png", "burrs.csv",
            "regions.csv", "result.json", "report.html"} <= names
    for path in report.files:
        assert path.exists() and path.stat().st_size > 0
        if path.suffix == ".png":
            assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _read_csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_burr_csv_finds_the_planted_burrs(report):
    rows = _read_csv(report.out / "burrs.csv")
    got = [(int(r["profile"]), r["region"]) for r in rows]
    assert got == [(11, "upper"), (14, "upper"), (14, "lower")]
    heights = [float(r["height_mm"]) for r in rows]
    assert heights == pytest.approx([0.5, 0.5, 0.3], abs=0.05)
    for r in rows:
        assert float(r["x_start"]) < float(r["x_end"])
        assert r["model"] == "line"


def test_report_csv_agrees_with_the_json_output(report):
    doc = json.loads((report.out / "result.json").read_text())
    from_json = [(p["profile"], b["region"], b["x_start"], b["x_end"], b["height_mm"],
                  b["area_mm2"]) for p in doc["profiles"] for b in p["burrs"]]
    from_csv = [(int(r["profile"]), r["region"], float(r["x_start"]), float(r["x_end"]),
                 float(r["height_mm"]), float(r["area_mm2"]))
                for r in _read_csv(report.out / "burrs.csv")]
    assert from_csv == from_json
    # The region table counts the same segments and profiles.
    regions = {r["region"]: r for r in _read_csv(report.out / "regions.csv")}
    for name in ("upper", "lower"):
        segs = [b for p in doc["profiles"] for b in p["burrs"] if b["region"] == name]
        assert int(regions[name]["n_burr_segments"]) == len(segs)
        assert float(regions[name]["max_height_mm"]) == max(b["height_mm"] for b in segs)
        n_with = sum(any(r["name"] == name and r["burr_present"] for r in p["regions"])
                     for p in doc["profiles"])
        assert int(regions[name]["n_profiles_with_burrs"]) == n_with
    assert regions["upper"]["n_profiles_with_burrs"] == "2"
    assert regions["lower"]["n_profiles_with_burrs"] == "1"


def test_html_references_only_files_that_exist(report):
    page = report.html.read_text()
    refs = re.findall(r"""(?:src|href)\s*=\s*['"]([^'"]+)['"]""", page)
    assert len(refs) >= 9
    for ref in refs:
        assert "://" not in ref and not ref.startswith("/")
        target = (report.out / ref).resolve()
        assert target.exists(), ref
        assert report.out.resolve() in target.parents
    # No external CSS or scripts.
    assert "<script" not in page and "<link" not in page
    for word in ("upper", "lower", "line", "burr segments", "Processing time"):
        assert word in page


def test_report_is_deterministic_apart_from_the_timing(report, tmp_path):
    from deburr_lab.report import make_report

    again = make_report(_scan(np.random.default_rng(5)), PLAN, tmp_path, rng=0, progress=False,
                        render3d=False)
    for path in report.files:
        other = tmp_path / path.name
        if path.name == "report.html":
            def strip(page):   # the timing line, and the 3D figure this rerun left out
                page = re.sub(r"<p id='timing'>.*?</p>", "", page)
                page = re.sub(r"<td id='date'>.*?</td>", "", page)
                return "\n".join(line for line in page.splitlines() if "scan3d.png" not in line)

            assert strip(path.read_text()) == strip(other.read_text())
            assert path.read_text().count("Processing time") == 1
        elif path.name == "scan3d.png":
            continue   # VTK renders are not promised to be byte-stable across runs
        else:
            assert path.read_bytes() == other.read_bytes(), path.name
    assert again.result.to_json_dict() == report.result.to_json_dict()


def test_report_from_files(tmp_path):
    """Scan and plan given as files; the plan's file name is kept with the plan."""
    from deburr_lab.io.npz import write_scan_npz
    from deburr_lab.report import make_report

    scan_path = tmp_path / "step.npz"
    write_scan_npz(_scan(np.random.default_rng(5)), scan_path)
    plan_path = P.save_plan(PLAN, tmp_path / "step.yaml")
    rep = make_report(scan_path, plan_path, tmp_path / "out", rng=0, render3d=False,
                      write_json=False, progress=False)
    assert not (tmp_path / "out" / "scan3d.png").exists()
    assert "step.npz" in rep.html.read_text()
    assert len(_read_csv(tmp_path / "out" / "burrs.csv")) == 3


def test_cli_report_agrees_with_cli_scan_json(tmp_path, capsys):
    from deburr_lab.cli import main
    from deburr_lab.io.npz import write_scan_npz

    scan_path = tmp_path / "step.npz"
    write_scan_npz(_scan(np.random.default_rng(5)), scan_path)
    plan_path = P.save_plan(PLAN, tmp_path / "step.yaml")
    assert main(["report", str(scan_path), "--plan", str(plan_path), "--out", str(tmp_path / "rep"),
                 "--seed", "2", "--no-3d", "--no-json"]) == 0
    assert capsys.readouterr().out.strip() == str(tmp_path / "rep" / "report.html")
    assert main(["scan", str(scan_path), "--plan", str(plan_path), "--seed", "2", "--json",
                 str(tmp_path / "scan.json")]) == 0
    doc = json.loads((tmp_path / "scan.json").read_text())
    from_json = [(p["profile"], b["region"], b["x_start"], b["x_end"], b["height_mm"])
                 for p in doc["profiles"] for b in p["burrs"]]
    from_csv = [(int(r["profile"]), r["region"], float(r["x_start"]), float(r["x_end"]),
                 float(r["height_mm"])) for r in _read_csv(tmp_path / "rep" / "burrs.csv")]
    assert from_csv == from_json and len(from_csv) == 3


def test_cli_report_bad_plan_writes_nothing(tmp_path, capsys):
    from deburr_lab.cli import main
    from deburr_lab.io.npz import write_scan_npz

    scan_path = tmp_path / "step.npz"
    write_scan_npz(_scan(np.random.default_rng(5)), scan_path)
    bad = tmp_path / "bad.json"
    bad.write_text('{"regions": [{"name": "a", "x_min": 0, "x_max": 1, "model": "spline"}]}')
    assert main(["report", str(scan_path), "--plan", str(bad), "--out", str(tmp_path / "rep")]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "unknown model 'spline'" in err and err.count("\n") == 1
    assert not (tmp_path / "rep").exists()


def test_report_of_a_plan_that_fits_nothing_is_an_error(tmp_path):
    from deburr_lab.errors import DataError
    from deburr_lab.report import make_report

    away = P.RegionPlan(regions=(P.Region("nowhere", 50.0, 60.0, model="line"),))
    with pytest.raises(DataError, match="no region of any profile could be fitted"):
        make_report(_scan(np.random.default_rng(5)), away, tmp_path / "rep", progress=False)
    assert not (tmp_path / "rep").exists()


@pytest.mark.slow
def test_fork_plan_finds_the_planted_flash():
    """The committed fork plan on the simulated fork scan: flash found on every section that has
    it, nowhere else, heights within 5 um of the planted truth (fork.ForkCase.true_height)."""
    from deburr_lab.figures.fig_report import SEED, fork_scan
    from deburr_lab.paths import data_file

    scan, case = fork_scan()
    plan = P.load_plan(data_file("plans", "fork.yaml"))
    res = P.fit_scan_with_plan(scan, plan, rng=SEED, progress=False)
    truth = case.true_height()
    found = res.arrays()["region_burr_present"]
    assert found[:, 1].tolist() == (truth > 0).tolist()
    assert not found[:, [0, 2]].any()
    heights = np.array([max([b["height_mm"] for b in p.regions[1].summary["burrs"]] or [0.0])
                        for p in res.profiles])
    assert np.max(np.abs(heights - truth)[truth > 0]) < 0.005


# ---------------------------------------------------------------- reports that warn (issue 13)
def test_every_region_has_its_residual_verdict_next_to_r2(report):
    """Straight faces fitted by lines: the residual plots pass; the page shows the verdict in the
    column right after R^2 and no warning."""
    page = report.html.read_text()
    regions = {r["region"]: r for r in _read_csv(report.out / "regions.csv")}
    assert {r["residual_verdict"] for r in regions.values()} == {"pass"}
    assert all(r["residual_fail"] == "0" for r in regions.values())
    head = re.search(r"<tr>(<th>region</th>.*?)</tr>", page).group(1)
    cols = re.findall(r"<th>(.*?)</th>", head)
    assert cols[cols.index("r2_median") + 1] == "residual_verdict"
    assert "class='warning'" not in page


def _curved_scan(rng, n=5):
    """A face bowed by 0.35 mm over 12 mm (z = a x^2) fitted with a line: R^2 stays high (a
    2 mm tilt dominates SS_tot), the residuals curve."""
    from deburr_lab.io.scan import Scan

    x = np.tile(np.arange(-6.0, 6.0, 0.02), (n, 1))
    z = 0.2 * x + 0.35 * (x / 6.0) ** 2 + rng.normal(0, 0.004, x.shape)
    return Scan(x=x, z=z, valid=np.isfinite(z), y=np.arange(n) * 0.2, ids=np.arange(n),
                counts=np.full(n, x.shape[1]), source="curved.npz", meta={})


def test_a_curved_face_fitted_by_a_line_warns_despite_its_r2(tmp_path):
    from deburr_lab.report import make_report

    plan = P.RegionPlan(regions=(P.Region("flank", -6.0, 6.0, model="line",
                                          sensor=(0.0, 30.0)),), name="flank")
    rep = make_report(_curved_scan(np.random.default_rng(1)), plan, tmp_path, rng=0,
                      render3d=False, write_json=False, progress=False)
    row = _read_csv(tmp_path / "regions.csv")[0]
    assert float(row["r2_median"]) > 0.99
    assert row["residual_verdict"] == "fail" and int(row["residual_fail"]) >= 4
    page = rep.html.read_text()
    warning = re.search(r"<p class='warning'>(.*?)</p>", page).group(1)
    assert "flank" in warning and "FAILS" in warning and "R²" in warning
    assert "<td class='fail'" in page and "⚠ FAIL" in page


def test_burrs_at_the_scan_edge_are_flagged_and_left_out_of_the_headline(tmp_path):
    """A tall burr on the scan's first profile is flagged at_scan_edge (JSON, CSV, page) and does
    not give the headline's largest height; the inner burrs are not flagged."""
    from deburr_lab.report import make_report

    scan = _scan(np.random.default_rng(5))
    z = np.array(scan.z)
    sel = (scan.x[0] > -2.0) & (scan.x[0] < -1.4)
    z[0, sel] += 1.3 * np.sin(np.pi * (scan.x[0, sel] + 2.0) / 0.6)
    scan = type(scan)(x=scan.x, z=z, valid=np.isfinite(z), y=scan.y, ids=scan.ids,
                      counts=scan.counts, source=scan.source, meta={})
    rep = make_report(scan, PLAN, tmp_path, rng=0, render3d=False, progress=False)
    rows = _read_csv(tmp_path / "burrs.csv")
    flags = {(int(r["profile"]), r["region"]): r["at_scan_edge"] for r in rows}
    assert flags == {(10, "upper"): "True", (11, "upper"): "False", (14, "upper"): "False",
                     (14, "lower"): "False"}
    doc = json.loads((tmp_path / "result.json").read_text())
    assert [b["at_scan_edge"] for p in doc["profiles"] for b in p["burrs"]] == \
        [True, False, False, False]
    page = rep.html.read_text()
    head = re.search(r"<p><b>(.*?)</b></p>", page).group(1)
    assert re.search(r"height max 5\d\d µm", head), head            # the planted 0.5 mm
    assert "1 at the edge of the scan" in head and "up to 1.3 mm" in head
    assert "⚠ at scan edge / dropout" in page


def test_the_page_carries_its_provenance(report):
    import hashlib

    from deburr_lab import __version__

    page = report.html.read_text()
    prov = dict(re.findall(r"<tr><th>(\w+)</th><td[^>]*><code>(.*?)</code></td></tr>", page))
    assert set(prov) == {"package", "command", "seed", "input", "date"}
    assert prov["package"] == f"deburr_lab {__version__}" and prov["seed"] == "0"
    scan = _scan(np.random.default_rng(5))
    h = hashlib.sha256()
    for a in (scan.x, scan.z, scan.valid):
        h.update(np.ascontiguousarray(a).tobytes())
    assert prov["input"] == f"sha256 {h.hexdigest()} (arrays)"
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", prov["date"])


def test_cli_report_provenance_names_the_command_and_file(tmp_path):
    import hashlib

    from deburr_lab.cli import main
    from deburr_lab.io.npz import write_scan_npz

    scan_path = tmp_path / "step.npz"
    write_scan_npz(_scan(np.random.default_rng(5)), scan_path)
    plan_path = P.save_plan(PLAN, tmp_path / "step.yaml")
    assert main(["report", str(scan_path), "--plan", str(plan_path), "--out", str(tmp_path / "r"),
                 "--seed", "2", "--no-3d", "--quiet"]) == 0
    page = (tmp_path / "r" / "report.html").read_text()
    digest = hashlib.sha256(scan_path.read_bytes()).hexdigest()
    assert f"sha256 {digest} (step.npz)" in page
    assert f"deburr-lab report {scan_path} --plan {plan_path} --out {tmp_path / 'r'} --seed 2 " \
           "--no-3d" in page


def test_tables_fit_the_print_width(report):
    """Every table sits in a scrolling wrapper; print CSS sets a 175 mm body with fixed-layout,
    wrapping tables."""
    page = report.html.read_text()
    assert page.count("<table") == page.count("<div class='table'><table")
    assert "max-width:175mm" in page and "table-layout:fixed" in page
    assert "overflow-x:auto" in page
