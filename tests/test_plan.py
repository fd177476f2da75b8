"""Region plans: file round trip, validation errors, and fitting region by region."""
import json

import numpy as np
import pytest

from deburr_lab import plan as P
from deburr_lab.errors import PlanError


def _plan(**over):
    regions = (
        P.Region("left", -10.0, -3.5, model="line", threshold=0.05, eps=0.1, sensor=(0.0, 50.0)),
        P.Region("floor", -2.5, 2.5, model="line", eps="auto", sensor=(0.0, 50.0)),
        P.Region("right", 3.5, 10.0, model="line", sensor=(0.0, 50.0), tool_radius=2.5),
    )
    return P.RegionPlan(regions=over.pop("regions", regions), name="groove", **over)


def groove_profile(rng, step=0.05, noise=0.01, burr=(-7.0, -6.4, 0.30)):
    """A 10 mm deep, 6 mm wide groove in a flat top (z = 5), with one planted burr on the left
    face; the walls (|x| = 3) carry no points, as in a shadowed real scan. Returns x, z, truth."""
    x = np.arange(-10.0, 10.0 + step / 2, step)
    z = np.where(np.abs(x) > 3.0, 5.0, -5.0) + rng.normal(0.0, noise, x.size)
    lo, hi, height = burr
    in_burr = (x >= lo) & (x <= hi)
    z[in_burr] += height * np.sin(np.pi * (x[in_burr] - lo) / (hi - lo))
    z[(np.abs(x) > 2.8) & (np.abs(x) < 3.2)] = np.nan
    return x, z, in_burr


# ------------------------------------------------------------------ file round trip

@pytest.mark.parametrize("suffix", [".yaml", ".yml", ".json"])
def test_round_trip(tmp_path, suffix):
    plan = _plan(notes="made in a test")
    path = P.save_plan(plan, tmp_path / f"p{suffix}")
    back = P.load_plan(path)
    assert back == plan
    assert back.source == str(path)
    assert back.region("left").threshold == 0.05
    assert back.region("right").tool_radius == 2.5
    assert back.region("floor").eps == "auto"


def test_round_trip_segment_plan(tmp_path):
    # An L-shaped CAD section: top face, then a 45 degree chamfer, then the side.
    section = ((-10.0, 0.0), (-1.0, 0.0), (0.0, -1.0), (0.0, -10.0))
    plan = P.RegionPlan(regions=(P.Region("top", segment=0, model="line"),
                                 P.Region("chamfer", segment=1, model="line")),
                        section=section)
    back = P.load_plan(P.save_plan(plan, tmp_path / "seg.yaml"))
    assert back == plan
    assert back.x_range("top") == (-10.0, -1.0)
    assert back.x_range("chamfer") == (-1.0, 0.0)


def test_defaults_are_inherited_and_regions_sorted(tmp_path):
    path = tmp_path / "p.json"
    path.write_text(json.dumps({
        "name": "d", "defaults": {"sensor": [1, 2], "tool_radius": 4, "model": "circle"},
        "regions": [{"name": "b", "x_min": 5, "x_max": 6, "model": "line"},
                    {"name": "a", "x_min": 0, "x_max": 5}]}))
    plan = P.load_plan(path)
    assert plan.names == ("a", "b")
    assert plan.region("a").model == "circle" and plan.region("b").model == "line"
    assert plan.region("a").sensor == (1.0, 2.0) and plan.region("b").tool_radius == 4.0


def test_bundled_stripgroove_plan_loads():
    from deburr_lab.paths import REPO_ROOT

    plan = P.load_plan(REPO_ROOT / "data" / "plans" / "stripgroove.yaml")
    assert plan.names == ("left_face", "groove_floor", "right_face")
    assert [r.model for r in plan.regions] == ["poly2", "line", "line"]
    assert all(r.sensor == (0.0, 250.0) for r in plan.regions)


def test_region_masks_half_open():
    plan = P.RegionPlan(regions=(P.Region("a", 0.0, 1.0, model="line"),
                                 P.Region("b", 1.0, 2.0, model="line")))
    x = np.array([-0.5, 0.0, 0.5, 1.0, 1.999, 2.0, np.nan])
    assert P.region_masks(x, plan).tolist() == [-1, 0, 0, 1, 1, -1, -1]


# ------------------------------------------------------------------ validation

