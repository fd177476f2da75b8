"""The deburr-lab command line: output contract, determinism, and one-line errors on bad input."""
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from deburr_lab.cli import main
from deburr_lab.engine.results import JSON_KEYS
from deburr_lab.sim.synthetic import make_profile

REPO = Path(__file__).resolve().parents[1]


def _write_profile(path, p):
    rows = ["x,z"] + [f"{x:.6f}," + (f"{z:.6f}" if v else "") for x, z, v in zip(p.x, p.z, p.valid)]
    path.write_text("\n".join(rows) + "\n")
    return path


def _write_scan(path, profiles):
    rows = ["profile,x,z"]
    for i, p in enumerate(profiles):
        rows += [f"{i},{x:.6f}," + (f"{z:.6f}" if v else "") for x, z, v in zip(p.x, p.z, p.valid)]
    path.write_text("\n".join(rows) + "\n")
    return path


@pytest.fixture(scope="module")
def burry():
    return make_profile("poly4", n_points=1200, width=24.0, burrs=2, spikes=1, dropouts=1, rng=11)


@pytest.fixture
def profile_csv(tmp_path, burry):
    return _write_profile(tmp_path / "burry.csv", burry)


def _run(argv, capsys):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_profile_json_contract(profile_csv, burry, tmp_path, capsys):
    out = tmp_path / "out.json"
    code, _, err = _run(["profile", profile_csv, "--model", "poly4", "--json", out], capsys)
    # stderr: the one-line summary (issue 16 req 3), here with the 2 planted burrs
    assert code == 0 and re.fullmatch(r"1 profile, 1 fitted, 2 burrs, max 0\.\d\d mm, "
                                      r"\d+\.\d s\n", err), err
    d = json.loads(out.read_text())
    assert tuple(d) == JSON_KEYS
    m = burry.x.size
    assert d["n_points"] == m and d["n_valid"] == int(burry.valid.sum())
    for key in ("inlier", "burr", "distance_mm"):
        assert len(d[key]) == m
    assert set(d["inlier"]) <= {0, 1} and set(d["burr"]) <= {0, 1}
    dropped = ~burry.valid
    assert all(d["distance_mm"][i] is None for i in np.flatnonzero(dropped))
    assert not any(d["burr"][i] for i in np.flatnonzero(dropped))
    assert d["model"] == "poly4" and set(d["params"]) == {"x0", "a0", "a1", "a2", "a3", "a4"}
    assert d["corner"] is None and d["iterations"] >= 1 and d["r2"] > 0.99
    # Both planted burrs are found, with their heights (truth: max displacement of a point).
    assert d["burr_present"] is True and d["pvalue"] < 1e-6 and len(d["burrs"]) == 2
    truth = sorted(burry.burr_segments, key=lambda s: s["x_start"])
    for found, planted in zip(d["burrs"], truth):
        assert set(found) == {"x_start", "x_end", "height_mm", "area_mm2", "at_scan_edge"}
        assert found["at_scan_edge"] is False      # (issue 13 req. 6: a key added)
        assert found["x_start"] < planted["x_end"] and planted["x_start"] < found["x_end"]
        assert found["height_mm"] == pytest.approx(planted["height_mm"], abs=0.015)
    # Burr points lie above eps on the sensor side; the tool path is unit axes 3 mm off the nominal.
    dist = np.array([np.nan if v is None else v for v in d["distance_mm"]])
    assert np.all(dist[np.array(d["burr"], bool)] > d["eps_mm"])
    path = np.array(d["toolpath"])
    assert path.shape[1] == 4 and len(path) > 10
    np.testing.assert_allclose(np.hypot(path[:, 2], path[:, 3]), 1.0, atol=1e-5)
    assert np.all(path[:, 3] > 0)          # sensor above: the axis points up