BAD_PLANS = [
    ({"regions": []}, "no regions"),
    ({}, "no regions"),
    ([1, 2], "must be a mapping"),
    ({"regions": [{"name": "a", "x_min": 0, "x_max": 2, "model": "line"},
                  {"name": "b", "x_min": 1, "x_max": 3, "model": "line"}]}, "overlap"),
    ({"regions": [{"name": "a", "x_min": 2, "x_max": 2, "model": "line"}]}, "empty x-range"),
    ({"regions": [{"name": "a", "x_min": 3, "x_max": 2, "model": "line"}]}, "empty x-range"),
    ({"regions": [{"name": "a", "x_min": 0, "x_max": 2, "model": "spline"}]}, "unknown model 'spline'"),
    ({"regions": [{"name": "a", "x_min": 0, "x_max": 1}, {"name": "a", "x_min": 1, "x_max": 2}]},
     "used twice"),
    ({"regions": [{"name": "a", "x_min": 0, "x_max": 1, "modle": "line"}]}, "unknown key(s) ['modle']"),
    ({"regions": [{"name": "a", "x_min": 0, "x_max": 1, "eps": -0.1}]}, "eps must be > 0"),
    ({"regions": [{"name": "a", "x_min": 0, "x_max": 1, "eps": "big"}]}, "eps must be a number or 'auto'"),
    ({"regions": [{"name": "a", "x_min": 0, "x_max": 1, "threshold": 0}]}, "threshold must be > 0"),
    ({"regions": [{"name": "a", "x_min": 0, "x_max": "one"}]}, "must be a finite number"),
    ({"regions": [{"name": "a", "x_min": 0}]}, "needs x_min and x_max"),
    ({"regions": [{"name": "a", "x_min": 0, "x_max": 1, "sensor": [1]}]}, "sensor must be [x, z]"),
    ({"regions": [{"name": "a", "segment": 0}]}, "has no section"),
    ({"section": [[0, 0], [1, 0]], "regions": [{"name": "a", "segment": 1}]}, "segment must be"),
    ({"section": [[0, 0], [0, 1]], "regions": [{"name": "a", "segment": 0}]}, "empty x-range"),
    ({"regions": [{"x_min": 0, "x_max": 1}]}, "has no name"),
    ({"regions": [{"name": "a", "x_min": 0, "x_max": 1, "min_points": 0}]}, "min_points must be"),
    ({"regions": [{"name": "a", "x_min": 0, "x_max": 1, "tool_radius": 0}]}, "tool_radius must be > 0"),
    ({"defaults": {"colour": 1}, "regions": [{"name": "a", "x_min": 0, "x_max": 1}]},
     "unknown default key(s) ['colour']"),
    ({"regions": [{"name": "a", "x_min": 0, "x_max": 1}], "region": []}, "unknown plan key(s)"),
]


@pytest.mark.parametrize("data, message", BAD_PLANS)
def test_bad_plans_get_clear_errors(tmp_path, data, message):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(PlanError) as info:
        P.load_plan(path)
    assert message in info.value.message
    assert str(path) in str(info.value)


def test_unknown_model_error_lists_the_catalog():
    from deburr_lab.models import MODELS

    with pytest.raises(PlanError) as info:
        _plan(regions=(P.Region("a", 0.0, 1.0, model="spline"),))
    assert all(name in info.value.message for name in MODELS)


@pytest.mark.parametrize("name, text, message", [
    ("p.yaml", "regions: [name: a\n", "cannot parse plan"),
    ("p.json", "{", "cannot parse plan"),
    ("p.toml", "", "unknown plan format"),
])
def test_unreadable_plan_files(tmp_path, name, text, message):
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(PlanError, match=message):
        P.load_plan(path)


def test_missing_plan_file(tmp_path):
    with pytest.raises(PlanError, match="cannot read plan"):
        P.load_plan(tmp_path / "nope.yaml")


# ------------------------------------------------------------------ fitting

def test_plan_result_equals_fitting_each_region_by_hand(rng):
    from deburr_lab.engine.profile import process_profile

    x, z, _ = groove_profile(rng)
    valid = np.isfinite(z)
    plan = _plan()
    result = P.fit_with_plan(x, z, valid, plan, rng=7).to_json_dict()
    children = np.random.default_rng(7).spawn(3)
    for k, region in enumerate(plan.regions):
        lo, hi = plan.x_range(region)
        rows = (x >= lo) & (x < hi)
        kwargs = {"model": region.model, "eps": region.eps, "sensor": region.sensor,
                  "tool_radius": region.tool_radius}
        if region.threshold is not None:
            kwargs["threshold"] = region.threshold
        hand = process_profile(x[rows], z[rows], valid[rows], rng=children[k], **kwargs).to_json_dict()
        got = result["regions"][k]
        assert got["name"] == region.name
        for key in ("model", "params", "r2", "eps_mm", "iterations", "pvalue", "corner",
                    "toolpath", "burr_present", "n_points", "n_valid"):
            assert got[key] == hand[key], key
        assert [{k2: v for k2, v in b.items() if k2 != "region"} for b in got["burrs"]] == hand["burrs"]
        assert all(b["region"] == region.name for b in got["burrs"])
        assert np.array(result["inlier"])[rows].tolist() == hand["inlier"]
        assert np.array(result["burr"])[rows].tolist() == hand["burr"]
        assert [result["distance_mm"][i] for i in np.flatnonzero(rows)] == hand["distance_mm"]


def test_plan_finds_the_planted_burr_in_its_region(rng):
    x, z, in_burr = groove_profile(rng)
    result = P.fit_with_plan(x, z, None, _plan(), rng=1)
    d = result.to_json_dict()
    # Every contract key is present, per-row lists have one entry per input row.
    for key in ("model", "params", "r2", "eps_mm", "n_points", "n_valid", "iterations", "inlier",
                "burr", "distance_mm", "burrs", "corner", "toolpath", "burr_present", "pvalue",
                "regions"):
        assert key in d
    assert d["model"] == "plan" and d["n_points"] == x.size
    assert len(d["inlier"]) == len(d["burr"]) == len(d["distance_mm"]) == x.size
    assert [r["name"] for r in d["regions"]] == ["left", "floor", "right"]
    # Planted lines: top z = 5 (phi = pi/2, rho = 5), floor z = -5.
    assert d["params"]["left.rho"] == pytest.approx(5.0, abs=0.01)
    assert d["params"]["floor.rho"] == pytest.approx(-5.0, abs=0.01)
    assert min(r["r2"] for r in d["regions"]) == d["r2"]
    # One burr segment, on the left face, covering the planted bump's crest.
    assert d["burr_present"] is True
    assert [b["region"] for b in d["burrs"]] == ["left"]
    (seg,) = d["burrs"]
    assert -7.0 <= seg["x_start"] < seg["x_end"] <= -6.4
    assert seg["height_mm"] == pytest.approx(0.30, abs=0.05)
    assert not np.array(d["burr"], bool)[~in_burr].any()
    # Rows outside every region (the wall strips) are not fitted.
    outside = P.region_masks(x, result.plan) == -1
    assert outside.any()
    assert not np.array(d["inlier"], bool)[outside].any()
    assert all(d["distance_mm"][i] is None for i in np.flatnonzero(outside))
    json.dumps(d)  # JSON-able


def test_region_without_points_gets_an_error_not_a_crash(rng):
    x, z, _ = groove_profile(rng)
    z[(x >= 3.5)] = np.nan
    d = P.fit_with_plan(x, z, None, _plan(), rng=1).to_json_dict()
    right = d["regions"][2]
    assert right["error"] and right["r2"] is None and right["burrs"] == []
    assert d["regions"][0]["error"] is None and d["regions"][1]["error"] is None
    assert d["r2"] == min(d["regions"][0]["r2"], d["regions"][1]["r2"])


def test_min_points_skips_sparse_regions(rng):
    x, z, _ = groove_profile(rng)
    plan = _plan()
    n_floor = int(np.sum((x >= -2.5) & (x < 2.5) & np.isfinite(z)))
    sparse = plan.replace_region("floor", min_points=n_floor + 1)
    d = P.fit_with_plan(x, z, None, sparse, rng=1).to_json_dict()
    assert d["regions"][1]["error"] == (f"only {n_floor} valid points; the plan asks for at least "
                                        f"{n_floor + 1}")
    assert "floor.rho" not in d["params"] and "left.rho" in d["params"]
    enough = plan.replace_region("floor", min_points=n_floor)
    assert P.fit_with_plan(x, z, None, enough, rng=1).to_json_dict()["regions"][1]["error"] is None


def _groove_scan(rng, n):
    from deburr_lab.io.scan import Scan

    profiles = [groove_profile(rng, burr=(-7.0, -6.4, 0.3 if i % 2 else 0.0)) for i in range(n)]
    x = np.array([p[0] for p in profiles])
    z = np.array([p[1] for p in profiles])
    return Scan(x=x, z=z, valid=np.isfinite(z), y=np.arange(n) * 0.5, ids=np.arange(n),
                counts=np.full(n, x.shape[1]), source=None, meta={})