def test_same_input_and_seed_give_identical_bytes(profile_csv, tmp_path, capsys):
    outs = []
    for name in ("a.json", "b.json"):
        out = tmp_path / name
        assert _run(["profile", profile_csv, "--model", "auto", "--seed", 7, "--json", out], capsys)[0] == 0
        outs.append(out.read_bytes())
    assert outs[0] == outs[1]
    assert json.loads(outs[0])["model"].startswith("poly")


def test_options_eps_sensor_radius(profile_csv, tmp_path, capsys):
    out = tmp_path / "o.json"
    code, _, _ = _run(["profile", profile_csv, "--model", "poly4", "--eps", "0.5",
                       "--tool-radius", "2", "--json", out], capsys)
    d = json.loads(out.read_text())
    assert code == 0 and d["eps_mm"] == 0.5 and not d["burrs"] and d["toolpath"] == []
    # A sensor below the part flips every distance.
    code, _, _ = _run(["profile", profile_csv, "--model", "poly4", "--sensor=0,-80", "--json", out],
                      capsys)
    below = json.loads(out.read_text())
    assert code == 0 and below["burrs"] == [] and below["burr_present"] is False
    code, _, _ = _run(["profile", profile_csv, "--model", "poly4", "--sensor=0,80", "--json", out], capsys)
    above = json.loads(out.read_text())
    pairs = [(a, b) for a, b in zip(above["distance_mm"], below["distance_mm"]) if a is not None]
    assert all(a == -b for a, b in pairs)


def test_corner_model_reports_the_vertex(tmp_path, capsys):
    p = make_profile("corner", n_points=1000, width=20.0, burrs=1, rng=4)
    out = tmp_path / "c.json"
    code, _, _ = _run(["profile", _write_profile(tmp_path / "c.csv", p), "--model", "corner",
                       "--json", out], capsys)
    d = json.loads(out.read_text())
    assert code == 0 and d["model"] == "corner"
    np.testing.assert_allclose(d["corner"], [p.params["xc"], p.params["zc"]], atol=0.01)


def test_scan_json_and_npz(tmp_path, capsys):
    profiles = [make_profile("line", n_points=300, width=10.0, burrs=int(i % 2), rng=i) for i in range(4)]
    csv = _write_scan(tmp_path / "scan.csv", profiles)
    out = tmp_path / "scan.json"
    assert _run(["scan", csv, "--model", "line", "--json", out], capsys)[0] == 0
    d = json.loads(out.read_text())
    assert [p["profile"] for p in d["profiles"]] == [0, 1, 2, 3]
    assert all(tuple(p)[1:] == JSON_KEYS for p in d["profiles"])
    assert [p["burr_present"] for p in d["profiles"]] == [False, True, False, True]
    npz = tmp_path / "scan.npz"
    assert _run(["scan", csv, "--model", "line", "--npz", npz], capsys)[0] == 0
    with np.load(npz) as z:
        assert z["inlier"].shape == z["burr"].shape == z["distance_mm"].shape == (4, 300)
        assert z["burr"].dtype == bool and z["model"].tolist() == ["line"] * 4
        assert z["burr_present"].tolist() == [False, True, False, True]
        for key in ("r2", "eps_mm", "iterations"):
            assert z[key].shape == (4,)
        np.testing.assert_array_equal(z["burr"][1], np.array(d["profiles"][1]["burr"], bool))
    first = npz.read_bytes()
    assert _run(["scan", csv, "--model", "line", "--npz", npz], capsys)[0] == 0
    assert npz.read_bytes() == first


def _bad_files(tmp_path):
    good = "x,z\n" + "".join(f"{0.1 * i:.1f},{0.01 * i:.2f}\n" for i in range(40))
    files = {
        "missing": tmp_path / "nope.csv",
        "empty": tmp_path / "empty.csv",
        "header only": tmp_path / "header.csv",
        "non-numeric": tmp_path / "text.csv",
        "wrong columns": tmp_path / "cols.csv",
        "binary junk": tmp_path / "junk.csv",
        "all dropouts": tmp_path / "dropouts.csv",
        "too few points": tmp_path / "few.csv",
    }
    files["empty"].write_text("")
    files["header only"].write_text("x,z\n")
    files["non-numeric"].write_text(good.replace("0.5,0.05", "0.5,abc"))
    files["wrong columns"].write_text(good.replace("x,z", "a,b"))
    files["binary junk"].write_bytes(bytes(range(256)) * 8)
    files["all dropouts"].write_text("x,z\n" + "".join(f"{i},\n" for i in range(30)))
    files["too few points"].write_text("x,z\n0,0\n1,0.1\n2,0.3\n")
    return files