def _without_edge(doc):
    """``(doc without the burrs' at_scan_edge, [at_scan_edge of each burr])``."""
    import copy

    doc = copy.deepcopy(doc)
    flags = [b.pop("at_scan_edge") for b in doc["burrs"]]
    for r in doc["regions"]:
        for b in r["burrs"]:
            b.pop("at_scan_edge", None)    # (the same objects as doc["burrs"])
    return doc, flags


def test_scan_fit_matches_profile_fits_and_arrays(rng):
    scan = _groove_scan(rng, 6)
    plan = _plan()
    res = P.fit_scan_with_plan(scan, plan, rng=3, track=False, progress=False)
    children = np.random.default_rng(3).spawn(len(scan))
    for i in range(len(scan)):
        prof = scan.profile(i)
        by_hand = P.fit_with_plan(prof.x, prof.z, prof.valid, plan, rng=children[i])
        # the same but for at_scan_edge: a profile alone has no scan edge, the scan's last does
        got, want = _without_edge(res.profiles[i].to_json_dict()), by_hand.to_json_dict()
        assert got[0] == _without_edge(want)[0]
        assert got[1] == ([True] * len(got[1]) if i == len(scan) - 1 else [False] * len(got[1]))
        assert not any(_without_edge(want)[1])
    arrays = res.arrays()
    assert arrays["burr"].shape == scan.x.shape and arrays["region_r2"].shape == (6, 3)
    # Burrs were planted on odd profiles only, all on the left face.
    assert arrays["burr_present"].tolist() == [False, True] * 3
    assert set(np.unique(arrays["region"][arrays["burr"]])) == {0}
    doc = res.to_json_dict()
    assert [p["profile"] for p in doc["profiles"]] == list(range(6))
    assert doc["plan"] == plan.to_dict()


def test_tracked_scan_finds_the_same_burrs(rng):
    scan = _groove_scan(rng, 8)
    res = P.fit_scan_with_plan(scan, _plan(), rng=3, track=True, progress=False)
    assert res.arrays()["burr_present"].tolist() == [False, True] * 4
    # R^2 of a flat face is ~0 (SS_tot is only noise), so check the planted lines instead.
    for profile in res.profiles:
        params = profile.to_json_dict()["params"]
        assert params["left.rho"] == pytest.approx(5.0, abs=0.01)
        assert params["floor.rho"] == pytest.approx(-5.0, abs=0.01)
        assert params["right.rho"] == pytest.approx(5.0, abs=0.01)


def test_scan_json_bytes_are_json_dumps_of_the_dict(rng):
    # the compiled per-row writers against json.dumps of the dictionaries: a region with too
    # few points (error, NaN distances), dropouts (null), burrs with tool paths
    scan = _groove_scan(rng, 5)
    z = scan.z.copy()
    z[2, :150] = np.nan                               # profile 2: the left region has no points
    scan = type(scan)(x=scan.x, z=z, valid=np.isfinite(z), y=scan.y, ids=scan.ids + 40,
                      counts=scan.counts, source=None, meta={})
    regions = list(_plan().regions)
    regions[0] = P.Region("left", -10.0, -3.5, model="line", threshold=0.05, eps=0.1,
                          sensor=(0.0, 50.0), min_points=20)
    res = P.fit_scan_with_plan(scan, _plan(regions=tuple(regions)), rng=5, progress=False)
    doc = res.to_json_dict()
    assert doc["profiles"][2]["regions"][0]["error"] is not None
    assert None in doc["profiles"][2]["distance_mm"] and doc["profiles"][1]["toolpath"]
    want = (json.dumps(doc, allow_nan=False, separators=(",", ":")) + "\n").encode("ascii")
    assert res.to_json_bytes() == want


@pytest.mark.slow
def test_thousand_profiles_three_regions(rng):
    # The time it takes is reported in the README (benchmarks), not asserted here.
    scan = _groove_scan(rng, 1000)
    res = P.fit_scan_with_plan(scan, _plan(), rng=3, progress=False)
    assert res.arrays()["burr_present"].sum() == 500


# ------------------------------------------------------------------ command line

def _write_inputs(tmp_path, rng, n=4):
    from deburr_lab.io.csv import write_profile_csv
    from deburr_lab.io.npz import write_scan_npz

    scan = _groove_scan(rng, n)
    write_scan_npz(scan, tmp_path / "scan.npz")
    write_profile_csv(scan.profile(1), tmp_path / "p.csv")
    P.save_plan(_plan(), tmp_path / "plan.yaml")
    return scan