@pytest.mark.parametrize("case", ["missing", "empty", "header only", "non-numeric", "wrong columns",
                                  "binary junk", "all dropouts", "too few points"])
def test_bad_input_is_one_line_exit_2_and_no_output(case, tmp_path, capsys):
    path = _bad_files(tmp_path)[case]
    out = tmp_path / "out.json"
    code, stdout, err = _run(["profile", path, "--model", "poly4", "--json", out], capsys)
    assert code == 2 and stdout == ""
    assert err.startswith("deburr-lab: error: ") and err.count("\n") == 1, err
    assert path.name in err and "Traceback" not in err
    assert not out.exists() and not list(tmp_path.glob(".out.json.*"))


def test_unknown_model_and_bad_options(profile_csv, tmp_path, capsys):
    out = tmp_path / "out.json"
    code, _, err = _run(["profile", profile_csv, "--model", "spline", "--json", out], capsys)
    assert code == 2 and "unknown model 'spline'" in err and profile_csv.name in err
    assert err.count("\n") == 1 and not out.exists()
    for bad in (["--eps", "wide"], ["--sensor=1"], ["--tool-radius", "-3"], ["--seed", "x"]):
        code, _, err = _run(["profile", profile_csv, "--model", "line", *bad, "--json", out], capsys)
        assert code == 2 and err.startswith("deburr-lab: error: ") and err.count("\n") == 1, err
    code, _, err = _run(["scan", profile_csv, "--model", "line"], capsys)      # no output chosen
    assert code == 2 and err.count("\n") == 1
    code, _, err = _run(["profile", profile_csv, "--model", "line", "--json",
                         tmp_path / "no" / "such" / "dir.json"], capsys)
    assert code == 2 and "does not exist" in err


def test_failed_run_keeps_an_existing_output(profile_csv, tmp_path, capsys):
    out = tmp_path / "out.json"
    out.write_text("previous")
    bad = _bad_files(tmp_path)["header only"]
    assert _run(["profile", bad, "--model", "line", "--json", out], capsys)[0] == 2
    assert out.read_text() == "previous"


def test_python_dash_m_entry_point(profile_csv, tmp_path):
    out = tmp_path / "m.json"
    ok = subprocess.run([sys.executable, "-m", "deburr_lab", "profile", str(profile_csv), "--model",
                         "line", "--json", str(out)], cwd=REPO, capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    assert json.loads(out.read_text())["model"] == "line"
    bad = subprocess.run([sys.executable, "-m", "deburr_lab", "profile", str(tmp_path / "nope.csv"),
                          "--model", "line", "--json", str(out)], cwd=REPO, capture_output=True,
                         text=True)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "nope.csv" in bad.stderr


def test_scan_reads_npz_heights(tmp_path, capsys):
    # NPZ with a shared x (M,) and z (N, M), NaN = dropout; a burr planted on profile 2 only.
    x = np.linspace(-5.0, 5.0, 400)
    rng = np.random.default_rng(5)
    z = 0.1 * x[None, :] + 2.0 + rng.normal(0.0, 0.005, (3, 400))
    z[2] += np.where(np.abs(x - 1.0) < 0.4, 0.2 * (1 - ((x - 1.0) / 0.4) ** 2), 0.0)
    z[1, 100:130] = np.nan
    src = tmp_path / "heights.npz"
    np.savez(src, x=x, z=z)
    out = tmp_path / "h.json"
    assert _run(["scan", src, "--model", "line", "--json", out], capsys)[0] == 0
    d = json.loads(out.read_text())["profiles"]
    assert [p["burr_present"] for p in d] == [False, False, True]
    assert d[1]["n_valid"] == 370 and d[1]["distance_mm"][110] is None
    assert d[2]["burrs"][0]["height_mm"] == pytest.approx(0.2, abs=0.02)


def test_scan_of_a_real_sick_height_map(tmp_path, capsys):
    src = REPO / "data" / "sick" / "StripGroove_image_9.json"
    out = tmp_path / "sg.npz"
    code, _, err = _run(["scan", src, "--model", "line", "--npz", out], capsys)
    assert code == 0, err
    with np.load(out) as z:
        assert z["burr"].shape == (550, 648) and z["distance_mm"].shape == (550, 648)
        fitted = z["model"] == "line"
        # The block's top face dominates every row with data: the line fits it (R^2 is low on a
        # flat face, so judge by the inlier share instead).
        assert fitted.sum() >= 500
        assert np.median(z["inlier"][fitted].sum(axis=1) / 648) > 0.5


def test_process_scan_tracks_the_model_and_is_reproducible():
    from deburr_lab.engine.profile import process_profile, process_scan
    from deburr_lab.engine.results import ProfileFailure
    from deburr_lab.fit.tracking import Tracker
    from deburr_lab.io.scan import Scan
    from deburr_lab.sim.synthetic import make_sweep, to_scan

    scan = to_scan(make_sweep("circle", 12, n_points=600, width=12.0, rng=3))
    first = list(process_scan(scan, model="circle", rng=9))
    again = list(process_scan(scan, model="circle", rng=9))
    assert [r.to_json_dict() for r in first] == [r.to_json_dict() for r in again]
    assert not any(isinstance(r, ProfileFailure) for r in first)
    # A tracker carried between consecutive sections warm-starts the second fit.
    tracker = Tracker("circle")
    for i in (4, 5):
        p = scan.profile(i)
        process_profile(p.x, p.z, p.valid, model="circle", rng=1, tracker=tracker)
    assert tracker.n_cold == 1 and tracker.n_warm == 1
    # A profile that cannot be fitted is reported in place; the profiles before it are unchanged.
    z = np.array(scan.z)
    z[3] = np.nan
    broken = Scan(x=scan.x, z=z, valid=np.isfinite(z), y=scan.y, ids=scan.ids, counts=scan.counts)
    results = list(process_scan(broken, model="circle", rng=9))
    assert isinstance(results[3], ProfileFailure) and "dropouts" in results[3].message
    failed = results[3].to_json_dict()
    assert failed["error"] and tuple(failed)[:-1] == JSON_KEYS and 1 not in failed["burr"]
    assert [r.to_json_dict() for r in results[:3]] == [r.to_json_dict() for r in first[:3]]
    assert not any(isinstance(r, ProfileFailure) for r in results[4:])


def test_threshold_option_sets_the_ransac_inlier_distance(profile_csv, burry, tmp_path, capsys):
    """--threshold MM is the RANSAC inlier distance: a band of 2 um (under half the 5 um noise)
    keeps far fewer inliers than the automatic 3-sigma band; 'auto' equals leaving it out."""
    outs = {}
    for name, extra in (("default", []), ("auto", ["--threshold", "auto"]),
                        ("narrow", ["--threshold", "0.002"])):
        out = tmp_path / f"{name}.json"
        code, _, err = _run(["profile", profile_csv, "--model", "poly4", *extra, "--json", out,
                             "--quiet"], capsys)
        assert code == 0 and err == ""
        outs[name] = json.loads(out.read_text())
    assert outs["auto"] == outs["default"]
    n_valid = int(burry.valid.sum())
    assert sum(outs["default"]["inlier"]) > 0.8 * n_valid
    assert sum(outs["narrow"]["inlier"]) < 0.5 * n_valid


@pytest.mark.parametrize("value", ["-1", "0", "abc", "nan"])
def test_bad_threshold_is_one_line_exit_2(profile_csv, tmp_path, capsys, value):
    out = tmp_path / "o.json"
    code, _, err = _run(["profile", profile_csv, "--model", "line", f"--threshold={value}",
                         "--json", out], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "--threshold" in err
    assert not out.exists()


def _scan_with_failures(tmp_path, n_bad, n=6):
    """A scan of n line profiles whose first n_bad are all dropouts."""
    from deburr_lab.io.npz import write_scan_npz
    from deburr_lab.io.scan import Scan
    from deburr_lab.sim.synthetic import make_sweep, to_scan

    scan = to_scan(make_sweep("line", n, n_points=300, rng=2, burrs=1))
    z = np.array(scan.z)
    z[:n_bad] = np.nan
    src = tmp_path / f"bad{n_bad}.npz"
    write_scan_npz(Scan(x=scan.x, z=z, valid=np.isfinite(z), y=scan.y, ids=scan.ids,
                        counts=scan.counts), src)
    return src


@pytest.mark.parametrize("fmt", ["npz", "json"])
def test_profiles_without_a_model_are_counted_named_and_decide_the_exit_code(tmp_path, capsys,
                                                                           fmt):
    """No silent losses (issue 13 req 3): one warning line with the count and the reason, the
    reason per profile in the output, exit 1 when more than half failed (the file is written)."""
    for n_bad, code in ((2, 0), (4, 1)):
        src = _scan_with_failures(tmp_path, n_bad)
        out = tmp_path / f"out{n_bad}.{fmt}"
        got, _, err = _run(["scan", src, "--model", "line", f"--{fmt}", out], capsys)
        assert got == code and out.exists()
        warning = [line for line in err.splitlines() if "warning" in line]
        assert warning == [f"deburr-lab: warning: {n_bad} of 6 profiles not fitted "
                           f"(all dropouts)"]
        if fmt == "npz":
            with np.load(out) as z:
                assert z["reason"].tolist() == ["all 300 points are dropouts"] * n_bad + \
                    [""] * (6 - n_bad)
        else:
            doc = json.loads(out.read_text())
            assert [p.get("error") for p in doc["profiles"]] == \
                ["all 300 points are dropouts"] * n_bad + [None] * (6 - n_bad)
    # --quiet silences progress and the summary, not the warning
    got, _, err = _run(["scan", src, "--model", "line", f"--{fmt}", out, "--quiet"], capsys)
    assert got == 1 and err.strip().startswith("deburr-lab: warning: 4 of 6")


def test_corner_without_a_second_face_says_its_fallback(tmp_path, capsys):
    """`--model corner` on flat profiles (no edge in view): each keeps a model, the fit's stated
    stand-in (issue 13: such profiles were dropped silently), named in the JSON, the NPZ and
    one stderr line; a real corner beside them has none."""
    profiles = [make_profile("line", n_points=400, width=12.0, burrs=1, rng=i) for i in range(2)]
    profiles.append(make_profile("corner", n_points=400, width=12.0, burrs=0, rng=7))
    x = np.stack([p.x for p in profiles])
    z = np.stack([np.where(p.valid, p.z, np.nan) for p in profiles])
    src = tmp_path / "s.npz"
    np.savez(src, x=x, z=z, y=np.arange(3.0))
    out, npz = tmp_path / "s.json", tmp_path / "s_out.npz"
    code, _, err = _run(["scan", str(src), "--model", "corner", "--json", str(out)], capsys)
    d = json.loads(out.read_text())
    assert code == 0 and [p["fallback"] for p in d["profiles"]] == ["line", "line", None]
    assert [p["model"] for p in d["profiles"]] == ["corner"] * 3
    assert all(p["burr_present"] for p in d["profiles"][:2]) and d["profiles"][2]["corner"]
    assert "2 of 3 profiles fitted by a stand-in (corner -> line: 2)" in err
    code, _, _ = _run(["scan", str(src), "--model", "corner", "--npz", str(npz)], capsys)
    with np.load(npz) as f:
        assert code == 0 and f["fallback"].tolist() == ["line", "line", ""]