def test_cli_profile_with_plan(tmp_path, rng):
    from deburr_lab.cli import main
    from deburr_lab.io.csv import read_profile_csv

    _write_inputs(tmp_path, rng)
    out = tmp_path / "out.json"
    assert main(["profile", str(tmp_path / "p.csv"), "--plan", str(tmp_path / "plan.yaml"),
                 "--seed", "4", "--json", str(out)]) == 0
    got = json.loads(out.read_text())
    prof = read_profile_csv(tmp_path / "p.csv")
    assert got == P.fit_with_plan(prof.x, prof.z, prof.valid, _plan(), rng=4).to_json_dict()
    assert [b["region"] for b in got["burrs"]] == ["left"]


def test_cli_scan_with_plan_json_and_npz(tmp_path, rng):
    from deburr_lab.cli import main

    scan = _write_inputs(tmp_path, rng)
    args = ["scan", str(tmp_path / "scan.npz"), "--plan", str(tmp_path / "plan.yaml")]
    assert main(args + ["--json", str(tmp_path / "s.json")]) == 0
    assert main(args + ["--npz", str(tmp_path / "s.npz")]) == 0
    doc = json.loads((tmp_path / "s.json").read_text())
    assert [p["profile"] for p in doc["profiles"]] == scan.ids.tolist()
    assert [p["burr_present"] for p in doc["profiles"]] == [False, True, False, True]
    with np.load(tmp_path / "s.npz") as npz:
        assert npz["burr"].shape == npz["inlier"].shape == npz["distance_mm"].shape == scan.x.shape
        assert npz["model"].tolist() == ["plan"] * 4
        assert npz["region_names"].tolist() == ["left", "floor", "right"]
        for i, p in enumerate(doc["profiles"]):
            assert npz["burr"][i].astype(int).tolist() == p["burr"]
            assert npz["iterations"][i] == p["iterations"]


@pytest.mark.parametrize("extra, message", [
    ([], "one of --model or --plan is required"),
    (["--plan", "PLAN", "--model", "line"], "--model cannot be combined with --plan"),
    (["--plan", "PLAN", "--eps", "0.1"], "--eps cannot be combined with --plan"),
    (["--plan", "BAD"], "overlap"),
    (["--plan", "MISSING"], "cannot read plan"),
])
def test_cli_bad_plan_usage(tmp_path, rng, capsys, extra, message):
    from deburr_lab.cli import main

    _write_inputs(tmp_path, rng)
    bad = tmp_path / "bad.yaml"
    bad.write_text("regions:\n  - {name: a, x_min: 0, x_max: 2}\n  - {name: b, x_min: 1, x_max: 3}\n")
    paths = {"PLAN": str(tmp_path / "plan.yaml"), "BAD": str(bad), "MISSING": str(tmp_path / "no.yaml")}
    extra = [paths.get(a, a) for a in extra]
    out = tmp_path / "out.json"
    assert main(["profile", str(tmp_path / "p.csv"), *extra, "--json", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("deburr-lab: error: ") and message in err
    if "BAD" in paths and extra and extra[-1] == str(bad):
        assert str(bad) in err
    assert not out.exists()


def test_plan_from_section_fits_a_groove_by_segment(rng):
    """The groove's CAD section: top, wall, floor, wall, top. The walls are vertical (no region);
    the three faces are fitted by segment exactly as by x-range."""
    breakpoints = [(-10.0, 5.0), (-3.0, 5.0), (-3.0, -5.0), (3.0, -5.0), (3.0, 5.0), (10.0, 5.0)]
    plan = P.plan_from_section(breakpoints, "line", name="cad", sensor=(0.0, 50.0))
    assert plan.names == ("segment0", "segment2", "segment4")
    assert [plan.x_range(r) for r in plan.regions] == [(-10.0, -3.0), (-3.0, 3.0), (3.0, 10.0)]
    x, z, _ = groove_profile(rng)
    d = P.fit_with_plan(x, z, None, plan, rng=2).to_json_dict()
    assert d["params"]["segment0.rho"] == pytest.approx(5.0, abs=0.01)
    assert d["params"]["segment2.rho"] == pytest.approx(-5.0, abs=0.01)
    assert [b["region"] for b in d["burrs"]] == ["segment0"]
    with pytest.raises(PlanError, match="2 models given for 5 segments"):
        P.plan_from_section(breakpoints, ["line", "line"])
